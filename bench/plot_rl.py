"""One PNG of success against environment steps from ``bench/bench_rl.py`` JSONs.

Run:  python bench/plot_rl.py docs/rl-results/swap-*.json --out docs/rl-curve.png
Each JSON is one line, labelled ``world, method, policy`` unless ``--labels`` names them.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from neuroplanner.plots import _plt, _save


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("--labels", nargs="+", help="one legend label per run, in order")
    ap.add_argument("--title", default="CubeSwap p 0.2, shaping cost, one seed")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    labels = a.labels or [None] * len(a.runs)
    for path, given in zip(a.runs, labels, strict=True):
        run = json.loads(path.read_text())
        steps = [p["steps"] for p in run["curve"]]
        success = [100 * p["success"] for p in run["curve"]]
        label = given or f"{run['world']}, {run['method']}, {run['policy']}"
        ax.plot(steps, success, marker="o" if len(steps) < 3 else ".", label=label)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("greedy success on test episodes (%)")
    ax.set_ylim(-3, 103)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(a.title, fontsize=9)
    _save(fig, a.out)


if __name__ == "__main__":
    main()
