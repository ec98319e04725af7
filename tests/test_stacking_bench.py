"""The IPC 2023 table on one tiny task: every number is there and the plan is validated."""

from __future__ import annotations

from pathlib import Path

from neuroplanner.experiments.ipc2023 import IpcConfig, markdown, run_table


def test_table_on_one_task(tmp_path: Path) -> None:
    cfg = IpcConfig(sets=("easy",), ids=(2,), peers=(), big_sizes=(), closed_loop_p=(), lb_rounds=5)
    res = run_table(cfg, tmp_path / "out", log=lambda m: None)
    s = res["summary"]
    assert s["tasks"] == 1 and s["coverage"] == 1
    row = res["tasks"][0]
    assert row["lb"] <= row["lb_strong"] <= row["cost"] and row["valid"]
    assert res["closed_loop"] == []
    assert (tmp_path / "out" / "results.json").exists()
    assert "quality" in markdown(res)


def test_reproduce_dispatches_the_ipc_table(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from neuroplanner.experiments import ipc2023, registry

    seen = []
    monkeypatch.setattr(
        ipc2023,
        "run_table",
        lambda cfg, out, log: seen.append(out) or {"summary": {}, "big": [], "closed_loop": []},
    )
    monkeypatch.setattr(ipc2023, "peer_rows", lambda exp, out, log: None)
    monkeypatch.setattr(ipc2023, "markdown", lambda res: "table")
    monkeypatch.setattr(ipc2023, "write_text", lambda path, text: None)
    assert registry.reproduce(["ipc2023-blocksworld"], tmp_path) == "table\ntable\ntable"
    assert seen == [
        tmp_path / "ipc2023-blocksworld" / p for p in ("blocksworld", "expert", "us-greedy")
    ]
