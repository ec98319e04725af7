"""One observation check per world (issue 22, rows 1, 2, 14, 15): an impossible observation,
task or argument gets one ``NeuroplannerError`` line from the planners' ``act`` / ``act_batch``
and from the envs' ``reset`` / ``step``, never an action and never another exception; and
every planner takes its env's own observation as is."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import neuroplanner
from neuroplanner.errors import NeuroplannerError
from neuroplanner.online.rearrange import load_rearrange_planner
from neuroplanner.world.domain import Action, Domain, FailureModel, Primitive, State, Task
from neuroplanner.world.rearrange import random_task
from neuroplanner.world.rearrange_env import ENV_ID as REARRANGE
from neuroplanner.world.rearrange_env import RearrangeEnv, read_state

NAN = math.nan


@pytest.fixture(scope="module")
def grid_planner():
    p = load_rearrange_planner("models/rearrange")
    t = random_task(p.domain, 4, np.random.default_rng(0))
    p.reset(t)
    return p, t


@pytest.fixture(scope="module")
def cont_planner():
    p = load_rearrange_planner("models/rearrange-continuous")
    t = random_task(p.domain, 3, np.random.default_rng(0))
    p.reset(t)
    return p, t


def _pos(*cells):
    return {"positions": list(cells), "held": None}


BAD_GRID = {
    "two cubes on one cell": _pos((0, 0), (0, 0), (2, 2), (3, 3)),
    "off the grid (50, 50)": _pos((50, 50), (1, 1), (2, 2), (3, 3)),
    "off the grid (-3, 2)": _pos((-3, 2), (1, 1), (2, 2), (3, 3)),
    "off the grid (10, 0)": _pos((10, 0), (1, 1), (2, 2), (3, 3)),
    "between cells": _pos((0.5, 0.5), (1, 1), (2, 2), (3, 3)),
    "NaN": _pos((NAN, 1), (1, 1), (2, 2), (3, 3)),
    "held -2": {"positions": [(0, 0), (1, 1), (2, 2), (3, 3)], "held": -2},
    "held 7": {"positions": [(0, 0), None, (2, 2), (3, 3)], "held": 7},
    "held 'A'": {"positions": [(0, 0), None, (2, 2), (3, 3)], "held": "A"},
    "held True": {"positions": [None, (1, 1), (2, 2), (3, 3)], "held": True},
    "held cube with a position": {"positions": [(0, 0), (1, 1), (2, 2), (3, 3)], "held": 1},
    "a pair of one": _pos((1,), (1, 1), (2, 2), (3, 3)),
    "a string": _pos("xy", (1, 1), (2, 2), (3, 3)),
    "bools as numbers": _pos((True, False), (1, 1), (2, 2), (3, 3)),
    "three cubes of four": _pos((0, 0), (1, 1), (2, 2)),
    "unknown key": {"positions": [(0, 0), (1, 1), (2, 2), (3, 3)], "held": None, "x": 1},
    "a string observation": "state",
    "an array of the wrong shape": {"positions": np.zeros((4, 3)), "held": -1},
    "a bool array": {"positions": np.zeros((4, 2), bool), "held": -1},
}


@pytest.mark.parametrize("what", list(BAD_GRID))
def test_grid_planner_refuses_impossible_observations(grid_planner, what: str) -> None:
    p, t = grid_planner
    with pytest.raises(NeuroplannerError):
        p.act(BAD_GRID[what])
    with pytest.raises(NeuroplannerError):
        p.act_batch([t, t], [t.initial_state, BAD_GRID[what]])


def test_grid_planner_act_batch_refuses_a_bad_task(grid_planner) -> None:
    p, t = grid_planner
    dup = Task(t.start, (t.goal[0], t.goal[0], t.goal[2], t.goal[3]), t.temp)
    off = Task(t.start, ((20.0, 0.0), *t.goal[1:]), t.temp)
    for task in (dup, off, "string"):
        with pytest.raises(NeuroplannerError):
            p.act_batch([task], [t.initial_state])  # type: ignore[list-item]
    with pytest.raises(NeuroplannerError):
        p.reset("string")  # type: ignore[arg-type]
    p.reset(t)


def test_continuous_planner_refuses_impossible_observations(cont_planner) -> None:
    p, t = cont_planner
    (a, b, c) = t.start
    for obs in (
        _pos((5.0, 5.0), b, c),
        _pos(a, a, c),  # overlapping cubes
        _pos((NAN, 0.5), b, c),
        _pos(a, b),
    ):
        with pytest.raises(NeuroplannerError):
            p.act(obs)


@pytest.mark.parametrize("continuous", [False, True])
def test_every_planner_takes_its_envs_own_observation(
    grid_planner, cont_planner, continuous: bool
) -> None:
    p, _ = cont_planner if continuous else grid_planner
    env = RearrangeEnv(cubes=4, grid=10, p=0.3, q=0.05, continuous=continuous)
    obs, _ = env.reset(seed=5)
    assert env.task is not None
    p.reset(env.task)
    held_seen = False
    for _ in range(30):
        assert read_state(env.domain, env.task, obs) == env.state
        obs, _, term, trunc, _ = env.step(p.act(obs))  # the dict as the env gives it
        held_seen |= obs["held"] >= 0
        if term or trunc:
            break
    assert held_seen
    other = random_task(env.domain, 4, np.random.default_rng(99))
    first, _ = env.reset(seed=6, options={"task": other})
    with pytest.raises(NeuroplannerError, match="another task"):
        p.act(first)  # the planner was reset with the previous episode's task


def test_rearrange_env_observation_uses_the_planners_held_convention() -> None:
    env = RearrangeEnv(cubes=3, grid=5)
    obs, _ = env.reset(seed=0)
    assert obs["held"] == -1 and env.observation_space.contains(obs)
    obs, *_ = env.step(Action(Primitive.PICK, cube=2))
    assert obs["held"] == 2 and env.state.held == 2 and env.observation_space.contains(obs)


SWAP_TASKS = {
    "two starts on one cell": Task(((1, 1), (1, 1)), ((1, 1), (1, 1)), (2, 2)),
    "a goal off the grid": Task(((1, 1), (2, 2)), ((2, 2), (11, 1)), (3, 3)),
    "temp on a cube": Task(((1, 1), (2, 2)), ((2, 2), (1, 1)), (1, 1)),
    "three cubes": Task(((1, 1), (2, 2), (4, 4)), ((2, 2), (1, 1), (4, 4)), (3, 3)),
    "a string": "task",
    "NaN": Task(((NAN, 1), (2, 2)), ((2, 2), (NAN, 1)), (3, 3)),
}


@pytest.mark.parametrize("what", list(SWAP_TASKS))
def test_cube_swap_checks_its_task(what: str) -> None:
    env = gym.make(neuroplanner.ENV_ID)
    with pytest.raises(NeuroplannerError):
        env.reset(options={"task": SWAP_TASKS[what]})


@pytest.mark.parametrize(
    "kwargs",
    [{"grid": 10.5}, {"grid": "10"}, {"grid": True}, {"p": "x"}, {"max_steps": 2.5}],
)
def test_cube_swap_refuses_bad_kwargs(kwargs: dict) -> None:
    with pytest.raises(NeuroplannerError):
        gym.make(neuroplanner.ENV_ID, **kwargs)


@pytest.mark.parametrize(
    "kwargs", [{"grid": 10.5}, {"cubes": "4"}, {"cubes": True}, {"q": "x"}, {"max_steps": 1.5}]
)
def test_rearrange_refuses_bad_kwargs(kwargs: dict) -> None:
    with pytest.raises(NeuroplannerError):
        gym.make(REARRANGE, **kwargs)


def test_envs_refuse_bad_options_and_action_arguments() -> None:
    env = gym.make(neuroplanner.ENV_ID)
    with pytest.raises(NeuroplannerError, match="FailureModel"):
        env.reset(options={"failures": "x"})
    env.reset(seed=0)
    for bad in (
        Action(Primitive.PICK, cube=0.5),  # type: ignore[arg-type]
        Action(Primitive.PICK, cube=True),  # type: ignore[arg-type]
        Action(Primitive.PLACE, target=(NAN, 1.0)),
        Action(Primitive.PLACE, target="xy"),  # type: ignore[arg-type]
    ):
        with pytest.raises(NeuroplannerError):
            env.step(bad)
    r = RearrangeEnv(cubes=3, grid=5)
    for opts in ({"failures": "x"}, {"q": "x"}, {"state": "x"}, {"tsak": None}):
        with pytest.raises(NeuroplannerError):
            r.reset(options=opts)
    r.reset(seed=0)
    with pytest.raises(NeuroplannerError):
        r.step(Action(Primitive.PICK, cube=1.5))  # type: ignore[arg-type]
    assert FailureModel(0.2).p == 0.2 and Domain(10).grid == 10


def test_swap_planner_refuses_bools_and_a_batch_larger_than_its_own() -> None:
    planner = neuroplanner.load_planner("models/swap-memory")
    with pytest.raises(NeuroplannerError, match="True/False"):
        planner.act([True, False, 5, 6, 0, 1, 1])
    with pytest.raises(NeuroplannerError, match="batch"):
        planner.act_batch(np.array([[3, 4, 5, 6, 0, 1, 1]] * 2, np.float32))
    with pytest.raises(NeuroplannerError, match="rows"):
        planner.act_batch(np.array([[3, 4, 5, 6, 0, 1, 1]], np.float32), rows=np.array([3]))
    planner.reset()
    assert planner.act([3, 4, 5, 6, 0, 1, 1]).kind is Primitive.PICK


def test_the_env_first_observation_passes_the_planners_check() -> None:
    from neuroplanner.world.observation import check_row

    env = gym.make(neuroplanner.ENV_ID).unwrapped
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        check_row(env.encoding, obs)
    state = State(((1.0, 1.0), (2.0, 2.0)))
    assert state.hand_empty
