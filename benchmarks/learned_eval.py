"""Evaluate the learned baseline beside phase, Doppler and IMU on a campaign of runs.

For every run directory of CAMPAIGN (adc_data.bin, radar.cfg, groundtruth.csv, imu.csv)
this runs the commands a user would run::

    mmphase estimate RUN --method phase   --out OUT/RUN/phase.csv
    mmphase estimate RUN --method doppler --out OUT/RUN/doppler.csv
    mmphase estimate RUN --method learned --model MODEL --out OUT/RUN/learned.csv
    mmphase imu RUN/imu.csv --config RUN/radar.cfg --out OUT/RUN/imu.csv
    mmphase evaluate --estimate phase=... --estimate doppler=... --estimate imu=...
        --estimate learned=... --truth RUN/groundtruth.csv --config RUN/radar.cfg
        --align none --no-figures --out OUT/RUN/eval

and pools the per-frame absolute errors over all runs by truth-speed band (frames without
an estimate are counted separately, not as errors). With ``--planar`` the phase method runs
with ``--motion planar`` and the lateral velocity ``velocity_y_mps`` of phase and learned is
scored too (MAE of v_y against the truth's ``velocity_y_mps``; Doppler and IMU give none).
Writes OUT/summary.json and OUT/summary.md.

Usage::

    python benchmarks/learned_eval.py CAMPAIGN --out OUT [--model MODEL] [--label TEXT] [--reuse]
        [--planar]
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

METHODS = ("phase", "doppler", "imu", "learned")
LATERAL_METHODS = ("phase", "learned")
"""Methods with a lateral velocity (``--planar``)."""
BANDS = ((0.0, 0.1), (0.1, 0.3), (0.3, 0.6), (0.6, 1.0), (1.0, 10.0))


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


def evaluate_run(
    run: Path, out: Path, model: Path | None, reuse: bool = False, planar: bool = False
) -> dict[str, np.ndarray]:
    """Estimates of every method for one run: ``{method: velocity per frame}`` and truth
    (with ``planar``, also ``{method + "_vy": lateral velocity}`` and ``truth_vy``)."""
    out.mkdir(parents=True, exist_ok=True)
    files = {m: out / f"{m}.csv" for m in METHODS}
    cfg = str(run / "radar.cfg")
    # the baselines do not depend on the model: --reuse keeps them from an earlier call
    if not (reuse and files["phase"].is_file()):
        motion = ["--motion", "planar"] if planar else []
        phase = ["estimate", str(run), "--method", "phase", *motion]
        _run([*phase, "--out", str(files["phase"]), "-q"])
    if not (reuse and files["doppler"].is_file()):
        _run(["estimate", str(run), "--method", "doppler", "--out", str(files["doppler"]), "-q"])
    if not (reuse and files["imu"].is_file()):
        _run(["imu", str(run / "imu.csv"), "--config", cfg, "--out", str(files["imu"])])
    learned = ["estimate", str(run), "--method", "learned", "--out", str(files["learned"]), "-q"]
    if model is not None:
        learned += ["--model", str(model)]
    _run(learned)
    ev = ["evaluate", "--truth", str(run / "groundtruth.csv"), "--config", cfg]
    for m in METHODS:
        ev += ["--estimate", f"{m}={files[m]}"]
    _run([*ev, "--align", "none", "--no-figures", "--out", str(out / "eval")])
    truth, truth_vy = read_groundtruth(run / "groundtruth.csv")
    result = {"truth": truth}
    if planar:
        result["truth_vy"] = truth_vy if truth_vy is not None else np.full(truth.size, np.nan)
    for m in METHODS:
        t = read_estimates(files[m])
        result[m] = _per_frame(t, "velocity_mps", truth.size)
        if planar and m in LATERAL_METHODS:
            result[m + "_vy"] = _per_frame(t, "velocity_y_mps", truth.size)
    return result


def _lateral_summary(per_run: dict[str, dict[str, np.ndarray]]) -> dict:
    """MAE of v_y of the lateral methods, pooled and per run, m/s."""
    truth = np.concatenate([r["truth_vy"] for r in per_run.values()])
    out: dict = {
        "frames": int(np.isfinite(truth).sum()),
        # the error of always answering v_y = 0: what a lateral output has to beat
        "zero_answer_mae_mps": float(np.nanmean(np.abs(truth))),
        "methods": {},
        "per_run_mae_mps": {},
    }
    for m in LATERAL_METHODS:
        v = np.concatenate([r[m + "_vy"] for r in per_run.values()])
        has = np.isfinite(v) & np.isfinite(truth)
        out["methods"][m] = {
            "mae_mps": float(np.abs(v - truth)[has].mean()) if has.any() else None,
            "coverage": float(has.sum() / max(np.isfinite(truth).sum(), 1)),
        }
    for name, r in per_run.items():
        row = {}
        for m in LATERAL_METHODS:
            e = np.abs(r[m + "_vy"] - r["truth_vy"])
            row[m] = float(np.nanmean(e)) if np.isfinite(e).any() else None
        row["truth_abs_max_mps"] = float(np.nanmax(np.abs(r["truth_vy"])))
        row["zero_answer"] = float(np.nanmean(np.abs(r["truth_vy"])))
        out["per_run_mae_mps"][name] = row
    return out


def summarise(per_run: dict[str, dict[str, np.ndarray]]) -> dict:
    truth = np.concatenate([r["truth"] for r in per_run.values()])
    summary: dict = {"runs": len(per_run), "frames": int(truth.size), "methods": {}}
    for m in METHODS:
        v = np.concatenate([r[m] for r in per_run.values()])
        err = np.abs(v - truth)
        has = np.isfinite(v)
        bands = {}
        for lo, hi in BANDS:
            sel = has & (np.abs(truth) >= lo) & (np.abs(truth) < hi)
            inband = (np.abs(truth) >= lo) & (np.abs(truth) < hi)
            bands[f"{lo:g}-{hi:g}"] = {
                "mae_mps": float(err[sel].mean()) if sel.any() else None,
                "n_frames": int(inband.sum()),
                "n_estimated": int(sel.sum()),
            }
        summary["methods"][m] = {
            "mae_mps": float(err[has].mean()) if has.any() else None,
            "coverage": float(has.mean()),
            "bands": bands,
        }
    summary["per_run_mae_mps"] = {
        name: {
            m: (float(np.nanmean(np.abs(r[m] - r["truth"]))) if np.isfinite(r[m]).any() else None)
            for m in METHODS
        }
        for name, r in per_run.items()
    }
    if all("truth_vy" in r for r in per_run.values()):
        summary["lateral"] = _lateral_summary(per_run)
    return summary


def markdown(summary: dict, label: str) -> str:
    def cell(x):  # m/s -> mm/s
        return "-" if x is None else f"{1e3 * x:.1f}"

    bands = list(next(iter(summary["methods"].values()))["bands"])
    lines = [
        f"### {label}",
        "",
        f"{summary['runs']} runs, {summary['frames']} frames; MAE in mm/s by truth-speed band "
        "(frames: in the band; a method's frames without an estimate are left out of its MAE)",
        "",
        "| method | all | " + " | ".join(f"{b} m/s" for b in bands) + " | coverage |",
        "| --- | ---: | " + " | ".join("---:" for _ in bands) + " | ---: |",
    ]
    for m, s in summary["methods"].items():
        row = [cell(s["bands"][b]["mae_mps"]) for b in bands]
        lines.append(
            f"| {m} | {cell(s['mae_mps'])} | " + " | ".join(row) + f" | {s['coverage']:.0%} |"
        )
    counts = [str(summary["methods"]["phase"]["bands"][b]["n_frames"]) for b in bands]
    lines.append("| (frames) | " + str(summary["frames"]) + " | " + " | ".join(counts) + " | |")
    lines += [
        "",
        "| run (MAE, mm/s) | " + " | ".join(METHODS) + " |",
        "| --- |" + " ---: |" * len(METHODS),
    ]
    for name, r in summary["per_run_mae_mps"].items():
        lines.append(f"| {name} | " + " | ".join(cell(r[m]) for m in METHODS) + " |")
    lat = summary.get("lateral")
    if lat:
        lines += [
            "",
            f"Lateral velocity v_y, MAE in mm/s ({lat['frames']} frames; Doppler and IMU give "
            "no v_y):",
            "",
            "| run | max abs v_y | zero answer (mean abs v_y) | "
            + " | ".join(LATERAL_METHODS)
            + " |",
            "| --- | ---: | ---: |" + " ---: |" * len(LATERAL_METHODS),
            f"| **all** | | {cell(lat.get('zero_answer_mae_mps'))} | "
            + " | ".join(cell(lat["methods"][m]["mae_mps"]) for m in LATERAL_METHODS)
            + " |",
        ]
        for name, r in lat["per_run_mae_mps"].items():
            lines.append(
                f"| {name} | {cell(r['truth_abs_max_mps'])} | {cell(r.get('zero_answer'))} | "
                + " | ".join(cell(r[m]) for m in LATERAL_METHODS)
                + " |"
            )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("campaign", type=Path)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--model", type=Path, default=None, help="default: the shipped model")
    p.add_argument("--label", default=None)
    p.add_argument(
        "--reuse", action="store_true", help="keep phase/doppler/imu CSVs already in OUT"
    )
    p.add_argument("--summary-only", action="store_true", help="re-tabulate OUT/summary.json")
    p.add_argument(
        "--planar", action="store_true", help="phase with --motion planar; score v_y too"
    )
    a = p.parse_args(argv)
    if a.summary_only:
        summary = json.loads((a.out / "summary.json").read_text())
        print(markdown(summary, a.label or summary["campaign"]))
        return 0
    per_run = {}
    for run in find_runs(a.campaign):
        print(f"{run.name} ...", file=sys.stderr, flush=True)
        per_run[run.name] = evaluate_run(run, a.out / run.name, a.model, a.reuse, a.planar)
    summary = summarise(per_run)
    summary["campaign"] = str(a.campaign)
    summary["model"] = str(a.model) if a.model else "shipped"
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    text = markdown(summary, a.label or f"{a.campaign} (model: {summary['model']})")
    (a.out / "summary.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
