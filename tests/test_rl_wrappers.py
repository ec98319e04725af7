"""The RL wrappers (``world/wrappers.py``) and what an RL library needs from the envs: flat
actions with a mask, the task in every observation, potential-based shaping that telescopes,
one type per ``info`` key, ``make_vec`` in both modes, SB3's ``check_env`` without warnings."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import neuroplanner
from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import DONE, Primitive
from neuroplanner.world.rearrange import expert_action, optimal_cost, random_state
from neuroplanner.world.rearrange_env import ENV_ID as REARRANGE
from neuroplanner.world.wrappers import FlatActions, PotentialShaping, planes, rl_ready

SWAP = neuroplanner.ENV_ID


def _envs() -> list[gym.Env]:
    return [
        rl_ready(gym.make(SWAP, p=0.2, max_steps=40), shaping="cost"),
        rl_ready(gym.make(REARRANGE, cubes=3, grid=5, p=0.2, q=0.05), shaping="goals"),
    ]


def test_sb3_check_env_passes_without_a_warning() -> None:
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    for env in _envs():
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            sb3.check_env(env, warn=True)
        check_env(env.unwrapped, skip_render_check=True)


def test_flat_action_round_trip_and_the_mask_is_the_worlds_applicability() -> None:
    env = FlatActions(gym.make(REARRANGE, cubes=3, grid=4))
    env.reset(seed=0)
    inner = env.unwrapped
    assert env.action_space.n == 3 + 16 + 1
    rng = np.random.default_rng(0)
    for _ in range(20):
        inner.state = random_state(inner.domain, 3, rng)
        mask = env.action_masks()
        for a in range(env.action_space.n):
            act = env.action(a)
            assert env.index(act) == a
            assert mask[a] == (act == DONE or inner.domain.applicable(inner.state, act))
    for bad in (-1, 20, 1.5, True, "3", np.array([1, 2])):
        with pytest.raises(NeuroplannerError):
            env.step(bad)


def test_the_task_is_in_every_observation() -> None:
    env = rl_ready(gym.make(SWAP, p=0.0))
    obs, _ = env.reset(seed=3)
    first = obs.copy()
    inner = env.unwrapped
    g2 = 100
    task_part = slice(2 * g2 + 3, 5 * g2 + 3)  # goals and temp, after positions and held
    for _ in range(6):
        obs, *_ = env.step(env.get_wrapper_attr("index")(inner_expert(inner)))
        assert np.array_equal(obs[task_part], first[task_part])
        assert np.array_equal(obs, planes(inner.domain, inner.task, inner.state))


def inner_expert(inner: gym.Env):  # the optimal expert of the swap, as a rearrangement
    return expert_action(inner.domain, inner.task, inner.state)  # type: ignore[attr-defined]


def test_shaping_telescopes_and_rewards_the_expert() -> None:
    for kind in ("goals", "cost"):
        env = PotentialShaping(FlatActions(gym.make(REARRANGE, cubes=4, p=0.3)), kind, gamma=1.0)
        env.reset(seed=1)
        inner = env.unwrapped
        phi0 = env.get_wrapper_attr("_phi")
        total = env_total = 0.0
        while True:
            a = env.get_wrapper_attr("index")(expert_action(inner.domain, inner.task, inner.state))
            _, r, term, trunc, info = env.step(a)
            total += float(r)
            env_total += info["reward_env"]
            if term or trunc:
                break
        assert 0.0 <= phi0 < 1.0  # phi in [0, 1], 1 only when solved, 0 once terminated
        assert env_total == 1.0 and abs(total - (env_total - phi0)) < 1e-9
    env = PotentialShaping(FlatActions(gym.make(SWAP, p=0.0)), "cost", gamma=0.99)
    env.reset(seed=2)
    inner = env.unwrapped
    before = optimal_cost(inner.domain, inner.task, inner.state)
    _, r, *_ = env.step(env.get_wrapper_attr("index")(inner_expert(inner)))
    assert before == 6 and float(r) > 0  # one optimal step closer to the goal
    env.reset(seed=2)
    _, r, term, *_ = env.step(env.get_wrapper_attr("n_actions") - 1)  # Done on the start table
    assert term and float(r) == 0.0  # quitting at the start pays nothing (phi(s0) = 0)
    env.reset(seed=2)
    index = env.get_wrapper_attr("index")
    env.step(index(inner_expert(inner)))  # one step of progress: phi = 1 / 6
    _, r, term, _, info = env.step(0 if inner.state.held is not None else 1)  # changes nothing
    assert not term and info["inapplicable"] and -0.01 < float(r) < 0  # stalling costs a little
    _, r, term, *_ = env.step(env.get_wrapper_attr("n_actions") - 1)
    assert term and float(r) == pytest.approx(-1 / 6)  # quitting gives the progress back
    with pytest.raises(NeuroplannerError, match="potential"):
        PotentialShaping(FlatActions(gym.make(SWAP)), "distance")
    with pytest.raises(NeuroplannerError, match="grid"):
        FlatActions(gym.make(SWAP, continuous=True))


def test_info_keys_keep_one_type_and_success_is_reported() -> None:
    for env in _envs():
        types: dict[str, set[type]] = {}
        rng = np.random.default_rng(0)
        env.reset(seed=0)
        for _ in range(300):
            mask = env.get_wrapper_attr("action_masks")()
            a = int(rng.choice(np.flatnonzero(mask)))
            _, r, term, trunc, info = env.step(a)
            for k, v in info.items():
                if k != "inapplicable":  # a reason or None, as documented
                    types.setdefault(k, set()).add(type(v))
            assert isinstance(info["is_success"], bool)
            if term or trunc:
                env.reset()
        assert all(len(t) == 1 for t in types.values()), types


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec_steps_and_closes(mode: str) -> None:
    steps = 1_000 if mode == "sync" else 200
    envs = gym.make_vec(REARRANGE, num_envs=3, vectorization_mode=mode, cubes=4, q=0.05)
    envs.reset(seed=0)
    envs.action_space.seed(0)
    for _ in range(steps):
        envs.step(envs.action_space.sample())
    envs.close()
    flat = gym.make_vec(
        SWAP, num_envs=2, vectorization_mode=mode, p=0.2, max_steps=30, wrappers=[rl_ready]
    )
    obs, info = flat.reset(seed=0)
    assert obs.shape == (2, 703) and info["action_mask"].shape == (2, 103)
    for _ in range(50):
        flat.step(np.array([0, 1]))
    flat.close()


def test_registrations_carry_the_step_budget() -> None:
    assert gym.spec(SWAP).max_episode_steps == 1000
    env = rl_ready(gym.make(REARRANGE, cubes=6))
    assert env.spec is not None and env.spec.max_episode_steps == 20 * 6 + 100
    assert Primitive.DONE == 2


def test_sb3_ppo_and_maskable_ppo_take_the_wrapped_env() -> None:
    sb3 = pytest.importorskip("stable_baselines3")
    contrib = pytest.importorskip("sb3_contrib")
    env = rl_ready(gym.make(SWAP, p=0.2, max_steps=20), shaping="cost")
    sb3.PPO("MlpPolicy", env, n_steps=32, batch_size=32, n_epochs=1, seed=0).learn(64)
    model = contrib.MaskablePPO("MlpPolicy", env, n_steps=32, batch_size=32, n_epochs=1, seed=0)
    model.learn(64)
    obs, info = env.reset(seed=0)
    a, _ = model.predict(obs, action_masks=info["action_mask"], deterministic=True)
    assert info["action_mask"][int(a)]  # a masked policy picks an applicable action
