"""ca-eval (train/evaluate.py): argument parsing, the scenario file, summaries and outputs."""

import dataclasses
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ca_env import EnvConfig
from train import evaluate as ev

ROOT = Path(__file__).resolve().parents[1]


def run(argv):
    return ev.evaluate(ev.parse_args(list(argv) + ["--no-progress"]))


def exits_with_2(argv, capsys):
    with pytest.raises(SystemExit) as error:
        ev.parse_args(argv)
    assert error.value.code == 2
    return capsys.readouterr().err


# --- the unshielded baseline ------------------------------------------------------------------


def test_goal_seeker_antipodal_baseline(tmp_path):
    """All goals reached, many separation violations: what the shield has to fix."""
    path = tmp_path / "out" / "summary.json"
    summary = run(["--scenario", "antipodal", "--n-agents", "8", "--policy", "goal", "--episodes", "3",
                   "--json", str(path)])
    written = json.loads(path.read_text())
    assert written == summary
    metrics = written["metrics"]
    assert metrics["goals_reached"] == 1.0
    assert metrics["violations"] > 0 and metrics["violations_per_1000_agent_steps"] > 0
    assert metrics["min_separation"] < 2.0 and metrics["episodes_with_violation"] == 1.0
    assert metrics["intervention_rate"] == 0.0 and metrics["mean_correction"] == 0.0
    assert metrics["deadlocked"] == 0 and metrics["mean_time_to_goal"] > 0
    assert written["seeds"] == [0, 1, 2]
    assert written["policy"] == "goal" and written["shield"] == {"law": "none", "options": {}}
    assert written["config"] == EnvConfig(scenario="antipodal", n_agents=8).to_dict()
    assert len(written["episodes"]) == 3 and [e["seed"] for e in written["episodes"]] == [0, 1, 2]
    assert sum(e["violations"] for e in written["episodes"]) == metrics["violations"]
    for key in ("min_separation", "goals_reached", "mean_time_to_goal", "mean_return", "intervention_rate",
                "mean_correction", "deadlocked", "steps"):
        assert key in written["episodes"][0]


def test_seeds_follow_the_seed_flag():
    summary = run(["--scenario", "random", "--n-agents", "3", "--episodes", "2", "--seed", "40", "--max-steps", "20"])
    assert summary["seeds"] == [40, 41]
    assert summary["metrics"]["agent_steps"] == 2 * 3 * 20


def test_shielded_run_reports_interventions():
    summary = run(["--scenario", "crossing", "--shield", "two-vehicle", "--episodes", "1"])
    metrics = summary["metrics"]
    assert summary["shield"]["law"] == "two-vehicle"
    assert metrics["intervention_rate"] > 0 and metrics["mean_correction"] > 0


def test_gif_and_plot_show_the_first_episode(tmp_path):
    from PIL import Image

    gif, png, out = tmp_path / "first.gif", tmp_path / "sep.png", tmp_path / "s.json"
    summary = run(["--scenario", "antipodal", "--n-agents", "4", "--max-steps", "40", "--episodes", "2",
                   "--policy", "random", "--seed", "3", "--gif", str(gif), "--plot", str(png), "--json", str(out)])
    steps = summary["episodes"][0]["steps"]
    assert json.loads(out.read_text())["episodes"] == summary["episodes"]
    with Image.open(gif) as image:
        # drawn from the measured first episode: every 2nd sample of its own length, and the last
        assert image.n_frames == len(range(0, steps + 1, 2)) + (steps % 2)
        assert image.size[0] > 100
    with Image.open(png) as image:
        assert image.format == "PNG" and image.size[0] > 100


def test_image_is_the_first_episode_as_it_ended_at_swarm_scale(tmp_path):
    """Above the dense limit (N = 300): the k-d tree core, the robust law, a still of copy 0's last state."""
    from PIL import Image
    from train.rollout import rollout

    png = tmp_path / "still.png"
    argv = ["--scenario", "random", "--n-agents", "300", "--shield", "robust", "--episodes", "2", "--max-steps", "30"]
    summary = run(argv + ["--image", str(png)])
    assert summary["outputs"]["image"] == str(png) and summary["metrics"]["violations"] == 0
    with Image.open(png) as image:
        assert image.format == "PNG" and image.size[0] > 500
    args = ev.parse_args(argv + ["--no-progress"])
    recorded = rollout(args.config, ev.batch_policy("goal", args.config, args.seeds), args.seeds, law="robust",
                       record=True)
    last, steps = recorded.final_state, recorded.episodes[0]["steps"]
    assert last["steps"] == steps
    np.testing.assert_array_equal(last["positions"], recorded.record.positions[steps, 0])
    np.testing.assert_array_equal(last["active"], recorded.record.active[steps - 1, 0])
    assert last["active"].any()  # the shield overrode someone at the last step: red in the still


def test_plot_at_swarm_scale_draws_the_close_pairs(tmp_path):
    from PIL import Image

    png = tmp_path / "sep.png"
    summary = run(["--scenario", "random", "--n-agents", "300", "--max-steps", "20", "--episodes", "1",
                   "--scenario-params", '{"spacing": 4.0}', "--plot", str(png)])
    assert summary["metrics"]["violations"] > 0  # unshielded in a denser box
    with Image.open(png) as image:
        assert image.format == "PNG" and image.size[0] > 100


def test_gif_of_a_swarm_too_large_to_read_is_refused_before_the_run(tmp_path, capsys):
    err = exits_with_2(["--scenario", "random", "--n-agents", "1001", "--gif", str(tmp_path / "e.gif")], capsys)
    assert "argument --gif: a GIF of 1001 vehicles is not readable (at most 1000); use --image" in err
    assert not (tmp_path / "e.gif").exists()


def test_image_needs_a_png_path(tmp_path, capsys):
    err = exits_with_2(["--scenario", "random", "--n-agents", "4", "--image", str(tmp_path / "still.jpg")], capsys)
    assert "argument --image: the path must end in .png" in err


def test_first_episode_separations_match_the_positions():
    from train.rollout import rollout

    args = ev.parse_args(["--scenario", "antipodal", "--n-agents", "4", "--episodes", "2", "--no-progress"])
    result = rollout(args.config, ev.batch_policy("goal", args.config, args.seeds), args.seeds, record=True)
    times, distances = ev.first_episode_separations(result, args.config)
    steps = result.episodes[0]["steps"]
    assert times.shape == (steps + 1,) and distances.shape == (steps + 1, 6)
    np.testing.assert_allclose(times[-1], steps * args.config.dt)
    p = result.record.positions[steps, 0]
    np.testing.assert_allclose(distances[-1, 0], np.linalg.norm(p[1] - p[0]))
    np.testing.assert_allclose(distances.min(), result.episodes[0]["min_separation"])


def test_random_episodes_each_have_their_own_stream():
    """Episode k of the batch is the episode a lone run with seed k gives."""
    common = ["--scenario", "random", "--n-agents", "3", "--policy", "random", "--max-steps", "50"]
    batch = run(common + ["--episodes", "3", "--seed", "0"])
    alone = run(common + ["--episodes", "1", "--seed", "2"])
    assert batch["episodes"][2] == alone["episodes"][0]
    assert batch["episodes"][0] != batch["episodes"][1]


# --- the scenario file ------------------------------------------------------------------------


def write(tmp_path, content, name="start.json"):
    path = tmp_path / name
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    return path


def test_scenario_file_sets_the_start_and_n(tmp_path):
    positions = [[0.0, 0.0], [6.0, 0.0], [0.0, 8.0]]
    path = write(tmp_path, {"positions": positions, "goals": [[1.0, 1.0], [7.0, 1.0], [1.0, 9.0]]})
    loaded = ev.load_scenario_file(path)
    np.testing.assert_array_equal(loaded["positions"], positions)
    np.testing.assert_array_equal(loaded["velocities"], np.zeros((3, 2)))  # optional: at rest
    args = ev.parse_args(["--scenario-file", str(path), "--no-progress"])
    assert args.config.n_agents == 3
    # zero policy: nobody moves, so the minimum separation is the file's 6 m and no goal is reached
    summary = run(["--scenario-file", str(path), "--policy", "zero", "--max-steps", "30", "--episodes", "2"])
    assert summary["metrics"]["min_separation"] == 6.0
    assert summary["metrics"]["goals_reached"] == 0.0
    assert summary["scenario_file"] == str(path)
    # the goal seeker gets there
    assert run(["--scenario-file", str(path), "--episodes", "1"])["metrics"]["goals_reached"] == 1.0


def test_scenario_file_with_velocities_and_gif(tmp_path):
    path = write(tmp_path, {"positions": [[-10.0, 0.0], [10.0, 0.0]], "velocities": [[1.0, 0.0], [-1.0, 0.0]],
                            "goals": [[10.0, 0.0], [-10.0, 0.0]]})
    from PIL import Image

    summary = run(["--scenario-file", str(path), "--max-steps", "30", "--gif", str(tmp_path / "a.gif")])
    assert summary["episodes"][0]["steps"] == 30
    with Image.open(tmp_path / "a.gif") as image:
        assert image.n_frames == 16  # samples 0, 2, ..., 30


@pytest.mark.parametrize(
    "content, message",
    [
        ("{not json", "invalid JSON"),
        ("[[0, 0]]", "JSON object"),
        ({"goals": [[0, 0]]}, r"missing key\(s\) \['positions'\]"),
        ({"positions": [[0, 0], [5, 0]], "goals": [[1, 1], [5, 5]], "speed": 3}, r"unknown key\(s\) \['speed'\]"),
        ({"positions": [[0, 0, 0], [5, 0, 0]], "goals": [[1, 1], [5, 5]]}, "'positions' must be an N x 2"),
        ({"positions": [0, 5], "goals": [[1, 1], [5, 5]]}, "'positions' must be an N x 2"),
        ({"positions": [[0, 0], [5]], "goals": [[1, 1], [5, 5]]}, "'positions' must be an N x 2"),
        ({"positions": [[0, 0], [5, 0]], "goals": [[1, "a"], [5, 5]]}, "'goals' must be an N x 2"),
        ({"positions": [[0, 0], [5, 0]], "goals": [[1, 1]]}, "'goals' has 1 rows"),
        ('{"positions": [[0, NaN], [5, 0]], "goals": [[1, 1], [5, 5]]}', "'positions' contains NaN"),
        ({"positions": [[0, 0], [5, 0]], "goals": [[1, None], [5, 5]]}, "'goals' contains NaN"),
        ({"positions": [[0, 0], [5, 0]], "goals": [[1, 1], [5, 5]], "velocities": [[0, 0]]}, "'velocities' has 1 rows"),
    ],
)
def test_bad_scenario_files_raise_clear_errors(tmp_path, capsys, content, message):
    path = write(tmp_path, content)
    with pytest.raises(ValueError, match=message) as error:
        ev.load_scenario_file(path)
    assert str(path) in str(error.value)
    err = exits_with_2(["--scenario-file", str(path)], capsys)
    assert str(path) in err and "--scenario-file" in err


def test_missing_scenario_file(tmp_path, capsys):
    with pytest.raises(FileNotFoundError, match="no such file"):
        ev.load_scenario_file(tmp_path / "nope.json")
    assert "nope.json" in exits_with_2(["--scenario-file", str(tmp_path / "nope.json")], capsys)


def test_scenario_file_too_close_or_wrong_n(tmp_path, capsys):
    close = write(tmp_path, {"positions": [[0, 0], [1, 0]], "goals": [[5, 5], [9, 9]]})
    err = exits_with_2(["--scenario-file", str(close)], capsys)
    assert str(close) in err and "d_min" in err
    good = write(tmp_path, {"positions": [[0, 0], [5, 0]], "goals": [[5, 5], [9, 9]]}, "good.json")
    err = exits_with_2(["--scenario-file", str(good), "--n-agents", "3"], capsys)
    assert "--n-agents" in err and "2 vehicles" in err
    err = exits_with_2(["--scenario-file", str(good), "--a-max", "1,2,3"], capsys)
    assert "--a-max" in err


# --- flags ------------------------------------------------------------------------------------


def test_every_config_field_is_a_flag():
    options = {s for action in ev.build_parser()._actions for s in action.option_strings}
    for f in dataclasses.fields(EnvConfig):
        if f.name not in ev.SKIPPED_CONFIG_FIELDS:
            assert "--" + f.name.replace("_", "-") in options, f.name
    assert "--no-terminate-on-collision" in options and "--no-terminate-on-all-goals" in options


def test_config_flags_are_parsed():
    args = ev.parse_args([
        "--scenario", "antipodal", "--n-agents", "3", "--d-min", "1.5", "--a-max", "1.0,1.5,2.0", "--dt", "0.1",
        "--max-steps", "123", "--neighbors-observed", "2", "--sensing-radius", "inf", "--v-max", "4",
        "--scenario-params", '{"radius": 20}', "--terminate-on-collision", "--no-terminate-on-all-goals",
        "--reward-goal", "5",
    ])
    c = args.config
    assert (c.scenario, c.n_agents, c.d_min, c.a_max, c.dt, c.max_steps) == ("antipodal", 3, 1.5, (1.0, 1.5, 2.0), 0.1, 123)
    assert c.neighbors_observed == 2 and math.isinf(c.sensing_radius) and c.v_max == 4.0
    assert c.scenario_params == {"radius": 20}
    assert c.terminate_on_collision is True and c.terminate_on_all_goals is False and c.reward_goal == 5.0
    assert ev.parse_args(["--v-max", "none"]).config.v_max is None
    assert ev.parse_args([]).config == EnvConfig()  # unset flags keep the EnvConfig defaults


def test_eval_flags_are_parsed():
    args = ev.parse_args(["--policy", "random", "--episodes", "4", "--seed", "7", "--shield", "many-vehicle",
                          "--no-progress", "--json", "a.json"])
    assert (args.policy, args.episodes, args.seed, args.shield, args.progress, args.json) == (
        "random", 4, 7, "many-vehicle", False, "a.json")
    assert args.seeds == [7, 8, 9, 10]
    defaults = ev.parse_args([])
    assert (defaults.policy, defaults.episodes, defaults.seed, defaults.shield, defaults.progress) == ("goal", 5, 0, "none", True)
    assert defaults.shield_options == {}


@pytest.mark.parametrize(
    "text, expected",
    [("k=1.5", ("k", 1.5)), ("k=abc", ("k", "abc")), ("k=[1, 2]", ("k", [1, 2])), ("k=true", ("k", True)),
     ('k="x"', ("k", "x")), ("alpha-mode=cooperative", ("alpha_mode", "cooperative")), ("k=a=b", ("k", "a=b"))],
)
def test_shield_option_values(text, expected):
    assert ev._key_value(text) == expected


@pytest.mark.parametrize(
    "argv, flag",
    [
        (["--d-min", "0"], "--d-min"),
        (["--d-min", "abc"], "--d-min"),
        (["--dt", "nan"], "--dt"),
        (["--n-agents", "0"], "--n-agents"),
        (["--n-agents", "2.5"], "--n-agents"),
        (["--a-max", "1,2", "--n-agents", "3"], "--a-max"),
        (["--a-max", "1,x"], "--a-max"),
        (["--max-steps", "0"], "--max-steps"),
        (["--scenario", "nope"], "--scenario"),
        (["--scenario", "crossing", "--n-agents", "3"], "--n-agents"),
        (["--scenario", "rings", "--n-agents", "10"], "--n-agents"),
        (["--scenario-params", '{"foo": 1}'], "--scenario-params"),
        (["--scenario-params", "[1, 2]"], "--scenario-params"),
        (["--scenario-params", "{bad"], "--scenario-params"),
        (["--scenario", "antipodal", "--scenario-params", '{"radius": 1}'], "too small"),
        (["--episodes", "0"], "--episodes"),
        (["--seed", "-1"], "--seed"),
        (["--n-agents", "4,6"], "--n-agents"),
        (["--policy", "greedy"], "--policy"),
        (["--policy", "missing_model.zip"], "--policy"),
        (["--shield", "magic"], "--shield"),
        (["--shield", "two-vehicle", "--n-agents", "4"], "--shield"),
        (["--shield", "many-vehicle", "--shield-option", "no_such_option=1"], "--shield-option"),
        (["--shield-option", "novalue"], "--shield-option"),
        (["--terminate-on-collision=yes"], "--terminate-on-collision"),
        (["--gif", "first.mp4"], "--gif"),
        (["--plot", "sep.pdf"], "--plot"),
        (["--render-mode", "human"], "unrecognized"),
        (["--bogus"], "unrecognized"),
    ],
)
def test_bad_flags_exit_2_naming_the_problem(argv, flag, capsys):
    assert flag in exits_with_2(argv, capsys)


# --- main ---------------------------------------------------------------------------------------


def test_main_prints_a_table(capsys, tmp_path):
    code = ev.main(["--scenario", "crossing", "--episodes", "2", "--no-progress", "--json", str(tmp_path / "s.json")])
    assert code == 0
    out = capsys.readouterr().out
    assert "violations" in out and "goals reached" in out and "crossing" in out
    assert "intervention" not in out  # shield lines only when shielded
    made = json.loads((tmp_path / "s.json").read_text())["provenance"]  # what made the JSON
    assert made["command"] == f"ca-eval --scenario crossing --episodes 2 --no-progress --json {tmp_path / 's.json'}"
    assert made["commit"] and made["versions"]["numpy"]


def test_main_ctrl_c_exits_130(monkeypatch, capsys):
    def interrupted(args, *more):
        raise KeyboardInterrupt

    monkeypatch.setattr(ev, "evaluate", interrupted)
    assert ev.main(["--scenario", "crossing", "--no-progress"]) == 130
    assert "interrupted" in capsys.readouterr().err


def test_summary_is_strict_json_even_with_one_vehicle(tmp_path):
    path = tmp_path / "one.json"
    summary = run(["--scenario", "random", "--n-agents", "1", "--episodes", "1", "--json", str(path)])
    assert summary["metrics"]["min_separation"] is None  # inf has no JSON form
    json.loads(path.read_text(), parse_constant=lambda name: pytest.fail(f"non-strict JSON constant {name}"))


def test_module_runs_as_a_script(tmp_path):
    path = tmp_path / "s.json"
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    done = subprocess.run(
        [sys.executable, "-m", "train.evaluate", "--scenario", "crossing", "--episodes", "1", "--no-progress",
         "--json", str(path)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(path.read_text())["metrics"]["goals_reached"] == 1.0
    bad = subprocess.run([sys.executable, "-m", "train.evaluate", "--d-min", "-1"], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "--d-min" in bad.stderr


# --- checked before the work, blamed on the right flag ---------------------------------------------


@pytest.mark.parametrize("flag, value", [("--json", "{tmp}"), ("--json", "{file}/s.json"), ("--plot", "{file}/p.png"),
                                         ("--gif", "{tmp}/")])
def test_bad_output_paths_exit_2_before_the_rollout(flag, value, tmp_path, monkeypatch, capsys):
    (tmp_path / "file").write_text("x")

    def no_rollout(*args, **kwargs):
        pytest.fail("the evaluation ran before the output path was checked")

    import train.rollout

    monkeypatch.setattr(train.rollout, "rollout", no_rollout)
    argv = ["--scenario", "crossing", "--episodes", "1", "--no-progress", flag, value.format(tmp=tmp_path, file=tmp_path / "file")]
    with pytest.raises(SystemExit) as error:
        ev.main(argv)
    assert error.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {flag}" in err and "Traceback" not in err


def test_outputs_go_into_new_folders(tmp_path):
    out = tmp_path / "a" / "b"
    run(["--scenario", "crossing", "--episodes", "1", "--max-steps", "20", "--json", str(out / "s.json"),
         "--plot", str(out / "p.png"), "--gif", str(out / "e.gif")])
    assert sorted(p.name for p in out.iterdir()) == ["e.gif", "p.png", "s.json"]  # no temporary files left


def test_a_non_finite_start_is_blamed_on_scenario_params(monkeypatch):
    """A scenario parameter that gives NaN positions is reported as --scenario-params, not as a shield problem."""
    args = ev.parse_args(["--scenario", "antipodal", "--episodes", "1", "--no-progress"])
    original = ev.SwarmCore.reset

    def nan_reset(self, *a, **k):
        original(self, *a, **k)
        self.positions[...] = np.nan

    monkeypatch.setattr(ev.SwarmCore, "reset", nan_reset)
    args = dataclasses.replace(args, config=args.config.replace(scenario_params={"radius": 20}))
    with pytest.raises(ValueError, match=r"^argument --scenario-params: .*NaN or infinite positions"):
        ev.check_setup(args)


def test_shield_option_errors_name_the_flag(capsys):
    err = exits_with_2(["--shield", "robust", "--shield-option", 'creep_speed="x"'], capsys)
    assert "argument --shield-option" in err and "creep_speed" in err
    err = exits_with_2(["--shield", "robust", "--shield-option", "turn=nan"], capsys)
    assert "argument --shield-option" in err and "turn" in err

    err = exits_with_2(["--shield", "none", "--shield-option", "gain=3"], capsys)
    assert "argument --shield-option: " in err and "gain" in err
