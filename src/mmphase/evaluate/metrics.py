"""Evaluation of velocity estimates against ground truth: metrics, outputs.

- :func:`read_estimates_csv` reads one method's velocity from an estimate table
  (``frame,time_s,velocity_mps[,...]``; an empty velocity means no estimate).
- the clock offset between radar and motion capture is found by
  :func:`mmphase.truth.alignment.align_time_offset`.
- :func:`compute_metrics` gives the error statistics of one estimate (overall, by speed
  band, below/above the Doppler velocity resolution).
- :func:`evaluate` runs all of it for several estimates (:mod:`mmphase.evaluate.outputs`
  writes ``metrics.json``, the figures, ``truth_aligned.csv`` and ``report.md``).

Examples
--------
>>> import numpy as np
>>> m = error_metrics(np.array([0.11, 0.19, np.nan]), np.array([0.1, 0.2, 0.3]))
>>> round(m["mae_mps"], 6), m["n_frames"], round(m["coverage"], 3)
(0.01, 2, 0.667)
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mmphase.errors import ConfigError, DataError
from mmphase.truth.alignment import Alignment, align_time_offset
from mmphase.truth.motion_capture import (
    FrameTruth,
    per_frame_truth,
)
from mmphase.velocity.results import ForwardVelocity

DEFAULT_BAND_EDGES_MPS = (0.1, 0.3)
"""Speed-band edges, m/s: low < 0.1 <= mid < 0.3 <= high (by |true velocity|)."""

BAND_NAMES = ("low", "mid", "high")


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
    format: str | None = "csv",
) -> Path:
    """Write ``[frame,]time_s,velocity_mps`` atomically (CSV: 6 decimals; no velocity for
    NaN); ``format`` None: from the suffix of ``path`` (csv, jsonl, parquet)."""
    from mmphase.io.tables import TableWriter

    columns = ("time_s", "velocity_mps") if frame is None else ("frame", "time_s", "velocity_mps")
    with TableWriter(path, columns, format, float_format=".6f") as w:
        for k in range(len(time_s)):
            row = {"time_s": float(time_s[k]), "velocity_mps": float(velocity_mps[k])}
            if frame is not None:
                row["frame"] = int(frame[k])
            w.write(row)
    return Path(path)


# ====================================================================== metrics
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


@dataclass(frozen=True)
class EvaluateOptions:
    """How :func:`evaluate` aligns the truth and groups the errors.

    Attributes
    ----------
    align : {"auto", "none"}
        Clock alignment; ignored when ``time_offset_s`` is given.
    time_offset_s : float or None
        Known offset (added to radar times to get truth times), s.
    band_edges_mps : (float, float)
        Speed-band edges, m/s.
    reference : str or None
        Name of the estimate to align against (default the first).
    max_offset_s : float or None
        Search offsets within +- this, s (default: all that overlap).
    """

    align: str = "auto"
    time_offset_s: float | None = None
    band_edges_mps: tuple[float, float] = DEFAULT_BAND_EDGES_MPS
    reference: str | None = None
    max_offset_s: float | None = None

    def __post_init__(self) -> None:
        if self.align not in ("auto", "none"):
            raise ConfigError(f"align must be auto or none, got {self.align!r}")
        edges = tuple(float(e) for e in self.band_edges_mps)
        if len(edges) != 2 or not edges[0] < edges[1]:
            raise ConfigError(f"band_edges_mps must be two increasing speeds, got {edges}")
        object.__setattr__(self, "band_edges_mps", edges)
        if self.max_offset_s is not None and not self.max_offset_s > 0:
            raise ConfigError(f"max_offset_s must be > 0, got {self.max_offset_s}")


def evaluate(
    estimates: Sequence[EstimateSeries],
    truth: ForwardVelocity | FrameTruth,
    config: Any,
    options: EvaluateOptions = EvaluateOptions(),
    *,
    planar: Any = None,
    alignment: Alignment | None = None,
) -> Evaluation:
    """Align the truth and compute the metrics of every estimate (nothing written:
    :func:`mmphase.evaluate.outputs.write_outputs` writes them).

    Parameters
    ----------
    estimates : sequence of EstimateSeries
        The first is the headline (top-level keys of ``metrics.json``) and, unless
        ``options.reference`` names another, the one alignment matches against.
    truth : ForwardVelocity or FrameTruth
    config : RadarConfig
    options : EvaluateOptions
    planar : PlanarInputs, optional
        Per-axis and trajectory errors (:func:`mmphase.evaluate.vector.evaluate_planar`):
        added to the metrics as ``planar`` and ``trajectory``.
    alignment : Alignment, optional
        A clock alignment found beforehand (e.g. by
        :func:`mmphase.truth.alignment.align_time_offset_axes` on several axes); used as it
        is, instead of ``options``'.

    Returns
    -------
    Evaluation
    """
    check_estimates(estimates)
    if alignment is None:
        alignment = find_alignment(estimates, truth, config, options)
    frames = np.unique(np.concatenate([e.frame for e in estimates]))
    truth_frames = per_frame_truth(
        truth, config, frames=frames, time_offset_s=alignment.time_offset_s
    )
    series = [_on_frames(e, frames, config.frame_period_s) for e in estimates]
    source = getattr(truth, "source", "<memory>")
    metrics = evaluation_metrics(series, truth_frames, alignment, config, options, source)
    if planar is not None:
        metrics.update(planar.json())
    return Evaluation(metrics, alignment, truth_frames, series, planar=planar)


def check_estimates(estimates: Sequence[EstimateSeries]) -> None:
    """Refuse no estimate, or two with one name (DataError)."""
    if not estimates:
        raise DataError("no estimate to evaluate")
    names = [e.name for e in estimates]
    if len(set(names)) != len(names):
        raise DataError(f"estimate names repeat ({', '.join(names)}): use NAME=PATH")


def find_alignment(
    estimates: Sequence[EstimateSeries],
    truth: ForwardVelocity | FrameTruth,
    config: Any,
    options: EvaluateOptions,
) -> Alignment:
    """The clock alignment ``options`` ask for: given, none, or found against the
    reference estimate (:func:`mmphase.truth.alignment.align_time_offset`)."""
    if options.time_offset_s is not None:
        return Alignment(float(options.time_offset_s), "given")
    if options.align == "none":
        return Alignment(0.0, "none")
    ref = estimates[0]
    if options.reference is not None:
        match = [e for e in estimates if e.name == options.reference]
        if not match:
            names = [e.name for e in estimates]
            raise DataError(f"reference estimate {options.reference!r} not among {names}")
        ref = match[0]
    m = options.max_offset_s
    search = None if m is None else (-m, m)
    return align_time_offset(truth, ref, config, search_s=search)


def evaluation_metrics(
    series: Sequence[EstimateSeries],
    truth_frames: FrameTruth,
    alignment: Alignment,
    config: Any,
    options: EvaluateOptions,
    truth_source: str,
) -> dict[str, Any]:
    """What ``metrics.json`` holds (but the planar keys): the headline
    estimate's metrics at the top, every estimate's under ``estimates``."""
    band_edges_mps = options.band_edges_mps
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
    return {
        "estimate": series[0].name,
        **{k: v for k, v in first.items() if k not in ("bands", "resolution", "source")},
        "time_offset_s": alignment.time_offset_s,
        "alignment": alignment.as_dict(),
        "truth": truth_source,
        "band_edges_mps": [float(band_edges_mps[0]), float(band_edges_mps[1])],
        "velocity_resolution_mps": config.velocity_resolution_mps,
        "frame_period_s": config.frame_period_s,
        "active_frame_time_s": config.active_frame_time_s,
        "estimates": per,
    }
