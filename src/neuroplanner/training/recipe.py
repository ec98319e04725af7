"""The DAgger recipe both rearrangement domains train by, in one place so that they cannot drift
apart: the designs (``NETS``), greedy decisions of every design, the lockstep closed loop that
visits states, minibatch fitting and the DAgger rounds."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from functools import partial
from typing import TypeVar

import gymnasium as gym
import numpy as np
import torch

from neuroplanner.data.rearrange import (
    Spec,
    action_of,
    flat_rows,
    output_index,
    pack,
    spec_of,
)
from neuroplanner.data.rearrange_continuous import cpack
from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.flat import FlatConfig, FlatNet
from neuroplanner.networks.relational import RearrangeNet, RelConfig, first_best
from neuroplanner.networks.relational_continuous import ContConfig, ContinuousNet
from neuroplanner.training.rearrange_config import RearrangeConfig
from neuroplanner.world.domain import Action, Domain, Primitive, State, Task
from neuroplanner.world.harness import EnvRows, run_vector
from neuroplanner.world.rearrange import expert_action
from neuroplanner.world.rearrange_env import RearrangeEnv
from neuroplanner.world.rows import AsObjects, EndOnInapplicable, Preset

Net = RearrangeNet | FlatNet | ContinuousNet
Rule = Callable[[Sequence[Task], Sequence[Spec], Sequence[State]], list[Action]]
"""A batched decision rule of the DAgger recipe: rows of (task, spec, state) -> one action
each. Not a policy of the one contract (:mod:`neuroplanner.world.policy`): it sees the task
with every row, as a labeller does."""
CHUNK = 128  # rows per torch call when deciding a continuous batch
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
            return decide_continuous(net, specs, states)
        n = max(s.n_cubes for s in specs)
        x = {k: torch.from_numpy(v) for k, v in pack(specs, states, n).items()}
        logits, _ = net(x)
        best = first_best(logits.numpy()).tolist()
    return [action_of(s, output_index(n, s.n_cubes, b)) for s, b in zip(specs, best, strict=True)]


def decide_continuous(
    net: ContinuousNet, specs: Sequence[Spec], states: Sequence[State]
) -> list[Action]:
    """Greedy actions for a batch of continuous (spec, state) rows of any cube counts."""
    out: list[Action] = []
    for a in range(0, len(specs), CHUNK):  # bounded memory: every row scores ~430 candidates
        part, sts = specs[a : a + CHUNK], states[a : a + CHUNK]
        n = max(s.n_cubes for s in part)
        with torch.no_grad():
            x = {k: torch.from_numpy(v) for k, v in cpack(part, sts, n).items()}
            logits, _ = net(x)
        best = first_best(logits.numpy()).tolist()
        out += [
            action_of(s, output_index(n, s.n_cubes, b)) for s, b in zip(part, best, strict=True)
        ]
    return out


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
    (default ``20 N + 100``): the harness's vector loop over one
    :class:`~neuroplanner.world.rearrange_env.RearrangeEnv` row per task. Episode ``i`` draws
    its failures and disturbances from ``rngs[i]`` only (its reset option ``rng``), so two
    policies that act alike see the same draws; ``p`` is one failure probability or one per
    task."""
    ps = [float(p)] * len(tasks) if isinstance(p, float | int) else [float(v) for v in p]
    rows = [
        partial(_row, domain, t, pi, q, budget, rng)
        for t, pi, rng in zip(tasks, ps, rngs, strict=True)
    ]
    if not rows:
        return []
    venv, lockstep = EnvRows(rows), _Lockstep(domain, policy)
    recs = run_vector(venv, lockstep, [None] * len(rows), keep=keep_states)
    venv.close()
    eps = []
    for t, rec, last in zip(tasks, recs, lockstep.last, strict=True):
        done = last is not None and last.kind is Primitive.DONE  # Done is no primitive step
        ended = done or rec.extras["inapplicable"] > 0  # not cut by the budget
        eps.append(Episode(t, rec.success, rec.steps - done, ended, rec.states[: rec.steps]))
    return eps


def _row(
    domain: Domain,
    task: Task,
    p: float,
    q: float,
    budget: int | None,
    rng: np.random.Generator,
) -> gym.Env:
    """One task's row: the world with its task, ``p``, ``q`` and stream preset, showing its
    state, ending on an inapplicable action."""
    env = RearrangeEnv(
        task.n_cubes, domain.grid, p=p, q=q, continuous=domain.continuous, max_steps=budget
    )
    return EndOnInapplicable(AsObjects(Preset(env, {"task": task, "rng": rng}), State, Action))


@dataclass
class _Lockstep:
    """A :data:`Rule` as a batch policy of the one contract: the live rows' tasks, specs
    and states (the rows' observations) in one call; ``last`` is each row's latest action."""

    domain: Domain
    rule: Rule
    name: str = "rule"
    tasks: list[Task] = field(default_factory=list)
    specs: list[Spec] = field(default_factory=list)
    last: list[Action | None] = field(default_factory=list)

    def reset_batch(self, tasks: Sequence[Task]) -> None:
        self.tasks = list(tasks)
        self.specs = [spec_of(self.domain, t) for t in tasks]
        self.last = [None] * len(tasks)

    def act_batch(self, states: np.ndarray, rows: np.ndarray) -> list[Action]:
        live = rows.tolist()
        acts = self.rule([self.tasks[i] for i in live], [self.specs[i] for i in live], list(states))
        for i, a in zip(live, acts, strict=True):
            self.last[i] = a
        return acts


def visited(
    cfg: RearrangeConfig, domain: Domain, policy: Rule, tasks: list[Task], rng: np.random.Generator
) -> list[tuple[Task, State]]:
    """Every (task, state) ``policy`` visits on ``tasks`` with failures p ~ U[0, p_max], in
    order: both domains' DAgger data, each labelling the states its own way afterwards."""
    p = rng.uniform(0.0, cfg.p_max, size=len(tasks))
    rngs = [np.random.default_rng(int(s)) for s in rng.integers(0, 2**63 - 1, size=len(tasks))]
    eps = rollout(domain, policy, tasks, p.tolist(), rngs, keep_states=True)
    return [(ep.task, s) for ep in eps for s in ep.states]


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
