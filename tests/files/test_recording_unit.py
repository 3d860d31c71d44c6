"""A recording directory is one unit: none of its files is ever an output of a command,
whether the command was given the directory or one file of it."""

from __future__ import annotations

import hashlib
import shlex
from pathlib import Path

import pytest

from mmphase.cli import main
from mmphase.files import RECORDING_NAMES, is_recording_file
from mmphase.sim import get_scenario, simulate

EXTRA_FILES = (  # recording files other writers make (live recorder, datasets, Studio)
    "frames.csv",
    "recording.json",
    "frame_times.csv",
    "dataset.json",
    "adc_data.cfg",
    "capture.setup.json",
    "capture.lua",
    "adc_data_Raw_0.bin",
)

CONTENT = {  # the files a command reads beside the capture hold what it expects
    "frames.csv": "frame,arrival_utc,arrival_unix_s,complete\n"
    + "".join(f"{k},,{1.7e9 + 0.2 * k},1\n" for k in range(4)),
    "recording.json": "{}\n",
}


@pytest.fixture(scope="module")
def workspace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    ws = tmp_path_factory.mktemp("unit")
    rec = ws / "rec"
    simulate(get_scenario("default"), rec, frames=4, seed=1)
    for name in EXTRA_FILES:
        (rec / name).write_text(CONTENT.get(name, f"{name}\n"))
    assert main(["estimate", str(rec), "--out", str(ws / "est.csv")]) == 0
    return ws


def digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def run(argv: str, ws: Path, capsys) -> tuple[int, list[str]]:
    capsys.readouterr()
    status = main(shlex.split(argv.format(ws=ws, rec=ws / "rec")))
    err = capsys.readouterr().err
    return status, err.splitlines()


def recording_files(ws: Path) -> list[str]:
    return sorted(p.name for p in (ws / "rec").iterdir() if p.is_file())


def test_every_file_the_writers_make_is_a_recording_file(workspace: Path) -> None:
    names = recording_files(workspace)
    assert len(names) == 8 + len(EXTRA_FILES)
    assert all(is_recording_file(name) for name in names)
    assert not is_recording_file("estimates.csv") and not is_recording_file("traj.tum")
    assert {"vicon.csv", "imu.csv", "simulation.json", "recording.json"} <= RECORDING_NAMES


COMMANDS = {  # command line (given the directory or one file of it), its error prefix
    "estimate-dir": "estimate {rec} --out {rec}/{name}",
    "estimate-file": "estimate {rec}/adc_data.bin --config {rec}/radar.cfg --out {rec}/{name}",
    "truth": "truth {rec}/vicon.csv --config {rec}/radar.cfg --out {rec}/{name}",
    "imu": "imu {rec}/imu.csv --config {rec}/radar.cfg --out {rec}/{name}",
    "calibrate": "calibrate {rec} --truth {rec}/groundtruth.csv --out {rec}/{name}",
    "odometry": "odometry {ws}/est.csv --imu {rec}/imu.csv --out {rec}/{name}",
    "estimate-json-config": "estimate {rec} --config {rec}/radar.mmwave.json --out {rec}/{name}",
}


REPORTED = ("vicon.csv", "radar.mmwave.json", "groundtruth.csv", "imu.csv", "simulation.json")
"""The files a tester saw replaced; the two ``estimate`` lines try every file."""


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_no_recording_file_is_an_output(workspace: Path, capsys, command: str) -> None:
    before = digest(workspace)
    names = recording_files(workspace)
    if not command.startswith("estimate-"):
        names = sorted({*REPORTED, *names[len(command) % 3 :: 3]})
    for name in names:
        argv = COMMANDS[command].replace("{name}", name)
        status, err = run(argv, workspace, capsys)
        verb = argv.split()[0]
        assert status == 2, (argv, err)
        assert len(err) == 1 and err[0].startswith(f"mmphase {verb}: error: --out "), err
        assert "input recording" in err[0] or "is the input" in err[0], err
        assert name in err[0]
    assert digest(workspace) == before


def test_a_new_file_of_another_name_may_go_into_the_recording(workspace: Path, capsys) -> None:
    out = workspace / "rec" / "estimates.csv"
    try:
        status, err = run("estimate {rec} --out {rec}/estimates.csv", workspace, capsys)
        assert status == 0, err
        rows = out.read_text().splitlines()
        assert rows[0].startswith("frame,") and len(rows) == 5  # header and 4 frames
    finally:
        out.unlink(missing_ok=True)


def test_an_input_recording_as_directory_output_is_refused(workspace: Path, capsys) -> None:
    before = digest(workspace)
    argv = (
        "evaluate --estimate {ws}/est.csv --truth {rec}/groundtruth.csv --config "
        "{rec}/radar.cfg --out {rec} --no-figures"
    )
    for forced in ("", " --force"):  # the truth is in that directory: refused either way
        status, err = run(argv + forced, workspace, capsys)
        assert status == 2 and len(err) == 1 and "would overwrite the input --truth" in err[0]
    forced = "simulate {rec} --frames 2 --quiet --config {rec}/radar.cfg --force"
    status, err = run(forced, workspace, capsys)
    assert status == 2 and len(err) == 1 and "would overwrite the input --config" in err[0]
    status, err = run("simulate {rec} --frames 2 --quiet", workspace, capsys)
    assert status == 2 and len(err) == 1
    assert "directory exists and is not empty" in err[0] and "--force" in err[0]
    assert digest(workspace) == before


@pytest.mark.parametrize("name", ["groundtruth.csv", "imu.csv", "frames.csv"])
def test_a_recording_name_is_not_added_to_an_input_recording(workspace, capsys, tmp_path, name):
    """A new ``groundtruth.csv`` in the recording would later be read as its exact truth."""
    rec = workspace / "rec"
    aside = tmp_path / name
    (rec / name).rename(aside)
    try:
        before = digest(workspace)
        for argv in (
            "truth {rec}/vicon.csv --config {rec}/radar.cfg --out {rec}/" + name,
            "estimate {rec} --out {rec}/" + name,
        ):
            status, err = run(argv, workspace, capsys)
            assert status == 2 and len(err) == 1, err
            assert f"would add {name} to the input recording" in err[0], err
        assert digest(workspace) == before
    finally:
        aside.rename(rec / name)


def test_truth_csv_beside_a_config_or_a_capture_is_an_output(workspace, capsys, tmp_path):
    """``truth.csv`` is the docs' name for ``mmphase truth --out``: written (and written
    again) beside a config alone and inside a capture's directory."""
    import shutil

    rec = workspace / "rec"
    loose = tmp_path / "loose"
    loose.mkdir()
    shutil.copy(rec / "radar.cfg", loose / "radar.cfg")
    shutil.copy(rec / "vicon.csv", loose / "vicon.csv")
    for where in (loose, rec):
        out = where / "truth.csv"
        for _ in range(2):
            status, err = run(
                f"truth {where}/vicon.csv --config {where}/radar.cfg --out {out}", workspace, capsys
            )
            assert status == 0, err
        assert out.read_text().startswith("frame,time_s,velocity_mps")
    (rec / "truth.csv").unlink()
