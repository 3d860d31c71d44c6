"""Recording benchmark: does writing the stream to disk cost packets or rate?

An in-process DCA1000 sender (:class:`mmphase.live.emulator.StreamSender`, unpaced,
capped at ``--mbps``) sends the paper's 2.24 MB frames over 127.0.0.1 into a
:class:`mmphase.live.loop.LiveStream` whose frames are consumed by a no-op, once
without and once with a :class:`mmphase.live.recorder.Recorder` (writer thread, fsync
every second). Reported for each: achieved input rate (Mb/s), frames per second, packets
lost, and the ratio recorder / baseline. Also: the time the mismatch check of three
frames takes (off the estimator's thread in `stream`).

Usage::

    python benchmarks/bench_record.py             # 40 frames per run (about 20 s)
    python benchmarks/bench_record.py --frames 10 --mbps 400
"""

from __future__ import annotations

import argparse
import json
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from mmphase.live.emulator import SendOptions, StreamSender
from mmphase.live.loop import LiveStream, StreamOptions
from mmphase.live.recorder import Recorder
from mmphase.radar.load import load_config
from mmphase.radar.mismatch import check_values


def _paper_recording(root: Path) -> Path:
    from mmphase.sim import get_scenario, simulate

    out = root / "paper"
    simulate(get_scenario("paper"), out, frames=3, seed=1)
    return out


def _run(config, frames, n_frames: int, mbps: float, out: Path | None, cfg: Path) -> dict:
    recorder = Recorder(out, config, cfg, max_frames=n_frames) if out is not None else None
    with LiveStream(
        config, "127.0.0.1", 0, StreamOptions(timeout_s=0.5), recorder=recorder, warn=lambda m: None
    ) as stream:
        stream.start()
        sender = StreamSender(
            lambda i: frames[i % len(frames)],
            n_frames,
            config.frame_bytes,
            stream.address,
            SendOptions(frame_period_s=config.frame_period_s, rate=0, mbps=mbps),
        )
        t0 = time.perf_counter()
        thread = threading.Thread(target=sender.run)
        thread.start()
        got = sum(1 for _ in stream.frames(idle_exit_s=1.0))
        thread.join()
        elapsed = stream.assembler.last_packet_time - t0
        stats = stream.stats()
    if recorder is not None:
        recorder.close()
    return {
        "recorder": out is not None,
        "frames": got,
        "mbps_in": stats["bytes"] * 8 / elapsed / 1e6,
        "frames_per_s": got / elapsed,
        "lost_packets": stats["lost_packets_estimate"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--mbps", type=float, default=600.0)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        rec = _paper_recording(root)
        cfg = rec / "radar.cfg"
        config = load_config(cfg)
        raw = np.fromfile(rec / "adc_data.bin", "<i2").reshape(-1, config.frame_values)
        frames = list(raw)
        base = _run(config, frames, args.frames, args.mbps, None, cfg)
        with_rec = _run(config, frames, args.frames, args.mbps, root / "out", cfg)
        size = (root / "out" / "adc_data.bin").stat().st_size
        t0 = time.perf_counter()
        check_values(raw[:3].ravel(), config)
        check_ms = (time.perf_counter() - t0) * 1e3
    result = {
        "frame_bytes": config.frame_bytes,
        "mbps_cap": args.mbps,
        "baseline": base,
        "recording": with_rec,
        "recorded_bytes": size,
        "rate_ratio": with_rec["mbps_in"] / base["mbps_in"],
        "mismatch_check_ms_3_frames": check_ms,
    }
    print(json.dumps(result, indent=2))
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
