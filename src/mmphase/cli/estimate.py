"""``mmphase estimate``: per-frame ego velocity of a raw ADC recording."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable
from typing import Any

from mmphase.cli.common import (
    PACKET_HEADERS,
    add_board_argument,
    add_recording_arguments,
    check_memory,
    check_outputs,
    dataset_layout,
    finite_float,
    input_path,
    non_negative_int,
    open_dataset_input,
    output_path,
    plural,
    positive_int,
    require,
    resolve_board,
    resolve_recording,
    single_threaded_blas,
)
from mmphase.cli.motion_args import add_motion_arguments, motion_options
from mmphase.cli.stamp_args import (
    add_stamp_arguments,
    check_stamp_options,
    frame_time_log,
    stamp_function,
)
from mmphase.errors import CaptureError, ConfigError
from mmphase.velocity.names import METHODS, MIN_SNR_DB_RANGE

DESCRIPTION = """\
Estimate the platform's forward velocity in every frame of a raw ADC recording.

phase (default): the phase of static reflectors along slow time (mm/s precision);
doppler: the paper's baseline, the peak Doppler-FFT bin of the strongest range bin;
doppler-interp: the same with sub-bin interpolation;
learned: a velocity network on range-Doppler-azimuth cubes, with a std; with an IMU
log (--imu, or imu.csv beside the recording) fused with the IMU baseline in a Kalman
filter (pip install 'mmphase[learned]');
milliego: a reproduction of milliEgo (TI-demo point clouds as depth images + IMU,
relative pose out, velocity derived; at least 6 frames).

Output columns: frame,time_s,velocity_mps,velocity_std_mps,n_reflectors,status
(velocity empty when a frame has no usable reflector; status says why).
--motion planar fits the radar's velocity vector (REP 103, radar frame: x forward,
y left): velocity_mps is then vx, and velocity_y_mps,velocity_y_std_mps,yaw_rate_rps,
yaw_rate_std_rps follow (yaw rate with --platform diff-drive only); --motion 3d adds
velocity_z_mps,velocity_z_std_mps. The correlations of the estimated axes follow last
(velocity_xy_corr, velocity_x_yaw_rate_corr, velocity_y_yaw_rate_corr; 3d also
velocity_xz_corr, velocity_yz_corr, velocity_z_yaw_rate_corr): with the stds they give
the full covariance that the ROS twist carries. --elevation-spread DEG (default 3) is the
reflectors' rms elevation where the array does not measure it (2 TX): it sets how much
the unseen elevations widen the std along the direction of travel (the estimates stay).
See docs/ego-motion.md. The learned method writes the planar columns: velocity_y_mps
and both stds, the yaw-rate and correlation columns empty; a milliego model trained with
lateral truth (the shipped one) too, with every std empty (docs/learned.md)."""

EPILOG = """\
examples:
  mmphase estimate rec/adc_data.bin --config rec/radar.cfg --out est.csv
  mmphase estimate rec/ --out est.csv                 (DIR/adc_data.bin + DIR/radar.cfg)
  mmphase estimate rec/ --method doppler --out doppler.csv
  mmphase estimate rec/ --peaks 8 --min-range 0.8 --reflectors refl.csv --out est.jsonl
  mmphase estimate rec/ --out est.mcap                (ROS 2 messages, see docs/ros.md)
  mmphase estimate rec/ --motion planar --platform diff-drive --mount 0.3,0 --out est.csv
  mmphase estimate rec/ --motion planar --calibration calib.json --out est.csv
  mmphase estimate rec/ --motion planar --elevation-spread 8 --out est.csv
"""


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "estimate",
        help="per-frame ego velocity (phase method or Doppler baselines)",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_board_argument(parser)
    add_recording_arguments(
        parser,
        "adc_data.bin (or several files read back to back, or <prefix>_Raw_0.bin), "
        "or a directory written by `mmphase simulate` (adc_data.bin + radar.cfg), or a "
        "dataset run read in place: a ColoRadar run, an I/Q-1M trace, a raw-ADC ROS bag "
        "(docs/datasets.md)",
    )
    parser.add_argument(
        "--method",
        choices=(*METHODS, "learned", "milliego"),
        default="phase",
        help="estimator (default: phase)",
    )
    learned = parser.add_argument_group("learned method")
    learned.add_argument(
        "--model",
        type=input_path,
        default=None,
        metavar="MODEL",
        help="model from `mmphase learned train` (default: the shipped one)",
    )
    learned.add_argument(
        "--imu",
        type=input_path,
        default=None,
        metavar="IMU.csv",
        help="IMU log (default: imu.csv beside the recording; radar-only when there is none)",
    )
    learned.add_argument(
        "--no-imu",
        action="store_true",
        help="the network alone, even with an imu.csv beside the recording",
    )
    parser.add_argument(
        "--out",
        "-o",
        type=output_path,
        default=None,
        metavar="OUT",
        help="output table (default: CSV on stdout)",
    )
    parser.add_argument(
        "--format",
        choices=("csv", "jsonl", "parquet", "mcap", "rosbag2"),
        default=None,
        help="output format (default: from the OUT suffix: .csv .jsonl .parquet, .mcap, "
        ".db3 = rosbag2; another suffix is an error); mcap/rosbag2 write ROS 2 messages "
        "(needs mmphase[ros], see docs/ros.md)",
    )
    ros_group = parser.add_argument_group("ROS 2 output (--out X.mcap, X.db3, --format rosbag2)")
    ros_group.add_argument(
        "--frame-id", default="radar", help="header frame id of the messages (default: radar)"
    )
    add_stamp_arguments(ros_group, "the recording")
    parser.add_argument(
        "--reflectors",
        type=output_path,
        default=None,
        metavar="OUT",
        help="also write per-reflector details (range, angle, radial "
        "velocity, SNR, used) to this table",
    )
    add_method_arguments(parser)
    add_motion_arguments(parser)
    r = parser.add_argument_group("input")
    r.add_argument("--start", type=non_negative_int, default=0, help="first frame (default: 0)")
    r.add_argument(
        "--frames", type=positive_int, default=None, metavar="N", help="estimate at most N frames"
    )
    add_stack_arguments(r)
    r.add_argument(
        "--packet-headers",
        choices=("auto", "yes", "no"),
        default="no",
        help="mmWave Studio record headers in the files (default: no)",
    )
    parser.add_argument(
        "--quiet", "-q", action="store_true", help="no summary and no progress bar on stderr"
    )
    parser.set_defaults(run=run)


def add_stack_arguments(group: Any) -> None:
    """``--stack-frames N`` and ``--stack-hop H`` (shared with ``mmphase stream``)."""
    group.add_argument(
        "--stack-frames",
        type=positive_int,
        default=None,
        metavar="N",
        help="N consecutive frames are one slow-time window, one row per window (few-loop "
        "frames, e.g. DART's 1 loop per 1 ms frame; docs/few-loop-frames.md)",
    )
    group.add_argument(
        "--stack-hop",
        type=positive_int,
        default=None,
        metavar="H",
        help="with --stack-frames: frames from one window's start to the next (default N; "
        "1 slides the window frame by frame)",
    )


def stack_options(args: argparse.Namespace, config, n_frames: int | None):
    """The :class:`mmphase.velocity.stack.StackOptions` of ``--stack-frames`` (None
    without it), checked against the config and the frames available, and its notes.

    Raises
    ------
    MmphaseError
        ``--stack-hop`` without ``--stack-frames``, ``--method learned``, more frames per
        window than available, fewer than 3 loops per window.
    """
    n = args.stack_frames
    if n is None:
        require(args.stack_hop is None, "--stack-hop needs --stack-frames")
        return None, []
    from mmphase.velocity.stack import StackOptions, check_stack

    require(
        getattr(args, "method", "phase") != "learned",
        "--stack-frames works with --method phase, doppler or doppler-interp",
    )
    require(
        n_frames is None or n <= n_frames,
        f"--stack-frames {n} is more than the {n_frames} frames to estimate",
    )
    loops = n * config.loops_per_frame
    require(
        loops >= 3,
        f"--stack-frames {n} gives {loops} loops per slow-time window "
        f"({config.loops_per_frame} per frame); at least 3 needed",
    )
    options = StackOptions(n, args.stack_hop)
    return options, check_stack(config, options, n_frames)


def add_method_arguments(parser: argparse.ArgumentParser) -> None:
    """The estimator options (``--peaks``, ``--min-range``, ...) with their defaults.

    Shared with ``mmphase stream`` so that live and offline estimates use the same
    defaults; :func:`method_options` turns the parsed arguments into the keyword
    arguments of :func:`mmphase.velocity.make_estimator`.
    """
    g = parser.add_argument_group("method options")
    g.add_argument(
        "--peaks",
        type=positive_int,
        default=None,
        help="candidate reflectors per frame (default: 5)",
    )
    g.add_argument(
        "--detector",
        choices=("peaks", "cfar"),
        default="peaks",
        help="phase method: candidates from the strongest maxima of the range-Doppler "
        "map, or CA-CFAR on its peak-over-Doppler profile (default: peaks)",
    )
    g.add_argument(
        "--min-range",
        type=finite_float(min=0),
        default=None,
        metavar="M",
        help="blank ranges below this, m (leakage, the platform; default: 0.5)",
    )
    g.add_argument(
        "--max-range",
        type=finite_float(min=0, min_exclusive=True),
        default=None,
        metavar="M",
        help="ignore ranges beyond this, m (default: 95%% of the max range)",
    )
    g.add_argument(
        "--gate-bins",
        type=finite_float(min=0, min_exclusive=True),
        default=None,
        help="static-reflector track gate, range bins (default: 3)",
    )
    g.add_argument(
        "--min-snr",
        type=finite_float(*MIN_SNR_DB_RANGE),
        default=None,
        metavar="DB",
        help="minimum peak power over the median of the detection profile, dB "
        "(phase: range-Doppler power; doppler: range-profile magnitude; default: 2.5)",
    )
    g.add_argument(
        "--max-angle",
        type=finite_float(min=0, max=90, min_exclusive=True),
        default=None,
        metavar="DEG",
        help="ignore reflectors further off boresight, degrees (default: 60)",
    )
    g.add_argument(
        "--window",
        choices=("hann", "hamming", "blackman", "rect"),
        default="hann",
        help="range window (default: hann)",
    )
    g.add_argument(
        "--profile-loops",
        type=positive_int,
        default=None,
        help="evenly spaced loops of the range profile and (phase) the range-Doppler "
        "detection map (default: 32)",
    )
    g.add_argument(
        "--no-angle",
        action="store_true",
        help="phase method: treat every reflector as on boresight (v = -v_r)",
    )
    g.add_argument(
        "--no-elevation",
        action="store_true",
        help="phase method: do not estimate elevation from elevated TX",
    )
    g.add_argument(
        "--doppler-angle",
        action="store_true",
        help="Doppler baselines: convert with the angle of arrival too (default: "
        "v = -v_r as in the paper)",
    )
    g.add_argument("--workers", type=positive_int, default=None, help="FFT threads")


def method_options(args: argparse.Namespace) -> dict:
    """Keyword arguments of :func:`mmphase.velocity.make_estimator` for ``args.method``.

    Raises
    ------
    MmphaseError
        ``--min-range`` not below ``--max-range`` (``--peaks`` and ``--profile-loops`` are
        counts >= 1 by their type).
    """
    if args.min_range is not None and args.max_range is not None:
        require(
            args.min_range < args.max_range,
            f"--min-range {args.min_range:g} must be below --max-range {args.max_range:g}",
        )
    given = dict(
        min_range_m=args.min_range,
        max_range_m=args.max_range,
        window=args.window,
        profile_loops=args.profile_loops,
        min_snr_db=args.min_snr,
        workers=args.workers,
    )
    if args.method == "phase":
        given.update(
            peaks=args.peaks,
            detector=args.detector,
            gate_bins=args.gate_bins,
            max_angle_deg=args.max_angle,
            angle=not args.no_angle,
            elevation=not args.no_elevation,
        )
    else:
        given.update(doppler_angle=args.doppler_angle)
    # options left out take the library's defaults (one source of truth)
    options = {k: v for k, v in given.items() if v is not None}
    return options


def _check_output_format(args: argparse.Namespace) -> str | None:
    """The format of ``--out`` (None for stdout), checked before any work."""
    from mmphase.io.tables import ROS_FORMATS, TABLE_FORMATS, output_format

    if args.out is None or str(args.out) == "-":
        fmt = args.format
    else:
        fmt = output_format(args.out, args.format, TABLE_FORMATS + ROS_FORMATS, "--out")
    if args.reflectors is not None:
        output_format(args.reflectors, None, TABLE_FORMATS, "--reflectors")
    check_stamp_options(args, fmt in ROS_FORMATS)
    if fmt in ROS_FORMATS:
        if not args.frame_id or any(c.isspace() for c in args.frame_id):
            raise ConfigError(f"--frame-id {args.frame_id!r} must be non-empty without spaces")
        if args.out is None or str(args.out) == "-":
            raise ConfigError(f"--format {fmt} needs --out")
        from mmphase.io.bag import check_bag_output

        check_bag_output(args.out, fmt)
    return fmt


def _written_path(out, fmt: str | None):
    """What ``--out`` became: a rosbag2 ``NAME.db3`` is the directory ``NAME``."""
    if fmt == "rosbag2":
        from mmphase.io.bag import bag_path

        return bag_path(out, fmt)
    return out


def _ros_options(args: argparse.Namespace, fmt: str | None, paths: list, config) -> dict:
    """Keyword arguments of the ROS 2 estimate writer (empty for a table)."""
    from mmphase.io.tables import ROS_FORMATS

    if fmt not in ROS_FORMATS:
        return {}
    options: dict = {"frame_id": args.frame_id}
    stamps = stamp_function(frame_time_log(args, paths[0]), config.frame_period_s)
    if stamps is not None:
        options["stamps"] = stamps
    return options


def _open_dataset(args: argparse.Namespace, layout, out_format: str | None):  # -> DatasetRun
    """A dataset run read in place, its notes printed (unless ``--quiet``)."""
    from mmphase.io.tables import ROS_FORMATS

    if args.time_base == "wallclock" and args.frame_times is None and out_format in ROS_FORMATS:
        raise ConfigError(
            f"{args.recording[0]}: a dataset run has no frame-time log: give --frame-times, or "
            f"convert it ({layout.convert}), which writes frame_times.csv"
        )
    dataset = open_dataset_input(args, layout)
    if not args.quiet:
        print(f"{layout.looks_for}: {len(dataset)} frames, read in place", file=sys.stderr)
    return dataset


def _recording_extras(args: argparse.Namespace) -> tuple[dict | None, str | None, Any]:
    """What a directory written by ``mmphase record`` says of its capture: arrival times
    and incomplete frames (``frames.csv``: those frames get the status ``incomplete``, no
    velocity from zeros) and layout (``recording.json``); Nones for other captures."""
    paths = list(args.recording)
    if len(paths) != 1 or not paths[0].is_dir():
        return None, None, None
    from mmphase.live.recorder import LOG_NAME, read_frame_holes, read_frame_log, recording_layout

    log = paths[0] / LOG_NAME
    if not log.exists():  # a converted dataset run lists its zero-filled frames
        return None, recording_layout(paths[0]), _converted_holes(paths[0])
    # a FIFO or a device there is refused (read_frame_log checks it is a regular file)
    return read_frame_log(log), recording_layout(paths[0]), read_frame_holes(log)


def _converted_holes(directory) -> frozenset[int] | None:
    """The ``incomplete_frames`` of a ``dataset.json`` (``mmphase dataset``), or None."""
    import json

    from mmphase.files.reading import MAX_CONFIG_BYTES, read_bounded_text

    meta = directory / "dataset.json"
    if not meta.is_file():
        return None
    try:
        frames = json.loads(read_bounded_text(meta, "dataset.json", MAX_CONFIG_BYTES))
        frames = frames.get("incomplete_frames") if isinstance(frames, dict) else None
    except json.JSONDecodeError:
        raise CaptureError(f"{meta}: not JSON") from None
    if not frames:
        return None
    if not isinstance(frames, list) or not all(isinstance(f, int) for f in frames):
        raise CaptureError(f"{meta}: incomplete_frames is not a list of frame numbers")
    return frozenset(frames)


def _skipping(holes, config, method: str, options: dict):
    """The estimator of ``method``, which gives the frames in ``holes`` no estimate
    (None without a frame log: ``estimate_capture`` makes its own)."""
    if holes is None:
        return None
    from mmphase.velocity import make_estimator
    from mmphase.velocity.api import SkipFrames

    return SkipFrames(make_estimator(config, method, options), holes)


def _with_arrival(row: dict, arrivals: dict) -> dict:
    utc, unix = arrivals.get(int(row["frame"]), ("", float("nan")))
    return {**row, "arrival_utc": utc, "arrival_unix_s": unix}


def run(args: argparse.Namespace) -> int:
    single_threaded_blas()

    from mmphase.io.calibration import calibration_options
    from mmphase.radar.capture import open_capture
    from mmphase.radar.load import load_config
    from mmphase.velocity.columns import estimate_columns

    layout = dataset_layout(args)  # a dataset run read in place, else a recording
    paths, config_path = resolve_recording(args) if layout is None else (args.recording, None)
    check_outputs(
        args,
        [("--out", args.out), ("--reflectors", args.reflectors)],
        [("RECORDING", p) for p in paths]
        + [("--config", config_path), ("--frame-times", args.frame_times)]
        + [("--model", args.model), ("--imu", args.imu), ("--calibration", args.calibration)],
        stdout=["--out"],
    )
    _check_method_inputs(args)  # cross-option checks before any work
    motion = motion_options(args)
    if args.out is None or str(args.out) == "-":
        require(args.format in (None, "csv"), "--format jsonl/parquet needs --out FILE")
    out_format = _check_output_format(args)
    dataset = None
    if layout is None:  # a directory written by `mmphase record`: layout, arrival times
        arrivals, recorded_layout, holes = _recording_extras(args)
        assert config_path is not None  # resolve_recording found one
        config = load_config(
            config_path,
            layout=args.layout or recorded_layout,
            board=resolve_board(args, paths),
        )
    else:
        dataset = _open_dataset(args, layout, out_format)
        arrivals, holes, config, config_path = None, dataset.holes or None, dataset.config, paths[0]
    # a frame as int16, as complex128 and a few FFT outputs of that size
    check_memory(8 * 4 * config.frame_bytes, "one frame of this config")
    options = method_options(args)
    if args.min_range is not None:
        require(
            args.min_range < config.max_range_m,
            f"--min-range {args.min_range:g} m is beyond the max range "
            f"{config.max_range_m:.2f} m of {config_path}",
        )
    options.update(motion)
    if args.method == "phase":  # --calibration, else the config's compensation
        options.update(calibration_options(args.calibration, config, args.motion))
    columns = estimate_columns(args.motion if args.method == "phase" else "forward")
    headers = PACKET_HEADERS[args.packet_headers]
    ros_options = _ros_options(args, out_format, paths, config)  # the frame-time log, read first

    frames = dataset.frames if dataset is not None else None
    with frames or open_capture(
        paths if len(paths) > 1 else paths[0], config, packet_headers=headers
    ) as capture:
        stack, stop = _checked_range(args, capture, config)
        rows: Iterable[Any]
        if args.method in ("learned", "milliego"):
            from mmphase.learned.rows import learned_rows

            rows, learned_motion = learned_rows(
                capture,
                config,
                paths[0],
                model=args.model,
                imu=False if args.no_imu else args.imu,
                span=(args.start, stop),
                quiet=args.quiet,
                method=args.method,
            )
            # a model trained with lateral truth writes the planar columns (vy; no std)
            columns = estimate_columns(learned_motion)
            if holes is not None:  # the network saw their zeros: no estimate there
                from mmphase.velocity.api import mark_incomplete

                rows = mark_incomplete(rows, holes)
        else:
            rows = _frame_rows(args, capture, config, options, stack, holes, stop)
        to_stdout = args.out is None or str(args.out) == "-"
        tally = _write_rows(args, rows, columns, out_format, arrivals, ros_options)
    if not args.quiet:
        _print_summary(args, tally, to_stdout, out_format)
    return 0


def _checked_range(args: argparse.Namespace, capture, config) -> tuple[Any, int | None]:
    """``--start``, ``--frames`` and ``--stack-frames`` checked against the capture, its
    warnings printed; the stack options (None without) and the stop frame."""
    stop = None if args.frames is None else args.start + args.frames
    if args.start >= len(capture):
        raise CaptureError(f"--start {args.start}: the recording has {len(capture)} frames")
    available = min(len(capture), len(capture) if stop is None else stop) - args.start
    stack, stack_notes = stack_options(args, config, available)
    if stack is not None:
        check_memory(8 * 4 * config.frame_bytes * stack.frames, "one --stack-frames window")
    if not args.quiet:
        for w in capture.warnings:
            print(f"warning: {w}", file=sys.stderr)
        for w in config.warnings():
            # a window's loops are what the fit sees, not a frame's
            if stack is None or "loops per frame" not in w:
                print(f"warning: {w}", file=sys.stderr)
        for w in stack_notes:
            print(f"note: {w}", file=sys.stderr)
    return stack, stop


def _frame_rows(args, capture, config, options, stack, holes, stop) -> Iterable[Any]:
    """The estimates of a frame method (phase, Doppler), frame by frame or, with
    ``stack``, window by window; a recording's ``holes`` get no estimate from zeros."""
    from mmphase.velocity import estimate_capture, kernels

    # a long run takes the compiled kernels when they are installed and compiled
    kernels.expect_frames(min(len(capture), len(capture) if stop is None else stop) - args.start)
    if stack is not None:
        from mmphase.velocity.stack import estimate_stacked

        return estimate_stacked(
            capture,
            args.method,
            options,
            stack,
            progress=not args.quiet,
            start=args.start,
            stop=stop,
            skip=holes if holes is not None else (),
        )
    return estimate_capture(
        capture,
        config,
        args.method,
        options,
        progress=not args.quiet,
        start=args.start,
        stop=stop,
        estimator=_skipping(holes, config, args.method, options),
    )


def _check_method_inputs(args: argparse.Namespace) -> None:
    """The options of one method only, and the input files they name."""
    if args.method not in ("learned", "milliego"):
        require(args.model is None, "--model needs --method learned or milliego")
        require(
            args.imu is None,
            "--imu needs --method learned or milliego (the IMU baseline: mmphase imu)",
        )
        require(not args.no_imu, "--no-imu needs --method learned or milliego")
    require(args.imu is None or not args.no_imu, "--imu and --no-imu exclude each other")
    if args.method != "phase":
        require(args.calibration is None, "--calibration needs --method phase")
    for option, path in (("--model", args.model), ("--imu", args.imu)):
        require(path is None or path.is_file(), f"{option} {path}: not found (or not a file)")
    require(
        args.calibration is None or args.calibration.is_file(),
        f"--calibration {args.calibration}: not found (or not a file)",
    )


def _write_rows(
    args, rows, columns, out_format, arrivals, ros_options
) -> tuple[int, int, float, dict]:
    """Write the rows to ``--out`` (or stdout) and ``--reflectors``; the frames, the frames
    with an estimate, the sum of their velocities and the count of each status."""
    import numpy as np

    from mmphase.io.tables import (
        REFLECTOR_COLUMNS,
        ROS_FORMATS,
        TableWriter,
        csv_line,
        marked_row,
        open_estimate_writer,
        reflector_rows,
    )
    from mmphase.live.clock import ARRIVAL_COLUMNS

    out_writer = refl_writer = None
    to_stdout = args.out is None or str(args.out) == "-"
    n_frames, n_good, v_sum = 0, 0, 0.0
    statuses: dict[str, int] = {}
    refl_columns: tuple[str, ...] = REFLECTOR_COLUMNS
    if arrivals is not None:
        columns, refl_columns = columns + ARRIVAL_COLUMNS, refl_columns + ARRIVAL_COLUMNS
    try:
        if not to_stdout:
            out_writer = open_estimate_writer(
                args.out,
                out_format,
                columns,
                **ros_options,
            )
        else:
            if args.format not in (None, "csv"):
                raise ConfigError("--format jsonl/parquet needs --out")
            sys.stdout.write(",".join(columns) + "\n")
        if args.reflectors is not None:
            refl_writer = TableWriter(args.reflectors, refl_columns)
        for est in rows:
            row = est.row() if arrivals is None else _with_arrival(est.row(), arrivals)
            row = marked_row(row)  # an "ok" without a finite velocity says so, on stdout too
            if out_writer is not None:  # a ROS 2 writer takes the reflectors too
                out_writer.write(est if out_format in ROS_FORMATS else row)
            else:
                sys.stdout.write(csv_line(row, columns))
            if refl_writer is not None:
                for r in reflector_rows(est):
                    refl_writer.write(r if arrivals is None else _with_arrival(r, arrivals))
            n_frames += 1
            if np.isfinite(est.velocity_mps):
                n_good += 1
                v_sum += est.velocity_mps
            status = row.get("status", est.status)
            statuses[status] = statuses.get(status, 0) + 1
    except BaseException:
        for w in (out_writer, refl_writer):
            if w is not None:
                w.abort()
        raise
    for w in (out_writer, refl_writer):
        if w is not None:
            w.close()
    return n_frames, n_good, v_sum, statuses


def _print_summary(args: argparse.Namespace, tally, to_stdout: bool, out_format) -> None:
    n_frames, n_good, v_sum, statuses = tally
    summary = ", ".join(f"{k} {n}" for k, n in sorted(statuses.items()))
    mean = f"{v_sum / n_good:+.4f} m/s" if n_good else "n/a"
    unit = "frame" if args.stack_frames is None else "window"
    print(
        f"estimate ({args.method}): {plural(n_frames, unit)} ({summary}); "
        f"mean velocity {mean}"
        + ("" if to_stdout else f"; wrote {_written_path(args.out, out_format)}"),
        file=sys.stderr,
    )
    if n_frames and n_good < n_frames:
        pct = 100.0 * (n_frames - n_good) / n_frames
        print(f"note: {pct:.0f}% of {unit}s have no estimate", file=sys.stderr)
