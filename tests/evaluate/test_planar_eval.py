"""Evaluation of planar estimates: per-axis errors, and trajectory errors against evo's."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mmphase.cli import main
from mmphase.evaluate.trajectory import align_se2, trajectory_errors
from mmphase.evaluate.vector import VectorEstimate, vector_metrics
from mmphase.truth.poses import VectorTruth

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "odometry"))
from test_odometry import truth_files


def _tum(path: Path, t, x, y, yaw, z=None) -> Path:
    z = np.zeros_like(t) if z is None else z
    lines = [
        f"{a:.6f} {b:.9f} {c:.9f} {d:.9f} 0 0 {math.sin(h / 2):.12f} {math.cos(h / 2):.12f}"
        for a, b, c, d, h in zip(t, x, y, z, yaw, strict=True)
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


def _truth(n=50):
    rng = np.random.default_rng(0)
    vel = np.stack([0.3 + 0.05 * rng.standard_normal(n), 0.1 * np.ones(n), np.zeros(n)], 1)
    return VectorTruth(np.arange(n), 0.1 * np.arange(n), vel, 0.4 * np.ones(n))


def _estimate(truth, vel, yaw, std=None, frames=None):
    n = len(truth.frame)
    std = (
        std if std is not None else {a: np.full(n, np.nan) for a in ("vx", "vy", "vz", "yaw_rate")}
    )
    frames = truth.frame if frames is None else frames
    vals = {"vx": vel[:, 0], "vy": vel[:, 1], "vz": vel[:, 2], "yaw_rate": yaw}
    return VectorEstimate("m", frames, 0.1 * frames, vals, std)


def test_per_axis_errors_speed_and_heading_of_motion():
    truth = _truth()
    m, _ = vector_metrics(_estimate(truth, truth.velocity, truth.yaw_rate), truth)
    assert m["axes"]["vx"]["mae_mps"] == 0 and m["heading_of_motion"]["mae_deg"] == 0
    # vy off by 10 mm/s, yaw rate by 0.02 rad/s
    vel = truth.velocity + np.array([0.0, 0.01, 0.0])
    m, _ = vector_metrics(_estimate(truth, vel, truth.yaw_rate + 0.02), truth)
    assert m["axes"]["vy"]["mae_mps"] == pytest.approx(0.01)
    assert m["axes"]["vy"]["bias_mps"] == pytest.approx(0.01)
    assert m["axes"]["vx"]["mae_mps"] == pytest.approx(0.0, abs=1e-15)
    assert m["axes"]["yaw_rate"]["mae_rps"] == pytest.approx(0.02)
    # the velocity turned by 2 degrees: heading of motion off by 2, speed unchanged
    a = math.radians(2.0)
    rot = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    m, _ = vector_metrics(_estimate(truth, truth.velocity @ rot.T, truth.yaw_rate), truth)
    assert m["heading_of_motion"]["mae_deg"] == pytest.approx(2.0)
    assert m["heading_of_motion"]["bias_deg"] == pytest.approx(2.0)
    assert m["speed"]["mae_mps"] == pytest.approx(0.0, abs=1e-12)


def test_sigma_calibration_fractions():
    n = 4000
    rng = np.random.default_rng(1)
    truth = VectorTruth(np.arange(n), 0.1 * np.arange(n), np.zeros((n, 3)) + 0.2, np.zeros(n))
    sigma = 0.004
    vel = truth.velocity + sigma * rng.standard_normal((n, 3))
    std = {a: np.full(n, sigma) for a in ("vx", "vy", "vz", "yaw_rate")}
    m, _ = vector_metrics(_estimate(truth, vel, truth.yaw_rate, std), truth)
    c = m["calibration"]["vy"]
    assert c["within_1_sigma"] == pytest.approx(0.683, abs=0.03)
    assert c["within_2_sigma"] == pytest.approx(0.954, abs=0.015)
    # an overconfident std (half the truth) is caught
    std_half = {a: np.full(n, sigma / 2) for a in std}
    m, _ = vector_metrics(_estimate(truth, vel, truth.yaw_rate, std_half), truth)
    assert m["calibration"]["vx"]["within_2_sigma"] < 0.75


def test_missing_frames_are_not_counted():
    truth = _truth(20)
    frames = truth.frame[::2]
    vel = truth.velocity[::2]
    est = VectorEstimate(
        "m", frames, 0.1 * frames,
        {"vx": vel[:, 0], "vy": vel[:, 1], "vz": vel[:, 2], "yaw_rate": truth.yaw_rate[::2]},
        {a: np.full(10, np.nan) for a in ("vx", "vy", "vz", "yaw_rate")},
    )  # fmt: skip
    m, r = vector_metrics(est, truth)
    assert m["axes"]["vx"]["n_frames"] == 10 and m["axes"]["vx"]["coverage"] == 0.5
    assert np.isnan(r.values["vx"][1]) and r.values["vx"][2] == truth.velocity[2, 0]


def test_rigidly_moved_estimate_has_zero_aligned_ate(tmp_path):
    t = np.arange(0, 3, 0.05)
    x, y, yaw = 0.3 * t, 0.05 * t**2, 0.2 * t
    truth = _tum(tmp_path / "truth.tum", t, x, y, yaw)
    a = math.radians(10.0)
    xe = math.cos(a) * x - math.sin(a) * y + 0.3
    ye = math.sin(a) * x + math.cos(a) * y - 0.2
    est = _tum(tmp_path / "est.tum", t, xe, ye, yaw + a)
    r = trajectory_errors(est, truth)
    assert r.metrics["ate"]["se2"]["rmse"] < 1e-6
    assert r.metrics["ate"]["se3"]["rmse"] < 1e-6
    assert r.metrics["ate"]["none"]["rmse"] > 0.1
    # relative motion is unchanged by a rigid move: no RPE
    assert r.metrics["rpe"]["translation_per_s_m"] < 1e-6
    assert r.metrics["rpe"]["rotation_per_s_deg"] < 1e-4
    rot, _ = align_se2(np.stack([x, y, 0 * t], 1), np.stack([xe, ye, 0 * t], 1))
    assert math.degrees(math.atan2(rot[1, 0], rot[0, 0])) == pytest.approx(-10.0)


def _evo_rmse(*args: str) -> float:
    exe = shutil.which(args[0]) or str(Path(sys.executable).parent / args[0])
    out = subprocess.run([exe, *args[1:]], capture_output=True, text=True, check=True).stdout
    for line in out.splitlines():
        cells = line.split()
        if len(cells) == 2 and cells[0] == "rmse":
            return float(cells[1])
    raise AssertionError(f"no rmse in evo's output: {out}")


@pytest.fixture(scope="module")
def odometry_run(tmp_path_factory):
    """The diff-drive turn's truth poses and a noisy odometry trajectory (mmphase odometry)."""
    d = tmp_path_factory.mktemp("odo")
    f = truth_files(d, "diff-drive-turn")
    lines = f["groundtruth"].read_text().splitlines()
    head = lines[0].split(",")
    rng = np.random.default_rng(5)
    rows = ["frame,time_s,velocity_mps,velocity_std_mps,velocity_y_mps,velocity_y_std_mps,"
            "yaw_rate_rps,yaw_rate_std_rps"]  # fmt: skip
    for line in lines[1:]:
        r = dict(zip(head, line.split(","), strict=True))
        vx = float(r["velocity_x_mps"]) + 0.004 * rng.standard_normal()
        vy = float(r["velocity_y_mps"]) + 0.008 * rng.standard_normal()
        w = float(r["yaw_rate_rps"]) + 0.02 * rng.standard_normal()
        rows.append(f"{r['frame']},{r['time_s']},{vx},0.004,{vy},0.008,{w},0.02")
    est = d / "estimate.csv"
    est.write_text("\n".join(rows) + "\n")
    traj = d / "odometry.tum"
    assert main(["odometry", str(est), "--out", str(traj)]) == 0
    from mmphase.radar.config_writers import to_sdk_cfg

    cfg = d / "radar.cfg"
    cfg.write_text(to_sdk_cfg(f["scenario"].config.replace(num_frames=f["frames"])))
    return {**f, "estimate": est, "trajectory": traj, "dir": d, "cfg": cfg}


def test_trajectory_errors_match_evo_api(odometry_run):
    """The same files through evo's own top-level functions (what evo_ape/evo_rpe run)."""
    from evo import main_ape, main_rpe
    from evo.core import sync
    from evo.core.metrics import PoseRelation, Unit
    from evo.tools import file_interface

    truth, traj = str(odometry_run["tum"]), str(odometry_run["trajectory"])
    m = trajectory_errors(traj, truth, delta_m=0.5, delta_s=1.0).metrics

    def pair():
        ref = file_interface.read_tum_trajectory_file(truth)
        est = file_interface.read_tum_trajectory_file(traj)
        return sync.associate_trajectories(ref, est)

    ape = main_ape.ape(*pair(), PoseRelation.translation_part, align=True)
    assert m["ate"]["se3"]["rmse"] == pytest.approx(ape.stats["rmse"], rel=1e-9)
    ape0 = main_ape.ape(*pair(), PoseRelation.translation_part)
    assert m["ate"]["none"]["rmse"] == pytest.approx(ape0.stats["rmse"], rel=1e-9)
    rpe = main_rpe.rpe(
        *pair(), PoseRelation.translation_part, delta=0.5, delta_unit=Unit.meters, all_pairs=True
    )
    assert m["rpe"]["translation_per_m"] * 0.5 == pytest.approx(rpe.stats["rmse"], rel=1e-9)
    k = m["rpe"]["delta_frames"]
    assert m["rpe"]["delta_s"] == pytest.approx(1.0, abs=0.011)
    rpe_s = main_rpe.rpe(
        *pair(), PoseRelation.translation_part, delta=k, delta_unit=Unit.frames, all_pairs=True
    )
    assert m["rpe"]["translation_per_s_m"] == pytest.approx(rpe_s.stats["rmse"], rel=1e-9)
    # a planar pair: the 4-DoF alignment is no better than SE(3) and close to it
    assert m["ate"]["se3"]["rmse"] <= m["ate"]["se2"]["rmse"] + 1e-9
    assert m["ate"]["se2"]["rmse"] < 1.05 * m["ate"]["se3"]["rmse"] + 1e-4
    assert m["end_point_error_ratio"] < 0.03  # the odometry target


@pytest.mark.slow
def test_trajectory_errors_match_evo_command_line(odometry_run):
    truth, traj = str(odometry_run["tum"]), str(odometry_run["trajectory"])
    m = trajectory_errors(traj, truth, delta_m=0.5, delta_s=1.0).metrics
    ate = _evo_rmse("evo_ape", "tum", truth, traj, "-a")
    assert m["ate"]["se3"]["rmse"] == pytest.approx(ate, abs=2e-6)
    assert m["ate"]["none"]["rmse"] == pytest.approx(
        _evo_rmse("evo_ape", "tum", truth, traj), abs=2e-6
    )
    rpe_m = _evo_rmse(
        "evo_rpe", "tum", truth, traj, "--delta", "0.5", "--delta_unit", "m", "--all_pairs"
    )
    assert m["rpe"]["translation_per_m"] * 0.5 == pytest.approx(rpe_m, abs=2e-6)
    k = m["rpe"]["delta_frames"]
    rpe_s = _evo_rmse(
        "evo_rpe", "tum", truth, traj, "--delta", str(k), "--delta_unit", "f", "--all_pairs"
    )
    assert m["rpe"]["translation_per_s_m"] == pytest.approx(rpe_s, abs=2e-6)


def test_cli_evaluate_planar_report(odometry_run, capsys):
    d = odometry_run["dir"]
    cfg = odometry_run["cfg"]
    out = d / "eval"
    code = main(
        ["evaluate", "--estimate", f"phase={odometry_run['estimate']}", "--truth",
         str(odometry_run["groundtruth"]), "--config", str(cfg), "--out", str(out),
         "--trajectory", f"phase={odometry_run['trajectory']}", "--truth-trajectory",
         str(odometry_run["tum"])]
    )  # fmt: skip
    assert code == 0, capsys.readouterr().err
    text = capsys.readouterr().out
    assert "per-axis MAE" in text and "ATE (se2)" in text
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("mae_mps", "rmse_mps", "estimates", "time_offset_s", "alignment"):
        assert key in metrics  # the existing keys stay
    vy = metrics["planar"]["phase"]["axes"]["vy"]
    assert 0.003 < vy["mae_mps"] < 0.012  # 8 mm/s white noise: MAE ~ 6.4 mm/s
    assert metrics["trajectory"]["phase"]["n_poses"] == 30
    report = (out / "report.md").read_text()
    assert "Errors per axis" in report and "Trajectory errors" in report
    for name in ("trajectory.png", "velocity_axes.png", "error_axes.png"):
        assert (out / name).stat().st_size > 1000 and f"]({name})" in report


def test_cli_evaluate_rejects_bad_planar_options(odometry_run, capsys):
    d = odometry_run["dir"]
    cfg = d / "radar.cfg"
    base = ["evaluate", "--estimate", str(odometry_run["estimate"]), "--truth"]
    base += [str(odometry_run["groundtruth"]), "--config", str(cfg), "--out", str(d / "bad")]
    cases = [
        (["--trajectory", str(odometry_run["trajectory"])], "--truth-trajectory"),
        (["--truth-trajectory", str(odometry_run["tum"])], "--trajectory"),
        (["--rpe-delta-m", "0"], "--rpe-delta-m"),
        (["--min-speed", "nan"], "--min-speed"),
    ]
    for extra, message in cases:
        try:
            code = main([*base, *extra])
        except SystemExit as exc:  # a range checked by the option's type (argparse)
            code = exc.code
        assert code == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err
    assert not (d / "bad").exists()


def test_without_evo_the_command_says_how_to_install_it(odometry_run, monkeypatch, capsys):
    for name in ("evo", "evo.core", "evo.tools"):
        monkeypatch.setitem(sys.modules, name, None)  # import fails
    d = odometry_run["dir"]
    code = main(
        ["evaluate", "--estimate", str(odometry_run["estimate"]), "--truth",
         str(odometry_run["groundtruth"]), "--config", str(odometry_run["cfg"]), "--out",
         str(d / "no-evo"), "--trajectory", str(odometry_run["trajectory"]),
         "--truth-trajectory", str(odometry_run["tum"]), "--no-figures"]
    )  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "pip install 'mmphase[odometry]'" in err
    assert len(err.strip().splitlines()) == 1
