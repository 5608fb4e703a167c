"""The vehicle model of ca_env.dynamics (paper eq. (2)), checked against hand and closed-form values."""

import math

import numpy as np
import pytest

import ca_env
from ca_env.config import EnvConfig
from ca_env.core import SwarmCore
from ca_env.dynamics import (
    braking_acceleration,
    integrate,
    nearest_neighbors,
    pairwise_displacements,
    pairwise_distances,
    project_to_disk,
    separation_summary,
)

# --- integration ------------------------------------------------------------------------------


def test_integration_matches_closed_form_over_many_steps():
    rng = np.random.default_rng(0)
    p0 = rng.uniform(-50, 50, size=(3, 5, 2))
    v0 = rng.uniform(-4, 4, size=(3, 5, 2))
    a = rng.uniform(-1.7, 1.7, size=(3, 5, 2))
    dt, steps = 0.05, 400
    p, v = p0.copy(), v0.copy()
    for k in range(1, steps + 1):
        p, v = integrate(p, v, a, dt)
        if k % 50 == 0:
            t = k * dt
            np.testing.assert_allclose(p, p0 + v0 * t + 0.5 * a * t * t, rtol=0, atol=1e-10)
            np.testing.assert_allclose(v, v0 + a * t, rtol=0, atol=1e-12)


def test_integration_one_step_by_hand():
    p, v = integrate(np.array([[1.0, 2.0]]), np.array([[3.0, -1.0]]), np.array([[2.0, 4.0]]), 0.5)
    # p + v dt + a dt^2 / 2 = (1 + 1.5 + 0.25, 2 - 0.5 + 0.5); v + a dt = (4, 1)
    np.testing.assert_array_equal(p, [[2.75, 2.0]])
    np.testing.assert_array_equal(v, [[4.0, 1.0]])


def test_core_step_is_the_exact_double_integrator():
    config = EnvConfig(scenario="random", n_agents=3, dt=0.1, max_steps=1000, terminate_on_all_goals=False)
    core = SwarmCore(config)
    p0 = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    v0 = np.array([[1.0, 0.0], [0.0, -1.0], [0.5, 0.5]])
    core.reset(seeds=[0], options={"positions": p0, "velocities": v0, "goals": p0 + 100})
    a = np.array([[0.3, -0.2], [-1.0, 0.5], [0.0, 1.2]])  # all inside |a| <= 1.7
    for _ in range(200):
        core.step(a[None])
    t = 200 * 0.1
    np.testing.assert_allclose(core.positions[0], p0 + v0 * t + 0.5 * a * t * t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(core.velocities[0], v0 + a * t, rtol=0, atol=1e-12)


# --- projection onto the acceleration disk ----------------------------------------------------


def test_projection_bounds_norm_and_keeps_direction():
    rng = np.random.default_rng(1)
    vectors = rng.normal(scale=3.0, size=(500, 2))
    radius = rng.uniform(0.5, 2.5, size=500)
    projected = project_to_disk(vectors, radius)
    norms = np.linalg.norm(projected, axis=-1)
    assert np.all(norms <= radius * (1 + 1e-12))
    # direction preserved: parallel (zero cross product) and same sense (positive dot)
    cross = vectors[:, 0] * projected[:, 1] - vectors[:, 1] * projected[:, 0]
    np.testing.assert_allclose(cross, 0.0, atol=1e-12)
    assert np.all(np.sum(vectors * projected, axis=-1) > 0)
    outside = np.linalg.norm(vectors, axis=-1) > radius
    assert outside.any() and (~outside).any()
    np.testing.assert_allclose(norms[outside], radius[outside], rtol=1e-12)
    np.testing.assert_array_equal(projected[~outside], vectors[~outside])  # inside: unchanged


def test_projection_of_zero_is_zero():
    np.testing.assert_array_equal(project_to_disk(np.zeros((2, 2)), 1.0), np.zeros((2, 2)))


def test_projection_by_hand():
    np.testing.assert_allclose(project_to_disk(np.array([3.0, 4.0]), 2.5), [1.5, 2.0], rtol=1e-15)
    np.testing.assert_array_equal(project_to_disk(np.array([0.3, 0.4]), 2.5), [0.3, 0.4])


def test_diagonal_action_gives_a_max_exactly_per_vehicle():
    """(1, 1) lies in the action box but outside the unit disk: |a| = a_max (l2 disk, not a box)."""
    a_max = (1.0, 2.0, 3.0)
    core = SwarmCore(EnvConfig(scenario="random", n_agents=3, a_max=a_max))
    actions = np.array([[[1.0, 1.0], [1.0, 1.0], [0.25, 0.0]]])
    commanded = core.commanded_accelerations(actions)[0]
    h = 1.0 / math.sqrt(2.0)
    np.testing.assert_allclose(commanded[0], [h, h], rtol=1e-15)
    np.testing.assert_allclose(commanded[1], [2 * h, 2 * h], rtol=1e-15)
    np.testing.assert_array_equal(commanded[2], [0.75, 0.0])  # inside: a_max * action
    np.testing.assert_allclose(np.linalg.norm(commanded[:2], axis=-1), [1.0, 2.0], rtol=1e-15)


def test_env_applies_heterogeneous_bounds():
    env = ca_env.parallel_env(scenario="random", n_agents=3, a_max=[0.5, 1.0, 2.0])
    env.reset(seed=0)
    _, _, _, _, infos = env.step({"quad_0": [1.0, 1.0], "quad_1": [5.0, 0.0], "quad_2": [0.0, -0.5]})
    np.testing.assert_allclose(np.linalg.norm(infos["quad_0"]["acceleration"]), 0.5, rtol=1e-15)
    np.testing.assert_allclose(infos["quad_1"]["acceleration"], [1.0, 0.0], rtol=1e-15)  # outside the box: radial
    np.testing.assert_allclose(infos["quad_2"]["acceleration"], [0.0, -1.0], rtol=1e-15)


def test_core_step_projects_raw_accelerations():
    core = SwarmCore(EnvConfig(scenario="random", n_agents=2, a_max=(1.0, 2.0)))
    core.reset(seeds=[0])
    output = core.step(np.array([[[10.0, 0.0], [0.0, 1.0]]]))
    np.testing.assert_allclose(output.accelerations[0], [[1.0, 0.0], [0.0, 1.0]], rtol=1e-15)


# --- pairwise quantities and the safety summary ------------------------------------------------


def test_pairwise_conventions():
    x = np.array([[0.0, 0.0], [3.0, 4.0], [-1.0, 0.0]])
    delta = pairwise_displacements(x)
    np.testing.assert_array_equal(delta[0, 1], [3.0, 4.0])  # x_j - x_i
    np.testing.assert_array_equal(delta[1, 0], [-3.0, -4.0])
    d = pairwise_distances(x)
    assert np.all(np.isinf(np.diag(d)))
    np.testing.assert_allclose(d[0, 1], 5.0)
    np.testing.assert_allclose(d, d.T)
    np.testing.assert_allclose(d[1, 2], math.hypot(4.0, 4.0))


def test_separation_summary_three_vehicles_by_hand():
    positions = np.array(
        [
            [[0.0, 0.0], [1.5, 0.0], [0.0, 5.0]],  # 0-1 violate at 1.5 m
            [[0.0, 0.0], [2.0, 0.0], [0.0, 3.0]],  # exactly d_min is not a violation
        ]
    )
    min_separation, cost, pairs = separation_summary(pairwise_distances(positions), 2.0)
    np.testing.assert_allclose(min_separation[0], [1.5, 1.5, 5.0])
    np.testing.assert_allclose(min_separation[1], [2.0, 2.0, 3.0])
    np.testing.assert_array_equal(cost, [[1.0, 1.0, 0.0], [0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(pairs, [1, 0])


def test_separation_summary_counts_every_violating_pair_once():
    positions = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [30.0, 0.0]])  # 3 close pairs
    min_separation, cost, pairs = separation_summary(pairwise_distances(positions), 2.0)
    assert pairs == 3
    np.testing.assert_array_equal(cost, [1.0, 1.0, 1.0, 0.0])
    np.testing.assert_allclose(min_separation[3], 29.0)  # to (1, 0)


def test_separation_summary_single_vehicle():
    min_separation, cost, pairs = separation_summary(pairwise_distances(np.zeros((1, 2))), 2.0)
    assert np.isinf(min_separation[0]) and cost[0] == 0.0 and pairs == 0


def test_nearest_neighbors_sorted_and_stable():
    x = np.array([[0.0, 0.0], [5.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, 3.0]])
    idx = nearest_neighbors(pairwise_distances(x), 4)
    # from vehicle 0: 2 and 3 both at 1 m (tie broken by index), then 4 at 3 m, then 1
    np.testing.assert_array_equal(idx[0], [2, 3, 4, 1])
    assert 0 not in idx[0]


# --- braking ----------------------------------------------------------------------------------


def test_braking_by_hand():
    a = braking_acceleration(np.array([[1.0, 0.0], [0.05, 0.0], [0.0, 0.0]]), 1.7, 0.05)
    np.testing.assert_allclose(a[0], [-1.7, 0.0])  # full deceleration
    np.testing.assert_allclose(a[1], [-1.0, 0.0])  # just enough to stop in this step
    np.testing.assert_array_equal(a[2], [0.0, 0.0])


def test_braking_stops_without_reversing():
    rng = np.random.default_rng(2)
    v0 = rng.normal(scale=3.0, size=(20, 2))
    a_max = rng.uniform(0.5, 3.0, size=20)
    dt = 0.05
    p, v = np.zeros_like(v0), v0.copy()
    speeds = [np.linalg.norm(v, axis=-1)]
    for _ in range(int(np.max(np.linalg.norm(v0, axis=-1) / a_max) / dt) + 2):
        a = braking_acceleration(v, a_max, dt)
        assert np.all(np.linalg.norm(a, axis=-1) <= a_max * (1 + 1e-12))
        p, v = integrate(p, v, a, dt)
        assert np.all(np.sum(v * v0, axis=-1) >= -1e-12)  # never reverses
        speeds.append(np.linalg.norm(v, axis=-1))
    speeds = np.array(speeds)
    assert np.all(np.diff(speeds, axis=0) <= 1e-12)
    np.testing.assert_allclose(v, 0.0, atol=1e-12)
    # the stop takes ceil(|v0| / (a_max dt)) steps, not more
    stop_step = np.argmax(speeds < 1e-12, axis=0)
    np.testing.assert_array_equal(stop_step, np.ceil(np.linalg.norm(v0, axis=-1) / (a_max * dt) - 1e-9))


@pytest.mark.parametrize("v_max", [0.5, 2.0])
def test_speed_limit(v_max):
    env = ca_env.parallel_env(scenario="random", n_agents=2, v_max=v_max, max_steps=100, terminate_on_all_goals=False)
    env.reset(seed=0)
    for _ in range(60):
        env.step({a: np.array([1.0, 0.0]) for a in env.agents})
    speeds = np.linalg.norm(env.physical_state().velocities, axis=-1)
    np.testing.assert_allclose(speeds, v_max, rtol=1e-12)
