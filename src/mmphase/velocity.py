"""Per-frame ego-velocity estimators: the phase method and the Doppler-FFT baselines.

The phase method (``method="phase"``), per frame:

1. detection map: range FFT of a few evenly spaced loops (windowed, DC-removed), a DFT
   over those loops at each range bin, power summed over the virtual channels (a static
   reflector gathers in one Doppler bin per channel, the noise does not); near range
   blanked (``min_range_m``);
2. the ``peaks`` strongest local maxima of that range-Doppler map (at most one per range
   bin; or CA-CFAR detections), refined to a fractional bin;
3. tracks: peaks are matched to tracks of earlier frames within ``gate_bins`` range bins
   of where the platform's own motion puts them and near the track's radial velocity
   (:class:`mmphase.reflectors.ReflectorTracker`);
4. for each kept bin, the complex value of every loop and virtual channel (a small
   ``(sample, bin)`` matrix product instead of a full FFT), its slow-time phase
   demodulated, combined over channels, unwrapped from the centre in both directions and
   fitted by a line: radial velocity ``v_r = lambda dphi / (4 pi Tr)`` with ``Tr`` the
   same-TX repeat period and ``lambda`` the ADC-window-centre wavelength;
5. angle of arrival from the virtual array after TDM motion compensation (each TX slot
   ``k`` is rotated back by ``4 pi v_r k Tc / lambda``), forward speed
   ``v = -v_r / cos(theta)``;
6. robust fusion, one reflector one vote (:func:`fuse_velocities`): the largest group of
   mutually consistent reflectors wins (votes reduced for poor array coherence, the
   micro-Doppler of an articulated mover, imprecision, zero radial velocity); track
   history and the previous frame only break ties; its members are averaged with
   inverse-variance weights.

A frame without a usable reflector gets ``velocity_mps = nan`` and a ``status`` saying
why.

The Doppler baselines (``method="doppler"`` / ``"doppler-interp"``) take the strongest
range bin, a Doppler FFT over loops summed non-coherently over channels, and the
velocity of the peak Doppler bin (``doppler``, rectangular window, no interpolation: the
paper's baseline) or of the parabola-interpolated peak (``doppler-interp``, Hann
window). Both convert the radial velocity as if the reflector were on boresight
(``v = -v_r``), which is what the paper's baseline does; ``doppler_angle=True`` applies
the same TDM-compensated angle correction as the phase method.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mmphase import dsp
from mmphase.config import RadarConfig
from mmphase.errors import CaptureError, ConfigError
from mmphase.reflectors import ReflectorTracker

__all__ = [
    "METHODS",
    "DopplerEstimator",
    "Estimator",
    "FrameEstimate",
    "PhaseEstimator",
    "ReflectorEstimate",
    "estimate_capture",
    "estimate_frames",
    "fuse_velocities",
    "make_estimator",
]

METHODS = ("phase", "doppler", "doppler-interp")

# status strings
OK = "ok"
NO_REFLECTORS = "no-reflectors"
NO_CONSENSUS = "no-consensus"
BAD_FRAME = "bad-frame"


@dataclass
class ReflectorEstimate:
    """What one reflector said in one frame.

    Attributes
    ----------
    range_m : float
        Range of the (fractional) peak, m.
    range_bin : float
        Fractional range bin.
    angle_deg : float
        Azimuth, degrees (positive toward +x of the virtual array), NaN if not estimated.
    elevation_deg : float
        Elevation, degrees (0 when the array has no elevation).
    cos_boresight : float
        Cosine of the angle between the line of sight and the boresight.
    radial_velocity_mps : float
        Radial velocity, m/s (positive: receding).
    radial_velocity_std_mps : float
        Standard error of ``radial_velocity_mps``, m/s.
    velocity_mps : float
        Forward ego speed this reflector implies, ``-v_r / cos``, m/s.
    snr_db : float
        Peak of the range profile over its noise floor, dB.
    track_id : int
        Reflector track (-1 if none).
    consistent : bool
        The peak continued a track from earlier frames.
    used : bool
        The reflector entered the fused velocity.
    coherence : float
        Array coherence of the angle fit (1: one point scatterer; lower: several
        directions share the range bin), NaN when no angle was estimated.
    slow_time_incoherence : float
        Share of the reflector's signal energy beyond the noise that one point
        scatterer (one array vector times one slow-time series) does not explain
        (:func:`mmphase.dsp.rank_one_excess`): about 0 for a static point reflector,
        larger for a person (torso and limbs moving differently). NaN when unknown.
    """

    range_m: float
    range_bin: float
    angle_deg: float
    elevation_deg: float
    cos_boresight: float
    radial_velocity_mps: float
    radial_velocity_std_mps: float
    velocity_mps: float
    snr_db: float
    track_id: int = -1
    consistent: bool = False
    used: bool = False
    coherence: float = float("nan")
    slow_time_incoherence: float = float("nan")


@dataclass
class FrameEstimate:
    """The estimate of one frame.

    Attributes
    ----------
    frame : int
        Frame index (0-based).
    time_s : float
        Frame start, s from the first frame (``frame * frame_period_s``).
    velocity_mps : float
        Forward ego speed, m/s; NaN when there is no estimate.
    velocity_std_mps : float
        Standard error of ``velocity_mps``, m/s (NaN when none).
    n_reflectors : int
        Reflectors fused.
    status : str
        ``"ok"`` or the reason there is no estimate (``"no-reflectors"``,
        ``"no-consensus"``, ``"bad-frame"``).
    reflectors : list of ReflectorEstimate
        Per-reflector details.
    method : str
    """

    frame: int
    time_s: float
    velocity_mps: float
    velocity_std_mps: float
    n_reflectors: int
    status: str
    reflectors: list[ReflectorEstimate] = field(default_factory=list)
    method: str = "phase"

    def row(self) -> dict[str, Any]:
        """The CSV row: ``frame,time_s,velocity_mps,velocity_std_mps,n_reflectors,status``."""
        return {
            "frame": self.frame,
            "time_s": self.time_s,
            "velocity_mps": self.velocity_mps,
            "velocity_std_mps": self.velocity_std_mps,
            "n_reflectors": self.n_reflectors,
            "status": self.status,
        }


# ====================================================================== front end
class FrontEnd:
    """Range profile and per-bin slow-time samples of one frame, from a complex cube or
    straight from the raw int16 values (no full decode, no full FFT).

    Parameters
    ----------
    config : RadarConfig
    window_kind : str
        Range window.
    remove_dc : bool
        Remove each chirp's mean.
    profile_loops : int
        Loops (spread evenly over the frame) whose range FFT makes the profile.
    workers : int, optional
        Threads for the profile FFT.
    """

    def __init__(
        self,
        config: RadarConfig,
        *,
        window_kind: str = "hann",
        remove_dc: bool = True,
        profile_loops: int = 32,
        workers: int | None = None,
    ) -> None:
        self.config = config
        self.window_kind = window_kind
        self.remove_dc = remove_dc
        n_loop = config.loops_per_frame
        k = max(1, min(int(profile_loops), n_loop))
        # evenly spaced (a constant stride, centred in the frame): the profile loops are
        # also a uniformly sampled slow-time series for the range-Doppler detection map
        stride = max(n_loop // k, 1)
        first = (n_loop - 1 - stride * (k - 1)) // 2
        self.profile_idx = first + stride * np.arange(k)
        self.profile_stride = stride
        # range bins of the detection map (the estimator narrows it to its range gate)
        self.detection_bins = (0, config.n_range_bins)
        self._doppler_dft: np.ndarray | None = None
        self.workers = workers
        self._sub_config = config.replace(loops_per_frame=len(self.profile_idx))
        self._raw_map = _chirp_raw_map(config)
        self._slot_of_tx = np.asarray(config.tx_slots)
        self._window = dsp.window(config.num_samples, window_kind)
        # per-frame work buffers, reused: a fresh MB-sized array per frame costs its page
        # faults (more than the arithmetic on it)
        self._loops_buf = np.empty(self._sub_config.cube_shape, dtype=np.complex128)
        self._f32_buf: np.ndarray | None = None
        self._rd_work: dict = {}
        self._profile_take: np.ndarray | None = None
        if self._raw_map is not None:
            # coefficient of each raw value of an RX block: 1 (real part) or 1j (imaginary)
            self._raw_unit = np.where(self._raw_map[1], 1j, 1.0)[:, None].astype(np.complex64)
            self._profile_take = _profile_take_index(config, self._raw_map, self.profile_idx)

    # --------------------------------------------------------------- cube path
    def profile(self, cube: np.ndarray) -> np.ndarray:
        """Magnitude range profile, shape ``(range_bin,)``, from the profile loops."""
        return self._profile_of(cube[self.profile_idx])

    def _profile_of(self, loops: np.ndarray) -> np.ndarray:
        return dsp.range_profile(self._spectrum_of(loops))

    def _spectrum_of(self, loops: np.ndarray) -> np.ndarray:
        return dsp.range_fft(
            loops,
            window_kind=self.window_kind,
            remove_dc=self.remove_dc,
            workers=self.workers,
        )

    def detection_map(self, cube: np.ndarray) -> np.ndarray:
        """Range-Doppler power of the profile loops summed over channels, shape
        ``(doppler, range_bin)`` (see :func:`mmphase.dsp.range_doppler_power`)."""
        return self._detection_of(self._spectrum_of(cube[self.profile_idx]))

    def detection_map_raw(self, values: np.ndarray) -> np.ndarray:
        """As :meth:`detection_map`, from the raw int16 values of the frame."""
        return self._detection_of(self._spectrum_raw(values))

    def _spectrum_raw(self, values: np.ndarray) -> np.ndarray:
        """Range spectrum of the profile loops from the raw values, ``(loop, tx, rx,
        range_bin)`` complex128: :meth:`_spectrum_of` of the decoded loops
        (:func:`mmphase.dsp.range_fft`) before its rounding to complex64 (which
        :func:`mmphase.dsp.range_doppler_power` does on the bins it uses), computed in a
        reused buffer (the returned array is overwritten by the next call)."""
        if self.workers is not None:
            return self._spectrum_of(self._profile_loops_raw(values))
        x = self._profile_loops_raw(values, out=self._loops_buf)  # complex128, exact
        if self.remove_dc:
            x -= x.mean(axis=-1, keepdims=True)
        x *= self._window
        np.fft.fft(x, axis=-1, out=x)
        return x

    def _detection_of(self, spec: np.ndarray) -> np.ndarray:
        if self._doppler_dft is None:
            self._doppler_dft = dsp.doppler_dft_matrix(spec.shape[0])
        lo, hi = self.detection_bins
        out = np.zeros((self._doppler_dft.shape[0], spec.shape[-1]), dtype=np.float32)
        out[:, lo:hi] = dsp.range_doppler_power(
            spec[..., lo:hi], self._doppler_dft, work=self._rd_work
        )
        return out

    def _profile_loops_raw(self, values: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Decoded profile loops ``(loop, tx, rx, sample)`` (into ``out`` when given)."""
        from mmphase.capture import decode_frame

        if out is not None and self._profile_take is not None:
            # one gather of the raw values in decoded order (exact integers)
            flat = out.view(out.real.dtype).reshape(-1)
            np.copyto(flat, np.take(np.asarray(values).reshape(-1), self._profile_take))
            return out

        per_loop = self.config.frame_values // self.config.loops_per_frame
        sub = np.asarray(values).reshape(self.config.loops_per_frame, per_loop)[self.profile_idx]
        return decode_frame(sub.reshape(-1), self._sub_config, out=out)

    def bins(self, cube: np.ndarray, bins: np.ndarray) -> np.ndarray:
        """Complex value at fractional ``bins`` of every chirp: ``(loop, tx, rx, k)``."""
        m = dsp.dft_matrix(
            self.config.num_samples, bins, window_kind=self.window_kind, remove_dc=self.remove_dc
        )
        return dsp.dft_at_bins(cube, m)

    # --------------------------------------------------------------- raw path
    def profile_raw(self, values: np.ndarray) -> np.ndarray:
        """As :meth:`profile`, from the raw int16 values of the frame."""
        return self._profile_of(self._profile_loops_raw(values))

    def bins_raw(self, values: np.ndarray, bins: np.ndarray) -> np.ndarray:
        """As :meth:`bins`, from the raw int16 values (a real matrix product)."""
        cfg = self.config
        if self._raw_map is None:
            from mmphase.capture import decode_frame

            return self.bins(decode_frame(values, cfg), bins)
        sample_of, _, n_block = self._raw_map
        m = dsp.dft_matrix(
            cfg.num_samples, bins, window_kind=self.window_kind, remove_dc=self.remove_dc
        )
        # complex coefficient of each raw value of one RX block: 1 or 1j times the DFT row
        mc = m[sample_of] * self._raw_unit
        mr = np.concatenate((mc.real, mc.imag), axis=1).astype(np.float32)  # (block, 2k)
        raw = np.asarray(values).reshape(-1, n_block)
        out = self._raw_product(raw, mr)  # (loop*slot*rx, 2k)
        k = m.shape[1]
        z = np.empty((out.shape[0], k), dtype=np.complex64)
        z.real, z.imag = out[:, :k], out[:, k:]
        z = z.reshape(cfg.loops_per_frame, cfg.chirps_per_loop, cfg.n_rx, k)
        if tuple(self._slot_of_tx) != tuple(range(cfg.n_tx)):
            z = z[:, self._slot_of_tx]
        return z

    def _raw_product(self, raw: np.ndarray, mr: np.ndarray) -> np.ndarray:
        """``raw.astype(float32) @ mr``, converting into a reused buffer (a fresh
        frame-sized float32 array per frame costs its page faults).

        Parameters
        ----------
        raw : ndarray of int16, shape ``(n, block)``
        mr : ndarray of float32, shape ``(block, m)``

        Returns
        -------
        ndarray of float32, shape ``(n, m)``
        """
        if self._f32_buf is None or self._f32_buf.shape != raw.shape:
            self._f32_buf = np.empty(raw.shape, dtype=np.float32)
        np.copyto(self._f32_buf, raw, casting="unsafe")
        return self._f32_buf @ mr


def _profile_take_index(
    config: RadarConfig, raw_map: tuple[np.ndarray, np.ndarray, int], loops: np.ndarray
) -> np.ndarray:
    """Positions in a frame's raw values of the decoded profile loops.

    ``values[take]`` viewed as ``(loop, tx, rx, sample, re/im)`` is what
    :func:`mmphase.capture.decode_frame` gives for ``loops`` (TX in ``config.tx_indices``
    order), for the layouts :func:`_chirp_raw_map` describes.

    Returns
    -------
    ndarray of intp, shape ``(len(loops) * n_tx * n_rx * 2 * num_samples,)``
    """
    sample_of, imag_of, block = raw_map
    n_rx = config.n_rx
    per_loop = config.frame_values // config.loops_per_frame
    inv = np.empty(block, dtype=np.intp)  # decoded (sample, re/im) -> place in the block
    inv[2 * sample_of + imag_of.astype(np.intp)] = np.arange(block)
    slots = np.asarray(config.tx_slots, dtype=np.intp)
    in_loop = (
        slots[:, None, None] * (n_rx * block)
        + np.arange(n_rx)[None, :, None] * block
        + inv[None, None, :]
    ).reshape(-1)
    return (np.asarray(loops, dtype=np.intp)[:, None] * per_loop + in_loop[None, :]).reshape(-1)


def _chirp_raw_map(config: RadarConfig) -> tuple[np.ndarray, np.ndarray, int] | None:
    """How the raw int16 values of one RX block map to complex samples.

    Decodes one chirp whose raw values are their own positions (1, 2, 3, ...) with
    :func:`mmphase.capture.decode_frame`. When every RX occupies its own contiguous block
    of values with the same pattern (the 2-lane layouts), returns
    ``(sample_of, imag_of, block_len)``: raw value ``q`` of a block is the real
    (``imag_of[q]`` False) or imaginary part of sample ``sample_of[q]``. Returns None
    for other layouts (the estimator then decodes the cube).
    """
    from mmphase.capture import decode_frame

    one = config.replace(loops_per_frame=1, chirp_tx_masks=(1,))
    v = one.frame_values
    if v >= 32767:
        return None
    n_rx, n = config.n_rx, config.num_samples
    dec = decode_frame(np.arange(1, v + 1, dtype=np.int16), one).reshape(n_rx, n)
    re = np.rint(dec.real).astype(np.intp) - 1
    im = np.rint(dec.imag).astype(np.intp) - 1
    owner = np.concatenate((re.reshape(-1), im.reshape(-1)))
    if not np.array_equal(np.sort(owner), np.arange(v)):
        return None
    sample_of = np.empty(v, dtype=np.intp)
    imag_of = np.empty(v, dtype=bool)
    rx_of = np.empty(v, dtype=np.intp)
    rr, ss = np.meshgrid(np.arange(n_rx), np.arange(n), indexing="ij")
    for part, flag in ((re, False), (im, True)):
        sample_of[part.reshape(-1)] = ss.reshape(-1)
        rx_of[part.reshape(-1)] = rr.reshape(-1)
        imag_of[part.reshape(-1)] = flag
    block = v // n_rx
    if not np.array_equal(rx_of, np.arange(v) // block):
        return None
    s0, i0 = sample_of[:block], imag_of[:block]
    for r in range(1, n_rx):
        if not (
            np.array_equal(sample_of[r * block : (r + 1) * block], s0)
            and np.array_equal(imag_of[r * block : (r + 1) * block], i0)
        ):
            return None
    return s0, i0, block


# ====================================================================== fusion
def _median(x: np.ndarray) -> float:
    """``np.median`` of a small 1-D float array (the same value, without its overhead)."""
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    n = x.size
    if n == 0 or n > 64:
        return float(np.median(x))
    srt = np.sort(x)  # NaN sorts last
    if np.isnan(srt[-1]):
        return float("nan")
    m = n // 2
    return float(srt[m]) if n % 2 else float((srt[m - 1] + srt[m]) / 2)


def fuse_velocities(
    v: np.ndarray,
    sigma: np.ndarray,
    *,
    prior_weight: np.ndarray | None = None,
    quality: np.ndarray | None = None,
    share: np.ndarray | None = None,
    stationary: np.ndarray | None = None,
    previous: float | None = None,
    previous_gate_mps: float = 0.1,
    previous_bonus: float = 0.2,
    prior_bonus: float = 0.4,
    abs_tol_mps: float = 0.003,
    rel_tol: float = 0.01,
    k_sigma: float = 4.0,
    precision_mps: float = 0.05,
) -> tuple[float, float, np.ndarray]:
    """Robust consensus of per-reflector forward velocities.

    Every reflector proposes its velocity; the proposal whose neighbourhood
    (``|v_j - v_i| <= tol``) carries the most votes wins. A reflector's vote is
    ``0.85 + 0.15 * quality`` (``quality``: how much it looks like one static point
    scatterer, 0..1), halved when it is ``stationary`` (zero radial velocity: a return
    that may ride on the platform; when every reflector is stationary they are all
    halved alike, so a platform at rest still gets its zero). History only breaks ties:
    the mean ``prior_weight`` (a track's past agreement with the consensus) of the
    neighbourhood adds up to ``prior_bonus`` and a proposal near the previous frame's
    velocity gets ``previous_bonus``; together they are less than 0.7 vote, so two
    agreeing precise moving reflectors always outvote a single one, whatever its past,
    while history decides between one reflector and another. Near-ties
    go to the smaller scatter. The winner's neighbours are then averaged with
    inverse-variance weights, re-centred and averaged again.

    Parameters
    ----------
    v, sigma : ndarray, shape ``(k,)``
        Velocities and their standard errors, m/s.
    prior_weight : ndarray, shape ``(k,)``, optional
        Trust in each reflector from its history (0..1), e.g. a track's past agreement;
        default 1. Breaks ties only.
    quality : ndarray, shape ``(k,)``, optional
        Trust in each reflector from this frame's data (0..1, e.g. array and slow-time
        coherence); default 1.
    share : ndarray, shape ``(k,)``, optional
        Number of peaks that belong to the same object as each reflector (adjacent
        bins, same radial velocity and direction): they share one vote.
    stationary : ndarray of bool, shape ``(k,)``, optional
        Reflectors whose radial velocity is indistinguishable from zero.
    previous : float, optional
        Fused velocity of the previous frame, m/s.
    previous_gate_mps, previous_bonus : float
        Proposals within the gate of ``previous`` get the bonus (in votes).
    prior_bonus : float
        Votes added for a neighbourhood of fully trusted tracks.
    abs_tol_mps, rel_tol, k_sigma : float
        Reflector ``j`` supports the proposal of ``i`` when ``|v_j - v_i| <=
        max(k_sigma * sqrt(s_j^2 + min(s_i, s_j)^2), abs_tol + rel_tol |v|)``.
    precision_mps : float
        A reflector's vote is divided by ``1 + (sigma / precision_mps)^2``.

    Returns
    -------
    velocity : float
        Fused velocity (NaN when ``v`` is empty).
    std : float
        Standard error: the larger of the inverse-variance error and the scatter of the
        inliers divided by ``sqrt(n)``.
    inlier : ndarray of bool, shape ``(k,)``

    Examples
    --------
    >>> v, s, inl = fuse_velocities([0.30, 0.301, 0.299, 1.4, 0.0], [1e-3] * 5)
    >>> round(v, 4), inl.tolist()
    (0.3, [True, True, True, False, False])
    """
    v = np.asarray(v, dtype=np.float64)
    s = np.maximum(np.asarray(sigma, dtype=np.float64), 1e-6)
    k = v.size
    if k == 0:
        return float("nan"), float("nan"), np.zeros(0, dtype=bool)
    prior = np.ones(k) if prior_weight is None else np.asarray(prior_weight, dtype=np.float64)
    prior = np.clip(np.nan_to_num(prior, nan=0.5), 0.0, 1.0)
    qual = np.ones(k) if quality is None else np.asarray(quality, dtype=np.float64)
    qual = np.clip(np.nan_to_num(qual, nan=1.0), 0.0, 1.0)
    # a fair reflector (quality >= 0.5) keeps most of its vote; a poor one (noise, a bin
    # of many scatterers) loses it
    q = (0.85 + 0.15 * qual) * np.minimum(1.0, 2.0 * qual)
    if share is not None:
        q = q / np.maximum(np.asarray(share, dtype=np.float64), 1.0)
    if stationary is not None:
        q = np.where(np.asarray(stationary, dtype=bool), 0.5 * q, q)

    def tolerance(center: float, si: np.ndarray, sj: np.ndarray) -> np.ndarray:
        return np.maximum(k_sigma * np.sqrt(si**2 + sj**2), abs_tol_mps + rel_tol * abs(center))

    # reflector j supports the proposal of reflector i within its own error (combined
    # with the smaller of the two): an imprecise proposal cannot gather reflectors that
    # disagree with each other
    tol = tolerance(_median(v), s[None, :], np.minimum(s[:, None], s[None, :]))
    close = np.abs(v[:, None] - v[None, :]) <= tol
    # an imprecise reflector carries little information: its vote shrinks
    q = q / (1.0 + (s / precision_mps) ** 2)
    support = close.astype(float) @ q
    support = support + prior_bonus * (close.astype(float) @ prior) / close.sum(axis=1)
    if previous is not None and np.isfinite(previous):
        support = support + previous_bonus * (np.abs(v - previous) <= previous_gate_mps)
    # near-ties: the neighbourhood with the smaller scatter wins
    spread = (close * s[None, :]).sum(axis=1) / np.maximum(close.sum(axis=1), 1)
    best = int(np.argmax(support - 1e-3 * spread / spread.max()))
    inlier = close[best].copy()
    center = float(v[best])
    for _ in range(3):
        w = q * inlier / s**2
        if w.sum() <= 0:
            break
        center = float((w * v).sum() / w.sum())
        inlier = np.abs(v - center) <= tolerance(center, s, _median(s[inlier]))
        if not inlier.any():
            inlier[best] = True
    w = inlier / s**2
    internal = 1.0 / math.sqrt(w.sum())
    n = int(inlier.sum())
    center = float((w * v).sum() / w.sum())
    if n > 1:
        wn = w / w.sum()
        scatter = math.sqrt(float((wn * (v - center) ** 2).sum()) * n / (n - 1) / n)
    else:
        scatter = 0.0
    return center, max(internal, scatter), inlier


# ====================================================================== estimators
class Estimator:
    """Base class: ``process(cube, frame_index)`` -> :class:`FrameEstimate`.

    Parameters
    ----------
    config : RadarConfig
    min_range_m : float
        Near range blanked (leakage, the platform itself), m.
    max_range_m : float, optional
        Far limit, m (default: 95 % of the IF bandwidth's range).
    window : str
        Range window.
    profile_loops : int
        Loops used for the range profile.
    min_snr_db : float
        Peaks below this SNR over the profile's noise floor are ignored, dB.
    workers : int, optional
        FFT threads.
    """

    method = "base"

    def __init__(
        self,
        config: RadarConfig,
        *,
        min_range_m: float = 0.5,
        max_range_m: float | None = None,
        window: str = "hann",
        profile_loops: int = 32,
        min_snr_db: float = 2.5,
        workers: int | None = None,
    ) -> None:
        if not config.is_complex:
            raise ConfigError(
                f"{config.source}: real-only ADC output: the phase and Doppler methods need "
                "complex (I/Q) samples (adcCfg ... 1)"
            )
        if config.loops_per_frame < 3:
            raise ConfigError(
                f"{config.source}: {config.loops_per_frame} loops per frame; velocity "
                "estimation needs at least 3"
            )
        self.config = config
        self.front = FrontEnd(
            config, window_kind=window, profile_loops=profile_loops, workers=workers
        )
        self.bin_m = config.range_resolution_m
        self.min_bin = max(1, math.ceil(min_range_m / self.bin_m))
        top = config.max_range_m * 0.95 if max_range_m is None else max_range_m
        self.max_bin = min(config.n_range_bins - 1, int(top / self.bin_m))
        if self.max_bin <= self.min_bin:
            raise ConfigError(
                f"range gate {min_range_m} m .. {top:.2f} m holds no range bin "
                f"(bin {self.bin_m:.4f} m)"
            )
        self.min_snr_db = float(min_snr_db)
        # the detection map is computed over the range gate and one bin either side
        self.front.detection_bins = (self.min_bin - 1, min(self.max_bin + 2, config.n_range_bins))
        self.lam = config.wavelength_m
        self.tr = config.chirp_repeat_s
        self.positions = config.virtual_positions.reshape(-1, 2)
        self._angle_cache: dict[bool, dsp.AngleEstimator] = {}
        # time of each (loop, channel) sample in units of Tr
        frac = np.asarray(config.tx_slots, dtype=np.float64) / config.chirps_per_loop
        chan_t = np.repeat(frac, config.n_rx)
        self.times = np.arange(config.loops_per_frame)[:, None] + chan_t[None, :]

    # ---------------------------------------------------------------- API
    def process(self, cube: np.ndarray, frame_index: int) -> FrameEstimate:
        """Estimate one frame from its complex cube ``(loop, tx, rx, sample)``."""
        cube = np.asarray(cube)
        if cube.shape != self.config.cube_shape:
            raise CaptureError(
                f"frame {frame_index}: cube shape {cube.shape} does not match the config's "
                f"{self.config.cube_shape} (loop, tx, rx, sample)"
            )
        profile = self._front_profile(cube)
        return self._estimate(profile, lambda b: self.front.bins(cube, b), frame_index)

    def process_raw(self, values: np.ndarray, frame_index: int) -> FrameEstimate:
        """Estimate one frame from its raw int16 values (``config.frame_values``)."""
        v = np.asarray(values).reshape(-1)
        if v.size != self.config.frame_values:
            raise CaptureError(
                f"frame {frame_index}: {v.size} int16 values, a frame of "
                f"{self.config.source} has {self.config.frame_values}"
            )
        profile = self._front_profile_raw(v)
        return self._estimate(profile, lambda b: self.front.bins_raw(v, b), frame_index)

    def _front_profile(self, cube: np.ndarray) -> np.ndarray:
        """What :meth:`_estimate` detects on: the magnitude range profile here."""
        return self.front.profile(cube)

    def _front_profile_raw(self, values: np.ndarray) -> np.ndarray:
        return self.front.profile_raw(values)

    def reset(self) -> None:
        """Forget the state carried across frames."""

    # ---------------------------------------------------------------- helpers
    def _angle(self, a: np.ndarray, elevation: bool = True) -> tuple[float, float, float]:
        """(azimuth deg, elevation deg, cos off boresight) of a channel vector; the fit's
        coherence is left in ``self._coherence``."""
        est = self._angle_estimator(elevation)
        u, w, cos_b = est.estimate(a)
        self._coherence = est.last_coherence
        cos_el = max(math.sqrt(max(1 - w * w, 0.0)), 1e-9)
        az = math.degrees(math.asin(max(-1.0, min(1.0, u / cos_el))))
        el = math.degrees(math.asin(max(-1.0, min(1.0, w))))
        return az, el, cos_b

    def _angles(
        self, avec: np.ndarray, elevation: bool = True
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Azimuth, elevation (deg), cos off boresight and coherence of the columns of
        ``avec`` (``(channel, k)`` array vectors)."""
        est = self._angle_estimator(elevation)
        u, w, cos_b, coh = est.estimate_many(avec)
        cos_el = np.maximum(np.sqrt(np.maximum(1 - w * w, 0.0)), 1e-9)
        az = np.degrees(np.arcsin(np.clip(u / cos_el, -1.0, 1.0)))
        el = np.degrees(np.arcsin(np.clip(w, -1.0, 1.0)))
        return az, el, cos_b, coh

    def _angle_estimator(self, elevation: bool) -> dsp.AngleEstimator:
        est = self._angle_cache.get(elevation)
        if est is None:
            est = self._angle_cache[elevation] = dsp.AngleEstimator(
                self.positions, elevation=elevation
            )
        return est

    def _time(self, frame_index: int) -> float:
        return frame_index * self.config.frame_period_s

    def _empty(self, frame_index: int, status: str, refl=None) -> FrameEstimate:
        return FrameEstimate(
            frame_index,
            self._time(frame_index),
            float("nan"),
            float("nan"),
            0,
            status,
            refl or [],
            self.method,
        )

    def _snr_db(self, profile: np.ndarray, bins: np.ndarray) -> tuple[np.ndarray, float]:
        floor = dsp.noise_floor(profile, self.min_bin, self.max_bin + 1)
        floor = max(floor, 1e-12)
        return 20 * np.log10(np.maximum(profile[bins], 1e-30) / floor), floor

    def _estimate(self, profile, get_bins, frame_index) -> FrameEstimate:  # pragma: no cover
        raise NotImplementedError


class PhaseEstimator(Estimator):
    """The phase method (see the module docstring).

    Parameters
    ----------
    config : RadarConfig
    peaks : int
        Candidate reflectors per frame (strongest local maxima).
    detector : {"peaks", "cfar"}
        Candidates from local maxima, or CA-CFAR detections (strongest ``peaks`` of them).
    gate_bins : float
        Static-reflector consistency gate, range bins.
    max_angle_deg : float
        Reflectors further off boresight than this are not used.
    angle : bool
        Convert radial to forward speed with the angle of arrival (False: boresight).
    elevation : bool
        Estimate elevation too when the array has elevated channels.
    min_separation_bins : int
        Peaks at least this far apart.
    fusion : dict, optional
        Keyword arguments of :func:`fuse_velocities`.
    keep_phase : bool
        Keep the unwrapped slow-time phase of each reflector (``reflector_phases``) for
        plotting.
    keep_tracks : bool
        Also evaluate trusted static tracks that are not among this frame's ``peaks``
        strongest maxima (a walker's or a ghost's peaks cannot crowd them out).
    incoherence : bool
        Compute each reflector's ``slow_time_incoherence`` (a diagnostic, not used in
        the fusion; NaN otherwise).
    **kwargs
        Options of :class:`Estimator`.
    """

    method = "phase"

    def __init__(
        self,
        config: RadarConfig,
        *,
        peaks: int = 5,
        detector: str = "peaks",
        gate_bins: float = 3.0,
        max_angle_deg: float = 60.0,
        angle: bool = True,
        elevation: bool = True,
        min_separation_bins: int = 2,
        fusion: dict[str, Any] | None = None,
        keep_phase: bool = False,
        keep_tracks: bool = True,
        incoherence: bool = False,
        **kwargs: Any,
    ) -> None:
        super().__init__(config, **kwargs)
        if detector not in ("peaks", "cfar"):
            raise ConfigError(f"unknown detector {detector!r}: use peaks or cfar")
        self.n_peaks = int(peaks)
        self.detector = detector
        self.use_angle = angle
        self.elevation = elevation
        self.min_cos = math.cos(math.radians(max_angle_deg))
        self.min_separation = int(min_separation_bins)
        self.fusion = dict(fusion or {})
        self.keep_phase = keep_phase
        self.stationary_mps = 1e-3
        self.keep_tracks = keep_tracks
        self.incoherence = incoherence
        self.incoherence_scale = 0.2
        self.articulation_m = 0.6
        self.articulation_mps = 0.1
        self.reflector_phases: list[np.ndarray] = []
        self.tracker = ReflectorTracker(self.bin_m, gate_bins=gate_bins)
        self.previous: float | None = None
        self._previous_frame = -1

    def reset(self) -> None:
        self.tracker.reset()
        self.previous = None
        self._previous_frame = -1

    def _front_profile(self, cube: np.ndarray) -> np.ndarray:
        return self.front.detection_map(cube)

    def _front_profile_raw(self, values: np.ndarray) -> np.ndarray:
        return self.front.detection_map_raw(values)

    def _candidates(
        self, rd_map: np.ndarray, power: np.ndarray, floor: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Range bins and Doppler bins of the candidates, strongest first."""
        thr = floor * 10 ** (self.min_snr_db / 10)
        if self.detector == "cfar":
            det = dsp.ca_cfar(power)
            det[: self.min_bin] = False
            det[self.max_bin + 1 :] = False
            masked = np.where(det, power, 0.0)
            bins = dsp.local_maxima(
                masked,
                self.n_peaks,
                lo=self.min_bin,
                hi=self.max_bin + 1,
                min_separation=self.min_separation,
                threshold=thr,
            )
            return bins, rd_map.argmax(axis=0)[bins]
        return dsp.range_doppler_maxima(
            rd_map,
            self.n_peaks,
            lo=self.min_bin,
            hi=self.max_bin + 1,
            min_separation=self.min_separation,
            threshold=thr,
        )

    def _initial_steps(self, zk: np.ndarray, dop: np.ndarray, n_dop: int) -> np.ndarray:
        """First estimate of each candidate's phase step per ``Tr``: among the aliases of
        its Doppler bin in the detection map (the profile loops are ``stride`` loops
        apart) and the pulse-pair estimate, the one with the most coherent power over
        the whole frame (the pulse-pair alone follows whatever dominates the bin)."""
        pulse_pair = dsp.coherent_phase_step(zk)
        stride = self.front.profile_stride
        d = np.where(dop >= n_dop / 2, dop - n_dop, dop).astype(np.float64)
        base = 2 * np.pi * d / n_dop
        m = np.arange(stride)[:, None]
        aliases = (base[None, :] + 2 * np.pi * (m - stride // 2)) / stride
        aliases = np.angle(np.exp(1j * aliases))
        cands = np.concatenate((aliases, pulse_pair[None, :]), axis=0)
        return dsp.doppler_step_candidates(zk, self.times, cands)

    def _keep_tracked(
        self,
        power: np.ndarray,
        floor: float,
        peaks: np.ndarray,
        time_s: float,
        previous: float | None,
    ) -> np.ndarray:
        """Add the peaks of trusted static tracks that the ``peaks`` strongest missed.

        A track seen in at least two frames that mostly agreed with the consensus is
        looked for within the gate around its predicted range; its local maximum there
        (above the SNR threshold) joins the candidates, so a walker's or a ghost's peaks
        cannot crowd the static reflectors out of the strongest few.
        """
        if not self.keep_tracks:
            return peaks
        thr = floor * 10 ** (self.min_snr_db / 10)
        pred = self.tracker.predict(time_s, previous)
        extra: list[int] = []
        taken = [int(b) for b in peaks]
        gate = max(round(self.tracker.gate_bins), 1)
        for tid, rng in pred.items():
            tr = self.tracker.tracks[tid]
            if tr.hits < 2 or tr.agreement < 0.6:
                continue
            c = round(rng / self.bin_m)
            if any(abs(c - b) <= gate for b in taken):
                continue
            lo, hi = max(c - gate, self.min_bin), min(c + gate, self.max_bin) + 1
            if hi - lo < 3:
                continue
            found = dsp.local_maxima(power, 1, lo=lo, hi=hi, threshold=thr)
            if found.size and all(abs(int(found[0]) - b) >= self.min_separation for b in taken):
                taken.append(int(found[0]))
                extra.append(int(found[0]))
            if len(extra) >= self.n_peaks:
                break
        if not extra:
            return peaks
        return np.concatenate((peaks, np.asarray(extra, dtype=peaks.dtype)))

    def _noise_variance(self, rd_map: np.ndarray) -> float:
        """Noise variance of one complex range-bin value of one chirp and channel, from
        the median cell of the range-Doppler map (a Gamma(channels) variable times
        ``loops x variance``)."""
        n_chan = self.config.n_tx * self.config.n_rx
        cells = rd_map[:, self.min_bin : self.max_bin + 1]
        med = float(np.median(cells)) if cells.size else float("nan")
        # median of Gamma(c, 1) ~ c - 1/3 (within 1 % for c >= 2)
        return med / (len(self.front.profile_idx) * max(n_chan - 1.0 / 3.0, 0.5))

    def _estimate(self, profile, get_bins, frame_index) -> FrameEstimate:
        time_s = self._time(frame_index)
        rd_map = profile  # (doppler, range_bin) power summed over channels
        if not np.all(np.isfinite(rd_map)):
            return self._empty(frame_index, BAD_FRAME)
        power = rd_map.max(axis=0).astype(np.float64)  # peak over Doppler of each range bin
        floor = max(dsp.noise_floor(power, self.min_bin, self.max_bin + 1), 1e-30)
        peaks, peak_dop = self._candidates(rd_map, power, floor)
        prev = self.previous if frame_index - self._previous_frame <= 5 else None
        n_detected = peaks.size
        peaks = self._keep_tracked(power, floor, peaks, time_s, prev)
        if peaks.size == 0:
            self.tracker.update(
                self.tracker.associate(np.zeros(0), time_s),
                np.zeros(0),
                time_s,
                np.zeros(0),
                np.zeros(0),
                None,
            )
            return self._empty(frame_index, NO_REFLECTORS)
        dop = rd_map.argmax(axis=0)[peaks]
        dop[:n_detected] = peak_dop
        fbins = np.array(
            [dsp.refine_peak(rd_map[d], int(b)) for b, d in zip(peaks, dop, strict=True)]
        )
        snr = 10 * np.log10(np.maximum(rd_map[dop, peaks], 1e-30) / floor)
        z = get_bins(fbins)  # (loop, tx, rx, k)
        n_loop = z.shape[0]
        zk = z.reshape(n_loop, -1, z.shape[-1])
        scale = self.lam / (4 * math.pi * self.tr)
        refl: list[ReflectorEstimate] = []
        self.reflector_phases = []
        ranges = fbins * self.bin_m
        step0 = self._initial_steps(zk, dop, rd_map.shape[0])
        steps, steps_std, avec, phases = dsp.fit_phase_slope(
            zk, self.times, step0, with_phase=self.keep_phase
        )
        if self.incoherence:
            incoh = dsp.rank_one_excess(zk, self.times, steps, avec, self._noise_variance(rd_map))
        else:
            incoh = np.full(fbins.size, np.nan)
        if self.keep_phase:
            self.reflector_phases = [phases[:, i] for i in range(fbins.size)]
        k = fbins.size
        vr_all = np.asarray(steps, dtype=np.float64) * scale
        vr_sig = np.asarray(steps_std, dtype=np.float64) * scale
        if self.use_angle:
            az_a, el_a, cos_a, coh_a = self._angles(avec, self.elevation)
            az_a, el_a = np.asarray(az_a, dtype=np.float64), np.asarray(el_a, dtype=np.float64)
            cosb = np.asarray(cos_a, dtype=np.float64)
            coh_a = np.asarray(coh_a, dtype=np.float64)
        else:
            az_a, el_a = np.zeros(k), np.zeros(k)
            cosb, coh_a = np.ones(k), np.full(k, np.nan)
        with np.errstate(divide="ignore", invalid="ignore"):
            v = np.where(cosb > 1e-6, -vr_all / np.where(cosb > 1e-6, cosb, 1.0), np.nan)
        for i in range(k):
            refl.append(
                ReflectorEstimate(
                    range_m=float(ranges[i]),
                    range_bin=float(fbins[i]),
                    angle_deg=float(az_a[i]),
                    elevation_deg=float(el_a[i]),
                    cos_boresight=float(cosb[i]),
                    radial_velocity_mps=float(vr_all[i]),
                    radial_velocity_std_mps=float(vr_sig[i]),
                    velocity_mps=float(v[i]),
                    snr_db=float(snr[i]),
                    coherence=float(coh_a[i]),
                    slow_time_incoherence=float(incoh[i]),
                )
            )
        assoc = self.tracker.associate(ranges, time_s, prev, vr_all)
        # a range bin shared by scatterers in several directions (low array coherence)
        # has a biased angle: its forward speed gets an uncertainty that grows with the
        # incoherence, and less say in the consensus
        coh = np.clip(np.where(np.isfinite(coh_a), coh_a, 1.0), 0.0, 1.0)
        sig = vr_sig / np.maximum(cosb, 1e-6)
        sig = np.hypot(sig, self.incoherence_scale * np.abs(v) * (1.0 - coh))
        for r, tid, c in zip(refl, assoc.track_ids, assoc.consistent, strict=True):
            r.track_id, r.consistent = int(tid), bool(c)
        eligible = np.isfinite(v) & np.isfinite(sig) & (cosb >= self.min_cos)
        # one vote per object: peaks of the same object (adjacent bins, same radial
        # velocity and direction: a walker's torso over two bins, a wall) share a vote
        az_all = np.nan_to_num(az_a, nan=0.0)
        d_vr = vr_all[None, :] - vr_all[:, None]  # [i, j]: v_r of j minus v_r of i
        tol_vr = np.maximum(
            4 * np.hypot(vr_sig[:, None], vr_sig[None, :]), 0.003 + 0.01 * np.abs(vr_all)[:, None]
        )
        near_az = ~(np.abs(az_all[:, None] - az_all[None, :]) > 5.0)
        same = (
            (np.abs(fbins[:, None] - fbins[None, :]) <= self.min_separation + 0.5)
            & (np.abs(d_vr) <= tol_vr)
            & near_az
            & eligible[None, :]
        )
        share = np.maximum(same.sum(axis=1), 1)
        # the rank-one excess (``slow_time_incoherence``) is reported but not weighted:
        # in the walker scenes it stayed near 0 for the torso and, for weak static
        # reflectors, it depends on the noise estimate more than on the scatterer
        # micro-Doppler: a person's torso and limbs are returns within half a metre of
        # each other in the same direction moving differently; two static points that
        # close in range and direction move alike. Such a return is part of (or right
        # beside) a moving object: its velocity is suspect
        beside = (
            (np.abs(ranges[:, None] - ranges[None, :]) <= self.articulation_m)
            & ~(np.abs(az_all[:, None] - az_all[None, :]) > 15.0)
            & np.isfinite(d_vr)
        )
        dv_min = np.maximum(tol_vr, self.articulation_mps)
        articulated = (beside & (np.abs(d_vr) > dv_min)).any(axis=1)
        quality = coh**2 * np.where(articulated, 0.25, 1.0)
        status = OK
        velocity = std = float("nan")
        n_used = 0
        inlier_all = None
        if eligible.any():
            idx = np.flatnonzero(eligible)
            still = np.abs(vr_all[idx]) <= np.maximum(4 * vr_sig[idx], self.stationary_mps)
            velocity, std, inl = fuse_velocities(
                v[idx],
                sig[idx],
                prior_weight=assoc.agreement[idx],
                quality=quality[idx],
                share=share[idx],
                stationary=still,
                previous=prev,
                **self.fusion,
            )
            n_used = int(inl.sum())
            for j in idx[inl]:
                refl[j].used = True
            # every reflector that agrees with the consensus earns its track trust; the
            # others lose some
            tol = np.maximum(4 * sig, 0.003 + 0.01 * abs(velocity))
            inlier_all = eligible & (np.abs(v - velocity) <= tol)
            inlier_all[idx[inl]] = True
            if n_used < 2:
                # a consensus of one reflector says nothing about who is static: the
                # tracks' trust stays as it was (a mover cannot lock itself in)
                inlier_all = None
            # the next frame's tie-break bonus only for a consensus of two or more
            self.previous = velocity if n_used >= 2 else None
            self._previous_frame = frame_index
        else:
            status = NO_REFLECTORS
        self.tracker.update(
            assoc, ranges, time_s, vr_all, cosb, None if inlier_all is None else inlier_all
        )
        return FrameEstimate(frame_index, time_s, velocity, std, n_used, status, refl, self.method)


class DopplerEstimator(Estimator):
    """Doppler-FFT baseline at the strongest range bin.

    Parameters
    ----------
    config : RadarConfig
    interpolate : bool
        Sub-bin parabolic interpolation of the Doppler peak (Hann window); False is the
        paper's baseline (rectangular window, peak bin).
    doppler_angle : bool
        Convert with the angle of arrival like the phase method; default False (the
        paper's boresight conversion ``v = -v_r``).
    **kwargs
        Options of :class:`Estimator`.
    """

    def __init__(
        self,
        config: RadarConfig,
        *,
        interpolate: bool = False,
        doppler_angle: bool = False,
        **kwargs: Any,
    ) -> None:
        kwargs = {k: kw for k, kw in kwargs.items() if k in _BASE_OPTIONS}
        super().__init__(config, **kwargs)
        self.interpolate = interpolate
        self.doppler_angle = doppler_angle
        self.method = "doppler-interp" if interpolate else "doppler"

    def _estimate(self, profile, get_bins, frame_index) -> FrameEstimate:
        if not np.all(np.isfinite(profile)):
            return self._empty(frame_index, BAD_FRAME)
        lo, hi = self.min_bin, self.max_bin + 1
        b = lo + int(np.argmax(profile[lo:hi]))
        snr, _ = self._snr_db(profile, np.array([b]))
        rng = b * self.bin_m
        if snr[0] < self.min_snr_db:
            return self._empty(frame_index, NO_REFLECTORS)
        z = get_bins(np.array([float(b)]))[..., 0]
        zc = z.reshape(z.shape[0], -1)
        spec = dsp.doppler_spectrum(zc, window_kind="hann" if self.interpolate else "rect")
        k = dsp.doppler_peak(spec, interpolate=self.interpolate)
        vr = k * self.lam / (2 * zc.shape[0] * self.tr)
        cos_b, az, el = 1.0, 0.0, 0.0
        if self.doppler_angle:
            step = 4 * math.pi * vr * self.tr / self.lam
            a = (zc * np.exp(-1j * step * self.times)).mean(axis=0)
            az, el, cos_b = self._angle(a)
        fwd = -vr / max(cos_b, 1e-6)
        res = self.lam / (2 * zc.shape[0] * self.tr)
        refl = ReflectorEstimate(
            rng,
            float(b),
            az,
            el,
            cos_b,
            float(vr),
            res / math.sqrt(12),
            float(fwd),
            float(snr[0]),
            used=True,
        )
        return FrameEstimate(
            frame_index,
            self._time(frame_index),
            float(fwd),
            res / math.sqrt(12) / cos_b,
            1,
            OK,
            [refl],
            self.method,
        )


_BASE_OPTIONS = {"min_range_m", "max_range_m", "window", "profile_loops", "min_snr_db", "workers"}


def make_estimator(config: RadarConfig, method: str = "phase", **options: Any) -> Estimator:
    """A per-frame estimator carrying state across frames.

    Parameters
    ----------
    config : RadarConfig
    method : {"phase", "doppler", "doppler-interp"}
    **options
        Options of :class:`PhaseEstimator` / :class:`DopplerEstimator` (those that do not
        apply to the chosen method are ignored by the Doppler baselines).

    Returns
    -------
    Estimator
        ``.process(cube, frame_index)`` and ``.process_raw(values, frame_index)`` return a
        :class:`FrameEstimate`.

    Examples
    --------
    >>> from mmphase.config import example_config
    >>> est = make_estimator(example_config(loops_per_frame=64), "phase", peaks=3)
    >>> est.method
    'phase'
    """
    if method == "phase":
        return PhaseEstimator(config, **options)
    if method in ("doppler", "doppler-interp"):
        return DopplerEstimator(config, interpolate=method == "doppler-interp", **options)
    raise ConfigError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")


def estimate_frames(
    frames: Iterable[np.ndarray],
    config: RadarConfig,
    method: str = "phase",
    *,
    start: int = 0,
    **options: Any,
) -> Iterator[FrameEstimate]:
    """Estimate a sequence of complex cubes (frame indices from ``start``)."""
    est = make_estimator(config, method, **options)
    for i, cube in enumerate(frames, start):
        yield est.process(cube, i)


def estimate_capture(
    capture: Any,
    config: RadarConfig | None = None,
    method: str = "phase",
    *,
    progress: bool = False,
    start: int = 0,
    stop: int | None = None,
    estimator: Estimator | None = None,
    **options: Any,
) -> Iterator[FrameEstimate]:
    """Estimate every frame of a capture, streaming (memory independent of its length).

    Parameters
    ----------
    capture : Capture
        From :func:`mmphase.capture.open_capture` (``raw_frame(i)`` is used when present,
        else ``frame(i)``).
    config : RadarConfig, optional
        Default ``capture.config``.
    method : str
        ``phase``, ``doppler`` or ``doppler-interp``.
    progress : bool
        Progress bar on stderr (quiet when not a terminal).
    start, stop : int
        Frame range.
    estimator : Estimator, optional
        Use this estimator instead of making one.
    **options
        Options of :func:`make_estimator`.

    Yields
    ------
    FrameEstimate
    """
    config = config if config is not None else capture.config
    est = estimator if estimator is not None else make_estimator(config, method, **options)
    n = len(capture)
    stop = n if stop is None else min(stop, n)
    indices = range(max(start, 0), stop)
    if progress:
        from tqdm import tqdm

        indices = tqdm(
            indices, file=sys.stderr, disable=None, unit="frame", desc=f"estimate ({est.method})"
        )
    raw = hasattr(capture, "raw_frame")
    for i in indices:
        if raw:
            yield est.process_raw(capture.raw_frame(i), i)
        else:
            yield est.process(capture.frame(i), i)
