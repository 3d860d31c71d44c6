"""The velocity-vector fit (mmphase.velocity.motion) on closed-form radial velocities."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mmphase.radar.mount import Mount
from mmphase.velocity.motion import (
    Returns,
    angle_velocity_sigma,
    common_angle_covariance,
    common_elevation_covariance,
    diff_drive_motion,
    fit_velocity_vector,
    line_of_sight,
    planar_elevation_covariance,
)
from mmphase.velocity.reflectors import ReflectorTracker


def _scene(rng, v, k=8, sig_vr=1e-3, sig_az_deg=0.3, el_max=0.0):
    """Static reflectors at random angles; measured radial velocity and angle with noise."""
    az = rng.uniform(-55, 55, k)
    el = rng.uniform(-el_max, el_max, k)
    dims = len(v)
    u = line_of_sight(az, el, dims)
    vr = -u @ np.asarray(v) + sig_vr * rng.standard_normal(k)
    az_meas = az + sig_az_deg * rng.standard_normal(k)
    el_meas = el + (sig_az_deg * rng.standard_normal(k) if el_max else 0.0)
    return vr, az_meas, el_meas


def test_line_of_sight_rep103_sign():
    # azimuth is positive to the right (the angle estimator's convention): y is left
    u = line_of_sight(np.array([30.0, -30.0]), np.zeros(2))
    assert u[0, 1] < 0 < u[1, 1]
    # moving left (vy > 0), a reflector on the right recedes (v_r > 0)
    vr = -u @ np.array([0.0, 0.2])
    assert vr[0] == pytest.approx(0.1) and vr[1] == pytest.approx(-0.1)


def test_planar_recovers_velocity_and_rejects_outliers():
    rng = np.random.default_rng(1)
    v_true = np.array([0.25, -0.12])
    vr, az, el = _scene(rng, v_true, k=8)
    vr[2] = 0.9  # a walker
    vr[5] = vr[5] + 0.05  # a ghost
    f = fit_velocity_vector(Returns(vr, np.full(8, 1e-3), az, el, np.full(8, np.radians(0.3))))
    assert not f.inlier[2] and not f.inlier[5]
    assert f.inlier.sum() == 6 and f.observable
    err = f.velocity - v_true
    assert np.all(np.abs(err) <= 3 * np.sqrt(np.diag(f.covariance)) + 1e-4), err
    assert np.all(np.abs(err) < 0.01)


def test_planar_outliers_are_a_minority_even_when_coherent():
    # three reflectors of one moving object agree with each other: the five static win
    rng = np.random.default_rng(2)
    v_true = np.array([0.4, 0.1])
    vr, az, el = _scene(rng, v_true, k=8)
    mover = np.array([0, 3, 6])
    vr[mover] = -line_of_sight(az[mover], el[mover]) @ np.array([-1.0, 0.5])
    f = fit_velocity_vector(Returns(vr, np.full(8, 1e-3), az, el, np.full(8, np.radians(0.3))))
    assert not f.inlier[mover].any()
    assert np.allclose(f.velocity, v_true, atol=0.01)


def test_covariance_is_honest_monte_carlo():
    rng = np.random.default_rng(3)
    z = []
    for _ in range(400):
        v_true = rng.uniform(-0.6, 0.6, 2)
        k = int(rng.integers(4, 9))
        sig_vr = rng.uniform(3e-4, 3e-3, k)
        sig_az = np.radians(rng.uniform(0.1, 1.0, k))
        az = rng.uniform(-55, 55, k)
        vr = -line_of_sight(az, np.zeros(k)) @ v_true + sig_vr * rng.standard_normal(k)
        az_m = az + np.degrees(sig_az) * rng.standard_normal(k)
        f = fit_velocity_vector(Returns(vr, sig_vr, az_m, np.zeros(k), sig_az))
        z.append((f.velocity - v_true) / np.sqrt(np.diag(f.covariance)))
    z = np.abs(np.array(z))
    within1 = (z <= 1).mean(axis=0)
    within2 = (z <= 2).mean(axis=0)
    assert np.all((within1 >= 0.55) & (within1 <= 0.9)), within1
    assert np.all(within2 >= 0.88), within2


def test_angle_error_weighs_in():
    # one reflector with a 5-degree wrong angle, said to be precise in angle: it is an
    # outlier at this speed (its angle error maps to 1 m/s * 0.087 rad of radial velocity)
    rng = np.random.default_rng(4)
    v_true = np.array([1.0, 0.3])
    vr, az, el = _scene(rng, v_true, k=6, sig_az_deg=0.05)
    az[0] += 5.0
    f = fit_velocity_vector(Returns(vr, np.full(6, 1e-3), az, el, np.full(6, np.radians(0.05))))
    assert not f.inlier[0]
    assert np.allclose(f.velocity, v_true, atol=0.005)
    s = angle_velocity_sigma(v_true, np.array([0.0]), np.array([0.0]), np.array([0.01]))
    # on boresight only the lateral velocity moves v_r with the angle: 0.3 * 0.01
    assert s[0] == pytest.approx(0.003)


def test_3d_recovers_vz():
    rng = np.random.default_rng(5)
    v_true = np.array([0.3, 0.05, -0.04])
    vr, az, el = _scene(rng, v_true, k=10, sig_az_deg=0.2, el_max=25.0)
    s = np.full(10, np.radians(0.2))
    f = fit_velocity_vector(Returns(vr, np.full(10, 1e-3), az, el, s, s), dims=3)
    assert f.velocity.shape == (3,) and f.covariance.shape == (3, 3)
    assert np.all(np.abs(f.velocity - v_true) <= 4 * np.sqrt(np.diag(f.covariance)) + 1e-4)


def test_one_reflector_is_not_observable_and_says_so():
    one = np.array([0.0])
    f = fit_velocity_vector(Returns(np.array([-0.3]), np.array([1e-3]), one, one, np.array([0.01])))
    assert not f.observable
    assert f.velocity[0] == pytest.approx(0.3, abs=1e-3)
    assert math.sqrt(f.covariance[1, 1]) > 0.5  # the prior's: vy is unknown
    empty = fit_velocity_vector(Returns(*(np.zeros(0),) * 5))
    assert np.all(np.isnan(empty.velocity))


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, -35.0])
def test_diff_drive_yaw_rate(yaw_deg):
    speed, omega, fwd, left = 0.3, 0.5, 0.3, -0.1
    body = np.array([speed - omega * left, omega * fwd])  # radar velocity, platform frame
    yaw = math.radians(yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    radar = np.array([[c, s], [-s, c]]) @ body  # platform -> radar frame
    got_s, got_w, cov = diff_drive_motion(radar, np.eye(2) * 1e-6, Mount(fwd, left, yaw_deg))
    assert got_s == pytest.approx(speed) and got_w == pytest.approx(omega)
    assert math.sqrt(cov[1, 1]) == pytest.approx(1e-3 / fwd, rel=1e-6)


def test_tracker_predicts_range_with_velocity_vector():
    tr = ReflectorTracker(0.05)
    a = tr.associate(np.array([5.0]), 0.0)
    u = line_of_sight(np.array([-40.0]), np.array([0.0]), 3)  # 40 deg to the left
    tr.update(a, np.array([5.0]), 0.0, np.array([0.0]), np.array([0.77]), None, directions=u)
    v = np.array([0.2, 0.4])  # forward and to the left: the reflector comes closer
    pred = tr.predict(0.5, v)[int(a.track_ids[0])]
    assert pred == pytest.approx(5.0 - 0.5 * float(u[0, :2] @ v))


@pytest.mark.parametrize("common", ["azimuth", "elevation"])
def test_common_angle_offset_is_in_the_covariance_monte_carlo(common):
    """A board's angle offset common to every reflector of a recording (a calibration's
    residual) moves the velocity, which the per-frame covariance alone cannot know; with
    the common-mode term the reported sigma covers it (and is not uselessly wide)."""
    rng = np.random.default_rng(11)
    sigma = np.radians(0.3 if common == "azimuth" else 3.0)
    z_plain, z_full = [], []
    for _ in range(300):
        v_true = np.array([rng.uniform(0.25, 0.4), rng.uniform(-0.25, 0.25)])
        k = int(rng.integers(5, 9))
        az = rng.uniform(-55, 55, k)
        el = rng.uniform(-6, 6, k)
        vr = -line_of_sight(az, el) @ v_true + 2e-4 * rng.standard_normal(k)
        delta = np.degrees(sigma) * rng.standard_normal()
        az_m = az + 0.05 * rng.standard_normal(k)
        el_m = el.copy()
        if common == "azimuth":
            az_m += delta
        else:
            el_m += delta
        f = fit_velocity_vector(Returns(vr, np.full(k, 2e-4), az_m, el_m, np.full(k, 1e-3)))
        if common == "azimuth":
            cov = common_angle_covariance(f.velocity, f.covariance, sigma)
        else:
            cov = common_elevation_covariance(f, az_m, el_m, sigma)
        err = f.velocity - v_true
        z_plain.append(np.abs(err) / np.sqrt(np.diag(f.covariance)))
        z_full.append(np.abs(err) / np.sqrt(np.diag(cov)))
    z_plain, z_full = np.array(z_plain), np.array(z_full)
    within1 = (z_full <= 1).mean(axis=0)
    within2 = (z_full <= 2).mean(axis=0)
    assert (z_plain <= 2).mean(axis=0).min() < 0.85  # without the term: overconfident
    assert np.all(within2 >= 0.85), within2
    assert np.all(within1 >= 0.5), within1
    # the elevation term is conservative: the fit's chi-square scale already sees the
    # part of a common elevation error that differs between reflectors
    assert np.all(within1 <= (0.9 if common == "azimuth" else 0.97)), within1


def test_common_angle_covariance_is_a_rotation():
    c = common_angle_covariance(np.array([0.3, 0.1]), np.zeros((2, 2)), 0.01)
    assert np.sqrt(c[1, 1]) == pytest.approx(0.003)
    assert np.sqrt(c[0, 0]) == pytest.approx(0.001)
    c3 = common_angle_covariance(np.array([0.3, 0.0, 0.2]), np.eye(3) * 1e-8, 0.01)
    assert c3[2, 2] == pytest.approx(1e-8)  # vz does not turn
    assert np.array_equal(common_angle_covariance(np.ones(2), np.eye(2), 0.0), np.eye(2))


def _d2_shares(el_spread_deg: float, measured_el_sigma_deg: float | None, trials: int = 400):
    """Monte Carlo of planar fits to reflectors off the horizontal plane: the share of
    frames within the 86.5 % ellipse (d^2 <= 4) of the fit's covariance alone and with
    the elevation's shortening of the line of sight added."""
    rng = np.random.default_rng(5)
    v_true = np.array([0.3, 0.08])
    half = math.sqrt(3.0) * el_spread_deg  # uniform +-half has this rms
    inside_fit = inside_full = 0
    errors_along = []
    for _ in range(trials):
        k = 6
        az = rng.uniform(-60, 60, k)
        el = rng.uniform(-half, half, k)
        vr = -line_of_sight(az, el, 2) @ v_true + 1e-4 * rng.standard_normal(k)
        az_m = az + 0.05 * rng.standard_normal(k)
        if measured_el_sigma_deg is None:
            el_m, s_el = np.zeros(k), np.full(k, math.radians(el_spread_deg))
        else:
            el_m = el + measured_el_sigma_deg * rng.standard_normal(k)
            s_el = np.full(k, math.radians(measured_el_sigma_deg))
        s_az = np.full(k, math.radians(0.05))
        fit = fit_velocity_vector(Returns(vr, np.full(k, 1e-4), az_m, el_m, s_az, s_el))
        e = fit.velocity - v_true
        cov = planar_elevation_covariance(fit, az_m, el_m, s_el)
        inside_fit += e @ np.linalg.solve(fit.covariance, e) <= 4.0
        inside_full += e @ np.linalg.solve(cov, e) <= 4.0
        errors_along.append(e @ v_true / np.linalg.norm(v_true))
    return inside_fit / trials, inside_full / trials, float(np.mean(errors_along))


def test_unseen_elevation_is_a_common_mode_error_along_the_motion():
    # reflectors +-5.2 deg (rms 3 deg) about the plane, an array without elevation: every
    # cos(el) < 1 shortens the radial velocities alike; the fit's own covariance cannot
    # see it, the elevation term can
    fit_only, full, along = _d2_shares(3.0, None)
    # the bias is along the motion, -(rms^2 / 2) |v| = -0.43 mm/s
    assert -0.6e-3 < along < -0.3e-3
    assert fit_only < 0.5
    assert 0.8 <= full <= 1.0


def test_measured_elevation_error_is_in_the_planar_covariance():
    # 3 TX: the elevation is measured with a 1 deg error at up to +-17 deg; a planar fit
    # with that elevation depends on it to first order (sin(el) u . v), which its
    # weights (radial velocity and azimuth) leave out: 73 % within the 86.5 % ellipse
    fit_only, full, _ = _d2_shares(10.0, 1.0)
    assert fit_only < 0.8
    # added to the covariance (on top of the residuals' chi-square, so a little wide)
    assert 0.85 <= full <= 0.99


def test_elevation_shortening_is_zero_without_spread():
    az = np.array([-30.0, 0.0, 30.0])
    vr = -line_of_sight(az, np.zeros(3)) @ np.array([0.3, 0.0])
    fit = fit_velocity_vector(Returns(vr, np.full(3, 1e-4), az, np.zeros(3), np.full(3, 1e-4)))
    cov = planar_elevation_covariance(fit, az, np.zeros(3), np.zeros(3))
    assert np.array_equal(cov, fit.covariance)
    # one sigma of 3 deg: (1 - exp(-s^2/2)) |v| along the motion, nothing across it
    cov = planar_elevation_covariance(fit, az, np.zeros(3), np.full(3, math.radians(3)))
    extra = cov - fit.covariance
    assert math.sqrt(extra[0, 0]) == pytest.approx(0.3 * -math.expm1(-0.5 * math.radians(3) ** 2))
    assert abs(extra[1, 1]) < 1e-15


def test_estimator_checks_the_unseen_elevation_spread():
    from mmphase.errors import ConfigError
    from mmphase.radar.config import example_config
    from mmphase.velocity import make_estimator

    cfg = example_config()
    for bad in (-0.1, float("nan"), float("inf"), 2.0):
        with pytest.raises(ConfigError, match="unseen_elevation_sigma"):
            make_estimator(cfg, "phase", {"motion": "planar", "unseen_elevation_sigma": bad})
    est = make_estimator(cfg, "phase", {"motion": "planar", "unseen_elevation_sigma": 0.0})
    assert est.unseen_elevation_sigma == 0.0
