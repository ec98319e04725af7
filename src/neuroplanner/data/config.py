"""What decides a swap or echo dataset's bytes (:class:`GenConfig`), and the in-memory
:class:`Dataset` it becomes; generation is :mod:`neuroplanner.data.dataset`, storage
:mod:`neuroplanner.data.store`."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from neuroplanner.data.spec import TASKS, TaskSpec
from neuroplanner.errors import NeuroplannerError
from neuroplanner.limits import MAX_BYTES
from neuroplanner.world.domain import Domain, FailureModel
from neuroplanner.world.encoding import Encoding

FORMAT_VERSION = 2  # 2: meta.json carries a checksum of itself ("meta_sha256")
SWAP_ARRAYS = ("obs", "action", "args", "mask", "failed", "move", "length")
OVERLONG = ("resample", "truncate")
PLAN_STEPS = 7  # six primitives and Done
RESAMPLE_DRAWS = 20  # resample gives up after this many draws per wanted episode (+ 10,000)
ECHO_ARRAYS = ("inputs", "target", "mask")
META_KEYS = frozenset(
    {
        "format_version",
        "task",
        "config",
        "seed",
        "vocabulary",
        "episodes",
        "arrays",
        "splits",
        "counts",
        "sha256",
        "meta_sha256",
    }
)


@dataclass(frozen=True)
class GenConfig:
    """Everything that decides a dataset's bytes."""

    task: str = field(default="swap", metadata={"choices": TASKS})
    """swap, or one of the App. A.1 echo tasks: echo, echo-single, echo-discrete, echo-variable"""
    continuous: bool = False
    """continuous domain [0,1]^2 instead of the grid"""
    grid: int = 10
    """grid side G (3..64); in the continuous domain it sets the cell width 1/G"""
    episodes: int = 3000
    """episodes before augmentation (thesis: 3000)"""
    p: float = 0.2
    """per-primitive failure probability in [0, 1) (thesis: 0.2; 0.45 for the long test)"""
    maxlen: int = 30
    """padded sequence length (thesis: 30; 100 for the long test)"""
    seed: int = 0
    """seed of every random draw"""
    split: tuple[float, float, float] = field(default=(0.6, 0.2, 0.2), metadata={"sep": "/"})
    """train / validation / test fractions, by episode"""
    augment: float = 0.0
    """fraction of limit-case episodes added to the training split (thesis §4.2.6: up to 0.05)"""
    limit_cases: tuple[int, ...] = (0, 1, 2, 3, 4, 5)
    """which plan primitives (0..5) the limit cases make fail"""
    overlong: str = field(default="resample", metadata={"choices": OVERLONG})
    """episodes longer than maxlen: resample (drop and draw another) or truncate (keep, no Done)"""
    delay: int = 3
    """echo tasks: output delay in steps"""

    def validate(self) -> None:
        if self.task not in TASKS:
            raise NeuroplannerError(f"unknown task {self.task!r}: use one of {list(TASKS)}")
        Domain(self.grid, self.continuous)  # checks the grid range
        FailureModel(self.p)  # checks p
        if self.episodes < 1:
            raise NeuroplannerError("episodes must be at least 1")
        if self.task == "swap" and self.maxlen < PLAN_STEPS:
            raise NeuroplannerError(
                f"maxlen {self.maxlen} is too short for the {PLAN_STEPS}-step plan: use >= 7"
            )
        if self.task != "swap" and not 1 <= self.delay < self.maxlen:
            raise NeuroplannerError(f"delay must be in 1..maxlen-1, got {self.delay}")
        if (
            len(self.split) != 3
            or not all(math.isfinite(f) and f >= 0 for f in self.split)
            or abs(sum(self.split) - 1) > 1e-6
        ):
            raise NeuroplannerError(f"split {self.split} must be three fractions summing to 1")
        if not 0.0 <= self.augment <= 1.0:
            raise NeuroplannerError(f"augment {self.augment} must be a fraction in [0, 1]")
        if any(not 0 <= j <= 5 for j in self.limit_cases) or not self.limit_cases:
            raise NeuroplannerError("limit cases name plan primitives 0..5")
        if self.overlong not in OVERLONG:
            raise NeuroplannerError(f"overlong must be one of {list(OVERLONG)}")
        if not 0 <= self.seed < 2**63:
            raise NeuroplannerError(f"seed must be an integer in 0..2**63-1, got {self.seed}")
        need = self.episodes * (1 + self.augment) * self.maxlen * self._bytes_per_step
        if need > MAX_BYTES:
            raise NeuroplannerError(
                f"{self.episodes} episodes of maxlen {self.maxlen} need about "
                f"{need / 2**30:.1f} GiB of arrays (at most {MAX_BYTES >> 30} GiB): "
                "ask for fewer episodes or a shorter maxlen"
            )

    @property
    def _bytes_per_step(self) -> int:
        if self.task == "swap":
            return 4 * 7 + 4 * 2 + 4  # obs, args, action/mask/failed/move
        if self.task in ("echo-discrete", "echo-variable"):
            return 4 * (self.grid + 1) + 8 + 1
        return 4 + 8 + 1

    @classmethod
    def from_dict(cls, d: dict) -> GenConfig:
        """Inverse of ``asdict`` (JSON turns tuples into lists); other keys are refused."""
        if not isinstance(d, dict):
            raise NeuroplannerError(f"a dataset config must be a JSON object, got {d!r}")
        names = {f.name for f in fields(cls)}
        if set(d) != names:
            missing, extra = sorted(names - set(d)), sorted(set(d) - names)
            raise NeuroplannerError(
                f"dataset config keys do not match this neuroplanner: missing {missing}, "
                f"unknown {extra}"
            )
        try:
            return cls(**{**d, "split": tuple(d["split"]), "limit_cases": tuple(d["limit_cases"])})
        except TypeError as e:
            raise NeuroplannerError(f"dataset config is malformed: {e}") from None

    @property
    def spec(self) -> TaskSpec:
        """The task these episodes are for (see :mod:`neuroplanner.data.spec`)."""
        return TaskSpec(task=self.task, grid=self.grid, continuous=self.continuous)

    @property
    def domain(self) -> Domain:
        return self.spec.domain

    @property
    def encoding(self) -> Encoding:
        return self.spec.encoding


@dataclass
class Dataset:
    """Arrays by name, plus the metadata that describes them."""

    arrays: dict[str, np.ndarray]
    meta: dict = field(default_factory=dict)
    path: Path | None = None
    """where it was loaded from (None: generated in memory); a run records it"""

    @property
    def config(self) -> GenConfig:
        return GenConfig.from_dict(self.meta["config"])

    @property
    def spec(self) -> TaskSpec:
        """The task of these episodes, rebuilt from the metadata (:meth:`TaskSpec.of_dataset`)."""
        return TaskSpec.of_dataset(self.meta)

    def split(self, name: str) -> dict[str, np.ndarray]:
        """The arrays of one split: ``train``, ``val`` or ``test``."""
        bounds = self.meta["splits"]
        if name not in bounds:
            raise NeuroplannerError(f"unknown split {name!r}: use one of {list(bounds)}")
        lo, hi = bounds[name]
        return {k: v[lo:hi] for k, v in self.arrays.items()}

    @property
    def fingerprint(self) -> str:
        return hashlib.sha256(json.dumps(self.meta["sha256"], sort_keys=True).encode()).hexdigest()
