"""How to train: the one config of the training loop, saved in every checkpoint (no torch here,
so the CLI builds its flags without importing it)."""

from __future__ import annotations

from dataclasses import dataclass, field

from neuroplanner.errors import NeuroplannerError

SCHEDULES = ("constant", "cosine")
MONITORS = ("action", "all")


@dataclass(frozen=True)
class TrainConfig:
    """How to train; saved in every checkpoint."""

    batch_size: int = 4
    """examples per step (thesis: 4)"""
    epochs: int = 100
    """maximum epochs (thesis: 100, early-stopped around 25)"""
    lr: float = 1e-3
    """Adam learning rate (Keras default 0.001)"""
    patience: int = 10
    """epochs without a better validation score before stopping"""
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
        if not self.lr > 0:
            raise NeuroplannerError(f"learning rate must be positive, got {self.lr}")
        if self.schedule not in SCHEDULES:
            raise NeuroplannerError(f"schedule must be constant or cosine, got {self.schedule!r}")
        if self.monitor not in MONITORS:
            raise NeuroplannerError(f"monitor must be action or all, got {self.monitor!r}")
        if self.patience < 1:
            raise NeuroplannerError(f"patience must be at least 1, got {self.patience}")
