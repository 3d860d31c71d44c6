"""The milliEgo reproduction: TI-demo-like point clouds against the simulator's geometry, the
depth image's layout, relative poses against the truth, the network, its loss and training,
save/load, and the shipped model on a fixed recording."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mmphase.cli import main
from mmphase.errors import ConfigError, MmphaseError
from mmphase.learned.depth_image import DepthGrid, depth_cells, depth_image, overlay_images
from mmphase.learned.pointcloud import PointCloudOptions, point_cloud
from mmphase.sim import make_scenario, reflectors_at, synthesize_frames
from mmphase.sim.waveforms import for_board, get_waveform

TARGETS = ([4.0, 2.5, 6.5], [-20.0, 30.0, 5.0], [10.0, -5.0, 0.0])
"""Ranges (m), simulator azimuths (positive right), elevations (positive up)."""


def _polar(p: np.ndarray) -> tuple[float, float, float]:
    """Range, REP 103 azimuth (left positive) and elevation of a point, m and degrees."""
    r = float(np.linalg.norm(p[:3]))
    return r, math.degrees(math.atan2(p[1], p[0])), math.degrees(math.asin(p[2] / r))


@pytest.mark.parametrize(
    ("waveform", "board", "elevation"),
    [
        ("demo", "awr1843boost", True),  # TX2 one half wavelength up
        ("demo", "iwr6843isk", True),
        ("demo", "iwr6843aop", True),
        ("2tx-128", "awr1843boost", False),  # TX1 and TX3: no elevation
    ],
)
def test_point_cloud_finds_simulated_reflectors_within_a_bin(waveform, board, elevation):
    config = get_waveform(waveform)
    if board != config.board:
        config = for_board(config, board)
    ranges, az_right, els = TARGETS
    if not elevation:
        els = [0.0, 0.0, 0.0]
    speed = 0.5
    s = make_scenario(config, reflectors_at(ranges, az_right, els), speed=speed, frames=1)
    pts = point_cloud(next(synthesize_frames(s, 1, seed=1)), s.config)
    assert pts.shape[1] == 5 and pts.dtype == np.float32
    dv = s.config.velocity_resolution_mps
    for r, az, el in zip(ranges, az_right, els, strict=True):
        near = [p for p in pts if abs(_polar(p)[0] - r) <= 1.5 * s.config.range_resolution_m]
        assert near, f"no point near {r} m in {pts}"
        best = max(near, key=lambda p: p[4])
        _r, paz, pel = _polar(best)
        # one azimuth-FFT bin (2/64 in direction cosine) at this azimuth, in degrees
        bin_deg = math.degrees(2 / 64 / math.cos(math.radians(az)))
        assert abs(paz - (-az)) <= bin_deg, (paz, -az)  # REP 103: left positive
        if elevation:
            assert abs(pel - el) <= 2.5, (pel, el)
        else:
            assert pel == 0.0
        # a static reflector seen from a radar moving forward approaches: negative Doppler
        vr = -speed * math.cos(math.radians(az)) * math.cos(math.radians(el))
        assert abs(best[3] - vr) <= 1.01 * dv, (best[3], vr)
        assert best[4] > 15.0  # SNR above the CFAR threshold


def test_point_cloud_of_noise_is_nearly_empty_and_options_are_checked():
    s = make_scenario("demo", (), speed=0.0, frames=1)
    pts = point_cloud(next(synthesize_frames(s, 1, seed=0)), s.config)
    assert len(pts) <= 2  # CFAR at 15 dB over pure noise: false alarms are rare
    cube = next(synthesize_frames(make_scenario("demo", reflectors_at([3.0]), frames=1), 1))
    with pytest.raises(ConfigError):
        point_cloud(cube[:, :, :2], s.config)
    for bad in ({"threshold_db": math.nan}, {"angle_fft": 48}, {"range_train": 0}):
        with pytest.raises(ConfigError):
            PointCloudOptions(**bad)
    few = point_cloud(cube, s.config, PointCloudOptions(max_points=1))
    assert len(few) == 1


def test_depth_image_layout_is_the_authors():
    g = DepthGrid()
    assert g.cells == (16, 64) and g.shape == (64, 256)
    # a point 2 m ahead, at 10 deg to the left and 4 deg up
    az, el, r = math.radians(10.0), math.radians(4.0), 2.0
    p = np.array([[r * math.cos(az), r * math.sin(az), r * math.tan(el), 0, 20]], np.float32)
    cells = depth_cells(p, g)
    row, col = np.unravel_index(np.argmax(cells), cells.shape)
    # column trunc((az_right + 63) / 2): left of the radar is the image's left
    assert col == math.trunc((-10.0 + 63.0) / 2.0) and row == math.trunc(-4.0 / 2 + 7.5 + 1)
    assert cells[row, col] == pytest.approx((10.0 - r) / 10.0, abs=1e-6)  # near is bright
    assert np.count_nonzero(cells) == 1
    # the nearest of two points in a cell is kept; beyond the range or the view: dropped
    two = np.concatenate([p, p * 2.0, [[20.0, 0, 0, 0, 0]], [[1.0, -5.0, 0, 0, 0]]])
    assert np.count_nonzero(depth_cells(two, g)) == 1
    assert depth_cells(two, g).max() == pytest.approx(0.8, abs=1e-6)
    img = depth_image(p, g)
    assert img.shape == (64, 256) and img.max() <= cells.max() + 1e-6
    r4, c4 = np.unravel_index(np.argmax(img), img.shape)
    assert r4 // 4 == row and c4 // 4 == col  # the 4x enlargement keeps the place
    # three frames overlaid: frame 2 shows the points of frames 0..2, frame 3 not frame 0
    clouds = [p * (1 + 0.5 * k) for k in range(4)]
    over = overlay_images(clouds, g)
    assert over.shape == (4, 64, 256)
    c = [
        np.count_nonzero(depth_cells(np.concatenate(clouds[max(0, k - 2) : k + 1]), g))
        for k in range(4)
    ]
    assert c == [1, 1, 1, 1]  # same direction: one cell, the nearest point's value
    assert over[3].max() < over[2].max()  # frame 0's (nearest) point has left


@pytest.fixture(scope="module")
def turn_run(tmp_path_factory):
    """A short simulated turn (the built-in ``turn`` scene), 20 frames, seed 3."""
    from mmphase.sim import get_scenario, simulate

    d = tmp_path_factory.mktemp("milliego-turn")
    res = simulate(get_scenario("turn"), d, frames=20, seed=3)
    return d, res


def test_relative_poses_give_back_the_true_velocity(turn_run):
    from mmphase.learned.data import read_groundtruth
    from mmphase.learned.imu_window import frame_centres_s
    from mmphase.learned.milliego_data import pair_velocities, relative_poses
    from mmphase.radar.load import load_config

    d, res = turn_run
    config = load_config(d / "radar.cfg")
    centres = frame_centres_s(config, res.frames)
    poses = relative_poses(d / "groundtruth.tum", centres, 5)
    assert poses.shape == (res.frames - 5, 6)
    assert np.abs(poses[:, 5]).max() > 0.05  # the scene turns: yaw between pair frames
    vx, vy = pair_velocities(poses, 5, config.frame_period_s, res.frames)
    tx, ty = read_groundtruth(d / "groundtruth.csv")
    inner = slice(3, res.frames - 3)  # frames with pairs on both sides
    # a 5-frame mean of a smooth profile: a few mm/s from the instantaneous truth
    assert np.abs(vx[inner] - tx[inner]).max() < 0.02
    assert ty is not None and np.abs(vy[inner] - ty[inner]).max() < 0.02


# ------------------------------------------------------------------------ the network
jax = pytest.importorskip("jax")


def _tiny_spec():
    from mmphase.learned.model import ModelSpec

    return ModelSpec(
        channels=(2, 2, 2, 2, 2, 2, 2, 2, 4),
        visual_mask_hidden=2,
        imu_hidden=4,
        mask_hidden=4,
        lstm=8,
        imu_samples=6,
    )


def _tiny_batch(spec, n: int, length: int, seed: int):
    """Inputs whose target is a simple function of them (learnable)."""
    rng = np.random.default_rng(seed)
    rows, cols = spec.depth_grid().cells
    cells = rng.random((n, length, 2, rows, cols), dtype=np.float32)
    imu = rng.normal(size=(n, length, spec.imu_samples, spec.imu_channels)).astype(np.float32)
    target = np.zeros((n, length, 6), np.float32)
    target[..., 0] = 0.3 + 0.5 * imu[..., :, 0].mean(axis=-1)
    target[..., 5] = 0.1 * imu[..., :, 5].mean(axis=-1)
    return cells, imu, target


def test_forward_shapes_and_the_loss_is_the_authors():
    import equinox as eqx

    from mmphase.learned.model import MilliEgo
    from mmphase.learned.train import _loss

    spec = _tiny_spec()
    model = MilliEgo(spec, key=jax.random.PRNGKey(0))
    cells, imu, target = _tiny_batch(spec, 2, 3, seed=0)
    both = eqx.filter_jit(lambda m, c, u, t: (jax.vmap(m)(c, u), _loss(m, c, u, t, 0.001)))
    out, loss = both(model, cells, imu, target)  # one compilation
    out = np.asarray(out)
    assert out.shape == (2, 3, 6) and np.isfinite(out).all()
    want = np.mean((out[..., :3] - target[..., :3]) ** 2) + 0.001 * np.mean(
        (out[..., 3:] - target[..., 3:]) ** 2
    )
    assert float(loss) == pytest.approx(float(want), rel=1e-4)
    assert float(loss) > 0.0


@pytest.mark.slow
def test_a_few_training_steps_reduce_the_loss():
    import equinox as eqx
    import optax

    from mmphase.learned.model import MilliEgo
    from mmphase.learned.train import _make_step

    spec = _tiny_spec()
    batch = _tiny_batch(spec, 4, 2, seed=1)
    model = MilliEgo(spec, key=jax.random.PRNGKey(1))
    optimizer = optax.adam(3e-3)
    state = optimizer.init(eqx.filter(model, eqx.is_array))
    step = _make_step(optimizer, 0.001)
    losses = []
    for _ in range(20):
        model, state, loss = step(model, state, *batch)
        losses.append(float(loss))
    assert np.isfinite(losses).all()
    assert losses[-1] < 0.5 * losses[0], losses


def test_save_load_round_trip_and_refusals(tmp_path):
    from mmphase.learned.model import MilliEgo, load_model, save_model
    from mmphase.learned.train import predict_pairs

    spec = _tiny_spec()
    model = MilliEgo(spec, key=jax.random.PRNGKey(3))
    path = save_model(tmp_path / "m.npz", model, {"name": "m", "note": [1, 2]})
    loaded, card = load_model(path)
    assert card == {"name": "m", "note": [1, 2]} and loaded.spec == spec
    rows, cols = spec.depth_grid().cells
    rng = np.random.default_rng(0)
    cells = rng.random((12, rows, cols), dtype=np.float32)
    imu = rng.normal(size=(7, spec.imu_samples, spec.imu_channels)).astype(np.float32)
    a, b = predict_pairs(model, cells, imu), predict_pairs(loaded, cells, imu)
    assert a.shape == (7, 6) and np.array_equal(a, b)
    # every stream runs on its own: pair 5 (stream 0's second) depends on pair 0, not 1
    imu2 = imu.copy()
    imu2[1] += 1.0
    c = predict_pairs(model, cells, imu2)
    assert np.array_equal(c[5], a[5]) and not np.array_equal(c[6], a[6])
    old = tmp_path / "old.npz"
    np.savez(old, __format__=np.array("mmphase-milliego-1"))
    with pytest.raises(MmphaseError, match="retired milliEgo-style"):
        load_model(old)
    (tmp_path / "bad.npz").write_bytes(b"not a model")
    with pytest.raises(MmphaseError):
        load_model(tmp_path / "bad.npz")


def test_inference_runs_the_pose_lstms_over_the_training_window_only():
    """A pair is predicted as training saw it: from a zero LSTM state at most ``seq_len - 1``
    pairs earlier in its stream, whatever the recording's length (run whole, the state
    drifted over streams 10x the training's length: 2.9 m/s answered at 0.02 m/s)."""
    from mmphase.learned.infer import training_window
    from mmphase.learned.model import MilliEgo
    from mmphase.learned.train import _forward, predict_pairs

    spec = _tiny_spec()
    model = MilliEgo(spec, key=jax.random.PRNGKey(4))
    rows, cols = spec.depth_grid().cells
    rng = np.random.default_rng(1)
    cells = rng.random((45, rows, cols), dtype=np.float32)
    imu = rng.normal(size=(40, spec.imu_samples, spec.imu_channels)).astype(np.float32)
    a = predict_pairs(model, cells, imu, window=4)
    # pair 32 (stream 2, position 6): the window of pairs 17, 22, 27, 32, as in training
    pairs = np.array([17, 22, 27, 32])
    one = np.stack([cells[pairs], cells[pairs + 5]], axis=1)[None]
    want = np.asarray(_forward(model, jax.numpy.asarray(one), jax.numpy.asarray(imu[pairs][None])))
    np.testing.assert_allclose(a[32], want[0, -1], rtol=1e-5, atol=1e-6)
    # pair 12 (position 2): from its stream's start, its output after 3 pairs
    pairs = np.array([2, 7, 12, 17])
    one = np.stack([cells[pairs], cells[pairs + 5]], axis=1)[None]
    want = np.asarray(_forward(model, jax.numpy.asarray(one), jax.numpy.asarray(imu[pairs][None])))
    np.testing.assert_allclose(a[12], want[0, 2], rtol=1e-5, atol=1e-6)
    # a change of pair 0 reaches pairs 5, 10, 15 of its stream, not 20 and later
    imu2 = imu.copy()
    imu2[0] += 1.0
    b = predict_pairs(model, cells, imu2, window=4)
    assert not np.array_equal(a[15], b[15])
    assert np.array_equal(a[20:], b[20:]) and np.array_equal(a[1:5], b[1:5])
    whole = predict_pairs(model, cells, imu2)  # the old inference: the state carried on
    assert not np.array_equal(whole[35], predict_pairs(model, cells, imu)[35])
    assert training_window({"training": {"seq_len": 6}}) == 6 and training_window({}) == 4


def test_estimate_writes_vy_only_for_a_model_trained_with_lateral_truth(
    turn_run, tmp_path, capsys
):
    from mmphase.io.tables import read_estimates
    from mmphase.learned.model import MilliEgo, save_model

    d, res = turn_run
    model = MilliEgo(_tiny_spec(), key=jax.random.PRNGKey(1))
    for has_vy in (False, True):
        path = save_model(tmp_path / f"m{has_vy}.npz", model, {"data": {"has_vy": has_vy}})
        out = tmp_path / f"e{has_vy}.csv"
        argv = ["estimate", str(d), "--method", "milliego", "--model", str(path)]
        assert main([*argv, "--out", str(out), "-q"]) == 0
        t = read_estimates(out)
        assert t["frame"].tolist() == list(range(res.frames))
        assert ("velocity_y_mps" in out.read_text().splitlines()[0]) == has_vy
        assert np.isfinite(t["velocity_mps"]).all() and np.isnan(t["velocity_std_mps"]).all()
    # fewer frames than a pair needs: one line, exit 2, nothing written
    short = tmp_path / "short.csv"
    assert main([*argv, "--frames", "5", "--out", str(short), "-q"]) == 2
    assert not short.exists()
    capsys.readouterr()  # without -q and without an IMU log: still the error alone
    assert main([*argv, "--frames", "5", "--no-imu", "--out", str(short)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "a pair needs" in err[0], err


SHIPPED_MAE_BOUND_MPS = 0.31
"""The shipped model's forward MAE on the fixed turn below must stay under this: measured
0.250 m/s (it answers 0.55 m/s on average where the truth is 0.30: better than answering 0,
which scores 0.30, but not by much; the model is weak, docs/learned.md; the model before
scored 0.363). 1.25x the measurement: a retrained
model that does worse, or a broken input chain, fails."""


def test_shipped_model_error_on_a_fixed_recording_within_bound(turn_run, tmp_path):
    from mmphase.io.tables import read_estimates
    from mmphase.learned import DEFAULT_MODEL

    if not DEFAULT_MODEL.is_file():
        pytest.fail(f"the shipped model {DEFAULT_MODEL} is missing")
    d, res = turn_run
    out = tmp_path / "milliego.csv"
    assert main(["estimate", str(d), "--method", "milliego", "--out", str(out), "-q"]) == 0
    t = read_estimates(out)
    mae = float(np.mean(np.abs(t["velocity_mps"] - res.velocity_mps)))
    assert mae < SHIPPED_MAE_BOUND_MPS, f"shipped model MAE {mae:.3f} m/s"


def _tiny_runs(spec, n_runs: int, frames: int, seed: int):
    from mmphase.learned.milliego_data import EgoRun

    rng = np.random.default_rng(seed)
    rows, cols = spec.depth_grid().cells
    runs = []
    for k in range(n_runs):
        imu = rng.normal(size=(frames - spec.gap, spec.imu_samples, spec.imu_channels)).astype(
            np.float32
        )
        pose = np.zeros((frames - spec.gap, 6), np.float32)
        pose[:, 0] = 0.2 + 0.1 * imu[:, :, 0].mean(axis=1)
        cells = rng.random((frames, rows, cols), dtype=np.float32)
        v = np.full(frames, 0.2 / (spec.gap * 0.1), np.float32)
        info = {
            "frame_period_s": 0.1,
            "scenario": "tiny",
            "family": "tiny",
            "board": "b",
            "n_tx": 3,
            "num_samples": 64,
            "loops_per_frame": 8,
            "has_imu": True,
        }
        runs.append(EgoRun(f"r{k}", cells, imu, pose, v, np.zeros(frames, np.float32), info))
    return runs


@pytest.mark.slow
def test_training_resumes_from_its_checkpoint_as_if_never_stopped(tmp_path):
    from mmphase.learned.options import TrainOptions
    from mmphase.learned.train import train_model

    spec = _tiny_spec()
    runs = _tiny_runs(spec, 3, 16, seed=2)
    opts = TrainOptions(epochs=3, steps_per_epoch=3, seq_len=2, batch=2, learning_rate=3e-3)
    whole = train_model(runs[:2], runs[2:], spec, opts, progress=False)
    ckpt = tmp_path / "m.ckpt"
    part = train_model(
        runs[:2], runs[2:], spec, opts, progress=False, checkpoint=ckpt, time_limit_s=0.0
    )  # one epoch (every call trains one), then the limit
    assert len(part.history) == 1 and ckpt.is_file()
    rest = train_model(runs[:2], runs[2:], spec, opts, progress=False, checkpoint=ckpt)
    assert [h["train_loss"] for h in rest.history] == [h["train_loss"] for h in whole.history]
    assert rest.best_epoch == whole.best_epoch


def test_mirror_window_is_its_own_inverse_and_flips_the_lateral_axes():
    from mmphase.learned.train import mirror_window

    rng = np.random.default_rng(5)
    cells = rng.random((2, 2, 16, 64), dtype=np.float32)
    imu = rng.normal(size=(2, 20, 6)).astype(np.float32)
    pose = rng.normal(size=(2, 6)).astype(np.float32)
    c, u, t = mirror_window(cells, imu, pose)
    assert np.array_equal(c[..., 0], cells[..., 62]) and np.array_equal(c[..., 63], cells[..., 63])
    assert np.array_equal(t[:, [0, 2, 4]], pose[:, [0, 2, 4]])  # forward, up, pitch
    assert np.array_equal(t[:, [1, 3, 5]], -pose[:, [1, 3, 5]])  # left, roll, yaw
    assert np.array_equal(u[..., 1], -imu[..., 1]) and np.array_equal(u[..., 0], imu[..., 0])
    back = mirror_window(c, u, t)
    assert all(np.array_equal(a, b) for a, b in zip(back, (cells, imu, pose), strict=True))
