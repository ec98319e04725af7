"""One PNG of success against environment steps from ``bench/bench_rl.py`` JSONs.

Run:  python bench/plot_rl.py docs/rl-results/swap-*.json --out docs/rl-curve.png
Each JSON is one line, labelled ``world, method, policy`` unless ``--labels`` names them.
``--shipped DIR`` adds the shipped imitation model's point (``models/rearrange``: expert and
DAgger decisions in all, from its ``config.json``, against its recorded success at N 4, G 10,
p 0.2, q 0 in ``metrics.json``): its x is expert-labelled decisions, not environment steps.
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
    ap.add_argument("--shipped", type=Path, default=None, metavar="DIR")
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
    if a.shipped is not None:
        config = json.loads((a.shipped / "config.json").read_text())
        cells = json.loads((a.shipped / "metrics.json").read_text())["cells"]
        cell = next(c for c in cells if (c["n"], c["grid"], c["p"], c["q"]) == (4, 10, 0.2, 0))
        phases = config["record"]["phases"]
        x = phases[-1]["decisions"]
        label = (
            f"rearrange N 4: imitation + {len(phases) - 1} DAgger rounds "
            f"(shipped, x = {x:,} expert-labelled decisions)"
        )
        ax.plot([x], [100 * cell["success"]], marker="*", markersize=12, ls="", label=label)
    ax.set_xlabel("environment steps (imitation: expert-labelled decisions)")
    ax.set_ylabel("greedy success on test episodes (%)")
    ax.set_ylim(-3, 103)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(a.title, fontsize=9)
    _save(fig, a.out)


if __name__ == "__main__":
    main()
