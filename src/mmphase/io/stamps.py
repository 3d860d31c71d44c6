"""Time stamps of ROS output: radar time, or wall-clock time from a per-frame log.

Radar time is the frame start in seconds from the first frame (``time_s`` of the
estimate table). Wall-clock time needs a log that the recording tool writes beside the
capture: a CSV with a ``frame`` column (0-based, the estimate table's frame index) and
one wall-clock column, seconds or nanoseconds since the Unix epoch, named one of
:data:`WALLCLOCK_COLUMNS` (an empty cell: no time for that frame). Frames the log misses
get the neighbouring logged time moved by the frame period (linear interpolation between
logged frames). The stamps are the log's times as they are: a dataset's frame stamp, or
the arrival of a frame's last packet for a live recording.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mmphase.errors import DataError

__all__ = ["FRAME_TIME_FILES", "WALLCLOCK_COLUMNS", "find_frame_times", "wallclock_stamps"]

FRAME_TIME_FILES = ("frame_times.csv", "frames.csv", "frame_arrivals.csv", "arrival_times.csv")
"""File names looked for beside a recording, in this order (``frame_times.csv``: written
by ``mmphase dataset``; ``frames.csv``: the frame log of ``mmphase record``, whose
``arrival_unix_s`` is when the frame's last packet arrived)."""

WALLCLOCK_COLUMNS = {
    "unix_time_s": 1e9,
    "wallclock_s": 1e9,
    "wall_time_s": 1e9,
    "arrival_unix_s": 1e9,
    "unix_s": 1e9,
    "unix_time_ns": 1.0,
    "wallclock_ns": 1.0,
    "arrival_unix_ns": 1.0,
}
"""Accepted wall-clock column names -> factor to nanoseconds."""


def find_frame_times(recording: str | os.PathLike[str]) -> Path | None:
    """The per-frame wall-clock log beside ``recording`` (a file or its directory), or
    None."""
    p = Path(recording)
    d = p if p.is_dir() else p.parent
    for name in FRAME_TIME_FILES:
        if (d / name).is_file():
            return d / name
    return None


def read_frame_times(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """``(frame, unix_ns)`` of a per-frame wall-clock log, sorted by frame.

    Raises
    ------
    DataError
        Missing file, no ``frame`` or wall-clock column, malformed or duplicate cells,
        times that go backwards.
    """
    p = Path(path)
    try:
        fh = open(p, encoding="utf-8-sig", newline="")  # noqa: SIM115
    except OSError as exc:
        raise DataError(f"{p}: cannot read the frame-time log: {exc.strerror}") from None
    with fh:
        reader = csv.reader(line for line in fh if not line.lstrip().startswith("#"))
        header = [h.strip().lower() for h in next(reader, [])]
        if "frame" not in header:
            raise DataError(f"{p}: the frame-time log needs a 'frame' column")
        col = next((c for c in WALLCLOCK_COLUMNS if c in header), None)
        if col is None:
            raise DataError(f"{p}: no wall-clock column (one of {', '.join(WALLCLOCK_COLUMNS)})")
        fi, ti, scale = header.index("frame"), header.index(col), WALLCLOCK_COLUMNS[col]
        frames, times = [], []
        for n, cells in enumerate(reader, start=2):
            if not cells or not "".join(cells).strip():
                continue
            try:
                frame = int(cells[fi])
                if not cells[ti].strip():
                    continue  # no time for this frame (no packet reached it)
                t = float(cells[ti]) * scale
            except (ValueError, IndexError):
                raise DataError(f"{p}:{n}: malformed frame or time") from None
            frames.append(frame)
            if not math.isfinite(t) or t < 0:
                raise DataError(f"{p}:{n}: time {cells[ti]!r} is not a wall-clock time")
            times.append(t)
    if not frames:
        raise DataError(f"{p}: no frames in the frame-time log")
    f = np.asarray(frames, dtype=np.int64)
    order = np.argsort(f, kind="stable")
    f, t_all = f[order], np.asarray(times, dtype=np.float64)[order]
    if np.any(np.diff(f) == 0):
        raise DataError(f"{p}: frame {int(f[np.diff(f) == 0][0])} logged twice")
    if np.any(np.diff(t_all) < 0):
        raise DataError(f"{p}: wall-clock times go backwards")
    return f, t_all


def wallclock_stamps(
    path: str | os.PathLike[str], frame_period_s: float
) -> Callable[[int, float], int]:
    """``(frame, time_s) -> unix_ns`` from a per-frame wall-clock log.

    A logged frame gets its logged time; a frame between logged frames the linear
    interpolation; a frame before the first or after the last logged one the nearest
    logged time moved by ``frame_period_s`` per frame.
    """
    frames, times = read_frame_times(path)
    if not (math.isfinite(frame_period_s) and frame_period_s > 0):
        raise DataError(f"frame period {frame_period_s} s must be positive")
    lo, hi = int(frames[0]), int(frames[-1])

    def stamp(frame: int, time_s: float) -> int:
        if frame < lo:
            return round(times[0] - (lo - frame) * frame_period_s * 1e9)
        if frame > hi:
            return round(times[-1] + (frame - hi) * frame_period_s * 1e9)
        return round(float(np.interp(frame, frames, times)))

    return stamp
