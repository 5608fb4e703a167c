"""train/cli.py: one mechanism for all five commands; the shared flags mean the same everywhere."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import pytest

from ca_env import EnvConfig
from shield import LAWS
from train import bench, cli, compare, validate
from train import evaluate as ev
from train import train as tr


def _validate_args(argv):
    return cli.parse_into(validate.build_parser(), validate.ValidateArgs, argv)


def _bench(sub):
    return lambda argv: cli.parse_into(bench.build_parser(), bench.SUBCOMMANDS, [sub, *argv])


#: command -> argv -> parsed arguments dataclass
PARSE = {
    "ca-eval": ev.parse_args,
    "ca-train": tr.parse_args,
    "ca-compare": compare.parse_args,
    "ca-validate": _validate_args,
    "ca-bench core": _bench("core"),
    "ca-bench shield": _bench("shield"),
}
MAINS = {"ca-eval": ev.main, "ca-train": tr.main, "ca-compare": compare.main, "ca-validate": validate.main,
         "ca-bench": bench.main}


def exits_2(parse, argv, capsys) -> str:
    with pytest.raises(SystemExit) as error:
        parse(argv)
    assert error.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert len([line for line in err.splitlines() if "error:" in line]) == 1
    return err


# --- the shared flags ---------------------------------------------------------------------------


@pytest.mark.parametrize("command", list(PARSE))
def test_seed_is_the_first_seed_everywhere(command, capsys):
    assert PARSE[command]([]).seed == 0
    assert PARSE[command](["--seed", "3"]).seed == 3
    assert "--seed" in exits_2(PARSE[command], ["--seed", "-1"], capsys)
    assert "--seed" in exits_2(PARSE[command], ["--seed", "x"], capsys)


def test_seeds_lists_seeds_and_seed_counts_the_defaults_from():
    assert ev.parse_args(["--seed", "3", "--episodes", "2"]).seeds == [3, 4]  # ca-eval: one seed per episode
    assert compare.parse_args(["--seed", "3", "--seeds", "3-4"]).settings()["seeds"] == [3, 4]
    assert compare.parse_args(["--seeds", "2"]).settings()["seeds"] == [2]  # one seed, no count
    assert ev.parse_args([]).seeds == [0, 1, 2, 3, 4]
    assert compare.parse_args([]).settings()["seeds"] == [0]  # the quick preset
    assert compare.parse_args(["--preset", "standard", "--seed", "5"]).settings()["seeds"] == [5, 6, 7]
    assert cli.seed_list(3, 2) == [3, 4]


@pytest.mark.parametrize("command, flag", [("ca-eval", "--episodes"), ("ca-compare", "--episodes")])
def test_bad_episode_counts_exit_2(command, flag, capsys):
    for value in ("0", "-2", "two"):
        assert flag in exits_2(PARSE[command], [flag, value], capsys)


@pytest.mark.parametrize("command, default", [("ca-train", [4, 6, 8]), ("ca-bench shield", [2, 8, 32, 64, 100, 200, 1000])])
def test_n_agents_is_a_list_where_several_make_sense(command, default, capsys):
    parse = PARSE[command]
    assert parse([]).n_agents == default
    assert parse(["--n-agents", "4,6"]).n_agents == [4, 6]
    assert parse(["--n-agents", "4", "6"]).n_agents == [4, 6]
    assert parse(["--n-agents", "5"]).n_agents == [5]
    for bad in ("4,x", "0", "4,,6"):
        assert "--n-agents" in exits_2(parse, ["--n-agents", bad], capsys)


@pytest.mark.parametrize("command, default", [("ca-eval", EnvConfig().n_agents), ("ca-bench core", 8)])
def test_n_agents_is_one_value_where_a_command_takes_one_n(command, default, capsys):
    parse = PARSE[command]
    n = (lambda args: args.config.n_agents) if command == "ca-eval" else (lambda args: args.n_agents)
    assert n(parse([])) == default
    assert n(parse(["--n-agents", "4"])) == 4
    err = exits_2(parse, ["--n-agents", "4,6"], capsys)
    assert "--n-agents" in err and "exactly one value" in err
    assert "--n-agents" in exits_2(parse, ["--n-agents", "x"], capsys)
    assert "--n-agents" in exits_2(parse, ["--n-agents", "0"], capsys)


def test_shield_is_the_law_everywhere(capsys):
    assert ev.parse_args(["--shield", "robust"]).shield == "robust"
    assert tr.parse_args(["--shield", "robust"]).shield == "robust"
    assert _validate_args(["--shield", "robust,none"]).shield == ["robust", "none"]
    assert _validate_args([]).shield is None  # all laws
    assert PARSE["ca-bench shield"](["--shield", "robust,many-vehicle"]).shield == ["robust", "many-vehicle"]
    assert PARSE["ca-bench shield"]([]).shield == ["robust"]
    for command in ("ca-eval", "ca-train", "ca-validate", "ca-bench shield"):
        assert "--shield" in exits_2(PARSE[command], ["--shield", "magic"], capsys)
    assert "--shield" in exits_2(tr.parse_args, ["--shield", "two-vehicle"], capsys)  # TRAIN_LAWS only
    # none is timed too (the floor of a call, beside the laws in 3-D: docs/three-d.md)
    assert PARSE["ca-bench shield"](["--shield", "none,cbf"]).shield == ["none", "cbf"]
    assert set(tr.TRAIN_LAWS) <= set(LAWS)


@pytest.mark.parametrize("command", ["ca-compare", "ca-validate"])
def test_jobs_and_out(command, capsys):
    parse = PARSE[command]
    args = parse(["--jobs", "3", "--out", "somewhere"])
    assert (args.jobs, args.out) == (3, "somewhere")
    assert parse([]).jobs == 2
    assert "--jobs" in exits_2(parse, ["--jobs", "0"], capsys)


def test_out_is_the_run_folder_of_ca_train():
    assert tr.parse_args(["--out", "runs/a"]).run_dir == "runs/a"
    assert tr.parse_args([]).run_dir == "runs/ppo"


@pytest.mark.parametrize("command", ["ca-eval", "ca-train", "ca-compare", "ca-validate"])
def test_progress_flags(command):
    parse = PARSE[command]
    assert parse([]).progress is True
    assert parse(["--no-progress"]).progress is False
    assert parse(["--no-progress", "--progress"]).progress is True


# --- help, aliases, errors ----------------------------------------------------------------------


@pytest.mark.parametrize("argv", [[name, "--help"] for name in MAINS] + [["ca-bench", "core", "--help"],
                                                                          ["ca-bench", "shield", "--help"]])
def test_every_help_works(argv, capsys):
    with pytest.raises(SystemExit) as error:
        MAINS[argv[0]](argv[1:])
    assert error.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: " + " ".join(a for a in argv[:-1]))


def test_space_separated_lists_still_work():
    # the old nargs="+" lists still take space-separated values
    args = _validate_args(["--sections", "1", "3", "--rows", "crossing2", "line6", "--dts", "0.05", "0.1"])
    assert (args.sections, args.rows, args.dts) == ([1, 3], ["crossing2", "line6"], [0.05, 0.1])
    assert PARSE["ca-bench core"](["--batch", "1", "64"]).batch == [1, 64]


@pytest.mark.parametrize("command", list(cli.RETIRED_FLAGS))
def test_retired_flags_are_hidden_and_listed(command):
    from train.cli_reference import parsers

    parser = parsers()[command]
    usage = parser.format_usage()
    for old, new in cli.RETIRED_FLAGS[command].items():
        assert f"[{old} " not in usage and f"[{old}]" not in usage
        assert new.split()[0] in usage  # the replacement is a live flag
        assert f"{old}, now {new}" in " ".join(parser.format_help().split())


@pytest.mark.parametrize(
    "command, argv, flag",
    [
        ("ca-eval", ["--d-min", "0"], "--d-min"),
        ("ca-eval", ["--episodes", "0"], "--episodes"),
        ("ca-train", ["--timesteps", "0"], "--timesteps"),
        ("ca-train", ["--n-agents", "1"], "--n-agents"),  # TrainArgs.validate: N >= 2
        ("ca-train", ["--intervention-penalty", "0.5"], "--intervention-penalty"),
        ("ca-compare", ["--timesteps", "0"], "--timesteps"),
        ("ca-compare", ["--preset", "huge"], "--preset"),
        ("ca-validate", ["--sections", "5"], "--sections"),
        ("ca-validate", ["--rows", "nowhere"], "--rows"),
        ("ca-validate", ["--dts", "x"], "--dts"),
        ("ca-validate", ["--shield", "magic"], "--shield"),
        ("ca-bench core", ["--seconds", "0"], "--seconds"),
        ("ca-bench core", ["--batch", "0"], "--batch"),
        ("ca-bench shield", ["--steps", "0"], "--steps"),
        ("ca-bench shield", ["--n-agents", "0"], "--n-agents"),
    ],
)
def test_bad_values_exit_2_naming_the_flag(command, argv, flag, capsys):
    assert flag in exits_2(PARSE[command], argv, capsys)


def test_validate_report_only_without_json_exits_2(tmp_path, capsys):
    err = exits_2(validate.main, ["--report-only", "--out", str(tmp_path)], capsys)
    assert "validation.json" in err


def test_bench_needs_a_subcommand(capsys):
    exits_2(bench.main, [], capsys)


# --- the mechanism ------------------------------------------------------------------------------


def test_every_env_config_field_is_a_flag_with_its_metadata_help():
    parser = ev.build_parser()
    helps = {option: action.help for action in parser._actions for option in action.option_strings}
    for f in dataclasses.fields(EnvConfig):
        assert f.metadata.get("help"), f"EnvConfig.{f.name} has no help metadata"
        if f.name not in ev.SKIPPED_CONFIG_FIELDS:
            assert helps[cli.flag_name(f.name)].startswith(f.metadata["help"].replace("%", "%%")), f.name


def test_fields_generate_flags_from_metadata_and_annotations():
    @dataclass
    class Args:
        count: int = cli.arg(3, help="a count")
        scale: float | None = cli.arg(None, help="a scale")
        fast: bool = cli.arg(False, help="go fast")
        sizes: list[int] = cli.list_arg([1, 2], item=int, help="sizes")
        name: str = cli.arg("a", flag="--label", choices=("a", "b"), help="a name")
        shield: str = cli.shield_arg()
        nested: dict = dataclasses.field(default_factory=dict)  # no help: not a flag

    parser = cli.build_parser(Args, prog="demo")
    assert cli.parse_into(parser, Args, []) == Args()
    args = cli.parse_into(parser, Args, ["--count", "4", "--scale", "none", "--fast", "--sizes", "5,6", "--label", "b",
                                         "--shield", "robust"])
    assert (args.count, args.scale, args.fast, args.sizes, args.name, args.shield) == (4, None, True, [5, 6], "b", "robust")
    assert cli.parse_into(parser, Args, ["--scale", "2.5", "--no-fast"]).scale == 2.5
    assert "--nested" not in parser.format_help()
    assert cli.field_flag(Args, "name") == "--label"


def test_subcommands_and_validate(capsys):
    @dataclass
    class One:
        x: int = cli.arg(1, help="x")

        def validate(self):
            if self.x > 9:
                raise ValueError("argument --x: must be <= 9")

    @dataclass
    class Two:
        y: str = cli.arg("b", help="y")

    spec = {"one": (One, "first"), "two": (Two, "second")}
    parser = cli.build_parser(spec, prog="demo")
    assert cli.parse_into(parser, spec, ["one", "--x", "5"]) == One(5)
    assert cli.parse_into(parser, spec, ["two"]) == Two()
    err = exits_2(lambda argv: cli.parse_into(parser, spec, argv), ["one", "--x", "10"], capsys)
    assert "demo one: error: argument --x: must be <= 9" in err


# --- numbers: every float flag of every command is finite and in range --------------------------

FLOAT_SPECS = {"ca-train": tr.TrainArgs, "ca-compare": compare.CompareArgs, "ca-validate": validate.ValidateArgs,
               "ca-bench core": bench.CoreArgs, "ca-bench shield": bench.ShieldArgs}


def _float_flags(cls):
    return [cli.field_flag(cls, f.name) for f in dataclasses.fields(cls) if "float" in str(f.type) and "help" in f.metadata]


@pytest.mark.parametrize("command", list(FLOAT_SPECS))
def test_every_float_flag_rejects_nan_and_inf(command, capsys):
    flags = _float_flags(FLOAT_SPECS[command])
    for flag in flags:
        for value in ("nan", "inf", "-inf", "NaN", "x"):
            assert flag in exits_2(PARSE[command], [flag, value], capsys), (flag, value)


def test_every_float_flag_of_ca_eval_rejects_nan(capsys):
    flags = [cli.flag_name(f.name) for f in dataclasses.fields(EnvConfig)
             if "float" in str(f.type) and f.name not in ev.SKIPPED_CONFIG_FIELDS]
    assert "--dt" in flags and "--sensing-radius" in flags
    for flag in flags:
        assert flag in exits_2(PARSE["ca-eval"], [flag, "nan"], capsys), flag
    assert PARSE["ca-eval"](["--sensing-radius", "inf"]).config.sensing_radius == float("inf")  # a valid inf


@pytest.mark.parametrize(
    "command, argv, flag",
    [
        ("ca-validate", ["--dts", "0"], "--dts"),
        ("ca-validate", ["--dts", "nan"], "--dts"),
        ("ca-validate", ["--dts", "-0.05"], "--dts"),
        ("ca-validate", ["--dts", "0.05,inf"], "--dts"),
        ("ca-validate", ["--t-sim", "0"], "--t-sim"),
        ("ca-validate", ["--t-sim-fine", "-1"], "--t-sim-fine"),
        ("ca-validate", ["--preset", "quick", "--dts", "50"], "--dts"),  # longer than a row: zero steps
        ("ca-validate", ["--preset", "quick", "--dts", "0.5", "--t-sim", "0.1"], "--t-sim"),
        ("ca-bench core", ["--seconds", "nan"], "--seconds"),
        ("ca-train", ["--learning-rate", "inf"], "--learning-rate"),
        ("ca-train", ["--ent-coef", "nan"], "--ent-coef"),
        ("ca-train", ["--log-std-init", "nan"], "--log-std-init"),
        ("ca-train", ["--gamma", "1.5"], "--gamma"),
        ("ca-train", ["--checkpoint-every", "-1"], "--checkpoint-every"),
        ("ca-eval", ["--shield", "robust", "--shield-option", "turn=nan"], "--shield-option"),
        ("ca-eval", ["--shield", "robust", "--shield-option", 'creep_speed="x"'], "--shield-option"),
        ("ca-eval", ["--scenario", "antipodal", "--scenario-params", '{"radius": NaN}'], "--scenario-params"),
        ("ca-eval", ["--scenario", "antipodal", "--scenario-params", '{"radius": 1e999}'], "--scenario-params"),
        ("ca-eval", ["--a-max", "1,nan", "--n-agents", "2"], "--a-max"),
    ],
)
def test_bad_numbers_exit_2_naming_the_flag(command, argv, flag, capsys):
    assert flag in exits_2(PARSE[command], argv, capsys)


def test_number_parsers():
    assert cli.finite_float("-2.5") == -2.5 and cli.positive_float("1e-9") == 1e-9
    assert cli.non_negative_float("0") == 0.0 and cli.unit_interval("1") == 1.0
    for parse, bad in ((cli.finite_float, "inf"), (cli.positive_float, "0"), (cli.non_negative_float, "-1e-12"),
                       (cli.unit_interval, "0"), (cli.unit_interval, "1.0001"), (cli.not_nan_float, "nan")):
        with pytest.raises(Exception, match="must be"):
            parse(bad)
    assert cli.not_nan_float("inf") == float("inf")
    with pytest.raises(ValueError, match="--x"):
        cli.check_finite(float("nan"), "--x")
    with pytest.raises(ValueError, match="--x"):
        cli.check_finite(0.0, "--x", minimum=0.0, min_open=True)
    cli.check_finite(1.0, "--x", minimum=0.0, min_open=True, maximum=1.0)


# --- outputs: checked before any work ------------------------------------------------------------


@pytest.mark.parametrize(
    "command, argv, flag",
    [
        ("ca-eval", ["--json", "{dir}"], "--json"),
        ("ca-eval", ["--json", "{file}/x.json"], "--json"),
        ("ca-eval", ["--gif", "{file}/x.gif"], "--gif"),
        ("ca-eval", ["--plot", "{dir}/sub/"], "--plot"),
        ("ca-bench core", ["--json", "{dir}"], "--json"),
        ("ca-bench shield", ["--json", "{file}/a/b.json"], "--json"),
        ("ca-train", ["--out", "{file}"], "--out"),
        ("ca-train", ["--out", "{file}/run"], "--out"),
        ("ca-compare", ["--out", "{file}"], "--out"),
        ("ca-validate", ["--out", "{file}"], "--out"),
    ],
)
def test_output_paths_are_checked_before_the_work(command, argv, flag, tmp_path, capsys):
    (tmp_path / "file").write_text("keep me")
    argv = [a.format(dir=tmp_path, file=tmp_path / "file") for a in argv]
    assert flag in exits_2(PARSE[command], argv, capsys)
    assert (tmp_path / "file").read_text() == "keep me"


def test_output_checks_create_nothing(tmp_path):
    cli.check_output_file(tmp_path / "a" / "b" / "c.json", "--json")
    cli.check_output_dir(tmp_path / "x" / "y", "--out")
    assert list(tmp_path.iterdir()) == []


def test_atomic_writes_replace_whole_files(tmp_path):
    path = tmp_path / "sub" / "f.txt"
    cli.atomic_write_text(path, "one")
    cli.atomic_write_text(path, "two")
    assert path.read_text() == "two" and [p.name for p in path.parent.iterdir()] == ["f.txt"]
    with pytest.raises(RuntimeError):
        with cli.atomic_open(path) as handle:
            handle.write(b"half")
            raise RuntimeError
    with pytest.raises(KeyboardInterrupt):
        with cli.atomic_path(tmp_path / "sub" / "g.png") as tmp:
            tmp.write_bytes(b"half")
            raise KeyboardInterrupt
    assert path.read_text() == "two" and [p.name for p in path.parent.iterdir()] == ["f.txt"]


def test_atomic_files_have_open_modes_and_a_stranded_temporary_is_removed_at_exit(tmp_path):
    """A signal can land after a temporary file exists and before the block that would remove it: the process
    removes its own stranded temporaries at exit (a subprocess stranding one on purpose), never its parent's."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    path = tmp_path / "m.txt"
    cli.atomic_write_text(path, "x")
    assert path.stat().st_mode & 0o777 == 0o666 & ~cli._UMASK
    code = ("import os, sys; from pathlib import Path; from train import cli\n"
            "fd, name = cli._temporary(Path(sys.argv[1]), '.stranded.', '.gif'); os.close(fd)\n"
            "pid = os.fork()\n"
            "if pid == 0:\n    cli._remove_pending(); os._exit(0 if os.path.exists(name) else 1)\n"
            "_, status = os.waitpid(pid, 0); assert status == 0, 'a child removed its parent temporary'\n"
            "assert os.path.exists(name); print(name)\n")
    done = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(Path(cli.__file__).resolve().parents[1])})
    assert done.returncode == 0, done.stderr
    assert Path(done.stdout.strip()).name.startswith(".stranded.")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.txt"]


def test_signal_guard_defers_and_restores(monkeypatch):
    import os
    import signal

    previous = signal.getsignal(signal.SIGTERM)
    guard = cli.SignalGuard("test")
    with pytest.raises(cli.Interrupted) as caught:
        with guard:
            with guard.deferring():
                os.kill(os.getpid(), signal.SIGTERM)
                done = True  # the block finishes first
    assert done and caught.value.signum == signal.SIGTERM and cli.exit_code(caught.value.signum) == 143
    assert signal.getsignal(signal.SIGTERM) == previous
    with cli.SignalGuard("test") as guard:
        guard.stop()
        os.kill(os.getpid(), signal.SIGINT)  # ignored
    assert cli.exit_code(signal.SIGINT) == 130


def test_a_signal_while_compiled_code_runs_stops_as_the_interrupt_not_a_system_error():
    """A signal that arrives inside a compiled function is handled at the first Python line, which is numba's
    call back into Python while it boxes the returned arrays; raised there, the interrupt came out of the
    function as a SystemError (a pooled training then died without its checkpoint). The guard acts on it at
    the first call outside the callback instead."""
    import ctypes
    import signal
    import sys

    import numba
    import numpy as np

    send = ctypes.CDLL(None)["raise"]  # C's raise(): the signal arrives while the compiled code runs
    send.argtypes, send.restype = [ctypes.c_int], ctypes.c_int

    @numba.njit
    def two_arrays(n, signum):
        if signum:
            send(signum)
        return np.zeros(n), np.ones(n)

    two_arrays(1, 0)  # compiled before the guard
    after = []
    with pytest.raises(cli.Interrupted) as caught:
        with cli.SignalGuard("test"):
            two_arrays(3, int(signal.SIGTERM))
            after.append(1)
    assert caught.value.signum == signal.SIGTERM and not isinstance(caught.value.__context__, SystemError)
    assert after == [] and sys.getprofile() is None
    with cli.SignalGuard("test") as guard:  # while saving: held back, then raised after the save
        with pytest.raises(cli.Interrupted):
            with guard.deferring():
                zeros, ones = two_arrays(2, int(signal.SIGINT))
                after.append(float(ones.sum()))
    assert after == [2.0] and sys.getprofile() is None


def test_a_signal_whose_exception_python_dropped_still_stops_the_next_write(tmp_path, monkeypatch):
    """A SIGTERM whose handler runs inside a weakref callback: Python drops the Interrupted ("Exception
    ignored in ..."), so the guard raises it again at the next atomic write, which writes nothing."""
    import gc
    import signal
    import sys
    import weakref

    dropped = []
    monkeypatch.setattr(sys, "unraisablehook", lambda unraisable: dropped.append(unraisable.exc_type))
    before = sys.unraisablehook

    class Thing:
        pass

    with cli.SignalGuard("test") as guard:
        thing = Thing()
        keep = weakref.ref(thing, lambda _: guard._handler(signal.SIGTERM, None))  # noqa: F841  (the callback)
        del thing
        gc.collect()
        assert dropped == []  # dropped by Python and not printed: the guard raises it at the next write, below
        with pytest.raises(cli.Interrupted) as caught:
            cli.atomic_write_text(tmp_path / "summary.json", "{}")
        assert caught.value.signum == signal.SIGTERM
        with pytest.raises(cli.Interrupted):
            with cli.atomic_path(tmp_path / "figure.png"):
                pass
        guard.stop()  # what is done after an interrupt is saved: writes go through again
        cli.atomic_write_text(tmp_path / "kept.txt", "saved")
    assert not (tmp_path / "summary.json").exists() and not (tmp_path / "figure.png").exists()
    assert (tmp_path / "kept.txt").read_text() == "saved" and list(tmp_path.iterdir()) == [tmp_path / "kept.txt"]
    cli.atomic_write_text(tmp_path / "after.txt", "x")  # outside every guard: nothing pending
    assert sys.unraisablehook is before  # the guard's hook is gone with it
    sys.unraisablehook(type("U", (), {"exc_type": ValueError, "exc_value": ValueError("x")})())
    assert dropped == [ValueError]  # other dropped exceptions still reach the previous hook


def test_given_dests_sees_only_the_flags_on_the_command_line():
    parser = tr.build_parser()
    assert cli.given_dests(parser, ["--timesteps", "5", "--no-progress"]) == {"timesteps", "progress"}
    assert cli.given_dests(parser, []) == set()
    assert parser.parse_args([]).timesteps == 300_000  # defaults restored


def test_read_json_names_the_flag_and_shown_command_hides_free_text(tmp_path):
    from train import cli

    good = tmp_path / "a.json"
    good.write_text('{"k": [1, 2]}')
    assert cli.read_json(good, "BASE") == {"k": [1, 2]}
    for bad in (tmp_path / "missing.json", tmp_path / "bad.json"):
        if bad.name == "bad.json":
            bad.write_text("{not json")
        with pytest.raises(ValueError, match=r"^argument BASE: cannot read .*" + bad.name):
            cli.read_json(bad, "BASE")
    words = ["a", "--note", "a long note", "--out", "a long note2"]
    assert cli.shown_command(words, ["a long note"]) == ["a", "--note", "TEXT", "--out", "a long note2"]
    assert cli.shown_command(words, []) == words
