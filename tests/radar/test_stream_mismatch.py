"""Mismatch detection: recordings read with deliberately wrong configs."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from mmphase.radar.config import LaneLayout
from mmphase.radar.load import load_config
from mmphase.radar.mismatch import (
    MismatchMonitor,
    check_file_size,
    check_frame_bytes,
    check_values,
    frame_bytes_from_bursts,
)
from mmphase.radar.packets import PAYLOAD_BYTES


def _simulate(tmp_path_factory, name: str, **changes):
    from mmphase.sim import get_scenario, simulate
    from mmphase.sim.scenario import replace_config

    out = tmp_path_factory.mktemp(name)
    scenario = get_scenario("default")
    scenario = replace_config(scenario, scenario.config.replace(loops_per_frame=16, **changes))
    simulate(scenario, out, frames=4, seed=2)
    config = load_config(out / "radar.cfg")
    return np.fromfile(out / "adc_data.bin", dtype="<i2"), config


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    """The default scene, 3 TX x 4 RX x 128 complex samples, 16 loops, 4 frames."""
    return _simulate(tmp_path_factory, "sim")


@pytest.fixture(scope="module")
def sim_real(tmp_path_factory):
    """The same with real-valued ADC samples."""
    return _simulate(tmp_path_factory, "simreal", is_complex=False)


@pytest.fixture(scope="module")
def real(real_capture_dir):
    config = load_config(real_capture_dir / "adc_data.cfg")
    values = np.fromfile(real_capture_dir / "adc_data.bin", "<i2", count=3 * config.frame_values)
    return values, config


def _kinds(values, config):
    report = check_values(values, config)
    return [f.kind for f in report.findings], report.text()


@pytest.mark.parametrize("data", ["sim", "sim_real", "real"])
def test_the_right_config_fits(data, request):
    values, config = request.getfixturevalue(data)
    kinds, text = _kinds(values, config)
    assert kinds == [], text


@pytest.mark.parametrize("factor", [0.5, 2])
def test_wrong_samples_per_chirp_are_found_with_the_true_number(sim, factor):
    values, config = sim
    n = config.num_samples
    kinds, text = _kinds(values, config.replace(num_samples=int(n * factor)))
    assert kinds == ["samples"] and f"every {n} samples" in text


def test_wrong_samples_rx_and_tx_on_the_real_capture_say_what_fits(real):
    values, config = real
    for wrong in (
        config.replace(num_samples=100),
        config.replace(num_samples=64),
        config.replace(rx_mask=0b0011),
        config.replace(chirp_tx_masks=config.chirp_tx_masks[:1]),
    ):
        kinds, text = _kinds(values, wrong)
        assert kinds == ["period"], text
        assert "every 2048 int16 values" in text  # 2 chirps x 4 RX x 128 complex samples
    _, text = _kinds(values, config.replace(num_samples=100))
    assert "numAdcSamples 128" in text
    _, text = _kinds(values, config.replace(rx_mask=0b0011))
    assert "4 RX" in text


@pytest.mark.parametrize("data", ["sim", "real"])
def test_swapped_iq_and_wrong_layout(data, request):
    values, config = request.getfixturevalue(data)
    kinds, text = _kinds(values, config.replace(iq_swap=not config.iq_swap))
    assert kinds == ["iq"] and f"SampleSwap {int(config.iq_swap)}" in text
    kinds, text = _kinds(values, config.replace(layout=LaneLayout.FOUR_LANE))
    assert kinds == ["layout"] and "use layout 2lane" in text


def test_real_versus_complex(sim, sim_real, real):
    values, config = real  # complex data read as real (the same bytes per chirp)
    kinds, text = _kinds(values, config.replace(is_complex=False, num_samples=256))
    assert kinds == ["complex"] and "look complex" in text
    values, config = sim_real  # real data read as complex
    kinds, text = _kinds(values, config.replace(is_complex=True, num_samples=64))
    assert kinds == ["complex"] and "real-valued" in text


def test_loops_and_tx_count_from_the_file_size(sim):
    values, config = sim
    total = values.size * 2
    assert config.num_frames == 4 and check_file_size(total, config) is None
    for wrong in (config.replace(loops_per_frame=12), config.replace(chirp_tx_masks=(1, 4))):
        found = check_file_size(total, wrong)
        assert found is not None and f"of {config.frame_bytes} bytes" in found.message


def test_frame_size_from_bursts():
    fb = 98_304
    # a burst starts with the first packet after a frame boundary: offsets are payload
    # boundaries just past k * fb
    starts = [-(-k * fb // PAYLOAD_BYTES) * PAYLOAD_BYTES for k in range(12)]
    seen = frame_bytes_from_bursts(starts)
    assert abs(seen - fb) <= PAYLOAD_BYTES
    assert frame_bytes_from_bursts(starts[:3]) is None
    config = load_config_like(fb)
    assert check_frame_bytes(starts, config) is None
    half = config.replace(loops_per_frame=config.loops_per_frame // 2)
    found = check_frame_bytes(starts, half)
    assert found is not None and f"{config.loops_per_frame} loops" in found.message
    rng = np.random.default_rng(0)  # random silences: no agreeing spacing, no claim
    assert frame_bytes_from_bursts(np.sort(rng.integers(0, 10 * fb, 12))) is None


def load_config_like(frame_bytes: int):
    from mmphase.radar.config import example_config

    config = example_config(num_samples=128, rx_mask=0b1111, loops_per_frame=24)
    assert config.frame_bytes == frame_bytes
    return config


def test_monitor_checks_once_off_thread(sim):
    from mmphase.live.assembler import AssembledFrame

    values, config = sim
    wrong = config.replace(num_samples=64)
    monitor = MismatchMonitor(wrong, frames=3)
    fb = wrong.frame_bytes
    data = values.view(np.uint8)
    reports = []
    for i in range(data.size // fb):
        frame = AssembledFrame(i, data[i * fb : (i + 1) * fb], fb, 1, 0.0, 0.0, "complete")
        reports.append(monitor.feed(frame))
        if i == 3:
            monitor._thread.join(5)
    given = [r for r in reports if r is not None]
    assert len(given) == 1 and given[0].findings[0].kind == "samples"


def test_info_capture_reports_a_mismatch(real_capture_dir, tmp_path):
    text = (real_capture_dir / "adc_data.cfg").read_text()
    wrong = tmp_path / "wrong.cfg"
    wrong.write_text(text.replace("frameCfg 0 1 255", "frameCfg 0 0 255"))  # 1 TX, not 2
    res = subprocess.run(
        [sys.executable, "-m", "mmphase", "info", "--config", str(wrong), "--capture",
         str(real_capture_dir / "adc_data.bin")],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "data fit the config            no" in res.stdout
    assert "do not fit the config" in res.stderr and "every 2048" in res.stderr
