from pathlib import Path

import numpy as np

from neuroplanner.data.dataset import GenConfig, episodes_to_arrays, generate, load
from neuroplanner.data.npi_traces import END, MOVE, PICK, PLACE, episode_frames
from neuroplanner.online.npi import NPIExecutor
from neuroplanner.world.domain import Domain, FailureModel, parse_script, swap_task
from neuroplanner.world.encoding import Encoding
from neuroplanner.world.expert import run_expert

ENC = Encoding(Domain(10))


def test_traces_follow_swap_move_pick_place() -> None:
    task = swap_task((1.0, 2.0), (5.0, 6.0), (9.0, 0.0))
    ep = run_expert(
        ENC.domain,
        task,
        FailureModel(0.0, script=parse_script("FSSSFFSSSS")),
        np.random.default_rng(0),
    )
    a = episodes_to_arrays([ep], ENC, 30)
    frames = episode_frames(ENC, a, 0)
    (prog0, _, swap), *moves = frames
    assert prog0 == 0 and [t[0] for _, t in swap] == [MOVE, MOVE, MOVE, END]
    assert [t[1:] for _, t in swap[:3]] == [(0, 9, 0), (1, 1, 2), (0, 5, 6)]
    calls = [[t[0] for _, t in rows] for _, _, rows in moves]
    assert calls[0] == [PICK, PICK, PLACE, END]
    assert calls[1] == [PICK, PLACE, PICK, PICK, PLACE, END]  # failed place, failed re-pick
    assert sum(len(c) - 1 for c in calls) == ep.length - 1  # every primitive, once


class CountingNet:
    """A stand-in core: scripted calls; the state counts the steps of its own frame."""

    def __init__(self, script: list[tuple[int, int, int, int]]) -> None:
        self.script = list(script)
        self.seen_states: list[float] = []

    def initial_state(self, batch: int) -> tuple[np.ndarray, ...]:
        return (np.zeros((1, batch, 1), np.float32),)

    def step(
        self, x: np.ndarray, state: tuple[np.ndarray, ...]
    ) -> tuple[dict[str, np.ndarray], tuple[np.ndarray, ...]]:
        self.seen_states.append(float(state[0][0, 0, 0]))
        call, cube, gx, gy = self.script.pop(0)
        out = {
            "call": np.eye(4)[[call]] * 5,
            "arg_cube": np.eye(3)[[cube]] * 5,
            "arg_x": np.eye(11)[[gx]] * 5,
            "arg_y": np.eye(11)[[gy]] * 5,
        }
        return out, (state[0] + 1,)


def test_call_pushes_and_return_restores_the_callers_state() -> None:
    net = CountingNet(
        [(MOVE, 0, 9, 0), (PICK, 0, 0, 0), (PLACE, 0, 9, 0), (END, 0, 0, 0), (END, 0, 0, 0)]
    )
    ex = NPIExecutor(net, ENC, batch=1, shield=False)
    ex.reset()
    obs = ENC.compact_obs(swap_task((1.0, 2.0), (5.0, 6.0), (9.0, 0.0)).initial_state, (9.0, 0.0))[
        None
    ]
    assert ex.act_batch(obs, np.array([0]))[0][0] == 0  # SWAP calls MOVE, MOVE picks A
    assert ex.act_batch(obs, np.array([0]))[0][:3] == (ENC.place_class, 9.0, 0.0)
    assert ex.act_batch(obs, np.array([0]))[0][0] == ENC.done_class  # MOVE ends, SWAP ends
    # SWAP stepped from 0, MOVE started from a zero state (pushed), then ran 0, 1, 2; SWAP's
    # second step saw its own state (1) restored, not MOVE's.
    assert net.seen_states == [0.0, 0.0, 1.0, 2.0, 1.0]


def test_a_trained_tiny_npi_drives_the_world(tmp_path: Path) -> None:
    from neuroplanner.data.dataset import save
    from neuroplanner.data.spec import TaskSpec
    from neuroplanner.evaluation.closed_loop import run_episodes, swap_condition
    from neuroplanner.evaluation.policies import NetworkPolicy
    from neuroplanner.networks.config import Architecture
    from neuroplanner.networks.model import ModelConfig
    from neuroplanner.online.planner import load_planner
    from neuroplanner.training.train import TrainConfig, train

    save(generate(GenConfig(episodes=40, seed=1)), tmp_path / "d")
    ds = load(tmp_path / "d")
    spec = TaskSpec.of_dataset(ds.meta, view="npi")
    train(
        ds,
        tmp_path / "r",
        ModelConfig.build(spec, Architecture(layers=1, units=16)),
        TrainConfig(batch_size=16, epochs=2),
        view="npi",
    )
    planner = load_planner(tmp_path / "r", batch=8)
    assert planner.npi is not None
    recs = run_episodes(
        NetworkPolicy(planner), swap_condition(FailureModel(0.2), 8, seed=0, budget=30)
    )
    assert sum(r.inapplicable for r in recs) == 0  # the shield holds for the NPI too
