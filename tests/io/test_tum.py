"""The shared planar TUM parser, writer and yaw <-> quaternion conversions."""

import math

import numpy as np
import pytest

from mmphase.errors import DataError
from mmphase.io.tum import quaternion_to_yaw, read_tum, tum_text, yaw_to_quaternion


def test_yaw_quaternion_round_trip_and_known_values():
    yaw = np.array([0.0, math.pi / 2, -3.0, 3.0])
    q = yaw_to_quaternion(yaw)
    assert np.allclose(q[1], [0, 0, math.sqrt(0.5), math.sqrt(0.5)])
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
    assert np.allclose(quaternion_to_yaw(q), yaw)
    # a rotation of pi/2 about z takes x to y: the yaw is the angle of the rotated x axis
    assert quaternion_to_yaw(np.array([[0, 0, math.sin(0.6), math.cos(0.6)]]))[0] == (
        pytest.approx(1.2)
    )


def test_written_text_reads_back(tmp_path):
    t = np.array([10.0, 10.5, 11.25])
    pos = np.array([[0.0, 0.0, 0.0], [1.25, -0.5, 0.1], [2.0, 1.0, -0.2]])
    yaw = np.array([0.0, 0.7, -2.5])
    path = tmp_path / "a.tum"
    path.write_text(tum_text(t, pos, yaw, header="note") + "12 1 2 3 0 0 0 1  # inline\n")
    assert path.read_text().splitlines()[0] == "# note"
    rt, rp, rq = read_tum(path)
    assert np.array_equal(rt, [10.0, 10.5, 11.25, 12.0])
    assert np.allclose(rp[:3], pos, atol=1e-9) and np.array_equal(rp[3], [1, 2, 3])
    assert np.allclose(quaternion_to_yaw(rq[:3]), yaw, atol=1e-11)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("0 1 2 3 0 0 0\n", r"b\.tum:1: expected 't x y z qx qy qz qw' \(8 numbers\)"),
        ("# c\n0 1 2 3 0 0 x 1\n", r"b\.tum:2: not a number in '0 1 2 3 0 0 x 1'"),
    ],
)
def test_bad_lines_are_named(tmp_path, text, message):
    (tmp_path / "b.tum").write_text(text)
    with pytest.raises(DataError, match=message):
        read_tum(tmp_path / "b.tum")


def test_missing_file_and_empty_file(tmp_path):
    with pytest.raises(DataError, match="trajectory file not found"):
        read_tum(tmp_path / "none.tum")
    (tmp_path / "e.tum").write_text("# only a comment\n")
    t, p, q = read_tum(tmp_path / "e.tum")
    assert t.shape == (0,) and p.shape == (0, 3) and q.shape == (0, 4)
