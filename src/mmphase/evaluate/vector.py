"""Per-axis errors of planar velocity estimates: vx, vy, vz, yaw rate, speed, heading.

An estimate with the planar columns (``velocity_mps`` = vx, ``velocity_y_mps``,
``velocity_z_mps``, ``yaw_rate_rps`` and their ``*_std_*``) is compared frame by frame with
a planar truth (:class:`~mmphase.truth.poses.VectorTruth`, e.g. the simulator's
``groundtruth.csv`` or ``mmphase truth --motion planar``):

- per axis: the statistics of :func:`mmphase.evaluate.metrics.error_metrics` (MAE, RMSE, ...);
- ``speed``: the horizontal speed ``hypot(vx, vy)``;
- ``heading_of_motion``: the direction of motion ``atan2(vy, vx)`` in degrees, over frames
  whose true horizontal speed is at least ``min_speed_mps``;
- ``calibration``: per axis, the fractions of the errors within 1 and 2 reported sigma
  (an honest std has about 68 % and 95 %).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mmphase.errors import DataError
from mmphase.evaluate.metrics import EstimateSeries, error_metrics, read_estimates_csv
from mmphase.truth.poses import VectorTruth

AXES = ("vx", "vy", "vz", "yaw_rate")
_COLUMNS = {
    "vx": ("velocity_mps", "velocity_std_mps"),
    "vy": ("velocity_y_mps", "velocity_y_std_mps"),
    "vz": ("velocity_z_mps", "velocity_z_std_mps"),
    "yaw_rate": ("yaw_rate_rps", "yaw_rate_std_rps"),
}


@dataclass(frozen=True, eq=False)
class VectorEstimate:
    """One method's per-frame planar estimate (NaN = none; absent columns all NaN).

    Attributes
    ----------
    name : str
    frame : ndarray of int, shape (F,)
    time_s : ndarray, shape (F,)
    values, stds : dict of str to ndarray, shape (F,)
        Keyed by :data:`AXES`.
    source : str
    """

    name: str
    frame: np.ndarray
    time_s: np.ndarray
    values: dict[str, np.ndarray]
    stds: dict[str, np.ndarray]
    source: str = "<memory>"


def read_vector_estimate(
    path: str | os.PathLike[str], name: str | None = None
) -> VectorEstimate | None:
    """The planar columns of an estimate table; None when it has no ``velocity_y_mps``."""
    from mmphase.io.tables import read_estimates

    p = Path(path)
    table = read_estimates(p)
    names = table.dtype.names or ()
    if "velocity_y_mps" not in names:
        return None
    n = len(table)

    def col(c: str) -> np.ndarray:
        return np.asarray(table[c], dtype=float) if c in names else np.full(n, np.nan)

    values = {axis: col(v) for axis, (v, _) in _COLUMNS.items()}
    stds = {axis: col(s) for axis, (_, s) in _COLUMNS.items()}
    time_s = col("time_s")
    return VectorEstimate(
        name or p.stem, np.asarray(table["frame"], dtype=int), time_s, values, stds, str(p)
    )


def estimate_axes(
    path: str | os.PathLike[str], name: str | None = None
) -> tuple[EstimateSeries, dict[str, np.ndarray]]:
    """An estimate table and its per-frame axes for clock alignment.

    Returns
    -------
    series : EstimateSeries
        ``velocity_mps`` (vx) of every frame.
    axes : dict of str to ndarray, shape (F,)
        ``vx`` and, when the table has the planar columns, ``vy``, ``vz``, ``yaw_rate``
        (NaN where empty).
    """
    series = read_estimates_csv(path, name)
    axes = {"vx": series.velocity_mps}
    vector = read_vector_estimate(path, series.name)
    if vector is not None:
        axes |= {a: vector.values[a] for a in ("vy", "vz", "yaw_rate")}
    return series, axes


def _on_truth_frames(est: VectorEstimate, truth: VectorTruth) -> VectorEstimate:
    """The estimate reindexed onto the truth's frames (NaN where it has none)."""
    pos = np.searchsorted(est.frame, truth.frame)
    pos = np.minimum(pos, max(len(est.frame) - 1, 0))
    hit = len(est.frame) > 0
    match = (est.frame[pos] == truth.frame) if hit else np.zeros(len(truth.frame), bool)

    def take(x: np.ndarray) -> np.ndarray:
        out = np.full(len(truth.frame), np.nan)
        out[match] = x[pos[match]]
        return out

    return VectorEstimate(
        est.name,
        truth.frame.copy(),
        truth.time_s.copy(),
        {k: take(v) for k, v in est.values.items()},
        {k: take(v) for k, v in est.stds.items()},
        est.source,
    )


def truth_axes(truth: VectorTruth) -> dict[str, np.ndarray]:
    """The truth as a dict keyed by :data:`AXES`."""
    return {
        "vx": truth.velocity[:, 0],
        "vy": truth.velocity[:, 1],
        "vz": truth.velocity[:, 2],
        "yaw_rate": truth.yaw_rate,
    }


def _wrap_deg(x: np.ndarray) -> np.ndarray:
    return (x + 180.0) % 360.0 - 180.0


def vector_metrics(
    estimate: VectorEstimate, truth: VectorTruth, *, min_speed_mps: float = 0.05
) -> tuple[dict[str, Any], VectorEstimate]:
    """Per-axis, speed, heading-of-motion and sigma-calibration metrics of one estimate.

    Returns the JSON-ready metrics and the estimate reindexed onto the truth's frames.
    Axes the estimate does not give (all NaN) are reported with ``n_frames`` 0.
    """
    if not (math.isfinite(min_speed_mps) and min_speed_mps >= 0):
        raise DataError(f"min_speed_mps must be >= 0, got {min_speed_mps}")
    est = _on_truth_frames(estimate, truth)
    out = {"source": est.source}
    out.update(axes_metrics(est.values, est.stds, truth_axes(truth), min_speed_mps=min_speed_mps))
    return out, est


def axes_metrics(
    values: dict[str, np.ndarray],
    stds: dict[str, np.ndarray],
    truth: dict[str, np.ndarray],
    *,
    min_speed_mps: float = 0.05,
) -> dict[str, Any]:
    """Per-axis, speed, heading-of-motion and sigma-calibration metrics of frame arrays.

    Parameters
    ----------
    values, stds, truth : dict of str to ndarray, shape (F,)
        Keyed by :data:`AXES` (m/s; rad/s for ``yaw_rate``), frame by frame (NaN = none);
        the frames of several runs may be concatenated (the campaign's pooled metrics).
    min_speed_mps : float
        Heading-of-motion errors only where the true horizontal speed is at least this.

    Returns
    -------
    dict
        ``axes``, ``calibration``, ``speed`` and ``heading_of_motion`` (see the module notes).
    """
    out: dict[str, Any] = {"axes": {}, "calibration": {}}
    for axis in AXES:
        m = error_metrics(values[axis], truth[axis])
        if axis == "yaw_rate":  # rad/s, not m/s
            m = {k.replace("_mps", "_rps"): v for k, v in m.items()}
        out["axes"][axis] = m
        err = values[axis] - truth[axis]
        sig = stds[axis]
        ok = np.isfinite(err) & np.isfinite(sig) & (sig > 0)
        out["calibration"][axis] = {
            "n_frames": int(ok.sum()),
            "within_1_sigma": float(np.mean(np.abs(err[ok]) <= sig[ok])) if ok.any() else None,
            "within_2_sigma": float(np.mean(np.abs(err[ok]) <= 2 * sig[ok])) if ok.any() else None,
        }
    speed_est = np.hypot(values["vx"], values["vy"])
    speed_tru = np.hypot(truth["vx"], truth["vy"])
    out["speed"] = error_metrics(speed_est, speed_tru)
    moving = speed_tru >= min_speed_mps
    head_err = _wrap_deg(
        np.degrees(np.arctan2(values["vy"], values["vx"]))
        - np.degrees(np.arctan2(truth["vy"], truth["vx"]))
    )
    ok = moving & np.isfinite(head_err)
    out["heading_of_motion"] = {
        "min_speed_mps": float(min_speed_mps),
        "n_frames": int(ok.sum()),
        "mae_deg": float(np.mean(np.abs(head_err[ok]))) if ok.any() else None,
        "rmse_deg": float(np.sqrt(np.mean(head_err[ok] ** 2))) if ok.any() else None,
        "max_abs_deg": float(np.max(np.abs(head_err[ok]))) if ok.any() else None,
        "bias_deg": float(np.mean(head_err[ok])) if ok.any() else None,
    }
    return out


def align_pose_truth(
    poses: Any,
    estimate: str | os.PathLike[str],
    config: Any,
    *,
    name: str | None = None,
    smooth_s: float = 0.3,
    search_s: tuple[float, float] | None = None,
    require_variation: bool = False,
) -> Any:
    """Clock offset of a pose truth (``RadarPoses``) against an estimate table.

    Matched on every axis of the estimate that varies (:func:`estimate_axes`: ``vx`` and,
    when the table has them, ``vy``, ``vz``, the yaw rate) against the same axes of the
    radar's motion from the poses (:func:`mmphase.truth.poses.radar_velocity_axes`), by
    :func:`mmphase.truth.alignment.align_time_offset_axes`: a turn at a constant forward speed is
    aligned by its turn (``vx`` alone left a differential-drive turn at 0.3 m/s 0.37 s off
    on simulated Vicon markers).

    Parameters
    ----------
    require_variation : bool
        Refuse (:class:`~mmphase.errors.DataError`) when no axis varies enough to pin the
        offset, rather than return the flat profiles' best match.

    Returns
    -------
    mmphase.truth.alignment.Alignment
    """
    from mmphase.truth.alignment import AlignOptions, align_time_offset_axes
    from mmphase.truth.poses import radar_velocity_axes

    series, values = estimate_axes(estimate, name)
    return align_time_offset_axes(
        radar_velocity_axes(poses, smooth_s),
        values,
        series.frame,
        config,
        AlignOptions(search_s=search_s, require_variation=require_variation),
        name=series.name,
        source=series.source,
    )


@dataclass(eq=False)
class PlanarInputs:
    """The planar part of an evaluation (what :func:`evaluate_planar` computed).

    Attributes
    ----------
    truth : VectorTruth or None
    estimates : list of VectorEstimate
        Reindexed onto the truth's frames.
    metrics : dict
        Method name -> :func:`vector_metrics` result.
    trajectories : dict
        Method name -> :class:`~mmphase.evaluate.trajectory.TrajectoryErrors`.
    """

    truth: VectorTruth | None
    estimates: list[VectorEstimate]
    metrics: dict[str, Any]
    trajectories: dict[str, Any]

    def json(self) -> dict[str, Any]:
        """``metrics.json`` parts: ``planar`` and ``trajectory`` (omitted when empty)."""
        out: dict[str, Any] = {}
        if self.metrics:
            out["planar"] = self.metrics
        if self.trajectories:
            out["trajectory"] = {name: r.metrics for name, r in self.trajectories.items()}
        return out


def evaluate_planar(
    estimates: list[VectorEstimate],
    truth: VectorTruth | None,
    *,
    trajectories: Sequence[tuple[str, Path]] = (),
    truth_trajectory: str | os.PathLike[str] | None = None,
    align: str = "se2",
    delta_m: float = 0.5,
    delta_s: float = 1.0,
    min_speed_mps: float = 0.05,
) -> PlanarInputs:
    """Per-axis metrics of every planar estimate and trajectory errors of every
    trajectory (``(name, TUM path)``) against ``truth_trajectory``."""
    metrics: dict[str, Any] = {}
    reindexed = []
    if truth is not None:
        for est in estimates:
            m, r = vector_metrics(est, truth, min_speed_mps=min_speed_mps)
            metrics[est.name] = m
            reindexed.append(r)
    trajs: dict[str, Any] = {}
    if trajectories:
        if truth_trajectory is None:
            raise DataError("trajectory errors need truth_trajectory (the truth's TUM poses)")
        from mmphase.evaluate.trajectory import trajectory_errors

        for name, path in trajectories:
            trajs[name] = trajectory_errors(
                path, truth_trajectory, align=align, delta_m=delta_m, delta_s=delta_s
            )
    return PlanarInputs(truth, reindexed, metrics, trajs)
