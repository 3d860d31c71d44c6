"""``mmphase info``: derived quantities, warnings, capture check, user errors."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from mmphase.cli import main
from mmphase.radar.capture_writer import write_capture
from mmphase.radar.config import example_config
from mmphase.radar.config_writers import to_mmwave_json, to_sdk_cfg
from mmphase.radar.devices import SPEED_OF_LIGHT_MPS as C
from mmphase.radar.sdk_cfg import parse_sdk_cfg

CFG = to_sdk_cfg(example_config(num_frames=4))
"""The waveform of the real capture (255 loops, 4 frames) as an SDK .cfg text."""
FRAME_CFG_LINE = next(
    n for n, line in enumerate(CFG.splitlines(), 1) if line.startswith("frameCfg")
)
LAMBDA = C / (77e9 + 21.002e12 * (6e-6 + 128 / (2 * 4e6)))
TR = 120e-6
EXPECTED = {
    "wavelength_m": LAMBDA,
    "range_resolution_m": C / (2 * 21.002e12 * 128 / 4e6),
    "max_range_m": 4e6 * C / (2 * 21.002e12),
    "velocity_resolution_mps": LAMBDA / (2 * 255 * TR),
    "max_velocity_mps": LAMBDA / (4 * TR),
    "chirp_repeat_s": TR,
    "frame_bytes": 1_044_480,
    "frame_period_s": 0.1,
}


@pytest.fixture
def cfg_path(tmp_path):
    path = tmp_path / "radar.cfg"
    path.write_text(CFG)
    return path


def _one_line_error(capsys, argv, *needles):
    status = main(argv)
    out, err = capsys.readouterr()
    assert status == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("mmphase info: error: ")
    assert "Traceback" not in err
    for needle in needles:
        assert needle in lines[0]
    return lines[0]


def test_human_text_has_quantities_with_units(capsys, cfg_path):
    assert main(["info", "--config", str(cfg_path)]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    assert f"wavelength                     {LAMBDA * 1e3:.4f} mm" in out
    assert f"range resolution               {EXPECTED['range_resolution_m'] * 100:.2f} cm" in out
    assert f"max range                      {EXPECTED['max_range_m']:.2f} m" in out
    assert "same-TX repeat period Tr       120.00 us" in out
    assert "frame period                   100.000 ms" in out
    assert f"max unambiguous velocity       {LAMBDA / (4 * TR):.3f} m/s" in out
    assert f"{EXPECTED['velocity_resolution_mps'] * 1e3:.2f} mm/s" in out
    assert "bytes per frame                1044480 B" in out
    assert "2 TX (order TX0, TX2) x 4 RX" in out


def test_json_keys_and_values(capsys, cfg_path):
    assert main(["info", "--config", str(cfg_path), "--json"]) == 0
    out, _ = capsys.readouterr()
    data = json.loads(out)
    for key, value in EXPECTED.items():
        assert data[key] == pytest.approx(value, rel=1e-12), key
    assert isinstance(data["frame_bytes"], int)
    assert data["tx_order"] == [0, 2] and data["warnings"] == []


def test_mmwave_json_config_gives_same_json(capsys, cfg_path, tmp_path):
    studio = tmp_path / "radar.mmwave.json"
    studio.write_text(json.dumps(to_mmwave_json(parse_sdk_cfg(CFG))))
    main(["info", "--config", str(cfg_path), "--json"])
    from_cfg = json.loads(capsys.readouterr().out)
    main(["info", "--config", str(studio), "--json"])
    from_json = json.loads(capsys.readouterr().out)
    assert from_cfg == from_json


def test_warnings_on_stderr(capsys, tmp_path):
    bad = parse_sdk_cfg(CFG).replace(frame_period_s=0.02, idle_time_s=400e-6)
    path = tmp_path / "bad.cfg"
    path.write_text(to_sdk_cfg(bad))
    assert main(["info", "--config", str(path)]) == 0
    out, err = capsys.readouterr()
    warnings = [line for line in err.splitlines() if line.startswith("warning: ")]
    assert any("walking speed" in w for w in warnings)
    assert any("shorter than the active chirp time" in w for w in warnings)
    assert "warning:" not in out
    assert main(["info", "--config", str(path), "--json"]) == 0
    out, err = capsys.readouterr()
    assert len(json.loads(out)["warnings"]) >= 2 and err == ""


def test_missing_config_file(capsys, tmp_path):
    missing = tmp_path / "nope.cfg"
    _one_line_error(capsys, ["info", "--config", str(missing)], str(missing), "not found")


def test_malformed_number_with_line(capsys, tmp_path):
    path = tmp_path / "broken.cfg"
    path.write_text(CFG.replace("frameCfg 0 1 255", "frameCfg 0 1 2x5"))
    _one_line_error(
        capsys,
        ["info", "--config", str(path)],
        f"{path}:{FRAME_CFG_LINE}:",
        "frameCfg",
        "'2x5' is not a number",
    )


def test_unknown_layout_in_config(capsys, tmp_path):
    doc = to_mmwave_json(parse_sdk_cfg(CFG))
    doc["mmWaveDevices"][0]["rawDataCaptureConfig"]["rlDevLaneEnable_t"]["laneEn"] = "0x7"
    path = tmp_path / "three_lanes.mmwave.json"
    path.write_text(json.dumps(doc))
    _one_line_error(capsys, ["info", "--config", str(path)], "laneEn enables 3 lanes")


def test_unknown_layout_option(capsys, cfg_path):
    with pytest.raises(SystemExit) as info:
        main(["info", "--config", str(cfg_path), "--layout", "8lane"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "invalid choice: '8lane'" in err and "Traceback" not in err


def test_capture_option(capsys, cfg_path, tmp_path):
    cfg = parse_sdk_cfg(CFG).replace(loops_per_frame=2)
    path = tmp_path / "small.cfg"
    path.write_text(to_sdk_cfg(cfg))
    frames = [np.zeros(cfg.frame_values, dtype=np.int16)] * 3
    (rec,) = write_capture(tmp_path / "adc_data.bin", frames, cfg)
    with rec.open("ab") as f:
        f.write(b"\1" * 1000)
    assert main(["info", "--config", str(path), "--capture", str(rec)]) == 0
    out, err = capsys.readouterr()
    assert f"whole frames                   3 ({3 * cfg.frame_bytes} B, 0.300 s)" in out
    assert "dropped partial tail           1000 B" in out
    assert "partial trailing frame of 1000 bytes" in err
    assert main(["info", "--config", str(path), "--capture", str(rec), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)["capture"]
    assert data["n_frames"] == 3 and data["dropped_bytes"] == 1000
    assert data["packet_headers"] is False
    short = tmp_path / "short.bin"
    short.write_bytes(b"\0" * 100)
    _one_line_error(
        capsys,
        ["info", "--config", str(path), "--capture", str(short)],
        "100 bytes, less than one frame of 8192 bytes = ",
        "2 loops x 2 chirps x 4 RX x 128 samples x 4 bytes",
    )


def test_real_capture_via_cli(capsys, real_capture_dir):
    argv = ["info", "--config", str(real_capture_dir / "adc_data.cfg")]
    assert main([*argv, "--capture", str(real_capture_dir / "adc_data.bin"), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["capture"]["n_frames"] == 4 and data["capture"]["dropped_bytes"] == 12_942


def test_cli_import_is_light():
    code = (
        "import sys; from mmphase.cli import build_parser; build_parser(); "
        "print(sorted(m for m in ('numpy', 'scipy', 'matplotlib') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_installed_entry_point(cfg_path, tmp_path):
    exe = shutil.which("mmphase")
    if exe is None:
        pytest.skip("the mmphase entry point is not installed")
    done = subprocess.run(
        [exe, "info", "--config", str(cfg_path), "--json"], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["frame_bytes"] == 1_044_480
    missing = tmp_path / "absent.cfg"
    done = subprocess.run([exe, "info", "--config", str(missing)], capture_output=True, text=True)
    assert done.returncode == 2
    assert done.stderr.strip() == f"mmphase info: error: {missing}: config file not found"
