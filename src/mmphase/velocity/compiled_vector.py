"""numba kernel of the robust velocity-vector fit (part of the optional ``fast`` extra).

:func:`fit_vector` is :func:`mmphase.velocity.motion.fit_velocity_vector` after its
inputs are prepared (the design rows and the angle sensitivities of ``_RadialModel``, the
votes): the consensus over the exact solutions of every ``dims``-subset of reflectors
and the three weighted least-squares passes, in compiled loops instead of some 150 numpy
calls on arrays of a few reflectors. The small solves, the inverse and the eigenvalues
are LAPACK's, as numpy's; sums run in order, so values agree with the numpy path to
rounding. :mod:`mmphase.velocity.compiled` re-exports it.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
def nan_maximum(x: float, y: float) -> float:  # pragma: no cover - compiled
    """``np.maximum`` of two floats (NaN wins)."""
    if x != x or y != y:
        return math.nan
    return x if x >= y else y


DEG_TO_RAD = math.pi / 180.0  # numpy's radians: x * (pi / 180)


@_jit
def _all_finite(x: tuple) -> bool:  # pragma: no cover - compiled
    """Every value of the tuple of floats is finite (a loop: numba compiles no generator
    into ``all``)."""
    for v in x:  # noqa: SIM110
        if not math.isfinite(v):
            return False
    return True


@_jit
def radial_model(
    vr: np.ndarray, s_vr: np.ndarray, angles: tuple, s_el: np.ndarray, has_el: bool, p: int
) -> tuple:  # pragma: no cover - compiled
    """``motion._RadialModel`` of ``k`` reflectors, as :func:`fit_vector` takes it.

    ``angles``: ``(az_deg, el_deg, s_az)``; ``s_el`` the elevations' errors (read when
    ``has_el``). Returns ``(finite, a (k, p), s_vr2 (k,), sens)``: whether every design
    row, radial velocity and error term is finite, the design rows, the squared radial
    errors and the angle sensitivities ``(ax, ay, ex, ey, ce, s_az, s_el, use_el)``
    (``s_el`` zeros unless ``p == 3`` and measured), each value by numpy's operations in
    numpy's order.
    """
    az_deg, el_deg, s_az = angles
    k = vr.size
    a = np.empty((k, p))
    s_vr2 = np.empty(k)
    ax, ay, ex, ey, ce = np.empty(k), np.empty(k), np.empty(k), np.empty(k), np.empty(k)
    finite = True
    for i in range(k):
        az = az_deg[i] * DEG_TO_RAD
        el = el_deg[i] * DEG_TO_RAD
        c_el, s_e = math.cos(el), math.sin(el)
        sa, ca = math.sin(az), math.cos(az)
        a[i, 0] = -(ca * c_el)
        a[i, 1] = -(-sa * c_el)
        last = a[i, 1]
        if p == 3:
            a[i, 2] = -s_e
            last = a[i, 2]
        s_vr2[i] = nan_maximum(s_vr[i], 1e-6) ** 2
        ax[i], ay[i] = -sa * c_el, ca * c_el
        ex[i], ey[i], ce[i] = -ca * s_e, sa * s_e, c_el
        row = (a[i, 0], a[i, 1], last, vr[i], s_vr2[i], ax[i], ay[i], ex[i], ey[i], s_az[i])
        finite = finite and _all_finite(row) and (not has_el or math.isfinite(s_el[i]))
    use_el = p == 3 and has_el
    s_el_fit = s_el.copy() if use_el else np.zeros(k)
    return finite, a, s_vr2, (ax, ay, ex, ey, ce, s_az.copy(), s_el_fit, use_el)


@_jit
def _sigma_at(
    v: np.ndarray, s_vr2: np.ndarray, sens: tuple, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """``_RadialModel.sigma_at`` of one velocity ``v`` into ``out`` ``(k,)``; ``sens`` is
    ``(ax, ay, ex, ey, ce, s_az, s_el, use_el)`` of ``_AngleSensitivity``."""
    ax, ay, ex, ey, ce, s_az, s_el, use_el = sens
    for i in range(out.size):
        d_az = ax[i] * v[0] - ay[i] * v[1]
        o = (d_az * s_az[i]) ** 2
        if use_el:
            d_el = ex[i] * v[0] + ey[i] * v[1] + ce[i] * v[2]
            o = o + (d_el * s_el[i]) ** 2
        s = math.sqrt(o)
        out[i] = math.sqrt(s_vr2[i] + s**2)


@_jit
def _tolerance(
    v: np.ndarray, sig: np.ndarray, tol: tuple, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """``motion._tolerance`` at one velocity; ``tol`` is ``(k_sigma, abs_tol_mps,
    rel_tol)``."""
    k_sigma, abs_tol, rel_tol = tol
    sq = 0.0
    for j in range(v.size):
        sq += v[j] * v[j]
    floor = abs_tol + rel_tol * math.sqrt(sq)
    for i in range(sig.size):
        out[i] = nan_maximum(k_sigma * sig[i], floor)


@_jit
def _dot_row(a: np.ndarray, i: int, v: np.ndarray) -> float:  # pragma: no cover - compiled
    """``a[i] . v``, summed in order."""
    s = 0.0
    for j in range(v.size):
        s += a[i, j] * v[j]
    return s


@_jit
def _hypotheses(
    a: np.ndarray, b: np.ndarray, v0: np.ndarray, combos: np.ndarray
) -> np.ndarray:  # pragma: no cover - compiled
    """``motion._hypotheses``, the rows that are finite and below 50 m/s."""
    k, p = a.shape
    hyp = np.empty((1 + k + combos.shape[0], p))
    hyp[0] = v0
    for i in range(k):
        nrm = 0.0
        for j in range(p):
            nrm += a[i, j] * a[i, j]
        f = (b[i] - _dot_row(a, i, v0)) / nan_maximum(nrm, 1e-12)
        for j in range(p):
            hyp[1 + i, j] = v0[j] + a[i, j] * f
    h = 1 + k
    if k >= p:
        m = np.empty((p, p))
        rhs = np.empty(p)
        limit = 0.05 ** (p - 1)
        for c in range(combos.shape[0]):
            for r in range(p):
                m[r] = a[combos[c, r]]
                rhs[r] = b[combos[c, r]]
            if abs(np.linalg.det(m)) > limit:
                hyp[h] = np.linalg.solve(m, rhs)
                h += 1
    keep = np.zeros(h, dtype=np.bool_)
    for r in range(h):
        sq = 0.0
        finite = True
        for j in range(p):
            finite = finite and math.isfinite(hyp[r, j])
            sq += hyp[r, j] * hyp[r, j]
        keep[r] = finite and math.sqrt(sq) < 50.0
    return hyp[:h][keep]


@_jit
def _consensus(
    model: tuple, votes: tuple, prev: np.ndarray, has_prev: bool, fit_rows: np.ndarray, opts: tuple
) -> tuple:  # pragma: no cover - compiled
    """``motion._consensus``: ``(found, velocity, errors there, inliers, fit rows)``."""
    a, vr, s_vr2, sens, combos = model
    prior, q = votes
    k_sigma, abs_tol, rel_tol, precision, prior_bonus, previous_bonus, gate, unin = opts[:8]
    k, p = a.shape
    v0 = prev.copy() if has_prev else np.zeros(p)
    hyp = _hypotheses(a, vr, v0, combos)
    n_h = hyp.shape[0]
    sig_h = np.empty((n_h, k))
    close = np.zeros((n_h, k), dtype=np.bool_)
    support = np.empty(n_h)
    spread = np.empty(n_h)
    tol = np.empty(k)
    for r in range(n_h):
        _sigma_at(hyp[r], s_vr2, sens, sig_h[r])
        _tolerance(hyp[r], sig_h[r], (k_sigma, abs_tol, rel_tol), tol)
        s_w = 0.0
        s_prior = 0.0
        s_res = 0.0
        n_close = 0
        for i in range(k):
            res = abs(_dot_row(a, i, hyp[r]) - vr[i])
            if res <= tol[i]:
                close[r, i] = True
                n_close += 1
                s_w += q[i] / (1.0 + (sig_h[r, i] / precision) ** 2)
                s_prior += prior[i]
                s_res += res
        n_close = max(n_close, 1)
        support[r] = s_w + prior_bonus * s_prior / n_close
        if has_prev:
            sq = 0.0
            for j in range(p):
                sq += (hyp[r, j] - prev[j]) ** 2
            if math.sqrt(sq) <= gate:
                support[r] += previous_bonus
        spread[r] = s_res / n_close
    top = nan_maximum(spread.max(), 1e-12)
    best = np.argmax(support - 1e-3 * spread / top)
    rows = fit_rows.copy()
    informative = 0
    for i in range(k):
        if close[best, i] and rows[i] and sig_h[best, i] <= unin:
            informative += 1
    if informative < p:
        rows |= close[best]
    inlier = close[best] & rows
    return inlier.any(), hyp[best].copy(), sig_h[best].copy(), inlier, rows


@_jit
def _normal_matrix(a: np.ndarray, w: np.ndarray, lam: float) -> np.ndarray:  # pragma: no cover
    """``eye(p) lam + sum_i w_i a_i a_i^T``."""
    k, p = a.shape
    m = np.zeros((p, p))
    for r in range(p):
        for c in range(p):
            s = 0.0
            for i in range(k):
                s += a[i, r] * w[i] * a[i, c]
            m[r, c] = s
    for r in range(p):
        m[r, r] += lam
    return m


@_jit
def _weighted_rhs(
    a: np.ndarray, w: np.ndarray, vr: np.ndarray, base: np.ndarray
) -> np.ndarray:  # pragma: no cover - compiled
    """``base + (a^T w) vr``."""
    k, p = a.shape
    out = np.empty(p)
    for r in range(p):
        s = 0.0
        for i in range(k):
            s += a[i, r] * w[i] * vr[i]
        out[r] = base[r] + s
    return out


@_jit
def fit_vector(
    model: tuple, votes: tuple, prev: np.ndarray, has_prev: bool, fit_rows: np.ndarray, opts: tuple
) -> tuple:  # pragma: no cover - compiled
    """The consensus and the least-squares passes of ``fit_velocity_vector``.

    ``model``: ``(a, vr, s_vr2, sens, combos)`` (design rows ``(k, p)``, radial
    velocities, squared radial errors, the angle sensitivities ``(ax, ay, ex, ey, ce,
    s_az, s_el, use_el)``, the ``p``-subsets ``(c, p)``); ``votes``: ``(prior, q)``;
    ``opts``: ``(k_sigma, abs_tol_mps, rel_tol, precision_mps, prior_bonus,
    previous_bonus, previous_gate_mps, uninformative_mps, prior_sigma_mps)``.

    Returns ``(found, velocity (p,), covariance (p, p), inlier (k,), observable,
    sensitivity (p, k))``; ``found`` False when no reflector supports any proposal.
    """
    a, vr, s_vr2, sens, _ = model
    q = votes[1]
    unin, prior_sigma = opts[7], opts[8]
    k, p = a.shape
    found, v, sig, inlier, rows = _consensus(model, votes, prev, has_prev, fit_rows, opts)
    if not found:
        return False, v, np.zeros((p, p)), inlier, False, np.zeros((p, k))
    lam = 1.0 / prior_sigma**2
    v0 = prev if has_prev else np.zeros(p)
    prior_rhs = lam * v0
    w = np.empty(k)
    tol = np.empty(k)
    for _ in range(3):
        for i in range(k):
            w[i] = q[i] * inlier[i] / sig[i] ** 2
        v = np.linalg.solve(_normal_matrix(a, w, lam), _weighted_rhs(a, w, vr, prior_rhs))
        _sigma_at(v, s_vr2, sens, sig)
        _tolerance(v, sig, (opts[0], opts[1], opts[2]), tol)
        new = np.zeros(k, dtype=np.bool_)
        for i in range(k):
            new[i] = abs(_dot_row(a, i, v) - vr[i]) <= tol[i] and rows[i]
        if not new.any():
            break
        inlier = new
    n_good = 0
    for i in range(k):
        if inlier[i] and sig[i] <= unin:
            n_good += 1
    if n_good >= 2:
        for i in range(k):
            inlier[i] = inlier[i] and sig[i] <= unin
    for i in range(k):
        w[i] = inlier[i] / sig[i] ** 2
    info_data = _normal_matrix(a, w, 0.0)
    info = info_data.copy()
    for r in range(p):
        info[r, r] += lam
    v = np.linalg.solve(info, _weighted_rhs(a, w, vr, prior_rhs))
    n = 0
    chi2 = 0.0
    for i in range(k):
        if inlier[i]:
            n += 1
        chi2 += w[i] * (_dot_row(a, i, v) - vr[i]) ** 2
    scale = max(1.0, chi2 / (n - p)) if n > p else 1.0
    shrunk = info_data / scale
    for r in range(p):
        shrunk[r, r] += lam
    cov = np.linalg.inv(shrunk)
    observable = n > 0 and np.linalg.eigvalsh(info_data).min() > lam * 100.0
    aw = np.empty((p, k))
    for r in range(p):
        for i in range(k):
            aw[r, i] = a[i, r] * w[i]
    return True, v, cov, inlier, observable, np.linalg.solve(info, aw)
