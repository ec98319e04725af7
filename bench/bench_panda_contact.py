"""Interpenetration on the Panda: every simulator step of whole episodes probed.

The expert drives ``--episodes`` rearrangement episodes (N ``--cubes``, failure probability
``--p``, episode ``k`` seeded ``--seed + k``); after every simulator step the deepest contact
of a cube with the table, the rim, an obstacle or another cube is measured
(``Scene.penetration``). Reported per configuration: the deepest over all episodes, the
share of episodes whose deepest passes 1, 2 and 3 mm, and the seed and pair of the deepest.
``--legacy`` runs the same episodes with the earlier settings (one solver substep, contact ERP
0.2, no guarded descents or grips) for comparison. Target: at most 3 mm.
Run: ``python bench/bench_panda_contact.py``.
"""

from __future__ import annotations

import argparse
import json
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

from neuroplanner.evaluation.panda_rearrange import run_panda_episode
from neuroplanner.world.panda.primitives import MotionConfig
from neuroplanner.world.panda.rearrange_env import PandaRearrange
from neuroplanner.world.panda.scene import SceneConfig
from neuroplanner.world.rearrange_env import ExpertPolicy


def probe(n: int, p: float, episodes: int, seed: int, legacy: bool) -> dict:
    scene = SceneConfig(substeps=1, contact_erp=0.2) if legacy else SceneConfig()
    motion = MotionConfig(contact_limit=0.0, squeeze_limit=0.0) if legacy else MotionConfig()
    env = PandaRearrange(cubes=n, p=p, scene=scene, motion=motion, feedback=False)
    s = env.scene
    s.probe = True
    pol = ExpertPolicy(env.domain)
    worst: list[tuple[float, str, int]] = []
    solved = 0
    for k in range(episodes):
        s.deepest = (0.0, "")
        rec = run_panda_episode(pol, env, seed + k)
        solved += rec["success"]
        worst.append((s.deepest[0], s.deepest[1], seed + k))
    s.probe = False
    deep = max(worst)
    return {
        "settings": "legacy" if legacy else "default",
        "cubes": n,
        "p": p,
        "episodes": episodes,
        "seeds": f"{seed}-{seed + episodes - 1}",
        "solved": solved,
        "deepest_mm": round(1000 * deep[0], 2),
        "deepest_where": f"seed {deep[2]}: {deep[1]}",
        "episodes_over_1mm": sum(w[0] > 0.001 for w in worst),
        "episodes_over_2mm": sum(w[0] > 0.002 for w in worst),
        "episodes_over_3mm": sum(w[0] > 0.003 for w in worst),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cubes", type=int, default=4)
    ap.add_argument("--p", type=float, default=0.45)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=30_000)
    ap.add_argument("--legacy", action="store_true", help="also the earlier contact settings")
    a = ap.parse_args()
    rows = [probe(a.cubes, a.p, a.episodes, a.seed, False)]
    if a.legacy:
        rows.append(probe(a.cubes, a.p, a.episodes, a.seed, True))
    print(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
