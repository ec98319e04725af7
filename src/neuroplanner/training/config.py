"""How to train: the one config of the training loop, saved in every checkpoint (no torch here,
so the CLI builds its flags without importing it)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from neuroplanner.errors import NeuroplannerError

SCHEDULES = ("constant", "cosine")
MONITORS = ("action", "all")


@dataclass(frozen=True)
class TrainConfig:
    """How to train; saved in every checkpoint.

    The defaults are the thesis's §4.2.5 setup, the ``discrete-p0.2-3x50`` experiment of
    :mod:`neuroplanner.experiments.registry` (a test holds the two equal): ``neuroplanner train
    --layers 3 --units 50`` on a thesis dataset is the thesis's headline run.
    """

    batch_size: int = 4
    """examples per step (thesis: 4)"""
    epochs: int = 100
    """maximum epochs (thesis: 100, early-stopped around 25)"""
    lr: float = 1e-3
    """Adam learning rate (Keras default 0.001)"""
    patience: int = 25
    """epochs without a better validation score before stopping (the error-prone runs sit on a
    ~91 % plateau for 10-20 epochs before they learn to recover: 10 would stop them there)"""
    seed: int = 0
    """seed of the initial weights and of the batch order"""
    weights: tuple[tuple[str, float], ...] = ()
    """loss weight per head, e.g. action=1,arg_x=0.5 (default 1 each)"""
    threads: int = 1
    """torch CPU threads; tiny batches run fastest on one"""
    schedule: str = field(default="constant", metadata={"choices": SCHEDULES})
    """learning-rate schedule over the epochs: constant (thesis) or cosine (decays to 0)"""
    monitor: str = field(default="action", metadata={"choices": MONITORS})
    """what early stopping watches on validation: action (the action accuracy, thesis) or all
    (the mean accuracy of every class head, for tasks whose action head saturates at once)"""

    def validate(self) -> None:
        if self.batch_size < 1:
            raise NeuroplannerError(f"batch size must be at least 1, got {self.batch_size}")
        if self.epochs < 1:
            raise NeuroplannerError(f"epochs must be at least 1, got {self.epochs}")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise NeuroplannerError(f"learning rate must be positive and finite, got {self.lr}")
        if self.threads < 1:
            raise NeuroplannerError(f"threads must be at least 1, got {self.threads}")
        from neuroplanner.limits import check_threads

        check_threads(self.threads)
        if not 0 <= self.seed < 2**63:
            raise NeuroplannerError(f"seed must be an integer in 0..2**63-1, got {self.seed}")
        names = [name for name, _ in self.weights]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise NeuroplannerError(
                f"loss weight for head {twice[0]!r} given more than once: give each head once"
            )
        for name, w in self.weights:
            if not (math.isfinite(w) and w >= 0):
                raise NeuroplannerError(
                    f"loss weight {name}={w} must be a finite number >= 0, e.g. {name}=0.5"
                )
        if self.schedule not in SCHEDULES:
            raise NeuroplannerError(f"schedule must be constant or cosine, got {self.schedule!r}")
        if self.monitor not in MONITORS:
            raise NeuroplannerError(f"monitor must be action or all, got {self.monitor!r}")
        if self.patience < 1:
            raise NeuroplannerError(f"patience must be at least 1, got {self.patience}")
