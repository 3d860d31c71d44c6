"""mmphase: ego-velocity from the phase of static reflectors in raw mmWave radar data."""

from mmphase.errors import CaptureError, ConfigError, DataError, MmphaseError, StreamError

__version__ = "0.1.0"

__all__ = [
    "CaptureError",
    "ConfigError",
    "DataError",
    "MmphaseError",
    "StreamError",
    "__version__",
]
