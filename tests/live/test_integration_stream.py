"""Integration across branches: the live stream (issue 12 --record, issue 11 view) with the
planar motion model of ``estimate`` (issue 9)."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest
from test_stream_cli import _cmd, _read_csv, _stream

from mmphase.cli import main
from mmphase.io.tables import read_estimates

PLANAR = ["--motion", "planar", "--platform", "diff-drive", "--mount", "0.3,0"]
FRAMES = 8


@pytest.fixture(scope="module")
def turning(tmp_path_factory):
    from mmphase.sim import get_scenario, simulate

    d = tmp_path_factory.mktemp("turn")
    simulate(get_scenario("diff-drive-turn"), d, frames=FRAMES, seed=0)
    return d


def test_stream_planar_rows_equal_estimate_of_the_recording(turning, tmp_path):
    """`stream --motion planar --platform diff-drive --mount --record` writes the vector
    columns live (CSV and JSON), equal to `estimate` of what it recorded, and the yaw rate
    of a left (counter-clockwise) turn is positive and near the simulator's truth."""
    live, rec = tmp_path / "live.csv", tmp_path / "rec"
    stream, port = _stream(
        turning / "radar.cfg", live, *PLANAR, "--record", str(rec), "--idle-exit", "2",
        "--queue", str(FRAMES),  # every frame waits for the estimator, however loaded the machine
    )  # fmt: skip
    subprocess.run(
        _cmd("replay", str(turning), "--config", str(turning / "radar.cfg"),
             "--dest", f"127.0.0.1:{port}", "--rate", "1"),  # the radar's own rate: at 4x
        # (40 MB/s) a loaded host lost datagrams in the kernel, and a frame the live path
        # gives up is one the offline estimate of the zero-filled recording still estimates
        check=True, capture_output=True, timeout=60,
    )  # fmt: skip
    rc, out, err = stream.finish()
    assert rc == 0, err
    rows = _read_csv(live)
    assert [int(r["frame"]) for r in rows] == list(range(FRAMES)), err
    offline = tmp_path / "offline.csv"
    assert main(["estimate", str(rec), *PLANAR, "--out", str(offline), "-q"]) == 0
    off = read_estimates(offline)
    for col in ("velocity_mps", "velocity_y_mps", "yaw_rate_rps", "velocity_y_std_mps"):
        assert np.allclose([float(r[col]) for r in rows], off[col], rtol=1e-8), col
    assert '"yaw_rate_rps":' in out.splitlines()[-1]
    truth = np.genfromtxt(turning / "groundtruth.csv", delimiter=",", names=True)
    yaw = np.array([float(r["yaw_rate_rps"]) for r in rows])
    assert np.all(yaw[1:] > 0.1)
    assert np.max(np.abs(yaw - truth["yaw_rate_rps"][:FRAMES])) < 0.03


def test_stream_motion_options_are_checked_before_listening(turning, capsys):
    cfg = str(turning / "radar.cfg")
    assert main(["stream", "--config", cfg, "--platform", "diff-drive"]) == 2
    assert "needs --motion planar" in capsys.readouterr().err
    assert main(["stream", "--config", cfg, "--motion", "planar", "--method", "doppler"]) == 2
    assert "needs --method phase" in capsys.readouterr().err
