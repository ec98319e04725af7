"""Train the two-arm policy by imitation of the expert, with DAgger rounds (issue 20).

Data: episodes of N <= 4 cubes on a 10x10 table, splits 0.5-0.7, failures and disturbances,
and episodes of N 3-4 on a 3x3 table from crowded-band starts (a cube to hand over, every free
band cell another cube's goal), first run by the expert, then (DAgger) by the policy being
trained; every tick visited is labelled with the expert's joint action, each arm's decision
taken in turn with the first arm's expert choice given to the second
(``world/twoarms/features.py``).

Run: ``neuroplanner train --task two-arms --out DIR`` (weights.safetensors + config.json).
"""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from safetensors.torch import save_file

from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import atomic_path, check_out_dir, write_json
from neuroplanner.networks.twoarms import TwoArmNet, TwoArmNetConfig, decide_joint
from neuroplanner.training.checkpoint import HEADER, checked_weights, locate, read_header
from neuroplanner.world.domain import Task
from neuroplanner.world.harness import run_episode
from neuroplanner.world.twoarms.env import TwoArmsEnv
from neuroplanner.world.twoarms.expert import expert_joint
from neuroplanner.world.twoarms.features import N_FEATURES, decision_order, equivalent, options
from neuroplanner.world.twoarms.rules import (
    JointAction,
    TwoArmDomain,
    TwoArmState,
    crowded_band_start,
)

WEIGHTS, CONFIG, FORMAT = "weights.safetensors", "config.json", "neuroplanner-twoarms-2"
OLD_FORMAT = "neuroplanner-twoarms-1"  # weights without a header, config.json beside them
TRAIN_SEED_BASE = 10_000_000  # episode seeds of training; evaluations use seeds below this


@dataclass(frozen=True)
class TwoArmTrainConfig:
    """Imitation of the two-arm expert."""

    episodes: int = 600
    """Episodes per data round."""
    dagger_rounds: int = 2
    """Rounds run by the policy being trained, labelled by the expert."""
    cubes: tuple[int, ...] = (1, 2, 3, 4)
    """N drawn uniformly per episode."""
    grid: int = 10
    """Table size."""
    splits: tuple[float, ...] = (0.5, 0.6, 0.7)
    """Reach split drawn per episode."""
    failures: tuple[float, ...] = (0.0, 0.2, 0.45)
    """Failure probabilities p, one drawn per episode."""
    disturb: float = 0.05
    """Disturbance probability q in every episode."""
    crowded: int = 200
    """Further episodes per round from a crowded-band start (``crowded_band_start``): an arm
    holds a cube to hand over and every free band cell is another cube's goal, the case a
    10x10 table at N <= 4 never shows (the band has free cells nobody wants)."""
    crowded_grid: int = 3
    """Their table (split 0.5: a band of 3 cells)."""
    crowded_cubes: tuple[int, ...] = (3, 4)
    """Their N, drawn uniformly per episode."""
    epochs: int = 8
    """Passes over all data after each round."""
    batch: int = 256
    """Decisions per step."""
    lr: float = 3e-3
    """Adam learning rate."""
    hidden: int = 64
    """The scorer's width."""
    seed: int = 0
    """Every random draw (episodes, init, order)."""


Decision = tuple[np.ndarray, np.ndarray]  # option bits (M, F), acceptable options (M,)


def label_tick(dom: TwoArmDomain, task: object, state: TwoArmState) -> list[Decision]:
    """Both arms' decisions at ``state`` with the expert's labels (arms with one option
    only are left out)."""
    joint = expert_joint(dom, task, state)  # type: ignore[arg-type]
    out: list[Decision] = []
    first = None
    for arm in decision_order(state):
        opts = options(dom, task, state, arm, first)  # type: ignore[arg-type]
        if joint[arm] not in opts.actions:
            raise AssertionError(f"the expert's {joint[arm]} is not among the options")
        if len(opts.actions) > 1:
            out.append((opts.features, equivalent(opts, joint[arm])))
        first = joint[arm]
    return out


def collect(cfg: TwoArmTrainConfig, rnd: int, net: TwoArmNet | None) -> list[Decision]:
    """One round's decisions: episodes run by the expert (``net`` None) or by ``net`` through
    the harness's scalar loop, every tick labelled by the expert before it is acted on."""
    rng = np.random.default_rng([cfg.seed, rnd])
    data: list[Decision] = []
    for i in range(cfg.episodes):
        n = int(rng.choice(cfg.cubes))
        split = float(rng.choice(cfg.splits))
        p = float(rng.choice(cfg.failures))
        env = TwoArmsEnv(cubes=n, grid=cfg.grid, split=split, p=p, q=cfg.disturb)
        labeller = _Labelling(env.domain, net, data)
        seed = TRAIN_SEED_BASE + cfg.seed * 100_000 + rnd * 10_000 + i
        run_episode(_FromTheFirstTick(env), labeller, seed, view=_state)
    crowd = np.random.default_rng([cfg.seed, rnd, 1])  # its own stream: the above stay as they were
    for i in range(cfg.crowded):
        n = int(crowd.choice(cfg.crowded_cubes))
        p = float(crowd.choice(cfg.failures))
        env = TwoArmsEnv(cubes=n, grid=cfg.crowded_grid, split=0.5, p=p, q=cfg.disturb)
        task, start = crowded_band_start(env.domain, n, crowd)
        labeller = _Labelling(env.domain, net, data)
        seed = TRAIN_SEED_BASE + cfg.seed * 100_000 + rnd * 10_000 + cfg.episodes + i
        opts = {"state": start}
        run_episode(_FromTheFirstTick(env), labeller, seed, task=task, options=opts, view=_state)
    return data


class _FromTheFirstTick(gym.Wrapper[Any, Any, Any, Any]):
    """The env with its reset's ``is_success`` withheld, so an episode on a table solved from
    the start runs too (the harness would end it at once): the recipe's episodes always ran
    their first tick, whose wait a disturbance may turn into a longer episode."""

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        return obs, {k: v for k, v in info.items() if k != "is_success"}


@dataclass
class _Labelling:
    """The expert's (or ``net``'s) joint action at each tick, the expert's labels of it
    appended to ``data`` first: DAgger's labeller as a policy of the one contract."""

    domain: TwoArmDomain
    net: TwoArmNet | None
    data: list[Decision]
    name: str = "labelling"
    task: Task | None = None

    def reset(self, task: Task) -> None:
        self.task = task

    def act(self, state: TwoArmState) -> JointAction:
        assert self.task is not None, "call reset(task) first"
        dom, task = self.domain, self.task
        self.data += label_tick(dom, task, state)
        if self.net is None:
            return expert_joint(dom, task, state)
        return decide_joint(self.net, dom, task, state)


def _state(env: gym.Env, obs: Any, info: Any) -> TwoArmState:
    """What the labeller decides from: the world's state."""
    return env.unwrapped.state  # type: ignore[attr-defined]


def _batches(
    data: list[Decision], size: int, rng: np.random.Generator
) -> Iterator[tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
    order = rng.permutation(len(data))
    for s in range(0, len(order), size):
        rows = [data[j] for j in order[s : s + size]]
        m = max(len(r[1]) for r in rows)
        f = rows[0][0].shape[1]
        x = np.zeros((len(rows), m, f), np.float32)
        mask = np.zeros((len(rows), m), bool)
        lab = np.zeros((len(rows), m), bool)
        for b, (feat, good) in enumerate(rows):
            x[b, : len(good)] = feat
            mask[b, : len(good)] = True
            lab[b, : len(good)] = good
        yield torch.from_numpy(x), torch.from_numpy(mask), torch.from_numpy(lab)


def accuracy(net: TwoArmNet, data: list[Decision]) -> float:
    """Share of decisions whose argmax is an acceptable option."""
    ok = 0
    with torch.no_grad():
        for x, mask, lab in _batches(data, 1024, np.random.default_rng(0)):
            logits, _ = net(x, mask)
            pick = logits.argmax(-1)
            ok += int(lab[torch.arange(len(pick)), pick].sum())
    return ok / max(1, len(data))


def train(cfg: TwoArmTrainConfig, log: bool = True) -> tuple[TwoArmNet, dict]:
    """Expert data, then DAgger rounds; returns the net and a training record."""
    if cfg.episodes + cfg.crowded > 10_000:
        raise NeuroplannerError(
            f"episodes + crowded = {cfg.episodes + cfg.crowded} per round: at most 10,000 "
            "(each round's episode seeds are a block of 10,000)"
        )
    if cfg.crowded:  # a table and N with no crowded-band state are refused now, not in round 0
        for n in cfg.crowded_cubes:
            dom = TwoArmsEnv(cubes=n, grid=cfg.crowded_grid, split=0.5).domain
            crowded_band_start(dom, n, np.random.default_rng(cfg.seed))
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    net = TwoArmNet(TwoArmNetConfig(hidden=cfg.hidden))
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    data: list[Decision] = []
    record: dict = {"rounds": []}
    t0 = time.perf_counter()
    for rnd in range(1 + cfg.dagger_rounds):
        new = collect(cfg, rnd, None if rnd == 0 else net)
        acc_new = accuracy(net, new) if rnd else None
        data += new
        for _ in range(cfg.epochs):
            for x, mask, lab in _batches(data, cfg.batch, rng):
                _, loss = net(x, mask, lab)
                assert loss is not None
                opt.zero_grad()
                loss.backward()
                opt.step()
        row = {
            "round": rnd,
            "decisions": len(data),
            "new_accuracy_before": acc_new,
            "train_accuracy": round(accuracy(net, data), 5),
            "wall_s": round(time.perf_counter() - t0, 1),
        }
        record["rounds"].append(row)
        if log:
            print(json.dumps(row), flush=True)
    return net, record


def save(out: Path, net: TwoArmNet, cfg: TwoArmTrainConfig, record: dict) -> None:
    """``weights.safetensors`` in the one checkpoint format (its header names the family,
    design, model and training configs and provenance; nothing from the clock, so the same
    seed writes the same bytes) and ``config.json`` (the header again, with the record)."""
    out.mkdir(parents=True, exist_ok=True)
    tensors = {k: v.detach().contiguous() for k, v in net.state_dict().items()}
    meta = {
        "format": FORMAT,
        "family": "two-arms",
        "task": "two-arms",
        "design": "scorer",
        "model": net.cfg.to_dict(),
        "train": json.loads(json.dumps(asdict(cfg))),  # tuples as lists, as read back
        "provenance": {
            "seed": cfg.seed,
            "data": "generated: expert episodes of world.twoarms, then DAgger rounds of the "
            "policy being trained, labelled by the expert",
            "python": platform.python_version(),
            "torch": torch.__version__,
        },
    }
    with atomic_path(out / WEIGHTS) as tmp:
        save_file(tensors, str(tmp), metadata={HEADER: json.dumps(meta, sort_keys=True)})
    write_json(out / CONFIG, {**meta, "record": record})


def load(path: Path | str) -> tuple[TwoArmNet, dict]:
    """A saved two-arm policy network and its header, each tensor read through
    :func:`~neuroplanner.training.checkpoint.checked_weights` (names and shapes against the
    header's config, finite in float32). A model of format 1 (weights without a header, its
    ``config.json`` beside) still loads. A bare name (``two-arms``) is the shipped model."""
    path = locate(path)
    file = path / WEIGHTS if path.is_dir() else path
    if not file.is_file():
        raise NeuroplannerError(
            f"{path} holds no two-arm model ({WEIGHTS}): train one with "
            "`neuroplanner train --task two-arms --out DIR`"
        )
    meta = read_header(file)
    if meta is None:  # format 1: the config beside the weights
        try:
            meta = json.loads((file.parent / CONFIG).read_text())
        except (OSError, ValueError, RecursionError) as e:
            raise NeuroplannerError(f"{file} has no header and no readable {CONFIG}: {e}") from None
        if not isinstance(meta, dict) or meta.get("format") != OLD_FORMAT:
            raise NeuroplannerError(f"{file.parent / CONFIG} is not a two-arm model config")
    elif meta.get("format") != FORMAT:
        raise NeuroplannerError(f"{file} is not a two-arm model (its header is no {FORMAT})")
    if not isinstance(meta.get("train"), dict):
        raise NeuroplannerError(f"{file}: the header's train config is no JSON object")
    cfg = _net_config(file, meta.get("model"))
    with torch.device("meta"):
        want = TwoArmNet(cfg).state_dict()
    net = TwoArmNet(cfg)
    net.load_state_dict(checked_weights(file, want))
    net.eval()
    return net, meta


def _net_config(file: Path, model: object) -> TwoArmNetConfig:
    """The header's network config, every field checked before a tensor is built."""
    names = {f.name for f in fields(TwoArmNetConfig)}
    if not isinstance(model, dict) or set(model) - names:
        raise NeuroplannerError(
            f"{file}: the header's model is no two-arm scorer config (fields {sorted(names)})"
        )
    for k, v in model.items():
        if not isinstance(v, int) or isinstance(v, bool) or not 1 <= v <= 1 << 16:
            raise NeuroplannerError(f"{file}: the header's model.{k} = {v!r} is no size")
    cfg = TwoArmNetConfig(**model)
    if cfg.features != N_FEATURES:
        raise NeuroplannerError(
            f"{file}: the model scores {cfg.features} option bits, this feature set has "
            f"{N_FEATURES}"
        )
    return cfg


def train_to(out: Path | str, cfg: TwoArmTrainConfig) -> dict:
    """Train ``cfg`` and save it in ``out`` (``weights.safetensors`` + ``config.json``); the
    record. ``out`` is checked before the minutes of training, not after: a file, or a folder
    holding another config, is refused."""
    out = check_out_dir(out)
    meta = out / CONFIG
    if meta.exists() and json.loads(meta.read_text()).get("format") not in (FORMAT, OLD_FORMAT):
        raise NeuroplannerError(f"{meta} is not a two-arm model's: choose another --out")
    torch.set_num_threads(1)
    net, record = train(cfg)
    save(out, net, cfg, record)
    return record
