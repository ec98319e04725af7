"""The one harness: its scalar loop over a registered id, its vector loop held equal to the
scalar one row by row, the record's counts, and the table."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import neuroplanner  # noqa: F401 - registers the environments
from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.harness import (
    Condition,
    EnvRows,
    markdown,
    run,
    run_episode,
    run_vector,
    summary,
)
from neuroplanner.world.stacking.env import ExpertPolicy, StackEnv
from neuroplanner.world.twoarms import TwoArmExpert, TwoArmsEnv


class Rows:
    """A batch policy of one scalar policy per row (the rows' observations a dict of arrays)."""

    def __init__(self, make: Any, n: int) -> None:
        self.pols = [make() for _ in range(n)]
        self.asked: list[list[int]] = []

    @property
    def name(self) -> str:
        return self.pols[0].name

    def reset_batch(self, tasks: list[Any]) -> None:
        for p, t in zip(self.pols, tasks, strict=True):
            p.reset(t)

    def act_batch(self, obs: dict[str, np.ndarray], rows: np.ndarray) -> list[Any]:
        self.asked.append([int(r) for r in rows])
        return [self.pols[r].act({k: v[i] for k, v in obs.items()}) for i, r in enumerate(rows)]


STACK = Condition("neuroplanner/Stack-v0", {"n": 6, "p": 0.3, "q": 0.1}, seeds=(3, 4, 5, 6))


def test_scalar_loop_runs_a_registered_world_and_repeats_itself() -> None:
    a, b = run(STACK, ExpertPolicy()), run(STACK, ExpertPolicy())
    assert [r.seed for r in a] == [3, 4, 5, 6]
    assert all(r.success and r.ret == 1.0 for r in a)
    assert a == b
    assert set(a[0].extras) == {"failures", "disturbances", "infeasible"}
    assert sum(r.extras["failures"] for r in a) > 0  # p = 0.3 bites


def test_vector_loop_is_the_scalar_loop_row_by_row() -> None:
    seeds = list(STACK.seeds)
    venv = EnvRows([lambda: StackEnv(**STACK.kwargs)] * len(seeds))
    pol = Rows(ExpertPolicy, len(seeds))
    vec = run_vector(venv, pol, seeds, keep=True)
    one = [run_episode(StackEnv(**STACK.kwargs), ExpertPolicy(), s, keep=True) for s in seeds]
    assert [(r.success, r.steps, r.ret, r.extras) for r in vec] == [
        (r.success, r.steps, r.ret, r.extras) for r in one
    ]
    assert [r.actions for r in vec] == [r.actions for r in one]
    assert [r.states for r in vec] == [r.states for r in one]
    # the ended rows are not asked again
    lengths = sorted(r.steps for r in vec)
    assert len(pol.asked) == lengths[-1] and len(pol.asked[-1]) == lengths.count(lengths[-1])


def test_a_solved_start_has_no_step_and_the_two_arms_counts_add_up() -> None:
    env = TwoArmsEnv(cubes=4, grid=6, p=0.3, q=0.1)
    rec = run_episode(env, TwoArmExpert(env.domain), seed=1, keep=True)
    assert rec.success and rec.steps == len(rec.actions) == len(rec.states) - 1
    fails = sum(sum(bool(f) for f in i["failed"]) for i in rec.infos)
    assert rec.extras["failures"] == fails
    done = run_episode(
        env,
        TwoArmExpert(env.domain),
        seed=1,
        task=rec.task.__class__(start=rec.task.goal, goal=rec.task.goal, temp=rec.task.temp),
    )
    assert done.success and done.steps == 0


def test_vector_loop_wants_one_seed_per_row() -> None:
    venv = EnvRows([lambda: StackEnv(n=3)] * 2)
    with pytest.raises(NeuroplannerError, match="one per row"):
        run_vector(venv, Rows(ExpertPolicy, 2), [1, 2, 3])


def test_table_has_one_row_per_policy_and_the_extras() -> None:
    recs = run(STACK, ExpertPolicy())
    row = summary(recs, policy="expert", world=STACK.label)
    assert row["policy"] == "expert" and row["episodes"] == 4 and row["success"] == 100.0
    assert STACK.label == "Stack-v0 (n=6, p=0.3, q=0.1)"
    text = markdown([row])
    head, rule, body = text.splitlines()
    assert head.startswith("| policy | world | episodes | success | steps | return |")
    assert rule.count("---") == len(row) and body.count("|") == len(row) + 1
    assert markdown([]) == ""
