"""Evaluation of velocity estimates against ground truth: alignment, metrics, outputs.

- :func:`read_estimates_csv` reads one method's velocity from an estimate table
  (``frame,time_s,velocity_mps[,...]``; an empty velocity means no estimate).
- :func:`align_time_offset` finds the clock offset between radar and motion capture by
  matching speed profiles: a robust mismatch minimised over a coarse then a fine grid of
  offsets (a cross-correlation in the least-squares sense), then a bounded scalar
  minimisation (Brent, golden-section steps) around the best, for sub-frame precision.
  ``time_offset_s`` is *added to radar times to get truth times*.
- :func:`compute_metrics` gives the error statistics of one estimate (overall, by speed
  band, below/above the Doppler velocity resolution).
- :func:`evaluate` runs all of it for several estimates and writes ``metrics.json``,
  the figures (:mod:`mmphase.evaluate.plots`), ``truth_aligned.csv`` and ``report.md``.

Examples
--------
>>> import numpy as np
>>> m = error_metrics(np.array([0.11, 0.19, np.nan]), np.array([0.1, 0.2, 0.3]))
>>> round(m["mae_mps"], 6), m["n_frames"], round(m["coverage"], 3)
(0.01, 2, 0.667)
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mmphase.errors import DataError
from mmphase.files import temp_path
from mmphase.truth.motion_capture import (
    ForwardVelocity,
    FrameTruth,
    per_frame_truth,
    write_truth_csv,
)

DEFAULT_BAND_EDGES_MPS = (0.1, 0.3)
"""Speed-band edges, m/s: low < 0.1 <= mid < 0.3 <= high (by |true velocity|)."""

BAND_NAMES = ("low", "mid", "high")

HUBER_DELTA_MPS = 0.02
"""Scale of the pseudo-Huber mismatch minimised in the fine alignment step, m/s."""


# ====================================================================== estimates
@dataclass(frozen=True, eq=False)
class EstimateSeries:
    """One method's per-frame velocity.

    Parameters
    ----------
    name : str
        Method name (the file stem or the ``NAME=`` of ``NAME=PATH``).
    frame : ndarray of int, shape (frame,)
    time_s : ndarray, shape (frame,)
        Frame start, s (radar clock).
    velocity_mps : ndarray, shape (frame,)
        NaN where the method gave no estimate.
    source : str
    """

    name: str
    frame: np.ndarray
    time_s: np.ndarray
    velocity_mps: np.ndarray
    source: str = "<memory>"


def parse_named_path(text: str) -> tuple[str | None, Path]:
    """``NAME=PATH`` -> (NAME, PATH); a plain path -> (None, PATH)."""
    if "=" in text:
        name, _, rest = text.partition("=")
        if name and rest and os.sep not in name and "/" not in name:
            return name, Path(rest)
    return None, Path(text)


def read_estimates_csv(path: str | os.PathLike[str], name: str | None = None) -> EstimateSeries:
    """One method's velocity from an estimate table (CSV, JSON Lines or Parquet), read with
    :func:`mmphase.io.tables.read_estimates` (its checks and messages).

    Extra columns (``velocity_std_mps``, ``n_reflectors``, ``status``, ``complete``, ...) are
    not kept.
    """
    from mmphase.io.tables import read_estimates

    p = Path(path)
    table = read_estimates(p)
    return EstimateSeries(
        name or p.stem,
        np.asarray(table["frame"], dtype=int),
        np.asarray(table["time_s"], dtype=float),
        np.asarray(table["velocity_mps"], dtype=float),
        str(p),
    )


def write_velocity_csv(
    path: str | os.PathLike[str],
    time_s: np.ndarray,
    velocity_mps: np.ndarray,
    frame: np.ndarray | None = None,
) -> Path:
    """Write ``[frame,]time_s,velocity_mps`` atomically (6 decimals; empty velocity for NaN)."""
    from mmphase.io.tables import TableWriter

    columns = ("time_s", "velocity_mps") if frame is None else ("frame", "time_s", "velocity_mps")
    with TableWriter(path, columns, "csv", float_format=".6f") as w:
        for k in range(len(time_s)):
            row = {"time_s": float(time_s[k]), "velocity_mps": float(velocity_mps[k])}
            if frame is not None:
                row["frame"] = int(frame[k])
            w.write(row)
    return Path(path)


# ====================================================================== alignment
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
            "correlation": _finite_or_none(self.correlation),
            "reference": self.reference,
            "n_frames": self.n_frames,
            "coarse_offset_s": _finite_or_none(self.coarse_offset_s),
        }


def _truth_span(truth: ForwardVelocity | FrameTruth) -> tuple[float, float]:
    t = truth.time_s
    return float(t[0]), float(t[-1])


def _huber(err: np.ndarray) -> np.ndarray:
    """Pseudo-Huber loss of errors in m/s (quadratic below, linear above the scale)."""
    return HUBER_DELTA_MPS**2 * (np.sqrt(1 + (err / HUBER_DELTA_MPS) ** 2) - 1)


MISSING_PENALTY = float(_huber(np.array(HUBER_DELTA_MPS)))
"""Loss charged for an estimated frame without truth at an offset (that of a 20 mm/s
error), so that offsets which push frames off the truth are not preferred for it."""


def _scan(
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
        loss[a : a + chunk] = np.where(ok, _huber(err), MISSING_PENALTY).sum(axis=1) / est.size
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
    estimate: EstimateSeries,
    config,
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
    estimate : EstimateSeries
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
    return align_time_offset_axes(
        {"vx": truth},
        {"vx": estimate.velocity_mps},
        estimate.frame,
        config,
        name=estimate.name,
        source=estimate.source,
        search_s=search_s,
        coarse_step_s=coarse_step_s,
        min_overlap=min_overlap,
        require_variation=require_variation,
    )


def _scaled(truth: ForwardVelocity | FrameTruth, factor: float):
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
    config,
    *,
    name: str = "estimate",
    source: str = "<memory>",
    search_s: tuple[float, float] | None = None,
    coarse_step_s: float | None = None,
    min_overlap: float = 0.5,
    require_variation: bool = True,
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
    search_s, coarse_step_s, min_overlap
        As in :func:`align_time_offset`.
    require_variation : bool
        True (default): refuse when no axis varies, in the estimate or (at the offset
        found) in the truth. False: then match on every axis with data instead, as a
        flat profile gives the same truth at any offset in its span (the lenient
        behaviour of :func:`align_time_offset`).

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
    from scipy.optimize import minimize_scalar

    period, window = config.frame_period_s, config.active_frame_time_s
    frame = np.asarray(frame)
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
            "rate, and 10x the frame-to-frame noise): give --time-offset"
        )
    starts_all = frame * period

    def solve(used: list[str]) -> tuple[float, float, int, float]:
        """Offset, mean correlation, frames matched and coarse offset on ``used``."""
        series = []
        for a in used:
            factor = HUBER_DELTA_MPS / ALIGN_AXES[a][1]
            est = np.asarray(estimates[a], dtype=float)
            good = np.isfinite(est)
            series.append((_scaled(truths[a], factor), starts_all[good], est[good] * factor))
        first = truths[used[0]]
        t0, t1 = _truth_span(first)
        lo_start = min(float(st[0]) for _, st, _ in series)
        hi_start = max(float(st[-1]) for _, st, _ in series)
        span = search_s if search_s is not None else (t0 - hi_start, t1 - lo_start - window)
        lo, hi = float(span[0]), float(span[1])
        dt = float(np.median(np.diff(first.time_s))) if first.time_s.size > 1 else period
        fine_step = min(dt, period / 4)
        coarse_step = coarse_step_s
        if coarse_step is None:
            coarse_step = max(fine_step, min(period / 4, 0.05))
        needs = [max(5, math.ceil(min_overlap * est.size)) for _, _, est in series]

        def scan(offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            """Summed loss, mean correlation, fewest frames with truth, per offset."""
            loss = np.zeros(offsets.size)
            corr = np.zeros(offsets.size)
            enough = np.ones(offsets.size, dtype=bool)
            fewest = np.full(offsets.size, np.iinfo(int).max)
            for (tr, st, est), need in zip(series, needs, strict=True):
                lo_k, r, n = _scan(tr, st, est, window, offsets)
                loss += lo_k
                corr += r
                enough &= n >= need
                fewest = np.minimum(fewest, n)
            return np.where(enough, loss, np.inf), corr / len(series), fewest

        def best(offsets: np.ndarray) -> tuple[float, float]:
            loss = scan(offsets)[0]
            k = int(np.argmin(loss))
            return float(loss[k]), float(offsets[k])

        grid = np.arange(lo, hi + 0.5 * coarse_step, coarse_step)
        if grid.size == 0:
            raise DataError(f"empty alignment search range [{lo:.3f}, {hi:.3f}] s")
        best_loss, coarse = best(grid)
        if not np.isfinite(best_loss):
            raise DataError(
                f"{getattr(first, 'source', 'truth')}: no offset in [{lo:.3f}, {hi:.3f}] s "
                f"overlaps {min_overlap:.0%} of the estimated frames of {source}; "
                "give --time-offset"
            )
        if fine_step < coarse_step:  # second pass at the truth's sample step
            fine = np.arange(coarse - 2 * coarse_step, coarse + 2 * coarse_step, fine_step)
            loss2, off2 = best(fine)
            if loss2 <= best_loss:
                best_loss, coarse = loss2, off2

        def loss_at(offset: float) -> float:
            return float(scan(np.array([offset]))[0][0])

        res = minimize_scalar(
            loss_at, bounds=(coarse - fine_step, coarse + fine_step), method="bounded",
            options={"xatol": 1e-6},
        )  # fmt: skip
        offset = float(res.x) if loss_at(float(res.x)) <= best_loss else coarse
        _, r, n = scan(np.array([offset]))
        return offset, float(r[0]), int(n[0]), coarse

    while True:
        offset, corr, n_frames, coarse = solve(used)
        # an axis pins the offset only where the truth varies too: an estimate's error
        # (a forward model's in a turn) is not a profile when the true axis is constant
        flat = []
        for a in used:
            tv = truths[a].frame_means(starts_all + offset, window)
            spread, noise = axis_variation(tv)
            if not (spread >= max(ALIGN_AXES[a][2], VARIATION_NOISE_FACTOR * noise)):
                flat.append(a)
        if not flat or not require_variation:
            break
        used = [a for a in used if a not in flat]
        if not used:
            labels = ", ".join(ALIGN_AXES[a][0] for a in flat)
            raise DataError(
                f"{source}: cannot align clocks: the estimate's {labels} varies but the "
                f"truth's does not where its frames fall (best offset {offset:.3f} s): no "
                "profile to match; give --time-offset"
            )
    reference = name if used == ["vx"] else f"{name} [{', '.join(ALIGN_AXES[a][0] for a in used)}]"
    return Alignment(offset, "auto", corr, reference, n_frames, coarse)


# ====================================================================== metrics
def _finite_or_none(x: float) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def error_metrics(estimate_mps: np.ndarray, truth_mps: np.ndarray) -> dict[str, Any]:
    """Error statistics of one estimate over frames that have truth.

    Parameters
    ----------
    estimate_mps, truth_mps : ndarray, shape (frame,)
        NaN = no estimate / no truth.

    Returns
    -------
    dict
        ``mae_mps``, ``rmse_mps``, ``median_abs_error_mps``, ``p95_abs_error_mps``,
        ``max_abs_error_mps``, ``bias_mps`` (mean of estimate - truth), ``std_error_mps``,
        ``n_frames`` (frames with both), ``n_truth_frames``, ``coverage`` (fraction of the
        frames with truth that have an estimate); statistics are None when n_frames = 0.
    """
    est = np.asarray(estimate_mps, dtype=float)
    tru = np.asarray(truth_mps, dtype=float)
    has_truth = np.isfinite(tru)
    both = has_truth & np.isfinite(est)
    err = est[both] - tru[both]
    n_truth = int(has_truth.sum())
    out: dict[str, Any] = {
        "n_frames": int(both.sum()),
        "n_truth_frames": n_truth,
        "coverage": float(both.sum() / n_truth) if n_truth else None,
    }
    if err.size == 0:
        for key in (
            "mae_mps",
            "rmse_mps",
            "median_abs_error_mps",
            "p95_abs_error_mps",
            "max_abs_error_mps",
            "bias_mps",
            "std_error_mps",
        ):
            out[key] = None
        return out
    ae = np.abs(err)
    out.update(
        mae_mps=float(ae.mean()),
        rmse_mps=float(np.sqrt(np.mean(err**2))),
        median_abs_error_mps=float(np.median(ae)),
        p95_abs_error_mps=float(np.percentile(ae, 95)),
        max_abs_error_mps=float(ae.max()),
        bias_mps=float(err.mean()),
        std_error_mps=float(err.std()),
    )
    return out


def band_masks(
    truth_mps: np.ndarray, edges_mps: Sequence[float] = DEFAULT_BAND_EDGES_MPS
) -> dict[str, np.ndarray]:
    """Boolean masks of the speed bands of ``|truth|``: low, mid, high (edges in m/s)."""
    speed = np.abs(np.asarray(truth_mps, dtype=float))
    lo, hi = float(edges_mps[0]), float(edges_mps[1])
    with np.errstate(invalid="ignore"):
        return {
            "low": speed < lo,
            "mid": (speed >= lo) & (speed < hi),
            "high": speed >= hi,
        }


def compute_metrics(
    estimate_mps: np.ndarray,
    truth_mps: np.ndarray,
    *,
    velocity_resolution_mps: float | None = None,
    band_edges_mps: Sequence[float] = DEFAULT_BAND_EDGES_MPS,
) -> dict[str, Any]:
    """:func:`error_metrics` overall, per speed band and below/above the resolution.

    Returns
    -------
    dict
        The overall keys of :func:`error_metrics`, plus ``bands`` (``{"low": {...,
        "range_mps": [0, 0.1]}, "mid": ..., "high": ...}``) and, when
        ``velocity_resolution_mps`` is given, ``resolution`` (``{"velocity_resolution_mps":
        r, "below": {...}, "above": {...}}``, split at ``|truth| < r``).
    """
    est = np.asarray(estimate_mps, dtype=float)
    tru = np.asarray(truth_mps, dtype=float)
    out = error_metrics(est, tru)
    lo, hi = float(band_edges_mps[0]), float(band_edges_mps[1])
    ranges = {"low": [0.0, lo], "mid": [lo, hi], "high": [hi, None]}
    out["bands"] = {}
    for name, mask in band_masks(tru, band_edges_mps).items():
        m = error_metrics(est[mask], tru[mask])
        m["range_mps"] = ranges[name]
        out["bands"][name] = m
    if velocity_resolution_mps is not None:
        r = float(velocity_resolution_mps)
        with np.errstate(invalid="ignore"):
            below = np.abs(tru) < r
        out["resolution"] = {
            "velocity_resolution_mps": r,
            "below": error_metrics(est[below], tru[below]),
            "above": error_metrics(est[~below & np.isfinite(tru)], tru[~below & np.isfinite(tru)]),
        }
    return out


# ====================================================================== evaluation
@dataclass
class Evaluation:
    """Result of :func:`evaluate`.

    Attributes
    ----------
    metrics : dict
        What ``metrics.json`` holds.
    alignment : Alignment
    truth : FrameTruth
        Truth at every frame of the estimates (radar clock, aligned).
    estimates : list of EstimateSeries
        Reindexed onto ``truth.frame``.
    paths : dict
        Written files by role (``metrics``, ``report``, figure names).
    planar : PlanarInputs or None
        Per-axis and trajectory errors (:mod:`mmphase.evaluate.vector`), when evaluated.
    """

    metrics: dict[str, Any]
    alignment: Alignment
    truth: FrameTruth
    estimates: list[EstimateSeries]
    paths: dict[str, Path] = field(default_factory=dict)
    planar: Any = None


def _on_frames(series: EstimateSeries, frames: np.ndarray, period: float) -> EstimateSeries:
    v = np.full(frames.size, np.nan)
    pos = np.searchsorted(frames, series.frame)
    inside = (pos < frames.size) & (frames[np.minimum(pos, frames.size - 1)] == series.frame)
    v[pos[inside]] = series.velocity_mps[inside]
    return EstimateSeries(series.name, frames, frames * period, v, series.source)


def evaluate(
    estimates: Sequence[EstimateSeries],
    truth: ForwardVelocity | FrameTruth,
    config,
    *,
    align: str = "auto",
    time_offset_s: float | None = None,
    band_edges_mps: Sequence[float] = DEFAULT_BAND_EDGES_MPS,
    reference: str | None = None,
    max_offset_s: float | None = None,
    out_dir: str | os.PathLike[str] | None = None,
    figures: bool = True,
    title: str = "mmphase evaluation",
    notes: Sequence[str] = (),
    planar: Any = None,
    alignment: Alignment | None = None,
) -> Evaluation:
    """Align, compute the metrics of every estimate, and (with ``out_dir``) write outputs.

    Parameters
    ----------
    estimates : sequence of EstimateSeries
        The first is the headline (top-level keys of ``metrics.json``) and, unless
        ``reference`` names another, the one alignment matches against.
    truth : ForwardVelocity or FrameTruth
    config : RadarConfig
    align : {"auto", "none"}
        Ignored when ``time_offset_s`` is given.
    time_offset_s : float, optional
        Known offset (added to radar times to get truth times), s.
    band_edges_mps : (float, float)
    reference : str, optional
        Name of the estimate to align against (default the first).
    max_offset_s : float, optional
        Search offsets within +- this, s (default: all that overlap).
    out_dir : path-like, optional
        Writes ``metrics.json``, ``truth_aligned.csv``, ``report.md`` and the figures.
    figures : bool
    title : str
        Report title.
    notes : sequence of str
        Lines added to the report under the title (e.g. "simulated data").
    planar : PlanarInputs, optional
        Per-axis and trajectory errors (:func:`mmphase.evaluate.vector.evaluate_planar`):
        added to ``metrics.json`` as ``planar`` and ``trajectory``, with their figures.
    alignment : Alignment, optional
        A clock alignment found beforehand (e.g. by :func:`align_time_offset_axes` on
        several axes); used as it is, instead of ``align``.

    Returns
    -------
    Evaluation
    """
    if not estimates:
        raise DataError("no estimate to evaluate")
    names = [e.name for e in estimates]
    if len(set(names)) != len(names):
        raise DataError(f"estimate names repeat ({', '.join(names)}): use NAME=PATH")
    if alignment is not None:
        pass
    elif time_offset_s is not None:
        alignment = Alignment(float(time_offset_s), "given")
    elif align == "none":
        alignment = Alignment(0.0, "none")
    elif align == "auto":
        ref = estimates[0]
        if reference is not None:
            match = [e for e in estimates if e.name == reference]
            if not match:
                raise DataError(f"reference estimate {reference!r} not among {names}")
            ref = match[0]
        search = None if max_offset_s is None else (-max_offset_s, max_offset_s)
        alignment = align_time_offset(truth, ref, config, search_s=search)
    else:
        raise DataError(f"unknown alignment {align!r}: use auto or none")

    frames = np.unique(np.concatenate([e.frame for e in estimates]))
    truth_frames = per_frame_truth(
        truth, config, frames=frames, time_offset_s=alignment.time_offset_s
    )
    period = config.frame_period_s
    series = [_on_frames(e, frames, period) for e in estimates]
    per: dict[str, Any] = {}
    for s in series:
        m = compute_metrics(
            s.velocity_mps,
            truth_frames.velocity_mps,
            velocity_resolution_mps=config.velocity_resolution_mps,
            band_edges_mps=band_edges_mps,
        )
        m["time_offset_s"] = alignment.time_offset_s
        m["source"] = s.source
        per[s.name] = m
    first = per[series[0].name]
    metrics: dict[str, Any] = {
        "estimate": series[0].name,
        **{k: v for k, v in first.items() if k not in ("bands", "resolution", "source")},
        "time_offset_s": alignment.time_offset_s,
        "alignment": alignment.as_dict(),
        "truth": getattr(truth, "source", "<memory>"),
        "band_edges_mps": [float(band_edges_mps[0]), float(band_edges_mps[1])],
        "velocity_resolution_mps": config.velocity_resolution_mps,
        "frame_period_s": config.frame_period_s,
        "active_frame_time_s": config.active_frame_time_s,
        "estimates": per,
    }
    if planar is not None:
        metrics.update(planar.json())
    result = Evaluation(metrics, alignment, truth_frames, series, planar=planar)
    if out_dir is not None:
        write_outputs(result, out_dir, figures=figures, title=title, notes=notes)
    return result


def _json_ready(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _json_ready(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_ready(v) for v in obj]
    if isinstance(obj, float | np.floating):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def write_json(obj: Any, path: str | os.PathLike[str]) -> Path:
    """Write JSON atomically (NaN/inf become null)."""
    out = Path(path)
    tmp = temp_path(out)
    tmp.write_text(json.dumps(_json_ready(obj), indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, out)
    return out


def write_per_frame_csv(result: Evaluation, path: str | os.PathLike[str]) -> Path:
    """``frame,time_s,truth_mps,<name>_mps...`` (empty = none), one row per frame."""
    out = Path(path)
    tmp = temp_path(out)
    t = result.truth

    def cell(v: float) -> str:
        return f"{v:.6f}" if math.isfinite(v) else ""

    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        names = [f"{s.name}_mps" for s in result.estimates]
        fh.write(",".join(["frame", "time_s", "truth_mps", *names]) + "\n")
        for k in range(t.frame.size):
            cells = [str(int(t.frame[k])), f"{t.time_s[k]:.6f}", cell(t.velocity_mps[k])]
            cells += [cell(s.velocity_mps[k]) for s in result.estimates]
            fh.write(",".join(cells) + "\n")
    os.replace(tmp, out)
    return out


def write_outputs(
    result: Evaluation,
    out_dir: str | os.PathLike[str],
    *,
    figures: bool = True,
    title: str = "mmphase evaluation",
    notes: Sequence[str] = (),
) -> dict[str, Path]:
    """Write ``metrics.json``, ``truth_aligned.csv``, ``per_frame.csv`` (truth and every
    estimate side by side), the figures and ``report.md`` into a directory."""
    from mmphase.evaluate import plots, report

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    paths["metrics"] = write_json(result.metrics, out / "metrics.json")
    paths["truth"] = write_truth_csv(result.truth, out / "truth_aligned.csv")
    paths["per_frame"] = write_per_frame_csv(result, out / "per_frame.csv")
    if figures:
        paths.update(plots.write_figures(result, out))
        if result.planar is not None:
            paths.update(plots.write_planar_figures(result.planar, out))
    result.paths = paths
    paths["report"] = report.write_report(result, out / "report.md", title=title, notes=notes)
    return paths
