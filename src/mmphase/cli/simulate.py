"""``mmphase simulate``: write a simulated recording (capture, configs, truth, Vicon, IMU)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mmphase.cli.common import (
    add_board_argument,
    add_config_argument,
    add_force_argument,
    check_disk,
    check_memory,
    check_outputs,
    finite_float,
    load_config_from_args,
    output_path,
    positive_int,
    seed_int,
)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "simulate",
        help="simulate a raw ADC recording with ground truth, Vicon and IMU files",
        description="Simulate a TDM-MIMO FMCW radar (AWR1843BOOST + DCA1000) driving through "
        "a scene and write DIR/adc_data.bin, radar.cfg, radar.mmwave.json, groundtruth.csv, "
        "groundtruth.tum, vicon.csv, imu.csv and simulation.json. With --config, the "
        "scenario's scene and motion are simulated with that waveform (an SDK .cfg or Studio "
        "JSON).",
    )
    parser.add_argument("directory", type=Path, nargs="?", metavar="DIR", help="output directory")
    parser.add_argument(
        "--scenario",
        default="default",
        metavar="NAME|PATH.toml",
        help="built-in scenario name (see --list) or a scenario TOML file (default: default)",
    )
    add_board_argument(parser)
    add_config_argument(parser, required=False)
    parser.add_argument(
        "--frames", type=positive_int, default=None, metavar="N", help="number of frames"
    )
    parser.add_argument(
        "--seed", type=seed_int, default=0, metavar="S", help="random seed (default 0)"
    )
    parser.add_argument("--list", action="store_true", help="list the built-in scenarios and exit")
    parser.add_argument(
        "--snr-db",
        type=finite_float(-100, 200),
        default=None,
        metavar="DB",
        help="override the per-sample SNR of the reference return (1 m, reflectivity 1)",
    )
    parser.add_argument(
        "--iq-order",
        choices=("IQ", "QI"),
        default=None,
        help="sample order in adc_data.bin: IQ (I first, Studio default) or QI (SDK SampleSwap 1)",
    )
    parser.add_argument(
        "--speed",
        type=finite_float(-50, 50),
        default=None,
        metavar="MPS",
        help="replace the speed profile by a constant forward speed, m/s",
    )
    parser.add_argument(
        "--speed-scale",
        type=finite_float(-100, 100),
        default=None,
        metavar="K",
        help="multiply the scenario's speed profile by K",
    )
    parser.add_argument(
        "--adc-bits", type=int, choices=(12, 14, 16), default=None, help="override the ADC bits"
    )
    parser.add_argument(
        "--write-scenario",
        type=output_path,
        default=None,
        metavar="PATH.toml",
        help="also write the (overridden) scenario as TOML to this path",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    add_force_argument(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from mmphase.errors import MmphaseError
    from mmphase.sim import SpeedProfile, get_scenario, list_scenarios, scenario_to_toml, simulate

    if args.list:
        rows = list_scenarios()
        width = max(len(name) for name, _ in rows)
        for name, description in rows:
            print(f"{name:<{width}}  {description}")
        return 0
    if args.directory is None:
        raise MmphaseError("give an output directory DIR (or --list)")
    scenario_file = Path(args.scenario) if args.scenario.endswith(".toml") else None
    scene_out = args.write_scenario
    in_dir = scene_out is not None and scene_out.absolute().parent == args.directory.absolute()
    if scene_out is not None:
        from mmphase.sim.recording import FILE_NAMES

        # the scenario file must not be one of the files simulate writes into DIR
        if in_dir and scene_out.name in FILE_NAMES.values():
            raise MmphaseError(f"--write-scenario {scene_out}: simulate writes that file into DIR")
    check_outputs(
        args,
        [("DIR", args.directory)]
        + ([] if in_dir and not args.directory.exists() else [("--write-scenario", scene_out)]),
        [("--config", args.config), ("--scenario", scenario_file)],
        directories=["DIR"],
        new_dirs=["DIR"],
    )
    if scene_out is not None:
        from mmphase.io.tables import output_format

        output_format(scene_out, None, ("toml",), "--write-scenario")
    scenario = get_scenario(args.scenario)
    if args.snr_db is not None:
        scenario = scenario.replace(noise=dataclasses.replace(scenario.noise, snr_db=args.snr_db))
    if args.config is not None:
        # a user's own waveform (SDK .cfg / Studio JSON) with the scenario's scene
        scenario = scenario.replace(config=load_config_from_args(args))
    elif args.radar_board is not None:
        from mmphase.sim.waveforms import for_board

        # the scenario's waveform on the board: its TX, RX and band
        scenario = scenario.replace(config=for_board(scenario.config, args.radar_board))
    config_changes = {}
    if args.iq_order is not None:
        config_changes["iq_swap"] = args.iq_order == "QI"
    if args.adc_bits is not None:
        config_changes["adc_bits"] = args.adc_bits
    if config_changes:
        scenario = scenario.replace(config=scenario.config.replace(**config_changes))
    motion = scenario.motion
    if args.speed is not None:
        motion = dataclasses.replace(motion, speed=SpeedProfile.constant(args.speed))
    if args.speed_scale is not None:
        motion = dataclasses.replace(motion, speed=motion.speed.scaled(args.speed_scale))
    scenario = scenario.replace(motion=motion)
    n_frames = args.frames if args.frames is not None else scenario.frames
    config = scenario.config.replace(num_frames=n_frames)
    config.check_device_limits()
    check_disk(args.directory, n_frames * config.frame_bytes, f"{n_frames} frames")
    # the synthesiser holds a few complex128 frame cubes and per-frame truth tables
    check_memory(8 * config.frame_values * 8, "one simulated frame")
    result = simulate(
        scenario,
        args.directory,
        frames=args.frames,
        seed=args.seed,
        progress=not args.quiet,
        force=args.force,
    )
    if args.write_scenario is not None:  # after DIR, which is built aside and moved whole
        from mmphase.files import atomic_path

        with atomic_path(args.write_scenario) as tmp:
            tmp.write_text(scenario_to_toml(scenario), encoding="utf-8")
    if not args.quiet:
        v = result.velocity_mps
        c = result.config
        print(
            f"wrote {result.directory}: scenario {scenario.name}, {result.frames} frames "
            f"({c.frame_bytes} bytes each), truth {v.min():.3f}..{v.max():.3f} m/s, "
            f"vicon time offset {result.time_offset_s:.3f} s",
            file=sys.stderr,
        )
    return 0
