"""CLI verbs that act online: ``rollout`` (closed-loop success) and ``export`` (ONNX)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from neuroplanner.cli import command
from neuroplanner.errors import NeuroplannerError


def _add_rollout(p: argparse.ArgumentParser) -> None:
    p.add_argument("run", help="run directory, models/NAME or checkpoint; or 'expert'")
    p.add_argument("--episodes", type=int, default=1000, help="episodes per condition")
    p.add_argument("--p", type=float, default=0.2, help="failure probability (default 0.2)")
    p.add_argument("--budget", type=int, default=1000, help="step budget per episode")
    p.add_argument(
        "--script",
        default=None,
        help="failure script by attempt: F fails, S or . succeeds (then --p)",
    )
    p.add_argument(
        "--stress",
        default=None,
        help="a named stress pattern, or 'all' (see the README for the list)",
    )
    p.add_argument(
        "--sweep",
        action="store_true",
        help="sweep p over 0, 0.1, 0.2, 0.3, 0.45, 0.6 (budgets 30, 100, --budget)",
    )
    p.add_argument("--no-shield", action="store_true", help="measure the raw network")
    p.add_argument("--seed", type=int, default=10_000, help="seed of episode 0 (default 10000)")
    p.add_argument(
        "--baseline", default="", help="comma list of baselines to run beside it: expert, pyperplan"
    )
    p.add_argument(
        "--baseline-episodes",
        type=int,
        default=20,
        help="episodes for the slow pyperplan baseline (default 20)",
    )
    p.add_argument("--traces", type=int, default=2, help="print this many failing traces")
    p.add_argument("--plot", type=Path, default=None, help="with --sweep: PNG of success vs p")
    p.add_argument("--gif", type=Path, default=None, help="write episode 0 as an animated GIF")
    p.add_argument("--json", action="store_true", help="print JSON")


def _policies(a: argparse.Namespace):  # noqa: ANN202 - list of (policy, episodes)
    from neuroplanner.data.encoding import Encoding
    from neuroplanner.evaluation.rollout import BatchPolicy, NetworkPolicy, expert_policy
    from neuroplanner.online.planner import load_planner
    from neuroplanner.world.domain import Domain

    out = []
    if a.run == "expert":
        enc = Encoding(Domain())
    else:
        planner = load_planner(a.run, shield=not a.no_shield, batch=a.episodes)
        enc = planner.encoding
        run = Path(a.run)
        name = run.name if run.is_dir() else run.parent.name
        tag = name + ("" if a.no_shield else "+shield")
        out.append((NetworkPolicy(planner, tag), a.episodes))
    names = [b for b in a.baseline.split(",") if b]
    if a.run == "expert" or "expert" in names:
        out.append((expert_policy(enc), a.episodes))
    if "pyperplan" in names:
        from neuroplanner.baselines.replan import ReplanPolicy

        rp = ReplanPolicy(enc.domain)
        out.append((BatchPolicy(rp.name, rp.decide, rp.reset, enc), a.baseline_episodes))
    unknown = set(names) - {"expert", "pyperplan"}
    if unknown:
        raise NeuroplannerError(f"unknown baseline {sorted(unknown)[0]!r}: use expert, pyperplan")
    return out, enc


def _conditions(a: argparse.Namespace) -> list[tuple[str, float, object]]:
    from neuroplanner.evaluation.rollout import STRESS, SWEEP_P
    from neuroplanner.world.domain import FailureModel, parse_script

    if a.stress is not None:
        if a.stress == "all":
            return [(k, 0.0, v) for k, v in STRESS.items()]
        if a.stress not in STRESS:
            raise NeuroplannerError(f"unknown stress {a.stress!r}: use all or {list(STRESS)}")
        return [(a.stress, 0.0, STRESS[a.stress])]
    if a.sweep:
        return [(f"p={p}", p, FailureModel(p)) for p in SWEEP_P]
    script = parse_script(a.script) if a.script else None
    name = f"script {a.script}, then p={a.p}" if script else f"p={a.p}"
    return [(name, a.p, FailureModel(a.p, script=script))]


@command("rollout", "closed-loop task success under failures")(_add_rollout)
def _rollout(a: argparse.Namespace) -> int:
    from neuroplanner.evaluation.rollout import run_episodes, stress_suite, summarize

    if a.episodes < 1 or a.budget < 1:
        raise NeuroplannerError("episodes and budget must be at least 1")
    if a.stress == "suite":
        if a.run == "expert":
            raise NeuroplannerError("--stress suite scores a trained planner, not the expert")
        res = stress_suite(a.run, episodes=a.episodes)
        if a.json:
            print(json.dumps(res, indent=2))
        else:
            print(
                f"stress suite: {res['episodes']} episodes, success {res['success']} %, "
                f"worst {res['worst']} at {res['worst_success']} %"
            )
        return 0
    conds = _conditions(a)
    policies, enc = _policies(a)
    budgets = tuple(sorted({30, 100, a.budget})) if a.sweep else ()
    rows = []
    for cname, p, fm in conds:
        for pol, n in policies:
            recs = run_episodes(
                pol,
                n,
                fm,
                a.budget,
                a.seed,
                enc.domain.grid,
                enc.domain.continuous,
                progress=sys.stderr.isatty(),
            )
            s = summarize(recs, pol.interventions, budgets, a.traces)
            rows.append({"planner": pol.name, "condition": cname, "p": p, **s})
            if a.gif is not None and pol is policies[0][0] and cname == conds[0][0]:
                _gif(recs[0], a.seed, fm, enc, a.gif)
    if a.plot is not None and a.sweep:
        from neuroplanner.plots import success_vs_p

        success_vs_p(rows, a.plot)
    if a.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(_table(rows, budgets))
    for r in rows:
        for tr in r["failing_traces"]:
            print(
                f"\n{r['planner']} / {r['condition']}: failed episode {tr['episode']} "
                f"({tr['steps']} steps)\n{_clip(tr['listing'])}"
            )
    return 0


def _clip(text: str, n: int = 40) -> str:
    lines = text.splitlines()
    return "\n".join(lines[:n] + ([f"... {len(lines) - n} more"] if len(lines) > n else []))


def _table(rows: list[dict], budgets: tuple[int, ...]) -> str:
    extra = "".join(f" ok@{b} |" for b in budgets)
    head = (
        "| planner | condition | episodes | success % | 95% CI | mean steps | "
        f"steps / expert | shield | inapplicable |{extra}\n"
    )
    head += "|" + "---|" * (9 + len(budgets)) + "\n"
    lines = "".join(
        f"| {r['planner']} | {r['condition']} | {r['episodes']} | {r['success']} | "
        f"{r['ci_low']:.2f}-{r['ci_high']:.2f} | {r['mean_steps']} | {r['steps_over_expert']} | "
        f"{r['shield_interventions']} | {r['inapplicable']} |"
        + "".join(f" {r[f'success_budget_{b}']} |" for b in budgets)
        + "\n"
        for r in rows
    )
    return head + lines


def _gif(rec, seed: int, fm, enc, path: Path) -> None:  # noqa: ANN001
    """Replay episode 0's actions in a fresh env of the same seed and save the frames."""
    from PIL import Image

    from neuroplanner.io import atomic_path
    from neuroplanner.world.env import CubeSwap

    env = CubeSwap(enc.domain.grid, enc.domain.continuous, render_mode="rgb_array")
    env.reset(seed=seed, options={"failures": fm})
    frames = [env.render()]
    for act in rec.actions:
        env.step(act)
        frames.append(env.render())
    imgs = [
        Image.fromarray(f).resize((f.shape[1] * 2, f.shape[0] * 2), Image.NEAREST) for f in frames
    ]
    with atomic_path(path) as tmp:
        imgs[0].save(tmp, format="GIF", save_all=True, append_images=imgs[1:], duration=500, loop=0)
    print(f"wrote {path} ({len(frames)} frames)", file=sys.stderr)


def _add_export(p: argparse.ArgumentParser) -> None:
    p.add_argument("run", type=Path, help="run directory or checkpoint")
    p.add_argument("--onnx", type=Path, required=True, help="ONNX file to write")


@command("export", "export the stepping model to ONNX")(_add_export)
def _export(a: argparse.Namespace) -> int:
    from neuroplanner.online.export import export_onnx

    if a.onnx.exists():
        raise NeuroplannerError(f"{a.onnx} exists: remove it or choose another path")
    info = export_onnx(a.run, a.onnx)
    print(
        f"wrote {a.onnx}: inputs {info['inputs']}, outputs {info['outputs']}, "
        f"max |onnx - torch| {info['max_abs_diff']:.2e}"
    )
    return 0
