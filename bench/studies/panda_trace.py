"""Step through one episode of ``neuroplanner/PandaRearrange-v0`` and print, per step, the
planner's decision, the perturbation drawn, perception's outcome, the motion planner's refusal,
the tidy reflex, the feedback the decision was taken with, and every cube's cell (``*`` on its
goal, ``[status]`` when not flat on a cell); at the end each cube's pose.

Episode ``k`` of ``neuroplanner panda rearrange`` is seed ``30000 + k``
with the same world and p, so this replays one row's episode (how the seeds that fail for
every planner were diagnosed, docs/panda-rearrange.md).

Run: python bench/studies/panda_trace.py SEED [model|model+feedback|expert] [WORLD] [N] [P]
     e.g. python bench/studies/panda_trace.py 30016 model+feedback panda 8 0.45
"""

import sys

import torch

from neuroplanner.evaluation.panda_rearrange import REARRANGE_WORLDS, _rearrange_policy
from neuroplanner.world.domain import cube_name
from neuroplanner.world.panda.rearrange_env import PandaRearrange, feedback_of
from neuroplanner.world.rearrange_env import state_of

torch.set_num_threads(1)
args = sys.argv[1:] + ["", "", "", "", ""][len(sys.argv) - 1 :]
seed = int(args[0])
name = args[1] or "model+feedback"
world = args[2] or "panda"
n, p = int(args[3] or 8), float(args[4] or 0.45)
env = PandaRearrange(cubes=n, p=p, **REARRANGE_WORLDS[world])
planner = _rearrange_policy(name, "models/rearrange", env.domain)
use_fb = name.endswith("+feedback")
env.with_feedback = True  # printed for every planner; only model+feedback decides with it
obs, info = env.reset(seed=seed)
task = env.task
assert task is not None
planner.reset(task)
goal = [(int(x), int(y)) for x, y in task.goal]
print("start ", [(int(x), int(y)) for x, y in task.start])
print("goal  ", goal, " buffer", task.temp, " obstacles", env.obstacles)


def cubes_line(reports) -> str:
    return " ".join(
        f"{cube_name(r.cube)}{r.cell}{'*' if r.cell == goal[r.cube] else ''}"
        f"{'' if r.status == 'on cell' else f'[{r.status}]'}"
        for r in reports
    )


step = 0
while True:
    fb = feedback_of(info)
    act = planner.act(state_of(obs), **({"feedback": fb} if use_fb else {}))
    seen = (
        f"fb: no pick {sorted(cube_name(c) for c in fb.cubes)}, {len(fb.cells)} cells, "
        f"off cell {sorted(cube_name(c) for c in fb.off_cell)}"
    )
    obs, _, term, trunc, info = env.step(act)
    what = info["infeasible"] or info["inapplicable"] or info["outcome"]
    tidy = f" tidied {info['tidied']}" if info["tidied"] else ""
    print(f"{step:3d} {act!s:12} pert {info['perturbation']}: {what}{tidy} | {seen}")
    print(f"    {cubes_line(info['reports'])}")
    step += 1
    if term or trunc:
        break
print(f"end: {'Done' if term else 'budget'} after {step} steps, solved {info['solved']}")
for r in info["reports"]:
    x, y, z = r.xyz
    print(
        f"{cube_name(r.cube)} {r.status} {r.cell} goal {goal[r.cube]} xyz "
        f"({x:.4f}, {y:.4f}, {z:.4f}) {(x * x + y * y) ** 0.5:.4f} m from the base, "
        f"tilt {r.tilt:.1f} deg"
    )
