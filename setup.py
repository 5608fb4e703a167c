"""Records the commit a wheel is built from, so that an installed copy's results name it.

``pip install .`` copies the packages out of the git checkout, where ``git`` can no longer tell
:func:`train.provenance.source_commit` which commit they came from. This ``build_py`` writes
``train/BUILD_COMMIT`` (one line: the commit, ``+dirty`` when a tracked file differed) into the
build; everything else about the project is declared in ``pyproject.toml``.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent


def _git(*args: str) -> str | None:
    try:
        done = subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True, timeout=20,
                              env={**os.environ, "GIT_OPTIONAL_LOCKS": "0"})
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


class BuildWithCommit(build_py):
    """``build_py`` that also writes ``train/BUILD_COMMIT`` (absent when the tree is not a git checkout)."""

    def run(self):
        super().run()
        top = _git("rev-parse", "--show-toplevel")
        head = _git("rev-parse", "HEAD") if top and Path(top).resolve() == ROOT else None
        if not head or getattr(self, "editable_mode", False):  # an editable install reads git itself
            return
        status = _git("status", "--porcelain", "--untracked-files=no")
        target = Path(self.build_lib) / "train" / "BUILD_COMMIT"
        target.parent.mkdir(parents=True, exist_ok=True)
        temporary = target.with_suffix(".tmp")
        temporary.write_text(head + ("+dirty" if status is None or status else "") + "\n", encoding="utf-8")
        os.replace(temporary, target)


setup(cmdclass={"build_py": BuildWithCommit})
