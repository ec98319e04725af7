"""The published tables beyond the swap as named experiments: each runs at a tiny size and
writes its JSON and markdown, their defaults are the published settings, and the CLI lists
them and refuses what does not apply (one line, exit 2)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from neuroplanner.cli import main
from neuroplanner.experiments import published as P
from neuroplanner.experiments import registry

QUIET = {"workers": 1, "log": lambda m: None}


def _cli(capsys: pytest.CaptureFixture, *argv: object) -> tuple[int, str, str]:
    rc = main([str(a) for a in argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def _record(out: Path, name: str) -> dict:
    assert (out / f"results-{name}.md").read_text().startswith("| planner")
    return json.loads((out / f"results-{name}.json").read_text())


def test_every_published_table_is_a_named_experiment() -> None:
    want = {
        "rearrange-table",
        "rearrange-crowded",
        "rearrange-continuous",
        "panda-swap",
        "panda-rearrange",
        "panda-swap-50",
        "panda-feedback-p0.2",
        "panda-feedback-p0.45",
        "panda-perception",
    }
    assert want <= set(registry.NAMED)
    assert not set(registry.NAMED) & set(registry.EXPERIMENTS)
    for name, e in registry.NAMED.items():
        assert e.name == name and e.description and "\n" not in e.description


def test_defaults_are_the_published_settings() -> None:
    from neuroplanner.evaluation import rearrange as R
    from neuroplanner.evaluation import rearrange_continuous as C
    from neuroplanner.evaluation.panda_rearrange import REARRANGE_PLANNERS

    table = P.RearrangeTable()
    assert table.sizes == R.SEEN + R.UNSEEN and (table.ps, table.qs) == (R.TABLE_P, R.TABLE_Q)
    assert table.conditions() == R.table_conditions()  # 1,000 episodes, the swap at p 0.6
    crowded = P.RearrangeCrowded()
    assert crowded.sizes == P.CROWDED and crowded.ps == (0.2, 0.45) and crowded.episodes == 1000
    assert all(c.task == "rearrange" for c in crowded.conditions())
    cont = P.RearrangeContinuous()
    assert (cont.sizes, cont.ps, cont.qs, cont.episodes) == (C.SIZES, C.TABLE_P, C.TABLE_Q, 1000)
    swap = P.PandaSwap().config()
    assert (swap.ps, swap.episodes, swap.baselines, swap.baseline_episodes) == (
        (0.2, 0.45),
        200,
        ("expert", "pyperplan"),
        50,
    )
    assert swap.seed == 10_000 and not swap.shield
    panda = P.PandaRearrangeTable().config()
    assert (panda.cubes, panda.ps, panda.episodes) == ((4, 8), (0.2, 0.45), 50)
    assert panda.planners == REARRANGE_PLANNERS and panda.seed == 30_000
    for name, world, cubes in (
        ("panda-rearrange-obstacles", "panda-obstacles", (4, 8)),
        ("panda-rearrange-cycle", "panda-obstacles-cycle", (2, 4)),
    ):
        cfg = registry.NAMED[name].config()  # type: ignore[attr-defined]
        assert (cfg.worlds, cfg.cubes, cfg.ps, cfg.episodes) == ((world,), cubes, (0.2,), 50)
        assert cfg.planners == ("model", "model+feedback", "expert")


README_PANDA = [  # the README's Panda table of the current world: each row's command
    ("panda-swap-50", "table", "--ps 0.2,0.45 --episodes 50 --baselines= --rearrange="),
    (
        "panda-feedback-p0.2",
        "rearrange",
        "--worlds panda,panda-pushed --cubes 8 --ps 0.2 --episodes 10 --planners model+feedback "
        "--seed 10000",
    ),
    (
        "panda-feedback-p0.45",
        "rearrange",
        "--cubes 8 --ps 0.45 --episodes 20 --planners model+feedback --seed 10000",
    ),
    (
        "panda-perception",
        "rearrange",
        "--worlds panda,panda-camera,panda-random,panda-camera-random --cubes 4 --ps 0.45 "
        "--episodes 10 --planners model+feedback --seed 10000",
    ),
]


@pytest.mark.parametrize(("name", "verb", "argv"), README_PANDA)
def test_the_readme_panda_rows_are_their_commands_by_name(name: str, verb: str, argv: str) -> None:
    import argparse

    from neuroplanner.cli.flags import add_flags, build
    from neuroplanner.evaluation.panda import PandaTableConfig
    from neuroplanner.evaluation.panda_rearrange import PandaRearrangeConfig

    cls = PandaTableConfig if verb == "table" else PandaRearrangeConfig
    parser = argparse.ArgumentParser()
    add_flags(parser, cls)
    cfg = build(cls, parser.parse_args(argv.split()))  # what `neuroplanner panda VERB` builds
    assert registry.NAMED[name].config() == cfg  # type: ignore[attr-defined]


def test_rearrange_table_tiny(tmp_path: Path) -> None:
    e = replace(
        registry.NAMED["rearrange-table"],
        sizes=((2, 10),),
        ps=(0.2,),
        qs=(0.05,),
        episodes=4,
        swap_episodes=3,
    )
    e.run(tmp_path, **QUIET)
    rec = _record(tmp_path, "rearrange-table")
    assert rec["config"]["episodes"] == 4 and rec["config"]["model"] == "models/rearrange"
    got = {(r["condition"], r["planner"]): r["episodes"] for r in rec["rows"]}
    assert got == {
        ("N=2 G=10 p=0.2 q=0.05", "rearrange"): 4,
        ("N=2 G=10 p=0.2 q=0.05", "expert"): 4,
        ("swap p=0.6 q=0.0", "rearrange"): 3,
        ("swap p=0.6 q=0.0", "expert"): 3,
    }
    assert all(r["success"] == 100.0 for r in rec["rows"])


def test_rearrange_crowded_tiny_through_the_cli(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    tiny = replace(P.RearrangeCrowded(), sizes=((7, 3),), ps=(0.2,), qs=(0.0,), episodes=3)
    monkeypatch.setitem(registry.NAMED, "rearrange-crowded", tiny)
    rc, out, _ = _cli(capsys, "reproduce", "rearrange-crowded", "--out", tmp_path, "--jobs", "1")
    assert rc == 0 and f"wrote {tmp_path}/results-rearrange-crowded.md" in out
    rows = _record(tmp_path, "rearrange-crowded")["rows"]
    assert [(r["n_cubes"], r["grid"], r["planner"]) for r in rows] == [
        (7, 3, "rearrange"),
        (7, 3, "expert"),
    ]


def test_rearrange_continuous_tiny(tmp_path: Path) -> None:
    e = replace(P.RearrangeContinuous(), sizes=(2,), ps=(0.2,), qs=(0.0,), episodes=3)
    md = e.run(tmp_path, **QUIET)
    (row,) = _record(tmp_path, "rearrange-continuous")["rows"]
    assert row["episodes"] == 3 and row["n_cubes"] == 2 and "models/rearrange-continuous" in md


@pytest.mark.parametrize(
    "name",
    ["panda-rearrange", "panda-rearrange-obstacles", "panda-rearrange-cycle", "panda-perception"],
)
def test_panda_rearrange_tiny(tmp_path: Path, name: str) -> None:
    pytest.importorskip("pybullet")
    full = registry.NAMED[name]
    e = replace(  # type: ignore[type-var]
        full,
        cubes=(2,),
        ps=(0.2,),
        episodes=1,
        planners=("expert",),
        worlds=full.worlds[-1:],  # type: ignore[attr-defined]
    )
    e.run(tmp_path, **QUIET)
    (row,) = _record(tmp_path, name)["rows"]
    assert (row["planner"], row["cubes"], row["episodes"]) == ("expert", 2, 1)
    assert row["world"] == full.worlds[-1]  # type: ignore[attr-defined]


def test_panda_swap_tiny(tmp_path: Path) -> None:
    pytest.importorskip("pybullet")
    e = replace(P.PandaSwap(), run_model="expert", ps=(0.2,), episodes=1, baselines=())
    e.run(tmp_path, **QUIET)
    (row,) = _record(tmp_path, "panda-swap")["rows"]
    assert (row["planner"], row["world"], row["p"]) == ("expert", "panda", 0.2)


def test_a_missing_model_is_one_line(tmp_path: Path) -> None:
    from neuroplanner.errors import NeuroplannerError

    e = replace(P.RearrangeContinuous(), model=str(tmp_path / "none"), episodes=1)
    with pytest.raises(NeuroplannerError, match="no model at"):
        e.run(tmp_path / "o", **QUIET)
    assert not (tmp_path / "o").exists()


def test_list_names_every_experiment(capsys: pytest.CaptureFixture) -> None:
    rc, out, _ = _cli(capsys, "reproduce", "--list")
    lines = out.splitlines()
    assert rc == 0 and len(lines) == len(registry.EXPERIMENTS) + len(registry.NAMED)
    for name, e in registry.NAMED.items():
        assert any(ln.startswith(name + " ") and e.description in ln for ln in lines)


@pytest.mark.parametrize(
    "argv,match",
    [
        (["reproduce", "no-such-table", "--out", "{t}/o"], "unknown experiment 'no-such-table'"),
        (["reproduce", "rearrange-table"], "needs --out"),
        (["reproduce", "panda-swap", "--out", "{t}/o", "--seeds", "2"], "apply to the swap"),
        (["reproduce", "rearrange-table", "--out", "{t}/o", "--backend", "ray"], "apply to the"),
    ],
)
def test_refusals_are_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture, argv: list[str], match: str
) -> None:
    rc, out, err = _cli(capsys, *[a.replace("{t}", str(tmp_path)) for a in argv])
    assert rc == 2 and out == "" and match in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()
