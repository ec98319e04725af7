"""``TwoArmNet``: one shared scorer over an arm's options (the two-arm policy, issue 20).

Each option (Wait, Pick a cube, Place on a cell) arrives as a row of relation bits
(``world/twoarms/features.py``); a small MLP maps each row to one logit and the arm's decision
is the argmax over however many options it has (ties: the first). Nothing is sized by N, the
grid or the split. Trained by imitation: the label is the set of options whose bits equal the
expert's choice, and the loss is ``-log`` of their total probability.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn
from torch.nn import functional as F

from neuroplanner.world.domain import Task
from neuroplanner.world.twoarms.features import N_FEATURES, decision_order, options
from neuroplanner.world.twoarms.rules import (
    LEFT,
    RIGHT,
    ArmAction,
    ArmFeedback,
    JointAction,
    TwoArmDomain,
    TwoArmState,
    arm_feedback,
    masked,
)


@dataclass(frozen=True)
class TwoArmNetConfig:
    """The scorer's shape."""

    hidden: int = 64  # width of both hidden layers
    features: int = N_FEATURES  # bits per option (fixed by the feature set)

    def to_dict(self) -> dict:
        return asdict(self)


class TwoArmNet(nn.Module):
    def __init__(self, cfg: TwoArmNetConfig | None = None) -> None:
        super().__init__()
        self.cfg = cfg or TwoArmNetConfig()
        h = self.cfg.hidden
        self.score = nn.Sequential(
            nn.Linear(self.cfg.features, h), nn.ReLU(), nn.Linear(h, h), nn.ReLU(), nn.Linear(h, 1)
        )

    def forward(
        self, x: torch.Tensor, mask: torch.Tensor, label: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """``x`` (B, M, F) option bits, ``mask`` (B, M) real options, ``label`` (B, M) the
        acceptable ones -> (logits (B, M), loss or None)."""
        logits = self.score(x).squeeze(-1)  # (B, M)
        logits = logits.masked_fill(~mask, float("-inf"))
        if label is None:
            return logits, None
        logp = torch.log_softmax(logits, dim=-1)
        good = torch.logsumexp(logp.masked_fill(~label, float("-inf")), dim=-1)  # (B,)
        return logits, -good.mean()


@torch.no_grad()
def decide_joint(
    net: TwoArmNet,
    dom: TwoArmDomain,
    task: Task,
    state: TwoArmState,
    feedback: ArmFeedback | None = None,
) -> JointAction:
    """Both arms' decisions, in turn (``decision_order``), the second seeing the first's.
    ``feedback`` (per arm, the layer below's :class:`~neuroplanner.world.feedback.Feedback`):
    the options it rules out are masked below every other (Wait never is), as the one-arm
    planner masks its outputs; ``None`` decides exactly as before."""
    chosen: dict[int, ArmAction] = {}
    first: ArmAction | None = None
    for arm in decision_order(state):
        opts = options(dom, task, state, arm, first)
        fb = arm_feedback(feedback, arm)
        allowed = [not masked(fb, a) for a in opts.actions]
        if sum(allowed) == 1:
            chosen[arm] = opts.actions[allowed.index(True)]
        else:
            logits = scores(net, torch.from_numpy(opts.features)[None])
            if not all(allowed):  # the options the feedback rules out, below every other
                logits = logits.masked_fill(~torch.tensor([allowed]), float("-inf"))
            chosen[arm] = opts.actions[int(torch.argmax(logits[0]))]
        first = chosen[arm]
    return (chosen[LEFT], chosen[RIGHT])


def scores(net: TwoArmNet, x: torch.Tensor) -> torch.Tensor:
    """``net(x, all-true mask)``'s logits (B, M), by the same tensor ops on the same shapes
    (so the same bits: ``tests/test_twoarms_fast.py``) without the module calls' overhead.
    One forward per option set: stacking several sets into one forward changes the rounding
    of a row's logit with its place in the matrix, and the argmax among options whose bits
    are equal then picks another of them."""
    first, second, third = (m for m in net.score if isinstance(m, nn.Linear))
    h = torch.relu(F.linear(x, first.weight, first.bias))
    h = torch.relu(F.linear(h, second.weight, second.bias))
    return F.linear(h, third.weight, third.bias).squeeze(-1)
