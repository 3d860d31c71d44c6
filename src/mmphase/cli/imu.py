"""``mmphase imu``: the IMU baseline (an MPU6050-like log to forward velocity)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mmphase.cli.common import (
    add_config_argument,
    check_outputs,
    finite_float,
    load_config_from_args,
    output_path,
    plural,
    positive_int,
    still_period,
)

_still = still_period  # END or START:END seconds


FLAGS = {"still_s": "--still"}
"""Library parameters worded as this command's flags in its error messages."""


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "imu",
        help="the IMU baseline: an MPU6050-like log to forward velocity",
        description="Calibrate gyro bias and gravity on the initial still period, track "
        "attitude with the gyro when the platform turns, integrate the forward "
        "acceleration; optional zero-velocity updates. With --config the output is per "
        "radar frame (frame,time_s,velocity_mps, mean over each frame's active chirps), "
        "otherwise per IMU sample (time_s,velocity_mps).",
    )
    parser.add_argument("log", type=Path, metavar="IMU.csv", help="IMU log (time_s,ax_mps2,...)")
    parser.add_argument(
        "--out",
        type=output_path,
        required=True,
        metavar="OUT.csv",
        help="frame,time_s,velocity_mps with --config, else time_s,velocity_mps: .csv, "
        ".jsonl/.ndjson or .parquet/.pq (- for CSV on stdout)",
    )
    add_config_argument(parser, required=False)
    parser.add_argument(
        "--forward-axis",
        default="x",
        metavar="AXIS",
        help="body forward axis: x (default), -x, y, ... or 1,0,0",
    )
    parser.add_argument(
        "--still",
        type=_still,
        default=None,
        metavar="END|START:END",
        help="initial still period in seconds of the IMU clock (default: detected)",
    )
    parser.add_argument(
        "--orientation",
        choices=("auto", "gyro", "fixed"),
        default="auto",
        help="gyro tilt compensation: auto (only when gravity tilts > 2 deg in body "
        "axes), always (gyro), or never (fixed)",
    )
    parser.add_argument(
        "--zupt",
        action="store_true",
        help="zero-velocity updates at later still intervals (removes drift; offline only)",
    )
    parser.add_argument(
        "--time-offset",
        type=finite_float(-1e6, 1e6),
        default=0.0,
        metavar="S",
        help="added to radar times to get IMU times (default 0: the IMU is on the radar clock)",
    )
    parser.add_argument(
        "--frames", type=positive_int, default=None, metavar="N", help="number of radar frames"
    )
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from mmphase.evaluate.metrics import write_velocity_csv
    from mmphase.io.imu_csv import read_imu_csv
    from mmphase.truth.motion_capture import per_frame_truth
    from mmphase.velocity.imu import imu_forward_velocity

    check_outputs(
        args,
        [("--out", args.out)],
        [("IMU.csv", args.log), ("--config", args.config)],
        stdout=["--out"],
    )
    out_format = None
    if str(args.out) != "-":
        from mmphase.io.tables import TABLE_FORMATS, output_format

        out_format = output_format(args.out, None, TABLE_FORMATS, "--out")
    if args.frames is not None and args.config is None:
        from mmphase.errors import MmphaseError

        raise MmphaseError("--frames needs --config (frames are radar frames)")
    config = load_config_from_args(args) if args.config is not None else None
    log = read_imu_csv(args.log)
    if args.still is not None:
        from mmphase.errors import MmphaseError

        end = args.still[1] if isinstance(args.still, tuple) else args.still
        t0, t1 = float(log.time_s[0]), float(log.time_s[-1])
        if end > t1:
            raise MmphaseError(f"--still ends at {end:g} s, after the IMU log ({t0:g}-{t1:g} s)")
    result = imu_forward_velocity(
        log,
        still_s=args.still,
        forward_axis=args.forward_axis,
        orientation=args.orientation,
        zupt=args.zupt,
    )
    s0, s1 = result.still_s
    print(
        f"IMU {args.log}: {log.time_s.size} samples; still period {s0:.3f}-{s1:.3f} s, "
        f"gyro bias ({', '.join(f'{b:.5f}' for b in result.gyro_bias_radps)}) rad/s, "
        f"orientation {result.orientation} (max tilt "
        f"{np.degrees(result.max_tilt_rad):.2f} deg)"
        + (f", {len(result.zupt_intervals)} zero-velocity update(s)" if args.zupt else ""),
        file=sys.stderr,
    )
    if config is not None:
        truth = per_frame_truth(
            result.signal, config, frames=args.frames, time_offset_s=args.time_offset
        )
        columns: tuple[np.ndarray, np.ndarray, np.ndarray | None] = (
            truth.time_s,
            truth.velocity_mps,
            truth.frame,
        )
        what = plural(truth.frame.size, "frame")
    else:
        columns = (result.time_s, result.velocity_mps, None)
        what = plural(result.time_s.size, "sample")
    if str(args.out) == "-":
        _write_csv_stdout(*columns)
    else:
        write_velocity_csv(args.out, *columns, format=out_format)
        print(f"wrote {args.out}: {what}", file=sys.stderr)
    return 0


def _write_csv_stdout(time_s, velocity_mps, frame) -> None:
    """What :func:`mmphase.evaluate.metrics.write_velocity_csv` writes, on stdout."""
    import math

    out = ["frame,time_s,velocity_mps\n" if frame is not None else "time_s,velocity_mps\n"]
    for k in range(len(time_s)):
        v = velocity_mps[k]
        cell = f"{v:.6f}" if math.isfinite(v) else ""
        head = f"{int(frame[k])}," if frame is not None else ""
        out.append(f"{head}{time_s[k]:.6f},{cell}\n")
    sys.stdout.write("".join(out))
    sys.stdout.flush()
