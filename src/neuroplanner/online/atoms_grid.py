"""The grid atoms planner as a policy of the one contract: ``reset(task)``, then ``act(obs)``.

It decides with the generic atoms encoder's numpy path
(:class:`~neuroplanner.networks.atoms.NumpyAtomNet`) over the grid's ground atoms
(:mod:`neuroplanner.networks.atoms_grid`), on any grid size and cube count: the goal is read at
reset only, each observation is checked by the world's own
:func:`~neuroplanner.world.rearrange_env.read_state`.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.atoms import AtomNet, NumpyAtomNet
from neuroplanner.training.atoms_grid import cell, cells_of, decide, load
from neuroplanner.world.domain import Action, Domain, State, Task
from neuroplanner.world.rearrange import check_task
from neuroplanner.world.rearrange_env import read_state


class AtomsGridPolicy:
    """A trained grid atoms network on a ``domain`` grid (any G, any N)."""

    def __init__(self, net: AtomNet, domain: Domain) -> None:
        if domain.continuous:
            raise NeuroplannerError("the grid atoms planner plans on a grid only")
        self.fast = NumpyAtomNet(net)
        self.domain = domain
        self.task: Task | None = None
        self._goal = np.zeros(0, np.int64)

    @property
    def name(self) -> str:
        return "atoms"

    def reset(self, task: Task) -> None:
        """Start an episode of ``task``: its goal cells are kept."""
        check_task(self.domain, task)
        self.task = task
        self._goal = np.array([cell(p, self.domain.grid) for p in task.goal], np.int64)

    def act(self, obs: State | Mapping[str, Any]) -> Action:
        """The best applicable action (or Done) for the current state."""
        if self.task is None:
            raise NeuroplannerError("call reset(task) before act(observation)")
        state = read_state(self.domain, self.task, obs)
        pos, held = cells_of(state, self.domain.grid)
        return decide(self.fast, self.domain.grid, pos, held, self._goal)


def load_atoms_grid_policy(path: Path | str, grid: int = 10) -> AtomsGridPolicy:
    """The policy of a saved grid atoms model for a ``grid`` x ``grid`` table."""
    net, _ = load(path)
    return AtomsGridPolicy(net, Domain(grid))
