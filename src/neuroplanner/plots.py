"""PNG plots: training curves (thesis Fig. 4.7-4.15) and closed-loop success against p."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from neuroplanner.io import PNG_METADATA, atomic_path

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def _plt() -> Any:  # matplotlib.pyplot, headless
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Figure, path: Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110, metadata=PNG_METADATA)
    _plt().close(fig)


def training_curves(history: list[dict], out_dir: Path, title: str = "") -> list[Path]:
    """One PNG per head: training and validation loss, and accuracy where the head has one."""
    plt = _plt()
    heads = sorted(
        {
            k.split("/")[1].rsplit("_", 1)[0]
            for k in history[0]
            if k.startswith("val/") and k != "val/mean_acc"
        }
    )
    epochs = [r["epoch"] for r in history]
    paths = []
    for head in heads:
        has_acc = f"val/{head}_acc" in history[0]
        fig, axes = plt.subplots(1, 2 if has_acc else 1, figsize=(9 if has_acc else 5, 3.2))
        axes = list(axes) if has_acc else [axes]
        for split, style in (("train", "-"), ("val", "--")):
            axes[0].plot(epochs, [r[f"{split}/{head}_loss"] for r in history], style, label=split)
            if has_acc:
                axes[1].plot(
                    epochs, [r[f"{split}/{head}_acc"] for r in history], style, label=split
                )
        axes[0].set_title(f"{head} loss")
        if has_acc:
            axes[1].set_title(f"{head} accuracy")
        for ax in axes:
            ax.set_xlabel("epoch")
            ax.legend()
        fig.suptitle(title)
        fig.tight_layout()
        path = Path(out_dir) / f"curves_{head}.png"
        _save(fig, path)
        paths.append(path)
    return paths


def success_vs_p(rows: list[dict], path: Path) -> None:
    """Closed-loop success rate (with its 95 % interval) against failure probability."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 3.6))
    for name in dict.fromkeys(r["planner"] for r in rows):
        rs = [r for r in rows if r["planner"] == name]
        ps = [r["p"] for r in rs]
        ax.errorbar(
            ps,
            [r["success"] for r in rs],
            yerr=[
                [r["success"] - r["ci_low"] for r in rs],
                [r["ci_high"] - r["success"] for r in rs],
            ],
            marker="o",
            capsize=3,
            label=name,
        )
    ax.set_xlabel("failure probability p")
    ax.set_ylabel("task success (%)")
    ax.set_ylim(-2, 102)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    _save(fig, path)
