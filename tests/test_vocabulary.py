"""One vocabulary (issue 23): the same flag for the same thing in every command, tested from the command line."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ca_env import EnvConfig
from train import bench, cli, compare, envelope, leaderboard, search_study, validate
from train import evaluate as ev
from train import train as tr
from train.cli_reference import REFERENCE, parsers, reference

ROOT = Path(__file__).resolve().parents[1]


def _bench(sub):
    return lambda argv: cli.parse_into(bench.build_parser(), bench.SUBCOMMANDS, [sub, *argv])


#: command -> argv -> its parsed arguments dataclass
PARSE = {
    "ca-eval": ev.parse_args,
    "ca-train": tr.parse_args,
    "ca-compare": compare.parse_args,
    "ca-validate": lambda argv: cli.parse_into(validate.build_parser(), validate.ValidateArgs, argv),
    "ca-envelope": lambda argv: cli.parse_into(envelope.build_parser(), envelope.EnvelopeArgs, argv),
    "ca-search": lambda argv: cli.parse_into(search_study.build_parser(), search_study.SearchStudyArgs, argv),
    "ca-bench laws": _bench("laws"),
    "ca-bench shield": _bench("shield"),
    "ca-bench pettingzoo": _bench("pettingzoo"),
    "ca-bench scale": _bench("scale"),
    "ca-bench swarm": _bench("swarm"),
}


def exits_2(parse, argv, capsys) -> str:
    """Parse ``argv``: exit code 2, no traceback, one error line; the error line."""
    with pytest.raises(SystemExit) as error:
        parse(argv)
    assert error.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    errors = [line for line in err.splitlines() if "error:" in line]
    assert len(errors) == 1, err
    return errors[0]


# --- --conditions: the link, everywhere ---------------------------------------------------------

def _link(command, args):
    if command == "ca-eval":
        return {key: args.config.to_dict()[key] for key in ("latency", "packet_loss")}
    if command in ("ca-validate", "ca-search", "ca-bench laws"):
        fields = cli.env_conditions(args.conditions, "--conditions")
    else:
        fields = args.env_fields()
    return {key: fields.get(key) for key in ("latency", "packet_loss")}


@pytest.mark.parametrize("command", ["ca-eval", "ca-train", "ca-compare", "ca-validate", "ca-search", "ca-bench laws"])
def test_conditions_is_the_link_in_every_command(command, capsys, tmp_path):
    parse = PARSE[command]
    extra = ["--out", str(tmp_path / "out")] if command != "ca-eval" else []
    assert _link(command, parse(["--conditions", "starmac", *extra])) == {"latency": 0.05, "packet_loss": 0.1}
    assert _link(command, parse(["--conditions", '{"latency": 0.1}', *extra]))["latency"] == 0.1
    for bad in ('{"latency": -1}', "nowhere", '{"speed": 1}'):
        line = exits_2(parse, ["--conditions", bad, *extra], capsys)
        assert "argument --conditions" in line, line


def test_conditions_reach_the_cells_and_episodes(tmp_path):
    s = leaderboard.leaderboard_settings(True, 0, [0], 1, conditions={"latency": 0.1})
    assert {cell["conditions"]["latency"] for cell in validate.table_plan(s)} == {0.1}
    args = PARSE["ca-search"](["--conditions", "starmac", "--out", str(tmp_path)])
    assert args.config().latency == 0.05


def test_compare_arms_and_conditions_are_two_flags(capsys, tmp_path):
    args = compare.parse_args(["--arms", "unshielded,shielded", "--conditions", "starmac", "--out", str(tmp_path)])
    assert [c.name for c in args.selected()] == ["unshielded", "shielded"]
    assert args.env_fields()["latency"] == 0.05
    line = exits_2(compare.parse_args, ["--conditions", "unshielded,shielded", "--out", str(tmp_path)], capsys)
    assert "argument --conditions" in line and "--arms" in line
    assert "--arms" in exits_2(compare.parse_args, ["--arms", "nowhere"], capsys)


def test_eval_single_condition_flags_override_the_preset():
    config = ev.parse_args(["--conditions", "starmac", "--latency", "0.2"]).config
    assert (config.latency, config.packet_loss) == (0.2, 0.1)


# --- --shield, --episodes, --seeds, --preset ------------------------------------------------------

def test_envelope_takes_shield(capsys, tmp_path):
    assert PARSE["ca-envelope"](["--shield", "robust,cbf", "--out", str(tmp_path)]).laws == ["robust", "cbf"]
    assert PARSE["ca-envelope"](["--out", str(tmp_path)]).laws == ["robust"]
    assert "--shield" in exits_2(PARSE["ca-envelope"], ["--shield", "magic"], capsys)


def test_episodes_counts_evaluation_episodes(capsys):
    args = ev.parse_args(["--episodes", "3", "--seed", "7"])
    assert (args.episodes, args.seeds) == (3, [7, 8, 9])
    assert compare.parse_args(["--episodes", "3"]).settings()["episodes"] == 3
    assert compare.parse_args(["--seeds", "4,5"]).settings()["seeds"] == [4, 5]
    line = exits_2(ev.parse_args, ["--seeds", "3"], capsys)  # ca-eval's old count of episodes
    assert "--episodes" in line


@pytest.mark.parametrize("command, default", [("ca-compare", "quick"), ("ca-validate", "standard"),
                                              ("ca-envelope", "standard"), ("ca-bench laws", "standard")])
def test_preset_everywhere(command, default, capsys, tmp_path):
    parse = PARSE[command]
    assert parse(["--out", str(tmp_path)]).preset == default
    assert parse(["--preset", "quick", "--out", str(tmp_path)]).preset == "quick"
    assert "--preset" in exits_2(parse, ["--preset", "huge", "--out", str(tmp_path)], capsys)
    if command != "ca-compare":
        assert "--preset quick" in exits_2(parse, ["--quick", "--out", str(tmp_path)], capsys)


def test_validate_quick_preset_is_the_quick_settings(tmp_path):
    assert PARSE["ca-validate"](["--preset", "quick", "--out", str(tmp_path)]).quick is True
    assert PARSE["ca-bench laws"](["--preset", "standard", "--out", str(tmp_path)]).quick is False


# --- the engine: a shield option ----------------------------------------------------------------

@pytest.mark.parametrize("command", ["ca-bench shield", "ca-bench pettingzoo", "ca-bench scale"])
def test_engine_is_a_shield_option(command, capsys):
    parse = PARSE[command]
    assert parse([]).engine == ["numpy"]
    assert parse(["--shield-option", "engine=compiled"]).engine == ["compiled"]
    assert parse(["--shield-option", 'engine=["numpy", "compiled"]']).engine == ["numpy", "compiled"]
    assert "--shield-option" in exits_2(parse, ["--shield-option", "engine=fast"], capsys)
    assert "--shield-option engine=" in exits_2(parse, ["--engine", "compiled"], capsys)


def test_swarm_engine_is_one_shield_option(capsys):
    assert PARSE["ca-bench swarm"](["--shield-option", "engine=compiled"]).engine == "compiled"
    assert "--shield-option" in exits_2(PARSE["ca-bench swarm"], ["--shield-option", 'engine=["numpy", "compiled"]'],
                                        capsys)


def test_bench_shield_keeps_other_options_beside_the_engine():
    args = PARSE["ca-bench shield"](["--shield-option", "engine=compiled", "--shield-option", "creep_speed=0.2"])
    assert (args.engine, args.shield_options) == (["compiled"], {"creep_speed": 0.2})


def test_no_command_has_an_engine_flag():
    for command, parser in parsers().items():
        live = {flag for action in parser._actions if action.help != argparse.SUPPRESS for flag in action.option_strings}
        assert "--engine" not in live, command


# --- one default per EnvConfig field --------------------------------------------------------------

#: EnvConfig fields a command sets as the subject of its experiment, not as an episode setting: its swarm
#: size(s) N (EnvConfig's None means "the scenario's"), ca-envelope's scenario (antipodal, docs/envelope's),
#: and ca-bench core's list of tasks to time side by side.
EXPERIMENT_FIELDS = {"n_agents", "scenario"}


def test_every_envconfig_flag_defaults_to_the_envconfig_default():
    defaults = {f.name: f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
                for f in dataclasses.fields(EnvConfig)}
    seen = 0
    for command, parser in parsers().items():
        for action in parser._actions:
            name = action.dest.split(".", 1)[-1]
            if name not in defaults or name in EXPERIMENT_FIELDS or action.default is argparse.SUPPRESS:
                continue
            if isinstance(action.default, list):  # a sweep of values (ca-bench core --task goal,search)
                assert defaults[name] in action.default, (command, name)
                continue
            seen += 1
            assert action.default == defaults[name], (command, action.option_strings, action.default)
    assert seen >= 5  # ca-train's --max-steps, --penalty-separation, --neighbors-observed, --task; ca-search's --max-steps
    assert tr.TrainArgs().max_steps == EnvConfig().max_steps == 800
    assert tr.TrainArgs().penalty_separation == EnvConfig().penalty_separation


def test_compare_trains_with_its_recorded_episode_settings(tmp_path):
    args = compare.all_training_args(compare.parse_args(["--out", str(tmp_path)]), tmp_path)[0]
    assert (args.max_steps, args.penalty_separation) == (500, 0.25)


# --- retired flags ------------------------------------------------------------------------------

RETIRED = [(command, old, new) for command, table in cli.RETIRED_FLAGS.items() for old, new in table.items()]


@pytest.mark.parametrize("command, old, new", RETIRED)
def test_retired_flag_exits_2_with_one_line_naming_its_replacement(command, old, new, capsys):
    parser = parsers()[command]
    with pytest.raises(SystemExit) as error:
        parser.parse_args([old, "1"])
    assert error.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err  # one line, no usage text
    assert old in err and new in err


def test_retired_flag_from_a_console_script():
    result = subprocess.run([sys.executable, "-m", "train.validate", "--quick"], capture_output=True, text=True,
                            cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=120)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == ["ca-validate: error: argument --quick was retired; use --preset quick"]


# --- help texts ---------------------------------------------------------------------------------

#: What a help screen must not show: reST markup, a doubled percent sign, the tracker's issue numbers,
#: and metavars made of a namespace key (CONFIG.START_CHECK).
NOT_PLAIN = [("``", "reST literal"), (re.compile(r":(class|func|data|meth|mod|attr):"), "reST role"),
             ("%%", "doubled percent sign"), (re.compile(r"\bissue \d+"), "issue number"),
             (re.compile(r"\b[A-Z_]+\.[A-Z_]+\b"), "namespace metavar")]


@pytest.mark.parametrize("command", list(parsers()))
def test_help_is_plain_text(command):
    text = parsers()[command].format_help()
    for pattern, what in NOT_PLAIN:
        found = pattern.search(text) if isinstance(pattern, re.Pattern) else pattern in text
        assert not found, f"{command} --help shows a {what}: {found.group(0) if isinstance(pattern, re.Pattern) else pattern}"


# --- outputs: under results/, never docs/ ---------------------------------------------------------

def test_no_default_output_goes_into_docs():
    outputs = 0
    for command, parser in parsers().items():
        for action in parser._actions:
            if action.dest in ("out", "run_dir", "json", "gif", "plot", "image") and isinstance(action.default, str):
                outputs += 1
                assert not Path(action.default).parts[0] == "docs", (command, action.dest, action.default)
                assert action.dest not in ("out", "run_dir") or action.default.startswith(("results/", "runs/")), (command, action.default)
    assert outputs >= 6


# --- ca-eval of a trained model: its training's shield and link ----------------------------------

@pytest.fixture(scope="module")
def robust_run(tmp_path_factory):
    """A tiny ca-train run under the robust law (256 agent-steps on antipodal N = 4): a real run folder."""
    run = tmp_path_factory.mktemp("robust") / "run"
    code = tr.main(["--out", str(run), "--shield", "robust", "--conditions", '{"latency": 0.05}', "--timesteps", "256",
                    "--scenarios", "antipodal", "--n-agents", "4", "--n-envs", "1", "--n-steps", "32",
                    "--batch-size", "64", "--n-epochs", "1", "--max-steps", "40", "--no-progress"])
    assert code == 0 and (run / "model.zip").is_file() and (run / "config.json").is_file()
    return run


def test_eval_of_a_trained_model_uses_its_training_shield_and_link(robust_run, tmp_path, capsys):
    out = tmp_path / "s.json"
    code = ev.main(["--policy", str(robust_run / "model.zip"), "--scenario", "antipodal", "--n-agents", "8",
                    "--episodes", "1", "--no-progress", "--json", str(out)])
    assert code == 0
    stdout = capsys.readouterr().out
    notes = [line for line in stdout.splitlines() if line.startswith("ca-eval: evaluating under")]
    assert len(notes) == 1 and "shield robust" in notes[0] and "latency" in notes[0], stdout
    summary = json.loads(out.read_text())
    assert summary["shield"]["law"] == "robust" and summary["config"]["latency"] == 0.05
    assert summary["metrics"]["violations"] == 0


def test_eval_flags_win_over_the_training_setup(robust_run, capsys):
    args = ev.parse_args(["--policy", str(robust_run / "model.zip"), "--shield", "none", "--conditions", "{}"])
    assert (args.shield, args.config.latency, args.setup_note) == ("none", 0.0, None)
    args = ev.parse_args(["--policy", str(robust_run / "model.zip"), "--shield", "many-vehicle"])
    assert (args.shield, args.config.latency) == ("many-vehicle", 0.05)
    assert "link" in args.setup_note and "shield" not in args.setup_note.split("(")[0]
    assert ev.parse_args(["--policy", "goal"]).setup_note is None  # a scripted policy has no training


def test_eval_refuses_a_broken_config_json(tmp_path, capsys):
    (tmp_path / "model.zip").write_bytes(b"not a model")
    (tmp_path / "config.json").write_text("{not json")
    assert "--policy" in exits_2(ev.parse_args, ["--policy", str(tmp_path / "model.zip")], capsys)


# --- the generated CLI reference ------------------------------------------------------------------

def test_committed_cli_reference_is_the_generated_one():
    assert (ROOT / REFERENCE).read_text(encoding="utf-8") == reference(), \
        "docs/cli.md is stale: run python -m train.cli_reference"


def test_cli_reference_lists_every_flag_and_retired_spelling():
    text = reference()
    for command, parser in parsers().items():
        assert f"## {command}\n" in text
        for action in parser._actions:
            if action.help != argparse.SUPPRESS and action.option_strings and action.dest != "help":
                assert f"`{action.option_strings[0]}" in text, (command, action.option_strings)
    for command, old, new in RETIRED:
        assert f"| {command} | `{old}` | `{new}` |" in text


def test_cli_reference_writes_and_checks(tmp_path):
    from train import cli_reference

    path = tmp_path / "cli.md"
    assert cli_reference.main(["--out", str(path)]) == 0 and path.read_text() == reference()
    assert cli_reference.main(["--out", str(path), "--check"]) == 0
    path.write_text("old")
    assert cli_reference.main(["--out", str(path), "--check"]) == 1


# --- ca-compare interrupted in any phase ----------------------------------------------------------

@pytest.mark.parametrize("phase, target", [("training", "train_all"), ("evaluation", "evaluate_all"),
                                           ("figures", "showcase")])
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_compare_interrupted_in_any_phase_ends_in_one_line(phase, target, signum, monkeypatch, tmp_path, capsys):
    def interrupted(*args, **kwargs):
        raise cli.Interrupted(signum)

    if target != "train_all":
        monkeypatch.setattr(compare, "train_all", lambda args, out: {})
    if target == "showcase":
        monkeypatch.setattr(compare, "evaluate_all", lambda args, out, trained: {})
        monkeypatch.setattr(compare, "summarise", lambda *a: {"conditions": {}, "task": "goal"})
        monkeypatch.setattr(compare, "plot_bars", lambda *a: [])
        monkeypatch.setattr(compare, "plot_learning_curves", lambda *a: None)
        monkeypatch.setattr(compare, "plot_return_cost", lambda *a: None)
    monkeypatch.setattr(compare, target, interrupted)
    code = compare.main(["--arms", "unshielded", "--out", str(tmp_path / "c"), "--no-progress"])
    assert code == 128 + signum
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and f"interrupted by {signal.Signals(signum).name} during {phase}" in lines[0], lines


def test_compare_sigterm_leaves_whole_files(tmp_path):
    """A real SIGTERM to a running comparison (one scripted search baseline: no training), sent once its first
    separation plot is written, while its GIF is being drawn: exit 143, one line, and every file in --out whole
    (PNG and GIF open; no temporary file left)."""
    from PIL import Image

    out = tmp_path / "c"
    process = subprocess.Popen(
        [sys.executable, "-m", "train.compare", "--task", "search", "--arms", "info-seeker", "--episodes", "1",
         "--jobs", "1", "--no-progress", "--out", str(out)],
        cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and process.poll() is None and not list(out.glob("separation_*.png")):
        time.sleep(0.05)
    process.send_signal(signal.SIGTERM)
    stdout, stderr = process.communicate(timeout=60)
    assert process.returncode == 143, (process.returncode, stderr[-2000:])
    assert "Traceback" not in stderr
    lines = stderr.strip().splitlines()
    assert lines == ["ca-compare: interrupted by SIGTERM during figures"], lines
    assert not (out / "summary.json").exists()  # written last, after every figure
    for path in out.rglob("*"):
        assert not path.name.startswith("."), f"temporary file left: {path}"
        if path.suffix in (".png", ".gif"):
            with Image.open(path) as image:
                image.load()


def test_compare_stops_at_the_first_interrupted_training_with_one_job(monkeypatch, tmp_path, capsys):
    """With --jobs 1 a training catches the signal itself (it saves a checkpoint and returns): the next training
    must not start."""
    started = []

    def train_one(job):
        started.append(job[0].run_dir)
        return {"run_dir": job[0].run_dir, "interrupted": True, "signal": "SIGTERM", "timesteps": 1}

    monkeypatch.setattr(compare, "_train_one", train_one)
    code = compare.main(["--arms", "unshielded,shielded", "--jobs", "1", "--out", str(tmp_path / "c"), "--no-progress"])
    assert code == 143 and len(started) == 1
    assert "interrupted by SIGTERM during training" in capsys.readouterr().err


# --- --seeds lists seeds in every grid command ----------------------------------------------------

SEED_COMMANDS = ("ca-compare", "ca-validate", "ca-envelope", "ca-search", "ca-bench laws")


@pytest.mark.parametrize("command", SEED_COMMANDS)
def test_seeds_is_a_list_or_a_range_in_every_command(command, capsys, tmp_path):
    parse = PARSE[command]
    assert parse(["--seeds", "0,1,2", "--out", str(tmp_path)]).seeds == [0, 1, 2]
    assert parse(["--seeds", "3-6", "--out", str(tmp_path)]).seeds == [3, 4, 5, 6]
    assert parse(["--seeds", "1-2,7", "--out", str(tmp_path)]).seeds == [1, 2, 7]
    assert parse(["--seeds", "4", "--out", str(tmp_path)]).seeds == [4]  # one seed: there is no count form
    assert parse(["--out", str(tmp_path)]).seeds is None  # the command's default, from --seed
    for bad in ("3-1", "1,1", "x", "-1", "0,,1", "1.5"):
        line = exits_2(parse, ["--seeds", bad, "--out", str(tmp_path)], capsys)
        assert "argument --seeds" in line, line


PROVENANCE_KEYS = {"command", "commit", "date", "machine", "versions"}


def _cli(argv, cwd):
    done = subprocess.run([sys.executable, "-m", *argv, "--no-progress"], cwd=cwd, capture_output=True, text=True,
                          timeout=600, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.returncode == 0, done.stderr[-2000:]
    assert "Traceback" not in done.stderr
    return done


def _has_provenance(data, command):
    made = data["provenance"]
    assert PROVENANCE_KEYS <= set(made) and made["command"].startswith(command), made
    assert {"numpy", "quadswarm-shield"} <= set(made["versions"]) and made["machine"]["cores"] >= 1


def test_the_grid_commands_run_the_listed_seeds_and_record_provenance(tmp_path):
    """From the command line: ``--seeds 2,3`` is the seeds of every cell, and every results JSON says what made it."""
    _cli(["train.validate", "--preset", "quick", "--sections", "3", "--rows", "crossing2", "--shield", "none",
          "--t-sim", "2", "--seeds", "2,3", "--jobs", "2", "--out", str(tmp_path / "v")], ROOT)
    data = json.loads((tmp_path / "v" / "validation.json").read_text())
    _has_provenance(data, "ca-validate --preset quick")
    assert data["meta"]["settings"]["seeds"] == [2, 3]
    rows = data["table"]["rows"]
    assert sorted(r["seed"] for r in rows.values()) == [2, 2, 3, 3]  # both nominals, one row per seed
    assert sum(key.endswith("|s3") for key in rows) == 2

    _cli(["train.bench", "laws", "--preset", "quick", "--rows", "crossing2", "--shield", "none", "--seeds", "2-3",
          "--jobs", "1", "--out", str(tmp_path / "l")], ROOT)
    data = json.loads((tmp_path / "l" / "leaderboard.json").read_text())
    _has_provenance(data, "ca-bench laws --preset quick")
    assert data["meta"]["settings"]["seeds"] == [2, 3]
    assert all(r["seeds"] == [2, 3] and r["seed"] == 2 for r in data["rows"].values())  # one batch per cell
    assert "(seeds 2..3)" in (tmp_path / "l" / "leaderboard.md").read_text()

    _cli(["train.envelope", "--t-sim", "2", "--latencies", "0", "--position-noises", "0", "--packet-losses", "0",
          "--seeds", "1,4", "--out", str(tmp_path / "e")], ROOT)
    data = json.loads((tmp_path / "e" / "envelope.json").read_text())
    _has_provenance(data, "ca-envelope --t-sim 2")
    assert data["seeds"] == [1, 4]
