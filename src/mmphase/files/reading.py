"""Input text files read with a bounded cost: regular files only, at most a size.

A configuration, scenario or table given by a user may be a FIFO (reading blocks forever),
a device (``/dev/zero`` never ends) or a file far larger than any real one. The readers
here look at the file before reading it (``stat``; it is opened with ``O_NONBLOCK`` so a
FIFO swapped in meanwhile cannot block either), refuse anything but a regular file and
read at most ``max_bytes`` + 1 bytes, in chunks.

Examples
--------
>>> import os, tempfile
>>> d = tempfile.mkdtemp(); p = os.path.join(d, "a.cfg")
>>> _ = open(p, "w").write("frameCfg 0 1 32 0 100 1 0\\n")
>>> read_bounded_text(p, "config", MAX_CONFIG_BYTES)
'frameCfg 0 1 32 0 100 1 0\\n'
>>> read_bounded_text("/dev/null", "config", MAX_CONFIG_BYTES)
Traceback (most recent call last):
...
mmphase.errors.DataError: /dev/null: cannot read config: a character device, not a regular file
"""

from __future__ import annotations

import os
import stat

from mmphase.errors import DataError, MmphaseError

__all__ = [
    "MAX_CONFIG_BYTES",
    "MAX_TABLE_BYTES",
    "decode_utf8",
    "read_bounded_bytes",
    "read_bounded_text",
    "regular_file_size",
]

MAX_CONFIG_BYTES = 4 << 20
"""Largest radar configuration or scenario file read, 4 MiB (real ones are 1-100 kB)."""

MAX_TABLE_BYTES = 1 << 30
"""Largest CSV/TUM/truth text file read, 1 GiB (a 1 h motion-capture export at 360 Hz
with 30 columns is about 0.3 GiB)."""

_CHUNK = 1 << 20

_KINDS = (
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _kind(mode: int) -> str:
    for test, name in _KINDS:
        if test(mode):
            return name
    return "not a file"


def _check_regular(path: str, what: str, mode: int, error: type[MmphaseError]) -> None:
    if stat.S_ISDIR(mode):
        raise error(f"{path}: cannot read {what}: is a directory")
    if not stat.S_ISREG(mode):
        raise error(f"{path}: cannot read {what}: {_kind(mode)}, not a regular file")


def regular_file_size(
    path: str | os.PathLike[str], what: str, error: type[MmphaseError] = DataError
) -> int:
    """The size of a regular file, bytes; the errors of :func:`read_bounded_bytes`."""
    name = os.fspath(path)
    try:
        info = os.stat(name)
    except FileNotFoundError:
        raise error(f"{name}: {what} not found") from None
    except OSError as exc:
        raise error(f"{name}: cannot read {what}: {exc.strerror}") from None
    _check_regular(name, what, info.st_mode, error)
    return info.st_size


def read_bounded_bytes(
    path: str | os.PathLike[str],
    what: str,
    max_bytes: int,
    error: type[MmphaseError] = DataError,
) -> bytes:
    """The bytes of a regular file of at most ``max_bytes``.

    Parameters
    ----------
    path : path-like
        The file.
    what : str
        What it is, for messages (``config file``, ``trajectory file``).
    max_bytes : int
        The largest size accepted.
    error : type
        The :class:`~mmphase.errors.MmphaseError` kind raised.

    Raises
    ------
    MmphaseError
        (of kind ``error``) missing, a directory, a FIFO/device/socket, larger than
        ``max_bytes`` or unreadable; one line naming the file.
    """
    name = os.fspath(path)
    try:
        _check_regular(name, what, os.stat(name).st_mode, error)
        fd = os.open(name, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0))
    except FileNotFoundError:
        raise error(f"{name}: {what} not found") from None
    except OSError as exc:
        raise error(f"{name}: cannot read {what}: {exc.strerror}") from None
    try:
        _check_regular(name, what, os.fstat(fd).st_mode, error)
        chunks: list[bytes] = []
        got = 0
        while got <= max_bytes:
            chunk = os.read(fd, min(_CHUNK, max_bytes + 1 - got))
            if not chunk:
                break
            chunks.append(chunk)
            got += len(chunk)
    except OSError as exc:
        raise error(f"{name}: cannot read {what}: {exc.strerror}") from None
    finally:
        os.close(fd)
    if got > max_bytes:
        raise error(f"{name}: {what} larger than {max_bytes >> 20} MiB; refused")
    return b"".join(chunks)


def decode_utf8(data: bytes, name: str, error: type[MmphaseError] = DataError) -> str:
    """UTF-8 text (a BOM dropped); an error naming the byte offset of the first bad byte."""
    bom = b"\xef\xbb\xbf"
    skip = len(bom) if data.startswith(bom) else 0
    try:
        return data[skip:].decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{name}: not UTF-8 text (byte offset {skip + exc.start})") from None


def read_bounded_text(
    path: str | os.PathLike[str],
    what: str,
    max_bytes: int,
    error: type[MmphaseError] = DataError,
) -> str:
    """:func:`read_bounded_bytes` decoded as UTF-8 (a BOM dropped).

    Raises
    ------
    MmphaseError
        As :func:`read_bounded_bytes`, and ``FILE: not UTF-8 text (byte offset N)``.
    """
    return decode_utf8(read_bounded_bytes(path, what, max_bytes, error), os.fspath(path), error)
