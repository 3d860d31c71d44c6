"""Truth sensors of a simulated recording: per-frame ground truth, a Vicon export, an IMU log.

All three are computed from the same :class:`~mmphase.sim.trajectory.PlatformPath` as the
radar samples, so they agree with the capture exactly (up to their stated noise).

- Ground truth (``groundtruth.csv``): ``frame,time_s,velocity_mps``, the exact mean
  forward velocity (speed + vibration) over ``[time_s, time_s + active_frame_time_s]``.
- Vicon (``vicon.csv``): a Nexus "Trajectories" export at ``vicon_rate_hz`` of three
  markers on the platform, millimetres, in Vicon world axes rotated so that the motion is
  ``vicon_axes_deg`` off the Vicon X axis; Vicon time = radar time + ``time_offset_s``.
- IMU (``imu.csv``): MPU6050-like, body axes x forward, y left, z up, on the radar clock,
  starting ``imu_still_s`` before the platform moves. The accelerometer reads specific
  force (``az = +g`` at rest); each sample is the mean over its sampling interval (a
  low-pass filter), so integrating it reproduces the speed.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass

import numpy as np

from mmphase.sim.scenario import Scenario
from mmphase.sim.trajectory import PlatformPath, forward_axis, right_axis

GRAVITY_MPS2 = 9.80665

MARKERS_BODY_M = (
    ("M1", (0.0, 0.0, 0.12)),
    ("M2", (0.15, -0.10, 0.10)),
    ("M3", (-0.15, -0.10, 0.10)),
)
"""Marker names and positions on the platform: (right, forward, up) from the radar, m."""


@dataclass(frozen=True)
class SensorTiming:
    """When the truth sensors start, on the radar clock."""

    motion_start_s: float
    vicon_start_s: float
    imu_start_s: float
    end_s: float

    @property
    def time_offset_s(self) -> float:
        """Vicon time minus radar time (positive: the Vicon starts first)."""
        return -self.vicon_start_s


def sensor_timing(scenario: Scenario) -> SensorTiming:
    """Start and end times of the Vicon and IMU logs for ``scenario``."""
    rest = scenario.motion.rest_until_s
    first = min(0.0, rest) if math.isfinite(rest) else 0.0
    sn = scenario.sensors
    return SensorTiming(
        motion_start_s=rest if math.isfinite(rest) else math.inf,
        vicon_start_s=first - sn.vicon_lead_s,
        imu_start_s=first - sn.imu_still_s,
        end_s=scenario.duration_s + 0.5,
    )


def groundtruth_table(scenario: Scenario, frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Frame start times (s) and true mean forward velocities (m/s) of ``frames`` frames."""
    c = scenario.config
    times = np.arange(frames) * c.frame_period_s
    vel = scenario.motion.mean_forward_velocity(times, c.active_frame_time_s)
    return times, vel


def groundtruth_csv(times: np.ndarray, velocity: np.ndarray) -> str:
    """``groundtruth.csv`` text."""
    buf = io.StringIO()
    buf.write("frame,time_s,velocity_mps\n")
    for k, (t, v) in enumerate(zip(times, velocity, strict=True)):
        buf.write(f"{k},{t:.9f},{v:.9f}\n")
    return buf.getvalue()


def marker_positions(path: PlatformPath, t: np.ndarray) -> np.ndarray:
    """World positions of the markers at radar times ``t``, shape ``(markers, T, 3)``, m."""
    radar = path.position(t)
    psi = path.heading(t)
    right, fwd = right_axis(psi), forward_axis(psi)
    up = np.array([0.0, 0.0, 1.0])
    return np.stack([radar + ox * right + oy * fwd + oz * up for _, (ox, oy, oz) in MARKERS_BODY_M])


def vicon_rotation(scenario: Scenario) -> np.ndarray:
    """3x3 rotation from simulator world axes to Vicon axes."""
    psi0 = float(scenario.motion.heading_rad(0.0))
    # world direction of forward motion at t=0 is angle (90 deg + psi0) from world x
    alpha = math.radians(scenario.sensors.vicon_axes_deg) - (math.pi / 2 + psi0)
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array([[ca, -sa, 0.0], [sa, ca, 0.0], [0.0, 0.0, 1.0]])


def vicon_csv(scenario: Scenario, path: PlatformPath, timing: SensorTiming, seed: int) -> str:
    """``vicon.csv`` text (Nexus Trajectories export, see the module doc)."""
    sn = scenario.sensors
    rate = sn.vicon_rate_hz
    n = math.floor((timing.end_s - timing.vicon_start_s) * rate) + 1
    t = timing.vicon_start_s + np.arange(n) / rate
    world = marker_positions(path, t)  # (M, T, 3)
    rot = vicon_rotation(scenario)
    vicon = world @ rot.T + np.asarray(sn.vicon_origin_m)
    rng = np.random.default_rng([seed, 2])
    vicon = vicon + rng.normal(0.0, sn.vicon_noise_m, size=vicon.shape)
    mm = vicon * 1e3
    missing = rng.random(size=mm.shape[:2]) < sn.vicon_dropout  # (M, T)
    names = [name for name, _ in MARKERS_BODY_M]
    buf = io.StringIO()
    buf.write("Trajectories\n")
    buf.write(f"{rate:g}\n")
    buf.write(",," + ",".join(f"mmphase:{name},," for name in names) + "\n")
    buf.write("Frame,Sub Frame" + ",X,Y,Z" * len(names) + "\n")
    buf.write(",," + ",".join(["mm"] * 3 * len(names)) + "\n")
    for k in range(n):
        cells = [str(k + 1), "0"]
        for m in range(len(names)):
            if missing[m, k]:
                cells += ["", "", ""]
            else:
                cells += [f"{x:.4f}" for x in mm[m, k]]
        buf.write(",".join(cells) + "\n")
    return buf.getvalue()


def imu_table(
    scenario: Scenario, timing: SensorTiming, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """IMU samples: times ``(T,)`` s, accelerometer ``(T, 3)`` m/s^2, gyro ``(T, 3)`` rad/s."""
    sn = scenario.sensors
    motion = scenario.motion
    dt = 1.0 / sn.imu_rate_hz
    n = math.floor((timing.end_s - timing.imu_start_s) / dt) + 1
    t = timing.imu_start_s + np.arange(n) * dt
    # mean forward acceleration over each sampling interval (exact from the velocity)
    ax = (motion.forward_velocity(t) - motion.forward_velocity(t - dt)) / dt
    speed = motion.effective_speed.speed(t)
    yaw_rate = motion.yaw_rate_rps(t)
    ay = speed * yaw_rate  # centripetal, toward the inside of a left turn (+y)
    az = np.full(n, GRAVITY_MPS2)
    rng = np.random.default_rng([seed, 3])
    acc = np.stack([ax, ay, az], axis=1) + np.asarray(sn.accel_bias_mps2)
    acc += rng.normal(0.0, sn.accel_noise_mps2, size=acc.shape)
    gyro = np.stack([np.zeros(n), np.zeros(n), yaw_rate], axis=1) + np.asarray(sn.gyro_bias_radps)
    gyro += rng.normal(0.0, sn.gyro_noise_radps, size=gyro.shape)
    return t, acc, gyro


def imu_csv(t: np.ndarray, acc: np.ndarray, gyro: np.ndarray) -> str:
    """``imu.csv`` text."""
    buf = io.StringIO()
    buf.write("time_s,ax_mps2,ay_mps2,az_mps2,gx_radps,gy_radps,gz_radps\n")
    for k in range(len(t)):
        a, g = acc[k], gyro[k]
        buf.write(f"{t[k]:.6f},{a[0]:.6f},{a[1]:.6f},{a[2]:.6f},{g[0]:.7f},{g[1]:.7f},{g[2]:.7f}\n")
    return buf.getvalue()
