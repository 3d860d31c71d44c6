"""The restructured front end and phase fit (issue 24) give what the plain formulas give."""

from __future__ import annotations

import numpy as np
import pytest

from mmphase.radar.capture import decode_frame
from mmphase.radar.capture_writer import encode_frame
from mmphase.radar.config import example_config
from mmphase.velocity import detect, dsp


def _frame(cfg, seed=0):
    rng = np.random.default_rng(seed)
    shape = cfg.cube_shape
    cube = rng.integers(-2000, 2000, shape) + 1j * rng.integers(-2000, 2000, shape)
    return cube.astype(np.complex64), encode_frame(cube.astype(np.complex64), cfg)


@pytest.fixture(params=[(1, 4, 2), (2, 1)], ids=["tx021", "tx10"])
def cfg(request):
    # 70 loops x 3 (or 2) slots x 4 RX = 840 (560) rows; a TX order that is not the identity
    return example_config(
        num_samples=32, rx_mask=0b1111, chirp_tx_masks=request.param, loops_per_frame=70
    )


def test_bins_raw_equals_the_dft_of_the_decoded_cube(cfg):
    cube, values = _frame(cfg)
    fe = detect.FrontEnd(cfg)
    bins = np.array([3.3, 7.0, 11.6, 20.25])
    z = fe.bins_raw(values, bins)
    ref = dsp.dft_at_bins(cube.astype(np.complex128), dsp.dft_matrix(cfg.num_samples, bins))
    assert z.shape == (*cfg.cube_shape[:3], bins.size)
    scale = np.abs(ref).max()
    assert np.abs(z - ref).max() <= 1e-5 * scale  # float32 sums of exact integers
    # reflector-major memory: each reflector's (loop, tx, rx) samples are contiguous
    assert np.moveaxis(z, -1, 0).flags.c_contiguous
    # one product over the whole frame: bit for bit the plain float32 product
    raw = values.reshape(-1, 2 * cfg.num_samples)
    m = np.random.default_rng(1).standard_normal((raw.shape[1], 6)).astype(np.float32)
    assert np.array_equal(fe._raw_product(raw, m), raw.astype(np.float32) @ m)


def test_detection_map_raw_equals_the_cube_path(cfg):
    cube, values = _frame(cfg, seed=2)
    fe = detect.FrontEnd(cfg)
    fe.detection_bins = (1, cfg.n_range_bins - 1)
    raw = fe.detection_map_raw(values)
    assert np.array_equal(raw, fe.detection_map(decode_frame(values, cfg)))
    assert np.array_equal(raw, fe.detection_map(cube))


def _unwrap_reference(ph: np.ndarray) -> np.ndarray:
    """np.unwrap from the middle sample outwards, both ways (axis 0)."""
    mid = ph.shape[0] // 2
    back = np.unwrap(ph[: mid + 1][::-1], axis=0)[::-1]
    return np.concatenate((back[:-1], np.unwrap(ph[mid:], axis=0)))


@pytest.mark.parametrize("scale", [0.05, 1.0, 3.0])
@pytest.mark.parametrize("n", [2, 3, 64, 181])
def test_unwrap_phase_with_and_without_wraps(n, scale):
    rng = np.random.default_rng(n)
    z = np.exp(1j * np.cumsum(rng.normal(0.0, scale, (n, 5)), axis=0))
    got = dsp.unwrap_phase(z, axis=0)
    assert np.allclose(got, _unwrap_reference(np.angle(z)), atol=1e-12)
    if scale < 0.1:  # no step near pi: the phase as it is
        assert np.array_equal(got, np.angle(z))


@pytest.mark.parametrize("scale", [0.05, 1.0, 3.0])
@pytest.mark.parametrize("n", [1, 2, 3, 64, 181])
def test_row_unwrap_of_the_fit_equals_the_centre_out_unwrap(n, scale):
    """The fit's row-wise shortcut (no step reaches pi: the wrapped phase) gives exactly
    what :func:`dsp.unwrap_phase` gives along axis 1, wraps or not."""
    rng = np.random.default_rng(n)
    z = np.exp(1j * np.cumsum(rng.normal(0.0, scale, (4, n)), axis=1))
    assert np.array_equal(dsp._unwrap_rows(z), dsp.unwrap_phase(z, axis=1))
    assert np.allclose(dsp._unwrap_rows(z).T, _unwrap_reference(np.angle(z.T)), atol=1e-12)


def test_fit_phase_slope_equals_the_explicit_demodulation():
    rng = np.random.default_rng(4)
    n_loop, n_chan, k = 120, 8, 3
    times = np.arange(n_loop)[:, None] + np.repeat([0.0, 0.5], 4)[None, :]
    steps = np.array([0.3, -1.1, 2.0])
    a_true = np.exp(1j * rng.uniform(-np.pi, np.pi, (n_chan, k)))
    z = a_true[None] * np.exp(1j * steps[None, None, :] * times[:, :, None])
    z = z + 0.05 * (rng.standard_normal(z.shape) + 1j * rng.standard_normal(z.shape))
    step, _std, vec, _ = dsp.fit_phase_slope(z, times, steps + 0.01, with_phase=False)
    assert step == pytest.approx(steps, abs=2e-3)
    # the channel vector is the mean over loops of z demodulated by the fitted step
    y = z * np.exp(-1j * step[None, None, :] * times[:, :, None])
    assert np.allclose(vec, y.mean(axis=0), rtol=0, atol=1e-12)
