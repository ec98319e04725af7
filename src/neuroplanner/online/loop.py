"""The scalar episode loop: one policy, one Gymnasium world, one episode at a time.

This is the reference loop of the rearrangement worlds (grid and continuous): any policy of
the one contract (:class:`~neuroplanner.online.policy.Policy`: ``reset(task)``, then
``act(state)``) runs through :class:`~neuroplanner.world.rearrange_env.RearrangeEnv` until it
says ``Done`` or the step budget ends the episode. The batched harness
(:func:`neuroplanner.evaluation.rearrange.run_tasks`) must reproduce its records exactly; the
replay tests in ``tests/test_rearrange_eval.py`` hold it to that.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from neuroplanner.online.policy import Policy
from neuroplanner.world.domain import Action, State, Task
from neuroplanner.world.rearrange import optimal_cost
from neuroplanner.world.rearrange_env import RearrangeEnv


@dataclass
class Episode:
    """One episode's record: the states seen (``states[t]`` before ``actions[t]``), the actions,
    failure and disturbance flags, and the outcome."""

    task: Task
    states: list[State] = field(default_factory=list)
    actions: list[Action] = field(default_factory=list)
    failed: list[bool] = field(default_factory=list)
    disturbed: list[int | None] = field(default_factory=list)
    inapplicable: int = 0
    success: bool = False
    expert_cost: int = 0  # optimal primitives from the start state without failures

    @property
    def steps(self) -> int:
        return len(self.actions)

    @property
    def failures(self) -> int:
        return sum(self.failed)


def run_episode(
    policy: Policy[Task, State, Action],
    env: RearrangeEnv,
    seed: int,
    task: Task | None = None,
    on_step: Callable[[Episode], None] | None = None,
) -> Episode:
    """Run ``policy`` in ``env`` (seeded ``seed``) until ``Done`` or the step budget.

    This is the scalar reference loop: a batched harness must reproduce its records exactly.
    """
    env.reset(seed=seed, options={"task": task} if task is not None else None)
    assert env.task is not None
    ep = Episode(env.task, expert_cost=optimal_cost(env.domain, env.task, env.state))
    policy.reset(env.task)
    while True:
        ep.states.append(env.state)
        act = policy.act(env.state)
        _, _, term, trunc, info = env.step(act)
        ep.actions.append(act)
        ep.failed.append(bool(info["failed"]))
        moved = info["disturbed"]  # the moved cube; -1 (Rearrange-v0) or None when none
        ep.disturbed.append(None if moved is None or moved < 0 else moved)
        ep.inapplicable += info["inapplicable"] is not None
        if on_step is not None:
            on_step(ep)
        if term or trunc:
            ep.success = bool(term and info["solved"])
            ep.states.append(env.state)
            return ep
