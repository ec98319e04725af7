"""The generic atoms encoder against the shipped ``relational`` design on the grid rearrangement.

Closed loop through the one harness (``world.harness.run_episode`` in ``RearrangeEnv``), the
same env seeds for every policy (so the same tasks and, while the actions agree, the same
failure and disturbance draws): the optimal expert, ``models/rearrange`` (relational) and the
grid atoms model (``networks/atoms_grid.py``). Per cell (N, G, p, q): success with its 95 %
Wilson and Clopper-Pearson lower bounds, steps against the expert's on the episodes both solved,
inapplicable actions, and the latency of one ``act`` call (CPU seconds of this process).

    nice -n 15 env OMP_NUM_THREADS=1 PYTHONPATH=src python bench/bench_atoms_grid.py \
        --out docs/atoms-grid.json
    # retrain the atoms model (the shipped one, src/neuroplanner/models/rearrange-atoms):
    nice -n 15 env OMP_NUM_THREADS=1 PYTHONPATH=src python bench/bench_atoms_grid.py --train DIR

Results are written after every cell (a cut run keeps the cells it finished).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from neuroplanner.evaluation.rollout import clopper_pearson_lower, wilson
from neuroplanner.online.atoms_grid import AtomsGridPolicy, load_atoms_grid_policy
from neuroplanner.online.rearrange import load_rearrange_planner
from neuroplanner.training.atoms_grid import AtomsGridConfig, train_to
from neuroplanner.world import harness
from neuroplanner.world.domain import Action, Domain, State, Task
from neuroplanner.world.rearrange import is_optimal, random_state, random_task
from neuroplanner.world.rearrange_env import ExpertPolicy, RearrangeEnv

MODELS = Path(__file__).resolve().parents[1] / "src" / "neuroplanner" / "models"


class Timed:
    """A policy whose ``act`` calls are timed (process CPU time, so load does not count)."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy
        self.times: list[float] = []

    @property
    def name(self) -> str:
        return str(self.policy.name)

    def reset(self, task: Task) -> None:
        self.policy.reset(task)

    def act(self, obs: State) -> Action:
        t0 = time.process_time()
        a = self.policy.act(obs)
        self.times.append(time.process_time() - t0)
        return a  # type: ignore[no-any-return]


def _state(env: Any, obs: Any, info: Any) -> State:
    return env.unwrapped.state  # type: ignore[no-any-return]


def run_cell(
    policies: dict[str, Any], n: int, grid: int, p: float, q: float, seeds: list[int]
) -> dict:
    """Every policy over the same seeds; the cell's table row per policy."""
    env = RearrangeEnv(cubes=n, grid=grid, p=p, q=q)
    recs: dict[str, list[harness.Record]] = {}
    out: dict[str, Any] = {"n": n, "grid": grid, "p": p, "q": q, "episodes": len(seeds)}
    for name, pol in policies.items():
        if hasattr(pol, "domain"):
            pol.domain = Domain(grid)
        timed = Timed(pol)
        recs[name] = [harness.run_episode(env, timed, s, view=_state) for s in seeds]
        k = sum(r.success for r in recs[name])
        t = np.array(timed.times) * 1e6
        out[name] = {
            "success": k,
            "rate": k / len(seeds),
            "wilson_low_pct": round(wilson(k, len(seeds))[0], 2),
            "cp_low_pct": round(clopper_pearson_lower(k, len(seeds)), 2),
            "steps_mean": float(np.mean([r.steps for r in recs[name]])),
            "inapplicable": int(sum(r.extras.get("inapplicable", 0) for r in recs[name])),
            "act_us_mean": round(float(t.mean()), 1),
            "act_us_p99": round(float(np.percentile(t, 99)), 1),
            "decisions": int(t.size),
        }
    for name in policies:
        if name == "expert":
            continue
        both = [
            (a.steps, e.steps)
            for a, e in zip(recs[name], recs["expert"], strict=True)
            if a.success and e.success
        ]
        out[name]["steps_over_expert"] = (
            round(sum(a for a, _ in both) / sum(e for _, e in both), 4) if both else None
        )
    return out


def probe(policies: dict[str, Any], n: int, grid: int, k: int, seed: int) -> dict:
    """Open loop: ``k`` uniformly random legal states (half holding a cube), each design's one
    decision checked by the world's ``is_optimal``; states where the held cube must park
    (its goal taken) counted apart."""
    d = Domain(grid)
    rng = np.random.default_rng(seed)
    out: dict[str, Any] = {"n": n, "grid": grid, "states": k}
    draws = []
    for _ in range(k):
        t = random_task(d, n, rng)
        draws.append((t, random_state(d, n, rng)))
    park = [s.held is not None and any(p == t.goal[s.held] for p in s.positions) for t, s in draws]
    out["park_states"] = int(sum(park))
    for name, pol in policies.items():
        pol.domain = d
        ok = np.zeros(k, bool)
        for i, (t, s) in enumerate(draws):
            pol.reset(t)
            ok[i] = is_optimal(d, t, s, pol.act(s))
        out[name] = {"optimal": int(ok.sum()), "park_optimal": int(ok[np.array(park)].sum())}
    return out


def table(rows: list[dict]) -> str:
    """The docs page's table: per cell, each design beside the other (and the expert's steps)."""
    head = (
        "| N | G | p | episodes | design | success | 95 % lower (Wilson / C-P) | steps / expert "
        "| inapplicable | act µs mean / p99 |\n|---|---|---|---|---|---|---|---|---|---|\n"
    )
    out = []
    for r in rows:
        for name in ("relational", "atoms"):
            c = r[name]
            out.append(
                f"| {r['n']} | {r['grid']} | {r['p']} | {r['episodes']} | {name} "
                f"| {c['success']}/{r['episodes']} | {c['wilson_low_pct']:.1f} % / "
                f"{c['cp_low_pct']:.1f} % | {c['steps_over_expert']} | {c['inapplicable']} "
                f"| {c['act_us_mean']:.0f} / {c['act_us_p99']:.0f} |"
            )
    return head + "\n".join(out) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--atoms", default=str(MODELS / "rearrange-atoms"), help="grid atoms model")
    ap.add_argument("--relational", default=str(MODELS / "rearrange"), help="relational model")
    ap.add_argument("--cells", default="4:10,16:10,64:16,128:16", help="N:G,... to run")
    ap.add_argument("--p", default="0.2,0.45", help="failure probabilities")
    ap.add_argument("--q", type=float, default=0.05, help="disturbance probability per step")
    ap.add_argument("--episodes", type=int, default=200, help="episodes per cell")
    ap.add_argument("--episodes-large", type=int, default=0, help="episodes at N >= 128 (0: same)")
    ap.add_argument(
        "--seed", type=int, default=200_000, help="first env seed (disjoint from training)"
    )
    ap.add_argument("--out", default=None, help="JSON to write after every cell")
    ap.add_argument(
        "--train", default=None, help="train the atoms model into this new dir and stop"
    )
    ap.add_argument("--table", default=None, help="print the markdown table of this JSON and stop")
    ap.add_argument("--probe", default=None, help="N:G,... for the open-loop optimality probe")
    ap.add_argument("--probe-states", type=int, default=2000, help="states per probe cell")
    a = ap.parse_args()
    torch.set_num_threads(1)
    if a.table:
        print(table(json.loads(Path(a.table).read_text())["cells"]), end="")
        return
    if a.train:
        print(train_to(a.train, AtomsGridConfig(), log=lambda s: print(s, flush=True)))
        return
    relational = load_rearrange_planner(a.relational, grid=10)
    atoms: AtomsGridPolicy = load_atoms_grid_policy(a.atoms, grid=10)
    if a.probe:
        found = []
        for spec in a.probe.split(","):
            n, g = (int(v) for v in spec.split(":"))
            pols = {"relational": relational, "atoms": atoms}
            found.append(probe(pols, n, g, a.probe_states, a.seed + n * 1000 + g))
            print(json.dumps(found[-1]), flush=True)
            if a.out:
                Path(a.out).write_text(json.dumps({"probe": found}, indent=2) + "\n")
        return
    rows = []
    for spec in a.cells.split(","):
        n, g = (int(v) for v in spec.split(":"))
        for p in (float(v) for v in a.p.split(",")):
            k = a.episodes_large if (n >= 128 and a.episodes_large) else a.episodes
            seeds = list(range(a.seed, a.seed + k))
            pols = {"expert": ExpertPolicy(Domain(g)), "relational": relational, "atoms": atoms}
            t0 = time.perf_counter()
            row = run_cell(pols, n, g, p, a.q, seeds)
            row["wall_seconds"] = round(time.perf_counter() - t0, 1)
            rows.append(row)
            print(json.dumps(row), flush=True)
            if a.out:
                Path(a.out).write_text(json.dumps({"cells": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
