"""A WL-GOOSE-style learned peer: wlplan's Weisfeiler-Leman features, a linear heuristic, GBFS.

The design of Chen, Trevizan and Thiébaux ("Return to Tradition: Learning Reliable Heuristics
with Classical Machine Learning", ICAPS 2024), the learned entry that reports 85/90 coverage
on the IPC 2023 Blocksworld: each state (with the task's goal) becomes the instance learning
graph (ILG) of wlplan, WL colour refinement counts its colours into a feature vector, and a
linear model over those counts, fitted to the cost-to-go along the training tasks' plans, is
the heuristic of a greedy best-first search. Here:

* **training**: the generated IPC 2023 training tasks (``training/easy``, 85 of its 99 tasks:
  the 14 hand-written base cases are not regenerated), every state along the expert's plan
  from the initial state, target its cost-to-go (the expert matched the breadth-first optimum
  on every task to 10 blocks in ``bench/bench_stacking_expert.py``, so these are optimal or
  near-optimal costs, as the paper's optimal plans are); ridge regression (the mean of the
  paper's Gaussian process with a dot-product kernel), fitted in closed form;
* **search**: eager GBFS with duplicate detection, the successors from the domain's four STRIPS
  operators (``world/stacking/state.applicable_actions``), each child's heuristic by wlplan's
  ``predict`` on its ground atoms, the goal tested at generation. The paper's search is Fast
  Downward's in C++; this one is in Python, so a state costs more here.

The model is wlplan's own JSON (``model.json``: the colours and the weights) and
``config.json`` beside it; training is deterministic. ``python -m neuroplanner.baselines.wlgoose
train --out DIR`` fits one; ``... plan DOMAIN PROBLEM --model DIR --out PLAN`` solves one task
(exit 0 with an IPC plan file, 1 without a plan). World code; no torch.
"""

from __future__ import annotations

import argparse
import contextlib
import heapq
import itertools
import json
import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import write_json, write_text
from neuroplanner.world.stacking.state import (
    StackAction,
    StackState,
    StackTask,
    applicable_actions,
    apply,
    atoms,
    goal_atoms,
    is_goal,
)


@dataclass(frozen=True, kw_only=True)
class WlConfig:
    """The learned peer's features and fit."""

    feature: str = "wl"
    """wlplan feature algorithm (WL-GOOSE: wl)"""
    graph: str = "ilg"
    """wlplan graph of a state and goal (WL-GOOSE: the instance learning graph, ilg)"""
    iterations: int = 2
    """WL colour-refinement rounds (wlplan's default)"""
    ridge: float = 0.01
    """ridge penalty of the linear fit"""


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """wlplan's C++ prints its progress on file descriptor 1: send it to /dev/null."""
    sys.stdout.flush()
    saved, null = os.dup(1), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(null)


def _wlplan() -> Any:
    try:
        import wlplan.feature_generator as fg
        import wlplan.planning as planning
    except ImportError:
        raise NeuroplannerError(
            "the WL-GOOSE peer needs wlplan: pip install 'neuroplanner[baselines]'"
        ) from None
    return planning, fg


class _Wl:
    """One domain in wlplan's terms: our states and tasks as its states and problems, in the
    domain's own predicate spelling (read once, by ``pddl_io``)."""

    def __init__(self, domain_path: Path) -> None:
        import pddl

        from neuroplanner.world.stacking.pddl_io import check_domain

        planning, _ = _wlplan()
        self.domain = planning.parse_domain(str(domain_path))
        spell, _ = check_domain(pddl.parse_domain(domain_path), domain_path)
        preds = {p.name: p for p in self.domain.predicates}
        self._pred = {ours: preds[theirs] for ours, theirs in spell.items()}
        self._planning = planning
        self._cache: dict[tuple[str, ...], Any] = {}

    def _atoms(self, atoms_: list[tuple[str, ...]]) -> list[Any]:
        out = []
        for a in atoms_:
            atom = self._cache.get(a)
            if atom is None:
                atom = self._cache[a] = self._planning.Atom(self._pred[a[0]], list(a[1:]))
            out.append(atom)
        return out

    def problem(self, task: StackTask) -> Any:
        """The task as a wlplan problem: its objects and its goal's atoms (``goal_atoms``:
        the PDDL goal's ``on``, ``on-table`` and ``clear`` atoms)."""
        goal = self._atoms(goal_atoms(task))
        return self._planning.Problem(self.domain, list(task.blocks), goal, [])

    def state(self, s: StackState, names: tuple[str, ...]) -> Any:
        return self._planning.State(self._atoms(atoms(s, names)))


def train(
    out: Path,
    cfg: WlConfig = WlConfig(),
    log: Callable[[str], None] = print,
    ids: tuple[int, ...] = (),
) -> dict[str, Any]:
    """Fit the heuristic on the generated training tasks (``ids``: only those instance ids);
    write ``out/model.json`` and ``out/config.json``; return the record (states, features,
    fit error, seconds)."""
    import numpy as np

    from neuroplanner.world.stacking import ipc2023 as ipc
    from neuroplanner.world.stacking.expert import expert_plan
    from neuroplanner.world.stacking.pddl_io import read_task

    _, fgm = _wlplan()
    from wlplan.data import DomainDataset, ProblemDataset

    t0, c0 = time.perf_counter(), time.process_time()
    train_set = ipc.SETS[0]
    problems: list[Any] = []
    targets: list[int] = []
    with tempfile.TemporaryDirectory(prefix="wl-train-") as tmp:
        ipc.write_tasks(Path(tmp), (train_set,))
        dom = Path(tmp) / "domain.pddl"
        wl = _Wl(dom)
        for k, _blocks, _seed in train_set.sizes():
            if ids and k not in ids:
                continue
            task = read_task(dom, Path(tmp) / ipc.task_name(train_set.folder, k)).task
            plan = expert_plan(task, task.init)
            s, states = task.init, [wl.state(task.init, task.blocks)]
            for act in plan:
                s = apply(s, act)
                states.append(wl.state(s, task.blocks))
            problems.append(ProblemDataset(wl.problem(task), states))
            targets += range(len(plan), -1, -1)
    wl_domain = wl.domain
    gen = fgm.init_feature_generator(cfg.feature, wl_domain, cfg.graph, cfg.iterations, "none")
    data = DomainDataset(wl_domain, problems)
    with _quiet():
        gen.collect(data)
        x = np.asarray(gen.embed(data), dtype=np.float64)  # (states, features)
    y = np.asarray(targets, dtype=np.float64)
    w = np.linalg.solve(x.T @ x + cfg.ridge * np.eye(x.shape[1]), x.T @ y)
    mae = float(np.abs(x @ w - y).mean())
    out.mkdir(parents=True, exist_ok=True)
    with _quiet():
        gen.save(str(out / "model.json"), [float(v) for v in w])
    record = {
        "config": asdict(cfg),
        "train_tasks": f"{train_set.folder} ids "
        + (",".join(map(str, ids)) if ids else f"{train_set.first}-{train_set.last}"),
        "tasks": len(problems),
        "states": int(x.shape[0]),
        "features": int(x.shape[1]),
        "train_mae": round(mae, 4),
        "seconds": round(time.perf_counter() - t0, 2),
        "cpu_seconds": round(time.process_time() - c0, 2),
        "wlplan": _version(),
    }
    write_json(out / "config.json", record)
    log(
        f"wl-goose: {record['states']} states of {record['tasks']} tasks, "
        f"{record['features']} features, train MAE {mae:.3f}, {record['cpu_seconds']} s CPU"
    )
    return record


def _version() -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("wlplan")
    except PackageNotFoundError:
        return None


class WlHeuristic:
    """The trained heuristic on one task."""

    def __init__(self, model: Path, domain: Path, task: StackTask) -> None:
        _, fgm = _wlplan()
        if not (model / "model.json").is_file():
            raise NeuroplannerError(f"{model}: no model.json; train one with `wlgoose train`")
        with _quiet():
            self._gen = fgm.load_feature_generator(str(model / "model.json"), quiet=True)
        self._wl, self._names = _Wl(domain), task.blocks
        self._gen.set_problem(self._wl.problem(task))

    def __call__(self, s: StackState) -> float:
        return float(self._gen.predict(self._wl.state(s, self._names)))


def gbfs(
    task: StackTask, h: Callable[[StackState], float], max_expansions: int | None = None
) -> list[StackAction] | None:
    """Eager greedy best-first search from ``task.init``: the plan, or ``None`` when the space
    (or ``max_expansions``) is exhausted."""
    if is_goal(task, task.init):
        return []
    tie = itertools.count()
    parent: dict[tuple[int, ...], tuple[tuple[int, ...], StackAction] | None] = {
        task.init.below: None
    }
    heap = [(h(task.init), next(tie), task.init)]
    expanded = 0
    while heap:
        _, _, s = heapq.heappop(heap)
        expanded += 1
        if max_expansions is not None and expanded > max_expansions:
            return None
        for act in applicable_actions(s):
            t = apply(s, act)
            if t.below in parent:
                continue
            parent[t.below] = (s.below, act)
            if is_goal(task, t):
                plan, key = [], t.below
                while (step := parent[key]) is not None:
                    key, a = step
                    plan.append(a)
                return plan[::-1]
            heapq.heappush(heap, (h(t), next(tie), t))
    return None


def plan_file(model: Path, domain: Path, problem: Path) -> tuple[str, int] | None:
    """The IPC plan file's text of GBFS with the learned heuristic, and its cost; ``None``
    when the search ends without a plan."""
    from neuroplanner.world.stacking.pddl_io import plan_text, read_task

    pt = read_task(domain, problem)
    found = gbfs(pt.task, WlHeuristic(model, domain, pt.task))
    return None if found is None else (plan_text(pt, found), len(found))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m neuroplanner.baselines.wlgoose")
    sub = ap.add_subparsers(dest="cmd", required=True)
    tr = sub.add_parser("train", help="fit the heuristic on the generated training tasks")
    tr.add_argument("--out", type=Path, required=True, help="model folder")
    tr.add_argument("--iterations", type=int, default=WlConfig.iterations)
    pl = sub.add_parser("plan", help="solve one task with GBFS on the learned heuristic")
    pl.add_argument("domain", type=Path)
    pl.add_argument("problem", type=Path)
    pl.add_argument("--model", type=Path, required=True, help="model folder")
    pl.add_argument("--out", type=Path, required=True, help="plan file")
    a = ap.parse_args(argv)
    try:
        if a.cmd == "train":
            train(a.out, WlConfig(iterations=a.iterations))
            return 0
        found = plan_file(a.model, a.domain, a.problem)
    except NeuroplannerError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if found is None:
        print("no plan: the search space is exhausted", file=sys.stderr)
        return 1
    write_text(a.out, found[0])
    print(json.dumps({"cost": found[1]}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
