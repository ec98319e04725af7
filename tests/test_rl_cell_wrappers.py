"""The size-independent RL spaces (``world/cell_wrappers.py``), ``RelCellNet`` over them, and the
cost potential's normaliser."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch

import neuroplanner
from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.cells import RelCellNet, relcell_policy
from neuroplanner.world.cell_wrappers import CHANNELS, CellActions, cell_planes, rl_cells
from neuroplanner.world.domain import DONE, State, Task
from neuroplanner.world.rearrange import optimal_cost, random_state, random_task
from neuroplanner.world.rearrange_env import ENV_ID as REARRANGE
from neuroplanner.world.wrappers import potential

C = {name: k for k, name in enumerate(CHANNELS)}


def test_cell_planes_by_hand() -> None:
    env = gym.make(REARRANGE, cubes=3, grid=3)
    domain = env.unwrapped.domain
    # cube 0 on its goal; cube 1 at (0, 1) wants (1, 1), where cube 2 stands; 2 wants (2, 2)
    task = Task(start=((0, 0), (0, 1), (1, 1)), goal=((0, 0), (1, 1), (2, 2)), temp=(2, 0))
    x = cell_planes(domain, task, task.initial_state).reshape(len(CHANNELS), 9)
    on = {name: set(np.flatnonzero(x[k]).tolist()) for name, k in C.items()}
    assert on["occupied"] == {0, 1, 4} and on["on_goal"] == {0}
    assert on["goal_taken"] == {1} and on["goal_free"] == {4} and on["wanted"] == {4, 8}
    assert on["buffer"] == {6} and on["hand_empty"] == set(range(9)) and not on["held_goal"]
    held = State(((0, 0), (0, 1), None), held=2)
    x = cell_planes(domain, task, held).reshape(len(CHANNELS), 9)
    assert np.flatnonzero(x[C["held_goal"]]).tolist() == [8]
    assert not x[C["hand_empty"]].any() and not x[C["held_goal_taken"]].any()
    assert np.flatnonzero(x[C["goal_free"]]).tolist() == [1]  # cube 1's goal is free now


def test_cell_actions_round_trip_and_mask() -> None:
    env = CellActions(gym.make(REARRANGE, cubes=3, grid=4))
    env.reset(seed=0)
    inner = env.unwrapped
    assert env.action_space.n == 2 * 16 + 1
    rng = np.random.default_rng(0)
    for _ in range(20):
        inner.state = random_state(inner.domain, 3, rng)
        mask = env.action_masks()
        for a in range(env.action_space.n):
            act = env.action(a)
            ok = act == DONE or inner.domain.applicable(inner.state, act)
            assert mask[a] == ok
            if ok:
                assert env.index(act) == a
    for bad in (-1, 33, 1.5, True, "3"):
        with pytest.raises(NeuroplannerError):
            env.step(bad)


def _rule(obs: np.ndarray, mask: np.ndarray, g2: int) -> int:
    """A fixed rule that reads only the cell planes: they hold what a decision needs."""
    x = obs.reshape(len(CHANNELS), g2)
    if x[C["hand_empty"], 0]:
        for k in ("goal_free", "goal_taken"):
            if x[C[k]].any():
                return int(np.flatnonzero(x[C[k]])[0])
        return 2 * g2
    if not x[C["held_goal_taken"], 0]:
        return g2 + int(np.flatnonzero(x[C["held_goal"]])[0])
    free = mask[g2:-1] & (x[C["wanted"]] == 0)
    return g2 + int(np.flatnonzero(x[C["buffer"]] * mask[g2:-1] + free)[0])


@pytest.mark.parametrize(("n", "g"), [(4, 10), (16, 10), (30, 8)])
def test_a_rule_over_the_cell_planes_solves_the_world(n: int, g: int) -> None:
    env = rl_cells(gym.make(REARRANGE, cubes=n, grid=g, p=0.2, q=0.05))
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        done = False
        while not done:
            obs, _, term, trunc, info = env.step(_rule(obs, info["action_mask"], g * g))
            done = term or trunc
        assert info["is_success"]


def test_spaces_do_not_depend_on_the_cube_count() -> None:
    envs = [rl_cells(gym.make(REARRANGE, cubes=n), shaping="cost") for n in (2, 3, 4)]
    assert all(e.observation_space == envs[0].observation_space for e in envs)
    assert all(e.action_space == envs[0].action_space for e in envs)
    swap = rl_cells(gym.make(neuroplanner.ENV_ID, p=0.2, max_steps=20))
    assert swap.observation_space == envs[0].observation_space
    assert swap.spec is not None and swap.spec.max_episode_steps == 20


def test_cost_potential_bound_holds_and_n2_is_unchanged() -> None:
    domain = gym.make(REARRANGE, cubes=2).unwrapped.domain
    rng = np.random.default_rng(0)
    for n in (2, 3, 4, 8):
        for _ in range(200):
            task = random_task(domain, n, rng)
            state = random_state(domain, n, rng)
            c = optimal_cost(domain, task, state)
            assert c <= 3 * n
            phi = potential(domain, task, state, "cost")
            assert phi == pytest.approx(1 - c / (3 * n))
            if n == 2:
                assert phi == pytest.approx(max(0.0, 1 - c / 6))  # 2 N + 2, as before


def test_relcellnet_runs_at_any_size_and_is_equivariant() -> None:
    torch.manual_seed(0)
    net = RelCellNet(g=4, channels=len(CHANNELS), width=8)
    for n, g in ((2, 4), (12, 6)):
        env = rl_cells(gym.make(REARRANGE, cubes=n, grid=g, p=0.0))
        obs, _ = env.reset(seed=0)
        x = torch.as_tensor(obs)[None]
        logits, value = net(x)
        assert logits.shape == (1, 2 * g * g + 1) and value.shape == (1, 8)
        perm = torch.as_tensor(np.random.default_rng(n).permutation(g * g))
        moved = x.reshape(1, len(CHANNELS), g * g)[..., perm].reshape(1, -1)
        logits2, value2 = net(moved)
        g2 = g * g
        for part in (slice(0, g2), slice(g2, 2 * g2)):
            torch.testing.assert_close(logits2[0, part], logits[0, part][perm])
        torch.testing.assert_close(logits2[0, -1], logits[0, -1])
        torch.testing.assert_close(value2, value)


def test_relcell_policy_trains_on_mixed_cube_counts() -> None:
    contrib = pytest.importorskip("sb3_contrib")
    from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy
    from stable_baselines3.common.vec_env import DummyVecEnv

    def make(n: int) -> gym.Env:
        return rl_cells(gym.make(REARRANGE, cubes=n, grid=5, p=0.2, max_steps=20), "cost")

    venv = DummyVecEnv([lambda: make(2), lambda: make(3)])
    policy = relcell_policy(MaskableActorCriticPolicy, 5, len(CHANNELS))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = contrib.MaskablePPO(policy, venv, n_steps=16, batch_size=32, n_epochs=1, seed=0)
        model.learn(32)
    env = make(3)
    obs, info = env.reset(seed=0)
    a, _ = model.predict(obs, action_masks=info["action_mask"], deterministic=True)
    assert info["action_mask"][int(a)]


def test_make_vec_with_rl_cells_steps_and_closes() -> None:
    envs = gym.make_vec(REARRANGE, num_envs=2, cubes=3, grid=5, q=0.05, wrappers=[rl_cells])
    envs.reset(seed=0)
    envs.action_space.seed(0)
    for _ in range(100):  # random indices: most are inapplicable, and change nothing
        envs.step(envs.action_space.sample())
    envs.close()
