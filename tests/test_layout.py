"""The folders are the pipeline: a module imports only from its own stage or those before it,
and the world never imports torch (lazy imports inside functions count too)."""

import ast
from pathlib import Path

import neuroplanner

STAGES = [
    "world",
    "data",
    "networks",
    "training",
    "online",
    "baselines",
    "evaluation",
    "experiments",
    "cli",
]
# No known exceptions: the compact observation format (world/encoding.py) lives in world/,
# where the Gymnasium env that emits it is.
ALLOWED: set[tuple[str, str]] = set()
ROOT = Path(neuroplanner.__file__).parent


def _imports(path: Path) -> set[str]:
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


def test_every_module_imports_only_from_its_stage_or_earlier() -> None:
    wrong = []
    for f in sorted(ROOT.glob("*/*.py")):
        stage, rel = f.parent.name, f.relative_to(ROOT).as_posix()
        for mod in _imports(f):
            parts = mod.split(".")
            if stage == "world" and parts[0] == "torch":
                wrong.append((rel, mod))
            later = (
                parts[0] == "neuroplanner"
                and len(parts) > 1
                and parts[1] in STAGES
                and STAGES.index(parts[1]) > STAGES.index(stage)
            )
            if later and (rel, mod) not in ALLOWED:
                wrong.append((rel, mod))
    assert wrong == []


def test_building_every_verbs_flags_does_not_import_torch() -> None:
    """`neuroplanner VERB --help` stays fast: the configs it reads its flags from are torch-free."""
    import os
    import subprocess
    import sys

    code = "import sys; from neuroplanner.cli import build_parser; build_parser(); "
    code += "print('torch' in sys.modules)"
    env = {**os.environ, "PYTHONPATH": str(ROOT.parent)}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert done.returncode == 0 and done.stdout.strip() == "False", done.stderr
