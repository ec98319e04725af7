"""One rollout config per world, and the one call ``neuroplanner rollout`` makes.

Each world has its own frozen config whose fields are exactly the flags that apply to it, with
its own defaults (the rearrangement harness seeds episode 0 at its ``EVAL_SEED``, the swap at
10,000), so no default stands for another value and no flag is silently ignored:

- ``swap`` (``--world grid``, or a Panda swap world):
  :class:`~neuroplanner.evaluation.closed_loop.RolloutConfig`, run by ``closed_loop``;
- ``rearrange``: :class:`RearrangeRollout`, run by ``rearrange_run.rearrange_closed_loop``;
- ``rearrange-continuous``: :class:`ContinuousRollout`, run by
  ``rearrange_continuous.closed_loop``;
- ``panda-rearrange`` (a Panda world with a rearrangement model):
  :class:`PandaRearrangeRollout`, run by ``panda_rearrange.panda_rearrange_rollout``;
- ``two-arms``: :class:`TwoArmsRollout`, run by ``twoarms.twoarms_rollout`` (the harness).

:func:`rollout` picks the world from ``--world`` and the model's family, builds its config by
keyword from the flags the user gave, and refuses, in one line, a flag the world does not take.
"""

from __future__ import annotations

import dataclasses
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

WORLDS: dict[str, type] = {
    "swap": RolloutConfig,
    "rearrange": RearrangeRollout,
    "rearrange-continuous": ContinuousRollout,
    "panda-rearrange": PandaRearrangeRollout,
    "two-arms": TwoArmsRollout,
}
"""World -> its rollout config (a new world is one line here and its runner in :func:`run`)."""


def world_of(run: str, world: str | None, given: set[str]) -> str:
    """The world a rollout of ``run`` runs in: ``--world`` if given, else the model's own (a
    rearrangement model's, or ``expert`` asked for cubes, is a rearrangement)."""
    from neuroplanner.training.checkpoint import family

    fam = "expert" if run == "expert" else family(run)
    rearranges = fam == "rearrange" or (fam == "expert" and bool({"cubes", "sweep_cubes"} & given))
    if world in ("rearrange", "rearrange-continuous", "two-arms"):
        return world
    if world is None and fam == "two-arms":
        return "two-arms"
    if world is not None and world != "grid":
        return "panda-rearrange" if rearranges else "swap"
    if fam == "rearrange":
        from neuroplanner.evaluation.rearrange_continuous import is_continuous_model

        return "rearrange-continuous" if is_continuous_model(run) else "rearrange"
    return "rearrange" if rearranges else "swap"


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
    cls = WORLDS[kind]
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
    if kind == "swap":
        from neuroplanner.evaluation.closed_loop import closed_loop

        cfg.validate()
        return closed_loop(run, cfg, gif=gif, plot=plot, progress=progress)
    if kind == "rearrange":
        from neuroplanner.evaluation.rearrange_run import rearrange_closed_loop

        return rearrange_closed_loop(run, cfg, gif=gif, plot=plot)
    if kind == "rearrange-continuous":
        from neuroplanner.evaluation.rearrange_continuous import closed_loop as continuous

        return continuous(run, cfg, gif=gif, plot=plot)
    for path, flag in ((gif, "--gif"), (plot, "--plot")):
        if path is not None:
            raise NeuroplannerError(f"{flag} is not available in the {kind} world")
    if kind == "two-arms":
        from neuroplanner.evaluation.twoarms import twoarms_rollout

        return twoarms_rollout(run, cfg)
    from neuroplanner.evaluation.panda_rearrange import panda_rearrange_rollout
    from neuroplanner.evaluation.rearrange_run import RearrangeReport

    return RearrangeReport(panda_rearrange_rollout(run, cfg))


def _flag(name: str) -> str:
    """The flag of field ``name`` as the user types it (``--no-shield`` for a default-on bool)."""
    for cls in WORLDS.values():
        for f in dataclasses.fields(cls):
            if f.name == name and f.default is True:
                return "--no-" + name.replace("_", "-")
    return "--" + name.replace("_", "-")


__all__ = [
    "PANDA_REARRANGE",
    "SWAP_WORLDS",
    "WORLDS",
    "WORLD_NAMES",
    "ContinuousRollout",
    "PandaRearrangeRollout",
    "RearrangeRollout",
    "TwoArmsRollout",
    "rollout",
    "run_world",
    "world_of",
]
