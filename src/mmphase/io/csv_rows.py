"""CSV rows of a text file with their line numbers, and one-line errors naming the file."""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mmphase.errors import DataError
from mmphase.files.reading import MAX_TABLE_BYTES, read_bounded_text

__all__ = ["check_times", "csv_lines", "csv_rows", "read_csv_rows", "read_text"]


def read_text(path: Path, what: str = "file") -> str:
    """The text of a file (UTF-8, a BOM dropped); DataError naming the file and ``what`` it
    is (e.g. ``trajectory file``) when missing, unreadable, not a regular file, not UTF-8
    or larger than :data:`~mmphase.files.reading.MAX_TABLE_BYTES`."""
    return read_bounded_text(path, what, MAX_TABLE_BYTES, DataError)


def csv_lines(text: str, source: str) -> list[list[str]]:
    """``csv.reader`` rows; a malformed row (a cell over 128 kB, a NUL byte) is a DataError
    naming the line."""
    reader = csv.reader(io.StringIO(text))
    rows = []
    try:
        for row in reader:
            rows.append(row)
    except csv.Error as exc:
        raise DataError(f"{source}:{reader.line_num}: malformed CSV: {exc}") from None
    return rows


def csv_rows(
    text: str, *, comments: bool = True, source: str = "<text>"
) -> list[tuple[int, list[str]]]:
    """The rows of CSV ``text`` that have a non-blank cell, with their line numbers (from 1).

    With ``comments``, rows whose first cell starts with ``#`` are left out too.
    """
    rows = [(n + 1, r) for n, r in enumerate(csv_lines(text, source)) if any(c.strip() for c in r)]
    if comments:
        rows = [(n, r) for n, r in rows if not r[0].lstrip().startswith("#")]
    return rows


def read_csv_rows(path: Path, what: str) -> list[tuple[int, list[str]]]:
    """:func:`csv_rows` of a data file (estimates, IMU log); DataError naming the file and
    ``what`` it is when it is missing, unreadable or has no rows."""
    text = read_text(path, what)
    rows = csv_rows(text, source=str(path))
    if not rows:
        raise DataError(f"{path}: empty {what}")
    return rows


def check_times(
    time_s: np.ndarray, source: str, rows: Sequence[int] | np.ndarray, what: str
) -> None:
    """Times (or frame numbers) finite and strictly increasing, or a DataError naming the
    row of the first that is not (``rows``: the line number of each value)."""
    bad = np.flatnonzero(~np.isfinite(time_s))
    if bad.size:
        raise DataError(f"{source}:{rows[bad[0]]}: {what} is missing or not finite")
    step = np.diff(time_s)
    back = np.flatnonzero(step <= 0)
    if back.size:
        k = back[0] + 1
        word = "repeats" if step[back[0]] == 0 else "goes backwards"
        raise DataError(
            f"{source}:{rows[k]}: {what} {time_s[k]:g} {word} (previous {time_s[k - 1]:g}); "
            "sort the file by time"
        )
