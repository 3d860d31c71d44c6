"""Two directions inside one range-Doppler cell (``mmphase.velocity.split``).

For a platform moving along ``beta``, static reflectors at ``beta +- theta`` have the same
radial velocity; at the same range they are one range-Doppler peak. The planar estimator
resolves them in angle and measures each on its own beam-steered data.
"""

from __future__ import annotations

import math

import numpy as np

from mmphase.radar.config import example_config
from mmphase.sim import (
    Impairments,
    Motion,
    Mount,
    SpeedProfile,
    Synthesizer,
    make_scenario,
    reflectors_at,
)
from mmphase.velocity import make_estimator
from mmphase.velocity.split import DirectionSplitter, separate_cell

SPEED = 0.3
MOUNT_YAW = 20.0  # the radar looks 20 deg left of the direction of travel
PAIR_RANGE = 4.0
PAIR_AZ = 15.0  # world azimuths +-15 deg about the path


def _pair_scene(frames: int = 8):
    """Two reflectors at the same range symmetric about the path, nothing else."""
    cfg = example_config(loops_per_frame=64)  # 2 TX x 4 RX: 8 channels in a row
    refl = reflectors_at(
        [PAIR_RANGE, PAIR_RANGE], azimuths_deg=[-PAIR_AZ, PAIR_AZ], reflectivity=[1.0, 0.7]
    )
    sc = make_scenario(cfg, refl, speed=SPEED, snr_db=30, frames=frames, name="pair")
    return sc.replace(motion=Motion(SpeedProfile.constant(SPEED), mount=Mount(yaw_deg=MOUNT_YAW)))


def _true_angles(cfg, frame: int) -> np.ndarray:
    """Azimuths of the pair in the estimator's convention (toward +x of the array, i.e.
    right of boresight), degrees, at the middle of ``frame``'s chirps: the platform moves
    along the world's +y from the origin at radar time 0."""
    t = frame * cfg.frame_period_s + cfg.active_frame_time_s / 2
    out = []
    for az in (-PAIR_AZ, PAIR_AZ):
        x = PAIR_RANGE * math.sin(math.radians(az))
        y = PAIR_RANGE * math.cos(math.radians(az)) - SPEED * t
        # the boresight is MOUNT_YAW left of the path: a point on the path is that far right
        out.append(math.degrees(math.atan2(x, y)) + MOUNT_YAW)
    return np.array(out)


def _run(sc, **options):
    synth = Synthesizer(sc, seed=0)
    cfg = sc.config
    t0 = np.arange(sc.frames) * cfg.frame_period_s
    truth = sc.motion.mean_radar_velocity(t0, cfg.active_frame_time_s)
    est = make_estimator(cfg, "phase", {"motion": "planar", **options})
    rows = [est.process(synth.frame(f), f) for f in range(sc.frames)]
    return rows, truth


def test_two_reflectors_symmetric_about_the_path_in_one_range_bin_are_both_found():
    sc = _pair_scene()
    cfg = sc.config
    rows, truth = _run(sc)
    assert abs(truth[0, 1]) > 0.1  # the radar really moves off its boresight
    # the resolution of the 8-channel row: a beam 2 / 8 wide in u = sin(az); a direction
    # resolved beside another within a tenth of it, and within 4 of its reported sigma
    beam_u = 2.0 / np.unique(cfg.virtual_positions[..., 0]).size
    for f, r in enumerate(rows):
        pair = [x for x in r.reflectors if abs(x.range_m - PAIR_RANGE) < 0.5 and x.used]
        assert len(pair) == 2, f"frame {f}: {[(x.range_m, x.angle_deg) for x in r.reflectors]}"
        got = np.sort([x.angle_deg for x in pair])
        sig = np.array([x.angle_std_deg for x in sorted(pair, key=lambda x: x.angle_deg)])
        want = _true_angles(cfg, f)
        du = np.abs(np.sin(np.radians(got)) - np.sin(np.radians(want)))
        assert np.all(du < beam_u / 10), (f, got, want)
        assert np.all(np.abs(got - want) < 4 * sig + 0.05), (f, got, want, sig)
    ex = np.array([r.velocity_mps for r in rows]) - truth[:, 0]
    ey = np.array([r.velocity_y_mps for r in rows]) - truth[:, 1]
    # against 0.1 m/s of lateral motion, 1 % of the speed
    assert np.abs(ex).mean() < 0.003
    assert np.abs(ey).mean() < 0.003
    sy = np.array([r.velocity_y_std_mps for r in rows])
    assert np.mean(np.abs(ey) <= 2 * sy) >= 0.75  # and its sigma says so

    # before: one merged peak, one reflector for two unknowns: vy off by tens of mm/s
    old, _ = _run(sc, split_directions=False)
    assert max(sum(x.used for x in r.reflectors) for r in old) == 1
    ey_old = np.array([r.velocity_y_mps for r in old]) - truth[:, 1]
    assert np.nanmean(np.abs(ey_old)) > 10 * np.abs(ey).mean()


def test_single_point_reflectors_with_channel_mismatch_are_not_split():
    """A calibrated rig's residual channel errors lower every reflector's coherence
    alike: no cell is taken for two directions."""
    cfg = example_config(loops_per_frame=64)
    refl = reflectors_at(
        [1.8, 2.6, 3.4, 4.3, 5.1], azimuths_deg=[-35, -12, 5, 22, 40], reflectivity=1.0
    )
    sc = make_scenario(cfg, refl, speed=SPEED, snr_db=30, frames=5)
    sc = sc.replace(impairments=Impairments(channel_phase_deg=2.0, channel_gain_db=0.3))
    rows, _ = _run(sc)
    for r in rows:
        bins = [round(x.range_bin, 3) for x in r.reflectors]
        assert len(bins) == len(set(bins)), bins


def test_splitter_recovers_two_directions_closer_than_a_beam():
    cfg = example_config()
    pos = cfg.virtual_positions.reshape(-1, 2)
    sp = DirectionSplitter(pos)
    u = np.sin(np.radians([-5.6, 3.4]))  # 0.6 of the 8-channel beam apart
    b = np.array([1.0, 0.6 * np.exp(1j)])
    rng = np.random.default_rng(3)
    a = sp.steering(u, np.zeros(2)).T @ b
    a = a + 1e-3 * (rng.standard_normal(a.size) + 1j * rng.standard_normal(a.size))
    fit = sp.fit(a, float(np.mean(u)))
    order = np.argsort(fit.u)
    np.testing.assert_allclose(fit.u[order], u, atol=2e-3)
    np.testing.assert_allclose(np.abs(fit.amplitude[order]), np.abs(b), atol=0.02)
    assert fit.residual_two < 1e-3 * fit.residual_one
    # that close, each angle is several times less precise than alone
    assert np.all(fit.crb_ratio > 3) and np.all(fit.crb_ratio < 50)
    far = sp.crb_ratio(sp.steering(np.array([-0.5, 0.5]), np.zeros(2)).T, np.ones(2))
    assert np.all(far < 1.2)


def test_separate_cell_gives_each_direction_its_own_phase():
    """Two scatterers of different radial velocity in one cell: after the separation
    each channel series holds one of them (its own phase slope), TDM offsets included."""
    cfg = example_config(loops_per_frame=32)
    pos = cfg.virtual_positions.reshape(-1, 2)
    sp = DirectionSplitter(pos)
    frac = np.repeat(np.asarray(cfg.tx_slots, float) / cfg.chirps_per_loop, cfg.n_rx)
    t = np.arange(32)[:, None] + frac[None, :]
    steer = sp.steering(np.array([-0.3, 0.4]), np.zeros(2)).T  # (C, 2)
    steps = np.array([0.20, 0.23])
    z = steer[None, :, 0] * np.exp(1j * steps[0] * t) + 0.5 * steer[None, :, 1] * np.exp(
        1j * (steps[1] * t + 1.0)
    )
    cal = np.exp(1j * np.linspace(0, 0.2, pos.shape[0]))  # measured = calibrated / cal
    out = separate_cell(z / cal, frac, float(steps.mean()), steer, cal)
    for i in range(2):
        zi = out[..., i] * cal
        ph = np.unwrap(np.angle(zi[:, 0]))
        slope = np.polyfit(np.arange(32), ph, 1)[0]
        assert abs(slope - steps[i]) < 1e-3, (i, slope)


def test_two_direction_angle_error_is_the_crb_of_the_pair():
    """The scatter of a resolved direction over noise draws is what ``angle_sigma``
    reports with the fit's ``crb_ratio`` (and several times the single-direction bound:
    the pair is 0.6 of a beam apart)."""
    from mmphase.velocity.measure import AngleCells, angle_sigma

    cfg = example_config()
    pos = cfg.virtual_positions.reshape(-1, 2)
    sp = DirectionSplitter(pos)
    u = np.sin(np.radians([-5.6, 3.4]))
    b = np.array([1.0, 0.7 * np.exp(2j)])
    clean = sp.steering(u, np.zeros(2)).T @ b
    sigma = 0.01  # per channel of the array vector (complex, variance sigma^2)
    rng = np.random.default_rng(11)
    est, predicted, alone = [], [], []
    for _ in range(150):
        noise = sigma / np.sqrt(2) * (rng.standard_normal(8) + 1j * rng.standard_normal(8))
        fit = sp.fit(clean + noise, float(u.mean()))
        i = int(np.argmin(fit.u))
        est.append(fit.u[i])
        one = np.abs(fit.amplitude[i]) * sp.steering(fit.u[i], 0.0)[0][:, None]
        args = (one, pos, sigma**2, 1, np.degrees(np.arcsin([fit.u[i]])), np.zeros(1), np.ones(1))
        s_u = np.cos(np.arcsin(fit.u[i]))  # d(sin az) / d az
        paired = AngleCells(*args, crb_scale=fit.crb_ratio[i : i + 1])
        predicted.append(angle_sigma(paired, u_floor=0.0)[0][0] * s_u)
        alone.append(angle_sigma(AngleCells(*args), u_floor=0.0)[0][0] * s_u)
    spread = float(np.std(est))
    assert abs(float(np.mean(est)) - u[0]) < 0.5 * spread  # unbiased
    assert 0.7 < spread / float(np.median(predicted)) < 1.4
    assert spread > 2 * float(np.median(alone))


def test_two_column_least_squares_matches_the_svd_solution() -> None:
    """The closed-form 2-column solve of the fit equals numpy's SVD least squares; nearly
    parallel columns (correlation 1 - 1e-9) go through the SVD itself."""
    from mmphase.velocity import split

    rng = np.random.default_rng(3)
    for _ in range(50):
        e = rng.normal(size=(12, 2)) + 1j * rng.normal(size=(12, 2))
        a = rng.normal(size=12) + 1j * rng.normal(size=12)
        b, g_inv = split._least_squares_2(e, a)
        ref = np.linalg.lstsq(e, a, rcond=None)[0]
        assert np.allclose(b, ref, rtol=1e-12, atol=1e-12)
        assert g_inv is not None
        assert np.allclose(g_inv, np.linalg.inv(e.conj().T @ e), rtol=1e-12, atol=1e-12)
    e = rng.normal(size=(12, 1)) + 1j * rng.normal(size=(12, 1))
    e = np.concatenate((e, e * (1 + 1e-9)), axis=1)
    b, g_inv = split._least_squares_2(e, a)
    assert g_inv is None
    assert np.array_equal(b, np.linalg.lstsq(e, a, rcond=None)[0])


def _numpy_parabola_offset(values: np.ndarray, i: int) -> float:
    """The reference: the vertex offset in numpy scalar arithmetic."""
    if i <= 0 or i >= len(values) - 1:
        return 0.0
    a, b, c = values[i - 1], values[i], values[i + 1]
    den = a - 2 * b + c
    if den >= 0:
        return 0.0
    return float(np.clip(0.5 * (a - c) / den, -0.5, 0.5))


def test_parabola_offset_in_floats_equals_the_numpy_one() -> None:
    from mmphase.velocity import dsp

    rng = np.random.default_rng(4)
    for _ in range(200):
        v = rng.normal(size=5)
        i = int(rng.integers(0, 5))
        assert dsp.parabola_offset(v, i) == _numpy_parabola_offset(v, i)
    v = np.array([1.0, np.nan, 0.5])
    assert math.isnan(dsp.parabola_offset(v, 1)) == math.isnan(_numpy_parabola_offset(v, 1))
