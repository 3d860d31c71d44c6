"""``mmphase demo DIR``: simulate the paper's experiment, estimate, evaluate, report."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from mmphase.cli.common import add_force_argument, check_outputs, positive_int, seed_int


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "demo",
        help="simulate the paper's experiment, estimate with every method, evaluate, report",
        description="Simulate the paper's experiment (AWR1843, platform at 0.03-0.6 m/s), "
        "estimate with phase, doppler and doppler-interp, run the IMU baseline and (with "
        "pip install 'mmphase[learned]') the shipped learned baseline, take the truth from "
        "the simulated Vicon file with automatic clock alignment, and write metrics.json, "
        "figures and report.md into DIR; then a turning run (diff-drive-turn: planar "
        "estimate, odometry, trajectory errors) into DIR/turn/, shown in the report. "
        "All data are simulated.",
    )
    parser.add_argument("directory", type=Path, metavar="DIR", help="output directory")
    parser.add_argument("--scenario", default="paper", help="built-in scenario (default paper)")
    parser.add_argument("--frames", type=positive_int, default=None, help="frames to simulate")
    parser.add_argument("--seed", type=seed_int, default=0, help="random seed (default 0)")
    parser.add_argument(
        "--quick",
        action="store_true",
        help="short holds at each speed (~32 frames): a first look in a few seconds",
    )
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    add_force_argument(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from mmphase.pipeline.demo import DemoOptions, headline, run_demo
    from mmphase.sim import get_scenario

    check_outputs(args, [("DIR", args.directory)], directories=["DIR"], new_dirs=["DIR"])
    get_scenario(args.scenario)  # an unknown scenario is refused before DIR is made
    t0 = time.perf_counter()
    options = DemoOptions(
        scenario=args.scenario,
        frames=args.frames,
        seed=args.seed,
        quick=args.quick,
        figures=not args.no_figures,
        force=args.force,
    )
    result = run_demo(args.directory, options)
    print(headline(result))
    print(f"report: {result.report}  ({time.perf_counter() - t0:.1f} s)")
    return 0
