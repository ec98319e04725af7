"""Where the choice of arm mattered (issue 20): episodes on which the learned two-arm policy
gives a cube to another arm than the "nearest arm" rule does, and finishes in fewer ticks.

For each seed (task ``seed + i``, N cubes on a G x G table, the given split and p) it runs the
learned policy and ``nearest-arm`` on the same task and seed, and prints every episode where
their first differing tick gives some cube to a different arm and the learned policy ends
sooner: both joint-action sequences side by side and the board at the start; then how many
episodes go the other way (nearest-arm sooner).

Run: python bench/twoarms_arm_choice.py --model two-arms --cubes 4 --episodes 40 --show 2
"""

from __future__ import annotations

import argparse

from neuroplanner.baselines.twoarms import nearest_arm
from neuroplanner.online.twoarms import load_twoarms_planner
from neuroplanner.world.domain import cube_name
from neuroplanner.world.harness import Record, run_episode
from neuroplanner.world.twoarms import LEFT, Op, TwoArmsEnv
from neuroplanner.world.twoarms.env import board


def _arm_of(rec: Record) -> dict[int, list[str]]:
    """Which arm picked each cube, in order (a handed-over cube: both)."""
    out: dict[int, list[str]] = {}
    for joint in rec.actions:
        for arm, a in enumerate(joint):
            if a.kind is Op.PICK and a.cube is not None:
                out.setdefault(a.cube, []).append("left" if arm == LEFT else "right")
    return out


def _fmt(a: object) -> str:
    return str(a)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="two-arms", help="a two-arm model folder or shipped name")
    ap.add_argument("--cubes", type=int, default=4)
    ap.add_argument("--grid", type=int, default=10)
    ap.add_argument("--split", type=float, default=0.6)
    ap.add_argument("--p", type=float, default=0.0)
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--seed", type=int, default=50_000, help="episode i is seeded seed + i")
    ap.add_argument("--show", type=int, default=2, help="episodes printed in full")
    a = ap.parse_args()
    env = TwoArmsEnv(cubes=a.cubes, grid=a.grid, split=a.split, p=a.p)
    learned = load_twoarms_planner(a.model, env.domain)
    nearest = nearest_arm(env.domain)
    wins = losses = shown = 0
    for i in range(a.episodes):
        seed = a.seed + i
        mine = run_episode(env, learned, seed=seed, keep=True)
        near = run_episode(env, nearest, seed=seed, keep=True)
        arms_m, arms_n = _arm_of(mine), _arm_of(near)
        differ = sorted(c for c in set(arms_m) | set(arms_n) if arms_m.get(c) != arms_n.get(c))
        if near.success and (not mine.success or near.steps < mine.steps):
            losses += 1
        if not (mine.success and differ and (not near.success or mine.steps < near.steps)):
            continue
        wins += 1
        print(f"seed {seed}: learned {mine.steps} ticks, nearest-arm {near.steps} ticks; ", end="")
        print(
            "; ".join(
                f"cube {cube_name(c)}: learned {'+'.join(arms_m.get(c, ['-']))}, "
                f"nearest {'+'.join(arms_n.get(c, ['-']))}"
                for c in differ
            )
        )
        if shown < a.show:
            shown += 1
            assert mine.task is not None
            print(board(env.domain, mine.task, mine.states[0]))
            print(
                "goals: "
                + ", ".join(
                    f"{cube_name(c)} {tuple(int(v) for v in g)}"
                    for c, g in enumerate(mine.task.goal)
                )
            )
            head = f"{'learned: left':24} {'right':24} | {'nearest-arm: left':24} right"
            print(f"{'tick':>4}  {head}")
            for t in range(max(len(mine.actions), len(near.actions))):
                lm = mine.actions[t] if t < len(mine.actions) else ("", "")
                ln = near.actions[t] if t < len(near.actions) else ("", "")
                print(
                    f"{t + 1:>4}  {_fmt(lm[0]):24} {_fmt(lm[1]):24} | "
                    f"{_fmt(ln[0]):24} {_fmt(ln[1])}"
                )
            print()
    print(f"{wins} of {a.episodes} episodes: a different arm choice and fewer ticks")
    print(f"{losses} of {a.episodes} episodes: nearest-arm finishes sooner")


if __name__ == "__main__":
    main()
