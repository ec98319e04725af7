import json
from pathlib import Path

import numpy as np
import pytest

from neuroplanner.data.dataset import GenConfig, generate, load, save, simulate_swap
from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import Domain, Primitive
from neuroplanner.world.encoding import Encoding
from neuroplanner.world.expert import Expert


def _replay_ok(enc: Encoding, arrays: dict, i: int) -> None:
    """Every step of vectorised episode i is what the scalar expert and domain would do."""
    from neuroplanner.world.domain import swap_task

    dom = enc.domain
    n = int(arrays["length"][i])
    states = [enc.state_of(arrays["obs"][i, t])[0] for t in range(n)]
    _, temp = enc.state_of(arrays["obs"][i, 0])
    ex = Expert(dom)
    ex.reset(swap_task(states[0].positions[0], states[0].positions[1], temp))
    for t in range(n):
        a = ex.act(states[t])
        assert enc.action_of(int(arrays["action"][i, t]), tuple(arrays["args"][i, t])) == a
        if a.kind is Primitive.DONE:
            assert t == n - 1
            return
        nxt = states[t + 1]
        if not arrays["failed"][i, t]:
            assert nxt == dom.apply(states[t], a)
        elif a.kind is Primitive.PICK:
            assert nxt == states[t]
        else:
            assert nxt.hand_empty and not dom.collide(nxt.positions[states[t].held], a.target)
            assert dom.is_free(states[t], nxt.positions[states[t].held])


@pytest.mark.parametrize("continuous", [False, True])
def test_vectorised_generator_matches_the_scalar_expert(continuous: bool) -> None:
    dom = Domain(6, continuous)
    arrays = simulate_swap(dom, 300, 0.4, 40, np.random.default_rng(0))
    enc = Encoding(dom)
    for i in np.flatnonzero(arrays["finished"])[:150]:
        _replay_ok(enc, arrays, int(i))


def test_same_seed_same_bytes(tmp_path: Path) -> None:
    cfg = GenConfig(episodes=80, seed=9, augment=0.05)
    save(generate(cfg), tmp_path / "a")
    save(generate(cfg), tmp_path / "b")
    for f in sorted((tmp_path / "a").iterdir()):
        assert f.read_bytes() == (tmp_path / "b" / f.name).read_bytes(), f.name
    other = generate(GenConfig(episodes=80, seed=10))
    assert (
        other.meta["sha256"]["obs"]
        != json.loads((tmp_path / "a/meta.json").read_text())["sha256"]["obs"]
    )


def test_padding_mask_and_split_by_episode() -> None:
    ds = generate(GenConfig(episodes=100, seed=1))
    m, ln = ds.arrays["mask"], ds.arrays["length"]
    assert (m.sum(1) == ln).all() and (ds.arrays["action"][~m] == -1).all()
    assert ds.meta["splits"] == {"train": [0, 60], "val": [60, 80], "test": [80, 100]}


def test_overlong_episodes_are_resampled_and_counted() -> None:
    ds = generate(GenConfig(episodes=200, p=0.6, maxlen=12, seed=2))
    assert ds.meta["counts"]["dropped_overlong"] > 0
    assert (ds.arrays["length"] <= 12).all() and ds.arrays["mask"].shape == (200, 12)
    t = generate(GenConfig(episodes=200, p=0.6, maxlen=12, seed=2, overlong="truncate"))
    assert t.meta["counts"]["dropped_overlong"] == 0


def test_limit_cases_fill_maxlen_and_go_to_train_only() -> None:
    ds = generate(GenConfig(episodes=100, maxlen=30, augment=0.06, seed=4))
    assert ds.meta["counts"]["limit_cases"] == 6
    lo, hi = ds.meta["splits"]["train"]
    assert hi - lo == 66
    lengths = ds.arrays["length"][lo:hi]
    assert (lengths == 30).sum() >= 3  # the three pick limit cases fill maxlen exactly
    assert (lengths >= 29).sum() >= 6  # a failed place costs two steps


@pytest.mark.parametrize("task", ["echo", "echo-single", "echo-discrete", "echo-variable"])
def test_echo_tasks_generate(task: str) -> None:
    ds = generate(GenConfig(task=task, episodes=20, maxlen=10, delay=2))
    a = ds.arrays
    assert a["inputs"].shape[:2] == (20, 10) and a["target"].shape == (20, 10)
    if task == "echo":
        np.testing.assert_array_equal(a["target"][:, 2:], a["inputs"][:, :-2, 0])


def test_load_refuses_corrupt_truncated_and_mismatched(tmp_path: Path) -> None:
    save(generate(GenConfig(episodes=30)), tmp_path / "d")
    load(tmp_path / "d")
    obs = tmp_path / "d" / "obs.npy"
    raw = obs.read_bytes()
    obs.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(NeuroplannerError, match="obs.npy"):
        load(tmp_path / "d")
    obs.write_bytes(raw[:-4] + b"\x00\x00\x80\x7f")
    with pytest.raises(NeuroplannerError, match="checksum"):
        load(tmp_path / "d")
    meta = json.loads((tmp_path / "d/meta.json").read_text())
    meta["format_version"] = 99
    (tmp_path / "d/meta.json").write_text(json.dumps(meta))
    with pytest.raises(NeuroplannerError, match="format version 99"):
        load(tmp_path / "d")
    (tmp_path / "d/meta.json").write_text(json.dumps({"format": "neuroplanner-decisions-1"}))
    with pytest.raises(NeuroplannerError, match="rearrangement decision dataset"):
        load(tmp_path / "d")
    with pytest.raises(NeuroplannerError, match="not a dataset"):
        load(tmp_path / "nothing")


def test_save_refuses_to_overwrite_without_permission(tmp_path: Path) -> None:
    save(generate(GenConfig(episodes=20, seed=1)), tmp_path / "d")
    before = (tmp_path / "d/obs.npy").read_bytes()
    with pytest.raises(NeuroplannerError, match="--overwrite"):
        save(generate(GenConfig(episodes=20, seed=2)), tmp_path / "d")
    assert (tmp_path / "d/obs.npy").read_bytes() == before
    save(generate(GenConfig(episodes=20, seed=2)), tmp_path / "d", overwrite=True)
    assert (tmp_path / "d/obs.npy").read_bytes() != before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]  # no temp dirs left behind


@pytest.mark.parametrize(
    "bad",
    [
        dict(p=1.0),
        dict(maxlen=6),
        dict(grid=2),
        dict(episodes=0),
        dict(split=(0.5, 0.5, 0.5)),
        dict(task="juggle"),
    ],
)
def test_bad_generator_config_is_refused(bad: dict) -> None:
    with pytest.raises(NeuroplannerError):
        generate(GenConfig(**bad))


def test_steps_after_an_episode_ends_show_its_final_table() -> None:
    out = simulate_swap(Domain(5), 300, 0.3, 20, np.random.default_rng(3))
    for r in np.flatnonzero(out["finished"]):
        n = int(out["length"][r])  # its last step is Done, which moves nothing
        assert (out["obs"][r, n:, :5] == out["obs"][r, n - 1, :5]).all()
        assert (out["obs"][r, 1:, 5:7] == out["obs"][r, 1, 5:7]).all()  # the temp cell: t = 0
