"""The IPC 2023 learning-track Blocksworld table: coverage, quality, cost vs a proven lower
bound, time per task by size, closed loop under failures (the peers:
``bench/bench_ipc2023_peers.py``).

    PYTHONPATH=src nice -n 10 python bench/bench_ipc2023_blocksworld.py --quick --out /tmp/ipc
    PYTHONPATH=src python bench/bench_ipc2023_blocksworld.py --out runs/ipc2023   # all 90
    PYTHONPATH=src nice -n 10 python bench/bench_ipc2023_blocksworld.py --policy blocksworld \
        --loop-only --sets easy,medium --loop-p 0.45 --loop-episodes 10 --out /tmp/loop

Writes OUT/results.json and OUT/results.md; the generated tasks go to OUT/tasks (never into
the repository). ``neuroplanner reproduce ipc2023-blocksworld`` runs the full default table.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from neuroplanner.experiments.ipc2023 import QUICK, IpcConfig, markdown, run_table
from neuroplanner.io import write_text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="results folder")
    ap.add_argument("--quick", action="store_true", help="ids 1,10,20,30 of each set, short limits")
    ap.add_argument("--policy", default=None, help="expert (default), gn1, us-greedy or a model")
    ap.add_argument("--sets", default=None, help="comma list of easy,medium,hard")
    ap.add_argument("--ids", default=None, help="comma list of instance ids (1-30)")
    ap.add_argument(
        "--peers",
        default=None,
        help="comma list of the peers named in the results' config ('' for none); they are run "
        "by bench/bench_ipc2023_peers.py and reproduce, not here",
    )
    ap.add_argument("--lb-rounds", type=int, default=None, help="LP separation rounds (0: packing)")
    ap.add_argument("--big", default=None, help="comma list of own sizes ('' for none)")
    ap.add_argument("--loop-p", default=None, help="comma list of failure probabilities ('' none)")
    ap.add_argument("--loop-max-blocks", type=int, default=None, help="closed loop up to this size")
    ap.add_argument("--loop-episodes", type=int, default=None, help="episodes per task and p")
    ap.add_argument("--loop-expert-max-blocks", type=int, default=None, help="expert up to this")
    ap.add_argument("--loop-seed", type=int, default=None, help="first closed-loop seed (0)")
    ap.add_argument("--loop-only", action="store_true", help="the closed loop alone (no plans)")
    a = ap.parse_args()
    cfg = QUICK if a.quick else IpcConfig()

    def tup(text: str | None, kind: type) -> tuple | None:
        return None if text is None else tuple(kind(x) for x in text.split(",") if x.strip())

    over = {
        "policy": a.policy,
        "sets": tup(a.sets, str),
        "ids": tup(a.ids, int),
        "peers": tup(a.peers, str),
        "lb_rounds": a.lb_rounds,
        "big_sizes": tup(a.big, int),
        "closed_loop_p": tup(a.loop_p, float),
        "closed_loop_max_blocks": a.loop_max_blocks,
        "closed_loop_episodes": a.loop_episodes,
        "closed_loop_expert_max_blocks": a.loop_expert_max_blocks,
        "closed_loop_only": a.loop_only or None,
        "seed": a.loop_seed,
    }
    cfg = replace(cfg, **{k: v for k, v in over.items() if v is not None})
    res = run_table(cfg, a.out, log=lambda m: print(m, flush=True))
    table = markdown(res)
    write_text(a.out / "results.md", table)
    print(table)


if __name__ == "__main__":
    main()
