"""The settings of a training run (no JAX needed to build them)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from mmphase.errors import ConfigError

__all__ = ["TrainOptions", "TrainSetup", "VelTrainOptions"]


@dataclass(frozen=True)
class TrainOptions:
    """Training settings of the milliEgo reproduction (:mod:`mmphase.learned.train`).

    Parameters
    ----------
    epochs : int
    seq_len : int
        Pairs per training window (one stream: pairs ``gap`` frames apart), >= 1.
    batch : int
        Windows per step.
    learning_rate, weight_decay : float
        AdamW, cosine-decayed to 5 % over the run.
    rot_weight : float
        Weight of the rotation MSE against the translation MSE (milliEgo: 0.001).
    imu_dropout : float
        Probability of a window's IMU blanked (0: milliEgo always has its IMU).
    mirror : bool
        Left-right mirror augmentation on half the windows (milliEgo has none).
    seed : int
    steps_per_epoch : int, optional
        Default: training windows / (batch x seq_len).
    """

    epochs: int = 30
    seq_len: int = 4
    batch: int = 16
    learning_rate: float = 1e-3
    weight_decay: float = 1e-4
    rot_weight: float = 0.001
    imu_dropout: float = 0.0
    mirror: bool = True
    seed: int = 0
    steps_per_epoch: int | None = None

    def __post_init__(self) -> None:
        for name in ("epochs", "batch", "seq_len"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not 0 < self.learning_rate < 1:
            raise ConfigError(f"learning_rate must be in (0, 1), got {self.learning_rate}")
        if not 0 <= self.rot_weight <= 1e3:
            raise ConfigError(f"rot_weight must be in [0, 1000], got {self.rot_weight}")
        if not 0 <= self.imu_dropout <= 1:
            raise ConfigError(f"imu_dropout must be in [0, 1], got {self.imu_dropout}")
        if self.steps_per_epoch is not None and self.steps_per_epoch < 1:
            raise ConfigError(f"steps_per_epoch must be >= 1, got {self.steps_per_epoch}")


@dataclass(frozen=True)
class TrainSetup:
    """What a training run is asked to do (the model card's ``command`` and ``training``).

    Parameters
    ----------
    campaign : Path
        Directory of run directories.
    out : Path
        Model file to write (``.npz``).
    init : Path, optional
        Model to start from (fine-tuning).
    options : TrainOptions
        The training settings.
    val_fraction : float
        Fraction of runs held out for validation, in [0, 1).
    use_imu : bool
        Use the runs' ``imu.csv`` (False: radar only).
    resume : bool
        Continue from the checkpoint beside ``out`` when there is one.
    time_limit_min : float, optional
        No new epoch starts after this many minutes.
    cache_dir : Path, optional
        Where the runs' point clouds are cached (None: not cached; a campaign's own in-run
        caches are read, never written).
    depth_range_m : float, optional
        The depth image's range, m (None: the authors' 10 m); a fresh training only (a
        model given by ``init`` keeps its own).
    """

    campaign: Path
    out: Path
    init: Path | None = None
    options: TrainOptions = field(default_factory=lambda: TrainOptions())
    val_fraction: float = 0.2
    use_imu: bool = True
    resume: bool = False
    time_limit_min: float | None = None
    cache_dir: Path | None = None
    depth_range_m: float | None = None

    def __post_init__(self) -> None:
        if Path(self.out).suffix.lower() != ".npz":
            raise ConfigError(f"{self.out}: the model file must end in .npz")
        if not 0 <= self.val_fraction < 1:
            raise ConfigError(f"val_fraction must be in [0, 1), got {self.val_fraction}")
        if self.depth_range_m is not None:
            if self.init is not None:
                raise ConfigError("--depth-range: a fine-tuned model keeps its --init model's")
            if not 1.0 <= self.depth_range_m <= 100.0:
                raise ConfigError(f"depth range must be in [1, 100] m, got {self.depth_range_m}")


@dataclass(frozen=True)
class VelTrainOptions:
    """Training settings of the ``learned`` velocity network
    (:mod:`mmphase.learned.velnet_train`).

    Parameters
    ----------
    epochs : int
    batch : int
        Frames per step.
    learning_rate, weight_decay : float
        AdamW, cosine-decayed to 5 % over the run.
    beta : float
        beta-NLL weight (Seitzer et al. 2022): each frame's NLL is scaled by
        ``sigma ** (2 beta)`` (not differentiated), 0 = plain NLL; in [0, 1].
    mirror : bool
        Azimuth-mirror augmentation (cube flipped left-right, ``v_y`` negated).
    seed : int
    steps_per_epoch : int, optional
        Default: training frames / batch.
    """

    epochs: int = 8
    batch: int = 64
    learning_rate: float = 2e-3
    weight_decay: float = 1e-4
    beta: float = 0.5
    mirror: bool = True
    seed: int = 0
    steps_per_epoch: int | None = None

    def __post_init__(self) -> None:
        for name in ("epochs", "batch"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not 0 < self.learning_rate < 1:
            raise ConfigError(f"learning_rate must be in (0, 1), got {self.learning_rate}")
        if not 0 <= self.beta <= 1:
            raise ConfigError(f"beta must be in [0, 1], got {self.beta}")
        if self.steps_per_epoch is not None and self.steps_per_epoch < 1:
            raise ConfigError(f"steps_per_epoch must be >= 1, got {self.steps_per_epoch}")
