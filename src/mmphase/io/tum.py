"""TUM trajectories (``timestamp tx ty tz qx qy qz qw``): the one reader and writer, yaw maths.

The TUM RGB-D benchmark's trajectory format, the one ``evo`` reads: one pose per line,
space (or comma) separated, time in seconds, position in metres, a unit quaternion
``qx qy qz qw``; ``#`` starts a comment (a whole line or the rest of one, as ``evo``
reads it). :func:`read_tum` reads every TUM file of the project (odometry, pose truth,
motion-capture truth) into a :class:`TumTrajectory`; :func:`tum_text` and
:func:`write_tum` write planar trajectories (a heading about z) and general 3-D
orientations, so that ``evo.tools.file_interface.read_tum_trajectory_file`` (and
``evo_ape`` / ``evo_rpe``) load them unchanged.

Examples
--------
>>> import numpy as np
>>> print(tum_text(np.array([0.0]), np.zeros((1, 3)), yaw_rad=np.array([0.0]), comment="h"),
...       end="")
# h
0.000000000 0.000000000 0.000000000 0.000000000 0 0 0.000000000000 1.000000000000
>>> print(tum_text(np.array([0.1]), np.array([[0.05, 0, 0]])), end="")
0.100000000 0.05 0 0 0 0 0 1
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mmphase.errors import DataError
from mmphase.files import atomic_path
from mmphase.io.csv_rows import check_times, read_text

__all__ = [
    "TumTrajectory",
    "quaternion_to_yaw",
    "read_tum",
    "tum_text",
    "write_tum",
    "yaw_to_quaternion",
]

UNIT_TOLERANCE = 1e-3
"""How far from 1 the norm of a quaternion read may be (written ones: 1e-6)."""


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


# ====================================================================== reader
@dataclass(frozen=True, eq=False)
class TumTrajectory:
    """Poses of a TUM file as written (times not re-based, quaternions not normalised).

    Parameters
    ----------
    time_s : ndarray, shape ``(n,)``
        Timestamps, s, finite and strictly increasing.
    position_m : ndarray, shape ``(n, 3)``
        Positions, m.
    quaternion_xyzw : ndarray, shape ``(n, 4)``
        Orientations ``(qx, qy, qz, qw)``, unit within :data:`UNIT_TOLERANCE`.
    source : str
        The file read (for messages).
    lines : ndarray of int, shape ``(n,)``
        The line of each pose in the file (from 1).
    """

    time_s: np.ndarray
    position_m: np.ndarray
    quaternion_xyzw: np.ndarray
    source: str = "<memory>"
    lines: np.ndarray | None = None

    @property
    def yaw_rad(self) -> np.ndarray:
        """Heading about z of each pose, unwrapped, rad, shape ``(n,)``."""
        return np.unwrap(quaternion_to_yaw(self.quaternion_xyzw))

    def planar(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(time_s, position_m, yaw_rad)``, as
        :func:`mmphase.odometry.integrate.end_point_error` takes a truth trajectory."""
        return self.time_s, self.position_m, self.yaw_rad


def _parse_lines(text: str, src: str) -> tuple[np.ndarray, np.ndarray]:
    """The poses of TUM text as rows of 8 numbers ``(n, 8)`` and their line numbers ``(n,)``."""
    rows, numbers = [], []
    for n, line in enumerate(text.splitlines(), 1):
        body = line.split("#", 1)[0].replace(",", " ").strip()
        if not body:
            continue
        cells = body.split()
        if len(cells) != 8:
            raise DataError(
                f"{src}:{n}: expected 'timestamp tx ty tz qx qy qz qw' (8 numbers), "
                f"got {line.strip()!r}"
            )
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            raise DataError(f"{src}:{n}: not a number in {body!r}") from None
        numbers.append(n)
    return np.asarray(rows, dtype=np.float64).reshape(-1, 8), np.asarray(numbers, dtype=int)


def _check_poses(time_s: np.ndarray, q: np.ndarray, src: str, lines: np.ndarray) -> None:
    """Finite, strictly increasing times and unit quaternions, or a DataError naming the line."""
    check_times(time_s, src, lines, "timestamp")
    norm = np.linalg.norm(q, axis=1)
    off = np.flatnonzero(~(np.abs(norm - 1) <= UNIT_TOLERANCE))
    if off.size:
        raise DataError(f"{src}:{lines[off[0]]}: quaternions must be unit (qx qy qz qw)")


def read_tum(path: str | os.PathLike[str]) -> TumTrajectory:
    """Read a TUM trajectory file as it is (times not re-based, nothing normalised).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    TumTrajectory
        At least one pose; the caller says if it needs more.

    Raises
    ------
    DataError
        A missing or unreadable file, a line without exactly 8 numbers, a cell that is not
        a number, a time that is not finite or does not increase, a quaternion off unit
        norm (each naming the file and line), or a file without poses.
    """
    p = Path(path)
    src = str(p)
    table, lines = _parse_lines(read_text(p, "trajectory file"), src)
    if not len(table):
        raise DataError(f"{src}: no trajectory lines")
    t, q = table[:, 0], table[:, 4:8]
    _check_poses(t, q, src, lines)
    return TumTrajectory(t, table[:, 1:4], q, src, lines)


# ====================================================================== writer
def _g(value: float) -> str:
    text = format(float(value), ".12g")
    return "0" if text == "-0" else text


def tum_text(
    time_s: np.ndarray,
    position_m: np.ndarray,
    quaternion_xyzw: np.ndarray | None = None,
    *,
    yaw_rad: np.ndarray | None = None,
    comment: str | None = None,
) -> str:
    """TUM text of a trajectory: planar (``yaw_rad``) or with 3-D orientations.

    Parameters
    ----------
    time_s : ndarray, shape ``(n,)``
        Seconds (9 decimals).
    position_m : ndarray, shape ``(n, 3)``
        Metres: 9 decimals with ``yaw_rad``, else 12 significant digits.
    quaternion_xyzw : ndarray, shape ``(n, 4)``, optional
        Unit quaternions ``(qx, qy, qz, qw)`` (12 significant digits); default the
        identity. Not with ``yaw_rad``.
    yaw_rad : ndarray, shape ``(n,)``, optional
        Heading about z, rad; written as ``0 0 sin(yaw/2) cos(yaw/2)`` (12 decimals).
    comment : str, optional
        Written first, each of its lines after ``"# "``.

    Returns
    -------
    str
        Newline-terminated lines.
    """
    if yaw_rad is not None and quaternion_xyzw is not None:
        raise ValueError("give quaternion_xyzw or yaw_rad, not both")
    lines = [f"# {line}" for line in (comment or "").splitlines()]
    n = len(time_s)
    _check_finite(time_s, position_m, quaternion_xyzw if yaw_rad is None else yaw_rad)
    if yaw_rad is not None:
        for k in range(n):
            x, y, z = position_m[k]
            half = 0.5 * float(yaw_rad[k])
            lines.append(
                f"{time_s[k]:.9f} {x:.9f} {y:.9f} {z:.9f} 0 0 "
                f"{math.sin(half):.12f} {math.cos(half):.12f}"
            )
    else:
        q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)) if quaternion_xyzw is None else quaternion_xyzw
        for k in range(n):
            cells = [f"{time_s[k]:.9f}"] + [_g(v) for v in position_m[k]] + [_g(v) for v in q[k]]
            lines.append(" ".join(cells))
    return "".join(line + "\n" for line in lines)


def _check_finite(time_s: Any, position_m: Any, orientation: Any) -> None:
    """A DataError naming the first pose whose time, position or orientation is not finite
    (TUM has no empty cell: such a pose is never written)."""
    n = len(time_s)
    arrays = [np.asarray(a, dtype=np.float64).reshape(n, -1)
              for a in (time_s, position_m, orientation) if a is not None]  # fmt: skip
    finite = np.all(np.concatenate([np.isfinite(a) for a in arrays], axis=1), axis=1)
    if not finite.all():
        k = int(np.argmin(finite))
        raise DataError(f"pose {k}: a TUM trajectory needs finite times, positions, quaternions")


def _checked_poses(
    path: Path,
    time_s: np.ndarray,
    position_m: np.ndarray,
    quaternion_xyzw: np.ndarray | None,
    yaw_rad: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """The poses as float arrays of matching shapes, finite, increasing, unit, or DataError."""
    t = np.asarray(time_s, dtype=np.float64).reshape(-1)
    n = t.size
    try:
        pos = np.asarray(position_m, dtype=np.float64).reshape(n, 3)
        q = None
        if quaternion_xyzw is not None:
            q = np.asarray(quaternion_xyzw, dtype=np.float64).reshape(n, 4)
        yaw = None if yaw_rad is None else np.asarray(yaw_rad, dtype=np.float64).reshape(n)
    except ValueError:
        raise DataError(f"{path}: positions must be (n, 3) and quaternions (n, 4)") from None
    orientation = [a for a in (q, yaw) if a is not None]
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(pos))
            and all(np.all(np.isfinite(a)) for a in orientation)):  # fmt: skip
        raise DataError(f"{path}: a TUM trajectory needs finite times, positions, quaternions")
    if n > 1 and np.any(np.diff(t) <= 0):
        raise DataError(f"{path}: TUM timestamps must increase")
    if q is not None and n and np.any(np.abs(np.linalg.norm(q, axis=1) - 1.0) > 1e-6):
        raise DataError(f"{path}: quaternions must have unit norm")
    return t, pos, q, yaw


def write_tum(
    path: str | os.PathLike[str],
    time_s: np.ndarray,
    position_m: np.ndarray,
    quaternion_xyzw: np.ndarray | None = None,
    *,
    yaw_rad: np.ndarray | None = None,
    comment: str | None = None,
) -> int:
    """Write :func:`tum_text` atomically (``PATH.tmp`` then renamed); returns the poses.

    Parameters
    ----------
    path : path-like
    time_s, position_m, quaternion_xyzw, yaw_rad, comment
        As :func:`tum_text`; times strictly increasing.

    Raises
    ------
    DataError
        Shapes that do not match, non-finite values, times that do not increase,
        quaternions off unit norm, an output path that is a directory or whose parent is
        missing, a failed write.
    """
    p = Path(path)
    t, pos, q, yaw = _checked_poses(p, time_s, position_m, quaternion_xyzw, yaw_rad)
    if p.is_dir():
        raise DataError(f"{p}: is a directory")
    if not p.parent.is_dir():
        raise DataError(f"{p}: the directory {p.parent} does not exist")
    text = tum_text(t, pos, q, yaw_rad=yaw, comment=comment)
    try:
        with atomic_path(p) as tmp:  # removed on any exception
            tmp.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise DataError(f"{p}: cannot write: {exc.strerror or exc}") from None
    return t.size
