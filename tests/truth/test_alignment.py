"""Clock alignment (:mod:`mmphase.truth.alignment`): known offsets recovered, flat axes
refused, the least-squares optimum found."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mmphase.errors import DataError
from mmphase.evaluate.metrics import EstimateSeries
from mmphase.truth.alignment import align_time_offset, align_time_offset_axes
from mmphase.truth.motion_capture import FrameTruth, per_frame_truth
from mmphase.velocity.results import ForwardVelocity
from speed_profiles import PERIOD, config, mocap_signal


@pytest.mark.parametrize("noise", [0.0, 0.003])
def test_alignment_recovers_known_offset(noise):
    """The radar starts 3 s after the mocap plus 0.0437 s (not a multiple of the 10 ms
    sample step nor of the 100 ms frame): recovered to 2 ms, a fiftieth of a frame."""
    c = config()
    true_offset = 3.0437
    sig = mocap_signal()
    frames = np.arange(230)
    truth = per_frame_truth(sig, c, frames=frames, time_offset_s=true_offset)
    rng = np.random.default_rng(5)
    est = truth.velocity_mps + rng.normal(0, noise, frames.size)
    est[::17] = np.nan  # some frames without an estimate
    series = EstimateSeries("phase", frames, frames * PERIOD, est)
    a = align_time_offset(sig, series, c)
    tol = 2e-4 if noise == 0 else 2e-3
    assert abs(a.time_offset_s - true_offset) < tol
    assert abs(a.coarse_offset_s - true_offset) <= 0.01  # grid step
    assert a.correlation > 0.99


def test_alignment_against_a_per_frame_table():
    """A per-frame truth on a shifted clock is interpolated: still sub-frame."""
    c = config()
    frames = np.arange(240)
    tt = frames * PERIOD
    table = FrameTruth(
        frames, tt, per_frame_truth(mocap_signal(0.0), c, frames=frames).velocity_mps
    )
    est_frames = np.arange(200)
    est = per_frame_truth(mocap_signal(0.0), c, frames=est_frames, time_offset_s=1.23).velocity_mps
    a = align_time_offset(table, EstimateSeries("x", est_frames, est_frames * PERIOD, est), c)
    assert abs(a.time_offset_s - 1.23) < 0.01


def test_alignment_uses_the_axes_that_vary_and_refuses_flat_ones():
    """Multi-axis matching: a constant vx is left out, the yaw rate pins the offset; an
    estimate that varies only by its own error (truth constant there) is refused, and so
    is one where nothing varies."""
    c = config()
    tm = np.arange(0.0, 30.0, 0.01)
    yaw = lambda t: 0.4 * np.sin(2 * np.pi * t / 7.0) * (t > 4.0)  # noqa: E731
    truths = {
        "vx": ForwardVelocity(tm, np.full(tm.size, 0.3), np.array([1.0, 0, 0]), "mocap"),
        "yaw_rate": ForwardVelocity(tm, yaw(tm - 3.0), np.array([1.0, 0, 0]), "mocap"),
    }
    frames = np.arange(200)
    true_offset = 3.0437
    rng = np.random.default_rng(2)
    est = {
        "vx": 0.3 + rng.normal(0, 1e-3, frames.size),
        "yaw_rate": per_frame_truth(truths["yaw_rate"], c, frames=frames,
                                    time_offset_s=true_offset).velocity_mps,
    }  # fmt: skip
    a = align_time_offset_axes(truths, est, frames, c, name="planar")
    assert abs(a.time_offset_s - true_offset) < 2e-3
    assert a.reference == "planar [yaw rate]"
    with pytest.raises(DataError, match="no estimated axis varies enough") as exc:
        align_time_offset_axes(truths, {"vx": est["vx"]}, frames, c, source="fwd.csv")
    assert "vx 3." in str(exc.value) or "vx 2." in str(exc.value)  # its 5-95 % spread, mm/s
    # a forward model's error in a turn: vx "varies" while the true vx is constant
    wrong = {"vx": 0.3 + 0.05 * np.sin(frames / 5.0)}
    with pytest.raises(DataError, match="the truth's does not where its frames fall"):
        align_time_offset_axes(truths, wrong, frames, c, source="fwd.csv")


def test_alignment_fails_clearly_without_enough_frames():
    c = config()
    series = EstimateSeries("x", np.arange(3), np.arange(3) * PERIOD, np.ones(3))
    with pytest.raises(DataError, match="fewer than 5 frames"):
        align_time_offset(mocap_signal(), series, c)


@settings(max_examples=12, deadline=None)
@given(offset=st.floats(0.2, 6.0), seed=st.integers(0, 1000))
def test_alignment_property(offset, seed):
    """Any offset within the truth's span is found at the least-squares optimum.

    With 2 mm/s of estimate noise the offset itself is noise-limited: the brute-force
    least-squares offset scatters by about 0.66 ms (std over 30 draws), so a fixed 2 ms
    bound fails in about 1 draw of 300. The alignment must find that optimum (to 0.3 ms,
    the grid step of the brute force below being 0.05 ms) and stay within 6 sigma (4 ms)
    of the true offset.
    """
    c = config()
    sig = mocap_signal(duration=32.0)
    frames = np.arange(220)
    truth = per_frame_truth(sig, c, frames=frames, time_offset_s=offset).velocity_mps
    est = truth + np.random.default_rng(seed).normal(0, 0.002, frames.size)
    a = align_time_offset(sig, EstimateSeries("e", frames, frames * PERIOD, est), c)
    candidates = offset + np.arange(-0.006, 0.006, 5e-5)
    sse = [
        np.nansum((per_frame_truth(sig, c, frames=frames, time_offset_s=o).velocity_mps - est) ** 2)
        for o in candidates
    ]
    least_squares = candidates[int(np.argmin(sse))]
    assert abs(a.time_offset_s - least_squares) < 3e-4
    assert abs(a.time_offset_s - offset) < 4e-3
