"""What a collector's rows need to run through the harness's vector loop.

A data collector (the rearrangement's DAgger recipe, ``training.recipe.rollout``) runs many
given episodes at once: each row its own task, failure probability, step budget and random
stream, its cube count its own, and its policy deciding from the world's state. Gymnasium's
``SyncVectorEnv`` (the harness's :class:`~neuroplanner.world.harness.EnvRows`) gives every row
the same reset options and batches the rows' observations by one space; three small wrappers
make a row of such a collector a row of it:

- :class:`Preset`: the row's own reset options (its task, ``p``, ``rng``), fixed when the
  row is made, under whatever the caller's reset passes.
- :class:`AsObjects`: the observation is the world's state object (``env.unwrapped.state``),
  the action one of its action objects, both in :class:`Objects`, a space of Python objects
  that Gymnasium's vector utilities batch as a numpy object array, one entry per row
  (registered below, as Gymnasium asks of a custom space), so rows of different cube counts
  sit in one vector env.
- :class:`EndOnInapplicable`: an inapplicable action ends the episode (``terminated``), as the
  recipe's episodes always ended; the world itself reports it and goes on.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector.utils import batch_space, concatenate, create_empty_array


class Objects(gym.Space[Any]):
    """Observations that are Python objects of ``kind`` (a world's ``State``), not arrays."""

    def __init__(self, kind: type) -> None:
        super().__init__()
        self.kind = kind

    def contains(self, x: Any) -> bool:
        return isinstance(x, self.kind)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Objects) and other.kind is self.kind

    def __hash__(self) -> int:
        return hash((Objects, self.kind))


@batch_space.register(Objects)
def _batch_objects(space: Objects, n: int = 1) -> Objects:
    return Objects(space.kind)


@create_empty_array.register(Objects)
def _empty_objects(space: Objects, n: int = 1, fn: Any = np.zeros) -> np.ndarray:
    return np.empty(n, dtype=object)


@concatenate.register(Objects)
def _concatenate_objects(space: Objects, items: Iterable[Any], out: np.ndarray) -> np.ndarray:
    rows = list(items)
    batch = np.empty(len(rows), dtype=object)
    batch[:] = rows
    return batch


class Preset(gym.Wrapper[Any, Any, Any, Any]):
    """Every reset of ``env`` with ``options`` (the caller's reset options win on a key)."""

    def __init__(self, env: gym.Env, options: Mapping[str, Any]) -> None:
        super().__init__(env)
        self.preset = dict(options)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        return self.env.reset(seed=seed, options={**self.preset, **(options or {})})


class AsObjects(gym.ObservationWrapper[Any, Any, Any]):
    """The world's own objects in and out: the observation is its state object
    (``env.unwrapped.state``, of type ``state``), the action one of its action objects (of
    type ``action``, as its ``step`` accepts them), both in :class:`Objects` spaces."""

    def __init__(self, env: gym.Env, state: type, action: type) -> None:
        super().__init__(env)
        self.observation_space = Objects(state)
        self.action_space = Objects(action)

    def observation(self, observation: Any) -> Any:
        return self.env.unwrapped.state  # type: ignore[attr-defined]


class EndOnInapplicable(gym.Wrapper[Any, Any, Any, Any]):
    """An inapplicable action (``info["inapplicable"]`` set) ends the episode."""

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, reward, term, trunc, info = self.env.step(action)
        return obs, reward, term or info.get("inapplicable") is not None, trunc, info
