"""Panda towers benchmark (issue 18's target: 8 cubes, p 0.2, 100 episodes, >= 95 % success,
0 infeasible commands sent): the blocksworld planner on ``neuroplanner/PandaStack-v0``.

Runs ``neuroplanner panda towers`` in ``--workers`` processes over consecutive seed blocks
(``--episodes`` in all from ``--seed``), each writing its own ``results-panda-towers.json``
under ``--out/block-K``, then pools them into one row (``--out/results-pooled.json``): success
with a one-sided 95 % Clopper-Pearson lower bound, refused and sent-infeasible commands,
topples, tidies, livelocks, the deepest interpenetration, wall and CPU per episode.
``--pool FILE ...`` pools existing results files instead (blocks run by hand; a ``.jsonl``
file holds the episode lines a stopped run printed, of the condition the flags give).
Run: ``nice -n 10 python bench/bench_panda_towers.py --out /tmp/towers``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from neuroplanner.evaluation.panda_towers import PandaTowersConfig, tower_row, towers_markdown
from neuroplanner.io import write_json


def pool(files: list[Path], given: dict | None = None) -> dict:
    """One row from several results files of the same planner, p and perception; a ``.jsonl``
    file is the episode lines a run printed to stderr (a run stopped before its end), its
    condition ``given``."""
    recs, cfgs = [], []
    for f in files:
        if f.suffix == ".jsonl":
            assert given is not None
            cfgs.append(given)
            recs += [json.loads(ln) for ln in f.read_text().splitlines() if ln.startswith("{")]
            continue
        data = json.loads(f.read_text())
        cfgs.append(data["config"])
        recs += data["episodes"]
    keys = ("run", "p", "cubes", "perception")
    if any(tuple(c[k] for k in keys) != tuple(cfgs[0][k] for k in keys) for c in cfgs):
        raise SystemExit(f"the files differ in {keys}; pool runs of one condition only")
    recs.sort(key=lambda r: r["seed"])
    seeds = [r["seed"] for r in recs]
    if len(set(seeds)) != len(seeds):
        raise SystemExit("a seed appears twice; pool disjoint seed blocks")
    c = cfgs[0]
    cfg = PandaTowersConfig(
        run=c["run"], episodes=len(recs), p=c["p"], seed=seeds[0], cubes=c["cubes"],
        perception=c["perception"],
    )  # fmt: skip
    name = "expert" if c["run"] == "expert" else f"atoms:{Path(c['run']).name}"
    row = tower_row(name, cfg, recs)
    row["seeds"] = f"{seeds[0]}-{seeds[-1]} ({len(seeds)})"
    # the actions of solved episodes are left out (size); the failed ones keep theirs
    drop = {"actions", "outcomes"}
    slim = [{k: v for k, v in r.items() if not (r["success"] and k in drop)} for r in recs]
    return {"files": [str(f) for f in files], "configs": cfgs, "row": row, "episodes": slim}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--p", type=float, default=0.2)
    ap.add_argument("--seed", type=int, default=40_000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--perception", default="truth", choices=("truth", "camera"))
    ap.add_argument("--out", type=Path, default=Path("/tmp/panda-towers"))
    ap.add_argument("--pool", type=Path, nargs="*", help="pool these results files instead")
    a = ap.parse_args()
    files = a.pool
    if not files:
        k = -(-a.episodes // a.workers)
        procs, files = [], []
        for w in range(a.workers):
            n = min(k, a.episodes - w * k)
            if n <= 0:
                break
            out = a.out / f"block-{w}"
            cmd = [sys.executable, "-m", "neuroplanner", "panda", "towers", "--episodes", str(n),
                   "--p", str(a.p), "--seed", str(a.seed + w * k), "--perception", a.perception,
                   "--out", str(out)]  # fmt: skip
            procs.append(subprocess.Popen(cmd, stdout=subprocess.DEVNULL))
            files.append(out / "results-panda-towers.json")
        if any(p.wait() != 0 for p in procs):
            raise SystemExit("a block failed")
    given = {"run": "blocksworld", "p": a.p, "cubes": 8, "perception": a.perception}
    res = pool(files, given)
    a.out.mkdir(parents=True, exist_ok=True)
    write_json(a.out / "results-pooled.json", res)
    print(towers_markdown([res["row"]]))
    print(json.dumps(res["row"], indent=1))


if __name__ == "__main__":
    main()
