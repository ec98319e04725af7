"""How far from its base the simulated Panda reaches a cube on the table with a top-down grasp
(the motion planner's IK, both yaws, every approach height it tries), on a few bearings, beside
the distances of the grid's and the tray's far corners (docs/panda-rearrange.md, seed 30016).

Run: python bench/studies/panda_reach.py
"""

import math

import numpy as np

from neuroplanner.world.panda.feasibility import motion_planner
from neuroplanner.world.panda.primitives import MotionConfig
from neuroplanner.world.panda.scene import HOME, SceneConfig, shared_scene

cfg, m = SceneConfig(), MotionConfig()
mp, scene = motion_planner(cfg, 1, m), shared_scene(cfg, 1)
z = cfg.cube / 2 + m.grasp_dz  # the grasp target of a cube flat on the table


def reaches(r: float, bearing: float, yaw: float) -> bool:
    x, y = r * math.cos(bearing), r * math.sin(bearing)
    for above_z in (m.transport_z, *m.low_approach):
        above = mp.ik((x, y, above_z), yaw, np.asarray(HOME))
        if above is not None and mp.ik((x, y, z), yaw, above) is not None:
            return True
    return False


def limit(bearing: float, yaw: float, lo: float, hi: float) -> float:
    """Bisection for the reach's edge between a reachable ``lo`` and an unreachable ``hi``
    (either way round: the outer edge with lo < hi, the inner one with lo > hi)."""
    for _ in range(20):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if reaches(mid, bearing, yaw) else (lo, mid)
    return lo


for deg in (0.0, 16.4, -16.4, 28.5):
    b = math.radians(deg)
    outer = [limit(b, yaw, 0.5, 0.95) for yaw in (0.0, math.pi / 2)]
    inner = [limit(b, yaw, 0.5, 0.1) for yaw in (0.0, math.pi / 2)]
    print(
        f"bearing {deg:5.1f} deg: reach {min(inner):.4f}-{max(outer):.4f} m "
        f"(yaw 0: {inner[0]:.4f}-{outer[0]:.4f}, yaw 90: {inner[1]:.4f}-{outer[1]:.4f})"
    )
g = cfg.grid
for c in ((g - 1, 0), (g - 1, g - 1)):
    print(f"cell {c}: {math.hypot(*scene.cell_xy(c)):.4f} m from the base")
half = (g / 2 + cfg.rim_gap) * cfg.cell - cfg.cube / 2  # a cube centre against the rim
corner = (cfg.center[0] + half, cfg.center[1] - half)
print(
    f"a cube against both far rims at {corner[0]:.3f}, {corner[1]:.3f}: {math.hypot(*corner):.4f} m"
)
