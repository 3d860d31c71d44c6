"""Argument helpers shared by the commands (no heavy imports here)."""

from __future__ import annotations

import argparse
import os
import sys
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


def single_threaded_blas() -> None:
    """One BLAS thread unless the user chose (call before numpy is imported).

    The per-frame matrix products are small: BLAS threads spinning on a loaded machine
    cost more than they give, and in `stream` they would compete with the receiver.
    """
    if "numpy" in sys.modules:
        return
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
