"""The ``--out`` suffix decides the format, or the command refuses it before any work.

Every accepted suffix is written and parsed back in the format it names (the same values
as the CSV); every refused one exits 2 with one line naming the option and the accepted
suffixes, and leaves the workspace as it was (no file, no ``.tmp``).
"""

from __future__ import annotations

import csv
import hashlib
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from mmphase.cli import main
from mmphase.errors import DataError
from mmphase.io.tables import OUTPUT_SUFFIXES, output_format, read_estimates, suffixes_of
from mmphase.io.tum import read_tum

HAS_PYARROW = importlib.util.find_spec("pyarrow") is not None


@pytest.fixture(scope="module")
def ws(tmp_path_factory):
    """A small simulated recording and its estimate."""
    from mmphase.sim import SpeedProfile, make_scenario, reflectors_at, simulate

    root = tmp_path_factory.mktemp("out_suffix")
    rec = root / "rec"
    scene = reflectors_at([1.5, 2.4, 3.3], azimuths_deg=[-20, 10, 25])
    sc = make_scenario(
        "3tx-64loops", scene, speed=SpeedProfile.ramp(0.05, 0.3, 1.0), frames=4, name="sfx"
    )
    simulate(sc, rec, seed=1)
    assert main(["estimate", str(rec), "-q", "--out", str(root / "est.csv")]) == 0
    return root


def _snapshot(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else ""
        for p in sorted(root.rglob("*"))
    }


def _rows(path: Path) -> list[dict]:
    """A table's rows as dicts of floats (or None), whatever its format."""
    fmt = output_format(path)
    if fmt == "csv":
        with open(path, newline="") as fh:
            return [{k: float(v) if v else None for k, v in r.items()} for r in csv.DictReader(fh)]
    if fmt == "jsonl":
        return [json.loads(line) for line in path.read_text().splitlines()]
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


def _table_suffixes() -> list[str]:
    out = [".csv", ".jsonl", ".ndjson"]
    return out + ([".parquet", ".pq"] if HAS_PYARROW else [])


# ---------------------------------------------------------------- accepted suffixes
@pytest.mark.parametrize("suffix", _table_suffixes())
def test_estimate_writes_the_format_of_its_suffix(ws, tmp_path, suffix):
    out = tmp_path / f"e{suffix}"
    assert main(["estimate", str(ws / "rec"), "-q", "--out", str(out)]) == 0
    if suffix in (".jsonl", ".ndjson"):  # one JSON object per line, not CSV text
        assert json.loads(out.read_text().splitlines()[0])["frame"] == 0
    got = read_estimates(out, output_format(out))
    want = read_estimates(ws / "est.csv")
    np.testing.assert_allclose(got["velocity_mps"], want["velocity_mps"], rtol=1e-9)


@pytest.mark.parametrize("suffix", _table_suffixes())
def test_imu_writes_the_format_of_its_suffix(ws, tmp_path, suffix):
    rec = ws / "rec"
    base = ["imu", str(rec / "imu.csv"), "--config", str(rec / "radar.cfg"), "--out"]
    assert main([*base, str(tmp_path / "ref.csv")]) == 0
    out = tmp_path / f"i{suffix}"
    assert main([*base, str(out)]) == 0
    got, want = _rows(out), _rows(tmp_path / "ref.csv")
    assert [r["frame"] for r in got] == [r["frame"] for r in want]
    np.testing.assert_allclose(
        [r["velocity_mps"] for r in got], [r["velocity_mps"] for r in want], atol=1e-6
    )


@pytest.mark.parametrize("suffix", [".tum", ".txt", *_table_suffixes()])
def test_odometry_writes_the_format_of_its_suffix(ws, tmp_path, suffix):
    assert main(["odometry", str(ws / "est.csv"), "--out", str(tmp_path / "ref.tum")]) == 0
    ref = read_tum(tmp_path / "ref.tum").position_m
    out = tmp_path / f"t{suffix}"
    assert main(["odometry", str(ws / "est.csv"), "--out", str(out)]) == 0
    if suffix in (".tum", ".txt"):
        pos = read_tum(out).position_m
    else:
        pos = np.array([[r["x_m"], r["y_m"], r["z_m"]] for r in _rows(out)])
    np.testing.assert_allclose(pos, ref, atol=1e-8)
    assert ref[-1, 0] > 0.01  # the platform moved forward: a real trajectory


def test_truth_writes_csv(ws, tmp_path):
    rec = ws / "rec"
    out = tmp_path / "t.csv"
    assert main(["truth", str(rec / "vicon.csv"), "--config", str(rec / "radar.cfg"),
                 "--out", str(out)]) == 0  # fmt: skip
    assert out.read_text().startswith("frame,time_s,velocity_mps\n")


# ---------------------------------------------------------------- refused suffixes
REFUSED = [
    ("estimate {rec} -q --out {ws}/e.json", "--out", "use .jsonl"),
    ("estimate {rec} -q --out {ws}/e.txt", "--out", ".csv, .jsonl"),
    ("estimate {rec} -q --out {ws}/e", "--out", "'(none)'"),
    ("estimate {rec} -q --out {ws}/e.parquet --format csv", "--out", "contradicts the suffix"),
    ("odometry {ws}/est.csv --out {ws}/t.csv --format tum", "--out", "contradicts the suffix"),
    ("estimate {rec} -q --out {ws}/e.csv --reflectors {ws}/r.json", "--reflectors", "use .jsonl"),
    ("estimate {rec} -q --out {ws}/e.csv --reflectors {ws}/r.mcap", "--reflectors", ".parquet"),
    ("truth {rec}/vicon.csv --config {rec}/radar.cfg --out {ws}/t.parquet", "--out", "use .csv"),
    ("truth {rec}/vicon.csv --config {rec}/radar.cfg --out {ws}/t.jsonl", "--out", "use .csv"),
    ("imu {rec}/imu.csv --out {ws}/i.json", "--out", "use .jsonl"),
    ("imu {rec}/imu.csv --out {ws}/i.tum", "--out", ".csv, .jsonl"),
    ("odometry {ws}/est.csv --out {ws}/t.json", "--out", "use .jsonl"),
    ("odometry {ws}/est.csv --out {ws}/t.xyz", "--out", ".tum, .txt"),
    ("odometry {ws}/est.csv --out {ws}/t.tum --table {ws}/t.tum2", "--table", ".csv"),
    ("odometry {ws}/est.csv --out {ws}/t.tum --table {ws}/t.txt", "--table", ".csv"),
    ("calibrate {rec} --straight -q --out {ws}/c.csv", "--out", "use .json"),
    ("simulate {ws}/new --frames 2 --quiet --write-scenario {ws}/s.json", "--write-scenario",
     "use .toml"),
    ("stream --config {rec}/radar.cfg --host 127.0.0.1 --data-port 0 --no-json --idle-exit 0.1 "
     "--out {ws}/s.jsonl", "--out", "use .csv"),
]  # fmt: skip


@pytest.mark.parametrize(("template", "option", "words"), REFUSED, ids=[r[0] for r in REFUSED])
def test_a_suffix_that_names_no_format_is_refused(ws, capsys, template, option, words):
    argv = template.format(ws=ws, rec=ws / "rec").split()
    before = _snapshot(ws)
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"mmphase {argv[0]}: error: {option} "), lines
    assert words in lines[0], lines
    assert _snapshot(ws) == before  # nothing written, nothing left behind


def test_the_one_table_lists_every_suffix_a_message_offers():
    assert suffixes_of(("csv", "jsonl")) == ".csv, .jsonl, .ndjson"
    assert OUTPUT_SUFFIXES[".json"] == "json"  # one document: never a table
    with pytest.raises(DataError, match=r"use \.jsonl"):
        output_format("x.JSON")
    assert output_format("x.CSV") == "csv" and output_format("x.db3") == "rosbag2"
    assert output_format("x.anything", "parquet") == "parquet"  # a name without a format
    assert output_format("traj.txt", "csv") == "csv"  # .txt is TUM unless told otherwise
