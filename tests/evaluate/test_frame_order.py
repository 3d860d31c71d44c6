"""``evaluate`` refuses repeated or backwards frames: in an estimate table (its frame
numbers or its times) and in the truth (a per-frame truth CSV, a Vicon export, a TUM or
time_s,x,y,z trajectory), in one line naming the file and the line; nothing is written."""

from __future__ import annotations

import hashlib
import importlib.util
import json
from pathlib import Path

import pytest

from mmphase.cli import main

HAS_PYARROW = importlib.util.find_spec("pyarrow") is not None


@pytest.fixture(scope="module")
def ws(tmp_path_factory):
    root = tmp_path_factory.mktemp("frame_order")
    assert main(["simulate", str(root / "rec"), "--frames", "12", "--seed", "3", "--quiet"]) == 0
    assert main(["estimate", str(root / "rec"), "-q", "--out", str(root / "est.csv")]) == 0
    rec = root / "rec"
    truth = ["truth", str(rec / "vicon.csv"), "--config", str(rec / "radar.cfg"), "--estimate",
             str(root / "est.csv")]  # fmt: skip
    assert main([*truth, "--out", str(root / "truth.csv")]) == 0
    return root


def _edited(src: Path, dst: Path, line: int, column: int, value: str, sep: str = ",") -> Path:
    """``src`` with the cell ``column`` of (1-based) ``line`` replaced by ``value``."""
    lines = src.read_text().splitlines()
    cells = lines[line - 1].split(sep)
    cells[column] = value
    lines[line - 1] = sep.join(cells)
    dst.write_text("\n".join(lines) + "\n")
    return dst


def _snapshot(root: Path) -> dict[str, str]:
    return {str(p): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else ""
            for p in sorted(root.rglob("*"))}  # fmt: skip


def _refused(ws: Path, estimate: Path, truth: Path, capsys) -> str:
    argv = ["evaluate", "--estimate", str(estimate), "--truth", str(truth), "--config",
            str(ws / "rec" / "radar.cfg"), "--out", str(ws / "ev")]  # fmt: skip
    before = _snapshot(ws)
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("mmphase evaluate: error: ")
    assert _snapshot(ws) == before  # no ev/, no .tmp, the inputs unchanged
    return lines[0]


def test_the_sorted_files_are_evaluated(ws, capsys):
    out = ws / "ev_ok"
    argv = ["evaluate", "--estimate", str(ws / "est.csv"), "--truth", str(ws / "truth.csv"),
            "--config", str(ws / "rec" / "radar.cfg"), "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["n_frames"] == 12 and metrics["mae_mps"] < 0.005  # mm/s: the right frames


@pytest.mark.parametrize(
    ("line", "column", "value", "words"),
    [
        (5, 0, "2", "frame 2 does not increase (previous 2)"),
        (5, 0, "1", "frame 1 does not increase (previous 2)"),
        (5, 1, "0.2", "time_s 0.2 repeats (previous 0.2)"),
        (5, 1, "0.05", "time_s 0.05 goes back (previous 0.2)"),
    ],
)
def test_an_estimate_with_repeated_or_backwards_frames_is_refused(
    ws, tmp_path, capsys, line, column, value, words
):
    est = _edited(ws / "est.csv", ws / "bad_est.csv", line, column, value)
    try:
        message = _refused(ws, est, ws / "truth.csv", capsys)
    finally:
        est.unlink()
    assert message == f"mmphase evaluate: error: {est}:{line}: {words}" + (
        "; the times of the frames must increase" if "time_s" in words else ""
    )


@pytest.mark.parametrize("fmt", ["jsonl", "parquet"])
def test_the_times_of_jsonl_and_parquet_tables_are_checked_too(ws, capsys, fmt):
    if fmt == "parquet" and not HAS_PYARROW:
        pytest.skip("pyarrow not installed")
    from mmphase.io.tables import read_estimates, write_estimates

    table = read_estimates(ws / "est.csv")
    rows = [dict(zip(table.dtype.names, r.tolist(), strict=True)) for r in table]
    rows[6]["time_s"] = rows[5]["time_s"] - 0.01
    est = ws / f"bad_est.{fmt}"
    write_estimates(rows, est)
    try:
        message = _refused(ws, est, ws / "truth.csv", capsys)
    finally:
        est.unlink()
    where = f"{est}:7" if fmt == "jsonl" else f"{est}: row 7"
    assert message.startswith(f"mmphase evaluate: error: {where}: time_s ")
    assert "goes back (previous 0.5)" in message


@pytest.mark.parametrize(
    ("name", "line", "column", "value", "sep", "words"),
    [
        ("truth.csv", 5, 1, "0.200000", ",", ":5: time_s 0.2 repeats (previous 0.2)"),
        ("truth.csv", 5, 0, "2", ",", ":5: frame"),
        ("rec/vicon.csv", 9, 0, "5", ",", ":10: frame number 5 repeats (previous 5)"),
        ("rec/groundtruth.tum", 5, 0, "0.015", " ", ":5: timestamp 0.015 goes backwards"),
    ],
)
def test_a_truth_with_repeated_or_backwards_frames_is_refused(
    ws, capsys, name, line, column, value, sep, words
):
    src = ws / name
    truth = _edited(src, ws / f"bad_{src.name}", line, column, value, sep)
    try:
        message = _refused(ws, ws / "est.csv", truth, capsys)
    finally:
        truth.unlink()
    assert f"error: {truth}{words}" in message
