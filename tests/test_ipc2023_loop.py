"""``reproduce ipc2023-loop``: the README's closed-loop rows by name, and its table."""

from __future__ import annotations

import json
from dataclasses import asdict, replace
from pathlib import Path

from neuroplanner.experiments import registry
from neuroplanner.experiments.ipc2023_loop import IpcLoopExperiment, loop_markdown

DOCS = Path(__file__).resolve().parents[1] / "docs" / "stacking-loop-ipc2023.json"
LOOP = ("policy", "sets", "ids", "q", "closed_loop_p", "closed_loop_episodes", "seed")
LOOP += ("closed_loop_max_blocks", "closed_loop_expert_max_blocks", "closed_loop_only")


def test_the_runs_are_those_behind_the_published_rows() -> None:
    kept = json.loads(DOCS.read_text())
    runs = dict(registry.NAMED["ipc2023-loop"].runs)  # type: ignore[attr-defined]
    assert set(runs) == set(kept)
    for tag, cfg in runs.items():
        want = kept[tag]["config"]
        assert {k: asdict(cfg)[k] for k in LOOP} == {
            k: tuple(v) if isinstance(v, list) else v for k, v in want.items() if k in LOOP
        }


def test_the_table_sums_runs_and_pools_per_p() -> None:
    kept = json.loads(DOCS.read_text())
    cols = kept["em-0.2"]["columns"]
    runs = [
        {"closed_loop": [{**c, "tasks": [dict(zip(cols, t, strict=True)) for t in c["tasks"]]}]}
        for r in kept.values()
        for c in r["closed_loop"]
    ]
    table = loop_markdown(runs)
    assert "| hard | 0.2 | 90 | 90 | 96.73 % |" in table
    assert "| easy | 0.45 | 300 | 300 | 99.01 % |" in table
    assert "| **all** | 0.45 | 690 | 690 | 99.57 % |" in table


def test_a_tiny_run_writes_its_table(tmp_path: Path) -> None:
    (tag, cfg), *_ = IpcLoopExperiment().runs
    tiny = (tag, replace(cfg, policy="gn1", sets=("easy",), ids=(1,), closed_loop_episodes=2))
    exp = IpcLoopExperiment(runs=(tiny,))
    table = exp.run(tmp_path, log=lambda m: None)
    assert "| easy | 0.2 | 2 | 2 |" in table and "| **all** | 0.2 | 2 | 2 |" in table
    rec = json.loads((tmp_path / "results-ipc2023-loop.json").read_text())
    assert rec[tag]["closed_loop"][0]["tasks"][0][:4] == ["testing/easy/p01.pddl", 5, 2, 2]
