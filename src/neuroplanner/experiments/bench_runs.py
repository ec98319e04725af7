"""The README figures a bench script makes, by name: ``neuroplanner reproduce NAME --out DIR``
runs the script with the settings of the published run (from the repository root, where
``bench/`` and ``models/`` are), each command's output under ``DIR/NAME/``, and writes
``results-NAME.md`` (the commands, their wall time and output's tail) and ``results-NAME.json``.

These are the figures whose work lives in a bench script rather than a library function
(docs/reproduce.md): the stacking done scan and the own 1,000- / 2,000-block plans, the atoms
encoder on the grid, the two Pandas, and reinforcement learning from reward.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from neuroplanner.errors import NeuroplannerError
from neuroplanner.experiments.published import Log, NamedExperiment, _write


@dataclass(frozen=True)
class BenchRun:
    """One figure: the bench commands of its published run (``{out}`` is the run's folder)."""

    name: str
    description: str
    commands: tuple[tuple[str, ...], ...]
    """each a script under ``bench/`` and its arguments"""

    def argv(self, out: Path) -> list[list[str]]:
        """The commands with ``{out}`` filled in, each run by this Python."""
        return [
            [sys.executable, *(a.replace("{out}", str(out)) for a in cmd)] for cmd in self.commands
        ]

    def run(self, out: Path, workers: int = 2, log: Log = print) -> str:
        t0, load0 = time.time(), os.getloadavg()
        for cmd in self.commands:
            if not Path(cmd[0]).is_file():
                raise NeuroplannerError(
                    f"{self.name} runs {cmd[0]}, which is not here: run from the repository root"
                )
        folder = Path(out) / self.name
        folder.mkdir(parents=True, exist_ok=True)
        env = {**os.environ, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
        rows, lines = [], [f"{self.description}", ""]
        for argv in self.argv(folder):
            log("$ " + " ".join(argv[1:]))
            t = time.time()
            done = subprocess.run(argv, capture_output=True, text=True, env=env)
            tail = (done.stdout + done.stderr).strip().splitlines()[-20:]
            rows.append({"command": argv[1:], "rc": done.returncode, "wall_s": time.time() - t})
            lines += ["```", "$ " + " ".join(argv[1:]), *tail, "```", ""]
            if done.returncode != 0:
                raise NeuroplannerError(
                    f"{self.name}: {argv[1]} exited {done.returncode}: {tail[-1] if tail else ''}"
                )
        return _write(self, out, rows, "\n".join(lines), t0, load0)


RUNS = (
    BenchRun(
        "stacking-scan",
        "the stacking planner's Done on unsolved random states at 10, 100 and 488 blocks",
        (
            (
                "bench/bench_stacking_planner.py",
                "--parts",
                "scan",
                "--scan-sizes",
                "10,100,488",
                "--scan-states",
                "1000000,1000000,10000",
                "--out",
                "{out}",
            ),
        ),
    ),
    BenchRun(
        "stacking-big",
        "the stacking planner's own 1,000- and 2,000-block plans: CPU s, validity, cost/expert",
        (
            (
                "bench/bench_stacking_engines.py",
                "--ipc-ids",
                "",
                "--sizes",
                "1000,2000",
                "--engines",
                "incremental",
                "--validate",
                "--bound",
                "--out",
                "{out}",
            ),
        ),
    ),
    BenchRun(
        "atoms-grid",
        "the atoms encoder (models/rearrange-atoms) beside the relational design on the grid",
        (
            (
                "bench/bench_atoms_grid.py",
                "--cells",
                "4:10,16:10,64:16,128:16",
                "--episodes",
                "200",
                "--episodes-large",
                "50",
                "--out",
                "{out}/atoms-grid.json",
            ),
        ),
    ),
    BenchRun(
        "two-pandas",
        "two Pandas on one table, N 8, p 0.2, 30 episodes: the expert and models/two-arms",
        (
            (
                "bench/bench_two_pandas.py",
                "--episodes",
                "30",
                "--model",
                "two-arms",
                "--out",
                "{out}/bench.json",
            ),
        ),
    ),
    BenchRun(
        "rl-swap",
        "MaskablePPO with the cell policy on the swap, p 0.2, to 95 % (examples/sb3_ppo.py)",
        (
            (
                "bench/bench_rl.py",
                "--world",
                "swap",
                "--algo",
                "maskable",
                "--policy",
                "cells",
                "--steps",
                "1000000",
                "--eval-every",
                "20000",
                "--episodes",
                "100",
                "--stop-at",
                "0.95",
                "--out",
                "{out}/rl-swap.json",
            ),
        ),
    ),
    BenchRun(
        "rl-mix",
        "RelCellNet from reward on N 2-4 (seed 0), then tested at N 16 and 64, 1,000 episodes",
        (
            (
                "bench/bench_rl.py",
                "--world",
                "mix",
                "--algo",
                "maskable",
                "--policy",
                "relcells",
                "--steps",
                "300000",
                "--eval-every",
                "10000",
                "--episodes",
                "50",
                "--stop-at",
                "0.98",
                "--out",
                "{out}/rl-mix-relcells.json",
                "--save",
                "{out}/rl-mix-net",
            ),
            (
                "bench/rl_sizes.py",
                "--net",
                "{out}/rl-mix-net",
                "--episodes",
                "1000",
                "--out",
                "{out}/rl-sizes-s0.json",
            ),
        ),
    ),
)
BENCH_RUNS: dict[str, NamedExperiment] = {e.name: e for e in RUNS}
