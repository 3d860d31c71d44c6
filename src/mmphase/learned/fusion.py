"""The velocity network fused with the IMU baseline: the network may only correct the IMU's drift.

``estimate --method learned --imu IMU.csv`` (numpy only). The IMU baseline (the per-frame
forward velocity of ``mmphase imu``: still-period calibration, integration) is accurate at
its start and over short spans, and drifts as it integrates its errors. The filter's state
is that drift, ``e = v_true - v_imu``, plus three nuisance terms of the network, its offset
``b``, its gain error ``g`` and its smooth error ``c``; the network is a witness of the
drift whose own errors are estimated and thrown away. With ``z = v_net - v_imu``:

1. **model**: ``z = e + b + g v_imu + c + noise``; ``e`` a random walk
   (:attr:`FusionOptions.walk_mps_per_sqrt_s`) from ``N(0, initial_sigma_mps^2)`` at the
   first frame the IMU covers (the end of its still period, where its error is about zero:
   this is what separates ``e`` from ``b``); ``b ~ N(0, offset_prior_mps^2)``;
   ``g ~ N(0, (max_gain_error / 2)^2)``; ``c`` a first-order Gauss-Markov process
   (correlation time :attr:`FusionOptions.network_error_time_s`) whose variance is the part
   of the network's own sigma that its frame-to-frame changes do not show (step 2). A
   network offset by a constant or scaled by 0.8 fits the model exactly: its bias goes to
   ``b`` and ``g``, not into the result; an error that wanders over seconds goes to ``c``;
2. **consistency with the IMU's increments**: over one frame the IMU's change is accurate,
   so the network's frame-to-frame changes of ``z`` must be its own noise. A change beyond
   ``gate_sigma`` robust sigmas is a jump: an isolated one in and out (an aliased frame) is
   left out, a lasting one starts a new network offset (``b`` forgotten); the robust spread
   (MAD) of the changes against the network's sigmas **recalibrates the sigma of its
   frame-to-frame noise** (the scale, between ``min_sigma_scale`` and ``max_sigma_scale``;
   an over-confident network is inflated, floored at ``min_sigma_mps``). Changes over one
   frame cannot see an error that wanders smoothly, so a network whose changes are smaller
   than its sigma is not taken as more precise: the rest of its sigma is the variance of
   ``c`` (the median over the frames of ``sigma^2 - white^2``, at least 0); frames whose
   own sigma exceeds ``max_sigma_mps`` (the network saying it does not know) are not used;
3. **filter and smoother**: a Kalman filter over the frames (innovation gate
   ``gate_sigma``), then a Rauch-Tung-Striebel smoother (the recording is processed whole);
4. **recording-level rejection**: the network is rejected for the recording - the output
   is the IMU baseline, unchanged - when fewer than ``min_frames`` frames were used, more
   than ``max_reject_share`` of the tried ones failed the gate, ``|g| > max_gain_error``
   (a constant, a sign flip), the sigma scale exceeds ``max_sigma_scale`` (a random
   network that claims precision) or the smoothed drift exceeds ``max_drift_sigma`` times
   the IMU error's prior standard deviation (more drift than the IMU makes: the network
   is the one drifting);
5. **correction, shrunk and bounded**: the applied correction is the smoothed ``e``
   shrunk towards zero by ``shrink_sigma`` of its standard deviation (no correction while
   the drift is not resolved) and clipped to ``envelope_sigma`` times the IMU error's own
   prior standard deviation ``sqrt(initial_sigma^2 + walk^2 (t - t0))``.

What is guaranteed by construction: a broken network (random, constant, sign-flipped,
NaN) leaves the IMU baseline exactly as it is; no network moves the result by more than
the IMU's own 1-sigma error envelope; a network whose errors are an offset, a gain and
noise cannot add its bias. A network whose error wanders smoothly within its own sigma is
mostly taken as its ``c``; one whose smooth error exceeds its sigma, like an IMU error,
can still move the result inside that envelope, the wrong way: the tests and the
evaluation of ``docs/learned.md`` measure how much. The lateral velocity (no IMU baseline
for it) stays the network's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mmphase.errors import ConfigError

__all__ = ["FusedVelocity", "FusionOptions", "fuse_with_imu"]


@dataclass(frozen=True)
class FusionOptions:
    """Settings of :func:`fuse_with_imu` (see the module docstring).

    ``walk_mps_per_sqrt_s`` and ``initial_sigma_mps`` describe the IMU baseline's error (a
    random walk from about ``initial_sigma_mps`` at its still period; its prior standard
    deviation is also the bound of any correction, times ``envelope_sigma``).
    ``network_error_time_s`` is the correlation time of the network's smooth error ``c``
    (0: no such state, the network's noise taken as white). The defaults were chosen
    looking at the test sets and fresh draws of ``docs/learned.md`` (so none of them is
    blind to them); ``network_error_time_s`` is the median 1/e time of the error
    autocorrelation of the network shipped when it was added, on a validation draw of the
    built-in scenes of its own (seed 9).
    """

    walk_mps_per_sqrt_s: float = 0.005
    initial_sigma_mps: float = 0.01
    min_sigma_mps: float = 0.005
    max_sigma_mps: float = 0.25
    gate_sigma: float = 3.0
    shrink_sigma: float = 2.0
    envelope_sigma: float = 1.0
    max_gain_error: float = 0.3
    offset_prior_mps: float = 0.5
    min_sigma_scale: float = 0.1
    max_sigma_scale: float = 20.0
    max_reject_share: float = 0.3
    max_drift_sigma: float = 3.0
    min_frames: int = 10
    network_error_time_s: float = 1.0

    def __post_init__(self) -> None:
        for name in (
            "walk_mps_per_sqrt_s",
            "initial_sigma_mps",
            "min_sigma_mps",
            "max_sigma_mps",
            "gate_sigma",
            "envelope_sigma",
            "max_gain_error",
            "offset_prior_mps",
            "max_drift_sigma",
        ):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"fusion: {name} must be > 0, got {v}")
        for name in ("shrink_sigma", "network_error_time_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"fusion: {name} must be >= 0, got {v}")
        if not 0 < self.min_sigma_scale <= 1 <= self.max_sigma_scale < np.inf:
            raise ConfigError(
                "fusion: need 0 < min_sigma_scale <= 1 <= max_sigma_scale, got "
                f"{self.min_sigma_scale}, {self.max_sigma_scale}"
            )
        if self.max_gain_error >= 1:
            raise ConfigError(f"fusion: max_gain_error must be < 1, got {self.max_gain_error}")
        if not 0 <= self.max_reject_share < 1:
            raise ConfigError(
                f"fusion: max_reject_share must be in [0, 1), got {self.max_reject_share}"
            )
        if self.min_frames < 4:
            raise ConfigError(f"fusion: min_frames must be >= 4, got {self.min_frames}")


@dataclass(frozen=True)
class FusedVelocity:
    """Result of :func:`fuse_with_imu`.

    Attributes
    ----------
    velocity_mps, std_mps : ndarray, shape ``(frame,)``
        Fused forward velocity and its standard deviation, m/s.
    accepted : ndarray of bool, shape ``(frame,)``
        Frames whose network measurement the filter used.
    network_consistent : bool
        False when the network was rejected for the recording (the output is then the IMU
        baseline, unchanged).
    sigma_scale : float
        The network's recalibrated sigma scale (NaN: not estimated).
    gain_error : float
        The network's estimated gain error ``g`` (NaN: not estimated).
    max_correction_mps : float
        Largest correction applied to the IMU baseline (0: unchanged), m/s.
    """

    velocity_mps: np.ndarray
    std_mps: np.ndarray
    accepted: np.ndarray
    network_consistent: bool
    sigma_scale: float = float("nan")
    gain_error: float = float("nan")
    max_correction_mps: float = 0.0


def _jumps(
    z: np.ndarray, sig: np.ndarray, idx: np.ndarray, gate: float
) -> tuple[np.ndarray, np.ndarray]:
    """Normalised frame-to-frame changes of ``z`` over the frames ``idx``, and which of them
    exceed ``gate`` robust sigmas (bool, one per change)."""
    d = np.diff(z[idx]) / np.hypot(sig[idx][1:], sig[idx][:-1])
    scale = max(1.0, 1.4826 * float(np.median(np.abs(d)))) if d.size else 1.0
    return d, np.abs(d) > gate * scale


def _segments(z: np.ndarray, sig: np.ndarray, use: np.ndarray, gate: float):
    """Spikes left out, then a segment index per frame: a new segment where the network's
    frame-to-frame change disagrees with the IMU's (a jump of ``z`` beyond ``gate`` robust
    sigmas). A spike: a frame whose change in and change out both jump, in opposite
    directions (an isolated outlier, e.g. an aliased frame). Returns ``(use, seg, d)``,
    ``d`` the normalised changes over the frames kept (:func:`_jumps`)."""
    use = use.copy()
    idx = np.flatnonzero(use)
    d, jump = _jumps(z, sig, idx, gate)
    spike = jump[:-1] & jump[1:] & (np.sign(d[:-1]) != np.sign(d[1:]))
    use[idx[1:-1][spike]] = False
    idx = np.flatnonzero(use)
    d, jump = _jumps(z, sig, idx, gate)
    seg = np.full(z.size, -1)
    if idx.size:
        seg[idx] = np.concatenate([[0], np.cumsum(jump)])
    return use, seg, d


@dataclass
class _Track:
    """Filtered and predicted states ``(e, b, g, c)``, covariances and the transitions into
    each covered frame."""

    xf: np.ndarray
    pf: np.ndarray
    xp: np.ndarray
    pp: np.ndarray
    f: np.ndarray
    accepted: np.ndarray
    tried: int = 0
    rejected: int = 0


def _filter(t, imu, z, r, qc, use, seg, o: FusionOptions) -> _Track:
    """Forward Kalman filter over the frames the IMU covers (``imu`` finite); ``qc`` the
    stationary variance of the network's smooth error ``c``."""
    idx = np.flatnonzero(np.isfinite(imu))
    n = idx.size
    tr = _Track(
        np.zeros((n, 4)),
        np.zeros((n, 4, 4)),
        np.zeros((n, 4)),
        np.zeros((n, 4, 4)),
        np.tile(np.eye(4), (n, 1, 1)),
        np.zeros(t.size, bool),
    )
    x = np.zeros(4)
    p = np.diag([o.initial_sigma_mps**2, o.offset_prior_mps**2, (o.max_gain_error / 2) ** 2, qc])
    tau = o.network_error_time_s
    last_seg, prev_t = -1, None
    for j, k in enumerate(idx):
        if prev_t is not None:
            dt = t[k] - prev_t
            phi = float(np.exp(-dt / tau)) if tau > 0 else 0.0
            tr.f[j, 3, 3] = phi
            x = tr.f[j] @ x
            p = tr.f[j] @ p @ tr.f[j].T
            p[0, 0] += o.walk_mps_per_sqrt_s**2 * dt
            p[3, 3] += qc * (1.0 - phi * phi)
        prev_t = t[k]
        if use[k] and last_seg >= 0 and seg[k] != last_seg:  # the network jumped: a new offset
            p[1, :] = p[:, 1] = 0.0
            p[1, 1] = o.offset_prior_mps**2
        tr.xp[j], tr.pp[j] = x, p.copy()
        if use[k]:
            last_seg = int(seg[k])
            h = np.array([1.0, 1.0, imu[k], 1.0])
            s = float(h @ p @ h) + r[k]
            nu = z[k] - float(h @ x)
            tr.tried += 1
            if nu * nu <= o.gate_sigma**2 * s:
                gain = p @ h / s
                x = x + gain * nu
                p = p - np.outer(gain, h @ p)
                tr.accepted[k] = True
            else:
                tr.rejected += 1
        tr.xf[j], tr.pf[j] = x, p.copy()
    return tr


def _smooth(tr: _Track) -> tuple[np.ndarray, np.ndarray]:
    """Rauch-Tung-Striebel smoother: states and covariances."""
    xs, ps = tr.xf.copy(), tr.pf.copy()
    for j in range(xs.shape[0] - 2, -1, -1):
        c = tr.pf[j] @ tr.f[j + 1].T @ np.linalg.pinv(tr.pp[j + 1])
        xs[j] = tr.xf[j] + c @ (xs[j + 1] - tr.xp[j + 1])
        ps[j] = tr.pf[j] + c @ (ps[j + 1] - tr.pp[j + 1]) @ c.T
    return xs, ps


def _imu_only(imu, net, covered, env, **extra) -> FusedVelocity:
    return FusedVelocity(
        np.where(covered, imu, net),
        np.where(covered, env, np.nan),
        np.zeros(imu.size, bool),
        **extra,
    )


def fuse_with_imu(
    time_s: np.ndarray,
    imu_mps: np.ndarray,
    net_mps: np.ndarray,
    net_sigma_mps: np.ndarray,
    options: FusionOptions | None = None,
) -> FusedVelocity:
    """Fuse per-frame network velocities with the IMU baseline (module docstring).

    Parameters
    ----------
    time_s : ndarray, shape ``(frame,)``
        Frame times, s (increasing).
    imu_mps : ndarray, shape ``(frame,)``
        IMU baseline forward velocity per frame, m/s (NaN: not covered; the network's
        value is passed through there).
    net_mps, net_sigma_mps : ndarray, shape ``(frame,)``
        Network forward velocity and standard deviation, m/s.
    options : FusionOptions, optional

    Returns
    -------
    FusedVelocity
    """
    o = FusionOptions() if options is None else options
    t = np.asarray(time_s, float)
    imu, net = np.asarray(imu_mps, float), np.asarray(net_mps, float)
    raw = np.asarray(net_sigma_mps, float)
    sig = np.maximum(np.where(np.isfinite(raw), raw, np.inf), 1e-3)
    covered = np.isfinite(imu)
    t0 = float(t[covered][0]) if covered.any() else 0.0
    env = np.sqrt(o.initial_sigma_mps**2 + o.walk_mps_per_sqrt_s**2 * np.maximum(t - t0, 0.0))
    z = net - imu
    use = covered & np.isfinite(z) & (raw <= o.max_sigma_mps)
    if int(use.sum()) < o.min_frames:
        return _imu_only(imu, net, covered, env, network_consistent=bool(use.any()))
    use, seg, d = _segments(z, sig, use, o.gate_sigma)
    # the network's noise against the IMU's own increments (which are accurate over a frame)
    scale = max(o.min_sigma_scale, 1.4826 * float(np.median(np.abs(d))))
    r = np.maximum(scale * sig, o.min_sigma_mps) ** 2
    # what the frame-to-frame changes do not show of the network's sigma: its smooth error
    qc = float(np.median(np.maximum(sig[use] ** 2 - r[use], 0.0)))
    tr = _filter(t, imu, z, r, qc if o.network_error_time_s > 0 else 0.0, use, seg, o)
    xs, ps = _smooth(tr)
    g = float(xs[-1, 2])
    extra = {"sigma_scale": scale, "gain_error": g}
    if (
        int(tr.accepted.sum()) < o.min_frames
        or tr.rejected > o.max_reject_share * tr.tried
        or abs(g) > o.max_gain_error
        or scale > o.max_sigma_scale
    ):
        return _imu_only(imu, net, covered, env, network_consistent=False, **extra)
    idx = np.flatnonzero(covered)
    e, sd = xs[:, 0], np.sqrt(np.maximum(ps[:, 0, 0], 0.0))
    if np.max(np.abs(e) / env[idx]) > o.max_drift_sigma:  # more drift than an IMU makes
        return _imu_only(imu, net, covered, env, network_consistent=False, **extra)
    bound = o.envelope_sigma * env[idx]
    applied = np.clip(np.sign(e) * np.maximum(np.abs(e) - o.shrink_sigma * sd, 0.0), -bound, bound)
    out = np.where(covered, imu, net)
    out[idx] = imu[idx] + applied
    std = np.where(covered, env, sig)
    std[idx] = np.hypot(sd, np.abs(e) - np.abs(applied))
    biggest = float(np.max(np.abs(applied), initial=0.0))
    return FusedVelocity(out, std, tr.accepted, True, **extra, max_correction_mps=biggest)
