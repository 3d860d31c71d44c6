"""``mmphase learned train`` for the velocity network: runs, training, the model and its card.

:func:`train_velnet_campaign` finds the runs of a campaign (:func:`find_cube_runs`), holds
whole runs out for validation (:func:`~mmphase.learned.data.split_runs`), loads their cubes
(cached in ``VelSetup.cache_dir``, never in the campaign, :mod:`mmphase.learned.samples`), trains
(:func:`~mmphase.learned.velnet_train.train_velnet`, resumable from ``MODEL.ckpt``) and
writes the model, its card (JSON and Markdown) and its loss figure, all or none.
"""

from __future__ import annotations

import contextlib
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mmphase.files import atomic_path
from mmphase.files.text import code_span
from mmphase.files.text import markdown_text as md
from mmphase.learned.card import checkpoint_path, draw_loss_figure, model_outputs, train_words
from mmphase.learned.options import VelTrainOptions

__all__ = ["VelSetup", "train_velnet_campaign", "velnet_card_markdown"]

DESCRIPTION = (
    "mmphase learned velocity network: a CNN over the range-band x radial-velocity x "
    "azimuth power cube of one frame (Doppler kept), soft-argmax forward speed plus a dense "
    "head; outputs v_x, v_y and their standard deviations (Gaussian beta-NLL), m/s."
)


@dataclass(frozen=True)
class VelSetup:
    """What a velocity-network training is asked to do."""

    campaign: Path
    out: Path
    init: Path | None = None
    options: VelTrainOptions = field(default_factory=VelTrainOptions)
    val_fraction: float = 0.1
    resume: bool = False
    time_limit_min: float | None = None
    cache_dir: Path | None = None
    """Where the runs' cubes are cached (None: not cached; a campaign's own in-run caches are
    read either way)."""


def _command(s: VelSetup) -> str:
    o = s.options
    flags = (
        ("--epochs", o.epochs, 8),
        ("--steps-per-epoch", o.steps_per_epoch, None),
        ("--batch", o.batch, 64),
        ("--lr", o.learning_rate, 2e-3),
        ("--val-fraction", s.val_fraction, 0.1),
        ("--seed", o.seed, 0),
    )
    return " ".join(train_words(s.campaign, s.out, s.init, flags))


def _cube_run(setup: VelSetup, run_dir: Path, grid):
    from mmphase.learned.samples import load_cube_run

    cache = setup.cache_dir
    return load_cube_run(run_dir, grid, cache_dir=cache, write_cache=cache is not None)


def _load(setup: VelSetup, grid, progress: bool):
    from mmphase.learned.data import split_runs
    from mmphase.learned.samples import find_cube_runs

    dirs = find_cube_runs(setup.campaign, grid, setup.cache_dir)
    tr, va = split_runs([d.name for d in dirs], setup.val_fraction, setup.options.seed)
    it: Any = dirs
    if progress:
        from tqdm import tqdm

        it = tqdm(dirs, desc="load runs", unit="run", file=sys.stderr, disable=None)
    runs = [_cube_run(setup, d, grid) for d in it]
    return runs, [runs[i] for i in tr], [runs[i] for i in va]


def _data_section(setup: VelSetup, runs, train, val) -> dict[str, Any]:
    vx = np.concatenate([r.vx for r in runs])
    fams: dict[str, int] = {}
    waves: dict[str, int] = {}
    for r in runs:
        fams[r.info["family"]] = fams.get(r.info["family"], 0) + r.n_frames
        i = r.info
        w = f"{i['n_tx']} TX, {i['num_samples']} samples, {i['loops_per_frame']} loops"
        w += f", {i['board']}"
        waves[w] = waves.get(w, 0) + r.n_frames
    return {
        "campaign": str(setup.campaign),
        "n_train_runs": len(train),
        "n_val_runs": len(val),
        "train_frames": int(sum(r.n_frames for r in train)),
        "val_frames": int(sum(r.n_frames for r in val)),
        "val_runs": [r.name for r in val],
        "families_frames": dict(sorted(fams.items())),
        "waveforms_frames": dict(sorted(waves.items())),
        "speed_min_mps": float(np.nanmin(vx)),
        "speed_max_mps": float(np.nanmax(vx)),
        "has_vy": any(r.vy is not None for r in runs),
    }


def velnet_card_markdown(card: dict) -> str:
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
        "- scene families (frames): "
        + md(", ".join(f"{k} {v}" for k, v in d["families_frames"].items())),
        "- waveforms (frames): "
        + md("; ".join(f"{k}: {v}" for k, v in d["waveforms_frames"].items())),
        f"- truth forward speed: {d['speed_min_mps']:.3f} .. {d['speed_max_mps']:.3f} m/s; "
        f"lateral truth: {'yes' if d['has_vy'] else 'no'}",
        "",
        "## Training",
        "",
        f"- command: {code_span(card['command'])}",
        f"- {t['epochs']} epochs x {t['steps_per_epoch']} steps of {t['batch']} frames, AdamW "
        f"lr {t['learning_rate']:g} (warm-up, cosine), beta-NLL beta {t['beta']:g}, "
        f"seed {t['seed']}",
        f"- initial weights: {md(t['init'] or 'random')}",
        f"- time: {r['train_seconds']:.0f} s on {card['environment']['device']}",
        "",
        "## Result (validation runs, held out)",
        "",
        f"- kept epoch {r['best_epoch']}; parameters {card['model']['parameters']}",
        f"- MAE v_x {_num(r.get('val_mae_mps'))} m/s, v_y {_num(r.get('val_vy_mae_mps'))} m/s",
        f"- share within 1 / 2 sigma: v_x {_num(r.get('val_within_1sigma'))} / "
        f"{_num(r.get('val_within_2sigma'))}, v_y {_num(r.get('val_vy_within_1sigma'))} / "
        f"{_num(r.get('val_vy_within_2sigma'))} (a Gaussian: 0.683 / 0.954), before the "
        "sigma calibration",
        *_calibration_lines(r.get("sigma_calibration")),
        "",
        "| epoch | train loss | val MAE v_x | val MAE v_y | v_x within 1 / 2 sigma |",
        "| ---: | ---: | ---: | ---: | ---: |",
    ]
    for h in card["history"]:
        lines.append(
            f"| {h['epoch']} | {h['train_loss']:.4f} | {_num(h.get('val_mae_mps'))} | "
            f"{_num(h.get('val_vy_mae_mps'))} | {_num(h.get('val_within_1sigma'))} / "
            f"{_num(h.get('val_within_2sigma'))} |"
        )
    return "\n".join(lines) + "\n"


def _calibration_lines(c: dict | None) -> list[str]:
    if not c:
        return []
    scale = np.atleast_1d(np.asarray(c["sigma_scale"], dtype=float))
    factor = (
        f"{scale[0]:.3f}" if scale.size == 1 else f"{scale[0]:.3f} (v_x) and {scale[1]:.3f} (v_y)"
    )
    return [
        f"- sigmas scaled by {factor} after training (68.3 % of the validation "
        f"frames within one sigma on each axis); then within 1 / 2 sigma: v_x "
        f"{_num(c.get('val_within_1sigma'))} / {_num(c.get('val_within_2sigma'))}, v_y "
        f"{_num(c.get('val_vy_within_1sigma'))} / {_num(c.get('val_vy_within_2sigma'))}"
    ]


def _num(x) -> str:
    return "n/a" if x is None or not math.isfinite(float(x)) else f"{float(x):.4f}"


def _loss_figure(history: list[dict], path: Path, best_epoch: int) -> None:
    series = [
        ("val_mae_mps", "s-", "validation MAE v_x"),
        ("val_vy_mae_mps", "s-", "validation MAE v_y"),
    ]
    draw_loss_figure(history, path, best_epoch, series, "beta-NLL")


def _write(outputs: dict[str, Path], model, card: dict) -> None:
    from mmphase.learned.velnet import save_velnet

    text = json.dumps(card, indent=2, default=float).replace("NaN", "null")
    with contextlib.ExitStack() as stack:
        temps = {
            k: stack.enter_context(
                atomic_path(p, ".part.npz" if k == "model" else ".part" + p.suffix)
            )
            for k, p in outputs.items()
        }
        save_velnet(temps["model"], model, json.loads(text))
        temps["card_json"].write_text(text + "\n", encoding="utf-8")
        temps["card_md"].write_text(velnet_card_markdown(card), encoding="utf-8")
        _loss_figure(card["history"], temps["loss_png"], card["result"]["best_epoch"])


def calibrate(model, val_runs) -> tuple[Any, dict]:
    """Scale the model's sigmas so that 68.3 % of the validation frames fall within one on
    each axis (:func:`~mmphase.learned.velnet_train.sigma_scale`); the model and what was
    done."""
    from mmphase.learned.velnet import with_sigma_scale
    from mmphase.learned.velnet_train import score_runs, sigma_scale

    base = with_sigma_scale(model, 1.0)
    scale = sigma_scale(base, val_runs)
    calibrated = with_sigma_scale(base, scale)
    return calibrated, {"sigma_scale": scale, **score_runs(calibrated, val_runs)}


def train_velnet_campaign(
    setup: VelSetup, *, progress: bool = True
) -> tuple[dict, dict[str, Path]]:
    """Train on ``setup.campaign`` and write the model, its card and figure: ``(card, files)``."""
    import jax

    from mmphase import __version__
    from mmphase.learned.velnet import VelNetSpec, load_velnet, n_parameters
    from mmphase.learned.velnet_train import Stream, train_velnet

    outputs = model_outputs(Path(setup.out))
    init = None
    spec = VelNetSpec.default()
    if setup.init is not None:
        init, _ = load_velnet(setup.init)
        spec = init.spec
    runs, train, val = _load(setup, spec.cube_grid(), progress)
    ckpt = checkpoint_path(setup.out)
    if not setup.resume:
        for p in (ckpt, ckpt.with_suffix(".json")):
            p.unlink(missing_ok=True)
    o = setup.options
    known = {r.name for r in runs}

    def refresh():  # runs written into the campaign since: training runs from now on
        from mmphase.errors import MmphaseError
        from mmphase.learned.samples import find_cube_runs

        found = find_cube_runs(setup.campaign, spec.cube_grid(), setup.cache_dir)
        loaded = []
        for d in (d for d in found if d.name not in known):
            try:  # a run its writer is still finishing (its ADC just deleted): the next time
                loaded.append(_cube_run(setup, d, spec.cube_grid()))
            except MmphaseError:
                continue
            known.add(d.name)
        return loaded

    limit = None if setup.time_limit_min is None else 60.0 * setup.time_limit_min
    result = train_velnet(
        train,
        val,
        spec,
        o,
        init=init,
        checkpoint=ckpt,
        progress=progress,
        stream=Stream(refresh=refresh, time_limit_s=limit),
    )
    train = result.train_runs
    runs = [*train, *val]
    result.model, calibration = calibrate(result.model, val)
    steps = o.steps_per_epoch or max(1, sum(r.n_frames for r in train) // o.batch)
    card = {
        "name": setup.out.stem,
        "description": DESCRIPTION,
        "command": _command(setup),
        "mmphase_version": __version__,
        "environment": {"device": jax.devices()[0].platform, "jax": jax.__version__},
        "data": _data_section(setup, runs, train, val),
        "training": {
            "epochs": o.epochs,
            "steps_per_epoch": steps,
            "batch": o.batch,
            "learning_rate": o.learning_rate,
            "weight_decay": o.weight_decay,
            "beta": o.beta,
            "mirror": o.mirror,
            "seed": o.seed,
            "val_fraction": setup.val_fraction,
            "init": None if setup.init is None else str(setup.init),
        },
        "model": {"spec": spec.to_dict(), "parameters": n_parameters(result.model)},
        "result": {
            "best_epoch": result.best_epoch,
            **result.best,
            "train_seconds": result.seconds,
            "sigma_calibration": calibration,
        },
        "history": result.history,
    }
    _write(outputs, result.model, card)
    for p in (ckpt, ckpt.with_suffix(".json")):
        p.unlink(missing_ok=True)
    return card, outputs
