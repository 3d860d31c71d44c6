"""TUM trajectories (``timestamp tx ty tz qx qy qz qw``), the format ``evo`` reads.

The TUM RGB-D benchmark's trajectory format: one pose per line, space separated,
timestamp in seconds, position in metres, orientation as a unit quaternion in the order
``qx qy qz qw``; lines starting with ``#`` are comments. :func:`write_tum` writes it so
that ``evo.tools.file_interface.read_tum_trajectory_file`` (and ``evo_ape`` /
``evo_rpe``) load it unchanged; :func:`mmphase.truth.motion_capture.read_tum` reads it back.

Examples
--------
>>> import numpy as np, tempfile, os
>>> path = os.path.join(tempfile.mkdtemp(), "traj.tum")
>>> write_tum(path, np.array([0.0, 0.1]), np.array([[0, 0, 0], [0.05, 0, 0]]))
2
>>> open(path).read().splitlines()[1]
'0.100000000 0.05 0 0 0 0 0 1'
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np

from mmphase.errors import DataError

__all__ = ["write_tum"]


def write_tum(
    path: str | os.PathLike[str],
    time_s: np.ndarray,
    position_m: np.ndarray,
    quaternion_xyzw: np.ndarray | None = None,
    *,
    comment: str | None = None,
) -> int:
    """Write a TUM trajectory atomically (``PATH.tmp`` then renamed); returns the poses.

    Parameters
    ----------
    path : path-like
    time_s : ndarray, shape ``(n,)``
        Strictly increasing seconds (written with 9 decimals: ns resolution).
    position_m : ndarray, shape ``(n, 3)``
    quaternion_xyzw : ndarray, shape ``(n, 4)``, optional
        Unit quaternions ``(qx, qy, qz, qw)``; default the identity.
    comment : str, optional
        Written as ``# comment`` first lines.

    Raises
    ------
    DataError
        Shapes that do not match, non-finite values, times that do not increase,
        quaternions off unit norm, an output path that is a directory or whose parent is
        missing.
    """
    t = np.asarray(time_s, dtype=np.float64).reshape(-1)
    n = t.size
    try:
        pos = np.asarray(position_m, dtype=np.float64).reshape(n, 3)
        q = (
            np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
            if quaternion_xyzw is None
            else np.asarray(quaternion_xyzw, dtype=np.float64).reshape(n, 4)
        )
    except ValueError:
        raise DataError(f"{path}: positions must be (n, 3) and quaternions (n, 4)") from None
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(pos)) and np.all(np.isfinite(q))):
        raise DataError(f"{path}: a TUM trajectory needs finite times, positions, quaternions")
    if n > 1 and np.any(np.diff(t) <= 0):
        raise DataError(f"{path}: TUM timestamps must increase")
    if n and np.any(np.abs(np.linalg.norm(q, axis=1) - 1.0) > 1e-6):
        raise DataError(f"{path}: quaternions must have unit norm")
    p = Path(path)
    if p.is_dir():
        raise DataError(f"{p}: is a directory")
    if not p.parent.is_dir():
        raise DataError(f"{p}: the directory {p.parent} does not exist")
    tmp = p.with_name(p.name + ".tmp")
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            for line in (comment or "").splitlines():
                fh.write(f"# {line}\n")
            for i in range(n):
                cells = [f"{t[i]:.9f}"] + [_g(v) for v in pos[i]] + [_g(v) for v in q[i]]
                fh.write(" ".join(cells) + "\n")
        os.replace(tmp, p)
    except OSError as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise DataError(f"{p}: cannot write: {exc.strerror or exc}") from None
    return n


def _g(value: float) -> str:
    text = format(float(value), ".12g")
    return "0" if text == "-0" else text
