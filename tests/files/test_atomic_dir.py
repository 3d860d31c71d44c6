"""mmphase.files.atomic_dir / PendingDir: a directory built aside and moved into place whole."""

from __future__ import annotations

import os
import signal
import stat
import threading
import warnings
from pathlib import Path

import pytest

from mmphase.errors import MmphaseError
from mmphase.files import PendingDir, atomic_dir, check_outputs, cleanup_temp_files
from mmphase.files.atomic import blocked_signals


def tree(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` (relative name -> content)."""
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


def test_commit_moves_the_whole_directory_into_place(tmp_path: Path) -> None:
    target = tmp_path / "out"
    with atomic_dir(target) as tmp:
        (tmp / "a.txt").write_text("a")
        (tmp / "sub").mkdir()
        (tmp / "sub" / "b.txt").write_text("b")
        assert not target.exists()  # nothing visible before the commit
        assert tmp.parent == tmp_path and tmp.name.startswith(".out.")
    assert tree(target) == {"a.txt": b"a", "sub/b.txt": b"b"}
    assert sorted(os.listdir(tmp_path)) == ["out"]  # no temporary directory left


def test_the_directory_gets_the_usual_mode_not_a_private_one(tmp_path: Path) -> None:
    umask = os.umask(0o022)
    try:
        with atomic_dir(tmp_path / "out") as tmp:
            (tmp / "a").write_text("a")
    finally:
        os.umask(umask)
    assert stat.S_IMODE((tmp_path / "out").stat().st_mode) == 0o755


def test_an_empty_target_is_kept_and_receives_the_entries(tmp_path: Path) -> None:
    target = tmp_path / "out"
    target.mkdir()
    inode = target.stat().st_ino  # the same directory (a shell may be in it)
    with atomic_dir(target) as tmp:
        (tmp / "a.txt").write_text("a")
    assert tree(target) == {"a.txt": b"a"} and target.stat().st_ino == inode
    assert sorted(os.listdir(tmp_path)) == ["out"]


def test_a_non_empty_target_is_refused_before_any_work(tmp_path: Path) -> None:
    target = tmp_path / "out"
    target.mkdir()
    (target / "mine.txt").write_text("mine")
    entered = False
    refused = pytest.raises(MmphaseError, match=r"out: directory exists and is not empty.*--force")
    with refused, atomic_dir(target):
        entered = True
    assert not entered
    assert tree(target) == {"mine.txt": b"mine"}
    assert sorted(os.listdir(tmp_path)) == ["out"]


def test_check_outputs_refuses_a_non_empty_new_dir_unless_force(tmp_path: Path) -> None:
    target = tmp_path / "out"
    target.mkdir()
    (target / "x").write_text("x")
    with pytest.raises(MmphaseError, match=r"^DIR .*out: directory exists and is not empty"):
        check_outputs([("DIR", target)], directories=["DIR"], new_dirs=["DIR"])
    check_outputs([("DIR", target)], directories=["DIR"], new_dirs=["DIR"], force=True)
    check_outputs([("DIR", target)], directories=["DIR"])  # not a new_dirs option


def test_force_replaces_namesakes_and_keeps_every_other_file(tmp_path: Path) -> None:
    target = tmp_path / "out"
    (target / "sub").mkdir(parents=True)
    (target / "a.txt").write_text("old a")
    (target / "mine.txt").write_text("mine")
    (target / "sub" / "mine2.txt").write_text("mine2")
    (target / "sub" / "b.txt").write_text("old b")
    kept = pytest.warns(UserWarning, match=r"kept 2 file\(s\) .* write: mine.txt, sub/mine2")
    with kept, atomic_dir(target, force=True) as tmp:
        (tmp / "a.txt").write_text("new a")
        (tmp / "sub").mkdir()
        (tmp / "sub" / "b.txt").write_text("new b")
        (tmp / "c.txt").write_text("c")
    assert tree(target) == {
        "a.txt": b"new a",
        "c.txt": b"c",
        "mine.txt": b"mine",
        "sub/b.txt": b"new b",
        "sub/mine2.txt": b"mine2",
    }
    assert sorted(os.listdir(tmp_path)) == ["out"]


def test_force_without_foreign_files_does_not_warn(tmp_path: Path) -> None:
    target = tmp_path / "out"
    target.mkdir()
    (target / "a.txt").write_text("old")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with atomic_dir(target, force=True) as tmp:
            (tmp / "a.txt").write_text("new")
    assert tree(target) == {"a.txt": b"new"}


def test_force_refuses_a_file_where_a_directory_is_and_changes_nothing(tmp_path: Path) -> None:
    target = tmp_path / "out"
    (target / "a.txt").mkdir(parents=True)
    (target / "a.txt" / "inner").write_text("kept")
    (target / "b.txt").write_text("old b")
    refused = pytest.raises(MmphaseError, match=r"a\.txt would replace a directory by a file")
    with refused, atomic_dir(target, force=True) as tmp:
        (tmp / "a.txt").write_text("file")
        (tmp / "b.txt").write_text("new b")
    assert tree(target) == {"a.txt/inner": b"kept", "b.txt": b"old b"}
    assert sorted(os.listdir(tmp_path)) == ["out"]


@pytest.mark.parametrize("error", [ValueError("boom"), KeyboardInterrupt(), OSError(28, "full")])
def test_an_exception_mid_build_leaves_nothing(tmp_path: Path, error: BaseException) -> None:
    target = tmp_path / "out"
    with pytest.raises(type(error)), atomic_dir(target) as tmp:
        (tmp / "a.txt").write_text("half")
        raise error
    assert os.listdir(tmp_path) == []


def test_an_exception_mid_build_keeps_the_old_target(tmp_path: Path) -> None:
    target = tmp_path / "out"
    target.mkdir()
    (target / "a.txt").write_text("old")
    with pytest.raises(ValueError), atomic_dir(target, force=True) as tmp:
        (tmp / "a.txt").write_text("new")
        raise ValueError
    assert tree(target) == {"a.txt": b"old"}
    assert sorted(os.listdir(tmp_path)) == ["out"]


def test_cleanup_temp_files_removes_pending_directories(tmp_path: Path) -> None:
    outer = PendingDir(tmp_path / "out")
    (outer.tmp / "a.txt").write_text("a")
    inner = PendingDir(outer.tmp / "nested")  # a directory built inside one being built
    (inner.tmp / "b.txt").write_text("b")
    removed = cleanup_temp_files()
    assert outer.tmp in removed
    assert os.listdir(tmp_path) == []
    assert cleanup_temp_files() == []  # forgotten once removed


def test_a_committed_directory_is_not_cleaned_up(tmp_path: Path) -> None:
    with atomic_dir(tmp_path / "out") as tmp:
        (tmp / "a").write_text("a")
    cleanup_temp_files()
    assert tree(tmp_path / "out") == {"a": b"a"}


def test_a_file_target_is_refused(tmp_path: Path) -> None:
    (tmp_path / "out").write_text("file")
    with pytest.raises(MmphaseError, match="exists and is not a directory"):
        PendingDir(tmp_path / "out")
    assert os.listdir(tmp_path) == ["out"]


def test_the_parent_is_created_and_removed_again_on_failure(tmp_path: Path) -> None:
    with pytest.raises(KeyboardInterrupt), atomic_dir(tmp_path / "a" / "b" / "out") as tmp:
        (tmp / "x").write_text("x")
        raise KeyboardInterrupt
    assert os.listdir(tmp_path) == []
    with atomic_dir(tmp_path / "a" / "b" / "out") as tmp:
        (tmp / "x").write_text("x")
    assert tree(tmp_path) == {"a/b/out/x": b"x"}


def test_signals_are_held_back_during_the_commit_and_delivered_after() -> None:
    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signal handlers need the main thread")
    seen: list[int] = []
    previous = signal.signal(signal.SIGHUP, lambda signum, frame: seen.append(signum))
    try:
        with blocked_signals():
            os.kill(os.getpid(), signal.SIGHUP)
            assert seen == []  # pending, not delivered
        assert seen == [signal.SIGHUP]
    finally:
        signal.signal(signal.SIGHUP, previous)


def test_nothing_is_committed_after_a_noted_signal(tmp_path: Path) -> None:
    from mmphase.files.atomic import note_signal

    note_signal(signal.SIGTERM)  # a signal whose exception a library swallowed
    try:
        with pytest.raises(KeyboardInterrupt), atomic_dir(tmp_path / "out") as tmp:
            (tmp / "a").write_text("a")
    finally:
        note_signal(None)
    assert os.listdir(tmp_path) == []


def test_replaces_removes_the_writers_earlier_files_only(tmp_path: Path) -> None:
    target = tmp_path / "run"
    (target / "estimates").mkdir(parents=True)
    (target / "estimates" / "imu.csv").write_text("an earlier method's table")
    (target / "run.json").write_text("old record")
    (target / "notes.txt").write_text("mine")
    earlier = ["estimates/imu.csv", "run.json", "../outside.txt"]
    (tmp_path / "outside.txt").write_text("never touched")
    with pytest.warns(UserWarning, match=r"kept 1 file\(s\) .*: notes.txt$"):
        pending = PendingDir(target, force=True, replaces=earlier)
        (pending.tmp / "run.json").write_text("new record")
        pending.commit()
    assert tree(tmp_path) == {
        "outside.txt": b"never touched",
        "run/notes.txt": b"mine",
        "run/run.json": b"new record",
    }


def test_stale_directories_of_dead_builders_are_removed(tmp_path: Path) -> None:
    from mmphase.files.dirs import remove_stale_dirs

    dead = subprocess_pid_that_exited()
    stale = tmp_path / f".run.{dead}-0123abcd.tmp"
    live = tmp_path / f".run.{os.getppid()}-0123abcd.tmp"  # a process that still runs
    legacy = tmp_path / ".run.tmp-12-34"  # as mmphase batch named them before
    mine = tmp_path / ".notes.tmp"  # a user's own hidden directory
    for d in (stale, live, legacy, mine):
        d.mkdir()
        (d / "x").write_text("x")
    assert remove_stale_dirs(tmp_path) == sorted([legacy, stale])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([live.name, mine.name])


def subprocess_pid_that_exited() -> int:
    import subprocess

    child = subprocess.Popen(["true"])
    child.wait()
    return child.pid


def test_staged_dir_moves_a_writers_own_directory_or_leaves_nothing(tmp_path: Path) -> None:
    from mmphase.files.dirs import staged_dir

    with staged_dir(tmp_path / "bag") as path:
        assert not path.exists() and path.name == "bag"
        path.mkdir()  # the writer makes it (rosbags does)
        (path / "bag.db3").write_text("db")
    assert tree(tmp_path) == {"bag/bag.db3": b"db"}
    with pytest.raises(ValueError), staged_dir(tmp_path / "other") as path:
        path.mkdir()
        raise ValueError
    assert sorted(os.listdir(tmp_path)) == ["bag"]


def test_a_symbolic_link_to_a_directory_is_written_through(tmp_path: Path) -> None:
    real = tmp_path / "real"
    real.mkdir()
    (real / "mine.txt").write_text("mine")
    link = tmp_path / "link"
    link.symlink_to(real, target_is_directory=True)
    with pytest.warns(UserWarning, match="mine.txt"), atomic_dir(link, force=True) as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".real.")
        (tmp / "a.txt").write_text("a")
    assert link.is_symlink() and tree(real) == {"a.txt": b"a", "mine.txt": b"mine"}
    empty = tmp_path / "empty"
    empty.mkdir()
    (tmp_path / "elink").symlink_to(empty, target_is_directory=True)
    with atomic_dir(tmp_path / "elink") as tmp:
        (tmp / "b.txt").write_text("b")
    assert (tmp_path / "elink").is_symlink() and tree(empty) == {"b.txt": b"b"}


def test_a_build_directory_of_a_killed_process_is_swept_by_the_next_build(tmp_path):
    """SIGKILL leaves ``.NAME.PID-HEX.tmp``; the next build of NAME removes it, and keeps
    a live process's build and other names' builds."""
    dead = tmp_path / ".out.999999999-deadbeef.tmp"  # beyond any pid_max: no such process
    live = tmp_path / f".out.{os.getppid()}-0badf00d.tmp"
    other = tmp_path / ".other.999999999-deadbeef.tmp"
    for d in (dead, live, other):
        (d / "sub").mkdir(parents=True)
    with atomic_dir(tmp_path / "out") as tmp:
        (tmp / "a.txt").write_text("a")
    assert not dead.exists() and live.exists() and other.exists()
    assert (tmp_path / "out" / "a.txt").read_text() == "a"
