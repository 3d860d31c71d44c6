"""Training of the ``learned`` velocity network (JAX + Equinox + Optax).

Frames are independent samples (the network sees one frame; the IMU fusion of
:mod:`mmphase.learned.fusion` adds the history). Each step draws ``batch`` frames at random
from the training runs (all cached cubes are held in memory as float16), with the azimuth
mirror (cube flipped left-right, ``v_y`` negated) on half of them; the loss is the beta-NLL
(:func:`~mmphase.learned.velnet.gaussian_nll` with each frame weighted by
``sigma ** (2 beta)``, not differentiated) of ``v_x`` and, where the truth has it, ``v_y``;
AdamW with a cosine-decayed learning rate and gradient clipping. After every epoch the
validation runs are scored (MAE of ``v_x`` and ``v_y``, and the share of frames within one
and two sigmas), the epoch with the lowest MAE sum is kept, and a **checkpoint** (model,
optimiser, random state, history) is written atomically, so an interrupted training resumes
where it stopped (:func:`train_velnet` with ``checkpoint``). Everything random comes from
the seed.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from mmphase.files import atomic_path
from mmphase.learned.options import VelTrainOptions
from mmphase.learned.samples import CubeRun
from mmphase.learned.velnet import VelNet, VelNetSpec, gaussian_nll

__all__ = [
    "Stream",
    "VelTrainResult",
    "predict_cubes",
    "score_runs",
    "sigma_scale",
    "train_velnet",
]


@dataclass
class VelTrainResult:
    """The kept model and the history."""

    model: VelNet
    history: list[dict] = field(default_factory=list)
    best_epoch: int = 0
    best: dict = field(default_factory=dict)
    seconds: float = 0.0
    train_runs: list = field(default_factory=list)


@eqx.filter_jit
def _forward(model: VelNet, x: jax.Array) -> jax.Array:
    return jax.vmap(model)(x)


def predict_cubes(
    model: VelNet, cubes: np.ndarray, chunk: int = 64, mirror_average: bool = True
) -> np.ndarray:
    """``(frame, 4)``: ``v_x, v_y, sigma_x, sigma_y`` (m/s) of cubes ``(frame, B, V, A)``.

    ``mirror_average``: the network is run on each cube and on its azimuth mirror (the
    world seen left-right mirrored: the same ``v_x``, ``v_y`` negated, as in the training's
    augmentation) and the two answers averaged, so the output is exactly mirror-symmetric
    (a network's constant lateral bias cancels); the sigma is the two answers' mixture
    (mean variance plus half their difference squared).
    """
    out = []
    for s in range(0, cubes.shape[0], chunk):
        x = np.asarray(cubes[s : s + chunk], np.float32)
        pad = min(chunk, -(-x.shape[0] // 16) * 16) - x.shape[0]
        if pad:  # a few compiled shapes: multiples of 16 frames up to ``chunk``
            x = np.concatenate([x, np.zeros((pad, *x.shape[1:]), np.float32)])
        y = np.asarray(_forward(model, jnp.asarray(x)))
        if mirror_average:
            y = _mirror_mean(y, np.asarray(_forward(model, jnp.asarray(x[..., ::-1]))))
        out.append(y[: y.shape[0] - pad])
    return np.concatenate(out) if out else np.zeros((0, 4), np.float32)


def _mirror_mean(y: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Average of the answers ``y`` to the cubes and ``m`` to their mirrors, ``(n, 4)``."""
    mean = np.stack([(y[:, 0] + m[:, 0]) / 2, (y[:, 1] - m[:, 1]) / 2], axis=1)
    half = np.stack([(y[:, 0] - m[:, 0]) / 2, (y[:, 1] + m[:, 1]) / 2], axis=1)
    sigma = np.sqrt((y[:, 2:] ** 2 + m[:, 2:] ** 2) / 2 + half**2)
    return np.concatenate([mean, sigma], axis=1).astype(y.dtype)


def score_runs(model: VelNet, runs: list[CubeRun]) -> dict:
    """MAE of ``v_x`` / ``v_y`` (m/s) and the share within 1 and 2 sigma, over ``runs``."""
    ex, ey, zx, zy = [], [], [], []
    for run in runs:
        p = predict_cubes(model, run.cubes)
        ok = np.isfinite(run.vx)
        ex.append(np.abs(p[ok, 0] - run.vx[ok]))
        zx.append(ex[-1] / p[ok, 2])
        if run.vy is not None:
            ok = np.isfinite(run.vy)
            ey.append(np.abs(p[ok, 1] - run.vy[ok]))
            zy.append(ey[-1] / p[ok, 3])

    def stat(parts, f):
        a = np.concatenate(parts) if parts else np.zeros(0)
        return float(f(a)) if a.size else math.nan

    return {
        "val_mae_mps": stat(ex, np.mean),
        "val_vy_mae_mps": stat(ey, np.mean),
        "val_within_1sigma": stat(zx, lambda z: np.mean(z <= 1)),
        "val_within_2sigma": stat(zx, lambda z: np.mean(z <= 2)),
        "val_vy_within_1sigma": stat(zy, lambda z: np.mean(z <= 1)),
        "val_vy_within_2sigma": stat(zy, lambda z: np.mean(z <= 2)),
    }


def sigma_scale(model: VelNet, runs: list[CubeRun]) -> tuple[float, float]:
    """The factors ``(v_x, v_y)`` on the model's sigmas that put 68.3 % of the frames of
    ``runs`` (the validation runs) within one sigma on each axis (1 without runs; the
    ``v_x`` factor for ``v_y`` without lateral truth)."""
    zx, zy = [], []
    for run in runs:
        p = predict_cubes(model, run.cubes)
        ok = np.isfinite(run.vx)
        zx.append(np.abs(p[ok, 0] - run.vx[ok]) / p[ok, 2])
        if run.vy is not None:
            ok = np.isfinite(run.vy)
            zy.append(np.abs(p[ok, 1] - run.vy[ok]) / p[ok, 3])

    def quantile(parts) -> float | None:
        a = np.concatenate(parts) if parts else np.zeros(0)
        q = float(np.quantile(a, 0.6827)) if a.size else math.nan
        return q if math.isfinite(q) and q > 0 else None  # no frames, or errors all zero

    sx = quantile(zx) or 1.0
    sy = quantile(zy)
    return sx, sx if sy is None else sy


def _stack(runs: list[CubeRun]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    cubes = np.concatenate([r.cubes for r in runs]).astype(np.float16)
    target = np.zeros((cubes.shape[0], 2), np.float32)
    mask = np.zeros_like(target)
    s = 0
    for r in runs:
        n = r.n_frames
        target[s : s + n, 0], mask[s : s + n, 0] = np.nan_to_num(r.vx), np.isfinite(r.vx)
        if r.vy is not None:
            target[s : s + n, 1], mask[s : s + n, 1] = np.nan_to_num(r.vy), np.isfinite(r.vy)
        s += n
    return cubes, target, mask


def _loss(model, x, target, mask, beta):
    out = jax.vmap(model)(x)
    w = jax.lax.stop_gradient(out[..., 2:] ** (2 * beta))
    return (
        gaussian_nll(out, target, mask * w) * jnp.sum(mask) / jnp.maximum(jnp.sum(mask * w), 1e-9)
    )


def _make_step(optimizer, beta):
    @eqx.filter_jit
    def step(model, opt_state, x, target, mask):
        loss, grads = eqx.filter_value_and_grad(_loss)(model, x, target, mask, beta)
        params = eqx.filter(model, eqx.is_array)
        updates, opt_state = optimizer.update(grads, opt_state, params)
        return eqx.apply_updates(model, updates), opt_state, loss

    return step


def _batch(data, opts: VelTrainOptions, rng: np.random.Generator):
    cubes, target, mask = data
    idx = rng.integers(0, cubes.shape[0], opts.batch)
    x = cubes[idx].astype(np.float32)
    t, m = target[idx].copy(), mask[idx]
    if opts.mirror:
        flip = rng.random(opts.batch) < 0.5
        x[flip] = x[flip][..., ::-1]
        t[flip, 1] *= -1
    return x, t, m


def _optimizer(opts: VelTrainOptions, total_steps: int):
    warmup = min(200, total_steps // 10 + 1)
    schedule = optax.warmup_cosine_decay_schedule(
        0.0,
        opts.learning_rate,
        warmup,
        max(total_steps, warmup + 1),  # optax needs a decay after the warm-up (1 step: none)
        opts.learning_rate * 0.05,
    )
    return optax.chain(
        optax.clip_by_global_norm(1.0), optax.adamw(schedule, weight_decay=opts.weight_decay)
    )


def _save_checkpoint(path: Path, model, opt_state, best_model, rng, state: dict) -> None:
    with atomic_path(path, ".tmp.eqx") as tmp:
        eqx.tree_serialise_leaves(tmp, (model, opt_state, best_model))
    meta = dict(state, rng=rng.bit_generator.state)
    with atomic_path(path.with_suffix(".json"), ".tmp") as tmp:
        tmp.write_text(json.dumps(meta), encoding="utf-8")


def _load_checkpoint(path: Path, like) -> tuple[Any, dict] | None:
    meta_path = path.with_suffix(".json")
    if not (path.is_file() and meta_path.is_file()):
        return None
    meta = json.loads(meta_path.read_text(encoding="utf-8"))
    return eqx.tree_deserialise_leaves(path, like), meta


@dataclass(frozen=True)
class Stream:
    """A training set that grows and a time budget (:func:`train_velnet`).

    ``refresh``: called before every epoch after the first, returns runs to add to the
    training set (a campaign still being written). ``time_limit_s``: no epoch starts after
    this many seconds (the schedule stays that of ``opts.epochs``).
    """

    refresh: Callable[[], list[CubeRun]] | None = None
    time_limit_s: float | None = None


def _bar(progress: bool, total: int, initial: int):
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(
        total=total, initial=initial, desc="train", unit="step", file=sys.stderr, disable=None
    )


def _score(scores: dict, loss: float) -> float:
    """The selection score: validation MAE of ``v_x`` + ``v_y`` (the loss without runs)."""
    if not scores:
        return loss
    vy = scores.get("val_vy_mae_mps", math.nan)
    return scores["val_mae_mps"] + (vy if math.isfinite(vy) else 0.0)


def _show(bar, entry: dict, opts: VelTrainOptions) -> None:
    if bar is None:
        return
    bar.set_postfix(
        loss=f"{entry['train_loss']:.3f}", val=f"{entry.get('val_mae_mps', math.nan):.4f}"
    )
    if bar.disable:
        print(
            f"epoch {entry['epoch']}/{opts.epochs}: {json.dumps(entry)}",
            file=sys.stderr,
            flush=True,
        )


def train_velnet(
    train_runs: list[CubeRun],
    val_runs: list[CubeRun],
    spec: VelNetSpec,
    opts: VelTrainOptions,
    *,
    init: VelNet | None = None,
    checkpoint: Path | None = None,
    progress: bool = True,
    stream: Stream | None = None,
) -> VelTrainResult:
    """Train (or fine-tune ``init``) on ``train_runs``, keep the best epoch on ``val_runs``.

    ``checkpoint``: a file written after every epoch (and its ``.json`` beside it); when it
    exists at the start, training resumes from it (same runs and options expected).
    ``history`` holds per epoch ``epoch``, ``train_loss``, ``train_frames`` and
    :func:`score_runs`' keys. ``stream``: see :class:`Stream`.
    """
    t0 = time.perf_counter()
    stream = Stream() if stream is None else stream
    data = _stack(train_runs)
    steps = opts.steps_per_epoch or max(1, data[0].shape[0] // opts.batch)
    optimizer = _optimizer(opts, opts.epochs * steps)
    model = init if init is not None else VelNet(spec, key=jax.random.PRNGKey(opts.seed))
    opt_state = optimizer.init(eqx.filter(model, eqx.is_array))
    rng = np.random.default_rng(opts.seed)
    result = VelTrainResult(model=model)
    start, best = 1, math.inf
    got = _load_checkpoint(checkpoint, (model, opt_state, model)) if checkpoint else None
    if got is not None:
        (model, opt_state, result.model), meta = got
        rng.bit_generator.state = meta["rng"]
        result.history, result.best_epoch = meta["history"], meta["best_epoch"]
        result.best, best, start = meta["best"], meta["best_score"], meta["epoch"] + 1
    step = _make_step(optimizer, opts.beta)
    bar = _bar(progress, opts.epochs * steps, (start - 1) * steps)
    try:
        for epoch in range(start, opts.epochs + 1):
            if stream.time_limit_s is not None and time.perf_counter() - t0 > stream.time_limit_s:
                break
            more = stream.refresh() if stream.refresh is not None and epoch > 1 else []
            if more:
                train_runs = [*train_runs, *more]
                data = _stack(train_runs)
            losses = []
            for _ in range(steps):
                x, t, m = _batch(data, opts, rng)
                model, opt_state, loss = step(model, opt_state, x, t, m)
                losses.append(float(loss))
                if bar is not None:
                    bar.update(1)
            scores = score_runs(model, val_runs) if val_runs else {}
            entry = {
                "epoch": epoch,
                "train_loss": float(np.mean(losses)),
                "train_frames": int(data[0].shape[0]),
                **scores,
            }
            result.history.append(entry)
            score = _score(scores, entry["train_loss"])
            if score < best:
                best, result.model, result.best_epoch, result.best = score, model, epoch, scores
            _show(bar, entry, opts)
            if checkpoint is not None:
                state = {
                    "epoch": epoch,
                    "history": result.history,
                    "best_epoch": result.best_epoch,
                    "best": result.best,
                    "best_score": best,
                }
                _save_checkpoint(checkpoint, model, opt_state, result.model, rng, state)
    finally:
        if bar is not None:
            bar.close()
    result.seconds = time.perf_counter() - t0
    result.train_runs = train_runs
    return result
