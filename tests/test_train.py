"""ca-train and ca-compare: determinism, resume, signals and checkpoints, run folders, reuse, subprocess runs."""

import csv
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from train import compare as compare_module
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
                          "--episodes", "2", "--shield", "robust", "--json", str(out), "--no-progress"])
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
        (["--shield-option", "engine=compiled"], "needs a shield"),
        (["--shield", "robust", "--shield-option", "engine=fast"], "--shield-option"),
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


def test_shield_options_reach_every_training_env():
    from train.train import make_vec_env

    args = parse_args(["--shield", "robust", "--shield-option", "engine=compiled", "--n-agents", "4"])
    assert args.shield_options == {"engine": "compiled"}
    env = make_vec_env(args)
    assert all(part.shield.options["engine"] == "compiled" for part in env.envs)
    env.close()


def test_n_agents_is_a_list_and_old_run_folders_still_parse():
    assert parse_args(["--n-agents", "4,6"]).n_agents == [4, 6]
    assert parse_args(["--out", "x"]).run_dir == "x"
    with pytest.raises(SystemExit) as error:  # the retired spelling names its replacement
        parse_args(["--run-dir", "x"])
    assert error.value.code == 2
    # config.json of runs made before the shared --n-agents flag stored the sizes as text
    assert TrainArgs(n_agents="4,6").mix() == TrainArgs(n_agents=[4, 6]).mix()


def test_compare_bad_flags_exit_with_code_2(capsys):
    from train.compare import parse_args as compare_args

    for argv in (["--preset", "huge"], ["--seeds", "-1"], ["--seeds", "0,0"], ["--jobs", "0"]):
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
                     "--episodes", "1", "--max-steps", "30", "--shield", "robust", "--json", str(tmp_path / "e.json"),
                     "--no-progress", cwd=Path(__file__).parents[1])
    assert evaluated.returncode == 0, evaluated.stderr
    assert json.loads((tmp_path / "e.json").read_text())["metrics"]["violations"] == 0


def check_compare_outputs(out, command, arms, eval_sets, shielded=("shielded", "deploy-only", "shield-aware")):
    """What every ca-compare run writes under ``out``: summary.json in the documented schema for ``arms`` on
    ``eval_sets`` (0 violations for the ``shielded`` arms among them), summary.md headed by the provenance of
    ``command``, the plots, and one GIF and separation plot per arm. Returns the summary."""
    from train.compare import METRICS

    summary = json.loads((out / "summary.json").read_text())
    assert {"preset", "seeds", "timesteps", "wall_time_s", "env_conditions", "eval_sets", "conditions"} <= set(summary)
    assert summary["preset"] == "tiny" and summary["timesteps"] == 1200 and summary["env_conditions"] == {}
    scale = compare_module.PRESETS["tiny"]["max_steps_scale"]  # 50 steps (64 on random-64)
    assert summary["ppo_shape"] == "tiny"
    lengths = {max(50, int(s.max_steps * scale)) for s in eval_sets}
    assert {s["max_steps"] for s in summary["eval_sets"].values()} == lengths
    assert set(summary["conditions"]) == set(arms)
    for condition in summary["conditions"].values():
        assert {"train_law", "eval_law", "intervention_penalty", "training", "eval"} <= set(condition)
        assert set(condition["eval"]) == {s.name for s in eval_sets}
        for metrics in condition["eval"].values():
            assert set(metrics) == set(METRICS)
            assert all({"mean", "ci95", "values"} <= set(entry) for entry in metrics.values())
    for name in set(shielded) & set(arms):
        for metrics in summary["conditions"][name]["eval"].values():
            assert metrics["violations_per_1000_agent_steps"]["mean"] == 0.0
    assert (out / "summary.md").read_text().startswith("# Shield comparison")
    made = summary["provenance"]  # what made it, named in the page's first lines
    assert made["command"] == command and made["commit"]
    assert any(f"`{made['command']}` at commit {made['commit'][:7]}" in line
               for line in (out / "summary.md").read_text().splitlines()[:8])
    assert (out / "learning_curves.png").is_file() and (out / "bar_goals_reached.png").is_file()
    assert len(list(out.glob("episode_*.gif"))) == len(arms) == len(list(out.glob("separation_*.png")))
    return summary


@pytest.mark.slow
def test_ca_compare_subprocess_writes_results_with_the_documented_schema(tmp_path):
    out = tmp_path / "results"
    done = _run("train.compare", "--out", str(out), "--preset", "tiny", "--jobs", "2", "--no-progress",
                cwd=Path(__file__).parents[1])
    assert done.returncode == 0, done.stderr
    from train.compare import CONDITIONS, EVAL_SETS

    check_compare_outputs(out, f"ca-compare --out {out} --preset tiny --jobs 2 --no-progress",
                          [c.name for c in CONDITIONS], EVAL_SETS)
    assert "Shield comparison" in done.stdout


# --- signals, checkpoints and the run folder -----------------------------------------------------

def _interrupt_at(monkeypatch, call, action):
    """MetricsLogger.write runs ``action()`` after its ``call``-th row (the interrupt test's hook)."""
    calls = {"n": 0}
    original = train_module.MetricsLogger.write

    def write(self, model, logger):
        original(self, model, logger)
        calls["n"] += 1
        if calls["n"] == call:
            action()

    monkeypatch.setattr(train_module.MetricsLogger, "write", write)
    return original


def test_sigterm_saves_a_checkpoint_that_resume_continues(tmp_path, monkeypatch):
    run = tmp_path / "run"
    original = _interrupt_at(monkeypatch, 2, lambda: os.kill(os.getpid(), signal.SIGTERM))
    previous = signal.getsignal(signal.SIGTERM)
    result = train(TrainArgs(run_dir=str(run), seed=0, **{**TINY, "timesteps": 4000}))
    assert signal.getsignal(signal.SIGTERM) == previous  # handlers restored
    assert result["interrupted"] and result["signal"] == "SIGTERM"
    assert (run / "checkpoint.zip").is_file() and not (run / "model.zip").exists()
    assert json.loads((run / "checkpoint.json").read_text())["timesteps"] == result["timesteps"]
    assert not [p for p in run.iterdir() if p.name.startswith(".")]  # no temporary file left
    monkeypatch.setattr(train_module.MetricsLogger, "write", original)
    resumed = train(resume_args(str(run), progress=False))
    assert not resumed["interrupted"] and resumed["timesteps"] >= 4000 and (run / "model.zip").is_file()
    assert not (run / "checkpoint.zip").exists()


def test_a_second_signal_while_saving_is_ignored(tmp_path, monkeypatch, capsys):
    run = tmp_path / "run"
    _interrupt_at(monkeypatch, 2, lambda: os.kill(os.getpid(), signal.SIGINT))
    save = train_module.save_model

    def save_under_fire(model, path):
        os.kill(os.getpid(), signal.SIGINT)  # the impatient second Ctrl-C, while the checkpoint is written
        os.kill(os.getpid(), signal.SIGTERM)
        save(model, path)

    monkeypatch.setattr(train_module, "save_model", save_under_fire)
    code = train_module.main(["--out", str(run), "--timesteps", "4000", "--n-steps", "32", "--batch-size", "192",
                              "--n-epochs", "1", "--n-agents", "3", "--n-envs", "1", "--max-steps", "40", "--no-progress"])
    assert code == 130  # the first signal's code, after a finished save
    err = capsys.readouterr().err
    assert "ignored while saving" in err and "--resume" in err
    assert load_checkpoint(run, make_vec_env(resume_args(str(run), progress=False))).num_timesteps > 0


def test_signal_during_a_periodic_checkpoint_waits_for_the_save(tmp_path, monkeypatch):
    run = tmp_path / "run"
    saves = []
    original = train_module.save_checkpoint

    def save_then_signal(model, run_dir, target):
        if not saves:
            os.kill(os.getpid(), signal.SIGTERM)  # arrives during the first periodic save
        original(model, run_dir, target)
        saves.append(model.num_timesteps)

    monkeypatch.setattr(train_module, "save_checkpoint", save_then_signal)
    result = train(TrainArgs(run_dir=str(run), seed=0, checkpoint_every=300, **{**TINY, "timesteps": 4000}))
    assert result["interrupted"] and result["signal"] == "SIGTERM"
    assert len(saves) == 2 and saves[0] >= 300  # the periodic save finished, then the interrupt's own
    assert saved_steps(run) == result["timesteps"]


def saved_steps(run):
    return train_module.saved_timesteps(run / "checkpoint.zip")


def test_periodic_checkpoint_survives_a_crash_and_resume_drops_later_rows(tmp_path, monkeypatch):
    run = tmp_path / "run"

    def crash():
        raise RuntimeError("power cut")

    original = _interrupt_at(monkeypatch, 6, crash)
    with pytest.raises(RuntimeError, match="power cut"):
        train(TrainArgs(run_dir=str(run), seed=0, checkpoint_every=400, **{**TINY, "timesteps": 4000}))
    at = saved_steps(run)
    assert 400 <= at < 4000
    assert max(int(r["timesteps"]) for r in _metrics(run)) > at  # rows logged after the checkpoint
    monkeypatch.setattr(train_module.MetricsLogger, "write", original)
    resumed = train(resume_args(str(run), progress=False))
    assert resumed["timesteps"] >= 4000 and not resumed["interrupted"]
    steps = [int(r["timesteps"]) for r in _metrics(run)]
    assert steps == sorted(set(steps)), "a resumed run's metrics continue the run, never repeat it"


class _HalfWriter:
    """A model whose save writes half a file and is interrupted."""

    num_timesteps = 5

    def save(self, handle):
        handle.write(b"PK-half")
        raise KeyboardInterrupt


def test_an_interrupted_save_keeps_the_previous_file(tmp_path):
    path = tmp_path / "checkpoint.zip"
    path.write_bytes(b"the previous checkpoint")
    with pytest.raises(KeyboardInterrupt):
        train_module.save_model(_HalfWriter(), path)
    assert path.read_bytes() == b"the previous checkpoint"
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.zip"]


def test_a_folder_holding_a_run_is_never_mixed(tiny_run, tmp_path, capsys):
    run = tmp_path / "old"
    run.mkdir()
    (run / "metrics.csv").write_text("timesteps\n1\n")
    with pytest.raises(FileExistsError, match="metrics.csv"):
        train(TrainArgs(run_dir=str(run), seed=0, **TINY))
    with pytest.raises(SystemExit) as error:
        train_module.main(["--out", str(run), "--no-progress"])
    assert error.value.code == 2
    err = capsys.readouterr().err
    assert "argument --out" in err and "--force" in err and "--resume" in err
    assert (run / "metrics.csv").read_text() == "timesteps\n1\n"  # nothing lost
    forced = train(TrainArgs(run_dir=str(run), seed=0, force=True, **TINY))
    assert [int(r["timesteps"]) for r in _metrics(run)][-1] == forced["timesteps"]
    assert all(r["timesteps"] != "1" for r in _metrics(run))


def _copy_run(tiny_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(tiny_run[0], run)
    return run


def test_resume_with_timesteps_extends_or_refuses(tiny_run, tmp_path, capsys):
    run = _copy_run(tiny_run, tmp_path)
    trained = tiny_run[1]["timesteps"]
    with pytest.raises(FileNotFoundError, match="extend"):
        resume_args(str(run), progress=False)  # finished, and no new target
    with pytest.raises(ValueError, match="--timesteps"):
        resume_args(str(run), progress=False, timesteps=trained)
    with pytest.raises(SystemExit) as error:
        train_module.main(["--resume", str(run), "--timesteps", "100", "--no-progress"])
    assert error.value.code == 2 and "already trained" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train_module.main(["--resume", str(run), "--learning-rate", "0.1", "--timesteps", "9000"])
    assert "--learning-rate cannot be changed" in capsys.readouterr().err
    args = resume_args(str(run), progress=False, timesteps=trained + 500)
    extended = train(args)
    assert extended["timesteps"] >= trained + 500 and not extended["interrupted"]
    assert json.loads((run / "config.json").read_text())["args"]["timesteps"] == trained + 500
    steps = [int(r["timesteps"]) for r in _metrics(run)]
    assert steps == sorted(set(steps)) and steps[-1] == extended["timesteps"]


def test_resume_with_an_unknown_config_key_is_a_clear_error(tiny_run, tmp_path):
    run = _copy_run(tiny_run, tmp_path)
    config = json.loads((run / "config.json").read_text())
    config["args"]["warp_drive"] = True
    (run / "config.json").write_text(json.dumps(config))
    with pytest.raises(ValueError, match=r"unknown argument\(s\) \['warp_drive'\]"):
        resume_args(str(run), timesteps=10**6)
    config["args"].pop("warp_drive")
    config["args"]["learning_rate"] = "fast"
    (run / "config.json").write_text(json.dumps(config))
    with pytest.raises(ValueError, match="--learning-rate"):
        resume_args(str(run), timesteps=10**6)


@pytest.mark.parametrize("flag", ["--learning-rate", "--ent-coef", "--log-std-init", "--gamma", "--clip-range",
                                  "--intervention-penalty", "--penalty-separation", "--gae-lambda"])
@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_every_float_flag_of_ca_train_is_finite(flag, value, capsys):
    with pytest.raises(SystemExit) as error:
        parse_args([flag, value])
    assert error.value.code == 2 and flag in capsys.readouterr().err
    with pytest.raises(ValueError, match=flag):  # the Python API checks the same
        TrainArgs(**{flag[2:].replace("-", "_"): float(value)}).validate()


def test_ca_train_sigterm_exits_143_with_a_checkpoint(tmp_path):
    """The real signal from outside, in a subprocess: exit code 143 and a checkpoint to resume."""
    run = tmp_path / "run"
    process = subprocess.Popen(
        [sys.executable, "-m", "train.train", "--out", str(run), "--timesteps", "10000000", "--n-steps", "32",
         "--batch-size", "192", "--n-epochs", "1", "--n-agents", "3", "--n-envs", "1", "--max-steps", "40",
         "--no-progress"], cwd=Path(__file__).parents[1], stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 300  # a safety net, not a timing assertion
        while not (run / "metrics.csv").is_file() or len((run / "metrics.csv").read_text().splitlines()) < 3:
            assert process.poll() is None, process.stderr.read()
            if time.monotonic() > deadline:
                pytest.fail("training never logged a row")
            time.sleep(0.2)
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=300)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 143, err
    assert "SIGTERM" in err and "--resume" in err and "Traceback" not in err
    assert (run / "checkpoint.zip").is_file() and not (run / "model.zip").exists()
    assert train_module.saved_timesteps(run / "checkpoint.zip") == json.loads((run / "checkpoint.json").read_text())["timesteps"]


# --- ca-compare: reuse only a training of the same configuration --------------------------------

def _fake_trainings(args, out, **changes):
    """Run folders as ca-compare leaves them, without training (config.json, model.zip, train_result.json)."""
    import dataclasses

    for train_args in compare_module.all_training_args(args, out):
        run = Path(train_args.run_dir)
        run.mkdir(parents=True, exist_ok=True)
        saved = {**dataclasses.asdict(train_args), **changes}
        (run / "config.json").write_text(json.dumps({"args": saved}))
        (run / "model.zip").write_bytes(b"model")
        (run / "train_result.json").write_text(json.dumps({"run_dir": str(run), "timesteps": 1, "interrupted": False,
                                                           "agent_steps_per_s": 1.0}))


def test_compare_reuses_only_trainings_of_the_same_configuration(tmp_path, capsys):
    out = tmp_path / "results"
    first = compare_module.parse_args(["--out", str(out), "--timesteps", "1000"])
    _fake_trainings(first, out)
    compare_module.check_reuse(first, out)  # same arguments: reused
    result = compare_module._train_one((compare_module.all_training_args(first, out)[0], False))
    assert result["timesteps"] == 1  # the saved result, no training
    second = compare_module.parse_args(["--out", str(out), "--timesteps", "160000"])
    with pytest.raises(ValueError, match=r"timesteps 1000 -> 160000"):
        compare_module.check_reuse(second, out)
    with pytest.raises(SystemExit) as error:
        compare_module.main(["--out", str(out), "--timesteps", "160000", "--no-progress"])
    assert error.value.code == 2
    err = capsys.readouterr().err
    assert "argument --out" in err and "--force" in err and "new --out" in err
    compare_module.check_reuse(compare_module.parse_args(["--out", str(out), "--timesteps", "160000", "--force"]), out)
    with pytest.raises(ValueError, match="timesteps"):  # quick and standard do not mix either
        compare_module.check_reuse(compare_module.parse_args(["--out", str(out), "--preset", "standard"]), out)


def test_compare_reuses_a_results_folder_from_where_it_lies_after_a_copy(tmp_path):
    """A results folder copied elsewhere is reused from the copy: the saved train_result.json names the old folder,
    which the evaluation must not read (it may be gone)."""
    old = tmp_path / "old"
    args = compare_module.parse_args(["--out", str(old), "--timesteps", "1000"])
    _fake_trainings(args, old)
    new = tmp_path / "new"
    shutil.copytree(old, new)
    shutil.rmtree(old)
    moved = compare_module.parse_args(["--out", str(new), "--timesteps", "1000"])
    for train_args in compare_module.all_training_args(moved, new):
        result = compare_module._train_one((train_args, False))
        assert result["timesteps"] == 1  # reused, not trained
        assert Path(result["run_dir"]) == Path(train_args.run_dir) and Path(result["run_dir"]).parent.parent == new
        assert compare_module.model_path(result["run_dir"]).is_file()


def test_compare_ignores_arguments_that_do_not_change_the_training(tmp_path):
    out = tmp_path / "results"
    args = compare_module.parse_args(["--out", str(out), "--timesteps", "1000"])
    _fake_trainings(args, out, progress=True, checkpoint_every=500, n_agents="4,6,8")
    compare_module.check_reuse(args, out)
    _fake_trainings(args, out, learning_rate=1e-3)
    with pytest.raises(ValueError, match="learning_rate"):
        compare_module.check_reuse(args, out)


def test_compare_out_that_is_a_file_exits_2(tmp_path, capsys):
    path = tmp_path / "file"
    path.write_text("x")
    with pytest.raises(SystemExit) as error:
        compare_module.main(["--out", str(path)])
    assert error.value.code == 2 and "--out" in capsys.readouterr().err


def test_compare_fast_ppo_shape_sets_every_training_and_is_not_reused_for_the_default(tmp_path):
    out = tmp_path / "results"
    default = compare_module.parse_args(["--out", str(out), "--timesteps", "1000", "--ppo-shape", "default"])
    fast = compare_module.parse_args(["--out", str(out), "--timesteps", "1000", "--ppo-shape", "fast"])
    quick = compare_module.parse_args(["--out", str(out), "--timesteps", "1000"])  # the quick preset's shape: fast
    standard = compare_module.parse_args(["--out", str(out), "--timesteps", "1000", "--preset", "standard"])
    assert (quick.shape(), standard.shape()) == ("fast", "default")
    assert compare_module.all_training_args(quick, out) == compare_module.all_training_args(fast, out)
    for args in compare_module.all_training_args(fast, out):
        assert (args.n_envs, args.n_steps, args.batch_size, args.n_epochs) == (8, 64, 2304, 6)
    for args in compare_module.all_training_args(default, out):
        assert (args.n_envs, args.n_steps, args.batch_size, args.n_epochs) == (2, 128, 1152, 10)
    tiny = compare_module.parse_args(["--out", str(out), "--preset", "tiny"])  # the tiny preset's shape: tiny
    assert [(a.n_envs, a.n_steps, a.batch_size, a.n_epochs) for a in compare_module.all_training_args(tiny, out)] == \
        [(1, 16, 576, 1)] * len({c.training_key for c in compare_module.CONDITIONS})
    _fake_trainings(default, out)
    with pytest.raises(ValueError, match="n_envs 2 -> 8"):
        compare_module.check_reuse(fast, out)
    with pytest.raises(ValueError, match="--ppo-shape"):
        compare_module.CompareArgs(out=str(tmp_path / "other"), ppo_shape="quick").validate()


def test_trained_model_keeps_ppo_adam_settings_with_foreach_kernels(tiny_run):
    from stable_baselines3 import PPO

    run, _ = tiny_run
    defaults = PPO.load(run / "model.zip", device="cpu").policy.optimizer.defaults
    assert defaults["eps"] == 1e-5 and defaults["foreach"] is True  # SB3's PPO eps, kept when kwargs are passed


def test_compare_shield_options_reach_the_robust_trainings_and_evaluations_only(tmp_path, monkeypatch, capsys):
    out = tmp_path / "results"
    argv = ["--out", str(out), "--timesteps", "1000", "--arms", "unshielded,shielded,paper-law,shield-aware",
            "--shield-option", "engine=compiled", "--shield-option", "creep_speed=0.2"]
    args = compare_module.parse_args(argv)
    options = {"engine": "compiled", "creep_speed": 0.2}
    assert args.shield_options == options
    laws = {Path(t.run_dir).name.split("-seed")[0]: (t.shield, t.shield_options)
            for t in compare_module.all_training_args(args, out)}
    assert laws == {"train-none": ("none", {}), "train-robust": ("robust", options),
                    "train-many-vehicle": ("many-vehicle", {}), "train-robust-penalty0.1": ("robust", options)}
    # A training made without the options is not reused for a run with them.
    plain = compare_module.parse_args(argv[:6])
    _fake_trainings(plain, out)
    with pytest.raises(ValueError, match=r"shield_options \{\} -> \{'engine': 'compiled', 'creep_speed': 0.2\}"):
        compare_module.check_reuse(args, out)
    # Evaluations: the options go to the jobs under the robust law (unshielded policies are evaluated
    # without a shield, paper-law's under many-vehicle).
    cells = []
    monkeypatch.setattr(compare_module, "run_grid", lambda grid, measure, *rest, **kw: cells.extend(grid) or [{}] * len(grid))
    trained = {(t.training_key, 0): {"run_dir": str(out / "runs" / f"{t.training_key}-seed0")} for t in args.trained()}
    compare_module.evaluate_all(args, out, trained)
    assert [(c.law, c.shield_options()) for c in cells if c.tags["eval_set"] == "antipodal-8"] == [
        ("none", {}), ("robust", options), ("many-vehicle", {}), ("robust", options)]
    assert len(cells) == 4 * len(args.eval_sets())
    summary = compare_module.summarise(args, {k: {**v, "agent_steps_per_s": 1.0} for k, v in trained.items()},
                                       {(c.name, 0): {s.name: {m: 0.0 for m in args.metrics()} for s in args.eval_sets()}
                                        for c in args.selected()}, 1.0)
    assert summary["shield_options"] == options
    assert '{"engine": "compiled", "creep_speed": 0.2}' in compare_module.markdown(summary)


@pytest.mark.parametrize("argv, message", [
    (["--shield-option", "engine=fast"], r"argument --shield-option: .*engine"),
    (["--shield-option", "turnn=1"], r"argument --shield-option: .*turnn"),
    (["--shield-option", "separate=maybe"], r"argument --shield-option: .*separate must be a bool"),
    (["--shield-option", "horizon=5"], r"argument --shield-option: .*horizon was removed"),
    (["--shield-option", "engine=compiled", "--arms", "unshielded,paper-law"], r"argument --shield-option: none of"),
])
def test_compare_bad_shield_options_exit_2_naming_the_flag(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as error:
        compare_module.parse_args(["--out", str(tmp_path / "c")] + argv)
    assert error.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert re.search(message, err), err


def test_a_resumed_run_reseeds_its_envs_by_where_it_resumes():
    # Each chunk of a training in chunks (ca-bench train --to-solve) starts on fresh starts, not the same ones.
    from train.train import resume_seed

    assert resume_seed(0, 200_000) == resume_seed(0, 200_000)
    seeds = {resume_seed(seed, trained) for seed in (0, 1) for trained in (0, 200_000, 405_504)}
    assert len(seeds) == 6 and all(0 <= s < 2**32 for s in seeds)
