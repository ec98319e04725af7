"""The rows a collector runs through the harness's vector loop (world/rows.py), and the
worlds' ``rng`` reset option that lets a collector's one stream drive their draws."""

from __future__ import annotations

import numpy as np
import pytest

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import DONE, Action, Domain, State, pick
from neuroplanner.world.env import CubeSwap
from neuroplanner.world.harness import EnvRows
from neuroplanner.world.rearrange import random_task
from neuroplanner.world.rearrange_env import ExpertPolicy, RearrangeEnv
from neuroplanner.world.rows import AsObjects, EndOnInapplicable, Objects, Preset
from neuroplanner.world.stacking.env import StackEnv


def test_rows_of_different_cube_counts_share_one_vector_env() -> None:
    d = Domain(6)
    rng = np.random.default_rng(1)
    tasks = [random_task(d, n, rng) for n in (1, 3)]

    def row(i: int):  # type: ignore[no-untyped-def]
        env = RearrangeEnv(tasks[i].n_cubes, 6)
        return lambda: EndOnInapplicable(AsObjects(Preset(env, {"task": tasks[i]}), State, Action))

    venv = EnvRows([row(0), row(1)])
    assert venv.single_observation_space == Objects(State)
    obs, _ = venv.reset(seed=[0, 1])
    assert obs.dtype == object and list(obs) == [t.initial_state for t in tasks]
    obs, _, term, _, _ = venv.step([DONE, pick(7)])  # Done; a pick of no cube: inapplicable
    assert term.tolist() == [True, True] and obs[1] == tasks[1].initial_state
    assert venv.row_infos[1]["inapplicable"] is not None


def test_a_preset_option_gives_way_to_the_callers() -> None:
    d = Domain(6)
    a, b = (random_task(d, 2, np.random.default_rng(s)) for s in (0, 1))
    env = Preset(RearrangeEnv(2, 6), {"task": a, "p": 0.5})
    env.reset(seed=0)
    assert env.unwrapped.task == a and env.unwrapped.failures.p == 0.5  # type: ignore[attr-defined]
    env.reset(seed=0, options={"task": b})
    assert env.unwrapped.task == b  # type: ignore[attr-defined]


@pytest.mark.parametrize("make", [CubeSwap, RearrangeEnv, StackEnv])
def test_every_world_refuses_an_rng_that_is_no_generator(make: type) -> None:
    with pytest.raises(NeuroplannerError, match="rng must be a numpy.random.Generator"):
        make().reset(options={"rng": 3})


def test_a_given_rng_drives_the_draws_and_the_seed_does_not() -> None:
    """Two envs seeded differently but given equal generators fail alike."""
    runs = []
    for seed in (0, 1):
        env = RearrangeEnv(3, 6, p=0.5)
        task = random_task(Domain(6), 3, np.random.default_rng(2))
        env.reset(seed=seed, options={"task": task, "rng": np.random.default_rng(7)})
        expert = ExpertPolicy(env.domain)
        expert.reset(task)
        runs.append([env.step(expert.act(env.state))[4]["failed"] for _ in range(12)])
    assert runs[0] == runs[1] and any(runs[0]) and not all(runs[0])
