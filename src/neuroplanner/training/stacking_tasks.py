"""The stacking recipe's task makers and the thesis's failures without an env: the tall goal
towers it trains on, the four-state tower probe the benches read, and ``step_with_failures``
(the same draws as ``StackEnv(idle_disturbance=True)`` from one stream, for the benches and
tests that step states without an env; ``tests/test_stacking_env.py`` holds the two equal)."""

from __future__ import annotations

import numpy as np

from neuroplanner.world.stacking.state import (
    HELD,
    TABLE,
    Op,
    StackAction,
    StackState,
    StackTask,
    apply,
    block_names,
)


def step_with_failures(
    s: StackState, a: StackAction, p: float, q: float, rng: np.random.Generator
) -> StackState:
    """The thesis's failures, for training and benches where no env runs: a pick fails with
    ``p`` (the block stays), a put or stack fails with ``p`` (the block falls onto the table);
    then with ``q`` a clear block (not the held one) moves onto the table or another clear
    block."""
    if a.op == Op.DONE:
        return s
    lift = a.op in (Op.PICKUP, Op.UNSTACK)
    fail = rng.random() < p
    nxt = apply(s, a) if not fail else s if lift else apply(s, StackAction(Op.PUTDOWN, a.block))
    if q > 0 and rng.random() < q:
        tops = [i for i in nxt.tops() if nxt.below[i] != HELD]
        if tops:
            x = tops[int(rng.integers(len(tops)))]
            dests = [TABLE] + [y for y in tops if y != x]
            d = dests[int(rng.integers(len(dests)))]
            below = list(nxt.below)
            below[x] = d
            nxt = StackState(tuple(below))
    return nxt


def tower_task(n: int, rng: np.random.Generator) -> StackTask:
    """One goal tower of ``n`` blocks in a random order; the start is that tower with its top
    0-3 blocks on the table, and with two adjacent blocks swapped (p 0.5) or inverted (p 0.15)."""
    order = [int(i) for i in rng.permutation(n)]
    goal = [TABLE] * n
    for k in range(1, n):
        goal[order[k]] = order[k - 1]
    loose = int(rng.integers(0, min(3, n - 1) + 1))
    tower = order[: n - loose]
    u = rng.random()
    if u < 0.5 and len(tower) >= 2:
        j = int(rng.integers(0, len(tower) - 1))
        tower[j], tower[j + 1] = tower[j + 1], tower[j]
    elif u < 0.65:
        tower = tower[::-1]
    init = StackState.from_towers(n, [tower, *([b] for b in order[n - loose :])])
    return StackTask(block_names(n), init, tuple(goal))


def tower_probe(n: int) -> dict[str, tuple[StackTask, str]]:
    """Four states of one tower of ``n`` blocks, and the right decision in each (the expert's):
    under a goal that is the tower with one more block ``z`` on top, the tower standing right
    (``pickup z``) and with its two bottom blocks swapped (every block misplaced: unstack the
    top); under the tower's own goal, right (done) and swapped (unstack the top). The states
    of each pair differ only ``n`` blocks down from where the decision is made."""
    z = n
    names = block_names(n + 1)
    tower = list(range(n))
    swapped = [1, 0, *range(2, n)]
    goal_z = tuple([TABLE, *range(n - 1)] + [n - 1])
    ok = StackState.from_towers(n + 1, [tower, [z]])
    bad = StackState.from_towers(n + 1, [swapped, [z]])
    alone = tuple([TABLE, *range(n - 1)])
    return {
        "ok": (StackTask(names, ok, goal_z), f"pickup {z}"),
        "swapped": (StackTask(names, bad, goal_z), f"unstack {n - 1}"),
        "alone-ok": (StackTask(names[:n], StackState.from_towers(n, [tower]), alone), "done"),
        "alone-swapped": (
            StackTask(names[:n], StackState.from_towers(n, [swapped]), alone),
            f"unstack {n - 1}",
        ),
    }
