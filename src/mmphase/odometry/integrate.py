"""Radar odometry: per-frame ego-velocity (and yaw rate) integrated into a trajectory.

Conventions (REP 103): the trajectory is the pose of the radar frame (x forward along
the boresight, y left, z up, yaw counter-clockwise seen from above) relative to its pose
at the first frame (origin there, heading 0), on the radar clock. The per-frame velocity
is the radar's velocity in its own (moving) frame, as ``mmphase estimate`` writes it:
``velocity_mps`` (= vx, forward), ``velocity_y_mps`` (vy, left), ``velocity_z_mps`` (vz,
up), ``yaw_rate_rps``, each with a ``*_std_*`` column.

Model. The velocities and the yaw rate are samples at each frame's sample time (its
start, or the middle of its active chirps when the waveform is known), linear in between
and constant beyond the first and last sample. The heading is the integral of the yaw
rate (from the estimate, from an IMU's gyro with its bias taken from the still start, or
from the no-side-slip constraint of a differential-drive platform); the position is the
integral of ``R(yaw) v``, both on a fine grid (``substeps`` per frame). Frames without
an estimate are bridged by the same linear interpolation and counted.

Uncertainty. The state ``(x, y, z, yaw[, gyro bias])`` covariance is propagated with the
linearised motion model, frame by frame: each frame's velocity and yaw-rate errors (their
``*_std`` columns, correlated as the estimate's ``*_corr`` columns say, independent when
it has none) act over one frame interval; a diff-drive heading from the constraint
shares the velocity's errors; with an IMU the heading gets the gyro's angle random walk
and the bias uncertainty of the still period. ``position_std_m`` (the square root of the
trace of the horizontal position covariance) is the drift estimate.

Examples
--------
>>> import numpy as np
>>> n = 11
>>> v = FrameVelocities(frame=np.arange(n), time_s=0.1 * np.arange(n),
...     vx=np.full(n, 0.5), vy=np.zeros(n), vz=np.zeros(n), yaw_rate=np.zeros(n))
>>> odo = integrate(v)
>>> round(float(odo.position[-1, 0]), 6), odo.n_bridged
(0.5, 0)
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mmphase.errors import DataError, MmphaseError
from mmphase.radar.mount import Mount

ODOMETRY_COLUMNS = (
    "frame",
    "time_s",
    "x_m",
    "y_m",
    "z_m",
    "yaw_rad",
    "qx",
    "qy",
    "qz",
    "qw",
    "x_std_m",
    "y_std_m",
    "z_std_m",
    "yaw_std_rad",
    "xy_cov_m2",
    "position_std_m",
    "bridged",
)
"""Columns of the odometry table (CSV, JSON Lines, Parquet)."""

YAW_SOURCES = ("estimate", "imu", "diff-drive", "none")

MAX_SPEED_MPS = 200.0
"""A velocity component (or its std) beyond this, m/s, is no measurement of a platform the
radar rides on: :func:`integrate` takes the frame as one without an estimate (bridged)."""

MAX_YAW_RATE_RPS = 50.0
"""The same bound for the yaw rate (and its std), rad/s (about 8 turns a second)."""

MAX_TIME_S = 1e12
"""Frame times beyond +-this, s, are refused (no clock; the products with them overflow)."""


# ====================================================================== inputs
@dataclass(frozen=True, eq=False)
class FrameVelocities:
    """Per-frame radar velocity in the radar's own frame (REP 103), NaN = no estimate.

    Parameters
    ----------
    frame : ndarray of int, shape (F,)
        Increasing frame numbers.
    time_s : ndarray, shape (F,)
        Frame start times, radar clock, s.
    vx, vy, vz : ndarray, shape (F,)
        Forward, leftward, upward velocity, m/s.
    yaw_rate : ndarray, shape (F,)
        Yaw rate, rad/s (counter-clockwise), NaN where not observed.
    vx_std, vy_std, vz_std, yaw_rate_std : ndarray, shape (F,)
        One-sigma uncertainties (NaN where unknown).
    has_vy, has_vz, has_yaw_rate : bool
        Whether the source had those columns.
    source : str
    correlation : ndarray, shape (F, 4, 4), optional
        Correlation of ``(vx, vy, vz, yaw rate)`` per frame (the estimate's
        ``velocity_xy_corr``, ... columns, :mod:`mmphase.velocity.covariance`); default
        none (independent). Used in the propagated pose covariance and carried into the
        ROS twist of ``odometry --out X.mcap``.
    """

    frame: np.ndarray
    time_s: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    vz: np.ndarray
    yaw_rate: np.ndarray
    vx_std: np.ndarray | None = None
    vy_std: np.ndarray | None = None
    vz_std: np.ndarray | None = None
    yaw_rate_std: np.ndarray | None = None
    has_vy: bool = True
    has_vz: bool = True
    has_yaw_rate: bool = True
    source: str = "<memory>"
    correlation: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.frame)
        if self.correlation is not None:
            corr = np.asarray(self.correlation, dtype=float)
            if corr.shape != (n, 4, 4):
                raise DataError(
                    f"{self.source}: correlation has {corr.shape}, expected ({n}, 4, 4)"
                )
            object.__setattr__(self, "correlation", corr)
        for name in ("vx_std", "vy_std", "vz_std", "yaw_rate_std"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.full(n, np.nan))
        for name in ("time_s", "vx", "vy", "vz", "yaw_rate", "vx_std", "vy_std", "vz_std"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (n,):
                raise DataError(f"{self.source}: {name} has {value.shape}, expected ({n},)")
            object.__setattr__(self, name, value)
        if n < 2:
            raise DataError(f"{self.source}: at least two frames are needed, got {n}")
        t = self.time_s
        if not np.all(np.isfinite(t)):
            raise DataError(f"{self.source}: time_s must be given for every frame")
        if np.any(np.abs(t) > MAX_TIME_S):
            k = int(np.argmax(np.abs(t) > MAX_TIME_S))
            raise DataError(
                f"{self.source}: frame {int(self.frame[k])}: time_s {t[k]:g} is beyond "
                f"+-{MAX_TIME_S:g} s"
            )
        if np.any(np.diff(t) <= 0):
            raise DataError(f"{self.source}: time_s must increase")

    @property
    def frame_period_s(self) -> float:
        """The frame period the table's times imply: the median of ``diff(time_s) /
        diff(frame)``, s."""
        step = np.diff(self.time_s) / np.maximum(np.diff(np.asarray(self.frame)), 1)
        return float(np.median(step))


def _column(table: np.ndarray, name: str) -> np.ndarray | None:
    return np.asarray(table[name], dtype=float) if name in (table.dtype.names or ()) else None


def read_frame_velocities(path: str | os.PathLike[str]) -> tuple[FrameVelocities, list[str]]:
    """Read an estimate table (CSV, JSON Lines or Parquet) for odometry.

    Returns the velocities and warnings (a forward-only estimate is integrated with
    ``vy = 0``; a missing ``velocity_z_mps`` is ``vz = 0``).

    Raises
    ------
    DataError
        Missing file or columns, no ``time_s``, times that do not increase.
    """
    from mmphase.io.tables import read_estimates
    from mmphase.velocity.covariance import CORRELATION_COLUMNS, correlation_matrices

    p = Path(path)
    table = read_estimates(p)
    names = table.dtype.names or ()
    if "time_s" not in names:
        raise DataError(f"{p}: the estimate has no time_s column")
    n = len(table)
    warnings: list[str] = []
    vy = _column(table, "velocity_y_mps")
    if vy is None:
        warnings.append(
            f"{p}: no velocity_y_mps column (a forward-only estimate): integrating with vy = 0"
        )
    vz = _column(table, "velocity_z_mps")
    yaw = _column(table, "yaw_rate_rps")
    corr_cells = {c: _column(table, c) for c in CORRELATION_COLUMNS if c in names}
    out = FrameVelocities(
        frame=np.asarray(table["frame"], dtype=int),
        time_s=np.asarray(table["time_s"], dtype=float),
        vx=np.asarray(table["velocity_mps"], dtype=float),
        vy=np.zeros(n) if vy is None else vy,
        vz=np.zeros(n) if vz is None else vz,
        yaw_rate=np.full(n, np.nan) if yaw is None else yaw,
        vx_std=_column(table, "velocity_std_mps"),
        # a forward-only estimate says nothing about vy: its error is unknown (NaN)
        vy_std=_column(table, "velocity_y_std_mps"),
        vz_std=_column(table, "velocity_z_std_mps") if vz is not None else np.zeros(n),
        yaw_rate_std=_column(table, "yaw_rate_std_rps"),
        has_vy=vy is not None,
        has_vz=vz is not None,
        has_yaw_rate=yaw is not None and bool(np.any(np.isfinite(yaw))),
        source=str(p),
        correlation=correlation_matrices(corr_cells, n) if corr_cells else None,
    )
    return out, warnings


@dataclass(frozen=True, eq=False)
class GyroHeading:
    """Yaw rate from an IMU's gyro (z axis parallel to the radar's z).

    Attributes
    ----------
    time_s : ndarray, shape (S,)
        Radar-clock sample times, s.
    yaw_rate : ndarray, shape (S,)
        Bias-corrected yaw rate, rad/s.
    bias_radps : float
        Gyro z bias from the still start.
    bias_std_radps : float
        Its uncertainty (noise / sqrt(samples)).
    noise_radps : float
        White noise per sample (std over the still start).
    rate_hz : float
    still_s : (float, float)
    """

    time_s: np.ndarray
    yaw_rate: np.ndarray
    bias_radps: float
    bias_std_radps: float
    noise_radps: float
    rate_hz: float
    still_s: tuple[float, float]


def gyro_heading(
    log, still_s: tuple[float, float] | None = None, time_offset_s: float = 0.0
) -> GyroHeading:
    """Bias-corrected gyro yaw rate from an :class:`~mmphase.velocity.imu.ImuLog`.

    Parameters
    ----------
    log : ImuLog
    still_s : (start, end), optional
        The still period (IMU clock) for the bias; default: detected at the log's start.
    time_offset_s : float
        IMU time minus radar time, s.
    """
    from mmphase.velocity.imu import detect_still_end

    t = np.asarray(log.time_s, dtype=float)
    if still_s is None:
        still_s = (float(t[0]), detect_still_end(log))
    a, b = still_s
    still = (t >= a) & (t <= b)
    if still.sum() < 10:
        raise DataError(f"{log.source}: fewer than 10 samples in the still period {a}..{b} s")
    gz = np.asarray(log.gyro_radps, dtype=float)[:, 2]
    bias = float(gz[still].mean())
    noise = float(gz[still].std(ddof=1))
    rate = 1.0 / float(np.median(np.diff(t)))
    return GyroHeading(
        time_s=t - time_offset_s,
        yaw_rate=gz - bias,
        bias_radps=bias,
        bias_std_radps=noise / math.sqrt(int(still.sum())),
        noise_radps=noise,
        rate_hz=rate,
        still_s=(float(a), float(b)),
    )


# ====================================================================== result
@dataclass(frozen=True, eq=False)
class Odometry:
    """An integrated trajectory (REP 103, relative to the first frame).

    Attributes
    ----------
    frame : ndarray of int, shape (N,)
    time_s : ndarray, shape (N,)
        Radar time of each pose (the frame starts), s.
    position : ndarray, shape (N, 3)
        x forward, y left, z up in the first frame's radar frame, m.
    yaw : ndarray, shape (N,)
        Heading relative to the first frame, rad, counter-clockwise.
    covariance : ndarray, shape (N, 4, 4)
        Covariance of ``(x, y, z, yaw)``; NaN when an input std is unknown.
    bridged : ndarray of bool, shape (N,)
        Rows without an estimate (bridged by interpolation).
    yaw_source : str
        ``estimate``, ``imu``, ``diff-drive`` or ``none``.
    path_length_m : float
        Length of the integrated path, m.
    warnings : list of str
    absent_frames : int
        Frame numbers missing from the table between its rows (bridged, no pose).
    """

    frame: np.ndarray
    time_s: np.ndarray
    position: np.ndarray
    yaw: np.ndarray
    covariance: np.ndarray
    bridged: np.ndarray
    yaw_source: str
    path_length_m: float
    warnings: list[str] = field(default_factory=list)
    absent_frames: int = 0

    @property
    def n_bridged(self) -> int:
        """Frames bridged: rows without an estimate and frame numbers absent from the table."""
        return int(np.sum(self.bridged)) + self.absent_frames

    @property
    def position_std_m(self) -> np.ndarray:
        """Drift estimate: sqrt(var x + var y) per pose, m."""
        return np.sqrt(self.covariance[:, 0, 0] + self.covariance[:, 1, 1])

    def quaternions(self) -> np.ndarray:
        """``(qx, qy, qz, qw)`` of each pose (a rotation about z), shape (N, 4)."""
        from mmphase.io.tum import yaw_to_quaternion

        return yaw_to_quaternion(self.yaw)

    def rows(self) -> list[dict]:
        """Table rows with the columns of :data:`ODOMETRY_COLUMNS`."""
        q = self.quaternions()
        cov = self.covariance
        std = np.sqrt(np.stack([cov[:, k, k] for k in range(4)], axis=1))
        pos_std = self.position_std_m
        out = []
        for k in range(len(self.frame)):
            out.append(
                {
                    "frame": int(self.frame[k]),
                    "time_s": float(self.time_s[k]),
                    "x_m": float(self.position[k, 0]),
                    "y_m": float(self.position[k, 1]),
                    "z_m": float(self.position[k, 2]),
                    "yaw_rad": float(self.yaw[k]),
                    "qx": float(q[k, 0]),
                    "qy": float(q[k, 1]),
                    "qz": float(q[k, 2]),
                    "qw": float(q[k, 3]),
                    "x_std_m": float(std[k, 0]),
                    "y_std_m": float(std[k, 1]),
                    "z_std_m": float(std[k, 2]),
                    "yaw_std_rad": float(std[k, 3]),
                    "xy_cov_m2": float(cov[k, 0, 1]),
                    "position_std_m": float(pos_std[k]),
                    "bridged": int(self.bridged[k]),
                }
            )
        return out


# ====================================================================== integration
def _bridge(t: np.ndarray, value: np.ndarray) -> np.ndarray:
    """NaNs replaced by linear interpolation in ``t`` (constant beyond the ends)."""
    ok = np.isfinite(value)
    if ok.all():
        return value
    if not ok.any():
        return np.zeros_like(value)
    return np.interp(t, t[ok], value[ok])


def _bridge_std(value: np.ndarray, missing: np.ndarray) -> np.ndarray:
    """Std of bridged frames: the larger of the nearest known neighbours' std."""
    out = value.copy()
    idx = np.flatnonzero(~missing)
    if idx.size == 0:
        return out
    for k in np.flatnonzero(missing):
        left = idx[idx < k]
        right = idx[idx > k]
        cand = [value[left[-1]]] if left.size else []
        cand += [value[right[0]]] if right.size else []
        out[k] = max(cand)
    return out


def _cumtrapz(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Cumulative trapezoid integral along axis 0, starting at 0."""
    dx = np.diff(x).reshape((-1,) + (1,) * (y.ndim - 1))
    steps = 0.5 * (y[1:] + y[:-1]) * dx
    return np.concatenate([np.zeros((1, *y.shape[1:])), np.cumsum(steps, axis=0)])


@dataclass(frozen=True, eq=False)
class BridgedVelocities:
    """The per-frame velocities with the frames without an estimate bridged.

    Attributes
    ----------
    vx, vy, vz : ndarray, shape (n,)
        m/s, at the sample times; bridged frames linearly interpolated.
    std : ndarray, shape (n, 3)
        Their standard deviations, m/s (bridged: the larger neighbour's).
    missing : ndarray of bool, shape (n,)
        Frames without a velocity estimate.
    absent : int
        Frame numbers absent from the table.
    """

    vx: np.ndarray
    vy: np.ndarray
    vz: np.ndarray
    std: np.ndarray
    missing: np.ndarray
    absent: int


@dataclass(frozen=True, eq=False)
class YawRateSource:
    """Where the heading comes from, and the errors of each frame's inputs.

    Attributes
    ----------
    source : str
        One of :data:`YAW_SOURCES`.
    samples : ndarray, shape (n,), or None
        Yaw rate at the sample times, rad/s (None: from the gyro).
    std : ndarray, shape (n,)
        Its standard deviation, rad/s.
    missing : ndarray of bool, shape (n,)
        Frames bridged (no velocity, or no estimated yaw rate).
    corr : ndarray, shape (n, 4, 4)
        Correlation of each frame's ``(vx, vy, vz, yaw rate)`` errors.
    grad : ndarray, shape (3,), or None
        The yaw rate is ``grad . v`` (diff-drive constraint): its error is the velocity's.
    """

    source: str
    samples: np.ndarray | None
    std: np.ndarray
    missing: np.ndarray
    corr: np.ndarray
    grad: np.ndarray | None = None


def _absurd(value: np.ndarray, bound: float) -> np.ndarray:
    """Where ``value`` is infinite or beyond +-``bound`` (NaN is no value, not absurd)."""
    with np.errstate(invalid="ignore"):
        return np.isinf(value) | (np.abs(np.nan_to_num(value, nan=0.0)) > bound)


def screen_velocities(v: FrameVelocities) -> tuple[FrameVelocities, str | None]:
    """Frames whose velocity, yaw rate or std is infinite or beyond :data:`MAX_SPEED_MPS`
    / :data:`MAX_YAW_RATE_RPS` made frames without an estimate (NaN: bridged), and one
    warning line naming how many and the first; ``v`` itself when there are none."""
    speeds = (v.vx, v.vy, v.vz, v.vx_std, v.vy_std, v.vz_std)
    rates = (v.yaw_rate, v.yaw_rate_std)
    bad = np.zeros(len(v.frame), dtype=bool)
    for a in speeds:
        bad |= _absurd(np.asarray(a, dtype=float), MAX_SPEED_MPS)
    for a in rates:
        bad |= _absurd(np.asarray(a, dtype=float), MAX_YAW_RATE_RPS)
    if not bad.any():
        return v, None

    def blank(a, keep_zero: bool = False):
        a = np.asarray(a, dtype=float).copy()
        a[bad] = 0.0 if keep_zero else np.nan
        return a

    screened = dataclasses.replace(
        v,
        vx=blank(v.vx),
        vy=blank(v.vy, keep_zero=not v.has_vy),
        vz=blank(v.vz, keep_zero=not v.has_vz),
        yaw_rate=blank(v.yaw_rate),
        vx_std=blank(v.vx_std),
        vy_std=blank(v.vy_std),
        vz_std=blank(v.vz_std),
        yaw_rate_std=blank(v.yaw_rate_std),
    )
    first = int(v.frame[int(np.argmax(bad))])
    warning = (
        f"{v.source}: {int(bad.sum())} frame(s) with a velocity beyond +-{MAX_SPEED_MPS:g} m/s, "
        f"a yaw rate beyond +-{MAX_YAW_RATE_RPS:g} rad/s or an infinite value (first: frame "
        f"{first}) taken as without an estimate: bridged"
    )
    return screened, warning


def _check_options(platform: str, sample_offset_s: float, substeps: int) -> None:
    if platform not in ("holonomic", "diff-drive"):
        raise MmphaseError(f"platform must be holonomic or diff-drive, got {platform!r}")
    if not (math.isfinite(sample_offset_s) and sample_offset_s >= 0):
        raise MmphaseError(f"sample_offset_s must be >= 0, got {sample_offset_s}")
    if substeps < 1:
        raise MmphaseError(f"substeps must be >= 1, got {substeps}")


def bridge_velocities(v: FrameVelocities, ts: np.ndarray, warnings: list[str]) -> BridgedVelocities:
    """Stage 1: frames without an estimate bridged, absent frame numbers counted (warned)."""
    absent = int(np.sum(np.maximum(np.diff(np.asarray(v.frame)) - 1, 0)))
    if np.any(np.diff(np.asarray(v.frame)) <= 0):
        raise DataError(f"{v.source}: frame numbers must increase")
    if absent:
        warnings.append(
            f"{absent} frame number(s) absent from the table were bridged (no pose for them)"
        )
    missing = ~np.isfinite(v.vx) | (v.has_vy & ~np.isfinite(v.vy))
    vx = _bridge(ts, np.where(missing, np.nan, v.vx))
    vy = _bridge(ts, np.where(missing, np.nan, v.vy))
    vz = _bridge(ts, np.where(missing, np.nan, v.vz))
    if missing.all():
        raise DataError(f"{v.source}: no frame has a velocity estimate")
    stds = [
        _bridge_std(np.asarray(s, dtype=float), missing) for s in (v.vx_std, v.vy_std, v.vz_std)
    ]
    return BridgedVelocities(vx, vy, vz, np.stack(stds, axis=1), missing, absent)


def _diff_drive_rate(
    vel: BridgedVelocities, mount: Mount | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The no-side-slip yaw rate, its std and its gradient in the velocity."""
    if mount is None or mount.forward_m == 0.0:
        raise MmphaseError(
            "platform diff-drive needs a mount with forward_m != 0 (the radar ahead of or "
            "behind the axle) to give the yaw rate"
        )
    g = math.radians(mount.yaw_deg)
    # radar velocity in the platform frame; the axle's lateral velocity is zero:
    # by = vy_axle + omega * FWD  ->  omega = by / FWD
    by = math.sin(g) * vel.vx + math.cos(g) * vel.vy
    sy = np.sqrt((math.sin(g) * vel.std[:, 0]) ** 2 + (math.cos(g) * vel.std[:, 1]) ** 2)
    grad = np.array([math.sin(g), math.cos(g), 0.0]) / mount.forward_m
    return by / mount.forward_m, sy / abs(mount.forward_m), grad


def yaw_rate_source(
    v: FrameVelocities,
    ts: np.ndarray,
    vel: BridgedVelocities,
    heading: tuple[GyroHeading | None, Mount | None, str],
    warnings: list[str],
) -> YawRateSource:
    """Stage 2: the yaw rate from the gyro, the estimate, the diff-drive constraint or none
    (``heading`` is ``(gyro, mount, platform)``), with the correlations of the inputs."""
    gyro, mount, platform = heading
    t = v.time_s
    n = len(t)
    yaw_std = np.full(n, np.nan)
    missing = vel.missing
    grad = None
    rate_samples: np.ndarray | None
    if gyro is not None:
        source = "imu"
        if gyro.time_s[0] > t[0] or gyro.time_s[-1] < t[-1]:
            raise DataError(
                f"the IMU log ({gyro.time_s[0]:.3f}..{gyro.time_s[-1]:.3f} s radar time) "
                f"does not cover the frames ({t[0]:.3f}..{t[-1]:.3f} s)"
            )
        rate_samples = None
    elif v.has_yaw_rate:
        source = "estimate"
        yaw_missing = ~np.isfinite(v.yaw_rate)
        rate_samples = _bridge(ts, v.yaw_rate)
        yaw_std = _bridge_std(np.asarray(v.yaw_rate_std, dtype=float), yaw_missing)
        missing = missing | yaw_missing
    elif platform == "diff-drive":
        source = "diff-drive"
        rate_samples, yaw_std, grad = _diff_drive_rate(vel, mount)
        if not v.has_vy:
            warnings.append("diff-drive yaw rate from a forward-only estimate: vy = 0, no turn")
    else:
        source = "none"
        rate_samples = np.zeros(n)
        yaw_std = np.zeros(n)
        warnings.append(
            "no yaw rate (no yaw_rate_rps column, no IMU gyro, not a diff-drive platform): "
            "the trajectory assumes the radar does not turn"
        )
    # correlations of each frame's (vx, vy, vz, yaw rate) errors (bridged frames: none)
    corr = np.repeat(np.eye(4)[None], n, axis=0)
    if v.correlation is not None:
        corr = v.correlation.copy()
        corr[missing] = np.eye(4)
    if source != "estimate":  # the heading is not the estimate's yaw rate
        corr[:, 3, :3] = corr[:, :3, 3] = 0.0
    return YawRateSource(source, rate_samples, yaw_std, missing, corr, grad)


def dead_reckon(
    t: np.ndarray,
    ts: np.ndarray,
    vel: BridgedVelocities,
    rate: YawRateSource,
    gyro: GyroHeading | None,
    substeps: int,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Stage 3: heading and position on a fine grid (``substeps`` per frame interval).

    Returns the positions ``(n, 3)`` and yaw ``(n,)`` at the frames and the path length, m.
    """
    frac = np.arange(substeps) / substeps
    grid = (t[:-1, None] + np.diff(t)[:, None] * frac[None, :]).reshape(-1)
    grid = np.concatenate([grid, t[-1:]])
    if gyro is not None:
        # heading from the gyro: integrate it on its own samples, then interpolate
        keep = (gyro.time_s >= t[0] - 1.0) & (gyro.time_s <= t[-1] + 1.0)
        gt, gr = gyro.time_s[keep], gyro.yaw_rate[keep]
        heading_g = _cumtrapz(gr, gt)
        heading = np.interp(grid, gt, heading_g)
        heading = heading - heading[0]
    else:
        assert rate.samples is not None
        heading = _cumtrapz(np.interp(grid, ts, rate.samples), grid)
    vel_body = np.stack([np.interp(grid, ts, x) for x in (vel.vx, vel.vy, vel.vz)], axis=1)
    c, s = np.cos(heading), np.sin(heading)
    vel_world = np.stack(
        [
            c * vel_body[:, 0] - s * vel_body[:, 1],
            s * vel_body[:, 0] + c * vel_body[:, 1],
            vel_body[:, 2],
        ],
        axis=1,
    )
    pos_grid = _cumtrapz(vel_world, grid)
    at_frames = np.arange(0, len(grid), substeps)
    path_length = float(np.sum(np.linalg.norm(np.diff(pos_grid, axis=0), axis=1)))
    return pos_grid[at_frames], heading[at_frames], path_length


def integrate(
    velocities: FrameVelocities,
    *,
    gyro: GyroHeading | None = None,
    mount: Mount | None = None,
    platform: str = "holonomic",
    sample_offset_s: float = 0.0,
    substeps: int = 16,
) -> Odometry:
    """Integrate per-frame radar velocities into the radar frame's trajectory.

    Parameters
    ----------
    velocities : FrameVelocities
    gyro : GyroHeading, optional
        Take the heading from the gyro instead of the estimate's yaw rate.
    mount : Mount, optional
        The radar's pose on the platform; with ``platform="diff-drive"`` (and no gyro
        or estimated yaw rate) the yaw rate follows from the no-side-slip constraint:
        the platform's origin (the axle centre) has no lateral velocity.
    platform : {"holonomic", "diff-drive"}
    sample_offset_s : float
        The velocities are samples at ``time_s + sample_offset_s`` (half the active
        frame time: the middle of the chirps the estimate averages), s.
    substeps : int
        Integration steps per frame interval.

    Returns
    -------
    Odometry
        Poses at every frame's ``time_s``.
    """
    _check_options(platform, sample_offset_s, substeps)
    v, screened = screen_velocities(velocities)
    warnings: list[str] = [] if screened is None else [screened]
    t = v.time_s
    ts = t + sample_offset_s
    vel = bridge_velocities(v, ts, warnings)
    rate = yaw_rate_source(v, ts, vel, (gyro, mount, platform), warnings)
    position, yaw, path_length = dead_reckon(t, ts, vel, rate, gyro, substeps)
    covariance = _propagate(t, yaw, vel, rate, gyro)
    if np.isnan(covariance[-1]).any():
        warnings.append("the estimate lacks a std column for some axis: the covariance is unknown")
    return Odometry(
        frame=np.asarray(v.frame, dtype=int),
        time_s=t.copy(),
        position=position,
        yaw=yaw,
        covariance=covariance,
        bridged=rate.missing,
        yaw_source=rate.source,
        path_length_m=path_length,
        warnings=warnings,
        absent_frames=vel.absent,
    )


def _propagate(
    t: np.ndarray,
    yaw: np.ndarray,
    vel: BridgedVelocities,
    rate: YawRateSource,
    gyro: GyroHeading | None,
) -> np.ndarray:
    """Covariance of ``(x, y, z, yaw)`` per pose ``(n, 4, 4)``, linearised, frame by frame.

    ``rate.corr``: correlation of each frame's ``(vx, vy, vz, yaw rate)`` errors;
    ``rate.grad``: the yaw rate is ``grad . v`` (a diff-drive heading from the
    constraint), its error that of the velocity.
    """
    from mmphase.velocity.covariance import covariance_of

    vx, vy, vel_std = vel.vx, vel.vy, vel.std
    yaw_std, corr, yaw_grad = rate.std, rate.corr, rate.grad
    n = len(t)
    with_bias = gyro is not None
    dim = 5 if with_bias else 4
    P = np.zeros((dim, dim))
    if gyro is not None:
        P[4, 4] = gyro.bias_std_radps**2
    out = np.zeros((n, 4, 4))
    for k in range(n - 1):
        dt = t[k + 1] - t[k]
        psi = yaw[k]
        c, s = math.cos(psi), math.sin(psi)
        F = np.eye(dim)
        # d(position)/d(yaw): the displacement R(psi) v dt turns with the heading
        F[0, 3] = (-s * vx[k] - c * vy[k]) * dt
        F[1, 3] = (c * vx[k] - s * vy[k]) * dt
        if with_bias:
            F[3, 4] = -dt  # yaw += (gyro - bias) dt
        G = np.zeros((dim, 4))
        G[0, 0], G[0, 1] = c * dt, -s * dt
        G[1, 0], G[1, 1] = s * dt, c * dt
        G[2, 2] = dt
        G[3, 3] = dt
        # with a gyro: its angle random walk, as a rate variance over dt
        q_yaw = gyro.noise_radps**2 / gyro.rate_hz / dt if gyro is not None else yaw_std[k] ** 2
        r = corr[k]
        if yaw_grad is None:
            Q = covariance_of(np.append(vel_std[k], math.sqrt(q_yaw)), r)
        else:
            cv = covariance_of(vel_std[k], r[:3, :3])
            Q = np.zeros((4, 4))
            Q[:3, :3] = cv
            Q[:3, 3] = Q[3, :3] = cv @ yaw_grad
            Q[3, 3] = yaw_grad @ cv @ yaw_grad
        P = F @ P @ F.T + G @ Q @ G.T
        out[k + 1] = P[:4, :4]
    return out


# ====================================================================== frames
def platform_trajectory(odo: Odometry, mount: Mount) -> Odometry:
    """The platform origin's trajectory (REP 103, relative to its first pose) from the
    radar's, for a radar at ``mount`` on the platform. Covariances are kept as they are
    (the radar's)."""
    g = math.radians(mount.yaw_deg)
    lever = np.array([mount.forward_m, mount.left_m])
    # world pose of the radar: (p, yaw); of the platform: yaw_b = yaw - g,
    # p_b = p - R(yaw_b) lever
    yaw_b = odo.yaw - g
    c, s = np.cos(yaw_b), np.sin(yaw_b)
    pb = odo.position[:, :2] - np.stack(
        [c * lever[0] - s * lever[1], s * lever[0] + c * lever[1]], 1
    )
    # relative to the first platform pose
    d = pb - pb[0]
    c0, s0 = math.cos(yaw_b[0]), math.sin(yaw_b[0])
    rel = np.stack([c0 * d[:, 0] + s0 * d[:, 1], -s0 * d[:, 0] + c0 * d[:, 1]], axis=1)
    pos = np.concatenate([rel, odo.position[:, 2:] - odo.position[0, 2]], axis=1)
    seg = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    return Odometry(
        odo.frame,
        odo.time_s,
        pos,
        yaw_b - yaw_b[0],
        odo.covariance,
        odo.bridged,
        odo.yaw_source,
        float(seg.sum()),
        list(odo.warnings),
        odo.absent_frames,
    )


# ====================================================================== writers
TUM_COMMENT = "timestamp tx ty tz qx qy qz qw (radar time; REP 103, first frame = origin)"
"""The first line of an odometry TUM file (after ``# ``)."""


def write_tum(odo: Odometry, path: str | os.PathLike[str]) -> Path:
    """Write the trajectory as TUM (planar: a heading about z), atomically."""
    from mmphase.io.tum import write_tum as write_tum_file

    write_tum_file(path, odo.time_s, odo.position, yaw_rad=odo.yaw, comment=TUM_COMMENT)
    return Path(path)


def write_table(odo: Odometry, path: str | os.PathLike[str], format: str | None = None) -> Path:
    """Write the trajectory with its covariance as CSV, JSON Lines or Parquet."""
    from mmphase.io.tables import TableWriter

    required = (*ODOMETRY_COLUMNS[:10], "bridged")  # the pose: the std may be unknown
    with TableWriter(path, ODOMETRY_COLUMNS, format, required=required) as w:
        for row in odo.rows():
            w.write(row)
    return Path(path)


def rebase(
    time_s: np.ndarray, position: np.ndarray, yaw: np.ndarray, t0: float
) -> tuple[np.ndarray, np.ndarray]:
    """Poses relative to the (interpolated) pose at ``t0``: positions (N, 3) in that
    pose's frame and yaw (N,) relative to it."""
    p0 = np.array([np.interp(t0, time_s, position[:, k]) for k in range(3)])
    yaw0 = float(np.interp(t0, time_s, yaw))
    d = position - p0
    c, s = math.cos(yaw0), math.sin(yaw0)
    rel = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], axis=1)
    return rel, yaw - yaw0


def end_point_error(
    odo_time: np.ndarray,
    odo_position: np.ndarray,
    truth_time: np.ndarray,
    truth_position: np.ndarray,
    truth_yaw: np.ndarray,
) -> tuple[float, float]:
    """End-point error and the truth's path length over the odometry's span, m.

    The truth is re-based at the odometry's first time (its pose there is the origin,
    heading 0), as the odometry is.
    """
    t0, t1 = float(odo_time[0]), float(odo_time[-1])
    if truth_time[0] > t0 + 1e-6 or truth_time[-1] < t1 - 1e-6:
        raise DataError("the truth trajectory does not cover the odometry's time span")
    rel, _ = rebase(truth_time, truth_position, truth_yaw, t0)
    inside = (truth_time > t0) & (truth_time < t1)
    start = np.zeros(3)
    end = np.array([np.interp(t1, truth_time, rel[:, k]) for k in range(3)])
    pts = np.vstack([start, rel[inside], end])
    length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    odo_rel = odo_position[-1] - odo_position[0]
    return float(np.linalg.norm(odo_rel - end)), length


__all__: Sequence[str] = (
    "MAX_SPEED_MPS",
    "MAX_TIME_S",
    "MAX_YAW_RATE_RPS",
    "ODOMETRY_COLUMNS",
    "TUM_COMMENT",
    "FrameVelocities",
    "GyroHeading",
    "Mount",
    "Odometry",
    "end_point_error",
    "gyro_heading",
    "integrate",
    "platform_trajectory",
    "read_frame_velocities",
    "rebase",
    "screen_velocities",
    "write_table",
    "write_tum",
)
