"""Ground truth: readers, gap filling, rigid body, forward axis, frame averaging, CLI."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from mmphase.cli import main
from mmphase.errors import DataError
from mmphase.io.tum import read_tum
from mmphase.radar.config import RadarConfig, example_config
from mmphase.truth.motion_capture import (
    FrameTruth,
    fill_gaps,
    forward_velocity,
    per_frame_truth,
    principal_axis,
    read_trajectory,
    read_truth_csv,
    read_vicon_csv,
    read_xyz_csv,
    rigid_body_position,
)

AXIS = np.array([np.cos(np.pi / 6), np.sin(np.pi / 6), 0.0])
MARKER_OFFSETS = np.array([[0.0, 0.0, 0.0], [0.12, 0.0, 0.0], [0.0, 0.08, 0.05]])
START = np.array([1.0, 2.0, 0.5])


def cfg(**kw) -> RadarConfig:
    return example_config(**kw)


def ramp_profile(t: np.ndarray) -> np.ndarray:
    """Distance travelled (m) for speed v = 0.1 t (m/s) from t = 0: 0.05 t^2."""
    return 0.05 * t**2


def trajectory_positions(t: np.ndarray, distance=ramp_profile) -> np.ndarray:
    """(sample, marker, 3) positions in m: markers translate along AXIS."""
    s = distance(t)
    return START + s[:, None, None] * AXIS + MARKER_OFFSETS[None]


def write_vicon(
    path: Path,
    pos_m: np.ndarray,
    rate: float = 100.0,
    *,
    first_frame: int = 1,
    leading_empty: bool = False,
    units: str | None = "mm",
    names=None,
    extra_sections: bool = False,
) -> Path:
    """A Vicon Nexus Trajectories CSV (NaN positions as empty cells)."""
    n, m, _ = pos_m.shape
    names = names or [f"mmphase:M{k + 1}" for k in range(m)]
    lead = [""] if leading_empty else []
    scale = {"mm": 1e3, "m": 1.0, None: 1e3}[units]
    digits = 9 if units == "m" else 6
    rows = []
    if extra_sections:
        rows += [["Devices"], ["1000"], ["", "", "Force"], ["Frame", "Sub Frame", "Fx"]]
        rows += [["", "", "N"], ["1", "0", "0.0"], []]
    rows += [[*lead, "Trajectories"], [*lead, f"{rate:g}"]]
    name_row = ["", ""]
    for k in range(m):
        name_row += [names[k], "", ""]
    rows.append(lead + name_row)
    rows.append(lead + ["Frame", "Sub Frame"] + ["X", "Y", "Z"] * m)
    if units is not None:
        rows.append(lead + ["", ""] + [units] * (3 * m))
    for i in range(n):
        cells = [
            "" if not np.isfinite(v) else f"{v * scale:.{digits}f}" for v in pos_m[i].reshape(-1)
        ]
        rows.append([*lead, str(first_frame + i), "0", *cells])
    if extra_sections:
        rows += [[], ["Model Outputs"], ["100"]]
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    return path


def write_xyz(path: Path, t: np.ndarray, p: np.ndarray, t0: float = 0.0) -> Path:
    with open(path, "w") as fh:
        fh.write("time_s,x,y,z\n")
        for ti, (x, y, z) in zip(t, p, strict=True):
            fh.write(f"{ti + t0:.6f},{x:.9f},{y:.9f},{z:.9f}\n")
    return path


def write_tum(path: Path, t: np.ndarray, p: np.ndarray, t0: float = 1.7e9) -> Path:
    with open(path, "w") as fh:
        fh.write("# timestamp tx ty tz qx qy qz qw\n")
        for ti, (x, y, z) in zip(t, p, strict=True):
            fh.write(f"{ti + t0:.6f} {x:.9f} {y:.9f} {z:.9f} 0 0 0 1\n")
    return path


# ====================================================================== readers
def test_vicon_reader_layout(tmp_path):
    t = np.arange(0, 3, 0.01)
    pos = trajectory_positions(t)
    path = write_vicon(tmp_path / "v.csv", pos, first_frame=17)
    traj = read_vicon_csv(path)
    assert traj.format == "vicon"
    assert traj.rate_hz == 100
    assert traj.markers == ("mmphase:M1", "mmphase:M2", "mmphase:M3")
    assert traj.positions_m.shape == (t.size, 3, 3)
    np.testing.assert_allclose(traj.time_s, t, atol=1e-12)  # time from the first frame
    np.testing.assert_allclose(traj.positions_m, pos, atol=1e-9)  # mm -> m
    assert traj.warnings == ()


def test_vicon_reader_tolerates_leading_column_and_other_sections(tmp_path):
    t = np.arange(0, 2, 0.01)
    pos = trajectory_positions(t)
    path = write_vicon(tmp_path / "v.csv", pos, leading_empty=True, extra_sections=True)
    assert read_trajectory(path).format == "vicon"
    traj = read_vicon_csv(path)
    np.testing.assert_allclose(traj.positions_m, pos, atol=1e-9)
    assert traj.time_s.size == t.size  # stopped at the blank line before "Model Outputs"


def test_vicon_units_in_metres(tmp_path):
    t = np.arange(0, 1, 0.01)
    pos = trajectory_positions(t)
    traj = read_vicon_csv(write_vicon(tmp_path / "v.csv", pos, units="m"))
    np.testing.assert_allclose(traj.positions_m, pos, atol=1e-9)


def test_readers_agree_on_the_same_trajectory(tmp_path):
    """Vicon (3 markers, mm), plain CSV (centroid, m) and TUM (absolute stamps) agree."""
    rate = 100.0
    t = np.arange(0, 6, 1 / rate)

    def distance(tt):
        return 0.3 * tt - 0.3 / 0.8 * np.sin(0.8 * tt)  # v = 0.3 (1 - cos 0.8 t)

    pos = trajectory_positions(t, distance)
    centroid = pos.mean(axis=1)
    c = cfg()
    sigs = {
        "vicon": forward_velocity(read_trajectory(write_vicon(tmp_path / "v.csv", pos, rate))),
        "csv": forward_velocity(read_trajectory(write_xyz(tmp_path / "p.csv", t, centroid, 5.0))),
        "tum": forward_velocity(read_trajectory(write_tum(tmp_path / "p.tum", t, centroid))),
    }
    assert read_trajectory(tmp_path / "p.tum").format == "tum"
    assert read_trajectory(tmp_path / "p.csv").format == "csv"
    frames = per_frame_truth(sigs["vicon"], c, frames=50).velocity_mps
    expected = np.array(
        [
            np.mean(0.3 * (1 - np.cos(0.8 * np.linspace(k * 0.1, k * 0.1 + 0.0306, 2001))))
            for k in range(50)
        ]
    )
    # SG order 2 over 0.2 s on a smooth profile: bias ~ v''' w^2 / 40 < 0.1 mm/s here
    np.testing.assert_allclose(frames[1:49], expected[1:49], atol=2e-4)
    for name in ("csv", "tum"):
        other = per_frame_truth(sigs[name], c, frames=50).velocity_mps
        # vicon file rounds to 1 nm (6 decimals of mm), the others to 1 nm: same answer
        np.testing.assert_allclose(other, frames, atol=1e-6, equal_nan=True)
        np.testing.assert_allclose(sigs[name].axis, AXIS, atol=1e-9)


# ====================================================================== physics
def test_frame_means_of_a_ramp_are_exact(tmp_path):
    """v = 0.1 t: the window mean over [t_k + o, t_k + o + T] is 0.1 (t_k + o + T/2)."""
    t = np.arange(0, 10, 0.01)
    sig = forward_velocity(read_vicon_csv(write_vicon(tmp_path / "v.csv", trajectory_positions(t))))
    c = cfg()
    T = c.active_frame_time_s
    offset = 0.537
    truth = per_frame_truth(sig, c, time_offset_s=offset)
    k = truth.frame
    expected = 0.1 * (k * 0.1 + offset + T / 2)
    good = np.isfinite(truth.velocity_mps)
    # frames whose window ends after the last sample are not written at all
    assert truth.frame.size == int((t[-1] - offset - T) / 0.1) + 1
    assert good.sum() >= truth.frame.size - 1
    np.testing.assert_allclose(truth.velocity_mps[good], expected[good], atol=1e-9)
    np.testing.assert_allclose(truth.time_s, k * 0.1)


def test_forward_axis_sign_and_given_axis(tmp_path):
    t = np.arange(0, 4, 0.01)
    backwards = trajectory_positions(t, lambda tt: -0.05 * tt**2)
    sig = forward_velocity(read_vicon_csv(write_vicon(tmp_path / "b.csv", backwards)))
    np.testing.assert_allclose(sig.axis, -AXIS, atol=1e-9)  # net motion is forward
    assert np.nanmedian(sig.velocity_mps[50:-50]) > 0
    given = forward_velocity(read_vicon_csv(tmp_path / "b.csv"), forward_axis="0.866,0.5,0")
    assert np.nanmedian(given.velocity_mps[50:-50]) < 0  # the user's axis is kept as is
    # 30-degree axis given with a rough norm: normalised
    np.testing.assert_allclose(np.linalg.norm(given.axis), 1.0)


def test_principal_axis_out_and_back():
    """Go 1 m forward and come back: the first move decides the sign."""
    t = np.linspace(0, 2 * np.pi, 500)
    s = (1 - np.cos(t)) / 2
    pos = START + s[:, None] * AXIS
    np.testing.assert_allclose(principal_axis(pos), AXIS, atol=1e-9)


def test_short_gap_is_filled_and_long_gap_gives_no_truth(tmp_path):
    t = np.arange(0, 8, 0.01)
    pos = trajectory_positions(t)
    pos[200:208] = np.nan  # 0.08 s, all markers: filled
    pos[500:540] = np.nan  # 0.4 s: no truth there
    sig = forward_velocity(read_vicon_csv(write_vicon(tmp_path / "g.csv", pos)))
    v = sig.velocity_mps
    # filled gap of a ramp with linear interpolation: exact except the quadratic term
    # 0.05 t^2 over 0.09 s (< 1 mm/s deviation of the derivative there)
    assert np.all(np.isfinite(v[150:450]))
    np.testing.assert_allclose(v[150:190], 0.1 * t[150:190], atol=1e-6)
    assert np.all(np.isnan(v[500:540]))
    truth = per_frame_truth(sig, cfg(), frames=80)
    # missing samples 5.00-5.39 s: windows overlapping (4.99, 5.40) get no truth
    frame_of = (truth.time_s < 5.4) & (truth.time_s + cfg().active_frame_time_s > 4.99)
    assert np.all(np.isnan(truth.velocity_mps[frame_of]))
    assert np.isfinite(truth.velocity_mps[~frame_of][5:-5]).all()


def test_fill_gaps_leaves_edges_and_long_gaps():
    t = np.arange(10) * 0.1
    v = np.arange(10, dtype=float)[:, None]
    v[0] = v[3] = v[6:8] = np.nan
    out = fill_gaps(t, v, max_gap_s=0.1)
    assert np.isnan(out[0, 0])  # leading gap never filled
    assert out[3, 0] == pytest.approx(3.0)  # one missing sample = 0.1 s
    assert np.isnan(out[6:8, 0]).all()  # 0.2 s


def test_missing_marker_does_not_move_the_body():
    t = np.arange(100) * 0.01
    pos = trajectory_positions(t)
    pos[40:60, 1] = np.nan  # one marker hidden
    body, warnings = rigid_body_position(pos)
    expected = START + ramp_profile(t)[:, None] * AXIS + MARKER_OFFSETS.mean(axis=0)
    np.testing.assert_allclose(body, expected, atol=1e-12)
    assert warnings == []


# ====================================================================== bad files
def test_vicon_bad_cell_names_file_and_line(tmp_path):
    path = write_vicon(tmp_path / "bad.csv", trajectory_positions(np.arange(0, 1, 0.01)))
    lines = path.read_text().splitlines()
    lines[10] = lines[10].replace(",0,", ",0,abc", 1)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=r"bad\.csv:11, column 3: 'abc[0-9.]*' is not a number"):
        read_vicon_csv(path)


def test_vicon_unsorted_frames_is_an_error(tmp_path):
    path = write_vicon(tmp_path / "u.csv", trajectory_positions(np.arange(0, 1, 0.01)))
    lines = path.read_text().splitlines()
    lines[20], lines[21] = lines[21], lines[20]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=r"u\.csv:22: frame number 16 goes backwards"):
        read_vicon_csv(path)


def test_vicon_missing_units_row_is_repaired_with_a_warning(tmp_path):
    t = np.arange(0, 1, 0.01)
    pos = trajectory_positions(t)
    traj = read_vicon_csv(write_vicon(tmp_path / "n.csv", pos, units=None))
    np.testing.assert_allclose(traj.positions_m, pos, atol=1e-9)
    assert any("millimetres assumed" in w and "n.csv:5" in w for w in traj.warnings)


def test_vicon_nan_cell_is_a_gap(tmp_path):
    t = np.arange(0, 2, 0.01)
    path = write_vicon(tmp_path / "nan.csv", trajectory_positions(t))
    lines = path.read_text().splitlines()
    cells = lines[50].split(",")
    cells[2:5] = ["NaN", "NaN", "NaN"]
    lines[50] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    traj = read_vicon_csv(path)
    assert np.isnan(traj.positions_m[45, 0]).all()
    sig = forward_velocity(traj)
    np.testing.assert_allclose(sig.velocity_mps[30:60], 0.1 * t[30:60], atol=1e-6)


def test_vicon_unsupported_units(tmp_path):
    path = write_vicon(tmp_path / "in.csv", trajectory_positions(np.arange(0, 1, 0.01)))
    path.write_text(path.read_text().replace(",mm", ",in"))
    with pytest.raises(DataError, match=r"in\.csv:5: unsupported position units"):
        read_vicon_csv(path)


@pytest.mark.parametrize(
    ("reader", "name", "text", "message"),
    [
        (
            read_xyz_csv,
            "t.csv",
            "time_s,x,y,z\n0.0,0,0,0\n0.02,1,0,0\n0.01,2,0,0\n",
            r"t\.csv:4: time 0.01 goes backwards",
        ),
        (
            read_xyz_csv,
            "t.csv",
            "time_s,x,y,z\n0.0,0,0,0\nnan,1,0,0\n",
            r"t\.csv:3: time is missing",
        ),
        (
            read_xyz_csv,
            "t.csv",
            "t,a,b,c\n0.0,0,0,0\n",
            r"t\.csv:1: expected a header 'time_s,x,y,z'",
        ),
        (
            read_tum,
            "x.tum",
            "# comment\n1.0 0 0 0 0 0 0 1\n1.1 0 0\n",
            r"x\.tum:3: expected 'timestamp tx ty tz",
        ),
        (
            read_tum,
            "x.tum",
            "1.0 0 0 0 0 0 0 1\n1.0 0 0 1 0 0 0 1\n",
            r"x\.tum:2: timestamp 1 repeats",
        ),
    ],
)
def test_malformed_trajectory_names_file_and_line(tmp_path, reader, name, text, message):
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(DataError, match=message):
        reader(p)


def test_not_a_trajectory(tmp_path):
    p = tmp_path / "gt.csv"
    p.write_text("frame,time_s,velocity_mps\n0,0.0,0.1\n1,0.1,\n")
    with pytest.raises(DataError, match="not a trajectory"):
        read_trajectory(p)
    truth = read_truth_csv(p)
    assert isinstance(truth, FrameTruth)
    assert truth.velocity_mps[0] == 0.1 and np.isnan(truth.velocity_mps[1])
    with pytest.raises(DataError, match="file not found"):
        read_trajectory(tmp_path / "missing.csv")


# ====================================================================== CLI
def test_cli_truth(tmp_path, capsys):
    from mmphase.radar.config_writers import to_sdk_cfg

    c = cfg()
    cfg_path = tmp_path / "radar.cfg"
    cfg_path.write_text(to_sdk_cfg(c))
    t = np.arange(0, 5, 0.01)
    vicon = write_vicon(tmp_path / "v.csv", trajectory_positions(t))
    out = tmp_path / "truth.csv"
    rc = main(
        ["truth", str(vicon), "--config", str(cfg_path), "--out", str(out), "--time-offset", "1"]
    )
    assert rc == 0
    truth = read_truth_csv(out)
    k = truth.frame
    good = np.isfinite(truth.velocity_mps)
    np.testing.assert_allclose(
        truth.velocity_mps[good], 0.1 * (k[good] * 0.1 + 1 + c.active_frame_time_s / 2), atol=1e-5
    )
    err = capsys.readouterr().err
    assert "time_offset_s = 1.000000 (given)" in err
    rc = main(
        ["truth", str(vicon), "--config", str(cfg_path), "--out", str(out), "--align", "auto"]
    )
    assert rc == 2
    assert "--align auto needs --estimate" in capsys.readouterr().err


def test_vicon_extra_header_line_and_missing_header(tmp_path):
    t = np.arange(0, 1, 0.01)
    pos = trajectory_positions(t)
    path = write_vicon(tmp_path / "x.csv", pos)
    lines = path.read_text().splitlines()
    extra = [*lines[:2], "Exported by Nexus 2.12,,", *lines[2:]]
    path.write_text("\n".join(extra) + "\n")
    np.testing.assert_allclose(read_vicon_csv(path).positions_m, pos, atol=1e-9)
    path.write_text("\n".join(lines[:2] + lines[4:]) + "\n")  # names and columns gone
    with pytest.raises(DataError, match=r"x\.csv:4: expected the marker names, then the column"):
        read_vicon_csv(path)


def test_select_markers(tmp_path):
    from mmphase.truth.motion_capture import select_markers

    t = np.arange(0, 1, 0.01)
    traj = read_vicon_csv(write_vicon(tmp_path / "m.csv", trajectory_positions(t)))
    assert select_markers(traj, "M2").markers == ("mmphase:M2",)
    assert select_markers(traj, "mmphase:").markers == traj.markers
    assert select_markers(traj, ["mmphase:M3", "M1"]).markers == ("mmphase:M3", "mmphase:M1")
    with pytest.raises(DataError, match=r"no marker 'wand' \(markers: mmphase:M1, mmphase:M2"):
        select_markers(traj, "wand")


def test_fill_gaps_is_exact_for_cubic_motion():
    """Bridging cubic through 4 samples a side: exact for constant-jerk motion; a gap with
    a single sample on one side is bridged linearly between its two neighbours."""
    t = np.arange(40) * 0.01
    x = (1 + 0.3 * t - 0.2 * t**2 + 0.5 * t**3)[:, None] * np.ones((1, 3))
    gapped = x.copy()
    gapped[20:27] = np.nan  # 0.07 s
    np.testing.assert_allclose(fill_gaps(t, gapped), x, atol=1e-12)
    lonely = x.copy()
    lonely[[1, 3, 4]] = np.nan  # sample 2 alone between two gaps
    out = fill_gaps(t, lonely)
    np.testing.assert_allclose(out[3], x[2] + (x[5] - x[2]) / 3, atol=1e-12)


def test_tangent_axis_follows_a_turn(tmp_path):
    """A 60-degree arc at 0.3 m/s: projecting on one axis loses up to 1 - cos(30 deg) =
    13 % at the ends; the tangent speed stays exact (to the smoothing of a cubic)."""
    t = np.arange(0, 6, 0.01)
    radius, speed = 1.8, 0.3
    ang = speed * t / radius  # 1 rad over 6 s
    p = np.stack([radius * np.sin(ang), radius * (1 - np.cos(ang)), 0 * t], axis=1)
    traj = read_vicon_csv(write_vicon(tmp_path / "arc.csv", p[:, None, :]))
    fixed = forward_velocity(traj)
    tangent = forward_velocity(traj, forward_axis="tangent")
    inner = slice(20, -20)
    np.testing.assert_allclose(tangent.velocity_mps[inner], speed, atol=1e-5)
    assert np.nanmin(fixed.velocity_mps[inner]) < 0.95 * speed


def test_skipped_frames_and_time_holes_are_gaps(tmp_path):
    """Vicon rows missing altogether, and a CSV with a 0.5 s hole in its time column,
    are gaps: short ones are bridged, long ones give no truth."""
    t = np.arange(0, 6, 0.01)
    pos = trajectory_positions(t)
    path = write_vicon(tmp_path / "skip.csv", pos)
    lines = path.read_text().splitlines()
    del lines[5 + 300 : 5 + 304]  # 4 frames (0.04 s): bridged
    path.write_text("\n".join(lines) + "\n")
    traj = read_vicon_csv(path)
    assert traj.time_s.size == t.size and np.isnan(traj.positions_m[300:304]).all()
    assert any("4 frame number(s) missing" in w for w in traj.warnings)
    np.testing.assert_allclose(
        forward_velocity(traj).velocity_mps[250:350], 0.1 * t[250:350], atol=1e-6
    )
    keep = (t < 2.0) | (t >= 2.5)  # 0.5 s without rows, irregular sampling elsewhere
    tc = t[keep] + np.where(np.arange(keep.sum()) % 2, 0.002, 0.0)
    csv_path = write_xyz(tmp_path / "hole.csv", tc, pos[keep].mean(axis=1))
    sig = forward_velocity(read_xyz_csv(csv_path))
    hole = (sig.time_s > 2.0) & (sig.time_s < 2.49)
    assert np.isnan(sig.velocity_mps[hole]).all()
    assert np.isfinite(sig.velocity_mps[(sig.time_s > 0.5) & (sig.time_s < 1.5)]).all()


def test_truth_writers_interrupted_leave_no_temporary_file(tmp_path):
    from mmphase.truth.motion_capture import write_truth_csv
    from mmphase.truth.poses import VectorTruth, write_vector_truth_csv

    bad = FrameTruth(np.array(["x"], dtype=object), np.zeros(1), np.zeros(1))
    with pytest.raises(ValueError):
        write_truth_csv(bad, tmp_path / "truth.csv")
    vt = VectorTruth(np.array(["x"], dtype=object), np.zeros(1), np.zeros((1, 3)), np.zeros(1))
    with pytest.raises(ValueError):
        write_vector_truth_csv(vt, tmp_path / "truth_planar.csv")
    assert list(tmp_path.iterdir()) == []
    good = FrameTruth(np.arange(2), np.array([0.0, 0.1]), np.array([0.2, np.nan]))
    write_truth_csv(good, tmp_path / "truth.csv")
    assert (
        tmp_path / "truth.csv"
    ).read_text() == "frame,time_s,velocity_mps\n0,0.000000,0.200000\n1,0.100000,\n"
    assert [p.name for p in tmp_path.iterdir()] == ["truth.csv"]
