"""A two-arm policy that asks the motion layer before it sends a joint action.

The two-Panda env's ``info["feedback"]`` (per arm, a
:class:`~neuroplanner.world.feedback.Feedback`, as the one-arm Panda world's) names the grasps
and the cells that fail IK or the hand's clearance now; it does not check a primitive's whole
path or the two arms' motions against each other, the checks the env may still refuse a command
by. :class:`PreChecked` closes that gap the way the one-arm planners use their feedback: the
policy decides with the feedback (``act(obs, feedback=...)``), the joint action is put to the
env's own check (:meth:`TwoPandas.precheck <neuroplanner.world.twopandas.env.TwoPandas.precheck>`,
the same plans the step then runs), and a primitive it would refuse is added to that arm's
feedback (its cube or its cell) and the policy decides again: the arm takes its next best
choice, or waits. The masks hold for one decision only (the next state is checked afresh), so
nothing stays masked once the world has changed. With a ``fallback`` (the expert, say), a tick in
which the masked policy would only wait with both arms is decided by the fallback under the
same masks and the same check (``fallbacks`` counts them): a blocked grasp that no other choice
of the policy's works around (the cube in the way moved first). Driven by
:func:`neuroplanner.world.harness.run_episode` with ``view=checked_view``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

from neuroplanner.world.feedback import Feedback
from neuroplanner.world.twoarms.rules import WAIT, ArmAction, JointAction, Op

Check = Callable[[JointAction], Sequence[str | None]]  # per arm: why it would be refused


def checked_view(env: Any, obs: Any, info: dict[str, Any]) -> tuple[Any, Any, Check]:
    """What a :class:`PreChecked` policy is shown: the observation, the env's per-arm
    feedback (``None`` if the env computes none) and the env's pre-check."""
    return obs, info.get("feedback"), env.unwrapped.precheck


def refused(fb: Feedback | None, action: ArmAction) -> Feedback:
    """``fb`` with ``action`` ruled out (its cube, or its cell)."""
    fb = fb or Feedback()
    if action.kind is Op.PICK:
        assert action.cube is not None
        return replace(fb, cubes=fb.cubes | {action.cube})
    assert action.kind is Op.PLACE and action.target is not None
    cell = (int(action.target[0]), int(action.target[1]))
    return replace(fb, cells=fb.cells | {cell})


@dataclass
class PreChecked:
    """``policy`` (``act(obs, feedback=...)`` with per-arm feedback) whose joint actions are
    pre-checked; ``masked`` counts the primitives the check ruled out since ``reset``,
    ``fallbacks`` the ticks the ``fallback`` policy decided."""

    policy: Any
    fallback: Any = None
    rounds: int = 64  # decisions per tick at most; then the arms still refused wait
    masked: int = 0
    fallbacks: int = 0

    @property
    def name(self) -> str:
        return str(self.policy.name)

    def reset(self, task: Any) -> None:
        self.policy.reset(task)
        if self.fallback is not None:
            self.fallback.reset(task)
        self.masked = self.fallbacks = 0

    def act(self, shown: tuple[Any, Any, Check]) -> JointAction:
        obs, given, check = shown
        fb: list[Feedback | None] = list(given) if given is not None else [None, None]
        joint = self._checked(self.policy, obs, fb, check)
        if joint == (WAIT, WAIT) and self.fallback is not None and any(fb):
            other = self._checked(self.fallback, obs, fb, check)
            if other != (WAIT, WAIT):
                self.fallbacks += 1
                return other
        return joint

    def _checked(
        self, policy: Any, obs: Any, fb: list[Feedback | None], check: Check
    ) -> JointAction:
        """``policy``'s joint action, re-decided with each refused primitive masked in ``fb``
        (updated in place) until the check refuses none."""
        for _ in range(self.rounds):
            joint: JointAction = policy.act(obs, feedback=fb)
            why = check(joint)
            if all(w is None for w in why):
                return joint
            for arm, w in enumerate(why):
                if w is not None:
                    fb[arm] = refused(fb[arm], joint[arm])
                    self.masked += 1
        return (WAIT, WAIT)


__all__ = ["PreChecked", "checked_view", "refused"]
