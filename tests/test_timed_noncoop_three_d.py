"""The timed certificate against non-cooperative vehicles in space (shield/robust/timed.py, "Non-cooperative vehicles",
"In D dimensions"): the D twin of the test with ``a_j = 0`` against a fine simulation of i's braking and j's coasting
and against the planar kernel, and 0 violations counted from the actual positions from certified starts (both
engines bit for bit on fuzzed 3-D states and over whole episodes: tests/test_noncoop_three_d.py, under both
certificates)."""

from __future__ import annotations

import numpy as np
import pytest

from ca_env import EnvConfig
from shield import filter_accelerations
from shield.robust import SLACK, robust_law
from shield.robust.primitives import as_complex
from shield.robust.timed import braking_steps, timed_certified, timed_probes
from shield.testing import coasting_starts
from train.rollout import rollout
from tests.nominals import Coasting
from tests.test_timed_noncoop import _brake_and_coast

D_MIN, A, DT = 2.0, 1.7, 0.05


def _rotation(rng):
    """A random rotation of space (QR of a Gaussian matrix, determinant +1)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _pairs(rng, count, a_i, dim, box=6.0):
    """``count`` random pairs near each other: i's position (in the cube of half-side ``box``, m), velocity and an
    input on its ball, j's velocity (j at the origin), ``(count, dim)`` each (m, m/s, m/s^2, m/s)."""
    position = rng.uniform(-box, box, (count, dim))
    velocity = rng.normal(0, 1.5, (count, dim))
    v_j = rng.normal(0, 1.5, (count, dim))
    drawn = rng.normal(0, 1.0, (count, dim))
    norm = np.linalg.norm(drawn, axis=-1, keepdims=True)
    u = np.where(norm > a_i, drawn / norm * a_i, drawn)
    return position, velocity, u, v_j


def _flat(position, velocity, v_j, a_i):
    """The flat state of the pairs (each i, then each one's j at the origin with no authority) and their indices."""
    count, dim = position.shape
    flat_p = np.concatenate([position, np.zeros((count, dim))])
    flat_v = np.concatenate([velocity, v_j])
    authority = np.concatenate([np.full(count, a_i), np.zeros(count)])
    return flat_p, flat_v, authority, np.arange(count), np.arange(count) + count


def test_a_certified_input_keeps_d_min_from_a_coasting_vehicle_in_simulation_in_space():
    # The planar test (tests/test_timed_noncoop.py) in 3-D: every input the D twin passes against a coasting j, flown
    # for one step and then braked, keeps d_min from j's coasting at 8 points a step (the step, then the braking
    # until i rests and j has flown 20 s more); enough of them fail, and the simulation sees what it refuses.
    rng = np.random.default_rng(3)
    d_min, dt, a_i, count = 2.0, 0.1, 1.0, 400
    position, velocity, u, v_j = _pairs(rng, count, a_i, 3, box=3.0)
    flat_p, flat_v, authority, src, dst = _flat(position, velocity, v_j, a_i)
    steps = braking_steps(np.linalg.norm(velocity, axis=-1) + a_i * dt, np.full(count, a_i), dt)
    ok = timed_certified(src, dst, u[:, None], flat_p, flat_v, authority, dt, d_min, SLACK, steps)[:, 0]
    assert 50 < ok.sum() < count - 50
    closest = np.full(count, np.inf)
    for t in np.linspace(0.0, dt, 9):
        closest = np.minimum(closest, np.linalg.norm(v_j * t - (position + velocity * t + u * (0.5 * t * t)), axis=-1))
    closest = np.minimum(closest, _brake_and_coast(
        position + velocity * dt + u * (0.5 * dt * dt), velocity + u * dt, a_i, v_j * dt, v_j, dt,
        int(np.ceil(np.linalg.norm(velocity + u * dt, axis=-1).max() / (a_i * dt))) + 200))
    assert closest[ok].min() >= d_min
    assert (closest[~ok] < d_min).sum() > 50


def test_the_d_twin_with_a_coasting_vehicle_answers_as_the_planar_kernel():
    # Pairs in the plane z = 0 of space, then rotated into a random plane: the D twin's answers (test and probe) equal
    # the planar kernel's on every pair (rounding parts them only at a tie, which these draws do not meet), and the
    # static obstacles (v_j = 0) among them too.
    rng = np.random.default_rng(11)
    dt, a_i, count = DT, A, 600
    position, velocity, u, v_j = _pairs(rng, count, a_i, 2)
    v_j[: count // 4] = 0.0
    flat_p, flat_v, authority, src, dst = _flat(position, velocity, v_j, a_i)
    steps = braking_steps(np.linalg.norm(velocity, axis=-1) + a_i * dt, np.full(count, a_i), dt)
    plane = timed_certified(src, dst, as_complex(u)[:, None], as_complex(flat_p), as_complex(flat_v), authority, dt,
                            D_MIN, SLACK, steps)[:, 0]
    probe = timed_probes(src, dst, as_complex(flat_p), as_complex(flat_v), authority, dt, D_MIN, SLACK, steps)
    assert 100 < plane.sum() < count - 100 and (probe == -1).sum() > 20
    lift = lambda values: np.concatenate([values, np.zeros(values.shape[:-1] + (1,))], axis=-1)  # noqa: E731
    rotation = _rotation(rng)
    for turn in (np.eye(3), rotation):
        space = timed_certified(src, dst, (lift(u) @ turn.T)[:, None], lift(flat_p) @ turn.T, lift(flat_v) @ turn.T,
                                authority, dt, D_MIN, SLACK, steps)[:, 0]
        np.testing.assert_array_equal(space, plane)
        np.testing.assert_array_equal(
            timed_probes(src, dst, lift(flat_p) @ turn.T, lift(flat_v) @ turn.T, authority, dt, D_MIN, SLACK, steps),
            probe)


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_a_static_obstacle_in_space_hand_computed(engine):
    # The planar scene of tests/test_timed_noncoop.py turned into a random direction of space: vehicle 0 flies at
    # 2 m/s towards an obstacle at rest 10 m ahead of its start x. From x = 5.6 its braking after coasting rests
    # 2.19875 m from the obstacle (passes), from x = 5.8 1.99875 m (fails: the law overrides and stops it short).
    turn = _rotation(np.random.default_rng(5))
    for x, overrides in ((5.6, False), (5.8, True)):
        positions = np.array([[x, 0.0, 0.0], [10.0, 0.0, 0.0]]) @ turn.T + [0.0, 0.0, 3.0]
        velocities = np.array([[2.0, 0.0, 0.0], [0.0, 0.0, 0.0]]) @ turn.T
        result = robust_law(positions, velocities, np.zeros((2, 3)), non_cooperative=(False, True), engine=engine,
                            certificate="timed", d_min=2.0, a_max=1.0, dt=0.1)
        assert bool(result.active[0]) == overrides and not result.active[1]
        np.testing.assert_array_equal(result.accelerations[1], [0.0, 0.0, 0.0])  # the obstacle's output: its nominal


@pytest.mark.parametrize("scenario, k, moving", [("random", 1, True), ("random", 2, True), ("antipodal", 2, True),
                                                 ("random", 2, False)])
def test_safe_against_coasting_vehicles_in_space_from_certified_starts(scenario, k, moving):
    # 20 seeds a scene (the planar test's scenes in 3-D), compiled: 0 violations and the least distance from the
    # actual positions at the samples (the rollout's metrics).
    config = EnvConfig(scenario=scenario, n_agents=8, max_steps=400, dim=3, start_check="off", non_cooperative=k,
                       scenario_params={"spacing": 3.0} if scenario == "random" else {})
    seeds = list(range(20))
    reset = coasting_starts(config, seeds, np.random.default_rng(k), moving)
    safe = rollout(config, Coasting(config), seeds, law="robust", reset_options=reset,
                   shield_options={"certificate": "timed", "engine": "compiled"})
    assert safe.metrics["certified_start"] and safe.metrics["intervention_rate"] > 0.0  # the law engaged
    assert safe.metrics["violations"] == 0 and safe.metrics["min_separation"] >= config.d_min


def test_the_option_is_covered_in_space_and_separate_stays_refused():
    state = np.array([[0.0, 0.0, 1.0], [5.0, 0.0, 1.0]]), np.zeros((2, 3)), np.zeros((2, 3))
    for engine in ("numpy", "compiled"):
        result = filter_accelerations(*state, non_cooperative=np.array([True, False]), certificate="timed",
                                      engine=engine, d_min=D_MIN, a_max=A, dt=DT)
        assert not result.active.any()
        for option in ("separate", "separate_moving"):
            with pytest.raises(ValueError, match=f"the {option} option does not cover non-cooperative vehicles"):
                filter_accelerations(*state, non_cooperative=np.array([True, False]), certificate="timed",
                                     engine=engine, d_min=D_MIN, a_max=A, dt=DT, **{option: True})
