"""The statistics helpers of ``benchmarks/bench_estimate.py`` (pure functions, no timing)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import bench_estimate as be


def test_orders_are_permutations_that_vary():
    orders = be.shuffled_orders(7, 20, seed=3)
    assert len(orders) == 20
    assert all(sorted(o) == list(range(7)) for o in orders)
    # shuffled: the first slot (the one after another chain's work) is not always the same
    assert len({o[0] for o in orders}) > 1
    assert orders == be.shuffled_orders(7, 20, seed=3)  # reproducible


def test_per_round_ratios_cancel_a_load_common_to_the_round():
    rng = np.random.default_rng(1)
    base = 0.004 + 0.0002 * rng.standard_normal((6, 10))
    load = np.array([1.0, 2.5, 1.2, 3.0, 1.0, 1.7])[:, None]  # slows both chains alike
    ratio = be.per_round_ratios(1.3 * base * load, base * load)
    np.testing.assert_allclose(ratio, 1.3)
    # per round: the mean of the chain's frames over the mean of the baseline's
    cost = np.array([[1.0, 3.0], [2.0, 2.0]])
    np.testing.assert_allclose(
        be.per_round_ratios(cost, np.array([[1.0, 1.0], [4.0, 4.0]])), [2.0, 0.5]
    )
    with pytest.raises(ValueError):
        be.per_round_ratios(np.ones((3, 4)), np.ones((2, 4)))


def test_ratio_summary_median_range_and_interval():
    r = np.array([1.2, 1.1, 1.3, 1.25, 1.15, 5.0, 1.22, np.nan])
    s = be.ratio_summary(r, n_boot=4000, seed=0)
    assert s["n"] == 7  # the NaN is left out
    assert s["median"] == pytest.approx(1.22)
    assert (s["min"], s["max"]) == (1.1, 5.0)
    # the interval brackets the median and, being of the median, is not dragged to 5
    assert s["min"] <= s["lo"] <= s["median"] <= s["hi"] < 2.0
    empty = be.ratio_summary(np.array([np.nan]))
    assert empty["n"] == 0 and np.isnan(empty["median"])


def test_latency_summary():
    x = np.arange(1, 11) * 1e-3  # 1..10 ms
    s = be.latency_summary(x)
    assert s["median"] == pytest.approx(5.5e-3)
    assert s["p90"] == pytest.approx(9.1e-3)
    assert s["mean"] == pytest.approx(5.5e-3)
    assert s["fps"] == pytest.approx(1 / 5.5e-3)


def test_rename_package_for_the_side_by_side_benchmark():
    import bench_ab

    src = (
        "from mmphase.radar.config import load_config\n"
        "from mmphase.velocity import dsp\n"
        "import mmphase\n"
        "import mmphase.velocity as v\n"
        "    from mmphase.sim import simulate  # lazy\n"
        'mod = importlib.import_module("mmphase.cli.estimate")\n'
        'print("mmphase estimate DIR")  # a command line\n'
        "mmphase_extra = 1\n"
    )
    want = (
        "from mmphase_ref.radar.config import load_config\n"
        "from mmphase_ref.velocity import dsp\n"
        "import mmphase_ref\n"
        "import mmphase_ref.velocity as v\n"
        "    from mmphase_ref.sim import simulate  # lazy\n"
        'mod = importlib.import_module("mmphase_ref.cli.estimate")\n'
        'print("mmphase estimate DIR")  # a command line\n'
        "mmphase_extra = 1\n"
    )
    assert bench_ab.rename_package(src) == want
