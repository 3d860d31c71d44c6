"""Speed of ``mmphase estimate`` against a plain numpy and the OpenRadar range+Doppler chain.

For each standard waveform (``paper``: 182 loops x 3 TX x 4 RX x 256 samples, 2.24 MB a
frame, the configuration of the paper and of ``mmphase demo``; ``demo``; ``2tx-128``, the
real static capture's; ``3tx-64loops``) a straight-run recording is simulated into a
temporary directory, then, in one run:

1. in process, **interleaved**: every chain (the phase method with ``--motion forward``,
   ``planar`` and ``3d`` (where the waveform has TX1), the Doppler baselines, reading +
   decoding a frame, a plain numpy chain (decode, windowed range FFT, Doppler FFT over
   loops) and, when ``openradar`` is installed (``pip install openradar scikit-learn``,
   the ``bench`` extra), OpenRadar's ``DCA1000.organize`` + ``range_processing`` +
   ``doppler_processing``) runs on the same frames in *rounds*: a fresh estimator per
   round, its first ``--warmup`` frames not timed, then ``--round-frames`` timed frames,
   the chains interleaved frame by frame in an order shuffled per frame. The first round
   is all warm-up (imports, caches, page faults) and is discarded. Per chain: CPU time
   of the process per frame (median, mean), wall latency (median, p90), frames per
   second (wall), and the CPU cost relative to the forward estimate *of the same round*:
   median of the per-round ratios of the mean CPU per frame, their min-max and a
   bootstrap 95 % interval of that median. Interleaving and per-round ratios cancel most
   of what a shared machine's load does to all chains alike;
2. as whole processes (paper config only): ``mmphase estimate`` on ``--frames`` and on
   20 frames (``--repeat`` times, the runs interleaved), the cost per frame being
   ``(t_N - t_20) / (N - 20)`` and the start-up ``t_20 - 20 x per-frame`` (best of the
   repeats), and the CPU ratio to the forward estimate of the same repeat (median,
   min-max); the same for an OpenRadar script, and ``mmphase --help``.

Prints Markdown tables (copied into ``docs/benchmarks.md``).

Run::

    python benchmarks/bench_estimate.py [--rounds 8] [--round-frames 12] [--repeat 3]
    python benchmarks/bench_estimate.py --waveform paper --in-process-only
"""

from __future__ import annotations

import os

# as `mmphase estimate` does: one BLAS thread (the per-frame products are small); set
# before numpy loads, inherited by every process the benchmark starts
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import gc  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from mmphase.errors import ConfigError  # noqa: E402
from mmphase.radar.capture import decode_frame, open_capture  # noqa: E402
from mmphase.radar.load import load_config  # noqa: E402
from mmphase.velocity import METHODS, make_estimator  # noqa: E402

WAVEFORMS = ("paper", "demo", "2tx-128", "3tx-64loops")
"""The simulator's named waveforms (:data:`mmphase.sim.waveforms.WAVEFORMS`)."""

BASELINE = "mmphase phase (forward)"
"""The chain every other one is compared with: today's default forward estimate."""

OPENRADAR = "OpenRadar organize + range + Doppler"

OPENRADAR_SCRIPT = r"""
import sys, numpy as np
from mmwave.dataloader import DCA1000
import mmwave.dsp as dsp
path, n_frames, loops, n_tx, n_rx, n = sys.argv[1], *map(int, sys.argv[2:])
frame_values = loops * n_tx * n_rx * n * 2
data = np.memmap(path, dtype=np.int16, mode="r")
for i in range(n_frames):
    raw = np.asarray(data[i * frame_values:(i + 1) * frame_values])
    adc = DCA1000.organize(raw, loops * n_tx, n_rx, n)
    rc = dsp.range_processing(adc)
    det, aoa = dsp.doppler_processing(rc, num_tx_antennas=n_tx, interleaved=True)
"""


def make_recording(
    directory: Path, frames: int, distinct: int = 10, waveform: str = "paper"
) -> tuple[Path, Path]:
    """Simulate a straight run on ``waveform``: ``distinct`` frames written ``frames`` times.

    Six static reflectors at 1.5-5.5 m, -40 to +30 degrees, the radar moving along its
    boresight at 0.1 -> 0.4 m/s, 25 dB per-sample SNR.
    """
    from mmphase.radar.capture_writer import encode_frame, write_capture
    from mmphase.radar.config_writers import to_sdk_cfg
    from mmphase.sim import SpeedProfile, Synthesizer, make_scenario, reflectors_at

    scene = reflectors_at([1.5, 2.2, 3.0, 3.8, 4.6, 5.5], azimuths_deg=[-25, 12, -8, 30, -40, 5])
    sc = make_scenario(
        waveform,
        scene,
        speed=SpeedProfile.ramp(0.1, 0.4, 4.0),
        snr_db=25,
        frames=distinct,
        name="bench",
    )
    synth = Synthesizer(sc)
    cfg = sc.config.replace(num_frames=frames)
    values = [encode_frame(synth.frame(f), cfg) for f in range(distinct)]
    adc = directory / "adc_data.bin"
    write_capture(adc, (values[i % distinct] for i in range(frames)), cfg)
    cfg_path = directory / "radar.cfg"
    cfg_path.write_text(to_sdk_cfg(cfg))
    return adc, cfg_path


def simulate_scenario(out: Path, scenario_name: str, frames: int, loops: int | None = None) -> Path:
    """Simulate ``frames`` frames of the built-in scenario ``scenario_name`` (``loops``
    per frame when given) into the directory ``out`` (``adc_data.bin``, ``radar.cfg``)."""
    from mmphase.sim import get_scenario, simulate
    from mmphase.sim.scenario import replace_config

    scenario = get_scenario(scenario_name)
    if loops is not None:
        scenario = replace_config(scenario, scenario.config.replace(loops_per_frame=loops))
    simulate(scenario, out, frames=frames, seed=1)
    return out


# ---------------------------------------------------------------- statistics (pure)
def shuffled_orders(n_chains: int, steps: int, seed: int = 0) -> list[list[int]]:
    """The order of the chains at each step (frame): a random permutation per step.

    Parameters
    ----------
    n_chains, steps : int
    seed : int

    Returns
    -------
    list of list of int
        ``steps`` permutations of ``range(n_chains)``.
    """
    rng = np.random.default_rng(seed)
    return [[int(i) for i in rng.permutation(n_chains)] for _ in range(steps)]


def per_round_ratios(cost: np.ndarray, baseline: np.ndarray) -> np.ndarray:
    """Per-round ratio of the mean cost per frame of a chain to the baseline's.

    Parameters
    ----------
    cost, baseline : ndarray, shape ``(rounds, frames)``
        Seconds per frame of the chain and of the baseline, round by round (the same
        rounds, the same frames).

    Returns
    -------
    ndarray, shape ``(rounds,)``
    """
    cost, baseline = np.asarray(cost, dtype=float), np.asarray(baseline, dtype=float)
    if cost.ndim != 2 or baseline.ndim != 2 or cost.shape[0] != baseline.shape[0]:
        raise ValueError(f"need (rounds, frames) arrays, got {cost.shape} and {baseline.shape}")
    return cost.mean(axis=1) / baseline.mean(axis=1)


def ratio_summary(
    ratios: np.ndarray, n_boot: int = 2000, seed: int = 0, level: float = 0.95
) -> dict[str, float]:
    """Median of per-round ratios, their min and max, and a bootstrap interval of the median.

    Parameters
    ----------
    ratios : ndarray, shape ``(rounds,)``
    n_boot : int
        Bootstrap resamples (rounds drawn with replacement).
    seed : int
    level : float
        Coverage of the percentile interval.

    Returns
    -------
    dict
        ``median``, ``min``, ``max``, ``lo``, ``hi`` (the interval), ``n`` (rounds).
    """
    r = np.asarray(ratios, dtype=float).reshape(-1)
    r = r[np.isfinite(r)]
    if r.size == 0:
        nan = float("nan")
        return {"median": nan, "min": nan, "max": nan, "lo": nan, "hi": nan, "n": 0}
    rng = np.random.default_rng(seed)
    boots = np.median(r[rng.integers(0, r.size, size=(n_boot, r.size))], axis=1)
    a = (1.0 - level) / 2
    lo, hi = np.quantile(boots, [a, 1.0 - a])
    return {
        "median": float(np.median(r)),
        "min": float(r.min()),
        "max": float(r.max()),
        "lo": float(lo),
        "hi": float(hi),
        "n": int(r.size),
    }


def latency_summary(seconds: np.ndarray) -> dict[str, float]:
    """Median, p90 and mean of per-frame times, and frames per second (1 / mean).

    Parameters
    ----------
    seconds : ndarray
        Per-frame times, s (any shape).

    Returns
    -------
    dict
        ``median``, ``p90``, ``mean`` (s) and ``fps``.
    """
    x = np.asarray(seconds, dtype=float).reshape(-1)
    mean = float(x.mean())
    return {
        "median": float(np.median(x)),
        "p90": float(np.percentile(x, 90)),
        "mean": mean,
        "fps": 1.0 / mean if mean > 0 else float("inf"),
    }


# ---------------------------------------------------------------- in process
Chain = Callable[[], Callable[[int], object]]
"""Makes a fresh per-frame function ``fn(frame_index)`` (an estimator keeps state)."""


def chains(cfg, cap) -> list[tuple[str, Chain]]:
    """The chains timed in process on ``cap``, the baseline first."""
    out: list[tuple[str, Chain]] = []

    def estimator(method: str, **options) -> Chain:
        def make():
            est = make_estimator(cfg, method, options)
            return lambda i: est.process_raw(cap.raw_frame(i), i)

        return make

    out.append((BASELINE, estimator("phase")))
    # the vector motion models of the phase method (docs/ego-motion.md)
    for motion in ("planar", "3d"):
        try:  # 3d needs the elevated TX (TX1)
            make_estimator(cfg, "phase", {"motion": motion})
        except ConfigError:
            continue
        out.append((f"mmphase phase --motion {motion}", estimator("phase", motion=motion)))
    for m in METHODS:
        if m != "phase":
            out.append((f"mmphase {m}", estimator(m)))
    out.append(("read + decode a frame", lambda: cap.frame))

    def decode_reused():
        buf = cap.frame_buffer()
        return lambda i: cap.frame(i, out=buf)

    out.append(("read + decode into a reused cube", decode_reused))
    win = np.hanning(cfg.num_samples).astype(np.float32)

    def numpy_chain(i):
        cube = decode_frame(cap.raw_frame(i), cfg)
        rng = np.fft.fft((cube - cube.mean(-1, keepdims=True)) * win, axis=-1)
        return np.fft.fft(rng, axis=0)

    out.append(("numpy decode + range FFT + Doppler FFT", lambda: numpy_chain))
    try:
        import mmwave.dsp as odsp
        from mmwave.dataloader import DCA1000
    except ImportError:
        print("note: openradar not installed (pip install openradar scikit-learn)", file=sys.stderr)
    else:
        loops, n_tx, n_rx, ns = cfg.cube_shape

        def openradar_chain(i):
            raw = np.asarray(cap.raw_frame(i))
            a = DCA1000.organize(raw, loops * n_tx, n_rx, ns)
            rc = odsp.range_processing(a)
            return odsp.doppler_processing(rc, num_tx_antennas=n_tx, interleaved=True)

        out.append((OPENRADAR, lambda: openradar_chain))
    return out


def interleaved(
    named: list[tuple[str, Chain]], rounds: int, warmup: int, frames: int, seed: int = 0
) -> dict[str, np.ndarray]:
    """Time every chain on the same frames, interleaved frame by frame; round 0 discarded.

    Each round makes a fresh per-frame function of every chain (an estimator starts with
    no tracks), runs frames ``0 .. warmup-1`` of each untimed, then times frames
    ``warmup .. warmup+frames-1``: for each frame, every chain in an order shuffled per
    frame (:func:`shuffled_orders`), so that a change of the machine's load hits all chains
    alike. The garbage collector runs between rounds, not inside them.

    Returns
    -------
    dict
        Chain name -> ``(2, rounds, frames)``: process CPU and wall seconds per frame.
    """
    seeds = np.random.default_rng(seed)
    out = {name: np.empty((2, rounds, frames)) for name, _ in named}
    for r in range(rounds + 1):
        fns = [make() for _, make in named]
        for i in range(warmup):
            for fn in fns:
                fn(i)
        orders = shuffled_orders(len(named), frames, int(seeds.integers(2**31)))
        gc.collect()
        gc.disable()
        try:
            for j, order in enumerate(orders):
                i = warmup + j
                for c in order:
                    t0, w0 = time.process_time(), time.perf_counter()
                    fns[c](i)
                    t1, w1 = time.process_time(), time.perf_counter()
                    if r > 0:
                        out[named[c][0]][:, r - 1, j] = (t1 - t0, w1 - w0)
        finally:
            gc.enable()
    return out


def in_process(cfg_path: Path, adc: Path, rounds: int, warmup: int, frames: int, seed: int):
    """Timings of :func:`interleaved` on one recording."""
    cfg = load_config(cfg_path)
    with open_capture(adc, cfg) as cap:
        if warmup + frames > len(cap):
            raise ValueError(f"need {warmup + frames} frames, the recording has {len(cap)}")
        return interleaved(chains(cfg, cap), rounds, warmup, frames, seed)


def _ms(x: float) -> str:
    return f"{x * 1e3:.2f}"


def _ratio_cell(s: dict[str, float]) -> str:
    return f"{s['median']:.2f}x ({s['min']:.2f}-{s['max']:.2f}; {s['lo']:.2f}-{s['hi']:.2f})"


def print_in_process(waveform: str, cfg, timings: dict[str, np.ndarray]) -> dict[str, dict]:
    """The per-waveform Markdown table; returns the CPU ratio summaries to the baseline."""
    loops, n_tx, n_rx, ns = cfg.cube_shape
    rounds, frames = timings[BASELINE].shape[1:]
    print(
        f"### {waveform}: {loops} loops x {n_tx} TX x {n_rx} RX x {ns} samples "
        f"({cfg.frame_bytes / 1e6:.2f} MB a frame); {rounds} rounds x {frames} frames\n"
    )
    print(
        "| chain (in process) | CPU median (ms) | CPU mean (ms) | wall median (ms) "
        "| wall p90 (ms) | frames/s (wall) | CPU vs forward: median (min-max; 95 % CI) "
        "| vs OpenRadar (CPU) |"
    )
    print("| --- | ---: | ---: | ---: | ---: | ---: | --- | ---: |")
    base = timings[BASELINE][0]
    ref = timings.get(OPENRADAR)
    summaries = {}
    for name, t in timings.items():
        cpu, wall = latency_summary(t[0]), latency_summary(t[1])
        s = ratio_summary(per_round_ratios(t[0], base))
        summaries[name] = s
        vs_or = "n/a"
        if ref is not None:
            vs_or = f"{np.median(per_round_ratios(ref[0], t[0])):.1f}x"
        print(
            f"| {name} | {_ms(cpu['median'])} | {_ms(cpu['mean'])} | {_ms(wall['median'])} "
            f"| {_ms(wall['p90'])} | {wall['fps']:.0f} | {_ratio_cell(s)} | {vs_or} |"
        )
    print()
    return summaries


# ---------------------------------------------------------------- whole process
def _run(cmd: list[str]) -> tuple[float, float]:
    """Wall time and CPU time (user + system of the child) of one run, s.

    CPU time is what a frame costs; it is barely affected by other jobs on the machine,
    whereas wall time is.
    """
    import resource

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def whole_process(adc: Path, cfg_path: Path, frames: int, repeat: int, out_dir: Path):
    """Rows ``(name, per-frame wall s, start-up wall s, per-frame CPU s, start-up CPU s)``
    of whole processes on ``frames`` vs 20 frames (best of ``repeat``, runs interleaved)."""
    exe = [sys.executable, "-m", "mmphase"]
    small = 20
    cmds: list[tuple[str, Callable[[int], list[str]] | None]] = []

    def estimate_cmd(tag: str, *options: str):
        def cmd(n):
            return [
                *exe,
                "estimate",
                str(adc),
                "--config",
                str(cfg_path),
                *options,
                "--frames",
                str(n),
                "-q",
                "--out",
                str(out_dir / f"{tag}.csv"),
            ]

        return cmd

    for m in METHODS:
        cmds.append((f"mmphase estimate --method {m}", estimate_cmd(m, "--method", m)))
    for motion in ("planar", "3d"):
        cmds.append(
            (f"mmphase estimate --motion {motion}", estimate_cmd(motion, "--motion", motion))
        )
    try:
        import mmwave  # noqa: F401
    except ImportError:
        pass
    else:
        cfg = load_config(cfg_path)
        script = out_dir / "openradar_chain.py"
        script.write_text(OPENRADAR_SCRIPT)

        def ocmd(n):
            return [sys.executable, str(script), str(adc), str(n), *map(str, cfg.cube_shape)]

        cmds.append(("OpenRadar script (organize + range + Doppler)", ocmd))
    cmds.append(("mmphase --help (start-up only)", None))
    # per repeat: wall N, cpu N, wall 20, cpu 20 of each command
    runs = {name: np.full((repeat, 4), np.nan) for name, _ in cmds}
    for r in range(repeat):
        for name, cmd in cmds:
            if cmd is None:
                runs[name][r, 2:] = _run([*exe, "--help"])
                continue
            runs[name][r, :2] = _run(cmd(frames))
            runs[name][r, 2:] = _run(cmd(small))
    rows = []
    base = runs[cmds[0][0]]  # mmphase estimate --method phase (forward)

    def per_frame_cpu(x: np.ndarray) -> np.ndarray:
        return (x[:, 1] - x[:, 3]) / (frames - small)

    for name, cmd in cmds:
        x = runs[name]
        w_big, c_big, w_small, c_small = x.min(axis=0)  # best of the repeats
        if cmd is None:
            rows.append((name, float("nan"), w_small, float("nan"), c_small, None))
            continue
        w_per = (w_big - w_small) / (frames - small)
        c_per = (c_big - c_small) / (frames - small)
        # the same repeat's forward run as the reference: the load of that moment
        ratio = ratio_summary(per_frame_cpu(x) / per_frame_cpu(base))
        rows.append((name, w_per, w_small - small * w_per, c_per, c_small - small * c_per, ratio))
    return rows


def print_whole_process(rows, frames: int) -> None:
    print(
        f"| whole process ({frames} vs 20 frames) | per frame, CPU (ms) | "
        "per frame, wall (ms) | start-up, CPU (s) | start-up, wall (s) "
        "| CPU vs forward, per repeat: median (min-max) | vs OpenRadar (CPU) |"
    )
    print("| --- | ---: | ---: | ---: | ---: | --- | ---: |")
    oref = next((r[3] for r in rows if r[0].startswith("OpenRadar")), None)
    for name, w_per, w_start, c_per, c_start, ratio in rows:
        cpu = _ms(c_per) if np.isfinite(c_per) else ""
        wall = _ms(w_per) if np.isfinite(w_per) else ""
        vs_or = f"{oref / c_per:.1f}x" if oref is not None and np.isfinite(c_per) else ""
        vs_fwd = (
            ""
            if ratio is None
            else f"{ratio['median']:.2f}x ({ratio['min']:.2f}-{ratio['max']:.2f})"
        )
        print(f"| {name} | {cpu} | {wall} | {c_start:.3f} | {w_start:.3f} | {vs_fwd} | {vs_or} |")
    print()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--waveform",
        action="append",
        choices=WAVEFORMS,
        help=f"waveform to time (repeatable; default all: {', '.join(WAVEFORMS)})",
    )
    p.add_argument("--rounds", type=int, default=8, help="timed rounds (plus one warm-up)")
    p.add_argument("--round-frames", type=int, default=12, help="timed frames per round")
    p.add_argument("--warmup", type=int, default=2, help="untimed frames per round")
    p.add_argument("--seed", type=int, default=0, help="of the round orders")
    p.add_argument("--frames", type=int, default=120, help="frames of the whole-process recording")
    p.add_argument("--repeat", type=int, default=3, help="whole-process runs (best of)")
    p.add_argument("--dir", type=Path, default=None, help="keep the recordings here")
    p.add_argument("--in-process-only", action="store_true", help="skip the whole-process timings")
    args = p.parse_args(argv)
    for opt in ("rounds", "round_frames", "repeat"):
        if getattr(args, opt) < 1:
            p.error(f"--{opt.replace('_', '-')} must be >= 1")
    if args.warmup < 0:
        p.error("--warmup must be >= 0")
    if args.frames <= 20:
        p.error("--frames must be > 20")
    waveforms = args.waveform or list(WAVEFORMS)
    tmp = None
    if args.dir is None:
        tmp = tempfile.TemporaryDirectory()
        root = Path(tmp.name)
    else:
        root = args.dir
    t_start = time.perf_counter()
    load = os.getloadavg()
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"Python {platform.python_version()}, numpy {np.__version__}; "
        f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}"
    )
    print(
        "CPU = process time per frame; ratios: per round, the chain's mean CPU per frame "
        f"over the forward estimate's, median over {args.rounds} rounds "
        "(min-max; bootstrap 95 % interval of the median)\n"
    )
    distinct = max(10, args.warmup + args.round_frames)
    vector_ratios = []
    paper = None
    for waveform in waveforms:
        d = root / waveform
        d.mkdir(parents=True, exist_ok=True)
        adc, cfg_path = make_recording(d, max(args.frames, distinct), distinct, waveform)
        if waveform == "paper":
            paper = (adc, cfg_path, d)
        timings = in_process(cfg_path, adc, args.rounds, args.warmup, args.round_frames, args.seed)
        summaries = print_in_process(waveform, load_config(cfg_path), timings)
        for name, s in summaries.items():
            if "--motion" in name:
                vector_ratios.append((waveform, name.split()[-1], s))
    print(
        "| waveform | motion | CPU vs forward: median | min-max over rounds | 95 % CI | <= 1.5x |"
    )
    print("| --- | --- | ---: | --- | --- | --- |")
    for waveform, motion, s in vector_ratios:
        verdict = "every round" if s["max"] <= 1.5 else "median" if s["median"] <= 1.5 else "no"
        print(
            f"| {waveform} | {motion} | {s['median']:.2f}x | {s['min']:.2f}-{s['max']:.2f} "
            f"| {s['lo']:.2f}-{s['hi']:.2f} | {verdict} |"
        )
    print()
    if not args.in_process_only and paper is not None:
        adc, cfg_path, d = paper
        print_whole_process(whole_process(adc, cfg_path, args.frames, args.repeat, d), args.frames)
    load = os.getloadavg()
    print(
        f"took {time.perf_counter() - t_start:.0f} s; "
        f"load average at the end {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}"
    )
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
