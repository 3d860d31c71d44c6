"""The learned baselines' shared parts: heatmaps against geometry, IMU windows, the CLI."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from mmphase.cli import main
from mmphase.errors import MmphaseError
from mmphase.learned.heatmap import HeatmapGrid, normalise_heatmap, range_azimuth_heatmap
from mmphase.learned.imu_window import frame_centres_s, imu_windows
from mmphase.sim import make_scenario, reflectors_at, synthesize_frames


def _peaks(db: np.ndarray, grid: HeatmapGrid, n: int) -> list[tuple[float, float]]:
    """The ``n`` strongest local maxima of a heatmap as (range m, azimuth deg)."""
    from scipy.ndimage import maximum_filter

    start = round(0.5 / grid.range_step_m)  # leave the leakage cells out
    d = db[start:]
    is_max = (d == maximum_filter(d, size=(5, 5))) & (d > np.median(d) + 10)
    idx = np.argwhere(is_max)
    order = np.argsort(d[is_max])[::-1][:n]
    return [(grid.range_m[start + i], grid.azimuth_deg[j]) for i, j in idx[order]]


@pytest.mark.parametrize(
    ("waveform", "speed"), [("paper", 0.0), ("2tx-128", 0.0), ("paper", 2.0), ("demo", 1.5)]
)
def test_heatmap_peaks_at_closed_form_reflector_positions(waveform, speed):
    # simulator azimuth is positive to the right; the heatmap is REP 103 (positive left)
    ranges, az_right = [2.5, 5.2, 8.1], [-30.0, 10.0, 40.0]
    s = make_scenario(
        waveform,
        reflectors_at(ranges, azimuths_deg=az_right, reflectivity=[1.0, 3.0, 8.0]),
        speed=speed,
        frames=1,
        snr_db=30,
    )
    cube = next(synthesize_frames(s, 1, seed=2))
    grid = HeatmapGrid()
    db = range_azimuth_heatmap(cube, s.config, grid)
    assert db.shape == grid.shape
    found = _peaks(db, grid, 3)
    assert len(found) == 3
    step_az = 2 * grid.max_azimuth_deg / grid.n_azimuth
    # the reflectors move during the frame's chirps: allow the distance covered
    slack_m = speed * s.config.active_frame_time_s
    for r, az in zip(ranges, az_right, strict=True):
        near = [
            (fr, fa)
            for fr, fa in found
            if abs(fr - r) <= grid.range_step_m + slack_m and abs(fa - (-az)) <= 1.01 * step_az
        ]
        assert near, f"no peak near {r} m, {-az} deg (REP 103) in {found}"


def test_heatmap_tdm_compensation_matters_for_fast_motion():
    # at 4 m/s the paper waveform's TX slots are 1/3 loop apart: a phase of about
    # 2 pi f / 3 per slot that would tilt the virtual array's phase front
    s = make_scenario("paper", reflectors_at([6.0], azimuths_deg=[-20.0]), speed=4.0, frames=1)
    cube = next(synthesize_frames(s, 1, seed=0))
    grid = HeatmapGrid(n_azimuth=64)
    good = range_azimuth_heatmap(cube, s.config, grid)
    # the same cube with the TX slots' order scrambled in the config: wrong compensation
    bad_cfg = s.config.replace(chirp_tx_masks=(1, 2, 4))
    bad = range_azimuth_heatmap(cube, bad_cfg, grid)
    j_good = np.unravel_index(np.argmax(good[5:]), good[5:].shape)[1]
    j_bad = np.unravel_index(np.argmax(bad[5:]), bad[5:].shape)[1]
    assert abs(grid.azimuth_deg[j_good] - 20.0) <= 2.0
    assert abs(grid.azimuth_deg[j_bad] - 20.0) > abs(grid.azimuth_deg[j_good] - 20.0)


def test_heatmap_beyond_max_range_is_floor_and_checks_shape():
    s = make_scenario("demo", reflectors_at([3.0]), speed=0.0, frames=1)
    cube = next(synthesize_frames(s, 1, seed=0))
    grid = HeatmapGrid(n_range=200, range_step_m=0.1)  # 20 m > demo's 15 m reach
    db = range_azimuth_heatmap(cube, s.config, grid)
    far = grid.range_m > 0.95 * s.config.max_range_m
    assert far.any() and np.all(db[far] == db.min())
    with pytest.raises(MmphaseError):
        range_azimuth_heatmap(cube[:, :, :2], s.config, grid)
    with pytest.raises(MmphaseError):
        HeatmapGrid(range_step_m=float("nan"))
    n = normalise_heatmap(db, 40.0, reference_from=5)
    assert n.max() == 1.0 and n.min() >= 0.0


def test_imu_windows_are_the_samples_between_frames():
    from mmphase.velocity.imu import STANDARD_GRAVITY, ImuLog

    t = np.arange(-1.0, 3.0, 0.005)
    acc = np.zeros((t.size, 3))
    acc[:, 0] = t  # a_x equal to the time: the window shows where it is
    acc[:, 2] = STANDARD_GRAVITY
    log = ImuLog(t, acc, np.zeros((t.size, 3)))
    cfg = make_scenario("demo", frames=1).config
    times = frame_centres_s(cfg, 5)
    assert times[1] - times[0] == pytest.approx(cfg.frame_period_s)
    w = imu_windows(log, times, n_samples=8)
    assert w.shape == (5, 8, 6)
    for k in range(1, 5):
        assert w[k, -1, 0] == pytest.approx(times[k], abs=1e-6)  # ends at this frame
        assert w[k, 0, 0] == pytest.approx(times[k - 1] + cfg.frame_period_s / 8, abs=1e-6)
    assert np.allclose(w[..., 2], 0.0, atol=1e-5)  # gravity removed
    from mmphase.errors import DataError

    with pytest.raises(DataError):
        imu_windows(log, np.array([10.0, 10.1]))


# --------------------------------------------------------------------- the network
jax = pytest.importorskip("jax")


@pytest.fixture(scope="module")
def fixed_recording(tmp_path_factory):
    """A fixed simulated recording, not in the training set: the `default` scene, seed 5."""
    from mmphase.sim import get_scenario, simulate

    d = tmp_path_factory.mktemp("learned-rec")
    res = simulate(get_scenario("default"), d, frames=40, seed=5)
    return d, res


def test_missing_extra_gives_one_line_and_exit_2(fixed_recording, monkeypatch, capsys, tmp_path):
    from mmphase.learned import require_extra

    for name in ("jax", "equinox", "optax"):
        monkeypatch.setitem(sys.modules, name, None)  # import raises ImportError
    with pytest.raises(MmphaseError, match=r"pip install 'mmphase\[learned\]'"):
        require_extra()
    d, _ = fixed_recording
    code = main(["estimate", str(d), "--method", "learned", "--out", str(tmp_path / "e.csv")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and "mmphase[learned]" in err[-1] and not (tmp_path / "e.csv").exists()
    assert main(["learned", "train", str(d.parent), "--out", str(tmp_path / "m.npz")]) == 2
    assert "mmphase[learned]" in capsys.readouterr().err
    assert not (tmp_path / "m.npz").exists()


def test_heatmap_command_writes_numpy_and_png(fixed_recording, tmp_path, capsys):
    d, _res = fixed_recording
    out = tmp_path / "maps"
    assert main(["heatmap", str(d), "--out", str(out), "--frames", "4", "--png", "2", "-q"]) == 0
    with np.load(out / "heatmaps.npz") as z:
        assert z["heatmaps_db"].shape == (4, 128, 32)
        assert z["frame"].tolist() == [0, 1, 2, 3]
        assert z["azimuth_deg"][0] < 0 < z["azimuth_deg"][-1]
    assert sorted(p.name for p in out.glob("*.png")) == ["heatmap_00000.png", "heatmap_00003.png"]
    # bad options and outputs: one line, exit 2
    (tmp_path / "file").write_text("x")
    for argv in (
        ["--out", str(tmp_path / "file")],
        ["--out", str(tmp_path / "no" / "such")],
        ["--out", str(out), "--range-step", "0"],
        ["--out", str(out), "--png", "-1"],
        ["--out", str(out), "--max-azimuth", "nan"],
    ):
        assert _status(["heatmap", str(d), *argv]) == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1


def _status(argv: list[str]) -> int:
    """The exit status of a command line (argparse errors raise SystemExit)."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code)


def test_learned_train_rejects_bad_options(tmp_path, capsys):
    for argv in (
        ["--out", str(tmp_path / "m.txt")],
        ["--out", str(tmp_path / "m.npz"), "--epochs", "0"],
        ["--out", str(tmp_path / "m.npz"), "--lr", "inf"],
        ["--out", str(tmp_path / "m.npz"), "--val-fraction", "1"],
        ["--out", str(tmp_path / "m.npz"), "--init", str(tmp_path / "m.npz")],
        ["--out", str(tmp_path / "nodir" / "m.npz")],
        ["--out", str(tmp_path / "m.npz"), "--cache", str(tmp_path / "cubes")],  # in CAMPAIGN
        ["--out", str(tmp_path / "m.npz"), "--cache", str(tmp_path)],
        ["--out", str(tmp_path / "m.npz"), "--cache", "/tmp", "--arch", "milliego"],
        ["--out", str(tmp_path / "m.npz"), "--depth-range", "20"],  # milliego only
        ["--out", str(tmp_path / "m.npz"), "--arch", "milliego", "--depth-range", "0.5"],
        ["--out", str(tmp_path / "m.npz"), "--arch", "milliego", "--depth-range", "nan"],
    ):
        assert _status(["learned", "train", str(tmp_path), *argv]) == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1
    (tmp_path / "m.npz").write_bytes(b"")
    tune = ["--arch", "milliego", "--init", str(tmp_path / "m.npz"), "--depth-range", "20"]
    assert main(["learned", "train", str(tmp_path), "--out", str(tmp_path / "t.npz"), *tune]) == 2
    assert "a fine-tuned model keeps its --init model's" in capsys.readouterr().err
    (tmp_path / "m.npz").unlink()
    assert main(["learned", "train", str(tmp_path), "--out", str(tmp_path / "m.npz")]) == 2
    assert "no run directory" in capsys.readouterr().err


@pytest.mark.slow
def test_learned_train_command_end_to_end(tmp_path):
    """Train, then fine-tune, on a two-run simulated campaign (compiles the full model)."""
    import json

    from mmphase.sim import get_scenario, simulate

    camp = tmp_path / "camp"
    for k in range(2):
        simulate(get_scenario("default"), camp / f"run{k}", frames=20, seed=k)
    out = tmp_path / "m.npz"
    argv = [
        "learned",
        "train",
        str(camp),
        "--arch",
        "milliego",
        "--out",
        str(out),
        "--epochs",
        "2",
        "--steps-per-epoch",
        "2",
        "--seq-len",
        "2",
        "--batch",
        "2",
        "-q",
    ]
    assert main([*argv, "--depth-range", "20"]) == 0
    card = json.loads((tmp_path / "m.card.json").read_text())
    assert card["data"]["n_train_runs"] == 1 and card["data"]["n_val_runs"] == 1
    assert card["model"]["spec"]["depth"]["max_range_m"] == 20.0
    assert "--depth-range 20" in card["command"]
    assert len(card["history"]) == 2 and card["result"]["best_epoch"] in (1, 2)
    assert (tmp_path / "m.card.md").read_text().startswith("# Model card")
    assert (tmp_path / "m.loss.png").stat().st_size > 1000
    tuned = tmp_path / "t.npz"
    assert main([*argv[:5], "--out", str(tuned), "--init", str(out), *argv[7:]]) == 0
    assert json.loads((tmp_path / "t.card.json").read_text())["training"]["init"] == str(out)


def _tree(root):
    """Every file under ``root``: relative path -> bytes (an input's full state)."""
    files = sorted(p for p in root.rglob("*") if p.is_file())
    return {str(p.relative_to(root)): p.read_bytes() for p in files}


@pytest.mark.slow
@pytest.mark.parametrize(
    "arch, frames, cached, options",
    [
        # the velocity network: one cube file per run
        ("learned", 6, "cube", ["--batch", "4"]),
        # milliEgo: one point-cloud file per run (pairs 5 frames apart need 12 frames)
        ("milliego", 12, "points", ["--batch", "2", "--seq-len", "2"]),
    ],
)
def test_train_never_writes_into_its_campaign_and_caches_in_cache_dir(
    tmp_path, arch, frames, cached, options
):
    """``learned train --arch ARCH``: the input campaign byte-identical afterwards;
    ``--cache DIR`` holds one file of the run's inputs per run, which a later training reads
    (it trains with the runs' ADC files gone); without ``--cache`` the temporary cache is
    removed."""
    import tempfile

    from mmphase.sim import get_scenario, simulate

    camp = tmp_path / "camp"
    for k in range(3):
        simulate(get_scenario("default"), camp / f"run{k}", frames=frames, seed=k)
    before = _tree(camp)
    quick = ["--arch", arch, "--epochs", "1", "--steps-per-epoch", "1", *options, "-q"]
    temps = set(Path(tempfile.gettempdir()).glob("mmphase-cache-*"))
    assert main(["learned", "train", str(camp), "--out", str(tmp_path / "a.npz"), *quick]) == 0
    assert _tree(camp) == before
    assert set(Path(tempfile.gettempdir()).glob("mmphase-cache-*")) == temps  # cleaned up
    cache = tmp_path / "cache"
    argv = ["learned", "train", str(camp), "--cache", str(cache), *quick]
    assert main([*argv, "--out", str(tmp_path / "b.npz")]) == 0
    assert _tree(camp) == before
    assert len(list(cache.glob(f"run*-{cached}-*.npz"))) == 3
    for k in range(3):  # the cache alone now carries the inputs
        (camp / f"run{k}" / "adc_data.bin").rename(tmp_path / f"adc{k}.bin")
    assert main([*argv, "--out", str(tmp_path / "c.npz")]) == 0
    # without the cache there is nothing to train on: refused in one line
    assert main(["learned", "train", str(camp), "--out", str(tmp_path / "d.npz"), *quick]) == 2
