"""What the rollout harness drives: the :class:`Policy` protocol and the planners behind it.

A policy decides for a batch of episodes at once: ``act(obs, rows)`` gets the observations of
the live episodes ``rows`` and returns one action each. The network, the expert oracle and the
classical replanner all meet it, so they run through the same harness on the same seeds.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.online.planner import Planner
from neuroplanner.world.domain import Action, Pos, State, swap_task
from neuroplanner.world.encoding import Encoding
from neuroplanner.world.expert import Expert


class Policy(Protocol):
    """Anything :func:`neuroplanner.evaluation.rollout.run_episodes` can drive."""

    @property
    def name(self) -> str:
        """The planner's name in tables."""
        ...

    @property
    def interventions(self) -> int:
        """How often a safety shield changed the policy's choice since :meth:`reset`."""
        ...

    def reset(self) -> None:
        """Start new episodes (every row)."""
        ...

    def act(self, obs: np.ndarray, rows: np.ndarray) -> list[Action]:
        """One action for each observation ``obs[i]`` of episode ``rows[i]``."""
        ...


class BatchPolicy:
    """Adapts a per-row decision function (expert, replanner) to the batched harness."""

    def __init__(
        self,
        name: str,
        decide: Callable[[int, State, Pos | None], Action],
        reset: Callable[[], None],
        encoding: Encoding,
    ) -> None:
        self.name, self._decide, self._reset, self.encoding = name, decide, reset, encoding
        self.interventions = 0  # nothing shields these planners

    def reset(self) -> None:
        self._reset()

    def act(self, obs: np.ndarray, rows: np.ndarray) -> list[Action]:
        out: list[Action] = []
        for r, o in zip(rows, obs, strict=True):
            state, temp = self.encoding.state_of(o)
            out.append(self._decide(int(r), state, temp))
        return out


class NetworkPolicy:
    """A trained :class:`Planner`, its decisions batched across the episodes."""

    def __init__(self, planner: Planner, name: str = "network") -> None:
        self.planner, self.name = planner, name

    def reset(self) -> None:
        self.planner.reset()

    @property
    def interventions(self) -> int:
        return self.planner.interventions

    def act(self, obs: np.ndarray, rows: np.ndarray) -> list[Action]:
        return [d.action for d in self.planner.act_batch(obs, rows)]


def expert_policy(encoding: Encoding) -> BatchPolicy:
    """The oracle: the expert, its task read off each episode's first observation."""
    experts: dict[int, Expert] = {}

    def decide(row: int, state: State, temp: Pos | None) -> Action:
        if row not in experts:
            experts[row] = Expert(encoding.domain)
            a0, b0 = state.positions[0], state.positions[1]
            if a0 is None or b0 is None or temp is None:
                raise NeuroplannerError("the expert needs a first observation with both cubes down")
            experts[row].reset(swap_task(a0, b0, temp))
        return experts[row].act(state)

    return BatchPolicy("expert", decide, experts.clear, encoding)
