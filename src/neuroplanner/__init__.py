"""neuroplanner: learned online task planning of robot manipulation primitives."""

from gymnasium.envs.registration import register, registry

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import Action, Domain, FailureModel, State, Task, swap_task

__version__ = "0.1.0"
ENV_ID = "neuroplanner/CubeSwap-v0"

if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="neuroplanner.world.env:CubeSwap")
if "neuroplanner/PandaSwap-v0" not in registry:  # needs pybullet (neuroplanner[sim])
    register(id="neuroplanner/PandaSwap-v0", entry_point="neuroplanner.world.panda.env:PandaSwap")


def load_planner(path, **kwargs):  # noqa: ANN001, ANN201 - thin re-export, typed in planner.py
    """Load a trained planner from a run directory or checkpoint (see ``planner.py``)."""
    from neuroplanner.online.planner import load_planner as _load

    return _load(path, **kwargs)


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
