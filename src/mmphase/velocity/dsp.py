"""Pure array transforms of FMCW radar frames: range FFT, profiles, peaks, slow-time phase,
Doppler spectra and angle of arrival.

Nothing here knows about files, sockets or the command line. Axis order follows the
project convention: a frame cube is ``(loop, tx, rx, sample)``; after the range transform
``range_bin`` takes the place of ``sample``. Angles are radians, frequencies are in range
bins (cycles per ``n_fft`` samples) unless a name says otherwise.

Phase convention: with the DFT phase referenced to the centre of the ADC window (see
:func:`dft_matrix`), the phase of a reflector's range bin is ``4 pi R / lambda_c`` plus a
constant, ``lambda_c`` being the wavelength at the centre of the ADC window; it grows with
range, so a receding reflector has a positive phase slope along slow time.

Examples
--------
>>> import numpy as np
>>> n = 64
>>> x = np.exp(2j * np.pi * 10.0 * np.arange(n) / n).astype(np.complex64)
>>> prof = np.abs(range_fft(x[None, :]))[0]
>>> int(np.argmax(prof))
10
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np

from mmphase.velocity import kernels

__all__ = [
    "AngleEstimator",
    "angle_of_arrival",
    "ca_cfar",
    "coherent_phase_step",
    "dft_at_bins",
    "dft_matrix",
    "doppler_dft_matrix",
    "doppler_peak",
    "doppler_spectrum",
    "finite_copy",
    "fit_phase_slope",
    "local_maxima",
    "median",
    "noise_floor",
    "range_doppler_maxima",
    "range_doppler_power",
    "range_fft",
    "range_profile",
    "rank_one_excess",
    "refine_peak",
    "unwrap_phase",
    "window",
]

WINDOWS = ("hann", "hamming", "blackman", "rect")


def finite_copy(
    x: np.ndarray, nan: float = 0.0, posinf: float | None = None, neginf: float | None = None
) -> np.ndarray:
    """``np.nan_to_num(x, nan=nan, posinf=posinf, neginf=neginf)`` (a copy): the same
    values, without its overhead on the few-element arrays of a frame's cells (2 us
    rather than 16 when every value is finite or only NaN is not).

    >>> finite_copy(np.array([1.0, np.nan]), nan=5.0).tolist()
    [1.0, 5.0]
    """
    out = np.array(x)
    finite = np.isfinite(out)
    if finite.all():
        return out
    if np.isnan(out).sum() == (~finite).sum():
        out[~finite] = nan
        return out
    return np.nan_to_num(out, copy=False, nan=nan, posinf=posinf, neginf=neginf)


def window(n: int, kind: str = "hann") -> np.ndarray:
    """A symmetric window of ``n`` points, float32, normalised to unit mean.

    Parameters
    ----------
    n : int
        Number of samples.
    kind : {"hann", "hamming", "blackman", "rect"}
        Window shape. Symmetric windows keep the DFT phase at the window centre real,
        which :func:`dft_matrix` relies on.

    Returns
    -------
    ndarray of float32, shape ``(n,)``
    """
    if kind not in WINDOWS:
        raise ValueError(f"unknown window {kind!r}; choose one of {', '.join(WINDOWS)}")
    return _window(int(n), kind).copy()


@functools.lru_cache(maxsize=32)
def _window(n: int, kind: str) -> np.ndarray:
    """:func:`window`, computed once per ``(n, kind)`` (callers get a copy)."""
    if kind == "rect" or n == 1:
        w = np.ones(n)
    else:
        k = np.arange(n) / (n - 1)
        if kind == "hann":
            w = 0.5 - 0.5 * np.cos(2 * np.pi * k)
        elif kind == "hamming":
            w = 0.54 - 0.46 * np.cos(2 * np.pi * k)
        else:
            w = 0.42 - 0.5 * np.cos(2 * np.pi * k) + 0.08 * np.cos(4 * np.pi * k)
    return (w / w.mean()).astype(np.float32)


def range_fft(
    cube: np.ndarray,
    *,
    window_kind: str = "hann",
    remove_dc: bool = True,
    n_fft: int | None = None,
    workers: int | None = None,
) -> np.ndarray:
    """Range FFT over the last (``sample``) axis.

    Parameters
    ----------
    cube : ndarray, shape ``(..., sample)``
        Complex (or real) ADC samples, e.g. ``(loop, tx, rx, sample)``.
    window_kind : str
        Window applied over samples (:func:`window`).
    remove_dc : bool
        Subtract each chirp's mean before windowing (removes the DC spike and most of
        the static leakage at bin 0).
    n_fft : int, optional
        FFT length (zero padding); default the number of samples.
    workers : int, optional
        Threads: use :func:`scipy.fft.fft` with this many workers. By default
        :func:`numpy.fft.fft` in double precision, which is as fast here and spares the
        start-up of importing :mod:`scipy.fft` (about 0.17 s).

    Returns
    -------
    ndarray of complex64, shape ``(..., range_bin)``
        ``range_bin`` has ``n_fft`` entries, bin ``k`` at range
        ``k * range_resolution * n_samples / n_fft``.
    """
    x = np.asarray(cube).astype(np.complex128)
    if remove_dc:
        x -= x.mean(axis=-1, keepdims=True)
    x *= window(x.shape[-1], window_kind)
    return _fft(x, n_fft, axis=-1, workers=workers).astype(np.complex64)


def _fft(x: np.ndarray, n: int | None, axis: int, workers: int | None) -> np.ndarray:
    """numpy's FFT (complex128 is its fast path), or scipy's when threads are asked for."""
    if workers is not None:
        import scipy.fft

        return scipy.fft.fft(x, n=n, axis=axis, workers=workers)
    return np.fft.fft(x, n=n, axis=axis)


def range_profile(spectrum: np.ndarray) -> np.ndarray:
    """Mean magnitude over every axis but the last (non-coherent range profile).

    Parameters
    ----------
    spectrum : ndarray, shape ``(..., range_bin)``

    Returns
    -------
    ndarray of float64, shape ``(range_bin,)``
    """
    s = np.asarray(spectrum)
    return np.abs(s).reshape(-1, s.shape[-1]).mean(axis=0, dtype=np.float64)


def median(x: np.ndarray) -> float:
    """``float(np.median(x))`` over every element (NaN when any is NaN, for an empty
    array too), without its overhead: one partition, the two middle values averaged in
    the array's precision as numpy does.

    >>> median(np.array([3.0, 1.0, 2.0, 10.0]))
    2.5
    """
    flat = np.ravel(x)
    n = flat.size
    if n == 0:
        return float("nan")
    if flat.dtype.kind not in "fiu":
        return float(np.median(flat))
    m = n // 2
    kth = [m - 1, m] if n % 2 == 0 else [m]
    if flat.dtype.kind == "f":
        kth.append(n - 1)  # NaN sorts last: the largest value tells
    part = np.partition(flat, kth)
    if flat.dtype.kind == "f" and np.isnan(part[-1]):
        return float("nan")
    if n % 2:
        return float(part[m])
    if flat.dtype in (np.float32, np.float64):  # np.mean of two: their sum halved, in
        return float((part[m - 1] + part[m]) / 2)  # their precision (float16: in float32)
    return float(np.mean(part[m - 1 : m + 1]))


def noise_floor(profile: np.ndarray, lo: int = 0, hi: int | None = None) -> float:
    """Median of a magnitude profile in ``[lo, hi)``: a robust noise-floor estimate."""
    p = np.asarray(profile)[lo:hi]
    return median(p) if p.size else float("nan")


def local_maxima(
    profile: np.ndarray,
    n: int,
    *,
    lo: int = 0,
    hi: int | None = None,
    min_separation: int = 2,
    threshold: float | None = None,
) -> np.ndarray:
    """Indices of the ``n`` strongest local maxima of ``profile`` in ``[lo, hi)``.

    Parameters
    ----------
    profile : ndarray, shape ``(range_bin,)``
        Magnitude (or power) profile.
    n : int
        Maximum number of peaks returned.
    lo, hi : int
        Bins searched (near-range blanking sets ``lo``).
    min_separation : int
        Peaks closer than this many bins to a stronger one are dropped.
    threshold : float, optional
        Only peaks above this value.

    Returns
    -------
    ndarray of int, shape ``(k,)``, ``k <= n``
        Peak bins, strongest first.
    """
    p = np.asarray(profile, dtype=np.float64)
    hi = p.size if hi is None else min(hi, p.size)
    lo = max(lo, 0)
    if hi - lo < 1 or n < 1:
        return np.zeros(0, dtype=np.intp)
    padded = np.concatenate((p[:1], p, p[-1:]))  # an edge is no maximum of itself
    c = padded[1:-1]
    is_max = (c > padded[:-2]) & (c >= padded[2:])
    is_max[:lo] = False
    is_max[hi:] = False
    if threshold is not None:
        is_max &= c > threshold
    cand = np.flatnonzero(is_max)
    cand = cand[np.argsort(-p[cand], kind="stable")]
    chosen: list[int] = []
    for b in cand:
        if all(abs(int(b) - c0) >= min_separation for c0 in chosen):
            chosen.append(int(b))
            if len(chosen) == n:
                break
    return np.asarray(chosen, dtype=np.intp)


def ca_cfar(
    power: np.ndarray, *, guard: int = 2, train: int = 8, threshold_db: float = 12.0
) -> np.ndarray:
    """Cell-averaging CFAR detections on a power profile.

    Parameters
    ----------
    power : ndarray, shape ``(range_bin,)``
        Power (magnitude squared) profile.
    guard, train : int
        Guard and training cells on each side of the cell under test.
    threshold_db : float
        Detection threshold above the training-cell mean, dB.

    Returns
    -------
    ndarray of bool, shape ``(range_bin,)``
    """
    p = np.asarray(power, dtype=np.float64)
    n = p.size
    kernel = np.ones(2 * (guard + train) + 1)
    kernel[train : train + 2 * guard + 1] = 0.0
    padded = np.pad(p, guard + train, mode="reflect")
    sums = np.convolve(padded, kernel, mode="valid")[:n]
    mean = sums / kernel.sum()
    return p > mean * 10 ** (threshold_db / 10)


def refine_peak(profile: np.ndarray, index: int) -> float:
    """Sub-bin peak position by a parabola through the log of three bins.

    Parameters
    ----------
    profile : ndarray, shape ``(bin,)``
        Positive magnitudes.
    index : int
        A local maximum.

    Returns
    -------
    float
        Fractional bin in ``[index - 0.5, index + 0.5]``.
    """
    p = np.asarray(profile)
    if index <= 0 or index >= p.size - 1:
        return float(index)
    a, b, c = np.log(np.maximum(p[index - 1 : index + 2].astype(np.float64), 1e-30))
    den = a - 2 * b + c
    if den >= 0:
        return float(index)
    off = 0.5 * (a - c) / den
    if off == off:  # np.clip to [-0.5, 0.5] (NaN stays NaN), without its overhead
        off = min(max(off, -0.5), 0.5)
    return float(index + off)


def dft_matrix(
    n_samples: int,
    bins: Sequence[float] | np.ndarray,
    *,
    n_fft: int | None = None,
    window_kind: str = "hann",
    remove_dc: bool = True,
) -> np.ndarray:
    """Matrix that evaluates the windowed range DFT at (fractional) bins.

    ``x @ dft_matrix(...)`` equals the range FFT of ``x`` at the given bins (for integer
    bins, up to a constant phase per bin), with the phase referenced to the centre of the
    window: a tone at frequency ``f`` evaluated at bin ``f`` has the phase the signal has
    at the window centre. DC removal is folded into the matrix.

    Parameters
    ----------
    n_samples : int
        Samples per chirp.
    bins : sequence of float, shape ``(k,)``
        Bins (in units of ``n_fft``-point FFT bins).
    n_fft : int, optional
        FFT length the bins refer to; default ``n_samples``.
    window_kind : str
        Window (:func:`window`).
    remove_dc : bool
        Fold the subtraction of the chirp mean into the matrix.

    Returns
    -------
    ndarray of complex64, shape ``(n_samples, k)``
    """
    n_fft = n_samples if n_fft is None else n_fft
    f = np.asarray(bins, dtype=np.float64).reshape(-1)
    t = np.arange(n_samples) - (n_samples - 1) / 2
    w = window(n_samples, window_kind).astype(np.float64)
    m = w[:, None] * np.exp(-2j * np.pi * t[:, None] * f[None, :] / n_fft)
    if remove_dc:
        m = m - m.mean(axis=0, keepdims=True)
    return m.astype(np.complex64)


def dft_at_bins(cube: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """Range DFT of every chirp at a few bins: a ``(sample, k)`` matrix product.

    Computed as a real float32 product on the interleaved (re, im) view of the cube,
    which is several times faster than a complex product with few columns.

    Parameters
    ----------
    cube : ndarray, shape ``(..., sample)``
    matrix : ndarray of complex64, shape ``(sample, k)``
        From :func:`dft_matrix`.

    Returns
    -------
    ndarray of complex64, shape ``(..., k)``
    """
    x = np.asarray(cube)
    n, k = matrix.shape
    flat = np.ascontiguousarray(x.reshape(-1, x.shape[-1]), dtype=np.complex64)
    mr = matrix.real.astype(np.float32)
    mi = matrix.imag.astype(np.float32)
    b = np.empty((n, 2, 2 * k), dtype=np.float32)
    b[:, 0, :k], b[:, 0, k:] = mr, mi  # real part of x
    b[:, 1, :k], b[:, 1, k:] = -mi, mr  # imaginary part of x
    out = flat.view(np.float32) @ b.reshape(2 * n, 2 * k)
    z = np.empty((out.shape[0], k), dtype=np.complex64)
    z.real, z.imag = out[:, :k], out[:, k:]
    return z.reshape(*x.shape[:-1], k)


def unwrap_phase(z: np.ndarray, axis: int = 0, *, centre: bool = True) -> np.ndarray:
    """Unwrapped phase of complex samples along ``axis``.

    Parameters
    ----------
    z : ndarray, complex
    axis : int
        Slow-time axis.
    centre : bool
        Unwrap outwards from the middle sample in both directions (a noisy first sample
        cannot offset the whole series by 2 pi); otherwise from the first sample.

    Returns
    -------
    ndarray of float64, radians
    """
    ph = np.angle(np.asarray(z))
    if not centre:
        return np.unwrap(ph, axis=axis)
    ph = np.moveaxis(ph, axis, 0)
    mid = ph.shape[0] // 2
    if ph.shape[0] < 2:
        return np.moveaxis(ph.astype(np.float64), 0, axis)
    # np.unwrap of ph[mid:] forwards and of ph[:mid + 1] backwards, in one pass: the
    # steps away from the middle, their 2 pi corrections (np.unwrap's rule), summed
    # outwards; both halves start from ph[mid], so the result is continuous there
    step = np.concatenate((ph[mid - 1 :: -1] - ph[mid:0:-1], ph[mid + 1 :] - ph[mid:-1]))
    if (np.abs(step) < np.pi).all():
        # every step below pi (the usual case after demodulation): nothing to correct
        return np.moveaxis(ph.astype(np.float64), 0, axis)
    corr = np.mod(step + np.pi, 2 * np.pi) - np.pi
    np.copyto(corr, np.pi, where=(corr == -np.pi) & (step > 0))
    corr -= step
    np.copyto(corr, 0.0, where=np.abs(step) < np.pi)
    out = np.array(ph, dtype=np.float64)
    out[mid + 1 :] += np.cumsum(corr[mid:], axis=0)
    out[mid - 1 :: -1] += np.cumsum(corr[:mid], axis=0) if mid else 0.0
    return np.moveaxis(out, 0, axis)


def coherent_phase_step(z: np.ndarray, axis: int = 0) -> np.ndarray:
    """Phase step between consecutive slow-time samples, from the coherent sum of
    lag-one products over the channels (pulse-pair), radians in ``(-pi, pi]``.

    Parameters
    ----------
    z : ndarray, complex, shape ``(loop, channel)`` or ``(loop, channel, k)``
        Slow time on ``axis``.

    Returns
    -------
    ndarray, shape ``()`` or ``(k,)``
    """
    # in C order first: numpy sums in memory order, and a view of other memory (the
    # raw-value DFT's reflector-major one) would round differently
    x = np.ascontiguousarray(np.moveaxis(np.asarray(z), axis, 0))
    prod = (np.conj(x[:-1]) * x[1:]).sum(axis=(0, 1))
    return np.angle(prod)


def fit_phase_slope(
    z: np.ndarray,
    times: np.ndarray,
    step0: float | np.ndarray,
    *,
    iterations: int = 2,
    with_phase: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """Slope of the slow-time phase of reflectors seen on several channels.

    The series is demodulated by a first estimate of the slope, the channels are
    combined coherently (each rotated by its own mean phase: maximum-ratio), the residual
    phase is unwrapped from the centre outwards in both directions and fitted by a
    straight line; the slope of that line corrects the first estimate. This is a
    least-squares fit of the unwrapped phase, free of the 2 pi ambiguity as long as the
    first estimate is within half a cycle per step.

    Parameters
    ----------
    z : ndarray of complex, shape ``(loop, channel)`` or ``(loop, channel, k)``
        Complex value of each reflector's range bin per loop and virtual channel.
    times : ndarray of float, shape ``(loop, channel)``
        Time of each sample in units of the slow-time step: the loop index plus the
        channel's TDM offset as a fraction of a loop.
    step0 : float or ndarray, shape ``(k,)``
        First estimate of the phase step per unit time, radians
        (:func:`coherent_phase_step`).
    iterations : int
        Demodulate-and-fit passes.
    with_phase : bool
        Also return the unwrapped phase (otherwise ``phase`` is None, which spares its
        unwrapping).

    Returns
    -------
    step : ndarray, shape ``(k,)`` (scalar-shaped ``()`` for 2-D ``z``)
        Phase step per unit time, radians.
    step_std : ndarray, like ``step``
        Standard error from the fit residuals, radians (inflated for residuals that are
        correlated along slow time).
    channel_vector : ndarray of complex, shape ``(channel[, k])``
        Mean of each channel after demodulation (TDM motion compensated): the array
        vector for angle estimation.
    phase : ndarray of float, shape ``(loop[, k])``
        Unwrapped slow-time phase of the combined channels (demodulation added back),
        radians, for plotting; None unless ``with_phase``.
    """
    z = np.asarray(z)
    single = z.ndim == 2
    if single:
        z = z[..., None]
    n_loop, _, k = z.shape
    t = np.asarray(times, dtype=np.float64)
    tl = t[:, 0]
    frac = t[0] - t[0, 0]  # per-channel offset, (channel,)
    tc = tl - tl.mean()
    sxx = float(tc @ tc)
    step = np.broadcast_to(np.asarray(step0, dtype=np.float64), (k,)).copy()
    step_std = np.full(k, np.inf)
    # (k, loop, channel), complex128 once (the products below would convert it each time)
    zt = np.ascontiguousarray(np.moveaxis(z, 2, 0), dtype=np.complex128)
    fast = kernels.compiled()
    if fast is not None and np.isfinite(zt).all() and np.isfinite(step).all():
        tl_c, n_it = np.ascontiguousarray(tl), int(iterations)
        st_, sd_, a_, ph_ = fast.fit_phase_slope(zt, tl_c, frac, step, n_it, bool(with_phase))
        return _fit_outputs(st_, sd_, a_, ph_ if with_phase else None, single)

    def combine(st: np.ndarray, series: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """Channel vector ``a`` (k, channel) and series ``s`` (k, loop; None unless
        ``series``) of ``y = z exp(-i st t)`` = ``z ra rb`` (loop, channel factors):
        ``a = rb (ra z) / loops``, ``s = ra (z (rb conj(a)))`` (batched matvecs)."""
        ra = np.exp(-1j * np.multiply.outer(st, tl))  # (k, loop)
        rb = np.exp(-1j * np.multiply.outer(st, frac))  # (k, channel)
        a = rb * (np.matmul(ra[:, None, :], zt)[:, 0, :] / n_loop)  # mean of y over loops
        if not series:
            return a, None
        s = ra * np.matmul(zt, (rb * np.conj(a))[:, :, None])[:, :, 0]  # sum_c y conj(a)
        return a, s

    for _ in range(max(iterations, 1)):
        a, s = combine(step)
        resid = _unwrap_rows(s)  # type: ignore[arg-type]
        if sxx <= 0 or n_loop < 3:
            break
        resid = resid - resid.mean(axis=1, keepdims=True)
        b = resid @ tc / sxx
        step = step + b
        r = resid - np.multiply.outer(b, tc)
        rr = (r * r).sum(axis=1)
        step_std = np.sqrt(rr / max(n_loop - 2, 1) / sxx)
        # residuals correlated along slow time (vibration, phase noise) carry fewer
        # independent samples: inflate by sqrt((1 + rho) / (1 - rho)), rho the lag-1
        # autocorrelation of the residual
        rho = np.clip((r[:, 1:] * r[:, :-1]).sum(axis=1) / np.maximum(rr, 1e-300), 0.0, 0.95)
        step_std = step_std * np.sqrt((1 + rho) / (1 - rho))
    a, s = combine(step, series=with_phase)
    phase = None
    if s is not None:
        phase = (_unwrap_rows(s) + np.multiply.outer(step, tl)).T
    return _fit_outputs(step, step_std, a.T, phase, single)


def _unwrap_rows(s: np.ndarray) -> np.ndarray:
    """``unwrap_phase(s, axis=1)`` of a ``(k, loop)`` array: when no step between
    neighbours reaches pi (the usual case after demodulation) the wrapped phase itself,
    without the moved axes and concatenated steps (the same values)."""
    ph = np.angle(s)
    if ph.shape[1] < 2 or (np.abs(np.diff(ph, axis=1)) < np.pi).all():
        return ph
    return unwrap_phase(s, axis=1)


def _fit_outputs(step, step_std, a, phase, single: bool):
    """:func:`fit_phase_slope`'s outputs, scalar-shaped for a single reflector."""
    if single:
        return step[0], step_std[0], a[:, 0], None if phase is None else phase[:, 0]
    return step, step_std, a, phase


class AngleEstimator:
    """Direction of a reflector from its virtual-array vector (Bartlett beamformer).

    A coarse grid of steering phases is computed once; each estimate takes the best grid
    point, then a fine local grid and a parabolic interpolation. With two elevation levels
    one half wavelength apart (the AWR1843BOOST's raised TX1) the best elevation of each
    azimuth is closed-form, so only azimuth is searched. No BLAS call: the products are
    tiny and elementwise numpy is faster than a threaded matrix-vector product.

    Parameters
    ----------
    positions : ndarray, shape ``(channel, 2)``
        Virtual positions (azimuth x, elevation z) in half wavelengths
        (``config.virtual_positions.reshape(-1, 2)``).
    elevation : bool
        Also estimate the elevation direction cosine when the array has elevation
        (distinct z); otherwise the elevation is taken as zero.
    grid : int
        Points of the coarse grid over ``u = sin(az) cos(el)`` in ``[-1, 1]``.

    Notes
    -----
    The received phase of channel ``c`` is ``-pi (x_c u + z_c w)`` (a shorter path, a
    smaller phase), with positions in half wavelengths.
    """

    def __init__(self, positions: np.ndarray, *, elevation: bool = True, grid: int = 121) -> None:
        pos = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        self.x, self.z = pos[:, 0].copy(), pos[:, 1].copy()
        levels = np.unique(self.z)
        self.use_el = bool(elevation and levels.size > 1)
        if not self.use_el:
            levels = levels[:1]
        # channels grouped by elevation level: the beam is separable in (u, w)
        self.z_levels = levels
        self.group = np.searchsorted(levels, self.z) if self.use_el else np.zeros(len(self.z), int)
        self.grid_u = np.linspace(-1.0, 1.0, grid)
        self.grid_w = np.linspace(-0.8, 0.8, 33) if self.use_el else np.zeros(1)
        self.du = self.grid_u[1] - self.grid_u[0]
        self.dw = (self.grid_w[1] - self.grid_w[0]) if self.use_el else 0.0
        self._coarse_u = np.exp(1j * np.pi * np.multiply.outer(self.grid_u, self.x))  # (U, C)
        self._coarse_w = np.exp(1j * np.pi * np.multiply.outer(self.grid_w, self.z_levels))
        self._valid = np.add.outer(self.grid_u**2, self.grid_w**2) < 1.0
        self._fine = np.arange(-4, 5) / 4.0
        self._two_levels = bool(
            self.use_el and self.z_levels.size == 2 and self.z_levels[1] - self.z_levels[0] == 1
        )

    def _power(self, a: np.ndarray, eu: np.ndarray, ew: np.ndarray) -> np.ndarray:
        """Beam power on a (u, w) grid from the u and w phase factors: ``(U, W)``."""
        prod = eu * a[None, :]  # (U, C)
        if self.use_el:
            parts = np.stack(
                [prod[:, self.group == g].sum(axis=1) for g in range(self.z_levels.size)], axis=1
            )  # (U, G)
        else:
            parts = prod.sum(axis=1, keepdims=True)
        beam = (parts[:, None, :] * ew[None, :, :]).sum(axis=-1)  # (U, W)
        return beam.real**2 + beam.imag**2

    def estimate(self, channel_vector: np.ndarray) -> tuple[float, float, float]:
        """Direction cosines of the strongest direction.

        Parameters
        ----------
        channel_vector : ndarray of complex, shape ``(channel,)``
            Complex amplitude per virtual channel, TDM motion compensated.

        Returns
        -------
        u : float
            Azimuth direction cosine ``sin(az) cos(el)`` (positive toward +x).
        w : float
            Elevation direction cosine ``sin(el)``.
        cos_boresight : float
            Cosine of the angle between the line of sight and the boresight,
            ``sqrt(1 - u^2 - w^2)``.

        Notes
        -----
        ``self.last_coherence`` is then the beam peak over the array energy
        (``|s^H a|^2 / (C |a|^2)``, 1 for a single point scatterer, lower for a mixture
        of directions in the range bin).
        """
        a = np.ascontiguousarray(channel_vector, dtype=np.complex128).reshape(-1)
        if self._two_levels:
            u, w, peak = self._estimate_two_levels(a)
        else:
            u, w, peak = self._estimate_grid(a)
        cos_b = float(np.sqrt(max(1.0 - u * u - w * w, 0.0)))
        self.last_coherence = float(peak / max(a.size * float(np.vdot(a, a).real), 1e-300))
        return u, w, cos_b

    def estimate_many(
        self, channel_vectors: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`estimate` for several reflectors at once.

        Parameters
        ----------
        channel_vectors : ndarray of complex, shape ``(channel, k)``

        Returns
        -------
        u, w, cos_boresight, coherence : ndarray, shape ``(k,)``
        """
        a = np.asarray(channel_vectors, dtype=np.complex128)
        k = a.shape[1]
        if not self._two_levels:
            out = np.empty((4, k))
            for j in range(k):
                out[:3, j] = self.estimate(a[:, j])
                out[3, j] = self.last_coherence
            return out[0], out[1], out[2], out[3]
        low = self.group == 0
        fast = kernels.compiled()
        if fast is not None and np.isfinite(a).all():
            out = fast.angles_two_levels(
                np.ascontiguousarray(a), low, self.x, self.grid_u, self._coarse_u, self._fine
            )
            return out[0], out[1], out[2], out[3]
        cols = np.arange(k)
        a_lo, a_hi = a[low], a[~low]  # (C0, k), (C1, k)
        x_lo, x_hi = self.x[low], self.x[~low]

        def finish(us: np.ndarray, a0: np.ndarray, a1: np.ndarray):
            # us, a0, a1 (M, k): the beams of the two levels, best w, power
            w = np.angle(a0 * np.conj(a1)) / np.pi
            p = (np.abs(a0) + np.abs(a1)) ** 2
            bad = us**2 + w**2 >= 1.0
            if bad.any():
                wc = np.sign(w) * np.sqrt(np.maximum(1.0 - us**2, 0.0)) * 0.999
                pc = np.abs(a0 + np.exp(1j * np.pi * wc) * a1) ** 2
                p, w = np.where(bad, pc, p), np.where(bad, wc, w)
            return p, w

        def power(us: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            # us (M, k), each column its own u values: beams summed per level
            e_lo = np.exp(1j * np.pi * us[:, :, None] * x_lo)  # (M, k, C0)
            e_hi = np.exp(1j * np.pi * us[:, :, None] * x_hi)
            a0 = np.matmul(e_lo.transpose(1, 0, 2), a_lo.T[:, :, None])[:, :, 0].T
            a1 = np.matmul(e_hi.transpose(1, 0, 2), a_hi.T[:, :, None])[:, :, 0].T
            return finish(us, a0, a1)

        ug = np.broadcast_to(self.grid_u[:, None], (self.grid_u.size, k))
        # the coarse grid is shared by every column: two matrix products
        p, _ = finish(ug, self._coarse_u[:, low] @ a_lo, self._coarse_u[:, ~low] @ a_hi)
        i = np.argmax(p, axis=0)
        fu = np.clip(self.grid_u[i][None, :] + self._fine[:, None] * self.du, -0.9999, 0.9999)
        pf, _ = power(fu)
        ii = np.argmax(pf, axis=0)
        inner = (ii > 0) & (ii < pf.shape[0] - 1)
        lo, mid, hi = (pf[np.clip(ii + d, 0, pf.shape[0] - 1), cols] for d in (-1, 0, 1))
        den = lo - 2 * mid + hi
        ok = inner & (den < 0)
        off = np.where(ok, np.clip(0.5 * (lo - hi) / np.where(ok, den, -1.0), -0.5, 0.5), 0.0)
        u = fu[ii, cols] + off * self.du / 4
        pu, wu = power(u[None, :])
        pu, w = pu[0], wu[0]
        cos_b = np.sqrt(np.maximum(1.0 - u * u - w * w, 0.0))
        energy = a.shape[0] * np.maximum((np.abs(a) ** 2).sum(axis=0), 1e-300)
        return u, w, cos_b, pu / energy

    def _estimate_two_levels(self, a: np.ndarray) -> tuple[float, float, float]:
        """Two elevation levels one half wavelength apart (AWR1843BOOST): for each ``u``
        the best ``w`` is closed-form, ``pi w = arg(A0 conj(A1))``, and the beam power
        ``(|A0| + |A1|)^2``, with ``A_g(u)`` the beam of the channels of level ``g``."""
        low = self.group == 0

        def beams(eu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            prod = eu * a[None, :]
            return prod[:, low].sum(axis=1), prod[:, ~low].sum(axis=1)

        def power(us: np.ndarray, eu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            a0, a1 = beams(eu)
            w = np.angle(a0 * np.conj(a1)) / np.pi
            p = (np.abs(a0) + np.abs(a1)) ** 2
            # a direction outside the unit circle gets the power with its w clipped
            bad = us**2 + w**2 >= 1.0
            if bad.any():
                wc = np.sign(w[bad]) * np.sqrt(np.maximum(1.0 - us[bad] ** 2, 0.0)) * 0.999
                p[bad] = np.abs(a0[bad] + np.exp(1j * np.pi * wc) * a1[bad]) ** 2
                w = w.copy()
                w[bad] = wc
            return p, w

        p, _w = power(self.grid_u, self._coarse_u)
        i = int(np.argmax(p))
        fu = self.grid_u[i] + self._fine * self.du
        fu = np.clip(fu, -0.9999, 0.9999)
        pf, _wf = power(fu, np.exp(1j * np.pi * np.multiply.outer(fu, self.x)))
        ii = int(np.argmax(pf))
        u = float(fu[ii]) + parabola_offset(pf, ii) * self.du / 4
        eu = np.exp(1j * np.pi * u * self.x)[None, :]
        pu, wu = power(np.array([u]), eu)
        return u, float(wu[0]), float(pu[0])

    def _estimate_grid(self, a: np.ndarray) -> tuple[float, float, float]:
        """Coarse (u, w) grid, a fine local grid and parabolic interpolation."""
        p = np.where(self._valid, self._power(a, self._coarse_u, self._coarse_w), -1.0)
        i, j = np.unravel_index(int(np.argmax(p)), p.shape)
        fu = self.grid_u[i] + self._fine * self.du
        fw = self.grid_w[j] + self._fine * self.dw if self.use_el else self.grid_w[:1]
        eu = np.exp(1j * np.pi * np.multiply.outer(fu, self.x))
        ew = np.exp(1j * np.pi * np.multiply.outer(fw, self.z_levels))
        pf = self._power(a, eu, ew)
        pf = np.where(np.add.outer(fu**2, fw**2) < 1.0, pf, 0.0)
        ii, jj = np.unravel_index(int(np.argmax(pf)), pf.shape)
        u = float(fu[ii]) + parabola_offset(pf[:, jj], ii) * self.du / 4
        w = float(fw[jj])
        if self.use_el:
            w += parabola_offset(pf[ii, :], jj) * self.dw / 4
        return u, w, float(pf[ii, jj])


def parabola_offset(values: np.ndarray, i: int | np.integer) -> float:
    """Vertex offset (in samples, within +-0.5) of a parabola through ``values[i-1:i+2]``
    (in float arithmetic: it runs per cell of the angle searches)."""
    if i <= 0 or i >= len(values) - 1:
        return 0.0
    a, b, c = (float(x) for x in values[i - 1 : i + 2])
    den = a - 2 * b + c
    if den >= 0:
        return 0.0
    off = 0.5 * (a - c) / den
    return min(max(off, -0.5), 0.5) if off == off else off  # NaN stays NaN, as np.clip


def angle_of_arrival(
    channel_vector: np.ndarray, positions: np.ndarray, *, elevation: bool = True
) -> tuple[float, float, float]:
    """One-off :meth:`AngleEstimator.estimate` (builds the grid each call).

    Parameters
    ----------
    channel_vector : ndarray of complex, shape ``(channel,)``
    positions : ndarray, shape ``(channel, 2)``, half wavelengths
    elevation : bool

    Returns
    -------
    u, w, cos_boresight : float
    """
    return AngleEstimator(positions, elevation=elevation).estimate(channel_vector)


def doppler_spectrum(
    z: np.ndarray, *, window_kind: str = "rect", n_fft: int | None = None
) -> np.ndarray:
    """Doppler power spectrum over slow time, summed non-coherently over channels.

    Parameters
    ----------
    z : ndarray of complex, shape ``(loop, channel)``
    window_kind : str
        Slow-time window.
    n_fft : int, optional
        FFT length; default the number of loops.

    Returns
    -------
    ndarray of float64, shape ``(n_fft,)``
        Power per Doppler bin, FFT order (bin ``k`` and ``k - n_fft`` alias; use
        :func:`doppler_peak`).
    """
    x = np.asarray(z).astype(np.complex128)
    w = window(x.shape[0], window_kind)
    spec = np.fft.fft(x * w[:, None], n=n_fft, axis=0)
    return (np.abs(spec) ** 2).sum(axis=1)


def doppler_peak(power: np.ndarray, *, interpolate: bool = False) -> float:
    """Signed Doppler bin of the spectrum peak (in ``[-n/2, n/2)``), optionally refined
    by a parabola through the log power of the peak and its two neighbours.

    Parameters
    ----------
    power : ndarray, shape ``(n_fft,)``
        From :func:`doppler_spectrum` (FFT order).
    interpolate : bool
        Sub-bin interpolation (circular neighbours).

    Returns
    -------
    float
        Signed bin; velocity is ``bin * lambda / (2 n_fft Tr)``.
    """
    p = np.asarray(power, dtype=np.float64)
    n = p.size
    k = int(np.argmax(p))
    delta = 0.0
    if interpolate and n >= 3:
        a, b, c = np.log(np.maximum(p[[(k - 1) % n, k, (k + 1) % n]], 1e-300))
        den = a - 2 * b + c
        if den < 0:
            delta = float(np.clip(0.5 * (a - c) / den, -0.5, 0.5))
    signed = k if k < n / 2 else k - n
    if signed == -n // 2 and n % 2 == 0 and delta < 0:
        signed += n
    return float(signed + delta)


def doppler_dft_matrix(n_loops: int, n_fft: int | None = None) -> np.ndarray:
    """Rectangular-window DFT over slow time as a matrix.

    Parameters
    ----------
    n_loops : int
        Slow-time samples.
    n_fft : int, optional
        Doppler bins (default ``n_loops``; more is zero padding).

    Returns
    -------
    ndarray of complex64, shape ``(n_fft, n_loops)``
        Row ``d`` is Doppler bin ``d`` (FFT order).
    """
    n_fft = n_loops if n_fft is None else int(n_fft)
    k = np.arange(n_fft)[:, None] * np.arange(n_loops)[None, :]
    return np.exp(-2j * np.pi * k / n_fft).astype(np.complex64)


def range_doppler_power(
    spectrum: np.ndarray, doppler_matrix: np.ndarray, *, work: dict | None = None
) -> np.ndarray:
    """Range-Doppler power map summed non-coherently over channels.

    Coherent integration over slow time concentrates a static reflector (one radial
    velocity per direction) into one Doppler bin per channel while the noise spreads
    over all of them: the peak over Doppler of a range bin gains about ``10 log10(loops)``
    dB of SNR over a magnitude profile, which is what lets weak static reflectors be
    detected beside a strong mover. A constant phase per channel (the TDM offset of its
    TX slot) does not matter: the channels are summed in power.

    Parameters
    ----------
    spectrum : ndarray of complex, shape ``(loop, ..., range_bin)``
        Range FFT of evenly spaced loops (any channel axes in between).
    doppler_matrix : ndarray of complex, shape ``(doppler, loop)``
        From :func:`doppler_dft_matrix`.
    work : dict, optional
        Scratch buffers kept by the caller between calls of the same shapes (spares
        the page faults of fresh intermediate arrays; the result is the same).

    Returns
    -------
    ndarray of float32, shape ``(doppler, range_bin)``
        Power per Doppler bin (FFT order) and range bin, summed over channels.
    """
    s = np.asarray(spectrum)
    n_loop, n_bin = s.shape[0], s.shape[-1]
    n_dop = doppler_matrix.shape[0]
    if work is None:
        work = {}
    key = (s.shape, n_dop)
    if work.get("key") != key:
        work.clear()
        work["key"] = key
        work["x"] = np.empty(s.shape, dtype=np.complex64)
        work["y"] = np.empty((n_dop, s.size // n_loop), dtype=np.complex64)
        work["p"] = np.empty((n_dop, s.size // n_loop), dtype=np.float32)
    x, y, p = work["x"], work["y"], work["p"]
    np.copyto(x, s)  # contiguous complex64
    np.matmul(doppler_matrix, x.reshape(n_loop, -1), out=y)
    np.abs(y, out=p)
    p *= p
    return p.reshape(n_dop, -1, n_bin).sum(axis=1)


def rank_one_excess(
    z: np.ndarray,
    times: np.ndarray,
    step: np.ndarray,
    channel_vector: np.ndarray,
    noise_var: float,
) -> np.ndarray:
    """Fraction of a reflector's signal energy that one point scatterer cannot explain.

    A point scatterer seen over a frame is ``y[l, c] = s[l] a[c]`` after demodulation:
    one array vector ``a`` (its direction) times one slow-time series ``s`` (whatever its
    motion: vibration and range migration only change ``s``). Several scatterers that
    share the range bin and move differently (a person's torso and limbs) are not of
    that form. The residual energy of the best such fit beyond what the noise leaves
    (``noise_var`` per sample over ``loop x (channel - 1)`` degrees of freedom), over the
    signal energy, is 0 for a point scatterer (up to noise) and grows with the share of
    the other scatterers.

    Parameters
    ----------
    z : ndarray of complex, shape ``(loop, channel, k)``
    times : ndarray, shape ``(loop, channel)``
        Sample times in units of the slow-time step (as for :func:`fit_phase_slope`).
    step : ndarray, shape ``(k,)``
        Phase step per unit time, radians.
    channel_vector : ndarray of complex, shape ``(channel, k)``
        Array vector of each reflector (from :func:`fit_phase_slope`).
    noise_var : float
        Noise variance of one complex sample.

    Returns
    -------
    ndarray of float, shape ``(k,)``
        Excess residual fraction (>= 0; NaN when the energy is not above the noise).
    """
    z = np.asarray(z)
    n_loop, n_chan, _ = z.shape
    t = np.asarray(times, dtype=np.float64)
    # remove each channel's TDM offset only: a per-loop phase is absorbed by s[l]
    frac = t[0] - t[0, 0]
    y = z * np.exp(-1j * np.multiply.outer(frac, np.asarray(step, dtype=np.float64)))[None]
    a = np.asarray(channel_vector)
    na = np.maximum((np.abs(a) ** 2).sum(axis=0), 1e-30)  # (k,)
    s = np.einsum("lck,ck->lk", y, np.conj(a)) / na  # least-squares s[l] for fixed a
    total = (np.abs(y) ** 2).sum(axis=(0, 1))
    explained = (np.abs(s) ** 2).sum(axis=0) * na
    resid = np.maximum(total - explained, 0.0)
    nv = max(float(noise_var), 0.0) if np.isfinite(noise_var) else 0.0
    signal = total - nv * n_loop * n_chan
    excess = np.maximum(resid - nv * n_loop * (n_chan - 1), 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(signal > 0, excess / np.maximum(signal, 1e-30), np.nan)
    return out


def range_doppler_maxima(
    power: np.ndarray,
    n: int,
    *,
    lo: int = 0,
    hi: int | None = None,
    min_separation: int = 2,
    threshold: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The ``n`` strongest local maxima of a range-Doppler map, at most one per range bin.

    A cell is a maximum when no cell of its 3 x 3 neighbourhood is larger (Doppler is
    circular). A weak reflector beside a strong mover in range is a maximum of its own
    in Doppler even where the mover's range skirt hides it in a range profile. Maxima
    are taken strongest first; one closer than ``min_separation`` range bins to a
    stronger one is dropped.

    Parameters
    ----------
    power : ndarray, shape ``(doppler, range_bin)``
        From :func:`range_doppler_power`.
    n : int
        Maximum number of maxima.
    lo, hi : int
        Range bins searched.
    min_separation : int
        Range bins between chosen maxima.
    threshold : float, optional
        Only cells above this power.

    Returns
    -------
    range_bins, doppler_bins : ndarray of int, shape ``(k,)``, ``k <= n``
        Strongest first.
    """
    p = np.asarray(power)
    if p.dtype not in (np.float32, np.float64):
        p = p.astype(np.float64)  # (float32 maps are compared as they are: exactly alike)
    n_dop, n_bin = p.shape
    hi = n_bin if hi is None else min(hi, n_bin)
    lo = max(lo, 0)
    empty = np.zeros(0, dtype=np.intp)
    if hi - lo < 1 or n < 1:
        return empty, empty
    fast = kernels.compiled()
    if fast is not None and np.isfinite(p).all():
        thr = -np.inf if threshold is None else float(threshold)
        return fast.range_doppler_maxima(
            np.ascontiguousarray(p), int(n), int(lo), int(hi), int(min_separation), thr
        )
    # Doppler wraps around; the range edges are no neighbours
    padded = np.empty((n_dop + 2, n_bin + 2), dtype=p.dtype)
    padded[1:-1, 1:-1] = p
    padded[0, 1:-1], padded[-1, 1:-1] = p[-1], p[0]
    padded[:, 0], padded[:, -1] = -np.inf, -np.inf
    c = padded[1:-1, 1:-1]
    is_max = np.ones_like(c, dtype=bool)
    for dd in (-1, 0, 1):
        for dr in (-1, 0, 1):
            if dd == 0 and dr == 0:
                continue
            nb = padded[1 + dd : 1 + dd + n_dop, 1 + dr : 1 + dr + n_bin]
            # ties: the earlier cell wins
            is_max &= (c > nb) if (dd, dr) > (0, 0) else (c >= nb)
    is_max[:, :lo] = False
    is_max[:, hi:] = False
    if threshold is not None:
        is_max &= c > np.float64(threshold)  # compared in double, as given
    d_idx, r_idx = np.nonzero(is_max)
    order = np.argsort(-c[d_idx, r_idx], kind="stable")
    chosen_r: list[int] = []
    chosen_d: list[int] = []
    for j in order:
        r = int(r_idx[j])
        if all(abs(r - c0) >= min_separation for c0 in chosen_r):
            chosen_r.append(r)
            chosen_d.append(int(d_idx[j]))
            if len(chosen_r) == n:
                break
    return np.asarray(chosen_r, dtype=np.intp), np.asarray(chosen_d, dtype=np.intp)


def doppler_step_candidates(z: np.ndarray, times: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """The candidate slow-time phase step with the most coherent power, per reflector.

    Parameters
    ----------
    z : ndarray of complex, shape ``(loop, channel, k)``
    times : ndarray, shape ``(loop, channel)``
        Sample times in units of the slow-time step.
    steps : ndarray, shape ``(m, k)``
        Candidate phase steps per unit time, radians (e.g. the aliases of a coarse
        Doppler bin and the pulse-pair estimate).

    Returns
    -------
    ndarray, shape ``(k,)``
        For each reflector the candidate maximising ``sum_c |sum_l z exp(-i step t)|^2``.
    """
    z = np.asarray(z)
    t = np.asarray(times, dtype=np.float64)
    st = np.asarray(steps, dtype=np.float64)
    fast = kernels.compiled()
    if fast is not None and np.isfinite(z).all() and np.isfinite(st).all():
        zt = np.ascontiguousarray(z.transpose(2, 0, 1), dtype=np.complex128)
        return fast.step_candidates(zt, np.ascontiguousarray(t[:, 0]), np.ascontiguousarray(st))
    # a channel's constant time offset only rotates its sum: the loop times suffice
    rot = np.exp(-1j * st.T[:, :, None] * t[:, 0][None, None, :])  # (k, m, loop)
    sums = np.matmul(rot.astype(np.complex64), np.ascontiguousarray(z.transpose(2, 0, 1)))
    coh = (sums.real**2 + sums.imag**2).sum(axis=2)  # (k, m)
    best = np.argmax(coh, axis=1)
    return st[best, np.arange(st.shape[1])]
