"""Making an estimator and running it over frames or a capture."""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Container, Iterable, Iterator, Mapping
from typing import Any

import numpy as np

from mmphase.errors import ConfigError
from mmphase.radar.config import RadarConfig
from mmphase.velocity.base import Estimator
from mmphase.velocity.doppler import DopplerEstimator
from mmphase.velocity.names import METHODS
from mmphase.velocity.options import DopplerOptions, PhaseOptions, estimator_options
from mmphase.velocity.phase import PhaseEstimator
from mmphase.velocity.results import INCOMPLETE, FrameEstimate

Options = PhaseOptions | DopplerOptions | Mapping[str, Any] | None
"""What :func:`make_estimator` takes: the method's options, or a flat keyword mapping of them
(:func:`mmphase.velocity.options.estimator_options`), or None for the defaults."""


def make_estimator(
    config: RadarConfig, method: str = "phase", options: Options = None
) -> Estimator:
    """A per-frame estimator carrying state across frames: the one way to make one.

    Parameters
    ----------
    config : RadarConfig
    method : {"phase", "doppler", "doppler-interp"}
    options : PhaseOptions, DopplerOptions or mapping, optional
        The method's options; a mapping is read by
        :func:`mmphase.velocity.options.estimator_options` (the Doppler baselines ignore
        the phase method's keys).

    Returns
    -------
    Estimator
        ``.process(cube, frame_index)`` and ``.process_raw(values, frame_index)`` return a
        :class:`FrameEstimate`.

    Raises
    ------
    ConfigError
        An unknown method or option, a value out of range, options of another method.

    Examples
    --------
    >>> from mmphase.radar.config import example_config
    >>> est = make_estimator(example_config(loops_per_frame=64), "phase", {"peaks": 3})
    >>> est.method
    'phase'
    """
    if method not in METHODS:
        raise ConfigError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    if options is None or isinstance(options, Mapping):
        options = estimator_options(method, options)
    if method == "phase":
        if not isinstance(options, PhaseOptions):
            raise ConfigError(f"method phase needs PhaseOptions, got {type(options).__name__}")
        return PhaseEstimator(config, options)
    if isinstance(options, PhaseOptions):  # the Doppler baselines share the front end only
        options = DopplerOptions(front=options.front)
    return DopplerEstimator(config, options, interpolate=method == "doppler-interp")


def estimate_frames(
    frames: Iterable[np.ndarray],
    config: RadarConfig,
    method: str = "phase",
    options: Options = None,
    *,
    start: int = 0,
) -> Iterator[FrameEstimate]:
    """Estimate a sequence of complex cubes (frame indices from ``start``)."""
    est = make_estimator(config, method, options)
    for i, cube in enumerate(frames, start):
        yield est.process(cube, i)


class SkipFrames:
    """An estimator that gives ``frames`` the status ``"incomplete"`` and no estimate,
    without showing them to ``estimator`` (whose tracks zeros would disturb); every
    other frame and attribute is the estimator's own.

    Parameters
    ----------
    estimator : Estimator
    frames : container of int
        Frame indices that did not arrive whole (a recording's holes, zero-filled).
    """

    def __init__(self, estimator: Estimator, frames: Container[int]) -> None:
        self.estimator = estimator
        self.frames = frames

    def __getattr__(self, name: str) -> Any:
        return getattr(self.estimator, name)

    def _skipped(self, index: int) -> FrameEstimate:
        est = self.estimator
        nan = float("nan")
        time_s = index * est.config.frame_period_s
        motion = getattr(est, "motion", "forward")
        return FrameEstimate(index, time_s, nan, nan, 0, INCOMPLETE, [], est.method, motion)

    def process_raw(self, values: Any, index: int) -> FrameEstimate:
        if index in self.frames:
            return self._skipped(index)
        return self.estimator.process_raw(values, index)

    def process(self, cube: Any, index: int) -> FrameEstimate:
        if index in self.frames:
            return self._skipped(index)
        return self.estimator.process(cube, index)


def mark_incomplete(rows: Iterable[FrameEstimate], frames: Container[int]) -> list[FrameEstimate]:
    """``rows`` with those of ``frames`` given the status ``"incomplete"`` and no
    velocity: for estimates made without :class:`SkipFrames` (the learned method), whose
    answer for a zero-filled frame is not an estimate."""
    nan = float("nan")

    def marked(r: FrameEstimate) -> FrameEstimate:
        return dataclasses.replace(
            r, status=INCOMPLETE, velocity_mps=nan, velocity_std_mps=nan,
            velocity_y_mps=nan, velocity_y_std_mps=nan,
        )  # fmt: skip

    return [marked(r) if r.frame in frames else r for r in rows]


def estimate_capture(
    capture: Any,
    config: RadarConfig | None = None,
    method: str = "phase",
    options: Options = None,
    *,
    progress: bool = False,
    start: int = 0,
    stop: int | None = None,
    estimator: Estimator | None = None,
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
    options : PhaseOptions, DopplerOptions or mapping, optional
        Of :func:`make_estimator`.
    progress : bool
        Progress bar on stderr (quiet when not a terminal).
    start, stop : int
        Frame range.
    estimator : Estimator, optional
        Use this estimator instead of making one.

    Yields
    ------
    FrameEstimate
    """
    config = config if config is not None else capture.config
    est = estimator if estimator is not None else make_estimator(config, method, options)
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
