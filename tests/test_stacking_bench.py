"""The IPC 2023 table on one tiny task: every number is there and the plan is validated."""

from __future__ import annotations

from pathlib import Path

from neuroplanner.experiments.ipc2023 import IpcConfig, markdown, run_table


def test_table_on_one_task(tmp_path: Path) -> None:
    cfg = IpcConfig(
        sets=("easy",), ids=(2,), peers=(), big_sizes=(), closed_loop_p=(0.2,), lb_rounds=5
    )
    res = run_table(cfg, tmp_path / "out", log=lambda m: None)
    s = res["summary"]
    assert s["tasks"] == 1 and s["coverage"] == 1
    row = res["tasks"][0]
    assert row["lb"] <= row["lb_strong"] <= row["cost"] and row["valid"]
    assert res["closed_loop"][0]["episodes"] == 1
    assert (tmp_path / "out" / "results.json").exists()
    assert "quality" in markdown(res)
