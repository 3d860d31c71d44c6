"""Draw ``docs/img/demo-*.png``: the figures ``mmphase evaluate`` makes, from the demo.

Runs the demo (``mmphase demo``: the paper's experiment simulated, seed 0, 100 frames,
every method, the truth from the simulated Vicon export with automatic clock
alignment) in a temporary directory, copies two of the figures that ``evaluate`` writes
into ``docs/img/`` and prints the headline MAEs, which should match the table of
``docs/evaluation.md`` (re-measure the table if they do not). About 20 s of CPU (a
minute of wall time on a busy 2-core machine); the temporary recording (~215 MB) is
removed.

Run from the repository's root (``python docs/figures/make_all.py`` runs every figure
script)::

    python docs/figures/evaluation.py [--out-dir docs/img]
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

from mmphase.pipeline.demo import DemoOptions, run_demo

REPO = Path(__file__).resolve().parents[2]
FIGURES = {
    "velocity_timeseries.png": "demo-velocity-timeseries.png",
    "error_boxplot.png": "demo-error-boxplot.png",
}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out-dir", type=Path, default=REPO / "docs" / "img")
    args = p.parse_args(argv)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="mmphase-docs-demo-") as tmp:
        result = run_demo(
            Path(tmp) / "demo", DemoOptions(seed=0, progress=False), log=lambda _msg: None
        )
        for name, target in FIGURES.items():
            shutil.copyfile(result.directory / name, args.out_dir / target)
            print(f"wrote {args.out_dir / target}")
        for name, metrics in result.metrics["estimates"].items():
            exact = result.metrics_groundtruth["estimates"][name]["mae_mps"]
            print(
                f"  {name:15s} MAE {metrics['mae_mps'] * 1e3:6.2f} mm/s vs Vicon truth, "
                f"{exact * 1e3:6.2f} vs exact truth"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
