"""Odometry accuracy on the planar scenarios, and ``docs/odometry.png``.

For each built-in planar scenario (truth files only, no radar synthesis: fast) it
integrates (1) the exact per-frame truth, with the estimate's yaw rate and with the IMU's
gyro (the integration's own error), and (2) the truth plus white noise at the issue's
per-axis targets (vx 5 mm/s, vy 10 mm/s, yaw rate 0.03 rad/s; ``--trials`` seeds), and
prints the end-point error as a share of the path length (median and 90th percentile over
the trials) and how often the end point falls inside the propagated 95 % covariance
ellipse. Then it draws the trajectories from above (truth, exact integration, one noisy
run) into ``docs/odometry.png``.

Run::

    python benchmarks/odometry_accuracy.py [--trials 50] [--out docs/odometry.png]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from mmphase.io.imu_csv import read_imu_csv
from mmphase.io.tum import read_tum
from mmphase.odometry.integrate import (
    FrameVelocities,
    end_point_error,
    gyro_heading,
    integrate,
    read_frame_velocities,
)
from mmphase.sim import get_scenario
from mmphase.sim.recording import write_truth_files

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = ("diff-drive-turn", "holonomic-slide", "rotate-in-place", "handheld-oblique")
SIGMA = {"vx": 0.005, "vy": 0.010, "yaw_rate": 0.03}


def noisy(v: FrameVelocities, rng: np.random.Generator) -> FrameVelocities:
    n = len(v.frame)
    return FrameVelocities(
        frame=v.frame,
        time_s=v.time_s,
        vx=v.vx + SIGMA["vx"] * rng.standard_normal(n),
        vy=v.vy + SIGMA["vy"] * rng.standard_normal(n),
        vz=v.vz,
        yaw_rate=v.yaw_rate + SIGMA["yaw_rate"] * rng.standard_normal(n),
        vx_std=np.full(n, SIGMA["vx"]),
        vy_std=np.full(n, SIGMA["vy"]),
        vz_std=np.zeros(n),
        yaw_rate_std=np.full(n, SIGMA["yaw_rate"]),
        source="noisy truth",
    )


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=50)
    p.add_argument("--out", type=Path, default=REPO / "docs" / "odometry.png")
    args = p.parse_args(argv)
    t_start = time.perf_counter()
    fig, axes = plt.subplots(1, len(SCENARIOS), figsize=(4.2 * len(SCENARIOS), 4.4))
    print(
        f"{'scenario':<18}{'path m':>8}{'exact %':>9}{'gyro %':>8}{'noisy med %':>13}"
        f"{'p90 %':>8}{'in 95 %':>9}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for ax, name in zip(axes, SCENARIOS, strict=True):
            s = get_scenario(name)
            files = write_truth_files(s, Path(tmp) / name)
            truth_v, _ = read_frame_velocities(files["groundtruth"])
            tt, tp, ty = read_tum(files["groundtruth_tum"]).planar()
            offset = s.config.active_frame_time_s / 2
            exact = integrate(truth_v, sample_offset_s=offset)
            e_exact, length = end_point_error(exact.time_s, exact.position, tt, tp, ty)
            gyro = gyro_heading(read_imu_csv(files["imu"]))
            with_gyro = integrate(truth_v, gyro=gyro, sample_offset_s=offset)
            e_gyro, _ = end_point_error(with_gyro.time_s, with_gyro.position, tt, tp, ty)
            rng = np.random.default_rng(0)
            ratios, inside, first = [], 0, None
            for _ in range(args.trials):
                odo = integrate(noisy(truth_v, rng), sample_offset_s=offset)
                e, _ = end_point_error(odo.time_s, odo.position, tt, tp, ty)
                ratios.append(e / length)
                end_truth = np.array([np.interp(odo.time_s[-1], tt, tp[:, k]) for k in (0, 1)])
                d = odo.position[-1, :2] - end_truth
                inside += float(d @ np.linalg.solve(odo.covariance[-1, :2, :2], d)) < 5.991
                first = odo if first is None else first
            r = 100 * np.asarray(ratios)
            print(
                f"{name:<18}{length:8.3f}{100 * e_exact / length:9.3f}{100 * e_gyro / length:8.3f}"
                f"{np.median(r):13.2f}{np.percentile(r, 90):8.2f}{inside / args.trials:9.0%}"
            )
            # seen from above, x forward up the page, y left to the left
            ax.plot(-tp[:, 1], tp[:, 0], color="black", lw=2.4, label="truth (groundtruth.tum)")
            ax.plot(-exact.position[:, 1], exact.position[:, 0], color="#2ca02c", lw=1.2,
                    label="exact truth velocities")  # fmt: skip
            ax.plot(-first.position[:, 1], first.position[:, 0], color="#1f77b4", lw=1.2,
                    label="noisy (5/10 mm/s, 0.03 rad/s)")  # fmt: skip
            ax.plot(0, 0, "k^", ms=7)
            ax.set_aspect("equal", adjustable="datalim")
            ticks = ax.get_xticks()
            ax.set_xticks(ticks, [f"{-t + 0.0:g}" for t in ticks])
            ax.set_title(name)
            ax.set_xlabel("y, left (m)")
            ax.grid(alpha=0.3)
    axes[0].set_ylabel("x, forward (m)")
    axes[0].legend(loc="best", fontsize=7)
    fig.suptitle("Radar odometry on the planar scenarios: the radar's trajectory from above")
    fig.tight_layout()
    fig.savefig(args.out, dpi=100)
    print(f"wrote {args.out} ({time.perf_counter() - t_start:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
