"""ColoRadar reader on a run written in the documented layout by mmphase.io.datasets.writers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mmphase.cli import main
from mmphase.errors import DataError
from mmphase.io.datasets import coloradar
from mmphase.io.datasets.writers import write_coloradar_run
from mmphase.io.tables import read_estimates
from mmphase.radar.capture import open_capture
from mmphase.radar.load import load_config

T0 = 1_614_550_000.0  # absolute stamps, like the dataset's ROS times


@pytest.fixture(scope="module")
def sim_recording(tmp_path_factory):
    from mmphase.sim import SpeedProfile, make_scenario, reflectors_at, simulate

    d = tmp_path_factory.mktemp("rec")
    scene = reflectors_at([1.5, 2.4, 3.3, 4.5], azimuths_deg=[-20, 10, 25, -5])
    sc = make_scenario(
        "3tx-64loops", scene, speed=SpeedProfile.ramp(0.05, 0.3, 1.0), snr_db=25, frames=6
    )
    simulate(sc, d, seed=1)
    return d


def _yaw_q(yaw):
    return np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])


@pytest.fixture(scope="module")
def run(sim_recording, tmp_path_factory):
    config = load_config(sim_recording / "radar.cfg")
    with open_capture(sim_recording / "adc_data.bin", config) as cap:
        cubes = [cap.frame(i) for i in range(len(cap))]
    stamps = T0 + 0.25 + np.arange(len(cubes)) * config.frame_period_s
    # the base moves along world heading 30 deg at 0.2 + 0.1 t m/s, yaw fixed at 30 deg;
    # the radar sits 0.1 m ahead of it, turned 20 deg to the left
    t = T0 + np.arange(0, 3.0, 0.001)  # 1 ms poses: linear interpolation exact to 1e-6
    s = 0.2 * (t - T0) + 0.05 * (t - T0) ** 2
    heading = math.radians(30)
    pos = np.stack([s * math.cos(heading), s * math.sin(heading), np.full_like(s, 0.3)], 1)
    q = np.tile(_yaw_q(heading), (t.size, 1))
    root = tmp_path_factory.mktemp("coloradar")
    run_dir = write_coloradar_run(
        root, "hallway_run0", config, cubes, stamps, poses=(t, pos, q),
        base_to_radar=([0.1, 0.0, 0.05], _yaw_q(math.radians(20))),
    )  # fmt: skip
    return run_dir, config, stamps


def test_read_run_gives_the_waveform_and_frames(run, sim_recording):
    run_dir, config, stamps = run
    got = coloradar.read_run(run_dir)
    assert len(got) == config.num_frames or len(got) == len(stamps)
    c = got.config
    assert c.tx_order == config.tx_order and c.rx_mask == config.rx_mask
    assert c.slope_hz_per_s == config.slope_hz_per_s
    assert c.sample_rate_hz == config.sample_rate_hz
    assert c.wavelength_m == pytest.approx(config.wavelength_m, rel=1e-12)
    assert c.chirp_repeat_s == pytest.approx(config.chirp_repeat_s, rel=1e-12)
    assert c.frame_period_s == pytest.approx(config.frame_period_s, abs=1e-6)
    with open_capture(sim_recording / "adc_data.bin", config) as cap:
        assert np.array_equal(got.frame_cube(2), cap.frame(2))
    assert got.coupling.shape == (3, 4, config.num_samples)


def test_convert_then_estimate_and_truth(run, sim_recording, tmp_path):
    run_dir, config, stamps = run
    out = tmp_path / "converted"
    assert main(["dataset", "coloradar", str(run_dir), "--out", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    for name in ("adc_data.bin", "radar.cfg", "frame_times.csv", "groundtruth.tum", "truth.csv"):
        assert name in names
    # the very samples of the original recording, so the very same estimates
    assert (out / "adc_data.bin").read_bytes() == (sim_recording / "adc_data.bin").read_bytes()
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert main(["estimate", str(out), "-q", "--out", str(a)]) == 0
    assert main(["estimate", str(sim_recording), "-q", "--out", str(b)]) == 0
    ea, eb = read_estimates(a), read_estimates(b)
    assert np.allclose(ea["velocity_mps"], eb["velocity_mps"], rtol=0, atol=1e-12)
    # truth: speed along the base heading, seen by a radar turned 20 deg: v cos(20 deg)
    truth = np.genfromtxt(out / "truth.csv", delimiter=",", names=True)
    active = config.active_frame_time_s
    tau = stamps - T0 + active / 2  # mid-window, s since the poses began
    expect = (0.2 + 0.1 * tau) * math.cos(math.radians(20))
    assert np.allclose(truth["velocity_mps"], expect, atol=1e-5)
    meta = json.loads((out / "dataset.json").read_text())
    assert meta["truth_time_offset_s"] == pytest.approx(0.25, abs=1e-6)
    assert meta["physical_tx_of_tx_index"] == list(config.tx_order)
    # the wall-clock stamps drive ROS output
    pytest.importorskip("rosbags")
    mcap = tmp_path / "e.mcap"
    assert main(["estimate", str(out), "-q", "--out", str(mcap), "--time-base", "wallclock"]) == 0


def test_groundtruth_tum_loads_in_evo_and_truth(run, tmp_path):
    file_interface = pytest.importorskip("evo.tools.file_interface")
    run_dir = run[0]
    out = tmp_path / "c"
    coloradar.convert_run(run_dir, out)
    traj = file_interface.read_tum_trajectory_file(str(out / "groundtruth.tum"))
    assert traj.timestamps[0] == pytest.approx(T0, abs=1e-6)
    # the radar's pose: the base's plus the lever arm 0.1 m ahead along heading 30 deg
    assert traj.positions_xyz[0, :2] == pytest.approx(
        [0.1 * math.cos(math.radians(30)), 0.1 * math.sin(math.radians(30))], abs=1e-9
    )
    assert traj.positions_xyz[0, 2] == pytest.approx(0.35)
    # `mmphase truth` reads it too, with the offset dataset.json gives
    meta = json.loads((out / "dataset.json").read_text())
    truth_csv = tmp_path / "t.csv"
    offset = str(meta["truth_time_offset_s"])
    args = ["truth", str(out / "groundtruth.tum"), "--config", str(out / "radar.cfg")]
    assert main([*args, "--time-offset", offset, "--out", str(truth_csv)]) == 0
    # it takes the path's principal axis as forward: the base's full speed, on our clock
    got = np.genfromtxt(truth_csv, delimiter=",", names=True)
    stamps = run[2]
    tau = stamps - T0 + load_config(out / "radar.cfg").active_frame_time_s / 2
    assert np.allclose(got["velocity_mps"], 0.2 + 0.1 * tau, atol=2e-3)


def test_bad_runs_are_clean_errors(run, tmp_path, capsys):
    run_dir = run[0]
    assert main(["dataset", "coloradar", str(run_dir), "--out", str(run_dir / "x")]) == 2
    assert main(["dataset", "coloradar", str(tmp_path / "none"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(e.startswith("mmphase dataset: error:") for e in err)
    assert not (tmp_path / "o").exists()
    # a truncated frame names the file and the expected size
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(run_dir.parent, copy)
    f = copy / run_dir.name / "single_chip" / "adc_samples" / "data" / "frame_1.bin"
    f.write_bytes(f.read_bytes()[:-4])
    with pytest.raises(DataError, match=r"frame_1\.bin"):
        coloradar.convert_run(copy / run_dir.name, tmp_path / "o2")
    assert not (tmp_path / "o2").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
    # an antenna layout that is not an AWR1843BOOST's
    ant = copy / "calib" / "single_chip" / "antenna_cfg.txt"
    ant.write_text(ant.read_text().replace("tx 1 ", "tx 1 7"))
    with pytest.raises(DataError, match="AWR1843BOOST"):
        coloradar.read_run(copy / run_dir.name)
