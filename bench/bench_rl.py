"""The RL benchmark: Stable-Baselines3 PPO with the shipped wrappers, success against steps.

One run trains PPO (``MlpPolicy``, 8 environments in one process) on one world through
:func:`neuroplanner.world.wrappers.rl_ready` and, every ``--eval-every`` environment steps,
plays ``--episodes`` test episodes greedily (seeds from 1,000,000 on, disjoint from training's)
and records the success rate, the environment steps and the wall and CPU seconds so far.

Worlds: ``swap`` (CubeSwap-v0, G 10, at most 60 primitives per episode), ``rearrange2`` and
``rearrange4`` (Rearrange-v0, N 2 or 4, G 10, budget 20 N + 100), ``mix`` (8 sub-envs at N 2,
2, 3, 3, 4, 4, 4, 4, tested at N 4; only with ``--policy relcells``, the size-independent
RelCellNet on ``world.cell_wrappers.rl_cells``; ``--save DIR`` keeps its net for
``bench/rl_sizes.py``; ``--mix`` sets the 8 cube counts). ``--p`` sets the failure
probability (default 0.2), ``--shaping`` the potential (``cost``, ``goals`` or ``none``);
``--gamma`` (learner and shaping), ``--ent-coef`` and ``--train-budget A,B`` (training episodes
cut at A N + B primitives) are the knobs tried on the seeds that fail (docs/rl.md, *Seeds*);
``--curriculum N:RATE[,N:RATE...]`` (with ``--world mix``) starts every sub-env at the first
stage's N and moves to the next stage, the last being the mix, once the training rollouts'
success rate over the last ``--curriculum-window`` episodes reaches RATE
(``neuroplanner.training.rl_curriculum``; the switches are in the JSON's ``curriculum``).
``--imitation STEPS`` trains the same policy from the expert instead; with ``--policy relcells``
``--rounds R`` and ``--dagger`` make it rounds of behaviour cloning or DAgger
(``neuroplanner.training.cell_dagger``), a point of the curve after each round, x = the
expert-labelled steps.

Run:  nice -n 10 python bench/bench_rl.py --world swap --steps 1000000 --out out/rl-swap.json
Target (issue 21): >= 95 % success on the swap at p 0.2 within 10^6 environment steps.
Needs the ``rl`` extra (stable-baselines3). Writes one JSON: config, curve, machine, load.
``--vec-check 10000 --out X.json`` instead runs 10,000 random steps of ``gymnasium.make_vec``
(sync and async, 4 sub-envs) on every env and kwargs combination ``docs/rl.md`` shows.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env

import neuroplanner
from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import write_json
from neuroplanner.networks.cells import cell_policy, relcell_policy
from neuroplanner.training.rl_curriculum import (
    Resizable,
    SuccessCurriculum,
    first_sizes,
    parse_stages,
)
from neuroplanner.world.cell_wrappers import CHANNELS, rl_cells
from neuroplanner.world.rearrange_env import ENV_ID as REARRANGE
from neuroplanner.world.wrappers import rl_ready

WORLDS: dict[str, tuple[str, dict[str, Any]]] = {
    "swap": (neuroplanner.ENV_ID, {"max_steps": 60}),
    "rearrange2": (REARRANGE, {"cubes": 2}),
    "rearrange4": (REARRANGE, {"cubes": 4}),
    "mix": (REARRANGE, {"cubes": 4}),  # sub-envs at N 2, 3, 4 (MIX); tested at N 4
}
MIX = (2, 2, 3, 3, 4, 4, 4, 4)  # the cube count of each of the 8 sub-envs of ``--world mix``
TEST_SEED = 1_000_000
NET = {"net_arch": [256, 256]}  # SB3's default 64 x 64 is narrow for 100 place cells


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def success(model: PPO, make: Any, episodes: int) -> float:
    """The greedy policy's success rate on ``episodes`` test episodes."""
    env, solved = make(), 0
    masked = type(model).__name__ == "MaskablePPO"
    for e in range(episodes):
        obs, info = env.reset(seed=TEST_SEED + e)
        done = False
        while not done:
            kw = {"action_masks": env.get_wrapper_attr("action_masks")()} if masked else {}
            action, _ = model.predict(obs, deterministic=True, **kw)
            obs, _, term, trunc, info = env.step(action)
            done = term or trunc
        solved += bool(info["is_success"])
    return solved / episodes


class Curve(BaseCallback):
    """Success against environment steps, measured every ``every`` steps."""

    def __init__(
        self,
        make: Any,
        every: int,
        episodes: int,
        t0: float,
        stop_at: float = 2.0,
        save: Any = None,
    ) -> None:
        super().__init__()
        self.make, self.every, self.episodes, self.t0 = make, every, episodes, t0
        self.stop_at, self.save = stop_at, save
        self.points: list[dict[str, float]] = []
        self.next = every

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.next:
            self.next += self.every
            self.record()
            if self.save is not None:
                self.save(self.points)  # the curve so far survives a run stopped for time
            return self.points[-1]["success"] < self.stop_at
        return True

    def record(self) -> None:
        s = success(self.model, self.make, self.episodes)  # type: ignore[arg-type]
        point = {
            "steps": self.num_timesteps,
            "success": s,
            "wall_s": round(time.time() - self.t0, 1),
            "cpu_s": round(_cpu_s(), 1),
        }
        self.points.append(point)
        print(point, flush=True)


VEC_CASES: list[tuple[str, dict[str, Any], bool]] = [  # (env id, kwargs, rl_ready)
    (neuroplanner.ENV_ID, {"p": 0.45}, False),
    (neuroplanner.ENV_ID, {"p": 0.2, "continuous": True}, False),
    (neuroplanner.ENV_ID, {"p": 0.2, "max_steps": 60}, True),
    (REARRANGE, {"cubes": 4, "q": 0.05}, False),
    (REARRANGE, {"cubes": 8, "grid": 16, "p": 0.45, "q": 0.05}, False),
    (REARRANGE, {"cubes": 4, "p": 0.2, "q": 0.05, "continuous": True}, False),
    (REARRANGE, {"cubes": 4, "p": 0.2, "q": 0.05}, True),
]


def vec_check(steps: int) -> list[dict[str, Any]]:
    """``steps`` random steps of 4 sub-envs through ``gymnasium.make_vec`` in both modes, for
    every case of :data:`VEC_CASES`; each row says whether it ran and ``close()`` returned."""
    out = []
    for env_id, kwargs, ready in VEC_CASES:
        for mode in ("sync", "async"):
            t0 = time.time()
            wrappers = [rl_ready] if ready else None
            envs = gym.make_vec(
                env_id, num_envs=4, vectorization_mode=mode, wrappers=wrappers, **kwargs
            )
            envs.reset(seed=0)
            envs.action_space.seed(0)
            for _ in range(steps):
                envs.step(envs.action_space.sample())
            envs.close()
            row = {"env": env_id, "kwargs": kwargs, "rl_ready": ready, "mode": mode}
            row |= {"steps": steps, "closed": True, "wall_s": round(time.time() - t0, 1)}
            print(row, flush=True)
            out.append(row)
    return out


def imitation(model: PPO, make: Any, steps: int, epochs: int, seed: int) -> dict[str, Any]:
    """Behaviour cloning into the same SB3 policy: ``steps`` environment steps of the optimal
    expert (its actions, with failures, so recovery states are seen), then ``epochs`` of
    cross-entropy on them. The imitation side of the research question, on the same net."""
    from neuroplanner.world.rearrange import expert_action

    env = make()
    inner = env.unwrapped
    index = env.get_wrapper_attr("index")
    obs_l, act_l = [], []
    obs, _ = env.reset(seed=seed)
    for _ in range(steps):
        a = index(expert_action(inner.domain, inner.task, inner.state))
        obs_l.append(obs)
        act_l.append(a)
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            obs, _ = env.reset()
    x = torch.as_tensor(np.stack(obs_l))
    y = torch.as_tensor(np.array(act_l))
    policy = model.policy
    opt = torch.optim.Adam(policy.parameters(), lr=1e-3)
    g = torch.Generator().manual_seed(seed)
    for _ in range(epochs):
        for idx in torch.randperm(len(x), generator=g).split(256):
            _, logp, _ = policy.evaluate_actions(x[idx], y[idx])
            loss = -logp.mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    return {"expert_steps": steps, "epochs": epochs, "final_loss": round(loss.item(), 4)}


def _mix(a: argparse.Namespace) -> tuple[int, ...]:
    out = tuple(int(v) for v in a.mix.split(","))
    if len(out) != 8 or min(out) < 1:
        raise SystemExit(f"--mix needs 8 cube counts >= 1, got {a.mix}")
    return out


def result(
    a: argparse.Namespace,
    env_id: str,
    kwargs: dict[str, Any],
    gamma: float,
    points: list[dict[str, float]],
    load0: tuple[float, float, float],
    events: list[dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """The run's JSON: its config, the curve so far, the machine and the load."""
    return {
        "command": "python bench/bench_rl.py " + " ".join(sys.argv[1:]),
        "world": a.world,
        "env": env_id,
        "kwargs": kwargs,
        "shaping": a.shaping,
        "method": ("dagger" if a.dagger else "imitation") if a.imitation else a.algo,
        "imitation": {"steps": a.imitation, "rounds": a.rounds, "epochs": a.clone_epochs}
        if a.imitation
        else None,
        "policy": a.policy,
        "gamma": gamma,
        "ent_coef": a.ent_coef,
        "train_budget": a.train_budget or "world (20N+100)",
        "mix": list(_mix(a)) if a.world == "mix" else None,
        "curriculum": {"stages": a.curriculum, "window": a.curriculum_window, "events": events}
        if a.curriculum
        else None,
        "seed": a.seed,
        "algorithm": f"{a.policy} policy, n_envs 8, n_steps 256, batch {a.batch_size}, "
        f"{a.epochs} epochs, else SB3 defaults",
        "test_episodes": a.episodes,
        "test_seeds_from": TEST_SEED,
        "stop_at": a.stop_at,
        "curve": points,
        "cpu": _cpu_model(),
        "torch_threads": 1,
        "load_start": [round(x, 2) for x in load0],
        "load_end": [round(x, 2) for x in os.getloadavg()],
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--vec-check",
        type=int,
        default=0,
        metavar="STEPS",
        help="only run make_vec (sync and async) for STEPS random steps on every documented case",
    )
    ap.add_argument("--world", choices=list(WORLDS), default="swap")
    ap.add_argument("--steps", type=int, default=200_000, help="environment steps in all")
    ap.add_argument("--eval-every", type=int, default=20_000)
    ap.add_argument("--episodes", type=int, default=100, help="test episodes per point")
    ap.add_argument("--p", type=float, default=0.2, help="failure probability")
    ap.add_argument("--shaping", choices=["cost", "goals", "none"], default="cost")
    ap.add_argument(
        "--algo",
        choices=["ppo", "maskable"],
        default="ppo",
        help="SB3 PPO, or sb3-contrib's MaskablePPO (reads the wrappers' action mask)",
    )
    ap.add_argument(
        "--policy",
        choices=["mlp", "cells", "relcells"],
        default="mlp",
        help="SB3's MlpPolicy 256x256, the object-centric CellNet (one net shared by cells), "
        "or the size-independent RelCellNet on the cell wrappers (world.cell_wrappers)",
    )
    ap.add_argument(
        "--save",
        type=Path,
        default=None,
        metavar="DIR",
        help="after training write the RelCellNet to DIR (net.safetensors, config.json), "
        "for bench/rl_sizes.py",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--batch-size", type=int, default=64, help="PPO minibatch (SB3's)")
    ap.add_argument("--epochs", type=int, default=10, help="PPO epochs per rollout (SB3's)")
    ap.add_argument(
        "--ent-coef",
        type=float,
        default=0.0,
        help="PPO's entropy bonus (SB3's default 0; docs/rl.md, *Seeds*: 0.01 tried)",
    )
    ap.add_argument(
        "--mix",
        type=str,
        default=",".join(map(str, MIX)),
        metavar="N,N,...",
        help="with --world mix: the cube count of each of the 8 sub-envs",
    )
    ap.add_argument(
        "--gamma", type=float, default=0.99, help="discount of the learner and the shaping"
    )
    ap.add_argument(
        "--train-budget",
        type=str,
        default=None,
        metavar="A,B",
        help="training episodes end after A*N+B primitives (tests keep the world's 20N+100)",
    )
    ap.add_argument(
        "--curriculum",
        type=str,
        default=None,
        metavar="N:RATE,...",
        help="with --world mix: every sub-env at the first stage's N until the rollouts' "
        "success rate reaches RATE, then the next stage; the last stage is the --mix",
    )
    ap.add_argument(
        "--curriculum-window",
        type=int,
        default=100,
        help="finished training episodes the curriculum's success rate is taken over",
    )
    ap.add_argument(
        "--stop-at",
        type=float,
        default=2.0,
        metavar="RATE",
        help="end training at the first point whose success rate is at least RATE",
    )
    ap.add_argument(
        "--imitation",
        type=int,
        default=0,
        metavar="STEPS",
        help="instead of PPO: clone the expert from STEPS env steps into the same policy",
    )
    ap.add_argument(
        "--rounds",
        type=int,
        default=0,
        help="with --imitation and --policy relcells: STEPS in ROUNDS + 1 equal rounds, the net "
        "retrained on the aggregate and tested after each (training/cell_dagger.py)",
    )
    ap.add_argument(
        "--dagger",
        action="store_true",
        help="with --rounds: rounds after the first play the net's own greedy policy, "
        "labelled by the expert (DAgger), instead of the expert's (behaviour cloning)",
    )
    ap.add_argument("--clone-epochs", type=int, default=20, help="epochs per imitation round")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    torch.set_num_threads(1)
    if a.vec_check:
        write_json(a.out, {"vec_check": vec_check(a.vec_check), "cpu": _cpu_model()})
        return
    env_id, kwargs = WORLDS[a.world]
    kwargs = {**kwargs, "p": a.p}
    shaping = None if a.shaping == "none" else a.shaping
    gamma = a.gamma
    budget = None if a.train_budget is None else tuple(int(v) for v in a.train_budget.split(","))

    wrap = rl_cells if a.policy == "relcells" else rl_ready
    if a.world == "mix" and a.policy != "relcells":
        raise SystemExit("--world mix needs --policy relcells (the one size-independent policy)")

    def make(cubes: int | None = None, train: bool = False) -> gym.Env:
        kw = kwargs if cubes is None else {**kwargs, "cubes": cubes}
        if train and budget is not None:
            kw = {**kw, "max_steps": budget[0] * kw["cubes"] + budget[1]}
        return wrap(gym.make(env_id, **kw), shaping=shaping, gamma=gamma)

    load0, t0 = os.getloadavg(), time.time()
    stages = []
    if a.curriculum:
        if a.world != "mix":
            raise SystemExit("--curriculum needs --world mix (the size-independent sub-envs)")
        try:
            stages = parse_stages(a.curriculum)
        except NeuroplannerError as e:
            raise SystemExit(str(e)) from None
        if a.curriculum_window < 1:
            raise SystemExit(f"--curriculum-window must be >= 1, got {a.curriculum_window}")
    resizable: list[Resizable] = []
    if a.world == "mix":
        from stable_baselines3.common.monitor import Monitor
        from stable_baselines3.common.vec_env import DummyVecEnv

        def sub(n: int) -> Any:
            if not stages:  # the recipe as it was: no Resizable in between
                return Monitor(make(n, train=True))
            resizable.append(Resizable(lambda c: make(c, train=True), n))
            return Monitor(resizable[-1])

        venv: Any = DummyVecEnv([lambda n=n: sub(n) for n in first_sizes(stages, _mix(a))])
        venv.seed(a.seed)
    else:
        venv = make_vec_env(lambda: make(train=True), n_envs=8, seed=a.seed)
    algo: Any = PPO
    if a.algo == "maskable":
        from sb3_contrib import MaskablePPO

        algo = MaskablePPO
    policy: Any = "MlpPolicy"
    kw: dict[str, Any] = {"policy_kwargs": NET}
    if a.policy == "cells":
        inner = make().unwrapped
        n = inner.n_cubes if hasattr(inner, "n_cubes") else 2
        policy, kw = cell_policy(algo.policy_aliases["MlpPolicy"], n, inner.domain.grid), {}
    if a.policy == "relcells":
        g = make().unwrapped.domain.grid
        policy, kw = relcell_policy(algo.policy_aliases["MlpPolicy"], g, len(CHANNELS)), {}
    kw |= {"n_steps": 256, "batch_size": a.batch_size, "n_epochs": a.epochs, "gamma": gamma}
    kw |= {"ent_coef": a.ent_coef}
    model = algo(policy, venv, seed=a.seed, verbose=1, **kw)  # SB3's table: train/ and rollout/

    school = None
    if stages:
        school = SuccessCurriculum(resizable, stages, _mix(a), a.seed, a.curriculum_window, 1)
    events = None if school is None else school.events

    def save(points: list[dict[str, float]]) -> None:
        write_json(a.out, result(a, env_id, kwargs, gamma, points, load0, events))
        if a.save is not None:  # the net of every point: a run stopped for time keeps it
            save_net(a.save, model, result(a, env_id, kwargs, gamma, points, load0, events))

    curve = Curve(make, a.eval_every, a.episodes, t0, a.stop_at, save)
    if a.imitation and a.policy == "relcells":
        clone_relcells(a, model, make, curve, t0)
    elif a.imitation:
        point = imitation(model, make, a.imitation, 20, a.seed)
        point |= {"steps": a.imitation, "success": success(model, make, a.episodes)}
        point |= {"wall_s": round(time.time() - t0, 1), "cpu_s": round(_cpu_s(), 1)}
        print(point, flush=True)
        curve.points.append(point)
    else:
        model.learn(a.steps, callback=[school, curve] if school else curve)
        if not curve.points or curve.points[-1]["steps"] < model.num_timesteps:
            curve.record()
    save(curve.points)


def clone_relcells(a: argparse.Namespace, model: Any, make: Any, curve: Curve, t0: float) -> None:
    """Behaviour cloning or DAgger into the RelCellNet of ``model`` (on the training mix);
    after each round a point of the curve, x = the expert-labelled steps so far."""
    from neuroplanner.training.cell_dagger import CloneConfig, clone

    cubes = _mix(a) if a.world == "mix" else (int(make().unwrapped.n_cubes),)
    cfg = CloneConfig(
        cubes=cubes,
        grid=int(make().unwrapped.domain.grid),
        p=a.p,
        steps=a.imitation,
        rounds=a.rounds,
        dagger=a.dagger,
        epochs=a.clone_epochs,
        seed=a.seed,
    )

    def point(r: int, labelled: int) -> None:
        row = {"round": r, "steps": labelled, "expert_labelled": labelled}
        row |= {"success": success(model, make, a.episodes)}
        row |= {"wall_s": round(time.time() - t0, 1), "cpu_s": round(_cpu_s(), 1)}
        print(row, flush=True)
        curve.points.append(row)

    clone(model.policy.mlp_extractor, cfg, point)


def save_net(out: Path, model: Any, config: dict[str, Any]) -> None:
    """The trained RelCellNet (safetensors) and the run's config and curve (JSON) in ``out``."""
    from safetensors.torch import save_file

    from neuroplanner.io import atomic_path

    net = model.policy.mlp_extractor
    out.mkdir(parents=True, exist_ok=True)
    tensors = {k: v.detach().contiguous() for k, v in net.state_dict().items()}
    with atomic_path(out / "net.safetensors") as tmp:
        save_file(tensors, str(tmp))
    write_json(out / "config.json", {**config, "channels": list(CHANNELS), "width": 64})


if __name__ == "__main__":
    main()
