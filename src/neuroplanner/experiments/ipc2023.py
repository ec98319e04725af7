"""``reproduce ipc2023-blocksworld``: the IPC 2023 learning-track Blocksworld table.

Over the 90 test tasks (regenerated from the published seeds, checked by SHA-256, written
under ``out/tasks``): coverage, the IPC quality score Σ min(1, best known / cost) against the
published costs, Σ cost against Σ of the proven lower bounds, time per task by size (and own
tasks of 1,000 and 2,000 blocks), every plan validated by unified-planning; then the closed
loop under failures on the tasks' initial states, per set and p (success with its one-sided
95 % Clopper-Pearson and its Wilson lower bound, steps against the expert on the same seeds,
CPU seconds). The policy is pluggable (``expert`` or a learned
model). The peers (LAMA, pyperplan GBFS h_FF, the WL-GOOSE-style learned peer) run once per
experiment on the same tasks under the stated limits of :class:`PeerConfig`
(:mod:`neuroplanner.experiments.ipc2023_peers`); their rows do not depend on the policy, so a
kept run (``docs/ipc2023-peers.json``) under the same limits is taken back instead.
"""

from __future__ import annotations

import json
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from neuroplanner.evaluation.rollout import clopper_pearson_lower, wilson
from neuroplanner.experiments.ipc2023_peers import PeerConfig, cached, run_peers
from neuroplanner.experiments.ipc2023_peers import markdown as peers_markdown
from neuroplanner.io import check_out_dir, write_json, write_text


@dataclass(frozen=True, kw_only=True)
class IpcConfig:
    """One run of the table."""

    policy: str = "expert"
    """expert, gn1, us-greedy, or a learned model (directory or shipped name)"""
    sets: tuple[str, ...] = ("easy", "medium", "hard")
    """which test sets (easy 5-30, medium 35-150, hard 160-488 blocks)"""
    ids: tuple[int, ...] = ()
    """a subset of instance ids in each set (empty: all 30)"""
    peers: tuple[str, ...] = ("lama", "gbfs-ff", "wl-gbfs")
    """peers whose rows stand beside this policy's: lama (Fast Downward lama-first), gbfs-ff
    (pyperplan), wl-gbfs (WL features, a linear heuristic, GBFS); run under the experiment's
    PeerConfig limits"""
    lb_rounds: int = 60
    """separation rounds of the LP lower bound (0: the packing bound only)"""
    big_sizes: tuple[int, ...] = (1000, 2000)
    """own-generated sizes timed beside the test tasks"""
    closed_loop_p: tuple[float, ...] = (0.2, 0.45)
    """failure probabilities of the closed loop"""
    q: float = 0.05
    """disturbance probability per step in the closed loop"""
    closed_loop_max_blocks: int = 500
    """closed loop only on tasks up to this many blocks"""
    closed_loop_episodes: int = 1
    """closed-loop episodes per task and failure probability"""
    closed_loop_expert_max_blocks: int = 500
    """the expert on the same seeds only on tasks up to this many blocks"""
    closed_loop_only: bool = False
    """skip the open-loop plans (and peers, own sizes): the closed loop alone"""
    seed: int = 0
    """closed-loop seed (episode j of task k, k = 30 * set index + id - 1 over easy, medium,
    hard, uses seed + k * episodes + j)"""


QUICK = IpcConfig(
    ids=(1, 10, 20, 30),
    lb_rounds=20,
    big_sizes=(1000,),
    closed_loop_max_blocks=150,
)


def run_table(cfg: IpcConfig, out: Path, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Run the table; write ``out/results.json``; return it."""
    from neuroplanner.baselines.stacking import load_policy, policy_plan
    from neuroplanner.world.stacking import ipc2023 as ipc
    from neuroplanner.world.stacking.expert import lower_bound
    from neuroplanner.world.stacking.hitting import strong_lower_bound
    from neuroplanner.world.stacking.pddl_io import plan_text, read_task, validate

    out = check_out_dir(out)
    tasks_dir = out / "tasks"
    sets = tuple(s for s in ipc.TEST_SETS if s.folder.split("/")[1] in cfg.sets)
    ipc.write_tasks(tasks_dir, sets)
    domain = tasks_dir / "domain.pddl"
    policy = load_policy(cfg.policy)
    rows: list[dict[str, Any]] = []
    work = Path(tempfile.mkdtemp(prefix="ipc2023-"))
    looped: list[tuple[str, int, str, int]] = []  # set, global index, task, blocks
    for s in sets:
        for k, blocks, _seed in s.sizes():
            if cfg.ids and k not in cfg.ids:
                continue
            name = ipc.task_name(s.folder, k)
            short = s.folder.split("/")[1]
            looped.append(
                (short, 30 * ("easy", "medium", "hard").index(short) + k - 1, name, blocks)
            )
            if cfg.closed_loop_only:
                continue
            prob = tasks_dir / name
            pt = read_task(domain, prob)
            t0, c0 = time.perf_counter(), time.process_time()
            plan = policy_plan(policy, pt.task)
            secs, cpu = time.perf_counter() - t0, time.process_time() - c0
            text = plan_text(pt, plan)
            why = validate(domain, prob, text)
            best = ipc.best_known(name)
            row: dict[str, Any] = {
                "task": name,
                "blocks": blocks,
                "cost": len(plan),
                "seconds": round(secs, 4),
                "cpu_seconds": round(cpu, 4),
                "valid": why is None,
                "best_known": best,
                "quality": min(1.0, best / len(plan)) if why is None and plan else 0.0,
                "lb": lower_bound(pt.task, pt.task.init),
            }
            row["lb_strong"] = (
                strong_lower_bound(pt.task, pt.task.init, cfg.lb_rounds)
                if cfg.lb_rounds
                else row["lb"]
            )
            rows.append(row)
            log(
                f"{name}: {blocks} blocks, cost {row['cost']} (lb {row['lb_strong']}, best "
                f"known {best}), {secs:.2f} s ({cpu:.2f} s CPU), valid {row['valid']}"
            )
    big = []
    for n in () if cfg.closed_loop_only else cfg.big_sizes:
        text = ipc.problem_text(n, 1, 5000 + n, "own")
        prob = work / f"own-{n}.pddl"
        prob.write_text(text)
        pt = read_task(domain, prob)
        t0, c0 = time.perf_counter(), time.process_time()
        plan = policy_plan(policy, pt.task)
        secs, cpu = time.perf_counter() - t0, time.process_time() - c0
        big.append(
            {
                "blocks": n,
                "seed": 5000 + n,
                "cost": len(plan),
                "seconds": round(secs, 3),
                "cpu_seconds": round(cpu, 3),
                "lb": lower_bound(pt.task, pt.task.init),
                "valid": validate(domain, prob, plan_text(pt, plan)) is None,
            }
        )
        log(f"own {n} blocks: cost {len(plan)}, {secs:.2f} s ({cpu:.2f} s CPU)")
    loops = []
    for p in cfg.closed_loop_p:
        for set_name in cfg.sets:
            runs = [t for t in looped if t[0] == set_name and t[3] <= cfg.closed_loop_max_blocks]
            if runs:
                loops.append(_loop(cfg, p, set_name, runs, tasks_dir, policy, log))
    valid = [r for r in rows if r["valid"]]
    summary = {
        "tasks": len(rows),
        "coverage": len(valid),
        "quality": round(sum(r["quality"] for r in rows), 2),
        "sum_cost": sum(r["cost"] for r in valid),
        "sum_lb": sum(r["lb_strong"] for r in valid),
        "sum_lb_packing": sum(r["lb"] for r in valid),
    }
    result = {
        "config": asdict(cfg),
        "policy": getattr(policy, "name", cfg.policy),
        "summary": summary,
        "tasks": rows,
        "big": big,
        "closed_loop": loops,
        "source": ipc.reference()["source"],
    }
    write_json(out / "results.json", result)
    return result


def _loop(
    cfg: IpcConfig,
    p: float,
    set_name: str,
    runs: list[tuple[str, int, str, int]],
    tasks_dir: Path,
    policy: Any,
    log: Callable[[str], None],
) -> dict[str, Any]:
    """The closed loop on ``runs``' initial states at failure probability ``p``: one row per
    task (episodes, successes, steps, the expert's steps on the same seeds, CPU seconds)."""
    from neuroplanner.world.harness import run_episode
    from neuroplanner.world.stacking.env import ExpertPolicy, StackEnv
    from neuroplanner.world.stacking.pddl_io import read_task

    same = getattr(policy, "name", "") == "expert"
    rows = []
    for _set, k, name, blocks in runs:
        task = read_task(tasks_dir / "domain.pddl", tasks_dir / name).task
        row: dict[str, Any] = {"task": name, "blocks": blocks, "episodes": 0, "success": 0}
        row |= {"steps": 0, "cpu_s": 0.0, "expert_steps": None, "expert_cpu_s": None}
        with_expert = same or blocks <= cfg.closed_loop_expert_max_blocks
        for j in range(cfg.closed_loop_episodes):
            seed = cfg.seed + k * cfg.closed_loop_episodes + j
            t0 = time.process_time()
            ep = run_episode(StackEnv(task=task, p=p, q=cfg.q), policy, seed)
            row["cpu_s"] += time.process_time() - t0
            row["episodes"] += 1
            row["success"] += int(ep.success)
            row["steps"] += ep.steps
            if with_expert:
                t0 = time.process_time()
                ex = (
                    ep
                    if same
                    else run_episode(StackEnv(task=task, p=p, q=cfg.q), ExpertPolicy(), seed)
                )
                row["expert_cpu_s"] = (row["expert_cpu_s"] or 0.0) + time.process_time() - t0
                row["expert_steps"] = (row["expert_steps"] or 0) + ex.steps
        row["cpu_s"] = round(row["cpu_s"], 2)
        if row["expert_cpu_s"] is not None:
            row["expert_cpu_s"] = round(row["expert_cpu_s"], 2)
        rows.append(row)
        log(
            f"loop p={p} {name}: {row['success']}/{row['episodes']}, steps {row['steps']} "
            f"(expert {row['expert_steps']}), {row['cpu_s']:.1f} s"
        )
    eps = sum(r["episodes"] for r in rows)
    ok = sum(r["success"] for r in rows)
    paired = [r for r in rows if r["expert_steps"] is not None]
    out = {
        "set": set_name,
        "p": p,
        "q": cfg.q,
        "episodes": eps,
        "success": ok,
        "clopper_pearson_lo": clopper_pearson_lower(ok, eps),
        "wilson_lo": wilson(ok, eps)[0],
        "steps": sum(r["steps"] for r in rows),
        "paired_episodes": sum(r["episodes"] for r in paired),
        "paired_steps": sum(r["steps"] for r in paired),
        "expert_steps": sum(r["expert_steps"] for r in paired),
        "cpu_s": round(sum(r["cpu_s"] for r in rows), 1),
        "expert_cpu_s": round(sum(r["expert_cpu_s"] for r in paired), 1),
        "tasks": rows,
    }
    log(
        f"closed loop {set_name} p={p} q={cfg.q}: {ok}/{eps} (one-sided 95 % lower "
        f"{out['clopper_pearson_lo']:.2f} %), steps {out['paired_steps']} vs expert "
        f"{out['expert_steps']} on {out['paired_episodes']} paired episodes"
    )
    return out


def markdown(res: dict[str, Any]) -> str:
    """The table in Markdown."""
    s = res["summary"]
    lines = [
        f"IPC 2023 Blocksworld ({s['tasks']} test tasks), policy {res['policy']}",
        "",
        "| planner | coverage | quality | Σ cost / Σ lower bound |",
        "|---|---|---|---|",
        f"| {res['policy']} | {s['coverage']}/{s['tasks']} | {s['quality']} | "
        f"{s['sum_cost']} / {s['sum_lb']} = {s['sum_cost'] / max(s['sum_lb'], 1):.3f} |",
    ]
    lines += _times(res)
    if not s["tasks"]:  # the closed loop alone
        lines = [f"IPC 2023 Blocksworld, closed loop only, policy {res['policy']}"]
    if res["closed_loop"]:
        lines += [
            "",
            "| set | p | q | episodes | success | 95 % lower (CP) | mean steps | steps / expert "
            "(paired episodes) | CPU s |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
    for c in res["closed_loop"]:
        ratio = c["paired_steps"] / c["expert_steps"] if c["expert_steps"] else float("nan")
        lines.append(
            f"| {c['set']} | {c['p']} | {c['q']} | {c['episodes']} | {c['success']} | "
            f"{c['clopper_pearson_lo']:.2f} % | {c['steps'] / max(c['episodes'], 1):.1f} | "
            f"{ratio:.3f} ({c['paired_episodes']}) | {c['cpu_s']:.0f} |"
        )
    return "\n".join(lines) + "\n"


def _times(res: dict[str, Any]) -> list[str]:
    """Seconds per task by set (mean and max, CPU and wall) and for the own large tasks."""
    lines = ["", "| tasks | blocks | CPU s per task, mean / max | wall s, max | valid |"]
    lines.append("|---|---|---|---|---|")
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in res["tasks"]:
        groups.setdefault(r["task"].split("/")[1] if "/" in r["task"] else "test", []).append(r)
    for r in res["big"]:
        groups[f"own {r['blocks']}"] = [r]
    for name, rs in groups.items():
        cpu = [r.get("cpu_seconds", r["seconds"]) for r in rs]
        blocks = sorted(r["blocks"] for r in rs)
        span = f"{blocks[0]}" if blocks[0] == blocks[-1] else f"{blocks[0]}–{blocks[-1]}"
        lines.append(
            f"| {name} ({len(rs)}) | {span} | {sum(cpu) / len(cpu):.2f} / {max(cpu):.2f} | "
            f"{max(r['seconds'] for r in rs):.2f} | {sum(r['valid'] for r in rs)}/{len(rs)} |"
        )
    return lines if len(lines) > 2 else []


@dataclass(frozen=True)
class IpcExperiment:
    """``neuroplanner reproduce ipc2023-blocksworld``: the table for each policy of
    ``configs`` in turn (the learned planner with the peers first, then the designs beside it),
    results-NAME.md and .json under ``out``, each policy's per-task records under
    ``out/NAME/POLICY``; the peers' (:func:`peer_rows`) under ``out/NAME/peers.json``."""

    name: str = "ipc2023-blocksworld"
    description: str = (
        "IPC 2023 learning-track Blocksworld, 90 test tasks: the learned planner, the expert "
        "and the greedy US; coverage, quality, cost over a proven bound, time by size, peers, "
        "closed loop under failures"
    )
    configs: tuple[IpcConfig, ...] = (
        IpcConfig(policy="blocksworld"),
        IpcConfig(policy="expert", peers=()),
        IpcConfig(policy="us-greedy", peers=(), big_sizes=(), closed_loop_p=()),
    )
    peer_config: PeerConfig = PeerConfig()
    """the peers' limits (the peers named by the configs run under them)"""
    peers_kept: str = "docs/ipc2023-peers.json"
    """a kept peers' run, taken back when it ran the same limits on these tasks ('': run them)"""

    def run(self, out: Path, workers: int = 2, log: Callable[[str], None] = print) -> str:
        tables, summary = [], {}
        for cfg in self.configs:
            res = run_table(cfg, Path(out) / self.name / cfg.policy, log)
            tables.append(markdown(res))
            summary[cfg.policy] = {**res["summary"], "big": res["big"], "loop": res["closed_loop"]}
        peers = peer_rows(self, Path(out) / self.name, log)
        if peers is not None:
            tables.append(peers_markdown(peers))
            summary["peers"] = peers["summary"]
        table = "\n".join(tables)
        write_text(Path(out) / f"results-{self.name}.md", table)
        write_text(Path(out) / f"results-{self.name}.json", json.dumps(summary, indent=2) + "\n")
        return table


def peer_rows(
    exp: IpcExperiment, out: Path, log: Callable[[str], None] = print
) -> dict[str, Any] | None:
    """The peers named by ``exp``'s configs on the tasks of the first config that names any,
    under ``exp.peer_config``'s limits: taken from ``exp.peers_kept`` when it holds them under
    the same limits, else run; written to ``out/peers.json``. ``None`` when no config names a
    peer."""
    from neuroplanner.world.stacking import ipc2023 as ipc

    named = [c for c in exp.configs if c.peers]
    if not named:
        return None
    first = named[0]
    peers = tuple(dict.fromkeys(p for c in named for p in c.peers))
    pcfg = replace(exp.peer_config, peers=peers)
    sets = tuple(s for s in ipc.TEST_SETS if s.folder.split("/")[1] in first.sets)
    chosen = [
        (ipc.task_name(s.folder, k), b)
        for s in sets
        for k, b, _ in s.sizes()
        if not first.ids or k in first.ids
    ]
    res = cached(Path(exp.peers_kept), pcfg, [n for n, _ in chosen]) if exp.peers_kept else None
    if res is not None:
        log(f"peers: {len(chosen)} tasks taken from {exp.peers_kept} (same limits)")
    else:
        tasks_dir = check_out_dir(out) / "peers-tasks"
        ipc.write_tasks(tasks_dir, sets)
        tasks = [(n, tasks_dir / n, b) for n, b in chosen]
        res = run_peers(pcfg, tasks_dir / "domain.pddl", tasks, log, keep=out / "peers.json")
    write_json(out / "peers.json", res)
    return res


IPC2023 = {e.name: e for e in (IpcExperiment(),)}


def reproduce(out: Path, log: Callable[[str], None] = print, quick: bool = False) -> str:
    """The full table (``quick``: the subset :data:`QUICK`, expert only) under ``out``."""
    configs = (QUICK,) if quick else IpcExperiment.configs
    return IpcExperiment(configs=configs).run(out, log=log)
