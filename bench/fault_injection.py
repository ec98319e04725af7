"""Fault injection: SIGKILL ``generate``, ``train`` and ``save`` at random points, then check
that every later command either finishes with the same bytes (the same weights, for a run) or
refuses with one line, and that nothing a user wrote is ever removed.

Each victim is a real process. It imports everything first and says "ready", so the kill lands
in the work itself (simulation, training epochs, the writes and renames of a save) rather than
in Python's start-up; the delay is uniform over the victim's measured work time (x 1.2, so some
victims finish first: those are not counted as kills). Beside every output sits a user's file,
and a user's note sits inside the run directory: after each kill both must be byte-identical.

After a kill:

- ``generate`` / ``save`` (over an older dataset, with --overwrite): ``show`` on the output must
  exit 0 with either the old or the new dataset, whole (never a mix, never a missing file), or
  exit 2 with one line; then the same ``generate`` again must exit 0 with the new dataset's exact
  bytes, and no temp file, temp directory or lock file may be left.
- ``train``: the same command without --resume must exit 0 or exit 2 with one line; then with
  --resume it must exit 0 with exactly the weights and history of an unkilled run.

Run ``python bench/fault_injection.py --kills 120`` (>= 100 kills; ``--only train`` and the
like split it into shorter runs); the test suite runs one kill of each kind
(``tests/test_faults.py``).
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = str(ROOT / "src")
if SRC not in sys.path:
    sys.path.insert(0, SRC)

from neuroplanner.cli import main  # noqa: E402

USER_FILE = "thesis.tex"
USER_NOTE = "my-notes.txt"
EPISODES = {"generate": 20000}  # dataset size of the generate/save victims (the test: fewer)
TRAIN_ARGS = ["--layers", "1", "--units", "8", "--batch-size", "8", "--epochs", "6"]
TRAIN_ARGS += ["--patience", "100", "--seed", "3"]

VICTIM = """
import sys
sys.path.insert(0, {src!r})
from neuroplanner.cli import main
import {imports}  # everything imported up front
{setup}
print("ready", flush=True)
{work}
"""


@dataclass
class Report:
    kills: dict[str, int] = field(default_factory=dict)
    finished_first: dict[str, int] = field(default_factory=dict)
    outcomes: dict[str, int] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)

    def count(self, key: str, table: dict[str, int]) -> None:
        table[key] = table.get(key, 0) + 1

    @property
    def total_kills(self) -> int:
        return sum(self.kills.values())


def cli(*argv: object) -> tuple[int, str]:
    """Run a command in this process; its exit code and its stderr."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = main([str(a) for a in argv])
        except SystemExit as e:  # argparse
            rc = int(e.code or 0)
    return rc, err.getvalue()


def digest(path: Path) -> dict[str, str]:
    """sha256 of every file under ``path`` (relative names)."""
    if path.is_file():
        return {path.name: hashlib.sha256(path.read_bytes()).hexdigest()}
    return {
        str(p.relative_to(path)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(path.rglob("*"))
        if p.is_file()
    }


def victim(setup: str, work: str, delay_frac: float, work_s: float) -> tuple[bool, float]:
    """Start a victim, wait for "ready", kill it ``delay_frac * work_s`` seconds later.
    Returns (killed, seconds of work it got)."""
    imports = "neuroplanner.training.train" if "train" in work else "neuroplanner.data.dataset"
    code = VICTIM.format(src=SRC, imports=imports, setup=setup, work=work)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    p = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env
    )
    assert p.stdout is not None
    line = p.stdout.readline()
    if line.strip() != b"ready":
        p.wait()
        raise RuntimeError(f"victim did not start: {line!r}")
    t0 = time.perf_counter()
    deadline = t0 + delay_frac * work_s
    while time.perf_counter() < deadline and p.poll() is None:
        time.sleep(0.002)
    killed = p.poll() is None
    if killed:
        p.send_signal(signal.SIGKILL)
    p.wait()
    return killed, time.perf_counter() - t0


def timed(setup: str, work: str) -> float:
    """Seconds ``work`` takes, run here (the victims' work time; no process start to pay)."""
    scope: dict = {}
    with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
        exec(f"from neuroplanner.cli import main\n{setup}", scope)
        t0 = time.perf_counter()
        exec(work, scope)
    return time.perf_counter() - t0


def one_line_refusal(rc: int, err: str) -> bool:
    return rc == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err


# --- generate and save ---------------------------------------------------------------------------
def _gen_argv(out: Path, seed: int) -> list[str]:
    n = str(EPISODES["generate"])
    return ["generate", "--out", str(out), "--episodes", n, "--seed", str(seed)]


def dataset_round(kind: str, base: Path, rng: random.Random, n: int, rep: Report) -> None:
    """``n`` kills of ``generate --overwrite`` (kind "generate") or of ``save`` (kind "save")
    over an existing dataset of the other seed."""
    base.mkdir(parents=True, exist_ok=True)
    refs = {s: base / f"ref{s}" for s in (1, 2)}
    for s, ref in refs.items():
        if not ref.exists():
            assert cli(*_gen_argv(ref, s))[0] == 0
    ref_digest = {s: digest(r) for s, r in refs.items()}
    work_dir = base / f"work-{kind}"
    work_dir.mkdir()
    out = work_dir / "data"
    user = work_dir / USER_FILE
    user.write_text("\\documentclass{article} my own work\n")
    user_digest = digest(user)
    shutil.copytree(refs[2], out)
    seed = 1

    def job(seed: int) -> tuple[str, str]:
        if kind == "generate":
            return "", f"main({_gen_argv(out, seed) + ['--overwrite']!r})"
        setup = (
            "import numpy as np\n"
            "from neuroplanner.data.dataset import load, save, Dataset\n"
            f"src = load({str(refs[seed])!r})\n"
            "ds = Dataset({k: np.array(v) for k, v in src.arrays.items()}, src.meta)"
        )
        return setup, f"save(ds, {str(out)!r}, overwrite=True)"

    work_s = timed(*job(1))
    cli(*_gen_argv(out, 2), "--overwrite")  # the timing run wrote it: back to seed 2
    done = 0
    while done < n:
        old = 3 - seed
        killed, _ = victim(*job(seed), rng.uniform(0.0, 1.2), work_s)
        if not killed:
            rep.count(kind, rep.finished_first)
        else:
            done += 1
            rep.count(kind, rep.kills)
            _check_dataset_after_kill(kind, out, seed, old, ref_digest, rep)
        rc, err = cli(*_gen_argv(out, seed), "--overwrite")  # the same command again
        if rc != 0 or digest(out) != ref_digest[seed]:
            rep.failures.append(f"{kind}: rerun gave rc {rc} {err.strip()!r} or other bytes")
        leftovers = sorted(set(os.listdir(work_dir)) - {"data", USER_FILE})
        if leftovers:
            rep.failures.append(f"{kind}: left behind {leftovers}")
        if digest(user) != user_digest:
            rep.failures.append(f"{kind}: the user's file changed")
        seed = old


def _check_dataset_after_kill(
    kind: str, out: Path, new: int, old: int, refs: dict[int, dict[str, str]], rep: Report
) -> None:
    rc, err = cli("show", out, "--json")
    if rc == 0:
        d = digest(out)
        state = "new" if d == refs[new] else "old" if d == refs[old] else None
        if state is None:
            rep.failures.append(f"{kind}: show read a dataset that is neither old nor new")
        rep.count(f"{kind}: show found the {state} dataset", rep.outcomes)
    elif one_line_refusal(rc, err):
        rep.count(
            f"{kind}: show refused ({err.split('error: ')[-1][:48].strip()}...)", rep.outcomes
        )
    else:
        rep.failures.append(f"{kind}: show gave rc {rc}: {err.strip()[-300:]!r}")


# --- train ---------------------------------------------------------------------------------------
def _weights(run: Path) -> dict[str, str]:
    from neuroplanner.training.checkpoint import load_tensors

    t = load_tensors(run / "last.safetensors")
    return {k: hashlib.sha256(v.numpy().tobytes()).hexdigest() for k, v in t.items()}


def _history(run: Path) -> list[dict]:
    hist = json.loads((run / "metrics.json").read_text())
    return [{k: v for k, v in r.items() if k != "seconds"} for r in hist]


def train_round(base: Path, rng: random.Random, n: int, rep: Report) -> None:
    """``n`` kills of ``train``; the run is then finished by ``train --resume``."""
    base.mkdir(parents=True, exist_ok=True)
    data = base / "train-data"
    if not data.exists():
        assert cli("generate", "--out", data, "--episodes", "60", "--seed", "3")[0] == 0
    ref = base / "train-ref"
    argv = ["train", "--data", str(data), "--out", str(ref), *TRAIN_ARGS]
    work_s = timed("", f"main({argv!r})")
    ref_w, ref_h = _weights(ref), _history(ref)
    work_dir = base / "work-train"
    work_dir.mkdir()
    user = work_dir / USER_FILE
    user.write_text("my own work\n")
    done = 0
    while done < n:
        run = work_dir / "run"
        run.mkdir()
        note = run / USER_NOTE  # a user's note inside the run directory is never removed
        note.write_text("a note\n")
        argv = ["train", "--data", str(data), "--out", str(run), *TRAIN_ARGS]
        killed, _ = victim("", f"main({argv!r})", rng.uniform(0.0, 1.2), work_s)
        if not killed:
            rep.count("train", rep.finished_first)
        else:
            done += 1
            rep.count("train", rep.kills)
            rc, err = cli(*argv)  # the same command: finishes a run that had no epoch yet
            if rc == 0:
                rep.count("train: the same command finished the run", rep.outcomes)
            elif one_line_refusal(rc, err):
                rep.count("train: the same command refused (pass --resume)", rep.outcomes)
            else:
                rep.failures.append(f"train: rerun gave rc {rc}: {err.strip()[-300:]!r}")
        rc, err = cli(*argv, "--resume")
        if rc != 0:
            rep.failures.append(f"train: --resume gave rc {rc}: {err.strip()[-300:]!r}")
        elif _weights(run) != ref_w or _history(run) != ref_h:
            rep.failures.append("train: the resumed run differs from an unkilled one")
        temps = [f for f in os.listdir(run) if ".np-tmp-" in f]
        if temps:
            rep.failures.append(f"train: temp files left: {temps}")
        if note.read_text() != "a note\n" or user.read_text() != "my own work\n":
            rep.failures.append("train: a user's file changed")
        if sorted(os.listdir(work_dir)) != sorted(["run", USER_FILE]):
            rep.failures.append(f"train: left behind {os.listdir(work_dir)}")
        shutil.rmtree(run)


KINDS = ("generate", "save", "train")


def run(kills: int, seed: int = 0, kinds: tuple[str, ...] = KINDS, episodes: int = 20000) -> Report:
    """``kills`` kills, split evenly over ``kinds`` (generate, save, train)."""
    EPISODES["generate"] = episodes
    rng = random.Random(seed)
    rep = Report()
    per = [kills // len(kinds) + (i < kills % len(kinds)) for i in range(len(kinds))]
    with tempfile.TemporaryDirectory(prefix="np-faults-") as tmp:
        where = Path(tmp)
        for kind, n in zip(kinds, per, strict=True):
            if kind == "train":
                train_round(where, rng, n, rep)
            else:
                dataset_round(kind, where, rng, n, rep)
    return rep


def _main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kills", type=int, default=120, help="kills in total (default 120)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the kill times (default 0)")
    ap.add_argument("--only", default=",".join(KINDS), help="comma list of generate,save,train")
    ap.add_argument("--episodes", type=int, default=20000, help="dataset size (default 20000)")
    a = ap.parse_args()
    t0 = time.perf_counter()
    rep = run(a.kills, a.seed, tuple(a.only.split(",")), a.episodes)
    print(f"kills: {rep.total_kills} {rep.kills}; finished before the kill: {rep.finished_first}")
    for k, v in sorted(rep.outcomes.items()):
        print(f"  {v:4d}  {k}")
    print(f"failures: {len(rep.failures)}")
    for f in rep.failures:
        print(f"  {f}")
    print(f"wall {time.perf_counter() - t0:.0f} s")
    return 1 if rep.failures else 0


if __name__ == "__main__":
    sys.exit(_main())
