"""The optimal two-arm makespan: a time-indexed CP-SAT model, and a breadth-first check of it.

The yardstick of issue 20. Without failures the two-arm world is deterministic, so the fewest
ticks from a state to the goal is a shortest path over joint actions. :func:`bfs_makespan`
finds it by breadth-first search over every conflict-free joint action (tiny tasks only);
:func:`optimal_makespan` solves the same problem as a 0-1 program with OR-Tools CP-SAT, which
scales to the issue's N <= 6 on a 10x10 table (it models only the cells a plan can need,
:func:`model_cells`). The test suite holds the two to each other.

The model, for a horizon of ``T`` ticks (tried upwards from the lower bound; the first feasible
``T`` is the optimum, the expert's failure-free makespan caps it):

- ``at[c,k,t]``: cube ``c`` on cell ``k``; ``hold[c,a,t]``: arm ``a`` holds ``c``; each cube is
  in exactly one place, a cell holds at most one cube, an arm at most one;
- ``pick[a,c,k,t]`` / ``put[a,c,k,t]`` for the cells ``k`` arm ``a`` reaches: at most one
  primitive per arm per tick; a pick needs the cube on ``k`` and the hand empty at ``t``; a
  place needs the cube in the hand and ``k`` empty at ``t`` (the world's rule: preconditions are
  read at the start of the tick, so no two arms place on one cell and no arm places where the
  other picks);
- ``at[c,k,t+1] = at[c,k,t] - sum_a pick + sum_a put``, ``hold`` likewise;
- every cube on its goal at ``T`` (hands empty follows).
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import gymnasium as gym

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import Pos, Task
from neuroplanner.world.harness import Record, run_episode
from neuroplanner.world.twoarms.env import TwoArmExpert, TwoArmsEnv
from neuroplanner.world.twoarms.expert import makespan_lower_bound
from neuroplanner.world.twoarms.rules import (
    LEFT,
    RIGHT,
    WAIT,
    JointAction,
    TwoArmDomain,
    TwoArmState,
    arm_pick,
    arm_place,
    conflict,
    solved,
)


def expert_makespan(dom: TwoArmDomain, task: Task, state: TwoArmState, limit: int = 10_000) -> int:
    """The expert's makespan without failures (``limit`` + 1 if it does not finish)."""
    return _expert_run(dom, task, state, limit + 1).steps


def _expert_run(dom: TwoArmDomain, task: Task, state: TwoArmState, budget: int) -> Record:
    """The expert's failure-free episode from ``state``, at most ``budget`` ticks: the
    harness's scalar loop on :class:`~neuroplanner.world.twoarms.env.TwoArmsEnv` (no failures,
    no disturbances, so nothing is drawn), its joint actions kept."""
    env = TwoArmsEnv(task.n_cubes, dom.grid, dom.split, max_steps=budget)
    if env.domain != dom:
        raise NeuroplannerError(f"{dom} is no two-arm world of a grid and a split")
    options = {"task": task, "state": state}
    return run_episode(env, TwoArmExpert(dom), None, options=options, view=_state, keep=True)


def _state(env: gym.Env, obs: Any, info: Any) -> TwoArmState:
    return env.unwrapped.state  # type: ignore[attr-defined]


# --- breadth-first search over joint actions ---------------------------------------------------
def joint_actions(dom: TwoArmDomain, state: TwoArmState) -> Iterator[JointAction]:
    """Every applicable, conflict-free joint action except (Wait, Wait)."""
    for a in dom.legal_actions(state, LEFT):
        for b in dom.legal_actions(state, RIGHT):
            if (a, b) != (WAIT, WAIT) and conflict((a, b)) is None:
                yield (a, b)


def bfs_makespan(
    dom: TwoArmDomain, task: Task, state: TwoArmState, max_states: int = 2_000_000
) -> int:
    """The optimal makespan by breadth-first search (exact; tiny tasks only)."""
    if solved(task, state):
        return 0
    seen = {state}
    frontier: deque[tuple[TwoArmState, int]] = deque([(state, 0)])
    while frontier:
        s, d = frontier.popleft()
        for joint in joint_actions(dom, s):
            nxt = dom.successor(s, joint)
            if nxt in seen:
                continue
            if solved(task, nxt):
                return d + 1
            seen.add(nxt)
            if len(seen) > max_states:
                raise NeuroplannerError(f"the search passed {max_states} states: use a tinier task")
            frontier.append((nxt, d + 1))
    raise NeuroplannerError("no plan reaches the goal from this state")


# --- CP-SAT --------------------------------------------------------------------------------------
def model_cells(dom: TwoArmDomain, task: Task, state: TwoArmState) -> list[Pos]:
    """The cells the model needs: every occupied cell and every goal, plus ``N`` other free
    cells of each reach class (left only, band, right only).

    That loses no plan: cells that are nobody's goal and empty now differ only by which arms
    reach them, and at any tick at most ``N - 1`` cubes stand on such cells of a class (``N - 2``
    when both arms are about to place), so ``N`` of each class always leave a free one for
    every place a plan makes; relabelling them turns any plan into one that uses these.
    """
    n = len(state.positions)
    keep = {(p[0], p[1]) for p in state.positions if p is not None}
    keep |= {(g[0], g[1]) for g in task.goal}
    spare: dict[tuple[int, ...], int] = {}
    out = []
    for c in dom.cells():
        if c in keep:
            out.append(c)
            continue
        cls = dom.arms_reaching(c)
        if spare.get(cls, 0) < n:
            spare[cls] = spare.get(cls, 0) + 1
            out.append(c)
    return out


@dataclass(frozen=True)
class Optimum:
    """A CP-SAT answer: the makespan, whether it is proved optimal, the plan, the wall time."""

    makespan: int
    optimal: bool
    plan: tuple[JointAction, ...]
    seconds: float
    horizon: int


def optimal_makespan(
    dom: TwoArmDomain,
    task: Task,
    state: TwoArmState,
    time_limit: float = 60.0,
    seed: int = 0,
) -> Optimum:
    """The fewest ticks from ``state`` to the goal without failures, by CP-SAT.

    Horizons are tried upwards from :func:`makespan_lower_bound`: the first ``T`` at which the
    goal is reachable is the optimum (every shorter one was proved infeasible); the expert's
    makespan caps the search, so its plan length is the answer when nothing shorter exists.
    One worker, seeded: the same call gives the same plan. ``optimal`` is False when a solve
    ran out of ``time_limit`` (seconds in all) first; ``makespan`` is then the best plan known.
    """
    t0 = time.perf_counter()
    cap = expert_makespan(dom, task, state)
    cells = model_cells(dom, task, state)
    for horizon in range(makespan_lower_bound(dom, task, state), cap):
        left = time_limit - (time.perf_counter() - t0)
        if left <= 0:
            break
        found, plan = _solve(dom, task, state, cells, horizon, left, seed)
        if found is None:
            break  # out of time
        if found:
            return Optimum(horizon, True, plan, time.perf_counter() - t0, horizon)
    else:
        return Optimum(cap, True, _expert_plan(dom, task, state), time.perf_counter() - t0, cap)
    return Optimum(cap, False, _expert_plan(dom, task, state), time.perf_counter() - t0, cap)


def _expert_plan(dom: TwoArmDomain, task: Task, state: TwoArmState) -> tuple[JointAction, ...]:
    rec = _expert_run(dom, task, state, 10_001)
    if not rec.success and rec.steps:
        raise NeuroplannerError(f"the expert did not solve the table in {rec.steps} ticks")
    return tuple(rec.actions)


def _solve(
    dom: TwoArmDomain,
    task: Task,
    state: TwoArmState,
    cells: list[Pos],
    T: int,
    time_limit: float,
    seed: int,
) -> tuple[bool | None, tuple[JointAction, ...]]:
    """Whether a plan of ``T`` ticks exists (None: not decided in time), and that plan."""
    from ortools.sat.python import cp_model

    if T == 0:
        return solved(task, state), ()
    n = len(state.positions)
    index = {c: i for i, c in enumerate(cells)}
    K = range(len(cells))
    arms = (LEFT, RIGHT)
    reach = {a: [k for k, c in enumerate(cells) if dom.reaches(a, c)] for a in arms}
    m = cp_model.CpModel()
    at = {(c, k, t): m.new_bool_var("") for c in range(n) for k in K for t in range(T + 1)}
    hold = {(c, a, t): m.new_bool_var("") for c in range(n) for a in arms for t in range(T + 1)}
    pick = {
        (a, c, k, t): m.new_bool_var("")
        for a in arms
        for c in range(n)
        for k in reach[a]
        for t in range(T)
    }
    put = {
        (a, c, k, t): m.new_bool_var("")
        for a in arms
        for c in range(n)
        for k in reach[a]
        for t in range(T)
    }
    goal = [index[(g[0], g[1])] for g in task.goal]
    for c, p in enumerate(state.positions):  # the start state and the goal
        for k in K:
            m.add(at[c, k, 0] == int(p is not None and index[(p[0], p[1])] == k))
        for a in arms:
            m.add(hold[c, a, 0] == int(state.held[a] == c))
        m.add(at[c, goal[c], T] == 1)
    for t in range(T + 1):
        for c in range(n):
            m.add(sum(at[c, k, t] for k in K) + sum(hold[c, a, t] for a in arms) == 1)
        for k in K:
            m.add(sum(at[c, k, t] for c in range(n)) <= 1)
        for a in arms:
            m.add(sum(hold[c, a, t] for c in range(n)) <= 1)
    for t in range(T):
        for a in arms:
            picks = [pick[a, c, k, t] for c in range(n) for k in reach[a]]
            puts = [put[a, c, k, t] for c in range(n) for k in reach[a]]
            m.add(sum(picks) + sum(puts) <= 1)
            m.add(sum(picks) + sum(hold[c, a, t] for c in range(n)) <= 1)  # hand empty
            for c in range(n):
                for k in reach[a]:
                    m.add_implication(pick[a, c, k, t], at[c, k, t])
                    m.add_implication(put[a, c, k, t], hold[c, a, t])
        for k in K:
            by = [a for a in arms if k in reach[a]]
            # a place needs its cell empty at the start of the tick
            m.add(
                sum(at[c, k, t] for c in range(n))
                + sum(put[a, c, k, t] for a in by for c in range(n))
                <= 1
            )
            for c in range(n):
                m.add(
                    at[c, k, t + 1]
                    == at[c, k, t]
                    - sum(pick[a, c, k, t] for a in by)
                    + sum(put[a, c, k, t] for a in by)
                )
        for c in range(n):
            for a in arms:
                m.add(
                    hold[c, a, t + 1]
                    == hold[c, a, t]
                    + sum(pick[a, c, k, t] for k in reach[a])
                    - sum(put[a, c, k, t] for k in reach[a])
                )
    solver = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = time_limit
    solver.parameters.num_workers = 1
    solver.parameters.random_seed = seed
    status = solver.solve(m)
    if status == cp_model.INFEASIBLE:
        return False, ()
    if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return None, ()
    plan: list[JointAction] = []
    for t in range(T):
        joint = [WAIT, WAIT]
        for a in arms:
            for c in range(n):
                for k in reach[a]:
                    if solver.value(pick[a, c, k, t]):
                        joint[a] = arm_pick(c)
                    if solver.value(put[a, c, k, t]):
                        joint[a] = arm_place(*cells[k])
        plan.append((joint[0], joint[1]))
    return True, tuple(plan)


def check_plan(
    dom: TwoArmDomain, task: Task, state: TwoArmState, plan: tuple[JointAction, ...]
) -> bool:
    """Whether ``plan`` runs (every primitive applicable, no conflict) and solves the task."""
    for joint in plan:
        if conflict(joint) is not None:
            return False
        if any(not dom.applicable(state, a, joint[a]) for a in (LEFT, RIGHT)):
            return False
        state = dom.successor(state, joint)
    return solved(task, state)
