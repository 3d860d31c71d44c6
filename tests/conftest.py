"""Shared fixtures (kept small): the real AWR1843 capture and a tiny configuration."""

from __future__ import annotations

from pathlib import Path

import pytest

from mmphase.radar.config import RadarConfig, example_config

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
    return example_config(num_samples=16, rx_mask=0b0101, loops_per_frame=4, source="tiny_config")


@pytest.fixture
def two_tx_board(monkeypatch) -> str:
    """A made-up 2-TX, azimuth-only board ``test2tx`` in the board table for one test (no
    real board of the table has fewer than 3 TX): TX 4 half wavelengths apart."""
    import dataclasses

    from mmphase.radar.boards import BOARDS

    base = BOARDS["awr1843boost"]
    board = dataclasses.replace(base, name="test2tx", tx_positions=((0.0, 0.0), (4.0, 0.0)))
    monkeypatch.setitem(BOARDS, "test2tx", board)
    return "test2tx"
