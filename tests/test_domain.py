import numpy as np
import pytest

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import (
    DONE,
    Attempt,
    AttemptTracker,
    Domain,
    FailureModel,
    PreconditionError,
    State,
    parse_script,
    pick,
    place,
    random_swap_task,
    swap_task,
)

D = Domain(10)
S0 = State(((1.0, 1.0), (5.0, 5.0)), None)


def test_pick_needs_empty_hand_and_names_the_precondition() -> None:
    held = D.apply(S0, pick(0))
    with pytest.raises(PreconditionError, match="handempty"):
        D.apply(held, pick(1))


def test_place_needs_a_held_cube_and_a_free_target() -> None:
    with pytest.raises(PreconditionError, match="holding"):
        D.apply(S0, place(3, 3))
    held = D.apply(S0, pick(0))
    with pytest.raises(PreconditionError, match=r"clear\(5, 5\)"):
        D.apply(held, place(5, 5))
    with pytest.raises(PreconditionError, match="inbounds"):
        D.apply(held, place(10, 0))


def test_failed_pick_leaves_the_world_unchanged() -> None:
    rng = np.random.default_rng(0)
    assert D.apply_failed(S0, pick(0), rng) == S0


def test_failed_place_drops_the_cube_elsewhere_and_requires_repick() -> None:
    rng = np.random.default_rng(0)
    held = D.apply(S0, pick(0))
    for _ in range(50):
        after = D.apply_failed(held, place(7, 7), rng)
        assert after.hand_empty
        assert after.positions[0] not in ((7.0, 7.0), (5.0, 5.0))
        with pytest.raises(PreconditionError):
            D.apply(after, place(7, 7))  # the cube must be picked again first


def test_continuous_failed_place_lands_at_least_a_cell_from_the_target() -> None:
    dom = Domain(10, continuous=True)
    rng = np.random.default_rng(1)
    s = State(((0.2, 0.2), (0.8, 0.8)), None)
    held = dom.apply(s, pick(0))
    for _ in range(50):
        after = dom.apply_failed(held, place(0.5, 0.5), rng)
        x, y = after.positions[0]
        assert max(abs(x - 0.5), abs(y - 0.5)) >= dom.cell_width


@pytest.mark.parametrize("g", [2, 65])
def test_grid_out_of_range_is_refused(g: int) -> None:
    with pytest.raises(NeuroplannerError, match="grid size"):
        Domain(g)


def test_any_grid_from_3_to_64_works() -> None:
    for g in (3, 17, 64):
        task = random_swap_task(Domain(g), np.random.default_rng(g))
        assert len({task.start[0], task.start[1], task.temp}) == 3


def test_failure_script_replays_a_given_pattern() -> None:
    fm = FailureModel(0.0, script=parse_script("FS.F"))
    rng = np.random.default_rng(0)
    got = [fm.fails(Attempt(i, i, pick(0), 0, False, 0), rng) for i in range(6)]
    assert got == [True, False, False, True, False, False]


def test_bad_probability_and_script_are_refused() -> None:
    with pytest.raises(NeuroplannerError, match="out of range"):
        FailureModel(1.0)
    with pytest.raises(NeuroplannerError, match="F .fail."):
        parse_script("FX")


def test_tracker_marks_the_repick_after_a_failed_place_as_nested() -> None:
    tr = AttemptTracker()
    a = tr.next(0, pick(0))
    tr.record(a, False)
    b = tr.next(1, place(3, 3))
    tr.record(b, True)
    c = tr.next(2, pick(0))
    assert c.nested and c.nth == 1 and not a.nested


def test_swap_task_goal_and_solved() -> None:
    task = swap_task((1.0, 1.0), (5.0, 5.0), (0.0, 9.0))
    assert task.goal == ((5.0, 5.0), (1.0, 1.0))
    assert not task.solved(task.initial_state, D)
    assert task.solved(State(((5.0, 5.0), (1.0, 1.0)), None), D)
    assert str(DONE) == "Done()" and str(place(3, 7)) == "Place(3,7)"
