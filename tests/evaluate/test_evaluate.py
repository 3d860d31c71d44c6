"""Evaluation: estimate reader, clock alignment, metrics, outputs and the CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mmphase.cli import main
from mmphase.errors import DataError
from mmphase.evaluate.metrics import (
    EstimateSeries,
    compute_metrics,
    error_metrics,
    evaluate,
    parse_named_path,
    read_estimates_csv,
    write_velocity_csv,
)
from mmphase.evaluate.outputs import write_outputs
from mmphase.truth.alignment import align_time_offset
from mmphase.truth.motion_capture import per_frame_truth
from speed_profiles import PERIOD, config, mocap_signal, staircase


def test_error_metrics_hand_computed():
    est = np.array([0.10, 0.22, 0.27, np.nan, 0.5])
    tru = np.array([0.11, 0.20, 0.30, 0.40, np.nan])
    m = error_metrics(est, tru)
    # errors: -0.01, +0.02, -0.03 (frame 3 has no estimate, frame 4 no truth)
    assert m["n_frames"] == 3
    assert m["n_truth_frames"] == 4
    assert m["coverage"] == pytest.approx(0.75)
    assert m["mae_mps"] == pytest.approx(0.02)
    assert m["rmse_mps"] == pytest.approx(math.sqrt((1 + 4 + 9) / 3) * 0.01)
    assert m["median_abs_error_mps"] == pytest.approx(0.02)
    assert m["bias_mps"] == pytest.approx(-0.02 / 3)
    assert m["max_abs_error_mps"] == pytest.approx(0.03)
    # numpy's linear percentile of [0.01, 0.02, 0.03] at 95 %: 0.02 + 0.9 x 0.01
    assert m["p95_abs_error_mps"] == pytest.approx(0.029)


def test_metrics_by_band_and_resolution():
    tru = np.array([0.05, 0.08, 0.15, 0.25, 0.35, 0.60])
    est = tru + np.array([0.001, -0.003, 0.01, 0.02, -0.05, 0.07])
    m = compute_metrics(est, tru, velocity_resolution_mps=0.1)
    assert m["bands"]["low"]["n_frames"] == 2
    assert m["bands"]["low"]["mae_mps"] == pytest.approx(0.002)
    assert m["bands"]["mid"]["mae_mps"] == pytest.approx(0.015)
    assert m["bands"]["high"]["mae_mps"] == pytest.approx(0.06)
    assert m["bands"]["high"]["range_mps"] == [0.3, None]
    assert m["resolution"]["below"]["n_frames"] == 2
    assert m["resolution"]["above"]["mae_mps"] == pytest.approx((0.01 + 0.02 + 0.05 + 0.07) / 4)
    empty = compute_metrics(np.full(3, np.nan), tru[:3])
    assert empty["mae_mps"] is None and empty["coverage"] == 0.0


# ====================================================================== files
def test_estimate_reader(tmp_path):
    p = tmp_path / "phase.csv"
    p.write_text(
        "frame,time_s,velocity_mps,velocity_std_mps,n_reflectors,status\n"
        "0,0.0,0.1,0.001,3,ok\n1,0.1,,,0,no reflector\n2,0.2,0.3,0.002,2,ok\n"
    )
    s = read_estimates_csv(p)
    assert s.name == "phase"
    assert s.frame.tolist() == [0, 1, 2]
    assert s.velocity_mps[0] == 0.1 and np.isnan(s.velocity_mps[1])
    assert parse_named_path("mine=/x/y.csv")[0] == "mine"
    assert parse_named_path("/x/a=b.csv")[0] is None


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "frame,time_s,velocity_mps\n0,0.0,0.1\n0,0.1,0.2\n",
            r"phase\.csv:3: frame 0 does not increase",
        ),
        (
            "frame,time_s,velocity_mps\n0,0.0,fast\n",
            r"phase\.csv:2: velocity_mps 'fast' is not a number",
        ),
        ("time,speed\n", "expected columns frame,time_s,velocity_mps"),
    ],
)
def test_malformed_estimates_name_file_and_line(tmp_path, text, message):
    p = tmp_path / "phase.csv"
    p.write_text(text)
    with pytest.raises(DataError, match=message):
        read_estimates_csv(p)


def test_evaluate_writes_metrics_report_and_figures(tmp_path):
    c = config()
    sig = mocap_signal()
    frames = np.arange(250)
    truth = per_frame_truth(sig, c, frames=frames, time_offset_s=3.0).velocity_mps
    rng = np.random.default_rng(1)
    good = EstimateSeries("phase", frames, frames * PERIOD, truth + rng.normal(0, 0.002, 250))
    res = c.velocity_resolution_mps
    coarse = EstimateSeries("doppler", frames, frames * PERIOD, np.round(truth / res) * res)
    result = evaluate([good, coarse], sig, c)
    write_outputs(result, tmp_path, notes=["(test)"])
    m = json.loads((tmp_path / "metrics.json").read_text())
    for key in ("mae_mps", "rmse_mps", "median_abs_error_mps", "time_offset_s", "n_frames"):
        assert key in m
        assert key in m["estimates"]["doppler"]
    assert m["estimate"] == "phase"
    assert abs(m["time_offset_s"] - 3.0) < 3e-3
    assert m["mae_mps"] == pytest.approx(0.002 * math.sqrt(2 / math.pi), rel=0.15)
    # rounding to the Doppler grid: uniform error on +-res/2, MAE = res/4
    assert m["estimates"]["doppler"]["mae_mps"] == pytest.approx(res / 4, rel=0.25)
    assert set(m["estimates"]["phase"]["bands"]) == {"low", "mid", "high"}
    report = (tmp_path / "report.md").read_text()
    assert "| phase |" in report and "| doppler |" in report
    for name in ("error_boxplot", "velocity_timeseries", "error_vs_speed", "error_cdf"):
        assert f"({name}.png)" in report
        assert (tmp_path / f"{name}.png").stat().st_size > 5000
    aligned = (tmp_path / "truth_aligned.csv").read_text().splitlines()
    assert aligned[0] == "frame,time_s,velocity_mps" and len(aligned) == 251
    assert result.alignment.mode == "auto"
    per_frame = (tmp_path / "per_frame.csv").read_text().splitlines()
    assert per_frame[0] == "frame,time_s,truth_mps,phase_mps,doppler_mps"
    assert len(per_frame) == 251


def test_cli_evaluate_with_truth_table_and_given_offset(tmp_path, capsys):
    from mmphase.radar.config_writers import to_sdk_cfg

    c = config()
    cfg = tmp_path / "radar.cfg"
    cfg.write_text(to_sdk_cfg(c))
    frames = np.arange(200)
    tt = frames * PERIOD
    v = staircase(tt + c.active_frame_time_s / 2)
    gt = tmp_path / "groundtruth.csv"
    write_velocity_csv(gt, tt, v, frames)
    est = tmp_path / "est.csv"
    write_velocity_csv(est, tt, v + 0.01, frames)
    out = tmp_path / "eval"

    def run(*estimates: str) -> int:
        chosen = [arg for e in estimates for arg in ("--estimate", e)]
        files = ["--truth", str(gt), "--config", str(cfg), "--out", str(out)]
        return main(["evaluate", *chosen, *files, "--no-figures", "--force"])  # into the same --out

    assert run(f"plus1cm={est}") == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["estimate"] == "plus1cm"
    assert m["alignment"]["mode"] == "none"  # a per-frame table is on the radar clock
    assert m["mae_mps"] == pytest.approx(0.01, abs=1e-6)
    assert m["bias_mps"] == pytest.approx(0.01, abs=1e-6)
    printed = capsys.readouterr().out
    assert "plus1cm" in printed and "10.00" in printed
    assert run(str(est), str(est)) == 2
    assert "use NAME=PATH" in capsys.readouterr().err


# ====================================================================== simulator files
def test_simulated_vicon_offset_is_recovered(tmp_path):
    """The simulator's vicon.csv starts before the radar by a known offset (in
    simulation.json); matching its speed profile against the exact groundtruth.csv
    recovers it to 2 ms (a fiftieth of the 100 ms frame), and the per-frame truth from
    the Vicon markers agrees with the exact one to the simulated vibration's size.

    The precision depends on the profile: stop-and-go's accelerations pin the offset;
    a slow linear ramp or sparse 23 ms windows between 0.1 s speed steps do not (there
    the same 40 frames give 6-13 ms, still a tenth of a frame)."""
    from mmphase.sim import get_scenario, simulate
    from mmphase.truth.motion_capture import load_truth, read_truth_csv

    sim = simulate(get_scenario("stop-and-go"), tmp_path, frames=40, seed=2)
    meta = json.loads(sim.paths["metadata"].read_text())
    assert meta["time_offset_s"] > 0
    gt = read_truth_csv(sim.paths["groundtruth"])
    vicon = load_truth(sim.paths["vicon"])
    series = EstimateSeries("groundtruth", gt.frame, gt.time_s, gt.velocity_mps)
    a = align_time_offset(vicon, series, sim.config)
    assert abs(a.time_offset_s - meta["time_offset_s"]) < 2e-3
    truth = per_frame_truth(vicon, sim.config, frames=gt.frame, time_offset_s=a.time_offset_s)
    err = np.abs(truth.velocity_mps - gt.velocity_mps)
    assert np.nanmean(err) < 3e-3 and np.isfinite(err).all()
    # the principal axis is the simulator's 30-degree Vicon direction of motion
    np.testing.assert_allclose(vicon.axis[:2], [np.cos(np.pi / 6), np.sin(np.pi / 6)], atol=2e-3)


def test_estimate_reader_jsonl(tmp_path):
    from mmphase.io.tables import write_estimates

    rows = [
        {"frame": 0, "time_s": 0.0, "velocity_mps": 0.25, "velocity_std_mps": 0.001,
         "n_reflectors": 3, "status": "ok"},
        {"frame": 1, "time_s": 0.1, "velocity_mps": float("nan"), "velocity_std_mps": float("nan"),
         "n_reflectors": 0, "status": "no reflector"},
    ]  # fmt: skip
    p = tmp_path / "phase.jsonl"
    write_estimates(rows, p)
    s = read_estimates_csv(p, "mine")
    assert s.name == "mine" and s.frame.tolist() == [0, 1]
    assert s.velocity_mps[0] == 0.25 and np.isnan(s.velocity_mps[1])


def test_cli_pipeline_on_a_simulated_recording(tmp_path, capsys):
    """truth (auto-aligned against an estimate), imu and evaluate on the simulator's
    files, with the exact groundtruth.csv playing the radar estimate."""
    from mmphase.sim import get_scenario, simulate
    from mmphase.truth.motion_capture import read_truth_csv

    sim = simulate(get_scenario("stop-and-go"), tmp_path / "rec", frames=40, seed=4)
    cfg, gt = str(sim.paths["cfg"]), str(sim.paths["groundtruth"])
    truth_csv, imu_csv = tmp_path / "truth.csv", tmp_path / "imu.csv"
    vicon = str(sim.paths["vicon"])
    assert main(["truth", vicon, "--config", cfg, "--estimate", gt, "--out", str(truth_csv)]) == 0
    err = capsys.readouterr().err
    found = float(err.split("time_offset_s = ")[1].split()[0])
    assert abs(found - sim.time_offset_s) < 2e-3
    t = read_truth_csv(truth_csv)
    assert t.frame.size == 40
    assert np.nanmean(np.abs(t.velocity_mps - sim.velocity_mps)) < 3e-3
    assert main(["imu", str(sim.paths["imu"]), "--config", cfg, "--out", str(imu_csv)]) == 0
    imu = read_estimates_csv(imu_csv)
    # 4 s of double-integrated MEMS noise: a few cm/s at most (see test_imu)
    assert np.max(np.abs(imu.velocity_mps - sim.velocity_mps)) < 0.05
    out = tmp_path / "eval"
    args = ["evaluate", "--estimate", f"exact={gt}", "--estimate", f"imu={imu_csv}"]
    assert main([*args, "--truth", vicon, "--config", cfg, "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["alignment"]["mode"] == "auto" and m["alignment"]["reference"] == "exact"
    assert abs(m["time_offset_s"] - sim.time_offset_s) < 2e-3
    assert m["mae_mps"] < 3e-3  # the Vicon truth vs the exact one: the vibration's size
    assert m["estimates"]["imu"]["n_frames"] == 40
