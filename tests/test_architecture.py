"""The import rules of the package layout (DESIGN.md), read from the source with ``ast``.

* the generic QFT engine imports neither the arm (``qftlab.arm``) nor the faces
  (``qftlab.plotting``, ``qftlab.interactive``, ``qftlab.app``) nor the paper's numbers
  (``qftlab.paper``) or the batch runner; the arm imports no face;
* no import cycle among the modules of ``qftlab``;
* no module imports another module's underscore name (``from .x import _y`` or
  ``alias._y`` of an imported module); shared helpers live under public names in ``_poly``,
  ``_validate`` or another shared module;
* no ``noqa: E402``: imports sit at the top of each module;
* no function-local import of a ``qftlab`` module; a function-local import of another
  package only for an optional or heavy dependency, with a comment on its line.

The modules are parsed, not imported, so a rule broken behind an ``if`` is still seen.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from qftlab.io import REPO_ROOT

PACKAGE = REPO_ROOT / "qftlab"

#: The generic engine: any plant, any specs (the modules, and the subpackage qftlab.mimo).
ENGINE_MODULES = {"qftlab._validate", "qftlab._poly", "qftlab._plant_functions", "qftlab.io",
                  "qftlab.plant", "qftlab.templates", "qftlab.specs", "qftlab.bounds",
                  "qftlab.controllers", "qftlab.structures", "qftlab.analysis", "qftlab.design",
                  "qftlab.prefilter", "qftlab.step_choice", "qftlab.document",
                  "qftlab.design_check"}
#: What the engine may not import (prefixes).
ABOVE_ENGINE = ("qftlab.arm", "qftlab.plotting", "qftlab.interactive", "qftlab.app",
                "qftlab.app_page", "qftlab.paper", "qftlab.workbook")
FACES = ("qftlab.plotting", "qftlab.interactive", "qftlab.app", "qftlab.app_page")

#: Third-party packages a function may import locally: optional extras or heavy imports
#: that only one code path needs (each such line carries a comment).
OPTIONAL = {"ipywidgets", "IPython", "PIL", "voila", "tornado", "joblib",
            # the loop shaper's live chart and sliders (qftlab.interactive)
            "ipympl", "anywidget", "traitlets"}

#: Exceptions, each with its reason. bounds.py and specs.py belong to another work item
#: (exact margins, band specs) and are not edited here beyond the agreed renames; remove an
#: entry when its file is brought in line.
ALLOWED_PRIVATE = {
    ("qftlab.specs", "qftlab._validate", "_as_array"): "specs.py: another work item",
}
ALLOWED_LOCAL = {
    ("qftlab.bounds", "scipy.spatial"): "bounds.py: another work item",
    ("qftlab._validate", "control"): "the app's server (qftlab.app) validates its arguments "
                                     "with _validate and must not pay python-control's 2 s "
                                     "import before it binds its port",
}


@dataclass(frozen=True)
class Import:
    module: str      # the importing module
    target: str      # the imported module (absolute)
    names: tuple     # names taken from it (``from target import names``)
    line: int
    local: bool      # inside a function or class body
    text: str        # the source line


def module_name(path: Path) -> str:
    parts = path.relative_to(REPO_ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}
ENGINE = ENGINE_MODULES | {m for m in MODULES if m.split(".")[:2] == ["qftlab", "mimo"]}


def _resolve(module: str, is_package: bool, level: int, name: str | None) -> str:
    """Absolute module of a (relative) ``from`` import."""
    if level == 0:
        return name or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([name] if name else []))


def _source(module: str) -> str:
    return MODULES[module].read_text(encoding="utf-8")


def imports(module: str, source: str | None = None) -> list[Import]:
    """The imports of a module (or of ``source`` read as that module)."""
    source = _source(module) if source is None else source
    lines = source.splitlines()
    tree = ast.parse(source)
    top = {id(n) for n in tree.body}
    is_package = module in MODULES and MODULES[module].name == "__init__.py"
    out = []
    for node in ast.walk(tree):
        local = id(node) not in top
        if isinstance(node, ast.Import):
            for alias in node.names:
                out.append(Import(module, alias.name, (), node.lineno, local,
                                  lines[node.lineno - 1]))
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(module, is_package, node.level, node.module)
            names = tuple(a.name for a in node.names)
            out.append(Import(module, base, names, node.lineno, local, lines[node.lineno - 1]))
            for nm in names:  # ``from . import plotting``: the submodule itself
                if f"{base}.{nm}" in MODULES:
                    out.append(Import(module, f"{base}.{nm}", (), node.lineno, local,
                                      lines[node.lineno - 1]))
    return out


ALL = {m: imports(m) for m in MODULES}


def internal(imp: Import) -> bool:
    return imp.target == "qftlab" or imp.target.startswith("qftlab.")


def test_modules_are_found():
    assert {"qftlab.plant", "qftlab.arm.robot", "qftlab.arm.identify",
            "qftlab.plotting.nichols", "qftlab.mimo.plant_matrix"} <= set(MODULES)
    assert ENGINE_MODULES <= set(MODULES)


@pytest.mark.parametrize("module", sorted(ENGINE))
def test_engine_imports_nothing_above_it(module):
    bad = [f"line {i.line}: {i.target}" for i in ALL[module]
           if internal(i) and i.target.startswith(ABOVE_ENGINE)]
    assert not bad, f"{module} (engine) imports the arm, a face or the paper: {bad}"


@pytest.mark.parametrize("module", sorted(m for m in MODULES if m.startswith("qftlab.arm")))
def test_arm_imports_no_face(module):
    bad = [f"line {i.line}: {i.target}" for i in ALL[module]
           if internal(i) and i.target.startswith(FACES)]
    assert not bad, f"{module} imports a face: {bad}"


def _graph() -> dict[str, set[str]]:
    graph = {m: set() for m in MODULES}
    for m, imps in ALL.items():
        for i in imps:
            if internal(i) and i.target in MODULES and i.target != m:
                graph[m].add(i.target)
    # a submodule's import of its own package's __init__ is not a cycle with its siblings
    # only if __init__ does not import it back; keep every edge: the test sees real cycles
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle of the directed graph as a list of nodes, or None (iterative DFS)."""
    state = dict.fromkeys(graph, 0)  # 0 new, 1 on the stack, 2 done
    for root in graph:
        if state[root]:
            continue
        stack = [(root, iter(sorted(graph[root])))]
        path = [root]
        state[root] = 1
        while stack:
            node, children = stack[-1]
            for child in children:
                if state[child] == 1:
                    return path[path.index(child):] + [child]
                if state[child] == 0:
                    state[child] = 1
                    path.append(child)
                    stack.append((child, iter(sorted(graph[child]))))
                    break
            else:
                state[node] = 2
                stack.pop()
                path.pop()
    return None


def test_find_cycle_finds_one():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_no_import_cycle():
    cycle = find_cycle(_graph())
    assert cycle is None, f"import cycle: {' -> '.join(cycle)}"


def _module_aliases(module: str, tree: ast.Module) -> dict[str, str]:
    """Local names bound to qftlab modules by the module's imports (``from . import x as y``,
    ``import qftlab.x as y``)."""
    is_package = module in MODULES and MODULES[module].name == "__init__.py"
    out = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = _resolve(module, is_package, node.level, node.module)
            for a in node.names:
                if f"{base}.{a.name}" in MODULES:
                    out[a.asname or a.name] = f"{base}.{a.name}"
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name in MODULES and a.asname:
                    out[a.asname] = a.name
    return out


def private_uses(module: str, source: str | None = None) -> list[tuple[str, str, int]]:
    """(target module, underscore name, line) of every use of another module's private name
    in a module (or in ``source`` read as that module)."""
    source = _source(module) if source is None else source
    uses = []
    for i in imports(module, source):
        if internal(i) and i.target != module and i.target in MODULES:
            uses += [(i.target, n, i.line) for n in i.names
                     if n.startswith("_") and not n.startswith("__")
                     and f"{i.target}.{n}" not in MODULES]  # a shared private module
    tree = ast.parse(source)
    aliases = _module_aliases(module, tree)
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                and node.value.id in aliases and node.attr.startswith("_")
                and not node.attr.startswith("__") and aliases[node.value.id] != module):
            uses.append((aliases[node.value.id], node.attr, node.lineno))
    return uses


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_private_name_across_modules(module):
    bad = [f"line {line}: {target}.{name}" for target, name, line in private_uses(module)
           if (module, target, name) not in ALLOWED_PRIVATE]
    assert not bad, f"{module} uses another module's private names: {bad}"


def test_private_name_check_sees_both_forms():
    """The check catches ``from .x import _y`` and ``alias._y``, and lets a shared private
    module and a public name imported under a private alias pass (a planted source)."""
    planted = ("from . import bounds as b\nfrom . import _validate as V\n"
               "from .design import _range\nfrom .plant import check_samples as _cs\n"
               "x = b._signed_distance\ny = V.real\n")
    found = {(t, n) for t, n, _ in private_uses("qftlab.probe", planted)}
    assert found == {("qftlab.design", "_range"), ("qftlab.bounds", "_signed_distance")}


def test_allowed_exceptions_are_still_needed():
    """An exception that is no longer used is dropped from the list (it would hide a
    regression)."""
    used = {(m, t, n) for m in MODULES for t, n, _ in private_uses(m)}
    stale = set(ALLOWED_PRIVATE) - used
    assert not stale, f"remove these exceptions, nothing uses them any more: {stale}"
    local = {(i.module, i.target) for imps in ALL.values() for i in imps if i.local}
    assert not set(ALLOWED_LOCAL) - local


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_noqa_e402(module):
    text = MODULES[module].read_text(encoding="utf-8")
    bad = [n + 1 for n, line in enumerate(text.splitlines())
           if re.search(r"noqa\b[^\n]*E402", line)]
    assert not bad, f"{module}: imports below code (noqa: E402) at lines {bad}"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_function_local_imports(module):
    """No qftlab module is imported inside a function; other local imports are optional or
    heavy dependencies with a comment that says so."""
    bad = []
    for i in ALL[module]:
        if not i.local:
            continue
        if internal(i):
            bad.append(f"line {i.line}: {i.target} (a qftlab module: import it at the top)")
            continue
        if (module, i.target) in ALLOWED_LOCAL:
            continue
        top = i.target.split(".")[0]
        if top not in OPTIONAL:
            bad.append(f"line {i.line}: {i.target} (not an optional dependency)")
        elif not _commented(module, i.line):
            bad.append(f"line {i.line}: {i.target} (say why it is local, in a comment)")
    assert not bad, f"{module}: function-local imports: {bad}"


def _commented(module: str, line: int) -> bool:
    """A comment on the import's line, or just above the block of imports it belongs to."""
    lines = MODULES[module].read_text(encoding="utf-8").splitlines()
    k = line - 1
    if "#" in lines[k]:
        return True
    while k > 0 and lines[k - 1].strip().startswith(("import ", "from ")):
        k -= 1
    return k > 0 and lines[k - 1].strip().startswith("#")


def test_upward_and_local_imports_are_seen():
    """A planted engine source that imports the arm at the top and a sibling inside a
    function: both are found, relative imports resolved."""
    planted = ("from .arm import robot\nfrom . import plotting\n\n"
               "def f():\n    from .design import optimal_pid\n    return optimal_pid\n")
    found = imports("qftlab.analysis", planted)
    targets = {i.target for i in found if not i.local}
    assert {"qftlab.arm.robot", "qftlab.plotting"} <= targets
    assert any(i.target.startswith(ABOVE_ENGINE) for i in found if not i.local)
    assert [(i.target, i.local) for i in found if i.local] == [("qftlab.design", True)]


def test_the_app_server_imports_neither_the_engine_nor_python_control():
    """``python -m qftlab.app`` binds its port before its page's kernel starts; importing the
    server must not load python-control or the QFT engine (about 2 s on this machine), which
    only the page (qftlab.app_page, in the kernel) needs. Fails when an engine import is put
    back at the top of app.py or of a module it imports (e.g. _validate's python-control)."""
    code = ("import sys, qftlab.app; print(sorted(m for m in ('control', 'scipy', "
            "'qftlab.interactive', 'qftlab.bounds', 'qftlab.app_page') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=REPO_ROOT)
    assert out.stdout.strip() == "[]", out.stdout
