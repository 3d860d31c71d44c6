"""The live path on loopback: emulator -> UDP -> receiver -> frames -> estimator rows."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from mmphase.live.control import DCA1000Client, FpgaConfig, PacketConfig
from mmphase.live.emulator import DCA1000Emulator, Impairments, StreamSender
from mmphase.live.loop import (
    INCOMPLETE,
    LiveStream,
    StreamOptions,
    estimate_live,
    frame_estimator,
)
from mmphase.live.receiver import FrameQueue, UdpReceiver
from mmphase.radar.config import RadarConfig, example_config

N_FRAMES = 24


@pytest.fixture(scope="module")
def config() -> RadarConfig:
    """2 TX x 4 RX x 128 samples x 100 loops: 409,600-byte frames (not a whole number of
    1456-byte payloads), 20 FPS."""
    return example_config(
        loops_per_frame=100, num_frames=N_FRAMES, frame_period_s=0.05, source="loopback-test"
    )


@pytest.fixture(scope="module")
def frames(config) -> list[np.ndarray]:
    rng = np.random.default_rng(7)
    return [rng.integers(-2000, 2000, config.frame_values, dtype=np.int16) for _ in range(N_FRAMES)]


class _Echo:
    """A stand-in estimator: 'velocity' = a checksum of the frame's values, so that a
    row proves which bytes the estimator saw."""

    def __init__(self, frames):
        self.frames = frames
        self.seen: list[int] = []

    def __call__(self, frame):
        self.seen.append(frame.index)
        values = frame.values()
        exact = np.array_equal(values, self.frames[frame.index])
        return _Est(float(values[::97].astype(np.int64).sum()), 0.0, int(exact), "ok")


class _Est:
    def __init__(self, v, s, n, status):
        self.velocity_mps, self.velocity_std_mps, self.n_reflectors, self.status = v, s, n, status


def _run(config, frames, impairments, *, rate=2.0, estimate=None, max_loss=0.05, **stream_kw):
    stream_kw.setdefault("queue_size", len(frames))  # every frame waits, however loaded the host
    options = StreamOptions(**stream_kw)
    with LiveStream(config, "127.0.0.1", 0, options, warn=lambda m: None) as stream:
        stream.start()
        sender = StreamSender.for_config(
            lambda i: frames[i],
            len(frames),
            config,
            stream.address,
            rate=rate,
            impairments=impairments,
        )
        thread = threading.Thread(target=sender.run)
        thread.start()
        estimate = estimate or _Echo(frames)
        rows = list(
            estimate_live(
                stream.frames(idle_exit_s=0.5),
                estimate,
                config,
                max_frames=len(frames),
                max_loss=max_loss,
            )
        )
        thread.join()
        stats = stream.stats()
    return rows, sender.stats, stats


def test_loss_and_reordering(config, frames):
    fb = config.frame_bytes
    per_frame = fb / 1456
    # 1-3 packets dropped in several frames, about 1 % reordered
    drop = {
        int(3 * per_frame) + 5,
        int(7 * per_frame) + 40,
        int(7 * per_frame) + 41,
        int(12 * per_frame) + 1,
        int(12 * per_frame) + 100,
        int(12 * per_frame) + 200,
        int(20 * per_frame),
    }
    imp = Impairments(reorder=0.01, drop=frozenset(drop), seed=3)
    rows, sent, stats = _run(config, frames, imp)
    assert sent.reordered > 30
    expected = sent.dropped_frames(fb)
    assert len(expected) >= 4
    assert [r.frame for r in rows] == list(range(N_FRAMES))
    assert {r.frame for r in rows if not r.complete} == expected
    for r in rows:
        assert math.isclose(r.time_s, r.frame * config.frame_period_s)
        if r.complete:
            assert r.n_reflectors == 1  # the estimator saw exactly the sent bytes
            assert r.missing_bytes == 0
        else:
            assert r.status == "ok"  # small loss: estimated with zero-filled holes
            assert r.missing_bytes == sum(
                min(c + n, (r.frame + 1) * fb) - max(c, r.frame * fb)
                for _, c, n in sent.dropped
                if c < (r.frame + 1) * fb and c + n > r.frame * fb
            )
    assert stats["lost_packets_estimate"] == len(drop)
    assert stats["late"] == 0 and stats["garbage"] == 0


def test_duplicates_and_garbage_are_counted_not_placed(config, frames):
    imp = Impairments(duplicate=0.02, garbage=0.02, reorder=0.005, seed=11)
    rows, sent, stats = _run(config, frames, imp)
    assert sent.duplicated > 50 and sent.garbage > 50
    assert stats["duplicates"] == sent.duplicated
    assert stats["garbage"] == sent.garbage
    assert all(r.complete and r.n_reflectors == 1 for r in rows)
    assert len(rows) == N_FRAMES


def test_large_loss_is_not_estimated(config, frames):
    fb = config.frame_bytes
    per_frame = fb / 1456
    heavy = set(range(int(5 * per_frame) + 10, int(5 * per_frame) + 30))  # 20 packets ~7 %
    light = {int(9 * per_frame) + 10}
    rows, _sent, _ = _run(config, frames, Impairments(drop=frozenset(heavy | light)))
    by_frame = {r.frame: r for r in rows}
    assert by_frame[5].status == INCOMPLETE and math.isnan(by_frame[5].velocity_mps)
    assert by_frame[5].missing_bytes == 20 * 1456
    assert by_frame[9].status == "ok" and not by_frame[9].complete
    assert sum(not r.complete for r in rows) == 2


def test_slow_consumer_drops_old_frames_and_says_so(config, frames):
    warnings: list[str] = []
    echo = _Echo(frames)

    def slow(frame):
        time.sleep(0.06)
        return echo(frame)

    with LiveStream(
        config, "127.0.0.1", 0, StreamOptions(queue_size=2), warn=warnings.append
    ) as stream:
        stream.start()
        sender = StreamSender.for_config(
            lambda i: frames[i], N_FRAMES, config, stream.address, rate=0, mbps=600
        )
        sender.run()
        rows = list(estimate_live(stream.frames(idle_exit_s=0.4), slow, config))
        stats = stream.stats()
    assert stats["frames"] == N_FRAMES
    assert stats["dropped_by_consumer"] == N_FRAMES - len(rows) > 0
    assert any("slower than the stream" in w for w in warnings)
    # the newest frames are kept, in order
    assert [r.frame for r in rows] == sorted(r.frame for r in rows)
    assert rows[-1].frame == N_FRAMES - 1


def test_frame_queue_is_bounded():
    q = FrameQueue(3, warn=None)
    for i in range(10):
        q.put(type("F", (), {"index": i})())
    assert len(q) == 3 and q.dropped == 7
    assert [q.get(0).index for _ in range(3)] == [7, 8, 9]
    assert list(q.dropped_indices) == list(range(7))


def test_small_kernel_buffer_is_warned_about():
    warnings: list[str] = []
    with open("/proc/sys/net/core/rmem_max") as f:
        rmem_max = int(f.read())
    with UdpReceiver("127.0.0.1", 0, rcvbuf_bytes=4 * rmem_max, warn=warnings.append) as rx:
        assert rx.rcvbuf_granted <= 2 * rmem_max
    assert len(warnings) == 1 and "net.core.rmem_max" in warnings[0]


def test_port_in_use_is_a_stream_error():
    from mmphase.errors import StreamError

    with UdpReceiver("127.0.0.1", 0, warn=None) as rx, pytest.raises(StreamError, match="cannot"):
        UdpReceiver("127.0.0.1", rx.address[1], warn=None)


def test_control_protocol_starts_and_stops_the_stream(config, frames):
    with LiveStream(config, "127.0.0.1", 0, warn=lambda m: None) as stream:
        stream.start()

        def make_sender():
            # real time (1.2 s for the 24 frames): RECORD_STOP after the 6th frame comes
            # well before the end even on a loaded machine
            return StreamSender.for_config(
                lambda i: frames[i], N_FRAMES, config, stream.address, rate=1
            )

        with DCA1000Emulator(make_sender, control=("127.0.0.1", 0)) as emu:
            emu.start()
            time.sleep(0.1)
            assert stream.assembler.stats.datagrams == 0  # nothing before RECORD_START
            with DCA1000Client(emu.address, bind=("127.0.0.1", 0)) as client:
                client.start(FpgaConfig.for_radar(config), PacketConfig())
                rows = list(estimate_live(stream.frames(), _Echo(frames), config, max_frames=6))
                client.record_stop()
            assert emu.stopped.is_set()
            sent = emu.recordings[0]
            # the board's link: 1456 x 8 bits per (12.3 us + 25 us packet delay)
            assert emu.sender.mbps == pytest.approx(312.3, abs=0.1)
    assert [r.frame for r in rows] == list(range(6))
    assert all(r.complete for r in rows)
    assert sent.frames < N_FRAMES  # RECORD_STOP stopped it early


def test_live_estimates_equal_offline_with_the_real_estimator(tmp_path):
    from mmphase.radar.capture import open_capture
    from mmphase.sim import get_scenario, simulate
    from mmphase.sim.scenario import replace_config
    from mmphase.velocity import estimate_capture, make_estimator

    scenario = get_scenario("default")
    scenario = replace_config(scenario, scenario.config.replace(loops_per_frame=64))
    result = simulate(scenario, tmp_path, frames=16, seed=2)
    cfg = scenario.config.replace(num_frames=16)
    assert 0.35e6 < cfg.frame_bytes < 0.45e6
    with open_capture(result.paths["adc"], cfg) as cap:
        offline = [e.velocity_mps for e in estimate_capture(cap, cfg)]
        raw = [np.array(cap.raw_frame(i)) for i in range(len(cap))]
    truth = np.loadtxt(result.paths["groundtruth"], delimiter=",", skiprows=1)[:, 2]
    per_frame = cfg.frame_bytes / 1456
    drop = frozenset({int(4 * per_frame) + 3, int(10 * per_frame) + 50, int(10 * per_frame) + 51})
    for imp in (Impairments(), Impairments(drop=drop, reorder=0.01, seed=5)):
        estimator = make_estimator(cfg)
        rows, sent, _ = _run(cfg, raw, imp, rate=2.0, estimate=frame_estimator(estimator))
        assert [r.frame for r in rows] == list(range(16))
        assert {r.frame for r in rows if not r.complete} == sent.dropped_frames(cfg.frame_bytes)
        live = np.array([r.velocity_mps for r in rows])
        complete = np.array([r.complete for r in rows])
        if not imp.drop:
            np.testing.assert_allclose(live, offline, rtol=0, atol=1e-12)
        off_err = np.abs(np.array(offline) - truth)
        live_err = np.abs(live - truth)
        # complete frames keep the offline accuracy
        assert np.max(live_err[complete]) <= np.max(off_err) + 1e-3
        # latency: from the frame's last packet, so at least the estimate's own time
        assert all(r.latency_ms > 0 for r in rows)  # the 20 ms target: the slow CLI test


def test_memory_stays_bounded_under_a_long_stream_with_a_slow_consumer(config, frames):
    import tracemalloc

    # 49 MB through the receiver, at 100 Mb/s: the test is about memory, not rate (at 200
    # Mb/s a CI run on a contended host lost 18 % of the frames in the kernel's buffer)
    n = 120
    tracemalloc.start()
    try:
        with LiveStream(
            config, "127.0.0.1", 0, StreamOptions(queue_size=3), warn=lambda m: None
        ) as stream:
            stream.start()
            sender = StreamSender.for_config(
                lambda i: frames[i % N_FRAMES], n, config, stream.address, rate=0, mbps=100
            )
            thread = threading.Thread(target=sender.run)
            thread.start()
            tracemalloc.reset_peak()
            finished = stream.assembler.stats  # frames the assembler has handed over

            def slow(frame):
                # slower than the stream whatever the machine's load: each estimate lasts
                # until two more frames are finished (or the sender is done), so the
                # queue must drop
                target = finished.frames + 2
                while finished.frames < target and thread.is_alive():
                    time.sleep(0.002)
                return _Est(0.0, 0.0, 0, "ok")

            # a generous idle exit: a sender starved by a loaded host must not end it early
            rows = list(estimate_live(stream.frames(idle_exit_s=1.5), slow, config))
            thread.join()
            stream.stop()
            stats = stream.stats()
            waiting = len(stream.queue)
            _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # (a loaded machine may lose packets in the kernel: frames then come incomplete)
    assert stats["frames"] >= 0.9 * n, stats
    assert stats["dropped_by_consumer"] > 0
    assert len(rows) + stats["dropped_by_consumer"] + waiting == stats["frames"]
    # the queue (3) + frames being filled (<= 3) + the one being estimated and the one
    # being handed over: not the stream's 120 frames
    assert peak < 10 * config.frame_bytes, peak / config.frame_bytes
