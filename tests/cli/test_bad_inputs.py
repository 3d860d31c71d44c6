"""Bad inputs on every command: one line on stderr, exit 2, nothing changed or left behind.

Each case runs ``mmphase.cli.main`` in-process on a workspace of real files (a small
simulated recording, its config, truth, Vicon and IMU files, an estimate, a
write-protected file, a directory). For every case the suite checks that

- the exit status is 2;
- stderr holds exactly one line, ``mmphase <command>: error: ...`` (or
  ``mmphase <command> <action>: error: ...`` for argparse errors of ``dataset`` and
  ``radar``), which contains the expected words (the option or the problem), and no
  traceback;
- no file of the workspace changed (SHA-256 before and after), none appeared (no
  ``*.tmp``, no half-made output directory) and none disappeared;
- the case took less than :data:`MAX_SECONDS` and allocated less than :data:`MAX_MB`
  (``tracemalloc``, which numpy reports to).

How to add a command (a few lines)
----------------------------------
1. Add a base command line to :data:`BASE` (valid except for the option under test;
   placeholders below). Take care that the base is cheap and that it does not block
   (a live command must only ever be run with options that are refused).
2. Add its options to :data:`OPTIONS` as ``(command, option, value class)``; the value
   classes are in :data:`BAD_VALUES` (``finite>=0``, ``count>=1``, ``port``, ...). Each
   bad value of the class becomes one case, expected to name the option.
3. Add any other case (bad files, outputs that clash with inputs, cross-option checks) to
   :data:`CASES` as ``(argv template, expected words)``.

:func:`test_every_command_has_cases` fails for a command of ``mmphase.cli.COMMANDS``
without any row. A value class that several commands share (``mount``, ``still``,
``baud``, ...) is added once to :data:`BAD_VALUES`; an option's own extra bad values go
to :data:`_EXTRA`.

Placeholders: ``{ws}`` the workspace, ``{rec}`` the recording directory, ``{bin}`` its
capture, ``{cfg}`` its radar.cfg, ``{truth}`` groundtruth.csv, ``{vicon}`` vicon.csv,
``{imu}`` imu.csv, ``{est}`` an estimate CSV, ``{traj}`` a TUM trajectory, ``{ro}`` a
write-protected file, ``{sub}`` an existing directory, ``{bad}`` the directory of broken
input files (see :func:`_broken_files`), ``{camp}`` a campaign of one run (hard links to
the recording's files), ``{ronpz}`` a write-protected ``.npz`` file.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shlex
import socket
import stat
import time
import tracemalloc
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mmphase.cli import main
from mmphase.errors import MmphaseError
from mmphase.radar.load import load_config

MAX_SECONDS = 10.0
MAX_MB = 300.0

# ---------------------------------------------------------------- value classes
BAD_VALUES: dict[str, list[str]] = {
    "finite": ["nan", "inf", "-inf", "abc"],
    "db": ["nan", "inf", "-inf", "abc", "1e308", "-1e308", "201", "-101"],
    "finite>=0": ["nan", "inf", "-1", "abc"],
    "finite>0": ["nan", "inf", "0", "-1", "x"],
    "count>=1": ["0", "-1", "1.5", "1e3", "abc"],
    "index>=0": ["-1", "1.5", "abc"],
    "seed": ["-1", str(2**32), "abc"],
    "probability": ["nan", "-0.1", "1.5", "inf", "abc"],
    "port": ["70000", "-1", "abc", "65536"],
    "host": ["256.1.1.1", "no.such.host.invalid", ""],
    "host:port": ["256.1.1.1:4098", "127.0.0.1:70000", "127.0.0.1:abc", "127.0.0.1:0"],
    "udp-url": ["udp://127.0.0.1", "http://127.0.0.1:5000", "udp://256.1.1.1:5000"],
    "bytes": ["1e11", "0", "-5", "99999999999", "abc"],
    "angle": ["nan", "0", "91", "-5", "inf"],
    "spread": ["nan", "inf", "-1", "85", "90", "abc"],
    "accel": ["nan", "inf", "0", "-1", "101", "abc"],
    "gravity": ["nan", "inf", "0", "9.6", "10", "abc"],
    "choice": ["nope"],
    "mount": ["nan,0", "1", "1,2,3,4", "0,0,181", "0,0,-180.5", "inf,0", "a,b", "0,0,nan", ""],
    "still": ["nan", "0", "-1", "5:2", "a:b", "inf", "1:inf"],
    "extrinsic": ["1,2,3", "nan,0,0,0,0,0", "11,0,0,0,0,0", "0,0,0,0,0,361", "a,b,c,d,e,f", ""],
    "baud": ["0", "-1", "12000001", "abc", "1.5"],
    "view-address": ["256.1.1.1:8765", "127.0.0.1:70000", "70000", "no.such.host.invalid:1"],
    "path": [""],
}

# a valid command line per command, except for the option under test
BASE: dict[str, str] = {
    "info": "info --config {cfg}",
    "simulate": "simulate {ws}/new_sim --quiet --frames 2",
    "estimate": "estimate {rec} -q --out {ws}/new_est.csv",
    "truth": "truth {vicon} --config {cfg} --out {ws}/new_truth.csv",
    "imu": "imu {imu} --out {ws}/new_imu.csv",
    "evaluate": "evaluate --estimate {est} --truth {truth} --config {cfg} --out {ws}/new_ev "
    "--no-figures",
    "demo": "demo {ws}/new_demo --quick --no-figures",
    # never run valid: every case below is refused before it would listen or send
    "stream": "stream --config {cfg} --host 127.0.0.1 --data-port 0 --no-json --idle-exit 0.1",
    "replay": "replay {rec} --config {cfg} --frames 1 --rate 0",
    "odometry": "odometry {est} --out {ws}/new_traj.tum",
    # refused anyway: the HDF5 file does not exist (options are checked before it)
    "dataset": "dataset hdf5 {ws}/nope.h5 --config {cfg} --out {ws}/new_ds",
    # refused anyway: the serial port does not exist
    "radar": "radar stop --port {ws}/no_such_tty",
    "record": "record {ws}/new_rec --config {cfg} --host 127.0.0.1 --data-port 0 --idle-exit 0.1",
    "calibrate": "calibrate {rec} --straight --out {ws}/new_calib.json -q",
    # --check: no Dask cluster even if a value were wrongly accepted
    "batch": "batch {camp} --out {ws}/new_batch --check -q",
    "simulate-campaign": "simulate-campaign {ws}/new_camp --runs-per-band 1 --frames 5 "
    "--scenario default --quiet",
    "heatmap": "heatmap {rec} --out {ws}/new_maps -q --png 0",
    # every case is refused before JAX is imported
    "learned": "learned train {camp} --out {ws}/new_model.npz -q",
}

_ESTIMATOR = [
    ("--peaks", "count>=1"),
    ("--min-range", "finite>=0"),
    ("--max-range", "finite>0"),
    ("--gate-bins", "finite>0"),
    ("--min-snr", "db"),
    ("--max-angle", "angle"),
    ("--profile-loops", "count>=1"),
    ("--workers", "count>=1"),
    ("--window", "choice"),
    ("--detector", "choice"),
]

OPTIONS: list[tuple[str, str, str]] = [
    ("info", "--packet-headers", "choice"),
    ("info", "--layout", "choice"),
    ("simulate", "--frames", "count>=1"),
    ("simulate", "--seed", "seed"),
    ("simulate", "--snr-db", "finite"),
    ("simulate", "--speed", "finite"),
    ("simulate", "--speed-scale", "finite"),
    ("simulate", "--adc-bits", "choice"),
    ("simulate", "--iq-order", "choice"),
    ("estimate", "--start", "index>=0"),
    ("estimate", "--frames", "count>=1"),
    ("estimate", "--method", "choice"),
    ("estimate", "--format", "choice"),
    *[("estimate", o, c) for o, c in _ESTIMATOR],
    ("truth", "--max-gap", "finite>=0"),
    ("truth", "--smooth", "finite>0"),
    ("truth", "--max-offset", "finite>0"),
    ("truth", "--time-offset", "finite"),
    ("truth", "--frames", "count>=1"),
    ("truth", "--align", "choice"),
    ("imu", "--time-offset", "finite"),
    ("imu", "--frames", "count>=1"),
    ("imu", "--still", "finite>0"),
    ("imu", "--orientation", "choice"),
    ("evaluate", "--max-gap", "finite>=0"),
    ("evaluate", "--smooth", "finite>0"),
    ("evaluate", "--time-offset", "finite"),
    ("evaluate", "--max-offset", "finite>0"),
    ("evaluate", "--bands", "finite>0"),
    ("demo", "--frames", "count>=1"),
    ("demo", "--seed", "seed"),
    ("stream", "--host", "host"),
    ("stream", "--data-port", "port"),
    ("stream", "--frames", "count>=1"),
    ("stream", "--max-loss", "probability"),
    ("stream", "--publish", "udp-url"),
    ("stream", "--timeout", "finite>0"),
    ("stream", "--idle-exit", "finite>0"),
    ("stream", "--queue", "count>=1"),
    ("stream", "--rcvbuf", "bytes"),
    ("stream", "--board", "host:port"),
    ("stream", "--dca", "host:port"),
    ("stream", "--config-port", "port"),
    ("stream", "--packet-delay-us", "finite>=0"),
    ("stream", "--control-timeout", "finite>0"),
    ("stream", "--method", "choice"),
    *[("stream", o, c) for o, c in _ESTIMATOR],
    ("replay", "--dest", "host:port"),
    ("replay", "--mbps", "finite>0"),
    ("replay", "--frames", "count>=1"),
    ("replay", "--loss", "probability"),
    ("replay", "--reorder", "probability"),
    ("replay", "--duplicate", "probability"),
    ("replay", "--garbage", "probability"),
    ("replay", "--seed", "seed"),
    ("replay", "--control-port", "port"),
    ("replay", "--control-host", "host"),
    # options added after the first round
    ("info", "--capture", "path"),
    ("info", "--plot", "path"),
    ("estimate", "--time-base", "choice"),
    ("estimate", "--frame-times", "path"),
    ("truth", "--motion", "choice"),
    ("truth", "--mount", "mount"),
    ("evaluate", "--rpe-delta-m", "finite>0"),
    ("evaluate", "--rpe-delta-s", "finite>0"),
    ("evaluate", "--min-speed", "finite>=0"),
    ("evaluate", "--trajectory-align", "choice"),
    ("evaluate", "--truth-trajectory", "path"),
    ("stream", "--foxglove", "view-address"),
    ("stream", "--record", "path"),
    ("stream", "--radar-baud", "baud"),
    ("stream", "--radar-port", "path"),
    ("stream", "--radar-timeout", "finite>0"),
    ("odometry", "--format", "choice"),
    ("odometry", "--table", "path"),
    ("odometry", "--imu", "path"),
    ("odometry", "--imu-still", "still"),
    ("odometry", "--imu-time-offset", "finite"),
    ("odometry", "--mount", "mount"),
    ("odometry", "--platform", "choice"),
    ("odometry", "--frame", "choice"),
    ("odometry", "--layout", "choice"),
    ("odometry", "--substeps", "count>=1"),
    ("odometry", "--time-base", "choice"),
    ("odometry", "--frame-times", "path"),
    ("odometry", "--motion", "choice"),
    ("odometry", "--imu-extrinsic", "extrinsic"),
    ("odometry", "--gyro-walk", "finite>0"),
    ("odometry", "--accel-walk", "finite>0"),
    ("odometry", "--gravity", "gravity"),
    ("dataset", "--out", "path"),
    ("radar", "--baud", "baud"),
    ("radar", "--timeout", "finite>0"),
    ("radar", "--port", "path"),
    ("record", "--frames", "count>=1"),
    ("record", "--seconds", "finite>0"),
    ("record", "--host", "host"),
    ("record", "--data-port", "port"),
    ("record", "--timeout", "finite>0"),
    ("record", "--idle-exit", "finite>0"),
    ("record", "--rcvbuf", "bytes"),
    ("record", "--board", "host:port"),
    ("record", "--dca", "host:port"),
    ("record", "--config-port", "port"),
    ("record", "--packet-delay-us", "finite>=0"),
    ("record", "--control-timeout", "finite>0"),
    ("record", "--radar-baud", "baud"),
    ("record", "--radar-timeout", "finite>0"),
    ("record", "--layout", "choice"),
    # options and commands merged in the second round
    ("estimate", "--motion", "choice"),
    ("estimate", "--platform", "choice"),
    ("estimate", "--mount", "mount"),
    ("estimate", "--elevation-spread", "spread"),
    ("estimate", "--max-accel", "accel"),
    ("estimate", "--calibration", "path"),
    ("estimate", "--model", "path"),
    ("estimate", "--imu", "path"),
    ("calibrate", "--passes", "count>=1"),
    ("calibrate", "--start", "index>=0"),
    ("calibrate", "--frames", "count>=1"),
    ("calibrate", "--min-range", "finite>=0"),
    ("calibrate", "--layout", "choice"),
    ("calibrate", "--out", "path"),
    ("calibrate", "--truth", "path"),
    ("batch", "--out", "path"),
    ("batch", "--workers", "count>=1"),
    ("batch", "--scheduler", "host:port"),
    ("batch", "--chunk-frames", "count>=1"),
    ("batch", "--overlap", "index>=0"),
    ("batch", "--bands", "finite>0"),
    ("batch", "--motion", "choice"),
    ("batch", "--platform", "choice"),
    ("batch", "--mount", "mount"),
    ("batch", "--elevation-spread", "spread"),
    ("stream", "--elevation-spread", "spread"),
    ("batch", "--max-accel", "accel"),
    ("stream", "--max-accel", "accel"),
    ("batch", "--calibration", "path"),
    ("simulate-campaign", "--runs-per-band", "count>=1"),
    ("simulate-campaign", "--motion", "choice"),
    ("simulate-campaign", "--runs-per-scenario", "count>=1"),
    ("simulate-campaign", "--frames", "count>=1"),
    ("simulate-campaign", "--seed", "seed"),
    ("heatmap", "--start", "index>=0"),
    ("heatmap", "--frames", "count>=1"),
    ("heatmap", "--png", "index>=0"),
    ("heatmap", "--n-range", "count>=1"),
    ("heatmap", "--n-azimuth", "count>=1"),
    ("heatmap", "--range-step", "finite>0"),
    ("heatmap", "--max-azimuth", "angle"),
    ("heatmap", "--doppler-loops", "count>=1"),
    ("heatmap", "--out", "path"),
    ("learned", "--epochs", "count>=1"),
    ("learned", "--steps-per-epoch", "count>=1"),
    ("learned", "--seq-len", "count>=1"),
    ("learned", "--batch", "count>=1"),
    ("learned", "--lr", "finite>0"),
    ("learned", "--val-fraction", "probability"),
    ("learned", "--seed", "seed"),
    ("learned", "--init", "path"),
    ("learned", "--out", "path"),
]

# values a class accepts that are still bad for this option (not in the class list)
_EXTRA = {
    ("stream", "--packet-delay-us"): ["1e6"],
    ("replay", "--rate"): ["nan", "-1", "abc"],
    ("replay", "--drop"): ["-1", "abc", str(2**32)],
    ("imu", "--still"): ["5:2", "a:b", "-1:3"],
    ("evaluate", "--bands"): ["0.3,0.1", "0.1", "nan,0.3"],
    ("odometry", "--substeps"): ["10001"],
    ("radar", "--timeout"): ["3601"],
    ("record", "--packet-delay-us"): ["1e6"],
    ("record", "--seconds"): ["1e308"],
    ("estimate", "--mount"): ["1000,0", "0,-100.5"],
    ("calibrate", "--passes"): ["11"],
    ("batch", "--workers"): ["100000"],
    ("batch", "--scheduler"): ["ftp://127.0.0.1:8786", "nohostport", "tcp://256.1.1.1:8786"],
    ("batch", "--bands"): ["0.3,0.1", "0.1", "nan,0.3"],
    ("simulate-campaign", "--frames"): ["4", "65536"],
    ("simulate-campaign", "--runs-per-scenario"): ["1001"],
    ("batch", "--mount"): ["1000,0", "0,-100.5"],
    ("heatmap", "--n-range"): ["1", "4097"],
    ("heatmap", "--n-azimuth"): ["1", "1025"],
    ("heatmap", "--doppler-loops"): ["1"],
    ("learned", "--seq-len"): ["1"],
    ("learned", "--lr"): ["2"],
    ("learned", "--val-fraction"): ["1"],
}

# (argv template, words the one error line must contain)
CASES: list[tuple[str, str]] = [
    # --- configs: device limits, malformed, silently wrong
    ("info --config {ws}/nope.cfg", "config file not found"),
    ("info --config {sub}", "cannot read config"),
    ("info --config {bin}", "not a text file"),
    ("info --config {bad}/huge_samples.cfg", "at most 1024 (AWR1843 limit)"),
    ("info --config {bad}/huge_loops.cfg", "at most 255 (AWR1843 limit)"),
    ("info --config {bad}/huge_chirps.cfg", "AWR1843 limit"),
    ("info --config {bad}/freq.cfg", "outside 76-81 GHz"),
    ("info --config {bad}/rate.cfg", "ksps"),
    ("info --config {bad}/period.cfg", "frame period"),
    ("info --config {bad}/dup_profile.cfg", "profileCfg 0 is defined again"),
    ("info --config {bad}/dup_chirp.cfg", "overlaps chirpCfg"),
    ("info --config {bad}/latin1_code.cfg", ":3: a byte that is not UTF-8"),
    ("info --config {bad}/list.mmwave.json", "JSON is not an object"),
    ("info --config {bad}/string.json", "JSON is not an object"),
    ("info --config {bad}/deep.json", "nested more than"),
    ("info --config {bad}/long_line.cfg", "is not a number"),
    ("info --config {cfg} --capture {bad}/cap_Raw_0.bin", "cap_Raw_1.bin: missing"),
    ("info --config {cfg} --capture {ws}/nope.bin", "not found"),
    # --- scenes
    ("simulate {ws}/new_sim --scenario {bad}/loops.toml", "at most 255"),
    ("simulate {ws}/new_sim --scenario {bad}/frames.toml", "at most 65535"),
    ("simulate {ws}/new_sim --scenario {ws}/nope.toml", "nope.toml"),
    ("simulate {ws}/new_sim --scenario {bad}/deep.toml", "nested too deeply"),
    (
        "evaluate --estimate {bad}/deep.jsonl --truth {truth} --config {cfg} --out {ws}/ev",
        "nested too deeply",
    ),
    ("simulate {ws}/new_sim --scenario no-such-scenario", "no-such-scenario"),
    # --- outputs that would destroy data
    ("simulate {cfg} --frames 2 --quiet", "not a directory"),
    ("simulate {rec} --config {cfg} --frames 2 --quiet", "would overwrite the input"),
    ("simulate {ws}/new_sim --write-scenario {sub}", "is a directory"),
    ("simulate {ws}/new_sim --write-scenario {ws}/missing/s.toml", "does not exist"),
    ("simulate {ws}/new_sim --write-scenario {ro}", "write-protected"),
    ("simulate {ws}/new_sim --write-scenario {ws}/new_sim/radar.cfg", "simulate writes"),
    ("estimate {rec} --out {bin}", "is the input RECORDING"),
    ("estimate {rec} --out {cfg}", "is the input --config"),
    ("estimate {rec} --out {ws}/link_to_cfg", "is the input --config"),
    ("estimate {rec} --out {ws}/hardlink_to_bin", "is the input RECORDING"),
    ("estimate {rec} --out {sub}", "is a directory"),
    ("estimate {rec} --out {ws}/missing/e.csv", "does not exist"),
    ("estimate {rec} --out {ro}", "write-protected"),
    ("estimate {rec} --out {ws}/e.csv --reflectors {ws}/e.csv", "is also --out"),
    ("estimate {rec} --out {est} --reflectors {est}", "is also --out"),
    ("estimate {rec} --format jsonl", "needs --out"),
    ("estimate {rec} --out ''", "must be a file name"),
    # --- cross-option checks before any work
    # Python < 3.12 would store [] for the value "--"
    ("estimate {rec} --min-range=--", "--min-range: must be a finite number >= 0, got '--'"),
    ("odometry {est} --out {ws}/t.tum --substeps=--", "--substeps: must be an integer"),
    ("stream --config {cfg} --data-port=--", "--data-port: must be a port"),
    ("estimate {rec} --min-range 5 --max-range 2", "must be below --max-range"),
    ("estimate {rec} --min-range 1e6", "beyond the max range"),
    ("estimate {rec} --start 1000", "the recording has"),
    ("estimate {ws}/nope.bin --config {cfg}", "not found"),
    ("truth {vicon} --config {cfg} --out {vicon}", "is the input TRUTH"),
    ("truth {vicon} --config {cfg} --out {cfg}", "is the input --config"),
    ("truth {vicon} --config {cfg} --out {sub}", "is a directory"),
    ("truth {vicon} --config {cfg} --out {ro}", "write-protected"),
    ("truth {bad}/vicon_jump.csv --config {cfg} --out {ws}/t.csv", "frame number jumps"),
    ("truth {bad}/long_cell.csv --config {cfg} --out {ws}/t.csv", "malformed CSV"),
    ("truth {ws}/nope.csv --config {cfg} --out {ws}/t.csv", "not found"),
    ("imu {imu} --out {imu}", "is the input IMU.csv"),
    ("imu {imu} --out {ws}/i.csv --frames 3", "--frames needs --config"),
    ("imu {bad}/long_cell.csv --out {ws}/i.csv", "malformed CSV"),
    ("evaluate --estimate {est} --truth {truth} --config {cfg} --out {est}", "not a directory"),
    ("evaluate --estimate {est} --truth {truth} --config {cfg} --out -", "not -"),
    (
        "evaluate --estimate {bad}/long_cell.csv --truth {truth} --config {cfg} --out {ws}/ev",
        "malformed CSV",
    ),
    ("demo {cfg} --quick", "not a directory"),
    ("demo - --quick", "cannot go to stdout"),
    ("simulate - --frames 2", "cannot go to stdout"),
    ("estimate {rec} --out {ws}/e.csv --reflectors -", "cannot go to stdout"),
    ("stream --config {cfg} --out - --data-port 0", "cannot go to stdout"),
    ("demo {ws}/new_demo --scenario no-such-scenario --quick", "no-such-scenario"),
    ("stream --config {cfg} --out {cfg} --data-port 0", "is the input --config"),
    ("stream --config {cfg} --out {sub} --data-port 0", "is a directory"),
    ("stream --config {cfg} --out {ro} --data-port 0", "write-protected"),
    ("stream --config {cfg} --queue 100000000 --data-port 0", "memory"),
    ("replay {ws}/nope.bin --config {cfg}", "not found"),
    ("replay {rec} --config {cfg} --frames 1000", "add --loop"),
    # --- info, estimate, truth, evaluate, stream: options added after the first round
    ("info --config {cfg} --json --capture {ws}/nope.bin", "not found"),
    ("estimate {rec} --out {ws}/e.csv --time-base wallclock", "apply to ROS 2 output"),
    ("estimate {rec} --out {ws}/e.mcap --frame-id ''", "must be non-empty"),
    ("estimate {rec} --out {ws}/e.mcap --frame-id 'a b'", "must be non-empty"),
    ("estimate {rec} --out {ws}/e.mcap --time-base wallclock", "has no frame-time log"),
    (
        "estimate {rec} --out {ws}/e.mcap --time-base wallclock --frame-times {ws}/nope.csv",
        "nope.csv: not a file",
    ),
    ("estimate {rec} --out {ws}/e.mcap --frame-times {truth}", "add that option"),
    ("estimate {rec} --out {ws}/e.mcap --time-base wallclock --frame-times {sub}", "not a file"),
    (
        "estimate {rec} --out {est} --time-base wallclock --frame-times {est} --format mcap",
        "is the input --frame-times",
    ),
    ("estimate {rec} -q --out {ws}/e.csv --elevation-spread 3", "needs --motion planar or 3d"),
    ("estimate {rec} -q --out {ws}/e.csv --max-accel 3", "--max-accel needs --motion planar"),
    ("batch {camp} --out {ws}/b --check -q --elevation-spread 3", "needs --motion planar or 3d"),
    (
        "stream --config {cfg} --host 127.0.0.1 --data-port 0 --elevation-spread 3",
        "needs --motion planar or 3d",
    ),
    ("truth {vicon} --config {cfg} --out {ws}/t.csv --mount 0,0", "need --motion planar"),
    (
        "truth {vicon} --config {cfg} --out {est} --motion planar --marker-layout {est}",
        "is the input --marker-layout",
    ),
    (
        "truth {vicon} --config {cfg} --out {ws}/t.csv --motion planar --marker-layout "
        "{ws}/nope.json",
        "nope.json",
    ),
    (
        "evaluate --estimate {est} --truth {truth} --config {cfg} --out {ws}/ev "
        "--truth-trajectory {traj}",
        "--truth-trajectory needs --trajectory",
    ),
    (
        "evaluate --estimate {est} --truth {truth} --config {cfg} --out {ws}/ev "
        "--trajectory {ws}/nope.tum --truth-trajectory {traj}",
        "nope.tum",
    ),
    ("stream --config {cfg} --data-port 0 --record {cfg}", "exists and is not a directory"),
    ("stream --config {cfg} --data-port 0 --record {rec}", "would overwrite the input"),
    ("stream --config {cfg} --data-port 0 --record {bad}", "not empty"),
    ("stream --config {cfg} --data-port 0 --record -", "cannot go to stdout"),
    ("stream --config {cfg} --data-port 0 --record {ws}/missing/r", "does not exist"),
    (
        "stream --config {cfg} --host 127.0.0.1 --data-port 0 --radar-port {ws}/no_such_tty",
        "no_such_tty",
    ),
    (
        "stream --config {cfg} --host 127.0.0.1 --data-port 0 --out {ws}/s.csv "
        "--record {ws}/r --radar-port {ws}/no_such_tty",
        "no_such_tty",
    ),
    # --- odometry
    ("odometry {est} --out {est}", "is the input EST.csv"),
    ("odometry {est} --out {ws}/t.tum --motion 6dof", "--motion 6dof needs --imu"),
    ("odometry {est} --out {ws}/t.tum --imu-extrinsic 0,0,0,0,0,0", "needs --motion 6dof"),
    ("odometry {est} --out {ws}/t.tum --gyro-walk 1e-5", "--gyro-walk needs --motion 6dof"),
    ("odometry {est} --out {ws}/t.tum --gravity 9.81", "--gravity needs --motion 6dof"),
    ("odometry {est} --out {sub}", "is a directory"),
    ("odometry {est} --out {ws}/missing/t.tum", "does not exist"),
    ("odometry {est} --out {ro}", "write-protected"),
    ("odometry {est} --out {ws}/t.tum --table {ws}/t.tum", "is also --out"),
    ("odometry {est} --out {ws}/t.tum --imu {imu} --table {imu}", "is the input --imu"),
    ("odometry {est} --out {cfg} --config {cfg}", "is the input --config"),
    ("odometry {est} --out -", "cannot go to stdout"),
    ("odometry {ws}/nope.csv --out {ws}/t.tum", "not found"),
    ("odometry {sub} --out {ws}/t.tum", "is a directory"),
    ("odometry {est} --out {ws}/t.tum --imu {ws}/nope.csv", "not found"),
    ("odometry {est} --out {ws}/t.tum --imu-still 3", "--imu-still needs --imu"),
    ("odometry {est} --out {ws}/t.tum --imu {imu} --imu-still 1000", "after the IMU log"),
    ("odometry {est} --out {ws}/t.tum --frame platform", "--frame platform needs --mount"),
    ("odometry {est} --out {ws}/t.tum --platform diff-drive", "needs --mount"),
    ("odometry {est} --out {ws}/t.tum --platform diff-drive --mount 0,0.1", "FWD != 0"),
    ("odometry {bad}/long_cell.csv --out {ws}/t.tum", "long_cell.csv"),
    ("odometry {est} --out {ws}/t.tum --config {bad}/huge_loops.cfg", "AWR1843 limit"),
    ("odometry {est} --out {ws}/t.tum --time-base wallclock", "apply to ROS 2 output"),
    ("odometry {est} --out {ws}/t.csv --frame-times {truth}", "apply to ROS 2 output"),
    ("odometry {est} --out {ws}/t.mcap --time-base wallclock", "has no frame-time log"),
    (
        "odometry {est} --out {ws}/t.mcap --time-base wallclock --frame-times {ws}/nope.csv",
        "nope.csv: not a file",
    ),
    ("odometry {est} --out {ws}/t.mcap --frame-times {truth}", "add that option"),
    ("odometry {est} --out {ws}/t.db3 --time-base wallclock --frame-times {sub}", "not a file"),
    (
        "odometry {est} --out {truth} --time-base wallclock --frame-times {truth} --format mcap",
        "is the input --frame-times",
    ),
    (
        "odometry {est} --out {ws}/t.mcap --time-base wallclock --frame-times {est}",
        "no wall-clock column",
    ),
    # --- dataset
    ("dataset coloradar {ws}/nope --out {ws}/ds", "not a directory"),
    ("dataset coloradar {rec} --out {ws}/ds", "give --calib"),
    ("dataset coloradar {rec} --out {rec}", "would overwrite the input"),
    ("dataset coloradar {rec} --out {sub}", "exists; give a new directory"),
    ("dataset coloradar {rec} --out {cfg}", "exists and is not a directory"),
    ("dataset coloradar {rec} --out -", "cannot go to stdout"),
    ("dataset coloradar {rec} --out {ws}/missing/ds", "does not exist"),
    ("dataset hdf5 {ws}/nope.h5 --config {cfg} --out {ws}/ds", "not found"),
    ("dataset hdf5 {cfg} --config {cfg} --out {ws}/ds", "not a readable HDF5 file"),
    ("dataset hdf5 {bin} --config {bad}/huge_loops.cfg --out {ws}/ds", "AWR1843 limit"),
    ("dataset hdf5 {bin} --config {cfg} --out {rec}", "would overwrite the input"),
    ("dataset rosbag {ws}/nope.bag --out {ws}/ds", "nope.bag"),
    ("dataset rosbag {cfg} --out {ws}/ds", "radar.cfg"),
    ("dataset nope", "invalid choice"),
    # --- radar (a serial port that does not exist)
    ("radar stop --port {ws}/no_such_tty", "no_such_tty"),
    ("radar start --port {ws}/no_such_tty --baud 921600", "no_such_tty"),
    ("radar configure --port {ws}/no_such_tty --config {cfg}", "no_such_tty"),
    ("radar configure --port {ws}/no_such_tty --config {ws}/nope.cfg", "not found"),
    ("radar configure --port {ws}/no_such_tty --config {bad}/huge_loops.cfg", "AWR1843 limit"),
    ("radar configure --port {ws}/no_such_tty --config {bad}/list.mmwave.json", "not an object"),
    ("radar nope", "invalid choice"),
    # --- record (never listens: each is refused first)
    ("record {cfg} --config {cfg} --data-port 0", "exists and is not a directory"),
    ("record {rec} --config {cfg} --data-port 0", "would overwrite the input"),
    ("record {bad} --config {cfg} --data-port 0", "not empty"),
    ("record - --config {cfg} --data-port 0", "cannot go to stdout"),
    ("record {ws}/missing/r --config {cfg} --data-port 0", "does not exist"),
    ("record {ws}/r --config {bad}/huge_loops.cfg --data-port 0", "AWR1843 limit"),
    ("record {ws}/r --config {ws}/nope.cfg --data-port 0", "config file not found"),
    ("record {ws}/r --config {cfg} --frames 2 --seconds 1", "not allowed with"),
    (
        "record {ws}/r --config {cfg} --host 127.0.0.1 --data-port 0 --radar-port {ws}/no_such_tty",
        "no_such_tty",
    ),
    # --- estimate: motion model, calibration, learned method
    ("estimate {rec} --out {ws}/e.csv --model {ronpz}", "--model needs --method learned"),
    ("estimate {rec} --out {ws}/e.csv --imu {imu}", "--imu needs --method learned"),
    ("estimate {rec} --out {ws}/e.csv --method doppler --calibration {est}", "--method phase"),
    ("estimate {rec} --method learned --imu {imu} --out {imu}", "is the input --imu"),
    ("estimate {rec} --method learned --model {ronpz} --out {ronpz}", "write-protected"),
    ("estimate {rec} --calibration {est} --out {est}", "is the input --calibration"),
    ("estimate {rec} --method learned --model {ws}/nope.npz", "--model"),
    ("estimate {rec} --method learned --imu {ws}/nope.csv", "--imu"),
    ("estimate {rec} --method learned --imu {sub}", "not a file"),
    ("estimate {rec} --calibration {ws}/nope.json", "--calibration"),
    ("estimate {rec} --calibration {cfg}", "radar.cfg"),
    ("estimate {rec} --motion planar --platform diff-drive", "needs --mount"),
    ("estimate {rec} --platform diff-drive --mount 0.3,0", "needs --motion planar or 3d"),
    ("estimate {rec} --motion planar --mount 0.3,0", "--platform diff-drive only"),
    ("estimate {rec} --motion planar --method doppler", "needs --method phase"),
    ("estimate {rec} --motion planar --method learned", "write vx and vy without --motion"),
    # --- calibrate
    ("calibrate {rec} --straight --out {cfg}", "is the input --config"),
    ("calibrate {rec} --straight --out {bin}", "is the input RECORDING"),
    ("calibrate {rec} --truth {truth} --out {truth}", "is the input --truth"),
    ("calibrate {rec} --straight --out {sub}", "is a directory"),
    ("calibrate {rec} --straight --out {ws}/missing/c.json", "does not exist"),
    ("calibrate {rec} --straight --out {ro}", "write-protected"),
    ("calibrate {rec} --straight --out -", "cannot go to stdout"),
    ("calibrate {rec} --out {ws}/c.json", "one of the arguments --truth --straight"),
    ("calibrate {rec} --straight --truth {truth} --out {ws}/c.json", "not allowed with"),
    ("calibrate {ws}/nope.bin --config {cfg} --straight --out {ws}/c.json", "not found"),
    ("calibrate {rec} --straight --out {ws}/c.json --truth {ws}/nope.csv", "not allowed"),
    ("calibrate {rec} --truth {ws}/nope.csv --out {ws}/c.json", "nope.csv"),
    ("calibrate {rec} --straight --out {ws}/c.json --start 1000", "the recording has"),
    # --- batch (every case is refused before a Dask cluster starts)
    ("batch {camp} --out {camp}", "inside the campaign"),
    ("batch {camp} --out {camp}/r1/out", "inside the campaign"),
    ("batch {camp} --out {cfg}", "exists and is not a directory"),
    ("batch {camp} --out {ws}/missing/o", "parent directory does not exist"),
    ("batch {camp} --out -", "cannot go to stdout"),
    ("batch {camp} --out {ws}/o --methods phase,phase", "repeats"),
    ("batch {camp} --out {ws}/o --methods nope", "nope"),
    ("batch {ws}/nope --out {ws}/o", "no such campaign"),
    ("batch {camp} --out {ws}/o --workers 2 --scheduler tcp://127.0.0.1:8786", "not allowed"),
    ("batch {camp} --out {ws}/o --motion planar --platform diff-drive", "needs --mount"),
    ("batch {camp} --out {ws}/o --platform diff-drive --mount 0.3,0", "needs --motion planar"),
    ("batch {camp} --out {ws}/o --motion planar --mount 0.3,0", "--platform diff-drive only"),
    ("batch {camp} --out {ws}/o --motion planar --methods doppler", "add phase to --methods"),
    ("batch {camp} --out {ws}/o --calibration {cfg} --methods imu", "add phase to --methods"),
    ("batch {camp} --out {ws}/o --calibration {ws}/nope.json", "--calibration"),
    ("batch {camp} --out {ws}/o --calibration {sub}", "--calibration"),
    ("batch {camp} --out {ws}/o --calibration {cfg}", "not a calibration JSON"),
    ("batch {camp} --out {ws}/o --calibration {truth}", "not a calibration JSON"),
    # --- simulate-campaign
    ("simulate-campaign {cfg} --frames 5", "exists and is not a directory"),
    ("simulate-campaign - --frames 5", "cannot go to stdout"),
    ("simulate-campaign {ws}/missing/c --frames 5", "parent directory does not exist"),
    ("simulate-campaign {ws}/c --seed 4294967295", "would pass 2**32-1"),
    ("simulate-campaign {ws}/c --frames 5 --scenario no-such-scenario", "no-such-scenario"),
    ("simulate-campaign {ws}/c --frames 5 --scenario {bad}/loops.toml", "at most 255"),
    ("simulate-campaign {ws}/c --motion planar --runs-per-band 2", "--runs-per-scenario"),
    ("simulate-campaign {ws}/c --motion planar --scenario default", "use --scenarios"),
    ("simulate-campaign {ws}/c --runs-per-scenario 2", "needs --motion planar"),
    ("simulate-campaign {ws}/c --scenarios diff-drive-turn", "needs --motion planar"),
    ("simulate-campaign {ws}/c --motion planar --scenarios no-such-scenario", "no-such-scenario"),
    ("simulate-campaign {ws}/c --motion planar --scenarios turn,,crawl", "an empty name"),
    ("simulate-campaign {ws}/c --motion planar --scenarios turn,turn", "repeats"),
    ("simulate-campaign {ws}/c --motion planar --scenarios {bad}/loops.toml", "at most 255"),
    ("simulate-campaign {ws}/c --motion planar --seed 4294967295", "would pass 2**32-1"),
    # --- heatmap
    ("heatmap {rec} --out {cfg}", "exists and is not a directory"),
    ("heatmap {rec} --out {ws}/missing/m", "parent directory does not exist"),
    ("heatmap {rec} --out -", "cannot go to stdout"),
    ("heatmap {rec} --out {ws}/m --start 1000", "the recording has"),
    ("heatmap {ws}/nope.bin --config {cfg} --out {ws}/m", "not found"),
    ("heatmap {rec} --config {bad}/huge_loops.cfg --out {ws}/m", "AWR1843 limit"),
    # --- learned train (refused before JAX is imported)
    ("learned train {camp} --out {ws}/m.txt", "must end in .npz"),
    ("learned train {camp} --out {ws}/missing/m.npz", "does not exist"),
    ("learned train {camp} --out {ronpz}", "write-protected"),
    ("learned train {camp} --out {ronpz} --init {ronpz}", "write-protected"),
    ("learned train {camp} --out {ws}/m.npz --init {ws}/nope.npz", "not found"),
    ("learned train {cfg} --out {ws}/m.npz", "not a directory"),
    ("learned train {ws}/nope --out {ws}/m.npz", "not a directory"),
    ("learned train {camp} --out {ws}/m.npz --epochs=--", "--epochs: must be an integer"),
    ("learned nope", "invalid choice"),
]


# ---------------------------------------------------------------- workspace
_SHA_CACHE: dict[tuple, str] = {}


def _sha(path: Path) -> str:
    """SHA-256 of a file (cached while its size, times and inode stay the same)."""
    st_ = path.stat()
    key = (str(path), st_.st_size, st_.st_mtime_ns, st_.st_ctime_ns, st_.st_ino)
    if key not in _SHA_CACHE:
        _SHA_CACHE[key] = hashlib.sha256(path.read_bytes()).hexdigest()
    return _SHA_CACHE[key]


def _snapshot(root: Path) -> dict[str, str]:
    out = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        out[rel] = "<dir>" if p.is_dir() and not p.is_symlink() else _sha(p)
    return out


def _broken_files(bad: Path, cfg_text: str) -> None:
    """Inputs that must each be refused with a precise message."""

    def with_line(prefix: str, line: str) -> str:
        return "\n".join(line if ln.startswith(prefix) else ln for ln in cfg_text.splitlines())

    prof = next(ln for ln in cfg_text.splitlines() if ln.startswith("profileCfg")).split()
    frame = next(ln for ln in cfg_text.splitlines() if ln.startswith("frameCfg")).split()

    def profile(**k: str) -> str:
        p = list(prof)
        for idx, v in k.items():
            p[int(idx[1:])] = v
        return with_line("profileCfg", " ".join(p))

    (bad / "huge_samples.cfg").write_text(profile(i10=str(10**12)))
    (bad / "freq.cfg").write_text(profile(i2="60"))
    (bad / "rate.cfg").write_text(profile(i11="99999"))
    f = list(frame)
    f[3] = str(10**9)
    (bad / "huge_loops.cfg").write_text(with_line("frameCfg", " ".join(f)))
    f = list(frame)
    f[2] = str(10**9)
    (bad / "huge_chirps.cfg").write_text(with_line("frameCfg", " ".join(f)))
    f = list(frame)
    f[5] = "5000"
    (bad / "period.cfg").write_text(with_line("frameCfg", " ".join(f)))
    (bad / "dup_profile.cfg").write_text(cfg_text + "\n" + " ".join(prof) + "\n")
    chirp = next(ln for ln in cfg_text.splitlines() if ln.startswith("chirpCfg"))
    (bad / "dup_chirp.cfg").write_text(cfg_text + "\n" + chirp + "\n")
    lines = cfg_text.splitlines()
    lines.insert(2, "sensorStop caf\xe9")
    (bad / "latin1_code.cfg").write_bytes("\n".join(lines).encode("latin-1"))
    (bad / "list.mmwave.json").write_text("[1, 2, 3]")
    (bad / "string.json").write_text('"radar"')
    (bad / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    (bad / "long_line.cfg").write_text(profile(i3="x" * 800_000))
    (bad / "cap_Raw_0.bin").write_bytes(bytes(4096))
    (bad / "cap_Raw_2.bin").write_bytes(bytes(4096))
    (bad / "loops.toml").write_text(
        'name = "loops"\nframes = 4\n[radar]\nwaveform = "paper"\nloops = 100000000\n'
        "[motion]\nspeed_knots = [[0.0, 0.1], [1.0, 0.1]]\n"
    )
    (bad / "frames.toml").write_text(
        'name = "frames"\nframes = 100000000\n[motion]\nspeed_knots = [[0.0, 0.1], [1.0, 0.1]]\n'
    )
    (bad / "vicon_jump.csv").write_text(
        "Trajectories\n100\n,,mmphase:M1,,\nFrame,Sub Frame,X,Y,Z\n,,mm,mm,mm\n"
        "1,0,0,0,0\n2,0,1,0,0\n1000000000,0,2,0,0\n"
    )
    (bad / "deep.toml").write_text("a = " + "[" * 100_000 + "]" * 100_000 + "\n")
    (bad / "deep.jsonl").write_text("[" * 100_000 + "]" * 100_000 + "\n")
    (bad / "long_cell.csv").write_text("time_s,x,y,z\n0," + "1" * 800_000 + ",0,0\n")


@pytest.fixture(scope="module")
def ws(tmp_path_factory):
    """The workspace: a recording, its side files, broken files; returns the placeholders."""
    from mmphase.sim import SpeedProfile, make_scenario, reflectors_at, simulate

    root = tmp_path_factory.mktemp("bad_inputs")
    rec = root / "rec"
    scene = reflectors_at([1.5, 2.4, 3.3], azimuths_deg=[-20, 10, 25])
    sc = make_scenario(
        "3tx-64loops", scene, speed=SpeedProfile.ramp(0.05, 0.3, 1.0), frames=3, name="bad"
    )
    simulate(sc, rec, seed=1)
    assert main(["estimate", str(rec), "-q", "--out", str(root / "est.csv")]) == 0
    bad = root / "bad"
    bad.mkdir()
    _broken_files(bad, (rec / "radar.cfg").read_text())
    (root / "traj.tum").write_text("0.0 0 0 0 0 0 0 1\n0.1 0.01 0 0 0 0 0 1\n")
    (root / "sub").mkdir()
    ro = root / "protected.csv"
    ro.write_text("keep me\n")
    ro.chmod(stat.S_IRUSR | stat.S_IRGRP)
    (root / "link_to_cfg").symlink_to(rec / "radar.cfg")
    os.link(rec / "adc_data.bin", root / "hardlink_to_bin")
    camp = root / "camp" / "r1"
    camp.mkdir(parents=True)
    for name in ("adc_data.bin", "radar.cfg"):
        os.link(rec / name, camp / name)
    ronpz = root / "protected.npz"
    ronpz.write_bytes(b"PK\x05\x06" + bytes(18))  # an empty zip
    ronpz.chmod(stat.S_IRUSR | stat.S_IRGRP)
    values = {
        "ws": root,
        "rec": rec,
        "bin": rec / "adc_data.bin",
        "cfg": rec / "radar.cfg",
        "truth": rec / "groundtruth.csv",
        "vicon": rec / "vicon.csv",
        "imu": rec / "imu.csv",
        "est": root / "est.csv",
        "ro": ro,
        "sub": root / "sub",
        "bad": bad,
        "traj": root / "traj.tum",
        "camp": root / "camp",
        "ronpz": ronpz,
    }
    return {k: str(v) for k, v in values.items()}


def _argv(template: str, ws: dict[str, str]) -> list[str]:
    return [a.format(**ws) for a in shlex.split(template)]


def _run_refused(argv: list[str], ws: dict[str, str], capsys) -> str:
    """Run a case and check every promise; returns the error line."""
    root = Path(ws["ws"])
    before = _snapshot(root)
    capsys.readouterr()
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        status = main(argv)
    except SystemExit as exc:  # argparse: a usage error
        status = exc.code
    finally:
        elapsed = time.perf_counter() - t0
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    captured = capsys.readouterr()
    lines = [ln for ln in captured.err.splitlines() if ln.strip()]
    assert status == 2, (argv, captured.err)
    assert "Traceback" not in captured.err
    assert len(lines) == 1, (argv, lines)
    # a command with actions (dataset, radar) may name the action: "mmphase radar stop: ..."
    assert re.match(rf"mmphase {argv[0]}( [a-z0-9-]+)?: error: ", lines[0]), lines
    after = _snapshot(root)
    assert after == before, (argv, set(after) ^ set(before))
    assert elapsed < MAX_SECONDS, (argv, elapsed)
    assert peak < MAX_MB * 2**20, (argv, peak / 2**20)
    return lines[0]


def _option_cases():
    for command, option, cls in OPTIONS:
        for value in BAD_VALUES[cls] + _EXTRA.get((command, option), []):
            yield pytest.param(command, option, value, id=f"{command} {option} {value!r}")
    for (command, option), values in _EXTRA.items():
        if not any(c == command and o == option for c, o, _ in OPTIONS):
            for value in values:
                yield pytest.param(command, option, value, id=f"{command} {option} {value!r}")


@pytest.mark.parametrize(("command", "option", "value"), list(_option_cases()))
def test_bad_option_value(ws, capsys, command, option, value):
    argv = [*_argv(BASE[command], ws), f"{option}={value}"]
    line = _run_refused(argv, ws, capsys)
    assert option in line or "memory" in line, line


@pytest.mark.parametrize(("template", "words"), CASES, ids=[c[0] for c in CASES])
def test_bad_case(ws, capsys, template, words):
    line = _run_refused(_argv(template, ws), ws, capsys)
    assert words in line, line


def test_every_command_has_cases():
    """A new command in mmphase.cli.COMMANDS without rows here fails (see the docstring)."""
    from mmphase.cli import COMMANDS

    covered = {c for c, _, _ in OPTIONS} | {t.split()[0] for t, _ in CASES}
    missing = [c for c in COMMANDS if c.replace("_", "-") not in covered]
    assert not missing, f"no bad-input rows for {', '.join(missing)} (see this module's docstring)"


# ---------------------------------------------------------------- outputs kept
def test_stream_that_cannot_listen_leaves_out_untouched(ws, capsys, tmp_path):
    out = tmp_path / "live.csv"
    out.write_text("frame\n1\n")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        port = busy.getsockname()[1]
        status = main(
            [
                "stream",
                "--config",
                ws["cfg"],
                "--host",
                "127.0.0.1",
                "--data-port",
                str(port),
                "--out",
                str(out),
                "--no-json",
            ]
        )
    assert status == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and str(port) in err
    assert out.read_text() == "frame\n1\n"


def test_odometry_writes_both_outputs_or_neither(ws, capsys, tmp_path, monkeypatch):
    """A --table that fails to write leaves an existing --out as it was, and no temp file."""
    import mmphase.odometry.integrate
    from mmphase.errors import DataError

    out = tmp_path / "keep.tum"
    out.write_text("old\n")

    def failing_table(odo, path, format=None):
        raise DataError(f"{path}: cannot write: disk full")

    monkeypatch.setattr(mmphase.odometry.integrate, "write_table", failing_table)
    argv = ["odometry", ws["est"], "--out", str(out), "--table", str(tmp_path / "t.csv")]
    assert main(argv) == 2
    assert "disk full" in capsys.readouterr().err
    assert out.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.tum"]
    monkeypatch.undo()
    assert main(argv) == 0
    assert out.read_text().startswith("# timestamp") and (tmp_path / "t.csv").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.tum", "t.csv"]


def test_success_writes_atomically_and_leaves_no_tmp(ws, tmp_path):
    out = tmp_path / "t.csv"
    assert main(["truth", ws["vicon"], "--config", ws["cfg"], "--out", str(out)]) == 0
    assert out.read_text().startswith("frame,time_s,velocity_mps")
    assert not list(tmp_path.glob("*.tmp"))


def test_dash_means_stdout_for_truth_and_imu(ws, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["truth", ws["vicon"], "--config", ws["cfg"], "--out", "-"]) == 0
    assert capsys.readouterr().out.startswith("frame,time_s,velocity_mps\n")
    assert main(["imu", ws["imu"], "--out", "-"]) == 0
    assert capsys.readouterr().out.startswith("time_s,velocity_mps\n")
    assert not (tmp_path / "-").exists()


def test_sigterm_leaves_no_tmp(ws, tmp_path):
    """SIGTERM during a long write: exit 143, no output directory, no build directory."""
    import signal
    import subprocess
    import sys

    out = tmp_path / "sim"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2] / "src"))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mmphase",
            "simulate",
            str(out),
            "--frames",
            "400",
            "--scenario",
            "default",
        ],
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )

    def writing() -> list[Path]:  # the capture being written in the hidden build directory
        return list(tmp_path.glob(".sim.*.tmp/adc_data.bin.tmp"))

    deadline = time.monotonic() + 30
    while not writing() and time.monotonic() < deadline:
        if proc.poll() is not None:
            break
        time.sleep(0.02)
    assert writing(), "the simulation never started writing"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 143, err
    assert "Traceback" not in err and "terminated" in err
    assert not out.exists()  # the directory output is whole or absent
    assert not list(tmp_path.glob(".*"))  # no build directory left


def test_stream_max_loss_default_is_the_library_default():
    from mmphase.cli import build_parser
    from mmphase.live.loop import DEFAULT_MAX_LOSS

    parser = build_parser()
    args = parser.parse_args(["stream", "--config", "x.cfg"])
    assert args.max_loss == DEFAULT_MAX_LOSS
    sub = next(a for a in parser._actions if a.dest == "command").choices["stream"]
    assert f"default {DEFAULT_MAX_LOSS}" in " ".join(sub.format_help().split())


# ---------------------------------------------------------------- configs: warnings, leniency
def test_missing_commands_warn_with_the_default(ws, tmp_path):
    text = Path(ws["cfg"]).read_text().splitlines()
    kept = [ln for ln in text if not ln.startswith(("adcCfg", "adcbufCfg", "lvdsStreamCfg"))]
    p = tmp_path / "min.cfg"
    p.write_text("\n".join(kept))
    warnings = load_config(p).warnings()
    for command in ("adcCfg", "adcbufCfg", "lvdsStreamCfg"):
        assert any(f"no {command}; assuming" in w for w in warnings), warnings


def test_latin1_byte_in_a_comment_is_accepted(ws, tmp_path):
    text = Path(ws["cfg"]).read_text()
    p = tmp_path / "latin1.cfg"
    p.write_bytes(("% r\xe9glage du radar\n" + text).encode("latin-1"))
    assert load_config(p) == load_config(ws["cfg"])


def test_error_cites_the_offending_line(ws, tmp_path):
    lines = Path(ws["cfg"]).read_text().splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.startswith("frameCfg"))
    f = lines[k].split()
    f[3] = "300"  # loops
    lines[k] = " ".join(f)
    p = tmp_path / "loops.cfg"
    p.write_text("\n".join(lines))
    with pytest.raises(MmphaseError, match=rf"loops\.cfg:{k + 1}: 300 loops per frame"):
        load_config(p)


# ---------------------------------------------------------------- property tests
def _parser():
    from mmphase.cli import build_parser

    if not _PARSER:
        _PARSER.append(build_parser())
    return _PARSER[0]


_PARSER: list = []

_FLOAT_TEXT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["nan", "-nan", "inf", "+inf", "1e309", "-0", "0x10", "", " ", "1,5"]),
    st.text(max_size=8),
)


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(value=_FLOAT_TEXT)
def test_generated_min_range_values(ws, capsys, value):
    """Any --min-range text: accepted only if a finite number >= 0, else one clean line."""
    import math

    try:
        number = float(value)
        ok = math.isfinite(number) and number >= 0
    except ValueError:
        ok = False
    parser = _parser()
    capsys.readouterr()
    try:
        args = parser.parse_args(["estimate", ws["rec"], f"--min-range={value}"])
        accepted = True
    except SystemExit as exc:
        accepted = False
        assert exc.code == 2
        err = capsys.readouterr().err.splitlines()
        assert len(err) == 1 and "argument --min-range: must be a finite number >= 0" in err[0]
    assert accepted == ok
    if accepted:
        assert args.min_range == float(value)


_FLOAT_OPTIONS = [
    (c, o) for c, o, cls in OPTIONS if cls.startswith(("finite", "db", "probability", "angle"))
]


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data(), value=_FLOAT_TEXT)
def test_generated_values_of_every_number_option(ws, capsys, data, value):
    """Any text for any number option of any command: parsed to a finite number, or refused
    in one line that names the option (never a traceback, never NaN or inf accepted)."""
    import math

    command, option = data.draw(st.sampled_from(_FLOAT_OPTIONS))
    argv = [*_argv(BASE[command], ws), f"{option}={value}"]
    capsys.readouterr()
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:
        assert exc.code == 2
        err = capsys.readouterr().err.splitlines()
        assert len(err) == 1 and f"argument {option}" in err[0], err
        return
    parsed = getattr(args, option.lstrip("-").replace("-", "_"))
    numbers = parsed if isinstance(parsed, tuple) else (parsed,)
    assert all(math.isfinite(x) for x in numbers), (option, value, parsed)


@settings(
    max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    parts=st.lists(
        st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.text(max_size=4)),
        min_size=1,
        max_size=4,
    ),
    command=st.sampled_from(["odometry", "truth"]),
)
def test_generated_mount_values(ws, capsys, parts, command):
    """Any --mount text: accepted only as 2 or 3 finite numbers with |yaw| <= 180 and
    |FWD|, |LEFT| <= 100, and then read to a Mount of the same numbers; else one line naming
    --mount."""
    import math

    text = ",".join(parts)
    try:
        numbers = [float(p) for p in parts]
        ok = len(numbers) in (2, 3) and all(math.isfinite(x) for x in numbers)
        ok = ok and (len(numbers) == 2 or abs(numbers[2]) <= 180)
        ok = ok and abs(numbers[0]) <= 100 and abs(numbers[1]) <= 100
    except ValueError:
        ok = False
    capsys.readouterr()
    try:
        args = _parser().parse_args([*_argv(BASE[command], ws), f"--mount={text}"])
    except SystemExit as exc:
        assert exc.code == 2 and not ok, text
        err = capsys.readouterr().err.splitlines()
        assert len(err) == 1 and "argument --mount: " in err[0], err
        return
    assert ok, text
    m = args.mount
    assert (m.forward_m, m.left_m) == (numbers[0], numbers[1])
    assert m.yaw_deg == (numbers[2] if len(numbers) == 3 else 0.0)


_CFG_TOKEN = st.one_of(
    st.integers(-(10**15), 10**15).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["0x7", "-1", "1e12", "abc", '"q', "0b11", "", "nan"]),
)


@settings(
    max_examples=50, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_generated_config_lines(ws, data):
    """A config with one value replaced: a RadarConfig within the limits or a ConfigError
    naming the file; nothing else, quickly."""
    lines = Path(ws["cfg"]).read_text().splitlines()
    numbered = [i for i, ln in enumerate(lines) if ln.split() and not ln.startswith("%")]
    k = data.draw(st.sampled_from(numbered))
    tokens = lines[k].split()
    if len(tokens) > 1:
        j = data.draw(st.integers(1, len(tokens) - 1))
        tokens[j] = data.draw(_CFG_TOKEN)
    else:
        tokens.append(data.draw(_CFG_TOKEN))
    lines[k] = " ".join(tokens)
    p = Path(ws["ws"]).parent / "generated.cfg"  # outside the checked workspace
    p.write_text("\n".join(lines))
    t0 = time.perf_counter()
    try:
        config = load_config(p)
    except MmphaseError as exc:
        assert str(exc).startswith(str(p)), exc
        assert "\n" not in str(exc)
    else:
        config.check_device_limits()
        assert config.frame_bytes < 64 << 20
    assert time.perf_counter() - t0 < 1.0


def test_json_config_written_back_is_still_refused_deep(tmp_path):
    p = tmp_path / "deep.mmwave.json"
    p.write_text(json.dumps({"a": 1})[:-1] + ', "b": ' + "[" * 50_000 + "]" * 50_000 + "}")
    with pytest.raises(MmphaseError, match="nested more than"):
        load_config(p)


def test_library_warnings_are_one_line(capsys):
    """A numpy RuntimeWarning inside a command is one ``warning:`` line, not a source dump."""
    import numpy as np

    from mmphase.cli import _process_guards

    with _process_guards(), pytest.warns(RuntimeWarning) as record:
        np.mean(np.array([]))
    assert record  # pytest captured it; now show it the way the command line does
    with _process_guards():
        import warnings

        warnings.showwarning(record[0].message, RuntimeWarning, "x.py", 1)
    err = capsys.readouterr().err.splitlines()
    assert err == ["warning: Mean of empty slice"]


def test_per_frame_truth_keeps_its_last_frame_on_100ms_frames(tmp_path):
    """29 x 0.1 s is 2.9000000000000004, past the CSV's 2.900000: the last frame counts."""
    import numpy as np

    from mmphase.truth.motion_capture import FrameTruth, read_truth_csv, write_truth_csv

    frames = np.arange(30)
    truth = FrameTruth(frames, frames * 0.1, 0.01 * frames)
    path = write_truth_csv(truth, tmp_path / "truth.csv")
    back = read_truth_csv(path)
    got = back.frame_means(frames * 0.1, 0.05)
    np.testing.assert_allclose(got, 0.01 * frames, atol=1e-6)
    assert np.isnan(back.frame_means(np.array([3.0 + 1e-3]), 0.05)).all()  # past the end


def test_learned_heatmap_and_batch_refuse_before_heavy_imports(ws):
    """Refused `learned train`, `heatmap` and `batch` never import JAX or start Dask."""
    import subprocess
    import sys

    cases = [
        ["learned", "train", ws["camp"], "--out", f"{ws['ws']}/m.txt"],
        ["learned", "train", ws["camp"], "--out", ws["ronpz"]],
        ["learned", "train", ws["camp"], "--out", f"{ws['ws']}/m.npz", "--init", "nope.npz"],
        ["heatmap", ws["rec"], "--out", ws["cfg"]],
        ["batch", ws["camp"], "--out", ws["camp"]],
        ["batch", ws["camp"], "--out", f"{ws['ws']}/o", "--methods", "nope"],
    ]
    code = (
        "import sys, json\n"
        "from mmphase.cli import main\n"
        "codes = [main(a) for a in json.loads(sys.argv[1])]\n"
        "heavy = [m for m in ('jax', 'equinox', 'optax', 'distributed') if m in sys.modules]\n"
        "print(json.dumps([codes, heavy]))\n"
    )
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2] / "src"))
    out = subprocess.run(
        [sys.executable, "-c", code, json.dumps(cases)],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    codes, heavy = json.loads(out.stdout.splitlines()[-1])
    assert codes == [2] * len(cases), out.stderr
    assert heavy == [], heavy
    assert not (Path(ws["ws"]) / "o").exists()
