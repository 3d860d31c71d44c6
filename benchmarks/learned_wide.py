"""The wide training campaign of the ``learned`` velocity network (issue 23, item 3).

Every run is a random draw of: a **scene family** - ``sparse`` (3-8 point reflectors, an
end wall, sometimes a pillar), ``dense`` (15-40 reflectors, side walls, pillars, boxes:
clutter), ``movers`` (a sparse or dense scene with 1-3 people walking through it) or
``planar`` (the radar moving off its boresight: a sideways slide, a diff-drive turn with a
lever arm, a rotation in place, an oblique mount); a **waveform** - every built-in one
(``paper``, ``demo``, ``2tx-128``, ``3tx-64loops``; ``demo`` twice as often: the main one);
a **board** (``awr1843boost``, ``iwr6843isk``, ``iwr6843aop``: their arrays and bands); a
**speed profile** up to 2.5 m/s (constant, ramp, steps, stop-and-go, triangle); random
**SNR** (12-35 dB) and **channel calibration** errors (phase up to 25 deg, gain up to
1.5 dB, DC offsets), vibration. A scene's farthest content (reflectors, the end wall) is
8-27 m away, within 90 % of the waveform's range (beyond 8 m drawn brighter, as the far
walls and posts of the built-in scenes are). 16 frames a run. The far-field supplement
(:func:`far_run`) adds open spaces whose only content is 60-95 % of the range away and
10-40 deg off boresight; the multipath supplement (:func:`bounce_run`) reflectors beside
metal side walls with their ghosts; the people supplement (:func:`walk_run`) bright
walkers heading toward or away from the radar in a sparse scene. After simulating, the
run's cubes are cached (:mod:`mmphase.learned.samples`) and, unless ``keep_adc``, its
``adc_data.bin`` deleted (under 1 MB a run instead of tens of MB). Resumable: a run with
its cache is skipped. ``part=(i, n)`` makes run ``k`` this process's when ``k % n == i``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from mmphase.learned.cube import CubeGrid
from mmphase.learned.samples import cache_path, load_cube_run
from mmphase.sim import (
    ExtendedObject,
    Ghost,
    Impairments,
    Motion,
    Mount,
    Noise,
    PlatformReturn,
    Scenario,
    Scene,
    SpeedProfile,
    Vibration,
    Walker,
    YawWobble,
    get_waveform,
    reflectors_at,
    simulate,
)
from mmphase.sim.waveforms import for_board

WAVEFORMS = ("paper", "demo", "demo", "2tx-128", "3tx-64loops")
BOARDS = ("awr1843boost", "awr1843boost", "iwr6843isk", "iwr6843aop")
FAMILIES = ("sparse", "dense", "movers", "planar")
FRAMES = 16
VMAX = 2.5


def speed_profile(
    rng, duration_s: float, vmax: float = VMAX, accel_mps2: float = 1.5
) -> SpeedProfile:
    """A random speed profile up to ``vmax`` (``accel_mps2``: between the steps)."""
    shape = rng.choice(["constant", "ramp", "steps", "stop-and-go", "triangle"])
    if shape == "constant":
        return SpeedProfile.constant(float(rng.uniform(0.0, vmax)))
    if shape == "ramp":
        a, b = rng.uniform(0.0, vmax, 2)
        return SpeedProfile.ramp(float(a), float(b), duration_s)
    if shape == "steps":
        speeds = [float(v) for v in rng.uniform(0.0, vmax, 3)]
        return SpeedProfile.steps(speeds, hold_s=duration_s / 4, accel_mps2=accel_mps2)
    if shape == "stop-and-go":
        return SpeedProfile.stop_and_go(
            float(rng.uniform(0.2, vmax)), go_s=duration_s / 5, stop_s=duration_s / 6, cycles=2
        )
    return SpeedProfile.from_shape(
        "triangle", peak_mps=float(rng.uniform(0.2, vmax)), duration_s=duration_s, start_s=0.0
    )


def _points(rng, n: int, far_m: float, max_az: float):
    ranges = rng.uniform(1.0, far_m, n)
    # beyond 8 m a reflector is drawn brighter (as the far walls and posts of the
    # built-in scenes are), so that the far field is seen at every SNR
    gain = np.maximum(ranges / 8.0, 1.0) ** 2
    return reflectors_at(
        [float(x) for x in ranges],
        azimuths_deg=[float(x) for x in rng.uniform(-max_az, max_az, n)],
        elevations_deg=[float(x) for x in rng.uniform(-12.0, 12.0, n)],
        reflectivity=[float(x) for x in rng.uniform(0.3, 6.0, n) * gain],
    )


def _leakage(rng) -> tuple[PlatformReturn]:
    """The platform's own leakage return, 3-10 cm away (every scene of the campaign)."""
    return (PlatformReturn(float(rng.uniform(0.03, 0.1)), reflectivity=0.02, name="leak"),)


def scene(rng, family: str, drive_m: float, turning: bool, reach_m: float = 27.0) -> Scene:
    """A random scene of ``family`` that stays in view over a drive of ``drive_m``, its
    farthest content (reflectors, the end wall) at most ``reach_m`` away."""
    far = min(max(float(rng.uniform(8.0, reach_m)), drive_m + 6.0), reach_m)
    max_az = 180.0 if turning else 70.0
    dense = family == "dense" or (family == "movers" and rng.random() < 0.5)
    n = int(rng.integers(15, 41)) if dense else int(rng.integers(3, 9))
    refl = _points(rng, n + (8 if turning else 0), far, max_az)
    x, y = float(rng.uniform(-2, 2)), float(rng.uniform(min(drive_m + 4.0, far), far))
    objects = [_end_wall(rng, x, y, max_width_m=10.0, gain=max(far / 8.0, 1.0) ** 2)]
    if dense:
        for side in (-1.0, 1.0):
            if rng.random() < 0.7:
                objects.append(
                    ExtendedObject(
                        "line",
                        (side * float(rng.uniform(1.5, 4.0)), far / 2, 0.0),
                        size_m=(0.0, far, 0.0),
                        points=int(rng.integers(8, 16)),
                        reflectivity=float(rng.uniform(0.5, 3.0)),
                        name=f"side-{int(side)}",
                    )
                )
    for k in range(int(rng.integers(0, 4 if dense else 2))):
        objects.append(_post(rng, "pillar" if rng.random() < 0.6 else "box", far, f"obj-{k}"))
    walkers = []
    if family == "movers":
        for k in range(int(rng.integers(1, 4))):
            speed = float(rng.uniform(0.4, 1.6))
            heading = float(rng.uniform(0, 2 * np.pi))
            start = (float(rng.uniform(-3, 3)), float(rng.uniform(2.0, min(far, 16.0))), 0.0)
            velocity = (speed * np.cos(heading), speed * np.sin(heading), 0.0)
            walkers.append(_person(rng, k, start, velocity))
    return Scene(
        reflectors=refl,
        objects=tuple(objects),
        walkers=tuple(walkers),
        platform=_leakage(rng),
    )


def _end_wall(rng, x: float, y: float, max_width_m: float = 8.0, gain: float = 1.0):
    """The end wall at ``(x, y)``: 2 m to ``max_width_m`` wide, reflectivity 1-6 times
    ``gain``."""
    return ExtendedObject(
        "wall",
        (x, y, 0.0),
        size_m=(float(rng.uniform(2.0, max_width_m)), 0.0, 0.0),
        points=7,
        reflectivity=float(rng.uniform(1.0, 6.0)) * gain,
        name="end-wall",
    )


def _post(rng, kind: str, far_m: float, name: str):
    """A pillar or box 3 m to ``far_m`` ahead within +-3 m, reflectivity 1-4."""
    return ExtendedObject(
        kind,
        (float(rng.uniform(-3, 3)), float(rng.uniform(3.0, far_m)), 0.0),
        size_m=(0.4, 0.4, 1.2),
        points=3,
        reflectivity=float(rng.uniform(1.0, 4.0)),
        name=name,
    )


def _person(rng, k: int, start, velocity, bright=(5.0, 40.0), limb=(0.0, 6.0), stop_s=1e9):
    """Walker ``person-k`` from ``start`` at ``velocity``: its torso's reflectivity drawn
    from ``bright``, its limbs' from ``limb``, its gait and swing at random."""
    return Walker(
        start_m=start,
        velocity_mps=velocity,
        stop_s=stop_s,
        reflectivity=float(rng.uniform(*bright)),
        limb_reflectivity=float(rng.uniform(*limb)),
        gait_hz=float(rng.uniform(1.4, 2.2)),
        swing_m=float(rng.uniform(0.1, 0.3)),
        name=f"person-{k}",
    )


def _knots(rng, duration_s: float, peak: float) -> tuple:
    times = np.linspace(0.0, duration_s, 4)
    return tuple(
        (float(t), float(v)) for t, v in zip(times, rng.uniform(-peak, peak, 4), strict=True)
    )


def motion(rng, family: str, duration_s: float) -> tuple[Motion, str]:
    """A random motion; planar families pick a kind (returned as the name's suffix)."""
    if family != "planar":
        heading = ((0.0, 0.0),)
        if rng.random() < 0.3:
            turn = float(rng.uniform(-25.0, 25.0))
            heading = ((0.0, 0.0), (duration_s * 0.3, 0.0), (duration_s * 0.9, turn))
        return Motion(speed_profile(rng, duration_s), heading_knots=heading), family
    kind = str(rng.choice(["holonomic", "diff-drive", "rotate", "oblique"]))
    if kind == "holonomic":
        m = Motion(speed_profile(rng, duration_s, 1.5), lateral_knots=_knots(rng, duration_s, 0.8))
    elif kind in ("diff-drive", "rotate"):
        speed = (
            speed_profile(rng, duration_s, 1.5)
            if kind == "diff-drive"
            else SpeedProfile.constant(0.0)
        )
        yaw = _knots(rng, duration_s, 1.0)
        m = Motion(
            speed,
            yaw_rate_knots=yaw,
            mount=Mount(
                forward_m=float(rng.uniform(0.1, 0.5)), left_m=float(rng.uniform(-0.1, 0.1))
            ),
        )
    else:
        wobble = ()
        if rng.random() < 0.5:
            wobble = (YawWobble(float(rng.uniform(1.0, 6.0)), float(rng.uniform(0.3, 1.0))),)
        side = 1.0 if rng.random() < 0.5 else -1.0
        m = Motion(
            speed_profile(rng, duration_s, 2.0),
            mount=Mount(yaw_deg=side * float(rng.uniform(10.0, 45.0))),
            yaw_wobble=wobble,
        )
    return m, f"planar-{kind}"


def random_run(rng, k: int) -> Scenario:
    """Run ``k`` of the wide campaign."""
    waveform = str(rng.choice(WAVEFORMS))
    board = str(rng.choice(BOARDS))
    config = get_waveform(waveform)
    if board != config.board:
        config = for_board(config, board)
    family = str(rng.choice(FAMILIES))
    duration = FRAMES * config.frame_period_s
    mot, tag = motion(rng, family, duration)
    drive = VMAX * duration if family != "planar" else 2.0 * duration
    reach = min(0.9 * config.max_range_m, 27.0)
    sc = scene(rng, family, drive, tag in ("planar-diff-drive", "planar-rotate"), reach)
    if rng.random() < 0.5:
        vib = Vibration(float(rng.uniform(0.01, 0.15)) * 1e-3, float(rng.uniform(5, 25)))
        mot = dataclasses.replace(mot, vibration=(vib,))
    imp = Impairments()
    if rng.random() < 0.6:
        imp = Impairments(
            channel_phase_deg=float(rng.uniform(0, 25)),
            channel_gain_db=float(rng.uniform(0, 1.5)),
            dc_offset_counts=float(rng.uniform(0, 30)),
        )
    return Scenario(
        name=f"{tag}-{k:05d}",
        description=f"wide training run {k}: {tag} on {waveform} ({board})",
        config=config,
        frames=FRAMES,
        scene=sc,
        motion=mot,
        noise=Noise(snr_db=float(rng.uniform(12.0, 35.0))),
        impairments=imp,
    )


def far_scene(rng, reach_m: float) -> Scene:
    """An open space: 2-8 bright reflectors, all 10-40 deg off boresight and between 60 %
    and all of ``reach_m`` away, sometimes a far railing; nothing near the radar."""
    n = int(rng.integers(2, 9))
    side = np.where(rng.random(n) < 0.5, -1.0, 1.0)
    refl = reflectors_at(
        ranges_m=[float(x) for x in rng.uniform(0.6 * reach_m, reach_m, n)],
        azimuths_deg=[float(x) for x in side * rng.uniform(10.0, 40.0, n)],
        elevations_deg=[float(x) for x in rng.uniform(-3.0, 3.0, n)],
        reflectivity=[float(x) for x in rng.uniform(5.0, 30.0, n)],
    )
    objects = []
    if rng.random() < 0.5:
        r = float(rng.uniform(0.6, 0.95) * reach_m)
        az = np.deg2rad(float(rng.choice([-1.0, 1.0]) * rng.uniform(15.0, 35.0)))
        objects.append(
            ExtendedObject(
                "line",
                (float(r * np.sin(az)), float(r * np.cos(az)), 0.0),
                size_m=(0.0, float(rng.uniform(1.0, 4.0)), 0.0),
                points=4,
                reflectivity=float(rng.uniform(5.0, 20.0)),
                name="railing",
            )
        )
    return Scene(
        reflectors=refl,
        objects=tuple(objects),
        platform=_leakage(rng),
    )


def _forward_run(rng, name: str, description: str, make_scene) -> Scenario:
    """A supplement's run: ``make_scene(rng, reach_m)`` driven forward (sometimes turning
    gently) on any waveform (each equally) and board, its content within 95 % of the range
    (the cube's own limit), SNR 12-45 dB."""
    waveform = str(rng.choice(WAVEFORMS[:1] + WAVEFORMS[2:]))
    board = str(rng.choice(BOARDS))
    config = get_waveform(waveform)
    if board != config.board:
        config = for_board(config, board)
    mot, _ = motion(rng, "sparse", FRAMES * config.frame_period_s)
    sc = make_scene(rng, min(0.95 * config.max_range_m, 27.0))
    return Scenario(
        name=name,
        description=f"{description} on {waveform} ({board})",
        config=config,
        frames=FRAMES,
        scene=sc,
        motion=mot,
        noise=Noise(snr_db=float(rng.uniform(12.0, 45.0))),
    )


def far_run(rng, k: int) -> Scenario:
    """Run ``k`` of the far-field supplement (:func:`far_scene`, :func:`_forward_run`)."""
    return _forward_run(rng, f"far-{k:05d}", f"far-field run {k}", far_scene)


def bounce_scene(rng, reach_m: float) -> Scene:
    """Multipath: 3-10 reflectors beside a metal side wall (sometimes one on each side),
    1-4 of them with a ghost via the wall (radar -> reflector -> wall -> radar: a range
    rate that does not match its angle), sometimes an end wall; the content within
    ``reach_m``."""
    n = int(rng.integers(3, 11))
    names = [f"r{k}" for k in range(n)]
    far = float(rng.uniform(8.0, min(reach_m, 18.0)))
    refl = reflectors_at(
        [float(x) for x in rng.uniform(2.0, far, n)],
        azimuths_deg=[float(x) for x in rng.uniform(-30.0, 30.0, n)],
        elevations_deg=[float(x) for x in rng.uniform(-8.0, 8.0, n)],
        reflectivity=[float(x) for x in rng.uniform(1.0, 8.0, n)],
        names=names,
    )
    sides = [1.0 if rng.random() < 0.5 else -1.0]
    if rng.random() < 0.3:
        sides.append(-sides[0])
    objects, ghosts = [], []
    for side in sides:
        wall_x = side * float(rng.uniform(1.5, 4.0))
        objects.append(
            ExtendedObject(
                "line",
                (wall_x, far / 2, 0.0),
                size_m=(0.0, far, 0.0),
                points=int(rng.integers(6, 13)),
                reflectivity=float(rng.uniform(0.5, 2.0)),
                name=f"wall{int(side)}",
            )
        )
        for k in rng.choice(n, size=int(rng.integers(1, min(4, n) + 1)), replace=False):
            ghosts.append(
                Ghost(
                    of=names[int(k)],
                    wall_point_m=(wall_x, 0.0, 0.0),
                    wall_normal=(1.0, 0.0, 0.0),
                    reflectivity=float(rng.uniform(0.2, 0.7)),
                    name=f"ghost{int(side)}-{int(k)}",
                )
            )
    if rng.random() < 0.5:
        objects.append(_end_wall(rng, 0.0, far))
    return Scene(
        reflectors=refl,
        objects=tuple(objects),
        ghosts=tuple(ghosts),
        platform=_leakage(rng),
    )


def bounce_run(rng, k: int) -> Scenario:
    """Run ``k`` of the multipath supplement (:func:`bounce_scene`, :func:`_forward_run`)."""
    return _forward_run(rng, f"bounce-{k:05d}", f"multipath run {k}", bounce_scene)


def walk_scene(rng, reach_m: float) -> Scene:
    """People as the strongest return: 1-2 walkers 5-20x brighter than anything static,
    walking toward or away from the radar (within 25 deg of their line of sight) at
    0.5-1.6 m/s, some stopping within the run (0.2-1.2 s), in a sparse scene (2-6
    reflectors, sometimes an end wall and a pillar); the content within ``reach_m``."""
    far = float(rng.uniform(8.0, min(reach_m, 20.0)))
    n = int(rng.integers(2, 7))
    refl = _points(rng, n, far, 50.0)
    objects = []
    if rng.random() < 0.6:
        objects.append(_end_wall(rng, float(rng.uniform(-2, 2)), far))
    if rng.random() < 0.4:
        objects.append(_post(rng, "pillar", far, "pillar"))
    walkers = []
    for k in range(int(rng.integers(1, 3))):
        r0 = float(rng.uniform(3.0, min(far, 14.0)))
        az = np.deg2rad(float(rng.uniform(-35.0, 35.0)))
        pos = np.array([r0 * np.sin(az), r0 * np.cos(az)])
        toward = 1.0 if rng.random() < 0.6 else -1.0  # toward the radar, or away
        heading = np.arctan2(-pos[0], -pos[1]) if toward > 0 else np.arctan2(pos[0], pos[1])
        heading += np.deg2rad(float(rng.uniform(-25.0, 25.0)))
        speed = float(rng.uniform(0.5, 1.6))
        velocity = (speed * float(np.sin(heading)), speed * float(np.cos(heading)), 0.0)
        stop = float(rng.uniform(0.2, 1.2)) if rng.random() < 0.3 else 1e9
        start = (float(pos[0]), float(pos[1]), 0.0)
        walkers.append(_person(rng, k, start, velocity, (10.0, 40.0), (1.0, 6.0), stop))
    return Scene(
        reflectors=refl,
        objects=tuple(objects),
        walkers=tuple(walkers),
        platform=_leakage(rng),
    )


def walk_run(rng, k: int) -> Scenario:
    """Run ``k`` of the people supplement (:func:`walk_scene`, :func:`_forward_run`)."""
    return _forward_run(rng, f"walk-{k:05d}", f"people run {k}", walk_scene)


SUPPLEMENTS = {
    "wide": ("w", random_run),
    "far": ("f", far_run),
    "bounce": ("b", bounce_run),
    "walk": ("p", walk_run),
}
"""Campaign kinds: (run-name prefix, run generator)."""


def write_wide(
    out: Path,
    runs: int,
    seed: int,
    *,
    part=(0, 1),
    keep_adc: bool = False,
    kind: str = "wide",
) -> None:
    """Write runs ``0 .. runs - 1`` (this process's share) with their cube caches
    (``kind``: a key of :data:`SUPPLEMENTS`: ``far`` the far-field supplement, runs
    ``f00000 ...``, ``bounce`` the multipath one, ``b00000 ...``, ``walk`` the people
    one, ``p00000 ...``)."""
    grid = CubeGrid()
    prefix, make_run = SUPPLEMENTS[kind]
    for k in range(runs):
        rng = np.random.default_rng([seed, k])
        if k % part[1] != part[0]:
            continue
        run = out / f"{prefix}{k:05d}"
        if cache_path(run, grid).is_file() and (run / "groundtruth.csv").is_file():
            continue
        s = make_run(rng, k)
        try:
            simulate(s, run, seed=seed * 100000 + k)
        except Exception as exc:  # a draw the simulator refuses: skip it, say so
            print(f"{run}: skipped ({exc})", flush=True)
            continue
        r = load_cube_run(run, grid, write_cache=True)  # the run's own cache: part of it
        if not keep_adc:
            (run / "adc_data.bin").unlink(missing_ok=True)
        print(f"{run}: {s.name}, vx {r.vx.min():.2f}..{r.vx.max():.2f}", flush=True)
