"""A two-Panda episode as an animated GIF from the simulator's own camera, with captions: a
frame every ``1/fps`` simulated seconds while both arms move, each tick's joint action and
what came of it under the picture."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from neuroplanner.world.panda.camera import Overlay, View, caption, snapshot
from neuroplanner.world.panda.movie import write_gif

VIEW = View(size=(480, 360), target=(0.0, 0.05, 0.12), distance=1.3, yaw=0.0, pitch=-45.0)
"""From the table's long side: the left arm on the left of the picture, the right on the right."""


def episode_gif(
    env: Any, policy: Any, seed: int, path: Path | str, fps: float = 6.0, task: Any = None
) -> dict:
    """Run ``policy`` in ``env`` (a :class:`~neuroplanner.world.twopandas.env.TwoPandas`) from
    ``reset(seed)`` (on ``task``, else a random one) and write the GIF, a frame every
    ``1/fps`` simulated seconds; returns the episode's summary (ticks, success, frames,
    handovers: cubes placed by one arm and picked by the other)."""
    from neuroplanner.world.twoarms.rules import Op

    base = env.unwrapped
    scene = base.scene
    obs, info = env.reset(seed=seed, options={"task": task} if task is not None else None)
    policy.reset(base.task)
    overlay = Overlay(goals=tuple(base.task.goal), buffer=None)
    frames: list[np.ndarray] = []
    label = ["tick 0: start", ""]

    def grab(_: object) -> None:
        frames.append(caption(snapshot(scene, overlay=overlay, view=VIEW), label))

    grab(scene)
    scene.record_every = max(1, round(1.0 / fps / scene.cfg.timestep))
    scene.recorder = grab
    placed_by: dict[int, int] = {}
    handovers = 0
    t, ok = 0, bool(info.get("is_success"))
    try:
        while not ok:
            joint = policy.act(obs)
            t += 1
            label[:] = [f"tick {t}: left {joint[0]}  right {joint[1]}", "both arms executing ..."]
            held = list(base.state.held)
            obs, _, term, trunc, info = env.step(joint)
            for arm in (0, 1):
                a = joint[arm]
                if a.kind is Op.PLACE and held[arm] is not None and not info["failed"][arm]:
                    placed_by[held[arm]] = arm
                if a.kind is Op.PICK and not info["failed"][arm] and info["outcome"][arm]:
                    handovers += placed_by.get(a.cube, arm) != arm
            verdict = [
                f"{side}: {info['infeasible'][k] or info['inapplicable'][k] or info['outcome'][k]}"
                for k, side in enumerate(("left", "right"))
                if joint[k].kind is not Op.WAIT
            ]
            label[:] = [label[0], "; ".join(verdict) or "both wait"]
            grab(scene)
            frames.append(frames[-1])
            ok = bool(info["is_success"])
            if term or trunc:
                break
    finally:
        scene.recorder = None
    n = write_gif(frames, path, fps=fps)
    return {"seed": seed, "ticks": t, "success": ok, "frames": n, "handovers": handovers}
