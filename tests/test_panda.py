"""The simulated Panda world: primitives, perception, feasibility, env, harness (headless)."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

pytest.importorskip("pybullet")

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import FailureModel, pick, place
from neuroplanner.world.panda.feasibility import Infeasible, motion_planner
from neuroplanner.world.panda.perception import Status, report
from neuroplanner.world.panda.primitives import (
    Arm,
    MotionConfig,
    execute_pick,
    execute_place,
)
from neuroplanner.world.panda.scene import SceneConfig, shared_scene

CFG, MOTION = SceneConfig(), MotionConfig()


@pytest.fixture()
def scene():
    s = shared_scene(CFG, 2)
    s.layout([(2, 3), (7, 6)])
    Arm(s, MOTION).hold()
    s.step(5)
    return s


def _pick(scene, cube: int) -> Arm:
    arm = Arm(scene, MOTION)
    plan = motion_planner(CFG, 2, MOTION).plan_pick(scene, cube, scene.arm_q())
    assert not isinstance(plan, Infeasible), plan
    execute_pick(arm, plan)
    return arm


def test_pick_lifts_the_cube(scene) -> None:
    _pick(scene, 0)
    r = report(scene, 0)
    assert r.status is Status.HELD
    assert r.xyz[2] > CFG.cube / 2 + 0.05  # lifted 5 cm or more off the table
    assert report(scene, 1).status is Status.ON_CELL  # the other cube did not move


def test_place_puts_the_cube_on_the_cell_within_tolerance(scene) -> None:
    arm = _pick(scene, 0)
    mp = motion_planner(CFG, 2, MOTION)
    plan = mp.plan_place(scene, 0, (5.0, 1.0), arm.ee(), arm.hand_yaw(), scene.arm_q())
    assert not isinstance(plan, Infeasible), plan
    execute_place(arm, plan)
    r = report(scene, 0)
    assert r.status is Status.ON_CELL and r.cell == (5, 1)
    assert r.offset < 0.005  # within 5 mm of the cell's centre (a cell is 50 mm)
    assert r.tilt < 2.0


def test_perception_reports_cubes_not_flat_on_one_cell(scene) -> None:
    pb, c = scene.pb, scene.cid
    h = CFG.cube / 2

    def put(xy, z=h, orn=(0, 0, 0, 1)) -> Status:
        x, y = scene.cell_xy(xy)
        pb.resetBasePositionAndOrientation(scene.cubes[0], (x, y, z), orn, physicsClientId=c)
        return report(scene, 0).status

    assert put((4.5, 3)) is Status.BETWEEN
    assert put((-0.6, 3)) is Status.OFF_GRID
    assert put((7, 6), z=3 * h) is Status.STACKED  # on cube B
    assert put((4, 4), orn=pb.getQuaternionFromEuler((0.5, 0, 0))) is Status.TILTED
    assert put((4, 4), z=-0.3) is Status.OFF_TABLE
    assert put((4, 4)) is Status.ON_CELL


def test_an_infeasible_place_is_not_executed_and_comes_back_as_feedback() -> None:
    from neuroplanner.world.panda.env import PandaSwap

    env = PandaSwap(p=0.0)
    env.reset(seed=1, options={"obstacles": [(4, 4)]})
    start = env.state
    env.step(pick(0))
    _, _, _, _, info = env.step(place(4, 4))  # onto the obstacle
    assert info["infeasible"] is not None and "obstacle" in info["infeasible"]
    assert env.state.held == 0 and info["failed"] is False  # still held: nothing was done
    assert env.infeasible_commands == 1
    assert start.positions[1] == env.state.positions[1]


def test_feedback_moves_the_temp_cell_off_an_obstacle() -> None:
    from neuroplanner.world.panda.env import PandaSwap

    env = PandaSwap(p=0.0, obstacle_on_temp=True, feedback=True)
    obs, info = env.reset(seed=3)
    task = env.unwrapped.task
    old, new = info["temp_moved"]
    assert old == task.temp and tuple(obs[-2:]) == new != task.temp
    assert env.unwrapped.place_feasible(new) is None
    assert env.unwrapped.place_feasible(task.temp) is not None  # the obstacle is there


def test_same_interface_as_cubeswap_and_registered() -> None:
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    from neuroplanner.world.env import CubeSwap

    env = gym.make("neuroplanner/PandaSwap-v0", p=0.0).unwrapped
    ref = CubeSwap()
    assert env.observation_space == ref.observation_space
    assert env.action_space == ref.action_space
    check_env(env, skip_render_check=True)


def _episode(seed: int, p: float) -> list[tuple]:
    from neuroplanner.world.expert import Expert
    from neuroplanner.world.panda.env import PandaSwap

    env = PandaSwap(p=p)
    env.reset(seed=seed)
    ex = Expert(env.domain)
    ex.reset(env.task)
    out = []
    for _ in range(60):
        a = ex.act(env.state)
        _, r, term, trunc, info = env.step(a)
        out.append((str(a), info["perturbation"], info["outcome"], tuple(env.reports[0].xyz)))
        if term or trunc:
            return out + [r]
    return out


def test_episodes_are_deterministic_whatever_ran_before() -> None:
    first = _episode(4, 0.45)
    _episode(5, 0.45)  # another episode in the same physics client
    assert _episode(4, 0.45) == first


def test_expert_and_network_swap_on_the_panda_headless() -> None:
    from neuroplanner.evaluation.closed_loop import run_episodes, swap_condition
    from neuroplanner.evaluation.policies import NetworkPolicy, expert_policy
    from neuroplanner.online.planner import load_planner
    from neuroplanner.world.domain import Domain
    from neuroplanner.world.encoding import Encoding

    cond = swap_condition(FailureModel(0.2), 2, 7, 60, world="panda")
    recs = run_episodes(expert_policy(Encoding(Domain())), cond)
    assert all(r.success for r in recs)
    net = NetworkPolicy(load_planner("models/swap-memory", shield=False, batch=2))
    recs = run_episodes(net, cond)
    assert all(r.success for r in recs)


def test_world_panda_without_pybullet_says_how_to_install(monkeypatch) -> None:
    from neuroplanner.evaluation.panda_worlds import swap_env

    monkeypatch.setitem(sys.modules, "pybullet", None)
    with pytest.raises(NeuroplannerError, match=r"pip install 'neuroplanner\[sim\]'"):
        swap_env("panda")
    assert swap_env("grid") == ("neuroplanner/CubeSwap-v0", {})


def test_perturbed_place_drop_lets_the_cube_fall_where_it_falls() -> None:
    from neuroplanner.world.panda.env import PandaSwap

    env = PandaSwap(p=0.0, tidy=False)
    env.reset(seed=2)
    env.step(pick(0))
    env.failures = FailureModel(script=(True, True))  # perturb the next attempt
    env.perturb = type(env.perturb)(place_kinds=("drop",), drop_at=(0.3, 0.3))
    target = (9.0, 9.0) if env.state.positions[1] != (9.0, 9.0) else (0.0, 0.0)
    _, _, _, _, info = env.step(place(*target))
    assert info["perturbation"] == "drop"
    assert info["failed"] and info["outcome"].startswith("dropped")
    assert env.state.held is None
    assert math.isfinite(env.log[-1]["landing_dist"]) and env.log[-1]["landing_dist"] > 1.0
    assert np.all(np.isfinite(env.reports[0].xyz))


def test_cli_world_panda_without_pybullet_is_one_line_exit_2(monkeypatch, capsys) -> None:
    from neuroplanner.cli import main

    monkeypatch.setitem(sys.modules, "pybullet", None)
    rc = main(["rollout", "expert", "--world", "panda", "--episodes", "1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "pip install 'neuroplanner[sim]'" in err[0]


def test_cli_rollout_on_the_panda(capsys) -> None:
    from neuroplanner.cli import main

    rc = main(["rollout", "expert", "--world", "panda", "--episodes", "2", "--p", "0.2", "--json"])
    import json

    rows = json.loads(capsys.readouterr().out)
    assert rc == 0 and rows[0]["success"] == 100.0 and rows[0]["episodes"] == 2
    assert rows[0]["condition"].endswith(" panda")  # the table names the world it ran in


def test_panda_verb_refuses_a_mistake_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    from neuroplanner.cli import main

    for argv in (["outcomes", "--episodes", "0"], ["table", "--worlds", "mars", "--episodes", "1"]):
        assert main(["panda", *argv]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "error:" in err
