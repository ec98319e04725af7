"""Pictures from the simulator's own camera (TinyRenderer: works headless in DIRECT mode),
for a person: the whole arm in view, the cell grid and the goals drawn over the table, each
cube labelled with its letter in its own colour, a caption band under the picture."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from neuroplanner.world.domain import cube_name
from neuroplanner.world.panda.scene import Scene, colour_of


@dataclass(frozen=True)
class View:
    """The viewer's camera: from the front left, far enough back for the arm at home."""

    size: tuple[int, int] = (640, 480)
    target: tuple[float, float, float] = (0.4, 0.0, 0.25)
    distance: float = 1.55
    yaw: float = 50.0
    pitch: float = -32.0
    fov: float = 50.0


@dataclass(frozen=True)
class Overlay:
    """What to draw over the table: goal cells (one per cube, in its colour) and a buffer."""

    goals: tuple[tuple[float, float], ...] = ()
    buffer: tuple[float, float] | None = None
    grid: bool = True
    labels: bool = True


def _matrices(scene: Scene, view: View) -> tuple[list[float], list[float]]:
    pb, c = scene.pb, scene.cid
    w, h = view.size
    vm = pb.computeViewMatrixFromYawPitchRoll(
        cameraTargetPosition=view.target,
        distance=view.distance,
        yaw=view.yaw,
        pitch=view.pitch,
        roll=0,
        upAxisIndex=2,
        physicsClientId=c,
    )
    pm = pb.computeProjectionMatrixFOV(
        fov=view.fov, aspect=w / h, nearVal=0.05, farVal=5.0, physicsClientId=c
    )
    return list(vm), list(pm)


def project(points: np.ndarray, vm: Sequence[float], pm: Sequence[float], size: tuple[int, int]):
    """Pixel (x, y) of world points (k, 3)."""
    m = np.asarray(pm).reshape(4, 4).T @ np.asarray(vm).reshape(4, 4).T
    p = m @ np.c_[points, np.ones(len(points))].T
    ndc = p[:2] / p[3]
    w, h = size
    return np.stack([(ndc[0] + 1) / 2 * w, (1 - ndc[1]) / 2 * h], axis=1)


def snapshot(
    scene: Scene,
    size: tuple[int, int] | None = None,
    overlay: Overlay | None = None,
    view: View | None = None,
) -> np.ndarray:
    """An (H, W, 3) uint8 view of the arm and the table, with ``overlay`` drawn on it (the
    grid, goals and cube labels by default); ``view`` another camera."""
    if view is None:
        view = View() if size is None else View(size=size)
    overlay = Overlay() if overlay is None else overlay
    pb, c = scene.pb, scene.cid
    vm, pm = _matrices(scene, view)
    w, h = view.size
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
    frame = np.asarray(rgba, np.uint8).reshape(h, w, 4)[..., :3].copy()
    return _draw(scene, frame, overlay, vm, pm, view.size)


def _draw(scene: Scene, frame: np.ndarray, ov: Overlay, vm, pm, size) -> np.ndarray:
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img)
    cfg = scene.cfg
    g, half = cfg.grid, cfg.cell / 2
    z = 0.0008
    if ov.grid:
        lo, hi = scene.cell_xy((0, 0)), scene.cell_xy((g - 1, g - 1))
        for k in range(g + 1):
            x = lo[0] - half + k * cfg.cell
            y = lo[1] - half + k * cfg.cell
            for a, b in (
                ((x, lo[1] - half, z), (x, hi[1] + half, z)),
                ((lo[0] - half, y, z), (hi[0] + half, y, z)),
            ):
                pa, pb_ = project(np.array([a, b]), vm, pm, size)
                draw.line([tuple(pa), tuple(pb_)], fill=(120, 100, 80), width=1)

    def square(cell: tuple[float, float], colour: tuple[int, int, int], text: str) -> None:
        cx, cy = scene.cell_xy(cell)
        d = half * 0.85
        pts = [(cx - d, cy - d, z), (cx + d, cy - d, z), (cx + d, cy + d, z), (cx - d, cy + d, z)]
        px = [tuple(p) for p in project(np.array(pts), vm, pm, size)]
        draw.line([*px, px[0]], fill=colour, width=2)
        centre = project(np.array([(cx, cy, z)]), vm, pm, size)[0]
        draw.text((centre[0] - 3, centre[1] - 5), text, fill=colour)

    if ov.buffer is not None:
        square(ov.buffer, (255, 255, 255), "buf")
    for i, goal in enumerate(ov.goals):
        square(goal, colour_of(i), cube_name(i).lower())
    if ov.labels:
        tops = np.array([scene.cube_pose(i)[0] + (0, 0, cfg.cube) for i in range(scene.n_cubes)])
        for i, p in enumerate(project(tops, vm, pm, size)):
            x, y = float(p[0]), float(p[1])
            draw.rectangle([x - 6, y - 16, x + 6, y - 3], fill=(0, 0, 0))
            draw.text((x - 3, y - 15), cube_name(i), fill=colour_of(i))
    return np.asarray(img)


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
