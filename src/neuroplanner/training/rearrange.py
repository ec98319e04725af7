"""Train a rearrangement planner on expert decisions from far more than expert trajectories.

Data (all at N <= 4, G = 10, failures p <= 0.2, no disturbances): random legal states (hand
empty and holding, cubes on goals, the buffer taken), every state of expert episodes with
failures, then DAgger: the learner's own greedy rollouts with failures, each visited state
labelled with the set of optimal actions. Same seed, same weights: every draw flows from the
seed, torch runs on one thread, and batches are drawn from a seeded generator.

``python -m neuroplanner.training.rearrange --out models/rearrange`` rebuilds the shipped model.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from neuroplanner.data.rearrange import (
    N_EXTRA,
    Example,
    Spec,
    action_of,
    advance,
    collate,
    cyclic_task,
    example,
    flat_rows,
    output_index,
    pack,
    random_state,
    spec_of,
    structured_state,
)
from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import (
    atomic_dir,
    atomic_path,
    check_out_dir,
    check_regular,
    clean_temp_dirs,
    output_lock,
    read_json,
    write_json,
)
from neuroplanner.limits import check_params
from neuroplanner.networks.flat import FlatConfig, FlatNet
from neuroplanner.networks.relational import RearrangeNet, RelConfig, first_best
from neuroplanner.networks.relational_continuous import ContConfig, ContinuousNet
from neuroplanner.training.checkpoint import shipped
from neuroplanner.training.rearrange_config import RearrangeConfig
from neuroplanner.world.domain import Action, Domain, Primitive, State, Task
from neuroplanner.world.rearrange import (
    Disturbance,
    expert_action,
    random_task,
    solved,
    step_budget,
)

WEIGHTS, CONFIG = "weights.safetensors", "config.json"
Net = RearrangeNet | FlatNet | ContinuousNet
TrainConfig = RearrangeConfig  # the name this module has always used
Policy = Callable[[Sequence[Task], Sequence[Spec], Sequence[State]], list[Action]]
"""A batched decision rule: rows of (task, spec, state) -> one action each."""
E = TypeVar("E")  # a labelled decision of either domain (Example, CExample)


def make_net(cfg: TrainConfig) -> Net:
    if cfg.design == "continuous":
        return ContinuousNet(ContConfig(hidden=cfg.hidden))
    if cfg.design == "flat":
        return FlatNet(FlatConfig(n_cubes=cfg.cubes[0], grid=cfg.grid, units=cfg.hidden))
    return RearrangeNet(RelConfig(design=cfg.design, hidden=cfg.hidden))


# --- deciding ----------------------------------------------------------------------------------
def decide(net: Net, specs: Sequence[Spec], states: Sequence[State]) -> list[Action]:
    """Greedy actions of ``net`` for a batch of (spec, state) rows of any cube counts."""
    if not specs:
        return []
    with torch.no_grad():
        if isinstance(net, FlatNet):
            return _decide_flat(net, specs, states)
        if isinstance(net, ContinuousNet):
            from neuroplanner.training.rearrange_continuous import decide as decide_continuous

            return decide_continuous(net, specs, states)
        n = max(s.n_cubes for s in specs)
        x = {k: torch.from_numpy(v) for k, v in pack(specs, states, n).items()}
        logits, _ = net(x)
        best = first_best(logits.numpy()).tolist()
    return [action_of(s, output_index(n, s.n_cubes, b)) for s, b in zip(specs, best, strict=True)]


def _decide_flat(net: FlatNet, specs: Sequence[Spec], states: Sequence[State]) -> list[Action]:
    cfg = net.cfg
    x = torch.from_numpy(flat_rows(specs, states, cfg.n_cubes, cfg.grid))
    (cls, ax, ay), _ = net({"flat": x})
    out: list[Action] = []
    picks = zip(
        cls.argmax(-1).tolist(), ax.argmax(-1).tolist(), ay.argmax(-1).tolist(), strict=True
    )
    for c, gx, gy in picks:
        if c < cfg.n_cubes:
            out.append(Action(Primitive.PICK, cube=c))
        elif c == cfg.n_cubes:
            out.append(Action(Primitive.DONE))
        else:
            out.append(Action(Primitive.PLACE, target=(float(gx), float(gy))))
    return out


def policy_of(net: Net) -> Policy:
    """The network's greedy decisions (it needs the task only through the spec)."""
    return lambda tasks, specs, states: decide(net, specs, states)


def expert_policy(domain: Domain) -> Policy:
    """The optimal expert as a :data:`Policy`."""

    def run(tasks: Sequence[Task], specs: Sequence[Spec], states: Sequence[State]) -> list[Action]:
        return [expert_action(domain, t, s) for t, s in zip(tasks, states, strict=True)]

    return run


# --- closed loop -------------------------------------------------------------------------------
@dataclass
class Episode:
    """One closed-loop episode: whether it ended with Done on a solved table, its primitives."""

    task: Task
    success: bool = False
    steps: int = 0
    ended: bool = False
    states: list[State] = field(default_factory=list)


def rollout(
    domain: Domain,
    policy: Policy,
    tasks: Sequence[Task],
    p: float | Sequence[float],
    rngs: Sequence[np.random.Generator],
    q: float = 0.0,
    budget: int | None = None,
    keep_states: bool = False,
) -> list[Episode]:
    """Run every task in lockstep until Done, an inapplicable action or the step budget
    (default ``20 N + 100``). Episode ``i`` draws its failures and disturbances from
    ``rngs[i]`` only, so two policies that act alike see the same draws; ``p`` is one failure
    probability or one per task."""
    disturb = Disturbance(q)
    eps = [Episode(t) for t in tasks]
    specs = [spec_of(domain, t) for t in tasks]
    states = [t.initial_state for t in tasks]
    limits = [budget if budget is not None else step_budget(t.n_cubes) for t in tasks]
    ps = [float(p)] * len(tasks) if isinstance(p, float | int) else [float(v) for v in p]
    live = list(range(len(tasks)))
    while live:
        acts = policy([tasks[i] for i in live], [specs[i] for i in live], [states[i] for i in live])
        still: list[int] = []
        for i, a in zip(live, acts, strict=True):
            ep = eps[i]
            if keep_states:
                ep.states.append(states[i])
            if a.kind is Primitive.DONE:
                ep.success, ep.ended = solved(domain, tasks[i], states[i]), True
                continue
            nxt = advance(domain, states[i], a, ps[i], rngs[i])
            ep.steps += 1
            if nxt is None or ep.steps >= limits[i]:
                ep.ended = nxt is None
                continue
            states[i] = disturb.apply(domain, nxt, rngs[i])
            still.append(i)
        live = still
    return eps


# --- data --------------------------------------------------------------------------------------
def _tasks(cfg: TrainConfig, domain: Domain, rng: np.random.Generator, k: int) -> list[Task]:
    """Half uniform random tasks, half with goals on other cubes' starts (cycles from the start)."""
    make = (random_task, cyclic_task)
    return [make[i % 2](domain, int(rng.choice(cfg.cubes)), rng) for i in range(k)]


def initial_data(cfg: TrainConfig, domain: Domain, rng: np.random.Generator) -> list[Example]:
    """Random legal states (half uniform, half built from chains and cycles) plus every state
    of expert episodes with failures p <= p_max."""
    data = []
    draw = (random_state, structured_state)
    for k, task in enumerate(_tasks(cfg, domain, rng, cfg.random_states)):
        data.append(example(domain, task, draw[k % 2](domain, task, rng)))
    tasks = _tasks(cfg, domain, rng, cfg.expert_episodes)
    data += _visited(cfg, domain, expert_policy(domain), tasks, rng)
    return data


def _visited(
    cfg: TrainConfig, domain: Domain, policy: Policy, tasks: list[Task], rng: np.random.Generator
) -> list[Example]:
    """Every state ``policy`` visits on ``tasks`` with failures p ~ U[0, p_max], labelled."""
    return [example(domain, t, s) for t, s in visited(cfg, domain, policy, tasks, rng)]


def visited(
    cfg: TrainConfig, domain: Domain, policy: Policy, tasks: list[Task], rng: np.random.Generator
) -> list[tuple[Task, State]]:
    """Every (task, state) ``policy`` visits on ``tasks`` with failures p ~ U[0, p_max], in
    order: both domains' DAgger data, each labelling the states its own way afterwards."""
    p = rng.uniform(0.0, cfg.p_max, size=len(tasks))
    rngs = [np.random.default_rng(int(s)) for s in rng.integers(0, 2**63 - 1, size=len(tasks))]
    eps = rollout(domain, policy, tasks, p.tolist(), rngs, keep_states=True)
    return [(ep.task, s) for ep in eps for s in ep.states]


def tensors_of(cfg: TrainConfig, domain: Domain, data: Sequence[Example]) -> dict:
    """The whole dataset as torch tensors in the layout the design trains on."""
    if cfg.design != "flat":
        return {k: torch.from_numpy(v) for k, v in collate(domain, data).items()}
    n = cfg.cubes[0]
    specs = [spec_of(domain, e.task) for e in data]
    flat = flat_rows(specs, [e.state for e in data], n, cfg.grid)
    cls = np.zeros((len(data), n + 2), dtype=bool)
    cell = np.zeros((len(data), 2), dtype=np.int64)
    for b, e in enumerate(data):
        cls[b, : n + 1] = e.label[: n + 1]
        cls[b, n + 1] = e.label[n + 1 :].any()
        if e.state.held is not None:
            t = expert_action(domain, e.task, e.state).target
            assert t is not None
            cell[b] = (int(t[0]), int(t[1]))
    return {
        "flat": torch.from_numpy(flat),
        "cls_label": torch.from_numpy(cls),
        "cell": torch.from_numpy(cell),
        "is_place": torch.from_numpy(cls[:, n + 1].copy()),
    }


# --- training ----------------------------------------------------------------------------------
def fit(
    net: Net,
    data: dict,
    cfg: TrainConfig,
    steps: int,
    gen: torch.Generator,
    opt: torch.optim.Optimizer,
) -> float:
    """``steps`` Adam steps on random minibatches of ``data``; the last loss."""
    size = len(next(iter(data.values())))
    loss_v = float("nan")
    net.train()
    for _ in range(steps):
        idx = torch.randint(0, size, (cfg.batch,), generator=gen)
        batch = {k: v[idx] for k, v in data.items()}
        _, loss = net(batch)
        assert loss is not None
        opt.zero_grad()
        loss.backward()
        opt.step()
        loss_v = float(loss.detach())
    net.eval()
    return loss_v


def train(
    cfg: TrainConfig,
    log: Callable[[str], None] = print,
    data: Sequence[Example] | None = None,
) -> tuple[Net, dict]:
    """Train one design from scratch; the net and a record of what was done. ``data`` (from
    :func:`load_decisions`) replaces the initial decisions drawn from the seed."""
    if cfg.design == "continuous":  # the continuous domain's own data and labels
        from neuroplanner.training.rearrange_continuous import train as train_continuous

        return train_continuous(cfg, log, data)
    domain = Domain(cfg.grid)

    def initial(rng: np.random.Generator) -> list[Example]:
        return initial_data(cfg, domain, rng) if data is None else list(data)

    def dagger_round(net: Net, rng: np.random.Generator) -> list[Example]:
        tasks = _tasks(cfg, domain, rng, cfg.dagger_episodes)
        return _visited(cfg, domain, policy_of(net), tasks, rng)

    return dagger(cfg, log, initial, dagger_round, lambda ex: tensors_of(cfg, domain, ex))


def dagger(
    cfg: TrainConfig,
    log: Callable[[str], None],
    initial: Callable[[np.random.Generator], list[E]],
    dagger_round: Callable[[Net, np.random.Generator], list[E]],
    tensors: Callable[[Sequence[E]], dict],
    record: dict | None = None,
) -> tuple[Net, dict]:
    """The recipe both domains train by, in one place so that they cannot drift apart: seed
    torch, numpy and the batch generator from ``cfg.seed``, fit on the ``initial`` decisions,
    then ``cfg.dagger_rounds`` times add the labelled states of a ``dagger_round`` of the
    learner's own episodes and fit on everything. ``record`` opens the training record."""
    torch.set_num_threads(1)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    t0, c0 = time.perf_counter(), time.process_time()
    net = make_net(cfg)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    examples = initial(rng)
    log(f"data: {len(examples)} decisions ({time.perf_counter() - t0:.1f} s)")
    rec: dict = {"phases": [], **(record or {})}
    loss = fit(net, tensors(examples), cfg, cfg.steps, gen, opt)
    rec["phases"].append({"decisions": len(examples), "loss": loss})
    log(f"phase 0: loss {loss:.4f} ({time.perf_counter() - t0:.1f} s)")
    for r in range(cfg.dagger_rounds):
        new = dagger_round(net, rng)
        examples += new
        loss = fit(net, tensors(examples), cfg, cfg.steps, gen, opt)
        rec["phases"].append({"dagger_states": len(new), "decisions": len(examples), "loss": loss})
        log(
            f"dagger {r + 1}: +{len(new)} states, loss {loss:.4f} "
            f"({time.perf_counter() - t0:.1f} s)"
        )
    rec["train_seconds"] = round(time.perf_counter() - t0, 1)
    rec["cpu_seconds"] = round(time.process_time() - c0, 1)  # wall time varies with load
    return net, rec


# --- checkpoints -------------------------------------------------------------------------------
def save(out: Path, net: Net, cfg: TrainConfig, record: dict) -> None:
    """``weights.safetensors`` and ``config.json`` (model, training config with the seed)."""
    tensors = {k: v.detach().contiguous() for k, v in net.state_dict().items()}
    meta = {
        "format": "neuroplanner-rearrange-1",
        "model": net.cfg.to_dict(),
        "train": {**asdict(cfg), "cubes": list(cfg.cubes)},
        "record": record,
    }
    with atomic_dir(out) as tmp:  # weights and config appear together or not at all
        with atomic_path(tmp / WEIGHTS) as part:
            save_file(tensors, str(part))
        write_json(tmp / CONFIG, meta)


def load(path: Path | str) -> tuple[Net, dict]:
    """A saved planner network and its config; a clear error for anything else. A bare name
    that is no path here (``rearrange``) means the model shipped inside the package."""
    path = Path(path)
    if not path.exists() and len(path.parts) == 1 and shipped(path.name).is_dir():
        path = shipped(path.name)
    if not (path / WEIGHTS).exists() or not (path / CONFIG).exists():
        raise NeuroplannerError(
            f"{path} holds no rearrangement model ({WEIGHTS} + {CONFIG}): train one with "
            "`python -m neuroplanner.training.rearrange --out DIR`"
        )
    meta = json.loads((path / CONFIG).read_text())
    if meta.get("format") != "neuroplanner-rearrange-1":
        raise NeuroplannerError(f"{path / CONFIG} is not a rearrangement model config")
    m = dict(meta["model"])
    design = m.pop("design")
    net: Net
    if design == "continuous":
        net = ContinuousNet(ContConfig(design, **m))
    elif design == "flat":
        net = FlatNet(FlatConfig(**m))
    else:
        net = RearrangeNet(RelConfig(design, **m))
    net.load_state_dict(load_file(str(path / WEIGHTS)), strict=True)
    net.eval()
    return net, meta


def train_to(
    out: Path | str,
    cfg: TrainConfig,
    log: Callable[[str], None] = print,
    data: Path | str | None = None,
) -> dict:
    """``neuroplanner train --task rearrange``: train ``cfg`` and save it in the new directory
    ``out`` (refused when it exists with files in it: a model is never overwritten); the
    training record. The output lock keeps a second command from writing ``out`` meanwhile.
    With ``data`` (a decision dataset) the initial decisions are read, and the dataset's cube
    counts, grid and p_max replace those of ``cfg``."""
    out = check_out_dir(out)
    examples = None
    if data is not None:
        examples, meta = load_decisions(data)
        g = meta["config"]
        cfg = replace(cfg, cubes=tuple(g["cubes"]), grid=g["grid"], p_max=g["p_max"])
    check_params(lambda: make_net(cfg), "--hidden")
    with output_lock(out, "--out"):
        clean_temp_dirs(out, (WEIGHTS, CONFIG))  # what a killed train left
        _refuse_files(out)
        net, record = train(cfg, log, examples)
        if data is not None:
            record["data"] = str(data)
        save(out, net, cfg, record)
    return record


# --- the decision dataset ------------------------------------------------------------------------
DATA, DATA_META, DATA_FORMAT = "decisions.safetensors", "meta.json", "neuroplanner-decisions-1"


def generate_to(out: Path | str, cfg: TrainConfig) -> int:
    """``neuroplanner generate --task rearrange``: :func:`initial_data` of ``cfg`` written to
    the new directory ``out`` (``decisions.safetensors``, then ``meta.json`` with the config:
    a directory without ``meta.json`` is no dataset); the number of decisions."""
    out = check_out_dir(out)
    with output_lock(out, "--out"):
        clean_temp_dirs(out, (DATA, DATA_META))  # what a killed generate left
        _refuse_files(out)
        rng = np.random.default_rng(cfg.seed)
        domain = Domain(cfg.grid)
        examples = initial_data(cfg, domain, rng)
        arrays = _decision_arrays(examples)
        with atomic_dir(out) as tmp:  # whole or nothing: no half dataset, no empty folder
            with atomic_path(tmp / DATA) as part:
                save_file(arrays, str(part))
            gen = {k: v for k, v in asdict(cfg).items() if k in _DATA_KEYS}
            write_json(
                tmp / DATA_META,
                {"format": DATA_FORMAT, "decisions": len(examples), "config": gen},
            )
    return len(examples)


_DATA_KEYS = ("seed", "cubes", "grid", "p_max", "random_states", "expert_episodes")


def _refuse_files(out: Path) -> None:
    if out.is_dir() and any(out.iterdir()):
        raise NeuroplannerError(
            f"--out {out} already holds files: choose a new directory (nothing is overwritten)"
        )


def _decision_arrays(examples: Sequence[Example]) -> dict[str, torch.Tensor]:
    """Tasks, states and label masks padded to the largest N (NaN: held or padding)."""
    b, n = len(examples), max(e.task.n_cubes for e in examples)
    width = max(len(e.label) for e in examples)
    start = np.full((b, n, 2), np.nan, np.float32)
    goal = np.full((b, n, 2), np.nan, np.float32)
    pos = np.full((b, n, 2), np.nan, np.float32)
    temp = np.zeros((b, 2), np.float32)
    held = np.full(b, -1, np.int64)
    cubes = np.zeros(b, np.int64)
    label = np.zeros((b, width), np.bool_)
    for i, e in enumerate(examples):
        k = e.task.n_cubes
        cubes[i] = k
        start[i, :k], goal[i, :k] = e.task.start, e.task.goal
        temp[i] = e.task.temp
        for c, p in enumerate(e.state.positions):
            if p is not None:
                pos[i, c] = p
        held[i] = -1 if e.state.held is None else e.state.held
        label[i, : len(e.label)] = e.label
    arrays: dict[str, np.ndarray] = {"start": start, "goal": goal, "pos": pos, "temp": temp}
    arrays |= {"held": held, "cubes": cubes, "label": label}
    return {k: torch.from_numpy(v) for k, v in arrays.items()}


def _points(row: np.ndarray, k: int) -> tuple[tuple[float, float], ...]:
    return tuple((float(x), float(y)) for x, y in row[:k])


def load_decisions(path: Path | str) -> tuple[list[Example], dict]:
    """The examples of a decision dataset and its generating config; the labels are the
    stored ones (safetensors only: nothing is unpickled)."""
    path = Path(path)
    if not (path / DATA_META).is_file() or not (path / DATA).is_file():
        raise NeuroplannerError(
            f"{path} holds no decision dataset ({DATA} + {DATA_META}): write one with "
            "`neuroplanner generate --task rearrange --out DIR`"
        )
    meta = read_json(path / DATA_META, "decision dataset")
    if not isinstance(meta, dict) or meta.get("format") != DATA_FORMAT:
        raise NeuroplannerError(f"{path / DATA_META} is not a rearrangement decision dataset")
    g = meta.get("config")
    if not (isinstance(g, dict) and set(_DATA_KEYS) <= set(g)):
        raise NeuroplannerError(f"{path / DATA_META} lacks its config: corrupt")
    try:
        kw: dict[str, Any] = {k: tuple(v) if k == "cubes" else v for k, v in g.items()}
        RearrangeConfig(**kw)
    except (TypeError, ValueError) as e:
        raise NeuroplannerError(f"{path / DATA_META} holds a broken config: {e}") from None
    try:
        a = {k: v.numpy() for k, v in load_file(str(check_regular(path / DATA))).items()}
        return _decisions(a, meta), meta
    except (SafetensorError, KeyError, IndexError, ValueError, TypeError) as e:
        raise NeuroplannerError(f"{path / DATA} is corrupt: {e}") from None


def _decisions(a: dict[str, np.ndarray], meta: dict) -> list[Example]:
    out = []
    for i in range(len(a["cubes"])):
        k = int(a["cubes"][i])
        task = Task(
            _points(a["start"][i], k),
            _points(a["goal"][i], k),
            (float(a["temp"][i, 0]), float(a["temp"][i, 1])),
        )
        h = int(a["held"][i])
        positions = tuple(None if c == h else p for c, p in enumerate(_points(a["pos"][i], k)))
        state = State(positions, None if h < 0 else h)
        out.append(Example(task, state, a["label"][i, : 2 * k + 1 + N_EXTRA].copy()))
    if len(out) != meta.get("decisions"):
        raise ValueError(f"it holds {len(out)} decisions, meta.json says otherwise")
    return out


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description="Train a rearrangement planner (N <= 4, G = 10).")
    ap.add_argument("--out", type=Path, required=True, help="directory for weights + config")
    ap.add_argument(
        "--design", default="relational", help="relational | deepset | flat | continuous"
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cubes", default="1,2,3,4", help="cube counts, comma separated")
    ap.add_argument("--hidden", type=int, default=32, help="width (flat: units per layer)")
    args = ap.parse_args(argv)
    cfg = TrainConfig(
        design=args.design,
        seed=args.seed,
        cubes=tuple(int(c) for c in args.cubes.split(",")),
        hidden=args.hidden,
    )
    record = train_to(args.out, cfg)
    print(f"saved {args.out} ({record['train_seconds']} s wall, {record['cpu_seconds']} s CPU)")


if __name__ == "__main__":
    main()
