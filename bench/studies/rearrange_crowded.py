"""How often online.crowded decides on the crowded tables, and the outcome there (1,000 episodes).

    PYTHONPATH=src OMP_NUM_THREADS=1 python bench/studies/rearrange_crowded.py

Per condition: decisions taken, how many online.crowded made (spill: a free non-goal cell
outside the buffer block; rule: a free goal other than the chain head's), success and optimal
decisions %. Same seeds as bench_rearrange.py --crowded. ``--network-only`` switches
online.crowded off (the network alone decides every state, as before it existed), and
``--episodes`` sets the count.
"""

import argparse
import json

import numpy as np

import neuroplanner.online.crowded as C
from neuroplanner.evaluation import rearrange as R
from neuroplanner.experiments.published import CROWDED
from neuroplanner.online.rearrange import load_rearrange_planner

real = C.crowded_place
cnt = {"spill": 0, "rule": 0}


ap = argparse.ArgumentParser()
ap.add_argument("--network-only", action="store_true")
ap.add_argument("--episodes", type=int, default=1000)
args = ap.parse_args()


def counting(goal, buffer, pos, held, cand, grid, chosen=None):
    if args.network_only:
        return np.full(len(goal), -1, np.int64)
    out = real(goal, buffer, pos, held, cand, grid, chosen)
    on = np.flatnonzero(out >= 0)
    isgoal = (goal[on] == out[on][:, None]).any(1)
    cnt["rule"] += int(isgoal.sum())
    cnt["spill"] += int((~isgoal).sum())
    return out


C.crowded_place = counting
pl = load_rearrange_planner("models/rearrange")
for n, g in CROWDED:
    for p in (0.2, 0.45):
        for q in (0.0, 0.05):
            cnt.update(spill=0, rule=0)
            ep = R.run_condition(
                R.PlannerPolicy(pl, "x"), R.grid_condition(n, g, p, q, args.episodes), traces=0
            )
            s = R.summarize(ep)
            print(
                json.dumps(
                    {
                        "condition": f"N={n} G={g} p={p} q={q}",
                        "decisions": int(ep.steps.sum()),
                        **cnt,
                        "success": s["success"],
                        "optimal_pct": s["optimal_decisions_pct"],
                    }
                ),
                flush=True,
            )
