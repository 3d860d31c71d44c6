"""Draw ``docs/method.png``: the phase method on the built-in ``default`` scenario.

Top: the unwrapped slow-time phase of each kept reflector in one frame (its slope is the
radial velocity). Middle: per-frame velocity of the three methods against the truth.
Bottom: the phase method's error, mm/s.

Run from the repository's root (``python docs/figures/make_all.py`` runs every figure
script)::

    python docs/figures/method.py [--out docs/method.png] [--frame 20]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from mmphase.sim import Synthesizer, get_scenario
from mmphase.velocity import METHODS, make_estimator

REPO = Path(__file__).resolve().parents[2]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="default")
    p.add_argument("--out", type=Path, default=REPO / "docs" / "method.png")
    p.add_argument("--frame", type=int, default=20, help="frame whose phases are drawn")
    args = p.parse_args(argv)
    sc = get_scenario(args.scenario)
    cfg = sc.config
    synth = Synthesizer(sc, seed=0)
    n = sc.frames
    truth = synth.frame_velocity(np.arange(n))
    ests = {m: make_estimator(cfg, m, {"keep_phase": m == "phase"}) for m in METHODS}
    vel = {m: np.full(n, np.nan) for m in METHODS}
    phases = refl = None
    for f in range(n):
        cube = synth.frame(f)
        for m, e in ests.items():
            fe = e.process(cube, f)
            vel[m][f] = fe.velocity_mps
            if m == "phase" and f == args.frame:
                phases, refl = list(e.reflector_phases), fe.reflectors
    t = np.arange(n) * cfg.frame_period_s
    fig, ax = plt.subplots(3, 1, figsize=(8, 10), constrained_layout=True)
    if phases is not None:
        tl = np.arange(cfg.loops_per_frame) * cfg.chirp_repeat_s * 1e3
        for ph, r in zip(phases, refl, strict=True):
            style = "-" if r.used else ":"
            ax[0].plot(
                tl,
                ph - ph[0],
                style,
                label=f"{r.range_m:.2f} m, {r.angle_deg:+.0f} deg, "
                f"v_r {r.radial_velocity_mps * 1e3:+.1f} mm/s" + ("" if r.used else " (not used)"),
            )
        ax[0].set_xlabel("slow time within the frame (ms)")
        ax[0].set_ylabel("unwrapped phase (rad)")
        ax[0].set_title(
            f"{args.scenario}: slow-time phase of the kept reflectors, frame {args.frame}"
        )
        ax[0].legend(fontsize=8)
    ax[1].plot(t, truth, "k-", lw=2, label="truth")
    for m, style in zip(METHODS, ("C0o-", "C3.--", "C2.:"), strict=True):
        mae = np.nanmean(np.abs(vel[m] - truth)) * 1e3
        ax[1].plot(t, vel[m], style, ms=3, label=f"{m} (MAE {mae:.2f} mm/s)")
    ax[1].set_xlabel("time (s)")
    ax[1].set_ylabel("forward velocity (m/s)")
    ax[1].legend(fontsize=8)
    ax[1].set_title("per-frame velocity")
    ax[2].plot(t, (vel["phase"] - truth) * 1e3, "C0o-", ms=3)
    ax[2].axhline(0, color="k", lw=0.5)
    ax[2].set_xlabel("time (s)")
    ax[2].set_ylabel("phase error (mm/s)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
