"""Planar TUM trajectory text (``t x y z qx qy qz qw``): one parser, one writer, yaw maths.

The odometry, the pose truth and the simulator read and write the TUM RGB-D trajectory
format through this module: one pose per line, space (or comma) separated, time in
seconds, position in metres, a unit quaternion ``qx qy qz qw``; ``#`` starts a comment
(a whole line or the rest of one, as ``evo`` reads it). Checks that only some callers
need (how many poses, increasing time, unit quaternions) stay with the caller.
:mod:`mmphase.io.tum_write` writes general 3-D orientations for ``evo``;
:func:`mmphase.truth.motion_capture.read_tum` reads position-only files (4 columns and more).

Examples
--------
>>> import numpy as np
>>> print(tum_text(np.array([0.0]), np.zeros((1, 3)), np.array([0.0]), header="h"), end="")
# h
0.000000000 0.000000000 0.000000000 0.000000000 0 0 0.000000000000 1.000000000000
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from mmphase.errors import DataError

__all__ = ["quaternion_to_yaw", "read_tum", "tum_text", "yaw_to_quaternion"]


def yaw_to_quaternion(yaw_rad: np.ndarray) -> np.ndarray:
    """Quaternions of rotations about z.

    Parameters
    ----------
    yaw_rad : ndarray, shape ``(n,)``
        Counter-clockwise angle about z, rad.

    Returns
    -------
    ndarray, shape ``(n, 4)``
        ``(qx, qy, qz, qw) = (0, 0, sin(yaw/2), cos(yaw/2))``.
    """
    half = 0.5 * np.asarray(yaw_rad, dtype=np.float64).reshape(-1)
    zero = np.zeros_like(half)
    return np.stack([zero, zero, np.sin(half), np.cos(half)], axis=1)


def quaternion_to_yaw(quaternion_xyzw: np.ndarray) -> np.ndarray:
    """Heading about z of quaternions: the angle of the rotated x axis (not unwrapped).

    Parameters
    ----------
    quaternion_xyzw : ndarray, shape ``(n, 4)``
        Unit quaternions ``(qx, qy, qz, qw)``.

    Returns
    -------
    ndarray, shape ``(n,)``
        Yaw in ``(-pi, pi]``, rad.
    """
    q = np.asarray(quaternion_xyzw, dtype=np.float64)
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def tum_text(
    time_s: np.ndarray, position_m: np.ndarray, yaw_rad: np.ndarray, *, header: str
) -> str:
    """TUM text of a planar trajectory (a rotation about z by ``yaw_rad``).

    Parameters
    ----------
    time_s : ndarray, shape ``(n,)``
        Seconds (9 decimals).
    position_m : ndarray, shape ``(n, 3)``
        Metres (9 decimals).
    yaw_rad : ndarray, shape ``(n,)``
        Heading about z, rad; written as ``0 0 sin(yaw/2) cos(yaw/2)`` (12 decimals).
    header : str
        The first line, written after ``"# "``.

    Returns
    -------
    str
        ``n + 1`` newline-terminated lines.
    """
    lines = [f"# {header}"]
    for k in range(len(time_s)):
        x, y, z = position_m[k]
        half = 0.5 * float(yaw_rad[k])
        lines.append(
            f"{time_s[k]:.9f} {x:.9f} {y:.9f} {z:.9f} 0 0 "
            f"{math.sin(half):.12f} {math.cos(half):.12f}"
        )
    return "\n".join(lines) + "\n"


def read_tum(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Parse a TUM trajectory file as it is (times not re-based, nothing normalised).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    time_s : ndarray, shape ``(n,)``
        Timestamps, s, as written.
    position_m : ndarray, shape ``(n, 3)``
    quaternion_xyzw : ndarray, shape ``(n, 4)``

    Raises
    ------
    DataError
        A missing file, a line without exactly 8 numbers, or a cell that is not a number,
        naming the file and line. ``n`` may be 0: the caller says how many it needs.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DataError(f"{p}: trajectory file not found") from None
    rows = []
    for n, line in enumerate(text.splitlines(), 1):
        body = line.split("#", 1)[0].replace(",", " ").strip()
        if not body:
            continue
        cells = body.split()
        if len(cells) != 8:
            raise DataError(f"{p}:{n}: expected 't x y z qx qy qz qw' (8 numbers)")
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            raise DataError(f"{p}:{n}: not a number in {body!r}") from None
    a = np.asarray(rows, dtype=np.float64).reshape(-1, 8)
    return a[:, 0], a[:, 1:4], a[:, 4:8]
