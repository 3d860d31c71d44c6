"""Per-frame and per-reflector results of the estimators, the status strings, and a forward
velocity signal on its own clock (the truth and the IMU baseline give one)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

# status strings
OK = "ok"
NO_REFLECTORS = "no-reflectors"
NO_CONSENSUS = "no-consensus"
BAD_FRAME = "bad-frame"
INCOMPLETE = "incomplete"
"""Status of a frame whose bytes did not all arrive (a recording's ``frames.csv`` says
so): it gets no estimate and the estimator never sees it."""


@dataclass
class ReflectorEstimate:
    """What one reflector said in one frame.

    Attributes
    ----------
    range_m : float
        Range of the (fractional) peak, m.
    range_bin : float
        Fractional range bin.
    angle_deg : float
        Azimuth, degrees (positive toward +x of the virtual array), NaN if not estimated.
    elevation_deg : float
        Elevation, degrees (0 when the array has no elevation).
    cos_boresight : float
        Cosine of the angle between the line of sight and the boresight.
    radial_velocity_mps : float
        Radial velocity, m/s (positive: receding).
    radial_velocity_std_mps : float
        Standard error of ``radial_velocity_mps``, m/s.
    velocity_mps : float
        Forward ego speed this reflector implies, ``-v_r / cos``, m/s.
    snr_db : float
        Peak of the range profile over its noise floor, dB.
    track_id : int
        Reflector track (-1 if none).
    consistent : bool
        The peak continued a track from earlier frames.
    used : bool
        The reflector entered the fused velocity.
    coherence : float
        Array coherence of the angle fit (1: one point scatterer; lower: several
        directions share the range bin), NaN when no angle was estimated.
    slow_time_incoherence : float
        Share of the reflector's signal energy beyond the noise that one point
        scatterer (one array vector times one slow-time series) does not explain
        (:func:`mmphase.velocity.dsp.rank_one_excess`): about 0 for a static point reflector,
        larger for a person (torso and limbs moving differently). NaN when unknown.
    angle_std_deg : float
        Standard error of ``angle_deg`` (noise and the array's residual calibration
        error), degrees; NaN when not estimated.
    """

    range_m: float
    range_bin: float
    angle_deg: float
    elevation_deg: float
    cos_boresight: float
    radial_velocity_mps: float
    radial_velocity_std_mps: float
    velocity_mps: float
    snr_db: float
    track_id: int = -1
    consistent: bool = False
    used: bool = False
    coherence: float = float("nan")
    slow_time_incoherence: float = float("nan")
    angle_std_deg: float = float("nan")


@dataclass
class FrameEstimate:
    """The estimate of one frame.

    Attributes
    ----------
    frame : int
        Frame index (0-based).
    time_s : float
        Frame start, s from the first frame (``frame * frame_period_s``).
    velocity_mps : float
        Forward ego speed, m/s; NaN when there is no estimate.
    velocity_std_mps : float
        Standard error of ``velocity_mps``, m/s (NaN when none).
    n_reflectors : int
        Reflectors fused.
    status : str
        ``"ok"`` or the reason there is no estimate (``"no-reflectors"``,
        ``"no-consensus"``, ``"bad-frame"``, ``"incomplete"``).
    reflectors : list of ReflectorEstimate
        Per-reflector details.
    method : str
    motion : str
        Motion model: ``"forward"`` (``velocity_mps`` along boresight), ``"planar"`` or
        ``"3d"`` (``velocity_mps`` is then ``vx`` of the radar-frame velocity vector).
    velocity_y_mps, velocity_y_std_mps : float
        Lateral velocity of the radar (REP 103: y left) and its standard error, m/s
        (NaN unless planar or 3d).
    velocity_z_mps, velocity_z_std_mps : float
        Vertical velocity (z up) and its standard error, m/s (NaN unless 3d).
    yaw_rate_rps, yaw_rate_std_rps : float
        Yaw rate of the platform (counter-clockwise) and its standard error, rad/s; NaN
        unless a platform model observes it (``--platform diff-drive``).
    covariance : ndarray, shape ``(dims, dims)``, optional
        Covariance of ``(vx, vy[, vz])``, m^2/s^2.
    twist_covariance : ndarray, shape ``(4, 4)``, optional
        Covariance of ``(vx, vy, vz, yaw rate)`` (m/s, rad/s; NaN for axes not
        estimated, :func:`mmphase.velocity.covariance.motion_covariance`): ``covariance``
        and, for a diff-drive platform, the yaw rate's correlations that the
        no-side-slip constraint implies. The table row carries it as correlation
        columns (:data:`mmphase.velocity.covariance.CORRELATION_COLUMNS`).
    platform_speed_mps : float
        Forward speed of the platform's reference point (the axle centre) for a
        diff-drive platform, m/s; NaN otherwise.
    """

    frame: int
    time_s: float
    velocity_mps: float
    velocity_std_mps: float
    n_reflectors: int
    status: str
    reflectors: list[ReflectorEstimate] = field(default_factory=list)
    method: str = "phase"
    motion: str = "forward"
    velocity_y_mps: float = float("nan")
    velocity_y_std_mps: float = float("nan")
    velocity_z_mps: float = float("nan")
    velocity_z_std_mps: float = float("nan")
    yaw_rate_rps: float = float("nan")
    yaw_rate_std_rps: float = float("nan")
    covariance: Any = None
    platform_speed_mps: float = float("nan")
    twist_covariance: Any = None

    def row(self) -> dict[str, Any]:
        """The CSV row: ``frame,time_s,velocity_mps,velocity_std_mps,n_reflectors,status``
        (and, for a planar or 3-D motion model, the columns of
        :func:`mmphase.velocity.columns.estimate_columns`)."""
        out = {
            "frame": self.frame,
            "time_s": self.time_s,
            "velocity_mps": self.velocity_mps,
            "velocity_std_mps": self.velocity_std_mps,
            "n_reflectors": self.n_reflectors,
            "status": self.status,
        }
        if self.motion != "forward":
            out.update(
                velocity_y_mps=self.velocity_y_mps,
                velocity_y_std_mps=self.velocity_y_std_mps,
                yaw_rate_rps=self.yaw_rate_rps,
                yaw_rate_std_rps=self.yaw_rate_std_rps,
            )
        if self.motion == "3d":
            out.update(
                velocity_z_mps=self.velocity_z_mps, velocity_z_std_mps=self.velocity_z_std_mps
            )
        if self.motion != "forward":
            from mmphase.velocity.columns import estimate_columns
            from mmphase.velocity.covariance import correlation_cells

            cells = correlation_cells(self.twist_covariance)
            out.update({k: cells[k] for k in estimate_columns(self.motion) if k in cells})
        return out


@dataclass(frozen=True, eq=False)
class ForwardVelocity:
    """Forward velocity of the platform on the motion-capture clock.

    Parameters
    ----------
    time_s : ndarray, shape (sample,)
        Uniform sample times, s (motion-capture clock).
    velocity_mps : ndarray, shape (sample,)
        Forward velocity, m/s; NaN where there is no truth (long gaps).
    axis : ndarray, shape (3,)
        Unit forward axis in world coordinates.
    source : str
        Where the trajectory came from.
    warnings : tuple of str
        Repairs made on the way.
    """

    time_s: np.ndarray
    velocity_mps: np.ndarray
    axis: np.ndarray
    source: str = "<memory>"
    warnings: tuple[str, ...] = ()
    _cum: tuple[np.ndarray, np.ndarray] | None = field(
        default=None, init=False, repr=False, compare=False
    )

    @property
    def duration_s(self) -> float:
        """Time span covered, s."""
        return float(self.time_s[-1] - self.time_s[0]) if self.time_s.size else 0.0

    def _cumulative(self) -> tuple[np.ndarray, np.ndarray]:
        if self._cum is None:
            v = self.velocity_mps
            good = np.isfinite(v)
            filled = np.where(good, v, 0.0)
            dt = np.diff(self.time_s)
            disp = np.concatenate([[0.0], np.cumsum(0.5 * (filled[1:] + filled[:-1]) * dt)])
            bad_interval = ~(good[1:] & good[:-1])
            bad = np.concatenate([[0.0], np.cumsum(bad_interval.astype(float))])
            object.__setattr__(self, "_cum", (disp, bad))
        assert self._cum is not None
        return self._cum

    def _displacement(self, at_s: np.ndarray) -> np.ndarray:
        """Integral of the piecewise-linear velocity from the first sample to ``at_s``."""
        t, v = self.time_s, np.where(np.isfinite(self.velocity_mps), self.velocity_mps, 0.0)
        disp, _ = self._cumulative()
        i = np.clip(np.searchsorted(t, at_s, side="right") - 1, 0, t.size - 2)
        h = t[i + 1] - t[i]
        u = np.clip(at_s - t[i], 0.0, h)
        return disp[i] + v[i] * u + (v[i + 1] - v[i]) * u**2 / (2 * h)

    def frame_means(self, start_s: np.ndarray, window_s: float) -> np.ndarray:
        """Mean forward velocity over windows ``[start, start + window]``.

        Parameters
        ----------
        start_s : ndarray, shape (frame,)
            Window starts on the motion-capture clock, s.
        window_s : float
            Window length, s (a radar frame's active chirp time).

        Returns
        -------
        ndarray, shape (frame,)
            Mean velocity, m/s (the displacement along the axis over the window divided
            by its length); NaN when the window leaves the covered time or touches a gap.
        """
        start = np.asarray(start_s, dtype=float)
        stop = start + window_s
        t = self.time_s
        if t.size < 2:
            return np.full(start.shape, np.nan)
        _, bad = self._cumulative()
        mean = (self._displacement(stop) - self._displacement(start)) / window_s
        # bad = cumulative count of intervals with a missing end; linear interpolation
        # makes any overlap with such an interval a positive difference
        touched = np.interp(stop, t, bad) - np.interp(start, t, bad) > 1e-12
        outside = (start < t[0] - 1e-9) | (stop > t[-1] + 1e-9)
        return np.where(touched | outside, np.nan, mean)
