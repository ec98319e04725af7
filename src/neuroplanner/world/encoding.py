"""Observation / action <-> arrays (thesis §4.2.1, Fig. 4.5).

A dataset stores *compact* arrays: per step the cube coordinates (``NULL`` = -1 while held in the
discrete domain, the symbolic (0, 0) in the continuous one), the gripper bit and the temporary
cell (only at t = 0, ``NULL`` afterwards); the action class; the place arguments. An
:class:`Encoding` turns those into what the network sees (one-hot per coordinate in the discrete
domain, raw values in the continuous one) and back, exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import DONE, Action, Domain, Pos, Primitive, State, pick, place

NULL = -1.0


@dataclass(frozen=True)
class Head:
    """One network output: ``kind`` is ``"class"`` (softmax over ``size``) or ``"regress"``."""

    name: str
    kind: str
    size: int


@dataclass(frozen=True)
class Encoding:
    """Swap-task encoding for ``n_cubes`` cubes on a ``domain``."""

    domain: Domain
    n_cubes: int = 2

    # --- sizes -------------------------------------------------------------------------------
    @property
    def n_obs(self) -> int:
        """Compact observation width: 2 coordinates per cube, gripper, temp x and y."""
        return 2 * self.n_cubes + 3

    @property
    def n_input(self) -> int:
        g = 1 if self.domain.continuous else self.domain.grid
        return 2 * self.n_cubes * g + 1 + 2 * g

    @property
    def n_actions(self) -> int:
        """Pick(c) for each cube, then Place, then Done."""
        return self.n_cubes + 2

    @property
    def place_class(self) -> int:
        return self.n_cubes

    @property
    def done_class(self) -> int:
        return self.n_cubes + 1

    @property
    def no_arg(self) -> int:
        """The discrete "no argument" class, G."""
        return self.domain.grid

    @property
    def heads(self) -> tuple[Head, ...]:
        if self.domain.continuous:
            return (Head("action", "class", self.n_actions), Head("args", "regress", 2))
        g = self.domain.grid + 1
        return (
            Head("action", "class", self.n_actions),
            Head("arg_x", "class", g),
            Head("arg_y", "class", g),
        )

    def cell_slots(self, memory: bool) -> tuple[tuple[int, int], ...]:
        """(x, y) one-hot offsets of every cell in the network input: each cube, then the temp
        cell; with ``memory`` the first observation's copy (after the current one) too."""
        g, n = self.domain.grid, self.n_cubes
        one = [(2 * c * g, (2 * c + 1) * g) for c in range(n)]
        one.append((2 * n * g + 1, (2 * n + 1) * g + 1))
        copies = (0, self.n_input) if memory else (0,)
        return tuple((x + k, y + k) for k in copies for x, y in one)

    @property
    def vocabulary(self) -> list[str]:
        from neuroplanner.world.domain import CUBE_NAMES

        return [f"Pick{CUBE_NAMES[c]}" for c in range(self.n_cubes)] + ["Place", "Done"]

    def describe(self) -> dict:
        return {
            "kind": "swap",
            "grid": self.domain.grid,
            "continuous": self.domain.continuous,
            "n_cubes": self.n_cubes,
        }

    # --- compact <-> domain objects --------------------------------------------------------------
    def held_marker(self) -> float:
        return 0.0 if self.domain.continuous else NULL

    def compact_obs(self, state: State, temp: Pos | None) -> np.ndarray:
        """One compact observation row; ``temp`` is given at t = 0 only."""
        row = np.full(self.n_obs, NULL, dtype=np.float32)
        for c, p in enumerate(state.positions):
            row[2 * c : 2 * c + 2] = p if p is not None else self.held_marker()
        row[2 * self.n_cubes] = 0.0 if state.hand_empty else 1.0
        if temp is not None:
            row[-2:] = temp
        return row

    def state_of(self, row: np.ndarray) -> tuple[State, Pos | None]:
        """Inverse of :meth:`compact_obs`: the state and the temp cell if shown."""
        n = self.n_cubes
        gripper = row[2 * n] > 0.5
        positions: list[Pos | None] = []
        held = None
        for c in range(n):
            x, y = float(row[2 * c]), float(row[2 * c + 1])
            is_held = gripper and (x, y) == (self.held_marker(),) * 2
            positions.append(None if is_held else (x, y))
            held = c if is_held else held
        temp = None if row[-2] == NULL else (float(row[-2]), float(row[-1]))
        return State(tuple(positions), held), temp

    def action_class(self, action: Action) -> int:
        if action.kind is Primitive.PICK:
            return int(action.cube)  # type: ignore[arg-type]
        return self.place_class if action.kind is Primitive.PLACE else self.done_class

    def compact_args(self, action: Action) -> tuple[float, float]:
        return action.target if action.kind is Primitive.PLACE else (NULL, NULL)  # type: ignore

    def action_of(self, cls: int, args: tuple[float, float]) -> Action:
        if cls < self.n_cubes:
            return pick(cls)
        if cls == self.place_class:
            return place(float(args[0]), float(args[1]))
        return DONE

    # --- compact arrays <-> network tensors -------------------------------------------------------
    def encode_obs(self, obs: np.ndarray) -> np.ndarray:
        """(..., n_obs) compact -> (..., n_input) float32 network input."""
        if obs.shape[-1] != self.n_obs:
            raise NeuroplannerError(
                f"observation has {obs.shape[-1]} features, this encoding expects {self.n_obs}"
            )
        if self.domain.continuous:
            return obs.astype(np.float32, copy=True)
        g = self.domain.grid
        n_coord = 2 * self.n_cubes
        flat = obs.reshape(-1, self.n_obs)
        raw = flat[:, self._coord_cols]
        coords = raw.astype(np.int64)  # (N, 2n + 2)
        if coords.size and (coords.min() < -1 or coords.max() >= g or (coords != raw).any()):
            raise NeuroplannerError(f"observation has a cell that is not on the {g}x{g} grid")
        out = np.zeros((len(flat), self.n_input), dtype=np.float32)
        rows, k = np.nonzero(coords >= 0)  # the null value (-1) stays all zeros
        out[rows, self._offsets[k] + coords[rows, k]] = 1.0
        out[:, n_coord * g] = flat[:, n_coord]  # the gripper bit
        return out.reshape(*obs.shape[:-1], self.n_input)

    def encode_row(self, row: np.ndarray) -> np.ndarray:
        """:meth:`encode_obs` for one discrete row, in plain Python: a robot loop's hot path
        (a test holds the two equal)."""
        g = self.domain.grid
        out = np.zeros((1, self.n_input), dtype=np.float32)
        hot = []
        for off, v in zip(self._offset_list, row[self._coord_cols].tolist(), strict=True):
            if v != int(v) or not -1 <= v < g:
                raise NeuroplannerError(f"observation has a cell that is not on the {g}x{g} grid")
            if v >= 0:
                hot.append(off + int(v))
        out[0, hot] = 1.0
        out[0, 2 * self.n_cubes * g] = row[2 * self.n_cubes]
        return out

    @cached_property
    def _offset_list(self) -> list[int]:
        return self._offsets.tolist()

    @cached_property
    def _coord_cols(self) -> np.ndarray:
        n = 2 * self.n_cubes
        return np.r_[0:n, n + 1 : n + 3]

    @cached_property
    def _offsets(self) -> np.ndarray:
        """Where each coordinate's one-hot starts in the network input."""
        g, n = self.domain.grid, 2 * self.n_cubes
        return np.array([i * g for i in range(n)] + [n * g + 1, (n + 1) * g + 1])

    def decode_obs(self, x: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`encode_obs`."""
        if self.domain.continuous:
            return x.astype(np.float32, copy=True)
        g = self.domain.grid
        k = 2 * self.n_cubes * g
        hot = np.concatenate([x[..., :k], x[..., k + 1 :]], axis=-1)
        hot = hot.reshape(*x.shape[:-1], -1, g)
        coords = np.where(hot.max(-1) > 0.5, hot.argmax(-1), -1).astype(np.float32)
        n = 2 * self.n_cubes
        return np.concatenate([coords[..., :n], x[..., k : k + 1], coords[..., n:]], axis=-1)

    def targets(self, action: np.ndarray, args: np.ndarray) -> dict[str, np.ndarray]:
        """Per-head training targets from compact action classes and arguments."""
        out: dict[str, np.ndarray] = {"action": action.astype(np.int64)}
        if self.domain.continuous:
            out["args"] = np.where(args == NULL, 0.0, args).astype(np.float32)
        else:
            cls = np.where(args == NULL, self.no_arg, args).astype(np.int64)
            out["arg_x"], out["arg_y"] = cls[..., 0], cls[..., 1]
        return out

    def args_of(self, outputs: dict[str, np.ndarray]) -> np.ndarray:
        """Compact (..., 2) arguments from per-head predictions (class indices or values)."""
        if self.domain.continuous:
            return outputs["args"].astype(np.float32)
        xy = np.stack([outputs["arg_x"], outputs["arg_y"]], -1).astype(np.float32)
        return np.where(xy == self.no_arg, NULL, xy)
