"""The IMU samples between the previous radar frame and this one, on a fixed-size window.

The network's IMU branch sees, for frame ``k``, the accelerometer and gyro between the
centres of frames ``k - 1`` and ``k`` (the radar's velocity of a frame is its mean over the
chirps, so the frame centre is where it applies), resampled to ``n_samples`` evenly
spaced points by linear interpolation, with gravity removed from the z axis (the
accelerometer reads specific force, +g on z at rest; tilt and biases are left to the
network). Frame 0 takes the frame period before it.

Examples
--------
>>> import numpy as np
>>> from mmphase.velocity.imu import ImuLog
>>> t = np.arange(0.0, 2.0, 0.005)
>>> acc = np.tile([0.5, 0.0, 9.80665], (t.size, 1))
>>> log = ImuLog(t, acc, np.zeros((t.size, 3)))
>>> w = imu_windows(log, np.array([0.5, 0.6, 0.7]), n_samples=4)
>>> w.shape, float(w[1, 0, 0]), float(abs(w[1, 0, 2])) < 1e-9
((3, 4, 6), 0.5, True)
"""

from __future__ import annotations

import numpy as np

from mmphase.errors import DataError
from mmphase.velocity.imu import STANDARD_GRAVITY, ImuLog

__all__ = ["frame_centres_s", "imu_windows"]


def frame_centres_s(config, n_frames: int, start: int = 0) -> np.ndarray:
    """Radar-clock times of the centres of frames ``start .. start + n_frames - 1``, s.

    Frame ``k`` starts at ``k * frame_period_s`` (the estimate tables' ``time_s``) and its
    chirps last ``active_frame_time_s``.
    """
    k = np.arange(start, start + n_frames, dtype=np.float64)
    return k * config.frame_period_s + 0.5 * config.active_frame_time_s


def imu_windows(
    imu: ImuLog,
    frame_times_s: np.ndarray,
    *,
    n_samples: int = 16,
    first_window_s: float | None = None,
) -> np.ndarray:
    """Per frame, the IMU between the previous frame time and this one.

    Parameters
    ----------
    imu : ImuLog
        Accelerometer (specific force, m/s^2) and gyro (rad/s) in body axes (x forward,
        y left, z up), on the radar clock.
    frame_times_s : ndarray, shape ``(frame,)``
        Increasing frame times (e.g. :func:`frame_centres_s`), s.
    n_samples : int
        Points per window.
    first_window_s : float, optional
        Length of frame 0's window, s (default: the first frame spacing, or 0.1 s).

    Returns
    -------
    ndarray of float32, shape ``(frame, n_samples, 6)``
        ``ax, ay, az - g, gx, gy, gz`` at ``n_samples`` evenly spaced times from the
        previous frame time (exclusive) to this one (inclusive). Times outside the log
        take its first or last sample.

    Raises
    ------
    DataError
        The log does not overlap the frames at all.
    """
    t = np.asarray(frame_times_s, dtype=np.float64)
    if n_samples < 1:
        raise ValueError(f"n_samples must be >= 1, got {n_samples}")
    if t.size == 0:
        return np.zeros((0, n_samples, 6), np.float32)
    if imu.time_s[-1] < t[0] or imu.time_s[0] > t[-1]:
        raise DataError(
            f"{imu.source}: the IMU log ({imu.time_s[0]:.3f}..{imu.time_s[-1]:.3f} s) does not "
            f"overlap the radar frames ({t[0]:.3f}..{t[-1]:.3f} s)"
        )
    if first_window_s is None:
        first_window_s = float(t[1] - t[0]) if t.size > 1 else 0.1
    prev = np.concatenate([[t[0] - first_window_s], t[:-1]])
    frac = np.arange(1, n_samples + 1) / n_samples  # (S,)
    times = prev[:, None] + (t - prev)[:, None] * frac[None, :]  # (F, S)
    data = np.concatenate([imu.accel_mps2, imu.gyro_radps], axis=1)  # (N, 6)
    out = np.empty((t.size, n_samples, 6), np.float32)
    for c in range(6):
        out[:, :, c] = np.interp(times, imu.time_s, data[:, c])
    out[:, :, 2] -= STANDARD_GRAVITY
    return out
