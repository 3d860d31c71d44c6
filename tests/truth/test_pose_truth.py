"""Planar truth: pose trajectories (TUM, Vicon markers) to per-frame vx, vy, vz, yaw rate."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mmphase.cli import main
from mmphase.radar.config_writers import to_sdk_cfg
from mmphase.radar.mount import Mount
from mmphase.sim import PlatformPath, get_scenario
from mmphase.sim.sensors import (
    MARKERS_BODY_M,
    groundtruth_csv,
    groundtruth_table,
    groundtruth_vectors,
    radar_poses,
    sensor_timing,
    tum_text,
    tum_times,
    vicon_csv,
)
from mmphase.sim.synth import default_path_span
from mmphase.truth.motion_capture import read_vicon_csv
from mmphase.truth.poses import (
    poses_from_markers,
    poses_from_tum,
    read_vector_truth_csv,
    vector_truth,
)

LAYOUT = {name: (p[1], -p[0], p[2]) for name, p in MARKERS_BODY_M}  # REP 103


@pytest.fixture(scope="module", params=["diff-drive-turn", "handheld-oblique"])
def files(request, tmp_path_factory):
    name = request.param
    d = tmp_path_factory.mktemp(name)
    s = get_scenario(name)
    n = s.frames
    path = PlatformPath.build(s.motion, *default_path_span(s))
    timing = sensor_timing(s)
    (d / "vicon.csv").write_text(vicon_csv(s, path, timing, seed=0))
    pt = tum_times(s, n)
    (d / "truth.tum").write_text(tum_text(pt, *radar_poses(path, pt)))
    times, vel = groundtruth_table(s, n)
    vec, yaw = groundtruth_vectors(s, n)
    (d / "groundtruth.csv").write_text(groundtruth_csv(times, vel, vec, yaw))
    (d / "radar.cfg").write_text(to_sdk_cfg(s.config.replace(num_frames=n)))
    (d / "layout.json").write_text(json.dumps(LAYOUT))
    return {"dir": d, "s": s, "n": n, "vec": vec, "yaw": yaw, "offset": timing.time_offset_s}


def test_tum_of_the_radar_gives_the_exact_truth(files):
    poses = poses_from_tum(files["dir"] / "truth.tum")
    vt = vector_truth(poses, files["s"].config, frames=files["n"])
    ok = np.isfinite(vt.velocity[:, 0])
    assert ok.sum() >= files["n"] - 1  # the last window may end past the poses
    # the smoothing window blurs the kinks of the motion (a yaw-rate knot) a little
    assert np.max(np.abs(vt.velocity[ok] - files["vec"][ok])) < 5e-3
    assert np.max(np.abs(vt.yaw_rate[ok] - files["yaw"][ok])) < 0.01
    assert np.mean(np.abs(vt.velocity[ok] - files["vec"][ok])) < 5e-4


def test_vicon_markers_with_their_layout(files):
    traj = read_vicon_csv(files["dir"] / "vicon.csv")
    poses = poses_from_markers(traj, layout=LAYOUT)
    vt = vector_truth(poses, files["s"].config, frames=files["n"], time_offset_s=files["offset"])
    err = np.abs(vt.velocity - files["vec"])
    # 0.5 mm marker noise: a few mm/s per axis
    assert np.nanmean(err[:, 0]) < 5e-3 and np.nanmean(err[:, 1]) < 5e-3
    assert np.nanmean(np.abs(vt.yaw_rate - files["yaw"])) < 0.02
    # without a layout, with the radar's offset from the markers' centroid as the mount
    # (x along the initial motion: a platform that starts straight, not a wobbling hand)
    if files["s"].name != "diff-drive-turn":
        return
    centroid = np.mean([LAYOUT[k] for k in LAYOUT], axis=0)
    mount = Mount(-centroid[0], -centroid[1], files["s"].motion.mount.yaw_deg)
    auto = poses_from_markers(traj, mount=mount)
    va = vector_truth(auto, files["s"].config, frames=files["n"], time_offset_s=files["offset"])
    assert np.nanmean(np.abs(va.velocity[:, :2] - files["vec"][:, :2])) < 6e-3


def test_cli_planar_truth_from_tum_and_vicon(files, capsys):
    d = files["dir"]
    out = d / "planar.csv"
    code = main(
        [
            "truth",
            str(d / "truth.tum"),
            "--config",
            str(d / "radar.cfg"),
            "--out",
            str(out),
            "--motion",
            "planar",
        ]
    )
    assert code == 0, capsys.readouterr().err
    vt = read_vector_truth_csv(out)
    assert vt is not None
    head = out.read_text().splitlines()[0]
    assert head == (
        "frame,time_s,velocity_mps,velocity_x_mps,velocity_y_mps,velocity_z_mps,yaw_rate_rps"
    )
    ok = np.isfinite(vt.velocity[:, 1])
    assert np.mean(np.abs(vt.velocity[ok, 1] - files["vec"][ok, 1])) < 5e-4
    out2 = d / "planar-vicon.csv"
    code = main(
        [
            "truth",
            str(d / "vicon.csv"),
            "--config",
            str(d / "radar.cfg"),
            "--out",
            str(out2),
            "--motion",
            "planar",
            "--marker-layout",
            str(d / "layout.json"),
            "--time-offset",
            str(files["offset"]),
        ]
    )
    assert code == 0
    vv = read_vector_truth_csv(out2)
    assert np.nanmean(np.abs(vv.velocity[:, 1] - files["vec"][:, 1])) < 5e-3
    # the clock offset found by matching the exact truth as an "estimate": on every axis
    # that varies (the diff-drive run keeps vx constant: its vy and yaw rate pin it)
    capsys.readouterr()
    out3 = d / "planar-aligned.csv"
    code = main(
        [
            "truth",
            str(d / "vicon.csv"),
            "--config",
            str(d / "radar.cfg"),
            "--out",
            str(out3),
            "--motion",
            "planar",
            "--marker-layout",
            str(d / "layout.json"),
            "--estimate",
            str(d / "groundtruth.csv"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 0
    found = float(err.split("time_offset_s = ")[1].split()[0])
    assert found == pytest.approx(files["offset"], abs=0.01)
    if files["s"].name == "diff-drive-turn":
        assert "[vy, yaw rate]" in err  # vx is constant: left out


def _planar_align(d, trajectory, estimate, out):
    return main(
        [
            "truth",
            str(trajectory),
            "--config",
            str(d / "radar.cfg"),
            "--out",
            str(out),
            "--motion",
            "planar",
            "--estimate",
            str(estimate),
            "--align",
            "auto",
        ]
    )


@pytest.mark.parametrize("files", ["diff-drive-turn"], indirect=True)
def test_align_auto_on_a_constant_speed_turn_uses_vy_and_yaw_rate(files, capsys, tmp_path):
    """diff-drive-turn: vx constant, vy and the yaw rate vary. A known offset applied to
    the truth's clock is found from them; with only vx in the estimate there is nothing
    to match and the command says so in one line (exit 2)."""
    d, s = files["dir"], files["s"]
    assert s.name == "diff-drive-turn"
    # TUM times count from the first pose: poses from radar time -0.437 s put radar
    # time 0 at truth time 0.437 s (and they go on 0.3 s past the last frame, as a
    # motion capture does)
    shift = 0.437
    path = PlatformPath.build(s.motion, *default_path_span(s))
    pt = tum_times(s, files["n"])
    pt = np.concatenate([-shift + 0.01 * np.arange(43), pt, pt[-1] + 0.01 * np.arange(1, 31)])
    shifted = tmp_path / "shifted.tum"
    shifted.write_text(tum_text(pt, *radar_poses(path, pt)))
    capsys.readouterr()
    assert _planar_align(d, shifted, d / "groundtruth.csv", tmp_path / "a.csv") == 0
    err = capsys.readouterr().err
    found = float(err.split("time_offset_s = ")[1].split()[0])
    assert found == pytest.approx(shift, abs=0.005)
    assert "[vy, yaw rate]" in err
    vt = read_vector_truth_csv(tmp_path / "a.csv")
    ok = np.isfinite(vt.velocity[:, 1])
    assert ok.sum() >= files["n"] - 1
    assert np.mean(np.abs(vt.velocity[ok, 1] - files["vec"][ok, 1])) < 1e-3
    # a forward-only estimate of the same run: vx alone is constant
    fwd = tmp_path / "forward.csv"
    lines = (d / "groundtruth.csv").read_text().splitlines()
    fwd.write_text("\n".join(",".join(x.split(",")[:3]) for x in lines) + "\n")
    assert _planar_align(d, shifted, fwd, tmp_path / "b.csv") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "no estimated axis varies enough" in err and "vx" in err
    assert not (tmp_path / "b.csv").exists()


def test_align_auto_refuses_a_run_where_nothing_varies(tmp_path, capsys):
    """A straight run at constant speed (reached before frame 0): no axis pins an offset."""
    from mmphase.sim import SpeedProfile, make_scenario, reflectors_at

    s = make_scenario("demo", reflectors_at([4.0]), speed=SpeedProfile.constant(0.3), frames=20)
    n = s.frames
    path = PlatformPath.build(s.motion, *default_path_span(s))
    pt = tum_times(s, n)
    (tmp_path / "truth.tum").write_text(tum_text(pt, *radar_poses(path, pt)))
    times, vel = groundtruth_table(s, n)
    vec, yaw = groundtruth_vectors(s, n)
    assert np.ptp(vec[:, 0]) < 1e-9
    (tmp_path / "groundtruth.csv").write_text(groundtruth_csv(times, vel, vec, yaw))
    (tmp_path / "radar.cfg").write_text(to_sdk_cfg(s.config.replace(num_frames=n)))
    code = _planar_align(tmp_path, tmp_path / "truth.tum", tmp_path / "groundtruth.csv",
                         tmp_path / "out.csv")  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "Traceback" not in err
    assert "cannot align clocks: no estimated axis varies enough" in err
    for label in ("vx 0 mm/s", "vy 0 mm/s", "yaw rate 0 rad/s"):
        assert label in err
    assert "--time-offset" in err
    assert not (tmp_path / "out.csv").exists()
    # the forward truth (one axis) refuses the same way
    code = main(["truth", str(tmp_path / "truth.tum"), "--config", str(tmp_path / "radar.cfg"),
                 "--out", str(tmp_path / "fwd.csv"), "--estimate",
                 str(tmp_path / "groundtruth.csv"), "--align", "auto"])  # fmt: skip
    lines = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in lines if not line.startswith("warning:")]
    assert code == 2 and len(errors) == 1 and "Traceback" not in errors[0]
    assert "no estimated axis varies enough" in errors[0] and "vx 0 mm/s" in errors[0]
    assert not (tmp_path / "fwd.csv").exists()


def test_cli_planar_rejects_bad_input(files, capsys):
    d = files["dir"]
    base = ["truth", str(d / "truth.tum"), "--config", str(d / "radar.cfg"), "--out"]
    assert main([*base, str(d / "x.csv"), "--motion", "planar", "--mount", "0,0"]) == 2
    assert main([*base, str(d / "y.csv"), "--mount", "0,0"]) == 2  # needs --motion planar
    assert main([*base, str(d / "truth.tum"), "--motion", "planar"]) == 2  # out = input
    with pytest.raises(SystemExit) as exc:  # an argparse range error
        main([*base, str(d / "z.csv"), "--motion", "planar", "--smooth", "-1"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert not (d / "x.csv").exists() and not (d / "y.csv").exists()


def test_sign_of_vy_in_a_left_turn_from_tum(tmp_path):
    """A radar ahead of the axle in a left turn moves to its left: vy > 0 (REP 103)."""
    t = np.linspace(0.0, 3.0, 301)
    w, v, a = 0.5, 0.3, 0.3
    psi = w * t
    # axle on a circle of radius v/w from (0,0) heading +x (REP 103 world: x fwd, y left)
    r = v / w
    axle = np.stack([r * np.sin(psi), r * (1 - np.cos(psi))], axis=1)
    radar = axle + a * np.stack([np.cos(psi), np.sin(psi)], axis=1)
    lines = [
        f"{ti} {x} {y} 0 0 0 {math.sin(p / 2)} {math.cos(p / 2)}"
        for ti, (x, y), p in zip(t, radar, psi, strict=True)
    ]
    (tmp_path / "t.tum").write_text("\n".join(lines) + "\n")
    cfg = get_scenario("diff-drive-turn").config
    vt = vector_truth(poses_from_tum(tmp_path / "t.tum"), cfg, frames=20)
    ok = np.isfinite(vt.velocity[:, 0])
    assert np.allclose(vt.velocity[ok, 0], v, atol=1e-4)
    assert np.allclose(vt.velocity[ok, 1], w * a, atol=1e-4)
    assert np.allclose(vt.yaw_rate[ok], w, atol=1e-6)
