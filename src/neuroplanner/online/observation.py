"""The swap world's observation rules live in :mod:`neuroplanner.world.observation` (the env
checks its own first observation by them, so the world needs them without the planner); this
module keeps the names for existing imports."""

from neuroplanner.world.observation import (
    NULL,
    Observation,
    _plain_ok,
    bad_rows,
    check_row,
    check_rows,
    checked_row,
    dict_row,
    row_problem,
    to_row,
    vector_row,
)

__all__ = [
    "NULL",
    "Observation",
    "_plain_ok",
    "bad_rows",
    "check_row",
    "check_rows",
    "checked_row",
    "dict_row",
    "row_problem",
    "to_row",
    "vector_row",
]
