"""Text and picture renderings: the thesis's listings, an ASCII chessboard, RGB frames."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from neuroplanner.world.domain import CUBE_NAMES, Action, Domain, Pos, State

COLOURS = np.array([[220, 60, 50], [50, 110, 220], [40, 170, 80], [230, 170, 30]], np.uint8)


def listing(actions: Sequence[Action], failed: Sequence[bool], comments: bool = True) -> str:
    """``PickA(); // failed!`` lines, as in the thesis's Listing 4.2."""
    lines = []
    for a, f in zip(actions, failed, strict=True):
        text = f"{a};"
        if comments and f:
            text = f"{text:<20}// failed!"
        lines.append(text)
    return "\n".join(lines)


def board(domain: Domain, state: State, temp: Pos | None = None) -> str:
    """An ASCII chessboard, y up: cubes as letters, the temp cell as ``+``, empty as ``.``."""
    g = domain.grid
    cells = [["." for _ in range(g)] for _ in range(g)]

    def cell(p: Pos) -> tuple[int, int]:
        if domain.continuous:
            return min(int(p[0] * g), g - 1), min(int(p[1] * g), g - 1)
        return int(p[0]), int(p[1])

    if temp is not None:
        x, y = cell(temp)
        cells[y][x] = "+"
    for i, p in enumerate(state.positions):
        if p is not None:
            x, y = cell(p)
            cells[y][x] = CUBE_NAMES[i]
    rows = [f"{y:>2} " + " ".join(cells[y]) for y in range(g - 1, -1, -1)]
    rows.append("   " + " ".join(str(x % 10) for x in range(g)))
    held = "empty" if state.held is None else f"holding {CUBE_NAMES[state.held]}"
    rows.append(f"   gripper: {held}")
    return "\n".join(rows)


def frame(domain: Domain, state: State, temp: Pos | None = None, px: int = 24) -> np.ndarray:
    """An RGB image (H, W, 3) of the board: checker squares, coloured cubes, a temp ring."""
    g = domain.grid
    yy, xx = np.mgrid[0:g, 0:g]
    light = ((xx + yy) % 2 == 0)[..., None]
    img = np.where(light, np.uint8(235), np.uint8(200)).repeat(3, -1).astype(np.uint8)
    img = img.repeat(px, 0).repeat(px, 1)

    def box(p: Pos) -> tuple[int, int]:
        if domain.continuous:
            return int(p[0] * (g - 1) * px), int((1 - p[1]) * (g - 1) * px)
        return int(p[0]) * px, (g - 1 - int(p[1])) * px

    if temp is not None:
        x, y = box(temp)
        img[y : y + px, x : x + px] = (120, 120, 120)
        img[y + 3 : y + px - 3, x + 3 : x + px - 3] = (235, 235, 235)
    for i, p in enumerate(state.positions):
        if p is not None:
            x, y = box(p)
            img[y + 2 : y + px - 2, x + 2 : x + px - 2] = COLOURS[i % len(COLOURS)]
    bar = np.full((px // 2, img.shape[1], 3), 255, np.uint8)
    if state.held is not None:
        bar[:, : px * 2] = COLOURS[state.held % len(COLOURS)]
    return np.concatenate([bar, img], 0)
