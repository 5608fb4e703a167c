"""The RLlib backend of ca-train (train/rllib.py): the missing-extra error, and a short shielded training.

The training tests need the [ray] extra (``pytest.importorskip("ray")``) and run on a local Ray
instance started here (``num_cpus=2``, no dashboard, no network).
"""

from __future__ import annotations

import builtins
import csv
import json
import resource
from pathlib import Path

import numpy as np
import pytest

from train import evaluate, rllib
from train.train import TrainArgs, main, resume_args, train


def _hide_ray(monkeypatch):
    real = builtins.__import__

    def fake(name, *args, **kwargs):
        if name == "ray" or name.startswith("ray."):
            raise ModuleNotFoundError(f"No module named {name!r}")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake)


def test_missing_ray_is_an_error_naming_the_extra(monkeypatch, tmp_path, capsys):
    _hide_ray(monkeypatch)
    with pytest.raises(ModuleNotFoundError, match=r'pip install "quadswarm-shield\[ray\]"'):
        rllib.require_ray()
    out = tmp_path / "run"
    assert main(["--backend", "rllib", "--out", str(out), "--timesteps", "100", "--no-progress"]) == 2
    assert 'pip install "quadswarm-shield[ray]"' in capsys.readouterr().err
    assert not out.exists()  # refused before the run folder was made


def test_num_env_runners_needs_the_rllib_backend():
    with pytest.raises(ValueError, match="--num-env-runners"):
        TrainArgs(num_env_runners=2).validate()


@pytest.fixture(scope="module")
def local_ray():
    """A local Ray instance; the suite's address-space ceiling (tests/conftest.py) is lifted while it runs,
    since Ray's processes map far more virtual memory than they use (the object store, thread stacks)."""
    ray = pytest.importorskip("ray")
    pytest.importorskip("ray.rllib")
    limit = resource.getrlimit(resource.RLIMIT_AS)
    resource.setrlimit(resource.RLIMIT_AS, (limit[1], limit[1]))
    try:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, object_store_memory=200 * 2**20)
        yield ray
    finally:
        ray.shutdown()
        resource.setrlimit(resource.RLIMIT_AS, limit)


def _rows(path):
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def _train_resume_and_evaluate(tmp_path, dim: int) -> None:
    """A short shielded RLlib training of random 2 in ``dim`` dimensions, extended from its checkpoint, then
    evaluated by ca-eval against standing still (the assertions of both training tests below)."""
    run = tmp_path / "run"
    args = TrainArgs(run_dir=str(run), backend="rllib", timesteps=2400, scenarios="random", n_agents=[2], n_envs=4,
                     max_steps=60, n_steps=60, batch_size=120, n_epochs=8, learning_rate=3e-3, shield="robust",
                     intervention_penalty=0.1, progress=False, dim=dim)
    first = train(args)
    assert first["timesteps"] == 2400 and not first["interrupted"]
    assert {"config.json", "metrics.csv", "tb", "rllib_checkpoint", "checkpoint.json"} <= {p.name for p in run.iterdir()}
    saved = json.loads((run / "config.json").read_text())["args"]
    assert saved["backend"] == "rllib" and saved["dim"] == dim
    # Extend the run from its checkpoint: the metrics continue where they stopped.
    second = train(resume_args(str(run), progress=False, timesteps=4800))
    assert second["timesteps"] == 4800
    rows = _rows(run / "metrics.csv")
    steps = [int(row["timesteps"]) for row in rows]
    assert steps == sorted(steps) and steps[-1] == 4800 and len(steps) == 10
    returns = np.array([float(row["ep_return_mean"]) for row in rows])
    assert returns[-3:].mean() > returns[:2].mean() + 0.5, returns
    # The shield's statistics were logged for every iteration, and no training episode came within d_min
    # (that the shield does intervene in this env is the next test's).
    assert all(np.isfinite(float(row["intervention_rate"])) for row in rows)
    assert all(float(row["violations_per_1000_agent_steps"]) == 0 for row in rows)
    # ca-eval reads the run's policy (the shared RLModule, acting deterministically): on the training
    # scenario it earns more than standing still, through the same rollouts as an SB3 model.
    # The run is evaluated at the dim its config.json records; the scripted baseline is told it.
    summaries = {}
    for policy in (str(run), "zero"):
        out = tmp_path / f"eval_{policy == 'zero'}.json"
        given_dim = ["--dim", str(dim)] if policy == "zero" else []
        assert evaluate.main(["--policy", policy, "--scenario", "random", "--n-agents", "2", "--max-steps", "60",
                              "--neighbors-observed", str(args.neighbors_observed), "--penalty-separation",
                              str(args.penalty_separation), "--episodes", "4", "--shield", "robust", "--json",
                              str(out), "--no-progress", *given_dim]) == 0
        summaries[policy] = json.loads(out.read_text())
        assert summaries[policy]["config"]["dim"] == dim
    assert summaries[str(run)]["metrics"]["mean_return"] > summaries["zero"]["metrics"]["mean_return"] + 0.5
    assert summaries[str(run)]["policy"] == str(run)
    assert summaries[str(run)]["metrics"]["violations"] == 0
    # A module trained on other observations is refused before any episode runs.
    assert evaluate.main(["--policy", str(run), "--scenario", "random", "--n-agents", "2", "--neighbors-observed",
                          str(args.neighbors_observed + 1), "--episodes", "1", "--no-progress"]) == 2


@pytest.mark.slow
def test_shielded_rllib_training_raises_the_return_and_resumes(local_ray, tmp_path):
    _train_resume_and_evaluate(tmp_path, dim=2)


@pytest.mark.slow
def test_shielded_rllib_training_in_space(local_ray, tmp_path):
    """The same training with the vehicles in 3-D (``--dim 3``): observations of 34, actions in Box(-1, 1, (3,))."""
    _train_resume_and_evaluate(tmp_path, dim=3)


def test_eval_of_a_folder_without_an_rllib_checkpoint_exits_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as error:
        evaluate.main(["--policy", str(tmp_path)])
    assert error.value.code == 2 and "RLlib checkpoint" in capsys.readouterr().err


def _fly_crossing(penalty: float) -> tuple[int, dict]:
    args = TrainArgs(run_dir="unused", backend="rllib", scenarios="crossing", n_agents=[2], max_steps=200,
                     shield="robust", intervention_penalty=penalty)
    env = rllib.make_env(rllib.env_settings(args))
    observations, infos = env.reset(seed=3)
    from ca_env.episode import BASE_INFO_KEYS, SHIELD_INFO_KEYS

    assert all(set(info) == set(BASE_INFO_KEYS + SHIELD_INFO_KEYS) for info in infos.values())  # the flat schema
    active, stats = 0, None
    for _ in range(200):
        actions = {a: o[:2] / max(np.linalg.norm(o[:2]), 1e-9) for a, o in observations.items()}  # toward the goal
        observations, rewards, terminated, truncated, infos = env.step(actions)
        active += sum(info["shield_active"] for info in infos.values())
        stats = infos["quad_0"].get("episode_stats", stats)
        if terminated["__all__"] or truncated["__all__"]:
            break
    return active, stats


def test_multi_agent_env_steps_through_the_shield_with_the_penalty(local_ray):
    """Two vehicles of `crossing` flown straight at their goals meet mid-way: the robust shield overrides
    them, and the return is lowered by exactly penalty x correction (the trajectory is the same)."""
    active, penalised = _fly_crossing(0.5)
    _, free = _fly_crossing(0.0)
    assert active > 0 and penalised["intervention_rate"] > 0 and penalised["violations"] == 0
    assert penalised["steps"] == free["steps"] and penalised["mean_correction"] == free["mean_correction"] > 0
    # mean_return: per-agent sum over the episode; mean_correction: per agent-step.
    expected = free["mean_return"] - 0.5 * penalised["mean_correction"] * penalised["steps"]
    assert penalised["mean_return"] == pytest.approx(expected, rel=1e-9, abs=1e-9)


def test_compare_ray_without_the_extra_exits_2_naming_it(monkeypatch, tmp_path, capsys):
    from train import compare

    _hide_ray(monkeypatch)
    with pytest.raises(SystemExit) as exit_info:
        compare.main(["--out", str(tmp_path / "results"), "--ray", "local", "--no-progress"])
    assert exit_info.value.code == 2
    assert 'pip install "quadswarm-shield[ray]"' in capsys.readouterr().err


@pytest.mark.slow
def test_compare_on_ray_tasks_writes_the_local_schema_and_reuses_trainings(local_ray, tmp_path, capsys):
    from train import compare
    from train.compare import ALL_CONDITIONS, EVAL_SETS, METRICS

    # Two arms that share one training (deploy-only evaluates the unshielded policy under the shield): the schema,
    # a shielded and an unshielded evaluation and the reuse are what this test checks, at a quarter of the
    # default five arms' time on Ray.
    arms = ("unshielded", "deploy-only")
    conditions = tuple(ALL_CONDITIONS[name] for name in arms)
    out = tmp_path / "results"
    argv = ["--out", str(out), "--preset", "tiny", "--timesteps", "600", "--arms", ",".join(arms), "--ray", "auto",
            "--no-progress"]
    assert compare.main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert {"preset", "seeds", "timesteps", "wall_time_s", "eval_sets", "conditions"} <= set(summary)
    assert set(summary["conditions"]) == set(arms)
    for condition in summary["conditions"].values():
        assert {"train_law", "eval_law", "intervention_penalty", "training", "eval"} <= set(condition)
        assert set(condition["eval"]) == {s.name for s in EVAL_SETS}
        for metrics in condition["eval"].values():
            assert set(metrics) == set(METRICS)
    models = sorted(out.glob("runs/*/model.zip"))
    assert len(models) == len({c.training_key for c in conditions}) == 1
    stamps = [m.stat().st_mtime_ns for m in models]
    # Training again on Ray reuses the finished trainings (their results come back, nothing is retrained).
    again = compare.train_all(compare.parse_args(argv), out)
    assert {Path(result["run_dir"]).resolve() for result in again.values()} == {m.parent.resolve() for m in models}
    assert [m.stat().st_mtime_ns for m in models] == stamps


def test_eval_of_an_rllib_run_without_the_extra_exits_2_naming_it(monkeypatch, tmp_path, capsys):
    module = tmp_path / rllib.CHECKPOINT_DIR / "learner_group" / "learner" / "rl_module" / rllib.POLICY
    module.mkdir(parents=True)
    (module / "module_state.pkl").write_bytes(b"")
    assert rllib.module_path(tmp_path) == module and rllib.module_path(tmp_path / rllib.CHECKPOINT_DIR) == module

    _hide_ray(monkeypatch)
    with pytest.raises(SystemExit) as error:
        evaluate.main(["--policy", str(tmp_path)])
    err = capsys.readouterr().err
    assert error.value.code == 2 and "quadswarm-shield[ray]" in err and "ca-eval of an RLlib run" in err


@pytest.mark.slow
def test_ray_tasks_give_the_same_results_in_job_order(local_ray):
    """train.executor on Ray gives the serial results in job order, and a job's ValueError reaches the caller.
    Here, beside the other Ray tests, on their one local instance: a second Ray instance started in another
    test worker under the suite's address-space ceiling crashed that worker (CI, 1 run in 4)."""
    from train import executor
    from train.statistics import t_quantile_95  # a function Ray's workers can import (not this test module)

    jobs = [1, 2, 31, 4]
    assert executor.run_jobs(t_quantile_95, jobs, ray_address="local") == executor.run_jobs(t_quantile_95, jobs)
    with pytest.raises(ValueError, match="dof"):
        executor.run_jobs(t_quantile_95, [1, 0], ray_address="local")

