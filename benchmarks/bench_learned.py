"""Speed of the milliEgo reproduction per frame, against the phase method in the same run.

A recording is simulated into a temporary directory (the ``paper`` or ``demo`` waveform),
then, in process and after a warm-up: the TI-demo-like point cloud of a frame (range and
Doppler FFTs, CFAR, angle FFT) and its overlaid depth cells, the network over the
recording's pairs (one jitted call; per frame = total / frames, compile time reported
apart), and the phase
estimator's ``process_raw`` per frame as the baseline. Prints a Markdown table: ms per
frame, frames per second, and the ratio to the phase method.

Run::

    python benchmarks/bench_learned.py [--waveform paper] [--frames 40] [--repeat 3]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault(
    "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
)

import argparse  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402


def _best(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument(
        "--waveform", default="paper", choices=("paper", "demo", "3tx-64loops", "2tx-128")
    )
    p.add_argument("--frames", type=int, default=40)
    p.add_argument("--repeat", type=int, default=3)
    a = p.parse_args(argv)
    if a.frames < 7 or a.repeat < 1:
        p.error("--frames >= 7 and --repeat >= 1")

    from mmphase.learned import DEFAULT_MODEL
    from mmphase.learned.infer import training_window
    from mmphase.learned.milliego_data import cell_images
    from mmphase.learned.model import load_model
    from mmphase.learned.pointcloud import point_cloud
    from mmphase.learned.train import predict_pairs
    from mmphase.radar.capture import open_capture
    from mmphase.sim import get_scenario, get_waveform, simulate
    from mmphase.velocity import make_estimator

    model, card = load_model(DEFAULT_MODEL)
    spec = model.spec
    window = training_window(card)  # pairs per LSTM run, as estimate --method milliego
    opts, grid = spec.point_options(), spec.depth_grid()
    with tempfile.TemporaryDirectory() as tmp:
        s = get_scenario("default").replace(config=get_waveform(a.waveform))
        res = simulate(s, Path(tmp), frames=a.frames, seed=0)
        config = res.config
        with open_capture(res.paths["adc"], config) as cap:
            frames = [cap.frame(i) for i in range(len(cap))]
            raws = [np.asarray(cap.raw_frame(i)) for i in range(len(cap))]
        point_cloud(frames[0], config, opts)  # geometry cached

        def clouds():
            return cell_images([point_cloud(f, config, opts) for f in frames], grid)

        t_heat = _best(clouds, a.repeat) / a.frames
        cells = clouds()
        imu = np.zeros((a.frames - spec.gap, spec.imu_samples, spec.imu_channels), np.float32)
        t0 = time.perf_counter()
        predict_pairs(model, cells, imu, window)
        compile_s = time.perf_counter() - t0
        t_net = _best(lambda: predict_pairs(model, cells, imu, window), a.repeat) / a.frames

        def phase():
            est = make_estimator(config, "phase")
            for i, r in enumerate(raws):
                est.process_raw(r, i)

        phase()
        t_phase = _best(phase, a.repeat) / a.frames

    rows = [
        ("point cloud + depth cells (numpy)", t_heat),
        ("network (JAX, jitted, per frame of a recording)", t_net),
        ("milliego total", t_heat + t_net),
        ("phase method (baseline)", t_phase),
    ]
    print(
        f"waveform {a.waveform}: {config.frame_bytes / 1e6:.2f} MB frames, {a.frames} frames, "
        f"best of {a.repeat}; network compile {compile_s:.2f} s (once per recording length)"
    )
    print()
    print("| stage | ms / frame | frames / s | x phase |")
    print("| --- | ---: | ---: | ---: |")
    for name, t in rows:
        print(f"| {name} | {1e3 * t:.2f} | {1 / t:.0f} | {t / t_phase:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
