"""numba kernels of the per-reflector slow-time stages (the optional ``fast`` extra).

Each function here computes what a numpy function of :mod:`mmphase.velocity.dsp` computes
(the reference), in one compiled loop per reflector instead of some tens of numpy calls
on small arrays; :mod:`mmphase.velocity.kernels` chooses between the two. Importing this
module imports numba (about 0.45 s of CPU); the kernels are compiled on first call and cached on
disk (``cache=True``: beside this file, or numba's user-wide cache directory when the
package is read-only; ``NUMBA_CACHE_DIR`` overrides), so a later process only loads them.

All arrays are C-contiguous float64 / complex128 (the callers convert), so each kernel
has one signature and one compilation.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from mmphase.velocity.compiled_errors import angle_sigma, fit_covariance
from mmphase.velocity.compiled_fusion import fuse_forward
from mmphase.velocity.compiled_split import two_directions
from mmphase.velocity.compiled_vector import fit_vector, radial_model
from mmphase.velocity.compiled_votes import vote_weights

# the consensus weights, the forward consensus, the splitter's search, the vector fit
# (its model, its search) and its error terms, compiled in modules of their own
__all__ = [
    "angle_sigma",
    "fit_covariance",
    "fit_vector",
    "fuse_forward",
    "radial_model",
    "two_directions",
    "vote_weights",
]

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
def profile_spectrum_input(
    rows: np.ndarray,
    first: int,
    stride: int,
    take: np.ndarray,
    window: np.ndarray,
    remove_dc: bool,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """The range FFT's input of the profile loops in one pass (``FrontEnd._spectrum_raw``
    before its FFT): loop ``first + l stride`` of the raw int16 ``rows`` ``(loop,
    values)``, gathered by ``take`` (positions of the decoded re, im values in one
    loop's raw values), less its mean over samples (the sums of integers are exact) and
    times ``window``, into ``out`` ``(profile loop, channel, sample)`` complex128.

    Each value is gathered once (into ``out``, while the sums run), then read back from
    ``out``: the strided gather is the costly part, the arithmetic is numpy's."""
    n_prof, n_chan, n_samp = out.shape
    inv = 1.0 / n_samp  # numpy's complex mean multiplies by the reciprocal of the count
    for lp in range(n_prof):
        row = rows[first + lp * stride]
        for c in range(n_chan):
            base = 2 * n_samp * c
            o = out[lp, c]
            sr = 0.0
            si = 0.0
            for n in range(n_samp):
                re = float(row[take[base + 2 * n]])
                im = float(row[take[base + 2 * n + 1]])
                sr += re
                si += im
                o[n] = complex(re, im)
            mr = sr * inv if remove_dc else 0.0
            mi = si * inv if remove_dc else 0.0
            for n in range(n_samp):
                v = o[n]
                o[n] = complex((v.real - mr) * window[n], (v.imag - mi) * window[n])


@_jit
def _unwrap_centre(s: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """``dsp.unwrap_phase(s, centre=True)`` of one complex series into ``out``."""
    n = s.shape[0]
    for i in range(n):
        out[i] = math.atan2(s[i].imag, s[i].real)
    if n < 2:
        return
    mid = n // 2
    _unwrap_away(out, mid, n, 1)  # forwards from the middle
    _unwrap_away(out, mid, -1, -1)  # backwards from the middle


@_jit
def _unwrap_away(out: np.ndarray, mid: int, stop: int, direction: int) -> None:  # pragma: no cover
    """Unwrap ``out`` in place from ``mid`` (kept) towards ``stop`` (exclusive), one step
    of ``direction`` (+1 or -1) at a time."""
    two_pi = 2.0 * math.pi
    acc = 0.0
    prev = out[mid]
    for i in range(mid + direction, stop, direction):
        cur = out[i]
        step = cur - prev
        if abs(step) >= math.pi:
            corr = (step + math.pi) % two_pi - math.pi
            if corr == -math.pi and step > 0:
                corr = math.pi
            acc += corr - step
        prev = cur
        out[i] = cur + acc


@_jit
def _combine(
    z: np.ndarray,
    tl: np.ndarray,
    frac: np.ndarray,
    st: float,
    a: np.ndarray,
    s: np.ndarray,
    series: bool = True,
) -> None:  # pragma: no cover - compiled
    """Channel vector ``a`` (channel,) and combined series ``s`` (loop,; left as it is
    unless ``series``) of one reflector's ``z`` (loop, channel) demodulated by the step
    ``st`` (``dsp.fit_phase_slope``)."""
    n_loop, n_chan = z.shape
    ra = np.empty(n_loop, dtype=np.complex128)
    for i in range(n_loop):
        ra[i] = complex(math.cos(st * tl[i]), -math.sin(st * tl[i]))
    for c in range(n_chan):
        a[c] = 0.0
    for i in range(n_loop):
        r = ra[i]
        for c in range(n_chan):
            a[c] += r * z[i, c]
    w = np.empty(n_chan, dtype=np.complex128)
    for c in range(n_chan):
        rb = complex(math.cos(st * frac[c]), -math.sin(st * frac[c]))
        a[c] = rb * (a[c] / n_loop)
        w[c] = rb * a[c].conjugate()
    if not series:
        return
    for i in range(n_loop):
        acc = 0j
        for c in range(n_chan):
            acc += z[i, c] * w[c]
        s[i] = ra[i] * acc


@_jit
def fit_phase_slope(
    zt: np.ndarray,
    tl: np.ndarray,
    frac: np.ndarray,
    step0: np.ndarray,
    iterations: int,
    with_phase: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """:func:`mmphase.velocity.dsp.fit_phase_slope` of ``zt`` ``(k, loop, channel)``.

    Returns step ``(k,)``, step_std ``(k,)``, the channel vectors ``(channel, k)`` and the
    unwrapped phase ``(loop, k)`` (zeros unless ``with_phase``).
    """
    k, n_loop, n_chan = zt.shape
    tc = tl - tl.mean()
    sxx = 0.0
    for i in range(n_loop):
        sxx += tc[i] * tc[i]
    step = step0.copy()
    std = np.full(k, np.inf)
    avec = np.empty((n_chan, k), dtype=np.complex128)
    phase = np.zeros((n_loop, k))
    a = np.empty(n_chan, dtype=np.complex128)
    s = np.empty(n_loop, dtype=np.complex128)
    resid = np.empty(n_loop)
    for j in range(k):
        z = zt[j]
        for _ in range(max(iterations, 1)):
            _combine(z, tl, frac, step[j], a, s)
            _unwrap_centre(s, resid)
            if sxx <= 0 or n_loop < 3:
                break
            mean = resid.mean()
            b = 0.0
            for i in range(n_loop):
                resid[i] -= mean
                b += resid[i] * tc[i]
            b /= sxx
            step[j] += b
            rr = 0.0
            lag = 0.0
            prev = 0.0
            for i in range(n_loop):
                r = resid[i] - b * tc[i]
                rr += r * r
                if i:
                    lag += r * prev
                prev = r
            sd = math.sqrt(rr / max(n_loop - 2, 1) / sxx)
            rho = min(max(lag / max(rr, 1e-300), 0.0), 0.95)
            std[j] = sd * math.sqrt((1 + rho) / (1 - rho))
        _combine(z, tl, frac, step[j], a, s, with_phase)
        avec[:, j] = a
        if with_phase:
            _unwrap_centre(s, resid)
            for i in range(n_loop):
                phase[i, j] = resid[i] + step[j] * tl[i]
    return step, std, avec, phase


@_jit
def step_candidates(
    zt: np.ndarray, tl: np.ndarray, steps: np.ndarray
) -> np.ndarray:  # pragma: no cover - compiled
    """:func:`mmphase.velocity.dsp.doppler_step_candidates` of ``zt`` ``(k, loop,
    channel)`` and the candidate steps ``(m, k)``: per reflector the candidate of most
    coherent power ``sum_c |sum_l z exp(-i step t_l)|^2`` (the first of equal ones)."""
    k, n_loop, n_chan = zt.shape
    m = steps.shape[0]
    out = np.empty(k)
    sums = np.empty(n_chan, dtype=np.complex128)
    for j in range(k):
        z = zt[j]
        best, best_p = steps[0, j], -1.0
        for q in range(m):
            st = steps[q, j]
            for c in range(n_chan):
                sums[c] = 0.0
            for i in range(n_loop):
                r = complex(math.cos(st * tl[i]), -math.sin(st * tl[i]))
                for c in range(n_chan):
                    sums[c] += r * z[i, c]
            p = 0.0
            for c in range(n_chan):
                p += sums[c].real ** 2 + sums[c].imag ** 2
            if p > best_p:
                best, best_p = st, p
        out[j] = best
    return out


@_jit
def alias_steps(
    zt: np.ndarray, dop: np.ndarray, n_dop: int, stride: int, pulse_pair: np.ndarray
) -> np.ndarray:  # pragma: no cover - compiled
    """``PhaseEstimator._initial_steps`` of ``zt`` ``(k, loop, channel)`` sampled at the
    loop indices: among the ``stride`` aliases of each Doppler bin ``dop`` (of ``n_dop``)
    and the ``pulse_pair`` step, the one of most coherent power (the first of equal ones).

    The aliases differ by ``2 pi / stride`` a loop, so their rotations differ by a factor
    that repeats every ``stride`` loops: the loop sums are taken once per residue class
    (``P_q = sum_{l = q mod stride} z_l exp(-i b l)``), each alias's sum is then a
    ``stride``-point combination of them.
    """
    k, n_loop, n_chan = zt.shape
    s = stride
    out = np.empty(k)
    part = np.empty((s, n_chan), dtype=np.complex128)
    sums = np.empty(n_chan, dtype=np.complex128)
    two_pi = 2.0 * math.pi
    for j in range(k):
        z = zt[j]
        d = dop[j] - n_dop if dop[j] >= n_dop / 2 else dop[j]
        base = two_pi * d / n_dop
        b = base / s
        part[:] = 0.0
        for i in range(n_loop):
            r = complex(math.cos(b * i), -math.sin(b * i))
            q = i % s
            for c in range(n_chan):
                part[q, c] += r * z[i, c]
        best, best_p = 0.0, -1.0
        for m in range(s):
            off = m - s // 2
            for c in range(n_chan):
                sums[c] = 0.0
            for q in range(s):
                ph = two_pi * ((off * q) % s) / s
                e = complex(math.cos(ph), -math.sin(ph))
                for c in range(n_chan):
                    sums[c] += e * part[q, c]
            p = 0.0
            for c in range(n_chan):
                p += sums[c].real ** 2 + sums[c].imag ** 2
            if p > best_p:
                x = (base + two_pi * off) / s
                best, best_p = math.atan2(math.sin(x), math.cos(x)), p
        st = pulse_pair[j]
        for c in range(n_chan):
            sums[c] = 0.0
        for i in range(n_loop):
            r = complex(math.cos(st * i), -math.sin(st * i))
            for c in range(n_chan):
                sums[c] += r * z[i, c]
        p = 0.0
        for c in range(n_chan):
            p += sums[c].real ** 2 + sums[c].imag ** 2
        if p > best_p:
            best = st
        out[j] = best
    return out


@_jit
def _level_power(
    u: float, a0: complex, a1: complex
) -> tuple[float, float]:  # pragma: no cover - compiled
    """Beam power and best ``w`` at ``u`` from the two levels' beams (``dsp``'s
    ``AngleEstimator.estimate_many``, its ``finish``)."""
    w = math.atan2((a0 * a1.conjugate()).imag, (a0 * a1.conjugate()).real) / math.pi
    p = (abs(a0) + abs(a1)) ** 2
    if u * u + w * w >= 1.0:
        sign = 1.0 if w > 0 else (-1.0 if w < 0 else 0.0)
        wc = sign * math.sqrt(max(1.0 - u * u, 0.0)) * 0.999
        e = complex(math.cos(math.pi * wc), math.sin(math.pi * wc))
        q = a0 + e * a1
        p = q.real**2 + q.imag**2
        w = wc
    return p, w


@_jit
def _beams(
    u: float, a_lo: np.ndarray, a_hi: np.ndarray, x_lo: np.ndarray, x_hi: np.ndarray
) -> tuple[complex, complex]:  # pragma: no cover - compiled
    b0 = 0j
    for c in range(x_lo.size):
        ph = math.pi * u * x_lo[c]
        b0 += complex(math.cos(ph), math.sin(ph)) * a_lo[c]
    b1 = 0j
    for c in range(x_hi.size):
        ph = math.pi * u * x_hi[c]
        b1 += complex(math.cos(ph), math.sin(ph)) * a_hi[c]
    return b0, b1


@_jit
def angles_two_levels(
    a: np.ndarray,
    low: np.ndarray,
    x: np.ndarray,
    grid_u: np.ndarray,
    coarse_u: np.ndarray,
    fine: np.ndarray,
) -> np.ndarray:  # pragma: no cover - compiled
    """``AngleEstimator.estimate_many`` on an array of two elevation levels: rows u, w,
    cos off boresight, coherence ``(4, k)`` of the channel vectors ``a`` ``(channel, k)``;
    ``low`` the channels of the lower level, ``coarse_u`` ``exp(i pi grid_u x)``."""
    n_chan, k = a.shape
    du = grid_u[1] - grid_u[0]
    lo_idx = np.nonzero(low)[0]
    hi_idx = np.nonzero(~low)[0]
    x_lo, x_hi = x[lo_idx], x[hi_idx]
    out = np.empty((4, k))
    nf = fine.size
    pf = np.empty(nf)
    fu = np.empty(nf)
    for j in range(k):
        a_lo = a[lo_idx, j]
        a_hi = a[hi_idx, j]
        best_i, best_p = 0, -np.inf
        for g in range(grid_u.size):
            b0 = 0j
            for c in range(lo_idx.size):
                b0 += coarse_u[g, lo_idx[c]] * a_lo[c]
            b1 = 0j
            for c in range(hi_idx.size):
                b1 += coarse_u[g, hi_idx[c]] * a_hi[c]
            p, _ = _level_power(grid_u[g], b0, b1)
            if p > best_p:
                best_i, best_p = g, p
        ii, best_p = 0, -np.inf
        for f in range(nf):
            fu[f] = min(max(grid_u[best_i] + fine[f] * du, -0.9999), 0.9999)
            b0, b1 = _beams(fu[f], a_lo, a_hi, x_lo, x_hi)
            pf[f], _ = _level_power(fu[f], b0, b1)
            if pf[f] > best_p:
                ii, best_p = f, pf[f]
        off = 0.0
        if 0 < ii < nf - 1:
            den = pf[ii - 1] - 2 * pf[ii] + pf[ii + 1]
            if den < 0:
                off = min(max(0.5 * (pf[ii - 1] - pf[ii + 1]) / den, -0.5), 0.5)
        u = fu[ii] + off * du / 4
        b0, b1 = _beams(u, a_lo, a_hi, x_lo, x_hi)
        pu, w = _level_power(u, b0, b1)
        energy = 0.0
        for c in range(n_chan):
            energy += a[c, j].real ** 2 + a[c, j].imag ** 2
        out[0, j] = u
        out[1, j] = w
        out[2, j] = math.sqrt(max(1.0 - u * u - w * w, 0.0))
        out[3, j] = pu / (n_chan * max(energy, 1e-300))
    return out


@_jit
def range_doppler_maxima(
    p: np.ndarray, n: int, lo: int, hi: int, min_separation: int, threshold: float
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """:func:`mmphase.velocity.dsp.range_doppler_maxima` of ``p`` ``(doppler,
    range_bin)`` (``hi``, ``lo`` already clipped, ``hi > lo``, ``n >= 1``; ``threshold``
    ``-inf`` for none): the local maxima (Doppler wrapping, ties to the earlier cell),
    strongest first, each at least ``min_separation`` range bins from a stronger one."""
    n_dop, n_bin = p.shape
    cand_d = np.empty(n_dop * (hi - lo), dtype=np.intp)
    cand_r = np.empty(n_dop * (hi - lo), dtype=np.intp)
    vals = np.empty(n_dop * (hi - lo), dtype=p.dtype)
    m = 0
    for d in range(n_dop):
        for r in range(lo, hi):
            v = p[d, r]
            if not v > threshold:
                continue
            ok = True
            for dd in range(-1, 2):
                dn = (d + dd) % n_dop
                for dr in range(-1, 2):
                    if dd == 0 and dr == 0:
                        continue
                    rn = r + dr
                    if rn < 0 or rn >= n_bin:
                        continue  # a range edge: -inf, always below
                    nb = p[dn, rn]
                    later = dd > 0 or (dd == 0 and dr > 0)
                    if (later and not v > nb) or (not later and not v >= nb):
                        ok = False
                        break
                if not ok:
                    break
            if ok:
                cand_d[m], cand_r[m], vals[m] = d, r, v
                m += 1
    order = np.argsort(-vals[:m], kind="mergesort")
    out_r = np.empty(min(n, m), dtype=np.intp)
    out_d = np.empty(min(n, m), dtype=np.intp)
    got = 0
    for j in order:
        r = cand_r[j]
        free = True
        for q in range(got):
            if abs(r - out_r[q]) < min_separation:
                free = False
                break
        if free:
            out_r[got], out_d[got] = r, cand_d[j]
            got += 1
            if got == n:
                break
    return out_r[:got], out_d[:got]


@_jit
def raw_coefficients(
    bins: np.ndarray,
    window: np.ndarray,
    n_fft: int,
    remove_dc: bool,
    raw_map: tuple,
) -> np.ndarray:  # pragma: no cover - compiled
    """``FrontEnd.bins_raw``'s real coefficient matrix ``(block, 2 k)`` float32 of the
    DFT at the fractional ``bins`` ``(k,)`` (:func:`mmphase.velocity.dsp.dft_matrix` of
    the float64 ``window`` ``(sample,)``, the same operations; its mean summed in order
    where numpy's may be pairwise, so the float32 values agree but for a last bit now and
    then, 1e-14 on coefficients of order 1): per raw value of an RX block (``raw_map``: its sample
    ``sample_of`` and whether it is an imaginary part, ``imag_of``) the real and
    imaginary parts of its contribution (``m`` or ``1j m``)."""
    sample_of, imag_of = raw_map
    n = window.size
    k = bins.size
    re = np.empty((n, k))
    im = np.empty((n, k))
    for s in range(n):
        t = -2 * math.pi * (s - (n - 1) / 2)
        for j in range(k):
            y = t * bins[j] / n_fft
            re[s, j] = window[s] * math.cos(y)
            im[s, j] = window[s] * math.sin(y)
    if remove_dc:
        for j in range(k):
            mr = 0.0
            mi = 0.0
            for s in range(n):
                mr += re[s, j]
                mi += im[s, j]
            mr /= n
            mi /= n
            for s in range(n):
                re[s, j] -= mr
                im[s, j] -= mi
    out = np.empty((sample_of.size, 2 * k), dtype=np.float32)
    for r in range(sample_of.size):
        s = sample_of[r]
        for j in range(k):
            if imag_of[r]:
                out[r, j] = -np.float32(im[s, j])
                out[r, k + j] = re[s, j]
            else:
                out[r, j] = re[s, j]
                out[r, k + j] = im[s, j]
    return out


@_jit
def reflector_major(
    out: np.ndarray, n_loop: int, n_slot: int, n_rx: int, slot_of_tx: np.ndarray
) -> np.ndarray:  # pragma: no cover - compiled
    """``(k, loop, tx, rx)`` complex64 of the raw product ``out`` ``(loop * slot * rx,
    2 k)`` (real parts, then imaginary parts), TX in the order of ``slot_of_tx``."""
    k = out.shape[1] // 2
    n_tx = slot_of_tx.size
    zt = np.empty((k, n_loop, n_tx, n_rx), dtype=np.complex64)
    for j in range(k):
        for lp in range(n_loop):
            for t in range(n_tx):
                base = (lp * n_slot + slot_of_tx[t]) * n_rx
                for x in range(n_rx):
                    zt[j, lp, t, x] = complex(out[base + x, j], out[base + x, k + j])
    return zt


@_jit
def origin_step_correction(
    zt: np.ndarray, tl: np.ndarray, frac: np.ndarray, steps: np.ndarray, x: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """:func:`mmphase.velocity.measure.origin_step_correction` of ``zt`` ``(k, loop,
    channel)`` sampled at ``tl[l] + frac[c]`` (``frac[0] == 0``; at least 4 loops)."""
    k, n_loop, n_chan = zt.shape
    h = n_loop // 2
    d_step = np.zeros(k)
    d_std = np.zeros(k)
    dt = 0.0
    for i in range(h):
        dt += tl[n_loop - h + i] - tl[i]
    dt /= h
    a1 = np.empty(n_chan, dtype=np.complex128)
    a2 = np.empty(n_chan, dtype=np.complex128)
    dphi = np.empty(n_chan)
    w = np.empty(n_chan)
    for j in range(k):
        st = steps[j]
        a1[:] = 0.0
        a2[:] = 0.0
        for i in range(h):
            r1 = complex(math.cos(st * tl[i]), -math.sin(st * tl[i]))
            i2 = n_loop - h + i
            r2 = complex(math.cos(st * tl[i2]), -math.sin(st * tl[i2]))
            for c in range(n_chan):
                a1[c] += r1 * zt[j, i, c]
                a2[c] += r2 * zt[j, i2, c]
        sw = sx = sxx = sy = sxy = 0.0
        for c in range(n_chan):
            rc = complex(math.cos(st * frac[c]), -math.sin(st * frac[c]))
            p = (rc * a2[c] / h) * (rc * a1[c] / h).conjugate()
            dphi[c] = math.atan2(p.imag, p.real)
            w[c] = abs(p)
            sw += w[c]
            sx += w[c] * x[c]
            sxx += w[c] * x[c] * x[c]
            sy += w[c] * dphi[c]
            sxy += w[c] * x[c] * dphi[c]
        det = sw * sxx - sx * sx
        if not det > 1e-12 * max(sw, 1e-300) ** 2:
            continue
        beta = (sw * sxy - sx * sy) / det
        alpha = (sy - beta * sx) / max(sw, 1e-300)
        rr = 0.0
        for c in range(n_chan):
            e = dphi[c] - alpha - beta * x[c]
            rr += w[c] * e * e
        s2 = rr / max(sw, 1e-300) * n_chan / max(n_chan - 2, 1)
        d_step[j] = alpha / dt
        d_std[j] = math.sqrt(s2 * sxx / det * sw / n_chan) / dt
    return d_step, d_std
