"""Argument helpers shared by the commands (no heavy imports here)."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_config_argument(parser: argparse.ArgumentParser, required: bool = True) -> None:
    """``--config CFG`` (SDK .cfg, *.mmwave.json or *.setup.json) and ``--layout``."""
    parser.add_argument(
        "--config",
        required=required,
        type=Path,
        metavar="CFG",
        help="radar configuration: SDK .cfg, mmWave Studio *.mmwave.json or *.setup.json",
    )
    parser.add_argument(
        "--layout",
        choices=("2lane", "4lane"),
        default=None,
        help="override the LVDS layout: 2lane (xWR16/18/68xx, default for .cfg) or "
        "4lane (xWR12/14xx)",
    )


def load_config_from_args(args: argparse.Namespace):  # -> RadarConfig
    """The RadarConfig that ``--config`` and ``--layout`` name."""
    from mmphase.config import load_config

    return load_config(args.config, layout=args.layout)
