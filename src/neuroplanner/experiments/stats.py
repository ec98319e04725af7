"""Figures over K seeds: mean ± standard deviation and min-max, closed loop pooled over seeds.

One seeded run cannot tell a seed from a real difference (the §4.2.5 headline is 0.8 points
under the thesis's 97.3 %). ``reproduce --seeds K`` trains every experiment with the training
seeds ``s, s+1, ..., s+K-1`` (``s`` the experiment's own seed, so the first is the single-seed
run; the dataset stays the experiment's) and tabulates here:

- every figure as mean ± sample standard deviation and min-max over the seeds;
- closed-loop success pooled over seeds (all episodes of all seeds as one sample) with its
  95 % Wilson interval — the interval of the *pooled* rate, beside the seed-to-seed spread;
- beside a test figure, the same figure on the validation split, which is what the thesis
  reports (Keras' ``val_acc``), and for a thesis figure that is a number, how many seeds reach
  it on test and on validation.
"""

from __future__ import annotations

import math
import re
import statistics
from dataclasses import dataclass

from neuroplanner.evaluation.rollout import wilson


@dataclass(frozen=True)
class Spread:
    """Mean, sample standard deviation and range of one figure over seeds (NaNs left out)."""

    values: tuple[float, ...]

    @property
    def finite(self) -> tuple[float, ...]:
        return tuple(v for v in self.values if isinstance(v, int | float) and math.isfinite(v))

    @property
    def mean(self) -> float:
        return statistics.fmean(self.finite) if self.finite else math.nan

    @property
    def sd(self) -> float:
        return statistics.stdev(self.finite) if len(self.finite) > 1 else math.nan

    @property
    def low(self) -> float:
        return min(self.finite) if self.finite else math.nan

    @property
    def high(self) -> float:
        return max(self.finite) if self.finite else math.nan

    def mean_sd(self) -> str:
        if not self.finite:
            return "nan"
        if len(self.finite) == 1:
            return _fmt(self.mean)
        return f"{_fmt(self.mean)} ± {_fmt(self.sd)}"

    def range(self) -> str:
        return f"{_fmt(self.low)}-{_fmt(self.high)}" if self.finite else "nan"

    def to_dict(self) -> dict:
        return {"mean": self.mean, "sd": self.sd, "min": self.low, "max": self.high}


def pooled_success(rows: list[dict]) -> dict:
    """Closed-loop success of several seeds' rollouts taken as one sample, with its Wilson
    interval (each row is a rollout summary: ``success`` in %, ``episodes``)."""
    n = sum(int(r["episodes"]) for r in rows)
    k = sum(round(float(r["success"]) * int(r["episodes"]) / 100) for r in rows)
    lo, hi = wilson(k, n)
    return {
        "successes": k,
        "episodes": n,
        "success": round(100.0 * k / n, 3) if n else math.nan,
        "ci_low": round(lo, 3),
        "ci_high": round(hi, 3),
    }


def thesis_target(text: str) -> float | None:
    """The thesis's figure as a number where it is one ("97.3"), else None ("< 97.3", "~97")."""
    return float(text) if re.fullmatch(r"\d+(\.\d+)?", text.strip()) else None


def aggregate(experiments: list, results: dict[tuple[str, int], dict], seeds: dict) -> list[dict]:
    """One row per (experiment, metric) over its seeds.

    ``results[(name, seed)]`` is the evaluation of experiment ``name`` trained with ``seed``;
    ``seeds[name]`` lists the seeds. Experiments are :class:`registry.Experiment` objects.
    """
    rows = []
    for e in experiments:
        res = [results[e.name, s] for s in seeds[e.name]]
        for m in e.metrics:
            where, key = m.path
            test = Spread(tuple(r.get(where, {}).get(key, math.nan) for r in res))
            val = Spread(
                tuple(r["val"].get(key, math.nan) for r in res if where == "test" and "val" in r)
            )
            row = {
                "experiment": e.name,
                "section": e.section,
                "metric": m.label,
                "thesis": m.thesis,
                "seeds": list(seeds[e.name]),
                "values": list(test.values),
                "val_values": list(val.values),
                "test": test.to_dict(),
                "val": val.to_dict() if val.finite else None,
                "ours": test.mean_sd(),
                "range": test.range(),
                "validation": val.mean_sd() if val.finite else "",
                "epochs": Spread(tuple(float(r["best_epoch"]) for r in res)).mean_sd(),
                "train_s": Spread(tuple(float(r["train_seconds"]) for r in res)).mean_sd(),
                "pooled": None,
                "reach": "",
            }
            target = thesis_target(m.thesis)
            if target is not None:
                hit = sum(v >= target for v in test.finite)
                row["reach"] = f"{hit}/{len(test.finite)}"
                if val.finite:
                    row["reach"] += f" test, {sum(v >= target for v in val.finite)}/"
                    row["reach"] += f"{len(val.finite)} val"
            if where.startswith("closed_") and key in ("success", "ci_low"):
                row["pooled"] = pooled_success([r[where] for r in res if where in r])
            rows.append(row)
    return rows


def markdown(rows: list[dict], total: float, wide: bool) -> str:
    """The thesis table (one row per figure) or the designs table (one row per design)."""
    if wide:
        return _wide(rows, total)
    head = (
        "| experiment | § | metric | thesis | ours: test, mean ± sd | min-max | "
        "validation, mean ± sd | pooled over seeds (95% CI) | seeds ≥ thesis | seeds | "
        "best epoch | train s |\n"
    )
    head += "|---" * 12 + "|\n"
    body = "".join(
        f"| {r['experiment']} | {r['section']} | {r['metric']} | {r['thesis']} | {r['ours']} | "
        f"{r['range']} | {r['validation']} | {_pooled(r)} | {r['reach']} | "
        f"{','.join(map(str, r['seeds']))} | {r['epochs']} | {r['train_s']} |\n"
        for r in rows
    )
    return head + body + f"\nwall time {total:.0f} s\n"


def _wide(rows: list[dict], total: float) -> str:
    names = list(dict.fromkeys(r["experiment"] for r in rows))
    metrics = list(dict.fromkeys(r["metric"] for r in rows))
    val = {(r["experiment"], r["metric"]): r for r in rows}

    def cell(r: dict) -> str:
        if r["pooled"] is not None and r["metric"].startswith("95% low"):
            return _fmt(r["pooled"]["ci_low"])  # the pooled rate's bound, not a mean of bounds
        return r["ours"]

    head = "| design | " + " | ".join(metrics) + " | seeds | train s |\n"
    head += "|---" * (len(metrics) + 3) + "|\n"
    body = ""
    for n in names:
        first = val[n, metrics[0]]
        cells = " | ".join(cell(val[n, m]) for m in metrics)
        body += f"| {n} | {cells} | {','.join(map(str, first['seeds']))} | {first['train_s']} |\n"
    note = "\nsuccess: mean ± sd over seeds; 95% low: of the success pooled over seeds\n"
    return head + body + note + f"\nwall time {total:.0f} s\n"


def _pooled(r: dict) -> str:
    p = r["pooled"]
    if p is None or not r["metric"].startswith("closed"):
        return ""
    return f"{_fmt(p['success'])} ({p['ci_low']:.2f}-{p['ci_high']:.2f}), {p['episodes']} episodes"


def _fmt(v: float) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)
