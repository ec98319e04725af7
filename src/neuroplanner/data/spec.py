"""The task a model is for, as one typed value: the contract between data, model and checkpoint.

A :class:`TaskSpec` says which task (the swap, or an App. A.1 echo task), on which domain, with
how many cubes, read through which view (``flat``: one sequence per episode, the thesis; ``npi``:
the execution traces of the hierarchical programs). From it follow the encoding, the network's
input width, its output heads and the cells a pointer head may copy from.

It is rebuilt in exactly one place each from a dataset's metadata (:meth:`TaskSpec.of_dataset`)
and from a checkpoint's (:meth:`TaskSpec.of_checkpoint`), and a checkpoint stores
:meth:`TaskSpec.describe` under ``"encoding"``, so what training saw is what a planner rebuilds.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Any

from neuroplanner.data import npi_traces
from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import Domain
from neuroplanner.world.encoding import Encoding, Head

SWAP = "swap"
ECHO_TASKS = ("echo", "echo-single", "echo-discrete", "echo-variable")
TASKS = (SWAP, *ECHO_TASKS)
VIEWS = ("flat", "npi")


@dataclass(frozen=True)
class TaskSpec:
    """A task, its domain and the view a model reads it through (see the module docstring)."""

    task: str = SWAP
    """swap, or one of the App. A.1 echo tasks"""
    grid: int = 10
    """grid side G; for the echo tasks the number of discrete values"""
    continuous: bool = False
    """the continuous domain [0,1]^2 (swap only)"""
    n_cubes: int = 2
    """cubes on the table (swap only)"""
    view: str = "flat"
    """flat (one sequence per episode) or npi (the hierarchical programs' traces)"""

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise NeuroplannerError(f"unknown task {self.task!r}: use one of {list(TASKS)}")
        if self.view not in VIEWS:
            raise NeuroplannerError(f"unknown view {self.view!r}: use one of {list(VIEWS)}")
        if self.view != "flat" and not self.is_swap:
            raise NeuroplannerError(f"the {self.task} task has no {self.view} view")

    # --- the one place each kind of metadata becomes a spec ---------------------------------------
    @classmethod
    def of_dataset(cls, meta: Mapping[str, Any], view: str = "flat") -> TaskSpec:
        """The spec of a dataset (its ``meta.json``), read through ``view``."""
        cfg = meta["config"]
        return cls(
            task=meta["task"],
            grid=int(cfg["grid"]),
            continuous=bool(cfg.get("continuous", False)),
            n_cubes=int(cfg.get("n_cubes", 2)),
            view=view,
        )

    @classmethod
    def of_checkpoint(cls, meta: Mapping[str, Any]) -> TaskSpec:
        """The spec a checkpoint was trained for (its header's ``"encoding"``)."""
        enc = meta["encoding"]
        return cls(
            task=enc["kind"],
            grid=int(enc["grid"]),
            continuous=bool(enc.get("continuous", False)),
            n_cubes=int(enc.get("n_cubes", 2)),
            view=enc.get("view", "flat"),
        )

    def describe(self) -> dict[str, Any]:
        """What a checkpoint stores under ``"encoding"`` (the inverse of :meth:`of_checkpoint`)."""
        if not self.is_swap:
            return {"kind": self.task, "grid": self.grid}
        out: dict[str, Any] = {
            "kind": SWAP,
            "grid": self.grid,
            "continuous": self.continuous,
            "n_cubes": self.n_cubes,
        }
        if self.view != "flat":
            out["view"] = self.view
        return out

    # --- what follows from it -------------------------------------------------------------------
    @property
    def is_swap(self) -> bool:
        return self.task == SWAP

    @property
    def discrete_swap(self) -> bool:
        return self.is_swap and not self.continuous

    @cached_property
    def domain(self) -> Domain:
        return Domain(self.grid, self.continuous)

    @cached_property
    def encoding(self) -> Encoding:
        """The swap encoding; the echo tasks have none (their inputs are stored as is)."""
        if not self.is_swap:
            raise NeuroplannerError(f"the {self.task} task has no swap encoding")
        return Encoding(self.domain, self.n_cubes)

    @property
    def n_input(self) -> int:
        """Width of one network input."""
        if self.is_swap:
            extra = npi_traces.extra_width(self.encoding) if self.view == "npi" else 0
            return self.encoding.n_input + extra
        return {"echo": 1, "echo-single": 1, "echo-discrete": self.grid}.get(
            self.task, self.grid + 1
        )

    @property
    def heads(self) -> tuple[Head, ...]:
        """The network's output heads."""
        if self.is_swap:
            return npi_traces.heads(self.encoding) if self.view == "npi" else self.encoding.heads
        if self.task in ("echo", "echo-single"):
            return (Head("echo", "regress", 1),)
        size = self.grid if self.task == "echo-discrete" else self.grid + 1
        return (Head("echo", "class", size),)

    def pointer_slots(self, memory: bool) -> tuple[tuple[int, int], ...]:
        """The cells a pointer head may copy from: (x, y) one-hot offsets in the input."""
        if not self.discrete_swap or self.view != "flat":
            raise NeuroplannerError("pointer heads need the discrete swap task (flat view)")
        return self.encoding.cell_slots(memory)
