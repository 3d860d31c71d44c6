"""Cost of the ROS 2 output and of the live Foxglove view, against the estimator itself.

Simulates a recording (the ``default`` scenario, 64 loops, ``--frames`` frames),
estimates it once in memory, then times in the same run:

- writing the estimates as a CSV table (the baseline), as MCAP and as rosbag2
  (per frame, best of ``--repeat``);
- the live view: ``FoxgloveView.publish`` as the stream calls it (the only work the
  stream's thread does for the view) and the view thread's work per frame (building and
  serialising the twist, status, point cloud and range-Doppler image, handing them to
  the SDK), with one WebSocket client subscribed to everything.

Usage: ``python benchmarks/bench_ros.py [--frames 60] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # as the CLI does (mmphase.cli.common)

import numpy as np  # noqa: E402


def _estimate(rec: Path):
    from mmphase.io.foxglove import tap_detection_map
    from mmphase.radar.capture import open_capture
    from mmphase.radar.load import load_config
    from mmphase.velocity import make_estimator

    config = load_config(rec / "radar.cfg")
    est = make_estimator(config, "phase")
    maps: list[np.ndarray] = []
    tap_detection_map(est, maps.append)
    out, times = [], []
    with open_capture(rec / "adc_data.bin", config) as cap:
        for i in range(len(cap)):
            raw = cap.raw_frame(i)
            t0 = time.perf_counter()
            out.append(est.process_raw(raw, i))
            times.append(time.perf_counter() - t0)
    return out, maps, times


def _write_seconds(estimates, path: Path, fmt: str) -> float:
    from mmphase.io.tables import open_estimate_writer
    from mmphase.velocity.columns import ESTIMATE_COLUMNS

    t0 = time.perf_counter()
    w = open_estimate_writer(path, fmt, ESTIMATE_COLUMNS)
    for e in estimates:
        w.write(e)
    w.close()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    from mmphase.sim import get_scenario, simulate
    from mmphase.sim.scenario import replace_config

    tmp = Path(tempfile.mkdtemp(prefix="bench_ros."))
    sc = get_scenario("default")
    sc = replace_config(sc, sc.config.replace(loops_per_frame=64))
    simulate(sc, tmp / "rec", frames=args.frames, seed=1)
    estimates, maps, est_times = _estimate(tmp / "rec")
    n = len(estimates)
    est_ms = 1e3 * statistics.median(est_times)

    rows = {}
    for name, suffix, fmt in (
        ("CSV table (baseline)", ".csv", "csv"),
        ("MCAP (twist + status + cloud)", ".mcap", "mcap"),
        ("rosbag2 SQLite (same messages)", "", "rosbag2"),
    ):
        best = min(
            _write_seconds(estimates, tmp / f"out{r}_{fmt}{suffix}", fmt)
            for r in range(args.repeat)
        )
        rows[name] = 1e3 * best / n
    base = rows["CSV table (baseline)"]

    # the live view, one subscribed client
    import foxglove  # noqa: F401
    from websockets.sync.client import connect

    from mmphase.io.foxglove import FoxgloveView
    from mmphase.live.loop import LiveRow

    view = FoxgloveView("127.0.0.1", 0, queue_frames=n + 1)
    ws = connect(f"ws://127.0.0.1:{view.port}", subprotocols=["foxglove.sdk.v1"]).__enter__()
    chans = []
    while len(chans) < 5:
        msg = json.loads(ws.recv(timeout=5))
        if msg["op"] == "advertise":
            chans += [c["id"] for c in msg["channels"]]
    ws.send(
        json.dumps(
            {
                "op": "subscribe",
                "subscriptions": [{"id": i, "channelId": c} for i, c in enumerate(chans)],
            }
        )
    )
    time.sleep(0.3)
    send_times: list[float] = []
    real_send = view._send

    def timed_send(*a):
        t0 = time.perf_counter()
        real_send(*a)
        send_times.append(time.perf_counter() - t0)

    view._send = timed_send
    publish_times = []
    for e, m in zip(estimates, maps, strict=False):
        row = LiveRow(e.frame, e.time_s, e.velocity_mps, e.velocity_std_mps, e.n_reflectors,
                      e.status, True, 1.0)  # fmt: skip
        view._last_estimate, view._last_map = e, m
        t0 = time.perf_counter()
        view.publish(row)
        publish_times.append(time.perf_counter() - t0)
        time.sleep(0.01)  # frames arrive spread out, as in a stream
    view.close()
    ws.close()
    pub_us = 1e6 * np.array(publish_times)
    send_ms = 1e3 * np.array(send_times)

    print(f"{n} frames, phase estimator median {est_ms:.2f} ms/frame")
    print("| output | per frame (ms) | vs CSV | vs estimating the frame |")
    print("| --- | --- | --- | --- |")
    for name, ms in rows.items():
        print(f"| {name} | {ms:.3f} | {ms / base:.1f}x | {ms / est_ms:.2f} |")
    print()
    print("| live view | median | p95 | frames/s | vs estimating the frame |")
    print("| --- | --- | --- | --- | --- |")
    print(
        f"| publish() in the stream's thread | {np.median(pub_us):.1f} us | "
        f"{np.percentile(pub_us, 95):.1f} us | {1e6 / np.median(pub_us):.0f} | "
        f"{np.median(pub_us) / 1e3 / est_ms:.4f} |"
    )
    print(
        f"| view thread: build + serialise + send | {np.median(send_ms):.2f} ms | "
        f"{np.percentile(send_ms, 95):.2f} ms | {1e3 / np.median(send_ms):.0f} | "
        f"{np.median(send_ms) / est_ms:.2f} |"
    )
    print(f"view: {view.published} frames sent, {view.dropped} dropped, {view.errors} errors")


if __name__ == "__main__":
    main()
