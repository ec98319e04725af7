import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env

import neuroplanner
from neuroplanner.world.domain import FailureModel, parse_script, swap_task
from neuroplanner.world.env import CubeSwap
from neuroplanner.world.expert import Expert


def test_check_env_passes() -> None:
    check_env(gym.make(neuroplanner.ENV_ID, render_mode="ansi").unwrapped, skip_render_check=False)
    check_env(gym.make(neuroplanner.ENV_ID, continuous=True).unwrapped)


def test_registered_and_renders() -> None:
    env = gym.make(neuroplanner.ENV_ID, render_mode="ansi")
    env.reset(seed=0)
    assert "gripper: empty" in env.render()
    env = gym.make(neuroplanner.ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.ndim == 3 and img.dtype == np.uint8


def _expert_rollout(env: CubeSwap, seed: int, failures: FailureModel | None = None) -> list:
    obs, _ = env.reset(seed=seed, options={"failures": failures} if failures else None)
    ex = Expert(env.domain)
    ex.reset(env.task)
    trace = [obs.copy()]
    while True:
        obs, r, term, trunc, info = env.step(ex.act(env.state))
        trace.append((obs.copy(), r, info["failed"]))
        if term or trunc:
            return trace


def test_same_seed_same_rollout() -> None:
    a = _expert_rollout(CubeSwap(p=0.4), seed=7)
    b = _expert_rollout(CubeSwap(p=0.4), seed=7)
    assert len(a) == len(b) and all(
        np.array_equal(x[0], y[0]) for x, y in zip(a[1:], b[1:], strict=True)
    )


def test_environment_decides_success_and_reports_failures() -> None:
    env = CubeSwap(p=0.0)
    trace = _expert_rollout(env, 1, FailureModel(0.0, script=parse_script("FF")))
    assert [t[2] for t in trace[1:3]] == [True, True]
    assert trace[-1][1] == 1.0  # Done in a solved state
    env.reset(seed=1)
    _, r, term, _, info = env.step(neuroplanner.world.domain.DONE)
    assert term and r == 0.0 and not info["solved"]


def test_temp_is_shown_at_reset_only_and_inapplicable_is_reported() -> None:
    env = CubeSwap()
    task = swap_task((1.0, 1.0), (2.0, 2.0), (3.0, 3.0))
    obs, _ = env.reset(seed=0, options={"task": task})
    assert tuple(obs[-2:]) == (3.0, 3.0)
    obs, *_, info = env.step(neuroplanner.world.domain.place(5, 5))
    assert tuple(obs[-2:]) == (-1.0, -1.0)
    assert "holding" in info["inapplicable"]


def test_budget_truncates() -> None:
    env = CubeSwap(max_steps=3)
    env.reset(seed=0)
    for _ in range(2):
        assert not env.step(neuroplanner.world.domain.pick(0))[3]
    assert env.step(neuroplanner.world.domain.pick(0))[3]
