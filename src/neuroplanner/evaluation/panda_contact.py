"""Interpenetration on the Panda: every simulator step of whole episodes probed.

The expert drives rearrangement episodes (N ``cubes``, failure probability ``p``, episode ``k``
seeded ``seed + k``); after every simulator step the deepest contact of a cube with the table,
the rim, an obstacle or another cube is measured (``Scene.penetration``). Reported per
setting: the deepest over all episodes, the episodes whose deepest passes 1, 2 and 3 mm, and
the seed and pair of the deepest. The ``legacy`` setting runs the same episodes with the
earlier contact settings (one solver substep, contact ERP 0.2, no guarded descents or grips)
for comparison. Target: at most 3 mm.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from neuroplanner.evaluation.panda_rearrange import run_panda_episode
from neuroplanner.world.panda.primitives import MotionConfig
from neuroplanner.world.panda.rearrange_env import PandaRearrange
from neuroplanner.world.panda.scene import SceneConfig
from neuroplanner.world.rearrange_env import ExpertPolicy


@dataclass(frozen=True)
class ContactConfig:
    """The probed episodes."""

    cubes: int = 4
    p: float = 0.45
    episodes: int = 10
    seed: int = 30_000
    """episode k is seeded seed + k"""
    legacy: bool = False
    """also the earlier contact settings, on the same seeds"""


def probe(cfg: ContactConfig, legacy: bool = False) -> dict[str, Any]:
    """One setting's row: the deepest interpenetration over ``cfg``'s episodes."""
    scene = SceneConfig(substeps=1, contact_erp=0.2) if legacy else SceneConfig()
    motion = MotionConfig(contact_limit=0.0, squeeze_limit=0.0) if legacy else MotionConfig()
    env = PandaRearrange(cubes=cfg.cubes, p=cfg.p, scene=scene, motion=motion, feedback=False)
    s = env.scene
    s.probe = True
    pol = ExpertPolicy(env.domain)
    worst: list[tuple[float, str, int]] = []
    solved = 0
    for k in range(cfg.episodes):
        s.deepest = (0.0, "")
        rec = run_panda_episode(pol, env, cfg.seed + k)
        solved += rec["success"]
        worst.append((s.deepest[0], s.deepest[1], cfg.seed + k))
    s.probe = False
    env.close()
    deep = max(worst)
    return {
        "settings": "legacy" if legacy else "default",
        "cubes": cfg.cubes,
        "p": cfg.p,
        "episodes": cfg.episodes,
        "seeds": f"{cfg.seed}-{cfg.seed + cfg.episodes - 1}",
        "solved": solved,
        "deepest_mm": round(1000 * deep[0], 2),
        "deepest_where": f"seed {deep[2]}: {deep[1]}",
        "episodes_over_1mm": sum(w[0] > 0.001 for w in worst),
        "episodes_over_2mm": sum(w[0] > 0.002 for w in worst),
        "episodes_over_3mm": sum(w[0] > 0.003 for w in worst),
    }


def contact_table(cfg: ContactConfig) -> dict[str, Any]:
    """The rows (default settings, then the legacy ones when asked) and their Markdown."""
    rows = [probe(cfg)] + ([probe(cfg, legacy=True)] if cfg.legacy else [])
    lines = [
        "| settings | N | p | episodes (seeds) | solved | deepest | where | > 1 / 2 / 3 mm |",
        "|---|---|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {r['settings']} | {r['cubes']} | {r['p']} | {r['episodes']} ({r['seeds']}) | "
        f"{r['solved']} | {r['deepest_mm']} mm | {r['deepest_where']} | "
        f"{r['episodes_over_1mm']} / {r['episodes_over_2mm']} / {r['episodes_over_3mm']} |"
        for r in rows
    ]
    return {"rows": rows, "markdown": "\n".join(lines)}
