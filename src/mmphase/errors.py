"""Exceptions for errors a user can cause.

Every error that comes from the user's input (a missing file, a malformed config
line, a recording whose size does not fit its config, a closed port) is raised as a
subclass of :class:`MmphaseError` with a message that names the file, the line or the
expected size. The command line prints the message on stderr and exits with status 2,
without a traceback.
"""

from __future__ import annotations


class MmphaseError(Exception):
    """Base class of every user-facing error of the project."""


class ConfigError(MmphaseError):
    """A radar configuration is missing, malformed or outside hardware limits."""


class CaptureError(MmphaseError):
    """A raw ADC capture does not fit its configuration or cannot be read."""


class DataError(MmphaseError):
    """A truth, IMU or estimate file is malformed."""


class StreamError(MmphaseError):
    """The live DCA1000 link failed: a closed port, a board that does not answer."""
