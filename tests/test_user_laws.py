"""A law written outside the package (tests/user_law_example/brake_law.py) runs through every path ours do:
filter_accelerations, Shield, ShieldWrapper, ca-eval and the leaderboard, by its ``module:function`` spec and
by name after ``register_law``; and the plug-in API refuses what is not a law."""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import ca_env
import shield
from agents import Pursuer
from ca_env import EnvConfig
from shield import LAWS, LawSpec, Shield, ShieldWrapper, filter_accelerations, register_law, unregister_law
from shield.filter import CERTIFIED_STARTS, LAW_N_AGENTS, LAW_OPTIONS, PEER_LAWS

EXAMPLE = Path(__file__).parent / "user_law_example"
ROOT = Path(__file__).resolve().parents[1]
SPECS = ("brake_law:brake_law", "brake_law:BRAKE")  # a plain function, a LawSpec


@pytest.fixture(autouse=True)
def example_on_path(monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLE))


@pytest.fixture
def brake():
    """The example law registered as "brake" for one test (removed after, so LAWS stays the built-ins)."""
    import brake_law

    register_law("brake", brake_law.BRAKE)
    yield "brake"
    unregister_law("brake")


def head_on(gap: float):
    """Two vehicles at 1 m/s towards each other, ``gap`` m apart, each pushing on at 1 m/s^2."""
    positions = np.array([[0.0, 0.0], [gap, 0.0]])
    velocities = np.array([[1.0, 0.0], [-1.0, 0.0]])
    nominal = np.array([[1.0, 0.0], [-1.0, 0.0]])
    return positions, velocities, nominal


# --- filter_accelerations ---------------------------------------------------------------------

@pytest.mark.parametrize("law", [*SPECS, "brake"])
def test_a_user_law_filters_a_batch(law, request):
    if law == "brake":
        request.getfixturevalue("brake")
    near = filter_accelerations(*head_on(3.0), d_min=2.0, a_max=2.0, dt=0.1, law=law)
    np.testing.assert_allclose(near.accelerations, [[-2.0, 0.0], [2.0, 0.0]])  # braking at a_max (v / dt = 10 > a_max)
    assert near.active.tolist() == [True, True] and near.threats.tolist() == [1, 1]
    far = filter_accelerations(*head_on(30.0), d_min=2.0, a_max=2.0, dt=0.1, law=law)
    np.testing.assert_allclose(far.accelerations, far.nominal)
    assert not far.active.any()
    # An option: a radius beyond the gap brakes.
    wide = filter_accelerations(*head_on(30.0), d_min=2.0, a_max=2.0, dt=0.1, law=law, radius=50.0)
    assert wide.active.all()


def test_braking_is_capped_by_a_max_and_by_stopping():
    positions, velocities, nominal = head_on(3.0)
    result = filter_accelerations(positions, 0.05 * velocities, nominal, d_min=2.0, a_max=2.0, dt=0.1,
                                  law="brake_law:brake_law")
    np.testing.assert_allclose(result.accelerations, [[-0.5, 0.0], [0.5, 0.0]])  # speed / dt < a_max


def test_options_are_checked_by_the_spec_and_by_the_default_rule():
    with pytest.raises(ValueError, match=r"option radius must be a number in \(0, 100\] m"):
        filter_accelerations(*head_on(3.0), d_min=2.0, a_max=2.0, dt=0.1, law="brake_law:BRAKE", radius=-1.0)
    filter_accelerations(*head_on(3.0), d_min=2.0, a_max=2.0, dt=0.1, law="brake_law:brake_law", radius=500.0)
    with pytest.raises(ValueError, match="option radius"):  # the default rule: a number default takes a finite number
        filter_accelerations(*head_on(3.0), d_min=2.0, a_max=2.0, dt=0.1, law="brake_law:brake_law", radius="x")
    for law in SPECS:
        with pytest.raises(ValueError, match="unexpected keyword option.*radius"):
            filter_accelerations(*head_on(3.0), d_min=2.0, a_max=2.0, dt=0.1, law=law, raduis=1.0)


def test_the_default_spec_of_a_function():
    import brake_law

    spec = shield.default_spec(brake_law.brake_law)
    assert set(spec.options) == {"radius"}
    assert spec.n_agents is None and spec.certified_start is None and spec.view_law is None and not spec.peer
    assert spec.options["radius"].accepts(1.5) and not spec.options["radius"].accepts(float("nan"))


def test_a_user_laws_output_is_checked():
    with pytest.raises(ValueError, match="bad_output_law.*non-finite"):
        filter_accelerations(*head_on(3.0), d_min=2.0, a_max=2.0, dt=0.1, law="brake_law:bad_output_law")


# --- the plug-in API refuses what is not a law ---------------------------------------------------

@pytest.mark.parametrize("law, message", [
    ("no_such_module_xyz:law", "cannot import module 'no_such_module_xyz'"),
    ("brake_law:nothing_here", "has no attribute 'nothing_here'"),
    ("brake_law:NOT_A_LAW", "must be callable"),
    ("brake_law:not_a_signature", "must take"),
    ("brake_law:BAD_SPEC", "must take"),
    ("brake_law:", "expected 'module:function'"),
    ("magic", "unknown shield law 'magic'"),
])
def test_bad_laws_are_refused_everywhere(law, message):
    with pytest.raises(ValueError, match=message):
        filter_accelerations(*head_on(3.0), d_min=2.0, a_max=2.0, dt=0.1, law=law)
    with pytest.raises(ValueError, match=message):
        Shield(law, 2.0, 0.1)
    with pytest.raises(ValueError, match=message):
        Shield.for_config(law, EnvConfig())
    if law != "magic":
        with pytest.raises(ValueError, match="spec_or_function.*" + message):
            register_law("fine-name", law)
    assert "fine-name" not in LAWS


def test_register_law_refuses_bad_names_and_clashes(brake):
    import brake_law

    for name in ("robust", "none", "orca"):
        with pytest.raises(ValueError, match=f"register_law: name '{name}' is a built-in law"):
            register_law(name, brake_law.brake_law)
    for name in ("a:b", "a,b", "", "with space", 3):
        with pytest.raises(ValueError, match="register_law: name"):
            register_law(name, brake_law.brake_law)
    with pytest.raises(ValueError, match="already registered"):
        register_law(brake, brake_law.brake_law)
    assert register_law(brake, brake_law.brake_law, replace=True).law_function is brake_law.brake_law
    with pytest.raises(ValueError, match="spec_or_function"):
        register_law("other", 3)
    with pytest.raises(ValueError, match="built-in"):
        unregister_law("robust")


def test_the_registry_views_follow_the_specs(brake):
    assert list(LAWS)[-1] == brake and LAWS[brake].options["radius"].accepts(1.0)
    assert brake in LAW_OPTIONS and brake not in LAW_N_AGENTS and brake not in CERTIFIED_STARTS
    assert brake not in PEER_LAWS and PEER_LAWS == ("cbf", "orca", "bvc")
    register_law("brake-peer", LawSpec("brake_law:brake_law", peer=True, n_agents=2))
    try:
        assert PEER_LAWS == ("cbf", "orca", "bvc", "brake-peer") and LAW_N_AGENTS["brake-peer"] == 2
        with pytest.raises(ValueError, match="N = 2 only"):
            filter_accelerations(np.zeros((3, 2)) + np.arange(3)[:, None] * 10, np.zeros((3, 2)), np.zeros((3, 2)),
                                 d_min=2.0, a_max=1.0, dt=0.1, law="brake-peer")
    finally:
        unregister_law("brake-peer")
    assert "brake-peer" not in LAWS and "brake-peer" not in PEER_LAWS
    with pytest.raises(TypeError):
        LAWS["x"] = LAWS["robust"]  # read-only


def test_a_law_spec_checks_its_fields():
    for fields, message in (({"function": None}, "function"), ({"function": 3}, "function"),
                            ({"function": "brake_law:brake_law", "n_agents": 0}, "n_agents"),
                            ({"function": "brake_law:brake_law", "options": {"radius": 3}}, "options"),
                            ({"function": "brake_law:brake_law", "peer": 1}, "peer"),
                            ({"function": "brake_law:brake_law", "requires": ("pyrvo",)}, "requires"),
                            ({"function": "brake_law:brake_law", "view_check": "m:f"}, "view_law")):
        with pytest.raises(ValueError, match=message):
            LawSpec(**fields)


# --- Shield, ShieldWrapper ----------------------------------------------------------------------

@pytest.mark.parametrize("law", [*SPECS, "brake"])
def test_a_user_law_flies_in_the_shield_wrapper(law, request):
    if law == "brake":
        request.getfixturevalue("brake")
    env = ShieldWrapper(ca_env.parallel_env(scenario="antipodal", n_agents=4, max_steps=60), law, radius=8.0)
    assert env.shield.law == law and env.shield.options == {"radius": 8.0}
    _, infos = env.reset(seed=0)
    assert all("certified_start" not in info for info in infos.values())  # the law states no condition (docs/infos.md)
    policy = Pursuer()  # aims every vehicle at its neighbour: the law must brake
    observations, active = env.reset(seed=0)[0], 0
    while env.agents:
        observations, _, _, _, infos = env.step(policy.act(observations))
        active += sum(info["shield_active"] for info in infos.values())
        for info in infos.values():
            np.testing.assert_allclose(info["acceleration"], info["shield_applied"], atol=1e-12)
    assert active > 0


def test_a_user_laws_shield_pickles_for_worker_processes():
    made = Shield.for_config("brake_law:BRAKE", EnvConfig(), radius=3.0)
    again = pickle.loads(pickle.dumps(made))
    assert again.law == "brake_law:BRAKE" and again.spec.options["radius"].accepts(3.0)
    args = head_on(2.5)
    np.testing.assert_array_equal(again(*args, np.ones(2)).accelerations, made(*args, np.ones(2)).accelerations)


# --- the commands -------------------------------------------------------------------------------

def test_ca_eval_runs_a_law_given_as_module_function(tmp_path):
    out = tmp_path / "summary.json"
    environment = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(EXAMPLE)])}
    done = subprocess.run([sys.executable, "-m", "train.evaluate", "--scenario", "antipodal", "--n-agents", "4",
                           "--episodes", "1", "--max-steps", "100", "--shield", "brake_law:BRAKE", "--shield-option",
                           "radius=8", "--json", str(out), "--no-progress"],
                          capture_output=True, text=True, env=environment, cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "shield=brake_law:BRAKE" in done.stdout
    summary = json.loads(out.read_text())
    assert summary["shield"] == {"law": "brake_law:BRAKE", "options": {"radius": 8}}
    assert summary["metrics"]["intervention_rate"] > 0 and summary["metrics"]["certified_start"] is None
    bad = subprocess.run([sys.executable, "-m", "train.evaluate", "--shield", "brake_law:nothing_here"],
                         capture_output=True, text=True, env=environment, cwd=tmp_path, timeout=300)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    errors = [line for line in bad.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1 and "--shield" in errors[0] and "nothing_here" in errors[0]


def test_ca_eval_runs_a_registered_law_by_name(brake, tmp_path):
    from train import evaluate

    out = tmp_path / "summary.json"
    assert evaluate.main(["--scenario", "antipodal", "--n-agents", "4", "--episodes", "1", "--max-steps", "100",
                          "--shield", brake, "--shield-option", "radius=8", "--json", str(out), "--no-progress"]) == 0
    summary = json.loads(out.read_text())
    assert summary["shield"]["law"] == brake and summary["metrics"]["intervention_rate"] > 0


def test_every_commands_shield_flag_takes_a_user_law(brake, capsys):
    from train import bench, cli, envelope, evaluate, train, validate

    for law in (*SPECS, brake):
        assert evaluate.parse_args(["--shield", law]).shield == law
        assert train.parse_args(["--shield", law]).shield == law
        assert validate.build_parser().parse_args(["--shield", f"robust,{law}"]).shield == ["robust", law]
        assert bench.build_parser().parse_args(["laws", "--shield", law]).shield == [law]
        assert bench.build_parser().parse_args(["shield", "--shield", law]).shield == [law]
        parser = cli.build_parser(envelope.EnvelopeArgs, prog="ca-envelope")
        assert parser.parse_args(["--shield", law]).laws == [law]
    for argv in (["laws", "--shield", "robust,brake_law:nothing_here"], ["laws", "--shield", "no_such_module_xyz:f"]):
        with pytest.raises(SystemExit) as error:
            bench.main(argv)
        assert error.value.code == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err
        assert len([line for line in err.splitlines() if "error:" in line and "--shield" in line]) == 1


@pytest.mark.parametrize("by", ["spec", "name"])
def test_the_leaderboard_runs_a_user_law(by, tmp_path, request):
    from train.bench import main

    law = "brake_law:BRAKE" if by == "spec" else request.getfixturevalue("brake")
    code = main(["laws", "--preset", "quick", "--rows", "antipodal8", "--shield", f"{law},none", "--out", str(tmp_path),
                 "--jobs", "1", "--no-progress"])
    assert code == 0
    data = json.loads((tmp_path / "leaderboard.json").read_text())
    mine = {key: r for key, r in data["rows"].items() if key.split("|")[0] == law}
    assert mine and all(r["status"] == "done" for r in mine.values())
    assert all(r["intervention_rate"] > 0 and r["certified_start"] is None for r in mine.values())
    assert [row["n_agents"] for row in data["bench"]["laws"][law]] == [8]
    assert f"| {law} |" in (tmp_path / "leaderboard.md").read_text()


def test_a_user_law_steps_the_sb3_adapter():
    from ca_env.sb3 import SwarmVecEnv

    config = EnvConfig(scenario="antipodal", n_agents=4, max_steps=60)
    vec = SwarmVecEnv(config, n_envs=2, seed=0, shield=Shield.for_config("brake_law:BRAKE", config, radius=20.0))
    vec.reset()  # the neighbours start 14.1 m apart, within the radius
    active = 0
    for _ in range(10):
        inwards = -vec.core.positions.reshape(8, 2)  # towards the circle's centre: the vehicles meet there
        _, _, _, infos = vec.step((inwards / np.linalg.norm(inwards, axis=-1, keepdims=True)).astype(np.float32))
        active += sum(bool(info["shield_active"]) for info in infos)
        assert all(np.linalg.norm(info["shield_applied"]) <= config.a_max * (1 + 1e-9) for info in infos)
    assert active > 0


# --- the built-in specs: one source, the old tables derived from it -------------------------------

def test_the_built_in_specs_and_the_tables_derived_from_them():
    from shield.registry import BUILTIN_LAWS, law_spec

    assert BUILTIN_LAWS == ("none", "two-vehicle", "many-vehicle", "robust", "cbf", "orca", "bvc",
                            "robust-separating") == tuple(LAWS)
    assert dict(LAW_N_AGENTS) == {"two-vehicle": 2}
    assert tuple(PEER_LAWS) == ("cbf", "orca", "bvc")
    from shield.filter import LAW_REQUIRES

    assert dict(LAW_REQUIRES) == {"orca": ("pyrvo", "peers")}
    assert dict(CERTIFIED_STARTS) == {"robust": "shield.robust:uncertified_pairs",
                                      "robust-separating": "shield.robust:uncertified_pairs"}
    assert LAW_OPTIONS["none"] == {} and set(LAW_OPTIONS) == set(LAWS)
    robust = law_spec("robust")
    from shield import robust as robust_module

    assert robust.law_function is robust_module.robust_law
    assert robust.resolved("view_law") is robust_module.robust_view_law
    assert robust.resolved("certified_start") is robust_module.uncertified_pairs
    assert robust.resolved("view_check") is robust_module.check_view_memory
    assert all(law_spec(law).view_law is None and law_spec(law).bind is None for law in LAWS
               if law not in ("robust", "bvc", "robust-separating", "cbf", "orca"))
    from shield import bvc as bvc_module

    assert law_spec("bvc").resolved("view_law") is bvc_module.bvc_view_law
    # bvc and cbf bind only a 3-D scene's ground plane (issue 26): nothing from any planar config.
    for law in ("bvc", "cbf"):
        assert law_spec(law).bind(EnvConfig(n_agents=3, v_max=4.0), {}) == {}
        ground = EnvConfig(n_agents=3, dim=3, scenario="random", scenario_params={"ground": True})
        assert law_spec(law).bind(ground, {}) == {"ground": 0.0}
    assert law_spec("cbf").view_law is not None and law_spec("cbf").bind is not None
    # the peers' view laws spare the others' rows and compensate nothing (the envelope runs them once, on view)
    assert not law_spec("cbf").view_compensates and not law_spec("orca").view_compensates and law_spec("orca").bind is None
    assert law_spec("bvc").view_compensates and law_spec("robust").view_compensates
    # robust binds to an EnvConfig: its v_max and, with exact states, its non-cooperative mask; named options win.
    config = EnvConfig(n_agents=3, v_max=4.0, non_cooperative=(True, False, False))
    assert Shield.for_config("robust", config).options == {"v_max": 4.0, "non_cooperative": (True, False, False)}
    assert Shield.for_config("robust", config, v_max=3.0).options["v_max"] == 3.0
    assert Shield.for_config("many-vehicle", config).options == {}


def test_import_shield_imports_no_law_and_a_spec_string_imports_only_its_module():
    code = ("import sys, shield; before = {m for m in sys.modules if m.startswith('shield.')}; "
            "shield.law_spec('robust'); shield.law_spec('brake_law:BRAKE'); "
            "print(sorted(before)); print('numba' in sys.modules, 'brake_law' in sys.modules)")
    environment = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(EXAMPLE)])}
    lines = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=environment,
                           cwd=ROOT).stdout.splitlines()
    assert lines[0] == str(sorted(["shield.filter", "shield.geometry", "shield.registry", "shield.result"]))
    assert lines[1] == "False True"  # a spec is read without importing its law; a user's spec imports its module


def test_ca_envelope_runs_a_user_law_on_each_vehicles_view(tmp_path):
    from train import envelope

    assert envelope.main(["--preset", "quick", "--n-agents", "4", "--shield", "brake_law:BRAKE", "--out", str(tmp_path),
                          "--no-progress"]) == 0
    data = json.loads((tmp_path / "envelope.json").read_text())
    cells = data["grid"] + data["loss"]
    # No view law: run once on each vehicle's received view, uncompensated, and it acts.
    assert cells and all(c["law"] == "brake_law:BRAKE" and c["compensate"] is False for c in cells)
    assert all(c["intervention_rate"] > 0 for c in cells)
    assert envelope.settings(["robust", "brake_law:BRAKE"]) == [("robust", True), ("robust", False),
                                                               ("brake_law:BRAKE", False)]
