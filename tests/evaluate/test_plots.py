"""Figures: written, valid PNG, big enough, and not blank."""

from __future__ import annotations

import numpy as np
import pytest

from mmphase.evaluate.plots import (
    plot_error_boxplot,
    plot_error_cdf,
    plot_error_vs_speed,
    plot_timeseries,
)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def check_png(path, min_bytes=5000):
    """A valid, non-trivial, non-blank PNG: signature, size, and ink on the canvas."""
    import matplotlib.image as mpimg

    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert len(data) > min_bytes
    img = mpimg.imread(path)[..., :3]
    assert img.shape[0] > 200 and img.shape[1] > 300
    ink = np.any(img < 0.9, axis=-1).mean()  # fraction of non-white pixels
    assert ink > 0.02
    colourful = (img.max(axis=-1) - img.min(axis=-1) > 0.2).mean()  # not just black axes
    assert colourful > 0.002
    return img


@pytest.fixture
def data():
    rng = np.random.default_rng(0)
    t = np.arange(200) * 0.1
    truth = np.clip(0.03 * t, 0, 0.6)
    est = {
        "phase": truth + rng.normal(0, 0.002, t.size),
        "doppler": np.round(truth / 0.06) * 0.06,
    }
    est["phase"][::13] = np.nan
    return t, truth, est


def test_boxplot(tmp_path, data):
    _, truth, est = data
    bands = {"low": truth < 0.1, "mid": (truth >= 0.1) & (truth < 0.3), "high": truth >= 0.3}
    errs = {k: {b: np.abs(v - truth)[m] for b, m in bands.items()} for k, v in est.items()}
    check_png(plot_error_boxplot(errs, tmp_path / "box.png"))
    # an empty band is left out rather than failing
    errs["phase"]["high"] = np.array([])
    check_png(plot_error_boxplot(errs, tmp_path / "box2.png", log_scale=False))


def test_timeseries_error_vs_speed_and_cdf(tmp_path, data):
    t, truth, est = data
    check_png(plot_timeseries(t, truth, est, tmp_path / "ts.png"))
    check_png(
        plot_error_vs_speed(
            truth,
            est,
            tmp_path / "evs.png",
            velocity_resolution_mps=0.06,
            band_edges_mps=(0.1, 0.3),
        )
    )
    check_png(plot_error_cdf({k: np.abs(v - truth) for k, v in est.items()}, tmp_path / "cdf.png"))


def test_blank_check_catches_an_empty_figure(tmp_path):
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(6, 4))
    fig.savefig(tmp_path / "blank.png")
    plt.close(fig)
    with pytest.raises(AssertionError):
        check_png(tmp_path / "blank.png", min_bytes=0)
