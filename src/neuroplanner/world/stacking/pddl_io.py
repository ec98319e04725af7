"""PDDL in and out for the stacking world, through libraries made for it.

Reading uses the ``pddl`` package (AI-Planning's parser): the domain must be the 4-operator
Blocksworld — its predicates and actions are checked by name and arity, with the spellings of
the IPC's variants (``on-table`` / ``ontable``, ``arm-empty`` / ``handempty``, ``pickup`` /
``pick-up``, ...) — and the problem's ``:init`` and ``:goal`` become a :class:`StackTask`.
Plans are written as IPC plan files (one ``(op a b)`` per line, then ``; cost = N (unit cost)``)
with the domain's own action names, and checked by unified-planning's sequential plan
validator on the original files (a simulator that shares no code with these rules).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import write_text
from neuroplanner.world.stacking.state import (
    HELD,
    TABLE,
    Op,
    StackAction,
    StackState,
    StackTask,
)

PREDICATES = {  # our name -> (accepted spellings, arity)
    "on": (("on",), 2),
    "ontable": (("on-table", "ontable"), 1),
    "clear": (("clear",), 1),
    "holding": (("holding",), 1),
    "handempty": (("arm-empty", "handempty", "hand-empty"), 0),
}
ACTIONS = {
    Op.PICKUP: (("pickup", "pick-up"), 1),
    Op.PUTDOWN: (("putdown", "put-down"), 1),
    Op.STACK: (("stack",), 2),
    Op.UNSTACK: (("unstack",), 2),
}


@dataclass(frozen=True)
class PddlTask:
    """A task read from PDDL, with the domain's own spelling of each action."""

    task: StackTask
    action_names: tuple[tuple[Op, str], ...]

    def line(self, action: StackAction) -> str:
        name = dict(self.action_names)[action.op]
        names = self.task.blocks
        if action.op in (Op.STACK, Op.UNSTACK):
            return f"({name} {names[action.block]} {names[action.dest]})"
        return f"({name} {names[action.block]})"


def _natural(name: str) -> tuple[Any, ...]:
    return tuple(int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name))


def _parse(kind: str, path: Path) -> Any:
    import pddl

    if not path.is_file():
        raise NeuroplannerError(f"{kind} file {path} does not exist; give a PDDL {kind} file")
    try:
        return pddl.parse_domain(path) if kind == "domain" else pddl.parse_problem(path)
    except Exception as err:  # the library raises several types; one line for the user
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise NeuroplannerError(f"{path}: not a PDDL {kind} the parser reads: {first}") from err


def check_domain(domain: Any, path: Path) -> tuple[dict[str, str], tuple[tuple[Op, str], ...]]:
    """The domain's spelling of each predicate and action; a one-line error if it is not the
    4-operator Blocksworld."""
    preds = {p.name: len(p.terms) for p in domain.predicates}
    acts = {a.name: len(a.parameters) for a in domain.actions}
    spell: dict[str, str] = {}
    for ours, (names, arity) in PREDICATES.items():
        hit = [n for n in names if preds.get(n) == arity]
        if not hit:
            raise NeuroplannerError(
                f"{path}: not the 4-operator Blocksworld: no predicate {names[0]} of arity {arity}"
                f" (it has {sorted(preds)})"
            )
        spell[ours] = hit[0]
    ops = []
    for op, (names, arity) in ACTIONS.items():
        hit = [n for n in names if acts.get(n) == arity]
        if not hit:
            raise NeuroplannerError(
                f"{path}: not the 4-operator Blocksworld: no action {names[0]} of arity {arity}"
                f" (it has {sorted(acts)})"
            )
        ops.append((op, hit[0]))
    if len(acts) != 4:
        raise NeuroplannerError(f"{path}: not the 4-operator Blocksworld: actions {sorted(acts)}")
    return spell, tuple(ops)


def read_task(domain_path: Path | str, problem_path: Path | str) -> PddlTask:
    """Read a Blocksworld domain and problem into a :class:`PddlTask`."""
    from pddl.logic.base import And
    from pddl.logic.predicates import Predicate

    dpath, ppath = Path(domain_path), Path(problem_path)
    spell, ops = check_domain(_parse("domain", dpath), dpath)
    prob = _parse("problem", ppath)
    ours = {v: k for k, v in spell.items()}
    names = tuple(sorted((o.name for o in prob.objects), key=_natural))
    index = {b: i for i, b in enumerate(names)}
    below: list[int | None] = [None] * len(names)

    def args(atom: Any) -> list[int]:
        return [index[t.name] for t in atom.terms]

    def where(atom: Any, what: str) -> tuple[str, list[int]]:
        if not isinstance(atom, Predicate) or atom.name not in ours:
            raise NeuroplannerError(f"{ppath}: {what} holds {atom}, not a Blocksworld atom")
        return ours[atom.name], args(atom)

    for atom in prob.init:
        kind, a = where(atom, ":init")
        pos = {"on": lambda a: a[1], "ontable": lambda a: TABLE, "holding": lambda a: HELD}
        if kind in pos:
            if below[a[0]] is not None:
                raise NeuroplannerError(f"{ppath}: block {names[a[0]]} stands in two places")
            below[a[0]] = pos[kind](a)
    loose = [names[i] for i, b in enumerate(below) if b is None]
    if loose:
        raise NeuroplannerError(f"{ppath}: :init places no block under {loose[:5]}")
    try:
        init = StackState(tuple(b for b in below if b is not None))
    except NeuroplannerError as err:
        raise NeuroplannerError(f"{ppath}: :init is no legal state: {err}") from err
    goal_f = prob.goal
    parts = list(goal_f.operands) if isinstance(goal_f, And) else [goal_f]
    goal: list[int | None] = [None] * len(names)
    clear: set[int] = set()
    for atom in parts:
        kind, a = where(atom, ":goal")
        if kind == "on":
            goal[a[0]] = a[1]
        elif kind == "ontable":
            goal[a[0]] = TABLE
        elif kind == "clear":
            clear.add(a[0])
        elif kind == "holding":
            raise NeuroplannerError(f"{ppath}: a goal that holds a block is not supported")
    if all(g is not None for g in goal):
        clear = set()  # a complete goal implies its clear atoms; check they agree
        bad = [names[c] for c in _goal_clear(parts, ours, index) if c in goal]
        if bad:
            raise NeuroplannerError(f"{ppath}: the goal wants {bad} clear and carrying a block")
    try:
        task = StackTask(names, init, tuple(goal), tuple(sorted(clear)))
    except NeuroplannerError as err:
        raise NeuroplannerError(f"{ppath}: the goal is unreachable: {err}") from err
    return PddlTask(task, ops)


def _goal_clear(parts: Sequence[Any], ours: dict[str, str], index: dict[str, int]) -> list[int]:
    return [index[p.terms[0].name] for p in parts if ours.get(p.name) == "clear"]


def plan_text(ptask: PddlTask, plan: Sequence[StackAction]) -> str:
    """An IPC plan file: one action per line, then the unit cost."""
    lines = [ptask.line(a) for a in plan if a.op is not Op.DONE]
    return "".join(f"{x}\n" for x in lines) + f"; cost = {len(lines)} (unit cost)\n"


def write_plan(path: Path | str, ptask: PddlTask, plan: Sequence[StackAction]) -> None:
    """Write the plan file atomically."""
    write_text(path, plan_text(ptask, plan))


def validate(domain_path: Path | str, problem_path: Path | str, plan_text_: str) -> str | None:
    """Check a plan with unified-planning's sequential plan validator on the original PDDL;
    ``None`` when valid, else the validator's reason."""
    import unified_planning.shortcuts as ups
    from unified_planning.engines import ValidationResultStatus
    from unified_planning.io import PDDLReader

    ups.get_environment().credits_stream = None
    reader = PDDLReader()
    problem = reader.parse_problem(str(domain_path), str(problem_path))
    body = "\n".join(x for x in plan_text_.splitlines() if not x.strip().startswith(";"))
    plan = reader.parse_plan_string(problem, body)
    with ups.PlanValidator(problem_kind=problem.kind, plan_kind=plan.kind) as v:
        res = v.validate(problem, plan)
    if res.status == ValidationResultStatus.VALID:
        return None
    return str(res.reason or res.status)
