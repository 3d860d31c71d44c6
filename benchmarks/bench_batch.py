"""Campaign benchmark: `mmphase batch` with 1 and 2 local Dask workers, side by side.

1. Simulates a campaign (``--runs-per-band`` runs per speed band of ``--scenario``, each
   ``--frames`` frames) and copies every run ``--copies`` times (same work, more runs).
2. Starts a LocalCluster of 1 and of 2 worker processes (one thread, one BLAS thread
   each), warms each worker up (imports, one tiny run) and runs the whole campaign on it
   (`run_campaign(..., CampaignOptions(force=True))`, every method, no figures): wall time, runs per
   minute, frames per second; the speed-up of 2 workers over 1 in the same run.
3. Per-frame cost: the phase method on a worker (the chunk tasks' wall and CPU time per
   frame, 1 worker, phase only) against ``mmphase estimate``'s loop in this process
   (:func:`mmphase.velocity.estimate_capture` over the same runs; the better of a
   measurement before and one after the batches). CPU times are those of the estimating
   thread (``time.thread_time``), the robust figure on a shared machine.

The machine's load average is printed before and after, and each trial measures the
machine's parallelism at that moment (2 processes against 1 on a fixed pure-Python CPU
load: 2.0x on two free cores): other jobs share the cores.

Usage::

    python benchmarks/bench_batch.py                  # 6 runs x 60 paper frames
    python benchmarks/bench_batch.py --quick          # 6 runs x 20 frames
    python benchmarks/bench_batch.py --json out.json
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from mmphase.pipeline import campaign as cp  # noqa: E402

QUIET_FORCE = cp.CampaignOptions(force=True, figures=False, progress=False)


def _burn(n: int) -> float:
    """A fixed pure-Python CPU load; returns its wall time, s."""
    t0 = time.perf_counter()
    x = 0
    for i in range(n):
        x += i
    return time.perf_counter() - t0


def machine_parallelism(n: int = 10_000_000) -> float:
    """Speed-up of 2 processes over 1 on a fixed CPU load, now: what this machine allows
    any 2-worker run (2.0 on 2 free cores; near 1 when other jobs fill the cores)."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    with ctx.Pool(2) as pool:
        pool.map(_burn, [1000, 1000])  # start-up not timed
        t0 = time.perf_counter()
        pool.map(_burn, [n])
        one = time.perf_counter() - t0
        t0 = time.perf_counter()
        pool.map(_burn, [n, n])
        two = time.perf_counter() - t0
    return 2 * one / two


def _campaign(root: Path, scenario: str, runs_per_band: int, frames: int, copies: int) -> Path:
    from mmphase.sim.campaign import simulate_campaign

    base = root / "sim"
    simulate_campaign(base, runs_per_band=runs_per_band, frames=frames, scenario=scenario)
    camp = root / "camp"
    camp.mkdir()
    for run in sorted(base.iterdir()):
        for k in range(copies):
            shutil.copytree(run, camp / f"{run.name}-c{k}")
    return camp


def _warm(client, camp: Path, root: Path) -> None:
    """Imports and one tiny run on every worker, so start-up is not timed."""

    def imports() -> int:
        import matplotlib  # noqa: F401
        import scipy.signal  # noqa: F401

        import mmphase.evaluate.metrics
        import mmphase.truth.motion_capture  # noqa: F401

        return os.getpid()

    client.run(imports)
    first = sorted(camp.iterdir())[0]
    spec = cp.run_from_directory(first, name="warm")
    checked = cp.check_runs([spec], ("phase",))
    out = root / f"warm-{time.time_ns()}"
    cp.run_campaign(checked, out, QUIET_FORCE, client=client)
    shutil.rmtree(out)


def _batch(camp: Path, root: Path, workers: int, methods: tuple[str, ...]) -> dict:
    specs = cp.discover_campaign(camp)
    checked = cp.check_runs(specs, methods)
    frames = sum(c.n_frames for c in checked)
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    client, cluster = cp.make_client(workers=workers)
    startup = time.perf_counter() - t0
    try:
        _warm(client, camp, root)
        out = root / f"out-{workers}-{'-'.join(methods)}"
        t0 = time.perf_counter()
        result = cp.run_campaign(checked, out, QUIET_FORCE, client=client)
        wall = time.perf_counter() - t0
    finally:
        client.close()
        cluster.close()
    assert result.n_failed == 0, [r["error"] for r in result.runs if r["error"]]
    est_wall = sum(r["timings"]["estimate_s"] for r in result.runs)
    est_cpu = sum(r["timings"]["estimate_cpu_s"] for r in result.runs)
    busy: dict[int, float] = {}  # task CPU per worker process (one chunk per run here)
    for r in result.runs:
        t = r["timings"]
        pid = t["workers"][0]
        busy[pid] = busy.get(pid, 0.0) + t["estimate_cpu_s"] + t["finish_cpu_s"]
    return {
        "workers": workers,
        "methods": list(methods),
        "runs": len(result.runs),
        "frames": frames,
        "cluster_startup_s": startup,
        "load_1min_before": load,
        "load_1min_after": os.getloadavg()[0],
        "wall_s": wall,
        "runs_per_min": 60 * len(result.runs) / wall,
        "frames_per_s": frames / wall,
        "estimate_wall_ms_per_frame": 1e3 * est_wall / frames,
        "estimate_cpu_ms_per_frame": 1e3 * est_cpu / frames,
        "pooled_mae_mps": {m: p["mae_mps"] for m, p in result.pooled.items()},
        "task_cpu_s_per_worker": sorted(busy.values()),
        "task_cpu_s": sum(busy.values()),
        "cores_used": sum(busy.values()) / wall,
    }


def _estimate_in_process(camp: Path) -> dict:
    """``mmphase estimate --method phase``'s loop over every run, in this process."""
    from mmphase.radar.capture import open_capture
    from mmphase.radar.load import load_config
    from mmphase.velocity import estimate_capture

    frames, wall, cpu = 0, 0.0, 0.0
    for run in sorted(camp.iterdir()):
        config = load_config(run / "radar.cfg")
        with open_capture(run / "adc_data.bin", config) as capture:
            t0, c0 = time.perf_counter(), time.thread_time()
            rows = list(estimate_capture(capture, config, "phase"))
            wall += time.perf_counter() - t0
            cpu += time.thread_time() - c0
            frames += len(rows)
    return {"frames": frames, "wall_ms_per_frame": 1e3 * wall / frames,
            "cpu_ms_per_frame": 1e3 * cpu / frames}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="paper")
    p.add_argument("--runs-per-band", type=int, default=1)
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--copies", type=int, default=2)
    p.add_argument("--quick", action="store_true", help="20 frames per run, 1 repeat")
    p.add_argument("--repeat", type=int, default=2, help="interleaved trials (best kept)")
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    frames = 20 if args.quick else args.frames
    if args.quick:
        args.repeat = 1
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="bench_batch_") as tmp:
        root = Path(tmp)
        t0 = time.perf_counter()
        camp = _campaign(root, args.scenario, args.runs_per_band, frames, args.copies)
        sim_s = time.perf_counter() - t0
        methods = cp.DEFAULT_METHODS
        trials: dict[int, list[dict]] = {1: [], 2: []}
        per_frame_trials, inproc_trials = [], []
        parallelism = []
        for _ in range(args.repeat):  # interleaved, the best of each: the load varies
            parallelism.append(machine_parallelism())
            inproc_trials.append(_estimate_in_process(camp))
            for workers in (1, 2):
                trials[workers].append(_batch(camp, root, workers, methods))
            per_frame_trials.append(_batch(camp, root, 1, ("phase",)))
        one = min(trials[1], key=lambda r: r["wall_s"])
        two = min(trials[2], key=lambda r: r["wall_s"])
        per_frame = min(per_frame_trials, key=lambda r: r["estimate_cpu_ms_per_frame"])
        inproc = min(inproc_trials, key=lambda r: r["cpu_ms_per_frame"])
    load_after = os.getloadavg()
    report = {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "cpus": os.cpu_count(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "scenario": args.scenario,
        "frames_per_run": frames,
        "simulate_s": sim_s,
        "load_average_before": load_before,
        "load_average_after": load_after,
        "batch": [one, two],
        "trials": {str(k): v for k, v in trials.items()},
        "speedup_2_vs_1": one["wall_s"] / two["wall_s"],
        "machine_parallelism": parallelism,
        "phase_per_frame": {"batch_worker": per_frame, "estimate_in_process": inproc},
    }
    print(f"{report['date']}, {report['cpus']} CPUs, load average before "
          f"{' '.join(f'{x:.1f}' for x in load_before)}, after "
          f"{' '.join(f'{x:.1f}' for x in load_after)}")  # fmt: skip
    print(f"campaign: {one['runs']} runs x {frames} frames of '{args.scenario}', methods "
          f"{','.join(methods)}, no figures")  # fmt: skip
    print(f"best of {args.repeat} interleaved trials; all trials' wall times (s): "
          + "; ".join(f"{k} worker(s) " + ", ".join(f"{t['wall_s']:.1f}" for t in v)
                      for k, v in trials.items()))  # fmt: skip
    print("| workers | wall (s) | runs/min | frames/s | cluster start-up (s) | load (1 min) "
          "| task CPU per worker (s) | cores used | speed-up |")  # fmt: skip
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in (one, two):
        print(
            f"| {r['workers']} | {r['wall_s']:.1f} | {r['runs_per_min']:.1f} | "
            f"{r['frames_per_s']:.1f} | {r['cluster_startup_s']:.1f} | "
            f"{r['load_1min_before']:.1f}-{r['load_1min_after']:.1f} | "
            + " + ".join(f"{x:.1f}" for x in r["task_cpu_s_per_worker"])
            + f" | {r['cores_used']:.2f} | {one['wall_s'] / r['wall_s']:.2f}x |"
        )
    print("cores used = the tasks' CPU time / wall time: what the machine gave the workers "
          "(up to 1 per worker on free cores)")  # fmt: skip
    print("machine parallelism (2 processes vs 1 on a fixed CPU load, each trial): "
          + ", ".join(f"{x:.2f}x" for x in parallelism))  # fmt: skip
    print()
    print("| phase method, per frame | wall (ms) | CPU (ms) |")
    print("| --- | ---: | ---: |")
    print(f"| batch worker (1 worker, chunk tasks) | {per_frame['estimate_wall_ms_per_frame']:.2f} "
          f"| {per_frame['estimate_cpu_ms_per_frame']:.2f} |")  # fmt: skip
    print(f"| `mmphase estimate` loop, in process | {inproc['wall_ms_per_frame']:.2f} "
          f"| {inproc['cpu_ms_per_frame']:.2f} |")  # fmt: skip
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
