"""The rearrangement table: conditions x planners on the same episodes, and its markdown."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

from neuroplanner.evaluation.rearrange.loop import (
    Episodes,
    condition_name,
    condition_row,
    grid_condition,
    run_condition,
    summarize,
)
from neuroplanner.evaluation.rearrange.policies import ExpertPolicy, RearrangePolicy
from neuroplanner.world.harness import Condition as HarnessCondition

# --- the table ---------------------------------------------------------------------------------
SEEN = ((2, 10), (4, 10))
UNSEEN = ((8, 10), (16, 10), (32, 16), (64, 16), (64, 32), (128, 32))
TABLE_P = (0.0, 0.2, 0.45)
TABLE_Q = (0.0, 0.05)


def table_conditions(
    sizes: Sequence[tuple[int, int]] = SEEN + UNSEEN,
    ps: Sequence[float] = TABLE_P,
    qs: Sequence[float] = TABLE_Q,
    episodes: int = 1000,
    swap_episodes: int = 10_000,
) -> list[HarnessCondition]:
    """The issue's table: every size at every p and q, then the thesis's swap at p 0.6."""
    out = [grid_condition(n, g, p, q, episodes) for n, g in sizes for p in ps for q in qs]
    if swap_episodes:
        out.append(grid_condition(2, 10, 0.6, 0.0, swap_episodes, task="swap"))
    return out


@dataclass(frozen=True)
class Entry:
    """A planner in the table: ``make(cond)`` builds it for a condition, or returns None where
    it cannot run (a fixed-input network at another N); ``max_episodes`` caps slow ones and
    ``max_cubes`` skips sizes they cannot finish."""

    name: str
    make: Callable[[HarnessCondition], RearrangePolicy | None]
    max_episodes: int | None = None
    max_cubes: int | None = None
    interventions: Callable[[RearrangePolicy], int] = lambda _pol: 0
    hide_skipped: bool = False  # leave conditions it does not run out of the table


def build_table(
    entries: Sequence[Entry],
    conditions: Sequence[HarnessCondition],
    progress: Callable[[str], None] | None = None,
) -> list[dict]:
    """One row per (condition, planner), all on the same seeds; the expert runs on each
    condition (and on each reduced episode count) to give ``steps_over_expert``."""
    rows: list[dict] = []
    for cond in conditions:
        experts: dict[int, Episodes] = {}
        for ent in entries:
            head = condition_row(cond, ent.name)
            pol = None if ent.max_cubes and cond.n_cubes > ent.max_cubes else ent.make(cond)
            if pol is None:
                if not ent.hide_skipped:
                    rows.append({**head, "episodes": 0, "skipped": True})
                continue
            c = (
                cond
                if not ent.max_episodes
                else replace(cond, seeds=cond.seeds[: ent.max_episodes])
            )
            if c.episodes not in experts:
                experts[c.episodes] = run_condition(ExpertPolicy(), c, traces=0)
            ep = run_condition(pol, c)
            rows.append({**head, **summarize(ep, experts[c.episodes], ent.interventions(pol))})
            if progress:
                r = rows[-1]
                progress(
                    f"{condition_name(cond)} {ent.name}: {r['success']} % ({r['ci_low']}) "
                    f"in {r['seconds']} s"
                )
    return rows


def table_compact(rows: Sequence[dict], planners: Sequence[str]) -> str:
    """One line per planner and size, one column per (p, q): success % and, in brackets, the
    95 % lower bound; then the worst lower bound and the worst steps over optimal."""
    pq = list(dict.fromkeys((r["p"], r["q"]) for r in rows if r["task"] == "rearrange"))
    head = "| planner | N, G | " + " | ".join(f"p {p}, q {q}" for p, q in pq) + " |\n"
    head += "|---|---|" + "---|" * len(pq) + "\n"
    lines = []
    for name in planners:
        mine = [r for r in rows if r["planner"] == name and not r.get("skipped")]
        sizes = dict.fromkeys((r["n_cubes"], r["grid"]) for r in mine if r["task"] == "rearrange")
        for n, g in sizes:
            cell = {
                (r["p"], r["q"]): f"{r['success']:g} ({r['ci_low']:.1f}; {r['episodes']})"
                for r in mine
                if r["task"] == "rearrange" and (r["n_cubes"], r["grid"]) == (n, g)
            }
            lines.append(
                f"| {name} | {n}, {g} | " + " | ".join(cell.get(k, "—") for k in pq) + " |"
            )
    out = head + "\n".join(lines) + "\n"
    out += "\nCells: success % (95 % Wilson lower bound; episodes).\n"
    for name in planners:
        mine = [r for r in rows if r["planner"] == name and not r.get("skipped")]
        if mine:
            worst = min(mine, key=lambda r: r["ci_low"])
            steps = max(r["steps_over_optimal"] for r in mine)
            over = max(r["steps_over_expert"] for r in mine)
            swap = [r for r in mine if r["task"] == "swap"]
            out += (
                f"- {name}: worst lower bound {worst['ci_low']:.2f} % ({worst['condition']}); "
                f"steps / optimal at most {steps}; steps / expert at most {over}"
                + (
                    f"; swap p 0.6: {swap[0]['success']:g} % of {swap[0]['episodes']}"
                    if swap
                    else ""
                )
                + "\n"
            )
    return out


def table_markdown(rows: Sequence[dict]) -> str:
    """The README table: one line per condition and planner."""
    head = (
        "| condition | planner | episodes | success % | 95% CI | steps / expert | "
        "steps / optimal | optimal decisions % | Done unsolved | inapplicable |\n"
        "|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in rows:
        if r.get("skipped"):
            lines.append(f"| {r['condition']} | {r['planner']} | — | — | — | — | — | — | — | — |")
            continue
        lines.append(
            f"| {r['condition']} | {r['planner']} | {r['episodes']} | {r['success']} | "
            f"{r['ci_low']:.2f}-{r['ci_high']:.2f} | {r['steps_over_expert']} | "
            f"{r['steps_over_optimal']} | {r['optimal_decisions_pct']} | {r['done_unsolved']} | "
            f"{r['inapplicable']} |"
        )
    return head + "\n".join(lines) + "\n"
