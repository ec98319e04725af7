"""The push in the swap and rearrangement worlds (``cell_push.py`` running ``tower_push.py``):
a cube no top-down grasp reaches, between the tray's near rim and the arm's base, is pushed to
where one does and set on a cell; the push's guard stops on the cube's force on the table."""

from __future__ import annotations

import pytest

pytest.importorskip("pybullet")

from neuroplanner.world.domain import Task
from neuroplanner.world.panda.env import PandaSwap
from neuroplanner.world.panda.perception import Status
from neuroplanner.world.panda.primitives import Arm
from neuroplanner.world.panda.tower_push import PushConfig, jammed

# swap seed 10160's task: A's goal (0, 5) is on the grid's row nearest the base
FAR = Task(start=((2.0, 3.0), (0.0, 5.0)), goal=((0.0, 5.0), (2.0, 3.0)), temp=(8.0, 4.0))
NEAR_BASE = (0.193, 0.004)  # where seed 10160's dropped cube came to rest (m, world frame)


def _near_base(push: bool) -> PandaSwap:
    env = PandaSwap(p=0.0, push=push)
    env.reset(seed=1, options={"task": FAR})
    s = env.scene
    s.pb.resetBasePositionAndOrientation(
        s.cubes[0], (*NEAR_BASE, s.cfg.cube / 2), (0, 0, 0, 1), physicsClientId=s.cid
    )
    env._perceive()
    return env


def test_without_the_push_the_cube_by_the_base_stays_out_of_reach() -> None:
    env = _near_base(push=False)
    done = env._tidy(Arm(env.scene, env.motion))
    assert done[0][2].startswith("not tidied: unreachable"), done
    assert env.recoveries == 0 and env.truth[0].status is Status.OFF_GRID


def test_swap_seed_10160_is_solved_by_a_push_with_every_step_under_3_mm() -> None:
    """The episode of the 200-episode swap table that failed (p 0.2): a drop in transport
    leaves A tilted between the near rim and the base; the reflex pushes it along the rim and
    sets it on a cell, and the expert finishes. Every simulator step probed."""
    from neuroplanner.world.expert import Expert

    env = PandaSwap(p=0.2)
    s = env.scene
    s.probe, s.deepest = True, (0.0, "")
    try:
        env.reset(seed=10160)
        ex = Expert(env.domain)
        ex.reset(env.task)
        pushed = []
        for _ in range(30):
            _, _, term, trunc, info = env.step(ex.act(env.state))
            pushed += [w for _, _, w in info.get("tidied") or [] if w.startswith("pushed")]
            if term or trunc:
                break
    finally:
        s.probe = False
    assert pushed and env.recoveries >= 1, pushed
    assert info["is_success"] and env.infeasible_commands == 0
    assert s.deepest[0] <= 0.003, s.deepest


def test_the_guard_stops_a_push_that_sinks_the_cube_into_the_table() -> None:
    env = PandaSwap(p=0.0)
    env.reset(seed=1, options={"task": FAR})
    s, cfg = env.scene, PushConfig()
    assert jammed(s, 0, cfg) == ""  # resting on the table: its weight only
    x, y = s.cell_xy((2, 3))
    s.pb.resetBasePositionAndOrientation(
        s.cubes[0], (x, y, s.cfg.cube / 2 - 0.0025), (0, 0, 0, 1), physicsClientId=s.cid
    )
    s.pb.performCollisionDetection(physicsClientId=s.cid)
    assert "sank" in jammed(s, 0, cfg)
