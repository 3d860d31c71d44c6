"""Accuracy of ``--motion planar`` against the simulator's radar-frame truth.

Fast: the built-in handheld and holonomic scenes (first frames, in memory). Slow: the
randomised families of ``benchmarks/accuracy_planar.py`` (seed 0) against the issue's
targets.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from memory_capture import MemoryCapture
from mmphase.radar.mount import Mount
from mmphase.sim import Synthesizer, get_scenario
from mmphase.velocity import make_estimator

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))


def _run(scenario, seed=0, frames=None, calibration=None, **options):
    synth = Synthesizer(scenario, seed=seed)
    cfg = scenario.config
    n = scenario.frames if frames is None else min(frames, scenario.frames)
    t0 = np.arange(n) * cfg.frame_period_s
    truth = scenario.motion.mean_radar_velocity(t0, cfg.active_frame_time_s)
    yaw = scenario.motion.mean_radar_yaw_rate(t0, cfg.active_frame_time_s)
    est = make_estimator(cfg, "phase", {"channel_calibration": calibration, **options})
    out = [est.process(synth.frame(f), f) for f in range(n)]
    get = lambda name: np.array([getattr(r, name) for r in out])  # noqa: E731
    return {
        "ex": get("velocity_mps") - truth[:, 0],
        "ey": get("velocity_y_mps") - truth[:, 1],
        "sx": get("velocity_std_mps"),
        "sy": get("velocity_y_std_mps"),
        "ew": get("yaw_rate_rps") - yaw,
        "truth": truth,
    }


@pytest.mark.parametrize("name", ["handheld-oblique", "holonomic-slide"])
def test_planar_off_boresight_fast(name):
    sc = get_scenario(name)
    r = _run(sc, frames=8, motion="planar")
    assert np.all(np.isfinite(r["ex"]))
    assert np.abs(r["truth"][:, 1]).max() > 0.1  # it really moves sideways
    assert np.abs(r["ex"]).mean() <= 0.003
    assert np.abs(r["ey"]).mean() <= 0.005
    # and the forward model cannot follow it (the motivation)
    f = _run(sc, frames=8, motion="forward")
    assert np.nanmean(np.abs(f["ex"])) > 5 * np.abs(r["ex"]).mean()


def test_turning_radar_range_rate_referred_to_the_origin():
    """The handheld's yaw wobble turns the array during a frame: without the origin
    correction the channels' common slope is off by ~1 mm/s (the phase centre is a few
    mm from channel 0); with it, the error is a fraction of that."""
    sc = get_scenario("handheld-oblique")
    r = _run(sc, frames=12, motion="planar")
    assert np.abs(r["ex"]).mean() < 0.0004


@pytest.mark.slow
@pytest.mark.parametrize("family", ["diff-drive", "handheld", "handheld-uncal"])
def test_planar_families_meet_targets(family):
    import accuracy_planar as ap
    from mmphase.velocity.calibration import calibrate_capture

    failures = []
    for k, v in enumerate(ap.FAMILIES[family](False, 0)):
        cal = None
        if v.calibration is not None:
            synth = Synthesizer(v.calibration, seed=v.seed)
            frames = [synth.frame(f) for f in range(v.calibration.frames)]

            g, _ = calibrate_capture(MemoryCapture(frames), v.scenario.config, straight=True)
            cal = 1 / g
        opts = {"motion": "planar"}
        if family == "diff-drive":
            opts.update(platform="diff-drive", mount=Mount(ap.MOUNT_FWD_M))
        r = _run(v.scenario, seed=v.seed, calibration=cal, **opts)
        t = ap.TARGETS[family]
        got = {"vx": np.abs(r["ex"]).mean(), "vy": np.abs(r["ey"]).mean()}
        if "yaw" in t:
            got["yaw"] = np.abs(r["ew"]).mean()
        bad = {key: val for key, val in got.items() if not val <= t[key]}
        if bad:
            failures.append((k, v.name, bad))
    if family == "diff-drive":
        # known: variant 0 (two pairs of reflectors merged in range; docs/ego-motion.md)
        assert [f[0] for f in failures] in ([], [0]), failures
    else:
        assert not failures, failures
