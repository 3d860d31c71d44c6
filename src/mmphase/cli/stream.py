"""``mmphase stream``: live velocity from a DCA1000 UDP stream, one row per frame."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading

from mmphase.cli.common import (
    add_config_argument,
    byte_size,
    check_memory,
    check_outputs,
    finite_float,
    host,
    host_port,
    load_config_from_args,
    output_path,
    plural,
    port,
    positive_int,
    probability,
    single_threaded_blas,
    udp_url,
)
from mmphase.cli.estimate import add_method_arguments, method_options
from mmphase.cli.motion_args import add_motion_arguments, motion_options
from mmphase.cli.radar import add_radar_arguments
from mmphase.cli.record import BenchSession, add_record_argument
from mmphase.velocity.names import METHODS


def _view_address(text: str) -> str:
    """``--foxglove``: ``HOST:PORT``, ``HOST`` or ``PORT`` (0 = any free port)."""
    if text.strip().isdigit():
        return str(port(text))
    return host_port(allow_zero=True)(text)


_view_address.__name__ = "address"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "stream",
        help="live velocity from a DCA1000 raw-data stream",
        description="Receive the DCA1000's raw ADC stream (UDP), assemble frames by byte "
        "count, estimate each frame with the same estimator as `mmphase estimate` and "
        "write one row per frame as soon as it is ready (CSV and JSON lines on stdout). "
        "Says `listening on H:P` on stderr when ready; Ctrl-C stops it cleanly.",
    )
    add_config_argument(parser)
    parser.add_argument(
        "--host",
        type=host,
        default="0.0.0.0",
        help="local address to listen on (default 0.0.0.0; the DCA1000 sends to 192.168.33.30)",
    )
    parser.add_argument(
        "--data-port",
        type=port,
        default=4098,
        metavar="P",
        help="UDP data port (default 4098; 0 = any free port)",
    )
    parser.add_argument(
        "--frames",
        type=positive_int,
        default=None,
        metavar="N",
        help="stop after N frames (default: the config's number of frames; until Ctrl-C "
        "when it is 0 = endless)",
    )
    parser.add_argument(
        "--out",
        type=output_path,
        default=None,
        metavar="OUT.csv",
        help="CSV of the estimates, one flushed line per frame",
    )
    parser.add_argument(
        "--method",
        choices=METHODS,
        default="phase",
        help="estimator (default phase)",
    )
    parser.add_argument(
        "--max-loss",
        type=probability,
        default=0.05,  # = mmphase.live.loop.DEFAULT_MAX_LOSS (a test checks)
        metavar="F",
        help="estimate a frame with holes zero-filled only when it misses at "
        "most this fraction of its bytes, else status 'incomplete' "
        "(default %(default)s)",
    )
    parser.add_argument(
        "--publish",
        type=udp_url,
        default=None,
        metavar="udp://H:P",
        help="also send each estimate as a JSON datagram to H:P",
    )
    parser.add_argument(
        "--no-json", action="store_true", help="do not print the JSON lines on stdout"
    )
    parser.add_argument(
        "--foxglove",
        type=_view_address,
        nargs="?",
        const="127.0.0.1:8765",
        default=None,
        metavar="HOST:PORT",
        help="also serve a live view (estimates, range-Doppler image, reflector cloud) on a "
        "Foxglove WebSocket (default 127.0.0.1:8765; port 0 = any free one; needs "
        "mmphase[ros], see docs/ros.md)",
    )
    parser.add_argument(
        "--timeout",
        type=finite_float(min=0, max=3600, min_exclusive=True),
        default=None,
        metavar="S",
        help="finish open frames after S s without packets (default 2 frame periods, >= 0.1 s)",
    )
    parser.add_argument(
        "--idle-exit",
        type=finite_float(min=0, min_exclusive=True),
        default=None,
        metavar="S",
        help="stop when no packet came for S s (after the first)",
    )
    parser.add_argument(
        "--queue",
        type=positive_int,
        default=4,
        metavar="N",
        help="frames waiting for the estimator at most; beyond, the oldest "
        "is dropped with a warning (default 4)",
    )
    parser.add_argument(
        "--rcvbuf",
        type=byte_size(min=4096),
        default=None,
        metavar="BYTES",
        help="UDP receive buffer to ask for (default 2 frames, >= 4 MiB)",
    )
    add_record_argument(parser)
    add_method_arguments(parser)  # the same options and defaults as `mmphase estimate`
    add_motion_arguments(parser, calibration=False)
    control = parser.add_argument_group("DCA1000 control (--control)")
    control.add_argument(
        "--control",
        action="store_true",
        help="configure the DCA1000 and start/stop its recording over the "
        "config port (the radar itself is started separately)",
    )
    control.add_argument(
        "--board",
        type=host_port(),
        default="192.168.33.180:4096",
        metavar="H:P",
        help="the DCA1000's config address (default 192.168.33.180:4096)",
    )
    control.add_argument(
        "--config-port",
        type=port,
        default=4096,
        metavar="P",
        help="local config port the board answers to (default 4096)",
    )
    control.add_argument(
        "--packet-delay-us",
        type=finite_float(min=0, max=524),
        default=25.0,
        metavar="US",
        help="inter-packet delay to configure (default 25 us)",
    )
    control.add_argument(
        "--control-timeout",
        type=finite_float(min=0, max=3600, min_exclusive=True),
        default=1.0,
        metavar="S",
        help="how long to wait for each answer of the board (default 1 s)",
    )
    add_radar_arguments(parser)
    parser.set_defaults(run=run)


@contextlib.contextmanager
def _signals_held():
    """Hold SIGINT and SIGTERM (delivered on exit of the block) where the OS allows it, so
    an interrupt never lands between the outputs of one row (the CSV one row ahead of the
    JSON lines)."""
    mask = getattr(signal, "pthread_sigmask", None)
    held = {signal.SIGINT, signal.SIGTERM}
    if mask is None or threading.current_thread() is not threading.main_thread():
        yield
        return
    mask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        mask(signal.SIG_UNBLOCK, held)


def run(args: argparse.Namespace) -> int:
    single_threaded_blas()
    import json

    from mmphase.errors import StreamError
    from mmphase.live.control import (
        DCA1000Client,
        FpgaConfig,
        PacketConfig,
        parse_address,
    )
    from mmphase.live.loop import (
        CsvRowWriter,
        LiveStream,
        UdpPublisher,
        estimate_live,
        frame_estimator,
        vector_columns,
        warm_up,
    )
    from mmphase.velocity import make_estimator

    check_outputs(
        args,
        [("--out", args.out), ("--record", args.record)],
        [("--config", args.config)],
        directories=["--record"],
    )
    if args.record is not None:
        from mmphase.live.recorder import check_output_dir

        check_output_dir(args.record, (args.config, args.out))
    config = load_config_from_args(args)
    check_memory((args.queue + 8) * 2 * config.frame_bytes, f"--queue {args.queue}")
    for warning in config.warnings():
        print(f"warning: {warning}", file=sys.stderr)
    publish = None
    if args.publish:
        publish = UdpPublisher(parse_address(args.publish, 0))
    view_address = None
    if args.foxglove is not None:
        from mmphase.io.foxglove import parse_view_address

        view_address = parse_view_address(args.foxglove)
    options = method_options(args)
    options.update(motion_options(args))
    estimator = make_estimator(config, args.method, options)
    # a radar configured for N frames sends N frames: stop there unless told otherwise
    max_frames = args.frames if args.frames is not None else (config.num_frames or None)
    warm_up(estimator)
    estimate = frame_estimator(estimator)

    writer = None
    # --out is opened only once the port is bound (and the board answered): a failure
    # to listen or to reach the board leaves an existing file untouched
    view = bench = None
    try:
        if view_address is not None:
            from mmphase.io.foxglove import FoxgloveView

            view = FoxgloveView(*view_address)
            estimate = view.attach(estimator, estimate)
            print(f"foxglove view on ws://{view.host}:{view.port}", file=sys.stderr, flush=True)
        bench = BenchSession.open(args, config, max_frames=max_frames)  # --record, --radar-port
        stream = LiveStream(
            config,
            args.host,
            args.data_port,
            queue_size=args.queue,
            timeout_s=args.timeout,
            rcvbuf_bytes=args.rcvbuf,
            recorder=bench.recorder,
        )
    except BaseException:
        if view is not None:
            view.close()
        if bench is not None:
            bench.close(status="failed")
        raise
    client = None
    started = False
    rows = 0
    incomplete = 0
    latencies: list[float] = []
    interrupted = False
    try:
        host, port = stream.address
        print(f"listening on {host}:{port}", file=sys.stderr, flush=True)
        stream.start()
        if args.control:
            bind_host = args.host
            client = DCA1000Client(
                parse_address(args.board, 4096),
                bind=(bind_host, args.config_port),
                timeout_s=args.control_timeout,
            )
            version = client.start(
                FpgaConfig.for_radar(config), PacketConfig(delay_us=args.packet_delay_us)
            )
            started = True
            print(f"DCA1000 FPGA {version}: recording started", file=sys.stderr, flush=True)
        if args.out is not None:
            try:
                writer = CsvRowWriter(args.out, vector_columns(args.motion))
            except OSError as exc:
                raise StreamError(f"{args.out}: cannot write: {exc.strerror or exc}") from None
        bench.started(stream)
        frames = bench.watch(stream.frames(idle_exit_s=args.idle_exit))
        try:
            for row in estimate_live(
                frames,
                estimate,
                config,
                max_frames=max_frames,
                max_loss=args.max_loss,
                wall=None if bench.recorder is None else bench.recorder.clock,  # one clock
            ):
                rows += 1
                incomplete += not row.complete
                if row.latency_ms == row.latency_ms:
                    latencies.append(row.latency_ms)
                with _signals_held():  # a row goes to every output or to none
                    if writer is not None:
                        writer.write(row)
                    if not args.no_json:
                        sys.stdout.write(row.json() + "\n")
                        sys.stdout.flush()
                    if publish is not None:
                        publish.send(row)
                    if view is not None:
                        view.publish(row)
        except KeyboardInterrupt:
            interrupted = True
    finally:
        bench.stop_radar()
        stream.stop()
        if client is not None:
            if started:
                try:
                    client.record_stop()
                except StreamError as exc:
                    print(f"warning: {exc}", file=sys.stderr)
            client.close()
        if writer is not None:
            writer.close()
        if publish is not None:
            publish.close()
        if view is not None:
            view.close()
        stream.close()
        failed = sys.exc_info()[0] is not None
        bench.close(stream, "failed" if failed else "interrupted" if interrupted else "complete")
    stats = stream.stats()
    latencies.sort()
    median = latencies[len(latencies) // 2] if latencies else float("nan")
    print(
        f"{plural(rows, 'frame')} ({incomplete} incomplete), "
        f"{plural(stats['packets'], 'packet')}, "
        f"{stats['lost_packets_estimate']} lost, {stats.get('discarded', 0)} discarded "
        f"({stats['duplicates']} duplicate, {stats['late']} late, {stats['garbage']} garbage), "
        f"{stats['dropped_by_consumer']} dropped by a slow estimator; "
        f"median latency {median:.1f} ms" + (" (interrupted)" if interrupted else ""),
        file=sys.stderr,
    )
    print("stream stats: " + json.dumps(stats), file=sys.stderr)
    return 0
