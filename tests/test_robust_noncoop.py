"""The robust law against non-cooperative vehicles on known courses (docs/robust-law.md, "Non-cooperative vehicles")."""
import numpy as np
import pytest

import ca_env
from ca_env.config import EnvConfig
from shield import Shield, ShieldWrapper
from shield.robust import certified_start, compensated_claim, course_gaps, robust_law, robust_view_law, stopping_length
from shield.testing import coasting_starts
from train.rollout import rollout
from tests.nominals import Coasting

STARMAC = dict(broadcast_period=0.1, latency=0.05, packet_loss=0.1, position_noise=0.1, velocity_noise=0.1)
LAW = dict(d_min=2.0, a_max=1.0, dt=0.1)


def _pair(x, intruder):
    """Vehicle 0 at (x, 0) flying +x at 2 m/s (nominal: coast); vehicle 1 crossing its path upwards at
    2 m/s from (10, -4.2), or at rest on it at (10, 0)."""
    other = ([10.0, -4.2], [0.0, 2.0]) if intruder == "crossing" else ([10.0, 0.0], [0.0, 0.0])
    return np.array([[x, 0.0], other[0]]), np.array([[2.0, 0.0], other[1]]), np.zeros((2, 2))


def _distance_to_point(a, b, q):
    """Distance from point q to segment [a, b] (by hand: the clamped projection)."""
    t = np.clip(np.dot(q - a, b - a) / max(np.dot(b - a, b - a), 1e-300), 0.0, 1.0)
    return float(np.linalg.norm(a + t * (b - a) - q))


@pytest.mark.parametrize("intruder", ["crossing", "static"])
def test_cooperative_vehicle_takes_the_whole_avoidance_hand_computed(intruder):
    # d_min 2, a_max 1, dt 0.1: the stopping length from 2 m/s is l = 4 / 2 + min(0.01 / 8, 0.1) = 2.00125.
    # The intruder's ray is the line x = 10 from y = -4.2 up (crossing), or the point (10, 0) (static):
    # coasting from x keeps vehicle 0's next stopping segment [x + 0.2, x + 0.2 + l] on y = 0, at
    # 10 - (x + 2.20125) from both. x = 5.6: 2.19875 >= 2, the nominal passes; x = 5.8: 1.99875 < 2, it fails.
    l = stopping_length(np.float64(2.0), 1.0, 0.1)
    assert l == pytest.approx(2.00125)
    mask = (False, True)
    assert not robust_law(*_pair(5.6, intruder), non_cooperative=mask, **LAW).active[0]
    result = robust_law(*_pair(5.8, intruder), non_cooperative=mask, **LAW)
    assert result.active[0]
    np.testing.assert_array_equal(result.accelerations[1], [0.0, 0.0])  # the intruder's output: its nominal
    # The chosen input, integrated by hand: its new stopping segment keeps d_min from the ray.
    a = result.accelerations[0]
    p = np.array([5.8, 0.0]) + np.array([2.0, 0.0]) * 0.1 + 0.5 * a * 0.01
    v = np.array([2.0, 0.0]) + a * 0.1
    speed = np.linalg.norm(v)
    end = p + v / speed * stopping_length(speed, 1.0, 0.1)
    if intruder == "crossing":
        assert max(p[0], end[0]) <= 8.0 + 1e-9  # the whole segment left of x = 8: >= 2 m from x = 10
    else:
        assert _distance_to_point(p, end, np.array([10.0, 0.0])) >= 2.0
    if intruder == "crossing":
        # Treated as cooperative (today's law) the intruder is no threat yet: its corridor
        # [(10, -4.2), (10, -2.0)] is sqrt(2^2 + 2^2) = 2.83 m from vehicle 0's [5.8, 8.0], above
        # d_min + rho_0 + rho_1 = 2 + 2 (0.2 + 0.01625) = 2.43, so vehicle 0 keeps coasting into its path.
        assert not robust_law(*_pair(5.8, intruder), **LAW).active[0]


def test_course_gaps_hand_values():
    positions = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 5.0]])
    velocities = np.array([[0.0, 0.0], [-1.0, 0.0], [1.0, 0.0]])
    gaps = course_gaps(positions, velocities, [False, True, True], a_max=1.0, dt=0.1)
    assert gaps[0, 1] == pytest.approx(0.0)  # vehicle 1's ray runs through vehicle 0
    assert gaps[0, 2] == pytest.approx(5.0)  # vehicle 2's ray y = 5, x >= 0
    # Two coasters: relative position (-10, 5), relative velocity (2, 0): closest approach 5 m.
    assert gaps[1, 2] == pytest.approx(5.0) and gaps[2, 1] == pytest.approx(5.0)
    # All cooperative: the default start condition, exactly.
    np.testing.assert_array_equal(certified_start(positions, velocities, d_min=2.0, a_max=1.0, dt=0.1,
                                                  non_cooperative=[False] * 3),
                                  certified_start(positions, velocities, d_min=2.0, a_max=1.0, dt=0.1))


def test_default_is_bit_for_bit_and_bad_masks_are_refused():
    rng = np.random.default_rng(0)
    positions, velocities, nominal = rng.uniform(-8, 8, (3, 6, 2)), rng.uniform(-2, 2, (3, 6, 2)), rng.uniform(-1, 1, (3, 6, 2))
    base = robust_law(positions, velocities, nominal, **LAW)
    for mask in (None, [False] * 6, np.zeros((3, 6), dtype=bool)):
        other = robust_law(positions, velocities, nominal, non_cooperative=mask, **LAW)
        np.testing.assert_array_equal(other.accelerations, base.accelerations)
        np.testing.assert_array_equal(other.active, base.active)
    with pytest.raises(ValueError, match="non_cooperative"):
        robust_law(positions, velocities, nominal, non_cooperative=[True] * 5, **LAW)
    with pytest.raises(ValueError, match="separate"):
        robust_law(positions, velocities, nominal, non_cooperative=[True] + [False] * 5, separate=True, **LAW)
    with pytest.raises(ValueError, match="exact states"):
        robust_view_law(np.zeros((1, 2, 2, 2)), np.zeros((1, 2, 2, 2)), np.zeros((1, 2, 2)), np.zeros((1, 2, 2)),
                        non_cooperative=(True, False), **LAW)


def test_for_config_passes_the_mask_with_exact_states_only():
    config = EnvConfig(n_agents=4, non_cooperative=(False, True, False, False))
    assert Shield.for_config("robust", config).options["non_cooperative"] == (False, True, False, False)
    assert "non_cooperative" not in Shield.for_config("robust", EnvConfig(n_agents=4)).options
    assert "non_cooperative" not in Shield.for_config("robust", EnvConfig(n_agents=4, non_cooperative=1, **STARMAC)).options
    assert Shield.for_config("robust", config, non_cooperative=None).options["non_cooperative"] is None
    wrapped = ShieldWrapper(ca_env.parallel_env(scenario="antipodal", n_agents=4, non_cooperative=1))
    assert wrapped.shield.options["non_cooperative"] == (True, False, False, False)


def test_claim_names_what_it_needs():
    config = EnvConfig(non_cooperative=1)
    assert "constant velocity" in compensated_claim(config)
    assert compensated_claim(config, coasting=True) is None
    assert "as cooperative" in compensated_claim(config, coasting=True, treats_non_cooperative=False)
    assert "exact states" in compensated_claim(EnvConfig(non_cooperative=1, **STARMAC), coasting=True)
    assert compensated_claim(EnvConfig(), coasting=False) is None


@pytest.mark.parametrize("scenario, k, moving", [("random", 1, True), ("random", 2, True), ("antipodal", 1, True),
                                                 ("antipodal", 2, True), ("random", 2, False)])
def test_safe_against_coasting_vehicles_from_certified_starts(scenario, k, moving):
    config = EnvConfig(scenario=scenario, n_agents=8, max_steps=600, start_check="off", non_cooperative=k)
    assert compensated_claim(config, coasting=True) is None
    seeds = list(range(20))
    reset = coasting_starts(config, seeds, np.random.default_rng(k), moving)
    safe = rollout(config, Coasting(config), seeds, law="robust", reset_options=reset)
    assert safe.metrics["certified_start"]
    assert safe.metrics["violations"] == 0 and safe.metrics["min_separation"] >= config.d_min


def test_treating_coasting_vehicles_as_cooperative_is_not_safe():
    violations = 0
    for scenario, k in (("random", 1), ("antipodal", 1)):
        config = EnvConfig(scenario=scenario, n_agents=8, max_steps=600, start_check="off", non_cooperative=k)
        seeds = list(range(20))
        reset = coasting_starts(config, seeds, np.random.default_rng(k))
        naive = rollout(config, Coasting(config), seeds, law="robust", reset_options=reset,
                        shield_options={"non_cooperative": None})
        violations += naive.metrics["violations"]
    assert violations > 0
