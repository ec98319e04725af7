"""``neuroplanner reproduce ipc2023-loop``: the learned planner's closed loop on the 90 IPC 2023
Blocksworld test tasks' initial states, under failures and disturbances, as the README gives it.

Eight closed-loop runs of :func:`~neuroplanner.experiments.ipc2023.run_table` (easy and medium
with 10 episodes per task, hard with one episode per task on three seed offsets, each at p 0.2
and 0.45, q 0.05), then one table: a row per set and p (runs of one set and p on other seeds add
up) and a pooled row per p. Episode j of task k (k = 30 × set + id − 1 over easy, medium, hard)
runs on seed ``seed + 10k + j`` for easy and medium, ``seed + k`` for hard: every seed is run
once. The per-task rows go to ``results-ipc2023-loop.json`` as lists under ``columns``.
"""

from __future__ import annotations

import json
import os
import re
import time
from collections import defaultdict
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from neuroplanner.evaluation.rollout import clopper_pearson_lower
from neuroplanner.experiments.ipc2023 import IpcConfig, run_table
from neuroplanner.io import write_text

KEYS = ("episodes", "success", "steps", "paired_episodes", "paired_steps", "expert_steps")
SUMS = (*KEYS, "cpu_s", "expert_cpu_s")
COLUMNS: tuple[str, ...] = ("task", "blocks", "episodes", "success", "steps", "cpu_s")
COLUMNS += ("expert_steps", "expert_cpu_s")


def _run(sets: tuple[str, ...], p: float, episodes: int, seed: int) -> IpcConfig:
    return IpcConfig(
        policy="blocksworld",
        sets=sets,
        closed_loop_p=(p,),
        closed_loop_episodes=episodes,
        closed_loop_only=True,
        seed=seed,
    )


def _runs() -> tuple[tuple[str, IpcConfig], ...]:
    out = []
    for p in (0.2, 0.45):
        out.append((f"em-{p}", _run(("easy", "medium"), p, 10, 0)))
        for tag, seed in (("hard", 0), ("hard2", 1000), ("hard3", 2000)):
            out.append((f"{tag}-{p}", _run(("hard",), p, 1, seed)))
    return tuple(out)


def _row(name: str, p: float, c: dict[str, Any]) -> str:
    ratio = f"{c['paired_steps'] / c['expert_steps']:.3f}" if c["expert_steps"] else "–"
    return (
        f"| {name} | {p} | {int(c['episodes'])} | {int(c['success'])} | "
        f"{clopper_pearson_lower(int(c['success']), int(c['episodes'])):.2f} % | "
        f"{c['steps'] / max(c['episodes'], 1):.1f} | {ratio} ({int(c['paired_episodes'])}) | "
        f"{c['cpu_s']:.0f} | {c['expert_cpu_s']:.0f} |"
    )


def loop_markdown(runs: Iterable[dict[str, Any]]) -> str:
    """One table over the closed-loop parts of ``runs`` (``run_table`` results): a row per
    set and p, summed over the runs, and a pooled ``all`` row per p."""
    sets: dict[tuple[str, float], dict[str, float]] = defaultdict(lambda: defaultdict(float))
    for res in runs:
        for c in res["closed_loop"]:
            for k in SUMS:
                sets[c["set"], c["p"]][k] += c[k] or 0
    lines = [
        "| set | p | episodes | success | 95 % lower (CP) | mean steps | steps / expert "
        "(paired episodes) | CPU s | expert CPU s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    order = ("easy", "medium", "hard")
    for p in sorted({p for _, p in sets}):
        pool: dict[str, float] = defaultdict(float)
        for name in sorted({s for s, q in sets if q == p}, key=order.index):
            c = sets[name, p]
            lines.append(_row(name, p, c))
            for k, v in c.items():
                pool[k] += v
        lines.append(_row("**all**", p, pool))
    return "\n".join(lines) + "\n"


def compact(runs: dict[str, dict[str, Any]]) -> str:
    """The runs' configs and closed-loop parts as small JSON: per-task rows as lists under
    ``columns``, every list of scalars on one line."""
    keep = {
        n: {
            "config": r["config"],
            "columns": COLUMNS,
            "closed_loop": [
                {**c, "tasks": [[t[k] for k in COLUMNS] for t in c["tasks"]]}
                for c in r["closed_loop"]
            ],
        }
        for n, r in runs.items()
    }
    text = json.dumps(keep, indent=1)
    return re.sub(r"\[\s+([^\[\]{}]*?)\s+\]", lambda m: "[" + " ".join(m[1].split()) + "]", text)


@dataclass(frozen=True)
class IpcLoopExperiment:
    """The closed-loop table of the README's stacking section (docs/stacking-planner.md)."""

    name: str = "ipc2023-loop"
    description: str = (
        "IPC 2023 Blocksworld: the learned planner in closed loop from the 90 test tasks' "
        "initial states, p 0.2 and 0.45, q 0.05, 690 episodes per p, the expert on the same seeds"
    )
    runs: tuple[tuple[str, IpcConfig], ...] = _runs()
    """(run name, its config): the runs whose closed-loop rows add up to the table"""

    def run(self, out: Path, workers: int = 2, log: Callable[[str], None] = print) -> str:
        t0, load0 = time.time(), os.getloadavg()
        results = {}
        for tag, cfg in self.runs:
            log(f"{self.name}: run {tag}")
            res = run_table(cfg, Path(out) / self.name / tag, log)
            results[tag] = res
        table = loop_markdown(results.values())
        head = (
            f"{self.description}\n\nwall {time.time() - t0:.0f} s, load "
            f"{load0[0]:.1f} before, {os.getloadavg()[0]:.1f} after\n\n"
        )
        write_text(Path(out) / f"results-{self.name}.md", head + table)
        write_text(Path(out) / f"results-{self.name}.json", compact(results) + "\n")
        return table


IPC2023_LOOP = {e.name: e for e in (IpcLoopExperiment(),)}
