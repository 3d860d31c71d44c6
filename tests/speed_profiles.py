"""Speed profiles and a config shared by the tests of evaluation and clock alignment."""

from __future__ import annotations

import math

import numpy as np

from mmphase.radar.config import RadarConfig, example_config
from mmphase.velocity.results import ForwardVelocity

PERIOD = 0.1


def config(**kw) -> RadarConfig:
    return example_config(**{"loops_per_frame": 128, "frame_period_s": PERIOD, **kw})


def staircase(t: np.ndarray) -> np.ndarray:
    """Speeds 0.03 -> 0.6 m/s in 2.5 s steps with 0.5 m/s^2 smooth (cosine) transitions."""
    levels = [0.0, 0.03, 0.1, 0.2, 0.3, 0.45, 0.6, 0.25, 0.05, 0.0]
    out = np.zeros_like(t)
    for k in range(1, len(levels)):
        t0 = 1.0 + 2.5 * (k - 1)
        dv = levels[k] - levels[k - 1]
        dur = max(abs(dv) / 0.5 * math.pi / 2, 0.05)
        u = np.clip((t - t0) / dur, 0, 1)
        out += dv * (0.5 - 0.5 * np.cos(np.pi * u))
    return out


def mocap_signal(offset_start: float = -3.0, duration: float = 30.0) -> ForwardVelocity:
    """Truth on a motion-capture clock that started 3 s before the radar (100 Hz)."""
    tm = np.arange(0.0, duration, 0.01)
    return ForwardVelocity(tm, staircase(tm + offset_start), np.array([1.0, 0, 0]), "mocap")


# ====================================================================== metrics
