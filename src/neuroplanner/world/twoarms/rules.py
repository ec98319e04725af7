"""Two arms on one grid table: reach, joint actions, applicability, conflicts (no torch).

The one-arm rearrangement (``world/rearrange.py``) with two grippers, *left* (arm 0) and
*right* (arm 1). The left arm reaches the columns ``x < r``, the right arm ``x >= G - r``,
with ``r = ceil(split * G)`` (at least ``G // 2 + 1``, so the middle *band* ``G - r <= x < r``
that both reach is never empty: a cube whose start and goal no single arm reaches is handed
over through it).

Time is discrete. At each tick each arm does one primitive (Pick a cube, Place the held cube on
a cell) or waits, both at once. Both arms' preconditions are checked against the state at the
start of the tick (a cell being emptied by a pick this tick is not yet free to the other arm).
Two arms that pick the same cube, or place on the same cell, in one tick are an *arm–arm
conflict*: neither primitive runs and the conflict is counted.

The effects, failed ones included, are the one-arm world's: each arm's view of the state is a
one-arm :class:`~neuroplanner.world.domain.State` (its own held cube; the other arm's held cube
is off the table), and :meth:`Domain.apply` / :meth:`Domain.apply_failed` /
:meth:`Domain.preconditions` run on it, left arm first. This module adds only the reach
precondition and the two conflicts.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import (
    Action,
    Domain,
    Pos,
    State,
    Task,
    cube_name,
    pick,
    place,
)
from neuroplanner.world.feedback import Feedback
from neuroplanner.world.rearrange import at_goal, random_task

ARMS = ("left", "right")
LEFT, RIGHT = 0, 1


class Op(enum.IntEnum):
    """What one arm does in one tick."""

    WAIT = 0
    PICK = 1
    PLACE = 2


@dataclass(frozen=True)
class ArmAction:
    """One arm's part of a joint action: ``Wait``, ``Pick(cube)`` or ``Place(x, y)``."""

    kind: Op
    cube: int | None = None
    target: Pos | None = None

    def __str__(self) -> str:
        if self.kind is Op.PICK:
            return f"Pick{cube_name(self.cube or 0)}()"
        if self.kind is Op.PLACE:
            x, y = self.target or (0, 0)
            return f"Place({int(x)},{int(y)})"
        return "Wait"

    def one_arm(self) -> Action:
        """The one-arm world's action (Wait has none)."""
        if self.kind is Op.PICK:
            assert self.cube is not None
            return pick(self.cube)
        assert self.kind is Op.PLACE and self.target is not None
        return place(*self.target)


WAIT = ArmAction(Op.WAIT)
JointAction = tuple[ArmAction, ArmAction]  # (left, right)


def arm_pick(cube: int) -> ArmAction:
    return ArmAction(Op.PICK, cube=cube)


def arm_place(x: float, y: float) -> ArmAction:
    return ArmAction(Op.PLACE, target=(float(x), float(y)))


ArmFeedback = Sequence[Feedback | None]  # per arm (left, right), as a two-Panda env reports


def masked(fb: Feedback | None, action: ArmAction) -> bool:
    """Whether the layer below's feedback for an arm rules ``action`` out: a pick of a cube it
    cannot grasp now, a place on a cell where it cannot set its cube down now (a Wait never)."""
    if fb is None:
        return False
    if action.kind is Op.PICK:
        return action.cube in fb.cubes
    if action.kind is Op.PLACE:
        assert action.target is not None
        return (int(action.target[0]), int(action.target[1])) in fb.cells
    return False


def arm_feedback(feedback: ArmFeedback | None, arm: int) -> Feedback | None:
    """One arm's part of per-arm feedback (None: none)."""
    return None if feedback is None else feedback[arm]


def joint_str(joint: JointAction) -> str:
    return f"L:{joint[0]} R:{joint[1]}"


@dataclass(frozen=True)
class TwoArmState:
    """Cube positions (``None`` while held) and what each arm holds (left, right)."""

    positions: tuple[Pos | None, ...]
    held: tuple[int | None, int | None] = (None, None)

    @property
    def hands_empty(self) -> bool:
        return self.held[0] is None and self.held[1] is None

    def arm_view(self, arm: int) -> State:
        """The state as a one-arm world sees it from ``arm`` (the other held cube is off the
        table, so no cell is taken by it)."""
        return State(self.positions, self.held[arm])

    def with_arm(self, arm: int, view: State) -> TwoArmState:
        held = (view.held, self.held[1]) if arm == LEFT else (self.held[0], view.held)
        return TwoArmState(view.positions, held)


def initial_state(task: Task) -> TwoArmState:
    return TwoArmState(task.start, (None, None))


@dataclass(frozen=True)
class TwoArmDomain:
    """A ``grid`` x ``grid`` table and two arms, each reaching ``split`` of the columns."""

    grid: int = 10
    split: float = 0.6

    def __post_init__(self) -> None:
        Domain(self.grid)  # checks the grid size
        if not 0.5 <= self.split <= 1.0:
            raise NeuroplannerError(
                f"split {self.split} is out of range: each arm reaches 0.5..1.0 of the columns"
            )

    @property
    def table(self) -> Domain:
        """The one-arm domain whose rules (effects, failures, clear cells) both arms use."""
        return Domain(self.grid)

    @cached_property
    def reach_columns(self) -> int:
        """Columns each arm reaches: ``ceil(split * G)``, at least ``G // 2 + 1``."""
        return max(math.ceil(self.split * self.grid - 1e-9), self.grid // 2 + 1)

    @cached_property
    def _ranges(self) -> tuple[tuple[int, int], tuple[int, int]]:
        r = self.reach_columns
        return ((0, r - 1), (self.grid - r, self.grid - 1))

    def column_range(self, arm: int) -> tuple[int, int]:
        """The first and last column ``arm`` reaches (inclusive)."""
        return self._ranges[arm]

    def reaches(self, arm: int, p: Pos) -> bool:
        lo, hi = self._ranges[arm]
        return lo <= p[0] <= hi

    def in_band(self, p: Pos) -> bool:
        return self.reaches(LEFT, p) and self.reaches(RIGHT, p)

    def arms_reaching(self, p: Pos) -> tuple[int, ...]:
        return tuple(a for a in (LEFT, RIGHT) if self.reaches(a, p))

    @cached_property
    def _cells(self) -> tuple[Pos, ...]:
        return tuple((float(x), float(y)) for x in range(self.grid) for y in range(self.grid))

    @cached_property
    def _band(self) -> tuple[Pos, ...]:
        return tuple(c for c in self._cells if self.in_band(c))

    def cells(self) -> Iterator[Pos]:
        """Every cell, column by column."""
        return iter(self._cells)

    def band_cells(self) -> Iterator[Pos]:
        """The cells both arms reach."""
        return iter(self._band)

    def nearest_arm(self, p: Pos) -> int:
        """The arm whose side of the table ``p`` is on (left of the middle, ties left)."""
        return LEFT if p[0] <= (self.grid - 1) / 2 else RIGHT

    # --- the one definition of applicability ----------------------------------------------
    def preconditions(
        self, state: TwoArmState, arm: int, action: ArmAction
    ) -> list[tuple[str, bool]]:
        """The named preconditions of ``arm`` doing ``action`` in ``state``: the one-arm
        world's own (``handempty``, ``ontable``, ``holding``, ``clear``, ``inbounds``) on the
        arm's view, then the reach."""
        if action.kind is Op.WAIT:
            return []
        side = ARMS[arm]
        pre = self.table.preconditions(state.arm_view(arm), action.one_arm())
        if not all(ok for _, ok in pre):
            return [(f"{side}.{name}", ok) for name, ok in pre]
        cube = action.cube if action.cube is not None else -1  # checked above: it exists
        where = state.positions[cube] if action.kind is Op.PICK else action.target
        assert where is not None
        return [
            *((f"{side}.{name}", ok) for name, ok in pre),
            (f"{side}.reaches({int(where[0])},{int(where[1])})", self.reaches(arm, where)),
        ]

    def inapplicable(self, state: TwoArmState, arm: int, action: ArmAction) -> str | None:
        """Why ``arm`` cannot do ``action`` (its first failed precondition), or None."""
        failed = [name for name, ok in self.preconditions(state, arm, action) if not ok]
        return f"{ARMS[arm]} {action}: precondition {failed[0]} fails" if failed else None

    def applicable(self, state: TwoArmState, arm: int, action: ArmAction) -> bool:
        return self.inapplicable(state, arm, action) is None

    # --- joint actions -----------------------------------------------------------------------
    def legal_actions(self, state: TwoArmState, arm: int) -> list[ArmAction]:
        """Every applicable action of ``arm`` (Wait first), in a fixed order."""
        out = [WAIT]
        if state.held[arm] is None:
            out += [
                arm_pick(i)
                for i, p in enumerate(state.positions)
                if p is not None and self.reaches(arm, p)
            ]
        else:
            taken = {p for p in state.positions if p is not None}
            out += [arm_place(*c) for c in self.cells() if c not in taken and self.reaches(arm, c)]
        return out

    def successor(self, state: TwoArmState, joint: JointAction) -> TwoArmState:
        """The effect of a conflict-free joint action of applicable primitives, none failing."""
        assert conflict(joint) is None, joint_str(joint)
        nxt = state
        for arm in (LEFT, RIGHT):
            a = joint[arm]
            if a.kind is Op.WAIT:
                continue
            assert self.applicable(state, arm, a), self.inapplicable(state, arm, a)
            nxt = nxt.with_arm(arm, self.table.apply(nxt.arm_view(arm), a.one_arm()))
        return nxt

    def apply_arm(
        self,
        state: TwoArmState,
        arm: int,
        action: ArmAction,
        failed: bool,
        rng: np.random.Generator,
        keep_clear: Pos | None = None,
    ) -> TwoArmState:
        """One arm's primitive (applicable at the start of the tick) on the state so far this
        tick, succeeding or failing by the one-arm world's rules. A failed place's drop also
        keeps clear of ``keep_clear`` (the other arm's place target this tick): it stands
        there as a placeholder cube while the one-arm rule draws the drop."""
        view, act = state.arm_view(arm), action.one_arm()
        if not failed:
            return state.with_arm(arm, self.table.apply(view, act))
        if keep_clear is None or act.target is None:
            return state.with_arm(arm, self.table.apply_failed(view, act, rng))
        padded = State((*view.positions, keep_clear), view.held)
        after = self.table.apply_failed(padded, act, rng)
        return state.with_arm(arm, State(after.positions[:-1], after.held))


def conflict(joint: JointAction) -> str | None:
    """The arm–arm conflict of a joint action (both pick one cube, both place on one cell)."""
    left, right = joint
    if left.kind is Op.PICK and right.kind is Op.PICK and left.cube == right.cube:
        return f"both arms pick {cube_name(left.cube or 0)}"
    if left.kind is Op.PLACE and right.kind is Op.PLACE and left.target == right.target:
        x, y = left.target or (0, 0)
        return f"both arms place on ({int(x)},{int(y)})"
    return None


def solved(task: Task, state: TwoArmState) -> bool:
    """Both hands empty and every cube on its goal: the success test."""
    table = Domain(3)  # at_goal on the grid compares cells only; the size does not matter
    view = State(state.positions, None)
    return state.hands_empty and all(
        at_goal(table, task, view, i) for i in range(len(state.positions))
    )


def random_state(
    dom: TwoArmDomain, n_cubes: int, rng: np.random.Generator, p_held: float = 0.5
) -> TwoArmState:
    """A uniformly random legal state: cubes on distinct cells, each arm holding a (distinct)
    cube with probability ``p_held``: the states a planner meets after failures."""
    g = dom.grid
    cells = rng.choice(g * g, size=n_cubes, replace=False)
    pos: list[Pos | None] = [(float(c // g), float(c % g)) for c in cells]
    held: list[int | None] = [None, None]
    free = list(range(n_cubes))
    for arm in (LEFT, RIGHT):
        if free and rng.random() < p_held:
            h = free.pop(int(rng.integers(len(free))))
            held[arm], pos[h] = h, None
    return TwoArmState(tuple(pos), (held[0], held[1]))


def crowded_band_start(
    dom: TwoArmDomain, n_cubes: int, rng: np.random.Generator, tries: int = 10_000
) -> tuple[Task, TwoArmState]:
    """A task and a legal state of it in which an arm holds a cube it must hand over (its goal
    out of the arm's reach) while every free band cell is some other cube's goal: the states in
    which the handover has to go onto a goal cell. Drawn by rejection from
    :func:`~neuroplanner.world.rearrange.random_task` and :func:`random_state` (each arm
    holding with probability 3/4), the buffer free; on a small table (a 3x3 grid split at 0.5
    has a band of 3 cells) a few dozen draws suffice. Raises if ``tries`` draws find none, at
    once if the band has more than 2 N - 1 cells (then none exists)."""
    band = list(dom.band_cells())
    # the free band cells are goals (at most N) and the rest hold cubes (at most N - 1, one held)
    for _ in range(tries if len(band) <= 2 * n_cubes - 1 else 0):
        task = random_task(dom.table, n_cubes, rng)
        state = random_state(dom, n_cubes, rng, p_held=0.75)
        occ = {(p[0], p[1]) for p in state.positions if p is not None}
        goals = {(g[0], g[1]) for g in task.goal}
        free = [c for c in band if c not in occ]
        handover = any(
            h is not None and not dom.reaches(a, task.goal[h]) for a, h in enumerate(state.held)
        )
        buffer_free = (task.temp[0], task.temp[1]) not in occ
        if handover and buffer_free and free and all(c in goals for c in free):
            return task, state
    raise NeuroplannerError(
        f"no crowded-band state of {n_cubes} cubes on a {dom.grid}x{dom.grid} table split at "
        f"{dom.split} (band {len(band)} cells, {tries} draws): use a smaller table or more cubes"
    )


def check_state(dom: TwoArmDomain, task: Task, state: TwoArmState) -> None:
    """Raise :class:`NeuroplannerError` unless ``state`` is a legal state of ``task``: one
    position per cube, on the table and mutually clear, ``None`` exactly for the held cubes."""
    n = task.n_cubes
    if len(state.positions) != n:
        raise NeuroplannerError(f"the state has {len(state.positions)} cubes, the task {n}")
    for h in state.held:
        if h is not None and not 0 <= h < n:
            raise NeuroplannerError(f"held cube {h} does not exist: use 0..{n - 1} or None")
    if state.held[0] is not None and state.held[0] == state.held[1]:
        raise NeuroplannerError(f"cube {state.held[0]} cannot be held by both arms")
    seen: set[Pos] = set()
    for i, p in enumerate(state.positions):
        if (p is None) != (i in state.held):
            raise NeuroplannerError(f"cube {i} must have a position unless an arm holds it")
        if p is None:
            continue
        if not dom.table.in_bounds(p):
            raise NeuroplannerError(f"cube {i} at {p} is off the table")
        if (p[0], p[1]) in seen:
            raise NeuroplannerError(f"cube {i} at {p} collides with another cube")
        seen.add((p[0], p[1]))
