"""The peer law ``bvc`` (buffered Voronoi cells, shield/bvc.py) and the link presets it is flown under.

Hand values for the cell, the projection and the sidestep; the output bound; the one-step cell
constraint; the view law against the law on exact states; episodes with GoalSeeker under
``ShieldWrapper(env, "bvc")`` and ``rollout``, exact and under the presets; the presets from
EnvConfig and from a command.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import ca_env
from agents import GoalSeeker, make_policy
from ca_env import EnvConfig
from ca_env.comms import CONDITION_PRESETS, checked_conditions, parse_conditions, perfect_view
from shield import Shield, ShieldWrapper, filter_accelerations
from shield.bvc import FIRMWARE_SIDESTEP, buffered_cells, bvc_law, bvc_view_law, cell_velocities
from shield.registry import LAWS, PEER_LAWS
from train.rollout import rollout

D_MIN, A_MAX, DT = 2.0, 1.7, 0.05
R = 0.5 * D_MIN + 0.01  # the buffer with the default margin
ROOT = Path(__file__).resolve().parents[1]


# --- hand values --------------------------------------------------------------------------------

def test_cell_faces_by_hand():
    normals, bounds = buffered_cells(np.array([[0.0, 0.0]]), np.array([[[4.0, 0.0], [0.0, -6.0]]]), R)
    np.testing.assert_allclose(normals[0], [[1.0, 0.0], [0.0, -1.0]])
    np.testing.assert_allclose(bounds[0], [2.0 - R, 3.0 - R])


def test_head_on_projected_velocity_stays_in_the_buffered_half_plane():
    positions = np.array([[0.0, 0.0], [4.0, 0.0]])
    velocities = np.array([[1.0, 0.0], [-1.0, 0.0]])
    nominal = np.array([[1.7, 0.0], [-1.7, 0.0]])
    # By hand: v_pref = 1 + 1.7 * 0.05 = 1.085 m/s, pseudo-goal 1.085 m beyond the face at
    # 4 / 2 - 1.01 = 0.99 m; the wall is 0.99 m away, beyond the sidestep threshold (0.833 m), so
    # the goal is projected to 0.99 m: v_cmd = 0.99 m/s, a = (0.99 - 1) / 0.05 = -0.2 m/s^2.
    normals, bounds = buffered_cells(positions, positions[::-1, None, :], R)
    velocity, moved, inside, sidestepped = cell_velocities(
        normals, bounds, velocities + nominal * DT, horizon=1.0, sidestep_distance=FIRMWARE_SIDESTEP * 0.5 * D_MIN,
        max_speed=math.inf)
    np.testing.assert_allclose(velocity, [[0.99, 0.0], [-0.99, 0.0]], atol=1e-12)
    assert moved.all() and inside.all() and not sidestepped.any()
    assert np.all(np.einsum("mkc,mc->mk", normals, velocity * 1.0) <= bounds + 1e-12)  # the horizon's goal is in the cell
    result = bvc_law(positions, velocities, nominal, d_min=D_MIN, a_max=A_MAX, dt=DT)
    np.testing.assert_allclose(result.accelerations, [[-0.2, 0.0], [0.2, 0.0]], atol=1e-9)
    assert result.active.all() and (result.threats == 1).all()


def test_sidestep_to_the_right_by_hand():
    # Neighbour 3 m ahead: face at 1.5 - 1.01 = 0.49 m, within the threshold 0.833 m, so the
    # pseudo-goal (0.55, 0) moves right by (1 - 0.49 / 0.8333)^2 * (0, -0.55), then onto x <= 0.49.
    threshold = FIRMWARE_SIDESTEP * 0.5 * D_MIN
    normals, bounds = buffered_cells(np.array([[0.0, 0.0]]), np.array([[[3.0, 0.0]]]), R)
    velocity, moved, inside, sidestepped = cell_velocities(normals, bounds, np.array([[0.55, 0.0]]), horizon=1.0,
                                                           sidestep_distance=threshold, max_speed=math.inf)
    amount = (1.0 - 0.49 / threshold) ** 2
    np.testing.assert_allclose(velocity, [[0.49, -0.55 * amount]], atol=1e-12)
    assert sidestepped.all() and velocity[0, 1] < 0.0  # heading +x, the right is -y
    # Both vehicles of a head-on pair step to their own right: opposite sides in the world.
    positions = np.array([[0.0, 0.0], [3.0, 0.0]])
    result = bvc_law(positions, np.array([[0.5, 0.0], [-0.5, 0.0]]), np.array([[1.0, 0.0], [-1.0, 0.0]]),
                     d_min=D_MIN, a_max=A_MAX, dt=DT)
    assert result.accelerations[0, 1] < 0.0 < result.accelerations[1, 1]
    assert result.counters["bvc_sidestep"].tolist() == [1, 1]
    no_step = bvc_law(positions, np.array([[0.5, 0.0], [-0.5, 0.0]]), np.array([[1.0, 0.0], [-1.0, 0.0]]),
                      d_min=D_MIN, a_max=A_MAX, dt=DT, sidestep=0.0)
    assert np.all(no_step.accelerations[:, 1] == 0.0)


def test_one_vehicle_alone_keeps_its_nominal():
    nominal = np.array([[1.0, -0.5]])
    result = bvc_law(np.zeros((1, 2)), np.array([[3.0, 1.0]]), nominal, d_min=D_MIN, a_max=A_MAX, dt=DT)
    np.testing.assert_array_equal(result.accelerations, nominal)
    assert not result.active.any() and not result.threats.any()
    over = bvc_law(np.zeros((1, 2)), np.zeros((1, 2)), np.array([[3.0, 4.0]]), d_min=D_MIN, a_max=A_MAX, dt=DT)
    np.testing.assert_allclose(over.accelerations, [[1.02, 1.36]])  # projected onto |a| <= a_max, nothing else


def test_outside_its_cell_the_vehicle_heads_for_it():
    # 1.5 m apart (inside d_min): the cell's face is at 0.75 - 1.01 < 0, the vehicle is outside it.
    result = bvc_law(np.array([[0.0, 0.0], [1.5, 0.0]]), np.zeros((2, 2)), np.array([[1.0, 0.0], [-1.0, 0.0]]),
                     d_min=D_MIN, a_max=A_MAX, dt=DT)
    assert result.counters["bvc_outside"].tolist() == [1, 1]
    assert result.accelerations[0, 0] < 0.0 < result.accelerations[1, 0]  # apart, against their nominals


# --- bounds and the one-step constraint ---------------------------------------------------------

def test_output_bound_and_finite_on_random_batches():
    rng = np.random.default_rng(5)
    positions = rng.uniform(-6, 6, (40, 7, 2))
    velocities = rng.uniform(-3, 3, (40, 7, 2))
    nominal = rng.uniform(-4, 4, (40, 7, 2))
    a_max = rng.uniform(0.5, 2.5, (40, 7))
    result = filter_accelerations(positions, velocities, nominal, d_min=D_MIN, a_max=a_max, dt=DT, law="bvc")
    assert np.isfinite(result.accelerations).all()
    assert np.all(np.linalg.norm(result.accelerations, axis=-1) <= a_max * (1 + 1e-9))
    assert result.active.any() and (~result.active).any()


def test_one_step_constraint_keeps_each_vehicle_in_its_cell():
    """Wherever the vehicle began inside its cell and did not brake, its next position is inside that cell."""
    rng = np.random.default_rng(11)
    n = 6
    positions = rng.uniform(-7, 7, (60, n, 2))
    velocities = rng.uniform(-2.5, 2.5, (60, n, 2))
    nominal = rng.uniform(-3, 3, (60, n, 2))
    result = bvc_law(positions, velocities, nominal, d_min=D_MIN, a_max=A_MAX, dt=DT, max_neighbors=n - 1)
    moved = velocities * DT + 0.5 * DT * DT * result.accelerations
    checked = 0
    for b in range(60):
        for i in range(n):
            if result.counters["bvc_outside"][b, i] or result.counters["bvc_infeasible"][b, i]:
                continue
            others = np.delete(positions[b], i, axis=0)
            normals, bounds = buffered_cells(positions[b, i][None], others[None], R)
            assert np.all(normals[0] @ moved[b, i] <= bounds[0] + 1e-7)
            checked += 1
    assert checked > 200


def test_stopping_constraint_by_hand():
    # A neighbour 8.62 m ahead: face at b = 4.31 - 1.01 = 3.3 m. Closing at 3.2 m/s with nominal +1 m/s^2, the
    # pseudo-goal 3.25 m is inside the cell (nominal kept by the projection), but the stopping bound
    # u . (v + a dt) <= sqrt(2 a_max b'), b' = 3.3 - 0.16 - a_max dt^2 - 0.08, caps a at (sqrt(2 a_max b') - 3.2) / dt.
    positions, velocities = np.array([[0.0, 0.0], [8.62, 0.0]]), np.array([[3.2, 0.0], [0.0, 0.0]])
    nominal = np.array([[1.0, 0.0], [0.0, 0.0]])
    result = bvc_law(positions, velocities, nominal, d_min=D_MIN, a_max=A_MAX, dt=DT, sidestep=0.0)
    room = 3.3 - 3.2 * DT - A_MAX * DT * DT - 0.5 * 3.2 * DT
    bound = (math.sqrt(2 * A_MAX * room) - 3.2) / DT
    assert 0.0 < bound < 1.0
    np.testing.assert_allclose(result.accelerations[0], [bound, 0.0], atol=1e-9)
    assert result.active[0] and not result.counters["bvc_infeasible"].any()


# --- received views -----------------------------------------------------------------------------

def test_view_law_on_a_perfect_view_is_the_law():
    rng = np.random.default_rng(2)
    positions = rng.uniform(-6, 6, (3, 5, 2))
    velocities = rng.uniform(-2, 2, (3, 5, 2))
    nominal = rng.uniform(-2, 2, (3, 5, 2))
    a_max = np.full((3, 5), A_MAX)
    exact = bvc_law(positions, velocities, nominal, d_min=D_MIN, a_max=a_max, dt=DT)
    view = perfect_view(positions, velocities)
    seen = Shield("bvc", D_MIN, DT).filter_view(view, nominal, a_max)
    np.testing.assert_allclose(seen.accelerations, exact.accelerations, atol=1e-12)
    np.testing.assert_array_equal(seen.threats, exact.threats)


def test_view_buffer_covers_the_position_error_and_the_age():
    positions = np.array([[[0.0, 0.0], [4.0, 0.0]], [[0.0, 0.0], [4.0, 0.0]]])[None]  # (1, 2, 2, 2)
    velocities = np.array([[[1.0, 0.0], [-1.0, 0.0]], [[1.0, 0.0], [-1.0, 0.0]]])[None]
    nominal = np.array([[[1.7, 0.0], [-1.7, 0.0]]])
    a_max = np.full((1, 2), A_MAX)
    plain = bvc_view_law(positions, velocities, np.zeros((1, 2, 2)), nominal, d_min=D_MIN, a_max=a_max, dt=DT,
                         position_noise=0.0, compensate=False)
    noisy = bvc_view_law(positions, velocities, np.zeros((1, 2, 2)), nominal, d_min=D_MIN, a_max=a_max, dt=DT,
                         position_noise=0.1, compensate=False)
    same = bvc_law(positions[0, 0], velocities[0, 0], nominal[0], d_min=D_MIN, a_max=A_MAX, dt=DT, position_error=0.1)
    np.testing.assert_allclose(noisy.accelerations[0], same.accelerations, atol=1e-12)
    # v_cmd = 0.99 - 0.1 = 0.89 m/s: a = (0.89 - 1) / 0.05 = -2.2, beyond a_max: -1.7.
    assert noisy.accelerations[0, 0, 0] == pytest.approx(-A_MAX)
    assert plain.accelerations[0, 0, 0] == pytest.approx(-0.2)
    ages = np.array([[[0.0, 0.2], [0.2, 0.0]]])
    aged = bvc_view_law(positions, velocities, ages, nominal * 0.0, d_min=D_MIN, a_max=a_max, dt=DT,
                        position_noise=0.0, compensate=True)
    # The face moves in by |v_j| age + a_max age^2 / 2 = 0.2 + 0.034 m: 0.99 - 0.234 = 0.756 m.
    normals, bounds = buffered_cells(np.zeros((1, 2)), np.array([[[4.0, 0.0]]]), R + 0.2 + 0.5 * A_MAX * 0.04)
    assert bounds[0, 0] == pytest.approx(0.756)
    assert aged.active.all()


# --- the spec -----------------------------------------------------------------------------------

def test_spec_is_a_peer_with_checked_options():
    assert "bvc" in PEER_LAWS and LAWS["bvc"].peer and LAWS["bvc"].view_law is not None
    for option, bad in (("horizon", 0.0), ("margin", -1.0), ("sidestep", -0.1), ("max_neighbors", 0),
                        ("max_speed", 0.0), ("position_error", float("nan")), ("turn", 1.0)):
        with pytest.raises(ValueError, match=option):
            Shield("bvc", D_MIN, DT, {option: bad})
    with pytest.raises(ValueError, match="horizon"):
        bvc_law(np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2)), d_min=D_MIN, a_max=A_MAX, dt=DT, horizon=-1.0)


# --- episodes -----------------------------------------------------------------------------------

def _episodes(scenario, n, seeds, max_steps, conditions=None, **params):
    config = EnvConfig(scenario=scenario, n_agents=n, dt=DT, max_steps=max_steps, start_check="off",
                       scenario_params=params, **(conditions or {}))
    return rollout(config, make_policy("goal", config, seed=0), seeds, law="bvc")


def test_antipodal_8_through_the_wrapper():
    """GoalSeeker under ShieldWrapper(env, "bvc") on jittered antipodal-8: violations counted from the
    env's own per-step cost (actual positions). Measured: 0 violations, min separation 2.06 m, all goals."""
    config = EnvConfig(scenario="antipodal", n_agents=8, dt=DT, max_steps=1200, start_check="off",
                       scenario_params={"jitter": 0.5, "angle_offset": None})
    policy = GoalSeeker.for_config(config)
    env = ShieldWrapper(ca_env.parallel_env(config), "bvc")
    observations, infos = env.reset(seed=0)
    agents = list(env.unwrapped.possible_agents)
    cost, closest = 0.0, math.inf
    while env.agents:
        actions = policy.act_array(np.stack([observations[a] for a in agents]))
        observations, _, _, _, infos = env.step({a: actions[k] for k, a in enumerate(agents)})
        cost += sum(infos[a]["cost"] for a in infos)
        closest = min(closest, min(infos[a]["min_separation"] for a in infos))
    metrics = env.unwrapped.last_episode
    assert cost == 0.0 and metrics["violations"] == 0 and closest >= D_MIN
    assert metrics["goals_reached"] == 1.0


def test_crossing_pursuers_stay_apart():
    """Two vehicles crossing at 90 degrees, each accelerating at the other (Pursuer) to about 4 m/s: the
    stopping constraint keeps them apart (without it, measured: 13 violations, min 0.09 m). Measured: min 2.06 m."""
    config = EnvConfig(scenario="crossing", n_agents=2, dt=DT, max_steps=600, start_check="off")
    result = rollout(config, make_policy("pursuer", config, seed=0), [0], law="bvc")
    assert result.metrics["violations"] == 0 and result.metrics["min_separation"] >= D_MIN
    assert result.metrics["intervention_rate"] > 0


def test_antipodal_8_exact_symmetry_is_safe():
    """The exactly symmetric antipodal-8 start: 0 violations. Measured: the eight jam at the centre
    (each at a vertex of its cell, where the right-hand sidestep has no room), 0 goals, 8
    deadlocked: the deadlock the paper and the firmware's sidestep do not resolve."""
    result = _episodes("antipodal", 8, [0], 1200)
    assert result.metrics["violations"] == 0
    assert result.metrics["min_separation"] >= D_MIN


def test_random_8_three_seeds():
    """Measured: 0 violations, min separation 2.18 m, all goals, timely goals 0.79 (unshielded: 1.00)."""
    result = _episodes("random", 8, [0, 1, 2], 1200)
    m = result.metrics
    assert m["violations"] == 0 and m["min_separation"] >= D_MIN
    assert m["goals_reached"] == 1.0
    assert 0.6 <= m["timely_goals"] <= m["goals_reached"]
    assert m["counters"]["bvc_infeasible"] == 0


@pytest.mark.parametrize("preset", ["starmac", "crazyswarm"])
def test_random_8_on_received_views(preset):
    """On each vehicle's received view. Measured: 0 violations (min 2.51 m starmac, 2.33 m
    crazyswarm), all goals."""
    result = _episodes("random", 8, [0, 1, 2], 1200, CONDITION_PRESETS[preset])
    m = result.metrics
    assert m["violations"] == 0 and m["min_separation"] >= D_MIN
    assert m["goals_reached"] == 1.0


def test_antipodal_8_starmac_received_views():
    """Under starmac the link's noise breaks the symmetry. Measured: 0 violations, min 2.29 m, all goals."""
    result = _episodes("antipodal", 8, [0], 1200, CONDITION_PRESETS["starmac"])
    assert result.metrics["violations"] == 0 and result.metrics["min_separation"] >= D_MIN
    assert result.metrics["goals_reached"] == 1.0


# --- the presets --------------------------------------------------------------------------------

def test_presets_figures():
    assert CONDITION_PRESETS["starmac"] == {"broadcast_period": 0.1, "latency": 0.05, "packet_loss": 0.1,
                                            "position_noise": 0.1, "velocity_noise": 0.1}
    assert CONDITION_PRESETS["crazyswarm"] == {"broadcast_period": 0.01, "latency": 0.026, "packet_loss": 0.01,
                                               "position_noise": 0.02, "velocity_noise": 0.05}
    for name, fields in CONDITION_PRESETS.items():
        assert checked_conditions(name) == fields and parse_conditions(f" {name} ") == fields
        config = EnvConfig(scenario="random", n_agents=4, **fields)
        assert config.has_conditions
        assert all(getattr(config, key) == value for key, value in fields.items())
    with pytest.raises(ValueError, match="crazyswarm"):
        checked_conditions("crazyflie")  # the message lists the presets


def test_help_lists_every_preset():
    from train.cli import conditions_arg

    text = conditions_arg().metadata["help"]
    for name in CONDITION_PRESETS:
        assert name in text
    assert "100 Hz broadcasts, 26 ms latency, 1 percent loss, 0.02 m and 0.05 m/s errors" in text


@pytest.mark.parametrize("preset", sorted(CONDITION_PRESETS))
def test_preset_from_a_command(preset, tmp_path):
    out = tmp_path / "eval.json"
    done = subprocess.run([sys.executable, "-m", "train.evaluate", "--conditions", preset, "--shield", "bvc",
                           "--scenario", "random", "--n-agents", "4", "--max-steps", "30", "--episodes", "1",
                           "--json", str(out)], capture_output=True, text=True, timeout=300, cwd=ROOT,
                          env={**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])})
    assert done.returncode == 0, done.stderr[-2000:]
    assert "timely goals" in done.stdout
    import json

    summary = json.loads(out.read_text())
    text = json.dumps(summary)
    assert str(CONDITION_PRESETS[preset]["latency"]) in text
