"""Every bad input of issue 9 (and more), as data: what is run, the exit code and message it
must get, and what must stay on disk. ``tests/test_errors.py`` runs each row;
``python tests/error_cases.py`` prints the table of ``docs/errors.md`` from real runs.

A row is a CLI command (run in-process, in a scratch directory holding the fixtures below) or a
call of the Python API (``planner.act``); its exit code is then "raises". Unless a row says
otherwise, nothing on disk may change: every file's bytes are compared before and after.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import os
import subprocess
import sys
import textwrap
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = str(ROOT / "src")
if SRC not in sys.path:
    sys.path.insert(0, SRC)

RO = "/sys/np" if os.geteuid() == 0 else "ro/np"  # root writes anywhere but a read-only mount
HANG_S = 30  # an isolated row still running after this long hangs
OBS = [3, 4, 5, 6, 0, 1, 1]  # a first observation: A (3,4), B (5,6), hand empty, temp (1,1)


@dataclass(frozen=True)
class Case:
    id: str
    item: str
    """the issue's item it comes from (1..9), or "+" for one of our own"""
    what: str
    argv: tuple[object, ...] = ()
    """a CLI command; empty for an API row"""
    api: Callable[[Path], object] | None = None
    rc: int | str = 2
    match: str = ""
    """a part of the message that must appear"""
    disk: str = "unchanged"
    """what stays on disk, in words"""
    check: Callable[[Path], bool] | None = None
    """for rows that change the disk on purpose: what must hold afterwards"""
    needs: tuple[str, ...] = field(default=())
    """fixtures beyond the standard ones, made just before the row runs"""
    touches: tuple[str, ...] = field(default=())
    """for rows with a ``check``: the top-level names it may change (all else must not)"""
    isolated: bool = False
    """run the command in a child process (its whole stderr, C code's included; a hang is
    cut at :data:`HANG_S` seconds and reported as exit "hangs")"""
    fsize: int | None = None
    """with ``isolated``: the child may write files of at most this many bytes (a full disk)"""
    needs_module: str | None = None
    """the row is skipped where this optional module is not installed"""
    shown: str = ""
    """an API row's command as the table shows it (default ``planner.act(...)``)"""


# --- fixtures ---------------------------------------------------------------------------------
def build_fixtures(t: Path) -> None:
    """The scratch directory every row runs in (about 5 s: a dataset and a 1-epoch run)."""
    from neuroplanner.cli import main

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert main(["generate", "--out", str(t / "d"), "--episodes", "40", "--seed", "1"]) == 0
        argv = ["train", "--data", str(t / "d"), "--out", str(t / "r"), "--layers", "1"]
        assert main([*argv, "--units", "8", "--epochs", "1", "--batch-size", "8"]) == 0
    (t / "afile").write_text("a file, not a directory\n")
    (t / "notes").mkdir()
    (t / "notes" / "thesis.tex").write_text("\\documentclass{article} years of work\n")
    if os.geteuid() != 0:
        (t / "ro").mkdir(mode=0o555)
    _copy(t / "d", t / "dmixed")
    (t / "dmixed" / "README.txt").write_text("my notes on this dataset\n")
    for name, f in (("mine", "config.json"), ("mine2", "metrics.csv")):
        (t / name).mkdir()
        (t / name / f).write_text("my own file\n")
    _edit_meta(t, "d_grid20", lambda m: m["config"].update(grid=20))
    _edit_meta(t, "d_nokey", lambda m: m.pop("splits"))
    _edit_meta(t, "d_extra", lambda m: m.update(comment="mine"))
    _edit_meta(t, "d_v1", lambda m: m.update(format_version=1))
    _edit_header(t, "hdr_missing", lambda m: m.pop("encoding"))
    _edit_header(t, "hdr_extra", lambda m: m.update(surprise=1))
    _edit_header(t, "enc_misfit", lambda m: m["encoding"].update(grid=20))
    _edit_header(t, "units_1e6", lambda m: m["model"].update(units=10**6))
    _edit_header(t, "units_32", lambda m: m["model"].update(units=32))
    _edit_header(t, "nan", lambda m: None, nan=True)
    (t / "exists.onnx").write_text("an older export\n")
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        rr = ["generate", "--task", "rearrange", "--out", str(t / "dec"), "--cubes", "1-2"]
        assert main([*rr, "--random-states", "10", "--expert-episodes", "2"]) == 0
    _copy(t / "dec", t / "dec_trunc")
    data = (t / "dec_trunc" / "decisions.safetensors").read_bytes()
    (t / "dec_trunc" / "decisions.safetensors").write_bytes(data[: len(data) // 2])
    _copy(t / "dec", t / "dec_badmeta")
    (t / "dec_badmeta" / "meta.json").write_text('{"format": "neuroplanner-decisions-1", "con')
    _copy(t / "d", t / "d_nest")
    (t / "d_nest" / "meta.json").write_text("[" * 100_000 + "]" * 100_000)


def _copy(src: Path, dst: Path) -> None:
    import shutil

    shutil.copytree(src, dst)


def _edit_meta(t: Path, name: str, edit: Callable[[dict], object]) -> None:
    _copy(t / "d", t / name)
    meta = json.loads((t / name / "meta.json").read_text())
    edit(meta)
    (t / name / "meta.json").write_text(json.dumps(meta, indent=2))


def _edit_header(t: Path, name: str, edit: Callable[[dict], object], nan: bool = False) -> None:
    import torch
    from safetensors.torch import save_file

    from neuroplanner.training.checkpoint import load_tensors, read_meta

    meta, tensors = read_meta(t / "r"), load_tensors(t / "r")
    edit(meta)
    if nan:
        k = next(iter(tensors))
        tensors[k] = torch.full_like(tensors[k], math.nan)
    save_file(tensors, str(t / f"{name}.safetensors"), metadata={"neuroplanner": json.dumps(meta)})


def _killed_save(t: Path, name: str, with_temp: bool) -> None:
    """What a kill between a save's two renames leaves: ``.NAME.old`` and no ``NAME``."""
    _copy(t / "d", t / f".{name}.old")
    if with_temp:
        tmp = t / f".{name}.np-tmp-0badf00d"
        tmp.mkdir()
        (tmp / "obs.npy").write_bytes(b"half an array")


def hold_lock(out: Path) -> subprocess.Popen:
    """Another process that holds ``out``'s lock (as a running ``generate`` would)."""
    code = textwrap.dedent(
        f"""
        import sys, time
        sys.path.insert(0, {SRC!r})
        from neuroplanner.io import output_lock
        with output_lock({str(out)!r}):
            print("locked", flush=True)
            time.sleep(60)
        """
    )
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert p.stdout is not None and p.stdout.readline().strip() == "locked"
    return p


# --- API rows -----------------------------------------------------------------------------------
def _act(obs: object, first: bool = False) -> Callable[[Path], object]:
    def call(t: Path) -> object:
        from neuroplanner.online.planner import load_planner

        planner = load_planner("swap-memory")
        if first:
            planner.act(OBS)
        return planner.act(obs)

    return call


def _act_batch_twice(t: Path) -> object:
    import numpy as np

    from neuroplanner.online.planner import load_planner

    planner = load_planner("swap-memory", batch=2)
    planner.act_batch(np.array([OBS, OBS], dtype=np.float32))
    return planner.act_batch(np.array([OBS, OBS], dtype=np.float32))


def _rearrange_act(obs: object, continuous: bool = False) -> Callable[[Path], object]:
    """A rearrangement planner (grid or continuous) reset with a seeded 4-cube task, then
    ``act(obs)``; ``obs`` may name the task's own cells as ``"s0"``.. ``"s3"``."""

    def call(t: Path) -> object:
        import numpy as np

        from neuroplanner.online.rearrange import load_rearrange_planner
        from neuroplanner.world.rearrange import random_task

        planner = load_rearrange_planner("rearrange-continuous" if continuous else "rearrange")
        task = random_task(planner.domain, 4, np.random.default_rng(0))
        planner.reset(task)
        return planner.act(obs)

    return call


def _rearrange_reset(task: object) -> Callable[[Path], object]:
    def call(t: Path) -> object:
        from neuroplanner.online.rearrange import load_rearrange_planner

        return load_rearrange_planner("rearrange").reset(task)  # type: ignore[arg-type]

    return call


def _swap_env(
    make: dict, task: tuple | None = None, pick: object = None
) -> Callable[[Path], object]:
    """``CubeSwap-v0`` made with ``make``, reset with ``Task(*task)``, then ``Pick(pick)``."""

    def call(t: Path) -> object:
        import gymnasium as gym

        import neuroplanner
        from neuroplanner.world.domain import Action, Primitive, Task

        env = gym.make(neuroplanner.ENV_ID, **make)
        env.reset(seed=0, options={"task": Task(*task)} if task else None)
        return env.step(Action(Primitive.PICK, cube=pick)) if pick is not None else None  # type: ignore[arg-type]

    return call


def _swap_batch_of_two(t: Path) -> object:
    import numpy as np

    from neuroplanner.online.planner import load_planner

    return load_planner("swap-memory").act_batch(np.array([OBS, OBS], dtype=np.float32))


def _stack_policy(engine: str) -> object:
    from neuroplanner.online.stacking import load_stack_policy

    return load_stack_policy("blocksworld", engine=engine)


def _unknown_peer(t: Path) -> object:
    from neuroplanner.experiments.ipc2023_peers import PeerConfig, run_peer

    return run_peer("X", t / "domain.pddl", t / "p01.pddl", PeerConfig(), t)


def _not_peers_results(t: Path) -> object:
    from neuroplanner.experiments.ipc2023_peers import PeerConfig, cached

    return cached(Path("peers.json"), PeerConfig(), [])


def _rng_not_generator(t: Path) -> object:
    from neuroplanner.world.env import CubeSwap

    return CubeSwap().reset(seed=0, options={"rng": 7})


def _two_pandas_pushes(t: Path) -> object:
    from neuroplanner.world.twopandas.env import TwoPandas

    return TwoPandas(cubes=2, q=0.05)


def _two_arms_livelock(t: Path) -> object:
    from neuroplanner.world.twoarms.env import TwoArmsEnv

    return TwoArmsEnv(livelock=0)


def _tower_held(t: Path) -> object:
    from neuroplanner.world.panda.towers import PandaStack
    from neuroplanner.world.stacking.state import HELD, TABLE, StackState, StackTask

    env = PandaStack(cubes=2)
    try:
        task = StackTask(("a", "b"), StackState((HELD, TABLE)), (TABLE, TABLE))
        return env.reset(seed=0, options={"task": task})
    finally:
        env.close()


# --- the rows -------------------------------------------------------------------------------------
def _restored(t: Path) -> bool:
    from neuroplanner.data.dataset import load

    left = sorted(n for n in os.listdir(t) if n.startswith(".k"))
    return load(t / "k").meta["seed"] == 1 and left == []


def _no_checkpoint(name: str) -> Callable[[Path], bool]:
    return lambda t: not (t / name / "best.safetensors").exists()


def _resumed(t: Path) -> bool:
    return len(json.loads((t / "cut" / "metrics.json").read_text())) == 2


def _drive(t: Path) -> object:
    """``examples/drive.py`` run from a directory outside the repository."""
    import runpy

    with contextlib.redirect_stdout(io.StringIO()):
        return runpy.run_path(str(ROOT / "examples" / "drive.py"))


def _replaced_through_link(t: Path) -> bool:
    from neuroplanner.data.dataset import load

    return (
        (t / "dalias").is_symlink()
        and load(t / "dreal").meta["seed"] == 2
        and sorted(e for e in os.listdir(t) if e.startswith((".dalias", ".dreal"))) == []
    )


def _our_png(t: Path) -> bool:
    from neuroplanner.io import written_here

    return written_here(t / "old.png")


def _no_weights(t: Path) -> bool:
    run = t / "rfull"
    return not (run / "best.safetensors").exists() and not any(
        e.startswith(".") for e in os.listdir(run)
    )


GEN = ("generate", "--out")
TRAIN = ("train", "--data", "d", "--out")
TINY = ("--layers", "1", "--units", "8", "--batch-size", "8")
SMALL = ("--random-states", "10", "--expert-episodes", "2")  # a rearrangement run in a second
QUICK = ("--dagger-rounds", "0", "--steps", "1")

CASES: list[Case] = [
    # 1. overwrite replaces only what this program wrote
    Case(
        "E01",
        "1",
        "`--overwrite` on a directory of the user's own files",
        (*GEN, "notes", "--overwrite"),
        match="holds files that are not a neuroplanner dataset",
    ),
    Case(
        "E02",
        "1",
        "`--overwrite` on a dataset that also holds a user's file",
        (*GEN, "dmixed", "--overwrite"),
        match="also holds other files (README.txt)",
    ),
    Case(
        "E03",
        "1",
        "`train --out` a directory holding the user's own config.json",
        (*TRAIN, "mine", *TINY),
        match="holds config.json, which is not from a neuroplanner run",
    ),
    Case(
        "E04",
        "1",
        "`train --out` a directory holding the user's own metrics.csv",
        (*TRAIN, "mine2", *TINY),
        match="holds metrics.csv, which is not from a neuroplanner",
    ),
    Case(
        "E05",
        "1",
        "`generate` over an existing dataset, no `--overwrite`",
        (*GEN, "d"),
        match="already holds a dataset: pass --overwrite",
    ),
    Case(
        "E06",
        "1",
        "`train` into an existing run, no `--resume`",
        (*TRAIN, "r", *TINY),
        match="already holds a run: pass --resume",
    ),
    # 2. one writer per output
    Case(
        "E07",
        "2",
        "`generate` into an output another command is writing",
        (*GEN, "locked"),
        match="another neuroplanner command is writing locked",
        needs=("lock:locked",),
    ),
    Case(
        "E08",
        "2",
        "`train` into a run another command is writing",
        (*TRAIN, "locked", *TINY),
        match="another neuroplanner command is writing locked",
        needs=("lock:locked",),
    ),
    # 3. no hang
    Case(
        "E09",
        "3",
        "`generate --p 0.97` (episodes far longer than `--maxlen`)",
        (*GEN, "x", "--p", "0.97"),
        match="expected episode length is 3434.3 steps",
    ),
    Case(
        "E10",
        "+",
        "`generate --episodes 100000000` (more memory than the machine has)",
        (*GEN, "x", "--episodes", "100000000"),
        match="GiB of arrays (at most 4 GiB)",
    ),
    Case(
        "E11",
        "+",
        "`generate --maxlen 1000000000`",
        (*GEN, "x", "--maxlen", "1000000000"),
        match="GiB of arrays",
    ),
    # 4. kills, resume, leftovers
    Case(
        "E12",
        "4",
        "`generate` after a kill between a save's renames (`.k.old`, a temp dir)",
        (*GEN, "k", "--seed", "1", "--episodes", "40"),
        match="already holds a dataset",
        disk="the old dataset is put back as `k`; `.k.old` and `.k.np-tmp-*` are gone",
        check=_restored,
        needs=("killed:k",),
        touches=("k", ".k.old", ".k.np-tmp-0badf00d"),
    ),
    Case(
        "E13",
        "4",
        "`show` on such a directory (before any `generate` recovered it)",
        ("show", "k2"),
        match="a save into k2 was killed: run the same `generate` again",
        needs=("killed-only:k2",),
    ),
    Case(
        "E14",
        "4",
        "`train --resume` after a kill between `last.safetensors` and `metrics.json`",
        (*TRAIN, "cut", *TINY, "--epochs", "2", "--resume"),
        rc=0,
        match="",
        disk="the run finishes; the history is rebuilt from the checkpoint",
        check=_resumed,
        needs=("cut",),
        touches=("cut",),
    ),
    # 5. non-finite values
    Case(
        "E15",
        "5",
        "a checkpoint with NaN weights (`evaluate`, `rollout`, `export`)",
        ("evaluate", "nan.safetensors", "--no-long"),
        match="holds NaN or inf values",
    ),
    Case(
        "E16",
        "5",
        "`export` of a NaN checkpoint",
        ("export", "nan.safetensors", "--onnx", "m.onnx"),
        match="holds NaN or inf values",
        disk="unchanged: no m.onnx",
    ),
    Case(
        "E17",
        "5",
        "`train --weights action=nan`",
        (*TRAIN, "rw", *TINY, "--weights", "action=nan"),
        match="must be a finite number",
    ),
    Case(
        "E18",
        "5",
        "a loss that overflows (`--weights action=1e38,arg_x=1e38`)",
        (*TRAIN, "rdiv", *TINY, "--weights", "action=1e38,arg_x=1e38"),
        match="training diverged in epoch 1",
        disk="rdiv/config.json only: no checkpoint",
        check=_no_checkpoint("rdiv"),
        touches=("rdiv",),
    ),
    # 6. impossible observations (Python API: planner.act)
    Case(
        "E19",
        "6",
        "gripper bit 1 with both cubes on the table",
        api=_act([3, 4, 5, 6, 1, 1, 1]),
        rc="raises",
        match="every cube is on the table",
    ),
    Case(
        "E20",
        "6",
        "gripper bit 0 with a cube missing",
        api=_act([-1, -1, 5, 6, 0, 1, 1]),
        rc="raises",
        match="a cube is missing",
    ),
    Case(
        "E21",
        "6",
        "both cubes on one cell",
        api=_act([3, 4, 3, 4, 0, 1, 1]),
        rc="raises",
        match="two cubes stand on one cell",
    ),
    Case(
        "E22",
        "6",
        "a dict with a `(-1, -1)` cell",
        api=_act({"A": (3, 4), "B": (-1, -1), "temp": (1, 1)}),
        rc="raises",
        match="is not on the 10x10 grid",
    ),
    Case(
        "E23",
        "6",
        "NaN or inf in an observation",
        api=_act([math.nan, 4, 5, 6, 0, 1, 1]),
        rc="raises",
        match="must be finite",
    ),
    Case(
        "E24",
        "6",
        "a string instead of a vector",
        api=_act("3456011"),
        rc="raises",
        match="vector of 7 numbers",
    ),
    Case(
        "E25", "6", "a short tuple", api=_act((3, 4, 5, 6, 0, 1)), rc="raises", match="shape (6,)"
    ),
    Case(
        "E26",
        "6",
        "a dict cell that is not a pair of numbers",
        api=_act({"A": (3,), "B": (5, 6), "temp": (1, 1)}),
        rc="raises",
        match="must be a pair of numbers",
    ),
    Case(
        "E27",
        "6",
        "a first observation without the temp cell",
        api=_act([3, 4, 5, 6, 0, -1, -1]),
        rc="raises",
        match="must show the temp cell",
    ),
    Case(
        "E28",
        "6",
        "`act` shown the temp cell again after t = 0 (a new episode)",
        api=_act(OBS, first=True),
        rc="returns",
        match="",
        disk="the planner resets itself and plans the new episode",
    ),
    Case(
        "E29",
        "6",
        "`act_batch` shown the temp cell again after t = 0",
        api=_act_batch_twice,
        rc="raises",
        match="call reset() first",
    ),
    # 7. user errors that were tracebacks
    Case("E30", "7", "`generate --seed -1`", (*GEN, "x", "--seed", "-1"), match="seed must be"),
    Case("E31", "7", "`rollout --seed -1`", ("rollout", "r", "--seed", "-1"), match="seed must"),
    Case(
        "E32",
        "7",
        "`train --threads 0`",
        (*TRAIN, "rt", *TINY, "--threads", "0"),
        match="threads must be at least 1",
    ),
    Case("E33", "7", "`--out` that is a file (generate)", (*GEN, "afile"), match="is a file"),
    Case("E34", "7", "`--out` that is a file (train)", (*TRAIN, "afile", *TINY), match="a file"),
    Case("E35", "7", "`--out` in a read-only place", (*GEN, RO), match="is not writable"),
    Case("E36", "7", "`--out` with a name too long", (*GEN, "a" * 300), match="is too long"),
    Case("E37", "7", "`--out .`", (*GEN, "."), match="names no new directory"),
    Case("E38", "7", "`--out ..`", (*TRAIN, "..", *TINY), match="names no new directory"),
    Case(
        "E39",
        "7",
        "unwritable `--gif` (checked before the rollouts)",
        ("rollout", "r", "--episodes", "2", "--gif", f"{RO}.gif"),
        match="is not writable",
    ),
    Case(
        "E40",
        "7",
        "unwritable `--plot` of a sweep",
        ("rollout", "r", "--episodes", "2", "--sweep", "--plot", f"{RO}.png"),
        match="is not writable",
    ),
    Case(
        "E41",
        "7",
        "unwritable `show --plot`",
        ("show", "d", "--plot", f"{RO}.png"),
        match="is not writable",
    ),
    Case(
        "E42",
        "7",
        "unwritable `--onnx`",
        ("export", "r", "--onnx", f"{RO}.onnx"),
        match="is not writable",
    ),
    Case(
        "E43",
        "7",
        "`--gif` that is a directory",
        ("rollout", "r", "--episodes", "2", "--gif", "notes"),
        match="is a directory",
    ),
    Case(
        "E44",
        "7",
        "a checkpoint header missing a key",
        ("evaluate", "hdr_missing.safetensors"),
        match="missing keys ['encoding']",
    ),
    Case(
        "E45",
        "7",
        "a checkpoint header with an extra key",
        ("evaluate", "hdr_extra.safetensors"),
        match="unknown keys ['surprise']",
    ),
    Case(
        "E46",
        "7",
        "a checkpoint whose encoding does not fit its model",
        ("evaluate", "enc_misfit.safetensors"),
        match="does not fit the model",
    ),
    Case(
        "E47",
        "7",
        "a header saying `units` 1e6 (would allocate terabytes)",
        ("evaluate", "units_1e6.safetensors"),
        match="units is 1000000",
    ),
    Case(
        "E48",
        "7",
        "`train --units 1000000`",
        (*TRAIN, "ru", "--units", "1000000"),
        match="at most 64 layers of 16384 units",
    ),
    Case("E49", "7", "`meta.json` missing a key", ("show", "d_nokey"), match="missing keys"),
    Case("E50", "7", "`meta.json` with an extra key", ("show", "d_extra"), match="unknown keys"),
    # 8. metadata integrity
    Case(
        "E51",
        "8",
        "`meta.json` edited (`config.grid` 10 -> 20)",
        ("train", "--data", "d_grid20", "--out", "r20", *TINY),
        match="meta.json does not match its checksum",
    ),
    Case(
        "E52",
        "8",
        "a header edited so its tensors no longer fit (`units` 8 -> 32)",
        ("rollout", "units_32.safetensors"),
        match="does not fit its model config",
    ),
    # more of our own
    Case(
        "E53",
        "+",
        "`train --weights actoin=1` (a head that does not exist)",
        (*TRAIN, "rh", *TINY, "--weights", "actoin=1"),
        match="unknown head 'actoin'",
    ),
    Case(
        "E54",
        "+",
        "`train --lr inf`",
        (*TRAIN, "rl", *TINY, "--lr", "inf"),
        match="positive and finite",
    ),
    Case(
        "E55",
        "+",
        "`train --units 8000 --layers 3` (1.3 billion parameters)",
        (*TRAIN, "rp", "--units", "8000"),
        match="parameters (at most 100,000,000)",
    ),
    Case(
        "E56",
        "+",
        "a dataset of the older format 1",
        ("show", "d_v1"),
        match="format version 1, this neuroplanner reads 2",
    ),
    Case(
        "E57",
        "+",
        "a file that is not a checkpoint",
        ("rollout", "afile"),
        match="not a readable safetensors file",
    ),
    Case(
        "E58",
        "+",
        "`export` over an existing file",
        ("export", "r", "--onnx", "exists.onnx"),
        match="exists: remove it or choose another path",
    ),
    Case("E59", "+", "`generate --p nan`", (*GEN, "x", "--p", "nan"), match="out of range"),
    Case("E60", "+", "`rollout --traces -1`", ("rollout", "r", "--traces", "-1"), match="traces"),
    Case(
        "E61",
        "+",
        "`--no-shield` on a rearrangement rollout (the rearrangement world has no shield)",
        ("rollout", "rearrange", "--cubes", "4", "--no-shield"),
        match="--no-shield does not apply to the rearrange world",
    ),
    Case(
        "E62",
        "+",
        "`train --task rearrange --steps 0` (would save untrained weights)",
        ("train", "--task", "rearrange", "--out", "rr", "--steps", "0"),
        match="--steps must be at least 1",
    ),
    # issue 22: paths (symlinks, a user's files, FIFOs), resource limits, the newer worlds
    Case(
        "E63",
        "22.5",
        "`train --out` a symlink to a run another command is writing",
        (*TRAIN, "lk_alias", *TINY, "--epochs", "1"),
        match="another neuroplanner command is writing lk_alias",
        needs=("dir:lk", "link:lk_alias>lk", "lock:lk"),
    ),
    Case(
        "E64",
        "22.5",
        "`generate --out` a symlink to a dataset another command is writing",
        (*GEN, "lg_alias", "--episodes", "40"),
        match="another neuroplanner command is writing lg_alias",
        needs=("dir:lg", "link:lg_alias>lg", "lock:lg"),
    ),
    Case(
        "E65",
        "22.6",
        "`generate --overwrite` through a symlink",
        (*GEN, "dalias", "--overwrite", "--episodes", "40", "--seed", "2"),
        rc=0,
        disk="the dataset the link points to is replaced; the link stays a link; no temp left",
        check=_replaced_through_link,
        needs=("copy:dreal", "link:dalias>dreal"),
        touches=("dreal",),
    ),
    Case(
        "E66",
        "22.7",
        "`show --plot` onto a file it did not write (the dataset's own meta.json)",
        ("show", "d", "--plot", "d/meta.json"),
        match="exists and was not written by neuroplanner",
    ),
    Case(
        "E67",
        "22.7",
        "`rollout --gif` onto a user's file",
        ("rollout", "r", "--episodes", "2", "--gif", "notes/thesis.tex"),
        match="exists and was not written by neuroplanner",
    ),
    Case(
        "E68",
        "22.7",
        "`show --plot` onto a PNG an earlier `show --plot` wrote",
        ("show", "d", "--plot", "old.png"),
        rc=0,
        disk="old.png is replaced by the new plot (marked as neuroplanner's)",
        check=_our_png,
        needs=("plot:old.png",),
        touches=("old.png",),
    ),
    Case(
        "E69",
        "22.8",
        "`generate --task rearrange --random-states 1000000000000`",
        ("generate", "--task", "rearrange", "--out", "x", "--random-states", "1000000000000"),
        match="GiB (at most 4 GiB)",
    ),
    Case(
        "E70",
        "22.8",
        "`generate --task rearrange --expert-episodes 1000000000000`",
        ("generate", "--task", "rearrange", "--out", "x", "--expert-episodes", "1000000000000"),
        match="GiB (at most 4 GiB)",
    ),
    Case(
        "E71",
        "22.8",
        "`reproduce --seeds 1000000000` (10 GB in 35 s listing jobs)",
        ("reproduce", "echo", "--seeds", "1000000000", "--out", "x"),
        match="--seeds must be in 1..100",
    ),
    Case(
        "E72",
        "22.8",
        "`train --task rearrange --hidden 4000` (1,000,000 is refused by the size check, 1..4096)",
        ("train", "--task", "rearrange", "--out", "rr", "--hidden", "4000"),
        match="parameters (at most 100,000,000)",
    ),
    Case(
        "E73",
        "22.8",
        "`train --threads 257` (1,000,000 segfaulted torch and spent the machine's threads)",
        (*TRAIN, "rt", *TINY, "--epochs", "1", "--threads", "257"),
        match="--threads must be in 1..256",
    ),
    Case(
        "E74",
        "22.13",
        "`rollout --episodes 1000000000000` (was a wrong seed message)",
        ("rollout", "r", "--episodes", "1000000000000"),
        match="--episodes must be in 1..1,000,000",
    ),
    Case(
        "E75",
        "22.9",
        "`generate --task rearrange --p 1.5`",
        ("generate", "--task", "rearrange", "--out", "x", "--p", "1.5", *SMALL),
        match="failure probability 1.5 is out of range",
    ),
    Case(
        "E76",
        "22.9",
        "`train --task rearrange --p-max 2`",
        ("train", "--task", "rearrange", "--out", "rr", "--p-max", "2", *SMALL, *QUICK),
        match="failure probability 2.0 is out of range",
    ),
    Case(
        "E77",
        "22.9",
        "`generate --task rearrange --p -0.5`",
        ("generate", "--task", "rearrange", "--out", "x", "--p", "-0.5", *SMALL),
        match="failure probability -0.5 is out of range",
    ),
    Case(
        "E78",
        "22.9",
        "`generate --task rearrange --p nan`",
        ("generate", "--task", "rearrange", "--out", "x", "--p", "nan", *SMALL),
        match="failure probability nan is out of range",
    ),
    Case(
        "E79",
        "22.10",
        "`generate --split nan/0.5/0.5`",
        (*GEN, "x", "--split", "nan/0.5/0.5"),
        match="must be three fractions summing to 1",
    ),
    Case(
        "E80",
        "22.10",
        "`generate --task rearrange --random-states 0 --expert-episodes 0`",
        (
            "generate",
            "--task",
            "rearrange",
            "--out",
            "x",
            "--random-states",
            "0",
            "--expert-episodes",
            "0",
        ),
        match="--random-states and --expert-episodes are both 0",
    ),
    Case(
        "E81",
        "22.10",
        "`rollout --baseline pyperplan --baseline-episodes 0`",
        ("rollout", "r", "--episodes", "2", "--baseline", "pyperplan", "--baseline-episodes", "0"),
        match="--baseline-episodes must be in 1..",
    ),
    Case(
        "E82",
        "22.10",
        "`rollout --baseline pyperplan --baseline-episodes -1`",
        ("rollout", "r", "--episodes", "2", "--baseline", "pyperplan", "--baseline-episodes", "-1"),
        match="--baseline-episodes must be in 1..",
    ),
    Case(
        "E83",
        "22.10",
        "`train --task rearrange` on a truncated `decisions.safetensors`",
        ("train", "--task", "rearrange", "--data", "dec_trunc", "--out", "rr", *QUICK),
        match="decisions.safetensors is corrupt",
    ),
    Case(
        "E84",
        "22.10",
        "`train --task rearrange` on a broken `meta.json`",
        ("train", "--task", "rearrange", "--data", "dec_badmeta", "--out", "rr", *QUICK),
        match="meta.json is corrupt",
    ),
    Case(
        "E85",
        "22.10",
        "`show` of a deeply nested `meta.json` (was a `RecursionError`)",
        ("show", "d_nest"),
        match="nests deeper than 64 levels",
    ),
    Case(
        "E86",
        "22.10",
        "`train` when the disk fills while saving (a 4 KB file-size limit)",
        (*TRAIN, "rfull", *TINY, "--epochs", "1"),
        match="free some space or choose another path",
        disk="rfull/config.json only: no checkpoint, no temp file",
        check=_no_weights,
        touches=("rfull",),
        isolated=True,
        fsize=4096,
    ),
    Case(
        "E87",
        "22.11",
        "a FIFO in place of `meta.json` (`show` waited forever)",
        ("show", "d_fifo"),
        match="is not a regular file",
        needs=("copy:d_fifo", "fifo:d_fifo/meta.json"),
        isolated=True,
    ),
    Case(
        "E88",
        "22.12",
        "an unreachable Ray address (a closed port; `ray.init` retried for minutes)",
        ("reproduce", "echo", "--backend", "ray", "--address", "127.0.0.1:1", "--out", "x"),
        match="cannot reach the Ray cluster at 127.0.0.1:1",
        isolated=True,
    ),
    Case(
        "E89",
        "22.16",
        "`generate --task rearrange --cubes 100000` (left an empty folder)",
        ("generate", "--task", "rearrange", "--out", "x", "--cubes", "100000"),
        match="cubes do not fit a 10x10 grid",
    ),
    Case(
        "E90",
        "22.16",
        "`generate --task rearrange --grid 1` (left an empty folder)",
        ("generate", "--task", "rearrange", "--out", "x", "--grid", "1"),
        match="grid size 1 is out of range",
    ),
    Case(
        "E91",
        "22.16",
        "`train --weights action=1,action=2`",
        (*TRAIN, "rw2", *TINY, "--epochs", "1", "--weights", "action=1,action=2"),
        match="loss weight for head 'action' given more than once",
    ),
    Case(
        "E92",
        "22.16",
        "an error on the Panda world (pybullet printed its banner as a second line)",
        ("rollout", "r", "--world", "panda", "--episodes", "1", "--p", "2"),
        match="failure probability 2.0 is out of range",
        isolated=True,
        needs_module="pybullet",
    ),
    Case(
        "E93",
        "22.16",
        "`generate --overwrite` beside a user's own `.NAME.old` folder",
        (*GEN, "uold", "--overwrite", "--episodes", "40"),
        match=".uold.old beside uold is in the way",
        needs=("copy:uold", "userold:uold"),
    ),
    Case(
        "E94",
        "22.17",
        "`rollout models/rearrange --cubes 2` outside the repository (said: a swap planner)",
        ("rollout", "models/rearrange", "--cubes", "2"),
        match="no checkpoint at models/rearrange: no such path",
    ),
    Case(
        "E95",
        "22.17",
        "`rollout /nonexistent/foo`",
        ("rollout", "/nonexistent/foo"),
        match="no checkpoint at /nonexistent/foo: no such path",
    ),
    Case(
        "E96",
        "22.17",
        "`examples/drive.py` run outside the repository",
        api=_drive,
        shown="python examples/drive.py",
        rc="returns",
        disk="it drives an episode with the shipped model",
    ),
    Case(
        "E97",
        "22.10",
        "`generate` when the disk fills while saving (a 4 KB file-size limit)",
        (*GEN, "gfull", "--episodes", "40"),
        match="cannot write the dataset",
        isolated=True,
        fsize=4096,
    ),
    # issue 22, rows 1, 2, 14, 15: one observation check per world, at the planners' and envs' door
    Case(
        "ER1",
        "22",
        "rearrangement planner: two cubes on one cell",
        api=_rearrange_act({"positions": [(0, 0), (0, 0), (2, 2), (3, 3)], "held": None}),
        rc="raises",
        match="collides with another cube",
    ),
    Case(
        "ER2",
        "22",
        "rearrangement planner: a NaN position",
        api=_rearrange_act({"positions": [(math.nan, 1), (1, 1), (2, 2), (3, 3)], "held": None}),
        rc="raises",
        match="must be finite",
    ),
    Case(
        "ER3",
        "22",
        "rearrangement planner: `held=7` of 4 cubes",
        api=_rearrange_act({"positions": [(0, 0), None, (2, 2), (3, 3)], "held": 7}),
        rc="raises",
        match="held cube 7 does not exist",
    ),
    Case(
        "ER4",
        "22",
        'rearrangement planner: `reset("string")`',
        api=_rearrange_reset("string"),
        rc="raises",
        match="a task is a neuroplanner Task",
    ),
    Case(
        "ER5",
        "22",
        "continuous planner: a cube at (5, 5)",
        api=_rearrange_act(
            {"positions": [(5.0, 5.0), (0.1, 0.1), (0.5, 0.5), (0.9, 0.9)], "held": None}, True
        ),
        rc="raises",
        match="is not on the table",
    ),
    Case(
        "ER6",
        "22",
        "`CubeSwap-v0` reset with two starts on one cell",
        api=_swap_env({}, task=(((1, 1), (1, 1)), ((1, 1), (1, 1)), (2, 2))),
        rc="raises",
        match="two cubes share the start position",
    ),
    Case(
        "ER7",
        "22",
        "`gym.make(ENV_ID, grid=10.5)`",
        api=_swap_env({"grid": 10.5}),
        rc="raises",
        match="grid size must be an integer",
    ),
    Case(
        "ER8",
        "22",
        "`CubeSwap-v0` step `Action(PICK, cube=0.5)`",
        api=_swap_env({}, pick=0.5),
        rc="raises",
        match="Pick takes a cube index",
    ),
    Case(
        "ER9",
        "22",
        "swap planner: bools as numbers",
        api=_act([True, False, 5, 6, 0, 1, 1]),
        rc="raises",
        match="True/False are not numbers",
    ),
    Case(
        "E98",
        "22.3",
        "a rearrangement model with one weight set to NaN (ran: every episode a `PickA()` loop)",
        ("rollout", "rr_nan", "--cubes", "4", "--episodes", "2"),
        match="NaN or inf values in torch.float32",
        needs=("nan:rr_nan",),
    ),
    Case(
        "E99",
        "22.4",
        "float64 weights finite in float64, infinite in float32 (x 1e300)",
        ("rollout", "huge64.safetensors", "--episodes", "2"),
        match="NaN or inf values in torch.float32",
        needs=("huge64:huge64.safetensors",),
    ),
    Case(
        "E100",
        "22.10",
        "a rearrangement model with a weight of another shape",
        ("rollout", "rr_shape", "--cubes", "4", "--episodes", "2"),
        match="does not fit its model config",
        needs=("shape:rr_shape",),
    ),
    Case(
        "E101",
        "22.10",
        "a pickle named `weights.safetensors`",
        ("rollout", "rr_pickle", "--cubes", "4", "--episodes", "2"),
        match="rr_pickle",
        needs=("pickle:rr_pickle",),
    ),
    Case(
        "E102",
        "22.10",
        "`evaluate` of a checkpoint whose header has `pointer [[1]]`",
        ("evaluate", "h_pointer1.safetensors", "--no-long"),
        match="h_pointer1.safetensors",
        needs=("header-pointer1:h_pointer1.safetensors",),
    ),
    Case(
        "E103",
        "22.10",
        '`evaluate` of a checkpoint whose header has `pointer [["a","b"]]`',
        ("evaluate", "h_pointer-str.safetensors", "--no-long"),
        match="h_pointer-str.safetensors",
        needs=("header-pointer-str:h_pointer-str.safetensors",),
    ),
    Case(
        "E104",
        "22.10",
        '`evaluate` of a checkpoint whose header has `data: "nope"`',
        ("evaluate", "h_data.safetensors", "--no-long"),
        match="h_data.safetensors",
        needs=("header-data:h_data.safetensors",),
    ),
    Case(
        "E105",
        "22.10",
        "`evaluate` of a checkpoint whose header has a header nested 200 deep",
        ("evaluate", "h_deep.safetensors", "--no-long"),
        match="h_deep.safetensors",
        needs=("header-deep:h_deep.safetensors",),
    ),
    Case(
        "E106",
        "+",
        "`train --task two-arms --layers 2` (a flag the task has no field for)",
        ("train", "--task", "two-arms", "--out", "ta", "--layers", "2"),
        match="--layers does not apply to --task two-arms; its flags:",
    ),
    Case(
        "E107",
        "+",
        "`train --task blocksworld --grid 6` (a flag of the two-arm task)",
        ("train", "--task", "blocksworld", "--out", "bw", "--grid", "6"),
        match="--grid does not apply to --task blocksworld; its flags:",
    ),
    Case(
        "E108",
        "+",
        "a two-arm model whose header is of another format",
        ("rollout", "ta_format", "--world", "two-arms", "--episodes", "1"),
        match="is not a two-arm model (its header is no neuroplanner-twoarms-2)",
        needs=("twoarms-format:ta_format",),
    ),
    Case(
        "E109",
        "+",
        "a two-arm model whose header gives `hidden` 0",
        ("rollout", "ta_size", "--world", "two-arms", "--episodes", "1"),
        match="the header's model.hidden = 0 is no size",
        needs=("twoarms-size:ta_size",),
    ),
    Case(
        "E110",
        "+",
        "a stacking planner on an engine that does not exist",
        api=lambda t: _stack_policy("X"),
        rc="raises",
        match="engine 'X': one of numpy, native, incremental",
        shown='load_stack_policy("blocksworld", engine="X")',
    ),
    Case(
        "E111",
        "+",
        "an IPC peer that does not exist",
        api=_unknown_peer,
        rc="raises",
        match="unknown peer 'X': use one of",
        shown='run_peer("X", ...)',
    ),
    Case(
        "E112",
        "+",
        "a kept peers' run that is no results file (a JSON list)",
        api=_not_peers_results,
        rc="raises",
        match="peers.json: not a peers' results file",
        shown='cached(Path("peers.json"), ...)',
        needs=("peers-list:peers.json",),
    ),
    Case(
        "E113",
        "+",
        "`panda towers --cubes 12` (refused before the scene is built)",
        ("panda", "towers", "--cubes", "12", "--episodes", "1"),
        match="cubes=12: the tower table has 9 spots, give 1 to 9 cubes",
        isolated=True,
        needs_module="pybullet",
    ),
    Case(
        "E114",
        "+",
        "a Panda tower task that starts with a cube in the hand",
        api=_tower_held,
        rc="raises",
        match="a tower task starts with the hand empty",
        needs_module="pybullet",
        shown='PandaStack(cubes=2).reset(options={"task": ...})',
    ),
    Case(
        "E115",
        "+",
        "a collector's stream given as the reset option `rng` is no numpy Generator",
        api=_rng_not_generator,
        rc="raises",
        match="reset option rng must be a numpy.random.Generator, got 7",
        shown='CubeSwap().reset(options={"rng": 7})',
    ),
    Case(
        "E116",
        "+",
        "disturbances asked of the two-Panda world",
        api=_two_pandas_pushes,
        rc="raises",
        match="the two-Panda world has no disturbances: use q 0",
        needs_module="pybullet",
        shown="TwoPandas(cubes=2, q=0.05)",
    ),
    Case(
        "E117",
        "+",
        "a two-arm world whose livelock count is below 1",
        api=_two_arms_livelock,
        rc="raises",
        match="the livelock count must be at least 1, got 0",
        shown="TwoArmsEnv(livelock=0)",
    ),
    Case(
        "E118",
        "+",
        "two-arm training asked for crowded-band states its table cannot have (refused at once)",
        (
            "train",
            "--task",
            "two-arms",
            "--crowded-grid",
            "10",
            "--crowded-cubes",
            "2",
            "--out",
            "ta_crowd",
        ),
        match="no crowded-band state of 2 cubes on a 10x10 table split at 0.5",
        isolated=True,
    ),
    Case(
        "ER10",
        "22",
        "swap planner: `act_batch` of 2 rows on a planner of batch 1",
        api=_swap_batch_of_two,
        rc="raises",
        match="for a planner of batch 1",
    ),
]


# --- running a row ---------------------------------------------------------------------------
def snapshot(t: Path) -> dict[str, str]:
    """Every file's bytes (as a hash), every directory and every link: a refused command
    leaves no folder behind either (issue 22)."""
    snap = {}
    for p in sorted(t.rglob("*")):
        rel = str(p.relative_to(t))
        if p.is_symlink():
            snap[rel] = "-> " + os.readlink(p)
        elif p.is_dir():
            snap[rel] = "dir"
        elif p.is_file():
            snap[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return snap


def prepare(t: Path, case: Case) -> list[subprocess.Popen]:
    """Make the row's extra fixtures; returns processes to stop afterwards."""
    procs = []
    for need in case.needs:
        kind, _, name = need.partition(":")
        if kind == "lock":
            procs.append(hold_lock(t / name))
        elif kind == "killed":
            _killed_save(t, name, with_temp=True)
        elif kind == "killed-only":
            _killed_save(t, name, with_temp=False)
        elif kind == "cut":
            _cut_run(t)
        elif kind == "dir":
            (t / name).mkdir()
        elif kind == "copy":
            _copy(t / "d", t / name)
        elif kind == "link":  # link:ALIAS>TARGET
            alias, _, target = name.partition(">")
            (t / alias).symlink_to(target)
        elif kind == "fifo":
            (t / name).unlink()
            os.mkfifo(t / name)
        elif kind == "userold":  # a user's own folder named like a killed save's leftover
            (t / f".{name}.old").mkdir()
            (t / f".{name}.old" / "mine.txt").write_text("my own folder\n")
        elif kind in ("nan", "huge64", "shape", "pickle"):  # a damaged copy of a shipped model
            _bad_model(t / name, kind)
        elif kind.startswith("header-"):  # the swap checkpoint with one header field edited
            _bad_header(t / name, kind.removeprefix("header-"))
        elif kind.startswith("twoarms-"):  # a two-arm model with one header field wrong
            _bad_twoarms(t / name, kind.removeprefix("twoarms-"))
        elif kind == "peers-list":  # a JSON file that is no peers' results
            (t / name).write_text("[1, 2]\n")
        elif kind == "plot":  # a PNG an earlier `show --plot` wrote
            from neuroplanner.data.summary import show

            show(t / "d", plot=t / name)
    return procs


def _bad_model(path: Path, kind: str) -> None:
    """A copy of a shipped model with one defect: a NaN weight or one of another shape (of
    the rearrangement model, a directory), float64 weights x 1e300 (of the swap checkpoint, a
    file: finite in float64, infinite in float32), or a pickle under the weights' name."""
    import pickle
    import shutil

    import torch
    from safetensors import safe_open
    from safetensors.torch import load_file, save_file

    from neuroplanner.training.checkpoint import HEADER, shipped

    if kind == "huge64":
        src = shipped("swap-memory") / "best.safetensors"
        with safe_open(str(src), framework="pt") as f:
            meta = f.metadata()
        t = {k: v.double() * 1e300 for k, v in load_file(str(src)).items()}
        save_file(t, str(path), metadata=meta)
        return
    shutil.copytree(shipped("rearrange"), path)
    weights = path / "weights.safetensors"
    if kind == "pickle":
        weights.write_bytes(pickle.dumps({"w": [1.0, 2.0]}))
        return
    with safe_open(str(weights), framework="pt") as f:
        meta = f.metadata()
    t = load_file(str(weights))
    k = next(k for k, v in t.items() if v.dim() == 2)
    if kind == "nan":
        t[k] = t[k].clone()
        t[k].view(-1)[0] = float("nan")
    else:
        t[k] = torch.zeros(t[k].shape[0] + 1, t[k].shape[1])
    save_file(t, str(weights), metadata={HEADER: meta[HEADER]})


HEADER_EDITS = {
    "pointer1": lambda h: h["model"].update(pointer=[[1]]),
    "pointer-str": lambda h: h["model"].update(pointer=[["a", "b"]]),
    "data": lambda h: h.update(data="nope"),
    "deep": lambda h: h.update(train=json.loads("[" * 200 + "]" * 200)),
}


def _bad_header(path: Path, edit: str) -> None:
    """The shipped swap checkpoint, its tensors unchanged, one header field as issue 22 row 10
    found them: a pointer of one number, a pointer of strings, data a string, nesting 200 deep."""
    from safetensors import safe_open
    from safetensors.torch import load_file, save_file

    from neuroplanner.training.checkpoint import HEADER, shipped

    src = shipped("swap-memory") / "best.safetensors"
    with safe_open(str(src), framework="pt") as f:
        head = json.loads((f.metadata() or {})[HEADER])
    HEADER_EDITS[edit](head)
    save_file(load_file(str(src)), str(path), metadata={HEADER: json.dumps(head)})


def _bad_twoarms(path: Path, edit: str) -> None:
    """A two-arm model directory whose header is of another format or gives ``hidden`` 0:
    both are refused before a tensor is read, so one dummy tensor stands for the weights."""
    import torch
    from safetensors.torch import save_file

    from neuroplanner.training.checkpoint import HEADER

    fmt = "neuroplanner-twoarms-9" if edit == "format" else "neuroplanner-twoarms-2"
    head = {"format": fmt, "family": "two-arms", "train": {}, "model": {}}
    if edit == "size":
        head["model"] = {"hidden": 0}
    path.mkdir()
    save_file(
        {"w": torch.zeros(1)},
        str(path / "weights.safetensors"),
        metadata={HEADER: json.dumps(head)},
    )


def _cut_run(t: Path) -> None:
    """A 2-epoch run killed after epoch 2's checkpoint, before its history was written."""
    from neuroplanner.data.dataset import load
    from neuroplanner.data.spec import TaskSpec
    from neuroplanner.networks.config import ModelConfig
    from neuroplanner.training.config import TrainConfig
    from neuroplanner.training.train import train

    ds = load(t / "d")
    spec = TaskSpec.of_dataset(ds.meta)
    mc = ModelConfig(spec.n_input, spec.heads, layers=1, units=8)
    train(ds, t / "cut", mc, TrainConfig(batch_size=8, epochs=2), stop_after=2)
    hist = json.loads((t / "cut" / "metrics.json").read_text())
    (t / "cut" / "metrics.json").write_text(json.dumps(hist[:1]))


def run_case(t: Path, case: Case) -> tuple[object, str]:
    """(exit code or "raises"/"returns", the message), run with ``t`` as the working directory."""
    from neuroplanner.cli import main
    from neuroplanner.errors import NeuroplannerError

    cwd = os.getcwd()
    os.chdir(t)
    try:
        if case.api is not None:
            try:
                case.api(t)
            except NeuroplannerError as e:
                return "raises", f"NeuroplannerError: {e}"
            return "returns", ""
        if case.isolated:
            return _run_isolated(t, case)
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                rc: object = main([str(a) for a in case.argv])
            except SystemExit as e:
                rc = e.code
        return rc, err.getvalue().strip()
    finally:
        os.chdir(cwd)


def _run_isolated(t: Path, case: Case) -> tuple[object, str]:
    """The command in a child process in ``t``; exit "hangs" after :data:`HANG_S` seconds."""
    import resource
    import signal

    def limits() -> None:
        if case.fsize is not None:  # the write past it fails with EFBIG, as a full disk would
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            resource.setrlimit(resource.RLIMIT_FSIZE, (case.fsize, case.fsize))

    code = f"import sys; sys.path.insert(0, {SRC!r}); from neuroplanner.cli import main; "
    code += "sys.exit(main(sys.argv[1:]))"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    try:
        p = subprocess.run(
            [sys.executable, "-c", code, *map(str, case.argv)],
            cwd=t,
            env=env,
            capture_output=True,
            text=True,
            timeout=HANG_S,
            preexec_fn=limits,
        )
    except subprocess.TimeoutExpired:
        return "hangs", f"still running after {HANG_S} s"
    return p.returncode, p.stderr.strip()


def table(t: Path) -> str:
    """The markdown table of docs/errors.md, from real runs in ``t``."""
    rows = [
        "| row | item | bad input | command | exit | message | on disk afterwards |",
        "|---|---|---|---|---|---|---|",
    ]
    for case in CASES:
        procs = prepare(t, case)
        try:
            rc, msg = run_case(t, case)
        finally:
            for p in procs:
                p.kill()
                p.wait()
        cmd = (
            "`neuroplanner " + " ".join(_short(a) for a in case.argv) + "`"
            if case.argv
            else f"`{case.shown or 'planner.act(...)'}`"
        )
        msg = msg.splitlines()[-1] if msg else ""
        msg = msg.replace("|", "\\|").replace("a" * 60, "aaa…")
        rows.append(
            f"| {case.id} | {case.item} | {case.what} | {cmd} | {rc} | {msg} | {case.disk} |"
        )
    return "\n".join(rows)


def _short(a: object) -> str:
    s = str(a)
    return s if len(s) < 40 else s[:6] + "…"


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory(prefix="np-errors-") as tmp:
        build_fixtures(Path(tmp))
        print(table(Path(tmp)))
