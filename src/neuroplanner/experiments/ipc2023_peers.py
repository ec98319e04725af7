"""The peers of the IPC 2023 Blocksworld table, run on the same machine under stated limits.

Each peer is a planner run in its own subprocess on the regenerated task files, under a per-task
CPU-time limit and an address-space limit (Fast Downward enforces both through its own driver,
``--overall-time-limit`` / ``--overall-memory-limit``; the Python peers get them as
``RLIMIT_CPU`` / ``RLIMIT_AS``), with a wall-clock backstop. Every plan a peer writes is checked
by unified-planning's validator on the original files, and scored against the published best
costs (``world/stacking/ipc2023.best_known``).

:data:`PEERS` maps a name to the command that runs it:

* ``lama``: LAMA's first plan (``--alias lama-first``) through the Fast Downward that
  ``up-fast-downward`` ships;
* ``gbfs-ff``: pyperplan's greedy best-first search with h_FF;
* ``wl-gbfs``: the WL-GOOSE-style learned peer (:mod:`neuroplanner.baselines.wlgoose`), GBFS on a
  linear heuristic over wlplan's Weisfeiler-Leman features, trained on the training tasks.

A peer's rows do not depend on our model, so a run is kept as one small JSON (per task: solved,
cost, validity, quality, CPU and wall seconds, why not) with the commit, date, CPU and load it
ran under; :func:`cached` takes such a file back when its limits are the ones asked for.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import read_json, write_json

Command = Callable[[Path, Path, Path, "PeerConfig"], tuple[list[str], Path]]


@dataclass(frozen=True, kw_only=True)
class PeerConfig:
    """The peers' part of the table: which peers, and each one's per-task limits."""

    peers: tuple[str, ...] = ("lama", "gbfs-ff", "wl-gbfs")
    """peer planners (keys of ``PEERS``)"""
    limits_s: tuple[tuple[str, float], ...] = (("gbfs-ff", 10.0), ("lama", 20.0), ("wl-gbfs", 10.0))
    """per-task CPU-time limit of each peer, seconds (the IPC's was 1,800)"""
    memory_mib: int = 8192
    """per-task address-space limit, MiB (the IPC's: 8 GiB)"""
    wl_model: str = ""
    """the wl-gbfs model folder (empty: fit one first, into the run's own folder, and keep its
    training record in the result)"""
    wall_factor: float = 10.0
    """wall-clock backstop: this many times the CPU limit, plus 60 s (a loaded machine
    stretches wall time; the limit that counts is the CPU time)"""

    def limit(self, peer: str) -> float:
        """The CPU-time limit of ``peer``, seconds."""
        limits = dict(self.limits_s)
        if peer not in limits:
            raise NeuroplannerError(f"peer {peer}: no time limit in limits_s {sorted(limits)}")
        return limits[peer]


def _lama(domain: Path, problem: Path, work: Path, cfg: PeerConfig) -> tuple[list[str], Path]:
    import up_fast_downward

    fd = Path(up_fast_downward.__file__).parent / "downward" / "fast-downward.py"
    plan = work / "lama.plan"
    cmd = [sys.executable, str(fd), "--plan-file", str(plan)]
    limit, mib = int(cfg.limit("lama")), cfg.memory_mib
    cmd += ["--overall-time-limit", f"{limit}s", "--overall-memory-limit", f"{mib}M"]
    return [*cmd, "--alias", "lama-first", str(domain), str(problem)], plan


def _gbfs_ff(domain: Path, problem: Path, work: Path, cfg: PeerConfig) -> tuple[list[str], Path]:
    task = work / "task.pddl"  # pyperplan writes its plan beside the problem: a copy in work
    task.write_text(problem.read_text())
    cmd = [sys.executable, "-m", "pyperplan", "-s", "gbf", "-H", "hff", str(domain), str(task)]
    return cmd, work / "task.pddl.soln"


def _wl_gbfs(domain: Path, problem: Path, work: Path, cfg: PeerConfig) -> tuple[list[str], Path]:
    plan, model = work / "wl.plan", cfg.wl_model or str(work / "wl-model")
    cmd = [sys.executable, "-m", "neuroplanner.baselines.wlgoose", "plan", "--model", model]
    return [*cmd, str(domain), str(problem), "--out", str(plan)], plan


PEERS: dict[str, Command] = {"lama": _lama, "gbfs-ff": _gbfs_ff, "wl-gbfs": _wl_gbfs}
FD_WHY = {20: "out of memory", 21: "out of time", 22: "out of memory", 23: "out of time"}
FD_WHY[24] = "out of memory and time"
FD_WHY[12] = "search space exhausted, no plan"


def _limits(cpu_s: float, mib: int) -> Callable[[], None]:
    def set_limits() -> None:  # in the child, before exec
        cpu = max(1, int(round(cpu_s)))
        resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu + 1))
        resource.setrlimit(resource.RLIMIT_AS, (mib << 20, mib << 20))

    return set_limits


def _env() -> dict[str, str]:
    """This process's environment, with this ``neuroplanner`` first on the path (the peers run
    in their own folder, so a relative ``PYTHONPATH`` would not reach it)."""
    import neuroplanner

    root = str(Path(neuroplanner.__file__).resolve().parents[1])
    path = os.environ.get("PYTHONPATH", "")
    return {**os.environ, "PYTHONPATH": root + (os.pathsep + path if path else "")}


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def plan_cost(text: str) -> int:
    """The actions of an IPC plan file (unit cost): its lines that are actions."""
    return sum(1 for x in text.splitlines() if x.strip().startswith("("))


def run_peer(kind: str, domain: Path, problem: Path, cfg: PeerConfig, work: Path) -> dict[str, Any]:
    """Run one peer on one task under ``cfg``'s limits: the plan's text, or why there is none,
    with its CPU and wall seconds."""
    if kind not in PEERS:
        raise NeuroplannerError(f"unknown peer {kind!r}: use one of {sorted(PEERS)}")
    limit = cfg.limit(kind)
    cmd, plan = PEERS[kind](domain, problem, work, cfg)
    plan.unlink(missing_ok=True)
    own = kind == "lama"  # Fast Downward's driver applies the limits to its own components
    wall = cfg.wall_factor * limit + 60.0
    cpu0, t0 = _children_cpu(), time.perf_counter()
    proc = subprocess.Popen(
        cmd,
        cwd=work,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
        start_new_session=True,  # its own process group: a backstop ends every process of it
        preexec_fn=None if own else _limits(limit, cfg.memory_mib),
    )
    try:
        stdout, stderr = proc.communicate(timeout=wall)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        return {"solved": False, "why": f"over the {wall:g} s wall backstop", "wall_s": wall}
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    out = {"cpu_s": round(_children_cpu() - cpu0, 2), "wall_s": round(time.perf_counter() - t0, 2)}
    if proc.returncode in (0, 1, 2, 3) and plan.exists() and plan.stat().st_size:
        return {"solved": True, "text": plan.read_text(), **out}
    tail = (stderr or stdout or "").strip().splitlines()[-1:] or [""]
    if own:
        why = FD_WHY.get(proc.returncode, f"exit {proc.returncode}: {tail[0][:120]}")
    elif proc.returncode == -24 or out["cpu_s"] >= limit - 0.5:  # SIGXCPU
        why = "out of time"
    elif "MemoryError" in (stderr or "") or proc.returncode == -9:
        why = "out of memory"
    else:
        why = f"exit {proc.returncode}, no plan: {tail[0][:120]}"
    return {"solved": False, "why": why, **out}


def _commit() -> str | None:
    """The checkout's commit (short), or ``None`` outside a git checkout."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
        )
    except OSError:
        return None
    return out.stdout.strip() or None


def _meta(
    peers: tuple[str, ...], started: float, load0: tuple[float, ...], commit: str | None
) -> dict[str, Any]:
    from importlib.metadata import PackageNotFoundError, version

    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions: dict[str, str | None] = {}
    for pkg in ("up-fast-downward", "pyperplan", "wlplan", "unified-planning"):
        try:
            versions[pkg] = version(pkg)
        except PackageNotFoundError:
            versions[pkg] = None
    return {
        "peers": list(peers),
        "commit": commit,
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "cpu": cpu,
        "cores": os.cpu_count(),
        "load_before": [round(x, 2) for x in load0],
        "load_after": [round(x, 2) for x in os.getloadavg()],
        "wall_s": round(time.perf_counter() - started, 1),
        "versions": versions,
    }


def run_peers(
    cfg: PeerConfig,
    domain: Path,
    tasks: list[tuple[str, Path, int]],
    log: Callable[[str], None] = print,
    keep: Path | None = None,
) -> dict[str, Any]:
    """Every peer of ``cfg`` on every ``(name, problem file, blocks)``; each plan validated and
    scored. The result (config, the run's commit/date/CPU/load, per-task rows, summary per set)
    is JSON-ready. With ``keep``, the result so far is written there after every task, and the
    tasks a partial file there already holds under the same config are taken from it."""
    from neuroplanner.world.stacking.ipc2023 import best_known
    from neuroplanner.world.stacking.pddl_io import validate

    started, load0, commit = time.perf_counter(), os.getloadavg(), _commit()
    done: dict[str, dict[str, Any]] = {}
    if keep is not None and keep.is_file():
        old = read_json(keep, "peers' results")
        if isinstance(old, dict) and old.get("config") == json.loads(json.dumps(asdict(cfg))):
            done = {r["task"]: r for r in old.get("tasks", [])}
            if done:
                log(f"{len(done)} tasks taken from {keep}")
    rows: list[dict[str, Any]] = []
    trained: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="ipc2023-peers-") as tmp:
        work = Path(tmp)
        if "wl-gbfs" in cfg.peers and not cfg.wl_model:
            from neuroplanner.baselines.wlgoose import train

            trained = train(work / "wl-model", log=log)
        for name, prob, blocks in tasks:
            if name in done:
                rows.append(done[name])
                continue
            best = best_known(name)
            row: dict[str, Any] = {"task": name, "blocks": blocks, "best_known": best}
            for peer in cfg.peers:
                res = run_peer(peer, domain, prob, cfg, work)
                if res.pop("solved"):
                    text = res.pop("text")
                    why = validate(domain, prob, text)
                    res["cost"] = plan_cost(text)
                    res["valid"] = why is None
                    res["quality"] = round(min(1.0, best / res["cost"]), 4) if why is None else 0.0
                    if why is not None:
                        res["why"] = f"invalid plan: {why}"
                row[peer] = res
                log(f"{name} ({blocks} blocks) {peer}: {_line(res)}")
            rows.append(row)
            if keep is not None:
                write_json(keep, _result(cfg, rows, (started, load0, commit), False, trained))
    return _result(cfg, rows, (started, load0, commit), True, trained)


def _result(
    cfg: PeerConfig,
    rows: list[dict[str, Any]],
    when: tuple[float, tuple[float, ...], str | None],
    complete: bool,
    trained: dict[str, Any],
) -> dict[str, Any]:
    run = {**_meta(cfg.peers, *when), "complete": complete}
    if trained:
        run["wl_train"] = trained
    return {
        "config": asdict(cfg),
        "runs": [run],
        "tasks": rows,
        "summary": summary(rows, cfg.peers),
    }


def _line(res: dict[str, Any]) -> str:
    if res.get("valid"):
        return f"cost {res['cost']}, quality {res['quality']:.3f}, {res.get('cpu_s')} s CPU"
    return f"{res.get('why')} ({res.get('cpu_s', res.get('wall_s'))} s)"


def _set_of(task: str) -> str:
    return task.split("/")[1] if task.count("/") >= 2 else "all"


def summary(rows: list[dict[str, Any]], peers: tuple[str, ...]) -> dict[str, Any]:
    """Per peer and per set (easy, medium, hard, all): tasks tried, solved (valid plans),
    quality, Σ cost and Σ best known cost over the solved tasks, the largest task solved."""
    out: dict[str, Any] = {}
    for peer in peers:
        by: dict[str, Any] = {}
        for set_name in ("easy", "medium", "hard", "all"):
            mine = [r for r in rows if peer in r and set_name in (_set_of(r["task"]), "all")]
            if not mine:
                continue
            ok = [r for r in mine if r[peer].get("valid")]
            by[set_name] = {
                "tried": len(mine),
                "solved": len(ok),
                "quality": round(sum(r[peer].get("quality", 0.0) for r in mine), 2),
                "sum_cost": sum(r[peer]["cost"] for r in ok),
                "sum_best_known": sum(r["best_known"] for r in ok),
                "max_blocks_solved": max((r["blocks"] for r in ok), default=0),
            }
        out[peer] = by
    return out


def merge(old: dict[str, Any], new: dict[str, Any]) -> dict[str, Any]:
    """``old`` with the peers of ``new`` (their rows replaced, the others kept; a task ``new``
    did not reach keeps no row of them), under the same memory limit."""
    if old["config"]["memory_mib"] != new["config"]["memory_mib"]:
        raise NeuroplannerError("the runs to merge have different memory limits")
    fresh = new["config"]["peers"]
    peers = [p for p in old["config"]["peers"] if p not in fresh] + list(fresh)
    limits = {**dict(old["config"]["limits_s"]), **dict(new["config"]["limits_s"])}
    by = {r["task"]: r for r in new["tasks"]}
    tasks = []
    for r in old["tasks"]:
        row = {k: v for k, v in r.items() if k not in fresh}
        row.update({p: by[r["task"]][p] for p in fresh if p in by.get(r["task"], {})})
        tasks.append(row)
    runs = [r for r in old["runs"] if set(r["peers"]) - set(fresh)] + new["runs"]
    config = {**new["config"], "peers": peers, "limits_s": sorted(limits.items())}
    return {"config": config, "runs": runs, "tasks": tasks, "summary": summary(tasks, tuple(peers))}


def concat(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """Runs of the same peers under the same config on different tasks (one run split over
    processes) as one: the tasks in the track's order, every run's record kept."""
    cfg = parts[0]["config"]
    if any(p["config"] != cfg for p in parts):
        raise NeuroplannerError("the runs to join have different peers or limits")
    rows = {r["task"]: r for p in parts for r in p["tasks"]}
    order = {"easy": 0, "medium": 1, "hard": 2}
    tasks = sorted(rows.values(), key=lambda r: (order.get(_set_of(r["task"]), 3), r["task"]))
    runs = [run for p in parts for run in p["runs"]]
    return {
        "config": cfg,
        "runs": runs,
        "tasks": tasks,
        "summary": summary(tasks, tuple(cfg["peers"])),
    }


def cached(path: Path, cfg: PeerConfig, names: list[str]) -> dict[str, Any] | None:
    """The kept run at ``path`` cut to ``names``, when it ran every peer of ``cfg`` under the
    same limits on every one of those tasks; else ``None`` (run them)."""
    if not path.is_file():
        return None
    res = read_json(path, "peers' results")
    if not isinstance(res, dict) or "config" not in res or "tasks" not in res:
        raise NeuroplannerError(f"{path}: not a peers' results file")
    have = res["config"]
    limits = {k: v for k, v in have.get("limits_s", [])}
    same = have.get("memory_mib") == cfg.memory_mib and all(
        p in have.get("peers", []) and limits.get(p) == cfg.limit(p) for p in cfg.peers
    )
    rows = {r["task"]: r for r in res["tasks"]}
    if not same or any(n not in rows for n in names):
        return None
    cut = [rows[n] for n in names]
    return {**res, "tasks": cut, "summary": summary(cut, cfg.peers), "cached_from": str(path)}


def markdown(res: dict[str, Any]) -> str:
    """The peers' table: per peer and set, limits, coverage, quality, Σ cost / Σ best known
    over the solved tasks."""
    cfg = res["config"]
    limits = {k: v for k, v in cfg["limits_s"]}
    lines = [
        "| peer | limit (CPU s, MiB) | set | solved | quality | Σ cost / Σ best known (solved) "
        "| largest solved |",
        "|---|---|---|---|---|---|---|",
    ]
    for peer, by in res["summary"].items():
        for set_name, s in by.items():
            ratio = s["sum_cost"] / s["sum_best_known"] if s["sum_best_known"] else 0.0
            lines.append(
                f"| {peer} | {limits[peer]:g}, {cfg['memory_mib']} | {set_name} | "
                f"{s['solved']}/{s['tried']} | {s['quality']:.2f} | {s['sum_cost']} / "
                f"{s['sum_best_known']} = {ratio:.3f} | {s['max_blocks_solved']} |"
            )
    for m in res.get("runs", []):
        lines.append(
            f"\n{', '.join(m['peers'])}: ran until {m.get('date')}"
            + ("" if m.get("complete", True) else " (stopped; its tasks so far kept)")
            + f", commit {m.get('commit')}, {m.get('cpu')}, load {m.get('load_before')} → "
            f"{m.get('load_after')}"
            + (f" (kept in {res['cached_from']})" if "cached_from" in res else "")
        )
    return "\n".join(lines) + "\n"


def write(path: Path, res: dict[str, Any]) -> None:
    """Keep a run (atomically)."""
    write_json(path, res)
