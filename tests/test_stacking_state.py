"""The stacking world's rules: legal states, named preconditions, atoms."""

from __future__ import annotations

import numpy as np
import pytest

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.stacking.generate import random_state, random_task
from neuroplanner.world.stacking.state import (
    HELD,
    TABLE,
    Op,
    StackAction,
    StackState,
    StackTask,
    applicable_actions,
    apply,
    atoms,
    goal_atoms,
    inapplicable,
    is_goal,
)

NAMES = ("b1", "b2", "b3")


def test_state_refuses_two_blocks_on_one() -> None:
    with pytest.raises(NeuroplannerError, match="both stand on"):
        StackState((TABLE, 0, 0))


def test_state_refuses_a_cycle_and_two_held() -> None:
    with pytest.raises(NeuroplannerError, match="cycle"):
        StackState((1, 0, TABLE))
    with pytest.raises(NeuroplannerError, match="at most one"):
        StackState((HELD, HELD, TABLE))


def test_derived_views() -> None:
    s = StackState((TABLE, 0, HELD))  # b2 on b1, b3 in hand
    assert s.held == 2 and s.tops() == [1] and s.towers() == [[0, 1]]
    assert not s.clear(0) and s.clear(1) and not s.clear(2)


def test_first_failing_precondition_is_named() -> None:
    s = StackState((TABLE, 0, TABLE))
    assert inapplicable(s, StackAction(Op.PICKUP, 0)) == "clear"
    assert inapplicable(s, StackAction(Op.UNSTACK, 1, 2)) == "on"
    assert inapplicable(s, StackAction(Op.PUTDOWN, 1)) == "holding"
    held = apply(s, StackAction(Op.PICKUP, 2))
    assert inapplicable(held, StackAction(Op.UNSTACK, 1, 0)) == "arm-empty"
    assert inapplicable(held, StackAction(Op.STACK, 2, 0)) == "clear"
    with pytest.raises(NeuroplannerError, match="precondition"):
        apply(s, StackAction(Op.PUTDOWN, 1))


def test_applicable_actions_are_exactly_those_without_a_failing_precondition() -> None:
    rng = np.random.default_rng(3)
    for _ in range(30):
        s = random_state(5, rng)
        every = [
            StackAction(o, x, y)
            for o in Op
            if o is not Op.DONE
            for x in range(5)
            for y in (TABLE, *range(5))
        ]
        ok = {
            a
            for a in every
            if inapplicable(s, a) is None and (a.op in (Op.STACK, Op.UNSTACK) or a.dest == TABLE)
        }
        assert ok == set(applicable_actions(s))


def test_atoms_and_pddl_names() -> None:
    s = StackState((TABLE, 0, HELD))
    assert set(atoms(s, NAMES)) == {
        ("ontable", "b1"),
        ("on", "b2", "b1"),
        ("holding", "b3"),
        ("clear", "b2"),
    }
    assert StackAction(Op.UNSTACK, 1, 0).pddl(NAMES) == "(unstack b2 b1)"
    t = StackTask(NAMES, s, (1, TABLE, None))
    assert set(goal_atoms(t)) == {("on", "b1", "b2"), ("ontable", "b2")}


def test_goal_needs_empty_hand_and_partial_goals_ignore_free_blocks() -> None:
    t = StackTask(NAMES, StackState((TABLE, 0, HELD)), (TABLE, 0, None))
    assert not is_goal(t, t.init)
    assert is_goal(t, apply(t.init, StackAction(Op.STACK, 2, 1)))


def test_random_tasks_are_legal_and_seeded() -> None:
    a = random_task(12, np.random.default_rng(5), partial=0.3)
    b = random_task(12, np.random.default_rng(5), partial=0.3)
    assert a == b and a.n == 12
