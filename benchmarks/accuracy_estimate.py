"""Accuracy of the estimators on simulated test scenes (and the real static capture).

Each scene is built with :func:`mmphase.sim.make_scenario` on a waveform other than (or
besides) the paper's, synthesised in memory frame by frame, and estimated with every
method; the per-frame mean absolute error against the simulator's truth (mean forward
velocity over each frame's chirps) is printed as a Markdown table.

Run::

    python benchmarks/accuracy_estimate.py            # full scenes (a few minutes)
    python benchmarks/accuracy_estimate.py --fast     # the smoke versions used in tests

``tests/test_estimate_accuracy.py`` imports :func:`scenes` and :func:`run_scene` from here.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mmphase.radar.config import RadarConfig
from mmphase.sim import (
    Motion,
    PlatformReturn,
    SpeedProfile,
    Synthesizer,
    Vibration,
    Walker,
    get_waveform,
    make_scenario,
    reflectors_at,
)
from mmphase.velocity import METHODS, make_estimator

REPO = Path(__file__).resolve().parents[1]
REAL_STATIC = REPO.parent / "shared" / "data" / "real-static-awr1843"

# --------------------------------------------------------------------------- waveforms
# Other waveforms than the paper's: 2 or 3 TX, 128-256 samples, 64-200 loops, 100-200 ms.
WAVE_2TX_256 = RadarConfig(
    start_freq_hz=77e9,
    idle_time_s=7e-6,
    adc_start_time_s=6e-6,
    ramp_end_time_s=36e-6,
    slope_hz_per_s=50e12,
    num_samples=256,
    sample_rate_hz=8.5e6,
    rx_mask=0b1111,
    chirp_tx_masks=(1, 4),
    loops_per_frame=200,
    frame_period_s=0.2,
    source="waveform:2tx-256-200",
)
WAVE_3TX_SMALL = RadarConfig(
    start_freq_hz=77e9,
    idle_time_s=7e-6,
    adc_start_time_s=5e-6,
    ramp_end_time_s=30e-6,
    slope_hz_per_s=60e12,
    num_samples=128,
    sample_rate_hz=5.5e6,
    rx_mask=0b1111,
    chirp_tx_masks=(1, 4, 2),
    loops_per_frame=64,
    frame_period_s=0.1,
    source="waveform:3tx-128-64",
)


def waveform(name: str) -> RadarConfig:
    """A waveform of :mod:`mmphase.sim.waveforms` or of this module."""
    local = {"2tx-256-200": WAVE_2TX_256, "3tx-128-64": WAVE_3TX_SMALL}
    return local[name] if name in local else get_waveform(name)


@dataclass(frozen=True)
class Scene:
    """One accuracy scene: a scenario, the speed range of its frames and the targets."""

    name: str
    scenario: object
    target_mae_mps: float
    max_ratio_to_doppler: float = 0.25
    seed: int = 0


def _room(ranges, azimuths, reflectivity=1.0, elevations=0.0):
    return reflectors_at(
        ranges, azimuths_deg=azimuths, elevations_deg=elevations, reflectivity=reflectivity
    )


def scenes(fast: bool = True) -> list[Scene]:
    """The accuracy scenes; ``fast`` gives few frames and small waveforms (smoke tests).

    - ``clean-ramp-<wave>``: static reflectors, speed ramping 0.01 -> 0.45 m/s;
    - ``crawl``: 0.01 -> 0.03 m/s;
    - ``oblique``: reflectors 15-35 degrees off boresight only, 1.2 -> 2.0 m/s;
    - ``walker-vibration-lowsnr``: a person walking toward the radar as the strongest
      return, platform vibration, low SNR, a near-range return moving with the platform,
      0.2 -> 0.6 m/s.
    """
    out = []
    n = 8 if fast else 40
    waves = (
        ("3tx-128-64", "2tx-128")
        if fast
        else ("3tx-128-64", "2tx-128", "2tx-256-200", "3tx-64loops", "demo")
    )
    static = _room(
        [1.6, 2.3, 3.1, 3.9, 4.8, 6.0], [-25, 12, -8, 30, -40, 5], [1.0, 0.8, 1.2, 0.9, 1.5, 2.0]
    )
    for w in waves:
        cfg = waveform(w)
        dur = n * cfg.frame_period_s
        out.append(
            Scene(
                f"clean-ramp-{w}",
                make_scenario(
                    cfg,
                    static,
                    speed=SpeedProfile.ramp(0.01, 0.45, dur),
                    snr_db=25,
                    frames=n,
                    name=f"clean-ramp-{w}",
                ),
                0.005,
            )
        )
    cfg = waveform("2tx-256-200" if not fast else "3tx-128-64")
    dur = n * cfg.frame_period_s
    out.append(
        Scene(
            "crawl",
            make_scenario(
                cfg,
                static,
                speed=SpeedProfile.ramp(0.01, 0.03, dur),
                snr_db=25,
                frames=n,
                name="crawl",
            ),
            0.003,
        )
    )
    # far reflectors (12-18 m), so that the angles stay within 15-35 degrees while the
    # platform covers ~5 m
    cfg = waveform("3tx-64loops")
    n_obl = 8 if fast else 20
    dur = n_obl * cfg.frame_period_s
    oblique = _room([15.0, 16.0, 13.0, 17.5, 14.0], [17, -22, 20, -18, 24], [8, 8, 6, 10, 7])
    out.append(
        Scene(
            "oblique",
            make_scenario(
                cfg,
                oblique,
                speed=SpeedProfile.ramp(1.2, 2.0, dur),
                snr_db=30,
                frames=n_obl,
                name="oblique",
            ),
            0.020,
        )
    )
    cfg = waveform("2tx-128" if fast else "2tx-256-200")
    dur = n * cfg.frame_period_s
    walker = Walker(
        (0.3, 4.5, 0.0), velocity_mps=(0.0, -1.1, 0.0), reflectivity=6.0, limb_reflectivity=1.0
    )
    out.append(
        Scene(
            "walker-vibration-lowsnr",
            make_scenario(
                cfg,
                static,
                speed=Motion(
                    SpeedProfile.ramp(0.2, 0.6, dur),
                    vibration=(Vibration(40e-6, 23.0), Vibration(15e-6, 61.0, 40.0)),
                ),
                snr_db=8,
                frames=n,
                walkers=(walker,),
                platform=(PlatformReturn(0.7, azimuth_deg=5.0, reflectivity=0.4),),
                name="walker-vibration-lowsnr",
            ),
            0.020,
        )
    )
    return out


def run_scene(scene: Scene, methods=METHODS, **options) -> dict[str, dict[str, float]]:
    """Estimate every frame of ``scene`` with each method.

    Returns
    -------
    dict
        method -> ``{"mae_mps", "max_abs_mps", "n_missing", "seconds"}``.
    """
    sc = scene.scenario
    synth = Synthesizer(sc, seed=scene.seed)
    frames = sc.frames
    truth = synth.frame_velocity(np.arange(frames))
    ests = {m: make_estimator(sc.config, m, options) for m in methods}
    if "doppler-interp" in methods:
        # the interpolated baseline with the phase method's angle correction, for honesty
        ests["doppler-interp+angle"] = make_estimator(
            sc.config, "doppler-interp", {"doppler_angle": True, **options}
        )
    methods = tuple(ests)
    errs = {m: [] for m in methods}
    secs = dict.fromkeys(methods, 0.0)
    for f in range(frames):
        cube = synth.frame(f)
        for m, est in ests.items():
            t = time.perf_counter()
            fe = est.process(cube, f)
            secs[m] += time.perf_counter() - t
            errs[m].append(fe.velocity_mps - truth[f])
    out = {}
    for m in methods:
        e = np.asarray(errs[m])
        good = np.isfinite(e)
        out[m] = {
            "mae_mps": float(np.mean(np.abs(e[good]))) if good.any() else math.nan,
            "max_abs_mps": float(np.max(np.abs(e[good]))) if good.any() else math.nan,
            "n_missing": int((~good).sum()),
            "seconds": secs[m] / frames,
        }
    return out


def run_real_static(method: str = "phase", **options) -> np.ndarray | None:
    """Velocities of the 4 frames of the real static capture (None when absent)."""
    from mmphase.radar.capture import open_capture
    from mmphase.radar.load import load_config
    from mmphase.velocity import estimate_capture

    if not (REAL_STATIC / "adc_data.bin").exists():
        return None
    cfg = load_config(REAL_STATIC / "adc_data.cfg")
    with open_capture(REAL_STATIC / "adc_data.bin", cfg) as cap:
        return np.array([e.velocity_mps for e in estimate_capture(cap, cfg, method, options)])


def builtin_table() -> int:
    """MAE of each method on every built-in scenario of :mod:`mmphase.sim`."""
    from mmphase.sim import get_scenario, list_scenarios

    print(
        "| scenario | waveform | frames | phase MAE (mm/s) | phase max | doppler MAE "
        "| doppler-interp MAE |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name, _ in list_scenarios():
        sc = get_scenario(name)
        r = run_scene(Scene(name, sc, float("nan")))
        cfg = sc.config
        wave = f"{cfg.n_tx}TX {cfg.num_samples} smp {cfg.loops_per_frame} loops"
        print(
            f"| {name} | {wave} | {sc.frames} | {r['phase']['mae_mps'] * 1e3:.2f} | "
            f"{r['phase']['max_abs_mps'] * 1e3:.2f} | {r['doppler']['mae_mps'] * 1e3:.1f} | "
            f"{r['doppler-interp']['mae_mps'] * 1e3:.1f} |",
            flush=True,
        )
    return 0


def snr_sweep_table(snrs=(10.0, 5.0, 0.0, -5.0), frames: int = 15) -> int:
    """Phase MAE of the built-in ``default`` and ``walker`` scenarios at lower SNRs."""
    import dataclasses

    from mmphase.sim import get_scenario

    print("| scenario | snr_db | frames | phase MAE (mm/s) | phase max | doppler MAE |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name in ("default", "walker"):
        for snr in snrs:
            sc = get_scenario(name)
            sc = sc.replace(noise=dataclasses.replace(sc.noise, snr_db=snr), frames=frames)
            r = run_scene(Scene(name, sc, float("nan")), methods=("phase", "doppler"))
            ph = r["phase"]
            print(
                f"| {name} | {snr:g} | {frames} | {ph['mae_mps'] * 1e3:.2f} | "
                f"{ph['max_abs_mps'] * 1e3:.2f} | {r['doppler']['mae_mps'] * 1e3:.1f} |",
                flush=True,
            )
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--fast", action="store_true", help="the smoke versions (few frames)")
    p.add_argument("--only", default=None, help="run scenes whose name contains this")
    p.add_argument(
        "--builtin", action="store_true", help="the built-in scenarios of mmphase.sim instead"
    )
    p.add_argument(
        "--snr-sweep", action="store_true", help="the default and walker scenarios at lower SNRs"
    )
    args = p.parse_args(argv)
    if args.snr_sweep:
        return snr_sweep_table()
    if args.builtin:
        return builtin_table()
    print(
        "| scene | waveform | frames | phase MAE (mm/s) | doppler MAE | doppler-interp MAE "
        "| doppler-interp + angle | phase / doppler | target |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for sc in scenes(fast=args.fast):
        if args.only and args.only not in sc.name:
            continue
        r = run_scene(sc)
        ph, dp, di = (r[m]["mae_mps"] * 1e3 for m in METHODS)
        da = r["doppler-interp+angle"]["mae_mps"] * 1e3
        print(
            f"| {sc.name} | {sc.scenario.config.source.split(':')[-1]} | "
            f"{sc.scenario.frames} | {ph:.2f} | {dp:.1f} | {di:.1f} | {da:.1f} | {ph / dp:.3f} | "
            f"<= {sc.target_mae_mps * 1e3:.0f} |",
            flush=True,
        )
    for m in METHODS:
        v = run_real_static(m)
        if v is not None:
            print(
                f"| real-static-awr1843 ({m}) | 2tx-128 | {v.size} | median abs "
                f"{np.median(np.abs(v)) * 1e3:.2f} mm/s | | | | | <= 2 (phase) |"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
