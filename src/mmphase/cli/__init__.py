"""The ``mmphase`` command line: thin wrappers that parse arguments and call the library.

Each command lives in its own module ``mmphase.cli.<name>`` with two functions:
``register(subparsers)`` adds its parser (cheap: no numpy at import), and ``run(args)``
does the work and returns the exit status. Heavy imports happen inside ``run`` so that
``mmphase --help`` and the start-up of every command stay fast.

User errors (:class:`mmphase.errors.MmphaseError`) become one line on stderr and exit
status 2; argparse errors are one line too (``mmphase CMD: error: argument --X: ...``) and
exit 2. SIGTERM and SIGHUP are turned into an exception (exit 143 and 129) so that every
``finally`` block runs and no temporary output file or directory is left behind
(:func:`mmphase.files.cleanup_temp_files`). An ``OSError`` (a full disk, a file gone) is one
line with the path and the reason, exit 2. Python warnings (numpy, matplotlib) are printed
as one ``warning:`` line each. Every line goes through :func:`mmphase.files.text.printable`.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import gc
import importlib
import importlib.machinery
import os
import signal
import sys
import threading
import warnings
from collections.abc import Sequence
from types import FrameType

from mmphase import __version__
from mmphase.errors import MmphaseError

COMMANDS = (
    "info",
    "simulate",
    "estimate",
    "truth",
    "imu",
    "evaluate",
    "odometry",
    "demo",
    "stream",
    "replay",
    "dataset",
    "radar",
    "record",
    "calibrate",
    "batch",
    "simulate_campaign",
    "heatmap",
    "learned",
)


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised in the main thread so that clean-up runs (exit status
    128 + the signal's number: 143, 129)."""

    def __init__(self, signum: int = signal.SIGTERM) -> None:
        super().__init__(signum)
        self.signum = int(signum)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name


class OneLineParser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line on stderr (exit status 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        from mmphase.files.text import printable  # an argument may hold control characters

        self.exit(2, printable(f"{self.prog}: error: {message} (see {self.prog} --help)") + "\n")

    def _get_values(self, action, arg_strings):
        # Python < 3.12 drops the value of ``--opt=--`` and stores []: give "--" to the
        # option's type instead, which refuses it in one line like any other bad value
        if action.option_strings and action.nargs is None and arg_strings == ["--"]:
            value = self._get_value(action, "--")
            self._check_value(action, value)
            return value
        return super()._get_values(action, arg_strings)


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with one sub-parser per command of :data:`COMMANDS`."""
    parser = OneLineParser(
        prog="mmphase",
        description="Ego-velocity from the phase of static reflectors in raw TI mmWave "
        "radar captures (AWR1843 + DCA1000).",
    )
    parser.add_argument("--version", action="version", version=f"mmphase {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        module = importlib.import_module(f"mmphase.cli.{name}")
        module.register(subparsers)
    return parser


SIGNAL_AWARE = frozenset({"stream", "record", "replay"})
"""Commands that catch Ctrl-C and SIGTERM themselves and finish their outputs (a live
recording's summary): for the others a signal is noted as well as raised, so that an
exception a library swallows still stops the command (no output moved into place, exit
status 128 + the signal's number)."""

_NOTING = True


_EXTENSION_INIT = frozenset(
    getattr(importlib.machinery.ExtensionFileLoader, name).__code__
    for name in ("create_module", "exec_module")
)
"""The import machinery's frames around a compiled extension module's initialisation."""


def _swallowing(frame: FrameType | None) -> bool:
    """True when ``frame`` runs where an exception must not be raised: inside a
    garbage-collector callback or a ``__del__``, where Python prints an exception and
    drops it ("Exception ignored in ..."; JAX's ``_xla_gc_callback`` would swallow a
    SIGTERM there), or inside the initialisation of a compiled extension module, which
    an exception leaves half made (matplotlib's ``ft2font`` runs Python code as it
    starts: a SIGHUP there failed the import and aborted the interpreter at its exit)."""
    codes = {getattr(cb, "__code__", None) for cb in gc.callbacks} | _EXTENSION_INIT
    while frame is not None:
        if frame.f_code in codes or frame.f_code.co_name == "__del__":
            return True
        frame = frame.f_back
    return False


_DELIVERIES: list[threading.Timer] = []
_DELIVERY_LOCK = threading.Lock()
_DELIVERING = True  # False once the command ends: no signal is sent again after it


def _send_again(signum: int) -> None:
    with _DELIVERY_LOCK:
        if _DELIVERING:
            os.kill(os.getpid(), signum)


def _deliver_later(signum: int, delay_s: float = 0.005) -> None:
    """Send ``signum`` to this process again in a few milliseconds (from a thread, ended
    with the command by :func:`_end_deliveries`)."""
    timer = threading.Timer(delay_s, _send_again, (signum,))
    timer.daemon = True
    with _DELIVERY_LOCK:
        _DELIVERIES.append(timer)
    timer.start()


def _end_deliveries() -> None:
    """Cancel the sends not yet made and wait for the threads: none is left running into
    the interpreter's shutdown (where a daemon thread can abort the process)."""
    global _DELIVERING
    with _DELIVERY_LOCK:
        _DELIVERING = False
        timers = _DELIVERIES[:]
        _DELIVERIES.clear()
    for timer in timers:
        timer.cancel()
        timer.join(1.0)


def _on_signal(signum: int, frame: FrameType | None) -> None:
    """SIGINT as :class:`KeyboardInterrupt`, SIGTERM and SIGHUP as :class:`Terminated`;
    noted first, and sent again a moment later where an exception would be dropped."""
    from mmphase.files.atomic import note_signal

    if _NOTING:
        note_signal(signum)
    if _swallowing(frame):
        _deliver_later(signum)
        return
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise Terminated(signum)


TERMINATING = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n))
"""The signals :func:`main` turns into :class:`Terminated`."""


def _say(line: str, file=None) -> None:
    """Print one line to stderr with control characters escaped."""
    from mmphase.files.text import printable

    print(printable(line), file=sys.stderr if file is None else file)


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    text = " ".join(str(message).split())
    _say(f"warning: {text}", file)


@contextlib.contextmanager
def _process_guards(noting: bool = True):
    """SIGTERM and SIGHUP as an exception (and SIGINT, never dropped by a garbage-collector
    callback) and one-line warnings, restored afterwards."""
    from mmphase.files.atomic import note_signal

    global _NOTING, _DELIVERING
    _NOTING = noting
    note_signal(None)
    _DELIVERING = True
    previous = {}
    if threading.current_thread() is threading.main_thread():
        previous = {s: signal.signal(s, _on_signal) for s in TERMINATING}
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            previous[signal.SIGINT] = signal.signal(signal.SIGINT, _on_signal)
    show = warnings.showwarning
    warnings.showwarning = _one_line_warning
    try:
        yield
    finally:
        _end_deliveries()
        warnings.showwarning = show
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        note_signal(None)


OS_REASONS = {
    errno.ENOSPC: "no space left on device",
    errno.EDQUOT: "disk quota exceeded",
    errno.EFBIG: "file too large (a file-size limit)",
}
"""Reasons worded the same whatever the locale (the others are ``strerror``)."""


def os_error_line(exc: OSError, outputs: Sequence[object] = ()) -> str:
    """An ``OSError`` as one line: the path(s) and the reason (``strerror``); ``outputs``
    (the command's, as checked) stand for the path when the error names none."""
    reason = OS_REASONS.get(exc.errno or 0) or exc.strerror or str(exc) or type(exc).__name__
    reason = reason[:1].lower() + reason[1:]
    names = [os.fsdecode(f) for f in (exc.filename, exc.filename2) if f is not None]
    if names:
        return f"{' -> '.join(names)}: {reason}"
    if outputs:
        return f"writing {', '.join(str(p) for p in outputs)}: {reason}"
    return reason


def _stopped(prefix: str, signum: int | None) -> int:
    """Say how a signal stopped the command; its exit status (0 for no signal)."""
    if signum is None:
        return 0
    if signum == signal.SIGINT:
        _say(f"{prefix}: interrupted")
        return 130
    _say(f"{prefix}: terminated ({signal.Signals(signum).name})")
    return 128 + int(signum)


def _working_directory_gone() -> bool:
    try:
        os.getcwd()
    except FileNotFoundError:
        return True
    return False


def worded_error(exc: MmphaseError, args: argparse.Namespace) -> str:
    """A library error worded with the command's flags (its module's ``FLAGS``, if any)."""
    from mmphase.cli.common import COMMON_FLAGS, worded_as_flags

    module = sys.modules.get(getattr(args.run, "__module__", ""))
    flags = {**COMMON_FLAGS, **getattr(module, "FLAGS", {})}
    return worded_as_flags(str(exc), flags)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 2 user error, 130 interrupt,
    143 SIGTERM, 129 SIGHUP)."""
    from mmphase.files import cleanup_temp_files
    from mmphase.files.atomic import noted_signal
    from mmphase.files.checks import checked_outputs

    checked_outputs(forget=True)
    parser = build_parser()
    args = parser.parse_args(argv)  # a usage error: one line, SystemExit(2)
    prefix = f"mmphase {args.command}"
    if _working_directory_gone():
        _say(f"{prefix}: error: the working directory no longer exists; cd to one that does")
        return 2
    with _process_guards(noting=args.command not in SIGNAL_AWARE):
        try:
            status = int(args.run(args) or 0)
            return _stopped(prefix, noted_signal()) or status  # a signal a library swallowed
        except MmphaseError as exc:
            _say(f"{prefix}: error: {worded_error(exc, args)}")
            return 2
        except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM, SIGHUP
            signum = exc.signum if isinstance(exc, Terminated) else noted_signal()
            return _stopped(prefix, signum or signal.SIGINT)
        except BrokenPipeError:
            return 0
        except OSError as exc:  # a full disk, a file removed meanwhile, ...
            _say(f"{prefix}: error: {os_error_line(exc, checked_outputs())}")
            return 2
        except RecursionError:
            _say(f"{prefix}: error: input nested too deeply")
            return 2
        except MemoryError:
            _say(
                f"{prefix}: error: out of memory (the input or the options ask for more "
                "than this machine has)"
            )
            return 2
        finally:
            cleanup_temp_files()
            checked_outputs(forget=True)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
