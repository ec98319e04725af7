"""One rollout config per world, and the one call ``neuroplanner rollout`` makes.

Each world has its own frozen config whose fields are exactly the flags that apply to it, with
its own defaults (the rearrangement harness seeds episode 0 at its ``EVAL_SEED``, the swap at
10,000), so no default stands for another value and no flag is silently ignored:

- ``swap`` (``--world grid``, or a Panda swap world):
  :class:`~neuroplanner.evaluation.closed_loop.RolloutConfig`, run by ``closed_loop``;
- ``rearrange``: :class:`RearrangeRollout`, run by ``rearrange.entry.rearrange_closed_loop``;
- ``rearrange-continuous``: :class:`ContinuousRollout`, run by
  ``rearrange_continuous.closed_loop``;
- ``panda-rearrange`` (a Panda world with a rearrangement model):
  :class:`PandaRearrangeRollout`, run by ``panda_rearrange.panda_rearrange_rollout``;
- ``two-arms``: :class:`TwoArmsRollout`, run by ``twoarms.twoarms_rollout`` (the harness).

Each is one :class:`World` entry of :data:`WORLDS` (its config, its runner, the ``--world``
values that pick it, the model family it runs), as ``online.loader.MODELS`` holds the loaders:
:func:`rollout` picks the world from ``--world`` and the model's family (:func:`world_of`),
builds its config by keyword from the flags the user gave, refuses, in one line, a flag the
world does not take, and calls its runner (:func:`run_world`). A new world is one entry.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from neuroplanner.errors import NeuroplannerError
from neuroplanner.evaluation.closed_loop import RolloutConfig
from neuroplanner.evaluation.rollout_configs import (
    PANDA_REARRANGE,
    SWAP_WORLDS,
    WORLD_NAMES,
    ContinuousRollout,
    PandaRearrangeRollout,
    RearrangeRollout,
    TwoArmsRollout,
)

Runner = Callable[[str, Any, Path | None, Path | None, bool], Any]
"""``(run, cfg, gif, plot, progress) -> report``: a world's rollout of ``run`` on its config."""


def _any(run: str) -> bool:
    return True


def _continuous(run: str) -> bool:
    """Whether ``run`` is a continuous-design rearrangement model (``expert`` is none)."""
    from neuroplanner.evaluation.rearrange_continuous import is_continuous_model

    return run != "expert" and is_continuous_model(run)


def _discrete(run: str) -> bool:
    return not _continuous(run)


def _swap(run: str, cfg: Any, gif: Path | None, plot: Path | None, progress: bool) -> Any:
    from neuroplanner.evaluation.closed_loop import closed_loop

    cfg.validate()
    return closed_loop(run, cfg, gif=gif, plot=plot, progress=progress)


def _rearrange(run: str, cfg: Any, gif: Path | None, plot: Path | None, progress: bool) -> Any:
    from neuroplanner.evaluation.rearrange.entry import rearrange_closed_loop

    return rearrange_closed_loop(run, cfg, gif=gif, plot=plot)


def _continuous_run(run: str, cfg: Any, gif: Path | None, plot: Path | None, progress: bool) -> Any:
    from neuroplanner.evaluation.rearrange_continuous import closed_loop

    return closed_loop(run, cfg, gif=gif, plot=plot)


def _panda_rearrange(
    run: str, cfg: Any, gif: Path | None, plot: Path | None, progress: bool
) -> Any:
    from neuroplanner.evaluation.panda_rearrange import panda_rearrange_rollout
    from neuroplanner.evaluation.rearrange.entry import RearrangeReport

    return RearrangeReport(panda_rearrange_rollout(run, cfg))


def _twoarms(run: str, cfg: Any, gif: Path | None, plot: Path | None, progress: bool) -> Any:
    from neuroplanner.evaluation.twoarms import twoarms_rollout

    return twoarms_rollout(run, cfg)


@dataclass(frozen=True)
class World:
    """One world of ``neuroplanner rollout``: its config, its runner, and which runs it takes."""

    config: type
    """its rollout config: a frozen dataclass whose fields are exactly its flags"""
    runner: Runner
    """the library call that rolls a run out in it"""
    names: tuple[str, ...]
    """the ``--world`` values that may pick it"""
    family: str
    """the model family it runs (an ``expert`` rollout is a rearrangement when given cubes)"""
    own: bool = True
    """whether it is its family's world when no ``--world`` is given"""
    claims: Callable[[str], bool] = _any
    """which of its family's models it takes"""
    views: bool = True
    """whether it writes ``--gif`` / ``--plot``"""


_PANDA = tuple(dict.fromkeys(w for w in (*SWAP_WORLDS, *PANDA_REARRANGE) if w != "grid"))
"""Every Panda world: a swap model runs in it as a swap, a rearrangement model as a
rearrangement, and each world's config check refuses a Panda world it has not."""

WORLDS: dict[str, World] = {
    "swap": World(RolloutConfig, _swap, ("grid", *_PANDA), "swap"),
    "rearrange": World(
        RearrangeRollout, _rearrange, ("grid", "rearrange"), "rearrange", claims=_discrete
    ),
    "rearrange-continuous": World(
        ContinuousRollout,
        _continuous_run,
        ("grid", "rearrange-continuous"),
        "rearrange",
        claims=_continuous,
    ),
    "panda-rearrange": World(
        PandaRearrangeRollout,
        _panda_rearrange,
        _PANDA,
        "rearrange",
        own=False,
        views=False,
    ),
    "two-arms": World(TwoArmsRollout, _twoarms, ("two-arms",), "two-arms", views=False),
}
"""World -> its config, runner and runs: a new world is one entry here (``docs/architecture.md``,
"How to add a world")."""

CONFIGS: dict[str, type] = {name: w.config for name, w in WORLDS.items()}
"""World -> its rollout config (the flags ``neuroplanner rollout`` offers)."""


def world_of(run: str, world: str | None, given: set[str]) -> str:
    """The world a rollout of ``run`` runs in: among the worlds ``--world`` names (without it,
    every family's own), the first that takes the model's family and the model, else the first
    named (a rearrangement model's family is ``rearrange``; ``expert`` is one when asked for
    cubes, else a swap)."""
    from neuroplanner.training.checkpoint import family

    if run == "expert":
        fam: str | None = "rearrange" if {"cubes", "sweep_cubes"} & given else "swap"
    else:
        fam = family(run)
    pool = [k for k, w in WORLDS.items() if (w.own if world is None else world in w.names)]
    mine = (k for k in pool if WORLDS[k].family == fam and WORLDS[k].claims(run))
    return next(mine, pool[0])


def rollout(
    run: str,
    world: str | None,
    options: dict[str, Any],
    *,
    gif: Path | None = None,
    plot: Path | None = None,
    progress: bool = False,
) -> Any:
    """``neuroplanner rollout RUN [--world W] ...``: the report of ``run`` in its world, the
    config built by keyword from ``options`` (the flags the user gave, by field name)."""
    from neuroplanner.training.checkpoint import locate, shipped_names

    if run != "expert" and not locate(run).exists():  # before any flag is held against it
        raise NeuroplannerError(
            f"no checkpoint at {run}: no such path (a shipped model loads by its bare name: "
            f"{shipped_names()})"
        )
    kind = world_of(run, world, set(options))
    cls = WORLDS[kind].config
    names = {f.name for f in dataclasses.fields(cls)}
    opts = dict(options)
    if world is not None and "world" in names:
        opts["world"] = world
    wrong = [k for k in opts if k not in names]
    if wrong:
        flags = ", ".join(_flag(n) for n in sorted(names - {"world"}))
        raise NeuroplannerError(
            f"{_flag(wrong[0])} does not apply to the {kind} world ({run}); its flags: {flags}"
        )
    cfg = cls(**opts)
    return run_world(kind, run, cfg, gif=gif, plot=plot, progress=progress)


def run_world(
    kind: str, run: str, cfg: Any, *, gif: Path | None, plot: Path | None, progress: bool
) -> Any:
    """The runner of world ``kind`` on its config."""
    w = WORLDS[kind]
    if not w.views:
        for path, flag in ((gif, "--gif"), (plot, "--plot")):
            if path is not None:
                raise NeuroplannerError(f"{flag} is not available in the {kind} world")
    return w.runner(run, cfg, gif, plot, progress)


def _flag(name: str) -> str:
    """The flag of field ``name`` as the user types it (``--no-shield`` for a default-on bool)."""
    for w in WORLDS.values():
        for f in dataclasses.fields(w.config):
            if f.name == name and f.default is True:
                return "--no-" + name.replace("_", "-")
    return "--" + name.replace("_", "-")


__all__ = [
    "CONFIGS",
    "PANDA_REARRANGE",
    "SWAP_WORLDS",
    "WORLDS",
    "WORLD_NAMES",
    "ContinuousRollout",
    "PandaRearrangeRollout",
    "RearrangeRollout",
    "TwoArmsRollout",
    "World",
    "rollout",
    "run_world",
    "world_of",
]
