"""Array transforms of mmphase.velocity.dsp against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.fft
from hypothesis import given, settings
from hypothesis import strategies as st

from mmphase.velocity import dsp


@pytest.mark.parametrize("kind", dsp.WINDOWS)
def test_window_unit_mean_and_symmetric(kind):
    w = dsp.window(64, kind)
    assert w.dtype == np.float32
    assert w.mean() == pytest.approx(1.0, rel=1e-6)
    np.testing.assert_allclose(w, w[::-1], atol=1e-6)


def test_window_unknown_kind():
    with pytest.raises(ValueError, match="unknown window"):
        dsp.window(8, "kaiser")


def test_range_fft_peak_at_tone_bin_and_dc_removed():
    n = 128
    k = np.arange(n)
    x = np.exp(2j * np.pi * 17 * k / n) + 5.0  # tone + DC offset
    spec = dsp.range_fft(x[None, :].astype(np.complex64))
    prof = np.abs(spec[0])
    assert int(np.argmax(prof)) == 17
    assert prof[0] < 1e-3 * prof[17]  # DC removed


def test_dft_matrix_matches_fft_at_integer_bins_up_to_constant_phase():
    rng = np.random.default_rng(1)
    n = 64
    x = (rng.standard_normal((5, n)) + 1j * rng.standard_normal((5, n))).astype(np.complex64)
    bins = [3, 10, 40]
    m = dsp.dft_matrix(n, bins, remove_dc=False)
    got = dsp.dft_at_bins(x, m)
    ref = scipy.fft.fft(x * dsp.window(n), axis=-1)[:, bins]
    ratio = got / ref
    # same magnitude, a phase that depends only on the bin (the window-centre reference)
    np.testing.assert_allclose(np.abs(ratio), 1.0, rtol=1e-4)
    np.testing.assert_allclose(np.angle(ratio / ratio[0]), 0.0, atol=1e-4)
    expected = np.exp(1j * np.pi * np.asarray(bins) * (n - 1) / n)
    np.testing.assert_allclose(ratio[0], expected, atol=1e-4)


def test_dft_matrix_phase_is_the_phase_at_the_window_centre():
    # a tone at a fractional bin, evaluated at that bin, has its centre-sample phase
    n = 128
    f, phi = 20.37, 0.81
    t = np.arange(n) - (n - 1) / 2
    x = np.exp(1j * (2 * np.pi * f * t / n + phi)).astype(np.complex64)
    for b in (f, f - 0.4, f + 0.7):  # anywhere inside the main lobe
        z = dsp.dft_at_bins(x, dsp.dft_matrix(n, [b], remove_dc=True))[0]
        assert math.remainder(float(np.angle(z)) - phi, 2 * np.pi) == pytest.approx(0, abs=2e-3)


def test_local_maxima_strongest_first_with_gate_and_separation():
    p = np.zeros(50)
    p[[5, 12, 13, 30, 45]] = [9.0, 5.0, 4.0, 7.0, 8.0]
    got = dsp.local_maxima(p, 3, lo=8, hi=44, min_separation=2)
    assert got.tolist() == [30, 12]
    assert dsp.local_maxima(p, 10).tolist() == [5, 45, 30, 12]
    assert dsp.local_maxima(p, 10, threshold=7.5).tolist() == [5, 45]


def test_ca_cfar_detects_a_target_in_flat_noise():
    rng = np.random.default_rng(3)
    power = rng.exponential(1.0, 256)
    power[100] = 200.0
    det = dsp.ca_cfar(power, threshold_db=13)
    assert det[100]
    assert det.sum() <= 3


def test_refine_peak_gaussian():
    b = np.arange(40)
    centre = 17.3
    prof = np.exp(-0.5 * ((b - centre) / 2.0) ** 2)
    assert dsp.refine_peak(prof, 17) == pytest.approx(centre, abs=1e-9)


def test_unwrap_phase_centre_recovers_a_ramp_in_both_directions():
    t = np.arange(101)
    phase = 0.9 * np.pi * (t - 50) / 1.0 * 1.0 + 0.3  # steps of 0.9 pi
    z = np.exp(1j * phase)
    got = dsp.unwrap_phase(z)
    offset = got - phase
    np.testing.assert_allclose(offset - offset[0], 0, atol=1e-9)
    assert math.remainder(offset[0], 2 * np.pi) == pytest.approx(0, abs=1e-9)
    # the centre sample is in (-pi, pi]
    assert -np.pi < got[50] <= np.pi


def test_pulse_pair_step_does_not_depend_on_the_memory_layout():
    """The same values in loop-major and in reflector-major memory (what the raw-value
    DFT returns, a view) give the same bits: the sum runs in one order whatever the
    layout, so the first step, and the fit that starts from it, are the reference's.
    (A sum in memory order moved one reflector's radial velocity by 1.8e-8 m/s and its
    angle by 1.3e-6 deg on the ``diff-drive-turn`` scene against ``cda179c``.)"""
    rng = np.random.default_rng(3)
    for n_loop, n_chan, k in ((182, 12, 7), (64, 12, 5), (255, 8, 9), (33, 3, 1)):
        shape = (n_loop, n_chan, k)
        chan = np.exp(1j * rng.uniform(0, 2 * np.pi, (1, n_chan, k)))
        noise = 0.3 * (rng.standard_normal(shape) + 1j * rng.standard_normal(shape))
        z = (chan * np.exp(0.7j * np.arange(n_loop))[:, None, None] + noise).astype(np.complex64)
        reflector_major = np.moveaxis(np.ascontiguousarray(np.moveaxis(z, 2, 0)), 0, 2)
        assert np.array_equal(reflector_major, z)
        ref = dsp.coherent_phase_step(z)
        assert np.array_equal(dsp.coherent_phase_step(reflector_major), ref)
        np.testing.assert_allclose(ref, 0.7, atol=0.05)  # the step of the series


@settings(max_examples=30, deadline=None)
@given(st.floats(-0.92 * math.pi, 0.92 * math.pi), st.integers(0, 2**16))
def test_phase_slope_fit_recovers_any_unambiguous_step(step, seed):
    rng = np.random.default_rng(seed)
    n_loop, n_ch = 64, 6
    frac = np.repeat([0.0, 1 / 3, 2 / 3], 2)  # TDM offsets of three TX slots
    times = np.arange(n_loop)[:, None] + frac[None, :]
    chan = np.exp(1j * rng.uniform(0, 2 * np.pi, n_ch))
    z = chan[None, :] * np.exp(1j * step * times)
    z = z + 0.05 * (rng.standard_normal(z.shape) + 1j * rng.standard_normal(z.shape))
    s0 = dsp.coherent_phase_step(z)
    got, std, a, phase = dsp.fit_phase_slope(z, times, s0)
    assert got == pytest.approx(step, abs=5 * std + 1e-5)
    assert std < 2e-3
    # the channel vector is the TDM-compensated channel phase
    np.testing.assert_allclose(np.angle((a / a[0]) / (chan / chan[0])), 0.0, atol=0.05)
    assert phase.shape == (n_loop,)
    assert (phase[-1] - phase[0]) / (n_loop - 1) == pytest.approx(step, abs=0.01)


def test_phase_slope_fit_vectorised_over_reflectors():
    n_loop = 50
    times = np.repeat(np.arange(n_loop)[:, None], 4, axis=1).astype(float)
    steps = np.array([0.1, -2.5, 3.0])
    z = np.exp(1j * times[:, :, None] * steps[None, None, :])
    got, _std, a, phase = dsp.fit_phase_slope(z, times, dsp.coherent_phase_step(z))
    np.testing.assert_allclose(got, steps, atol=1e-9)
    assert a.shape == (4, 3) and phase.shape == (n_loop, 3)


def _steering(u, w, pos):
    return np.exp(-1j * np.pi * (pos[:, 0] * u + pos[:, 1] * w))


def _awr1843_positions(n_tx=3):
    tx = np.array([(0.0, 0.0), (2.0, 1.0), (4.0, 0.0)])[: n_tx if n_tx != 2 else 3]
    if n_tx == 2:
        tx = tx[[0, 2]]
    rx = np.array([(float(r), 0.0) for r in range(4)])
    return (tx[:, None, :] + rx[None, :, :]).reshape(-1, 2)


@pytest.mark.parametrize("az_deg", [-50.0, -20.0, 0.0, 15.0, 33.0])
def test_angle_of_arrival_azimuth_2tx(az_deg):
    pos = _awr1843_positions(2)
    u = math.sin(math.radians(az_deg))
    est = dsp.AngleEstimator(pos)
    got_u, got_w, cos_b = est.estimate(_steering(u, 0.0, pos) * np.exp(0.7j))
    assert got_u == pytest.approx(u, abs=1e-4)
    assert got_w == 0.0
    assert cos_b == pytest.approx(math.cos(math.radians(az_deg)), abs=1e-4)


def test_angle_of_arrival_with_elevation_3tx():
    pos = _awr1843_positions(3)
    az, el = math.radians(25.0), math.radians(8.0)
    u, w = math.sin(az) * math.cos(el), math.sin(el)
    got_u, got_w, cos_b = dsp.angle_of_arrival(_steering(u, w, pos), pos)
    assert got_u == pytest.approx(u, abs=1e-3)
    assert got_w == pytest.approx(w, abs=2e-3)
    assert cos_b == pytest.approx(math.cos(az) * math.cos(el), abs=1e-3)


@pytest.mark.parametrize("k", [0, 5, -7, 31, -32])
def test_doppler_peak_integer_bins_signed(k):
    n = 64
    t = np.arange(n)
    z = np.exp(2j * np.pi * k * t / n)[:, None] * np.ones((1, 3))
    spec = dsp.doppler_spectrum(z)
    assert dsp.doppler_peak(spec) == k


def test_doppler_interp_beats_peak_bin_between_bins():
    n = 128
    t = np.arange(n)
    f = 9.3
    z = np.exp(2j * np.pi * f * t / n)[:, None]
    plain = dsp.doppler_peak(dsp.doppler_spectrum(z, window_kind="rect"))
    interp = dsp.doppler_peak(dsp.doppler_spectrum(z, window_kind="hann"), interpolate=True)
    assert plain == 9
    assert abs(interp - f) < 0.05


@settings(max_examples=25, deadline=None)
@given(st.floats(-0.8, 0.8), st.floats(-0.4, 0.4), st.integers(0, 1000))
def test_closed_form_elevation_matches_the_grid_search(u, w, seed):
    pos = _awr1843_positions(3)
    rng = np.random.default_rng(seed)
    a = _steering(u, w, pos) * np.exp(1j * rng.uniform(0, 6.3))
    a = a + 0.02 * (rng.standard_normal(a.size) + 1j * rng.standard_normal(a.size))
    est = dsp.AngleEstimator(pos)
    assert est._two_levels
    fast = est.estimate(a)
    coh_fast = est.last_coherence
    est._two_levels = False
    slow = est.estimate(a)
    np.testing.assert_allclose(fast, slow, atol=3e-3)
    assert fast[0] == pytest.approx(u, abs=0.01) and fast[1] == pytest.approx(w, abs=0.02)
    assert 0.95 < coh_fast <= 1.0 + 1e-9


@pytest.mark.parametrize("n_tx", [2, 3])
def test_estimate_many_equals_estimate_per_column(n_tx):
    pos = _awr1843_positions(n_tx)
    rng = np.random.default_rng(5)
    cols = []
    for u, w in [(0.3, 0.1), (-0.55, -0.2), (0.0, 0.0), (0.9, 0.3), (-0.2, 0.05)]:
        a = _steering(u, w if n_tx == 3 else 0.0, pos) * np.exp(1j * rng.uniform(0, 6))
        cols.append(a + 0.05 * (rng.standard_normal(a.size) + 1j * rng.standard_normal(a.size)))
    est = dsp.AngleEstimator(pos)
    many = est.estimate_many(np.stack(cols, axis=1))
    for j, a in enumerate(cols):
        one = est.estimate(a)
        np.testing.assert_allclose([m[j] for m in many[:3]], one, atol=1e-9)
        assert many[3][j] == pytest.approx(est.last_coherence, abs=1e-9)


def test_range_doppler_map_finds_weak_static_beside_strong_mover():
    """A reflector 30 dB below a mover two range bins away is a maximum of the
    range-Doppler map (its own Doppler bin), not of the magnitude range profile."""
    rng = np.random.default_rng(3)
    n_loop, n_ch, n_s = 32, 8, 128
    loops = np.arange(n_loop)[:, None, None]
    s = np.arange(n_s)[None, None, :]
    strong = 300.0 * np.exp(2j * np.pi * (40.3 * s / n_s + 0.31 * loops))
    weak = 10.0 * np.exp(2j * np.pi * (43.0 * s / n_s - 0.05 * loops))
    noise = rng.normal(size=(n_loop, n_ch, n_s)) + 1j * rng.normal(size=(n_loop, n_ch, n_s))
    x = strong + weak + noise
    spec = dsp.range_fft(x)
    profile = dsp.range_profile(spec)
    assert 43 not in dsp.local_maxima(profile, 5, lo=2, hi=120).tolist()
    rd = dsp.range_doppler_power(spec, dsp.doppler_dft_matrix(n_loop))
    floor = np.median(rd.max(axis=0)[2:120])
    r, d = dsp.range_doppler_maxima(rd, 5, lo=2, hi=120, threshold=floor * 10**0.25)
    assert 43 in r.tolist()
    assert d[r.tolist().index(43)] == round(-0.05 * n_loop) % n_loop  # its Doppler bin
    # a point scatterer is rank one (array vector x slow-time series): no excess
    zk = (weak[..., 43:44] * 0 + 5.0 * np.exp(1j * 0.3 * loops[..., 0:1])).astype(complex)
    zk = zk + 0.1 * (rng.normal(size=zk.shape) + 1j * rng.normal(size=zk.shape))
    t = np.repeat(np.arange(n_loop)[:, None], n_ch, axis=1).astype(float)
    a = np.ones((n_ch, 1)) * 5.0
    ex = dsp.rank_one_excess(zk, t, np.array([0.3]), a, 0.02)
    assert ex[0] < 0.01
