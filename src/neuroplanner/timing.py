"""Timings that hold on another machine: repeated runs, the spread, the machine and its load.

A single timing on a shared machine says little: another job can double it. Every figure the
benchmarks print is the median and the min-max over at least five runs, beside the machine
(cores, CPU model) and the load average before and after; a target counts as met only where
the *worst* run meets it.
"""

from __future__ import annotations

import os
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

MIN_RUNS = 5


@dataclass(frozen=True)
class Timing:
    """Repeated measurements of one quantity (seconds, microseconds, a ratio, ...)."""

    samples: tuple[float, ...]
    unit: str = "s"
    higher_is_better: bool = False
    """throughputs and speed-ups: True; durations: False"""

    @property
    def median(self) -> float:
        return statistics.median(self.samples)

    @property
    def low(self) -> float:
        return min(self.samples)

    @property
    def high(self) -> float:
        return max(self.samples)

    @property
    def worst(self) -> float:
        return self.low if self.higher_is_better else self.high

    def meets(self, target: float) -> bool:
        """True only if every run meets ``target`` (the worst one included)."""
        return self.worst >= target if self.higher_is_better else self.worst <= target

    def to_dict(self) -> dict:
        return {
            "median": _round(self.median),
            "min": _round(self.low),
            "max": _round(self.high),
            "runs": len(self.samples),
            "unit": self.unit,
            "samples": [_round(v) for v in self.samples],
        }

    def __str__(self) -> str:
        u = self.unit
        return (
            f"median {self.median:.4g} {u} (min {self.low:.4g}, max {self.high:.4g}, "
            f"{len(self.samples)} runs)"
        )


def claim(what: str, t: Timing, target: float) -> str:
    """``what: target met`` only where the worst run meets it, else what fell short."""
    sign = ">=" if t.higher_is_better else "<="
    if len(t.samples) < MIN_RUNS:
        return f"{what} {sign} {target} {t.unit}: not claimed ({len(t.samples)} runs < {MIN_RUNS})"
    verdict = "met" if t.meets(target) else "NOT met"
    return f"{what} {sign} {target} {t.unit}: {verdict} (worst run {t.worst:.4g}; {t})"


def repeat(
    fn: Callable[[], object], runs: int = MIN_RUNS, clock: Callable[[], float] = time.perf_counter
) -> Timing:
    """Seconds that ``fn()`` takes, ``runs`` times."""
    out = []
    for _ in range(runs):
        t0 = clock()
        fn()
        out.append(clock() - t0)
    return Timing(tuple(out))


def machine() -> dict:
    """What the numbers were measured on: cores, CPU model, load averages (1, 5, 15 min)."""
    return {
        "cores": os.cpu_count(),
        "cpu": _cpu_model(),
        "python": platform.python_version(),
        "load": [round(v, 2) for v in os.getloadavg()],
    }


def describe(m: dict) -> str:
    return f"{m['cores']} cores ({m['cpu']}), load {' '.join(map(str, m['load']))}"


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _round(v: float) -> float:
    return float(f"{v:.4g}")
