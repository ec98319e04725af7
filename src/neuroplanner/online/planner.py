"""The online planner: ``load_planner(path)``, then ``reset()`` and ``act(observation)``.

The planner keeps the network's recurrent state between calls, so it decides one step at a time
from the observation history, without a precomputed plan. The safety shield (on by default)
checks each choice against the STRIPS preconditions read off the observation and, when the
network's choice is inapplicable, takes the most probable applicable one (logit masking).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from neuroplanner.data.spec import TaskSpec
from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.model import NumpyStepper, PlannerNet
from neuroplanner.online.npi import NPIExecutor
from neuroplanner.online.shield import place_cells
from neuroplanner.training.checkpoint import load_model
from neuroplanner.world.domain import CUBE_NAMES, Action, Pos, State

Observation = np.ndarray | Mapping[str, Any]


@dataclass
class Decision:
    """What the planner chose for one row, and whether the shield changed it."""

    action: Action
    shielded: bool


class Planner:
    """Batched online planner over ``batch`` independent episodes (``act`` uses row 0)."""

    def __init__(self, model: PlannerNet, meta: dict, shield: bool = True, batch: int = 1):
        spec = TaskSpec.of_checkpoint(meta)
        if not spec.is_swap:
            raise NeuroplannerError(f"this checkpoint was trained on {spec.task!r}, not swap")
        self.model = model
        self.net = NumpyStepper(model)
        self.meta = meta
        self.spec = spec
        self.domain = spec.domain
        self.encoding = spec.encoding
        self.shield = shield
        self.batch = batch
        n = 2 * self.encoding.n_cubes
        self._coord_cols = np.r_[0:n, n + 1 : n + 3]
        self.npi = (
            NPIExecutor(self.net, self.encoding, batch, shield) if spec.view == "npi" else None
        )
        self.reset()

    # --- single-episode API ------------------------------------------------------------------
    def reset(self) -> None:
        """Start a new episode (all rows)."""
        self.state = self.net.initial_state(self.batch)
        if self.npi is not None:
            self.npi.reset()
        self.interventions = 0

    def act(self, observation: Observation) -> Action:
        """The next action for one observation (a CubeSwap vector or a dict, see ``to_row``)."""
        row = self.to_row(observation)
        if self.batch != 1 or self.npi is not None or self.domain.continuous:
            return self.act_batch(row[None])[0].action
        return self._act_one(row)

    def _act_one(self, row: np.ndarray) -> Action:
        """``act_batch`` for one discrete row, without the batch bookkeeping (same decisions,
        a test holds them equal): a robot loop pays for every microsecond here."""
        enc = self.encoding
        self._check_range(row[None])
        out, self.state = self.net.step(enc.encode_row(row), self.state)
        logits = out["action"][0]
        raw = cls = int(logits.argmax())
        n = enc.n_cubes
        if self.shield:
            masked = logits.copy()
            if row[2 * n] < 0.5:  # an empty hand: Place is impossible
                masked[enc.place_class] = -np.inf
            else:  # a held cube: no Pick
                masked[:n] = -np.inf
            cls = int(masked.argmax())
        shielded = cls != raw
        args: tuple[float, float] = (0.0, 0.0)
        if cls == enc.place_class:
            g = self.domain.grid
            args = (float(out["arg_x"][0, :g].argmax()), float(out["arg_y"][0, :g].argmax()))
            cubes = row[: 2 * n].tolist()
            if self.shield and any((cubes[2 * c], cubes[2 * c + 1]) == args for c in range(n)):
                # the choice sits on a cube: take the most probable free cell
                cell, _ = place_cells(out["arg_x"], out["arg_y"], row[None], n, g, True)
                args, shielded = (float(cell[0, 0]), float(cell[0, 1])), True
        self.interventions += shielded
        return enc.action_of(cls, args)

    # --- batched API ---------------------------------------------------------------------------
    def act_batch(self, obs: np.ndarray, rows: np.ndarray | None = None) -> list[Decision]:
        """Decide for ``obs`` (N, n_obs), the observations of state rows ``rows`` (default all)."""
        obs = np.asarray(obs, dtype=np.float32)
        if obs.ndim != 2 or obs.shape[1] != self.encoding.n_obs:
            raise NeuroplannerError(
                f"observation batch of shape {obs.shape}, expected (N, {self.encoding.n_obs})"
            )
        self._check_range(obs)
        if self.npi is not None:
            return self._act_npi(obs, rows)
        x = self.encoding.encode_obs(obs)
        if rows is None and len(obs) == self.batch:
            out, self.state = self.net.step(x, self.state)
        else:
            idx = np.arange(len(obs)) if rows is None else np.asarray(rows)
            sub = tuple(s[:, idx] if s.ndim == 3 else s[idx] for s in self.state)
            out, new = self.net.step(x, sub)
            for s, n in zip(self.state, new, strict=True):
                if s.ndim == 3:
                    s[:, idx] = n
                else:
                    s[idx] = n
        return self._decide(obs, out)

    def _act_npi(self, obs: np.ndarray, rows: np.ndarray | None) -> list[Decision]:
        assert self.npi is not None
        rows = np.arange(len(obs)) if rows is None else np.asarray(rows)
        before = self.npi.interventions
        out = self.npi.act_batch(obs, rows)
        self.interventions += self.npi.interventions - before
        return [Decision(self.encoding.action_of(c, (x, y)), sh) for c, x, y, sh in out]

    def _decide(self, obs: np.ndarray, out: dict[str, np.ndarray]) -> list[Decision]:
        enc = self.encoding
        n = enc.n_cubes
        logits = out["action"]
        raw_cls = logits.argmax(-1)
        cls = raw_cls
        empty = obs[:, 2 * n] < 0.5
        if self.shield:
            allowed = np.ones_like(logits, dtype=bool)
            allowed[:, :n] = empty[:, None]  # Pick needs an empty hand (the cube is then down)
            allowed[:, enc.place_class] = ~empty  # Place needs a held cube
            cls = np.where(allowed, logits, -np.inf).argmax(-1)
        args, arg_shielded = self._place_args(obs, out)
        shielded = (cls != raw_cls) | ((cls == enc.place_class) & arg_shielded)
        self.interventions += int(shielded.sum())
        return [
            Decision(enc.action_of(int(c), (float(a[0]), float(a[1]))), bool(sh))
            for c, a, sh in zip(cls, args, shielded, strict=True)
        ]

    def _place_args(
        self, obs: np.ndarray, out: dict[str, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray]:
        """The most probable target cell; with the shield, the most probable *free* one."""
        if self.domain.continuous:
            return np.clip(out["args"], 0.0, 1.0), np.zeros(len(obs), dtype=bool)
        enc = self.encoding
        return place_cells(
            out["arg_x"], out["arg_y"], obs, enc.n_cubes, self.domain.grid, self.shield
        )

    # --- observation formats --------------------------------------------------------------------
    def to_row(self, observation: Observation) -> np.ndarray:
        """A CubeSwap observation vector, or a dict such as
        ``{"A": (3, 4), "B": None, "held": "B", "temp": (0, 9)}`` (``temp`` at reset only)."""
        if isinstance(observation, Mapping):
            return self._dict_row(observation)
        row = np.asarray(observation, dtype=np.float32)
        if row.shape != (self.encoding.n_obs,):
            raise NeuroplannerError(
                f"observation of shape {row.shape}, expected ({self.encoding.n_obs},)"
            )
        return row

    def _dict_row(self, d: Mapping[str, Any]) -> np.ndarray:
        n = self.encoding.n_cubes
        names = CUBE_NAMES[:n]
        unknown = set(d) - set(names) - {"held", "temp"}
        if unknown:
            raise NeuroplannerError(
                f"unknown observation keys {sorted(unknown)}: use {list(names)}, held, temp"
            )
        held = d.get("held")
        if held is not None and held not in names:
            raise NeuroplannerError(f"held must be one of {list(names)} or None, got {held!r}")
        positions: list[Pos | None] = []
        for c in names:
            if c not in d:
                raise NeuroplannerError(f"observation lacks cube {c}")
            p = d[c]
            positions.append(None if p is None else (float(p[0]), float(p[1])))
            if (p is None) != (held == c):
                raise NeuroplannerError(f"cube {c} must have no position exactly when it is held")
        temp = d.get("temp")
        temp = None if temp is None else (float(temp[0]), float(temp[1]))
        held_i = None if held is None else names.index(held)
        return self.encoding.compact_obs(State(tuple(positions), held_i), temp)

    def _check_range(self, obs: np.ndarray) -> None:
        """Coordinates on the table (discrete cells are checked by the encoding), gripper 0/1."""
        enc = self.encoding
        if self.domain.continuous:
            coords = obs[:, self._coord_cols]
            if coords.min() < -1 or coords.max() > 1.0:
                raise NeuroplannerError("observation holds a coordinate outside the table [0,1]")
        grip = obs[:, 2 * enc.n_cubes]
        if not ((grip == 0.0) | (grip == 1.0)).all():
            raise NeuroplannerError("the gripper bit must be 0 or 1")


def load_planner(path: Path | str, shield: bool = True, batch: int = 1) -> Planner:
    """A :class:`Planner` from a run directory, a ``models/NAME`` directory or a checkpoint."""
    model, meta = load_model(Path(path))
    return Planner(model, meta, shield=shield, batch=batch)
