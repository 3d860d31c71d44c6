"""Estimators of mmphase.velocity on closed-form cubes.

A scatterer at range ``R`` and azimuth ``theta`` gives, in chirp (loop l, TX slot k) and
sample n, ``exp(1j * (2 pi f_b t_n + 4 pi R / lambda - pi x_c sin(theta)))`` with the beat
frequency ``f_b = 2 S R / c``, ``R`` changing with the chirp's time, ``t_n`` the sample
time from the centre of the ADC window, and ``x_c`` the virtual channel's position.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mmphase.errors import CaptureError, ConfigError
from mmphase.radar.config import example_config
from mmphase.radar.devices import SPEED_OF_LIGHT_MPS
from mmphase.radar.sdk_cfg import parse_sdk_cfg
from mmphase.velocity import (
    FrameEstimate,
    estimate_capture,
    estimate_frames,
    fuse_velocities,
    make_estimator,
)
from mmphase.velocity.motion import Votes

CFG_3TX = """
channelCfg 15 7 0
adcCfg 2 1
adcbufCfg -1 0 1 1 1
profileCfg 0 77 7 6 30 0 0 60 1 128 5500 0 0 30
chirpCfg 0 0 0 0 0 0 0 1
chirpCfg 1 1 0 0 0 0 0 4
chirpCfg 2 2 0 0 0 0 0 2
frameCfg 0 2 64 10 100 1 0
"""


@pytest.fixture(scope="module")
def cfg3():
    return parse_sdk_cfg(CFG_3TX)


@pytest.fixture(scope="module")
def cfg2():
    return example_config(loops_per_frame=96, num_frames=10)


def synth(cfg, scatterers, v, *, frame=0, noise=0.0, seed=0, elevation=None):
    """Closed-form cube: scatterers ``(range_m, azimuth_deg, amplitude)`` seen from a
    platform moving forward at ``v`` (each static scatterer has ``v_r = -v cos``).
    A scatterer given as ``(range_m, azimuth_deg, amplitude, v_r)`` moves on its own."""
    n_loop, _n_tx, _n_rx, n = cfg.cube_shape
    tn = np.arange(n) / cfg.sample_rate_hz - cfg.adc_window_s / 2
    pos = cfg.virtual_positions
    slots = np.asarray(cfg.tx_slots)
    t = frame * cfg.frame_period_s + (
        np.arange(n_loop)[:, None] * cfg.chirp_repeat_s + slots[None, :] * cfg.chirp_period_s
    )
    cube = np.zeros(cfg.cube_shape, complex)
    for sc in scatterers:
        r0, az, amp = sc[:3]
        th = math.radians(az)
        el = math.radians(elevation or 0.0)
        cos_b = math.cos(th) * math.cos(el)
        vr = sc[3] if len(sc) > 3 else -v * cos_b
        rng_m = r0 + vr * t  # (loop, tx)
        tau = 2 * rng_m / SPEED_OF_LIGHT_MPS
        ph = 2 * np.pi * tau[..., None, None] * (cfg.center_freq_hz + cfg.slope_hz_per_s * tn)
        u, w = math.sin(th) * math.cos(el), math.sin(el)
        arr = -np.pi * (pos[..., 0] * u + pos[..., 1] * w)  # (tx, rx)
        cube += amp * np.exp(1j * (ph + arr[None, :, :, None]))
    if noise:
        rng = np.random.default_rng(seed)
        cube += noise * (rng.standard_normal(cube.shape) + 1j * rng.standard_normal(cube.shape))
    return cube.astype(np.complex64)


SCENE = [(2.0, 20, 1.0), (3.1, -30, 0.7), (4.5, 10, 0.6), (6.0, 0, 0.5)]


@pytest.mark.parametrize("v", [0.0, 0.01, 0.3, -0.4, 1.9])
def test_phase_method_closed_form_3tx(cfg3, v):
    est = make_estimator(cfg3, "phase")
    fe = est.process(synth(cfg3, SCENE, v, noise=0.02), 0)
    assert isinstance(fe, FrameEstimate)
    assert fe.status == "ok"
    assert fe.velocity_mps == pytest.approx(v, abs=2e-4)
    assert fe.n_reflectors == 4
    assert 0 < fe.velocity_std_mps < 1e-3
    by_range = sorted(fe.reflectors, key=lambda r: r.range_m)
    for r, (r0, az, _amp) in zip(by_range, SCENE, strict=True):
        assert r.range_m == pytest.approx(r0, abs=0.3 * cfg3.range_resolution_m)
        assert r.angle_deg == pytest.approx(az, abs=0.3)
        assert r.radial_velocity_mps == pytest.approx(-v * math.cos(math.radians(az)), abs=2e-4)
        assert r.snr_db > 20


def test_sign_convention_approaching_reflector_is_positive_forward(cfg2):
    # R decreases per loop (platform moves toward the scatterer): positive velocity
    fe = make_estimator(cfg2, "phase").process(synth(cfg2, [(3.0, 0, 1.0)], 0.25), 0)
    assert fe.velocity_mps == pytest.approx(0.25, abs=1e-4)
    assert fe.reflectors[0].radial_velocity_mps == pytest.approx(-0.25, abs=1e-4)


def test_near_unambiguous_limit(cfg2):
    vmax = cfg2.max_velocity_mps  # lambda / (4 Tr)
    v = 0.9 * vmax
    fe = make_estimator(cfg2, "phase").process(synth(cfg2, [(3.0, 0, 1.0), (4.0, 0, 1.0)], v), 0)
    assert fe.velocity_mps == pytest.approx(v, rel=1e-4)


def test_tdm_compensation_keeps_the_angle_at_high_speed(cfg3):
    # without compensation, the TX-slot motion phase 4 pi v_r k Tc / lambda tilts the
    # virtual array and biases the angle; the estimator must remove it
    v = 2.0
    scene = [(3.0, 30, 1.0), (4.2, -25, 1.0), (5.0, 18, 1.0)]
    fe = make_estimator(cfg3, "phase").process(synth(cfg3, scene, v), 0)
    for r in fe.reflectors:
        az = min((s[1] for s in scene), key=lambda a: abs(a - r.angle_deg))
        assert r.angle_deg == pytest.approx(az, abs=0.2)
    assert fe.velocity_mps == pytest.approx(v, abs=2e-3)


def test_elevation_estimated_with_the_elevated_tx(cfg3):
    v = 1.0
    fe = make_estimator(cfg3, "phase").process(
        synth(cfg3, [(3.0, 20, 1.0), (4.0, -15, 1.0)], v, elevation=10.0), 0
    )
    assert fe.velocity_mps == pytest.approx(v, abs=3e-3)
    assert all(abs(r.elevation_deg - 10.0) < 1.0 for r in fe.reflectors)


def test_no_reflector_gives_nan_and_a_status_never_zero(cfg2):
    rng = np.random.default_rng(0)
    noise = rng.standard_normal(cfg2.cube_shape) + 1j * rng.standard_normal(cfg2.cube_shape)
    for method in ("phase", "doppler", "doppler-interp"):
        fe = make_estimator(cfg2, method).process(noise.astype(np.complex64), 3)
        assert math.isnan(fe.velocity_mps)
        assert fe.status == "no-reflectors"
        assert fe.n_reflectors == 0
        assert fe.frame == 3
        assert fe.time_s == pytest.approx(3 * cfg2.frame_period_s)
        row = fe.row()
        assert math.isnan(row["velocity_mps"])


def test_leakage_inside_min_range_is_blanked(cfg2):
    # a very strong zero-velocity return at 0.3 m and one weak static reflector
    v = 0.2
    scene = [(0.3, 0, 30.0, 0.0), (3.0, 0, 1.0)]
    fe = make_estimator(cfg2, "phase", {"min_range_m": 0.6}).process(synth(cfg2, scene, v), 0)
    assert fe.velocity_mps == pytest.approx(v, abs=2e-4)
    assert all(r.range_m > 0.6 for r in fe.reflectors)


def test_walker_and_platform_return_do_not_win(cfg3):
    # the strongest return walks toward the radar; a return rides on the platform
    v = 0.4
    scene = [
        (3.5, 5, 4.0, -(v + 1.2)),  # walker: closing faster than the static scene
        (0.8, 0, 2.0, 0.0),  # fixed to the platform
        (2.0, 20, 1.0),
        (4.5, -25, 0.8),
        (5.5, 12, 0.7),
    ]
    est = make_estimator(cfg3, "phase")
    fe = est.process(synth(cfg3, scene, v, noise=0.05), 0)
    assert fe.velocity_mps == pytest.approx(v, abs=1e-3)
    used = {round(r.range_m) for r in fe.reflectors if r.used}
    assert 1 not in used  # the platform return
    assert fe.n_reflectors == 3


def test_state_across_frames_tracks_and_consistency(cfg3):
    est = make_estimator(cfg3, "phase")
    v = 0.3
    out = []
    for f in range(4):
        # synth() moves the ranges with the platform between frames (t includes the frame)
        out.append(est.process(synth(cfg3, SCENE, v, frame=f, noise=0.02, seed=f), f))
    assert not any(r.consistent for r in out[0].reflectors)
    assert all(r.consistent for r in out[-1].reflectors)
    ids0 = sorted(r.track_id for r in out[1].reflectors)
    ids3 = sorted(r.track_id for r in out[3].reflectors)
    assert ids0 == ids3
    for fe in out:
        assert fe.velocity_mps == pytest.approx(v, abs=3e-4)
    est.reset()
    assert not est.tracker.tracks


def test_raw_path_equals_cube_path(cfg3):
    from mmphase.radar.capture_writer import encode_frame

    cube = np.rint(200 * synth(cfg3, SCENE, 0.35, noise=0.05)).astype(np.complex64)
    values = encode_frame(cube, cfg3)
    a = make_estimator(cfg3, "phase").process(cube, 0)
    b = make_estimator(cfg3, "phase").process_raw(values, 0)
    assert a.velocity_mps == pytest.approx(b.velocity_mps, abs=1e-7)
    assert [r.range_bin for r in a.reflectors] == pytest.approx([r.range_bin for r in b.reflectors])


def test_raw_path_iq_swap_and_tx_order(cfg2):
    from mmphase.radar.capture_writer import encode_frame

    swapped = cfg2.replace(iq_swap=True, chirp_tx_masks=(4, 1))
    cube = np.rint(300 * synth(swapped, [(2.5, 15, 1.0), (4.0, -10, 1.0)], 0.5)).astype(
        np.complex64
    )
    values = encode_frame(cube, swapped)
    a = make_estimator(swapped, "phase").process(cube, 0)
    b = make_estimator(swapped, "phase").process_raw(values, 0)
    assert b.velocity_mps == pytest.approx(0.5, abs=3e-4)
    assert a.velocity_mps == pytest.approx(b.velocity_mps, abs=1e-7)


def test_doppler_baselines_quantised_and_interpolated(cfg2):
    res = cfg2.velocity_resolution_mps  # one Doppler bin
    v = 3.4 * res  # between bins
    scene = [(3.0, 0, 1.0)]
    d = make_estimator(cfg2, "doppler").process(synth(cfg2, scene, v), 0)
    di = make_estimator(cfg2, "doppler-interp").process(synth(cfg2, scene, v), 0)
    p = make_estimator(cfg2, "phase").process(synth(cfg2, scene, v), 0)
    assert d.velocity_mps == pytest.approx(3 * res, abs=1e-9)  # the peak bin
    assert abs(di.velocity_mps - v) < 0.1 * res
    assert abs(p.velocity_mps - v) < 1e-3 * res
    assert d.method == "doppler" and di.method == "doppler-interp"
    assert d.n_reflectors == 1 and d.status == "ok"


def test_doppler_boresight_conversion_and_optional_angle(cfg2):
    v = 0.6
    scene = [(3.0, 30, 1.0)]
    plain = make_estimator(cfg2, "doppler-interp").process(synth(cfg2, scene, v), 0)
    angled = make_estimator(cfg2, "doppler-interp", {"doppler_angle": True}).process(
        synth(cfg2, scene, v), 0
    )
    assert plain.velocity_mps == pytest.approx(v * math.cos(math.radians(30)), abs=0.02)
    assert angled.velocity_mps == pytest.approx(v, abs=0.02)


def test_make_estimator_errors(cfg2):
    with pytest.raises(ConfigError, match="unknown method"):
        make_estimator(cfg2, "music")
    with pytest.raises(ConfigError, match="real-only"):
        make_estimator(cfg2.replace(is_complex=False), "phase")
    est = make_estimator(cfg2, "phase")
    with pytest.raises(CaptureError, match="cube shape"):
        est.process(np.zeros((3, 2, 4, 128), np.complex64), 0)
    with pytest.raises(CaptureError, match="int16 values"):
        est.process_raw(np.zeros(10, np.int16), 0)


def test_fuse_velocities_majority_prior_and_stationary():
    v, _s, inl = fuse_velocities([0.30, 0.3004, 0.2998, 1.5, 0.0], [2e-4] * 5)
    assert v == pytest.approx(0.3, abs=5e-4)
    assert inl.tolist() == [True, True, True, False, False]
    # one against one: the stationary (platform) return loses
    v, _, inl = fuse_velocities([0.0, 0.42], [1e-4, 2e-4], votes=Votes(stationary=[True, False]))
    assert v == pytest.approx(0.42)
    # every reflector stationary: the platform is at rest
    v, _, _ = fuse_velocities([0.0, 1e-5, -1e-5], [1e-4] * 3, votes=Votes(stationary=[True] * 3))
    assert v == pytest.approx(0.0, abs=1e-5)
    # the previous frame breaks a tie
    v, _, _ = fuse_velocities([0.2, 0.9], [1e-3, 1e-3], previous=0.88)
    assert v == pytest.approx(0.9)
    assert math.isnan(fuse_velocities([], [])[0])


def test_estimate_frames_and_capture_stream(cfg2, tmp_path):
    from mmphase.radar.capture import open_capture
    from mmphase.radar.capture_writer import write_capture

    v = 0.15
    cubes = [
        np.rint(
            300 * synth(cfg2, [(2.5, 10, 1.0), (4.0, -20, 1.0)], v, frame=f, noise=0.01, seed=f)
        )
        for f in range(3)
    ]
    out = list(estimate_frames(cubes, cfg2))
    assert [e.frame for e in out] == [0, 1, 2]
    path = tmp_path / "adc_data.bin"
    write_capture(path, cubes, cfg2)
    with open_capture(path, cfg2) as cap:
        got = list(estimate_capture(cap, cfg2, "phase"))
        part = list(estimate_capture(cap, method="doppler", start=1, stop=3))
    assert [e.frame for e in got] == [0, 1, 2]
    assert [e.time_s for e in got] == pytest.approx([0.0, 0.1, 0.2])
    for e in got:
        assert e.velocity_mps == pytest.approx(v, abs=3e-4)
    assert [e.frame for e in part] == [1, 2]


def test_four_lane_layout_falls_back_to_the_decoded_cube(cfg2):
    from mmphase.radar.capture_writer import encode_frame
    from mmphase.radar.config import LaneLayout

    cfg4 = cfg2.replace(layout=LaneLayout.FOUR_LANE)
    cube = np.rint(300 * synth(cfg4, [(2.5, 15, 1.0), (4.0, -10, 1.0)], 0.5)).astype(np.complex64)
    est = make_estimator(cfg4, "phase")
    assert est.front._raw_map is None
    fe = est.process_raw(encode_frame(cube, cfg4), 0)
    assert fe.velocity_mps == pytest.approx(0.5, abs=3e-4)


def test_memory_does_not_grow_with_the_number_of_frames(cfg2, tmp_path):
    import tracemalloc

    from mmphase.radar.capture import open_capture
    from mmphase.radar.capture_writer import write_capture

    cube = np.rint(300 * synth(cfg2, [(2.5, 10, 1.0), (4.0, -20, 1.0)], 0.2, noise=0.01))
    path = tmp_path / "long.bin"
    write_capture(path, (cube for _ in range(40)), cfg2)

    def peak(n):
        with open_capture(path, cfg2) as cap:
            tracemalloc.start()
            for _ in estimate_capture(cap, cfg2, stop=n):
                pass
            _, top = tracemalloc.get_traced_memory()
            tracemalloc.stop()
        return top

    small, large = peak(5), peak(40)
    assert large < 1.2 * small + 200_000


def test_trusted_tracks_are_kept_when_movers_crowd_the_strongest_peaks(cfg3):
    v = 0.3
    statics = [(2.0, 20, 1.0), (4.5, -25, 0.9)]
    movers = [(3.0, 3, 8.0, -(v + 1.0)), (5.6, -3, 8.0, -(v + 1.1))]  # two walkers
    est = make_estimator(cfg3, "phase", {"peaks": 2})
    for f in range(3):  # the static scene alone: tracks are established
        fe = est.process(synth(cfg3, statics, v, frame=f, noise=0.02, seed=f), f)
        assert fe.velocity_mps == pytest.approx(v, abs=5e-4)
    fe = est.process(synth(cfg3, statics + movers, v, frame=3, noise=0.02, seed=3), 3)
    assert len(fe.reflectors) == 4  # 2 strongest (the walkers) + 2 kept tracks
    assert fe.velocity_mps == pytest.approx(v, abs=5e-4)
    plain = make_estimator(cfg3, "phase", {"peaks": 2, "keep_tracks": False})
    for f in range(3):
        plain.process(synth(cfg3, statics, v, frame=f, noise=0.02, seed=f), f)
    bad = plain.process(synth(cfg3, statics + movers, v, frame=3, noise=0.02, seed=3), 3)
    assert abs(bad.velocity_mps - v) > 0.5  # without the kept tracks the walkers win


def test_cfar_detector_and_boresight_option(cfg3):
    v = 0.25
    cube = synth(cfg3, SCENE, v, noise=0.02)
    fe = make_estimator(cfg3, "phase", {"detector": "cfar"}).process(cube, 0)
    assert fe.velocity_mps == pytest.approx(v, abs=3e-4)
    assert fe.n_reflectors >= 3
    # on boresight conversion, the oblique reflectors under-read by cos(theta): the
    # consensus is then the one reflector on boresight (6 m, 0 deg) or a mix, never v
    fb = make_estimator(cfg3, "phase", {"angle": False}).process(cube, 0)
    assert all(r.cos_boresight == 1.0 for r in fb.reflectors)
    assert fb.velocity_mps <= v + 1e-4
    with pytest.raises(ConfigError, match="detector"):
        make_estimator(cfg3, "phase", {"detector": "music"})


def test_detection_threshold_is_refused_outside_its_bounds(cfg3):
    """``min_snr_db`` beyond +-100..200 dB is an error before any frame (1e308 dB used
    to overflow the power ratio in the first frame); the bounds themselves are taken."""
    from mmphase.velocity.names import MIN_SNR_DB_RANGE

    for bad in (1e308, -1e308, 200.5, -100.5, float("nan")):
        with pytest.raises(ConfigError, match="min_snr_db"):
            make_estimator(cfg3, "phase", {"min_snr_db": bad})
    cube = synth(cfg3, SCENE, 0.25, noise=0.02)
    low, high = MIN_SNR_DB_RANGE
    assert make_estimator(cfg3, "phase", {"min_snr_db": high}).process(cube, 0).n_reflectors == 0
    every = make_estimator(cfg3, "phase", {"min_snr_db": low}).process(cube, 0)
    assert every.velocity_mps == pytest.approx(0.25, abs=3e-4)


def test_fuse_two_agreeing_reflectors_beat_one_trusted_with_bonus():
    # the walker frame of benchmarks/accuracy.py: a person's track (fully trusted, at the
    # previous velocity) against two fresh static reflectors that agree with each other
    v, _, inl = fuse_velocities(
        [1.7096, 0.6789, 0.6866],
        [1e-3, 2e-3, 2e-3],
        votes=Votes(prior_weight=[1.0, 0.0, 0.0]),
        previous=1.70,
    )
    assert abs(v - 0.683) < 0.005
    assert inl.tolist() == [False, True, True]
    # an imprecise proposal cannot gather reflectors that disagree with each other
    v, _, inl = fuse_velocities([1.3566, 0.0961, 1.195], [0.009, 0.005, 0.12])
    assert inl[0] != inl[1]
    # one against one: history decides
    v, _, _ = fuse_velocities([1.65, 0.39], [0.01, 0.008], votes=Votes(prior_weight=[0.1, 0.9]))
    assert abs(v - 0.39) < 1e-6
