"""``--time-base`` and ``--frame-times``: the stamps of ROS 2 output, shared by ``estimate``
and ``odometry`` so that a recording's twists and trajectory carry the same stamps (no
numpy import here)."""

from __future__ import annotations

import argparse
from pathlib import Path

from mmphase.cli.common import input_path
from mmphase.errors import ConfigError

TIME_BASES = ("radar", "wallclock")


def add_stamp_arguments(group: argparse._ArgumentGroup, beside: str) -> None:
    """Add ``--time-base radar|wallclock`` and ``--frame-times CSV`` to ``group``.

    Parameters
    ----------
    group : argparse argument group (or parser)
    beside : str
        Where the frame-time log is looked for by default (for the help text), e.g.
        ``"the recording"``.
    """
    group.add_argument(
        "--time-base",
        choices=TIME_BASES,
        default="radar",
        help="message stamps: radar time (s from the first frame) or the wall-clock "
        "arrival time of each frame from the recording's frame-time log (default: radar)",
    )
    group.add_argument(
        "--frame-times",
        type=input_path,
        default=None,
        metavar="CSV",
        help="the per-frame wall-clock log for --time-base wallclock (default: "
        f"frame_times.csv or frames.csv beside {beside})",
    )


def check_stamp_options(args: argparse.Namespace, ros_output: bool) -> None:
    """Option combinations of :func:`add_stamp_arguments`, before any work.

    Raises
    ------
    ConfigError
        ``--time-base``/``--frame-times`` without ROS 2 output, ``--frame-times`` without
        ``--time-base wallclock`` or not a file.
    """
    if not ros_output and (args.time_base != "radar" or args.frame_times is not None):
        raise ConfigError("--time-base/--frame-times apply to ROS 2 output (.mcap, rosbag2)")
    if args.frame_times is not None and args.time_base != "wallclock":
        raise ConfigError("--frame-times is the log of --time-base wallclock; add that option")
    if args.frame_times is not None and not args.frame_times.is_file():
        raise ConfigError(f"--frame-times {args.frame_times}: not a file")


def frame_time_log(args: argparse.Namespace, beside: Path) -> Path | None:
    """The frame-time log of ``--time-base wallclock`` (``--frame-times``, else the log
    beside ``beside``: :func:`mmphase.io.stamps.find_frame_times`); None for
    ``--time-base radar``.

    Raises
    ------
    ConfigError
        ``--time-base wallclock`` and no log.
    """
    if args.time_base != "wallclock":
        return None
    from mmphase.io.stamps import find_frame_times

    log = args.frame_times or find_frame_times(beside)
    if log is None:
        raise ConfigError(
            f"--time-base wallclock: {beside} has no frame-time log (frame_times.csv "
            "or frames.csv beside it); give --frame-times CSV or use --time-base radar"
        )
    return log


def stamp_function(log: Path | None, frame_period_s: float):  # -> Callable | None
    """``(frame, time_s) -> stamp_ns`` of a frame-time log (None: radar time, the
    writers' default)."""
    if log is None:
        return None
    from mmphase.io.stamps import wallclock_stamps

    return wallclock_stamps(log, frame_period_s)
