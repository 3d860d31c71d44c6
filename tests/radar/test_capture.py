"""Raw ADC capture reading (mmphase.radar.capture) and writing (mmphase.radar.capture_writer)."""

from __future__ import annotations

import random
import tempfile
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mmphase.errors import CaptureError
from mmphase.radar import capture as capture_module
from mmphase.radar.capture import decode_frame, looks_like_packet_headers, open_capture
from mmphase.radar.capture_writer import encode_frame, packet_records, write_capture
from mmphase.radar.config import LaneLayout, RadarConfig, example_config
from mmphase.radar.load import load_config
from mmphase.radar.packets import RECORD_HEADER_BYTES


def make_config(**changes) -> RadarConfig:
    fields = dict(
        num_samples=4, rx_mask=0b0001, chirp_tx_masks=(1,), loops_per_frame=1, source="test.cfg"
    )
    fields.update(changes)
    return example_config(**fields)


def random_cube(config: RadarConfig, rng: np.random.Generator) -> np.ndarray:
    half = 1 << (config.adc_bits - 1)
    shape = config.cube_shape
    re = rng.integers(-half, half, shape)
    if not config.is_complex:
        return re.astype(np.complex64)
    return (re + 1j * rng.integers(-half, half, shape)).astype(np.complex64)


# ====================================================================== hand-built layouts
def test_two_lane_i_first_element_by_element():
    cfg = make_config()  # 1 TX, 1 RX, 4 samples
    values = np.array([1, 2, 3, 4, 5, 6, 7, 8], dtype=np.int16)  # [A0 A1 B0 B1] x 2
    cube = decode_frame(values, cfg)
    assert cube.dtype == np.complex64 and cube.shape == (1, 1, 1, 4)
    # sample 2k = A0 + jB0, sample 2k+1 = A1 + jB1
    assert cube[0, 0, 0].tolist() == [1 + 3j, 2 + 4j, 5 + 7j, 6 + 8j]


def test_two_lane_q_first():
    cfg = make_config(iq_swap=True)
    values = np.array([1, 2, 3, 4, 5, 6, 7, 8], dtype=np.int16)  # [Q0 Q1 I0 I1] x 2
    assert decode_frame(values, cfg)[0, 0, 0].tolist() == [3 + 1j, 4 + 2j, 7 + 5j, 8 + 6j]


def test_two_lane_rx_blocks_and_tx_order():
    # 2 loops, chirps TX2 then TX0, RX1 and RX3, 4 samples: value = 1000 loop + 100 slot
    # + 10 rx-block + position in the block
    cfg = make_config(rx_mask=0b1010, chirp_tx_masks=(4, 1), loops_per_frame=2)
    assert cfg.tx_order == (2, 0) and cfg.tx_indices == (0, 2) and cfg.tx_slots == (1, 0)
    values = np.array(
        [
            1000 * loop + 100 * slot + 10 * rx + pos
            for loop in range(2)
            for slot in range(2)
            for rx in range(2)
            for pos in range(8)
        ],
        dtype=np.int16,
    )
    cube = decode_frame(values, cfg)
    for loop in range(2):
        for tx, slot in ((0, 1), (1, 0)):  # tx axis: TX0 (fired second), TX2 (first)
            for rx in range(2):
                base = 1000 * loop + 100 * slot + 10 * rx
                expect = [base + 0 + 1j * (base + 2), base + 1 + 1j * (base + 3)]
                expect += [base + 4 + 1j * (base + 6), base + 5 + 1j * (base + 7)]
                assert cube[loop, tx, rx].tolist() == expect


def test_two_lane_real():
    cfg = make_config(is_complex=False, rx_mask=0b11, num_samples=3)
    values = np.arange(6, dtype=np.int16)  # RX0 block [0 1 2], RX1 block [3 4 5]
    cube = decode_frame(values, cfg)
    assert cube[0, 0].tolist() == [[0, 1, 2], [3, 4, 5]]
    assert not cube.imag.any()


def test_four_lane_interleave():
    # 3 enabled RX (mask 0b1011: RX0, RX1, RX3), 2 samples, complex: per sample
    # [I_rx0 I_rx1 I_rx3 Q_rx0 Q_rx1 Q_rx3]
    cfg = make_config(layout=LaneLayout.FOUR_LANE, rx_mask=0b1011, num_samples=2)
    values = np.array([10, 20, 30, 11, 21, 31, 12, 22, 32, 13, 23, 33], dtype=np.int16)
    cube = decode_frame(values, cfg)
    assert cube.shape == (1, 1, 3, 2)
    assert cube[0, 0].tolist() == [[10 + 11j, 12 + 13j], [20 + 21j, 22 + 23j], [30 + 31j, 32 + 33j]]
    swapped = decode_frame(values, cfg.replace(iq_swap=True))
    assert swapped[0, 0, 1].tolist() == [21 + 20j, 23 + 22j]


def test_four_lane_real_and_tx_order():
    cfg = make_config(
        layout=LaneLayout.FOUR_LANE,
        is_complex=False,
        rx_mask=0b1111,
        num_samples=2,
        chirp_tx_masks=(2, 1),
    )
    # slot 0 (TX1): samples [rx0..rx3] = [0 1 2 3], [4 5 6 7]; slot 1 (TX0): +100
    values = np.concatenate([np.arange(8), 100 + np.arange(8)]).astype(np.int16)
    cube = decode_frame(values, cfg)
    assert cube[0, 0].real.tolist() == [[100, 104], [101, 105], [102, 106], [103, 107]]
    assert cube[0, 1].real.tolist() == [[0, 4], [1, 5], [2, 6], [3, 7]]


@pytest.mark.parametrize("iq_swap", [False, True])
@pytest.mark.parametrize("order", [(1,), (1, 4), (4, 2, 1)])
def test_fast_path_matches_strided_path(monkeypatch, iq_swap, order):
    cfg = make_config(
        num_samples=16, rx_mask=0b1101, chirp_tx_masks=order, loops_per_frame=3, iq_swap=iq_swap
    )
    values = np.random.default_rng(1).integers(-32768, 32768, cfg.frame_values).astype(np.int16)
    fast = decode_frame(values, cfg)
    monkeypatch.setattr(capture_module, "_LITTLE_ENDIAN", False)
    slow = decode_frame(values, cfg)
    assert np.array_equal(fast, slow)


def test_decode_accepts_bytes_and_checks_size():
    cfg = make_config()
    values = np.array([1, 2, 3, 4, 5, 6, 7, 8], dtype="<i2")
    as_bytes = np.frombuffer(values.tobytes(), dtype=np.uint8)
    assert np.array_equal(decode_frame(as_bytes, cfg), decode_frame(values, cfg))
    with pytest.raises(CaptureError, match=r"8 int16 values \(16 bytes\), got 6"):
        decode_frame(values[:6], cfg)
    assert np.array_equal(decode_frame(values.astype(">i2"), cfg), decode_frame(values, cfg))
    with pytest.raises(TypeError):
        decode_frame(values.astype(np.float32), cfg)


@pytest.mark.parametrize("layout", list(LaneLayout))
def test_decode_strided_view(layout):
    cfg = make_config(num_samples=8, rx_mask=0b11, chirp_tx_masks=(2, 1), layout=layout)
    values = np.arange(2 * cfg.frame_values, dtype=np.int16)
    strided = values[::2]
    assert not strided.flags.contiguous
    assert np.array_equal(decode_frame(strided, cfg), decode_frame(strided.copy(), cfg))


def test_decode_check_range():
    cfg = make_config(adc_bits=12)
    ok = np.array([-2048, 2047, 0, 0, 0, 0, 0, 0], dtype=np.int16)
    decode_frame(ok, cfg, check_range=True)
    with pytest.raises(CaptureError, match=r"exceed the 12-bit range -2048\.\.2047"):
        decode_frame(ok * 2, cfg, check_range=True)


def test_encode_rounds_and_clips():
    cfg = make_config(adc_bits=14)
    cube = np.array([[[[1.4 - 2.6j, 9000 - 9000j, -8192.4 + 8191.4j, 0.5 + 1.5j]]]])
    back = decode_frame(encode_frame(cube, cfg), cfg)
    assert back[0, 0, 0].tolist() == [1 - 3j, 8191 - 8192j, -8192 + 8191j, 0 + 2j]


# ====================================================================== round trip
@st.composite
def small_configs(draw) -> RadarConfig:
    n_tx = draw(st.integers(1, 3))
    order = draw(st.permutations([0, 1, 2]))[:n_tx]
    is_complex = draw(st.booleans())
    layout = draw(st.sampled_from(list(LaneLayout)))
    return make_config(
        num_samples=2 * draw(st.integers(8, 24)),
        rx_mask=draw(st.integers(1, 15)),
        chirp_tx_masks=tuple(1 << t for t in order),
        loops_per_frame=draw(st.integers(1, 6)),
        adc_bits=draw(st.sampled_from([12, 14, 16])),
        is_complex=is_complex,
        iq_swap=draw(st.booleans()),
        layout=layout,
    )


@settings(
    max_examples=120,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(
    cfg=small_configs(),
    n_frames=st.integers(1, 4),
    split=st.one_of(st.none(), st.integers(1, 10_000)),  # odd splits too
    headers=st.booleans(),
    seed=st.integers(0, 2**32 - 1),
)
def test_round_trip_bit_exact(cfg, n_frames, split, headers, seed):
    rng = np.random.default_rng(seed)
    cubes = [random_cube(cfg, rng) for _ in range(n_frames)]
    with tempfile.TemporaryDirectory() as tmp:
        paths = write_capture(
            Path(tmp) / "rec_Raw_0.bin",
            cubes,
            cfg,
            split_bytes=split,
            packet_headers=headers,
            payload_bytes=1456,
        )
        assert paths[0].name == "rec_Raw_0.bin"
        with open_capture(paths[0], cfg, packet_headers="auto" if headers else False) as cap:
            assert cap.paths == paths
            assert cap.packet_headers is headers
            assert len(cap) == n_frames and cap.dropped_bytes == 0
            assert cap.warnings == []
            for i, cube in enumerate(cap):
                assert np.array_equal(cube, cubes[i])
                assert np.array_equal(cap.raw_frame(i), encode_frame(cubes[i], cfg))


# ====================================================================== files
def test_raw_frame_is_a_memory_map_view(tmp_path, tiny_config):
    rng = np.random.default_rng(0)
    cubes = [random_cube(tiny_config, rng) for _ in range(3)]
    (path,) = write_capture(tmp_path / "adc_data.bin", cubes, tiny_config)
    assert path.stat().st_size == 3 * tiny_config.frame_bytes
    cap = open_capture(path, tiny_config)
    raw = cap.raw_frame(1)
    assert not raw.flags.owndata and not raw.flags.writeable  # no copy, read-only map
    assert np.array_equal(cap.frame(-1), cubes[2])
    assert [np.array_equal(c, cubes[i + 1]) for i, c in enumerate(cap.iter_frames(1, 99))] == [
        True,
        True,
    ]
    with pytest.raises(IndexError, match="frame 3 out of range: the capture has 3"):
        cap.frame(3)
    cap.close()
    assert np.array_equal(decode_frame(raw, tiny_config), cubes[1])  # views stay valid


@pytest.mark.parametrize("headers", [False, True])
def test_peak_memory_independent_of_length(tmp_path, headers):
    cfg = make_config(num_samples=256, rx_mask=0b1111, chirp_tx_masks=(1, 4, 2), loops_per_frame=8)
    frame = np.random.default_rng(7).integers(-512, 512, cfg.frame_values).astype(np.int16)
    cube_bytes = 8 * cfg.frame_values // 2  # complex64 cube
    peaks = []
    for n_frames in (4, 40):
        (path,) = write_capture(
            tmp_path / f"{n_frames}.bin", [frame] * n_frames, cfg, packet_headers=headers
        )
        tracemalloc.start()
        with open_capture(path, cfg, packet_headers=headers) as cap:
            total = sum(float(np.abs(cube[0, 0, 0, 0])) for cube in cap)
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
        assert total == pytest.approx(n_frames * abs(455 + 188j), rel=1e-6)
        assert decode_frame(frame, cfg)[0, 0, 0, 0] == 455 + 188j
    assert peaks[1] < 6 * cube_bytes  # a few frames at most (40-frame file: 40 cubes)
    assert peaks[1] < 1.5 * peaks[0] + 64 * 1024


def test_more_frames_than_configured(tmp_path, tiny_config):
    cfg = tiny_config.replace(num_frames=2)
    (path,) = write_capture(tmp_path / "a.bin", [np.zeros(cfg.frame_values, np.int16)] * 3, cfg)
    cap = open_capture(path, cfg)
    assert len(cap) == 3
    assert cap.warnings == [
        f"{path}: holds 3 frames but tiny_config configures 2: is it the right config?"
    ]


def test_series_with_frame_straddling_files(tmp_path, tiny_config):
    rng = np.random.default_rng(1)
    cubes = [random_cube(tiny_config, rng) for _ in range(5)]
    fb = tiny_config.frame_bytes
    split = fb + fb // 2 + 2  # every file boundary cuts a frame
    paths = write_capture(tmp_path / "adc_data.bin", cubes, tiny_config, split_bytes=split)
    assert [p.name for p in paths] == [f"adc_data_Raw_{i}.bin" for i in range(4)]
    assert [p.stat().st_size for p in paths] == [split] * 3 + [5 * fb - 3 * split]
    for source in (paths[0], paths, [str(p) for p in paths]):
        cap = open_capture(source, tiny_config)
        assert cap.paths == paths and len(cap) == 5
        for i in range(5):
            assert np.array_equal(cap.frame(i), cubes[i])
    # a _Raw_1 path alone is just that file
    assert open_capture(paths[1], tiny_config).paths == [paths[1]]


def test_partial_tail_dropped_with_warning(tmp_path, tiny_config):
    rng = np.random.default_rng(2)
    cubes = [random_cube(tiny_config, rng) for _ in range(2)]
    path = tmp_path / "cut.bin"
    data = b"".join(encode_frame(c, tiny_config).tobytes() for c in cubes)
    path.write_bytes(data + data[:102])
    cap = open_capture(path, tiny_config)
    assert len(cap) == 2 and cap.dropped_bytes == 102
    assert len(cap.warnings) == 1
    assert "dropped a partial trailing frame of 102 bytes" in cap.warnings[0]
    assert str(path) in cap.warnings[0]
    assert np.array_equal(cap.frame(1), cubes[1])


def test_too_short_error_text(tmp_path, tiny_config):
    path = tmp_path / "short.bin"
    path.write_bytes(b"\0" * (tiny_config.frame_bytes - 2))
    with pytest.raises(CaptureError) as info:
        open_capture(path, tiny_config)
    text = str(info.value)
    assert str(path) in text
    assert f"{tiny_config.frame_bytes - 2} bytes, less than one frame of 1024 bytes" in text
    assert "4 loops x 2 chirps x 2 RX x 16 samples x 4 bytes" in text
    assert "tiny_config" in text  # the config source
    empty = tmp_path / "empty.bin"
    empty.write_bytes(b"")
    with pytest.raises(CaptureError, match="0 bytes, less than one frame"):
        open_capture(empty, tiny_config)


def test_missing_file_named(tmp_path, tiny_config):
    with pytest.raises(CaptureError, match=r"nothere\.bin: capture file not found"):
        open_capture(tmp_path / "nothere.bin", tiny_config)
    good = tmp_path / "a.bin"
    good.write_bytes(b"\0" * tiny_config.frame_bytes)
    with pytest.raises(CaptureError, match=r"b\.bin: capture file not found"):
        open_capture([good, tmp_path / "b.bin"], tiny_config)
    with pytest.raises(CaptureError, match="not a file"):
        open_capture(tmp_path, tiny_config)


def test_out_of_range_values_warned(tmp_path):
    cfg = make_config(adc_bits=12)
    path = tmp_path / "a.bin"
    path.write_bytes(np.array([4000, 0, 0, 0, 0, 0, 0, 0], dtype="<i2").tobytes())
    cap = open_capture(path, cfg)
    assert any("outside the 12-bit range -2048..2047" in w for w in cap.warnings)


# ====================================================================== packet headers
def _records(cfg: RadarConfig, cubes, payload: int) -> tuple[list[bytes], bytes]:
    data = b"".join(encode_frame(c, cfg).tobytes() for c in cubes)
    return list(packet_records(data, payload)), data


def test_packet_record_layout(tiny_config):
    records, data = _records(tiny_config, [np.zeros(tiny_config.cube_shape)], 100)
    first, second = records[0], records[1]
    assert first[:4] == (1).to_bytes(4, "little") and second[:4] == (2).to_bytes(4, "little")
    assert first[4:8] == (100).to_bytes(4, "little")
    assert first[8:14] == b"\0" * 6 and second[8:14] == (100).to_bytes(6, "little")
    assert len(records) == -(-len(data) // 100) and len(records[-1]) == 14 + len(data) % 100
    assert looks_like_packet_headers(first[:RECORD_HEADER_BYTES])
    assert not looks_like_packet_headers(data[:14])
    assert not looks_like_packet_headers(first[:10])


def test_packet_headers_shuffled_missing_duplicate(tmp_path, tiny_config):
    rng = np.random.default_rng(3)
    cubes = [random_cube(tiny_config, rng) for _ in range(3)]
    payload = 96
    records, data = _records(tiny_config, cubes, payload)
    assert len(records) == 32  # 3 x 1024 bytes / 96
    lost = 13  # record 13 covers bytes 1248..1343: inside frame 1
    kept = [r for i, r in enumerate(records) if i != lost]
    kept.append(records[5])  # a duplicate
    random.Random(4).shuffle(kept)
    kept.remove(records[0])  # keep the first record first so "auto" can detect headers
    kept.insert(0, records[0])
    path = tmp_path / "adc_data_Raw_0.bin"
    path.write_bytes(b"".join(kept))
    for mode in (True, "auto"):
        cap = open_capture(path, tiny_config, packet_headers=mode)
        assert cap.packet_headers
        assert cap.packets.n_records == 32 and cap.packets.n_duplicates == 1
        assert cap.packets.hole_start.tolist() == [lost * payload]
        assert cap.packets.hole_length.tolist() == [payload]
        assert len(cap) == 3 and cap.dropped_bytes == 0
        assert [cap.missing_bytes(i) for i in range(3)] == [0, payload, 0]
        assert [cap.frame_complete(i) for i in range(3)] == [True, False, True]
        text = " | ".join(cap.warnings)
        assert "96 bytes missing in 1 gap(s)" in text
        assert "1 duplicate record(s) ignored" in text
        assert "1 incomplete frame(s): 1" in text
        expect = bytearray(data)
        expect[lost * payload : (lost + 1) * payload] = bytes(payload)
        got = b"".join(cap.raw_frame(i).tobytes() for i in range(3))
        assert got == bytes(expect)
        assert np.array_equal(cap.frame(0), cubes[0]) and np.array_equal(cap.frame(2), cubes[2])
    # without the option the headers are read as samples: the size no longer fits
    plain = open_capture(path, tiny_config, packet_headers=False)
    assert not plain.packet_headers
    assert plain.total_bytes == len(b"".join(kept))
    assert plain.dropped_bytes == plain.total_bytes - 3 * tiny_config.frame_bytes


def test_packet_headers_auto_on_headerless(tmp_path, tiny_config):
    rng = np.random.default_rng(5)
    cube = random_cube(tiny_config, rng)
    (path,) = write_capture(tmp_path / "adc_data.bin", [cube], tiny_config)
    cap = open_capture(path, tiny_config, packet_headers="auto")
    assert not cap.packet_headers and np.array_equal(cap.frame(0), cube)
    with pytest.raises(ValueError, match="packet_headers"):
        open_capture(path, tiny_config, packet_headers="yes")


def test_packet_headers_split_files_and_truncated_record(tmp_path, tiny_config):
    rng = np.random.default_rng(6)
    cubes = [random_cube(tiny_config, rng) for _ in range(2)]
    paths = write_capture(
        tmp_path / "adc_data.bin",
        cubes,
        tiny_config,
        split_bytes=700,
        packet_headers=True,
        payload_bytes=256,
    )
    assert len(paths) > 1
    cap = open_capture(paths[0], tiny_config, packet_headers=True)
    assert len(cap) == 2 and cap.warnings == []
    assert np.array_equal(cap.frame(1), cubes[1])
    # cut the last file inside a payload: the record is kept in part, the frame tail lost
    last = paths[-1]
    last.write_bytes(last.read_bytes()[:-50])
    cap = open_capture(paths[0], tiny_config, packet_headers=True)
    assert len(cap) == 1 and cap.dropped_bytes == tiny_config.frame_bytes - 50
    assert any("last record truncated" in w for w in cap.warnings)


def test_not_packet_headers_error(tmp_path, tiny_config):
    path = tmp_path / "x.bin"
    path.write_bytes((1).to_bytes(4, "little") + (10**6).to_bytes(4, "little") + bytes(2000))
    with pytest.raises(CaptureError, match="not a packet-header capture"):
        open_capture(path, tiny_config, packet_headers=True)


# ====================================================================== the real capture
def _lower_half_fraction(cube: np.ndarray) -> float:
    centred = cube - cube.mean(axis=-1, keepdims=True)
    energy = (np.abs(np.fft.fft(centred, axis=-1)) ** 2).sum(axis=(0, 1, 2))
    half = energy.size // 2
    return float(energy[1:half].sum() / energy[1:].sum())


def test_real_capture(real_capture_dir):
    cfg = load_config(real_capture_dir / "adc_data.cfg")
    cap = open_capture(real_capture_dir / "adc_data.bin", cfg, packet_headers="auto")
    assert not cap.packet_headers
    assert len(cap) == 4 and cap.n_frames == 4
    assert cap.dropped_bytes == 12_942
    assert len(cap.warnings) == 1 and "12942 bytes" in cap.warnings[0]
    swapped = cfg.replace(iq_swap=True)
    for i, cube in enumerate(cap):
        assert cube.shape == (255, 2, 4, 128)
        assert _lower_half_fraction(cube) > 0.6  # I first: the scene in the lower half
        mirrored = decode_frame(cap.raw_frame(i), swapped)
        assert _lower_half_fraction(mirrored) < 0.4
        assert np.array_equal(mirrored, np.conj(cube) * 1j)  # Q + jI = j conj(I + jQ)


def test_a_capture_in_thousands_of_parts_holds_few_file_descriptors(tmp_path, tiny_config):
    """A 40-byte split of a capture: a thousand parts read without a descriptor each."""
    import os

    rng = np.random.default_rng(3)
    cubes = [random_cube(tiny_config, rng) for _ in range(40)]
    paths = write_capture(tmp_path / "rec_Raw_0.bin", cubes, tiny_config, split_bytes=40)
    assert len(paths) > 1000
    fds = len(os.listdir("/proc/self/fd")) if os.path.isdir("/proc/self/fd") else None
    with open_capture(paths[0], tiny_config) as cap:
        if fds is not None:
            assert len(os.listdir("/proc/self/fd")) - fds < 16
        assert all(np.array_equal(cube, cubes[i]) for i, cube in enumerate(cap))
