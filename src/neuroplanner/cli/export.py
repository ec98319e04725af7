"""``neuroplanner export``: the stepping model as ONNX, checked against torch."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "export the stepping model to ONNX"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run", type=Path, help="run directory or checkpoint")
    p.add_argument("--onnx", type=Path, required=True, help="ONNX file to write")


def run(a: argparse.Namespace) -> int:
    from neuroplanner.online.export import export_onnx

    info = export_onnx(a.run, a.onnx)
    print(
        f"wrote {a.onnx}: inputs {info['inputs']}, outputs {info['outputs']}, "
        f"max |onnx - torch| {info['max_abs_diff']:.2e}"
    )
    return 0
