"""The bench around a stream: the DCA1000's control, the radar's UART, a recording, the check.

:class:`BenchSession` is what ``mmphase stream`` and ``mmphase record`` add to a
:class:`~mmphase.live.loop.LiveStream`: a recording directory
(:mod:`mmphase.live.recorder`), the radar configured and started over its UART
(:mod:`mmphase.live.uart`) and the capture/config consistency check
(:mod:`mmphase.radar.mismatch`). :func:`start_dca1000` configures the DCA1000 and starts
its recording (:mod:`mmphase.live.control`).
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mmphase.errors import ConfigError

Message = Callable[[str], None]
"""Where a line of progress or a warning goes (without ``warning:``)."""


def print_note(message: str) -> None:
    """A progress line on stderr."""
    print(message, file=sys.stderr, flush=True)


def print_warning(message: str) -> None:
    """``warning: message`` on stderr."""
    print(f"warning: {message}", file=sys.stderr, flush=True)


def _check_port(name: str, value: int) -> None:
    if not 0 <= value <= 65535:
        raise ConfigError(f"{name} must be a UDP port in 0..65535, got {value}")


def _check_positive(name: str, value: float | None) -> None:
    if value is not None and not value > 0:
        raise ConfigError(f"{name} must be > 0, got {value}")


@dataclass(frozen=True)
class ControlOptions:
    """How to reach and configure the DCA1000 (its configuration protocol).

    Parameters
    ----------
    board : str
        The board's configuration address, ``HOST:PORT`` or ``HOST`` (port 4096).
    config_port : int
        Local port the board answers to.
    packet_delay_us : float
        Inter-packet delay to configure, us (0..524).
    timeout_s : float
        How long to wait for each answer of the board, s.
    """

    board: str = "192.168.33.180:4096"
    config_port: int = 4096
    packet_delay_us: float = 25.0
    timeout_s: float = 1.0

    def __post_init__(self) -> None:
        _check_port("config_port", self.config_port)
        if not 0 <= self.packet_delay_us <= 524:
            raise ConfigError(f"packet_delay_us must be in 0..524, got {self.packet_delay_us}")
        _check_positive("timeout_s", self.timeout_s)


@dataclass(frozen=True)
class RadarPortOptions:
    """The radar's configuration UART (SDK demo firmware).

    Parameters
    ----------
    port : str
        Serial device, e.g. ``/dev/ttyACM0``.
    baud : int
        Baud rate.
    timeout_s : float
        How long to wait for each reply of the radar, s.
    """

    port: str
    baud: int = 115200
    timeout_s: float = 3.0

    def __post_init__(self) -> None:
        if not self.port.strip():
            raise ConfigError("port must be a serial device such as /dev/ttyACM0")
        _check_positive("baud", self.baud)
        _check_positive("timeout_s", self.timeout_s)


def check_board_reachable(host: str, board: tuple[str, int]) -> None:
    """Refuse a loopback ``host`` for a board that is not on loopback (nothing could
    reach it: the default 127.0.0.1 is for `mmphase replay` on this machine).

    Raises
    ------
    ConfigError
        ``host`` is a loopback address and ``board`` is not.
    """
    import ipaddress

    def loopback(text: str) -> bool:
        try:
            return ipaddress.ip_address(text).is_loopback
        except ValueError:
            return text == "localhost"

    if loopback(host) and not loopback(board[0]):
        raise ConfigError(
            f"the DCA1000 at {board[0]}:{board[1]} is not on loopback but the local address "
            f"is {host}: listen on this PC's address on the board's subnet, 192.168.33.30, "
            "or on 0.0.0.0 (--host)"
        )


def start_dca1000(config, control: ControlOptions, host: str):
    """Connect to the DCA1000, configure it for ``config`` and start recording.

    ``host`` is the local address the configuration socket binds to. Returns the client
    (:class:`~mmphase.live.control.DCA1000Client`) and the FPGA version text.
    """
    from mmphase.live.control import DCA1000Client, FpgaConfig, PacketConfig, parse_address

    board = parse_address(control.board, 4096)
    check_board_reachable(host, board)
    client = DCA1000Client(
        board,
        bind=(host, control.config_port),
        timeout_s=control.timeout_s,
    )
    try:
        version = client.start(
            FpgaConfig.for_radar(config), PacketConfig(delay_us=control.packet_delay_us)
        )
    except BaseException:
        client.close()
        raise
    return client, version


def open_radar(radar: RadarPortOptions, config_path: Path, *, warn: Message, note: Message):
    """A configured :class:`~mmphase.live.uart.RadarSession` (the config sent)."""
    from mmphase.live.uart import RadarSession

    session = RadarSession.from_args(
        radar.port, config_path, baud=radar.baud, timeout_s=radar.timeout_s, warn=warn
    )
    n = session.configure()
    note(f"radar on {radar.port}: {n} commands accepted")
    return session


class BenchSession:
    """A recording, the radar's UART and the mismatch check around a stream.

    ``open`` checks and creates the recording and configures the radar (before anything
    listens); ``started`` sends ``sensorStart`` (after the DCA1000 was started);
    ``watch`` passes frames through the mismatch check; ``stop_radar`` sends
    ``sensorStop``; ``close`` writes the last frames and closes the recording.
    """

    def __init__(
        self,
        recorder=None,
        radar=None,
        monitor=None,
        *,
        warn: Message = print_warning,
        note: Message = print_note,
    ) -> None:
        self.recorder = recorder
        self.radar = radar
        self.monitor = monitor
        self.warn = warn
        self.note = note
        self._watchdog: threading.Timer | None = None

    @classmethod
    def open(
        cls,
        config,
        config_path: Path,
        *,
        record: Path | None = None,
        radar: RadarPortOptions | None = None,
        max_frames: int | None = None,
        check: bool = True,
        warn: Message = print_warning,
        note: Message = print_note,
    ) -> BenchSession:
        """Create the recording ``record`` (None: none; checked by the caller with
        :func:`~mmphase.live.recorder.check_output_dir`) and configure the radar (None: not).
        """
        from mmphase.live.recorder import Recorder
        from mmphase.radar.mismatch import MismatchMonitor

        recorder = None
        if record is not None:
            recorder = Recorder(record, config, config_path, max_frames=max_frames, warn=warn)
        try:
            session = (
                None if radar is None else open_radar(radar, config_path, warn=warn, note=note)
            )
        except BaseException:
            if recorder is not None:
                recorder.close("failed")
            raise
        monitor = MismatchMonitor(config) if check else None
        return cls(recorder, session, monitor, warn=warn, note=note)

    def started(self, stream=None, silence_s: float = 5.0) -> None:
        """``sensorStart`` (with a radar); warn once if no packet comes then."""
        if self.radar is not None:
            self.radar.start()
            self.note("radar: sensorStart accepted")
        if stream is not None:

            def check() -> None:
                if not stream.assembler.stats.datagrams:
                    self.warn(
                        f"no packet on {stream.address[0]}:{stream.address[1]} within "
                        f"{silence_s:g} s: is the radar running (lvdsStreamCfg), the DCA1000 "
                        "recording (RECORD_START sent), UDP 4098 open in the firewall?"
                    )

            self._watchdog = threading.Timer(silence_s, check)
            self._watchdog.daemon = True
            self._watchdog.start()

    def watch(self, frames: Iterator[Any]) -> Iterator[Any]:
        """``frames``, passed through; the mismatch report is warned about once."""
        for frame in frames:
            if self.monitor is not None:
                tally = self.recorder.tally if self.recorder is not None else None
                report = self.monitor.feed(frame, tally)
                if report is not None and not report.ok:
                    self.warn(report.text())
            yield frame

    def stop_radar(self) -> None:
        """Stop the silence watchdog and send ``sensorStop`` (once)."""
        if self._watchdog is not None:
            self._watchdog.cancel()
        if self.radar is not None:
            radar, self.radar = self.radar, None
            radar.close()

    def close(self, stream=None, status: str = "complete") -> None:
        """Stop the radar, report the check, finish and close the recording."""
        self.stop_radar()
        if self.monitor is not None:
            tally = self.recorder.tally if self.recorder is not None else None
            report, self.monitor = self.monitor.finish(tally), None
            if report is not None:
                self.warn(report.text())
        if self.recorder is None:
            return
        if stream is not None:
            stream.stop()
            stream.assembler.flush(provisional=False)  # an unconfirmed burst: not recorded
        summary = self.recorder.close(status)
        self.recorder = None
        if summary.get("removed"):
            self.note(f"no frame arrived: {summary['out']} removed")
            return
        self.note(
            f"recorded {summary['frames']} frames ({summary['frames_incomplete']} incomplete) "
            f"into {summary['out']}"
        )
        if summary.get("frames_missing_at_end"):
            self.warn(
                f"{summary['frames_missing_at_end']} frames never arrived after the last "
                "one recorded: not written (frames_missing_at_end in recording.json)"
            )
