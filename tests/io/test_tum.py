"""The one TUM reader, its writer and yaw <-> quaternion conversions."""

import math

import numpy as np
import pytest

from mmphase.errors import DataError
from mmphase.io.tum import quaternion_to_yaw, read_tum, tum_text, write_tum, yaw_to_quaternion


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
    path.write_text(tum_text(t, pos, yaw_rad=yaw, comment="note") + "12 1 2 3 0 0 0 1  # inline\n")
    assert path.read_text().splitlines()[0] == "# note"
    got = read_tum(path)
    rt, rp, rq = got.time_s, got.position_m, got.quaternion_xyzw
    assert list(got.lines) == [2, 3, 4, 5] and got.source == str(path)
    assert np.array_equal(rt, [10.0, 10.5, 11.25, 12.0])
    assert np.allclose(rp[:3], pos, atol=1e-9) and np.array_equal(rp[3], [1, 2, 3])
    assert np.allclose(quaternion_to_yaw(rq[:3]), yaw, atol=1e-11)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("0 1 2 3 0 0 0\n", r"b\.tum:1: expected 'timestamp tx ty tz qx qy qz qw' \(8 numbers\)"),
        ("0 1 2 3 0 0 0 1\n0 1 2 3 0 0 0 1\n", r"b\.tum:2: timestamp 0 repeats"),
        ("0 1 2 3 0 0 0 1\nnan 1 2 3 0 0 0 1\n", r"b\.tum:2: timestamp is missing"),
        ("0 1 2 3 0 0 0 1\n1 1 2 3 0 0 0 2\n", r"b\.tum:2: quaternions must be unit"),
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
    with pytest.raises(DataError, match=r"e\.tum: no trajectory lines"):
        read_tum(tmp_path / "e.tum")


def test_planar_text_formats_and_writer(tmp_path):
    t = np.array([0.0, 0.5])
    pos = np.array([[0.0, 0.0, 0.0], [0.25, -0.125, 0.0]])
    # planar: 9 decimals and 0 0 sin cos (12 decimals); 3-D: 12 significant digits
    assert tum_text(t, pos, yaw_rad=np.zeros(2)).splitlines()[1] == (
        "0.500000000 0.250000000 -0.125000000 0.000000000 0 0 0.000000000000 1.000000000000"
    )
    assert tum_text(t, pos, comment="a\nb").splitlines() == [
        "# a",
        "# b",
        "0.000000000 0 0 0 0 0 0 1",
        "0.500000000 0.25 -0.125 0 0 0 0 1",
    ]
    with pytest.raises(ValueError, match="not both"):
        tum_text(t, pos, yaw_to_quaternion(np.zeros(2)), yaw_rad=np.zeros(2))
    path = tmp_path / "p.tum"
    assert write_tum(path, t, pos, yaw_rad=np.array([0.0, 0.3]), comment="c") == 2
    assert path.read_text() == tum_text(t, pos, yaw_rad=np.array([0.0, 0.3]), comment="c")
    assert np.allclose(read_tum(path).yaw_rad, [0.0, 0.3])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.tum"]
