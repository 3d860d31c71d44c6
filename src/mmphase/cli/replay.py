"""``mmphase replay``: a DCA1000 emulator that sends a recording as the board would."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mmphase.cli.common import (
    PACKET_HEADERS,
    add_board_argument,
    add_config_argument,
    finite_float,
    host,
    host_port,
    load_config_from_args,
    port,
    positive_int,
    seed_int,
)
from mmphase.cli.common import probability as _probability


def _seqs(text: str) -> frozenset[int]:
    try:
        seqs = frozenset(int(x) for x in text.replace(" ", "").split(",") if x)
    except ValueError:
        seqs = frozenset({-1})
    if any(not 0 <= s < 1 << 32 for s in seqs):
        raise argparse.ArgumentTypeError(
            f"must be comma-separated sequence numbers 0..4294967295, got {text!r}"
        )
    return seqs


_seqs.__name__ = "sequence numbers"


def _rate(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value >= 0:  # NaN too; inf is allowed (as fast as possible)
        raise argparse.ArgumentTypeError(f"must be a number >= 0 (or inf), got {text!r}")
    return value


_rate.__name__ = "rate"


FLAGS = {"dest": "--dest"}
"""Parameter names of library errors, as this command's flags."""


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "replay",
        help="DCA1000 emulator: send a recording as the board would",
        description="Send a raw recording over UDP as a DCA1000 does (sequence numbers from "
        "1, u48 byte counts, 1456-byte payloads across frame boundaries) at the frame rate "
        "of its config, optionally with loss, reordering, duplicates and garbage; with "
        "--control-port, answer the DCA1000 configuration protocol and send between "
        "RECORD_START and RECORD_STOP. Prints a JSON summary on stdout at the end.",
    )
    parser.add_argument(
        "recording",
        type=Path,
        metavar="RECORDING",
        help="adc_data.bin (or a *_Raw_0.bin series, or a recording directory)",
    )
    add_board_argument(parser)
    add_config_argument(parser)
    parser.add_argument(
        "--dest",
        type=host_port(),
        default="127.0.0.1:4098",
        metavar="H:P",
        help="where to send the data (default 127.0.0.1:4098)",
    )
    parser.add_argument(
        "--rate",
        type=_rate,
        default=1.0,
        metavar="X",
        help="speed factor of the frame clock; 0 or inf = as fast as possible "
        "(default 1 = real time)",
    )
    parser.add_argument(
        "--mbps",
        type=finite_float(min=0, min_exclusive=True),
        default=None,
        metavar="M",
        help="cap the data rate at M Mb/s",
    )
    parser.add_argument(
        "--frames",
        type=positive_int,
        default=None,
        metavar="N",
        help="send N frames (default: all whole frames of the recording)",
    )
    parser.add_argument(
        "--packet-headers",
        choices=("auto", "yes", "no"),
        default="no",
        help="mmWave Studio record headers in the recording (default: no)",
    )
    parser.add_argument(
        "--loop", action="store_true", help="repeat the recording to make up --frames"
    )
    _add_impairment_arguments(parser)
    _add_control_arguments(parser)
    parser.set_defaults(run=run)


def _add_impairment_arguments(parser: argparse.ArgumentParser) -> None:
    """``--loss``, ``--reorder``, ``--duplicate``, ``--garbage``, ``--drop``, ``--seed``."""
    imp = parser.add_argument_group("impairments")
    imp.add_argument(
        "--loss",
        type=_probability,
        default=0.0,
        metavar="P",
        help="drop each packet with probability P",
    )
    imp.add_argument(
        "--reorder",
        type=_probability,
        default=0.0,
        metavar="P",
        help="delay each packet by 1-3 packets with probability P",
    )
    imp.add_argument(
        "--duplicate",
        type=_probability,
        default=0.0,
        metavar="P",
        help="send each packet twice with probability P",
    )
    imp.add_argument(
        "--garbage",
        type=_probability,
        default=0.0,
        metavar="P",
        help="after each packet, send a garbage datagram with probability P",
    )
    imp.add_argument(
        "--drop",
        type=_seqs,
        default=frozenset(),
        metavar="SEQ,...",
        help="never send these sequence numbers",
    )
    imp.add_argument("--seed", type=seed_int, default=0, help="seed of the impairments (default 0)")


def _add_control_arguments(parser: argparse.ArgumentParser) -> None:
    """``--control-port``, ``--ignore-packet-delay``, ``--control-host``."""
    ctl = parser.add_argument_group("control protocol")
    ctl.add_argument(
        "--control-port",
        type=port,
        default=None,
        metavar="P",
        help="answer the DCA1000 config protocol on UDP port P (4096 like the "
        "board; 0 = any free port) and send only after RECORD_START",
    )
    ctl.add_argument(
        "--ignore-packet-delay",
        action="store_true",
        help="do not cap the data rate at what the configured packet delay allows "
        "(1456 x 8 bits per 12.3 us + delay: 312 Mb/s at 25 us)",
    )
    ctl.add_argument(
        "--control-host",
        type=host,
        default="127.0.0.1",
        metavar="H",
        help="address of the control port (default 127.0.0.1)",
    )


def run(args: argparse.Namespace) -> int:
    import json

    import numpy as np

    from mmphase.errors import StreamError
    from mmphase.live.control import parse_address
    from mmphase.live.emulator import DCA1000Emulator, Impairments, StreamSender, check_destination
    from mmphase.radar.capture import open_capture

    config = load_config_from_args(args)
    dest = parse_address(args.dest, 4098)
    check_destination(dest)  # before anything is read
    recording = args.recording
    if recording.is_dir():
        recording = recording / "adc_data.bin"
    headers = PACKET_HEADERS[args.packet_headers]
    capture = open_capture(recording, config, packet_headers=headers)
    for warning in capture.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    available = len(capture)
    if available == 0:
        raise StreamError(f"{recording}: no whole frame to send ({config.frame_bytes} B each)")
    n_frames = available if args.frames is None else args.frames
    if n_frames < 1:
        raise StreamError(f"--frames must be >= 1, got {n_frames}")
    if n_frames > available and not args.loop:
        raise StreamError(
            f"{recording} has {available} whole frames, {n_frames} asked for (add --loop)"
        )

    def frame(i: int) -> np.ndarray:
        return np.ascontiguousarray(capture.raw_frame(i % available), dtype="<i2")

    impairments = Impairments(
        loss=args.loss,
        reorder=args.reorder,
        duplicate=args.duplicate,
        garbage=args.garbage,
        drop=args.drop,
        seed=args.seed,
    )

    def make_sender() -> StreamSender:
        return StreamSender.for_config(
            frame,
            n_frames,
            config,
            dest,
            rate=args.rate,
            mbps=args.mbps,
            impairments=impairments,
        )

    try:
        if args.control_port is None:
            what = f"{n_frames} frame{'' if n_frames == 1 else 's'}"
            print(f"sending {what} to {dest[0]}:{dest[1]}", file=sys.stderr, flush=True)
            sender = make_sender()
            try:
                stats = sender.run()
            except KeyboardInterrupt:
                stats = sender.stats
            recordings = [stats]
        else:
            try:
                emulator = DCA1000Emulator(
                    make_sender,
                    control=(args.control_host, args.control_port),
                    honor_packet_delay=not args.ignore_packet_delay,
                )
            except OSError as exc:
                raise StreamError(
                    f"cannot listen on {args.control_host}:{args.control_port}: "
                    f"{exc.strerror or exc}"
                ) from exc
            with emulator:
                host, port = emulator.address
                print(f"control on {host}:{port}", file=sys.stderr, flush=True)
                emulator.start()
                try:
                    while not emulator.stopped.wait(0.1):
                        pass
                except KeyboardInterrupt:
                    pass
            if emulator.error is not None:
                raise emulator.error
            recordings = emulator.recordings
    finally:
        capture.close()
    for stats in recordings:
        summary = stats.as_dict()
        summary["dropped_seqs"] = [s for s, _, _ in stats.dropped]
        summary["dropped_frames"] = sorted(stats.dropped_frames(config.frame_bytes))
        sys.stdout.write(json.dumps(summary) + "\n")
    sys.stdout.flush()
    return 0
