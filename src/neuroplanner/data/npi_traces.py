"""A swap dataset read as NPI execution traces (thesis §5.0.2): the programs, the extra input
features of the shared core, and every episode as one SWAP frame and three MOVE frames.

The expert's ``move`` array says which step belongs to which MOVE; the training tensors
(``--view npi``) are built from these frames, and the executor in
:mod:`neuroplanner.networks.npi` feeds its core the same :func:`features`.
"""

from __future__ import annotations

import numpy as np

from neuroplanner.world.encoding import Encoding, Head

PROGRAMS = ("SWAP", "MOVE")
CALLS = ("END", "MOVE", "PICK", "PLACE")
END, MOVE, PICK, PLACE = range(4)


def extra_width(enc: Encoding) -> int:
    """Features beyond the observation: program, its args, previous call and its args."""
    arg = enc.n_cubes + 2 * enc.domain.grid
    return len(PROGRAMS) + arg + (len(CALLS) + 1) + arg


def heads(enc: Encoding) -> tuple[Head, ...]:
    g = enc.domain.grid
    return (
        Head("call", "class", len(CALLS)),
        Head("arg_cube", "class", enc.n_cubes + 1),
        Head("arg_x", "class", g + 1),
        Head("arg_y", "class", g + 1),
    )


def _args_hot(enc: Encoding, cube: int, x: int, y: int) -> np.ndarray:
    """One-hot of (cube, x, y); a negative entry is the null value (all zeros)."""
    n, g = enc.n_cubes, enc.domain.grid
    v = np.zeros(n + 2 * g, np.float32)
    if cube >= 0:
        v[cube] = 1
    if x >= 0:
        v[n + x] = 1
        v[n + g + y] = 1
    return v


def features(
    enc: Encoding,
    program: int,
    args: tuple[int, int, int],
    prev: int,
    prev_args: tuple[int, int, int],
) -> np.ndarray:
    """The non-observation part of one core input (``prev`` = -1: no call yet)."""
    prog = np.zeros(len(PROGRAMS), np.float32)
    prog[program] = 1
    pc = np.zeros(len(CALLS) + 1, np.float32)
    pc[prev + 1] = 1
    return np.concatenate([prog, _args_hot(enc, *args), pc, _args_hot(enc, *prev_args)])


NO_ARGS = (-1, -1, -1)
Args = tuple[int, int, int]  # (cube, x, y); -1 = none
Target = tuple[int, int, int, int]  # (call, cube, x, y)
TraceFrame = tuple[int, Args, list[tuple[np.ndarray, Target]]]  # program, its args, its rows


def episode_frames(enc: Encoding, a: dict, i: int) -> list[TraceFrame]:
    """Episode ``i`` as frames: (program, its arguments, rows of (observation, target call)),
    the SWAP frame first; :func:`trace_arrays` adds each row's static features."""
    n = int(a["length"][i])
    move = np.asarray(a["move"][i, :n])
    act = np.asarray(a["action"][i, :n])
    args = np.asarray(a["args"][i, :n])
    obs = np.asarray(a["obs"][i, :n])
    k_max = int(move.max()) if n else 0
    starts = [int(np.argmax(move == k)) for k in range(k_max)] + [n - 1]
    frames: list[TraceFrame] = []
    swap_rows: list[tuple[np.ndarray, Target]] = []
    for k in range(k_max):
        t0, t1 = starts[k], starts[k + 1]
        cube = int(act[t0]) if act[t0] < enc.n_cubes else -1
        place_t = [t for t in range(t0, t1) if act[t] == enc.place_class]
        tx, ty = (int(args[place_t[0], 0]), int(args[place_t[0], 1])) if place_t else (-1, -1)
        swap_rows.append((obs[t0], (MOVE, cube, tx, ty)))
        rows: list[tuple[np.ndarray, Target]] = []
        for t in range(t0, t1):
            if act[t] < enc.n_cubes:
                rows.append((obs[t], (PICK, int(act[t]), -1, -1)))
            else:
                rows.append((obs[t], (PLACE, -1, int(args[t, 0]), int(args[t, 1]))))
        rows.append((obs[t1], (END, -1, -1, -1)))
        frames.append((1, (cube, tx, ty), rows))
    swap_rows.append((obs[n - 1], (END, -1, -1, -1)))
    frames.insert(0, (0, NO_ARGS, swap_rows))
    return frames


def trace_arrays(enc: Encoding, a: dict) -> dict[str, np.ndarray]:
    """All episodes' frames as padded sequences: inputs (S, T, F), targets, mask."""
    seqs: list[tuple[np.ndarray, np.ndarray]] = []
    for i in range(len(a["length"])):
        for program, fargs, rows in episode_frames(enc, a, i):
            inputs: list[np.ndarray] = []
            targets: list[Target] = []
            prev, prev_args = -1, NO_ARGS
            for o, (call, cube, cx, cy) in rows:
                feats = features(enc, program, fargs, prev, prev_args)
                inputs.append(np.concatenate([enc.encode_obs(o), feats]))
                targets.append((call, cube, cx, cy))
                prev, prev_args = call, (cube, cx, cy)
            seqs.append((np.stack(inputs), np.asarray(targets)))
    t_max = max(len(xs) for xs, _ in seqs)
    s, f = len(seqs), seqs[0][0].shape[1]
    x = np.zeros((s, t_max, f), np.float32)
    tg = np.zeros((s, t_max, 4), np.int64)
    mask = np.zeros((s, t_max), bool)
    for j, (xs, ts) in enumerate(seqs):
        x[j, : len(xs)], tg[j, : len(xs)], mask[j, : len(xs)] = xs, ts, True
    g, nc = enc.domain.grid, enc.n_cubes
    return {
        "x": x,
        "call": tg[..., 0],
        "arg_cube": np.where(tg[..., 1] < 0, nc, tg[..., 1]),
        "arg_x": np.where(tg[..., 2] < 0, g, tg[..., 2]),
        "arg_y": np.where(tg[..., 3] < 0, g, tg[..., 3]),
        "mask": mask,
    }
