"""The radar's UART CLI (mmWave SDK demo firmware): send a ``.cfg``, start and stop.

The SDK demo firmware reads one CLI command per line on its configuration UART
(typically ``/dev/ttyACM0`` at 115200 baud on an AWR1843BOOST), echoes it, prints ``Done``
when it was accepted or ``Error <code>`` when not, and then its prompt ``mmwDemo:/>``
(FORMATS.md section 9). An unknown command gets a line with ``not recognized``.

:func:`cfg_commands` turns a ``.cfg`` into the ``(line number, command)`` pairs to send
(comments and blank lines dropped; ``sensorStart`` held back, see there);
:func:`classify_reply` tells a finished reply from a partial one; :class:`RadarCli`
sends commands over a serial port and waits for each reply with a timeout.

What is not verified on hardware here: the exact wording of the firmware's messages
besides ``Done``, ``Error`` and the prompt (other SDK versions print ``Ignored: ...`` or
``Debug: ...`` lines first; they are kept in the reply and do not end it), and whether the
echo comes as typed or after the reply. The parser therefore does not depend on the echo
and ends a reply at the first ``Done`` / ``Error`` / ``not recognized`` line.

pyserial (the ``radar`` extra) is imported only when a port is opened.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mmphase.errors import ConfigError, StreamError
from mmphase.files.text import printable

PROMPT = "mmwDemo:/>"
"""The demo firmware's prompt (SDK 3.x xWR18xx out-of-box demo)."""

DEFAULT_BAUD = 115200
"""Baud rate of the configuration UART."""

DEFAULT_TIMEOUT_S = 3.0
"""How long to wait for the reply to one command, s."""

START_COMMAND = "sensorStart"
STOP_COMMAND = "sensorStop"

INSTALL_HINT = "the radar's UART needs pyserial: pip install 'mmphase[radar]'"


@dataclass
class Reply:
    """The firmware's answer to one command.

    Attributes
    ----------
    command : str
        The line sent.
    ok : bool
        ``Done`` came (and no error).
    lines : list of str
        Every line the firmware printed for it (echo and prompt excluded).
    error : str
        The error line (``Error -1``, ``... not recognized ...``); empty when ok.
    elapsed_s : float
        From the end of sending to the end of the reply, s.
    """

    command: str
    ok: bool
    lines: list[str] = field(default_factory=list)
    error: str = ""
    elapsed_s: float = 0.0


def cfg_commands(text: str, *, keep_start: bool = False) -> list[tuple[int, str]]:
    """The commands of a ``.cfg`` to send, with their 1-based line numbers.

    Parameters
    ----------
    text : str
        The ``.cfg`` text; ``%`` starts a comment (the rest of the line is not sent).
    keep_start : bool
        Keep ``sensorStart`` lines. By default they are left out: the DCA1000 must be
        recording before the radar starts (FORMATS.md section 3), so ``sensorStart`` is
        sent on its own (``mmphase radar start``, or by ``stream``/``record`` after the
        DCA1000 is started).

    Examples
    --------
    >>> cfg_commands("% a comment\\nsensorStop\\n\\nchannelCfg 15 5 0 % rx tx\\nsensorStart\\n")
    [(2, 'sensorStop'), (4, 'channelCfg 15 5 0')]
    """
    out = []
    for line_no, raw in enumerate(text.splitlines(), start=1):
        line = " ".join(raw.split("%", 1)[0].split())
        if not line:
            continue
        if not keep_start and line.split()[0] == START_COMMAND:
            continue
        out.append((line_no, line))
    return out


MAX_LINE_CHARS = 1024
"""The longest line read from the UART (a longer one is cut: bounded memory)."""
MAX_SHOWN_LINES = 8
MAX_SHOWN_CHARS = 160


def shown_lines(lines: list[str]) -> str:
    """The firmware's lines as one line of a message: the last :data:`MAX_SHOWN_LINES`, each
    cut to :data:`MAX_SHOWN_CHARS`, control characters escaped (ESC, BEL, form feed: the
    device's bytes never drive the terminal).

    Examples
    --------
    >>> shown_lines(["Error -1\x1b[2J", "\x07bell"])
    'Error -1\\\\x1b[2J | \\\\x07bell'
    """
    kept = lines[-MAX_SHOWN_LINES:]
    more = f"({len(lines) - len(kept)} more lines) ... " if len(lines) > len(kept) else ""
    cut = [ln if len(ln) <= MAX_SHOWN_CHARS else ln[:MAX_SHOWN_CHARS] + "..." for ln in kept]
    return more + " | ".join(printable(ln) for ln in cut)


def classify_reply(line: str) -> str | None:
    """``"done"``, ``"error"`` or None (not the end of a reply) for one printed line.

    Examples
    --------
    >>> [classify_reply(s) for s in ("Done", "Error -1", "'foo' is not recognized as a CLI "
    ...  "command", "Ignored: Sensor is already stopped", "mmwDemo:/>channelCfg 15 5 0")]
    ['done', 'error', 'error', None, None]
    """
    text = line.strip()
    if text.startswith(PROMPT):
        text = text[len(PROMPT) :].strip()
    if text == "Done" or text.startswith("Done "):
        return "done"
    if text.startswith("Error") or "not recognized" in text.lower():
        return "error"
    return None


def _serial_module() -> Any:
    try:
        import serial
    except ImportError:
        raise StreamError(INSTALL_HINT) from None
    return serial


class RadarCli:
    """A connection to the demo firmware's CLI over a serial port.

    Parameters
    ----------
    port : str or serial-like
        Device name (``/dev/ttyACM0``, ``COM3``) or an open pyserial-like object (with
        ``read``, ``write``, ``reset_input_buffer``, ``in_waiting``, ``close``).
    baud : int
        Baud rate (115200).
    timeout_s : float
        Largest wait for one reply, s.
    prompt_wait_s : float
        After ``Done``/``Error``, how long to wait for the prompt before the next command
        (the prompt is not required: a firmware that prints none only costs this much).

    Raises
    ------
    StreamError
        The port cannot be opened (absent, busy, no permission), or pyserial is missing.
    """

    def __init__(
        self,
        port: Any,
        baud: int = DEFAULT_BAUD,
        *,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        prompt_wait_s: float = 0.2,
    ) -> None:
        if not (timeout_s > 0 and timeout_s < 1e6):
            raise StreamError(f"the UART timeout must be > 0 s, got {timeout_s}")
        if int(baud) <= 0:
            raise StreamError(f"the baud rate must be > 0, got {baud}")
        self.timeout_s = float(timeout_s)
        self.prompt_wait_s = float(prompt_wait_s)
        self.transcript: list[str] = []
        """Everything printed by the firmware, line by line."""
        if isinstance(port, str):
            serial = _serial_module()
            self.name = port
            try:
                self.ser = serial.Serial(port, int(baud), timeout=0.05, write_timeout=1.0)
            except (serial.SerialException, OSError, ValueError) as exc:
                raise StreamError(f"cannot open the radar's UART {port}: {exc}") from None
        else:
            self.name = str(getattr(port, "name", port))
            self.ser = port
        self._buffer = ""

    # ------------------------------------------------------------------ I/O
    def _read_some(self) -> str:
        try:
            waiting = self.ser.in_waiting
            data = self.ser.read(waiting or 1)
        except Exception as exc:  # serial.SerialException, OSError (EIO on a vanished pty)
            raise StreamError(f"{self.name}: the radar's UART went away: {exc}") from None
        return data.decode("ascii", errors="replace") if data else ""

    def _write(self, text: str) -> None:
        try:
            self.ser.write(text.encode("ascii"))
            self.ser.flush()
        except Exception as exc:
            raise StreamError(
                f"{self.name}: the radar's UART went away (cannot write): {exc}"
            ) from None

    def _lines(self, deadline: float) -> Iterator[str]:
        """Complete lines as they come, until ``deadline`` (then returns)."""
        while True:
            while "\n" in self._buffer or "\r" in self._buffer:
                cut = min(i for i in (self._buffer.find("\n"), self._buffer.find("\r")) if i >= 0)
                line, self._buffer = self._buffer[:cut], self._buffer[cut + 1 :]
                if line.strip():
                    yield line
            if len(self._buffer) > MAX_LINE_CHARS:  # a device that never ends its line
                line, self._buffer = self._buffer[:MAX_LINE_CHARS], self._buffer[MAX_LINE_CHARS:]
                yield line
            if time.monotonic() >= deadline:
                return
            self._buffer += self._read_some()

    # ------------------------------------------------------------------ commands
    def send(self, command: str, *, timeout_s: float | None = None) -> Reply:
        """Send one command and wait for its ``Done`` or error.

        Raises
        ------
        StreamError
            No reply within the timeout (message names the command), or the port failed.
        """
        timeout = self.timeout_s if timeout_s is None else timeout_s
        with contextlib.suppress(Exception):
            self.ser.reset_input_buffer()
        self._buffer = ""
        self._write(command + "\n")
        start = time.monotonic()
        reply = Reply(command, False)
        for line in self._lines(start + timeout):
            self.transcript.append(line)
            text = line.strip()
            if text.startswith(PROMPT):
                text = text[len(PROMPT) :].strip()
            if not text or text == command:  # the echo
                continue
            kind = classify_reply(text)
            reply.lines.append(text)
            if kind is None:
                continue
            reply.ok = kind == "done"
            reply.error = "" if reply.ok else text
            reply.elapsed_s = time.monotonic() - start
            self._wait_prompt()
            return reply
        got = "; it printed: " + shown_lines(reply.lines) if reply.lines else " (silent)"
        raise StreamError(
            f"{self.name}: no reply to {command!r} within {timeout:g} s{got} "
            "(is this the configuration UART, at the right baud rate, with the demo firmware?)"
        )

    def _wait_prompt(self) -> None:
        deadline = time.monotonic() + self.prompt_wait_s
        while PROMPT not in self._buffer and time.monotonic() < deadline:
            self._buffer += self._read_some()
        self._buffer = ""

    def configure(self, text: str, source: str = "<cfg>") -> list[Reply]:
        """Send a ``.cfg`` line by line (see :func:`cfg_commands`), stopping at an error.

        Raises
        ------
        StreamError
            At the first command the firmware refuses, naming ``source:line``, the command
            and the firmware's message; or on a timeout (naming the line too).
        """
        replies = []
        for line_no, command in cfg_commands(text):
            try:
                reply = self.send(command)
            except StreamError as exc:
                raise StreamError(f"{source}:{line_no}: {exc}") from None
            replies.append(reply)
            if not reply.ok:
                raise StreamError(
                    f"{source}:{line_no}: the radar refused {command!r}: "
                    f"{shown_lines([reply.error])}"
                )
        return replies

    def start(self) -> Reply:
        """``sensorStart`` (raises StreamError when refused)."""
        return self._checked(START_COMMAND)

    def stop(self) -> Reply:
        """``sensorStop`` (raises StreamError when refused)."""
        return self._checked(STOP_COMMAND)

    def _checked(self, command: str) -> Reply:
        reply = self.send(command)
        if not reply.ok:
            raise StreamError(
                f"{self.name}: the radar refused {command!r}: {shown_lines([reply.error])}"
            )
        return reply

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.ser.close()

    def __enter__(self) -> RadarCli:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_sdk_cfg(path: str | Path, layout: str | None = None) -> tuple[str, Any]:
    """The text of an SDK ``.cfg`` and its :class:`RadarConfig`, checked by our parser.

    Raises
    ------
    ConfigError
        The file is missing, malformed, or not an SDK ``.cfg`` (a Studio JSON cannot be
        sent to the demo firmware).
    """
    from mmphase.files.reading import MAX_CONFIG_BYTES, read_bounded_text
    from mmphase.radar.load import load_config

    p = Path(path)
    config = load_config(p, layout=layout)  # every check before anything is sent
    text = read_bounded_text(p, "config file", MAX_CONFIG_BYTES, ConfigError)
    if text.lstrip().startswith("{"):
        raise ConfigError(
            f"{p}: a mmWave Studio JSON; the radar's UART takes an SDK .cfg (CLI commands)"
        )
    return text, config


class RadarSession:
    """Configure, start and (always) stop the radar around a stream or a recording.

    ``open()`` sends the ``.cfg`` (without ``sensorStart``); ``start()`` sends
    ``sensorStart``; ``close()`` sends ``sensorStop`` if it was started (errors then are
    warnings: the stream's own error or Ctrl-C matters more) and closes the port.
    """

    def __init__(self, cli: RadarCli, text: str, source: str, warn=None) -> None:
        self.cli = cli
        self.text = text
        self.source = source
        self.started = False
        self._warn = warn or (lambda message: None)

    @classmethod
    def from_args(cls, port: str, cfg_path: Path, *, baud: int, timeout_s: float, warn=None):
        text, _ = read_sdk_cfg(cfg_path)
        cli = RadarCli(port, baud, timeout_s=timeout_s)
        return cls(cli, text, str(cfg_path), warn=warn)

    def configure(self) -> int:
        """Send the configuration; the number of commands sent."""
        try:
            return len(self.cli.configure(self.text, self.source))
        except BaseException:
            self.cli.close()
            raise

    def start(self) -> None:
        self.started = True  # a refused start may still have started something: stop later
        self.cli.start()

    def close(self) -> None:
        try:
            if self.started:
                try:
                    self.cli.stop()
                except StreamError as exc:
                    self._warn(f"radar: {exc}")
        finally:
            self.cli.close()
