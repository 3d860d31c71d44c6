"""Where the radar sits on its platform: position and boresight in the platform frame.

The platform frame is REP 103 (x forward, y left, z up); a differential-drive robot's
origin is the centre of its axle. Used by the simulator (the radar's rigid motion), by
the estimator (the no-side-slip yaw rate), by odometry (the platform's trajectory) and by
the command line (``--mount FWD,LEFT[,YAW_DEG]``, read by :func:`parse_mount`).

>>> parse_mount("0.30,0")
Mount(forward_m=0.3, left_m=0.0, yaw_deg=0.0)
>>> Mount().is_identity
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mmphase.errors import ConfigError

__all__ = ["MAX_OFFSET_M", "MAX_YAW_DEG", "Mount", "parse_mount"]

MAX_OFFSET_M = 100.0
"""Largest ``|forward_m|`` and ``|left_m|``, m: beyond any platform."""

MAX_YAW_DEG = 180.0
"""Largest ``|yaw_deg|``, degrees."""


@dataclass(frozen=True)
class Mount:
    """The radar's pose in the platform frame.

    Parameters
    ----------
    forward_m, left_m : float
        Position of the radar's origin in the platform frame, m, within
        +-:data:`MAX_OFFSET_M`.
    yaw_deg : float
        Boresight relative to the platform's forward axis, degrees, counter-clockwise
        (positive: the radar looks to the left), within +-:data:`MAX_YAW_DEG`.

    Raises
    ------
    ConfigError
        A value that is not finite or beyond its limit (the message names ``mount``).
    """

    forward_m: float = 0.0
    left_m: float = 0.0
    yaw_deg: float = 0.0

    def __post_init__(self) -> None:
        for name, limit, unit in (
            ("forward_m", MAX_OFFSET_M, "m"),
            ("left_m", MAX_OFFSET_M, "m"),
            ("yaw_deg", MAX_YAW_DEG, "deg"),
        ):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ConfigError(f"mount: {name} must be finite, got {value}")
            if abs(value) > limit:
                raise ConfigError(f"mount: {name} must be within +-{limit:g} {unit}, got {value:g}")
            object.__setattr__(self, name, value)

    @property
    def is_identity(self) -> bool:
        """True when the radar is the platform's origin, looking forward."""
        return self.forward_m == 0.0 and self.left_m == 0.0 and self.yaw_deg == 0.0

    def as_tuple(self) -> tuple[float, float, float]:
        """``(forward_m, left_m, yaw_deg)``, as a manifest or a JSON record holds it."""
        return (self.forward_m, self.left_m, self.yaw_deg)

    @property
    def yaw_rad(self) -> float:
        """``yaw_deg`` in radians."""
        return math.radians(self.yaw_deg)


def parse_mount(text: str) -> Mount:
    """``FWD,LEFT[,YAW_DEG]`` (metres, metres, degrees) to a :class:`Mount`.

    Raises
    ------
    ConfigError
        Not two or three finite numbers, or a value beyond the limits of :class:`Mount`.

    Examples
    --------
    >>> parse_mount("0.3,-0.1,90")
    Mount(forward_m=0.3, left_m=-0.1, yaw_deg=90.0)
    """
    what = f"mount: must be FWD,LEFT[,YAW_DEG] (finite m, m, deg), got {text!r}"
    try:
        parts = [float(x) for x in str(text).split(",")]
    except ValueError:
        raise ConfigError(what) from None
    if len(parts) not in (2, 3) or not all(math.isfinite(x) for x in parts):
        raise ConfigError(what)
    return Mount(*parts)
