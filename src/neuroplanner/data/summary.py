"""Dataset summaries for ``neuroplanner show``: counts, length histogram, failure statistics."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from neuroplanner.data.dataset import Dataset, load, swap_episode
from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.render import board, listing


def summarize_dataset(ds: Dataset) -> dict:
    """Counts per split, episode-length histogram and failure statistics, as plain data."""
    meta = ds.meta
    out = {
        "task": meta["task"],
        "episodes": meta["episodes"],
        "splits": {k: hi - lo for k, (lo, hi) in meta["splits"].items()},
        "seed": meta["seed"],
        "config": meta["config"],
        **meta.get("counts", {}),
    }
    if not ds.spec.is_swap:
        return out
    a = ds.arrays
    lengths = np.asarray(a["length"]).astype(int)
    values, counts = np.unique(lengths, return_counts=True)
    failed = np.asarray(a["failed"]) & np.asarray(a["mask"])
    act = np.asarray(a["action"])
    enc = ds.spec.encoding
    picks = (act >= 0) & (act < enc.place_class)
    places = act == enc.place_class
    out.update(
        {
            "length": {
                "min": int(lengths.min()),
                "mean": round(float(lengths.mean()), 3),
                "max": int(lengths.max()),
                "histogram": {int(v): int(c) for v, c in zip(values, counts, strict=True)},
            },
            "failures": {
                "per_episode_mean": round(float(failed.sum(1).mean()), 3),
                "episodes_without": int((failed.sum(1) == 0).sum()),
                "pick_failure_rate": round(float(failed[picks].mean()), 4),
                "place_failure_rate": round(float(failed[places].mean()), 4),
            },
            "steps": int(np.asarray(a["mask"]).sum()),
        }
    )
    return out


def format_summary(s: dict) -> str:
    lines = [
        f"task {s['task']}  episodes {s['episodes']}  "
        f"(train {s['splits']['train']} / val {s['splits']['val']} / test {s['splits']['test']})"
        f"  seed {s['seed']}",
    ]
    cfg = s["config"]
    dom = "continuous" if cfg["continuous"] else f"{cfg['grid']}x{cfg['grid']} grid"
    lines.append(f"domain {dom}  p {cfg['p']}  maxlen {cfg['maxlen']}")
    if "length" in s:
        ln, f = s["length"], s["failures"]
        lines.append(
            f"steps {s['steps']}  length min {ln['min']} mean {ln['mean']} max {ln['max']}  "
            f"dropped over-long {s['dropped_overlong']}  limit cases {s['limit_cases']}"
        )
        lines.append(
            f"failures per episode {f['per_episode_mean']}  without {f['episodes_without']}"
            f"  pick failure rate {f['pick_failure_rate']}  place {f['place_failure_rate']}"
        )
        peak = max(ln["histogram"].values())
        lines.append("length histogram:")
        for v, c in ln["histogram"].items():
            lines.append(f"  {v:>3} {'#' * max(1, round(40 * c / peak))} {c}")
    return "\n".join(lines)


def format_episode(ds: Dataset, i: int, boards: bool = True) -> str:
    ep = swap_episode(ds, i)
    task = ep["task"]
    dom = ds.spec.domain
    head = f"episode {i}: {len(ep['actions'])} steps"
    if task is not None:
        a0, b0, tmp = (_pos(p) for p in (task.start[0], task.start[1], task.temp))
        head += f", A0 {a0}, B0 {b0}, temp {tmp}"
    parts = [head, listing(ep["actions"], ep["failed"])]
    if boards:
        parts += ["initial board:", board(dom, ep["states"][0], task.temp if task else None)]
        parts += ["final board (before Done):", board(dom, ep["states"][-1])]
    return "\n".join(parts)


def show(
    data: Path, *, episode: int | None = None, plot: Path | None = None, as_json: bool = False
) -> tuple[str, list[Path]]:
    """What ``neuroplanner show`` prints (the summary, as text or JSON, and an episode) and the
    files it wrote (the length histogram)."""
    from neuroplanner.io import check_out_file

    if plot is not None:
        check_out_file(plot, "--plot")
    ds = load(data)
    s = summarize_dataset(ds)
    if episode is not None and not 0 <= episode < ds.meta["episodes"]:
        raise NeuroplannerError(f"episode {episode} out of range 0..{ds.meta['episodes'] - 1}")
    if as_json:
        text = json.dumps(s, indent=2)
    else:
        text = format_summary(s)
        if episode is not None and ds.spec.is_swap:
            text += "\n" + format_episode(ds, episode)
    written = []
    if plot is not None and "length" in s:
        plot_lengths(s, plot)
        written.append(plot)
    return text, written


def plot_lengths(s: dict, path: Path) -> None:
    """A bar chart of the episode-length distribution."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from neuroplanner.io import PNG_METADATA, atomic_path

    hist = s["length"]["histogram"]
    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.bar(list(hist), list(hist.values()), color="#3a6ea5")
    ax.set_xlabel("episode length (steps, Done included)")
    ax.set_ylabel("episodes")
    ax.set_title(f"lengths, p = {s['config']['p']}, maxlen {s['config']['maxlen']}")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110, metadata=PNG_METADATA)
    plt.close(fig)


def _pos(p: tuple[float, float]) -> str:
    return "(" + ",".join(str(int(v)) if float(v).is_integer() else f"{v:.3f}" for v in p) + ")"
