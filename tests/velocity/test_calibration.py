"""Channel calibration (mmphase.velocity.calibration) and TI's compRangeBiasAndRxChanPhase."""

from __future__ import annotations

import numpy as np
import pytest

from memory_capture import MemoryCapture
from mmphase.errors import ConfigError
from mmphase.radar.config import example_config
from mmphase.radar.sdk_cfg import parse_sdk_cfg
from mmphase.velocity.calibration import (
    CalibrationObservations,
    calibrate_capture,
    channel_factors,
    motion_azimuth,
    residual_angle_sigma,
    unobserved_elevation_sigma,
)

CFG = """
channelCfg 15 5 0
adcCfg 2 1
adcbufCfg -1 0 1 1 1
profileCfg 0 77 7 6 30 0 0 60 1 128 5500 0 0 30
chirpCfg 0 0 0 0 0 0 0 1
chirpCfg 1 1 0 0 0 0 0 4
frameCfg 0 1 64 0 100 1 0
"""


def test_comp_range_bias_and_rx_chan_phase_is_parsed_in_tx_rx_order():
    # x[tx][rx] for TX0..2, RX0..3: factor of TXt RXr = (t + 1) * 0.1 + r * 0.01 j
    pairs = [f"{(t + 1) * 0.1:g} {r * 0.01:g}" for t in range(3) for r in range(4)]
    cfg = parse_sdk_cfg(CFG + "compRangeBiasAndRxChanPhase 0.05 " + " ".join(pairs) + "\n")
    comp = cfg.channel_compensation
    assert cfg.range_bias_m == pytest.approx(0.05)
    assert cfg.tx_indices == (0, 2)  # channelCfg 15 5: TX0 and TX2
    assert comp.shape == (8,)
    assert comp[0] == pytest.approx(0.1) and comp[3] == pytest.approx(0.1 + 0.03j)
    assert comp[4] == pytest.approx(0.3) and comp[7] == pytest.approx(0.3 + 0.03j)
    assert parse_sdk_cfg(CFG).channel_compensation is None
    with pytest.raises(ConfigError, match="compRangeBiasAndRxChanPhase"):
        parse_sdk_cfg(CFG + "compRangeBiasAndRxChanPhase 0 1 0 1 0 1 0 1 0 1\n")


def test_motion_azimuth_inverts_radial_velocity():
    az = np.array([-50.0, -25.0, 35.0, 60.0])
    v = np.array([0.3, -0.2])
    u = np.stack([np.cos(np.radians(az)), -np.sin(np.radians(az))], axis=1)
    got = motion_azimuth(-u @ v, v, az + 2.0, np.zeros(4))
    ok = np.isfinite(got)
    assert ok.sum() >= 3
    assert np.allclose(got[ok], az[ok], atol=1e-9)


def test_channel_factors_recover_board_phases():
    rng = np.random.default_rng(0)
    cfg = example_config()
    pos = cfg.virtual_positions.reshape(-1, 2)
    g_true = np.exp(1j * np.radians(8 * rng.standard_normal(len(pos))))
    g_true *= 10 ** (0.05 * rng.standard_normal(len(pos)))
    g_true = g_true * np.exp(-1j * np.angle(g_true[0]))
    g_true /= np.mean(np.abs(g_true))
    obs = CalibrationObservations.empty()
    for _ in range(60):
        az = rng.uniform(-50, 50)
        u = np.sin(np.radians(az))
        a = np.exp(-1j * np.pi * pos[:, 0] * u) * g_true * 3.0 * np.exp(1j * rng.uniform(0, 6))
        a += 0.02 * (rng.standard_normal(a.size) + 1j * rng.standard_normal(a.size))
        obs.add(a, az, 0.0, 1.0)
    g = channel_factors(obs, pos)
    assert np.degrees(np.abs(np.angle(g * np.conj(g_true)))).max() < 0.5
    assert np.allclose(np.abs(g), np.abs(g_true), rtol=0.01)


def test_calibrate_on_a_simulated_straight_run_fixes_vy():
    """The uncalibrated board (10 deg per TX and RX) bends vy; a straight-run calibration
    of the same board takes it out."""
    from mmphase.sim import Synthesizer, get_scenario
    from mmphase.velocity import make_estimator

    sc = get_scenario("uncalibrated").replace(frames=12)
    synth = Synthesizer(sc, seed=3)
    cap = MemoryCapture([synth.frame(f) for f in range(sc.frames)])
    g, info = calibrate_capture(cap, sc.config, straight=True, passes=2)
    assert info["motion"] == "straight" and info["observations"] >= 24
    true_g = synth.channel_factors.reshape(-1)
    rel = np.angle(g * np.conj(true_g))
    rel -= rel[0]
    # the azimuth-only TX (TX0, TX2) channels: phases within a degree
    tx = np.repeat(np.asarray(sc.config.tx_indices), sc.config.n_rx)
    assert np.degrees(np.abs(rel[tx != 1])).max() < 1.0
    vy = {}
    for name, cal in (("raw", None), ("calibrated", 1 / g)):
        est = make_estimator(sc.config, "phase", {"motion": "planar", "channel_calibration": cal})
        vy[name] = np.mean(
            [abs(est.process(f, i).velocity_y_mps) for i, f in enumerate(cap.frames)]
        )
    # the elevated row (TX1) keeps the board's error: the file says how large
    el_sigma = info["elevation_sigma_deg"]
    tx1_err = np.degrees(np.abs(np.angle(np.exp(1j * (rel[tx == 1] - rel[tx != 1].mean())))))
    assert 0.3 < el_sigma < 10.0
    assert info["angle_sigma_deg"] >= 0
    assert tx1_err.mean() > 1.0  # indeed not calibrated
    assert vy["raw"] > 0.005  # the bias is there
    assert vy["calibrated"] < 0.3 * vy["raw"]
    with pytest.raises(ConfigError, match="needs the motion"):
        calibrate_capture(cap, sc.config)


def test_unobserved_elevation_sigma_from_the_azimuth_row_corrections():
    # AWR1843BOOST with 3 TX: TX0 x 0-3, TX1 x 2-5 raised half a wavelength, TX2 x 4-7
    x = np.concatenate([np.arange(4.0), np.arange(2.0, 6.0), np.arange(4.0, 8.0)])
    pos = np.stack([x, np.repeat([0.0, 1.0, 0.0], 4)], axis=1)
    n = len(pos)
    ramp = np.exp(1j * 0.2 * pos[:, 0])  # a ramp is a boresight offset, not a channel error
    assert unobserved_elevation_sigma(np.ones(n), ramp, pos) == pytest.approx(0.0, abs=1e-9)
    rng = np.random.default_rng(2)
    phi = np.radians(6.0) * rng.standard_normal(n)
    g = ramp * np.exp(1j * phi)
    low = pos[:, 1] == pos[:, 1].min()
    x = pos[low, 0]
    d = np.stack([np.ones(x.size), x], axis=1)
    res = phi[low] - d @ np.linalg.lstsq(d, phi[low], rcond=None)[0]
    rms = np.sqrt((res**2).sum() / (x.size - 2))
    dz = pos[:, 1].max() - pos[:, 1].min()
    expect = np.arcsin(rms / (np.pi * dz))
    assert unobserved_elevation_sigma(np.ones(n), g, pos) == pytest.approx(expect)
    flat = np.stack([np.arange(8.0), np.zeros(8)], axis=1)
    assert unobserved_elevation_sigma(np.ones(8), np.exp(1j * phi[:8]), flat) == 0.0


def test_residual_angle_sigma_is_zero_when_calibrated_and_grows_with_errors():
    rng = np.random.default_rng(5)
    cfg = example_config()
    pos = cfg.virtual_positions.reshape(-1, 2)
    g = np.exp(1j * np.radians(5 * rng.standard_normal(len(pos))))
    obs = CalibrationObservations.empty()
    for _ in range(40):
        az = rng.uniform(-50, 50)
        u = np.sin(np.radians(az))
        obs.add(np.exp(-1j * np.pi * pos[:, 0] * u) * g, az, 0.0, 1.0)
    assert residual_angle_sigma(obs, g, pos) == pytest.approx(0.0, abs=1e-9)
    # directions wrong by 0.5 deg rms: the spread says so
    bad = CalibrationObservations.empty()
    for _ in range(200):
        az = rng.uniform(-30, 30)
        u = np.sin(np.radians(az + 0.5 * rng.standard_normal()))
        bad.add(np.exp(-1j * np.pi * pos[:, 0] * u) * g, az, 0.0, 1.0)
    s = np.degrees(residual_angle_sigma(bad, g, pos))
    assert 0.3 < s < 0.6


def test_estimator_checks_the_common_angle_errors():
    from mmphase.velocity import make_estimator

    cfg = example_config()
    for key in ("angle_bias_sigma", "elevation_bias_sigma"):
        for bad in (-0.1, float("nan"), float("inf")):
            with pytest.raises(ConfigError, match=key):
                make_estimator(cfg, "phase", {"motion": "planar", **{key: bad}})
