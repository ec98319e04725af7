import pytest
import torch

from neuroplanner.networks.model import ModelConfig, PlannerNet
from neuroplanner.world.encoding import Head

HEADS = (Head("action", "class", 4), Head("arg_x", "class", 11), Head("args", "regress", 2))


@pytest.mark.parametrize(
    "core,memory", [("lstm", False), ("gru", False), ("lstm", True), ("mlp", True)]
)
def test_stepping_equals_whole_sequence(core: str, memory: bool) -> None:
    torch.manual_seed(0)
    net = PlannerNet(
        ModelConfig(n_input=9, heads=HEADS, core=core, layers=2, units=12, memory=memory)
    ).eval()
    x = torch.rand(3, 7, 9)
    with torch.no_grad():
        full, _ = net(x)
        state = net.initial_state(3)
        for t in range(7):
            out, state = net.step(x[:, t], state)
            for name in full:
                torch.testing.assert_close(out[name], full[name][:, t], atol=1e-6, rtol=1e-5)


def test_padded_steps_do_not_change_the_loss() -> None:
    torch.manual_seed(0)
    net = PlannerNet(ModelConfig(n_input=5, heads=HEADS[:1], layers=1, units=8))
    x = torch.rand(2, 6, 5)
    tgt = {"action": torch.randint(0, 4, (2, 6))}
    mask = {"action": torch.tensor([[1, 1, 1, 0, 0, 0], [1, 1, 1, 1, 0, 0]], dtype=torch.bool)}
    _, l1 = net(x, tgt, mask)
    tgt2 = {"action": tgt["action"].clone()}
    tgt2["action"][~mask["action"]] = 3 - tgt2["action"][~mask["action"]]
    x2 = x.clone()
    x2[0, 4:] = 9.0  # garbage after the episode ends; causal, so earlier steps are unaffected
    _, l2 = net(x2, tgt2, mask)
    torch.testing.assert_close(l1, l2)


@pytest.mark.parametrize("core,memory", [("lstm", False), ("gru", True), ("mlp", True)])
def test_numpy_stepper_equals_the_torch_step(core: str, memory: bool) -> None:
    from neuroplanner.networks.model import NumpyStepper

    torch.manual_seed(1)
    net = PlannerNet(
        ModelConfig(n_input=9, heads=HEADS, core=core, layers=2, units=12, memory=memory)
    ).eval()
    fast = NumpyStepper(net)
    x = torch.rand(4, 6, 9)
    ts, ns = net.initial_state(4), fast.initial_state(4)
    with torch.no_grad():
        for t in range(6):
            ref, ts = net.step(x[:, t], ts)
            got, ns = fast.step(x[:, t].numpy(), ns)
            for k in ref:
                torch.testing.assert_close(torch.from_numpy(got[k]), ref[k], atol=1e-5, rtol=1e-5)


def test_pointer_heads_copy_a_seen_cell_and_match_numpy() -> None:
    from neuroplanner.networks.model import NumpyStepper
    from neuroplanner.world.domain import Domain, State
    from neuroplanner.world.encoding import Encoding

    enc = Encoding(Domain(10))
    slots = enc.cell_slots(memory=True)
    assert len(slots) == 6 and slots[3] == (61, 71)
    torch.manual_seed(0)
    cfg = ModelConfig(
        n_input=enc.n_input,
        heads=enc.heads,
        core="mlp",
        layers=2,
        units=16,
        memory=True,
        pointer=slots,
    )
    net = PlannerNet(cfg).eval()
    row = enc.compact_obs(State(((3.0, 7.0), (5.0, 1.0))), (0.0, 9.0))
    x = torch.from_numpy(enc.encode_obs(row))[None]
    with torch.no_grad():
        out, _ = net.step(x, net.initial_state(1))
    px = out["arg_x"].exp()[0]
    assert set(torch.nonzero(px > 1e-6).flatten().tolist()) <= {3, 5, 0, 10}  # seen x + none
    torch.testing.assert_close(px.sum(), torch.tensor(1.0), atol=1e-5, rtol=0)
    got, _ = NumpyStepper(net).step(x.numpy(), NumpyStepper(net).initial_state(1))
    torch.testing.assert_close(torch.from_numpy(got["arg_x"]), out["arg_x"], atol=1e-5, rtol=1e-5)
    restored = ModelConfig.from_dict(cfg.to_dict())
    assert restored == cfg


def test_compare_features_flag_equal_cells_and_match_numpy() -> None:
    from neuroplanner.networks.model import NumpyStepper
    from neuroplanner.world.domain import Domain, State
    from neuroplanner.world.encoding import Encoding

    enc = Encoding(Domain(10))
    cfg = ModelConfig(
        n_input=enc.n_input,
        heads=enc.heads,
        core="mlp",
        layers=1,
        units=8,
        memory=True,
        pointer=enc.cell_slots(True),
        compare=True,
    )
    net = PlannerNet(cfg).eval()
    row = enc.compact_obs(State(((3.0, 7.0), (3.0, 1.0))), (0.0, 9.0))
    x = torch.from_numpy(enc.encode_obs(row))[None]
    inp = torch.cat([x, x], -1)
    sims = net._compare(inp)[0]
    assert sims.tolist()[:2] == [1.0, 0.0]  # A vs B share x only; A vs temp share nothing
    assert sims[2].item() == 2.0  # A now vs A at t = 0: the same cell
    with torch.no_grad():
        ref, _ = net.step(x, net.initial_state(1))
    fast = NumpyStepper(net)
    got, _ = fast.step(x.numpy(), fast.initial_state(1))
    for k in ref:
        torch.testing.assert_close(torch.from_numpy(got[k]), ref[k], atol=1e-5, rtol=1e-5)
