"""One named config per experiment, and ``reproduce``: generate, train, evaluate, tabulate.

Two groups: ``thesis`` (every experiment of ch. 4 and App. A.1, reported beside the thesis's
figures) and ``beyond`` (the designs compared for near-perfect closed-loop success). Experiments
that share a training setup share one run (the §4.2.7 long test reuses the §4.2.5 models).
Runs go two at a time, one per core, each on one torch thread.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

from neuroplanner.data.dataset import (
    FORMAT_VERSION,
    GenConfig,
    format_version,
    generate,
    load,
    save,
)
from neuroplanner.errors import NeuroplannerError
from neuroplanner.experiments.backends import Backend
from neuroplanner.experiments.bench_runs import BENCH_RUNS
from neuroplanner.experiments.catalogue import (  # noqa: F401 - the catalogue's names, from here too
    ACT,
    ARGS,
    BEYOND,
    CELL,
    CLOSED,
    FOLLOW_UPS,
    THESIS,
    Experiment,
    Metric,
    _acc,
    _swap,
)
from neuroplanner.experiments.ipc2023 import IPC2023
from neuroplanner.experiments.ipc2023_loop import IPC2023_LOOP
from neuroplanner.experiments.panda_contact import PANDA_CONTACT
from neuroplanner.experiments.panda_towers import PANDA_TOWERS
from neuroplanner.experiments.published import PUBLISHED, NamedExperiment
from neuroplanner.experiments.twoarms import TWO_ARMS
from neuroplanner.io import check_out_dir, write_json, write_text
from neuroplanner.limits import check_seeds

EXPERIMENTS: dict[str, Experiment] = {e.name: e for e in THESIS + BEYOND + FOLLOW_UPS}
# The tables of the other worlds: each an experiment of its own with ``run(out, workers, log)``
# (experiments/published.py, experiments/ipc2023.py); a new world's module adds its own dict here.
NAMED: dict[str, NamedExperiment] = {
    **PUBLISHED,
    **IPC2023,
    **IPC2023_LOOP,
    **PANDA_TOWERS,
    **PANDA_CONTACT,
    **TWO_ARMS,
    **BENCH_RUNS,
}
GROUPS = {"thesis": [e.name for e in THESIS], "beyond": [e.name for e in BEYOND]}
DEFAULT_TRAIN = {"epochs": 100, "patience": 10, "batch_size": 4}
SECTION_425 = _swap(0.2)  # the dataset whose test split every design is scored on


def _data_dir(out: Path, gen: GenConfig) -> Path:
    key = hashlib.sha256(json.dumps(asdict(gen), sort_keys=True).encode()).hexdigest()[:10]
    return out / "data" / key


def _ensure_data(out: Path, gen: GenConfig) -> Path:
    path = _data_dir(out, gen)
    if format_version(path) != FORMAT_VERSION:  # absent, or an older format: same bytes again
        save(generate(gen), path, overwrite=True)
    return path


def _train_run(out: Path, e: Experiment) -> tuple[Path, float]:
    """Train (or reuse, or resume) the run of ``e``; returns its directory and seconds spent."""
    from neuroplanner.data.spec import TaskSpec
    from neuroplanner.networks.config import Architecture, ModelConfig
    from neuroplanner.training.config import TrainConfig
    from neuroplanner.training.train import train

    ds = load(_data_dir(out, e.gen))
    run = out / "runs" / e.run_key
    t0 = time.perf_counter()
    if not (run / "summary.json").exists():
        mc = ModelConfig.build(TaskSpec.of_dataset(ds.meta, e.view), Architecture(**e.model))
        tc = TrainConfig(**{**DEFAULT_TRAIN, "seed": e.gen.seed, **e.train})
        train(ds, run, mc, tc, resume=True, view=e.view)
        write_json(run / "train_seconds.json", {"seconds": round(time.perf_counter() - t0, 1)})
    timing = run / "train_seconds.json"
    if timing.exists():
        return run, json.loads(timing.read_text())["seconds"]
    # a run trained elsewhere: the sum of its epochs (no data loading) is the closest figure
    history = json.loads((run / "metrics.json").read_text())
    return run, round(sum(r["seconds"] for r in history), 1)


def _train_one(job: tuple[str, Experiment, tuple[int, ...]]) -> str:
    """Train experiment ``e`` with each of ``seeds``: one batched model where it can be.

    Jobs carry the experiment itself, not its name, so a worker that does not share this
    process's registry (a Ray worker on another node) runs exactly what was asked."""
    out_s, e, seeds = job
    out = Path(out_s)
    variants = [e.with_seed(s) for s in seeds]
    todo = [v for v in variants if not (out / "runs" / v.run_key / "summary.json").exists()]
    if len(todo) > 1 and e.batchable:
        _train_batched(out, todo)
    return ",".join(str(_train_run(out, v)[0]) for v in variants)


def _train_batched(out: Path, variants: list[Experiment]) -> None:
    """Seeds of one experiment as one batched model; each run's time is its share."""
    from neuroplanner.data.spec import TaskSpec
    from neuroplanner.networks.config import Architecture, ModelConfig
    from neuroplanner.training.batched import train_batched
    from neuroplanner.training.config import TrainConfig

    e = variants[0]
    ds = load(_data_dir(out, e.gen))
    mc = ModelConfig.build(TaskSpec.of_dataset(ds.meta, e.view), Architecture(**e.model))
    cfgs = [TrainConfig(**{**DEFAULT_TRAIN, "seed": v.gen.seed, **v.train}) for v in variants]
    runs = [out / "runs" / v.run_key for v in variants]
    t0 = time.perf_counter()
    train_batched(ds, runs, mc, cfgs, resume=True, view=e.view)
    share = round((time.perf_counter() - t0) / len(runs), 1)
    for run in runs:
        write_json(run / "train_seconds.json", {"seconds": share, "batched_with": len(runs)})


def _run_one(job: tuple[str, Experiment, int]) -> dict:
    """Evaluate one (already trained) experiment and seed in its own process."""
    from neuroplanner.evaluation.metrics import evaluate, evaluate_batch
    from neuroplanner.training.checkpoint import load_model
    from neuroplanner.training.tensors import to_batch

    out_s, base, seed = job
    out, e = Path(out_s), base.with_seed(seed)
    name = e.name
    run, seconds = _train_run(out, e)
    cached = run / f"eval-{e.eval_key}.json"
    if cached.exists() and cached.stat().st_mtime > (run / "best.safetensors").stat().st_mtime:
        res = json.loads(cached.read_text())
        if "val" in res or e.view != "flat":
            return res
    model, meta = load_model(run)
    ds = load(_data_dir(out, e.gen))
    res = evaluate(model, meta, ds if e.view == "flat" else None, long_set=e.view == "flat")
    if e.view == "flat":  # the split the thesis reports its figures on
        res["val"] = evaluate_batch(model, meta, to_batch(ds, "val"))
    if e.closed_loop or e.group == "beyond":
        res.update(_online(run, out, e))
    res.update(train_seconds=seconds, run=str(run), best_epoch=meta["epoch"])
    write_json(run / f"eval-{e.eval_key}.json", res)
    from neuroplanner.plots import training_curves

    training_curves(json.loads((run / "metrics.json").read_text()), run, title=name)
    return res


def _online(run: Path, out: Path, e: Experiment) -> dict:
    """Closed-loop success (shield off), stepwise accuracy through the planner API, stress."""
    from neuroplanner.evaluation.closed_loop import RolloutConfig, closed_loop, stress_suite
    from neuroplanner.evaluation.metrics import long_set_config
    from neuroplanner.evaluation.rollout import stepwise_accuracy
    from neuroplanner.online.planner import load_planner

    res: dict = {}
    for p in e.closed_loop:
        cfg = RolloutConfig(episodes=e.closed_episodes, p=p, shield=False, seed=10_000, traces=1)
        (row,) = closed_loop(str(run), cfg).rows
        res[f"closed_p{p}"] = row
    if e.group == "beyond":
        planner = load_planner(run, shield=False)
        test = load(_ensure_data(out, SECTION_425)).split("test")
        res["stepwise_test"] = stepwise_accuracy(planner, test)
        long = generate(long_set_config(planner.meta))
        res["stepwise_long"] = stepwise_accuracy(planner, long.split("test"))
    if e.stress:
        res["stress"] = stress_suite(run)
    return res


def reproduce(
    names: list[str],
    out: Path,
    jobs: int = 2,
    group: str | None = None,
    log: Callable[[str], None] = print,
    seeds: int = 1,
    backend: Backend | None = None,
) -> str:
    """Run the named experiments (default: the ``thesis`` group); write ``results-*.md``.

    With ``seeds`` K > 1 every experiment is trained with K seeds (batched where it can be) and
    tabulated as mean ± sd over them (:mod:`neuroplanner.experiments.stats`). ``backend`` says
    where the jobs run (default: ``jobs`` local processes).
    """
    if group is not None and group not in GROUPS:
        raise NeuroplannerError(f"unknown group {group!r}: use one of {list(GROUPS)}")
    unknown = [n for n in names if n not in EXPERIMENTS and n not in NAMED]
    if unknown:
        raise NeuroplannerError(
            f"unknown experiment {unknown[0]!r}: use one of {', '.join([*EXPERIMENTS, *NAMED])} "
            "(reproduce --list describes them)"
        )
    check_seeds(seeds)  # before any job is listed: 1e9 seeds filled 10 GB in 35 s
    named = [n for n in names if n in NAMED]
    if named:
        if seeds > 1 or (backend is not None and backend.name != "local"):
            raise NeuroplannerError(
                f"--seeds and --backend apply to the swap experiments, not to {named[0]}"
            )
        tables = [NAMED[n].run(out, workers=jobs, log=log) for n in named]
        swap = [n for n in names if n not in NAMED]
        if swap:
            tables.append(reproduce(swap, out, jobs, group, log, seeds, backend))
        return "\n".join(tables)
    backend = backend or Backend("local", workers=jobs)
    backend.check()  # an unreachable cluster is refused before any dataset is generated
    chosen = [EXPERIMENTS[n] for n in (names or GROUPS[group or "thesis"])]
    seed_lists = {e.name: tuple(range(e.gen.seed, e.gen.seed + seeds)) for e in chosen}
    out = check_out_dir(out)
    t0 = time.perf_counter()
    for gen in {json.dumps(asdict(e.gen), sort_keys=True): e.gen for e in chosen}.values():
        _ensure_data(out, gen)  # serially: runs that share a dataset must not race to write it
    if any(e.group == "beyond" for e in chosen):
        _ensure_data(out, SECTION_425)
    # First every distinct run is trained once (an experiment's seeds batched together in one
    # job where they can be, else one job per seed), then every distinct evaluation is made.
    train_jobs: dict[tuple, tuple[str, Experiment, tuple[int, ...]]] = {}
    for e in chosen:
        parts = [seed_lists[e.name]] if e.batchable else [(s,) for s in seed_lists[e.name]]
        for part in parts:
            key = tuple(e.with_seed(s).run_key for s in part)
            train_jobs.setdefault(key, (str(out), e, part))
    evals: dict[str, tuple[str, Experiment, int]] = {}
    for e in chosen:
        for s in seed_lists[e.name]:
            evals.setdefault(e.with_seed(s).eval_key, (str(out), e, s))
    for tjob, runs in zip(
        train_jobs.values(), backend.map(_train_one, list(train_jobs.values())), strict=True
    ):
        log(f"trained {tjob[1].name} seeds {','.join(map(str, tjob[2]))} -> {runs}")
    results: dict[str, dict] = {}
    for ejob, res in zip(evals.values(), backend.map(_run_one, list(evals.values())), strict=True):
        results[ejob[1].with_seed(ejob[2]).eval_key] = res
        log(f"evaluated {ejob[1].name} seed {ejob[2]}, trained in {res['train_seconds']} s")
    total = time.perf_counter() - t0
    tag = group or ("custom" if names else "thesis")
    wide = any(e.group == "beyond" for e in chosen)
    by_seed = {
        (e.name, s): results[e.with_seed(s).eval_key] for e in chosen for s in seed_lists[e.name]
    }
    if seeds > 1:
        from neuroplanner.experiments import stats

        rows = stats.aggregate(chosen, by_seed, seed_lists)
        table = stats.markdown(rows, total, wide)
        tag = f"{tag}-seeds{seeds}"
    else:
        rows = _rows(chosen, results)
        table = _markdown(rows, total, wide)
    _plot_closed_loop(chosen, results, out / f"success-{tag}.png")
    write_text(out / f"results-{tag}.md", table)
    write_json(
        out / f"results-{tag}.json",
        {
            "rows": rows,
            "seeds": seed_lists,
            "total_seconds": round(total, 1),
            "runs": {f"{n}/seed{s}": r for (n, s), r in by_seed.items()},
        },
    )
    return table


def _rows(chosen: list[Experiment], results: dict[str, dict]) -> list[dict]:
    """One row per (experiment, metric) of a single-seed reproduction."""
    rows = []
    for e in chosen:
        res = results[e.eval_key]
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
    return rows


def _plot_closed_loop(chosen: list[Experiment], results: dict[str, dict], path: Path) -> None:
    """Success against p for every design that was rolled out at more than one p."""
    from neuroplanner.plots import success_vs_p

    rows = [
        {
            "planner": e.name,
            "p": p,
            **{k: results[e.eval_key][f"closed_p{p}"][k] for k in ("success", "ci_low", "ci_high")},
        }
        for e in chosen
        if len(e.closed_loop) > 1
        for p in e.closed_loop
    ]
    if rows:
        success_vs_p(rows, path)


def _markdown(rows: list[dict], total: float, wide: bool) -> str:
    if wide:  # one row per design, one column per metric
        names = list(dict.fromkeys(r["experiment"] for r in rows))
        metrics = list(dict.fromkeys(r["metric"] for r in rows))
        val = {(r["experiment"], r["metric"]): r for r in rows}
        head = "| design | " + " | ".join(metrics) + " | train s |\n"
        head += "|---" * (len(metrics) + 2) + "|\n"
        body = "".join(
            f"| {n} | "
            + " | ".join(_fmt(val[n, m]["ours"]) for m in metrics)
            + f" | {val[n, metrics[0]]['train_s']} |\n"
            for n in names
        )
        return head + body + f"\nwall time {total:.0f} s\n"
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
