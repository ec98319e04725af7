"""The rearrangement world through the CLI: rollout (one condition, the sweep over N, the GIF)
and train --task rearrange, with the bad combinations (one line, exit 2)."""

import json
from pathlib import Path

import pytest

from neuroplanner.cli import main
from neuroplanner.evaluation.rearrange import grid_condition, rollout

TINY = (
    "--random-states",
    "200",
    "--expert-episodes",
    "10",
    "--dagger-rounds",
    "1",
    "--dagger-episodes",
    "5",
    "--steps",
    "5",
    "--batch",
    "16",
)


def run(capsys: pytest.CaptureFixture, *argv: object) -> tuple[int, str, str]:
    rc = main([str(a) for a in argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_rollout_json_is_the_library_record(capsys: pytest.CaptureFixture) -> None:
    rc, out, _ = run(
        capsys,
        *("rollout", "models/rearrange", "--cubes", "16", "--grid", "8", "--p", "0.45"),
        *("--disturb", "0.05", "--episodes", "6", "--json"),
    )
    assert rc == 0
    rec = json.loads(out)
    want = rollout("models/rearrange", grid_condition(16, 8, 0.45, 0.05, 6))
    for k in ("success", "ci_low", "steps_over_expert", "failures_total", "disturbances_total"):
        assert rec[k] == want[k]
    assert rec["n_cubes"] == 16 and rec["grid"] == 8 and rec["q"] == 0.05


def test_a_rearrangement_rollout_takes_any_seed_and_budget(capsys: pytest.CaptureFixture) -> None:
    """Seed 10,000 is seed 10,000 (no value of a flag stands for "the default"), and a budget
    of 5 steps truncates every episode of 4 misplaced cubes."""
    argv = ("rollout", "--world", "rearrange", "expert", "--cubes", "4", "--episodes", "3")
    rc, out, _ = run(capsys, *argv, "--seed", "10000", "--json")
    rec = json.loads(out)
    assert rc == 0 and rec["seed"] == 10_000
    assert (
        rec["success"] == rollout("expert", grid_condition(4, 10, 0.2, 0.0, 3, 10_000))["success"]
    )
    rc, out, _ = run(capsys, *argv, "--json")
    assert rc == 0 and json.loads(out)["seed"] == 7_000_000  # the harness's own EVAL_SEED
    rc, out, _ = run(capsys, *argv, "--budget", "5", "--p", "0", "--json")
    rec = json.loads(out)
    assert rc == 0 and rec["budget"] == 5 and rec["success"] == 0.0


def test_the_world_configs_seed_where_their_harnesses_do() -> None:
    from neuroplanner.evaluation import rearrange_continuous
    from neuroplanner.evaluation.rearrange import EVAL_SEED
    from neuroplanner.evaluation.worlds import ContinuousRollout, RearrangeRollout

    assert RearrangeRollout().seed == EVAL_SEED
    assert ContinuousRollout().seed == rearrange_continuous.EVAL_SEED


def test_bare_name_resolves_to_the_shipped_model(capsys: pytest.CaptureFixture) -> None:
    rc, out, _ = run(capsys, "rollout", "rearrange", "--cubes", "3", "--episodes", "4")
    assert rc == 0 and "| rearrange | N=3 G=10 p=0.2 q=0.0 | 4 |" in out


def test_rollout_expert_table_and_gif(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from PIL import Image

    gif = tmp_path / "ep.gif"
    rc, out, err = run(
        capsys, "rollout", "expert", "--cubes", "8", "--p", "0.3", "--episodes", "3", "--gif", gif
    )
    assert rc == 0 and "| expert | N=8 G=10 p=0.3 q=0.0 | 3 | 100.0 |" in out
    with Image.open(gif) as im:
        assert im.n_frames > 8  # at least two primitives per misplaced cube, plus the start
    assert f"wrote {gif}" in err


def test_sweep_cubes_writes_the_plot(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    png = tmp_path / "sweep.png"
    rc, out, _ = run(
        capsys, "rollout", "expert", "--sweep-cubes", "--episodes", "1", "--plot", png, "--json"
    )
    rec = json.loads(out)
    assert rc == 0 and png.stat().st_size > 1000
    assert [r["n_cubes"] for r in rec["rows"]][-1] == 128 and rec["latency"]


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (("rollout", "swap-memory", "--cubes", "4"), "--cubes does not apply to the swap world"),
        (("rollout", "rearrange", "--no-shield"), "--no-shield does not apply to the rearrange"),
        (("rollout", "rearrange", "--world", "rearrange", "--stress", "all"), "--stress does"),
        (("rollout", "rearrange-continuous", "--budget", "50"), "--budget does not apply"),
        (("rollout", "swap-memory", "--world", "rearrange"), "holds no rearrangement model"),
        (("rollout", "/nonexistent/models/rearrange", "--cubes", "2"), "no such path"),
        (("rollout", "expert", "--cubes", "4", "--budget", "0"), "--budget must be in"),
        (("rollout", "expert", "--cubes", "4", "--disturb", "1.0"), "must lie in [0, 1)"),
        (("rollout", "expert", "--cubes", "4", "--disturb", "-0.1"), "must lie in [0, 1)"),
        (("rollout", "expert", "--cubes", "0"), "at least one cube"),
        (("rollout", "expert", "--cubes", "16", "--grid", "4"), "do not fit a 4x4 grid"),
        (("rollout", "rearrange", "--sweep"), "--sweep does not apply to the rearrange world"),
        (("rollout", "expert", "--sweep-cubes"), "give --plot"),
        (("export", "rearrange", "--onnx", "x"), "rearrange is a rearrangement model"),
        (("generate", "--task", "rearrange", "--random-states", "-1", "--out", "x"), "at least 0"),
        (("train", "--task", "rearrange", "--batch", "0", "--out", "x"), "at least 1"),
        (("evaluate", "models/rearrange"), "is a rearrangement model"),
        (("evaluate", "rearrange"), "rearrange is a rearrangement model"),
        (
            ("train", "--task", "rearrange", "--out", "x", "--cubes", "2,3", "--design", "flat"),
            "exactly one cube count",
        ),
    ],
)
def test_bad_combinations_are_one_line_exit_2(
    argv: tuple[str, ...], says: str, capsys: pytest.CaptureFixture, tmp_path: Path
) -> None:
    argv = tuple(str(tmp_path / a) if a == "x" else a for a in argv)
    rc, out, err = run(capsys, *argv)
    assert rc == 2 and out == "" and says in err and len(err.strip().splitlines()) == 1


def test_train_rearrange_then_rollout_it(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out_dir = tmp_path / "m"
    argv = ("train", "--task", "rearrange", "--out", out_dir, "--seed", "5", "--design", "deepset")
    rc, out, _ = run(capsys, *argv, *TINY)
    assert rc == 0 and "deepset, seed 5" in out
    meta = json.loads((out_dir / "config.json").read_text())
    assert meta["train"]["seed"] == 5 and meta["train"]["steps"] == 5
    assert meta["model"]["design"] == "deepset"
    weights = (out_dir / "weights.safetensors").read_bytes()
    rc, _, err = run(capsys, *argv, *TINY)  # a model is never overwritten
    assert rc == 2 and "already holds files" in err
    assert (out_dir / "weights.safetensors").read_bytes() == weights
    again = tmp_path / "m2"
    rc, _, _ = run(capsys, *argv[:4], again, *argv[5:], *TINY)
    assert rc == 0 and (again / "weights.safetensors").read_bytes() == weights  # same seed
    rc, out, _ = run(capsys, "rollout", out_dir, "--cubes", "2", "--episodes", "3", "--json")
    assert rc == 0 and json.loads(out)["episodes"] == 3


def test_train_swap_still_needs_data(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    rc, _, err = run(capsys, "train", "--out", tmp_path / "r")
    assert rc == 2 and "--data is required" in err
    rc, _, err = run(capsys, "train", "--task", "rearrange", "--resume", "--out", tmp_path / "r")
    assert rc == 2 and "--resume does not apply to --task rearrange" in err


def test_generate_decisions_then_train_on_them(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    import numpy as np

    from neuroplanner.training.rearrange import RearrangeConfig, initial_data, load_decisions
    from neuroplanner.world.domain import Domain

    d = tmp_path / "d"
    gen = ("generate", "--task", "rearrange", "--cubes", "1-3", "--grid", "6", "--p", "0.2")
    small = ("--random-states", "60", "--expert-episodes", "6", "--seed", "2")
    rc, out, _ = run(capsys, *gen, "--out", d, *small)
    assert rc == 0 and "cubes 1,2,3, grid 6" in out
    got, meta = load_decisions(d)
    cfg = RearrangeConfig(seed=2, cubes=(1, 2, 3), grid=6, random_states=60, expert_episodes=6)
    want = initial_data(cfg, Domain(6), np.random.default_rng(2))
    assert meta["decisions"] == len(want) == len(got) > 60
    for g, w in zip(got, want, strict=True):  # states and optimal-action labels round-trip
        assert g.task == w.task and g.state == w.state and (g.label == w.label).all()
    rc, _, err = run(capsys, *gen, "--out", d, *small)
    assert rc == 2 and "already holds files" in err
    m = tmp_path / "m"
    rc, out, _ = run(capsys, "train", "--task", "rearrange", "--data", d, "--out", m, *TINY)
    assert rc == 0 and f"{len(want)} decisions" not in out  # DAgger added its own states
    meta = json.loads((m / "config.json").read_text())
    assert meta["train"]["grid"] == 6 and meta["record"]["data"] == str(d)
    assert meta["record"]["phases"][0]["decisions"] == len(want)
    rc, _, err = run(capsys, "train", "--task", "rearrange", "--data", tmp_path, "--out", m)
    assert rc == 2 and "holds no decision dataset" in err
