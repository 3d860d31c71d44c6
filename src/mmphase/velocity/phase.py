"""The phase method (see :mod:`mmphase.velocity`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from mmphase.errors import ConfigError
from mmphase.radar.config import RadarConfig
from mmphase.velocity import dsp, kernels
from mmphase.velocity.base import Estimator
from mmphase.velocity.covariance import motion_covariance
from mmphase.velocity.measure import (
    AngleCells,
    angle_sigma,
    elevation_offset_sigma,
    origin_step_correction,
)
from mmphase.velocity.motion import (
    Returns,
    VectorFit,
    Votes,
    angle_covariances,
    angle_velocity_sigma,
    diff_drive_map,
    diff_drive_motion,
    fit_velocity_vector,
    fuse_velocities,
    line_of_sight,
)
from mmphase.velocity.options import PhaseOptions
from mmphase.velocity.reflectors import ReflectorTracker
from mmphase.velocity.results import (
    BAD_FRAME,
    NO_CONSENSUS,
    NO_REFLECTORS,
    OK,
    FrameEstimate,
    ReflectorEstimate,
)
from mmphase.velocity.split import DirectionSplitter, TwoDirections, separate_cell

TRACK_ACCEL_MPS2 = 1.0
"""The tracker's acceleration (:class:`ReflectorTracker` ``max_accel_mps2``) unless the
adaptive gate has seen more."""

GATE_MEMORY_S = 1.0
"""How long an acceleration the fits showed widens the adaptive prediction gate, s
(``VectorOptions.gate_adapt``): a walk's step and a hand's sway repeat within it."""


@dataclass
class _Cells:
    """The detected cells of a frame, as measured: ``z`` ``(loop, channel, k)``, per-cell
    arrays ``(k,)`` and array vectors ``(channel, k)`` (``avec`` as measured, ``cal_vec``
    calibrated), the angles of ``cal_vec``, and per cell the angle-error variance factors
    of a direction resolved beside another (1 otherwise) and whether it is one."""

    z: np.ndarray
    fbins: np.ndarray
    snr: np.ndarray
    steps: np.ndarray
    std: np.ndarray
    avec: np.ndarray
    cal_vec: np.ndarray
    phases: np.ndarray | None
    az: np.ndarray
    el: np.ndarray
    cos: np.ndarray
    coh: np.ndarray
    crb_scale: np.ndarray = None  # type: ignore[assignment]
    floor_scale: np.ndarray = None  # type: ignore[assignment]
    resolved: np.ndarray = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        k = np.asarray(self.fbins).size
        if self.crb_scale is None:
            self.crb_scale = np.ones(k)
        if self.floor_scale is None:
            self.floor_scale = np.ones(k)
        if self.resolved is None:
            self.resolved = np.zeros(k, dtype=bool)


@dataclass(frozen=True)
class _Frame:
    """A frame's index, start time (s) and the motion reference of recent frames (None when
    older than five frames): forward speed, velocity vector, yaw rate."""

    index: int
    time_s: float
    previous: float | None
    previous_vector: np.ndarray | None
    yaw_rate: float | None

    def predicted(self, dims: int) -> float | np.ndarray | None:
        """The motion the tracks move with: the vector when the model has one."""
        return self.previous_vector if dims > 1 else self.previous


@dataclass(frozen=True, eq=False)
class _Measured:
    """The measured cells of a frame (:class:`_Cells`, after any split) and, per cell
    ``(k,)``, the radial velocity and its error (m/s), the slow-time incoherence; the
    loops per frame, the noise variance of one sample and each cell's range (m). Derived:
    azimuth, elevation (deg), cosine off boresight, coherence and forward speed ``v``."""

    cells: _Cells
    vr: np.ndarray
    vr_sig: np.ndarray
    incoherence: np.ndarray
    n_loop: int
    noise_var: float
    ranges: np.ndarray
    az: np.ndarray = field(init=False)
    el: np.ndarray = field(init=False)
    cos: np.ndarray = field(init=False)
    coh: np.ndarray = field(init=False)
    v: np.ndarray = field(init=False)
    az0: np.ndarray = field(init=False)
    dirs: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        c, put = self.cells, object.__setattr__
        put(self, "az", np.asarray(c.az, dtype=np.float64))
        put(self, "el", np.asarray(c.el, dtype=np.float64))
        put(self, "cos", np.asarray(c.cos, dtype=np.float64))
        put(self, "coh", np.asarray(c.coh, dtype=np.float64))
        cosb = self.cos
        with np.errstate(divide="ignore", invalid="ignore"):
            v = np.where(cosb > 1e-6, -self.vr / np.where(cosb > 1e-6, cosb, 1.0), np.nan)
        put(self, "v", v)
        # NaN angles as 0 (once a frame) and the 3-D lines of sight
        put(self, "az0", dsp.finite_copy(self.az))
        put(self, "dirs", line_of_sight(self.az0, dsp.finite_copy(self.el), 3))

    def reflectors(self) -> list[ReflectorEstimate]:
        """One :class:`ReflectorEstimate` per cell (tracks and use filled in later)."""
        c = self.cells
        return [
            ReflectorEstimate(
                range_m=float(self.ranges[i]),
                range_bin=float(c.fbins[i]),
                angle_deg=float(self.az[i]),
                elevation_deg=float(self.el[i]),
                cos_boresight=float(self.cos[i]),
                radial_velocity_mps=float(self.vr[i]),
                radial_velocity_std_mps=float(self.vr_sig[i]),
                velocity_mps=float(self.v[i]),
                snr_db=float(c.snr[i]),
                coherence=float(self.coh[i]),
                slow_time_incoherence=float(self.incoherence[i]),
            )
            for i in range(c.fbins.size)
        ]


@dataclass(frozen=True, eq=False)
class _Angles:
    """The angles of a frame's vector fit, per cell ``(k,)``: the elevation it uses (deg;
    zero where it is not fitted) and the azimuth and elevation errors (rad)."""

    el: np.ndarray
    s_az: np.ndarray
    s_el: np.ndarray


@dataclass(frozen=True, eq=False)
class _Selection:
    """The cells of a frame's vector fit: in view ``(k,)``, vote only (beyond the field of
    view) ``(k,)``, the indices fitted or voting, and the prediction gate's radius (m/s;
    inf without a motion reference)."""

    in_view: np.ndarray
    check: np.ndarray
    idx: np.ndarray
    radius: float


WEAK_FIT_SIGMA_MPS = 0.01
"""A 3-D fit with a standard error above this on any axis (m/s), or with fewer than four
reflectors, is weak: the next frame takes twice ``peaks`` candidates
(``VectorOptions.widen_candidates``)."""


def _weak_fit(out: FrameEstimate) -> bool:
    """True when ``out`` has no 3-D velocity, fewer than 4 reflectors or a large sigma."""
    if out.status != OK or out.n_reflectors < 4:
        return True
    sigmas = (out.velocity_std_mps, out.velocity_y_std_mps, out.velocity_z_std_mps)
    return not all(math.isfinite(x) and x <= WEAK_FIT_SIGMA_MPS for x in sigmas)


class PhaseEstimator(Estimator):
    """The phase method (see the module docstring).

    Parameters
    ----------
    config : RadarConfig
    options : PhaseOptions, optional
        Every option and tuning constant (:mod:`mmphase.velocity.options`).
    """

    method = "phase"

    def __init__(self, config: RadarConfig, options: PhaseOptions | None = None) -> None:
        o = PhaseOptions() if options is None else options
        vec = o.vector
        kernels.compiled()  # MMPHASE_KERNELS checked (and numba loaded) before any frame
        super().__init__(config, o.front)
        self.options = o
        self.motion = o.motion
        self.platform = vec.platform
        self.dims = o.dims
        self.mount = vec.mount
        if o.motion == "3d":
            z = self.positions[:, 1]
            if config.antennas is None and not config.board_spec.has_elevation:
                raise ConfigError(
                    f"motion 3d needs elevation: the {config.board} has none (all its "
                    "antennas in one row); use --motion planar"
                )
            if not o.angle or not o.elevation or np.unique(z).size < 2:
                raise ConfigError(
                    f"motion 3d needs elevation: the enabled TX of the {config.board} give "
                    "one elevation row (enable a raised TX: TX1 on the AWR1843BOOST and "
                    "IWR6843ISK), and angle and elevation estimation on"
                )
        n_chan = config.n_tx * config.n_rx
        cal = o.channel_calibration
        bad = cal is not None and (
            cal.size != n_chan or not np.all(np.isfinite(cal)) or np.any(cal == 0)
        )
        if cal is not None and bad:
            raise ConfigError(
                f"channel calibration: {n_chan} finite non-zero complex factors needed, "
                f"got {cal.size}"
            )
        self.channel_calibration: np.ndarray | None = cal
        self.angle_floor = vec.angle_floor
        x = self.positions[:, 0]
        # the calibration loss of a phase error that shifts u by the angle floor
        self._split_loss_floor = (np.pi * self.angle_floor) ** 2 * float(
            ((x - x.mean()) ** 2).sum()
        )
        self.angle_bias_sigma = vec.angle_bias_sigma
        self.elevation_bias_sigma = vec.elevation_bias_sigma
        # the raised row's phase error as the calibration floor has it (0 without elevation)
        self.elevation_floor_sigma = (
            elevation_offset_sigma(self.positions, self.angle_floor)
            if o.angle and o.elevation
            else 0.0
        )
        self.split_directions = vec.split_directions
        self.unseen_elevation_sigma = vec.unseen_elevation_sigma
        self.previous_vector: np.ndarray | None = None
        self.previous_yaw_rate: float | None = None
        self.last_channel_vectors: np.ndarray | None = None
        self.n_peaks = int(o.peaks)
        self.detector = o.detector
        self.use_angle = o.angle
        self.elevation = o.elevation
        self.min_cos = math.cos(math.radians(o.max_angle_deg))
        # the prediction gate of the vector fit (None: off)
        self.max_accel_mps2 = vec.max_accel_mps2
        self.gate_mps = vec.gate_mps
        # 2-sigma radius of the reference velocity (the gate's centre), m/s
        self._reference_radius = 0.0
        # the adaptive gate: (time s, acceleration m/s^2) the accepted fits showed
        self.gate_adapt = vec.gate_adapt
        self._accels: list[tuple[float, float]] = []
        # after a weak 3-D fit the next frame looks at twice the candidates
        self.widen_candidates = vec.widen_candidates
        self._more_candidates = False
        self.gate_k = vec.gate_k
        # returns between the field of view and this angle check the vector fit's motion
        self.check_cos = min(self.min_cos, math.cos(math.radians(vec.check_angle_deg)))
        self.min_separation = int(o.min_separation_bins)
        self.fusion = o.fusion
        self.keep_phase = o.keep_phase
        self.stationary_mps = o.stationary_mps
        self.keep_tracks = o.keep_tracks
        self.incoherence = o.incoherence
        self.incoherence_scale = o.incoherence_scale
        self.articulation_m = o.articulation_m
        self.articulation_mps = o.articulation_mps
        self.reflector_phases: list[np.ndarray] = []
        self.tracker = ReflectorTracker(self.bin_m, gate_bins=o.gate_bins)
        self.previous: float | None = None
        self._previous_frame = -1
        self._splitter = self._load_kernels()

    def _load_kernels(self) -> DirectionSplitter | None:
        """With the numba kernels: the consensus weights and the motion model's own (the
        forward consensus; the vector fit, its error terms, the origin correction and,
        when cells are split, the splitter) loaded now, compiled the first time, by one
        call each on a tiny input: before the first frame, not during the first frames
        of a live stream (or at its first cell of two directions). Returns the splitter
        so made (None: made when first needed)."""
        fast = kernels.compiled()
        if fast is None:
            return None
        one = np.ones(1)
        fast.vote_weights((one,) * 8, (1.0, 0.5, 1.5, 0.5, 0.5))  # the consensus weights
        if self.dims == 1:
            fuse_velocities(np.zeros(2), np.ones(2))  # the forward consensus
            return None
        k = self.dims + 1
        az, el = np.linspace(-30.0, 30.0, k), np.zeros(k)
        fit = fit_velocity_vector(
            Returns(np.zeros(k), np.full(k, 1e-3), az, el, np.full(k, 1e-2)), dims=self.dims
        )
        angle_covariances(fit, az, el, np.full(k, 0.05), (0.01, 0.01))
        vectors = np.ones((len(self.positions), k), complex)
        angle_sigma(
            AngleCells(vectors, self.positions, 1.0, 8, az, el, np.ones(k)), reference_coherence=1.0
        )
        z = np.ones((*self.times.shape, 1), np.complex64)
        origin_step_correction(z, self.times, np.zeros(1), self.positions[:, 0])
        if not (self.use_angle and self.split_directions):
            return None
        splitter = DirectionSplitter(self.positions, elevation=self.elevation)
        splitter.fit(splitter.steering(0.0, 0.0)[0], 0.0)
        return splitter

    def reset(self) -> None:
        self.tracker.reset()
        self.previous = None
        self.previous_vector = None
        self.previous_yaw_rate = None
        self._previous_frame = -1
        self._accels = []
        self._more_candidates = False

    @property
    def candidates(self) -> int:
        """Candidates taken in this frame: ``peaks``, twice that after a weak 3-D fit."""
        return 2 * self.n_peaks if self._more_candidates else self.n_peaks

    def gate_accel(self, time_s: float) -> float:
        """The prediction gate's acceleration at ``time_s``, m/s^2: ``max_accel_mps2``, or
        ``gate_adapt`` times the largest acceleration the accepted fits showed over the
        last :data:`GATE_MEMORY_S` when that is larger (``vector.gate_adapt``)."""
        return max(float(self.max_accel_mps2 or 0.0), self._adapted_accel(time_s))

    def _adapted_accel(self, time_s: float) -> float:
        """``gate_adapt`` times the largest recent acceleration of the fits, m/s^2."""
        recent = [a for t, a in self._accels if time_s - t <= GATE_MEMORY_S]
        return self.gate_adapt * max(recent) if recent else 0.0

    def _front_profile(self, cube: np.ndarray) -> np.ndarray:
        return self.front.detection_map(cube)

    def _front_profile_raw(self, values: np.ndarray) -> np.ndarray:
        return self.front.detection_map_raw(values)

    def _candidates(
        self, rd_map: np.ndarray, power: np.ndarray, thr: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Range bins and Doppler bins of the candidates above the power ``thr``,
        strongest first."""
        if self.detector == "cfar":
            det = dsp.ca_cfar(power)
            det[: self.min_bin] = False
            det[self.max_bin + 1 :] = False
            masked = np.where(det, power, 0.0)
            bins = dsp.local_maxima(
                masked,
                self.candidates,
                lo=self.min_bin,
                hi=self.max_bin + 1,
                min_separation=self.min_separation,
                threshold=thr,
            )
            return bins, rd_map.argmax(axis=0)[bins]
        return dsp.range_doppler_maxima(
            rd_map,
            self.candidates,
            lo=self.min_bin,
            hi=self.max_bin + 1,
            min_separation=self.min_separation,
            threshold=thr,
        )

    @staticmethod
    def _kernel_copy(zk: np.ndarray) -> np.ndarray | None:
        """``zk`` ``(loop, channel, k)`` as the kernels read it: reflector-major ``(k,
        loop, channel)`` complex128; None on the numpy path or when a value is not
        finite (the numpy path takes those)."""
        if kernels.compiled() is None or not np.isfinite(zk).all():
            return None
        return np.ascontiguousarray(np.moveaxis(zk, 2, 0), dtype=np.complex128)

    def _initial_steps(
        self, zk: np.ndarray, dop: np.ndarray, n_dop: int, zt: np.ndarray | None = None
    ) -> np.ndarray:
        """First estimate of each candidate's phase step per ``Tr``: among the aliases of
        its Doppler bin in the detection map (the profile loops are ``stride`` loops
        apart) and the pulse-pair estimate, the one with the most coherent power over
        the whole frame (the pulse-pair alone follows whatever dominates the bin).

        ``zt``: ``zk`` as reflector-major ``(k, loop, channel)`` complex128 for the
        kernel, when the caller has it (made here otherwise)."""
        pulse_pair = dsp.coherent_phase_step(zk)
        stride = self.front.profile_stride
        fast = kernels.compiled()
        if zt is None:
            zt = self._kernel_copy(zk)
        if fast is not None and zt is not None and np.isfinite(pulse_pair).all():
            return fast.alias_steps(zt, dop.astype(np.float64), n_dop, stride, pulse_pair)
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
        thr: float,
        peaks: np.ndarray,
        time_s: float,
        previous: float | np.ndarray | None,
    ) -> np.ndarray:
        """Add the peaks of trusted static tracks that the ``peaks`` strongest missed.

        A track seen in at least two frames that mostly agreed with the consensus is
        looked for within the gate around its predicted range; its local maximum there
        (above the power ``thr``) joins the candidates, so a walker's or a ghost's peaks
        cannot crowd the static reflectors out of the strongest few.
        """
        if not self.keep_tracks:
            return peaks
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
        med = dsp.median(cells) if cells.size else float("nan")
        # median of Gamma(c, 1) ~ c - 1/3 (within 1 % for c >= 2)
        return med / (len(self.front.profile_idx) * max(n_chan - 1.0 / 3.0, 0.5))

    def _split_cells(
        self, cells: _Cells, noise_var: float, n_loop: int
    ) -> list[tuple[int, TwoDirections, np.ndarray]]:
        """The detected cells that hold two directions, and each direction's own data.

        A cell's single-direction residual ``|a|^2 (1 - coherence)`` is what a point
        scatterer leaves to the noise (``var(a) = noise_var / n_loop`` per channel) and to
        the array's calibration (a loss common to every point scatterer: the smallest of
        the frame's other reflectors beyond their noise share, at least that of a phase
        error that shifts ``u`` by ``angle_floor``). A cell is split when the
        two-direction fit (:class:`mmphase.velocity.split.DirectionSplitter`) takes away
        far more than those could (``16 var(a) + 2 loss |a|^2``, and at least half the
        residual), explains the cell down to about what they leave (``4 ((C - 2) var(a)
        + loss |a|^2)``: not an extended object of many scatterers), the weaker direction
        holds at least 2 % of the power and the two are not so close that their angles
        would be more than 7 times less precise than alone.

        Returns
        -------
        list of (cell index, TwoDirections, ndarray of shape ``(loop, channel, 2)``)
            The cell's channel data of each direction (:func:`separate_cell`).
        """
        a = cells.cal_vec
        k = a.shape[1]
        if k == 0 or not np.isfinite(noise_var):
            return []
        n_chan = a.shape[0]
        energy = (np.abs(a) ** 2).sum(axis=0)
        var_a = max(float(noise_var), 0.0) / max(int(n_loop), 1)
        loss = 1.0 - np.clip(dsp.finite_copy(cells.coh, nan=1.0), 0.0, 1.0)
        noise_loss = (n_chan - 1) / n_chan * var_a / (energy / n_chan + var_a + 1e-300)
        own = np.maximum(loss - noise_loss, 0.0)
        # the calibration's loss: the best other reflector's (or, alone, the loss of a
        # phase error that shifts u by the assumed floor)
        default = self._split_loss_floor
        residual = energy * loss
        out: list[tuple[int, TwoDirections, np.ndarray]] = []
        order = np.argsort(own)
        # each cell's best other reflector (none when alone) and what its split must beat
        other = np.where(np.arange(k) != order[0], order[0], order[1] if k > 1 else -1)
        refs = np.where(other >= 0, np.maximum(own[other], default), default)
        needs = 16 * var_a + 2 * refs * energy
        worth = np.isfinite(residual) & (residual > needs)
        if not worth.any():
            return out
        for i in np.argsort(-residual):
            if not worth[i]:
                continue
            ref, need = float(refs[i]), float(needs[i])
            if self._splitter is None:
                self._splitter = DirectionSplitter(self.positions, elevation=self.elevation)
            el = math.radians(float(cells.el[i]))
            u0 = math.sin(math.radians(float(cells.az[i]))) * math.cos(el)
            fit = self._splitter.fit(a[:, i], u0, math.sin(el))
            p = np.abs(fit.amplitude) ** 2
            if not (
                fit.residual_one - fit.residual_two > need
                and fit.residual_two < 0.5 * fit.residual_one
                and fit.residual_two <= 4 * ((n_chan - 2) * var_a + ref * energy[i])
                and p.min() >= 0.02 * p.max()
                and np.all(fit.crb_ratio <= 50.0)
            ):
                continue
            frac = self.times[0] - self.times[0, 0]
            zz = separate_cell(
                cells.z[:, :, i], frac, cells.steps[i], fit.steering, self.channel_calibration
            )
            out.append((int(i), fit, zz))
        return out

    def _resolve_directions(self, cells: _Cells, noise_var: float, n_loop: int) -> _Cells:
        """Cells holding two directions become two reflectors: each direction's channel
        data (:meth:`_split_cells`) gets its own phase-slope fit and angle; the first
        replaces the cell, the second is appended."""
        splits = self._split_cells(cells, noise_var, n_loop)
        if not splits:
            return cells
        idx = np.array([i for i, _, _ in splits])
        new_z = np.concatenate([zz for _, _, zz in splits], axis=2)  # (loop, C, 2m)
        st, sd, av, ph = dsp.fit_phase_slope(
            new_z, self.times, np.repeat(cells.steps[idx], 2), with_phase=self.keep_phase
        )
        cal_av = av if self.channel_calibration is None else av * self.channel_calibration[:, None]
        ang = self._angles(cal_av, self.elevation)
        p2 = np.array([np.abs(f.amplitude) ** 2 for _, f, _ in splits])  # (m, 2)
        ratio = np.array([f.crb_ratio for _, f, _ in splits])  # (m, 2)
        both = p2.sum(axis=1, keepdims=True) / p2

        # ``concatenate((old, new))`` along the cells, taken in this order: the old
        # cells with ``idx`` replaced by the first direction of each pair of ``new``,
        # then the second directions
        n_old = cells.fbins.size
        order = np.concatenate((np.arange(n_old), n_old + 2 * np.arange(idx.size) + 1))
        order[idx] = n_old + 2 * np.arange(idx.size)

        def merge(old: np.ndarray | None, new: np.ndarray | None, axis: int = -1):
            """``old`` with the cells ``idx`` replaced by the first directions of ``new``
            (pairs along ``axis``) and the second ones appended."""
            if old is None or new is None:
                return None
            joined = np.concatenate((np.asarray(old), np.asarray(new)), axis=axis)
            return np.take(joined, order, axis=axis)

        def pairs(first: np.ndarray, second: np.ndarray) -> np.ndarray:
            return np.stack((first, second), axis=1).reshape(-1)

        share_db = 10 * np.log10(p2 / p2.sum(axis=1, keepdims=True))
        return _Cells(
            z=merge(cells.z, new_z, axis=2),
            fbins=merge(cells.fbins, np.repeat(cells.fbins[idx], 2)),
            snr=merge(cells.snr, np.repeat(cells.snr[idx], 2) + share_db.reshape(-1)),
            steps=merge(cells.steps, st),
            std=merge(cells.std, sd),
            avec=merge(cells.avec, av, axis=1),
            cal_vec=merge(cells.cal_vec, cal_av, axis=1),
            phases=merge(cells.phases, ph, axis=1),
            az=merge(cells.az, ang[0]),
            el=merge(cells.el, ang[1]),
            cos=merge(cells.cos, ang[2]),
            coh=merge(cells.coh, ang[3]),
            crb_scale=merge(cells.crb_scale, pairs(ratio[:, 0], ratio[:, 1])),
            floor_scale=merge(
                cells.floor_scale, pairs(ratio[:, 0] * both[:, 0], ratio[:, 1] * both[:, 1])
            ),
            resolved=merge(cells.resolved, np.ones(2 * idx.size, dtype=bool)),
        )

    def _estimate(self, profile, get_bins, frame_index) -> FrameEstimate:
        """One frame, in the stages of the module docstring: candidates and tracks
        (:meth:`_detect`), the slow-time phase and the angle of each (:meth:`_measure`),
        one vote per object (:meth:`_votes`), then the forward consensus
        (:meth:`_fuse_forward`) or the vector fit (:meth:`_fuse_vector`).

        Parameters
        ----------
        profile : ndarray, shape ``(doppler, range_bin)``
            The detection map: power summed over channels.
        get_bins : callable
            Fractional range bins ``(k,)`` -> complex values ``(loop, tx, rx, k)``.
        frame_index : int
        """
        rd_map = profile  # (doppler, range_bin) power summed over channels
        if not np.all(np.isfinite(rd_map)):
            return self._empty(frame_index, BAD_FRAME)
        recent = frame_index - self._previous_frame <= 5
        prev_vec = self.previous_vector if recent else None
        frame = _Frame(
            frame_index,
            self._time(frame_index),
            self.previous if recent else None,
            prev_vec,
            self.previous_yaw_rate if recent else None,
        )
        found = self._detect(rd_map, frame)
        if found is None:
            return self._empty(frame_index, NO_REFLECTORS)
        m = self._measure(rd_map, found, get_bins)
        refl = m.reflectors()
        # a track's radial velocity may change as fast as the platform accelerates
        self.tracker.max_accel_mps2 = max(TRACK_ACCEL_MPS2, self._adapted_accel(frame.time_s))
        assoc = self.tracker.associate(
            m.ranges,
            frame.time_s,
            frame.predicted(self.dims),
            m.vr,
            directions=m.dirs if self.dims > 1 and self.use_angle else None,
            yaw_rate_rps=frame.yaw_rate,
        )
        for r, tid, c in zip(refl, assoc.track_ids, assoc.consistent, strict=True):
            r.track_id, r.consistent = int(tid), bool(c)
        quality, share, sig, eligible = self._votes(m)
        if self.dims > 1:
            return self._fuse_vector(frame, m, refl, assoc, quality, share)
        return self._fuse_forward(frame, m, refl, assoc, (quality, share, sig, eligible))

    def _detect(
        self, rd_map: np.ndarray, frame: _Frame
    ) -> tuple[np.ndarray, np.ndarray, float] | None:
        """Stages 1-3: the candidates' range bins and Doppler bins (strongest first, then
        trusted tracks' peaks) and the noise floor; None, with the tracks aged, when there
        is no candidate."""
        power = rd_map.max(axis=0).astype(np.float64)  # peak over Doppler of each range bin
        floor = max(dsp.noise_floor(power, self.min_bin, self.max_bin + 1), 1e-30)
        thr = floor * 10 ** (self.min_snr_db / 10)  # the SNR threshold as a power
        peaks, peak_dop = self._candidates(rd_map, power, thr)
        # the tracks move with the platform: a vector velocity when there is one
        n_detected = peaks.size
        peaks = self._keep_tracked(power, thr, peaks, frame.time_s, frame.predicted(self.dims))
        if peaks.size == 0:
            self.tracker.update(
                self.tracker.associate(np.zeros(0), frame.time_s),
                np.zeros(0),
                frame.time_s,
                np.zeros(0),
                np.zeros(0),
                None,
            )
            return None
        dop = rd_map[:, peaks].argmax(axis=0)  # the peak Doppler bin of each range bin
        dop[:n_detected] = peak_dop
        return peaks, dop, floor

    def _measure(
        self, rd_map: np.ndarray, found: tuple[np.ndarray, np.ndarray, float], get_bins: Any
    ) -> _Measured:
        """Stages 4-5: each candidate's fractional bin, SNR, radial velocity (slow-time
        phase slope) and direction (calibrated, TDM-compensated array vector; cells of two
        directions resolved with a vector motion)."""
        peaks, dop, floor = found
        fbins = np.array(
            [dsp.refine_peak(rd_map[d], int(b)) for b, d in zip(peaks, dop, strict=True)]
        )
        snr = 10 * np.log10(np.maximum(rd_map[dop, peaks], 1e-30) / floor)
        z = get_bins(fbins)  # (loop, tx, rx, k)
        n_loop = z.shape[0]
        zk = z.reshape(n_loop, -1, z.shape[-1])
        scale = self.lam / (4 * math.pi * self.tr)
        self.reflector_phases = []
        zt = self._kernel_copy(zk)  # made once for both fits and the origin correction
        z_fit = zk if zt is None else np.moveaxis(zt, 0, 2)
        step0 = self._initial_steps(zk, dop, rd_map.shape[0], zt)
        steps, steps_std, avec, phases = dsp.fit_phase_slope(
            z_fit, self.times, step0, with_phase=self.keep_phase
        )
        k = fbins.size
        noise_var = self._noise_variance(rd_map) if self.dims > 1 or self.incoherence else 0.0
        cal_vec = avec
        if self.channel_calibration is not None:
            cal_vec = avec * self.channel_calibration[:, None]
        if self.use_angle:
            az_a, el_a, cos_a, coh_a = self._angles(cal_vec, self.elevation)
        else:
            az_a, el_a, cos_a, coh_a = np.zeros(k), np.zeros(k), np.ones(k), np.full(k, np.nan)
        cells = _Cells(
            zk, fbins, snr, steps, steps_std, avec, cal_vec, phases, az_a, el_a, cos_a, coh_a
        )
        if self.dims > 1 and self.use_angle and self.split_directions:
            cells = self._resolve_directions(cells, noise_var, n_loop)
        # the fits' data stands for the cells while none was split
        z_origin = z_fit if cells.z is zk else cells.z
        zk, steps, steps_std = cells.z, cells.steps, cells.std
        if self.incoherence:
            incoh = dsp.rank_one_excess(zk, self.times, steps, cells.avec, noise_var)
        else:
            incoh = np.full(cells.fbins.size, np.nan)
        if self.keep_phase and cells.phases is not None:
            self.reflector_phases = [cells.phases[:, i] for i in range(cells.fbins.size)]
        if self.dims > 1:
            # a turning radar: the range rate of the origin, not of the phase centre
            d_step, d_std = origin_step_correction(
                z_origin, self.times, steps, self.positions[:, 0]
            )
            steps = steps + d_step
            steps_std = np.hypot(steps_std, d_std)
        # the array vectors as measured (``mmphase calibrate`` fits the channels to them)
        self.last_channel_vectors = cells.avec
        return _Measured(
            cells,
            np.asarray(steps, dtype=np.float64) * scale,
            np.asarray(steps_std, dtype=np.float64) * scale,
            incoh,
            n_loop,
            noise_var,
            cells.fbins * self.bin_m,
        )

    def _votes(self, m: _Measured) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Stage 6's weights: each reflector's ``quality`` (array coherence, micro-Doppler
        of an articulated mover), ``share`` (peaks of one object share a vote), forward
        speed error ``sig`` and whether it is ``eligible`` (in the field of view)."""
        v, vr_all, vr_sig, cosb, fbins = m.v, m.vr, m.vr_sig, m.cos, m.cells.fbins
        fast = kernels.compiled()
        if fast is not None:
            cols = kernels.columns(v.size, v, vr_all, vr_sig, cosb, fbins, m.coh, m.az0, m.ranges)
            if cols is not None:
                opts = (
                    float(self.incoherence_scale),
                    float(self.min_cos),
                    self.min_separation + 0.5,
                    float(self.articulation_m),
                    float(self.articulation_mps),
                )
                return fast.vote_weights(cols, opts)
        # a range bin shared by scatterers in several directions (low array coherence)
        # has a biased angle: its forward speed gets an uncertainty that grows with the
        # incoherence, and less say in the consensus
        coh = np.clip(np.where(np.isfinite(m.coh), m.coh, 1.0), 0.0, 1.0)
        sig = vr_sig / np.maximum(cosb, 1e-6)
        sig = np.hypot(sig, self.incoherence_scale * np.abs(v) * (1.0 - coh))
        eligible = np.isfinite(v) & np.isfinite(sig) & (cosb >= self.min_cos)
        # one vote per object: peaks of the same object (adjacent bins, same radial
        # velocity and direction: a walker's torso over two bins, a wall) share a vote
        az_all = m.az0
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
            (np.abs(m.ranges[:, None] - m.ranges[None, :]) <= self.articulation_m)
            & ~(np.abs(az_all[:, None] - az_all[None, :]) > 15.0)
            & np.isfinite(d_vr)
        )
        dv_min = np.maximum(tol_vr, self.articulation_mps)
        articulated = (beside & (np.abs(d_vr) > dv_min)).any(axis=1)
        quality = coh**2 * np.where(articulated, 0.25, 1.0)
        return quality, share, sig, eligible

    def _fuse_forward(
        self,
        frame: _Frame,
        m: _Measured,
        refl: list[ReflectorEstimate],
        assoc: Any,
        votes: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    ) -> FrameEstimate:
        """Stage 6 of the forward model: the one-reflector-one-vote consensus of
        ``-v_r / cos`` (:func:`fuse_velocities`), and the tracks' trust."""
        quality, share, sig, eligible = votes
        v, vr_all, vr_sig = m.v, m.vr, m.vr_sig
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
                votes=Votes(assoc.agreement[idx], quality[idx], share[idx], still),
                previous=frame.previous,
                options=self.fusion,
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
            self._previous_frame = frame.index
        else:
            status = NO_REFLECTORS
        self.tracker.update(
            assoc, m.ranges, frame.time_s, vr_all, m.cos, None if inlier_all is None else inlier_all
        )
        return FrameEstimate(
            frame.index, frame.time_s, velocity, std, n_used, status, refl, self.method
        )

    def _fuse_vector(
        self,
        frame: _Frame,
        m: _Measured,
        refl: list[ReflectorEstimate],
        assoc: Any,
        quality: np.ndarray,
        share: np.ndarray,
    ) -> FrameEstimate:
        """The velocity-vector fit of one frame (``motion`` planar or 3d), in stages: the
        angle errors (:meth:`_angle_errors`), the cells to fit (:meth:`_select`), the fit
        (:meth:`_fit_vector`) and its acceptance (:meth:`_accept_vector`)."""
        k = m.vr.size
        el_use = m.el if self.dims == 3 or self.elevation else np.zeros(k)
        if self.use_angle:
            s_az, s_el = self._angle_errors(m, el_use)
        else:
            s_az, s_el = np.full(k, 0.5), np.full(k, np.inf)
        for r, sa in zip(refl, s_az, strict=True):
            r.angle_std_deg = float(np.degrees(sa))
        angles = _Angles(el_use, s_az, s_el)
        sel = self._select(frame, m, angles)
        nan = float("nan")
        out = FrameEstimate(
            frame.index, frame.time_s, nan, nan, 0, NO_REFLECTORS, refl, self.method
        )
        out.motion = self.motion
        inlier_all = None
        if sel.idx.size:
            found = self._fit_vector(frame, m, angles, sel, assoc.agreement, quality, share)
            if found is not None:
                inlier_all = self._accept_vector(frame, out, found, sel)
        if out.status != OK and sel.in_view.any():
            # returns in view, but none agrees with the motion (the prediction's or the
            # consensus's): no estimate rather than a wrong one
            out.status = NO_CONSENSUS
        if self.dims == 3 and self.widen_candidates:
            self._more_candidates = _weak_fit(out)
        self.tracker.update(
            assoc, m.ranges, frame.time_s, m.vr, m.cos, inlier_all, directions=m.dirs
        )
        return out

    def _angle_errors(self, m: _Measured, el_use: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each cell's azimuth and elevation errors ``(k,)``, radians (:func:`angle_sigma`)."""
        cells, coh_a = m.cells, m.coh
        # a frame's most coherent reflector: the array's own (calibration) loss for a
        # single point scatterer; a bin well below it holds several directions
        ok_coh = np.isfinite(coh_a) & (m.cos >= self.min_cos)
        # a resolved direction's data is fitted to a point scatterer: its coherence
        # says little of the array's calibration
        ok_coh &= ~cells.resolved
        ref_coh = float(coh_a[ok_coh].max()) if ok_coh.sum() >= 2 else None
        return angle_sigma(
            AngleCells(
                cells.cal_vec,
                self.positions,
                m.noise_var,
                m.n_loop,
                m.az,
                el_use,
                coh_a,
                crb_scale=cells.crb_scale,
                floor_scale=cells.floor_scale,
            ),
            u_floor=self.angle_floor,
            reference_coherence=ref_coh,
        )

    def _select(self, frame: _Frame, m: _Measured, angles: _Angles) -> _Selection:
        """The cells in view, those fitted and those that only vote (prediction gate)."""
        p, prev_vec = self.dims, frame.previous_vector
        az_a, el_use, s_az = m.az, angles.el, angles.s_az
        vr_all, vr_sig, cosb = m.vr, m.vr_sig, m.cos
        measured = np.isfinite(vr_all) & np.isfinite(vr_sig) & np.isfinite(az_a) & np.isfinite(s_az)
        in_view = measured & (cosb >= self.min_cos)
        eligible = in_view.copy()
        # static reflectors that a turn carried beyond the field of view still show the
        # motion: they vote in the consensus (so returns that move with the radar, at zero
        # Doppler near boresight, cannot outvote them) and are fitted only when the
        # reflectors in view cannot fix the motion alone
        check = measured & (cosb < self.min_cos) & (cosb >= self.check_cos)
        radius = math.inf
        if prev_vec is not None and self.max_accel_mps2 is not None:
            # prediction gate: a static reflector has v_r = -u . v, and v moved at most
            # ``max_accel * dt`` since the reference; a return far from its prediction
            # (one that moves with the radar: zero Doppler where the motion says
            # otherwise) is not a static reflector
            age = max(frame.time_s - self._time(self._previous_frame), 0.0)
            u = line_of_sight(m.az0, el_use, p)
            pred = -(u @ prev_vec)
            s_pred = np.hypot(vr_sig, angle_velocity_sigma(prev_vec, m.az0, el_use, s_az))
            radius = self._reference_radius + self.gate_accel(frame.time_s) * age
            gate = self.gate_k * s_pred + self.gate_mps + radius
            consistent = np.abs(vr_all - pred) <= gate
            eligible &= consistent
            check &= consistent
        return _Selection(in_view, check, np.flatnonzero(eligible | check), radius)

    def _note_accel(self, frame: _Frame, v: np.ndarray, radius: float) -> None:
        """Remember the acceleration from the reference to the fit ``v`` beyond both
        2-sigma radii (m/s^2): the adaptive gate's history."""
        if frame.previous_vector is None or self.gate_adapt == 0:
            return
        dt = frame.time_s - self._time(self._previous_frame)
        if dt <= 0:
            return
        change = float(np.linalg.norm(v - frame.previous_vector))
        accel = max(change - radius - self._reference_radius, 0.0) / dt
        self._accels = [(t, a) for t, a in self._accels if frame.time_s - t <= GATE_MEMORY_S]
        self._accels.append((frame.time_s, accel))

    def _fit_vector(
        self,
        frame: _Frame,
        m: _Measured,
        angles: _Angles,
        sel: _Selection,
        agreement: np.ndarray,
        quality: np.ndarray,
        share: np.ndarray,
    ) -> tuple[VectorFit, np.ndarray] | None:
        """The vector fit of the selected cells and its covariance (None: no finite fit)."""
        p, idx = self.dims, sel.idx
        vr_all, vr_sig, az_a, el_a = m.vr, m.vr_sig, m.az, m.el
        el_use, s_az, s_el = angles.el, angles.s_az, angles.s_el
        still = np.abs(vr_all[idx]) <= np.maximum(4 * vr_sig[idx], self.stationary_mps)
        # the elevation's error: measured, or the scene's spread where it is not
        el_measured = np.isfinite(s_el) & (el_use == el_a)
        s_el_fit = np.where(el_measured, s_el, self.unseen_elevation_sigma)
        fit = fit_velocity_vector(
            Returns(
                vr_all[idx],
                vr_sig[idx],
                az_a[idx],
                el_use[idx],
                s_az[idx],
                s_el[idx] if p == 3 else None,
            ),
            dims=p,
            votes=Votes(agreement[idx], quality[idx], share[idx], still),
            previous=frame.previous_vector,
            vote_only=sel.check[idx],
            options=self.options.vector.fit,
        )
        if not np.all(np.isfinite(fit.velocity)):
            return None
        planar, cov = angle_covariances(
            fit,
            az_a[idx],
            el_use[idx],
            s_el_fit[idx],
            (max(self.elevation_bias_sigma, self.elevation_floor_sigma), self.angle_bias_sigma),
        )
        return replace(fit, covariance=planar), cov

    def _accept_vector(
        self,
        frame: _Frame,
        out: FrameEstimate,
        found: tuple[VectorFit, np.ndarray],
        sel: _Selection,
    ) -> np.ndarray | None:
        """Write a fit into ``out`` and adopt it as the motion reference; its inliers."""
        fit, cov = found
        p, idx, v = self.dims, sel.idx, fit.velocity
        n_used = int(fit.inlier.sum())
        for j in idx[fit.inlier]:
            out.reflectors[j].used = True
        # each reflector's forward speed as the vector fit sees it
        out.status = OK
        out.n_reflectors = n_used
        out.velocity_mps = float(v[0])
        out.velocity_std_mps = float(math.sqrt(cov[0, 0]))
        out.velocity_y_mps = float(v[1])
        out.velocity_y_std_mps = float(math.sqrt(cov[1, 1]))
        if p == 3:
            out.velocity_z_mps = float(v[2])
            out.velocity_z_std_mps = float(math.sqrt(cov[2, 2]))
        out.covariance = cov
        out.twist_covariance = motion_covariance(cov)
        if self.platform == "diff-drive":
            speed, omega, c2 = diff_drive_motion(v, cov, self.mount)
            out.platform_speed_mps = speed
            out.yaw_rate_rps = omega
            out.yaw_rate_std_rps = float(math.sqrt(c2[1, 1]))
            # the yaw rate is linear in (vx, vy): its correlations with them
            out.twist_covariance = motion_covariance(cov, diff_drive_map(self.mount)[1])
        inlier_all = np.zeros(sel.in_view.size, dtype=bool)
        inlier_all[idx[fit.inlier]] = True
        new_radius = 2.0 * math.sqrt(float(np.linalg.eigvalsh(cov).max()))
        tighter = frame.previous_vector is None or new_radius <= sel.radius
        if n_used >= 2 and tighter:
            # the motion reference of the next frames (prediction gate, track
            # prediction, tie-break); a fit of one reflector leaves the last one
            # in place (it ages out after five frames)
            self._note_accel(frame, v, new_radius)
            self.previous_vector = v.copy()
            self.previous_yaw_rate = out.yaw_rate_rps if math.isfinite(out.yaw_rate_rps) else None
            self.previous = float(v[0])
            self._previous_frame = frame.index
            self._reference_radius = new_radius
        return inlier_all if n_used >= 2 else None
