"""What the layer below the task planner tells it beside the state (thesis §5's future work).

A :class:`Feedback` is an explicit, optional input of a planner's decision: the cells where the
motion planner finds that no cube can be set down now (an obstacle, a cube in the way, out of
reach, the hand would collide), the cubes it cannot pick now, and the cubes that perception
finds on the table but on no cell (tilted, on another cube, off the grid; a cube flat but
off-centre on a cell counts as on it). A world that knows these
(``neuroplanner/PandaRearrange-v0``) puts one in
``info["feedback"]`` after every reset and step; a planner that takes it
(:meth:`neuroplanner.online.rearrange.RearrangePlanner.act` with ``feedback=``) never points at
an infeasible cell or cube, and treats an off-cell cube as on no cell (to be picked again).
No torch here: the world side only builds it.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from neuroplanner.errors import NeuroplannerError


@dataclass(frozen=True)
class Feedback:
    """Infeasible cells (``(x, y)`` integer cells), unpickable cubes, off-cell cubes."""

    cells: frozenset[tuple[int, int]] = frozenset()
    cubes: frozenset[int] = frozenset()
    off_cell: frozenset[int] = frozenset()

    @staticmethod
    def of(
        cells: Iterable[tuple[float, float]] = (),
        cubes: Iterable[int] = (),
        off_cell: Iterable[int] = (),
    ) -> Feedback:
        """Build from any iterables (cells may be float pairs of integer values)."""
        return Feedback(
            frozenset((int(x), int(y)) for x, y in cells),
            frozenset(int(i) for i in cubes),
            frozenset(int(i) for i in off_cell),
        )

    def cell_ids(self, grid: int) -> np.ndarray:
        """The infeasible cells as sorted ids ``x * grid + y`` (for masking candidates)."""
        for x, y in self.cells:
            if not (0 <= x < grid and 0 <= y < grid):
                raise NeuroplannerError(f"infeasible cell {(x, y)} is off the {grid}x{grid} grid")
        return np.array(sorted(x * grid + y for x, y in self.cells), dtype=np.int64)

    def mask(self, grid: int) -> np.ndarray:
        """(G, G) bool, True where the cell is infeasible."""
        m = np.zeros((grid, grid), bool)
        for x, y in self.cells:
            m[x, y] = True
        return m

    def __bool__(self) -> bool:
        return bool(self.cells or self.cubes or self.off_cell)
