"""Text and picture renderings: the thesis's listings, an ASCII chessboard, RGB frames, GIFs.

Frames are meant to be read by a person: every cube is a coloured square with its name on it,
every goal is an outline in its cube's colour with the name in its corner, the buffer (the
swap's temporary cell) is hatched, the gripper panel says what is held, and a caption under
the board names the step, the action and whether it failed.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from neuroplanner.world.domain import Action, Domain, Pos, State, Task, cube_name

# distinct, print-safe colours (Tableau 10, then a darker second round); names tell repeats apart
COLOURS = np.array(
    [
        [214, 39, 40],
        [31, 119, 180],
        [44, 160, 44],
        [255, 127, 14],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [23, 190, 207],
        [188, 189, 34],
        [127, 127, 127],
        [152, 0, 67],
        [0, 68, 136],
        [0, 109, 44],
        [166, 86, 0],
        [84, 39, 143],
        [0, 110, 120],
    ],
    np.uint8,
)
LIGHT, DARK = (238, 238, 232), (214, 214, 206)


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
            cells[y][x] = cube_name(i)[0]
    rows = [f"{y:>2} " + " ".join(cells[y]) for y in range(g - 1, -1, -1)]
    rows.append("   " + " ".join(str(x % 10) for x in range(g)))
    held = "empty" if state.held is None else f"holding {cube_name(state.held)}"
    rows.append(f"   gripper: {held}")
    return "\n".join(rows)


def frame(
    domain: Domain,
    state: State,
    temp: Pos | None = None,
    px: int | None = None,
    goals: Sequence[Pos] | None = None,
    caption: str | None = None,
    failed: bool = False,
) -> np.ndarray:
    """An RGB image (H, W, 3) of the board: labelled cubes, goal outlines when ``goals`` are
    given, the ``temp`` cell hatched, the gripper panel on top, ``caption`` below."""
    from PIL import Image, ImageDraw

    g = domain.grid
    px = px or max(14, min(48, 560 // g))
    pad = px // 2 if domain.continuous else 0  # continuous squares may overhang the edge
    side, top = 6 + pad, px + 10 + pad
    font, small = _font(max(8, int(px * 0.5))), _font(max(7, int(px * 0.32)))
    cap_font = _font(max(10, min(18, int(px * 0.4))))
    cap_w = int(cap_font.getlength(caption)) + 12 if caption else 0
    w = max(side * 2 + g * px, cap_w, 12 + 7 * px)
    h = top + g * px + pad + max(24, px // 2 + 12)
    img = Image.new("RGB", (w, h), (255, 255, 255))
    draw = ImageDraw.Draw(img)
    for x in range(g):
        for y in range(g):
            colour = LIGHT if (x + y) % 2 == 0 else DARK
            x0, y0 = side + x * px, top + (g - 1 - y) * px
            draw.rectangle([x0, y0, x0 + px - 1, y0 + px - 1], fill=colour)

    def box(p: Pos) -> tuple[float, float]:  # top-left corner of a cell-sized square at p
        if domain.continuous:  # p is the square's centre in [0,1]^2
            return side + p[0] * g * px - px / 2, top + (1 - p[1]) * g * px - px / 2
        return side + p[0] * px, top + (g - 1 - p[1]) * px

    if temp is not None:
        _buffer(draw, box(temp), px, small)
    for i, gp in enumerate(goals or ()):
        gx, gy = box(gp)
        c = _colour(i)
        lw = max(2, px // 10)
        draw.rectangle([gx + 1, gy + 1, gx + px - 2, gy + px - 2], outline=c, width=lw)
        draw.text((gx + lw + 1, gy + lw), cube_name(i), fill=c, font=small)
    for i, p in enumerate(state.positions):
        if p is not None:
            _cube(draw, box(p), px, i, font)
    # the gripper panel
    draw.text((6, 4), "gripper:", fill=(40, 40, 40), font=font)
    at = 12 + int(font.getlength("gripper:"))
    if state.held is None:
        draw.text((at, 4), "empty", fill=(90, 90, 90), font=font)
    else:
        _cube(draw, (at, 2), px, state.held, font)
    if caption:
        colour = (200, 0, 0) if failed else (30, 30, 30)
        draw.text((6, top + g * px + pad + 5), caption, fill=colour, font=cap_font)
    return np.asarray(img, dtype=np.uint8)


def _colour(i: int) -> tuple[int, int, int]:
    r, gr, b = (int(v) for v in COLOURS[i % len(COLOURS)])
    return (r, gr, b)


def _cube(draw: Any, at: tuple[float, float], px: int, i: int, font: Any) -> None:
    x0, y0 = at
    m = max(2, px // 8)
    draw.rectangle([x0 + m, y0 + m, x0 + px - 1 - m, y0 + px - 1 - m], fill=_colour(i))
    r, gr, b = _colour(i)
    ink = (0, 0, 0) if 0.3 * r + 0.6 * gr + 0.1 * b > 150 else (255, 255, 255)
    draw.text((x0 + px / 2, y0 + px / 2), cube_name(i), fill=ink, font=font, anchor="mm")


def _buffer(draw: Any, at: tuple[float, float], px: int, font: Any) -> None:
    """The buffer: a dark frame with diagonal hatching and ``buf`` written across it."""
    x0, y0 = at
    draw.rectangle([x0, y0, x0 + px - 1, y0 + px - 1], outline=(60, 60, 60), width=2)
    step = max(4, px // 5)
    for k in range(-px, px, step):  # hatching clipped to the cell
        a = (x0 + max(0, k), y0 + max(0, -k))
        b = (x0 + min(px, px + k), y0 + min(px, px - k))
        draw.line([a, b], fill=(150, 150, 150), width=1)
    draw.text((x0 + px / 2, y0 + px - 2), "buf", fill=(40, 40, 40), font=font, anchor="mb")


@lru_cache(maxsize=16)
def _font(size: int) -> Any:
    """DejaVu Sans from matplotlib's data (present wherever matplotlib is), else PIL's own."""
    from PIL import ImageFont

    try:
        import matplotlib

        path = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans-Bold.ttf"
        return ImageFont.truetype(str(path), size)
    except (ImportError, OSError):
        return ImageFont.load_default(size)


def rearrange_frame(
    domain: Domain, task: Task, state: State, caption: str | None = None, failed: bool = False
) -> np.ndarray:
    """A rearrangement frame: cubes, their goals, the buffer, the gripper and a caption."""
    return frame(domain, state, task.temp, goals=task.goal, caption=caption, failed=failed)


def step_caption(
    t: int, action: Action | None, failed: bool = False, disturbed: int | None = None
) -> str:
    """``step 3: PickB()  FAILED`` (and who was moved by a disturbance)."""
    if action is None:
        return f"step {t}: start"
    text = f"step {t}: {action}" + ("  FAILED" if failed else "")
    if disturbed is not None:
        text += f"  (someone moved {cube_name(disturbed)})"
    return text


def episode_frames(
    domain: Domain,
    task: Task,
    states: Sequence[State],
    actions: Sequence[Action],
    failed: Sequence[bool],
    disturbed: Sequence[int | None] | None = None,
) -> list[np.ndarray]:
    """One frame per state: the start, then the state after each action with its caption."""
    dist = list(disturbed) if disturbed is not None else [None] * len(actions)
    frames = [rearrange_frame(domain, task, states[0], step_caption(0, None))]
    for t, (a, f, d) in enumerate(zip(actions, failed, dist, strict=True)):
        s = states[min(t + 1, len(states) - 1)]
        frames.append(rearrange_frame(domain, task, s, step_caption(t + 1, a, f, d), failed=f))
    return frames


def write_gif(frames: Sequence[np.ndarray], path: Path, ms_per_frame: int = 600) -> Path:
    """Write ``frames`` as a looping GIF, atomically; the last frame lingers."""
    from PIL import Image

    from neuroplanner.io import GIF_COMMENT, atomic_path

    imgs = [Image.fromarray(f) for f in frames]
    durations = [ms_per_frame] * (len(imgs) - 1) + [ms_per_frame * 4]
    with atomic_path(Path(path)) as tmp:
        imgs[0].save(
            tmp,
            format="GIF",
            save_all=True,
            append_images=imgs[1:],
            duration=durations,
            loop=0,
            comment=GIF_COMMENT,
        )
    return Path(path)


def episode_gif(
    path: Path,
    domain: Domain,
    task: Task,
    states: Sequence[State],
    actions: Sequence[Action],
    failed: Sequence[bool],
    disturbed: Sequence[int | None] | None = None,
    ms_per_frame: int = 600,
) -> Path:
    """Write a rearrangement episode (``states[t]`` before ``actions[t]``) as a GIF."""
    frames = episode_frames(domain, task, states, actions, failed, disturbed)
    return write_gif(frames, path, ms_per_frame)
