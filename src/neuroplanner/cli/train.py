"""``neuroplanner train``: a planner network, for any task. The swap's defaults are the thesis's
§4.2.5 setup (a 3x50 LSTM, batch 4, Adam 1e-3, early stopping with patience 25).

One flag per config field across the tasks (``--seed``, ``--lr``, ``--batch`` mean the same
everywhere, each task with its own default); a flag the chosen ``--task`` has no field for is
refused in one line, exit 2."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from functools import cache
from pathlib import Path
from typing import Any

from neuroplanner.cli.flags import add_union_flags, flag_name, given
from neuroplanner.data.spec import VIEWS
from neuroplanner.errors import NeuroplannerError

HELP = "train a planner network (swap, rearrange, blocksworld or two-arms)"
TASKS = ("swap", "rearrange", "blocksworld", "two-arms")


@cache
def task_configs() -> dict[str, tuple[type, ...]]:
    """Each task's configs. The blocksworld's and the two arms' live beside their recipes, which
    import torch: they are imported when ``train`` parses, not when any other verb does."""
    from neuroplanner.networks.config import Architecture
    from neuroplanner.training.config import TrainConfig
    from neuroplanner.training.rearrange_config import RearrangeConfig
    from neuroplanner.training.stacking import StackTrainConfig
    from neuroplanner.training.twoarms import TwoArmTrainConfig

    return {
        "swap": (Architecture, TrainConfig),
        "rearrange": (RearrangeConfig,),
        "blocksworld": (StackTrainConfig,),
        "two-arms": (TwoArmTrainConfig,),
    }


def _named() -> dict[str, type]:
    """Every config once, named as ``--help`` names their defaults."""
    tc = task_configs()
    return {
        "swap-network": tc["swap"][0],
        "swap": tc["swap"][1],
        **{t: tc[t][0] for t in ("rearrange", "blocksworld", "two-arms")},
    }


PLAIN = {"data": ("swap", "rearrange"), "view": ("swap",), "resume": ("swap",)}
"""The flags that are no config field, and the tasks they apply to."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--task",
        default="swap",
        choices=TASKS,
        help="swap: a network on --data (the thesis); rearrange: an N-cube rearrangement "
        "planner on expert and DAgger decisions drawn from --seed, or read from --data (a "
        "`generate --task rearrange` dataset); blocksworld: the atoms encoder of the stacking "
        "world (models/blocksworld); two-arms: the two-arm policy (default: swap)",
    )
    p.add_argument(
        "--data", type=Path, default=argparse.SUPPRESS, help="dataset directory (swap, rearrange)"
    )
    p.add_argument("--out", type=Path, required=True, help="run directory to write")
    p.add_argument(
        "--view",
        default=argparse.SUPPRESS,
        choices=VIEWS,
        help="how a swap dataset is read: flat (one sequence per episode, the thesis) or npi "
        "(the hierarchical programs' execution traces, thesis §5.0.2) (default: flat; swap only)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        default=argparse.SUPPRESS,
        help="continue a killed run in --out (swap only)",
    )
    base = type(p)

    class _Lazy(base):  # type: ignore[valid-type,misc]
        """The task flags are added when this verb parses (see :func:`task_configs`)."""

        def parse_known_args(self, *args: Any, **kwargs: Any) -> Any:
            if not getattr(self, "_flags_added", False):
                self._flags_added = True
                add_union_flags(
                    self.add_argument_group("training (each task's own defaults)"), _named()
                )
            return super().parse_known_args(*args, **kwargs)

    p.__class__ = _Lazy


def configs(a: argparse.Namespace) -> tuple[Any, ...]:
    """The chosen task's configs, built by keyword from the flags given and their defaults;
    a flag the task has no field for is refused in one line."""
    task = a.task
    classes = task_configs()[task]
    names = {f.name for cls in classes for f in dataclasses.fields(cls)}
    opts = given(a, _named())
    plain = [k for k, tasks in PLAIN.items() if k in vars(a) and task not in tasks]
    wrong = sorted(k for k in opts if k not in names) + plain
    if wrong:
        flags = ", ".join(_flag(cls, n) for cls in classes for n in _fields(cls))
        own = ", ".join(flag_name(k) for k, tasks in PLAIN.items() if task in tasks)
        raise NeuroplannerError(
            f"{_flag_of(wrong[0])} does not apply to --task {task}; its flags: "
            f"{flags}{', ' + own if own else ''}"
        )
    return tuple(cls(**{k: v for k, v in opts.items() if k in _fields(cls)}) for cls in classes)


def _fields(cls: type) -> list[str]:
    return [f.name for f in dataclasses.fields(cls) if f.init]


def _flag(cls: type, name: str) -> str:
    """The flag a field has: ``--no-NAME`` for a bool that is on by default."""
    default = next(f.default for f in dataclasses.fields(cls) if f.name == name)
    return flag_name("no_" + name) if default is True else flag_name(name)


def _flag_of(name: str) -> str:
    for cls in _named().values():
        if name in _fields(cls):
            return _flag(cls, name)
    return flag_name(name)


def run(a: argparse.Namespace) -> int:
    built = configs(a)
    log = (lambda m: print(m, file=sys.stderr)) if sys.stderr.isatty() else (lambda m: None)
    if a.task == "rearrange":
        return _rearrange(a, built[0], log)
    if a.task == "blocksworld":
        from neuroplanner.training.stacking import train_to as stack_train_to

        rec = stack_train_to(a.out, built[0])
        print(f"saved {a.out} ({rec['train_seconds']} s, cpu {rec['cpu_seconds']} s)")
        return 0
    if a.task == "two-arms":
        from neuroplanner.training.twoarms import train_to as twoarms_train_to

        twoarms_train_to(a.out, built[0])
        print(f"wrote {a.out}")
        return 0
    data = getattr(a, "data", None)
    if data is None:
        raise NeuroplannerError("--data is required: a dataset directory from `generate`")
    from neuroplanner.training.train import train_run

    arch, train = built
    summary = train_run(
        data,
        a.out,
        arch,
        train,
        view=getattr(a, "view", "flat"),
        resume=getattr(a, "resume", False),
        progress=sys.stderr.isatty(),
    )
    shown = {k: round(v, 4) for k, v in summary["best"].items() if k.startswith("val/")}
    print(f"best epoch {summary['best_epoch']} of {summary['epochs']}: {shown}")
    print(f"wrote {a.out}/best.safetensors, metrics.csv and curves_*.png")
    return 0


def _rearrange(a: argparse.Namespace, cfg: Any, log: Any) -> int:
    from neuroplanner.training.rearrange import train_to

    record = train_to(a.out, cfg, log, data=getattr(a, "data", None))
    print(
        f"wrote {a.out}/weights.safetensors and config.json ({cfg.design}, seed {cfg.seed}, "
        f"{record['phases'][-1]['decisions']} decisions, {record['cpu_seconds']} s CPU)"
    )
    return 0
