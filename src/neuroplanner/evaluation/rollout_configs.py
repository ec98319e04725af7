"""The rollout configs of the rearrangement and two-arm worlds (the swap's is
:class:`~neuroplanner.evaluation.closed_loop.RolloutConfig`): one frozen dataclass per world,
its fields exactly the ``neuroplanner rollout`` flags that world takes, with its own defaults.
:mod:`neuroplanner.evaluation.worlds` registers them and runs them."""

from __future__ import annotations

from dataclasses import dataclass, field

SWAP_WORLDS: tuple[str, ...] = ("grid", "panda", "panda-notidy", "panda-obstacles")
SWAP_WORLDS += ("panda-obstacles-nofeedback", "panda-pushed", "panda-camera", "panda-camera-pushed")
SWAP_WORLDS += ("panda-random", "panda-camera-random")
PANDA_REARRANGE: tuple[str, ...] = ("panda", "panda-notidy", "panda-notidy-between")
PANDA_REARRANGE += ("panda-obstacles", "panda-obstacles-cycle", "panda-unspaced", "panda-camera")
PANDA_REARRANGE += ("panda-pushed", "panda-random", "panda-camera-random")
WORLD_NAMES = tuple(
    dict.fromkeys((*SWAP_WORLDS, *PANDA_REARRANGE, "rearrange", "rearrange-continuous", "two-arms"))
) + ("two-pandas",)


@dataclass(frozen=True)
class RearrangeRollout:
    """A grid rearrangement rollout (``--world rearrange``); every field is a flag."""

    episodes: int = 1000
    """episodes per condition"""
    p: float = 0.2
    """failure probability per primitive attempt"""
    disturb: float = 0.0
    """probability q per step that a cube on the table is moved elsewhere"""
    cubes: int = 4
    """N cubes"""
    grid: int = 10
    """the G x G grid"""
    budget: int | None = None
    """step budget per episode (none: 20 N + 100)"""
    seed: int = 7_000_000  # the harness's EVAL_SEED (tests/test_cli_rearrange.py holds it)
    """seed of episode 0 (episode i is seeded seed + i)"""
    traces: int = 2
    """print this many failing traces"""
    sweep_cubes: bool = False
    """success at --p/--disturb for N = 2 .. 128 and batch-1 latency against N, as the PNG --plot"""


@dataclass(frozen=True)
class ContinuousRollout:
    """A rearrangement rollout in the continuous domain [0,1]^2 (``--world
    rearrange-continuous``); every field is a flag."""

    episodes: int = 1000
    """episodes per condition"""
    p: float = 0.2
    """failure probability per primitive attempt"""
    disturb: float = 0.0
    """probability q per step that a cube on the table is moved elsewhere"""
    cubes: int = 4
    """N cubes"""
    grid: int = 10
    """the cell width 1/G"""
    seed: int = 8_000_000  # rearrange_continuous.EVAL_SEED (tests/test_cli_rearrange.py)
    """seed of episode 0 (episode i is seeded seed + i)"""
    traces: int = 2
    """print this many failing traces"""


@dataclass(frozen=True)
class PandaRearrangeRollout:
    """A rearrangement on the simulated Panda (``--world panda...`` with a rearrangement
    model; needs pybullet); every field is a flag."""

    episodes: int = 1000
    """episodes per condition"""
    p: float = 0.2
    """failure probability per primitive attempt"""
    disturb: float = 0.0
    """probability q per step that a cube is shoved through the simulator (0: the world's own)"""
    cubes: int = 4
    """N cubes"""
    seed: int = 10_000
    """seed of episode 0 (episode i is seeded seed + i)"""
    baseline: tuple[str, ...] = ()
    """comma list of baselines to run beside it: expert, pyperplan"""
    baseline_episodes: int = 20
    """episodes for the slow pyperplan baseline"""
    world: str = field(default="panda", metadata={"choices": PANDA_REARRANGE})
    """which Panda world"""


@dataclass(frozen=True)
class TwoArmsRollout:
    """Two arms on one table (``--world two-arms``, or a two-arm model; run by the harness's
    scalar loop over ``neuroplanner/TwoArms-v0``); every field is a flag."""

    episodes: int = 200
    """episodes per condition"""
    p: float = 0.2
    """failure probability per primitive attempt"""
    disturb: float = 0.0
    """probability q per tick that a cube on the table is moved elsewhere"""
    cubes: int = 4
    """N cubes"""
    grid: int = 10
    """the G x G table"""
    split: float = 0.6
    """the share of the columns each arm reaches (0.5: no overlap, 1: both reach all)"""
    budget: int | None = None
    """tick budget per episode (none: 20 N + 100)"""
    seed: int = 0
    """seed of episode 0 (episode i is seeded seed + i; training draws at 10,000,000 and up)"""
