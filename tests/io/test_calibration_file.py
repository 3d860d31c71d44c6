"""The channel-calibration file (mmphase.io.calibration): round trip and errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mmphase.errors import ConfigError
from mmphase.io.calibration import load_angle_sigma, load_calibration, save_calibration
from mmphase.radar.config import example_config


def test_calibration_file_round_trip_and_errors(tmp_path):
    cfg = example_config()
    n = cfg.n_tx * cfg.n_rx
    g = np.exp(1j * np.linspace(0, 0.5, n)) * np.linspace(0.9, 1.1, n)
    path = tmp_path / "calib.json"
    save_calibration(path, g, cfg)
    assert np.allclose(load_calibration(path, cfg), 1 / g, atol=1e-5)
    doc = json.loads(path.read_text())
    doc["channels"] = doc["channels"][:-1]
    path.write_text(json.dumps(doc))
    with pytest.raises(ConfigError, match="no calibration of TX"):
        load_calibration(path, cfg)
    path.write_text("{}")
    with pytest.raises(ConfigError, match="not an mmphase calibration"):
        load_calibration(path, cfg)


def test_angle_sigma_of_a_calibration_file(tmp_path):
    cfg = example_config()
    g = np.ones(cfg.n_tx * cfg.n_rx)
    path = tmp_path / "calib.json"
    save_calibration(path, g, cfg)
    assert load_angle_sigma(path) == 0.0  # older files: no term
    save_calibration(path, g, cfg, extra={"angle_sigma_deg": 0.2, "elevation_sigma_deg": 2})
    assert load_angle_sigma(path) == pytest.approx(np.radians(0.2))
    assert load_angle_sigma(path, "elevation_sigma_deg") == pytest.approx(np.radians(2))
    for bad in (-1, "x", float("nan")):
        doc = json.loads(path.read_text())
        doc["angle_sigma_deg"] = bad
        path.write_text(json.dumps(doc))
        with pytest.raises(ConfigError, match="angle_sigma_deg"):
            load_angle_sigma(path)
