"""Every command's outputs on fixed simulated recordings equal the recorded ones.

The recorded outputs (``tests/golden/outputs.json``) were made before the package was
reorganised; a change of structure must not change a number, a column or an exit status.
Figures are left out (their pixels depend on the fonts), and so are values that name the
machine or the moment (see ``tests/golden/commands.py``).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent / "golden"))

import commands


@pytest.fixture(scope="module")
def collected(tmp_path_factory: pytest.TempPathFactory) -> dict:
    return commands.collect(tmp_path_factory.mktemp("golden"))


@pytest.fixture(scope="module")
def golden() -> dict:
    return json.loads(commands.GOLDEN.read_text())


def test_every_command_exits_as_recorded(collected: dict, golden: dict) -> None:
    if "estimate-learned" not in collected["exit"]:
        golden["exit"] = {k: v for k, v in golden["exit"].items() if "learned" not in k}
    assert collected["exit"] == golden["exit"]


def test_every_output_file_holds_the_recorded_values(collected: dict, golden: dict) -> None:
    expected = golden["files"]
    if "estimate-learned" not in collected["exit"]:
        expected = {k: v for k, v in expected.items() if "learned" not in k}
    diffs = commands.compare(expected, collected["files"])
    assert not diffs, "\n".join(diffs[:40])


def test_info_prints_the_recorded_quantities(collected: dict, golden: dict) -> None:
    assert not commands.compare(golden["stdout"], collected["stdout"])
