"""The Panda's interpenetration row as a named experiment: ``neuroplanner reproduce
panda-contact --out DIR`` (the settings of the README's row and docs/panda.md; needs pybullet)."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

from neuroplanner.experiments.published import Log, NamedExperiment, _write


@dataclass(frozen=True)
class PandaContact:
    """The expert's rearrangement episodes, N 4, p 0.45, every simulator step probed for the
    deepest contact; the same seeds with the earlier contact settings beside it."""

    name: str = "panda-contact"
    description: str = (
        "deepest interpenetration on the simulated Panda, every simulator step of 10 "
        "episodes (N 4, p 0.45), default and earlier contact settings; needs pybullet"
    )
    cubes: int = 4
    p: float = 0.45
    episodes: int = 10
    seed: int = 30_000
    legacy: bool = True

    def run(self, out: Path, workers: int = 2, log: Log = print) -> str:
        from neuroplanner.evaluation.panda_contact import ContactConfig, contact_table

        t0, load0 = time.time(), os.getloadavg()
        cfg = ContactConfig(self.cubes, self.p, self.episodes, self.seed, self.legacy)
        res = contact_table(cfg)
        return _write(self, out, res["rows"], res["markdown"], t0, load0)


PANDA_CONTACT: dict[str, NamedExperiment] = {e.name: e for e in (PandaContact(),)}
