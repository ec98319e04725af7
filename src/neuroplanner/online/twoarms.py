"""The learned two-arm policy through the one contract: ``name``, ``reset(task)``, ``act(obs)``.

It keeps the task from ``reset`` (goals and buffer, which the environment shows at reset only)
and the table's geometry (grid and split, the arms' reach), and decides each tick's joint
action with the trained scorer (``networks/twoarms.py``): the arms in turn, the second seeing
the first's choice, so it never sends two picks of one cube or two places on one cell.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.twoarms import TwoArmNet, decide_joint
from neuroplanner.training.twoarms import load
from neuroplanner.world.domain import Task
from neuroplanner.world.twoarms.env import state_of
from neuroplanner.world.twoarms.rules import ArmFeedback, JointAction, TwoArmDomain


@dataclass
class TwoArmsPlanner:
    """A trained two-arm scorer as a policy on ``domain`` (any grid and split)."""

    net: TwoArmNet
    domain: TwoArmDomain
    task: Task | None = None

    @property
    def name(self) -> str:
        return "learned"

    def reset(self, task: Task) -> None:
        self.task = task

    def act(self, obs: Any, feedback: ArmFeedback | None = None) -> JointAction:
        """The joint action for ``obs``; ``feedback`` (per arm, e.g. a two-Panda env's
        ``info["feedback"]`` or a pre-check's refusals) masks the options it rules out."""
        if self.task is None:
            raise NeuroplannerError("call reset(task) before act(obs)")
        state = state_of(obs)
        if len(state.positions) != self.task.n_cubes:
            raise NeuroplannerError(
                f"the observation has {len(state.positions)} cubes, the task {self.task.n_cubes}"
            )
        return decide_joint(self.net, self.domain, self.task, state, feedback)


def load_twoarms_planner(path: Path | str, domain: TwoArmDomain | None = None) -> TwoArmsPlanner:
    """The policy saved by ``neuroplanner train --task two-arms --out PATH``, on ``domain``
    (any grid and split; by default the 10x10 table split at 0.6)."""
    torch.set_num_threads(1)
    net, _ = load(path)
    return TwoArmsPlanner(net, domain if domain is not None else TwoArmDomain())
