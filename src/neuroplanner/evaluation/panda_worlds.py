"""The swap worlds a rollout can run in: the abstract grid and the simulated Panda's variants
(needs pybullet), by name. The harness (``closed_loop``) and the Panda tables (``panda``) build
their envs here."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym

from neuroplanner.errors import NeuroplannerError

WORLDS: dict[str, dict[str, Any]] = {
    "grid": {},  # the abstract world (CubeSwap)
    "panda": {"panda": {}},
    "panda-notidy": {"panda": {"tidy": False}},
    "panda-obstacles": {"panda": {"obstacles": 2, "obstacle_on_temp": True}, "feedback": True},
    "panda-obstacles-nofeedback": {"panda": {"obstacles": 2, "obstacle_on_temp": True}},
}
"""World name -> how to build it: ``panda`` holds :class:`PandaSwap` keyword arguments,
``feedback`` wraps it in :class:`FeedbackTemp` (the motion planner re-chooses the buffer)."""


def world_factory(name: str, made: list[gym.Env] | None = None) -> Callable[[int], gym.Env] | None:
    """``make_env(budget)`` for :func:`~neuroplanner.evaluation.rollout.run_episodes`, or
    ``None`` for the abstract grid; every env it builds is appended to ``made``."""
    if name not in WORLDS:
        raise NeuroplannerError(f"unknown world {name!r}: use one of {', '.join(WORLDS)}")
    spec = WORLDS[name]
    if "panda" not in spec:
        return None
    from neuroplanner.world.panda import require_pybullet

    require_pybullet()
    from neuroplanner.world.panda.env import FeedbackTemp, PandaSwap

    def make(budget: int) -> gym.Env:
        env: gym.Env = PandaSwap(max_steps=budget, **spec["panda"])
        if spec.get("feedback"):
            env = FeedbackTemp(env)  # type: ignore[arg-type]
        if made is not None:
            made.append(env)
        return env

    return make
