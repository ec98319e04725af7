"""The online rearrangement planner: ``reset(task)`` once, then ``act(observation)`` per step.

The task spec (every cube's goal and the buffer) is handed over at reset only and kept here;
an observation is the current state alone: each cube's cell or *held*. The network has no
recurrent state — it decides from (spec, state) — so ``act_batch`` can decide for any rows of
any episodes in any order, which is what a batched evaluation harness needs::

    planner = load_rearrange_planner("models/rearrange", grid=16)
    planner.reset(task)
    action = planner.act(state)            # a State, or a dict (see to_state)
    actions = planner.act_batch(tasks, states)   # stateless, rows of any N

The relational design decides on a numpy path (``NumpyRelational.grid_logits``, held equal to
the torch network by a test), batch-1 and batched; :meth:`RearrangePlanner.decide_cells` is the
array API for an evaluation harness (cells as integers, thousands of episodes per call). Other
designs run the torch network in chunks.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from neuroplanner.data.rearrange import Spec, action_of, positions_of, spec_of
from neuroplanner.data.rearrange_continuous import cspec_of
from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.relational import NEG, NumpyRelational, RearrangeNet, first_best
from neuroplanner.networks.relational_continuous import ContinuousNet, NumpyContinuous
from neuroplanner.online.crowded import crowded_place
from neuroplanner.training.rearrange import Net, decide, load
from neuroplanner.world.domain import Action, Domain, Pos, Primitive, State, Task
from neuroplanner.world.feedback import Feedback
from neuroplanner.world.rearrange import check_task
from neuroplanner.world.rearrange_env import read_state

Observation = State | Mapping[str, Any]
CHUNK = 2_000_000  # rows x N x N per torch call: bounds the memory of a batched decision


class RearrangePlanner:
    """A trained rearrangement network as an online planner for one domain (grid or continuous)."""

    def __init__(self, net: Net, meta: dict, domain: Domain | None = None) -> None:
        self.net = net
        self.meta = meta
        self.domain = domain if domain is not None else Domain(int(meta["train"]["grid"]))
        self.design = str(meta["model"]["design"])
        self.fast = (
            NumpyRelational(net)
            if isinstance(net, RearrangeNet) and net.cfg.design == "relational"
            else None
        )
        # the continuous design (models/rearrange-continuous) decides on its own numpy path
        self.cfast = NumpyContinuous(net) if isinstance(net, ContinuousNet) else None
        if self.cfast is not None and not self.domain.continuous:
            raise NeuroplannerError(
                "this model plans in the continuous domain only: load it with continuous=True"
            )
        self.task: Task | None = None
        self.spec: Spec | None = None

    @property
    def name(self) -> str:
        """The planner's name in tables: its design."""
        return self.design

    def _spec(self, task: Task) -> Spec:
        """The task's spec arrays as this design reads them."""
        return cspec_of(self.domain, task) if self.cfast is not None else spec_of(self.domain, task)

    def reset(self, task: Task, domain: Domain | None = None) -> None:
        """Start an episode of ``task`` (optionally on another ``domain``): the spec is kept."""
        if domain is not None:
            if self.cfast is not None and not domain.continuous:
                raise NeuroplannerError("this model plans in the continuous domain only")
            self.domain = domain
        check_task(self.domain, task)
        self._check_size(task.n_cubes)
        self.task, self.spec = task, self._spec(task)
        if not self.domain.continuous:
            g = self.domain.grid
            self._goal = np.array([[_cell(p, g) for p in task.goal]], dtype=np.int64)
            self._buffer = np.array([_cell(task.temp, g)], dtype=np.int64)

    def decide_cells(
        self, goal: np.ndarray, buffer: np.ndarray, pos: np.ndarray, held: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The array API for batched evaluation on the grid, stateless, all cells as
        ``x * grid + y``: ``goal`` (E, N) and ``buffer`` (E,) are the task specs, ``pos``
        (E, N) the cube cells with -1 while held, ``held`` (E,) the held cube or -1. Returns
        ``kind`` (E,) (Primitive values: Pick 0, Place 1, Done 2), ``cube`` (E,) for Pick
        (else -1) and ``cell`` (E,) for Place (else -1). Rows are decided in chunks. On a
        crowded table a held cube with no good candidate goes where
        :func:`~neuroplanner.online.crowded.crowded_place` says."""
        if self.fast is None or self.domain.continuous:
            raise NeuroplannerError("decide_cells needs the relational design on a grid")
        g = self.domain.grid
        e, n = pos.shape
        kind = np.empty(e, np.int64)
        cube = np.full(e, -1, np.int64)
        cell = np.full(e, -1, np.int64)
        step = max(1, CHUNK // (64 * max(1, n)))
        for a in range(0, e, step):
            sl = slice(a, a + step)
            logits, cand = self.fast.grid_logits(pos[sl], held[sl], goal[sl], buffer[sl], g)
            best = first_best(logits)
            k = np.where(best < n, int(Primitive.PICK), int(Primitive.PLACE))
            k[best == n] = int(Primitive.DONE)
            kind[sl] = k
            cube[sl] = np.where(best < n, best, -1)
            c = np.take_along_axis(cand, np.clip(best - n - 1, 0, None)[:, None], 1)[:, 0]
            cell[sl] = np.where(best > n, c, -1)
            crowd = crowded_place(goal[sl], buffer[sl], pos[sl], held[sl], cand, g, cell[sl])
            kind[sl] = np.where(crowd >= 0, int(Primitive.PLACE), kind[sl])
            cube[sl] = np.where(crowd >= 0, -1, cube[sl])
            cell[sl] = np.where(crowd >= 0, crowd, cell[sl])
        return kind, cube, cell

    def act(self, observation: Observation, feedback: Feedback | None = None) -> Action:
        """The next action for the current state of the episode begun by :meth:`reset`.

        ``feedback`` (optional, the relational design on a grid): what the layer below says
        beside the state (:class:`~neuroplanner.world.feedback.Feedback`, e.g. a Panda env's
        ``info["feedback"]``). The planner then never points at an infeasible cell or an
        unpickable cube, and an off-cell cube (in the observation at its nearest cell) is
        shown to the network on no cell, so that it is picked again. ``None`` (the default)
        decides exactly as before."""
        if self.spec is None or self.task is None:
            raise NeuroplannerError("call reset(task) before act(observation)")
        state = self.to_state(observation)
        if feedback is not None:
            return self._act_with_feedback(state, feedback)
        if self.cfast is not None:
            s = self.spec
            xy, hb = positions_of(state)
            logits = self.cfast.logits(xy, hb, s.goal, s.buffer, s.cand, s.cand_valid, s.tol)
            return action_of(s, int(first_best(logits)))
        if self.fast is None:
            return decide(self.net, [self.spec], [state])[0]
        if self.domain.continuous:
            return action_of(self.spec, int(first_best(self.logits(state))))
        g = self.domain.grid
        pos, held = _cells(state, g)
        kind, cube, cell = self.decide_cells(self._goal, self._buffer, pos[None], np.array([held]))
        return _action(int(kind[0]), int(cube[0]), int(cell[0]), g)

    def _act_with_feedback(self, state: State, fb: Feedback) -> Action:
        """:meth:`act` with the feedback as an input: off-cell cubes at no cell (``-1``, hand
        state unchanged), then the outputs of infeasible cubes and candidate cells masked
        below every feasible one before the usual first-best choice (``Done`` is never
        masked: with nothing feasible left the planner gives up rather than loop)."""
        if self.fast is None or self.domain.continuous:
            raise NeuroplannerError("feedback needs the relational design on a grid")
        g, n = self.domain.grid, len(state.positions)
        for i in (*fb.cubes, *fb.off_cell):
            if not 0 <= i < n:
                raise NeuroplannerError(f"feedback names cube {i}; the task has {n} cubes")
        pos, held = _cells(state, g)
        for i in fb.off_cell:
            if i != held:
                pos[i] = -1
        logits, cand = self.fast.grid_logits(
            pos[None], np.array([held]), self._goal, self._buffer, g
        )
        masked = 2 * NEG  # below padding (NEG): an infeasible output is never chosen over it
        for i in fb.cubes:
            logits[0, i] = masked
        bad = np.isin(cand[0], fb.cell_ids(g)) & (cand[0] >= 0)
        logits[0, n + 1 :][bad] = masked
        best = int(first_best(logits)[0])
        chosen = int(cand[0, best - n - 1]) if best > n else -1
        crowd = crowded_place(  # as decide_cells does, unless the motion planner refuses it
            self._goal, self._buffer, pos[None], np.array([held]), cand, g, np.array([chosen])
        )[0]
        if crowd >= 0 and int(crowd) not in set(fb.cell_ids(g).tolist()):
            return _action(int(Primitive.PLACE), -1, int(crowd), g)
        if best < n:
            return _action(int(Primitive.PICK), best, -1, g)
        if best == n:
            return _action(int(Primitive.DONE), -1, -1, g)
        return _action(int(Primitive.PLACE), -1, chosen, g)

    def logits(self, state: State) -> np.ndarray:
        """The relational network's outputs ``[Pick 0..N-1, Done, Place candidate 0..M-1]``."""
        assert self.spec is not None and self.fast is not None
        s = self.spec
        pos, held = positions_of(state)
        return self.fast.logits(pos, held, s.goal, s.buffer, s.cand, s.cand_valid, s.tol)

    def act_batch(self, tasks: Sequence[Task], states: Sequence[Observation]) -> list[Action]:
        """One action per row ``(tasks[i], states[i])``; stateless (``reset`` is not needed),
        rows may mix cube counts. Rows are grouped by N and decided in bounded chunks."""
        if len(tasks) != len(states):
            raise NeuroplannerError(f"{len(tasks)} tasks but {len(states)} states")
        for t in {id(t): t for t in tasks}.values():  # the world's checks, as act makes them
            check_task(self.domain, t)
        checked = [read_state(self.domain, t, s) for t, s in zip(tasks, states, strict=True)]
        out: list[Action | None] = [None] * len(tasks)
        by_n: dict[int, list[int]] = {}
        for i, t in enumerate(tasks):
            by_n.setdefault(t.n_cubes, []).append(i)
        for n, rows in by_n.items():
            self._check_size(n)
            if self.fast is not None and not self.domain.continuous:
                g = self.domain.grid
                goal = np.array([[_cell(p, g) for p in tasks[i].goal] for i in rows], np.int64)
                buf = np.array([_cell(tasks[i].temp, g) for i in rows], np.int64)
                cells = [_cells(checked[i], g) for i in rows]
                pos = np.stack([c[0] for c in cells])
                held = np.array([c[1] for c in cells], np.int64)
                for i, k, c, t in zip(rows, *self.decide_cells(goal, buf, pos, held), strict=True):
                    out[i] = _action(int(k), int(c), int(t), g)
                continue
            step = max(1, CHUNK // max(1, n * (n + 26)))
            for k in range(0, len(rows), step):
                part = rows[k : k + step]
                specs = [self._spec(tasks[i]) for i in part]
                for i, a in zip(
                    part, decide(self.net, specs, [checked[i] for i in part]), strict=True
                ):
                    out[i] = a
        return [a for a in out if a is not None]

    # --- observation formats -------------------------------------------------------------------
    def to_state(self, observation: Observation) -> State:
        """The checked :class:`State` of an observation of this episode's task: a State, the
        env's own observation dict as is, ``{"positions": [(x, y) or None, ...], "held": i}``
        or, for up to 26 cubes, ``{"A": (3, 4), "B": None, "held": "B"}`` (see
        :func:`~neuroplanner.world.rearrange_env.read_state`, the world's one check)."""
        assert self.task is not None
        return read_state(self.domain, self.task, observation)

    def _check_size(self, n: int) -> None:
        if self.design != "flat":
            return
        m = self.meta["model"]
        if n != m["n_cubes"]:
            raise NeuroplannerError(
                f"the flat baseline takes exactly {m['n_cubes']} cubes, got {n}"
            )
        if self.domain.continuous or self.domain.grid != m["grid"]:
            raise NeuroplannerError(
                f"the flat baseline takes only the {m['grid']}x{m['grid']} grid"
            )


def _cell(p: Pos, grid: int) -> int:
    return int(p[0]) * grid + int(p[1])


def _cells(state: State, grid: int) -> tuple[np.ndarray, int]:
    pos = np.array([-1 if p is None else _cell(p, grid) for p in state.positions], np.int64)
    return pos, -1 if state.held is None else state.held


def _action(kind: int, cube: int, cell: int, grid: int) -> Action:
    if kind == Primitive.PICK:
        return Action(Primitive.PICK, cube=cube)
    if kind == Primitive.PLACE:
        return Action(Primitive.PLACE, target=(float(cell // grid), float(cell % grid)))
    return Action(Primitive.DONE)


def load_rearrange_planner(
    path: Path | str, grid: int | None = None, continuous: bool | None = None
) -> RearrangePlanner:
    """A planner from a model directory (``weights.safetensors`` + ``config.json``), for a
    ``grid`` x ``grid`` table (default: the training grid) or the continuous domain (default:
    the model's own, continuous for ``models/rearrange-continuous``; ``grid`` then sets the
    cell width 1/G)."""
    net, meta = load(path)
    g = grid if grid is not None else int(meta["train"]["grid"])
    if continuous is None:
        continuous = isinstance(net, ContinuousNet)
    return RearrangePlanner(net, meta, Domain(g, continuous))
