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


def test_folder_needs_to_solve_and_a_folder(tmp_path, capsys):
    for flags in (["--folder", str(tmp_path)], ["--to-solve", "--folder", str(tmp_path / "file")]):
        (tmp_path / "file").write_text("")
        with pytest.raises(SystemExit) as stop:
            bench.main(["train", *flags])
        assert stop.value.code == 2 and "--folder" in capsys.readouterr().err


TINY = dict(n_envs=1, n_steps=8, scenarios="random", n_agents=[3], batch_size=8, n_epochs=1)


def test_full_curve_trains_to_the_budget_and_keeps_the_first_solved_check(tmp_path, monkeypatch):
    # Every check passes, so only --full-curve can carry an arm past its first one.
    monkeypatch.setattr(bench, "solve_check", lambda *a, **k: {"goals": 1.0, "violations": 0, "solved": True})
    stop, full = (bench.bench_to_solve(["unshielded"], budget=72, eval_every=24, episodes=1, folder=str(tmp_path / f),
                                       full_curve=f == "full", **TINY)[0] for f in ("stop", "full"))
    assert [c["agent_steps"] for c in stop["checks"]] == [24] and stop["trained"] == 24
    assert [c["agent_steps"] for c in full["checks"]] == [24, 48, 72] and full["trained"] == 72
    for row in (stop, full):
        assert row["solved"] and row["agent_steps"] == 24 and row["report"].startswith("solved at 24 agent-steps")
    assert full["wall_time_s"] == full["checks"][0]["train_wall_time_s"] < full["train_wall_time_s"]
    assert full["flattens_at"] == 24 and stop["flattens_at"] is None


@pytest.mark.parametrize("goals, expected", [
    ([0.1, 0.3, 0.6, 0.8, 0.82, 0.79, 0.84], 400),  # level within 0.05 from the fourth check on
    ([0.1, 0.3, 0.6, 0.8], None),  # still rising at the end
    ([0.5, 0.52, 0.49], 100),  # level from the start
    ([0.2, 0.9, 0.1, 0.5, 0.52], 200),  # a dip does not hide the best check
    ([0.5, 0.5], None),  # too few checks to tell
])
def test_flattens_at_is_the_first_check_no_later_one_beats_by_the_tolerance(goals, expected):
    checks = [{"agent_steps": 100 * (k + 1), "goals": g} for k, g in enumerate(goals)]
    assert bench.flattens_at(checks) == expected


def test_flattens_at_refuses_a_bad_tolerance():
    with pytest.raises(ValueError, match="tolerance"):
        bench.flattens_at([{"agent_steps": 1, "goals": 0.0}] * 3, tolerance=float("nan"))


@pytest.mark.parametrize("arm", ["shielded", "ppo-lagrangian"])
def test_a_chunk_resumes_the_optimiser_and_the_multiplier(arm, tmp_path):
    # The to-solve path trains each arm in --resume chunks: the next chunk must go on with Adam's moments (and
    # the PID multiplier's state), not restart them, or the chunked curve is not ca-train's.
    import dataclasses

    from stable_baselines3 import PPO

    from train.lagrangian import LagrangianPPO
    from train.train import train

    args = dataclasses.replace(compare.training_args(compare.ALL_CONDITIONS[arm], 0, 48, tmp_path, ppo_shape="fast"),
                               **TINY)
    cls = LagrangianPPO if arm == "ppo-lagrangian" else PPO

    def saved():
        model = cls.load(f"{args.run_dir}/model.zip", device="cpu")
        steps = {float(s["step"]) for s in model.policy.optimizer.state_dict()["state"].values()}
        return model.num_timesteps, steps, getattr(model, "multiplier", None)

    train(args)
    trained, steps, multiplier = saved()
    train(dataclasses.replace(args, resume=args.run_dir, force=False, timesteps=96))
    trained2, steps2, multiplier2 = saved()
    assert (trained, trained2) == (48, 96) and len(steps) == 1 and steps2 == {2 * next(iter(steps))}
    if arm == "ppo-lagrangian":
        assert len(multiplier2.history) > len(multiplier.history) and multiplier2.smoothed_error < multiplier.smoothed_error
