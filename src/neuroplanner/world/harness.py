"""The one harness: two episode loops over Gymnasium worlds, one condition, one record, one table.

Every closed loop of the project runs through one of two loops here:

* :func:`run_episode` — the scalar loop: one :class:`~neuroplanner.world.policy.Policy` in one
  Gymnasium env (any registered id, or an env object): ``reset(seed=, options=)``, the task
  told once (``info["task"]``, else the env's ``task``), then ``act(obs)`` and ``step`` until
  ``terminated`` or ``truncated``.
* :func:`run_vector` — the vector loop: one :class:`~neuroplanner.world.policy.BatchPolicy`
  over a ``gymnasium.vector.VectorEnv`` (one episode per row): ``reset_batch(tasks)``, then
  ``act_batch(obs[rows], rows)`` for the live rows only; a row whose episode ended is stepped
  with its last action and its autoreset ignored (Gymnasium's ``NEXT_STEP`` mode), so its record
  is that of its first episode. A world of arrays
  (:class:`~neuroplanner.world.rearrange_vector.RearrangeVectorEnv`) takes one batch action
  whose ended rows take no step, and counts its rows itself (``row_actions``, ``tally_rows``).

Both return :class:`Record`: seed, success (``info["is_success"]`` of the last step, the
Gymnasium convention every world of the project follows), steps, return, and the world's own
counts in ``extras`` (a world adds them by a ``tally(extras, info)`` method on its env, called
after every step). A :class:`Condition` names a registered world id, its ``kwargs`` (``p``,
``q``, cubes, ...), reset options and seeds; :func:`run` drives a policy over one (an env made
by ``gym.make``), ``run_vector(EnvRows.of(cond), ...)`` a batch policy (one row per seed, each
made by :func:`make`), and :func:`markdown` formats rows of :func:`summary` as a table.

The loops sit beside the policy contract they drive, in ``world/``, the first stage, so that
every stage after it (the data collectors, the trainers' DAgger loops, ``baselines/``,
``evaluation/``) can run its episodes through them. The per-world adapters
(``online.loop.run_episode`` for the rearrangement, ``evaluation.closed_loop.run_episodes`` for
the swap) only turn a record into the world's richer episode type.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from copy import deepcopy
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import load_env_creator
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv
from gymnasium.vector.utils import concatenate

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.policy import BatchPolicy, Policy

View = Callable[[gym.Env, Any, dict[str, Any]], Any]  # (env, obs, its info) -> the policy's view


@dataclass(frozen=True)
class Condition:
    """One experimental condition: a registered world, its settings, the episodes' seeds."""

    world: str
    """A registered Gymnasium id (``neuroplanner/Stack-v0``, ``neuroplanner/TwoArms-v0``, ...)."""
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    """The env's constructor arguments (``p``, ``q``, ``n``, ``cubes``, ...)."""
    seeds: tuple[int, ...] = (0,)
    """One episode per seed, in order."""
    options: Mapping[str, Any] = field(default_factory=dict)
    """Options passed to every ``reset`` (a task, a failure model, ...)."""
    name: str = ""
    """Its name in tables, where a world names its conditions itself (``p=0.2``, a stress
    pattern); empty: :attr:`label` is made from the id and the kwargs."""

    @property
    def episodes(self) -> int:
        """One episode per seed."""
        return len(self.seeds)

    @property
    def seed(self) -> int:
        """The first episode's seed."""
        return self.seeds[0]

    def __getattr__(self, key: str) -> Any:
        """A setting read as an attribute: ``cond.p`` is ``cond.kwargs["p"]``."""
        kwargs = self.__dict__.get("kwargs")
        if key.startswith("_") or kwargs is None or key not in kwargs:
            raise AttributeError(f"{type(self).__name__} has no setting {key!r}")
        return kwargs[key]

    @property
    def label(self) -> str:
        """The condition in a table: its ``name``, else the id without its namespace, then its
        settings."""
        if self.name:
            return self.name
        name = self.world.split("/")[-1]
        args = ", ".join(f"{k}={v}" for k, v in self.kwargs.items())
        return f"{name} ({args})" if args else name


@dataclass
class Record:
    """One episode's record. ``states`` (the world's state before each action, then the last),
    ``actions`` and ``infos`` (one per step) are kept only when asked for (``keep=True``)."""

    seed: int | None
    task: Any = None
    success: bool = False
    steps: int = 0
    ret: float = 0.0
    extras: dict[str, float] = field(default_factory=dict)
    states: list[Any] = field(default_factory=list)
    actions: list[Any] = field(default_factory=list)
    infos: list[dict[str, Any]] = field(default_factory=list)


def _note(rec: Record, env: gym.Env, act: Any, reward: float, info: dict[str, Any]) -> None:
    rec.steps += 1
    rec.ret += float(reward)
    tally = getattr(env.unwrapped, "tally", None)
    if tally is not None:
        tally(rec.extras, info)


def _task(env: gym.Env, info: Mapping[str, Any]) -> Any:
    return info["task"] if "task" in info else getattr(env.unwrapped, "task", None)


def run_episode(
    env: gym.Env | str,
    policy: Policy[Any, Any, Any],
    seed: int | None,
    *,
    task: Any = None,
    options: Mapping[str, Any] | None = None,
    view: View | None = None,
    keep: bool = False,
) -> Record:
    """The scalar loop: ``policy`` in ``env`` (an env or a registered id), seeded ``seed``
    (``None``: the env's generator as it stands, Gymnasium's convention), until ``terminated``
    or ``truncated``. ``task`` goes into the reset options; ``view(env,
    obs, info)`` is what the policy is shown (default the observation itself; ``info`` is the
    reset's, then the last step's). An episode whose
    reset already reports ``is_success`` (a table solved from the start) has no step."""
    if isinstance(env, str):
        env = gym.make(env)
    opts = {**(options or {}), **({"task": task} if task is not None else {})}
    obs, info = env.reset(seed=seed, options=opts or None)
    state = getattr(env.unwrapped, "state", None)
    rec = Record(seed, _task(env, info))
    policy.reset(rec.task)
    if info.get("is_success"):
        rec.success = True
        rec.states = [state] if keep else []
        return rec
    while True:
        if keep:
            rec.states.append(env.unwrapped.state)  # type: ignore[attr-defined]
        act = policy.act(obs if view is None else view(env, obs, info))
        obs, reward, term, trunc, info = env.step(act)
        _note(rec, env, act, float(reward), info)
        if keep:
            rec.actions.append(act)
            rec.infos.append(info)
        if term or trunc:
            rec.success = bool(info.get("is_success", False))
            if keep:
                rec.states.append(env.unwrapped.state)  # type: ignore[attr-defined]
            return rec


def make(world: str, **kwargs: Any) -> gym.Env:
    """The env a registered id names, built by the id's entry point with its registered kwargs
    and ``kwargs`` over them: what ``gym.make`` builds, without the wrappers it puts around it
    (the order and step-budget checks; the loops here reset before they step, and every world
    of the project truncates its own episodes at its ``max_steps``)."""
    return _maker(world, kwargs)()


def _maker(world: str, kwargs: Mapping[str, Any]) -> Callable[[], gym.Env]:
    """:func:`make` of ``world`` and ``kwargs``, the id looked up once."""
    spec = gym.spec(world)
    entry = spec.entry_point
    if entry is None:
        raise NeuroplannerError(f"{world} has no entry point to make it from")
    creator: Callable[..., Any] = load_env_creator(entry) if isinstance(entry, str) else entry
    args = {**spec.kwargs, **kwargs}

    def build() -> gym.Env:
        env: gym.Env = creator(**args)
        return env

    return build


class EnvRows(SyncVectorEnv):
    """A ``SyncVectorEnv`` whose actions are one world action per row (a sequence, not a
    batched space sample): the worlds' actions are objects (``Action``, ``StackAction``), as
    their ``step`` accepts them. Steps, autoreset (``NEXT_STEP``) and info batching are
    Gymnasium's; ``envs[i]`` is row ``i``'s env. A row given ``None`` is left as it is (no step,
    its last results repeated, no info): :func:`run_vector` so waits an ended episode out
    instead of stepping its world on, and every world steps exactly as long as its episode.

    ``lean=True`` (the rows of one :class:`Condition`, :meth:`of`) leaves out what
    :func:`run_vector` does not read, the per-step work of a thousand rows: the batched infos of
    ``reset`` and ``step`` stay empty (each row's own info is in :attr:`row_infos`), the
    observation batch is returned itself, not a copy (Gymnasium's ``copy=False``), a ``Box``
    batch is updated in the rows that stepped instead of stacked anew, and the rows' spaces,
    made alike, are checked by shape and dtype (``observation_mode="different"``)."""

    def __init__(self, make_envs: Sequence[Callable[[], gym.Env]], *, lean: bool = False) -> None:
        super().__init__(
            list(make_envs),
            copy=not lean,
            observation_mode="different" if lean else "same",
            autoreset_mode=AutoresetMode.NEXT_STEP,
        )
        self.lean = lean
        self._in_place = lean and isinstance(self.single_observation_space, spaces.Box)
        self.row_infos: list[dict[str, Any]] = [{} for _ in self.envs]
        """Each row's own info of the last step it took, as its env returned it (unbatched)."""

    @classmethod
    def of(cls, cond: Condition) -> EnvRows:
        """One row per seed of ``cond``, each its world made from the id and the kwargs
        (:func:`make`), lean (what :func:`run_vector` reads only)."""
        return cls([_maker(cond.world, cond.kwargs)] * len(cond.seeds), lean=True)

    def _add_info(
        self, vector_infos: dict[str, Any], env_info: dict[str, Any], env_num: int
    ) -> dict[str, Any]:
        if self.lean:
            return vector_infos
        return super()._add_info(vector_infos, env_info, env_num)

    def step(self, actions: Any) -> Any:
        # Gymnasium's SyncVectorEnv.step, with the rows' actions taken as given.
        infos: dict[str, Any] = {}
        for i, action in enumerate(actions):
            if action is None:
                continue
            if self._autoreset_envs[i]:
                self._env_obs[i], env_info = self.envs[i].reset()
                self._rewards[i] = 0.0
                self._terminations[i] = False
                self._truncations[i] = False
            else:
                (
                    self._env_obs[i],
                    self._rewards[i],
                    self._terminations[i],
                    self._truncations[i],
                    env_info,
                ) = self.envs[i].step(action)
            if self._in_place:
                self._observations[i] = self._env_obs[i]
            self.row_infos[i] = env_info
            infos = self._add_info(infos, env_info, i)
        if not self._in_place:
            self._observations = concatenate(
                self.single_observation_space, self._env_obs, self._observations
            )
        self._autoreset_envs = np.logical_or(self._terminations, self._truncations)
        return (
            deepcopy(self._observations) if self.copy else self._observations,
            np.copy(self._rewards),
            np.copy(self._terminations),
            np.copy(self._truncations),
            infos,
        )


def _take(obs: Any, rows: np.ndarray) -> Any:
    """The live rows of a batched observation (an array, a dict of arrays, or a batch type
    with its own ``take(rows)``)."""
    if isinstance(obs, Mapping):
        return {k: _take(v, rows) for k, v in obs.items()}
    if isinstance(obs, tuple):
        return tuple(_take(v, rows) for v in obs)
    if not isinstance(obs, np.ndarray) and hasattr(obs, "take"):
        return obs.take(rows)
    return obs[rows]


def _row(infos: Mapping[str, Any], i: int) -> dict[str, Any]:
    """Row ``i``'s info out of a vector env's batched infos (the keys its mask sets)."""
    return {k: v[i] for k, v in infos.items() if not k.startswith("_") and infos[f"_{k}"][i]}


def _successes(venv: VectorEnv, infos: Mapping[str, Any], rows: np.ndarray) -> list[bool]:
    """``info["is_success"]`` of each of ``rows`` (False where a row's info has none)."""
    if isinstance(venv, EnvRows):
        return [bool(venv.row_infos[r].get("is_success", False)) for r in rows]
    if "is_success" not in infos:
        return [False] * len(rows)
    return (np.asarray(infos["is_success"])[rows] & infos["_is_success"][rows]).tolist()


def run_vector(
    venv: VectorEnv,
    policy: BatchPolicy[Any, Any, Any],
    seeds: Sequence[int | None],
    *,
    options: Mapping[str, Any] | None = None,
    keep: bool = False,
    on_done: Callable[[int], None] | None = None,
) -> list[Record]:
    """The vector loop: one episode per row of ``venv``, row ``i`` seeded ``seeds[i]`` (``None``:
    its generator as it stands);
    ``policy.act_batch(_take(obs, rows), rows)`` decides for the live rows until each has ended
    (``on_done(row)`` is told when one does). The rows' tasks are read from their envs
    (``get_attr("task")``) and given once to ``reset_batch``.

    A world of arrays (a ``VectorEnv`` that is not a row of env objects) takes its actions as
    one batch and counts its own rows: it has ``row_actions(rows, actions)`` (the batch action
    over every row, no step for the others), ``task`` (every row's task as one batch, what
    ``reset_batch`` is told; its records' ``task`` is None) and ``tally_rows(extras, infos,
    rows)`` (adds one step's counts to per-row arrays, the records' ``extras``)."""
    n = venv.num_envs
    if len(seeds) != n:
        raise NeuroplannerError(
            f"{len(seeds)} seeds for a vector env of {n} rows: give one per row"
        )
    opts = dict(options) if options else None
    obs, _ = venv.reset(seed=list(seeds), options=opts)  # type: ignore[arg-type]  # one per row
    envs: list[gym.Env] = list(getattr(venv, "envs", ()))
    batch = getattr(venv, "row_actions", None)  # a world of arrays: one batch action per step
    tally_rows = getattr(venv, "tally_rows", None)
    if batch is not None:
        tasks: Any = venv.unwrapped.task  # type: ignore[attr-defined]
        recs = [Record(None if s is None else int(s)) for s in seeds]
    else:
        if envs:
            tasks = [getattr(e.unwrapped, "task", None) for e in envs]
        else:
            tasks = list(venv.get_attr("task"))  # type: ignore[attr-defined]  # Sync and Async
        recs = [Record(None if s is None else int(s), t) for s, t in zip(seeds, tasks, strict=True)]
    idle = isinstance(venv, EnvRows)
    policy.reset_batch(tasks)
    live = np.ones(n, dtype=bool)
    steps = np.zeros(n, np.int64)
    ret = np.zeros(n, np.float64)
    extras: dict[str, np.ndarray] = {}
    last: list[Any] = [None] * n
    while live.any():
        rows = np.flatnonzero(live)
        if keep and envs:
            for r in rows:
                recs[r].states.append(envs[r].unwrapped.state)  # type: ignore[attr-defined]
        chosen = policy.act_batch(_take(obs, rows), rows)
        if batch is not None:
            acts: Any = batch(rows, chosen)
        else:
            acts = [None] * n if idle else list(last)
            for r, act in zip(rows, chosen, strict=True):
                last[r] = acts[r] = act
        obs, rewards, terms, truncs, infos = venv.step(acts)
        steps[rows] += 1
        ret[rows] += rewards[rows]
        if tally_rows is not None:
            tally_rows(extras, infos, rows)
        if envs or keep:  # row by row: the envs' own tallies, the kept actions and infos
            for j, r in enumerate(rows):
                info = venv.row_infos[r] if isinstance(venv, EnvRows) else _row(infos, int(r))
                if envs:
                    tally = getattr(envs[r].unwrapped, "tally", None)
                    if tally is not None:
                        tally(recs[r].extras, info)
                if keep:
                    recs[r].actions.append(
                        last[r] if batch is None else _take(chosen, np.array([j]))
                    )
                    recs[r].infos.append(info)
        ended = rows[terms[rows] | truncs[rows]]
        if not len(ended):
            continue
        live[ended] = False
        for r, ok in zip(ended.tolist(), _successes(venv, infos, ended), strict=True):
            recs[r].success = ok
            if keep and envs:
                recs[r].states.append(envs[r].unwrapped.state)
            if on_done is not None:
                on_done(r)
    cols = {k: v.tolist() for k, v in extras.items()}
    for rec, n_steps, total in zip(recs, steps.tolist(), ret.tolist(), strict=True):
        rec.steps, rec.ret = n_steps, total
    for k, col in cols.items():
        for rec, v in zip(recs, col, strict=True):
            rec.extras[k] = float(v)
    return recs


def run(
    cond: Condition,
    policy: Policy[Any, Any, Any],
    *,
    view: View | None = None,
    keep: bool = False,
) -> list[Record]:
    """``policy`` over ``cond``: one env made from its id and kwargs, one episode per seed."""
    env = gym.make(cond.world, **dict(cond.kwargs))
    try:
        return [
            run_episode(env, policy, s, options=cond.options, view=view, keep=keep)
            for s in cond.seeds
        ]
    finally:
        env.close()


def summary(records: Sequence[Record], **columns: Any) -> dict[str, Any]:
    """One table row: ``columns`` first (policy, condition, ...), then episodes, success (%),
    mean steps and mean return, then the mean of each extra."""
    n = len(records)
    row: dict[str, Any] = dict(columns)
    row["episodes"] = n
    row["success"] = round(100 * sum(r.success for r in records) / n, 1) if n else 0.0
    row["steps"] = round(sum(r.steps for r in records) / n, 2) if n else 0.0
    row["return"] = round(sum(r.ret for r in records) / n, 3) if n else 0.0
    keys = sorted({k for r in records for k in r.extras})
    for k in keys:
        row[k] = round(sum(r.extras.get(k, 0.0) for r in records) / n, 3)
    return row


def markdown(rows: Sequence[Mapping[str, Any]], columns: Sequence[str] | None = None) -> str:
    """Rows (dicts) as a markdown table; ``columns`` default to every key, in first-seen order."""
    if not rows:
        return ""
    cols = list(columns) if columns is not None else list(dict.fromkeys(k for r in rows for k in r))

    def cell(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:g}"
        return "" if v is None else str(v)

    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(cell(r.get(c)) for c in cols) + " |" for r in rows]
    return "\n".join(lines) + "\n"
