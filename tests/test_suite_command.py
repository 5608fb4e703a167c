"""The test command is written once: `.ci/run` runs exactly README.md's, and docs/installation.md shows the same.

The command runs the suite on two worker processes (pytest-xdist, from the ``test`` extra), whole files to a
worker (``--dist loadfile``, set in pyproject.toml, so a module's fixtures are built once), and prints the
20 slowest tests, so a CI log shows where the time goes.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    tomllib = pytest.importorskip("tomli")

ROOT = Path(__file__).resolve().parents[1]
#: The line of the README that installs the test extras and runs the suite.
MARK = ".[test,peers,ray,torchrl]"


def _command_lines(path: Path) -> list[str]:
    """The lines of ``path`` that install the test extras (the test command), stripped."""
    return [line.strip() for line in path.read_text().splitlines() if MARK in line]


def test_ci_runs_exactly_the_readme_test_command():
    readme = _command_lines(ROOT / "README.md")
    assert len(readme) == 1, readme
    ci = [line for line in _command_lines(ROOT / ".ci" / "run") if not line.startswith("#")]
    assert ci == readme, (ci, readme)
    assert _command_lines(ROOT / "docs" / "installation.md") == readme


def test_the_test_command_runs_two_workers_and_prints_the_slowest_tests():
    (command,) = _command_lines(ROOT / "README.md")
    pytest_part = command.split("&&")[-1].split()
    assert pytest_part[:3] == ["python", "-m", "pytest"], pytest_part
    assert "-n" in pytest_part and pytest_part[pytest_part.index("-n") + 1] == "2", pytest_part
    assert "--durations=20" in pytest_part, pytest_part


def test_the_test_extra_brings_xdist_and_the_files_go_whole_to_a_worker():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    test_extra = project["project"]["optional-dependencies"]["test"]
    assert any(re.match(r"pytest-xdist\b", requirement) for requirement in test_extra), test_extra
    addopts = project["tool"]["pytest"]["ini_options"]["addopts"]
    assert " ".join(addopts if isinstance(addopts, list) else [addopts]).replace("=", " ").find("--dist loadfile") >= 0, addopts
