"""``mmphase batch CAMPAIGN --out OUT``: every run of a campaign on Dask, and the report."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mmphase.cli.common import (
    check_host,
    check_outputs,
    int_range,
    non_negative_int,
    output_path,
    positive_int,
    require,
    speed_bands,
)
from mmphase.cli.motion_args import add_motion_arguments, motion_options

DESCRIPTION = """\
Estimate every run of a campaign with every method, take its truth and IMU baseline,
evaluate it, and pool the results: OUT/<run>/ holds what `mmphase estimate` + `imu` +
`evaluate` would write by hand (estimates/<method>.csv, metrics.json, per_frame.csv,
figures, report.md, run.json); OUT/campaign.json and OUT/campaign.md the campaign.

CAMPAIGN is a directory with one sub-directory per run (capture adc_data.bin or
*_Raw_0.bin, a config *.cfg / *.mmwave.json / *.setup.json, optional vicon.csv / *.tum /
time_s,x,y,z CSV truth, optional imu.csv), or a CSV / TOML manifest naming each run's
files and options. Every run is checked before any work; runs that fail are recorded
and the others finish. Runs whose outputs are complete and whose inputs did not change
are skipped (--force redoes them).

--motion planar|3d (with --platform diff-drive --mount FWD,LEFT[,YAW] for wheeled robots,
--calibration for the board) estimates every run's phase method as `mmphase estimate` does
with them; a manifest run's own motion/platform/mount/calibration win. Runs with a
velocity vector are also scored per axis (vx, vy, yaw rate) against a per-frame planar
truth or the radar's TUM poses (then with the odometry's end-point error), pooled in
campaign.json (pooled_axes) and campaign.md.

Runs are Dask tasks: a local cluster of --workers processes (one BLAS thread each), or
the cluster at --scheduler. Exit status: 0 every run ok, 1 some run failed, 2 a usage
error."""

EPILOG = """\
examples:
  mmphase simulate-campaign camp/ --runs-per-band 2 --frames 20
  mmphase batch camp/ --out results/ --workers 2
  mmphase batch camp/ --out results/ --methods phase,doppler --force
  mmphase batch camp/ --out results/ --methods phase,doppler,doppler-interp,imu,learned
  mmphase batch manifest.toml --out results/ --scheduler tcp://127.0.0.1:8786
  mmphase batch camp/ --out results/ --check
  mmphase batch camp/ --out results/ --plugin mine=mypkg.estimators:factory --methods phase,mine
  mmphase simulate-campaign turns/ --motion planar --runs-per-scenario 2 --frames 12
  mmphase batch turns/ --out turns-out/ --motion planar --methods phase --workers 2
  mmphase batch fleet/ --out fleet-out/ --motion planar --platform diff-drive --mount 0.3,0
"""


MAX_WORKERS = 256
"""The most local worker processes ``--workers`` starts."""


def _address(text: str) -> str:
    """``tcp://host:port`` (or ``host:port``, scheme tcp/tls/ws/wss) with a valid port."""
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "tcp", text
    if scheme not in ("tcp", "tls", "ws", "wss"):
        raise argparse.ArgumentTypeError(f"unknown scheme {scheme!r} in {text!r}")
    host, colon, p = rest.strip().rpartition(":")
    if not colon or not host:
        raise argparse.ArgumentTypeError(f"must be [tcp://]HOST:PORT, got {text!r}")
    if not p.isdigit() or not 1 <= int(p) <= 65535:
        raise argparse.ArgumentTypeError(f"port must be 1..65535, got {text!r}")
    if host.replace(".", "").isdigit():  # a dotted address must be IPv4; a name is
        check_host(host, text)  # resolved by Dask when it connects (it may be a cluster's)
    return f"{scheme}://{host}:{int(p)}"


FLAGS = {
    "out_dir": "--out",
    "scheduler": "--scheduler",
    "plugins": "--plugin",
    "workers": "--workers",
    "confine=False": "--no-confine",
}
"""Library parameters worded as this command's flags in its error messages."""


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "batch",
        help="every run of a campaign as Dask tasks: per-run results, campaign.json, report",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "campaign", type=Path, metavar="CAMPAIGN", help="campaign directory or manifest"
    )
    parser.add_argument(
        "--out", type=output_path, required=True, metavar="OUT", help="output directory"
    )
    parser.add_argument(
        "--methods",
        default="phase,doppler,doppler-interp,imu",
        metavar="M,M,...",
        help="methods, comma-separated: phase, doppler, doppler-interp (frame by frame), "
        "imu (the IMU baseline, runs with imu.csv), learned (the shipped learned baseline "
        "with the run's imu.csv; pip install 'mmphase[learned]'), or the NAME of a --plugin "
        "(default: phase,doppler,doppler-interp,imu; the first radar method is the "
        "alignment reference)",
    )
    parser.add_argument(
        "--plugin",
        action="append",
        default=[],
        metavar="NAME=MODULE:ATTR",
        help="a plug-in frame method NAME (repeatable): MODULE:ATTR(config, **options) makes "
        "its estimator (imported on every worker; --check only checks the syntax). --methods "
        "and a manifest's methods may then name NAME; a manifest never names a module",
    )
    parser.add_argument(
        "--no-confine",
        dest="confine",
        action="store_false",
        help="let a manifest's runs read files outside the campaign's directory (default: "
        "every input must resolve inside it, symbolic links and .. followed)",
    )
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=int_range(1, MAX_WORKERS),
        default=None,
        metavar="N",
        help="local worker processes, one thread each (default and at most: the CPUs this "
        "process may use; more are capped with a warning)",
    )
    where.add_argument(
        "--scheduler",
        type=_address,
        default=None,
        metavar="ADDRESS",
        help="an existing Dask scheduler, e.g. tcp://host:8786 (started with `dask "
        "scheduler` and `dask worker`; the workers must see CAMPAIGN and OUT at the same "
        "paths); it must answer within 5 s",
    )
    parser.add_argument("--force", action="store_true", help="redo runs whose outputs are complete")
    parser.add_argument(
        "--chunk-frames",
        type=positive_int,
        default=None,
        metavar="N",
        help="split runs longer than N frames into tasks of N frames (default 1000)",
    )
    parser.add_argument(
        "--overlap",
        type=non_negative_int,
        default=None,
        metavar="N",
        help="frames a split task estimates before its own to warm up the tracks (default 8)",
    )
    parser.add_argument(
        "--bands",
        type=speed_bands,
        default=(0.1, 0.3),
        metavar="LO,HI",
        help="speed-band edges, m/s (default 0.1,0.3)",
    )
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument(
        "--check", action="store_true", help="check every run, print the report, do no work"
    )
    add_motion_arguments(parser)
    parser.add_argument(
        "--quiet", "-q", action="store_true", help="no progress bar; only problems and the summary"
    )
    parser.set_defaults(run=run)


def print_checks(checked, file=None, quiet: bool = False) -> None:
    """One line per run (``ok`` with its frames and methods, or the problems), then warnings."""
    from mmphase.files.text import printable
    from mmphase.pipeline.runs import method_name

    file = sys.stderr if file is None else file
    for c in checked:
        if c.ok and not quiet:
            print(
                f"run {c.spec.name}: ok, {c.n_frames} frames, methods "
                f"{','.join(method_name(m) for m in c.methods)}",
                file=file,
            )
        for p in c.problems:  # they may quote a file's text: control characters escaped
            print(f"run {c.spec.name}: FAILED check: {printable(p)}", file=file)
        if not quiet:
            for w in c.warnings:
                print(f"run {c.spec.name}: warning: {printable(w)}", file=file)


def print_axes(pooled_axes: dict, file=None) -> None:
    """The pooled per-axis table of the vector methods (nothing without one)."""
    if not pooled_axes:
        return
    file = sys.stdout if file is None else file

    def mm(x):
        return f"{x * 1e3:8.2f}" if x is not None else f"{'-':>8}"

    def pct(x):
        return f"{100 * x:5.0f}%" if x is not None else f"{'-':>6}"

    print(
        f"{'per axis':<16} {'runs':>4} {'frames':>7} {'vx MAE':>8} {'vy MAE':>8} "
        f"{'yaw MAE':>8} {'vx 1sig':>7} {'vy 1sig':>7} {'vx 2sig':>7} {'vy 2sig':>7}"
        "   (mm/s, mrad/s)",
        file=file,
    )
    for m, p in pooled_axes.items():
        a, c = p["axes"], p["calibration"]
        print(
            f"{m:<16} {p['n_runs']:>4} {a['vx']['n_frames']:>7} {mm(a['vx']['mae_mps'])} "
            f"{mm(a['vy']['mae_mps'])} {mm(a['yaw_rate']['mae_rps'])} "
            f" {pct(c['vx']['within_1_sigma'])}  {pct(c['vy']['within_1_sigma'])} "
            f" {pct(c['vx']['within_2_sigma'])}  {pct(c['vy']['within_2_sigma'])}",
            file=file,
        )


def worker_count(given: int | None, scheduler: str | None) -> int:
    """``--workers`` (default: the CPUs this process may use), capped at those CPUs with a
    one-line warning: more worker processes than CPUs only compete for them (and start
    slower than Dask waits for them)."""
    from mmphase.pipeline.campaign import usable_cpus

    cpus = usable_cpus()
    if given is None or scheduler is not None:
        return given or cpus
    if given > cpus:
        print(
            f"warning: --workers {given}: more than the {cpus} CPUs this process may use; "
            f"starting {cpus}",
            file=sys.stderr,
        )
        return cpus
    return given


def parse_plugins(given: list[str]) -> dict[str, str]:
    """``--plugin NAME=MODULE:ATTR`` (repeatable) -> name -> ``MODULE:ATTR`` (nothing
    imported)."""
    from mmphase.pipeline.runs import parse_plugin

    plugins: dict[str, str] = {}
    for text in given:
        name, target = parse_plugin(text)
        require(name not in plugins, f"--plugin {name}: given twice")
        plugins[name] = target
    return plugins


def run(args: argparse.Namespace) -> int:
    from mmphase.cli.common import single_threaded_blas
    from mmphase.files.text import printable

    single_threaded_blas()
    from mmphase.pipeline import campaign as cp

    check_outputs(
        args, [("--out", args.out)], [("--calibration", args.calibration)], directories=["--out"]
    )
    plugins = parse_plugins(args.plugin)
    methods = cp.parse_methods(args.methods, plugins=plugins)
    motion = motion_options(args)  # the combinations, as `estimate` checks them
    if motion or args.calibration is not None:
        require(
            "phase" in methods,
            "--motion/--platform/--mount/--calibration set the phase method: add phase to "
            "--methods",
        )
    require(
        args.calibration is None or args.calibration.is_file(),
        f"--calibration {args.calibration}: not found (or not a file)",
    )
    if args.calibration is not None:  # its format now; its channels against each run's config
        from mmphase.io.calibration import calibration_channels, load_angle_sigma

        calibration_channels(args.calibration)
        load_angle_sigma(args.calibration)
        load_angle_sigma(args.calibration, "elevation_sigma_deg")
    if "learned" in methods:
        from mmphase.learned import require_extra

        require_extra()  # says how to install it before any work
    chunk = args.chunk_frames or cp.DEFAULT_CHUNK_FRAMES
    overlap = cp.DEFAULT_OVERLAP_FRAMES if args.overlap is None else args.overlap
    specs = cp.discover_campaign(args.campaign, plugins, confine=args.confine)
    if motion or args.calibration is not None:
        calibration = args.calibration.resolve() if args.calibration is not None else None
        if not args.quiet:
            for line in cp.motion_overrides(specs, motion):
                print(f"note: {line}", file=sys.stderr)
        specs = cp.with_motion_defaults(specs, motion, calibration)
    cp.check_output(args.out, specs, args.campaign)
    if not args.check:
        cp.require_dask()  # says how to install it before the runs are read
    checked = cp.check_runs(specs, methods, plugins, import_plugins=not args.check)
    print_checks(checked, quiet=args.quiet)
    n_bad = sum(not c.ok for c in checked)
    if args.check:
        print(f"checked {len(checked)} runs: {n_bad} with problems", file=sys.stderr)
        return 1 if n_bad else 0
    if n_bad == len(checked):
        print(f"batch: none of the {len(checked)} runs can start", file=sys.stderr)
    options = cp.CampaignOptions(
        workers=worker_count(args.workers, args.scheduler),
        scheduler=args.scheduler,
        force=args.force,
        chunk_frames=chunk,
        overlap_frames=overlap,
        band_edges_mps=args.bands,
        figures=not args.no_figures,
        progress=not args.quiet,
        command="mmphase batch " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else "",
    )
    result = cp.run_campaign(
        checked, args.out, options, log=lambda line: print(printable(line), file=sys.stderr)
    )
    for r in result.runs:
        if r["status"] != "ok":
            print(f"run {r['name']}: failed: {printable(str(r['error']))}", file=sys.stderr)
    print(f"{'method':<16} {'runs':>4} {'frames':>7} {'MAE':>8} {'RMSE':>8} {'median':>8}   (mm/s)")
    for m, p in result.pooled.items():

        def mm(x):
            return f"{x * 1e3:8.2f}" if x is not None else f"{'-':>8}"

        print(
            f"{m:<16} {p['n_runs']:>4} {p['n_frames']:>7} {mm(p['mae_mps'])} "
            f"{mm(p['rmse_mps'])} {mm(p['median_abs_error_mps'])}"
        )
    print_axes(result.pooled_axes)
    skipped = sum(bool(r.get("skipped")) for r in result.runs)
    print(
        f"batch: {len(result.runs)} runs ({skipped} resumed), {result.n_failed} failed, "
        f"{result.wall_s:.1f} s; wrote {result.paths['json']} and {result.paths['report']}",
        file=sys.stderr,
    )
    return 1 if result.n_failed else 0
