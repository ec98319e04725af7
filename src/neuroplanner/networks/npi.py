"""An NPI-style hierarchical planner with a call stack (thesis §5.0.2, after Reed & de Freitas).

Programs: ``SWAP`` calls ``MOVE(cube, target)`` three times; ``MOVE`` calls the primitives
``PICK`` / ``PLACE`` until its cube rests on its target. One shared recurrent core reads, at
every step of the current program: the observation, the program and its arguments, and the
previous call this program made (fed back as input). It outputs the next call and its arguments,
where the call ``END`` is the program's termination output. Calling a program pushes the
caller's core state and starts the callee from a zero state; returning pops and restores it. So
the SWAP frame runs four steps whatever the failures, and a MOVE frame never sees anything but
its own pick/place attempts.

Training data are the execution traces the expert emits: every dataset episode becomes one
SWAP sequence and three MOVE sequences (the ``move`` array says which step belongs to which).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from neuroplanner.data.encoding import Encoding, Head
from neuroplanner.online.shield import place_cells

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


@dataclass
class Frame:
    """One program on the stack: which, its arguments, its core state, its last call."""

    program: int
    args: tuple[int, int, int]
    state: tuple[np.ndarray, ...]
    prev: int = -1
    prev_args: tuple[int, int, int] = (-1, -1, -1)


NO_ARGS = (-1, -1, -1)


def episode_frames(enc: Encoding, a: dict, i: int) -> list[tuple[list[np.ndarray], list[tuple]]]:
    """Episode ``i`` as frame sequences: (observation rows, (call, cube, x, y) targets), with
    the frame's static features prepended to each row later by :func:`trace_arrays`."""
    n = int(a["length"][i])
    move = np.asarray(a["move"][i, :n])
    act = np.asarray(a["action"][i, :n])
    args = np.asarray(a["args"][i, :n])
    obs = np.asarray(a["obs"][i, :n])
    k_max = int(move.max()) if n else 0
    starts = [int(np.argmax(move == k)) for k in range(k_max)] + [n - 1]
    frames = []
    swap_rows = []
    for k in range(k_max):
        t0, t1 = starts[k], starts[k + 1]
        cube = int(act[t0]) if act[t0] < enc.n_cubes else -1
        place_t = [t for t in range(t0, t1) if act[t] == enc.place_class]
        tx, ty = (int(args[place_t[0], 0]), int(args[place_t[0], 1])) if place_t else (-1, -1)
        swap_rows.append((obs[t0], (MOVE, cube, tx, ty)))
        rows = []
        for t in range(t0, t1):
            if act[t] < enc.n_cubes:
                rows.append((obs[t], (PICK, int(act[t]), -1, -1)))
            else:
                rows.append((obs[t], (PLACE, -1, int(args[t, 0]), int(args[t, 1]))))
        rows.append((obs[t1], (END, -1, -1, -1)))
        frames.append((1, (cube, tx, ty), rows))
    swap_rows.append((obs[n - 1], (END, -1, -1, -1)))
    frames.insert(0, (0, NO_ARGS, swap_rows))
    return frames  # type: ignore[return-value]


def trace_arrays(enc: Encoding, a: dict) -> dict[str, np.ndarray]:
    """All episodes' frames as padded sequences: inputs (S, T, F), targets, mask."""
    seqs = []
    for i in range(len(a["length"])):
        for program, fargs, rows in episode_frames(enc, a, i):
            xs, tg = [], []
            prev, prev_args = -1, NO_ARGS
            for o, (call, cube, x, y) in rows:
                xs.append(
                    np.concatenate(
                        [enc.encode_obs(o), features(enc, program, fargs, prev, prev_args)]
                    )
                )
                tg.append((call, cube, x, y))
                prev, prev_args = call, (cube, x, y)
            seqs.append((np.stack(xs), np.asarray(tg)))
    t_max = max(len(x) for x, _ in seqs)
    s, f = len(seqs), seqs[0][0].shape[1]
    x = np.zeros((s, t_max, f), np.float32)
    tg = np.zeros((s, t_max, 4), np.int64)
    mask = np.zeros((s, t_max), bool)
    for j, (xs, t) in enumerate(seqs):
        x[j, : len(xs)], tg[j, : len(xs)], mask[j, : len(xs)] = xs, t, True
    g, nc = enc.domain.grid, enc.n_cubes
    return {
        "x": x,
        "call": tg[..., 0],
        "arg_cube": np.where(tg[..., 1] < 0, nc, tg[..., 1]),
        "arg_x": np.where(tg[..., 2] < 0, g, tg[..., 2]),
        "arg_y": np.where(tg[..., 3] < 0, g, tg[..., 3]),
        "mask": mask,
    }


@dataclass
class NPIExecutor:
    """Runs the stacks of ``batch`` episodes on a numpy core; ``act_batch`` returns primitives."""

    net: object  # a NumpyStepper
    encoding: Encoding
    batch: int = 1
    shield: bool = True
    max_calls: int = 16
    stacks: list[list[Frame]] = field(default_factory=list)
    interventions: int = 0
    guard_trips: int = 0

    def reset(self) -> None:
        self.stacks = [[Frame(0, NO_ARGS, self._zero())] for _ in range(self.batch)]
        self.interventions = self.guard_trips = 0

    def _zero(self) -> tuple[np.ndarray, ...]:
        return self.net.initial_state(1)  # type: ignore[attr-defined]

    def act_batch(self, obs: np.ndarray, rows: np.ndarray) -> list[tuple[int, float, float, bool]]:
        """For each row: (action class, x, y, shielded) — a primitive, or Done."""
        enc = self.encoding
        x_obs = enc.encode_obs(obs)
        result: dict[int, tuple[int, float, float, bool]] = {}
        pending = list(range(len(rows)))
        for _ in range(self.max_calls):
            if not pending:
                break
            frames = [self.stacks[rows[j]][-1] for j in pending]
            feats = np.stack(
                [features(enc, f.program, f.args, f.prev, f.prev_args) for f in frames]
            )
            x = np.concatenate([x_obs[pending], feats], -1)
            state = tuple(
                np.concatenate([f.state[s] for f in frames], axis=1 if proto.ndim == 3 else 0)
                for s, proto in enumerate(frames[0].state)
            )
            out, new = self.net.step(x, state)  # type: ignore[attr-defined]
            still = []
            for b, (j, f) in enumerate(zip(pending, frames, strict=True)):
                f.state = tuple(s[:, b : b + 1] if s.ndim == 3 else s[b : b + 1] for s in new)
                done = self._advance(
                    j, rows[j], obs[j], f, {k: v[b] for k, v in out.items()}, result
                )
                if not done:
                    still.append(j)
            pending = still
        for j in pending:  # the guard: a program that keeps calling without acting
            self.guard_trips += 1
            result[j] = (enc.done_class, 0.0, 0.0, False)
        return [result[j] for j in range(len(rows))]

    def _advance(
        self, j: int, row: int, o: np.ndarray, f: Frame, out: dict[str, np.ndarray], result: dict
    ) -> bool:
        enc = self.encoding
        logits = out["call"].copy()
        raw = int(logits.argmax())
        holding = o[2 * enc.n_cubes] > 0.5
        if self.shield:
            logits[PICK] = logits[PICK] if not holding else -np.inf
            logits[PLACE] = logits[PLACE] if holding else -np.inf
        call = int(logits.argmax())
        cube = int(out["arg_cube"][: enc.n_cubes].argmax())
        cell, moved = place_cells(
            out["arg_x"][None],
            out["arg_y"][None],
            o[None],
            enc.n_cubes,
            enc.domain.grid,
            self.shield and call == PLACE,
        )
        x, y = int(cell[0, 0]), int(cell[0, 1])
        shielded = call != raw or bool(moved[0])
        stack = self.stacks[row]
        f.prev, f.prev_args = (
            call,
            (
                cube if call in (MOVE, PICK) else -1,
                x if call in (MOVE, PLACE) else -1,
                y if call in (MOVE, PLACE) else -1,
            ),
        )
        if call == END:
            stack.pop()
            if not stack:  # SWAP returned: the task is done
                stack.append(Frame(0, NO_ARGS, self._zero(), END))
                result[j] = (enc.done_class, 0.0, 0.0, shielded)
                return True
            return False
        if call == MOVE:
            stack.append(Frame(1, (cube, x, y), self._zero()))
            return False
        self.interventions += shielded
        if call == PICK:
            result[j] = (cube, 0.0, 0.0, shielded)
        else:
            result[j] = (enc.place_class, float(x), float(y), shielded)
        return True


__all__ = ["CALLS", "NPIExecutor", "PROGRAMS", "extra_width", "heads", "trace_arrays"]
