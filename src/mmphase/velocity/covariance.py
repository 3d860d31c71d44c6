"""The full covariance of a frame's motion estimate ``(vx, vy, vz, yaw rate)`` as table cells.

The estimate table carries each axis' standard deviation (``velocity_std_mps``,
``velocity_y_std_mps``, ``velocity_z_std_mps``, ``yaw_rate_std_rps``) and, for the planar
and 3-D motion models, the correlation coefficient of every pair of estimated axes
(:data:`CORRELATION_COLUMNS`, dimensionless, in ``[-1, 1]``; empty where either axis is not
estimated). Together they give the covariance ``C_ij = rho_ij s_i s_j``. The fit's
``(vx, vy[, vz])`` covariance is full (the reflectors' directions couple the axes), and a
diff-drive yaw rate is a linear function of ``(vx, vy)`` (``omega = vy / FWD`` for a
forward mount), so its correlations follow from the same covariance: for a forward mount
without lateral offset, ``corr(vy, omega) = 1`` and ``corr(vx, omega) = corr(vx, vy)``.

Readers turn the cells back into a symmetric positive semi-definite correlation matrix:
a missing or empty cell is 0, values are clipped to ``[-1, 1]`` and a set of cells that is
not jointly consistent (a table edited by hand, rounding of a singular matrix) is moved
to the nearest positive semi-definite matrix with unit diagonal (negative eigenvalues
set to zero).

Examples
--------
>>> import numpy as np
>>> cov = np.array([[4.0, 1.0], [1.0, 1.0]]) * 1e-6
>>> cells = correlation_cells(motion_covariance(cov))
>>> round(cells["velocity_xy_corr"], 6), bool(np.isnan(cells["velocity_x_yaw_rate_corr"]))
(0.5, True)
>>> r = correlation_matrix({"velocity_xy_corr": 0.5})
>>> r[:2, :2].tolist()
[[1.0, 0.5], [0.5, 1.0]]
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = [
    "AXES",
    "CORRELATION_COLUMNS",
    "STD_COLUMNS",
    "correlation_cells",
    "correlation_matrices",
    "correlation_matrix",
    "covariance_of",
    "motion_covariance",
    "nearest_correlation",
]

AXES = ("vx", "vy", "vz", "wz")
"""Axes of the motion covariance: the radar's velocity (REP 103 radar frame: x forward,
y left, z up), m/s, and its yaw rate (counter-clockwise), rad/s."""

STD_COLUMNS = ("velocity_std_mps", "velocity_y_std_mps", "velocity_z_std_mps", "yaw_rate_std_rps")
"""The estimate table's standard deviation of each of :data:`AXES`."""

CORRELATION_COLUMNS = {
    "velocity_xy_corr": (0, 1),
    "velocity_xz_corr": (0, 2),
    "velocity_yz_corr": (1, 2),
    "velocity_x_yaw_rate_corr": (0, 3),
    "velocity_y_yaw_rate_corr": (1, 3),
    "velocity_z_yaw_rate_corr": (2, 3),
}
"""Estimate-table column -> the pair of :data:`AXES` whose correlation it holds."""


_ROUNDING = 1e-12
"""Eigenvalues of a correlation matrix down to minus this are rounding, not a defect."""


def motion_covariance(
    covariance: np.ndarray, yaw_rate_gradient: np.ndarray | None = None
) -> np.ndarray:
    """Covariance over :data:`AXES` of a velocity fit and, optionally, a yaw rate that is a
    linear function of its horizontal velocity.

    Parameters
    ----------
    covariance : ndarray, shape ``(dims, dims)``
        Of ``(vx, vy[, vz])``, m^2/s^2 (``dims`` 1, 2 or 3).
    yaw_rate_gradient : ndarray, shape ``(2,)``, optional
        ``d omega / d(vx, vy)``, rad/m (a diff-drive platform's yaw rate from the
        no-side-slip constraint, see
        :func:`mmphase.velocity.motion.diff_drive_motion`); None: no yaw rate.

    Returns
    -------
    ndarray, shape ``(4, 4)``
        NaN in the rows and columns of axes that are not estimated.
    """
    c = np.asarray(covariance, dtype=np.float64)
    p = c.shape[0]
    out = np.full((4, 4), np.nan)
    out[:p, :p] = c
    if yaw_rate_gradient is not None and p >= 2:
        g = np.zeros(p)
        g[:2] = np.asarray(yaw_rate_gradient, dtype=np.float64).reshape(2)
        cross = c @ g
        out[:p, 3] = out[3, :p] = cross
        out[3, 3] = float(g @ c @ g)
    return out


def correlation_cells(covariance4: np.ndarray | None) -> dict[str, float]:
    """The :data:`CORRELATION_COLUMNS` cells of a covariance over :data:`AXES`.

    Parameters
    ----------
    covariance4 : ndarray, shape ``(4, 4)``, or None
        NaN for axes not estimated.

    Returns
    -------
    dict
        Column -> correlation in ``[-1, 1]``; NaN where either variance is unknown or zero.
    """
    out = dict.fromkeys(CORRELATION_COLUMNS, float("nan"))
    if covariance4 is None:
        return out
    c = np.asarray(covariance4, dtype=np.float64)
    for name, (i, j) in CORRELATION_COLUMNS.items():
        vi, vj, cij = c[i, i], c[j, j], c[i, j]
        if np.isfinite(vi) and np.isfinite(vj) and np.isfinite(cij) and vi > 0 and vj > 0:
            out[name] = float(np.clip(cij / np.sqrt(vi * vj), -1.0, 1.0))
    return out


def nearest_correlation(r: np.ndarray) -> np.ndarray:
    """Symmetric positive semi-definite matrices with unit diagonal near ``r``.

    Parameters
    ----------
    r : ndarray, shape ``(..., m, m)``
        Symmetric (symmetrised here), unit diagonal.

    Returns
    -------
    ndarray, shape ``(..., m, m)``
        ``r`` itself where it is positive semi-definite (eigenvalues down to ``-1e-12``,
        the rounding of a singular matrix, count as zero); otherwise its
        eigen-decomposition with the negative eigenvalues set to zero, rescaled to a unit
        diagonal.
    """
    r = np.asarray(r, dtype=np.float64)
    r = 0.5 * (r + np.swapaxes(r, -1, -2))
    # a singular matrix (a yaw rate that is a function of the velocity) has eigenvalues
    # of the order of the rounding error: positive semi-definite as it is
    bad = np.linalg.eigvalsh(r).min(axis=-1) < -_ROUNDING
    if not np.any(bad):
        return r
    w, v = np.linalg.eigh(r[bad])
    wb = np.maximum(w, 0.0)
    fixed = (v * wb[..., None, :]) @ np.swapaxes(v, -1, -2)
    d = np.sqrt(np.maximum(np.diagonal(fixed, axis1=-2, axis2=-1), 1e-300))
    fixed = fixed / d[..., :, None] / d[..., None, :]
    out = r.copy()
    out[bad] = 0.5 * (fixed + np.swapaxes(fixed, -1, -2))
    return out


def correlation_matrices(columns: Mapping[str, Any], n: int) -> np.ndarray:
    """Correlation matrices over :data:`AXES` of ``n`` table rows.

    Parameters
    ----------
    columns : mapping
        Column name -> values of shape ``(n,)`` (or a scalar); the
        :data:`CORRELATION_COLUMNS` present are used, missing ones and empty/NaN cells
        are 0.
    n : int

    Returns
    -------
    ndarray, shape ``(n, 4, 4)``
        Symmetric positive semi-definite, unit diagonal (:func:`nearest_correlation`).
    """
    r = np.repeat(np.eye(4)[None], n, axis=0)
    for name, (i, j) in CORRELATION_COLUMNS.items():
        if name not in columns or columns[name] is None:
            continue
        try:
            raw = np.asarray(columns[name], dtype=np.float64)
        except (TypeError, ValueError):
            continue
        values = np.clip(np.nan_to_num(np.broadcast_to(raw, (n,)), nan=0.0), -1.0, 1.0)
        r[:, i, j] = r[:, j, i] = values
    return nearest_correlation(r) if n else r


def correlation_matrix(row: Mapping[str, Any]) -> np.ndarray:
    """Correlation matrix ``(4, 4)`` over :data:`AXES` of one table row (see
    :func:`correlation_matrices`; a cell that is not a number counts as empty)."""
    r = np.eye(4)
    for name, (i, j) in CORRELATION_COLUMNS.items():
        try:
            value = float(row.get(name))  # type: ignore[arg-type]
        except (TypeError, ValueError):
            continue
        if math.isfinite(value):
            r[i, j] = r[j, i] = min(1.0, max(-1.0, value))
    return nearest_correlation(r)


def covariance_of(std: np.ndarray, correlation: np.ndarray) -> np.ndarray:
    """``C_ij = rho_ij s_i s_j``.

    Parameters
    ----------
    std : ndarray, shape ``(..., m)``
    correlation : ndarray, shape ``(..., m, m)``

    Returns
    -------
    ndarray, shape ``(..., m, m)``
        Exactly symmetric.
    """
    s = np.asarray(std, dtype=np.float64)
    c = np.asarray(correlation, dtype=np.float64) * (s[..., :, None] * s[..., None, :])
    return 0.5 * (c + np.swapaxes(c, -1, -2))  # exactly symmetric
