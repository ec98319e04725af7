"""One PNG of success against environment steps and against one-core CPU seconds.

Run:  python bench/plot_rl.py docs/rl-results/swap-*.json --out docs/rl-curve.png
Each ``bench/bench_rl.py`` JSON is one line in both panels, labelled ``world, method, policy``
unless ``--labels`` names them (a label given twice is drawn in one colour, labelled once:
the seeds of one recipe). ``--shipped DIR`` adds the shipped imitation model's point
(``models/rearrange``: expert and DAgger decisions in all, from its ``config.json``, and its
training CPU seconds, against its recorded success at N 4, G 10, p 0.2, q 0 in
``metrics.json``): its x is expert-labelled decisions, not environment steps.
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
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 5.6), sharey=True)
    labels = a.labels or [None] * len(a.runs)
    colours: dict[str, str] = {}
    for path, given in zip(a.runs, labels, strict=True):
        run = json.loads(path.read_text())
        label = given or f"{run['world']}, {run['method']}, {run['policy']}"
        success = [100 * p["success"] for p in run["curve"]]
        marker = "o" if len(success) < 3 else "."
        for ax, key in zip(axes, ("steps", "cpu_s"), strict=True):
            x = [p[key] for p in run["curve"]]
            seen = label in colours
            kw = {"color": colours[label]} if seen else {"label": label}
            (line,) = ax.plot(x, success, marker=marker, lw=1.2, **kw)
            colours.setdefault(label, line.get_color())
    if a.shipped is not None:
        config = json.loads((a.shipped / "config.json").read_text())
        cells = json.loads((a.shipped / "metrics.json").read_text())["cells"]
        cell = next(c for c in cells if (c["n"], c["grid"], c["p"], c["q"]) == (4, 10, 0.2, 0))
        record = config["record"]
        x = record["phases"][-1]["decisions"]
        label = (
            f"rearrange N 4: imitation + {len(record['phases']) - 1} DAgger rounds "
            f"(shipped recipe; x = {x:,} expert-labelled decisions)"
        )
        for ax, xv in zip(axes, (x, record["cpu_seconds"]), strict=True):
            ax.plot([xv], [100 * cell["success"]], marker="*", ms=12, ls="", color="k", label=label)
            label = None
    axes[0].set_xlabel("environment steps (imitation: expert-labelled decisions)")
    axes[1].set_xlabel("one-core CPU seconds (training and its test episodes)")
    axes[0].set_ylabel("greedy success on test episodes (%)")
    for ax in axes:
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="lower center", ncol=2, fontsize=7)
    fig.suptitle(a.title, fontsize=9)
    fig.subplots_adjust(bottom=0.32, wspace=0.08)
    _save(fig, a.out)


if __name__ == "__main__":
    main()
