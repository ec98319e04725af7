"""The IPC 2023 table's peers: a tiny task through each, the limits, the validator, the kept
file, and the WL-GOOSE-style peer's fit and search."""

from __future__ import annotations

import json
import sys
from dataclasses import asdict
from pathlib import Path

import pytest

from neuroplanner.errors import NeuroplannerError
from neuroplanner.experiments import ipc2023_peers as peers
from neuroplanner.experiments.ipc2023_peers import PeerConfig, cached, concat, merge, run_peers
from neuroplanner.world.stacking import ipc2023
from neuroplanner.world.stacking.pddl_io import read_task, validate
from neuroplanner.world.stacking.state import apply, is_goal

P01 = "testing/easy/p01.pddl"  # 5 blocks, best known 10


def _task(tmp_path: Path, blocks: int = 5) -> tuple[Path, Path]:
    dom, prob = tmp_path / "domain.pddl", tmp_path / "p.pddl"
    dom.write_text(ipc2023.DOMAIN_TEXT)
    prob.write_text(ipc2023.problem_text(blocks, 1, 1007, "testing/easy"))
    return dom, prob


def test_classical_peers_solve_a_small_task_with_valid_plans(tmp_path: Path) -> None:
    pytest.importorskip("pyperplan")
    pytest.importorskip("up_fast_downward")
    dom, prob = _task(tmp_path)
    cfg = PeerConfig(peers=("lama", "gbfs-ff"))
    res = run_peers(cfg, dom, [(P01, prob, 5)], log=lambda m: None)
    row = res["tasks"][0]
    for p in ("lama", "gbfs-ff"):
        assert row[p]["valid"] and row[p]["cost"] >= 10 and 0 < row[p]["quality"] <= 1
        assert res["summary"][p]["easy"]["solved"] == 1
    assert res["runs"][0]["complete"] and res["runs"][0]["peers"] == ["lama", "gbfs-ff"]


def test_a_peer_over_its_cpu_limit_is_stopped_and_said_so(tmp_path: Path) -> None:
    pytest.importorskip("pyperplan")
    dom, prob = _task(tmp_path, blocks=60)  # pyperplan grounds it in more than 1 s
    cfg = PeerConfig(peers=("gbfs-ff",), limits_s=(("gbfs-ff", 1.0),))
    res = peers.run_peer("gbfs-ff", dom, prob, cfg, tmp_path)
    assert not res["solved"] and res["why"] == "out of time"


def test_a_wrong_plan_is_caught_by_the_validator(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    def fake(domain: Path, problem: Path, work: Path, cfg: PeerConfig) -> tuple[list[str], Path]:
        plan = work / "fake.plan"
        return [sys.executable, "-c", f"open({str(plan)!r}, 'w').write('(pickup b1)\\n')"], plan

    monkeypatch.setitem(peers.PEERS, "fake", fake)
    dom, prob = _task(tmp_path)
    cfg = PeerConfig(peers=("fake",), limits_s=(("fake", 5.0),))
    row = run_peers(cfg, dom, [(P01, prob, 5)], log=lambda m: None)["tasks"][0]["fake"]
    assert row["valid"] is False and row["quality"] == 0.0 and row["why"].startswith("invalid")


def _kept(peer: str, limit: float, cost: int) -> dict:  # type: ignore[type-arg]
    cfg = PeerConfig(peers=(peer,), limits_s=((peer, limit),))
    tasks = [
        {"task": P01, "blocks": 5, "best_known": 10, peer: {"cost": cost, "valid": True,
                                                            "quality": 10 / cost}},
        {"task": "testing/hard/p01.pddl", "blocks": 160, "best_known": 600,
         peer: {"why": "out of time"}},
    ]  # fmt: skip
    return {"config": asdict(cfg), "runs": [{"peers": [peer]}], "tasks": tasks}


def test_kept_runs_merge_and_are_taken_back_only_under_the_same_limits(tmp_path: Path) -> None:
    both = merge(_kept("lama", 20.0, 20), _kept("gbfs-ff", 10.0, 40))
    assert both["config"]["peers"] == ["lama", "gbfs-ff"]
    assert both["summary"]["lama"]["all"] == {
        "tried": 2, "solved": 1, "quality": 0.5, "sum_cost": 20, "sum_best_known": 10,
        "max_blocks_solved": 5,
    }  # fmt: skip
    assert both["summary"]["gbfs-ff"]["hard"]["solved"] == 0
    path = tmp_path / "kept.json"
    path.write_text(json.dumps(both))
    same = PeerConfig(peers=("lama", "gbfs-ff"), limits_s=(("gbfs-ff", 10.0), ("lama", 20.0)))
    got = cached(path, same, [P01])
    assert got is not None and [r["task"] for r in got["tasks"]] == [P01]
    assert got["summary"]["lama"]["all"]["tried"] == 1
    other = PeerConfig(peers=("lama",), limits_s=(("lama", 30.0),))
    assert cached(path, other, [P01]) is None  # another limit: run again
    assert cached(path, same, ["testing/medium/p01.pddl"]) is None  # a task it lacks
    assert "| lama | 20, 8192 | easy | 1/1 | 0.50 |" in peers.markdown(got)


def test_a_run_split_over_processes_joins_in_the_tracks_order() -> None:
    whole = _kept("lama", 20.0, 20)
    hard, easy = ({**whole, "tasks": [t]} for t in whole["tasks"][::-1])
    joined = concat([hard, easy])
    assert [t["task"] for t in joined["tasks"]] == [t["task"] for t in whole["tasks"]]
    assert len(joined["runs"]) == 2 and joined["summary"]["lama"]["all"]["tried"] == 2
    with pytest.raises(NeuroplannerError, match="different"):
        concat([whole, _kept("lama", 30.0, 20)])


def test_gbfs_finds_a_valid_plan_with_any_heuristic(tmp_path: Path) -> None:
    from neuroplanner.baselines.wlgoose import gbfs

    dom, prob = _task(tmp_path, blocks=7)
    task = read_task(dom, prob).task
    plan = gbfs(task, lambda s: sum(b != g for b, g in zip(s.below, task.goal, strict=True)))
    assert plan is not None
    s = task.init
    for a in plan:
        s = apply(s, a)
    assert is_goal(task, s)


def test_wl_peer_fits_and_plans_through_its_command(tmp_path: Path) -> None:
    pytest.importorskip("wlplan")
    from neuroplanner.baselines.wlgoose import train

    rec = train(tmp_path / "m", ids=(15, 16, 17), log=lambda m: None)
    assert rec["tasks"] == 3 and rec["features"] > 0
    assert (tmp_path / "m" / "model.json").is_file()
    dom, prob = _task(tmp_path)
    cfg = PeerConfig(peers=("wl-gbfs",), wl_model=str(tmp_path / "m"))
    res = peers.run_peer("wl-gbfs", dom, prob, cfg, tmp_path)
    assert res["solved"], res
    assert validate(dom, prob, res["text"]) is None
