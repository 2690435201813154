"""The package's shape: subpackages whose imports point down the data flow, no import cycle,
short modules, a small top level that imports nothing heavy, and no compatibility shims."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

import pdpso

PACKAGE = Path(pdpso.__file__).resolve().parent
#: the largest module, in lines
MAX_LINES = 600
#: the longest module docstring, in lines: what a module holds and why (measurements and past
#: runs belong in docs/design.md or the guide's Performance section)
MAX_DOCSTRING = 40
#: the most names the top level exports
MAX_TOP_LEVEL = 25
#: each subpackage's rank in the data flow: a module may import only from its own rank or lower
RANKS = {
    "exceptions": 0,
    "checks": 0,
    "display": 0,
    "files": 0,
    "values": 0,
    "memory": 0,
    "model": 1,
    "optimizers": 1,
    "sim": 2,
    "tuning": 3,
    "plots": 4,
    "viz": 4,
    "paper": 5,
    "validation": 5,
    "cli": 6,
    "__main__": 6,
}


def modules() -> dict[str, Path]:
    """Dotted name -> file of every module of the package."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = modules()
#: modules still to be split or cleaned, each by its own change; strict: a fixed one must leave
TOO_LONG = {}
WITH_SHIMS = {}


def cases(known: set[str]) -> list:
    mark = pytest.mark.xfail(strict=True, reason="to be fixed")
    return [pytest.param(m, marks=mark if m in known else ()) for m in sorted(MODULES)]


def imports_at_load(path: Path) -> set[str]:
    """The pdpso modules a module imports when it is loaded (not inside functions, not under
    ``TYPE_CHECKING``)."""
    tree = ast.parse(path.read_text())
    found: set[str] = set()

    def visit(body: list[ast.stmt]) -> None:
        for node in body:
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                continue
            if isinstance(node, ast.Import):
                found.update(a.name for a in node.names if a.name.startswith("pdpso"))
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                if node.module.startswith("pdpso"):
                    for alias in node.names:
                        sub = f"{node.module}.{alias.name}"
                        found.add(sub if sub in MODULES else node.module)
            elif isinstance(node, ast.If | ast.Try):
                visit(node.body)
                visit(node.orelse)
                for handler in getattr(node, "handlers", []):
                    visit(handler.body)

    visit(tree.body)
    return found


GRAPH = {name: imports_at_load(path) for name, path in MODULES.items()}


def rank(module: str) -> int:
    parts = module.split(".")
    return RANKS[parts[1]] if len(parts) > 1 else -1


def test_every_subpackage_has_a_rank():
    tops = {name.split(".")[1] for name in MODULES if "." in name}
    assert tops <= set(RANKS), sorted(tops - set(RANKS))


@pytest.mark.parametrize("module", sorted(GRAPH))
def test_imports_point_down(module: str):
    """``optimizers`` never imports ``sim``, ``model`` never imports ``sim`` or ``tuning``, ..."""
    upward = sorted(m for m in GRAPH[module] if m != "pdpso" and rank(m) > rank(module))
    assert not upward, f"{module} imports {upward} from above its stage"


def test_no_import_cycle():
    state: dict[str, int] = {}
    stack: list[str] = []

    def walk(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(GRAPH.get(node, ())):
            if nxt not in GRAPH or nxt == "pdpso":
                continue
            # importing pdpso.a.b runs pdpso.a first; a package importing its own modules is
            # how a subpackage exports them, not a cycle
            if node.startswith(nxt + "."):
                continue
            if state.get(nxt) == 1:
                cycle = [*stack[stack.index(nxt) :], nxt]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if nxt not in state:
                walk(nxt)
        stack.pop()
        state[node] = 2

    for name in sorted(GRAPH):
        if name not in state:
            walk(name)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_modules_are_short(module: str):
    lines = len(MODULES[module].read_text().splitlines())
    assert lines <= MAX_LINES, f"{module}: {lines} lines"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_module_docstrings_are_short(module: str):
    doc = ast.get_docstring(ast.parse(MODULES[module].read_text()), clean=False) or ""
    assert len(doc.splitlines()) <= MAX_DOCSTRING, f"{module}: {len(doc.splitlines())} lines"


def test_readme_layout_names_every_module():
    """README's Layout section is the module map: it names every module of the tree."""
    readme = (PACKAGE.parent / "README.md").read_text()
    layout = readme[readme.index("## Layout") :]
    named = set(re.findall(r"`([a-z_]+)/?`", layout))
    missing = sorted(
        name
        for name in MODULES
        if name != "pdpso"
        and name.rsplit(".", 1)[-1] not in named | {"__main__"}
        and "findings." not in name
    )
    assert not missing, f"README's Layout does not name {missing}"


def test_top_level_is_small_and_complete():
    assert len(pdpso.__all__) <= MAX_TOP_LEVEL
    for name in pdpso.__all__:
        assert getattr(pdpso, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'Sine'"):
        pdpso.Sine  # noqa: B018  (reached as pdpso.sim.Sine)


def test_subpackages_export_names_that_exist():
    import importlib

    for sub in ("model", "sim", "tuning", "optimizers", "paper"):
        module = importlib.import_module(f"pdpso.{sub}")
        for name in module.__all__:
            assert hasattr(module, name), f"pdpso.{sub}.{name}"


def test_import_pdpso_loads_nothing_heavy():
    """``import pdpso`` is lazy: Pinocchio, numba, scipy, matplotlib, meshcat and dask load when
    a name that needs them is first used (import time is measured, not asserted: see the
    guide's Performance section)."""
    heavy = ("pinocchio", "numba", "scipy", "matplotlib", "meshcat", "dask")
    code = f"import sys, pdpso; print(','.join(m for m in {heavy!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
    # a run's names load Pinocchio, but not the drawing, cluster, URDF-building or optimiser
    # packages a run may not use
    later = ("matplotlib", "meshcat", "dask", "yourdfpy", "cmaes", "scipy.optimize", "scipy.stats")
    code = (
        "import sys, pdpso; pdpso.Experiment, pdpso.simulate, pdpso.tune; "
        f"print('pinocchio' in sys.modules, [m for m in {later!r} if m in sys.modules])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "True []"


SHIM_WORDS = ("older form", "older version", "legacy", "backward compat", "deprecated alias")


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_shims(module: str):
    """One way to call each thing: no "older form" of a call, no class under a second name."""
    text = MODULES[module].read_text()
    lowered = text.lower()
    assert not [w for w in SHIM_WORDS if w in lowered], module
    tree = ast.parse(text)
    classes = {n.name for n in tree.body if isinstance(n, ast.ClassDef)}
    for node in tree.body:
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Name):
            assert node.value.id not in classes, f"{module}: {ast.unparse(node)} aliases a class"
