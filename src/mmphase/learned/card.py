"""The model card of a trained model: its record (JSON), its Markdown, its loss figure.

:func:`model_card` gathers what a training run used and gave (data, waveforms, scenes,
settings, epochs, validation error); :func:`write_model` writes the model and its card,
all four files or none (:func:`model_outputs` names them).
"""

from __future__ import annotations

import contextlib
import json
import math
import shlex
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mmphase.files import atomic_path
from mmphase.files.text import code_span
from mmphase.files.text import markdown_text as md
from mmphase.learned.options import TrainSetup

__all__ = [
    "card_markdown",
    "checkpoint_path",
    "draw_loss_figure",
    "loss_figure",
    "model_card",
    "model_outputs",
    "train_command",
    "train_words",
    "write_model",
]

DESCRIPTION = (
    "milliEgo reproduction (Lu et al., SenSys 2020), narrower and trained from scratch on "
    "simulated runs: TI-demo-like point clouds from the raw ADC, three frames overlaid into a "
    "64 x 256 depth image, pairs 5 frames apart; FlowNet-style encoder, IMU LSTM, two-way "
    "sigmoid gating, two LSTMs; 6-DoF relative pose out (MSE, rotation weight 0.001), "
    "velocity derived from it, m/s."
)


def model_outputs(out: Path) -> dict[str, Path]:
    """The four files of a model ``out`` (``model``, ``card_json``, ``card_md``, ``loss_png``)."""
    stem = out.with_suffix("")
    return {
        "model": out,
        "card_json": stem.with_name(stem.name + ".card.json"),
        "card_md": stem.with_name(stem.name + ".card.md"),
        "loss_png": stem.with_name(stem.name + ".loss.png"),
    }


def checkpoint_path(out: Path) -> Path:
    """The checkpoint beside a model file (``MODEL.ckpt``; its state in ``MODEL.json``)."""
    return Path(out).with_suffix(".ckpt")


def train_command(setup: TrainSetup, quote: Callable[[str], str] = shlex.quote) -> str:
    """The ``mmphase learned train`` command that reproduces ``setup`` (paths as given)."""
    o = setup.options
    flags = (
        ("--epochs", o.epochs, 30),
        ("--steps-per-epoch", o.steps_per_epoch, None),
        ("--seq-len", o.seq_len, 4),
        ("--batch", o.batch, 16),
        ("--lr", o.learning_rate, 1e-3),
        ("--val-fraction", setup.val_fraction, 0.2),
        ("--seed", o.seed, 0),
    )
    parts = train_words(setup.campaign, setup.out, setup.init, flags, quote)
    parts[6:6] = ["--arch", "milliego"]  # after CAMPAIGN --out OUT
    if setup.time_limit_min is not None:
        parts += ["--time-limit", f"{setup.time_limit_min:g}"]
    if not setup.use_imu:
        parts.append("--no-imu")
    if setup.depth_range_m is not None:
        parts += ["--depth-range", f"{setup.depth_range_m:g}"]
    return " ".join(parts)


def train_words(
    campaign: Any,
    out: Any,
    init: Any,
    flags: Iterable[tuple[str, Any, Any]],
    quote: Callable[[str], str] = shlex.quote,
) -> list[str]:
    """``mmphase learned train CAMPAIGN --out OUT [--init INIT]`` as words, then each
    ``(option, value, default)`` of ``flags`` whose value is not its default."""
    parts = ["mmphase", "learned", "train", quote(str(campaign)), "--out", quote(str(out))]
    if init is not None:
        parts += ["--init", quote(str(init))]
    for opt, value, default in flags:
        if value != default:
            parts += [opt, str(value)]
    return parts


def loss_figure(history: list[dict], path: Path, best_epoch: int) -> None:
    """Draw the loss curve of a training history (the model card's ``history``) into ``path``."""
    val = [h["val_mae_mps"] for h in history]
    validated = any(math.isfinite(v) for v in val)
    series: list[tuple[str, str, str]] = []
    if validated:
        series += [
            ("val_mae_mps", "s-", "validation MAE v_x (whole runs)"),
            ("val_vy_mae_mps", "^-", "validation MAE v_y (whole runs)"),
        ]
    draw_loss_figure(
        history,
        path,
        best_epoch,
        series,
        "pose MSE (translation + 0.001 rotation)",
        mark_best=validated,
    )


def draw_loss_figure(
    history: list[dict],
    path: Path,
    best_epoch: int,
    series: list[tuple[str, str, str]],
    loss_label: str,
    mark_best: bool = True,
) -> None:
    """A training history's MAE curves (log scale) and its training loss (second axis).

    Parameters
    ----------
    history : list of dict
        Per epoch: ``epoch``, ``train_loss`` and the keys of ``series`` (m/s; None or NaN
        where not measured).
    path : Path
        The PNG, written atomically.
    best_epoch : int
        Marked with a dashed line when ``mark_best``.
    series : list of (key, matplotlib format, label)
        The MAE curves; one with no finite value is left out.
    loss_label : str
        The second axis' label.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [h["epoch"] for h in history]
    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    for key, fmt, label in series:
        vals = [math.nan if h.get(key) is None else float(h[key]) for h in history]
        if any(math.isfinite(v) for v in vals):
            ax.plot(ep, vals, fmt, ms=3, label=label)
    if mark_best:
        ax.axvline(best_epoch, color="0.6", ls="--", lw=1, label=f"kept: epoch {best_epoch}")
    ax2 = ax.twinx()
    ax2.plot(ep, [h["train_loss"] for h in history], color="0.5", lw=1, label="train loss")
    ax2.set_ylabel(loss_label)
    ax.set_xlabel("epoch")
    ax.set_ylabel("MAE, m/s")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], fontsize=8)
    fig.tight_layout()
    try:
        with atomic_path(path, ".tmp.png") as tmp:
            fig.savefig(tmp, dpi=100)
    finally:
        plt.close(fig)


def card_markdown(card: dict) -> str:
    """The model card as Markdown."""
    d, t, r = card["data"], card["training"], card["result"]
    lines = [
        f"# Model card: {md(card['name'])}",
        "",
        md(card["description"]),
        "",
        "## Data",
        "",
        f"- campaign: {code_span(d['campaign'])}",
        f"- runs: {d['n_train_runs']} training ({d['train_frames']} frames), "
        f"{d['n_val_runs']} validation ({d['val_frames']} frames), held out by run",
        f"- scenes: {md(names_text(d['scenarios']))}",
        *(
            [
                "- scene families: "
                + md(", ".join(f"{k} {v}" for k, v in sorted(d["families"].items())))
                + f"; boards: {md(', '.join(d.get('boards', [])))}"
            ]
            if d.get("families")
            else []
        ),
        f"- waveforms: {len(d['waveforms'])} distinct "
        f"({'; '.join(waveform_text(w) for w in d['waveforms'])})",
        f"- truth speed: {d['speed_min_mps']:.3f} .. {d['speed_max_mps']:.3f} m/s; "
        f"lateral truth (v_y): {'yes' if d['has_vy'] else 'no'}; IMU: {d['imu']}",
        f"- validation runs: {md(', '.join(d['val_runs'])) or 'none'}",
        "",
        "## Training",
        "",
        f"- command: {code_span(card['command'])}",
        f"- epochs: {t['epochs']} x {t['steps_per_epoch']} steps, batch {t['batch']} windows "
        f"of {t['seq_len']} pairs, AdamW lr {t['learning_rate']:g}, seed {t['seed']}",
        f"- initial weights: {md(t['init'] or 'random')}",
        f"- time: {r['train_seconds']:.0f} s on {card['environment']['device']}",
        "",
        "## Result",
        "",
        f"- kept epoch {r['best_epoch']} (lowest validation MAE of v_x + v_y)",
        "- validation MAE (whole runs from their first frame): "
        f"v_x {number_text(r['val_mae_mps'])} m/s, "
        f"v_y {number_text(r.get('val_vy_mae_mps', math.nan))} m/s",
        f"- parameters: {card['model']['parameters']}",
        "",
        "| epoch | train loss | validation MAE v_x, m/s | validation MAE v_y, m/s |",
        "| ---: | ---: | ---: | ---: |",
    ]
    for h in card["history"]:
        lines.append(
            f"| {h['epoch']} | {h['train_loss']:.5f} | "
            f"{number_text(h['val_mae_mps'])} | {number_text(h.get('val_vy_mae_mps', math.nan))} |"
        )
    return "\n".join(lines) + "\n"


def names_text(names: list[str], limit: int = 8) -> str:
    if len(names) <= limit:
        return ", ".join(names)
    return f"{len(names)} ({', '.join(names[:3])}, ..., {names[-1]})"


def number_text(x: float) -> str:
    return f"{x:.4f}" if isinstance(x, float) and math.isfinite(x) else "n/a"


def waveform_text(w: dict) -> str:
    return (
        f"{w['n_tx']} TX, {w['num_samples']} samples, {w['loops_per_frame']} loops, "
        f"{1 / w['frame_period_s']:g} FPS"
    )


@dataclass(frozen=True)
class TrainingRecord:
    """What a training run used and gave (for :func:`model_card`).

    ``runs`` are every run of the campaign (``EgoRun``), ``train_runs`` and ``val_runs``
    its split; ``result`` the ``TrainResult``; ``spec`` the ``ModelSpec``; ``init_card``
    the card of the initial model (None: random weights); ``steps_per_epoch`` the batches
    per epoch; ``environment`` the device and JAX version.
    """

    runs: list[Any]
    train_runs: list[Any]
    val_runs: list[Any]
    result: Any
    spec: Any
    init_card: dict | None
    steps_per_epoch: int
    environment: dict[str, str]


def _data_section(setup: TrainSetup, rec: TrainingRecord) -> dict[str, Any]:
    import numpy as np

    runs = rec.runs
    vx = np.concatenate([r.vx for r in runs])
    waveforms: list[dict] = []
    keys = ("n_tx", "num_samples", "loops_per_frame", "frame_period_s")
    for r in runs:
        w = {k: r.info[k] for k in keys}
        if w not in waveforms:
            waveforms.append(w)
    families: dict[str, int] = {}
    for r in runs:
        families[r.info["family"]] = families.get(r.info["family"], 0) + 1
    return {
        "campaign": str(setup.campaign),
        "n_train_runs": len(rec.train_runs),
        "n_val_runs": len(rec.val_runs),
        "train_frames": int(sum(r.n_frames for r in rec.train_runs)),
        "val_frames": int(sum(r.n_frames for r in rec.val_runs)),
        "train_runs": [r.name for r in rec.train_runs],
        "val_runs": [r.name for r in rec.val_runs],
        "scenarios": sorted({r.info["scenario"] for r in runs}),
        "families": families,
        "boards": sorted({r.info["board"] for r in runs}),
        "waveforms": waveforms,
        "speed_min_mps": float(np.nanmin(vx)),
        "speed_max_mps": float(np.nanmax(vx)),
        "has_vy": any(bool(np.isfinite(r.vy).any()) for r in runs),
        "imu": "ignored (--no-imu)"
        if not setup.use_imu
        else f"{sum(r.info['has_imu'] for r in runs)} of {len(runs)} runs",
    }


def model_card(setup: TrainSetup, rec: TrainingRecord, version: str) -> dict[str, Any]:
    """The model card (JSON-ready but for NaN) of a training run; ``version`` is mmphase's."""
    from mmphase.learned.model import n_parameters

    o, result = setup.options, rec.result
    return {
        "name": setup.out.stem,
        "description": DESCRIPTION,
        "command": train_command(setup),
        "mmphase_version": version,
        "environment": rec.environment,
        "data": _data_section(setup, rec),
        "training": {
            "epochs": o.epochs,
            "steps_per_epoch": rec.steps_per_epoch,
            "seq_len": o.seq_len,
            "batch": o.batch,
            "learning_rate": o.learning_rate,
            "weight_decay": o.weight_decay,
            "rot_weight": o.rot_weight,
            "imu_dropout": o.imu_dropout,
            "mirror": o.mirror,
            "seed": o.seed,
            "val_fraction": setup.val_fraction,
            "init": None if setup.init is None else str(setup.init),
            "init_card_name": None if rec.init_card is None else rec.init_card.get("name"),
        },
        "model": {"spec": rec.spec.to_dict(), "parameters": n_parameters(result.model)},
        "result": {
            "best_epoch": result.best_epoch,
            "val_mae_mps": result.best_val_mae_mps,
            "val_vy_mae_mps": result.best_val_vy_mae_mps,
            "train_seconds": result.seconds,
        },
        "history": result.history,
    }


def write_model(outputs: dict[str, Path], model, card: dict[str, Any]) -> None:
    """Write the model, its card (JSON, Markdown) and its loss figure: all or none.

    Every file goes to a temporary name first and is renamed once all four are written: a
    failure leaves any earlier model and card as they were, and no temporary file.
    """
    from mmphase.learned.model import save_model

    # NaN is not JSON: null
    card_json = json.dumps(card, indent=2, default=float).replace("NaN", "null")
    result = card["result"]
    with contextlib.ExitStack() as stack:
        temps = {
            k: stack.enter_context(
                atomic_path(p, ".part.npz" if k == "model" else ".part" + p.suffix)
            )
            for k, p in outputs.items()
        }
        save_model(temps["model"], model, json.loads(card_json))
        temps["card_json"].write_text(card_json + "\n", encoding="utf-8")
        temps["card_md"].write_text(card_markdown(card), encoding="utf-8")
        loss_figure(card["history"], temps["loss_png"], result["best_epoch"])
