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

from collections.abc import Callable, Sequence
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import save_file

from neuroplanner.data.rearrange import (
    Example,
    collate,
    cyclic_task,
    example,
    flat_rows,
    random_state,
    spec_of,
    structured_state,
)
from neuroplanner.io import atomic_path, check_out_dir, output_lock, write_json
from neuroplanner.training.rearrange_config import RearrangeConfig
from neuroplanner.training.rearrange_io import (
    CONFIG,
    DATA,
    DATA_FORMAT,
    DATA_META,
    FORMAT,
    WEIGHTS,
    convert,
    decision_arrays,
    header,
    load,
    load_decisions,
    refuse_files,
    save,
)
from neuroplanner.training.recipe import (
    NETS,
    Episode,
    Net,
    Rule,
    dagger,
    decide,
    expert_policy,
    fit,
    make_net,
    net_of,
    policy_of,
    rollout,
    visited,
)
from neuroplanner.world.domain import Domain, Task
from neuroplanner.world.rearrange import (
    expert_action,
    random_task,
)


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
        refuse_files(out)
        net, record = train(cfg, log, examples)
        if data is not None:
            record["data"] = str(data)
        save(out, net, cfg, record)
    return record


def generate_to(out: Path | str, cfg: RearrangeConfig) -> int:
    """``neuroplanner generate --task rearrange``: :func:`initial_data` of ``cfg`` written to
    the new directory ``out`` (``decisions.safetensors``, then ``meta.json`` with the config:
    a directory without ``meta.json`` is no dataset); the number of decisions."""
    out = check_out_dir(out)
    with output_lock(out, "--out"):
        refuse_files(out)
        out.mkdir(parents=True, exist_ok=True)
        rng = np.random.default_rng(cfg.seed)
        domain = Domain(cfg.grid)
        examples = initial_data(cfg, domain, rng)
        arrays = decision_arrays(examples)
        with atomic_path(out / DATA) as tmp:
            save_file(arrays, str(tmp))
        gen = {k: v for k, v in asdict(cfg).items() if k in _DATA_KEYS}
        write_json(
            out / DATA_META,
            {"format": DATA_FORMAT, "decisions": len(examples), "config": gen},
        )
    return len(examples)


_DATA_KEYS = ("seed", "cubes", "grid", "p_max", "random_states", "expert_episodes")


__all__ = [  # the recipe's and the files' names, importable from here as before
    "CONFIG",
    "DATA",
    "DATA_FORMAT",
    "DATA_META",
    "FORMAT",
    "NETS",
    "WEIGHTS",
    "Episode",
    "Net",
    "RearrangeConfig",
    "Rule",
    "convert",
    "dagger",
    "decide",
    "expert_policy",
    "fit",
    "generate_to",
    "header",
    "initial_data",
    "load",
    "load_decisions",
    "make_net",
    "net_of",
    "policy_of",
    "rollout",
    "save",
    "tensors_of",
    "train",
    "train_to",
    "visited",
]
