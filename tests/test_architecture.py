"""The rooms of zerodyn import only rooms to their left, at module level and inside
functions alike.

errors → progress → files → params → symbolic → model → constraints → trajectories → plant → preflight →
control → simulation → task → iosys → analysis → studies → reporting → cli. An import
inside a function may reach to the right only for the plotting conveniences listed in
:data:`TO_THE_RIGHT` (``TaskResult.plot`` draws through ``zerodyn.reporting``), so that
analysis code never pulls in matplotlib at import. No two modules import each other,
directly or through others, except through a result object's conversion methods
(:data:`CONVERSIONS`).
"""

import ast
from pathlib import Path

ORDER = ["errors", "progress", "files", "params", "symbolic", "model", "constraints", "trajectories", "plant", "preflight", "control", "simulation",
         "task", "iosys", "analysis", "studies", "reporting", "cli"]
ROOT = Path(__file__).resolve().parents[1] / "zerodyn"

#: The documented imports to the right, (module, function, imported module): each a
#: ``plot`` convenience of a result object that draws with the reporting room.
TO_THE_RIGHT = {
    ("zerodyn.task", "plot", "zerodyn.reporting.figures"),
    ("zerodyn.analysis.along", "plot", "zerodyn.reporting.engine_figures"),
}


def room(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "zerodyn" or len(parts) < 2:
        return None
    return parts[1]


def imports(path: Path):
    """``(function, module)`` for every import of the file: ``function`` is the name of
    the innermost function around it, or None at module level (an ``if`` or ``try``
    at module level included)."""
    def visit(node, function):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.ImportFrom) and child.module and not child.level:
                yield function, child.module
            elif isinstance(child, ast.Import):
                for a in child.names:
                    yield function, a.name
            inner = (child.name if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef))
                     else function)
            yield from visit(child, inner)

    yield from visit(ast.parse(path.read_text(encoding="utf-8")), None)


def modules():
    """``(dotted name, room)`` of every module of the package (``__init__`` left out)."""
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT.parent).with_suffix("")
        name = ".".join(rel.parts)
        own = room(name)
        if own is not None and own != "__init__":
            yield path, name, own


def test_every_room_has_its_place():
    unplaced = sorted({own for _, _, own in modules()} - set(ORDER))
    assert not unplaced, f"rooms missing from ORDER: {unplaced}"


def test_rooms_import_only_to_their_left():
    bad, used = [], set()
    for path, name, own in modules():
        for function, mod in imports(path):
            other = room(mod)
            if other is None or other == own or other == "__init__":
                continue
            if ORDER.index(other) > ORDER.index(own):
                if function is not None and (name, function, mod) in TO_THE_RIGHT:
                    used.add((name, function, mod))
                    continue
                where = f"in {function}()" if function else "at module level"
                bad.append(f"{name}: imports {mod} {where}")
    assert not bad, "\n".join(bad)
    assert used == TO_THE_RIGHT, f"allowed but no longer used: {TO_THE_RIGHT - used}"


def test_importing_zerodyn_is_light():
    import subprocess
    import sys
    code = ("import sys, zerodyn, zerodyn.model, zerodyn.task; "
            "print('sympy' in sys.modules, 'matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False", "False"], out


#: A result object's conversions (to a dict, Markdown, HTML, console lines, the paper
#: comparison, a plot) may import the module that converts it, which imports the
#: object's class back: the one kind of cycle allowed.
CONVERSIONS = {"to_dict", "from_dict", "to_markdown", "to_html", "summary_lines",
               "comparison", "plot"}


def _module_graph():
    """module -> the package's modules it imports (anywhere in its text but inside a
    conversion method, :data:`CONVERSIONS`), ``zerodyn`` itself (the lazy public API)
    left out."""
    names = {}
    for path in ROOT.rglob("*.py"):
        name = ".".join(path.relative_to(ROOT.parent).with_suffix("").parts)
        names[name.removesuffix(".__init__")] = path
    graph = {}
    for name, path in names.items():
        deps = set()
        for function, mod in imports(path):
            if function in CONVERSIONS:
                continue
            deps.add(mod)
            deps.update(f"{mod}.{a}" for a in _imported_names(path, mod))
        graph[name] = {d for d in deps if d in names and d not in (name, "zerodyn")}
    return graph


def _imported_names(path: Path, module: str):
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module == module and not node.level:
            yield from (a.name for a in node.names)


def test_no_module_imports_itself_through_others():
    """No cycle of imports between modules (inside functions included): a cycle means
    two modules that can only be understood together, as control/outputs.py and
    control/flexible.py once were."""
    graph, index, low, stack, on, cycles = _module_graph(), {}, {}, [], set(), []

    def visit(v):                       # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert not cycles, cycles
