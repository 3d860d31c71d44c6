"""The recording directory written by ``simulate``: capture, configs, truth, Vicon, IMU."""

from __future__ import annotations

import csv
import hashlib
import json
import math

import numpy as np
import pytest

from mmphase.cli import main
from mmphase.radar.capture import open_capture
from mmphase.radar.capture_writer import encode_frame
from mmphase.radar.load import load_config
from mmphase.sim import (
    FILE_NAMES,
    Synthesizer,
    get_scenario,
    simulate,
)
from mmphase.sim.sensors import MARKERS_BODY_M, sensor_timing


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("default")
    return simulate(get_scenario("default"), out, frames=12, seed=7)


def test_all_files_written(default_run):
    names = sorted(p.name for p in default_run.directory.iterdir())
    assert names == sorted(FILE_NAMES.values())
    cfg = default_run.config
    assert default_run.paths["adc"].stat().st_size == 12 * cfg.frame_bytes


@pytest.mark.parametrize("config_file", ["radar.cfg", "radar.mmwave.json"])
def test_capture_reads_back_bit_exactly(default_run, config_file):
    cfg = load_config(default_run.directory / config_file)
    assert cfg == default_run.config
    synth = Synthesizer(default_run.scenario, seed=7)
    with open_capture(default_run.paths["adc"], cfg) as cap:
        assert len(cap) == 12
        assert cap.warnings == []
        for f in (0, 5, 11):
            cube = synth.frame(f)
            assert np.array_equal(cap.raw_frame(f), encode_frame(cube, cfg))
            assert np.array_equal(cap.frame(f), cube)


def test_q_first_order_round_trips(tmp_path):
    s = get_scenario("default")
    s = s.replace(config=s.config.replace(iq_swap=True))
    result = simulate(s, tmp_path, frames=2, seed=1)
    cfg = load_config(tmp_path / "radar.cfg")
    assert cfg.iq_swap
    assert load_config(tmp_path / "radar.mmwave.json").iq_swap
    with open_capture(result.paths["adc"], cfg) as cap:
        assert np.array_equal(cap.frame(1), Synthesizer(s, seed=1).frame(1))
    # read as I first, the scene is mirrored into the upper half of the range bins
    with open_capture(result.paths["adc"], cfg.replace(iq_swap=False)) as cap:
        spec = np.abs(np.fft.fft(cap.frame(0), axis=-1)) ** 2
    n = cfg.num_samples
    assert spec[..., n // 2 :].sum() > spec[..., : n // 2].sum()


def test_energy_in_lower_half_like_the_real_capture(real_capture_dir):
    real_cfg = load_config(real_capture_dir / "adc_data.cfg")
    with open_capture(real_capture_dir / "adc_data.bin", real_cfg) as cap:
        spec = np.abs(np.fft.fft(cap.frame(0), axis=-1)) ** 2
    n = real_cfg.num_samples
    real_ratio = spec[..., : n // 2].sum() / spec[..., n // 2 :].sum()
    sim = get_scenario("static-2tx")
    assert sim.config.tx_order == real_cfg.tx_order
    spec = np.abs(np.fft.fft(Synthesizer(sim).frame(0), axis=-1)) ** 2
    sim_ratio = spec[..., : n // 2].sum() / spec[..., n // 2 :].sum()
    assert real_ratio > 1.5
    assert sim_ratio > 1.5


def test_groundtruth_csv(default_run):
    with open(default_run.paths["groundtruth"], newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == [
        "frame",
        "time_s",
        "velocity_mps",
        "velocity_x_mps",
        "velocity_y_mps",
        "velocity_z_mps",
        "yaw_rate_rps",
    ]
    # a straight run along the boresight: vx is velocity_mps, no sideways motion or turn
    assert all(r["velocity_x_mps"] == r["velocity_mps"] for r in rows)
    assert all(float(r[k]) == 0.0 for r in rows for k in ("velocity_y_mps", "yaw_rate_rps"))
    cfg = default_run.config
    assert [int(r["frame"]) for r in rows] == list(range(12))
    times = np.array([float(r["time_s"]) for r in rows])
    assert np.allclose(times, np.arange(12) * cfg.frame_period_s, atol=1e-9)
    vel = np.array([float(r["velocity_mps"]) for r in rows])
    assert np.allclose(vel, default_run.velocity_mps, atol=1e-9)
    # the mean over the active chirps, from the speed profile (0.05 -> 0.4 m/s over 4 s)
    motion = default_run.scenario.motion
    t = times[:, None] + np.linspace(0, cfg.active_frame_time_s, 2001)[None, :]
    numeric = np.trapezoid(motion.forward_velocity(t), t, axis=1) / cfg.active_frame_time_s
    assert np.allclose(vel, numeric, atol=1e-7)
    expected_speed = 0.05 + 0.35 / 4.0 * (times + cfg.active_frame_time_s / 2)
    assert np.allclose(vel, expected_speed, atol=0.002)  # vibration 0.02 mm at 9 Hz


def _read_vicon(path):
    lines = path.read_text().splitlines()
    header = lines[:5]
    rows = [line.split(",") for line in lines[5:]]
    frames = np.array([int(r[0]) for r in rows])
    xyz = np.array([[float(x) if x else np.nan for x in r[2:]] for r in rows])
    return header, frames, xyz.reshape(len(rows), -1, 3) / 1e3  # m


def test_vicon_export_format_and_truth(default_run):
    header, frames, xyz = _read_vicon(default_run.paths["vicon"])
    assert header[0] == "Trajectories"
    assert header[1] == "100"
    assert header[2] == ",,mmphase:M1,,,mmphase:M2,,,mmphase:M3,,"
    assert header[3] == "Frame,Sub Frame,X,Y,Z,X,Y,Z,X,Y,Z"
    assert header[4] == ",," + ",".join(["mm"] * 9)
    assert frames[0] == 1 and np.all(np.diff(frames) == 1)
    meta = json.loads(default_run.paths["metadata"].read_text())
    offset = meta["time_offset_s"]
    assert offset == default_run.time_offset_s > 0
    assert meta["vicon_rate_hz"] == 100 and meta["imu_rate_hz"] == 200
    radar_t = (frames - frames[0]) / 100.0 - offset
    motion = default_run.scenario.motion
    # the Vicon starts with the platform at rest, before the radar
    assert radar_t[0] < min(0.0, motion.rest_until_s) - 1.0
    # distance along the track of the centroid vs the truth (0.5 mm noise per marker)
    centroid = xyz.mean(axis=1)
    travelled = np.linalg.norm(centroid - centroid[:50].mean(axis=0), axis=1)
    truth = motion.forward_displacement(radar_t) - motion.forward_displacement(radar_t[0])
    assert np.max(np.abs(travelled - truth)) < 2.5e-3
    # the platform does not move along a Vicon axis
    direction = centroid[-1] - centroid[0]
    angle = math.degrees(math.atan2(direction[1], direction[0]))
    assert angle == pytest.approx(30.0, abs=0.5)
    # differentiated and averaged over each frame's chirps (+-0.25 s smoothing): truth
    speed = np.gradient(travelled, 0.01)
    cfg = default_run.config
    for f, v_true in enumerate(default_run.velocity_mps):
        if f < 3:
            continue  # the smoothing window would reach into the lead-in's kink
        t0 = f * cfg.frame_period_s + cfg.active_frame_time_s / 2
        sel = np.abs(radar_t - t0) < 0.25
        assert np.mean(speed[sel]) == pytest.approx(v_true, abs=0.01)
    # markers keep their rigid layout
    body = np.array([p for _, p in MARKERS_BODY_M])
    d_true = np.linalg.norm(body[0] - body[1])
    d = np.linalg.norm(xyz[:, 0] - xyz[:, 1], axis=1)
    assert np.mean(d) == pytest.approx(d_true, abs=2e-4)


def _read_imu(path):
    with open(path, newline="") as f:
        reader = csv.reader(f)
        head = next(reader)
        data = np.array([[float(x) for x in row] for row in reader])
    return head, data


def test_imu_log_integrates_to_the_truth(default_run):
    head, data = _read_imu(default_run.paths["imu"])
    assert head == ["time_s", "ax_mps2", "ay_mps2", "az_mps2", "gx_radps", "gy_radps", "gz_radps"]
    t = data[:, 0]
    assert np.allclose(np.diff(t), 1 / 200, atol=1e-6)
    motion = default_run.scenario.motion
    rest = motion.rest_until_s
    still = t < rest
    assert t[still][-1] - t[0] >= 1.0 - 1e-6
    assert np.mean(data[still, 3]) == pytest.approx(9.80665 + 0.08, abs=0.02)  # +g + bias
    # remove the bias seen at rest, integrate the forward acceleration
    bias = np.mean(data[still, 1])
    vel = np.cumsum(data[:, 1] - bias) / 200.0
    cfg = default_run.config
    for f, v_true in enumerate(default_run.velocity_mps):
        t0 = f * cfg.frame_period_s
        sel = (t > t0) & (t <= t0 + cfg.active_frame_time_s)
        assert np.mean(vel[sel]) == pytest.approx(v_true, abs=0.03)
    # without noise and bias the integral is exact
    noiseless = default_run.scenario.sensors.__class__(
        accel_bias_mps2=(0.0, 0.0, 0.0),
        accel_noise_mps2=0.0,
        gyro_noise_radps=0.0,
        gyro_bias_radps=(0.0, 0.0, 0.0),
    )
    from mmphase.sim.sensors import imu_table

    s = default_run.scenario.replace(sensors=noiseless)
    ti, acc, gyro = imu_table(s, sensor_timing(s), seed=0)
    v = np.cumsum(acc[:, 0]) / 200.0
    assert np.allclose(v, motion.forward_velocity(ti), atol=1e-9)
    assert np.all(motion.forward_velocity(ti[ti < motion.rest_until_s]) == 0.0)  # still
    assert np.allclose(acc[:, 2], 9.80665) and np.allclose(gyro, 0.0)


def test_imu_gyro_and_lateral_acceleration_in_a_turn():
    from mmphase.sim import Sensors
    from mmphase.sim.sensors import imu_table

    s = get_scenario("turn").replace(
        sensors=Sensors(
            accel_bias_mps2=(0.0, 0.0, 0.0),
            accel_noise_mps2=0.0,
            gyro_bias_radps=(0.0, 0.0, 0.0),
            gyro_noise_radps=0.0,
        )
    )
    t, acc, gyro = imu_table(s, sensor_timing(s), seed=0)
    heading = np.cumsum(gyro[:, 2]) / 200.0
    assert math.degrees(heading[-1]) == pytest.approx(30.0, abs=0.2)
    turning = (t > 1.1) & (t < 4.9)
    rate = math.radians(30.0) / 4.0
    assert np.allclose(gyro[turning, 2], rate)
    assert np.allclose(acc[turning, 1], 0.3 * rate)  # centripetal, to the left


def test_deterministic_with_a_seed(tmp_path):
    s = get_scenario("default")

    def digest(directory):
        return {
            name: hashlib.sha256((directory / name).read_bytes()).hexdigest()
            for name in ("adc_data.bin", "vicon.csv", "imu.csv", "groundtruth.csv")
        }

    a = digest(simulate(s, tmp_path / "a", frames=2, seed=3).directory)
    b = digest(simulate(s, tmp_path / "b", frames=2, seed=3).directory)
    c = digest(simulate(s, tmp_path / "c", frames=2, seed=4).directory)
    assert a == b
    assert a["adc_data.bin"] != c["adc_data.bin"] and a["imu.csv"] != c["imu.csv"]
    assert a["groundtruth.csv"] == c["groundtruth.csv"]  # truth is seed-independent
    # a longer run starts with the same frames
    long = simulate(s, tmp_path / "d", frames=3, seed=3)
    size = 2 * s.config.frame_bytes
    assert long.paths["adc"].read_bytes()[:size] == (tmp_path / "a" / "adc_data.bin").read_bytes()


def test_cli_simulate_writes_files_and_lists(tmp_path, capsys):
    assert main(["simulate", "--list"]) == 0
    listed = capsys.readouterr().out
    for name in ("default", "paper", "crawl", "oblique", "walker", "stop-and-go"):
        assert any(line.split()[0] == name for line in listed.splitlines())
    out = tmp_path / "rec"
    code = main(
        [
            "simulate",
            str(out),
            "--scenario",
            "paper",
            "--frames",
            "2",
            "--seed",
            "5",
            "--snr-db",
            "20",
            "--iq-order",
            "QI",
            "--speed",
            "0.25",
            "--quiet",
        ]
    )
    assert code == 0
    cfg = load_config(out / "radar.cfg")
    assert cfg.iq_swap and cfg.num_frames == 2
    assert (out / "adc_data.bin").stat().st_size == 2 * 2_236_416
    meta = json.loads((out / "simulation.json").read_text())
    assert meta["scenario"] == "paper" and meta["seed"] == 5 and meta["frames"] == 2
    assert meta["snr_db"] == 20.0
    with open(out / "groundtruth.csv") as f:
        v = [float(r["velocity_mps"]) for r in csv.DictReader(f)]
    assert v == pytest.approx([0.25, 0.25], abs=0.003)  # vibration 0.03 mm at 12 Hz


def test_cli_simulate_with_a_users_config(tmp_path, real_capture_dir):
    cfg_path = real_capture_dir / "adc_data.cfg"
    out = tmp_path / "rec"
    assert main(["simulate", str(out), "--config", str(cfg_path), "--frames", "2", "--quiet"]) == 0
    real = load_config(cfg_path)
    written = load_config(out / "radar.cfg")
    assert written.replace(num_frames=real.num_frames) == real
    assert (out / "adc_data.bin").stat().st_size == 2 * real.frame_bytes


def test_cli_user_errors_exit_2(tmp_path, capsys):
    assert main(["simulate", str(tmp_path), "--scenario", "nope"]) == 2
    assert "unknown scenario 'nope'" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nfrmes = 3\n[motion]\nspeed_knots = [[0, 0.1]]\n')
    assert main(["simulate", str(tmp_path / "o"), "--scenario", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "frmes" in err


@pytest.mark.slow
def test_paper_scenario_100_frames_in_seconds(tmp_path):
    import time

    start = time.perf_counter()
    result = simulate(get_scenario("paper"), tmp_path, frames=100, seed=0)
    elapsed = time.perf_counter() - start
    assert result.paths["adc"].stat().st_size == 100 * 2_236_416
    assert elapsed < 60.0, f"{elapsed:.1f} s for 100 paper frames"
