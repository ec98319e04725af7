"""Wrappers that make the grid worlds trainable by off-the-shelf RL libraries (no torch).

The worlds' own spaces are faithful to the thesis (a ``Dict`` action of primitive and
arguments; the task observed at reset only), which Stable-Baselines3 and cleanrl do not take.
Three small wrappers, composable and each optional, give what they take::

    env = rl_ready(gym.make("neuroplanner/CubeSwap-v0", p=0.2), shaping="cost")
    # or: gym.make_vec(ENV_ID, num_envs=8, wrappers=[rl_ready])

- :class:`FlatActions`: one ``Discrete(N + G*G + 1)`` action, ``Pick(i)`` for ``i < N``, then
  ``Place`` on cell ``x * G + y``, then ``Done``; ``info["action_mask"]`` and
  :meth:`FlatActions.action_masks` (what sb3-contrib's ``MaskablePPO`` calls) say which
  actions are applicable now.
- :class:`TaskObservation`: a flat ``Box`` in [0, 1] that carries the task at every step, so a
  memoryless policy can solve it: per cube a one-hot plane of its cell (zeros while held), a
  one-hot of the held cube (slot N = hand empty), per cube a plane of its goal, a plane of the
  buffer (the swap's temporary cell), then the occupied cells and the held cube's goal (both
  read off the rest: nothing a planner computes).
- :class:`PotentialShaping`: adds ``F = gamma * phi(s') - phi(s)`` to the reward, with
  ``phi(terminal) = 0`` (Ng, Harada and Russell, 1999: that keeps the optimal policy). Two
  potentials, both in [0, 1] and 1 exactly on a solved table: ``"cost"``
  (``1 - c / (3 N)``, ``c`` the optimal expert's primitives to go, at most ``3 N``) and ``"goals"``
  (the share of cubes on their goal). The sign matters to PPO, not to the optimum: with
  ``phi >= 0`` a step that changes nothing pays ``(gamma - 1) phi <= 0`` and ``Done`` on an
  unsolved table pays ``-phi <= 0`` (it gives back the progress), so neither stalling nor
  quitting is a local optimum. (Measured: with ``phi = -c / (2 N + 2) <= 0`` a stall paid
  ``+(1 - gamma) |phi|`` per step and PPO learned to stall until the time limit; with that
  potential and ``phi(terminal) = 0``, ``Done`` at the start paid ``+1`` and PPO learned to
  quit.) Pass the learner's ``gamma``.

Both grid worlds already give ``info["is_success"]`` (a bool at every step, True on ``Done`` in
a solved state), which SB3's ``Monitor`` logs as the success rate.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import DONE, Action, Domain, State, Task, pick, place
from neuroplanner.world.rearrange import at_goal, optimal_cost

POTENTIALS = ("goals", "cost")


def _world(env: gym.Env) -> tuple[Domain, int]:
    """The grid world's domain and cube count under any wrappers (a clear error otherwise)."""
    inner = env.unwrapped
    domain = getattr(inner, "domain", None)
    if not isinstance(domain, Domain):
        raise NeuroplannerError(
            f"{type(inner).__name__} is not a neuroplanner world: wrap CubeSwap-v0 or Rearrange-v0"
        )
    if domain.continuous:
        raise NeuroplannerError(
            "the RL wrappers need the grid (continuous=False): a continuous place target has "
            "no finite set of cells to flatten"
        )
    n = getattr(inner, "n_cubes", None) or inner.encoding.n_cubes  # type: ignore[attr-defined]
    return domain, int(n)


def _now(env: gym.Env) -> tuple[State, Task]:
    inner = env.unwrapped
    task = inner.task  # type: ignore[attr-defined]
    if task is None:
        raise NeuroplannerError("call reset() before step()")
    return inner.state, task  # type: ignore[attr-defined]


class MaskedActions(gym.Wrapper):
    """An index action space over a world's primitives: a subclass gives :meth:`action` (an
    index to the world's :class:`Action`) and :meth:`action_masks` (the applicable indices);
    this adds the mask to every ``info`` (``info["action_mask"]``, what maskable RL reads)."""

    def action(self, a: Any) -> Action:
        raise NotImplementedError

    def action_masks(self) -> np.ndarray:
        raise NotImplementedError

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        return obs, {**info, "action_mask": self.action_masks()}

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, r, term, trunc, info = self.env.step(self.action(action))
        return obs, r, term, trunc, {**info, "action_mask": self.action_masks()}


class FlatActions(MaskedActions, gym.utils.RecordConstructorArgs):
    """``Discrete(N + G*G + 1)`` actions: ``Pick(i)``, ``Place(x, y)`` at ``N + x*G + y``,
    ``Done`` last; the applicable ones in ``info["action_mask"]`` and :meth:`action_masks`."""

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)
        self.domain, self.n_cubes = _world(env)
        g = self.domain.grid
        self.n_actions = self.n_cubes + g * g + 1
        self.action_space = spaces.Discrete(self.n_actions)

    def action(self, a: Any) -> Action:
        """The world's :class:`Action` for flat action ``a``."""
        if isinstance(a, bool | np.bool_) or not isinstance(a, int | np.integer):
            if not (isinstance(a, np.ndarray) and a.shape in ((), (1,)) and a.dtype.kind in "iu"):
                raise NeuroplannerError(f"a flat action is an integer, got {a!r}")
            a = a.reshape(()).item()
        a = int(a)
        n, g = self.n_cubes, self.domain.grid
        if not 0 <= a < self.n_actions:
            raise NeuroplannerError(f"flat action {a} out of range 0..{self.n_actions - 1}")
        if a < n:
            return pick(a)
        if a == self.n_actions - 1:
            return DONE
        c = a - n
        return place(float(c // g), float(c % g))

    def index(self, action: Action) -> int:
        """The flat index of a world :class:`Action` (the inverse of :meth:`action`)."""
        if action.cube is not None:
            return int(action.cube)
        if action.target is not None:
            x, y = action.target
            return self.n_cubes + int(x) * self.domain.grid + int(y)
        return self.n_actions - 1

    def action_masks(self) -> np.ndarray:
        """(n_actions,) bool: which actions are applicable in the current state (Done always)."""
        state, _ = _now(self)
        n, g = self.n_cubes, self.domain.grid
        mask = np.zeros(self.n_actions, dtype=bool)
        mask[-1] = True
        if state.held is None:
            mask[:n] = [p is not None for p in state.positions]
        else:
            free = np.ones((g, g), dtype=bool)
            for p in state.positions:
                if p is not None:
                    free[int(p[0]), int(p[1])] = False
            mask[n:-1] = free.reshape(-1)
        return mask


class TaskObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """A flat ``Box`` observation in [0, 1] with the task at every step (see the module)."""

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.ObservationWrapper.__init__(self, env)
        self.domain, self.n_cubes = _world(env)
        self.size = n_planes(self.n_cubes, self.domain.grid)
        self.observation_space = spaces.Box(0.0, 1.0, (self.size,), np.float32)

    def observation(self, observation: Any) -> np.ndarray:
        state, task = _now(self)
        return planes(self.domain, task, state)


def n_planes(n_cubes: int, grid: int) -> int:
    """The length of :func:`planes`: ``2 N + 3`` planes of ``G * G`` cells, ``N + 1`` held."""
    return (2 * n_cubes + 3) * grid * grid + n_cubes + 1


def planes(domain: Domain, task: Task, state: State) -> np.ndarray:
    """The :class:`TaskObservation` vector of ``state`` in ``task`` (float32): per cube a
    plane of its cell (zeros while held), the held cube one-hot (slot N: hand empty), per cube
    a plane of its goal, the buffer's plane; then two planes read off those, so that a small
    network need not learn to compute them: every occupied cell, and the held cube's goal."""
    g, n = domain.grid, task.n_cubes
    g2 = g * g
    out = np.zeros(n_planes(n, g), dtype=np.float32)
    held = n * g2
    goals = held + n + 1
    occupied = goals + (n + 1) * g2
    for i, p in enumerate(state.positions):
        if p is not None:
            c = int(p[0]) * g + int(p[1])
            out[i * g2 + c] = out[occupied + c] = 1.0
    out[held + (n if state.held is None else state.held)] = 1.0
    for i, q in enumerate(task.goal):
        out[goals + i * g2 + int(q[0]) * g + int(q[1])] = 1.0
    out[goals + n * g2 + int(task.temp[0]) * g + int(task.temp[1])] = 1.0
    if state.held is not None:
        q = task.goal[state.held]
        out[occupied + g2 + int(q[0]) * g + int(q[1])] = 1.0
    return out


def potential(domain: Domain, task: Task, state: State, kind: str) -> float:
    """``phi(state)`` in [0, 1], 1 exactly when solved: ``"goals"``, the share of cubes on
    their goal; ``"cost"``, ``1 - c / (3 N)`` with ``c`` the optimal primitives to go. ``3 N``
    bounds ``c`` (two per misplaced cube, two per cycle of two or more, three for a held cube
    whose goal is taken), so nothing is clipped; at N = 2 it is the ``2 N + 2`` used before."""
    n = task.n_cubes
    if kind == "goals":
        return sum(at_goal(domain, task, state, i) for i in range(n)) / n
    if kind == "cost":
        return max(0.0, 1.0 - optimal_cost(domain, task, state) / (3 * n))
    raise NeuroplannerError(f"unknown potential {kind!r}: use one of {list(POTENTIALS)}")


class PotentialShaping(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Reward plus ``gamma * phi(s') - phi(s)``, ``phi(s') = 0`` when the step terminates (see
    the module); the world's own reward stays in ``info["reward_env"]``. A truncated step keeps
    ``phi(s')``: the episode was cut, not ended, and the learner bootstraps from ``s'``."""

    def __init__(self, env: gym.Env, potential: str = "cost", gamma: float = 0.99) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, potential=potential, gamma=gamma)
        gym.Wrapper.__init__(self, env)
        if potential not in POTENTIALS:
            raise NeuroplannerError(f"unknown potential {potential!r}: use one of {POTENTIALS}")
        if isinstance(gamma, bool) or not isinstance(gamma, float | int) or not 0 < gamma <= 1:
            raise NeuroplannerError(f"gamma must be a number in (0, 1], got {gamma!r}")
        self.domain, _ = _world(env)
        self.kind, self.gamma = potential, float(gamma)
        self._phi = 0.0

    def _potential(self) -> float:
        state, task = _now(self)
        return potential(self.domain, task, state, self.kind)

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._phi = self._potential()
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, r, term, trunc, info = self.env.step(action)
        phi = 0.0 if term else self._potential()
        shaped = float(r) + self.gamma * phi - self._phi
        self._phi = phi
        return obs, shaped, term, trunc, {**info, "reward_env": float(r)}


def rl_ready(env: gym.Env, shaping: str | None = None, gamma: float = 0.99) -> gym.Env:
    """``env`` with flat actions, the task in every observation and, if ``shaping`` names a
    potential, potential-based shaping: what SB3's ``PPO("MlpPolicy", env)`` takes as is.
    ``spec.max_episode_steps`` is then the world's own step budget (the rearrangement's,
    ``20 N + 100``, depends on ``cubes``, so its registration cannot carry it)."""
    _world(env)
    budget = int(env.unwrapped.max_steps)  # type: ignore[attr-defined]
    if env.spec is None or env.spec.max_episode_steps != budget:
        env = gym.wrappers.TimeLimit(env, budget)  # the same budget, now in the spec
    out: gym.Env = TaskObservation(FlatActions(env))
    if shaping is not None:
        out = PotentialShaping(out, shaping, gamma)
    return out
