"""The swap world's batched policies (the :class:`~neuroplanner.world.policy.BatchPolicy`
face of the one contract): the trained planner, the expert oracle and any per-row decision
function (the pyperplan replanner) batched across episodes, so they run through the same
harness on the same seeds.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.online.planner import Planner
from neuroplanner.world.domain import Action, Pos, State, Task, swap_task
from neuroplanner.world.encoding import Encoding
from neuroplanner.world.expert import Expert
from neuroplanner.world.policy import BatchPolicy

SwapPolicy = BatchPolicy[Sequence[Task | None], np.ndarray, list[Action]]
"""What :func:`neuroplanner.evaluation.closed_loop.run_episodes` drives: the tasks of the batch
(None where a world does not say), then the compact observations of the live rows."""


class PerRow:
    """Adapts a per-row decision function (expert, replanner) to the batched harness."""

    def __init__(
        self,
        name: str,
        decide: Callable[[int, State, Pos | None], Action],
        reset: Callable[[], None],
        encoding: Encoding,
    ) -> None:
        self.name, self._decide, self._reset, self.encoding = name, decide, reset, encoding

    def reset_batch(self, tasks: Sequence[Task | None]) -> None:
        self._reset()

    def act_batch(self, obs: np.ndarray, rows: np.ndarray) -> list[Action]:
        out: list[Action] = []
        for r, o in zip(rows, obs, strict=True):
            state, temp = self.encoding.state_of(o)
            out.append(self._decide(int(r), state, temp))
        return out


class NetworkPolicy:
    """A trained :class:`Planner`, its decisions batched across the episodes."""

    def __init__(self, planner: Planner, name: str = "network") -> None:
        self.planner, self.name = planner, name

    def reset_batch(self, tasks: Sequence[Task | None]) -> None:
        self.planner.reset()

    @property
    def interventions(self) -> int:
        """How often the planner's shield changed its choice since the reset."""
        return self.planner.interventions

    def act_batch(self, obs: np.ndarray, rows: np.ndarray) -> list[Action]:
        return [d.action for d in self.planner.act_batch(obs, rows)]


def expert_policy(encoding: Encoding) -> PerRow:
    """The oracle: the expert, its task read off each episode's first observation (what the
    world shows its planner; the Panda's perceived cells included)."""
    experts: dict[int, Expert] = {}

    def decide(row: int, state: State, temp: Pos | None) -> Action:
        if row not in experts:
            experts[row] = Expert(encoding.domain)
            a0, b0 = state.positions[0], state.positions[1]
            if a0 is None or b0 is None or temp is None:
                raise NeuroplannerError("the expert needs a first observation with both cubes down")
            experts[row].reset(swap_task(a0, b0, temp))
        return experts[row].act(state)

    return PerRow("expert", decide, experts.clear, encoding)
