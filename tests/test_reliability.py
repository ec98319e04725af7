"""Issue 9, library level: never lose a user's file, never hang, never answer bad input with a
traceback. Each test reproduces one finding (it fails on the code before the fix)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch
from races import race

from neuroplanner.data.dataset import GenConfig, generate, load, save
from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import atomic_path
from neuroplanner.networks.config import Architecture, ModelConfig
from neuroplanner.online.planner import load_planner
from neuroplanner.training.checkpoint import (
    FORMAT,
    load_model,
    load_tensors,
    read_meta,
    save_checkpoint,
)
from neuroplanner.training.train import LAST, TrainConfig, train
from neuroplanner.world.env import CubeSwap

ROOT = Path(__file__).resolve().parents[1]
SRC = str(ROOT / "src")
MODEL = ROOT / "models" / "swap-memory"
CLI = [sys.executable, "-c", "import sys; from neuroplanner.cli import main; sys.exit(main())"]


def _cfgs(ds, epochs: int = 3, **train_kw):
    model = ModelConfig.build(ds.spec, Architecture(layers=1, units=8))
    return model, TrainConfig(batch_size=8, epochs=epochs, seed=1, **train_kw)


# --- 1. overwrite replaces only what this program wrote -------------------------------------------
def test_overwrite_never_deletes_a_directory_that_is_not_a_dataset(tmp_path: Path) -> None:
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "thesis.tex").write_text("my thesis")
    with pytest.raises(NeuroplannerError, match="not a neuroplanner dataset") as e:
        save(generate(GenConfig(episodes=10)), notes, overwrite=True)
    assert "pass --overwrite" not in str(e.value)
    assert (notes / "thesis.tex").read_text() == "my thesis"


def test_overwrite_of_a_dataset_holding_a_users_file_is_refused(tmp_path: Path) -> None:
    d = tmp_path / "d"
    save(generate(GenConfig(episodes=10)), d)
    (d / "README.txt").write_text("notes")
    with pytest.raises(NeuroplannerError, match="also holds other files"):
        save(generate(GenConfig(episodes=10, seed=1)), d, overwrite=True)
    assert (d / "README.txt").read_text() == "notes"


@pytest.mark.parametrize("name", ["config.json", "metrics.csv"])
def test_train_never_overwrites_a_users_config_or_metrics(
    tiny_data: Path, tmp_path: Path, name: str
) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / name).write_text("my own file")
    ds = load(tiny_data)
    with pytest.raises(NeuroplannerError, match=f"holds {name}, which is not from a neuroplanner"):
        train(ds, out, *_cfgs(ds, epochs=1))
    assert (out / name).read_text() == "my own file"
    (out / name).rename(out / "mine.txt")  # a file by another name is left alone, beside the run
    train(ds, out, *_cfgs(ds, epochs=1))
    assert (out / "mine.txt").read_text() == "my own file" and (out / "best.safetensors").exists()


# --- 2. one writer per output ---------------------------------------------------------------------
def _hold_lock(out: Path) -> subprocess.Popen:
    code = textwrap.dedent(
        f"""
        import sys, time
        from neuroplanner.io import output_lock
        with output_lock({str(out)!r}):
            print("locked", flush=True)
            time.sleep(30)
        """
    )
    env = {**os.environ, "PYTHONPATH": SRC}
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, env=env)
    assert p.stdout is not None and p.stdout.readline().strip() == "locked"
    return p


def test_a_second_writer_is_refused_while_the_first_holds_the_output(
    tmp_path: Path, tiny_data: Path
) -> None:
    out = tmp_path / "d"
    holder = _hold_lock(out)
    try:
        with pytest.raises(NeuroplannerError, match="another neuroplanner command is writing"):
            save(generate(GenConfig(episodes=10)), out)
        ds = load(tiny_data)
        with pytest.raises(NeuroplannerError, match="another neuroplanner command is writing"):
            train(ds, out, *_cfgs(ds, epochs=1))
    finally:
        holder.kill()
        holder.wait()
    assert not out.exists()
    save(generate(GenConfig(episodes=10)), out)  # the lock died with its holder
    assert load(out).meta["episodes"] == 10
    assert sorted(os.listdir(tmp_path)) == ["d"]  # no lock file left behind


def test_two_generate_processes_into_one_out_never_both_succeed(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": SRC}
    for trial in range(3):
        out = tmp_path / f"d{trial}"
        cmds = [
            [*CLI, "generate", "--out", str(out)] + ["--episodes", "3000", "--seed", str(s)]
            for s in (1, 2)
        ]
        winner_seed = race(cmds, env)
        assert load(out).meta["seed"] == winner_seed  # the winner's dataset, whole


def test_two_train_processes_into_one_out_never_mix_or_both_succeed(
    tiny_data: Path, tmp_path: Path
) -> None:
    env = {**os.environ, "PYTHONPATH": SRC, "OMP_NUM_THREADS": "1"}
    out = tmp_path / "r"
    cmds = [
        [*CLI, "train", "--data", str(tiny_data), "--out", str(out), "--layers", "1"]
        + ["--units", "8", "--epochs", "3", "--batch-size", "8", "--seed", str(s)]
        for s in (1, 2)
    ]
    winner = race(cmds, env)
    config = json.loads((out / "config.json").read_text())
    assert config["train"]["seed"] == winner  # one run, whole: config and weights agree
    assert read_meta(out)["train"]["seed"] == winner
    assert read_meta(out / LAST)["train"]["seed"] == winner


def test_two_train_processes_through_a_symlink_never_mix_or_both_succeed(
    tiny_data: Path, tmp_path: Path
) -> None:
    """Issue 22 row 5: the lock is taken where the link points, so ``--out x`` and ``--out
    alias`` (a link to x) are one output (before: both exited 0, once with a mixed folder)."""
    env = {**os.environ, "PYTHONPATH": SRC, "OMP_NUM_THREADS": "1"}
    (tmp_path / "x").mkdir()
    (tmp_path / "alias").symlink_to("x")
    cmds = [
        [*CLI, "train", "--data", str(tiny_data), "--out", str(tmp_path / name), "--layers", "1"]
        + ["--units", "8", "--epochs", "3", "--batch-size", "8", "--seed", str(s)]
        for name, s in (("x", 1), ("alias", 2))
    ]
    winner = race(cmds, env)
    out = tmp_path / "x"
    assert json.loads((out / "config.json").read_text())["train"]["seed"] == winner
    assert read_meta(out)["train"]["seed"] == winner
    assert read_meta(out / LAST)["train"]["seed"] == winner
    assert sorted(os.listdir(tmp_path)) == ["alias", "x"]  # no lock file, no temp left


def test_two_rearrangement_generates_into_one_out_never_both_succeed(tmp_path: Path) -> None:
    """The rearrangement world's dataset: one winner, its dataset whole, and the loser leaves
    nothing (not even an empty folder); one of the two writes through a symlink."""
    from neuroplanner.training.rearrange import load_decisions

    env = {**os.environ, "PYTHONPATH": SRC, "OMP_NUM_THREADS": "1"}
    (tmp_path / "alias").symlink_to("x")  # dangling until a winner makes x
    cmds = [
        [*CLI, "generate", "--task", "rearrange", "--out", str(tmp_path / name), "--cubes"]
        + ["1-2", "--random-states", "300", "--expert-episodes", "20", "--seed", str(s)]
        for name, s in (("x", 1), ("alias", 2))
    ]
    winner = race(cmds, env)
    _, meta = load_decisions(tmp_path / "x")
    assert meta["config"]["seed"] == winner
    assert sorted(os.listdir(tmp_path)) == ["alias", "x"]
    assert sorted(os.listdir(tmp_path / "x")) == ["decisions.safetensors", "meta.json"]


def test_two_rearrangement_trains_into_one_out_never_mix_or_both_succeed(tmp_path: Path) -> None:
    """The rearrangement model: one winner whose weights and config agree (they are written
    together through a temp directory), one through a symlink."""
    from neuroplanner.training.rearrange import load

    env = {**os.environ, "PYTHONPATH": SRC, "OMP_NUM_THREADS": "1"}
    (tmp_path / "alias").symlink_to("x")
    small = ["--cubes", "1,2", "--random-states", "50", "--expert-episodes", "5"]
    cmds = [
        [*CLI, "train", "--task", "rearrange", "--out", str(tmp_path / name), *small]
        + ["--dagger-rounds", "0", "--steps", "2", "--seed", str(s)]
        for name, s in (("x", 1), ("alias", 2))
    ]
    winner = race(cmds, env)
    _, meta = load(tmp_path / "x")
    assert meta["train"]["seed"] == winner
    assert sorted(os.listdir(tmp_path)) == ["alias", "x"]


# --- 3. no hang -----------------------------------------------------------------------------------
def test_resampling_gives_up_with_the_expected_length_instead_of_hanging() -> None:
    with pytest.raises(NeuroplannerError, match=r"expected episode length is 3434\.3 steps"):
        generate(GenConfig(episodes=3000, p=0.97))
    ds = generate(GenConfig(episodes=50, p=0.6, maxlen=30, seed=1))  # p 0.6: 27.25 steps, fits
    assert ds.meta["episodes"] == 50


# --- 4. resume and leftovers ----------------------------------------------------------------------
def test_resume_after_a_kill_between_checkpoint_and_history(
    tiny_data: Path, tmp_path: Path
) -> None:
    ds = load(tiny_data)
    mc, tc = _cfgs(ds, epochs=3)
    train(ds, tmp_path / "full", mc, tc)
    cut = tmp_path / "cut"
    train(ds, cut, mc, tc, stop_after=2)
    hist = json.loads((cut / "metrics.json").read_text())
    (cut / "metrics.json").write_text(json.dumps(hist[:1]))  # the epoch-2 history write was lost
    (cut / f".{LAST}.np-tmp-0badf00d").write_bytes(b"half a checkpoint")
    (cut / "my-notes.txt").write_text("mine")
    summary = train(ds, cut, mc, tc, resume=True)
    assert summary["epochs"] == 3
    a, b = load_tensors(tmp_path / "full" / LAST), load_tensors(cut / LAST)
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert len(json.loads((cut / "metrics.json").read_text())) == 3
    assert not any(".np-tmp-" in n for n in os.listdir(cut))
    assert (cut / "my-notes.txt").read_text() == "mine"


def test_a_save_killed_between_its_renames_is_recovered(tmp_path: Path) -> None:
    d = tmp_path / "d"
    first = generate(GenConfig(episodes=10, seed=1))
    save(first, d)
    os.replace(d, tmp_path / ".d.old")  # as a kill after the first rename leaves it
    half = tmp_path / ".d.np-tmp-12345678"
    half.mkdir()
    (half / "obs.npy").write_bytes(b"half")
    (tmp_path / "keep.txt").write_text("mine")
    with pytest.raises(NeuroplannerError, match="already holds a dataset"):
        save(generate(GenConfig(episodes=10, seed=2)), d)  # restores, then refuses
    assert load(d).meta["seed"] == 1
    assert sorted(os.listdir(tmp_path)) == ["d", "keep.txt"]


def test_atomic_write_leaves_the_old_file_when_the_writer_fails(tmp_path: Path) -> None:
    target = tmp_path / "f.json"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("new, half")
        raise RuntimeError("killed")
    assert target.read_text() == "old" and os.listdir(tmp_path) == ["f.json"]


# --- 5. non-finite values -------------------------------------------------------------------------
def _nan_checkpoint(run: Path, dest: Path) -> Path:
    from safetensors.torch import save_file

    tensors = load_tensors(run)
    k = next(iter(tensors))
    tensors[k] = torch.full_like(tensors[k], math.nan)
    meta = read_meta(run)
    save_file(tensors, str(dest), metadata={"neuroplanner": json.dumps(meta)})
    return dest


def test_nan_weights_are_refused_at_load_and_at_save(tiny_run: Path, tmp_path: Path) -> None:
    bad = _nan_checkpoint(tiny_run, tmp_path / "nan.safetensors")
    with pytest.raises(NeuroplannerError, match="NaN or inf"):
        load_model(bad)
    with pytest.raises(NeuroplannerError, match="NaN or inf"):
        load_planner(bad)
    tensors = {"model.w": torch.tensor([1.0, math.inf])}
    with pytest.raises(NeuroplannerError, match="refusing to save"):
        save_checkpoint(tmp_path / "inf.safetensors", tensors, {})
    assert not (tmp_path / "inf.safetensors").exists()


def test_onnx_parity_fails_on_nan_outputs(tiny_run: Path) -> None:
    pytest.importorskip("onnxruntime")
    from neuroplanner.online.export import Stepper, _rel_err, parity

    assert _rel_err(np.array([math.nan]), np.array([math.nan])) == math.inf
    model, _ = load_model(tiny_run)
    with torch.no_grad():
        next(model.parameters()).fill_(math.nan)

    class Same:  # an "onnx session" that returns exactly torch's (NaN) outputs
        def run(self, _names, feed):
            st = Stepper(model)
            ins = [torch.from_numpy(v) for v in feed.values()]
            return [t.numpy() for t in st(*ins)]

    assert parity(Stepper(model), Same(), ["obs", "h", "c", "first_obs", "seen"]) == math.inf


def test_nan_loss_weight_is_refused_and_a_diverging_run_stops_naming_the_epoch(
    tiny_data: Path, tmp_path: Path
) -> None:
    ds = load(tiny_data)
    mc, _ = _cfgs(ds)
    with pytest.raises(NeuroplannerError, match="finite number"):
        train(ds, tmp_path / "a", mc, TrainConfig(weights=(("action", math.nan),)))
    with pytest.raises(NeuroplannerError, match="unknown head 'actoin'"):
        train(ds, tmp_path / "b", mc, TrainConfig(weights=(("actoin", 1.0),)))
    huge = TrainConfig(batch_size=8, epochs=3, weights=(("action", 1e38), ("arg_x", 1e38)))
    with pytest.raises(NeuroplannerError, match=r"diverged in epoch 1"):
        train(ds, tmp_path / "c", mc, huge)
    assert not (tmp_path / "c" / "best.safetensors").exists()


# --- 6. impossible observations -------------------------------------------------------------------
IMPOSSIBLE = [
    ([3, 4, 5, 6, 1, -1, -1], "every cube is on the table"),  # gripper 1, both cubes down
    ([-1, -1, 5, 6, 0, -1, -1], "a cube is missing"),  # gripper 0, a cube missing
    ([3, 4, 3, 4, 0, 1, 1], "two cubes stand on one cell"),
    ([-1, -1, -1, -1, 1, -1, -1], "more than one cube is held"),
    ([-1, 4, 5, 6, 0, 1, 1], "neither on a cell nor held"),
    ([3, 4, 5, 6, 0, 3, 4], "stands on the temp cell"),
    ([-1, -1, 5, 6, 1, 0, 0], "while a cube is held"),
    ([3, 4, 5, 6, 0, 2, -1], "shown only in part"),
    ([math.nan, 4, 5, 6, 0, 1, 1], "finite"),
    ([math.inf, 4, 5, 6, 0, 1, 1], "finite"),
    ([1e40, 4, 5, 6, 0, 1, 1], "too large for float32"),
    ([3, 4, 5, 6, 0, 1], "shape"),
    ("3456011", "vector of 7 numbers"),
    (["a", 4, 5, 6, 0, 1, 1], "numbers"),
    (None, "vector of 7 numbers"),
    ({"A": (3, 4), "B": (3, 4), "temp": (1, 1)}, "two cubes stand on one cell"),
    ({"A": (math.nan, 4), "B": (1, 2), "temp": (1, 1)}, "finite"),
    ({"A": (3,), "B": (1, 2), "temp": (1, 1)}, "pair of numbers"),
    ({"A": "34", "B": (1, 2), "temp": (1, 1)}, "pair of numbers"),
    ({"A": (True, 4), "B": (1, 2), "temp": (1, 1)}, "pair of numbers"),
    ({"A": (3, 4), "B": (-1, -1), "temp": (1, 1)}, "not on the 10x10 grid"),
    ({"A": (3, 4), "B": (1, 2), "temp": (1, 1), "held": "A"}, "no position exactly when"),
]


@pytest.mark.parametrize("obs,match", IMPOSSIBLE)
def test_impossible_or_malformed_observations_raise_neuroplanner_error(
    obs: object, match: str
) -> None:
    planner = load_planner(MODEL)
    with pytest.raises(NeuroplannerError, match=match):
        planner.act(obs)


def test_a_temp_cell_after_t0_starts_a_new_episode_and_a_first_obs_needs_it() -> None:
    fresh = load_planner(MODEL)
    reused = load_planner(MODEL)
    env = CubeSwap(p=0.3)
    obs, _ = env.reset(seed=1)
    for _ in range(3):  # play part of an episode, then start another without reset()
        obs, *_ = env.step(reused.act(obs))
    obs2, _ = env.reset(seed=2)
    assert reused.act(obs2) == fresh.act(obs2)
    mid = obs.copy()
    mid[-2:] = -1
    fresh.reset()
    with pytest.raises(NeuroplannerError, match="must show the temp cell"):
        fresh.act(mid)
    batch = load_planner(MODEL, batch=2)
    batch.act_batch(np.stack([obs2, obs2]))
    with pytest.raises(NeuroplannerError, match="call reset"):
        batch.act_batch(np.stack([obs2, obs2]))


def test_the_vector_and_batch_checks_agree_on_random_rows() -> None:
    from neuroplanner.world.domain import Domain
    from neuroplanner.world.encoding import Encoding
    from neuroplanner.world.observation import _plain_ok, bad_rows, row_problem

    rng = np.random.default_rng(0)
    for cont in (False, True):
        enc = Encoding(Domain(4, cont))
        vals = [-1.0, 0.0, 0.5, 1.0, 2.0, 3.0, 4.0] if not cont else [-1.0, 0.0, 0.1, 0.5, 1.0]
        obs = rng.choice(vals, size=(4000, 7)).astype(np.float32)
        obs[:, 4] = rng.choice([0.0, 1.0, 0.5], size=4000, p=[0.45, 0.45, 0.1])
        want = np.array([row_problem(enc, r.tolist()) is not None for r in obs])
        assert (bad_rows(enc, obs) == want).all()
        assert 0 < want.sum() < len(want)
        if not cont:  # the hot path's fast yes is exact on the grid
            fast = np.array([_plain_ok(r.tolist(), 4) for r in obs])
            assert (fast == ~want).all()


def test_every_generated_observation_is_accepted() -> None:
    from neuroplanner.world.observation import bad_rows

    for cont in (False, True):
        ds = generate(GenConfig(episodes=200, p=0.4, continuous=cont, seed=5))
        enc = ds.config.encoding
        obs = np.asarray(ds.arrays["obs"])[np.asarray(ds.arrays["mask"])]
        assert not bad_rows(enc, obs).any()


# --- 7. bad values and headers (library level) ----------------------------------------------------
def test_negative_seed_and_zero_threads_are_user_errors(tiny_data: Path, tmp_path: Path) -> None:
    with pytest.raises(NeuroplannerError, match="seed"):
        generate(GenConfig(seed=-1))
    ds = load(tiny_data)
    mc, _ = _cfgs(ds)
    with pytest.raises(NeuroplannerError, match="threads"):
        train(ds, tmp_path / "r", mc, TrainConfig(threads=0))
    with pytest.raises(NeuroplannerError, match="seed"):
        train(ds, tmp_path / "r", mc, TrainConfig(seed=-1))


def _rewrite_header(run: Path, dest: Path, edit) -> Path:
    meta = read_meta(run)
    edit(meta)
    from safetensors.torch import save_file

    save_file(load_tensors(run), str(dest), metadata={"neuroplanner": json.dumps(meta)})
    return dest


@pytest.mark.parametrize(
    "edit,match",
    [
        (lambda m: m.pop("encoding"), "missing keys \\['encoding'\\]"),
        (lambda m: m.update(surprise=1), "unknown keys \\['surprise'\\]"),
        (lambda m: m["model"].pop("heads"), "must have n_input, heads"),
        (lambda m: m["model"].update(colour="red"), "must have n_input, heads"),
        (lambda m: m["encoding"].update(grid=20), "does not fit the model"),
        (lambda m: m["encoding"].update(kind="chess"), "unknown task"),
        (lambda m: m["model"].update(units=10**6), "units is 1000000"),
        (lambda m: m["model"].update(units=32), "does not fit its model config"),
        (lambda m: m["model"].update(layers="3"), "layers is '3'"),
    ],
)
def test_checkpoint_headers_are_checked_before_anything_is_allocated(
    tiny_run: Path, tmp_path: Path, edit, match: str
) -> None:
    bad = _rewrite_header(tiny_run, tmp_path / "bad.safetensors", edit)
    with pytest.raises(NeuroplannerError, match=match):
        load_model(bad)


def test_the_header_format_string_is_required(tiny_run: Path, tmp_path: Path) -> None:
    bad = _rewrite_header(tiny_run, tmp_path / "b.safetensors", lambda m: m.update(format="x"))
    with pytest.raises(NeuroplannerError, match=FORMAT):
        load_model(bad)


@pytest.mark.parametrize(
    "edit,match",
    [
        (lambda m: m["config"].update(grid=20), "does not match its checksum"),
        (lambda m: m.pop("splits"), "missing keys"),
        (lambda m: m.update(extra=1), "unknown keys"),
        (lambda m: m["config"].pop("grid"), "does not match its checksum"),
    ],
)
def test_meta_json_edits_are_refused(tiny_data: Path, tmp_path: Path, edit, match: str) -> None:
    import shutil

    d = tmp_path / "d"
    shutil.copytree(tiny_data, d)
    meta = json.loads((d / "meta.json").read_text())
    edit(meta)
    (d / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(NeuroplannerError, match=match):
        load(d)


def test_an_edit_that_also_fixes_the_checksum_still_meets_the_config_checks(
    tiny_data: Path, tmp_path: Path
) -> None:
    import shutil

    from neuroplanner.data.dataset import meta_checksum

    d = tmp_path / "d"
    shutil.copytree(tiny_data, d)
    meta = json.loads((d / "meta.json").read_text())
    meta["config"]["colour"] = "red"
    meta["meta_sha256"] = meta_checksum(meta)
    (d / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(NeuroplannerError, match="unknown \\['colour'\\]"):
        load(d)


# --- 9. conventions -------------------------------------------------------------------------------
def test_planner_actions_are_in_the_env_action_space() -> None:
    planner = load_planner(MODEL)
    env = CubeSwap(p=0.4)
    obs, _ = env.reset(seed=4)
    for _ in range(30):
        act = planner.act(obs)
        assert env.action_space.contains(act)
        obs, _, term, trunc, _ = env.step(act)
        if term or trunc:
            break
    from neuroplanner.world.domain import pick, place

    assert not env.action_space.contains(pick(2))
    assert not env.action_space.contains(place(3.5, 1.0))
    assert not env.action_space.contains(place(10.0, 1.0))
    assert env.action_space.contains(env.action_space.sample())


def test_output_lock_is_reentrant_within_one_command(tmp_path: Path) -> None:
    from neuroplanner.io import output_lock

    with output_lock(tmp_path / "x"), output_lock(tmp_path / "x"):
        assert (tmp_path / ".x.lock").exists()
    assert not (tmp_path / ".x.lock").exists()


def test_the_shipped_model_loads_by_name_from_anywhere(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # not the repository root: the name resolves inside the package
    planner = load_planner("swap-memory")
    assert str(planner.act({"A": (3, 4), "B": (7, 1), "held": None, "temp": (0, 9)})) == "PickA()"
    with pytest.raises(
        NeuroplannerError, match="no checkpoint or model at no-such-model: no such file"
    ):
        load_planner("no-such-model")
    with pytest.raises(NeuroplannerError, match="shipped model of that name is `swap-memory`"):
        load_planner("models/swap-memory")  # a repository path, missing here: the bare name


def test_evaluate_progress_chunks_give_the_same_predictions(
    tiny_run: Path, tiny_data: Path
) -> None:
    from neuroplanner.evaluation.metrics import predictions
    from neuroplanner.training.tensors import to_batch

    model, _ = load_model(tiny_run)
    ds = generate(GenConfig(episodes=250, seed=4, split=(0.0, 0.0, 1.0)))
    batch = to_batch(ds, "test")  # 250 episodes: three chunks of 100 against one of 1024
    a, b = predictions(model, batch), predictions(model, batch, progress="test")
    assert a.keys() == b.keys() and all((a[k] == b[k]).all() for k in a)
