"""The package: ``import dynagen`` as the front door, and the shape of the imports inside ``src/dynagen``.

The front door's import checks run in fresh interpreters: this process has imported sympy long before.

The import graph is read with ``ast`` from every module of ``src/dynagen``: relative and absolute
``dynagen`` imports, at module level and inside functions alike. A deferred import still makes the importing
module depend on the imported one; deferring one end of a circle is the usual way a circle is hidden rather
than removed (``codegen.emit`` imported ``authoring`` inside a function), so both count. Importing
``dynagen.a.b`` runs ``dynagen.a``'s ``__init__`` first: that package is an edge too, unless it encloses the
importer (then it is initialized before the importer runs). The front door's own imports are by name
(``importlib.import_module`` over ``dynagen._RUNTIME``, and ``dynagen.authoring``) and are added as edges of
``dynagen``. Other imports by a computed name (the course's experiment registry, a sweep's locator) are
not seen.
"""

from __future__ import annotations

import ast
import importlib
import json
import pkgutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import dynagen

from _repo import ROOT

SRC = ROOT / "src" / "dynagen"

#: What no part of the front door may import (the runtime is small and light).
HEAVY = ("sympy", "jinja2", "matplotlib")

#: Python outside the tests that uses the package: the package itself, the benchmarks, the derivations.
NOT_TESTS = (ROOT / "src" / "dynagen", ROOT / "benchmarks", ROOT / "derivations")

#: Private names still imported across modules, in files other changes owned while this check was added
#: (``file``, ``module imported from``, ``name``): each is an interface that wants a public name and a docstring.
PRIVATE_IMPORTS_LEFT: set = set()


def _run(code: str) -> dict:
    """Run ``code`` in a fresh interpreter; it prints one JSON object as its last line."""
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


# =================================================================================================== front door
def test_import_dynagen_imports_no_runtime_and_the_front_door_nothing_heavy():
    """``import dynagen`` imports none of the runtime; touching the front door imports the runtime only."""
    got = _run(f"""
        import json, sys
        heavy = {HEAVY!r} + ("numpy", "casadi", "scipy")
        import dynagen
        at_import = [m for m in heavy if m in sys.modules] + sorted(m for m in sys.modules if m.startswith("dynagen."))
        names = dynagen.__all__
        for name in names:
            getattr(dynagen, name)
        after = [m for m in {HEAVY!r} + ("dynagen.authoring",) if m in sys.modules]
        print(json.dumps(dict(at_import=at_import, after=after, names=len(names), casadi="casadi" in sys.modules)))
    """)
    assert got["at_import"] == [], f"import dynagen imported {got['at_import']}"
    assert got["after"] == [], f"the front door imported {got['after']}"
    # The names were resolved (so the runtime was imported), not looked up on an empty door.
    assert got["names"] > 20 and got["casadi"]


def test_star_import_gives_the_runtime_without_sympy():
    got = _run("""
        import json, sys
        from dynagen import *
        print(json.dumps(dict(sympy="sympy" in sys.modules, model=Model.__module__, track=track.__module__,
                              path=Path.__module__, error=DynagenError.__module__)))
    """)
    assert got == {"sympy": False, "model": "dynagen.model", "track": "dynagen.simulate",
                   "path": "dynagen.trajectories", "error": "dynagen.errors"}


def test_the_authoring_api_is_imported_when_touched():
    got = _run("""
        import json, sys
        import dynagen as dg
        before = ["dynagen.authoring" in sys.modules, "sympy" in sys.modules]
        System, derive = dg.System, dg.derive
        import dynagen.authoring as authoring
        print(json.dumps(dict(before=before, sympy="sympy" in sys.modules,
                              same=[System is authoring.System, derive is authoring.derive],
                              listed=[n in dir(dg) for n in ("System", "derive")])))
    """)
    assert got == {"before": [False, False], "sympy": True, "same": [True, True], "listed": [True, True]}


def test_a_submodule_asked_for_by_name_is_imported_without_the_runtime():
    """``from dynagen import findings`` asks the package for the name first; that must not import CasADi."""
    got = _run("""
        import json, sys
        from dynagen import findings
        print(json.dumps(dict(module=findings.__name__, casadi="casadi" in sys.modules)))
    """)
    assert got == {"module": "dynagen.findings", "casadi": False}


def test_simulate_is_the_function_whichever_import_came_first():
    """The submodule ``dynagen.simulate`` and the front door's ``simulate`` share a name; the name is the
    function, also when the submodule was imported before the front door was touched."""
    got = _run("""
        import json, sys
        from dynagen.simulate import track
        import dynagen as dg
        module = sys.modules["dynagen.simulate"]
        print(json.dumps(dict(function=dg.simulate is module.simulate, track=dg.track is track)))
    """)
    assert got == {"function": True, "track": True}


def test_the_front_door_is_every_runtime_module_s_all():
    """Each name is the object its module exports, none is listed twice (a later star import would shadow an
    earlier one), and a module's new public name (a law added to ``dynagen.laws``) is offered by itself."""
    names = dynagen.__all__
    assert len(names) == len(set(names)), sorted(n for n in names if names.count(n) > 1)
    listed = []
    for module_name in dynagen._RUNTIME:
        module = importlib.import_module(f"dynagen.{module_name}")
        for name in module.__all__:
            assert getattr(dynagen, name) is getattr(module, name), f"dynagen.{name} is not {module_name}.{name}"
        listed += module.__all__
    assert names == listed
    wanted = {"Model", "simulate", "track", "simulate_batch", "Controller", "Path", "sinusoids", "DynagenError",
              "DynagenWarning", "AuthoringError", "SimulationError", "ComputedTorque", "ApproximateLinearization"}
    assert wanted <= set(names), sorted(wanted - set(names))
    assert "System" not in names and "derive" not in names, "a star import would import sympy"


def test_no_front_door_name_hides_a_submodule():
    """A front-door name that is also a submodule's would make ``dynagen.<name>`` one or the other by import
    order; only a runtime module that exports its own name (``simulate``) may, and the front door wins."""
    submodules = {m.name for m in pkgutil.iter_modules(dynagen.__path__)}
    clashes = {n for n in dynagen.__all__ if n in submodules}
    assert clashes == {n for n in dynagen._RUNTIME if n in importlib.import_module(f"dynagen.{n}").__all__}
    assert "simulate" in clashes
    assert dynagen.simulate is sys.modules["dynagen.simulate"].simulate


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="module 'dynagen' has no attribute 'no_such_name'"):
        dynagen.no_such_name
    assert not hasattr(dynagen, "_private") and not hasattr(dynagen, "__no_such_dunder__")
    assert dynagen.__version__ == "0.1.0"


# =============================================================================================== import graph
def _module_name(path: Path) -> str:
    return ".".join(("dynagen", *path.relative_to(SRC).with_suffix("").parts)).removesuffix(".__init__")


MODULES = {_module_name(p): p for p in sorted(SRC.rglob("*.py"))}


def _package_of(module: str) -> str:
    return module if MODULES[module].name == "__init__.py" else module.rpartition(".")[0]


def _absolute(node: ast.ImportFrom, module: str) -> str:
    if not node.level:
        return node.module or ""
    base = _package_of(module).split(".")
    base = base[:len(base) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def _encloses(package: str, module: str) -> bool:
    return module.startswith(package + ".")


def _import_edges() -> dict:
    """``{importer: {imported: "file:line"}}`` over the package's own modules."""
    edges: dict = {m: {} for m in MODULES}

    def add(importer, target, where):
        # Every package on the way to the target runs first, unless it encloses the importer. The target
        # itself counts even when it encloses the importer: a name read from a package that is still
        # initializing (`from dynagen import Model` in a module the front door imports) is a circle.
        parts = target.split(".")
        for k in range(1, len(parts)):
            package = ".".join(parts[:k])
            if package in MODULES and not _encloses(package, importer):
                edges[importer].setdefault(package, where)
        if target in MODULES and target != importer:
            edges[importer].setdefault(target, where)

    for module, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            where = f"{path.relative_to(ROOT)}:{getattr(node, 'lineno', 0)}"
            if isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name.split(".")[0] == "dynagen":
                        add(module, alias.name, where)
            elif isinstance(node, ast.ImportFrom):
                source = _absolute(node, module)
                if source.split(".")[0] != "dynagen":
                    continue
                for alias in node.names:
                    # `from package import submodule` imports the submodule; any other name is read from source.
                    sub = f"{source}.{alias.name}"
                    add(module, sub if sub in MODULES else source, where)
    # The front door imports its modules by name (PEP 562), when first touched.
    for name in (*dynagen._RUNTIME, "authoring"):
        edges["dynagen"].setdefault(f"dynagen.{name}", "src/dynagen/__init__.py (by name)")
    return edges


def _cycles(edges: dict) -> list:
    """One cycle through each strongly connected group of modules (Tarjan), as a list of modules."""
    index, low, stack, on_stack, groups = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(set(group))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    cycles = []
    for group in groups:
        start = min(group)
        # Breadth-first within the group from `start` back to it: the shortest circle through it.
        paths = {start: [start]}
        frontier = [start]
        while frontier and start not in [w for v in frontier for w in edges[v]]:
            nxt = []
            for v in frontier:
                for w in sorted(edges[v]):
                    if w in group and w not in paths:
                        paths[w] = paths[v] + [w]
                        nxt.append(w)
            frontier = nxt
        last = next(v for v in frontier if start in edges[v])
        cycles.append(paths[last] + [start])
    return cycles


def test_the_import_graph_is_read():
    # The graph is what the circle test stands on; an empty one would pass it on nothing.
    edges = _import_edges()
    assert "dynagen.codegen.files" in edges["dynagen.model"]
    assert "dynagen.codegen" in edges["dynagen.model"]           # the package on the way runs first
    assert "dynagen.codegen.emit" in edges["dynagen.authoring"]  # an import inside a function counts
    assert "dynagen" not in edges["dynagen.model"]               # the enclosing package does not
    assert "dynagen.simulate" in edges["dynagen"]                # the front door's import by name
    assert _cycles({"a": {"b": ""}, "b": {"c": ""}, "c": {"a": ""}, "d": {"a": ""}}) == [["a", "b", "c", "a"]]


def test_no_import_circle():
    edges = _import_edges()
    shown = []
    for cycle in _cycles(edges):
        steps = [f"{a} -> {b} ({edges[a][b]})" for a, b in zip(cycle, cycle[1:])]
        shown.append("\n  ".join(steps))
    assert not shown, "import circles:\n  " + "\n\n  ".join(shown)


# ========================================================================================== private names
def _dotted(node) -> list | None:
    """``a.b.c`` of a chain of attribute reads on a name, as ``["a", "b", "c"]``; None for anything else."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    return [node.id, *reversed(parts)] if isinstance(node, ast.Name) else None


def _is_private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _private_imports_in(file: str, module: str | None, text: str) -> set:
    """``(file, module, name)`` for each private name (``_x``) that the source ``text`` of ``file`` (the module
    ``module``, None outside the package) takes from another dynagen module: ``from m import _x``, a private
    module (``dynagen.m._x``) imported either way, or ``m._x``, ``Obj._x``, ``dynagen.m._x`` read on a name
    it imported."""
    found = set()
    tree = ast.parse(text)
    imported = {}   # local name -> the dynagen module it is, or that it came from
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            source = _absolute(node, module) if node.level else (node.module or "")
            if source.split(".")[0] != "dynagen" or source == module:
                continue
            hidden = [p for p in source.split(".") if _is_private(p)]
            if hidden:
                found.add((file, source, hidden[0]))
            for alias in node.names:
                if _is_private(alias.name):
                    found.add((file, source, alias.name))
                sub = f"{source}.{alias.name}"
                imported[alias.asname or alias.name] = sub if sub in MODULES else source
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] != "dynagen":
                    continue
                hidden = [p for p in alias.name.split(".") if _is_private(p)]
                if hidden:
                    found.add((file, alias.name, hidden[0]))
                if alias.asname:
                    imported[alias.asname] = alias.name
                else:
                    imported["dynagen"] = "dynagen"
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _is_private(node.attr):
            chain = _dotted(node.value)
            if chain and chain[0] in imported:
                source = ".".join([imported[chain[0]], *chain[1:]])
                if source != module:
                    found.add((file, source, node.attr))
    return found


def _private_imports() -> set:
    found = set()
    for folder in NOT_TESTS:
        for path in sorted(folder.rglob("*.py")):
            module = _module_name(path) if path.is_relative_to(SRC) else None
            found |= _private_imports_in(path.relative_to(ROOT).as_posix(), module, path.read_text(encoding="utf-8"))
    return found


def test_the_private_import_scan_sees_each_form():
    # What the two tests below stand on: a scan that saw nothing would let them pass on nothing.
    code = textwrap.dedent("""
        import dynagen
        import dynagen.laws as laws
        from dynagen import trajectories as tj
        from dynagen.simulate import _initial, __all__ as names
        from . import control
        from ._hidden import x
        from .robot import DeltaRobot, _smallest

        laws._gain(1)
        tj._GridProgram()
        dynagen.model._import_file(1)
        control._fixing_settings
        DeltaRobot._check
        self._own = names
    """)
    assert _private_imports_in("f.py", "dynagen.systems.delta.exciting", code) == {
        ("f.py", "dynagen.laws", "_gain"),
        ("f.py", "dynagen.trajectories", "_GridProgram"),
        ("f.py", "dynagen.simulate", "_initial"),
        ("f.py", "dynagen.model", "_import_file"),
        ("f.py", "dynagen.systems.delta.control", "_fixing_settings"),
        ("f.py", "dynagen.systems.delta._hidden", "_hidden"),
        ("f.py", "dynagen.systems.delta.robot", "_smallest"),
        ("f.py", "dynagen.systems.delta.robot", "_check"),
    }


def test_no_private_name_is_imported_across_modules():
    """A module's private names stay in it; one that another module needs is an interface (a public name, a
    docstring). The imports in PRIVATE_IMPORTS_LEFT aside, which the next test holds to account."""
    new = sorted(_private_imports() - PRIVATE_IMPORTS_LEFT)
    assert not new, "private names imported across modules:\n" + "\n".join(f"{f}: {n} from {m}" for f, m, n in new)


def test_no_private_name_is_imported_across_modules_at_all():
    assert not _private_imports(), sorted(_private_imports())
