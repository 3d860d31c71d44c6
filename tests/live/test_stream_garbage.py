"""The live path with garbage before, inside and after a real stream.

The real AWR1843 capture (``../shared/data/real-static-awr1843``) is sent over loopback UDP
as the DCA1000 sends it, with sequence numbers that wrap past 2**32, and mixed with random
datagrams, a plausible stray header before the first packet, duplicates, a jump far ahead
and a few dropped packets. Every frame of the real stream must get its row, byte-exact
when complete, and exactly the frames with holes must be flagged.
"""

from __future__ import annotations

import random
import socket
import time

import numpy as np

from mmphase.live.assembler import FrameAssembler
from mmphase.live.loop import INCOMPLETE, LiveStream, StreamOptions, estimate_live
from mmphase.radar.capture import open_capture
from mmphase.radar.load import load_config
from mmphase.radar.packets import HEADER_BYTES, PAYLOAD_BYTES, build_datagram, packetize

N_FRAMES = 6
FIRST_SEQ = (1 << 32) - 300  # wraps inside frame 0


class _Checksum:
    """A stand-in estimator: reports whether it saw exactly the sent bytes."""

    def __init__(self, frames: list[np.ndarray]) -> None:
        self.frames = frames

    def __call__(self, frame):
        exact = bool(np.array_equal(frame.values(), self.frames[frame.index]))
        return _Est(float(frame.index), 0.0, int(exact), "ok")


class _Est:
    def __init__(self, v, s, n, status):
        self.velocity_mps, self.velocity_std_mps, self.n_reflectors, self.status = v, s, n, status


def _random_datagrams(rnd: random.Random, n: int) -> list[bytes]:
    sizes = [3, 11, HEADER_BYTES, 64, 1000, HEADER_BYTES + PAYLOAD_BYTES, 2000]
    return [rnd.randbytes(rnd.choice(sizes)) for _ in range(n)]


def _real_stream(real_capture_dir):
    config = load_config(real_capture_dir / "adc_data.cfg").replace(num_frames=0)
    with open_capture(real_capture_dir / "adc_data.bin", config) as cap:
        real = [np.array(cap.raw_frame(i % len(cap)), dtype="<i2") for i in range(N_FRAMES)]
    # frames differ from each other (the capture repeats): make each one unique
    frames = [(f + i).astype("<i2") for i, f in enumerate(real)]
    data = np.concatenate(frames).view(np.uint8)
    packets = [
        build_datagram(seq & 0xFFFFFFFF, count, payload)
        for seq, count, payload in packetize(data, first_seq=FIRST_SEQ)
    ]
    return config, frames, packets


def _impaired(packets: list[bytes], frame_bytes: int, seed: int = 4):
    """The datagrams as sent, the set of dropped packet indices and the expected holes."""
    rnd = random.Random(seed)
    per_frame = frame_bytes // PAYLOAD_BYTES
    drop = {per_frame * 1 + 17, per_frame * 4 + 300, per_frame * 4 + 301}
    holes = {(i * PAYLOAD_BYTES) // frame_bytes for i in drop}
    stray = build_datagram(5, 0, rnd.randbytes(PAYLOAD_BYTES))  # plausible: seq 5, count 0
    sent: list[bytes] = [*_random_datagrams(rnd, 20), stray]
    for i, d in enumerate(packets):
        if i in drop:
            continue
        sent.append(d)
        r = rnd.random()
        if r < 0.01:
            sent.append(d)  # duplicate
        elif r < 0.02:
            sent += _random_datagrams(rnd, 1)
        elif r < 0.021:
            sent.append(build_datagram(rnd.getrandbits(32), 10**12, d[HEADER_BYTES:]))  # far ahead
    sent += _random_datagrams(rnd, 20)  # after the stream
    sent.append(build_datagram(9, 0, rnd.randbytes(PAYLOAD_BYTES)))  # a stray after it
    return sent, holes


def test_assembler_keeps_every_frame_among_garbage_and_wrap(real_capture_dir):
    config, frames, packets = _real_stream(real_capture_dir)
    fb = config.frame_bytes
    sent, holes = _impaired(packets, fb)
    asm = FrameAssembler(fb)
    for d in sent:
        asm.add(d, len(d), 0.0)
    asm.flush()
    assert [f.index for f in asm.ready] == list(range(N_FRAMES))
    assert {f.index for f in asm.ready if not f.complete} == holes
    for f in asm.ready:
        if f.complete:
            np.testing.assert_array_equal(f.values(), frames[f.index])
    stats = asm.stats
    assert stats.packets == len(packets) - 3
    assert stats.discarded == stats.datagrams - stats.packets  # every datagram accounted for
    assert stats.resyncs == 0
    assert stats.max_seq == (FIRST_SEQ + len(packets) - 1) & 0xFFFFFFFF  # wrapped


def test_live_path_with_garbage_before_inside_and_after(real_capture_dir):
    config, frames, packets = _real_stream(real_capture_dir)
    fb = config.frame_bytes
    sent, holes = _impaired(packets, fb)
    # the rows are read after everything is sent: the queue holds every frame
    with LiveStream(
        config,
        "127.0.0.1",
        0,
        StreamOptions(timeout_s=0.3, queue_size=N_FRAMES + 2),
        warn=lambda m: None,
    ) as stream:
        stream.start()
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            # pace by the receiver: at most ~768 datagrams (~1 MB) in flight
            for k in range(0, len(sent), 256):
                for d in sent[k : k + 256]:
                    tx.sendto(d, stream.address)
                deadline = time.monotonic() + 5
                while stream.stats()["datagrams"] < min(k + 256, len(sent)) - 512:
                    if time.monotonic() > deadline:
                        break
                    time.sleep(0.001)
            rows = list(
                estimate_live(
                    stream.frames(idle_exit_s=0.6),
                    _Checksum(frames),
                    config,
                    max_frames=N_FRAMES,
                    max_loss=0.05,
                )
            )
        finally:
            tx.close()
        stats = stream.stats()
    assert stats["dropped_by_consumer"] == 0
    assert [r.frame for r in rows] == list(range(N_FRAMES))
    assert {r.frame for r in rows if not r.complete} == holes
    for r in rows:
        if r.complete:
            assert r.n_reflectors == 1  # the estimator saw exactly the sent bytes
        else:
            assert r.status != INCOMPLETE  # 2 payloads of 1 MB: estimated zero-filled
            assert 0 < r.missing_bytes <= 2 * PAYLOAD_BYTES
    assert stats["packets"] == len(packets) - 3
    assert stats["discarded"] == stats["datagrams"] - stats["packets"]


def test_garbage_alone_makes_no_frame():
    rnd = random.Random(2)
    asm = FrameAssembler(4096)
    for _ in range(200):
        d = build_datagram(rnd.getrandbits(32), 2 * rnd.getrandbits(40), rnd.randbytes(1456))
        asm.add(d, len(d), 0.0)
    asm.poll(10.0)
    asm.flush()
    assert asm.ready == [] and asm.stats.packets == 0
    assert asm.stats.garbage == 200 == asm.stats.discarded


def test_a_stray_header_is_not_the_anchor_and_costs_no_packet():
    fb = 4 * PAYLOAD_BYTES
    data = np.random.default_rng(3).integers(0, 256, 3 * fb, dtype=np.uint8)
    real = [build_datagram(s, c, p) for s, c, p in packetize(data, first_seq=1)]
    # plausible: a small sequence number and a byte count inside the stream
    stray = build_datagram(2, 5 * PAYLOAD_BYTES, bytes(PAYLOAD_BYTES))
    asm = FrameAssembler(fb)
    for d in [stray, *real]:
        asm.add(d, len(d), 0.0)
    asm.flush()
    assert [f.index for f in asm.ready] == [0, 1, 2]
    assert all(f.complete for f in asm.ready)
    np.testing.assert_array_equal(np.concatenate([f.data for f in asm.ready]), data)
    assert asm.stats.packets == len(real) and asm.stats.garbage == 1
