"""Speed of the phase estimator against an earlier revision of itself, in one process.

The package of ``--against REV`` (default ``HEAD``) is taken from git (``git archive``),
renamed ``mmphase_ref`` (its imports rewritten) and imported beside the working tree's
``mmphase``; both estimators then run on the same simulated straight-run frames,
interleaved frame by frame in shuffled order (:func:`bench_estimate.interleaved`), for
each ``--motion``. Reported per chain: CPU time per frame (median) and, per round, the
CPU ratio to the reference's forward estimate and to the reference's same motion
(median, min-max over rounds). Same-process interleaving makes a few per cent visible
on a loaded machine, which sequential runs cannot.

``--scenario NAME`` runs on a recording of that built-in scenario (``--loops`` per
frame) instead of a waveform's straight run: the ``default`` scene has cells of two
directions, which the vector models split (the straight runs have none).

Run::

    python benchmarks/bench_ab.py                       # working tree vs HEAD, paper
    python benchmarks/bench_ab.py --against eec5724 --waveform paper --waveform demo
    python benchmarks/bench_ab.py --against a357568 --scenario default --loops 64
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import importlib  # noqa: E402
import inspect  # noqa: E402
import io  # noqa: E402
import re  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tarfile  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_estimate as be  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
REF = "mmphase_ref"


def rename_package(source: str, new: str = REF) -> str:
    """Python source with the package ``mmphase`` renamed in imports and dotted names.

    ``from mmphase.x import y``, ``import mmphase``, ``mmphase.x`` (also inside strings,
    e.g. ``importlib.import_module("mmphase.cli.estimate")``) become ``new...``; words
    such as ``mmphase_x``, ``mmphaseX`` or ``"mmphase estimate"`` (a command line) stay.

    Examples
    --------
    >>> rename_package("from mmphase.radar.config import x\\nimport mmphase\\n'mmphase estimate'")
    "from mmphase_ref.radar.config import x\\nimport mmphase_ref\\n'mmphase estimate'"
    """
    out = []
    for line in source.splitlines(keepends=True):
        stripped = line.lstrip()
        if stripped.startswith(("import mmphase", "from mmphase ")):
            line = re.sub(r"\bmmphase\b", new, line)
        else:
            line = re.sub(r"\bmmphase\.(?=[A-Za-z_])", new + ".", line)
        out.append(line)
    return "".join(out)


def extract_reference(rev: str, into: Path) -> Path:
    """``src/mmphase`` of ``rev`` as package ``mmphase_ref`` under ``into``; returns into."""
    data = subprocess.run(
        ["git", "-C", str(REPO), "archive", "--format=tar", rev, "src/mmphase"],
        check=True,
        capture_output=True,
    ).stdout
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        for member in tar.getmembers():
            if not member.isfile():
                continue
            rel = Path(member.name).relative_to("src/mmphase")
            dest = into / REF / rel
            dest.parent.mkdir(parents=True, exist_ok=True)
            raw = tar.extractfile(member).read()
            if dest.suffix == ".py":
                raw = rename_package(raw.decode()).encode()
            dest.write_bytes(raw)
    return into


def reference_api(package: str = REF):
    """``(make_estimator, load_config)`` of a package of either layout (flat or layered)."""
    velocity = importlib.import_module(f"{package}.velocity")
    for name in ("radar.load", "radar.config", "config"):
        try:
            return velocity.make_estimator, importlib.import_module(f"{package}.{name}").load_config
        except (ImportError, AttributeError):
            continue
    raise ImportError(f"{package}: no load_config")


def phase_estimator(make_estimator, config, motion: str):
    """A phase estimator of either API: options as a mapping, or as keywords (before the
    options dataclasses)."""
    parameters = inspect.signature(make_estimator).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values()):
        return make_estimator(config, "phase", motion=motion)
    return make_estimator(config, "phase", {"motion": motion})


OUTPUT_FIELDS = ("velocity_mps", "velocity_std_mps", "velocity_y_mps", "velocity_z_mps")


def output_differences(ref_est, cur_est, cap, n: int) -> dict[str, float]:
    """Largest absolute difference, over frames ``0 .. n-1`` estimated by both from
    fresh estimators, of each frame output (:data:`OUTPUT_FIELDS`, m/s) and of the
    reflectors' radial velocities (m/s) and azimuths (deg); ``inf`` when the statuses,
    the reflector counts or the NaN patterns differ."""
    worst = {f: 0.0 for f in (*OUTPUT_FIELDS, "radial_velocity_mps", "angle_deg")}

    def update(key, a, b):
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        if a.shape != b.shape or not np.array_equal(np.isnan(a), np.isnan(b)):
            worst[key] = np.inf
        elif a.size and not np.isnan(a).all():
            worst[key] = max(worst[key], float(np.nanmax(np.abs(a - b))))

    for i in range(n):
        r, c = ref_est.process_raw(cap.raw_frame(i), i), cur_est.process_raw(cap.raw_frame(i), i)
        if r.status != c.status or len(r.reflectors) != len(c.reflectors):
            return {k: np.inf for k in worst}
        for f in OUTPUT_FIELDS:
            update(f, getattr(r, f, np.nan), getattr(c, f, np.nan))
        for key in ("radial_velocity_mps", "angle_deg"):
            update(
                key,
                [getattr(x, key) for x in r.reflectors],
                [getattr(x, key) for x in c.reflectors],
            )
    return worst


def main(argv=None) -> int:
    from mmphase.sim import list_scenarios

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--against", default="HEAD", help="git revision of the reference")
    p.add_argument("--waveform", action="append", choices=be.WAVEFORMS)
    p.add_argument("--motion", action="append", choices=("forward", "planar", "3d"))
    p.add_argument("--rounds", type=int, default=8)
    p.add_argument("--round-frames", type=int, default=12)
    p.add_argument("--warmup", type=int, default=2)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument(
        "--scenario",
        action="append",
        choices=[name for name, _ in list_scenarios()],
        help="a built-in scenario's recording",
    )
    p.add_argument("--loops", type=int, default=None, help="loops per frame of --scenario")
    args = p.parse_args(argv)
    if args.rounds < 1 or args.round_frames < 1 or args.warmup < 0:
        p.error("--rounds and --round-frames must be >= 1, --warmup >= 0")
    if args.loops is not None and not 4 <= args.loops <= 255:
        p.error("--loops must be 4-255")
    motions = args.motion or ["forward", "planar", "3d"]
    if "forward" not in motions:
        motions.insert(0, "forward")
    from mmphase.radar.capture import open_capture
    from mmphase.radar.load import load_config
    from mmphase.velocity import make_estimator

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        sys.path.insert(0, str(extract_reference(args.against, tmp / "ref")))
        ref_make, ref_load = reference_api()
        load = os.getloadavg()
        print(
            f"working tree vs {args.against}; {args.rounds} rounds x {args.round_frames} "
            f"frames; load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}\n"
        )
        sources = [("scenario", s) for s in args.scenario or []]
        sources += [("waveform", w) for w in args.waveform or ([] if sources else ["paper"])]
        for kind, waveform in sources:
            d = tmp / waveform
            d.mkdir()
            n = args.warmup + args.round_frames
            if kind == "scenario":
                be.simulate_scenario(d, waveform, n, args.loops)
                adc, cfg_path = d / "adc_data.bin", d / "radar.cfg"
            else:
                adc, cfg_path = be.make_recording(d, n, n, waveform)
            cfg, ref_cfg = load_config(cfg_path), ref_load(cfg_path)
            with open_capture(adc, cfg) as cap:
                named = []
                for motion in motions:
                    for tag, make_est, c in (
                        ("reference", ref_make, ref_cfg),
                        ("current", make_estimator, cfg),
                    ):
                        try:
                            phase_estimator(make_est, c, motion)
                        except Exception:  # e.g. 3d on a waveform without TX1
                            continue

                        def make(make_est=make_est, c=c, motion=motion):
                            est = phase_estimator(make_est, c, motion)
                            return lambda i: est.process_raw(cap.raw_frame(i), i)

                        named.append((f"{tag} {motion}", make))
                t = be.interleaved(named, args.rounds, args.warmup, args.round_frames, args.seed)
                diffs = {}
                for motion in motions:
                    try:
                        pair = [
                            phase_estimator(mk, c, motion)
                            for mk, c in ((ref_make, ref_cfg), (make_estimator, cfg))
                        ]
                    except Exception:
                        continue
                    diffs[motion] = output_differences(*pair, cap, n)
            print(f"### {waveform}\n")
            print(
                "| chain | CPU median (ms) | vs reference forward | vs reference, same motion "
                "| vs current forward |"
            )
            print("| --- | ---: | --- | --- | --- |")
            for name, x in t.items():
                motion = name.split()[1]
                cells = []
                for base in ("reference forward", f"reference {motion}", "current forward"):
                    s = be.ratio_summary(be.per_round_ratios(x[0], t[base][0]))
                    cells.append(f"{s['median']:.2f}x ({s['min']:.2f}-{s['max']:.2f})")
                print(f"| {name} | {np.median(x[0]) * 1e3:.2f} | " + " | ".join(cells) + " |")
            print(
                f"\nOutputs, current against reference on the same {n} frames (largest "
                "absolute difference; m/s, azimuth deg):\n"
            )
            keys = (*OUTPUT_FIELDS, "radial_velocity_mps", "angle_deg")
            print("| motion | " + " | ".join(keys) + " |")
            print("| --- |" + " ---: |" * len(keys))
            for motion, d in diffs.items():
                print(f"| {motion} | " + " | ".join(f"{d[k]:.2g}" for k in keys) + " |")
            print()
        load = os.getloadavg()
        print(f"load average at the end {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
