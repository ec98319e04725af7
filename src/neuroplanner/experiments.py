"""One named config per thesis experiment, and ``reproduce``: train, evaluate, tabulate.

Experiments that share a training setup (the §4.2.7 long test reuses the §4.2.5 models) share
one run. Runs go two at a time, one per core, each on one torch thread.
"""

from __future__ import annotations

import hashlib
import json
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

from neuroplanner.data import GenConfig, generate, is_dataset, load, save
from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import write_json, write_text


@dataclass(frozen=True)
class Metric:
    """A number to report: where it sits in the evaluation, and what the thesis says."""

    label: str
    path: tuple[str, str]
    thesis: str


@dataclass(frozen=True)
class Experiment:
    name: str
    section: str
    gen: GenConfig
    model: dict
    train: dict = field(default_factory=dict)
    metrics: tuple[Metric, ...] = ()

    @property
    def run_key(self) -> str:
        blob = json.dumps([asdict(self.gen), self.model, self.train], sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:10]


def _swap(
    p: float,
    continuous: bool = False,
    augment: float = 0.0,
    limit=(0, 1, 2, 3, 4, 5),
    seed: int = 1,
) -> GenConfig:
    return GenConfig(continuous=continuous, p=p, augment=augment, limit_cases=limit, seed=seed)


def _lstm(layers: int) -> dict:
    return {"core": "lstm", "layers": layers, "units": 50}


_ACT = Metric("action acc. (test, %)", ("test", "action_acc"), "")
_ARGS = Metric("args acc. all steps (test, %)", ("test", "args_acc_all_steps"), "")


def _m(metric: Metric, thesis: str) -> Metric:
    return Metric(metric.label, metric.path, thesis)


_ECHO_GEN = {"episodes": 3000, "maxlen": 20, "delay": 3, "seed": 1}
_CELL = Metric("args within one cell (test, %)", ("test", "args_within_cell_pct"), "")
EXPERIMENTS: dict[str, Experiment] = {
    e.name: e
    for e in [
        Experiment(
            "echo",
            "A.1.1",
            GenConfig(task="echo", **_ECHO_GEN),
            _lstm(1),
            {"epochs": 20, "batch_size": 16},
            (Metric("mean abs. error", ("test", "mean_abs_error"), "~2 sig. figures"),),
        ),
        Experiment(
            "echo-single",
            "A.1.1",
            GenConfig(task="echo-single", **_ECHO_GEN),
            _lstm(1),
            {"epochs": 20, "batch_size": 16},
            (Metric("mean abs. error", ("test", "mean_abs_error"), "comparable to A.1.1"),),
        ),
        Experiment(
            "echo-discrete",
            "A.1.2",
            GenConfig(task="echo-discrete", **_ECHO_GEN),
            _lstm(1),
            {"epochs": 20, "batch_size": 16},
            (Metric("accuracy (%)", ("test", "accuracy"), "100"),),
        ),
        Experiment(
            "echo-variable",
            "A.1.3",
            GenConfig(task="echo-variable", **_ECHO_GEN),
            _lstm(1),
            {"epochs": 20, "batch_size": 16},
            (Metric("accuracy (%)", ("test", "accuracy"), "100"),),
        ),
        Experiment(
            "continuous-errfree",
            "4.2.2",
            _swap(0.0, continuous=True),
            _lstm(1),
            {"epochs": 30},
            (_m(_ACT, "learned"), _m(_CELL, "approximate only")),
        ),
        Experiment(
            "continuous-p0.2",
            "4.2.3",
            _swap(0.2, continuous=True),
            _lstm(1),
            {"epochs": 30},
            (_m(_ACT, "worse than 4.2.2"), _m(_CELL, "quite off")),
        ),
        Experiment(
            "discrete-errfree",
            "4.2.4",
            _swap(0.0),
            _lstm(1),
            {"epochs": 15},
            (_m(_ACT, "~100"), _m(_ARGS, "~100")),
        ),
        Experiment(
            "discrete-p0.2-1x50",
            "4.2.5",
            _swap(0.2),
            _lstm(1),
            {},
            (_m(_ACT, "< 97.3"), _m(_ARGS, "< 99.5")),
        ),
        Experiment(
            "discrete-p0.2-3x50",
            "4.2.5",
            _swap(0.2),
            _lstm(3),
            {},
            (_m(_ACT, "97.3"), _m(_ARGS, "99.5")),
        ),
        Experiment(
            "discrete-p0.2-5x50",
            "4.2.5",
            _swap(0.2),
            _lstm(5),
            {},
            (_m(_ACT, "collapses"), _m(_ARGS, "one head diverges")),
        ),
        Experiment(
            "augment-first-pick",
            "4.2.6",
            _swap(0.2, augment=0.05, limit=(0,)),
            _lstm(3),
            {},
            (_m(_ACT, "~97"),),
        ),
        Experiment(
            "augment-all", "4.2.6", _swap(0.2, augment=0.05), _lstm(3), {}, (_m(_ACT, "~97"),)
        ),
        Experiment(
            "long-1x50",
            "4.2.7",
            _swap(0.2),
            _lstm(1),
            {},
            (Metric("action acc. (long set, %)", ("long", "action_acc"), "85"),),
        ),
        Experiment(
            "long-3x50",
            "4.2.7",
            _swap(0.2),
            _lstm(3),
            {},
            (Metric("action acc. (long set, %)", ("long", "action_acc"), "91"),),
        ),
    ]
}
HEADLINE = "discrete-p0.2-3x50"
DEFAULT_TRAIN = {"epochs": 100, "patience": 10, "batch_size": 4}


def _run_one(job: tuple[str, str, str, dict, dict]) -> dict:
    """Generate (or reuse) the data, train, evaluate: one run in its own process."""
    from neuroplanner.checkpoint import load_model
    from neuroplanner.evaluate import evaluate
    from neuroplanner.model import ModelConfig
    from neuroplanner.tensors import task_spec
    from neuroplanner.train import TrainConfig, train

    out_dir, key, data_dir, gen, spec = job
    cfg = GenConfig.from_dict(gen)
    ds = load(Path(data_dir))
    run = Path(out_dir) / "runs" / key
    t0 = time.perf_counter()
    if not (run / "summary.json").exists():
        ts = task_spec(ds.meta)
        mc = ModelConfig(ts["n_input"], ts["heads"], **spec["model"])
        tc = TrainConfig(**{**DEFAULT_TRAIN, **spec["train"], "seed": cfg.seed})
        train(ds, run, mc, tc, resume=True)
    seconds = time.perf_counter() - t0
    model, meta = load_model(run)
    res = evaluate(model, meta, ds)
    res["train_seconds"] = round(seconds, 1)
    res["run"] = str(run)
    res["best_epoch"] = meta["epoch"]
    write_json(run / "eval.json", res)
    from neuroplanner.plots import training_curves

    training_curves(json.loads((run / "metrics.json").read_text()), run, title=key)
    return res


def reproduce(names: list[str], out: Path, jobs: int = 2, log=print) -> str:  # noqa: ANN001
    """Run the named experiments (all if empty); write ``results.md`` and ``results.json``."""
    unknown = [n for n in names if n not in EXPERIMENTS]
    if unknown:
        raise NeuroplannerError(f"unknown experiment {unknown[0]!r}: use {list(EXPERIMENTS)}")
    chosen = [EXPERIMENTS[n] for n in (names or list(EXPERIMENTS))]
    out = Path(out)
    runs: dict[str, tuple] = {}
    for e in chosen:
        gen = asdict(e.gen)
        data_key = hashlib.sha256(json.dumps(gen, sort_keys=True).encode()).hexdigest()[:10]
        runs[e.run_key] = (
            str(out),
            e.run_key,
            str(out / "data" / data_key),
            gen,
            {"model": e.model, "train": e.train},
        )
    t0 = time.perf_counter()
    results: dict[str, dict] = {}
    # Runs that share a dataset must not generate it concurrently: generate first, serially.
    for job in runs.values():
        if not is_dataset(Path(job[2])):
            save(generate(GenConfig.from_dict(job[3])), Path(job[2]), overwrite=True)
    with ProcessPoolExecutor(max_workers=max(1, jobs)) as pool:
        for key, res in zip(runs, pool.map(_run_one, runs.values()), strict=True):
            results[key] = res
            log(f"done {key} in {res['train_seconds']} s")
    total = time.perf_counter() - t0
    rows = []
    for e in chosen:
        res = results[e.run_key]
        for m in e.metrics:
            val = res.get(m.path[0], {}).get(m.path[1], float("nan"))
            rows.append(
                {
                    "experiment": e.name,
                    "section": e.section,
                    "metric": m.label,
                    "thesis": m.thesis,
                    "ours": val,
                    "seed": e.gen.seed,
                    "train_s": res["train_seconds"],
                    "epoch": res["best_epoch"],
                }
            )
    table = _markdown(rows, total)
    write_text(out / "results.md", table)
    write_json(
        out / "results.json", {"rows": rows, "total_seconds": round(total, 1), "runs": results}
    )
    return table


def _markdown(rows: list[dict], total: float) -> str:
    head = "| experiment | § | metric | thesis | ours | seed | best epoch | train s |\n"
    head += "|---|---|---|---|---|---|---|---|\n"
    body = "".join(
        f"| {r['experiment']} | {r['section']} | {r['metric']} | {r['thesis']} | "
        f"{_fmt(r['ours'])} | {r['seed']} | {r['epoch']} | {r['train_s']} |\n"
        for r in rows
    )
    return head + body + f"\nwall time {total:.0f} s\n"


def _fmt(v: object) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)
