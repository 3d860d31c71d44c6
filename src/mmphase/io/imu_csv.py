"""IMU logs as CSV: the reader of the ``imu.csv`` of :mod:`mmphase.sim` and its column
aliases (``time_s,ax_mps2,ay_mps2,az_mps2,gx_radps,gy_radps,gz_radps``; x forward, y left,
z up; the accelerometer reads specific force, +9.81 on z at rest)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from mmphase.errors import DataError
from mmphase.io.csv_rows import read_csv_rows
from mmphase.velocity.imu import STANDARD_GRAVITY, ImuLog

__all__ = ["read_imu_csv"]

_TIME = {
    "time_s": 1.0,
    "t": 1.0,
    "time": 1.0,
    "timestamp": 1.0,
    "timestamp_s": 1.0,
    "t_s": 1.0,
    "time_ms": 1e-3,
    "timestamp_ms": 1e-3,
    "t_ms": 1e-3,
    "time_us": 1e-6,
    "timestamp_us": 1e-6,
}


def _aliases(prefix: str, axis: str, units: dict[str, float]) -> dict[str, float]:
    out = {}
    for stem in (f"{prefix}{axis}", f"{prefix}_{axis}"):
        for suffix, scale in units.items():
            out[stem + suffix] = scale
    return out


_ACCEL_UNITS = {"": 1.0, "_mps2": 1.0, "_ms2": 1.0, "_m_s2": 1.0, "_g": STANDARD_GRAVITY}
_GYRO_UNITS = {
    "": 1.0,
    "_radps": 1.0,
    "_rad_s": 1.0,
    "_rads": 1.0,
    "_dps": math.pi / 180,
    "_degps": math.pi / 180,
    "_deg_s": math.pi / 180,
}
_ACCEL = {
    a: {
        **_aliases("a", a, _ACCEL_UNITS),
        **_aliases("acc", a, _ACCEL_UNITS),
        **_aliases("accel", a, _ACCEL_UNITS),
    }
    for a in "xyz"
}
_GYRO = {
    a: {
        **_aliases("g", a, _GYRO_UNITS),
        **_aliases("gyr", a, _GYRO_UNITS),
        **_aliases("gyro", a, _GYRO_UNITS),
        **_aliases("w", a, _GYRO_UNITS),
    }
    for a in "xyz"
}


def _find(header: list[str], names: dict[str, float], what: str, src: str) -> tuple[int, float]:
    for k, name in enumerate(header):
        if name in names:
            return k, names[name]
    raise DataError(f"{src}:1: no {what} column (expected e.g. {next(iter(names))})")


def read_imu_csv(path: str | os.PathLike[str]) -> ImuLog:
    """Read an IMU CSV log.

    Columns (case-insensitive, any order, extra columns ignored): time ``time_s`` (or
    ``t``, ``time``, ``timestamp``; ``time_ms``/``timestamp_ms``, ``time_us`` are
    scaled), accelerometer ``ax_mps2`` (or ``ax``, ``acc_x``, ``accel_x``; a ``_g``
    suffix means g), gyro ``gx_radps`` (or ``gx``, ``gyro_x``, ``gyr_x``, ``wx``; a
    ``_dps``/``_degps`` suffix means deg/s). Units without a suffix: m/s^2 and rad/s.

    Raises
    ------
    DataError
        Missing columns, a non-numeric or missing cell, times that do not increase (the
        message names the file and line).
    """
    p = Path(path)
    src = str(p)
    rows = read_csv_rows(p, "IMU file")
    header = [c.strip().lower() for c in rows[0][1]]
    cols = [_find(header, _TIME, "time", src)]
    cols += [_find(header, _ACCEL[a], f"accelerometer {a}", src) for a in "xyz"]
    cols += [_find(header, _GYRO[a], f"gyro {a}", src) for a in "xyz"]
    data = np.empty((len(rows) - 1, 7))
    for r, (n, row) in enumerate(rows[1:]):
        for c, (k, scale) in enumerate(cols):
            cell = row[k].strip() if k < len(row) else ""
            try:
                data[r, c] = float(cell) * scale
            except ValueError:
                what = header[k]
                raise DataError(
                    f"{src}:{n}: {what} {cell!r} is not a number"
                    if cell
                    else f"{src}:{n}: {what} is missing"
                ) from None
            if not math.isfinite(data[r, c]):
                raise DataError(f"{src}:{n}: {header[k]} is not finite")
    if data.shape[0] < 10:
        raise DataError(f"{src}: only {data.shape[0]} IMU samples")
    back = np.flatnonzero(np.diff(data[:, 0]) <= 0)
    if back.size:
        n = rows[back[0] + 2][0]
        raise DataError(f"{src}:{n}: time does not increase; sort the log by time")
    return ImuLog(data[:, 0], data[:, 1:4], data[:, 4:7], src)
