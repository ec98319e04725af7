"""Every published experiment as a named config: ``thesis`` (ch. 4 and App. A.1, beside the
thesis's figures), ``beyond`` (the designs compared for near-perfect closed-loop success) and
the follow-ups; :mod:`neuroplanner.experiments.registry` names them and reproduces them."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from neuroplanner.data.dataset import (
    GenConfig,
)


@dataclass(frozen=True, kw_only=True)
class Metric:
    """A number to report: where it sits in the evaluation, and what the thesis says."""

    label: str
    path: tuple[str, str]
    thesis: str = ""


@dataclass(frozen=True, kw_only=True)
class Experiment:
    name: str
    section: str
    gen: GenConfig
    model: dict
    train: dict = field(default_factory=dict)
    metrics: tuple[Metric, ...] = ()
    view: str = "flat"
    group: str = "thesis"
    closed_loop: tuple[float, ...] = ()
    """failure probabilities of the closed-loop rollouts (discrete swap models only)"""
    closed_episodes: int = 2000
    stress: bool = False

    @property
    def run_key(self) -> str:
        parts = [asdict(self.gen), self.model, self.train]
        blob = json.dumps(parts + ([self.view] if self.view != "flat" else []), sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:10]

    def with_seed(self, seed: int) -> Experiment:
        """The same experiment trained with another seed (its data unchanged); its own seed
        gives the experiment itself, so seed ``gen.seed`` reuses the single-seed run."""
        return self if seed == self.gen.seed else replace(self, train={**self.train, "seed": seed})

    @property
    def batchable(self) -> bool:
        """Whether its seeds can train as one batched model (training/batched.py)."""
        m = self.model
        return (
            self.view == "flat"
            and m.get("core", "lstm") in ("lstm", "mlp")
            and not m.get("pointer")
            and not m.get("compare")
        )

    @property
    def eval_key(self) -> str:
        blob = json.dumps(
            [self.run_key, self.closed_episodes, self.closed_loop, self.stress, self.group]
        )
        return hashlib.sha256(blob.encode()).hexdigest()[:10]


def _swap(
    p: float,
    continuous: bool = False,
    augment: float = 0.0,
    limit=(0, 1, 2, 3, 4, 5),
    seed: int = 1,
    episodes: int = 3000,
) -> GenConfig:
    return GenConfig(
        continuous=continuous, p=p, augment=augment, limit_cases=limit, seed=seed, episodes=episodes
    )


def _lstm(layers: int, units: int = 50) -> dict:
    return {"core": "lstm", "layers": layers, "units": units}


def _acc(where: str, key: str, label: str, thesis: str = "") -> Metric:
    return Metric(label=label, path=(where, key), thesis=thesis)


ACT = "action acc. (test, %)"
ARGS = "args acc. all steps (test, %)"
CELL = "args within one cell (test, %)"
CLOSED = "closed-loop success p 0.2 (%)"
ECHO_GEN: dict[str, Any] = {"episodes": 3000, "maxlen": 20, "delay": 3, "seed": 1}
ECHO_TRAIN = {"epochs": 20, "batch_size": 16}


def _echo(name: str, section: str, metric: Metric) -> Experiment:
    return Experiment(
        name=name,
        section=section,
        gen=GenConfig(task=name, **ECHO_GEN),
        model=_lstm(1),
        train=ECHO_TRAIN,
        metrics=(metric,),
    )


def _disc(
    name: str, section: str, gen: GenConfig, model: dict, train: dict, metrics: tuple[Metric, ...]
) -> Experiment:
    closed = _acc("closed_p0.2", "success", CLOSED, "not measured")
    return Experiment(
        name=name,
        section=section,
        gen=gen,
        model=model,
        train=train,
        metrics=(*metrics, closed),
        closed_loop=(0.2,),
    )


# The validation accuracy of the error-prone runs sits on a plateau (~91 %) for 10-20 epochs
# before the network learns to recover; a patience of 10 would stop it there.
PLATEAU = 25
THESIS_TRAIN = {"patience": PLATEAU}
THESIS = [
    _echo("echo", "A.1.1", _acc("test", "mean_abs_error", "mean abs. error", "~2 sig. figures")),
    _echo(
        "echo-single",
        "A.1.1",
        _acc("test", "mean_abs_error", "mean abs. error", "comparable to A.1.1"),
    ),
    _echo("echo-discrete", "A.1.2", _acc("test", "accuracy", "accuracy (%)", "100")),
    Experiment(
        name="echo-variable",
        section="A.1.3",
        gen=GenConfig(task="echo-variable", **ECHO_GEN),
        model=_lstm(1),
        train={"epochs": 60, "batch_size": 16},
        metrics=(_acc("test", "accuracy", "accuracy (%)", "100"),),
    ),
    Experiment(
        name="continuous-errfree",
        section="4.2.2",
        gen=_swap(0.0, continuous=True),
        model=_lstm(1),
        train={"epochs": 30, "monitor": "all"},
        metrics=(
            _acc("test", "action_acc", ACT, "learned"),
            _acc("test", "args_within_cell_pct", CELL, "approximate"),
        ),
    ),
    Experiment(
        name="continuous-p0.2",
        section="4.2.3",
        gen=_swap(0.2, continuous=True),
        model=_lstm(1),
        train={"epochs": 30, "patience": PLATEAU},
        metrics=(
            _acc("test", "action_acc", ACT, "worse than 4.2.2"),
            _acc("test", "args_within_cell_pct", CELL, "quite off"),
        ),
    ),
    _disc(
        "discrete-errfree",
        "4.2.4",
        _swap(0.0),
        _lstm(1),
        {"epochs": 15, "monitor": "all"},
        (_acc("test", "action_acc", ACT, "~100"), _acc("test", "args_acc_all_steps", ARGS, "~100")),
    ),
    _disc(
        "discrete-p0.2-1x50",
        "4.2.5",
        _swap(0.2),
        _lstm(1),
        THESIS_TRAIN,
        (
            _acc("test", "action_acc", ACT, "< 97.3"),
            _acc("test", "args_acc_all_steps", ARGS, "< 99.5"),
        ),
    ),
    _disc(
        "discrete-p0.2-3x50",
        "4.2.5",
        _swap(0.2),
        _lstm(3),
        THESIS_TRAIN,
        (
            _acc("test", "action_acc", ACT, "97.3"),
            _acc("test", "args_acc_all_steps", ARGS, "99.5"),
            _acc("test", "args_acc_place_steps", "args acc. place steps (test, %)", "not reported"),
        ),
    ),
    _disc(
        "discrete-p0.2-5x50",
        "4.2.5",
        _swap(0.2),
        _lstm(5),
        THESIS_TRAIN,
        (
            _acc("test", "action_acc", ACT, "collapses"),
            _acc("test", "args_acc_all_steps", ARGS, "one head diverges"),
        ),
    ),
    _disc(
        "augment-first-pick",
        "4.2.6",
        _swap(0.2, augment=0.05, limit=(0,)),
        _lstm(3),
        THESIS_TRAIN,
        (_acc("test", "action_acc", ACT, "~97"),),
    ),
    _disc(
        "augment-all",
        "4.2.6",
        _swap(0.2, augment=0.05),
        _lstm(3),
        THESIS_TRAIN,
        (_acc("test", "action_acc", ACT, "~97"),),
    ),
    Experiment(
        name="long-1x50",
        section="4.2.7",
        gen=_swap(0.2),
        model=_lstm(1),
        train=THESIS_TRAIN,
        metrics=(_acc("long", "action_acc", "action acc. (long set, %)", "85"),),
    ),
    Experiment(
        name="long-3x50",
        section="4.2.7",
        gen=_swap(0.2),
        model=_lstm(3),
        train=THESIS_TRAIN,
        metrics=(_acc("long", "action_acc", "action acc. (long set, %)", "91"),),
    ),
]

BIG = _swap(0.2, augment=0.05, seed=11, episodes=100_000)  # free data: 100k episodes + limits
CLOSED_P = (0.2, 0.45, 0.6)
BEYOND_METRICS = (
    _acc("stepwise_test", "step_acc", "step acc. §4.2.5 test (%)"),
    _acc("stepwise_long", "step_acc", "step acc. long set (%)"),
    *(_acc(f"closed_p{p}", "success", f"success p {p} (%)") for p in CLOSED_P),
    *(_acc(f"closed_p{p}", "ci_low", f"95% low p {p}") for p in CLOSED_P),
    _acc("closed_p0.6", "steps_over_expert", "steps / expert p 0.6"),
    _acc("stress", "success", "stress success (%)"),
)


MEMORY = {"core": "mlp", "layers": 2, "units": 256, "memory": True}
FAST = {"epochs": 12, "batch_size": 128, "schedule": "cosine", "patience": 100}


def _beyond(name: str, gen: GenConfig, model: dict, train: dict, view: str = "flat") -> Experiment:
    return Experiment(
        name=name,
        section="beyond",
        gen=gen,
        model=model,
        train=train,
        metrics=BEYOND_METRICS,
        view=view,
        group="beyond",
        closed_loop=CLOSED_P,
        closed_episodes=10_000,
        stress=True,
    )


BEYOND = [
    _beyond("thesis-lstm", _swap(0.2), _lstm(3), THESIS_TRAIN),
    _beyond(
        "lstm-more-data",
        BIG,
        _lstm(3),
        {"epochs": 10, "batch_size": 16, "patience": 100},
    ),
    _beyond(
        "npi",
        _swap(0.2, seed=11, episodes=20_000),
        _lstm(1, 128),
        {"epochs": 20, "batch_size": 64, "schedule": "cosine", "patience": 100},
        view="npi",
    ),
    _beyond(
        "memory-mlp",
        BIG,
        {"core": "mlp", "layers": 2, "units": 256, "memory": True},
        {"epochs": 25, "batch_size": 128, "schedule": "cosine", "patience": 100},
    ),
    _beyond("memory-pointer", BIG, {**MEMORY, "pointer": True}, FAST),
    _beyond(
        "memory-pointer-compare",
        BIG,
        {**MEMORY, "pointer": True, "compare": True},
        {**FAST, "epochs": 4},
    ),
]
# Follow-ups, in no group (run by name): echo-variable reaches 100 % in 2 of 5 seeds at the
# default patience of 10 (A.1.3's 60 epochs); is that patience or the seed?
FOLLOW_UPS = [
    replace(
        next(e for e in THESIS if e.name == "echo-variable"),
        name="echo-variable-patience25",
        train={"epochs": 60, "batch_size": 16, "patience": 25},
    ),
]
