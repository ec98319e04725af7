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
from neuroplanner.world.stacking.state import StackState, StackTask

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


def test_scan_counts_the_states_it_draws() -> None:
    row = scan(load_stack_policy("blocksworld", engine="incremental"), 6, 50, 0, chunk=16)
    assert row["states"] == 50 and 40 <= row["unsolved_states"] <= 50
    assert row["network_done"] == 0
