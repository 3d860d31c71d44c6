"""Configs that used to be read silently wrong, or without bound (issue 19).

Each case: ``mmphase info --config FILE`` exits 2 with one ``mmphase info: error:`` line
naming the file (and line) and the problem, no traceback, the workspace unchanged; and
the library (:func:`load_config`) raises the same :class:`ConfigError`.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mmphase.cli import main
from mmphase.errors import ConfigError
from mmphase.radar.config import example_config
from mmphase.radar.config_writers import to_mmwave_json, to_sdk_cfg
from mmphase.radar.load import load_config
from mmphase.radar.sdk_cfg import parse_sdk_cfg

SRC = Path(__file__).resolve().parents[2] / "src"

BASE = """\
channelCfg 15 5 0
adcCfg 2 1
adcbufCfg -1 0 0 1 1
profileCfg 0 77 10 6 50 0 0 21.002 1 128 4000 0 0 30
chirpCfg 0 0 0 0 0 0 0 1
chirpCfg 1 1 0 0 0 0 0 4
frameCfg 0 1 32 4 100 1 0
lvdsStreamCfg -1 0 1 0
"""


def _with(line: str, new: str) -> str:
    """BASE with the line starting ``line`` replaced by ``new``."""
    return "".join(new + "\n" if ln.startswith(line) else ln + "\n" for ln in BASE.splitlines())


# (name, text, words of the message: the line number and the problem)
SDK_CASES = [
    (
        "frameCfg_twice",
        BASE + "frameCfg 0 1 64 4 100 1 0\n",
        ":9: frameCfg repeated (first at line 7)",
    ),
    ("adcCfg_twice", BASE + "adcCfg 2 1\n", ":9: adcCfg repeated (first at line 2)"),
    (
        "adcbufCfg_twice",
        BASE + "adcbufCfg -1 0 1 1 1\n",
        ":9: adcbufCfg repeated (first at line 3)",
    ),
    (
        "lvds_twice",
        BASE + "lvdsStreamCfg -1 0 1 0\n",
        ":9: lvdsStreamCfg repeated (first at line 8)",
    ),
    ("channelCfg_twice", BASE + "channelCfg 3 5 0\n", ":9: channelCfg repeated (first at line 1)"),
    (
        "profile_twice",
        BASE + "profileCfg 0 77 10 6 50 0 0 30 1 128 4000 0 0 30\n",
        ":9: profileCfg 0 is defined again (first on line 4)",
    ),
    # a form feed and a U+2028 in comments must not shift the line numbers
    (
        "form_feed",
        "% a\x0cb\n% c\u2028d\n" + BASE + "frameCfg 0 1 64 4 100 1 0\n",
        ":11: frameCfg repeated (first at line 9)",
    ),
    (
        "bandwidth_0",
        _with("profileCfg", "profileCfg 0 77 10 6 50 0 0 0 1 128 4000 0 0 30"),
        ":4: profileCfg slope 0 MHz/us is below",
    ),
    (
        "slope_tiny",
        _with("profileCfg", "profileCfg 0 77 10 6 50 0 0 0.01 1 128 4000 0 0 30"),
        ":4: profileCfg slope 0.01 MHz/us is below the AWR1843's smallest 0.0483 MHz/us",
    ),
    (
        "lvds_no_adc",
        _with("lvdsStreamCfg", "lvdsStreamCfg -1 0 0 0"),
        ":8: lvdsStreamCfg data format 0 (hardware streaming disabled)",
    ),
    (
        "lvds_cp_cq",
        _with("lvdsStreamCfg", "lvdsStreamCfg -1 0 4 0"),
        ":8: lvdsStreamCfg data format 4 (CP_ADC_CQ)",
    ),
    (
        "tx_mask_15",
        _with("channelCfg", "channelCfg 15 15 0"),
        ":1: channelCfg TX mask 0xf enables no TX or one the AWR1843 does not have",
    ),
    (
        "rx_mask_31",
        _with("channelCfg", "channelCfg 31 5 0"),
        ":1: channelCfg RX mask 0x1f enables no RX or one the AWR1843 does not have",
    ),
    (
        "fraction_rx",
        _with("channelCfg", "channelCfg 15.5 5 0"),
        ":1: channelCfg: '15.5' is not an integer",
    ),
    (
        "float_loops",
        _with("frameCfg", "frameCfg 0 1 32.0 4 100 1 0"),
        ":7: frameCfg: '32.0' is not an integer",
    ),
    (
        "exponent_loops",
        _with("frameCfg", "frameCfg 0 1 3e1 4 100 1 0"),
        ":7: frameCfg: '3e1' is not an integer",
    ),
    (
        "underscore_int",
        _with("frameCfg", "frameCfg 0 1 3_2 4 100 1 0"),
        ":7: frameCfg: '3_2' is not a number",
    ),
    (
        "cascading",
        _with("channelCfg", "channelCfg 15 5 1"),
        ":1: channelCfg cascading 1 is not 0 (the AWR1843 is a single chip)",
    ),
    (
        "real_flag_2",
        _with("adcbufCfg", "adcbufCfg -1 2 0 1 1"),
        ":3: adcbufCfg adcOutputFmt 2 is not 0 or 1",
    ),
    (
        "swap_flag_2",
        _with("adcbufCfg", "adcbufCfg -1 0 2 1 1"),
        ":3: adcbufCfg SampleSwap 2 is not 0 or 1",
    ),
    (
        "interleaved",
        _with("adcbufCfg", "adcbufCfg -1 0 0 0 1"),
        ":3: adcbufCfg ChanInterleave 0 is not 1",
    ),
    (
        "lvds_sw",
        _with("lvdsStreamCfg", "lvdsStreamCfg -1 0 1 1"),
        ":8: lvdsStreamCfg enableSW 1 is not 0",
    ),
    (
        "underscore_float",
        _with("profileCfg", "profileCfg 0 7_7 10 6 50 0 0 21.002 1 128 4000 0 0 30"),
        ":4: profileCfg: '7_7' is not a number",
    ),
    (
        "arabic_digits",
        _with("profileCfg", "profileCfg 0 \u0667\u0667 10 6 50 0 0 21.002 1 128 4000 0 0 30"),
        "is not a number",
    ),
]


def load_config_text(text: str):
    return parse_sdk_cfg(text, source="base")


def _json_cases() -> list[tuple[str, str, str]]:
    doc = to_mmwave_json(load_config_text(BASE))
    text = json.dumps(doc, indent=1)
    rf = doc["mmWaveDevices"][0]["rfConfig"]
    cases = []
    # a key repeated in one object: the second numLoops would silently win
    dup = text.replace('"numLoops": 32', '"numLoops": 32, "numLoops": 64', 1)
    assert dup != text
    cases.append(("json_dup_key", dup, "JSON key 'numLoops' repeated in one object"))
    two = json.loads(text)
    profiles = two["mmWaveDevices"][0]["rfConfig"]["rlProfiles"]
    profiles.append(json.loads(json.dumps(profiles[0])))
    cases.append(("json_dup_profile", json.dumps(two), "rlProfiles has profileId 0 twice"))
    three = json.loads(text)
    chirps = three["mmWaveDevices"][0]["rfConfig"]["rlChirps"]
    chirps.append(json.loads(json.dumps(chirps[0])))
    cases.append(
        ("json_dup_chirp", json.dumps(three), "rlChirps[2] (chirps 0..0) overlaps rlChirps[0]")
    )
    four = json.loads(text)
    four["mmWaveDevices"][0]["rfConfig"]["rlChanCfg_t"]["txChannelEn"] = "0xF"
    cases.append(("json_tx_15", json.dumps(four), "rlChanCfg_t TX mask 0xf enables no TX or one"))
    five = json.loads(text)
    five["mmWaveDevices"][0]["rfConfig"]["rlFrameCfg_t"]["numLoops"] = "3_2"
    cases.append(("json_underscore", json.dumps(five), "'3_2' is not an integer"))
    six = json.loads(text)
    six["mmWaveDevices"][0]["rfConfig"]["rlFrameCfg_t"]["numLoops"] = True
    cases.append(("json_bool", json.dumps(six), "numLoops: True is not an integer"))
    seven = json.loads(text)
    capture = seven["mmWaveDevices"][0].setdefault("rawDataCaptureConfig", {})
    capture.setdefault("rlDevDataFmtCfg_t", {})["iqSwapSel"] = 2
    cases.append(("json_swap_2", json.dumps(seven), "iqSwapSel 2 is not 0 (I first) or 1"))
    assert rf  # the document has the layout the cases edit
    return cases


ALL_CASES = [(n, t, w, ".cfg") for n, t, w in SDK_CASES] + [
    (n, t, w, ".mmwave.json") for n, t, w in _json_cases()
]


def _snapshot(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def _refused(argv: list[str], root: Path, capsys) -> str:
    before = _snapshot(root)
    capsys.readouterr()
    status = main(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert status == 2, err
    assert "Traceback" not in err
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"mmphase {argv[0]}: error: "), lines
    assert _snapshot(root) == before
    return lines[0]


@pytest.mark.parametrize(
    ("name", "text", "words", "suffix"), ALL_CASES, ids=[c[0] for c in ALL_CASES]
)
def test_config_refused(tmp_path, capsys, name, text, words, suffix):
    path = tmp_path / f"{name}{suffix}"
    path.write_text(text, encoding="utf-8")
    line = _refused(["info", "--config", str(path)], tmp_path, capsys)
    assert str(path) in line and words in line, line
    with pytest.raises(ConfigError) as exc:
        load_config(path)
    assert words in str(exc.value)


def test_valid_configs_parse_as_before():
    """The strict reading changes nothing for the files mmphase and TI write."""
    cfg = load_config_text(BASE)
    assert (cfg.rx_mask, cfg.chirp_tx_masks, cfg.loops_per_frame) == (15, (1, 4), 32)
    assert cfg.slope_hz_per_s == pytest.approx(21.002e12)
    for config in (cfg, example_config(), example_config(num_samples=16, rx_mask=5)):
        again = parse_sdk_cfg(to_sdk_cfg(config), source="again")
        assert to_sdk_cfg(again) == to_sdk_cfg(config)
        assert again.frame_bytes == config.frame_bytes and again.tx_order == config.tx_order
    hexed = _with("channelCfg", "channelCfg 0xF 0x5 0") + "% a comment\x0c with a form feed\n"
    assert parse_sdk_cfg(hexed).rx_mask == 15
    for newline in ("\r\n", "\r"):  # Windows and classic Mac line ends
        assert parse_sdk_cfg(BASE.replace("\n", newline)) == cfg
    with pytest.raises(ConfigError, match=":10: frameCfg repeated"):
        parse_sdk_cfg((BASE + "% x\nframeCfg 0 1 32 4 100 1 0\n").replace("\n", "\r"))


@pytest.mark.parametrize("kind", ["directory", "too_big", "binary_scenario"])
def test_text_inputs_are_bounded(tmp_path, capsys, kind):
    """A directory or a 5 MiB file as --config; a binary --scenario (FIFO and /dev/zero:
    in a child, below)."""
    argv = ["info", "--config"]
    if kind == "directory":
        path, words = tmp_path / "dir.cfg", "cannot read config file: is a directory"
        path.mkdir()
    elif kind == "too_big":
        path, words = tmp_path / "big.cfg", "config file larger than 4 MiB; refused"
        path.write_bytes(b"% padding\n" * (500 * 1024))
    else:
        path, words = tmp_path / "scene.toml", "not UTF-8 text (byte offset 2)"
        path.write_bytes(b"a=\xff\xfe\x00\x01")
        argv = ["simulate", str(tmp_path / "out"), "--scenario"]
    t0 = time.monotonic()
    line = _refused([*argv, str(path)], tmp_path, capsys)
    assert time.monotonic() - t0 < 5
    assert words in line and str(path) in line, line
    assert not (tmp_path / "out").exists()


def test_dev_zero_and_fifo_configs_are_refused_at_once_in_a_child(tmp_path):
    """The tester's cases in a child with 1 GiB of address space and a timeout: refused at
    once (formerly /dev/zero was read until memory ran out, ignoring SIGTERM, and a FIFO
    blocked forever)."""
    env = dict(os.environ, PYTHONPATH=str(SRC), OPENBLAS_NUM_THREADS="1")
    fifo = tmp_path / "fifo.cfg"
    os.mkfifo(fifo)
    capped = (
        "import resource, sys; resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30)); "
        "from mmphase.cli import main; sys.exit(main(sys.argv[1:]))"
    )
    for path in ("/dev/zero", str(fifo)):
        proc = subprocess.run(
            [sys.executable, "-c", capped, "info", "--config", path],
            capture_output=True,
            text=True,
            env=env,
            timeout=30,
        )
        assert proc.returncode == 2, proc.stderr
        assert re.fullmatch(r"mmphase info: error: .* not a regular file\n", proc.stderr)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


JUNK = [None, "x", "0x_1", 3.5, -1, 10**30, float("inf"), True, [], {}, [1], {"a": 1}]


def test_any_node_of_a_studio_json_replaced_by_junk_is_a_config_error():
    """Every node of a valid mmwave.json swapped for each junk value: the parse either
    succeeds or raises ConfigError (never TypeError, AttributeError, ...)."""
    from mmphase.radar.studio_json import parse_mmwave_json

    doc = to_mmwave_json(load_config_text(BASE))
    text = json.dumps(doc)
    outcomes = {"ok": 0, "refused": 0}
    for path in list(_paths(doc))[1:]:
        for junk in JUNK:
            bad = json.loads(text)
            node = bad
            for key in path[:-1]:
                node = node[key]
            node[path[-1]] = junk
            try:
                parse_mmwave_json(bad, source="junk")
                outcomes["ok"] += 1
            except ConfigError:
                outcomes["refused"] += 1
    assert outcomes["refused"] > 100 and outcomes["ok"] > 0, outcomes
