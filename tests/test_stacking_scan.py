"""The batched done scan: the union's embeddings are each state's own C pass bit for bit, and
its done flags are the planner's per-state decisions (tiny states; nothing timed)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from neuroplanner.networks.atoms import AtomConfig, AtomNet, NumpyAtomNet
from neuroplanner.networks.atoms_stacking import GoalArrays, stack_graph
from neuroplanner.online import atoms_native
from neuroplanner.online.stacking import StackPolicy, load_stack_policy
from neuroplanner.online.stacking_scan import embed_many, says_done, scan, union
from neuroplanner.world.stacking.generate import random_state, random_task
from neuroplanner.world.stacking.state import (
    HELD,
    Op,
    StackState,
    StackTask,
    applicable_actions,
    block_names,
)

pytestmark = pytest.mark.skipif(not atoms_native.available(), reason="no C compiler")


def _items(k: int, seed: int) -> list[tuple[StackTask, StackState]]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(k):
        n = int(rng.integers(2, 14))
        out.append((random_task(n, rng), random_state(n, rng, held=bool(rng.random() < 0.5))))
    return out


def _untrained(seed: int) -> NumpyAtomNet:
    torch.manual_seed(seed)
    return NumpyAtomNet(AtomNet(AtomConfig(hidden=16, msg_hidden=16)))


@pytest.mark.parametrize("shipped", [True, False])
def test_union_pass_is_each_states_own_pass_bit_for_bit(shipped: bool) -> None:
    net = load_stack_policy("blocksworld", engine="numpy").net if shipped else _untrained(3)
    pol = StackPolicy(net, {}, engine="native")
    assert pol._native is not None
    items = _items(40, 1)
    graphs = [stack_graph(net.cfg, t, s, GoalArrays(t)) for t, s in items]
    assert len({(g.rounds, g.nullary.tobytes()) for g in graphs}) < len(graphs)  # real batches
    for g, h in zip(graphs, embed_many(pol, graphs), strict=True):
        assert h.tobytes() == pol._native.embed(g)[0].tobytes()


def test_batched_done_flags_are_the_planners_decisions() -> None:
    net = _untrained(5)  # untrained: says done on some states, not on others
    items = _items(120, 2)
    batched = says_done(StackPolicy(net, {}, engine="incremental"), items)
    alone = says_done(StackPolicy(net, {}, engine="numpy"), items)
    assert batched == alone
    assert 0 < sum(batched) < len(batched)


def test_union_refuses_graphs_of_different_rounds() -> None:
    net = _untrained(3)
    (t1, s1), (t2, s2) = _items(2, 4)
    g1, g2 = (stack_graph(net.cfg, t, s, GoalArrays(t)) for t, s in ((t1, s1), (t2, s2)))
    g2.rounds = g1.rounds + 1
    with pytest.raises(ValueError):
        union([g1, g2])


def test_drawn_states_are_legal_and_the_graphs_are_stack_graphs() -> None:
    from neuroplanner.online.stacking_scan import _candidates, draw, graphs_of, rounds_of

    net = _untrained(3)
    pol = StackPolicy(net, {}, engine="native")
    goal, below = draw(7, 300, np.random.default_rng(0))
    held = (below == HELD).any(1)
    assert not (goal == HELD).any() and 100 < held.sum() < 200
    for hand in (False, True):
        rows = np.flatnonzero(held == hand)[:25]
        g, rounds = graphs_of(net.cfg, goal[rows], below[rows])
        schema, args, who = _candidates(pol._ix, below[rows])
        assert (rounds == rounds_of(net.cfg, goal[rows], below[rows])).all()
        for k, r in enumerate(rows.tolist()):
            gk = tuple(goal[r].tolist())
            task = StackTask(block_names(7), StackState(gk), gk)
            s = StackState(tuple(below[r].tolist()))  # legal, or this raises
            want = stack_graph(net.cfg, task, s, GoalArrays(task))
            assert want.rounds == rounds[k]
            lo = 7 * k
            for (ws, wd), (gs, gd) in zip(want.edges, g.edges, strict=True):
                mine = (gs >= lo) & (gs < lo + 7)
                assert (gs[mine] - lo).tolist() == ws.tolist()
                assert (gd[mine] - lo).tolist() == wd.tolist()
            assert (g.unary[lo : lo + 7] == want.unary).all()
            assert g.nullary.tolist() == want.nullary.tolist()
            mine_a = args[who == k]
            acts = {(int(sc), int(a) - lo, int(b) - lo if b >= 0 else -1)
                    for sc, (a, b) in zip(schema[who == k], mine_a, strict=True)}  # fmt: skip
            schema_w, args_w = pol._cands([a for a in applicable_actions(s) if a.op != Op.DONE])
            assert acts == {
                (int(sc), int(a), int(b)) for sc, (a, b) in zip(schema_w, args_w, strict=True)
            }


def test_batched_scan_counts_what_the_per_state_scan_counts() -> None:
    net = _untrained(5)
    fast = scan(StackPolicy(net, {}, engine="incremental"), 6, 250, 0, chunk=100)
    slow = scan(StackPolicy(net, {}, engine="numpy"), 6, 250, 0, chunk=100)
    assert fast["unsolved_states"] == slow["unsolved_states"] > 200
    assert fast["network_done"] == slow["network_done"] > 0
    shipped = scan(load_stack_policy("blocksworld", engine="incremental"), 6, 200, 0)
    assert shipped["network_done"] == 0
    assert shipped["decided_alone"] < shipped["unsolved_states"]  # the screen decided some


def test_batched_readout_is_the_per_state_readout_to_float_rounding() -> None:
    from neuroplanner.online.stacking_scan import _margins

    pol = StackPolicy(_untrained(6), {}, engine="native")
    items = _items(30, 5)
    graphs = [stack_graph(pol.net.cfg, t, s, GoalArrays(t)) for t, s in items]
    hs = embed_many(pol, graphs)
    got = _margins(pol, items, graphs, hs)
    for k, ((task, s), g, h) in enumerate(zip(items, graphs, hs, strict=True)):
        pol.reset(task)
        _acts, lg, done = pol.scores(s, given=(g, h))
        assert abs(got[k] - (lg.max() - done)) < 1e-4
