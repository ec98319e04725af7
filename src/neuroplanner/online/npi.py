"""The NPI-style executor: a call stack of programs driven by one shared core (thesis §5.0.2,
after Reed & de Freitas).

Programs: ``SWAP`` calls ``MOVE(cube, target)`` three times; ``MOVE`` calls the primitives
``PICK`` / ``PLACE`` until its cube rests on its target. One shared recurrent core reads, at
every step of the current program: the observation, the program and its arguments, and the
previous call this program made (fed back as input). It outputs the next call and its arguments,
where the call ``END`` is the program's termination output. Calling a program pushes the
caller's core state and starts the callee from a zero state; returning pops and restores it. So
the SWAP frame runs four steps whatever the failures, and a MOVE frame never sees anything but
its own pick/place attempts.

The programs, the core's extra input features and the training traces are in
:mod:`neuroplanner.data.npi_traces` (the training tensors need them, not this executor).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from neuroplanner.data.npi_traces import CALLS, END, MOVE, NO_ARGS, PICK, PLACE, features
from neuroplanner.online.shield import gripper, hand_penalty, place_cells
from neuroplanner.world.encoding import Encoding


class Core(Protocol):
    """What the executor steps: a :class:`~neuroplanner.networks.model.NumpyStepper`, or a
    stand-in in tests."""

    def initial_state(self, batch: int) -> tuple[np.ndarray, ...]: ...

    def step(
        self, x: np.ndarray, state: tuple[np.ndarray, ...]
    ) -> tuple[dict[str, np.ndarray], tuple[np.ndarray, ...]]: ...


HAND_PENALTY = hand_penalty(len(CALLS), [PICK], [PLACE])  # the shield's hand rule for calls


@dataclass
class Frame:
    """One program on the stack: which, its arguments, its core state, its last call."""

    program: int
    args: tuple[int, int, int]
    state: tuple[np.ndarray, ...]
    prev: int = -1
    prev_args: tuple[int, int, int] = (-1, -1, -1)


@dataclass
class NPIExecutor:
    """Runs the stacks of ``batch`` episodes on a numpy core; ``act_batch`` returns primitives."""

    net: Core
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
        return self.net.initial_state(1)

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
            out, new = self.net.step(x, state)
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
        logits = out["call"]
        raw = call = int(logits.argmax())
        if self.shield:
            call = int((logits + HAND_PENALTY[int(gripper(o, enc.n_cubes))]).argmax())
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


__all__ = ["END", "MOVE", "PICK", "PLACE", "Frame", "NPIExecutor"]
