"""Training the atoms encoder on small Blocksworld tasks: expert labels, then DAgger.

``neuroplanner train --task blocksworld --out DIR`` (``make model-blocksworld`` for the
shipped model). Tasks come from the stacking world's generator at 2..``max_blocks`` blocks (never
more than 30: the model is meant to stretch to the IPC's 488 and beyond). Phase 0 labels the
states of expert episodes (under failures p and disturbances q, so the states off the expert's
own path are seen too) and random legal states; each DAgger round then runs the current network
in closed loop on fresh tasks and labels every state it visits with the expert's action. The
loss is the cross-entropy of the expert's action over the applicable actions and done; with
``ties`` on, every applicable action after which the expert's own plan is no longer than its
plan from here is a positive too (the expert picks among equally good moves arbitrarily, so a
single label would ask the network to learn an arbitrary tie-break).

Same seed, same bytes: every draw flows from ``seed``, torch runs on one thread.
"""

from __future__ import annotations

import json
import platform
import subprocess
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save_file

from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import (
    atomic_dir,
    atomic_path,
    check_out_dir,
    clean_temp_dirs,
    output_lock,
    write_json,
)
from neuroplanner.networks.atoms import AtomConfig, AtomGraph, AtomNet, NumpyAtomNet, pack
from neuroplanner.networks.atoms_stacking import GoalArrays, encode, schema_of, stack_graph
from neuroplanner.training.stacking_tasks import tower_task
from neuroplanner.world.harness import run_episode
from neuroplanner.world.stacking.env import StackEnv
from neuroplanner.world.stacking.expert import expert_action, expert_plan, unlock_depth
from neuroplanner.world.stacking.generate import random_state, random_task
from neuroplanner.world.stacking.hitting import breakers_of, cycle_hits, lp_bound, table_set
from neuroplanner.world.stacking.state import (
    DONE,
    Op,
    StackAction,
    StackState,
    StackTask,
    applicable_actions,
    apply,
    is_goal,
)

WEIGHTS, CONFIG, FORMAT = "weights.safetensors", "config.json", "neuroplanner-blocksworld-1"


BREAKER_RANKS = ("", "lp", "cycles", "unlock", "hitting")


@dataclass(frozen=True)
class StackTrainConfig:
    """One training run of the blocksworld planner (every field is saved with the model)."""

    seed: int = 0
    """Seeds every draw: tasks, failures, batches, initial weights."""
    min_blocks: int = 2
    """Smallest task drawn."""
    max_blocks: int = 30
    """Largest task drawn (≤ 30: the IPC's training sizes)."""
    partial: float = 0.2
    """Share of tasks whose goal names only some blocks (the others unconstrained)."""
    tower_share: float = 0.25
    """Share of tasks drawn as one tall goal tower (:func:`tower_task`): standing right, with
    two blocks swapped at a random height (all above misplaced), or inverted, and a few of
    its top blocks on the table — the random generator rarely makes towers this tall."""
    ipc_share: float = 0.0
    """Share of the other (non-tower) tasks drawn by the IPC 2023 generator's procedure: start
    and goal each a random order cut into towers with break probability 0.1, nothing held,
    the whole goal given (:mod:`~neuroplanner.world.stacking.ipc2023` draws the same with
    Python's ``random`` from the published seeds; here the draws are numpy's, from ``seed``,
    so no published task is drawn). Its tasks need many more deadlocks broken than
    :func:`random_task`'s mixture: about 45 % of the blocks go through the table."""
    ipc_break: float = 0.1
    """Break probability of the ``ipc_share`` tasks (the IPC generator's is 0.1: about
    ``n / 10`` towers); higher cuts a task into many short towers, the hard set's 35 towers
    scaled down to ≤ 30 blocks: many small, overlapping cycles."""
    dagger_min_blocks: int = 0
    """Smallest task of the DAgger rounds (0: ``min_blocks``): the network's own mistakes
    where they cost most, on the larger training tasks."""
    mistake_copies: int = 0
    """Extra copies of each DAgger state where the network's own choice is no positive of the
    expert's (its mistakes weigh ``1 + mistake_copies`` in the loss)."""
    state_noise: float = 0.1
    """Std of Gaussian noise added to every embedding after every training round (robust
    attractors: what a message says must survive many more rounds than trained)."""
    p_fail: tuple[float, ...] = (0.0, 0.2, 0.45)
    """Failure probabilities an episode draws from (pick fails, placed block falls)."""
    q_disturb: float = 0.05
    """Disturbance probability per step in the episodes that draw p > 0."""
    expert_episodes: int = 150
    """Expert episodes labelled in phase 0."""
    random_states: int = 1500
    """Random legal states (hand empty or holding) labelled in phase 0."""
    dagger_rounds: int = 2
    """Closed-loop rounds of the network, each labelled by the expert."""
    dagger_episodes: int = 80
    """Episodes per DAgger round."""
    steps: int = 1200
    """Optimiser steps in phase 0; each DAgger round trains ``steps // 2`` more."""
    batch: int = 32
    """Graphs per optimiser step."""
    lr: float = 3e-3
    """Adam learning rate (cosine-decayed to a tenth within each phase)."""
    extra_jitter: int = 4
    """Training adds 0..extra_jitter rounds at random beyond ``rounds = L + extra_rounds``."""
    ties: bool = True
    """All expert-equivalent actions as positives (else the expert's one action)."""
    breaker_rank: str = ""
    """Which of several tied deadlock breakers stay positive (``ties`` on; a breaker: a clear
    block lifted off a block to go to the table, breaking a cycle): ``""`` all of them;
    ``"lp"`` those after whose lift the fractional hitting-set value of the state
    (:func:`~neuroplanner.world.stacking.hitting.lp_bound`) is least; ``"cycles"`` those that
    break the most of the state's cycles found
    (:func:`~neuroplanner.world.stacking.hitting.cycle_hits`); ``"unlock"`` those nearest a
    constructive move (:func:`~neuroplanner.world.stacking.expert.unlock_depth`, the expert's
    own order); ``"hitting"`` those in the expert's hitting set of the state
    (:func:`~neuroplanner.world.stacking.hitting.table_set`). At ≤ 30 blocks most breakers
    are tied in the expert's cost; at 160+ blocks the cycles overlap and the choice costs."""
    hidden: int = 16
    """Object embedding width."""
    msg_hidden: int = 16
    """Hidden width of every MLP."""
    extra_rounds: int = 4
    """Rounds beyond the longest chain."""
    max_steps_factor: int = 6
    """Episode cap: ``max_steps_factor * n + 20`` steps."""

    def __post_init__(self) -> None:
        if not 1 <= self.min_blocks <= self.max_blocks <= 30:
            raise NeuroplannerError("training tasks must have 1 <= min_blocks <= max_blocks <= 30")
        if self.dagger_min_blocks > self.max_blocks:
            raise NeuroplannerError("dagger_min_blocks must be at most max_blocks")
        if not 0.0 <= self.ipc_share <= 1.0:
            raise NeuroplannerError("ipc_share must lie in [0, 1]")
        if not 0.0 < self.ipc_break <= 1.0:
            raise NeuroplannerError("ipc_break must lie in (0, 1]")
        if self.breaker_rank not in BREAKER_RANKS:
            raise NeuroplannerError(f"breaker_rank must be one of {sorted(BREAKER_RANKS)}")

    @property
    def model(self) -> AtomConfig:
        return AtomConfig(
            hidden=self.hidden, msg_hidden=self.msg_hidden, extra_rounds=self.extra_rounds
        )


@dataclass
class Example:
    graph: AtomGraph
    cands: list[tuple[int, tuple[int, ...]]]
    pos: np.ndarray  # (len(cands) + 1,) bool; the last entry is done


def _draw_task(cfg: StackTrainConfig, rng: np.random.Generator, low: int = 0) -> StackTask:
    n = int(rng.integers(max(low, cfg.min_blocks), cfg.max_blocks + 1))
    if rng.random() < cfg.tower_share:
        return tower_task(max(n, 2), rng)
    # drawn only when used: a config without IPC tasks makes the draws it always made
    if cfg.ipc_share > 0 and rng.random() < cfg.ipc_share:
        return random_task(max(n, 2), rng, p_new=cfg.ipc_break, held=False)
    partial = float(rng.uniform(0.1, 0.8)) if rng.random() < cfg.partial else 0.0
    return random_task(n, rng, partial=partial)


def label(
    cfg: StackTrainConfig, model: AtomConfig, task: StackTask, s: StackState, jitter: int
) -> Example:
    """The example of state ``s``: its graph, applicable actions and the expert's positives."""
    acts = applicable_actions(s)
    acts = [a for a in acts if a.op != Op.DONE]
    a_star = expert_action(task, s)
    pos = np.zeros(len(acts) + 1, bool)
    if a_star.op == Op.DONE:
        pos[-1] = True
    else:
        pos[acts.index(a_star)] = True
        if cfg.ties and len(acts) > 1:
            base = len(expert_plan(task, s))
            for i, a in enumerate(acts):
                if not pos[i] and 1 + len(expert_plan(task, apply(s, a))) <= base:
                    pos[i] = True
            if cfg.breaker_rank:
                rank_breakers(cfg.breaker_rank, task, s, acts, pos)
    graph = encode(model, task, s, extra=model.extra_rounds + jitter)
    return Example(graph, [schema_of(model, a) for a in acts], pos)


def rank_breakers(
    how: str, task: StackTask, s: StackState, acts: list[StackAction], pos: np.ndarray
) -> None:
    """Among the positive lifts that break a deadlock (``acts[i]``, ``pos[i]``), keep
    positive only the best by ``how`` (``StackTrainConfig.breaker_rank``), in place; other
    positives stay. Nothing changes unless two or more breakers are positive."""
    if s.held is not None:
        return
    br = set(breakers_of(task, s))
    tied = [i for i, a in enumerate(acts) if pos[i] and a.op is Op.UNSTACK and a.block in br]
    if len(tied) < 2:
        return
    if how == "lp":
        score = [lp_bound(task, apply(s, acts[i]))[0] for i in tied]
    elif how == "unlock":
        score = [float(unlock_depth(task, s, acts[i].block)) for i in tied]
    elif how == "hitting":
        chosen = table_set(task, s).blocks
        score = [0.0 if acts[i].block in chosen else 1.0 for i in tied]
    else:
        hits = cycle_hits(task, s)
        score = [-float(hits[acts[i].block]) for i in tied]
    best = min(score)
    for i, v in zip(tied, score, strict=True):
        pos[i] = v <= best + 1e-6


def _episode_states(
    cfg: StackTrainConfig,
    task: StackTask,
    rng: np.random.Generator,
    choose: Callable[[StackTask, StackState], StackAction],
) -> list[StackState]:
    """The states of one episode of ``choose`` on ``task`` under failures p (drawn from
    ``cfg.p_fail``) and disturbances, until the goal, Done or the step cap: the harness's
    scalar loop on :class:`~neuroplanner.world.stacking.env.StackEnv`, every draw from the
    trainer's ``rng`` (the reset option ``rng``), the disturbances drawn as this recipe has
    always drawn them (``idle_disturbance``)."""
    p = float(rng.choice(cfg.p_fail))
    q = cfg.q_disturb if p > 0 else 0.0
    cap = cfg.max_steps_factor * task.init.n + 20
    env = StackEnv(task=task, p=p, q=q, max_steps=cap, idle_disturbance=True)
    rec = run_episode(env, _Choosing(choose), None, options={"rng": rng}, view=_state, keep=True)
    return rec.states[: rec.steps]  # the state of each decision (at the goal: Done)


@dataclass
class _Choosing:
    """``choose`` as a policy of the one contract; at the goal it says Done without being
    asked, as the recipe's episodes stop there."""

    choose: Callable[[StackTask, StackState], StackAction]
    name: str = "choosing"
    task: StackTask | None = None

    def reset(self, task: StackTask) -> None:
        self.task = task

    def act(self, s: StackState) -> StackAction:
        assert self.task is not None, "call reset(task) first"
        return DONE if is_goal(self.task, s) else self.choose(self.task, s)


def _state(env: gym.Env, obs: Any, info: Any) -> StackState:
    """What the recipe's policies decide from: the world's state."""
    return env.unwrapped.state  # type: ignore[attr-defined]


def _random_state(task: StackTask, rng: np.random.Generator) -> StackState:
    return random_state(task.n, rng, held=bool(rng.random() < 0.5))


def _loss(net: AtomNet, batch: Sequence[Example], noise: float = 0.0) -> tuple[torch.Tensor, float]:
    p, where = pack([e.graph for e in batch], [e.cands for e in batch], net.cfg)
    logits, done = net(p, noise=noise)
    offs = np.cumsum([0] + [int(t.shape[0]) for t in logits])
    flat = torch.cat([*logits, done])
    seg, idx, pos = [], [], []
    for gi, (e, w) in enumerate(zip(batch, where, strict=True)):
        rows = [int(offs[s]) + r for s, r in w] + [int(offs[-1]) + gi]
        idx += rows
        seg += [gi] * len(rows)
        pos += e.pos.tolist()
    ii = torch.tensor(idx)
    sg = torch.tensor(seg)
    ps = torch.tensor(pos, dtype=torch.bool)
    x = flat[ii]
    m = torch.full((len(batch),), -1e9).scatter_reduce(0, sg, x.detach(), "amax")
    ex = torch.exp(x - m[sg])
    s_all = torch.zeros(len(batch)).index_add(0, sg, ex)
    s_pos = torch.zeros(len(batch)).index_add(0, sg, ex * ps)
    loss = (torch.log(s_all) - torch.log(s_pos + 1e-30)).mean()
    best = torch.full((len(batch),), -1e9).scatter_reduce(0, sg, x.detach(), "amax")
    hit = ((x.detach() == best[sg]) & ps).float()
    acc = float(torch.zeros(len(batch)).index_add(0, sg, hit).clamp(max=1).mean())
    return loss, acc


def _fit(
    net: AtomNet,
    data: list[Example],
    steps: int,
    cfg: StackTrainConfig,
    rng: np.random.Generator,
    log: Callable[[str], None],
) -> dict:
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps, eta_min=cfg.lr / 10)
    ema_l, ema_a = 0.0, 0.0
    # batches of like rounds (a window of the examples sorted by rounds): a packed batch runs
    # its largest graph's rounds for all, so mixing 3 and 40 rounds would waste most of it
    order = np.argsort([e.graph.rounds for e in data], kind="stable")
    win = min(len(data), 8 * cfg.batch)
    for k in range(steps):
        lo = int(rng.integers(0, len(data) - win + 1))
        batch = [data[int(order[lo + i])] for i in rng.integers(0, win, cfg.batch)]
        loss, acc = _loss(net, batch, cfg.state_noise)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        sched.step()
        lv = float(loss.detach())
        ema_l = 0.98 * ema_l + 0.02 * lv if k else lv
        ema_a = 0.98 * ema_a + 0.02 * acc if k else acc
        if (k + 1) % 250 == 0 or k + 1 == steps:
            log(f"  step {k + 1}/{steps}: loss {ema_l:.4f} acc {ema_a:.4f}")
    return {"loss": ema_l, "acc": ema_a}


def _acting(fast: NumpyAtomNet) -> Callable[[StackTask, StackState], StackAction]:
    """The network's choice in DAgger's episodes: its best applicable action (the episodes
    stop at the goal, so done is never asked for)."""
    last: list[tuple[StackTask, GoalArrays]] = []  # the current task's goal arrays

    def choose(task: StackTask, s: StackState) -> StackAction:
        if not last or last[0][0] is not task:
            last[:] = [(task, GoalArrays(task))]
        acts = applicable_actions(s)
        g = stack_graph(fast.cfg, task, s, last[0][1])
        lg, _done = fast.logits(g, [schema_of(fast.cfg, a) for a in acts])
        return acts[int(np.argmax(lg))]

    return choose


def train(cfg: StackTrainConfig, log: Callable[[str], None] = print) -> tuple[AtomNet, dict]:
    """Train from scratch; the network and the training record."""
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(1)
    rng = np.random.default_rng(cfg.seed)
    model = cfg.model
    net = AtomNet(model)
    t0, c0 = time.time(), time.process_time()
    commit = _commit()  # the code this run imports, read before it trains

    def jit() -> int:
        return int(rng.integers(0, cfg.extra_jitter + 1))

    data: list[Example] = []
    for _ in range(cfg.expert_episodes):
        task = _draw_task(cfg, rng)
        for s in _episode_states(cfg, task, rng, expert_action):
            data.append(label(cfg, model, task, s, jit()))
    for _ in range(cfg.random_states):
        task = _draw_task(cfg, rng)
        data.append(label(cfg, model, task, _random_state(task, rng), jit()))
    log(f"phase 0: {len(data)} decisions")
    phases = [{"decisions": len(data), **_fit(net, data, cfg.steps, cfg, rng, log)}]
    for r in range(cfg.dagger_rounds):
        choose = _acting(NumpyAtomNet(net))
        new, solved, wrong = 0, 0, 0
        for _ in range(cfg.dagger_episodes):
            task = _draw_task(cfg, rng, cfg.dagger_min_blocks)
            states = _episode_states(cfg, task, rng, choose)
            solved += is_goal(task, states[-1])
            for s in states:
                ex = label(cfg, model, task, s, jit())
                data.append(ex)
                new += 1
                if cfg.mistake_copies and not is_goal(task, s):
                    acts = [a for a in applicable_actions(s) if a.op != Op.DONE]
                    if not ex.pos[acts.index(choose(task, s))]:
                        data += [ex] * cfg.mistake_copies
                        wrong += 1
        log(f"dagger {r + 1}: {new} states, {wrong} wrong, solved {solved}/{cfg.dagger_episodes}")
        fit = _fit(net, data, cfg.steps // 2, cfg, rng, log)
        more = {"mistakes": wrong} if cfg.mistake_copies else {}
        phases.append(
            {"dagger_states": new, "solved": solved, "decisions": len(data), **more, **fit}
        )
    record = {
        "commit": commit,
        "phases": phases,
        "train_seconds": round(time.time() - t0, 1),
        "cpu_seconds": round(time.process_time() - c0, 1),
    }
    return net, record


# --- the model directory -------------------------------------------------------------------------
def _commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10, check=False
        )
        return out.stdout.strip() or "unknown"
    except OSError:
        return "unknown"


_TIMINGS = ("train_seconds", "cpu_seconds")


def save(out: Path | str, net: AtomNet, cfg: StackTrainConfig, record: dict) -> None:
    """``weights.safetensors`` (the JSON config in its header) and ``config.json`` (the
    header again, with the run's timings)."""
    out = Path(out)
    tensors = {k: v.detach().contiguous() for k, v in net.state_dict().items()}
    for k, v in tensors.items():
        if not bool(torch.isfinite(v).all()):
            raise NeuroplannerError(f"refusing to save {out}: tensor {k} holds NaN or inf")
    meta = {
        "format": FORMAT,
        "family": "blocksworld",
        "task": "blocksworld",
        "design": net.cfg.design,
        "model": net.cfg.to_dict(),
        "train": {**asdict(cfg), "p_fail": list(cfg.p_fail)},
        "provenance": {
            "seed": cfg.seed,
            "data": "generated: world.stacking.generate.random_task and tower_task, expert "
            "labels (ties: every expert-equivalent action), DAgger",
            "commit": record.get("commit") or _commit(),
            "python": platform.python_version(),
            "torch": torch.__version__,
        },
        "record": {k: v for k, v in record.items() if k not in _TIMINGS},
    }
    # the header holds no timings: the same seed at the same commit writes the same bytes;
    # weights and config appear together or not at all (a kill leaves a temp dir, no model)
    with atomic_dir(out) as tmp_dir:
        with atomic_path(tmp_dir / WEIGHTS) as tmp:
            head = {"neuroplanner": json.dumps(meta, sort_keys=True)}
            save_file(tensors, str(tmp), metadata=head)
        write_json(tmp_dir / CONFIG, {**meta, "record": record})


def load(path: Path | str) -> tuple[AtomNet, dict]:
    """A saved blocksworld network and its config, read from the safetensors header (the
    ``config.json`` beside it is a copy for people); one clear error for anything else: no
    model there, another format, tensors missing or of the wrong shape, or not finite."""
    path = Path(path)
    file = path / WEIGHTS if path.is_dir() else path
    if not file.is_file():
        raise NeuroplannerError(f"{path} holds no blocksworld model ({WEIGHTS})")
    try:
        with safe_open(str(file), framework="pt") as f:
            raw = (f.metadata() or {}).get("neuroplanner")
        meta = json.loads(raw) if raw is not None else None
    except (SafetensorError, OSError, ValueError) as e:
        raise NeuroplannerError(f"{file} is not a readable blocksworld model: {e}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise NeuroplannerError(f"{file} is not a blocksworld model (its header is no {FORMAT})")
    net = AtomNet(AtomConfig.from_dict(meta.get("model", {})))
    want = net.state_dict()
    with safe_open(str(file), framework="pt") as f:
        have = {k: tuple(f.get_slice(k).get_shape()) for k in f.keys()}  # noqa: SIM118
    if set(have) != set(want):
        raise NeuroplannerError(
            f"{file} does not fit its config: tensors {sorted(set(have) ^ set(want))[:3]}"
        )
    for k, v in want.items():
        if have[k] != tuple(v.shape):
            raise NeuroplannerError(
                f"{file}: tensor {k} has shape {have[k]}, its config says {tuple(v.shape)}"
            )
    tensors = load_file(str(file))
    for k, t in tensors.items():
        if not bool(torch.isfinite(t.float()).all()):
            raise NeuroplannerError(f"{file}: tensor {k} holds NaN or inf values")
    net.load_state_dict({k: t.float() for k, t in tensors.items()}, strict=True)
    net.eval()
    return net, meta


def train_to(out: Path | str, cfg: StackTrainConfig) -> dict:
    """Train ``cfg`` and save it in the new directory ``out``, under the output lock (a second
    command writing ``out`` meanwhile is refused; a model is never overwritten); the record."""
    out = check_out_dir(out)
    with output_lock(out, "--out"):
        clean_temp_dirs(out, (WEIGHTS, CONFIG))  # what a killed train left
        if out.exists() and any(out.iterdir()):
            raise NeuroplannerError(f"--out {out} is not empty: a model is never overwritten")
        net, record = train(cfg)
        save(out, net, cfg, record)
    return record
