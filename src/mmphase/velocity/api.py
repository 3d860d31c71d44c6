"""Making an estimator and running it over frames or a capture."""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from typing import Any

import numpy as np

from mmphase.errors import ConfigError
from mmphase.radar.config import RadarConfig
from mmphase.radar.mount import Mount
from mmphase.velocity.base import Estimator
from mmphase.velocity.doppler import DopplerEstimator
from mmphase.velocity.names import METHODS
from mmphase.velocity.phase import PhaseEstimator
from mmphase.velocity.results import FrameEstimate


def make_estimator(config: RadarConfig, method: str = "phase", **options: Any) -> Estimator:
    """A per-frame estimator carrying state across frames.

    Parameters
    ----------
    config : RadarConfig
    method : {"phase", "doppler", "doppler-interp"}
    **options
        Options of :class:`PhaseEstimator` / :class:`DopplerEstimator` (those that do not
        apply to the chosen method are ignored by the Doppler baselines).

    Returns
    -------
    Estimator
        ``.process(cube, frame_index)`` and ``.process_raw(values, frame_index)`` return a
        :class:`FrameEstimate`.

    Examples
    --------
    >>> from mmphase.radar.config import example_config
    >>> est = make_estimator(example_config(loops_per_frame=64), "phase", peaks=3)
    >>> est.method
    'phase'
    """
    if method == "phase":
        mount = options.get("mount")
        if mount is not None and not isinstance(mount, Mount):  # a manifest's [fwd, left, yaw]
            options = {**options, "mount": Mount(*mount)}
        return PhaseEstimator(config, **options)
    if method in ("doppler", "doppler-interp"):
        return DopplerEstimator(config, interpolate=method == "doppler-interp", **options)
    raise ConfigError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")


def estimate_frames(
    frames: Iterable[np.ndarray],
    config: RadarConfig,
    method: str = "phase",
    *,
    start: int = 0,
    **options: Any,
) -> Iterator[FrameEstimate]:
    """Estimate a sequence of complex cubes (frame indices from ``start``)."""
    est = make_estimator(config, method, **options)
    for i, cube in enumerate(frames, start):
        yield est.process(cube, i)


def estimate_capture(
    capture: Any,
    config: RadarConfig | None = None,
    method: str = "phase",
    *,
    progress: bool = False,
    start: int = 0,
    stop: int | None = None,
    estimator: Estimator | None = None,
    **options: Any,
) -> Iterator[FrameEstimate]:
    """Estimate every frame of a capture, streaming (memory independent of its length).

    Parameters
    ----------
    capture : Capture
        From :func:`mmphase.radar.capture.open_capture` (``raw_frame(i)`` is used when present,
        else ``frame(i)``).
    config : RadarConfig, optional
        Default ``capture.config``.
    method : str
        ``phase``, ``doppler`` or ``doppler-interp``.
    progress : bool
        Progress bar on stderr (quiet when not a terminal).
    start, stop : int
        Frame range.
    estimator : Estimator, optional
        Use this estimator instead of making one.
    **options
        Options of :func:`make_estimator`.

    Yields
    ------
    FrameEstimate
    """
    config = config if config is not None else capture.config
    est = estimator if estimator is not None else make_estimator(config, method, **options)
    n = len(capture)
    stop = n if stop is None else min(stop, n)
    indices = range(max(start, 0), stop)
    if progress:
        from tqdm import tqdm

        indices = tqdm(
            indices, file=sys.stderr, disable=None, unit="frame", desc=f"estimate ({est.method})"
        )
    raw = hasattr(capture, "raw_frame")
    for i in indices:
        if raw:
            yield est.process_raw(capture.raw_frame(i), i)
        else:
            yield est.process(capture.frame(i), i)
