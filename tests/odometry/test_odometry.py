"""Odometry: per-frame velocity and yaw rate integrated into the radar's trajectory."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mmphase.cli import main
from mmphase.errors import MmphaseError
from mmphase.io.imu_csv import read_imu_csv
from mmphase.io.tum import read_tum
from mmphase.odometry.integrate import (
    FrameVelocities,
    Mount,
    end_point_error,
    gyro_heading,
    integrate,
    platform_trajectory,
    read_frame_velocities,
)
from mmphase.sim import PlatformPath, get_scenario
from mmphase.sim.sensors import (
    groundtruth_csv,
    groundtruth_table,
    groundtruth_vectors,
    imu_csv,
    imu_table,
    radar_poses,
    sensor_timing,
    tum_text,
    tum_times,
)
from mmphase.sim.synth import default_path_span
from mmphase.velocity.covariance import correlation_matrices


def truth_files(directory: Path, name: str) -> dict:
    """The truth files of a built-in scenario (no radar synthesis: fast)."""
    s = get_scenario(name)
    n = s.frames
    times, vel = groundtruth_table(s, n)
    vec, yaw = groundtruth_vectors(s, n)
    out = {"scenario": s, "frames": n}
    out["groundtruth"] = directory / "groundtruth.csv"
    out["groundtruth"].write_text(groundtruth_csv(times, vel, vec, yaw))
    path = PlatformPath.build(s.motion, *default_path_span(s))
    pt = tum_times(s, n)
    out["tum"] = directory / "groundtruth.tum"
    out["tum"].write_text(tum_text(pt, *radar_poses(path, pt)))
    t, acc, gyro = imu_table(s, sensor_timing(s), seed=0)
    out["imu"] = directory / "imu.csv"
    out["imu"].write_text(imu_csv(t, acc, gyro))
    out["path"] = path
    out["offset"] = s.config.active_frame_time_s / 2
    return out


def _epe(odo, tum_path) -> tuple[float, float]:
    tt, tp, ty = read_tum(tum_path).planar()
    return end_point_error(odo.time_s, odo.position, tt, tp, ty)


def test_constant_turn_integrates_to_the_arc():
    n, v, w = 31, 0.4, 0.5
    fv = FrameVelocities(
        frame=np.arange(n),
        time_s=0.1 * np.arange(n),
        vx=np.full(n, v),
        vy=np.zeros(n),
        vz=np.full(n, 0.01),
        yaw_rate=np.full(n, w),
    )
    odo = integrate(fv)
    t = odo.time_s
    r = v / w
    expected = np.stack([r * np.sin(w * t), r * (1 - np.cos(w * t)), 0.01 * t], axis=1)
    assert np.max(np.abs(odo.position - expected)) < 1e-5
    assert np.allclose(odo.yaw, w * t)
    assert odo.path_length_m == pytest.approx(math.hypot(v, 0.01) * t[-1], rel=1e-4)
    assert odo.yaw_source == "estimate" and odo.n_bridged == 0
    assert np.all(np.isnan(odo.position_std_m[1:]))  # no std columns: covariance unknown


@pytest.mark.parametrize(
    "name", ["diff-drive-turn", "holonomic-slide", "rotate-in-place", "handheld-oblique"]
)
def test_exact_truth_integrates_to_the_truth_poses(tmp_path, name):
    f = truth_files(tmp_path, name)
    vel, warnings = read_frame_velocities(f["groundtruth"])
    assert warnings == []
    odo = integrate(vel, sample_offset_s=f["offset"])
    err, length = _epe(odo, f["tum"])
    assert length > 0.3
    assert err < 2e-3 * length  # 0.2 % of the path from the integration alone
    # with the gyro instead of the yaw rate
    gyro = gyro_heading(read_imu_csv(f["imu"]))
    assert gyro.bias_radps == pytest.approx(f["scenario"].sensors.gyro_bias_radps[2], abs=2e-4)
    odo_imu = integrate(vel, gyro=gyro, sample_offset_s=f["offset"])
    assert odo_imu.yaw_source == "imu"
    err_imu, _ = _epe(odo_imu, f["tum"])
    assert err_imu < 0.01 * length


def _noisy_estimate(path: Path, out: Path, sigma: dict, seed: int, drop=()) -> None:
    """The truth with white noise of the given std per column (and std columns)."""
    lines = path.read_text().splitlines()
    head = lines[0].split(",")
    rng = np.random.default_rng(seed)
    cols = ["frame", "time_s", "velocity_mps", "velocity_std_mps", "velocity_y_mps"]
    cols += ["velocity_y_std_mps", "yaw_rate_rps", "yaw_rate_std_rps"]
    rows = [",".join(cols)]
    for k, line in enumerate(lines[1:]):
        r = dict(zip(head, line.split(","), strict=True))
        if k in drop:
            rows.append(f"{r['frame']},{r['time_s']},,,,,,")
            continue
        vx = float(r["velocity_x_mps"]) + sigma["vx"] * rng.standard_normal()
        vy = float(r["velocity_y_mps"]) + sigma["vy"] * rng.standard_normal()
        wz = float(r["yaw_rate_rps"]) + sigma["w"] * rng.standard_normal()
        rows.append(
            f"{r['frame']},{r['time_s']},{vx},{sigma['vx']},{vy},{sigma['vy']},{wz},{sigma['w']}"
        )
    out.write_text("\n".join(rows) + "\n")


def test_noisy_estimates_stay_within_their_propagated_covariance(tmp_path):
    f = truth_files(tmp_path, "diff-drive-turn")
    sigma = {"vx": 0.005, "vy": 0.01, "w": 0.03}
    tt, tp, ty = read_tum(f["tum"]).planar()
    inside, errors, stds = 0, [], []
    trials = 40
    for seed in range(trials):
        est = tmp_path / f"est{seed}.csv"
        _noisy_estimate(f["groundtruth"], est, sigma, seed)
        odo = integrate(read_frame_velocities(est)[0], sample_offset_s=f["offset"])
        err, length = end_point_error(odo.time_s, odo.position, tt, tp, ty)
        errors.append(err / length)
        # Mahalanobis distance of the end point in x, y
        d = odo.position[-1, :2] - np.array(
            [np.interp(odo.time_s[-1], tt, tp[:, k]) for k in range(2)]
        )
        cov = odo.covariance[-1, :2, :2]
        inside += float(d @ np.linalg.solve(cov, d)) < 5.99  # 95 % of a 2-D Gaussian
        stds.append(odo.position_std_m[-1])
    # the odometry target at the estimator's per-axis targets: <= 3 % of the path
    assert np.median(errors) < 0.03
    assert 0.8 <= inside / trials <= 1.0
    assert np.all(np.diff(odo.position_std_m) >= -1e-12)  # the drift grows


def test_bridged_frames_are_counted_and_interpolated(tmp_path):
    f = truth_files(tmp_path, "holonomic-slide")
    est = tmp_path / "gaps.csv"
    _noisy_estimate(f["groundtruth"], est, {"vx": 0.0, "vy": 0.0, "w": 0.0}, 0, drop=(5, 6, 20))
    odo = integrate(read_frame_velocities(est)[0], sample_offset_s=f["offset"])
    assert odo.n_bridged == 3 and list(np.flatnonzero(odo.bridged)) == [5, 6, 20]
    err, length = _epe(odo, f["tum"])
    assert err < 0.01 * length


def test_frame_numbers_absent_from_the_table_are_bridged_and_counted(tmp_path):
    f = truth_files(tmp_path, "holonomic-slide")
    lines = f["groundtruth"].read_text().splitlines()
    est = tmp_path / "holes.csv"
    est.write_text("\n".join(lines[:8] + lines[11:]) + "\n")  # frames 7, 8, 9 absent
    odo = integrate(read_frame_velocities(est)[0], sample_offset_s=f["offset"])
    assert odo.n_bridged == 3 and odo.absent_frames == 3 and len(odo.frame) == f["frames"] - 3
    assert any("absent" in w for w in odo.warnings)
    err, length = _epe(odo, f["tum"])
    assert err < 0.01 * length


def test_forward_only_estimate_warns_and_uses_vy_zero(tmp_path):
    est = tmp_path / "fwd.csv"
    est.write_text(
        "frame,time_s,velocity_mps\n" + "".join(f"{k},{0.1 * k},0.2\n" for k in range(11))
    )
    vel, warnings = read_frame_velocities(est)
    assert any("velocity_y_mps" in w for w in warnings)
    odo = integrate(vel)
    assert odo.yaw_source == "none" and any("does not turn" in w for w in odo.warnings)
    assert odo.position[-1] == pytest.approx([0.2, 0.0, 0.0], abs=1e-12)


def test_diff_drive_constraint_gives_the_yaw_rate(tmp_path):
    """Without a yaw-rate column: omega = vy / FWD (no side slip at the axle)."""
    f = truth_files(tmp_path, "diff-drive-turn")
    lines = f["groundtruth"].read_text().splitlines()
    head = lines[0].split(",")
    keep = [head.index(c) for c in ("frame", "time_s", "velocity_mps", "velocity_y_mps")]
    est = tmp_path / "no-yaw.csv"
    est.write_text("\n".join(",".join(line.split(",")[k] for k in keep) for line in lines) + "\n")
    vel, _ = read_frame_velocities(est)
    with pytest.raises(MmphaseError, match="needs a mount with forward_m != 0"):
        integrate(vel, platform="diff-drive")
    odo = integrate(vel, platform="diff-drive", mount=Mount(0.30), sample_offset_s=f["offset"])
    assert odo.yaw_source == "diff-drive"
    err, length = _epe(odo, f["tum"])
    assert err < 2e-3 * length
    # the platform (axle) trajectory: the axle's world path from the simulator
    axle = platform_trajectory(odo, Mount(0.30))
    body = f["path"].body_position(odo.time_s)
    psi0 = float(f["path"].body_heading(np.zeros(1))[0])
    d = body - body[0]
    rel = np.stack(
        [
            -d[:, 0] * math.sin(psi0) + d[:, 1] * math.cos(psi0),
            -(d[:, 0] * math.cos(psi0) + d[:, 1] * math.sin(psi0)),
        ],
        axis=1,
    )  # simulator world (x right, y forward) -> REP 103 (x forward, y left)
    assert np.max(np.abs(axle.position[:, :2] - rel)) < 3e-3


def test_cli_writes_tum_and_table(tmp_path, capsys):
    f = truth_files(tmp_path, "diff-drive-turn")
    cfg = tmp_path / "radar.cfg"
    from mmphase.radar.config_writers import to_sdk_cfg

    cfg.write_text(to_sdk_cfg(f["scenario"].config.replace(num_frames=f["frames"])))
    out = tmp_path / "traj.tum"
    table = tmp_path / "traj.parquet"
    code = main(
        [
            "odometry",
            str(f["groundtruth"]),
            "--out",
            str(out),
            "--table",
            str(table),
            "--config",
            str(cfg),
        ]
    )
    assert code == 0
    err = capsys.readouterr().err
    assert "0 bridged" in err and "yaw from estimate" in err
    t, p, yaw = read_tum(out).planar()
    assert len(t) == f["frames"] and np.allclose(p[0], 0) and yaw[0] == 0
    e, length = end_point_error(t, p, *read_tum(f["tum"]).planar())
    assert e < 2e-3 * length
    import pyarrow.parquet as pq

    tab = pq.read_table(table).to_pydict()
    assert tab["x_m"][-1] == pytest.approx(p[-1, 0], abs=1e-9)
    assert {"x_std_m", "position_std_m", "bridged"} <= set(tab)
    # the IMU's gyro instead, and a CSV out with --format
    out_csv = tmp_path / "imu-traj.txt"
    code = main(
        [
            "odometry",
            str(f["groundtruth"]),
            "--imu",
            str(f["imu"]),
            "--out",
            str(out_csv),
            "--format",
            "csv",
        ]
    )
    assert code == 0 and out_csv.read_text().startswith("frame,time_s,x_m")


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--substeps", "0"], "--substeps"),
        (["--frame", "platform"], "--mount"),
        (["--mount", "0.3,nan"], "--mount"),
        (["--imu-still", "1.0"], "--imu"),
        (["--platform", "diff-drive"], "--mount"),
    ],
)
def test_cli_rejects_bad_options(tmp_path, capsys, extra, message):
    est = tmp_path / "est.csv"
    est.write_text("frame,time_s,velocity_mps\n0,0,0.1\n1,0.1,0.1\n")
    before = est.read_bytes()
    try:
        code = main(["odometry", str(est), "--out", str(tmp_path / "t.tum"), *extra])
    except SystemExit as exc:  # a range checked by the option's type (argparse)
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert est.read_bytes() == before and not (tmp_path / "t.tum").exists()


def test_cli_checks_outputs(tmp_path, capsys):
    est = tmp_path / "est.csv"
    est.write_text("frame,time_s,velocity_mps\n0,0,0.1\n1,0.1,0.1\n")
    assert main(["odometry", str(est), "--out", str(est)]) == 2
    assert main(["odometry", str(est), "--out", str(tmp_path)]) == 2
    assert main(["odometry", str(est), "--out", str(tmp_path / "no" / "t.tum")]) == 2
    assert main(["odometry", str(tmp_path / "missing.csv"), "--out", str(tmp_path / "t.tum")]) == 2
    assert est.read_text().startswith("frame,time_s")
    assert not list(tmp_path.glob("*.tmp"))


@pytest.mark.parametrize("yaw_source", ["estimate", "diff-drive"])
def test_correlated_velocity_errors_propagate_as_a_monte_carlo_says(yaw_source):
    """A diff-drive turn whose vx, vy errors correlate (rho -0.5) and whose yaw rate is
    vy / FWD (from the estimate's column with its correlations, or from the constraint):
    the propagated end-pose covariance matches the scatter of 400 noisy integrations;
    without the correlation columns (vx, vy independent) it does not."""
    n, dt, fwd = 21, 0.1, 0.3
    vx, vy = 0.3, 0.5 * fwd
    sx, sy, rho = 0.004, 0.006, -0.5
    chol = np.linalg.cholesky(np.array([[sx * sx, rho * sx * sy], [rho * sx * sy, sy * sy]]))
    cells = {
        "velocity_xy_corr": np.full(n, rho),
        "velocity_x_yaw_rate_corr": np.full(n, rho),
        "velocity_y_yaw_rate_corr": np.ones(n),
    }
    corr = correlation_matrices(cells, n)
    options = {}
    if yaw_source == "diff-drive":
        options = {"platform": "diff-drive", "mount": Mount(forward_m=fwd)}

    def integrated(ex, ey, correlation):
        has_yaw = yaw_source == "estimate"
        v = FrameVelocities(
            frame=np.arange(n),
            time_s=dt * np.arange(n),
            vx=vx + ex,
            vy=vy + ey,
            vz=np.zeros(n),
            yaw_rate=(vy + ey) / fwd if has_yaw else np.full(n, np.nan),
            vx_std=np.full(n, sx),
            vy_std=np.full(n, sy),
            vz_std=np.zeros(n),
            yaw_rate_std=np.full(n, sy / fwd if has_yaw else np.nan),
            has_yaw_rate=has_yaw,
            correlation=correlation,
        )
        odo = integrate(v, **options)
        assert odo.yaw_source == yaw_source
        return odo

    rng = np.random.default_rng(1)
    ends = []
    for _ in range(400):
        e = rng.standard_normal((n, 2)) @ chol.T
        odo = integrated(e[:, 0], e[:, 1], None)
        ends.append([odo.position[-1, 0], odo.position[-1, 1], odo.yaw[-1]])
    scatter = np.cov(np.array(ends).T)
    pick = np.ix_([0, 1, 3], [0, 1, 3])
    zero = np.zeros(n)
    full = integrated(zero, zero, corr).covariance[-1][pick]
    independent = integrated(zero, zero, None).covariance[-1][pick]
    assert np.diag(full) == pytest.approx(np.diag(scatter), rel=0.2)
    assert full[0, 1] == pytest.approx(scatter[0, 1], rel=0.25)
    assert full[1, 2] == pytest.approx(scatter[1, 2], rel=0.25)
    assert np.linalg.eigvalsh(full).min() > 0
    # without the correlation columns the x variance fails the same 20 % check
    assert independent[0, 0] != pytest.approx(scatter[0, 0], rel=0.2)
