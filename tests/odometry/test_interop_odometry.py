"""``mmphase odometry --out traj.mcap / .db3``: nav_msgs/Odometry + /tf read back; the
odometry's TUM output loads in evo."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("rosbags")
pytest.importorskip("mcap_ros2")

from test_odometry import truth_files

from mmphase.cli import main
from mmphase.io import ros
from mmphase.io.tum import read_tum


@pytest.fixture(scope="module")
def odometry_outputs(tmp_path_factory):
    from mmphase.radar.config_writers import to_sdk_cfg

    d = tmp_path_factory.mktemp("odo")
    f = truth_files(d, "diff-drive-turn")
    cfg = d / "radar.cfg"
    cfg.write_text(to_sdk_cfg(f["scenario"].config.replace(num_frames=f["frames"])))
    # the exact truth with standard deviations, so that a covariance is propagated
    lines = f["groundtruth"].read_text().splitlines()
    est = d / "est.csv"
    stds = "velocity_std_mps,velocity_y_std_mps,velocity_z_std_mps,yaw_rate_std_rps"
    est.write_text(
        "\n".join([f"{lines[0]},{stds}"] + [f"{x},0.01,0.02,0.01,0.005" for x in lines[1:]]) + "\n"
    )
    base = ["odometry", str(est), "--config", str(cfg)]
    outs = {"tum": d / "traj.tum", "mcap": d / "traj.mcap", "db3": d / "traj.db3"}
    assert main([*base, "--out", str(outs["tum"]), "--table", str(d / "traj.csv")]) == 0
    assert main([*base, "--out", str(outs["mcap"])]) == 0
    assert main([*base, "--out", str(outs["db3"])]) == 0
    return d, outs


def _mcap(path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        return [(c.topic, m.log_time, msg) for _, c, m, msg in reader.iter_decoded_messages()]


def _bag(path):
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as r:
        return [(c.topic, t, r.deserialize(raw, c.msgtype)) for c, t, raw in r.messages()]


@pytest.mark.parametrize("kind", ["mcap", "db3"])
def test_odometry_bag_matches_the_tum_and_table(odometry_outputs, kind):
    d, outs = odometry_outputs
    t, p, yaw = read_tum(outs["tum"]).planar()
    msgs = _mcap(outs["mcap"]) if kind == "mcap" else _bag(d / "traj")
    odom = [(ts, m) for topic, ts, m in msgs if topic == "/mmphase/odometry"]
    tf = [m for topic, _, m in msgs if topic == "/tf"]
    assert len(odom) == len(tf) == len(t)
    table = np.genfromtxt(d / "traj.csv", delimiter=",", names=True)
    for i, (ts, o) in enumerate(odom):
        assert ts == round(t[i] * 1e9)
        assert o.header.frame_id == "odom" and o.child_frame_id == "radar"
        pos = o.pose.pose.position
        assert [pos.x, pos.y, pos.z] == pytest.approx(p[i], abs=1e-9)
        q = o.pose.pose.orientation
        assert 2 * math.atan2(q.z, q.w) == pytest.approx(yaw[i], abs=1e-9)
        cov = np.asarray(o.pose.covariance).reshape(6, 6)
        assert cov[0, 0] == pytest.approx(table["x_std_m"][i] ** 2, rel=1e-6, abs=1e-15)
        assert cov[2, 2] == pytest.approx(table["z_std_m"][i] ** 2, rel=1e-6, abs=1e-15)
        assert cov[5, 5] == pytest.approx(table["yaw_std_rad"][i] ** 2, rel=1e-6, abs=1e-15)
        assert cov[0, 1] == pytest.approx(table["xy_cov_m2"][i], rel=1e-6, abs=1e-15)
        assert cov[3, 3] == cov[4, 4] == ros.UNOBSERVED_VARIANCE
        tr = tf[i].transforms[0]
        assert tr.header.frame_id == "odom" and tr.child_frame_id == "radar"
        assert tr.transform.translation.x == pytest.approx(p[i, 0], abs=1e-9)


def test_odometry_tum_loads_in_evo(odometry_outputs):
    file_interface = pytest.importorskip("evo.tools.file_interface")
    _, outs = odometry_outputs
    t, p, yaw = read_tum(outs["tum"]).planar()
    traj = file_interface.read_tum_trajectory_file(str(outs["tum"]))
    assert traj.num_poses == len(t)
    assert np.allclose(traj.positions_xyz, p) and np.allclose(traj.timestamps, t)
    w, z = traj.orientations_quat_wxyz[:, 0], traj.orientations_quat_wxyz[:, 3]
    assert np.allclose(2 * np.arctan2(z, w), yaw, atol=1e-9)


def test_unknown_pose_variances_are_marked_unobserved():
    from mmphase.io.bag import pose_covariance_6x6

    c4 = np.diag([1e-4, 4e-4, np.nan, 1e-3])[None].copy()
    c4[0, 0, 1] = c4[0, 1, 0] = 5e-5
    c4[0, 2, 0] = c4[0, 0, 2] = np.nan
    c6 = pose_covariance_6x6(c4)[0]
    assert np.allclose(np.diag(c6), [1e-4, 4e-4, 1e6, 1e6, 1e6, 1e-3])
    assert c6[0, 1] == c6[1, 0] == 5e-5
    assert c6[0, 2] == c6[2, 0] == 0.0
    assert np.all(np.isfinite(c6)) and np.allclose(c6, c6.T)


def test_odometry_twist_carries_the_estimates_correlations(tmp_path):
    """``odometry --out X.mcap``: the radar twist of each pose has the estimate's
    correlation columns as cross terms (symmetric PSD)."""
    head = (
        "frame,time_s,velocity_mps,velocity_std_mps,n_reflectors,status,velocity_y_mps,"
        "velocity_y_std_mps,yaw_rate_rps,yaw_rate_std_rps,velocity_xy_corr,"
        "velocity_x_yaw_rate_corr,velocity_y_yaw_rate_corr"
    )
    rows = [f"{k},{0.1 * k:.1f},0.3,0.002,5,ok,0.09,0.004,0.3,0.0133,-0.6,-0.6,1" for k in range(6)]
    est = tmp_path / "est.csv"
    est.write_text("\n".join([head, *rows]) + "\n")
    out = tmp_path / "traj.mcap"
    assert main(["odometry", str(est), "--out", str(out)]) == 0
    odom = [m for topic, _, m in _mcap(out) if topic == "/mmphase/odometry"]
    assert len(odom) == 6
    for o in odom:
        c = np.asarray(o.twist.covariance).reshape(6, 6)
        assert np.array_equal(c, c.T)
        assert c[0, 1] == pytest.approx(-0.6 * 0.002 * 0.004, rel=1e-9)
        assert c[1, 5] == pytest.approx(0.004 * 0.0133, rel=1e-9)
        assert c[0, 5] == pytest.approx(-0.6 * 0.002 * 0.0133, rel=1e-9)
        block = c[np.ix_([0, 1, 5], [0, 1, 5])]
        assert np.linalg.eigvalsh(block).min() >= -1e-12 * block.max()
        assert c[2, 2] == ros.UNOBSERVED_VARIANCE and np.count_nonzero(c[2]) == 1
