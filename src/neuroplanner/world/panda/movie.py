"""A Panda episode as an animated GIF from the simulator's own camera, with captions."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import gymnasium as gym
import numpy as np

from neuroplanner.world.domain import Action
from neuroplanner.world.panda.camera import Overlay, caption, snapshot


def episode_frames(env: gym.Env, actions: Sequence[Action], fps: float = 5.0) -> list[np.ndarray]:
    """Replay ``actions`` in ``env`` (a PandaSwap, maybe wrapped), which the caller has just
    reset as the scored episode was (its seed and options): the physics is deterministic, so
    this is the episode that was scored. A frame every ``1/fps`` simulated seconds during the
    motions, captioned with the step, the primitive, and whether it failed (and what
    perception saw)."""
    base = env.unwrapped
    scene = base.scene  # type: ignore[attr-defined]
    frames: list[np.ndarray] = []
    label = ["step 0: start", ""]

    task = getattr(base, "task", None)
    overlay = Overlay(goals=tuple(task.goal), buffer=task.temp) if task is not None else None

    def grab(s: object) -> None:
        phase = getattr(base, "phase", "")
        lines = [label[0], phase] if phase else label
        frames.append(caption(snapshot(scene, overlay=overlay), lines))

    grab(scene)
    scene.record_every = max(1, round(1.0 / fps / scene.cfg.timestep))
    scene.recorder = grab
    try:
        for t, act in enumerate(actions, start=1):
            label[:] = [f"step {t}: {act}", "executing ..."]
            _, _, term, trunc, info = env.step(act)
            if info.get("infeasible"):
                verdict = f"infeasible, not executed: {info['infeasible']}"
            elif info.get("inapplicable"):
                verdict = f"inapplicable: {info['inapplicable']}"
            elif act.kind.name == "DONE":
                verdict = "task solved" if info["solved"] else "Done, but not solved"
            else:
                verdict = ("FAILED" if info["failed"] else "ok") + f" ({info['outcome']})"
                if info.get("perturbation"):
                    verdict += f", perturbed: {info['perturbation']}"
            label[:] = [f"step {t}: {act}", verdict]
            grab(scene)
            frames.append(frames[-1])  # hold the verdict a little longer
            if term or trunc:
                break
    finally:
        scene.recorder = None
    return frames


def write_gif(frames: Sequence[np.ndarray], path: Path | str, fps: float = 5.0) -> int:
    """Write frames atomically as a looping GIF; returns the number of frames."""
    from PIL import Image

    from neuroplanner.io import GIF_COMMENT, atomic_path

    imgs = [Image.fromarray(f) for f in frames]
    with atomic_path(Path(path)) as tmp:
        imgs[0].save(
            tmp,
            format="GIF",
            save_all=True,
            append_images=imgs[1:],
            duration=round(1000 / fps),
            loop=0,
            comment=GIF_COMMENT,
        )
    return len(imgs)


def write_panda_gif(actions: Sequence[Action], path: Path | str, env: gym.Env) -> int:
    """:func:`episode_frames` (``env`` reset by the caller) then :func:`write_gif`."""
    return write_gif(episode_frames(env, actions), path)
