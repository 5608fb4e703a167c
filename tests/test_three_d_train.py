"""Training in 3-D (issue 26): ``ca-train --dim 3``, ``ca-eval`` of its model at dim 3, ``ca-compare --dim 3``
through every phase, and the refusal of an arm whose law is planar (before any training)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ca_env.config import EnvConfig
from test_train import check_compare_outputs
from train import compare
from train import evaluate as ev
from train.train import TrainArgs, parse_args, train

#: A few hundred agent-steps: 2 rollouts of 16 steps on 3 vehicles of each scenario.
TINY_3D = dict(timesteps=300, n_steps=16, batch_size=96, n_epochs=1, n_agents=[3], n_envs=1, max_steps=40,
               progress=False, dim=3)


def exits_2(function, argv, capsys) -> str:
    """The one error line of a command that exits with code 2 (argparse's usage lines before it aside)."""
    with pytest.raises(SystemExit) as exit_info:
        function(argv)
    assert exit_info.value.code == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if ": error: " in line]
    assert len(lines) == 1
    return lines[0]


@pytest.fixture(scope="module")
def run_3d(tmp_path_factory):
    """One ca-train --dim 3 run of a few hundred agent-steps (shared by this module's tests)."""
    run = tmp_path_factory.mktemp("train3d") / "run"
    return run, train(TrainArgs(run_dir=str(run), seed=1, **TINY_3D))


def test_ca_train_dim_3_trains_on_3d_observations_and_actions(run_3d):
    from stable_baselines3 import PPO

    run, result = run_3d
    assert not result["interrupted"] and result["timesteps"] >= TINY_3D["timesteps"]
    config = json.loads((run / "config.json").read_text())
    assert config["args"]["dim"] == 3 and {c["dim"] for c in config["env_configs"]} == {3}
    model = PPO.load(str(run / "model.zip"), device="cpu")
    assert model.action_space.shape == (3,)  # (x, y, z) accelerations
    assert model.observation_space.shape == (EnvConfig(dim=3).observation_size,)
    assert EnvConfig(dim=3).observation_size != EnvConfig().observation_size
    assert (run / "metrics.csv").read_text().count("\n") >= 2  # header and a row per rollout


def test_ca_eval_reads_the_dimension_of_its_training(run_3d, tmp_path, capsys):
    run, _ = run_3d
    out = tmp_path / "e.json"
    code = ev.main(["--policy", str(run / "model.zip"), "--scenario", "antipodal", "--n-agents", "4", "--episodes",
                    "1", "--max-steps", "30", "--shield", "bvc", "--json", str(out), "--no-progress"])
    assert code == 0
    assert "dim 3 of its training" in capsys.readouterr().out
    summary = json.loads(out.read_text())
    assert summary["config"]["dim"] == 3 and summary["shield"]["law"] == "bvc"
    assert summary["metrics"]["violations"] == 0
    # --dim 2 given: the planar observation does not fit the 3-D model; one line, exit 2
    assert ev.main(["--policy", str(run / "model.zip"), "--dim", "2", "--episodes", "1", "--no-progress"]) == 2
    assert "expects observations of shape (34,)" in capsys.readouterr().err


def test_mappo_trains_in_3d_and_ca_eval_runs_its_model_pt_at_dim_3(tmp_path, capsys):
    from agents import make_policy

    run = tmp_path / "mappo"
    args = TrainArgs(run_dir=str(run), backend="torchrl", algo="mappo", scenarios="antipodal", n_agents=[3],
                     timesteps=1, n_envs=2, n_steps=8, max_steps=20, progress=False, dim=3)
    assert train(args)["timesteps"] == 8 * 2 * 3
    config = EnvConfig(scenario="antipodal", n_agents=5, dim=3)
    policy = make_policy(str(run / "model.pt"), config)
    assert policy.act_array(np.zeros((1, 5, config.observation_size), dtype=np.float32)).shape == (1, 5, 3)
    out = tmp_path / "e.json"
    assert ev.main(["--policy", str(run / "model.pt"), "--scenario", "antipodal", "--n-agents", "5", "--episodes", "1",
                    "--max-steps", "20", "--json", str(out), "--no-progress"]) == 0
    assert "dim 3 of its training" in capsys.readouterr().out
    assert json.loads(out.read_text())["config"]["dim"] == 3


def test_a_planar_law_is_refused_at_dim_3_before_any_training(tmp_path, capsys):
    line = exits_2(parse_args, ["--dim", "3", "--shield", "many-vehicle", "--out", str(tmp_path / "run")], capsys)
    assert "argument --shield" in line and "'many-vehicle' is planar" in line
    assert not (tmp_path / "run").exists()
    line = exits_2(parse_args, ["--dim", "3", "--backend", "sb3", "--task", "search", "--out", str(tmp_path / "r")],
                   capsys)
    assert "argument --dim" in line and "search task is planar" in line
    out = tmp_path / "compare"
    line = exits_2(compare.main, ["--dim", "3", "--arms", "unshielded,paper-law", "--preset", "tiny", "--out", str(out),
                                  "--no-progress"], capsys)
    assert "argument --arms" in line and "'paper-law'" in line and "'many-vehicle' is planar" in line
    assert not out.exists()  # nothing trained, nothing written
    line = exits_2(compare.main, ["--dim", "3", "--task", "search", "--arms", "unshielded", "--out", str(out)], capsys)
    assert "argument --dim" in line and "search task is planar" in line


def test_the_presets_default_arms_leave_out_the_planar_ones_at_dim_3():
    args = compare.CompareArgs(dim=3, preset="standard")
    left_out = args.left_out()
    assert "paper-law" in left_out and "'many-vehicle' is planar" in left_out["paper-law"]
    assert "unshielded" in [c.name for c in args.selected()] and "paper-law" not in [c.name for c in args.selected()]
    assert set(left_out).isdisjoint(c.name for c in args.selected())
    assert compare.CompareArgs(preset="standard").left_out() == {}  # the plane runs all five
    assert [s.name for s in args.eval_sets()] == [s.name for s in compare.EVAL_SETS]
    for eval_set in args.eval_sets():
        assert eval_set.config(4, dim=3).dim == 3


def test_a_planar_training_in_out_is_not_reused_at_dim_3(tmp_path):
    args = compare.CompareArgs(dim=3, preset="tiny", arms=["unshielded"], out=str(tmp_path))
    planar = compare.all_training_args(compare.CompareArgs(preset="tiny", arms=["unshielded"], out=str(tmp_path)),
                                       tmp_path)[0]
    Path(planar.run_dir).mkdir(parents=True)
    (Path(planar.run_dir) / "model.zip").write_bytes(b"")
    from dataclasses import asdict

    (Path(planar.run_dir) / "config.json").write_text(json.dumps({"args": asdict(planar)}))
    with pytest.raises(ValueError, match="dim 2 -> 3"):
        compare.check_reuse(args, tmp_path)


def test_ca_compare_dim_3_tiny_runs_every_phase(tmp_path, capsys, monkeypatch):
    """Training, evaluation on 3-D sets, tables, curves and the 3-D GIFs, in this process and cheap: two arms and
    the first two 3-D sets, on a sphere and in a box (the planar five-arm run on every set is test_train's slow
    subprocess test)."""
    monkeypatch.setattr(compare, "EVAL_SETS_3D", compare.EVAL_SETS_3D[:2])
    out = tmp_path / "results"
    argv = ["--dim", "3", "--arms", "unshielded,bvc-shielded", "--preset", "tiny", "--out", str(out), "--jobs", "1",
            "--no-progress"]
    assert compare.main(argv) == 0
    summary = check_compare_outputs(out, "ca-compare " + " ".join(argv), ["unshielded", "bvc-shielded"],
                                    compare.EVAL_SETS_3D, shielded=())
    assert summary["dim"] == 3 and summary["arms_left_out"] == {}
    assert "on a sphere" in summary["eval_sets"]["antipodal-8"]["description"]
    assert "in a box" in summary["eval_sets"]["random-8"]["description"]
    table = (out / "summary.md").read_text()
    assert table.startswith("# Shield comparison (tiny preset), in 3-D") and "`--dim 3`" in table
    for run in summary["conditions"]["bvc-shielded"]["training"]["runs"]:
        assert json.loads((Path(run) / "config.json").read_text())["args"]["dim"] == 3
    assert "Shield comparison" in capsys.readouterr().out
