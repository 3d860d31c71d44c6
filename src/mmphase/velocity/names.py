"""The names of the estimation methods, motion models and platform models (no imports: the
command line's choices come from here without loading numpy)."""

from __future__ import annotations

__all__ = ["METHODS", "MOTIONS", "PLATFORMS"]

METHODS = ("phase", "doppler", "doppler-interp")
"""Per-frame radar estimators (:func:`mmphase.velocity.api.make_estimator`)."""

MOTIONS = ("forward", "planar", "3d")
"""Motion models: forward speed along boresight, ``(vx, vy)`` in the horizontal plane,
``(vx, vy, vz)``."""

PLATFORMS = ("holonomic", "diff-drive")
"""Platform models: any direction without a yaw rate, or wheeled without side slip (the yaw
rate from the radar's lateral velocity and its mount)."""
