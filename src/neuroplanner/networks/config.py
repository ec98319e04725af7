"""What a network is, as plain data (no torch, so the CLI builds its flags without importing it).

:class:`Architecture` is what a user chooses (``--core --layers --units --memory --pointer
--compare``); :class:`ModelConfig` is the full description a checkpoint stores: the architecture
resolved against a task (input width, heads, the pointer's cell offsets).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.encoding import Head

if TYPE_CHECKING:
    from neuroplanner.data.spec import TaskSpec


MAX_LAYERS = 64
MAX_UNITS = 1 << 14  # sizes past these cannot be trained here; refused before allocation


@dataclass(frozen=True)
class ModelConfig:
    """The architecture; saved with every checkpoint so that it describes itself."""

    n_input: int
    """width of the encoded observation"""
    heads: tuple[Head, ...]
    """output heads: the action softmax and the argument heads"""
    core: str = "lstm"
    """lstm | gru (thesis App. A) | mlp (feed-forward, needs memory=True to see the task)"""
    layers: int = 3
    """stacked recurrent layers (thesis: 1, 3, 5)"""
    units: int = 50
    """units per layer (thesis: 50)"""
    memory: bool = False
    """feed the first observation back at every step: an external memory of the task"""
    pointer: tuple[tuple[int, int], ...] = ()
    """if set, arg_x/arg_y point at one of these cells of the core input, (x, y) one-hot
    offsets, instead of classifying the grid: the argument is copied from what was seen"""
    compare: bool = False
    """also feed the core the dot products of every pair of those cells (the scores a
    dot-product attention over the seen cells computes): 2 means the same cell"""

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> ModelConfig:
        d = dict(d)
        d["heads"] = tuple(Head(**h) for h in d["heads"])
        d["pointer"] = tuple(tuple(p) for p in d.get("pointer", ()))
        return cls(**d)

    @property
    def cell_width(self) -> int:
        """G, the width of one coordinate's one-hot in the input: the argument heads' size
        less the "no argument" class (what a pointer copies, G values for x then for y)."""
        return next(h.size for h in self.heads if h.name == "arg_x") - 1

    @classmethod
    def build(cls, spec: TaskSpec, arch: Architecture) -> ModelConfig:
        """The architecture ``arch`` resolved against the task ``spec``."""
        arch.validate()
        return cls(
            n_input=spec.n_input,
            heads=spec.heads,
            core=arch.core,
            layers=arch.layers,
            units=arch.units,
            memory=arch.memory,
            pointer=spec.pointer_slots(arch.memory) if arch.pointer else (),
            compare=arch.compare,
        )


CORES = ("lstm", "gru", "mlp")


@dataclass(frozen=True)
class Architecture:
    """The network a user chooses; :meth:`ModelConfig.build` resolves it against a task.

    The defaults are the thesis's headline network (§4.2.5): a 3x50 LSTM.
    """

    core: str = field(default="lstm", metadata={"choices": CORES})
    """the core: lstm (thesis), gru (thesis App. A), or mlp (feed-forward; needs --memory)"""
    layers: int = 3
    """stacked layers (thesis: 1, 3, 5)"""
    units: int = 50
    """units per layer (thesis: 50)"""
    memory: bool = False
    """feed the first observation back at every step (an external memory of the task)"""
    pointer: bool = False
    """argument heads point at a cell the network has seen (discrete swap only)"""
    compare: bool = False
    """with --pointer: feed the core the pairwise dot products of those cells"""

    def validate(self) -> None:
        if self.core not in CORES:
            raise NeuroplannerError(f"unknown core {self.core!r}: use one of {list(CORES)}")
        if self.layers < 1 or self.units < 1:
            raise NeuroplannerError("layers and units must be at least 1")
        if self.layers > MAX_LAYERS or self.units > MAX_UNITS:
            raise NeuroplannerError(
                f"at most {MAX_LAYERS} layers of {MAX_UNITS} units, got {self.layers} x "
                f"{self.units}"
            )
        if self.core == "mlp" and not self.memory:
            raise NeuroplannerError("--core mlp has no memory of the task: add --memory")
        if self.compare and not self.pointer:
            raise NeuroplannerError("--compare needs --pointer")
