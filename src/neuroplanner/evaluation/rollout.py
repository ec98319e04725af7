"""The swap world's episode records and their statistics.

:func:`episode_records` reads the harness's records of a swap rollout
(:func:`neuroplanner.evaluation.closed_loop.run_episodes`, which drives every planner through
the harness's vector loop on the same seeds) as :class:`EpisodeRecord` (steps against the
expert's, failures, inapplicable choices, the trace); :func:`summarize_rollouts` makes a table
row of them, with the 95 % Wilson interval (:func:`wilson`) or the one-sided Clopper-Pearson
bound (:func:`clopper_pearson_lower`) that the other worlds' tables use too. The named stress
patterns (:data:`STRESS`) and the sweep's p values (:data:`SWEEP_P`) are the swap's failure
conditions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from neuroplanner.world.domain import Action, FailureModel, Primitive
from neuroplanner.world.expert import expected_length
from neuroplanner.world.harness import Record
from neuroplanner.world.render import listing

if TYPE_CHECKING:
    from neuroplanner.online.planner import Planner

STRESS: dict[str, FailureModel] = {
    **{
        f"first-pick-x{k}": FailureModel(rule="first-pick", k=k)
        for k in (1, 5, 10, 20, 50, 100, 200)
    },
    "every-place-x2": FailureModel(rule="every-place", k=2),
    "every-place-x3": FailureModel(rule="every-place", k=3),
    "late-failures": FailureModel(p=0.3, rule="first-pick", k=20, after_step=20),
    "repick-after-place": FailureModel(rule="repick-after-place"),
    "alternating": FailureModel(rule="alternating"),
}
SWEEP_P = (0.0, 0.1, 0.2, 0.3, 0.45, 0.6)


@dataclass
class EpisodeRecord:
    success: bool
    steps: int
    expert_steps: int
    failures: int
    inapplicable: int
    actions: list[Action] = field(default_factory=list)
    failed: list[bool] = field(default_factory=list)


def clopper_pearson_lower(k: int, n: int, alpha: float = 0.05) -> float:
    """The one-sided (1 - alpha) Clopper-Pearson lower bound on a success rate, in percent:
    the p at which k or more successes in n have probability alpha (bisection on the exact
    binomial tail, summed in log space so that n of many thousands does not overflow)."""
    if n <= 0 or k <= 0:
        return 0.0

    def tail(p: float) -> float:  # P(X >= k | n, p), 0 < p < 1
        lp, lq, lg = math.log(p), math.log1p(-p), math.lgamma(n + 1)
        return sum(
            math.exp(lg - math.lgamma(i + 1) - math.lgamma(n - i + 1) + i * lp + (n - i) * lq)
            for i in range(k, n + 1)
        )

    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if tail(mid) < alpha else (lo, mid)
    return 100 * lo


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval for k successes in n trials, in percent."""
    if n == 0:
        return (0.0, 100.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (100 * max(0.0, c - h), 100 * min(1.0, c + h))


def episode_records(runs: Sequence[Record]) -> list[EpisodeRecord]:
    """The harness's records of swap episodes (kept with ``keep=True``: their actions and
    infos) as :class:`EpisodeRecord`: the expert's steps for the same failures, the failed and
    inapplicable primitives, the trace."""
    recs = []
    for run in runs:
        failed = [bool(i["failed"]) for i in run.infos]
        prims = [
            (a, f) for a, f in zip(run.actions, failed, strict=True) if a.kind is not Primitive.DONE
        ]
        recs.append(
            EpisodeRecord(
                success=run.success,
                steps=run.steps,
                expert_steps=expected_length([f for _, f in prims], [a for a, _ in prims]),
                failures=sum(failed),
                inapplicable=sum(i.get("inapplicable") is not None for i in run.infos),
                actions=run.actions,
                failed=failed,
            )
        )
    return recs


def summarize_rollouts(
    recs: list[EpisodeRecord], interventions: int, budgets: tuple[int, ...] = (), n_traces: int = 3
) -> dict:
    """Success with its 95 % interval, steps against the expert's, recoveries, traces."""
    n = len(recs)
    ok = [r for r in recs if r.success]
    lo, hi = wilson(len(ok), n)
    out: dict[str, Any] = {
        "episodes": n,
        "success": round(100 * len(ok) / n, 3),
        "ci_low": round(lo, 3),
        "ci_high": round(hi, 3),
        "mean_steps": round(float(np.mean([r.steps for r in recs])), 3),
        "steps_over_expert": round(
            float(np.sum([r.steps for r in ok]) / max(1, np.sum([r.expert_steps for r in ok]))), 4
        ),
        "extra_steps_mean": round(float(np.mean([r.steps - r.expert_steps for r in ok] or [0])), 3),
        "failures_recovered": int(sum(r.failures for r in ok)),
        "failures_total": int(sum(r.failures for r in recs)),
        "shield_interventions": int(interventions),
        "inapplicable": int(sum(r.inapplicable for r in recs)),
    }
    for b in budgets:
        k = sum(r.success and r.steps <= b for r in recs)
        out[f"success_budget_{b}"] = round(100 * k / n, 3)
    out["failing_traces"] = [
        {"episode": i, "steps": r.steps, "listing": listing(r.actions, r.failed)}
        for i, r in enumerate(recs)
        if not r.success
    ][:n_traces]
    return out


def stepwise_accuracy(planner: Planner, arrays: dict) -> dict:
    """Per-step accuracy through the online API: the planner is fed the expert's observations
    one step at a time and its choice is compared with the expert's (any planner kind)."""
    enc = planner.encoding
    obs, act, args = (np.asarray(arrays[k]) for k in ("obs", "action", "args"))
    lengths = np.asarray(arrays["length"]).astype(int)
    n = len(lengths)
    from neuroplanner.online.planner import Planner  # torch, only here

    big = Planner(planner.model, planner.meta, shield=planner.shield, batch=n)
    ok_a = np.zeros(obs.shape[:2], bool)
    ok_s = np.zeros(obs.shape[:2], bool)
    for t in range(int(lengths.max())):
        rows = np.flatnonzero(lengths > t)
        for r, d in zip(rows, big.act_batch(obs[rows, t], rows), strict=True):
            want = enc.action_of(int(act[r, t]), tuple(args[r, t]))
            ok_a[r, t] = d.action.kind == want.kind and d.action.cube == want.cube
            ok_s[r, t] = d.action == want
    mask = np.arange(obs.shape[1])[None] < lengths[:, None]
    place = mask & (act == enc.place_class)

    def pct(ok: np.ndarray, m: np.ndarray) -> float:
        return round(100.0 * float((ok & m).sum()) / max(1, int(m.sum())), 3)

    return {
        "action_acc": pct(ok_a, mask),
        "place_step_acc": pct(ok_s, place),
        "step_acc": pct(ok_s, mask),
        "sequence_exact": round(100.0 * float((ok_s | ~mask).all(1).mean()), 3),
        "steps": int(mask.sum()),
    }


__all__ = [
    "STRESS",
    "SWEEP_P",
    "EpisodeRecord",
    "episode_records",
    "stepwise_accuracy",
    "summarize_rollouts",
    "wilson",
]
