"""``PandaSwap``: the swap task on a simulated Franka Panda, behind CubeSwap's interface.

Same observation (the compact vector of cube cells, gripper bit, temp cell at reset) and
action (primitive class plus target cell) as :class:`~neuroplanner.world.env.CubeSwap`, so
every planner and baseline drives it unchanged; what differs is what happens in between.
A primitive is executed as arm motions in PyBullet (``primitives.py``, through the executive
``executive.py``), and the next observation is what perception reads back (``perception.py``).
The env's failure model (``p``, or the reset option ``failures``: any script or stress rule)
decides only *whether* a primitive is perturbed, here in :meth:`PandaSwap.step`; the physics
decides the outcome: a pick with a lateral offset may still grasp, slip or miss; a cube dropped
in transport lands where it lands; a place released too high may bounce off its cell.

Before executing, the motion planner checks the command (``feasibility.py``); an infeasible
command is not executed and comes back in ``info["infeasible"]``. A cube that falls off the
table ends the episode (``terminated``, not solved): nothing can pick it up again. With
``feedback=True`` the motion planner re-chooses the temporary cell at reset
(:meth:`PandaSwap._feedback_temp`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import FailureModel, Primitive, Task, random_swap_task
from neuroplanner.world.env import CubeSwap
from neuroplanner.world.panda.disturb import LIVELOCK, Progress, disturb, episode_streams
from neuroplanner.world.panda.executive import (
    FULL_OPEN,
    TIDY,
    PandaExecutive,
    PerturbConfig,
    Randomization,
)
from neuroplanner.world.panda.primitives import MotionConfig
from neuroplanner.world.panda.scene import SceneConfig
from neuroplanner.world.panda.tower_push import PushConfig
from neuroplanner.world.panda.vision import CameraConfig
from neuroplanner.world.rearrange import Disturbance

__all__ = [
    "FULL_OPEN",
    "TIDY",
    "PandaExecutive",
    "PandaSwap",
    "PerturbConfig",
    "Randomization",
]


class PandaSwap(PandaExecutive, CubeSwap):
    """Swap two cubes with a simulated Panda; CubeSwap's spaces, ``Done`` ends the episode.

    ``info`` adds ``outcome`` (what perception saw after the primitive), ``perturbation``
    (its kind, or ``None``), ``infeasible`` (the motion planner's reason, or ``None``),
    ``reports`` (per-cube :class:`CubeReport`), ``tidied`` (what the executive's reflex
    did, see :meth:`_tidy`; ``tidy=False`` turns it off), ``lost`` (a cube fell off the
    table) and ``disturbed`` (the cube pushed after the step, or ``None``); with
    ``feedback=True`` the reset's info adds ``temp_moved``.

    ``q``: the probability per step (an executed or refused primitive, or an inapplicable
    command; not ``Done``) that someone pushes a table cube through the simulator, as on
    :class:`~neuroplanner.world.panda.rearrange_env.PandaRearrange`
    (:func:`~neuroplanner.world.panda.disturb.disturb`). ``perception="camera"``: the planner
    sees the camera's estimate (``vision.py``) instead of the true poses. ``randomize``: the
    per-episode :class:`Randomization`.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(
        self,
        grid: int = 10,
        continuous: bool = False,
        p: float = 0.2,
        max_steps: int = 1000,
        render_mode: str | None = None,
        strict: bool = False,
        obstacles: int = 0,
        obstacle_on_temp: bool = False,
        scene: SceneConfig | None = None,
        motion: MotionConfig | None = None,
        perturb: PerturbConfig | None = None,
        tidy: bool = True,
        tidy_rounds: int = 3,
        feedback: bool = False,
        q: float = 0.0,
        perception: str = "truth",
        camera: CameraConfig | None = None,
        randomize: bool | Randomization = False,
        livelock: int = LIVELOCK,
        push: bool | PushConfig = True,
    ) -> None:
        if continuous:
            raise NeuroplannerError("the Panda world has a grid of cells: use continuous=False")
        super().__init__(grid, False, p, max_steps, None, strict)
        self.render_mode = render_mode
        self.feedback = feedback
        self.n_obstacles, self.obstacle_on_temp = obstacles, obstacle_on_temp
        self.default_disturbance = Disturbance(q)
        self.livelock = livelock
        self.randomize: Randomization | None = (
            Randomization() if randomize is True else randomize or None
        )
        self._configure(
            grid,
            2,
            scene,
            motion,
            perturb,
            obstacles + obstacle_on_temp,
            tidy,
            tidy_rounds,
            perception,
            camera,
            push,
        )

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict]:
        """Options: ``task``, ``failures`` as CubeSwap; ``obstacles`` (a list of cells);
        ``q`` or ``disturbance`` (a :class:`Disturbance`) for this episode's pushes."""
        options = options or {}
        self._begin(seed, options.get("task"))
        self.failures = FailureModel.option(options, self.default_failures)
        self.disturbance = options.get("disturbance") or Disturbance(
            options.get("q", self.default_disturbance.q)
        )
        # the pushes', perception's and randomization's own streams (as PandaRearrange's), so
        # that q, the camera and randomize leave the task and perturbation draws as they were
        episode_streams(self, seed, self.randomize)
        self.pushes = 0  # cubes pushed this episode
        self.progress = Progress(self.livelock)
        self.livelocked: str | None = None
        task = self._task
        self.obstacles = tuple(options.get("obstacles") or self._random_obstacles(task))
        self._lay_out(task.start)
        info = {
            "solved": False,
            "failed": False,
            "is_success": False,
            "obstacles": self.obstacles,
        }
        if self.feedback:
            return self._feedback_temp(self._obs(first=True), info)
        return self._obs(first=True), info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        act = self.to_action(action)
        info: dict[str, Any] = {
            "failed": False,
            "inapplicable": None,
            "infeasible": None,
            "action": act,
            "perturbation": None,
            "outcome": None,
            "disturbed": None,
            "livelock": None,
        }
        terminated = False
        if act.kind is Primitive.DONE:
            terminated = True
        elif (stuck := self.progress.stuck(self.state, act)) is not None:
            info["livelock"] = self.livelocked = stuck
            terminated = True
        elif (why := self.domain.inapplicable(self.state, act)) is not None:
            if self.strict:
                self.domain.check(self.state, act)
            info["inapplicable"] = why
        else:
            att = self.tracker.next(self.t, act)
            self._execute(act, info, att, self.failures.fails(att, self.np_random))
            terminated = self.lost
            self.log.append(self._log_entry(act, info))
        if not terminated and disturb(self, self.disturbance.q, info):
            self.pushes += 1
            terminated = self.lost
        if not terminated and act.kind is not Primitive.DONE:
            self.progress.sent(info)
        self.t += 1
        solved = self.solved()
        info["solved"] = solved
        info["lost"] = self.lost
        info["reports"] = self.reports
        # the Gymnasium convention; an episode the livelock rule ended is not a success
        info["is_success"] = bool(terminated and solved and not info["livelock"])
        truncated = not terminated and self.t >= self.max_steps
        reward = 1.0 if act.kind is Primitive.DONE and solved else 0.0
        return self._obs(first=False), reward, terminated, truncated, info

    def _random_task(self) -> Task:
        """A random swap; with an obstacle on the temp cell, the temp cell is redrawn until it
        is not next to a start cell (the obstacle would block the grasp there)."""
        while True:
            task = random_swap_task(self.domain, self.np_random)
            t = task.temp
            if not self.obstacle_on_temp or all(
                max(abs(t[0] - x), abs(t[1] - y)) > 1 for x, y in task.start
            ):
                return task

    def _random_obstacles(self, task: Task) -> list[tuple[int, int]]:
        """Obstacle cells: one on the temp cell if asked, the others random; none within one
        cell (8-neighbourhood) of a start cell, so the posed swap stays executable (the open
        fingers reach 52 mm from a cube's centre, past the next cell's obstacle face)."""
        g = self.domain.grid
        starts = [(int(x), int(y)) for x, y in task.start]
        near = {(x + dx, y + dy) for x, y in starts for dx in (-1, 0, 1) for dy in (-1, 0, 1)}
        temp = (int(task.temp[0]), int(task.temp[1]))
        cells: list[tuple[int, int]] = [temp] if self.obstacle_on_temp else []
        free = [(i, j) for i in range(g) for j in range(g) if (i, j) not in near | {temp}]
        for k in self.np_random.permutation(len(free))[: self.n_obstacles]:
            cells.append(free[int(k)])
        return cells

    def _feedback_temp(self, obs: np.ndarray, info: dict[str, Any]) -> tuple[np.ndarray, dict]:
        """Motion-planner feedback for planners without an input for it (the shipped swap
        model), ``feedback=True``.

        The swap model's only free argument is the temporary cell, read off the first
        observation (every other place target is a cell a cube started on, which is feasible
        by construction). At reset the env asks the motion planner whether a cube can be set
        on the temp cell; if not (an obstacle on it, out of reach, the hand would collide), it
        rewrites the temp cell in the first observation to the nearest feasible free cell, so
        the planner chooses another buffer. ``info["temp_moved"]`` says from where to where.
        """
        temp = self._task.temp
        info["temp_moved"] = None
        if self.place_feasible(temp) is None:
            return obs, info
        g = self.domain.grid
        cells = sorted(
            ((float(i), float(j)) for i in range(g) for j in range(g)),
            key=lambda c: ((c[0] - temp[0]) ** 2 + (c[1] - temp[1]) ** 2, c),
        )
        for c in cells:
            if self.domain.is_free(self.state, c) and self.place_feasible(c) is None:
                obs = obs.copy()
                obs[-2:] = c
                info["temp_moved"] = (temp, c)
                break
        return obs, info
