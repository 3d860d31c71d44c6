"""``mmphase odometry``: per-frame velocity (and yaw rate) to the radar's trajectory."""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path

from mmphase.cli.common import (
    add_config_argument,
    check_outputs,
    finite_float,
    imu_extrinsic,
    input_path,
    int_range,
    mount,
    output_path,
    still_period,
)
from mmphase.cli.stamp_args import (
    add_stamp_arguments,
    check_stamp_options,
    frame_time_log,
    stamp_function,
)
from mmphase.velocity.names import PLATFORMS

TABLE_FORMATS = ("tum", "csv", "jsonl", "parquet", "mcap", "rosbag2")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "odometry",
        help="integrate per-frame velocity and yaw rate into the radar's trajectory (TUM)",
        description="Integrate an estimate's per-frame radar velocity (velocity_mps = vx "
        "forward, velocity_y_mps left, velocity_z_mps up) and heading (its yaw_rate_rps, an "
        "IMU's gyro with the bias from its still start, or the no-side-slip constraint of a "
        "differential-drive platform) into the trajectory of the radar frame: TUM 't x y z "
        "qx qy qz qw', radar time, origin and heading 0 at the first frame, x forward, y "
        "left (REP 103). Frames without an estimate are bridged and counted; the "
        "estimate's std columns are propagated into a per-pose covariance (written by "
        "--table or a CSV/JSON Lines/Parquet --out).",
    )
    parser.add_argument("estimate", type=input_path, metavar="EST.csv", help="per-frame estimate")
    parser.add_argument(
        "--out",
        type=output_path,
        required=True,
        metavar="TRAJ.tum",
        help="trajectory: TUM (.tum/.txt), or a table with covariance (.csv, .jsonl, .parquet), "
        "or ROS 2 nav_msgs/Odometry + /tf (.mcap, .db3 = rosbag2; docs/ros.md)",
    )
    parser.add_argument(
        "--format",
        choices=TABLE_FORMATS,
        default=None,
        help="format of --out (default: from its suffix: .tum/.txt, .csv, .jsonl/.ndjson, "
        ".parquet/.pq, .mcap, .db3; another suffix is refused)",
    )
    parser.add_argument(
        "--table",
        type=output_path,
        default=None,
        metavar="TRAJ.csv",
        help="also write the poses with their covariance as a table (.csv, .jsonl, .parquet)",
    )
    parser.add_argument("--imu", type=input_path, default=None, metavar="IMU.csv", help="IMU log")
    parser.add_argument(
        "--imu-still",
        type=still_period,
        default=None,
        metavar="END|START:END",
        help="the IMU's still period for the gyro bias, seconds of the IMU clock "
        "(default: detected at the start of the log)",
    )
    parser.add_argument(
        "--imu-time-offset",
        type=finite_float(-1e6, 1e6),
        default=0.0,
        metavar="S",
        help="IMU time minus radar time, s (default 0: the IMU is on the radar clock)",
    )
    parser.add_argument(
        "--mount",
        type=mount,
        default=None,
        metavar="FWD,LEFT[,YAW_DEG]",
        help="the radar's position (m) and boresight (deg, CCW) in the platform frame, the "
        "axle centre being the origin",
    )
    parser.add_argument(
        "--platform",
        choices=PLATFORMS,
        default="holonomic",
        help="diff-drive: without a yaw rate from the estimate or --imu, take it from the "
        "no-side-slip constraint (needs --mount); holonomic (default): leave it to them",
    )
    parser.add_argument(
        "--frame",
        dest="output_frame",
        choices=("radar", "platform"),
        default="radar",
        help="trajectory of the radar (default) or of the platform origin (needs --mount)",
    )
    add_config_argument(parser, required=False)
    ros_group = parser.add_argument_group("ROS 2 output (--out X.mcap, X.db3)")
    add_stamp_arguments(ros_group, "EST.csv")
    _add_6dof_arguments(parser)
    parser.add_argument(
        "--substeps",
        type=int_range(1, 10000),
        default=16,
        metavar="N",
        help="integration steps per frame interval (default 16)",
    )
    parser.set_defaults(run=run)


def _add_6dof_arguments(parser: argparse.ArgumentParser) -> None:
    """``--motion`` and ``--imu-extrinsic``."""
    six = parser.add_argument_group(
        "6-DoF radar-inertial odometry (--motion 6dof; docs/odometry.md)"
    )
    six.add_argument(
        "--motion",
        choices=("planar", "6dof"),
        default="planar",
        help="planar (default): heading about z only; 6dof: the radar's full pose in a "
        "gravity-aligned world (z up, origin and yaw 0 at the first frame) from a --motion 3d "
        "estimate fused with --imu on GTSAM (the odometry extra); poses at the frames' "
        "sample times, with their 6x6 covariance",
    )
    six.add_argument(
        "--imu-extrinsic",
        type=imu_extrinsic,
        default=None,
        metavar="X,Y,Z,ROLL,PITCH,YAW",
        help="with --motion 6dof: the IMU's pose in the radar frame: its origin (m, radar "
        "axes) and its axes' roll, pitch, yaw relative to the radar's (deg); default 0 (the "
        "IMU at the radar, axes parallel)",
    )
    for flag, metavar, text in (
        (
            "--gyro-walk",
            "RAD_S2",
            "with --motion 6dof: the gyro bias random walk, rad/s^2/sqrt(Hz) (default 2e-4, "
            "a conservative consumer MEMS IMU; give your IMU's; the white noise is measured on "
            "the still start)",
        ),
        (
            "--accel-walk",
            "M_S3",
            "with --motion 6dof: the accelerometer bias random walk, m/s^3/sqrt(Hz) (default "
            "3e-3)",
        ),
    ):
        six.add_argument(
            flag,
            type=finite_float(min=0, max=1e3, min_exclusive=True, max_exclusive=True),
            default=None,
            metavar=metavar,
            help=text,
        )
    six.add_argument(
        "--gravity",
        type=finite_float(min=9.7, max=9.9),
        default=None,
        metavar="M_S2",
        help="with --motion 6dof: the local gravity, m/s^2 (default 9.80665, the standard; "
        "the still start's excess over it is the accelerometer's bias along gravity)",
    )


def _out_format(path: Path, given: str | None) -> str:
    """The format of ``--out``: ``--format``, else its suffix (refused when it names none)."""
    from mmphase.io.tables import output_format

    return output_format(path, given, TABLE_FORMATS, "--out")


def run(args: argparse.Namespace) -> int:
    from mmphase.errors import MmphaseError

    if args.imu_still is not None and args.imu is None:
        raise MmphaseError("--imu-still needs --imu")
    _check_6dof_options(args)
    if args.output_frame == "platform" and args.mount is None:
        raise MmphaseError("--frame platform needs --mount FWD,LEFT[,YAW_DEG]")
    check_outputs(
        args,
        [("--out", args.out), ("--table", args.table)],
        [
            ("EST.csv", args.estimate),
            ("--imu", args.imu),
            ("--config", args.config),
            ("--frame-times", args.frame_times),
        ],
    )
    fmt = _out_format(args.out, args.format)
    if args.table is not None:
        from mmphase.io.tables import TABLE_FORMATS as TABLES
        from mmphase.io.tables import output_format

        output_format(args.table, None, TABLES, "--table")
    check_stamp_options(args, fmt in ("mcap", "rosbag2"))
    for option, path in (("EST.csv", args.estimate), ("--imu", args.imu)):
        if path is not None and not path.is_file():
            what = "is a directory" if path.is_dir() else "not found"
            raise MmphaseError(f"{option} {path}: {what}")
    if fmt in ("mcap", "rosbag2"):
        from mmphase.io.bag import check_bag_output

        check_bag_output(args.out, fmt)
    # the same frame-time log as `estimate --time-base wallclock` (beside EST.csv)
    stamp_log = frame_time_log(args, args.estimate)

    from mmphase.odometry.integrate import (
        integrate,
        platform_trajectory,
        read_frame_velocities,
    )

    mount = args.mount
    velocities, warnings = read_frame_velocities(args.estimate)
    offset = 0.0
    frame_period = velocities.frame_period_s
    if args.config is not None:
        from mmphase.cli.common import load_config_from_args

        config = load_config_from_args(args)
        offset = config.active_frame_time_s / 2
        frame_period = config.frame_period_s
    # read the log before the work: the stamps of `estimate` for the same frames
    stamps = stamp_function(stamp_log, frame_period)
    if args.motion == "6dof":
        for w in warnings:
            print(f"warning: {w}", file=sys.stderr)
        written = _run_6dof(args, fmt, velocities, offset, stamps)
        print(f"wrote {', '.join(str(p) for p in written)}", file=sys.stderr)
        return 0
    gyro = _gyro(args)
    no_rate = gyro is None and not velocities.has_yaw_rate
    if args.platform == "diff-drive" and no_rate and (mount is None or mount.forward_m == 0.0):
        raise MmphaseError(
            "--platform diff-drive needs --mount FWD,LEFT[,YAW] with FWD != 0 (the radar "
            "ahead of or behind the axle) to give the yaw rate"
        )
    odo = integrate(
        velocities,
        gyro=gyro,
        mount=mount,
        platform=args.platform,
        sample_offset_s=offset,
        substeps=args.substeps,
    )
    if args.output_frame == "platform":
        assert mount is not None  # checked above: --frame platform needs --mount
        odo = platform_trajectory(odo, mount)
    for w in warnings + odo.warnings:
        print(f"warning: {w}", file=sys.stderr)
    written = _write_outputs(args, fmt, odo, velocities, stamps)
    _print_summary(args, odo, written)
    return 0


def _check_6dof_options(args: argparse.Namespace) -> None:
    """The options that --motion 6dof needs or refuses, before any work."""
    from mmphase.errors import MmphaseError

    if args.motion != "6dof":
        for flag, value in (
            ("--imu-extrinsic", args.imu_extrinsic),
            ("--gyro-walk", args.gyro_walk),
            ("--accel-walk", args.accel_walk),
            ("--gravity", args.gravity),
        ):
            if value is not None:
                raise MmphaseError(f"{flag} needs --motion 6dof")
        return
    if args.imu is None:
        raise MmphaseError("--motion 6dof needs --imu IMU.csv (the IMU log to fuse)")
    for flag, given in (
        ("--mount", args.mount is not None),
        ("--frame platform", args.output_frame == "platform"),
        ("--platform diff-drive", args.platform == "diff-drive"),
    ):
        if given:
            raise MmphaseError(f"{flag} is planar; --motion 6dof takes --imu-extrinsic")
    from mmphase.odometry.rio import import_gtsam

    import_gtsam()


def _run_6dof(args: argparse.Namespace, fmt: str, velocities, offset: float, stamps) -> list:
    """``--motion 6dof``: the radar-inertial odometry, written; the paths written."""
    import dataclasses

    from mmphase.io.imu_csv import read_imu_csv
    from mmphase.odometry.imu_preint import Extrinsic
    from mmphase.odometry.rio import RioOptions, rio_odometry

    log = read_imu_csv(args.imu)
    still = args.imu_still
    if still is not None and not isinstance(still, tuple):
        still = (float(log.time_s[0]), float(still))
    options = RioOptions(
        extrinsic=args.imu_extrinsic or Extrinsic(),
        sample_offset_s=offset,
        time_offset_s=args.imu_time_offset,
        still_s=still,
    )
    given = {
        "gyro_walk": args.gyro_walk,
        "accel_walk": args.accel_walk,
        "gravity_mps2": args.gravity,
    }
    options = dataclasses.replace(options, **{k: v for k, v in given.items() if v is not None})
    odo = rio_odometry(velocities, log, options)
    for w in odo.warnings:
        print(f"warning: {w}", file=sys.stderr)
    written = _write_6dof(args, fmt, odo, velocities, stamps)
    import math

    end, rpy = odo.position[-1], odo.rpy[-1]
    drift = float(odo.position_std_m[-1])
    print(
        f"{args.estimate}: {len(odo.frame)} frames, {odo.n_bridged} without an estimate (IMU "
        f"only); path {odo.path_length_m:.3f} m, end ({end[0]:.3f}, {end[1]:.3f}, "
        f"{end[2]:.3f}) m, roll {math.degrees(rpy[0]):.1f} pitch {math.degrees(rpy[1]):.1f} "
        f"yaw {math.degrees(rpy[2]):.1f} deg; drift {drift:.4f} m (1 sigma)",
        file=sys.stderr,
    )
    return written


def _write_6dof(args: argparse.Namespace, fmt: str, odo, velocities, stamps) -> list:
    """Write ``--out`` (and ``--table``) of a 6-DoF run: both or neither."""
    from mmphase.files import atomic_path
    from mmphase.odometry.rio import write_rio_bag, write_rio_table, write_rio_tum

    with contextlib.ExitStack() as stack:
        staged = args.out
        shown = args.out
        if args.table is not None and fmt == "rosbag2":
            from mmphase.files.dirs import staged_dir
            from mmphase.io.bag import bag_path

            staged = stack.enter_context(staged_dir(bag_path(args.out, fmt)))
        elif args.table is not None:
            staged = stack.enter_context(atomic_path(args.out, ".part"))
        if fmt == "tum":
            write_rio_tum(odo, staged)
        elif fmt in ("mcap", "rosbag2"):
            from mmphase.io.bag import bag_path

            write_rio_bag(odo, staged, fmt, velocities, stamps=stamps)
            if fmt == "rosbag2":
                shown = bag_path(args.out, fmt)
        else:
            write_rio_table(odo, staged, fmt)
        written = [shown]
        if args.table is not None:
            write_rio_table(odo, args.table)
            written.append(args.table)
    return written


def _gyro(args: argparse.Namespace):
    """The gyro heading of ``--imu`` (with ``--imu-still``), or None."""
    if args.imu is None:
        return None
    from mmphase.errors import MmphaseError
    from mmphase.io.imu_csv import read_imu_csv
    from mmphase.odometry.integrate import gyro_heading

    log = read_imu_csv(args.imu)
    still = args.imu_still
    if still is not None and not isinstance(still, tuple):
        still = (float(log.time_s[0]), float(still))
    if still is not None and still[1] > float(log.time_s[-1]):
        t0, t1 = float(log.time_s[0]), float(log.time_s[-1])
        raise MmphaseError(
            f"--imu-still ends at {still[1]:g} s, after the IMU log ({t0:g}-{t1:g} s)"
        )
    return gyro_heading(log, still_s=still, time_offset_s=args.imu_time_offset)


def _write_outputs(args: argparse.Namespace, fmt: str, odo, velocities, stamps) -> list:
    """Write ``--out`` (and ``--table``): both or neither; the paths written."""
    from mmphase.files import atomic_path
    from mmphase.odometry.integrate import write_table, write_tum

    # with --table, --out is staged as OUT.part (a rosbag2 directory in a hidden
    # directory beside it; removed on any failure, see mmphase.files) and moved into
    # place only once the table is written too: both outputs or neither
    with contextlib.ExitStack() as stack:
        staged = args.out
        if args.table is not None and fmt == "rosbag2":
            from mmphase.files.dirs import staged_dir
            from mmphase.io.bag import bag_path

            staged = stack.enter_context(staged_dir(bag_path(args.out, fmt)))
        elif args.table is not None:
            staged = stack.enter_context(atomic_path(args.out, ".part"))
        shown = args.out
        if fmt == "tum":
            write_tum(odo, staged)
        elif fmt in ("mcap", "rosbag2"):
            from mmphase.io.bag import bag_path, write_odometry_result

            # the twist is the radar's: only when the poses are the radar frame's
            radar_frame = args.output_frame != "platform"
            twist_source = velocities if radar_frame else None
            write_odometry_result(odo, staged, fmt, twist_source, stamps=stamps)
            if fmt == "rosbag2":  # NAME.db3 is the bag directory NAME
                shown = bag_path(args.out, fmt)
        else:
            write_table(odo, staged, fmt)
        written = [shown]
        if args.table is not None:
            write_table(odo, args.table)
            written.append(args.table)
    return written


def _print_summary(args: argparse.Namespace, odo, written: list) -> None:
    import math

    end = odo.position[-1]
    drift = float(odo.position_std_m[-1])
    drift_text = f"{drift:.4f} m (1 sigma)" if math.isfinite(drift) else "unknown (no std columns)"
    print(
        f"{args.estimate}: {len(odo.frame)} frames, {odo.n_bridged} bridged, yaw from "
        f"{odo.yaw_source}; path {odo.path_length_m:.3f} m, end ({end[0]:.3f}, {end[1]:.3f}, "
        f"{end[2]:.3f}) m, heading {math.degrees(odo.yaw[-1]):.1f} deg; drift {drift_text}",
        file=sys.stderr,
    )
    if args.config is None:
        print(
            "note: without --config the velocities are taken at the frame starts (give the "
            "radar config to take them at the middle of each frame's chirps)",
            file=sys.stderr,
        )
    print(f"wrote {', '.join(str(p) for p in written)}", file=sys.stderr)
