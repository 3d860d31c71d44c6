"""Trajectory drift (milliEgo's metric) of each method of a ``learned_eval.py`` output.

For every run of CAMPAIGN named with ``--run`` and every method CSV that ``learned_eval.py``
wrote for it in EVAL (``EVAL/RUN/METHOD.csv``), the velocities are integrated with the
IMU's heading as a user would::

    mmphase odometry EVAL/RUN/METHOD.csv --imu RUN/imu.csv --config RUN/radar.cfg --out T.tum

and the end point compared with the run's ``groundtruth.tum``
(:func:`mmphase.odometry.integrate.end_point_error`): the end-point error over the path
length, in per cent. Prints a Markdown table.

Usage::

    python benchmarks/learned_drift.py /tmp/learned/test EVAL --run turn-own --run stop-and-go-own
"""

from __future__ import annotations

import argparse
import contextlib
import io
import tempfile
from pathlib import Path

from mmphase.cli import main as mmphase
from mmphase.io.tum import read_tum
from mmphase.odometry.integrate import end_point_error

METHODS = ("phase", "doppler", "doppler-interp", "imu", "learned", "learned-imu", "milliego")


def drift_percent(run: Path, estimate: Path, work: Path) -> float:
    """End-point error over path length (%) of ``estimate`` integrated on ``run``."""
    out = work / f"{run.name}-{estimate.stem}.tum"
    argv = ["odometry", str(estimate), "--imu", str(run / "imu.csv")]
    argv += ["--config", str(run / "radar.cfg"), "--out", str(out)]
    with contextlib.redirect_stdout(io.StringIO()):
        code = mmphase(argv)
    if code != 0:
        raise SystemExit(f"failed: mmphase {' '.join(argv)}")
    odo, truth = read_tum(out), read_tum(run / "groundtruth.tum")
    err, length = end_point_error(
        odo.time_s, odo.position_m, truth.time_s, truth.position_m, truth.yaw_rad
    )
    return 100.0 * err / length


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("campaign", type=Path)
    p.add_argument("eval", type=Path)
    p.add_argument("--run", action="append", required=True)
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        rows = []
        for name in args.run:
            run, out = args.campaign / name, args.eval / name
            present = [m for m in METHODS if (out / f"{m}.csv").is_file()]
            cells = {m: drift_percent(run, out / f"{m}.csv", Path(tmp)) for m in present}
            truth = read_tum(run / "groundtruth.tum")
            _, length = end_point_error(
                truth.time_s, truth.position_m, truth.time_s, truth.position_m, truth.yaw_rad
            )
            rows.append((name, length, cells))
    methods = [m for m in METHODS if any(m in c for _, _, c in rows)]
    print("| run (path) | " + " | ".join(methods) + " |")
    print("| --- |" + " ---: |" * len(methods))
    for name, length, cells in rows:
        vals = " | ".join(f"{cells[m]:.2f} %" if m in cells else "-" for m in methods)
        print(f"| `{name}` ({length:.2f} m) | {vals} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
