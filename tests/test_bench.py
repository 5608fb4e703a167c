"""ca-bench's printing benchmarks run and report their figures (nothing here asserts on time)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from train import bench


def test_pettingzoo_bench_reports_the_bare_and_the_wrapped_step(capsys):
    assert bench.main(["pettingzoo", "--n-agents", "3", "--shield", "none,robust", "--steps", "10"]) == 0
    out = capsys.readouterr().out
    assert "us/step" in out and "robust" in out
    row = bench.bench_pettingzoo(3, "robust", steps=10)
    assert row["law"] == "robust" and math.isfinite(row["us_per_step"]) and row["us_per_step"] > 0


def test_train_bench_reports_both_rates_per_law():
    rows = bench.bench_train(("none", "robust"), timesteps=64, scenarios="crossing", n_agents=[2], n_envs=1, n_steps=32,
                             batch_size=64, n_epochs=1, max_steps=40)
    assert [row["law"] for row in rows] == ["none", "robust"]
    for row in rows:
        assert row["timesteps"] >= 64
        assert row["learn_agent_steps_per_s"] > 0 and row["process_agent_steps_per_s"] > 0


TINY_TRAINING = ["--timesteps", "64", "--set", "scenarios=crossing", "--set", "n_agents=[2]", "--set", "n_envs=1",
                 "--set", "n_steps=32", "--set", "batch_size=64", "--set", "n_epochs=1", "--set", "max_steps=40"]


def test_train_bench_takes_settings_and_runs_against_another_tree(capsys):
    assert bench.main(["train", "--shield", "none", *TINY_TRAINING]) == 0
    assert "learn" in capsys.readouterr().out
    here = Path(bench.__file__).resolve().parents[1]
    assert bench.main(["train", "--shield", "none", *TINY_TRAINING, "--against", str(here), "--rounds", "1"]) == 0
    out = capsys.readouterr().out
    assert "learn_agent_steps_per_s" in out and "ratio" in out


@pytest.mark.parametrize("setting, message", [("bogus=1", "'bogus' is not a ca-train argument"),
                                              ("n_epochs=0", "--n-epochs"), ("run_dir=x", "'run_dir' is not")])
def test_train_bench_refuses_bad_settings(capsys, setting, message):
    with pytest.raises(SystemExit) as error:
        bench.main(["train", "--set", setting])
    assert error.value.code == 2 and message in capsys.readouterr().err


def test_scale_bench_reports_the_law_at_fixed_density(capsys):
    assert bench.main(["scale", "--n-agents", "50,400", "--repeats", "1"]) == 0
    assert "us/vehicle" in capsys.readouterr().out
    rows = bench.bench_scale([400], repeats=1)
    assert rows[0]["n_agents"] == 400 and min(rows[0]["law_ms"], rows[0]["law_cpu_ms"], rows[0]["shield_ms"]) > 0
    assert 0 < rows[0]["overriding"] <= rows[0]["threatened"] < 400  # the scene has conflicts, not everywhere


def test_fixed_density_scene_keeps_the_density():
    for n in (100, 10_000):
        positions, velocities, nominal = bench.fixed_density_scene(n, 3)
        side = positions.max(axis=0) - positions.min(axis=0)
        assert positions.shape == (n, 2) and abs(side[0] * side[1] / n - 36.0) < 12.0  # about one vehicle per 6 m x 6 m
        assert np.all(np.linalg.norm(velocities, axis=-1) <= 3.0) and np.all(np.linalg.norm(nominal, axis=-1) <= 1.7)
    assert bench.fixed_density_scene(5, 0, batch=3)[0].shape == (3, 5, 2)


def test_core_bench_steps_through_the_shield():
    rows = bench.bench_core(4, [2], seconds=0.05, law="robust")
    assert rows[0]["law"] == "robust" and rows[0]["agent_steps_per_s"] > 0


def test_against_runs_the_same_benchmark_on_another_tree(capsys, tmp_path):
    import json

    here = Path(bench.__file__).resolve().parents[1]
    assert bench.main(["scale", "--n-agents", "100", "--repeats", "1", "--against", str(here), "--rounds", "1",
                       "--json", str(tmp_path / "rows.json")]) == 0
    out = capsys.readouterr().out
    assert "ratio" in out and "base" in out
    rows = json.loads((tmp_path / "rows.json").read_text())
    assert rows[0]["threatened"] == rows[0]["base_threatened"] and rows[0]["ratio"] > 0
    with pytest.raises(SystemExit) as error:
        bench.main(["scale", "--against", str(tmp_path)])
    assert error.value.code == 2


def test_swarm_bench_flies_the_random_scenario_and_draws_a_still(tmp_path):
    argv = ["swarm", "--n-agents", "400", "--steps", "5", "--seed", "1", "--image", str(tmp_path / "swarm.png"),
            "--json", str(tmp_path / "swarm.json")]
    assert bench.main(argv) == 0
    import json

    row = json.loads((tmp_path / "swarm.json").read_text())
    # the row's keys as before, plus what made it
    assert row["provenance"]["command"] == "ca-bench " + " ".join(argv) and row["provenance"]["commit"]
    assert row["n_agents"] == 400 and row["steps"] == 5 and row["law_ms"] > 0
    assert row["violating_pair_steps"] == 0 and row["min_separation"] >= 2.0  # the robust law from a certified start
    assert row["certified_start"] is True and row["reset_s"] > 0
    assert (tmp_path / "swarm.png").stat().st_size > 10_000


def test_engines_are_timed_side_by_side_and_the_base_runs_those_it_has(capsys, tmp_path, monkeypatch):
    out = tmp_path / "rows.json"
    assert bench.main(["shield", "--shield", "robust,many-vehicle", "--shield-option", 'engine=["numpy", "compiled"]',
                       "--n-agents", "8",
                       "--steps", "5", "--repeats", "1", "--json", str(out)]) == 0
    import json

    rows = json.loads(out.read_text())
    assert [(row["law"], row["engine"]) for row in rows] == [("robust", "numpy"), ("robust", "compiled"),
                                                           ("many-vehicle", "-")]
    # a list of rows stays a list; each row names the command and commit that made it
    assert all(row["provenance"]["command"].startswith("ca-bench shield --shield robust,many-vehicle --shield-option")
               and row["provenance"]["commit"] for row in rows)
    rows = bench.bench_scale([300], repeats=1, engine="compiled")
    assert rows[0]["engine"] == "compiled" and rows[0]["overriding"] > 0
    # --against: the base tree runs the engine asked for where it has it (here it is this tree), and its default
    # where it has no such engine (an older tree has no engine option: its choices are then ("numpy",))
    here = Path(bench.__file__).resolve().parents[1]
    rows = bench.side_by_side("bench_scale", [dict(sizes=[100], repeats=1), dict(sizes=[100], repeats=1,
                                                                                  engine="compiled")], here, rounds=1)
    assert [(row["engine"], row["base_engine"]) for row in rows] == [("numpy", "numpy"), ("compiled", "compiled")]
    assert rows[1]["threatened"] == rows[1]["base_threatened"]
    assert bench.engine_choices() == {"engines": ["numpy", "compiled"]}
    monkeypatch.setattr(bench, "run_in_tree", lambda tree, name, calls: (
        [{"engines": ["numpy"]}] if name == "engine_choices"
        else [{"engine": call.get("engine", "numpy"), "law_ms": 1.0} for call in calls]))
    rows = bench.side_by_side("bench_scale", [dict(sizes=[100], engine="compiled")], here, rounds=1)
    assert (rows[0]["engine"], rows[0]["base_engine"]) == ("compiled", "numpy")
    with pytest.raises(SystemExit) as error:
        bench.main(["scale", "--shield-option", "engine=fast"])
    assert error.value.code == 2 and "engine" in capsys.readouterr().err


def test_a_laws_options_are_timed_with_each_engine(capsys, tmp_path):
    out = tmp_path / "rows.json"
    assert bench.main(["shield", "--shield", "robust", "--shield-option", 'engine=["numpy", "compiled"]',
                       "--shield-option", "certificate=timed", "--n-agents", "8", "--steps", "5", "--repeats", "1", "--json", str(out)]) == 0
    import json

    rows = json.loads(out.read_text())
    assert [(row["engine"], row["options"]) for row in rows] == [("numpy", {"certificate": "timed"}),
                                                               ("compiled", {"certificate": "timed"})]
    assert "certificate='timed'" in capsys.readouterr().out
    for argv, message in ((["--shield", "robust,cbf", "--shield-option", "certificate=timed"], "exactly one law"),
                          (["--shield-option", "certificate=timd"], "certificate"),
                          (["--shield-option", "engine=fast"], "engine must be one of")):
        with pytest.raises(SystemExit) as error:
            bench.main(["shield", *argv])
        err = capsys.readouterr().err
        assert error.value.code == 2 and message in err and "--shield-option" in err


def test_both_certificates_are_timed_side_by_side_in_one_run(capsys, tmp_path):
    """certificate='[...]' is an axis, as engine is: every (engine, certificate) of the robust law in one run, each
    row naming its certificate; a bad entry of the list is refused by name."""
    import json

    out = tmp_path / "rows.json"
    assert bench.main(["shield", "--shield", "robust", "--shield-option", 'engine=["numpy", "compiled"]',
                       "--shield-option", 'certificate=["stopping", "timed"]', "--n-agents", "8", "--steps", "5",
                       "--repeats", "1", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())
    assert [(row["engine"], row["certificate"]) for row in rows] == [
        ("numpy", "stopping"), ("numpy", "timed"), ("compiled", "stopping"), ("compiled", "timed")]
    assert [row["options"] for row in rows] == [{"certificate": "stopping"}, {"certificate": "timed"}] * 2
    printed = capsys.readouterr().out
    assert "certificate" in printed and printed.count(" timed ") == 2
    for certificates, message in (('certificate=["stopping", "timd"]', "certificate"), ("certificate=[]", "non-empty")):
        with pytest.raises(SystemExit) as error:
            bench.main(["shield", "--shield-option", certificates])
        err = capsys.readouterr().err
        assert error.value.code == 2 and message in err and "--shield-option" in err
