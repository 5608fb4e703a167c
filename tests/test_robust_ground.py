"""The robust law keeps a ground plane in space (issue 26, item 2; docs/robust-law.md, "The ground plane"): the
ground is never crossed on the ground scene, counted from the actual positions, under a nominal that seeks goals
and one that dives; both engines bit for bit; recovery of a vehicle moving down at speed; the start condition and
the claim's condition; bad input fails closed."""

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

from agents import GoalSeeker
from ca_env import EnvConfig, SwarmCore
from ca_env.dynamics import integrate
from shield import Shield
from shield.robust import below_ground, compensated_claim, robust_law, robust_view_law, stopping_length
from shield.testing import robust_on_both_engines

D_MIN, A_MAX, DT = 2.0, 1.7, 0.05
UP = np.array([0.0, 0.0, A_MAX])


def _both(positions, velocities, nominal, **options):
    """The law under both engines, which must agree bit for bit; the numpy engine's result."""
    return robust_on_both_engines(positions, velocities, nominal, d_min=D_MIN, a_max=A_MAX, dt=DT, **options)


def _ground_script():
    """docs/ground/ground.py, the measurement of docs/three-d.md, as a module."""
    path = Path(__file__).resolve().parents[1] / "docs" / "ground" / "ground.py"
    spec = importlib.util.spec_from_file_location("ground_script", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


GROUND = _ground_script()
Diver = GROUND.Diver  # a Pursuer pushed down: the nominal that would fly a swarm into the ground


def _ground_config(n, steps, scenario_params=None):
    return EnvConfig(scenario="random", n_agents=n, dt=DT, dim=3, scenario_params=scenario_params or {"ground": True},
                     max_steps=steps, start_check="off")


def _fly(config, seeds, policy, law="robust", steps=None, **options):
    """Episodes of ``seeds`` side by side; the lowest altitude and the smallest pair distance over the actual
    positions at every sample, and the shield's outputs."""
    core = SwarmCore(config)
    core.reset(seeds=list(seeds))
    shield = Shield.for_config(law, config, **options) if law != "none" else None
    lowest, closest, outputs = float(core.positions[..., 2].min()), math.inf, []
    upper = np.triu_indices(config.n_agents, 1)
    for _ in range(config.max_steps if steps is None else steps):
        nominal = core.commanded_accelerations(policy.act_array(core.observe()))
        if shield is None:
            applied = nominal
        else:
            result = shield(core.positions, core.velocities, nominal, core.a_max)
            outputs.append(result)
            applied = result.accelerations
        core.step(applied)
        lowest = min(lowest, float(core.positions[..., 2].min()))
        distance = np.linalg.norm(core.positions[:, :, None] - core.positions[:, None], axis=-1)[:, upper[0], upper[1]]
        closest = min(closest, float(distance.min()))
    return lowest, closest, outputs


# --- hand values ---------------------------------------------------------------------------------


def test_the_ground_scene_binds_the_plane():
    config = _ground_config(8, 10)
    assert Shield.for_config("robust", config).options["ground"] == 0.0
    assert Shield.for_config("robust", config, ground=None).options["ground"] is None  # the caller's option wins
    assert "ground" not in Shield.for_config("robust", EnvConfig(scenario="random", n_agents=8, dim=3)).options


def test_below_ground_hand_values():
    length = float(stopping_length(1.0, A_MAX, DT))  # 1 / 3.4 + 1.7 * 0.05^2 / 8
    positions = [[0.0, 0.0, 0.0], [5.0, 0.0, -0.1], [10.0, 0.0, 1.0], [15.0, 0.0, length], [20.0, 0.0, 1.0]]
    velocities = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, -4.0], [0.0, 0.0, -1.0], [3.0, 0.0, -0.01]]
    assert below_ground(positions, velocities, ground=0.0, a_max=A_MAX, dt=DT).tolist() == [
        False, True, True, False, False]
    # 1 cm higher, the vehicle whose stopping segment just reached z = 0 is below it.
    assert below_ground(positions, velocities, ground=0.01, a_max=A_MAX, dt=DT).tolist() == [
        True, True, True, True, False]


#: Both certificates keep the ground (docs/robust-law.md, "The ground plane"; the timed one since 2026-12-24).
CERTIFICATES = pytest.mark.parametrize("certificate", ["stopping", "timed"])


@CERTIFICATES
def test_a_dive_that_braking_still_stops_above_the_ground_is_overridden(certificate):
    # 0.7 m up, falling at 1.5 m/s: braking stops 0.7 - l(1.5) = 0.04 m above the ground, but one more step of full
    # downward authority would take the new stopping segment below it. The nominal fails; the law's choice keeps
    # the vehicle's new stopping segment above the ground. Alone, it has no threat.
    position, velocity = np.array([[0.0, 0.0, 0.7]]), np.array([[0.0, 0.0, -1.5]])
    assert not below_ground(position, velocity, ground=0.0, a_max=A_MAX, dt=DT)[0]
    dive = np.array([[0.0, 0.0, -A_MAX]])
    new_p, new_v = integrate(position, velocity, dive, DT)
    assert below_ground(new_p, new_v, ground=0.0, a_max=A_MAX, dt=DT)[0]
    result = _both(position, velocity, dive, ground=0.0, certificate=certificate)
    assert result.active.tolist() == [True] and result.threats.tolist() == [0]
    new_p, new_v = integrate(position, velocity, result.accelerations, DT)
    assert not below_ground(new_p, new_v, ground=0.0, a_max=A_MAX, dt=DT)[0]
    # Without the ground the dive passes.
    assert not _both(position, velocity, dive, certificate=certificate).active.any()


@CERTIFICATES
def test_a_vehicle_moving_down_at_speed_recovers(certificate):
    # 1 m up, falling at 4 m/s: braking cannot stop it above the ground (l(4) = 4.7 m), so it recovers: straight
    # up at full authority, whatever its nominal, until it moves up; it then climbs back above the ground and
    # stays there. A second vehicle far away is no threat to it.
    positions = np.array([[0.0, 0.0, 1.0], [40.0, 0.0, 5.0]])
    velocities = np.array([[0.0, 0.0, -4.0], [0.0, 0.0, 0.0]])
    assert below_ground(positions, velocities, ground=0.0, a_max=A_MAX, dt=DT).tolist() == [True, False]
    nominal = np.array([[0.0, 0.0, -A_MAX], [0.0, 0.0, 0.0]])
    lowest, recovered = math.inf, None
    for step in range(400):
        result = _both(positions, velocities, nominal, ground=0.0, certificate=certificate) if step < 3 else robust_law(
            positions, velocities, nominal, d_min=D_MIN, a_max=A_MAX, dt=DT, engine="compiled", ground=0.0,
            certificate=certificate)
        if recovered is None and velocities[0, 2] < 0.0:  # recovering and still falling: full authority up
            np.testing.assert_allclose(result.accelerations[0], UP, rtol=0, atol=1e-12)
        positions, velocities = integrate(positions, velocities, result.accelerations, DT)
        lowest = min(lowest, float(positions[0, 2]))
        if recovered is None and not below_ground(positions, velocities, ground=0.0, a_max=A_MAX, dt=DT).any():
            recovered = step
        if recovered is not None:
            assert positions[:, 2].min() >= 0.0  # once recovered, never below again
    assert recovered is not None and velocities[0, 2] >= 0.0
    assert lowest < 0.0  # the start was outside the condition: the fall could not be stopped above the ground
    assert lowest > 1.0 - 16.0 / (2 * A_MAX) - 0.01  # but it was stopped as soon as straight-up braking could


@CERTIFICATES
def test_a_vehicle_at_rest_on_the_ground_lifts_off(certificate):
    positions, velocities, nominal = np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3))
    for _ in range(40):
        result = _both(positions, velocities, nominal, ground=0.0, certificate=certificate)
        positions, velocities = integrate(positions, velocities, result.accelerations, DT)
        assert positions[0, 2] >= 0.0
    assert positions[0, 2] > 0.0 and not below_ground(positions, velocities, ground=0.0, a_max=A_MAX, dt=DT)[0]


# --- episodes ----------------------------------------------------------------------------------------


@CERTIFICATES
@pytest.mark.parametrize("nominal", ["goal", "diver"])
def test_the_ground_is_never_crossed_over_many_seeds(nominal, certificate):
    # 16 seeds of the ground scene (6 under the timed certificate), random 30 in a box 1 m tall on the plane z = 0
    # (its floor 1 m up), 20 s each; counted from the actual positions at every sample. Without the ground the same
    # law, evading its neighbours, takes GoalSeekers below the plane; the diver flies into it unshielded.
    config = _ground_config(30, 400, scenario_params={"ground": True, "height": 1.0})
    policy = GoalSeeker.for_config(config) if nominal == "goal" else Diver()
    seeds = range(16 if certificate == "stopping" else 6)
    lowest, closest, outputs = _fly(config, seeds, policy, engine="compiled", certificate=certificate)
    assert lowest >= 0.0 and closest >= D_MIN
    assert sum(int(result.active.sum()) for result in outputs) > 100
    unguarded = _fly(config, seeds, policy, engine="compiled", ground=None, certificate=certificate) \
        if nominal == "goal" else _fly(config, seeds, policy, law="none")
    assert unguarded[0] < 0.0


@CERTIFICATES
def test_the_engines_are_identical_on_the_ground(certificate):
    config = _ground_config(12, 120)
    runs = [_fly(config, (0, 1), Diver(), engine=engine, certificate=certificate) for engine in ("numpy", "compiled")]
    overrides = 0
    for one, two in zip(runs[0][2], runs[1][2]):
        for field in ("accelerations", "active", "engaged", "threats"):
            assert np.array_equal(getattr(one, field), getattr(two, field)), field
        overrides += int(one.active.sum())
    assert overrides > 0 and runs[0][0] >= 0.0


@CERTIFICATES
def test_received_views_keep_the_ground_in_both_engines(certificate):
    rng = np.random.default_rng(4)
    b, n = 2, 5
    truth = rng.uniform(-6.0, 6.0, (b, n, 3))
    truth[..., 2] = rng.uniform(0.3, 2.0, (b, n))
    speed = rng.normal(0.0, 1.0, (b, n, 3))
    speed[..., 2] = -np.abs(speed[..., 2]) - 0.5
    views = np.broadcast_to(truth[:, None], (b, n, n, 3)) + rng.uniform(-0.05, 0.05, (b, n, n, 3))
    view_v = np.broadcast_to(speed[:, None], (b, n, n, 3)).copy()
    diagonal = np.arange(n)
    views = views.copy()
    views[:, diagonal, diagonal] = truth
    ages = np.full((b, n, n), 0.1)
    ages[:, diagonal, diagonal] = 0.0
    dive = np.tile([0.0, 0.0, -A_MAX], (b, n, 1))
    results = [robust_view_law(views, view_v, ages, dive, d_min=D_MIN, a_max=A_MAX, dt=DT, position_noise=0.05,
                               velocity_noise=0.05, engine=engine, ground=0.0, certificate=certificate)
               for engine in ("numpy", "compiled")]
    for field in ("accelerations", "active", "engaged", "threats"):
        assert np.array_equal(getattr(results[0], field), getattr(results[1], field)), field
    new_p, new_v = integrate(truth, speed, results[0].accelerations, DT)
    assert results[0].active.any()
    assert not below_ground(new_p, new_v, ground=0.0, a_max=A_MAX, dt=DT)[
        ~below_ground(truth, speed, ground=0.0, a_max=A_MAX, dt=DT)].any()


# --- the claim and bad input ----------------------------------------------------------------------------


def test_the_claims_ground_condition():
    config = _ground_config(8, 10)
    assert compensated_claim(config) is None
    assert "keeps no ground plane" in compensated_claim(config, ground=None)
    assert "below it" in compensated_claim(config, ground=-1.0)
    assert compensated_claim(config, ground=0.5) is None
    free = EnvConfig(scenario="random", n_agents=8, dim=3)
    assert compensated_claim(free) is None and compensated_claim(free, ground=0.0) is None
    assert "needs dim 3" in compensated_claim(EnvConfig(scenario="random", n_agents=8), ground=0.0)
    with pytest.raises(ValueError, match="compensated_claim: ground"):
        compensated_claim(config, ground="floor")
    with pytest.raises(ValueError, match="compensated_claim: ground"):
        compensated_claim(config, ground=float("nan"))


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), 2e5, "0", True, [0.0]])
def test_a_bad_ground_fails_closed(bad):
    p, v, a = np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3))
    p[1, 0] = 5.0
    for engine in ("numpy", "compiled"):
        with pytest.raises(ValueError, match="ground"):
            robust_law(p, v, a, d_min=D_MIN, a_max=A_MAX, dt=DT, engine=engine, ground=bad)
    with pytest.raises(ValueError, match="below_ground: ground"):
        below_ground(p, v, ground=bad, a_max=A_MAX, dt=DT)


def test_the_ground_needs_space():
    with pytest.raises(ValueError, match="ground is a plane z = ground and needs dim = 3, got dim = 2"):
        robust_law(np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2)), d_min=D_MIN, a_max=A_MAX, dt=DT, ground=0.0)
    with pytest.raises(ValueError, match="ground"):
        Shield("robust", D_MIN, DT, {"ground": float("nan")})
    with pytest.raises(ValueError, match=r"below_ground: positions must have shape \(\.\.\., N, 3\)"):
        below_ground(np.zeros((2, 2)), np.zeros((2, 2)), ground=0.0, a_max=A_MAX, dt=DT)
    with pytest.raises(ValueError, match="below_ground: ground must be an altitude"):
        below_ground(np.zeros((2, 3)), np.zeros((2, 3)), ground=None, a_max=A_MAX, dt=DT)


def test_the_ground_script_counts_from_the_actual_positions():
    cells = GROUND.cells(GROUND.GroundArgs())
    assert [(c.law, c.dt, c.tags["case"], c.nominal, c.max_steps) for c in cells[:3]] == [
        ("robust", 0.01, "goal", "goal", 12000), ("robust", 0.01, "pursuer", "pursuer", 12000),
        ("robust", 0.01, "diver", "pursuer", 12000)]
    assert len(cells) == 18 and all(c.env["scenario_params"] == {"ground": True} and c.dim == 3 for c in cells)
    # The committed rows (docs/three-d.md, "The ground plane") are the cells of their runs, in order, with the
    # run's commit and command.
    for name, laws, dts, commit in (("ground_robust", ["robust"], [0.01, 0.05, 0.1], "6ffcf28"),
                                    ("ground_bvc_005", ["bvc"], [0.05], "4a17cd1"),
                                    ("ground_bvc_01", ["bvc"], [0.1], "4a17cd1")):
        committed = json.loads((Path(GROUND.__file__).parent / f"{name}.json").read_text())
        assert [(r["law"], r["dt"], r["nominal"], r["steps"]) for r in committed["rows"]] == [
            (c.law, c.dt, c.tags["case"], c.max_steps) for c in GROUND.cells(GROUND.GroundArgs(laws=laws, dts=dts))]
        assert committed["provenance"]["commit"].startswith(commit) and "docs/ground/ground.py" in \
            committed["provenance"]["command"]
        assert all(r["ground_violations"] == 0 and r["lowest"] >= 0.0 for r in committed["rows"])  # bvc since 4a17cd1
        if laws == ["robust"]:
            assert all(r["violations"] == 0 for r in committed["rows"])
    short = cells[-1].but(n_agents=20, max_steps=60, dt=0.05)  # bvc under the diver
    assert (short.law, short.tags["case"]) == ("bvc", "diver")
    unshielded = GROUND.run_cell(short.but(law="none", law_options={}))
    assert unshielded["ground_violations"] > 0 and unshielded["lowest"] < 0.0
    robust = GROUND.run_cell(short.but(law="robust", law_options={"engine": "compiled"}))
    assert robust["ground_violations"] == 0 and robust["lowest"] >= 0.0 and robust["violations"] == 0


def test_ca_eval_claim_of_the_robust_law_takes_its_ground():
    """ca-eval's safety claim passes the robust law's ground option on to condition 9."""
    from train.evaluate import EvalArgs, safety_claim

    args = EvalArgs(shield="robust", shield_options={"ground": -1.0}, config=_ground_config(8, 10))
    assert "below it" in safety_claim(args)
    args.shield_options = {}
    assert safety_claim(args) is None  # Shield.for_config's plane z = 0
