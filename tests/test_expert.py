import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from neuroplanner.world.domain import (
    AttemptTracker,
    Domain,
    FailureModel,
    Primitive,
    Task,
    random_swap_task,
    swap_task,
)
from neuroplanner.world.env import CubeSwap
from neuroplanner.world.expert import Episode, Expert, expected_length, plan_moves, run_expert
from neuroplanner.world.harness import run_episode
from neuroplanner.world.rearrange_env import RearrangeEnv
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
    env = RearrangeEnv(cubes=3, p=0.3)  # the swap world has two cubes; the expert takes any
    rec = run_episode(env, Expert(D), 2, task=task, view=lambda e, o, i: e.unwrapped.state)
    assert rec.success and task.solved(env.state, D)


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


def _plain_loop(
    dom: Domain, task: Task, failures: FailureModel, rng: np.random.Generator, max_steps: int
) -> Episode:
    """The per-step loop ``run_expert`` was before it ran through the harness (the swap
    datasets' limit cases were made by it): the scalar expert and domain, nothing else."""
    expert = Expert(dom)
    expert.reset(task)
    state, tracker = task.initial_state, AttemptTracker()
    ep = Episode(task, [], [], [], [])
    for t in range(max_steps):
        action = expert.act(state)
        ep.states.append(state)
        ep.actions.append(action)
        ep.moves.append(expert.move)
        if action.kind is Primitive.DONE:
            ep.failed.append(False)
            break
        att = tracker.next(t, action)
        fail = failures.fails(att, rng)
        tracker.record(att, fail)
        ep.failed.append(fail)
        state = dom.apply_failed(state, action, rng) if fail else dom.apply(state, action)
    return ep


def test_run_expert_makes_the_plain_loops_episodes_and_draws() -> None:
    """Same tasks, same stream: the same episodes, and the stream left where the plain loop
    left it (the dataset draws on from it), under p, the limit-case rules, a short budget."""
    for continuous in (False, True):
        dom = Domain(7, continuous)
        a, b = np.random.default_rng(4), np.random.default_rng(4)
        for i in range(60):
            fm = FailureModel(0.35) if i % 3 else FailureModel(0.0, rule=f"limit-{i % 6}", k=4)
            task = random_swap_task(dom, a)
            assert task == random_swap_task(dom, b)
            got, want = (
                run_expert(dom, task, fm, a, 8 + i % 9),
                _plain_loop(dom, task, fm, b, 8 + i % 9),
            )
            assert (got.states, got.actions, got.failed, got.moves) == (
                want.states,
                want.actions,
                want.failed,
                want.moves,
            )
        assert a.random() == b.random()


def test_run_expert_is_the_harness_record_of_the_swap_env() -> None:
    """``run_expert``'s episode is the scalar loop's record of the expert in ``CubeSwap``."""
    dom = Domain(10)
    for seed in range(20):
        task = random_swap_task(dom, np.random.default_rng(seed))
        ep = run_expert(dom, task, FailureModel(0.4), np.random.default_rng(seed))
        rec = run_episode(
            CubeSwap(),
            Expert(dom),
            None,
            task=task,
            options={"failures": FailureModel(0.4), "rng": np.random.default_rng(seed)},
            view=lambda e, o, i: e.unwrapped.state,
            keep=True,
        )
        assert rec.success == ep.finished
        assert rec.states == [*ep.states, rec.states[-1]] and rec.actions == ep.actions
        assert [i["failed"] for i in rec.infos] == ep.failed
