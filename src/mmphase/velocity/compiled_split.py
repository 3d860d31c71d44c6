"""numba kernel of the direction splitter's search (part of the optional ``fast`` extra).

:func:`two_directions` is :meth:`mmphase.velocity.split.DirectionSplitter.fit`'s search
(the alternating projection over the coarse and fine grids, then the Gauss-Newton
polish) in compiled loops: the numpy path makes some 300 calls on arrays of a few
channels per fit, overhead that a loop does not pay. The numpy methods remain the
reference; the kernel follows them step by step, so it reaches the same directions
except where two grid points tie to within rounding (summation order).
:mod:`mmphase.velocity.compiled` re-exports it; it is imported, compiled and cached with
those kernels (see there).
"""

from __future__ import annotations

import math

import numba
import numpy as np

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")

CLIP_U = 0.9999
"""Direction cosines are kept within this (``DirectionSplitter._best_given``)."""

EPS = float(np.finfo(np.float64).eps)
"""``numpy.linalg.lstsq``'s default cut-off is this times the larger dimension."""


@_jit
def _steer(
    u: float, w: float, x: np.ndarray, z: np.ndarray, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """``exp(-i pi (x u + z w))`` into ``out`` ``(channel,)``."""
    for c in range(x.size):
        ph = -math.pi * (x[c] * u + z[c] * w)
        out[c] = complex(math.cos(ph), math.sin(ph))


@_jit
def _grid_beams(
    v: np.ndarray, eu: np.ndarray, ew: np.ndarray, group: np.ndarray, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """``e(u, w)^H v`` on a grid from the factors ``eu`` ``(U, C)`` and ``ew`` ``(L, W)``
    (channel ``c`` on level ``group[c]``) into ``out`` ``(U, W)``."""
    n_lev, n_w = ew.shape
    part = np.empty(n_lev, dtype=np.complex128)
    for i in range(eu.shape[0]):
        part[:] = 0.0
        for c in range(v.size):
            part[group[c]] += eu[i, c] * v[c]
        for j in range(n_w):
            s = 0j
            for g in range(n_lev):
                s += part[g] * ew[g, j]
            out[i, j] = s


@_jit
def _criterion(
    g: np.ndarray, h: np.ndarray, c_other: complex, n: int, min_sep: float, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """``DirectionSplitter._criterion`` from the beams ``g`` of the array vector and ``h``
    of the other direction's steering vector."""
    lim = (min_sep * n) ** 2
    for i in range(g.shape[0]):
        for j in range(g.shape[1]):
            hh = h[i, j]
            h2 = hh.real**2 + hh.imag**2
            if h2 < lim:
                d = g[i, j] - hh * c_other
                out[i, j] = (d.real**2 + d.imag**2) / (n - h2 / n)
            else:
                out[i, j] = 0.0


@_jit
def _parabola(values: np.ndarray, i: int) -> float:  # pragma: no cover - compiled
    """:func:`mmphase.velocity.dsp.parabola_offset`."""
    if i <= 0 or i >= values.size - 1:
        return 0.0
    a, b, c = values[i - 1], values[i], values[i + 1]
    den = a - 2 * b + c
    if den >= 0:
        return 0.0
    off = 0.5 * (a - c) / den
    return min(max(off, -0.5), 0.5) if off == off else off


@_jit
def _argmax(m: np.ndarray) -> tuple[int, int]:  # pragma: no cover - compiled
    """First maximum in C order (``np.argmax``), NaN first as numpy does."""
    bi, bj = 0, 0
    best = m[0, 0]
    if best != best:
        return 0, 0
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            x = m[i, j]
            if x != x:
                return i, j
            if x > best:
                best, bi, bj = x, i, j
    return bi, bj


@_jit
def _best_given(
    a: np.ndarray,
    e_other: np.ndarray,
    near_u: float,
    near_w: float,
    use_coarse: bool,
    coarse: np.ndarray,
    grid: tuple,
    geometry: tuple,
) -> tuple[float, float]:  # pragma: no cover - compiled
    """``DirectionSplitter._best_given``: ``grid`` is ``(grid_u, grid_w, coarse_u,
    coarse_w, coarse_ok, fine, du, dw, min_separation)``, ``geometry`` ``(x, z, group,
    levels, use_el)``."""
    grid_u, grid_w, coarse_u, coarse_w, coarse_ok, fine, du, dw, min_sep = grid
    x, _z, group, levels, use_el = geometry
    n = x.size
    c_other = 0j
    for c in range(n):
        c_other += e_other[c].conjugate() * a[c]
    c_other /= n
    if use_coarse:
        n_u, n_w = coarse.shape
        h = np.empty((n_u, n_w), dtype=np.complex128)
        _grid_beams(e_other, coarse_u, coarse_w, group, h)
        crit = np.empty((n_u, n_w))
        _criterion(coarse, h, c_other, n, min_sep, crit)
        for i in range(n_u):
            for j in range(n_w):
                crit[i, j] *= 1.0 if coarse_ok[i, j] else 0.0
        i0, j0 = _argmax(crit)
        near_u, near_w = grid_u[i0], grid_w[j0]
    nf = fine.size
    fu = np.empty(nf)
    for f in range(nf):
        fu[f] = min(max(near_u + fine[f] * du, -CLIP_U), CLIP_U)
    n_w = nf if use_el else 1
    fw = np.zeros(n_w)
    if use_el:
        for f in range(nf):
            fw[f] = near_w + fine[f] * dw
    eu = np.empty((nf, n), dtype=np.complex128)
    for f in range(nf):
        for c in range(n):
            ph = math.pi * fu[f] * x[c]
            eu[f, c] = complex(math.cos(ph), math.sin(ph))
    ew = np.empty((levels.size, n_w), dtype=np.complex128)
    for g in range(levels.size):
        for j in range(n_w):
            ph = math.pi * levels[g] * fw[j]
            ew[g, j] = complex(math.cos(ph), math.sin(ph))
    gf = np.empty((nf, n_w), dtype=np.complex128)
    hf = np.empty((nf, n_w), dtype=np.complex128)
    _grid_beams(a, eu, ew, group, gf)
    _grid_beams(e_other, eu, ew, group, hf)
    jf = np.empty((nf, n_w))
    _criterion(gf, hf, c_other, n, min_sep, jf)
    for f in range(nf):
        for j in range(n_w):
            jf[f, j] *= 1.0 if fu[f] ** 2 + fw[j] ** 2 < 1.0 else 0.0
    ii, jj = _argmax(jf)
    u = fu[ii] + _parabola(jf[:, jj].copy(), ii) * du / 4
    w = fw[jj]
    if use_el:
        w += _parabola(jf[ii, :].copy(), jj) * dw / 4
    return u, w


@_jit
def _least_squares_2(
    e: np.ndarray, a: np.ndarray, gram_min: float
) -> tuple[np.ndarray, np.ndarray, bool]:  # pragma: no cover - compiled
    """``split._least_squares_2``: ``(b, g_inv, closed)``; ``closed`` False where the
    columns are nearly parallel (``b`` from ``lstsq``, ``g_inv`` unused)."""
    g00 = g11 = 0.0
    g01 = 0j
    r0 = r1 = 0j
    for c in range(e.shape[0]):
        e0, e1 = e[c, 0], e[c, 1]
        g00 += e0.real**2 + e0.imag**2
        g11 += e1.real**2 + e1.imag**2
        g01 += e0.conjugate() * e1
        r0 += e0.conjugate() * a[c]
        r1 += e1.conjugate() * a[c]
    det = g00 * g11 - (g01.real**2 + g01.imag**2)
    g_inv = np.empty((2, 2), dtype=np.complex128)
    if not det > gram_min * g00 * g11:
        b = np.linalg.lstsq(e, a.copy(), rcond=EPS * e.shape[0])[0]
        return b, g_inv, False
    g_inv[0, 0] = g11 / det
    g_inv[0, 1] = -g01 / det
    g_inv[1, 0] = -g01.conjugate() / det
    g_inv[1, 1] = g00 / det
    b = np.empty(2, dtype=np.complex128)
    b[0] = g_inv[0, 0] * r0 + g_inv[0, 1] * r1
    b[1] = g_inv[1, 0] * r0 + g_inv[1, 1] * r1
    return b, g_inv, True


@_jit
def _residual(
    a: np.ndarray, u: np.ndarray, w: np.ndarray, geometry: tuple, gram_min: float
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, bool]:  # pragma: no cover - compiled
    """The polish's ``resid``: ``|a - e b|^2`` and ``e`` ``(C, 2)``, ``b``, ``g_inv``."""
    x, z = geometry[0], geometry[1]
    n = x.size
    e = np.empty((n, 2), dtype=np.complex128)
    col = np.empty(n, dtype=np.complex128)
    for k in range(2):
        _steer(u[k], w[k], x, z, col)
        e[:, k] = col
    b, g_inv, closed = _least_squares_2(e, a, gram_min)
    cost = 0.0
    for c in range(n):
        r = a[c] - (e[c, 0] * b[0] + e[c, 1] * b[1])
        cost += r.real**2 + r.imag**2
    return cost, e, b, g_inv, closed


@_jit
def _solve(m: np.ndarray, rhs: np.ndarray) -> tuple[np.ndarray, bool]:  # pragma: no cover
    """Gaussian elimination with partial pivoting (``numpy.linalg.solve`` of a small real
    system); False for an exactly singular matrix (numpy's ``LinAlgError``)."""
    n = rhs.size
    m = m.copy()
    x = rhs.copy()
    for col in range(n):
        p = col
        for r in range(col + 1, n):
            if abs(m[r, col]) > abs(m[p, col]):
                p = r
        if m[p, col] == 0.0:
            return x, False
        if p != col:
            for j in range(n):
                m[col, j], m[p, j] = m[p, j], m[col, j]
            x[col], x[p] = x[p], x[col]
        for r in range(col + 1, n):
            f = m[r, col] / m[col, col]
            for j in range(col, n):
                m[r, j] -= f * m[col, j]
            x[r] -= f * x[col]
    for col in range(n - 1, -1, -1):
        s = x[col]
        for j in range(col + 1, n):
            s -= m[col, j] * x[j]
        x[col] = s / m[col, col]
    return x, True


@_jit
def _polish(
    a: np.ndarray, u: np.ndarray, w: np.ndarray, geometry: tuple, gram_min: float, steps: int
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """``DirectionSplitter._polish``."""
    x, z, use_el = geometry[0], geometry[1], geometry[4]
    n = x.size
    n_par = 4 if use_el else 2
    u, w = u.copy(), w.copy()
    cost, e, b, g_inv, closed = _residual(a, u, w, geometry, gram_min)
    cols = np.empty((n, n_par), dtype=np.complex128)
    for _ in range(steps):
        for q in range(n_par):
            k = q % 2
            pos = x if q < 2 else z
            for c in range(n):
                cols[c, q] = -1j * math.pi * pos[c] * e[c, k] * b[k]
        if closed:  # P_perp cols, P_perp = I - e (e^H e)^-1 e^H
            jac = cols - e @ (g_inv @ (np.conj(e).T @ cols))
        else:
            jac = (np.eye(n) - e @ np.linalg.pinv(e)) @ cols
        r = a - e @ b
        jh = np.conj(jac).T
        lhs = (jh @ jac).real.copy()
        rhs = (jh @ r).real.copy()
        delta, ok = _solve(lhs, rhs)
        if not ok:
            break
        accepted = False
        nu = u.copy()
        nw = w.copy()
        for _h in range(4):
            for k in range(2):
                nu[k] = min(max(u[k] + delta[k], -CLIP_U), CLIP_U)
                nw[k] = w[k] + delta[2 + k] if use_el else w[k]
            if nu[0] ** 2 + nw[0] ** 2 < 1.0 and nu[1] ** 2 + nw[1] ** 2 < 1.0:
                new = _residual(a, nu, nw, geometry, gram_min)
                if new[0] < cost:
                    accepted = True
                    break
            delta = delta / 2
        if not accepted:
            break
        u, w = nu, nw
        cost, e, b, g_inv, closed = new
        if np.max(np.abs(delta)) < 1e-7:
            break
    return u, w


@_jit
def two_directions(
    a: np.ndarray,
    u0: float,
    w0: float,
    grid: tuple,
    geometry: tuple,
    iterations: int,
    tolerance: float,
    gram_min: float,
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """The two directions ``(u, w)`` of the array vector ``a`` ``(channel,)`` complex128
    from the single-direction estimate ``(u0, w0)``: the alternating projection and the
    polish of ``DirectionSplitter.fit``. ``grid``: ``(grid_u, grid_w, coarse_u, coarse_w,
    coarse_ok, fine, du, dw, min_separation)``; ``geometry``: ``(x, z, group, levels,
    use_el)`` (see ``DirectionSplitter``)."""
    x, z, group = geometry[0], geometry[1], geometry[2]
    coarse_u, coarse_w = grid[2], grid[3]
    use_el = geometry[4]
    n = x.size
    w0 = w0 if use_el else 0.0
    e1 = np.empty(n, dtype=np.complex128)
    e2 = np.empty(n, dtype=np.complex128)
    _steer(u0, w0, x, z, e1)
    u = np.array([u0, np.nan])
    w = np.array([w0, 0.0])
    coarse = np.empty((coarse_u.shape[0], coarse_w.shape[1]), dtype=np.complex128)
    _grid_beams(a, coarse_u, coarse_w, group, coarse)
    for it in range(max(iterations, 1)):
        lu, lw = u.copy(), w.copy()
        u[1], w[1] = _best_given(a, e1, u[1], w[1], it < 2, coarse, grid, geometry)
        _steer(u[1], w[1], x, z, e2)
        u[0], w[0] = _best_given(a, e2, u[0], w[0], it < 1, coarse, grid, geometry)
        _steer(u[0], w[0], x, z, e1)
        if it and np.all(np.abs(u - lu) < tolerance) and np.all(np.abs(w - lw) < tolerance):
            break
    return _polish(a, u, w, geometry, gram_min, 8)
