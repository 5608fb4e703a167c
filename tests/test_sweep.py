"""train/sweep.py: the tables of a law's parameter sweep (docs/cbf-sweep.md), against hand-computed figures."""

from __future__ import annotations

import json

import pytest

from train.provenance import short_commit
from train.sweep import Variant, cell_impulse, command, load_variant, render_sweep, variant_totals


def _run(law: str, options: dict, cells: list[tuple[str, int, str, dict]]) -> dict:
    """A leaderboard.json of hand-made cells: (row, N, nominal, result)."""
    plan, rows = [], {}
    for row, n, nominal, result in cells:
        key = f"{law}|{row}|0.05|{nominal}"
        plan.append({"key": key, "law": law, "row": row, "n_agents": n, "nominal": nominal, "status": "todo"})
        if result is not None:
            rows[key] = {"status": "done", "counters": {"cbf_infeasible": result.pop("infeasible", 0)}, **result}
    settings = {"laws": [law], "jobs": 1, "seed": 0, "seeds": 1, "quick": False,
                "shield_options": {law: options} if options else {}}
    return {"meta": {"settings": settings, "started": "2026-12-16 22:00:00 UTC", "runtime_s": 90.0},
            "plan": plan, "rows": rows}


def _result(violations, min_sep, corr, agent_steps, deadlocked, goals, infeasible=0):
    return {"violations": violations, "min_separation": min_sep, "mean_correction": corr, "agent_steps": agent_steps,
            "deadlocked": deadlocked, "goals_reached": goals, "infeasible": infeasible}


def test_cell_impulse_by_hand():
    # 0.5 m/s^2 over 400 agent-steps of 2 vehicles at dt = 0.05 s: 200 steps = 10 s, so 5 m/s.
    assert cell_impulse({"mean_correction": 0.5, "agent_steps": 400}, 2) == pytest.approx(5.0)
    # Two episodes: the mean over them (agent_steps sums both).
    assert cell_impulse({"mean_correction": 0.5, "agent_steps": 800, "seeds": [0, 1]}, 2) == pytest.approx(5.0)


def test_totals_and_tables_by_hand():
    a = Variant("gamma = 0.1", _run("cbf", {"gamma": 0.1}, [
        ("crossing2", 2, "goal", _result(0, 2.1, 0.2, 400, 0, 1.0)),
        ("crossing2", 2, "pursuer", _result(12, 0.5, 1.0, 4800, 2, 0.0, infeasible=7)),
        ("random8", 8, "goal", _result(3, 1.9, 0.4, 1600, 1, 0.5, infeasible=2)),
    ]), "cbf", "/tmp/a")
    b = Variant("gamma = 1", _run("cbf", {}, [
        ("random8", 8, "goal", _result(0, 2.2, 0.1, 800, 0, 1.0)),
        ("crossing2", 2, "goal", None),  # not finished
    ]), "cbf", "/tmp/b")
    t = variant_totals(a)
    assert (t["cells"], t["violations"], t["cells_with_violations"], t["deadlocked"]) == (3, 15, 2, 3)
    assert t["worst_min_separation"] == 0.5
    assert t["mean_correction"] == pytest.approx((0.2 + 1.0 + 0.4) / 3)
    # Impulses 0.2 * 200 * 0.05 = 2, 1.0 * 2400 * 0.05 = 120, 0.4 * 200 * 0.05 = 4.
    assert t["mean_impulse"] == pytest.approx((2.0 + 120.0 + 4.0) / 3)
    assert t["goalseeker_goals"] == pytest.approx(0.75)
    assert t["counters"] == {"cbf_infeasible": 9}
    assert command(a) == "ca-bench laws --shield cbf --jobs 1 --shield-option gamma=0.1 --out /tmp/a"
    assert command(b) == "ca-bench laws --shield cbf --jobs 1 --out /tmp/b"
    md = render_sweep([a, b])
    assert "| gamma = 0.1 | 15 | 2 | 0.500 | 0.533 | 42.0 | 3 | 0.750 | cbf_infeasible 9 |" in md
    assert "| gamma = 1 | 0 | 0 | 2.200 | 0.100 | 0.5 | 0 | 1.000 | cbf_infeasible 0 |" in md
    assert "| crossing2 | Pursuer | 12 / 0.500 | not run |" in md
    assert "| random8 | GoalSeeker | 0.400 / 4.0 / 1 / 0.500 | 0.100 / 0.5 / 0 / 1.000 |" in md
    assert "| crossing2 | GoalSeeker | cbf_infeasible 0 | not run |" in md
    # Rows in the leaderboard's order, GoalSeeker before Pursuer.
    assert md.index("| crossing2 | GoalSeeker | 0 / 2.100") < md.index("| crossing2 | Pursuer | 12") < md.index(
        "| random8 | GoalSeeker | 3 / 1.900")
    with pytest.raises(ValueError, match="repeat"):
        render_sweep([a, a])
    with pytest.raises(ValueError, match="not in its run"):
        Variant("x", a.data, "orca")


def test_load_variant_from_a_quick_run(tmp_path):
    """A real (quick) ``ca-bench laws`` run of one law with an option, read back."""
    from train.bench import main

    out = tmp_path / "g"
    assert main(["laws", "--preset", "quick", "--rows", "crossing2", "--shield", "cbf", "--shield-option", "gamma=0.3",
                 "--jobs", "1", "--no-progress", "--out", str(out)]) == 0
    v = load_variant("gamma = 0.3", out)
    assert v.law == "cbf"
    data = json.loads((out / "leaderboard.json").read_text())
    t = variant_totals(v)
    assert t["violations"] == sum(r["violations"] for r in data["rows"].values())
    assert t["cells"] == 2
    assert f"--shield-option gamma=0.3 --out {out}" in command(v)
    md = render_sweep([v])
    assert md.count("| crossing2 |") == 3 * 2  # three tables, both nominals
    # the run's provenance, recorded in its JSON, heads the page and its line in the runs
    made = data["provenance"]
    assert made["command"].startswith("ca-bench laws --preset quick --rows crossing2 --shield cbf") and made["commit"]
    head = md.splitlines()[:8]
    assert head[0].startswith(f"Made by the 1 `ca-bench laws` runs listed below at commit {short_commit(made['commit'])} (")
    assert any(f"(`cbf` cells at commit {short_commit(made['commit'])}; started" in line for line in head), head
    with pytest.raises(ValueError, match="name one"):
        two = tmp_path / "two.json"
        two.write_text(json.dumps({**data, "meta": {**data["meta"], "settings": {**data["meta"]["settings"],
                                                                                  "laws": ["cbf", "robust"]}}}))
        load_variant("x", two)


def test_heading_level():
    v = Variant("a", _run("cbf", {}, [("line6", 6, "goal", _result(0, 2.9, 0.0, 600, 0, 1.0))]), "cbf")
    md = render_sweep([v], level=3)
    assert md.startswith("Made by the 1 `ca-bench laws` runs listed below; commit, date and machine not recorded.\n\n"
                         "### Runs") and "\n### Totals over the 1 cells" in md and "\n#### The law's counters" in md
    assert "\n## " not in md
