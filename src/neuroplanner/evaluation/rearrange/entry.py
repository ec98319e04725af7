"""What ``neuroplanner rollout`` calls for a grid rearrangement: a run as a harness policy,
one condition's record, the sweep over N."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from neuroplanner.errors import NeuroplannerError
from neuroplanner.evaluation.rearrange.loop import (
    Condition,
    condition_name,
    run_condition,
    summarize,
)
from neuroplanner.evaluation.rearrange.policies import ExpertPolicy, PlannerPolicy, RearrangePolicy
from neuroplanner.evaluation.rearrange.scan import latency_sweep, sweep_plot
from neuroplanner.evaluation.rearrange.table import SEEN, UNSEEN
from neuroplanner.world.harness import Condition as HarnessCondition
from neuroplanner.world.rearrange_env import ExpertPolicy as ExpertStep


# --- entry points for the CLI ------------------------------------------------------------------
def harness_policy(run: str) -> tuple[RearrangePolicy, Any]:
    """``"expert"`` or a learned planner's model directory, as a harness policy (and the
    planner object, None for the expert)."""
    if run == "expert":
        return ExpertPolicy(), None
    try:
        from neuroplanner.online.rearrange import load_rearrange_planner
    except ImportError:
        raise NeuroplannerError(
            "this install has no learned rearrangement planner: use 'expert'"
        ) from None
    planner = load_rearrange_planner(run)
    return PlannerPolicy(planner, str(run)), planner


def rollout(run: str, cond: HarnessCondition, traces: int = 3) -> dict:
    """``neuroplanner rollout RUN --cubes N --grid G --p P --disturb Q``: the record of one
    condition, with the expert on the same episodes for ``steps_over_expert``."""
    pol, _ = harness_policy(run)
    ex = run_condition(ExpertPolicy(), cond, traces=0)
    ep = ex if run == "expert" else run_condition(pol, cond, traces)
    return {
        "planner": run,
        "condition": condition_name(cond),
        "n_cubes": cond.n_cubes,
        "grid": cond.grid,
        "p": cond.p,
        "q": cond.q,
        "budget": cond.budget,
        "seed": cond.seed,
        **summarize(ep, ex),
    }


def sweep_cubes(
    run: str,
    path: str | object,
    sizes: Sequence[tuple[int, int]] = SEEN + UNSEEN,
    p: float = 0.45,
    q: float = 0.05,
    episodes: int = 1000,
    replan: Sequence[dict] = (),
    latency_sizes: Sequence[int] = (2, 4, 8, 16, 32, 64, 128),
) -> dict:
    """``--sweep-cubes``: success against N at (p, q) and batch-1 latency against N, beside
    the replanners' rows ``replan`` (bench/bench_replan_rearrange.py's ``measure``), as a PNG."""
    pol, planner = harness_policy(run)
    rows = [
        {"planner": run, **rollout(run, Condition(n, g, p, q, episodes)), "task": "rearrange"}
        for n, g in sizes
    ]
    make = ExpertStep if planner is None else pol.bound  # type: ignore[attr-defined]
    latency = [*latency_sweep(run, make, latency_sizes), *replan]
    sweep_plot(rows, latency, path, p, q, sizes)
    return {"rows": rows, "latency": latency}
