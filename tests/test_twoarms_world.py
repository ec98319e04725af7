"""The two-arm world (issue 20): reach, applicability, conflicts, failures, the env, the expert."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import neuroplanner  # noqa: F401 - registers the environments
from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import FailureModel, Task
from neuroplanner.world.harness import run_episode
from neuroplanner.world.rearrange import random_task
from neuroplanner.world.twoarms import (
    ENV_ID,
    LEFT,
    RIGHT,
    WAIT,
    Op,
    TwoArmDomain,
    TwoArmExpert,
    TwoArmsEnv,
    TwoArmState,
    arm_pick,
    arm_place,
    expert_joint,
    initial_state,
    makespan_lower_bound,
    solved,
    state_of,
)
from neuroplanner.world.twoarms.rules import check_state, crowded_band_start


def test_each_arm_reaches_its_share_of_columns_and_the_band_is_shared() -> None:
    dom = TwoArmDomain(10, 0.6)
    assert dom.column_range(LEFT) == (0, 5) and dom.column_range(RIGHT) == (4, 9)
    assert [x for x in range(10) if dom.in_band((x, 0))] == [4, 5]
    assert TwoArmDomain(16, 0.7).column_range(RIGHT) == (4, 15)  # ceil(11.2) = 12 columns
    even = TwoArmDomain(10, 0.5)  # half the columns would leave no band: one shared column more
    assert sum(even.in_band((x, 0)) for x in range(10)) >= 1
    with pytest.raises(NeuroplannerError, match="split"):
        TwoArmDomain(10, 0.4)


def test_inapplicable_names_the_failing_precondition() -> None:
    dom = TwoArmDomain(10, 0.6)
    s = TwoArmState(((0.0, 3.0), (9.0, 1.0), (5.0, 5.0)), (None, None))
    assert dom.inapplicable(s, RIGHT, arm_pick(0)) == (
        "right PickA(): precondition right.reaches(0,3) fails"
    )
    assert dom.applicable(s, LEFT, arm_pick(2)) and dom.applicable(s, RIGHT, arm_pick(2))
    held = TwoArmState(((0.0, 3.0), None, (5.0, 5.0)), (None, 1))
    assert "left.holding(any)" in (dom.inapplicable(held, LEFT, arm_place(1, 1)) or "")
    assert "right.clear" in (dom.inapplicable(held, RIGHT, arm_place(5, 5)) or "")
    assert "right.reaches(1,1)" in (dom.inapplicable(held, RIGHT, arm_place(1, 1)) or "")
    assert "right.handempty" in (dom.inapplicable(held, RIGHT, arm_pick(2)) or "")
    assert dom.inapplicable(held, LEFT, WAIT) is None


def _env(task: Task, **kw: float) -> TwoArmsEnv:
    env = TwoArmsEnv(cubes=task.n_cubes, grid=10, **kw)  # type: ignore[arg-type]
    env.reset(seed=0, options={"task": task})
    return env


TASK = Task(start=((5.0, 5.0), (0.0, 0.0)), goal=((9.0, 9.0), (1.0, 0.0)), temp=(2.0, 2.0))


def test_a_conflict_is_counted_and_not_executed() -> None:
    env = _env(TASK)
    _, _, _, _, info = env.step((arm_pick(0), arm_pick(0)))
    assert info["conflict"] == "both arms pick A" and info["arm_conflicts"] == 1
    assert env.state == initial_state(TASK)
    env.step((arm_pick(1), arm_pick(0)))  # both at once, no conflict
    assert env.state.held == (1, 0)
    _, _, _, _, info = env.step((arm_place(4, 4), arm_place(4, 4)))
    assert info["conflict"] == "both arms place on (4,4)" and info["arm_conflicts"] == 2
    assert env.state.held == (1, 0)


def test_a_cell_emptied_this_tick_is_not_free_to_the_other_arm() -> None:
    env = _env(TASK)
    env.step((arm_pick(1), arm_pick(0)))  # left holds B, right holds A
    env.step((arm_place(5, 0), WAIT))  # B on the band
    _, _, _, _, info = env.step((arm_pick(1), arm_place(5, 0)))
    assert info["inapplicable"][LEFT] is None and env.state.held == (1, 0)
    assert info["inapplicable"][RIGHT] == (
        "right Place(5,0): precondition right.clear(5.0, 0.0) fails"
    )


def test_failures_follow_the_one_arm_rules_on_each_arms_own_attempts() -> None:
    env = TwoArmsEnv(cubes=2, grid=10)
    env.reset(seed=3, options={"task": TASK, "failures": FailureModel(script=(True, False, True))})
    _, _, _, _, info = env.step((arm_pick(1), WAIT))  # left's attempt 0 fails
    assert info["failed"] == [True, False] and env.state == initial_state(TASK)
    _, _, _, _, info = env.step((arm_pick(1), arm_pick(0)))  # left 1 and right 0
    assert info["failed"] == [False, True] and env.state.held == (1, None)
    env.step((WAIT, arm_pick(0)))  # right's attempt 1 succeeds
    _, _, _, _, info = env.step((arm_place(3, 3), arm_place(4, 3)))  # both attempts 2 fail
    assert info["failed"] == [True, True] and env.state.held == (None, None)
    drops = env.state.positions
    assert drops[0] != drops[1] and (3.0, 3.0) not in drops and (4.0, 3.0) not in drops


def test_two_failed_places_never_land_on_one_cell() -> None:
    task = random_task(TwoArmDomain(3).table, 7, np.random.default_rng(0))
    for seed in range(30):
        env = TwoArmsEnv(cubes=7, grid=3, p=0.9)
        env.reset(seed=seed, options={"task": task})
        run = 0
        while run < 40:
            obs, _, term, trunc, info = env.step(expert_joint(env.domain, task, env.state))
            occupied = [p for p in env.state.positions if p is not None]
            assert len(occupied) == len(set(occupied))
            run += 1
            if term or trunc:
                break


def test_passes_gymnasium_check_env_and_is_registered() -> None:
    check_env(TwoArmsEnv(cubes=5, grid=6, p=0.2, q=0.05), skip_render_check=True)
    env = gym.make(ENV_ID, cubes=8, grid=12, split=0.7, p=0.45, q=0.05)
    obs, _ = env.reset(seed=0)
    assert obs["positions"].shape == (8, 2) and obs["reach"].tolist() == [[0, 8], [3, 11]]
    assert env.unwrapped.max_steps == 20 * 8 + 100  # type: ignore[attr-defined]


def test_the_task_is_observed_at_reset_only_and_state_of_reads_observations() -> None:
    env = TwoArmsEnv(cubes=3, grid=10)
    obs, _ = env.reset(seed=1)
    assert (obs["goals"] >= 0).all() and (obs["buffer"] >= 0).all()
    obs, *_ = env.step(
        (arm_pick(0), WAIT)
        if env.domain.reaches(LEFT, env.state.positions[0] or (0, 0))
        else (WAIT, arm_pick(0))
    )
    assert (obs["goals"] == -1).all() and (obs["buffer"] == -1).all()
    assert state_of(obs) == env.state


def test_same_seed_same_episode() -> None:
    env = TwoArmsEnv(cubes=6, grid=10, p=0.3, q=0.1)
    a = run_episode(env, TwoArmExpert(env.domain), seed=5, keep=True)
    b = run_episode(env, TwoArmExpert(env.domain), seed=5, keep=True)
    assert a.states == b.states and a.actions == b.actions


@pytest.mark.parametrize(
    ("n", "g", "split", "p", "q"),
    [(4, 10, 0.6, 0.0, 0.0), (12, 10, 0.5, 0.2, 0.05), (24, 16, 0.7, 0.45, 0.05)],
)
def test_expert_solves_without_conflicts_and_never_beats_the_bound(
    n: int, g: int, split: float, p: float, q: float
) -> None:
    env = TwoArmsEnv(cubes=n, grid=g, split=split, p=p, q=q)
    for seed in range(8):
        ep = run_episode(env, TwoArmExpert(env.domain), seed=seed, keep=True)
        assert ep.success and ep.extras["arm_conflicts"] == 0 and ep.extras["inapplicable"] == 0
        assert ep.steps >= makespan_lower_bound(env.domain, ep.task, ep.states[0])


def test_a_cube_no_arm_carries_alone_is_handed_over_through_the_band() -> None:
    dom = TwoArmDomain(10, 0.6)
    task = Task(start=((0.0, 0.0),), goal=((9.0, 9.0),), temp=(2.0, 2.0))
    env = TwoArmsEnv(cubes=1, grid=10)
    ep = run_episode(env, TwoArmExpert(dom), seed=0, task=task, keep=True)
    assert ep.success and ep.steps == 4 == makespan_lower_bound(dom, task, initial_state(task))
    left_place = ep.actions[1][LEFT]
    assert left_place.kind is Op.PLACE and dom.in_band(left_place.target or (0, 0))
    assert ep.actions[2][RIGHT] == arm_pick(0)


def test_the_thesis_swap_with_one_arm_per_cube_at_p_045() -> None:
    """A and B each reachable by one arm only, goals swapped: two handovers, under failures."""
    task = Task(start=((1.0, 4.0), (8.0, 4.0)), goal=((8.0, 4.0), (1.0, 4.0)), temp=(5.0, 0.0))
    env = TwoArmsEnv(cubes=2, grid=10, p=0.45)
    for seed in range(100):
        ep = run_episode(env, TwoArmExpert(env.domain), seed=seed, task=task, keep=True)
        assert ep.success and ep.extras["arm_conflicts"] == 0


def test_one_arm_at_a_time_never_moves_both_arms() -> None:
    env = TwoArmsEnv(cubes=8, grid=10, p=0.2)
    pol = TwoArmExpert(env.domain, concurrent=False, label="one-arm")
    ep = run_episode(env, pol, seed=2, keep=True)
    assert ep.success and all(Op.WAIT in (a.kind, b.kind) for a, b in ep.actions)
    assert solved(ep.task, ep.states[-1])


class _Scripted:
    """A policy that repeats ``joint(state)``: a loop of its own, for the livelock rule."""

    name = "scripted"

    def __init__(self, joint: object) -> None:
        self.joint = joint

    def reset(self, task: Task) -> None:
        pass

    def act(self, obs: object) -> object:
        return self.joint(state_of(obs))  # type: ignore[operator]


def test_a_policy_that_parks_and_re_picks_forever_ends_in_a_reported_livelock() -> None:
    task = Task(start=((1.0, 1.0), (8.0, 8.0)), goal=((8.0, 1.0), (1.0, 8.0)), temp=(5.0, 5.0))
    env = TwoArmsEnv(cubes=2, grid=10)  # budget 140 ticks
    loop = _Scripted(lambda s: (arm_pick(0) if s.held[LEFT] is None else arm_place(1, 1), WAIT))
    ep = run_episode(env, loop, seed=0, task=task, keep=True)
    # pick, place back, ... the sixth unperturbed pick from the same state runs nothing
    assert not ep.success and ep.steps == 11 and ep.extras["livelocks"] == 1
    assert ep.infos[-1]["livelock"].startswith("no progress:") and ep.states[-1] == ep.states[0]
    idle = run_episode(env, _Scripted(lambda s: (WAIT, WAIT)), seed=0, task=task)
    assert not idle.success and idle.steps == 6 and idle.extras["livelocks"] == 1
    patient = TwoArmsEnv(cubes=2, grid=10, livelock=1000)
    assert run_episode(patient, loop, seed=0, task=task).steps == patient.max_steps


def test_retries_after_failures_and_pushes_are_no_livelock() -> None:
    """The same pick from the same state while the failure model keeps failing it is the
    world's doing, not a loop of the policy's: the episode runs to its budget."""
    task = Task(start=((1.0, 1.0),), goal=((2.0, 1.0),), temp=(5.0, 5.0))
    env = TwoArmsEnv(cubes=1, grid=10, max_steps=30)
    always = FailureModel(script=(True,) * 30)
    ep = run_episode(
        env,
        _Scripted(lambda s: (arm_pick(0), WAIT)),
        seed=0,
        task=task,
        options={"failures": always},
    )
    assert not ep.success and ep.steps == 30 and ep.extras["livelocks"] == 0
    assert ep.extras["failures"] == 30


def test_crowded_band_starts_leave_a_handover_only_goal_cells_of_the_band() -> None:
    dom = TwoArmDomain(3, 0.5)  # the band: column 1, three cells
    rng = np.random.default_rng(0)
    for n in (3, 4, 4, 3, 4):
        task, state = crowded_band_start(dom, n, rng)
        check_state(dom, task, state)
        goals = {(g[0], g[1]) for g in task.goal}
        occ = {(p[0], p[1]) for p in state.positions if p is not None}
        free = [c for c in dom.band_cells() if c not in occ]
        assert free and set(free) <= goals and (task.temp[0], task.temp[1]) not in occ
        assert any(
            h is not None and not dom.reaches(a, task.goal[h]) for a, h in enumerate(state.held)
        )
        ep = run_episode(
            TwoArmsEnv(cubes=n, grid=3, split=0.5),
            TwoArmExpert(dom),
            seed=0,
            task=task,
            options={"state": state},
        )
        assert ep.success
    with pytest.raises(NeuroplannerError, match="no crowded-band state"):
        crowded_band_start(TwoArmDomain(10, 0.5), 2, rng, tries=50)


def test_a_handover_retried_after_failed_places_is_no_livelock() -> None:
    """Seed 50,473 at N 2, p 0.45: the right arm's place fails again and again, each drop lands
    B somewhere else, and the left arm hands B over from the same state each time: progress
    attempts that chance undoes, not a loop (a count that ignored the drops ended it at 33)."""
    env = TwoArmsEnv(cubes=2, grid=10, split=0.6, p=0.45)
    ep = run_episode(env, TwoArmExpert(env.domain), seed=50_473)
    assert ep.success and ep.extras["livelocks"] == 0 and ep.steps > 33
