"""The blocksworld planner building and unbuilding towers on the simulated Panda
(``neuroplanner/PandaStack-v0``): seeded episodes, their table, and a GIF of a tower built under
failures. ``neuroplanner panda towers`` and ``neuroplanner reproduce panda-towers`` call
:func:`towers_table`.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from neuroplanner.errors import NeuroplannerError


@dataclass(frozen=True)
class PandaTowersConfig:
    """Panda towers: the planner, the failure probability, the seeded episodes, the outputs."""

    run: str = "blocksworld"
    """the blocksworld model (a directory or a shipped model's name) or 'expert'"""
    episodes: int = 100
    """episodes (episode k is seeded seed + k)"""
    p: float = 0.2
    """probability that a primitive is perturbed (physics decides what follows)"""
    seed: int = 40_000
    """seed of episode 0"""
    cubes: int = 8
    """cubes on the table (towers of up to 5 in the start and the goal)"""
    perception: str = field(default="truth", metadata={"choices": ("truth", "camera")})
    """what the planner is shown: truth (the simulator's poses) or camera (depth + mask)"""
    budget: int | None = None
    """step budget per episode (none: 20 N + 50)"""
    probe: bool = True
    """measure the deepest interpenetration at every simulator step"""
    gif: str | None = None
    """write a GIF (640 x 480) of the first solved episode with a failed primitive and a goal
    tower of 3 or more, replayed from its seed"""
    out: str | None = None
    """directory for results-panda-towers.json (every episode) and the table as markdown"""


def tower_policy(run: str) -> Any:
    """The learned blocksworld planner of ``run`` (``load_stack_policy``) or the expert."""
    if run == "expert":
        from neuroplanner.world.stacking.env import ExpertPolicy

        return ExpertPolicy()
    from neuroplanner.online.stacking import load_stack_policy

    return load_stack_policy(run)


def run_tower_episode(policy: Any, env: Any, seed: int, frames: list | None = None) -> dict:
    """One episode of ``policy`` (``reset(task)``, ``act(state)``) in a ``PandaStack``: the
    harness's scalar loop (:func:`neuroplanner.world.harness.run_episode`) through
    :class:`_Filmed`, which notes each step's action and verdict; with ``frames`` a list,
    captioned 640 x 480 frames are appended to it. Returns the record."""
    from neuroplanner.world.domain import cube_name
    from neuroplanner.world.harness import run_episode

    t0, c0 = time.perf_counter(), time.process_time()
    s0 = env.scene.steps
    film = _Filmed(env, frames)
    run_episode(film, policy, seed, view=_perceived)
    label, info = film.label, film.info
    term, trunc = film.ended
    rec: dict[str, Any] = {"seed": seed, "actions": film.actions, "outcomes": film.outcomes}
    env.monitor.frames = None
    deep, where = env.scene.deepest
    goal_towers = _goal_towers(env.task)
    rec.update(
        success=bool(term and info["solved"] and not env.lost and not info["livelock"]),
        steps=env.t,
        failures=env.primitive_failures,
        refused=env.refused,
        sent_infeasible=env.sent_infeasible,
        inapplicable=env.inapplicable,
        toppled=env.toppled,
        tidied=env.tidied,
        pushes=env.pushes,
        lost=env.lost,
        livelock=info["livelock"],
        truncated=bool(trunc),
        deepest_mm=round(1000 * deep, 3),
        deepest_where=where,
        goal_height=max(len(t) for t in goal_towers),
        start_height=max(len(t) for t in env.task.init.towers()),
        goal=" | ".join("".join(cube_name(c) for c in t) for t in goal_towers),
        percepts=env.percepts,
        percept_wrong=env.percept_wrong,
        sim_steps=env.scene.steps - s0,
        wall_s=round(time.perf_counter() - t0, 3),
        cpu_s=round(time.process_time() - c0, 3),
    )
    if frames is not None:  # after the record: the arm steps back, the last frame shows all
        from neuroplanner.world.panda.primitives import Arm
        from neuroplanner.world.panda.scene import HOME

        Arm(env.scene, env.motion).move(np.asarray(HOME), 1.0)
        label[:] = [f"{label[0]}: {label[1]}", "after the episode: the arm steps back"]
        frames += [_frame(env, label)] * 6
    return rec


def _goal_towers(task: Any) -> list[list[int]]:
    from neuroplanner.world.stacking.state import TABLE, StackState

    return StackState(tuple(TABLE if g is None else g for g in task.goal)).towers()


def _say(act: Any, names: tuple[str, ...]) -> str:
    from neuroplanner.world.stacking.state import Op

    if act.op is Op.DONE:
        return "done"
    if act.op in (Op.STACK, Op.UNSTACK):
        return f"{act.op.name.lower()}({names[act.block]}, {names[act.dest]})"
    return f"{act.op.name.lower()}({names[act.block]})"


def _verdict(info: dict) -> str:
    if info.get("livelock"):
        return f"ended: {info['livelock']}"
    if info.get("refused"):
        return f"refused, not sent: {info['refused']}"
    if info.get("inapplicable"):
        return f"inapplicable: {info['inapplicable']}"
    if info["outcome"] is None:
        return "task solved" if info["solved"] else "done, but not solved"
    v = ("FAILED" if info["failed"] else "ok") + f" ({info['outcome']})"
    if info.get("perturbation"):
        v += f", perturbed: {info['perturbation']}"
    if info.get("tidied"):
        v += f"; tidied {len(info['tidied'])}"
    return v


VIEW = {"target": (0.45, 0.0, 0.3), "distance": 1.45, "yaw": 50.0, "pitch": -28.0, "fov": 50.0}
"""The viewer's camera for the towers: nearer than the other Panda frames', the arm in view."""


def _frame(env: Any, label: list[str]) -> np.ndarray:
    from neuroplanner.world.panda.camera import caption

    goal = "goal (bottom to top): " + _goal_text(env.task)
    phase = getattr(env, "phase", "")
    lines = [*label, phase] if phase else [*label, ""]
    return caption(tower_snapshot(env), [*lines, goal])


def tower_snapshot(env: Any, size: tuple[int, int] = (640, 480)) -> np.ndarray:
    """An (H, W, 3) view of the arm and the towers, each tower labelled once above its top
    with its cubes' letters bottom to top, each in its cube's colour (cube labels one per cube
    overlap on a tower)."""
    from PIL import Image, ImageDraw

    from neuroplanner.world.panda.camera import project
    from neuroplanner.world.panda.perception import perceive
    from neuroplanner.world.panda.scene import colour_of
    from neuroplanner.world.panda.towers import read_towers

    s = env.scene
    pb, c = s.pb, s.cid
    w, h = size
    vm = pb.computeViewMatrixFromYawPitchRoll(
        VIEW["target"], VIEW["distance"], VIEW["yaw"], VIEW["pitch"], 0, 2, physicsClientId=c
    )
    pm = pb.computeProjectionMatrixFOV(VIEW["fov"], w / h, 0.05, 5.0, physicsClientId=c)
    _, _, rgba, _, _ = pb.getCameraImage(
        w,
        h,
        vm,
        pm,
        renderer=pb.ER_TINY_RENDERER,
        shadow=1,
        lightDirection=(0.4, -0.6, 1.0),
        physicsClientId=c,
    )
    img = Image.fromarray(np.asarray(rgba, np.uint8).reshape(h, w, 4)[..., :3].copy())
    draw = ImageDraw.Draw(img)
    state = read_towers(perceive(s), s.cfg.cube)
    groups = state.towers() + ([[state.held]] if state.held is not None else [])
    for t in groups:
        top = s.cube_pose(t[-1])[0] + (0.0, 0.0, 0.035)
        x, y = (float(v) for v in project(np.array([top]), vm, pm, size)[0])
        width = 8 * len(t) + 4
        draw.rectangle([x - width / 2, y - 14, x + width / 2, y - 1], fill=(0, 0, 0))
        for k, cube in enumerate(t):
            draw.text(
                (x - width / 2 + 3 + 8 * k, y - 13), env.task.blocks[cube], fill=colour_of(cube)
            )
    return np.asarray(img)


def _goal_text(task: Any) -> str:
    return "  ".join("".join(task.blocks[c] for c in t) for t in _goal_towers(task))


def _record(env: Any, frames: list, label: list[str]) -> None:
    frames.append(_frame(env, label))
    env.monitor.frames = lambda scene: frames.append(_frame(env, label))
    env.monitor.frame_every = 24  # the monitor runs every 4 steps: a frame per 0.4 s simulated


def _perceived(env: gym.Env, obs: Any, info: Any) -> Any:
    """What the planner decides from: the towers as perception reads them (``env.state``)."""
    return env.unwrapped.state  # type: ignore[attr-defined]


class _Filmed(gym.Wrapper[Any, Any, Any, Any]):
    """A ``PandaStack`` that notes each step's action (as words) and verdict, its last info
    and how it ended, and with ``frames`` a list films the episode into it: a frame at the
    start, frames during every motion captioned with the step and primitive, and the
    verdict's frame twice after each step."""

    def __init__(self, env: Any, frames: list | None) -> None:
        super().__init__(env)
        self.frames = frames
        self.label = ["step 0: start", ""]
        self.actions: list[str] = []
        self.outcomes: list[str] = []
        self.info: dict[str, Any] = {}
        self.ended = (False, False)

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        out = self.env.reset(**kwargs)
        if self.frames is not None:
            _record(self.env.unwrapped, self.frames, self.label)
        return out

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        env = self.env.unwrapped
        text = _say(action, env.task.blocks)  # type: ignore[attr-defined]
        self.label[:] = [f"step {env.t + 1}: {text}", "executing ..."]  # type: ignore[attr-defined]
        obs, reward, term, trunc, info = self.env.step(action)
        self.actions.append(text)
        self.outcomes.append(_verdict(info))
        self.label[:] = [f"step {env.t}: {text}", _verdict(info)]  # type: ignore[attr-defined]
        if self.frames is not None:
            self.frames.append(_frame(env, self.label))
            self.frames.append(self.frames[-1])
        self.info, self.ended = info, (term, trunc)
        return obs, reward, term, trunc, info


def tower_row(name: str, cfg: PandaTowersConfig, recs: list[dict]) -> dict:
    """The table's line for one planner and p, from the episode records."""
    from neuroplanner.evaluation.rollout import clopper_pearson_lower, wilson

    k, n = sum(r["success"] for r in recs), len(recs)
    lo, hi = wilson(k, n)
    deepest = max(recs, key=lambda r: r["deepest_mm"])
    return {
        "planner": name,
        "p": cfg.p,
        "cubes": cfg.cubes,
        "perception": cfg.perception,
        "episodes": n,
        "seeds": f"{cfg.seed}-{cfg.seed + n - 1}",
        "success": round(100 * k / n, 1),
        "cp_lower_95": round(clopper_pearson_lower(k, n), 2),
        "ci_low": round(lo, 2),
        "ci_high": round(hi, 2),
        "mean_steps": round(float(np.mean([r["steps"] for r in recs])), 2),
        "failed_primitives_per_episode": round(float(np.mean([r["failures"] for r in recs])), 2),
        "refused": int(sum(r["refused"] for r in recs)),
        "sent_infeasible": int(sum(r["sent_infeasible"] for r in recs)),
        "inapplicable": int(sum(r["inapplicable"] for r in recs)),
        "episodes_toppled": int(sum(r["toppled"] > 0 for r in recs)),
        "tidied": int(sum(r["tidied"] for r in recs)),
        "pushes": int(sum(r.get("pushes", 0) for r in recs)),
        "lost": int(sum(r["lost"] for r in recs)),
        "livelocks": int(sum(bool(r["livelock"]) for r in recs)),
        "truncated": int(sum(r["truncated"] for r in recs)),
        "max_penetration_mm": deepest["deepest_mm"],
        "max_penetration_where": f"seed {deepest['seed']}: {deepest['deepest_where']}",
        "episodes_past_3mm": int(sum(r["deepest_mm"] > 3.0 for r in recs)),
        "percept_wrong": int(sum(r["percept_wrong"] for r in recs)),
        "wall_s_per_episode": round(float(np.mean([r["wall_s"] for r in recs])), 3),
        "cpu_s_per_episode": round(float(np.mean([r["cpu_s"] for r in recs])), 3),
        "failed_seeds": [r["seed"] for r in recs if not r["success"]],
    }


def towers_markdown(rows: list[dict]) -> str:
    head = (
        "| planner | p | perception | episodes | success % | 95 % lower bound (CP) | mean steps "
        "| failed prim. / ep | refused | sent infeasible | episodes with a topple | tidied | "
        "pushes | lost | livelocks | max interpenetration mm | wall s / ep | CPU s / ep |\n"
        + "|---" * 18
        + "|\n"
    )
    return head + "".join(
        f"| {r['planner']} | {r['p']} | {r['perception']} | {r['episodes']} | {r['success']} | "
        f"{r['cp_lower_95']} | {r['mean_steps']} | {r['failed_primitives_per_episode']} | "
        f"{r['refused']} | {r['sent_infeasible']} | {r['episodes_toppled']} | {r['tidied']} | "
        f"{r.get('pushes', 0)} | {r['lost']} | {r['livelocks']} | {r['max_penetration_mm']} | "
        f"{r['wall_s_per_episode']} | {r['cpu_s_per_episode']} |\n"
        for r in rows
    )


def towers_table(cfg: PandaTowersConfig = PandaTowersConfig(), progress: bool = False) -> dict:
    """``cfg.episodes`` seeded episodes of the planner on the Panda's towers; returns ``rows``,
    ``episodes`` (every record), ``markdown`` and, with ``cfg.gif``, the GIF's summary. With
    ``progress`` each episode's record is printed to stderr as one JSON line when done."""
    from neuroplanner.world.panda import require_pybullet

    if cfg.episodes < 1:
        raise NeuroplannerError(f"--episodes must be at least 1, got {cfg.episodes}")
    if not 0.0 <= cfg.p < 1.0:
        raise NeuroplannerError(f"--p {cfg.p}: give 0 <= p < 1")
    out = None
    if cfg.out is not None:
        from neuroplanner.io import check_out_dir

        out = check_out_dir(cfg.out)
    if cfg.gif is not None:
        from neuroplanner.io import check_out_file

        check_out_file(cfg.gif, "--gif", overwrite=True)
    require_pybullet()
    from neuroplanner.world.panda.towers import PandaStack

    policy = tower_policy(cfg.run)
    env = PandaStack(
        cubes=cfg.cubes,
        p=cfg.p,
        max_steps=cfg.budget,
        perception=cfg.perception,
        probe=cfg.probe,
    )
    t0, load0 = time.time(), os.getloadavg()
    recs = []
    for e in range(cfg.episodes):
        recs.append(run_tower_episode(policy, env, cfg.seed + e))
        if progress:
            line = {k: v for k, v in recs[-1].items() if k not in ("actions", "outcomes")}
            print(json.dumps(line), file=sys.stderr, flush=True)
    rows = [tower_row(policy.name, cfg, recs)]
    res: dict[str, Any] = {"rows": rows, "markdown": towers_markdown(rows), "gif": None}
    if cfg.gif is not None:
        res["gif"] = write_tower_gif(policy, env, recs, cfg.gif)
    if out is not None:
        from neuroplanner.io import write_json, write_text

        write_json(
            out / "results-panda-towers.json",
            {
                "config": asdict(cfg),
                "started_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime(t0)),
                "wall_s": round(time.time() - t0, 1),
                "load_before": [round(x, 2) for x in load0],
                "load_after": [round(x, 2) for x in os.getloadavg()],
                "rows": rows,
                "episodes": recs,
                "gif": res["gif"],
            },
        )
        write_text(out / "results-panda-towers.md", res["markdown"])
    env.close()
    return res


def write_tower_gif(policy: Any, env: Any, recs: list[dict], path: str | Path) -> str:
    """Replay the first solved episode with a failed primitive and a goal tower of 3 or more
    (else the first episode) with frames on, and write it as a GIF; returns a summary line
    that says whether the replay matched the scored episode."""
    from neuroplanner.world.panda.movie import write_gif

    pick = next(
        (r for r in recs if r["success"] and r["failures"] > 0 and r["goal_height"] >= 3), recs[0]
    )
    frames: list[np.ndarray] = []
    again = run_tower_episode(policy, env, pick["seed"], frames)
    n = write_gif(frames, path)
    same = again["actions"] == pick["actions"] and again["outcomes"] == pick["outcomes"]
    return (
        f"wrote {path} ({n} frames): seed {pick['seed']}, goal {pick['goal']}, "
        f"{again['steps']} steps, {again['failures']} failed primitives, "
        f"{'solved' if again['success'] else 'NOT solved'}"
        f"{'' if same else ' (the replay differs from the scored episode)'}"
    )
