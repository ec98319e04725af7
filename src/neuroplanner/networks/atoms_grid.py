"""The grid rearrangement as ground atoms, for the generic atoms encoder (``networks/atoms.py``).

Objects: the N cubes and every cell of the G x G grid (``cube{i}``, then ``cell{x}_{y}``; cell
``x * G + y`` is object ``N + x * G + y``). The vocabulary, a STRIPS reading of the world's rules
(``world/domain.py``: a cell holds one cube, Pick needs an empty hand, Place a free cell):

- state: ``at(cube, cell)``, ``holding(cube)``, ``free(cell)``, ``handempty``, and the types as
  unary atoms ``cube(x)``, ``cell(x)`` (as a typed PDDL domain compiles its types);
- goal: ``at(cube, cell)`` for every cube, and ``handempty`` (the success test wants the hand
  empty); the encoder splits each into achieved and not achieved (``g+:at``, ``g-:at``);
- schemas: ``pick(cube)``, ``place(cell)``; ``done`` is the encoder's own output.

Why cells and not coordinates: the world's one relation between places is *same cell* (the
relational design compares positions only for equality, ``networks/relational.py``), and a cell
object carries it exactly: a cube stands on another's goal when both atoms name one cell. No
adjacency is given: no rule of the flat grid depends on it (a cube parks on any free cell that
closes no cycle), and the buffer is left out too: it is a free cell that no goal names, which is
what the atoms already say of every parking cell.

Depth. Every binary relation here goes from a cube to a cell, so the longest chain ``L`` of
:func:`~neuroplanner.networks.atoms.longest_chain` is 1 and ``rounds = 1 + extra_rounds`` at
every N: the expert's rule (pick a cube whose goal cell is free, else any misplaced cube; place
on the goal if free, else on a free cell no goal names) is two hops (cube -> goal cell -> the cube
on it) plus the readout's max-pool. What the rounds do not carry is the blocker chain itself
(cube -> its goal cell -> the cube on it -> that cube's goal cell ...), which alternates two
relations and so is no chain of one relation: a held cube that must park on a goal cell (no free
non-goal cell left) cannot tell its chain head's goal, the one cell that closes a cycle.

:func:`encode` writes the atoms and reads them with the generic
:func:`~neuroplanner.networks.atoms.encode_atoms`; :func:`grid_graph` builds the same graph from
cell arrays (a copy, not a definition: ``tests/test_atoms_grid.py`` holds the two equal).
"""

from __future__ import annotations

import numpy as np

from neuroplanner.networks.atoms import Atom, AtomConfig, AtomGraph, encode_atoms

GRID_ATOMS = AtomConfig(
    predicates=(
        ("at", 2),
        ("holding", 1),
        ("free", 1),
        ("cube", 1),
        ("cell", 1),
        ("handempty", 0),
    ),
    goal_predicates=(("at", 2), ("handempty", 0)),
    schemas=(("pick", 1), ("place", 1)),
    hidden=32,
    msg_hidden=32,
    extra_rounds=3,
    design="atoms-grid",
)
"""The grid's vocabulary in the generic encoder's config (sizes as trained)."""
PICK, PLACE = 0, 1  # schema indices


def objects(n: int, grid: int) -> list[str]:
    """The objects' names: cubes first, then cells in ``x * grid + y`` order."""
    return [f"cube{i}" for i in range(n)] + [
        f"cell{x}_{y}" for x in range(grid) for y in range(grid)
    ]


def atoms(
    n: int, grid: int, pos: np.ndarray, held: int, goal: np.ndarray
) -> tuple[list[Atom], list[Atom]]:
    """The state's and the goal's ground atoms from cells (``pos[i]`` cube ``i``'s cell or -1
    while held, ``held`` the held cube or -1, ``goal[i]`` its goal cell)."""
    names = objects(n, grid)
    cube, cell = names[:n], names[n:]
    state: list[Atom] = [("cube", c) for c in cube]
    state += [("cell", c) for c in cell]
    taken = {int(p) for p in pos.tolist() if p >= 0}
    state += [("at", cube[i], cell[int(p)]) for i, p in enumerate(pos.tolist()) if p >= 0]
    state += [("free", cell[k]) for k in range(grid * grid) if k not in taken]
    state += [("holding", cube[held])] if held >= 0 else [("handempty",)]
    goals: list[Atom] = [("at", cube[i], cell[int(g)]) for i, g in enumerate(goal.tolist())]
    return state, [*goals, ("handempty",)]


def encode(
    cfg: AtomConfig,
    grid: int,
    pos: np.ndarray,
    held: int,
    goal: np.ndarray,
    extra: int | None = None,
) -> AtomGraph:
    """The graph of one state and goal, through the generic encoder (the definition)."""
    n = len(goal)
    state, goals = atoms(n, grid, pos, held, goal)
    return encode_atoms(cfg, objects(n, grid), state, goals, extra)


def grid_graph(
    cfg: AtomConfig,
    grid: int,
    pos: np.ndarray,
    held: int,
    goal: np.ndarray,
    extra: int | None = None,
) -> AtomGraph:
    """:func:`encode` from the arrays, without writing atoms out (for :data:`GRID_ATOMS`'s
    vocabulary only; other vocabularies go through :func:`encode`)."""
    if (cfg.predicates, cfg.goal_predicates) != (
        GRID_ATOMS.predicates,
        GRID_ATOMS.goal_predicates,
    ):
        return encode(cfg, grid, pos, held, goal, extra)
    n, cells = len(goal), grid * grid
    idx = np.arange(n, dtype=np.int64)
    pos = np.asarray(pos, np.int64)
    goal = np.asarray(goal, np.int64)
    on = pos >= 0
    ach = pos == goal
    edges = [
        (idx[on], n + pos[on]),
        (idx[ach], n + goal[ach]),
        (idx[~ach], n + goal[~ach]),
    ]
    # unary order: s:holding s:free s:cube s:cell
    unary = np.zeros((n + cells, 4), np.float32)
    if held >= 0:
        unary[held, 0] = 1.0
    free = np.ones(cells, bool)
    free[pos[on]] = False
    unary[n:, 1] = free
    unary[:n, 2] = 1.0
    unary[n:, 3] = 1.0
    empty = float(held < 0)
    nullary = np.array([empty, empty, 1.0 - empty], np.float32)  # s:, g+:, g-:handempty
    chain = 1 if n else 0  # every cube has a goal atom: each relation's chains are one edge
    rounds = chain + (cfg.extra_rounds if extra is None else extra)
    return AtomGraph(n + cells, edges, unary, nullary, rounds, [True, True, True])


def candidates(n: int, grid: int, pos: np.ndarray, held: int) -> list[tuple[int, tuple[int, ...]]]:
    """The applicable ground actions as (schema, object args): ``pick(c)`` for every cube when
    the hand is empty, ``place(cell)`` for every free cell while holding (``done`` is always
    scored beside them)."""
    if held < 0:
        return [(PICK, (i,)) for i in range(n)]
    free = np.ones(grid * grid, bool)
    p = np.asarray(pos, np.int64)
    free[p[p >= 0]] = False
    return [(PLACE, (n + int(k),)) for k in np.flatnonzero(free)]
