"""The FMCW synthesis against closed-form physics (no estimator of the project involved)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mmphase.radar.devices import SPEED_OF_LIGHT_MPS
from mmphase.sim import (
    Ghost,
    Motion,
    Noise,
    PlatformReturn,
    Reflector,
    SpeedProfile,
    Synthesizer,
    Vibration,
    Walker,
    get_waveform,
    make_scenario,
    reflectors_at,
)
from mmphase.sim.synth import quantize

C = SPEED_OF_LIGHT_MPS


def _peak_bin(x: np.ndarray, pad: int = 16) -> float:
    """Fractional peak bin of |FFT| of ``x`` (last axis), zero-padded, parabolic refine."""
    n = x.shape[-1]
    spec = np.abs(np.fft.fft(x, n * pad, axis=-1)) ** 2
    spec = spec.reshape(-1, n * pad).mean(axis=0)
    k = int(np.argmax(spec))
    a, b, c = np.log(spec[(k - 1) % len(spec)]), np.log(spec[k]), np.log(spec[(k + 1) % len(spec)])
    delta = 0.5 * (a - c) / (a - 2 * b + c)
    return (k + delta) / pad


def _static(config, reflectors, **kw):
    return make_scenario(config, reflectors, speed=0.0, snr_db=60.0, frames=1, **kw)


@pytest.mark.parametrize("waveform", ["paper", "demo", "2tx-128"])
@pytest.mark.parametrize("range_m", [1.37, 4.0, 8.61])
def test_range_fft_peak_at_beat_frequency_bin(waveform, range_m):
    cfg = get_waveform(waveform)
    cube = Synthesizer(_static(cfg, reflectors_at([range_m]))).clean_frame(0)
    expected = cfg.slope_hz_per_s * 2 * range_m / C * cfg.num_samples / cfg.sample_rate_hz
    assert _peak_bin(cube[:4, 0, 0]) == pytest.approx(expected, abs=0.02)
    # a positive beat frequency: swapping I and Q mirrors the peak to N - bin
    swapped = cube.imag + 1j * cube.real
    assert _peak_bin(swapped[:4, 0, 0]) == pytest.approx(cfg.num_samples - expected, abs=0.02)
    if expected < cfg.num_samples / 2 - 4:
        # near scenes put their energy in the lower half, as the real capture does
        spec = np.abs(np.fft.fft(cube, axis=-1)) ** 2
        n = cfg.num_samples
        assert spec[..., : n // 2].sum() > 100 * spec[..., n // 2 :].sum()


def _slow_time_step(cube: np.ndarray, tx: int = 0) -> float:
    """Mean phase step between consecutive loops at the strongest range bin, rad."""
    spec = np.fft.fft(cube, axis=-1)
    k = int(np.argmax(np.abs(spec).mean(axis=(0, 1, 2))))
    z = spec[:, tx, :, k]  # (loop, rx)
    return float(np.angle(np.sum(z[1:] * np.conj(z[:-1]))))


@pytest.mark.parametrize("speed", [0.03, 0.3, 0.6, -0.2])
def test_slow_time_phase_step_uses_centre_wavelength(speed):
    cfg = get_waveform("paper")
    s = make_scenario(cfg, reflectors_at([5.0]), speed=speed, snr_db=60.0, frames=1)
    cube = Synthesizer(s).clean_frame(0)
    step = _slow_time_step(cube)
    v_r = -speed  # approaching a reflector on boresight
    assert step == pytest.approx(
        4 * math.pi * v_r * cfg.chirp_repeat_s / cfg.wavelength_m, rel=1e-3
    )
    est_center = step * cfg.wavelength_m / (4 * math.pi * cfg.chirp_repeat_s)
    est_77 = step * (C / cfg.start_freq_hz) / (4 * math.pi * cfg.chirp_repeat_s)
    assert abs(est_center / v_r - 1) < 1e-3
    # the 77 GHz start-frequency wavelength is measurably off (~1.5 % for this waveform)
    assert abs(est_77 / v_r - 1) > 0.01


def test_tdm_slot_phase_from_motion():
    """TX slots are Tc apart: motion adds 4 pi v_r slot Tc / lambda to each slot."""
    cfg = get_waveform("paper")  # tx order TX0, TX2, TX1 -> slots of tx_indices (0, 2, 1)
    speed = 0.5
    s = make_scenario(cfg, reflectors_at([4.0]), speed=speed, snr_db=60.0, frames=1)
    spec = np.fft.fft(Synthesizer(s).clean_frame(0), axis=-1)
    k = int(np.argmax(np.abs(spec).mean(axis=(0, 1, 2))))
    z = spec[:, :, 0, k]  # (loop, tx); RX0; boresight -> no array phase in azimuth...
    # ...but TX1 is raised: boresight has zero elevation phase too
    for j, slot in enumerate(cfg.tx_slots):
        measured = np.angle(np.sum(z[:, j] * np.conj(z[:, 0])))
        expected = 4 * math.pi * (-speed) * (slot - cfg.tx_slots[0]) * cfg.chirp_period_s
        expected /= cfg.wavelength_m
        assert measured == pytest.approx(expected, abs=2e-3)


@pytest.mark.parametrize("azimuth_deg", [-35.0, -10.0, 0.0, 20.0, 40.0])
def test_azimuth_in_inter_rx_phase(azimuth_deg):
    cfg = get_waveform("paper")
    spec = np.fft.fft(Synthesizer(_static(cfg, reflectors_at([4.0], azimuth_deg))).clean_frame(0))
    k = int(np.argmax(np.abs(spec).mean(axis=(0, 1, 2))))
    z = spec[0, :, :, k]  # (tx, rx)
    tx0 = cfg.tx_indices.index(0)
    step = np.angle(np.sum(z[tx0, 1:] * np.conj(z[tx0, :-1])))
    assert step == pytest.approx(-math.pi * math.sin(math.radians(azimuth_deg)), abs=1e-3)
    # TX2 sits 4 half-wavelengths right of TX0: its RX0 continues the RX3 of TX0
    tx2 = cfg.tx_indices.index(2)
    step_tx = np.angle(z[tx2, 0] * np.conj(z[tx0, 0]))
    expected = -4 * math.pi * math.sin(math.radians(azimuth_deg))
    assert np.angle(np.exp(1j * (step_tx - expected))) == pytest.approx(0.0, abs=2e-3)


@pytest.mark.parametrize("elevation_deg", [-15.0, 8.0, 20.0])
def test_elevation_in_tx1_phase(elevation_deg):
    cfg = get_waveform("paper")
    s = _static(cfg, reflectors_at([4.0], 0.0, elevation_deg))
    spec = np.fft.fft(Synthesizer(s).clean_frame(0))
    k = int(np.argmax(np.abs(spec).mean(axis=(0, 1, 2))))
    z = spec[0, :, :, k]
    tx0, tx1 = cfg.tx_indices.index(0), cfg.tx_indices.index(1)
    # TX1 is at (x=2, z=1): on boresight azimuth only the elevation term remains
    diff = np.angle(z[tx1, 0] * np.conj(z[tx0, 0]))
    assert diff == pytest.approx(-math.pi * math.sin(math.radians(elevation_deg)), abs=2e-3)


def test_amplitude_falls_as_inverse_square_range():
    cfg = get_waveform("paper")
    r1 = 20 * cfg.range_resolution_m  # on-bin ranges: no scalloping
    r2 = 2 * r1
    s = _static(cfg, reflectors_at([r1, r2], [0.0, 0.0], 0.0, [1.0, 2.0]))
    spec = np.abs(np.fft.fft(Synthesizer(s).clean_frame(0)[0, 0, 0]))
    ratio = spec[20] / spec[40]
    assert ratio == pytest.approx(4.0 / 2.0, rel=0.01)  # (r2/r1)^2 / (g2/g1)


def test_noise_power_matches_stated_snr():
    cfg = get_waveform("demo")
    s = make_scenario(cfg, (), speed=0.0, snr_db=20.0, frames=1)
    synth = Synthesizer(s)
    n = synth.noise(0)
    reference_power = s.noise.signal_counts**2  # reflectivity 1 at 1 m, 16-bit
    measured = float(np.mean(np.abs(n) ** 2))
    assert measured == pytest.approx(reference_power / 10**2, rel=0.01)
    assert abs(float(np.mean(n.real**2)) / float(np.mean(n.imag**2)) - 1) < 0.02


def test_reference_return_has_stated_amplitude():
    cfg = get_waveform("demo")
    s = make_scenario(cfg, reflectors_at([1.0]), speed=0.0, snr_db=60.0, frames=1)
    cube = Synthesizer(s).clean_frame(0)
    assert np.abs(cube).mean() == pytest.approx(s.noise.signal_counts, rel=1e-4)


@pytest.mark.parametrize("bits", [12, 14, 16])
def test_quantisation_and_clipping_respect_adc_bits(bits):
    cfg = get_waveform("demo").replace(adc_bits=bits)
    s = make_scenario(cfg, reflectors_at([0.3]), speed=0.0, snr_db=30.0, frames=1)
    s = s.replace(noise=Noise(snr_db=30.0, signal_counts=5000.0))  # clips
    cube = Synthesizer(s).frame(0)
    flat = cube.view(np.float32)
    assert np.array_equal(flat, np.rint(flat))
    assert flat.max() == 2 ** (bits - 1) - 1
    assert flat.min() == -(2 ** (bits - 1))
    # same scenario scaled to the bit depth: 12-bit codes are 1/16 of 16-bit ones
    small = s.replace(noise=Noise(snr_db=60.0, signal_counts=100.0))
    cube = Synthesizer(small.replace(scene=make_scenario(cfg, reflectors_at([2.0])).scene)).frame(0)
    assert np.abs(cube).max() < 2 ** (bits - 1)
    assert np.abs(cube).max() == pytest.approx(100.0 * 2.0 ** (bits - 16) / 4, rel=0.3, abs=2)


def test_quantize_rounds_and_clips():
    cfg = get_waveform("demo").replace(adc_bits=12)
    x = np.array([0.4 + 1.6j, 5000 - 5000j, -2048.7 + 2047.2j], dtype=np.complex64)
    q = quantize(x, cfg)
    assert q.tolist() == [0 + 2j, 2047 - 2048j, -2048 + 2047j]


def test_linear_range_within_chirp_matches_exact_per_sample_range():
    cfg = get_waveform("paper").replace(loops_per_frame=16)
    s = make_scenario(
        cfg,
        reflectors_at([0.6, 3.0, 7.0], [30.0, -5.0, 10.0]),
        speed=Motion(
            SpeedProfile.ramp(0.6, 2.0, duration_s=0.5), vibration=(Vibration(0.2e-3, 23.0),)
        ),
        frames=2,
    )
    fast = Synthesizer(s).clean_frame(1)
    exact = Synthesizer(s, exact_range=True).clean_frame(1)
    assert np.abs(fast - exact).max() < 1e-4 * np.abs(exact).max()


def test_range_changes_within_a_frame_with_the_platform():
    """The beat phase uses each sample's own time: over a frame the peak's phase
    advances by 4 pi dR / lambda with dR the distance driven."""
    cfg = get_waveform("paper")
    speed = 0.45
    s = make_scenario(cfg, reflectors_at([6.0]), speed=speed, snr_db=60.0, frames=3)
    spec = np.fft.fft(Synthesizer(s).clean_frame(2), axis=-1)
    k = int(np.argmax(np.abs(spec).mean(axis=(0, 1, 2))))
    phase = np.unwrap(np.angle(spec[:, 0, 0, k]))
    total = phase[-1] - phase[0]
    dr = -speed * (cfg.loops_per_frame - 1) * cfg.chirp_repeat_s
    assert total == pytest.approx(4 * math.pi * dr / cfg.wavelength_m, rel=2e-3)


def test_static_reflector_radial_velocity_is_minus_v_cos_theta():
    cfg = get_waveform("paper")
    az, el, speed = 25.0, 10.0, 0.5
    s = make_scenario(cfg, reflectors_at([8.0], az, el), speed=speed, frames=1)
    truth = Synthesizer(s).point_truth(0.01)
    cos_theta = math.cos(math.radians(az)) * math.cos(math.radians(el))
    assert truth["radial_velocity_mps"][0] == pytest.approx(-speed * cos_theta, rel=1e-3)
    assert truth["azimuth_deg"][0] == pytest.approx(az, abs=0.05)
    cube = Synthesizer(s.replace(noise=Noise(snr_db=60.0))).clean_frame(0)
    v_r = _slow_time_step(cube) * cfg.wavelength_m / (4 * math.pi * cfg.chirp_repeat_s)
    assert v_r == pytest.approx(-speed * cos_theta, rel=5e-3)


def test_platform_return_keeps_constant_range_while_driving():
    cfg = get_waveform("paper")
    s = make_scenario(
        cfg, (), speed=0.5, snr_db=60.0, frames=1, platform=(PlatformReturn(0.5, reflectivity=1.0),)
    )
    cube = Synthesizer(s).clean_frame(0)
    assert _slow_time_step(cube) == pytest.approx(0.0, abs=1e-6)
    expected = cfg.slope_hz_per_s * 2 * 0.5 / C * cfg.num_samples / cfg.sample_rate_hz
    assert _peak_bin(cube[:4, 0, 0]) == pytest.approx(expected, abs=0.02)


def test_return_from_behind_the_radar_vanishes():
    cfg = get_waveform("demo")
    s = _static(cfg, (Reflector((0.0, -3.0, 0.0), 5.0),))
    assert np.abs(Synthesizer(s).clean_frame(0)).max() == 0.0


def test_ghost_range_is_half_the_bounced_path_and_rate_mismatches_angle():
    cfg = get_waveform("paper")
    target = Reflector((1.0, 5.0, 0.0), 4.0, name="t")
    ghost = Ghost("t", wall_point_m=(2.5, 0.0, 0.0), wall_normal=(1.0, 0.0, 0.0), reflectivity=1.0)
    s = make_scenario(cfg, (target,), speed=0.4, snr_db=60.0, frames=1, ghosts=(ghost,))
    truth = Synthesizer(s).point_truth(0.0)
    d1 = math.hypot(1.0, 5.0)
    d2 = math.hypot(4.0 - 0.0, 5.0)  # mirror of (1, 5) in x = 2.5 is (4, 5)
    assert truth["kind"].tolist() == ["static", "ghost"]
    assert truth["range_m"][1] == pytest.approx((d1 + d2) / 2, abs=1e-9)
    # arrival from the mirror image
    assert truth["azimuth_deg"][1] == pytest.approx(math.degrees(math.atan2(4.0, 5.0)), abs=1e-6)
    rate = truth["radial_velocity_mps"][1]
    static_rate = -0.4 * math.cos(math.radians(truth["azimuth_deg"][1]))
    assert rate == pytest.approx(-0.4 * (5 / d1 + 5 / d2) / 2, rel=1e-3)
    assert abs(rate - static_rate) > 0.005


def test_walker_radial_velocity_and_micro_motion():
    cfg = get_waveform("paper")
    walker = Walker((0.0, 8.0, 0.0), velocity_mps=(0.0, -1.2, 0.0), limb_reflectivity=0.5)
    s = make_scenario(cfg, (), speed=0.3, snr_db=60.0, frames=1, walkers=(walker,))
    truth = Synthesizer(s).point_truth(1.0)
    assert truth["kind"].tolist() == ["walker"] * 5
    assert truth["radial_velocity_mps"][0] == pytest.approx(-1.5, rel=1e-3)
    assert truth["range_m"][0] == pytest.approx(8.0 - 1.2 * 1.0 - 0.3 * 1.0, abs=1e-3)
    assert np.ptp(truth["radial_velocity_mps"][1:]) > 0.5  # limbs swing


def test_vibration_moves_the_radar_along_boresight():
    cfg = get_waveform("paper")
    vib = Vibration(amplitude_m=0.1e-3, frequency_hz=10.0)
    still = Motion(SpeedProfile.constant(0.0), vibration=(vib,))
    s = make_scenario(cfg, reflectors_at([3.0]), speed=still, snr_db=60.0, frames=1)
    # a platform that never moves does not vibrate, unless asked to
    t = np.linspace(0.0, 0.2, 7)
    assert np.all(Synthesizer(s).path.position(t) == 0.0)
    s = s.replace(motion=dataclasses.replace(s.motion, vibration_at_rest=True))
    pos = Synthesizer(s).path.position(t)
    assert np.allclose(pos[:, 1], vib.displacement(t), atol=1e-12)
    assert np.allclose(pos[:, [0, 2]], 0.0, atol=1e-12)
    # a cube: the reflector's slow-time phase follows 4 pi d(t) / lambda
    spec = np.fft.fft(Synthesizer(s).clean_frame(0), axis=-1)
    k = int(np.argmax(np.abs(spec).mean(axis=(0, 1, 2))))
    phase = np.unwrap(np.angle(spec[:, 0, 0, k]))
    t_loop = np.arange(cfg.loops_per_frame) * cfg.chirp_repeat_s
    expected = -4 * np.pi * vib.displacement(t_loop) / cfg.wavelength_m
    assert np.allclose(phase - phase[0], expected - expected[0], atol=2e-3)


def test_vibration_fades_in_when_the_platform_starts_moving():
    vib = Vibration(amplitude_m=0.1e-3, frequency_hz=10.0)
    s = make_scenario(
        "paper", (), speed=Motion(SpeedProfile(((1.0, 0.0), (2.0, 0.5))), vibration=(vib,))
    )
    motion = s.motion
    assert motion.rest_until_s == 1.0
    t = np.linspace(-2.0, 1.0, 301)
    assert np.all(motion.forward_velocity(t) == 0.0)
    later = np.linspace(1.6, 3.0, 301)
    assert np.allclose(motion.vibration_velocity(later), vib.velocity(later), atol=1e-15)
    # continuous velocity through the fade-in
    fine = np.linspace(0.9, 1.7, 80001)
    assert np.max(np.abs(np.diff(motion.forward_velocity(fine)))) < 1e-4


def test_channel_impairments_and_dc_offset():
    from mmphase.sim import Impairments

    cfg = get_waveform("paper")
    s = _static(cfg, reflectors_at([4.0], 0.0))
    ideal = Synthesizer(s, seed=2).frame(0, noise=False, quantized=False)
    bad = s.replace(impairments=Impairments(channel_phase_deg=10.0, channel_gain_db=1.0))
    cube = Synthesizer(bad, seed=2).frame(0, noise=False, quantized=False)
    ratio = cube[0, :, :, :] / ideal[0, :, :, :]  # (tx, rx, sample): one factor per channel
    assert np.allclose(ratio, ratio[..., :1], rtol=1e-4)
    factors = ratio[..., 0]
    # separable: tx factor x rx factor
    assert np.allclose(factors * factors[0, 0], factors[:, :1] * factors[:1, :], rtol=1e-4)
    assert np.std(np.angle(factors / factors[0, 0])) > np.radians(2.0)
    assert np.any(np.abs(np.abs(factors) - 1) > 0.02)
    dc = s.replace(impairments=Impairments(dc_offset_counts=50.0))
    cube = Synthesizer(dc, seed=2).frame(0, noise=False, quantized=False) - ideal
    assert np.allclose(np.abs(cube), 50.0, rtol=1e-4)
    assert np.allclose(cube, cube[:1, :1, :, :1], rtol=1e-4)  # constant per RX
