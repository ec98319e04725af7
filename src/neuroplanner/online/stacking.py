"""The learned blocksworld planner: the atoms encoder deciding one action at a time.

:class:`StackPolicy` meets the one policy contract (``name``, ``reset(task)``, ``act(obs)``,
``act_batch``): ``reset`` takes a :class:`~neuroplanner.world.stacking.state.StackTask` (the
goal, given once per episode); ``act`` takes the current
:class:`~neuroplanner.world.stacking.state.StackState` (or an observation that carries one:
``.state``, ``["state"]``, or ``["below"]`` as ``neuroplanner/Stack-v0`` gives), writes it as
ground atoms with the world's own
:func:`~neuroplanner.world.stacking.state.atoms`, and returns the applicable action (the
world's :func:`~neuroplanner.world.stacking.state.applicable_actions`) or done with the highest
logit. Done is the network's call too; the world's ``is_goal`` is consulted only as the shield:
a done the network gives on an unsolved state is replaced by its best applicable action and
counted in :attr:`StackPolicy.vetoed` (``bench/bench_stacking_planner.py --scan`` counts how
often the network alone would have said done there).

:func:`load_stack_policy` reads a model directory or a shipped model's name (``blocksworld``).
The rounds run in numpy or in C (:data:`ENGINES`; the C engines take numpy's decisions).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.atoms import AtomGraph, NumpyAtomNet
from neuroplanner.networks.atoms_stacking import SCHEMA_OF_OP, GoalArrays, schema_of, stack_graph
from neuroplanner.online import atoms_native
from neuroplanner.world.stacking.state import (
    Op,
    StackAction,
    StackState,
    StackTask,
    applicable_actions,
    apply,
    is_goal,
)

ENGINES = ("numpy", "native", "incremental")
"""How a policy runs the rounds: ``numpy`` (:class:`NumpyAtomNet`, BLAS products), ``native``
(the C rounds, :mod:`neuroplanner.online.atoms_native`), ``incremental`` (the C rounds,
recomputing only what changed since the last decision: the native engine's embeddings bit for
bit). native and numpy agree to ~1e-6 (``tests/test_atoms_incremental.py``)."""
TIE = 1e-3
"""A C engine's logits differ from numpy's in the last bits (float32 sums in another order;
``bench/bench_stacking_engines.py`` records the largest difference seen on the rechecked
decisions, :attr:`StackPolicy.recheck_diff`); where a difference the decision rests on is
smaller than this, numpy's logits decide, so that the C engines take numpy's decisions (the
bench holds their plans equal to numpy's, action for action)."""
DEFAULT_ENGINE = "incremental"
"""The engine :func:`load_stack_policy` picks where the C rounds run this model (the fastest
measured: ``bench/bench_stacking_engines.py``, ``docs/stacking-planner.md``)."""


def _state_of(obs: Any) -> StackState:
    if isinstance(obs, StackState):
        return obs
    st = obs.get("state") if isinstance(obs, Mapping) else getattr(obs, "state", None)
    if isinstance(st, StackState):
        return st
    if isinstance(obs, Mapping) and "below" in obs:  # the Stack-v0 env's array observation
        return StackState(_below_of(obs["below"]))
    raise NeuroplannerError(f"cannot read a blocksworld state from {type(obs).__name__}")


def _below_of(raw: Any) -> tuple[int, ...]:
    """``below`` as integers, refused in one line unless it is a flat sequence of whole
    numbers (no bools, no NaN, no strings); the world's ``StackState`` checks the rest."""
    try:
        vals = list(np.asarray(raw).reshape(-1)) if np.ndim(raw) == 1 else None
    except (TypeError, ValueError):
        vals = None
    if vals is None or any(
        isinstance(v, bool | np.bool_)
        or not isinstance(v, int | np.integer | float | np.floating)
        or not float(v).is_integer()
        for v in vals
    ):
        raise NeuroplannerError(f"below must be a flat sequence of block indices, got {raw!r:.80}")
    return tuple(int(v) for v in vals)


class StackPolicy:
    """The atoms network as a planner (numpy or C inference, one decision per call)."""

    def __init__(
        self,
        net: NumpyAtomNet,
        meta: dict,
        name: str = "atoms",
        warm: float | None = None,
        engine: str = "numpy",
    ) -> None:
        if engine not in ENGINES:
            raise NeuroplannerError(f"engine {engine!r}: one of {', '.join(ENGINES)}")
        if engine != "numpy" and not atoms_native.supports(net.cfg):
            raise NeuroplannerError(
                f"engine {engine!r} needs the C rounds (a C compiler, not NEUROPLANNER_NATIVE=0, "
                "widths multiples of 8 up to 256): use engine 'numpy'"
            )
        if engine != "numpy" and warm is not None:
            raise NeuroplannerError("warm runs on the numpy engine only")
        self.net = net
        self.meta = meta
        self._name = name
        self.engine = engine
        """How the rounds run (:data:`ENGINES`): the same network, the same decisions."""
        self._native = atoms_native.NativeAtoms(net) if engine != "numpy" else None
        self._inc = (
            atoms_native.IncrementalEmbed(self._native)
            if self._native is not None and engine == "incremental"
            else None
        )
        self.warm = warm
        """None: every decision runs the model's rounds from zero embeddings (the model's
        definition). A tolerance: start from the last decision's embeddings and stop once no
        entry moves more than it in a round (at most the model's rounds) — a fixed-point
        shortcut, measured against the definition in ``bench/bench_stacking_planner.py``."""
        self.task: StackTask | None = None
        self.vetoed = 0
        self.avoided = 0
        """Decisions where the best action led back to a state seen this episode and the
        best action that does not was taken instead (the loop guard)."""
        self.rounds_run = 0
        self.rechecked = 0
        """Decisions of a C engine on a near tie (:data:`TIE`), decided by numpy's logits."""
        self.overruled = 0
        """Of those, the ones where numpy's logits picked another action than the C ones."""
        self.recheck_diff = 0.0
        """The largest difference between a C engine's and numpy's logits on those."""
        self._last: tuple[AtomGraph, np.ndarray, np.ndarray] | None = None
        self._h: np.ndarray | None = None
        self._seen: set[tuple[int, ...]] = set()
        self._expect: tuple[int, ...] | None = None
        names = [s for s, _ in net.cfg.schemas]
        self._ix = {op: names.index(s) for op, s in SCHEMA_OF_OP.items() if s in names}

    @property
    def name(self) -> str:
        return self._name

    def reset(self, task: StackTask) -> None:
        if not isinstance(task, StackTask):
            raise NeuroplannerError(f"a blocksworld policy resets on a StackTask, not {task!r}")
        self.task = task
        self.goal = GoalArrays(task)
        self.vetoed = 0
        self.avoided = 0
        self.rounds_run = 0
        self.rechecked = self.overruled = 0
        self.recheck_diff = 0.0
        self._h = None
        self._seen = set()
        self._expect = None
        if self._inc is not None:
            self._inc.clear()

    def _cands(self, acts: list[StackAction]) -> tuple[np.ndarray, np.ndarray]:
        """The actions as the head's (schema index, args) arrays (:func:`schema_of`'s)."""
        ix = self._ix
        if any(a.op not in ix for a in acts):
            schema_of(self.net.cfg, next(a for a in acts if a.op not in ix))  # raises
        schema = np.fromiter((ix[a.op] for a in acts), np.int64, len(acts))
        args = np.array([(a.block, a.dest) for a in acts], np.int64).reshape(-1, 2)
        return schema, args

    def embed(self, g: AtomGraph, rounds: int | None = None) -> tuple[np.ndarray, int]:
        """The embeddings of graph ``g`` by this policy's engine (``rounds``: a fixed count,
        always a full pass), and the rounds run."""
        if self.warm is not None and rounds is None and self._h is not None:
            return self.net.embed(g, h0=self._h, tol=self.warm)
        if self._inc is not None and rounds is None:
            return self._inc.embed(g)
        if self._native is not None:
            return self._native.embed(g, rounds)
        return self.net.embed(g, rounds)

    def scores(
        self,
        s: StackState,
        rounds: int | None = None,
        given: tuple[AtomGraph, np.ndarray] | None = None,
    ) -> tuple[list[StackAction], np.ndarray, float]:
        """The applicable actions of ``s``, their logits, and the done logit (``given``: the
        state's graph and its embeddings, computed elsewhere by this policy's engine: the
        batched done scan, :mod:`neuroplanner.online.stacking_scan`)."""
        if self.task is None:
            raise NeuroplannerError("act() before reset(task)")
        acts = [a for a in applicable_actions(s) if a.op != Op.DONE]
        g = stack_graph(self.net.cfg, self.task, s, self.goal) if given is None else given[0]
        schema, args = self._cands(acts)
        self._last = (g, schema, args)
        h, used = self.embed(g, rounds) if given is None else (given[1], g.rounds)
        self._h = h if self.warm is not None else None
        self.rounds_run += used
        lg, done = self.net.readout_arrays(h, g, schema, args)
        return acts, lg, done

    def act(self, obs: Any) -> StackAction:
        """The best applicable action, or done. Two guards, neither knowing Blocksworld:
        done only where the world says the goal holds (the shield), and the loop guard —
        an action whose successor is a state already seen since the last surprise (a failure
        or a disturbance: the state is not the one the last action should have made) is
        taken only when every action's is (a plan that revisits a state wasted the moves in
        between; after a failure, trying again is no loop)."""
        s = _state_of(obs)
        if self.task is not None and s.n != self.task.n:
            raise NeuroplannerError(f"a state of {s.n} blocks for a task of {self.task.n}")
        if self._expect is not None and s.below != self._expect:
            self._seen = set()  # a failure or a disturbance: a retry is no loop
        self._seen.add(s.below)
        acts, lg, done, rank = self.decide(s)
        if not acts or (done >= lg.max() and self.task is not None and is_goal(self.task, s)):
            return StackAction(Op.DONE)
        if done >= lg.max():
            self.vetoed += 1
        order, used = rank
        pick = acts[int(order[used])]
        self.avoided += used > 0
        self._expect = apply(s, pick).below
        return pick

    def decide(
        self, s: StackState, given: tuple[AtomGraph, np.ndarray] | None = None
    ) -> tuple[list[StackAction], np.ndarray, float, tuple[np.ndarray, int]]:
        """The network's decision on ``s`` before the shield: the actions, the logits and the
        done logit that decide (numpy's on a C engine's near tie), and the loop guard's ranks
        (``given``: see :meth:`scores`). The network says done where the done logit is at least
        the best action's."""
        acts, lg, done = self.scores(s, given=given)
        rank = self._rank(s, acts, lg)
        if self._native is not None and acts and self._near_tie(lg, done, rank):
            self.rechecked += 1  # the definition's logits decide (numpy, as the model is held)
            assert self._last is not None
            g, schema, args = self._last
            c_lg, c_done = lg, done
            lg, done = self.net.readout_arrays(self.net.embed(g)[0], g, schema, args)
            diff = max(float(np.abs(lg - c_lg).max(initial=0.0)), abs(done - c_done))
            self.recheck_diff = max(self.recheck_diff, diff)
            was, rank = rank, self._rank(s, acts, lg)
            self.overruled += int(was[0][was[1]]) != int(rank[0][rank[1]])
        return acts, lg, done, rank

    def _rank(
        self, s: StackState, acts: list[StackAction], lg: np.ndarray
    ) -> tuple[np.ndarray, int]:
        """The actions best first, and the rank the loop guard takes (the first whose
        successor was not seen; the best when every one was)."""
        order = np.argsort(-lg, kind="stable")
        for rank, i in enumerate(order.tolist()):
            if apply(s, acts[i]).below not in self._seen:
                return order, rank
        return order, 0

    def _near_tie(self, lg: np.ndarray, done: float, rank: tuple[np.ndarray, int]) -> bool:
        """Whether a logit difference the decision rests on is below :data:`TIE`: done
        against the best action, and each of the ranks up to the one taken against the
        next."""
        order, used = rank
        top = lg[order[: used + 2]]
        return abs(done - float(top[0])) < TIE or bool((top[:-1] - top[1:] < TIE).any())

    def act_batch(self, obs_list: Sequence[Any]) -> list[StackAction]:
        return [self.act(o) for o in obs_list]


def load_stack_policy(
    path_or_name: Path | str = "blocksworld", warm: float | None = None, engine: str | None = None
) -> StackPolicy:
    """The planner of a model directory, or of a model shipped in the package by name
    (``warm``: see :attr:`StackPolicy.warm`; ``engine``: :data:`ENGINES`, default
    :data:`DEFAULT_ENGINE` where the C rounds build, else numpy)."""
    from neuroplanner.training.checkpoint import shipped
    from neuroplanner.training.stacking import load

    path = Path(path_or_name)
    if not path.exists() and len(path.parts) == 1 and shipped(path.name).is_dir():
        path = shipped(path.name)
    net, meta = load(path)
    if engine is None:
        fast = warm is None and atoms_native.supports(net.cfg)
        engine = DEFAULT_ENGINE if fast else "numpy"
    return StackPolicy(NumpyAtomNet(net), meta, name=f"atoms:{path.name}", warm=warm, engine=engine)
