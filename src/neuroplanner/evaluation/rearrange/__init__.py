"""Closed-loop evaluation of rearrangement planners, in one folder of one purpose a module:

- ``policies``: the harness's batched policies (expert, per-row planners, learned planners);
- ``loop``: the condition (the harness's, checked), the harness's vector loop over
  :class:`~neuroplanner.world.rearrange_vector.RearrangeVectorEnv` and its record;
- ``table``: conditions x planners and their markdown;
- ``scan``: the Done scan, batch-1 latency and the sweep plot;
- ``entry``: what ``neuroplanner rollout`` calls.

The batch types (``world/rearrange_batch.py``), the batched expert and applicability
(``world/rearrange_batch_expert.py``) and the vector world with its draws
(``world/rearrange_vector.py``) live in ``world/``, the first stage. Every name is importable
from here (``from neuroplanner.evaluation import rearrange as R``).
"""

from neuroplanner.evaluation.rearrange.entry import (
    harness_policy,
    rollout,
    sweep_cubes,
)
from neuroplanner.evaluation.rearrange.loop import (
    Episodes,
    check_condition,
    condition_name,
    condition_row,
    grid_condition,
    run_condition,
    run_tasks,
    summarize,
)
from neuroplanner.evaluation.rearrange.policies import (
    ExpertPolicy,
    GreedyPolicy,
    PlannerPolicy,
    RearrangePolicy,
    RowPolicy,
    StepPolicy,
)
from neuroplanner.evaluation.rearrange.scan import (
    SCAN_SIZES,
    SWEEP_GRID,
    decision_latency,
    done_scan,
    latency_sweep,
    random_states,
    random_tasks,
    scan_markdown,
    sweep_plot,
    trajectory_states,
)
from neuroplanner.evaluation.rearrange.table import (
    SEEN,
    TABLE_P,
    TABLE_Q,
    UNSEEN,
    Entry,
    build_table,
    table_compact,
    table_conditions,
    table_markdown,
)
from neuroplanner.world.rearrange import random_task, step_budget
from neuroplanner.world.rearrange_batch import (
    EVAL_SEED,
    PICK,
    PLACE,
    STOP,
    ActionBatch,
    StateBatch,
    TaskBatch,
    cell_pos,
    make_tasks,
    occupancy,
    pos_cell,
    tasks_from,
)
from neuroplanner.world.rearrange_batch_expert import (
    BatchStructure,
    applicable,
    batch_optimal_cost,
    batch_structure,
    chain_heads,
    expert_batch,
    optimal_mask,
    structure_cost,
)
from neuroplanner.world.rearrange_vector import RearrangeVectorEnv, uniform

__all__ = [
    "applicable",
    "ActionBatch",
    "BatchStructure",
    "grid_condition",
    "EVAL_SEED",
    "Entry",
    "Episodes",
    "ExpertPolicy",
    "GreedyPolicy",
    "PICK",
    "PLACE",
    "PlannerPolicy",
    "RearrangePolicy",
    "RearrangeVectorEnv",
    "RowPolicy",
    "SCAN_SIZES",
    "SEEN",
    "STOP",
    "SWEEP_GRID",
    "StateBatch",
    "StepPolicy",
    "TABLE_P",
    "TABLE_Q",
    "TaskBatch",
    "UNSEEN",
    "batch_optimal_cost",
    "batch_structure",
    "build_table",
    "cell_pos",
    "chain_heads",
    "check_condition",
    "decision_latency",
    "done_scan",
    "expert_batch",
    "harness_policy",
    "latency_sweep",
    "make_tasks",
    "condition_name",
    "occupancy",
    "optimal_mask",
    "pos_cell",
    "random_states",
    "random_task",
    "random_tasks",
    "rollout",
    "condition_row",
    "run_condition",
    "run_tasks",
    "scan_markdown",
    "step_budget",
    "structure_cost",
    "summarize",
    "sweep_cubes",
    "sweep_plot",
    "table_compact",
    "table_conditions",
    "table_markdown",
    "tasks_from",
    "trajectory_states",
    "uniform",
]
