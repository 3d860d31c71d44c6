"""Frame assembly by byte count: sizes, reordering, duplicates, loss, garbage, timeouts."""

from __future__ import annotations

import random

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mmphase.live.assembler import FrameAssembler
from mmphase.radar.packets import HEADER_BYTES, build_datagram, packetize


def _stream(frame_bytes: int, n_frames: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.integers(0, 256, frame_bytes * n_frames, dtype=np.uint8)


def _datagrams(data, payload=1456, first_seq=1, first_count=0):
    return [
        build_datagram(s, c, p)
        for s, c, p in packetize(
            data, payload_bytes=payload, first_seq=first_seq, first_byte_count=first_count
        )
    ]


def _feed(asm, datagrams, t=0.0):
    for d in datagrams:
        asm.add(d, len(d), t)


@settings(max_examples=40, deadline=None)
@given(
    frame_bytes=st.integers(1, 5000).map(lambda x: 2 * x),
    n_frames=st.integers(1, 6),
    seed=st.integers(0, 1000),
)
def test_any_frame_size_with_reordering_and_duplicates(frame_bytes, n_frames, seed):
    data = _stream(frame_bytes, n_frames, seed)
    dgrams = _datagrams(data)
    rnd = random.Random(seed)
    # local reordering (swap neighbours) and duplicates
    for i in range(len(dgrams) - 1):
        if rnd.random() < 0.2:
            dgrams[i], dgrams[i + 1] = dgrams[i + 1], dgrams[i]
    dgrams += [dgrams[rnd.randrange(len(dgrams))] for _ in range(3)]
    asm = FrameAssembler(frame_bytes, reorder_bytes=8 * 1456)
    _feed(asm, dgrams)
    asm.flush()
    assert [f.index for f in asm.ready] == list(range(n_frames))
    for f in asm.ready:
        assert f.complete, f
        np.testing.assert_array_equal(
            f.data, data[f.index * frame_bytes : (f.index + 1) * frame_bytes]
        )
    assert asm.stats.duplicates == 3
    assert asm.stats.late == 0
    assert asm.stats.frames_complete == n_frames


@pytest.mark.parametrize("frame_bytes", [1000, 1456, 2912, 409_600, 1_044_480])
def test_dropped_packets_flag_exactly_their_frames(frame_bytes):
    n_frames = max(3, 4_000_000 // frame_bytes // 4)
    data = _stream(frame_bytes, n_frames, 1)
    dgrams = _datagrams(data)
    rnd = random.Random(frame_bytes)
    drop = set(rnd.sample(range(len(dgrams)), 5))
    expected_missing = np.zeros(data.size, dtype=bool)
    kept = []
    for i, d in enumerate(dgrams):
        count = i * 1456
        if i in drop:
            expected_missing[count : count + len(d) - HEADER_BYTES] = True
        else:
            kept.append(d)
    asm = FrameAssembler(frame_bytes)
    _feed(asm, kept)
    asm.flush()
    assert [f.index for f in asm.ready] == list(range(n_frames))
    for f in asm.ready:
        sl = slice(f.index * frame_bytes, (f.index + 1) * frame_bytes)
        missing = expected_missing[sl]
        assert f.complete == (not missing.any())
        assert f.missing_bytes == int(missing.sum())
        expect = np.where(missing, 0, data[sl])
        np.testing.assert_array_equal(f.data, expect)
    assert asm.stats.missing_bytes == int(expected_missing.sum())


def test_garbage_is_counted_and_ignored():
    fb = 10_000
    data = _stream(fb, 3)
    dgrams = _datagrams(data)
    garbage = [
        b"\x01\x02\x03",  # shorter than a header
        bytes(HEADER_BYTES),  # header without payload
        bytes(2000),  # longer than a datagram
        build_datagram(7, 100, b"\x00" * 11),  # odd length
        build_datagram(8, 101, b"\x00" * 10),  # odd byte count
        build_datagram(9, 2**47, b"\x00" * 1456),  # absurd byte count
    ]
    mixed = []
    for i, d in enumerate(dgrams):
        mixed.append(d)
        if i < len(garbage):
            mixed.append(garbage[i])
    asm = FrameAssembler(fb)
    _feed(asm, mixed)
    asm.flush()
    assert asm.stats.garbage == len(garbage)
    assert all(f.complete for f in asm.ready) and len(asm.ready) == 3
    np.testing.assert_array_equal(np.concatenate([f.data for f in asm.ready]), data)


def test_byte_count_past_the_configured_frames_is_garbage():
    fb = 4000
    data = _stream(fb, 2)
    asm = FrameAssembler(fb, num_frames=2)
    _feed(asm, _datagrams(data))
    d = build_datagram(99, 2 * fb, b"\x00" * 100)
    asm.add(d, len(d), 0.0)
    assert asm.stats.garbage == 1
    assert len(asm.ready) == 2


def test_late_packet_after_its_frame_is_given_up():
    fb = 1456 * 10
    data = _stream(fb, 4)
    dgrams = _datagrams(data)
    late = dgrams.pop(3)  # frame 0
    asm = FrameAssembler(fb, reorder_bytes=2 * 1456)
    _feed(asm, dgrams[:15])  # far enough into frame 1 to give frame 0 up
    assert [f.index for f in asm.ready] == [0]
    assert not asm.ready[0].complete and asm.ready[0].finished_by == "passed"
    asm.add(late, len(late), 0.0)
    assert asm.stats.late == 1
    # a reordered packet within the tolerance is placed
    asm2 = FrameAssembler(fb, reorder_bytes=8 * 1456)
    _feed(asm2, [*dgrams[:12], late, *dgrams[12:]])
    asm2.flush()
    assert all(f.complete for f in asm2.ready)


def test_timeout_finishes_an_open_frame():
    fb = 1456 * 4
    data = _stream(fb, 1)
    dgrams = _datagrams(data)[:-1]  # the tail never comes
    asm = FrameAssembler(fb, timeout_s=0.2)
    _feed(asm, dgrams, t=10.0)
    asm.poll(10.1)
    assert asm.ready == []
    asm.poll(10.25)
    assert len(asm.ready) == 1 and asm.ready[0].finished_by == "timeout"
    assert asm.ready[0].missing_bytes == 1456


def test_a_frame_lost_entirely_still_comes_out_empty():
    fb = 1000  # smaller than a payload: frame 3 lies inside packets 3-4
    data = _stream(fb, 8)
    dgrams = _datagrams(data)
    kept = [d for i, d in enumerate(dgrams) if i not in (2,)]  # bytes 2912..4367: frame 3 whole
    asm = FrameAssembler(fb, reorder_bytes=0)
    _feed(asm, kept)
    asm.flush()
    assert [f.index for f in asm.ready] == list(range(8))
    empty = [f.index for f in asm.ready if f.received_bytes == 0]
    assert empty == [3]
    assert {f.index for f in asm.ready if not f.complete} == {2, 3, 4}
    assert asm.stats.frames_empty == 1


def test_resync_when_the_board_restarts():
    fb = 1456 * 3
    data = _stream(fb, 40)
    dgrams = _datagrams(data)
    asm = FrameAssembler(fb, resync_packets=16)
    _feed(asm, dgrams)  # 40 frames
    for k, d in enumerate(dgrams[:60]):  # restart from seq 1, byte count 0, 1 ms apart
        asm.add(d, len(d), 1.0 + k * 1e-3)
    asm.flush()
    assert asm.stats.resyncs == 1
    # the restarted stream's packets agree: once 16 of them have spanned 20 ms (confirm_s)
    # it takes over, and they are all placed (none lost, none a duplicate): the stream
    # restarts at frame 0
    assert asm.stats.duplicates == 0 and asm.stats.packets == 120 + 60
    assert [f.index for f in asm.ready] == list(range(40)) + list(range(20))
    assert all(f.complete for f in asm.ready)


def test_a_run_of_random_garbage_does_not_resync():
    fb = 1456 * 3
    data = _stream(fb, 4)
    dgrams = _datagrams(data)
    rnd = random.Random(0)
    junk = [
        build_datagram(rnd.getrandbits(32), 2 * rnd.getrandbits(40) + 10**9, bytes(1456))
        for _ in range(500)
    ]
    asm = FrameAssembler(fb, resync_packets=16)
    _feed(asm, dgrams[:6] + junk + dgrams[6:])
    asm.flush()
    assert asm.stats.resyncs == 0 and asm.stats.garbage == 500
    assert [f.complete for f in asm.ready] == [True] * 4


def test_joining_a_running_stream_starts_at_its_frame():
    fb = 1456 * 2
    data = _stream(fb, 100)
    dgrams = _datagrams(data)
    asm = FrameAssembler(fb)
    _feed(asm, dgrams[101:])  # join mid-frame 50 (sequence numbers > 64)
    asm.flush()
    assert [f.index for f in asm.ready] == list(range(50, 100))
    assert not asm.ready[0].complete and all(f.complete for f in asm.ready[1:])


@settings(max_examples=40, deadline=None)
@given(
    frame_bytes=st.integers(200, 20_000).map(lambda x: 2 * x),
    n_frames=st.integers(2, 8),
    seed=st.integers(0, 10_000),
)
def test_random_loss_reordering_duplicates_property(frame_bytes, n_frames, seed):
    """Exactly the frames that lost bytes are incomplete; the rest are byte-exact."""
    data = _stream(frame_bytes, n_frames, seed)
    dgrams = _datagrams(data)
    rnd = random.Random(seed)
    lost = {i for i in range(len(dgrams)) if rnd.random() < 0.05}
    stream = [(i, d) for i, d in enumerate(dgrams) if i not in lost]
    for k in range(len(stream) - 3):  # ~5 % moved by up to 3 places
        if rnd.random() < 0.05:
            j = k + rnd.randint(1, 3)
            stream[k], stream[j] = stream[j], stream[k]
    stream += [stream[rnd.randrange(len(stream))] for _ in range(2)] if stream else []
    asm = FrameAssembler(frame_bytes, reorder_bytes=16 * 1456)
    _feed(asm, [d for _, d in stream])
    asm.flush()
    hit = set()
    for i in lost:
        start, stop = i * 1456, min((i + 1) * 1456, data.size)
        hit.update(range(start // frame_bytes, (stop - 1) // frame_bytes + 1))
    done = {f.index: f for f in asm.ready}
    if not stream:
        return
    first = min(done)
    assert sorted(done) == list(range(first, max(done) + 1))
    for index, f in done.items():
        assert f.complete == (index not in hit)
        if f.complete:
            sl = slice(index * frame_bytes, (index + 1) * frame_bytes)
            np.testing.assert_array_equal(f.data, data[sl])


def test_frames_lost_at_the_end_come_out_when_the_count_is_known():
    fb = 1456 * 2
    data = _stream(fb, 6)
    dgrams = _datagrams(data)[:8]  # frames 4 and 5 never come
    asm = FrameAssembler(fb, timeout_s=0.1, expected_frames=6)
    _feed(asm, dgrams, t=1.0)
    assert [f.index for f in asm.ready] == [0, 1, 2, 3]
    asm.poll(1.2)
    assert [f.index for f in asm.ready] == list(range(6))
    assert [f.received_bytes for f in asm.ready[4:]] == [0, 0]
    asm.poll(2.0)  # nothing more
    assert len(asm.ready) == 6
