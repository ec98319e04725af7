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
    assert row["cpu_seconds"] >= 0 and "| easy (1) |" in markdown(res)  # time by set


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


def test_closed_loop_alone_per_set_with_its_bounds(tmp_path: Path) -> None:
    cfg = IpcConfig(
        policy="gn1",
        sets=("easy",),
        ids=(1, 3),  # 5 and 6 blocks
        closed_loop_p=(0.45,),
        closed_loop_episodes=2,
        closed_loop_expert_max_blocks=5,
        closed_loop_only=True,
    )
    res = run_table(cfg, tmp_path / "out", log=lambda m: None)
    assert res["tasks"] == [] and res["big"] == []
    (c,) = res["closed_loop"]
    assert (
        c["set"] == "easy" and c["episodes"] == 4 and [r["episodes"] for r in c["tasks"]] == [2, 2]
    )
    # the expert runs on the same seeds, on the one task of <= 5 blocks only
    assert c["paired_episodes"] == 2 and c["paired_steps"] > 0 and c["expert_steps"] > 0
    assert [r["expert_steps"] is None for r in c["tasks"]] == [False, True]
    assert c["paired_steps"] == c["tasks"][0]["steps"] < c["steps"]
    assert c["success"] == 4 and 0 < c["clopper_pearson_lo"] < 100 * 0.05 ** (1 / 4) + 1e-9
    assert "| easy | 0.45 |" in markdown(res) and "coverage" not in markdown(res)
