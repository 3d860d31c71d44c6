"""Train (or fine-tune) the learned baseline on a campaign and write the model with its card.

:func:`train_campaign` is ``mmphase learned train`` as one library call: find and split
the runs, load them, train, write the model, its card (JSON, Markdown) and its loss figure.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mmphase.errors import MmphaseError
from mmphase.learned.card import (
    TrainingRecord,
    checkpoint_path,
    model_card,
    model_outputs,
    write_model,
)
from mmphase.learned.options import TrainSetup

__all__ = ["TrainedModel", "check_setup", "train_campaign"]


@dataclass(frozen=True)
class TrainedModel:
    """What :func:`train_campaign` did: the record of the run, the card and the files."""

    record: TrainingRecord
    card: dict[str, Any]
    outputs: dict[str, Path]


def check_setup(setup: TrainSetup) -> dict[str, Path]:
    """Check the inputs of ``setup`` exist; the four files it will write.

    Raises
    ------
    MmphaseError
        The campaign is not a directory, the initial model is not a file.
    """
    if not setup.campaign.is_dir():
        raise MmphaseError(f"{setup.campaign}: not a directory (a campaign of run directories)")
    if setup.init is not None and not setup.init.is_file():
        raise MmphaseError(
            f"init_model {setup.init}: not found (a model file of mmphase learned train)"
        )
    return model_outputs(setup.out)


def _load_runs(setup: TrainSetup, spec, progress: bool):
    from mmphase.learned.data import split_runs
    from mmphase.learned.milliego_data import find_ego_runs, load_ego_run

    runs_dirs = find_ego_runs(setup.campaign, spec.point_options(), setup.cache_dir)
    names = [d.name for d in runs_dirs]
    train_idx, val_idx = split_runs(names, setup.val_fraction, setup.options.seed)
    it = runs_dirs
    if progress:
        from tqdm import tqdm

        it = tqdm(runs_dirs, desc="load runs", unit="run", file=sys.stderr, disable=None)
    runs = [load_ego_run(d, spec, use_imu=setup.use_imu, cache_dir=setup.cache_dir) for d in it]
    return runs, [runs[i] for i in train_idx], [runs[i] for i in val_idx]


def train_campaign(setup: TrainSetup, *, progress: bool = True) -> TrainedModel:
    """Train on ``setup.campaign`` (whole runs held out for validation) and write the model.

    Raises
    ------
    MmphaseError
        A missing input, no training run with ``setup.options.seq_len`` frames.
    """
    outputs = check_setup(setup)
    from mmphase.learned import require_extra

    require_extra()
    import jax

    from mmphase import __version__
    from mmphase.learned.model import ModelSpec, load_model
    from mmphase.learned.train import steps_per_epoch, train_model

    init, init_card = None, None
    if setup.init is not None:
        init, init_card = load_model(setup.init)
        spec = init.spec
    elif setup.depth_range_m is not None:
        spec = ModelSpec(depth={"max_range_m": setup.depth_range_m})
    else:
        spec = ModelSpec()
    opts = setup.options
    if not setup.resume:  # a fresh training: an old checkpoint must not be resumed from
        ckpt = checkpoint_path(setup.out)
        ckpt.unlink(missing_ok=True)
        ckpt.with_suffix(".json").unlink(missing_ok=True)
    runs, train_runs, val_runs = _load_runs(setup, spec, progress)
    need = (opts.seq_len - 1) * spec.gap
    if not any(r.pose is not None and r.n_pairs > need for r in train_runs):
        raise MmphaseError(
            f"{setup.campaign}: no training run has a window of {opts.seq_len} pairs "
            f"{spec.gap} frames apart (--seq-len)"
        )
    result = train_model(
        train_runs,
        val_runs,
        spec,
        opts,
        init=init,
        progress=progress,
        checkpoint=checkpoint_path(setup.out),
        time_limit_s=None if setup.time_limit_min is None else 60.0 * setup.time_limit_min,
    )
    environment = {"device": jax.devices()[0].platform, "jax": jax.__version__}
    record = TrainingRecord(
        runs,
        train_runs,
        val_runs,
        result,
        spec,
        init_card,
        steps_per_epoch(train_runs, opts, spec.gap),
        environment,
    )
    card = model_card(setup, record, __version__)
    write_model(outputs, result.model, card)
    return TrainedModel(record, card, outputs)
