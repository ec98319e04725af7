"""Two arms on one table, the abstract twin (issue 20): rules, the expert, the Gymnasium env.

The grid rearrangement of ``world/rearrange.py`` with a left and a right gripper, each reaching
part of the columns; see ``docs/two-arms.md``. No torch here.
"""

from neuroplanner.world.twoarms.env import (
    ENV_ID,
    TwoArmExpert,
    TwoArmsEnv,
    observation,
    state_of,
    to_joint,
)
from neuroplanner.world.twoarms.expert import expert_joint, makespan_lower_bound
from neuroplanner.world.twoarms.rules import (
    LEFT,
    RIGHT,
    WAIT,
    ArmAction,
    JointAction,
    Op,
    TwoArmDomain,
    TwoArmState,
    arm_pick,
    arm_place,
    check_state,
    conflict,
    initial_state,
    random_state,
    solved,
)

__all__ = [
    "ENV_ID",
    "LEFT",
    "RIGHT",
    "WAIT",
    "ArmAction",
    "JointAction",
    "Op",
    "TwoArmDomain",
    "TwoArmExpert",
    "TwoArmState",
    "TwoArmsEnv",
    "arm_pick",
    "arm_place",
    "check_state",
    "conflict",
    "expert_joint",
    "initial_state",
    "makespan_lower_bound",
    "observation",
    "random_state",
    "solved",
    "state_of",
    "to_joint",
]
