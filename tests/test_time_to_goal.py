"""docs/solve/time_to_goal.py: learned policies against GoalSeeker on time to goal (hand values, the cells)."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

from train import compare

ROOT = Path(__file__).resolve().parents[1]


def _module(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "docs" / "solve" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # a dataclass looks its module up there
    spec.loader.exec_module(module)
    return module


ttg = _module("time_to_goal")


def _episode(seed, goals, time, violations=0):
    return {"seed": seed, "goals_reached": goals, "mean_time_to_goal": time, "violations": violations,
            "min_separation": 2.0, "deadlocked": 0}


def test_paired_counts_only_episodes_where_both_reached_every_goal():
    reference = [_episode(1, 1.0, 10.0), _episode(2, 1.0, 8.0), _episode(3, 1.0, 9.0), _episode(4, 0.5, 20.0)]
    model = [_episode(1, 1.0, 9.0), _episode(2, 1.0, 11.0), _episode(3, 0.875, 4.0), _episode(4, 1.0, 5.0)]
    # seeds 1 and 2 only: -1 and +3 s; the model's fast seed 3 (a goal missed) and seed 4 (GoalSeeker's) are left out
    assert ttg.paired(model, reference) == {"both_reached_all": 2, "mean_difference_s": 1.0, "model_faster": 1}
    assert ttg.paired(model[2:], reference[2:]) == {"both_reached_all": 0, "mean_difference_s": None,
                                                     "model_faster": 0}
    with pytest.raises(ValueError, match="same seeds"):
        ttg.paired(model[::-1], reference)


def test_summary_averages_time_over_the_episodes_with_a_goal():
    episodes = [_episode(1, 1.0, 10.0, 2), _episode(2, 0.0, None), _episode(3, 0.5, 6.0, 1)]
    # censored: 10, 25 (no goal: the 25 s horizon), 0.5 x 6 + 0.5 x 25 = 15.5; their mean 50.5 / 3
    assert ttg.summary(episodes, 25.0) == {"goals": 0.5, "mean_time_to_goal_s": 8.0,
                                           "censored_time_to_goal_s": pytest.approx(50.5 / 3), "violations": 3,
                                           "deadlocked": 0}


def test_cells_put_goalseeker_first_on_ca_compares_held_out_seeds(tmp_path):
    model = tmp_path / "model.zip"
    model.write_bytes(b"")
    args = ttg.TimeToGoalArgs(models=[str(model)], sets=["random-8", "antipodal-32"], episodes=16)
    args.validate()
    cells = ttg.cells(args)
    assert [(c.tags["eval_set"], c.nominal) for c in cells] == [
        ("random-8", "goal"), ("random-8", str(model)), ("antipodal-32", "goal"), ("antipodal-32", str(model))]
    index = ttg.SET_NAMES.index("antipodal-32")
    assert cells[2].seeds == tuple(compare.EVAL_SEED_BASE + 100 * index + e for e in range(8)) == cells[3].seeds
    assert {c.law for c in cells} == {"robust"} and cells[0].max_steps == 500


def test_the_table_pairs_each_model_with_goalseeker(tmp_path):
    data = {"rows": [{"set": "random-8", "policy": "goal", "horizon_s": 25.0, "episodes": [_episode(1, 1.0, 10.0)]},
                     {"set": "random-8", "policy": "m.zip", "horizon_s": 25.0, "episodes": [_episode(1, 0.5, 8.5)]}]}
    path = tmp_path / "t.json"
    path.write_text(json.dumps(data))
    out = subprocess.run([sys.executable, str(ROOT / "docs" / "solve" / "table.py"), str(path)], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout.splitlines()
    assert out[2] == "| random-8 | GoalSeeker | 1.000 | 10.0 | 10.0 | 0 | 0 | - | - | - |"
    assert out[3] == "| random-8 | model 0 | 0.500 | 8.5 | 16.8 | 0 | 0 | 0 | - | 0 |"  # 0.5 x 8.5 + 0.5 x 25


@pytest.mark.parametrize("argv, flag", [(["--models", "no-such.zip"], "--models"), ([], "--models"),
                                        (["--models", "{model}", "--sets", "nowhere"], "--sets"),
                                        (["--models", "{model}", "--episodes", "0"], "--episodes")])
def test_bad_arguments_exit_2_in_one_line(argv, flag, tmp_path):
    model = tmp_path / "model.zip"
    model.write_bytes(b"")
    argv = [a.replace("{model}", str(model)) for a in argv]
    done = subprocess.run([sys.executable, str(ROOT / "docs" / "solve" / "time_to_goal.py"), *argv,
                           "--out", str(tmp_path / "o.json")], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 2 and flag in done.stderr.splitlines()[-1] and "Traceback" not in done.stderr
    assert not (tmp_path / "o.json").exists()
