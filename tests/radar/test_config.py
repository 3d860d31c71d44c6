"""RadarConfig parsers (SDK .cfg, Studio mmwave.json / setup.json) and derived quantities."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mmphase.errors import ConfigError
from mmphase.radar.config import LaneLayout, RadarConfig
from mmphase.radar.config_writers import to_mmwave_json, to_sdk_cfg
from mmphase.radar.devices import SPEED_OF_LIGHT_MPS
from mmphase.radar.load import load_config
from mmphase.radar.sdk_cfg import parse_sdk_cfg
from mmphase.radar.studio_json import parse_mmwave_json, parse_setup_json

C = SPEED_OF_LIGHT_MPS

# The waveform of the real AWR1843 capture, written by hand (with comments and extras).
REAL_CFG = """\
% AWR1843 + DCA1000, 2 TX (TDM) x 4 RX, 128 complex samples, 255 loops
sensorStop
flushCfg
dfeDataOutputMode 1
channelCfg 15 5 0
adcCfg 2 1
adcbufCfg -1 0 0 1 1
profileCfg 0 77 10 6 50 0 0 21.002 1 128 4000 0 0 30
chirpCfg 0 0 0 0 0 0 0 1
chirpCfg 1 1 0 0 0 0 0 4
frameCfg 0 1 255 4 100 1 0
lowPower 0 0
lvdsStreamCfg -1 0 1 0
sensorStart
"""

REAL_WAVELENGTH_M = C / (77e9 + 21.002e12 * (6e-6 + 128 / (2 * 4e6)))


def _check_real(cfg: RadarConfig) -> None:
    assert cfg.wavelength_m == pytest.approx(REAL_WAVELENGTH_M, rel=1e-12)
    assert cfg.chirp_repeat_s == pytest.approx(120e-6, rel=1e-12)
    assert cfg.frame_bytes == 1_044_480
    assert cfg.tx_order == (0, 2)
    assert cfg.tx_indices == (0, 2)
    assert cfg.rx_indices == (0, 1, 2, 3)
    assert cfg.cube_shape == (255, 2, 4, 128)
    assert cfg.is_complex and not cfg.iq_swap and cfg.adc_bits == 16
    assert cfg.layout is LaneLayout.TWO_LANE


def test_real_cfg_text():
    _check_real(parse_sdk_cfg(REAL_CFG))


def test_real_cfg_file(real_capture_dir):
    cfg = load_config(real_capture_dir / "adc_data.cfg")
    _check_real(cfg)
    assert cfg.source.endswith("adc_data.cfg")


def test_comments_and_unknown_commands_ignored():
    noisy = REAL_CFG.replace(
        "adcCfg 2 1", "adcCfg 2 1 % 16-bit complex1x\nfrobnicate 1 2 zz\nguiMonitor -1 0 0 0"
    )
    noisy = "% header\n   \n" + noisy + "% channelCfg 1 1 0\n"
    assert parse_sdk_cfg(noisy) == parse_sdk_cfg(REAL_CFG)


def test_malformed_number_names_line():
    lines = REAL_CFG.splitlines()
    index = next(i for i, line in enumerate(lines) if line.startswith("profileCfg"))
    lines[index] = lines[index].replace("21.002", "21,002")
    with pytest.raises(ConfigError, match=rf"x.cfg:{index + 1}: profileCfg: '21,002'"):
        parse_sdk_cfg("\n".join(lines), source="x.cfg")


@pytest.mark.parametrize("command", ["channelCfg", "profileCfg", "chirpCfg", "frameCfg"])
def test_missing_command(command):
    text = "\n".join(line for line in REAL_CFG.splitlines() if not line.startswith(command))
    with pytest.raises(ConfigError, match=f"no {command}"):
        parse_sdk_cfg(text)


def test_too_few_values_names_line():
    text = REAL_CFG.replace("frameCfg 0 1 255 4 100 1 0", "frameCfg 0 1 255")
    line = text.splitlines().index("frameCfg 0 1 255") + 1
    with pytest.raises(ConfigError, match=rf":{line}: frameCfg needs 7 values, got 3"):
        parse_sdk_cfg(text)


def test_chirp_tx_not_in_channel_cfg():
    text = REAL_CFG.replace("chirpCfg 1 1 0 0 0 0 0 4", "chirpCfg 1 1 0 0 0 0 0 2")
    with pytest.raises(ConfigError, match="TX mask 0x2 uses a TX not enabled by channelCfg"):
        parse_sdk_cfg(text)


def test_frame_uses_undefined_chirp():
    text = REAL_CFG.replace("frameCfg 0 1 255", "frameCfg 0 2 255")
    with pytest.raises(ConfigError, match="chirp 2 but no chirpCfg"):
        parse_sdk_cfg(text)


def test_sample_swap_and_real_mode():
    swapped = parse_sdk_cfg(REAL_CFG.replace("adcbufCfg -1 0 0 1 1", "adcbufCfg -1 0 1 1 1"))
    assert swapped.iq_swap
    real = parse_sdk_cfg(
        REAL_CFG.replace("adcCfg 2 1", "adcCfg 1 0").replace(
            "adcbufCfg -1 0 0 1 1", "adcbufCfg -1 1 0 1 1"
        )
    )
    assert not real.is_complex and real.adc_bits == 14
    assert real.frame_bytes == 1_044_480 // 2
    assert real.max_range_m == pytest.approx(parse_sdk_cfg(REAL_CFG).max_range_m / 2)


# ---------------------------------------------------------------- Studio JSON
def _ints_instead_of_hex(node):
    if isinstance(node, dict):
        return {k: _ints_instead_of_hex(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_ints_instead_of_hex(v) for v in node]
    if isinstance(node, str) and node.lower().startswith("0x"):
        return int(node, 16)
    return node


def test_mmwave_json_hex_and_int():
    cfg = parse_sdk_cfg(REAL_CFG)
    doc = to_mmwave_json(cfg)
    assert doc["mmWaveDevices"][0]["rfConfig"]["rlChanCfg_t"]["txChannelEn"] == "0x5"
    from_hex = parse_mmwave_json(json.loads(json.dumps(doc)))
    as_int = _ints_instead_of_hex(doc)
    assert as_int["mmWaveDevices"][0]["rfConfig"]["rlChanCfg_t"]["txChannelEn"] == 5
    from_int = parse_mmwave_json(as_int)
    assert from_hex == from_int == cfg


def test_mmwave_json_missing_key_named(tmp_path):
    doc = to_mmwave_json(parse_sdk_cfg(REAL_CFG))
    del doc["mmWaveDevices"][0]["rfConfig"]["rlFrameCfg_t"]
    path = tmp_path / "x.mmwave.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ConfigError, match="missing rlFrameCfg_t"):
        load_config(path)


def _write_setup(tmp_path, config_used: str, files=("adc_data_Raw_0.bin",)):
    setup = {
        "configUsed": config_used,
        "mmWaveDevice": "awr1843",
        "capturedFiles": {
            "fileBasePath": "C:\\ti\\mmwave_studio_02_01_01_00\\mmWaveStudio\\PostProc",
            "files": [
                {"rawFileName": name, "processedFileName": name.replace("_Raw_0", "")}
                for name in files
            ],
        },
    }
    path = tmp_path / "capture.setup.json"
    path.write_text(json.dumps(setup))
    return path, setup


def test_setup_json_windows_path_falls_back_beside(tmp_path):
    cfg = parse_sdk_cfg(REAL_CFG)
    (tmp_path / "radar.mmwave.json").write_text(json.dumps(to_mmwave_json(cfg)))
    path, obj = _write_setup(
        tmp_path, "C:\\Users\\lab\\Documents\\mmwave_studio\\radar.mmwave.json"
    )
    assert load_config(path) == cfg
    setup = parse_setup_json(obj, path)
    assert setup.config_path == tmp_path / "radar.mmwave.json"
    assert setup.raw_files == (tmp_path / "adc_data_Raw_0.bin",)
    assert setup.processed_files == (tmp_path / "adc_data.bin",)
    assert setup.device == "awr1843"


def test_setup_json_relative_path(tmp_path):
    cfg = parse_sdk_cfg(REAL_CFG).replace(loops_per_frame=64)
    (tmp_path / "cfgs").mkdir()
    (tmp_path / "cfgs" / "other.mmwave.json").write_text(json.dumps(to_mmwave_json(cfg)))
    path, _ = _write_setup(tmp_path, "cfgs/other.mmwave.json")
    assert load_config(path) == cfg


def test_setup_json_config_missing(tmp_path):
    path, _ = _write_setup(tmp_path, "C:\\nowhere\\gone.mmwave.json")
    with pytest.raises(ConfigError, match=r"gone\.mmwave\.json"):
        load_config(path)


def test_content_detection(tmp_path):
    cfg = parse_sdk_cfg(REAL_CFG)
    txt = tmp_path / "looks_like_text.txt"
    txt.write_text(json.dumps(to_mmwave_json(cfg)))
    fake_json = tmp_path / "really_a_cfg.json"
    fake_json.write_text(REAL_CFG)
    assert load_config(txt) == cfg
    assert load_config(fake_json) == cfg


def test_load_config_errors(tmp_path):
    with pytest.raises(ConfigError, match=r"nope\.cfg: config file not found"):
        load_config(tmp_path / "nope.cfg")
    binary = tmp_path / "adc_data.bin"
    binary.write_bytes(bytes(range(128, 256)) * 4)
    with pytest.raises(ConfigError, match="not a text file"):
        load_config(binary)
    other = tmp_path / "other.json"
    other.write_text('{"hello": 1}')
    with pytest.raises(ConfigError, match="neither"):
        load_config(other)


def test_layout_override(tmp_path):
    path = tmp_path / "r.cfg"
    path.write_text(REAL_CFG)
    assert load_config(path, layout="4lane").layout is LaneLayout.FOUR_LANE
    assert load_config(path, layout="awr1443").layout is LaneLayout.FOUR_LANE
    with pytest.raises(ConfigError, match="unknown LVDS layout"):
        load_config(path, layout="8lane")


# ---------------------------------------------------------------- both writers agree
@st.composite
def hardware_configs(draw) -> RadarConfig:
    """Configs within AWR1843 limits, with values both file formats write exactly."""
    n_tx = draw(st.integers(1, 3))
    order = draw(st.permutations([0, 1, 2]))[:n_tx]
    is_complex = draw(st.booleans())
    return RadarConfig(
        start_freq_hz=draw(st.integers(76_000, 80_000)) / 1000 * 1e9,
        idle_time_s=draw(st.integers(200, 10_000)) / 100 * 1e-6,
        adc_start_time_s=draw(st.integers(0, 1_000)) / 100 * 1e-6,
        ramp_end_time_s=draw(st.integers(1_000, 20_000)) / 100 * 1e-6,
        slope_hz_per_s=draw(st.integers(1_000, 100_000)) / 1000 * 1e12,
        num_samples=2 * draw(st.integers(8, 256)),
        sample_rate_hz=draw(st.integers(1_000, 12_500)) * 1e3,
        rx_mask=draw(st.integers(1, 15)),
        chirp_tx_masks=tuple(1 << t for t in order),
        loops_per_frame=draw(st.integers(1, 255)),
        num_frames=draw(st.integers(0, 65535)),
        frame_period_s=draw(st.integers(1, 100_000)) / 100 * 1e-3,
        adc_bits=draw(st.sampled_from([12, 14, 16])),
        is_complex=is_complex,
        iq_swap=draw(st.booleans()) if is_complex else False,
        layout=draw(st.sampled_from(list(LaneLayout))),
        rx_gain_db=float(draw(st.integers(24, 52))),
    )


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(hardware_configs())
def test_sdk_cfg_and_mmwave_json_agree(cfg):
    from_sdk = parse_sdk_cfg(to_sdk_cfg(cfg, comment="round trip"), layout=cfg.layout)
    from_json = parse_mmwave_json(json.loads(json.dumps(to_mmwave_json(cfg))))
    assert from_sdk == cfg
    assert from_json == cfg
    assert from_sdk.tx_order == cfg.tx_order
    assert from_json.frame_bytes == from_sdk.frame_bytes


# ---------------------------------------------------------------- derived quantities
@settings(max_examples=100, deadline=None)
@given(hardware_configs())
def test_derived_quantities_closed_form(cfg):
    n, fs, s = cfg.num_samples, cfg.sample_rate_hz, cfg.slope_hz_per_s
    tc = cfg.idle_time_s + cfg.ramp_end_time_s
    tr = len(cfg.chirp_tx_masks) * tc
    lam = C / (cfg.start_freq_hz + s * (cfg.adc_start_time_s + n / fs / 2))
    rel = dict(rel=1e-12)
    assert cfg.chirp_period_s == pytest.approx(tc, **rel)
    assert cfg.chirp_repeat_s == pytest.approx(tr, **rel)
    assert cfg.wavelength_m == pytest.approx(lam, **rel)
    assert cfg.bandwidth_hz == pytest.approx(s * n / fs, **rel)
    assert cfg.range_resolution_m == pytest.approx(C * fs / (2 * s * n), **rel)
    full_range = fs * C / (2 * s)
    assert cfg.max_range_m == pytest.approx(full_range if cfg.is_complex else full_range / 2)
    assert cfg.max_velocity_mps == pytest.approx(lam / (4 * tr), **rel)
    assert cfg.velocity_resolution_mps == pytest.approx(lam / (2 * cfg.loops_per_frame * tr), **rel)
    assert cfg.active_frame_time_s == pytest.approx(cfg.loops_per_frame * tr, **rel)
    n_rx = bin(cfg.rx_mask).count("1")
    per_sample = 4 if cfg.is_complex else 2
    assert cfg.frame_bytes == cfg.loops_per_frame * len(cfg.chirp_tx_masks) * n_rx * n * per_sample
    assert cfg.cube_shape == (cfg.loops_per_frame, len(cfg.chirp_tx_masks), n_rx, n)
    # tx axis is physical order; slots say when each TX fires
    assert list(cfg.tx_indices) == sorted(cfg.tx_order)
    for tx, slot in zip(cfg.tx_indices, cfg.tx_slots, strict=True):
        assert cfg.tx_order[slot] == tx


def test_real_values_closed_form():
    cfg = parse_sdk_cfg(REAL_CFG)
    assert cfg.range_resolution_m == pytest.approx(C / (2 * 21.002e12 * 128 / 4e6))
    assert cfg.max_range_m == pytest.approx(4e6 * C / (2 * 21.002e12))
    assert cfg.max_velocity_mps == pytest.approx(REAL_WAVELENGTH_M / (4 * 120e-6))
    assert cfg.velocity_resolution_mps == pytest.approx(REAL_WAVELENGTH_M / (2 * 255 * 120e-6))
    # the ADC-centre carrier is 21.002 MHz/us x 22 us = 462 MHz above 77 GHz: 0.6 %
    assert C / 77e9 / cfg.wavelength_m - 1 == pytest.approx(462.044e6 / 77e9, rel=1e-9)


def test_virtual_positions():
    cfg = parse_sdk_cfg(REAL_CFG.replace("channelCfg 15 5 0", "channelCfg 15 7 0")).replace(
        chirp_tx_masks=(1, 4, 2)
    )
    pos = cfg.virtual_positions
    assert pos.shape == (3, 4, 2)
    assert pos[1, 3].tolist() == [5.0, 1.0]  # TX1 (2, 1) + RX3 (3, 0)
    assert pos[2, 0].tolist() == [4.0, 0.0]


def test_warnings_slow_and_overlong():
    cfg = parse_sdk_cfg(REAL_CFG)
    assert cfg.warnings() == []
    # 2 TX x 450 us chirps: Tr = 900 us, lambda / (4 Tr) ~ 1.07 m/s
    slow = cfg.replace(idle_time_s=200e-6, ramp_end_time_s=250e-6)
    assert slow.max_velocity_mps == pytest.approx(REAL_WAVELENGTH_M / 3.6e-3, rel=0.01)
    assert slow.max_velocity_mps < 1.4
    assert any("walking speed" in w for w in slow.warnings())
    dense = cfg.replace(frame_period_s=20e-3)  # 255 x 120 us = 30.6 ms of chirps
    found = dense.warnings()
    assert any("shorter than the active chirp time 30.600 ms" in w for w in found)
    assert not any("walking speed" in w for w in found)


def test_config_validation_messages():
    cfg = parse_sdk_cfg(REAL_CFG, source="r.cfg")
    with pytest.raises(ConfigError, match="TX0 transmits twice"):
        cfg.replace(chirp_tx_masks=(1, 1))
    with pytest.raises(ConfigError, match="only one of TX0-TX2 per chirp"):
        cfg.replace(chirp_tx_masks=(5,))
    with pytest.raises(ConfigError, match="even number of samples"):
        cfg.replace(num_samples=127)
    with pytest.raises(ConfigError, match="RX mask"):
        cfg.replace(rx_mask=0)
    assert math.isclose(cfg.replace(num_samples=127, is_complex=False).n_range_bins, 63)
