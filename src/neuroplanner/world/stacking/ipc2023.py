"""The IPC 2023 learning-track Blocksworld tasks, regenerated from their published seeds.

The track's repository (``ipc2023-learning/benchmarks``, no licence, so nothing of it is
copied here) states how its tasks were drawn: for each of four sets, instance ``k`` has a size
that grows linearly from a first to a last size and a seed that starts at a given number and
grows by one per instance; each task seeds Python's ``random`` with its seed, draws a start
state and then a goal state, each by shuffling the blocks ``b1..bn`` and walking the shuffled
order, every next block starting a new tower with probability 1/10 (``randint(0, 9) == 0``),
else standing on the next one. This module makes the same draws from ``random.Random(seed)``
and writes the same text, so the tasks come out byte-identical to the published files (held by
the SHA-256 in ``data/ipc2023_blocksworld.json``; ``tests/test_stacking_ipc2023.py`` checks a few,
``neuroplanner.experiments.ipc2023`` all of them when a copy of the repository is at hand).

The 14 hand-written base cases of ``training/easy`` (``p01``–``p14``, 2–4 blocks) are not
drawn by the generator; their SHA-256 is kept, their text is not.

The same generator draws other seeds and sizes (up to 2,000 blocks and beyond) for the
benchmark's extra sizes and for training.
"""

from __future__ import annotations

import hashlib
import json
import random
from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path

from neuroplanner.io import write_text as atomic_write_text


@dataclass(frozen=True)
class IpcSet:
    """One of the four generated sets: instance ids ``first..last`` with sizes from
    ``min_blocks`` towards ``max_blocks`` and seeds ``seed, seed + 1, ...``."""

    folder: str
    min_blocks: int
    max_blocks: int
    first: int
    last: int
    seed: int

    def sizes(self) -> list[tuple[int, int, int]]:
        """``(instance id, blocks, seed)`` per instance, with the published size arithmetic."""
        step = float(self.max_blocks - self.min_blocks) / float(1 + self.last - self.first)
        return [
            (k, int(self.min_blocks + step * (k - self.first)), self.seed + k - self.first)
            for k in range(self.first, self.last + 1)
        ]


SETS = (
    IpcSet("training/easy", 5, 30, 15, 99, 42),
    IpcSet("testing/easy", 5, 30, 1, 30, 1007),
    IpcSet("testing/medium", 35, 150, 1, 30, 1007),
    IpcSet("testing/hard", 160, 500, 1, 30, 1007),
)
TEST_SETS = SETS[1:]


def _draw_state(rng: random.Random, n: int, goal: bool) -> list[str]:
    """The atoms of one drawn state, in the order the published files list them."""
    order = list(range(1, n + 1))
    rng.shuffle(order)
    lines = [] if goal else ["(arm-empty)"]
    lines.append(f"(clear b{order[0]})")
    for a, b in zip(order, order[1:], strict=False):
        if rng.randint(0, 9) == 0:
            lines += [f"(on-table b{a})", f"(clear b{b})"]
        else:
            lines.append(f"(on b{a} b{b})")
    lines.append(f"(on-table b{order[-1]})")
    return lines


def problem_text(blocks: int, instance_id: int, seed: int, folder: str = ".") -> str:
    """The problem file the track's generator writes for these arguments (``folder`` only
    appears in the file's first comment line)."""
    if blocks < 2:
        raise ValueError("the generator needs at least 2 blocks")
    rng = random.Random(seed)
    init = _draw_state(rng, blocks, goal=False)
    goal = _draw_state(rng, blocks, goal=True)
    sep = "\n    "
    objects = " ".join(f"b{i}" for i in range(1, blocks + 1))
    return (
        f";; blocks={blocks}, out_folder={folder}, instance_id={instance_id}, seed={seed}\n\n"
        f"(define (problem blocksworld-{instance_id:02})\n"
        f" (:domain blocksworld)\n"
        f" (:objects {objects} - object)\n"
        f" (:init {sep}{sep.join(init)})\n"
        f" (:goal  (and {sep}{sep.join(goal)})))\n"
    )


DOMAIN_TEXT = """\
; The 4-operator Blocksworld of the IPC (pickup, putdown, stack, unstack),
; written by neuroplanner with the predicate names of the IPC 2023 learning track.
(define (domain blocksworld)
  (:requirements :strips)
  (:predicates (clear ?x) (on-table ?x) (arm-empty) (holding ?x) (on ?x ?y))
  (:action pickup
    :parameters (?ob)
    :precondition (and (clear ?ob) (on-table ?ob) (arm-empty))
    :effect (and (holding ?ob) (not (clear ?ob)) (not (on-table ?ob)) (not (arm-empty))))
  (:action putdown
    :parameters (?ob)
    :precondition (holding ?ob)
    :effect (and (clear ?ob) (arm-empty) (on-table ?ob) (not (holding ?ob))))
  (:action stack
    :parameters (?ob ?underob)
    :precondition (and (clear ?underob) (holding ?ob))
    :effect (and (arm-empty) (clear ?ob) (on ?ob ?underob)
                 (not (clear ?underob)) (not (holding ?ob))))
  (:action unstack
    :parameters (?ob ?underob)
    :precondition (and (on ?ob ?underob) (clear ?ob) (arm-empty))
    :effect (and (holding ?ob) (clear ?underob) (not (on ?ob ?underob))
                 (not (clear ?ob)) (not (arm-empty)))))
"""


def task_name(folder: str, instance_id: int) -> str:
    """``testing/hard/p07.pddl``: the published file's path under ``blocksworld/``."""
    return f"{folder}/p{instance_id:02}.pddl"


def generated_tasks(sets: tuple[IpcSet, ...] = SETS) -> dict[str, str]:
    """Every generated task's text, by name (the base cases excluded)."""
    return {
        task_name(s.folder, k): problem_text(b, k, seed, s.folder)
        for s in sets
        for k, b, seed in s.sizes()
    }


def sha256(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


@cache
def reference() -> dict[str, object]:
    """The kept record: the SHA-256 of every published task, the sets' parameters, and the
    published reference costs with their source (``data/ipc2023_blocksworld.json``)."""
    text = resources.files("neuroplanner.world.stacking").joinpath("data/ipc2023_blocksworld.json")
    out: dict[str, object] = json.loads(text.read_text())
    return out


def best_known(name: str) -> int:
    """The best published cost for a test task: the smaller of the reference plan's cost and
    the IPC planners' best (where they solved it)."""
    ref = reference()
    costs = [ref["upper_bounds"][name]]  # type: ignore[index]
    ipc = ref["upper_bounds_from_ipc_planners"].get(name)  # type: ignore[attr-defined]
    if ipc is not None:
        costs.append(ipc)
    return int(min(costs))


def write_tasks(out: Path, sets: tuple[IpcSet, ...] = SETS) -> list[Path]:
    """Write ``domain.pddl`` and every generated task under ``out`` (never into the repo);
    returns the problem paths. Each text is checked against its kept SHA-256 first."""
    hashes: dict[str, str] = reference()["sha256"]  # type: ignore[assignment]
    paths = []
    atomic_write_text(out / "domain.pddl", DOMAIN_TEXT)
    for name, text in generated_tasks(sets).items():
        if hashes.get(name) not in (None, sha256(text)):
            raise AssertionError(f"{name}: regenerated text differs from the published task")
        p = out / name
        p.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(p, text)
        paths.append(p)
    return paths
