"""The rooms of zerodyn import only rooms to their left (module-level imports).

errors → progress → outputs → params → symbolic → model → trajectories → plant → preflight →
control → simulation → task → iosys → analysis → studies → reporting → cli. Imports inside functions are allowed to the right only
for the documented convenience methods (``TaskResult.plot`` draws through
``zerodyn.reporting``), so that analysis code never pulls in matplotlib at import.
"""

import ast
from pathlib import Path

ORDER = ["errors", "progress", "outputs", "params", "symbolic", "model", "trajectories", "plant", "preflight", "control", "simulation",
         "task", "iosys", "analysis", "studies", "reporting", "cli"]
ROOT = Path(__file__).resolve().parents[1] / "zerodyn"


def room(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "zerodyn" or len(parts) < 2:
        return None
    return parts[1]


def module_level_imports(path: Path):
    tree = ast.parse(path.read_text())
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.module:
            yield node.module
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield a.name


def test_rooms_import_only_to_their_left():
    bad = []
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT.parent).with_suffix("")
        own = room(".".join(rel.parts))
        if own is None or own == "__init__":
            continue
        for mod in module_level_imports(path):
            other = room(mod)
            if other is None or other == own or other == "__init__":
                continue
            if ORDER.index(other) > ORDER.index(own):
                bad.append(f"{rel}: imports {mod}")
    assert not bad, "\n".join(bad)


def test_importing_zerodyn_is_light():
    import subprocess
    import sys
    code = ("import sys, zerodyn, zerodyn.model, zerodyn.task; "
            "print('sympy' in sys.modules, 'matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False", "False"], out
