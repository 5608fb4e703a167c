"""The layers run one way (ca_env <- shield <- agents <- train), and imports stay light."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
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
