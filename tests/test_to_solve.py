"""``ca-bench train --to-solve`` (train/bench.py): the report's fields, a budget that runs out, the criterion."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("torchrl")

from agents import GoalSeeker, ZeroPolicy  # noqa: E402
from train import bench, compare  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning", "ignore::DeprecationWarning")


def test_the_criterion_is_goalseekers_goals_under_the_shield_with_no_violation():
    eval_set = next(s for s in compare.EVAL_SETS if s.name == bench.SOLVE_SET)
    config = eval_set.config(8).replace(max_steps=300)
    seeds = [compare.EVAL_SEED_BASE + 100]
    reference = bench.solve_check(GoalSeeker.for_config(config), config, seeds, 0.0)
    assert reference["goals"] > 0.5 and reference["violations"] == 0
    assert bench.solve_check(GoalSeeker.for_config(config), config, seeds, reference["goals"])["solved"]
    coasting = bench.solve_check(ZeroPolicy(), config, seeds, reference["goals"])
    assert coasting["goals"] == 0.0 and not coasting["solved"]


def test_a_budget_that_runs_out_is_reported_not_solved(tmp_path, capsys):
    out = tmp_path / "solve.json"
    assert bench.main(["train", "--to-solve", "--arms", "unshielded,mappo-lagrangian", "--budget", "48",
                       "--eval-every", "24", "--episodes", "1", "--eval-max-steps", "300", "--set", "n_envs=1",
                       "--set", "n_steps=8", "--set", "scenarios=random", "--set", "n_agents=[3]",
                       "--set", "batch_size=8", "--set", "n_epochs=1", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    rows = json.loads(out.read_text())
    assert [row["arm"] for row in rows] == ["unshielded", "mappo-lagrangian"]
    for row in rows:
        assert {"algo", "train_law", "solved", "agent_steps", "wall_time_s", "budget", "trained", "train_wall_time_s",
                "reference_goals", "checks", "report", "provenance"} <= set(row)
        assert not row["solved"] and row["agent_steps"] is None and row["wall_time_s"] is None
        assert row["report"] == "not solved at 48" and row["report"] in printed
        assert row["trained"] >= 48 and [c["agent_steps"] for c in row["checks"]] == [24, 48]
        assert row["reference_goals"] > 0.5 and row["train_wall_time_s"] > 0
    assert [row["algo"] for row in rows] == ["ppo", "mappo-lagrangian"]


@pytest.mark.parametrize("flags, flag", [
    (["--arms", "info-seeker"], "--arms"),
    (["--budget", "10", "--eval-every", "20"], "--eval-every"),
    (["--against", "."], "--against"),
    (["--set", "n_envs=0"], "--set"),
])
def test_bad_to_solve_flags_exit_2_naming_the_flag(flags, flag, capsys):
    with pytest.raises(SystemExit) as stop:
        bench.main(["train", "--to-solve", *flags])
    assert stop.value.code == 2 and flag in capsys.readouterr().err
