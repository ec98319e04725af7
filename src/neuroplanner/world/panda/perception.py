"""Perception: the cubes' simulated poses read back into cells, and what is wrong with them.

Each cube is reported at its nearest cell (clamped into the grid, since the planners' inputs
hold cells only) with a status: ``on cell`` (resting flat, centre within ``tol`` of the cell's
centre), ``between cells`` (flat on the table, farther off-centre), ``tilted``, ``stacked``
(resting on another cube or an obstacle), ``off grid`` (on the table, outside the cells),
``off table`` (fallen to the floor: lost), or ``held`` (in the closed hand, lifted).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from neuroplanner.world.domain import Pos, State
from neuroplanner.world.panda.scene import FINGERS, Scene


class Status(enum.StrEnum):
    ON_CELL = "on cell"
    BETWEEN = "between cells"
    TILTED = "tilted"
    STACKED = "stacked"
    OFF_GRID = "off grid"
    OFF_TABLE = "off table"
    HELD = "held"


FLAT = {Status.ON_CELL, Status.BETWEEN}  # resting flat on the table, on a cell's square
TILT_DEG = 10.0  # a face within this of horizontal counts as flat


@dataclass(frozen=True)
class CubeReport:
    """What perception says about one cube."""

    cube: int
    status: Status
    cell: tuple[int, int]  # nearest cell, clamped into the grid
    offset: float  # m, centre from the nearest cell's centre (largest axis)
    tilt: float  # degrees from the nearest flat orientation
    xyz: tuple[float, float, float]
    occluded: bool = False  # the camera did not see it: its last estimate (``vision.py``)


def tilt_deg(orn: np.ndarray, pb) -> float:
    """Angle (deg) between world up and the cube's most vertical axis."""
    m = np.asarray(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
    return math.degrees(math.acos(min(1.0, float(np.abs(m[2]).max()))))


def held_by_hand(scene: Scene, cube: int, robot: int | None = None) -> bool:
    """Both fingers (of ``robot``, default the scene's first) touch the cube and it is off
    the table."""
    pb, c = scene.pb, scene.cid
    body = scene.cubes[cube]
    r = scene.robot if robot is None else robot
    touching = all(pb.getContactPoints(r, body, linkIndexA=f, physicsClientId=c) for f in FINGERS)
    z = scene.cube_pose(cube)[0][2]
    return touching and z > scene.cfg.cube * 0.5 + 0.01


def report(scene: Scene, cube: int, tol: float | None = None) -> CubeReport:
    """Classify one cube (``tol``: on-cell tolerance, a quarter cell by default)."""
    pos, orn = scene.cube_pose(cube)
    held = any(held_by_hand(scene, cube, r) for r in scene.robots)
    return pose_report(
        scene, cube, pos, tilt_deg(orn, scene.pb), tol, Status.HELD if held else None
    )


def pose_report(
    scene: Scene,
    cube: int,
    xyz: Sequence[float] | np.ndarray,
    tilt: float,
    tol: float | None = None,
    status: Status | None = None,
) -> CubeReport:
    """Classify a (true or estimated) pose into a cell and a status, unless ``status`` is
    given (a held cube, an unseen one); ``tol``: on-cell tolerance, a quarter cell by default."""
    cfg = scene.cfg
    tol = cfg.cell / 4 if tol is None else tol
    x, y, z = (float(v) for v in xyz)
    i, j = scene.nearest_cell(x, y)
    g = cfg.grid
    cell = (min(max(i, 0), g - 1), min(max(j, 0), g - 1))
    cx, cy = scene.cell_xy((i, j))
    off = max(abs(x - cx), abs(y - cy))
    if status is None:
        if z < -0.01 or not scene.on_table(x, y):
            status = Status.OFF_TABLE
        elif tilt > TILT_DEG:
            status = Status.TILTED
        elif z > cfg.cube / 2 + 0.01:
            status = Status.STACKED
        elif not (0 <= i < g and 0 <= j < g):
            status = Status.OFF_GRID
        elif off > tol:
            status = Status.BETWEEN
        else:
            status = Status.ON_CELL
    return CubeReport(cube, status, cell, off, tilt, (x, y, z))


def perceive(scene: Scene) -> list[CubeReport]:
    return [report(scene, i) for i in range(scene.n_cubes)]


def to_state(reports: list[CubeReport]) -> State:
    """The abstract state the planners see: held cube ``None``, the others at their cells."""
    held = next((r.cube for r in reports if r.status is Status.HELD), None)
    pos: list[Pos | None] = [
        None if r.status is Status.HELD else (float(r.cell[0]), float(r.cell[1])) for r in reports
    ]
    return State(tuple(pos), held)


def settled_on(r: CubeReport, cell: tuple[int, int] | tuple[float, float]) -> bool:
    """The cube rests flat on the table with its centre on ``cell``'s square."""
    return r.status in FLAT and r.cell == (int(cell[0]), int(cell[1]))
