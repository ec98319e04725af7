"""The folders are the pipeline: a module imports only from its own stage or those before it,
the world never imports torch, and no two modules import each other, however indirectly.
Every module of every subfolder (``world/panda/``, ``evaluation/rearrange/``, ...) counts, and so
does every import in it: inside functions and under ``if TYPE_CHECKING:`` too."""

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
    """Every module ``path`` imports anywhere in it (``from a import b`` names ``a`` and, when
    ``a.b`` is a module, ``a.b`` too)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


def _module(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module(f): f for f in sorted(ROOT.rglob("*.py"))}


def test_the_walk_sees_every_subfolder() -> None:
    assert "neuroplanner.world.panda.env" in MODULES
    assert "neuroplanner.evaluation.rearrange.loop" in MODULES


def test_every_module_imports_only_from_its_stage_or_earlier() -> None:
    wrong = []
    for name, f in MODULES.items():
        if name in ("neuroplanner", "neuroplanner.__main__"):  # the front doors: API and CLI
            continue
        parts = name.split(".")
        stage = parts[1] if len(parts) > 2 or f.name == "__init__.py" and len(parts) > 1 else ""
        rel = f.relative_to(ROOT).as_posix()
        for mod in _imports(f):
            got = mod.split(".")
            if stage == "world" and got[0] == "torch":
                wrong.append((rel, mod))
            if got[0] != "neuroplanner" or len(got) < 2 or got[1] not in STAGES:
                continue
            # a top-level module (io.py, errors.py, ...) comes before every stage
            later = not stage or (stage in STAGES and STAGES.index(got[1]) > STAGES.index(stage))
            if later and (rel, mod) not in ALLOWED:
                wrong.append((rel, mod))
    assert wrong == []


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle_counting_imports_inside_functions() -> None:
    graph = {m: {i for i in _imports(f) if i in MODULES and i != m} for m, f in MODULES.items()}
    assert _cycles(graph) == []


def test_the_cycle_check_sees_a_cycle_through_a_function_local_import(tmp_path: Path) -> None:
    a = tmp_path / "a.py"
    a.write_text("def f():\n    from neuroplanner.b import g\n")
    b = tmp_path / "b.py"
    b.write_text("from neuroplanner.a import f\n")
    graph = {"neuroplanner.a": _imports(a), "neuroplanner.b": _imports(b)}
    graph = {k: {i for i in v if i in graph} for k, v in graph.items()}
    assert _cycles(graph) == [["neuroplanner.a", "neuroplanner.b"]]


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
