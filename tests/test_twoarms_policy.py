"""The learned two-arm policy: options as relation bits, imitation training, the contract."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.twoarms import TwoArmNet, TwoArmNetConfig, decide_joint
from neuroplanner.online.twoarms import TwoArmsPlanner, load_twoarms_planner
from neuroplanner.training.twoarms import (
    CONFIG,
    WEIGHTS,
    TwoArmTrainConfig,
    label_tick,
    save,
    train,
)
from neuroplanner.world.harness import run_episode
from neuroplanner.world.rearrange import random_task
from neuroplanner.world.twoarms import (
    Op,
    TwoArmDomain,
    TwoArmsEnv,
    arm_pick,
    conflict,
    random_state,
)
from neuroplanner.world.twoarms.features import N_FEATURES, options

TINY = TwoArmTrainConfig(
    episodes=4, dagger_rounds=1, cubes=(1, 2), grid=4, epochs=2, hidden=16, crowded=2
)


def test_option_bits_are_sized_by_nothing_and_the_expert_choice_is_always_an_option() -> None:
    rng = np.random.default_rng(0)
    for grid, split, n in [(4, 0.6, 3), (10, 0.5, 8), (16, 0.7, 40)]:
        dom = TwoArmDomain(grid, split)
        for _ in range(10):
            task = random_task(dom.table, n, rng)
            state = random_state(dom, n, rng)
            for feats, good in label_tick(dom, task, state):  # raises if the label is missing
                assert feats.shape[1] == N_FEATURES and good.any()


def test_the_second_arm_gets_no_option_that_conflicts_with_the_first() -> None:
    dom = TwoArmDomain(10, 0.6)
    task = random_task(dom.table, 6, np.random.default_rng(1))
    state = random_state(dom, 6, np.random.default_rng(2), p_held=0.0)
    band = next(i for i, p in enumerate(state.positions) if p is not None and dom.in_band(p))
    opts = options(dom, task, state, 1, arm_pick(band))
    assert arm_pick(band) not in opts.actions
    assert arm_pick(band) in options(dom, task, state, 1, None).actions


def test_tiny_training_is_deterministic_and_the_saved_policy_runs(tmp_path: Path) -> None:
    torch.set_num_threads(1)
    net, record = train(TINY, log=False)
    net2, _ = train(TINY, log=False)  # the same seed: the same weights, DAgger round included
    for (k, a), (_, b) in zip(net.state_dict().items(), net2.state_dict().items(), strict=True):
        assert torch.equal(a, b), k
    assert record["rounds"][-1]["decisions"] > 0
    save(tmp_path / "m", net, TINY, record)
    assert (tmp_path / "m" / WEIGHTS).exists() and (tmp_path / "m" / CONFIG).exists()
    env = TwoArmsEnv(cubes=3, grid=10, p=0.2)
    pol = load_twoarms_planner(tmp_path / "m", env.domain)
    for seed in range(3):
        ep = run_episode(env, pol, seed=seed, keep=True)
        assert (
            ep.extras["arm_conflicts"] == 0 and ep.extras["inapplicable"] == 0
        )  # even barely trained


def test_an_untrained_scorer_never_sends_a_conflict_or_an_inapplicable_primitive() -> None:
    torch.manual_seed(0)
    net = TwoArmNet()
    env = TwoArmsEnv(cubes=5, grid=6, p=0.3, max_steps=40)
    env.reset(seed=0)
    assert env.task is not None
    for _ in range(40):
        joint = decide_joint(net, env.domain, env.task, env.state)
        assert conflict(joint) is None
        _, _, term, trunc, info = env.step(joint)
        assert info["inapplicable"] == [None, None]
        if term or trunc:
            break


def test_planner_needs_reset_and_a_matching_observation() -> None:
    env = TwoArmsEnv(cubes=2, grid=10)
    obs, _ = env.reset(seed=0)
    pol = TwoArmsPlanner(TwoArmNet(), env.domain)
    with pytest.raises(NeuroplannerError, match="reset"):
        pol.act(obs)
    assert env.task is not None
    pol.reset(replace(env.task, start=env.task.start[:1], goal=env.task.goal[:1]))
    with pytest.raises(NeuroplannerError, match="cubes"):
        pol.act(obs)
    pol.reset(env.task)
    assert all(a.kind in tuple(Op) for a in pol.act(obs))


def test_loading_a_folder_without_a_model_says_how_to_train_one(tmp_path: Path) -> None:
    with pytest.raises(NeuroplannerError, match="train --task two-arms"):
        load_twoarms_planner(tmp_path, TwoArmDomain())


def test_training_refuses_an_out_folder_holding_another_config(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    from neuroplanner.cli import main

    (tmp_path / CONFIG).write_text('{"format": "someone-else"}')
    assert main(["train", "--task", "two-arms", "--out", str(tmp_path), "--episodes", "1"]) == 2
    assert "not a two-arm model" in capsys.readouterr().err
    assert (tmp_path / CONFIG).read_text() == '{"format": "someone-else"}'


def _plain_collect(cfg: TwoArmTrainConfig, rnd: int, net: TwoArmNet | None) -> list:
    """The per-tick loop ``collect`` was before it ran through the harness's scalar loop."""
    from neuroplanner.training.twoarms import TRAIN_SEED_BASE
    from neuroplanner.world.twoarms.expert import expert_joint

    rng = np.random.default_rng([cfg.seed, rnd])
    data: list = []
    for i in range(cfg.episodes):
        n = int(rng.choice(cfg.cubes))
        split = float(rng.choice(cfg.splits))
        p = float(rng.choice(cfg.failures))
        env = TwoArmsEnv(cubes=n, grid=cfg.grid, split=split, p=p, q=cfg.disturb)
        env.reset(seed=TRAIN_SEED_BASE + cfg.seed * 100_000 + rnd * 10_000 + i)
        assert env.task is not None
        dom, task = env.domain, env.task
        for _ in range(env.max_steps):
            data += label_tick(dom, task, env.state)
            joint = (
                expert_joint(dom, task, env.state)
                if net is None
                else decide_joint(net, dom, task, env.state)
            )
            _, _, term, trunc, _ = env.step(joint)
            if term or trunc:
                break
    return data


def test_collect_labels_the_ticks_the_plain_loop_labelled() -> None:
    """The DAgger data through the harness are the plain loop's, decision for decision,
    tables solved from the start included (one cube on a 3x3 table, q 0.9: a disturbance in
    the first tick's wait makes the episode longer) and a network's episodes."""
    from neuroplanner.training.twoarms import collect

    cfg = replace(TINY, cubes=(1, 2), disturb=0.45, crowded=0)  # the plain loop had none
    torch.manual_seed(0)
    net = TwoArmNet(TwoArmNetConfig(hidden=8))
    solved_start = replace(cfg, episodes=60, cubes=(1,), grid=3, disturb=0.9)  # 1 in 8 solved
    for c, rnd, policy in (
        (solved_start, 0, None),
        (replace(cfg, episodes=20), 0, None),
        (replace(cfg, episodes=3), 1, net),
    ):
        got, want = collect(c, rnd, policy), _plain_collect(c, rnd, policy)
        assert len(got) == len(want) > 0
        for (f, g), (f2, g2) in zip(got, want, strict=True):
            assert np.array_equal(f, f2) and np.array_equal(g, g2)


def test_crowded_band_episodes_label_handovers_onto_goal_cells() -> None:
    """The crowded-band episodes put into the data what a 10x10 table at N <= 4 never shows:
    the expert handing a cube over onto a band cell that is another cube's goal while the
    buffer, off the band, is an option too."""
    from neuroplanner.training.twoarms import collect
    from neuroplanner.world.twoarms.features import PICK_BITS, PLACE_BITS

    off = 3 + len(PICK_BITS)  # the place bits follow the kind and the pick bits
    col = {b: off + k for k, b in enumerate(PLACE_BITS)}
    plain = collect(replace(TINY, episodes=0, crowded=0), 0, None)
    crowded = collect(replace(TINY, episodes=0, crowded=20), 0, None)
    assert plain == []

    def onto_band_goal(f: np.ndarray, good: np.ndarray) -> bool:
        handover = f[:, 2] == 1  # place options
        handover &= f[:, col["i_reach_goal_of_held"]] == 0
        chosen = handover & good & (f[:, col["in_band"]] == 1) & (f[:, col["is_other_goal"]] == 1)
        return bool(chosen.any() and (handover & (f[:, col["is_buffer"]] == 1)).any())

    assert sum(onto_band_goal(f, g) for f, g in crowded) >= 10


def test_the_shipped_policy_hands_over_onto_band_goal_cells_when_no_other_is_free() -> None:
    """The traced failure of the first shipped model (N 64, G 16, split 0.5, seed 50,000):
    both arms held a cube to hand over, every free band cell was a goal, and each arm parked
    its cube off the band and picked it up again until the episode ran out."""
    env = TwoArmsEnv(cubes=64, grid=16, split=0.5)
    ep = run_episode(env, load_twoarms_planner("two-arms", env.domain), seed=50_000)
    assert ep.success and ep.extras["livelocks"] == 0 and ep.extras["arm_conflicts"] == 0


def test_training_refuses_a_crowded_table_with_no_crowded_band_state_before_any_episode() -> None:
    with pytest.raises(NeuroplannerError, match="no crowded-band state of 2 cubes"):
        train(replace(TINY, crowded_grid=10, crowded_cubes=(2,)), log=False)
    with pytest.raises(NeuroplannerError, match="at most 10,000"):
        train(replace(TINY, episodes=9_900, crowded=200), log=False)
