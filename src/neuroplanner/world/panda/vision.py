"""Perception from the camera: each cube's pose estimated from a rendered depth image and
segmentation mask (with noise), then classified into cells as ``perception.py`` does with the
simulator's true poses.

A camera above the far side of the table looks down at the grid (so the hand, which waits above
the last cell it worked on, hides as little as possible). Each frame is rendered by pybullet's
TinyRenderer (headless); depth gets Gaussian noise, every pixel of a cube (from the mask) is
lifted to a world point, and the cube's *top face* (the points within ``face_tol`` of its
highest) gives its centre (the face's centroid, one half edge below it), its height above the
table (stacked?) and its tilt (the face's normal, a plane fit). Whether a cube is in the hand is
the gripper's own sensing (both fingers touch it, off the table), as on a real hand. A cube the
camera sees too little of (hidden by the arm or another cube) keeps its last estimate, and says
so (``occluded``).

The referee is not this: success, lost cubes and whether a primitive failed are judged on the
true poses, so a perception error shows as what the planner does with a wrong observation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from neuroplanner.world.panda.perception import CubeReport, Status, held_by_hand, pose_report
from neuroplanner.world.panda.scene import Scene


@dataclass(frozen=True)
class CameraConfig:
    size: tuple[int, int] = (320, 240)
    eye: tuple[float, float, float] = (1.25, 0.0, 0.95)  # m, world; the grid centre is ahead
    target: tuple[float, float, float] = (0.5, 0.0, 0.0)
    fov: float = 50.0  # degrees, vertical
    depth_noise: float = 0.001  # m, standard deviation per pixel
    face_tol: float = 0.004  # m below a cube's highest point that still counts as its top face
    min_pixels: int = 6  # fewer visible top-face pixels: occluded, keep the last estimate
    near: float = 0.05
    far: float = 4.0
    # the light of the render (None: the TinyRenderer's own); it shades the RGB frame only,
    # never a depth or mask pixel, so the estimate below does not depend on it
    light_direction: tuple[float, float, float] | None = None
    light_colour: tuple[float, float, float] | None = None


def image(scene: Scene, cam: CameraConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """RGB (h, w, 3 uint8), depth (the depth buffer), body-id mask and the inverse
    view-projection of one frame, lit as ``cam`` says."""
    pb, c = scene.pb, scene.cid
    w, h = cam.size
    view = pb.computeViewMatrix(cam.eye, cam.target, (0, 0, 1), physicsClientId=c)
    proj = pb.computeProjectionMatrixFOV(cam.fov, w / h, cam.near, cam.far, physicsClientId=c)
    light: dict[str, tuple[float, float, float]] = {}
    if cam.light_direction is not None:
        light["lightDirection"] = cam.light_direction
    if cam.light_colour is not None:
        light["lightColor"] = cam.light_colour
    _, _, rgb, depth, seg = pb.getCameraImage(
        w,
        h,
        view,
        proj,
        renderer=pb.ER_TINY_RENDERER,
        physicsClientId=c,
        **light,
    )
    rgb = np.asarray(rgb, np.uint8).reshape(h, w, 4)[..., :3]
    depth = np.asarray(depth, np.float64).reshape(h, w)
    seg = np.asarray(seg, np.int64).reshape(h, w)
    vp = np.asarray(proj).reshape(4, 4).T @ np.asarray(view).reshape(4, 4).T
    return rgb, depth, seg, np.linalg.inv(vp)


def render(scene: Scene, cam: CameraConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Depth (the depth buffer), body-id mask and the inverse view-projection."""
    return image(scene, cam)[1:]


def lift(
    pix: tuple[np.ndarray, np.ndarray], ndc_z: np.ndarray, inv_vp: np.ndarray, size: tuple[int, int]
) -> np.ndarray:
    """World points (k, 3) of pixels (rows, cols) with OpenGL depth-buffer values ``ndc_z``."""
    w, h = size
    rows, cols = pix
    x = (cols + 0.5) / w * 2 - 1
    y = 1 - (rows + 0.5) / h * 2
    z = ndc_z * 2 - 1
    p = inv_vp @ np.stack([x, y, z, np.ones_like(x)])
    return (p[:3] / p[3]).T


class Camera:
    """Cube reports from the camera, remembering each cube's last estimate."""

    def __init__(self, cam: CameraConfig = CameraConfig()) -> None:
        self.cam = cam
        self.last: dict[int, CubeReport] = {}

    def reset(self) -> None:
        self.last = {}

    def perceive(self, scene: Scene, rng: np.random.Generator) -> list[CubeReport]:
        cam = self.cam
        depth, seg, inv_vp = render(scene, cam)
        # noise on the metric depth, then back to the depth buffer the unprojection reads
        n, f = cam.near, cam.far
        metric = f * n / (f - (f - n) * depth)
        metric = metric + rng.normal(0.0, cam.depth_noise, metric.shape)
        buf = (f - f * n / metric) / (f - n)
        body = seg & ((1 << 24) - 1)
        out = []
        for i, b in enumerate(scene.cubes):
            if held_by_hand(scene, i):
                pos, _ = scene.cube_pose(i)  # the hand's own sensing: where it holds it
                out.append(_report(scene, i, Status.HELD, pos, 0.0))
                continue
            rows, cols = np.nonzero((body == b) & (seg >= 0))
            pix = (rows, cols)
            est = None
            if len(rows) >= cam.min_pixels:
                pts = lift(pix, buf[pix], inv_vp, cam.size)
                top = pts[pts[:, 2] >= pts[:, 2].max() - cam.face_tol]
                if len(top) >= cam.min_pixels:
                    est = _estimate(scene, i, top)
            if est is None:
                est = self.last.get(i) or _report(scene, i, Status.OFF_TABLE, (9.0, 9.0, -1.0), 0)
                est = CubeReport(i, est.status, est.cell, est.offset, est.tilt, est.xyz, True)
            self.last[i] = est
            out.append(est)
        return out


def _estimate(scene: Scene, cube: int, top: np.ndarray) -> CubeReport:
    """A cube's report from the points of its top face."""
    half = scene.cfg.cube / 2
    centre = top.mean(axis=0)
    tilt = 0.0
    if len(top) >= 3:
        _, _, vt = np.linalg.svd(top - centre, full_matrices=False)
        normal = vt[-1]
        tilt = math.degrees(math.acos(min(1.0, abs(float(normal[2])))))
    xyz = (float(centre[0]), float(centre[1]), float(centre[2]) - half)
    return _report(scene, cube, None, xyz, tilt)


def _report(
    scene: Scene, cube: int, status: Status | None, xyz: tuple[float, ...] | np.ndarray, tilt: float
) -> CubeReport:
    """Classify an estimated pose into a cell and a status, as ``perception.report`` does."""
    return pose_report(scene, cube, xyz, tilt, status=status)


def on_relations(reports: list[CubeReport], edge: float) -> dict[int, int | None]:
    """What each table cube rests on, from (estimated or true) poses: the cube whose centre
    lies about one ``edge`` below it and less than an edge sideways (the camera sees only the
    sides of a cube under another, so its estimate leans toward the camera), or ``None`` (the
    table, an obstacle, or no cube found). Held cubes are left out."""
    out: dict[int, int | None] = {}
    for r in reports:
        if r.status is Status.HELD:
            continue
        below = None
        for o in reports:
            if o.cube == r.cube or o.status is Status.HELD:
                continue
            dz = r.xyz[2] - o.xyz[2]
            side = max(abs(r.xyz[0] - o.xyz[0]), abs(r.xyz[1] - o.xyz[1]))
            if abs(dz - edge) < edge / 3 and side < edge:
                below = o.cube
        out[r.cube] = below
    return out
