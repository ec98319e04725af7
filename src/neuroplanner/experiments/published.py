"""The published tables beyond the swap: one named experiment per figure of the README.

Each is a frozen config whose defaults are exactly the settings of the published run, and whose
``run(out, workers, log)`` calls the library function that run used, writes
``results-NAME.json`` (every row, the config, the machine and the wall time) and
``results-NAME.md`` under ``out``, and returns the markdown. Every experiment of this kind meets
:class:`NamedExperiment` (``name``, ``description``, ``run``), so a new world registers its
tables the same way: a module of configs and one line in ``registry.NAMED``.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Protocol

from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import check_out_dir, write_json, write_text

Log = Callable[[str], None]

# the rearrangement table's sizes, probabilities (evaluation.rearrange.table), held here as
# literals so that listing the experiments imports no torch
SEEN = ((2, 10), (4, 10))
UNSEEN = ((8, 10), (16, 10), (32, 16), (64, 16), (64, 32), (128, 32))
CROWDED = ((7, 3), (8, 3), (14, 4), (15, 4))  # tables nearly full: every free cell may be a goal


class NamedExperiment(Protocol):
    """A published table that ``neuroplanner reproduce NAME --out DIR`` regenerates."""

    @property
    def name(self) -> str: ...

    @property
    def description(self) -> str: ...

    def run(self, out: Path, workers: int = 2, log: Log = print) -> str: ...


def _write(e: Any, out: Path, rows: list[dict], markdown: str, t0: float, load0: Any) -> str:
    """results-NAME.json (rows, config, machine, wall time) and results-NAME.md under ``out``."""
    out = check_out_dir(out)
    record = {
        "experiment": e.name,
        "config": asdict(e),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores",
        "started_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime(t0)),
        "wall_s": round(time.time() - t0, 1),
        "load_before": [round(x, 2) for x in load0],
        "load_after": [round(x, 2) for x in os.getloadavg()],
        "rows": rows,
    }
    write_json(out / f"results-{e.name}.json", record)
    write_text(out / f"results-{e.name}.md", markdown + "\n")
    return markdown


def _model(path: str) -> str:
    if not Path(path).exists():
        raise NeuroplannerError(f"no model at {path}: run from the repository root or set it")
    return path


def _grid_rows(job: tuple[str, Any]) -> list[dict]:
    """One condition of the grid rearrangement table: the learned planner and the expert on
    the same seeded episodes (a process of its own; the planner is loaded there)."""
    from neuroplanner.evaluation import rearrange as R
    from neuroplanner.online.rearrange import load_rearrange_planner

    model, cond = job
    planner = load_rearrange_planner(model)
    name = Path(model).name
    ents = [
        R.Entry(name, lambda c: R.PlannerPolicy(planner, name)),
        R.Entry("expert", lambda c: R.ExpertPolicy()),
    ]
    return R.build_table(ents, [cond])


@dataclass(frozen=True)
class RearrangeTable:
    """The grid rearrangement table: ``models/rearrange`` and the expert, every N/G at p 0,
    0.2, 0.45 and q 0, 0.05, shield off, budget 20 N + 100, 1,000 episodes per condition,
    then the thesis's swap at p 0.6 (10,000 episodes)."""

    name: str = "rearrange-table"
    description: str = (
        "the grid rearrangement table (README): models/rearrange and the expert, "
        "N/G 2/10..128/32, p 0/0.2/0.45, q 0/0.05, 1,000 episodes each"
    )
    model: str = "models/rearrange"
    sizes: tuple[tuple[int, int], ...] = SEEN + UNSEEN
    ps: tuple[float, ...] = (0.0, 0.2, 0.45)
    qs: tuple[float, ...] = (0.0, 0.05)
    episodes: int = 1000
    swap_episodes: int = 10_000
    """the thesis's swap at p 0.6 (0: left out)"""

    def conditions(self) -> list[Any]:
        from neuroplanner.evaluation import rearrange as R

        return R.table_conditions(self.sizes, self.ps, self.qs, self.episodes, self.swap_episodes)

    def run(self, out: Path, workers: int = 2, log: Log = print) -> str:
        from neuroplanner.evaluation import rearrange as R
        from neuroplanner.experiments.backends import Backend

        model = _model(self.model)
        t0, load0 = time.time(), os.getloadavg()
        conds = self.conditions()
        # longest first: a condition's work grows with episodes x N / (1 - p)
        order = sorted(
            range(len(conds)),
            key=lambda i: -conds[i].episodes * conds[i].n_cubes / (1.0 - conds[i].p),
        )
        jobs = [(model, conds[i]) for i in order]
        if workers == 1:  # here, in this process
            done = [_grid_rows(j) for j in jobs]
        else:
            done = Backend("local", workers=workers).map(_grid_rows, jobs)
        by_index = dict(zip(order, done, strict=True))
        rows = [r for i in range(len(conds)) for r in by_index[i]]
        for r in rows:
            log(f"{r['condition']} {r['planner']}: {r.get('success')} %")
        md = R.table_compact(rows, [Path(model).name, "expert"]) + "\n" + R.table_markdown(rows)
        return _write(self, out, rows, md, t0, load0)


@dataclass(frozen=True)
class RearrangeCrowded(RearrangeTable):
    """The crowded tables (docs/rearrange-results.md, "Crowded tables"): N/G 7/3, 8/3, 14/4,
    15/4, where every free cell may be a goal, at p 0.2 and 0.45, q 0 and 0.05, 1,000
    episodes each, the same seeds as the grid table."""

    name: str = "rearrange-crowded"
    description: str = (
        "the crowded grid tables (docs/rearrange-results.md): N/G 7/3, 8/3, 14/4, 15/4, "
        "p 0.2/0.45, q 0/0.05, 1,000 episodes each"
    )
    sizes: tuple[tuple[int, int], ...] = CROWDED
    ps: tuple[float, ...] = (0.2, 0.45)
    swap_episodes: int = 0


@dataclass(frozen=True)
class RearrangeContinuous:
    """The continuous-domain table: ``models/rearrange-continuous`` and the continuous expert
    on the same seeded episodes, N 2, 4, 8, 16 at G = 10, p 0.2 and 0.45, q 0 and 0.05,
    1,000 episodes per condition, every decision checked against the expert's rule."""

    name: str = "rearrange-continuous"
    description: str = (
        "the continuous rearrangement table (README): models/rearrange-continuous and the "
        "expert, N 2/4/8/16, p 0.2/0.45, q 0/0.05, 1,000 episodes each"
    )
    model: str = "models/rearrange-continuous"
    sizes: tuple[int, ...] = (2, 4, 8, 16)
    ps: tuple[float, ...] = (0.2, 0.45)
    qs: tuple[float, ...] = (0.0, 0.05)
    episodes: int = 1000
    grid: int = 10
    check: bool = True
    """check every decision against the expert's rule"""

    def run(self, out: Path, workers: int = 2, log: Log = print) -> str:
        from neuroplanner.evaluation import rearrange_continuous as C

        model = _model(self.model)
        t0, load0 = time.time(), os.getloadavg()
        rows = C.table(
            model,
            sizes=self.sizes,
            ps=self.ps,
            qs=self.qs,
            episodes=self.episodes,
            grid=self.grid,
            workers=workers,
            check=self.check,
        )
        for r in rows:
            log(f"{r['condition']}: {r['success']} %")
        return _write(self, out, rows, C.table_markdown(rows), t0, load0)


@dataclass(frozen=True)
class PandaSwap:
    """The Panda swap table: ``models/swap-memory`` and the expert (200 episodes) and pyperplan
    replanning (50) at p 0.2 and 0.45, shield off, seeds from 10,000."""

    name: str = "panda-swap"
    description: str = (
        "the swap on the simulated Panda (README): models/swap-memory, the expert, pyperplan, "
        "p 0.2/0.45, 200 episodes (pyperplan 50); needs pybullet"
    )
    run_model: str = "models/swap-memory"
    ps: tuple[float, ...] = (0.2, 0.45)
    episodes: int = 200
    baselines: tuple[str, ...] = ("expert", "pyperplan")
    baseline_episodes: int = 50
    rearrange: str = ""
    """the rearrangement planner on the same episodes ('': left out, as in the README's table;
    ``models/rearrange`` gives docs/panda-rearrange.md's swap row)"""

    def config(self) -> Any:
        from neuroplanner.evaluation.panda import PandaTableConfig

        return PandaTableConfig(
            run=self.run_model,
            ps=self.ps,
            episodes=self.episodes,
            baselines=self.baselines,
            baseline_episodes=self.baseline_episodes,
            rearrange=self.rearrange,
        )

    def run(self, out: Path, workers: int = 2, log: Log = print) -> str:
        from neuroplanner.evaluation import panda
        from neuroplanner.world.panda import require_pybullet

        require_pybullet()
        cfg = self.config()
        if cfg.run != "expert":
            _model(cfg.run)
        t0, load0 = time.time(), os.getloadavg()
        res = panda.panda_table(cfg)
        return _write(self, out, res["rows"], res["markdown"], t0, load0)


@dataclass(frozen=True)
class PandaRearrangeTable:
    """The Panda rearrangement table's first rows: ``models/rearrange`` without and with the
    motion planner's feedback, the expert and pyperplan, N 4 and 8 at p 0.2 and 0.45, 50
    episodes each, the same seeds (from 30,000) for every planner."""

    name: str = "panda-rearrange"
    description: str = (
        "the rearrangement on the simulated Panda (README): models/rearrange with and without "
        "feedback, the expert, pyperplan, N 4/8, p 0.2/0.45, 50 episodes; needs pybullet"
    )
    run_model: str = "models/rearrange"
    cubes: tuple[int, ...] = (4, 8)
    ps: tuple[float, ...] = (0.2, 0.45)
    episodes: int = 50
    worlds: tuple[str, ...] = ("panda",)
    planners: tuple[str, ...] = ("model", "model+feedback", "expert", "pyperplan")
    seed: int = 30_000
    """seed of episode 0 (the README's rows of the current world: 10,000)"""

    def config(self) -> Any:
        from neuroplanner.evaluation.panda_rearrange import PandaRearrangeConfig

        return PandaRearrangeConfig(
            run=self.run_model,
            cubes=self.cubes,
            ps=self.ps,
            episodes=self.episodes,
            worlds=self.worlds,
            planners=self.planners,
            seed=self.seed,
        )

    def run(self, out: Path, workers: int = 2, log: Log = print) -> str:
        from neuroplanner.evaluation import panda_rearrange
        from neuroplanner.world.panda import require_pybullet

        require_pybullet()
        cfg = self.config()
        _model(cfg.run)
        t0, load0 = time.time(), os.getloadavg()
        res = panda_rearrange.rearrange_table(cfg, progress=True)
        return _write(self, out, res["rows"], res["markdown"], t0, load0)


WITHOUT_PYPERPLAN = ("model", "model+feedback", "expert")
PUBLISHED: dict[str, NamedExperiment] = {
    e.name: e
    for e in (
        RearrangeTable(),
        RearrangeCrowded(),
        RearrangeContinuous(),
        PandaSwap(),
        PandaRearrangeTable(),
        PandaRearrangeTable(
            name="panda-rearrange-obstacles",
            description="the Panda rearrangement with 2 obstacles and one on the buffer "
            "(README, docs/panda-rearrange.md): N 4/8, p 0.2, 50 episodes; needs pybullet",
            cubes=(4, 8),
            ps=(0.2,),
            worlds=("panda-obstacles",),
            planners=WITHOUT_PYPERPLAN,
        ),
        PandaRearrangeTable(
            name="panda-rearrange-cycle",
            description="the Panda rearrangement, cycle tasks, an obstacle on the buffer "
            "(README, docs/panda-rearrange.md): N 2/4, p 0.2, 50 episodes; needs pybullet",
            cubes=(2, 4),
            ps=(0.2,),
            worlds=("panda-obstacles-cycle",),
            planners=WITHOUT_PYPERPLAN,
        ),
        # the README's Panda table of the current world (docs/panda.md, docs/panda-rearrange.md,
        # "Results in the issue 19 world"): each the `neuroplanner panda ...` line it names
        PandaSwap(
            name="panda-swap-50",
            description="the README's Panda swap row: models/swap-memory alone, p 0.2/0.45, "
            "50 episodes from seed 10,000; needs pybullet",
            episodes=50,
            baselines=(),
            baseline_episodes=200,  # the verb's default, as the README's command ran (unused)
        ),
        PandaRearrangeTable(
            name="panda-feedback-p0.2",
            description="the README's Panda rearrangement rows at p 0.2: models/rearrange with "
            "feedback, N 8, without and with q 0.05 pushes, 10 episodes from seed 10,000; "
            "needs pybullet",
            cubes=(8,),
            ps=(0.2,),
            episodes=10,
            worlds=("panda", "panda-pushed"),
            planners=("model+feedback",),
            seed=10_000,
        ),
        PandaRearrangeTable(
            name="panda-feedback-p0.45",
            description="the README's Panda rearrangement row at p 0.45: models/rearrange with "
            "feedback, N 8, 20 episodes from seed 10,000; needs pybullet",
            cubes=(8,),
            ps=(0.45,),
            episodes=20,
            planners=("model+feedback",),
            seed=10_000,
        ),
        PandaRearrangeTable(
            name="panda-perception",
            description="the README's Panda perception row: models/rearrange with feedback, "
            "N 4, p 0.45, true poses / camera / randomized / both, 10 episodes from seed "
            "10,000; needs pybullet",
            cubes=(4,),
            ps=(0.45,),
            episodes=10,
            worlds=("panda", "panda-camera", "panda-random", "panda-camera-random"),
            planners=("model+feedback",),
            seed=10_000,
        ),
    )
}
