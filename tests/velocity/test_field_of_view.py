"""A turn carries every static reflector out of the field of view and back.

The diff-drive robot (radar 0.30 m ahead of the axle) turns left while all its static
reflectors lie to the right: they pass beyond ``--max-angle`` (60 degrees) and the only
returns left in view near boresight move with the radar (zero Doppler: the TX-RX leakage
and its images). A static reflector seen from a moving radar has ``v_r = -u . v``; a
return at zero Doppler near boresight while the radar moves forward contradicts that,
yet, alone in view, it fits a radar at rest. The estimate must never be a confident wrong
velocity: every frame either has no estimate or an error within a few of its sigmas, and
the estimates come back when the robot turns back and the reflectors return.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from mmphase.sim import Motion, Mount, Reflector, SpeedProfile, Synthesizer
from mmphase.velocity import make_estimator
from mmphase.velocity.motion import Returns, Votes, fit_velocity_vector, line_of_sight
from mmphase.velocity.results import OK

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

MOUNT = (0.30, 0.0, 0.0)


def _scene():
    import accuracy as acc
    import accuracy_planar as ap

    cfg = acc.WAVEFORMS["2tx10-256s-200l-200ms"]
    # static reflectors 15-50 degrees to the right of the radar at t = 0
    spots = [(2.3, 50.0), (3.5, 25.0), (4.3, 52.0), (4.4, 15.0), (4.9, 45.0), (6.9, 55.0)]
    refl = tuple(
        Reflector(acc._polar(r, az, 1.0), 3.0, name=f"r{k}") for k, (r, az) in enumerate(spots)
    )
    frames = 16
    snr = acc._ref_snr_for(27.0, 10.0, 5.0)
    s = ap._base(cfg, refl, frames, snr, "fov-turn", ap._rig(np.random.default_rng(3)))
    # left turn (the reflectors swing right, out of view), then back (they return)
    yaw = ((0.0, 0.0), (0.3, 0.6), (1.3, 0.6), (1.6, -0.6), (4.0, -0.6))
    motion = Motion(
        SpeedProfile.constant(0.3),
        yaw_rate_knots=yaw,
        lead_in_accel_mps2=0.5,
        lead_in_yaw_accel_rps2=1.5,
        mount=Mount(forward_m=MOUNT[0]),
    )
    return s.replace(motion=motion)


def _benchmark_scene():
    """The planar benchmark's diff-drive scene of seed 2 whose reflectors (14-55 deg
    right) leave the field of view in a left turn: vx 173 mm/s MAE before the check
    returns and the prediction gate."""
    import accuracy_planar as ap

    return ap.diff_drive_variants(False, 2)[2].scenario


@pytest.mark.parametrize("which", ["turn-and-back", "benchmark-seed2"])
def test_reflectors_leaving_the_field_of_view_give_no_confident_wrong_velocity(which):
    sc = _scene() if which == "turn-and-back" else _benchmark_scene()
    cfg = sc.config
    synth = Synthesizer(sc, seed=2)
    t0 = np.arange(sc.frames) * cfg.frame_period_s
    truth = sc.motion.mean_radar_velocity(t0, cfg.active_frame_time_s)
    est = make_estimator(
        cfg, "phase", {"motion": "planar", "platform": "diff-drive", "mount": Mount(*MOUNT)}
    )
    out = [est.process(synth.frame(f), f) for f in range(sc.frames)]
    vx = np.array([r.velocity_mps for r in out])
    vy = np.array([r.velocity_y_mps for r in out])
    sx = np.array([r.velocity_std_mps for r in out])
    sy = np.array([r.velocity_y_std_mps for r in out])
    has = np.isfinite(vx)
    assert all((r.status == OK) == h for r, h in zip(out, has, strict=True))
    # the scene does what it says: in the turn no static reflector is within 60 degrees
    # of boresight, only the returns that move with the radar
    for f in (7, 8) if which == "turn-and-back" else (8, 9):
        moving = [
            r
            for r in out[f].reflectors
            if abs(r.radial_velocity_mps) > 0.05 and r.snr_db > 15 and r.coherence > 0.9
        ]
        assert moving and min(abs(r.angle_deg) for r in moving) > 60.0
    ex, ey = vx - truth[:, 0], vy - truth[:, 1]
    zx, zy = np.abs(ex[has]) / sx[has], np.abs(ey[has]) / sy[has]
    print(
        f"frames with an estimate: {has.mean():.0%}; worst |err|/sigma vx {zx.max():.1f}, "
        f"vy {zy.max():.1f}; worst |err| vx {np.abs(ex[has]).max() * 1e3:.1f} mm/s"
    )
    # never a confident wrong velocity: every estimate within 4 of its sigmas
    assert zx.max() <= 4.0 and zy.max() <= 4.0
    # most frames keep an estimate (the reflectors beyond the field of view still vote)
    assert has.mean() >= 0.75
    if which != "turn-and-back":
        return
    # back from the turn: estimates again, to the millimetre-per-second level
    tail = slice(sc.frames - 4, sc.frames)
    assert has[tail].all()
    assert np.abs(ex[tail]).max() <= 0.005 and np.abs(ey[tail]).max() <= 0.01


def test_returns_beyond_the_view_vote_but_are_fitted_only_when_needed():
    """Three returns at zero Doppler near boresight (moving with the radar) against two
    static reflectors in view and two beyond it: the beyond-view pair decides the
    consensus; with two informative reflectors in view the fit uses those alone, with one
    it takes the beyond-view supporters too."""
    v = np.array([0.3, 0.15])
    az = np.array([0.5, -0.3, 1.0, 40.0, 50.0, 70.0, 78.0])
    vr = -line_of_sight(az, np.zeros(az.size)) @ v
    vr[:3] = 0.0  # the returns moving with the radar
    sig = np.full(az.size, 1e-3)
    s_az = np.full(az.size, np.radians(0.5))
    beyond = np.abs(az) > 60
    still = np.abs(vr) < 4e-3
    obs = Returns(vr, sig, az, np.zeros(az.size), s_az)
    f = fit_velocity_vector(obs, votes=Votes(stationary=still), vote_only=beyond)
    assert np.allclose(f.velocity, v, atol=2e-3)
    assert f.inlier.tolist() == [False, False, False, True, True, False, False]
    # without the beyond-view votes the zero-Doppler returns win: a radar "at rest"
    g = fit_velocity_vector(obs, votes=Votes(stationary=still))
    g_in = fit_velocity_vector(
        Returns(vr[~beyond], sig[~beyond], az[~beyond], np.zeros(5), s_az[~beyond]),
        votes=Votes(stationary=still[~beyond]),
    )
    assert abs(g_in.velocity[0]) < 0.01  # in view alone: confidently wrong
    assert np.allclose(g.velocity, v, atol=2e-3)  # all fitted alike: right (the control)
    # one static reflector in view: the beyond-view supporters enter the fit
    keep = np.array([True, True, True, True, False, True, True])
    h = fit_velocity_vector(
        Returns(vr[keep], sig[keep], az[keep], np.zeros(6), s_az[keep]),
        votes=Votes(stationary=still[keep]),
        vote_only=beyond[keep],
    )
    assert np.allclose(h.velocity, v, atol=2e-3)
    assert h.inlier.tolist() == [False, False, False, True, True, True]


@pytest.mark.parametrize(
    "option",
    [
        {"check_angle_deg": float("nan")},
        {"check_angle_deg": 90.0},
        {"check_angle_deg": -1.0},
        {"max_accel_mps2": 0.0},
        {"max_accel_mps2": float("inf")},
        {"max_accel_mps2": -1.0},
    ],
)
def test_field_of_view_options_are_checked(option):
    import accuracy as acc
    from mmphase.errors import ConfigError

    with pytest.raises(ConfigError):
        make_estimator(
            acc.WAVEFORMS["2tx10-256s-200l-200ms"], "phase", {"motion": "planar", **option}
        )
