"""The stacking world as a Gymnasium environment: spaces, failures, closed loop."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env

import neuroplanner  # noqa: F401  (registers the environments)
from neuroplanner.world.harness import run_episode
from neuroplanner.world.stacking.env import ExpertPolicy, StackEnv, state_of
from neuroplanner.world.stacking.generate import random_task
from neuroplanner.world.stacking.state import (
    TABLE,
    Op,
    StackAction,
    StackState,
    StackTask,
    block_names,
    goal_atoms,
)


def test_registered_env_passes_the_checker() -> None:
    env = gym.make("neuroplanner/Stack-v0", n=5, p=0.2, q=0.05)
    check_env(env.unwrapped, skip_render_check=True)


def test_observation_carries_state_and_goal_atoms() -> None:
    env = StackEnv(n=6)
    obs, _ = env.reset(seed=1)
    assert state_of(obs) == env.state
    n_goal = len(goal_atoms(env.task))
    assert (obs["goal"][:n_goal, 0] >= 0).all() and (obs["goal"][n_goal:] == -1).all()
    obs2, *_ = env.step((Op.DONE, 0, 6))
    assert (obs2["goal"] == obs["goal"]).all()


def test_failed_stack_drops_the_block_on_the_table_and_failed_pickup_keeps_it() -> None:
    init = StackState((TABLE, TABLE, TABLE))
    task = StackTask(block_names(3), init, (1, 2, TABLE))
    env = StackEnv(task=task, p=0.999999)
    env.reset(seed=0)
    env.step(StackAction(Op.PICKUP, 0))
    assert env.state == init
    env.p = 0.0
    env.step(StackAction(Op.PICKUP, 0))
    env.p = 0.999999
    _, _, _, _, info = env.step(StackAction(Op.STACK, 0, 1))
    assert env.state == init and info["failures"] == 2


def test_inapplicable_action_changes_nothing_and_is_counted() -> None:
    env = StackEnv(n=4)
    env.reset(seed=3)
    before = env.state
    _, _, _, _, info = env.step(StackAction(Op.PUTDOWN, 0))
    assert env.state == before and info["infeasible"] == 1


def test_expert_closes_the_loop_under_failures_and_disturbances() -> None:
    rng = np.random.default_rng(0)
    for seed in range(5):
        task = random_task(8, rng)
        ep = run_episode(StackEnv(task=task, p=0.45, q=0.05), ExpertPolicy(), seed)
        assert ep.success and ep.extras["infeasible"] == 0


def test_same_seed_same_episode() -> None:
    task = random_task(7, np.random.default_rng(1))
    a = run_episode(StackEnv(task=task, p=0.3, q=0.1), ExpertPolicy(), 42)
    b = run_episode(StackEnv(task=task, p=0.3, q=0.1), ExpertPolicy(), 42)
    assert a == b
