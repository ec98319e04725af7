import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from neuroplanner.world.domain import Domain, FailureModel, Primitive, random_swap_task, swap_task
from neuroplanner.world.expert import expected_length, plan_moves, run_expert
from neuroplanner.world.render import listing

D = Domain(10)


def test_error_free_plan_is_the_thesis_plan() -> None:
    task = swap_task((1.0, 2.0), (5.0, 6.0), (9.0, 0.0))
    ep = run_expert(D, task, FailureModel(0.0), np.random.default_rng(0))
    assert [str(a) for a in ep.actions] == [
        "PickA()",
        "Place(9,0)",
        "PickB()",
        "Place(1,2)",
        "PickA()",
        "Place(5,6)",
        "Done()",
    ]


def test_listing_4_2_failed_pick_and_failed_place_then_failed_repick() -> None:
    task = swap_task((1.0, 2.0), (5.0, 6.0), (9.0, 0.0))
    script = tuple(c == "F" for c in "FSSSFFSSSS")
    ep = run_expert(D, task, FailureModel(0.0, script=script), np.random.default_rng(0))
    kinds = [str(a)[:5] for a in ep.actions]
    assert kinds == [
        "PickA",
        "PickA",
        "Place",
        "PickB",
        "Place",
        "PickB",
        "PickB",
        "Place",
        "PickA",
        "Place",
        "Done(",
    ]
    assert "// failed!" in listing(ep.actions, ep.failed)


def test_three_cube_cycle_is_broken_through_the_temp_cell() -> None:
    from neuroplanner.world.domain import Task

    task = Task(
        start=((0.0, 0.0), (1.0, 0.0), (2.0, 0.0)),
        goal=((1.0, 0.0), (2.0, 0.0), (0.0, 0.0)),
        temp=(5.0, 5.0),
    )
    moves = plan_moves(task, D)
    assert moves[0] == (0, (5.0, 5.0)) and len(moves) == 4
    ep = run_expert(D, task, FailureModel(0.3), np.random.default_rng(2))
    assert ep.finished and task.solved(ep.states[-1], D)


@settings(max_examples=150, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    script=st.lists(st.booleans(), max_size=40),
    grid=st.integers(3, 12),
    continuous=st.booleans(),
)
def test_expert_always_reaches_the_goal_with_exact_length(
    seed: int, script: list[bool], grid: int, continuous: bool
) -> None:
    dom = Domain(grid, continuous)
    rng = np.random.default_rng(seed)
    task = random_swap_task(dom, rng)
    ep = run_expert(dom, task, FailureModel(0.0, script=tuple(script)), rng)
    assert ep.finished
    assert task.solved(ep.states[-1], dom)
    for s, a in zip(ep.states, ep.actions, strict=True):
        if a.kind is not Primitive.DONE:
            assert dom.applicable(s, a)
    assert ep.length == expected_length(ep.failed, ep.actions)
