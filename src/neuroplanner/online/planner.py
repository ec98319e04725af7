"""The online planner: ``load_planner(path)``, then ``reset()`` and ``act(observation)``.

The planner keeps the network's recurrent state between calls, so it decides one step at a time
from the observation history, without a precomputed plan. The safety shield (on by default)
checks each choice against the STRIPS preconditions read off the observation and, when the
network's choice is inapplicable, takes the most probable applicable one (logit masking).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from neuroplanner.data.spec import TaskSpec
from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.model import NumpyStepper, PlannerNet
from neuroplanner.online.npi import NPIExecutor
from neuroplanner.online.shield import gripper, hand_penalty, on_a_cube, place_cells
from neuroplanner.training.checkpoint import load_model
from neuroplanner.world import observation as ob
from neuroplanner.world.domain import Action, Task
from neuroplanner.world.observation import Observation

NO_TEMP = (
    "the first observation of an episode must show the temp cell (pass what env.reset() "
    "returned): without it the task cannot be planned"
)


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
        n = self.encoding.n_cubes
        self._coord_cols = np.r_[0 : 2 * n, 2 * n + 1 : 2 * n + 3]
        self._penalty = hand_penalty(self.encoding.n_actions, range(n), [self.encoding.place_class])
        self.npi = (
            NPIExecutor(self.net, self.encoding, batch, shield) if spec.view == "npi" else None
        )
        self.reset()

    # --- single-episode API ------------------------------------------------------------------
    @property
    def name(self) -> str:
        """The planner's name in tables."""
        return "network"

    def reset(self, task: Task | None = None) -> None:
        """Start a new episode (all rows). ``task`` is accepted for the one policy contract
        (:mod:`neuroplanner.world.policy`) and not needed: a swap episode's first observation
        shows the whole task (both cubes and the temp cell)."""
        self.state = self.net.initial_state(self.batch)
        if self.npi is not None:
            self.npi.reset()
        self.interventions = 0
        self._t = np.zeros(self.batch, dtype=np.int64)  # steps since reset, per row

    def act(self, observation: Observation) -> Action:
        """The next action for one observation (a CubeSwap vector or a dict, see ``to_row``).

        An observation that shows the temp cell after the first step starts a new episode: the
        planner resets itself. A first observation without it is refused (see ``act_batch``).
        """
        row, v = ob.checked_row(self.encoding, observation)
        shown = v[-2] != ob.NULL or v[-1] != ob.NULL  # the temp cell: an episode's first step
        if shown and self._t[0] > 0:
            self.reset()
        if self.batch != 1 or self.npi is not None or self.domain.continuous:
            return self.act_batch(row[None])[0].action
        if not shown and self._t[0] == 0:
            raise NeuroplannerError(NO_TEMP)
        self._t[0] += 1
        return self._act_one(row)

    def _act_one(self, row: np.ndarray) -> Action:
        """``act_batch`` for one discrete row, without the batch bookkeeping (same decisions,
        a test holds them equal): a robot loop pays for every microsecond here."""
        enc = self.encoding
        out, self.state = self.net.step(enc.encode_row(row), self.state)
        logits = out["action"][0]
        raw = cls = int(logits.argmax())
        n = enc.n_cubes
        if self.shield:
            # the gripper bit is exactly 0 or 1 (checked by to_row), so it indexes the table itself
            cls = int((logits + self._penalty[int(row[2 * n])]).argmax())
        shielded = cls != raw
        args: tuple[float, float] = (0.0, 0.0)
        if cls == enc.place_class:
            g = self.domain.grid
            args = (float(out["arg_x"][0, :g].argmax()), float(out["arg_y"][0, :g].argmax()))
            if self.shield and on_a_cube(row[: 2 * n].tolist(), n, args):
                # the choice sits on a cube: take the most probable free cell
                cell, _ = place_cells(out["arg_x"], out["arg_y"], row[None], n, g, True)
                args, shielded = (float(cell[0, 0]), float(cell[0, 1])), True
        self.interventions += shielded
        return enc.action_of(cls, args)

    # --- batched API ---------------------------------------------------------------------------
    def act_batch(self, obs: np.ndarray, rows: np.ndarray | None = None) -> list[Decision]:
        """Decide for ``obs`` (N, n_obs), the observations of state rows ``rows`` (default all).

        Every row must be an observation some world state produces (see
        :mod:`neuroplanner.world.observation`); a row's first observation after ``reset()``
        must show the temp cell and later ones must not (call ``reset()`` between episodes).
        """
        try:
            obs = np.asarray(obs, dtype=np.float32)
        except (TypeError, ValueError, OverflowError) as e:
            raise NeuroplannerError(f"an observation batch is an (N, n_obs) array: {e}") from None
        if obs.ndim != 2 or obs.shape[1] != self.encoding.n_obs:
            raise NeuroplannerError(
                f"observation batch of shape {obs.shape}, expected (N, {self.encoding.n_obs})"
            )
        ob.check_rows(self.encoding, obs)
        self._check_rows(len(obs), rows)
        self._advance(obs, rows)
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
        if self.shield:
            cls = (logits + self._penalty[gripper(obs, n)]).argmax(-1)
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
        ``{"A": (3, 4), "B": None, "held": "B", "temp": (0, 9)}`` (``temp`` at reset only),
        as a checked compact row (see :mod:`neuroplanner.world.observation`)."""
        return ob.to_row(self.encoding, observation)

    def _check_rows(self, n: int, rows: np.ndarray | None) -> None:
        """``rows`` (default ``0..n-1``) must name ``n`` distinct state rows of this planner."""
        if rows is None:
            if n > self.batch:
                raise NeuroplannerError(
                    f"{n} observations for a planner of batch {self.batch}: load it with "
                    f"batch={n}, or pass rows"
                )
            return
        r = np.asarray(rows)
        if r.shape != (n,) or r.dtype.kind not in "iu":
            raise NeuroplannerError(f"rows must be {n} integer row indices, got {rows!r}")
        if n and (r.min() < 0 or r.max() >= self.batch or len(np.unique(r)) != n):
            raise NeuroplannerError(f"rows must be distinct indices in 0..{self.batch - 1}")

    def _advance(self, obs: np.ndarray, rows: np.ndarray | None) -> None:
        """The episode boundary: the temp cell is shown exactly at each row's first step."""
        idx = np.arange(len(obs)) if rows is None else np.asarray(rows)
        t = self._t[idx]
        shown = (obs[:, -2] != ob.NULL) | (obs[:, -1] != ob.NULL)
        if ((t == 0) & ~shown).any():
            raise NeuroplannerError(NO_TEMP)
        if ((t > 0) & shown).any():
            raise NeuroplannerError(
                "an observation shows the temp cell after the first step: that is a new "
                "episode: call reset() first"
            )
        self._t[idx] = t + 1


def load_planner(path: Path | str, shield: bool = True, batch: int = 1) -> Planner:
    """A :class:`Planner` from a run directory, a ``models/NAME`` directory or a checkpoint."""
    model, meta = load_model(Path(path))
    return Planner(model, meta, shield=shield, batch=batch)
