"""Accuracy targets of the phase method on simulated scenes and the real static capture.

The scenes live in ``benchmarks/accuracy_estimate.py`` (which also prints the accuracy
table of docs/benchmarks.md): static reflectors with the speed ramping 0.01 -> 0.45 m/s on
several waveforms (<= 5 mm/s), crawling 0.01 -> 0.03 m/s (<= 3 mm/s), reflectors 15-35
degrees off boresight only at 1.2 -> 2.0 m/s (<= 20 mm/s), and a walker toward the radar
as the strongest return with vibration, low SNR and a return riding on the platform at
0.2 -> 0.6 m/s (<= 20 mm/s); each at most 1/4 of the Doppler baseline's error. The default
run uses the fast versions (8 frames, small waveforms); ``pytest -m slow`` the full ones.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location(
    "accuracy_estimate", REPO / "benchmarks" / "accuracy_estimate.py"
)
acc = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("accuracy_estimate", acc)
_spec.loader.exec_module(acc)

FAST = acc.scenes(fast=True)
FULL = acc.scenes(fast=False)

# the adversarial benchmark (benchmarks/accuracy.py): the walker recordings
# on which the phase method followed the person (0.5-1.3 m/s error) before the estimator
# detected on a range-Doppler map and voted one reflector, one vote
_spec_f = importlib.util.spec_from_file_location("accuracy_f", REPO / "benchmarks" / "accuracy.py")
acc_f = importlib.util.module_from_spec(_spec_f)
sys.modules.setdefault("accuracy_f", acc_f)
_spec_f.loader.exec_module(acc_f)

# (variant index, seed) of walker_variants: the benchmark's HARD_CASES, then two more
# that failed over 8 seeds; (5, 4) still fails (the only static reflector near the
# person's path is hidden by the person for several frames: 1 against 1)
WALKER_FAILED = [(4, 1), (5, 1), (2, 3), (5, 5)]


def _check(scene):
    r = acc.run_scene(scene)
    phase, doppler = r["phase"], r["doppler"]
    assert phase["n_missing"] == 0
    assert phase["mae_mps"] <= scene.target_mae_mps, r
    assert phase["mae_mps"] <= scene.max_ratio_to_doppler * doppler["mae_mps"], r
    return r


@pytest.mark.parametrize("scene", FAST, ids=[s.name for s in FAST])
def test_accuracy_fast(scene):
    _check(scene)


@pytest.mark.slow
@pytest.mark.parametrize("scene", FULL, ids=[s.name for s in FULL])
def test_accuracy_full(scene):
    _check(scene)


def test_scenes_cover_the_targets():
    names = [s.name for s in FULL]
    assert sum(n.startswith("clean-ramp") for n in names) >= 4  # several waveforms
    waves = {s.scenario.config.source for s in FULL}
    assert "waveform:paper" not in waves or len(waves) > 1
    for s in FULL:
        cfg = s.scenario.config
        assert cfg.n_tx in (2, 3) and 128 <= cfg.num_samples <= 256
        assert 64 <= cfg.loops_per_frame <= 255
    oblique = next(s for s in FULL if s.name == "oblique")
    for r in oblique.scenario.scene.reflectors:
        x, y, _ = r.position_m
        assert 15 <= abs(np.degrees(np.arctan2(x, y))) <= 35


def test_real_static_capture_median_below_2_mm_s():
    v = acc.run_real_static("phase")
    if v is None:
        pytest.skip(f"real capture not found at {acc.REAL_STATIC}")
    assert v.size == 4
    assert np.all(np.isfinite(v))
    assert np.median(np.abs(v)) <= 0.002


def _walker_mae(index: int, seed: int, frames: int | None) -> tuple[float, int]:
    """Phase-method MAE (m/s) and missing frames on a walker variant of
    ``benchmarks/accuracy.py``, synthesised in memory (the first ``frames`` frames)."""
    from mmphase.sim import Synthesizer
    from mmphase.velocity import make_estimator

    v = acc_f.FAMILIES["walker"](False, seed)[index]
    sc = v.scenario
    synth = Synthesizer(sc, seed=v.seed)
    n = sc.frames if frames is None else min(frames, sc.frames)
    truth = synth.frame_velocity(np.arange(n))
    est = make_estimator(sc.config, "phase")
    err = np.array([est.process(synth.frame(f), f).velocity_mps - truth[f] for f in range(n)])
    good = np.isfinite(err)
    return float(np.mean(np.abs(err[good]))), int((~good).sum())


@pytest.mark.parametrize("index,seed", WALKER_FAILED[:2], ids=["walker-4-s1", "walker-5-s1"])
def test_walker_hard_cases_fast(index, seed):
    """The person (36 dB, 1.7 m/s) beside one or two weak static reflectors: the first
    6 frames (the old estimator was off by 0.9-1.0 m/s from frame 0)."""
    mae, missing = _walker_mae(index, seed, 6)
    assert missing == 0
    assert mae <= 0.020, mae


@pytest.mark.slow
@pytest.mark.parametrize(
    "index,seed", WALKER_FAILED, ids=[f"walker-{i}-s{s}" for i, s in WALKER_FAILED]
)
def test_walker_failed_cases_full(index, seed):
    mae, missing = _walker_mae(index, seed, None)
    assert missing == 0
    assert mae <= 0.020, mae


@pytest.mark.slow
@pytest.mark.xfail(reason="one static reflector hidden behind the person: 1 vote against 1")
def test_walker_crossing_hidden_reflector():
    mae, _ = _walker_mae(5, 4, None)
    assert mae <= 0.020, mae
