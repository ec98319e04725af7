"""Digests of what every data collector makes from a seed, to compare across commits: same
seed, same bytes. Not a timing. Each probe is tiny (seconds); run it on two commits and diff:

    PYTHONPATH=src OMP_NUM_THREADS=1 python bench/collector_bytes.py > a.txt   # one commit
    PYTHONPATH=src OMP_NUM_THREADS=1 python bench/collector_bytes.py > b.txt   # the other
    diff a.txt b.txt

Probes (give names to run some): ``gen`` (``neuroplanner generate`` swap datasets, with limit
cases, grid and continuous: every file's SHA-256), ``expert`` (``run_expert`` under p and the
limit-case rules), ``rearr`` (the rearrangement recipe trained on a tiny config, grid and
continuous, and its ``rollout`` with disturbances and a budget), ``stack`` (the blocksworld
recipe on a tiny config), ``twoarms`` (the two-arm DAgger data and training), ``cpsat`` (the
CP-SAT yardstick's makespans and plans), ``plan`` (``policy_plan`` of every stacking policy),
``towers`` (two Panda tower episodes and the frames of one; needs pybullet, ~20 s).
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

Out = dict[str, str]


def _h(x: object) -> str:
    return hashlib.sha256(repr(x).encode()).hexdigest()[:16]


def _weights(net: torch.nn.Module) -> str:
    m = hashlib.sha256()
    for k, v in sorted(net.state_dict().items()):
        m.update(k.encode())
        m.update(v.detach().cpu().numpy().tobytes())
    return m.hexdigest()[:16]


def gen(out: Out) -> None:
    runs = [
        (3, []),
        (3, ["--augment", "0.05"]),
        (4, ["--augment", "0.2", "--p", "0.3"]),
        (5, ["--augment", "0.1", "--continuous"]),
    ]
    for seed, extra in runs:
        d = Path(tempfile.mkdtemp()) / "x"
        argv = ["generate", "--out", str(d), "--episodes", "300", "--seed", str(seed), *extra]
        subprocess.run(
            [sys.executable, "-m", "neuroplanner", *argv], check=True, capture_output=True
        )
        for f in sorted(d.iterdir()):
            out[f"gen {seed} {' '.join(extra)} {f.name}"] = hashlib.sha256(
                f.read_bytes()
            ).hexdigest()


def expert(out: Out) -> None:
    from neuroplanner.world.domain import Domain, FailureModel, random_swap_task
    from neuroplanner.world.expert import run_expert

    for cont in (False, True):
        dom = Domain(10, cont)
        rng = np.random.default_rng(11)
        eps = []
        for i in range(200):
            fm = FailureModel(0.3) if i % 3 else FailureModel(0.0, rule=f"limit-{i % 6}", k=5)
            eps.append(run_expert(dom, random_swap_task(dom, rng), fm, rng, max_steps=20 + i % 7))
        got = [(e.task, e.states, e.actions, e.failed, e.moves) for e in eps]
        out[f"run_expert cont={cont}"] = _h(got) + _h(rng.random())


def rearr(out: Out) -> None:
    from neuroplanner.training import rearrange as tr
    from neuroplanner.training.rearrange_config import RearrangeConfig
    from neuroplanner.training.recipe import expert_policy, rollout
    from neuroplanner.world.domain import Domain
    from neuroplanner.world.rearrange import random_task

    for design in ("relational", "continuous"):
        cfg = RearrangeConfig(
            design=design,
            seed=2,
            cubes=(2, 3),
            random_states=50,
            expert_episodes=20,
            dagger_rounds=1,
            dagger_episodes=15,
            steps=20,
            batch=32,
            hidden=8,
        )
        net, rec = tr.train(cfg, log=lambda s: None)
        phases = json.dumps([p.get("decisions") for p in rec["phases"]])
        out[f"rearr train {design}"] = _weights(net) + " " + phases
    d = Domain(10)
    rng = np.random.default_rng(5)
    tasks = [random_task(d, int(rng.integers(1, 6)), rng) for _ in range(40)]
    for q in (0.0, 0.1):
        for budget in (None, 6):
            rngs = [np.random.default_rng(i) for i in range(40)]
            eps = rollout(
                d, expert_policy(d), tasks, 0.3, rngs, q=q, budget=budget, keep_states=True
            )
            got = [(e.success, e.steps, e.ended, e.states) for e in eps]
            out[f"rearr rollout expert q={q} budget={budget}"] = _h(got)


def stack(out: Out) -> None:
    from neuroplanner.training.stacking import StackTrainConfig
    from neuroplanner.training.stacking import train as strain

    cfg = StackTrainConfig(
        seed=1,
        max_blocks=6,
        expert_episodes=12,
        random_states=20,
        dagger_rounds=1,
        dagger_episodes=8,
        steps=20,
        batch=8,
        hidden=8,
        msg_hidden=8,
    )
    net, rec = strain(cfg, log=lambda s: None)
    phases = [{k: v for k, v in p.items() if k not in ("loss", "acc")} for p in rec["phases"]]
    out["stack train"] = _weights(net) + " " + json.dumps(phases)


def twoarms(out: Out) -> None:
    from neuroplanner.training.twoarms import TwoArmTrainConfig, collect
    from neuroplanner.training.twoarms import train as ttrain

    cfg = TwoArmTrainConfig(
        episodes=12, dagger_rounds=1, cubes=(1, 2, 3), epochs=1, batch=32, hidden=8, seed=3
    )
    out["twoarms collect"] = _h([(f.tobytes(), g.tobytes()) for f, g in collect(cfg, 0, None)])
    net, _ = ttrain(cfg, log=False)
    out["twoarms train"] = _weights(net)
    out["twoarms collect net"] = _h([(f.tobytes(), g.tobytes()) for f, g in collect(cfg, 1, net)])
    solved = replace(cfg, episodes=60, cubes=(1,), grid=3, disturb=0.9)  # tables solved at start
    out["twoarms collect solved"] = _h(
        [(f.tobytes(), g.tobytes()) for f, g in collect(solved, 0, None)]
    )


def cpsat(out: Out) -> None:
    from neuroplanner.baselines import twoarms_cpsat as c
    from neuroplanner.world.twoarms.env import TwoArmsEnv

    res: list[object] = []
    for seed in range(6):
        env = TwoArmsEnv(cubes=2 + seed % 3, grid=6, split=0.5)
        env.reset(seed=seed)
        assert env.task is not None
        dom, task, st = env.domain, env.task, env.state
        res.append((c.expert_makespan(dom, task, st), c._expert_plan(dom, task, st)))
        o = c.optimal_makespan(dom, task, st, time_limit=20.0)
        res.append((o.makespan, o.optimal, o.plan))
    out["cpsat"] = _h(res)
    out["cpsat makespans"] = str([r[0] for r in res])  # type: ignore[index]


def plan(out: Out) -> None:
    from neuroplanner.baselines.stacking import STACK_POLICIES, policy_plan
    from neuroplanner.world.stacking.generate import random_task

    rng = np.random.default_rng(0)
    tasks = [random_task(int(rng.integers(3, 25)), rng) for _ in range(30)]
    for name, make in STACK_POLICIES.items():
        out[f"policy_plan {name}"] = _h([policy_plan(make(), t) for t in tasks])


def towers(out: Out) -> None:
    from neuroplanner.evaluation.panda_towers import run_tower_episode
    from neuroplanner.world.panda.towers import PandaStack
    from neuroplanner.world.stacking.env import ExpertPolicy

    got: list[object] = []
    for seed, cubes, p in ((3, 3, 0.0), (1, 4, 0.3)):
        frames: list | None = [] if seed == 3 else None
        rec = run_tower_episode(ExpertPolicy(), PandaStack(cubes=cubes, p=p), seed, frames)
        rec.pop("wall_s")
        rec.pop("cpu_s")
        got.append(rec)
        if frames is not None:
            got += [hashlib.sha256(b"".join(f.tobytes() for f in frames)).hexdigest(), len(frames)]
    out["towers"] = hashlib.sha256(
        json.dumps(got, sort_keys=True, default=str).encode()
    ).hexdigest()


PROBES: dict[str, Callable[[Out], None]] = {
    "gen": gen,
    "expert": expert,
    "rearr": rearr,
    "stack": stack,
    "twoarms": twoarms,
    "cpsat": cpsat,
    "plan": plan,
    "towers": towers,
}


def main() -> None:
    names = sys.argv[1:] or [n for n in PROBES if n != "towers"]
    out: Out = {}
    for name in names:
        PROBES[name](out)
    for k, v in out.items():
        print(f"{k}: {v}")


if __name__ == "__main__":
    main()
