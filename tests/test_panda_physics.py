"""The Panda world's physics is the world: it persists between primitives, disturbances are
pushes through the simulator, no cube sinks into another body by more than 3 mm."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet")

from neuroplanner.evaluation.panda_rearrange import run_panda_episode
from neuroplanner.world.domain import FailureModel, Task, pick, place
from neuroplanner.world.panda.perception import Status
from neuroplanner.world.panda.rearrange_env import (
    PandaRearrange,
    spaced,
    spaced_task,
)
from neuroplanner.world.rearrange import check_task
from neuroplanner.world.rearrange_env import ExpertPolicy, state_of

TWO = Task(start=((2.0, 2.0), (6.0, 6.0)), goal=((2.0, 6.0), (6.0, 2.0)), temp=(8.0, 8.0))


def test_a_push_between_steps_stays_in_the_world() -> None:
    """A cube shoved through the simulator between two steps is where the shove left it
    when the next primitive has run: the scene is not rebuilt from a snapshot."""
    env = PandaRearrange(cubes=2, p=0.0, feedback=False, tidy=False)
    env.reset(seed=0, options={"task": TWO})
    s = env.scene
    s.pb.resetBaseVelocity(s.cubes[1], (0.0, 0.9, 0.0), (0, 0, 0), physicsClientId=s.cid)
    obs, *_, info = env.step(pick(0))
    assert env.restores == 0
    pushed = info["reports"][1]
    assert pushed.xyz[1] > s.cell_xy((6, 6))[1] + 0.02  # slid at least 2 cm along +y
    assert state_of(obs).positions[1] != (6.0, 6.0)


def test_a_disturbance_is_a_push_the_planner_sees() -> None:
    env = PandaRearrange(cubes=2, p=0.0, q=0.99, feedback=False, tidy=False)
    env.reset(seed=3, options={"task": TWO})
    obs, *_, info = env.step(pick(0))
    assert info["disturbed"] == 1  # the only cube on the table
    r = info["reports"][1]
    assert r.status is not Status.HELD
    assert np.hypot(*np.subtract(r.xyz[:2], env.scene.cell_xy((6, 6)))) > 0.01
    assert state_of(obs).positions[1] == (float(r.cell[0]), float(r.cell[1]))


def test_no_cube_sinks_into_anything_by_more_than_3_mm() -> None:
    """Every simulator step of a short episode whose picks and places are all perturbed
    (offset grasps, drops in transport, releases too high) is probed."""
    env = PandaRearrange(cubes=3, p=0.0, max_steps=8, feedback=False)
    s = env.scene
    s.probe, s.deepest = True, (0.0, "")
    try:
        rec = run_panda_episode(
            ExpertPolicy(env.domain), env, 5, options={"failures": FailureModel(0.99)}
        )
    finally:
        s.probe = False
    kinds = {e["perturbation"] for e in env.log}
    assert {"offset", "drop"} <= kinds or {"offset", "high"} <= kinds, kinds
    assert rec["steps"] >= 4
    assert s.deepest[0] <= 0.003, s.deepest


def test_the_probe_sees_a_cube_sunk_into_the_table() -> None:
    env = PandaRearrange(cubes=2, p=0.0, feedback=False)
    env.reset(seed=0, options={"task": TWO})
    s = env.scene
    x, y = s.cell_xy((2, 2))
    s.pb.resetBasePositionAndOrientation(
        s.cubes[0], (x, y, s.cfg.cube / 2 - 0.006), (0, 0, 0, 1), physicsClientId=s.cid
    )
    s.pb.performCollisionDetection(physicsClientId=s.cid)
    depth, where = s.penetration()
    assert depth == pytest.approx(0.006, abs=0.0015) and where == "cube 0 into the table"


def test_a_spaced_task_for_twelve_cubes_is_built_fast() -> None:
    env = PandaRearrange(cubes=12, p=0.0, feedback=False)
    env.reset(seed=41002)
    assert env.task is not None and spaced(env.task)
    check_task(env.domain, env.task)
    rng = np.random.default_rng(0)
    for _ in range(5):
        t = spaced_task(env.domain, 12, rng)
        assert spaced(t)
        check_task(env.domain, t)


def test_place_after_push_plan_uses_current_pose() -> None:
    """The planner's next command meets the pushed world: a place on the cell the cube was
    pushed onto is refused as taken."""
    env = PandaRearrange(cubes=2, p=0.0, tidy=False)
    env.reset(seed=0, options={"task": TWO})
    s = env.scene
    env.step(pick(0))
    x, y = s.cell_xy((2, 6))
    s.pb.resetBasePositionAndOrientation(
        s.cubes[1], (x, y, s.cfg.cube / 2), (0, 0, 0, 1), physicsClientId=s.cid
    )
    *_, info = env.step(place(2, 6))
    assert info["infeasible"] is not None and "cube B" in info["infeasible"]


def _pillar_episode(path_cfg):
    from neuroplanner.world.panda.paths import PathChecker, PathConfig
    from neuroplanner.world.panda.scene import SceneConfig

    env = PandaRearrange(
        cubes=1, p=0.0, scene=SceneConfig(obstacle_height=0.25), feedback=False, tidy=False
    )
    env.paths = PathChecker(env.planner, PathConfig(**path_cfg))
    task = Task(start=((5.0, 0.0),), goal=((5.0, 9.0),), temp=(1.0, 1.0))
    env.reset(seed=0, options={"task": task, "obstacles": [(5, 5)]})
    s, touched = env.scene, []
    step = s.step

    def probed(n: int = 1) -> None:
        for _ in range(n):
            step()
            touched.extend(s.pb.getContactPoints(s.robot, s.obstacles[0], physicsClientId=s.cid))

    s.step = probed  # type: ignore[method-assign]
    try:
        infos = [env.step(a)[-1] for a in (pick(0), place(5, 9))]
    finally:
        del s.step
    return env, infos, touched


def test_a_transport_that_would_hit_a_pillar_is_planned_around_it() -> None:
    """A 25 cm pillar between a cube and its goal: the straight joint-space transport would
    sweep the hand through it; RRT-Connect (OMPL) finds a way around, checked along the whole
    path, and the arm never touches the pillar. Without the planner the command is refused
    with the reason, as feedback."""
    pytest.importorskip("ompl")
    env, infos, touched = _pillar_episode({})
    assert [i["infeasible"] for i in infos] == [None, None]
    assert env.paths.rrt_calls == env.paths.rrt_found == 1
    assert infos[1]["outcome"] == "on target" and not touched
    env, infos, _ = _pillar_episode({"rrt": False})
    assert infos[1]["infeasible"] == "collision: on the way the arm would touch obstacle 0"


def test_the_camera_sees_the_cells_and_a_hidden_cube_keeps_its_last_estimate() -> None:
    env = PandaRearrange(cubes=4, p=0.0, feedback=False, perception="camera")
    env.reset(seed=3)
    assert [r.cell for r in env.reports] == [r.cell for r in env.truth]
    assert all(r.status is Status.ON_CELL and not r.occluded for r in env.reports)
    for a, b in zip(env.reports, env.truth, strict=True):
        assert np.abs(np.subtract(a.xyz, b.xyz)).max() < 0.005  # depth noise 1 mm
    s = env.scene
    s.pb.resetBasePositionAndOrientation(
        s.cubes[0], (5.0, 5.0, -1.0), (0, 0, 0, 1), physicsClientId=s.cid
    )
    env._perceive()
    assert env.reports[0].occluded and env.truth[0].status is Status.OFF_TABLE
    assert env.percept_wrong == 1  # the camera still has it where it was


def test_domain_randomization_draws_per_episode_and_is_applied() -> None:
    env = PandaRearrange(cubes=2, p=0.0, feedback=False, randomize=True, perception="camera")
    env.reset(seed=1, options={"task": TWO})
    first, cam = env.dynamics, env.camera.cam  # type: ignore[union-attr]
    s = env.scene
    info = s.pb.getDynamicsInfo(s.cubes[0], -1, physicsClientId=s.cid)
    assert info[0] == pytest.approx(first[1]) and info[1] == pytest.approx(first[0])
    env.reset(seed=2, options={"task": TWO})
    assert env.dynamics != first and env.camera.cam != cam  # type: ignore[union-attr]
    env.reset(seed=1, options={"task": TWO})
    assert env.dynamics == first and env.camera.cam == cam  # type: ignore[union-attr]
    plain = PandaRearrange(cubes=2, p=0.0, feedback=False)
    plain.reset(seed=1, options={"task": TWO})
    s = plain.scene  # the default cube edge's scene (a randomized edge has its own)
    assert s.pb.getDynamicsInfo(s.cubes[0], -1, physicsClientId=s.cid)[0] == pytest.approx(0.05)


def test_the_camera_sees_which_cube_rests_on_which() -> None:
    from neuroplanner.world.panda.vision import on_relations

    env = PandaRearrange(cubes=3, p=0.0, feedback=False, perception="camera")
    env.reset(
        seed=0,
        options={
            "task": Task(
                ((2.0, 2.0), (6.0, 6.0), (4.0, 8.0)),
                ((2.0, 6.0), (6.0, 2.0), (8.0, 8.0)),
                (0.0, 9.0),
            )
        },
    )
    s = env.scene
    x, y = s.cell_xy((6, 6))
    s.pb.resetBasePositionAndOrientation(
        s.cubes[0], (x, y, 1.5 * s.cfg.cube + 0.001), (0, 0, 0, 1), physicsClientId=s.cid
    )
    s.step(60)
    env._perceive()
    seen = on_relations(env.reports, s.cfg.cube)
    assert seen == on_relations(env.truth, s.cfg.cube) == {0: 1, 1: None, 2: None}
    assert env.reports[0].status is Status.STACKED


def test_retrying_a_pick_that_perturbations_keep_missing_is_no_livelock() -> None:
    """Every attempt perturbed by a 6 cm grasp offset (the hand closes on the table beside
    the cube): the state never changes, yet retries are the failure model's doing and the
    env does not call them a livelock (refused or unperturbed sends would be)."""
    from neuroplanner.world.panda.executive import PerturbConfig

    env = PandaRearrange(cubes=2, p=0.0, feedback=False, perturb=PerturbConfig(offset=(0.06, 0.06)))
    env.reset(seed=0, options={"task": TWO, "failures": FailureModel(0.99)})
    for _ in range(8):
        *_, term, _, info = env.step(pick(0))
        assert info["perturbation"] == "offset" and info["outcome"] == "missed"
        assert info["livelock"] is None and not term


def test_the_contact_table_names_its_deepest_contact() -> None:
    from neuroplanner.evaluation.panda_contact import ContactConfig, contact_table
    from neuroplanner.experiments.registry import NAMED

    e = NAMED["panda-contact"]  # the README's row: N 4, p 0.45, 10 episodes from 30,000
    assert (e.cubes, e.p, e.episodes, e.seed, e.legacy) == (4, 0.45, 10, 30_000, True)  # type: ignore[attr-defined]
    res = contact_table(ContactConfig(cubes=2, p=0.0, episodes=1, seed=30_000))
    (row,) = res["rows"]
    assert row["seeds"] == "30000-30000" and row["solved"] == 1
    assert 0.0 < row["deepest_mm"] <= 3.0 and row["deepest_where"].startswith("seed 30000: ")
    assert res["markdown"].splitlines()[2].startswith("| default | 2 | 0.0 | 1 (30000-30000) | 1 |")
