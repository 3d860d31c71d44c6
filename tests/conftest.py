"""Shared fixtures (kept small): the real AWR1843 capture and a tiny configuration."""

from __future__ import annotations

from pathlib import Path

import pytest

from mmphase.config import RadarConfig

REPO_ROOT = Path(__file__).resolve().parents[1]
REAL_CAPTURE_DIR = REPO_ROOT.parent / "shared" / "data" / "real-static-awr1843"


@pytest.fixture(scope="session")
def real_capture_dir() -> Path:
    """``../shared/data/real-static-awr1843`` (adc_data.bin + adc_data.cfg); skip if absent."""
    if not (REAL_CAPTURE_DIR / "adc_data.bin").is_file():
        pytest.skip(f"real capture not available at {REAL_CAPTURE_DIR}")
    return REAL_CAPTURE_DIR


@pytest.fixture
def tiny_config() -> RadarConfig:
    """A small valid config: 2 TX (TX0 then TX2) x 2 RX, 16 complex samples, 4 loops."""
    return RadarConfig(
        start_freq_hz=77e9,
        idle_time_s=10e-6,
        adc_start_time_s=6e-6,
        ramp_end_time_s=50e-6,
        slope_hz_per_s=21.002e12,
        num_samples=16,
        sample_rate_hz=4e6,
        rx_mask=0b0101,
        chirp_tx_masks=(1, 4),
        loops_per_frame=4,
        frame_period_s=0.1,
        source="tiny_config",
    )
