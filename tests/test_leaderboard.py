"""``ca-bench laws``: the leaderboard command on a tiny suite, and the law registry behind every command."""

from __future__ import annotations

import importlib.util
import json

import pytest

from shield import LAWS

HAVE_PYRVO = importlib.util.find_spec("pyrvo") is not None


def test_leaderboard_quick(tmp_path):
    from train.bench import main

    laws = [law for law in LAWS if law != "orca" or HAVE_PYRVO]
    code = main(["laws", "--preset", "quick", "--rows", "crossing2,line6", "--shield", ",".join(laws), "--out",
                 str(tmp_path), "--jobs", "1", "--no-progress"])
    assert code == 0
    data = json.loads((tmp_path / "leaderboard.json").read_text())
    markdown = (tmp_path / "leaderboard.md").read_text()
    assert (tmp_path / "leaderboard.png").stat().st_size > 1000
    assert not list(tmp_path.glob(".*.tmp"))  # atomic writes leave no temporary files
    rows = data["rows"]
    plan = {c["key"]: c for c in data["plan"]}
    # Every law on every row and nominal, two-vehicle only where N = 2.
    assert {c["law"] for c in plan.values()} == set(laws)
    for key, cell in plan.items():
        if cell["law"] == "two-vehicle" and cell["n_agents"] != 2:
            assert cell["status"] == "n/a" and key not in rows
        else:
            assert rows[key]["status"] == "done", rows.get(key)
    for key, r in rows.items():
        law = plan[key]["law"]
        if law == "robust":
            assert r["violations"] == 0
        if law in ("cbf", "orca", "bvc"):
            assert set(r["counters"]) == {"cbf": {"cbf_infeasible"}, "orca": {"orca_projection_binds", "orca_fallbacks"},
                                          "bvc": {"bvc_outside", "bvc_sidestep", "bvc_infeasible"}}[law]
        else:
            assert "counters" not in r
    # Compute times of every law at the quick size, measured in the same run.
    assert set(data["bench"]["laws"]) == set(laws) - {"two-vehicle"}
    for law in laws:
        assert f"| {law} |" in markdown
    assert "cbf_infeasible" in markdown


def test_leaderboard_refuses_a_bad_out(tmp_path, capsys):
    from train.bench import main

    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(SystemExit) as exit_info:
        main(["laws", "--preset", "quick", "--out", str(blocker / "sub")])
    assert exit_info.value.code == 2
    assert "--out" in capsys.readouterr().err


def test_leaderboard_runs_one_law_with_options(tmp_path):
    """--shield-option reaches the law in every cell (the cells differ from the defaults') and is reported."""
    from train.bench import main

    runs = {}
    for name, extra in (("default", []), ("turn", ["--shield-option", "turn=1.9635"])):
        out = tmp_path / name
        assert main(["laws", "--preset", "quick", "--rows", "antipodal8", "--shield", "robust", "--out", str(out), "--jobs", "1",
                     "--no-progress", *extra]) == 0
        runs[name] = json.loads((out / "leaderboard.json").read_text())
    assert runs["turn"]["meta"]["settings"]["shield_options"] == {"robust": {"turn": 1.9635}}
    cells = runs["turn"]["rows"]
    assert all(c["shield_options"] == {"turn": 1.9635} for c in runs["turn"]["plan"])
    assert all("shield_options" not in c for c in runs["default"]["plan"])
    for key, result in cells.items():
        assert result["violations"] == 0
        assert result["mean_correction"] != runs["default"]["rows"][key]["mean_correction"]
    markdown = (tmp_path / "turn" / "leaderboard.md").read_text()
    assert '--shield robust --shield-option turn=1.9635' in markdown
    assert "except `robust` with turn = 1.9635" in markdown


@pytest.mark.parametrize("argv, message", [
    (["--shield-option", "turn=1.9635"], "exactly one law"),
    (["--shield", "robust,none", "--shield-option", "turn=1.9635"], "exactly one law"),
    (["--shield", "robust", "--shield-option", "certificate=time"], "certificate must be one of"),
    (["--shield", "robust", "--shield-option", "selection=least-change"], "selection was removed"),
    (["--shield", "robust", "--shield-option", "turns=1"], "turns"),
])
def test_leaderboard_refuses_bad_shield_options(tmp_path, capsys, argv, message):
    from train.bench import main

    with pytest.raises(SystemExit) as exit_info:
        main(["laws", "--preset", "quick", "--out", str(tmp_path), *argv])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "--shield-option" in err and message in err


def test_every_command_offers_the_peer_laws():
    """The registry drives the choices: --shield of ca-eval, ca-train, ca-validate, ca-bench; ca-compare conditions."""
    from train import compare, evaluate, train, validate
    from train.bench import build_parser

    for law in ("cbf", "orca", "bvc"):
        assert law in train.TRAIN_LAWS
        assert f"{law}-shielded" in compare.ALL_CONDITIONS
        condition = compare.ALL_CONDITIONS[f"{law}-shielded"]
        assert (condition.train_law, condition.eval_law) == (law, law)
        assert validate.build_parser().parse_args(["--shield", law]).shield == [law]
        assert build_parser().parse_args(["shield", "--shield", law]).shield == [law]
        assert evaluate.build_parser().parse_args(["--shield", law]).shield == law
    args = compare.parse_args(["--arms", "unshielded,orca-shielded"])
    assert [c.name for c in args.selected()] == ["unshielded", "orca-shielded"]
    assert compare.parse_args([]).selected() == compare.CONDITIONS  # the default comparison is unchanged


@pytest.mark.parametrize("law", ["cbf", "bvc",
                                 pytest.param("orca", marks=pytest.mark.skipif(not HAVE_PYRVO, reason="pyrvo"))])
def test_shield_wrapper_and_sb3_adapter_take_the_peer_laws(law):
    import numpy as np

    from ca_env import EnvConfig, SwarmEnv
    from ca_env.sb3 import SwarmVecEnv
    from shield import Shield, ShieldWrapper

    env = ShieldWrapper(SwarmEnv(EnvConfig(scenario="antipodal", n_agents=4, max_steps=20)), law=law)
    env.reset(seed=0)
    _, _, _, _, infos = env.step({agent: np.zeros(2) for agent in env.agents})
    assert set(infos["quad_0"]) >= {"shield_active", "shield_threats", "shield_correction"}
    config = EnvConfig(scenario="antipodal", n_agents=4, max_steps=20)
    vec = SwarmVecEnv(config, n_envs=2, shield=Shield.for_config(law, config))
    vec.reset()
    vec.step_async(np.zeros((8, 2)))
    vec.step_wait()
