"""Where the radar sits on its platform: position and boresight in the platform frame.

The platform frame is REP 103 (x forward, y left, z up); a differential-drive robot's
origin is the centre of its axle. Used by the simulator (the radar's rigid motion), by
odometry (the platform's trajectory, the no-side-slip yaw rate) and by the command line
(``--mount FWD,LEFT[,YAW_DEG]``).

>>> Mount.parse("0.30,0")
Mount(forward_m=0.3, left_m=0.0, yaw_deg=0.0)
>>> Mount().is_identity
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mmphase.errors import ConfigError


@dataclass(frozen=True)
class Mount:
    """The radar's pose in the platform frame.

    Parameters
    ----------
    forward_m, left_m : float
        Position of the radar's origin in the platform frame, m.
    yaw_deg : float
        Boresight relative to the platform's forward axis, degrees, counter-clockwise
        (positive: the radar looks to the left).
    """

    forward_m: float = 0.0
    left_m: float = 0.0
    yaw_deg: float = 0.0

    def __post_init__(self) -> None:
        for name in ("forward_m", "left_m", "yaw_deg"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ConfigError(f"mount: {name} must be finite, got {value}")
            object.__setattr__(self, name, value)

    @property
    def is_identity(self) -> bool:
        """True when the radar is the platform's origin, looking forward."""
        return self.forward_m == 0.0 and self.left_m == 0.0 and self.yaw_deg == 0.0

    @classmethod
    def parse(cls, text: str) -> Mount:
        """``FWD,LEFT[,YAW_DEG]`` (metres, metres, degrees), as the ``--mount`` options take.

        Raises
        ------
        ConfigError
            Not two or three finite numbers.
        """
        try:
            parts = [float(x) for x in str(text).split(",")]
        except ValueError:
            raise ConfigError(f"--mount {text!r}: expected FWD,LEFT[,YAW_DEG] numbers") from None
        if len(parts) not in (2, 3) or not all(math.isfinite(x) for x in parts):
            raise ConfigError(f"--mount {text!r}: expected two or three finite numbers")
        return cls(*parts)
