"""Train a rearrangement planner on expert decisions from far more than expert trajectories.

Data (all at N <= 4, G = 10, failures p <= 0.2, no disturbances): random legal states (hand
empty and holding, cubes on goals, the buffer taken), every state of expert episodes with
failures, then DAgger: the learner's own greedy rollouts with failures, each visited state
labelled with the set of optimal actions. Same seed, same weights: every draw flows from the
seed, torch runs on one thread, and batches are drawn from a seeded generator.

``neuroplanner train --task rearrange --seed 0 --out DIR`` (``make model-rearrange``) rebuilds the
shipped model.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import TypeVar

import numpy as np
import torch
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
from neuroplanner.io import atomic_path, check_out_dir, output_lock, write_json
from neuroplanner.networks.flat import FlatConfig, FlatNet
from neuroplanner.networks.relational import RearrangeNet, RelConfig, first_best
from neuroplanner.networks.relational_continuous import ContConfig, ContinuousNet
from neuroplanner.training.checkpoint import HEADER, checked_weights, locate, read_header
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
Rule = Callable[[Sequence[Task], Sequence[Spec], Sequence[State]], list[Action]]
"""A batched decision rule of the DAgger recipe: rows of (task, spec, state) -> one action
each. Not a policy of the one contract (:mod:`neuroplanner.online.policy`): it sees the task
with every row, as a labeller does."""
E = TypeVar("E")  # a labelled decision of either domain (Example, CExample)


NETS: dict[str, tuple[type, Callable[..., Net]]] = {
    "relational": (RelConfig, RearrangeNet),
    "deepset": (RelConfig, RearrangeNet),
    "flat": (FlatConfig, FlatNet),
    "continuous": (ContConfig, ContinuousNet),
}
"""The rearrangement designs: name -> (its config class, its network class). A design is one
line here (its config takes ``design`` unless it is the flat one)."""


def net_of(model: dict) -> Net:
    """The network a checkpoint header's ``model`` dict describes (its config checked)."""
    m = dict(model)
    design = m.pop("design", None)
    if design not in NETS:
        raise NeuroplannerError(f"unknown rearrangement design {design!r}: use one of {list(NETS)}")
    config, net = NETS[design]
    names = {f.name for f in fields(config)} - {"design"}
    bad = [k for k, v in m.items() if k not in names or type(v) is not int or not 1 <= v <= 4096]
    if bad:
        raise NeuroplannerError(
            f"the {design} model config {model} is malformed at {bad}: its sizes are integers "
            f"1..4096 named {sorted(names)}"
        )
    return net(config(**m) if design == "flat" else config(design, **m))


def make_net(cfg: RearrangeConfig) -> Net:
    if cfg.design == "flat":
        return net_of(
            {"design": "flat", "n_cubes": cfg.cubes[0], "grid": cfg.grid, "units": cfg.hidden}
        )
    return net_of({"design": cfg.design, "hidden": cfg.hidden})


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


def policy_of(net: Net) -> Rule:
    """The network's greedy decisions (it needs the task only through the spec)."""
    return lambda tasks, specs, states: decide(net, specs, states)


def expert_policy(domain: Domain) -> Rule:
    """The optimal expert as a :data:`Rule`."""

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
    policy: Rule,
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
def _tasks(cfg: RearrangeConfig, domain: Domain, rng: np.random.Generator, k: int) -> list[Task]:
    """Half uniform random tasks, half with goals on other cubes' starts (cycles from the start)."""
    make = (random_task, cyclic_task)
    return [make[i % 2](domain, int(rng.choice(cfg.cubes)), rng) for i in range(k)]


def initial_data(cfg: RearrangeConfig, domain: Domain, rng: np.random.Generator) -> list[Example]:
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
    cfg: RearrangeConfig, domain: Domain, policy: Rule, tasks: list[Task], rng: np.random.Generator
) -> list[Example]:
    """Every state ``policy`` visits on ``tasks`` with failures p ~ U[0, p_max], labelled."""
    return [example(domain, t, s) for t, s in visited(cfg, domain, policy, tasks, rng)]


def visited(
    cfg: RearrangeConfig, domain: Domain, policy: Rule, tasks: list[Task], rng: np.random.Generator
) -> list[tuple[Task, State]]:
    """Every (task, state) ``policy`` visits on ``tasks`` with failures p ~ U[0, p_max], in
    order: both domains' DAgger data, each labelling the states its own way afterwards."""
    p = rng.uniform(0.0, cfg.p_max, size=len(tasks))
    rngs = [np.random.default_rng(int(s)) for s in rng.integers(0, 2**63 - 1, size=len(tasks))]
    eps = rollout(domain, policy, tasks, p.tolist(), rngs, keep_states=True)
    return [(ep.task, s) for ep in eps for s in ep.states]


def tensors_of(cfg: RearrangeConfig, domain: Domain, data: Sequence[Example]) -> dict:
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
    cfg: RearrangeConfig,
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
    cfg: RearrangeConfig,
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
    cfg: RearrangeConfig,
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
FORMAT = "neuroplanner-rearrange-2"


def header(net: Net, cfg: RearrangeConfig, data: str | None = None) -> dict:
    """The checkpoint header (the one format: a JSON object in the safetensors file): the
    family, the design, the model and training configs (the seed among them) and where it came
    from. Nothing in it depends on the clock, so the same seed writes the same bytes."""
    return {
        "format": FORMAT,
        "family": "rearrange",
        "design": net.cfg.to_dict()["design"],
        "model": net.cfg.to_dict(),
        "train": {**asdict(cfg), "cubes": list(cfg.cubes)},
        "provenance": {"data": data, "recipe": "neuroplanner.training.rearrange"},
    }


def save(out: Path, net: Net, cfg: RearrangeConfig, record: dict) -> None:
    """``weights.safetensors`` with its header, then ``config.json`` (the header again, for a
    reader, and the training record with its timings)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    head = header(net, cfg, record.get("data"))
    tensors = {k: v.detach().contiguous() for k, v in net.state_dict().items()}
    with atomic_path(out / WEIGHTS) as tmp:
        save_file(tensors, str(tmp), metadata={HEADER: json.dumps(head)})
    write_json(out / CONFIG, {**head, "record": record})


def load(path: Path | str) -> tuple[Net, dict]:
    """A saved planner network and its header; one line for anything else. A bare name means
    the model shipped inside the package. The header inside ``weights.safetensors`` is the
    truth (``config.json`` beside it is a copy for a reader); a model of format 1 (no header,
    ``config.json`` only) is read from its ``config.json``. Every tensor is checked against
    the header's shapes and for finiteness in float32 before the network sees it."""
    path = given = Path(path)
    path = locate(path)
    if path.is_file() and path.name == WEIGHTS:
        path = path.parent
    if not (path / WEIGHTS).is_file():
        raise NeuroplannerError(
            f"{given} holds no rearrangement model ({WEIGHTS}): train one with "
            "`neuroplanner train --task rearrange --out DIR`"
        )
    meta = read_header(path / WEIGHTS)
    if meta is None:
        meta = _format1(path)
    if meta.get("format") != FORMAT or not isinstance(meta.get("model"), dict):
        raise NeuroplannerError(
            f"{path / WEIGHTS}: header format {meta.get('format')!r}, want {FORMAT}"
        )
    train = meta.get("train")
    grid = train.get("grid") if isinstance(train, dict) else None
    if type(grid) is not int or not 2 <= grid <= 4096:
        raise NeuroplannerError(f"{path / WEIGHTS}: the header's training grid is {grid!r}")
    with torch.device("meta"):
        want = net_of(meta["model"]).state_dict()
    net = net_of(meta["model"])
    net.load_state_dict(checked_weights(path / WEIGHTS, want), strict=True)
    net.eval()
    return net, meta


def _format1(path: Path) -> dict:
    """The header of a format-1 model (weights without one): its ``config.json``, checked."""
    try:
        meta = json.loads((path / CONFIG).read_text())
    except (OSError, ValueError, RecursionError) as e:
        raise NeuroplannerError(f"{path / CONFIG} is no readable model config: {e}") from None
    if not isinstance(meta, dict) or meta.get("format") != "neuroplanner-rearrange-1":
        raise NeuroplannerError(f"{path / CONFIG} is not a rearrangement model config")
    model = meta.get("model")
    design = model.get("design") if isinstance(model, dict) else None
    return {**meta, "format": FORMAT, "family": "rearrange", "design": design}


def convert(path: Path | str) -> None:
    """Rewrite the format-1 model directory ``path`` in the one format: the same tensors,
    byte for byte, now with the header inside ``weights.safetensors``; ``config.json`` keeps
    its training record. (How the shipped models of ``models/`` were converted.)"""
    path = Path(path)
    net, meta = load(path)
    record = meta.get("record", {})
    head = {k: meta[k] for k in ("format", "family", "design", "model", "train")}
    head["provenance"] = {
        "data": record.get("data"),
        "recipe": "neuroplanner.training.rearrange",
        "converted_from": "neuroplanner-rearrange-1",
    }
    tensors = load_file(str(path / WEIGHTS))
    with atomic_path(path / WEIGHTS) as tmp:
        save_file(tensors, str(tmp), metadata={HEADER: json.dumps(head)})
    write_json(path / CONFIG, {**head, "record": record})


def train_to(
    out: Path | str,
    cfg: RearrangeConfig,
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
    with output_lock(out, "--out"):
        _refuse_files(out)
        net, record = train(cfg, log, examples)
        if data is not None:
            record["data"] = str(data)
        save(out, net, cfg, record)
    return record


# --- the decision dataset ------------------------------------------------------------------------
DATA, DATA_META, DATA_FORMAT = "decisions.safetensors", "meta.json", "neuroplanner-decisions-1"


def generate_to(out: Path | str, cfg: RearrangeConfig) -> int:
    """``neuroplanner generate --task rearrange``: :func:`initial_data` of ``cfg`` written to
    the new directory ``out`` (``decisions.safetensors``, then ``meta.json`` with the config:
    a directory without ``meta.json`` is no dataset); the number of decisions."""
    out = check_out_dir(out)
    with output_lock(out, "--out"):
        _refuse_files(out)
        out.mkdir(parents=True, exist_ok=True)
        rng = np.random.default_rng(cfg.seed)
        domain = Domain(cfg.grid)
        examples = initial_data(cfg, domain, rng)
        arrays = _decision_arrays(examples)
        with atomic_path(out / DATA) as tmp:
            save_file(arrays, str(tmp))
        gen = {k: v for k, v in asdict(cfg).items() if k in _DATA_KEYS}
        write_json(
            out / DATA_META,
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
    meta = json.loads((path / DATA_META).read_text())
    if meta.get("format") != DATA_FORMAT:
        raise NeuroplannerError(f"{path / DATA_META} is not a rearrangement decision dataset")
    a = {k: v.numpy() for k, v in load_file(str(path / DATA)).items()}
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
        raise NeuroplannerError(f"{path} holds {len(out)} decisions, meta.json says otherwise")
    return out, meta
