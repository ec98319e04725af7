"""The relational design's certificate: every local situation a cube or a cell can be in, at
any N, scored by the trained network (:func:`certify`), so that its choice is known for
tables larger than any it was trained on."""

from __future__ import annotations

from neuroplanner.networks.relational import NumpyRelational


def _subsets(codes: tuple[int, ...]) -> list[frozenset[int]]:
    return [
        frozenset(c for k, c in enumerate(codes) if mask >> k & 1)
        for mask in range(2 ** len(codes))
    ]


def _at_most_one(s: frozenset[int], group: set[int]) -> bool:
    return len(s & group) <= 1


def _legal_code_sets() -> list[frozenset[int]]:
    """The sets of pair codes one token can see at once in a legal grid state: a cell holds one
    cube ({1, 3} at most once), a cell is one cube's goal ({2, 3, 6} at most once), and one
    cube is held ({4, 6} at most once)."""
    return [
        s
        for s in _subsets((1, 2, 3, 4, 6))
        if _at_most_one(s, {1, 3}) and _at_most_one(s, {2, 3, 6}) and _at_most_one(s, {4, 6})
    ]


def cube_signatures() -> dict[str, list[tuple[tuple[float, ...], frozenset[int]]]]:
    """Every (own bits, relation codes present) a cube token can show in a legal grid state,
    by what the expert makes of it. Own bits: held, on its goal, on the buffer, hand empty.
    Codes (bit 0 j on my goal, bit 1 I am on j's goal, bit 2 j held): 1, 2, 3, 4, 6; each
    relation holds for at most one j, because a cell holds one cube and goals are distinct.

    With the hand empty a misplaced cube is one of: a *lone head* (goal free, on no goal), a
    *head* of a longer chain (goal free, on the goal of the cube it blocks: codes {2}), in a
    *two-cycle* ({3}), a *middle* ({1, 2}: in a chain, or in a cycle of three or more) or a
    *tail* ({1}: someone on its goal, itself on no goal — never in a cycle)."""
    out: dict[str, list[tuple[tuple[float, ...], frozenset[int]]]] = {
        "lone_head": [],
        "head": [],
        "cycle2": [],
        "middle": [],
        "tail": [],
        "on_goal": [],
        "holding": [],
    }
    for s in _legal_code_sets():
        held_other = bool(s & {4, 6})
        for held_i, on_goal, on_buf in ((1, 0, 0), (0, 1, 0), (0, 0, 1), (0, 0, 0)):
            if held_i and (held_other or s & {2, 3}):
                continue  # a held cube stands nowhere and is the only one held
            if on_goal and s & {1, 2, 3, 6}:
                continue  # on its own goal: nobody on it, and not on another goal
            if on_buf and s & {2, 3, 6}:
                continue  # the buffer is nobody's goal
            empty = 0 if (held_i or held_other) else 1
            own = (float(held_i), float(on_goal), float(on_buf), float(empty))
            key = (
                "holding"
                if not empty
                else "on_goal"
                if on_goal
                else "cycle2"
                if 3 in s
                else "middle"
                if s == {1, 2}
                else "tail"
                if 1 in s
                else "head"
                if 2 in s
                else "lone_head"
            )
            out[key].append((own, s))
    return out


def cell_signatures() -> dict[str, list[tuple[tuple[float, ...], frozenset[int]]]]:
    """Every (own bits, codes) a candidate cell can show while a cube is held, by category.
    Own bits: is the buffer, hand empty. Codes (bit 0 j stands on c, bit 1 c is j's goal,
    bit 2 j held): 1, 2, 3, 4, 6. Also the cells while the hand is empty ("idle")."""
    out: dict[str, list[tuple[tuple[float, ...], frozenset[int]]]] = {
        "held_goal_free": [],
        "free_non_goal": [],
        "free_goal": [],
        "taken": [],
        "idle": [],
    }
    for s in _legal_code_sets():
        for buf in (0.0, 1.0):
            if buf and s & {2, 3, 6}:
                continue
            if not s & {4, 6}:
                out["idle"].append(((buf, 1.0), s))
                continue
            key = (
                "taken"
                if s & {1, 3}
                else "held_goal_free"
                if 6 in s
                else "free_goal"
                if 2 in s
                else "free_non_goal"
            )
            out[key].append(((buf, 0.0), s))
    return out


def certify(fast: NumpyRelational) -> dict[str, float]:
    """Margins of the orderings that make the argmax an optimal action in *every* legal grid
    state of *any* size (each must exceed :data:`TIE`); the free-cell margins assume one of
    the candidate cells is free and nobody's goal (the buffer, or a cell next to it).

    Hand empty (see :func:`cube_signatures` for the kinds): a tail or a middle of a chain
    implies that its chain's head (codes {2}) is on the table, so heads must beat tails and
    middles; every kind that can be optimal when it is the best on the table (lone heads,
    heads, two-cycles, middles: then all in cycles) must beat Done; Done beats every cube on
    its goal and every Place. Holding: the held cube's free goal beats every other cell, a
    free non-goal cell beats a free goal (perhaps the own chain head's), a taken cell, every
    Pick and Done. The last margin, a free goal above a taken cell, is the fallback when no
    free non-goal cell is among the candidates: on crowded tables
    :func:`neuroplanner.online.crowded.crowded_place` then adds one from anywhere on the table
    or, when every free cell is a goal, decides by the expert's rule (not the network).
    """
    cubes = {k: [fast.token_logit(o, s) for o, s in v] for k, v in cube_signatures().items()}
    cells = {k: [fast.cell_logit(o, s) for o, s in v] for k, v in cell_signatures().items()}
    d_empty, d_held = fast.done_w + fast.done_b, fast.done_b
    worst_hold = max([*cubes["holding"], d_held])
    can_win = cubes["lone_head"] + cubes["head"] + cubes["cycle2"] + cubes["middle"]
    return {
        "head > tail, middle": min(cubes["head"]) - max(cubes["tail"] + cubes["middle"]),
        "misplaced > done": min(can_win) - d_empty,
        "done > on goal": d_empty - max(cubes["on_goal"]),
        "done > place (empty hand)": d_empty - max(cells["idle"]),
        "goal > other cells": min(cells["held_goal_free"])
        - max(cells["free_non_goal"] + cells["free_goal"] + cells["taken"]),
        "goal > pick, done": min(cells["held_goal_free"]) - worst_hold,
        "free > free goal, taken": min(cells["free_non_goal"])
        - max(cells["free_goal"] + cells["taken"]),
        "free > pick, done": min(cells["free_non_goal"]) - worst_hold,
        "free goal > taken": min(cells["free_goal"]) - max(cells["taken"]),
    }
