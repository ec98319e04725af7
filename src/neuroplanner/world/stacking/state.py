"""The stacking world (Blocksworld with one hand): states, tasks, the four STRIPS operators.

A state is the one array ``below``: ``below[i]`` is the block under block ``i``, :data:`TABLE`
or :data:`HELD` (at most one block is held). Everything else (clear, towers, the ground atoms)
is derived from it, so two equal arrays are the same state. The four operators are those of
the IPC Blocksworld domain (``pickup``, ``putdown``, ``stack``, ``unstack``), and
:func:`inapplicable` is the one definition of applicability (pyperplan's
``Operator.applicable``): every other module asks it, and it names the first failing
precondition.

A goal is one entry per block: the block that must be under it, :data:`TABLE`, or ``None`` when
the goal says nothing about that block (partial goals, as the IPC 2000 tasks have), plus the
blocks that must be clear (``goal_clear``: redundant for a complete goal, binding for a partial
one). The hand must be empty in a goal state: a robot task ends with the gripper free, and a
plan that ends so is also a valid plan for the PDDL goal.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from functools import cached_property

from neuroplanner.errors import NeuroplannerError

TABLE = -1  # "on the table"
HELD = -2  # "in the hand"

Atom = tuple[str, ...]


class StackError(NeuroplannerError):
    """A state, task or action of the stacking world is malformed, or an action inapplicable."""


def _check_below(below: Sequence[int]) -> None:
    n = len(below)
    held = [i for i, b in enumerate(below) if b == HELD]
    if len(held) > 1:
        raise StackError(f"blocks {held} are all held; the hand holds at most one block")
    on: dict[int, int] = {}
    for i, b in enumerate(below):
        if b in (TABLE, HELD):
            continue
        if not 0 <= b < n or b == i:
            raise StackError(f"block {i} stands on {b}, which is not another block of {n}")
        if b in on:
            raise StackError(f"blocks {on[b]} and {i} both stand on block {b}")
        if below[b] == HELD:
            raise StackError(f"block {i} stands on block {b}, which is held")
        on[b] = i
    # every chain must reach the table (no cycles); a block once seen to reach it is not
    # walked again (linear in n, however tall the towers)
    grounded = [False] * n
    for i in range(n):
        j, path = i, []
        while below[j] >= 0 and not grounded[j]:
            path.append(j)
            j = below[j]
            if len(path) > n:
                raise StackError(
                    f"block {i} stands on a cycle of blocks; towers must reach the table"
                )
        for k in path:
            grounded[k] = True


@dataclass(frozen=True)
class StackState:
    """Who stands on whom: ``below[i]`` is the block under ``i``, ``TABLE`` or ``HELD``."""

    below: tuple[int, ...]

    def __post_init__(self) -> None:
        _check_below(self.below)

    @property
    def n(self) -> int:
        return len(self.below)

    @cached_property
    def above(self) -> tuple[int, ...]:
        """``above[i]``: the block standing on ``i``, or ``-1`` when ``i`` is clear (or held)."""
        up = [-1] * len(self.below)
        for i, b in enumerate(self.below):
            if b >= 0:
                up[b] = i
        return tuple(up)

    @cached_property
    def held(self) -> int | None:
        for i, b in enumerate(self.below):
            if b == HELD:
                return i
        return None

    @property
    def hand_empty(self) -> bool:
        return self.held is None

    def clear(self, i: int) -> bool:
        """Nothing stands on ``i`` and ``i`` is not held (the PDDL ``clear``)."""
        return self.below[i] != HELD and self.above[i] < 0

    def tops(self) -> list[int]:
        """The clear blocks, in block order."""
        return [i for i in range(self.n) if self.clear(i)]

    def towers(self) -> list[list[int]]:
        """Each tower bottom to top, ordered by its bottom block (the held block is no tower)."""
        out = []
        for i, b in enumerate(self.below):
            if b == TABLE:
                t = [i]
                while self.above[t[-1]] >= 0:
                    t.append(self.above[t[-1]])
                out.append(t)
        return out

    @classmethod
    def from_towers(
        cls, n: int, towers: Sequence[Sequence[int]], held: int | None = None
    ) -> StackState:
        """A state from towers given bottom to top (every block in exactly one tower or held)."""
        below = [HELD - 1] * n
        for t in towers:
            for k, i in enumerate(t):
                below[i] = TABLE if k == 0 else t[k - 1]
        if held is not None:
            below[held] = HELD
        missing = [i for i, b in enumerate(below) if b == HELD - 1]
        if missing:
            raise StackError(f"blocks {missing} are in no tower and not held")
        return cls(tuple(below))


@dataclass(frozen=True)
class StackTask:
    """Named blocks, a start state and a goal (see the module docstring for the goal's form)."""

    blocks: tuple[str, ...]
    init: StackState
    goal: tuple[int | None, ...]
    goal_clear: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        n = len(self.blocks)
        if self.init.n != n or len(self.goal) != n:
            raise StackError(
                f"{n} block names, a start state of {self.init.n} and a goal of {len(self.goal)}"
            )
        if len(set(self.blocks)) != n:
            raise StackError("block names repeat; every block needs its own name")
        # the goal must itself be reachable: a partial arrangement without cycles or shared supports
        full = [g if g is not None else TABLE for g in self.goal]
        if any(g == HELD for g in full):
            raise StackError("a goal cannot hold a block; give TABLE, a block or None")
        _check_below(full)
        for c in self.goal_clear:
            if not 0 <= c < n:
                raise StackError(f"goal_clear names block {c}, not one of {n}")
            if c in self.goal:
                raise StackError(f"block {self.blocks[c]} must be clear and carry a block at once")

    @property
    def n(self) -> int:
        return len(self.blocks)

    @cached_property
    def support_of(self) -> tuple[int, ...]:
        """``support_of[c]``: the block the goal puts on ``c``; -1 if none; -2 if ``c`` must
        stay clear."""
        out = [-1] * self.n
        for i, g in enumerate(self.goal):
            if g is not None and g >= 0:
                out[g] = i
        for c in self.goal_clear:
            out[c] = -2
        return tuple(out)


class Op(IntEnum):
    PICKUP = 0
    PUTDOWN = 1
    STACK = 2
    UNSTACK = 3
    DONE = 4


@dataclass(frozen=True)
class StackAction:
    """``pickup(block)``, ``putdown(block)``, ``stack(block, onto=dest)``,
    ``unstack(block, from=dest)`` or ``done``."""

    op: Op
    block: int = -1
    dest: int = TABLE

    def pddl(self, names: Sequence[str]) -> str:
        """The action as a plan line, ``(unstack b1 b2)`` (``DONE`` has none)."""
        if self.op is Op.DONE:
            raise StackError("DONE is not a PDDL action; a plan ends without it")
        name = self.op.name.lower()
        if self.op in (Op.STACK, Op.UNSTACK):
            return f"({name} {names[self.block]} {names[self.dest]})"
        return f"({name} {names[self.block]})"

    def __str__(self) -> str:
        if self.op is Op.DONE:
            return "done"
        if self.op in (Op.STACK, Op.UNSTACK):
            return f"{self.op.name.lower()}({self.block},{self.dest})"
        return f"{self.op.name.lower()}({self.block})"


DONE = StackAction(Op.DONE)


def inapplicable(state: StackState, action: StackAction) -> str | None:
    """The first failing precondition of ``action`` in ``state``, named; ``None`` if applicable.

    The one definition of applicability (``DONE`` is always applicable; whether it is *right*
    is :func:`is_goal`'s question)."""
    op, x, y = action.op, action.block, action.dest
    if op is Op.DONE:
        return None
    n = state.n
    if not 0 <= x < n:
        return f"block {x} is not one of {n}"
    below = state.below
    if op is Op.PICKUP:
        if state.held is not None:
            return "arm-empty"
        if below[x] != TABLE:
            return "on-table"
        return None if state.above[x] < 0 else "clear"
    if op is Op.UNSTACK:
        if not 0 <= y < n:
            return f"block {y} is not one of {n}"
        if below[x] != y:
            return "on"
        if state.above[x] >= 0:
            return "clear"
        return None if state.held is None else "arm-empty"
    if op is Op.PUTDOWN:
        return None if below[x] == HELD else "holding"
    if op is Op.STACK:
        if not 0 <= y < n or y == x:
            return f"block {y} is not another of {n}"
        if state.above[y] >= 0 or below[y] == HELD:
            return "clear"
        return None if below[x] == HELD else "holding"
    return f"unknown operator {op}"


def apply(state: StackState, action: StackAction) -> StackState:
    """The successor state; raises :class:`StackError` naming the failing precondition."""
    why = inapplicable(state, action)
    if why is not None:
        raise StackError(f"{action} is inapplicable: precondition ({why}) fails")
    return _apply_unchecked(state, action)


def _apply_unchecked(state: StackState, action: StackAction) -> StackState:
    op = action.op
    if op is Op.DONE:
        return state
    below = list(state.below)
    if op in (Op.PICKUP, Op.UNSTACK):
        below[action.block] = HELD
    elif op is Op.PUTDOWN:
        below[action.block] = TABLE
    else:
        below[action.block] = action.dest
    new = object.__new__(StackState)
    object.__setattr__(new, "below", tuple(below))  # a legal successor needs no re-check
    return new


def applicable_actions(state: StackState) -> list[StackAction]:
    """Every applicable PDDL action (``DONE`` excluded), in a fixed order."""
    h = state.held
    if h is not None:
        acts = [StackAction(Op.PUTDOWN, h)]
        acts += [StackAction(Op.STACK, h, y) for y in state.tops()]
        return acts
    out = []
    for x in state.tops():
        b = state.below[x]
        out.append(StackAction(Op.PICKUP, x) if b == TABLE else StackAction(Op.UNSTACK, x, b))
    return out


def is_goal(task: StackTask, state: StackState) -> bool:
    """Every goal relation holds and the hand is empty."""
    below = state.below
    if state.held is not None:
        return False
    for i, g in enumerate(task.goal):
        if g is not None and below[i] != g:
            return False
    return all(state.above[c] < 0 for c in task.goal_clear)


def atoms(state: StackState, names: Sequence[str]) -> list[Atom]:
    """The state's ground atoms: ``('on', x, y)``, ``('ontable', x)``, ``('clear', x)``,
    ``('holding', x)``, ``('handempty',)``."""
    out: list[Atom] = []
    for i, b in enumerate(state.below):
        if b == TABLE:
            out.append(("ontable", names[i]))
        elif b == HELD:
            out.append(("holding", names[i]))
        else:
            out.append(("on", names[i], names[b]))
    out += [("clear", names[i]) for i in state.tops()]
    if state.held is None:
        out.append(("handempty",))
    return out


def goal_atoms(task: StackTask) -> list[Atom]:
    """The goal's atoms: ``on`` / ``ontable`` for every block the goal places, ``clear`` for
    those it must leave clear (a complete goal's implied ``clear`` atoms are included)."""
    names = task.blocks
    out: list[Atom] = []
    for i, g in enumerate(task.goal):
        if g == TABLE:
            out.append(("ontable", names[i]))
        elif g is not None:
            out.append(("on", names[i], names[g]))
    complete = all(g is not None for g in task.goal)
    clear = set(task.goal_clear)
    if complete:
        clear |= {c for c in range(task.n) if task.support_of[c] == -1}
    out += [("clear", names[c]) for c in sorted(clear)]
    return out


def block_names(n: int) -> tuple[str, ...]:
    """``b1`` .. ``bn``, the IPC's names."""
    return tuple(f"b{i}" for i in range(1, n + 1))
