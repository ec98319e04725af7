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


def _plain_episode_states(cfg, task, rng, choose):  # type: ignore[no-untyped-def]
    """The loop the stacking recipe's episodes ran before the harness ran them."""
    from neuroplanner.training.stacking_tasks import step_with_failures
    from neuroplanner.world.stacking.state import is_goal

    p = float(rng.choice(cfg.p_fail))
    q = cfg.q_disturb if p > 0 else 0.0
    s, out = task.init, []
    for _ in range(cfg.max_steps_factor * task.init.n + 20):
        out.append(s)
        if is_goal(task, s):
            break
        a = choose(task, s)
        if a.op == Op.DONE:
            break
        s = step_with_failures(s, a, p, q, rng)
    return out


def test_recipe_episodes_are_the_plain_loops_with_the_same_draws() -> None:
    """The stacking recipe's episodes through the harness visit the states the plain loop
    with ``step_with_failures`` visited, and leave the trainer's stream where it left it:
    the expert, a chooser that says Done early and one that wanders (the step cap), under
    heavy failures and disturbances (blocks on the table drawing the table: idle moves)."""
    from dataclasses import replace

    from neuroplanner.training.stacking import StackTrainConfig, _draw_task, _episode_states
    from neuroplanner.world.stacking.expert import expert_action
    from neuroplanner.world.stacking.state import applicable_actions

    cfg = replace(StackTrainConfig(max_blocks=7), p_fail=(0.0, 0.3, 0.6), q_disturb=0.5)

    def early(task: StackTask, s: StackState) -> StackAction:
        a = expert_action(task, s)
        return StackAction(Op.DONE) if sum(s.below) % 5 == 0 else a

    def wander(task: StackTask, s: StackState) -> StackAction:
        acts = [a for a in applicable_actions(s) if a.op != Op.DONE]
        return acts[sum(s.below) % len(acts)]

    for choose in (expert_action, early, wander):
        a, b = np.random.default_rng(9), np.random.default_rng(9)
        for _ in range(15):
            task = _draw_task(cfg, a)
            assert task == _draw_task(cfg, b)
            assert _episode_states(cfg, task, a, choose) == _plain_episode_states(
                cfg, task, b, choose
            )
        assert a.random() == b.random()
