"""Estimate tables of mmphase.io.tables: writers and readers round-trip."""

from __future__ import annotations

import importlib.util
import json
import math

import numpy as np
import pytest

from mmphase.errors import DataError
from mmphase.io.tables import (
    estimates_to_array,
    read_estimates,
    write_estimates,
    write_reflectors,
)
from mmphase.velocity import FrameEstimate, ReflectorEstimate
from mmphase.velocity.columns import ESTIMATE_COLUMNS

ROWS = [
    FrameEstimate(
        0,
        0.0,
        0.123456789,
        0.0004,
        4,
        "ok",
        [ReflectorEstimate(2.0, 20.5, 12.0, 0.0, 0.98, -0.12, 1e-4, 0.1234, 30.0, 3, True, True)],
    ),
    FrameEstimate(1, 0.1, math.nan, math.nan, 0, "no-reflectors"),
    FrameEstimate(2, 0.2, -0.05, 0.001, 2, "ok"),
]


def test_csv_columns_empty_velocity_and_round_trip(tmp_path):
    path = tmp_path / "est.csv"
    assert write_estimates(ROWS, path) == 3
    lines = path.read_text().splitlines()
    assert lines[0] == ",".join(ESTIMATE_COLUMNS)
    assert lines[2] == "1,0.1,,,0,no-reflectors"
    t = read_estimates(path)
    assert t["frame"].tolist() == [0, 1, 2]
    assert t["velocity_mps"][0] == pytest.approx(0.123456789, abs=1e-12)
    assert math.isnan(t["velocity_mps"][1])
    assert t["status"].tolist() == ["ok", "no-reflectors", "ok"]
    assert not (tmp_path / "est.csv.tmp").exists()


def test_jsonl_null_velocity_and_round_trip(tmp_path):
    path = tmp_path / "est.jsonl"
    write_estimates(ROWS, path)
    first, second = (json.loads(x) for x in path.read_text().splitlines()[:2])
    assert list(first) == list(ESTIMATE_COLUMNS)
    assert second["velocity_mps"] is None
    t = read_estimates(path)
    np.testing.assert_array_equal(t["n_reflectors"], [4, 0, 2])
    assert t["velocity_mps"][2] == -0.05


@pytest.mark.skipif(importlib.util.find_spec("pyarrow") is None, reason="pyarrow not installed")
def test_parquet_round_trip(tmp_path):
    path = tmp_path / "est.parquet"
    write_estimates(ROWS, path)
    t = read_estimates(path)
    assert math.isnan(t["velocity_mps"][1]) and t["velocity_mps"][0] == 0.123456789


def test_parquet_without_pyarrow_is_a_clear_error(tmp_path, monkeypatch):
    import builtins

    real = builtins.__import__

    def fake(name, *a, **k):
        if name.startswith("pyarrow"):
            raise ImportError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", fake)
    with pytest.raises(DataError, match="pyarrow"):
        write_estimates(ROWS, tmp_path / "x.parquet")


def test_reader_accepts_minimal_and_extra_columns(tmp_path):
    p = tmp_path / "live.csv"
    p.write_text("frame,time_s,velocity_mps,complete,latency_ms\n0,0,0.2,1,3.5\n1,0.1,,0,4\n")
    t = read_estimates(p)
    assert t["status"].tolist() == ["ok", "no-estimate"]
    assert t["latency_ms"].tolist() == [3.5, 4.0]
    assert t["complete"].tolist() == [1, 0]


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("frame,time_s\n0,0\n", "velocity_mps"),
        ("frame,time_s,velocity_mps\n0,0,abc\n", r"live\.csv:2: velocity_mps"),
        ("frame,time_s,velocity_mps\n0,0\n", r":2: 2 cells"),
        ("", "empty file"),
    ],
)
def test_reader_errors_name_file_and_line(tmp_path, text, match):
    p = tmp_path / "live.csv"
    p.write_text(text)
    with pytest.raises(DataError, match=match):
        read_estimates(p)


def test_missing_file(tmp_path):
    with pytest.raises(DataError, match="not found"):
        read_estimates(tmp_path / "nope.csv")


def test_structured_array_and_reflector_table(tmp_path):
    arr = estimates_to_array(ROWS)
    assert arr.dtype.names == ESTIMATE_COLUMNS
    assert arr["status"][1] == "no-reflectors"
    path = tmp_path / "refl.csv"
    assert write_reflectors(ROWS, path) == 1
    header, row = path.read_text().splitlines()
    assert header.startswith("frame,time_s,track_id,range_m,angle_deg")
    assert header.endswith(",consistent,used,coherence")
    assert row.split(",")[2] == "3" and row.endswith(",1,1,")  # coherence NaN: empty


def test_failed_write_leaves_no_file(tmp_path):
    def rows():
        yield ROWS[0]
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        write_estimates(rows(), tmp_path / "est.csv")
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("name", "text", "match"),
    [
        ("e.csv", "frame,time_s,velocity_mps\n0,0,0.1\n,0.1,0.2\n", r"e\.csv:3: frame is empty"),
        ("e.csv", "frame,time_s,velocity_mps\n0,0,0.1\nnan,0.1,0.2\n", r"e\.csv:3: frame is empty"),
        (
            "e.jsonl",
            '{"frame": 0, "time_s": 0, "velocity_mps": 0.1}\n{"time_s": 0.1, "velocity_mps": 1}\n',
            r"e\.jsonl:2: frame is empty",
        ),
        (
            "e.csv",
            "frame,time_s,velocity_mps\n0,0,0.1\n1,0.1,0.2\n1,0.2,0.2\n",
            r"e\.csv:4: frame 1 does not increase \(previous 1\)",
        ),
        (
            "e.csv",
            "frame,time_s,velocity_mps\n0,0,0.1\n2,0.1,0.2\n1,0.2,0.2\n",
            r"e\.csv:4: frame 1 does not increase \(previous 2\)",
        ),
        (
            "e.jsonl",
            '{"frame": 3, "time_s": 0, "velocity_mps": 0.1}\n{"frame": 3, "time_s": 0.1}\n',
            r"e\.jsonl:2: frame 3 does not increase",
        ),
    ],
)
def test_empty_and_non_increasing_frames_are_refused(tmp_path, name, text, match):
    """An empty frame cell is an error (it was read as frame 0); frames must increase."""
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(DataError, match=match):
        read_estimates(p)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("frame,time_s,velocity_mps\n0,0,0.1\n,0.1,0.2\n", r"e\.csv:3: frame is empty"),
        ("frame,time_s,velocity_mps\n1,0,0.1\n0,0.1,0.2\n", r"e\.csv:3: frame 0 does not"),
        ("time,speed\n0,1\n", r"e\.csv:1: expected columns frame,time_s,velocity_mps"),
    ],
)
def test_evaluate_reads_estimates_through_the_same_parser(tmp_path, text, match):
    from mmphase.evaluate.metrics import read_estimates_csv

    p = tmp_path / "e.csv"
    p.write_text(text)
    for reader in (read_estimates, read_estimates_csv):
        with pytest.raises(DataError, match=match):
            reader(p)
    p.write_text("# a comment\nframe,time_s,velocity_mps,status\n0,0,0.1,ok\n# c\n2,0.1,,\n")
    s, t = read_estimates_csv(p, "m"), read_estimates(p)
    assert s.frame.tolist() == t["frame"].tolist() == [0, 2]
    assert np.array_equal(s.velocity_mps, t["velocity_mps"], equal_nan=True)


def test_an_interrupted_writer_leaves_no_temporary_file(tmp_path):
    """An exception while a library writer runs (no CLI clean-up) leaves neither the table
    nor its ``*.tmp``; an error inside ``close`` neither."""
    from mmphase.io.tables import TableWriter

    out = tmp_path / "est.csv"
    with pytest.raises(RuntimeError, match="stop"), TableWriter(out) as w:
        w.write(ROWS[0])
        assert (tmp_path / "est.csv.tmp").is_file()
        raise RuntimeError("stop")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(TypeError):
        write_estimates([ROWS[0], object()], out)
    assert list(tmp_path.iterdir()) == []
    w = TableWriter(out)
    w.write(ROWS[0])
    w.abort()
    w.close()  # after abort: nothing to finish
    assert list(tmp_path.iterdir()) == []
    assert write_estimates(ROWS, out) == len(ROWS)
    assert [p.name for p in tmp_path.iterdir()] == ["est.csv"]
