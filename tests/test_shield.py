"""The shield's one definition of the hand rule agrees with the domain's preconditions."""

import numpy as np
import pytest

from neuroplanner.data.npi_traces import CALLS, PICK, PLACE
from neuroplanner.online.shield import gripper, hand_penalty, on_a_cube
from neuroplanner.world.domain import Domain, State, pick, place
from neuroplanner.world.encoding import Encoding


@pytest.mark.parametrize("held", [None, 0, 1])
def test_hand_penalty_rules_out_exactly_what_the_domain_does(held: int | None) -> None:
    dom = Domain(5)
    enc = Encoding(dom)
    positions = [(1.0, 1.0), (3.0, 2.0)]
    if held is not None:
        positions[held] = None  # type: ignore[call-overload]
    state = State(tuple(positions), held)
    table = hand_penalty(enc.n_actions, range(enc.n_cubes), [enc.place_class])
    row = table[gripper(enc.compact_obs(state, None), enc.n_cubes)]
    free = (4.0, 4.0)  # a free cell, so only the hand decides a Place
    actions = [pick(0), pick(1), place(*free)]
    for cls, action in enumerate(actions):
        hand_ok = all(
            ok
            for name, ok in dom.preconditions(state, action)
            if "hand" in name or "holding" in name
        )
        assert np.isfinite(row[cls]) == hand_ok, action
    assert np.isfinite(row[enc.done_class])  # Done is always allowed


def test_the_npi_calls_obey_the_same_hand_rule() -> None:
    table = hand_penalty(len(CALLS), [PICK], [PLACE])
    assert np.isfinite(table[0]).tolist() == [True, True, True, False]  # empty hand: no PLACE
    assert np.isfinite(table[1]).tolist() == [True, True, False, True]  # held cube: no PICK


def test_on_a_cube_matches_the_domains_free_cells() -> None:
    dom = Domain(4)
    state = State(((0.0, 1.0), None), held=1)
    cubes = Encoding(dom).compact_obs(state, None)[:4].tolist()
    for x in range(4):
        for y in range(4):
            cell = (float(x), float(y))
            assert on_a_cube(cubes, 2, cell) == (not dom.is_free(state, cell))
