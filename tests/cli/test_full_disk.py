"""A full disk (a small tmpfs) or a file-size limit (``RLIMIT_FSIZE``, SIGXFSZ ignored)
while a command writes: exit 2, one line naming the file and the reason, the target as
before and no temporary file or directory left."""

from __future__ import annotations

import hashlib
import os
import resource
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from mmphase.cli import main
from mmphase.sim import get_scenario, simulate

SRC = Path(__file__).resolve().parents[2] / "src"


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A recording of 8 frames, its estimate and its truth (on the ordinary disk)."""
    d = tmp_path_factory.mktemp("disk_inputs")
    simulate(get_scenario("default"), d / "rec", frames=8, seed=3)
    assert main(["estimate", str(d / "rec"), "--out", str(d / "est.csv")]) == 0
    truth = ["truth", str(d / "rec" / "vicon.csv"), "--config", str(d / "rec" / "radar.cfg")]
    assert main([*truth, "--out", str(d / "truth.csv")]) == 0
    return d


@pytest.fixture
def disk(tmp_path: Path):
    """A 4 MB tmpfs (skipped where it cannot be mounted)."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    if shutil.which("mount") is None:
        pytest.skip("no mount command")
    made = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mnt)],
        capture_output=True,
        check=False,
    )
    if made.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {made.stderr.decode(errors='replace').strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True, check=False)


def fill(disk: Path, leave: int) -> None:
    """Fill ``disk`` but ``leave`` bytes."""
    free = shutil.disk_usage(disk).free
    with open(disk / "filler", "wb") as fh:
        fh.write(b"\0" * max(0, free - leave))


def digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def argv_of(template: str, out: Path, inputs: Path) -> list[str]:
    return template.format(out=out, inp=inputs).split()


CASES = {  # command line, bytes left free on the disk
    "simulate": ("simulate {out}/sim --frames 2 --quiet", 1572864 + 8192),
    "evaluate": (
        "evaluate --estimate {inp}/est.csv --truth {inp}/truth.csv --config "
        "{inp}/rec/radar.cfg --out {out}/ev",
        40_000,
    ),
    "heatmap": ("heatmap {inp}/rec --png 4 --out {out}/maps --quiet", 30_000),
    "estimate": ("estimate {inp}/rec --out {out}/est.csv", 0),
    "simulate-campaign": ("simulate-campaign {out}/camp --runs-per-band 1 --frames 8 --quiet", 0),
    "imu": ("imu {inp}/rec/imu.csv --config {inp}/rec/radar.cfg --out {out}/imu_est.csv", 0),
    "odometry": ("odometry {inp}/est.csv --out {out}/o.db3 --table {out}/o.csv", 0),
    "demo": ("demo {out}/demo --quick --no-figures", 0),
}
ENDINGS = {"odometry": ": cannot write: database or disk is full"}  # rosbag2's SQLite


@pytest.mark.parametrize("command", sorted(CASES))
def test_a_full_disk_is_one_line_and_leaves_nothing(disk, inputs, capsys, command) -> None:
    template, leave = CASES[command]
    fill(disk, leave)
    before = digest(disk)
    capsys.readouterr()
    status = main(argv_of(template, disk, inputs))
    text = capsys.readouterr().err
    err = [e for e in text.splitlines() if " error: " in e]  # progress lines aside
    assert status == 2, text
    assert len(err) == 1 and "Traceback" not in text, text
    head = f"mmphase {command}: error: "
    assert err[0].startswith((f"{head}{disk}", f"{head}writing {disk}")), err
    assert err[0].endswith(ENDINGS.get(command, ": no space left on device")), err
    assert digest(disk) == before  # nothing new, nothing half-made, no .tmp
    assert sorted(os.listdir(disk)) == ["filler"]


def _limited(limit: int):
    def setup() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of a core dump
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return setup


@pytest.mark.parametrize(
    ("command", "template", "limit"),
    [
        ("simulate", "simulate {out}/sim --frames 2 --quiet", 1_000_000),
        ("heatmap", "heatmap {inp}/rec --png 2 --out {out}/maps --quiet", 20_000),
    ],
)
def test_a_file_size_limit_is_one_line_and_leaves_nothing(
    tmp_path, inputs, command, template, limit
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    env = dict(os.environ, PYTHONPATH=str(SRC))
    done = subprocess.run(
        [sys.executable, "-m", "mmphase", *argv_of(template, out, inputs)],
        capture_output=True,
        text=True,
        env=env,
        preexec_fn=_limited(limit),
        timeout=120,
        check=False,
    )
    err = done.stderr.splitlines()
    assert done.returncode == 2, done.stderr
    assert len(err) == 1 and err[0].startswith(f"mmphase {command}: error: {out}"), err
    assert err[0].endswith(": file too large (a file-size limit)"), err
    assert os.listdir(out) == []


def test_a_deleted_working_directory_is_one_line(tmp_path) -> None:
    gone = tmp_path / "gone"
    gone.mkdir()

    def start_in_a_removed_directory() -> None:
        os.chdir(gone)
        os.rmdir(gone)

    done = subprocess.run(
        [sys.executable, "-m", "mmphase", "simulate", "rec", "--frames", "2", "--quiet"],
        capture_output=True,
        text=True,
        env=dict(os.environ, PYTHONPATH=str(SRC)),
        preexec_fn=start_in_a_removed_directory,
        timeout=60,
        check=False,
    )
    assert done.returncode == 2, done.stderr
    assert done.stderr.splitlines() == [
        "mmphase simulate: error: the working directory no longer exists; cd to one that does"
    ]
    assert os.listdir(tmp_path) == []
