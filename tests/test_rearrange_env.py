"""``neuroplanner/Rearrange-v0``: the Gymnasium contract, the task at reset only, determinism."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import neuroplanner  # noqa: F401 - registers the environments
from neuroplanner.errors import NeuroplannerError
from neuroplanner.online.loop import run_episode
from neuroplanner.world import rearrange as R
from neuroplanner.world.domain import DONE, Domain, FailureModel, State, Task, pick, place
from neuroplanner.world.rearrange_env import (
    ENV_ID,
    ExpertPolicy,
    RearrangeEnv,
    observation,
    state_of,
    task_of,
)


@pytest.mark.parametrize("continuous", [False, True])
def test_passes_gymnasium_check_env(continuous: bool) -> None:
    check_env(
        RearrangeEnv(cubes=5, grid=6, p=0.2, q=0.05, continuous=continuous), skip_render_check=True
    )


def test_registered_with_size_failures_and_disturbances_as_kwargs() -> None:
    env = gym.make(ENV_ID, cubes=8, grid=16, p=0.45, q=0.05)
    obs, _ = env.reset(seed=0)
    assert obs["positions"].shape == (8, 2)
    inner = env.unwrapped
    assert isinstance(inner, RearrangeEnv)
    assert inner.failures.p == 0.45 and inner.disturbance.q == 0.05
    assert inner.max_steps == 20 * 8 + 100  # the step budget by default


def test_task_is_observed_at_reset_only_and_never_a_goal_feature() -> None:
    env = RearrangeEnv(cubes=4, grid=10, p=0.3, q=0.2)
    obs, _ = env.reset(seed=1)
    assert env.task is not None
    assert task_of(obs) == env.task
    assert set(obs) == {"positions", "held", "goals", "buffer"}
    for _ in range(20):
        a = R.expert_action(env.domain, env.task, env.state)
        obs, *_ = env.step(a)
        assert (obs["goals"] == -1).all() and (obs["buffer"] == -1).all()
        assert state_of(obs) == env.state  # later observations carry the state, nothing else
        with pytest.raises(NeuroplannerError):
            task_of(obs)


def test_same_seed_same_episode_and_a_different_seed_differs() -> None:
    def trace(seed: int) -> list:
        env = RearrangeEnv(cubes=6, grid=5, p=0.45, q=0.1)
        ep = run_episode(ExpertPolicy(env.domain), env, seed)
        return [ep.task, ep.states, ep.actions, ep.failed, ep.disturbed]

    assert trace(3) == trace(3)
    assert trace(3) != trace(4)


def test_failure_draws_do_not_depend_on_the_place_target() -> None:
    # two policies that differ only in where they park see the same failure sequence
    task = Task(start=((0.0, 0.0), (1.0, 0.0)), goal=((1.0, 0.0), (0.0, 0.0)), temp=(4.0, 4.0))
    flags = []
    for park in ((4.0, 4.0), (3.0, 3.0)):
        env = RearrangeEnv(2, 5, p=0.5)
        env.reset(seed=9, options={"task": task})
        out = []
        for a in (pick(0), place(*park)):
            out.append(env.step(a)[4]["failed"])
        flags.append(out)
    assert flags[0] == flags[1]


def test_done_rewards_only_a_solved_table() -> None:
    env = RearrangeEnv(cubes=3, grid=4)
    env.reset(seed=0)
    _, r, term, _, info = env.step(DONE)
    assert term and r == 0.0 and not info["solved"]
    ep = run_episode(ExpertPolicy(env.domain), env, seed=0)
    assert ep.success and ep.actions[-1] == DONE


def test_inapplicable_action_changes_nothing_and_is_reported() -> None:
    env = RearrangeEnv(cubes=2, grid=4)
    env.reset(seed=0)
    before = env.state
    _, _, _, _, info = env.step({"primitive": 1, "cube": 0, "target": np.array([0, 0])})
    assert info["inapplicable"] and env.state == before  # Place with an empty hand


def test_reset_from_a_given_state_and_wrong_size_task_is_a_user_error() -> None:
    d, rng = Domain(4), np.random.default_rng(0)
    task = R.random_task(d, 3, rng)
    s = R.random_state(d, 3, rng, p_held=1.0)
    env = RearrangeEnv(cubes=3, grid=4)
    obs, _ = env.reset(seed=0, options={"task": task, "state": s})
    assert state_of(obs) == s
    with pytest.raises(NeuroplannerError):
        RearrangeEnv(cubes=4, grid=4).reset(options={"task": task})
    with pytest.raises(NeuroplannerError):
        RearrangeEnv(cubes=16, grid=4)


def test_budget_truncates_and_failure_options_apply() -> None:
    env = RearrangeEnv(cubes=3, grid=4, max_steps=2)
    env.reset(seed=0, options={"failures": FailureModel(rule="first-pick", k=100)})
    _, _, term, trunc, info = env.step(pick(0))
    assert info["failed"] and not trunc
    _, _, term, trunc, _ = env.step(pick(0))
    assert trunc and not term


def test_observation_round_trip_with_a_held_cube() -> None:
    s = State(((1.0, 2.0), None, (3.0, 0.0)), held=1)
    obs = observation(s)
    assert obs["held"] == 1 and (obs["positions"][1] == -1).all()  # the held cube by index
    assert state_of(obs) == s


def test_rgb_render_is_an_image() -> None:
    env = RearrangeEnv(cubes=4, grid=6, render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert isinstance(img, np.ndarray) and img.ndim == 3 and img.shape[2] == 3


def test_episode_gif_has_a_frame_per_state(tmp_path) -> None:
    from PIL import Image

    from neuroplanner.world.render import episode_gif

    env = RearrangeEnv(cubes=3, grid=4, p=0.3)
    ep = run_episode(ExpertPolicy(env.domain), env, seed=2)
    path = episode_gif(tmp_path / "ep.gif", env.domain, ep.task, ep.states, ep.actions, ep.failed)
    with Image.open(path) as im:
        assert im.n_frames == ep.steps + 1


def test_continuous_observations_carry_the_state_exactly() -> None:
    env = RearrangeEnv(cubes=6, grid=10, p=0.45, q=0.2, continuous=True)
    obs, _ = env.reset(seed=4)
    assert env.task is not None
    for _ in range(40):
        a = R.expert_action(env.domain, env.task, env.state)
        if a == DONE:
            break
        obs, *_ = env.step(place(0.123456789, 0.5) if a.target is not None else a)
        obs, *_ = env.step(a) if env.state.held is not None else (obs,)
        assert state_of(obs) == env.state  # float32 positions round-trip without loss


def test_illegal_start_state_is_a_user_error() -> None:
    d = Domain(4)
    task = R.random_task(d, 2, np.random.default_rng(0))
    env = RearrangeEnv(cubes=2, grid=4)
    for bad in (State((None, None), None), State(((0.0, 0.0), (0.0, 0.0)))):
        with pytest.raises(NeuroplannerError):
            env.reset(options={"task": task, "state": bad})
