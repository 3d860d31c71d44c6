"""``mmphase calibrate``: per-channel phase and gain of the board from a recording."""

from __future__ import annotations

import argparse
import sys

from mmphase.cli.common import (
    add_board_argument,
    add_recording_arguments,
    check_outputs,
    finite_float,
    input_path,
    int_range,
    non_negative_int,
    output_path,
    positive_int,
    resolve_board,
    resolve_recording,
    single_threaded_blas,
)

DESCRIPTION = """\
Estimate the phase and gain of every virtual channel (TX x RX) of the board from the
static reflectors of a recording whose motion is known: a truth table (--truth, e.g.
groundtruth.csv or the output of `mmphase truth`; columns frame and velocity_x_mps or
velocity_mps, and velocity_y_mps when present), or a straight run along boresight
(--straight: vy = 0, the speed estimated). A static reflector's radial velocity and the
motion give its true direction; the array vectors are fitted to those directions.

Writes a JSON file for `mmphase estimate --calibration`. See docs/ego-motion.md."""

EPILOG = """\
examples:
  mmphase calibrate straight-run/ --straight --out calib.json
  mmphase calibrate rec/ --truth rec/groundtruth.csv --out calib.json
  mmphase estimate handheld/ --motion planar --calibration calib.json --out est.csv
"""


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "calibrate",
        help="per-channel phase/gain calibration from static reflectors",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_board_argument(parser)
    add_recording_arguments(parser)
    parser.add_argument(
        "--out", "-o", type=output_path, required=True, metavar="CALIB", help="calibration (.json)"
    )
    how = parser.add_mutually_exclusive_group(required=True)
    how.add_argument(
        "--truth", type=input_path, default=None, metavar="TRUTH.csv", help="known motion"
    )
    how.add_argument(
        "--straight", action="store_true", help="the recording drives straight along boresight"
    )
    parser.add_argument(
        "--passes",
        type=int_range(1, 10),
        default=3,
        help="estimate-and-fit passes (1-10; default: 3)",
    )
    parser.add_argument(
        "--start", type=non_negative_int, default=0, help="first frame (default: 0)"
    )
    parser.add_argument(
        "--frames", type=positive_int, default=None, metavar="N", help="at most N frames"
    )
    parser.add_argument(
        "--min-range",
        type=finite_float(min=0),
        default=None,
        metavar="M",
        help="blank ranges below this, m",
    )
    parser.add_argument("--quiet", "-q", action="store_true", help="no summary on stderr")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    single_threaded_blas()
    from mmphase.errors import CaptureError
    from mmphase.io.calibration import read_truth_velocity, save_calibration
    from mmphase.io.tables import output_format
    from mmphase.radar.capture import open_capture
    from mmphase.radar.load import load_config
    from mmphase.velocity.calibration import calibrate_capture
    from mmphase.velocity.options import phase_options

    paths, config_path = resolve_recording(args)
    check_outputs(
        args,
        [("--out", args.out)],
        [("RECORDING", p) for p in paths] + [("--config", config_path), ("--truth", args.truth)],
    )
    output_format(args.out, None, ("json",), "--out")  # a calibration is one JSON document
    config = load_config(config_path, layout=args.layout, board=resolve_board(args, paths))
    truth = read_truth_velocity(args.truth) if args.truth is not None else None
    options = phase_options({"split_directions": False})
    if args.min_range is not None:
        options = phase_options({"split_directions": False, "min_range_m": args.min_range})
    with open_capture(paths if len(paths) > 1 else paths[0], config) as capture:
        if args.start >= len(capture):
            raise CaptureError(f"--start {args.start}: the recording has {len(capture)} frames")
        stop = None if args.frames is None else args.start + args.frames
        g, info = calibrate_capture(
            capture,
            config,
            truth=truth,
            straight=args.straight,
            passes=args.passes,
            frames=(args.start, stop),
            options=options,
        )
    info["recording"] = str(paths[0])
    save_calibration(args.out, g, config, extra=info)
    if not args.quiet:
        import numpy as np

        ph = ", ".join(f"{x:+.1f}" for x in np.degrees(np.angle(g)))
        print(
            f"calibrate: {info['observations']} observations in {info['frames_used']} frames "
            f"({info['motion']} motion); phases deg [{ph}]; wrote {args.out}",
            file=sys.stderr,
        )
    return 0
