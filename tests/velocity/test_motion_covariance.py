"""The full motion covariance: correlation columns of the estimate table, against closed
forms (diff-drive constraint, a planar fit of known geometry), and their PSD readback."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mmphase.radar.mount import Mount
from mmphase.velocity.columns import (
    PLANAR_CORRELATION_COLUMNS,
    VERTICAL_CORRELATION_COLUMNS,
    estimate_columns,
)
from mmphase.velocity.covariance import (
    CORRELATION_COLUMNS,
    correlation_cells,
    correlation_matrices,
    correlation_matrix,
    covariance_of,
    motion_covariance,
    nearest_correlation,
)
from mmphase.velocity.motion import (
    Returns,
    diff_drive_map,
    diff_drive_motion,
    fit_velocity_vector,
    line_of_sight,
)
from mmphase.velocity.results import FrameEstimate


def _psd(c: np.ndarray) -> bool:
    return bool(np.allclose(c, c.T) and np.linalg.eigvalsh(c).min() >= -1e-12 * np.abs(c).max())


def test_columns_keep_the_contract_and_name_every_pair():
    planar, three = estimate_columns("planar"), estimate_columns("3d")
    # the existing columns stay where they were; the correlations follow
    assert planar[:10] == (
        *estimate_columns("forward"),
        "velocity_y_mps",
        "velocity_y_std_mps",
        "yaw_rate_rps",
        "yaw_rate_std_rps",
    )
    assert planar[10:] == PLANAR_CORRELATION_COLUMNS
    assert three[:12] == (*planar[:10], "velocity_z_mps", "velocity_z_std_mps")
    assert set(three[12:]) == set(CORRELATION_COLUMNS)
    assert set(PLANAR_CORRELATION_COLUMNS + VERTICAL_CORRELATION_COLUMNS) == set(
        CORRELATION_COLUMNS
    )


def test_diff_drive_forward_mount_yaw_rate_is_vy_over_fwd():
    """omega = vy / FWD for a forward mount without lateral offset: corr(vy, omega) = 1,
    corr(vx, omega) = corr(vx, vy), var(omega) = var(vy) / FWD^2."""
    fwd = 0.3
    cov = np.array([[4e-6, -2.4e-6], [-2.4e-6, 9e-6]])  # rho(vx, vy) = -0.4
    c4 = motion_covariance(cov, diff_drive_map(Mount(fwd))[1])
    cells = correlation_cells(c4)
    assert cells["velocity_y_yaw_rate_corr"] == pytest.approx(1.0, abs=1e-12)
    assert cells["velocity_x_yaw_rate_corr"] == pytest.approx(-0.4, abs=1e-12)
    assert cells["velocity_xy_corr"] == pytest.approx(-0.4, abs=1e-12)
    assert c4[3, 3] == pytest.approx(9e-6 / fwd**2, rel=1e-12)
    # the yaw-rate variance is the one diff_drive_motion reports
    _, _, c2 = diff_drive_motion(np.array([0.3, 0.1]), cov, Mount(fwd))
    assert c4[3, 3] == pytest.approx(c2[1, 1], rel=1e-12)
    assert all(math.isnan(cells[k]) for k in ("velocity_xz_corr", "velocity_z_yaw_rate_corr"))


@pytest.mark.parametrize(
    "mount", [Mount(0.3, 0.1, 0.0), Mount(0.25, -0.05, 90.0), Mount(-0.2, 0.0, math.degrees(0.3))]
)
def test_diff_drive_cross_covariance_matches_the_constraint_numerically(mount):
    """Any mount: Cov(v, omega) = C J^T with J the finite-difference gradient of
    diff_drive_motion's yaw rate; a 3-D fit's vz correlates through the same J."""
    cov = np.array([[4e-6, 1e-6, 5e-7], [1e-6, 9e-6, -1e-6], [5e-7, -1e-6, 2.5e-5]])
    v0 = np.array([0.3, 0.1, 0.01])
    h = 1e-6
    grad = np.array(
        [
            (
                diff_drive_motion(v0 + h * e, cov, mount)[1]
                - diff_drive_motion(v0 - h * e, cov, mount)[1]
            )
            / (2 * h)
            for e in np.eye(3)
        ]
    )
    assert grad[2] == 0.0
    c4 = motion_covariance(cov, diff_drive_map(mount)[1])
    assert np.allclose(c4[:3, 3], cov @ grad, rtol=1e-6, atol=1e-15)
    assert c4[3, 3] == pytest.approx(grad @ cov @ grad, rel=1e-6)
    assert _psd(c4)
    # back from the table cells to the same covariance
    std = np.sqrt(np.diag(c4))
    assert np.allclose(covariance_of(std, correlation_matrix(correlation_cells(c4))), c4)


def test_planar_fit_correlation_has_the_closed_form_of_its_geometry():
    """Reflectors all to the right of the boresight: the information matrix
    sum u u^T / s^2 has a negative x-y term, so vx and vy errors correlate positively,
    as rho = -I_xy / sqrt(I_xx I_yy); mirrored to the left the sign flips."""
    s = 1e-3
    for az, sign in (([20.0, 35.0, 50.0], 1.0), ([-20.0, -35.0, -50.0], -1.0)):
        az = np.array(az)
        u = line_of_sight(az, np.zeros(3))
        v = np.array([0.3, 0.05])
        vr = -u @ v
        fit = fit_velocity_vector(Returns(vr, np.full(3, s), az, np.zeros(3), np.zeros(3)))
        info = u.T @ u / s**2 + np.eye(2)  # the fit's weak 1 m/s prior
        expect = np.linalg.inv(info)
        assert np.allclose(fit.covariance, expect, rtol=1e-6)
        rho = correlation_cells(motion_covariance(fit.covariance))["velocity_xy_corr"]
        assert rho == pytest.approx(expect[0, 1] / math.sqrt(expect[0, 0] * expect[1, 1]))
        assert sign * rho > 0.9  # one-sided geometry: strongly coupled


def test_frame_row_carries_the_correlations_of_its_model():
    cov = np.array([[4e-6, 1.2e-6], [1.2e-6, 9e-6]])
    est = FrameEstimate(0, 0.0, 0.3, 2e-3, 4, "ok", motion="planar")
    est.velocity_y_mps, est.velocity_y_std_mps = 0.1, 3e-3
    est.twist_covariance = motion_covariance(cov, diff_drive_map(Mount(0.3))[1])
    row = est.row()
    assert tuple(row) == estimate_columns("planar")
    assert row["velocity_xy_corr"] == pytest.approx(0.2)
    assert row["velocity_y_yaw_rate_corr"] == pytest.approx(1.0)
    holo = FrameEstimate(0, 0.0, 0.3, 2e-3, 4, "ok", motion="3d")
    c3 = np.diag([4e-6, 9e-6, 1e-4])
    c3[0, 2] = c3[2, 0] = -1e-5
    holo.twist_covariance = motion_covariance(c3)
    row = holo.row()
    assert tuple(row) == estimate_columns("3d")
    assert row["velocity_xz_corr"] == pytest.approx(-0.5)
    assert math.isnan(row["velocity_y_yaw_rate_corr"])  # no yaw rate: empty
    assert "velocity_xy_corr" not in FrameEstimate(0, 0.0, 0.3, 2e-3, 4, "ok").row()


def test_inconsistent_cells_become_a_valid_correlation_matrix():
    """Cells edited by hand (pairwise valid, jointly impossible), out of range, empty or
    missing still give a PSD matrix with unit diagonal."""
    bad = {
        "velocity_xy_corr": 0.9,
        "velocity_x_yaw_rate_corr": 0.9,
        "velocity_y_yaw_rate_corr": -0.9,
    }
    r = correlation_matrix(bad)
    assert np.allclose(np.diag(r), 1.0) and _psd(r)
    assert np.linalg.eigvalsh(np.array([[1, 0.9, 0.9], [0.9, 1, -0.9], [0.9, -0.9, 1]])).min() < 0
    r = correlation_matrix({"velocity_xy_corr": 7.0, "velocity_yz_corr": "", "x": 1})
    assert r[0, 1] == 1.0 and r[1, 2] == 0.0 and _psd(r)
    many = correlation_matrices({"velocity_xy_corr": np.array([0.5, np.nan, -1.0])}, 3)
    assert many.shape == (3, 4, 4) and many[1, 0, 1] == 0.0 and many[2, 1, 0] == -1.0
    ok = np.array([[1.0, 0.3], [0.3, 1.0]])
    assert nearest_correlation(ok) is not ok and np.array_equal(nearest_correlation(ok), ok)
