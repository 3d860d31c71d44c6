"""Speed of the learned baseline per frame, against the phase method in the same run.

A recording is simulated into a temporary directory (the ``paper`` or ``demo`` waveform),
then, in process and after a warm-up: the heatmap of a frame (decode + range DFT on the
grid + Doppler FFT + TDM compensation + beamforming), the network over the recording
(one jitted call; per frame = total / frames, compile time reported apart), and the phase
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
    if a.frames < 2 or a.repeat < 1:
        p.error("--frames >= 2 and --repeat >= 1")

    import jax.numpy as jnp

    from mmphase.learned import DEFAULT_MODEL
    from mmphase.learned.features import imu_features, radar_features
    from mmphase.learned.heatmap import range_azimuth_heatmap
    from mmphase.learned.model import load_model
    from mmphase.learned.train import predict_jax
    from mmphase.radar.capture import open_capture
    from mmphase.sim import get_scenario, get_waveform, simulate
    from mmphase.velocity import make_estimator

    model, _ = load_model(DEFAULT_MODEL)
    spec = model.spec
    grid = spec.grid()
    with tempfile.TemporaryDirectory() as tmp:
        s = get_scenario("default").replace(config=get_waveform(a.waveform))
        res = simulate(s, Path(tmp), frames=a.frames, seed=0)
        config = res.config
        with open_capture(res.paths["adc"], config) as cap:
            frames = [cap.frame(i) for i in range(len(cap))]
            raws = [np.asarray(cap.raw_frame(i)) for i in range(len(cap))]
        range_azimuth_heatmap(frames[0], config, grid)  # operators cached

        def heatmaps():
            return np.stack([range_azimuth_heatmap(f, config, grid) for f in frames])

        t_heat = _best(heatmaps, a.repeat) / a.frames
        db = heatmaps()
        radar = jnp.asarray(radar_features(db, spec.dynamic_range_db, spec.reference_from))
        aux = jnp.asarray(imu_features(None, config.frame_period_s, a.frames, spec.imu_samples))
        t0 = time.perf_counter()
        predict_jax(model, radar, aux).block_until_ready()
        compile_s = time.perf_counter() - t0
        t_net = (
            _best(lambda: predict_jax(model, radar, aux).block_until_ready(), a.repeat) / a.frames
        )

        def phase():
            est = make_estimator(config, "phase")
            for i, r in enumerate(raws):
                est.process_raw(r, i)

        phase()
        t_phase = _best(phase, a.repeat) / a.frames

    rows = [
        ("heatmap (numpy)", t_heat),
        ("network (JAX, jitted, per frame of a recording)", t_net),
        ("learned total", t_heat + t_net),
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
