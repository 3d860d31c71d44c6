"""The numba kernels (the ``fast`` extra) give the values of the numpy reference, and
the numpy path is what runs without numba (``MMPHASE_KERNELS``)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mmphase.errors import ConfigError
from mmphase.velocity import dsp, kernels

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"
SETTINGS = settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@pytest.fixture
def backend(monkeypatch):
    """``use(mode)`` sets ``MMPHASE_KERNELS`` to ``mode`` for the rest of the test."""

    def use(mode: str) -> str:
        monkeypatch.setenv(kernels.ENV_VAR, mode)
        kernels.reset()
        return kernels.backend()

    yield use
    kernels.reset()


@pytest.fixture
def numba_or_skip():
    pytest.importorskip("numba")


def both(backend, fn):
    """``fn()`` on the numpy path, then on the numba kernels."""
    assert backend("numpy") == "numpy"
    ref = fn()
    assert backend("numba") == "numba"
    return ref, fn()


def assert_close(ref, got, tol=1e-12):
    for r, g in zip(ref, got, strict=True):
        if r is None:
            assert g is None
            continue
        r, g = np.asarray(r), np.asarray(g)
        assert r.shape == g.shape
        np.testing.assert_allclose(g, r, rtol=tol, atol=tol)


def series(seed: int, n_loop: int, n_chan: int, k: int, noise: float):
    """Slow-time series of ``k`` reflectors of known steps on a TDM array of 3 slots."""
    rng = np.random.default_rng(seed)
    times = np.arange(n_loop)[:, None] + (np.arange(n_chan) % 3)[None, :] / 3.0
    steps = rng.uniform(-2.5, 2.5, k)
    amp = rng.normal(size=(1, n_chan, k)) + 1j * rng.normal(size=(1, n_chan, k))
    z = amp * np.exp(1j * steps[None, None, :] * times[:, :, None])
    z = z + noise * (rng.normal(size=z.shape) + 1j * rng.normal(size=z.shape))
    return z.astype(np.complex64), times, steps


# ------------------------------------------------------------------ the choice


def test_numpy_path_without_numba(backend, monkeypatch):
    monkeypatch.setitem(sys.modules, "numba", None)  # import numba raises ImportError
    monkeypatch.delitem(sys.modules, "mmphase.velocity.compiled", raising=False)
    assert backend("auto") == "numpy"
    assert kernels.compiled() is None
    assert "mmphase.velocity.compiled" not in sys.modules
    z, times, steps = series(0, 64, 12, 3, 0.01)
    got, _, _, _ = dsp.fit_phase_slope(z, times, steps + 0.05)
    np.testing.assert_allclose(got, steps, atol=2e-3)  # the true steps, numpy path
    # asking for numba without it is a user error, as is an unknown value
    monkeypatch.setenv(kernels.ENV_VAR, "numba")
    kernels.reset()
    with pytest.raises(ConfigError, match="numba does not import"):
        kernels.compiled()


def test_the_numpy_path_is_the_default_for_short_runs(backend, numba_or_skip):
    """numba's loading costs about 0.7 s a process, more than it saves on a short run:
    unset, a run that announced fewer than LONG_RUN_FRAMES frames (or none) gets numpy."""
    assert backend("") == "numpy"
    kernels.reset()
    kernels.expect_frames(kernels.LONG_RUN_FRAMES - 1)
    assert kernels.backend() == "numpy"
    assert backend("auto") == "numba"


def test_the_default_takes_warm_kernels_for_long_runs_and_streams(backend, monkeypatch):
    """A long run or a stream takes the compiled kernels when numba's cache holds them,
    never when they would have to be compiled first (15-30 s) or numba is missing."""
    monkeypatch.delenv(kernels.ENV_VAR, raising=False)
    fake = type(sys)("fake_compiled")
    monkeypatch.setattr(kernels.importlib, "import_module", lambda name: fake)
    monkeypatch.setattr(kernels.importlib.util, "find_spec", lambda name: object())
    for frames, warm, expected in (
        (kernels.LONG_RUN_FRAMES, True, fake),
        (None, True, fake),  # a live stream
        (kernels.LONG_RUN_FRAMES, False, None),  # compiled never: numpy
        (kernels.LONG_RUN_FRAMES - 1, True, None),
    ):
        monkeypatch.setattr(kernels, "cache_is_warm", lambda module, w=warm: w)
        kernels.reset()
        kernels.expect_frames(frames)
        assert kernels.compiled() is expected
    monkeypatch.setattr(kernels.importlib.util, "find_spec", lambda name: None)  # no numba
    kernels.reset()
    kernels.expect_frames(None)
    assert kernels.compiled() is None


def test_cache_check_reads_numba_cache_index_and_fails_closed(numba_or_skip):
    """An object that is not a numba function (another numba's internals) is cold; the
    real module's answer is a bool either way (its cache may be cold in CI)."""
    odd = type(sys)("odd")
    odd.fit_phase_slope = object()
    assert kernels.cache_is_warm(odd, ("fit_phase_slope",)) is False
    assert kernels.cache_is_warm(odd, ("missing",)) is False
    from mmphase.velocity import compiled

    assert kernels.cache_is_warm(compiled) in (True, False)


def test_estimate_announces_its_frames(backend, monkeypatch, tmp_path):
    """``mmphase estimate`` tells the kernel choice how many frames it will estimate."""
    from mmphase.cli import main
    from mmphase.radar.capture_writer import write_capture
    from mmphase.radar.config import example_config
    from mmphase.radar.config_writers import to_sdk_cfg

    cfg = example_config(loops_per_frame=16, num_frames=5)
    rng = np.random.default_rng(0)
    frames = [rng.integers(-100, 100, cfg.frame_values).astype(np.int16) for _ in range(5)]
    write_capture(tmp_path / "adc_data.bin", frames, cfg)
    (tmp_path / "radar.cfg").write_text(to_sdk_cfg(cfg))
    seen = []
    monkeypatch.setattr(kernels, "expect_frames", seen.append)
    backend("numpy")
    args = ["estimate", str(tmp_path), "--out", str(tmp_path / "e.csv"), "--quiet"]
    assert main([*args, "--start", "1"]) == 0
    assert main([*args, "--frames", "2"]) == 0
    assert seen == [4, 2]


def test_unknown_choice_is_a_config_error(backend):
    with pytest.raises(ConfigError, match="MMPHASE_KERNELS='fortran'"):
        backend("fortran")


def test_estimator_checks_the_choice_before_any_frame(backend, monkeypatch):
    from mmphase.radar.config import example_config
    from mmphase.velocity import make_estimator

    monkeypatch.setenv(kernels.ENV_VAR, "bogus")
    kernels.reset()
    with pytest.raises(ConfigError, match="expected one of auto, default, numba, numpy"):
        make_estimator(example_config(), "phase")


# ------------------------------------------------------- kernels against numpy


@SETTINGS
@given(
    seed=st.integers(0, 2**31),
    n_loop=st.integers(3, 70),
    n_chan=st.sampled_from([1, 4, 8, 12]),
    k=st.integers(1, 4),
    noise=st.sampled_from([0.0, 0.05, 0.5, 3.0]),
    with_phase=st.booleans(),
)
def test_phase_fit_kernel_agrees(
    numba_or_skip, backend, seed, n_loop, n_chan, k, noise, with_phase
):
    z, times, steps = series(seed, n_loop, n_chan, k, noise)
    step0 = steps + np.random.default_rng(seed).normal(0, 0.1, k)
    ref, got = both(backend, lambda: dsp.fit_phase_slope(z, times, step0, with_phase=with_phase))
    assert_close(ref, got)
    # and a single reflector (2-D input: scalar-shaped outputs)
    ref, got = both(backend, lambda: dsp.fit_phase_slope(z[..., 0], times, float(step0[0])))
    assert_close(ref, got)


@SETTINGS
@given(seed=st.integers(0, 2**31), m=st.integers(1, 9), k=st.integers(1, 5))
def test_step_candidates_kernel_agrees(numba_or_skip, backend, seed, m, k):
    z, times, steps = series(seed, 48, 12, k, 0.3)
    rng = np.random.default_rng(seed + 1)
    # the others outside the true step's main lobe (2 pi / 48 loops wide)
    away = rng.uniform(0.3, np.pi, (m, k)) * rng.choice([-1.0, 1.0], (m, k))
    cands = np.concatenate((steps[None, :], steps[None, :] + away))
    cands = rng.permuted(cands, axis=0)
    ref, got = both(backend, lambda: dsp.doppler_step_candidates(z, times, cands))
    np.testing.assert_array_equal(got, ref)
    np.testing.assert_array_equal(ref, steps)  # the true step has the most power


AWR1843_POSITIONS = np.array(
    [(x, 0.0) for x in range(8)] + [(x, 1.0) for x in range(2, 6)], dtype=float
)


@SETTINGS
@given(seed=st.integers(0, 2**31), k=st.integers(1, 6), noise=st.sampled_from([0.0, 0.2, 5.0]))
def test_angle_kernel_agrees(numba_or_skip, backend, seed, k, noise):
    rng = np.random.default_rng(seed)
    u = rng.uniform(-0.95, 0.95, k)
    w = rng.uniform(-0.3, 0.3, k) * np.sqrt(1 - u**2)
    x, zpos = AWR1843_POSITIONS[:, 0], AWR1843_POSITIONS[:, 1]
    a = np.exp(-1j * np.pi * (np.outer(x, u) + np.outer(zpos, w)))
    a = a + noise * (rng.normal(size=a.shape) + 1j * rng.normal(size=a.shape))
    est = dsp.AngleEstimator(AWR1843_POSITIONS)
    ref, got = both(backend, lambda: est.estimate_many(a))
    assert_close(ref, got)
    if noise == 0.0:  # the true directions (the phase of channel c is -pi (x_c u + z_c w))
        np.testing.assert_allclose(ref[0], u, atol=2e-3)
        np.testing.assert_allclose(ref[1], w, atol=2e-3)


@SETTINGS
@given(
    seed=st.integers(0, 2**31),
    n_dop=st.integers(1, 8),
    levels=st.sampled_from([3, 20, 10**6]),
    n=st.integers(1, 6),
    sep=st.integers(1, 4),
    thr=st.sampled_from([None, 1.0, 8.0]),
)
def test_range_doppler_maxima_kernel_agrees(
    numba_or_skip, backend, seed, n_dop, levels, n, sep, thr
):
    # few levels: many ties (the earlier cell wins), exactly as numpy decides
    p = np.random.default_rng(seed).integers(0, levels, (n_dop, 30)).astype(np.float32)
    ref, got = both(
        backend,
        lambda: dsp.range_doppler_maxima(p, n, lo=2, hi=27, min_separation=sep, threshold=thr),
    )
    for r, g in zip(ref, got, strict=True):
        np.testing.assert_array_equal(g, r)


def test_initial_steps_kernel_agrees(numba_or_skip, backend):
    from mmphase.radar.config import example_config
    from mmphase.velocity import make_estimator

    cfg = example_config()
    rng = np.random.default_rng(3)
    n_loop = cfg.loops_per_frame
    n_dop = 32
    for trial in range(20):
        z, _, _ = series(trial, n_loop, cfg.n_tx * cfg.n_rx, 4, 0.5)
        dop = rng.integers(0, n_dop, 4)

        def run(z=z, dop=dop):
            est = make_estimator(cfg, "phase")
            return est._initial_steps(z, dop, n_dop)

        ref, got = both(backend, run)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-15)


# ------------------------------------------------------ the benchmark's recordings


def run_recording(backend, tmp_path, waveform: str, motion: str):
    sys.path.insert(0, str(BENCH))
    try:
        import bench_estimate as be
    finally:
        sys.path.remove(str(BENCH))
    from mmphase.radar.capture import open_capture
    from mmphase.radar.load import load_config
    from mmphase.velocity import make_estimator

    adc, cfg_path = be.make_recording(tmp_path, 8, 8, waveform)
    out = {}
    with open_capture(adc, load_config(cfg_path)) as cap:
        for mode in ("numpy", "numba"):
            backend(mode)
            est = make_estimator(load_config(cfg_path), "phase", {"motion": motion})
            out[mode] = [est.process_raw(cap.raw_frame(i), i) for i in range(8)]
    return out["numpy"], out["numba"]


def assert_same_estimates(ref, got, fields, tol):
    n_refl = 0
    for r, g in zip(ref, got, strict=True):
        assert r.status == g.status
        assert len(r.reflectors) == len(g.reflectors)
        for f in fields:
            a, b = getattr(r, f), getattr(g, f)
            assert np.isnan(a) == np.isnan(b)
            if np.isfinite(a):
                assert abs(a - b) <= tol, (f, a, b)
        for x, y in zip(r.reflectors, g.reflectors, strict=True):
            n_refl += 1
            assert abs(x.radial_velocity_mps - y.radial_velocity_mps) <= tol
            assert abs(x.angle_deg - y.angle_deg) <= 1e-9
            assert abs(x.range_m - y.range_m) <= tol
    assert n_refl >= 8  # the run has reflectors to compare


@pytest.mark.parametrize("waveform", ["3tx-64loops", "2tx-128"])
def test_recordings_agree_forward(numba_or_skip, backend, tmp_path, waveform):
    ref, got = run_recording(backend, tmp_path, waveform, "forward")
    assert_same_estimates(ref, got, ("velocity_mps", "velocity_std_mps"), 1e-12)
    # the velocity is the simulated one (0.1 -> 0.4 m/s ramp)
    v = np.array([f.velocity_mps for f in got])
    assert np.all((v[np.isfinite(v)] > 0.05) & (v[np.isfinite(v)] < 0.45))


@pytest.mark.parametrize("motion", ["forward", "planar"])
def test_paper_recording_agrees(numba_or_skip, backend, tmp_path, motion):
    ref, got = run_recording(backend, tmp_path, "paper", motion)
    fields = ("velocity_mps", "velocity_std_mps") + (
        ("velocity_y_mps",) if motion != "forward" else ()
    )
    assert_same_estimates(ref, got, fields, 1e-12)


@SETTINGS
@given(
    seed=st.integers(0, 2**31),
    n_loop=st.integers(4, 70),
    k=st.integers(1, 4),
    noise=st.sampled_from([0.0, 0.1, 2.0]),
)
def test_origin_correction_kernel_agrees(numba_or_skip, backend, seed, n_loop, k, noise):
    from mmphase.velocity.measure import origin_step_correction

    z, times, steps = series(seed, n_loop, 12, k, noise)
    # a turning radar: each channel's phase drifts with its position
    x = np.r_[np.arange(8), 2 + np.arange(4)].astype(float)
    drift = np.random.default_rng(seed).normal(0, 0.01, k)
    z = (z * np.exp(-1j * np.pi * x[None, :, None] * drift * times[:, :, None])).astype(z.dtype)
    ref, got = both(backend, lambda: origin_step_correction(z, times, steps, x))
    assert_close(ref, got)


@SETTINGS
@given(
    seed=st.integers(0, 2**31),
    gap_deg=st.floats(2.0, 40.0),
    weaker=st.floats(0.2, 1.0),
    noise=st.sampled_from([0.0, 1e-3, 0.05]),
    raised_tx=st.booleans(),
)
def test_splitter_kernel_agrees(numba_or_skip, backend, seed, gap_deg, weaker, noise, raised_tx):
    """The compiled two-direction search reaches the numpy path's directions (within
    the polish's own stopping step) and so its amplitudes, residuals and CRB ratios."""
    from mmphase.radar.config import example_config
    from mmphase.velocity.split import DirectionSplitter

    cfg = example_config(chirp_tx_masks=(1, 2, 4) if raised_tx else (1, 4))
    sp = DirectionSplitter(cfg.virtual_positions.reshape(-1, 2))
    rng = np.random.default_rng(seed)
    mid = rng.uniform(-40, 40)
    u = np.sin(np.radians([mid - gap_deg / 2, mid + gap_deg / 2]))
    w = rng.uniform(-0.2, 0.2, 2) if sp.use_el else np.zeros(2)
    b = np.array([1.0, weaker * np.exp(1j * rng.uniform(0, 2 * np.pi))])
    a = sp.steering(u, w).T @ b
    a = a + noise * (rng.standard_normal(a.size) + 1j * rng.standard_normal(a.size))
    start = float(np.sin(np.radians(mid)))
    ref, got = both(backend, lambda: sp.fit(a, start, float(np.mean(w))))
    np.testing.assert_allclose(got.u, ref.u, atol=1e-6)
    np.testing.assert_allclose(got.w, ref.w, atol=1e-6)
    np.testing.assert_allclose(got.amplitude, ref.amplitude, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(got.residual_two, ref.residual_two, rtol=1e-4, atol=1e-9)
    assert got.residual_one == ref.residual_one
    # up to where it decides (the estimator splits at most 50): two directions that
    # cannot be told apart have ratios of 1e7 that move by 1e-4 with the last step
    cap = 1e3
    np.testing.assert_allclose(
        np.minimum(got.crb_ratio, cap), np.minimum(ref.crb_ratio, cap), rtol=1e-4
    )


def test_splitter_kernel_solves_nearly_parallel_steering_as_numpy(numba_or_skip):
    """The kernel's two-column least squares, closed form and (nearly parallel
    columns) ``lstsq``, and its small solve give numpy's values."""
    from mmphase.velocity import compiled_split, split

    rng = np.random.default_rng(5)
    x = np.arange(8.0)
    a = rng.standard_normal(8) + 1j * rng.standard_normal(8)
    for gap in (0.3, 1e-5):
        e = np.exp(-1j * np.pi * np.outer(x, [0.1, 0.1 + gap]))
        b_ref, g_ref = split._least_squares_2(e, a)
        b, g_inv, closed = compiled_split._least_squares_2(e, a, split.GRAM_MIN)
        assert closed == (g_ref is not None) == (gap > 1e-3)
        np.testing.assert_allclose(b, b_ref, rtol=1e-9)
        if closed:
            np.testing.assert_allclose(g_inv, g_ref, rtol=1e-12)
    m = rng.standard_normal((4, 4))
    rhs = rng.standard_normal(4)
    got, ok = compiled_split._solve(m, rhs)
    assert ok
    np.testing.assert_allclose(got, np.linalg.solve(m, rhs), rtol=1e-12)
    assert not compiled_split._solve(np.zeros((2, 2)), np.ones(2))[1]


def test_vector_estimator_loads_its_kernels_before_any_frame(numba_or_skip, backend, monkeypatch):
    """With the kernels, a planar estimator calls (so loads, or compiles) the vector
    fit's, its error terms', the origin correction's and the splitter's kernels when it
    is made: a first
    compile during a live stream would stall it and drop frames. The forward model and
    the numpy path call none up front."""
    from mmphase.radar.config import example_config
    from mmphase.velocity import make_estimator

    names = (
        "angle_sigma",
        "fit_covariance",
        "fit_vector",
        "origin_step_correction",
        "two_directions",
    )
    backend("numba")
    fast = kernels.compiled()
    calls: list[str] = []
    for name in names:
        fn = getattr(fast, name)
        monkeypatch.setattr(
            fast, name, lambda *a, _fn=fn, _name=name: (calls.append(_name), _fn(*a))[1]
        )
    fn = fast.fuse_forward
    monkeypatch.setattr(fast, "fuse_forward", lambda *a: (calls.append("fuse_forward"), fn(*a))[1])
    cfg = example_config(loops_per_frame=16)
    make_estimator(cfg, "phase", {"motion": "forward"})
    assert calls == ["fuse_forward"]
    calls.clear()
    est = make_estimator(cfg, "phase", {"motion": "planar"})
    assert sorted(set(calls)) == sorted(names) and est._splitter is not None
    calls.clear()
    backend("numpy")
    assert make_estimator(cfg, "phase", {"motion": "planar"})._splitter is None
    assert calls == []


@SETTINGS
@given(
    seed=st.integers(0, 2**31),
    k=st.integers(0, 12),
    dims=st.sampled_from([2, 3]),
    with_prev=st.booleans(),
    with_el_sigma=st.booleans(),
    movers=st.integers(0, 3),
)
def test_vector_fit_kernel_agrees(
    numba_or_skip, backend, seed, k, dims, with_prev, with_el_sigma, movers
):
    """The compiled consensus and least squares give the numpy fit: the same inliers and
    observability, velocities and covariances to rounding, on static scenes with movers,
    a previous velocity or none, returns that only vote, measured elevations or not."""
    from mmphase.velocity.motion import Returns, Votes, fit_velocity_vector, line_of_sight

    rng = np.random.default_rng(seed)
    az = rng.uniform(-70, 70, k)
    el = rng.uniform(-20, 20, k)
    v_true = rng.uniform(-0.5, 0.5, dims)
    vr = -line_of_sight(az, el, dims) @ v_true + rng.normal(0, 1e-3, k)
    vr[: min(movers, k)] += rng.uniform(0.2, 1.0, min(movers, k))
    returns = Returns(
        vr,
        rng.uniform(5e-4, 0.2, k),
        az,
        el,
        rng.uniform(1e-3, 0.05, k),
        rng.uniform(1e-3, 0.1, k) if with_el_sigma else None,
    )
    votes = Votes(rng.uniform(0, 1, k), rng.uniform(0, 1, k), rng.integers(1, 3, k), vr < 0.01)

    def fit():
        return fit_velocity_vector(
            returns,
            dims=dims,
            votes=votes,
            previous=v_true + 0.01 if with_prev else None,
            vote_only=rng.uniform(size=k) < 0.2 if k else None,
        )

    state = rng.bit_generator.state
    assert backend("numpy") == "numpy"
    ref = fit()
    rng.bit_generator.state = state
    assert backend("numba") == "numba"
    got = fit()
    assert np.array_equal(got.inlier, ref.inlier) and got.observable == ref.observable
    for name in ("velocity", "covariance", "sensitivity"):
        r, g = getattr(ref, name), getattr(got, name)
        if r is None:
            assert g is None
            continue
        np.testing.assert_allclose(g, r, rtol=1e-9, atol=1e-12)


def test_vector_kernels_leave_non_finite_inputs_to_the_numpy_path(numba_or_skip, backend):
    """A NaN error term gives the numpy path's NaN fit with the kernels on (their LAPACK
    calls would raise on it), and a NaN array vector the splitter's numpy behaviour (its
    least squares raises; the estimator never splits a cell of non-finite energy)."""
    from mmphase.radar.config import example_config
    from mmphase.velocity.motion import Returns, fit_velocity_vector
    from mmphase.velocity.split import DirectionSplitter

    az = np.array([-30.0, -10.0, 5.0, 20.0, 40.0])
    vr = -np.cos(np.radians(az)) * 0.3
    s_az = np.full(5, 1e-2)
    s_az[2] = np.nan
    returns = Returns(vr, np.full(5, 1e-3), az, np.zeros(5), s_az)
    sp = DirectionSplitter(example_config().virtual_positions.reshape(-1, 2))
    a = sp.steering(np.array([-0.2, 0.3]), np.zeros(2)).T @ np.array([1.0, 0.5])
    a[3] = np.nan
    ref, got = both(backend, lambda: fit_velocity_vector(returns))
    assert np.isnan(ref.velocity).all() and np.isnan(got.velocity).all()
    assert np.array_equal(ref.inlier, got.inlier)
    for mode in ("numpy", "numba"):
        backend(mode)
        with pytest.raises(np.linalg.LinAlgError, match="SVD did not converge"):
            sp.fit(a, 0.05)


@SETTINGS
@given(
    seed=st.integers(0, 2**31),
    k=st.integers(0, 16),
    n_chan=st.sampled_from([1, 4, 12, 16]),
    scaled=st.booleans(),
    reference=st.sampled_from([None, 0.97, 1.0, float("nan")]),
)
def test_angle_error_kernel_agrees(numba_or_skip, backend, seed, k, n_chan, scaled, reference):
    """The compiled angle errors are the numpy ones, value for value (NaN and infinite
    where they are: no aperture, a NaN angle), with and without a reference coherence,
    per-cell scales, NaN coherences, arrays of one row or one channel."""
    from mmphase.velocity.measure import AngleCells, angle_sigma

    rng = np.random.default_rng(seed)
    pos = np.stack([rng.integers(0, 8, n_chan), rng.integers(0, 2, n_chan)], 1).astype(float)
    a = (rng.standard_normal((n_chan, k)) + 1j * rng.standard_normal((n_chan, k))) * 10 ** (
        rng.uniform(-2, 2, k)
    )
    coh = rng.uniform(0.9, 1.0, k)
    coh[rng.random(k) < 0.2] = np.nan
    az, el = rng.uniform(-80, 80, k), rng.uniform(-40, 40, k)
    el[rng.random(k) < 0.1] = np.nan
    scales = (rng.uniform(1, 5, k), rng.uniform(1, 5, k)) if scaled else (None, None)
    cells = AngleCells(a, pos, float(rng.uniform(0, 1e-2)), 64, az, el, coh, *scales)
    ref, got = both(
        backend,
        lambda: angle_sigma(
            cells, u_floor=0.0015, incoherence_scale=1.3, reference_coherence=reference
        ),
    )
    for r, g in zip(ref, got, strict=True):
        np.testing.assert_array_equal(g, r)


@SETTINGS
@given(
    seed=st.integers(0, 2**31),
    k=st.integers(1, 16),
    dims=st.sampled_from([2, 3]),
    common=st.sampled_from([(0.0, 0.0), (0.0063, 0.0), (0.0, 0.01), (0.0063, 0.01)]),
)
def test_angle_covariance_kernel_agrees(numba_or_skip, backend, seed, k, dims, common):
    """The compiled covariance terms of a vector fit (the planar fit's elevation errors,
    the common elevation and azimuth offsets) give the numpy sums to rounding, with NaN
    elevations and infinite or NaN elevation errors among the cells."""
    from mmphase.velocity.motion import VectorFit, angle_covariances

    rng = np.random.default_rng(seed)
    a = rng.standard_normal((dims, dims))
    fit = VectorFit(
        rng.uniform(-1, 1, dims),
        a @ a.T * 1e-6,
        np.ones(k, bool),
        True,
        rng.standard_normal((dims, k)) * 0.1,
    )
    az, el = rng.uniform(-80, 80, k), rng.uniform(-40, 40, k)
    el[rng.random(k) < 0.1] = np.nan
    el_sigma = rng.uniform(0, 0.2, k)
    el_sigma[rng.random(k) < 0.1] = np.inf
    el_sigma[rng.random(k) < 0.1] = np.nan
    ref, got = both(backend, lambda: angle_covariances(fit, az, el, el_sigma, common))
    for r, g in zip(ref, got, strict=True):
        np.testing.assert_allclose(g, r, rtol=1e-12, atol=1e-12 * np.abs(r).max())
    if dims == 3:
        np.testing.assert_array_equal(got[0], fit.covariance)
    # each term adds a covariance: the sums only grow
    for more, less in ((got[0], fit.covariance), (got[1], got[0])):
        assert np.linalg.eigvalsh(more - less).min() >= -1e-12 * np.abs(more).max()


def test_finite_copy_is_nan_to_num():
    """``dsp.finite_copy`` gives ``np.nan_to_num``'s values and dtype in a new array."""
    rng = np.random.default_rng(3)
    for _ in range(500):
        x = rng.standard_normal(int(rng.integers(0, 9))).astype(
            rng.choice([np.float64, np.float32])
        )
        for bad in (np.nan, np.inf, -np.inf):
            x[rng.random(x.size) < 0.2] = bad
        for kw in ({}, {"nan": 1.0}, {"posinf": 0.0}):
            got = dsp.finite_copy(x, **kw)
            ref = np.nan_to_num(x, **kw)
            assert got is not x and got.dtype == ref.dtype
            np.testing.assert_array_equal(got, ref)


@SETTINGS
@given(
    seed=st.integers(0, 2**31),
    k=st.integers(1, 40),
    movers=st.integers(0, 6),
    with_prev=st.booleans(),
    duplicates=st.booleans(),
)
def test_forward_consensus_kernel_agrees(
    numba_or_skip, backend, seed, k, movers, with_prev, duplicates
):
    """The compiled forward consensus picks the numpy one's inliers and gives its
    velocity and error to rounding: static scenes with movers, exact ties (duplicated
    velocities), a previous velocity or none, more reflectors than the short median's
    64."""
    from mmphase.velocity.motion import Votes, fuse_velocities

    rng = np.random.default_rng(seed)
    v = 0.3 + rng.normal(0, 1e-3, k)
    m = min(movers, k)
    v[:m] += rng.uniform(-1, 1, m)
    if duplicates:
        v[rng.integers(0, k, k // 3)] = v[-1]
    if k > 30:
        v = np.tile(v, 2)
    n = v.size
    sig = 10 ** rng.uniform(-4, -1, n)
    votes = Votes(rng.uniform(0, 1, n), rng.uniform(0, 1, n), rng.integers(1, 3, n), sig > 0.05)
    prev = 0.3 + rng.normal(0, 0.05) if with_prev else None
    ref, got = both(backend, lambda: fuse_velocities(v, sig, votes=votes, previous=prev))
    assert np.array_equal(got[2], ref[2])
    np.testing.assert_allclose(got[:2], ref[:2], rtol=1e-13)


@pytest.mark.filterwarnings("ignore:invalid value encountered")  # numpy's inf * 0
@SETTINGS
@given(seed=st.integers(0, 2**31), k=st.integers(1, 12), odd=st.booleans())
def test_vote_weights_kernel_agrees(numba_or_skip, backend, seed, k, odd):
    """The compiled consensus weights are the numpy ones bit for bit: reflectors that
    share a vote (adjacent bins, same radial velocity and direction), an articulated
    mover beside a static return, azimuth gaps at the thresholds, and (``odd``) NaN and
    infinite values among the velocities, errors, cosines and coherences."""
    from types import SimpleNamespace

    from mmphase.radar.config import example_config
    from mmphase.velocity import make_estimator

    rng = np.random.default_rng(seed)
    vr = np.round(rng.normal(-0.3, 0.2, k), 2)  # repeated values: shared votes
    cos = rng.uniform(0.3, 1.0, k)
    m = SimpleNamespace(
        vr=vr,
        vr_sig=10 ** rng.uniform(-4, -1.5, k),
        cos=cos,
        v=-vr / cos,
        coh=rng.uniform(-0.1, 1.1, k),
        az0=rng.choice([-20.0, -15.0, -9.5, -5.0, 0.0, 0.0, 5.0, 5.5, 15.0, 20.5], k),
        ranges=np.round(rng.uniform(1, 3, k), 1),
        cells=SimpleNamespace(fbins=np.round(rng.uniform(20, 30, k))),
    )
    if odd:
        for name, bad in (("v", np.nan), ("vr_sig", np.inf), ("cos", np.nan), ("coh", np.nan)):
            getattr(m, name)[rng.integers(0, k)] = bad
        m.v[rng.integers(0, k)] = -np.inf
        m.vr_sig[rng.integers(0, k)] = np.nan
        m.vr[rng.integers(0, k)] = rng.choice([np.inf, np.nan])
    cfg = example_config(rx_mask=0b1111, chirp_tx_masks=(1, 4), loops_per_frame=16)
    ref, got = both(backend, lambda: make_estimator(cfg, "phase")._votes(m))
    for r, g in zip(ref, got, strict=True):
        assert r.dtype == g.dtype
        np.testing.assert_array_equal(g, r)
    assert ref[1].max() >= 1 and np.all(ref[1] >= 1)


@pytest.mark.parametrize("window_kind", ["hann", "blackman", "rect"])
@pytest.mark.parametrize("remove_dc", [True, False])
def test_raw_dft_kernel_agrees(numba_or_skip, backend, window_kind, remove_dc):
    """The compiled coefficients of the raw-value DFT (built from the bins, without the
    complex DFT matrix) give the numpy path's per-chirp values at every fractional bin
    to float32 rounding (bit for bit but for numpy's pairwise sum of the mean, which
    takes another order on some sizes), on 2 and 3 TX slots in a TX order that is not
    the identity, one bin or several."""
    from mmphase.radar.capture_writer import encode_frame
    from mmphase.radar.config import example_config
    from mmphase.velocity.detect import FrontEnd

    rng = np.random.default_rng(7)
    for masks, n_samples, k in (((1, 4, 2), 64, 9), ((2, 1), 192, 1), ((1, 4, 2), 192, 5)):
        cfg = example_config(
            num_samples=n_samples, rx_mask=0b1111, chirp_tx_masks=masks, loops_per_frame=16
        )
        shape = cfg.cube_shape
        cube = rng.integers(-2000, 2000, shape) + 1j * rng.integers(-2000, 2000, shape)
        values = encode_frame(cube.astype(np.complex64), cfg)
        bins = rng.uniform(0.5, n_samples / 2 - 0.5, k)
        fe = FrontEnd(cfg, window_kind=window_kind, remove_dc=remove_dc)
        ref, got = both(backend, lambda fe=fe, values=values, bins=bins: fe.bins_raw(values, bins))
        assert got.dtype == ref.dtype and got.shape == ref.shape
        scale = np.abs(ref).max()
        assert np.abs(got - ref).max() <= 1e-6 * scale  # a float32 last bit of a coefficient
        if n_samples == 64:
            assert np.array_equal(got, ref)


@pytest.mark.parametrize("remove_dc", [True, False])
def test_profile_spectrum_kernel_agrees(numba_or_skip, backend, remove_dc):
    """The compiled input of the profile loops' range FFT (one gather of each raw value)
    gives the numpy path's range spectrum and range-Doppler map bit for bit, on sample
    counts that are and are not a power of two (numpy's complex mean multiplies by the
    count's reciprocal), 2 and 3 TX slots in a TX order that is not the identity."""
    from mmphase.radar.capture_writer import encode_frame
    from mmphase.radar.config import example_config
    from mmphase.velocity.detect import FrontEnd

    rng = np.random.default_rng(11)
    for masks, n_samples in (((1, 4, 2), 64), ((2, 1), 192), ((1, 4, 2), 192)):
        cfg = example_config(
            num_samples=n_samples, rx_mask=0b1111, chirp_tx_masks=masks, loops_per_frame=40
        )
        shape = cfg.cube_shape
        cube = rng.integers(-2000, 2000, shape) + 1j * rng.integers(-2000, 2000, shape)
        values = encode_frame(cube.astype(np.complex64), cfg)
        fe = FrontEnd(cfg, remove_dc=remove_dc, profile_loops=16)
        ref, got = both(backend, lambda fe=fe, values=values: fe._spectrum_raw(values).copy())
        assert np.array_equal(got, ref)
        ref, got = both(backend, lambda fe=fe, values=values: fe.detection_map_raw(values))
        assert np.array_equal(got, ref)
        assert np.array_equal(got, fe.detection_map(cube.astype(np.complex64)))


def test_median_is_numpy_median():
    """``dsp.median`` is ``np.median`` of every element: odd and even sizes, float16,
    float32, float64 and integers, 2-D slices, NaN anywhere."""
    rng = np.random.default_rng(4)
    for _ in range(400):
        shape = (int(rng.integers(1, 6)), int(rng.integers(1, 40)))
        dtype = rng.choice([np.float32, np.float64, np.int16])
        x = (rng.standard_normal(shape) * 100).astype(dtype)[:, 1:]
        if dtype != np.int16 and rng.random() < 0.2 and x.size:
            x[rng.integers(0, x.shape[0]), rng.integers(0, x.shape[1])] = np.nan
        ref = float(np.median(x)) if x.size else float("nan")
        got = dsp.median(x)
        assert got == ref or (np.isnan(got) and np.isnan(ref))
    # float16: numpy averages the middle pair in float32 (their float16 sum overflows)
    x = np.array([60000.0, 60000.0, 60000.0, 1.0], dtype=np.float16)
    assert dsp.median(x) == float(np.median(x)) == 60000.0


def test_kernels_take_only_full_columns(numba_or_skip, backend):
    """The kernels index without bounds checks: an input that is not a ``(k,)`` column (a
    scalar vote, which numpy broadcasts; a scalar error, on which the numpy fit raises; a
    scalar elevation of the angle errors) goes the numpy path's way, with the kernels on
    as off."""
    from mmphase.velocity.motion import Returns, Votes, fit_velocity_vector, fuse_velocities

    rng = np.random.default_rng(11)
    az = rng.uniform(-50, 50, 9)
    vr = -np.cos(np.radians(az)) * 0.3 + rng.normal(0, 1e-3, 9)
    v = -vr / np.cos(np.radians(az))
    ref, got = both(backend, lambda: fuse_velocities(v, np.full(9, 2e-3), votes=Votes(quality=0.9)))
    assert np.array_equal(got[2], ref[2]) and got[2].all()
    assert got[:2] == ref[:2] and abs(got[0] - 0.3) < 2e-3
    scalar_error = Returns(vr, 1e-3, az, np.zeros(9), np.full(9, 0.01))

    def outcome(votes):
        try:
            fit = fit_velocity_vector(scalar_error, votes=votes)
        except Exception as exc:  # the numpy path's own failure, whichever it is
            return type(exc).__name__
        return fit.velocity.round(12).tolist(), fit.inlier.tolist()

    for votes in (Votes(), Votes(quality=0.9)):
        ref, got = both(backend, lambda votes=votes: outcome(votes))
        assert got == ref
    from mmphase.velocity.measure import AngleCells, angle_sigma

    pos = np.stack([np.arange(8.0), np.zeros(8)], axis=1)
    vectors = np.exp(-1j * np.pi * np.outer(pos[:, 0], np.sin(np.radians(az))))
    scalar_el = AngleCells(vectors, pos, 1e-4, 64, az, 0.0, np.full(9, 0.99))
    ref, got = both(backend, lambda: angle_sigma(scalar_el, reference_coherence=0.999))
    for r, g in zip(ref, got, strict=True):
        np.testing.assert_array_equal(g, r)
