"""Pictures from the simulator's own camera (TinyRenderer: works headless in DIRECT mode)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from neuroplanner.world.panda.scene import Scene


def snapshot(scene: Scene, size: tuple[int, int] = (320, 240)) -> np.ndarray:
    """An (H, W, 3) uint8 view of the table from the front left, looking at the grid."""
    pb, c = scene.pb, scene.cid
    cx, cy = scene.cfg.center
    view = pb.computeViewMatrixFromYawPitchRoll(
        cameraTargetPosition=(cx - 0.15, cy, 0.15),
        distance=1.25,
        yaw=55,
        pitch=-35,
        roll=0,
        upAxisIndex=2,
        physicsClientId=c,
    )
    w, h = size
    proj = pb.computeProjectionMatrixFOV(
        fov=50, aspect=w / h, nearVal=0.05, farVal=4.0, physicsClientId=c
    )
    _, _, rgba, _, _ = pb.getCameraImage(
        w, h, view, proj, renderer=pb.ER_TINY_RENDERER, shadow=0, physicsClientId=c
    )
    return np.asarray(rgba, np.uint8).reshape(h, w, 4)[..., :3].copy()


def caption(frame: np.ndarray, lines: Sequence[str]) -> np.ndarray:
    """The frame with a black band of text lines under it (PIL's default font)."""
    from PIL import Image, ImageDraw

    band = 14 * len(lines) + 6
    img = Image.new("RGB", (frame.shape[1], frame.shape[0] + band), (0, 0, 0))
    img.paste(Image.fromarray(frame), (0, 0))
    draw = ImageDraw.Draw(img)
    for k, line in enumerate(lines):
        draw.text((6, frame.shape[0] + 3 + 14 * k), line, fill=(255, 255, 255))
    return np.asarray(img)
