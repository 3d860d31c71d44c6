"""TUM trajectories we write load in evo unchanged (evo's own reader), and back in ours."""

from __future__ import annotations

import numpy as np
import pytest

from mmphase.errors import DataError
from mmphase.io.tum import read_tum, write_tum
from mmphase.truth.motion_capture import trajectory_from_tum

file_interface = pytest.importorskip("evo.tools.file_interface")


def _circle(n: int = 50):
    t = 1_700_000_000.0 + 0.1 * np.arange(n)  # absolute stamps, as a robot logs them
    yaw = np.linspace(0.0, 1.5, n)
    pos = np.stack([np.sin(yaw), 1 - np.cos(yaw), 0.01 * np.arange(n)], 1)
    q = np.stack([np.zeros(n), np.zeros(n), np.sin(yaw / 2), np.cos(yaw / 2)], 1)
    return t, pos, q


def test_evo_reads_our_tum(tmp_path):
    t, pos, q = _circle()
    path = tmp_path / "traj.tum"
    assert write_tum(path, t, pos, q, comment="mmphase test\nt x y z qx qy qz qw") == len(t)
    traj = file_interface.read_tum_trajectory_file(str(path))
    assert traj.num_poses == len(t)
    assert np.allclose(traj.timestamps, t, atol=1e-9, rtol=0)
    assert np.allclose(traj.positions_xyz, pos, atol=1e-12)
    # evo keeps quaternions as w x y z
    assert np.allclose(traj.orientations_quat_wxyz, q[:, [3, 0, 1, 2]], atol=1e-12)
    # the path length evo computes is the arc of the helix we wrote
    assert traj.path_length == pytest.approx(np.sum(np.linalg.norm(np.diff(pos, axis=0), axis=1)))
    # and our truth reader reads the same file (times relative to the first)
    ours = trajectory_from_tum(path)
    assert np.allclose(ours.time_s, t - t[0], atol=1e-6)
    assert np.allclose(ours.positions_m[:, 0, :], pos)
    poses = read_tum(path)  # as written
    assert np.allclose(poses.time_s, t, atol=1e-9, rtol=0)
    assert np.allclose(poses.quaternion_xyzw, q, atol=1e-12)


def test_we_read_what_evo_writes(tmp_path):
    from evo.core.trajectory import PoseTrajectory3D

    t, pos, q = _circle(20)
    traj = PoseTrajectory3D(
        positions_xyz=pos, orientations_quat_wxyz=q[:, [3, 0, 1, 2]], timestamps=t
    )
    path = tmp_path / "evo.tum"
    file_interface.write_tum_trajectory_file(str(path), traj)
    ours = read_tum(path)
    assert np.allclose(ours.position_m, pos)
    assert np.allclose(ours.time_s, t, atol=1e-6, rtol=0)


def test_write_tum_checks(tmp_path):
    t, pos, q = _circle(5)
    with pytest.raises(DataError, match="increase"):
        write_tum(tmp_path / "a.tum", t[::-1], pos, q)
    with pytest.raises(DataError, match="unit norm"):
        write_tum(tmp_path / "a.tum", t, pos, 2 * q)
    with pytest.raises(DataError, match="finite"):
        write_tum(tmp_path / "a.tum", t, pos * np.nan, q)
    with pytest.raises(DataError, match="directory"):
        write_tum(tmp_path, t, pos, q)
    with pytest.raises(DataError, match=r"\(n, 3\)"):
        write_tum(tmp_path / "a.tum", t, pos[:, :2], q)
    assert list(tmp_path.iterdir()) == []
