"""Training of the milliEgo-style network on runs with truth (JAX + Equinox + Optax).

Windows of ``seq_len`` consecutive frames are drawn from the training runs (the GRU starts
from zero at a window's first frame, as it does at a recording's first frame); the loss is
the Huber loss of ``v_x`` (and of ``v_y`` where the truth has it), minimised by AdamW with
a cosine-decayed learning rate; frames (or whole runs) without lateral truth are masked
out of the ``v_y`` term. Augmentation: the
azimuth mirror (heatmap flipped left-right; ``a_y``, roll and yaw rates and ``v_y``
negated) and, with probability ``imu_dropout``, the IMU branch blanked (flag 0) so the
model also works without an IMU log. After each epoch the validation runs are run whole,
from their first frame, and the model with the lowest validation score is kept: the MAE of
``v_x`` plus, when the validation runs have lateral truth, the MAE of ``v_y``. Everything
random comes from ``seed``.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from mmphase.learned.data import RunData
from mmphase.learned.model import MilliEgo, ModelSpec
from mmphase.learned.options import TrainOptions

__all__ = [
    "TrainResult",
    "predict",
    "predict_jax",
    "selection_score",
    "steps_per_epoch",
    "train_model",
    "validation_errors",
    "validation_mae",
]


@dataclass
class TrainResult:
    """The trained model and its history."""

    model: MilliEgo
    history: list[dict] = field(default_factory=list)
    best_epoch: int = 0
    best_val_mae_mps: float = math.nan
    best_val_vy_mae_mps: float = math.nan
    seconds: float = 0.0


@eqx.filter_jit
def predict_jax(model: MilliEgo, radar: jax.Array, aux: jax.Array) -> jax.Array:
    """The model over one recording's inputs, compiled (JAX arrays in and out)."""
    return model(radar, aux)


@eqx.filter_jit
def _predict_batch(model: MilliEgo, radar: jax.Array, aux: jax.Array) -> jax.Array:
    return jax.vmap(model)(radar, aux)


def predict(model: MilliEgo, radar: np.ndarray, aux: np.ndarray) -> np.ndarray:
    """The model over one recording's inputs: ``(frame, outputs)`` velocities, m/s."""
    return np.asarray(predict_jax(model, jnp.asarray(radar), jnp.asarray(aux)))


def _loss(model, radar, aux, target, mask, delta):
    pred = jax.vmap(model)(radar, aux)  # (B, L, 2)
    err = optax.losses.huber_loss(pred, target, delta=delta)
    return jnp.sum(err * mask) / jnp.maximum(jnp.sum(mask), 1.0)


def _make_step(optimizer, delta):
    @eqx.filter_jit
    def step(model, opt_state, radar, aux, target, mask):
        loss, grads = eqx.filter_value_and_grad(_loss)(model, radar, aux, target, mask, delta)
        params = eqx.filter(model, eqx.is_array)
        updates, opt_state = optimizer.update(grads, opt_state, params)
        return eqx.apply_updates(model, updates), opt_state, loss

    return step


def _mirror_aux(aux: np.ndarray, imu_samples: int) -> np.ndarray:
    """IMU vector of the azimuth-mirrored world: a_y, g_x (roll), g_z (yaw) change sign."""
    out = aux.copy()
    w = out[..., : imu_samples * 6].reshape(*out.shape[:-1], imu_samples, 6)
    w[..., 1] *= -1
    w[..., 3] *= -1
    w[..., 5] *= -1
    out[..., : imu_samples * 6] = w.reshape(*out.shape[:-1], -1)
    return out


def _batch(runs: list[RunData], weights: np.ndarray, opts: TrainOptions, rng, imu_samples: int):
    radar, aux, target, mask = [], [], [], []
    for _ in range(opts.batch):
        run = runs[rng.choice(len(runs), p=weights)]
        s = int(rng.integers(0, run.n_frames - opts.seq_len + 1))
        sl = slice(s, s + opts.seq_len)
        r, a = run.radar[sl], run.aux[sl].copy()
        t = np.zeros((opts.seq_len, 2), np.float32)
        m = np.zeros((opts.seq_len, 2), np.float32)
        t[:, 0], m[:, 0] = run.vx[sl], np.isfinite(run.vx[sl])
        if run.vy is not None:
            t[:, 1], m[:, 1] = run.vy[sl], np.isfinite(run.vy[sl])
        if opts.mirror and rng.random() < 0.5:
            r = r[..., ::-1]
            a = _mirror_aux(a, imu_samples)
            t[:, 1] *= -1
        if rng.random() < opts.imu_dropout:
            a[:, : imu_samples * 6] = 0.0
            a[:, -1] = 0.0
        radar.append(r)
        aux.append(a)
        target.append(np.nan_to_num(t))
        mask.append(m)
    return (np.stack(radar), np.stack(aux), np.stack(target), np.stack(mask))


def validation_errors(model: MilliEgo, runs: list[RunData]) -> tuple[float, float]:
    """Frame-weighted MAE of ``v_x`` and of ``v_y`` over whole runs, each run from its first
    frame, m/s; the ``v_y`` MAE is over the frames with lateral truth (NaN without any)."""
    ex, ey = [], []
    for run in runs:
        pred = predict(model, run.radar, run.aux)
        ok = np.isfinite(run.vx)
        ex.append(np.abs(pred[ok, 0] - run.vx[ok]))
        if run.vy is not None:
            ok = np.isfinite(run.vy)
            ey.append(np.abs(pred[ok, 1] - run.vy[ok]))
    ex_all = np.concatenate(ex) if ex else np.zeros(0)
    ey_all = np.concatenate(ey) if ey else np.zeros(0)
    return (
        float(ex_all.mean()) if ex_all.size else math.nan,
        float(ey_all.mean()) if ey_all.size else math.nan,
    )


def validation_mae(model: MilliEgo, runs: list[RunData]) -> float:
    """Frame-weighted MAE of ``v_x`` over whole runs, each from its first frame, m/s."""
    return validation_errors(model, runs)[0]


def selection_score(val_mae_mps: float, val_vy_mae_mps: float) -> float:
    """The validation score an epoch is kept by: MAE of ``v_x`` plus that of ``v_y`` (when
    the validation runs have lateral truth), m/s."""
    return val_mae_mps + (val_vy_mae_mps if math.isfinite(val_vy_mae_mps) else 0.0)


def steps_per_epoch(runs: list[RunData], opts: TrainOptions) -> int:
    """Batches per epoch: ``opts.steps_per_epoch``, else the frames of the runs long enough
    for a window / (``seq_len`` x ``batch``), at least 1."""
    usable = [r for r in runs if r.n_frames >= opts.seq_len]
    return opts.steps_per_epoch or max(
        1, int(sum(r.n_frames for r in usable) // (opts.seq_len * opts.batch))
    )


@dataclass
class _Training:
    """The state of a training run between its stages."""

    usable: list[RunData]
    weights: np.ndarray
    steps: int
    model: MilliEgo
    opt_state: Any
    step: Callable
    rng: np.random.Generator


def _prepare(
    train_runs: list[RunData], spec: ModelSpec, opts: TrainOptions, init: MilliEgo | None
) -> _Training:
    """Stage 1: the usable runs and their weights, the model, the optimiser, the step."""
    usable = [r for r in train_runs if r.n_frames >= opts.seq_len]
    if not usable:
        raise ValueError(f"no training run has {opts.seq_len} frames")
    rng = np.random.default_rng(opts.seed)
    key = jax.random.PRNGKey(opts.seed)
    model = init if init is not None else MilliEgo(spec, key=key)
    frames = np.array([r.n_frames - opts.seq_len + 1 for r in usable], dtype=np.float64)
    steps = steps_per_epoch(usable, opts)
    # cosine decay to 5 % of the learning rate over the whole run
    schedule = optax.cosine_decay_schedule(opts.learning_rate, opts.epochs * steps, alpha=0.05)
    optimizer = optax.chain(
        optax.clip_by_global_norm(1.0),
        optax.adamw(schedule, weight_decay=opts.weight_decay),
    )
    opt_state = optimizer.init(eqx.filter(model, eqx.is_array))
    step = _make_step(optimizer, opts.huber_delta_mps)
    return _Training(usable, frames / frames.sum(), steps, model, opt_state, step, rng)


def _epoch(state: _Training, opts: TrainOptions, imu_samples: int, bar) -> tuple[float, float]:
    """Stage 2: one epoch of steps; the mean loss and the MAE of ``v_x`` on a fresh batch."""
    losses = []
    for _ in range(state.steps):
        radar, aux, target, mask = _batch(state.usable, state.weights, opts, state.rng, imu_samples)
        state.model, state.opt_state, loss = state.step(
            state.model, state.opt_state, radar, aux, target, mask
        )
        losses.append(float(loss))
        if bar is not None:
            bar.update(1)
    # training MAE on one fresh batch (cheap, no augmentation noise in the number)
    radar, aux, target, mask = _batch(state.usable, state.weights, opts, state.rng, imu_samples)
    pred = np.asarray(_predict_batch(state.model, radar, aux))
    mae = float(np.abs(pred[..., 0] - target[..., 0])[mask[..., 0] > 0].mean())
    return float(np.mean(losses)), float(np.mean([mae]))


def _progress_bar(opts: TrainOptions, steps: int):
    from tqdm import tqdm

    return tqdm(total=opts.epochs * steps, desc="train", unit="step", file=sys.stderr, disable=None)


def _report(bar, epoch: int, opts: TrainOptions, loss: float, val: float, val_vy: float, t0):
    """Stage 4: the epoch on the progress bar (one line per epoch when not a terminal)."""
    bar.set_postfix(loss=f"{loss:.4f}", val_mae=f"{val:.3f}", val_vy=f"{val_vy:.3f}")
    if bar.disable:  # not a terminal (a log file): one line per epoch
        print(
            f"epoch {epoch}/{opts.epochs}: loss {loss:.5f}, "
            f"val MAE vx {val:.4f} vy {val_vy:.4f} m/s, "
            f"{time.perf_counter() - t0:.0f} s",
            file=sys.stderr,
            flush=True,
        )


def train_model(
    train_runs: list[RunData],
    val_runs: list[RunData],
    spec: ModelSpec,
    opts: TrainOptions,
    *,
    init: MilliEgo | None = None,
    progress: bool = True,
) -> TrainResult:
    """Train (or fine-tune ``init``) on ``train_runs``; select by ``val_runs``.

    Parameters
    ----------
    train_runs, val_runs : list of RunData
        Inputs of the model's spec; training runs need at least ``seq_len`` frames.
    spec : ModelSpec
    opts : TrainOptions
    init : MilliEgo, optional
        Start from these weights (fine-tuning); its spec must equal ``spec``.
    progress : bool
        A progress bar on stderr.

    Returns
    -------
    TrainResult
        ``history``: per epoch ``epoch``, ``train_loss``, ``train_mae_mps`` (of the
        epoch's batches), ``val_mae_mps`` (``v_x``) and ``val_vy_mae_mps`` (``v_y``; NaN
        without validation runs or lateral truth).
    """
    t0 = time.perf_counter()
    state = _prepare(train_runs, spec, opts, init)
    result = TrainResult(model=state.model)
    best = math.inf
    bar = _progress_bar(opts, state.steps) if progress else None
    try:
        for epoch in range(1, opts.epochs + 1):
            loss, mae = _epoch(state, opts, spec.imu_samples, bar)
            # stage 3: validation, history, selection
            val, val_vy = validation_errors(state.model, val_runs) if val_runs else (math.nan,) * 2
            result.history.append(
                {
                    "epoch": epoch,
                    "train_loss": loss,
                    "train_mae_mps": mae,
                    "val_mae_mps": val,
                    "val_vy_mae_mps": val_vy,
                }
            )
            score = selection_score(val, val_vy) if val_runs else loss
            if score < best:
                best = score
                result.model, result.best_epoch = state.model, epoch
                result.best_val_mae_mps, result.best_val_vy_mae_mps = val, val_vy
            if bar is not None:
                _report(bar, epoch, opts, loss, val, val_vy, t0)
    finally:
        if bar is not None:
            bar.close()
    result.seconds = time.perf_counter() - t0
    return result
