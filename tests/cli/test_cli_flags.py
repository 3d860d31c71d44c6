"""Library errors name parameters; the command line words them with its own flags."""

from __future__ import annotations

import argparse

from mmphase.cli import batch as batch_cli
from mmphase.cli import worded_error
from mmphase.cli.common import COMMON_FLAGS, worded_as_flags
from mmphase.errors import ConfigError, DataError


def test_parameter_names_become_flags_as_whole_words_only() -> None:
    flags = {"out_dir": "--out", "still_s": "--still"}
    worded = worded_as_flags("out_dir x: inside the campaign", flags)
    assert worded == "--out x: inside the campaign"
    assert worded_as_flags("give still_s", flags) == "give --still"
    # parts of other words stay
    assert worded_as_flags("out_dirs and still_seconds", flags) == "out_dirs and still_seconds"


def test_a_command_words_the_errors_of_the_library_with_its_flags() -> None:
    args = argparse.Namespace(run=batch_cli.run)
    exc = ConfigError("out_dir camp: inside the campaign camp; choose another directory")
    assert worded_error(exc, args).startswith("--out camp: inside the campaign camp;")
    offset = DataError("cannot align clocks: give time_offset_s")
    assert worded_error(offset, args).endswith("give --time-offset")
    assert "time_offset_s" in COMMON_FLAGS
