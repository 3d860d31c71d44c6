"""``mmphase estimate`` end to end on a simulated recording directory."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys

import numpy as np
import pytest

from mmphase.cli import main
from mmphase.io.tables import read_estimates


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    from mmphase.sim import SpeedProfile, make_scenario, reflectors_at, simulate

    d = tmp_path_factory.mktemp("rec")
    scene = reflectors_at([1.5, 2.4, 3.3, 4.5], azimuths_deg=[-20, 10, 25, -5])
    sc = make_scenario(
        "3tx-64loops",
        scene,
        speed=SpeedProfile.ramp(0.05, 0.3, 1.0),
        snr_db=25,
        frames=6,
        name="cli-test",
    )
    res = simulate(sc, d, seed=1)
    return d, res


def test_estimate_directory_to_csv_matches_truth(recording, tmp_path, capsys):
    d, res = recording
    out = tmp_path / "est.csv"
    assert main(["estimate", str(d), "--out", str(out)]) == 0
    t = read_estimates(out)
    assert t["frame"].tolist() == list(range(res.frames))
    assert np.all(t["status"] == "ok")
    err = np.abs(t["velocity_mps"] - res.velocity_mps)
    assert err.max() < 1e-3
    assert t["time_s"] == pytest.approx(res.time_s)
    assert "estimate (phase): 6 frames (ok 6)" in capsys.readouterr().err


@pytest.mark.parametrize("method", ["doppler", "doppler-interp"])
def test_estimate_baselines_with_explicit_config(recording, tmp_path, method):
    d, res = recording
    out = tmp_path / f"{method}.jsonl"
    code = main(
        [
            "estimate",
            str(d / "adc_data.bin"),
            "--config",
            str(d / "radar.cfg"),
            "--method",
            method,
            "--out",
            str(out),
            "-q",
        ]
    )
    assert code == 0
    rows = [json.loads(x) for x in out.read_text().splitlines()]
    assert len(rows) == res.frames
    # the baselines are coarse: within two Doppler bins
    res_v = res.config.velocity_resolution_mps
    for r, v in zip(rows, res.velocity_mps, strict=True):
        assert abs(r["velocity_mps"] - v) < 2 * res_v


def test_estimate_reflectors_table_and_stdout(recording, tmp_path, capsys):
    d, _ = recording
    refl = tmp_path / "refl.csv"
    assert (
        main(
            [
                "estimate",
                str(d),
                "--frames",
                "2",
                "--start",
                "1",
                "--peaks",
                "3",
                "--reflectors",
                str(refl),
                "-q",
            ]
        )
        == 0
    )
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "frame,time_s,velocity_mps,velocity_std_mps,n_reflectors,status"
    assert [x.split(",")[0] for x in lines[1:]] == ["1", "2"]
    rows = refl.read_text().splitlines()
    assert len(rows) == 1 + 2 * 3
    assert rows[0].split(",")[:4] == ["frame", "time_s", "track_id", "range_m"]


@pytest.mark.skipif(importlib.util.find_spec("pyarrow") is None, reason="pyarrow not installed")
def test_estimate_parquet(recording, tmp_path):
    d, res = recording
    out = tmp_path / "est.parquet"
    assert main(["estimate", str(d), "--out", str(out), "--format", "parquet", "-q"]) == 0
    assert read_estimates(out)["velocity_mps"] == pytest.approx(res.velocity_mps, abs=1e-3)


def test_bad_inputs_exit_2_with_a_message(recording, tmp_path, capsys):
    d, _ = recording
    short = tmp_path / "short.bin"
    short.write_bytes(b"\0" * 1000)
    assert main(["estimate", str(short), "--config", str(d / "radar.cfg")]) == 2
    err = capsys.readouterr().err
    assert "less than one frame" in err and "mmphase estimate: error:" in err
    assert main(["estimate", str(tmp_path / "none.bin"), "--config", str(d / "radar.cfg")]) == 2
    assert "not found" in capsys.readouterr().err
    assert main(["estimate", str(short)]) == 2
    assert "no --config" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:  # refused by the option's type (argparse)
        main(["estimate", str(d), "--peaks", "0"])
    assert exc.value.code == 2
    assert "--peaks" in capsys.readouterr().err
    assert main(["estimate", str(d), "--start", "99"]) == 2
    assert "has 6 frames" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.tmp"))


def test_cli_module_is_light_at_import():
    code = "import sys, mmphase.cli.estimate; print('numpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_cli_defaults_are_the_library_defaults():
    import argparse
    import dataclasses

    from mmphase.cli.estimate import add_method_arguments, method_options
    from mmphase.velocity.options import FrontEndOptions, PhaseOptions

    parser = argparse.ArgumentParser()
    parser.add_argument("--method", default="phase")
    add_method_arguments(parser)
    args = parser.parse_args([])
    assert method_options(args) == {
        "window": "hann",
        "detector": "peaks",
        "angle": True,
        "elevation": True,
    }
    lib = {
        **dataclasses.asdict(FrontEndOptions()),
        **{k: v for k, v in dataclasses.asdict(PhaseOptions()).items() if not isinstance(v, dict)},
    }
    helps = {a.dest: a.help for a in parser._actions}
    for dest, key in (
        ("peaks", "peaks"),
        ("min_range", "min_range_m"),
        ("gate_bins", "gate_bins"),
        ("min_snr", "min_snr_db"),
        ("max_angle", "max_angle_deg"),
        ("profile_loops", "profile_loops"),
    ):
        stated = helps[dest].rsplit("default: ", 1)[1].rstrip(")")
        assert float(stated) == lib[key], dest
