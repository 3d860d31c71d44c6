"""Options of the estimators as frozen, validated dataclasses.

:class:`PhaseOptions` holds every tuning constant of the phase method, grouped:
:class:`FrontEndOptions` (range gate, window, SNR threshold; shared with the Doppler
baselines, :class:`DopplerOptions`), :class:`FusionOptions` (the one-reflector-one-vote
consensus of the forward model, :func:`mmphase.velocity.motion.fuse_velocities`) and
:class:`VectorOptions` (the planar and 3-D velocity fit). Each validates itself; errors name
the parameter. :func:`estimator_options` turns the flat keyword mapping of a command line
or a campaign manifest into them.

Examples
--------
>>> o = estimator_options("phase", {"peaks": 3, "min_range_m": 1.0, "motion": "planar"})
>>> o.peaks, o.front.min_range_m, o.motion, o.vector.max_accel_mps2
(3, 1.0, 'planar', 1.0)
>>> VectorOptions(max_accel_mps2=0)
Traceback (most recent call last):
...
mmphase.errors.ConfigError: max_accel_mps2 must be finite and > 0, got 0
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mmphase.errors import ConfigError
from mmphase.radar.mount import Mount
from mmphase.velocity.names import METHODS, MIN_SNR_DB_RANGE, MOTIONS, PLATFORMS

__all__ = [
    "DopplerOptions",
    "FrontEndOptions",
    "FusionOptions",
    "PhaseOptions",
    "VectorFitOptions",
    "VectorOptions",
    "check_range",
    "doppler_options",
    "estimator_options",
    "phase_options",
]

DETECTORS = ("peaks", "cfar")
"""Candidate detectors of the phase method: local maxima, or CA-CFAR detections."""


def check_range(
    name: str,
    value: float,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    unit: str = "",
) -> float:
    """``value`` as a float when finite and within the bounds, else a ConfigError naming
    ``name`` (e.g. ``angle_floor must be finite and >= 0, got -1``).

    Parameters
    ----------
    name : str
        The parameter, as the message names it.
    value : float
    low, high : float, optional
        Bounds; ``low_open`` / ``high_open`` exclude them.
    unit : str
        Appended to the upper bound in the message.

    Examples
    --------
    >>> check_range("x", 2, low=0, high=3, high_open=True, unit="rad")
    2.0
    """
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = math.nan
    ok = math.isfinite(x)
    terms = []
    if low is not None:
        ok = ok and (x > low if low_open else x >= low)
        terms.append(f"{'>' if low_open else '>='} {low:g}")
    if high is not None:
        ok = ok and (x < high if high_open else x <= high)
        terms.append(f"{'below' if high_open else '<='} {high:g}" + (f" {unit}" if unit else ""))
    if not ok:
        want = "finite"
        if terms:
            want += "".join(f", {t}" for t in terms[:-1]) + f" and {terms[-1]}"
        raise ConfigError(f"{name} must be {want}, got {value}")
    return x


@dataclass(frozen=True)
class FrontEndOptions:
    """The front end of every estimator (:class:`mmphase.velocity.base.Estimator`).

    Attributes
    ----------
    min_range_m : float
        Near range blanked (leakage, the platform itself), m.
    max_range_m : float, optional
        Far limit, m (default: 95 % of the IF bandwidth's range).
    window : str
        Range window.
    profile_loops : int
        Loops used for the range profile (the detection map).
    min_snr_db : float
        Peaks below this SNR over the profile's noise floor are ignored, dB
        (:data:`MIN_SNR_DB_RANGE`).
    workers : int, optional
        FFT threads.
    """

    min_range_m: float = 0.5
    max_range_m: float | None = None
    window: str = "hann"
    profile_loops: int = 32
    min_snr_db: float = 2.5
    workers: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "min_range_m", check_range("min_range_m", self.min_range_m))
        if self.max_range_m is not None:
            top = check_range("max_range_m", self.max_range_m, low=0, low_open=True)
            object.__setattr__(self, "max_range_m", top)
        low, high = MIN_SNR_DB_RANGE
        snr = check_range("min_snr_db", self.min_snr_db, low=low, high=high, unit="dB")
        object.__setattr__(self, "min_snr_db", snr)


@dataclass(frozen=True)
class FusionOptions:
    """The consensus of per-reflector forward velocities
    (:func:`mmphase.velocity.motion.fuse_velocities`).

    Attributes
    ----------
    previous_gate_mps : float
        Proposals within this of the previous frame's velocity get ``previous_bonus``, m/s.
    previous_bonus : float
        Votes for a proposal near the previous frame's velocity.
    prior_bonus : float
        Votes added for a neighbourhood of fully trusted tracks.
    abs_tol_mps, rel_tol, k_sigma : float
        Reflector ``j`` supports the proposal of ``i`` when ``|v_j - v_i| <=
        max(k_sigma * sqrt(s_j^2 + min(s_i, s_j)^2), abs_tol + rel_tol |v|)``.
    precision_mps : float
        A reflector's vote is divided by ``1 + (sigma / precision_mps)^2``, m/s.
    """

    previous_gate_mps: float = 0.1
    previous_bonus: float = 0.2
    prior_bonus: float = 0.4
    abs_tol_mps: float = 0.003
    rel_tol: float = 0.01
    k_sigma: float = 4.0
    precision_mps: float = 0.05

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            positive = f.name in ("k_sigma", "precision_mps")
            value = check_range(f.name, getattr(self, f.name), low=0, low_open=positive)
            object.__setattr__(self, f.name, value)


@dataclass(frozen=True)
class VectorFitOptions:
    """The robust fit of a velocity vector (:func:`mmphase.velocity.motion.fit_velocity_vector`).

    Attributes
    ----------
    fusion : FusionOptions
        Tolerances and bonuses of the consensus, on the radial-velocity residuals.
    prior_sigma_mps : float
        Standard deviation of the weak prior about the previous velocity (else zero) that
        keeps unobserved directions defined, m/s per axis.
    uninformative_mps : float
        Supporters with a larger radial-velocity error are left out of the fit (and of its
        inliers) while at least two others remain, m/s.
    """

    fusion: FusionOptions = field(default_factory=FusionOptions)
    prior_sigma_mps: float = 1.0
    uninformative_mps: float = 0.1

    def __post_init__(self) -> None:
        for name in ("prior_sigma_mps", "uninformative_mps"):
            value = check_range(name, getattr(self, name), low=0, low_open=True)
            object.__setattr__(self, name, value)


@dataclass(frozen=True)
class VectorOptions:
    """The planar and 3-D velocity fit of the phase method.

    Attributes
    ----------
    platform : {"holonomic", "diff-drive"}
        Platform model: ``diff-drive`` (no side slip) also gives the yaw rate and the
        axle centre's speed from ``mount``.
    mount : Mount
        The radar's position from the axle centre and its boresight.
    angle_floor : float
        Direction-cosine error of the array's calibration assumed by the fit.
    angle_bias_sigma : float
        Standard error (rad) of an azimuth offset common to all reflectors of the
        recording (a calibration's residual, ``angle_sigma_deg`` of its file): it turns the
        fitted velocity by the same angle, which no frame's residuals see, so
        ``sigma^2 (-vy, vx) (-vy, vx)^T`` is added to the covariance.
    elevation_bias_sigma : float
        Standard error (rad) of an elevation offset common to all reflectors (the raised
        row's phase, ``elevation_sigma_deg`` of a calibration file); where the array
        measures elevation at least :func:`mmphase.velocity.measure.elevation_offset_sigma`
        of ``angle_floor`` is carried.
    split_directions : bool
        Resolve two directions inside a detected range-Doppler cell when two explain its
        array vector far better than one (:mod:`mmphase.velocity.split`).
    unseen_elevation_sigma : float
        Rms elevation (rad, below 1.5) of the static reflectors about the radar's
        horizontal plane where the fit cannot measure it; the covariance carries the
        velocity error it causes (default 3 deg).
    check_angle_deg : float
        Returns between ``max_angle_deg`` and this azimuth (``[0, 90)`` deg) vote in the
        consensus and enter the fit only when fewer than two (three in 3-D) informative
        reflectors in view support the winning motion.
    max_accel_mps2 : float or None
        Prediction gate: a return whose radial velocity is further from ``-u . v_ref`` than
        ``gate_k sigma + gate_mps + radius_ref + max_accel * age`` is not taken for a static
        reflector, m/s^2. None: no gate.
    gate_adapt : float
        The gate follows the platform: its acceleration is at least ``gate_adapt`` times
        the largest acceleration the accepted fits showed over the last
        :data:`~mmphase.velocity.phase.GATE_MEMORY_S` (beyond their own 2-sigma
        uncertainty), so a hand's step bob or a drone's tilt widens it while a steady
        platform keeps ``max_accel_mps2``. 0: a fixed gate.
    widen_candidates : bool
        3-D only: after a weak fit (a standard error above
        :data:`~mmphase.velocity.phase.WEAK_FIT_SIGMA_MPS` or fewer than four reflectors)
        the next frame takes twice ``peaks`` candidates, so a rotating radar that sees many
        reflectors keeps enough of them spread in elevation.
    gate_mps : float
        The gate's fixed margin, m/s.
    gate_k : float
        The gate's width in standard errors of the radial velocity.
    fit : VectorFitOptions
        The robust fit's tolerances and prior.
    """

    platform: str = "holonomic"
    mount: Mount = field(default_factory=Mount)
    angle_floor: float = 0.0015
    angle_bias_sigma: float = 0.0
    elevation_bias_sigma: float = 0.0
    split_directions: bool = True
    unseen_elevation_sigma: float = math.radians(3.0)
    check_angle_deg: float = 80.0
    max_accel_mps2: float | None = 1.0
    gate_adapt: float = 2.0
    widen_candidates: bool = True
    gate_mps: float = 0.03
    gate_k: float = 4.0
    fit: VectorFitOptions = field(default_factory=VectorFitOptions)

    def __post_init__(self) -> None:
        if self.platform not in PLATFORMS:
            raise ConfigError(f"unknown platform {self.platform!r}: use {', '.join(PLATFORMS)}")
        if not isinstance(self.mount, Mount):
            raise ConfigError(f"mount must be a Mount, got {self.mount!r}")
        put = object.__setattr__
        for name in ("angle_floor", "angle_bias_sigma", "elevation_bias_sigma", "gate_mps"):
            put(self, name, check_range(name, getattr(self, name), low=0))
        put(
            self,
            "unseen_elevation_sigma",
            check_range(
                "unseen_elevation_sigma",
                self.unseen_elevation_sigma,
                low=0,
                high=1.5,
                high_open=True,
                unit="rad",
            ),
        )
        put(
            self,
            "check_angle_deg",
            check_range("check_angle_deg", self.check_angle_deg, low=0, high=90, high_open=True),
        )
        if self.max_accel_mps2 is not None:
            accel = check_range("max_accel_mps2", self.max_accel_mps2, low=0, low_open=True)
            put(self, "max_accel_mps2", accel)
        put(self, "gate_k", check_range("gate_k", self.gate_k, low=0, low_open=True))
        put(self, "gate_adapt", check_range("gate_adapt", self.gate_adapt, low=0, high=10))
        put(self, "split_directions", bool(self.split_directions))
        put(self, "widen_candidates", bool(self.widen_candidates))


@dataclass(frozen=True)
class PhaseOptions:
    """Every option of the phase method (:class:`mmphase.velocity.phase.PhaseEstimator`).

    Attributes
    ----------
    front : FrontEndOptions
    fusion : FusionOptions
        The forward model's consensus.
    vector : VectorOptions
        The planar and 3-D fit.
    motion : {"forward", "planar", "3d"}
        The forward speed along boresight, or the radar's velocity vector ``(vx, vy)`` /
        ``(vx, vy, vz)`` in the radar frame (3d needs elevated channels).
    peaks : int
        Candidate reflectors per frame (strongest local maxima).
    detector : {"peaks", "cfar"}
        Candidates from local maxima, or CA-CFAR detections (strongest ``peaks`` of them).
    gate_bins : float
        Static-reflector track gate, range bins.
    max_angle_deg : float
        Reflectors further off boresight than this are not used.
    angle : bool
        Convert radial to forward speed with the angle of arrival (False: boresight).
    elevation : bool
        Estimate elevation too when the array has elevated channels.
    min_separation_bins : int
        Peaks at least this far apart, range bins.
    keep_phase : bool
        Keep each reflector's unwrapped slow-time phase (``reflector_phases``) for plots.
    keep_tracks : bool
        Also evaluate trusted static tracks that are not among the ``peaks`` strongest.
    incoherence : bool
        Compute each reflector's ``slow_time_incoherence`` (a diagnostic).
    channel_calibration : ndarray of complex, shape ``(n_tx * n_rx,)``, optional
        Per-virtual-channel correction multiplied into the array vectors before the angle
        fit (:mod:`mmphase.io.calibration`).
    stationary_mps : float
        A reflector whose ``|v_r|`` is within ``max(4 sigma, stationary_mps)`` counts as
        stationary (half a vote: it may ride on the platform), m/s.
    incoherence_scale : float
        Slow-time incoherence at which a reflector's quality falls to 1/e.
    articulation_m, articulation_mps : float
        Peaks within this range (m) and radial velocity (m/s) of each other share an
        object's vote (a person's limbs).
    """

    front: FrontEndOptions = field(default_factory=FrontEndOptions)
    fusion: FusionOptions = field(default_factory=FusionOptions)
    vector: VectorOptions = field(default_factory=VectorOptions)
    motion: str = "forward"
    peaks: int = 5
    detector: str = "peaks"
    gate_bins: float = 3.0
    max_angle_deg: float = 60.0
    angle: bool = True
    elevation: bool = True
    min_separation_bins: int = 2
    keep_phase: bool = False
    keep_tracks: bool = True
    incoherence: bool = False
    channel_calibration: np.ndarray | None = field(default=None, compare=False)
    stationary_mps: float = 1e-3
    incoherence_scale: float = 0.2
    articulation_m: float = 0.6
    articulation_mps: float = 0.1

    def __post_init__(self) -> None:
        if self.motion not in MOTIONS:
            raise ConfigError(f"unknown motion model {self.motion!r}: use {', '.join(MOTIONS)}")
        if self.detector not in DETECTORS:
            raise ConfigError(f"unknown detector {self.detector!r}: use peaks or cfar")
        if self.vector.platform == "diff-drive":
            if self.motion == "forward":
                raise ConfigError("platform diff-drive needs a vector motion model (planar or 3d)")
            fwd = self.vector.mount.forward_m
            if abs(fwd) < 0.01:
                raise ConfigError(
                    "platform diff-drive: the yaw rate is observed through the radar's "
                    f"distance ahead of the axle; mount fwd {fwd} m is too small (>= 0.01)"
                )
        if self.motion != "forward" and not self.angle:
            raise ConfigError(f"motion {self.motion} needs the angle of arrival (angle is off)")
        put = object.__setattr__
        for name in ("stationary_mps", "articulation_m", "articulation_mps"):
            put(self, name, check_range(name, getattr(self, name), low=0))
        scale = check_range("incoherence_scale", self.incoherence_scale, low=0, low_open=True)
        put(self, "incoherence_scale", scale)
        if self.channel_calibration is not None:
            cal = np.asarray(self.channel_calibration, dtype=np.complex128).reshape(-1)
            put(self, "channel_calibration", cal)

    @property
    def dims(self) -> int:
        """Velocity components estimated: 1 (forward), 2 (planar) or 3 (3d)."""
        return {"forward": 1, "planar": 2, "3d": 3}[self.motion]


@dataclass(frozen=True)
class DopplerOptions:
    """Options of the Doppler-FFT baselines (:class:`mmphase.velocity.doppler.DopplerEstimator`).

    Attributes
    ----------
    front : FrontEndOptions
    doppler_angle : bool
        Convert with the angle of arrival like the phase method (default False: the paper's
        boresight conversion ``v = -v_r``).
    """

    front: FrontEndOptions = field(default_factory=FrontEndOptions)
    doppler_angle: bool = False


def _names(cls: type) -> set[str]:
    return {f.name for f in dataclasses.fields(cls)}


_FRONT = _names(FrontEndOptions)
_FUSION = _names(FusionOptions)
_VECTOR = _names(VectorOptions)
_PHASE = _names(PhaseOptions) - {"front", "fusion", "vector"}
_DOPPLER = _names(DopplerOptions) - {"front"}


def estimator_options(
    method: str, options: Mapping[str, Any] | None = None
) -> PhaseOptions | DopplerOptions:
    """The options of ``method`` from a flat keyword mapping (a command line's, a campaign
    manifest's): :func:`phase_options` or :func:`doppler_options`.

    Raises
    ------
    ConfigError
        An unknown method or option, or a value out of range.
    """
    if method in ("doppler", "doppler-interp"):
        return doppler_options(options)
    if method != "phase":
        raise ConfigError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    return phase_options(options)


def _check_names(given: Mapping[str, Any]) -> None:
    unknown = sorted(set(given) - _FRONT - _VECTOR - _PHASE - _DOPPLER - {"fusion"})
    if unknown:
        raise ConfigError(f"unknown estimator option {unknown[0]!r}")


def doppler_options(options: Mapping[str, Any] | None = None) -> DopplerOptions:
    """:class:`DopplerOptions` from a flat keyword mapping (the field names of
    :class:`FrontEndOptions` and ``doppler_angle``); the phase method's options are
    ignored (one mapping serves every method of a run).

    Raises
    ------
    ConfigError
        An unknown option, or a value out of range.
    """
    given = dict(options or {})
    _check_names(given)
    front = FrontEndOptions(**{k: v for k, v in given.items() if k in _FRONT})
    return DopplerOptions(front=front, **{k: v for k, v in given.items() if k in _DOPPLER})


def phase_options(options: Mapping[str, Any] | None = None) -> PhaseOptions:
    """:class:`PhaseOptions` from a flat keyword mapping: the field names of
    :class:`PhaseOptions`, :class:`FrontEndOptions` and :class:`VectorOptions`, and
    ``fusion`` (a mapping of :class:`FusionOptions` fields). A ``mount`` may be
    ``(forward_m, left_m, yaw_deg)``, as a manifest holds it; ``doppler_angle`` is ignored.

    Raises
    ------
    ConfigError
        An unknown option, or a value out of range.
    """
    given = dict(options or {})
    _check_names(given)
    front = FrontEndOptions(**{k: v for k, v in given.items() if k in _FRONT})
    vector = {k: v for k, v in given.items() if k in _VECTOR}
    mount = vector.get("mount")
    if mount is not None and not isinstance(mount, Mount):
        if not isinstance(mount, Sequence) or len(mount) != 3:
            raise ConfigError(f"mount must be (forward_m, left_m, yaw_deg), got {mount!r}")
        vector["mount"] = Mount(*mount)
    fusion = given.get("fusion") or {}
    if not isinstance(fusion, FusionOptions):
        if not isinstance(fusion, Mapping):
            raise ConfigError(f"fusion must be a mapping of fusion options, got {fusion!r}")
        bad = sorted(set(fusion) - _FUSION)
        if bad:
            raise ConfigError(f"unknown fusion option {bad[0]!r}")
        fusion = FusionOptions(**fusion)
    return PhaseOptions(
        front=front,
        fusion=fusion,
        vector=VectorOptions(**vector),
        **{k: v for k, v in given.items() if k in _PHASE},
    )
