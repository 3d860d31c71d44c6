"""Atomic writes that clean up by themselves.

A file is written to a temporary name beside the final one (:func:`temp_path`, registered
here) and moved into place with :func:`os.replace` when complete. :func:`atomic_path`
removes its temporary file on any exception by itself, so a library call (a notebook, a
Dask worker) leaves no ``*.tmp``; the command line also calls :func:`cleanup_temp_files`
on every exit path (success, error, Ctrl-C, SIGTERM). :class:`PendingFile` is the same for
a writer whose file stays open across calls (a table, a bag): it commits or discards
through :func:`atomic_path`.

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
from collections.abc import Iterator
from pathlib import Path

__all__ = [
    "STDOUT",
    "PendingFile",
    "atomic_path",
    "cleanup_temp_files",
    "is_stdout",
    "temp_path",
]

STDOUT = "-"
"""The output name that means standard output."""

_PENDING: set[Path] = set()


def is_stdout(path: str | os.PathLike[str] | None) -> bool:
    """True when an output names standard output (``-``)."""
    return path is not None and os.fspath(path) == STDOUT


def temp_path(path: str | os.PathLike[str], suffix: str = ".tmp") -> Path:
    """The temporary name of an output (``PATH.tmp``), registered for clean-up."""
    out = Path(path)
    tmp = out.with_name(out.name + suffix)
    _PENDING.add(tmp)
    return tmp


def cleanup_temp_files() -> list[Path]:
    """Remove every registered temporary file that still exists; returns those removed."""
    removed = []
    for tmp in list(_PENDING):
        with contextlib.suppress(OSError):
            if tmp.is_file() or tmp.is_symlink():
                tmp.unlink()
                removed.append(tmp)
        _PENDING.discard(tmp)
    return removed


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
        """Move the temporary file to its final name (removed if that fails)."""
        if self.done:
            return
        try:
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
    except BaseException:
        pending.discard()
        raise
    pending.commit()
