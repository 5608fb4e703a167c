"""train.leaderboard.merge_reruns and python -m train.leaderboard_merge: a law's row rerun replaces the page's."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from train.leaderboard import merge_reruns, render_markdown


def run(laws, violations, commit="abc1234", seeds=(0,), d_min=2.0):
    """A two-row leaderboard.json of ``laws``, each cell with ``violations``."""
    settings = {"rows": ["random8", "antipodal8"], "nominals": ["goal"], "laws": list(laws), "seed": seeds[0],
                "seeds": list(seeds), "jobs": 1, "quick": True, "d_min": d_min, "a_max": 1.7, "t_sim": 10.0,
                "conditions": {}, "compensate": True, "dim": 2, "shield_options": {}}
    plan, rows = [], {}
    for law in laws:
        for row, scenario in (("random8", "random"), ("antipodal8", "antipodal")):
            key = f"{law}|{row}|0.05|goal"
            plan.append({"key": key, "law": law, "row": row, "scenario": scenario, "n_agents": 8, "dt": 0.05,
                         "nominal": "goal", "t_sim": 10.0, "max_steps": 200, "status": "todo"})
            rows[key] = {"status": "done", "violations": violations, "min_separation": 2.1, "goals_reached": 1.0,
                         "mean_time_to_goal": 5.0, "intervention_rate": 0.1, "mean_correction": 0.5,
                         "deadlocked": 0, "certified_start": True}
    meta = {"settings": settings, "started": "2026-12-24 10:00:00 UTC", "finished": "2026-12-24 10:01:00 UTC",
            "runtime_s": 60.0, "python": "3.11", "numpy": "2", "cpu_count": 2, "load_at_start": [1.0, 1.0, 1.0]}
    provenance = {"command": f"ca-bench laws --shield {','.join(laws)}", "commit": commit,
                  "date": "2026-12-24T10:00:00+00:00", "machine": {}, "versions": {}}
    return {"meta": meta, "plan": plan, "rows": rows, "provenance": provenance}


def test_a_rerun_replaces_its_laws_cells_and_nothing_else():
    base, rerun = run(["robust", "orca"], 5), run(["robust"], 0, commit="def5678")
    rerun["rows"]["robust|antipodal8|0.05|goal"]["status"] = "error"  # unfinished there: the base's cell stays
    merged = merge_reruns(base, rerun)
    assert merged["rows"]["robust|random8|0.05|goal"]["violations"] == 0
    assert merged["rows"]["robust|antipodal8|0.05|goal"]["violations"] == 5
    assert all(merged["rows"][f"orca|{row}|0.05|goal"]["violations"] == 5 for row in ("random8", "antipodal8"))
    assert base["rows"]["robust|random8|0.05|goal"]["violations"] == 5  # the input is not changed
    entry = merged["reruns"][0]
    assert entry["keys"] == ["robust|random8|0.05|goal"] and entry["laws"] == ["robust"]
    page = render_markdown(merged)
    assert "**Rerun 1.** The cells of `robust` (1) on this page" in page
    assert "`ca-bench laws --shield robust` at commit def5678 (2026-12-24 10:00 UTC)" in page


@pytest.mark.parametrize("change, message", [
    (dict(d_min=3.0), "its d_min 3.0 differs"), (dict(seeds=(1,)), r"its seeds \[1\] differ")])
def test_a_rerun_of_other_settings_is_refused(change, message):
    with pytest.raises(ValueError, match=message):
        merge_reruns(run(["robust"], 5), run(["robust"], 0, **change))


def test_a_rerun_merged_twice_or_with_no_cell_of_the_page_is_refused():
    base, rerun = run(["robust"], 5), run(["robust"], 0, commit="def5678")
    with pytest.raises(ValueError, match="merged into the base run already"):
        merge_reruns(merge_reruns(base, rerun), rerun)
    with pytest.raises(ValueError, match="finished no cell"):
        merge_reruns(base, run(["bvc"], 0))


def test_the_command_merges_folders_and_refuses_a_missing_one_in_one_line(tmp_path):
    for name, data in (("base", run(["robust", "orca"], 5)), ("rerun", run(["robust"], 0, commit="def5678"))):
        (tmp_path / name).mkdir()
        (tmp_path / name / "leaderboard.json").write_text(json.dumps(data))
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "train.leaderboard_merge", str(tmp_path / "base"),
                           str(tmp_path / "rerun"), "--out", str(out), "--note", "A hand note."],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    merged = json.loads((out / "leaderboard.json").read_text())
    assert merged["notes"] == ["A hand note."] and len(merged["reruns"]) == 1
    assert merged["reruns"][0]["merged_by"]["command"].endswith("--note TEXT")
    page = (out / "leaderboard.md").read_text()
    assert "A hand note." in page and "**Rerun 1.**" in page and (out / "leaderboard.png").is_file()
    bad = subprocess.run([sys.executable, "-m", "train.leaderboard_merge", str(tmp_path / "missing"),
                          str(tmp_path / "rerun"), "--out", str(tmp_path / "o2")], capture_output=True, text=True)
    assert bad.returncode == 2 and "argument BASE: cannot read" in bad.stderr
    assert len(bad.stderr.strip().splitlines()[-1:]) == 1 and "Traceback" not in bad.stderr
