"""The configuration of one rearrangement training run (torch-free, so the CLI's flags are
built from it without importing torch); :mod:`neuroplanner.training.rearrange` trains it."""

from __future__ import annotations

from dataclasses import dataclass, field

from neuroplanner.errors import NeuroplannerError

DESIGNS = ("relational", "deepset", "flat", "continuous")


def parse_cubes(text: str) -> tuple[int, ...]:
    """``1-4`` or ``1,2,4``: the cube counts of a dataset or a training run."""
    import argparse

    try:
        if "-" in text:
            lo, hi = (int(v) for v in text.split("-"))
            out = tuple(range(lo, hi + 1))
        else:
            out = tuple(int(v) for v in text.split(",") if v)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} must look like 1-4 or 1,2,4") from None
    if not out or min(out) < 1:
        raise argparse.ArgumentTypeError(f"{text!r} names no cube count of at least 1")
    return out


@dataclass(frozen=True)
class RearrangeConfig:
    """One training run; saved in ``config.json`` beside the weights."""

    design: str = field(default="relational", metadata={"choices": DESIGNS})
    """relational (shipped) | deepset (no pairwise relations) | flat (thesis-style, N = 4) |
    continuous (the relational design for [0,1]^2, see training/rearrange_continuous.py)"""
    seed: int = 0
    cubes: tuple[int, ...] = field(
        default=(1, 2, 3, 4), metadata={"parse": parse_cubes, "metavar": "1-4|1,2,4"}
    )
    """cube counts trained on, 1-4 or 1,2,4 (flat: exactly one)"""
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
        if self.design not in DESIGNS:
            raise NeuroplannerError(f"unknown design {self.design!r}: {'|'.join(DESIGNS)}")
        if self.design == "flat" and len(self.cubes) != 1:
            raise NeuroplannerError("the flat baseline takes exactly one cube count: --cubes 4")
        counts = ("random_states", "expert_episodes", "dagger_rounds", "dagger_episodes", "steps")
        for name in counts:
            if getattr(self, name) < 0:
                flag = "--" + name.replace("_", "-")
                raise NeuroplannerError(f"{flag} must be at least 0, got {getattr(self, name)}")
        if self.steps < 1:  # 0 would save the untrained initial weights as a model
            raise NeuroplannerError(f"--steps must be at least 1, got {self.steps}")
        if self.batch < 1 or self.hidden < 1:
            raise NeuroplannerError(
                f"--batch and --hidden must be at least 1, got {self.batch}, {self.hidden}"
            )


@dataclass(frozen=True)
class DecisionDataConfig:
    """The decision dataset ``generate --task rearrange`` writes: random legal states plus
    every state of expert episodes with failures, each with its optimal-action labels."""

    cubes: tuple[int, ...] = field(
        default=(1, 2, 3, 4), metadata={"parse": parse_cubes, "metavar": "1-4|1,2,4"}
    )
    """rearrangement: cube counts, 1-4 or 1,2,4"""
    random_states: int = 40_000
    """rearrangement: random legal states (half uniform, half built from chains and cycles)"""
    expert_episodes: int = 2_000
    """rearrangement: expert episodes with failures p ~ U[0, --p], every state kept"""

    def train_config(self, grid: int, p: float, seed: int) -> RearrangeConfig:
        return RearrangeConfig(
            seed=seed,
            cubes=self.cubes,
            grid=grid,
            p_max=p,
            random_states=self.random_states,
            expert_episodes=self.expert_episodes,
        )
