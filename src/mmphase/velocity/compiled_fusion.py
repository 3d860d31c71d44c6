"""numba kernel of the forward consensus (part of the optional ``fast`` extra).

:func:`fuse_forward` is :func:`mmphase.velocity.motion.fuse_velocities` after the votes
are weighted: the proposals' support, the winner and the three re-centred weighted means,
in one compiled pass instead of some 60 numpy calls on arrays of a few reflectors. Sums
run in order (numpy's are pairwise and BLAS's blocked), so values agree with the numpy
path to rounding. :mod:`mmphase.velocity.compiled` re-exports it.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
def _median(x: np.ndarray) -> float:  # pragma: no cover - compiled
    """Median of a finite 1-D array (the mean of the two middle values when even)."""
    srt = np.sort(x)
    n = srt.size
    m = n // 2
    return srt[m] if n % 2 else (srt[m - 1] + srt[m]) / 2


@_jit
def _weighted_mean(w: np.ndarray, v: np.ndarray) -> float:  # pragma: no cover - compiled
    """``(w v).sum() / w.sum()``."""
    num = 0.0
    den = 0.0
    for i in range(v.size):
        num += w[i] * v[i]
        den += w[i]
    return num / den


@_jit
def _recentre(
    v: np.ndarray, s: np.ndarray, center: float, inlier: np.ndarray, tol: tuple
) -> np.ndarray:  # pragma: no cover - compiled
    """The reflectors within the tolerance of ``center`` (the inliers' median error)."""
    k_sigma, abs_tol, rel_tol = tol
    k = v.size
    m = _median(s[inlier])
    floor = abs_tol + rel_tol * abs(center)
    out = np.empty(k, dtype=np.bool_)
    for i in range(k):
        out[i] = abs(v[i] - center) <= max(k_sigma * math.sqrt(s[i] ** 2 + m**2), floor)
    return out


@_jit
def _proposals(
    v: np.ndarray, s: np.ndarray, q: np.ndarray, prior: np.ndarray, opts: tuple
) -> tuple:  # pragma: no cover - compiled
    """Each proposal's neighbourhood ``close`` ``(k, k)`` and score (support less the
    near-tie term): ``opts`` is ``fuse_forward``'s."""
    k_sigma, abs_tol, rel_tol, _, prior_bonus, previous, has_prev, gate, previous_bonus = opts
    k = v.size
    floor = abs_tol + rel_tol * abs(_median(v))
    close = np.zeros((k, k), dtype=np.bool_)
    support = np.zeros(k)
    spread = np.zeros(k)
    for i in range(k):
        s_prior = 0.0
        s_err = 0.0
        n = 0
        for j in range(k):
            sj = min(s[i], s[j])
            if abs(v[i] - v[j]) <= max(k_sigma * math.sqrt(s[j] ** 2 + sj**2), floor):
                close[i, j] = True
                n += 1
                support[i] += q[j]
                s_prior += prior[j]
                s_err += s[j]
        support[i] += prior_bonus * s_prior / n
        if has_prev and math.isfinite(previous) and abs(v[i] - previous) <= gate:
            support[i] += previous_bonus
        spread[i] = s_err / max(n, 1)
    return close, support - 1e-3 * spread / spread.max()


@_jit
def fuse_forward(
    v: np.ndarray, sigma: np.ndarray, prior: np.ndarray, q: np.ndarray, opts: tuple
) -> tuple:  # pragma: no cover - compiled
    """``fuse_velocities`` of ``k >= 1`` finite velocities ``v`` and errors ``sigma``
    with the votes' ``prior`` and ``q`` weights.

    ``opts``: ``(k_sigma, abs_tol_mps, rel_tol, precision_mps, prior_bonus, previous,
    has_previous, previous_gate_mps, previous_bonus)``. Returns ``(velocity, std,
    inlier)``.
    """
    k_sigma, abs_tol, rel_tol, precision = opts[0], opts[1], opts[2], opts[3]
    k = v.size
    s = np.empty(k)
    for i in range(k):
        s[i] = max(sigma[i], 1e-6)
    qs = np.empty(k)
    for i in range(k):
        qs[i] = q[i] / (1.0 + (s[i] / precision) ** 2)
    close, score = _proposals(v, s, qs, prior, opts)
    best = np.argmax(score)
    inlier = close[best].copy()
    w = np.empty(k)
    for _ in range(3):
        total = 0.0
        for i in range(k):
            w[i] = qs[i] * inlier[i] / s[i] ** 2
            total += w[i]
        if total <= 0:
            break
        center = _weighted_mean(w, v)
        inlier = _recentre(v, s, center, inlier, (k_sigma, abs_tol, rel_tol))
        if not inlier.any():
            inlier[best] = True
    n = 0
    for i in range(k):
        w[i] = inlier[i] / s[i] ** 2
        n += inlier[i]
    total = w.sum()
    internal = 1.0 / math.sqrt(total)
    center = _weighted_mean(w, v)
    scatter = 0.0
    if n > 1:
        acc = 0.0
        for i in range(k):
            acc += w[i] / total * (v[i] - center) ** 2
        scatter = math.sqrt(acc * n / (n - 1) / n)
    return center, max(internal, scatter), inlier
