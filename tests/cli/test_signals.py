"""SIGINT, SIGTERM and SIGHUP at random moments of a directory-writing command: the exit
status says which signal, one line on stderr, the target is as before (absent, or its
files unchanged with ``--force``) and no temporary file or directory is left."""

from __future__ import annotations

import hashlib
import os
import random
import signal
import sys
import time
import zlib
from pathlib import Path

import pytest

from child_process import ChildProcess, default_sigint
from mmphase.cli import main
from mmphase.sim import get_scenario, simulate

SRC = Path(__file__).resolve().parents[2] / "src"
STATUS = {signal.SIGINT: 130, signal.SIGTERM: 143, signal.SIGHUP: 129}
WORDS = {
    signal.SIGINT: "interrupted",
    signal.SIGTERM: "terminated (SIGTERM)",
    signal.SIGHUP: "terminated (SIGHUP)",
}


@pytest.fixture(autouse=True)
def _this_tree(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PYTHONPATH", str(SRC))  # the children run this source tree


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A recording of 20 frames, its estimate and its truth."""
    d = tmp_path_factory.mktemp("signal_inputs")
    simulate(get_scenario("default"), d / "rec", frames=20, seed=2)
    assert main(["estimate", str(d / "rec"), "--out", str(d / "est.csv")]) == 0
    truth = ["truth", str(d / "rec" / "vicon.csv"), "--config", str(d / "rec" / "radar.cfg")]
    assert main([*truth, "--out", str(d / "truth.csv")]) == 0
    return d


def tree_digest(root: Path) -> dict[str, str]:
    if not root.exists():
        return {}
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def leftovers(root: Path) -> list[Path]:
    return [p for p in root.rglob("*") if p.name.endswith(".tmp") or ".tmp." in p.name]


COMMANDS = {
    "simulate": ["simulate", "{out}", "--frames", "400", "--quiet"],
    "evaluate": [
        "evaluate", "--estimate", "{in}/est.csv", "--truth", "{in}/truth.csv", "--config",
        "{in}/rec/radar.cfg", "--out", "{out}",
    ],
    "heatmap": ["heatmap", "{in}/rec", "--png", "12", "--out", "{out}", "--quiet"],
    "simulate-campaign": [
        "simulate-campaign", "{out}", "--runs-per-band", "2", "--frames", "40", "--quiet",
    ],
    "demo": ["demo", "{out}", "--quick", "--no-figures"],
}  # fmt: skip


def interrupt(command, signum, seed, work, inputs, force, after=None) -> None:
    """Run ``command`` into ``work/out``; once its directory is being built (a hidden
    ``.out.*.tmp`` beside it) and, if given, it printed a line starting with ``after``,
    wait a random moment and send ``signum``."""
    out = work / "out"
    if force:
        out.mkdir()
        (out / "mine.txt").write_text("the user's own file\n")
        (out / "report.md").write_text("an earlier report\n")
    before = tree_digest(work)
    argv = [a.replace("{out}", str(out)).replace("{in}", str(inputs)) for a in COMMANDS[command]]
    argv += ["--force"] if force else []
    child = ChildProcess(
        [sys.executable, "-m", "mmphase", *argv],
        preexec_fn=default_sigint,
    )
    try:
        deadline = time.monotonic() + 60
        while not list(work.glob(".out.*.tmp")) and time.monotonic() < deadline:
            assert child.p.poll() is None, "".join(child.err)
            time.sleep(0.01)
        if after is not None:
            child.wait_for(after, timeout=60)
        time.sleep(random.Random(seed).uniform(0.0, 0.4))
        assert child.p.poll() is None, "finished before the signal: make the command longer"
        child.p.send_signal(signum)
    finally:
        status, _, err = child.finish(timeout=60)
    lines = err.splitlines()
    assert status == STATUS[signum], err
    assert "Traceback" not in err and "Exception ignored" not in err, err
    assert lines and lines[-1] == f"mmphase {command}: {WORDS[signum]}", err
    assert tree_digest(work) == before  # absent stays absent; --force: unchanged
    assert leftovers(work) == []


def _seed(command: str, signum: int) -> int:
    return zlib.crc32(f"{command}{int(signum)}".encode())


FAST = [
    ("simulate", signal.SIGTERM, False),
    ("simulate", signal.SIGHUP, True),
    ("simulate", signal.SIGINT, False),
    ("heatmap", signal.SIGHUP, False),
    ("evaluate", signal.SIGTERM, True),
    ("simulate-campaign", signal.SIGINT, True),
]
SLOW = [
    ("demo", signal.SIGTERM, False),
    ("demo", signal.SIGHUP, True),
    ("demo", signal.SIGINT, False),
    ("evaluate", signal.SIGINT, False),
    ("heatmap", signal.SIGTERM, True),
    ("simulate-campaign", signal.SIGHUP, False),
    ("simulate-campaign", signal.SIGTERM, True),
]


@pytest.mark.parametrize(("command", "signum", "force"), FAST)
def test_a_signal_leaves_the_target_as_before(tmp_path, inputs, command, signum, force):
    interrupt(command, signum, _seed(command, signum), tmp_path, inputs, force)


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_in_the_demos_learned_step_stops_it(tmp_path, inputs, signum):
    pytest.importorskip("jax")
    step = "      learned baseline"  # the demo's line as the step starts
    interrupt("demo", signum, _seed("learned", signum), tmp_path, inputs, False, after=step)


@pytest.mark.slow
@pytest.mark.parametrize(("command", "signum", "force"), SLOW)
def test_a_signal_leaves_the_target_as_before_slow(tmp_path, inputs, command, signum, force):
    interrupt(command, signum, _seed(command, signum), tmp_path, inputs, force)


# ------------------------------------------------------------ in-process: swallowed signals
def test_a_signal_in_a_garbage_collector_callback_is_delivered_again() -> None:
    """JAX's gc callback would drop the exception: the handler defers instead."""
    import gc
    import threading

    from mmphase.cli import _swallowing

    frames = []

    def callback(phase: str, info: dict) -> None:
        frames.append(sys._getframe())

    gc.callbacks.append(callback)
    try:
        gc.collect()
    finally:
        gc.callbacks.remove(callback)
    assert frames and not _swallowing(sys._getframe())
    gc.callbacks.append(callback)  # a frame of a registered callback is recognised
    try:
        assert _swallowing(frames[0])
    finally:
        gc.callbacks.remove(callback)
    assert threading.current_thread() is threading.main_thread()


def test_a_signal_in_an_extension_modules_initialisation_is_delivered_again(monkeypatch):
    """A compiled module that runs Python code as it starts (matplotlib's ``ft2font``)
    is left half made by an exception raised there, and the interpreter aborts at its
    exit: the handler defers a signal that comes then. The frame is caught where the
    extension loader hands the module's initialisation to the interpreter."""
    import importlib._bootstrap as bootstrap
    import importlib.machinery

    from mmphase.cli import _swallowing

    frames = []

    def initialise(fn, *args):
        frames.append(sys._getframe())
        raise ImportError("not loaded")

    monkeypatch.setattr(bootstrap, "_call_with_frames_removed", initialise)
    spec = importlib.machinery.ModuleSpec("not_a_module", None)
    loader = importlib.machinery.ExtensionFileLoader("not_a_module", "/nonexistent.so")
    for step in (loader.create_module, loader.exec_module):
        with pytest.raises(ImportError):
            step(spec) if step == loader.create_module else step(object())
    assert len(frames) == 2 and all(_swallowing(f) for f in frames)
    assert not _swallowing(sys._getframe())


def test_a_signal_a_library_swallows_still_stops_the_command(monkeypatch, capsys, tmp_path):
    """A library's ``except BaseException`` eats Terminated: main still exits 143 and no
    output is moved into place after the signal."""
    import mmphase.cli.info as info_cmd
    from mmphase.files import atomic_dir

    def swallowing_run(args) -> int:
        try:
            signal.raise_signal(signal.SIGTERM)
            time.sleep(0.05)
        except BaseException:  # what some libraries do during imports
            pass
        with atomic_dir(tmp_path / "out") as tmp:
            (tmp / "a").write_text("a")
        return 0

    monkeypatch.setattr(info_cmd, "run", swallowing_run)
    assert main(["info", "--config", "x.cfg"]) == 143
    assert capsys.readouterr().err.splitlines() == ["mmphase info: terminated (SIGTERM)"]
    assert os.listdir(tmp_path) == []


def test_no_delivery_thread_outlives_the_command(monkeypatch) -> None:
    """A signal deferred out of a ``__del__`` is sent again from a timer thread; when the
    command ends first, the send is cancelled and the thread joined, so none runs into
    the interpreter's shutdown (a daemon thread there can abort the process: seen once as
    "Fatal Python error: PyThreadState_Get ... finalizing" after a SIGHUP)."""
    import threading

    import mmphase.cli as cli
    import mmphase.cli.info as info_cmd

    sent = []
    monkeypatch.setattr(cli.os, "kill", lambda pid, signum: sent.append(signum))

    def deferring_run(args) -> int:
        cli._deliver_later(signal.SIGHUP, delay_s=30.0)  # still pending when the run ends
        return 0

    monkeypatch.setattr(info_cmd, "run", deferring_run)
    assert main(["info", "--config", "x.cfg"]) == 0
    assert sent == [] and cli._DELIVERIES == []
    assert not [t for t in threading.enumerate() if isinstance(t, threading.Timer)]


def test_control_characters_never_reach_the_terminal(capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["simulate", "x", "--iq-order", "I\x1b[2JQ"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "\x1b" not in err and "\\x1b[2J" in err and err.count("\n") == 1


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_a_signal_during_batch_leaves_whole_runs_only(tmp_path, signum) -> None:
    """Each ``OUT/<run>/`` is complete (its run.json's outputs all there) or absent."""
    import json

    camp = tmp_path / "camp"
    argv = ["simulate-campaign", str(camp), "--runs-per-band", "2", "--frames", "8", "--quiet"]
    assert main(argv) == 0
    out = tmp_path / "out"
    child = ChildProcess(
        [sys.executable, "-m", "mmphase", "batch", str(camp), "--out", str(out),
         "--workers", "1", "--no-figures", "--quiet"],
        preexec_fn=default_sigint,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while not list(out.glob(".*.tmp")) and time.monotonic() < deadline:
            assert child.p.poll() is None, "".join(child.err)
            time.sleep(0.01)
        time.sleep(random.Random(_seed("batch", signum)).uniform(0.0, 0.5))
        child.p.send_signal(signum)
    finally:
        status, _, err = child.finish(timeout=120)
    assert status == STATUS[signum], err
    assert err.splitlines()[-1] == f"mmphase batch: {WORDS[signum]}", err
    assert leftovers(out) == []
    for run in (p for p in out.iterdir() if p.is_dir()):
        record = json.loads((run / "run.json").read_text())
        assert all((run / name).is_file() for name in record["outputs"]), run
