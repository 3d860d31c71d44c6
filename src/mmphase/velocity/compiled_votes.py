"""numba kernel of the consensus weights (part of the optional ``fast`` extra).

:func:`vote_weights` is ``PhaseEstimator._votes``: each reflector's quality, shared vote,
forward-speed error and eligibility, from pairwise comparisons of a frame's few
reflectors, in one compiled pass instead of some 35 numpy calls. Every value is an
elementwise operation of numpy's (no sums), so the values are numpy's bit for bit.
:mod:`mmphase.velocity.compiled` re-exports it.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from mmphase.velocity.compiled_vector import nan_maximum

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
def vote_weights(
    cols: tuple, opts: tuple
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """``PhaseEstimator._votes`` of ``k`` reflectors.

    Parameters
    ----------
    cols : tuple of 8 ndarray of float64, shape ``(k,)``
        ``(v, vr, vr_sig, cosb, fbins, coh, az, ranges)``: forward speed, radial
        velocity and its error (m/s), cosine off boresight, fractional range bin, array
        coherence (NaN: none), azimuth with NaN as 0 (deg), range (m).
    opts : tuple of float
        ``(incoherence_scale, min_cos, min_separation + 0.5, articulation_m,
        articulation_mps)``.

    Returns
    -------
    quality, share, sig, eligible : ndarray, shape ``(k,)``
        float64, int64, float64 (m/s), bool.
    """
    v, vr, vr_sig, cosb, fbins, coh, az, ranges = cols
    scale, min_cos, bin_gap, art_m, art_mps = opts
    k = v.size
    c = np.empty(k)
    sig = np.empty(k)
    eligible = np.empty(k, dtype=np.bool_)
    for i in range(k):
        ci = coh[i] if math.isfinite(coh[i]) else 1.0
        c[i] = min(max(ci, 0.0), 1.0)
        s = vr_sig[i] / nan_maximum(cosb[i], 1e-6)
        sig[i] = math.hypot(s, scale * abs(v[i]) * (1.0 - c[i]))
        eligible[i] = math.isfinite(v[i]) and math.isfinite(sig[i]) and cosb[i] >= min_cos
    share = np.empty(k, dtype=np.int64)
    quality = np.empty(k)
    for i in range(k):
        n_same = 0
        articulated = False
        floor_i = 0.003 + 0.01 * abs(vr[i])
        for j in range(k):
            d_vr = vr[j] - vr[i]
            tol = nan_maximum(4 * math.hypot(vr_sig[i], vr_sig[j]), floor_i)
            d_az = abs(az[i] - az[j])
            if (
                abs(fbins[i] - fbins[j]) <= bin_gap
                and abs(d_vr) <= tol
                and not d_az > 5.0
                and eligible[j]
            ):
                n_same += 1
            if (
                abs(ranges[i] - ranges[j]) <= art_m
                and not d_az > 15.0
                and math.isfinite(d_vr)
                and abs(d_vr) > nan_maximum(tol, art_mps)
            ):
                articulated = True
        share[i] = max(n_same, 1)
        quality[i] = c[i] ** 2 * (0.25 if articulated else 1.0)
    return quality, share, sig, eligible
