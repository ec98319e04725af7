"""Blocksworld towers on the Panda (``PandaStack-v0``): the planner's actions run as motions,
``on`` relations read back from poses, infeasible commands refused before they are sent."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("pybullet")

import neuroplanner  # noqa: F401  (registers the envs)
from neuroplanner.evaluation.panda_towers import run_tower_episode
from neuroplanner.evaluation.rollout import clopper_pearson_lower
from neuroplanner.world.panda.perception import CubeReport, Status, perceive
from neuroplanner.world.panda.towers import (
    ENV_ID,
    PandaStack,
    random_tower_task,
    read_towers,
)
from neuroplanner.world.panda.vision import Camera
from neuroplanner.world.stacking.env import ExpertPolicy
from neuroplanner.world.stacking.state import TABLE, Op, StackAction, StackState, StackTask

NAMES = ("A", "B", "C")


def _task(init: list[list[int]], goal: list[list[int]]) -> StackTask:
    return StackTask(NAMES, StackState.from_towers(3, init), StackState.from_towers(3, goal).below)


def test_a_short_seeded_episode_builds_the_goal_tower() -> None:
    env = PandaStack(cubes=3, p=0.0, probe=True)
    env.reset(seed=0, options={"task": _task([[0], [1], [2]], [[2, 1, 0]])})
    pol = ExpertPolicy()
    pol.reset(env.task)
    while True:
        _, reward, term, trunc, info = env.step(pol.act(env.state))
        if term or trunc:
            break
    assert reward == 1.0 and info["solved"]
    assert env.true_state.towers() == [[2, 1, 0]]  # the physics holds the tower: C, B, A
    assert env.refused == env.sent_infeasible == 0
    assert env.scene.deepest[0] <= 0.003, env.scene.deepest


def test_perception_reads_the_on_relations_of_a_tower_true_poses_and_camera() -> None:
    env = PandaStack(cubes=3, p=0.0)
    task = _task([[1, 2, 0]], [[0], [1], [2]])
    env.reset(seed=1, options={"task": task})
    assert read_towers(perceive(env.scene), env.cfg.cube) == task.init
    seen = Camera().perceive(env.scene, np.random.default_rng(0))
    assert read_towers(seen, env.cfg.cube) == task.init


def _report(cube: int, xyz: tuple[float, float, float]) -> CubeReport:
    return CubeReport(cube, Status.ON_CELL, (0, 0), 0.0, 0.0, xyz)


def test_two_cubes_on_one_support_the_better_centred_is_on_it() -> None:
    reports = [
        _report(0, (0.5, 0.0, 0.015)),
        _report(1, (0.512, 0.0, 0.045)),  # 12 mm beside A's centre
        _report(2, (0.49, 0.0, 0.045)),  # 10 mm: the better centred
    ]
    assert read_towers(reports, 0.03).below == (TABLE, TABLE, 0)


def test_a_command_the_arm_cannot_execute_is_refused_and_a_repeat_ends_the_episode() -> None:
    env = PandaStack(cubes=3, p=0.0)
    env.reset(seed=2, options={"task": _task([[0], [1], [2]], [[0, 1, 2]])})
    s = env.scene
    # cube C pushed to the table's far corner, out of the hand's reach
    s.pb.resetBasePositionAndOrientation(
        s.cubes[2], (0.86, 0.46, 0.015), (0, 0, 0, 1), physicsClientId=s.cid
    )
    before = [s.cube_pose(i)[0].copy() for i in range(3)]
    _, _, term, _, info = env.step(StackAction(Op.PICKUP, 2))
    assert info["refused"] and "unreachable" in info["refused"]
    assert not term and env.refused == 1 and env.sent_infeasible == 0
    assert all(np.allclose(s.cube_pose(i)[0], before[i], atol=1e-4) for i in range(3))
    for _ in range(env.towers.livelock):
        _, _, term, _, info = env.step(StackAction(Op.PICKUP, 2))
        if term:
            break
    assert term and info["livelock"] and not info["solved"]


def test_the_env_is_registered_and_meets_the_gymnasium_api() -> None:
    from gymnasium.utils.env_checker import check_env

    env = gym.make(ENV_ID, cubes=3, p=0.0)
    assert isinstance(env.unwrapped, PandaStack)
    check_env(env.unwrapped, skip_render_check=True)


def test_tower_tasks_are_seeded_and_no_tower_is_taller_than_asked() -> None:
    a = [random_tower_task(8, 5, np.random.default_rng(s)) for s in range(50)]
    b = [random_tower_task(8, 5, np.random.default_rng(s)) for s in range(50)]
    assert a == b
    for t in a:
        assert max(len(x) for x in t.init.towers()) <= 5
        assert max(len(x) for x in StackState(t.goal).towers()) <= 5  # type: ignore[arg-type]
    assert any(max(len(x) for x in t.init.towers()) == 5 for t in a)


def test_the_clopper_pearson_bound_matches_its_closed_form_at_all_successes() -> None:
    # k = n: the bound is alpha ** (1 / n)
    assert clopper_pearson_lower(100, 100) == pytest.approx(100 * 0.05 ** (1 / 100), abs=1e-6)
    assert clopper_pearson_lower(95, 100) < 95.0 < clopper_pearson_lower(99, 100)


def test_run_tower_episode_records_what_happened() -> None:
    env = PandaStack(cubes=3, p=0.0)
    rec = run_tower_episode(ExpertPolicy(), env, 3)  # a random 3-cube task of seed 3
    assert rec["success"] == (rec["actions"][-1] == "done")
    assert rec["steps"] == len(rec["actions"]) and rec["refused"] == 0


def test_reproduce_panda_towers_tiny(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import json
    from dataclasses import replace

    from neuroplanner.experiments import registry

    e = replace(registry.NAMED["panda-towers"], run_model="expert", episodes=1, cubes=3, p=0.0)  # type: ignore[type-var]
    e.run(tmp_path, log=lambda s: None)
    rec = json.loads((tmp_path / "results-panda-towers.json").read_text())
    (row,) = rec["rows"]
    assert (row["planner"], row["episodes"], row["cubes"], row["p"]) == ("expert", 1, 3, 0.0)


def test_more_cubes_than_spots_and_no_episodes_are_one_line_errors(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from neuroplanner.cli import main
    from neuroplanner.errors import NeuroplannerError

    with pytest.raises(NeuroplannerError, match="9 spots"):
        PandaStack(cubes=10)
    assert main(["panda", "towers", "--episodes", "0"]) == 2
    assert capsys.readouterr().err.strip().count("\n") == 0


def test_a_cube_no_grasp_reaches_is_pushed_to_where_one_does_then_tidied() -> None:
    from neuroplanner.world.panda.tower_push import Push, plan_push

    env = PandaStack(cubes=3, p=0.0, probe=True)
    env.reset(seed=2, options={"task": _task([[0], [1], [2]], [[0, 1, 2]])})
    s = env.scene
    # cube C beside the arm's base, past the tray's near rim: no top-down grasp reaches it
    # (seed 40093 of the towers table left a cube there)
    s.pb.resetBasePositionAndOrientation(
        s.cubes[2], (0.176, -0.154, 0.015), (0, 0, 0, 1), physicsClientId=s.cid
    )
    env._perceive()
    assert "unreachable" in str(env.planner.plan_pick(s, 2, s.arm_q()))
    push = plan_push(env, 2, env.push)
    assert isinstance(push, Push) and push.line
    _, _, term, _, info = env.step(StackAction(Op.PICKUP, 2))
    assert info["refused"] and "unreachable" in info["refused"]  # the command itself: refused
    # the reflex pushed C, then set it on a spot; the planner's pickup now runs
    assert any(w.startswith("pushed") for _, _, w in info["tidied"]), info["tidied"]
    assert env.pushes >= 1 and env.sent_infeasible == 0 and not term
    assert env.unseated() == [] and env.truth[2].tilt < 10.0
    _, _, _, _, info = env.step(StackAction(Op.PICKUP, 2))
    assert info["refused"] is None and env.true_state.held == 2
    assert env.scene.deepest[0] <= 0.003, env.scene.deepest


def test_a_push_whose_every_path_is_blocked_is_not_made() -> None:
    from neuroplanner.world.panda.feasibility import Infeasible
    from neuroplanner.world.panda.tower_push import PushConfig, plan_push

    env = PandaStack(cubes=3, p=0.0)
    env.reset(seed=2, options={"task": _task([[0], [1], [2]], [[0, 1, 2]])})
    s = env.scene
    s.pb.resetBasePositionAndOrientation(
        s.cubes[2], (0.176, -0.154, 0.015), (0, 0, 0, 1), physicsClientId=s.cid
    )
    env._perceive()
    # pushes of 1 cm only: none leaves the zone where no top-down grasp reaches
    got = plan_push(env, 2, PushConfig(distances=(0.01,)))
    assert isinstance(got, Infeasible) and got.reason.startswith("no push")
    assert np.allclose(s.cube_pose(2)[0], (0.176, -0.154, 0.015), atol=1e-4)
