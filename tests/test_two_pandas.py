"""Two Pandas facing each other across one table: the abstract twin's interface, both arms in
the same physics steps, a handover through the band, the arm-arm check refusing a motion."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pybullet")

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import Task
from neuroplanner.world.harness import run_episode
from neuroplanner.world.twoarms import (
    LEFT,
    RIGHT,
    WAIT,
    Op,
    TwoArmExpert,
    TwoArmsEnv,
    arm_pick,
)
from neuroplanner.world.twopandas.env import TwoPandas
from neuroplanner.world.twopandas.motion import ClashConfig, clash, two_panda_scene

# cube A starts where only the left arm reaches (column 1) and ends where only the right does
# (column 8); cube B the other way round: each must be handed over through the band (4-5)
CROSS = Task(start=((1.0, 2.0), (8.0, 7.0)), goal=((8.0, 2.0), (1.0, 7.0)), temp=(5.0, 9.0))


def test_same_spaces_and_info_keys_as_the_abstract_twin_and_registered() -> None:
    import gymnasium as gym

    env = gym.make("neuroplanner/TwoPandas-v0", cubes=2, p=0.0).unwrapped
    ref = TwoArmsEnv(cubes=2)
    assert isinstance(env, TwoPandas)
    assert env.observation_space == ref.observation_space
    assert env.action_space == ref.action_space
    obs, _ = env.reset(seed=0, options={"task": CROSS})
    assert env.observation_space.contains(obs)
    _, _, _, _, info = env.step((WAIT, WAIT))
    ref.reset(seed=0, options={"task": CROSS})
    _, _, _, _, ref_info = ref.step((WAIT, WAIT))
    assert set(ref_info) <= set(info)
    assert len(info["infeasible"]) == 2 and len(info["feedback"]) == 2
    with pytest.raises(NeuroplannerError, match="no disturbances"):
        TwoPandas(cubes=2, q=0.1)


def test_one_tick_moves_both_arms_in_the_same_physics_steps() -> None:
    env = TwoPandas(cubes=2, p=0.0, feedback=False)
    env.reset(seed=0, options={"task": CROSS})
    s = env.scene
    seen: list[tuple[np.ndarray, np.ndarray]] = []
    s.record_every, s.recorder = (
        1,
        lambda sc: seen.append((sc.arm_q(sc.robots[0]), sc.arm_q(sc.robots[1]))),
    )
    try:
        steps = s.steps
        _, _, _, _, info = env.step((arm_pick(0), arm_pick(1)))
    finally:
        s.recorder = None
    assert info["outcome"] == ["held", "held"] and not info["staggered"]
    assert env.state.held == (0, 1)
    # both arms are under way within the first tenth of the tick's steps, and the tick took
    # as many steps as one arm's motion, not two
    k = len(seen) // 10
    q0 = seen[0]
    assert all(np.abs(seen[k][a] - q0[a]).max() > 1e-3 for a in (0, 1))
    assert len(seen) == s.steps - steps
    assert len(seen) < 1.3 * max(env.motion_steps)


def test_a_handover_through_the_band_on_a_two_cube_task() -> None:
    env = TwoPandas(cubes=2, p=0.0, feedback=False)
    rec = run_episode(env, TwoArmExpert(env.domain), 0, task=CROSS, keep=True)
    assert rec.success, [i["outcome"] for i in rec.infos]
    assert rec.extras["arm_contacts"] == 0 and rec.extras["infeasible"] == 0
    band = {4.0, 5.0}
    # cube A: placed in the band by the left arm, later picked by the right arm
    placed = [
        t
        for t, a in enumerate(rec.actions)
        if a[LEFT].kind is Op.PLACE and a[LEFT].target[0] in band and rec.states[t].held[LEFT] == 0
    ]
    picked = [t for t, a in enumerate(rec.actions) if a[RIGHT] == arm_pick(0)]
    assert placed and picked and placed[0] < picked[-1]


def test_the_motion_layer_refuses_a_motion_that_crosses_the_other_arm() -> None:
    env = TwoPandas(cubes=2, p=0.0, feedback=False)
    task = Task(start=((5.0, 4.0), (8.0, 8.0)), goal=((5.0, 6.0), (8.0, 1.0)), temp=(9.0, 9.0))
    env.reset(seed=0, options={"task": task})
    s, right = env.scene, env.scene.robots[RIGHT]
    # the right hand hovers low over cube A, in the band, where the left arm would grasp it
    x, y = s.cell_xy((5.0, 4.0))
    q = env.planners[RIGHT].ik((x, y, 0.08), math.pi, np.asarray(env.cfg.home))
    assert q is not None
    for j, v in enumerate(q):
        s.pb.resetJointState(right, j, float(v), physicsClientId=s.cid)
    env.arms[RIGHT].hold()
    env._save()
    _, _, _, _, info = env.step((arm_pick(0), WAIT))
    assert info["infeasible"][LEFT] is not None and "arm" in info["infeasible"][LEFT]
    assert env.state.held == (None, None) and info["arm_contacts"] == 0


def test_clash_sees_two_arms_meeting_and_not_two_arms_at_rest() -> None:
    env = TwoPandas(cubes=2, p=0.0, feedback=False)
    env.reset(seed=0, options={"task": CROSS})
    mp = env.planners[LEFT]
    robots, rest = (mp.robot, mp.others[0]), np.asarray(env.cfg.home)
    x, y = env.scene.cell_xy((4.0, 5.0))
    meet = [
        env.planners[a].ik((x, y, 0.1), a * math.pi, rest) for a in (LEFT, RIGHT)
    ]  # both hands over one cell
    assert meet[0] is not None and meet[1] is not None
    w = env.motion.open_width
    at_rest = [[(rest, w)], [(rest, w)]]
    cfg = ClashConfig()
    assert clash(mp.cid, robots, at_rest, (0, 0), cfg) is None
    both = [[(rest, w), (meet[0], w)], [(rest, w), (meet[1], w)]]
    assert clash(mp.cid, robots, both, (0, 0), cfg) is not None
    assert two_panda_scene(10).bases[1][2] == pytest.approx(math.pi)


def test_rollout_in_the_two_panda_world_through_the_cli(capsys: pytest.CaptureFixture) -> None:
    import json

    from neuroplanner.cli import main

    argv = ["rollout", "expert", "--world", "two-pandas", "--cubes", "2", "--episodes", "1"]
    rc = main([*argv, "--p", "0", "--json"])
    out, _ = capsys.readouterr()
    rows = json.loads(out)["rows"]
    assert rc == 0 and rows[0]["planner"] == "expert" and "TwoPandas-v0" in rows[0]["condition"]
    assert rows[0]["success"] == 100.0 and rows[0]["arm_contacts"] == 0
    rc = main([*argv, "--disturb", "0.1"])
    _, err = capsys.readouterr()
    assert rc == 2 and "no disturbances" in err


def _hover_right_over(env: TwoPandas, cell: tuple[float, float]) -> None:
    """Pose the right hand low over ``cell`` (where the left arm would grasp)."""
    s, right = env.scene, env.scene.robots[RIGHT]
    x, y = s.cell_xy(cell)
    q = env.planners[RIGHT].ik((x, y, 0.08), math.pi, np.asarray(env.cfg.home))
    assert q is not None
    for j, v in enumerate(q):
        s.pb.resetJointState(right, j, float(v), physicsClientId=s.cid)
    env.arms[RIGHT].hold()
    env._save()
    env._forget()


BLOCKED = Task(start=((5.0, 4.0), (8.0, 8.0)), goal=((5.0, 6.0), (8.0, 1.0)), temp=(9.0, 9.0))


def test_the_precheck_names_exactly_the_commands_the_step_refuses() -> None:
    env = TwoPandas(cubes=2, p=0.0, feedback=False)
    env.reset(seed=0, options={"task": BLOCKED})
    _hover_right_over(env, (5.0, 4.0))
    free = env.precheck((WAIT, arm_pick(1)))
    why = env.precheck((arm_pick(0), WAIT))
    assert free == [None, None]
    left = why[LEFT]
    assert left is not None and "arm" in left and why[RIGHT] is None
    _, _, _, _, info = env.step((arm_pick(0), WAIT))
    assert info["infeasible"] == why and env.infeasible_commands == 1


def test_a_prechecked_policy_sends_no_command_the_motion_layer_refuses() -> None:
    from neuroplanner.world.twopandas.precheck import PreChecked, checked_view

    env = TwoPandas(cubes=2, p=0.0, feedback=False)
    obs, info = env.reset(seed=0, options={"task": BLOCKED})
    _hover_right_over(env, (5.0, 4.0))
    expert = TwoArmExpert(env.domain)
    expert.reset(BLOCKED)
    assert expert.act(obs)[LEFT] == arm_pick(0)  # unchecked, the expert would send it
    pol = PreChecked(expert)
    pol.reset(BLOCKED)
    joint = pol.act(checked_view(env, obs, info))
    assert joint[LEFT] != arm_pick(0) and pol.masked >= 1
    _, _, _, _, info = env.step(joint)
    assert info["infeasible"] == [None, None] and env.infeasible_commands == 0


def test_feedback_masks_the_learned_choice_and_the_experts() -> None:
    from neuroplanner.online.loader import load_policy
    from neuroplanner.world.feedback import Feedback
    from neuroplanner.world.twoarms import TwoArmsEnv

    env = TwoArmsEnv(cubes=4, grid=10)
    obs, _ = env.reset(seed=3)
    task = env.task
    assert task is not None
    for pol in (load_policy("two-arms", domain=env.domain), TwoArmExpert(env.domain)):
        pol.reset(task)
        first = pol.act(obs)
        arm = LEFT if first[LEFT] != WAIT else RIGHT
        a = first[arm]
        assert a != WAIT
        if a.cube is not None:
            ban = Feedback.of(cubes=[a.cube])
        else:
            assert a.target is not None
            ban = Feedback.of(cells=[a.target])
        fb = [ban, None] if arm == LEFT else [None, ban]
        again = pol.act(obs, feedback=fb)
        assert again[arm] != a, pol.name
        assert pol.act(obs, feedback=[None, None]) == first  # no feedback: as before


def test_the_fallback_decides_only_a_tick_the_masked_policy_would_wait_through() -> None:
    from dataclasses import dataclass

    from neuroplanner.world.twopandas.precheck import PreChecked

    @dataclass
    class Fixed:
        """Picks its cube unless the feedback rules it out for the left arm; then waits."""

        cube: int
        name: str = "fixed"

        def reset(self, task: object) -> None:
            pass

        def act(self, obs: object, feedback: list | None = None) -> tuple:
            fb = feedback[LEFT] if feedback else None
            banned = fb is not None and self.cube in fb.cubes
            return (WAIT if banned else arm_pick(self.cube), WAIT)

    def check(joint: tuple) -> list:  # the motion layer refuses the grasp of cube 0
        return [
            "collision: the hand would touch cube B" if joint[LEFT] == arm_pick(0) else None,
            None,
        ]

    pol = PreChecked(Fixed(0), fallback=Fixed(1))
    pol.reset(None)
    assert pol.act((None, None, check)) == (arm_pick(1), WAIT)
    assert pol.masked == 1 and pol.fallbacks == 1
    alone = PreChecked(Fixed(0))
    alone.reset(None)
    assert alone.act((None, None, check)) == (WAIT, WAIT) and alone.fallbacks == 0
    free = PreChecked(Fixed(1), fallback=Fixed(0))
    free.reset(None)
    assert free.act((None, None, check)) == (arm_pick(1), WAIT) and free.fallbacks == 0
