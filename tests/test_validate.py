"""ca-validate: the quick mode writes a report and raw JSON with the expected contents."""

from __future__ import annotations

import json

import pytest

from train import validate
from train.validation_report import render_markdown

ROW_KEYS = {"violations", "min_separation", "intervention_rate", "mean_correction", "goals_reached", "deadlocked",
            "steps", "status"}


def test_quick_suite_writes_report_and_json(tmp_path):
    code = validate.main(["--quick", "--out", str(tmp_path), "--jobs", "1", "--no-progress",
                          "--sections", "1,2,3", "--rows", "crossing2,antipodal8", "--t-sim", "5"])
    assert code == 0
    report = (tmp_path / "validation.md").read_text()
    data = json.loads((tmp_path / "validation.json").read_text())
    for heading in ("## 1.", "## 2.", "## 3.", "## 4."):
        assert heading in report
    assert "n/a — law defined for N=2 only" in report
    assert data["meta"]["finished"] is not None
    assert len(data["avoid_set"]) == 8
    assert all(r["pass"] for r in data["avoid_set"].values())
    assert {"single", "cooperative"} <= set(data["monte_carlo"])
    assert all(r["violations"] == 0 for r in data["monte_carlo"].values())
    plan = data["table"]["plan"]
    rows = data["table"]["rows"]
    todo = [c for c in plan if c["status"] == "todo"]
    assert todo and all(c["key"] in rows for c in todo)
    assert all(c["key"] not in rows for c in plan if c["status"] == "n/a")
    for cell in todo:
        assert ROW_KEYS <= set(rows[cell["key"]]), cell["key"]
        assert rows[cell["key"]]["status"] == "done"
    robust = [rows[c["key"]] for c in todo if c["law"] == "robust"]
    assert robust and all(r["violations"] == 0 for r in robust)
    # rebuild the markdown from the JSON alone
    (tmp_path / "validation.md").unlink()
    assert validate.main(["--report-only", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "validation.md").read_text() == report


def test_report_marks_robust_failures_and_goal_target():
    s = validate.settings(True, 0, 1)
    s["rows"], s["dts"], s["nominals"], s["laws"] = ["crossing2"], [0.05], ["goal"], ["robust"]
    plan = validate.table_plan(s)
    data = {"meta": {"settings": {**s, "sections": [3]}, "started": "x", "finished": "y", "python": "3", "numpy": "2",
                     "cpu_count": 2, "load_at_start": [0.0]},
            "avoid_set": {}, "monte_carlo": {}, "bench": None,
            "table": {"plan": plan, "rows": {plan[0]["key"]: {
                "status": "done", "violations": 3, "min_separation": 1.5, "intervention_rate": 0.1, "mean_correction": 0.2,
                "goals_reached": 0.5, "deadlocked": 0, "steps": 10}}}}
    report = render_markdown(data)
    assert "**FAIL 3**" in report and "below target" in report


@pytest.mark.slow
def test_quick_suite_all_rows_two_jobs(tmp_path):
    assert validate.main(["--quick", "--out", str(tmp_path), "--jobs", "2", "--no-progress"]) == 0
    data = json.loads((tmp_path / "validation.json").read_text())
    assert data["bench"]["robust"]
