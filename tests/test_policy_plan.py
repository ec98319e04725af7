"""``policy_plan`` runs through the harness's scalar loop and takes the plans of the loop it was."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from neuroplanner.baselines.stacking import STACK_POLICIES, policy_plan
from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.stacking.generate import random_task
from neuroplanner.world.stacking.state import (
    DONE,
    Op,
    StackAction,
    StackState,
    StackTask,
    apply,
    inapplicable,
    is_goal,
)


def _old_loop(policy: Any, task: StackTask, budget: int) -> list[StackAction]:
    """The loop ``policy_plan`` was before it ran through the harness."""
    policy.reset(task)
    s, plan = task.init, []
    for _ in range(budget):
        act = policy.act(s)
        if act == DONE or act.op.name == "DONE":
            assert is_goal(task, s)
            return plan
        assert inapplicable(s, act) is None
        s = apply(s, act)
        plan.append(act)
    raise AssertionError("no done")


@pytest.mark.parametrize("name", ["expert", "gn1", "us-greedy"])
def test_the_plans_are_the_old_loops(name: str) -> None:
    rng = np.random.default_rng(4)
    for n in (1, 3, 8, 20):
        task = random_task(n, rng)
        assert policy_plan(STACK_POLICIES[name](), task) == _old_loop(
            STACK_POLICIES[name](), task, 8 * n + 16
        )


class _Scripted:
    name = "scripted"

    def __init__(self, acts: list[StackAction]) -> None:
        self.acts = acts

    def reset(self, task: StackTask) -> None:
        self.k = 0

    def act(self, s: StackState) -> StackAction:
        self.k += 1
        return self.acts[min(self.k, len(self.acts)) - 1]


def test_a_wrong_done_an_inapplicable_action_and_no_done_are_errors() -> None:
    rng = np.random.default_rng(0)
    task = random_task(3, rng, held=False)
    while is_goal(task, task.init):
        task = random_task(3, rng, held=False)
    with pytest.raises(NeuroplannerError, match="said done on an unsolved state"):
        policy_plan(_Scripted([DONE]), task)
    top = task.init.tops()[0]
    bad = StackAction(Op.PUTDOWN, top)  # the hand is empty
    with pytest.raises(NeuroplannerError, match="chose .*fails"):
        policy_plan(_Scripted([bad]), task)
    up = StackAction(Op.PICKUP if task.init.below[top] < 0 else Op.UNSTACK, top)
    down = StackAction(Op.PUTDOWN, top)
    with pytest.raises(NeuroplannerError, match="did not finish within 4 actions"):
        policy_plan(_Scripted([up, down] * 10), task, max_steps=4)
