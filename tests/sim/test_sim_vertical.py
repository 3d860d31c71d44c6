"""Vertical motion in the simulator (``vertical_knots``) and ``--motion 3d`` on a climb.

The truth files (``groundtruth.csv`` velocity_z_mps, ``groundtruth.tum`` z, the IMU's
specific force) are checked against closed forms of a piecewise-linear vertical
velocity; the radar signal against the range rate of a reflector seen from a climbing
radar; the 3-D estimator against the truth and its own sigmas.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from mmphase.errors import ConfigError
from mmphase.io.imu_csv import read_imu_csv
from mmphase.io.tum import read_tum
from mmphase.sim import (
    Motion,
    Mount,
    Sensors,
    SpeedProfile,
    Synthesizer,
    get_scenario,
    list_scenarios,
    loads_scenario,
    make_scenario,
    reflectors_at,
    scenario_to_toml,
)
from mmphase.sim.recording import write_truth_files
from mmphase.sim.sensors import GRAVITY_MPS2
from mmphase.truth.poses import read_vector_truth_csv
from mmphase.velocity import make_estimator

VERTICAL = ((0.0, 0.0), (0.5, 0.2), (1.2, 0.2), (1.8, -0.1), (3.5, -0.1))
"""Climb at 0.4 m/s^2 to 0.2 m/s, hold, descend at -0.5 m/s^2 to -0.1 m/s (starts at rest)."""


def _vz(t):
    """Closed form: the piecewise-linear vertical velocity, m/s."""
    ts, vs = zip(*VERTICAL, strict=True)
    return np.interp(t, ts, vs)


def _height(t):
    """Closed form: the exact integral of :func:`_vz` from 0 (trapezoids, quadratic pieces)."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    out = np.zeros_like(t)
    for (a, va), (b, vb) in itertools.pairwise(VERTICAL):
        slope = (vb - va) / (b - a)
        u = np.clip(t, a, b) - a
        out += va * u + 0.5 * slope * u * u
    return out + np.where(t > VERTICAL[-1][0], VERTICAL[-1][1] * (t - VERTICAL[-1][0]), 0.0)


def _motion(vertical=VERTICAL) -> Motion:
    """0.3 m/s forward, turning left at up to 0.5 rad/s, radar 0.2 m ahead of the axle."""
    return Motion(
        SpeedProfile.constant(0.3),
        yaw_rate_knots=((0.0, 0.0), (0.6, 0.5), (3.5, 0.5)),
        mount=Mount(forward_m=0.2),
        vertical_knots=vertical,
    )


def _scenario(motion: Motion, frames: int = 25):
    s = make_scenario("demo", reflectors_at([4.0]), frames=frames, name="vertical")
    quiet = Sensors(accel_noise_mps2=0.0, accel_bias_mps2=(0.0, 0.0, 0.0), gyro_noise_radps=0.0)
    return s.replace(motion=motion, sensors=quiet)


def test_vertical_truth_files_against_closed_form(tmp_path):
    s = _scenario(_motion())
    c = s.config
    paths = write_truth_files(s, tmp_path / "up", seed=1)
    flat = write_truth_files(s.replace(motion=_motion(None)), tmp_path / "flat", seed=1)
    # groundtruth.csv: vz is the exact mean over each frame's active chirps (radar z = up)
    vt = read_vector_truth_csv(paths["groundtruth"])
    t0 = np.arange(s.frames) * c.frame_period_s
    w = c.active_frame_time_s
    mean_vz = (_height(t0 + w) - _height(t0)) / w
    assert np.abs(mean_vz).max() > 0.15 and mean_vz.min() < -0.05
    assert np.allclose(vt.velocity[:, 2], mean_vz, atol=2e-9)
    # ... and the horizontal truth does not change with the climb (no pitch or roll)
    vf = read_vector_truth_csv(flat["groundtruth"])
    assert np.array_equal(vt.velocity[:, :2], vf.velocity[:, :2])
    assert np.array_equal(vt.yaw_rate, vf.yaw_rate)
    # groundtruth.tum: z is the integral of vz (x, y as without the climb)
    _tum = read_tum(paths["groundtruth_tum"])
    t, pos, q = _tum.time_s, _tum.position_m, _tum.quaternion_xyzw
    _tum = read_tum(flat["groundtruth_tum"])
    tf, pos_f, q_f = _tum.time_s, _tum.position_m, _tum.quaternion_xyzw
    assert np.array_equal(t, tf) and np.array_equal(q, q_f)
    assert np.allclose(pos[:, 2], _height(t), atol=2e-9)
    assert np.allclose(pos[:, :2], pos_f[:, :2], atol=2e-9)
    assert pos[:, 2].max() > 0.15
    # imu.csv: az = g + dvz/dt (mean over each sampling interval), the rest unchanged
    imu, imu_f = read_imu_csv(paths["imu"]), read_imu_csv(flat["imu"])
    dt = np.diff(imu.time_s).mean()
    expect = GRAVITY_MPS2 + (_vz(imu.time_s) - _vz(imu.time_s - dt)) / dt
    assert np.allclose(imu.accel_mps2[:, 2], expect, atol=2e-6)
    on = lambda a, b: (imu.time_s > a + dt) & (imu.time_s < b)  # noqa: E731
    assert np.allclose(imu.accel_mps2[on(0.0, 0.5), 2], GRAVITY_MPS2 + 0.4, atol=2e-6)
    assert np.allclose(imu.accel_mps2[on(0.5, 1.2), 2], GRAVITY_MPS2, atol=2e-6)
    assert np.allclose(imu.accel_mps2[on(1.2, 1.8), 2], GRAVITY_MPS2 - 0.5, atol=2e-6)
    assert np.allclose(imu.accel_mps2[:, :2], imu_f.accel_mps2[:, :2], atol=2e-6)
    assert np.allclose(imu.gyro_radps, imu_f.gyro_radps)
    # integrating the specific force less gravity gives back the climb rate
    vz_imu = np.cumsum(imu.accel_mps2[:, 2] - GRAVITY_MPS2) * dt
    assert np.allclose(vz_imu, _vz(imu.time_s), atol=1e-5)


def test_world_up_is_the_radar_z_in_a_turn():
    """Simulator world (x right, y forward, z up) to REP 103 (x forward, y left, z up):
    whatever the heading, the world's vertical velocity is the radar's vz, and the
    horizontal world velocity is the radar's (vx, vy) turned by the heading."""
    s = _scenario(_motion())
    synth = Synthesizer(s)
    t = np.linspace(0.0, 2.4, 25)
    world = synth.path.velocity(t)
    assert np.allclose(world[:, 2], _vz(t), atol=1e-12)
    assert np.allclose(synth.path.position(t)[:, 2], _height(t), atol=1e-9)
    vx, vy = s.motion.radar_velocity(t)
    yaw = synth.path.heading(t)
    assert np.ptp(yaw) > 0.5  # it really turns
    fwd = np.stack([-np.sin(yaw), np.cos(yaw)], axis=1)
    left = np.stack([-np.cos(yaw), -np.sin(yaw)], axis=1)
    assert np.allclose((world[:, :2] * fwd).sum(axis=1), vx, atol=1e-9)
    assert np.allclose((world[:, :2] * left).sum(axis=1), vy, atol=1e-9)


def test_climbing_radar_range_rate_of_reflectors_above_and_below():
    """A static reflector at elevation el straight ahead closes at vx cos(el) + vz sin(el)
    (closed form from the radar's straight path: y = 0.3 t, z = height(t))."""
    motion = Motion(SpeedProfile.constant(0.3), vertical_knots=VERTICAL)
    refl = reflectors_at([4.0, 4.0, 5.0], azimuths_deg=[0.0, 0.0, 30.0],
                         elevations_deg=[30.0, -25.0, 15.0])  # fmt: skip
    s = make_scenario("demo", refl, frames=5).replace(motion=motion)
    synth = Synthesizer(s)
    for t in (0.3, 0.9, 1.5):
        got = synth.point_truth(t)
        radar = np.array([0.0, 0.3 * t, float(_height(t)[0])])  # lead-in done before 0
        vel = np.array([0.0, 0.3, float(_vz(t))])
        for k, r in enumerate(s.scene.reflectors):
            d = np.asarray(r.position_m) - radar
            rate = -(d / np.linalg.norm(d)) @ vel
            assert got["radial_velocity_mps"][k] == pytest.approx(rate, abs=2e-5)


def test_climb_descend_builtin():
    names = dict(list_scenarios())
    assert "climb-descend" in names
    s = get_scenario("climb-descend")
    assert loads_scenario(scenario_to_toml(s)) == s
    c = s.config
    assert 1 in c.tx_order and c.n_tx == 3  # the elevated TX1 row: elevation is measured
    t0 = np.arange(s.frames) * c.frame_period_s
    v = s.motion.mean_radar_velocity(t0, c.active_frame_time_s)
    assert v[:, 2].max() > 0.14 and v[:, 2].min() < -0.11  # climbs, then descends
    assert np.allclose(v[:, 0], 0.3, atol=1e-3) and np.allclose(v[:, 1], 0.0)
    el = [math.degrees(math.asin(r.position_m[2] / np.linalg.norm(r.position_m)))
          for r in s.scene.reflectors]  # fmt: skip
    assert min(el) < -20 and max(el) > 25  # spread in elevation: vz is observable


def test_vertical_knots_are_checked():
    with pytest.raises(ConfigError, match="vertical velocity"):
        Motion(SpeedProfile.constant(0.3), vertical_knots=((0.0, 0.0), (0.0, 0.1)))
    with pytest.raises(ConfigError, match="vertical_knots"):
        loads_scenario("[motion]\nspeed_knots = [[0.0, 0.3]]\nvertical_knots = [1, 2]\n")


def test_3d_estimate_of_a_climb_against_truth_and_sigma():
    """``--motion 3d`` on the built-in climb (first 12 frames, in memory): vz within a
    millimetre per second of the truth and inside its reported 3 sigma on every frame."""
    s = get_scenario("climb-descend")
    n = 12
    synth = Synthesizer(s, seed=3)
    c = s.config
    t0 = np.arange(n) * c.frame_period_s
    truth = s.motion.mean_radar_velocity(t0, c.active_frame_time_s)
    assert truth[:, 2].max() > 0.14  # it climbs during these frames
    est = make_estimator(c, "phase", {"motion": "3d"})
    rows = [est.process(synth.frame(f), f) for f in range(n)]
    v = np.array([[r.velocity_mps, r.velocity_y_mps, r.velocity_z_mps] for r in rows])
    sig = np.array([[r.velocity_std_mps, r.velocity_y_std_mps, r.velocity_z_std_mps]
                    for r in rows])  # fmt: skip
    err = v - truth
    assert np.all(np.isfinite(err))
    assert np.abs(err[:, 2]).mean() < 1e-3
    assert np.abs(err[:, :2]).mean() < 1e-3
    assert np.all(np.abs(err) <= 3 * sig)
    assert np.all(sig[:, 2] < 3e-3)  # and the sigma is not inflated to cover anything
    # the planar model, blind to vz, is not as good on vx: the climb leaks into it
    planar = make_estimator(c, "phase", {"motion": "planar"})
    rows_p = [planar.process(synth.frame(f), f) for f in range(n)]
    ex_p = np.array([r.velocity_mps for r in rows_p]) - truth[:, 0]
    assert np.abs(ex_p).mean() > 2 * np.abs(err[:, 0]).mean()
