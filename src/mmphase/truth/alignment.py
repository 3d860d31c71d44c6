"""Clock alignment of a truth against an estimate: the offset that makes their profiles match.

:func:`align_time_offset` finds the clock offset between radar and motion capture by
matching speed profiles: a robust mismatch minimised over a coarse then a fine grid of
offsets (a cross-correlation in the least-squares sense), then a bounded scalar
minimisation (Brent, golden-section steps) around the best, for sub-frame precision.
:func:`align_time_offset_axes` matches several axes (``vx``, ``vy``, ``vz``, yaw rate).
``time_offset_s`` is *added to radar times to get truth times*.

Examples
--------
>>> round(float(huber(np.array(0.02))), 6)
0.000166
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from mmphase.errors import ConfigError, DataError
from mmphase.truth.motion_capture import ForwardVelocity, FrameTruth

HUBER_DELTA_MPS = 0.02
"""Scale of the pseudo-Huber mismatch minimised in the fine alignment step, m/s."""


class FrameEstimateSeries(Protocol):
    """What the alignment reads of an estimate (e.g. an ``EstimateSeries``)."""

    @property
    def name(self) -> str: ...
    @property
    def frame(self) -> np.ndarray: ...
    @property
    def velocity_mps(self) -> np.ndarray: ...
    @property
    def source(self) -> str: ...


def finite_or_none(x: float | None) -> float | None:
    """``x`` as a float, None when it is None or not finite (a JSON null)."""
    return float(x) if x is not None and math.isfinite(x) else None


@dataclass(frozen=True, eq=False)
class Alignment:
    """How the radar and truth clocks were aligned.

    Attributes
    ----------
    time_offset_s : float
        Added to radar times to get truth times, s.
    mode : str
        ``"auto"``, ``"none"`` or ``"given"``.
    correlation : float
        Peak normalised correlation of the speed profiles (NaN unless auto).
    reference : str or None
        Estimate the truth was matched against.
    n_frames : int
        Frames used in the match.
    coarse_offset_s : float
        Grid peak before refinement.
    """

    time_offset_s: float
    mode: str
    correlation: float = math.nan
    reference: str | None = None
    n_frames: int = 0
    coarse_offset_s: float = math.nan

    def as_dict(self) -> dict[str, Any]:
        return {
            "time_offset_s": self.time_offset_s,
            "mode": self.mode,
            "correlation": finite_or_none(self.correlation),
            "reference": self.reference,
            "n_frames": self.n_frames,
            "coarse_offset_s": finite_or_none(self.coarse_offset_s),
        }


@dataclass(frozen=True)
class AlignOptions:
    """How :func:`align_time_offset_axes` searches for the offset.

    Attributes
    ----------
    search_s : (float, float) or None
        Offsets tried, s. Default: every offset that puts at least ``min_overlap`` of the
        estimate's frames inside the truth.
    coarse_step_s : float or None
        Grid step of the first pass, s; default: a quarter frame period (at most 50 ms, at
        least the truth's sample step).
    min_overlap : float
        Fraction of the estimated frames that must have truth at an offset, in [0, 1].
    require_variation : bool
        True: refuse when no axis varies, in the estimate or (at the offset found) in the
        truth. False: then match on every axis with data instead, as a flat profile gives
        the same truth at any offset in its span.
    """

    search_s: tuple[float, float] | None = None
    coarse_step_s: float | None = None
    min_overlap: float = 0.5
    require_variation: bool = True

    def __post_init__(self) -> None:
        if self.search_s is not None:  # an empty range is refused by the search itself
            lo, hi = (float(x) for x in self.search_s)
            object.__setattr__(self, "search_s", (lo, hi))
        if self.coarse_step_s is not None and not self.coarse_step_s > 0:
            raise ConfigError(f"coarse_step_s must be > 0, got {self.coarse_step_s}")
        if not 0 <= self.min_overlap <= 1:
            raise ConfigError(f"min_overlap must be in [0, 1], got {self.min_overlap}")


def _truth_span(truth: ForwardVelocity | FrameTruth) -> tuple[float, float]:
    t = truth.time_s
    return float(t[0]), float(t[-1])


def huber(err: np.ndarray) -> np.ndarray:
    """Pseudo-Huber loss of errors in m/s (quadratic below, linear above the scale)."""
    return HUBER_DELTA_MPS**2 * (np.sqrt(1 + (err / HUBER_DELTA_MPS) ** 2) - 1)


MISSING_PENALTY = float(huber(np.array(HUBER_DELTA_MPS)))
"""Loss charged for an estimated frame without truth at an offset (that of a 20 mm/s
error), so that offsets which push frames off the truth are not preferred for it."""


def scan_offsets(
    truth: ForwardVelocity | FrameTruth,
    starts: np.ndarray,
    est: np.ndarray,
    window: float,
    offsets: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mismatch, correlation and overlap of truth and estimate at each offset.

    Returns
    -------
    loss : ndarray, shape (offset,)
        Mean pseudo-Huber mismatch over the estimated frames (``MISSING_PENALTY`` for
        frames without truth there).
    r : ndarray, shape (offset,)
        Pearson correlation over the frames with truth.
    n : ndarray of int, shape (offset,)
        Frames with truth.
    """
    loss = np.empty(offsets.size)
    r = np.empty(offsets.size)
    n = np.empty(offsets.size, dtype=int)
    chunk = max(1, 2_000_000 // est.size)
    for a in range(0, offsets.size, chunk):
        offs = offsets[a : a + chunk]
        tv = truth.frame_means(starts[None, :] + offs[:, None], window)  # (offset, frame)
        ok = np.isfinite(tv)
        cnt = ok.sum(axis=1)
        err = np.where(ok, tv - est[None, :], 0.0)
        loss[a : a + chunk] = np.where(ok, huber(err), MISSING_PENALTY).sum(axis=1) / est.size
        e = np.where(ok, est[None, :], 0.0)
        x = np.where(ok, tv, 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            ce = np.where(ok, e - (e.sum(axis=1) / cnt)[:, None], 0.0)
            cx = np.where(ok, x - (x.sum(axis=1) / cnt)[:, None], 0.0)
            rr = (ce * cx).sum(axis=1) / np.sqrt((ce**2).sum(axis=1) * (cx**2).sum(axis=1))
        r[a : a + chunk] = rr
        n[a : a + chunk] = cnt
    return loss, r, n


ALIGN_AXES: dict[str, tuple[str, float, float, str]] = {
    "vx": ("vx", HUBER_DELTA_MPS, 0.01, "m/s"),
    "vy": ("vy", HUBER_DELTA_MPS, 0.01, "m/s"),
    "vz": ("vz", HUBER_DELTA_MPS, 0.01, "m/s"),
    "yaw_rate": ("yaw rate", 0.05, 0.02, "rad/s"),
}
"""Axes :func:`align_time_offset_axes` can match: label, pseudo-Huber scale, the least
spread (5th to 95th percentile of the estimate) that can pin a clock offset, and unit."""

VARIATION_NOISE_FACTOR = 10.0
"""An axis pins the offset only when its spread is also this many times the estimate's
frame-to-frame noise (so a noisy constant is not taken for a profile)."""


def axis_variation(values: np.ndarray) -> tuple[float, float]:
    """Spread and noise of one estimated axis over its frames.

    Parameters
    ----------
    values : ndarray, shape (frame,)
        NaN = no estimate.

    Returns
    -------
    spread : float
        5th to 95th percentile range (NaN with fewer than 5 values).
    noise : float
        Frame-to-frame noise from the second differences, ``1.4826 median(|d2|) /
        sqrt(6)`` (white noise of standard deviation s has ``var(d2) = 6 s^2``; a
        piecewise-linear profile has none but at its few kinks).

    Examples
    --------
    >>> s, n = axis_variation(np.r_[np.linspace(0.0, 0.3, 11), np.full(20, 0.3)])
    >>> round(s, 3), round(n, 6)
    (0.255, 0.0)
    """
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size < 5:
        return math.nan, math.nan
    p5, p95 = np.percentile(v, [5.0, 95.0])
    d2 = np.diff(v, n=2)
    return float(p95 - p5), 1.4826 * float(np.median(np.abs(d2))) / math.sqrt(6.0)


def align_time_offset(
    truth: ForwardVelocity | FrameTruth,
    estimate: FrameEstimateSeries,
    config: Any,
    *,
    search_s: tuple[float, float] | None = None,
    coarse_step_s: float | None = None,
    min_overlap: float = 0.5,
    require_variation: bool = False,
) -> Alignment:
    """Offset that makes the truth's speed profile match an estimate's.

    A grid search minimises the robust mismatch between the estimate and the truth's
    frame means at each offset (mean pseudo-Huber loss, 20 mm/s scale; frames pushed off
    the truth cost as much as a 20 mm/s error); a second grid at the truth's sample step
    around the best, then Brent's bounded method within one step, refine it. The
    mismatch, unlike a correlation, also pins the offset on a linear speed ramp, where a
    time shift only adds a constant; it assumes the reference estimate is unbiased (a
    bias b on a ramp of acceleration a shifts the offset by b / a). The forward axis
    only: :func:`align_time_offset_axes` matches several.

    Parameters
    ----------
    truth : ForwardVelocity or FrameTruth
        Truth signal on its own clock.
    estimate : EstimateSeries (or any with ``name``, ``frame``, ``velocity_mps``, ``source``)
        Per-frame estimate on the radar clock (frame start ``frame * frame_period_s``).
    config : RadarConfig
    search_s : (float, float), optional
        Offsets tried, s. Default: every offset that puts at least ``min_overlap`` of the
        estimate's frames inside the truth.
    coarse_step_s : float, optional
        Grid step of the first pass; default: a quarter frame period (at most 50 ms, at
        least the truth's sample step).
    min_overlap : float
        Fraction of the estimated frames that must have truth at an offset.
    require_variation : bool
        Refuse (DataError) when the speed does not vary enough to pin an offset, in the
        estimate or in the truth where it falls (:func:`align_time_offset_axes`). Off by
        default: a constant truth gives the same metrics at any offset in its span.

    Returns
    -------
    Alignment
        With the correlation of the profiles at the offset found (a low value says the
        match is doubtful).

    Raises
    ------
    DataError
        When the profiles cannot be matched (too few frames, no overlap; with
        ``require_variation``, a speed that does not vary enough).
    """
    options = AlignOptions(search_s, coarse_step_s, min_overlap, require_variation)
    return align_time_offset_axes(
        {"vx": truth},
        {"vx": estimate.velocity_mps},
        estimate.frame,
        config,
        options,
        name=estimate.name,
        source=estimate.source,
    )


def _scaled(truth: ForwardVelocity | FrameTruth, factor: float) -> ForwardVelocity | FrameTruth:
    """The truth signal times ``factor`` (the same object when ``factor`` is 1)."""
    if factor == 1.0:
        return truth
    if isinstance(truth, FrameTruth):
        return FrameTruth(truth.frame, truth.time_s, truth.velocity_mps * factor, truth.source)
    return ForwardVelocity(truth.time_s, truth.velocity_mps * factor, truth.axis, truth.source)


def align_time_offset_axes(
    truths: Mapping[str, ForwardVelocity | FrameTruth],
    estimates: Mapping[str, np.ndarray],
    frame: np.ndarray,
    config: Any,
    options: AlignOptions = AlignOptions(),
    *,
    name: str = "estimate",
    source: str = "<memory>",
) -> Alignment:
    """Offset that makes the truth match an estimate on every axis that varies.

    As :func:`align_time_offset`, with the mismatch summed over the axes of
    :data:`ALIGN_AXES` (``vx``, ``vy``, ``vz``, ``yaw_rate``) present in both ``truths``
    and ``estimates``; each axis's pseudo-Huber loss is taken in units of its own scale
    (20 mm/s, 0.05 rad/s), so the axes weigh alike. Only axes whose estimate varies
    (:func:`axis_variation`: a spread of at least 10 mm/s or 0.02 rad/s and ten times its
    frame-to-frame noise) take part: a constant axis matches every offset equally and
    would only dilute the others. A differential-drive turn at constant speed is aligned
    by its ``vy`` and yaw rate.

    Parameters
    ----------
    truths : mapping of axis to ForwardVelocity or FrameTruth
        Each axis's truth signal on the truth clock (same clock for all).
    estimates : mapping of axis to ndarray, shape (frame,)
        Per-frame estimates on the radar clock; NaN = none.
    frame : ndarray of int, shape (frame,)
        Frame numbers (frame start ``frame * frame_period_s``).
    config : RadarConfig
    name, source : str
        The estimate's name (reported as the reference) and file.
    options : AlignOptions
        The search (:class:`AlignOptions`; by default every axis must vary).

    Returns
    -------
    Alignment
        ``reference`` is ``name``, followed by the axes in brackets unless only ``vx``
        was used; ``correlation`` is the mean over the axes used.

    Raises
    ------
    DataError
        One line: too few frames, no overlap, or no axis that varies enough (naming each
        axis's spread).
    """
    period, window = config.frame_period_s, config.active_frame_time_s
    starts = np.asarray(frame) * period
    used = varying_axes(truths, estimates, source, options.require_variation)
    while True:
        match = _Match(truths, estimates, starts, used, period, window, options)
        offset, corr, n_frames, coarse = match.solve(source)
        # an axis pins the offset only where the truth varies too: an estimate's error
        # (a forward model's in a turn) is not a profile when the true axis is constant
        flat = flat_truth_axes(truths, used, starts + offset, window)
        if not flat or not options.require_variation:
            break
        used = [a for a in used if a not in flat]
        if not used:
            labels = ", ".join(ALIGN_AXES[a][0] for a in flat)
            raise DataError(
                f"{source}: cannot align clocks: the estimate's {labels} varies but the "
                f"truth's does not where its frames fall (best offset {offset:.3f} s): no "
                "profile to match; give time_offset_s"
            )
    reference = name if used == ["vx"] else f"{name} [{', '.join(ALIGN_AXES[a][0] for a in used)}]"
    return Alignment(offset, "auto", corr, reference, n_frames, coarse)


def varying_axes(
    truths: Mapping[str, Any],
    estimates: Mapping[str, np.ndarray],
    source: str,
    require_variation: bool,
) -> list[str]:
    """The axes of :data:`ALIGN_AXES` in both whose estimate varies enough to pin an offset
    (without ``require_variation``, every axis with 5 estimates when none does).

    Raises
    ------
    DataError
        No common axis, fewer than 5 estimates, or no axis that varies (naming each
        axis's spread).
    """
    axes = [a for a in ALIGN_AXES if a in truths and a in estimates]
    if not axes:
        raise DataError(f"{source}: no axis to match against the truth: cannot align clocks")
    counts = {a: int(np.isfinite(np.asarray(estimates[a], dtype=float)).sum()) for a in axes}
    if max(counts.values()) < 5:
        raise DataError(f"{source}: fewer than 5 frames with an estimate: cannot align clocks")
    used, why = [], []
    for a in axes:
        label, _, least, unit = ALIGN_AXES[a]
        spread, noise = axis_variation(estimates[a])
        if not math.isfinite(spread):
            if a == "vx" or counts[a]:
                why.append(f"{label}: {counts[a]} frames")
            continue
        scale = 1e3 if unit == "m/s" else 1.0
        shown = f"{label} {spread * scale:.3g} {'mm/s' if unit == 'm/s' else unit}"
        if spread >= max(least, VARIATION_NOISE_FACTOR * noise):
            used.append(a)
        else:
            why.append(shown)
    if not used and not require_variation:
        used = [a for a in axes if counts[a] >= 5]
    if not used:
        raise DataError(
            f"{source}: cannot align clocks: no estimated axis varies enough to pin an "
            f"offset (5-95 % spread: {'; '.join(why)}; needed: 10 mm/s, 0.02 rad/s of yaw "
            "rate, and 10x the frame-to-frame noise): give time_offset_s"
        )
    return used


def flat_truth_axes(
    truths: Mapping[str, Any], used: list[str], starts_s: np.ndarray, window_s: float
) -> list[str]:
    """The axes whose truth does not vary over the frames at ``starts_s`` (truth clock)."""
    flat = []
    for a in used:
        spread, noise = axis_variation(truths[a].frame_means(starts_s, window_s))
        if not (spread >= max(ALIGN_AXES[a][2], VARIATION_NOISE_FACTOR * noise)):
            flat.append(a)
    return flat


class _Match:
    """The summed mismatch of the ``used`` axes as a function of the offset, and its
    minimum: a coarse grid, a fine grid at the truth's sample step, then Brent."""

    def __init__(
        self,
        truths: Mapping[str, Any],
        estimates: Mapping[str, np.ndarray],
        starts: np.ndarray,
        used: list[str],
        period: float,
        window: float,
        options: AlignOptions,
    ) -> None:
        self.series = []
        for a in used:
            factor = HUBER_DELTA_MPS / ALIGN_AXES[a][1]
            est = np.asarray(estimates[a], dtype=float)
            good = np.isfinite(est)
            self.series.append((_scaled(truths[a], factor), starts[good], est[good] * factor))
        self.first = truths[used[0]]
        self.window = window
        self.options = options
        t0, t1 = _truth_span(self.first)
        lo_start = min(float(st[0]) for _, st, _ in self.series)
        hi_start = max(float(st[-1]) for _, st, _ in self.series)
        span = options.search_s or (t0 - hi_start, t1 - lo_start - window)
        self.lo, self.hi = float(span[0]), float(span[1])
        times = self.first.time_s
        dt = float(np.median(np.diff(times))) if times.size > 1 else period
        self.fine_step = min(dt, period / 4)
        coarse_step = options.coarse_step_s
        if coarse_step is None:
            coarse_step = max(self.fine_step, min(period / 4, 0.05))
        self.coarse_step = coarse_step
        self.needs = [
            max(5, math.ceil(options.min_overlap * est.size)) for _, _, est in self.series
        ]

    def scan(self, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Summed loss, mean correlation, fewest frames with truth, per offset."""
        loss = np.zeros(offsets.size)
        corr = np.zeros(offsets.size)
        enough = np.ones(offsets.size, dtype=bool)
        fewest = np.full(offsets.size, np.iinfo(int).max)
        for (tr, st, est), need in zip(self.series, self.needs, strict=True):
            lo_k, r, n = scan_offsets(tr, st, est, self.window, offsets)
            loss += lo_k
            corr += r
            enough &= n >= need
            fewest = np.minimum(fewest, n)
        return np.where(enough, loss, np.inf), corr / len(self.series), fewest

    def best(self, offsets: np.ndarray) -> tuple[float, float]:
        loss = self.scan(offsets)[0]
        k = int(np.argmin(loss))
        return float(loss[k]), float(offsets[k])

    def loss_at(self, offset: float) -> float:
        return float(self.scan(np.array([offset]))[0][0])

    def solve(self, source: str) -> tuple[float, float, int, float]:
        """Offset, mean correlation, frames matched and coarse offset."""
        from scipy.optimize import minimize_scalar

        lo, hi, coarse_step, fine_step = self.lo, self.hi, self.coarse_step, self.fine_step
        grid = np.arange(lo, hi + 0.5 * coarse_step, coarse_step)
        if grid.size == 0:
            raise DataError(f"empty alignment search range [{lo:.3f}, {hi:.3f}] s")
        best_loss, coarse = self.best(grid)
        if not np.isfinite(best_loss):
            raise DataError(
                f"{getattr(self.first, 'source', 'truth')}: no offset in [{lo:.3f}, "
                f"{hi:.3f}] s overlaps {self.options.min_overlap:.0%} of the estimated "
                f"frames of {source}; give time_offset_s"
            )
        if fine_step < coarse_step:  # second pass at the truth's sample step
            fine = np.arange(coarse - 2 * coarse_step, coarse + 2 * coarse_step, fine_step)
            loss2, off2 = self.best(fine)
            if loss2 <= best_loss:
                best_loss, coarse = loss2, off2
        res = minimize_scalar(
            self.loss_at, bounds=(coarse - fine_step, coarse + fine_step), method="bounded",
            options={"xatol": 1e-6},
        )  # fmt: skip
        offset = float(res.x) if self.loss_at(float(res.x)) <= best_loss else coarse
        _, r, n = self.scan(np.array([offset]))
        return offset, float(r[0]), int(n[0]), coarse
