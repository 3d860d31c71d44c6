"""The ``mmphase`` command line: thin wrappers that parse arguments and call the library.

Each command lives in its own module ``mmphase.cli.<name>`` with two functions:
``register(subparsers)`` adds its parser (cheap: no numpy at import), and ``run(args)``
does the work and returns the exit status. Heavy imports happen inside ``run`` so that
``mmphase --help`` and the start-up of every command stay fast.

User errors (:class:`mmphase.errors.MmphaseError`) become one line on stderr and exit
status 2; argparse errors are one line too (``mmphase CMD: error: argument --X: ...``) and
exit 2. SIGTERM is turned into an exception (exit 143) so that every ``finally`` block runs
and no temporary output file is left behind (:func:`mmphase.files.cleanup_temp_files`).
Python warnings (numpy, matplotlib) are printed as one ``warning:`` line each.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import signal
import sys
import threading
import warnings
from collections.abc import Sequence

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
    """SIGTERM, raised in the main thread so that clean-up runs (exit status 143)."""


class OneLineParser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line on stderr (exit status 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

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


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated()


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    text = " ".join(str(message).split())
    print(f"warning: {text}", file=sys.stderr if file is None else file)


@contextlib.contextmanager
def _process_guards():
    """SIGTERM as an exception and one-line warnings, restored afterwards."""
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    show = warnings.showwarning
    warnings.showwarning = _one_line_warning
    try:
        yield
    finally:
        warnings.showwarning = show
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def worded_error(exc: MmphaseError, args: argparse.Namespace) -> str:
    """A library error worded with the command's flags (its module's ``FLAGS``, if any)."""
    from mmphase.cli.common import COMMON_FLAGS, worded_as_flags

    module = sys.modules.get(getattr(args.run, "__module__", ""))
    flags = {**COMMON_FLAGS, **getattr(module, "FLAGS", {})}
    return worded_as_flags(str(exc), flags)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 2 user error, 130 interrupt,
    143 SIGTERM)."""
    from mmphase.files import cleanup_temp_files

    parser = build_parser()
    args = parser.parse_args(argv)  # a usage error: one line, SystemExit(2)
    with _process_guards():
        try:
            return int(args.run(args) or 0)
        except MmphaseError as exc:
            print(f"mmphase {args.command}: error: {worded_error(exc, args)}", file=sys.stderr)
            return 2
        except Terminated:
            print(f"mmphase {args.command}: terminated", file=sys.stderr)
            return 143
        except KeyboardInterrupt:
            print(f"mmphase {args.command}: interrupted", file=sys.stderr)
            return 130
        except BrokenPipeError:
            return 0
        except RecursionError:
            print(f"mmphase {args.command}: error: input nested too deeply", file=sys.stderr)
            return 2
        except MemoryError:
            print(
                f"mmphase {args.command}: error: out of memory (the input or the options "
                "ask for more than this machine has)",
                file=sys.stderr,
            )
            return 2
        finally:
            cleanup_temp_files()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
