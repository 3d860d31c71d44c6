"""DART HDF5 packet files, written in the documented layout (mmphase.io.datasets.writers)."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("h5py")

from mmphase.cli import main
from mmphase.errors import DataError
from mmphase.io.datasets.hdf5 import PacketFrames, read_packets
from mmphase.io.datasets.writers import write_dart_packets
from mmphase.io.tables import read_estimates
from mmphase.radar.load import load_config

T0 = 1_680_000_000.0


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    from mmphase.sim import SpeedProfile, make_scenario, reflectors_at, simulate

    d = tmp_path_factory.mktemp("rec")
    scene = reflectors_at([1.5, 2.4, 3.3], azimuths_deg=[-20, 10, 25])
    sc = make_scenario("3tx-64loops", scene, speed=SpeedProfile.ramp(0.1, 0.3, 1.0), frames=6)
    simulate(sc, d, seed=3)
    est = d / "est.csv"
    assert main(["estimate", str(d), "-q", "--out", str(est)]) == 0
    stream = np.fromfile(d / "adc_data.bin", dtype="<i2")
    return d, load_config(d / "radar.cfg"), stream, read_estimates(est)


def _times(stream, config, packet_values=728):
    n = -(-stream.size // packet_values)
    # packets arrive evenly over each frame period
    per_frame = config.frame_values / packet_values
    return T0 + np.arange(n) / per_frame * config.frame_period_s


@pytest.mark.parametrize("compound", [False, True])
def test_packets_convert_to_the_same_recording(recording, tmp_path, compound):
    d, config, stream, est = recording
    h5 = tmp_path / "radar.h5"
    write_dart_packets(h5, stream, _times(stream, config), group="radar", compound=compound)
    out = tmp_path / "conv"
    cfg = str(d / "radar.cfg")
    assert main(["dataset", "hdf5", str(h5), "--config", cfg, "--out", str(out), "-q"]) == 0
    # whole packets only: the last frame is cut unless the stream ends on a packet
    n_whole = (stream.size // 728) * 728 // config.frame_values
    got = np.fromfile(out / "adc_data.bin", dtype="<i2")
    assert np.array_equal(got, stream[: n_whole * config.frame_values])
    e = tmp_path / "e.csv"
    assert main(["estimate", str(out), "-q", "--out", str(e)]) == 0
    v = read_estimates(e)["velocity_mps"]
    assert np.array_equal(v, est["velocity_mps"][:n_whole])
    meta = json.loads((out / "dataset.json").read_text())
    assert meta["incomplete_frames"] == [] and meta["frames"] == n_whole


def test_recording_starting_mid_frame_with_a_lost_packet(recording, tmp_path):
    _, config, stream, _ = recording
    fv = config.frame_values
    first = 200  # the recording starts inside frame 0
    lost = (2 * fv) // 728 + 5  # a packet inside frame 2
    times = _times(stream, config)
    h5 = tmp_path / "radar.h5"
    write_dart_packets(h5, stream, times, first_packet=first, drop=[lost])
    frames = PacketFrames(read_packets(h5), config)
    # frame 0 of the packets is the first whole one: frame 1 of the capture
    assert first * 728 > 0 and first * 728 < fv
    values = list(frames.frames())
    assert np.array_equal(values[0], stream[fv : 2 * fv])
    assert frames.incomplete == [1]  # capture frame 2
    hole = lost * 728 - 2 * fv
    assert np.all(values[1][hole : hole + 728] == 0)
    assert np.array_equal(values[2], stream[3 * fv : 4 * fv])
    # a frame's time: its first packet's
    assert frames.stamps_s[0] == times[fv // 728]


def test_bad_packet_files(tmp_path):
    import h5py

    (tmp_path / "x.h5").write_bytes(b"junk")
    with pytest.raises(DataError, match="not a readable HDF5"):
        read_packets(tmp_path / "x.h5")
    with h5py.File(tmp_path / "y.h5", "w") as f:
        f.create_dataset("packet_data", data=np.zeros((3, 4), np.int16))
    with pytest.raises(DataError, match="no packet arrays"):
        read_packets(tmp_path / "y.h5")
    with pytest.raises(DataError, match="not found"):
        read_packets(tmp_path / "none.h5")
