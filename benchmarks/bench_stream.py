"""Live-stream benchmark: latency, the paper's data rate, and a stress test on loopback.

Runs `mmphase replay` (a separate process, like the DCA1000) into an in-process
:class:`mmphase.live.loop.LiveStream` with the real estimator, over 127.0.0.1:

1. latency: 0.39 MB frames (the `default` scene with 64 loops) at their real rate
   (10 FPS), 2 packets dropped in 3 frames and 1 % reordered: rows, incomplete frames,
   median / p95 latency (last packet of a frame -> its estimate);
2. the paper's configuration (`paper` scene: 2.24 MB frames at 5 FPS, 0.78 Gb/s during
   the chirps) at its real rate, no impairments: packets lost, latency;
3. stress: the sender at increasing data rates (`--mbps`, no frame pacing), receiver
   alone (frames consumed by a no-op) and receiver + estimator: achieved input rate,
   packets lost, frames dropped by the (slower) estimator. The figure reported is the
   highest achieved input rate with no packet lost.

Usage::

    python benchmarks/bench_stream.py            # everything (about 1 min)
    python benchmarks/bench_stream.py --quick    # fewer frames and rates
    python benchmarks/bench_stream.py --json out.json

Note: sender, receiver and estimator share this machine's cores; on a 2-core machine
the sender's own CPU use bounds the stress figure (it is then a lower bound).
"""

from __future__ import annotations

import os

# one BLAS thread, as `mmphase stream` runs (``single_threaded_blas``): idle OpenBLAS
# threads spin between the per-frame products and were counted as the live path's CPU
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from mmphase.live.loop import LiveStream, estimate_live, frame_estimator, warm_up  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_estimate as be  # noqa: E402
from mmphase.radar.load import load_config  # noqa: E402
from mmphase.velocity import kernels, make_estimator  # noqa: E402


def _replay(rec: Path, port: int, *extra: str) -> subprocess.Popen:
    args = [
        sys.executable,
        "-m",
        "mmphase",
        "replay",
        str(rec),
        "--config",
        str(rec / "radar.cfg"),
        "--dest",
        f"127.0.0.1:{port}",
        *extra,
    ]
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)


def run_once(
    rec: Path,
    *,
    frames: int,
    replay_args: list[str],
    estimator: bool = True,
    idle_exit_s: float = 0.6,
    motion: str = "forward",
    foxglove: bool = False,
) -> dict:
    """One replay into one live stream; returns the figures. ``motion`` and ``foxglove``
    (a live view on a free loopback port, fed every row and detection map, as
    ``mmphase stream --foxglove`` does) set up the estimator as the CLI would."""
    config = load_config(rec / "radar.cfg").replace(num_frames=0)
    view = None
    # the estimator (and any compiled kernels it loads) is ready before the first
    # packet, as in `mmphase stream`
    if estimator:
        kernels.expect_frames(None)  # open-ended, as `mmphase stream` announces it
        est = make_estimator(config, "phase", {"motion": motion})
        warm_up(est)  # as `mmphase stream` does
        inner = frame_estimator(est)
        if foxglove:
            from mmphase.io.foxglove import FoxgloveView

            view = FoxgloveView("127.0.0.1", 0)
            inner = view.attach(est, inner)
    else:
        inner = lambda f: _NONE  # noqa: E731 - the receiver alone
    with LiveStream(config, "127.0.0.1", 0, warn=lambda m: None) as stream:
        stream.start()
        proc = _replay(rec, stream.address[1], "--frames", str(frames), "--loop", *replay_args)
        waits: list[float] = []
        computes: list[float] = []

        cpus: list[float] = []

        def estimate(frame):
            t0, c0 = time.perf_counter(), time.thread_time()
            result = inner(frame)
            waits.append((t0 - frame.last_packet_time) * 1e3)
            computes.append((time.perf_counter() - t0) * 1e3)
            cpus.append((time.thread_time() - c0) * 1e3)
            return result

        rows = []
        for row in estimate_live(stream.frames(idle_exit_s=idle_exit_s), estimate, config):
            if view is not None:
                view.publish(row)
            rows.append(row)
        if view is not None:
            view.close()
        out = proc.stdout.read()
        proc.wait()
        stats = stream.stats()
    sent = json.loads(out.strip().splitlines()[-1])
    latency = np.array([r.latency_ms for r in rows if np.isfinite(r.latency_ms)])
    expected_incomplete = set(sent["dropped_frames"])
    return {
        "frame_bytes": config.frame_bytes,
        "frames_sent": sent["frames"],
        "rows": len(rows),
        "sent_mbps": sent["mbps"],
        "packets_sent": sent["packets"] - sent["dropped"],
        "packets_received": stats["packets"],
        "packets_lost": sent["packets"] - sent["dropped"] - stats["packets"],
        "incomplete": stats["frames_incomplete"],
        "incomplete_as_expected": {r.frame for r in rows if not r.complete} == expected_incomplete
        if len(rows) == sent["frames"]
        else None,
        "dropped_by_estimator": stats["dropped_by_consumer"],
        "latency_median_ms": float(np.median(latency)) if latency.size else float("nan"),
        "latency_p95_ms": float(np.percentile(latency, 95)) if latency.size else float("nan"),
        "latency_p99_ms": float(np.percentile(latency, 99)) if latency.size else float("nan"),
        "estimate_p99_ms": float(np.percentile(computes, 99)) if computes else float("nan"),
        "estimate_cpu_median_ms": float(np.median(cpus)) if cpus else float("nan"),
        "assembly_wait_median_ms": float(np.nanmedian(waits)) if waits else float("nan"),
        "estimate_median_ms": float(np.median(computes)) if computes else float("nan"),
        "rcvbuf_bytes": stats["rcvbuf_bytes"],
    }


class _None:
    velocity_mps = velocity_std_mps = float("nan")
    n_reflectors = 0
    status = "skipped"


_NONE = _None()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer frames and rates")
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    parser.add_argument(
        "--live",
        action="store_true",
        help="only the live path: 10 FPS, --motion planar with a Foxglove view (issue 24)",
    )
    parser.add_argument("--frames", type=int, default=200, help="frames of the --live run")
    args = parser.parse_args(argv)
    results: dict = {"cpu_count": os.cpu_count()}
    if args.live:
        if args.frames < 10:
            parser.error("--frames must be >= 10")
        return live_planar_foxglove(args.frames, args.json)
    with tempfile.TemporaryDirectory() as tmp:
        small = be.simulate_scenario(Path(tmp) / "small", "default", 10, loops=64)
        n = 30 if args.quick else 60
        fb = load_config(small / "radar.cfg").frame_bytes
        per = fb / 1456
        drops = [int(f * per) + k for f in (5, 17, 29) for k in (11, 12)]
        r = run_once(
            small,
            frames=n,
            replay_args=[
                "--rate",
                "1",
                "--reorder",
                "0.01",
                "--seed",
                "1",
                "--drop",
                ",".join(map(str, drops)),
            ],
        )
        results["latency_0.4MB"] = r
        print(
            f"latency, {fb / 1e6:.2f} MB frames at 10 FPS, {n} frames, 2 packets dropped in "
            f"3 frames, 1 % reordered: {r['rows']} rows, {r['incomplete']} incomplete "
            f"(as expected: {r['incomplete_as_expected']}), median latency "
            f"{r['latency_median_ms']:.1f} ms, p95 {r['latency_p95_ms']:.1f} ms"
            f" (assembly + queue {r['assembly_wait_median_ms']:.2f} ms, estimate "
            f"{r['estimate_median_ms']:.1f} ms)"
        )

        paper = be.simulate_scenario(Path(tmp) / "paper", "paper", 10 if args.quick else 25)
        n = 10 if args.quick else 25
        r = run_once(paper, frames=n, replay_args=["--rate", "1"])
        results["paper_real_rate"] = r
        print(
            f"paper config, {r['frame_bytes'] / 1e6:.2f} MB frames at 5 FPS, {n} frames: "
            f"{r['rows']} rows, {r['packets_lost']} packets lost, {r['incomplete']} "
            f"incomplete, median latency {r['latency_median_ms']:.1f} ms, "
            f"p95 {r['latency_p95_ms']:.1f} ms (assembly + queue "
            f"{r['assembly_wait_median_ms']:.2f} ms, estimate {r['estimate_median_ms']:.1f} ms)"
        )

        rates = [200, 600, 1000, 0] if args.quick else [200, 400, 600, 800, 1000, 1500, 0]
        n = 100 if args.quick else 300
        stress = []
        print(
            "\n| input requested | achieved Mb/s | estimator | packets lost | frames dropped "
            "by estimator |\n| ---: | ---: | --- | ---: | ---: |"
        )
        for with_est in (False, True):
            for mbps in rates:
                extra = ["--rate", "0"] + (["--mbps", str(mbps)] if mbps else [])
                r = run_once(small, frames=n, replay_args=extra, estimator=with_est)
                r.update(requested_mbps=mbps or None, estimator=with_est)
                stress.append(r)
                print(
                    f"| {mbps or 'unpaced'} | {r['sent_mbps']:.0f} | "
                    f"{'yes' if with_est else 'no'} | {r['packets_lost']} | "
                    f"{r['dropped_by_estimator']} |"
                )
        results["stress"] = stress
        for with_est in (False, True):
            ok = [
                r["sent_mbps"]
                for r in stress
                if r["estimator"] is with_est and r["packets_lost"] == 0
            ]
            best = max(ok) if ok else 0.0
            key = "max_lossless_mbps_with_estimator" if with_est else "max_lossless_mbps"
            results[key] = best
            print(
                f"highest sustained input rate with no packet lost "
                f"({'receiver + estimator' if with_est else 'receiver alone'}): "
                f"{best:.0f} Mb/s (DCA1000: ~600 Mb/s)"
            )
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2))
    return 0


def live_planar_foxglove(frames: int, json_path: Path | None) -> int:
    """The live path at 10 FPS (0.39 MB frames, the `default` scene with 64 loops) with
    ``--motion planar`` and the Foxglove view on, against the forward model alone: wall
    latency per frame (last packet -> estimate) p50 / p99, and the estimate's own time."""
    results: dict = {"cpu_count": os.cpu_count(), "load_average": os.getloadavg()}
    with tempfile.TemporaryDirectory() as tmp:
        small = be.simulate_scenario(Path(tmp) / "small", "default", 10, loops=64)
        print(
            "| live path, 10 FPS | frames | rows | latency p50 (ms) | latency p99 (ms) "
            "| estimate p50 (ms) | estimate p99 (ms) | estimate CPU p50 (ms, one core) |\n"
            "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"
        )
        for name, motion, fox in (
            ("forward", "forward", False),
            ("--motion planar --foxglove", "planar", True),
        ):
            r = run_once(
                small,
                frames=frames,
                replay_args=["--rate", "1"],
                motion=motion,
                foxglove=fox,
                idle_exit_s=5.0,
            )
            results[name] = r
            print(
                f"| {name} | {r['frames_sent']} | {r['rows']} | {r['latency_median_ms']:.1f} "
                f"| {r['latency_p99_ms']:.1f} | {r['estimate_median_ms']:.1f} "
                f"| {r['estimate_p99_ms']:.1f} | {r['estimate_cpu_median_ms']:.2f} |"
            )
    if json_path is not None:
        json_path.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
