"""The batched grid rearrangement as a Gymnasium VectorEnv, stepped by the harness's vector
loop: held to the scalar ``RearrangeEnv`` row by row, and to Gymnasium's registry."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest

from neuroplanner.errors import NeuroplannerError
from neuroplanner.evaluation import rearrange as R
from neuroplanner.world.domain import Action, State, Task, place
from neuroplanner.world.harness import run_episode, run_vector
from neuroplanner.world.rearrange_env import ExpertPolicy, RearrangeEnv
from neuroplanner.world.rearrange_vector import RearrangeVectorEnv

SEEDS = [11, 12, 13, 14]
PLACE_ANY = place(0.0, 0.0)  # cell 0


def _vector(policy: object, **kw: object) -> tuple[RearrangeVectorEnv, list]:
    venv = RearrangeVectorEnv(len(SEEDS), **kw)  # type: ignore[arg-type]
    return venv, run_vector(venv, policy, SEEDS, keep=True)  # type: ignore[arg-type]


def test_the_vector_world_is_the_scalar_world_row_by_row_without_failures() -> None:
    venv, vec = _vector(R.ExpertPolicy(), cubes=5, grid=4)
    for rec in vec:
        env = RearrangeEnv(cubes=5, grid=4)
        one = run_episode(env, ExpertPolicy(env.domain), rec.seed, view=_state, keep=True)
        assert (rec.success, rec.steps) == (one.success, one.steps) and rec.success
        acts = [a.action(0, 4) for a in rec.actions]
        assert acts == one.actions  # the same task (seeded alike) and the same decisions
        assert rec.extras["failures"] == rec.extras["inapplicable"] == 0
    assert venv.task is not None and venv.task.task(len(SEEDS) - 1) == one.task


def _state(env: gym.Env, obs: object, info: object) -> State:
    return env.unwrapped.state  # type: ignore[attr-defined,no-any-return]


class _PlaceAnywhere:
    """Place on cell 0 with an empty hand: inapplicable at every step, in either world."""

    name = "place-anywhere"

    def reset_batch(self, tasks: R.TaskBatch) -> None:
        pass

    def act_batch(self, states: R.StateBatch, rows: np.ndarray) -> R.ActionBatch:
        k = len(rows)
        return R.ActionBatch(np.full(k, R.PLACE), np.full(k, -1), np.zeros(k, np.int64))

    def reset(self, task: Task) -> None:
        pass

    def act(self, state: State) -> Action:
        return PLACE_ANY


def test_the_budget_truncates_and_inapplicable_moves_count_alike_in_both_worlds() -> None:
    _, vec = _vector(_PlaceAnywhere(), cubes=3, grid=5, p=0.3, max_steps=7)
    for rec in vec:
        one = run_episode(RearrangeEnv(cubes=3, grid=5, p=0.3, max_steps=7), _PlaceAnywhere(), 1)
        assert (rec.success, rec.steps) == (one.success, one.steps) == (False, 7)
        assert rec.extras["inapplicable"] == one.extras["inapplicable"] == 7
        assert rec.extras["truncated"] == 1 and rec.extras["failures"] == 0


def test_a_row_without_an_action_stays_and_an_ended_row_takes_none() -> None:
    venv = RearrangeVectorEnv(2, cubes=2, grid=4, max_steps=1)
    obs, _ = venv.reset(seed=[5, 6])
    before = obs.pos.copy()
    acts = venv.row_actions(np.array([1]), R.ActionBatch.of([PLACE_ANY], 4))
    _, _, terms, truncs, infos = venv.step(acts)
    assert (obs.pos[0] == before[0]).all() and not infos["_inapplicable"][0]
    assert truncs.tolist() == [False, True] and not terms.any()  # a budget of one step
    with pytest.raises(NeuroplannerError, match="ended"):
        venv.step(venv.row_actions(np.array([1]), R.ActionBatch.of([PLACE_ANY], 4)))
    with pytest.raises(NeuroplannerError, match="2 actions for 1 rows"):
        venv.row_actions(np.array([0]), R.ActionBatch.of([PLACE_ANY, PLACE_ANY], 4))


def test_the_registered_id_makes_the_vector_world_and_the_condition_reads_its_settings() -> None:
    venv = gym.make_vec("neuroplanner/RearrangeVector-v0", num_envs=3, cubes=4, p=0.2)
    assert isinstance(venv, RearrangeVectorEnv) and venv.num_envs == 3 and venv.p == 0.2
    cond = R.grid_condition(4, 10, 0.2, 0.05, episodes=3, seed=9)
    assert (cond.p, cond.budget, cond.seed, cond.episodes) == (0.2, 180, 9, 3)
    assert cond.seeds == (9, 10, 11) and cond.world == "neuroplanner/RearrangeVector-v0"
    with pytest.raises(AttributeError):
        _ = cond.no_such_setting
    assert pickle.loads(pickle.dumps(cond)) == cond  # conditions go to worker processes
    with pytest.raises(NeuroplannerError, match="fit"):
        RearrangeVectorEnv(2, cubes=9, grid=3)
