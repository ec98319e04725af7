"""The closed-loop rows of several ``bench_ipc2023_blocksworld.py --loop-only`` runs in one
Markdown table, with a pooled row per p (episodes of one set and p on other seeds add up),
and the runs' closed-loop parts in one small JSON:

    PYTHONPATH=src python bench/ipc2023_loop_table.py /tmp/loop/*/results.json --json OUT.json
"""

from __future__ import annotations

import argparse
import json
import re
from collections import defaultdict
from pathlib import Path
from typing import Any

from scipy.stats import beta

from neuroplanner.io import write_text

KEYS = ("episodes", "success", "steps", "paired_episodes", "paired_steps", "expert_steps")


def lower(ok: int, n: int) -> float:
    """One-sided 95 % Clopper-Pearson lower bound, in percent."""
    return 100 * float(beta.ppf(0.05, ok, n - ok + 1)) if ok else 0.0


def row(name: str, p: float, c: dict[str, Any]) -> str:
    ratio = f"{c['paired_steps'] / c['expert_steps']:.3f}" if c["expert_steps"] else "–"
    return (
        f"| {name} | {p} | {c['episodes']} | {c['success']} | "
        f"{lower(c['success'], c['episodes']):.2f} % | {c['steps'] / c['episodes']:.1f} | "
        f"{ratio} ({c['paired_episodes']}) | {c['cpu_s']:.0f} | {c['expert_cpu_s']:.0f} |"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", type=Path, nargs="+", help="results.json of --loop-only runs")
    ap.add_argument("--json", type=Path, default=None, help="write the closed-loop parts here")
    a = ap.parse_args()
    runs = {str(r.parent.name): json.loads(r.read_text()) for r in a.results}
    sets: dict[tuple[str, float], dict[str, Any]] = defaultdict(lambda: defaultdict(float))
    for res in runs.values():
        for c in res["closed_loop"]:
            for k in (*KEYS, "cpu_s", "expert_cpu_s"):
                sets[c["set"], c["p"]][k] += c[k]
    print(
        "| set | p | episodes | success | 95 % lower (CP) | mean steps | steps / expert "
        "(paired episodes) | CPU s | expert CPU s |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for p in sorted({p for _, p in sets}):
        pool: dict[str, float] = defaultdict(float)
        for (name, q), c in sorted(sets.items(), key=lambda x: ("emh".index(x[0][0][0]), x[0][1])):
            if q == p:
                print(row(name, p, {k: int(v) if k in KEYS else v for k, v in c.items()}))
                for k, v in c.items():
                    pool[k] += v
        print(row("**all**", p, {k: int(v) if k in KEYS else v for k, v in pool.items()}))
    if a.json:  # per-task rows as lists under "columns", to keep the file small
        cols = ("task", "blocks", "episodes", "success", "steps", "cpu_s")
        cols += ("expert_steps", "expert_cpu_s")
        keep = {
            n: {
                "config": r["config"],
                "columns": cols,
                "closed_loop": [
                    {**c, "tasks": [[t[k] for k in cols] for t in c["tasks"]]}
                    for c in r["closed_loop"]
                ],
            }
            for n, r in runs.items()
        }
        text = json.dumps(keep, indent=1)  # then every list of scalars on one line
        flat = re.sub(
            r"\[\s+([^\[\]{}]*?)\s+\]", lambda m: "[" + " ".join(m[1].split()) + "]", text
        )
        write_text(a.json, flat + "\n")


if __name__ == "__main__":
    main()
