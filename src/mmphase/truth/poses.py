"""Planar ground truth: a pose trajectory of the radar to per-frame ``vx, vy, vz, yaw rate``.

The output is the radar's mean velocity over each frame's active chirps, in its own
moving REP 103 frame (x forward along the boresight, y left, z up), and its mean yaw rate
(counter-clockwise), the columns of the simulator's ``groundtruth.csv``:
``frame,time_s,velocity_mps,velocity_x_mps,velocity_y_mps,velocity_z_mps,yaw_rate_rps``
(``velocity_mps`` = ``velocity_x_mps``).

Pose sources (:class:`RadarPoses`, world z up):

- a TUM trajectory of the radar frame (``t x y z qx qy qz qw``; the orientation is used):
  :func:`poses_from_tum`;
- three or more markers whose positions in the radar frame are known (a layout):
  :func:`poses_from_markers` fits the rigid-body pose per sample (Kabsch);
- three or more markers without a layout, with the radar's mount relative to them:
  :func:`poses_from_markers` with ``mount``: the body frame has z up (the world's), x
  along the initial direction of motion and its origin at the markers' centroid; the radar
  sits at ``(FWD, LEFT)`` in it with its boresight ``YAW`` degrees counter-clockwise.

Velocities come from a Savitzky-Golay derivative of the positions and of the unwrapped
heading (window ``smooth_s``, order 3, as
:func:`mmphase.truth.motion_capture.forward_velocity`), turned into the radar frame with
the (smoothed) heading and averaged over each frame window.
The yaw is the heading about world z: the tilt of the radar is ignored (planar motion).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mmphase.errors import DataError
from mmphase.files import atomic_path
from mmphase.files.reading import MAX_CONFIG_BYTES, read_bounded_text
from mmphase.io.tum import quaternion_to_yaw, read_tum
from mmphase.radar.mount import Mount
from mmphase.truth.motion_capture import (
    DEFAULT_MAX_GAP_S,
    DEFAULT_POLYORDER,
    DEFAULT_SMOOTH_S,
    Trajectory,
    fill_gaps,
    true_runs,
)
from mmphase.velocity.results import ForwardVelocity

VECTOR_TRUTH_COLUMNS = (
    "frame",
    "time_s",
    "velocity_mps",
    "velocity_x_mps",
    "velocity_y_mps",
    "velocity_z_mps",
    "yaw_rate_rps",
)
"""Columns of a planar per-frame truth CSV (the simulator's ``groundtruth.csv``)."""


@dataclass(frozen=True, eq=False)
class RadarPoses:
    """The radar frame's pose over time (world z up).

    Attributes
    ----------
    time_s : ndarray, shape (N,)
        Trajectory clock, s, increasing.
    position : ndarray, shape (N, 3)
        Radar origin in world axes, m; NaN where unknown.
    yaw : ndarray, shape (N,)
        Heading of the boresight about world z, rad, unwrapped; NaN where unknown.
    source : str
    warnings : tuple of str
    """

    time_s: np.ndarray
    position: np.ndarray
    yaw: np.ndarray
    source: str = "<memory>"
    warnings: tuple[str, ...] = ()


@dataclass(frozen=True, eq=False)
class VectorTruth:
    """Per-frame planar truth on the radar clock.

    Attributes
    ----------
    frame : ndarray of int, shape (F,)
    time_s : ndarray, shape (F,)
    velocity : ndarray, shape (F, 3)
        Mean ``(vx, vy, vz)`` in the radar frame, m/s; NaN = no truth.
    yaw_rate : ndarray, shape (F,)
        Mean yaw rate, rad/s.
    source : str
    """

    frame: np.ndarray
    time_s: np.ndarray
    velocity: np.ndarray
    yaw_rate: np.ndarray
    source: str = "<memory>"


def poses_from_tum(path: str | os.PathLike[str]) -> RadarPoses:
    """Poses of a TUM trajectory of the radar frame (times relative to the first line)."""
    traj = read_tum(path)
    t, q = traj.time_s, traj.quaternion_xyzw
    if t.size < 3:
        raise DataError(f"{traj.source}: fewer than 3 poses")
    norm = np.linalg.norm(q, axis=1)
    yaw = np.unwrap(quaternion_to_yaw(q / norm[:, None]))
    return RadarPoses(t - t[0], traj.position_m, yaw, traj.source)


def read_marker_layout(path: str | os.PathLike[str]) -> dict[str, tuple[float, float, float]]:
    """Marker positions in the radar frame (REP 103, m) from a JSON file.

    Either ``{"M1": [x, y, z], ...}`` (x forward, y left, z up) or a simulator's
    ``simulation.json``, whose ``vicon_markers`` are (right, forward, up) from the radar.
    """
    p = Path(path)
    try:
        doc = json.loads(read_bounded_text(p, "marker layout", MAX_CONFIG_BYTES))
    except FileNotFoundError:
        raise DataError(f"{p}: marker layout not found") from None
    except json.JSONDecodeError as exc:
        raise DataError(f"{p}: malformed JSON: {exc.msg}") from None
    if isinstance(doc, Mapping) and "vicon_markers" in doc:
        sim = doc["vicon_markers"]
        return {name: (float(v[1]), -float(v[0]), float(v[2])) for name, v in sim.items()}
    if not isinstance(doc, Mapping) or not doc:
        raise DataError(f"{p}: expected {{marker: [x, y, z], ...}}")
    out = {}
    for name, v in doc.items():
        try:
            xyz = tuple(float(c) for c in v)
        except (TypeError, ValueError):
            raise DataError(f"{p}: marker {name!r}: expected [x, y, z]") from None
        if len(xyz) != 3 or not all(math.isfinite(c) for c in xyz):
            raise DataError(f"{p}: marker {name!r}: expected three finite numbers")
        out[str(name)] = xyz
    return out


def _match_markers(traj: Trajectory, layout: Mapping[str, tuple]) -> list[int]:
    idx = []
    for name in layout:
        hits = [k for k, m in enumerate(traj.markers) if m == name or m.split(":")[-1] == name]
        if not hits:
            raise DataError(
                f"{traj.source}: no marker {name!r} of the layout (markers: "
                f"{', '.join(traj.markers)})"
            )
        idx.append(hits[0])
    return idx


def _kabsch(body: np.ndarray, world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation R and translation p with world ~ R body + p (least squares)."""
    cb, cw = body.mean(axis=0), world.mean(axis=0)
    h = (body - cb).T @ (world - cw)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    rot = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return rot, cw - rot @ cb


def poses_from_markers(
    traj: Trajectory,
    *,
    layout: Mapping[str, tuple[float, float, float]] | None = None,
    mount: Mount | None = None,
    max_gap_s: float = DEFAULT_MAX_GAP_S,
) -> RadarPoses:
    """The radar's pose from three or more markers of a rigid body.

    Parameters
    ----------
    traj : Trajectory
        Marker positions (world z up).
    layout : mapping, optional
        Marker name -> position in the radar frame (REP 103, m). The pose is then the
        least-squares rigid fit per sample (at least 3 markers seen).
    mount : Mount, optional
        Without a layout: the radar relative to the markers' body frame (z up, x along the
        initial direction of motion, origin at the markers' centroid). Default (0, 0, 0).
    max_gap_s : float
        Marker gaps up to this long are interpolated first.
    """
    pos = fill_gaps(traj.time_s, traj.positions_m, max_gap_s)
    warnings: list[str] = []
    if layout is not None:
        idx = _match_markers(traj, layout)
        body = np.array([layout[name] for name in layout], dtype=float)
        pos = pos[:, idx, :]
    else:
        if pos.shape[1] < 3:
            raise DataError(
                f"{traj.source}: a pose needs at least 3 markers, got {pos.shape[1]} "
                "(or give a TUM trajectory of the radar)"
            )
        full = np.flatnonzero(np.all(np.isfinite(pos), axis=(1, 2)))
        if full.size < 3:
            raise DataError(f"{traj.source}: no sample sees every marker")
        ref = pos[full[0]]
        centroid = ref.mean(axis=0)
        # body x: the initial direction of motion (horizontal), from the centroid path
        cen = np.nanmean(pos, axis=1)
        moved = np.linalg.norm(cen[:, :2] - cen[full[0], :2], axis=1)
        far = np.flatnonzero(np.nan_to_num(moved, nan=0.0) > 0.05)
        if far.size == 0:
            raise DataError(f"{traj.source}: the markers never move 5 cm: no direction of motion")
        d = cen[far[0], :2] - cen[full[0], :2]
        heading = math.atan2(d[1], d[0])
        c, s = math.cos(heading), math.sin(heading)
        to_body = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        body_markers = (ref - centroid) @ to_body.T  # marker positions in the body frame
        fwd, left, yaw_deg = (mount or Mount()).as_tuple()
        g = math.radians(yaw_deg)
        # marker positions in the radar frame: body -> radar (translate, then rotate by -g)
        cg, sg = math.cos(g), math.sin(g)
        shifted = body_markers - np.array([fwd, left, 0.0])
        body = np.stack(
            [
                cg * shifted[:, 0] + sg * shifted[:, 1],
                -sg * shifted[:, 0] + cg * shifted[:, 1],
                shifted[:, 2],
            ],
            axis=1,
        )
        warnings.append(
            f"{traj.source}: radar frame from the markers: x along the initial motion "
            f"(heading {math.degrees(heading):.1f} deg in world axes), mount "
            f"({fwd}, {left}, {yaw_deg} deg) from the markers' centroid"
        )
    n = len(traj.time_s)
    position = np.full((n, 3), np.nan)
    yaw = np.full(n, np.nan)
    for k in range(n):
        seen = np.all(np.isfinite(pos[k]), axis=1)
        if seen.sum() < 3:
            continue
        rot, p = _kabsch(body[seen], pos[k, seen])
        position[k] = p
        yaw[k] = math.atan2(rot[1, 0], rot[0, 0])
    ok = np.isfinite(yaw)
    if ok.sum() < 3:
        raise DataError(f"{traj.source}: fewer than 3 samples with 3 markers seen")
    yaw[ok] = np.unwrap(yaw[ok])
    return RadarPoses(traj.time_s, position, yaw, traj.source, tuple(warnings))


def _savgol_derivative(
    t: np.ndarray, values: np.ndarray, smooth_s: float, polyorder: int
) -> tuple[np.ndarray, np.ndarray]:
    """Smoothed values and derivatives per contiguous valid run (NaN elsewhere)."""
    from scipy.signal import savgol_filter

    dt = float(np.median(np.diff(t)))
    window = max(round(smooth_s / dt) | 1, polyorder + 2 + (polyorder + 2 + 1) % 2)
    smooth = np.full(values.shape, np.nan)
    deriv = np.full(values.shape, np.nan)
    valid = np.all(np.isfinite(values.reshape(len(t), -1)), axis=1)
    for a, b in true_runs(valid):
        if b - a < window:
            continue
        smooth[a:b] = savgol_filter(values[a:b], window, polyorder, axis=0)
        deriv[a:b] = savgol_filter(values[a:b], window, polyorder, deriv=1, delta=dt, axis=0)
    return smooth, deriv


def _uniform_poses(poses: RadarPoses) -> RadarPoses:
    """The poses on a uniform grid of their median step (linear interpolation) when the
    sampling is irregular (> 1 % jitter); grid points in gaps over 2 steps are NaN."""
    t = poses.time_s
    dt = np.diff(t)
    step = float(np.median(dt))
    if np.max(np.abs(dt - step)) <= 0.01 * step:
        return poses
    grid = t[0] + step * np.arange(math.floor((t[-1] - t[0]) / step + 1e-9) + 1)
    i = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, len(t) - 2)
    gap = (t[i + 1] - t[i]) > 2 * step + 1e-12

    def resample(x: np.ndarray) -> np.ndarray:
        out = np.interp(grid, t, x)
        bad = np.interp(grid, t, (~np.isfinite(x)).astype(float)) > 0
        out[gap | bad] = np.nan
        return out

    position = np.stack([resample(poses.position[:, k]) for k in range(3)], axis=1)
    return RadarPoses(grid, position, resample(poses.yaw), poses.source, poses.warnings)


def radar_velocity_signal(
    poses: RadarPoses,
    smooth_s: float = DEFAULT_SMOOTH_S,
    polyorder: int = DEFAULT_POLYORDER,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The radar's velocity in its own frame and its yaw rate, per (uniform) pose sample.

    Returns
    -------
    time_s : ndarray, shape (N,)
    velocity : ndarray, shape (N, 3)
        ``(vx, vy, vz)``, m/s; NaN near gaps.
    yaw_rate : ndarray, shape (N,)
        rad/s.
    """
    if smooth_s <= 0 or not math.isfinite(smooth_s):
        raise DataError(f"smoothing window must be positive, got {smooth_s}")
    poses = _uniform_poses(poses)
    t = poses.time_s
    _, vel_world = _savgol_derivative(t, poses.position, smooth_s, polyorder)
    yaw_s, yaw_rate = _savgol_derivative(t, poses.yaw[:, None], smooth_s, polyorder)
    yaw_s, yaw_rate = yaw_s[:, 0], yaw_rate[:, 0]
    c, s = np.cos(yaw_s), np.sin(yaw_s)
    body = np.stack(
        [
            c * vel_world[:, 0] + s * vel_world[:, 1],
            -s * vel_world[:, 0] + c * vel_world[:, 1],
            vel_world[:, 2],
        ],
        axis=1,
    )
    return t, body, yaw_rate


def radar_velocity_axes(
    poses: RadarPoses,
    smooth_s: float = DEFAULT_SMOOTH_S,
    polyorder: int = DEFAULT_POLYORDER,
) -> dict[str, ForwardVelocity]:
    """:func:`radar_velocity_signal` as one signal per axis, for clock alignment.

    Returns
    -------
    dict
        ``vx``, ``vy``, ``vz`` (m/s, radar frame) and ``yaw_rate`` (rad/s), each a
        :class:`~mmphase.velocity.results.ForwardVelocity` on the trajectory's clock (its
        ``frame_means`` give per-frame means; ``axis`` is nominal).
    """
    t, body, yaw_rate = radar_velocity_signal(poses, smooth_s, polyorder)
    columns = {"vx": body[:, 0], "vy": body[:, 1], "vz": body[:, 2], "yaw_rate": yaw_rate}
    axis = np.array([1.0, 0.0, 0.0])
    return {a: ForwardVelocity(t, x, axis, poses.source) for a, x in columns.items()}


def vector_truth(
    poses: RadarPoses,
    config,
    *,
    frames: np.ndarray | int | None = None,
    time_offset_s: float = 0.0,
    smooth_s: float = DEFAULT_SMOOTH_S,
    polyorder: int = DEFAULT_POLYORDER,
    substeps: int = 16,
) -> VectorTruth:
    """Per-frame mean radar-frame velocity and yaw rate over each frame's active chirps.

    Parameters
    ----------
    poses : RadarPoses
    config : RadarConfig
        ``frame_period_s`` and ``active_frame_time_s``.
    frames : ndarray of int or int, optional
        Default: every frame whose window the poses cover.
    time_offset_s : float
        Trajectory time minus radar time, s.
    smooth_s, polyorder
        Savitzky-Golay derivative window (s) and order.
    substeps : int
        Samples per window for the mean.
    """
    t, body, yaw_rate = radar_velocity_signal(poses, smooth_s, polyorder)
    window = config.active_frame_time_s
    if frames is None:
        end = t[-1] - time_offset_s - window
        frames = max(0, math.floor(end / config.frame_period_s + 1e-9) + 1)
    idx = np.arange(frames) if isinstance(frames, int | np.integer) else np.asarray(frames, int)
    starts = idx * config.frame_period_s
    q = (np.arange(substeps) + 0.5) / substeps * window
    tq = (starts[:, None] + time_offset_s + q[None, :]).reshape(-1)
    inside = (tq >= t[0]) & (tq <= t[-1])

    def sample(x: np.ndarray) -> np.ndarray:
        out = np.interp(tq, t, np.nan_to_num(x, nan=0.0))
        bad = np.interp(tq, t, (~np.isfinite(x)).astype(float)) > 0
        out[bad | ~inside] = np.nan
        return out.reshape(len(idx), substeps).mean(axis=1)

    velocity = np.stack([sample(body[:, k]) for k in range(3)], axis=1)
    return VectorTruth(idx, starts, velocity, sample(yaw_rate), poses.source)


def write_vector_truth_csv(truth: VectorTruth, path: str | os.PathLike[str]) -> Path:
    """Write the planar truth CSV (:data:`VECTOR_TRUTH_COLUMNS`) atomically."""
    out = Path(path)

    def cell(x: float) -> str:
        return f"{x:.6f}" if math.isfinite(x) else ""

    try:
        with atomic_path(out) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
            fh.write(",".join(VECTOR_TRUTH_COLUMNS) + "\n")
            for k in range(len(truth.frame)):
                vx, vy, vz = truth.velocity[k]
                fh.write(
                    f"{int(truth.frame[k])},{truth.time_s[k]:.6f},{cell(vx)},{cell(vx)},"
                    f"{cell(vy)},{cell(vz)},{cell(truth.yaw_rate[k])}\n"
                )
    except OSError as exc:
        raise DataError(f"{out}: cannot write: {exc.strerror}") from None
    return out


def read_vector_truth_csv(path: str | os.PathLike[str]) -> VectorTruth | None:
    """Read a per-frame truth CSV with the planar columns; None when it has none of them
    (a forward-only ``frame,time_s,velocity_mps`` truth)."""
    from mmphase.io.tables import read_estimates

    table = read_estimates(path)
    names = table.dtype.names or ()
    if "velocity_y_mps" not in names:
        return None

    def col(name: str) -> np.ndarray:
        if name in names:
            return np.asarray(table[name], dtype=float)
        return np.full(len(table), np.nan)

    vx = col("velocity_x_mps") if "velocity_x_mps" in names else col("velocity_mps")
    velocity = np.stack([vx, col("velocity_y_mps"), col("velocity_z_mps")], axis=1)
    return VectorTruth(
        np.asarray(table["frame"], dtype=int),
        np.asarray(table["time_s"], dtype=float),
        velocity,
        col("yaw_rate_rps"),
        str(path),
    )
