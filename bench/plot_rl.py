"""One PNG of success against environment steps and against one-core CPU seconds.

Run:  python bench/plot_rl.py docs/rl-results/swap-*.json --out docs/rl-curve.png
Each ``bench/bench_rl.py`` JSON is one line in both panels, labelled ``world, method, policy``
unless ``--labels`` names them (a label given twice is drawn in one colour, labelled once:
the seeds of one recipe). With ``--band`` the runs of one label are drawn as their mean and a
mean ± sd band instead: at every x where one of them has a point, each run counts with its
last point at or before x (a run that stopped early, at ``--stop-at``, carries its last value
forward; before its first point it does not count). ``--shipped DIR`` adds the shipped
imitation model's point (``models/rearrange``: expert and DAgger decisions in all, from its
``config.json``, and its training CPU seconds, against its recorded success at N 4, G 10,
p 0.2, q 0 in ``metrics.json``): its x is expert-labelled decisions, not environment steps.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path
from typing import Any

from neuroplanner.plots import _plt, _save


def band(
    runs: list[list[dict[str, Any]]], key: str
) -> tuple[list[float], list[float], list[float]]:
    """x, mean and sd of the success (%) of ``runs`` (their curves) over the union of their x,
    each run held at its last point at or before x."""
    xs = sorted({float(p[key]) for curve in runs for p in curve})
    mean, sd = [], []
    for x in xs:
        values = []
        for curve in runs:
            before = [p for p in curve if float(p[key]) <= x]
            if before:
                values.append(100 * float(before[-1]["success"]))
        mean.append(statistics.mean(values))
        sd.append(statistics.stdev(values) if len(values) > 1 else 0.0)
    return xs, mean, sd


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("--labels", nargs="+", help="one legend label per run, in order")
    ap.add_argument("--band", action="store_true", help="mean ± sd over the runs of a label")
    ap.add_argument("--logx", action="store_true", help="logarithmic x axes")
    ap.add_argument("--title", default="CubeSwap p 0.2, shaping cost, one seed")
    ap.add_argument("--shipped", type=Path, default=None, metavar="DIR")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 5.6), sharey=True)
    labels = a.labels or [None] * len(a.runs)
    groups: dict[str, list[list[dict[str, Any]]]] = {}
    for path, given in zip(a.runs, labels, strict=True):
        run = json.loads(path.read_text())
        label = given or f"{run['world']}, {run['method']}, {run['policy']}"
        groups.setdefault(label, []).append(run["curve"])
    for label, curves in groups.items():
        colour = None
        for ax, key in zip(axes, ("steps", "cpu_s"), strict=True):
            if a.band:
                x, m, s = band(curves, key)
                marker = "o" if len(x) < 3 else "."
                n = len(curves)
                (line,) = ax.plot(
                    x,
                    m,
                    marker=marker,
                    lw=1.4,
                    color=colour,
                    label=f"{label} ({n})",
                    drawstyle="steps-post",
                )
                colour = line.get_color()
                lo = [max(v - d, 0.0) for v, d in zip(m, s, strict=True)]
                hi = [min(v + d, 100.0) for v, d in zip(m, s, strict=True)]
                ax.fill_between(x, lo, hi, color=colour, alpha=0.18, step="post")
                continue
            for i, curve in enumerate(curves):
                success = [100 * p["success"] for p in curve]
                marker = "o" if len(success) < 3 else "."
                kw = {"label": label} if i == 0 and key == "steps" else {}
                x = [p[key] for p in curve]
                (line,) = ax.plot(x, success, marker=marker, lw=1.2, color=colour, **kw)
                colour = line.get_color()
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
    axes[0].set_xlabel("environment steps (imitation, DAgger: expert-labelled steps)")
    axes[1].set_xlabel("one-core CPU seconds (training and its test episodes)")
    axes[0].set_ylabel("greedy success on test episodes (%)")
    for ax in axes:
        ax.set_ylim(-3, 103)
        if a.logx:
            ax.set_xscale("log")
        ax.grid(alpha=0.3)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="lower center", ncol=2, fontsize=7)
    fig.suptitle(a.title, fontsize=9)
    fig.subplots_adjust(bottom=0.32, wspace=0.08)
    _save(fig, a.out)


if __name__ == "__main__":
    main()
