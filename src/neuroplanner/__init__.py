"""neuroplanner: learned online task planning of robot manipulation primitives."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from gymnasium.envs.registration import register, registry

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import Action, Domain, FailureModel, State, Task, swap_task

if TYPE_CHECKING:
    from neuroplanner.online.planner import Planner

__version__ = "0.6.0"
ENV_ID = "neuroplanner/CubeSwap-v0"

# The swap's step budget is its default ``max_steps``; the rearrangement's, ``20 N + 100``,
# depends on the ``cubes`` kwarg, so the env truncates itself (``world.wrappers.rl_ready`` puts
# that budget in ``spec.max_episode_steps``).
if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="neuroplanner.world.env:CubeSwap", max_episode_steps=1000)
if "neuroplanner/Rearrange-v0" not in registry:
    register(
        id="neuroplanner/Rearrange-v0", entry_point="neuroplanner.world.rearrange_env:RearrangeEnv"
    )
if "neuroplanner/RearrangeVector-v0" not in registry:  # the grid, as arrays over episodes
    register(
        id="neuroplanner/RearrangeVector-v0",
        vector_entry_point="neuroplanner.world.rearrange_vector:RearrangeVectorEnv",
    )
if "neuroplanner/Stack-v0" not in registry:
    register(id="neuroplanner/Stack-v0", entry_point="neuroplanner.world.stacking.env:StackEnv")
if "neuroplanner/PandaSwap-v0" not in registry:  # needs pybullet (neuroplanner[sim])
    register(id="neuroplanner/PandaSwap-v0", entry_point="neuroplanner.world.panda.env:PandaSwap")
if "neuroplanner/PandaRearrange-v0" not in registry:  # needs pybullet (neuroplanner[sim])
    register(
        id="neuroplanner/PandaRearrange-v0",
        entry_point="neuroplanner.world.panda.rearrange_env:PandaRearrange",
    )
if "neuroplanner/PandaStack-v0" not in registry:  # needs pybullet (neuroplanner[sim])
    register(
        id="neuroplanner/PandaStack-v0", entry_point="neuroplanner.world.panda.towers:PandaStack"
    )

if "neuroplanner/TwoArms-v0" not in registry:  # cap at the N = 64 budget; each env: 20 N + 100
    register(
        id="neuroplanner/TwoArms-v0",
        entry_point="neuroplanner.world.twoarms.env:TwoArmsEnv",
        max_episode_steps=1380,
    )
if "neuroplanner/TwoPandas-v0" not in registry:  # needs pybullet (neuroplanner[sim])
    register(
        id="neuroplanner/TwoPandas-v0",
        entry_point="neuroplanner.world.twopandas.env:TwoPandas",
        max_episode_steps=1380,
    )


def load_planner(path: str | Path, shield: bool = True, batch: int = 1) -> Planner:
    """Load a trained planner from a run directory or checkpoint (see ``online/planner.py``;
    imported on first use, so ``import neuroplanner`` does not load torch)."""
    from neuroplanner.online.planner import load_planner as _load

    return _load(path, shield=shield, batch=batch)


__all__ = [
    "ENV_ID",
    "Action",
    "Domain",
    "FailureModel",
    "NeuroplannerError",
    "State",
    "Task",
    "load_planner",
    "swap_task",
]
