from pathlib import Path

import numpy as np
import pytest

import neuroplanner
from neuroplanner.errors import NeuroplannerError
from neuroplanner.evaluation.closed_loop import run_episodes, swap_condition
from neuroplanner.evaluation.policies import NetworkPolicy, expert_policy
from neuroplanner.evaluation.rollout import summarize_rollouts, wilson
from neuroplanner.online.planner import load_planner
from neuroplanner.world.domain import FailureModel, Primitive
from neuroplanner.world.env import CubeSwap


def test_shield_never_emits_an_inapplicable_action(tiny_run: Path) -> None:
    planner = load_planner(tiny_run, shield=True, batch=50)  # a barely trained network
    recs = run_episodes(NetworkPolicy(planner), swap_condition(FailureModel(0.3), 50, 0, budget=40))
    assert sum(r.inapplicable for r in recs) == 0
    raw = load_planner(tiny_run, shield=False, batch=50)
    recs_raw = run_episodes(NetworkPolicy(raw), swap_condition(FailureModel(0.3), 50, 0, budget=40))
    assert sum(r.inapplicable for r in recs_raw) > 0  # so the shield had work to do
    assert planner.interventions > 0


def test_planner_accepts_env_vectors_and_plain_dicts(tiny_run: Path) -> None:
    planner = neuroplanner.load_planner(tiny_run)
    env = CubeSwap()
    obs, _ = env.reset(seed=3)
    a1 = planner.act(obs)
    planner.reset()
    s, t = env.state, env.task.temp
    d = {"A": s.positions[0], "B": s.positions[1], "held": None, "temp": t}
    assert planner.act(d) == a1
    assert isinstance(a1.kind, Primitive)


@pytest.mark.parametrize(
    "bad,match",
    [
        (np.zeros(5), "shape"),
        (np.array([3, 4, 12, 0, 0, -1, -1], dtype=np.float32), "not on the 10x10 grid"),
        (np.array([3, 4, 5, 0, 0.5, -1, -1], dtype=np.float32), "gripper"),
        ({"A": (1, 1)}, "lacks cube B"),
        ({"A": (1, 1), "B": (2, 2), "held": "A"}, "held"),
        ({"A": (1, 1), "B": (2, 2), "Z": 1}, "unknown"),
    ],
)
def test_bad_observations_get_a_clear_error(tiny_run: Path, bad: object, match: str) -> None:
    planner = load_planner(tiny_run)
    with pytest.raises(NeuroplannerError, match=match):
        planner.act(bad)


def test_checkpoint_that_is_not_ours_is_refused(tmp_path: Path) -> None:
    import torch
    from safetensors.torch import save_file

    save_file({"w": torch.zeros(2)}, str(tmp_path / "x.safetensors"))
    with pytest.raises(NeuroplannerError, match="not a neuroplanner checkpoint"):
        load_planner(tmp_path / "x.safetensors")


def test_expert_oracle_always_succeeds_in_the_harness() -> None:
    from neuroplanner.world.domain import Domain
    from neuroplanner.world.encoding import Encoding

    recs = run_episodes(
        expert_policy(Encoding(Domain())), swap_condition(FailureModel(0.45), 200, 5)
    )
    s = summarize_rollouts(recs, 0)
    assert s["success"] == 100.0 and s["steps_over_expert"] == 1.0
    assert s["failures_recovered"] == s["failures_total"] > 0


def test_budget_zero_is_refused() -> None:
    with pytest.raises(NeuroplannerError, match="budget"):
        CubeSwap(max_steps=0)


def test_wilson_interval() -> None:
    lo, hi = wilson(9990, 10000)
    assert 99.8 < lo < 99.9 < hi < 100.0


def test_stepwise_accuracy_through_the_api_equals_teacher_forcing(
    tiny_run: Path, tiny_data: Path
) -> None:
    from neuroplanner.data.dataset import load
    from neuroplanner.evaluation.metrics import evaluate_batch
    from neuroplanner.evaluation.rollout import stepwise_accuracy
    from neuroplanner.training.checkpoint import load_model
    from neuroplanner.training.tensors import to_batch

    ds = load(tiny_data)
    model, meta = load_model(tiny_run)
    forced = evaluate_batch(model, meta, to_batch(ds, "test"))
    online = stepwise_accuracy(load_planner(tiny_run, shield=False), ds.split("test"))
    for key in ("action_acc", "place_step_acc", "step_acc", "sequence_exact"):
        assert online[key] == forced[key], key


def test_single_step_fast_path_decides_as_the_batch_path(tiny_run: Path) -> None:
    one = load_planner(tiny_run, shield=True, batch=1)
    many = load_planner(tiny_run, shield=True, batch=2)
    env = CubeSwap(p=0.3)
    obs, _ = env.reset(seed=11)
    for _ in range(25):
        a = one.act(obs)
        b = many.act_batch(np.stack([obs, obs]))[0].action
        assert a == b
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            obs, _ = env.reset(seed=12)
            one.reset()
            many.reset()
    assert one.interventions * 2 == many.interventions
