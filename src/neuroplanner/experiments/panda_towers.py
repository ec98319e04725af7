"""The Panda towers table as a named experiment: ``neuroplanner reproduce panda-towers --out DIR``
(the settings of docs/panda-towers.md's table; needs pybullet)."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from neuroplanner.experiments.published import Log, NamedExperiment, _write


@dataclass(frozen=True)
class PandaTowers:
    """The shipped blocksworld planner building and unbuilding towers of up to 5 of 8 cubes on
    the simulated Panda, p 0.2, 100 episodes seeded from 40,000."""

    name: str = "panda-towers"
    description: str = (
        "the blocksworld planner's towers on the simulated Panda (docs/panda-towers.md): "
        "8 cubes, towers up to 5, p 0.2, 100 episodes; needs pybullet"
    )
    run_model: str = "blocksworld"
    episodes: int = 100
    p: float = 0.2
    seed: int = 40_000
    cubes: int = 8

    def config(self) -> Any:
        from neuroplanner.evaluation.panda_towers import PandaTowersConfig

        return PandaTowersConfig(
            run=self.run_model, episodes=self.episodes, p=self.p, seed=self.seed, cubes=self.cubes
        )

    def run(self, out: Path, workers: int = 2, log: Log = print) -> str:
        from neuroplanner.evaluation.panda_towers import towers_table

        t0, load0 = time.time(), os.getloadavg()
        res = towers_table(self.config(), progress=True)
        return _write(self, out, res["rows"], res["markdown"], t0, load0)


PANDA_TOWERS: dict[str, NamedExperiment] = {e.name: e for e in (PandaTowers(),)}
