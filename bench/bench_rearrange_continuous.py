"""The continuous-domain table: the learned planner and the expert on the same seeded episodes.

Shield off, budget 20 N + 100, 1,000 episodes per condition (default), N = 2, 4, 8, 16 at
G = 10 (cell width 0.1), p 0.2 and 0.45, q 0 and 0.05; a cube is on its goal within a quarter
of a cell width. Every episode runs through ``RearrangeEnv(continuous=True)``
(:mod:`neuroplanner.evaluation.rearrange_continuous`), conditions in ``--workers`` processes.

Run:  python bench/bench_rearrange_continuous.py [--model models/rearrange-continuous]
      [--sizes 2,4,8,16] [--ps 0.2,0.45] [--qs 0,0.05] [--episodes 1000] [--workers 2]
      [--compare models/rearrange MODEL:block-only] [--compare-episodes 200]
      [--out out/rearrange-continuous]
Writes table.json and table.md under --out (the markdown is docs/rearrange-continuous.md's).
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

from neuroplanner.evaluation import rearrange_continuous as C
from neuroplanner.io import write_json, write_text


def _floats(s: str) -> list[float]:
    return [float(v) for v in s.split(",") if v]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="models/rearrange-continuous")
    ap.add_argument("--sizes", default="2,4,8,16", help="cube counts, comma separated")
    ap.add_argument("--grid", type=int, default=10, help="cell width 1/G")
    ap.add_argument("--ps", default="0.2,0.45")
    ap.add_argument("--qs", default="0,0.05")
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-check", action="store_true", help="skip the per-decision rule check")
    ap.add_argument(
        "--compare",
        nargs="*",
        default=[],
        help="other designs on the same episodes: a grid model (models/rearrange) or "
        "MODEL:block-only (no lattice candidates)",
    )
    ap.add_argument("--compare-episodes", type=int, default=200)
    ap.add_argument("--latency", action="store_true", help="also time batch-1 decisions against N")
    ap.add_argument(
        "--scan", type=int, default=0, help="Done-scan: this many random legal states per N"
    )
    ap.add_argument("--out", type=Path, default=Path("out/rearrange-continuous"))
    a = ap.parse_args()
    t0, c0, load0 = time.time(), time.process_time(), os.getloadavg()
    grid = dict(sizes=[int(v) for v in a.sizes.split(",")], ps=_floats(a.ps), qs=_floats(a.qs))
    rows = []
    if a.episodes > 0:
        rows += C.table(
            a.model,
            **grid,
            episodes=a.episodes,
            grid=a.grid,
            workers=a.workers,
            check=not a.no_check,
        )
    for other in a.compare:
        rows += C.table(
            other,
            **grid,
            episodes=a.compare_episodes,
            grid=a.grid,
            workers=a.workers,
            check=not a.no_check,
            any_design=True,
        )
    md = C.table_markdown(rows)
    lat = C.latency(a.model, sizes=grid["sizes"], grid=a.grid) if a.latency else []
    scan = [C.done_scan(a.model, n, a.scan, a.grid) for n in grid["sizes"]] if a.scan else []
    meta = {
        "model": a.model,
        "machine": f"{platform.machine()}, {os.cpu_count()} cores",
        "load_before": [round(x, 2) for x in load0],
        "load_after": [round(x, 2) for x in os.getloadavg()],
        "wall_s": round(time.time() - t0, 1),
        "started_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime(t0)),
    }
    write_json(a.out / "table.json", {"meta": meta, "rows": rows, "latency": lat, "scan": scan})
    write_text(a.out / "table.md", md + "\n")
    print(md)
    for r in [*lat, *scan]:
        print(r)
    worst = min(rows, key=lambda r: r["ci_low"], default={"ci_low": None, "condition": "-"})
    print(
        f"\nworst lower bound {worst['ci_low']} % ({worst['condition']}); "
        f"wall {meta['wall_s']} s, load {meta['load_before']} -> {meta['load_after']}; "
        f"main-process CPU {round(time.process_time() - c0, 1)} s"
    )


if __name__ == "__main__":
    main()
