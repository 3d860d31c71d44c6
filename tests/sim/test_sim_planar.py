"""Planar ego-motion in the simulator against closed-form rigid-body kinematics.

Turning with the radar ahead of the axle, rotating in place, sliding sideways, the yaw
wobble of a handheld radar; the REP 103 signs of the truth files; the synthesized phase of
a static reflector against ``-u . v``; Vicon markers and the IMU on the same rigid motion.
"""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from mmphase.sim import (
    Motion,
    Mount,
    Noise,
    PlatformPath,
    SpeedProfile,
    Synthesizer,
    YawWobble,
    get_scenario,
    get_waveform,
    loads_scenario,
    make_scenario,
    reflectors_at,
    scenario_to_toml,
    simulate,
)
from mmphase.sim.sensors import (
    MARKERS_BODY_M,
    groundtruth_vectors,
    imu_table,
    marker_positions,
    radar_poses,
    sensor_timing,
)

OMEGA, SPEED, FWD = 0.6, 0.3, 0.30


def _scenario(motion: Motion, frames: int = 10, waveform: str = "2tx-128", refl=None):
    s = make_scenario(
        waveform, refl if refl is not None else reflectors_at([4.0]), snr_db=60, frames=frames
    )
    return s.replace(motion=motion)


def _turn() -> Motion:
    return Motion(SpeedProfile.constant(SPEED), yaw_rate_knots=((0.0, OMEGA),), mount=Mount(FWD))


def _read_tum(path):
    rows = [line.split() for line in path.read_text().splitlines() if not line.startswith("#")]
    return np.array(rows, dtype=float)


def test_constant_turn_radar_velocity_is_omega_times_lever():
    """A diff-drive robot at 0.3 m/s and 0.6 rad/s, radar 0.30 m ahead of the axle:
    in the radar frame vx = v, vy = omega * FWD (left), yaw rate omega."""
    s = _scenario(_turn(), frames=20)
    vel, yaw = groundtruth_vectors(s, s.frames)
    assert np.allclose(vel[:, 0], SPEED, atol=1e-9)
    assert np.allclose(vel[:, 1], OMEGA * FWD, atol=1e-9)
    assert np.allclose(vel[:, 2], 0.0)
    assert np.allclose(yaw, OMEGA, atol=1e-12)
    # the radar circles the turn centre at sqrt(R^2 + FWD^2); the axle is at (0, -FWD)
    # at t = 0 (world x right, y forward), the centre of the left turn R to its left
    path = PlatformPath.build(s.motion, -1.0, 3.0)
    radius = SPEED / OMEGA
    t = np.linspace(0.0, 2.5, 101)
    d = np.linalg.norm(path.position(t) - np.array([-radius, -FWD, 0.0]), axis=1)
    assert np.allclose(d, math.hypot(radius, FWD), atol=1e-6)
    assert np.allclose(path.position(np.zeros(1)), 0.0, atol=1e-12)
    # the axle has no side slip: its world velocity is along the platform's heading
    axle_v = np.gradient(path.body_position(t), t, axis=0)
    psi = path.body_heading(t)
    lateral = axle_v[:, 0] * np.cos(psi) + axle_v[:, 1] * np.sin(psi)
    assert np.max(np.abs(lateral[1:-1])) < 1e-4


def test_rotate_in_place_radar_moves_sideways_on_a_circle():
    motion = Motion(SpeedProfile.constant(0.0), yaw_rate_knots=((0.0, 0.5),), mount=Mount(FWD))
    s = _scenario(motion, frames=10)
    vel, yaw = groundtruth_vectors(s, s.frames)
    assert np.allclose(vel[:, 0], 0.0, atol=1e-12)
    assert np.allclose(vel[:, 1], 0.5 * FWD, atol=1e-9)
    assert np.allclose(yaw, 0.5)
    path = PlatformPath.build(motion, -1.0, 2.0)
    t = np.linspace(0.0, 1.5, 31)
    pos, dyaw = radar_poses(path, t)
    psi = 0.5 * t  # the yaw-rate ramp ends before t = 0
    # REP 103 in the radar frame at t = 0: the axle is FWD behind, at (-FWD, 0)
    expected = np.stack([FWD * (np.cos(psi) - 1), FWD * np.sin(psi), 0 * t], axis=1)
    assert np.allclose(pos, expected, atol=1e-6)
    assert np.allclose(dyaw, psi, atol=1e-12)
    assert np.all(pos[1:, 1] > 0)  # a left (CCW) rotation moves a forward radar to the left


def test_holonomic_slide_signs_in_rep103_and_world():
    motion = Motion(SpeedProfile.constant(0.1), lateral_knots=((0.0, 0.2),))
    s = _scenario(motion, frames=10)
    vel, yaw = groundtruth_vectors(s, s.frames)
    assert np.allclose(vel, [0.1, 0.2, 0.0], atol=1e-9)
    assert np.allclose(yaw, 0.0)
    path = PlatformPath.build(motion, -1.0, 2.0)
    t = np.array([0.0, 1.0])
    # simulator world: x right, y forward -> sliding left is -x
    assert np.allclose(path.position(t)[1], [-0.2, 0.1, 0.0], atol=1e-12)
    pos, dyaw = radar_poses(path, t)
    assert np.allclose(pos[1], [0.1, 0.2, 0.0], atol=1e-12)  # x forward, y left
    assert np.allclose(dyaw, 0.0)


def test_mount_yaw_and_wobble_rotate_the_velocity_into_the_radar_frame():
    """Walking straight at v with the radar turned 30 deg right (mount yaw -30) and a
    wobble w(t): vx = v cos(30 deg + w), vy = v sin(30 deg + w), yaw rate dw/dt."""
    wob = YawWobble(5.0, 0.7, 20.0)
    motion = Motion(
        SpeedProfile.constant(0.4),
        mount=Mount(yaw_deg=-30.0),
        yaw_wobble=(wob,),
        vibration_at_rest=True,
    )
    t = np.linspace(0.0, 3.0, 50)
    vx, vy = motion.radar_velocity(t)
    off = math.radians(30.0) - wob.angle(t)
    assert np.allclose(vx, 0.4 * np.cos(off), atol=1e-12)
    assert np.allclose(vy, 0.4 * np.sin(off), atol=1e-12)
    from mmphase.sim.sensors import groundtruth_table

    s8 = _scenario(motion, frames=4)
    # velocity_mps is the radar's forward (boresight) velocity, not the walker's speed
    assert np.array_equal(groundtruth_table(s8, 4)[1], groundtruth_vectors(s8, 4)[0][:, 0])
    assert np.allclose(Synthesizer(s8).frame_velocity(np.arange(4)), groundtruth_table(s8, 4)[1])
    assert np.all(groundtruth_table(s8, 4)[1] < 0.4 * math.cos(math.radians(24.0)))
    deg = np.degrees(np.arctan2(vy, vx))
    assert deg.min() > 24.9 and deg.max() < 35.1
    assert np.allclose(motion.radar_yaw_rate_rps(t), wob.rate(t))
    s = _scenario(motion, frames=8)
    vel, _ = groundtruth_vectors(s, s.frames)
    c = s.config
    t0 = np.arange(8) * c.frame_period_s
    # independent check: trapezoid mean of the instantaneous radar-frame velocity
    tt = t0[:, None] + np.linspace(0, c.active_frame_time_s, 4001)[None]
    ivx, ivy = motion.radar_velocity(tt)
    assert np.allclose(vel[:, 0], np.trapezoid(ivx, tt, axis=1) / c.active_frame_time_s, atol=1e-9)
    assert np.allclose(vel[:, 1], np.trapezoid(ivy, tt, axis=1) / c.active_frame_time_s, atol=1e-9)


def _slow_time_step(cube: np.ndarray, tx: int = 0, rx: int = 0) -> float:
    spec = np.fft.fft(cube, axis=-1)
    k = int(np.argmax(np.abs(spec).mean(axis=(0, 1, 2))))
    z = spec[:, tx, rx, k]
    return float(np.angle(np.sum(z[1:] * np.conj(z[:-1]))))


@pytest.mark.parametrize(
    ("motion", "azimuth"),
    [
        (Motion(SpeedProfile.constant(0.0), yaw_rate_knots=((0.0, 0.5),), mount=Mount(FWD)), 30.0),
        (Motion(SpeedProfile.constant(0.1), lateral_knots=((0.0, 0.25),)), -35.0),
        (_turn(), 20.0),
    ],
    ids=["rotate-in-place", "slide", "turn"],
)
def test_synthesized_phase_of_a_static_reflector_is_minus_u_dot_v(motion, azimuth):
    cfg = get_waveform("2tx-128")
    s = _scenario(motion, frames=3, refl=reflectors_at([5.0], azimuth))
    s = s.replace(noise=Noise(snr_db=60.0))
    synth = Synthesizer(s)
    frame = 2
    cube = synth.clean_frame(frame)
    t_mid = frame * cfg.frame_period_s + cfg.active_frame_time_s / 2
    # closed-form geometry, independent of the synthesizer: unit vector radar -> reflector
    p = np.array(s.scene.reflectors[0].position_m)
    r = synth.path.position(np.array([t_mid]))[0]
    u = (p - r) / np.linalg.norm(p - r)
    vx, vy = motion.radar_velocity(np.array(t_mid))
    yaw = float(motion.radar_yaw_rad(t_mid))
    v_world = vx * np.array([-math.sin(yaw), math.cos(yaw), 0.0]) - vy * np.array(
        [math.cos(yaw), math.sin(yaw), 0.0]
    )
    v_r = -float(u @ v_world)
    assert abs(v_r) > 0.05  # the test is not trivially zero
    step = _slow_time_step(cube)
    assert step == pytest.approx(
        4 * math.pi * v_r * cfg.chirp_repeat_s / cfg.wavelength_m, rel=3e-3
    )


def test_tum_and_groundtruth_agree_and_follow_rep103(tmp_path):
    s = get_scenario("diff-drive-turn")
    res = simulate(s, tmp_path / "rec", frames=4)
    tum = _read_tum(res.paths["groundtruth_tum"])
    assert tum.shape[1] == 8
    assert np.allclose(tum[0, 1:], [0, 0, 0, 0, 0, 0, 1], atol=1e-9)
    assert np.all(np.diff(tum[:, 0]) > 0)
    c = res.config
    starts = np.arange(4) * c.frame_period_s
    assert np.all(np.isin(np.round(starts, 9), np.round(tum[:, 0], 9)))
    assert np.allclose(np.linalg.norm(tum[:, 4:], axis=1), 1.0)
    yaw = 2 * np.arctan2(tum[:, 6], tum[:, 7])
    assert np.all(np.diff(yaw) > 0)  # a left turn: the yaw grows (CCW)
    # differentiate the poses: radar-frame velocity ~ the per-frame truth
    dt = np.diff(tum[:, 0])
    dx, dy = np.diff(tum[:, 1]) / dt, np.diff(tum[:, 2]) / dt
    ym = (yaw[1:] + yaw[:-1]) / 2
    bx, by = np.cos(ym) * dx + np.sin(ym) * dy, -np.sin(ym) * dx + np.cos(ym) * dy
    with open(res.paths["groundtruth"], newline="") as f:
        rows = list(csv.DictReader(f))
    truth_vy = np.array([float(r["velocity_y_mps"]) for r in rows])
    assert np.all(truth_vy[1:] > 0.05)  # radar ahead of the axle in a left turn: moves left
    mid = tum[1:, 0] - dt / 2
    t2 = 2 * c.frame_period_s + c.active_frame_time_s / 2  # frame 2's mean ~ at its middle
    assert np.interp(t2, mid, by) == pytest.approx(float(truth_vy[2]), abs=2e-3)
    assert np.interp(t2, mid, bx) == pytest.approx(float(rows[2]["velocity_x_mps"]), abs=2e-3)
    assert [r["velocity_mps"] for r in rows] == [r["velocity_x_mps"] for r in rows]


def test_markers_are_rigid_on_the_radar():
    s = _scenario(_turn(), frames=5)
    path = PlatformPath.build(s.motion, -1.0, 3.0)
    t = np.linspace(0.0, 2.0, 21)
    m = marker_positions(path, t)  # (M, T, 3)
    for a in range(len(MARKERS_BODY_M)):
        for b in range(a + 1, len(MARKERS_BODY_M)):
            d = np.linalg.norm(m[a] - m[b], axis=-1)
            assert np.ptp(d) < 1e-12
    # each marker at its (right, forward, up) offset in the turning radar frame
    yaw = path.heading(t)
    radar = path.position(t)
    for k, (_, (ox, oy, oz)) in enumerate(MARKERS_BODY_M):
        rel = m[k] - radar
        right = rel[:, 0] * np.cos(yaw) + rel[:, 1] * np.sin(yaw)
        fwd = -rel[:, 0] * np.sin(yaw) + rel[:, 1] * np.cos(yaw)
        assert np.allclose(right, ox) and np.allclose(fwd, oy) and np.allclose(rel[:, 2], oz)


def test_imu_reads_yaw_rate_and_the_acceleration_at_the_radar():
    """Constant turn, radar FWD ahead: in the radar frame the velocity (v, omega FWD) is
    constant, so a = omega x v = (-omega^2 FWD, omega v)."""
    s = _scenario(_turn(), frames=30)
    timing = sensor_timing(s)
    t, acc, gyro = imu_table(s, timing, seed=3)
    sn = s.sensors
    steady = t > 0.1
    n = steady.sum()
    tol_a = 5 * sn.accel_noise_mps2 / math.sqrt(n)
    tol_g = 5 * sn.gyro_noise_radps / math.sqrt(n)
    acc_mean = acc[steady].mean(axis=0) - np.asarray(sn.accel_bias_mps2)
    gyro_mean = gyro[steady].mean(axis=0) - np.asarray(sn.gyro_bias_radps)
    assert acc_mean[0] == pytest.approx(-(OMEGA**2) * FWD, abs=tol_a)
    assert acc_mean[1] == pytest.approx(OMEGA * SPEED, abs=tol_a)
    assert gyro_mean[2] == pytest.approx(OMEGA, abs=tol_g)
    still = t < timing.motion_start_s
    assert still.sum() > 100  # the gyro bias can be taken from a still start
    assert gyro[still, 2].mean() == pytest.approx(sn.gyro_bias_radps[2], abs=3e-4)


@pytest.mark.parametrize(
    "name",
    [
        "diff-drive-turn",
        "holonomic-slide",
        "rotate-in-place",
        "handheld-oblique",
        "handheld-uncalibrated",
    ],
)
def test_planar_builtins_round_trip_and_move_as_described(name):
    s = get_scenario(name)
    assert loads_scenario(scenario_to_toml(s)) == s
    vel, yaw = groundtruth_vectors(s, s.frames)
    c = s.config
    assert 2.0 <= (s.frames - 1) * c.frame_period_s <= 3.5
    if name == "diff-drive-turn":
        assert s.config.n_tx == 2 and s.motion.mount.forward_m == pytest.approx(0.3)
        assert np.max(yaw) == pytest.approx(0.6, abs=1e-6)
        assert np.allclose(vel[:, 1], yaw * 0.3, atol=1e-6)  # no side slip at the axle
    elif name == "rotate-in-place":
        assert np.allclose(vel[:, 0], 0.0) and np.all(vel[:, 1] > 0.1)
    elif name == "holonomic-slide":
        assert np.allclose(yaw, 0.0) and vel[:, 1].max() > 0.2 and vel[:, 1].min() < -0.1
    else:
        assert s.config.n_tx == 3
        off = np.degrees(np.arctan2(vel[:, 1], vel[:, 0]))
        assert off.min() > 24.0 and off.max() < 36.0
        if name == "handheld-uncalibrated":
            assert s.impairments.channel_phase_deg >= 3.0


def test_a_turning_array_moves_each_virtual_element():
    """While the radar turns at omega, an element x half-wavelengths to the right of the
    origin moves forward at omega x lambda/2: its phase rate differs from the origin's
    by -pi x cos(theta) dtheta/dt (theta the azimuth, positive right)."""
    motion = Motion(SpeedProfile.constant(0.0), yaw_rate_knots=((0.0, 0.6),), mount=Mount(FWD))
    s = _scenario(motion, frames=2, refl=reflectors_at([5.0], 20.0))
    synth = Synthesizer(s.replace(noise=Noise(snr_db=60.0)))
    cfg = s.config
    assert synth.rotates_during(1)
    cube = synth.clean_frame(1)
    t_mid = cfg.frame_period_s + cfg.active_frame_time_s / 2
    # azimuth of the reflector from the trajectory alone
    p = np.array(s.scene.reflectors[0].position_m)

    def azimuth(t):
        d = p - synth.path.position(np.array([t]))[0]
        yaw = float(synth.path.heading(np.array(t)))
        right = d[0] * math.cos(yaw) + d[1] * math.sin(yaw)
        fwd = -d[0] * math.sin(yaw) + d[1] * math.cos(yaw)
        return math.atan2(right, fwd)

    h = 1e-3
    rate = (azimuth(t_mid + h) - azimuth(t_mid - h)) / (2 * h)
    theta = azimuth(t_mid)
    x = cfg.virtual_positions[0, 3, 0] - cfg.virtual_positions[0, 0, 0]  # RX3 vs RX0
    measured = _slow_time_step(cube, 0, 3) - _slow_time_step(cube, 0, 0)
    expected = -math.pi * x * math.cos(theta) * rate * cfg.chirp_repeat_s
    assert abs(expected) > 5e-4
    assert measured == pytest.approx(expected, rel=0.02)
    # the per-sample exact range agrees with the linear-within-chirp synthesis
    exact = Synthesizer(s, exact_range=True).clean_frame(1)
    assert np.max(np.abs(exact - cube)) < 1e-4 * np.max(np.abs(cube))


def test_truth_files_without_radar_data_equal_simulate(tmp_path):
    from mmphase.sim.recording import write_truth_files

    s = get_scenario("holonomic-slide")
    full = simulate(s, tmp_path / "a", frames=3, seed=2)
    truth = write_truth_files(s, tmp_path / "b", frames=3, seed=2)
    assert set(truth) == {"groundtruth", "groundtruth_tum", "vicon", "imu"}
    for key, path in truth.items():
        assert path.read_bytes() == full.paths[key].read_bytes()
    assert not (tmp_path / "b" / "adc_data.bin").exists()


def test_docs_sample_scenario_loads_and_moves_as_described():
    from pathlib import Path

    from mmphase.sim import load_scenario

    path = Path(__file__).resolve().parents[2] / "docs" / "odometry-scenario.toml"
    s = load_scenario(path)
    assert s.motion.mount.forward_m == pytest.approx(0.25) and s.motion.mount.yaw_deg == -10
    assert loads_scenario(scenario_to_toml(s)) == s
    vel, yaw = groundtruth_vectors(s, s.frames)
    assert np.max(yaw) > 0.3 and np.all(np.isfinite(vel))
