"""Two-arm baselines through the policy contract (``name``, ``reset(task)``, ``act(obs)``).

- ``one-arm-at-a-time``: the expert's choices with only one arm acting per tick (no
  concurrency): the yardstick for the parallel speed-up.
- ``nearest-arm``: every cube belongs to the arm on whose side of the table it stands, which
  carries it to its goal or hands it over, whatever the goal's side.
- ``cpsat-replan``: the CP-SAT optimum (``baselines/twoarms_cpsat.py``) solved from the state
  it sees, its first joint action executed. Where the state is the one its last plan predicted
  (no failure or disturbance came between) it continues that plan rather than solving again: a
  suffix of an optimal plan is optimal from where it starts, so this is the same policy, only
  cheaper.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from neuroplanner.baselines.twoarms_cpsat import optimal_makespan
from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import Task
from neuroplanner.world.twoarms.env import TwoArmExpert, state_of
from neuroplanner.world.twoarms.rules import JointAction, TwoArmDomain, TwoArmState


def one_arm_at_a_time(domain: TwoArmDomain) -> TwoArmExpert:
    return TwoArmExpert(domain, concurrent=False, label="one-arm-at-a-time")


def nearest_arm(domain: TwoArmDomain) -> TwoArmExpert:
    return TwoArmExpert(domain, assign="nearest", label="nearest-arm")


@dataclass
class CpSatReplanner:
    """Replan with CP-SAT from every state that its last plan did not predict."""

    domain: TwoArmDomain
    time_limit: float = 30.0
    task: Task | None = None
    plan: list[JointAction] = field(default_factory=list)
    expected: TwoArmState | None = None
    solves: int = 0
    seconds: list[float] = field(default_factory=list)  # wall time of each solve
    timed_out: int = 0  # solves that ran out of time (the expert's plan was used)

    @property
    def name(self) -> str:
        return "cpsat-replan"

    def reset(self, task: Task) -> None:
        self.task, self.plan, self.expected = task, [], None

    def act(self, obs: Any) -> JointAction:
        if self.task is None:
            raise NeuroplannerError("call reset(task) before act(obs)")
        state = state_of(obs)
        if state != self.expected or not self.plan:
            t0 = time.perf_counter()
            opt = optimal_makespan(self.domain, self.task, state, time_limit=self.time_limit)
            self.seconds.append(time.perf_counter() - t0)
            self.solves += 1
            self.timed_out += not opt.optimal
            self.plan = list(opt.plan)
        if not self.plan:
            raise NeuroplannerError("the table is already solved: nothing to plan")
        joint = self.plan.pop(0)
        self.expected = self.domain.successor(state, joint)
        return joint


BASELINES = {
    "one-arm-at-a-time": one_arm_at_a_time,
    "nearest-arm": nearest_arm,
    "cpsat-replan": CpSatReplanner,
}
