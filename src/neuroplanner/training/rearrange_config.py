"""The configuration of one rearrangement training run (torch-free, so the CLI's flags are
built from it without importing torch); :mod:`neuroplanner.training.rearrange` trains it."""

from __future__ import annotations

from dataclasses import dataclass, field

from neuroplanner.errors import NeuroplannerError

DESIGNS = ("relational", "deepset", "flat")


@dataclass(frozen=True)
class RearrangeConfig:
    """One training run; saved in ``config.json`` beside the weights."""

    design: str = field(default="relational", metadata={"choices": DESIGNS})
    """relational (shipped) | deepset (no pairwise relations) | flat (thesis-style, N = 4)"""
    seed: int = 0
    cubes: tuple[int, ...] = (1, 2, 3, 4)
    """cube counts trained on (flat: exactly one)"""
    grid: int = 10
    p_max: float = 0.2
    """failure probability of the expert and DAgger episodes, drawn uniformly in [0, p_max]"""
    random_states: int = 40_000
    expert_episodes: int = 2_000
    dagger_rounds: int = 2
    dagger_episodes: int = 1_000
    steps: int = 1_500
    """optimizer steps before DAgger and after each round"""
    batch: int = 256
    lr: float = 3e-3
    hidden: int = 32
    """width of the object-centric designs (flat: units per layer)"""

    def __post_init__(self) -> None:
        if self.design not in ("relational", "deepset", "flat"):
            raise NeuroplannerError(f"unknown design {self.design!r}: relational|deepset|flat")
        if self.design == "flat" and len(self.cubes) != 1:
            raise NeuroplannerError("the flat baseline takes exactly one cube count: --cubes 4")
