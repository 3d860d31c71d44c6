"""Integration across branches: a campaign (issue 10) of turning runs estimated with the
planar motion model (issue 9)."""

from __future__ import annotations

import numpy as np
import pytest

from mmphase.pipeline import campaign as cp
from mmphase.pipeline.run import RunOptions
from mmphase.pipeline.runs import check_run, read_manifest

FRAMES = 10
PLANAR = """
[run.options.phase]
motion = "planar"
platform = "diff-drive"
mount = [0.3, 0.0, 0.0]
"""


@pytest.fixture(scope="module")
def turning_run(tmp_path_factory):
    from mmphase.sim import get_scenario, simulate

    d = tmp_path_factory.mktemp("camp")
    simulate(get_scenario("diff-drive-turn"), d / "ddt", frames=FRAMES, seed=0)
    return d


def _manifest(d, body):
    m = d / "m.toml"
    m.write_text('[defaults]\nmethods = ["phase"]\n' + body)
    return read_manifest(m)


def _run(spec, tmp_path):
    checked = check_run(spec, ("phase",))
    assert not checked.problems, checked.problems
    chunk = cp.estimate_chunk(spec, checked.methods, 0, checked.n_frames, 0)
    tmp_path.mkdir()
    rec = cp.finish_run(spec, checked.methods, str(tmp_path), {}, RunOptions(figures=False), chunk)
    return checked, rec["metrics"]["phase"]


def test_truth_motion_planar_gives_the_radars_own_forward_velocity(turning_run, tmp_path):
    """The robot turns at up to 0.6 rad/s: the radar's vx from its TUM poses is the truth of
    the estimate's velocity_mps (sub-mm/s), where the speed along one world axis (the
    default truth from vicon.csv) is off by tens of mm/s - and the check says so."""
    (planar,) = _manifest(
        turning_run,
        '[[run]]\nname = "p"\ndirectory = "ddt"\ntruth = "ddt/groundtruth.tum"\n'
        'truth_motion = "planar"\n' + PLANAR,
    )
    (axis,) = _manifest(turning_run, '[[run]]\nname = "a"\ndirectory = "ddt"\n' + PLANAR)
    checked, good = _run(planar, tmp_path / "p")
    assert not checked.warnings
    assert good["n_frames"] >= FRAMES - 1 and good["mae_mps"] < 0.002
    checked, bad = _run(axis, tmp_path / "a")
    assert any("truth_motion = planar" in w for w in checked.warnings)
    assert bad["mae_mps"] > 0.01  # the one-axis truth is wrong on this run


def test_truth_motion_planar_needs_a_tum_trajectory(turning_run):
    (spec,) = _manifest(
        turning_run, '[[run]]\nname = "v"\ndirectory = "ddt"\ntruth_motion = "planar"\n' + PLANAR
    )
    problems = check_run(spec, ("phase",)).problems
    assert any("needs the radar's poses as a TUM" in p for p in problems), problems
    (spec,) = _manifest(
        turning_run, '[[run]]\nname = "w"\ndirectory = "ddt"\ntruth_motion = "sideways"\n'
    )
    assert any("truth_motion 'sideways'" in p for p in check_run(spec, ("phase",)).problems)


def test_planar_run_estimates_keep_the_vector_columns(turning_run, tmp_path):
    """OUT/<run>/estimates/phase.csv of a run with motion = planar is what `estimate
    --motion planar --platform diff-drive --mount 0.3,0` writes by hand: vy and yaw rate
    included (they were dropped)."""
    from mmphase.cli import main
    from mmphase.io.tables import read_estimates

    (spec,) = _manifest(turning_run, '[[run]]\nname = "e"\ndirectory = "ddt"\n' + PLANAR)
    _run(spec, tmp_path / "e")
    got = read_estimates(tmp_path / "e" / "e" / "estimates" / "phase.csv")
    hand = tmp_path / "hand.csv"
    argv = ["estimate", str(turning_run / "ddt"), "--out", str(hand), "-q"]
    assert main([*argv, "--motion", "planar", "--platform", "diff-drive", "--mount", "0.3,0"]) == 0
    want = read_estimates(hand)
    assert got.dtype.names == want.dtype.names
    for col in ("velocity_mps", "velocity_y_mps", "yaw_rate_rps", "yaw_rate_std_rps"):
        assert np.allclose(got[col], want[col], rtol=1e-8), col
    assert np.all(got["yaw_rate_rps"][1:] > 0.1)  # a left turn: counter-clockwise
