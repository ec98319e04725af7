"""The swap on the Panda (``PandaSwap``) with disturbances pushed through the simulator and
perception from the camera, as the rearrangement's Panda env has them."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("pybullet")

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import DONE, Task, pick, place
from neuroplanner.world.panda.env import PandaSwap, Randomization
from neuroplanner.world.panda.perception import Status
from neuroplanner.world.panda.vision import image

SWAP = Task(start=((2.0, 2.0), (6.0, 6.0)), goal=((6.0, 6.0), (2.0, 2.0)), temp=(8.0, 8.0))


def test_a_push_on_the_swap_is_a_real_push_the_planner_sees() -> None:
    env = PandaSwap(p=0.0, q=0.99, tidy=False)
    env.reset(seed=3, options={"task": SWAP})
    obs, *_, info = env.step(pick(0))
    assert info["disturbed"] == 1  # the only cube left on the table
    assert env.pushes == 1
    r = info["reports"][1]
    assert r.status is not Status.HELD
    assert np.hypot(*np.subtract(r.xyz[:2], env.scene.cell_xy((6, 6)))) > 0.01  # it slid
    assert env.state.positions[1] == (float(r.cell[0]), float(r.cell[1]))
    assert tuple(obs[2:4]) == (float(r.cell[0]), float(r.cell[1]))  # what the planner sees


def test_pushes_have_their_own_stream_and_q_zero_pushes_nothing() -> None:
    """q leaves the episode's task and first observation as they were (the pushes draw from
    their own stream), and at q 0 no step pushes anything."""
    calm, pushed = PandaSwap(p=0.0), PandaSwap(p=0.0, q=0.5)
    o0, _ = calm.reset(seed=11)
    o1, _ = pushed.reset(seed=11)
    assert calm.task == pushed.task and np.array_equal(o0, o1)
    calm.reset(seed=11)
    *_, info = calm.step(pick(0))
    assert info["disturbed"] is None and calm.pushes == 0
    with pytest.raises(NeuroplannerError):
        PandaSwap(q=1.5)


def test_the_swap_with_the_camera_sees_what_the_true_poses_say() -> None:
    env = PandaSwap(p=0.0, perception="camera")
    assert env.camera is not None
    env.reset(seed=5, options={"task": SWAP})
    assert env.state.positions == ((2.0, 2.0), (6.0, 6.0))  # from depth + segmentation
    *_, info = env.step(pick(1))
    assert info["failed"] is False and env.state.held == 1
    assert env.percepts == 4 and env.percept_wrong == 0
    with pytest.raises(NeuroplannerError):
        PandaSwap(perception="lidar")


@pytest.mark.parametrize("edge", [0.027, 0.033])
def test_a_randomized_cube_edge_is_the_scene_the_mirror_and_perception_and_the_swap_runs(
    edge: float,
) -> None:
    """An episode's cube edge is the cubes' collision shape in the simulation and in the
    motion planner's mirror, perception reads the cubes by it, and the swap still runs."""
    env = PandaSwap(p=0.0, randomize=Randomization(cube_edge=(edge,)), perception="camera")
    env.reset(seed=2, options={"task": SWAP})
    s = env.scene
    assert env.cfg.cube == s.cfg.cube == env.planner.cfg.cube == edge
    shape = s.pb.getCollisionShapeData(s.cubes[0], -1, physicsClientId=s.cid)[0]
    assert shape[3] == pytest.approx((edge, edge, edge))  # box extents
    assert env.state.positions == ((2.0, 2.0), (6.0, 6.0))
    for act in (pick(0), place(8, 8), pick(1), place(2, 2), pick(0), place(6, 6)):
        *_, info = env.step(act)
        assert not info["failed"] and info["infeasible"] is None, (act, info["outcome"])
    *_, info = env.step(DONE)
    assert info["is_success"] and env.percept_wrong == 0
    plain = PandaSwap(p=0.0)
    plain.reset(seed=2, options={"task": SWAP})
    assert plain.cfg.cube == plain.scene.cfg.cube == 0.03


def test_the_light_is_drawn_per_episode_and_shades_rgb_only() -> None:
    """The light of the camera's render changes the RGB frame, never a depth or mask pixel
    (so perception, from depth and segmentation, does not depend on it)."""
    env = PandaSwap(p=0.0, randomize=True, perception="camera")
    env.reset(seed=1, options={"task": SWAP})
    assert env.camera is not None
    lit = env.camera.cam
    env.reset(seed=4, options={"task": SWAP})
    other = env.camera.cam
    assert lit.light_direction != other.light_direction
    assert lit.light_colour != other.light_colour
    a = image(env.scene, replace(other, light_direction=lit.light_direction, depth_noise=0.0))
    b = image(env.scene, other)
    assert not np.array_equal(a[0], b[0])  # RGB
    assert np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])  # depth, mask


def test_a_refused_command_sent_again_and_again_ends_the_swap_as_a_livelock() -> None:
    """Seed 10160 of the 200-episode table at p 0.2: cube A dropped in transport lies tilted
    between the near rim and the base, where no top-down grasp reaches; ``PickA`` is refused
    from the same perceived state, and the sixth send (here the third) ends the episode, not
    the step budget after 994 refusals."""
    env = PandaSwap(p=0.0, livelock=3)
    far = Task(start=((2.0, 3.0), (0.0, 5.0)), goal=((0.0, 5.0), (2.0, 3.0)), temp=(8.0, 4.0))
    env.reset(seed=1, options={"task": far})
    s = env.scene
    x, y = s.cell_xy((0, 5))
    s.pb.resetBasePositionAndOrientation(
        s.cubes[0], (x - 0.1, y, s.cfg.cube / 2), (0, 0, 0, 1), physicsClientId=s.cid
    )
    env._perceive()
    for _ in range(2):  # refused twice; the third send is the livelock
        *_, term, _, info = env.step(pick(0))
        assert info["infeasible"] is not None and not term
    *_, term, _, info = env.step(pick(0))
    assert term and not info["is_success"]
    assert info["livelock"] == "no progress: PickA() sent 3 times from the same state"
