"""``ca-compare --task search`` (issue 12): the search task's conditions, evaluation sets, metrics,
entropy traces, the scripted InfoSeeker baselines, the recorded belief and its GIF, and bad input."""

import json
import math

import numpy as np
import pytest

from ca_env import EnvConfig
from train import compare
from train.rollout import held_entropy, rollout

GOAL_ONLY = ("goals_reached", "mean_time_to_goal", "deadlocked")


def test_search_task_selects_its_sets_metrics_and_the_scripted_baselines(tmp_path):
    args = compare.parse_args(["--task", "search", "--preset", "standard", "--out", str(tmp_path / "c")])
    args.validate()
    names = [c.name for c in args.selected()]
    assert names == [c.name for c in compare.CONDITIONS] + ["info-seeker", "info-seeker-shielded"]
    assert [c.name for c in args.trained()] == [c.name for c in compare.CONDITIONS]
    assert args.eval_sets() == compare.SEARCH_EVAL_SETS and not set(GOAL_ONLY) & set(args.metrics())
    trainings = compare.all_training_args(args, tmp_path / "c")
    assert trainings and all(t.task == "search" and t.task_params == {} for t in trainings)
    config = compare.SEARCH_EVAL_SETS[0].config(4, None, {"n_targets": 2})
    assert config.task == "search" and config.search.n_targets == 2 and config.n_agents == 4
    goal = compare.parse_args(["--preset", "standard", "--out", str(tmp_path / "g")])  # the goal task: as before
    assert goal.selected() == compare.CONDITIONS and goal.eval_sets() == compare.EVAL_SETS
    quick = compare.parse_args(["--task", "search", "--out", str(tmp_path / "q")])  # the quick preset's two arms
    assert [c.name for c in quick.selected()] == ["unshielded", "shielded", "info-seeker", "info-seeker-shielded"]
    assert all(t.task == "goal" for t in compare.all_training_args(goal, tmp_path / "g"))


@pytest.mark.parametrize("argv, match", [
    (["--task", "search", "--task-params", '{"n_targets": 0}'], "--task-params"),
    (["--task", "search", "--task-params", '{"bogus": 1}'], "--task-params"),
    (["--task-params", '{"n_targets": 2}'], "--task-params"),  # goal task takes none
    (["--arms", "info-seeker"], "--arms"),  # a search baseline on the goal task
    (["--task", "chess"], "--task"),
])
def test_bad_search_flags_exit_2_naming_the_flag(argv, match, tmp_path, capsys):
    with pytest.raises(SystemExit) as error:
        compare.main(argv + ["--out", str(tmp_path / "c"), "--no-progress"])
    assert error.value.code == 2 and match in capsys.readouterr().err
    assert not (tmp_path / "c").exists()  # refused before any work


def test_trace_stat_and_held_entropy_by_hand():
    traces = np.array([[3.0, 1.0], [5.0, 1.0], [4.0, 4.0]])  # 3 traces, 2 times
    entry = compare.trace_stat(traces)
    assert entry["mean"] == [4.0, 2.0]
    assert entry["ci95"] == pytest.approx([4.303 * 1.0 / math.sqrt(3), 4.303 * math.sqrt(3.0) / math.sqrt(3)], abs=1e-4)
    assert compare.trace_stat(traces[:1])["ci95"] is None
    entropy = np.array([[2.0, 2.0], [1.0, np.nan], [0.5, np.nan]])  # copy 1 ended after its start
    np.testing.assert_array_equal(held_entropy(entropy, 5), [[2, 2], [1, 2], [0.5, 2], [0.5, 2], [0.5, 2]])


def _fake_metrics(value, trace):
    per_episode = {m: [value, value + 1.0] for m in compare.SEARCH_METRICS}
    return {s.name: {**{m: value for m in compare.SEARCH_METRICS}, "per_episode": per_episode,
                     "entropy_trace": trace} for s in compare.SEARCH_EVAL_SETS}


def test_search_summary_schema_and_tables_hold_no_goal_metrics(tmp_path):
    args = compare.parse_args(["--task", "search", "--out", str(tmp_path / "c"), "--seeds", "0,1",
                               "--arms", "unshielded,info-seeker-shielded"])
    trained = {("train-none", s): {"agent_steps_per_s": 100.0 + s, "run_dir": f"r{s}"} for s in (0, 1)}
    trace = [[8.0, 8.0], [4.0, 2.0], [1.0, 0.0]]  # (T + 1 = 3, E = 2)
    evaluated = {("unshielded", 0): _fake_metrics(1.0, trace), ("unshielded", 1): _fake_metrics(3.0, trace),
                 ("info-seeker-shielded", None): _fake_metrics(5.0, trace)}
    summary = compare.summarise(args, trained, evaluated, 1.0)
    json.dumps(summary)  # serialisable
    assert summary["task"] == "search" and summary["task_params"] == {}
    assert set(summary["eval_sets"]) == {s.name for s in compare.SEARCH_EVAL_SETS}
    learned, scripted = summary["conditions"]["unshielded"], summary["conditions"]["info-seeker-shielded"]
    for condition in (learned, scripted):
        for name in summary["eval_sets"]:
            assert set(condition["eval"][name]) == set(compare.SEARCH_METRICS)
            assert len(condition["entropy"][name]["mean"]) == 3
    # trained: over the seeds' values; scripted: over its episodes
    assert learned["eval"]["random-4"]["localised"]["values"] == [1.0, 3.0] and learned["ci_over"] == "training seeds"
    assert scripted["eval"]["random-4"]["localised"]["values"] == [5.0, 6.0] and scripted["ci_over"] == "episodes"
    assert scripted["training"] is None and scripted["scripted"] == "info"
    assert learned["entropy"]["random-4"]["mean"] == [8.0, 3.0, 0.5]  # each seed's mean over episodes
    assert learned["entropy"]["random-4"]["ci95"] == [0.0, 0.0, 0.0]  # both seeds had the same trace
    assert scripted["entropy"]["random-4"]["mean"] == [8.0, 3.0, 0.5]  # over the two episodes
    table = compare.markdown(summary)
    assert "search task" in table and "time to localise" in table and "scripted (info)" in table
    assert "provenance" not in summary and table.splitlines()[2].startswith("Command, commit, date and machine not recorded")
    summary["provenance"] = {"command": "ca-compare --task search", "commit": "b" * 40, "date": "2026-12-23T15:50:00+00:00",
                             "machine": {"platform": "Linux x86_64", "cores": 2, "gpu": "none"}, "versions": {}}
    head = compare.markdown(summary).splitlines()[:8]
    assert head[2].startswith("Made by `ca-compare --task search` at commit bbbbbbb (2026-12-23 15:50 UTC)"), head
    assert "goals" not in table and "time to goal" not in table
    compare.plot_entropy(summary, tmp_path)
    assert (tmp_path / "entropy.png").stat().st_size > 0


@pytest.mark.parametrize("task, dim", [("goal", 2), ("goal", 3), ("search", 2)])
def test_an_evaluation_cell_runs_its_sets_config(task, dim):
    conditions, params = {"latency": 0.05}, ({"sensing_period": 2} if task == "search" else {})
    for k, s in enumerate(compare.eval_sets_for(task, dim)):
        cell = compare.evaluation_cell(s, k, "runs/x/model.zip", "robust", {"engine": "compiled"}, 4, 0.5, 6,
                                       conditions, params, dim, arm="shielded", seed=1)
        assert cell.config() == s.config(6, conditions, params, dim).replace(max_steps=max(50, int(s.max_steps * 0.5)))
        assert cell.seeds == tuple(compare.EVAL_SEED_BASE + 100 * k + e
                                   for e in range(max(1, int(round(4 * s.episodes_scale)))))
        assert (cell.nominal, cell.shield_options(), cell.tags) == (
            "runs/x/model.zip", {"engine": "compiled"}, {"eval_set": s.name, "arm": "shielded", "seed": 1})


def test_scripted_baseline_is_evaluated_once_with_episode_values(monkeypatch):
    small = (compare.EvalSet("tiny", "random", 3, 60, {}, "tiny", task="search"),)
    monkeypatch.setitem(compare.TASK_EVAL_SETS, "search", small)
    cell = compare.evaluation_cell(small[0], 0, "info", "robust", {}, 2, 1.0, 4, {}, {"sensing_period": 2})
    assert cell.config() == small[0].config(4, {}, {"sensing_period": 2})  # the set's config, run by the grid
    result = compare.evaluate_cell(cell)
    assert set(result["per_episode"]) == set(compare.SEARCH_METRICS)
    assert all(len(values) == 2 for values in result["per_episode"].values())
    trace = np.asarray(result["entropy_trace"])
    assert trace.shape == (61, 2) and np.isfinite(trace).all() and (trace[-1] < trace[0]).all()
    assert result["violations"] == 0
    assert result["per_episode"]["episodes_with_violation"] == [0.0, 0.0]


def test_recorded_search_episode_keeps_the_belief_and_changes_nothing(tmp_path):
    from agents import InfoSeeker, ZeroPolicy
    from ca_env.rendering import save_episode_gif

    config = EnvConfig(scenario="random", n_agents=3, max_steps=40, task="search", task_params={"sensing_period": 2})
    plain = rollout(config, InfoSeeker(config), [7], law="robust")
    recorded = rollout(config, InfoSeeker(config), [7], law="robust", record=True)
    assert plain.metrics["final_entropy"] == recorded.metrics["final_entropy"]  # recording draws nothing
    search = recorded.record.search[0]
    steps = int(recorded.record.steps[0])
    assert len(search["particles"]) == len(search["bearings"]) == recorded.record.positions.shape[0]
    assert search["particles"][0].shape == (1, 300, 2) and search["targets"][0].shape == (1, 2)
    assert np.isnan(search["bearings"][0]).all() and np.isfinite(search["bearings"][2]).all()
    assert np.array_equal(search["bearings"][3], search["bearings"][2])  # held between sensings
    assert search["entropy"][-1] == pytest.approx(recorded.entropy[steps, 0])
    out = save_episode_gif(recorded.record, config, tmp_path / "search.gif", frame_every=5)
    assert out["frames"] >= 2 and (tmp_path / "search.gif").stat().st_size > 0
    goal = EnvConfig(scenario="random", n_agents=3, max_steps=5)
    assert rollout(goal, ZeroPolicy(), [1], record=True).record.search is None


def test_search_frames_draw_the_particles_rays_and_targets():
    from ca_env.core import PhysicalState
    from ca_env.rendering import Renderer

    config = EnvConfig(scenario="random", n_agents=2, task="search")
    state = PhysicalState(np.array([[-5.0, 0.0], [5.0, 0.0]]), np.zeros((2, 2)), np.array([[20.0, 20.0], [-20.0, -20.0]]),
                          np.full(2, config.a_max))
    renderer = Renderer(config)
    empty = renderer.draw(state, belief=None)
    belief = {"particles": np.array([[[0.0, 10.0]] * 50]), "targets": np.array([[0.0, 10.0]]),
              "bearings": np.array([[math.atan2(10, 5)], [np.nan]])}
    drawn = renderer.draw(state, belief=belief)
    renderer.close()
    assert np.any(drawn != empty)
    # the frame spans the search region (+-25 m) whatever the goals: the limits are the region's, padded
    limits = Renderer(config)._compute_limits(state.positions, state.goals)
    assert limits[0] < -config.search.region and limits[1] > config.search.region


@pytest.mark.slow
def test_ca_compare_search_quick_run_writes_the_documented_outputs(tmp_path, monkeypatch, capsys):
    """A tiny end-to-end run in this process (so the evaluation sets can be made short)."""
    small = (compare.EvalSet("tiny-4", "random", 4, 60, {}, "tiny", task="search"),)
    monkeypatch.setattr(compare, "SEARCH_EVAL_SETS", small)
    monkeypatch.setitem(compare.TASK_EVAL_SETS, "search", small)
    out = tmp_path / "results"
    code = compare.main(["--task", "search", "--out", str(out), "--timesteps", "600", "--episodes", "2", "--jobs", "1",
                         "--arms", "deploy-only,info-seeker,info-seeker-shielded", "--no-progress"])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["task"] == "search" and set(summary["conditions"]) == {"deploy-only", "info-seeker",
                                                                         "info-seeker-shielded"}
    for name, condition in summary["conditions"].items():
        assert set(condition["eval"]["tiny-4"]) == set(compare.SEARCH_METRICS)
        # The quick preset evaluates full-length episodes: the set's 60 steps, plus the start.
        assert len(condition["entropy"]["tiny-4"]["mean"]) == summary["eval_sets"]["tiny-4"]["max_steps"] + 1 == 61
    for name in ("deploy-only", "info-seeker-shielded"):
        assert summary["conditions"][name]["eval"]["tiny-4"]["violations_per_1000_agent_steps"]["mean"] == 0.0
    for path in ("entropy.png", "summary.md", "episode_info-seeker-shielded.gif", "bar_localised.png",
                 "learning_curves.png", "return_cost.png"):
        assert (out / path).is_file(), path
    assert not list(out.glob("bar_goals_reached.png"))
    assert "search task" in capsys.readouterr().out
