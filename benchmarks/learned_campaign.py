"""Simulated campaigns for the learned baseline: the training set and the held-out test sets.

``train``: random scenes (3-8 point reflectors at 1.5-10 m and +-50 deg, sometimes a
pillar, an end wall at 10-14 m, a platform leakage return), random speed profiles
(constant, ramp, steps, stop-and-go, triangle; 0-1.5 m/s, capped so the drive stays in the
scene), some gentle turns and vibration, SNR 18-35 dB, on three waveforms: ``paper``,
``demo`` and ``3tx-64loops``.

``test``: what the model never saw - the built-in hand-made scenarios (``default``,
``turn``, ``stop-and-go``, ``multipath``, ``walker``, ``oblique``, ``crawl``,
``uncalibrated``, ``paper``) with their own waveforms, and the same scenes on the
``2tx-128`` waveform (the real capture's, not used in training), with seeds not used in
training.

``finetune``: a target scene (``multipath`` on the ``2tx-128`` waveform) with seeds
``1..N`` (to fine-tune on) and ``101..`` (to test on).

Usage::

    python benchmarks/learned_campaign.py train /tmp/learned/train --runs 48
    python benchmarks/learned_campaign.py test /tmp/learned/test
    python benchmarks/learned_campaign.py finetune /tmp/learned/target --runs 4
    python benchmarks/learned_campaign.py wide /tmp/learned/wide --runs 3000 --part 0/2
    python benchmarks/learned_campaign.py far /tmp/learned/wide --runs 600 --part 0/2

``wide``: the training set of the ``learned`` velocity network (``learned_wide.py``);
``far``: its far-field supplement (runs ``f00000 ...``, written beside the ``wide`` runs);
``bounce``: its multipath supplement (runs ``b00000 ...``, the same);
``walk``: its people supplement (runs ``p00000 ...``, the same).
``ood-test``: the built-in hand-made scenarios on a waveform no training set uses.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

from mmphase.sim import (
    ExtendedObject,
    Motion,
    Mount,
    Noise,
    PlatformReturn,
    Scenario,
    Scene,
    SpeedProfile,
    TiChirp,
    Vibration,
    YawWobble,
    get_scenario,
    get_waveform,
    reflectors_at,
    simulate,
    waveform_from_ti_units,
)

TRAIN_WAVEFORMS = ("paper", "demo", "3tx-64loops")
TEST_SCENARIOS = (
    "default",
    "turn",
    "stop-and-go",
    "multipath",
    "walker",
    "oblique",
    "crawl",
    "uncalibrated",
    "paper",
)
FRAMES = 48


def random_speed(rng: np.random.Generator, duration_s: float) -> SpeedProfile:
    """A random speed profile whose drive stays under about 6 m."""
    from learned_wide import speed_profile

    return speed_profile(rng, duration_s, vmax=min(1.5, 6.0 / duration_s), accel_mps2=0.8)


def random_scene(
    rng: np.random.Generator, n_range: tuple[int, int] = (3, 9), max_azimuth_deg: float = 50.0
) -> Scene:
    """A random scene: point reflectors, an end wall, sometimes a pillar, platform leakage."""
    n = int(rng.integers(*n_range))
    refl = reflectors_at(
        [float(x) for x in rng.uniform(1.5, 10.0, n)],
        azimuths_deg=[float(x) for x in rng.uniform(-max_azimuth_deg, max_azimuth_deg, n)],
        elevations_deg=[float(x) for x in rng.uniform(-10.0, 10.0, n)],
        reflectivity=[float(x) for x in rng.uniform(0.5, 5.0, n)],
    )
    objects = [
        ExtendedObject(
            "wall",
            (float(rng.uniform(-2, 2)), float(rng.uniform(10.0, 14.0)), 0.0),
            size_m=(float(rng.uniform(2.0, 8.0)), 0.0, 0.0),
            points=7,
            reflectivity=float(rng.uniform(1.0, 6.0)),
            name="end-wall",
        )
    ]
    if rng.random() < 0.5:
        objects.append(
            ExtendedObject(
                "pillar",
                (float(rng.uniform(-3, 3)), float(rng.uniform(3.0, 9.0)), 0.0),
                size_m=(0.0, 0.0, 1.2),
                points=3,
                reflectivity=float(rng.uniform(1.0, 4.0)),
                name="pillar",
            )
        )
    return Scene(
        reflectors=refl,
        objects=tuple(objects),
        platform=(PlatformReturn(0.06, reflectivity=0.02, name="leakage"),),
    )


def random_scenario(rng: np.random.Generator, waveform: str, k: int) -> Scenario:
    """A random scene and motion on ``waveform``."""
    config = get_waveform(waveform)
    duration = FRAMES * config.frame_period_s
    scene = random_scene(rng)
    heading = ((0.0, 0.0),)
    if rng.random() < 0.3:
        turn = float(rng.uniform(-25.0, 25.0))
        heading = ((0.0, 0.0), (duration * 0.3, 0.0), (duration * 0.9, turn))
    vibration = ()
    if rng.random() < 0.5:
        vibration = (Vibration(float(rng.uniform(0.01, 0.1)) * 1e-3, float(rng.uniform(5, 15))),)
    return Scenario(
        name=f"random-{k:03d}",
        description=f"random training scene {k} on {waveform}",
        config=config,
        frames=FRAMES,
        scene=scene,
        motion=Motion(random_speed(rng, duration), heading_knots=heading, vibration=vibration),
        noise=Noise(snr_db=float(rng.uniform(18.0, 35.0))),
    )


def write_train(out: Path, runs: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    for k in range(runs):
        waveform = TRAIN_WAVEFORMS[k % len(TRAIN_WAVEFORMS)]
        s = random_scenario(rng, waveform, k)
        run = out / f"{k:03d}-{waveform}"
        if (run / "simulation.json").is_file():
            continue  # written by an earlier call (resume / extend: same scenes)
        r = simulate(s, run, seed=seed * 1000 + k)
        print(
            f"{r.directory}: {waveform}, v {r.velocity_mps.min():.2f}..{r.velocity_mps.max():.2f}"
        )


PLANAR_KINDS = ("holonomic", "diff-drive", "rotate", "oblique")


def _knots(rng: np.random.Generator, duration_s: float, peak: float) -> tuple:
    """Four piecewise-linear knots over the run, each uniform in ``[-peak, peak]``."""
    times = np.linspace(0.0, duration_s, 4)
    values = rng.uniform(-peak, peak, 4)
    return tuple((float(t), float(v)) for t, v in zip(times, values, strict=True))


def random_planar_scenario(rng: np.random.Generator, waveform: str, k: int) -> Scenario:
    """A random scene with planar motion (the radar moves off its boresight) on ``waveform``.

    One of :data:`PLANAR_KINDS` (in turn, by ``k``): a holonomic platform sliding sideways
    while it drives (lateral up to 0.4 m/s); a differential-drive robot turning (up to
    0.8 rad/s, heading changes up to about 2 rad) with the radar 0.15-0.45 m ahead of its
    axle; the same robot rotating in place (up to 3 rad); a radar mounted 10-40 degrees off
    the direction of travel, sometimes with a hand's yaw wobble. Reflectors spread over
    +-70 degrees, all around for the turning kinds (some are always in view); the drive
    stays under about 6 m.
    """
    config = get_waveform(waveform)
    duration = FRAMES * config.frame_period_s
    kind = PLANAR_KINDS[k % len(PLANAR_KINDS)]
    turning = kind in ("diff-drive", "rotate")
    scene = random_scene(
        rng, n_range=(8, 15) if turning else (4, 11), max_azimuth_deg=180.0 if turning else 70.0
    )
    vmax = min(1.0, 6.0 / duration)
    if kind == "holonomic":
        motion = Motion(
            random_speed(rng, duration).scaled(float(rng.uniform(0.2, 1.0))),
            lateral_knots=_knots(rng, duration, min(0.4, 3.0 / duration)),
        )
    elif kind in ("diff-drive", "rotate"):
        speed = random_speed(rng, duration) if kind == "diff-drive" else SpeedProfile.constant(0.0)
        peak = min(0.8, (2.0 if kind == "diff-drive" else 3.0) / duration)
        yaw = _knots(rng, duration, peak)
        if kind == "rotate" and max(abs(v) for _, v in yaw) < 0.1:
            yaw = ((0.0, float(np.sign(rng.uniform(-1, 1)) * peak)),)
        motion = Motion(
            speed,
            yaw_rate_knots=yaw,
            mount=Mount(
                forward_m=float(rng.uniform(0.15, 0.45)), left_m=float(rng.uniform(-0.1, 0.1))
            ),
        )
    else:
        wobble = ()
        if rng.random() < 0.5:
            wobble = (YawWobble(float(rng.uniform(1.0, 6.0)), float(rng.uniform(0.3, 1.0))),)
        side = 1.0 if rng.random() < 0.5 else -1.0
        motion = Motion(
            random_speed(rng, duration).scaled(vmax / min(1.5, 6.0 / duration)),
            mount=Mount(yaw_deg=side * float(rng.uniform(10.0, 40.0))),
            yaw_wobble=wobble,
        )
    if rng.random() < 0.5:
        vib = Vibration(float(rng.uniform(0.01, 0.1)) * 1e-3, float(rng.uniform(5, 15)))
        motion = dataclasses.replace(motion, vibration=(vib,))
    return Scenario(
        name=f"planar-{kind}-{k:03d}",
        description=f"random planar training scene {k} ({kind}) on {waveform}",
        config=config,
        frames=FRAMES,
        scene=scene,
        motion=motion,
        noise=Noise(snr_db=float(rng.uniform(18.0, 35.0))),
    )


def write_planar(out: Path, runs: int, seed: int) -> None:
    rng = np.random.default_rng(seed + 500)
    for k in range(runs):
        waveform = TRAIN_WAVEFORMS[k % len(TRAIN_WAVEFORMS)]
        s = random_planar_scenario(rng, waveform, k)
        run = out / f"p{k:03d}-{waveform}"
        if (run / "simulation.json").is_file():
            continue
        r = simulate(s, run, seed=seed * 1000 + 500 + k)
        vy = r.velocity_xyz_mps[:, 1]
        print(
            f"{r.directory}: {s.name}, vx {r.velocity_mps.min():.2f}..{r.velocity_mps.max():.2f}"
            f", vy {vy.min():+.2f}..{vy.max():+.2f}"
        )


def _on_waveform(s: Scenario, waveform: str) -> Scenario:
    config = get_waveform(waveform)
    # keep the scenario's duration: as many frames as fit its time
    frames = max(20, round(s.frames * s.config.frame_period_s / config.frame_period_s))
    return s.replace(config=config, frames=frames)


def write_test(out: Path, seed: int) -> None:
    for name in TEST_SCENARIOS:
        s = get_scenario(name)
        for tag, scen in (("own", s), ("2tx-128", _on_waveform(s, "2tx-128"))):
            r = simulate(scen, out / f"{name}-{tag}", seed=seed)
            print(f"{r.directory}: {r.frames} frames")


OOD_WAVEFORM = waveform_from_ti_units(
    "ood-96", TiChirp(77, 7, 6, 45, 35, 96, 3000), (0, 2, 1), 96, 100
)
"""A waveform no training set uses: 3 TX, 96 samples at 3 Msps, 35 MHz/us, 96 loops, 10 FPS
(range resolution 0.14 m, velocity resolution 0.10 m/s)."""


def write_ood_test(out: Path, seed: int) -> None:
    """The built-in forward scenarios on :data:`OOD_WAVEFORM` (neither in any training)."""
    for name in TEST_SCENARIOS:
        s = get_scenario(name)
        frames = max(20, round(s.frames * s.config.frame_period_s / OOD_WAVEFORM.frame_period_s))
        r = simulate(s.replace(config=OOD_WAVEFORM, frames=frames), out / f"{name}-ood", seed=seed)
        print(f"{r.directory}: {r.frames} frames")


PLANAR_TEST_SCENARIOS = (
    "diff-drive-turn",
    "holonomic-slide",
    "rotate-in-place",
    "handheld-oblique",
    "handheld-uncalibrated",
)


def write_planar_test(out: Path, seed: int) -> None:
    """The built-in planar scenarios on their own waveform and (when not theirs) ``2tx-128``."""
    for name in PLANAR_TEST_SCENARIOS:
        s = get_scenario(name)
        todo = [("own", s)]
        if s.config.n_tx != 2:
            todo.append(("2tx-128", _on_waveform(s, "2tx-128")))
        for tag, scen in todo:
            r = simulate(scen, out / f"{name}-{tag}", seed=seed)
            print(f"{r.directory}: {r.frames} frames")


def write_finetune(out: Path, runs: int) -> None:
    s = _on_waveform(get_scenario("multipath"), "2tx-128")
    for k in range(1, runs + 1):
        # the same scene at a few speeds: the fine-tuning runs of the "target site"
        scale = 0.5 + k / runs
        m = dataclasses.replace(s.motion, speed=s.motion.speed.scaled(scale))
        simulate(s.replace(motion=m), out / "tune" / f"multipath-{k}", seed=k)
    for k in range(101, 104):
        scale = 0.6 + 0.4 * (k - 101)
        m = dataclasses.replace(s.motion, speed=s.motion.speed.scaled(scale))
        simulate(s.replace(motion=m), out / "test" / f"multipath-{k}", seed=k)
    print(f"{out}: tune/ and test/ written")


WIDE_SEED_OFFSETS = {"wide": 0, "far": 3000, "bounce": 4000, "id-test": 5000, "walk": 6000}
"""The kinds written by ``learned_wide.write_wide``, and what each adds to ``--seed``."""


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument(
        "which",
        choices=(
            "train",
            "planar",
            "test",
            "planar-test",
            "finetune",
            "wide",
            "far",
            "bounce",
            "walk",
            "id-test",
            "ood-test",
        ),
    )
    p.add_argument("out", type=Path)
    p.add_argument("--runs", type=int, default=48)
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--part", default="0/1", help="wide: this process's share, i/n")
    p.add_argument("--keep-adc", action="store_true", help="wide: keep adc_data.bin")
    a = p.parse_args(argv)
    if a.runs < 1 or not math.isfinite(a.seed):
        p.error("--runs must be >= 1")
    if a.which in WIDE_SEED_OFFSETS:
        from learned_wide import write_wide

        i, n = (int(x) for x in a.part.split("/"))
        write_wide(
            a.out,
            a.runs,
            a.seed + WIDE_SEED_OFFSETS[a.which],
            part=(i, n),
            keep_adc=a.keep_adc or a.which == "id-test",
            kind="wide" if a.which == "id-test" else a.which,
        )
        return 0
    if a.which == "train":
        write_train(a.out, a.runs, a.seed)
    elif a.which == "planar":
        write_planar(a.out, a.runs, a.seed)
    elif a.which == "planar-test":
        write_planar_test(a.out, 1000 + a.seed)
    elif a.which == "test":
        write_test(a.out, 1000 + a.seed)
    elif a.which == "ood-test":
        write_ood_test(a.out, 1000 + a.seed)
    else:
        write_finetune(a.out, a.runs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
