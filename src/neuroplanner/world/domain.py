"""The tabletop world: cubes, a gripper, STRIPS primitives and the failure model (no torch).

A state is plain data; an action is checked against named preconditions (pyperplan style:
``applicable = pre <= facts``) and applied to give the next state. Nothing here hard-codes
two cubes: a :class:`Task` is any set of start positions plus a goal arrangement, and the swap
task of the thesis (§4.2) is one constructor among possibly many.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from neuroplanner.errors import NeuroplannerError

Pos = tuple[float, float]  # a cell (ints stored as floats are exact) or a point in [0,1]^2
CUBE_NAMES = "ABCDEFGHIJKLMNOPQRSTUVWXYZ"
MIN_GRID, MAX_GRID = 3, 64


def cube_name(i: int) -> str:
    """``A`` .. ``Z`` for the first 26 cubes, then ``A1`` .. ``Z1``, ``A2``, ... (any N)."""
    return CUBE_NAMES[i % 26] + (str(i // 26) if i >= 26 else "")


class PreconditionError(NeuroplannerError):
    """An action was applied in a state that violates one of its preconditions."""


class Primitive(enum.IntEnum):
    PICK = 0
    PLACE = 1
    DONE = 2


@dataclass(frozen=True)
class Action:
    """A primitive with its arguments: ``Pick(cube)``, ``Place(x, y)`` or ``Done``."""

    kind: Primitive
    cube: int | None = None
    target: Pos | None = None

    def __str__(self) -> str:
        if self.kind is Primitive.PICK:
            return f"Pick{cube_name(self.cube or 0)}()"
        if self.kind is Primitive.PLACE:
            x, y = self.target or (0, 0)
            return f"Place({_fmt(x)},{_fmt(y)})"
        return "Done()"


def pick(cube: int) -> Action:
    return Action(Primitive.PICK, cube=cube)


def place(x: float, y: float) -> Action:
    return Action(Primitive.PLACE, target=(x, y))


DONE = Action(Primitive.DONE)


def _fmt(v: float) -> str:
    return str(int(v)) if float(v).is_integer() else f"{v:.3f}"


@dataclass(frozen=True)
class State:
    """Cube positions (``None`` while held) and which cube the gripper holds."""

    positions: tuple[Pos | None, ...]
    held: int | None = None

    @property
    def hand_empty(self) -> bool:
        return self.held is None

    def __deepcopy__(self, memo: dict[int, object]) -> State:
        """A state is an immutable value, so its copy is itself (a vector env copies the
        observations of its rows at every step)."""
        return self


@dataclass(frozen=True)
class Domain:
    """Geometry of the table: a ``grid`` x ``grid`` chessboard, or [0,1]^2 if ``continuous``.

    In the continuous domain two cubes collide when they are closer than one cell width
    (``1/grid``) in both axes; ``grid`` then only sets that width.
    """

    grid: int = 10
    continuous: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.grid, bool | np.bool_) or not isinstance(self.grid, int | np.integer):
            raise NeuroplannerError(f"grid size must be an integer, got {self.grid!r}")
        if not isinstance(self.continuous, bool | np.bool_):
            raise NeuroplannerError(f"continuous must be True or False, got {self.continuous!r}")
        if not MIN_GRID <= self.grid <= MAX_GRID:
            raise NeuroplannerError(
                f"grid size {self.grid} is out of range: use {MIN_GRID}..{MAX_GRID}"
            )

    @property
    def cell_width(self) -> float:
        return 1.0 / self.grid

    def in_bounds(self, p: Pos) -> bool:
        if self.continuous:
            return 0.0 <= p[0] <= 1.0 and 0.0 <= p[1] <= 1.0
        return all(float(v).is_integer() and 0 <= v < self.grid for v in p)

    def collide(self, a: Pos, b: Pos) -> bool:
        if self.continuous:
            w = self.cell_width
            return abs(a[0] - b[0]) < w and abs(a[1] - b[1]) < w
        return a[0] == b[0] and a[1] == b[1]

    def is_free(self, state: State, p: Pos) -> bool:
        return not any(q is not None and self.collide(p, q) for q in state.positions)

    def random_pos(self, rng: np.random.Generator) -> Pos:
        if self.continuous:
            x, y = rng.random(2).astype(np.float32)
            return (float(x), float(y))
        x, y = rng.integers(0, self.grid, size=2)
        return (float(x), float(y))

    def random_free(self, rng: np.random.Generator, state: State, avoid: Sequence[Pos]) -> Pos:
        """A uniformly random free position that also keeps clear of every pos in ``avoid``."""
        for _ in range(100_000):
            p = self.random_pos(rng)
            if self.is_free(state, p) and not any(self.collide(p, a) for a in avoid):
                return p
        raise NeuroplannerError("the table is too crowded to find a free position")

    # --- STRIPS view -------------------------------------------------------------------------
    def preconditions(self, state: State, action: Action) -> list[tuple[str, bool]]:
        """The named preconditions of ``action`` and whether each holds in ``state``."""
        if action.kind is Primitive.PICK:
            c = action.cube
            if c is None or not 0 <= c < len(state.positions):
                return [(f"cube index {c} exists", False)]
            name = cube_name(c)
            return [
                ("handempty", state.hand_empty),
                (f"ontable({name})", state.positions[c] is not None),
            ]
        if action.kind is Primitive.PLACE:
            t = action.target
            if t is None or not self.in_bounds(t):
                return [(f"inbounds{t}", False)]
            return [("holding(any)", not state.hand_empty), (f"clear{t}", self.is_free(state, t))]
        return []

    def check(self, state: State, action: Action) -> None:
        failed = [name for name, ok in self.preconditions(state, action) if not ok]
        if failed:
            raise PreconditionError(f"{action} is not applicable: precondition {failed[0]} fails")

    def applicable(self, state: State, action: Action) -> bool:
        return all(ok for _, ok in self.preconditions(state, action))

    def inapplicable(self, state: State, action: Action) -> str | None:
        """Why ``action`` cannot run in ``state`` (its first failed precondition), as every
        env reports it in ``info["inapplicable"]``; None when it can."""
        failed = [name for name, ok in self.preconditions(state, action) if not ok]
        return f"{action}: precondition {failed[0]} fails" if failed else None

    def apply(self, state: State, action: Action) -> State:
        """The successful effect of ``action``; :class:`PreconditionError` if inapplicable."""
        self.check(state, action)
        if action.kind is Primitive.PICK:
            pos = list(state.positions)
            pos[action.cube] = None  # type: ignore[index]
            return State(tuple(pos), held=action.cube)
        if action.kind is Primitive.PLACE:
            pos = list(state.positions)
            pos[state.held] = action.target  # type: ignore[index]
            return State(tuple(pos), held=None)
        return state

    def apply_failed(self, state: State, action: Action, rng: np.random.Generator) -> State:
        """A failed attempt: Pick leaves the world as it was; Place drops the cube elsewhere."""
        self.check(state, action)
        if action.kind is not Primitive.PLACE:
            return state
        assert action.target is not None
        drop = self.random_free(rng, state, avoid=[action.target])
        pos = list(state.positions)
        pos[state.held] = drop  # type: ignore[index]
        return State(tuple(pos), held=None)

    def facts(self, state: State) -> frozenset[str]:
        """The state as ground STRIPS facts (discrete domain), as PDDL would name them."""
        out = {"handempty"} if state.held is None else {f"holding {cube_name(state.held)}"}
        occupied = set()
        for i, p in enumerate(state.positions):
            if p is not None:
                occupied.add((int(p[0]), int(p[1])))
                out.add(f"at {cube_name(i)} c{int(p[0])}_{int(p[1])}")
        for x in range(self.grid):
            for y in range(self.grid):
                if (x, y) not in occupied:
                    out.add(f"clear c{x}_{y}")
        return frozenset(out)


@dataclass(frozen=True)
class Task:
    """Start positions, a goal position per cube, and the free temporary cell the plan uses."""

    start: tuple[Pos, ...]
    goal: tuple[Pos, ...]
    temp: Pos

    @property
    def n_cubes(self) -> int:
        return len(self.start)

    @property
    def initial_state(self) -> State:
        return State(self.start, None)

    def solved(self, state: State, domain: Domain) -> bool:
        return state.hand_empty and all(
            p is not None and domain.collide(p, g)
            for p, g in zip(state.positions, self.goal, strict=True)
        )


def swap_task(a0: Pos, b0: Pos, temp: Pos) -> Task:
    """The thesis's task: A goes to B's cell, B to A's, using ``temp`` as the buffer."""
    return Task(start=(a0, b0), goal=(b0, a0), temp=temp)


def random_swap_task(domain: Domain, rng: np.random.Generator) -> Task:
    """Three mutually clear positions: A's start, B's start and the temporary cell."""
    empty = State((), None)
    picked: list[Pos] = []
    for _ in range(3):
        picked.append(domain.random_free(rng, empty, avoid=picked))
    return swap_task(*picked)


# --- failure model -------------------------------------------------------------------------------
@dataclass(frozen=True)
class Attempt:
    """What a failure model may look at when deciding whether one primitive attempt fails.

    ``nth`` counts earlier attempts with the same identity (a pick of the same cube between the
    same two successful places, or a place at the same target); ``nested`` marks a re-pick right
    after a failed place; ``fresh`` is the order of the identity among all non-nested ones.
    """

    index: int
    step: int
    action: Action
    nth: int
    nested: bool
    fresh: int


@dataclass
class AttemptTracker:
    """Derives :class:`Attempt` records from the stream of executed primitives."""

    index: int = 0
    places_done: int = 0
    last_failed_place: bool = False
    counts: dict[tuple, int] = field(default_factory=dict)
    order: dict[tuple, int] = field(default_factory=dict)

    def next(self, step: int, action: Action) -> Attempt:
        if action.kind is Primitive.PICK:
            key: tuple = ("pick", action.cube, self.places_done)
        else:
            key = ("place", action.target)
        nested = self.last_failed_place and action.kind is Primitive.PICK
        if key not in self.order and not nested:
            self.order[key] = len(self.order)
        att = Attempt(
            self.index, step, action, self.counts.get(key, 0), nested, self.order.get(key, -1)
        )
        self.counts[key] = att.nth + 1
        return att

    def record(self, attempt: Attempt, failed: bool) -> None:
        self.index += 1
        is_place = attempt.action.kind is Primitive.PLACE
        self.last_failed_place = is_place and failed
        if is_place and not failed:
            self.places_done += 1


@dataclass(frozen=True)
class FailureModel:
    """Which attempts fail: Bernoulli(``p``), optionally overridden by a ``script`` or a ``rule``.

    ``script[i]`` says whether attempt ``i`` fails; after the script ends failures are drawn with
    probability ``p``. ``rule`` names a stress pattern from :data:`RULES` with parameter ``k``;
    a rule says "fail" or defers (``None``) to the script, then to ``p``. Random failures are
    drawn only from step ``after_step`` on.
    """

    p: float = 0.0
    script: tuple[bool, ...] | None = None
    rule: str | None = None
    k: int = 1
    after_step: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.p, bool | np.bool_) or not isinstance(self.p, int | float | np.number):
            raise NeuroplannerError(f"failure probability must be a number, got {self.p!r}")
        if not 0.0 <= self.p < 1.0:
            raise NeuroplannerError(f"failure probability {self.p} is out of range: use [0, 1)")
        if self.rule is not None and self.rule not in RULES:
            raise NeuroplannerError(f"unknown failure rule {self.rule!r}: use one of {list(RULES)}")

    def fails(self, att: Attempt, rng: np.random.Generator) -> bool:
        if self.rule is not None:
            verdict = RULES[self.rule](att, self.k)
            if verdict is not None:
                return verdict
        if self.script is not None and att.index < len(self.script):
            return self.script[att.index]
        if att.step < self.after_step or self.p == 0.0:
            return False
        return bool(rng.random() < self.p)

    def with_p(self, p: float) -> FailureModel:
        return replace(self, p=p)

    @staticmethod
    def option(options: Mapping[str, Any], default: FailureModel) -> FailureModel:
        """A swap world's reset option ``failures`` (checked to be a model), else ``default``
        (the env's own, from its ``p``): one check for ``CubeSwap`` and ``PandaSwap``."""
        failures = options.get("failures")
        if failures is None:
            return default
        if not isinstance(failures, FailureModel):
            raise NeuroplannerError(
                f"reset option failures must be a FailureModel, got {failures!r}"
            )
        return failures


def _first_pick(att: Attempt, k: int) -> bool | None:
    return att.index < k or None


def _every_place(att: Attempt, k: int) -> bool | None:
    return (att.action.kind is Primitive.PLACE and att.nth < k) or None


def _alternating(att: Attempt, k: int) -> bool | None:
    return att.nth % 2 == 0  # each primitive's attempts go fail, succeed, fail, ...


def _repick_after_place(att: Attempt, k: int) -> bool | None:
    if att.action.kind is Primitive.PLACE:
        return att.nth == 0 or None
    return att.nested or None  # the first re-pick after each failed place fails too


def _limit_case(k: int) -> Callable[[Attempt, int], bool | None]:
    """Plan primitive ``k`` (0..5) fails ``n`` times; nothing else fails (thesis §4.2.6)."""

    def rule(att: Attempt, n: int) -> bool | None:
        return (not att.nested) and att.fresh == k and att.nth < n

    return rule


def _script_str(s: str) -> tuple[bool, ...]:
    bad = set(s) - set("FS.")
    if bad:
        raise NeuroplannerError(f"failure script {s!r} may hold only F (fail) and S or . (succeed)")
    return tuple(c == "F" for c in s)


RULES = {
    "first-pick": _first_pick,
    "every-place": _every_place,
    "alternating": _alternating,
    "repick-after-place": _repick_after_place,
    **{f"limit-{j}": _limit_case(j) for j in range(6)},
}


def parse_script(s: str) -> tuple[bool, ...]:
    """``"FF.S"`` -> attempts 0 and 1 fail, 2 and 3 succeed."""
    return _script_str(s)
