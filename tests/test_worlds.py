"""The rollout worlds' registry (``evaluation.worlds.WORLDS``): which world a run goes to, and
each world's flags and views, read off one entry per world."""

from __future__ import annotations

import dataclasses

import pytest

from neuroplanner.errors import NeuroplannerError
from neuroplanner.evaluation import worlds

CASES = [
    # (run, its family, --world, flags given) -> world
    ("swap-memory", "swap", None, set(), "swap"),
    ("swap-memory", "swap", "grid", set(), "swap"),
    ("swap-memory", "swap", "panda", set(), "swap"),
    ("swap-memory", "swap", "rearrange", set(), "rearrange"),
    ("rearrange", "rearrange", None, set(), "rearrange"),
    ("rearrange", "rearrange", "grid", set(), "rearrange"),
    ("rearrange", "rearrange", "panda-obstacles-nofeedback", set(), "panda-rearrange"),
    ("rearrange", "rearrange", "rearrange-continuous", set(), "rearrange-continuous"),
    ("rearrange-continuous", "rearrange", None, set(), "rearrange-continuous"),
    ("rearrange-continuous", "rearrange", "rearrange", set(), "rearrange"),
    ("expert", None, None, set(), "swap"),
    ("expert", None, None, {"cubes"}, "rearrange"),
    ("expert", None, "grid", {"sweep_cubes"}, "rearrange"),
    ("expert", None, "panda-notidy-between", {"cubes"}, "panda-rearrange"),
    ("expert", None, "panda-notidy-between", set(), "swap"),
    ("expert", None, "two-arms", {"cubes"}, "two-arms"),
    ("runs/arms", "two-arms", None, set(), "two-arms"),
    ("runs/arms", "two-arms", "grid", set(), "swap"),
    ("runs/arms", "two-arms", "panda", set(), "swap"),
    ("runs/stack", "blocksworld", None, set(), "swap"),
]


@pytest.mark.parametrize(("run", "fam", "world", "given", "want"), CASES)
def test_each_run_goes_to_its_world(
    monkeypatch: pytest.MonkeyPatch,
    run: str,
    fam: str | None,
    world: str | None,
    given: set[str],
    want: str,
) -> None:
    import neuroplanner.training.checkpoint as checkpoint

    monkeypatch.setattr(checkpoint, "family", lambda path: fam)
    assert worlds.world_of(run, world, given) == want


def test_every_world_name_reaches_a_world_and_every_config_is_offered() -> None:
    named = {n for w in worlds.WORLDS.values() for n in w.names}
    assert named == set(worlds.WORLD_NAMES)
    assert {k: w.config for k, w in worlds.WORLDS.items()} == worlds.CONFIGS
    for w in worlds.WORLDS.values():
        assert dataclasses.is_dataclass(w.config)
        assert w.config.__dataclass_params__.frozen  # type: ignore[attr-defined]


def test_a_world_without_views_refuses_them_before_running() -> None:
    from pathlib import Path

    for kind, w in worlds.WORLDS.items():
        if w.views:
            continue
        with pytest.raises(NeuroplannerError, match=f"--gif is not available in the {kind}"):
            worlds.run_world(kind, "expert", None, gif=Path("x.gif"), plot=None, progress=False)
    no_views = {"panda-rearrange", "two-arms", "two-pandas"}
    assert {k for k, w in worlds.WORLDS.items() if not w.views} == no_views
