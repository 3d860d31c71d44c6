"""Per-reflector measurement errors: the angle of arrival's standard error.

The radial velocity and its error come from the slow-time phase fit
(:func:`mmphase.velocity.dsp.fit_phase_slope`); the angle from the array vector
(:class:`mmphase.velocity.dsp.AngleEstimator`). This module gives the angle's error, which a
velocity-vector fit needs: for one point scatterer of amplitude ``A`` on channels at
``x_c`` half wavelengths, with complex noise of variance ``sigma^2`` on each channel's
mean over ``N`` loops (``sigma_n^2 / N``), the Cramer-Rao bound of the direction cosine
``u = sin(az) cos(el)`` is ``var(u) = sigma^2 / (2 pi^2 A^2 sum_c (x_c - mean x)^2)``.
An array that is not perfectly calibrated adds a bias of its own: channel phase errors of
rms ``eps`` lower the array coherence to about ``1 - eps^2`` and shift ``u`` by about
``eps / (pi sqrt(sum_c (x_c - mean x)^2))``, so the coherence says how large the bias
may be; ``u_floor`` adds what the coherence cannot see.

Several scatterers in one range bin (two static points at nearly the same range in
different directions) lower the coherence too, but they shift ``u`` far more for the
same loss: a power-weighted spread ``s_u`` of directions across an array of ``N``
channels costs a coherence of about ``pi^2 s_u^2 sum_c (x_c - mean x)^2 / N`` (a smooth
phase curvature over the aperture, not a per-channel scatter), so the bias may reach
``s_u = sqrt(N (1 - coherence)) / (pi sqrt(sum_c (x_c - mean x)^2))``. The two cannot be
told apart on one reflector, but the calibration's loss is common to every point
scatterer of the frame: given the frame's ``reference_coherence`` (its most coherent
reflector), the loss beyond it and beyond the noise's own share is taken as a spread of
directions.

The elevation has a calibration error of its own that no frame can see. On an array whose
only elevation baseline is one raised row (the AWR1843BOOST's TX1), ``w = sin(el)`` is
the phase between the two rows' beams over ``pi dz``: a phase offset of the raised row
shifts ``w`` of every reflector alike, and the elevation fit absorbs it whole (the
coherence does not drop). Channel errors are fixed for a recording, so the shift is common
to all of its reflectors and frames and passes to the velocity as a tilt,
``dvz ~ -vx dw`` (:func:`mmphase.velocity.motion.common_elevation_covariance`).
:func:`elevation_offset_sigma` gives its size from the same per-channel phase error that
``u_floor`` stands for on the azimuth aperture.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mmphase.velocity import dsp, kernels

__all__ = ["AngleCells", "angle_sigma", "elevation_offset_sigma", "origin_step_correction"]


@dataclass(frozen=True, eq=False)
class AngleCells:
    """The measured cells of one frame, as their angle error needs them.

    Attributes
    ----------
    channel_vectors : ndarray of complex, shape ``(channel, k)``
        TDM-compensated array vectors (mean over loops of each channel).
    positions : ndarray, shape ``(channel, 2)``
        Virtual positions (x azimuth, z elevation) in half wavelengths.
    noise_variance : float
        Noise variance of one complex range-bin value of one chirp and channel.
    n_loops : int
        Loops averaged into each element of ``channel_vectors``.
    az_deg, el_deg : ndarray, shape ``(k,)``
        Estimated azimuth and elevation, degrees.
    coherence : ndarray, shape ``(k,)``
        Array coherence of the angle fit (NaN: taken as 1).
    crb_scale, floor_scale : ndarray, shape ``(k,)``, optional
        Variance factors of the noise term and of the calibration terms (``u_floor`` and
        the coherence term) of a direction resolved beside another in its range bin
        (:class:`mmphase.velocity.split.TwoDirections`: ``crb_ratio``, and ``crb_ratio``
        times the cell's power over the direction's, the other direction's channel
        errors leaking in). None: 1. The elevation gets the same factors (the ratio is
        computed for the azimuth cosine: an approximation for ``3d``).
    """

    channel_vectors: np.ndarray
    positions: np.ndarray
    noise_variance: float
    n_loops: int
    az_deg: np.ndarray
    el_deg: np.ndarray
    coherence: np.ndarray
    crb_scale: np.ndarray | None = None
    floor_scale: np.ndarray | None = None


def angle_sigma(
    cells: AngleCells,
    *,
    u_floor: float = 0.0015,
    incoherence_scale: float = 1.0,
    reference_coherence: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Standard errors of azimuth and elevation of each reflector.

    Parameters
    ----------
    cells : AngleCells
        The cells' array vectors, the array, the noise and the angle fit, ``k`` cells.
    u_floor : float
        Direction-cosine error of the array's calibration (added in quadrature).
    incoherence_scale : float
        Multiplies the coherence term ``sqrt(1 - coherence) / (pi sqrt(spread))``.
    reference_coherence : float, optional
        Coherence of a single point scatterer on this array (the frame's best): the loss
        beyond it and beyond the noise's expected share is taken as a spread of directions
        in the bin (``sqrt(N loss) / (pi sqrt(spread))``). None: no such term.

    Returns
    -------
    az_sigma_rad, el_sigma_rad : ndarray, shape ``(k,)``
        Radians (the elevation one is infinite when the array has no elevation).

    Examples
    --------
    >>> pos = np.stack([np.arange(8.0), np.zeros(8)], axis=1)
    >>> a = np.exp(-1j * np.pi * pos[:, 0] * 0.0)[:, None]
    >>> cells = AngleCells(a, pos, 1e-4, 64, np.zeros(1), np.zeros(1), np.ones(1))
    >>> s_az, s_el = angle_sigma(cells, u_floor=0.0)
    >>> round(float(np.degrees(s_az[0])), 4), bool(np.isinf(s_el[0]))
    (0.0025, True)
    """
    crb_scale, floor_scale = cells.crb_scale, cells.floor_scale
    a = np.asarray(cells.channel_vectors)
    pos = np.asarray(cells.positions, dtype=np.float64).reshape(-1, 2)
    amp2 = np.mean(np.abs(a) ** 2, axis=0)  # (k,)
    var_a = max(float(cells.noise_variance), 0.0) / max(int(cells.n_loops), 1)
    fast = kernels.compiled()
    if fast is not None and amp2.dtype == np.float64:  # (float32 powers: numpy's rounding)
        found = _angle_sigma_compiled(
            fast, cells, amp2, pos, (var_a, u_floor, incoherence_scale, reference_coherence)
        )
        if found is not None:
            return found
    coh = np.clip(dsp.finite_copy(np.asarray(cells.coherence, dtype=np.float64), nan=1.0), 0.0, 1.0)
    n_chan = pos.shape[0]
    loss = 1.0 - coh
    excess = np.zeros_like(loss)
    if reference_coherence is not None and np.isfinite(reference_coherence) and n_chan > 1:
        ref_loss = 1.0 - min(max(float(reference_coherence), 0.0), 1.0)
        # expected loss of a point scatterer to the noise: (N - 1) sigma^2 / (N (A^2 + sigma^2))
        noise_loss = (n_chan - 1) / n_chan * var_a / (amp2 + var_a + 1e-300)
        excess = np.maximum(loss - ref_loss - noise_loss, 0.0)
        loss = loss - excess

    c_scale = 1.0 if crb_scale is None else np.asarray(crb_scale, dtype=np.float64)
    f_scale = 1.0 if floor_scale is None else np.asarray(floor_scale, dtype=np.float64)

    def cosine_sigma(coord: np.ndarray) -> np.ndarray:
        spread = _spread(coord)
        if spread <= 0:
            return np.full(amp2.shape, np.inf)
        with np.errstate(divide="ignore"):
            crb = var_a / (2 * np.pi**2 * np.maximum(amp2, 1e-300) * spread)
        mismatch = incoherence_scale * np.sqrt(loss) / (np.pi * np.sqrt(spread))
        directions = np.sqrt(n_chan * excess) / (np.pi * np.sqrt(spread))
        return np.sqrt(c_scale * crb + f_scale * (u_floor**2 + mismatch**2) + directions**2)

    az = np.radians(np.asarray(cells.az_deg, dtype=np.float64))
    el = np.radians(np.asarray(cells.el_deg, dtype=np.float64))
    # u = sin(az) cos(el): du = cos(az) cos(el) daz; w = sin(el): dw = cos(el) del
    s_az = cosine_sigma(pos[:, 0]) / np.maximum(np.cos(az) * np.cos(el), 0.05)
    s_el = cosine_sigma(pos[:, 1]) / np.maximum(np.cos(el), 0.05)
    return s_az, s_el


def _spread(coord: np.ndarray) -> float:
    """Squared deviations of the channels' coordinates from their mean, summed."""
    return float(((coord - coord.mean()) ** 2).sum())


@functools.lru_cache(maxsize=16)
def _array_spreads(positions: bytes) -> tuple[int, float, float]:
    """``(channels, spread x, spread z)`` of the ``(channel, 2)`` float64 positions (as
    bytes: one array's, computed once)."""
    pos = np.frombuffer(positions, dtype=np.float64).reshape(-1, 2)
    return pos.shape[0], _spread(pos[:, 0]), _spread(pos[:, 1])


def _angle_sigma_compiled(
    fast: Any, cells: AngleCells, amp2: np.ndarray, pos: np.ndarray, opts: tuple
) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`angle_sigma` on the numba kernel
    (:func:`mmphase.velocity.compiled_errors.angle_sigma`); None when a per-cell field
    is not a ``(k,)`` array (the numpy path broadcasts it)."""
    var_a, u_floor, incoherence_scale, reference = opts
    k = amp2.size
    ones = np.ones(k)
    per_cell = kernels.columns(
        k,
        amp2,
        cells.coherence,
        cells.az_deg,
        cells.el_deg,
        ones if cells.crb_scale is None else cells.crb_scale,
        ones if cells.floor_scale is None else cells.floor_scale,
    )
    if per_cell is None:
        return None
    return fast.angle_sigma(
        per_cell[0],
        per_cell[1],
        per_cell[2:4],
        per_cell[4:6],
        _array_spreads(np.ascontiguousarray(pos).tobytes()),
        (
            float(var_a),
            float(u_floor),
            float(incoherence_scale),
            math.nan if reference is None else float(reference),
            reference is not None,
        ),
    )


def elevation_offset_sigma(positions: np.ndarray, u_floor: float) -> float:
    """Standard error of ``w = sin(el)`` common to every reflector of a recording, from
    the array's calibration floor.

    ``u_floor`` is the azimuth direction-cosine error of residual per-channel phase errors
    of rms ``eps``: ``u_floor = eps / (pi sqrt(S_x))``, ``S_x = sum_c (x_c - mean x)^2``.
    The same errors shift the elevation cosine by ``eps / (pi sqrt(S_z))`` (the least-
    squares slope of the channels' phase errors over their heights), common to every
    reflector: ``u_floor sqrt(S_x / S_z)``. On the AWR1843BOOST's 12 virtual channels
    (``S_x = 47``, ``S_z = 8/3``) that is 4.2 ``u_floor``: the single raised row is a
    short baseline. Errors of one phase per TX rather than per channel would make it
    larger; a calibration's ``elevation_sigma_deg`` states its own.

    Parameters
    ----------
    positions : ndarray, shape ``(channel, 2)``
        Virtual positions (x azimuth, z elevation) in half wavelengths.
    u_floor : float
        The azimuth direction-cosine floor of :func:`angle_sigma`.

    Returns
    -------
    float
        Standard error of ``w`` (radians of elevation at zero elevation); 0 when the array
        has no elevation or no azimuth aperture.

    Examples
    --------
    >>> x = np.array([0, 1, 2, 3, 4, 5, 6, 7, 2, 3, 4, 5.0])
    >>> pos = np.stack([x, np.r_[np.zeros(8), np.ones(4)]], axis=1)
    >>> round(elevation_offset_sigma(pos, 0.0015), 5)
    0.0063
    """
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    s_x, s_z = _spread(pos[:, 0]), _spread(pos[:, 1])
    if not (s_x > 0 and s_z > 0 and u_floor > 0):
        return 0.0
    return float(u_floor) * float(np.sqrt(s_x / s_z))


def origin_step_correction(
    z: np.ndarray, times: np.ndarray, steps: np.ndarray, x: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Correction of the fitted phase step from the array's phase centre to its origin.

    When the radar turns, the line of sight to a static reflector turns in the radar
    frame during the frame, and each virtual channel's phase drifts by ``-pi x_c du/dt``
    (``x_c`` its position in half wavelengths): the channels' common slope is the range
    rate of the array's phase centre, not of the origin (channel position 0, where the
    radar frame and the angles are referred). Each channel's residual slope is measured
    from the phase change between the first and the second half of the frame and fitted
    by ``alpha + beta x_c``; ``alpha`` is the step at the origin minus the common one.

    Parameters
    ----------
    z : ndarray of complex, shape ``(loop, channel, k)``
    times : ndarray, shape ``(loop, channel)``
        Sample times in units of the slow-time step.
    steps : ndarray, shape ``(k,)``
        The common phase step per unit time, radians.
    x : ndarray, shape ``(channel,)``
        Channel positions along the azimuth axis, half wavelengths.

    Returns
    -------
    d_step, d_step_std : ndarray, shape ``(k,)``
        Radians per unit time (add ``d_step`` to ``steps``).
    """
    n_loop = z.shape[0]
    h = n_loop // 2
    if h < 2:
        k = z.shape[-1]
        return np.zeros(k), np.zeros(k)
    t = np.asarray(times, dtype=np.float64)
    fast = kernels.compiled()
    if fast is not None and np.isfinite(z).all() and np.isfinite(steps).all():
        frac = t[0] - t[0, 0]
        if np.array_equal(t, t[:, :1] + frac[None, :]):  # a time per loop plus per channel
            zt = np.ascontiguousarray(np.moveaxis(z, -1, 0), dtype=np.complex128)
            st = np.ascontiguousarray(steps, dtype=np.float64)
            xs = np.ascontiguousarray(x, dtype=np.float64)
            return fast.origin_step_correction(zt, np.ascontiguousarray(t[:, 0]), frac, st, xs)
    step = np.asarray(steps)[None, None, :]
    halves = _half_frame_means(z, t, steps, h)
    if halves is not None:
        a1, a2 = halves
    else:
        a1, a2 = _half_frame_means_slots(z, t, step, h)
    dt = float(t[n_loop - h :, 0].mean() - t[:h, 0].mean())
    prod = a2 * np.conj(a1)
    dphi = np.angle(prod)  # (channel, k)
    # weights: inverse phase-difference variance ~ |a|^2 (equal noise on the channels)
    w = np.abs(prod)
    xs = np.asarray(x, dtype=np.float64)[:, None]
    sw = w.sum(axis=0)
    sx, sxx = (w * xs).sum(axis=0), (w * xs * xs).sum(axis=0)
    sy, sxy = (w * dphi).sum(axis=0), (w * xs * dphi).sum(axis=0)
    det = sw * sxx - sx * sx
    ok = det > 1e-12 * np.maximum(sw, 1e-300) ** 2
    safe = np.where(ok, det, 1.0)
    beta = np.where(ok, (sw * sxy - sx * sy) / safe, 0.0)
    alpha = np.where(ok, (sy - beta * sx) / np.maximum(sw, 1e-300), 0.0)
    resid = dphi - alpha[None, :] - beta[None, :] * xs
    n_c = xs.shape[0]
    s2 = (w * resid**2).sum(axis=0) / np.maximum(sw, 1e-300) * n_c / max(n_c - 2, 1)
    # variance of the intercept of a weighted line fit
    var_alpha = np.where(ok, s2 * sxx / safe * sw / n_c, 0.0)
    return alpha / dt, np.sqrt(var_alpha) / dt


def _half_frame_means(
    z: np.ndarray, t: np.ndarray, steps: np.ndarray, h: int
) -> tuple[np.ndarray, np.ndarray] | None:
    """Each channel's demodulated mean over the first and the last ``h`` loops, ``(channel,
    k)`` each, when the sample times are a time per loop plus one per channel (TDM: every
    standard frame): the rotation splits into a loop and a channel factor, so the means are
    two batched matrix-vector products over contiguous memory; None otherwise."""
    frac = t[0] - t[0, 0]
    if not np.array_equal(t, t[:, :1] + frac[None, :]):
        return None
    n_loop = z.shape[0]
    st = np.asarray(steps, dtype=np.float64)
    zt = np.ascontiguousarray(np.moveaxis(z, -1, 0), dtype=np.complex128)  # (k, loop, chan)
    ra = np.exp(-1j * np.multiply.outer(st, t[:, 0]))[:, None, :]  # (k, 1, loop)
    rb = np.exp(-1j * np.multiply.outer(st, frac))  # (k, channel)
    lo, hi = slice(0, h), slice(n_loop - h, n_loop)
    a1 = (rb * np.matmul(ra[:, :, lo], zt[:, lo])[:, 0]).T / h
    a2 = (rb * np.matmul(ra[:, :, hi], zt[:, hi])[:, 0]).T / h
    return a1, a2


def _half_frame_means_slots(
    z: np.ndarray, t: np.ndarray, step: np.ndarray, h: int
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_half_frame_means` for any sample times ``(loop, channel)`` (``step``
    ``(1, 1, k)``)."""
    n_loop, n_chan, k = z.shape
    # the channels of one TX (a block of RX) share their sample times: one rotation per
    # TX slot, the same values as one per channel for a quarter of the work (and no
    # frame-sized temporaries)
    first = np.flatnonzero(np.concatenate(([True], t[0, 1:] != t[0, :-1])))
    n_rx = n_chan // first.size
    blocks = first.size * n_rx == n_chan and np.array_equal(first, np.arange(0, n_chan, n_rx))
    if blocks and np.array_equal(np.repeat(t[:, first], n_rx, axis=1), t):
        # per reflector and TX slot, the demodulated half-frame sums as matrix products:
        # (k, slot, 1, loop) rotations times (k, slot, loop, rx) samples
        n_slot = first.size
        rot = np.exp(-1j * step[0, 0][:, None, None, None] * t[:, first].T[None, :, None, :])
        zk = np.moveaxis(z, -1, 0).reshape(k, n_loop, n_slot, n_rx).transpose(0, 2, 1, 3)
        lo, hi = slice(0, h), slice(n_loop - h, n_loop)
        a1 = np.matmul(rot[..., lo], zk[:, :, lo]).reshape(k, n_chan).T / h
        a2 = np.matmul(rot[..., hi], zk[:, :, hi]).reshape(k, n_chan).T / h
    else:
        y = z * np.exp(-1j * step * t[:, :, None])
        a1 = y[:h].sum(axis=0) / h  # (channel, k): the mean over the first h loops
        a2 = y[n_loop - h :].sum(axis=0) / h
    return a1, a2
