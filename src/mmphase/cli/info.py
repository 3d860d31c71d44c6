"""``mmphase info``: the derived quantities of a radar configuration."""

from __future__ import annotations

import argparse
import json
import sys

from mmphase.cli.common import add_config_argument, load_config_from_args

# (key of RadarConfig.summary(), label, scale, unit, format)
_ROWS = (
    ("center_freq_hz", "carrier at ADC-window centre", 1e-9, "GHz", ".4f"),
    ("wavelength_m", "wavelength", 1e3, "mm", ".4f"),
    ("bandwidth_hz", "sampled bandwidth", 1e-6, "MHz", ".1f"),
    ("range_resolution_m", "range resolution", 1e2, "cm", ".2f"),
    ("max_range_m", "max range", 1.0, "m", ".2f"),
    ("chirp_period_s", "chirp period Tc", 1e6, "us", ".2f"),
    ("chirp_repeat_s", "same-TX repeat period Tr", 1e6, "us", ".2f"),
    ("active_frame_time_s", "active chirp time per frame", 1e3, "ms", ".3f"),
    ("frame_period_s", "frame period", 1e3, "ms", ".3f"),
    ("velocity_resolution_mps", "Doppler velocity resolution", 1e3, "mm/s", ".2f"),
    ("max_velocity_mps", "max unambiguous velocity", 1.0, "m/s", ".3f"),
    ("frame_bytes", "bytes per frame", 1.0, "B", "d"),
)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "info",
        help="print the derived quantities of a radar configuration",
        description="Print wavelength, resolutions, limits and frame size of a radar "
        "configuration, with warnings about settings that break the phase method.",
    )
    add_config_argument(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object instead")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    config = load_config_from_args(args)
    summary = config.summary()
    if args.json:
        json.dump(summary, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    print(f"config: {config.source}")
    print(
        f"  waveform: {config.n_tx} TX (order {', '.join(f'TX{t}' for t in config.tx_order)}) "
        f"x {config.n_rx} RX, {config.num_samples} "
        f"{'complex' if config.is_complex else 'real'} samples at "
        f"{config.sample_rate_hz / 1e3:g} ksps, {config.loops_per_frame} loops, "
        f"{config.adc_bits}-bit, {summary['iq_order']}, {config.layout.value}"
    )
    for key, label, scale, unit, fmt in _ROWS:
        value = summary[key] * scale
        value = int(value) if fmt == "d" else value
        print(f"  {label:<30} {value:{fmt}} {unit}")
    frames = "endless" if config.num_frames == 0 else str(config.num_frames)
    print(f"  {'frames':<30} {frames}")
    for warning in summary["warnings"]:
        print(f"warning: {warning}", file=sys.stderr)
    return 0
