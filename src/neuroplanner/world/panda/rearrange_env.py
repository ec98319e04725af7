"""``PandaRearrange``: N-cube rearrangement on a simulated Franka Panda, behind ``Rearrange-v0``'s
interface, with the motion planner's feedback in ``info`` at every decision.

Same observation (each cube's cell, ``-1`` while held; the gripper; goals and buffer at reset
only) and action (primitive, cube, target cell) as
:class:`~neuroplanner.world.rearrange_env.RearrangeEnv`, so the rearrangement planner, the
optimal expert and the classical replanners drive it unchanged. In between, the same layer as
:class:`~neuroplanner.world.panda.env.PandaSwap` (:class:`~neuroplanner.world.panda.env.
PandaExecutive`): primitives as arm motions, perception back into cells, the failure model
deciding only *whether* a primitive is perturbed and physics what follows, and the motion
planner's check before every command (an infeasible command is not executed).

Feedback (``info["feedback"]``, a :class:`~neuroplanner.world.feedback.Feedback`, after every
reset and step unless ``feedback=False``): with a cube in the hand, the cells where it cannot be
set down now (taken by a cube or an obstacle, or the hand would collide or not reach); with the
hand empty, the cubes that cannot be grasped now; always, the cubes perception finds not flat on
one cell (only with ``tidy=False``; by default the executive's reflex tidies them), and whatever
command the motion planner refused since the world last changed.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import AttemptTracker, FailureModel, Primitive, Task
from neuroplanner.world.feedback import Feedback
from neuroplanner.world.panda.disturb import LIVELOCK, Progress, disturb, episode_streams
from neuroplanner.world.panda.executive import TIDY, PandaExecutive, PerturbConfig, Randomization
from neuroplanner.world.panda.feasibility import Infeasible
from neuroplanner.world.panda.perception import Status
from neuroplanner.world.panda.primitives import Arm, MotionConfig
from neuroplanner.world.panda.scene import SceneConfig
from neuroplanner.world.panda.tower_push import PushConfig
from neuroplanner.world.panda.vision import CameraConfig
from neuroplanner.world.rearrange import Disturbance, check_task, random_task
from neuroplanner.world.rearrange_env import RearrangeEnv

ENV_ID = "neuroplanner/PandaRearrange-v0"
MAX_DRAWS = 100_000  # task redraws (spaced layouts, a buffer obstacle clear of the cubes)
REJECT_DRAWS = 2_000  # random draws before a spaced task is built cell by cell instead


class PandaRearrange(PandaExecutive, RearrangeEnv):
    """Rearrange ``cubes`` cubes on the Panda's ``grid`` x ``grid`` cells; ``Done`` ends it.

    ``obstacles`` fixed 4 cm boxes on random cells (none within one cell of a start or goal
    cell, so the task stays executable), ``obstacle_on_buffer`` one more on the buffer cell.
    ``cycle``: every task is one cycle through the start cells (cube ``i`` goes to cube
    ``i + 1``'s start; N = 2 is the swap), so a cube must be parked.
    ``info`` as :class:`~neuroplanner.world.panda.env.PandaSwap`'s (``outcome``,
    ``perturbation``, ``infeasible``, ``reports``, ``tidied``, ``lost``) plus ``feedback``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(
        self,
        cubes: int = 4,
        grid: int = 10,
        p: float = 0.2,
        q: float = 0.0,
        continuous: bool = False,
        max_steps: int | None = None,
        render_mode: str | None = None,
        obstacles: int = 0,
        obstacle_on_buffer: bool = False,
        scene: SceneConfig | None = None,
        motion: MotionConfig | None = None,
        perturb: PerturbConfig | None = None,
        tidy: bool = True,
        tidy_rounds: int = 3,
        feedback: bool = True,
        spaced: bool = True,
        cycle: bool = False,
        between_is_off_cell: bool = False,
        livelock: int = LIVELOCK,
        perception: str = "truth",
        camera: CameraConfig | None = None,
        randomize: bool | Randomization = False,
        push: bool | PushConfig = True,
    ) -> None:
        if continuous:
            raise NeuroplannerError("the Panda world has a grid of cells: use continuous=False")
        super().__init__(cubes, grid, 0.0, q, False, max_steps, None)
        self.default_failures = FailureModel(p)  # the Panda's own: its step draws them
        self.render_mode = render_mode
        self.n_obstacles, self.obstacle_on_buffer = obstacles, obstacle_on_buffer
        self.with_feedback = feedback
        self.spaced, self.cycle = spaced, cycle
        self.between_is_off_cell = between_is_off_cell
        self._configure(
            grid,
            cubes,
            scene,
            motion,
            perturb,
            obstacles + obstacle_on_buffer,
            tidy,
            tidy_rounds,
            perception,
            camera,
            push,
        )
        self.refused: set[tuple[str, Any]] = set()
        self.livelock = livelock
        self.randomize: Randomization | None = (
            Randomization() if randomize is True else randomize or None
        )

    # --- gymnasium API -------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict]:
        """Options: ``task`` (a :class:`Task`), ``p`` / ``failures``, ``obstacles`` (a list of
        cells), ``start_xy`` (each cube's start in fractional cell coordinates, to pose a cube
        between cells; its nearest cell is then the cube's observed cell)."""
        super(RearrangeEnv, self).reset(seed=seed)
        options = options or {}
        task = options.get("task") or self._random_task()
        if task.n_cubes != self.n_cubes:
            raise NeuroplannerError(
                f"the task has {task.n_cubes} cubes but this env was made for {self.n_cubes}"
            )
        check_task(self.domain, task)
        self.task = task
        self.failures = options.get("failures") or FailureModel(
            options.get("p", self.default_failures.p)
        )
        self.disturbance = options.get("disturbance") or Disturbance(
            options.get("q", self.default_disturbance.q)
        )
        # the pushes', perception's and randomization's own streams, so that q, the camera
        # and randomize leave the perturbation draws as they were
        episode_streams(self, seed, self.randomize)
        obstacles = options.get("obstacles")
        self.obstacles = tuple(
            (int(x), int(y)) for x, y in (obstacles or self._random_obstacles(task))
        )
        self.tracker = AttemptTracker()
        self.t = 0
        self.primitive_failures = 0
        self.refused = set()
        self.progress = Progress(self.livelock)
        self._lay_out(options.get("start_xy") or task.start)
        info: dict[str, Any] = {
            "solved": self.solved(),
            "failed": False,
            "obstacles": self.obstacles,
            "reports": self.reports,
            "feedback": self.feedback() if self.with_feedback else None,
            "is_success": False,
        }
        return self._obs(first=True), info

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict]:
        assert self.task is not None, "call reset() first"
        act = self.to_action(action)
        info: dict[str, Any] = {
            "action": act,
            "failed": False,
            "inapplicable": None,
            "infeasible": None,
            "disturbed": None,
            "perturbation": None,
            "outcome": None,
            "tidied": [],
            "livelock": None,
        }
        terminated = act.kind is Primitive.DONE
        if not terminated:
            # the same command from the same state again and again, and nothing changes:
            # end the episode now and say so (:class:`disturb.Progress`)
            info["livelock"] = self.progress.stuck(self.state, act)
            terminated = info["livelock"] is not None
        if not terminated:
            if (why := self.domain.inapplicable(self.state, act)) is not None:
                info["inapplicable"] = why
            else:
                att = self.tracker.next(self.t, act)
                self._execute(act, info, att, self.failures.fails(att, self.np_random))
                terminated = self.lost
                self.log.append(self._log_entry(act, info))
                if info["infeasible"] is None:
                    self.refused = set()  # the world moved: earlier refusals may not hold
                elif act.kind is Primitive.PICK:
                    self.refused.add(("cube", act.cube))
                else:
                    assert act.target is not None
                    self.refused.add(("cell", (int(act.target[0]), int(act.target[1]))))
            if not terminated and self.disturbance.q > 0:
                self._disturb(info)
                terminated = self.lost
            self.progress.sent(info)
        self.t += 1
        info["solved"] = self.solved()
        info["lost"] = self.lost
        info["reports"] = self.reports
        info["feedback"] = self.feedback() if self.with_feedback else None
        # success: Done on a solved table, no cube lost, no livelock
        info["is_success"] = bool(
            terminated and info["solved"] and not self.lost and not info["livelock"]
        )
        reward = 1.0 if act.kind is Primitive.DONE and info["solved"] else 0.0
        truncated = not terminated and self.t >= self.max_steps
        return self._obs(first=False), reward, terminated, truncated, info

    # --- disturbances ---------------------------------------------------------------------------
    def _disturb(self, info: dict[str, Any]) -> None:
        """A push through the simulator with probability ``q`` (:func:`disturb.disturb`);
        after one, earlier refusals may not hold."""
        if disturb(self, self.disturbance.q, info):
            self.refused = set()

    # --- feedback --------------------------------------------------------------------------------
    def off_cell(self) -> frozenset[int]:
        """Cubes on the table but on no cell: tilted, stacked, off the grid; with
        ``between_is_off_cell`` also cubes flat but off-centre on a cell's square (success
        counts those as on that cell, and the cells they overlap are infeasible anyway)."""
        kinds = TIDY if self.between_is_off_cell else TIDY - {Status.BETWEEN}
        return frozenset(r.cube for r in self.reports if r.status in kinds)

    def feedback(self) -> Feedback:
        """The motion planner's and perception's report for the next decision (see module)."""
        off = self.off_cell()
        cubes = {c for k, c in self.refused if k == "cube"}
        cells = {c for k, c in self.refused if k == "cell"}
        if self.lost:
            return Feedback.of(cells, cubes, off)
        self._restore()
        if self.state.held is None:
            cubes |= self.unpickable()
        else:
            cells |= self.unplaceable(self.state.held)
        return Feedback.of(cells, cubes, off)

    def unpickable(self) -> set[int]:
        """Cubes on the table that no top-down grasp reaches without a collision now."""
        q = self.scene.arm_q()
        return {
            r.cube
            for r in self.reports
            if r.status is not Status.HELD
            and isinstance(self.planner.plan_pick(self.scene, r.cube, q), Infeasible)
        }

    def unplaceable(self, held: int) -> set[tuple[int, int]]:
        """Cells where the held cube cannot be set down now: taken (a cube-sized probe touches
        a cube or an obstacle), or the place motion is infeasible (IK, hand collisions). Only
        cells within one cell of a body can fail a plan: elsewhere the open hand
        is a cell's width from everything (``feasibility.py``; the rim leaves every border cell
        feasible, which ``tests/test_panda_rearrange.py`` checks). A refused command is in the
        feedback anyway (``refused``)."""
        s, g = self.scene, self.domain.grid
        arm = Arm(s, self.motion)
        ee, yaw, q = arm.ee(), arm.hand_yaw(), s.arm_q()
        near: set[tuple[int, int]] = set()
        bodies = [r.cell for r in self.reports if r.status is not Status.HELD]
        bodies += list(self.obstacles)
        for x, y in bodies:
            near |= {(x + dx, y + dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)}
        bad = set()
        for c in sorted(near):
            if not (0 <= c[0] < g and 0 <= c[1] < g):
                continue
            cell = (float(c[0]), float(c[1]))
            plan = self.planner.plan_place(s, held, cell, ee, yaw, q)
            if isinstance(plan, Infeasible):
                bad.add(c)
        return bad

    # --- scene generation ------------------------------------------------------------------------
    def _random_task(self) -> Task:
        """A random rearrangement task (``random_task``), redrawn until it suits the arm: with
        ``spaced``, no two of its distinct start, goal and buffer cells side by side (a cube
        set down between neighbours on both axes would meet the open fingers whichever way the
        hand turns, so an adjacent layout can be infeasible in some orders); with an obstacle
        on the buffer, the buffer more than one cell from every start and goal."""
        for draw in range(MAX_DRAWS):
            if self.spaced and draw >= (REJECT_DRAWS if self.n_cubes <= 8 else 0):
                # past N = 8 rejection is hopeless: build one cell by cell
                task = spaced_task(self.domain, self.n_cubes, self.np_random)
            else:
                task = random_task(self.domain, self.n_cubes, self.np_random)
            if self.cycle:  # one cycle through the start cells: the buffer must be used
                task = Task(task.start, task.start[1:] + task.start[:1], task.temp)
            b = task.temp
            if self.spaced and not spaced(task):
                continue
            if not self.obstacle_on_buffer or all(
                max(abs(b[0] - x), abs(b[1] - y)) > 1 for x, y in (*task.start, *task.goal)
            ):
                return task
        raise NeuroplannerError(
            f"no {'spaced ' if self.spaced else ''}task"
            f"{' with a buffer obstacle' if self.obstacle_on_buffer else ''} for "
            f"{self.n_cubes} cubes in {MAX_DRAWS} draws: use fewer cubes or a larger grid"
        )

    def _random_obstacles(self, task: Task) -> list[tuple[int, int]]:
        """One obstacle on the buffer if asked, the others on random cells none within one cell
        (8-neighbourhood) of a start or goal cell, nor on the buffer."""
        g = self.domain.grid
        keep = [(int(x), int(y)) for x, y in (*task.start, *task.goal)]
        near = {(x + dx, y + dy) for x, y in keep for dx in (-1, 0, 1) for dy in (-1, 0, 1)}
        buf = (int(task.temp[0]), int(task.temp[1]))
        cells: list[tuple[int, int]] = [buf] if self.obstacle_on_buffer else []
        free = [(i, j) for i in range(g) for j in range(g) if (i, j) not in near | {buf}]
        for k in self.np_random.permutation(len(free))[: self.n_obstacles]:
            cells.append(free[int(k)])
        return cells


def spaced_task(domain: Any, n: int, rng: np.random.Generator, tries: int = 100) -> Task:
    """A spaced task built cell by cell: the buffer, then each start, then each goal drawn
    uniformly from the cells that keep every distinct cell clear of its four neighbours (a
    goal may be another cube's start). Not uniform over spaced tasks as rejection is, but it
    finds one where rejection cannot (1 spaced task in ~160 random ones at N = 8, none in
    100,000 at N = 12). Raises a one-line error when the grid has no room for one."""
    g = domain.grid
    for _ in range(tries):
        blocked = np.zeros((g, g), bool)  # beside a chosen cell
        taken = np.zeros((g, g), bool)
        buf = divmod(int(rng.integers(g * g)), g)
        chosen: list[list[tuple[int, int]]] = [[], []]

        def take(
            c: tuple[int, int], taken: np.ndarray = taken, blocked: np.ndarray = blocked
        ) -> None:
            x, y = c
            taken[x, y] = True
            for u, v in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)):
                if 0 <= u < g and 0 <= v < g:
                    blocked[u, v] = True

        take(buf)
        for k, may_reuse in ((0, False), (1, True)):
            used = np.zeros((g, g), bool)
            for _ in range(n):
                ok = ~blocked & ~used if may_reuse else ~blocked & ~taken
                ok[buf] = False
                cells = np.flatnonzero(ok)
                if len(cells) == 0:
                    break
                c = divmod(int(cells[int(rng.integers(len(cells)))]), g)
                used[c] = True
                chosen[k].append(c)
                take(c)
        if all(len(c) == n for c in chosen):
            start, goal = (tuple((float(x), float(y)) for x, y in c) for c in chosen)
            return Task(start, goal, (float(buf[0]), float(buf[1])))
    raise NeuroplannerError(
        f"no spaced task for {n} cubes on a {g} x {g} grid in {tries} constructions: "
        "use fewer cubes or spaced=False"
    )


def spaced(task: Task) -> bool:
    """No two distinct cells among the task's starts, goals and buffer are side by side."""
    cells = {(int(x), int(y)) for x, y in (*task.start, *task.goal, task.temp)}
    return not any((x + 1, y) in cells or (x, y + 1) in cells for x, y in cells)


def feedback_of(info: dict[str, Any]) -> Feedback:
    """The feedback of a reset's or step's ``info`` (empty if the env computed none)."""
    fb = info.get("feedback")
    return fb if isinstance(fb, Feedback) else Feedback()
