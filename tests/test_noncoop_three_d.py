"""Non-cooperative vehicles in space (docs/robust-law.md, "Non-cooperative vehicles", "In D dimensions"; issue 26): the
rays' gaps against a sampled brute force, both engines bit for bit on fuzzed 3-D scenes and over whole episodes with
coasting vehicles, 0 violations from the actual positions, under both certificates, and the claim."""

from __future__ import annotations

import numpy as np
import pytest

from ca_env import EnvConfig
from shield.robust import certified_start, compensated_claim, course_gaps, stopping_length
from shield.testing import coasting_starts, robust_on_both_engines
from tests.nominals import coasting_on_both_engines

D_MIN, A, DT = 2.0, 1.7, 0.05


def test_course_gaps_in_space_against_a_sampled_brute_force():
    # Cooperative: the stopping segment; non-cooperative: the ray {p + v t, t >= 0}; two non-cooperative: the closest
    # approach at constant velocities. Sampling 4001 points of i's segment or ray (out to 60 s) and measuring each one's
    # exact distance to j's segment or ray, the brute force is never below the gap and close above it.
    rng = np.random.default_rng(0)
    n = 6
    positions, velocities = rng.uniform(-8, 8, (n, 3)), rng.normal(0, 2, (n, 3))
    velocities[0] = 0.0  # a static obstacle
    free = np.array([True, True, True, False, False, False])
    gaps = course_gaps(positions, velocities, free, a_max=A, dt=DT)
    speed = np.linalg.norm(velocities, axis=-1)
    unit = velocities / np.maximum(speed, 1e-300)[:, None]
    reach = np.where(free, np.inf, stopping_length(speed, A, DT))  # how far along its unit each set runs, m
    s = np.linspace(0.0, 1.0, 4001)[:, None]
    for i in range(n):
        for j in range(n):
            if i == j:
                assert gaps[i, j] == np.inf
                continue
            if free[i] and free[j]:
                t = 60.0 * s
                brute = np.linalg.norm((positions[j] - positions[i]) + (velocities[j] - velocities[i]) * t, axis=-1).min()
            else:
                points = positions[i] + unit[i] * (60.0 * speed[i] * s if free[i] else reach[i] * s)
                along = np.clip((points - positions[j]) @ unit[j], 0.0, reach[j])
                brute = np.linalg.norm(points - (positions[j] + along[:, None] * unit[j]), axis=-1).min()
            assert gaps[i, j] <= brute + 1e-9 and brute <= gaps[i, j] + 0.05, (i, j, gaps[i, j], brute)


@pytest.mark.parametrize("certificate", ["stopping", "timed"])
def test_fuzzed_3d_states_with_non_cooperative_vehicles_get_identical_outputs(certificate):
    # Masks per row or one for every row, static or moving, speed limits, the ground plane; the marked vehicles fly
    # their nominal, under either certificate (the timed one since commit 850f497).
    rng = np.random.default_rng(7)
    engaged = 0
    for trial in range(25):
        n, rows = int(rng.integers(2, 20)), int(rng.integers(1, 3))
        positions = rng.uniform(0.0, rng.uniform(2.0, 12.0), size=(rows, n, 3))
        velocities = rng.normal(0.0, rng.uniform(0.0, 3.0), size=(rows, n, 3)) * (trial % 3 != 0)
        nominal = rng.normal(0.0, 2.0, size=(rows, n, 3))
        mask = rng.random((rows, n)) < rng.uniform(0.05, 0.5)
        options = dict(d_min=D_MIN, a_max=rng.uniform(0.5, 3.0, size=(rows, n)), dt=float(rng.choice([0.02, 0.05, 0.1])),
                       turn=float(rng.uniform(0, np.pi)), keep_moving=bool(rng.integers(2)), certificate=certificate,
                       creep_speed=float(rng.choice([0.0, 0.3])), non_cooperative=mask[0] if trial % 4 == 0 else mask)
        if trial % 3 == 0:
            options["v_max"] = float(rng.uniform(1.0, 5.0))
        if trial % 5 == 0:
            options["ground"] = -1.0
        result = robust_on_both_engines(positions, velocities, nominal, **options)
        marked = np.broadcast_to(options["non_cooperative"], result.engaged.shape)
        assert not result.engaged[marked].any()
        np.testing.assert_array_equal(result.accelerations[marked], result.nominal[marked])  # they fly their nominal
        engaged += int(result.engaged.sum())
    assert engaged > 50


@pytest.mark.parametrize("scenario, n, k, steps, params", [
    ("random", 8, 2, 300, {"spacing": 3.0}), ("antipodal", 8, 1, 300, None),
    ("random", 10, 2, 250, {"ground": True, "spacing": 3.0})])
@pytest.mark.parametrize("certificate", ["stopping", "timed"])
def test_3d_episodes_with_coasting_vehicles_are_identical_and_safe(scenario, n, k, steps, params, certificate):
    # Exact states, k non-cooperative vehicles coasting from certified starts (the case the claim covers), 3 seeds as
    # batch rows: identical outputs and trajectories, 0 violations from the actual positions at the samples.
    config = EnvConfig(scenario=scenario, n_agents=n, max_steps=1000, dim=3, start_check="off", non_cooperative=k,
                       scenario_params=params or {})
    seeds = [0, 1, 2]
    reset = coasting_starts(config, seeds, np.random.default_rng(k))
    assert reset["velocities"].shape == (3, n, 3)
    free = config.non_cooperative_mask
    for b in range(3):
        assert certified_start(reset["positions"][b], reset["velocities"][b], d_min=config.d_min, a_max=A, dt=config.dt,
                               non_cooperative=free).all()
    engaged, closest, lowest = coasting_on_both_engines(config, seeds, reset, steps, certificate=certificate)
    assert engaged > 20
    assert closest >= config.d_min
    if params and params.get("ground"):
        assert lowest >= 0.0  # the cooperative vehicles keep the ground plane z = 0 (the coasting ones fly on)


def test_the_claim_covers_coasting_vehicles_in_space():
    config = EnvConfig(n_agents=6, dim=3, non_cooperative=2)
    assert compensated_claim(config, treats_non_cooperative=True, coasting=True) is None
    assert "constant velocity" in compensated_claim(config, treats_non_cooperative=True)
    assert "exact states" in compensated_claim(EnvConfig(n_agents=6, dim=3, non_cooperative=2, latency=0.05),
                                               treats_non_cooperative=True, coasting=True)
