"""IMU baseline: reading, still detection, bias/gravity, attitude, integration, ZUPT, CLI."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mmphase.cli import main
from mmphase.errors import DataError
from mmphase.evaluate.metrics import read_estimates_csv
from mmphase.io.imu_csv import read_imu_csv
from mmphase.radar.config import example_config
from mmphase.velocity.imu import (
    ImuLog,
    attitude,
    detect_still_end,
    imu_forward_velocity,
    parse_body_axis,
)

G = 9.80665
RATE = 200.0
STILL = 1.5


def speed(t: np.ndarray) -> np.ndarray:
    """0 until 1.5 s, cosine ramp to 0.3 m/s over 2 s, hold 3 s, ramp down 2 s, rest."""
    t = np.asarray(t, dtype=float)
    up = np.clip((t - STILL) / 2.0, 0, 1)
    down = np.clip((t - STILL - 5.0) / 2.0, 0, 1)
    return 0.3 * (0.5 - 0.5 * np.cos(np.pi * up)) * (0.5 + 0.5 * np.cos(np.pi * down))


def make_log(
    *,
    duration: float = 10.0,
    accel_bias=(0.05, -0.03, 0.08),
    gyro_bias=(0.002, -0.001, 0.0015),
    accel_noise: float = 0.0,
    gyro_noise: float = 0.0,
    pitch_deg: float = 0.0,
    yaw_rate: float = 0.0,
    seed: int = 0,
) -> ImuLog:
    """An MPU6050-like log: each sample is the mean over the interval ending at it.

    ``pitch_deg`` tilts the sensor nose-up about its y axis (static mount error);
    ``yaw_rate`` turns the platform left at that rate once it moves.
    """
    dt = 1 / RATE
    t = np.arange(0, duration, dt)
    a_fwd = (speed(t) - speed(t - dt)) / dt
    moving = t > STILL
    w = np.where(moving, yaw_rate, 0.0)
    a_left = speed(t) * w
    f_level = np.stack([a_fwd, a_left, np.full(t.size, G)], axis=1)  # platform frame
    b = math.radians(pitch_deg)
    # body = platform rotated nose-up by b about y: v_body = R_y(b)^T v_platform
    ry = np.array([[math.cos(b), 0, -math.sin(b)], [0, 1, 0], [math.sin(b), 0, math.cos(b)]])
    acc = f_level @ ry  # rows: (R^T f)^T = f^T R
    gyro = np.stack([np.zeros(t.size), np.zeros(t.size), w], axis=1) @ ry
    rng = np.random.default_rng(seed)
    acc = acc + np.asarray(accel_bias) + rng.normal(0, accel_noise, acc.shape)
    gyro = gyro + np.asarray(gyro_bias) + rng.normal(0, gyro_noise, gyro.shape)
    return ImuLog(t, acc, gyro, "synthetic")


def write_log(
    path, log: ImuLog, header="time_s,ax_mps2,ay_mps2,az_mps2,gx_radps,gy_radps,gz_radps"
):
    with open(path, "w") as fh:
        fh.write(header + "\n")
        for k in range(log.time_s.size):
            a, g = log.accel_mps2[k], log.gyro_radps[k]
            fh.write(
                f"{log.time_s[k]:.6f},{a[0]:.9f},{a[1]:.9f},{a[2]:.9f},"
                f"{g[0]:.9f},{g[1]:.9f},{g[2]:.9f}\n"
            )
    return path


def test_noise_free_with_biases_is_exact():
    """Constant biases are removed by the still-period calibration; the rectangle rule is
    exact for interval-mean samples: only rounding remains."""
    log = make_log()
    out = imu_forward_velocity(log)
    assert out.orientation == "fixed"  # gyro shows only its (removed) bias: no rotation
    np.testing.assert_allclose(out.velocity_mps, speed(log.time_s), atol=1e-9)
    np.testing.assert_allclose(out.gyro_bias_radps, (0.002, -0.001, 0.0015), atol=1e-12)
    np.testing.assert_allclose(out.gravity_body_mps2, (0.05, -0.03, G + 0.08), atol=1e-9)


def test_still_period_detection():
    log = make_log(accel_noise=0.04, gyro_noise=0.0009, seed=3)
    end = detect_still_end(log)
    # motion begins at 1.5 s with zero acceleration (cosine ramp): detection may lag,
    # but the end of the still period must lie before the motion and leave > 0.5 s
    assert 0.8 < end < STILL
    moving = make_log(duration=5.0)
    moving = ImuLog(moving.time_s[200:], moving.accel_mps2[200:], moving.gyro_radps[200:], "m")
    with pytest.raises(DataError, match="does not start at rest"):
        detect_still_end(moving)


def test_noisy_integration_within_predicted_drift():
    """MPU6050-like noise (0.04 m/s^2, 0.0009 rad/s per sample at 200 Hz).

    The error has two parts: the bias estimate's error sigma_a / sqrt(N_still) (N ~ 200
    samples before the detected onset) times the elapsed time, and the random walk
    sigma_a sqrt(dt t). At t = 8.5 s after calibration: 0.0028 x 8.5 = 0.024 and
    0.04 sqrt(0.005 x 8.5) = 0.008 m/s, 1-sigma 0.025 m/s; we allow 4 sigma = 0.1 m/s
    over the whole run and 4 sigma of the mean error over the first 3 s of motion.
    """
    errs = []
    for seed in range(4):
        log = make_log(accel_noise=0.04, gyro_noise=0.0009, seed=seed)
        out = imu_forward_velocity(log)
        err = out.velocity_mps - speed(log.time_s)
        assert np.max(np.abs(err)) < 0.1
        errs.append(err)
    early = (log.time_s > STILL) & (log.time_s < STILL + 3)
    # 1-sigma at 3 s: 0.0028 x 3 = 0.0085 m/s
    assert np.mean(np.abs(np.array(errs)[:, early])) < 4 * 0.0085


def test_zupt_removes_the_drift():
    """With zero-velocity updates at the final rest (t > 8.5 s) the bias drift is removed
    linearly; what remains is a random-walk bridge, ~ sigma_a sqrt(dt T) / 2 < 0.01 m/s."""
    log = make_log(duration=11.0, accel_noise=0.04, gyro_noise=0.0009, seed=1)
    plain = imu_forward_velocity(log)
    fixed = imu_forward_velocity(log, zupt=True)
    truth = speed(log.time_s)
    assert fixed.zupt_intervals and fixed.zupt_intervals[-1][1] > 10.0
    rest = log.time_s > 9.0
    assert np.max(np.abs(fixed.velocity_mps[rest])) < 1e-12
    err_fixed = np.max(np.abs(fixed.velocity_mps - truth))
    err_plain = np.max(np.abs(plain.velocity_mps - truth))
    assert err_fixed < 0.03
    assert err_fixed < err_plain


def test_tilted_mount_with_given_forward_axis():
    """A 5-degree nose-up mount: gravity leaks 0.85 m/s^2 into x; calibration removes it
    and the forward axis in body axes is R^T e_x."""
    b = math.radians(5.0)
    log = make_log(pitch_deg=5.0)
    fwd = np.array([math.cos(b), 0.0, -math.sin(b)])
    out = imu_forward_velocity(log, forward_axis=fwd)
    np.testing.assert_allclose(out.velocity_mps, speed(log.time_s), atol=1e-9)
    # default axis x: cos(5 deg) of the speed
    out_x = imu_forward_velocity(log)
    np.testing.assert_allclose(out_x.velocity_mps, math.cos(b) * speed(log.time_s), atol=1e-9)


def test_turning_platform_is_exact_in_body_axes():
    """A left turn at 0.2 rad/s: the centripetal acceleration v w is sideways, so the
    forward axis alone integrates the speed exactly; no tilt, so no gyro needed."""
    log = make_log(yaw_rate=0.2)
    out = imu_forward_velocity(log)
    assert out.orientation == "fixed"
    # the still-period "gravity" holds the accelerometer bias: a turn shows a pseudo-tilt
    # of at most 2 atan(|bias_xy| / g) (0.68 deg here), under the 2-degree threshold
    assert out.max_tilt_rad <= 2 * math.atan(math.hypot(0.05, 0.03) / G) + 1e-9
    np.testing.assert_allclose(out.velocity_mps, speed(log.time_s), atol=1e-9)


def make_pitching_log(pitch_deg: float = 5.0) -> ImuLog:
    """Driving onto a slope: the pitch goes 0 -> pitch_deg (nose-down positive about y)
    between 3 and 4 s. Body-frame specific force: (v', 0, -v phi') + R_y(phi)^T g e_z."""
    dt = 1 / RATE
    t = np.arange(0, 10, dt)
    phi_max = math.radians(pitch_deg)

    def phi(tt):
        u = np.clip(tt - 3.0, 0, 1)
        return phi_max * (0.5 - 0.5 * np.cos(np.pi * u))

    # interval means over (t - dt, t]: integrate on a fine grid
    fine = t[:, None] - dt + dt * (np.arange(1, 41) / 40)[None, :]
    ph = phi(fine)
    rate = np.gradient(phi(fine.ravel()), fine.ravel()).reshape(fine.shape)
    v = speed(fine)
    a_fwd = (speed(t) - speed(t - dt)) / dt
    fx = a_fwd - G * np.mean(np.sin(ph), axis=1)
    fz = np.mean(-v * rate + G * np.cos(ph), axis=1)
    acc = np.stack([fx, np.zeros(t.size), fz], axis=1)
    gyro = np.stack([np.zeros(t.size), (phi(t) - phi(t - dt)) / dt, np.zeros(t.size)], axis=1)
    return ImuLog(t, acc, gyro, "pitching")


def test_pitching_platform_needs_tilt_compensation():
    """A 5-degree pitch change leaks g sin(5 deg) = 0.85 m/s^2 into x. With the gyro's
    tilt the speed is recovered to the discretisation of the attitude (midpoint rule
    at 200 Hz, < 0.5 mm/s); without it the error grows by 0.85 m/s per second."""
    log = make_pitching_log()
    auto = imu_forward_velocity(log)
    assert auto.orientation == "gyro"
    assert auto.max_tilt_rad == pytest.approx(math.radians(5.0), rel=1e-3)
    err = np.max(np.abs(auto.velocity_mps - speed(log.time_s)))
    assert err < 5e-4
    fixed = imu_forward_velocity(log, orientation="fixed")
    assert np.max(np.abs(fixed.velocity_mps - speed(log.time_s))) > 1.0


def test_attitude_integrates_constant_rate():
    t = np.arange(0, 1.0001, 0.005)
    rot = attitude(t, np.tile([0.0, 0.0, math.pi / 2], (t.size, 1)))
    np.testing.assert_allclose(rot[-1] @ [1, 0, 0], [0, 1, 0], atol=1e-9)  # 90 deg left


def test_body_axis_parsing():
    np.testing.assert_allclose(parse_body_axis("-y"), [0, -1, 0])
    np.testing.assert_allclose(parse_body_axis("1,1,0"), [2**-0.5, 2**-0.5, 0])
    with pytest.raises(DataError, match="IMU forward axis"):
        parse_body_axis("north")


def test_reader_aliases_and_units(tmp_path):
    log = make_log(duration=3.0)
    p = write_log(tmp_path / "a.csv", log)
    back = read_imu_csv(p)
    np.testing.assert_allclose(back.accel_mps2, log.accel_mps2, atol=1e-8)
    # accelerometer in g, gyro in deg/s, time in ms, other names
    q = tmp_path / "b.csv"
    with open(q, "w") as fh:
        fh.write("timestamp_ms,acc_x_g,acc_y_g,acc_z_g,gyro_x_dps,gyro_y_dps,gyro_z_dps,temp\n")
        for k in range(log.time_s.size):
            a = log.accel_mps2[k] / G
            g = np.degrees(log.gyro_radps[k])
            fh.write(
                f"{log.time_s[k] * 1e3:.4f},{a[0]:.10f},{a[1]:.10f},{a[2]:.10f},"
                f"{g[0]:.10f},{g[1]:.10f},{g[2]:.10f},25.0\n"
            )
    other = read_imu_csv(q)
    np.testing.assert_allclose(other.time_s, log.time_s, atol=1e-7)
    np.testing.assert_allclose(other.accel_mps2, log.accel_mps2, atol=1e-8)
    np.testing.assert_allclose(other.gyro_radps, log.gyro_radps, atol=1e-9)


def test_reader_errors(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("time_s,ax,ay,az\n0,0,0,9.8\n")
    with pytest.raises(DataError, match=r"bad\.csv:1: no gyro x column"):
        read_imu_csv(p)
    log = make_log(duration=1.0)
    p = write_log(tmp_path / "bad.csv", log)
    lines = p.read_text().splitlines()
    lines[5] = lines[5].replace(lines[5].split(",")[1], "x", 1)
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=r"bad\.csv:6: ax_mps2 'x' is not a number"):
        read_imu_csv(p)
    p = write_log(tmp_path / "bad.csv", log)
    lines = p.read_text().splitlines()
    lines[5], lines[6] = lines[6], lines[5]
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=r"bad\.csv:7: time does not increase"):
        read_imu_csv(p)


def test_cli_imu_per_frame(tmp_path, capsys):
    from mmphase.radar.config_writers import to_sdk_cfg

    c = example_config(loops_per_frame=128, num_frames=80)
    cfg = tmp_path / "radar.cfg"
    cfg.write_text(to_sdk_cfg(c))
    log = make_log()
    imu = write_log(tmp_path / "imu.csv", log)
    out = tmp_path / "imu_est.csv"
    assert main(["imu", str(imu), "--config", str(cfg), "--out", str(out)]) == 0
    est = read_estimates_csv(out)
    assert est.frame.tolist() == list(range(80))
    fine = np.linspace(0, 1, 2001)
    truth = np.array([np.mean(speed(k * 0.1 + fine * c.active_frame_time_s)) for k in range(80)])
    np.testing.assert_allclose(est.velocity_mps, truth, atol=2e-5)
    assert "still period" in capsys.readouterr().err
    per_sample = tmp_path / "samples.csv"
    assert main(["imu", str(imu), "--out", str(per_sample)]) == 0
    assert per_sample.read_text().splitlines()[0] == "time_s,velocity_mps"
