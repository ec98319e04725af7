"""Beyond closed loops: the Done scan over random legal states, batch-1 latency against N,
and the sweep plot."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.evaluation.rearrange.policies import RearrangePolicy, StepPolicy
from neuroplanner.evaluation.rearrange.table import SEEN, UNSEEN
from neuroplanner.world.domain import (
    Domain,
    Primitive,
    State,
    Task,
)
from neuroplanner.world.rearrange import random_task
from neuroplanner.world.rearrange_batch import (
    EVAL_SEED,
    STOP,
    StateBatch,
    TaskBatch,
    occupancy,
)
from neuroplanner.world.rearrange_batch_expert import applicable, optimal_mask


# --- the Done scan: any legal state, not only the ones an expert visits ----------------------
def random_tasks(n_cubes: int, grid: int, count: int, rng: np.random.Generator) -> TaskBatch:
    """``count`` uniform tasks at once (vectorised random_task: goals, a buffer clear of every
    goal, starts clear of the buffer)."""
    cells = grid * grid
    if n_cubes > cells - 1:
        raise NeuroplannerError(f"{n_cubes} cubes do not fit a {grid}x{grid} grid with a buffer")
    perm = np.argsort(rng.random((count, cells)), 1)
    goal, buffer = perm[:, :n_cubes], perm[:, n_cubes]
    keys = rng.random((count, cells))
    keys[np.arange(count), buffer] = 2.0
    start = np.argsort(keys, 1)[:, :n_cubes]
    return TaskBatch(grid, start, goal, buffer, np.arange(count, dtype=np.int64))


def random_states(
    tasks: TaskBatch, rng: np.random.Generator, near: np.ndarray, held: np.ndarray
) -> StateBatch:
    """Legal states of ``tasks``: uniform arrangements where ``near`` is False; where it is
    True, the goal arrangement with k of the cubes (k uniform in 1..N) moved to random cells
    (the states close to done, where a premature Done is most tempting). Where ``held``, one
    random cube is in the gripper. Any cell may be taken, the buffer and others' goals too."""
    e, n, cells = tasks.episodes, tasks.n_cubes, tasks.grid**2
    r = np.arange(e)[:, None]
    pos = np.argsort(rng.random((e, cells)), 1)[:, :n]
    k = rng.integers(1, n + 1, size=e)
    rank = np.argsort(np.argsort(rng.random((e, n)), 1), 1)
    moved = rank < k[:, None]
    keys = rng.random((e, cells))
    keys[np.broadcast_to(r, (e, n))[~moved], tasks.goal[~moved]] = 2.0  # kept cubes stay home
    fresh = np.argsort(keys, 1)[r, rank]
    near_pos = np.where(moved, fresh, tasks.goal)
    pos = np.where(near[:, None], near_pos, pos)
    hold = np.where(held, rng.integers(0, n, size=e), -1)
    pos[np.flatnonzero(held), hold[held]] = -1
    return StateBatch(pos, hold)


def done_scan(
    policy: RearrangePolicy,
    n_cubes: int,
    grid: int,
    states: int = 1_000_000,
    seed: int = EVAL_SEED,
    chunk: int = 20_000,
) -> dict:
    """One decision on each of ``states`` random legal states (half uniform, half near the
    goal; half of each with a cube in the gripper), each with its own random task given at
    reset: how often the planner says Done on an unsolved table, on the hand-empty unsolved
    ones (the states no failure of the thesis's swap produces), and how often it is optimal."""
    rng = np.random.default_rng(seed)
    keys = (
        "states",
        "unsolved",
        "done_unsolved",
        "hand_empty_unsolved",
        "done_hand_empty_unsolved",
        "solved",
        "done_solved",
        "inapplicable",
        "optimal",
    )
    tot = dict.fromkeys(keys, 0)
    t0 = time.perf_counter()
    for lo in range(0, states, chunk):
        c = min(chunk, states - lo)
        tasks = random_tasks(n_cubes, grid, c, rng)
        near, held = rng.random(c) < 0.5, rng.random(c) < 0.5
        st = random_states(tasks, rng, near, held)
        policy.reset_batch(tasks)
        acts = policy.act_batch(st.take(np.arange(c)), np.arange(c))
        occ = occupancy(st.pos, grid * grid)
        solved = (st.held < 0) & (st.pos == tasks.goal).all(1)
        done = acts.kind == STOP
        empty = st.held < 0
        tot["states"] += c
        tot["unsolved"] += int((~solved).sum())
        tot["done_unsolved"] += int((done & ~solved).sum())
        tot["hand_empty_unsolved"] += int((empty & ~solved).sum())
        tot["done_hand_empty_unsolved"] += int((done & empty & ~solved).sum())
        tot["solved"] += int(solved.sum())
        tot["done_solved"] += int((done & solved).sum())
        tot["inapplicable"] += int((~applicable(st.held, occ, acts, n_cubes)).sum())
        tot["optimal"] += int(optimal_mask(tasks, st, acts, occ).sum())
    out: dict = {"planner": policy.name, "n_cubes": n_cubes, "grid": grid, **tot}
    out["optimal_pct"] = round(100 * tot["optimal"] / max(1, tot["states"]), 4)
    out["seconds"] = round(time.perf_counter() - t0, 2)
    out["seed"] = seed
    return out


SCAN_SIZES = ((2, 10), (8, 10), (32, 16))  # the N = 2, 8 and 32, on table grids


def scan_markdown(scans: Sequence[dict]) -> str:
    """The Done-scan table: premature Done among all unsolved and hand-empty unsolved states."""
    head = (
        "| planner | N, G | states | Done on unsolved | Done on hand-empty unsolved | "
        "optimal decisions % | inapplicable |\n|---|---|---|---|---|---|---|\n"
    )
    return head + "".join(
        f"| {s['planner']} | {s['n_cubes']}, {s['grid']} | {s['states']} | "
        f"{s['done_unsolved']} / {s['unsolved']} | "
        f"{s['done_hand_empty_unsolved']} / {s['hand_empty_unsolved']} | {s['optimal_pct']} | "
        f"{s['inapplicable']} |\n"
        for s in scans
    )


# --- latency at batch 1 ----------------------------------------------------------------------
SWEEP_GRID = {1: 10, 2: 10, 4: 10, 8: 10, 16: 10, 32: 16, 64: 16, 128: 32}


def trajectory_states(
    n_cubes: int, grid: int, decisions: int, seed: int
) -> list[tuple[Task, list[State]]]:
    """Episodes of the expert under failures (p 0.2): the states a planner really meets, as
    (task, states) pairs with ``decisions`` states in all."""
    from neuroplanner.world.rearrange import expert_action

    dom, rng, out, left = Domain(grid), np.random.default_rng(seed), [], decisions
    while left > 0:
        task = random_task(dom, n_cubes, rng)
        state, seen = task.initial_state, []
        while left > 0:
            seen.append(state)
            left -= 1
            a = expert_action(dom, task, state)
            if a.kind is Primitive.DONE:
                break
            fail = rng.random() < 0.2
            state = dom.apply_failed(state, a, rng) if fail else dom.apply(state, a)
        out.append((task, seen))
    return out


def decision_latency(
    make: Callable[[Domain], StepPolicy],
    n_cubes: int,
    grid: int,
    decisions: int = 100,
    runs: int = 5,
    seed: int = 0,
) -> dict:
    """Seconds per batch-1 ``act`` (reset excluded) along expert trajectories: each run times
    the same ``decisions`` decisions; the record gives the median and the min-max over runs
    of the per-run mean."""
    eps = trajectory_states(n_cubes, grid, decisions, seed)
    dom = Domain(grid)
    per_run = []
    for _ in range(runs):
        spent = 0.0
        for task, states in eps:
            pol = make(dom)
            pol.reset(task)
            for s in states:
                t = time.perf_counter()
                pol.act(s)
                spent += time.perf_counter() - t
        per_run.append(spent / decisions)
    return {
        "n_cubes": n_cubes,
        "grid": grid,
        "decisions": decisions,
        "runs": runs,
        "median_s": float(np.median(per_run)),
        "min_s": float(np.min(per_run)),
        "max_s": float(np.max(per_run)),
    }


def latency_sweep(
    name: str,
    make: Callable[[Domain], StepPolicy],
    sizes: Sequence[int] = (2, 4, 8, 16, 32, 64, 128),
    decisions: int = 100,
    runs: int = 5,
    stop_above_s: float | None = None,
) -> list[dict]:
    """:func:`decision_latency` for each N (grid from :data:`SWEEP_GRID`); with
    ``stop_above_s``, the sweep ends after the first N whose median exceeds it."""
    out = []
    for n in sizes:
        rec = {"planner": name, **decision_latency(make, n, SWEEP_GRID.get(n, 32), decisions, runs)}
        out.append(rec)
        if stop_above_s is not None and rec["median_s"] > stop_above_s:
            break
    return out


def sweep_plot(
    table: Sequence[dict],
    latency: Sequence[dict],
    path: str | object,
    p: float = 0.45,
    q: float = 0.05,
    sizes: Sequence[tuple[int, int]] | None = None,
) -> None:
    """The success-and-latency-against-N figure: left, success (95 % interval) per planner at
    (p, q) on ``sizes`` (default: the issue's table sizes, SEEN + UNSEEN); right, seconds per
    batch-1 decision (median, min-max bars) per planner, log scale."""
    from pathlib import Path

    from neuroplanner.plots import _plt, _save

    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    rows = [
        r
        for r in table
        if not r.get("skipped")
        and r.get("task") == "rearrange"
        and r["episodes"] >= 100
        and (r["n_cubes"], r["grid"]) in set(sizes if sizes is not None else SEEN + UNSEEN)
    ]
    for name in dict.fromkeys(r["planner"] for r in rows):
        pts = sorted(
            (r["n_cubes"], r["grid"], r["success"], r["ci_low"], r["ci_high"])
            for r in rows
            if r["planner"] == name and r["p"] == p and r["q"] == q
        )
        if not pts:
            continue
        x = [f"{n}/{g}" for n, g, *_ in pts]
        y = np.array([s for *_, s, _, _ in pts])
        err = np.array([[s - lo for *_, s, lo, _ in pts], [hi - s for *_, s, _, hi in pts]])
        a1.errorbar(x, y, yerr=err, marker="o", capsize=3, label=name)
    a1.set_xlabel("cubes / grid")
    a1.set_ylabel("success % (95 % Wilson interval)")
    a1.set_title(f"closed-loop success, p={p}, q={q}, shield off (>= 100 episodes)")
    if a1.lines:
        a1.legend(fontsize=8)
    for name in dict.fromkeys(r["planner"] for r in latency):
        lat = sorted(
            (r["n_cubes"], r["median_s"], r["min_s"], r["max_s"])
            for r in latency
            if r["planner"] == name and r["median_s"] is not None
        )
        n = np.array([t[0] for t in lat])
        med = np.array([t[1] for t in lat])
        err = np.array([[t[1] - t[2] for t in lat], [t[3] - t[1] for t in lat]])
        a2.errorbar(n, med, yerr=err, marker="o", capsize=3, label=name)
    a2.axhline(10.0, color="grey", ls=":", lw=1)
    a2.set_xscale("log", base=2)
    a2.set_yscale("log")
    a2.set_xlabel("cubes N")
    a2.set_ylabel("seconds per decision (batch 1, CPU)")
    a2.set_title("time per decision")
    a2.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, Path(str(path)))
