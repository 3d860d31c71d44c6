"""Front end of the estimators: range profile, range-Doppler detection map and per-bin
slow-time samples of a frame, from a complex cube or straight from the raw int16 values."""

from __future__ import annotations

import numpy as np

from mmphase.radar.config import RadarConfig
from mmphase.velocity import dsp, kernels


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
        signs = config.channel_signs
        self._signs = None if signs is None else signs.astype(np.complex64)
        self._window = dsp.window(config.num_samples, window_kind)
        self._window64 = self._window.astype(np.float64)  # dft_matrix's
        # per-frame work buffers, reused: a fresh MB-sized array per frame costs its page
        # faults (more than the arithmetic on it)
        self._loops_buf = np.empty(self._sub_config.cube_shape, dtype=np.complex128)
        self._f32_buf: np.ndarray | None = None
        self._rd_work: dict = {}
        self._profile_take: np.ndarray | None = None
        if self._raw_map is not None:
            # coefficient of each raw value of an RX block: 1 (real part) or 1j (imaginary)
            self._raw_unit = np.where(self._raw_map[1], 1j, 1.0)[:, None].astype(np.complex64)
            # positions of the decoded values in one loop's raw values (every loop alike)
            self._profile_take = _profile_take_index(config, self._raw_map, np.zeros(1, int))
            self._take_buf = np.empty((len(self.profile_idx), self._profile_take.size), np.int16)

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
        ``(doppler, range_bin)`` (see :func:`mmphase.velocity.dsp.range_doppler_power`)."""
        return self._detection_of(self._spectrum_of(cube[self.profile_idx]))

    def detection_map_raw(self, values: np.ndarray) -> np.ndarray:
        """As :meth:`detection_map`, from the raw int16 values of the frame."""
        return self._detection_of(self._spectrum_raw(values))

    def _spectrum_raw(self, values: np.ndarray) -> np.ndarray:
        """Range spectrum of the profile loops from the raw values, ``(loop, tx, rx,
        range_bin)`` complex128: :meth:`_spectrum_of` of the decoded loops
        (:func:`mmphase.velocity.dsp.range_fft`) before its rounding to complex64 (which
        :func:`mmphase.velocity.dsp.range_doppler_power` does on the bins it uses), computed in a
        reused buffer (the returned array is overwritten by the next call)."""
        if self.workers is not None:
            return self._spectrum_of(self._profile_loops_raw(values))
        fast = kernels.compiled() if self._profile_take is not None else None
        if fast is not None:
            x = self._loops_buf
            per_loop = self.config.frame_values // self.config.loops_per_frame
            rows = np.asarray(values).reshape(self.config.loops_per_frame, per_loop)
            n = x.shape[-1]
            fast.profile_spectrum_input(
                np.ascontiguousarray(rows),
                int(self.profile_idx[0]),
                int(self.profile_stride),
                self._profile_take,
                self._window,
                bool(self.remove_dc),
                x.reshape(x.shape[0], -1, n),
            )
            np.fft.fft(x, axis=-1, out=x)
            return x
        x = self._profile_loops_raw(values, out=self._loops_buf)  # complex128, exact
        if self.remove_dc:
            x -= x.mean(axis=-1, keepdims=True)
        x *= self._window
        np.fft.fft(x, axis=-1, out=x)
        return x

    def _gather_profile(self, values: np.ndarray) -> np.ndarray:
        """The raw values of the profile loops in decoded order, ``(loop, tx * rx *
        sample * 2)`` int16 (a reused buffer): the loops are evenly spaced (a strided
        view of the frame), each gathered with one per-loop index."""
        per_loop = self.config.frame_values // self.config.loops_per_frame
        rows = np.asarray(values).reshape(self.config.loops_per_frame, per_loop)
        idx = self.profile_idx
        loops = rows[idx[0] :: self.profile_stride][: idx.size]
        take = self._profile_take
        assert take is not None  # only for the layouts with a raw map
        np.take(loops, take, axis=1, out=self._take_buf, mode="clip")
        return self._take_buf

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
        from mmphase.radar.capture import decode_frame

        if out is not None and self._profile_take is not None:
            take = self._gather_profile(values)  # exact integers, converted into out
            np.copyto(out.view(out.real.dtype).reshape(take.shape), take)
            return out

        per_loop = self.config.frame_values // self.config.loops_per_frame
        sub = np.asarray(values).reshape(self.config.loops_per_frame, per_loop)[self.profile_idx]
        return decode_frame(sub.reshape(-1), self._sub_config, out=out)

    def bins(self, cube: np.ndarray, bins: np.ndarray) -> np.ndarray:
        """Complex value at fractional ``bins`` of every chirp: ``(loop, tx, rx, k)``."""
        m = dsp.dft_matrix(
            self.config.num_samples, bins, window_kind=self.window_kind, remove_dc=self.remove_dc
        )
        return self._undo_inversions(dsp.dft_at_bins(cube, m))

    def _undo_inversions(self, z: np.ndarray) -> np.ndarray:
        """``z`` ``(loop, tx, rx, k)`` with the RX channels the board inverts (AOP layouts)
        turned back; ``z`` itself when the board inverts none."""
        if self._signs is None:
            return z
        return z * self._signs.reshape(1, self.config.n_tx, self.config.n_rx, 1)

    # --------------------------------------------------------------- raw path
    def profile_raw(self, values: np.ndarray) -> np.ndarray:
        """As :meth:`profile`, from the raw int16 values of the frame."""
        return self._profile_of(self._profile_loops_raw(values))

    def bins_raw(self, values: np.ndarray, bins: np.ndarray) -> np.ndarray:
        """As :meth:`bins`, from the raw int16 values (a real matrix product)."""
        cfg = self.config
        if self._raw_map is None:
            from mmphase.radar.capture import decode_frame

            return self.bins(decode_frame(values, cfg), bins)
        sample_of, imag_of, n_block = self._raw_map
        fast = kernels.compiled()
        if fast is not None:
            mr = fast.raw_coefficients(
                np.ascontiguousarray(bins, dtype=np.float64).reshape(-1),
                self._window64,
                int(cfg.num_samples),
                bool(self.remove_dc),
                (sample_of, imag_of),
            )
            out = self._raw_product(np.asarray(values).reshape(-1, n_block), mr)
            zt = fast.reflector_major(
                out, cfg.loops_per_frame, cfg.chirps_per_loop, cfg.n_rx, self._slot_of_tx
            )
            return self._undo_inversions(np.moveaxis(zt, 0, -1))
        m = dsp.dft_matrix(
            cfg.num_samples, bins, window_kind=self.window_kind, remove_dc=self.remove_dc
        )
        k = m.shape[1]
        # coefficient of each raw value of one RX block: the DFT row (a real part) or 1j
        # times it (an imaginary part), as real and imaginary columns
        mc = m[sample_of]
        imag = imag_of[:, None]
        mr = np.empty((n_block, 2 * k), dtype=np.float32)
        np.copyto(mr[:, :k], np.where(imag, -mc.imag, mc.real))
        np.copyto(mr[:, k:], np.where(imag, mc.real, mc.imag))
        raw = np.asarray(values).reshape(-1, n_block)
        out = self._raw_product(raw, mr)  # (loop*slot*rx, 2k)
        # reflector-major ``(k, loop, tx, rx)`` memory (what the per-reflector fits
        # read), returned as a ``(loop, tx, rx, k)`` view
        parts = out.T.reshape(2 * k, cfg.loops_per_frame, cfg.chirps_per_loop, cfg.n_rx)
        if tuple(self._slot_of_tx) != tuple(range(cfg.n_tx)):
            parts = parts[:, :, self._slot_of_tx]
        zt = np.empty((k, *parts.shape[1:]), dtype=np.complex64)
        zt.real, zt.imag = parts[:k], parts[k:]
        z = np.moveaxis(zt, 0, -1)
        return self._undo_inversions(z)

    def _raw_product(self, raw: np.ndarray, mr: np.ndarray) -> np.ndarray:
        """``raw.astype(float32) @ mr``, converting into a reused buffer (a fresh
        frame-sized float32 array per frame costs its page faults). One product over the
        whole frame, the plain formula's: its last bits are the BLAS's, and change with
        the BLAS's thread count as any product's do (the commands and the campaign
        workers run one BLAS thread; see ``docs/method.md``, *Python API*).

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
    :func:`mmphase.radar.capture.decode_frame` gives for ``loops`` (TX in ``config.tx_indices``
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
    :func:`mmphase.radar.capture.decode_frame`. When every RX occupies its own contiguous block
    of values with the same pattern (the 2-lane layouts), returns
    ``(sample_of, imag_of, block_len)``: raw value ``q`` of a block is the real
    (``imag_of[q]`` False) or imaginary part of sample ``sample_of[q]``. Returns None
    for other layouts (the estimator then decodes the cube).
    """
    from mmphase.radar.capture import decode_frame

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
