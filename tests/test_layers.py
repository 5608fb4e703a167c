"""The layers run one way (ca_env <- shield <- agents <- train), no module imports itself back through others of
its package (no import circles), no private name crosses a module, and imports stay light.

The import graph is read with :mod:`ast` from the source, so it holds every import that can run: module-level
ones and function-local ones alike (a function-local import makes a circle too, at the time it runs). Only
imports under ``if TYPE_CHECKING:`` are left out, since they never run. Importing a submodule
(``from shield.robust import compiled``, ``import shield.robust.law``) is an edge to that submodule, not to the
package's ``__init__`` that Python runs first anyway; ``from shield import Shield`` (a name the ``__init__``
defines or re-exports) is an edge to the ``__init__``.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("ca_env", "shield", "agents", "train")
#: Each package and the packages it must never import (function-local imports included).
FORBIDDEN = {"ca_env": {"shield", "agents", "train"}, "shield": {"agents", "train"}, "agents": {"train"}}


def _imported_packages(path: Path) -> set[tuple[str, int]]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found |= {(alias.name.split(".")[0], node.lineno) for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add((node.module.split(".")[0], node.lineno))
    return found


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_no_import_runs_up_the_layers(package):
    upward = [
        f"{path.relative_to(ROOT)}:{line} imports {name}"
        for path in sorted((ROOT / package).rglob("*.py"))
        for name, line in _imported_packages(path)
        if name in FORBIDDEN[package]
    ]
    assert not upward, upward


def _modules_after(statement: str) -> set[str]:
    code = f"import sys; {statement}; print(' '.join(sorted(sys.modules)))"
    output = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT).stdout
    return set(output.split())


def test_import_shield_loads_neither_pettingzoo_nor_numba():
    loaded = _modules_after("import shield, shield.two_vehicle, shield.many_vehicle")
    assert not {"pettingzoo", "gymnasium", "numba", "stable_baselines3", "torch"} & loaded


def test_the_robust_law_compiles_its_kernel_and_the_wrapper_loads_pettingzoo():
    assert "numba" in _modules_after("import shield.robust")
    assert "pettingzoo" in _modules_after("from shield import ShieldWrapper")


def project_modules(root: Path = ROOT) -> dict[str, Path]:
    """Dotted module name -> source file, for every module of :data:`PACKAGES` (a package by its ``__init__``)."""
    modules = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return modules


def _runtime_nodes(tree: ast.AST):
    """Every node of ``tree`` except those under ``if TYPE_CHECKING:`` (they never run)."""
    stack = [tree]
    while stack:
        node = stack.pop()
        yield node
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and isinstance(child.test, (ast.Name, ast.Attribute)) and (
                    getattr(child.test, "id", None) or getattr(child.test, "attr", None)) == "TYPE_CHECKING":
                stack.extend(child.orelse)
            else:
                stack.append(child)


def _absolute(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    """The absolute module name of ``from ... import`` in ``module`` (relative imports resolved)."""
    if not node.level:
        return node.module or ""
    parts = module.split(".") if is_package else module.split(".")[:-1]
    parts = parts[: len(parts) - (node.level - 1)]
    return ".".join(parts + ([node.module] if node.module else []))


def import_edges(modules: dict[str, Path] | None = None) -> dict[str, dict[str, list[int]]]:
    """``{module: {imported project module: [line, ...]}}``: every runtime import between modules of one package."""
    modules = project_modules() if modules is None else modules

    def resolve(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    edges: dict[str, dict[str, list[int]]] = {module: {} for module in modules}
    for module, path in modules.items():
        is_package = path.name == "__init__.py"
        for node in _runtime_nodes(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _absolute(module, is_package, node)
                targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base for alias in node.names]
            else:
                continue
            for target in targets:
                found = resolve(target)
                if found is not None and found != module and found.split(".")[0] == module.split(".")[0]:
                    edges[module].setdefault(found, []).append(node.lineno)
    return edges


def import_circles(edges: dict[str, dict[str, list[int]]] | None = None) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted: the import circles."""
    edges = import_edges() if edges is None else edges
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles = []

    def visit(module: str) -> None:  # recursion depth is bounded by the number of modules (about 60)
        index[module] = low[module] = len(index)
        stack.append(module)
        for other in edges[module]:
            if other not in index:
                visit(other)
                low[module] = min(low[module], low[other])
            elif other in stack:
                low[module] = min(low[module], index[other])
        if low[module] == index[module]:
            component = []
            while not component or component[-1] != module:
                component.append(stack.pop())
            if len(component) > 1:
                circles.append(sorted(component))

    for module in edges:
        if module not in index:
            visit(module)
    return sorted(circles)


def test_circle_finder_sees_a_circle_through_a_function_local_import(tmp_path):
    (tmp_path / "ca_env").mkdir()
    (tmp_path / "ca_env" / "__init__.py").write_text("from ca_env.a import f\n")
    (tmp_path / "ca_env" / "a.py").write_text("from ca_env import c\n\ndef f():\n    from ca_env.b import g\n")
    (tmp_path / "ca_env" / "b.py").write_text("from typing import TYPE_CHECKING\nfrom ca_env.a import f as g\n")
    (tmp_path / "ca_env" / "c.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                                                "    from ca_env.a import f\n")
    modules = {name: path for name, path in project_modules(tmp_path).items() if name.startswith("ca_env")}
    edges = import_edges(modules)
    assert edges["ca_env.a"] == {"ca_env.c": [1], "ca_env.b": [4]} and edges["ca_env.c"] == {}
    assert import_circles(edges) == [["ca_env.a", "ca_env.b"]]


def test_no_import_circles_inside_a_package():
    edges = import_edges()
    assert len(edges) > 40 and sum(map(len, edges.values())) > 50  # the graph was read
    circles = [[f"{a} -> {b} (line {edges[a][b][0]})" for a in circle for b in edges[a] if b in circle]
               for circle in import_circles(edges)]
    assert not circles, circles


def private_uses(modules: dict[str, Path] | None = None, extra: dict[str, Path] | None = None) -> list[str]:
    """``path:line name`` for each private name (``_x``, not dunder) of a project module used from another file:
    imported (``from train.train import _x``) or read off an imported module (``validate._cost``).

    ``extra``: more files to check (tests, docs scripts) that are not modules of the packages.
    """
    modules = project_modules() if modules is None else modules
    private = lambda name: name.startswith("_") and not name.startswith("__")  # noqa: E731
    found = []
    for module, path in {**modules, **(extra or {})}.items():
        is_package = path.name == "__init__.py"
        aliases: dict[str, str] = {}  # local name -> project module it names
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name in modules:
                        aliases[alias.asname or alias.name.split(".")[0]] = alias.name if alias.asname else \
                            alias.name.split(".")[0]
            elif isinstance(node, ast.ImportFrom):
                base = _absolute(module, is_package, node)
                if base.split(".")[0] not in PACKAGES:
                    continue
                for alias in node.names:
                    if f"{base}.{alias.name}" in modules:
                        aliases[alias.asname or alias.name] = f"{base}.{alias.name}"
                    elif private(alias.name) and base != module:
                        found.append(f"{path.relative_to(ROOT)}:{node.lineno} imports {base}.{alias.name}")
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and private(node.attr):
                chain, value = [node.attr], node.value
                while isinstance(value, ast.Attribute):
                    chain.append(value.attr)
                    value = value.value
                if isinstance(value, ast.Name) and value.id in aliases:
                    owner = ".".join([aliases[value.id]] + chain[:0:-1])
                    if owner in modules and owner != module:
                        found.append(f"{path.relative_to(ROOT)}:{node.lineno} uses {owner}.{node.attr}")
    return sorted(found)


def test_private_finder_sees_imports_and_module_attributes(tmp_path):
    (tmp_path / "train").mkdir()
    (tmp_path / "train" / "__init__.py").write_text("")
    (tmp_path / "train" / "a.py").write_text("def _cost():\n    pass\n_x = _cost\n")
    (tmp_path / "train" / "b.py").write_text("from train import a\nfrom train.a import _cost\nimport train.a\n"
                                              "y = a._cost, train.a._x, a.__name__\n")
    modules = {name: path for name, path in project_modules(tmp_path).items() if name.startswith("train")}
    global ROOT
    root, ROOT = ROOT, tmp_path
    try:
        assert private_uses(modules) == ["train/b.py:2 imports train.a._cost", "train/b.py:4 uses train.a._cost",
                                         "train/b.py:4 uses train.a._x"]
    finally:
        ROOT = root


def test_no_private_name_is_used_outside_its_module():
    """The packages and the scripts under docs/. The tests are not checked: a white-box test may call the helpers
    of the module it tests."""
    extra = {f"docs.{path.stem}": path for path in sorted((ROOT / "docs").rglob("*.py"))}
    assert len(extra) > 3
    found = private_uses(extra=extra)
    assert not found, found
