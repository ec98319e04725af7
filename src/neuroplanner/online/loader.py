"""The one loader: ``load_policy(path_or_name)`` for every model family, through ``MODELS``.

Every checkpoint is one format: a safetensors file whose header (the metadata key
``neuroplanner``) is a JSON object naming its family (``"family"``, or a format listed in
:data:`neuroplanner.training.checkpoint.FAMILIES`), its design, its configs and where it came
from. :func:`load_policy` resolves a bare name to the shipped model (in one place,
:func:`~neuroplanner.training.checkpoint.locate`), reads the family off the header and calls
its loader from :data:`MODELS`, as pyperplan looks its searches up in ``SEARCHES``. Each
family's loader reads its tensors through
:func:`~neuroplanner.training.checkpoint.checked_weights`: every tensor's shape against the
header's config (before any weight is loaded) and its finiteness in the dtype the model runs
in; a pickle under a checkpoint's name, a header that is no JSON object or does not describe a
model, or weights of another shape are each one ``NeuroplannerError`` line.

A new family is one line in :data:`MODELS` (``docs/architecture.md``, "How to add a model
design").
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from neuroplanner.errors import NeuroplannerError
from neuroplanner.online.atoms_grid import load_atoms_grid_policy
from neuroplanner.online.planner import load_planner
from neuroplanner.online.rearrange import load_rearrange_planner
from neuroplanner.online.stacking import load_stack_policy
from neuroplanner.online.twoarms import load_twoarms_planner
from neuroplanner.training.checkpoint import family, locate, shipped_names

MODELS: dict[str, Callable[..., Any]] = {
    "swap": load_planner,  # best.safetensors (neuroplanner-checkpoint-1): shield=, batch=
    "rearrange": load_rearrange_planner,  # weights.safetensors: grid=, continuous=
    "rearrange-atoms": load_atoms_grid_policy,  # weights.safetensors (the atoms encoder): grid=
    "blocksworld": load_stack_policy,  # weights.safetensors (the atoms encoder): warm=
    "two-arms": load_twoarms_planner,  # weights.safetensors (the option scorer): domain=
}
"""Model family -> its loader ``(path, **options) -> policy`` (a policy of
:mod:`neuroplanner.world.policy`)."""


def load_policy(path_or_name: Path | str, **options: Any) -> Any:
    """The policy a checkpoint, a model directory or a shipped model's bare name
    (``swap-memory``, ``rearrange``) holds; ``options`` go to its family's loader."""
    path = locate(path_or_name)
    name = family(path)
    if name is None:
        shipped = shipped_names()
        where = "no such path" if not path.exists() else "no neuroplanner model there"
        raise NeuroplannerError(
            f"{path_or_name}: {where}; give a run directory, a checkpoint or a shipped model's "
            f"name ({shipped})"
        )
    if name not in MODELS:
        raise NeuroplannerError(
            f"{path_or_name} is a {name!r} model; this neuroplanner loads {sorted(MODELS)}"
        )
    return MODELS[name](path, **options)
