"""Motion models and fusion of the per-reflector measurements."""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mmphase.radar.mount import Mount
from mmphase.velocity import dsp, kernels
from mmphase.velocity.options import FusionOptions, VectorFitOptions

FUSION_DEFAULTS = FusionOptions()
"""The default options of :func:`fuse_velocities`."""

VECTOR_FIT_DEFAULTS = VectorFitOptions()
"""The default options of :func:`fit_velocity_vector`."""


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


@dataclass(frozen=True, eq=False)
class Votes:
    """How much say each reflector has in a consensus (every array ``(k,)``, optional).

    Attributes
    ----------
    prior_weight : ndarray
        Trust from its history (0..1), e.g. a track's past agreement; default 1. Breaks
        ties only.
    quality : ndarray
        Trust from this frame's data (0..1, e.g. array and slow-time coherence); default 1.
    share : ndarray
        Peaks that belong to the same object (adjacent bins, same radial velocity and
        direction): they share one vote.
    stationary : ndarray of bool
        Radial velocity indistinguishable from zero (half a vote).
    """

    prior_weight: np.ndarray | None = None
    quality: np.ndarray | None = None
    share: np.ndarray | None = None
    stationary: np.ndarray | None = None

    def weights(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """``(prior, vote)`` of ``k`` reflectors (:func:`_reflector_weights`)."""
        return _reflector_weights(k, self.prior_weight, self.quality, self.share, self.stationary)


NO_VOTES = Votes()
"""Every reflector with a full vote."""


@dataclass(frozen=True, eq=False)
class Returns:
    """Per-reflector measurements of a vector fit (every array ``(k,)``).

    Attributes
    ----------
    radial_velocity, radial_sigma : ndarray
        Radial velocities (positive receding) and their standard errors, m/s.
    az_deg, el_deg : ndarray
        Azimuth (positive right, as the angle estimator reports it) and elevation, deg.
    az_sigma_rad : ndarray
        Standard error of the azimuth, radians.
    el_sigma_rad : ndarray, optional
        Standard error of the elevation, radians (None: not measured).
    """

    radial_velocity: np.ndarray
    radial_sigma: np.ndarray
    az_deg: np.ndarray
    el_deg: np.ndarray
    az_sigma_rad: np.ndarray
    el_sigma_rad: np.ndarray | None = None


def _reflector_weights(
    k: int,
    prior_weight: np.ndarray | None,
    quality: np.ndarray | None,
    share: np.ndarray | None,
    stationary: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-reflector prior and vote weights of :func:`fuse_velocities` and
    :func:`fit_velocity_vector`.

    Parameters
    ----------
    k : int
        Number of reflectors.
    prior_weight, quality : ndarray, shape ``(k,)``, optional
        In ``[0, 1]`` (clipped; NaN counts as 0.5 and 1); default all 1.
    share : ndarray, shape ``(k,)``, optional
        Reflectors sharing the measurement; the vote is divided by it (at least 1).
    stationary : ndarray of bool, shape ``(k,)``, optional
        True halves the vote.

    Returns
    -------
    prior, vote : ndarray, shape ``(k,)``
    """
    prior = np.ones(k) if prior_weight is None else np.asarray(prior_weight, dtype=np.float64)
    prior = np.clip(np.where(np.isnan(prior), 0.5, prior), 0.0, 1.0)
    qual = np.ones(k) if quality is None else np.asarray(quality, dtype=np.float64)
    qual = np.clip(np.where(np.isnan(qual), 1.0, qual), 0.0, 1.0)
    # a fair reflector (quality >= 0.5) keeps most of its vote; a poor one (noise, a bin
    # of many scatterers) loses it
    q = (0.85 + 0.15 * qual) * np.minimum(1.0, 2.0 * qual)
    if share is not None:
        q = q / np.maximum(np.asarray(share, dtype=np.float64), 1.0)
    if stationary is not None:
        q = np.where(np.asarray(stationary, dtype=bool), 0.5 * q, q)
    return prior, q


def fuse_velocities(
    v: np.ndarray,
    sigma: np.ndarray,
    *,
    votes: Votes = NO_VOTES,
    previous: float | None = None,
    options: FusionOptions = FUSION_DEFAULTS,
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
    votes : Votes
        Each reflector's say (history, quality, shared object, stationary).
    previous : float, optional
        Fused velocity of the previous frame, m/s.
    options : FusionOptions
        The gates, bonuses and tolerances of the vote.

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
    prior, q = votes.weights(k)
    fast = kernels.compiled()
    cols = None if fast is None else kernels.columns(k, v, s, prior, q)
    if cols is not None and all(np.isfinite(x).all() for x in cols):
        return _fuse_compiled(fast, cols[:2], cols[2:], previous, options)
    k_sigma, abs_tol_mps, rel_tol = options.k_sigma, options.abs_tol_mps, options.rel_tol

    def tolerance(center: float, si: np.ndarray, sj: np.ndarray | float) -> np.ndarray:
        return np.maximum(k_sigma * np.sqrt(si**2 + sj**2), abs_tol_mps + rel_tol * abs(center))

    # reflector j supports the proposal of reflector i within its own error (combined
    # with the smaller of the two): an imprecise proposal cannot gather reflectors that
    # disagree with each other
    tol = tolerance(_median(v), s[None, :], np.minimum(s[:, None], s[None, :]))
    close = np.abs(v[:, None] - v[None, :]) <= tol
    # an imprecise reflector carries little information: its vote shrinks
    q = q / (1.0 + (s / options.precision_mps) ** 2)
    support = close.astype(float) @ q
    support = support + options.prior_bonus * (close.astype(float) @ prior) / close.sum(axis=1)
    if previous is not None and np.isfinite(previous):
        near = np.abs(v - previous) <= options.previous_gate_mps
        support = support + options.previous_bonus * near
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


def _fuse_compiled(
    fast: Any,
    measured: tuple[np.ndarray, ...],
    votes: tuple[np.ndarray, ...],
    previous: float | None,
    options: FusionOptions,
) -> tuple[float, float, np.ndarray]:
    """:func:`fuse_velocities` of finite inputs on the numba kernel
    (:func:`mmphase.velocity.compiled_fusion.fuse_forward`)."""
    o = options
    center, std, inlier = fast.fuse_forward(
        *measured,
        *votes,
        (
            *(float(x) for x in (o.k_sigma, o.abs_tol_mps, o.rel_tol, o.precision_mps)),
            float(o.prior_bonus),
            math.nan if previous is None else float(previous),
            previous is not None,
            float(o.previous_gate_mps),
            float(o.previous_bonus),
        ),
    )
    return float(center), float(std), inlier


# ====================================================================== vector motion
def line_of_sight(az_deg: np.ndarray, el_deg: np.ndarray, dims: int = 2) -> np.ndarray:
    """Unit line of sight of each reflector in the radar frame (REP 103).

    Parameters
    ----------
    az_deg : ndarray, shape ``(k,)``
        Azimuth as the angle estimator reports it: positive to the *right* of boresight.
    el_deg : ndarray, shape ``(k,)``
        Elevation, positive up.
    dims : {2, 3}
        2: the ``(x, y)`` components (the elevation still shortens them), 3: ``(x, y, z)``.

    Returns
    -------
    ndarray, shape ``(k, dims)``
        ``x`` forward, ``y`` left, ``z`` up.

    Examples
    --------
    >>> line_of_sight(np.array([30.0]), np.array([0.0])).round(3).tolist()
    [[0.866, -0.5]]
    """
    az = np.radians(np.asarray(az_deg, dtype=np.float64))
    el = np.radians(np.asarray(el_deg, dtype=np.float64))
    ce = np.cos(el)
    out = np.empty((*np.broadcast_shapes(az.shape, el.shape), 3 if dims == 3 else 2))
    np.multiply(np.cos(az), ce, out=out[..., 0])
    np.multiply(np.negative(np.sin(az)), ce, out=out[..., 1])
    if dims == 3:
        np.sin(el, out=out[..., 2])
    return out


def angle_velocity_sigma(
    velocity: np.ndarray,
    az_deg: np.ndarray,
    el_deg: np.ndarray,
    az_sigma_rad: np.ndarray,
    el_sigma_rad: np.ndarray | None = None,
) -> np.ndarray:
    """Radial-velocity error that each reflector's angle error causes at ``velocity``.

    The predicted radial velocity ``-u(az, el) . v`` moves by ``|du/daz . v| sigma_az``
    (and the same in elevation for a 3-D velocity) when the angle is off.

    Parameters
    ----------
    velocity : ndarray, shape ``(dims,)`` or ``(h, dims)``
        Radar velocity in the radar frame (REP 103), m/s; several at once as rows.
    az_deg, el_deg : ndarray, shape ``(k,)``
        Azimuth (positive right, as estimated) and elevation, degrees.
    az_sigma_rad, el_sigma_rad : ndarray, shape ``(k,)``
        Standard errors of azimuth and elevation, radians.

    Returns
    -------
    ndarray, shape ``(k,)`` or ``(h, k)``
        m/s.
    """
    return _AngleSensitivity(az_deg, el_deg, az_sigma_rad, el_sigma_rad)(velocity)


class _AngleSensitivity:
    """:func:`angle_velocity_sigma` with the reflectors' trigonometry computed once, for
    evaluation at many velocities (the same arithmetic, so the same values)."""

    def __init__(
        self,
        az_deg: np.ndarray,
        el_deg: np.ndarray,
        az_sigma_rad: np.ndarray,
        el_sigma_rad: np.ndarray | None,
    ) -> None:
        az = np.radians(np.asarray(az_deg, dtype=np.float64))
        el = np.radians(np.asarray(el_deg, dtype=np.float64))
        ce, se = np.cos(el), np.sin(el)
        sa, ca = np.sin(az), np.cos(az)
        # d(-u . v)/d(az) = ax vx - ay vy, d/d(el) = ex vx + ey vy + ce vz
        self.ax, self.ay = -sa * ce, ca * ce
        self.ex, self.ey, self.ce = -ca * se, sa * se, ce
        self.s_az = np.asarray(az_sigma_rad, dtype=np.float64)
        self.s_el = None if el_sigma_rad is None else np.asarray(el_sigma_rad, dtype=np.float64)

    def __call__(self, velocity: np.ndarray) -> np.ndarray:
        v = np.asarray(velocity, dtype=np.float64)
        vx, vy = v[..., 0, None], v[..., 1, None]
        d_az = self.ax * vx - self.ay * vy
        out = (d_az * self.s_az) ** 2
        if v.shape[-1] == 3 and self.s_el is not None:
            d_el = self.ex * vx + self.ey * vy + self.ce * v[..., 2, None]
            out = out + (d_el * self.s_el) ** 2
        return np.sqrt(out)


@dataclass(frozen=True)
class VectorFit:
    """A robust fit of the radar's velocity vector to per-reflector radial velocities.

    Attributes
    ----------
    velocity : ndarray, shape ``(dims,)``
        ``(vx, vy[, vz])`` in the radar frame (REP 103), m/s; NaN when no fit.
    covariance : ndarray, shape ``(dims, dims)``
        m^2/s^2.
    inlier : ndarray of bool, shape ``(k,)``
        Reflectors the fit used.
    observable : bool
        The reflectors' directions span the velocity's dimensions (otherwise the weak
        prior decides the unobserved direction and the covariance says so).
    sensitivity : ndarray, shape ``(dims, k)``, optional
        ``d velocity / d radial_velocity`` of the final weighted solve (zero columns for
        reflectors not used): how an error common to the frame's radial velocities
        moves the velocity.
    """

    velocity: np.ndarray
    covariance: np.ndarray
    inlier: np.ndarray
    observable: bool
    sensitivity: np.ndarray | None = None


@functools.lru_cache(maxsize=64)
def _combinations(k: int, p: int) -> np.ndarray:
    """Every ``p``-subset of ``range(k)``, ``(c, p)`` (read-only, cached)."""
    out = np.array(list(itertools.combinations(range(k), p)), dtype=np.intp)
    out.flags.writeable = False
    return out


def _hypotheses(a: np.ndarray, b: np.ndarray, v0: np.ndarray) -> np.ndarray:
    """Candidate velocities: the exact solution of every ``dims``-subset of the rows of
    ``a v = b`` (well conditioned ones), the closest point to ``v0`` on each row's
    constraint, and ``v0`` itself. Returns ``(h, dims)``."""
    k, p = a.shape
    out = [v0[None, :]]
    # one reflector: the velocity nearest the prior that explains it
    nrm = np.maximum((a * a).sum(axis=1), 1e-12)
    out.append(v0[None, :] + a * ((b - a @ v0) / nrm)[:, None])
    if k >= p:
        combos = _combinations(k, p)
        m = a[combos]  # (c, p, p)
        det = np.linalg.det(m)
        good = np.abs(det) > 0.05 ** (p - 1)
        if good.any():
            sol = np.linalg.solve(m[good], b[combos[good]][..., None])[..., 0]
            out.append(sol)
    return np.concatenate(out, axis=0)


def fit_velocity_vector(
    returns: Returns,
    *,
    dims: int = 2,
    votes: Votes = NO_VOTES,
    previous: np.ndarray | None = None,
    vote_only: np.ndarray | None = None,
    options: VectorFitOptions = VECTOR_FIT_DEFAULTS,
) -> VectorFit:
    """Robust weighted least-squares velocity vector of the radar from static reflectors.

    A static reflector in direction ``u`` (unit, radar frame) has the radial velocity
    ``v_r = -u . v``. Stage one is a consensus like :func:`fuse_velocities` (one
    reflector, one vote): every exact solution of ``dims`` reflectors (and each single
    reflector's solution nearest the previous velocity) is a proposal; a reflector
    supports a proposal when its residual is within ``k_sigma`` of its error at that
    velocity (radial-velocity error and the angle error mapped to radial velocity,
    :func:`angle_velocity_sigma`). The best supported proposal's supporters are then
    fitted by weighted least squares, the errors re-evaluated at the new velocity and
    the inliers re-selected (three passes). A weak prior (``prior_sigma_mps`` about the
    previous velocity, else zero) keeps directions the reflectors do not observe
    defined; the covariance is scaled up by the residuals' chi-square when they scatter
    more than their errors say.

    Parameters
    ----------
    returns : Returns
        The ``k`` reflectors' radial velocities, directions and their errors.
    dims : {2, 3}
        ``(vx, vy)`` or ``(vx, vy, vz)``.
    votes : Votes
        As in :func:`fuse_velocities`.
    previous : ndarray, shape ``(dims,)``, optional
        Previous frame's velocity (tie-break bonus and prior centre).
    vote_only : ndarray of bool, shape ``(k,)``, optional
        Reflectors that take part in the consensus (propose and support velocities) but
        enter the least-squares fit (and ``inlier``) only when fewer than ``dims`` other
        informative reflectors (error below ``uninformative_mps``) support the winning
        proposal: returns beyond the field of view that check the motion.
    options : VectorFitOptions
        The consensus tolerances (:class:`FusionOptions`), the weak prior's
        ``prior_sigma_mps`` and ``uninformative_mps`` (supporters with a larger
        radial-velocity error are left out of the fit while two others remain).

    Returns
    -------
    VectorFit

    Examples
    --------
    >>> az = np.array([-40.0, -10.0, 20.0, 50.0, 5.0])
    >>> u = line_of_sight(az, np.zeros(5))
    >>> vr = -u @ np.array([0.3, 0.1])
    >>> vr[4] = 0.8  # a walker
    >>> obs = Returns(vr, np.full(5, 1e-3), az, np.zeros(5), np.full(5, 1e-3))
    >>> f = fit_velocity_vector(obs)
    >>> f.velocity.round(4).tolist(), f.inlier.tolist()
    ([0.3, 0.1], [True, True, True, True, False])
    """
    vr = np.asarray(returns.radial_velocity, dtype=np.float64).reshape(-1)
    k = vr.size
    p = int(dims)
    if k == 0:
        return _no_fit(p, k)
    prior, q = votes.weights(k)
    prev = None
    if previous is not None and np.all(np.isfinite(previous)):
        prev = np.asarray(previous, dtype=np.float64).reshape(p)
    fit_rows = np.ones(k, dtype=bool) if vote_only is None else ~np.asarray(vote_only, dtype=bool)
    fast = kernels.compiled()
    votes_k = None if fast is None or fit_rows.shape != (k,) else kernels.columns(k, prior, q)
    if votes_k is not None and np.isfinite(votes_k[0]).all() and np.isfinite(votes_k[1]).all():
        model_k = _model_compiled(fast, returns, vr, p)
        if model_k is not None:
            return _fit_compiled(fast, model_k, votes_k, prev, fit_rows, options)
    model = _RadialModel(returns, vr, p)
    found = _consensus(model, (prior, q), prev, fit_rows, options)
    if found is None:
        return _no_fit(p, k)
    return _least_squares(model, q, prev, found, options)


def _model_compiled(fast: Any, returns: Returns, vr: np.ndarray, p: int) -> Any:
    """``_RadialModel`` of ``returns`` on the numba kernel
    (:func:`mmphase.velocity.compiled_vector.radial_model`): ``(vr, a, s_vr2,
    sensitivities)``; None when a field is not a ``(k,)`` array or a value is not finite
    (the numpy path's NaN fit: the kernel's LAPACK would raise)."""
    s_el = returns.el_sigma_rad
    cols = kernels.columns(
        vr.size,
        vr,
        returns.radial_sigma,
        returns.az_deg,
        returns.el_deg,
        returns.az_sigma_rad,
        np.zeros(vr.size) if s_el is None else s_el,
    )
    if cols is None:
        return None
    finite, a, s_vr2, sens = fast.radial_model(
        cols[0], cols[1], cols[2:5], cols[5], s_el is not None, p
    )
    return (cols[0], a, s_vr2, sens) if finite else None


def _fit_compiled(
    fast: Any,
    model: tuple[np.ndarray, np.ndarray, np.ndarray, tuple],
    votes: tuple[np.ndarray, ...],
    prev: np.ndarray | None,
    fit_rows: np.ndarray,
    options: VectorFitOptions,
) -> VectorFit:
    """:func:`fit_velocity_vector`'s consensus and least squares on the numba kernel
    (:func:`mmphase.velocity.compiled_vector.fit_vector`) of the model ``(vr, a, s_vr2,
    sensitivities)`` of :func:`_model_compiled`."""
    vr, a, s_vr2, sens = model
    k, p = a.shape
    f = options.fusion
    found, v, cov, inlier, observable, sensitivity = fast.fit_vector(
        (a, vr, s_vr2, sens, _combinations(k, p).reshape(-1, p)),
        votes,
        np.zeros(p) if prev is None else prev,
        prev is not None,
        np.ascontiguousarray(fit_rows, dtype=bool),
        (
            f.k_sigma,
            f.abs_tol_mps,
            f.rel_tol,
            f.precision_mps,
            f.prior_bonus,
            f.previous_bonus,
            f.previous_gate_mps,
            options.uninformative_mps,
            options.prior_sigma_mps,
        ),
    )
    if not found:
        return _no_fit(p, k)
    return VectorFit(v, cov, inlier, bool(observable), sensitivity)


def _no_fit(p: int, k: int) -> VectorFit:
    return VectorFit(np.full(p, np.nan), np.full((p, p), np.nan), np.zeros(k, bool), False)


class _RadialModel:
    """``v_r = a . v`` of the reflectors of one fit: the design rows ``a`` ``(k, p)``, the
    radial velocities and their errors at any velocity (radial error and the angle error
    mapped to radial velocity)."""

    def __init__(self, returns: Returns, vr: np.ndarray, p: int) -> None:
        self.p = p
        self.vr = vr
        s_vr = np.maximum(np.asarray(returns.radial_sigma, dtype=np.float64), 1e-6)
        az = np.asarray(returns.az_deg, dtype=np.float64)
        el = np.asarray(returns.el_deg, dtype=np.float64)
        s_az = np.asarray(returns.az_sigma_rad, dtype=np.float64)
        s_el = (
            None
            if returns.el_sigma_rad is None
            else np.asarray(returns.el_sigma_rad, dtype=np.float64)
        )
        self.a = -line_of_sight(az, el, p)  # v_r = a . v
        self._angle_sens = _AngleSensitivity(az, el, s_az, s_el)
        self.s_vr2 = s_vr**2

    def sigma_at(self, v: np.ndarray) -> np.ndarray:
        """``(h, k)`` radial-velocity errors at the proposals ``v`` ``(h, p)`` (``(k,)``
        at one velocity ``(p,)``)."""
        return np.sqrt(self.s_vr2 + self._angle_sens(v) ** 2)


def _tolerance(v: np.ndarray, sig: np.ndarray, options: FusionOptions) -> np.ndarray:
    """The consensus tolerance ``(h, k)`` at the proposals ``v`` ``(h, p)`` of errors
    ``sig`` ``(h, k)`` (``(k,)`` at one velocity ``(p,)``)."""
    speed = np.sqrt((v * v).sum(axis=-1))[..., None]
    return np.maximum(options.k_sigma * sig, options.abs_tol_mps + options.rel_tol * speed)


def _consensus(
    model: _RadialModel,
    weights: tuple[np.ndarray, np.ndarray],
    prev: np.ndarray | None,
    fit_rows: np.ndarray,
    options: VectorFitOptions,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """Stage one: the best supported exact solution; its velocity, the errors there, its
    supporters to fit and the rows that may enter the fit (None: no supporter)."""
    prior, q = weights
    f = options.fusion
    a, vr, p = model.a, model.vr, model.p
    v0 = prev if prev is not None else np.zeros(p)
    hyp = _hypotheses(a, vr, v0)
    hyp = hyp[np.all(np.isfinite(hyp), axis=1) & (np.linalg.norm(hyp, axis=1) < 50.0)]
    sig_h = model.sigma_at(hyp)
    resid = np.abs(hyp @ a.T - vr[None, :])  # (h, k)
    close = resid <= _tolerance(hyp, sig_h, f)
    weight = q[None, :] / (1.0 + (sig_h / f.precision_mps) ** 2)
    n_close = np.maximum(close.sum(axis=1), 1)
    support = (close * weight).sum(axis=1) + f.prior_bonus * (close @ prior) / n_close
    if prev is not None:
        support = support + f.previous_bonus * (
            np.linalg.norm(hyp - prev[None, :], axis=1) <= f.previous_gate_mps
        )
    spread = (close * resid).sum(axis=1) / n_close
    best = int(np.argmax(support - 1e-3 * spread / max(float(spread.max()), 1e-12)))
    if (close[best] & fit_rows & (sig_h[best] <= options.uninformative_mps)).sum() < p:
        # the reflectors in view cannot fix the motion alone: the returns beyond the
        # field of view that support it enter the fit (else the weak prior would)
        fit_rows = fit_rows | close[best]
    inlier = close[best] & fit_rows
    if not inlier.any():
        return None
    return hyp[best], sig_h[best], inlier, fit_rows


def _least_squares(
    model: _RadialModel,
    q: np.ndarray,
    prev: np.ndarray | None,
    found: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    options: VectorFitOptions,
) -> VectorFit:
    """Stage two: weighted least squares of the supporters with the weak prior, inliers
    re-selected at each new velocity (three passes); covariance scaled by the residuals'
    chi-square."""
    v, sig, inlier, fit_rows = found  # ``sig``: the errors at ``v``, kept up to date with it
    a, vr, p = model.a, model.vr, model.p
    v0 = prev if prev is not None else np.zeros(p)
    info0 = np.eye(p) / options.prior_sigma_mps**2
    prior_rhs = info0 @ v0
    a_t = a.T
    for _ in range(3):
        w = q * inlier / sig**2
        aw = a_t * w
        v = np.linalg.solve(info0 + aw @ a, prior_rhs + aw @ vr)
        sig = model.sigma_at(v)
        tol = _tolerance(v, sig, options.fusion)
        new = (np.abs(a @ v - vr) <= tol) & fit_rows
        if not new.any():
            break
        inlier = new
    # a reflector whose error is beyond ``uninformative_mps`` (a noise peak) carries no
    # weight at this precision: not counted as used while two informative ones remain
    informative = sig <= options.uninformative_mps
    if (inlier & informative).sum() >= 2:
        inlier = inlier & informative
    w = inlier / sig**2
    ai = a[inlier]
    info_data = (ai * w[inlier, None]).T @ ai
    info = info0 + info_data
    aw = a_t * w
    v = np.linalg.solve(info, prior_rhs + aw @ vr)
    n = int(inlier.sum())
    scale = 1.0
    if n > p:
        # residuals scattering more than their errors: the data's information shrinks
        # (the prior's does not)
        scale = max(1.0, float((w * (a @ v - vr) ** 2).sum()) / (n - p))
    cov = np.linalg.inv(info0 + info_data / scale)
    eig = np.linalg.eigvalsh(info_data) if n else np.zeros(p)
    observable = bool(eig.min() > 1.0 / options.prior_sigma_mps**2 * 100.0)
    sensitivity = np.linalg.solve(info, aw)
    return VectorFit(v, cov, inlier, observable, sensitivity)


def diff_drive_motion(
    velocity: np.ndarray, covariance: np.ndarray, mount: Mount
) -> tuple[float, float, np.ndarray]:
    """Platform speed and yaw rate of a wheeled (no side slip) platform from the radar's
    planar velocity.

    The radar sits at ``(fwd, left)`` m from the axle centre, its boresight turned by
    ``yaw`` (counter-clockwise) from the platform's forward axis. Its velocity in the
    platform frame is ``(V - omega left, omega fwd)`` (the axle centre moves along the
    forward axis only), and in the radar frame that rotated by ``-yaw``.

    Parameters
    ----------
    velocity : ndarray, shape ``(2,)`` or more
        Radar velocity ``(vx, vy, ...)`` in the radar frame, m/s.
    covariance : ndarray, shape ``(2, 2)`` or more
        Its covariance (the ``(x, y)`` block is used).
    mount : Mount

    Returns
    -------
    speed_mps : float
        Forward speed of the axle centre.
    yaw_rate_rps : float
        Counter-clockwise.
    covariance : ndarray, shape ``(2, 2)``
        Of ``(speed, yaw rate)``.

    Examples
    --------
    >>> m = Mount(forward_m=0.3)
    >>> s, w, c = diff_drive_motion(np.array([0.3, 0.15]), np.eye(2) * 1e-6, m)
    >>> round(s, 6), round(w, 6)
    (0.3, 0.5)
    """
    t = diff_drive_map(mount)  # (V, omega) = t @ (vx, vy)
    vw = t @ np.asarray(velocity, dtype=np.float64)[:2]
    cov = t @ np.asarray(covariance, dtype=np.float64)[:2, :2] @ t.T
    return float(vw[0]), float(vw[1]), cov


def diff_drive_map(mount: Mount) -> np.ndarray:
    """The linear map ``(vx, vy) -> (V, omega)`` of :func:`diff_drive_motion`.

    Parameters
    ----------
    mount : Mount

    Returns
    -------
    ndarray, shape ``(2, 2)``
        Row 0: ``d V / d(vx, vy)``; row 1: ``d omega / d(vx, vy)``, the yaw rate's
        gradient (``(0, 1 / fwd)`` for a forward mount).

    Examples
    --------
    >>> diff_drive_map(Mount(forward_m=0.25)).tolist()
    [[1.0, 0.0], [0.0, 4.0]]
    """
    fwd, left, yaw = mount.forward_m, mount.left_m, mount.yaw_rad
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s], [s, c]])  # radar frame -> platform frame
    # platform-frame radar velocity = m @ (V, omega)
    m = np.array([[1.0, -left], [0.0, fwd]])
    return np.linalg.solve(m, rot)


def common_angle_covariance(
    velocity: np.ndarray, covariance: np.ndarray, sigma_rad: float
) -> np.ndarray:
    """The covariance of a velocity fit with an unknown azimuth offset common to all
    reflectors added.

    An offset ``delta`` of every azimuth turns the fitted velocity about z by ``delta``:
    ``d(vx, vy) = delta (-vy, vx)`` to first order (``vz`` unchanged), so its variance
    ``sigma^2`` adds ``sigma^2 j j^T`` with ``j = (-vy, vx[, 0])``.

    Parameters
    ----------
    velocity : ndarray, shape ``(dims,)``
        m/s, radar frame.
    covariance : ndarray, shape ``(dims, dims)``
    sigma_rad : float
        Standard error of the common offset, radians.

    Returns
    -------
    ndarray, shape ``(dims, dims)``

    Examples
    --------
    >>> c = common_angle_covariance(np.array([0.3, 0.0]), np.zeros((2, 2)), 0.01)
    >>> round(float(np.sqrt(c[1, 1])), 6), float(c[0, 0])
    (0.003, 0.0)
    """
    cov = np.asarray(covariance, dtype=np.float64)
    if not sigma_rad > 0:
        return cov
    v = np.asarray(velocity, dtype=np.float64)
    j = np.zeros(v.size)
    j[0], j[1] = -v[1], v[0]
    return cov + sigma_rad**2 * np.outer(j, j)


def planar_elevation_covariance(
    fit: VectorFit, az_deg: np.ndarray, el_deg: np.ndarray, el_sigma_rad: np.ndarray
) -> np.ndarray:
    """The covariance of a planar velocity fit with the errors of the reflectors'
    elevations added.

    A planar fit models ``v_r = -cos(el) u_h . v`` with the elevation it was given (0
    when the array measures none) and weights the reflectors by their radial-velocity and
    azimuth errors only. An elevation error ``d`` of standard deviation ``s`` does two
    things. To first order it moves each modelled radial velocity by ``sin(el) d u_h . v``,
    independently per reflector (zero at ``el = 0``). To second order it shortens the
    line of sight whatever its sign: ``E[cos(el + d)] = cos(el) exp(-s^2 / 2)``, so every
    modelled radial velocity is too large in magnitude by ``(1 - exp(-s^2 / 2))`` of
    itself. Errors of one sign on every reflector of a frame are common mode: the
    residuals cannot see them, and they pass through the fit's sensitivity ``S`` as
    ``dv ~ -(s^2 / 2) v``, along the direction of travel. Added:
    ``S diag((sin(el) s u_h . v)^2) S^T + dv dv^T`` (the second, the mean square of the
    bias). The estimate itself is not changed.

    Parameters
    ----------
    fit : VectorFit
        A planar fit (``dims`` 2) with ``sensitivity``.
    az_deg, el_deg : ndarray, shape ``(k,)``
        The directions the fit used, degrees.
    el_sigma_rad : ndarray, shape ``(k,)``
        Standard error of each elevation, radians: the elevation estimate's, or for an
        array without elevation the spread of the scene's reflectors about the radar's
        horizontal plane.

    Returns
    -------
    ndarray, shape ``(2, 2)``

    Examples
    --------
    >>> az = np.array([-30.0, 0.0, 30.0])
    >>> vr = -line_of_sight(az, np.zeros(3)) @ np.array([0.3, 0.0])
    >>> f = fit_velocity_vector(Returns(vr, np.full(3, 1e-4), az, np.zeros(3), np.full(3, 1e-4)))
    >>> c = planar_elevation_covariance(f, az, np.zeros(3), np.full(3, np.radians(3.0)))
    >>> round(float(np.sqrt(c[0, 0] - f.covariance[0, 0])) * 1e3, 3)  # mm/s
    0.411
    """
    cov = np.asarray(fit.covariance, dtype=np.float64)
    if fit.velocity.size != 2 or fit.sensitivity is None or not np.all(np.isfinite(fit.velocity)):
        return cov
    s = dsp.finite_copy(np.asarray(el_sigma_rad, dtype=np.float64), posinf=0.0)
    el = np.radians(dsp.finite_copy(np.asarray(el_deg, dtype=np.float64)))
    a = -line_of_sight(az_deg, np.degrees(el), 2)
    along = a @ fit.velocity  # (k,): the modelled radial velocities, cos(el) u_h . v
    first = np.tan(el) * along * s  # d(cos(el) u_h . v) = -sin(el) d u_h . v
    bias = -np.expm1(-0.5 * s**2) * along  # |modelled| too large by this
    sens = fit.sensitivity
    dv = sens @ bias
    return cov + (sens * first**2) @ sens.T + np.outer(dv, dv)


def common_elevation_covariance(
    fit: VectorFit, az_deg: np.ndarray, el_deg: np.ndarray, sigma_rad: float
) -> np.ndarray:
    """The covariance of a velocity fit with an unknown elevation offset common to all
    reflectors added (a board's elevated channel row that no calibration could see).

    A phase offset of the raised row shifts ``w = sin(el)`` of every reflector by the
    same ``delta`` (:func:`mmphase.velocity.measure.elevation_offset_sigma`): each
    modelled radial velocity ``a_i(el_i) . v`` is wrong by
    ``(a_i(asin(sin(el_i) - delta)) - a_i(el_i)) . v``, and the fit passes that through its
    sensitivity. In 3-D it is mostly a tilt, ``dvz ~ -vx delta``; in a planar fit of
    measured elevations it is of second order near zero elevation. Propagated at
    ``delta = +-sin(sigma)`` and added as ``mean(dv dv^T)``.

    Parameters
    ----------
    fit : VectorFit
        With ``sensitivity``.
    az_deg, el_deg : ndarray, shape ``(k,)``
        The directions the fit used, degrees.
    sigma_rad : float
        Standard error of the common offset, radians of elevation at zero elevation.

    Returns
    -------
    ndarray, shape ``(dims, dims)``

    Examples
    --------
    >>> az, el = np.array([-30.0, 0.0, 30.0, 10.0]), np.array([-10.0, 10.0, 0.0, 20.0])
    >>> vr = -line_of_sight(az, el, 3) @ np.array([0.3, 0.0, 0.1])
    >>> obs = Returns(vr, np.full(4, 1e-4), az, el, np.full(4, 1e-4), np.full(4, 1e-4))
    >>> f = fit_velocity_vector(obs, dims=3)
    >>> c = common_elevation_covariance(f, az, el, 0.0063)
    >>> round(float(np.sqrt(c[2, 2] - f.covariance[2, 2])) * 1e3, 1)  # mm/s, ~ vx sigma
    2.1
    """
    cov = np.asarray(fit.covariance, dtype=np.float64)
    if not sigma_rad > 0 or fit.sensitivity is None or not np.all(np.isfinite(fit.velocity)):
        return cov
    p = fit.velocity.size
    az = np.asarray(az_deg, dtype=np.float64)
    el = np.radians(dsp.finite_copy(np.asarray(el_deg, dtype=np.float64)))
    a0 = -line_of_sight(az, np.degrees(el), p)
    extra = np.zeros((p, p))
    w = np.sin(el)
    for d in (math.sin(sigma_rad), -math.sin(sigma_rad)):
        a1 = -line_of_sight(az, np.degrees(np.arcsin(np.clip(w - d, -1.0, 1.0))), p)
        dv = fit.sensitivity @ ((a1 - a0) @ fit.velocity)
        extra += 0.5 * np.outer(dv, dv)
    return cov + extra


def angle_covariances(
    fit: VectorFit,
    az_deg: np.ndarray,
    el_deg: np.ndarray,
    el_sigma_rad: np.ndarray,
    common_sigma_rad: tuple[float, float],
) -> tuple[np.ndarray, np.ndarray]:
    """A finite vector fit's covariance with the errors of its directions added.

    Parameters
    ----------
    fit : VectorFit
        With a finite velocity.
    az_deg, el_deg : ndarray, shape ``(k,)``
        The directions the fit used, degrees.
    el_sigma_rad : ndarray, shape ``(k,)``
        Each elevation's error, radians (a planar fit's
        :func:`planar_elevation_covariance`).
    common_sigma_rad : (float, float)
        Errors of an elevation and of an azimuth offset common to every reflector,
        radians (:func:`common_elevation_covariance`, :func:`common_angle_covariance`).

    Returns
    -------
    planar, total : ndarray, shape ``(dims, dims)``
        The fit's covariance with the elevations' errors (a planar fit; the fit's own in
        3-D), and that with both common offsets added too.
    """
    el_common, az_common = common_sigma_rad
    sens = fit.sensitivity
    fast = kernels.compiled()
    cells = None
    if fast is not None and sens is not None and np.isfinite(sens).all():
        cells = kernels.columns(sens.shape[-1], az_deg, el_deg, el_sigma_rad)
    if fast is not None and cells is not None:
        return fast.fit_covariance(
            np.ascontiguousarray(fit.covariance, dtype=np.float64),
            np.ascontiguousarray(fit.velocity, dtype=np.float64),
            np.ascontiguousarray(sens, dtype=np.float64),
            cells[:2],
            cells[2],
            (float(el_common), float(az_common)),
        )
    planar = fit.covariance
    if fit.velocity.size == 2:
        planar = planar_elevation_covariance(fit, az_deg, el_deg, el_sigma_rad)
    with_planar = VectorFit(fit.velocity, planar, fit.inlier, fit.observable, sens)
    total = common_elevation_covariance(with_planar, az_deg, el_deg, el_common)
    return planar, common_angle_covariance(fit.velocity, total, az_common)
