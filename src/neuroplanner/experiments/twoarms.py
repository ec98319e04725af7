"""The two-arm tables as a named experiment: ``neuroplanner reproduce two-arms --out DIR`` (the
settings of docs/two-arms.md's results: the shipped ``models/two-arms`` beside the expert,
nearest-arm and one-arm-at-a-time on the same seeds)."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from neuroplanner.experiments.published import Log, NamedExperiment, _write


@dataclass(frozen=True)
class TwoArms:
    """Makespan against CP-SAT at p 0 (N 2–6), the speed-up at N 16, p 0.2, success over
    N 2/8/16 × p × q × splits, N 64 on G 16, and the CP-SAT replanner at N 2 and 4."""

    name: str = "two-arms"
    description: str = (
        "two arms (docs/two-arms.md): makespan over the CP-SAT optimum, the parallel speed-up, "
        "success under failures and disturbances to N 64, the replanner; models/two-arms"
    )
    run_model: str = "two-arms"
    seed: int = 50_000
    tasks: int = 20
    optimum_sizes: tuple[int, ...] = (2, 3, 4, 5, 6)
    limit: float = 60.0
    speedup_episodes: int = 100
    success_episodes: int = 20
    success_sizes: tuple[tuple[int, int], ...] = ((2, 10), (8, 10), (16, 10))
    big_episodes: int = 10
    big_size: tuple[int, int] = (64, 16)
    big_p: tuple[float, ...] = (0.0, 0.2, 0.45)
    big_q: tuple[float, ...] = (0.0, 0.05)
    big_splits: tuple[float, ...] = (0.5, 0.6)
    replan_episodes: int = 10
    replan_sizes: tuple[int, ...] = (2, 4)

    def run(self, out: Path, workers: int = 2, log: Log = print) -> str:
        import json

        from neuroplanner.evaluation import twoarms_table as T

        t0, load0 = time.time(), os.getloadavg()

        def say(row: dict[str, Any]) -> None:
            log(json.dumps(row))

        m = self.run_model
        opt = T.optimum(self.tasks, self.optimum_sizes, 10, 0.6, self.seed, self.limit, m, say)
        sp = T.speedup(self.speedup_episodes, 16, 10, 0.2, self.seed, m, say)
        ok = T.success(self.success_episodes, self.success_sizes, self.seed, model=m, log=say)
        big = T.success(
            self.big_episodes,
            (self.big_size,),
            self.seed,
            self.big_p,
            self.big_q,
            self.big_splits,
            m,
            say,
        )
        rp = T.replan(self.replan_episodes, self.replan_sizes, 10, 0.2, self.seed, self.limit)
        rows = [{"part": "optimum", **r} for r in opt] + [{"part": "speedup", **sp}]
        rows += [{"part": "success", **r} for r in ok] + [{"part": "big", **r} for r in big]
        rows += [{"part": "replan", **r} for r in rp]
        return _write(self, out, rows, markdown(opt, sp, ok, big, rp), t0, load0)


def markdown(
    opt: list[dict[str, Any]],
    sp: dict[str, Any],
    ok: list[dict[str, Any]],
    big: list[dict[str, Any]],
    rp: list[dict[str, Any]],
) -> str:
    """The tables of docs/two-arms.md's results."""
    names = [k[: -len("_over_optimum")] for k in opt[0] if k.endswith("_over_optimum")]
    lines = ["Makespan over the CP-SAT optimum, p 0, G 10, split 0.6 (mean / worst):", ""]
    lines += ["| N | tasks | unproved | optimum / lower bound | " + " | ".join(names) + " |"]
    lines += ["|---|---|---|---|" + "---|" * len(names)]
    for r in opt:
        cells = [
            f"{r[f'{k}_over_optimum']['mean']:.3f} / {r[f'{k}_over_optimum']['worst']:.3f}"
            for k in names
        ]
        lines.append(
            f"| {r['n_cubes']} | {r['tasks']} | {r['unproved']} | "
            f"{r['optimum_over_lower_bound_mean']:.3f} | " + " | ".join(cells) + " |"
        )
    lines += ["", f"Speed-up, N {sp['n_cubes']}, G {sp['grid']}, p {sp['p']}:", ""]
    lines += ["| policy | success | makespan mean / max | over one arm | arm conflicts |"]
    lines += ["|---|---|---|---|---|"]
    for r in sp["rows"]:
        lines.append(
            f"| {r['policy']} | {r['success']}/{r['episodes']} | {r['makespan_mean']} / "
            f"{r['makespan_max']} | {sp['over_one_arm_at_a_time'][r['policy']]:.3f} | "
            f"{r['arm_conflicts']} |"
        )
    lines += ["", "Success under failures and disturbances (every cell summed per policy):", ""]
    lines += [
        "| cells | policy | success | arm conflicts | inapplicable | livelocks |",
        "|---|---|---|---|---|---|",
    ]
    for label, part in (("N 2/8/16, G 10", ok), ("N 64, G 16", big)):
        for pol in dict.fromkeys(r["policy"] for r in part):
            rs = [r for r in part if r["policy"] == pol]
            lines.append(
                f"| {label} | {pol} | {sum(r['success'] for r in rs)}/"
                f"{sum(r['episodes'] for r in rs)} | {sum(r['arm_conflicts'] for r in rs)} | "
                f"{sum(r['inapplicable'] for r in rs)} | {sum(r['livelocks'] for r in rs)} |"
            )
    lines += ["", "N 64, G 16, per cell:", ""]
    lines += [
        "| p | q | split | policy | success | makespan mean / max |",
        "|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {r['p']} | {r['q']} | {r['split']} | {r['policy']} | {r['success']}/{r['episodes']} | "
        f"{r['makespan_mean']} / {r['makespan_max']} |"
        for r in big
    ]
    lines += ["", "The CP-SAT replanner, G 10, p 0.2:", ""]
    lines += ["| N | expert | CP-SAT replanner | solves (timed out) |", "|---|---|---|---|"]
    lines += [
        f"| {r['n_cubes']} | {r['expert']['success']}/{r['expert']['episodes']}, "
        f"{r['expert']['makespan_mean']} | {r['cpsat']['success']}/{r['cpsat']['episodes']}, "
        f"{r['cpsat']['makespan_mean']} | {r['cpsat']['solves']} ({r['cpsat']['timed_out']}) |"
        for r in rp
    ]
    return "\n".join(lines)


TWO_ARMS: dict[str, NamedExperiment] = {e.name: e for e in (TwoArms(),)}
