"""A recording holds only the frames that arrived; its holes are marked; estimate uses them.

``mmphase record`` writes a frame of ``adc_data.bin`` for every frame from the first with
data to the last one; a frame no packet reached between them is a zero-filled hole,
marked ``complete = 0`` in ``frames.csv`` (as is a frame with lost packets), and nothing
is written after the last frame with data (an interrupt, a stream that ended early) or
for a resync's jump. Interrupted, it finalizes what arrived and exits 130 (SIGINT) or
143 (SIGTERM). ``mmphase estimate`` of the directory gives the incomplete frames the
status ``incomplete`` and no velocity.
"""

from __future__ import annotations

import csv
import hashlib
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from child_process import ChildProcess, default_sigint
from mmphase.cli import main
from mmphase.live.assembler import AssembledFrame
from mmphase.live.recorder import Recorder, read_frame_holes
from mmphase.radar.capture import open_capture
from mmphase.radar.load import load_config

N_FRAMES = 8


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> Path:
    """A simulated recording: default scene, 16 loops (98 kB frames), 8 frames at 10 FPS."""
    from mmphase.sim import get_scenario, simulate
    from mmphase.sim.scenario import replace_config

    out = tmp_path_factory.mktemp("src")
    scenario = get_scenario("default")
    scenario = replace_config(scenario, scenario.config.replace(loops_per_frame=16))
    simulate(scenario, out, frames=N_FRAMES, seed=3)
    return out


@pytest.fixture(scope="module")
def source_frames(source) -> list[np.ndarray]:
    config = load_config(source / "radar.cfg")
    with open_capture(source / "adc_data.bin", config) as cap:
        return [np.array(cap.raw_frame(i), dtype="<i2").view(np.uint8) for i in range(len(cap))]


def _frame(index: int, data: np.ndarray, received: int | None = None) -> AssembledFrame:
    now = time.perf_counter()
    received = data.size if received is None else received
    return AssembledFrame(index, data, received, 1 if received else 0, now, now, "complete")


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _record(out: Path, source: Path, frames: list[AssembledFrame], status: str) -> dict:
    config = load_config(source / "radar.cfg")
    rec = Recorder(out, config, source / "radar.cfg")
    for f in frames:
        rec.put(f)
    return rec.close(status)


def test_only_frames_that_arrived_are_written_and_holes_are_marked(source, source_frames, tmp_path):
    """Frames 0, 2 (half of it), 3 and 5 arrived; 1 and 4 are holes between them; 6 and 7
    never came (the stream ended, or was interrupted): they are not written."""
    fb = source_frames[0].size
    half = source_frames[2].copy()
    half[fb // 2 :] = 0
    empty = np.zeros(fb, np.uint8)
    frames = [
        _frame(0, source_frames[0]),
        _frame(1, empty, 0),
        _frame(2, half, fb // 2),
        _frame(3, source_frames[3]),
        _frame(4, empty, 0),
        _frame(5, source_frames[5]),
        _frame(6, empty, 0),
        _frame(7, empty, 0),
    ]
    out = tmp_path / "rec"
    summary = _record(out, source, frames, "interrupted")
    data = (out / "adc_data.bin").read_bytes()
    expected = [source_frames[0], empty, half, source_frames[3], empty, source_frames[5]]
    assert data == b"".join(f.tobytes() for f in expected)
    rows = _rows(out / "frames.csv")
    assert [r["stream_frame"] for r in rows] == ["0", "1", "2", "3", "4", "5"]
    assert [r["complete"] for r in rows] == ["1", "0", "0", "1", "0", "1"]
    assert [int(r["bytes_missing"]) for r in rows] == [0, fb, fb - fb // 2, 0, fb, 0]
    meta = json.loads((out / "recording.json").read_text())
    assert meta["status"] == "interrupted"
    assert meta["frames"] == 6 and meta["frames_incomplete"] == 3
    assert meta["frames_missing_at_end"] == 2 == summary["frames_missing_at_end"]
    holes = read_frame_holes(out / "frames.csv")
    assert [k for k in range(8) if k in holes] == [1, 2, 4, 6, 7]  # 6, 7: past the log
    assert len(holes) == 3
    assert not list(tmp_path.rglob("*.tmp"))


def test_a_resync_jump_is_not_padded(source, source_frames, tmp_path):
    """The board restarted or the stream jumped 100,000 frames ahead: nothing is written
    for the jump (it would be 10 GB of zeros); ``stream_frame`` shows it."""
    out = tmp_path / "rec"
    frames = [_frame(0, source_frames[0]), _frame(1, source_frames[1])]
    frames += [_frame(100_000, source_frames[2]), _frame(0, source_frames[3])]
    _record(out, source, frames, "complete")
    fb = source_frames[0].size
    assert (out / "adc_data.bin").stat().st_size == 4 * fb
    rows = _rows(out / "frames.csv")
    assert [r["stream_frame"] for r in rows] == ["0", "1", "100000", "0"]
    assert [r["frame"] for r in rows] == ["0", "1", "2", "3"]


def _hashes(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def test_estimate_gives_the_holes_no_velocity(source, source_frames, tmp_path, capsys):
    fb = source_frames[0].size
    half = source_frames[2].copy()
    half[: fb // 2] = 0
    frames = [_frame(k, source_frames[k]) for k in range(N_FRAMES)]
    frames[2] = _frame(2, half, fb - fb // 2)  # lost its first half
    frames[4] = _frame(4, np.zeros(fb, np.uint8), 0)  # never came
    rec = tmp_path / "rec"
    _record(rec, source, frames, "complete")
    before = _hashes(rec)
    assert main(["estimate", str(rec), "--out", str(tmp_path / "est.csv")]) == 0
    assert main(["estimate", str(source), "--out", str(tmp_path / "full.csv")]) == 0
    err = capsys.readouterr().err
    assert "incomplete 2" in err and "Traceback" not in err
    assert _hashes(rec) == before
    rows, full = _rows(tmp_path / "est.csv"), _rows(tmp_path / "full.csv")
    assert [r["status"] for r in rows] == ["ok", "ok", "incomplete", "ok", "incomplete"] + [
        "ok"
    ] * 3
    for r, f in zip(rows, full, strict=True):
        if r["status"] == "incomplete":
            assert r["velocity_mps"] == "" and r["n_reflectors"] == "0"
        else:  # the frames that arrived whole: the velocity of the original recording
            assert abs(float(r["velocity_mps"]) - float(f["velocity_mps"])) < 2e-3


def test_the_learned_method_gives_the_holes_no_velocity(source, source_frames, tmp_path, capsys):
    pytest.importorskip("jax")
    frames = [_frame(k, source_frames[k]) for k in range(N_FRAMES)]
    frames[3] = _frame(3, np.zeros(source_frames[0].size, np.uint8), 0)  # never came
    rec = tmp_path / "rec"
    _record(rec, source, frames, "complete")
    argv = ["estimate", str(rec), "--method", "learned", "-q", "--out"]
    assert main([*argv, str(tmp_path / "learned.csv")]) == 0, capsys.readouterr().err
    rows = _rows(tmp_path / "learned.csv")
    assert [r["status"] == "incomplete" for r in rows] == [k == 3 for k in range(N_FRAMES)]
    assert rows[3]["velocity_mps"] == "" and rows[2]["velocity_mps"] != ""


# -- `mmphase record` interrupted ---------------------------------------------------------


def _cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "mmphase", *args]


def _endless_config(source: Path, tmp_path: Path) -> Path:
    """The source's config with an endless frame count (``frameCfg`` frames 0)."""
    from mmphase.radar.config_writers import to_sdk_cfg

    cfg = tmp_path / "endless.cfg"
    cfg.write_text(to_sdk_cfg(load_config(source / "radar.cfg").replace(num_frames=0)))
    return cfg


def _record_three_frames(source: Path, cfg: Path, out: Path) -> ChildProcess:
    """``mmphase record`` with ``cfg``, and 3 frames of ``source`` replayed into it."""
    rec = ChildProcess(
        _cmd("record", str(out), "--config", str(cfg), "--data-port", "0"),
        preexec_fn=default_sigint,
    )
    port = int(rec.wait_for("listening on 127.0.0.1:").rsplit(":", 1)[1])
    sent = subprocess.run(
        _cmd(
            "replay", str(source), "--config", str(cfg), "--dest", f"127.0.0.1:{port}",
            "--frames", "3", "--rate", "4",
        ),
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert sent.returncode == 0, sent.stderr
    return rec


@pytest.mark.parametrize(
    ("sig", "code", "word"),
    [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")],
)
def test_an_interrupted_record_keeps_what_arrived_and_exits_non_zero(
    source, source_frames, tmp_path, sig, code, word
):
    """An endless config: 3 frames arrive, then the interrupt finalizes a recording of
    exactly those 3 and the command exits 130 / 143."""
    out = tmp_path / "rec"
    rec = _record_three_frames(source, _endless_config(source, tmp_path), out)
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:  # the first frames logged
            if (out / "frames.csv").is_file() and len(_rows(out / "frames.csv")) >= 2:
                break
            time.sleep(0.05)
        rec.p.send_signal(sig)
        rc, _, err = rec.finish(timeout=30)
    finally:
        rec.kill()
    assert rc == code, err
    assert f"mmphase record: {word}" in err and "Traceback" not in err
    data = (out / "adc_data.bin").read_bytes()
    assert data == b"".join(f.tobytes() for f in source_frames[:3])
    assert [r["complete"] for r in _rows(out / "frames.csv")] == ["1", "1", "1"]
    meta = json.loads((out / "recording.json").read_text())
    assert meta["status"] == "interrupted" and meta["frames"] == 3
    assert not list(tmp_path.rglob("*.tmp"))


def test_a_stream_that_ends_early_is_not_padded_with_zeros(source, source_frames, tmp_path):
    """The config says 8 frames, the board sends 3: once the stream has been idle for the
    timeout the record ends with exactly those 3, warns about the 5 that never came and
    says so in recording.json (status ``incomplete``)."""
    out = tmp_path / "rec"
    rec = _record_three_frames(source, source / "radar.cfg", out)
    try:
        rc, _, err = rec.finish(timeout=30)
    finally:
        rec.kill()
    assert rc == 0, err
    assert "warning: 5 frames never arrived" in err and "Traceback" not in err
    data = (out / "adc_data.bin").read_bytes()
    assert data == b"".join(f.tobytes() for f in source_frames[:3])
    meta = json.loads((out / "recording.json").read_text())
    assert meta["status"] == "incomplete" and meta["frames"] == 3
    assert meta["frames_missing_at_end"] == 5


def test_a_frame_log_that_is_not_a_file_is_one_line(source, tmp_path, capsys):
    """A FIFO named ``frames.csv`` beside the capture: refused at once, nothing blocks."""
    import os
    import shutil

    rec = tmp_path / "rec"
    rec.mkdir()
    for name in ("adc_data.bin", "radar.cfg"):
        shutil.copy(source / name, rec / name)
    os.mkfifo(rec / "frames.csv")
    t0 = time.monotonic()
    status = main(["estimate", str(rec), "--out", str(tmp_path / "est.csv")])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1, err
    assert "frames.csv" in err[0] and "FIFO" in err[0], err
    assert time.monotonic() - t0 < 5
    assert not (tmp_path / "est.csv").exists()
