"""The vectorised paths of the velocity-vector fit give the values of the plain formulas."""

from __future__ import annotations

import numpy as np

from mmphase.velocity.measure import origin_step_correction
from mmphase.velocity.motion import angle_velocity_sigma


def test_angle_sigma_of_many_velocities_is_that_of_each():
    rng = np.random.default_rng(4)
    az, el = rng.uniform(-60, 60, 9), rng.uniform(-15, 15, 9)
    s_az, s_el = rng.uniform(1e-3, 2e-2, 9), rng.uniform(1e-2, 1e-1, 9)
    for p in (2, 3):
        v = rng.normal(0, 1, (7, p))
        many = angle_velocity_sigma(v, az, el, s_az, s_el)
        assert many.shape == (7, 9)
        each = np.stack([angle_velocity_sigma(x, az, el, s_az, s_el) for x in v])
        np.testing.assert_array_equal(many, each)
        # against the derivative of the predicted radial velocity -u . v, numerically
        a, e = np.radians(az), np.radians(el)
        d_az = -np.sin(a) * np.cos(e) * v[:, :1] - np.cos(a) * np.cos(e) * v[:, 1:2]
        want = (d_az * s_az) ** 2
        if p == 3:
            d_el = (
                -np.cos(a) * np.sin(e) * v[:, :1]
                + np.sin(a) * np.sin(e) * v[:, 1:2]
                + np.cos(e) * v[:, 2:3]
            )
            want = want + (d_el * s_el) ** 2
        np.testing.assert_allclose(many, np.sqrt(want), rtol=1e-12)


def _turning_series(n_loop=64, n_tx=3, n_rx=4, k=4, seed=0):
    """Channels whose phase drifts linearly with their position (a turning radar)."""
    rng = np.random.default_rng(seed)
    n_chan = n_tx * n_rx
    times = np.arange(n_loop)[:, None] + np.repeat(np.arange(n_tx) / n_tx, n_rx)[None, :]
    x = np.arange(n_chan, dtype=float)
    steps = rng.uniform(-0.5, 0.5, k)
    drift = rng.uniform(-2e-3, 2e-3, k)  # radians per unit time per half wavelength
    phase = (steps[None, None, :] + drift[None, None, :] * x[None, :, None]) * times[..., None]
    z = np.exp(1j * phase) + 0.01 * (
        rng.normal(size=phase.shape) + 1j * rng.normal(size=phase.shape)
    )
    return z.astype(np.complex64), times, steps, x, drift


def test_origin_step_correction_per_tx_slot_equals_per_channel():
    z, times, steps, x, _ = _turning_series()
    fast = origin_step_correction(z, times, steps, x)
    # the same channels in an order that is not in TX blocks take the per-channel path
    perm = np.random.default_rng(1).permutation(z.shape[1])
    slow = origin_step_correction(z[:, perm], times[:, perm], steps, x[perm])
    for f, s in zip(fast, slow, strict=True):
        np.testing.assert_allclose(f, s, rtol=1e-9, atol=1e-15)
    # and it measures the drift's intercept: zero at the origin here
    np.testing.assert_allclose(fast[0], 0.0, atol=5 * fast[1].max() + 1e-6)
