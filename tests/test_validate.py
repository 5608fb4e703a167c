"""ca-validate: the quick mode writes a report and raw JSON with the expected contents."""

from __future__ import annotations

import json

import pytest

from train import validate
from train.validation_report import render_markdown

ROW_KEYS = {"violations", "min_separation", "intervention_rate", "mean_correction", "goals_reached", "deadlocked",
            "steps", "status"}


def test_quick_suite_writes_report_and_json(tmp_path):
    code = validate.main(["--preset", "quick", "--out", str(tmp_path), "--jobs", "1", "--no-progress",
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
    # provenance: the command as given, the commit; the report's header names both, and parsed back the command
    # gives the run's settings
    made = data["provenance"]
    assert made["command"] == ("ca-validate --preset quick --out " + str(tmp_path) + " --jobs 1 --no-progress "
                               "--sections 1,2,3 --rows crossing2,antipodal8 --t-sim 5")
    assert made["commit"] and made["machine"]["cores"] and made["versions"]["numpy"]
    head = report.splitlines()[:8]
    assert head[0] == "# Shield validation"
    assert any(made["commit"][:7] in line and f"`{made['command']}`" in line for line in head), head
    _assert_parses_back(head[2].split("`")[1], data["meta"]["settings"])
    # rebuild the markdown from the JSON alone: the header is the run's, not the re-render's
    (tmp_path / "validation.md").unlink()
    data["provenance"] = {**made, "commit": "f" * 40, "date": "2026-01-02T03:04:05+00:00"}
    (tmp_path / "validation.json").write_text(json.dumps(data))
    assert validate.main(["--report-only", "--out", str(tmp_path)]) == 0
    rebuilt = (tmp_path / "validation.md").read_text()
    first = report.splitlines()[2]
    assert rebuilt == report.replace(first, first.split(" at commit ")[0] + " at commit fffffff (2026-01-02 03:04 UTC) on "
                                     + first.split(" UTC) on ")[1])


def _assert_parses_back(line: str, s: dict) -> None:
    """``line``, a ca-validate command, parses into the settings ``s`` it ran with."""
    import shlex

    from train import cli

    argv = shlex.split(line)
    assert argv[0] == "ca-validate"
    args = cli.parse_into(validate.build_parser(), validate.ValidateArgs, argv[1:])
    from train.seeds import recorded_seeds

    assert (args.quick, args.seed, args.jobs, args.sections, args.seeds or [args.seed], args.compensate) == (
        s["quick"], s["seed"], s["jobs"], s["sections"], recorded_seeds(s), s["compensate"])
    assert (args.rows or validate.settings(args.quick, 0, 1)["rows"]) == s["rows"]
    assert (args.t_sim if args.t_sim is not None else validate.settings(args.quick, 0, 1)["t_sim"]) == s["t_sim"]


def test_the_report_names_the_command_that_made_it():
    """validation.md's header names the command: the recorded one (its provenance), or for a JSON from before
    provenance was recorded, the settings as flags, every flag that differs from its default: parsed back, it
    gives the run's own settings."""
    import shlex

    from train import cli
    from train.validation_report import command_line

    s = validate.settings(False, 3, 2, t_sim=30.0)
    s.update(sections=[3], rows=["random8", "line6"], laws=["robust"], dts=[0.05, 0.01], seeds=[3, 4], compensate=False,
             shield_options={"robust": {"certificate": "timed", "turn": 1.2}},
             conditions={"latency": 0.1, "packet_loss": 0.2})
    line = command_line(s)
    argv = shlex.split(line)
    assert argv[0] == "ca-validate"
    args = cli.parse_into(validate.build_parser(), validate.ValidateArgs, argv[1:])
    assert (args.seed, args.jobs, args.sections, args.rows, args.shield, args.dts, args.t_sim, args.seeds,
            args.compensate) == (3, 2, [3], ["random8", "line6"], ["robust"], [0.05, 0.01], 30.0, [3, 4], False)
    assert args.shield_options == {"certificate": "timed", "turn": 1.2}
    assert cli.env_conditions(args.conditions, "--conditions") == {"latency": 0.1, "packet_loss": 0.2}
    assert command_line(validate.settings(True, 0, 1)) == "ca-validate --preset quick --seed 0 --jobs 1"
    data = _data_with(FAILED_ROW)
    data["meta"]["settings"] = {**data["meta"]["settings"], **s}
    old = render_markdown(data).splitlines()
    assert old[2].startswith(f"Made by `{line}`;") and "not recorded" in old[2]
    _assert_parses_back(old[2].split("`")[1], data["meta"]["settings"])
    data["provenance"] = {"command": "ca-validate --seed 3 --out x", "commit": "a" * 40,
                          "date": "2026-12-23T15:50:00+00:00", "machine": {"platform": "Linux x86_64", "cores": 2,
                                                                           "gpu": "none"}, "versions": {}}
    new = render_markdown(data).splitlines()
    assert new[2] == ("Made by `ca-validate --seed 3 --out x` at commit aaaaaaa (2026-12-23 15:50 UTC) on Linux x86_64, "
                      "2 cores, no GPU.")
    assert sum("Made by" in row or "Generated by" in row for row in new) == 1  # one header, not two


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
    assert validate.main(["--preset", "quick", "--out", str(tmp_path), "--jobs", "2", "--no-progress"]) == 0
    data = json.loads((tmp_path / "validation.json").read_text())
    assert data["bench"]["robust"]


def _data_with(rows_result, law="robust"):
    s = validate.settings(True, 0, 1)
    s["rows"], s["dts"], s["nominals"], s["laws"] = ["crossing2"], [0.05], ["goal"], [law]
    plan = validate.table_plan(s)
    return {"meta": {"settings": {**s, "sections": [3]}, "started": "x", "finished": "y", "python": "3", "numpy": "2",
                     "cpu_count": 2, "load_at_start": [0.0]},
            "avoid_set": {}, "monte_carlo": {}, "bench": None,
            "table": {"plan": plan, "rows": {plan[0]["key"]: rows_result}}}


FAILED_ROW = {"status": "done", "violations": 3, "min_separation": 1.5, "intervention_rate": 0.1, "mean_correction": 0.2,
              "goals_reached": 0.5, "deadlocked": 0, "steps": 10}


def test_a_robust_fail_or_an_error_row_exits_1(tmp_path, monkeypatch, capsys):
    assert validate.failures(_data_with(FAILED_ROW)) == ["table robust|crossing2|0.05|goal: FAIL (3 violations)"]
    assert validate.failures(_data_with(FAILED_ROW, law="many-vehicle")) == []  # reported as measured, not a claim
    assert validate.failures(_data_with({"status": "error", "error": "ValueError: x"}))
    monkeypatch.setattr(validate, "run_suite", lambda *a, **k: {**_data_with(FAILED_ROW), "meta": {
        **_data_with(FAILED_ROW)["meta"], "runtime_s": 1.0}})
    assert validate.main(["--preset", "quick", "--out", str(tmp_path), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "FAIL" in err and "exit code 1" in err
    (tmp_path / "validation.json").write_text(json.dumps(_data_with(FAILED_ROW)))
    assert validate.main(["--report-only", "--out", str(tmp_path)]) == 1
    assert "**FAIL 3**" in (tmp_path / "validation.md").read_text()


@pytest.mark.parametrize("content, message", [("{bad", "not valid JSON"), ("{}", "not a validation.json"),
                                              ("[1, 2]", "not a validation.json")])
def test_report_only_with_a_corrupt_json_exits_2(tmp_path, capsys, content, message):
    (tmp_path / "validation.json").write_text(content)
    (tmp_path / "validation.md").write_text("the old report")
    with pytest.raises(SystemExit) as error:
        validate.main(["--report-only", "--out", str(tmp_path)])
    assert error.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "--report-only" in err and "Traceback" not in err
    assert len([line for line in err.splitlines() if "error:" in line]) == 1
    assert (tmp_path / "validation.md").read_text() == "the old report"  # nothing lost


def test_shield_options_reach_the_law_s_rows_and_compute_time(tmp_path, monkeypatch):
    """--shield-option sets one law's options for its table rows and its benchmark; the report says so."""
    from train import shield_timing

    timed = []
    monkeypatch.setattr(shield_timing, "bench_shield", lambda law, **kw: timed.append((law, kw.get("engine"))) or [])
    code = validate.main(["--preset", "quick", "--out", str(tmp_path), "--jobs", "1", "--no-progress", "--sections", "3,4",
                          "--rows", "antipodal8", "--t-sim", "5", "--shield", "robust", "--shield-option",
                          "engine=compiled"])
    assert code == 0
    data = json.loads((tmp_path / "validation.json").read_text())
    assert data["meta"]["settings"]["shield_options"] == {"robust": {"engine": "compiled"}}
    todo = [c for c in data["table"]["plan"] if c["status"] == "todo"]
    assert todo and all(c["law"] == "robust" and c["shield_options"] == {"engine": "compiled"} for c in todo)
    assert all(data["table"]["rows"][c["key"]]["violations"] == 0 for c in todo)
    assert timed == [("robust", "compiled"), ("many-vehicle", None), ("two-vehicle", None)]
    assert 'The `robust` law ran with the options {"engine": "compiled"}' in (tmp_path / "validation.md").read_text()


@pytest.mark.parametrize("argv, message", [
    (["--shield-option", "engine=compiled"], "give exactly one law with --shield"),
    (["--shield", "robust,many-vehicle", "--shield-option", "engine=compiled"], "give exactly one law with --shield"),
    (["--shield", "robust", "--shield-option", "engine=fast"], "engine"),
    (["--shield", "many-vehicle", "--shield-option", "engine=compiled"], "engine"),
])
def test_bad_shield_options_exit_2_naming_the_flag(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as error:
        validate.main(["--preset", "quick", "--out", str(tmp_path)] + argv)
    assert error.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "argument --shield-option" in err and message in err, err


def test_report_only_merges_a_rerun_of_part_of_the_table(tmp_path):
    """--report-only --merge: the rerun's rows replace the base's, the report names both runs, and runs whose
    settings differ are refused (exit 2 naming --merge)."""
    base, rerun = tmp_path / "base", tmp_path / "rerun"
    common = ["--preset", "quick", "--jobs", "1", "--no-progress", "--sections", "3", "--rows", "crossing2",
              "--t-sim", "2"]
    assert validate.main(common + ["--out", str(base)]) == 0
    assert validate.main(common + ["--out", str(rerun), "--shield", "robust"]) == 0
    data = json.loads((rerun / "validation.json").read_text())
    key = next(k for k in data["table"]["rows"] if k.startswith("robust|"))
    data["table"]["rows"][key]["deadlocked"] = 12345  # a value no quick row has, to see that it was taken
    (rerun / "validation.json").write_text(json.dumps(data))
    before = json.loads((base / "validation.json").read_text())
    assert validate.main(["--report-only", "--merge", str(rerun / "validation.json"), "--out", str(base)]) == 0
    merged = json.loads((base / "validation.json").read_text())
    assert merged["table"]["rows"][key]["deadlocked"] == 12345
    others = [k for k in before["table"]["rows"] if not k.startswith("robust|")]
    assert others and all(merged["table"]["rows"][k] == before["table"]["rows"][k] for k in others)
    assert merged["provenance"] == before["provenance"]
    (rerun_record,) = merged["reruns"]
    assert rerun_record["laws"] == ["robust"] and rerun_record["provenance"]["command"].startswith("ca-validate")
    report = (base / "validation.md").read_text()
    assert "were rerun by `ca-validate" in report and "12345" in report
    data["meta"]["settings"]["t_sim"] = 3.0
    (rerun / "validation.json").write_text(json.dumps(data))
    with pytest.raises(SystemExit) as exit_info:
        validate.main(["--report-only", "--merge", str(rerun / "validation.json"), "--out", str(base)])
    assert exit_info.value.code == 2
    with pytest.raises(SystemExit):
        validate.main(["--merge", str(rerun / "validation.json"), "--out", str(base)])
