"""numba kernels of the vector models' error terms (part of the optional ``fast`` extra).

:func:`angle_sigma` is :func:`mmphase.velocity.measure.angle_sigma` after its inputs are
prepared (the cells' mean channel power, the array's spreads); :func:`fit_covariance`
is the covariance a vector fit reports: its own with
:func:`mmphase.velocity.motion.planar_elevation_covariance`,
:func:`mmphase.velocity.motion.common_elevation_covariance` and
:func:`mmphase.velocity.motion.common_angle_covariance` added. Each replaces some 40
numpy calls on arrays of a few cells with one compiled loop; the operations are the
numpy functions' in their order, so values agree with them to rounding (the matrix
products sum in another order). :mod:`mmphase.velocity.compiled` re-exports them.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from mmphase.velocity.compiled_vector import DEG_TO_RAD, nan_maximum

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")

_BIG = float(np.finfo(np.float64).max)
_RAD = 180.0 / math.pi  # numpy's degrees: x * (180 / pi)


@_jit
def _finite(x: float, nan: float, posinf: float, neginf: float) -> float:  # pragma: no cover
    """``np.nan_to_num`` of one float."""
    if x != x:
        return nan
    if x == math.inf:
        return posinf
    if x == -math.inf:
        return neginf
    return x


@_jit
def _sigma(
    spread: float, var_a: float, amp2: float, terms: tuple
) -> float:  # pragma: no cover - compiled
    """``cosine_sigma`` of one cell; ``terms`` is ``(loss, excess, c_scale, f_scale,
    u_floor, incoherence_scale, n_chan)``."""
    loss, excess, c_scale, f_scale, u_floor, inc, n_chan = terms
    if spread <= 0:
        return math.inf
    crb = var_a / (2 * math.pi**2 * nan_maximum(amp2, 1e-300) * spread)
    mismatch = inc * math.sqrt(loss) / (math.pi * math.sqrt(spread))
    directions = math.sqrt(n_chan * excess) / (math.pi * math.sqrt(spread))
    return math.sqrt(c_scale * crb + f_scale * (u_floor**2 + mismatch**2) + directions**2)


@_jit
def angle_sigma(
    amp2: np.ndarray,
    coherence: np.ndarray,
    angles: tuple,
    scales: tuple,
    array: tuple,
    opts: tuple,
) -> tuple:  # pragma: no cover - compiled
    """``measure.angle_sigma`` of ``k`` cells.

    ``amp2`` ``(k,)``: each cell's mean channel power; ``angles``: ``(az_deg, el_deg)``;
    ``scales``: ``(crb_scale, floor_scale)`` (ones for None); ``array``: ``(n_chan,
    spread_x, spread_z)`` (the squared deviations of the positions from their mean,
    summed); ``opts``: ``(var_a, u_floor, incoherence_scale, reference_coherence,
    has_reference)``. Returns ``(s_az, s_el)``, radians.
    """
    az_deg, el_deg = angles
    c_scale, f_scale = scales
    n_chan, spread_x, spread_z = array
    var_a, u_floor, inc, ref, has_ref = opts
    k = amp2.size
    s_az = np.empty(k)
    s_el = np.empty(k)
    use_ref = has_ref and math.isfinite(ref) and n_chan > 1
    ref_loss = 1.0 - min(max(ref, 0.0), 1.0) if use_ref else 0.0
    noise_scale = (n_chan - 1) / n_chan * var_a
    for i in range(k):
        coh = min(max(_finite(coherence[i], 1.0, _BIG, -_BIG), 0.0), 1.0)
        loss = 1.0 - coh
        excess = 0.0
        if use_ref:
            noise_loss = noise_scale / (amp2[i] + var_a + 1e-300)
            excess = nan_maximum(loss - ref_loss - noise_loss, 0.0)
            loss = loss - excess
        terms = (loss, excess, c_scale[i], f_scale[i], u_floor, inc, float(n_chan))
        az = az_deg[i] * DEG_TO_RAD
        el = el_deg[i] * DEG_TO_RAD
        s_az[i] = _sigma(spread_x, var_a, amp2[i], terms) / nan_maximum(
            math.cos(az) * math.cos(el), 0.05
        )
        s_el[i] = _sigma(spread_z, var_a, amp2[i], terms) / nan_maximum(math.cos(el), 0.05)
    return s_az, s_el


@_jit
def _radial_rows(
    az_deg: np.ndarray, el_rad: np.ndarray, p: int
) -> np.ndarray:  # pragma: no cover - compiled
    """``-line_of_sight(az_deg, degrees(el_rad), p)``: the design rows ``(k, p)``."""
    k = az_deg.size
    a = np.empty((k, p))
    for i in range(k):
        az = az_deg[i] * DEG_TO_RAD
        el = el_rad[i] * _RAD * DEG_TO_RAD
        ce = math.cos(el)
        a[i, 0] = -(math.cos(az) * ce)
        a[i, 1] = -(-math.sin(az) * ce)
        if p == 3:
            a[i, 2] = -math.sin(el)
    return a


@_jit
def _add_outer(cov: np.ndarray, dv: np.ndarray, scale: float) -> None:  # pragma: no cover
    """``cov += scale * outer(dv, dv)``."""
    p = dv.size
    for r in range(p):
        for c in range(p):
            cov[r, c] += scale * (dv[r] * dv[c])


@_jit
def _planar_elevation(
    cov: np.ndarray,
    v: np.ndarray,
    sens: np.ndarray,
    az_deg: np.ndarray,
    el_rad: np.ndarray,
    s: np.ndarray,
) -> np.ndarray:  # pragma: no cover - compiled
    """``planar_elevation_covariance``: ``cov`` with the elevations' errors added."""
    p, k = sens.shape
    a = _radial_rows(az_deg, el_rad, 2)
    first = np.empty(k)
    bias = np.empty(k)
    for i in range(k):
        along = a[i, 0] * v[0] + a[i, 1] * v[1]
        first[i] = math.tan(el_rad[i]) * along * s[i]
        bias[i] = -math.expm1(-0.5 * s[i] ** 2) * along
    out = cov.copy()
    dv = np.zeros(p)
    for r in range(p):
        for i in range(k):
            dv[r] += sens[r, i] * bias[i]
        for c in range(p):
            acc = 0.0
            for i in range(k):
                acc += sens[r, i] * first[i] ** 2 * sens[c, i]
            out[r, c] += acc
    _add_outer(out, dv, 1.0)
    return out


@_jit
def _common_elevation(
    cov: np.ndarray,
    v: np.ndarray,
    sens: np.ndarray,
    az_deg: np.ndarray,
    el_rad: np.ndarray,
    sigma: float,
) -> np.ndarray:  # pragma: no cover - compiled
    """``common_elevation_covariance``: ``cov`` with a common elevation offset added."""
    p, k = sens.shape
    a0 = _radial_rows(az_deg, el_rad, p)
    extra = np.zeros((p, p))
    el1 = np.empty(k)
    d = math.sin(sigma)
    for sign in (1.0, -1.0):
        for i in range(k):
            w = math.sin(el_rad[i]) - sign * d
            el1[i] = math.asin(min(max(w, -1.0), 1.0)) if w == w else w
        a1 = _radial_rows(az_deg, el1, p)
        dv = np.zeros(p)
        for i in range(k):
            change = 0.0
            for j in range(p):
                change += (a1[i, j] - a0[i, j]) * v[j]
            for r in range(p):
                dv[r] += sens[r, i] * change
        _add_outer(extra, dv, 0.5)
    return cov + extra


@_jit
def fit_covariance(
    cov: np.ndarray,
    v: np.ndarray,
    sens: np.ndarray,
    angles: tuple,
    el_sigma: np.ndarray,
    sigmas: tuple,
) -> tuple:  # pragma: no cover - compiled
    """A finite vector fit's covariance with the angle terms added.

    ``cov`` ``(p, p)``, ``v`` ``(p,)`` and ``sens`` ``(p, k)`` are the fit's; ``angles``:
    ``(az_deg, el_deg)`` of its ``k`` cells; ``el_sigma`` ``(k,)``: their elevations'
    errors, radians (``p == 2`` only); ``sigmas``: ``(common elevation, common azimuth)``
    offset errors, radians. Returns ``(planar, total)``: the fit's covariance with the
    elevations' errors (``p == 2``; ``cov`` itself in 3-D) and that with both common
    offsets added too.
    """
    az_deg, el_deg = angles
    el_sigma_common, az_sigma_common = sigmas
    p, k = sens.shape
    el_rad = np.empty(k)
    for i in range(k):
        el_rad[i] = _finite(el_deg[i], 0.0, _BIG, -_BIG) * DEG_TO_RAD
    planar = cov.copy()
    if p == 2:
        s = np.empty(k)
        for i in range(k):
            s[i] = _finite(el_sigma[i], 0.0, 0.0, -_BIG)
        planar = _planar_elevation(cov, v, sens, az_deg, el_rad, s)
    total = planar.copy()
    if el_sigma_common > 0:
        total = _common_elevation(planar, v, sens, az_deg, el_rad, el_sigma_common)
    if az_sigma_common > 0:
        j = np.zeros(p)
        j[0], j[1] = -v[1], v[0]
        _add_outer(total, j, az_sigma_common**2)
    return planar, total
