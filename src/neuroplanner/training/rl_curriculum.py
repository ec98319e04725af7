"""A curriculum by success for the RL recipe: small tables until they are solved, then the mix.

Issue 21's recipe (MaskablePPO + RelCellNet on 8 sub-envs at N 2, 2, 3, 3, 4, 4, 4, 4) learns
N 4 only on the seeds whose exploration solves some tables before the policy drifts into
quitting (docs/rl.md, *Why seeds 1 and 2 quit*): with potential-based shaping every failing
episode is worth the same discounted return, so only a solved table moves the policy. The
curriculum trains every sub-env on a small table first (``stages``: N 1 or 2, where random
exploration or a short plateau solves tables), and moves to the next stage, the last being the
recipe's mix, once the training rollouts' success rate over the last ``window`` finished
episodes reaches ``threshold``.

:class:`Resizable` is the sub-env whose cube count can change: :meth:`Resizable.resize` asks
for a size, which takes effect at that sub-env's next reset (the episode in flight finishes on
its own table); the new env is seeded ``seeds[stage]`` at that first reset, so the run is the
same for the same seed. :class:`SuccessCurriculum` is the SB3 callback that counts the
rollouts' successes (``info["is_success"]`` of each finished episode) and resizes.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
from stable_baselines3.common.callbacks import BaseCallback

from neuroplanner.errors import NeuroplannerError

STAGE_SEED = 100_000  # stage k's new env of sub-env i (run seed s) is seeded k*STAGE_SEED+8s+i


class Resizable(gym.Wrapper):
    """A sub-env made by ``make(cubes)`` whose cube count can change between episodes.

    Every size must give the same spaces (``world.cell_wrappers.rl_cells`` does on one grid).
    """

    def __init__(self, make: Callable[[int], gym.Env], cubes: int) -> None:
        super().__init__(make(cubes))
        self.make, self.cubes = make, cubes
        self.pending: tuple[int, int] | None = None  # (cubes, seed of its first reset)

    def resize(self, cubes: int, seed: int) -> None:
        """From the next reset on, tables of ``cubes`` cubes, the first one seeded ``seed``."""
        self.pending = (cubes, seed)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        if self.pending is not None:
            cubes, seed = self.pending
            self.pending = None
            if cubes != self.cubes:
                env = self.make(cubes)
                if env.observation_space != self.env.observation_space:
                    raise NeuroplannerError(
                        f"a sub-env at {cubes} cubes has other spaces than at {self.cubes}: "
                        "the curriculum needs size-independent spaces (rl_cells)"
                    )
                self.env.close()
                self.env, self.cubes = env, cubes
        return self.env.reset(seed=seed, options=options)


def parse_stages(spec: str) -> list[tuple[int, float]]:
    """``"1:0.8,2:0.8"`` -> ``[(1, 0.8), (2, 0.8)]``: each stage's cube count (every sub-env)
    and the rollout success rate that ends it. One clear error for anything else."""
    out: list[tuple[int, float]] = []
    for part in spec.split(","):
        try:
            n, rate = part.split(":")
            stage = (int(n), float(rate))
        except ValueError:
            raise NeuroplannerError(
                f"--curriculum wants N:RATE[,N:RATE...] (e.g. 2:0.8), got {spec!r}"
            ) from None
        if stage[0] < 1 or not 0.0 < stage[1] <= 1.0:
            raise NeuroplannerError(
                f"--curriculum stage {part!r}: N must be >= 1 and RATE in (0, 1]"
            )
        out.append(stage)
    return out


class SuccessCurriculum(BaseCallback):
    """Resize ``envs`` stage by stage: ``stages[k]`` is the cube count of every sub-env in stage
    ``k`` and the rollout success rate (over the last ``window`` finished episodes of that
    stage) that ends it; after the last stage every sub-env ``i`` gets ``final[i]`` cubes.

    ``events`` records each switch: the stage it starts, the environment steps and the rate.
    The envs must already be at ``stages[0]``'s size (:func:`first_sizes`).
    """

    def __init__(
        self,
        envs: Sequence[Resizable],
        stages: Sequence[tuple[int, float]],
        final: Sequence[int],
        seed: int,
        window: int = 100,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if len(final) != len(envs):
            raise NeuroplannerError(f"{len(envs)} sub-envs but {len(final)} final sizes")
        self.envs, self.stages, self.final = list(envs), list(stages), list(final)
        self.seed, self.window, self.stage = seed, window, 0
        self.recent: deque[bool] = deque(maxlen=window)
        self.events: list[dict[str, Any]] = []

    def sizes(self, stage: int) -> list[int]:
        """The cube count of each sub-env in ``stage`` (``len(stages)``: the final mix)."""
        if stage < len(self.stages):
            return [self.stages[stage][0]] * len(self.envs)
        return list(self.final)

    def _on_step(self) -> bool:
        if self.stage >= len(self.stages):
            return True
        for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
            if done:
                self.recent.append(bool(info.get("is_success", False)))
        rate = sum(self.recent) / len(self.recent) if self.recent else 0.0
        if len(self.recent) == self.window and rate >= self.stages[self.stage][1]:
            self.advance(rate)
        return True

    def advance(self, rate: float) -> None:
        """Start the next stage: every sub-env resizes at its next reset."""
        self.stage += 1
        for i, (env, n) in enumerate(zip(self.envs, self.sizes(self.stage), strict=True)):
            env.resize(n, self.stage * STAGE_SEED + 8 * self.seed + i)
        self.recent.clear()
        event = {"stage": self.stage, "steps": self.num_timesteps, "rollout_success": rate}
        self.events.append(event | {"sizes": self.sizes(self.stage)})
        if self.verbose:
            print({"curriculum": self.events[-1]}, flush=True)


def first_sizes(stages: Sequence[tuple[int, float]], final: Sequence[int]) -> list[int]:
    """The cube count each sub-env starts at."""
    return [stages[0][0]] * len(final) if stages else list(final)
