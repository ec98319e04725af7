"""Stacking policies by name, and one PDDL task solved by one of them (``neuroplanner plan``).

:data:`STACK_POLICIES` maps a name to a constructor of a policy with the one contract
(``name``, ``reset(task)``, ``act(obs)``); ``act`` is given the
:class:`~neuroplanner.world.stacking.state.StackState` itself. Anything else is read as a
learned model (a directory or a shipped name) by
``neuroplanner.online.stacking.load_stack_policy``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.harness import run_episode
from neuroplanner.world.stacking.env import ExpertPolicy, StackEnv
from neuroplanner.world.stacking.expert import us_plan
from neuroplanner.world.stacking.state import (
    DONE,
    StackAction,
    StackState,
    StackTask,
    apply,
    inapplicable,
)


class PlanPolicy:
    """A whole-plan planner replayed one action at a time (for plain baselines)."""

    def __init__(self, name: str, planner: Callable[[StackTask, StackState], list[StackAction]]):
        self._name, self._planner = name, planner
        self._task: StackTask | None = None
        self._plan: list[StackAction] = []
        self._next: StackState | None = None

    @property
    def name(self) -> str:
        return self._name

    def reset(self, task: StackTask) -> None:
        self._task, self._plan, self._next = task, [], None

    def act(self, obs: Any) -> StackAction:
        assert self._task is not None, "call reset(task) first"
        state = obs if isinstance(obs, StackState) else StackState(tuple(obs["below"]))
        if state != self._next:  # off the plan (or at the start): plan again from here
            self._plan = list(reversed(self._planner(self._task, state)))
        if not self._plan:
            return DONE
        act = self._plan.pop()
        self._next = apply(state, act)
        return act


STACK_POLICIES: dict[str, Callable[[], Any]] = {
    "expert": lambda: ExpertPolicy(table=True),
    "gn1": lambda: ExpertPolicy(table=False),
    "us-greedy": lambda: PlanPolicy("us-greedy", us_plan),
}
DEFAULT_MODEL = "blocksworld"


def load_policy(name_or_path: str | None) -> Any:
    """A policy by registry name, else a learned model (directory or shipped name). ``None``:
    the shipped ``blocksworld`` model, or the expert (with a line on stderr) when it is not
    there."""
    if name_or_path is not None and name_or_path in STACK_POLICIES:
        return STACK_POLICIES[name_or_path]()
    target = DEFAULT_MODEL if name_or_path is None else name_or_path
    try:
        from neuroplanner.online.stacking import load_stack_policy  # type: ignore[import-not-found,unused-ignore]
    except ImportError as err:
        if name_or_path is None:
            print(
                "no learned blocksworld planner in this install; planning with the expert",
                file=sys.stderr,
            )
            return STACK_POLICIES["expert"]()
        raise NeuroplannerError(
            f"--policy {name_or_path}: not one of {sorted(STACK_POLICIES)} and no learned "
            "planner is installed to read it as a model"
        ) from err
    try:
        return load_stack_policy(target)
    except (NeuroplannerError, OSError) as err:
        if name_or_path is None:
            print(
                f"model {DEFAULT_MODEL} not found ({err}); planning with the expert",
                file=sys.stderr,
            )
            return STACK_POLICIES["expert"]()
        raise


def policy_plan(policy: Any, task: StackTask, max_steps: int | None = None) -> list[StackAction]:
    """Run ``policy`` on the deterministic task until it says done (the harness's scalar loop
    on a failure-free ``StackEnv`` that shows the policy the state itself); the plan it took.
    A Done on an unsolved state, an inapplicable action or no Done within the budget is an
    error naming the policy."""
    budget = max_steps if max_steps is not None else 8 * task.n + 16
    env = StackEnv(task=task, max_steps=budget, state_obs=True)
    checked = _Checked(policy)
    rec = run_episode(env, checked, seed=0)
    if rec.success:
        return checked.plan
    if checked.done:
        raise NeuroplannerError(f"policy {policy.name} said done on an unsolved state")
    raise NeuroplannerError(f"policy {policy.name} did not finish within {budget} actions")


class _Checked:
    """``policy`` with each of its actions checked applicable, and its actions kept (the plan):
    an open-loop plan has no failures to recover from, so an inapplicable action is an error."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy
        self.name: str = policy.name
        self.plan: list[StackAction] = []
        self.done = False

    def reset(self, task: StackTask) -> None:
        self.policy.reset(task)
        self.plan, self.done = [], False

    def act(self, s: StackState) -> StackAction:
        act = self.policy.act(s)
        if act == DONE or act.op.name == "DONE":
            self.done = True
            return DONE
        why = inapplicable(s, act)
        if why is not None:
            raise NeuroplannerError(f"policy {self.name} chose {act}: ({why}) fails")
        self.plan.append(act)
        return act


@dataclass(frozen=True)
class PlanResult:
    """One solved task: the plan file's text, its cost, the validator's verdict, a bound."""

    policy: str
    cost: int
    lower_bound: int
    seconds: float
    valid: bool
    reason: str | None
    text: str


def solve(
    domain: Path, problem: Path, policy: str | None = None, validate_plan: bool = True
) -> PlanResult:
    """Read the task, plan with ``policy``, validate with unified-planning."""
    from neuroplanner.world.stacking.expert import lower_bound
    from neuroplanner.world.stacking.pddl_io import plan_text, read_task, validate

    pt = read_task(domain, problem)
    pol = load_policy(policy)
    t0 = time.perf_counter()
    plan = policy_plan(pol, pt.task)
    secs = time.perf_counter() - t0
    text = plan_text(pt, plan)
    reason = validate(domain, problem, text) if validate_plan else None
    return PlanResult(
        pol.name,
        len(plan),
        lower_bound(pt.task, pt.task.init),
        secs,
        reason is None,
        reason,
        text,
    )
