"""ca-train and ca-compare: determinism, resume, errors, and subprocess smoke runs."""

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from train import train as train_module
from train.train import TrainArgs, load_checkpoint, make_vec_env, parse_args, resume_args, train

TINY = dict(timesteps=2000, n_steps=32, batch_size=192, n_epochs=1, n_agents=[3], n_envs=1, max_steps=40, progress=False)


def _metrics(run_dir):
    with (Path(run_dir) / "metrics.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    # Wall time and throughput differ between runs; everything else must not.
    return [{k: v for k, v in row.items() if k not in ("wall_time_s", "agent_steps_per_s")} for row in rows]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """One tiny PPO training (seed 3), shared by the tests of this module that need a trained run."""
    run = tmp_path_factory.mktemp("tiny") / "run"
    return run, train(TrainArgs(run_dir=str(run), seed=3, **TINY))


def test_same_seed_gives_identical_metrics(tiny_run, tmp_path):
    run, first = tiny_run
    second = train(TrainArgs(run_dir=str(tmp_path / "b"), seed=3, **TINY))
    assert first["timesteps"] == second["timesteps"] >= TINY["timesteps"]
    rows = _metrics(run)
    assert rows and rows == _metrics(tmp_path / "b")
    other = train(TrainArgs(run_dir=str(tmp_path / "c"), seed=4, **TINY))
    assert other["timesteps"] == first["timesteps"] and _metrics(tmp_path / "c") != rows


def test_interrupt_saves_a_checkpoint_that_resume_continues(tmp_path, monkeypatch):
    run = tmp_path / "run"
    calls = {"n": 0}
    original = train_module.MetricsLogger.write

    def write_then_interrupt(self, model, logger):
        original(self, model, logger)
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(train_module.MetricsLogger, "write", write_then_interrupt)
    result = train(TrainArgs(run_dir=str(run), seed=0, **{**TINY, "timesteps": 4000}))
    assert result["interrupted"]
    saved = json.loads((run / "checkpoint.json").read_text())
    assert saved["timesteps"] == result["timesteps"] and 0 < saved["timesteps"] < 4000
    assert not (run / "model.zip").exists()

    monkeypatch.setattr(train_module.MetricsLogger, "write", original)
    args = resume_args(str(run), progress=False)
    assert load_checkpoint(run, make_vec_env(args)).num_timesteps == saved["timesteps"]  # count intact
    resumed = train(args)
    assert not resumed["interrupted"] and resumed["timesteps"] >= 4000
    steps = [int(r["timesteps"]) for r in _metrics(run)]
    assert steps == sorted(steps) and steps[-1] == resumed["timesteps"] and min(steps) < saved["timesteps"]
    assert (run / "model.zip").is_file() and not (run / "checkpoint.zip").exists()


def test_corrupt_checkpoint_and_missing_runs_give_clear_errors(tiny_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(tiny_run[0], run)
    (run / "config.json").write_text((run / "config.json").read_text().replace(str(tiny_run[0]), str(run)))
    (run / "checkpoint.zip").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="corrupt"):
        load_checkpoint(run, make_vec_env(resume_args(str(run), progress=False)))
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        load_checkpoint(tmp_path, None)
    with pytest.raises(FileNotFoundError, match="config.json"):
        resume_args(str(tmp_path / "nowhere"))
    with pytest.raises(FileExistsError, match="--force"):
        train(TrainArgs(run_dir=str(run), seed=0, **TINY))


def test_trained_model_evaluates_through_ca_eval(tiny_run, tmp_path):
    from train import evaluate

    model = tiny_run[0] / "model.zip"
    out = tmp_path / "eval.json"
    code = evaluate.main(["--policy", str(model), "--scenario", "antipodal", "--n-agents", "3", "--max-steps", "30",
                          "--seeds", "2", "--shield", "robust", "--json", str(out), "--no-progress"])
    assert code == 0
    summary = json.loads(out.read_text())
    assert summary["metrics"]["episodes"] == 2 and summary["metrics"]["violations"] == 0


def test_shielded_training_logs_the_shield(tmp_path):
    run = tmp_path / "shielded"
    train(TrainArgs(run_dir=str(run), seed=1, shield="robust", intervention_penalty=0.1,
                    scenarios="crossing", **{**TINY, "n_agents": [2], "max_steps": 200, "batch_size": 64}))
    rows = [row for row in csv.DictReader((run / "metrics.csv").open()) if row["intervention_rate"] not in ("", "nan")]
    assert rows and max(float(row["intervention_rate"]) for row in rows) > 0
    assert all(float(row["violations_per_1000_agent_steps"]) == 0.0 for row in rows)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--timesteps", "0"], "--timesteps"),
        (["--shield", "two-vehicle"], "invalid choice"),
        (["--intervention-penalty", "-1", "--shield", "robust"], "--intervention-penalty"),
        (["--intervention-penalty", "0.5"], "needs a shield"),
        (["--scenarios", "nowhere"], "unknown scenario"),
        (["--n-agents", "4,x"], "--n-agents"),
        (["--net-arch", "64,-1"], "--net-arch"),
        (["--no-such-flag"], "unrecognized"),
    ],
)
def test_bad_flags_exit_with_code_2(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        parse_args(argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_n_agents_is_a_list_and_old_run_folders_still_parse():
    assert parse_args(["--n-agents", "4,6"]).n_agents == [4, 6]
    assert parse_args(["--out", "x"]).run_dir == parse_args(["--run-dir", "x"]).run_dir == "x"
    # config.json of runs made before the shared --n-agents flag stored the sizes as text
    assert TrainArgs(n_agents="4,6").mix() == TrainArgs(n_agents=[4, 6]).mix()


def test_compare_bad_flags_exit_with_code_2(capsys):
    from train.compare import parse_args as compare_args

    for argv in (["--preset", "huge"], ["--seeds", "0"], ["--jobs", "0"]):
        with pytest.raises(SystemExit) as exit_info:
            compare_args(argv)
        assert exit_info.value.code == 2


def test_stat_gives_mean_and_student_t_interval():
    from train.compare import stat

    entry = stat([1.0, 2.0, 3.0])
    assert entry["mean"] == pytest.approx(2.0)
    assert entry["ci95"] == pytest.approx(4.303 * 1.0 / 3**0.5)
    assert stat([None, None])["mean"] is None and stat([5.0])["ci95"] is None


def _run(*argv, cwd):
    return subprocess.run([sys.executable, "-m", *argv], cwd=cwd, capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_ca_train_subprocess_writes_a_run_folder(tmp_path):
    done = _run("train.train", "--out", str(tmp_path / "run"), "--timesteps", "1500", "--n-steps", "32",
                "--batch-size", "192", "--n-epochs", "1", "--n-agents", "3", "--n-envs", "1", "--no-progress",
                cwd=Path(__file__).parents[1])
    assert done.returncode == 0, done.stderr
    run = tmp_path / "run"
    config = json.loads((run / "config.json").read_text())
    assert {"args", "env_configs", "versions", "git_commit"} <= set(config)
    assert config["versions"]["stable_baselines3"] and len(config["env_configs"]) == 2
    assert (run / "model.zip").is_file() and any((run / "tb").rglob("events.*"))
    assert _metrics(run)
    evaluated = _run("train.evaluate", "--policy", str(run / "model.zip"), "--scenario", "antipodal", "--n-agents", "5",
                     "--seeds", "1", "--max-steps", "30", "--shield", "robust", "--json", str(tmp_path / "e.json"),
                     "--no-progress", cwd=Path(__file__).parents[1])
    assert evaluated.returncode == 0, evaluated.stderr
    assert json.loads((tmp_path / "e.json").read_text())["metrics"]["violations"] == 0


@pytest.mark.slow
def test_ca_compare_subprocess_writes_results_with_the_documented_schema(tmp_path):
    out = tmp_path / "results"
    done = _run("train.compare", "--out", str(out), "--timesteps", "1200", "--episodes", "1", "--jobs", "2",
                "--no-progress", cwd=Path(__file__).parents[1])
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    from train.compare import CONDITIONS, EVAL_SETS, METRICS

    assert {"preset", "seeds", "timesteps", "wall_time_s", "eval_sets", "conditions"} <= set(summary)
    assert set(summary["conditions"]) == {c.name for c in CONDITIONS}
    for condition in summary["conditions"].values():
        assert {"train_law", "eval_law", "intervention_penalty", "training", "eval"} <= set(condition)
        assert set(condition["eval"]) == {s.name for s in EVAL_SETS}
        for metrics in condition["eval"].values():
            assert set(metrics) == set(METRICS)
            assert all({"mean", "ci95", "values"} <= set(entry) for entry in metrics.values())
    for name in ("shielded", "deploy-only", "shield-aware"):
        for metrics in summary["conditions"][name]["eval"].values():
            assert metrics["violations_per_1000_agent_steps"]["mean"] == 0.0
    assert (out / "summary.md").read_text().startswith("# Shield comparison")
    assert (out / "learning_curves.png").is_file() and (out / "bar_goals_reached.png").is_file()
    assert len(list(out.glob("episode_*.gif"))) == len(CONDITIONS) == len(list(out.glob("separation_*.png")))
    assert "Shield comparison" in done.stdout
