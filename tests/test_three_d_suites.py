"""The suites at ``--dim 3`` (issue 26): ca-validate's table, the leaderboard and ``ca-bench shield``.

A planar law's cells are "n/a: planar law" in a 3-D table; naming it with ``--shield`` exits 2 in one line.
Every cell that runs flies in 3-D: its rollout ends with positions of shape ``(N, 3)``.
"""

from __future__ import annotations

import json

import pytest


@pytest.fixture
def final_shapes(monkeypatch):
    """The shape of the last positions of every rollout a suite makes, and its config's dim."""
    import train.rollout

    seen = []
    original = train.rollout.rollout

    def spy(config, *args, **kwargs):
        result = original(config, *args, **kwargs)
        seen.append((config.dim, result.final_state["positions"].shape))
        return result

    monkeypatch.setattr(train.rollout, "rollout", spy)
    return seen


def test_validate_table_in_three_d(tmp_path, final_shapes):
    from train.validate import main

    code = main(["--preset", "quick", "--dim", "3", "--sections", "3", "--rows", "crossing2", "--t-sim", "2",
                 "--out", str(tmp_path), "--jobs", "1", "--no-progress"])
    assert code == 0
    data = json.loads((tmp_path / "validation.json").read_text())
    assert data["meta"]["settings"]["dim"] == 3
    plan = data["table"]["plan"]
    ran = [c for c in plan if c["status"] == "todo"]
    assert {c["law"] for c in ran} == {"none", "robust", "robust-separating"}  # the suite's other laws are planar
    assert all(c["dim"] == 3 for c in plan)
    assert {c["law"] for c in plan if c.get("na") == "dim"} == {"two-vehicle", "many-vehicle"}
    assert set(data["table"]["rows"]) == {c["key"] for c in ran}
    assert final_shapes and all(shape == (3, (2, 3)) for shape in final_shapes)
    report = (tmp_path / "validation.md").read_text()
    assert "--dim 3" in report and "**dim = 3**" in report
    assert report.count("n/a: planar law") == 2


def test_validate_at_dim_two_records_the_plane(tmp_path, final_shapes):
    from train.validate import main

    assert main(["--preset", "quick", "--sections", "3", "--rows", "crossing2", "--shield", "none", "--t-sim", "1",
                 "--out", str(tmp_path), "--jobs", "1", "--no-progress"]) == 0
    data = json.loads((tmp_path / "validation.json").read_text())
    assert data["meta"]["settings"]["dim"] == 2
    assert all("dim" not in c for c in data["table"]["plan"])  # the planar plan as before
    assert final_shapes and all(shape == (2, (2, 2)) for shape in final_shapes)
    assert "--dim" not in (tmp_path / "validation.md").read_text()


@pytest.mark.parametrize("argv, message", [
    (["--dim", "3", "--sections", "3", "--shield", "none,many-vehicle"], "argument --shield: law 'many-vehicle' is planar"),
    (["--dim", "3"], "argument --dim: dim 3 applies to section 3"),
    (["--dim", "4", "--sections", "3"], "argument --dim: invalid choice"),
])
def test_validate_refuses_in_one_line(tmp_path, capsys, argv, message):
    from train.validate import main

    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "--out", str(tmp_path)])
    assert exit_info.value.code == 2
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert message in error and "Traceback" not in error
    assert not (tmp_path / "validation.json").exists()


def test_leaderboard_in_three_d(tmp_path, final_shapes):
    from train.bench import main

    code = main(["laws", "--preset", "quick", "--dim", "3", "--rows", "crossing2", "--out", str(tmp_path),
                 "--jobs", "1", "--no-progress"])
    assert code == 0
    data = json.loads((tmp_path / "leaderboard.json").read_text())
    assert data["meta"]["settings"]["dim"] == 3
    ran = {c["law"] for c in data["plan"] if c["status"] == "todo"}
    # robust-separating runs in space since its separating rule does (shield/separation.py, "In D dimensions").
    assert ran == {"none", "robust", "cbf", "bvc", "robust-separating"}
    assert {c["law"] for c in data["plan"] if c.get("na") == "dim"} == {"two-vehicle", "many-vehicle", "orca"}
    assert all(data["rows"][c["key"]]["status"] == "done" for c in data["plan"] if c["status"] == "todo")
    assert set(data["bench"]["laws"]) == {"none", "robust", "cbf", "bvc", "robust-separating"}
    assert data["bench"]["dim"] == 3
    assert all(row["dim"] == 3 for rows in data["bench"]["laws"].values() for row in rows)
    assert final_shapes and all(shape == (3, (2, 3)) for shape in final_shapes)
    markdown = (tmp_path / "leaderboard.md").read_text()
    assert "--dim 3" in markdown and "**dim = 3**" in markdown
    assert markdown.count("| many-vehicle | n/a: planar law |") == 2  # one per nominal


def test_leaderboard_refuses_a_named_planar_law(tmp_path, capsys):
    from train.bench import main

    with pytest.raises(SystemExit) as exit_info:
        main(["laws", "--preset", "quick", "--dim", "3", "--shield", "cbf,many-vehicle", "--out", str(tmp_path)])
    assert exit_info.value.code == 2
    assert "argument --shield: law 'many-vehicle' is planar" in capsys.readouterr().err
    assert not (tmp_path / "leaderboard.json").exists()


def test_bench_shield_times_both_dims_in_one_run(tmp_path, capsys):
    from train.bench import main

    path = tmp_path / "rows.json"
    assert main(["shield", "--shield", "none,cbf", "--dim", "2,3", "--n-agents", "8", "--steps", "3", "--repeats", "1",
                 "--json", str(path)]) == 0
    rows = json.loads(path.read_text())
    assert [(row["law"], row.get("dim", 2)) for row in rows] == [("none", 2), ("cbf", 2), ("none", 3), ("cbf", 3)]
    assert all(row["median_ms"] > 0 for row in rows)
    with pytest.raises(SystemExit) as exit_info:
        main(["shield", "--shield", "bvc,many-vehicle", "--dim", "3"])
    assert exit_info.value.code == 2
    assert "argument --dim: law 'many-vehicle' is planar" in capsys.readouterr().err
