"""Do the data fit the config? Checks of a raw ADC stream from the data themselves.

A wrong ``numAdcSamples``, chirp count, RX mask, lane layout, I/Q order or real/complex
setting gives misaligned frames without any error: the bytes are read, just as something
else. These checks look at a few frames of the raw int16 stream and say what the data
look like instead.

- **Periodicity** (:func:`stream_period`): the TX-to-RX leakage, the ADC DC offsets and
  the static scene make every loop of chirps nearly the same, so the stream repeats every
  ``chirps x RX x samples x values-per-sample`` int16 values (one loop). The normalised
  autocorrelation of the stream at the config's loop length is ~1 for a capture that fits
  (0.996 for the real AWR1843 capture in ``shared/``); a wrong length gives a low value,
  and the lags where it is high tell the true loop length, from which
  :func:`explain_period` derives the samples / RX / chirps / real-complex that fit.
- **Spectrum symmetry** (:func:`iq_asymmetry`): with complex1x output the image band is
  filtered, so a capture decoded with the right I/Q order and lane layout has most of its
  energy in the lower half of the range spectrum; the wrong I/Q order mirrors it into the
  upper half, a wrong lane layout or real data read as complex spreads it evenly.
  :func:`check_values` decodes the frames with the config and with the other I/Q order
  and lane layout and reports when another reading fits better.
- **Frame size from bursts** (:func:`frame_bytes_from_bursts`): the radar sends each frame
  as a burst and is silent until the next one, so the byte offsets at which bursts start
  are (to a packet) multiples of the true frame size (live streams only).

All functions are pure (arrays in, numbers out) except :class:`MismatchMonitor`, which
collects the first frames of a stream and runs the checks once.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mmphase.radar.packets import PAYLOAD_BYTES

MIN_PERIOD_CORRELATION = 0.5
"""Below this normalised autocorrelation at the config's loop length, the data do not
repeat as the config says."""

MIN_ASYMMETRY = 0.3
"""log10 of lower-half / upper-half energy of a clearly one-sided spectrum (x2)."""

MAX_CHECK_VALUES = 1 << 20
"""int16 values (2 MB) that the periodicity and chirp-edge checks look at, at most."""

SPECTRUM_FRAMES = 1
"""Frames decoded for the spectrum-symmetry check."""

CLEAR_ASYMMETRY = 0.15
"""At or above this asymmetry the config's reading is taken as right (0.3-0.75 in the
simulator's scenes, 0.39 for a frame of the real AWR1843 capture)."""


@dataclass
class Finding:
    """One way the data do not fit the config.

    Attributes
    ----------
    kind : str
        ``"period"``, ``"iq"``, ``"layout"``, ``"complex"`` or ``"frame_size"``.
    message : str
        What is wrong and what the data look like instead (one sentence).
    """

    kind: str
    message: str


@dataclass
class MismatchReport:
    """The outcome of the checks: ``ok`` when nothing was found."""

    findings: list[Finding] = field(default_factory=list)
    measures: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.findings

    def text(self) -> str:
        """One line: the findings, or that the data fit."""
        if self.ok:
            return "the data fit the config"
        return "the data do not fit the config: " + "; ".join(f.message for f in self.findings)


def autocorrelation(values: np.ndarray, max_lag: int) -> np.ndarray:
    """Normalised autocorrelation of a 1-D signal for lags ``0..max_lag``.

    Parameters
    ----------
    values : np.ndarray
        Shape ``(n,)``, any real dtype (the raw int16 stream); the mean is removed.
    max_lag : int
        Largest lag, < n.

    Returns
    -------
    np.ndarray
        Shape ``(max_lag + 1,)``; 1 at lag 0, corrected for the shrinking overlap.
    """
    import scipy.fft

    x = np.asarray(values, dtype=np.float32)
    x = x - x.mean(dtype=np.float64)
    n = x.size
    size = scipy.fft.next_fast_len(n + max_lag + 1, real=True)
    spectrum = scipy.fft.rfft(x, size)
    r = scipy.fft.irfft(spectrum * np.conj(spectrum), size)[: max_lag + 1].astype(np.float64)
    if r[0] <= 0:
        return np.zeros(max_lag + 1)
    r = r / r[0] * n / (n - np.arange(max_lag + 1))
    return r


def stream_period(values: np.ndarray, expected: int, *, min_lag: int = 16) -> tuple[float, int]:
    """Autocorrelation at the ``expected`` period and the period the data show.

    Returns
    -------
    at_expected : float
        Normalised autocorrelation at lag ``expected``.
    period : int
        The smallest lag whose autocorrelation is within 2 % of the best lag's in
        ``[min_lag, 4 x expected]`` (the data's fundamental repeat, in int16 values).
    """
    max_lag = min(max(4 * expected, 32768), values.size // 2)
    r = autocorrelation(values, max_lag)
    at_expected = float(r[expected]) if expected <= max_lag else float("nan")
    search = r[min_lag:]
    best = float(search.max())
    period = int(np.flatnonzero(search >= best - 0.02 * abs(best))[0]) + min_lag
    return at_expected, period


def explain_period(period: int, config, r_of_lag=None, limit: int = 8) -> list[str]:
    """Readings of a repeat of ``period`` int16 values, one config value changed each.

    Multiples of ``period`` up to ``limit`` are tried (the fundamental may be a chirp of a
    multi-TX loop); each text says which value would make one loop that long.

    Examples
    --------
    >>> from mmphase.radar.config import example_config
    >>> c = example_config(num_samples=64)  # 2 chirps/loop x 4 RX x 64 complex samples
    >>> explain_period(2048, c)[0]
    'numAdcSamples 128 (with 2 chirps x 4 RX, complex)'
    """
    c = config
    chirps, rx, n, v = c.chirps_per_loop, c.n_rx, c.num_samples, c.values_per_sample
    kind = "complex" if c.is_complex else "real"
    out: list[str] = []
    for k in range(1, limit + 1):
        lag = k * period
        if lag % (chirps * rx * v) == 0 and lag // (chirps * rx * v) != n:
            out.append(
                f"numAdcSamples {lag // (chirps * rx * v)} (with {chirps} chirps x {rx} RX, {kind})"
            )
        if lag % (rx * n * v) == 0 and lag // (rx * n * v) not in (chirps, 0):
            out.append(
                f"{lag // (rx * n * v)} chirps per loop (with {rx} RX x {n} samples, {kind})"
            )
        if (
            lag % (chirps * n * v) == 0
            and lag // (chirps * n * v) in (1, 2, 3, 4)
            and lag // (chirps * n * v) != rx
        ):
            out.append(f"{lag // (chirps * n * v)} RX (with {chirps} chirps x {n} samples, {kind})")
        if lag == chirps * rx * n * (2 if v == 1 else 1):
            other = "real" if c.is_complex else "complex"
            out.append(f"{other} samples (with {chirps} chirps x {rx} RX x {n} samples)")
        if out:
            return out
    return out


def chirp_edges(values: np.ndarray, config) -> tuple[float, float]:
    """How the sample-to-sample jumps of the stream sit on the config's chirp blocks.

    Within one RX block of a chirp (2-lane layout: ``numAdcSamples`` samples of one RX)
    the signal is a smooth sum of beat tones; at a block edge it restarts. The jump
    ``|x[i + g] - x[i]|`` (``g`` = the values of one sample group, 4 for complex 2-lane)
    folded over one loop of the config is high at the true edges only.

    Returns
    -------
    edges_seen : float
        Fraction of the config's block edges with a jump above 3 x the median (1 when
        the samples per chirp are right; ~0.5 when the config has half the true number).
    interior : float
        Largest jump inside the config's blocks over the median edge jump (< 0.3 when
        right; ~1 when the config has more samples than the data).
    """
    c = config
    group = 4 if c.is_complex else 2
    block = c.num_samples * c.values_per_sample
    loop = c.chirps_per_loop * c.chirp_values
    x = np.asarray(values, dtype=np.float64)
    n = (x.size - group) // loop * loop
    if n < loop:
        return float("nan"), float("nan")
    jump = np.abs(x[group : group + n] - x[:n]).reshape(-1, loop).mean(axis=0)
    # jump[i] compares i + group with i: an edge at b shows at b - group .. b - 1
    base = float(np.median(jump)) or 1e-12
    edges = np.arange(block, loop + 1, block) % loop
    window = (edges[:, None] - 1 - np.arange(group)[None, :]) % loop
    strength = jump[window].max(axis=1)
    interior = np.ones(loop, bool)
    interior[window.ravel()] = False
    seen = float(np.mean(strength > 3 * base))
    inside = float(jump[interior].max() - base) / max(float(np.median(strength)) - base, 1e-12)
    return seen, inside


def _decode(values: np.ndarray, config) -> np.ndarray:
    from mmphase.radar.capture import decode_frame

    frames = values.reshape(-1, config.frame_values)
    return np.stack([decode_frame(f, config) for f in frames])


def iq_asymmetry(cube: np.ndarray) -> float:
    """log10 of the energy in the lower half of the range spectrum over the upper half.

    Parameters
    ----------
    cube : np.ndarray
        Complex, shape ``(..., sample)`` (a decoded frame); the mean over the other axes
        of the power spectrum along ``sample`` is used, DC and its neighbours left out.

    Returns
    -------
    float
        > 0 when the energy sits at positive beat frequencies (a correct complex1x
        capture), < 0 when mirrored (I and Q swapped), ~0 when symmetric (real data,
        a wrong lane layout, or an empty scene).
    """
    x = cube - cube.mean(axis=-1, keepdims=True)
    power = (np.abs(np.fft.fft(x, axis=-1)) ** 2).reshape(-1, x.shape[-1]).mean(axis=0)
    n = power.size
    half = n // 2
    low = power[2:half].sum()
    high = power[half + 1 : n - 1].sum()
    if low <= 0 or high <= 0:
        return 0.0
    return float(np.log10(low / high))


def frame_bytes_from_bursts(
    offsets: Sequence[int], payload_bytes: int = PAYLOAD_BYTES
) -> int | None:
    """The frame size the burst starts of a stream show, bytes (None: too few bursts).

    Parameters
    ----------
    offsets : sequence of int
        Byte offsets (u48 byte counts) of the first packet after each silence.

    Returns
    -------
    int or None
        The median spacing of consecutive burst starts, when at least three spacings
        agree within two payloads (a burst starts at the first packet boundary after a
        frame boundary, so each spacing is the frame size to within one payload).
    """
    starts = np.unique(np.asarray(offsets, dtype=np.int64))
    if starts.size < 4:
        return None
    gaps = np.diff(starts)
    median = float(np.median(gaps))
    close = np.abs(gaps - median) <= 2 * payload_bytes
    if close.sum() < 3 or close.mean() < 0.6:
        return None
    # the mean spacing over the agreeing run is the frame size to within a payload / run
    return round(np.mean(gaps[close]))


def check_frame_bytes(offsets: Sequence[int], config) -> Finding | None:
    """A :class:`Finding` when the bursts of a live stream show another frame size."""
    seen = frame_bytes_from_bursts(offsets)
    if seen is None or abs(seen - config.frame_bytes) <= 2 * PAYLOAD_BYTES:
        return None
    per_loop = config.frame_bytes // config.loops_per_frame
    loops = seen / per_loop
    hint = (
        f" ({loops:.0f} loops of the config's chirps)" if abs(loops - round(loops)) < 0.05 else ""
    )
    return Finding(
        "frame_size",
        f"the radar sends about {seen} bytes per frame{hint}, the config says "
        f"{config.frame_bytes} (check numAdcSamples, the chirps, the RX mask, numLoops)",
    )


def check_values(values: np.ndarray, config) -> MismatchReport:
    """Check a stretch of the raw stream against ``config``.

    Parameters
    ----------
    values : np.ndarray
        int16, shape ``(n,)``: the stream from a frame start, at least two frames of the
        config (three or more are better); lost bytes should be few.
    config : RadarConfig

    Returns
    -------
    MismatchReport
        Findings (empty when the data fit) and the measures (``period_correlation``,
        ``period_values``, ``asymmetry`` and those of the alternatives).
    """
    report = MismatchReport()
    c = config
    loop = c.chirps_per_loop * c.chirp_values
    values = np.asarray(values).reshape(-1)
    if values.size < 4 * loop:
        return report
    head = values[: max(MAX_CHECK_VALUES, 8 * loop)]  # enough loops; bounded time
    at_loop, period = stream_period(head, loop)
    report.measures.update(period_correlation=at_loop, period_values=float(period))
    if not at_loop >= MIN_PERIOD_CORRELATION:
        readings = explain_period(period, c)
        instead = "; it fits " + " or ".join(readings) if readings else ""
        report.findings.append(
            Finding(
                "period",
                f"the data repeat every {period} int16 values, not every {loop} "
                f"(one loop of the config: correlation {at_loop:.2f}){instead}",
            )
        )
        return report  # frames misaligned: the spectrum checks would mean nothing
    if c.layout.value == "2lane":
        found = _samples_finding(head, c)
        if found is not None:
            report.findings.append(found)
            return report
    n_frames = min(values.size // c.frame_values, SPECTRUM_FRAMES)
    if n_frames < 1:
        return report
    frames = values[: n_frames * c.frame_values].astype("<i2")
    if not c.is_complex:
        alt = c.replace(is_complex=True, num_samples=c.num_samples // 2)
        if c.num_samples % 2 == 0 and iq_asymmetry(_decode(frames, alt)) >= 0.2:
            report.findings.append(
                Finding(
                    "complex",
                    f"read as complex the data have a one-sided range spectrum: they look "
                    f"complex (adcCfg 2 1, {alt.num_samples} samples), the config says real",
                )
            )
        return report
    mine = iq_asymmetry(_decode(frames, c))
    report.measures["asymmetry"] = mine
    alternatives = {"iq": c.replace(iq_swap=not c.iq_swap)}
    other = type(c.layout)("4lane" if c.layout.value == "2lane" else "2lane")
    with contextlib.suppress(Exception):
        alternatives["layout"] = c.replace(layout=other)
    scores = {}
    for kind, alt in alternatives.items():
        try:
            scores[kind] = iq_asymmetry(_decode(frames, alt))
        except Exception:
            continue
        report.measures[f"asymmetry_{kind}"] = scores[kind]
    if mine >= CLEAR_ASYMMETRY:
        return report
    best = max(scores, key=lambda kind: scores[kind]) if scores else None
    if best is not None and scores[best] >= 0.2 and scores[best] > mine + 0.2:
        if best == "iq":
            text = (
                f"the range spectrum is mirrored (lower/upper half energy 10^{mine:.2f}): I "
                f"and Q are swapped; the data fit adcbufCfg SampleSwap {int(not c.iq_swap)} "
                f"(10^{scores[best]:.2f})"
            )
        else:
            text = (
                f"the range spectrum is flat (10^{mine:.2f}) with the {c.layout.value} layout "
                f"and one-sided with {other.value} (10^{scores[best]:.2f}): use layout "
                f"{other.value}"
            )
        report.findings.append(Finding(best, text))
    elif max(scores.values(), default=0.0) < CLEAR_ASYMMETRY and abs(mine) < 0.1:
        report.findings.append(
            Finding(
                "complex",
                f"the range spectrum is symmetric in every reading (10^{mine:.2f}): the "
                "data may be real-valued (adcCfg 0) read as complex, or the scene is empty",
            )
        )
    return report


def _clean(edges: tuple[float, float]) -> bool:
    seen, inside = edges
    return seen >= 0.9 and inside < 0.3


def _samples_finding(values: np.ndarray, c) -> Finding | None:
    """A finding when another samples-per-chirp gives clean chirp edges and the config not."""
    mine = chirp_edges(values, c)
    if _clean(mine):
        return None
    for factor in (0.5, 2.0, 0.25, 4.0):
        n = int(c.num_samples * factor)
        if n < 8 or n != c.num_samples * factor:
            continue
        try:
            alt = c.replace(num_samples=n)
        except Exception:
            continue
        if values.size >= 2 * alt.chirps_per_loop * alt.chirp_values and _clean(
            chirp_edges(values, alt)
        ):
            return Finding(
                "samples",
                f"the chirps' edges fall every {n} samples, not every {c.num_samples} "
                f"(edges seen {mine[0]:.0%}, jumps inside {mine[1]:.1f}): numAdcSamples "
                f"{n}?",
            )
    return None


def check_file_size(total_bytes: int, config) -> Finding | None:
    """A finding when a capture holds more than the config's ``numFrames`` frames.

    The DCA1000 records what the radar sends: ``numFrames`` frames of the true size. A
    capture longer than ``numFrames`` frames of the config's size has larger frames than
    the config says; when its length is a whole number of ``numFrames`` frames, that
    number is the true frame size. (A shorter capture may just have been cut: no claim.)
    """
    n = config.num_frames
    if n <= 0 or total_bytes <= n * config.frame_bytes:
        return None
    size = total_bytes // n
    if total_bytes % n == 0 and size % 2 == 0:
        what = f"is {n} frames (the config's numFrames) of {size} bytes, not of"
    else:
        what = f"holds more than the config's {n} frames (numFrames) of"
    return Finding(
        "frame_size",
        f"the capture {what} {config.frame_bytes}: check numAdcSamples, the chirps, the RX "
        "mask, numLoops",
    )


class MismatchMonitor:
    """Collect the first complete frames of a stream and check them once, off the caller's
    thread (the check takes some 0.1-0.4 s; the live estimator must not wait for it).

    Parameters
    ----------
    config : RadarConfig
    frames : int
        Consecutive complete frames to collect before checking (3).
    """

    def __init__(self, config, frames: int = 3) -> None:
        self.config = config
        self.frames_needed = frames
        self._chunks: list[np.ndarray] = []
        self._last_index: int | None = None
        self.report: MismatchReport | None = None
        self._thread: threading.Thread | None = None
        self._reported = False
        self._bursts_checked = False

    def feed(self, frame, tally=None) -> MismatchReport | None:
        """Take one assembled frame; a report once, when the check has finished."""
        if self._thread is None:
            self._collect(frame)
            return None
        if not self._reported:
            if self._thread.is_alive():
                return None
            self._reported = True
            if tally is not None:
                found = self._burst_finding(tally)
                if found is not None and self.report is not None:  # run() always sets it
                    self.report.findings.append(found)
            return self.report
        if not self._bursts_checked and tally is not None:
            found = self._burst_finding(tally)
            return MismatchReport([found]) if found is not None else None
        return None

    error: Exception | None = None
    """An exception of the check itself (then the report is empty)."""

    def finish(self, tally=None, timeout: float = 5.0) -> MismatchReport | None:
        """At the end of a stream: what was not reported yet (waits for the check)."""
        findings: list[Finding] = []
        if self._thread is not None and not self._reported:
            self._thread.join(timeout)
            if self.report is not None:
                findings += self.report.findings
        self._reported = True
        if not self._bursts_checked and tally is not None:
            found = self._burst_finding(tally)
            if found is not None:
                findings.append(found)
        return MismatchReport(findings) if findings else None

    def _collect(self, frame) -> None:
        if not frame.complete or (
            self._last_index is not None and frame.index != self._last_index + 1
        ):
            self._chunks = []
        self._last_index = frame.index
        if frame.complete:
            self._chunks.append(frame.values().copy())
        if len(self._chunks) < self.frames_needed:
            return
        values = np.concatenate(self._chunks)
        self._chunks = []

        def run() -> None:
            import contextlib
            import os

            # below the receiver and the estimator (Linux: a thread has its own nice value)
            with contextlib.suppress(AttributeError, OSError):
                os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 10)
            try:
                self.report = check_values(values, self.config)
            except Exception as exc:  # a check must never break a recording
                self.report = MismatchReport()
                self.error = exc

        self._thread = threading.Thread(target=run, name="mismatch-check", daemon=True)
        self._thread.start()

    def _burst_finding(self, tally) -> Finding | None:
        if len(tally.burst_offsets) < 4:
            return None
        self._bursts_checked = True
        return check_frame_bytes(tally.burst_offsets, self.config)
