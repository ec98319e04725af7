"""Flags from config dataclasses: the docstring is the help, configs come back by keyword."""

import argparse
import dataclasses

import pytest

from neuroplanner.cli.flags import add_flags, build, field_docs
from neuroplanner.data.dataset import GenConfig
from neuroplanner.evaluation.closed_loop import RolloutConfig
from neuroplanner.networks.config import Architecture
from neuroplanner.training.config import TrainConfig

CONFIGS = [GenConfig, Architecture, TrainConfig, RolloutConfig]


def _parser(*classes: type) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="t",
        exit_on_error=False,
        formatter_class=lambda prog: argparse.HelpFormatter(prog, width=10_000),  # no wrapping
    )
    seen: set[str] = set()
    for cls in classes:  # in a shared parser a name (--seed, --p) belongs to the first config
        add_flags(p, cls, exclude=seen)
        seen |= {f.name for f in dataclasses.fields(cls)}
    return p


@pytest.mark.parametrize("cls", CONFIGS)
def test_every_flag_has_its_fields_docstring_and_the_defaults_round_trip(cls: type) -> None:
    docs = field_docs(cls)
    assert {f.name for f in dataclasses.fields(cls)} == set(docs)  # every field documented
    p = _parser(cls)
    help_text = " ".join(p.format_help().split())
    for f in dataclasses.fields(cls):
        assert docs[f.name] in help_text, f.name
    assert build(cls, p.parse_args([])) == cls()


def test_values_of_every_kind_parse_into_the_config() -> None:
    p = _parser(GenConfig, TrainConfig, RolloutConfig)
    flags = "--split 0.5/0.25/0.25 --limit-cases 0,3 --continuous --weights action=1,arg_x=0.5"
    flags += " --no-shield --baseline expert,pyperplan --script FS. --lr 0.01"
    a = p.parse_args(flags.split(" "))
    gen = build(GenConfig, a)
    train = build(TrainConfig, a, exclude=["seed"])
    roll = build(RolloutConfig, a, exclude=["seed", "episodes", "p"])
    assert gen.split == (0.5, 0.25, 0.25) and gen.limit_cases == (0, 3) and gen.continuous
    assert train.weights == (("action", 1.0), ("arg_x", 0.5)) and train.lr == 0.01
    assert not roll.shield and roll.baseline == ("expert", "pyperplan") and roll.script == "FS."


@pytest.mark.parametrize(
    "argv", [["--split", "0.5/0.5"], ["--limit-cases", "0,x"], ["--core", "transformer"]]
)
def test_bad_values_are_usage_errors(argv: list[str]) -> None:
    p = _parser(GenConfig, Architecture)
    with pytest.raises(argparse.ArgumentError):
        p.parse_args(argv)


def test_a_new_field_is_a_new_flag() -> None:
    @dataclasses.dataclass(frozen=True)
    class Extra:
        cubes: tuple[int, ...] = (2,)
        """how many cubes, e.g. 1,4"""
        world: str = dataclasses.field(default="grid", metadata={"choices": ("grid", "panda")})
        """which world to roll out in"""

    a = _parser(Extra).parse_args(["--cubes", "1,4", "--world", "panda"])
    assert build(Extra, a) == Extra(cubes=(1, 4), world="panda")
    assert "which world to roll out in" in _parser(Extra).format_help()
