"""train/provenance.py: what made a results file, with hand values (a fake argv, a tmp git tree, a non-git one)."""

from __future__ import annotations

import datetime
from pathlib import Path
from datetime import timedelta, timezone
import json
import shutil
import subprocess
import sys

import pytest

from train import provenance as prov_module
from train.provenance import command_line, markdown_header, provenance, runs_header, short_commit, source_commit

HASH = "0123456789abcdef0123456789abcdef01234567"
RECORD = {"command": "ca-validate --preset quick --out results/validation", "commit": HASH,
          "date": "2026-12-23T15:50:07+00:00",
          "machine": {"platform": "Linux x86_64", "cpu": "AMD EPYC", "cores": 2, "memory_gib": 24.0, "gpu": "none"},
          "versions": {"python": "3.11.7", "numpy": "2.4.6", "torch": "absent"}}


def test_the_command_is_the_script_name_and_the_argv_shell_quoted():
    assert command_line(["--preset", "quick", "--out", "results/validation"], prog="ca-validate") == \
        "ca-validate --preset quick --out results/validation"
    assert command_line(["--conditions", '{"latency": 0.1}', "--out", "a b"], prog="ca-compare") == \
        """ca-compare --conditions '{"latency": 0.1}' --out 'a b'"""
    assert command_line([], prog="ca-eval") == "ca-eval"


def test_a_record_has_every_field_and_is_json(tmp_path):
    record = provenance(["laws", "--preset", "quick"], prog="ca-bench", root=tmp_path)
    assert set(record) == {"command", "commit", "date", "machine", "versions"}
    assert record["command"] == "ca-bench laws --preset quick"
    assert record["commit"] == "unknown"  # tmp_path is no git checkout
    moment = datetime.datetime.fromisoformat(record["date"])
    assert moment.utcoffset() == timedelta(0)
    utc_now = datetime.datetime.now(timezone.utc)
    assert abs(utc_now - moment) < timedelta(hours=1)  # the record's date is the run's, not a stale one
    assert {"platform", "cpu", "cores", "memory_gib", "gpu"} <= set(record["machine"])
    assert {"python", "numpy", "numba", "torch", "stable-baselines3", "pettingzoo", "gymnasium",
            "quadswarm-shield"} <= set(record["versions"])
    assert record["versions"]["numpy"] != "absent"
    assert json.loads(json.dumps(record)) == record


def test_an_absent_package_is_absent(monkeypatch):
    monkeypatch.setattr(prov_module, "PACKAGES", ("numpy", "no-such-distribution-xyz"))
    found = prov_module.versions()
    assert found["no-such-distribution-xyz"] == "absent" and found["numpy"] != "absent"


def test_a_tree_that_is_no_git_checkout_gives_unknown(tmp_path, monkeypatch):
    assert source_commit(tmp_path) == "unknown"
    assert source_commit(tmp_path / "missing") == "unknown"
    monkeypatch.setattr(prov_module.shutil, "which", lambda name: None)  # no git at all
    assert source_commit(tmp_path) == "unknown"


def test_an_installed_copy_names_the_commit_it_was_built_from(tmp_path):
    """``pip install .`` copies the package out of git; setup.py's build records the commit in train/BUILD_COMMIT."""
    (tmp_path / "train").mkdir()
    record = tmp_path / "train" / "BUILD_COMMIT"
    for text, expected in ((HASH + "\n", HASH), (HASH + "+dirty\n", HASH + "+dirty"), ("garbage\n", "unknown"),
                           (HASH + "+clean", "unknown"), (HASH[:7], "unknown")):
        record.write_text(text, encoding="utf-8")
        assert source_commit(tmp_path) == expected
    record.write_bytes(b"\xff\xfe")
    assert source_commit(tmp_path) == "unknown"


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_a_wheel_built_from_a_checkout_records_its_commit(tmp_path):
    """setup.py's build_py writes the checkout's HEAD into the built package."""
    root = prov_module.SOURCE_ROOT
    build = tmp_path / "lib"
    done = subprocess.run([sys.executable, "setup.py", "-q", "build_py", "--build-lib", str(build)], cwd=root,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    recorded = (build / "train" / "BUILD_COMMIT").read_text(encoding="utf-8").strip()
    assert recorded.partition("+")[0] == head
    assert source_commit(build) == recorded


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_a_git_tree_gives_its_head_and_dirty_when_a_tracked_file_changed(tmp_path):
    def git(*args):
        return subprocess.run(["git", "-C", str(tmp_path), "-c", "user.name=t", "-c", "user.email=t@t",
                               "-c", "commit.gpgsign=false", *args], capture_output=True, text=True, check=True).stdout

    git("init", "-q")
    (tmp_path / "a.txt").write_text("one\n")
    git("add", "a.txt")
    git("commit", "-q", "-m", "first")
    head = git("rev-parse", "HEAD").strip()
    assert len(head) == 40 and source_commit(tmp_path) == head
    (tmp_path / "untracked.txt").write_text("x\n")  # untracked files leave the commit clean
    assert source_commit(tmp_path) == head
    (tmp_path / "a.txt").write_text("two\n")
    assert source_commit(tmp_path) == head + "+dirty"
    # a folder inside the checkout is not the checkout's top: not its commit
    (tmp_path / "sub").mkdir()
    assert source_commit(tmp_path / "sub") == "unknown"


def test_the_header_names_command_commit_date_and_machine():
    header = markdown_header(RECORD)
    first = header.splitlines()[0]
    assert first == ("Made by `ca-validate --preset quick --out results/validation` at commit 0123456 "
                     "(2026-12-23 15:50 UTC) on Linux x86_64, 2 cores, 24 GiB, no GPU.")
    assert "AMD EPYC" in header and "numpy 2.4.6" in header and "torch absent" in header
    gpu = markdown_header({**RECORD, "commit": HASH + "+dirty", "machine": {**RECORD["machine"], "gpu": "NVIDIA H100"}})
    assert "at commit 0123456+dirty" in gpu and "GPU NVIDIA H100." in gpu
    assert short_commit("unknown") == "unknown"
    old = markdown_header(None, command="ca-validate --seed 0 --jobs 2")
    assert old.startswith("Made by `ca-validate --seed 0 --jobs 2`") and "not recorded" in old
    assert markdown_header({}).startswith("Command, commit, date and machine not recorded")


def test_the_header_of_several_runs_lists_their_commits_and_dates():
    later = {**RECORD, "commit": "f" * 40, "date": "2026-12-24T09:00:00+00:00"}
    line = runs_header([RECORD, later, None], "`ca-bench laws` runs")
    assert line.startswith("Made by the 3 `ca-bench laws` runs listed below at commits 0123456, fffffff "
                           "(2026-12-23 15:50 UTC to 2026-12-24 09:00 UTC) on Linux x86_64")
    assert "1 of them without a recorded provenance" in line
    assert "at commit 0123456 (2026-12-23 15:50 UTC) on" in runs_header([RECORD, RECORD], "runs")
    assert "not recorded" in runs_header([None], "runs")


def test_this_checkout_has_a_commit():
    """The repository the tests run from is a git checkout: its record names a 40-digit commit."""
    if shutil.which("git") is None or subprocess.run(["git", "-C", str(prov_module.SOURCE_ROOT), "rev-parse"],
                                                     capture_output=True).returncode != 0:
        pytest.skip("not run from a git checkout")
    commit = provenance([], prog="x")["commit"]
    assert len(commit.partition("+")[0]) == 40


def test_every_results_page_names_its_commit_date_and_machine_at_its_top():
    # docs/results.md lists the results pages; each opens (first 15 lines) with the commit, the date and the machine
    # that made it.
    import re

    docs = Path(__file__).resolve().parents[1] / "docs"
    pages = [re.search(r"\]\(([^)]+)\)", line).group(1) for line in (docs / "results.md").read_text().splitlines()
             if line.startswith("| [")]
    assert len(pages) >= 10
    for page in pages:
        head = "\n".join((docs / page).read_text().splitlines()[:15])
        assert re.search(r"\b(commit|at) [0-9a-f]{7,40}\b", head), page
        assert re.search(r"20\d\d-\d\d-\d\d", head), page
        assert re.search(r"machine|\bcores?\b|CPU", head), page
