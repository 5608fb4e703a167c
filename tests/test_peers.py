"""The peer filters ``orca`` (RVO2), ``cbf`` (safety barrier certificates) and ``bvc`` (buffered Voronoi cells), their extra and counters."""

from __future__ import annotations

import importlib.util
import math
import sys

import numpy as np
import pytest

from shield import Shield, filter_accelerations
from shield.filter import LAW_OPTIONS

D_MIN, A_MAX, DT = 2.0, 1.7, 0.05
HAVE_PYRVO = importlib.util.find_spec("pyrvo") is not None
PEERS = ["cbf", "bvc", pytest.param("orca", marks=pytest.mark.skipif(not HAVE_PYRVO, reason="pyrvo (extra peers) missing"))]


def _head_on(gap: float = 6.0):
    positions = np.array([[0.0, 0.0], [gap, 0.3]])
    velocities = np.array([[2.0, 0.0], [-2.0, 0.0]])
    nominal = np.array([[1.0, 0.0], [-1.0, 0.0]])
    return positions, velocities, nominal


@pytest.mark.parametrize("law", PEERS)
def test_head_on_pair_both_deviate(law):
    result = filter_accelerations(*_head_on(), d_min=D_MIN, a_max=A_MAX, dt=DT, law=law)
    assert result.active.all()
    assert (result.threats >= 1).all()
    assert np.all(np.linalg.norm(result.accelerations, axis=-1) <= A_MAX * (1 + 1e-9))
    assert not np.allclose(result.accelerations, result.nominal)


@pytest.mark.parametrize("law", PEERS)
def test_far_apart_nominal_untouched(law):
    positions = np.array([[0.0, 0.0], [200.0, 0.0], [0.0, 300.0]])
    velocities = np.array([[2.0, 0.0], [-2.0, 0.0], [0.0, 1.0]])
    nominal = np.array([[1.7, 0.0], [-1.0, 0.5], [3.0, 4.0]])  # the last one is projected onto the disk
    result = filter_accelerations(positions, velocities, nominal, d_min=D_MIN, a_max=A_MAX, dt=DT, law=law)
    np.testing.assert_array_equal(result.accelerations, result.nominal)
    np.testing.assert_allclose(result.nominal[2], [1.02, 1.36])
    assert not result.active.any() and not result.threats.any()
    assert all(not np.any(v) for v in result.counters.values())


@pytest.mark.parametrize("law", PEERS)
def test_deterministic_and_batch_axes(law):
    rng = np.random.default_rng(3)
    positions = rng.uniform(-8, 8, (2, 3, 5, 2))
    velocities = rng.uniform(-2, 2, (2, 3, 5, 2))
    nominal = rng.uniform(-2, 2, (2, 3, 5, 2))
    a_max = rng.uniform(1.0, 2.0, (2, 3, 5))
    batch = filter_accelerations(positions, velocities, nominal, d_min=D_MIN, a_max=a_max, dt=DT, law=law)
    again = filter_accelerations(positions, velocities, nominal, d_min=D_MIN, a_max=a_max, dt=DT, law=law)
    np.testing.assert_array_equal(batch.accelerations, again.accelerations)
    assert batch.accelerations.shape == (2, 3, 5, 2) and batch.active.shape == (2, 3, 5)
    assert batch.threats.shape == (2, 3, 5)
    assert all(np.shape(v) == (2, 3, 5) for v in batch.counters.values())
    for b in range(2):
        for c in range(3):
            one = filter_accelerations(positions[b, c], velocities[b, c], nominal[b, c], d_min=D_MIN, a_max=a_max[b, c],
                                       dt=DT, law=law)
            np.testing.assert_array_equal(one.accelerations, batch.accelerations[b, c])
            np.testing.assert_array_equal(one.active, batch.active[b, c])


def test_barrier_against_hand_computation():
    from shield.cbf import barrier, barrier_constraint

    dp, dv = np.array([-3.0, -4.0]), np.array([1.0, 0.5])  # p_i - p_j, v_i - v_j: closing
    a, d_s, gamma = 1.7, 2.1, 0.7
    # d = 5, dp . dv = -5, |dv|^2 = 1.25; h = sqrt(4 * 1.7 * 2.9) - 1
    h = math.sqrt(4 * 1.7 * 2.9) - 1.0
    assert barrier(dp, dv, a, d_s) == pytest.approx(h)
    b_hand = gamma * h**3 * 5.0 + 1.25 - 1.0 + 3.4 * (-5.0) / math.sqrt(2 * 3.4 * 2.9)
    b, h2 = barrier_constraint(dp, dv, a, d_s, gamma)
    assert h2 == pytest.approx(h) and b == pytest.approx(b_hand)
    # dh/dt = -gamma h^3 exactly when -dp . da = b: check by finite differences of h along the motion.
    da = -dp / 25.0 * b  # -dp . da = b
    eps = 1e-6
    h_next = barrier(dp + dv * eps + 0.5 * da * eps**2, dv + da * eps, a, d_s)
    assert (h_next - h) / eps == pytest.approx(-gamma * h**3, rel=1e-4)


def test_inside_safety_distance_closing_is_infeasible_and_brakes():
    positions = np.array([[0.0, 0.0], [2.05, 0.0]])  # inside D_s = 2.1, outside d_min
    velocities = np.array([[0.5, 0.0], [0.0, 0.0]])
    nominal = np.array([[1.0, 0.0], [0.0, 0.0]])
    result = filter_accelerations(positions, velocities, nominal, d_min=D_MIN, a_max=A_MAX, dt=DT, law="cbf")
    assert result.counters["cbf_infeasible"].tolist() == [1, 1]
    np.testing.assert_allclose(result.accelerations[0], [-A_MAX, 0.0])  # full braking


def test_exact_qp_matches_osqp_on_random_small_qps():
    pytest.importorskip("osqp")
    from shield.cbf import _solve_osqp, solve_small_qp

    rng = np.random.default_rng(0)
    count, m = 300, 6
    G = rng.normal(size=(count, m, 2))
    h = rng.normal(0.3, 1.0, size=(count, m))
    x0 = rng.normal(0.0, 2.0, size=(count, 2))
    exact, found = solve_small_qp(G, h, x0)
    reference, ok = _solve_osqp(G, h, x0)
    assert found.sum() > 50 and (~found).sum() > 10  # both cases drawn
    both = found & ok
    np.testing.assert_allclose(exact[both], reference[both], atol=1e-5)
    # OSQP never finds a point where the exact solver says infeasible; the exact solver may
    # find one where OSQP stops at its iteration limit (rare), and its point is feasible.
    assert not np.any(ok & ~found) and (found & ~ok).sum() <= 3
    assert np.all(np.einsum("kmi,ki->km", G, exact)[found] <= h[found] + 1e-7)


def test_cbf_with_osqp_solver_matches_exact():
    pytest.importorskip("osqp")
    positions, velocities, nominal = _head_on(4.0)
    exact = filter_accelerations(positions, velocities, nominal, d_min=D_MIN, a_max=A_MAX, dt=DT, law="cbf")
    other = filter_accelerations(positions, velocities, nominal, d_min=D_MIN, a_max=A_MAX, dt=DT, law="cbf",
                                 solver="osqp")
    np.testing.assert_allclose(other.accelerations, exact.accelerations, atol=1e-5)


def test_declared_solver_choices():
    from shield.cbf import SOLVERS

    assert LAW_OPTIONS["cbf"]["solver"].choices == SOLVERS


def test_missing_pyrvo_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrvo", None)  # `import pyrvo` now raises ImportError
    with pytest.raises(ImportError, match=r'quadswarm-shield\[peers\]'):
        filter_accelerations(*_head_on(), d_min=D_MIN, a_max=A_MAX, dt=DT, law="orca")
    with pytest.raises(ImportError, match=r'quadswarm-shield\[peers\]'):
        Shield("orca", D_MIN, DT)  # at construction, not at the first step


def test_missing_osqp_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "osqp", None)
    with pytest.raises(ImportError, match=r'quadswarm-shield\[peers\]'):
        filter_accelerations(*_head_on(4.0), d_min=D_MIN, a_max=A_MAX, dt=DT, law="cbf", solver="osqp")
    filter_accelerations(*_head_on(4.0), d_min=D_MIN, a_max=A_MAX, dt=DT, law="cbf")  # the exact solver needs none


def _episodes(law, scenario, n, seeds, max_steps, **params):
    from agents import make_policy
    from ca_env.config import EnvConfig
    from train.rollout import rollout

    config = EnvConfig(scenario=scenario, n_agents=n, dt=DT, max_steps=max_steps, start_check="off",
                       scenario_params=params)
    return rollout(config, make_policy("goal", config, seed=0), seeds, law=law)


def test_orca_safe_on_antipodal_8():
    pytest.importorskip("pyrvo")
    result = _episodes("orca", "antipodal", 8, range(4), 600, jitter=0.5, angle_offset=None)
    assert result.metrics["violations"] == 0
    assert result.metrics["min_separation"] >= D_MIN


def test_cbf_safe_on_two_vehicle_crossings():
    result = _episodes("cbf", "crossing", 2, range(2), 1200)
    assert result.metrics["violations"] == 0
    assert result.metrics["goals_reached"] == 1.0
    assert result.metrics["intervention_rate"] > 0


@pytest.mark.parametrize("law", PEERS)
def test_counters_reach_the_episode_metrics(law):
    """The counters a rollout reports are the per-step counters of the law, summed per episode."""
    from agents import make_policy
    from ca_env.config import EnvConfig
    from ca_env.core import SwarmCore
    from ca_env.episode import shielded_step
    from train.rollout import rollout

    config = EnvConfig(scenario="antipodal", n_agents=4, dt=DT, max_steps=100, start_check="off",
                       terminate_on_all_goals=False)
    # Two fast head-on pairs, one per copy at a different gap: the laws hit their limits.
    start = {"positions": np.array([[[0.0, 0.0], [7.0, 0.1], [0.0, 30.0], [30.0, 30.0]],
                                    [[0.0, 0.0], [5.0, 0.1], [0.0, 30.0], [30.0, 30.0]]]),
             "velocities": np.array([[[4.0, 0.0], [-4.0, 0.0], [0.0, 0.0], [0.0, 0.0]]] * 2),
             "goals": np.array([[[40.0, 0.0], [-40.0, 0.0], [0.0, 30.0], [30.0, 30.0]]] * 2)}
    policy = make_policy("goal", config, seed=0)
    result = rollout(config, policy, [0, 1], law=law, reset_options=start)
    shield = Shield.for_config(law, config)
    core = SwarmCore(config, batch_size=2)
    core.reset(seeds=[0, 1], options=start)
    totals: dict[str, np.ndarray] = {}
    for _ in range(config.max_steps):
        transition = shielded_step(core, policy.act_array(core.observe()), shield)
        for name, values in transition.counters.items():
            totals[name] = totals.get(name, 0) + values.sum(axis=-1)
    assert set(result.metrics["counters"]) == set(totals)
    for name, values in totals.items():
        assert result.metrics["counters"][name] == int(values.sum())
        assert [e["counters"][name] for e in result.episodes] == values.tolist()
    assert sum(result.metrics["counters"].values()) > 0  # the fast head-on pairs drive the law to its limits


def test_laws_without_counters_keep_their_outputs():
    result = _episodes("robust", "antipodal", 8, [0], 50)
    assert "counters" not in result.metrics and "counters" not in result.episodes[0]


@pytest.mark.parametrize("law", PEERS)
@pytest.mark.parametrize("corner", range(8))
def test_peer_laws_at_the_corners_of_the_bounds(law, corner):
    """The model's magnitude bounds keep the peers' arithmetic finite too (as test_fuzz does for our laws)."""
    import warnings

    from ca_env.config import A_MAX_RANGE, DT_RANGE, NOMINAL_LIMIT, POSITION_LIMIT, VELOCITY_LIMIT

    rng = np.random.default_rng(corner)
    scale_p = [POSITION_LIMIT, 1.0][corner % 2]
    a_max = [A_MAX_RANGE[0], A_MAX_RANGE[1]][(corner // 2) % 2]
    dt = [DT_RANGE[0], DT_RANGE[1]][(corner // 4) % 2]
    positions = np.clip(rng.uniform(-1, 1, (4, 2)) * scale_p, -POSITION_LIMIT, POSITION_LIMIT)
    velocities = np.sign(rng.uniform(-1, 1, (4, 2))) * VELOCITY_LIMIT
    nominal = np.sign(rng.uniform(-1, 1, (4, 2))) * NOMINAL_LIMIT
    for d_min in (1e6, 1e-9, 2.0):
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            result = filter_accelerations(positions, velocities, nominal, d_min=d_min, a_max=a_max, dt=dt, law=law)
        assert np.isfinite(result.accelerations).all()
        assert np.all(np.linalg.norm(result.accelerations, axis=-1) <= a_max * (1 + 1e-9))
