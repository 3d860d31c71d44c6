"""Independent, adversarial accuracy benchmark of ``mmphase estimate``.

For every target family of the estimator issue, this script builds several scenes the
estimator was *not* tuned on (waveforms other than the paper's, random reflector
layouts, realistic rig impairments), writes each as a recording directory with
:func:`mmphase.sim.simulate`, runs the ``mmphase estimate`` CLI on it as a user would
(a subprocess per method) and compares the per-frame estimates with ``groundtruth.csv``.
It prints a Markdown table (MAE per method, Doppler/phase ratio, coverage, pass/fail)
plus the real static AWR1843 capture, and a short diagnosis of every failure.

Run::

    python benchmarks/accuracy.py --quick              # < 3 min, one seed, fewer variants
    python benchmarks/accuracy.py                      # every variant, 3 seeds
    python benchmarks/accuracy.py --seeds 3 --out results.json --keep /tmp/acc
    python benchmarks/accuracy.py --planar --quick     # the planar motion model's families

Targets (per-frame mean absolute error of ``--method phase``; also at most 1/4 of the
``--method doppler`` error; and here: an estimate in at least 90 % of the frames):

=============  ===========================================  ==========
family         scene                                        target
=============  ===========================================  ==========
clean-ramp     speed ramp 0.01 -> 0.45 m/s, high SNR        <= 5 mm/s
crawl          0.01-0.03 m/s (below Doppler resolution)     <= 3 mm/s
oblique        reflectors 15-35 deg off boresight only,     <= 20 mm/s
               1.2 -> 2.0 m/s
walker         walker strongest, vibration, low SNR,        <= 20 mm/s
               0.2 -> 0.6 m/s
real-static    /work/shared/data/real-static-awr1843        median |v| <= 2 mm/s
=============  ===========================================  ==========

Definitions used here (stated so a reader can judge the difficulty):

- *per-sample SNR of a return* = the simulator's reference SNR ``Noise.snr_db`` +
  ``20 log10(reflectivity) - 40 log10(range)``: one complex ADC sample of one channel,
  before any FFT gain. "Low SNR" = the strongest return (the walker) has 5-10 dB per
  sample; the static reflectors are weaker still (3-9 dB below it, spanning 20 dB).
- rig impairments (unless a variant says ``ideal``): per-TX/RX phase mismatch of a few
  degrees, gain mismatch of a fraction of a dB, a DC offset per RX, a near-range leakage
  return; some variants add a return moving *with* the platform beyond the default
  ``--min-range`` (a bumper / mount in view), multipath ghosts and extended objects.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mmphase.radar.config import RadarConfig
from mmphase.sim import (
    ExtendedObject,
    Ghost,
    Impairments,
    Motion,
    Noise,
    PlatformReturn,
    Reflector,
    Scenario,
    SpeedProfile,
    TiChirp,
    Vibration,
    Walker,
    make_scenario,
    simulate,
    waveform_from_ti_units,
)

REPO = Path(__file__).resolve().parents[1]
REAL_STATIC = REPO.parent / "shared" / "data" / "real-static-awr1843"
METHODS = ("phase", "doppler", "doppler-interp")
MIN_COVERAGE = 0.9
DOPPLER_RATIO = 4.0

TARGETS_MPS = {
    "clean-ramp": 5e-3,
    "crawl": 3e-3,
    "oblique": 20e-3,
    "walker": 20e-3,
}
"""Per-frame MAE target of the phase method, m/s, per family."""

STATIC_TARGET_MPS = 2e-3


# ================================================================ waveforms
def waveform(
    start_ghz: float,
    idle_us: float,
    adc_start_us: float,
    ramp_end_us: float,
    slope_mhz_us: float,
    samples: int,
    ksps: float,
    tx_order: tuple[int, ...],
    loops: int,
    period_ms: float,
    iq_swap: bool,
) -> RadarConfig:
    """A radar waveform (AWR1843BOOST, 4 RX) from the usual TI units."""
    cfg = waveform_from_ti_units(
        "accuracy",
        TiChirp(start_ghz, idle_us, adc_start_us, ramp_end_us, slope_mhz_us, samples, ksps),
        tx_order,
        loops,
        period_ms,
        iq_swap=iq_swap,
    )
    assert adc_start_us + samples / (ksps * 1e-3) <= ramp_end_us, "ADC window past the ramp"
    f_end = cfg.start_freq_hz + cfg.slope_hz_per_s * cfg.ramp_end_time_s
    assert cfg.start_freq_hz >= 76e9 and f_end <= 81e9, "outside the 76-81 GHz band"
    return cfg


WAVEFORMS: dict[str, RadarConfig] = {
    # 2 TX (TX0, TX2), 128 samples, 64 loops, 100 ms, 77 GHz, I first
    "2tx02-128s-64l-100ms": waveform(77.0, 10, 5, 33, 40, 128, 5000, (0, 2), 64, 100, False),
    # 3 TX (TX0, TX2, TX1), 256 samples, 128 loops, 200 ms, 78 GHz, Q first
    "3tx021-256s-128l-200ms-QI": waveform(78.0, 8, 6, 40, 30, 256, 8000, (0, 2, 1), 128, 200, True),
    # 2 TX (TX1, TX0), 256 samples, 200 loops, 200 ms, 79 GHz, I first
    "2tx10-256s-200l-200ms": waveform(79.0, 7, 4, 30, 60, 256, 10000, (1, 0), 200, 200, False),
    # 3 TX (TX0, TX1, TX2), 128 samples, 200 loops, 100 ms, 80 GHz, Q first
    "3tx012-128s-200l-100ms-QI": waveform(80.0, 6, 5, 38, 25, 128, 4000, (0, 1, 2), 200, 100, True),
    # 2 TX (TX0, TX2), 256 samples, 128 loops, 100 ms, 77.5 GHz, Q first
    "2tx02-256s-128l-100ms-QI": waveform(77.5, 12, 6, 48, 35, 256, 6250, (0, 2), 128, 100, True),
    # 3 TX (TX1, TX2, TX0), 256 samples, 64 loops, 100 ms, 79.2 GHz, I first
    "3tx120-256s-64l-100ms": waveform(79.2, 9, 5, 35, 45, 256, 9000, (1, 2, 0), 64, 100, False),
}


# ================================================================ variants
@dataclass
class Variant:
    """One benchmark recording: a family, a label, a scenario and a seed."""

    family: str
    name: str
    scenario: Scenario
    seed: int
    notes: dict[str, Any] = field(default_factory=dict)


def per_sample_snr_db(snr_ref_db: float, reflectivity: float, range_m: float) -> float:
    """Per-sample SNR of a return (see the module doc), dB."""
    return snr_ref_db + 20 * math.log10(reflectivity) - 40 * math.log10(range_m)


def _ref_snr_for(target_db: float, reflectivity: float, range_m: float) -> float:
    """The simulator's reference SNR giving a return ``target_db`` per sample."""
    return target_db - 20 * math.log10(reflectivity) + 40 * math.log10(range_m)


def _polar(r: float, az_deg: float, el_deg: float = 0.0) -> tuple[float, float, float]:
    az, el = math.radians(az_deg), math.radians(el_deg)
    return (r * math.sin(az) * math.cos(el), r * math.cos(az) * math.cos(el), r * math.sin(el))


def random_reflectors(
    rng: np.random.Generator,
    cfg: RadarConfig,
    n: int,
    r_range: tuple[float, float] = (1.0, 15.0),
    az_max_deg: float = 45.0,
) -> tuple[Reflector, ...]:
    """``n`` static point reflectors, ranges in ``r_range`` (within 85 % of the max
    range), azimuth within +-``az_max_deg``, elevation +-6 deg, reflectivities spanning
    20 dB (amplitude 1 to 10)."""
    r_hi = min(r_range[1], 0.85 * cfg.max_range_m)
    out = []
    for k in range(n):
        r = float(rng.uniform(r_range[0], r_hi))
        az = float(rng.uniform(-az_max_deg, az_max_deg))
        el = float(rng.uniform(-6, 6))
        g = float(10 ** rng.uniform(0.0, 1.0))
        out.append(Reflector(_polar(r, az, el), g, name=f"r{k}"))
    # force the 20 dB spread: the first is 10, the second 1
    out[0] = Reflector(out[0].position_m, 10.0, name="r0")
    if n > 1:
        out[1] = Reflector(out[1].position_m, 1.0, name="r1")
    return tuple(out)


def same_bin_partners(
    rng: np.random.Generator, cfg: RadarConfig, refl: tuple[Reflector, ...]
) -> tuple[Reflector, ...]:
    """For each reflector, another one within a third of a range bin but 20-40 deg away in
    azimuth and 0-6 dB weaker (two objects at the same distance: a cluttered scene)."""
    out = []
    for k, r in enumerate(refl):
        rng_m = float(np.linalg.norm(r.position_m))
        az = math.degrees(math.atan2(r.position_m[0], r.position_m[1]))
        new_az = az + float(rng.uniform(20, 40)) * (1 if az < 0 else -1)
        dr = float(rng.uniform(-0.3, 0.3)) * cfg.range_resolution_m
        g = r.reflectivity * 10 ** (-float(rng.uniform(0, 6)) / 20)
        out.append(Reflector(_polar(rng_m + dr, new_az, 0.0), g, name=f"pair{k}"))
    return tuple(out)


def rig_impairments(rng: np.random.Generator) -> Impairments:
    """Small residual channel mismatch and a DC offset, as on a calibrated real rig."""
    return Impairments(
        channel_phase_deg=float(rng.uniform(2.0, 6.0)),
        channel_gain_db=float(rng.uniform(0.2, 0.6)),
        dc_offset_counts=float(rng.uniform(5.0, 25.0)),
    )


UNCALIBRATED = Impairments(channel_phase_deg=10.0, channel_gain_db=1.0, dc_offset_counts=30.0)
"""Channels as the simulator's built-in ``uncalibrated`` scenario has them."""


def leakage(rng: np.random.Generator) -> PlatformReturn:
    """TX-to-RX leakage: a strong return at a few cm that moves with the radar."""
    return PlatformReturn(
        range_m=float(rng.uniform(0.04, 0.12)),
        reflectivity=float(rng.uniform(0.01, 0.04)),
        name="leakage",
    )


def mount_return(rng: np.random.Generator) -> PlatformReturn:
    """A part of the platform in view beyond the default --min-range (bumper, mount)."""
    return PlatformReturn(
        range_m=float(rng.uniform(0.6, 0.9)),
        azimuth_deg=float(rng.uniform(-30, 30)),
        elevation_deg=float(rng.uniform(-20, -5)),
        reflectivity=float(rng.uniform(0.05, 0.15)),
        name="mount",
    )


def _scenario(
    cfg: RadarConfig,
    reflectors: tuple[Reflector, ...],
    *,
    speed: SpeedProfile,
    snr_db: float,
    frames: int,
    name: str,
    impairments: Impairments | None,
    vibration: tuple[Vibration, ...] = (),
    lead_in: float = 0.5,
    **scene: Any,
) -> Scenario:
    s = make_scenario(
        cfg,
        reflectors,
        speed=Motion(speed, vibration=tuple(vibration)),
        snr_db=snr_db,
        frames=frames,
        name=name,
        description=f"accuracy benchmark: {name}",
        **scene,
    )
    s = s.replace(
        motion=s.motion.__class__(
            s.motion.speed,
            heading_knots=s.motion.heading_knots,
            vibration=s.motion.vibration,
            lead_in_accel_mps2=lead_in,
        ),
        noise=Noise(snr_db=snr_db),
    )
    if impairments is not None:
        s = s.replace(impairments=impairments)
    return s


def _duration(cfg: RadarConfig, frames: int) -> float:
    return (frames - 1) * cfg.frame_period_s + cfg.active_frame_time_s


def clean_ramp_variants(quick: bool, seed: int) -> list[Variant]:
    """Clean scene (high SNR, no walker, no vibration), speed ramp 0.01 -> 0.45 m/s."""
    specs = [
        ("2tx02-128s-64l-100ms", 5, "rig", False, False),
        ("3tx021-256s-128l-200ms-QI", 8, "rig+wall+ghost", True, True),
        ("2tx10-256s-200l-200ms", 3, "ideal", False, False),
        ("3tx012-128s-200l-100ms-QI", 6, "rig+mount", False, True),
        ("3tx120-256s-64l-100ms", 4, "rig+pillar", True, False),
        ("2tx02-256s-128l-100ms-QI", 6, "rig+same-bin-pairs", False, False),
        ("3tx021-256s-128l-200ms-QI", 5, "rig+box+same-bin-pairs+mount", True, True),
    ]
    items = list(enumerate(specs))
    if quick:
        items = [items[0], items[5]]
    out = []
    for k, (wf, n, label, extended, mount) in items:
        rng = np.random.default_rng(1000 * seed + 10 + k)
        cfg = WAVEFORMS[wf]
        frames = 20 if cfg.frame_period_s >= 0.15 else 30
        refl = random_reflectors(rng, cfg, n)
        if "same-bin" in label:
            refl = refl + same_bin_partners(rng, cfg, refl[: max(2, n // 2)])
        scene: dict[str, Any] = {"platform": (leakage(rng),)}
        if "ideal" in label:
            scene = {}
        if mount:
            scene["platform"] = (*scene.get("platform", ()), mount_return(rng))
        if extended:
            objs = [
                ExtendedObject(
                    "wall", (float(rng.uniform(-1, 1)), 12.0, 0.0), (4.0, 0.0, 0.0), 6, 3.0, "wall"
                )
            ]
            if "box" in label:
                objs = [
                    ExtendedObject(
                        "box",
                        (-1.0, float(rng.uniform(4, 7)), -0.3),
                        (0.8, 0.6, 0.6),
                        6,
                        1.5,
                        "box",
                    )
                ]
            if "pillar" in label:
                objs = [
                    ExtendedObject(
                        "pillar",
                        (1.5, float(rng.uniform(5, 9)), 0.0),
                        (0.0, 0.0, 2.0),
                        4,
                        2.0,
                        "pillar",
                    )
                ]
            scene["objects"] = tuple(objs)
        if "ghost" in label:
            scene["ghosts"] = (Ghost("r0", (3.0, 0.0, 0.0), (1.0, 0.0, 0.0), 0.4, "ghost-r0"),)
        strongest = max(refl, key=lambda r: r.reflectivity / np.dot(r.position_m, r.position_m))
        r_s = float(np.linalg.norm(strongest.position_m))
        snr = _ref_snr_for(float(rng.uniform(25, 30)), strongest.reflectivity, r_s)
        s = _scenario(
            cfg,
            refl,
            speed=SpeedProfile.ramp(0.01, 0.45, _duration(cfg, frames)),
            snr_db=snr,
            frames=frames,
            name=f"clean-ramp-{k}",
            impairments=None if "ideal" in label else rig_impairments(rng),
            **scene,
        )
        out.append(Variant("clean-ramp", f"{wf} {n}refl {label}", s, seed))
    return out


def crawl_variants(quick: bool, seed: int) -> list[Variant]:
    """Crawling 0.01-0.03 m/s, below the Doppler resolution."""
    specs = [
        ("2tx02-256s-128l-100ms-QI", 4, SpeedProfile.ramp(0.01, 0.03, 3.0), "ramp", False),
        ("3tx021-256s-128l-200ms-QI", 6, None, "steps", True),
        ("2tx10-256s-200l-200ms", 7, SpeedProfile.constant(0.015), "const", False),
        ("3tx120-256s-64l-100ms", 3, SpeedProfile.ramp(0.03, 0.01, 3.0), "ramp-down", True),
        ("2tx02-128s-64l-100ms", 5, SpeedProfile.constant(0.01), "const", True),
        ("3tx012-128s-200l-100ms-QI", 8, SpeedProfile.ramp(0.012, 0.028, 3.0), "ramp", False),
    ]
    items = list(enumerate(specs))
    if quick:
        items = items[:2]
    out = []
    for k, (wf, n, prof, label, mount) in items:
        rng = np.random.default_rng(1000 * seed + 20 + k)
        cfg = WAVEFORMS[wf]
        frames = 20 if cfg.frame_period_s >= 0.15 else 30
        if prof is None:
            prof = SpeedProfile.steps([0.01, 0.02, 0.03], hold_s=1.2, accel_mps2=0.05)
        assert cfg.velocity_resolution_mps > 0.03
        refl = random_reflectors(rng, cfg, n)
        platform = (leakage(rng), mount_return(rng)) if mount else (leakage(rng),)
        strongest = max(refl, key=lambda r: r.reflectivity / np.dot(r.position_m, r.position_m))
        snr = _ref_snr_for(
            float(rng.uniform(20, 28)),
            strongest.reflectivity,
            float(np.linalg.norm(strongest.position_m)),
        )
        s = _scenario(
            cfg,
            refl,
            speed=prof,
            snr_db=snr,
            frames=frames,
            name=f"crawl-{k}",
            impairments=rig_impairments(rng),
            lead_in=0.05,
            platform=platform,
        )
        extra = "+mount" if mount else ""
        out.append(Variant("crawl", f"{wf} {n}refl {label}{extra}", s, seed))
    return out


def oblique_reflectors(
    rng: np.random.Generator,
    cfg: RadarConfig,
    n: int,
    travel_m: float,
    el_max_deg: float = 4.0,
    sides: tuple[int, ...] = (1, -1),
) -> tuple[Reflector, ...]:
    """Reflectors that stay 15-35 deg off boresight (the full 3-D angle; azimuth 15-30
    deg, elevation within +-``el_max_deg``) for the whole run."""
    out: list[Reflector] = []
    r_hi = min(15.0, 0.85 * cfg.max_range_m)
    tries = 0
    while len(out) < n:
        tries += 1
        assert tries < 10000, "no oblique layout found"
        r = float(rng.uniform(2.0, r_hi))
        az = float(rng.uniform(15.0, 30.0)) * sides[int(rng.integers(len(sides)))]
        el = float(rng.uniform(-el_max_deg, el_max_deg))
        x, y, z = _polar(r, az, el)
        y_end = y - travel_m
        if y_end <= 0:
            continue
        off_end = math.degrees(math.acos(y_end / math.sqrt(x * x + y_end * y_end + z * z)))
        off_start = math.degrees(math.acos(y / r))
        if not (off_start >= 15.0 and off_end <= 35.0) or math.hypot(x, y_end) < 1.5:
            continue
        g = 10.0 if not out else (1.0 if len(out) == 1 else float(10 ** rng.uniform(0, 1)))
        out.append(Reflector((x, y, z), g, name=f"o{len(out)}"))
    return tuple(out)


def oblique_variants(quick: bool, seed: int) -> list[Variant]:
    """Only oblique reflectors (15-35 deg), fast 1.2 -> 2.0 m/s ramp."""
    specs = [
        ("3tx012-128s-200l-100ms-QI", 4, 20, 4.0, (1, -1)),
        ("2tx02-128s-64l-100ms", 3, 20, 4.0, (1, -1)),
        ("3tx021-256s-128l-200ms-QI", 5, 12, 4.0, (1, -1)),
        ("2tx10-256s-200l-200ms", 6, 12, 10.0, (1, -1)),
        ("2tx02-256s-128l-100ms-QI", 4, 20, 10.0, (1,)),
        ("3tx120-256s-64l-100ms", 5, 20, 10.0, (-1,)),
        ("3tx021-256s-128l-200ms-QI", 4, 12, 4.0, (1, -1), "uncal"),
    ]
    items = list(enumerate(specs))
    if quick:
        items = [items[0], items[4]]
    out = []
    for k, (wf, n, frames, el_max, sides, *extra) in items:
        rng = np.random.default_rng(1000 * seed + 30 + k)
        cfg = WAVEFORMS[wf]
        assert cfg.max_velocity_mps > 2.5
        dur = _duration(cfg, frames)
        travel = 1.6 * dur + 0.1
        refl = oblique_reflectors(rng, cfg, n, travel, el_max, sides)
        snr = _ref_snr_for(
            float(rng.uniform(20, 30)), 10.0, float(np.linalg.norm(refl[0].position_m))
        )
        s = _scenario(
            cfg,
            refl,
            speed=SpeedProfile.ramp(1.2, 2.0, dur),
            snr_db=snr,
            frames=frames,
            name=f"oblique-{k}",
            impairments=UNCALIBRATED if extra else rig_impairments(rng),
            lead_in=1.0,
            platform=(leakage(rng),),
        )
        azs = [math.degrees(math.atan2(abs(r.position_m[0]), r.position_m[1])) for r in refl]
        out.append(
            Variant(
                "oblique",
                f"{wf} {n}refl az {min(azs):.0f}-{max(azs):.0f}deg el +-{el_max:g}"
                + (" one side" if len(sides) == 1 else "")
                + (" uncalibrated 10deg/1dB" if extra else ""),
                s,
                seed,
            )
        )
    return out


VIBRATIONS = [
    (Vibration(3e-3, 5.0), Vibration(0.5e-3, 17.0, 40.0)),
    (Vibration(2e-3, 9.0, 120.0),),
    (Vibration(1e-3, 20.0), Vibration(1.5e-3, 6.0, 70.0)),
    (Vibration(2.5e-3, 12.0, 200.0),),
]


def walker_variants(quick: bool, seed: int) -> list[Variant]:
    """A person walking toward the radar is the strongest return; vibration of a few mm
    at 5-20 Hz; 5-10 dB per-sample SNR of that strongest return; 0.2 -> 0.6 m/s.

    ``margin`` (dB) is how much weaker the strongest static reflector is than the person;
    ``cross`` puts a static reflector where the person passes through its range bin
    (and near its azimuth) in the middle of the run."""
    specs = [
        # waveform, reflectors, frames, vibration, mount, margin dB, cross
        ("3tx021-256s-128l-200ms-QI", 5, 15, 0, True, (3, 9), False),
        ("2tx02-256s-128l-100ms-QI", 4, 25, 1, False, (10, 20), True),
        ("3tx012-128s-200l-100ms-QI", 6, 25, 2, True, (3, 9), True),
        ("2tx10-256s-200l-200ms", 5, 15, 3, False, (10, 20), False),
        ("3tx120-256s-64l-100ms", 7, 25, 1, True, (3, 9), False),
        ("2tx02-128s-64l-100ms", 3, 25, 2, True, (10, 20), True),
    ]
    items = list(enumerate(specs))
    if quick:
        items = items[:2]
    out = []
    for k, (wf, n, frames, vib, mount, margin, cross) in items:
        rng = np.random.default_rng(1000 * seed + 40 + k)
        cfg = WAVEFORMS[wf]
        dur = _duration(cfg, frames)
        refl = random_reflectors(rng, cfg, n, r_range=(2.0, 14.0))
        walk_speed = float(rng.uniform(0.9, 1.4))
        y0 = float(rng.uniform(9.0, min(13.0, 0.8 * cfg.max_range_m)))
        x0 = float(rng.uniform(-1.0, 1.0))
        if cross:
            r_cross = y0 - walk_speed * dur / 2
            az = math.degrees(math.atan2(x0, y0)) + float(rng.uniform(-8, 8))
            refl = (*refl, Reflector(_polar(r_cross, az, 0.0), 5.0, name="on-path"))
        amps = [r.reflectivity / float(np.dot(r.position_m, r.position_m)) for r in refl]
        strongest = max(amps)
        # the person keeps > 3 m away: walk until then, then stand still
        stop = min(dur + 1.0, (y0 - 3.0 - 0.6 * dur) / walk_speed)
        stop = max(stop, 0.5 * dur)
        margin_db = float(rng.uniform(*margin))
        torso = strongest * 10 ** (margin_db / 20) * y0**2  # strongest return at its start
        walker = Walker(
            (x0, y0, 0.2),
            velocity_mps=(float(rng.uniform(-0.1, 0.1)), -walk_speed, 0.0),
            start_s=0.0,
            stop_s=stop,
            reflectivity=torso,
            limb_reflectivity=torso / 6,
            gait_hz=float(rng.uniform(1.6, 2.0)),
            name="person",
        )
        target_snr = float(rng.uniform(5.0, 10.0))
        snr = _ref_snr_for(target_snr, torso, y0)
        platform = (leakage(rng), mount_return(rng)) if mount else (leakage(rng),)
        # the person stays the strongest return beyond the leakage: a mount at most half
        amp_w = torso / (x0**2 + y0**2 + 0.04)
        platform = tuple(
            dataclasses.replace(p, reflectivity=min(p.reflectivity, 0.5 * amp_w * p.range_m**2))
            if p.name == "mount"
            else p
            for p in platform
        )
        ghosts = (Ghost("r0", (-2.5, 0.0, 0.0), (1.0, 0.0, 0.0), 0.3, "ghost-r0"),)
        s = _scenario(
            cfg,
            refl,
            speed=SpeedProfile.ramp(0.2, 0.6, dur),
            snr_db=snr,
            frames=frames,
            name=f"walker-{k}",
            impairments=rig_impairments(rng),
            vibration=VIBRATIONS[vib],
            walkers=(walker,),
            platform=platform,
            ghosts=ghosts,
        )
        vib_s = "+".join(f"{v.amplitude_m * 1e3:g}mm@{v.frequency_hz:g}Hz" for v in VIBRATIONS[vib])
        static_db = snr + 20 * math.log10(strongest)
        name = (
            f"{wf} {len(refl)}refl walker {target_snr:.0f}dB/static {static_db:.0f}dB "
            f"vib {vib_s}" + (" +mount" if mount else "") + (" +crossing" if cross else "")
        )
        out.append(Variant("walker", name, s, seed))
    return out


FAMILIES = {
    "clean-ramp": clean_ramp_variants,
    "crawl": crawl_variants,
    "oblique": oblique_variants,
    "walker": walker_variants,
}

HARD_CASES = (("walker", 4, 1), ("walker", 5, 1))
"""(family, variant index, seed) of full-run recordings that failed when this benchmark
was written (the estimator followed the walker): ``--quick`` runs them too."""


def check_plausible(v: Variant) -> None:
    """Assert a variant stays inside the issue's description and the waveform's limits:
    every scatterer within 90 % of the max range and every radial velocity within 90 % of
    the max unambiguous velocity at the first and last frame; oblique runs keep every
    static reflector 15-35 deg off boresight; the walker is the strongest return."""
    from mmphase.sim import Synthesizer

    cfg = v.scenario.config
    synth = Synthesizer(v.scenario, seed=v.seed)
    for f in (0, v.scenario.frames - 1):
        pt = synth.point_truth(f * cfg.frame_period_s + cfg.active_frame_time_s / 2)
        assert np.all(pt["range_m"] < 0.9 * cfg.max_range_m), (v.name, "beyond max range")
        assert np.all(np.abs(pt["radial_velocity_mps"]) < 0.9 * cfg.max_velocity_mps), (
            v.name,
            "beyond max velocity",
        )
        static = pt["kind"] == "static"
        if v.family == "oblique":
            off = np.degrees(
                np.arccos(
                    np.cos(np.radians(pt["azimuth_deg"][static]))
                    * np.cos(np.radians(pt["elevation_deg"][static]))
                )
            )
            assert np.all((off >= 14.9) & (off <= 35.1)), (v.name, f"off boresight {off}")
        if v.family == "walker" and f == 0:
            sc = v.scenario.scene
            w = sc.walkers[0]
            amp_w = w.reflectivity / float(np.dot(w.start_m, w.start_m))
            amps = [
                r.reflectivity / float(np.dot(r.position_m, r.position_m)) for r in sc.reflectors
            ]
            amps += [p.reflectivity / p.range_m**2 for p in sc.platform if p.name == "mount"]
            assert amp_w > max(amps), (v.name, "walker is not the strongest return")


def all_variants(quick: bool, seeds: int) -> list[Variant]:
    """Every variant of every family, for seeds ``0 .. seeds-1`` (``quick``: the first
    variants of each family plus :data:`HARD_CASES`)."""
    out: list[Variant] = []
    for seed in range(seeds):
        for make in FAMILIES.values():
            out.extend(make(quick, seed))
    if quick:
        names = {(v.family, v.scenario.name, v.seed) for v in out}
        for family, index, seed in HARD_CASES:
            v = FAMILIES[family](False, seed)[index]
            if (v.family, v.scenario.name, v.seed) not in names:
                out.append(v)
    for v in out:
        check_plausible(v)
    return out


# ================================================================ running
def run_cli(args: list[str]) -> tuple[int, str, float]:
    """Run ``mmphase ARGS`` as a subprocess: (return code, stderr, wall seconds)."""
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "mmphase", *args],
        capture_output=True,
        text=True,
        env={**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"},
    )
    return proc.returncode, proc.stderr.strip(), time.perf_counter() - t0


def read_table(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def estimate(rec: Path, method: str, out: Path, reflectors: Path | None = None) -> dict:
    """Run the estimator CLI; per-frame velocities (NaN when none) and statuses."""
    args = ["estimate", str(rec), "--method", method, "--out", str(out), "--quiet"]
    if reflectors is not None:
        args += ["--reflectors", str(reflectors)]
    rc, err, secs = run_cli(args)
    if rc != 0:
        last = " | ".join(err.splitlines()[-2:])
        return {"error": f"mmphase estimate --method {method} exited {rc}: {last}", "seconds": secs}
    rows = read_table(out)
    v = np.array([float(r["velocity_mps"]) if r["velocity_mps"] else np.nan for r in rows])
    frames = np.array([int(r["frame"]) for r in rows])
    status = [r["status"] for r in rows]
    return {"frames": frames, "v": v, "status": status, "seconds": secs}


def score(est: dict, truth: np.ndarray) -> dict:
    """MAE (m/s) over frames with an estimate, coverage, max error."""
    if "error" in est:
        return {"mae": math.nan, "coverage": 0.0, "max_err": math.nan, "error": est["error"]}
    v = np.full(truth.shape, np.nan)
    ok = est["frames"] < len(truth)
    v[est["frames"][ok]] = est["v"][ok]
    good = np.isfinite(v)
    err = np.abs(v - truth)
    statuses: dict[str, int] = {}
    for s in est["status"]:
        statuses[s] = statuses.get(s, 0) + 1
    return {
        "mae": float(np.mean(err[good])) if good.any() else math.nan,
        "coverage": float(good.mean()),
        "max_err": float(np.max(err[good])) if good.any() else math.nan,
        "worst_frame": int(np.nanargmax(np.where(good, err, -1))) if good.any() else -1,
        "errors": [None if not g else float(e) for g, e in zip(good, err, strict=True)],
        "statuses": statuses,
    }


def diagnose(variant: Variant, rec: Path, truth: np.ndarray, est: dict) -> list[str]:
    """Why the phase method missed: its worst frame's reflectors against the simulator's
    scatterers (nearest in range: true angle, elevation, range rate), and the MAE after
    removing one impairment at a time (ablations)."""
    from mmphase.sim import Synthesizer

    lines: list[str] = []
    if "error" in est:
        return [f"estimator error: {est['error']}"]
    v = np.full(truth.shape, np.nan)
    v[est["frames"]] = est["v"]
    err = np.abs(v - truth)
    bad = {s: n for s, n in _count(est["status"]).items() if s != "ok"}
    if bad:
        lines.append(f"non-ok statuses: {bad}")
    signed = np.nanmean(v - truth)
    rel = np.nanmean((v - truth) / np.where(truth != 0, truth, np.nan))
    lines.append(f"mean signed error {signed * 1e3:+.1f} mm/s; relative {rel:+.2%}")
    refl_csv = rec / "reflectors.csv"
    if np.isfinite(err).any() and refl_csv.exists():
        worst = int(np.nanargmax(err))
        cfg = variant.scenario.config
        pt = Synthesizer(variant.scenario, seed=variant.seed).point_truth(
            worst * cfg.frame_period_s + cfg.active_frame_time_s / 2
        )
        lines.append(f"worst frame {worst}: truth {truth[worst]:+.4f}, phase {v[worst]:+.4f} m/s")
        for r in read_table(refl_csv):
            if int(r["frame"]) != worst:
                continue
            rng_m = float(r["range_m"])
            j = int(np.argmin(np.abs(pt["range_m"] - rng_m)))
            lines.append(
                f"  track {r['track_id']:>3}: {rng_m:6.2f} m az {float(r['angle_deg']):+6.1f} "
                f"el {float(r['elevation_deg'] or 'nan'):+5.1f} v_r "
                f"{float(r['radial_velocity_mps']):+.4f} -> v "
                f"{float(r['velocity_mps'] or 'nan'):.4f}"
                f" snr {float(r['snr_db']):4.1f} dB used={r['used']} | nearest true "
                f"{pt['kind'][j]} {pt['range_m'][j]:6.2f} m az {pt['azimuth_deg'][j]:+6.1f} "
                f"el {pt['elevation_deg'][j]:+5.1f} v_r {pt['radial_velocity_mps'][j]:+.4f}"
            )
    abl = []
    for label, sc in ablations(variant.scenario):
        r = run_variant(Variant(variant.family, variant.name, sc, variant.seed), ablate=False)
        abl.append(f"{label}: {_mm(r['methods']['phase']['mae'])}")
    if abl:
        lines.append("phase MAE (mm/s) with one cause removed: " + "; ".join(abl))
    return lines


def ablations(s: Scenario) -> list[tuple[str, Scenario]]:
    """The scenario without one impairment at a time (only those it has)."""
    out = []
    imp = s.impairments
    if imp.channel_phase_deg or imp.channel_gain_db or imp.dc_offset_counts:
        out.append(("ideal channels", s.replace(impairments=Impairments())))
        if imp.channel_phase_deg:
            out.append(
                (
                    "no channel phase error",
                    s.replace(impairments=dataclasses.replace(imp, channel_phase_deg=0.0)),
                )
            )
    sc = s.scene
    if any(r.position_m[2] for r in sc.reflectors):
        flat = tuple(
            dataclasses.replace(
                r,
                position_m=(
                    r.position_m[0],
                    float(np.hypot(r.position_m[1], r.position_m[2])),
                    0.0,
                ),
            )
            for r in sc.reflectors
        )
        out.append(("elevation 0", s.replace(scene=dataclasses.replace(sc, reflectors=flat))))
    if s.motion.vibration:
        out.append(("no vibration", s.replace(motion=dataclasses.replace(s.motion, vibration=()))))
    if sc.walkers:
        out.append(("no walker", s.replace(scene=dataclasses.replace(sc, walkers=()))))
    if sc.platform:
        out.append(("no platform returns", s.replace(scene=dataclasses.replace(sc, platform=()))))
    if sc.ghosts:
        out.append(("no ghosts", s.replace(scene=dataclasses.replace(sc, ghosts=()))))
    out.append(
        ("+20 dB SNR", s.replace(noise=dataclasses.replace(s.noise, snr_db=s.noise.snr_db + 20)))
    )
    return out


def _count(items: list[str]) -> dict[str, int]:
    out: dict[str, int] = {}
    for s in items:
        out[s] = out.get(s, 0) + 1
    return out


def run_variant(variant: Variant, keep: Path | None = None, ablate: bool = True) -> dict:
    """Simulate, estimate with every method, score (and diagnose a failure)."""
    target = TARGETS_MPS[variant.family]
    ctx = tempfile.TemporaryDirectory(prefix="mmphase-acc-") if keep is None else None
    base = Path(ctx.name) if ctx is not None else keep
    slug = f"{variant.scenario.name}-s{variant.seed}"
    rec = base / slug
    try:
        t0 = time.perf_counter()
        sim = simulate(variant.scenario, rec, seed=variant.seed)
        sim_s = time.perf_counter() - t0
        truth = np.array([float(r["velocity_mps"]) for r in read_table(rec / "groundtruth.csv")])
        results: dict[str, Any] = {}
        ests = {}
        for m in METHODS:
            refl = rec / "reflectors.csv" if m == "phase" else None
            ests[m] = estimate(rec, m, rec / f"est-{m}.csv", refl)
            results[m] = score(ests[m], truth)
        p, d = results["phase"]["mae"], results["doppler"]["mae"]
        ratio = d / p if p > 0 else math.inf
        reasons = [f"CRASH ({m})" for m in METHODS if "error" in ests[m]]
        if not p <= target:
            reasons.append(f"MAE {p * 1e3:.1f} > {target * 1e3:g} mm/s")
        if not ratio >= DOPPLER_RATIO:
            reasons.append(f"doppler/phase {ratio:.1f} < {DOPPLER_RATIO:g}")
        if results["phase"]["coverage"] < MIN_COVERAGE:
            reasons.append(f"coverage {results['phase']['coverage']:.2f} < {MIN_COVERAGE}")
        cfg = variant.scenario.config
        out = {
            "family": variant.family,
            "variant": variant.name,
            "seed": variant.seed,
            "frames": len(truth),
            "truth_range_mps": [float(truth.min()), float(truth.max())],
            "config": {
                "n_tx": cfg.n_tx,
                "tx_order": list(cfg.tx_order),
                "samples": cfg.num_samples,
                "loops": cfg.loops_per_frame,
                "frame_period_ms": cfg.frame_period_s * 1e3,
                "start_ghz": cfg.start_freq_hz / 1e9,
                "iq_swap": cfg.iq_swap,
                "max_velocity_mps": cfg.max_velocity_mps,
                "velocity_resolution_mps": cfg.velocity_resolution_mps,
                "max_range_m": cfg.max_range_m,
            },
            "snr_db_ref": variant.scenario.noise.snr_db,
            "target_mps": target,
            "methods": results,
            "ratio": ratio,
            "pass": not reasons,
            "fail_reasons": reasons,
            "sim_seconds": sim_s,
            "estimate_seconds": {m: ests[m].get("seconds") for m in METHODS},
        }
        if reasons and ablate:
            out["diagnosis"] = diagnose(variant, rec, truth, ests["phase"])
        del sim
        return out
    finally:
        if ctx is not None:
            ctx.cleanup()


def run_real_static(path: Path = REAL_STATIC) -> dict | None:
    """The real static AWR1843 capture: median |v| per method (truth 0)."""
    if not (path / "adc_data.bin").exists():
        return None
    out: dict[str, Any] = {"family": "real-static", "variant": str(path), "methods": {}}
    with tempfile.TemporaryDirectory(prefix="mmphase-acc-real-") as tmp:
        for m in METHODS:
            est = estimate(path, m, Path(tmp) / f"{m}.csv")
            if "error" in est:
                out["methods"][m] = {"median_abs": math.nan, "coverage": 0.0, **est}
                continue
            v = est["v"]
            good = np.isfinite(v)
            out["methods"][m] = {
                "median_abs": float(np.median(np.abs(v[good]))) if good.any() else math.nan,
                "coverage": float(good.mean()) if len(v) else 0.0,
                "values": [float(x) for x in v],
                "statuses": _count(est["status"]),
                "frames": len(v),
            }
    ph = out["methods"]["phase"]
    out["pass"] = bool(
        ph["median_abs"] <= STATIC_TARGET_MPS and ph.get("frames", 0) == 4 and ph["coverage"] == 1
    )
    return out


# ================================================================ report
def _mm(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{x * 1e3:.1f}"


def markdown(results: list[dict], real: dict | None) -> str:
    lines = [
        "| family | variant | seed | MAE phase | MAE doppler | MAE doppler-interp | "
        "doppler/phase | coverage | target | result |",
        "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | --- |",
    ]
    for r in results:
        m = r["methods"]
        verdict = "pass" if r["pass"] else "**FAIL** (" + "; ".join(r["fail_reasons"]) + ")"
        lines.append(
            f"| {r['family']} | {r['variant']} | {r['seed']} | {_mm(m['phase']['mae'])} | "
            f"{_mm(m['doppler']['mae'])} | {_mm(m['doppler-interp']['mae'])} | "
            f"{r['ratio']:.1f} | {m['phase']['coverage']:.2f} | "
            f"<= {r['target_mps'] * 1e3:g} | {verdict} |"
        )
    if real is not None:
        m = real["methods"]
        lines.append(
            f"| real-static | AWR1843 capture, median abs v | - | "
            f"{_mm(m['phase']['median_abs'])} | {_mm(m['doppler']['median_abs'])} | "
            f"{_mm(m['doppler-interp']['median_abs'])} | - | {m['phase']['coverage']:.2f} | "
            f"<= {STATIC_TARGET_MPS * 1e3:g} | {'pass' if real['pass'] else '**FAIL**'} |"
        )
    lines.append("")
    lines.append("MAE in mm/s, per frame with an estimate; coverage = fraction of frames with a")
    lines.append(
        f"phase estimate (>= {MIN_COVERAGE} required); pass also needs doppler/phase >= "
        f"{DOPPLER_RATIO:g}."
    )
    return "\n".join(lines)


def family_summary(results: list[dict]) -> str:
    fams: dict[str, list[dict]] = {}
    for r in results:
        fams.setdefault(r["family"], []).append(r)
    lines = [
        "| family | variants | passed | worst MAE phase | median MAE phase | min doppler/phase |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for fam, rs in fams.items():
        maes = np.array([r["methods"]["phase"]["mae"] for r in rs])
        lines.append(
            f"| {fam} | {len(rs)} | {sum(r['pass'] for r in rs)} | {_mm(float(np.nanmax(maes)))} "
            f"| {_mm(float(np.nanmedian(maes)))} | {min(r['ratio'] for r in rs):.1f} |"
        )
    return "\n".join(lines)


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, np.floating | np.integer):
        return _jsonable(x.item())
    return x


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if "--planar" in argv:
        # the planar motion model's families (benchmarks/accuracy_planar.py)
        import accuracy_planar

        return accuracy_planar.main([a for a in argv if a != "--planar"])
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--quick", action="store_true", help="2 variants per family, seed 0, plus HARD_CASES"
    )
    ap.add_argument(
        "--seeds", type=int, default=None, help="seeds per variant (default 3; 1 quick)"
    )
    ap.add_argument("--out", type=Path, default=None, help="write all results as JSON")
    ap.add_argument("--jobs", type=int, default=2, help="variants run in parallel (default 2)")
    ap.add_argument("--keep", type=Path, default=None, help="keep the recordings in this dir")
    ap.add_argument("--family", action="append", default=None, help="only these families")
    ap.add_argument(
        "--planar",
        action="store_true",
        help="run the planar motion model's families instead (benchmarks/accuracy_planar.py)",
    )
    args = ap.parse_args(argv)
    seeds = args.seeds if args.seeds is not None else (1 if args.quick else 3)
    variants = all_variants(args.quick, seeds)
    if args.family:
        variants = [v for v in variants if v.family in args.family]
    if args.keep is not None:
        args.keep.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    print(f"{len(variants)} recordings, {args.jobs} at a time ...", file=sys.stderr)
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        futures = [pool.submit(run_variant, v, args.keep) for v in variants]
        real_result = run_real_static()
        results = []
        for v, f in zip(variants, futures, strict=True):
            r = f.result()
            results.append(r)
            tag = "pass" if r["pass"] else "FAIL"
            print(
                f"  {tag} {v.family:10s} {v.name} seed {v.seed}: phase "
                f"{_mm(r['methods']['phase']['mae'])} mm/s",
                file=sys.stderr,
            )
    elapsed = time.perf_counter() - t0
    print(markdown(results, real_result))
    print()
    print(family_summary(results))
    failures = [r for r in results if not r["pass"]]
    if failures:
        print("\n### Failures\n")
        for r in failures:
            print(
                f"- {r['family']} / {r['variant']} / seed {r['seed']}: "
                + "; ".join(r["fail_reasons"])
            )
            for line in r.get("diagnosis", []):
                print(f"    {line}")
    if real_result is not None and not real_result["pass"]:
        print(f"\nreal static: {real_result['methods']['phase']}")
    print(f"\n{len(results)} recordings in {elapsed:.0f} s", file=sys.stderr)
    if args.out is not None:
        tmp = args.out.with_suffix(args.out.suffix + ".tmp")
        tmp.write_text(
            json.dumps(
                _jsonable({"results": results, "real_static": real_result, "seconds": elapsed}),
                indent=1,
            )
        )
        os.replace(tmp, args.out)
    return 0 if not failures and (real_result is None or real_result["pass"]) else 1


if __name__ == "__main__":
    sys.exit(main())
