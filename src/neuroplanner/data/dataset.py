"""Generate, save and load datasets: a directory of ``meta.json`` plus one ``.npy`` per array.

Swap episodes come from :func:`neuroplanner.data.simulate.simulate_swap`, a vectorised copy of
the scalar expert and failure model (a test replays every episode through them); the limit cases
come from the scalar expert itself. Episodes are split by episode (train | val | test, in that
order on disk).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
from tqdm import tqdm

from neuroplanner.data.config import (
    FORMAT_VERSION,
    PLAN_STEPS,
    RESAMPLE_DRAWS,
    SWAP_ARRAYS,
    Dataset,
    GenConfig,
)
from neuroplanner.data.simulate import padded, simulate_swap
from neuroplanner.data.store import (
    check_replaceable,
    format_version,
    is_dataset,
    load,
    meta_checksum,
    recover,
    save,
)
from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import check_out_dir, output_lock, real_path
from neuroplanner.world.domain import FailureModel, random_swap_task, swap_task
from neuroplanner.world.encoding import Encoding
from neuroplanner.world.expert import Episode, run_expert


def episodes_to_arrays(episodes: list[Episode], enc: Encoding, maxlen: int) -> dict:
    """Scalar :class:`Episode` objects -> the same padded arrays as :func:`simulate_swap`."""
    n = len(episodes)
    out = padded(n, maxlen, enc)
    for i, ep in enumerate(episodes):
        for t, (s, a) in enumerate(zip(ep.states[:maxlen], ep.actions[:maxlen], strict=True)):
            out["obs"][i, t] = enc.compact_obs(s, ep.task.temp if t == 0 else None)
            out["action"][i, t] = enc.action_class(a)
            out["args"][i, t] = enc.compact_args(a)
            out["mask"][i, t] = True
            out["failed"][i, t] = ep.failed[t]
            out["move"][i, t] = ep.moves[t]
    out["length"] = out["mask"].sum(1).astype(np.int16)
    return out


def limit_case_episodes(cfg: GenConfig, count: int, rng: np.random.Generator) -> list[Episode]:
    """First-level limit cases (§4.2.6): one plan primitive fails until the episode fills maxlen."""
    dom = cfg.domain
    eps = []
    for i in range(count):
        j = cfg.limit_cases[i % len(cfg.limit_cases)]
        n_fail = cfg.maxlen - PLAN_STEPS if j % 2 == 0 else (cfg.maxlen - PLAN_STEPS) // 2
        task = random_swap_task(dom, rng)
        fm = FailureModel(0.0, rule=f"limit-{j}", k=n_fail)
        eps.append(run_expert(dom, task, fm, rng, max_steps=cfg.maxlen))
    return eps


def _generate_swap(cfg: GenConfig, rng: np.random.Generator, progress: bool) -> tuple[dict, dict]:
    chunks: list[dict] = []
    have = dropped = drawn = 0
    limit = RESAMPLE_DRAWS * cfg.episodes + 10_000
    bar = tqdm(total=cfg.episodes, desc="episodes", disable=not progress, unit="ep")
    while have < cfg.episodes:
        if drawn >= limit:
            bar.close()
            raise NeuroplannerError(_overlong_message(cfg, have, drawn))
        need = cfg.episodes - have
        n_draw = min(max(64, int(need * 1.15) + 16), limit - drawn + 64)
        sim = simulate_swap(cfg.domain, n_draw, cfg.p, cfg.maxlen, rng)
        drawn += n_draw
        keep = sim.pop("finished")
        if cfg.overlong == "truncate":
            keep[:] = True
        dropped += int((~keep).sum())
        idx = np.flatnonzero(keep)[:need]
        chunks.append({k: v[idx] for k, v in sim.items()})
        have += len(idx)
        bar.update(len(idx))
    bar.close()
    arrays = {k: np.concatenate([c[k] for c in chunks]) for k in SWAP_ARRAYS}
    n_train, n_val, _ = _split_counts(cfg.episodes, cfg.split)
    n_aug = round(cfg.augment * cfg.episodes)
    if n_aug:
        lim = episodes_to_arrays(limit_case_episodes(cfg, n_aug, rng), cfg.encoding, cfg.maxlen)
        order = rng.permutation(n_train + n_aug)
        arrays = {
            k: np.concatenate([np.concatenate([v[:n_train], lim[k]])[order], v[n_train:]])
            for k, v in arrays.items()
        }
        n_train += n_aug
    stats = {"dropped_overlong": dropped, "limit_cases": n_aug}
    return arrays, {"splits": _bounds(n_train, n_val, len(arrays["mask"])), "counts": stats}


def expected_length(p: float) -> float:
    """Mean expert episode length at failure probability ``p``: three moves, then Done. A move
    is rounds of picks until one succeeds (1 / (1 - p) tries) and one place; a failed place
    drops the cube, so a move takes 1 / (1 - p) rounds (9.44 steps at p 0.2, 27.25 at 0.6)."""
    tries = 1.0 / (1.0 - p)
    return 3 * tries * (tries + 1) + 1


def _overlong_message(cfg: GenConfig, have: int, drawn: int) -> str:
    return (
        f"gave up resampling: only {have} of {drawn} episodes drawn at p {cfg.p} ended within "
        f"maxlen {cfg.maxlen} (the expected episode length is "
        f"{expected_length(cfg.p):.1f} steps): raise --maxlen, lower --p, "
        "or keep cut episodes with --overlong truncate"
    )


def _split_counts(n: int, split: tuple[float, float, float]) -> tuple[int, int, int]:
    n_train = int(round(n * split[0]))
    n_val = int(round(n * split[1]))
    return n_train, n_val, n - n_train - n_val


def _bounds(n_train: int, n_val: int, n: int) -> dict[str, list[int]]:
    return {
        "train": [0, n_train],
        "val": [n_train, n_train + n_val],
        "test": [n_train + n_val, n],
    }


# --- App. A.1 echo tasks ---------------------------------------------------------------
def _generate_echo(cfg: GenConfig, rng: np.random.Generator) -> tuple[dict, dict]:
    n, t_len, d = cfg.episodes, cfg.maxlen, cfg.delay
    k = cfg.grid  # number of discrete values
    mask = np.zeros((n, t_len), dtype=bool)
    if cfg.task == "echo":  # a fresh real each step, echoed d steps later
        x = rng.random((n, t_len), dtype=np.float32)
        inputs, target = x[..., None], np.roll(x, d, axis=1)
        mask[:, d:] = True
    elif cfg.task == "echo-single":  # one real at t = 0, to be repeated from t = d on
        v = rng.random(n, dtype=np.float32)
        inputs = np.zeros((n, t_len, 1), np.float32)
        inputs[:, 0, 0] = v
        target = np.repeat(v[:, None], t_len, 1)
        mask[:, d:] = True
    elif cfg.task == "echo-discrete":  # a class each step, echoed d steps later
        c = rng.integers(0, k, (n, t_len))
        inputs = np.eye(k, dtype=np.float32)[c]
        target = np.roll(c, d, axis=1).astype(np.int64)
        mask[:, d:] = True
    else:  # echo-variable: a class at t = 0, to be emitted when the trigger bit comes
        c = rng.integers(0, k, n)
        trig = rng.integers(1, t_len, n)
        inputs = np.zeros((n, t_len, k + 1), np.float32)
        inputs[np.arange(n), 0, c] = 1.0
        inputs[np.arange(n), trig, k] = 1.0
        target = np.full((n, t_len), k, dtype=np.int64)  # class k = "nothing to say"
        target[np.arange(n), trig] = c
        mask[:] = True
    n_train, n_val, _ = _split_counts(n, cfg.split)
    arrays = {"inputs": inputs.astype(np.float32), "target": target, "mask": mask}
    return arrays, {"splits": _bounds(n_train, n_val, n), "counts": {}}


def generate(cfg: GenConfig, progress: bool = False) -> Dataset:
    """Make the dataset ``cfg`` describes; the same config always gives the same bytes."""
    cfg.validate()
    rng = np.random.default_rng(cfg.seed)
    if cfg.task == "swap":
        arrays, info = _generate_swap(cfg, rng, progress)
        vocab = cfg.encoding.vocabulary
    else:
        arrays, info = _generate_echo(cfg, rng)
        vocab = []
    meta = {
        "format_version": FORMAT_VERSION,
        "task": cfg.task,
        "config": asdict(cfg),
        "seed": cfg.seed,
        "vocabulary": vocab,
        "episodes": int(len(arrays["mask"])),
        "arrays": {k: {"dtype": str(v.dtype), "shape": list(v.shape)} for k, v in arrays.items()},
        **info,
    }
    meta["sha256"] = {k: hashlib.sha256(v.tobytes()).hexdigest() for k, v in arrays.items()}
    meta = json.loads(json.dumps(meta))  # exactly what meta.json will hold (tuples -> lists)
    meta["meta_sha256"] = meta_checksum(meta)
    return Dataset(arrays, meta)


def generate_to(
    cfg: GenConfig, out: Path, *, overwrite: bool = False, progress: bool = False
) -> Dataset:
    """Generate ``cfg``'s dataset and save it at ``out``, holding ``out``'s lock throughout; an
    ``out`` that cannot be replaced is refused before any episode is simulated."""
    out = check_out_dir(out)
    cfg.validate()
    with output_lock(out, "--out"):
        out = real_path(out)  # a symlinked --out: the dataset it points to is replaced
        recover(out)
        check_replaceable(out, overwrite)
        ds = generate(cfg, progress=progress)
        save(ds, out, overwrite=overwrite)
    return ds


def swap_episode(ds: Dataset, i: int) -> dict:
    """One episode as lists for rendering: task, states, actions and failure flags."""
    enc = ds.spec.encoding
    a = ds.arrays
    n = int(a["length"][i])
    states, actions = [], []
    temp = None
    for t in range(n):
        s, tp = enc.state_of(np.asarray(a["obs"][i, t]))
        temp = tp if t == 0 else temp
        states.append(s)
        actions.append(enc.action_of(int(a["action"][i, t]), tuple(a["args"][i, t])))
    a0, b0 = states[0].positions[0], states[0].positions[1]
    task = swap_task(a0, b0, temp) if a0 and b0 and temp else None
    return {
        "task": task,
        "states": states,
        "actions": actions,
        "failed": [bool(f) for f in a["failed"][i, :n]],
    }


# The storage half lives in data/store.py and the config in data/config.py; their public names
# stay importable from here, where every caller has always found them.
__all__ = [
    "FORMAT_VERSION",
    "Dataset",
    "GenConfig",
    "episodes_to_arrays",
    "format_version",
    "generate",
    "generate_to",
    "is_dataset",
    "load",
    "meta_checksum",
    "save",
    "simulate_swap",
    "swap_episode",
]
