"""The sizes a command may ask for: one check per verb, before any work or any file (issue 22).

A size whose memory or time cannot fit is refused with one line that names the flag and the
limit, instead of growing until the machine kills the process (or, for ``--threads``, until
torch segfaults and the machine's thread limit is spent for every other process). The limits,
also listed in ``docs/errors.md``:

- a swap or echo dataset: at most :data:`MAX_BYTES` of arrays (``GenConfig.validate``);
- a network: at most :data:`MAX_PARAMS` parameters, counted on torch's meta device;
- a rearrangement run's decisions (``--random-states``, ``--expert-episodes``, DAgger): at most
  :data:`MAX_BYTES` of decision records, estimated from the measured size of one record;
- ``--threads``: at most :data:`MAX_THREADS`; ``reproduce --seeds``: at most :data:`MAX_SEEDS`;
- ``rollout --episodes`` (and ``--baseline-episodes``): at most :data:`MAX_EPISODES`.

The limits are constants, not functions of this machine, so a config valid on one machine is
valid on every one (configs travel inside checkpoints).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from neuroplanner.errors import NeuroplannerError

MAX_BYTES = 4 << 30
"""the arrays of one dataset, or the decision records of one rearrangement run"""
MAX_PARAMS = 100_000_000
"""~1.2 GB with Adam's two moments: far past what these tasks need"""
MAX_THREADS = 256
"""torch CPU threads of one run (1,000,000 segfaulted torch after 40 s)"""
MAX_SEEDS = 100
"""``reproduce --seeds`` (1e9 reached 10 GB in 35 s listing the jobs)"""
MAX_EPISODES = 1_000_000
"""closed-loop episodes of one ``rollout`` condition"""
RANDOM_STATE_BYTES = 1_536
"""one random-state decision record (task, state, labels): 1.3 KB (bench/decision_bytes.py)"""
STEP_BYTES = 768
"""one decision record of an expert or DAgger episode: 0.6 KB measured"""


def check_threads(threads: int, flag: str = "--threads") -> None:
    """``threads`` in 1..:data:`MAX_THREADS`."""
    if not 1 <= threads <= MAX_THREADS:
        raise NeuroplannerError(f"{flag} must be in 1..{MAX_THREADS}, got {threads}")


def check_seeds(seeds: int) -> None:
    """``reproduce --seeds`` in 1..:data:`MAX_SEEDS`."""
    if not 1 <= seeds <= MAX_SEEDS:
        raise NeuroplannerError(f"--seeds must be in 1..{MAX_SEEDS}, got {seeds}")


def check_episodes(episodes: int, flag: str = "--episodes") -> None:
    """Closed-loop episodes in 1..:data:`MAX_EPISODES`."""
    if not 1 <= episodes <= MAX_EPISODES:
        raise NeuroplannerError(f"{flag} must be in 1..{MAX_EPISODES:,}, got {episodes}")


def check_decisions(
    random_states: int, episodes: int, max_cubes: int, budget: int, what: str = "the decisions"
) -> None:
    """Refuse a rearrangement run whose decision records would pass :data:`MAX_BYTES`: each
    random state is one record, each episode at most ``budget`` records (its step budget, the
    world's ``step_budget(max_cubes)``: passed in, as this module sits below every stage)."""
    need = random_states * RANDOM_STATE_BYTES + episodes * budget * STEP_BYTES
    if need > MAX_BYTES:
        raise NeuroplannerError(
            f"{what} of {random_states} random states and {episodes} episodes of up to "
            f"{max_cubes} cubes need up to {need / 2**30:.1f} GiB (at most {MAX_BYTES >> 30} "
            "GiB): ask for fewer --random-states, --expert-episodes or --dagger-episodes"
        )


def check_params(build: Callable[[], Any], flags: str) -> int:
    """Build the network on torch's meta device (nothing allocated) and refuse it past
    :data:`MAX_PARAMS`; the number of parameters."""
    import torch

    with torch.device("meta"):
        n = sum(p.numel() for p in build().parameters())
    if n > MAX_PARAMS:
        raise NeuroplannerError(
            f"the network would have {n:,} parameters (at most {MAX_PARAMS:,}): use a smaller "
            f"{flags}"
        )
    return int(n)


__all__ = [
    "MAX_BYTES",
    "MAX_EPISODES",
    "MAX_PARAMS",
    "MAX_SEEDS",
    "MAX_THREADS",
    "check_decisions",
    "check_episodes",
    "check_params",
    "check_seeds",
    "check_threads",
]
