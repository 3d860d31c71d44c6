"""``mmphase learned``: train (or fine-tune) the milliEgo-style learned baseline."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from mmphase.cli.common import (
    check_outputs,
    finite_float,
    input_path,
    int_range,
    output_path,
    positive_int,
    seed_int,
)
from mmphase.errors import ConfigError, MmphaseError

DESCRIPTION = """\
The learned baseline (a milliEgo-style radar + IMU network; needs pip install
'mmphase[learned]').

train: fit the network on a campaign (a directory of run directories as `mmphase simulate
DIR` writes: adc_data.bin, radar.cfg, groundtruth.csv, imu.csv), holding out whole runs
for validation. Writes MODEL (.npz), MODEL's stem + .card.json and .card.md (the model
card: data, waveforms, scenes, epochs, validation error) and .loss.png (the loss curve).
With --init MODEL it fine-tunes an existing model (e.g. the shipped one) instead."""

EPILOG = """\
examples:
  mmphase learned train campaign/ --out model.npz
  mmphase learned train site/ --init model.npz --epochs 10 --out tuned.npz
  mmphase estimate rec/ --method learned --model tuned.npz --out est.csv
"""


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "learned",
        help="train or fine-tune the learned (milliEgo-style) baseline",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="learned_command", metavar="SUBCOMMAND", required=True)
    t = sub.add_parser(
        "train",
        help="train on a campaign of recordings with truth",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    t.add_argument(
        "campaign", type=input_path, metavar="CAMPAIGN", help="directory of run directories"
    )
    t.add_argument(
        "--out",
        "-o",
        type=output_path,
        required=True,
        metavar="MODEL",
        help="model file to write (.npz)",
    )
    t.add_argument(
        "--init",
        type=input_path,
        default=None,
        metavar="MODEL",
        help="start from this model (fine-tuning)",
    )
    t.add_argument("--epochs", type=positive_int, default=30, help="epochs (default: 30)")
    t.add_argument(
        "--steps-per-epoch",
        type=positive_int,
        default=None,
        metavar="N",
        help="batches per epoch (default: training frames / (seq-len x batch))",
    )
    t.add_argument(
        "--seq-len",
        type=int_range(2),
        default=16,
        metavar="L",
        help="frames per training window (default: 16)",
    )
    t.add_argument("--batch", type=positive_int, default=8, help="windows per batch (default: 8)")
    t.add_argument(
        "--lr",
        type=finite_float(0, 1, min_exclusive=True),
        default=1e-3,
        help="learning rate (default: 1e-3)",
    )
    t.add_argument(
        "--val-fraction",
        type=finite_float(0, 1, max_exclusive=True),
        default=0.2,
        metavar="F",
        help="fraction of runs held out for validation (default: 0.2)",
    )
    t.add_argument("--seed", type=seed_int, default=0, help="random seed (default: 0)")
    t.add_argument("--no-imu", action="store_true", help="ignore the runs' imu.csv (radar only)")
    t.add_argument("--quiet", "-q", action="store_true", help="no progress bars or summary")
    t.set_defaults(run=run)


def _outputs(out: Path) -> dict[str, Path]:
    stem = out.with_suffix("")
    return {
        "model": out,
        "card_json": stem.with_name(stem.name + ".card.json"),
        "card_md": stem.with_name(stem.name + ".card.md"),
        "loss_png": stem.with_name(stem.name + ".loss.png"),
    }


def _check(args: argparse.Namespace) -> dict[str, Path]:
    out = args.out
    if out.suffix.lower() != ".npz":
        raise ConfigError(f"{out}: the model file must end in .npz")
    if not args.campaign.is_dir():
        raise MmphaseError(f"{args.campaign}: not a directory (a campaign of run directories)")
    if args.init is not None and not args.init.is_file():
        raise MmphaseError(f"--init {args.init}: not found (a model file of mmphase learned train)")
    outputs = _outputs(out)
    check_outputs(
        args,
        [
            ("--out", out),
            ("--out's model card", outputs["card_json"]),
            ("--out's model card", outputs["card_md"]),
            ("--out's loss figure", outputs["loss_png"]),
        ],
        [("CAMPAIGN", args.campaign), ("--init", args.init)],
    )
    return outputs


def loss_figure(history: list[dict], path: Path, best_epoch: int) -> None:
    """Draw the loss curve of a training history (the model card's ``history``) into ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [h["epoch"] for h in history]
    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    ax.plot(ep, [h["train_mae_mps"] for h in history], "o-", ms=3, label="train MAE (a batch)")
    val = [h["val_mae_mps"] for h in history]
    if any(math.isfinite(v) for v in val):
        ax.plot(ep, val, "s-", ms=3, label="validation MAE v_x (whole runs)")
        val_vy = [h.get("val_vy_mae_mps", math.nan) for h in history]
        if any(v is not None and math.isfinite(v) for v in val_vy):
            ax.plot(ep, val_vy, "^-", ms=3, label="validation MAE v_y (whole runs)")
        ax.axvline(best_epoch, color="0.6", ls="--", lw=1, label=f"kept: epoch {best_epoch}")
    ax2 = ax.twinx()
    ax2.plot(ep, [h["train_loss"] for h in history], color="0.5", lw=1, label="train loss")
    ax2.set_ylabel("Huber loss")
    ax.set_xlabel("epoch")
    ax.set_ylabel("MAE, m/s")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], fontsize=8)
    fig.tight_layout()
    tmp = path.with_name(path.name + ".tmp.png")
    try:
        fig.savefig(tmp, dpi=100)
        tmp.replace(path)
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)


def card_markdown(card: dict) -> str:
    """The model card as Markdown."""
    d, t, r = card["data"], card["training"], card["result"]
    lines = [
        f"# Model card: {card['name']}",
        "",
        card["description"],
        "",
        "## Data",
        "",
        f"- campaign: `{d['campaign']}`",
        f"- runs: {d['n_train_runs']} training ({d['train_frames']} frames), "
        f"{d['n_val_runs']} validation ({d['val_frames']} frames), held out by run",
        f"- scenes: {_names_text(d['scenarios'])}",
        f"- waveforms: {len(d['waveforms'])} distinct "
        f"({'; '.join(_wf_text(w) for w in d['waveforms'])})",
        f"- truth speed: {d['speed_min_mps']:.3f} .. {d['speed_max_mps']:.3f} m/s; "
        f"lateral truth (v_y): {'yes' if d['has_vy'] else 'no'}; IMU: {d['imu']}",
        f"- validation runs: {', '.join(d['val_runs']) or 'none'}",
        "",
        "## Training",
        "",
        f"- command: `{card['command']}`",
        f"- epochs: {t['epochs']} x {t['steps_per_epoch']} steps, batch {t['batch']} windows "
        f"of {t['seq_len']} frames, AdamW lr {t['learning_rate']:g}, seed {t['seed']}",
        f"- initial weights: {t['init'] or 'random'}",
        f"- time: {r['train_seconds']:.0f} s on {card['environment']['device']}",
        "",
        "## Result",
        "",
        f"- kept epoch {r['best_epoch']} (lowest validation MAE of v_x + v_y)",
        f"- validation MAE (whole runs from their first frame): v_x {_num(r['val_mae_mps'])} "
        f"m/s, v_y {_num(r.get('val_vy_mae_mps', math.nan))} m/s",
        f"- parameters: {card['model']['parameters']}",
        "",
        "| epoch | train loss | train MAE (v_x), m/s | validation MAE v_x, m/s | "
        "validation MAE v_y, m/s |",
        "| ---: | ---: | ---: | ---: | ---: |",
    ]
    for h in card["history"]:
        lines.append(
            f"| {h['epoch']} | {h['train_loss']:.5f} | {h['train_mae_mps']:.4f} | "
            f"{_num(h['val_mae_mps'])} | {_num(h.get('val_vy_mae_mps', math.nan))} |"
        )
    return "\n".join(lines) + "\n"


def _names_text(names: list[str], limit: int = 8) -> str:
    if len(names) <= limit:
        return ", ".join(names)
    return f"{len(names)} ({', '.join(names[:3])}, ..., {names[-1]})"


def _num(x: float) -> str:
    return f"{x:.4f}" if isinstance(x, float) and math.isfinite(x) else "n/a"


def _wf_text(w: dict) -> str:
    return (
        f"{w['n_tx']} TX, {w['num_samples']} samples, {w['loops_per_frame']} loops, "
        f"{1 / w['frame_period_s']:g} FPS"
    )


def _command_line(args: argparse.Namespace, quote) -> str:
    """The ``mmphase learned train`` command that reproduces this run (paths as given)."""
    parts = [
        "mmphase",
        "learned",
        "train",
        quote(str(args.campaign)),
        "--out",
        quote(str(args.out)),
    ]
    if args.init is not None:
        parts += ["--init", quote(str(args.init))]
    for opt, value, default in (
        ("--epochs", args.epochs, 30),
        ("--steps-per-epoch", args.steps_per_epoch, None),
        ("--seq-len", args.seq_len, 16),
        ("--batch", args.batch, 8),
        ("--lr", args.lr, 1e-3),
        ("--val-fraction", args.val_fraction, 0.2),
        ("--seed", args.seed, 0),
    ):
        if value != default:
            parts += [opt, str(value)]
    if args.no_imu:
        parts.append("--no-imu")
    return " ".join(parts)


def run(args: argparse.Namespace) -> int:
    outputs = _check(args)
    from mmphase.learned import require_extra

    require_extra()
    import json
    import os
    import shlex

    import numpy as np

    from mmphase import __version__
    from mmphase.learned.data import find_runs, load_run, split_runs

    runs_dirs = find_runs(args.campaign)
    names = [d.name for d in runs_dirs]
    train_idx, val_idx = split_runs(names, args.val_fraction, args.seed)

    import jax

    from mmphase.learned.model import ModelSpec, load_model, n_parameters, save_model
    from mmphase.learned.train import TrainOptions, train_model

    init, init_card = None, None
    if args.init is not None:
        init, init_card = load_model(args.init)
        spec = init.spec
    else:
        spec = ModelSpec()
    it = runs_dirs
    if not args.quiet:
        from tqdm import tqdm

        it = tqdm(runs_dirs, desc="load runs", unit="run", file=sys.stderr, disable=None)
    runs = [load_run(d, spec, use_imu=not args.no_imu) for d in it]
    train_runs = [runs[i] for i in train_idx]
    val_runs = [runs[i] for i in val_idx]
    opts = TrainOptions(
        epochs=args.epochs,
        seq_len=args.seq_len,
        batch=args.batch,
        learning_rate=args.lr,
        seed=args.seed,
        steps_per_epoch=args.steps_per_epoch,
    )
    if not any(r.n_frames >= opts.seq_len for r in train_runs):
        raise MmphaseError(f"{args.campaign}: no training run has --seq-len {opts.seq_len} frames")
    result = train_model(train_runs, val_runs, spec, opts, init=init, progress=not args.quiet)

    vx = np.concatenate([r.vx for r in runs])
    waveforms = []
    for r in runs:
        if r.waveform not in waveforms:
            waveforms.append(r.waveform)
    steps = opts.steps_per_epoch or max(
        1,
        sum(r.n_frames for r in train_runs if r.n_frames >= opts.seq_len)
        // (opts.seq_len * opts.batch),
    )
    card = {
        "name": outputs["model"].stem,
        "description": "milliEgo-style radar + IMU ego-velocity network (mmphase learned "
        "baseline): conv encoder over two consecutive range-azimuth heatmaps, IMU encoder, "
        "attention-weighted fusion, GRU over frames; outputs v_x (and v_y), m/s.",
        "command": _command_line(args, shlex.quote),
        "mmphase_version": __version__,
        "environment": {
            "device": jax.devices()[0].platform,
            "jax": jax.__version__,
        },
        "data": {
            "campaign": str(args.campaign),
            "n_train_runs": len(train_runs),
            "n_val_runs": len(val_runs),
            "train_frames": int(sum(r.n_frames for r in train_runs)),
            "val_frames": int(sum(r.n_frames for r in val_runs)),
            "train_runs": [r.name for r in train_runs],
            "val_runs": [r.name for r in val_runs],
            "scenarios": sorted({r.scenario for r in runs}),
            "waveforms": waveforms,
            "speed_min_mps": float(np.nanmin(vx)),
            "speed_max_mps": float(np.nanmax(vx)),
            "has_vy": any(r.vy is not None for r in runs),
            "imu": "ignored (--no-imu)"
            if args.no_imu
            else f"{sum(r.has_imu for r in runs)} of {len(runs)} runs",
        },
        "training": {
            "epochs": opts.epochs,
            "steps_per_epoch": steps,
            "seq_len": opts.seq_len,
            "batch": opts.batch,
            "learning_rate": opts.learning_rate,
            "weight_decay": opts.weight_decay,
            "huber_delta_mps": opts.huber_delta_mps,
            "imu_dropout": opts.imu_dropout,
            "mirror": opts.mirror,
            "seed": opts.seed,
            "val_fraction": args.val_fraction,
            "init": None if args.init is None else str(args.init),
            "init_card_name": None if init_card is None else init_card.get("name"),
        },
        "model": {"spec": spec.to_dict(), "parameters": n_parameters(result.model)},
        "result": {
            "best_epoch": result.best_epoch,
            "val_mae_mps": result.best_val_mae_mps,
            "val_vy_mae_mps": result.best_val_vy_mae_mps,
            "train_seconds": result.seconds,
        },
        "history": result.history,
    }
    # NaN is not JSON: null
    card_json = json.dumps(card, indent=2, default=float).replace("NaN", "null")
    # all four outputs are written to temporary names first and renamed at the end: a
    # failure leaves any earlier model and card as they were, and no temporary file
    from mmphase.files import temp_path

    temps = {
        k: temp_path(p, ".part.npz" if k == "model" else ".part" + p.suffix)
        for k, p in outputs.items()
    }
    try:
        save_model(temps["model"], result.model, json.loads(card_json))
        temps["card_json"].write_text(card_json + "\n", encoding="utf-8")
        temps["card_md"].write_text(card_markdown(card), encoding="utf-8")
        loss_figure(result.history, temps["loss_png"], result.best_epoch)
        for k, p in outputs.items():
            os.replace(temps[k], p)
    finally:
        for t in temps.values():
            t.unlink(missing_ok=True)
    if not args.quiet:
        print(
            f"learned train: {len(train_runs)} training / {len(val_runs)} validation runs, "
            f"{opts.epochs} epochs in {result.seconds:.0f} s; kept epoch {result.best_epoch}, "
            f"validation MAE v_x {_num(result.best_val_mae_mps)}, "
            f"v_y {_num(result.best_val_vy_mae_mps)} m/s; wrote {outputs['model']}, "
            f"{outputs['card_md'].name}, {outputs['loss_png'].name}",
            file=sys.stderr,
        )
    return 0
