"""What comes before (and between) the real stream: stray, stale and garbage datagrams.

A stray 4-byte datagram, a stale burst of a previous recording (byte counts far ahead or
behind), garbage: none of it starts or ends a session, takes over the frame numbering or
makes a frame. ``--idle-exit`` counts from the last data packet placed (from the start
while none came). ``stream``, ``record`` and the DCA1000 control socket listen on
127.0.0.1 unless told otherwise; ``replay --dest`` refuses addresses no board sends to.
"""

from __future__ import annotations

import hashlib
import inspect
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from mmphase.cli import main
from mmphase.live.assembler import FrameAssembler
from mmphase.live.control import DCA1000Client
from mmphase.live.emulator import StreamSender
from mmphase.live.loop import LiveStream, StreamOptions
from mmphase.live.session import LiveOptions
from mmphase.radar.config import example_config
from mmphase.radar.packets import PAYLOAD_BYTES, build_datagram, packetize

N_FRAMES = 5


@pytest.fixture(scope="module")
def config():
    """2 TX x 4 RX x 128 samples x 8 loops: 32 kB frames (22.5 payloads), 50 FPS."""
    return example_config(
        loops_per_frame=8, num_frames=N_FRAMES, frame_period_s=0.02, source="start-test"
    )


@pytest.fixture(scope="module")
def frames(config) -> list[np.ndarray]:
    rng = np.random.default_rng(11)
    return [rng.integers(-900, 900, config.frame_values, dtype=np.int16) for _ in range(N_FRAMES)]


def _datagrams(data: np.ndarray, first_seq: int = 1, first_count: int = 0) -> list[bytes]:
    return [
        build_datagram(seq, count, payload)
        for seq, count, payload in packetize(
            data.view(np.uint8), first_seq=first_seq, first_byte_count=first_count
        )
    ]


def _stale_burst(fb: int, packets: int, *, seq: int, frame: int) -> list[bytes]:
    """Consecutive packets of an older recording: its own bytes (all 0x55), sequence
    numbers from ``seq``, byte counts from ``frame`` x frame bytes."""
    old = np.full(packets * PAYLOAD_BYTES, 0x55, np.uint8)
    return _datagrams(old, seq, frame * fb)


def _send_later(address, datagrams: list[bytes], delay_s: float) -> threading.Thread:
    def run() -> None:
        time.sleep(delay_s)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            for d in datagrams:
                tx.sendto(d, address)

    thread = threading.Thread(target=run)
    thread.start()
    return thread


def _check_exact(out, frames) -> None:
    assert [f.index for f in out] == list(range(len(frames)))
    assert all(f.complete for f in out)
    for f in out:
        np.testing.assert_array_equal(f.values(), frames[f.index])


# -- the assembler: stale bursts --------------------------------------------------------


@pytest.mark.parametrize("where", ["ahead", "behind"])
def test_a_stale_burst_before_the_stream_is_dropped(config, frames, where):
    """A burst that agrees with itself (5 packets of an old recording, far ahead or far
    behind) comes first and anchors; the real stream that follows takes over and the
    burst is discarded: no frame of it comes out, not even an empty one."""
    fb = config.frame_bytes
    data = np.concatenate(frames)
    if where == "ahead":  # the real stream starts at RECORD_START, the burst is far ahead
        real = _datagrams(data)
        burst = _stale_burst(fb, 5, seq=90_000, frame=20_000)
        first = 0
    else:  # the real stream is joined at frame 1000, the burst is from long before
        real = _datagrams(data, 100_000, 1000 * fb)
        burst = _stale_burst(fb, 5, seq=5_000, frame=3)
        first = 1000
    asm = FrameAssembler(fb, expected_frames=0, timeout_s=0.05)
    t = 1.0
    for d in burst:  # a burst arrives at once
        asm.add(d, len(d), t)
        t += 1e-5
    asm.poll(t + 1.0)  # idle long past the timeout: the burst is not finished by it
    assert asm.ready == []
    t += 1.0
    for d in real:  # the board's stream lasts (1 ms per packet)
        t += 1e-3
        asm.add(d, len(d), t)
        asm.poll(t)
    asm.flush()
    assert [f.index - first for f in asm.ready] == list(range(N_FRAMES))
    assert all(f.complete for f in asm.ready)
    for f in asm.ready:
        np.testing.assert_array_equal(f.values(), frames[f.index - first])
    stats = asm.stats
    assert stats.packets == len(real) and stats.garbage == len(burst)
    assert stats.frames_empty == 0 and stats.resyncs == 0
    assert stats.discarded == stats.datagrams - stats.packets


def test_a_stale_burst_in_a_pause_of_the_stream_is_dropped(config, frames):
    """A burst longer than ``resync_packets`` in a pause of a confirmed stream does not
    displace it (a burst arrives at once; a restarted board's stream lasts): the burst is
    garbage, the stream goes on byte-exact."""
    fb = config.frame_bytes
    real = _datagrams(np.concatenate(frames))
    cut = 2 * fb // PAYLOAD_BYTES + 1  # in frame 2
    burst = _stale_burst(fb, 80, seq=70_000, frame=50_000)
    asm = FrameAssembler(fb, timeout_s=10.0)
    t = 1.0
    for d in real[:cut]:
        t += 1e-3
        asm.add(d, len(d), t)
    for d in burst:
        t += 1e-6
        asm.add(d, len(d), t)
    for d in real[cut:]:
        t += 1e-3
        asm.add(d, len(d), t)
    asm.flush()
    _check_exact(asm.ready, frames)
    assert asm.stats.garbage == len(burst) and asm.stats.resyncs == 0


def test_a_rival_never_costs_more_than_its_window():
    """Random out-of-window datagrams are kept in a bounded window (no quadratic cost):
    20,000 of them take well under a second."""
    fb = 4 * PAYLOAD_BYTES
    real = _datagrams(np.zeros(3 * fb // 2, np.int16))
    rng = np.random.default_rng(1)
    junk = [
        build_datagram(int(s), 2 * int(c) + 10**10, bytes(PAYLOAD_BYTES))
        for s, c in zip(
            rng.integers(0, 2**32, 20_000), rng.integers(0, 2**40, 20_000), strict=False
        )
    ]
    asm = FrameAssembler(fb)
    t0 = time.perf_counter()
    for d in junk:  # before the anchor
        asm.add(d, len(d), 0.0)
    for d in real[:4] + junk + real[4:]:  # and after it
        asm.add(d, len(d), 0.0)
    asm.flush()
    assert time.perf_counter() - t0 < 2.0
    assert asm.stats.garbage == 2 * len(junk) and asm.stats.resyncs == 0
    assert [f.complete for f in asm.ready] == [True] * 3


# -- the live stream: stray datagrams and --idle-exit ------------------------------------


def _live(config, frames, before: list[bytes], delay_s: float, idle_exit_s: float):
    """Frames of a LiveStream fed ``before`` at once, then the real stream after
    ``delay_s``; and the elapsed time."""
    options = StreamOptions(timeout_s=0.2, queue_size=N_FRAMES + 2)
    with LiveStream(config, "127.0.0.1", 0, options, warn=lambda m: None) as stream:
        stream.start()
        t0 = time.perf_counter()
        stray = _send_later(stream.address, before, 0.0)
        sender = StreamSender.for_config(
            lambda i: frames[i], len(frames), config, stream.address, rate=4.0
        )

        def later() -> None:
            time.sleep(delay_s)
            sender.run()

        thread = threading.Thread(target=later)
        thread.start()
        try:
            out = list(stream.frames(idle_exit_s=idle_exit_s))
        finally:
            thread.join()
            stray.join()
        return out, stream.stats(), time.perf_counter() - t0


def test_a_stray_datagram_neither_ends_nor_starts_an_idle_exit_session(config, frames):
    """A 4-byte datagram comes first; the stream 0.4 s later: with --idle-exit 0.8 every
    frame comes out byte-exact, and the stray is counted as garbage."""
    out, stats, elapsed = _live(config, frames, [b"\x01\x02\x03\x04"], 0.4, 0.8)
    _check_exact(out, frames)
    assert stats["garbage"] == 1 and stats["packets"] > 0
    assert elapsed >= 0.4 + 0.8  # the idle time counted from the last packet


def test_garbage_alone_ends_an_idle_exit_session_counted_from_the_start(config, frames):
    """Nothing but garbage (short, wrong-size and odd datagrams): the session ends
    --idle-exit after the start, not after the last datagram, with no frame."""
    garbage = [b"x" * n for n in (1, 4, 11, 700, 3000)] + [b"\x01" * 1467]
    options = StreamOptions(timeout_s=0.1)
    with LiveStream(config, "127.0.0.1", 0, options, warn=lambda m: None) as stream:
        stream.start()
        t0 = time.perf_counter()
        # keep sending garbage past the idle limit: it must not keep the session alive
        sender = _send_later(stream.address, garbage * 3, 0.2)
        out = list(stream.frames(idle_exit_s=0.5))
        elapsed = time.perf_counter() - t0
        sender.join()
        stats = stream.stats()
    assert out == []
    assert 0.5 <= elapsed < 2.0
    # the repeated 700-byte datagram has one header: its repeats count as duplicates
    assert stats["packets"] == 0 and stats["discarded"] == stats["datagrams"] == 3 * len(garbage)


def test_a_stale_burst_before_the_live_stream_takes_nothing_over(config, frames):
    fb = config.frame_bytes
    burst = _stale_burst(fb, 6, seq=123_456, frame=40_000)
    out, stats, _ = _live(config, frames, [b"\x00" * 4, *burst], 0.3, 0.6)
    _check_exact(out, frames)
    assert stats["garbage"] == 1 + len(burst) and stats["frames_empty"] == 0


def test_a_lone_stale_burst_makes_no_frame_and_does_not_hold_the_session(config, frames):
    """A full frame's worth of stale packets (seq 777.., frame 300) and nothing after it:
    it never gets confirmed, so --idle-exit counts from the start and the burst is
    dropped as garbage at the end: no frame of stale bytes comes out."""
    fb = config.frame_bytes
    burst = _datagrams(frames[0], 777, 300 * fb)
    options = StreamOptions(timeout_s=0.1)
    with LiveStream(config, "127.0.0.1", 0, options, warn=lambda m: None) as stream:
        stream.start()
        t0 = time.perf_counter()
        _send_later(stream.address, burst, 0.3).join()
        out = list(stream.frames(idle_exit_s=0.6))
        elapsed = time.perf_counter() - t0
        stats = stream.stats()
    assert out == []
    assert 0.6 <= elapsed < 0.3 + 0.6  # not 0.6 s after the burst
    assert stats["packets"] == 0 and stats["garbage"] == len(burst)


def test_a_one_frame_recording_start_comes_out_at_the_idle_exit(config, frames):
    """One frame from RECORD_START (sequence 1, byte count 0) is the board's stream
    however short: it comes out, byte-exact (and, the config saying 5 frames, the 4
    that never came come out empty once the stream has been idle for the timeout)."""
    options = StreamOptions(timeout_s=0.1, queue_size=N_FRAMES)
    with LiveStream(config, "127.0.0.1", 0, options, warn=lambda m: None) as stream:
        stream.start()
        _send_later(stream.address, _datagrams(frames[0]), 0.0).join()
        out = list(stream.frames(idle_exit_s=0.4))
    _check_exact(out[:1], frames[:1])
    assert [f.index for f in out] == list(range(N_FRAMES))
    assert [f.received_bytes for f in out[1:]] == [0] * (N_FRAMES - 1)


# -- where the live commands listen ----------------------------------------------------


def test_the_live_path_listens_on_loopback_by_default(config):
    with LiveStream(config, port=0, warn=lambda m: None) as stream:
        assert stream.address[0] == "127.0.0.1"
    assert LiveOptions().host == "127.0.0.1"
    bind = inspect.signature(DCA1000Client).parameters["bind"].default
    assert bind[0] == "127.0.0.1"


def _workspace_hashes(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def _one_error_line(capsys, command: str, *words: str) -> str:
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"mmphase {command}: error: "), err
    assert "Traceback" not in err
    for w in words:
        assert w in lines[0], err
    return lines[0]


@pytest.fixture
def workspace(tmp_path, config, frames) -> Path:
    from mmphase.radar.config_writers import to_sdk_cfg

    (tmp_path / "radar.cfg").write_text(to_sdk_cfg(config))
    (tmp_path / "adc_data.bin").write_bytes(np.concatenate(frames).tobytes())
    return tmp_path


@pytest.mark.parametrize("command", ["stream", "record"])
def test_control_of_a_real_board_needs_a_host_on_its_subnet(workspace, capsys, command):
    before = _workspace_hashes(workspace)
    argv = [command] + ([str(workspace / "rec")] if command == "record" else [])
    argv += ["--config", str(workspace / "radar.cfg"), "--control", "--data-port", "0"]
    assert main(argv) == 2
    _one_error_line(capsys, command, "192.168.33.180", "192.168.33.30", "--host")
    assert _workspace_hashes(workspace) == before


@pytest.mark.parametrize(
    ("dest", "words"),
    [
        ("255.255.255.255:4098", "broadcast"),
        ("192.168.33.255:4098", "broadcast"),  # the DCA1000 subnet's, wherever we are
        ("224.0.0.1:4098", "multicast"),
        ("0.0.0.0:4098", "unspecified"),
        ("240.0.0.1:4098", "reserved"),
        ("127.255.255.255:4098", "cannot send there"),  # loopback's broadcast: refused
    ],
)
def test_replay_to_an_address_no_board_sends_to_is_one_line(workspace, capsys, dest, words):
    before = _workspace_hashes(workspace)
    argv = ["replay", str(workspace / "adc_data.bin"), "--config", str(workspace / "radar.cfg")]
    assert main([*argv, "--dest", dest, "--rate", "0"]) == 2
    _one_error_line(capsys, "replay", "--dest", dest, words)
    assert _workspace_hashes(workspace) == before
