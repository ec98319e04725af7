"""The curriculum by success (training/rl_curriculum.py): sub-envs that resize, and the switch."""

from __future__ import annotations

import warnings
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import neuroplanner  # noqa: F401  (registers the envs)
from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.cell_wrappers import CHANNELS, rl_cells
from neuroplanner.world.rearrange_env import ENV_ID as REARRANGE

pytest.importorskip("stable_baselines3")
from neuroplanner.training.rl_curriculum import (
    Resizable,
    SuccessCurriculum,
    first_sizes,
    parse_stages,
)


def make(n: int, grid: int = 5, max_steps: int = 40) -> gym.Env:  # type: ignore[type-arg]
    return rl_cells(gym.make(REARRANGE, cubes=n, grid=grid, p=0.2, max_steps=max_steps), "cost")


def test_resizable_changes_size_at_the_next_reset_only() -> None:
    env = Resizable(make, 1)
    env.reset(seed=0)
    env.resize(3, seed=7)
    assert env.unwrapped.n_cubes == 1  # the episode in flight keeps its table
    env.step(int(np.flatnonzero(env.get_wrapper_attr("action_masks")())[0]))
    obs, _ = env.reset()
    assert env.unwrapped.n_cubes == 3 and env.cubes == 3
    fresh, _ = make(3).reset(seed=7)  # the first table at the new size is seeded as asked
    np.testing.assert_array_equal(obs, fresh)
    obs2, _ = env.reset(seed=1)  # later resets are the env's own
    np.testing.assert_array_equal(obs2, make(3).reset(seed=1)[0])


def test_resizable_refuses_sizes_with_other_spaces() -> None:
    env = Resizable(lambda n: make(n, grid=5 if n < 3 else 6), 2)
    env.resize(3, seed=0)
    with pytest.raises(NeuroplannerError, match="size-independent"):
        env.reset()


def _feed(cb: SuccessCurriculum, successes: list[bool], steps: int) -> None:
    """One vector step in which each sub-env finishes an episode with the given outcome."""
    cb.model = SimpleNamespace(num_timesteps=steps)  # type: ignore[assignment]
    infos: list[dict[str, Any]] = [{"is_success": s} for s in successes]
    cb.locals = {"dones": np.ones(len(successes), bool), "infos": infos}
    cb.on_step()


def test_curriculum_switches_when_the_rollouts_pass_the_threshold() -> None:
    envs = [Resizable(make, 1) for _ in range(2)]
    stages = parse_stages("1:0.75,2:1.0")
    assert first_sizes(stages, [3, 4]) == [1, 1]
    cb = SuccessCurriculum(envs, stages, [3, 4], seed=5, window=4)
    _feed(cb, [True, False], 16)  # 1 of 2: the window is not full yet
    assert cb.stage == 0 and all(e.pending is None for e in envs)
    _feed(cb, [True, False], 32)  # 2 of 4 = 0.5 < 0.75
    assert cb.stage == 0
    _feed(cb, [True, True], 48)  # 3 of the last 4 = 0.75: stage 1, every sub-env at N 2
    assert cb.stage == 1 and [e.pending for e in envs] == [(2, 100_040), (2, 100_041)]
    assert cb.events == [{"stage": 1, "steps": 48, "rollout_success": 0.75, "sizes": [2, 2]}]
    _feed(cb, [True, True], 64)  # the window starts again with the stage: not full
    assert cb.stage == 1
    _feed(cb, [True, True], 80)  # 4 of 4: the final mix
    assert cb.stage == 2 and [e.pending for e in envs] == [(3, 200_040), (4, 200_041)]
    for e in envs:
        e.reset()
    assert [e.unwrapped.n_cubes for e in envs] == [3, 4]
    _feed(cb, [False, False], 96)  # after the last stage nothing changes
    assert cb.stage == 2 and len(cb.events) == 2


@pytest.mark.parametrize("bad", ["2", "2:x", "0:0.5", "2:0", "2:1.5", "2:0.8,"])
def test_bad_stages_are_one_clear_error(bad: str) -> None:
    with pytest.raises(NeuroplannerError, match="--curriculum"):
        parse_stages(bad)


def test_ppo_with_the_curriculum_trains_on_the_new_size() -> None:
    """A real (tiny) PPO run: N 1 on a 3x3 grid is solved by chance, so the threshold is met,
    and the sub-envs then play the final sizes; the same seed gives the same switch."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from neuroplanner.networks.cells import relcell_policy

    def run() -> tuple[list[dict[str, Any]], list[int]]:
        envs = [Resizable(lambda n: make(n, grid=3, max_steps=30), 1) for _ in range(2)]
        venv = DummyVecEnv([lambda e=e: Monitor(e) for e in envs])
        venv.seed(0)
        cb = SuccessCurriculum(envs, [(1, 0.1)], [2, 2], seed=0, window=5)
        policy = relcell_policy(PPO.policy_aliases["MlpPolicy"], 3, len(CHANNELS))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model = PPO(policy, venv, n_steps=64, batch_size=64, n_epochs=1, seed=0)
            model.learn(512, callback=cb)
        return cb.events, [e.unwrapped.n_cubes for e in envs]

    events, sizes = run()
    assert len(events) == 1 and events[0]["rollout_success"] >= 0.1
    assert sizes == [2, 2]
    assert run() == (events, sizes)
