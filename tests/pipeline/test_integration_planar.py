"""Integration across branches: a planar estimate (issue 9) through the ROS outputs (issue 11)
and back into the table readers."""

from __future__ import annotations

import numpy as np
import pytest

from mmphase.cli import main

HEADER = (
    "frame,time_s,velocity_mps,velocity_std_mps,n_reflectors,status,"
    "velocity_y_mps,velocity_y_std_mps,yaw_rate_rps,yaw_rate_std_rps"
)


def _planar_estimate(path, n=10):
    """A left-turning radar: vx 0.3 m/s, vy 0.09 m/s (left), yaw rate +0.3 rad/s (CCW);
    frame 4 has no estimate."""
    rows = [HEADER]
    for k in range(n):
        if k == 4:
            rows.append(f"{k},{0.1 * k:.1f},,,0,no-estimate,,,,")
        else:
            rows.append(f"{k},{0.1 * k:.1f},0.3,0.002,5,ok,0.09,0.004,0.3,0.01")
    path.write_text("\n".join(rows) + "\n")
    return path


def test_odometry_mcap_carries_the_estimates_twist(tmp_path):
    """nav_msgs/Odometry's twist is the radar's velocity from the estimate (it was all
    zeros), its covariance the estimate's variances; unobserved axes stay unobserved."""
    pytest.importorskip("mcap_ros2")
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from mmphase.io import ros

    est = _planar_estimate(tmp_path / "est.csv")
    out = tmp_path / "traj.mcap"
    assert main(["odometry", str(est), "--out", str(out)]) == 0
    with open(out, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        odoms = [
            m for _, c, _, m in reader.iter_decoded_messages() if c.topic == "/mmphase/odometry"
        ]
    assert len(odoms) == 10
    big = ros.UNOBSERVED_VARIANCE
    for k, msg in enumerate(odoms):
        tw = msg.twist.twist
        cov = np.asarray(msg.twist.covariance).reshape(6, 6)
        assert msg.child_frame_id == "radar"
        if k == 4:  # bridged: nothing known about the radar's velocity there
            assert np.allclose(np.diag(cov), big)
            continue
        assert (tw.linear.x, tw.linear.y, tw.angular.z) == pytest.approx((0.3, 0.09, 0.3))
        assert tw.linear.z == 0.0
        assert np.diag(cov) == pytest.approx([0.002**2, 0.004**2, big, big, big, 0.01**2])
    # the pose turns left (y > 0) and counter-clockwise (qz > 0), REP 103
    last = odoms[-1].pose.pose
    assert last.position.y > 0 and last.orientation.z > 0


def test_forward_estimate_odometry_twist_marks_vy_unobserved(tmp_path):
    pytest.importorskip("mcap_ros2")
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from mmphase.io import ros

    est = tmp_path / "fwd.csv"
    est.write_text(
        "frame,time_s,velocity_mps,velocity_std_mps\n"
        + "".join(f"{k},{0.1 * k:.1f},0.2,0.001\n" for k in range(5))
    )
    out = tmp_path / "traj.mcap"
    assert main(["odometry", str(est), "--out", str(out)]) == 0
    with open(out, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        msgs = [m for _, c, _, m in reader.iter_decoded_messages() if c.topic.endswith("odometry")]
    cov = np.diag(np.asarray(msgs[-1].twist.covariance).reshape(6, 6))
    assert msgs[-1].twist.twist.linear.x == pytest.approx(0.2)
    assert cov[0] == pytest.approx(0.001**2)
    assert cov[1] == ros.UNOBSERVED_VARIANCE and cov[5] == ros.UNOBSERVED_VARIANCE


def test_a_bag_given_as_an_estimate_table_is_a_one_line_error(tmp_path, capsys):
    """odometry on the est.mcap that estimate --out wrote: exit 2 and one line, no
    UnicodeDecodeError traceback; the same for binary data named .csv."""
    bag = tmp_path / "est.mcap"
    bag.write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 4)
    fake = tmp_path / "fake.csv"
    fake.write_bytes(bytes(range(128, 256)) * 40)
    for src in (bag, fake):
        out = tmp_path / "traj.tum"
        assert main(["odometry", str(src), "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and str(src) in err[0], err
        assert not out.exists()


def test_rosbag2_outputs_say_the_directory_they_wrote(tmp_path, capsys):
    """`--out traj.db3` is the rosbag2 directory traj/ (as ros2 bag record -o): the closing
    line names what exists."""
    pytest.importorskip("rosbags")
    est = _planar_estimate(tmp_path / "est.csv")
    assert main(["odometry", str(est), "--out", str(tmp_path / "traj.db3")]) == 0
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last == f"wrote {tmp_path / 'traj'}"
    assert (tmp_path / "traj" / "metadata.yaml").is_file()
