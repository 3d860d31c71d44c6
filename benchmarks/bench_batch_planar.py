"""Planar campaign benchmark: `mmphase batch` of turning and sliding runs, 1 and 2 workers.

1. Simulates a planar campaign (``simulate-campaign --motion planar``: ``--runs-per-scenario``
   runs of each of diff-drive-turn, holonomic-slide and handheld-oblique, each with its own
   seed, ``--frames`` frames; its ``campaign.toml`` gives each run its truth, the radar's
   TUM poses, and its phase method's planar motion model and platform).
2. Starts a LocalCluster of 1 and of 2 worker processes (one thread, one BLAS thread
   each), warms each up (imports, one run) and runs the whole campaign on it
   (``run_campaign(..., CampaignOptions(force=True))``, every default method, no figures),
   interleaved ``--repeat`` times: wall time, runs per minute, frames per second, the speed-up of 2
   workers over 1 in the same run and the machine's parallelism in each trial (as
   ``bench_batch.py``).
3. Prints the campaign's pooled per-axis table (vx, vy, yaw rate MAE/RMSE, the shares of
   the errors within 1 and 2 sigma, per speed band) and each run's odometry end point.

Usage::

    python benchmarks/bench_batch_planar.py                    # 6 runs x 30 frames
    python benchmarks/bench_batch_planar.py --frames 12 --repeat 1
    python benchmarks/bench_batch_planar.py --json out.json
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

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_batch import machine_parallelism  # noqa: E402
from mmphase.pipeline import campaign as cp  # noqa: E402

QUIET_FORCE = cp.CampaignOptions(force=True, figures=False, progress=False)


def _warm(client, camp: Path, root: Path) -> None:
    """Imports and one run on the workers, so start-up is not timed."""
    spec = cp.discover_campaign(camp)[0]
    checked = cp.check_runs([spec], ("phase",))
    out = root / f"warm-{time.time_ns()}"
    cp.run_campaign(checked, out, QUIET_FORCE, client=client)
    shutil.rmtree(out)


def _batch(camp: Path, root: Path, workers: int) -> dict:
    checked = cp.check_runs(cp.discover_campaign(camp), cp.DEFAULT_METHODS)
    frames = sum(c.n_frames for c in checked)
    load = os.getloadavg()[0]
    client, cluster = cp.make_client(workers=workers)
    try:
        _warm(client, camp, root)
        t0 = time.perf_counter()
        result = cp.run_campaign(checked, root / f"out-{workers}", QUIET_FORCE, client=client)
        wall = time.perf_counter() - t0
    finally:
        client.close()
        cluster.close()
    assert result.n_failed == 0, [r["error"] for r in result.runs if r["error"]]
    busy: dict[int, float] = {}  # task CPU per worker process (one chunk per run here)
    for r in result.runs:
        t = r["timings"]
        busy[t["workers"][0]] = (
            busy.get(t["workers"][0], 0.0) + t["estimate_cpu_s"] + (t["finish_cpu_s"])
        )
    return {
        "workers": workers,
        "runs": len(result.runs),
        "frames": frames,
        "wall_s": wall,
        "runs_per_min": 60 * len(result.runs) / wall,
        "frames_per_s": frames / wall,
        "load_1min_before": load,
        "load_1min_after": os.getloadavg()[0],
        "task_cpu_s_per_worker": sorted(busy.values()),
        "cores_used": sum(busy.values()) / wall,
        "pooled_axes": result.pooled_axes,
        "pooled_mae_mps": {m: p["mae_mps"] for m, p in result.pooled.items()},
        "end_point": {
            r["name"]: {m: t["end_point_error_ratio"] for m, t in r.get("trajectory", {}).items()}
            for r in result.runs
        },
    }


def _mm(x) -> str:
    return "-" if x is None else f"{x * 1e3:.2f}"


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.0f} %"


def print_axes(pooled_axes: dict) -> None:
    print("| method | band | frames | vx MAE | vx RMSE | vy MAE | vy RMSE | yaw rate MAE "
          "(mrad/s) | yaw rate RMSE | within 1 / 2 sigma: vx | vy |")  # fmt: skip
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for m, p in pooled_axes.items():
        for band, q in [("all", p), *p["bands"].items()]:
            a, c = q["axes"], q["calibration"]
            print(
                f"| {m} | {band} | {a['vx']['n_frames']} | {_mm(a['vx']['mae_mps'])} | "
                f"{_mm(a['vx']['rmse_mps'])} | {_mm(a['vy']['mae_mps'])} | "
                f"{_mm(a['vy']['rmse_mps'])} | {_mm(a['yaw_rate']['mae_rps'])} | "
                f"{_mm(a['yaw_rate']['rmse_rps'])} | "
                f"{_pct(c['vx']['within_1_sigma'])} / {_pct(c['vx']['within_2_sigma'])} | "
                f"{_pct(c['vy']['within_1_sigma'])} / {_pct(c['vy']['within_2_sigma'])} |"
            )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs-per-scenario", type=int, default=2)
    p.add_argument("--frames", type=int, default=30)
    p.add_argument("--repeat", type=int, default=2, help="interleaved trials (best kept)")
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    from mmphase.sim.campaign import simulate_planar_campaign

    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="bench_batch_planar_") as tmp:
        root = Path(tmp)
        camp = root / "camp"
        t0 = time.perf_counter()
        simulate_planar_campaign(camp, runs_per_scenario=args.runs_per_scenario,
                                 frames=args.frames)  # fmt: skip
        sim_s = time.perf_counter() - t0
        trials: dict[int, list[dict]] = {1: [], 2: []}
        parallelism = []
        for _ in range(args.repeat):  # interleaved, the best of each: the load varies
            parallelism.append(machine_parallelism())
            for workers in (1, 2):
                trials[workers].append(_batch(camp, root, workers))
    one = min(trials[1], key=lambda r: r["wall_s"])
    two = min(trials[2], key=lambda r: r["wall_s"])
    load_after = os.getloadavg()
    report = {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "cpus": os.cpu_count(),
        "frames_per_run": args.frames,
        "simulate_s": sim_s,
        "load_average_before": load_before,
        "load_average_after": load_after,
        "batch": [one, two],
        "trials_wall_s": {str(k): [t["wall_s"] for t in v] for k, v in trials.items()},
        "speedup_2_vs_1": one["wall_s"] / two["wall_s"],
        "machine_parallelism": parallelism,
    }
    print(f"{report['date']}, {report['cpus']} CPUs, load average before "
          f"{' '.join(f'{x:.1f}' for x in load_before)}, after "
          f"{' '.join(f'{x:.1f}' for x in load_after)}")  # fmt: skip
    print(f"planar campaign: {one['runs']} runs x {args.frames} frames, methods "
          f"{','.join(cp.DEFAULT_METHODS)}, no figures; best of {args.repeat} interleaved "
          "trials; all wall times (s): "
          + "; ".join(f"{k} worker(s) " + ", ".join(f"{t['wall_s']:.1f}" for t in v)
                      for k, v in trials.items()))  # fmt: skip
    print("| workers | wall (s) | runs/min | frames/s | load (1 min) | task CPU per worker (s) "
          "| cores used | speed-up |")  # fmt: skip
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in (one, two):
        print(f"| {r['workers']} | {r['wall_s']:.1f} | {r['runs_per_min']:.1f} | "
              f"{r['frames_per_s']:.1f} | {r['load_1min_before']:.1f}-{r['load_1min_after']:.1f} "
              "| " + " + ".join(f"{x:.1f}" for x in r["task_cpu_s_per_worker"])
              + f" | {r['cores_used']:.2f} | {one['wall_s'] / r['wall_s']:.2f}x |")  # fmt: skip
    print("machine parallelism (2 processes vs 1 on a fixed CPU load, each trial): "
          + ", ".join(f"{x:.2f}x" for x in parallelism))  # fmt: skip
    print()
    print_axes(two["pooled_axes"])
    print()
    print("forward (velocity_mps) pooled MAE, mm/s: "
          + ", ".join(f"{m} {v * 1e3:.2f}" for m, v in two["pooled_mae_mps"].items()))  # fmt: skip
    print("odometry end point, % of the path: " + ", ".join(
        f"{n} {100 * e['phase']:.2f}" for n, e in two["end_point"].items() if "phase" in e
    ))  # fmt: skip
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
