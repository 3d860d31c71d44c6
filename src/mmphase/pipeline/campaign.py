"""Campaigns: many runs estimated and evaluated as tasks on Dask, with per-run and pooled results.

A campaign is a directory with one sub-directory per run (what ``mmphase simulate``
writes is one), or a manifest (CSV or TOML) naming each run's files and options.
:func:`discover_campaign` finds the runs, :func:`check_runs` checks every one of them
before any work (config, capture size, truth and IMU files, methods and options; both
in :mod:`mmphase.pipeline.runs`, with the methods and the fingerprints),
:func:`run_campaign` runs them on a ``dask.distributed`` client and writes, per run,
``OUT/<run>/`` exactly as ``mmphase estimate`` + ``imu`` + ``evaluate`` would by hand, and
the campaign's ``campaign.json`` and ``campaign.md`` (:mod:`mmphase.pipeline.report`).

Methods are pluggable: a name maps to a function.

- *Frame methods* run frame by frame on the capture and can be split by frame ranges:
  any name :func:`mmphase.velocity.make_estimator` knows (``phase``, ``doppler``,
  ``doppler-interp``, and whatever it learns later), or a plug-in ``NAME`` the caller
  gives as ``NAME=package.module:factory`` (``batch --plugin``, the ``plugins`` argument
  of :func:`check_runs`; never a manifest) where ``factory(config, **options)`` returns
  an object with ``process_raw(values, frame_index)`` giving rows with ``.row()``
  (importable on every worker).
- *Run methods* take the whole run at once (:data:`RUN_METHODS`; ``imu``: the IMU
  baseline of ``mmphase imu``; ``learned``: the learned baseline of ``mmphase estimate
  --method learned``, with the run's IMU log when it has one, needs the ``learned`` extra).

Long runs are split into chunks of ``chunk_frames`` frames; each chunk starts its
estimators ``overlap_frames`` frames early (the reflector tracks warm up) and keeps only
its own frames. The stitched estimate equals the whole-run estimate within
:data:`SPLIT_TOLERANCE_MPS` on the frames both estimate (tested).

Examples
--------
>>> plan_chunks(10, chunk_frames=4, overlap_frames=2)
[(0, 4, 0), (4, 8, 2), (8, 10, 6)]
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mmphase.errors import ConfigError, MmphaseError
from mmphase.evaluate.metrics import DEFAULT_BAND_EDGES_MPS
from mmphase.files import PendingDir, atomic_path
from mmphase.files.dirs import relocate_paths, relocate_text, remove_stale_dirs
from mmphase.files.text import printable
from mmphase.pipeline.results import AXES_FILE, CampaignResult, failed_record, read_campaign
from mmphase.pipeline.run import (
    ESTIMATES_DIR,
    RunOptions,
    estimate_frames,
    evaluate_run,
    write_baseline,
    write_estimate_table,
)
from mmphase.pipeline.runs import (
    DEFAULT_METHODS,
    OUTPUT_DIGESTS,
    RADAR_RUN_METHODS,
    RUN_FILE,
    RUN_METHODS,
    CheckedRun,
    RunSpec,
    check_run,
    check_runs,
    discover_campaign,
    estimator_options,
    fingerprint,
    frame_estimator,
    frame_options,
    is_complete,
    load_run_config,
    method_name,
    motion_overrides,
    open_run_capture,
    output_digests,
    parse_methods,
    read_manifest,
    resume_problem,
    run_from_directory,
    run_holes,
    run_stack,
    truth_motion,
    vector_motion,
    with_motion_defaults,
    write_dataset_truth,
)

LOG = logging.getLogger(__name__)
"""Where a campaign's notes go when the caller gives no ``log``."""
DEFAULT_CHUNK_FRAMES = 1000
"""Frames per task when a run is split (independent of the number of workers, so the
results do not depend on the cluster)."""
DEFAULT_OVERLAP_FRAMES = 8
"""Frames each chunk after the first estimates before its own (track warm-up)."""
SPLIT_TOLERANCE_MPS = 1e-3
"""A split run's velocities equal the whole-run estimate within this (m/s) on the frames
both estimate (see ``tests/test_campaign.py``)."""


# ====================================================================== tasks
def plan_chunks(
    n_frames: int,
    chunk_frames: int = DEFAULT_CHUNK_FRAMES,
    overlap_frames: int = DEFAULT_OVERLAP_FRAMES,
) -> list[tuple[int, int, int]]:
    """Frame ranges of a run's tasks: ``(start, stop, warm_start)``.

    Each task estimates frames ``warm_start .. stop - 1`` and keeps ``start .. stop - 1``;
    ``warm_start = max(0, start - overlap_frames)``.
    """
    if chunk_frames < 1 or overlap_frames < 0:
        raise ConfigError(
            f"chunk frames must be >= 1 and overlap >= 0, got {chunk_frames}, {overlap_frames}"
        )
    return [
        (a, min(a + chunk_frames, n_frames), max(0, a - overlap_frames))
        for a in range(0, n_frames, chunk_frames)
    ]


def estimate_chunk(
    spec: RunSpec, methods: Sequence[str], start: int, stop: int, warm_start: int
) -> dict[str, Any]:
    """Estimate frames ``warm_start .. stop-1`` of a run with every frame method (each
    frame decoded once) and keep ``start .. stop-1`` (a Dask task).

    Returns
    -------
    dict
        ``rows`` (method name -> list of row dicts), ``frames``, ``seconds`` (wall time
        of the estimation), ``cpu_seconds`` (CPU time of the task's thread) and
        ``worker`` (process id).
    """
    from mmphase.velocity import kernels

    t0 = time.perf_counter()
    c0 = time.thread_time()  # the task's own thread (the worker's comms are others)
    # a worker's first task decides its kernels (the numba ones for a long chunk, when
    # installed and compiled: the choice ``mmphase estimate`` makes for a run that long)
    kernels.expect_frames(stop - warm_start)
    config = load_run_config(spec)
    stack = run_stack(spec)  # a stacked run is one chunk (its windows span chunks)
    estimators = {
        method_name(m): frame_estimator(config, m, frame_options(spec, config, m), stack)
        for m in methods
        if m not in RUN_METHODS
    }
    holes = run_holes(spec)  # a dataset run's zero-filled frames: no estimate
    if holes and stack is not None:  # left out of the windows
        estimators = {m: e.leave_out(holes) for m, e in estimators.items()}
    elif holes:
        from mmphase.velocity.api import SkipFrames

        estimators = {m: SkipFrames(e, holes) for m, e in estimators.items()}
    with open_run_capture(spec, config) as capture:
        stop = min(stop, len(capture))
        rows = estimate_frames(
            capture, estimators, start=start, stop=stop, warm_start=warm_start, as_rows=True
        )
    return {
        "rows": rows,
        "frames": stop - start,
        "seconds": time.perf_counter() - t0,
        "cpu_seconds": time.thread_time() - c0,
        "worker": os.getpid(),
    }


def _stitch(chunks: Sequence[Mapping[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    out: dict[str, list[dict[str, Any]]] = {}
    for c in chunks:
        for m, rows in c["rows"].items():
            out.setdefault(m, []).extend(rows)
    return out


PLANAR_TRUTH_FILE = "truth_planar.csv"
"""A run's per-frame vx, vy, vz, yaw-rate truth from its TUM poses (``mmphase truth
--motion planar`` of the run's truth against its reference estimate)."""
ODOMETRY_DIR = "odometry"


def _planar_truth(
    spec: RunSpec, config: Any, reference: Path, out: Path, options: RunOptions
) -> tuple[Path, float]:
    """``mmphase truth TRUTH.tum --motion planar --config CFG --estimate REFERENCE`` into
    ``out/truth_planar.csv`` (clock aligned as that command aligns it: a known
    ``time_offset_s``, ``align = none``, else auto against the reference estimate).

    Returns the file and the truth's time offset, s.
    """
    from mmphase.evaluate.metrics import read_estimates_csv
    from mmphase.evaluate.vector import align_pose_truth
    from mmphase.truth.poses import poses_from_tum, vector_truth, write_vector_truth_csv

    if spec.truth is None:
        raise MmphaseError(f"run {spec.name}: no truth poses")
    smooth = options.smooth_s
    poses = poses_from_tum(spec.truth)
    estimate = read_estimates_csv(reference)
    if options.time_offset_s is not None:
        offset = float(options.time_offset_s)
    elif options.align == "none":
        offset = 0.0
    else:  # the speed vector's profile when the reference estimate has one
        alignment = align_pose_truth(
            poses, reference, config, smooth_s=smooth, search_s=options.search_s
        )
        offset = alignment.time_offset_s
    truth = vector_truth(
        poses, config, frames=estimate.frame, time_offset_s=offset, smooth_s=smooth
    )
    return write_vector_truth_csv(truth, out / PLANAR_TRUTH_FILE), offset


def run_odometry(spec: RunSpec, config: Any, estimate: Path, out: Path) -> Any:
    """``mmphase odometry EST.csv --config CFG`` (with ``--imu`` the run's IMU log when the
    estimate has no yaw rate) into ``out``; returns the Odometry.

    Raises
    ------
    MmphaseError
        No frame with an estimate, an IMU log that does not cover the frames.
    """
    from mmphase.odometry.integrate import gyro_heading, integrate, read_frame_velocities, write_tum

    velocities, _ = read_frame_velocities(estimate)
    if spec.settings.get("odometry") == "6dof" and spec.imu is not None:
        return _run_rio(spec, config, velocities, out)
    gyro = None
    if not velocities.has_yaw_rate and spec.imu is not None:
        from mmphase.io.imu_csv import read_imu_csv

        offset = spec.settings.get("imu_time_offset_s", 0.0)
        gyro = gyro_heading(read_imu_csv(spec.imu), time_offset_s=offset)
    odo = integrate(velocities, gyro=gyro, sample_offset_s=config.active_frame_time_s / 2)
    write_tum(odo, out)
    return odo


def _run_rio(spec: RunSpec, config: Any, velocities: Any, out: Path) -> Any:
    """``mmphase odometry EST.csv --imu IMU --motion 6dof [--imu-extrinsic X]`` into ``out``."""
    from mmphase.io.imu_csv import read_imu_csv
    from mmphase.odometry.imu_preint import Extrinsic
    from mmphase.odometry.rio import RioOptions, rio_odometry, write_rio_tum

    assert spec.imu is not None
    sim_text, sim_offset = simulated_imu(spec.imu)
    text = spec.settings.get("imu_extrinsic", sim_text)
    walks = simulated_imu_walks(spec.imu)
    options = RioOptions(
        extrinsic=Extrinsic() if text is None else Extrinsic.parse(str(text)),
        sample_offset_s=config.active_frame_time_s / 2,
        time_offset_s=float(spec.settings.get("imu_time_offset_s", sim_offset)),
        gyro_walk=walks.get("gyro_walk", RioOptions.gyro_walk),
        accel_walk=walks.get("accel_walk", RioOptions.accel_walk),
    )
    odo = rio_odometry(velocities, read_imu_csv(spec.imu), options)
    write_rio_tum(odo, out)
    return odo


def _simulation_meta(imu: Path) -> dict[str, Any]:
    """The ``simulation.json`` beside an IMU log (empty when there is none or it is not a
    JSON object): what the simulator recorded of the IMU it drew."""
    import json

    try:
        meta = json.loads((imu.parent / "simulation.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return meta if isinstance(meta, dict) else {}


def simulated_imu(imu: Path) -> tuple[str | None, float]:
    """The extrinsic ``X,Y,Z,ROLL,PITCH,YAW`` (m, deg) and the IMU time offset, s, of a
    6-DoF simulated recording (its ``simulation.json`` beside the IMU log); ``(None, 0)``
    for any other log. The simulator's IMU sample is the mean over the interval ending at
    its stamp: its middle is half a sample period earlier (IMU minus radar time ``+dt/2``)."""
    meta = _simulation_meta(imu)
    try:
        ext = meta["imu_extrinsic"]
        values = [float(x) for x in (*ext["translation_m"], *ext["rpy_deg"])]
        rate = float(meta["imu_rate_hz"])
    except (ValueError, KeyError, TypeError):
        return None, 0.0
    if len(values) != 6 or not rate > 0:
        return None, 0.0
    return ",".join(f"{v:g}" for v in values), 0.5 / rate


def simulated_imu_walks(imu: Path) -> dict[str, float]:
    """The bias random walks of a 6-DoF simulated recording's IMU (its ``simulation.json``
    ``imu_bias_walk``) as :class:`mmphase.odometry.rio.RioOptions` ``gyro_walk`` and
    ``accel_walk`` (per sqrt(s) = /sqrt(Hz)), what a data sheet gives for a real IMU; empty
    for any other log or a walk of 0 (the odometry's defaults then)."""
    meta = _simulation_meta(imu)
    try:
        walk = meta["imu_bias_walk"]
        values = {
            "gyro_walk": float(walk["gyro_radps_per_sqrt_s"]),
            "accel_walk": float(walk["accel_mps2_per_sqrt_s"]),
        }
    except (ValueError, KeyError, TypeError):
        return {}
    return {k: v for k, v in values.items() if 0 < v < 1e3}


def _planar_inputs(
    spec: RunSpec,
    config: Any,
    paths: Mapping[str, Path],
    truth_csv: Path | None,
    poses_truth: Path | None,
    out: Path,
    warnings: list[str],
) -> Any:
    """Per-axis errors of the run's vector estimates against a per-frame planar truth and,
    with the radar's TUM poses, trajectory errors of their odometry: what ``mmphase
    evaluate --truth TRUTH.csv --trajectory NAME=odometry/NAME.tum --truth-trajectory
    TRUTH.tum`` adds. None when the truth has no per-axis columns."""
    from mmphase.evaluate.vector import evaluate_planar, read_vector_estimate
    from mmphase.truth.poses import read_vector_truth_csv

    truth = read_vector_truth_csv(truth_csv) if truth_csv is not None else None
    if truth is None:
        warnings.append(
            "no per-axis metrics: the truth has no velocity_y_mps (give a per-frame planar "
            "truth CSV or the radar's TUM poses)"
        )
        return None
    vector = [v for n, p in paths.items() if (v := read_vector_estimate(p, n)) is not None]
    planar = evaluate_planar(vector, truth)
    if poses_truth is not None:
        (out / ODOMETRY_DIR).mkdir(exist_ok=True)
        for v in vector:
            path = out / ODOMETRY_DIR / f"{v.name}.tum"
            try:  # a trajectory that cannot be scored costs its odometry only, not the run
                run_odometry(spec, config, paths[v.name], path)
                align = "se3" if spec.settings.get("odometry") == "6dof" else "se2"
                planar.trajectories.update(
                    evaluate_planar(
                        [],
                        None,
                        trajectories=[(v.name, path)],
                        truth_trajectory=poses_truth,
                        align=align,
                    ).trajectories
                )
            except MmphaseError as exc:
                warnings.append(f"odometry of {v.name} left out: {exc}")
                path.unlink(missing_ok=True)
    return planar


def write_axes_table(planar: Any, path: Path) -> Path:
    """``per_frame_axes.csv``: ``frame,time_s``, the truth (``truth_vx_mps``,
    ``truth_vy_mps``, ``truth_vz_mps``, ``truth_yaw_rate_rps``) and per vector method
    ``<name>_<axis>`` and ``<name>_<axis>_std`` (same units; empty = none), full precision."""
    import math

    from mmphase.evaluate.vector import AXES, truth_axes

    unit = {"vx": "mps", "vy": "mps", "vz": "mps", "yaw_rate": "rps"}
    truth = truth_axes(planar.truth)
    header = ["frame", "time_s", *(f"truth_{a}_{unit[a]}" for a in AXES)]
    cols = [planar.truth.frame, planar.truth.time_s, *(truth[a] for a in AXES)]
    for est in planar.estimates:
        for a in AXES:
            header += [f"{est.name}_{a}_{unit[a]}", f"{est.name}_{a}_std_{unit[a]}"]
            cols += [est.values[a], est.stds[a]]

    def cell(x: Any) -> str:
        x = float(x)
        return repr(x) if math.isfinite(x) else ""

    lines = [",".join(header)]
    for k in range(len(planar.truth.frame)):
        lines.append(",".join([str(int(cols[0][k]))] + [cell(c[k]) for c in cols[1:]]))
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _earlier_outputs(run_dir: Path) -> list[str]:
    """The files an earlier campaign wrote in ``run_dir`` (its ``run.json``'s ``outputs``):
    replaced or removed by the new run; every other file there is kept."""
    try:
        record = json.loads((run_dir / RUN_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    outputs = record.get("outputs") if isinstance(record, dict) else None
    return [str(p) for p in outputs if isinstance(p, str)] if isinstance(outputs, list) else []


def finish_run(
    spec: RunSpec,
    methods: Sequence[str],
    out_dir: str,
    inputs: Mapping[str, Any],
    options: RunOptions,
    *chunks: Mapping[str, Any],
) -> dict[str, Any]:
    """Write a run's outputs from its estimated chunks (a Dask task).

    ``OUT/<run>/estimates/<method>.csv`` (as ``mmphase estimate --out``; the IMU as
    ``mmphase imu --config --frames N``), then with a truth file the files of
    ``mmphase evaluate --estimate ... --truth TRUTH --config CFG --out OUT/<run>``
    (``metrics.json``, ``per_frame.csv``, ``truth_aligned.csv``, figures, ``report.md``),
    and ``run.json``: the record (status, metrics per method, timings, inputs, outputs).
    Written in a temporary directory moved into place when complete
    (:class:`mmphase.files.PendingDir`): its files replace their namesakes in an existing
    ``OUT/<run>/``, whose other files are kept.
    """
    from mmphase.evaluate.outputs import write_json

    t0 = time.perf_counter()
    c0 = time.thread_time()
    out = Path(out_dir)
    final = out / spec.name
    pending = PendingDir(final, force=True, replaces=_earlier_outputs(final))
    tmp = pending.tmp
    try:
        config = load_run_config(spec)
        n_frames = sum(int(c["frames"]) for c in chunks)
        warnings: list[str] = []
        paths = write_run_tables(spec, methods, config, _stitch(chunks), n_frames, tmp, warnings)
        t_est = time.perf_counter() - t0
        metrics: dict[str, Any] = {}
        planar_record: dict[str, Any] = {}
        spec = write_dataset_truth(spec, tmp)  # a dataset run's own truth, if it has one
        if spec.truth is not None:
            run_options = RunOptions.from_settings(
                spec.settings,
                band_edges_mps=options.band_edges_mps,
                figures=options.figures,
                compact_figures=True,
                title=f"mmphase evaluation: run {spec.name}",
            )
            metrics, planar_record = evaluate_run_truth(
                spec, methods, config, paths, tmp, warnings, run_options
            )
        files = sorted(str(p.relative_to(tmp)) for p in tmp.rglob("*") if p.is_file())
        relocate_text(tmp, tmp, final)  # the reports name the final paths, then the digests
        digests = output_digests(tmp, files)
        record = {
            "name": spec.name,
            "status": "ok",
            "error": None,
            "n_frames": n_frames,
            "methods": list(paths),
            "metrics": metrics,
            **planar_record,
            "warnings": warnings,
            "timings": _timings(chunks, t_est, time.perf_counter() - t0 - t_est, c0),
            "inputs": inputs,
            "outputs": [*files, RUN_FILE],
            OUTPUT_DIGESTS: digests,
        }
        record = relocate_paths(record, tmp, final)  # the files by their final path
        write_json(record, tmp / RUN_FILE)
        pending.commit()
        return record
    except BaseException:
        pending.discard()
        raise


def _timings(
    chunks: Sequence[Mapping[str, Any]], write_s: float, evaluate_s: float, cpu0: float
) -> dict[str, Any]:
    """``run.json``'s ``timings``: of the estimate tasks, the writing and the evaluation."""
    return {
        "estimate_s": sum(float(c["seconds"]) for c in chunks),
        "estimate_cpu_s": sum(float(c["cpu_seconds"]) for c in chunks),
        "write_s": write_s,
        "evaluate_s": evaluate_s,
        "finish_cpu_s": time.thread_time() - cpu0,
        "chunks": len(chunks),
        "workers": sorted({int(c["worker"]) for c in chunks}),
    }


def write_run_tables(
    spec: RunSpec,
    methods: Sequence[str],
    config: Any,
    rows: Mapping[str, Sequence[Mapping[str, Any]]],
    n_frames: int,
    out: Path,
    warnings: list[str],
) -> dict[str, Path]:
    """``out/estimates/<method>.csv`` of every method (frame methods from their stitched
    rows, run methods computed here); a run method that fails is left out with a warning.

    Returns method name -> table.
    """
    est_dir = out / ESTIMATES_DIR
    est_dir.mkdir()
    paths: dict[str, Path] = {}
    for m in methods:
        name = method_name(m)
        path = est_dir / f"{name}.csv"
        if m not in RUN_METHODS:
            # a planar / 3-D motion model's columns too, as `estimate --motion` writes
            motion = estimator_options(spec, m).get("motion", "forward")
            paths[name] = write_estimate_table(rows[name], path, motion)
            continue
        try:  # a bad IMU log costs that baseline only, not the radar results
            series = RUN_METHODS[m](spec, config, n_frames)
        except MmphaseError as exc:
            warnings.append(f"method {name} left out: {exc}")
            continue
        if isinstance(series, list):  # estimate rows (learned)
            # a model with a lateral output writes vy (no std), as `estimate` does:
            # its table then joins the per-axis metrics of a planar run
            lateral = any("velocity_y_mps" in r for r in series)
            paths[name] = write_estimate_table(series, path, "planar" if lateral else "forward")
        else:
            paths[name] = write_baseline(series, path)
    return paths


def evaluate_run_truth(
    spec: RunSpec,
    methods: Sequence[str],
    config: Any,
    paths: Mapping[str, Path],
    out: Path,
    warnings: list[str],
    options: RunOptions,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The run's tables against its truth (:func:`mmphase.pipeline.run.evaluate_run`), with
    per-axis and trajectory errors for its vector methods.

    Returns the metrics per method and the record's planar keys (``truth_time_offset_s``,
    ``planar``, ``trajectory``).
    """
    from mmphase.truth.motion_capture import detect_format

    if spec.truth is None:
        raise MmphaseError(f"run {spec.name}: no truth to evaluate against")
    s = spec.settings
    fmt = s.get("truth_format", "auto")
    fmt = detect_format(spec.truth) if fmt == "auto" else fmt
    vector = [method_name(m) for m in methods if vector_motion(spec, m)]
    radar = [m for m in methods if m not in RUN_METHODS] or [
        m for m in methods if m in RADAR_RUN_METHODS and method_name(m) in paths
    ]
    if not radar:
        raise MmphaseError(f"no radar estimate to evaluate: {'; '.join(warnings)}")
    reference = method_name(radar[0])
    planar_record: dict[str, Any] = {}
    truth, poses_truth, alignment = _run_truth(
        spec, fmt, bool(vector), config, paths[reference], out, options, planar_record
    )
    if poses_truth is not None:  # aligned already, as `evaluate --truth truth.csv`
        options = dataclasses.replace(options, align="none")
    planar = None
    if vector:
        truth_file = out / PLANAR_TRUTH_FILE if poses_truth is not None else spec.truth
        planar = _planar_inputs(
            spec, config, paths, truth_file if fmt == "frames" or poses_truth else None,
            poses_truth, out, warnings,
        )  # fmt: skip
    result = evaluate_run(
        paths, truth, config, out, options, reference=reference, planar=planar,
        alignment=alignment,
    )  # fmt: skip
    if planar is not None and planar.metrics:
        planar_record["planar"] = planar.metrics
        if planar.trajectories:
            planar_record["trajectory"] = {n: r.metrics for n, r in planar.trajectories.items()}
        write_axes_table(planar, out / AXES_FILE)
    return result.metrics["estimates"], planar_record


def _run_truth(
    spec: RunSpec,
    fmt: str,
    vector: bool,
    config: Any,
    reference: Path,
    out: Path,
    options: RunOptions,
    record: dict[str, Any],
) -> tuple[Any, Path | None, Any]:
    """The run's truth signal, the TUM poses of a planar truth (None otherwise) and a
    clock alignment found on them (None: :func:`evaluate_run` aligns)."""
    from mmphase.truth.motion_capture import load_truth

    if spec.truth is None:
        raise MmphaseError(f"run {spec.name}: no truth to evaluate against")
    if vector and truth_motion(spec, fmt, True) == "planar":
        # as `mmphase truth TUM --motion planar --estimate <reference>` writes it
        truth_csv, offset = _planar_truth(spec, config, reference, out, options)
        record["truth_time_offset_s"] = offset
        return load_truth(truth_csv), spec.truth, None
    if spec.settings.get("truth_motion") != "planar":
        truth = load_truth(
            spec.truth,
            format=spec.settings.get("truth_format", "auto"),
            forward_axis=spec.settings.get("forward_axis"),
            max_gap_s=options.max_gap_s,
            smooth_s=options.smooth_s,
            markers=spec.settings.get("markers"),
        )
        return truth, None, None
    from mmphase.truth.poses import poses_from_tum, radar_velocity_axes

    # forward methods on a TUM of the radar: its vx, all axes aligned
    forward_poses = poses_from_tum(spec.truth)
    truth = radar_velocity_axes(forward_poses, options.smooth_s)["vx"]
    alignment = None
    if options.align_for(truth) == "auto" and options.time_offset_s is None:
        from mmphase.evaluate.vector import align_pose_truth

        alignment = align_pose_truth(
            forward_poses, reference, config, name=reference.stem,
            smooth_s=options.smooth_s, search_s=options.search_s,
        )  # fmt: skip
    return truth, None, alignment


# ====================================================================== campaign
def error_message(exc: BaseException) -> str:
    """The one line the CLI would print for an exception raised in a task."""
    if isinstance(exc, MmphaseError):
        return str(exc)
    name = type(exc).__name__
    if name == "KilledWorker":
        return f"a worker died running this run ({exc})"
    return f"{name}: {exc}"


def check_output(out: Path, specs: Sequence[RunSpec], campaign: Path) -> None:
    """OUT is usable: not a file, its parent exists, not the campaign or a run's input.

    Raises
    ------
    ConfigError
    """
    if out.exists() and not out.is_dir():
        raise ConfigError(f"out_dir {out}: exists and is not a directory")
    if not out.resolve().parent.is_dir():
        raise ConfigError(f"out_dir {out}: parent directory does not exist")
    o = out.resolve()
    c = campaign.resolve()
    if o == c or (c.is_dir() and c in o.parents) or (c.is_file() and o == c.parent):
        raise ConfigError(
            f"out_dir {out}: inside the campaign {campaign}; choose another directory"
        )
    for s in specs:
        for p in [*s.capture, s.config, s.truth, s.imu]:
            if p is None:
                continue
            rp = p.resolve()
            if rp == o or o in rp.parents:
                raise ConfigError(f"out_dir {out}: holds an input of run {s.name} ({p})")


WORKER_SATURATION = {"distributed.scheduler.worker-saturation": 1.0}
"""Scheduler setting of the local cluster: no task queued on a busy worker (see
:func:`make_client`); give it to ``dask scheduler`` too (docs/campaigns.md)."""


SCHEDULER_TIMEOUT_S = 5.0
"""How long ``--scheduler`` may take to answer as a Dask scheduler (connect and handshake)."""


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity mask, else the CPU count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _tcp_reachable(address: str, timeout_s: float) -> str | None:
    """Why a ``tcp://`` address refuses a plain connection (None: it accepts, or another
    scheme): a closed port is said at once, not after Dask's retries."""
    import socket

    from distributed.comm.addressing import parse_address, parse_host_port

    scheme, location = parse_address(address)
    if scheme != "tcp":
        return None
    try:
        socket.create_connection(parse_host_port(location), timeout=timeout_s).close()
    except OSError as exc:
        return printable(exc.strerror or str(exc) or type(exc).__name__)
    return None


async def _identity_exchange(comm: Any) -> Any:
    await comm.write({"op": "identity", "reply": True})
    return await comm.read()


def probe_scheduler(address: str, timeout_s: float = SCHEDULER_TIMEOUT_S) -> None:
    """Check that a Dask scheduler answers at ``address`` within ``timeout_s`` (a port that
    is closed, filtered or held by another server, an HTTP server say, fails here instead
    of hanging the client's handshake).

    Raises
    ------
    MmphaseError
    """
    import asyncio

    from distributed.comm import connect

    async def identity() -> tuple[str, Any]:
        # Dask's connect shakes hands too, and that read has no timeout: a server that
        # accepts and stays silent (an HTTP server waiting for a request line) would hang it
        connecting = asyncio.ensure_future(connect(address, timeout=timeout_s))
        done, _ = await asyncio.wait({connecting}, timeout=timeout_s)
        if not done:
            connecting.cancel()
            with contextlib.suppress(BaseException):
                await connecting
            return "handshake", TimeoutError()
        if connecting.exception() is not None:  # refused, unreachable, timed out
            return "connect", connecting.exception()
        comm = connecting.result()
        # the stream is closed before a late reply is cancelled: Dask's read does not end
        # on a cancellation alone (asyncio.wait_for would wait for it for ever)
        exchange = asyncio.ensure_future(_identity_exchange(comm))
        done, _ = await asyncio.wait({exchange}, timeout=timeout_s)
        comm.abort()
        if not done:
            exchange.cancel()
            with contextlib.suppress(BaseException):
                await exchange
            return "handshake", TimeoutError()
        exc = exchange.exception()
        return ("handshake", exc) if exc is not None else ("reply", exchange.result())

    reachable = _tcp_reachable(address, timeout_s)
    if reachable is not None:
        raise MmphaseError(f"scheduler {address}: cannot connect: {reachable}")
    try:
        kind, got = asyncio.run(identity())
    except RuntimeError:  # called from a running event loop (a notebook): Dask's own checks
        return
    if kind == "connect":
        shown = printable(str(got))[:200]
        raise MmphaseError(f"scheduler {address}: cannot connect: {shown}")
    if kind == "handshake" and isinstance(got, TimeoutError):
        raise MmphaseError(
            f"scheduler {address}: nothing answered as Dask does within {timeout_s:g} s (is a "
            "Dask cluster there?)"
        )
    if kind == "handshake" or not isinstance(got, dict) or got.get("type") != "Scheduler":
        raise MmphaseError(f"scheduler {address}: answers, but not as Dask does (another server?)")


def make_client(workers: int | None = None, scheduler: str | None = None):
    """A ``dask.distributed`` client: of the cluster at ``scheduler`` (checked with
    :func:`probe_scheduler` first), or of a new LocalCluster of ``workers`` processes
    (at most :func:`usable_cpus`) with one thread and one BLAS thread each.

    Returns
    -------
    (Client, LocalCluster or None)

    Raises
    ------
    MmphaseError
        Dask is not installed (``pip install 'mmphase[batch]'``), the scheduler does not
        answer, or the local workers cannot start.
    """
    dask, distributed = require_dask()
    if scheduler is not None:
        probe_scheduler(scheduler, SCHEDULER_TIMEOUT_S)
        try:
            return distributed.Client(scheduler, timeout=SCHEDULER_TIMEOUT_S), None
        except (OSError, TimeoutError) as exc:
            raise MmphaseError(f"scheduler {scheduler}: cannot connect: {exc}") from None
    n = min(workers or 1, usable_cpus())
    blas = {v: "1" for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    # one task on a worker at a time (WORKER_SATURATION): a worker that dies takes only
    # the run it was running with it, never one merely queued there
    with dask.config.set({"distributed.scheduler.allowed-failures": 1, **WORKER_SATURATION}):
        try:
            cluster = distributed.LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                # the scheduler's HTTP routes on a free local port: not 8787, which a
                # running cluster may hold (a warning line), nor every interface
                scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                env=blas,
                silence_logs=logging.ERROR,  # no shutdown chatter on a loaded machine
            )
        except BaseException as exc:  # a worker that cannot start, SIGTERM, Ctrl-C
            abandon_clusters()
            if isinstance(exc, RuntimeError | OSError | TimeoutError):
                raise MmphaseError(
                    f"workers: cannot start {n} local Dask worker processes ({exc}); try fewer"
                ) from None
            raise
    try:
        return distributed.Client(cluster), cluster
    except BaseException:
        abandon_clusters()
        raise


def abandon_clusters() -> None:
    """Close the local clusters of this process (their worker processes too), as far as
    they started, and forget them: Dask's exit hook would otherwise trip over a cluster
    whose start was interrupted (a traceback after the one-line message). The loggers of
    asyncio and Dask are muted too: the tasks of the abandoned start fail as they are
    collected ("Task exception was never retrieved"), with nothing left to tell."""
    for name in ("asyncio", "distributed", "tornado"):
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)
    with contextlib.suppress(Exception):
        from distributed.deploy.spec import SpecCluster

        for cluster in list(SpecCluster._instances):
            with contextlib.suppress(BaseException):
                cluster.close(timeout=5)
            SpecCluster._instances.discard(cluster)


def require_dask():
    """``(dask, dask.distributed)`` or a MmphaseError saying how to install them."""
    try:
        import dask
        import dask.distributed as distributed
    except ImportError:
        raise MmphaseError("mmphase batch needs Dask: pip install 'mmphase[batch]'") from None
    return dask, distributed


@dataclass(frozen=True)
class CampaignOptions:
    """How :func:`run_campaign` runs and writes a campaign.

    Attributes
    ----------
    workers : int or None
        Worker processes of a local cluster (default 1).
    scheduler : str or None
        Address of a running scheduler (``tcp://host:8786``) instead.
    force : bool
        Redo complete runs.
    chunk_frames, overlap_frames : int
        Split of long runs (:func:`plan_chunks`).
    band_edges_mps : (float, float)
        Speed-band edges, m/s.
    figures : bool
        Per-run and campaign figures.
    progress : bool
        Progress bars on stderr (quiet when not a terminal).
    command : str
        The command line, for the report.
    """

    workers: int | None = None
    scheduler: str | None = None
    force: bool = False
    chunk_frames: int = DEFAULT_CHUNK_FRAMES
    overlap_frames: int = DEFAULT_OVERLAP_FRAMES
    band_edges_mps: tuple[float, float] = DEFAULT_BAND_EDGES_MPS
    figures: bool = True
    progress: bool = True
    command: str = ""

    def __post_init__(self) -> None:
        if self.workers is not None and self.workers < 1:
            raise ConfigError(f"workers must be >= 1, got {self.workers}")
        if self.chunk_frames < 1:
            raise ConfigError(f"chunk_frames must be >= 1, got {self.chunk_frames}")
        if self.overlap_frames < 0:
            raise ConfigError(f"overlap_frames must be >= 0, got {self.overlap_frames}")
        object.__setattr__(self, "band_edges_mps", self.run_options().band_edges_mps)

    def run_options(self) -> RunOptions:
        """The options every run is evaluated with (validates the band edges)."""
        return RunOptions(band_edges_mps=self.band_edges_mps, figures=self.figures)

    def settings(self) -> dict[str, Any]:
        """What a run's outputs depend on beyond its inputs (its fingerprint's part)."""
        return {
            "chunk_frames": self.chunk_frames,
            "overlap_frames": self.overlap_frames,
            "band_edges_mps": list(self.band_edges_mps),
            "figures": self.figures,
        }


def run_campaign(
    checked: Sequence[CheckedRun],
    out_dir: str | os.PathLike[str],
    options: CampaignOptions = CampaignOptions(),
    *,
    client: Any = None,
    log: Callable[[str], None] = LOG.warning,
) -> CampaignResult:
    """Run every checked run on ``client`` and write ``campaign.json`` and ``campaign.md``.

    Runs with problems are recorded as failed without work; runs whose outputs are complete
    and whose inputs are unchanged are skipped unless ``options.force``. A task that fails
    (a bad capture, a worker that dies) fails its run only.

    Parameters
    ----------
    checked : sequence of CheckedRun
        From :func:`check_runs`.
    out_dir : path-like
    options : CampaignOptions
    client : dask.distributed.Client, optional
        Default: :func:`make_client` of ``options.workers`` / ``options.scheduler``, made
        only when some run needs work and closed at the end.
    log : callable
        Gets one line per run done again although it completed before (see
        :func:`plan_runs`); default: this module's logger.

    Returns
    -------
    CampaignResult
    """
    from mmphase.pipeline import report as campaign_report

    t_start = time.perf_counter()
    out = Path(out_dir)
    created = prepare_output(out)
    records, todo = plan_runs(checked, out, options, log)
    bars = _Bars(len(checked), sum(c.n_frames for c in checked if c.ok), options.progress)
    skipped_frames = sum(c.n_frames for c in checked if c.ok and c.spec.name in records)
    bars.update(
        runs=len(records),
        frames=skipped_frames,
        failed=sum(r["status"] != "ok" for r in records.values()),
    )
    try:
        records.update(_run_tasks(todo, out, options, client, bars))
    except BaseException:  # SIGTERM, Ctrl-C, no scheduler: the workers are gone by now
        remove_stale_dirs(out)  # the run directories being built
        if created and not any(out.iterdir()):  # leave no empty OUT
            out.rmdir()
        raise
    finally:
        bars.close()
    runs = [records[c.spec.name] for c in checked]
    result = campaign_report.write_campaign(
        runs, out, band_edges_mps=options.band_edges_mps, figures=options.figures,
        command=options.command, wall_s=time.perf_counter() - t_start,
    )  # fmt: skip
    return result


def prepare_output(out: Path) -> bool:
    """Make ``out`` and remove what an interrupted campaign left there; True when made."""
    created = not out.exists()
    out.mkdir(exist_ok=True)
    remove_stale_dirs(out)  # run directories a killed campaign left half-built
    return created


def plan_runs(
    checked: Sequence[CheckedRun],
    out: Path,
    options: CampaignOptions,
    log: Callable[[str], None] = LOG.warning,
) -> tuple[dict[str, dict[str, Any]], list[tuple[CheckedRun, dict[str, Any]]]]:
    """The records of the runs that need no work (problems; complete and unchanged unless
    ``force``) and the runs to do, with their fingerprints; ``log`` gets one line per run
    whose earlier outputs are not kept (its inputs changed, an output truncated or edited:
    :func:`resume_problem`)."""
    settings = options.settings()
    records: dict[str, dict[str, Any]] = {}
    todo: list[tuple[CheckedRun, dict[str, Any]]] = []
    for c in checked:
        if not c.ok:
            records[c.spec.name] = failed_record(c.spec.name, "; ".join(c.problems), {})
            continue
        inputs = fingerprint(c, settings)
        problem = None if options.force else resume_problem(out / c.spec.name, inputs)
        if problem is None and not options.force:
            rec = json.loads((out / c.spec.name / RUN_FILE).read_text(encoding="utf-8"))
            rec["skipped"] = True
            records[c.spec.name] = rec
            continue
        if problem:
            log(f"run {c.spec.name}: {problem}: running it again")
        todo.append((c, inputs))
    return records, todo


class _Tasks:
    """The Dask tasks of the runs to do: submitted, watched, a run retried once when its
    worker dies."""

    def __init__(self, client: Any, out: Path, options: CampaignOptions) -> None:
        self.client = client
        self.out = str(out.resolve())
        self.options = options
        self.run_options = options.run_options()
        self.futures: dict[Any, tuple[CheckedRun, dict[str, Any], list[Any]]] = {}
        self.chunk_of: dict[Any, int] = {}

    def submit_run(self, c: CheckedRun, inputs: dict[str, Any]) -> Any:
        spec, o, client = c.spec, self.options, self.client
        chunk_futs = []
        # a stacked run's windows span chunks: one task for the whole run
        chunk = c.n_frames if "stack_frames" in spec.settings else o.chunk_frames
        for k, (a, b, w) in enumerate(plan_chunks(c.n_frames, chunk, o.overlap_frames)):
            f = client.submit(
                estimate_chunk, spec, c.methods, a, b, w, pure=False,
                key=f"estimate-{spec.name}-{k}-{time.time_ns()}",
            )  # fmt: skip
            chunk_futs.append(f)
            self.chunk_of[f] = b - a
        fin = client.submit(
            finish_run, spec, c.methods, self.out, inputs, self.run_options,
            *chunk_futs, pure=False, key=f"finish-{spec.name}-{time.time_ns()}",
        )  # fmt: skip
        self.futures[fin] = (c, inputs, chunk_futs)
        return fin

    def collect(self, bars: _Bars) -> dict[str, dict[str, Any]]:
        """Wait for every run; its record (a failed one for a task's error)."""
        _, distributed = require_dask()
        watched = list(self.futures) + list(self.chunk_of)
        pending = distributed.as_completed(watched) if watched else ()
        retried: set[str] = set()
        records: dict[str, dict[str, Any]] = {}
        for fut in pending:
            if fut in self.chunk_of:
                if fut.status == "finished":
                    bars.update(frames=self.chunk_of[fut])
                continue
            c, inputs, chunk_futs = self.futures[fut]
            try:
                rec = fut.result()
            except Exception as exc:  # a task's error, or a dead worker
                if type(exc).__name__ == "KilledWorker" and c.spec.name not in retried:
                    # a dying worker also takes the tasks waiting on it: run this one
                    # again once; the run that kills its worker dies again and is reported
                    retried.add(c.spec.name)
                    fin = self.submit_run(c, inputs)
                    pending.update([fin, *self.futures[fin][2]])  # type: ignore[union-attr]
                    continue
                rec = failed_record(c.spec.name, error_message(exc), {})
                done = sum(self.chunk_of[f] for f in chunk_futs if f.status == "finished")
                bars.update(frames=c.n_frames - done)
            rec["skipped"] = False
            records[c.spec.name] = rec
            bars.update(runs=1, failed=int(rec["status"] != "ok"))
        return records

    def cancel(self) -> None:
        if self.futures:
            with contextlib.suppress(Exception):
                self.client.cancel(
                    list(self.futures) + [f for *_, fs in self.futures.values() for f in fs]
                )


def _run_tasks(
    todo: Sequence[tuple[CheckedRun, dict[str, Any]]],
    out: Path,
    options: CampaignOptions,
    client: Any,
    bars: _Bars,
) -> dict[str, dict[str, Any]]:
    """Run the runs to do on ``client`` (a local cluster of ``options`` made when None and
    some run needs work, closed at the end); their records."""
    own = None
    tasks = None
    try:
        if todo and client is None:
            client, cluster = make_client(workers=options.workers, scheduler=options.scheduler)
            own = (client, cluster)
        tasks = _Tasks(client, out, options)
        for c, inputs in todo:
            tasks.submit_run(c, inputs)
        return tasks.collect(bars)
    except BaseException:
        if client is not None and tasks is not None:
            tasks.cancel()
        raise
    finally:
        if own is not None:
            for closable in own:
                if closable is not None:
                    with contextlib.suppress(Exception):
                        closable.close()


class _Bars:
    """Two tqdm bars on stderr (runs, frames) with the failure count; quiet in pipes."""

    def __init__(self, n_runs: int, n_frames: int, enabled: bool) -> None:
        from tqdm import tqdm

        disable = None if enabled else True
        self.runs = tqdm(total=n_runs, desc="runs", unit="run", file=sys.stderr, disable=disable)
        self.frames = tqdm(
            total=n_frames, desc="frames", unit="frame", file=sys.stderr, disable=disable
        )
        self.failed = 0

    def update(self, runs: int = 0, frames: int = 0, failed: int = 0) -> None:
        self.failed += failed
        if runs:
            self.runs.update(runs)
        if frames:
            self.frames.update(frames)
        if failed or runs:
            self.runs.set_postfix(failed=self.failed)

    def close(self) -> None:
        for bar in (self.frames, self.runs):
            with contextlib.suppress(Exception):
                bar.close()


__all__ = [
    "DEFAULT_CHUNK_FRAMES",
    "DEFAULT_METHODS",
    "DEFAULT_OVERLAP_FRAMES",
    "RUN_METHODS",
    "SPLIT_TOLERANCE_MPS",
    "CampaignOptions",
    "CampaignResult",
    "CheckedRun",
    "RunSpec",
    "check_output",
    "check_run",
    "check_runs",
    "discover_campaign",
    "error_message",
    "estimate_chunk",
    "fingerprint",
    "finish_run",
    "frame_estimator",
    "is_complete",
    "make_client",
    "method_name",
    "motion_overrides",
    "parse_methods",
    "plan_chunks",
    "read_campaign",
    "read_manifest",
    "require_dask",
    "run_campaign",
    "run_from_directory",
    "run_odometry",
    "with_motion_defaults",
    "write_axes_table",
]
