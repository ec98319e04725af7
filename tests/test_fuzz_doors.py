"""Fuzzing the doors: random observations at every planner family and random checkpoint
headers at the one loader give a legal action or one ``NeuroplannerError``, never another
exception (issue 22's "done when"). Small example counts keep the suite fast."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from safetensors.torch import load_file, save_file

from neuroplanner.errors import NeuroplannerError
from neuroplanner.online.loader import load_policy
from neuroplanner.online.stacking import load_stack_policy
from neuroplanner.training.checkpoint import HEADER, shipped
from neuroplanner.world.rearrange import random_task
from neuroplanner.world.stacking.generate import random_task as random_stack_task

# derandomized: the same examples on every run, so CI is deterministic; raise max_examples
# (or drop derandomize) locally to search further
SETTINGS = settings(
    max_examples=60, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck)
)

# anything a caller might hand a planner: numbers of every kind, strings, None, nesting
ATOM = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**40), 2**40),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=4),
)
JUNK = st.recursive(
    ATOM,
    lambda inner: st.one_of(
        st.lists(inner, max_size=6),
        st.tuples(inner, inner),
        st.dictionaries(st.sampled_from(["positions", "held", "below", "state", "x"]), inner),
    ),
    max_leaves=12,
)


def _only_our_error(call: Any) -> Any:
    try:
        return call()
    except NeuroplannerError as e:
        assert "\n" not in str(e).strip(), str(e)
        return None


@pytest.fixture(scope="module")
def rearrange() -> Any:
    p = load_policy("rearrange")
    p.reset(random_task(p.domain, 4, np.random.default_rng(0)))
    return p


@pytest.fixture(scope="module")
def swap() -> Any:
    return load_policy("swap-memory")


@pytest.fixture(scope="module")
def stack() -> Any:
    p = load_stack_policy("blocksworld")
    p.reset(random_stack_task(5, np.random.default_rng(0)))
    return p


@SETTINGS
@given(obs=JUNK)
def test_the_rearrangement_planner_acts_or_refuses_in_one_line(rearrange: Any, obs: Any) -> None:
    _only_our_error(lambda: rearrange.act(obs))


@SETTINGS
@given(obs=st.one_of(JUNK, st.lists(ATOM, min_size=7, max_size=7)))
def test_the_swap_planner_acts_or_refuses_in_one_line(swap: Any, obs: Any) -> None:
    swap.reset()
    _only_our_error(lambda: swap.act(obs))


@SETTINGS
@given(obs=st.one_of(JUNK, st.lists(st.integers(-3, 6), min_size=5, max_size=5)))
def test_the_stacking_planner_acts_or_refuses_in_one_line(stack: Any, obs: Any) -> None:
    _only_our_error(lambda: stack.act(obs))


HEADERS = st.one_of(
    JUNK.map(json.dumps),
    st.text(max_size=40),
    st.dictionaries(
        st.sampled_from(["format", "family", "model", "train", "design", "config", "pointer"]),
        JUNK,
    ).map(json.dumps),
)


@pytest.mark.parametrize(
    "name, weights",
    [("rearrange", "weights.safetensors"), ("blocksworld", "weights.safetensors")],
)
def test_random_headers_load_or_are_refused_in_one_line(
    tmp_path: Path, name: str, weights: str
) -> None:
    src = shipped(name)
    tensors = load_file(str(src / weights))

    @SETTINGS
    @given(head=HEADERS)
    def one(head: str) -> None:
        d = tmp_path / "m"
        shutil.rmtree(d, ignore_errors=True)
        shutil.copytree(src, d)
        save_file(tensors, str(d / weights), metadata={HEADER: head})
        _only_our_error(lambda: load_policy(d))

    one()
