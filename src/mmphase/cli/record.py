"""``mmphase record``: write a DCA1000 stream to a recording directory as it arrives."""

from __future__ import annotations

import argparse
import math
import sys

from mmphase.cli.common import (
    add_config_argument,
    check_outputs,
    finite_float,
    load_config_from_args,
    output_path,
    positive_int,
)
from mmphase.cli.radar import add_radar_arguments, open_radar_session

EPILOG = """\
examples:
  mmphase record rec1 --config radar.cfg --seconds 10 --control --radar-port /dev/ttyACM0
  mmphase record rec2 --config radar.cfg --frames 100 --host 127.0.0.1 --data-port 4098
  mmphase estimate rec1 --out rec1.csv
"""

# options defined by `mmphase stream` and reused here as they are (one definition)
_NETWORK = ("host", "data_port", "timeout", "idle_exit", "rcvbuf")
_CONTROL = ("control", "board", "config_port", "packet_delay_us", "control_timeout")


def _stream_actions() -> dict[str, argparse.Action]:
    from mmphase.cli import stream

    parser = argparse.ArgumentParser(add_help=False)
    stream.register(parser.add_subparsers())
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {a.dest: a for a in sub.choices["stream"]._actions}


def add_stream_network_arguments(parser: argparse.ArgumentParser) -> None:
    """The network and DCA1000 control options of ``mmphase stream``, as it defines them."""
    actions = _stream_actions()
    net = parser.add_argument_group("network (as in `mmphase stream`)")
    for dest in _NETWORK:
        net._add_action(actions[dest])
    control = parser.add_argument_group("DCA1000 control (--control, as in `mmphase stream`)")
    for dest in _CONTROL:
        control._add_action(actions[dest])


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "record",
        help="record the raw DCA1000 stream to a directory `estimate` reads",
        description="Receive the DCA1000's raw ADC stream (UDP) and write it as it arrives "
        "into OUT_DIR: adc_data.bin (the board's byte order, lost bytes zero-filled), the "
        "config beside it (radar.cfg or radar.mmwave.json), frames.csv (per frame: arrival "
        "time UTC, bytes received and missing, packets lost/duplicated/reordered) and "
        "recording.json; flushed and fsynced every second. `mmphase estimate OUT_DIR` reads "
        "it. Checks within a few frames that the data fit the config. Says `listening on "
        "H:P` on stderr when ready; Ctrl-C stops it cleanly.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "out_dir", type=output_path, metavar="OUT_DIR", help="new or empty directory"
    )
    add_config_argument(parser)
    length = parser.add_mutually_exclusive_group()
    length.add_argument(
        "--frames",
        type=positive_int,
        default=None,
        metavar="N",
        help="stop after N frames (default: the config's number of frames; until Ctrl-C "
        "or --idle-exit when it is 0 = endless)",
    )
    length.add_argument(
        "--seconds",
        type=finite_float(min=0, max=1e9, min_exclusive=True),
        default=None,
        metavar="S",
        help="stop after S seconds of radar time (S / frame period frames, rounded up)",
    )
    parser.add_argument(
        "--no-check",
        action="store_true",
        help="do not check that the data fit the config (mmphase.radar.mismatch)",
    )
    add_stream_network_arguments(parser)
    add_radar_arguments(parser)
    parser.set_defaults(run=run)


def _warn(message: str) -> None:
    print(f"warning: {message}", file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    import json

    from mmphase.errors import StreamError
    from mmphase.live.loop import LiveStream
    from mmphase.live.recorder import check_output_dir

    check_outputs(args, [("OUT_DIR", args.out_dir)], [("--config", args.config)], ["OUT_DIR"])
    check_output_dir(args.out_dir, (args.config,))
    config = load_config_from_args(args)
    for warning in config.warnings():
        _warn(warning)
    if args.seconds is not None:
        max_frames = max(1, math.ceil(args.seconds / config.frame_period_s - 1e-9))
    else:
        max_frames = args.frames if args.frames is not None else (config.num_frames or None)
    args.record = args.out_dir
    bench = BenchSession.open(args, config, max_frames=max_frames, check=not args.no_check)
    recorder = bench.recorder
    status = "failed"
    client = stream = None
    dca_started = False
    try:
        stream = LiveStream(
            config,
            args.host,
            args.data_port,
            timeout_s=args.timeout,
            rcvbuf_bytes=args.rcvbuf,
            recorder=recorder,
            warn=_warn,
        )
        host, port = stream.address
        print(f"listening on {host}:{port}", file=sys.stderr, flush=True)
        stream.start()
        if args.control:
            client, version = start_dca1000(args, config)
            dca_started = True
            print(f"DCA1000 FPGA {version}: recording started", file=sys.stderr, flush=True)
        bench.started(stream)
        try:
            for _ in bench.watch(stream.frames(idle_exit_s=args.idle_exit)):
                if recorder.error is not None:
                    break
                if max_frames is not None and stream.assembler.stats.frames >= max_frames:
                    break
            status = "complete"
        except KeyboardInterrupt:
            status = "interrupted"
    finally:
        bench.stop_radar()
        if stream is not None:
            stream.stop()
        if client is not None:
            if dca_started:
                try:
                    client.record_stop()
                except StreamError as exc:
                    _warn(str(exc))
            client.close()
        if stream is not None:
            stream.close()
        bench.close(stream, status)
    print("stream stats: " + json.dumps(stream.stats()), file=sys.stderr)
    if status == "interrupted":
        print("mmphase record: interrupted", file=sys.stderr)
    return 0


def start_dca1000(args: argparse.Namespace, config):
    """Connect to the DCA1000 (``--board``), configure it and start recording.

    Returns the client and the FPGA version text.
    """
    from mmphase.live.control import DCA1000Client, FpgaConfig, PacketConfig, parse_address

    client = DCA1000Client(
        parse_address(args.board, 4096),
        bind=(args.host, args.config_port),
        timeout_s=args.control_timeout,
    )
    try:
        version = client.start(
            FpgaConfig.for_radar(config), PacketConfig(delay_us=args.packet_delay_us)
        )
    except BaseException:
        client.close()
        raise
    return client, version


def add_record_argument(parser: argparse.ArgumentParser) -> None:
    """``--record OUT_DIR`` (for ``mmphase stream``)."""
    parser.add_argument(
        "--record",
        type=output_path,
        default=None,
        metavar="OUT_DIR",
        help="also write the raw stream into OUT_DIR as `mmphase record` does",
    )


class BenchSession:
    """What ``stream`` adds with ``--record``, ``--radar-port`` and the mismatch check.

    ``open`` checks and creates the recording and configures the radar (before anything
    listens); ``started`` sends ``sensorStart`` (after the DCA1000 was started);
    ``watch`` passes frames through the mismatch check; ``stop_radar`` sends
    ``sensorStop``; ``close`` writes the last frames and closes the recording.
    """

    def __init__(self, recorder=None, radar=None, monitor=None) -> None:
        self.recorder = recorder
        self.radar = radar
        self.monitor = monitor

    @classmethod
    def open(
        cls, args: argparse.Namespace, config, *, max_frames=None, check: bool = True
    ) -> BenchSession:
        from mmphase.live.recorder import Recorder, check_output_dir
        from mmphase.radar.mismatch import MismatchMonitor

        out = getattr(args, "record", None)
        recorder = None
        if out is not None:
            check_output_dir(out, (args.config, getattr(args, "out", None)))
            recorder = Recorder(out, config, args.config, max_frames=max_frames, warn=_warn)
        try:
            radar = open_radar_session(args, warn=_warn)
        except BaseException:
            if recorder is not None:
                recorder.close("failed")
            raise
        return cls(recorder, radar, MismatchMonitor(config) if check else None)

    def started(self, stream=None, silence_s: float = 5.0) -> None:
        """``sensorStart`` (with ``--radar-port``); warn once if no packet comes then."""
        if self.radar is not None:
            self.radar.start()
            print("radar: sensorStart accepted", file=sys.stderr, flush=True)
        if stream is not None:
            import threading

            def check() -> None:
                if not stream.assembler.stats.datagrams:
                    _warn(
                        f"no packet on {stream.address[0]}:{stream.address[1]} within "
                        f"{silence_s:g} s: is the radar running (lvdsStreamCfg), the DCA1000 "
                        "recording (--control), UDP 4098 open in the firewall?"
                    )

            self._watchdog = threading.Timer(silence_s, check)
            self._watchdog.daemon = True
            self._watchdog.start()

    _watchdog = None

    def watch(self, frames):
        """``frames``, passed through; the mismatch report is warned about once."""
        for frame in frames:
            if self.monitor is not None:
                tally = self.recorder.tally if self.recorder is not None else None
                report = self.monitor.feed(frame, tally)
                if report is not None and not report.ok:
                    _warn(report.text())
            yield frame

    def stop_radar(self) -> None:
        if self._watchdog is not None:
            self._watchdog.cancel()
        if self.radar is not None:
            radar, self.radar = self.radar, None
            radar.close()

    def close(self, stream=None, status: str = "complete") -> None:
        self.stop_radar()
        if self.monitor is not None:
            tally = self.recorder.tally if self.recorder is not None else None
            report, self.monitor = self.monitor.finish(tally), None
            if report is not None:
                _warn(report.text())
        if self.recorder is None:
            return
        if stream is not None:
            stream.stop()
            stream.assembler.flush()
        summary = self.recorder.close(status)
        self.recorder = None
        print(
            f"recorded {summary['frames']} frames ({summary['frames_incomplete']} incomplete) "
            f"into {summary['out']}",
            file=sys.stderr,
        )
