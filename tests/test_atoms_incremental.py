"""The atoms encoder's C engines: the incremental pass is the full pass bit for bit, and both
take numpy's decisions (closed loops with failures, disturbances and arbitrary jumps; tiny
tasks; nothing timed)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.atoms import AtomConfig, AtomNet, NumpyAtomNet
from neuroplanner.networks.atoms_stacking import GoalArrays, stack_graph
from neuroplanner.online import atoms_native
from neuroplanner.online.stacking import StackPolicy, load_stack_policy
from neuroplanner.training.stacking_tasks import step_with_failures, tower_task
from neuroplanner.world.stacking.generate import random_state, random_task
from neuroplanner.world.stacking.state import Op, StackState, StackTask, is_goal

pytestmark = pytest.mark.skipif(not atoms_native.available(), reason="no C compiler")


def _random_net(hidden: int, msg_hidden: int, seed: int) -> NumpyAtomNet:
    torch.manual_seed(seed)
    return NumpyAtomNet(AtomNet(AtomConfig(hidden=hidden, msg_hidden=msg_hidden)))


def _net(which: int) -> NumpyAtomNet:
    """The shipped model, or untrained ones of other widths (no weight set assumed)."""
    if which == 0:
        return load_stack_policy("blocksworld", engine="numpy").net
    return _random_net(8, 24, 1) if which == 1 else _random_net(32, 32, 2)


def _episodes() -> list[tuple[StackTask, int]]:
    rng = np.random.default_rng(7)
    return [(random_task(n, rng), n) for n in (6, 13, 21)] + [(tower_task(16, rng), 16)]


def _lockstep(net: NumpyAtomNet, task: StackTask, seed: int, steps: int) -> int:
    """Three policies on the same states: the incremental and the full C pass give the same
    embeddings (bit for bit), logits and actions; numpy's actions are the same. Failures
    (p 0.3), disturbances (q 0.2) and now and then a jump to an arbitrary state of the task's
    blocks. The decisions checked."""
    pols = {e: StackPolicy(net, {}, engine=e) for e in ("numpy", "native", "incremental")}
    for p in pols.values():
        p.reset(task)
    inc, full = pols["incremental"], pols["native"]
    rng = np.random.default_rng(seed)
    s, k = task.init, 0
    while k < steps and not is_goal(task, s):
        g = stack_graph(net.cfg, task, s, inc.goal)
        h_inc, _ = inc.embed(g)
        h_full, _ = full.embed(g)
        assert h_inc.tobytes() == h_full.tobytes()
        h_np, _ = net.embed(g)
        assert float(np.abs(h_np - h_full).max(initial=0.0)) <= 1e-5
        acts = {e: p.act(s) for e, p in pols.items()}
        assert acts["incremental"] == acts["native"] == acts["numpy"], (k, acts)
        a = acts["native"]
        if a.op == Op.DONE:
            break
        s = step_with_failures(s, a, 0.3, 0.2, rng)
        if rng.random() < 0.05:  # an arbitrary new state: the cache's graph differs anywhere
            s = random_state(task.n, rng, held=bool(rng.random() < 0.5))
        k += 1
    assert inc._inc is not None and inc._inc.computed <= inc._inc.full
    return k


@pytest.mark.parametrize("which", [0, 1, 2])
def test_incremental_pass_is_the_full_pass_bit_for_bit_in_closed_loop(which: int) -> None:
    net = _net(which)
    done = sum(_lockstep(net, task, 100 + i, 40) for i, (task, _) in enumerate(_episodes()))
    assert done > 80  # the loops ran long enough to mean something


def test_incremental_pass_follows_rounds_that_grow_and_shrink() -> None:
    """A state whose tallest tower grows (more rounds than cached) and then shrinks."""
    net = _random_net(16, 16, 3)
    n = 12
    task = random_task(n, np.random.default_rng(0))
    inc = atoms_native.IncrementalEmbed(atoms_native.NativeAtoms(net))
    full = atoms_native.NativeAtoms(net)
    goal = GoalArrays(task)
    flat = StackState(tuple([-1] * n))
    tower = StackState((-1, *range(n - 1)))  # one tower of every block
    half = StackState((-1, *range(n // 2 - 1), *([-1] * (n - n // 2))))
    rounds = []
    for s in (flat, tower, half, flat, tower):
        g = stack_graph(net.cfg, task, s, goal)
        rounds.append(g.rounds)
        assert inc.embed(g)[0].tobytes() == full.embed(g)[0].tobytes()
    assert rounds[1] > rounds[0] and rounds[2] < rounds[1]


def test_unknown_engine_and_unsupported_width_are_refused() -> None:
    net = _random_net(16, 16, 4)
    with pytest.raises(NeuroplannerError, match="engine 'gpu'"):
        StackPolicy(net, {}, engine="gpu")
    odd = _random_net(12, 16, 5)
    assert not atoms_native.supports(odd.cfg)
    with pytest.raises(NeuroplannerError, match="multiples of 8"):
        StackPolicy(odd, {}, engine="native")
    StackPolicy(odd, {}, engine="numpy")  # numpy runs any width
