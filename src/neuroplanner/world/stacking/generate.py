"""Random legal stacking states and tasks for training and tests (numpy ``Generator`` draws).

Not the IPC generator (that one is :mod:`neuroplanner.world.stacking.ipc2023`, which makes
Python ``random`` draws to regenerate the published tasks): here every draw flows from a
``numpy.random.Generator``, and the tower-break probability itself is drawn, so a training set
sees towers from one tall tower to all blocks on the table.
"""

from __future__ import annotations

import numpy as np

from neuroplanner.world.stacking.state import HELD, TABLE, StackState, StackTask, block_names


def random_state(
    n: int, rng: np.random.Generator, p_new: float | None = None, held: bool | None = None
) -> StackState:
    """A random legal state of ``n`` blocks: a random order cut into towers, each block
    starting a new tower with probability ``p_new`` (drawn in [0, 0.6] if ``None``); one block
    held with probability 0.2 when ``held`` is ``None``."""
    if n < 1:
        raise ValueError("a state needs at least one block")
    p = float(rng.uniform(0.0, 0.6)) if p_new is None else p_new
    order = rng.permutation(n)
    hold = bool(rng.random() < 0.2) if held is None else held
    below = [TABLE] * n
    start = 0
    if hold:
        below[int(order[0])] = HELD
        start = 1
    prev = -1
    for k in range(start, n):
        i = int(order[k])
        if prev < 0 or rng.random() < p:
            below[i] = TABLE
        else:
            below[i] = prev
        prev = i
    return StackState(tuple(below))


def random_task(
    n: int,
    rng: np.random.Generator,
    p_new: float | None = None,
    partial: float = 0.0,
    held: bool | None = None,
) -> StackTask:
    """A random task: a random start (maybe with a held block) and a random goal arrangement;
    with ``partial`` > 0, each block's goal relation is dropped with that probability (a
    partial goal: only some ``on`` / ``ontable`` atoms)."""
    init = random_state(n, rng, p_new, held)
    g = random_state(n, rng, p_new, held=False)
    goal: list[int | None] = list(g.below)
    if partial > 0:
        for i in range(n):
            if rng.random() < partial:
                goal[i] = None
    return StackTask(block_names(n), init, tuple(goal))
