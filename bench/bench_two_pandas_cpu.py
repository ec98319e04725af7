"""CPU seconds per two-Panda episode (N 8, G 10, split 0.6, p 0.2) of the shipped two-arm model
(``learned``) or the expert, for a before/after comparison of two commits on the same seeds:
run it twice side by side, ``PYTHONPATH`` pointing once at a checkout of the older commit, once
at this one (the policy pre-checked where ``twopandas/precheck.py`` exists). One JSON line per
episode, then the mean::

    git archive 43a03e7 src | tar -x -C /tmp/before
    PYTHONPATH=/tmp/before/src python bench/bench_two_pandas_cpu.py before learned 0-3 &
    PYTHONPATH=src python bench/bench_two_pandas_cpu.py after learned 0-3 1

Arguments: LABEL POLICY FIRST-LAST [SLEEPING 0/1] (``noprecheck`` in LABEL: unchecked).
"""

from __future__ import annotations

import json
import sys
import time
from typing import Any

import numpy as np

from neuroplanner.online.loader import load_policy
from neuroplanner.world.harness import run_episode
from neuroplanner.world.twoarms import TwoArmExpert
from neuroplanner.world.twopandas.env import TwoPandas


def main() -> None:
    label, which, span = sys.argv[1], sys.argv[2], sys.argv[3]
    a, b = map(int, span.split("-"))
    kw: dict[str, Any] = {}
    if len(sys.argv) > 4:
        kw["sleeping"] = bool(int(sys.argv[4]))
    env = TwoPandas(cubes=8, grid=10, split=0.6, p=0.2, feedback=False, **kw)
    domain = env.domain
    pol: Any = TwoArmExpert(domain) if which == "expert" else load_policy("two-arms", domain=domain)
    view: Any = None
    try:  # the older commit has no pre-check
        from neuroplanner.world.twopandas.precheck import PreChecked, checked_view

        if "noprecheck" not in label:
            pol, view = PreChecked(pol), checked_view
    except ImportError:
        pass
    out = []
    for seed in range(a, b + 1):
        c0, w0, s0 = time.process_time(), time.perf_counter(), env.scene.steps
        rec = run_episode(env, pol, seed, view=view)
        e: dict[str, Any] = {"label": label, "seed": seed, "success": rec.success}
        e.update(ticks=rec.steps, cpu_s=round(time.process_time() - c0, 3))
        e.update(wall_s=round(time.perf_counter() - w0, 2), sim_steps=env.scene.steps - s0)
        e.update({k: int(v) for k, v in rec.extras.items()})
        out.append(e)
        print(json.dumps(e), flush=True)
    mean = round(float(np.mean([e["cpu_s"] for e in out])), 3)
    print(json.dumps({"label": label, "mean_cpu_s": mean, "n": len(out)}))


if __name__ == "__main__":
    main()
