"""The names of the estimation methods, motion models and platform models, and the bounds
of the detection threshold (no imports: the command line's choices come from here without
loading numpy)."""

from __future__ import annotations

__all__ = ["METHODS", "MIN_SNR_DB_RANGE", "MOTIONS", "PLATFORMS"]

METHODS = ("phase", "doppler", "doppler-interp")
"""Per-frame radar estimators (:func:`mmphase.velocity.api.make_estimator`)."""

MOTIONS = ("forward", "planar", "3d")
"""Motion models: forward speed along boresight, ``(vx, vy)`` in the horizontal plane,
``(vx, vy, vz)``."""

PLATFORMS = ("holonomic", "diff-drive")
"""Platform models: any direction without a yaw rate, or wheeled without side slip (the yaw
rate from the radar's lateral velocity and its mount)."""

MIN_SNR_DB_RANGE = (-100.0, 200.0)
"""Bounds of the detection threshold ``min_snr_db``, dB: wider than any map's dynamic range
(int16 samples and the FFTs' gains stay below 200 dB), and a power ratio a float holds."""
