"""The swap on the Panda (``PandaSwap``) with disturbances pushed through the simulator and
perception from the camera, as the rearrangement's Panda env has them."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet")

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import Task, pick
from neuroplanner.world.panda.env import PandaSwap
from neuroplanner.world.panda.perception import Status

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
