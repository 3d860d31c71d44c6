"""``mmphase batch`` and ``simulate-campaign``: discovery, checks, Dask runs, resume, report.

One tiny simulated campaign (3 runs of 10 frames, the small ``default`` waveform) is shared
by the module; the batch runs use a LocalCluster of 2 worker processes (about 4-8 s each
on this machine). The test with real ``dask scheduler`` / ``dask worker`` processes is
marked slow, and so is the split test on a simulated walker (a 30-frame simulation), and
the batch with the learned method (JAX in the workers).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mmphase.cli import main
from mmphase.pipeline import campaign as cp

pytest.importorskip("dask.distributed")

TESTS_DIR = Path(__file__).resolve().parents[1]
FRAMES = 10
METHODS = ("phase", "doppler", "doppler-interp", "imu")


@pytest.fixture(scope="module")
def campaign_dir(tmp_path_factory) -> Path:
    """low-01, mid-01, high-01: 10 frames each, Vicon and IMU."""
    from mmphase.sim.campaign import simulate_campaign

    d = tmp_path_factory.mktemp("campaign") / "camp"
    simulate_campaign(d, runs_per_band=1, frames=FRAMES, scenario="default", seed=3)
    return d


@pytest.fixture(scope="module")
def batch_out(campaign_dir, tmp_path_factory) -> Path:
    """``mmphase batch camp --out OUT --workers 2 --no-figures``, run once for the module."""
    out = tmp_path_factory.mktemp("batch") / "out"
    rc = main(["batch", str(campaign_dir), "--out", str(out), "--workers", "2", "-q",
               "--no-figures"])  # fmt: skip
    assert rc == 0
    return out


@pytest.fixture(scope="module")
def scheduler():
    """The address of a LocalCluster of 2 worker processes shared by the module's batch runs
    (``--scheduler ADDRESS``: one cluster start-up instead of one per run). Its workers
    import ``campaign_plugins`` from tests/; a task may kill one worker before it fails."""
    import dask
    from dask.distributed import LocalCluster

    path = os.pathsep.join(p for p in (str(TESTS_DIR), os.environ.get("PYTHONPATH", "")) if p)
    from mmphase.pipeline.campaign import WORKER_SATURATION

    with dask.config.set({"distributed.scheduler.allowed-failures": 1, **WORKER_SATURATION}):
        cluster = LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
            env={"PYTHONPATH": path, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"},
        )  # fmt: skip
    try:
        yield cluster.scheduler_address
    finally:
        cluster.close()


def _numbers(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if k != "source"}


# ---------------------------------------------------------------- simulate-campaign
def test_simulated_campaign_has_runs_per_band_with_vicon_and_imu(campaign_dir):
    from mmphase.truth.motion_capture import read_truth_csv

    runs = sorted(p.name for p in campaign_dir.iterdir())
    assert runs == ["high-01", "low-01", "mid-01"]
    speeds = {}
    for r in runs:
        for name in ("adc_data.bin", "radar.cfg", "vicon.csv", "imu.csv", "groundtruth.csv"):
            assert (campaign_dir / r / name).is_file()
        speeds[r] = float(
            np.nanmax(read_truth_csv(campaign_dir / r / "groundtruth.csv").velocity_mps)
        )
        first = read_truth_csv(campaign_dir / r / "groundtruth.csv").velocity_mps[0]
        assert abs(first) < 1e-9  # each run starts still
    # the cruise speed of each run lies in its band (low < 0.1 <= mid < 0.3 <= high)
    assert speeds["low-01"] < 0.1 <= speeds["mid-01"] < 0.3 <= speeds["high-01"]


def test_simulate_campaign_cli_checks_its_options(tmp_path, capsys):
    for argv, message in (
        (["--frames", "2"], "argument --frames: must be an integer >= 5"),
        (["--runs-per-band", "0"], "argument --runs-per-band: must be an integer >= 1"),
    ):
        with pytest.raises(SystemExit) as exc:  # argparse: a usage error
            main(["simulate-campaign", str(tmp_path / "c"), *argv])
        assert exc.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "c").exists()
    (tmp_path / "f").write_text("x")
    assert main(["simulate-campaign", str(tmp_path / "f")]) == 2
    assert "not a directory" in capsys.readouterr().err


# ---------------------------------------------------------------- discovery and checks
def test_discovery_finds_each_runs_files(campaign_dir):
    runs = cp.discover_campaign(campaign_dir)
    assert [r.name for r in runs] == ["high-01", "low-01", "mid-01"]
    r = runs[1]
    assert r.capture == (campaign_dir / "low-01" / "adc_data.bin",)
    assert r.config == campaign_dir / "low-01" / "radar.cfg"
    assert r.truth == campaign_dir / "low-01" / "vicon.csv"
    assert r.imu == campaign_dir / "low-01" / "imu.csv"


def test_checks_report_every_problem_per_run_before_work(campaign_dir, tmp_path):
    camp = tmp_path / "camp"
    shutil.copytree(campaign_dir / "low-01", camp / "good")
    shutil.copytree(campaign_dir / "low-01", camp / "short")
    (camp / "short" / "adc_data.bin").write_bytes(b"\0" * 100)  # less than one frame
    shutil.copytree(campaign_dir / "low-01", camp / "nocfg")
    (camp / "nocfg" / "radar.cfg").unlink()
    (camp / "nocfg" / "radar.mmwave.json").unlink()
    (camp / "empty").mkdir()
    (camp / "_ignored").mkdir()
    specs = cp.discover_campaign(camp)
    assert [s.name for s in specs] == ["empty", "good", "nocfg", "short"]
    checked = {c.spec.name: c for c in cp.check_runs(specs, METHODS)}
    assert checked["good"].ok and checked["good"].n_frames == FRAMES
    assert checked["good"].methods == METHODS
    assert "no adc_data.bin" in checked["empty"].problems[0]
    assert "no config" in checked["nocfg"].problems[0]
    assert not checked["short"].ok and "frame" in checked["short"].problems[0]


def test_csv_manifest_per_run_options(campaign_dir, tmp_path):
    (tmp_path / "m.csv").write_text(
        "# name,where,options\n"
        "name,directory,methods,peaks,phase.min_range_m,forward_axis,zupt,time_offset_s\n"
        f'007,{campaign_dir / "low-01"},phase;doppler,4,0.8,"0.87,0.5,0",yes,0.5\n'
        f"plain,{campaign_dir / 'mid-01'},,,,,,\n"
    )
    a, b = cp.read_manifest(tmp_path / "m.csv")
    assert a.name == "007" and a.methods == ("phase", "doppler")
    assert a.options == {"peaks": 4}
    assert a.method_options == {"phase": {"min_range_m": 0.8}}
    assert a.settings == {"forward_axis": "0.87,0.5,0", "zupt": True, "time_offset_s": 0.5}
    assert a.truth == campaign_dir / "low-01" / "vicon.csv"
    assert b.methods is None and b.options == {} and b.settings == {}
    (tmp_path / "bad.csv").write_text("name,directory,time_offset_s\nx,d,soon\n")
    with pytest.raises(cp.ConfigError, match="time_offset_s"):
        cp.read_manifest(tmp_path / "bad.csv")
    (tmp_path / "dup.toml").write_text('[[run]]\ncapture = "a/adc_data.bin"\n' * 2)
    with pytest.raises(cp.ConfigError, match="repeats"):
        cp.discover_campaign(tmp_path / "dup.toml")


def test_unknown_method_option_is_a_check_problem(campaign_dir):
    spec = cp.run_from_directory(campaign_dir / "low-01", options={"no_such_option": 3})
    c = cp.check_run(spec, ("phase",))
    assert not c.ok and "no_such_option" in c.problems[0]
    c = cp.check_run(cp.run_from_directory(campaign_dir / "low-01"), ("phase", "nope"))
    assert not c.ok and "nope" in c.problems[0]


def test_a_run_without_imu_leaves_the_imu_method_out(campaign_dir, tmp_path):
    shutil.copytree(campaign_dir / "low-01", tmp_path / "r")
    (tmp_path / "r" / "imu.csv").unlink()
    c = cp.check_run(cp.run_from_directory(tmp_path / "r"), METHODS)
    assert c.ok and c.methods == ("phase", "doppler", "doppler-interp")
    assert any("imu" in w for w in c.warnings)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--workers", "0"], "must be an integer >= 1"),
        (["--workers", "100000"], "<= 256"),
        (["--scheduler", "tcp://127.0.0.1:70000"], "port must be 1..65535"),
        (["--scheduler", "tcp://256.1.1.1:8786"], "is not an IPv4 address"),
        (["--scheduler", "nohostport"], "HOST:PORT"),
        (["--methods", "phase,phase"], "repeats"),
        (["--chunk-frames", "-3"], "must be an integer >= 1"),
        (["--overlap", "-1"], "must be an integer >= 0"),
        (["--bands", "0.3,0.1"], "increasing"),
    ],
)
def test_batch_options_are_checked(campaign_dir, tmp_path, capsys, argv, message):
    try:
        rc = main(["batch", str(campaign_dir), "--out", str(tmp_path / "o"), *argv])
    except SystemExit as exc:  # argparse
        rc = exc.code
    assert rc == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_batch_output_checks(campaign_dir, tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    assert main(["batch", str(campaign_dir), "--out", str(tmp_path / "file")]) == 2
    assert "not a directory" in capsys.readouterr().err
    assert main(["batch", str(campaign_dir), "--out", str(tmp_path / "no" / "o")]) == 2
    assert "parent directory does not exist" in capsys.readouterr().err
    assert main(["batch", str(campaign_dir), "--out", str(campaign_dir / "out")]) == 2
    assert "inside the campaign" in capsys.readouterr().err
    assert not (campaign_dir / "out").exists()
    assert main(["batch", str(tmp_path / "none"), "--out", str(tmp_path / "o")]) == 2
    assert "no such campaign" in capsys.readouterr().err


def test_batch_with_an_unreachable_scheduler_fails_cleanly(campaign_dir, tmp_path, capsys):
    import dask

    port = _free_port()
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        rc = main(["batch", str(campaign_dir), "--out", str(tmp_path / "o"), "-q",
                   "--scheduler", f"tcp://127.0.0.1:{port}"])  # fmt: skip
    assert rc == 2
    assert "cannot connect" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_batch_without_dask_says_how_to_install(campaign_dir, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask", None)
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    assert main(["batch", str(campaign_dir), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "pip install 'mmphase[batch]'" in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------- split runs
def test_plan_chunks_cover_every_frame_once():
    for n, size, ov in ((1, 5, 3), (10, 3, 2), (1000, 1000, 8), (1001, 1000, 8)):
        chunks = cp.plan_chunks(n, size, ov)
        kept = [f for a, b, _ in chunks for f in range(a, b)]
        assert kept == list(range(n))
        assert all(w == max(0, a - ov) for a, _, w in chunks)


@pytest.mark.slow
def test_split_run_equals_whole_run_within_tolerance(tmp_path):
    """Walker scene with 2 candidate peaks: the tracks matter. Without overlap a chunk that
    starts cold lets the walker win a frame; with the default overlap every chunk size
    gives the whole-run estimate."""
    from mmphase.sim import get_scenario, simulate

    simulate(get_scenario("walker"), tmp_path / "w", frames=30, seed=0)
    spec = dataclasses.replace(cp.run_from_directory(tmp_path / "w"), options={"peaks": 2})
    whole = cp.estimate_chunk(spec, ("phase",), 0, 30, 0)["rows"]["phase"]
    v = np.array([r["velocity_mps"] for r in whole])

    def split(size, overlap):
        parts = [cp.estimate_chunk(spec, ("phase",), *c) for c in cp.plan_chunks(30, size, overlap)]
        rows = cp._stitch(parts)["phase"]
        assert [r["frame"] for r in rows] == list(range(30))
        return np.array([r["velocity_mps"] for r in rows])

    cold = split(5, 0)
    assert np.nanmax(np.abs(cold - v)) > 0.1  # the check can fail: warm-up matters here
    for size in (3, 5):
        s = split(size, cp.DEFAULT_OVERLAP_FRAMES)
        assert np.array_equal(np.isfinite(s), np.isfinite(v))
        assert np.nanmax(np.abs(s - v)) <= cp.SPLIT_TOLERANCE_MPS


# ---------------------------------------------------------------- batch on a LocalCluster
def test_batch_outputs_are_the_by_hand_pipeline(campaign_dir, batch_out, tmp_path):
    """OUT/<run>/ holds what estimate + imu + evaluate give by hand: same files, same numbers."""
    run = campaign_dir / "mid-01"
    cfg = str(run / "radar.cfg")
    hand = tmp_path / "hand"
    hand.mkdir()
    for m in ("phase", "doppler", "doppler-interp"):
        assert (
            main(["estimate", str(run), "--method", m, "--out", str(hand / f"{m}.csv"), "-q"]) == 0
        )
    assert main(["imu", str(run / "imu.csv"), "--config", cfg, "--frames", str(FRAMES),
                 "--out", str(hand / "imu.csv")]) == 0  # fmt: skip
    est = [f"--estimate={hand / f'{m}.csv'}" for m in METHODS]
    assert main(["evaluate", *est, "--truth", str(run / "vicon.csv"), "--config", cfg,
                 "--out", str(hand / "eval"), "--no-figures"]) == 0  # fmt: skip
    got = batch_out / "mid-01"
    for m in METHODS:
        assert (got / "estimates" / f"{m}.csv").read_bytes() == (hand / f"{m}.csv").read_bytes()
    mine = json.loads((got / "metrics.json").read_text())
    ref = json.loads((hand / "eval" / "metrics.json").read_text())
    assert mine["time_offset_s"] == ref["time_offset_s"]
    for m in METHODS:
        assert _numbers(mine["estimates"][m]) == _numbers(ref["estimates"][m])
    assert (got / "per_frame.csv").read_text() == (hand / "eval" / "per_frame.csv").read_text()
    assert (got / "report.md").is_file() and (got / "run.json").is_file()
    # the truth, as `mmphase truth` aligned against the phase estimate writes it
    assert main(["truth", str(run / "vicon.csv"), "--config", cfg, "--estimate",
                 str(hand / "phase.csv"), "--out", str(hand / "truth.csv")]) == 0  # fmt: skip
    assert (got / "truth_aligned.csv").read_bytes() == (hand / "truth.csv").read_bytes()


def test_campaign_json_matches_per_run_metrics_and_pools_by_frames(batch_out):
    doc = json.loads((batch_out / "campaign.json").read_text())
    assert [r["name"] for r in doc["runs"]] == ["high-01", "low-01", "mid-01"]
    assert doc["n_failed"] == 0 and doc["methods"] == list(METHODS)
    for r in doc["runs"]:
        assert r["status"] == "ok" and r["error"] is None
        per_run = json.loads((batch_out / r["name"] / "metrics.json").read_text())["estimates"]
        assert r["metrics"] == per_run
        assert r["timings"]["estimate_s"] > 0
    for m in METHODS:
        runs = [r["metrics"][m] for r in doc["runs"]]
        n = sum(x["n_frames"] for x in runs)
        pooled = doc["pooled"][m]
        assert pooled["n_frames"] == n and pooled["n_runs"] == 3
        # frame-weighted: the pooled MAE is the n_frames-weighted mean of the runs' MAE
        weighted = sum(x["mae_mps"] * x["n_frames"] for x in runs) / n
        assert math.isclose(pooled["mae_mps"], weighted, rel_tol=0, abs_tol=2e-6)
        sq = sum(x["rmse_mps"] ** 2 * x["n_frames"] for x in runs) / n
        assert math.isclose(pooled["rmse_mps"], math.sqrt(sq), abs_tol=2e-6)
        bands = sum(pooled["bands"][b]["n_frames"] for b in ("low", "mid", "high"))
        assert bands == n
    # the phase method beats the paper's Doppler baseline over the campaign
    assert doc["pooled"]["phase"]["mae_mps"] < doc["pooled"]["doppler"]["mae_mps"] / 3
    assert "| phase | 3 |" in (batch_out / "campaign.md").read_text()


def test_campaign_report_figures(batch_out, tmp_path):
    from mmphase.pipeline.report import write_campaign

    out = tmp_path / "out"
    shutil.copytree(batch_out, out)
    runs = json.loads((out / "campaign.json").read_text())["runs"]
    result = write_campaign(runs, out, figures=True)
    md = (out / "campaign.md").read_text()
    for fig in ("error_boxplot.png", "mae_per_run.png", "error_vs_speed.png"):
        assert (out / "figures" / fig).stat().st_size > 1000
        assert f"figures/{fig}" in md
    assert result.pooled["phase"]["n_frames"] == sum(
        r["metrics"]["phase"]["n_frames"] for r in runs
    )


def test_finish_run_figures_change_no_number(campaign_dir, tmp_path):
    """A run's finishing task (in process, no Dask) with and without figures: the same
    metrics, the same tables; with figures one ``summary.png`` that the report shows."""
    from mmphase.pipeline.runs import discover_campaign

    spec = next(s for s in discover_campaign(campaign_dir) if s.name == "mid-01")
    methods = ("phase", "doppler")
    chunks = [cp.estimate_chunk(spec, methods, a, b, w) for a, b, w in cp.plan_chunks(FRAMES)]
    records = {}
    for figures in (False, True):
        opts = cp.CampaignOptions(figures=figures, progress=False).run_options()
        records[figures] = cp.finish_run(spec, methods, str(tmp_path / str(figures)), {}, opts,
                                         *chunks)  # fmt: skip
    for m in methods:
        assert _numbers(records[True]["metrics"][m]) == _numbers(records[False]["metrics"][m])
    off, on = tmp_path / "False" / "mid-01", tmp_path / "True" / "mid-01"
    for name in ("per_frame.csv", "truth_aligned.csv", "estimates/phase.csv"):
        assert (on / name).read_bytes() == (off / name).read_bytes()
    assert sorted(set(records[True]["outputs"]) - set(records[False]["outputs"])) == ["summary.png"]
    assert "](summary.png)" in (on / "report.md").read_text()
    assert "summary.png" not in (off / "report.md").read_text()


@pytest.mark.slow
def test_batch_with_figures_one_summary_per_run_and_the_same_numbers(
    campaign_dir, batch_out, tmp_path, scheduler
):
    """Figures on: each run draws one ``summary.png`` (in its worker) that its report shows,
    the campaign its own figures once; every number is the one of ``--no-figures``."""
    out = tmp_path / "out"
    assert main(["batch", str(campaign_dir), "--out", str(out), "--scheduler", scheduler,
                 "-q"]) == 0  # fmt: skip
    doc = json.loads((out / "campaign.json").read_text())
    ref = json.loads((batch_out / "campaign.json").read_text())
    assert doc["pooled"] == ref["pooled"]
    assert [r["name"] for r in doc["runs"]] == [r["name"] for r in ref["runs"]]
    for r, r_ref in zip(doc["runs"], ref["runs"], strict=True):
        assert r["metrics"].keys() == r_ref["metrics"].keys()
        for m in r["metrics"]:  # every number; "source" names the output directory
            assert _numbers(r["metrics"][m]) == _numbers(r_ref["metrics"][m])
        run = out / r["name"]
        assert (run / "summary.png").stat().st_size > 10_000
        assert not list(run.glob("error_*.png")) and not (run / "velocity_timeseries.png").exists()
        assert "](summary.png)" in (run / "report.md").read_text()
        assert "summary.png" in json.loads((run / "run.json").read_text())["outputs"]
    md = (out / "campaign.md").read_text()
    for fig in ("error_boxplot.png", "mae_per_run.png", "error_vs_speed.png"):
        assert f"figures/{fig}" in md and (out / "figures" / fig).is_file()


def test_resume_skips_complete_runs_redoes_changed_ones_and_force(
    campaign_dir, tmp_path, scheduler, capsys
):
    camp = tmp_path / "camp"
    shutil.copytree(campaign_dir, camp)
    out = tmp_path / "out"
    args = ["batch", str(camp), "--out", str(out), "--scheduler", scheduler, "-q",
            "--no-figures", "--methods", "phase,imu"]  # fmt: skip
    assert main(args) == 0
    stamp = {r: (out / r / "run.json").stat().st_mtime_ns for r in ("low-01", "mid-01", "high-01")}
    capsys.readouterr()
    t0 = time.perf_counter()
    assert main(args) == 0  # nothing to do: no client made
    assert time.perf_counter() - t0 < 10
    assert "3 resumed" in capsys.readouterr().err
    assert {r: (out / r / "run.json").stat().st_mtime_ns for r in stamp} == stamp
    # an input changes: only that run is redone
    imu = camp / "mid-01" / "imu.csv"
    imu.write_text(imu.read_text().replace("\n", "\n", 1) + "\n")
    assert main(args) == 0
    doc = json.loads((out / "campaign.json").read_text())
    skipped = {r["name"]: r["skipped"] for r in doc["runs"]}
    assert skipped == {"high-01": True, "low-01": True, "mid-01": False}
    assert (out / "low-01" / "run.json").stat().st_mtime_ns == stamp["low-01"]
    # an interrupted run's temporary directory is cleaned up on the next run
    (out / ".low-01.tmp-1-2").mkdir()
    assert main(args) == 0
    assert not (out / ".low-01.tmp-1-2").exists()
    # other methods and --force: every run redone
    assert main([*args[:-1], "phase", "--force"]) == 0
    assert not (out / "low-01" / "estimates" / "imu.csv").exists()
    doc = json.loads((out / "campaign.json").read_text())
    assert not any(r["skipped"] for r in doc["runs"])
    # an incomplete output (a file deleted) is redone
    (out / "high-01" / "per_frame.csv").unlink()
    assert main([*args[:-1], "phase"]) == 0
    doc = json.loads((out / "campaign.json").read_text())
    assert {r["name"]: r["skipped"] for r in doc["runs"]}["high-01"] is False
    assert not list(out.glob(".*"))  # no temporary directory left


def test_failures_are_isolated_and_set_the_exit_status(campaign_dir, tmp_path, scheduler, capsys):
    """A bad capture (found by the checks), a malformed truth file (fails in its task), a
    method that raises and a worker that dies fail their runs only."""
    camp = tmp_path / "camp"
    for name in ("good", "badcap", "badtruth", "raises", "dies"):
        shutil.copytree(campaign_dir / "low-01", camp / name)
    (camp / "badcap" / "adc_data.bin").write_bytes(b"\0" * 64)
    vicon = camp / "badtruth" / "vicon.csv"
    lines = vicon.read_text().splitlines()
    lines[8] = "x,y,z"  # a malformed row inside the data
    vicon.write_text("\n".join(lines) + "\n")
    manifest = tmp_path / "m.csv"
    manifest.write_text(
        "name,directory,methods\n"
        + "".join(f"{n},camp/{n},phase\n" for n in ("good", "badcap", "badtruth"))
        + "raises,camp/raises,phase;boom\n"
        + "dies,camp/dies,phase;crash\n"
    )
    out = tmp_path / "out"
    rc = main(["batch", str(manifest), "--out", str(out), "--scheduler", scheduler, "-q",
               "--no-figures", "--plugin", "boom=campaign_plugins:broken",
               "--plugin", "crash=campaign_plugins:crash"])  # fmt: skip
    assert rc == 1
    err = capsys.readouterr().err
    assert "run badcap: FAILED check" in err
    doc = json.loads((out / "campaign.json").read_text())
    runs = {r["name"]: r for r in doc["runs"]}
    assert runs["good"]["status"] == "ok" and runs["good"]["metrics"]["phase"]["n_frames"] > 0
    for name in ("badcap", "badtruth", "raises", "dies"):
        assert runs[name]["status"] == "failed", name
        assert runs[name]["metrics"] == {}
        assert not (out / name).exists()
    assert "vicon.csv" in runs["badtruth"]["error"]
    assert "broken method at frame 0" in runs["raises"]["error"]
    assert "worker died" in runs["dies"]["error"]
    assert doc["n_failed"] == 4 and doc["pooled"]["phase"]["n_runs"] == 1
    assert "## Failures" in (out / "campaign.md").read_text()


def test_manifest_toml_with_per_run_options(campaign_dir, tmp_path, scheduler):
    manifest = tmp_path / "campaign.toml"
    run = campaign_dir / "high-01"
    manifest.write_text(
        f"""
[defaults]
methods = ["phase", "doppler"]

[[run]]
name = "peaks2"
capture = "{run / "adc_data.bin"}"
config = "{run / "radar.cfg"}"
truth = "{run / "groundtruth.csv"}"
[run.options]
peaks = 2
[run.options.phase]
min_range_m = 0.8

[[run]]
name = "offset"
directory = "{run}"
methods = ["phase"]
time_offset_s = 0.25

[[run]]
name = "notruth"
capture = "{run / "adc_data.bin"}"
config = "{run / "radar.mmwave.json"}"
"""
    )
    specs = cp.discover_campaign(manifest, confine=False)  # the runs are elsewhere
    assert [s.name for s in specs] == ["peaks2", "offset", "notruth"]
    assert specs[0].options == {"peaks": 2}
    assert specs[0].method_options == {"phase": {"min_range_m": 0.8}}
    assert specs[1].settings["time_offset_s"] == 0.25
    out = tmp_path / "out"
    assert main(["batch", str(manifest), "--out", str(out), "--scheduler", scheduler, "-q",
                 "--no-confine", "--no-figures"]) == 0  # fmt: skip
    # the options reach the estimator: the same table as `estimate --peaks 2 --min-range 0.8`
    hand = tmp_path / "hand.csv"
    assert main(["estimate", str(run), "--peaks", "2", "--min-range", "0.8", "--out", str(hand),
                 "-q"]) == 0  # fmt: skip
    assert (out / "peaks2" / "estimates" / "phase.csv").read_bytes() == hand.read_bytes()
    doc = json.loads((out / "campaign.json").read_text())
    runs = {r["name"]: r for r in doc["runs"]}
    assert set(runs["peaks2"]["metrics"]) == {"phase", "doppler"}
    assert runs["peaks2"]["metrics"]["phase"]["time_offset_s"] == 0  # per-frame truth: none
    assert set(runs["offset"]["metrics"]) == {"phase"}
    assert runs["offset"]["metrics"]["phase"]["time_offset_s"] == 0.25
    assert runs["notruth"]["status"] == "ok" and runs["notruth"]["metrics"] == {}
    assert (out / "notruth" / "estimates" / "doppler.csv").is_file()
    assert doc["pooled"]["phase"]["n_runs"] == 2


def test_split_runs_in_batch_give_the_whole_run_metrics(
    campaign_dir, batch_out, tmp_path, scheduler
):
    out = tmp_path / "split"
    assert main(["batch", str(campaign_dir), "--out", str(out), "--scheduler", scheduler, "-q",
                 "--no-figures", "--chunk-frames", "3", "--overlap", "4"]) == 0  # fmt: skip
    for r in ("low-01", "mid-01", "high-01"):
        rec = json.loads((out / r / "run.json").read_text())
        assert rec["timings"]["chunks"] == 4
        split = json.loads((out / r / "metrics.json").read_text())["estimates"]
        whole = json.loads((batch_out / r / "metrics.json").read_text())["estimates"]
        for m in METHODS:
            assert split[m]["n_frames"] == whole[m]["n_frames"]
            assert abs(split[m]["mae_mps"] - whole[m]["mae_mps"]) <= cp.SPLIT_TOLERANCE_MPS


# ---------------------------------------------------------------- a real Dask cluster
def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=10)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            with __import__("contextlib").suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)


@pytest.mark.slow
def test_batch_on_a_real_dask_scheduler_and_worker(campaign_dir, tmp_path):
    """``dask scheduler`` and ``dask worker`` processes on 127.0.0.1, killed on every exit."""
    dask_bin = Path(sys.executable).with_name("dask")
    if not dask_bin.exists():
        pytest.skip("no dask command beside the interpreter")
    sched_file = tmp_path / "scheduler.json"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    procs: list[subprocess.Popen] = []
    try:
        procs.append(subprocess.Popen(
            [str(dask_bin), "scheduler", "--host", "127.0.0.1", "--port", "0",
             "--no-dashboard", "--scheduler-file", str(sched_file)],
            env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        ))  # fmt: skip
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        procs.append(subprocess.Popen(
            [str(dask_bin), "worker", "--scheduler-file", str(sched_file), "--nthreads", "1",
             "--nworkers", "2", "--no-dashboard", "--host", "127.0.0.1"],
            env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        ))  # fmt: skip
        from dask.distributed import Client

        with Client(address, timeout="30s") as c:
            c.wait_for_workers(2, timeout=60)
        out = tmp_path / "out"
        rc = main(["batch", str(campaign_dir), "--out", str(out), "--scheduler", address, "-q",
                   "--no-figures", "--methods", "phase,doppler"])  # fmt: skip
        assert rc == 0
        doc = json.loads((out / "campaign.json").read_text())
        assert all(r["status"] == "ok" for r in doc["runs"])
        pids = {w for r in doc["runs"] for w in r["timings"]["workers"]}
        assert os.getpid() not in pids
        for r in doc["runs"]:
            metrics = json.loads((out / r["name"] / "metrics.json").read_text())["estimates"]
            assert r["metrics"] == metrics
    finally:
        for p in reversed(procs):
            _stop(p)
    assert all(p.poll() is not None for p in procs)


# ---------------------------------------------------------------- the learned baseline
def test_learned_method_checks_its_options_and_the_extra(campaign_dir, tmp_path, monkeypatch):
    spec = cp.run_from_directory(campaign_dir / "low-01")
    bad = dataclasses.replace(
        spec, method_options={"learned": {"model": str(tmp_path / "nope.npz"), "peaks": 3}}
    )
    problems = "; ".join(cp.check_run(bad, ("phase", "learned")).problems)
    assert "unknown option(s) peaks" in problems and "nope.npz: learned model not found" in problems
    # a manifest's learned.model is relative to the manifest, like its other paths
    manifest = tmp_path / "m.csv"
    manifest.write_text(f"name,directory,learned.model\nr,{campaign_dir / 'low-01'},tuned.npz\n")
    (spec_m,) = cp.discover_campaign(manifest, confine=False)
    assert spec_m.method_options == {"learned": {"model": str(tmp_path / "tuned.npz")}}
    assert cp.check_run(spec_m, ("phase", "learned")).problems == [
        f"{tmp_path / 'tuned.npz'}: learned model not found"
    ]
    for name in ("jax", "equinox", "optax"):
        monkeypatch.setitem(sys.modules, name, None)  # import raises ImportError
    checked = cp.check_run(spec, ("phase", "learned"))
    assert not checked.ok and "pip install 'mmphase[learned]'" in checked.problems[0]


def test_batch_learned_without_the_extra_fails_up_front(campaign_dir, tmp_path, capsys,
                                                         monkeypatch):  # fmt: skip
    for name in ("jax", "equinox", "optax"):
        monkeypatch.setitem(sys.modules, name, None)
    out = tmp_path / "out"
    assert main(["batch", str(campaign_dir), "--out", str(out), "--methods", "phase,learned",
                 "-q"]) == 2  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'mmphase[learned]'" in err[0]
    assert not out.exists()


def _assert_same_float32_table(got: str, want: str) -> None:
    """The same CSV up to float32 arithmetic: the same header, row count and text cells,
    numbers within the golden file's tolerance (``tests/golden/commands.py``): the learned
    network runs in float32, and a Dask worker's XLA thread pool sums in another order than
    the test process's, which can flip the last digit of a 6-decimal cell."""
    a, b = got.splitlines(), want.splitlines()
    assert a[0] == b[0] and len(a) == len(b)
    for x, y in zip(a[1:], b[1:], strict=True):
        for u, v in zip(x.split(","), y.split(","), strict=True):
            try:
                fu, fv = float(u), float(v)
            except ValueError:
                assert u == v
                continue
            assert math.isclose(fu, fv, rel_tol=1e-5, abs_tol=2e-6), (u, v)


@pytest.mark.slow  # about 20 s: JAX start-up and compilation in the workers
def test_batch_with_the_learned_method(campaign_dir, tmp_path, scheduler):
    """``--methods ...,learned``: each run's learned table is the one ``mmphase estimate
    --method learned`` writes by hand (with the run's imu.csv, or radar-only without),
    scored and pooled beside the others; a run with only the learned method aligns to it."""
    pytest.importorskip("jax")
    camp = tmp_path / "camp"
    shutil.copytree(campaign_dir / "mid-01", camp / "mid-01")
    shutil.copytree(campaign_dir / "high-01", camp / "alone")
    (camp / "alone" / "imu.csv").unlink()
    manifest = tmp_path / "m.csv"
    manifest.write_text(
        "name,directory,methods\n"
        "mid-01,camp/mid-01,phase;doppler;doppler-interp;imu;learned\n"
        "alone,camp/alone,learned\n"
    )
    out = tmp_path / "out"
    assert main(["batch", str(manifest), "--out", str(out), "--scheduler", scheduler,
                 "-q"]) == 0  # fmt: skip
    # without an IMU log the velocity network alone is a whole estimate: status ok (the
    # ``ok-radar-only`` of milliego's IMU-less runs does not apply)
    for run, status in (("mid-01", "ok"), ("alone", "ok")):
        hand = tmp_path / f"{run}.csv"
        rec = camp / run
        assert main(["estimate", str(rec / "adc_data.bin"), "--config", str(rec / "radar.cfg"),
                     "--method", "learned", "--out", str(hand), "-q"]) == 0  # fmt: skip
        table = (out / run / "estimates" / "learned.csv").read_bytes()
        _assert_same_float32_table(table.decode(), hand.read_text())
        lines = table.decode().splitlines()
        col = lines[0].split(",").index("status")
        assert {line.split(",")[col] for line in lines[1:]} == {status}
    doc = json.loads((out / "campaign.json").read_text())
    runs = {r["name"]: r for r in doc["runs"]}
    assert runs["mid-01"]["methods"] == ["phase", "doppler", "doppler-interp", "imu", "learned"]
    on_disk = json.loads((out / "mid-01" / "metrics.json").read_text())
    assert _numbers(runs["mid-01"]["metrics"]["learned"]) == _numbers(
        on_disk["estimates"]["learned"]
    )
    assert on_disk["estimate"] == "phase"  # the alignment reference stays a frame method
    assert set(runs["alone"]["metrics"]) == {"learned"}
    pooled = doc["pooled"]["learned"]
    assert pooled["n_runs"] == 2 and pooled["n_frames"] == 2 * FRAMES
    # it has learned something: well under the error of answering 0 m/s
    from mmphase.truth.motion_capture import read_truth_csv

    speed = [read_truth_csv(camp / r / "groundtruth.csv").velocity_mps for r in runs]
    assert pooled["mae_mps"] < 0.5 * float(np.nanmean(np.abs(np.concatenate(speed))))
    assert "learned" in doc["methods"] and (out / "figures" / "error_boxplot.png").is_file()
    assert "| learned |" in (out / "campaign.md").read_text()


def test_a_task_announces_its_frames_to_the_kernel_choice(tmp_path, monkeypatch):
    """A batch task says how many frames it estimates (warm-up included) before its
    estimators are made, as ``mmphase estimate`` does: a worker given a long chunk takes
    the compiled kernels when they are installed and warm."""
    from mmphase.sim import get_scenario, simulate
    from mmphase.velocity import kernels

    simulate(get_scenario("default"), tmp_path / "d", frames=6, seed=0)
    spec = cp.run_from_directory(tmp_path / "d")
    seen = []
    monkeypatch.setattr(kernels, "expect_frames", seen.append)
    cp.estimate_chunk(spec, ("phase",), 2, 6, 1)
    assert seen == [5]
