"""Per-channel phase and gain calibration of the virtual array from static reflectors.

An uncalibrated board adds a phase (and gain) of its own to every virtual channel; the
angle of arrival is then biased, and with it the lateral velocity of a planar fit. A
static reflector seen from a moving radar has a direction that the motion alone gives:
its radial velocity is ``v_r = -u . v``, so with the radar velocity ``v`` known (a truth
file, or the straight-run assumption ``vy = 0``, or the estimate itself) the azimuth is
``beta +- acos(-v_r / (|v| cos el))`` (``beta`` the direction of motion; the sign from the
array). Each such observation says what the array vector should have been; the channels'
factors are the principal eigenvector of the observations' normalised outer products
(a rank-one fit). Iterating re-estimates the motion and the reflectors with the new
calibration.

The direction of motion must be known: from a truth file (``--truth``), or the
assumption that the recording drives straight along boresight (``--straight``); the speed
is the planar fit's (it does not depend on a boresight offset, and a 1 % error of the
speed would turn a reflector 30 degrees off the motion by a degree). A velocity
estimated by the planar fit itself cannot serve: a phase that grows linearly across the
array (a boresight offset, the main effect of uncalibrated channels on ``vy``) rotates the
fitted velocity by the same angle and stays invisible.

The file that holds the factors is read and written by :mod:`mmphase.io.calibration`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from mmphase.errors import ConfigError, DataError
from mmphase.radar.config import RadarConfig
from mmphase.velocity.options import PhaseOptions, VectorOptions
from mmphase.velocity.results import FrameEstimate

if TYPE_CHECKING:
    from mmphase.velocity.phase import PhaseEstimator

__all__ = [
    "CalibrationObservations",
    "calibrate_capture",
    "channel_factors",
    "motion_azimuth",
    "residual_angle_sigma",
    "unobserved_elevation_sigma",
]


def motion_azimuth(
    radial_velocity: np.ndarray,
    velocity: np.ndarray,
    az_measured_deg: np.ndarray,
    el_deg: np.ndarray,
    *,
    min_sin: float = 0.25,
) -> np.ndarray:
    """Azimuth of static reflectors from their radial velocity and the radar's velocity.

    Parameters
    ----------
    radial_velocity : ndarray, shape ``(k,)``
        m/s, positive receding.
    velocity : ndarray, shape ``(2,)`` or ``(3,)``
        Radar velocity ``(vx, vy[, vz])`` in the radar frame (REP 103), m/s.
    az_measured_deg : ndarray, shape ``(k,)``
        The array's azimuth (positive right): picks one of the two solutions.
    el_deg : ndarray, shape ``(k,)``
        Elevation, degrees.
    min_sin : float
        Reflectors closer than ``asin(min_sin)`` to the direction of motion give NaN
        (their radial velocity hardly changes with the angle).

    Returns
    -------
    ndarray, shape ``(k,)``
        Degrees, positive right; NaN where not determined.

    Examples
    --------
    >>> vr = -np.cos(np.radians([30.0, -20.0])) * 0.4
    >>> motion_azimuth(vr, np.array([0.4, 0.0]), np.array([29.0, -21.0]), np.zeros(2)).round(6)
    array([ 30., -20.])
    """
    v = np.asarray(velocity, dtype=np.float64)
    vr = np.asarray(radial_velocity, dtype=np.float64)
    el = np.radians(np.asarray(el_deg, dtype=np.float64))
    s = math.hypot(v[0], v[1])
    if s <= 0:
        return np.full(vr.shape, np.nan)
    along = vr + (v[2] * np.sin(el) if v.size == 3 else 0.0)  # remove the vertical part
    c = -along / (s * np.cos(el))
    beta = math.atan2(-v[1], v[0])  # azimuth (positive right) of the direction of motion
    ok = np.abs(c) <= 1.0
    d = np.arccos(np.clip(c, -1.0, 1.0))
    meas = np.radians(np.asarray(az_measured_deg, dtype=np.float64))
    a1, a2 = beta + d, beta - d
    pick = np.where(
        np.abs(np.angle(np.exp(1j * (a1 - meas)))) <= np.abs(np.angle(np.exp(1j * (a2 - meas)))),
        a1,
        a2,
    )
    ok &= np.abs(np.sin(d)) >= min_sin
    return np.where(ok, np.degrees(np.angle(np.exp(1j * pick))), np.nan)


@dataclass
class CalibrationObservations:
    """Array vectors of static reflectors and the directions they should have had."""

    vectors: list[np.ndarray]
    u: list[float]
    w: list[float]
    weight: list[float]

    @classmethod
    def empty(cls) -> CalibrationObservations:
        return cls([], [], [], [])

    def add(self, vector: np.ndarray, az_deg: float, el_deg: float, weight: float) -> None:
        """One observation: the measured vector and the true azimuth/elevation (deg)."""
        az, el = math.radians(az_deg), math.radians(el_deg)
        self.vectors.append(np.asarray(vector, dtype=np.complex128))
        self.u.append(math.sin(az) * math.cos(el))
        self.w.append(math.sin(el))
        self.weight.append(float(weight))

    def __len__(self) -> int:
        return len(self.vectors)


def channel_factors(
    obs: CalibrationObservations,
    positions: np.ndarray,
    *,
    keep_linear_from: np.ndarray | None = None,
) -> np.ndarray:
    """The board's per-channel factors ``g`` (measured = true * g) from observations.

    Parameters
    ----------
    obs : CalibrationObservations
    positions : ndarray, shape ``(channel, 2)``
        Virtual positions (x, z) in half wavelengths.
    keep_linear_from : ndarray of complex, shape ``(channel,)``, optional
        Factors whose phase ramp across the array (least-squares linear in x and z) is
        kept: the fitted factors' own ramp is replaced by it (the directions came from an
        estimated motion, which cannot see a ramp).

    Returns
    -------
    ndarray of complex, shape ``(channel,)``
        Channel 0 real positive, mean gain 1.
    """
    if len(obs) == 0:
        raise DataError("calibration: no static reflector observation to fit")
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    a = np.stack(obs.vectors)  # (n, C)
    steer = np.exp(
        1j * np.pi * (np.outer(obs.u, pos[:, 0]) + np.outer(obs.w, pos[:, 1]))
    )  # undoes the direction
    r = a * steer
    r = r / np.maximum(np.linalg.norm(r, axis=1, keepdims=True), 1e-300)
    wts = np.asarray(obs.weight, dtype=np.float64)
    m = (r.T * wts) @ np.conj(r)  # sum_i w_i r_i r_i^H: (C, C), g its principal vector
    _, vecs = np.linalg.eigh(m)
    g = vecs[:, -1]
    g = g * np.exp(-1j * np.angle(g[0]))
    g = g / np.mean(np.abs(g))
    if keep_linear_from is not None:
        ref = np.asarray(keep_linear_from, dtype=np.complex128)
        g = _with_ramp_of(g, ref, pos)
    return g


def _ramp(phase: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Least-squares plane ``c0 + cx x + cz z`` through the (unwrapped-near-zero) phases."""
    cols = [np.ones(len(phase)), pos[:, 0]]
    if np.unique(pos[:, 1]).size > 1:
        cols.append(pos[:, 1])
    design = np.stack(cols, axis=1)
    coef, *_ = np.linalg.lstsq(design, phase, rcond=None)
    return design @ coef


def _with_ramp_of(g: np.ndarray, ref: np.ndarray, pos: np.ndarray) -> np.ndarray:
    ph = np.angle(g * np.conj(ref))  # the update relative to the reference, small
    ph_new = ph - _ramp(ph, pos)
    out = np.abs(g) * np.exp(1j * (np.angle(ref) + ph_new))
    return out * np.exp(-1j * np.angle(out[0]))


def calibrate_capture(
    capture: Any,
    config: RadarConfig,
    *,
    truth: dict[int, np.ndarray] | None = None,
    straight: bool = False,
    passes: int = 3,
    frames: tuple[int, int | None] = (0, None),
    initial: np.ndarray | None = None,
    options: PhaseOptions | None = None,
) -> tuple[np.ndarray, dict[str, Any]]:
    """Per-channel factors of a board from the static reflectors of a recording.

    Parameters
    ----------
    capture : Capture
        From :func:`mmphase.radar.capture.open_capture` (``len()`` and ``frame(i)`` or
        ``raw_frame(i)``).
    config : RadarConfig
    truth : dict of int to ndarray, optional
        Radar velocity ``(vx, vy)`` per frame (REP 103), e.g. from
        :func:`mmphase.io.calibration.read_truth_velocity`.
    straight : bool
        Without ``truth``: the recording drives straight along boresight (``vy = 0``,
        ``vx`` estimated). One of the two is needed.
    passes : int
        Estimate-and-fit passes (each re-runs the planar estimator with the latest
        calibration).
    frames : (int, int or None)
        Frame range ``start, stop`` (None: to the end).
    initial : ndarray of complex, shape ``(channel,)``, optional
        Starting factors (default: the config's compensation inverted, else ones).
    options : PhaseOptions, optional
        Of the estimator; its ``motion`` and ``channel_calibration`` are set by each pass.
        Default: the defaults without splitting merged cells (a resolved direction's array
        vector is fitted to a steering vector of the current calibration, which would pull
        the fit to itself).

    Returns
    -------
    factors : ndarray of complex, shape ``(n_tx * n_rx,)``
        ``measured = true * factor``.
    info : dict
        ``observations``, ``frames_used``, ``motion`` (``truth`` or ``straight``),
        ``passes``, ``angle_sigma_deg``, ``elevation_sigma_deg``.

    Raises
    ------
    ConfigError
        Neither ``truth`` nor ``straight``.
    DataError
        Too few usable static-reflector observations.
    """
    from mmphase.velocity.phase import PhaseEstimator

    n_chan = config.n_tx * config.n_rx
    if initial is None:
        comp = config.channel_compensation
        initial = np.ones(n_chan, complex) if comp is None else 1.0 / comp
    g = np.asarray(initial, dtype=np.complex128)
    positions = config.virtual_positions.reshape(-1, 2)
    start, stop = frames
    stop = len(capture) if stop is None else min(stop, len(capture))
    if truth is None and not straight:
        raise ConfigError(
            "calibration needs the motion: a truth file or the straight-run assumption"
        )
    if options is None:
        options = PhaseOptions(vector=VectorOptions(split_directions=False))
    obs = CalibrationObservations.empty()
    n_frames = 0
    for _ in range(max(int(passes), 1)):
        est = PhaseEstimator(
            config, dataclasses.replace(options, motion="planar", channel_calibration=1.0 / g)
        )
        obs, n_frames = _observe(capture, est, range(max(start, 0), stop), truth)
        if len(obs) < 2 * n_chan:
            raise DataError(
                f"calibration: {len(obs)} static-reflector observations (need >= {2 * n_chan}): "
                "the recording needs motion (>= 2 cm/s) and static reflectors off the "
                "direction of motion"
            )
        g = channel_factors(obs, positions)
    info = {
        "observations": len(obs),
        "frames_used": n_frames,
        "motion": "truth" if truth is not None else "straight",
        "passes": passes,
        "angle_sigma_deg": round(math.degrees(residual_angle_sigma(obs, g, positions)), 6),
        "elevation_sigma_deg": round(
            math.degrees(unobserved_elevation_sigma(initial, g, positions)), 6
        ),
    }
    return g, info


def _observe(
    capture: Any, estimator: PhaseEstimator, frames: range, truth: dict[int, np.ndarray] | None
) -> tuple[CalibrationObservations, int]:
    """One pass's static-reflector observations and the number of frames that gave any."""
    obs = CalibrationObservations.empty()
    n_frames = 0
    for i in frames:
        fe = (
            estimator.process_raw(capture.raw_frame(i), i)
            if hasattr(capture, "raw_frame")
            else estimator.process(capture.frame(i), i)
        )
        vectors = estimator.last_channel_vectors
        n_frames += vectors is not None and _add_observations(obs, fe, vectors, truth)
    return obs, n_frames


def _motion_of(fe: FrameEstimate, truth: dict[int, np.ndarray] | None) -> np.ndarray | None:
    """The radar velocity ``(vx, vy)`` of a frame for the calibration: the direction of
    motion from the truth (or boresight), the speed from the fit (a 1 % error of the speed
    turns a reflector 30 deg off the motion by 1 deg, and the fitted speed does not depend
    on the array's boresight offset); None when the frame cannot serve."""
    if fe.status != "ok" or fe.n_reflectors < 2:
        return None
    speed_est = math.hypot(fe.velocity_mps, fe.velocity_y_mps)
    if truth is None:
        return np.array([speed_est, 0.0])
    t = truth.get(fe.frame)
    if t is not None and np.hypot(*t) > 0:
        return speed_est * t / np.hypot(*t)
    return None


def _add_observations(
    obs: CalibrationObservations,
    fe: FrameEstimate,
    vectors: np.ndarray,
    truth: dict[int, np.ndarray] | None,
) -> bool:
    """Add the used reflectors of one frame (array ``vectors``, shape ``(channel, k)``) with
    the azimuths the motion gives them; True when the frame was usable."""
    v = _motion_of(fe, truth)
    if v is None or not np.all(np.isfinite(v)):
        return False
    speed = math.hypot(v[0], v[1])
    if speed < 0.02:
        return False  # too slow: the radial velocity hardly fixes the angle
    used = [j for j, r in enumerate(fe.reflectors) if r.used]
    if len(used) < 2:
        return False
    vr = np.array([fe.reflectors[j].radial_velocity_mps for j in used])
    s_vr = np.array([fe.reflectors[j].radial_velocity_std_mps for j in used])
    az = np.array([fe.reflectors[j].angle_deg for j in used])
    el = np.array([fe.reflectors[j].elevation_deg for j in used])
    az_m = motion_azimuth(vr, v, az, el)
    beta = math.atan2(-v[1], v[0])
    for j, a_true, e, sv in zip(used, az_m, el, s_vr, strict=True):
        if not math.isfinite(a_true):
            continue
        sin_d = abs(math.sin(math.radians(a_true) - beta))
        s_az = sv / (speed * max(sin_d, 1e-3))
        obs.add(vectors[:, j], a_true, e, 1.0 / (s_az**2 + 1e-6))
    return True


def unobserved_elevation_sigma(
    initial: np.ndarray, factors: np.ndarray, positions: np.ndarray
) -> float:
    """Elevation error the calibration leaves: the phase offset of the elevated channel
    row is not observable from static reflectors whose elevations come from the same
    array, so it keeps the board's error, taken as large as the per-channel corrections
    the calibration did make in the azimuth row (rms about their linear ramp).

    An offset ``phi`` of a row raised by ``dz`` half wavelengths shifts ``sin(el)`` by
    ``phi / (pi dz)``.

    Parameters
    ----------
    initial, factors : ndarray of complex, shape ``(channel,)``
        The factors before and after calibration.
    positions : ndarray, shape ``(channel, 2)``
        Virtual positions (x, z) in half wavelengths.

    Returns
    -------
    float
        Radians (0 when the array has no elevated row).
    """
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    z = pos[:, 1]
    low = z == z.min()
    dz = float(z.max() - z.min())
    if dz <= 0 or low.sum() < 3:
        return 0.0
    rel = np.angle(np.asarray(factors) * np.conj(np.asarray(initial)))[low]
    rel = np.angle(np.exp(1j * (rel - rel[0])))
    x = pos[low, 0]
    design = np.stack([np.ones(x.size), x], axis=1)
    coef, *_ = np.linalg.lstsq(design, rel, rcond=None)
    resid = rel - design @ coef
    phi = math.sqrt(float((resid**2).sum()) / max(x.size - 2, 1))
    return math.asin(min(phi / (math.pi * dz), 1.0))


def residual_angle_sigma(
    obs: CalibrationObservations, factors: np.ndarray, positions: np.ndarray
) -> float:
    """Robust spread of the observations' azimuth errors left after calibrating with
    ``factors``: the calibration's own angle uncertainty.

    Each observation's vector, corrected by ``factors`` and with its expected direction
    removed, keeps a phase ramp ``-pi du x`` across the array; ``du`` is its azimuth
    direction-cosine error (a least-squares plane fit in ``x`` and ``z``). What the fit
    could not absorb (elevation coupling of a channel row, direction-dependent errors)
    shows as their spread; ``1.4826 MAD`` of ``du`` keeps stray reflectors out. The
    spread also holds the observations' noise, so it bounds the angle error common to a
    recording from above.

    Returns
    -------
    float
        Radians (direction cosine near boresight; NaN without observations).
    """
    if len(obs) == 0:
        return float("nan")
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    a = np.stack(obs.vectors) / np.asarray(factors, dtype=np.complex128)[None, :]
    steer = np.exp(1j * np.pi * (np.outer(obs.u, pos[:, 0]) + np.outer(obs.w, pos[:, 1])))
    r = a * steer
    r = r * np.exp(-1j * np.angle(r.sum(axis=1, keepdims=True)))  # phases near zero
    ph = np.angle(r)  # (n, C)
    cols = [np.ones(len(pos)), pos[:, 0]]
    if np.unique(pos[:, 1]).size > 1:
        cols.append(pos[:, 1])
    design = np.stack(cols, axis=1)
    coef, *_ = np.linalg.lstsq(design, ph.T, rcond=None)  # (p, n)
    du = -coef[1] / np.pi
    return float(1.4826 * np.median(np.abs(du - np.median(du))))
