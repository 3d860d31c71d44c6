"""Scenarios as data: TOML round trip, built-ins, constructors, speed profiles and paths."""

from __future__ import annotations

import dataclasses
import math
import textwrap

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mmphase.errors import ConfigError
from mmphase.sim import (
    Motion,
    PlatformPath,
    SpeedProfile,
    Vibration,
    get_scenario,
    list_scenarios,
    load_scenario,
    loads_scenario,
    make_scenario,
    reflectors_at,
    scenario_to_toml,
)
from mmphase.sim.waveforms import WAVEFORMS

BUILTINS = [name for name, _ in list_scenarios()]

FULL_TOML = textwrap.dedent(
    """
    name = "everything"
    description = "one of each"
    frames = 7

    [radar]
    waveform = "paper"
    loops = 64
    tx_order = [0, 2]
    frame_period_ms = 150.0
    adc_bits = 14

    [motion]
    speed_knots = [[0.0, 0.1], [2.0, 0.5], [3.0, 0.5]]
    heading_knots = [[0.0, 10.0], [1.0, 20.0]]
    lead_in_accel_mps2 = 0.8

    [[motion.vibration]]
    amplitude_mm = 0.1
    frequency_hz = 15.0
    phase_deg = 30.0

    [noise]
    snr_db = 22.5
    signal_counts = 800.0

    [impairments]
    channel_phase_deg = 5.0
    dc_offset_counts = 3.0

    [sensors]
    vicon_rate_hz = 120.0
    vicon_noise_mm = 0.3
    vicon_dropout = 0.01
    imu_rate_hz = 250.0
    imu_still_s = 2.0

    [[scene.reflectors]]
    name = "a"
    position_m = [0.5, 4.0, 0.2]
    reflectivity = 2.0
    phase_deg = 45.0

    [[scene.reflectors]]
    name = "b"
    range_m = 6.0
    azimuth_deg = -20.0
    elevation_deg = 5.0

    [[scene.objects]]
    kind = "box"
    center_m = [0.0, 8.0, 0.0]
    size_m = [1.0, 0.5, 0.5]
    points = 6

    [[scene.walkers]]
    start_m = [1.0, 10.0, 0.0]
    velocity_mps = [0.0, -1.3, 0.0]
    stop_s = 4.0

    [[scene.platform]]
    range_m = 0.07

    [[scene.ghosts]]
    of = "a"
    wall_point_m = [2.0, 0.0, 0.0]
    """
)


@pytest.mark.parametrize("name", BUILTINS)
def test_builtin_scenarios_round_trip_through_toml(name, tmp_path):
    s = get_scenario(name)
    assert s.name == name
    text = scenario_to_toml(s)
    assert loads_scenario(text) == s
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    assert load_scenario(path) == s
    assert get_scenario(str(path)) == s


def test_required_builtins_and_paper_frame_size():
    for name in ("default", "paper", "crawl", "oblique", "walker", "stop-and-go"):
        assert name in BUILTINS
    assert all(description for _, description in list_scenarios())
    paper = get_scenario("paper")
    c = paper.config
    assert (c.n_tx, c.n_rx, c.num_samples, c.loops_per_frame) == (3, 4, 256, 182)
    assert c.frame_period_s == pytest.approx(0.2)
    assert c.frame_bytes == 182 * 3 * 4 * 256 * 4 == 2_236_416
    assert c.max_velocity_mps > 4 * 0.6
    assert c.warnings() == []
    v = paper.motion.mean_forward_velocity(np.arange(paper.frames) * 0.2, c.active_frame_time_s)
    assert v.min() == pytest.approx(0.03, abs=0.005) and v.max() == pytest.approx(0.6, abs=0.005)
    assert v.min() < c.velocity_resolution_mps < v.max()


def test_builtin_scenarios_meet_their_descriptions():
    crawl = get_scenario("crawl")
    t = np.arange(crawl.frames) * crawl.config.frame_period_s
    v = crawl.motion.effective_speed.speed(t)
    assert v.min() >= 0.01 - 1e-9 and v.max() <= 0.03 + 1e-9
    oblique = get_scenario("oblique")
    from mmphase.sim import Synthesizer

    synth = Synthesizer(oblique)
    for f in (0, oblique.frames - 1):
        truth = synth.point_truth(f * oblique.config.frame_period_s)
        off = np.degrees(
            np.arccos(
                np.cos(np.radians(truth["azimuth_deg"]))
                * np.cos(np.radians(truth["elevation_deg"]))
            )
        )
        assert np.all((off >= 15.0) & (off <= 35.0))
    t = np.arange(oblique.frames) * oblique.config.frame_period_s
    v = oblique.motion.effective_speed.speed(t)
    assert v.min() >= 1.2 - 1e-9 and v.max() <= 2.0 + 1e-9
    walker = get_scenario("walker")
    assert walker.motion.vibration and walker.noise.snr_db < 25
    synth = Synthesizer(walker)
    truth = synth.point_truth(1.0)
    refl = np.concatenate([synth.points.static_refl, synth.points.walker_refl])
    power = refl[: len(truth["range_m"])] / truth["range_m"][: len(refl)] ** 2
    assert truth["kind"][int(np.argmax(power))] == "walker"


def test_full_toml_reads_every_key():
    s = loads_scenario(FULL_TOML, source="full.toml")
    assert s.frames == 7
    assert s.config.loops_per_frame == 64 and s.config.tx_order == (0, 2)
    assert s.config.adc_bits == 14 and s.config.frame_period_s == pytest.approx(0.15)
    assert s.config.num_samples == WAVEFORMS["paper"].num_samples
    assert s.motion.speed.knots[1] == (2.0, 0.5)
    assert s.motion.heading_knots == ((0.0, 10.0), (1.0, 20.0))
    assert s.motion.vibration == (Vibration(0.1e-3, 15.0, 30.0),)
    assert s.noise.snr_db == 22.5 and s.noise.signal_counts == 800.0
    assert s.impairments.channel_phase_deg == 5.0 and s.impairments.channel_gain_db == 0.0
    assert s.impairments.dc_offset_counts == 3.0
    assert s.sensors.vicon_rate_hz == 120.0 and s.sensors.vicon_noise_m == pytest.approx(3e-4)
    b = s.scene.reflectors[1]
    az, el = math.radians(-20.0), math.radians(5.0)
    assert b.position_m == pytest.approx(
        (6 * math.sin(az) * math.cos(el), 6 * math.cos(az) * math.cos(el), 6 * math.sin(el))
    )
    assert s.scene.n_points == 2 + 6 + 5 + 1 + 1
    assert loads_scenario(scenario_to_toml(s)) == s


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("frames = 7", "frames = 7\nfrmes = 2"), "frmes"),
        (("loops = 64", "loopz = 64"), "loopz"),
        (('of = "a"', 'of = "zz"'), "'zz'"),
        (("points = 6", 'points = 6\nkind2 = "x"'), "kind2"),
        (("snr_db = 22.5", 'snr_db = "high"'), "snr_db"),
        (('kind = "box"', 'kind = "sphere"'), "sphere"),
        (("[[scene.platform]]\nrange_m = 0.07", "[[scene.platform]]\nrange_m = -1.0"), "range_m"),
        (("stop_s = 4.0", "stop_s = -4.0"), "stop_s"),
    ],
)
def test_toml_errors_name_the_problem(change, message):
    old, new = change
    assert old in FULL_TOML
    with pytest.raises(ConfigError, match=message):
        loads_scenario(FULL_TOML.replace(old, new), source="bad.toml")


def test_toml_errors_name_the_file(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("name = \n")
    with pytest.raises(ConfigError, match=r"broken\.toml"):
        load_scenario(path)
    with pytest.raises(ConfigError, match="not found"):
        load_scenario(tmp_path / "missing.toml")
    with pytest.raises(ConfigError, match="default, "):
        get_scenario("nonexistent")


def test_programmatic_construction_with_replace():
    base = get_scenario("paper")
    s = dataclasses.replace(
        base,
        config=base.config.replace(loops_per_frame=64, chirp_tx_masks=(1, 4)),
        motion=dataclasses.replace(base.motion, speed=SpeedProfile.constant(0.5)),
        frames=3,
    )
    assert s.config.n_tx == 2 and s.frames == 3
    assert loads_scenario(scenario_to_toml(s)) == s
    custom = make_scenario("3tx-64loops", reflectors_at([2.0, 3.0], [-10.0, 10.0]), speed=0.1)
    assert custom.config.loops_per_frame == 64 and len(custom.scene.reflectors) == 2


# ---------------------------------------------------------------- speed profiles
def test_speed_shapes_are_continuous_and_start_at_rest():
    shapes = [
        SpeedProfile.constant(0.4),
        SpeedProfile.ramp(0.03, 0.6, 10.0),
        SpeedProfile.steps([0.03, 0.3, 0.1], hold_s=2.0, accel_mps2=0.2),
        SpeedProfile.stop_and_go(0.4, go_s=2.0, stop_s=1.0, cycles=2),
        SpeedProfile.from_shape("triangle", peak_mps=0.5, duration_s=4.0),
    ]
    for shape in shapes:
        p = shape.with_lead_in(0.5)
        t = np.linspace(p.knots[0][0] - 1, p.knots[-1][0] + 1, 20001)
        v = p.speed(t)
        assert v[0] == 0.0
        assert np.max(np.abs(np.diff(v))) <= 0.5 * (t[1] - t[0]) * 1.0001 + 1e-12
        # distance is the exact integral of the speed
        d = p.distance(t)
        numeric = np.concatenate([[0.0], np.cumsum((v[1:] + v[:-1]) / 2 * np.diff(t))])
        assert np.allclose(d - d[0], numeric, atol=1e-6)  # trapezoid error at kinks


def test_steps_hold_their_speeds():
    p = SpeedProfile.steps([0.1, 0.2], hold_s=2.0, accel_mps2=0.1)
    assert float(p.speed(1.0)) == pytest.approx(0.1)
    assert float(p.speed(2.5)) == pytest.approx(0.15)
    assert float(p.speed(4.0)) == pytest.approx(0.2)


@settings(max_examples=25, deadline=None)
@given(
    speeds=st.lists(st.floats(-0.5, 2.0), min_size=1, max_size=5),
    heading=st.floats(-90.0, 90.0),
)
def test_path_matches_closed_form_for_constant_heading(speeds, heading):
    knots = tuple((1.5 * k, v) for k, v in enumerate(speeds))
    motion = Motion(SpeedProfile(knots), heading_knots=((0.0, heading),))
    path = PlatformPath.build(motion, -5.0, 10.0)
    t = np.linspace(-4.0, 9.0, 997)
    d = motion.forward_displacement(t)
    psi = math.radians(heading)
    expected = d[:, None] * np.array([-math.sin(psi), math.cos(psi), 0.0])
    assert np.max(np.abs(path.position(t) - expected)) < 1e-12
    # the tabulated (turning) code path agrees with the closed form too
    assert np.max(np.abs(path._hermite(t) - expected)) < 2e-7
    assert np.allclose(path.position(np.array([0.0])), 0.0, atol=1e-12)


def test_path_in_a_turn_follows_the_arc():
    rate_dps, speed = 10.0, 0.5
    motion = Motion(SpeedProfile(((-5.0, speed),)), heading_knots=((0.0, 0.0), (9.0, 90.0)))
    path = PlatformPath.build(motion, -1.0, 9.0)
    t = np.linspace(0.0, 9.0, 101)
    radius = speed / math.radians(rate_dps)
    psi = np.radians(rate_dps * t)
    # a left turn starting along +y at the origin: centre at (-radius, 0)
    expected = np.stack([-radius + radius * np.cos(psi), radius * np.sin(psi), 0 * t], axis=1)
    assert np.max(np.abs(path.position(t) - expected)) < 1e-7
