"""Training the generic atoms encoder on the grid rearrangement, on the relational design's data.

The states are those the shipped ``relational`` design trains on (``training/rearrange.py``,
``models/rearrange``): :func:`~neuroplanner.training.rearrange.initial_data` of the same
:class:`~neuroplanner.training.rearrange_config.RearrangeConfig` (random legal states, half
uniform, half built from chains and cycles, and every state of expert episodes with failures
p ~ U[0, 0.2], N <= 4, G 10), then DAgger rounds on the same tasks and failure seeds (the data
stream is the same numpy generator, drawn in the same order; only the states visited differ,
since the learner's own choices are followed). Labels: the set of optimal actions of each
state, from the optimal expert (``world/rearrange.py``), over the atoms model's ground actions:
``pick(c)`` for every cube, ``place(cell)`` for every free cell (a held cube whose goal is free
goes there; otherwise any free cell but its chain head's goal), ``done``. The loss is the
log-probability of that set (``training/stacking.py``'s, the same encoder's).

Same seed, same bytes: every draw flows from ``seed`` (batches and round jitter from a second
generator, so that the data stream is the relational design's), torch runs on one thread.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save_file

from neuroplanner.data.rearrange import Spec
from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import atomic_dir, atomic_path, check_out_dir, output_lock, write_json
from neuroplanner.networks.atoms import AtomConfig, AtomNet, NumpyAtomNet
from neuroplanner.networks.atoms_grid import GRID_ATOMS, PICK, PLACE, candidates, grid_graph
from neuroplanner.training.rearrange import _tasks, initial_data
from neuroplanner.training.rearrange_config import RearrangeConfig
from neuroplanner.training.recipe import visited
from neuroplanner.training.stacking import Example, _loss
from neuroplanner.world.domain import DONE, Action, Domain, Pos, State, Task, pick, place
from neuroplanner.world.rearrange import chain_head, optimal_actions

WEIGHTS, CONFIG, FORMAT = "weights.safetensors", "config.json", "neuroplanner-atoms-grid-1"


@dataclass(frozen=True)
class AtomsGridConfig:
    """One training run (every field is saved with the model)."""

    seed: int = 0
    """Seeds every draw (the data stream is the relational design's at this seed)."""
    cubes: tuple[int, ...] = (1, 2, 3, 4)
    """Cube counts trained on (as the relational design)."""
    grid: int = 10
    """Training grid."""
    p_max: float = 0.2
    """Failures of the expert and DAgger episodes, p ~ U[0, p_max]."""
    random_states: int = 40_000
    """Random legal states (as the relational design)."""
    expert_episodes: int = 2_000
    """Expert episodes whose every state is labelled (as the relational design)."""
    dagger_rounds: int = 2
    """DAgger rounds (as the relational design)."""
    dagger_episodes: int = 1_000
    """Episodes per DAgger round (as the relational design)."""
    steps: int = 1_500
    """Optimiser steps before DAgger and after each round."""
    batch: int = 32
    """Graphs per optimiser step."""
    lr: float = 3e-3
    """Adam learning rate (cosine-decayed to a tenth within each phase)."""
    extra_jitter: int = 2
    """Training adds 0..extra_jitter rounds at random beyond ``1 + extra_rounds``."""
    state_noise: float = 0.0
    """Std of Gaussian noise on every embedding after every training round (Blocksworld's
    0.1 keeps its fixed point robust over hundreds of rounds; the grid's rounds are constant,
    and at 0.1 the one right cell among ~100 drowns: training accuracy stalls near 0.8)."""
    model: AtomConfig = field(default=GRID_ATOMS)
    """The encoder's vocabulary and sizes."""

    def data_config(self) -> RearrangeConfig:
        """The relational design's run whose data this one reads."""
        return RearrangeConfig(
            design="relational",
            seed=self.seed,
            cubes=self.cubes,
            grid=self.grid,
            p_max=self.p_max,
            random_states=self.random_states,
            expert_episodes=self.expert_episodes,
            dagger_rounds=self.dagger_rounds,
            dagger_episodes=self.dagger_episodes,
        )

    def to_dict(self) -> dict:
        d = asdict(self)
        d["cubes"] = list(self.cubes)
        d["model"] = self.model.to_dict()
        return d


def cell(p: Pos, grid: int) -> int:
    return int(round(p[0])) * grid + int(round(p[1]))


def cells_of(state: State, grid: int) -> tuple[np.ndarray, int]:
    """Each cube's cell (-1 while held) and the held cube (-1: hand empty)."""
    pos = np.array([-1 if p is None else cell(p, grid) for p in state.positions], np.int64)
    return pos, -1 if state.held is None else int(state.held)


@dataclass(frozen=True)
class Decision:
    """One labelled state: cells, and the optimal ones among its candidates and done."""

    pos: np.ndarray
    held: int
    goal: np.ndarray
    label: np.ndarray  # (len(candidates) + 1,) bool; the last entry is done


def label(domain: Domain, task: Task, state: State) -> Decision:
    """The state's cells and the set of its optimal actions as the atoms model's outputs."""
    g = domain.grid
    pos, held = cells_of(state, g)
    goal = np.array([cell(p, g) for p in task.goal], np.int64)
    n = len(goal)
    cands = candidates(n, g, pos, held)
    out = np.zeros(len(cands) + 1, bool)
    if held < 0:
        for a in optimal_actions(domain, task, state):
            out[n if a.cube is None else a.cube] = True  # picks are cubes 0..N-1 in order
        return Decision(pos, held, goal, out)
    cell_of = np.array([c[1][0] - n for c in cands], np.int64)
    if not (pos == goal[held]).any():
        out[:-1] = cell_of == goal[held]
        return Decision(pos, held, goal, out)
    ok = np.ones(len(cands), bool)
    head = chain_head(domain, task, state, held)
    if head is not None:
        ok &= cell_of != goal[head]
    out[:-1] = ok
    return Decision(pos, held, goal, out)


def decide(fast: NumpyAtomNet, grid: int, pos: np.ndarray, held: int, goal: np.ndarray) -> Action:
    """The network's greedy choice among the applicable actions and done."""
    n = len(goal)
    g = grid_graph(fast.cfg, grid, pos, held, goal)
    h, _ = fast.embed(g)
    if held < 0:
        schema = np.full(n, PICK, np.int64)
        args = np.stack([np.arange(n), np.full(n, -1)], 1)
    else:
        free = np.ones(grid * grid, bool)
        free[pos[pos >= 0]] = False
        cells = np.flatnonzero(free)
        schema = np.full(cells.size, PLACE, np.int64)
        args = np.stack([n + cells, np.full(cells.size, -1)], 1)
    logits, done = fast.readout_arrays(h, g, schema, args)
    best = int(np.argmax(logits)) if logits.size else -1
    if best < 0 or done > logits[best]:
        return DONE
    if held < 0:
        return pick(best)
    k = int(args[best, 0]) - n
    return place(float(k // grid), float(k % grid))


def _rule(fast: NumpyAtomNet, domain: Domain) -> Callable[..., list[Action]]:
    """The network as the DAgger recipe's decision rule (rows of task, spec, state)."""
    g = domain.grid

    def run(tasks: Sequence[Task], specs: Sequence[Spec], states: Sequence[State]) -> list[Action]:
        out = []
        for t, s in zip(tasks, states, strict=True):
            pos, held = cells_of(s, g)
            out.append(decide(fast, g, pos, held, np.array([cell(p, g) for p in t.goal])))
        return out

    return run


def _fit(
    net: AtomNet,
    data: Sequence[Decision],
    cfg: AtomsGridConfig,
    rng: np.random.Generator,
    log: Callable[[str], None],
) -> dict:
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, cfg.steps, eta_min=cfg.lr / 10)
    ema_l, ema_a = 0.0, 0.0
    for k in range(cfg.steps):
        extra = cfg.model.extra_rounds + int(rng.integers(0, cfg.extra_jitter + 1))
        batch = []
        for i in rng.integers(0, len(data), cfg.batch).tolist():
            d = data[i]
            gr = grid_graph(cfg.model, cfg.grid, d.pos, d.held, d.goal, extra)
            batch.append(Example(gr, candidates(len(d.goal), cfg.grid, d.pos, d.held), d.label))
        loss, acc = _loss(net, batch, cfg.state_noise)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        sched.step()
        lv = float(loss.detach())
        ema_l = 0.98 * ema_l + 0.02 * lv if k else lv
        ema_a = 0.98 * ema_a + 0.02 * acc if k else acc
        if (k + 1) % 250 == 0 or k + 1 == cfg.steps:
            log(f"  step {k + 1}/{cfg.steps}: loss {ema_l:.4f} acc {ema_a:.4f}")
    net.eval()
    return {"loss": ema_l, "acc": ema_a}


def train(cfg: AtomsGridConfig, log: Callable[[str], None] = print) -> tuple[AtomNet, dict]:
    """Train from scratch on the relational design's data; the network and the record."""
    torch.set_num_threads(1)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)  # the data stream, drawn as the relational design's
    brng = np.random.default_rng([cfg.seed, 1])  # batches and jitter
    data_cfg = cfg.data_config()
    domain = Domain(cfg.grid)
    t0, c0 = time.perf_counter(), time.process_time()
    net = AtomNet(cfg.model)
    data = [label(domain, e.task, e.state) for e in initial_data(data_cfg, domain, rng)]
    log(f"phase 0: {len(data)} decisions ({time.perf_counter() - t0:.1f} s)")
    phases = [{"decisions": len(data), **_fit(net, data, cfg, brng, log)}]
    for r in range(cfg.dagger_rounds):
        tasks = _tasks(data_cfg, domain, rng, cfg.dagger_episodes)
        rule = _rule(NumpyAtomNet(net), domain)
        new = [label(domain, t, s) for t, s in visited(data_cfg, domain, rule, tasks, rng)]
        data += new
        log(f"dagger {r + 1}: +{len(new)} states ({time.perf_counter() - t0:.1f} s)")
        phases.append(
            {"dagger_states": len(new), "decisions": len(data), **_fit(net, data, cfg, brng, log)}
        )
    record = {
        "phases": phases,
        "train_seconds": round(time.perf_counter() - t0, 1),
        "cpu_seconds": round(time.process_time() - c0, 1),
    }
    return net, record


# --- the model directory -------------------------------------------------------------------------
_TIMINGS = ("train_seconds", "cpu_seconds")


def save(out: Path | str, net: AtomNet, cfg: AtomsGridConfig, record: dict) -> None:
    """``weights.safetensors`` (the config in its header, no timings: same seed, same bytes)
    and ``config.json`` (the header again, with the run's timings), together or not at all."""
    out = Path(out)
    tensors = {k: v.detach().contiguous() for k, v in net.state_dict().items()}
    for k, v in tensors.items():
        if not bool(torch.isfinite(v).all()):
            raise NeuroplannerError(f"refusing to save {out}: tensor {k} holds NaN or inf")
    meta = {
        "format": FORMAT,
        "family": "rearrange-atoms",
        "design": net.cfg.design,
        "model": net.cfg.to_dict(),
        "train": cfg.to_dict(),
        "provenance": {
            "seed": cfg.seed,
            "data": "training.rearrange.initial_data of the relational design's config, "
            "then DAgger on its tasks; labels: world.rearrange's optimal actions",
            "recipe": "neuroplanner.training.atoms_grid",
            "torch": torch.__version__,
        },
        "record": {k: v for k, v in record.items() if k not in _TIMINGS},
    }
    with atomic_dir(out) as tmp_dir:
        with atomic_path(tmp_dir / WEIGHTS) as tmp:
            save_file(
                tensors, str(tmp), metadata={"neuroplanner": json.dumps(meta, sort_keys=True)}
            )
        write_json(tmp_dir / CONFIG, {**meta, "record": record})


def load(path: Path | str) -> tuple[AtomNet, dict]:
    """A saved grid atoms network and its header; one clear error for anything else."""
    path = Path(path)
    file = path / WEIGHTS if path.is_dir() else path
    if not file.is_file():
        raise NeuroplannerError(f"{path} holds no grid atoms model ({WEIGHTS})")
    try:
        with safe_open(str(file), framework="pt") as f:
            raw = (f.metadata() or {}).get("neuroplanner")
        meta = json.loads(raw) if raw is not None else None
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            raise NeuroplannerError(f"{file} is not a grid atoms model (no {FORMAT} header)")
        net = AtomNet(AtomConfig.from_dict(meta.get("model", {})))
        net.load_state_dict({k: t.float() for k, t in load_file(str(file)).items()}, strict=True)
    except (SafetensorError, OSError, ValueError, RuntimeError) as e:
        raise NeuroplannerError(f"{file} is not a readable grid atoms model: {e}") from None
    net.eval()
    return net, meta


def train_to(out: Path | str, cfg: AtomsGridConfig, log: Callable[[str], None] = print) -> dict:
    """Train ``cfg`` and save it in the new directory ``out`` (never over a model)."""
    out = check_out_dir(out)
    with output_lock(out, "--out"):
        if out.exists() and any(out.iterdir()):
            raise NeuroplannerError(f"--out {out} is not empty: a model is never overwritten")
        net, record = train(cfg, log)
        save(out, net, cfg, record)
    return record
