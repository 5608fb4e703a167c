"""No source file or documentation page names a module that issue 22 removed.

The robust law was one module with its safety argument in the docstring, beside ``timed``, ``robust_compiled``,
``segments`` and ``braking``; it is now the package ``shield/robust/`` and docs/robust-law.md. A citation of an old
path, or of a section of the old docstring by module, points at nothing. The changelog and the dated sections of
the logs (a heading with a date, down to the next heading of its level or above) are history and keep the names
of their day.
"""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: The five removed modules (this file names them as test data, and is left out of the scan).
_REMOVED = ("robust", "timed", "robust_compiled", "segments", "braking")
#: Their file paths, and their dotted names where the name is no longer a module (``shield.robust`` is the package).
PATTERN = re.compile("|".join([*(re.escape(f"shield/{name}.py") for name in _REMOVED),
                               *(re.escape(f"shield.{name}") + r"(?![\w])" for name in _REMOVED[1:])]))
_HEADING = re.compile(r"^(#+) ")
_DATED = re.compile(r"^#+ .*\b\d{4}-\d{2}-\d{2}\b")


def current_lines(path: Path) -> list[tuple[int, str]]:
    """``(line number, text)`` of ``path``, less the dated sections of a Markdown page."""
    lines = path.read_text(encoding="utf-8").splitlines()
    if path.suffix != ".md":
        return list(enumerate(lines, 1))
    kept, dated_level = [], None
    for number, line in enumerate(lines, 1):
        heading = _HEADING.match(line)
        if heading is not None:
            level = len(heading.group(1))
            if dated_level is not None and level <= dated_level:
                dated_level = None
            if dated_level is None and _DATED.match(line):
                dated_level = level
        if dated_level is None:
            kept.append((number, line))
    return kept


def scanned_files() -> list[Path]:
    """Every .py file of the packages, tests and docs scripts, every docs page and README.md, but the changelog and
    this file."""
    files = [ROOT / "README.md", ROOT / "setup.py"]
    for folder in ("ca_env", "shield", "agents", "train", "tests", "docs"):
        files += sorted((ROOT / folder).rglob("*.py")) + sorted((ROOT / folder).rglob("*.md"))
    skipped = {ROOT / "docs" / "changelog.md", Path(__file__).resolve()}
    return [path for path in files if path.is_file() and path.resolve() not in skipped]


def test_the_scan_sees_the_tree():
    # The scan reads the packages and the pages it is meant to (a moved root would make the test below pass empty).
    files = {path.relative_to(ROOT).as_posix() for path in scanned_files()}
    assert {"shield/filter.py", "shield/robust/law.py", "train/evaluate.py", "README.md",
            "docs/robust-law.md"} <= files
    assert "docs/changelog.md" not in files


def test_dated_log_sections_are_skipped_and_the_rest_kept(tmp_path):
    page = tmp_path / "log.md"
    page.write_text("# Log\n\nnow shield/braking.py\n\n## 2026-12-17 (commit abc): old\n\nshield/braking.py\n\n"
                    "### detail\n\nshield.segments\n\n## Current\n\nshield.segments then\n", encoding="utf-8")
    hits = [number for number, line in current_lines(page) if PATTERN.search(line)]
    assert hits == [3, 15]


@pytest.mark.parametrize("text, named", [("see shield/timed.py", True), ("shield.robust_compiled.law", True),
                                         ("shield.braking", True), ("shield/robust.py", True),
                                         ("shield/robust/timed.py", False), ("shield.robust.timed", False),
                                         ("tests/test_robust_compiled.py", False), ("shield.robust", False)])
def test_the_pattern_names_exactly_the_removed_modules(text, named):
    assert bool(PATTERN.search(text)) is named


def test_no_file_names_a_removed_module():
    found = [f"{path.relative_to(ROOT).as_posix()}:{number}: {line.strip()[:120]}"
             for path in scanned_files() for number, line in current_lines(path) if PATTERN.search(line)]
    assert not found, "cite shield/robust/ or docs/robust-law.md instead:\n" + "\n".join(found)
