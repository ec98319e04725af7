"""Size-independent RL spaces for the grid worlds: the same spaces for every cube count (no torch).

:func:`~neuroplanner.world.wrappers.rl_ready` numbers actions and planes by cube, so its spaces
(and any network over them) are made for one N. These wrappers number everything by cell:

- :class:`CellActions`: ``Discrete(2 G*G + 1)``: ``Pick`` the cube on cell ``c`` (``c < G*G``),
  ``Place`` on cell ``c`` (at ``G*G + c``), ``Done`` last; :meth:`CellActions.action_masks`
  says which are applicable (an occupied cell with the hand empty, a free cell with a cube
  held, ``Done`` always).
- :class:`CellObservation`: a ``Box(0, 1)`` of :data:`CHANNELS` planes of ``G*G`` cells
  (channel-major), each a fact about one cell or a one-hop relation of the cube on it (is its
  goal free?), plus two facts broadcast to every cell (hand empty; the held cube's goal is
  taken). Nothing in it names a cube, so a network shared by the cells (``networks.cells.
  RelCellNet``) runs as is at any N and, with its pooling, on any grid.

:func:`rl_cells` composes them with the time limit and the same potential-based shaping as
``rl_ready``; every cube count on one grid has the same spaces, so one vector env can mix them.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import DONE, Action, Domain, State, Task, pick, place
from neuroplanner.world.wrappers import MaskedActions, PotentialShaping, _now, _world

CHANNELS = (
    "occupied",  # a cube stands here
    "on_goal",  # the cube here is on its goal
    "goal_free",  # the cube here is misplaced and its goal cell is free
    "goal_taken",  # the cube here is misplaced and another cube stands on its goal
    "wanted",  # the goal of a misplaced (or held) cube
    "buffer",  # the task's buffer (the swap's temporary cell)
    "held_goal",  # the held cube's goal
    "hand_empty",  # broadcast: nothing is held
    "held_goal_taken",  # broadcast: a cube is held and another stands on its goal
)


def cell_planes(domain: Domain, task: Task, state: State) -> np.ndarray:
    """The :class:`CellObservation` of ``state`` in ``task``: (len(CHANNELS) * G*G,) float32."""
    g = domain.grid
    out = np.zeros((len(CHANNELS), g * g), dtype=np.float32)

    def cell(p: Any) -> int:
        return int(p[0]) * g + int(p[1])

    on = {cell(p): i for i, p in enumerate(state.positions) if p is not None}
    for c, i in on.items():
        goal = cell(task.goal[i])
        out[0, c] = 1.0
        if goal == c:
            out[1, c] = 1.0
        else:
            out[2 if goal not in on else 3, c] = 1.0
            out[4, goal] = 1.0
    out[5, cell(task.temp)] = 1.0
    if state.held is None:
        out[7] = 1.0
    else:
        goal = cell(task.goal[state.held])
        out[4, goal] = out[6, goal] = 1.0
        if goal in on:
            out[8] = 1.0
    return out.reshape(-1)


class CellActions(MaskedActions, gym.utils.RecordConstructorArgs):
    """``Discrete(2 G*G + 1)``: Pick on cell ``c``, Place on cell ``c`` at ``G*G + c``, Done
    last; ``info["action_mask"]`` and :meth:`action_masks` give the applicable ones. An
    inapplicable index is sent as an inapplicable primitive (a step that changes nothing)."""

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)
        self.domain, self.n_cubes = _world(env)
        self.g2 = self.domain.grid**2
        self.n_actions = 2 * self.g2 + 1
        self.action_space = spaces.Discrete(self.n_actions)

    def action(self, a: Any) -> Action:
        """The world's :class:`Action` for cell action ``a``."""
        if isinstance(a, np.ndarray) and a.shape in ((), (1,)) and a.dtype.kind in "iu":
            a = a.reshape(()).item()
        if isinstance(a, bool | np.bool_) or not isinstance(a, int | np.integer):
            raise NeuroplannerError(f"a cell action is an integer, got {a!r}")
        a, g = int(a), self.domain.grid
        if not 0 <= a < self.n_actions:
            raise NeuroplannerError(f"cell action {a} out of range 0..{self.n_actions - 1}")
        if a == self.n_actions - 1:
            return DONE
        c = a % self.g2
        if a >= self.g2:
            return place(float(c // g), float(c % g))
        state, _ = _now(self)
        if state.held is not None:
            return pick(state.held)  # inapplicable: the hand is full
        for i, p in enumerate(state.positions):
            if p is not None and int(p[0]) * g + int(p[1]) == c:
                return pick(i)
        return place(float(c // g), float(c % g))  # inapplicable: nothing held, no cube here

    def index(self, action: Action) -> int:
        """The cell index of a world :class:`Action` in the current state."""
        g = self.domain.grid
        if action.cube is not None:
            state, _ = _now(self)
            p = state.positions[action.cube]
            if p is None:
                raise NeuroplannerError(f"cube {action.cube} is not on the table")
            return int(p[0]) * g + int(p[1])
        if action.target is not None:
            return self.g2 + int(action.target[0]) * g + int(action.target[1])
        return self.n_actions - 1

    def action_masks(self) -> np.ndarray:
        """(2 G*G + 1,) bool: which actions are applicable now (Done always)."""
        state, _ = _now(self)
        g = self.domain.grid
        occupied = np.zeros(self.g2, dtype=bool)
        for p in state.positions:
            if p is not None:
                occupied[int(p[0]) * g + int(p[1])] = True
        mask = np.zeros(self.n_actions, dtype=bool)
        mask[-1] = True
        if state.held is None:
            mask[: self.g2] = occupied
        else:
            mask[self.g2 : -1] = ~occupied
        return mask


class CellObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """:func:`cell_planes` as a flat ``Box(0, 1)``, the same for every cube count."""

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.ObservationWrapper.__init__(self, env)
        self.domain, _ = _world(env)
        size = len(CHANNELS) * self.domain.grid**2
        self.observation_space = spaces.Box(0.0, 1.0, (size,), np.float32)

    def observation(self, observation: Any) -> np.ndarray:
        state, task = _now(self)
        return cell_planes(self.domain, task, state)


def rl_cells(env: gym.Env, shaping: str | None = None, gamma: float = 0.99) -> gym.Env:
    """``env`` with cell actions, the cell observation and, if ``shaping`` names a potential,
    :class:`~neuroplanner.world.wrappers.PotentialShaping`; ``spec.max_episode_steps`` is the
    world's own budget, as with ``rl_ready``."""
    _world(env)
    budget = int(env.unwrapped.max_steps)  # type: ignore[attr-defined]
    if env.spec is None or env.spec.max_episode_steps != budget:
        env = gym.wrappers.TimeLimit(env, budget)
    out: gym.Env = CellObservation(CellActions(env))
    if shaping is not None:
        out = PotentialShaping(out, shaping, gamma)
    return out
