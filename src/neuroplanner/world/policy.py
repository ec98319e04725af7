"""The one policy contract: what every rollout drives, in every world.

A policy is told its task once per episode and then decides from the world's own observation,
as lerobot's ``PreTrainedPolicy`` (``reset()`` / ``select_action(obs)``) and Gymnasium's
``reset`` / ``step`` split it::

    policy.reset(task)            # the task (goals, buffer, ...) once, at the episode's start
    action = policy.act(obs)      # one decision from the current observation

A policy that decides for many episodes at once (a network batching its forward passes, the
vectorised expert) also has the batched face, the way Gymnasium's ``VectorEnv`` is the batched
face of ``Env``: ``reset_batch(tasks)`` starts one episode per row of ``tasks`` and
``act_batch(obs, rows)`` decides for the live episodes ``rows`` (indices into that batch; the
vector loop :func:`neuroplanner.world.harness.run_vector` drops an episode's row when it
ends), ``obs[i]`` being the observation of episode ``rows[i]``. The batch types are the
world's own: lists of tasks and a stack of observations for the swap,
:class:`~neuroplanner.world.rearrange_batch.TaskBatch` /
:class:`~neuroplanner.world.rearrange_batch.StateBatch` / ``ActionBatch`` arrays for the grid
rearrangement.

Both are structural (``typing.Protocol``): a policy meets the contract by its shape and needs
no import of this module. What meets it: the trained planners (``online.planner.Planner``,
``online.rearrange.RearrangePlanner``), the experts (``world.expert.Expert``,
``world.rearrange_env.ExpertPolicy``), the replanners in ``baselines/``, NPI, and the
yardsticks of the harness. The two loops that drive them are :mod:`neuroplanner.world.harness`.

A policy may also take what the motion layer below reports as a keyword,
``act(obs, feedback=...)`` (a :class:`~neuroplanner.world.feedback.Feedback`, per arm for two
arms), and mask the choices it rules out; the harness shows it through a wrapper of the
contract's shape (``evaluation/panda_rearrange.py``'s ``_WithFeedback`` for one arm,
``world/twopandas/precheck.py``'s ``PreChecked`` for two, which also asks the env's pre-check).
"""

from __future__ import annotations

from typing import Protocol, TypeVar

import numpy as np

TaskT = TypeVar("TaskT", contravariant=True)
ObsT = TypeVar("ObsT", contravariant=True)
ActT = TypeVar("ActT", covariant=True)


class Policy(Protocol[TaskT, ObsT, ActT]):
    """One episode at a time: ``reset(task)``, then ``act(obs)`` once per decision."""

    @property
    def name(self) -> str:
        """The policy's name in tables."""
        ...

    def reset(self, task: TaskT) -> None:
        """Start an episode of ``task`` (the task is told here only, never again)."""
        ...

    def act(self, obs: ObsT) -> ActT:
        """The next action for the current observation of the episode begun by reset."""
        ...


class BatchPolicy(Protocol[TaskT, ObsT, ActT]):
    """Many episodes at once: ``reset_batch(tasks)``, then ``act_batch(obs, rows)``.

    ``TaskT`` is the batch of tasks (one episode per row), ``ObsT`` the batch of observations
    of the rows asked for and ``ActT`` their actions, in the order of ``rows``."""

    @property
    def name(self) -> str:
        """The policy's name in tables."""
        ...

    def reset_batch(self, tasks: TaskT) -> None:
        """Start one episode per row of ``tasks``."""
        ...

    def act_batch(self, obs: ObsT, rows: np.ndarray) -> ActT:
        """One action for each live episode ``rows[i]`` from its observation ``obs[i]``."""
        ...


def interventions(policy: object) -> int:
    """How often a safety shield changed the policy's choice since its last reset (0 for a
    policy without a shield)."""
    return int(getattr(policy, "interventions", 0))
