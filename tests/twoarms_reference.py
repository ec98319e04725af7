"""The two-arm option bits as plain loops: the reference that ``world/twoarms/features.py``'s
array version must match bit for bit (``tests/test_twoarms_fast.py``). This is that module's
``options`` as it stood before it was vectorised, unchanged but for its name."""

from __future__ import annotations

import numpy as np

from neuroplanner.world.domain import Pos, State, Task
from neuroplanner.world.rearrange import chain_head, structure
from neuroplanner.world.twoarms.features import (
    GLOBAL_BITS,
    N_FEATURES,
    PICK_BITS,
    PLACE_BITS,
    Options,
)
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


def reference_options(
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
