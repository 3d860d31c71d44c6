"""Evaluate the learned baselines beside phase, Doppler and IMU on a campaign of runs.

For every run directory of CAMPAIGN (adc_data.bin, radar.cfg, groundtruth.csv, imu.csv)
this runs the commands a user would run::

    mmphase estimate RUN --method phase          --out OUT/RUN/phase.csv
    mmphase estimate RUN --method doppler        --out OUT/RUN/doppler.csv
    mmphase estimate RUN --method doppler-interp --out OUT/RUN/doppler-interp.csv
    mmphase imu RUN/imu.csv --config RUN/radar.cfg --out OUT/RUN/imu.csv
    mmphase estimate RUN --method learned --no-imu [--model M] --out OUT/RUN/learned.csv
    mmphase estimate RUN --method learned [--model M] --out OUT/RUN/learned-imu.csv
    mmphase estimate RUN --method milliego          --out OUT/RUN/milliego.csv

(the ``imu`` line is run as the library call it makes when the run's ``simulation.json``
names a board, since ``mmphase imu`` has no ``--board``; ``learned``: the velocity network
alone; ``learned-imu``: fused with the run's IMU log; ``milliego``: the milliEgo-style
network with the IMU log) and pools the per-frame absolute
errors of the forward velocity over all runs, by truth-speed band and by scene family (a
run's family: its ``simulation.json`` scenario name without the run number; a built-in
scenario is its own family). For ``learned`` it also gives the share of frames whose error
is within one and two of its standard deviations. With ``--planar`` the phase method runs
with ``--motion planar`` and ``v_y`` is scored too. Writes OUT/summary.json and
OUT/summary.md.

Usage::

    python benchmarks/learned_eval.py CAMPAIGN --out OUT [--model MODEL] [--label TEXT] [--reuse]
        [--planar] [--no-milliego]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from mmphase.cli import main as mmphase
from mmphase.io.tables import read_estimates
from mmphase.learned.data import find_runs, read_groundtruth

METHODS = ("phase", "doppler", "doppler-interp", "imu", "learned", "learned-imu", "milliego")
MODEL_METHODS = ("learned", "learned-imu")
"""Methods that depend on ``--model`` (the rest are reused with ``--reuse``)."""
LATERAL_METHODS = ("phase", "learned", "milliego")
BANDS = ((0.0, 0.1), (0.1, 0.3), (0.3, 0.6), (0.6, 1.0), (1.0, 1.5), (1.5, 10.0))


def _run(argv: list[str]) -> None:
    code = mmphase(argv)
    if code != 0:
        raise SystemExit(f"failed ({code}): mmphase {' '.join(argv)}")


def _per_frame(t: np.ndarray, column: str, n: int) -> np.ndarray:
    v = np.full(n, np.nan)
    if column not in (t.dtype.names or ()):
        return v
    frames = t["frame"].astype(int)
    ok = frames < n
    v[frames[ok]] = t[column][ok]
    return v


def family(run: Path) -> str:
    """The run's scene family (its scenario name without a trailing run number)."""
    meta = run / "simulation.json"
    name = run.name
    if meta.is_file():
        name = str(json.loads(meta.read_text()).get("scenario", name))
    head, _, tail = name.rpartition("-")
    return head if head and tail.isdigit() else name


def _commands(
    run: Path, files: dict, model: Path | None, planar: bool, ego_model: Path | None = None
) -> dict[str, list[str]]:
    cfg = str(run / "radar.cfg")
    m = ["--model", str(model)] if model is not None else []
    me = ["--model", str(ego_model)] if ego_model is not None else []
    motion = ["--motion", "planar"] if planar else []
    return {
        "phase": ["estimate", str(run), "--method", "phase", *motion],
        "doppler": ["estimate", str(run), "--method", "doppler"],
        "doppler-interp": ["estimate", str(run), "--method", "doppler-interp"],
        "imu": ["imu", str(run / "imu.csv"), "--config", cfg],
        "learned": ["estimate", str(run), "--method", "learned", "--no-imu", *m],
        "learned-imu": ["estimate", str(run), "--method", "learned", *m],
        "milliego": ["estimate", str(run), "--method", "milliego", *me],
    }


def _imu_baseline(run: Path, out: Path) -> None:
    """What ``mmphase imu RUN/imu.csv --config RUN/radar.cfg`` writes, for any board (the
    library call: ``mmphase imu`` has no ``--board``)."""
    from mmphase.io.imu_csv import read_imu_csv
    from mmphase.learned.velnet_infer import imu_baseline_per_frame
    from mmphase.radar.load import load_config
    from mmphase.sim.recording import recorded_board

    config = load_config(run / "radar.cfg", board=recorded_board(run))
    n = read_groundtruth(run / "groundtruth.csv")[0].size
    v = imu_baseline_per_frame(read_imu_csv(run / "imu.csv"), config, n)
    lines = ["frame,time_s,velocity_mps"]
    lines += [f"{k},{k * config.frame_period_s:.6f},{x:.9g}" for k, x in enumerate(v)]
    out.write_text("\n".join(lines) + "\n")


def evaluate_run(
    run: Path, out: Path, model, methods, reuse=False, planar=False, ego_model=None
) -> dict:
    """Per-frame estimates of every method for one run, the truth, the learned sigma
    (``model``: the velocity network's, ``ego_model``: milliEgo's; None: the shipped)."""
    out.mkdir(parents=True, exist_ok=True)
    files = {m: out / f"{m}.csv" for m in methods}
    for m, argv in _commands(run, files, model, planar, ego_model).items():
        keep = reuse == "all" or (reuse and m not in MODEL_METHODS)
        if m not in methods or (keep and files[m].is_file()):
            continue
        if m == "imu" and (run / "simulation.json").is_file():
            _imu_baseline(run, files[m])  # a board other than the default: no --board there
            continue
        _run([*argv, "--out", str(files[m]), *([] if m == "imu" else ["-q"])])
    truth, truth_vy = read_groundtruth(run / "groundtruth.csv")
    result = {"truth": truth, "family": family(run)}
    result["truth_vy"] = truth_vy if truth_vy is not None else np.full(truth.size, np.nan)
    for m in methods:
        t = read_estimates(files[m])
        result[m] = _per_frame(t, "velocity_mps", truth.size)
        if m == "learned":
            result["learned_std"] = _per_frame(t, "velocity_std_mps", truth.size)
        if m in LATERAL_METHODS:
            result[m + "_vy"] = _per_frame(t, "velocity_y_mps", truth.size)
    return result


def _mae(v, truth) -> float | None:
    has = np.isfinite(v) & np.isfinite(truth)
    return float(np.abs(v - truth)[has].mean()) if has.any() else None


def summarise(per_run: dict, methods) -> dict:
    truth = np.concatenate([r["truth"] for r in per_run.values()])
    summary: dict = {"runs": len(per_run), "frames": int(truth.size), "methods": {}}
    for m in methods:
        v = np.concatenate([r[m] for r in per_run.values()])
        bands = {}
        for lo, hi in BANDS:
            sel = (np.abs(truth) >= lo) & (np.abs(truth) < hi)
            bands[f"{lo:g}-{hi:g}"] = {
                "mae_mps": _mae(v[sel], truth[sel]),
                "n_frames": int(sel.sum()),
            }
        summary["methods"][m] = {
            "mae_mps": _mae(v, truth),
            "coverage": float(np.isfinite(v).mean()),
            "bands": bands,
        }
    fams = sorted({r["family"] for r in per_run.values()})
    summary["families"] = {}
    for f in fams:
        rs = [r for r in per_run.values() if r["family"] == f]
        t = np.concatenate([r["truth"] for r in rs])
        summary["families"][f] = {
            "runs": len(rs),
            "frames": int(t.size),
            **{m: _mae(np.concatenate([r[m] for r in rs]), t) for m in methods},
        }
    if "learned" in methods:
        v = np.concatenate([r["learned"] for r in per_run.values()])
        s = np.concatenate([r["learned_std"] for r in per_run.values()])
        z = np.abs(v - truth) / s
        ok = np.isfinite(z)
        summary["learned_sigma"] = {
            "within_1sigma": float(np.mean(z[ok] <= 1)) if ok.any() else None,
            "within_2sigma": float(np.mean(z[ok] <= 2)) if ok.any() else None,
            "median_std_mps": float(np.median(s[ok])) if ok.any() else None,
        }
    tvy = np.concatenate([r["truth_vy"] for r in per_run.values()])
    if np.isfinite(tvy).any():
        summary["lateral"] = {
            "frames": int(np.isfinite(tvy).sum()),
            "zero_answer_mae_mps": float(np.nanmean(np.abs(tvy))),
            **{
                m: _mae(np.concatenate([r[m + "_vy"] for r in per_run.values()]), tvy)
                for m in LATERAL_METHODS
                if m in methods
            },
        }
    summary["per_run_mae_mps"] = {
        name: {"family": r["family"], **{m: _mae(r[m], r["truth"]) for m in methods}}
        for name, r in per_run.items()
    }
    return summary


def markdown(summary: dict, label: str, per_run: bool = False) -> str:
    def cell(x):  # m/s -> mm/s
        return "-" if x is None else f"{1e3 * x:.1f}"

    methods = list(summary["methods"])
    bands = list(next(iter(summary["methods"].values()))["bands"])
    lines = [
        f"### {label}",
        "",
        f"{summary['runs']} runs, {summary['frames']} frames; forward-velocity MAE in mm/s by "
        "truth-speed band",
        "",
        "| method | all | " + " | ".join(f"{b} m/s" for b in bands) + " | coverage |",
        "| --- | ---: | " + " | ".join("---:" for _ in bands) + " | ---: |",
    ]
    for m, s in summary["methods"].items():
        row = [cell(s["bands"][b]["mae_mps"]) for b in bands]
        lines.append(
            f"| {m} | {cell(s['mae_mps'])} | " + " | ".join(row) + f" | {s['coverage']:.0%} |"
        )
    counts = [str(summary["methods"][methods[0]]["bands"][b]["n_frames"]) for b in bands]
    lines.append("| (frames) | " + str(summary["frames"]) + " | " + " | ".join(counts) + " | |")
    lines += [
        "",
        "By scene family (MAE, mm/s):",
        "",
        "| family | runs | frames | " + " | ".join(methods) + " |",
        "| --- | ---: | ---: |" + " ---: |" * len(methods),
    ]
    for f, r in summary["families"].items():
        lines.append(
            f"| {f} | {r['runs']} | {r['frames']} | "
            + " | ".join(cell(r[m]) for m in methods)
            + " |"
        )
    sig = summary.get("learned_sigma")
    if sig:
        lines += [
            "",
            f"`learned` sigma: {sig['within_1sigma']:.1%} of the frames within 1 "
            f"sigma, {sig['within_2sigma']:.1%} within 2 (a Gaussian: 68.3 %, 95.4 %); "
            f"median sigma {cell(sig['median_std_mps'])} mm/s.",
        ]
    lat = summary.get("lateral")
    if lat:
        lines += [
            "",
            f"Lateral v_y ({lat['frames']} frames), MAE mm/s: zero answer "
            f"{cell(lat['zero_answer_mae_mps'])}, "
            + ", ".join(f"{m} {cell(lat[m])}" for m in LATERAL_METHODS if m in lat)
            + ".",
        ]
    if per_run:
        lines += [
            "",
            "| run | family | " + " | ".join(methods) + " |",
            "| --- | --- |" + " ---: |" * len(methods),
        ]
        for name, r in summary["per_run_mae_mps"].items():
            lines.append(
                f"| {name} | {r['family']} | " + " | ".join(cell(r[m]) for m in methods) + " |"
            )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("campaign", type=Path)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--model", type=Path, default=None, help="default: the shipped model")
    p.add_argument(
        "--milliego-model", type=Path, default=None, help="default: the shipped milliego model"
    )
    p.add_argument("--label", default=None)
    p.add_argument("--reuse", action="store_true", help="keep the model-free CSVs already in OUT")
    p.add_argument("--reuse-all", action="store_true", help="keep every CSV already in OUT")
    p.add_argument("--summary-only", action="store_true", help="re-tabulate OUT/summary.json")
    p.add_argument("--planar", action="store_true", help="phase with --motion planar")
    p.add_argument("--no-milliego", action="store_true", help="leave the milliego method out")
    p.add_argument("--per-run", action="store_true", help="a per-run table too")
    p.add_argument(
        "--only", default=None, help="run only these methods (comma-separated), no summary"
    )
    a = p.parse_args(argv)
    if a.summary_only:
        summary = json.loads((a.out / "summary.json").read_text())
        print(markdown(summary, a.label or summary["campaign"], a.per_run))
        return 0
    methods = tuple(m for m in METHODS if not (a.no_milliego and m == "milliego"))
    if a.reuse_all:
        a.reuse = "all"
    if a.only:
        only = tuple(a.only.split(","))
        for run in find_runs(a.campaign):
            print(f"{run.name} ...", file=sys.stderr, flush=True)
            evaluate_run(run, a.out / run.name, a.model, only, a.reuse, a.planar, a.milliego_model)
        return 0
    per_run = {}
    for run in find_runs(a.campaign):
        print(f"{run.name} ...", file=sys.stderr, flush=True)
        per_run[run.name] = evaluate_run(
            run, a.out / run.name, a.model, methods, a.reuse, a.planar, a.milliego_model
        )
    summary = summarise(per_run, methods)
    summary["campaign"] = str(a.campaign)
    summary["model"] = str(a.model) if a.model else "shipped"
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    text = markdown(summary, a.label or f"{a.campaign} (model: {summary['model']})", a.per_run)
    (a.out / "summary.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
