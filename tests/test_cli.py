"""Each verb once with a tiny budget, and the bad-input paths: one line, exit 2."""

from pathlib import Path

import pytest

from neuroplanner.cli import main


def run(capsys: pytest.CaptureFixture, *argv: str) -> tuple[int, str, str]:
    rc = main([str(a) for a in argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_generate_show_train_evaluate_rollout(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    d, r = tmp_path / "d", tmp_path / "r"
    rc, out, _ = run(capsys, "generate", "--out", d, "--episodes", "40", "--seed", "1")
    assert rc == 0 and "episodes 40" in out
    rc, out, _ = run(capsys, "show", d, "--episode", "0", "--plot", tmp_path / "len.png")
    assert rc == 0 and "PickA();" in out and (tmp_path / "len.png").exists()
    rc, out, _ = run(capsys, "show", d, "--json")
    assert rc == 0 and '"length"' in out
    rc, out, _ = run(
        capsys,
        "train",
        "--data",
        d,
        "--out",
        r,
        "--layers",
        "1",
        "--units",
        "8",
        "--epochs",
        "1",
        "--batch-size",
        "8",
    )
    assert rc == 0 and "best epoch 1" in out and (r / "curves_action.png").exists()
    rc, out, _ = run(capsys, "evaluate", r, "--data", d, "--no-long")
    assert rc == 0 and "action_acc" in out
    rc, out, _ = run(
        capsys,
        "rollout",
        r,
        "--episodes",
        "5",
        "--budget",
        "20",
        "--baseline",
        "expert",
        "--gif",
        tmp_path / "ep.gif",
    )
    assert rc == 0 and "| expert | p=0.2 | 5 | 100.0 |" in out and (tmp_path / "ep.gif").exists()
    rc, out, _ = run(capsys, "rollout", "expert", "--stress", "first-pick-x5", "--episodes", "3")
    assert rc == 0 and "first-pick-x5" in out


@pytest.mark.parametrize(
    "argv,match",
    [
        (["generate", "--out", "{t}/x", "--p", "1.5"], "failure probability"),
        (["generate", "--out", "{t}/x", "--maxlen", "5"], "too short"),
        (["generate", "--out", "{t}/x", "--grid", "2"], "grid size"),
        (["show", "{t}/missing"], "not a dataset"),
        (["evaluate", "{t}/missing"], "no run"),
        (["train", "--data", "{t}/missing", "--out", "{t}/r"], "no dataset"),
        (["reproduce", "nonsense", "--out", "{t}/o"], "unknown experiment"),
        (["rollout", "expert", "--budget", "0"], "at least 1"),
        (["rollout", "{t}/missing"], "no checkpoint"),
        (["export", "{t}/missing", "--onnx", "{t}/m.onnx"], "no checkpoint"),
        (["rollout", "expert", "--stress", "nope"], "unknown stress"),
    ],
)
def test_bad_input_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture, argv: list[str], match: str
) -> None:
    rc, _, err = run(capsys, *[a.format(t=tmp_path) for a in argv])
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and match in err


def test_existing_dataset_is_not_touched_without_overwrite(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    d = tmp_path / "d"
    run(capsys, "generate", "--out", d, "--episodes", "20")
    before = (d / "obs.npy").read_bytes()
    rc, _, err = run(capsys, "generate", "--out", d, "--episodes", "30")
    assert rc == 2 and "--overwrite" in err and (d / "obs.npy").read_bytes() == before


def test_zero_batch_size_is_refused_before_anything_is_written(
    tmp_path: Path,
    capsys: pytest.CaptureFixture,
    tiny_data: Path,
) -> None:
    rc, _, err = run(
        capsys, "train", "--data", tiny_data, "--out", tmp_path / "r", "--batch-size", "0"
    )
    assert rc == 2 and "batch size" in err and not (tmp_path / "r").exists()


def test_train_refuses_data_of_another_grid_for_evaluate(
    tmp_path: Path, capsys: pytest.CaptureFixture, tiny_run: Path
) -> None:
    d = tmp_path / "g5"
    run(capsys, "generate", "--out", d, "--episodes", "20", "--grid", "5")
    rc, _, err = run(capsys, "evaluate", tiny_run, "--data", d)
    assert rc == 2 and "does not match the model" in err


def test_every_verb_has_help(capsys: pytest.CaptureFixture) -> None:
    from neuroplanner.cli import VERBS

    for verb in VERBS:
        with pytest.raises(SystemExit) as e:
            main([verb, "--help"])
        assert e.value.code == 0
        assert "usage" in capsys.readouterr().out


def test_reproduce_tabulates_a_tiny_experiment(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    from neuroplanner.data.dataset import GenConfig
    from neuroplanner.experiments import registry as ex

    tiny = ex.Experiment(
        name="tiny",
        section="4.2.5",
        gen=GenConfig(episodes=40, seed=2),
        model={"core": "lstm", "layers": 1, "units": 8},
        train={"epochs": 1, "batch_size": 8},
        metrics=(
            ex._acc("test", "action_acc", ex.ACT, "97.3"),
            ex._acc("stepwise_test", "step_acc", "step"),
        ),
        group="beyond",
        closed_loop=(0.2,),
        closed_episodes=10,
    )
    monkeypatch.setitem(ex.EXPERIMENTS, "tiny", tiny)
    monkeypatch.setattr(ex, "SECTION_425", GenConfig(episodes=30, seed=5))
    monkeypatch.setattr(
        "neuroplanner.evaluation.metrics.long_set_config",
        lambda meta, episodes=1000: GenConfig(
            episodes=10, p=0.45, maxlen=100, seed=4, split=(0.0, 0.0, 1.0)
        ),
    )
    rc, out, _ = run(capsys, "reproduce", "tiny", "--out", tmp_path, "--jobs", "1")
    assert rc == 0 and "| tiny |" in out
    assert (tmp_path / "results-custom.md").exists()


def _train_tiny(capsys: pytest.CaptureFixture, data: Path, out: Path, *extra: str) -> int:
    flags = ["--layers", "1", "--units", "8", "--epochs", "1", "--batch-size", "8", *extra]
    return run(capsys, "train", "--data", data, "--out", out, *flags)[0]


def test_train_records_the_monitor_flag_and_refuses_an_unknown_one(
    tmp_path: Path, capsys: pytest.CaptureFixture, tiny_data: Path
) -> None:
    import json

    assert _train_tiny(capsys, tiny_data, tmp_path / "r", "--monitor", "all") == 0
    assert json.loads((tmp_path / "r/config.json").read_text())["train"]["monitor"] == "all"
    with pytest.raises(SystemExit) as e:
        main(["train", "--data", str(tiny_data), "--out", str(tmp_path / "x"), "--monitor", "foo"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and len(err.strip().splitlines()) == 1 and "'foo'" in err
    assert not (tmp_path / "x").exists()


def test_evaluate_without_data_scores_the_dataset_it_was_trained_on(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    import json

    d, r = tmp_path / "d", tmp_path / "r"
    run(capsys, "generate", "--out", d, "--episodes", "30", "--seed", "4")
    assert _train_tiny(capsys, d, r) == 0
    rc, out, _ = run(capsys, "evaluate", r, "--no-long")
    assert rc == 0 and out.startswith("[test] episodes 6 ") and "action_acc" in out
    rc, out, _ = run(capsys, "evaluate", r, "--no-long", "--json")
    assert rc == 0 and json.loads(out)["test"]["episodes"] == 6
    d.rename(tmp_path / "moved")
    rc, out, err = run(capsys, "evaluate", r, "--no-long")
    assert rc == 2 and out == "" and len(err.strip().splitlines()) == 1 and "is gone" in err


def test_evaluate_refuses_a_dataset_that_changed_since_training(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    d, r = tmp_path / "d", tmp_path / "r"
    run(capsys, "generate", "--out", d, "--episodes", "30", "--seed", "4")
    assert _train_tiny(capsys, d, r) == 0
    run(capsys, "generate", "--out", d, "--episodes", "30", "--seed", "5", "--overwrite")
    rc, _, err = run(capsys, "evaluate", r, "--no-long")
    assert rc == 2 and "has changed" in err


def test_python_m_neuroplanner_runs_the_cli_and_reports_its_version(
    capsys: pytest.CaptureFixture,
) -> None:
    import os
    import subprocess
    import sys

    import neuroplanner

    src = str(Path(neuroplanner.__file__).parents[1])
    env = {**os.environ, "PYTHONPATH": src + os.pathsep + os.environ.get("PYTHONPATH", "")}
    for mod in ("neuroplanner", "neuroplanner.cli"):
        done = subprocess.run(
            [sys.executable, "-m", mod, "--version"], capture_output=True, text=True, env=env
        )
        assert done.returncode == 0 and done.stdout == f"neuroplanner {neuroplanner.__version__}\n"
    done = subprocess.run(
        [sys.executable, "-m", "neuroplanner", "show", "--help"],
        capture_output=True,
        text=True,
        env=env,
    )
    assert done.returncode == 0 and done.stdout.startswith("usage: neuroplanner show")


def test_train_defaults_are_the_thesis_setup() -> None:
    """`train --layers 3 --units 50` with every other flag left alone is the thesis's §4.2.5
    run, as `reproduce discrete-p0.2-3x50` trains it (but for the seed), on the data
    `generate` makes by default (but for the seed)."""
    from dataclasses import replace

    from neuroplanner.cli import build_parser
    from neuroplanner.cli.train import configs
    from neuroplanner.data.dataset import GenConfig
    from neuroplanner.experiments.registry import DEFAULT_TRAIN, EXPERIMENTS
    from neuroplanner.networks.config import Architecture
    from neuroplanner.training.config import TrainConfig

    args = build_parser().parse_args(
        ["train", "--data", "d", "--out", "r", "--layers", "3", "--units", "50"]
    )
    e = EXPERIMENTS["discrete-p0.2-3x50"]
    arch, train = configs(args)
    assert arch == Architecture(**e.model)
    thesis = TrainConfig(**{**DEFAULT_TRAIN, **e.train, "seed": e.gen.seed})
    assert train == replace(thesis, seed=0) == TrainConfig()
    assert replace(e.gen, seed=0) == GenConfig()
