"""``neuroplanner rollout --world two-arms``: a two-arm policy and the expert on the same seeds,
through the one harness (:mod:`neuroplanner.world.harness`: one :class:`Condition` over
``neuroplanner/TwoArms-v0``, the scalar loop, :func:`summary` rows, one markdown table).

Episode ``i`` is seeded ``seed + i``, which fixes its task and its draw streams, so the policy
and the expert meet the same failures for as long as they act alike; ``makespan_over_expert``
compares their ticks on the episodes both solve.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

from neuroplanner.errors import NeuroplannerError
from neuroplanner.evaluation.rollout import wilson
from neuroplanner.evaluation.rollout_configs import TwoArmsRollout
from neuroplanner.world.harness import Condition, Record, markdown, run, summary
from neuroplanner.world.twoarms import ENV_ID, TwoArmDomain, TwoArmExpert
from neuroplanner.world.twopandas import ENV_ID as PANDAS_ID

COLUMNS: tuple[str, ...] = ("planner", "condition", "episodes", "success", "ci_low", "ci_high")
COLUMNS += ("steps", "makespan_over_expert", "failures", "disturbances", "inapplicable")
COLUMNS += ("arm_conflicts", "livelocks")


@dataclass
class TwoArmsReport:
    """The rows of one condition (the policy's, then the expert's) and the files written."""

    rows: list[dict[str, Any]]
    written: list[str] = field(default_factory=list)

    def to_json(self) -> str:
        return json.dumps({"rows": self.rows}, indent=2)

    def text(self) -> str:
        return markdown(self.rows, COLUMNS).rstrip("\n")


def condition(cfg: TwoArmsRollout, world: str = ENV_ID) -> Condition:
    """The harness's condition of ``cfg``: the registered id (``TwoArms-v0``, or
    ``TwoPandas-v0`` for the two Pandas), the env's keywords, the seeds."""
    kwargs: dict[str, Any] = {"cubes": cfg.cubes, "grid": cfg.grid, "split": cfg.split}
    kwargs.update(p=cfg.p, q=cfg.disturb)
    if cfg.budget is not None:
        kwargs["max_steps"] = cfg.budget
    if cfg.episodes < 1:
        raise NeuroplannerError(f"--episodes must be at least 1, got {cfg.episodes}")
    if cfg.seed < 0:
        raise NeuroplannerError(f"--seed must be at least 0, got {cfg.seed}")
    return Condition(world, kwargs, tuple(range(cfg.seed, cfg.seed + cfg.episodes)))


def twoarms_rollout(model: str, cfg: TwoArmsRollout, world: str = ENV_ID) -> TwoArmsReport:
    """``model`` (a two-arm model, a bare name, or ``expert``) and the expert on ``cfg``, in
    ``world`` (a registered two-arm world id)."""
    from neuroplanner.online.loader import load_policy
    from neuroplanner.training.checkpoint import family

    cond = condition(cfg, world)
    domain = TwoArmDomain(cfg.grid, cfg.split)
    expert = _run(cond, TwoArmExpert(domain))
    if model == "expert":
        return TwoArmsReport([row("expert", cond, expert, expert)])
    if family(model) != "two-arms":
        raise NeuroplannerError(
            f"{model} is no two-arm model: the two-arms world takes one from "
            "`neuroplanner train --task two-arms`, or 'expert'"
        )
    recs = _run(cond, load_policy(model, domain=domain))
    return TwoArmsReport([row("learned", cond, recs, expert), row("expert", cond, expert, expert)])


def _run(cond: Condition, policy: Any) -> list[Record]:
    """The harness's run; on the two Pandas the policy's joint actions are pre-checked by the
    motion layer first (``world/twopandas/precheck.py``: no command it refuses is sent)."""
    if cond.world == PANDAS_ID:
        from neuroplanner.world.twopandas.precheck import PreChecked, checked_view

        return run(cond, PreChecked(policy), view=checked_view)
    return run(cond, policy)


def row(planner: str, cond: Condition, recs: list[Record], expert: list[Record]) -> dict:
    """One table row: the harness's summary, the success's 95 % Wilson interval, the ticks over
    the expert's on the episodes both solve."""
    out = summary(recs, planner=planner, condition=cond.label)
    lo, hi = wilson(sum(r.success for r in recs), len(recs))
    both = [(r, e) for r, e in zip(recs, expert, strict=True) if r.success and e.success]
    ticks = sum(e.steps for _, e in both)
    over = round(sum(r.steps for r, _ in both) / ticks, 4) if ticks else None
    return {**out, "ci_low": round(lo, 2), "ci_high": round(hi, 2), "makespan_over_expert": over}
