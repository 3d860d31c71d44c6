"""The ``learned`` velocity network: cubes against physics, the network, training, save/load,
the IMU fusion against a broken network, the shipped model on fixed recordings, the CLI."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from mmphase.cli import main
from mmphase.errors import MmphaseError
from mmphase.learned.cube import CubeGrid, normalise_cube, range_doppler_azimuth
from mmphase.learned.fusion import FusionOptions, fuse_with_imu
from mmphase.sim import make_scenario, reflectors_at, synthesize_frames


@pytest.mark.parametrize(
    "waveform, range_m",
    # the far ones: the built-in scenes keep walls and posts at 15-24 m, the grid reaches 28 m
    [("demo", 4.2), ("2tx-128", 4.2), ("3tx-64loops", 4.2), ("paper", 20.0), ("2tx-128", 24.0)],
)
def test_cube_peak_is_at_the_radial_velocity_of_a_static_reflector(waveform, range_m):
    # one reflector straight ahead, the radar driving at 1.3 m/s: it approaches at 1.3 m/s
    s = make_scenario(
        waveform,
        reflectors_at([range_m], azimuths_deg=[0.0], reflectivity=5.0 * (range_m / 4.2) ** 2),
        speed=1.3,
        frames=1,
        snr_db=30,
    )
    grid = CubeGrid()
    db = range_doppler_azimuth(next(synthesize_frames(s, 1, seed=1)), s.config, grid)
    assert db.shape == grid.shape
    b, d, a = np.unravel_index(np.argmax(db), db.shape)
    step = 2 * grid.max_velocity_mps / grid.n_velocity
    assert abs(grid.velocity_mps[d] - (-1.3)) <= step  # v_r = -v cos(0)
    assert grid.range_edges_m[b] <= range_m < grid.range_edges_m[b + 1]
    assert abs(grid.azimuth_deg[a]) <= 2 * grid.max_azimuth_deg / grid.n_azimuth
    n = normalise_cube(db)
    assert n.max() == 1.0 and n.min() >= 0.0


def test_cube_velocity_follows_the_cosine_of_the_azimuth():
    # REP 103 azimuth is the simulator's with the sign flipped (simulator: right positive)
    s = make_scenario(
        "demo",
        reflectors_at([4.0], azimuths_deg=[-40.0], reflectivity=5.0),
        speed=1.5,
        frames=1,
        snr_db=30,
    )
    grid = CubeGrid()
    db = range_doppler_azimuth(next(synthesize_frames(s, 1, seed=1)), s.config, grid)
    _, d, a = np.unravel_index(np.argmax(db), db.shape)
    assert grid.azimuth_deg[a] > 20  # to the left
    step = 2 * grid.max_velocity_mps / grid.n_velocity
    assert abs(grid.velocity_mps[d] + 1.5 * math.cos(math.radians(40))) <= 1.5 * step


def test_cube_grid_checks_its_parameters():
    from mmphase.errors import ConfigError

    for bad in (
        {"n_velocity": 1},
        {"max_velocity_mps": 0.0},
        {"range_edges_m": (2.0, 1.0)},
        {"max_azimuth_deg": 95.0},
    ):
        with pytest.raises(ConfigError):
            CubeGrid(**bad)
    g = CubeGrid()
    assert CubeGrid.from_dict(json.loads(json.dumps(g.to_dict()))) == g


# ------------------------------------------------------------------ fusion (numpy only)
def _drifting_imu(n=80, dt=0.1, seed=0, walk=0.006, bias=0.004):
    """Times, truth and an IMU baseline whose error is a random walk plus a bias ramp (the
    shape and size of the simulator's IMU baseline errors: ~5-15 mm/s over a few s)."""
    t = np.arange(n) * dt
    truth = 0.6 + 0.4 * np.sin(t / 2)
    steps = np.random.default_rng(seed).normal(0, walk * np.sqrt(dt), n)
    steps[0] = 0.0
    return t, truth, truth + np.cumsum(steps) + bias * t


def _mae(v, truth):
    return float(np.mean(np.abs(v - truth)))


@pytest.mark.parametrize(
    "broken",
    ["constant", "random-confident", "sign-flipped", "nan"],
)
def test_fusion_with_a_broken_network_leaves_the_imu_unchanged(broken):
    t, truth, imu = _drifting_imu()
    rng = np.random.default_rng(3)
    net = {
        "constant": np.full_like(truth, 2.0),
        "random-confident": rng.uniform(-2, 2, truth.size),
        "sign-flipped": -truth,
        "nan": np.full_like(truth, np.nan),
    }[broken]
    sigma = np.full_like(truth, 0.005)  # it even claims to be precise
    fused = fuse_with_imu(t, imu, net, sigma)
    np.testing.assert_array_equal(fused.velocity_mps, imu)
    assert fused.max_correction_mps == 0.0 and not fused.accepted.any()
    if broken != "nan":
        assert not fused.network_consistent


def _biased(bias, truth, t, rng):
    noise = rng.normal(0, 0.01, truth.size)
    sigma = np.full_like(truth, 0.01)
    if bias.startswith("offset"):
        return truth + float(bias[6:]) + noise, sigma
    if bias.startswith("scale"):
        return float(bias[5:]) * truth + noise, sigma
    if bias == "overconfident":
        return truth + 5 * noise, sigma / 4  # 20x over-confident
    if bias == "noisy":
        return truth + 5 * noise, sigma * 5  # honest but worse than the IMU per frame
    return truth + noise + np.where(t > t[-1] / 2, 0.15, 0.0), sigma  # late offset


BIASES = ["offset+0.1", "offset-0.25", "scale0.8", "scale1.2", "overconfident", "noisy", "late"]


@pytest.mark.parametrize("bias", BIASES)
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_fusion_with_a_plausible_but_biased_network_is_no_worse_than_the_imu(bias, seed):
    """A network that looks right (smooth, near the truth) but is offset, mis-scaled,
    over-confident, noisy or offset from half way: fused never above the IMU's MAE."""
    t, truth, imu = _drifting_imu(seed=seed)
    net, sigma = _biased(bias, truth, t, np.random.default_rng(10 + seed))
    fused = fuse_with_imu(t, imu, net, sigma)
    assert _mae(fused.velocity_mps, truth) <= _mae(imu, truth) + 1e-12, fused
    if bias == "overconfident":
        assert fused.sigma_scale > 5  # the increments inflated it


def _wandering(seed, tau_s, amp, offset):
    """Times, truth, an IMU baseline whose error settles near 8 mm/s, and a network whose
    error wanders smoothly (first-order Gauss-Markov, correlation time ``tau_s``, standard
    deviation ``amp``, plus ``offset``) with an honest sigma ``amp``: frame to frame it
    changes by about 1 mm/s, far less than its sigma (the shape of the shipped network's
    error on ``multipath``)."""
    t = np.arange(100) * 0.1
    truth = 0.6 + 0.4 * np.sin(t / 2)
    rng = np.random.default_rng(seed)
    imu = truth + 0.008 * (1 - np.exp(-t)) + np.cumsum(rng.normal(0, 0.001 * np.sqrt(0.1), t.size))
    a = np.exp(-0.1 / tau_s)
    c = np.zeros(t.size)
    c[0] = rng.normal(0, amp)
    for k in range(1, t.size):
        c[k] = a * c[k - 1] + rng.normal(0, amp * np.sqrt(1 - a * a))
    net = truth + offset + c + rng.normal(0, 0.0015, t.size)
    return t, truth, imu, net, np.full_like(truth, amp)


WANDERING = [(3.0, 0.012, 0.0), (5.0, 0.015, -0.025), (1.0, 0.012, 0.0), (2.0, 0.02, 0.03)]


@pytest.mark.parametrize("tau_s, amp, offset", WANDERING)
def test_fusion_with_a_smoothly_wandering_network_is_no_worse_than_the_imu(tau_s, amp, offset):
    """The error the one-frame changes cannot see: the network's smooth error state takes
    it. Without that state (``network_error_time_s=0``, the white-noise model) the same
    networks raise the fused MAE above the IMU's (the worst draw of each case: by 14-164 %)."""
    excess = {}
    for tau_option in (1.0, 0.0):
        o = FusionOptions(network_error_time_s=tau_option)
        ratios = []
        for seed in range(12):
            t, truth, imu, net, sigma = _wandering(seed, tau_s, amp, offset)
            fused = fuse_with_imu(t, imu, net, sigma, o)
            ratios.append(_mae(fused.velocity_mps, truth) / _mae(imu, truth))
        excess[tau_option] = max(ratios) - 1.0
    assert excess[1.0] <= 1e-12, excess
    assert excess[0.0] > 0.1, excess  # the failure the state removes


def test_fusion_with_an_offset_or_scaled_network_is_kept_and_never_hurts():
    """Offset and gain are the network's, estimated and thrown away: the network is not
    rejected for them, and its bias does not reach the output."""
    gains = []
    for seed in range(4):
        t, truth, imu = _drifting_imu(seed=seed)
        for bias in ("offset+0.1", "scale0.8"):
            net, sigma = _biased(bias, truth, t, np.random.default_rng(20 + seed))
            fused = fuse_with_imu(t, imu, net, sigma)
            assert fused.network_consistent
            gains.append(_mae(fused.velocity_mps, truth) / _mae(imu, truth))
    # measured 0.998: with the 2-sigma shrinkage little of a 3-s drift is resolved here
    assert max(gains) <= 1.0 + 1e-12, gains


def test_fusion_with_a_good_network_removes_the_imu_drift():
    ratios = []
    for seed in range(4):
        t, truth, imu = _drifting_imu(seed=seed)
        net = truth + np.random.default_rng(30 + seed).normal(0, 0.01, truth.size)
        fused = fuse_with_imu(t, imu, net, np.full_like(truth, 0.01))
        assert fused.network_consistent and fused.accepted.mean() > 0.9  # a 3-sigma gate
        assert 0.6 < fused.sigma_scale < 1.5  # an honest sigma is kept
        ratios.append(_mae(fused.velocity_mps, truth) / _mae(imu, truth))
    assert np.mean(ratios) < 0.95, ratios  # measured 0.87 (shrunk by 2 sigma, bounded)


def test_fusion_never_leaves_the_imu_envelope_and_leaves_spikes_out():
    t, truth, imu = _drifting_imu(n=200)
    o = FusionOptions()
    net = truth + np.random.default_rng(7).normal(0, 0.01, truth.size)
    net[7:150:7] += 3.0  # aliased frames, claiming precision
    net += np.where(t > 15, 0.05 * (t - 15), 0.0)  # then a smooth error, like a drift
    fused = fuse_with_imu(t, imu, net, np.full_like(truth, 0.01), o)
    env = o.envelope_sigma * np.hypot(o.initial_sigma_mps, o.walk_mps_per_sqrt_s * np.sqrt(t))
    assert np.all(np.abs(fused.velocity_mps - imu) <= env + 1e-9)
    assert fused.max_correction_mps <= env.max() + 1e-9
    assert not fused.accepted[7:150:7].any()  # the spikes are left out


def test_fusion_without_enough_informative_frames_is_the_imu():
    t, truth, imu = _drifting_imu()
    sigma = np.full_like(truth, 0.5)  # above max_sigma_mps: the network says it does not know
    sigma[:5] = 0.02
    fused = fuse_with_imu(t, imu, truth, sigma)
    np.testing.assert_array_equal(fused.velocity_mps, imu)
    imu2 = imu.copy()
    imu2[-10:] = np.nan  # frames the IMU does not cover: the network passes through
    fused = fuse_with_imu(t, imu2, truth, np.full_like(truth, 0.02))
    np.testing.assert_array_equal(fused.velocity_mps[-10:], truth[-10:])


def test_fusion_options_check_their_range():
    from mmphase.errors import ConfigError

    for bad in (
        {"gate_sigma": 0},
        {"walk_mps_per_sqrt_s": float("nan")},
        {"walk_mps_per_sqrt_s": -0.1},
        {"min_frames": 3},
        {"max_gain_error": 1.0},
        {"max_sigma_scale": 0.5},
        {"shrink_sigma": -1.0},
        {"network_error_time_s": -1.0},
        {"network_error_time_s": float("inf")},
        {"max_reject_share": 1.0},
    ):
        with pytest.raises(ConfigError):
            FusionOptions(**bad)


# ------------------------------------------------------------------ the network (JAX)
jax = pytest.importorskip("jax")
pytest.importorskip("equinox")
pytest.importorskip("optax")


def _tiny_spec():
    from mmphase.learned.velnet import VelNetSpec

    grid = CubeGrid(range_edges_m=(0.3, 4.0, 9.0), n_velocity=16, max_velocity_mps=3.2, n_azimuth=4)
    return VelNetSpec(grid=grid.to_dict(), channels=(4, 4, 4, 4), hidden=8)


def _tiny_runs(n_runs=2, frames=8, seed=0):
    """Runs of tiny cubes whose peak sits at the truth's radial velocity (a learnable task)."""
    from mmphase.learned.samples import CubeRun

    spec = _tiny_spec()
    g = spec.cube_grid()
    rng = np.random.default_rng(seed)
    runs = []
    for k in range(n_runs):
        vx = rng.uniform(0.0, 2.0, frames).astype(np.float32)
        cubes = rng.uniform(0, 0.1, (frames, *g.shape)).astype(np.float32)
        for i, v in enumerate(vx):
            d = np.argmin(np.abs(g.velocity_mps + v))
            cubes[i, :, d, :] = 1.0
        runs.append(CubeRun(f"r{k}", cubes.astype(np.float16), vx, None, {"family": "t"}))
    return spec, runs


def test_forward_pass_and_loss_on_tiny_inputs():
    import jax.numpy as jnp

    from mmphase.learned.velnet import VelNet, gaussian_nll

    spec, runs = _tiny_runs(1, 4)
    model = VelNet(spec, key=jax.random.PRNGKey(0))
    out = jax.vmap(model)(jnp.asarray(runs[0].cubes, jnp.float32))
    assert out.shape == (4, 4) and bool(jnp.all(out[:, 2:] >= spec.min_sigma_mps))
    # the NLL against its closed form: 0.5 z^2 + log sigma, over the masked entries
    o = jnp.array([[1.0, 0.0, 0.5, 2.0]])
    loss = gaussian_nll(o, jnp.array([[2.0, 9.0]]), jnp.array([[1.0, 0.0]]))
    assert float(loss) == pytest.approx(0.5 * 4.0 + math.log(0.5), rel=1e-6)


@pytest.mark.slow
def test_a_few_training_steps_reduce_the_loss():
    from mmphase.learned.options import VelTrainOptions
    from mmphase.learned.velnet_train import score_runs, train_velnet

    spec, runs = _tiny_runs(4, 16, seed=1)
    opts = VelTrainOptions(epochs=4, batch=16, steps_per_epoch=15, learning_rate=1e-2)
    res = train_velnet(runs[:3], runs[3:], spec, opts, progress=False)
    losses = [h["train_loss"] for h in res.history]
    assert losses[-1] < losses[0]
    assert res.best["val_mae_mps"] < np.mean(np.abs(runs[3].vx - runs[3].vx.mean())) + 0.3
    assert score_runs(res.model, runs[3:])["val_mae_mps"] == pytest.approx(
        res.history[res.best_epoch - 1]["val_mae_mps"], rel=1e-5
    )


@pytest.mark.slow
def test_training_resumes_from_its_checkpoint(tmp_path, monkeypatch):
    import mmphase.learned.velnet_train as vt
    from mmphase.learned.options import VelTrainOptions

    spec, runs = _tiny_runs(3, 8, seed=2)
    opts = VelTrainOptions(epochs=2, batch=4, steps_per_epoch=3)
    full = vt.train_velnet(runs[:2], runs[2:], spec, opts, progress=False)
    ckpt = tmp_path / "m.ckpt"
    score = vt.score_runs
    calls = []

    def interrupted(model, val):  # the machine goes down during epoch 2's validation
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return score(model, val)

    monkeypatch.setattr(vt, "score_runs", interrupted)
    with pytest.raises(KeyboardInterrupt):
        vt.train_velnet(runs[:2], runs[2:], spec, opts, checkpoint=ckpt, progress=False)
    assert json.loads(ckpt.with_suffix(".json").read_text())["epoch"] == 1
    monkeypatch.setattr(vt, "score_runs", score)
    resumed = vt.train_velnet(runs[:2], runs[2:], spec, opts, checkpoint=ckpt, progress=False)
    assert [h["epoch"] for h in resumed.history] == [1, 2]
    a = vt.predict_cubes(full.model, runs[2].cubes)
    b = vt.predict_cubes(resumed.model, runs[2].cubes)
    assert np.allclose(a, b, atol=1e-6)  # the same as the uninterrupted training


def test_the_mirror_average_is_exactly_mirror_symmetric():
    """The answer to a mirrored cube is the answer with ``v_y`` negated (a network's own
    lateral bias cancels), and the sigma is the mixture of the two passes."""
    from mmphase.learned.velnet import VelNet
    from mmphase.learned.velnet_train import predict_cubes

    spec, runs = _tiny_runs(1, 4)
    net = VelNet(spec, key=jax.random.PRNGKey(6))
    cubes = runs[0].cubes
    a = predict_cubes(net, cubes)
    b = predict_cubes(net, cubes[..., ::-1].copy())
    np.testing.assert_allclose(b[:, 0], a[:, 0], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(b[:, 1], -a[:, 1], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(b[:, 2:], a[:, 2:], rtol=1e-6)
    one = predict_cubes(net, cubes, mirror_average=False)
    mirrored = predict_cubes(net, cubes[..., ::-1].copy(), mirror_average=False)
    assert np.abs(one[:, 1] + mirrored[:, 1]).max() > 1e-4  # one pass alone is not symmetric
    np.testing.assert_allclose(a[:, 0], (one[:, 0] + mirrored[:, 0]) / 2, rtol=1e-6)
    half = (one[:, 0] - mirrored[:, 0]) / 2
    want = np.sqrt((one[:, 2] ** 2 + mirrored[:, 2] ** 2) / 2 + half**2)
    np.testing.assert_allclose(a[:, 2], want, rtol=1e-5)


def test_sigma_scale_per_axis_and_a_single_one_round_trip(tmp_path):
    """Models calibrated per axis ``(v_x, v_y)`` and older ones with one factor both load
    and scale their sigmas as written."""
    from mmphase.learned.velnet import VelNet, load_velnet, save_velnet, with_sigma_scale
    from mmphase.learned.velnet_train import predict_cubes

    spec, runs = _tiny_runs(1, 4)
    base = VelNet(spec, key=jax.random.PRNGKey(5))
    ref = predict_cubes(base, runs[0].cubes, mirror_average=False)
    for scale, factors in ((0.5, (0.5, 0.5)), ((0.75, 0.25), (0.75, 0.25))):
        p = save_velnet(tmp_path / "m.npz", with_sigma_scale(base, scale), {})
        loaded, _ = load_velnet(p)
        assert loaded.spec.sigma_scale == scale
        got = predict_cubes(loaded, runs[0].cubes, mirror_average=False)
        np.testing.assert_array_equal(got[:, :2], ref[:, :2])
        np.testing.assert_allclose(got[:, 2:], ref[:, 2:] * np.array(factors), rtol=1e-6)


@pytest.mark.parametrize(
    "field, value",
    [
        ("sigma_scale", [0.5, 0.5, 0.5]),
        ("sigma_scale", -1.0),
        ("sigma_scale", "wide"),
        ("sigma_scale", [0.5, None]),
        ("min_sigma_mps", 0.0),
        ("channels", [4, 4, 4]),
        ("hidden", 2.5),
    ],
)
def test_a_model_whose_spec_a_forward_pass_cannot_use_is_refused(tmp_path, field, value):
    from mmphase.learned.velnet import VelNet, load_velnet, save_velnet

    spec, _ = _tiny_runs(1, 2)
    p = save_velnet(tmp_path / "m.npz", VelNet(spec, key=jax.random.PRNGKey(5)), {})
    with np.load(p, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    d = json.loads(str(arrays["__spec__"]))
    d[field] = value
    arrays["__spec__"] = np.array(json.dumps(d))
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(MmphaseError, match=rf"bad\.npz: cannot read the model: .*{field}"):
        load_velnet(tmp_path / "bad.npz")


def test_save_load_round_trip_and_non_finite_weights_refused(tmp_path):
    from mmphase.learned.velnet import VelNet, load_velnet, save_velnet
    from mmphase.learned.velnet_train import predict_cubes

    spec, runs = _tiny_runs(1, 4)
    model = VelNet(spec, key=jax.random.PRNGKey(5))
    p = save_velnet(tmp_path / "m.npz", model, {"name": "m"})
    loaded, card = load_velnet(p)
    assert card == {"name": "m"} and loaded.spec == spec
    assert np.array_equal(predict_cubes(model, runs[0].cubes), predict_cubes(loaded, runs[0].cubes))
    with np.load(p, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["p002"] = arrays["p002"].copy()
    arrays["p002"].flat[0] = np.nan
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(MmphaseError, match=r"bad\.npz: parameter .* non-finite"):
        load_velnet(tmp_path / "bad.npz")
    from mmphase.learned import DEFAULT_MODEL

    with pytest.raises(MmphaseError, match="use --method milliego"):
        load_velnet(DEFAULT_MODEL)


# ------------------------------------------------------------------ the shipped model
@pytest.fixture(scope="module")
def demo_recording(tmp_path_factory):
    """A fixed recording of a scene the model was not trained on: built-in ``default`` on
    its own waveform, seed 11."""
    from mmphase.sim import get_scenario, simulate

    d = tmp_path_factory.mktemp("velnet-rec")
    return d, simulate(get_scenario("default"), d, frames=30, seed=11)


def _column(path, name):
    from mmphase.io.tables import read_estimates

    return np.asarray(read_estimates(path)[name], dtype=float)


SHIPPED_MAE_BOUND_MPS = 0.0097
"""Bound of the shipped network's MAE (alone) on :func:`demo_recording`: measured 3.86 mm/s
(Doppler FFT 32.4, doppler-interp 4.7, IMU baseline 7.0, fused 7.0); 2.5x the measurement,
so a broken or much worse model fails. (The previous models measured 4.35, 8.0 and,
trained on 10,016 frames with a grid that stopped at 13 m, 29.1 here.)"""


@pytest.mark.slow
def test_shipped_network_and_fusion_on_a_fixed_recording(demo_recording, tmp_path):
    from mmphase.learned import VELNET_MODEL

    if not VELNET_MODEL.is_file():
        pytest.fail(f"the shipped model {VELNET_MODEL} is missing")
    d, res = demo_recording
    alone, fused, imu = tmp_path / "l.csv", tmp_path / "f.csv", tmp_path / "i.csv"
    assert (
        main(["estimate", str(d), "--method", "learned", "--no-imu", "--out", str(alone), "-q"])
        == 0
    )
    assert main(["estimate", str(d), "--method", "learned", "--out", str(fused), "-q"]) == 0
    assert (
        main(["imu", str(d / "imu.csv"), "--config", str(d / "radar.cfg"), "--out", str(imu)]) == 0
    )
    truth = res.velocity_mps
    mae = {
        k: float(np.mean(np.abs(_column(p, "velocity_mps") - truth)))
        for k, p in (("alone", alone), ("fused", fused), ("imu", imu))
    }
    assert mae["alone"] < SHIPPED_MAE_BOUND_MPS, mae
    assert mae["fused"] <= mae["imu"] + 1e-6, mae  # never worse than the IMU (CSV rounding)
    std = _column(alone, "velocity_std_mps")
    assert np.all(np.isfinite(std) & (std > 0))


OTHER_WAVEFORM_CASES = {
    # scenario: (seed, bound of the network's MAE alone, m/s; does it beat the Doppler FFT)
    "multipath": (13, 0.013, True),  # measured 5.07 mm/s; Doppler 16.2, IMU 4.37, fused 4.37
    # measured 17.83 mm/s, behind the Doppler FFT's 16.2 on these 30 frames (ahead of it on
    # the 60-frame turn runs of docs/learned.md: 15.2 against 22.4); IMU 12.9, fused 12.9
    "turn": (12, 0.045, False),
}
"""Fixed recordings on a waveform other than the training's main one (``2tx-128``, 2 TX, 255
loops; 30 frames): the shipped network's MAE bounds (2.5x the measurement) and whether it
beats the Doppler FFT there (the model of stop 28 did not on ``turn`` either: 18.7 mm/s;
the two before this one measured 11.05 and 6.7 on ``multipath``, 12.38 and 15.5 on
``turn``; this one with one network pass instead of the mirror average 8.48 and 13.36)."""


@pytest.mark.slow
@pytest.mark.parametrize("scenario", sorted(OTHER_WAVEFORM_CASES))
def test_shipped_network_on_another_waveform_within_bounds(scenario, tmp_path):
    """The issue's check: the shipped model on a recording of another waveform than its
    main one, against the Doppler and IMU baselines."""
    from mmphase.sim import get_scenario, get_waveform, simulate

    seed, bound, beats_doppler = OTHER_WAVEFORM_CASES[scenario]
    d = tmp_path / "rec"
    s = get_scenario(scenario).replace(config=get_waveform("2tx-128"))
    res = simulate(s, d, frames=30, seed=seed)
    files = {k: tmp_path / f"{k}.csv" for k in ("alone", "fused", "doppler", "imu")}
    for k, argv in (
        ("alone", ["--method", "learned", "--no-imu"]),
        ("fused", ["--method", "learned"]),
        ("doppler", ["--method", "doppler"]),
    ):
        assert main(["estimate", str(d), *argv, "--out", str(files[k]), "-q"]) == 0
    imu_argv = ["imu", str(d / "imu.csv"), "--config", str(d / "radar.cfg")]
    assert main([*imu_argv, "--out", str(files["imu"])]) == 0
    truth = res.velocity_mps
    mae = {k: float(np.mean(np.abs(_column(p, "velocity_mps") - truth))) for k, p in files.items()}
    assert mae["alone"] < bound, mae
    assert (mae["alone"] < mae["doppler"]) == beats_doppler, mae
    assert mae["fused"] <= mae["imu"] + 1e-6, mae  # never worse than the IMU (CSV rounding)


@pytest.mark.slow
def test_broken_network_fused_with_a_recordings_imu_is_no_worse_than_the_imu(
    demo_recording, tmp_path
):
    """A deliberately broken network (random weights) on a recording, fused with its IMU."""
    from mmphase.io.imu_csv import read_imu_csv
    from mmphase.learned.velnet import VelNet, save_velnet
    from mmphase.learned.velnet_infer import estimate_velnet, imu_baseline_per_frame
    from mmphase.radar.capture import open_capture
    from mmphase.radar.load import load_config

    d, res = demo_recording
    spec = _tiny_spec()
    broken = save_velnet(tmp_path / "broken.npz", VelNet(spec, key=jax.random.PRNGKey(9)), {})
    config = load_config(d / "radar.cfg")
    log = read_imu_csv(d / "imu.csv")
    with open_capture(d / "adc_data.bin", config) as cap:
        rows, info = estimate_velnet(cap, config, imu=log, model_path=broken)
    v = np.array([r["velocity_mps"] for r in rows])
    base = imu_baseline_per_frame(log, config, len(rows))
    truth = res.velocity_mps[: len(rows)]
    assert np.mean(np.abs(v - truth)) <= np.mean(np.abs(base - truth)) + 1e-9
    assert not info["network_consistent"]


def test_estimate_learned_options_are_checked(demo_recording, tmp_path, capsys):
    d, _ = demo_recording
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"PK\x03\x04junk")
    for argv in (
        ["--method", "phase", "--no-imu"],
        ["--method", "learned", "--no-imu", "--imu", str(d / "imu.csv")],
        ["--method", "learned", "--model", str(bad)],
    ):
        out = tmp_path / "e.csv"
        try:
            code = main(["estimate", str(d), *argv, "--out", str(out)])
        except SystemExit as exc:
            code = int(exc.code)
        assert code == 2 and not out.exists()
        assert len(capsys.readouterr().err.strip().splitlines()) == 1


@pytest.mark.slow
def test_sigma_calibration_puts_68_percent_within_one_sigma():
    from mmphase.learned.velnet import VelNet
    from mmphase.learned.velnet_campaign import calibrate
    from mmphase.learned.velnet_train import score_runs

    spec, runs = _tiny_runs(3, 16, seed=6)
    model = VelNet(spec, key=jax.random.PRNGKey(2))
    _, info = calibrate(model, runs)  # no lateral truth: the v_x factor for both axes
    assert info["sigma_scale"][0] == info["sigma_scale"][1] > 0
    rng = np.random.default_rng(3)
    runs = [
        dataclasses.replace(r, vy=rng.uniform(-0.4, 0.4, r.n_frames).astype(np.float32))
        for r in runs
    ]
    calibrated, info = calibrate(model, runs)
    assert min(info["sigma_scale"]) > 0 and calibrated.spec.sigma_scale == info["sigma_scale"]
    got = score_runs(calibrated, runs)
    # one factor per axis: each axis's share within one sigma is 68.3 % (quantiles of 48
    # frames)
    assert abs(got["val_within_1sigma"] - 0.683) < 0.05
    assert abs(got["val_vy_within_1sigma"] - 0.683) < 0.05
