"""The estimate table's column schema for each motion model.

Examples
--------
>>> estimate_columns("forward")
('frame', 'time_s', 'velocity_mps', 'velocity_std_mps', 'n_reflectors', 'status')
"""

from __future__ import annotations

from mmphase.errors import DataError

__all__ = [
    "ESTIMATE_COLUMNS",
    "PLANAR_COLUMNS",
    "PLANAR_CORRELATION_COLUMNS",
    "VERTICAL_COLUMNS",
    "VERTICAL_CORRELATION_COLUMNS",
    "estimate_columns",
]

ESTIMATE_COLUMNS = (
    "frame",
    "time_s",
    "velocity_mps",
    "velocity_std_mps",
    "n_reflectors",
    "status",
)
"""Columns of an estimate table, in order."""

PLANAR_COLUMNS = (
    "velocity_y_mps",
    "velocity_y_std_mps",
    "yaw_rate_rps",
    "yaw_rate_std_rps",
)
"""Columns added by a planar motion model (``estimate --motion planar``): the radar's
lateral velocity (REP 103: y left) and the yaw rate (counter-clockwise; empty where the
platform model does not observe it)."""

VERTICAL_COLUMNS = ("velocity_z_mps", "velocity_z_std_mps")
"""Columns added by the 3-D motion model (``estimate --motion 3d``): z up."""

PLANAR_CORRELATION_COLUMNS = (
    "velocity_xy_corr",
    "velocity_x_yaw_rate_corr",
    "velocity_y_yaw_rate_corr",
)
"""Correlation coefficients (dimensionless, -1..1) of the planar fit: ``vx`` with ``vy``,
and the yaw rate with ``vx`` and ``vy`` (empty unless the platform model observes the yaw
rate); with the standard deviations they give the full covariance
(:mod:`mmphase.velocity.covariance`)."""

VERTICAL_CORRELATION_COLUMNS = (
    "velocity_xz_corr",
    "velocity_yz_corr",
    "velocity_z_yaw_rate_corr",
)
"""Correlation coefficients the 3-D motion model adds: ``vz`` with ``vx``, ``vy`` and the
yaw rate."""


def estimate_columns(motion: str = "forward") -> tuple[str, ...]:
    """Columns of an estimate table for a motion model.

    Parameters
    ----------
    motion : {"forward", "planar", "3d"}

    Returns
    -------
    tuple of str
        :data:`ESTIMATE_COLUMNS`, then :data:`PLANAR_COLUMNS` (planar and 3d), then
        :data:`VERTICAL_COLUMNS` (3d), then :data:`PLANAR_CORRELATION_COLUMNS` (planar
        and 3d) and :data:`VERTICAL_CORRELATION_COLUMNS` (3d).

    Examples
    --------
    >>> estimate_columns("planar")[6:10]
    ('velocity_y_mps', 'velocity_y_std_mps', 'yaw_rate_rps', 'yaw_rate_std_rps')
    >>> estimate_columns("planar")[10:]
    ('velocity_xy_corr', 'velocity_x_yaw_rate_corr', 'velocity_y_yaw_rate_corr')
    """
    if motion == "forward":
        return ESTIMATE_COLUMNS
    if motion == "planar":
        return ESTIMATE_COLUMNS + PLANAR_COLUMNS + PLANAR_CORRELATION_COLUMNS
    if motion == "3d":
        return (
            ESTIMATE_COLUMNS
            + PLANAR_COLUMNS
            + VERTICAL_COLUMNS
            + PLANAR_CORRELATION_COLUMNS
            + VERTICAL_CORRELATION_COLUMNS
        )
    raise DataError(f"unknown motion model {motion!r}: use forward, planar or 3d")
