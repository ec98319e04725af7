"""The rearrangement task on the simulated Panda: interface, episodes, feedback, off-cell cubes."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet")

from neuroplanner.errors import NeuroplannerError
from neuroplanner.evaluation.panda_rearrange import run_panda_episode
from neuroplanner.online.rearrange import load_rearrange_planner
from neuroplanner.world.domain import Domain, Primitive, State, Task, pick
from neuroplanner.world.feedback import Feedback
from neuroplanner.world.panda.rearrange_env import (
    LIVELOCK,
    PandaRearrange,
    feedback_of,
    spaced,
)
from neuroplanner.world.rearrange import optimal_actions, random_state, random_task
from neuroplanner.world.rearrange_env import ExpertPolicy, RearrangeEnv

SWAP = Task(start=((2.0, 2.0), (6.0, 6.0)), goal=((6.0, 6.0), (2.0, 2.0)), temp=(2.0, 8.0))


@pytest.fixture(scope="module")
def planner():
    return load_rearrange_planner("models/rearrange", grid=10)


def test_same_interface_as_rearrange_and_registered() -> None:
    import gymnasium as gym

    env = gym.make("neuroplanner/PandaRearrange-v0", cubes=3, p=0.0).unwrapped
    ref = RearrangeEnv(cubes=3)
    assert env.observation_space == ref.observation_space
    assert env.action_space == ref.action_space
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert isinstance(info["feedback"], Feedback)
    assert spaced(env.task)  # no two task cells side by side (module docstring)


def test_planner_and_expert_rearrange_four_cubes_on_the_panda(planner) -> None:
    env = PandaRearrange(cubes=4, p=0.2, max_steps=60)
    for seed in (3, 4):
        for pol, fb in ((planner, False), (planner, True), (ExpertPolicy(env.domain), False)):
            env.with_feedback = fb
            rec = run_panda_episode(pol, env, seed, fb)
            assert rec["success"], (seed, rec["actions"])
            assert rec["infeasible"] == 0 and rec["inapplicable"] == 0
            assert rec["sim_steps"] > 0 and rec["cpu_s"] > 0


def test_feedback_none_or_empty_decides_exactly_as_before(planner) -> None:
    dom, rng = Domain(10), np.random.default_rng(1)
    for n, k in ((2, 100), (4, 100), (8, 100), (97, 30)):  # 97: a crowded table
        for _ in range(k):
            task, st = random_task(dom, n, rng), random_state(dom, n, rng)
            planner.reset(task)
            assert planner.act(st, feedback=Feedback()) == planner.act(st)


def test_feedback_masks_infeasible_cells_and_cubes(planner) -> None:
    dom, rng = Domain(10), np.random.default_rng(2)
    for _ in range(200):
        task, st = random_task(dom, 4, rng), random_state(dom, 4, rng)
        planner.reset(task)
        a = planner.act(st)
        if a.kind is Primitive.PLACE:
            assert a.target is not None
            fb = Feedback.of(cells=[a.target])
            b = planner.act(st, feedback=fb)
            assert b.kind is Primitive.PLACE and b.target is not None
            assert (int(b.target[0]), int(b.target[1])) not in fb.cells
            assert dom.is_free(st, b.target)
        elif a.kind is Primitive.PICK:
            b = planner.act(st, feedback=Feedback.of(cubes=[a.cube]))
            assert b != a and b.kind is not Primitive.PLACE


def test_feedback_parks_off_obstacles(planner) -> None:
    """A swap with obstacles on the buffer and on the cell beside it where the planner parks
    when nothing is in the way (1, 8): with feedback no command is refused and the swap is
    solved; without, the planner sends Place(1,8), the arm refuses, and the planner (its input
    unchanged) sends it again: the env ends the episode at the sixth identical command from
    the same state, with a report, rather than run out the budget. The expert, which parks
    on the buffer, does the same there."""
    env = PandaRearrange(cubes=2, p=0.0, max_steps=40)
    free = run_panda_episode(planner, env, 0, False, options={"task": SWAP, "obstacles": []})
    assert free["actions"][1] == "Place(1,8)" and free["success"]
    opts = {"task": SWAP, "obstacles": [(2, 8), (1, 8)]}
    env.with_feedback = True
    rec = run_panda_episode(planner, env, 0, True, options=opts)
    assert rec["success"] and rec["infeasible"] == 0
    assert not {"Place(2,8)", "Place(1,8)"} & set(rec["actions"])
    env.with_feedback = False
    for pol, cell in ((planner, "Place(1,8)"), (ExpertPolicy(env.domain), "Place(2,8)")):
        rec = run_panda_episode(pol, env, 0, False, options=opts)
        assert not rec["success"] and rec["infeasible"] == LIVELOCK - 1
        assert rec["actions"][1:] == [cell] * LIVELOCK
        assert rec["livelock"] == f"no progress: {cell} sent {LIVELOCK} times from the same state"


def test_env_feedback_reports_taken_cells_and_refused_commands() -> None:
    env = PandaRearrange(cubes=2, p=0.0, max_steps=20)
    env.reset(seed=0, options={"task": SWAP, "obstacles": [(2, 8)]})
    _, _, _, _, info = env.step(pick(0))
    fb = feedback_of(info)
    assert (2, 8) in fb.cells  # the obstacle
    assert (6, 6) in fb.cells  # cube B
    assert (5, 5) not in fb.cells and (4, 4) not in fb.cells
    from neuroplanner.world.domain import place

    _, _, _, _, info = env.step(place(2.0, 8.0))
    assert info["infeasible"] is not None and env.infeasible_commands == 1


def test_border_cells_are_feasible_for_a_held_cube() -> None:
    """What ``PandaRearrange.unplaceable`` relies on to skip cells far from every body."""
    env = PandaRearrange(cubes=1, p=0.0)
    env.reset(seed=0, options={"task": Task(((5.0, 5.0),), ((4.0, 4.0),), (6.0, 6.0))})
    env.step(pick(0))
    env._restore()
    g = env.domain.grid
    border = [(i, j) for i in range(g) for j in range(g) if i in (0, g - 1) or j in (0, g - 1)]
    from neuroplanner.world.panda.feasibility import Plan
    from neuroplanner.world.panda.primitives import Arm

    arm = Arm(env.scene, env.motion)
    for c in border:
        plan = env.planner.plan_place(
            env.scene, 0, (float(c[0]), float(c[1])), arm.ee(), arm.hand_yaw(), env.scene.arm_q()
        )
        assert isinstance(plan, Plan), (c, plan)


def test_a_cube_off_the_grid_is_re_picked_with_feedback(planner) -> None:
    """Cube A starts off the grid beside its goal (3, 0), against the rim; B must move.
    Perception reports A off cell; with feedback the planner re-picks A and solves; projected
    at its nearest cell, A looks placed and the planner says Done on an unsolved table."""
    task = Task(start=((3.0, 0.0), (6.0, 6.0)), goal=((3.0, 0.0), (7.0, 2.0)), temp=(1.0, 8.0))
    opts = {"task": task, "start_xy": [(3.0, -0.65), (6.0, 6.0)]}
    env = PandaRearrange(cubes=2, p=0.0, max_steps=20, tidy=False)
    env.with_feedback = True
    obs, info = env.reset(seed=0, options=opts)
    assert feedback_of(info).off_cell == {0}
    rec = run_panda_episode(planner, env, 0, True, options=opts)
    assert rec["success"], rec["actions"]
    assert "PickA()" in rec["actions"] and rec["off_cell"] >= 1
    env.with_feedback = False
    rec = run_panda_episode(planner, env, 0, False, options=opts)
    assert not rec["success"] and rec["actions"][-1] == "Done()"


def test_off_cell_cube_planned_like_a_cube_on_a_neutral_cell(planner) -> None:
    """No physics: a table cube off-cell (feedback) decides as the expert would with that
    cube on a free cell that is nobody's start, goal or buffer (the cell under it infeasible),
    also when every other cube is placed (then the projection says Done)."""
    dom, rng = Domain(10), np.random.default_rng(3)
    for k in range(150):
        n = (2, 4, 8)[k % 3]
        task = random_task(dom, n, rng)
        c = int(rng.integers(n))
        st = State(task.goal, None) if k % 2 else random_state(dom, n, rng, p_held=0.0)
        x = st.positions[c]
        assert x is not None
        used = {*st.positions, *task.goal, *task.start, task.temp}
        neutral = next(
            (float(i), float(j)) for i in range(10) for j in range(10) if (i, j) not in used
        )
        ref = State(tuple(neutral if i == c else q for i, q in enumerate(st.positions)))
        best = [a for a in optimal_actions(dom, task, ref) if a.target != x]
        planner.reset(task)
        assert planner.act(st, feedback=Feedback.of(cells=[x], off_cell=[c])) in best
        if k % 2:
            assert planner.act(st).kind is Primitive.DONE  # what the projection gets


def test_feedback_errors_are_one_line() -> None:
    with pytest.raises(NeuroplannerError, match="off the 10x10 grid"):
        Feedback.of(cells=[(10, 0)]).cell_ids(10)
    with pytest.raises(NeuroplannerError, match=r"disturbance probability 1.5 is out of range"):
        PandaRearrange(cubes=2, q=1.5)
    with pytest.raises(NeuroplannerError, match="no spaced task for 49 cubes on a 10 x 10 grid"):
        PandaRearrange(cubes=49).reset(seed=0)


def test_rearrange_table_and_cli(capsys) -> None:
    from neuroplanner.cli import main
    from neuroplanner.evaluation.panda_rearrange import PandaRearrangeConfig, rearrange_table

    res = rearrange_table(
        PandaRearrangeConfig(cubes=(2,), ps=(0.0,), episodes=1, planners=("model", "expert"))
    )
    assert [r["success"] for r in res["rows"]] == [100.0, 100.0]
    assert "| model | panda | 2 | 0.0 | 1 | 100.0 |" in res["markdown"]
    assert main(["panda", "rearrange", "--worlds", "nowhere", "--episodes", "1"]) == 2
    assert "unknown world 'nowhere'" in capsys.readouterr().err


def test_cli_rollout_rearrangement_on_the_panda(capsys) -> None:
    import json

    from neuroplanner.cli import main

    argv = ["rollout", "models/rearrange", "--world", "panda", "--cubes", "2", "--p", "0"]
    rc = main([*argv, "--episodes", "1", "--baseline", "expert", "--json"])
    rows = json.loads(capsys.readouterr().out)["rows"]
    assert rc == 0 and [r["planner"] for r in rows] == ["model+feedback", "expert"]
    assert all(r["success"] == 100.0 and r["infeasible_commands"] == 0 for r in rows)
    rc = main([*argv, "--grid", "16", "--episodes", "1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        rc == 2 and len(err) == 1 and "--grid does not apply to the panda-rearrange world" in err[0]
    )


def test_a_cube_flung_past_the_reach_in_a_far_corner_is_picked_again() -> None:
    """Seed 30016 at N = 8, p 0.45: a dropped cube came to rest off the grid beyond the far
    corner cell (9, 0), 0.806 m from the base, past the hand's top-down reach (0.803 m); no
    grasp at its centre converges, and the cube was lost to every planner. A grasp a few mm
    nearer the base holds it: it is picked and set on (9, 0)."""
    from neuroplanner.world.domain import place
    from neuroplanner.world.panda.feasibility import (
        CheckConfig,
        Infeasible,
        Plan,
        motion_planner,
    )

    task = Task(start=((9.0, 0.0), (3.0, 6.0)), goal=((9.0, 0.0), (5.0, 8.0)), temp=(1.0, 2.0))
    opts = {"task": task, "start_xy": [(9.566, -0.063), (3.0, 6.0)]}
    env = PandaRearrange(cubes=2, p=0.0, max_steps=20, tidy=False)
    _, info = env.reset(seed=0, options=opts)
    x, y, _ = env.reports[0].xyz
    assert np.hypot(x, y) > 0.805 and env.reports[0].status == "off grid"
    assert isinstance(env.planner.plan_pick(env.scene, 0, env.scene.arm_q()), Plan)
    assert 0 not in feedback_of(info).cubes
    centred = motion_planner(env.cfg, 2, env.motion, CheckConfig(reach_shifts=()))
    before = centred.plan_pick(env.scene, 0, env.scene.arm_q())  # the grasp at the centre only
    assert isinstance(before, Infeasible) and "inverse kinematics" in str(before)
    _, _, _, _, info = env.step(pick(0))
    assert info["infeasible"] is None and info["outcome"] == "held"
    _, _, _, _, info = env.step(place(9.0, 0.0))
    assert info["outcome"] == "on target" and env.reports[0].status == "on cell"


def test_a_cube_dropped_between_two_placed_cubes_is_picked_off_centre() -> None:
    """Seed 30017 at N = 8, p 0.45: a dropped cube came to rest on (5, 6), 7 mm off its
    centre, with placed cubes on (4, 6) and (5, 5). Every grasp at its centre touches one of
    them (by 0.8 mm along x, 6.7 mm along y), and every planner lost the episode; with the
    hand 2-4 mm along its closing axis it is picked, the neighbours stay where they are."""
    from neuroplanner.world.domain import place
    from neuroplanner.world.panda.feasibility import (
        CheckConfig,
        Infeasible,
        Plan,
        motion_planner,
    )

    task = Task(
        start=((5.0, 6.0), (4.0, 6.0), (5.0, 5.0)),
        goal=((2.0, 8.0), (4.0, 6.0), (5.0, 5.0)),
        temp=(8.0, 8.0),
    )
    opts = {"task": task, "start_xy": [(5.138, 5.958), (4.012, 6.004), (4.94, 4.952)]}
    env = PandaRearrange(cubes=3, p=0.0, max_steps=20)
    _, info = env.reset(seed=0, options=opts)
    assert isinstance(env.planner.plan_pick(env.scene, 0, env.scene.arm_q()), Plan)
    assert 0 not in feedback_of(info).cubes
    centred = motion_planner(env.cfg, 3, env.motion, CheckConfig(clear_shifts=()))
    before = centred.plan_pick(env.scene, 0, env.scene.arm_q())  # the grasp at the centre only
    assert isinstance(before, Infeasible) and "collision" in str(before)
    around = [np.array(env.reports[i].xyz) for i in (1, 2)]
    _, _, _, _, info = env.step(pick(0))
    assert info["infeasible"] is None and info["outcome"] == "held"
    for i, xyz in zip((1, 2), around, strict=True):
        assert np.linalg.norm(np.array(env.reports[i].xyz) - xyz) < 0.001
    _, _, _, _, info = env.step(place(2.0, 8.0))
    assert info["outcome"] == "on target"


def test_every_panda_rearrangement_world_is_a_rollout_choice() -> None:
    """The rollout flag's choices and the Panda table's worlds are one list."""
    from neuroplanner.evaluation.panda_rearrange import REARRANGE_WORLDS
    from neuroplanner.evaluation.rollout_configs import PANDA_REARRANGE

    assert set(PANDA_REARRANGE) == set(REARRANGE_WORLDS)
