"""Object-centric options for one arm's decision, as relation bits (no torch).

The learned two-arm policy (``networks/twoarms.py``) scores, for one arm, every option it has:
Wait, Pick of each cube it reaches (hand empty), or Place on each free cell it reaches
(holding). Each option is described only by relations — between the cube or cell, the goals,
the two arms' reach and what the other arm does this tick — so nothing is sized by N, the grid
or the split: one vector of bits per option, however many options there are.

The arms decide in turn (empty hands first, then holding, left before right); the second sees
the first's choice (``other``). Relations that need a chain of goals (is this cube in a
cycle, whose chain head's goal is this cell) the policy derives itself from the task it was
given at reset; the environment's observation carries only positions and hands.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from neuroplanner.world.domain import Pos, State, Task
from neuroplanner.world.rearrange import chain_head, structure
from neuroplanner.world.twoarms.rules import (
    LEFT,
    RIGHT,
    WAIT,
    ArmAction,
    Op,
    TwoArmDomain,
    TwoArmState,
    arm_pick,
    arm_place,
)

PICK_BITS = (
    "on_goal",
    "i_reach_goal",
    "other_reaches_cube",
    "other_reaches_goal",
    "cube_in_band",
    "goal_free",
    "goal_emptied_by_other",
    "goal_targeted_by_other",
    "blocks_a_goal",
    "in_cycle",
)
PLACE_BITS = (
    "is_goal_of_held",
    "is_buffer",
    "is_other_goal",
    "in_band",
    "i_reach_goal_of_held",
    "goal_of_held_free",
    "goal_of_held_emptied_by_other",
    "is_chain_head_goal",
    "other_reaches_cell",
    "other_reaches_goal_of_held",
)
WAIT_BITS = (
    "hand_empty",
    "other_waits",
    "other_picks",
    "other_places",
    "other_holding",
    "band_cell_free",
    "band_cell_emptied_by_other",
    "other_holds_a_handover",
)
GLOBAL_BITS = ("g_hand_empty", "g_band_cell_free", "g_other_holding", "g_handover_waits")
N_FEATURES = 3 + len(PICK_BITS) + len(PLACE_BITS) + len(WAIT_BITS) + len(GLOBAL_BITS)


@dataclass(frozen=True)
class Options:
    """One arm's options and their feature rows (M, N_FEATURES), Wait first."""

    actions: tuple[ArmAction, ...]
    features: np.ndarray


def decision_order(state: TwoArmState) -> tuple[int, int]:
    """Empty hands decide first (left before right), then holding hands."""
    return tuple(sorted((LEFT, RIGHT), key=lambda a: (state.held[a] is not None, a)))  # type: ignore[return-value]


def options(
    dom: TwoArmDomain, task: Task, state: TwoArmState, arm: int, other: ArmAction | None
) -> Options:
    """Every option of ``arm`` (none that would conflict with ``other``) and its bits."""
    occ = {(p[0], p[1]): i for i, p in enumerate(state.positions) if p is not None}
    goals = {(g[0], g[1]): i for i, g in enumerate(task.goal)}
    view = State(state.positions, None)
    s = structure(dom.table, task, view)
    cyclic = set(s.in_cycles)
    other_arm = 1 - arm
    o = other or WAIT
    emptied = {state.positions[o.cube] for o in [o] if o.kind is Op.PICK and o.cube is not None}
    emptied_cells = {(p[0], p[1]) for p in emptied if p is not None}
    targeted = {o.target} if o.kind is Op.PLACE and o.target is not None else set()
    band = list(dom.band_cells())
    band_free = any(c not in occ and c not in targeted for c in band)
    band_emptied = any(c in emptied_cells for c in band)
    held_other = state.held[other_arm]
    other_handover = held_other is not None and not dom.reaches(other_arm, task.goal[held_other])
    handover_waits = other_handover or any(
        p is not None
        and not any(dom.reaches(a, p) and dom.reaches(a, task.goal[i]) for a in (LEFT, RIGHT))
        for i, p in enumerate(state.positions)
    )
    glob = [state.held[arm] is None, band_free, held_other is not None, handover_waits]

    def row(kind: int, bits: list[bool], offset: int) -> np.ndarray:
        r = np.zeros(N_FEATURES, np.float32)
        r[kind] = 1.0
        r[3 + offset : 3 + offset + len(bits)] = bits
        r[-len(GLOBAL_BITS) :] = glob
        return r

    off_place = len(PICK_BITS)
    off_wait = off_place + len(PLACE_BITS)
    wait_bits = [
        state.held[arm] is None,
        o.kind is Op.WAIT,
        o.kind is Op.PICK,
        o.kind is Op.PLACE,
        held_other is not None,
        band_free,
        band_emptied,
        other_handover,
    ]
    acts: list[ArmAction] = [WAIT]
    rows = [row(0, wait_bits, off_wait)]
    h = state.held[arm]
    if h is None:
        for c, p in enumerate(state.positions):
            if p is None or not dom.reaches(arm, p) or (o.kind is Op.PICK and o.cube == c):
                continue
            g = (task.goal[c][0], task.goal[c][1])
            here = (p[0], p[1])
            j = occ.get(g)
            bits = [
                here == g,
                dom.reaches(arm, g),
                dom.reaches(other_arm, p),
                dom.reaches(other_arm, g),
                dom.in_band(p),
                j is None or j == c,
                g in emptied_cells,
                g in targeted,
                here in goals and goals[here] != c,
                c in cyclic,
            ]
            acts.append(arm_pick(c))
            rows.append(row(1, bits, 0))
    else:
        g = (task.goal[h][0], task.goal[h][1])
        head = chain_head(dom.table, task, view, h)
        head_goal: Pos | None = None
        if head is not None:
            head_goal = (task.goal[head][0], task.goal[head][1])
        buf = (task.temp[0], task.temp[1])
        for cell in dom.cells():
            if cell in occ or cell in targeted or not dom.reaches(arm, cell):
                continue
            bits = [
                cell == g,
                cell == buf,
                cell in goals and goals[cell] != h,
                dom.in_band(cell),
                dom.reaches(arm, g),
                g not in occ,
                g in emptied_cells,
                cell == head_goal,
                dom.reaches(other_arm, cell),
                dom.reaches(other_arm, g),
            ]
            acts.append(arm_place(*cell))
            rows.append(row(2, bits, off_place))
    return Options(tuple(acts), np.stack(rows))


def equivalent(opts: Options, chosen: ArmAction) -> np.ndarray:
    """A mask of the options whose bits equal the chosen option's (the label set: the policy
    cannot tell them apart, and any of them is as good)."""
    k = opts.actions.index(chosen)
    return np.all(opts.features == opts.features[k], axis=1)
