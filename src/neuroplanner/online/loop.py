"""The rearrangement's episode record over the harness's scalar loop.

Any policy of the one contract (:class:`~neuroplanner.world.policy.Policy`: ``reset(task)``,
then ``act(state)``) runs through :class:`~neuroplanner.world.rearrange_env.RearrangeEnv` (grid
or continuous) in :func:`neuroplanner.world.harness.run_episode` until it says ``Done`` or the
step budget ends the episode; :func:`run_episode` reads the record as an :class:`Episode`
(every state, action, failure and disturbance). The batched grid world
(:class:`~neuroplanner.world.rearrange_vector.RearrangeVectorEnv`, in the harness's vector
loop) draws its failures from the episode seed instead, and meets the same tasks and, without
failures, takes the same steps: ``tests/test_rearrange_vector.py`` holds it to that, row by
row, and ``tests/test_rearrange_eval.py`` to the scalar expert.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from neuroplanner.world import harness
from neuroplanner.world.domain import Action, State, Task
from neuroplanner.world.policy import Policy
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
) -> Episode:
    """Run ``policy`` in ``env`` (seeded ``seed``) until ``Done`` or the step budget: the
    harness's scalar loop (:func:`neuroplanner.world.harness.run_episode`), the policy shown
    the world's :class:`State`, its record read as an :class:`Episode`."""
    rec = harness.run_episode(env, policy, seed, task=task, view=_state, keep=True)
    moved = [i["disturbed"] for i in rec.infos]  # the moved cube; -1 (Rearrange-v0) or None
    return Episode(
        rec.task,
        states=rec.states,
        actions=rec.actions,
        failed=[bool(i["failed"]) for i in rec.infos],
        disturbed=[None if m is None or m < 0 else m for m in moved],
        inapplicable=sum(i["inapplicable"] is not None for i in rec.infos),
        success=rec.success,
        expert_cost=optimal_cost(env.domain, rec.task, rec.states[0]),
    )


def _state(env: Any, obs: Any, info: Any) -> State:
    """What the rearrangement's policies decide from: the world's state (the observation holds
    it too, :func:`~neuroplanner.world.rearrange_env.state_of`, without the task's buffer)."""
    return env.unwrapped.state
