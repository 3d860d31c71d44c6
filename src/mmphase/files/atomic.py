"""Atomic writes that clean up by themselves.

A file is written to a temporary name beside the final one (:func:`temp_path`, registered
here) and moved into place with :func:`os.replace` when complete. :func:`atomic_path`
removes its temporary file on any exception by itself, so a library call (a notebook, a
Dask worker) leaves no ``*.tmp``; the command line also calls :func:`cleanup_temp_files`
on every exit path (success, error, Ctrl-C, SIGTERM). :class:`PendingFile` is the same for
a writer whose file stays open across calls (a table, a bag): it commits or discards
through :func:`atomic_path`.

Directories being built (:mod:`mmphase.files.dirs`) get their hidden temporary
directory here (:func:`temp_dir`, registered, removed by :func:`cleanup_temp_files` too).
:func:`blocked_signals` holds SIGINT, SIGTERM and SIGHUP back during a commit;
:func:`note_signal` lets a signal whose exception a library swallowed still stop every
later commit.

Examples
--------
>>> import tempfile, os
>>> d = tempfile.mkdtemp()
>>> with atomic_path(os.path.join(d, "out.txt")) as tmp:
...     _ = tmp.write_text("done\\n")
>>> sorted(os.listdir(d))
['out.txt']
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import signal
import threading
from collections.abc import Iterator
from pathlib import Path

__all__ = [
    "HELD_SIGNALS",
    "STDOUT",
    "PendingFile",
    "atomic_path",
    "blocked_signals",
    "check_signals",
    "cleanup_temp_files",
    "forget_temp_dir",
    "is_stdout",
    "named_error",
    "note_signal",
    "noted_signal",
    "temp_dir",
    "temp_path",
]

STDOUT = "-"
"""The output name that means standard output."""

_PENDING: set[Path] = set()
_PENDING_DIRS: set[Path] = set()
_SIGNALS: list[int] = []  # signals the command line's handlers saw (see note_signal)


def note_signal(signum: int | None) -> None:
    """Remember that a stopping signal arrived (``None`` forgets them all).

    The command line's handlers call it before they raise: should a library swallow the
    exception (an ``except BaseException`` during an import, a garbage-collector
    callback), no output is moved into place afterwards (:func:`check_signals`).
    """
    if signum is None:
        _SIGNALS.clear()
    else:
        _SIGNALS.append(int(signum))


def noted_signal() -> int | None:
    """The first signal :func:`note_signal` remembered, if any."""
    return _SIGNALS[0] if _SIGNALS else None


def check_signals() -> None:
    """Raise :class:`KeyboardInterrupt` when a stopping signal was noted (an output is
    then not committed)."""
    if _SIGNALS:
        raise KeyboardInterrupt(_SIGNALS[0])


def named_error(exc: OSError, path: str | os.PathLike[str], tmp: Path | None = None) -> OSError:
    """``exc`` naming ``path`` when it names no file (a failed ``write``: a full disk) or
    names a file inside ``tmp``, the directory being built for ``path``."""
    name = exc.filename
    if name is not None and tmp is not None:
        with contextlib.suppress(ValueError, TypeError):
            inside = Path(os.fsdecode(name))
            if inside.is_relative_to(tmp):
                name = os.fspath(Path(path) / inside.relative_to(tmp))
    if name is None:
        name = os.fspath(path)
    if name == exc.filename:
        return exc
    out = OSError(exc.errno, exc.strerror or str(exc), name)
    out.__cause__ = exc
    return out


def is_stdout(path: str | os.PathLike[str] | None) -> bool:
    """True when an output names standard output (``-``)."""
    return path is not None and os.fspath(path) == STDOUT


def temp_path(path: str | os.PathLike[str], suffix: str = ".tmp") -> Path:
    """The temporary name of an output (``PATH.tmp``), registered for clean-up."""
    out = Path(path)
    tmp = out.with_name(out.name + suffix)
    _PENDING.add(tmp)
    return tmp


def temp_dir(path: str | os.PathLike[str]) -> Path:
    """A new hidden directory beside ``path`` (``.NAME.PID-XXXXXXXX.tmp``, the usual mode),
    registered for :func:`cleanup_temp_files` (see :func:`forget_temp_dir`)."""
    out = Path(path)
    while True:
        tmp = out.parent / f".{out.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp"
        try:
            os.mkdir(tmp)
        except FileExistsError:  # pragma: no cover - 2**32 names
            continue
        _PENDING_DIRS.add(tmp)
        return tmp


def forget_temp_dir(tmp: Path, remove: bool = True) -> None:
    """Remove a :func:`temp_dir` (with what it holds) and its registration."""
    if remove:
        shutil.rmtree(tmp, ignore_errors=True)
    _PENDING_DIRS.discard(tmp)


def cleanup_temp_files() -> list[Path]:
    """Remove every registered temporary file and directory that still exists; returns
    those removed."""
    removed = []
    for tmp in list(_PENDING):
        with contextlib.suppress(OSError):
            if tmp.is_file() or tmp.is_symlink():
                tmp.unlink()
                removed.append(tmp)
        _PENDING.discard(tmp)
    for tmp in sorted(_PENDING_DIRS, key=lambda p: len(p.parts), reverse=True):
        if tmp.is_dir() and not tmp.is_symlink():
            shutil.rmtree(tmp, ignore_errors=True)
            removed.append(tmp)
        _PENDING_DIRS.discard(tmp)
    return removed


HELD_SIGNALS = frozenset(
    s for s in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", None)) if s is not None
)
"""The signals :func:`blocked_signals` holds back (delivered when it ends)."""


@contextlib.contextmanager
def blocked_signals() -> Iterator[None]:
    """Hold SIGINT, SIGTERM and SIGHUP back (delivered when the block ends).

    In the main thread their handlers are replaced by one that notes the signal (a signal
    sent to the process may be taken by any other thread, whose mask is not ours) and the
    noted ones are raised again afterwards; in every thread they are masked
    (:func:`signal.pthread_sigmask`).
    """
    noted: list[int] = []
    handlers = {}
    if threading.current_thread() is threading.main_thread():
        for signum in HELD_SIGNALS:
            if signal.getsignal(signum) is None:  # set outside Python: left alone
                continue
            with contextlib.suppress(ValueError, OSError):
                handlers[signum] = signal.signal(signum, lambda n, _frame: noted.append(n))
    mask = None
    if hasattr(signal, "pthread_sigmask"):
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, HELD_SIGNALS)
    try:
        yield
    finally:
        if mask is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        for signum, handler in handlers.items():
            signal.signal(signum, handler)
        for signum in dict.fromkeys(noted):
            signal.raise_signal(signum)


class PendingFile:
    """A file being written under a temporary name beside its final one (``PATH.tmp``,
    registered for :func:`cleanup_temp_files`): ``commit()`` moves it to ``path``,
    ``discard()`` removes it; each at most once (later calls do nothing).

    Parameters
    ----------
    path : path-like
        The final name.
    suffix : str
        Of the temporary name (``PATH.tmp``).

    Examples
    --------
    >>> import tempfile, os
    >>> d = tempfile.mkdtemp()
    >>> pending = PendingFile(os.path.join(d, "a.txt"))
    >>> _ = pending.tmp.write_text("x")
    >>> pending.discard()
    >>> os.listdir(d)
    []
    """

    def __init__(self, path: str | os.PathLike[str], suffix: str = ".tmp") -> None:
        self.path = Path(path)
        self.tmp: Path = temp_path(self.path, suffix)
        self.done = False  # True once committed or discarded

    def commit(self) -> None:
        """Move the temporary file to its final name (removed if that fails, or if a
        stopping signal was noted)."""
        if self.done:
            return
        try:
            check_signals()
            os.replace(self.tmp, self.path)
        except BaseException:
            self.discard()
            raise
        self.done = True
        _PENDING.discard(self.tmp)

    def discard(self) -> None:
        """Remove the temporary file."""
        if self.done:
            return
        self.done = True
        with contextlib.suppress(OSError):
            self.tmp.unlink()
        _PENDING.discard(self.tmp)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path; on success move it to ``path``, on any exception remove it."""
    pending = PendingFile(path, suffix)
    try:
        yield pending.tmp
    except OSError as exc:
        pending.discard()
        raise named_error(exc, path) from exc.__cause__
    except BaseException:
        pending.discard()
        raise
    pending.commit()
