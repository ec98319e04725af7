"""Generate, save and load datasets: a directory of ``meta.json`` plus one ``.npy`` per array.

Swap episodes come from :func:`neuroplanner.data.simulate.simulate_swap`, a vectorised copy of
the scalar expert and failure model (a test replays every episode through them); the limit cases
come from the scalar expert itself. Episodes are split by episode (train | val | test, in that
order on disk).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from neuroplanner.data.encoding import Encoding
from neuroplanner.data.simulate import padded, simulate_swap
from neuroplanner.data.spec import TASKS
from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import _umask
from neuroplanner.world.domain import Domain, FailureModel, random_swap_task, swap_task
from neuroplanner.world.expert import Episode, run_expert

FORMAT_VERSION = 1
SWAP_ARRAYS = ("obs", "action", "args", "mask", "failed", "move", "length")
OVERLONG = ("resample", "truncate")
PLAN_STEPS = 7  # six primitives and Done


@dataclass(frozen=True)
class GenConfig:
    """Everything that decides a dataset's bytes."""

    task: str = field(default="swap", metadata={"choices": TASKS})
    """swap, or one of the App. A.1 echo tasks: echo, echo-single, echo-discrete, echo-variable"""
    continuous: bool = False
    """continuous domain [0,1]^2 instead of the grid"""
    grid: int = 10
    """grid side G (3..64); in the continuous domain it sets the cell width 1/G"""
    episodes: int = 3000
    """episodes before augmentation (thesis: 3000)"""
    p: float = 0.2
    """per-primitive failure probability in [0, 1) (thesis: 0.2; 0.45 for the long test)"""
    maxlen: int = 30
    """padded sequence length (thesis: 30; 100 for the long test)"""
    seed: int = 0
    """seed of every random draw"""
    split: tuple[float, float, float] = field(default=(0.6, 0.2, 0.2), metadata={"sep": "/"})
    """train / validation / test fractions, by episode"""
    augment: float = 0.0
    """fraction of limit-case episodes added to the training split (thesis §4.2.6: up to 0.05)"""
    limit_cases: tuple[int, ...] = (0, 1, 2, 3, 4, 5)
    """which plan primitives (0..5) the limit cases make fail"""
    overlong: str = field(default="resample", metadata={"choices": OVERLONG})
    """episodes longer than maxlen: resample (drop and draw another) or truncate (keep, no Done)"""
    delay: int = 3
    """echo tasks: output delay in steps"""

    def validate(self) -> None:
        if self.task not in TASKS:
            raise NeuroplannerError(f"unknown task {self.task!r}: use one of {list(TASKS)}")
        Domain(self.grid, self.continuous)  # checks the grid range
        FailureModel(self.p)  # checks p
        if self.episodes < 1:
            raise NeuroplannerError("episodes must be at least 1")
        if self.task == "swap" and self.maxlen < PLAN_STEPS:
            raise NeuroplannerError(
                f"maxlen {self.maxlen} is too short for the {PLAN_STEPS}-step plan: use >= 7"
            )
        if self.task != "swap" and not 1 <= self.delay < self.maxlen:
            raise NeuroplannerError(f"delay must be in 1..maxlen-1, got {self.delay}")
        if len(self.split) != 3 or min(self.split) < 0 or abs(sum(self.split) - 1) > 1e-6:
            raise NeuroplannerError(f"split {self.split} must be three fractions summing to 1")
        if not 0.0 <= self.augment <= 1.0:
            raise NeuroplannerError(f"augment {self.augment} must be a fraction in [0, 1]")
        if any(not 0 <= j <= 5 for j in self.limit_cases) or not self.limit_cases:
            raise NeuroplannerError("limit cases name plan primitives 0..5")
        if self.overlong not in OVERLONG:
            raise NeuroplannerError(f"overlong must be one of {list(OVERLONG)}")

    @classmethod
    def from_dict(cls, d: dict) -> GenConfig:
        """Inverse of ``asdict`` (JSON turns tuples into lists)."""
        return cls(**{**d, "split": tuple(d["split"]), "limit_cases": tuple(d["limit_cases"])})

    @property
    def domain(self) -> Domain:
        return Domain(self.grid, self.continuous)

    @property
    def encoding(self) -> Encoding:
        return Encoding(self.domain)


@dataclass
class Dataset:
    """Arrays by name, plus the metadata that describes them."""

    arrays: dict[str, np.ndarray]
    meta: dict = field(default_factory=dict)

    @property
    def config(self) -> GenConfig:
        return GenConfig.from_dict(self.meta["config"])

    def split(self, name: str) -> dict[str, np.ndarray]:
        """The arrays of one split: ``train``, ``val`` or ``test``."""
        bounds = self.meta["splits"]
        if name not in bounds:
            raise NeuroplannerError(f"unknown split {name!r}: use one of {list(bounds)}")
        lo, hi = bounds[name]
        return {k: v[lo:hi] for k, v in self.arrays.items()}

    @property
    def fingerprint(self) -> str:
        return hashlib.sha256(json.dumps(self.meta["sha256"], sort_keys=True).encode()).hexdigest()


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
    have = dropped = 0
    bar = tqdm(total=cfg.episodes, desc="episodes", disable=not progress, unit="ep")
    while have < cfg.episodes:
        need = cfg.episodes - have
        sim = simulate_swap(cfg.domain, max(64, int(need * 1.15) + 16), cfg.p, cfg.maxlen, rng)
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
    return Dataset(arrays, meta)


# --- storage ------------------------------------------------------------------------------------
def is_dataset(path: Path) -> bool:
    return (Path(path) / "meta.json").exists()


def generate_to(
    cfg: GenConfig, out: Path, *, overwrite: bool = False, progress: bool = False
) -> Dataset:
    """Generate ``cfg``'s dataset and save it at ``out``; an occupied ``out`` is refused before
    any episode is simulated (unless ``overwrite``)."""
    out = Path(out)
    if out.exists() and not overwrite and (is_dataset(out) or any(out.iterdir())):
        raise NeuroplannerError(f"{out} already holds files: pass --overwrite to replace it")
    ds = generate(cfg, progress=progress)
    save(ds, out, overwrite=overwrite)
    return ds


def save(ds: Dataset, out: Path, overwrite: bool = False) -> None:
    """Write atomically: a temp directory beside ``out``, renamed into place when complete."""
    out = Path(out)
    if out.exists() and not overwrite and (is_dataset(out) or any(out.iterdir())):
        raise NeuroplannerError(f"{out} already holds files: pass --overwrite to replace it")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes 0700
    try:
        for name, arr in ds.arrays.items():
            np.save(tmp / f"{name}.npy", arr, allow_pickle=False)
        (tmp / "meta.json").write_text(json.dumps(ds.meta, indent=2))
        if out.exists():
            old = out.with_name(f".{out.name}.old")
            shutil.rmtree(old, ignore_errors=True)
            os.replace(out, old)
            os.replace(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def load(path: Path, verify: bool = True) -> Dataset:
    """Read a dataset, refusing another format version, a wrong shape or a corrupt array."""
    path = Path(path)
    meta_file = path / "meta.json"
    if not meta_file.exists():
        raise NeuroplannerError(f"{path} is not a dataset (no meta.json): run `generate` first")
    try:
        meta = json.loads(meta_file.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise NeuroplannerError(f"{meta_file} is corrupt: {e}") from None
    if not isinstance(meta, dict) or meta.get("format_version") != FORMAT_VERSION:
        got = meta.get("format_version") if isinstance(meta, dict) else None
        raise NeuroplannerError(
            f"{path}: dataset format version {got}, this neuroplanner reads {FORMAT_VERSION}"
        )
    arrays = {}
    for name, spec in meta.get("arrays", {}).items():
        try:
            arr = np.load(path / f"{name}.npy", mmap_mode="r", allow_pickle=False)
        except (OSError, ValueError) as e:
            raise NeuroplannerError(f"{path}/{name}.npy is missing or corrupt: {e}") from None
        if list(arr.shape) != spec["shape"] or str(arr.dtype) != spec["dtype"]:
            raise NeuroplannerError(
                f"{path}/{name}.npy has shape {list(arr.shape)} {arr.dtype}, "
                f"meta.json says {spec['shape']} {spec['dtype']}"
            )
        if verify and hashlib.sha256(arr.tobytes()).hexdigest() != meta["sha256"][name]:
            raise NeuroplannerError(f"{path}/{name}.npy does not match its checksum: corrupt")
        arrays[name] = arr
    return Dataset(arrays, meta)


def swap_episode(ds: Dataset, i: int) -> dict:
    """One episode as lists for rendering: task, states, actions and failure flags."""
    enc = ds.config.encoding
    a = ds.arrays
    n = int(a["length"][i])
    states, actions = [], []
    temp = None
    for t in range(n):
        s, tp = enc.state_of(np.asarray(a["obs"][i, t]))
        temp = tp if t == 0 else temp
        states.append(s)
        actions.append(enc.action_of(int(a["action"][i, t]), tuple(a["args"][i, t])))
    s0 = states[0]
    task = swap_task(s0.positions[0], s0.positions[1], temp) if temp else None
    return {
        "task": task,
        "states": states,
        "actions": actions,
        "failed": [bool(f) for f in a["failed"][i, :n]],
    }


__all__ = ["Dataset", "GenConfig", "generate", "generate_to", "load", "save", "simulate_swap"]
