import numpy as np
import pytest

from neuroplanner.data.dataset import GenConfig, generate
from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import Domain, State, pick, place
from neuroplanner.world.encoding import NULL, Encoding


@pytest.mark.parametrize("continuous", [False, True])
def test_encode_decode_roundtrip_is_exact(continuous: bool) -> None:
    ds = generate(GenConfig(episodes=40, continuous=continuous, p=0.3, seed=5))
    enc = Encoding(Domain(10, continuous))
    obs = np.asarray(ds.arrays["obs"])
    x = enc.encode_obs(obs)
    assert x.shape[-1] == enc.n_input
    np.testing.assert_array_equal(enc.decode_obs(x), obs)


def test_discrete_layout_matches_the_thesis() -> None:
    enc = Encoding(Domain(10))
    assert enc.n_input == 4 * 10 + 1 + 2 * 10  # XA YA XB YB, gripper, temp X Y
    s = State(((3.0, 7.0), None), held=1)
    row = enc.compact_obs(s, temp=(0.0, 9.0))
    x = enc.encode_obs(row)
    assert x[3] == 1 and x[10 + 7] == 1  # A at (3, 7)
    assert x[20:40].sum() == 0  # the held cube is the null value
    assert x[40] == 1  # gripper
    assert x[41 + 0] == 1 and x[51 + 9] == 1  # temp at t = 0
    later = enc.encode_obs(enc.compact_obs(s, temp=None))
    assert later[41:].sum() == 0  # temp is null after t = 0


def test_state_and_action_roundtrip() -> None:
    for continuous, marker in ((False, NULL), (True, 0.0)):
        enc = Encoding(Domain(10, continuous))
        s = State(((0.25, 0.5) if continuous else (2.0, 5.0), None), held=1)
        row = enc.compact_obs(s, None)
        assert row[2] == marker
        assert enc.state_of(row) == (s, None)
    enc = Encoding(Domain(10))
    for a in (pick(0), pick(1), place(4, 2)):
        assert enc.action_of(enc.action_class(a), enc.compact_args(a)) == a


def test_out_of_grid_observation_is_refused() -> None:
    enc = Encoding(Domain(10))
    row = enc.compact_obs(State(((3.0, 7.0), (1.0, 1.0))), None)
    row[0] = 12
    with pytest.raises(NeuroplannerError, match="not on the 10x10 grid"):
        enc.encode_obs(row)


def test_single_row_encoding_equals_the_batch_encoding() -> None:
    ds = generate(GenConfig(episodes=30, p=0.4, seed=8))
    enc = Encoding(Domain(10))
    obs = np.asarray(ds.arrays["obs"])[np.asarray(ds.arrays["mask"])]
    for row in obs:
        np.testing.assert_array_equal(enc.encode_row(row), enc.encode_obs(row[None]))
    bad = obs[0].copy()
    bad[0] = 2.5
    with pytest.raises(NeuroplannerError, match="not on the 10x10 grid"):
        enc.encode_row(bad)
