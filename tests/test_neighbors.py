"""The swarm-scale neighbour search (ca_env.neighbors) against the dense distance matrix it replaces.

Units compare each function with the dense statement on random and exactly symmetric positions
(ties); the episode tests step two cores side by side, one keeping the dense matrix and one the
k-d tree table (``dense_limit=0``), and require every output to be bit for bit the same.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ca_env import EnvConfig
from ca_env.core import SwarmCore
from ca_env.dynamics import nearest_neighbors, pairwise_distances, separation_summary
from ca_env.episode import EpisodeTally, shielded_step
from ca_env.neighbors import close_pairs, closest_pair, nearest, swarm_separation


def _lattice(side: int, spacing: float = 2.0) -> np.ndarray:
    """A square grid: every vehicle has four neighbours at exactly the same distance."""
    x, y = np.meshgrid(np.arange(side) * spacing, np.arange(side) * spacing)
    return np.stack([x.ravel(), y.ravel()], axis=-1)


def _ring(n: int, radius: float = 10.0) -> np.ndarray:
    angle = 2.0 * np.pi * np.arange(n) / n
    return radius * np.stack([np.cos(angle), np.sin(angle)], axis=-1)


POSITION_SETS = {
    "random": lambda: np.random.default_rng(3).uniform(-20.0, 20.0, (300, 2)),
    "clustered": lambda: np.random.default_rng(4).normal(0.0, 1.0, (200, 2)),
    "lattice": lambda: _lattice(12),
    "ring": lambda: _ring(64),
    "duplicates": lambda: np.repeat(np.random.default_rng(5).uniform(0.0, 5.0, (20, 2)), 3, axis=0),
}


@pytest.mark.parametrize("name", sorted(POSITION_SETS))
@pytest.mark.parametrize("k", [1, 4, 9])
def test_nearest_is_the_dense_stable_argsort(name, k):
    positions = POSITION_SETS[name]()
    distances = pairwise_distances(positions)
    expected = nearest_neighbors(distances, k)
    index, distance = nearest(positions, k)
    np.testing.assert_array_equal(index, expected)
    np.testing.assert_array_equal(distance, np.take_along_axis(distances, expected, axis=-1))


def test_nearest_with_every_other_vehicle():
    positions = _lattice(3)
    distances = pairwise_distances(positions)
    index, distance = nearest(positions, 8)
    np.testing.assert_array_equal(index, nearest_neighbors(distances, 8))
    assert np.isfinite(distance).all()


def test_nearest_lattice_by_hand():
    # On a 2 m grid the corner (0, 0) has neighbours 1 (2, 0) and 3 (0, 2) at 2 m, then 4 at 2 sqrt 2.
    index, distance = nearest(_lattice(3), 3)
    assert index[0].tolist() == [1, 3, 4]
    np.testing.assert_allclose(distance[0], [2.0, 2.0, 2.0 * np.sqrt(2.0)])
    # The centre (4) has four at 2 m: 1, 3, 5, 7 in index order.
    assert index[4].tolist() == [1, 3, 5]


def test_nearest_rejects_bad_k():
    with pytest.raises(ValueError, match="1 <= k <= N - 1"):
        nearest(_lattice(2), 4)
    with pytest.raises(ValueError, match="1 <= k <= N - 1"):
        nearest(_lattice(2), 0)


@pytest.mark.parametrize("name", sorted(POSITION_SETS))
@pytest.mark.parametrize("radius", [0.5, 2.0, 2.0 * np.sqrt(2.0)])
def test_close_pairs_are_the_dense_ones(name, radius):
    positions = POSITION_SETS[name]()
    distances = pairwise_distances(positions)
    i, j = np.nonzero(np.triu(distances < radius))
    found_i, found_j, distance = close_pairs(positions, radius)
    np.testing.assert_array_equal(found_i, i)
    np.testing.assert_array_equal(found_j, j)
    np.testing.assert_array_equal(distance, distances[i, j])


def test_close_pairs_exclude_the_radius_itself():
    # Lattice neighbours sit at exactly 2 m: "closer than 2 m" has none, as separation_summary counts.
    assert close_pairs(_lattice(4), 2.0)[0].size == 0
    assert close_pairs(_lattice(4), np.nextafter(2.0, 3.0))[0].size == 24


@pytest.mark.parametrize("name", sorted(POSITION_SETS))
def test_closest_pair_both_ways(name, monkeypatch):
    import ca_env.neighbors

    positions = POSITION_SETS[name]()
    distances = pairwise_distances(positions)
    flat = int(np.argmin(distances))
    expected = (distances.flat[flat], flat // len(positions), flat % len(positions))
    assert closest_pair(positions) == expected
    monkeypatch.setattr(ca_env.neighbors, "DENSE_LIMIT", 0)  # the k-d tree path
    assert closest_pair(positions) == expected


def test_swarm_separation_matches_separation_summary():
    positions = np.stack([POSITION_SETS["clustered"](), POSITION_SETS["random"]()[:200]])
    table = swarm_separation(positions, 3, d_min=2.0)
    min_separation, _, violating = separation_summary(pairwise_distances(positions), 2.0)
    np.testing.assert_array_equal(table["min_separation"], min_separation)
    np.testing.assert_array_equal(table["violating_pairs"], violating)
    assert table["violating_pairs"][0] > 0  # the clustered set has violations to count


def _episode(config: EnvConfig, dense_limit: int, law: str | None, seeds, steps: int):
    """Everything a batched episode returns, step by step, from a core with ``dense_limit``."""
    from shield import Shield

    core = SwarmCore(config, batch_size=len(seeds), dense_limit=dense_limit)
    core.reset(seeds=list(seeds))
    shield = None if law is None else Shield.for_config(law, config)
    tally = EpisodeTally(core)
    rng = np.random.default_rng(11)
    out = [core.observe(), core.min_separation.copy(), core.observe(np.array([len(seeds) - 1]))]
    for _ in range(steps):
        transition = shielded_step(core, rng.uniform(-1.0, 1.0, (len(seeds), config.n_agents, 2)), shield)
        o = transition.output
        tally.add(transition, o.rewards)
        out += [o.observations, o.rewards, o.terminated, o.truncated, o.cost, o.min_separation, o.violating_pairs,
                o.accelerations, transition.applied, core.positions.copy()]
    out.append(tally.finish(np.arange(len(seeds)))[1])
    return out


@pytest.mark.parametrize("scenario,n,law,params", [
    ("converging_ring", 12, None, {}),  # unshielded, flying at the centre: violations to count
    ("random", 32, "robust", {}),
    ("antipodal", 16, None, {}),  # a symmetric start: exact ties between neighbours
    ("rings", 48, "robust", {}),
])
def test_sparse_core_episode_is_bit_identical(scenario, n, law, params):
    config = EnvConfig(scenario=scenario, n_agents=n, max_steps=60, neighbors_observed=4, scenario_params=params)
    dense = _episode(config, 10**9, law, seeds=(0, 1), steps=60)
    sparse = _episode(config, 0, law, seeds=(0, 1), steps=60)
    assert len(dense) == len(sparse)
    for a, b in zip(dense, sparse):
        if isinstance(a, dict):
            assert a == b
        else:
            np.testing.assert_array_equal(a, b)
    if scenario == "converging_ring":
        assert sum(int(np.sum(v)) for v in dense[9::10]) > 0  # violating pairs were counted


def test_sparse_core_with_sensing_radius_and_custom_start():
    config = EnvConfig(scenario="random", n_agents=20, max_steps=5, neighbors_observed=6, sensing_radius=6.0)
    start = np.random.default_rng(0)
    positions = _lattice(5, 3.0)[:20]
    options = {"positions": positions, "velocities": start.uniform(-1, 1, (20, 2))}
    cores = [SwarmCore(config, dense_limit=limit) for limit in (10**9, 0)]
    for core in cores:
        core.reset(seeds=[0], options=options)
    np.testing.assert_array_equal(cores[0].observe(), cores[1].observe())
    assert cores[1].distances is None and cores[1].neighbors.shape == (1, 20, 6)
    bad = positions.copy()
    bad[7] = bad[3] + [0.5, 0.0]
    for core in cores:
        with pytest.raises(ValueError, match=r"quad_3 and quad_7 are 0\.500 m apart"):
            core.reset(seeds=[0], options={"positions": bad})


def test_communication_conditions_keep_the_dense_matrix():
    core = SwarmCore(EnvConfig(scenario="random", n_agents=8, packet_loss=0.1), dense_limit=4)
    assert core.dense and core.neighbors is None
    assert not SwarmCore(EnvConfig(scenario="random", n_agents=8), dense_limit=4).dense


@pytest.mark.parametrize("speed", [0.0, 2.0, 6.0])
def test_uncertified_pairs_are_the_dense_conditions_failures(speed):
    from shield.robust import stopping_gaps, uncertified_pairs

    rng = np.random.default_rng(7)
    positions = rng.uniform(-25.0, 25.0, (3, 150, 2))
    angle = rng.uniform(0.0, 2.0 * np.pi, (3, 150))
    velocities = speed * rng.uniform(0.0, 1.0, (3, 150, 1)) * np.stack([np.cos(angle), np.sin(angle)], -1)
    a_max = rng.uniform(1.0, 3.0, (3, 150))
    gaps = stopping_gaps(positions, velocities, a_max=a_max, dt=0.1)
    failing = (gaps < 2.0) | (gaps.transpose(0, 2, 1) < 2.0)
    copy, i, j = np.nonzero(np.triu(failing, 1))
    found = uncertified_pairs(positions, velocities, d_min=2.0, a_max=a_max, dt=0.1)
    for got, expected in zip(found, (copy, i, j)):
        np.testing.assert_array_equal(got, expected)
    assert copy.size > 0  # uniform positions put some pairs within reach
    # One copy without batch axes.
    single = uncertified_pairs(positions[1], velocities[1], d_min=2.0, a_max=a_max[1], dt=0.1)
    np.testing.assert_array_equal(single[1], i[copy == 1])
    np.testing.assert_array_equal(single[2], j[copy == 1])


def test_check_starts_names_the_first_uncertified_pair_at_swarm_scale():
    from ca_env.episode import check_starts
    from shield import Shield

    config = EnvConfig(scenario="random", n_agents=400, start_check="error")
    core = SwarmCore(config, batch_size=2)
    core.reset(seeds=[0, 1])
    assert core.distances is None  # the tree path
    shield = Shield.for_config("robust", config)
    assert check_starts(core, shield).tolist() == [True, True]
    positions = core.positions[1].copy()
    velocities = np.zeros_like(positions)
    # quad_5 flies at quad_9 from 2.5 m: the stopping segments overlap though the start is d_min apart.
    positions[5] = positions[9] + [2.5, 0.0]
    velocities[5] = [-3.0, 0.0]
    neighbours = np.linalg.norm(positions - positions[5], axis=-1)
    neighbours[5] = np.inf
    keep = (neighbours >= 2.0) | (np.arange(400) == 9)
    with pytest.raises(ValueError, match="start of copy 1: quad_5 and quad_9 .2.500 m apart"):
        core.reset(indices=[1], options={"positions": np.where(keep[:, None], positions, positions + 1e3),
                                         "velocities": velocities})
        check_starts(core, shield, [1])


def test_close_pair_distances_are_the_dense_series_of_the_close_pairs():
    from train.rollout import rollout
    from agents import GoalSeeker

    config = EnvConfig(scenario="random", n_agents=12, max_steps=80, scenario_params={"spacing": 4.0})
    result = rollout(config, GoalSeeker.for_config(config), [0, 1], record=True)
    times, dense = result.record.pair_distances(1)
    series = result.record.close_pair_distances(1)
    np.testing.assert_array_equal(series["times"], times)
    np.testing.assert_array_equal(series["minimum"], dense.min(axis=1))
    i, j = np.triu_indices(12, k=1)
    close = np.flatnonzero((dense < 6.0).any(axis=0))
    np.testing.assert_array_equal(series["pairs"], np.stack([i[close], j[close]], axis=-1))
    np.testing.assert_array_equal(series["distances"], dense[:, close])
    assert series["total"] == 66 and 0 < close.size < 66
    assert series["minimum"].min() < 2.0  # unshielded in a small box: the plot has violations to show


def test_plot_separation_of_a_subset_needs_the_minimum_and_the_total(tmp_path):
    from ca_env.rendering import plot_separation

    times = np.arange(5) * 0.1
    distances = np.full((5, 2), 3.0)
    path = plot_separation(times, distances, 2.0, tmp_path / "s.png", minimum=np.full(5, 2.5), total_pairs=4950)
    assert path.stat().st_size > 1000
    with pytest.raises(ValueError, match="together"):
        plot_separation(times, distances, 2.0, tmp_path / "s.png", minimum=np.full(5, 2.5))
    with pytest.raises(ValueError, match="total_pairs = 1 for 2 pairs"):
        plot_separation(times, distances, 2.0, tmp_path / "s.png", minimum=np.full(5, 2.5), total_pairs=1)


# --- fuzzing: small integer lattices make exact ties and coincident vehicles common -----------------

_points = st.lists(st.tuples(st.integers(-6, 6), st.integers(-6, 6)), min_size=2, max_size=60).map(
    lambda xy: np.array(xy, dtype=float) * 0.75)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(positions=_points, k=st.integers(1, 8), radius=st.sampled_from([0.75, 1.5, 2.0, 3.0]))
def test_fuzz_tree_search_equals_the_dense_matrix(positions, k, radius):
    n = len(positions)
    k = min(k, n - 1)
    distances = pairwise_distances(positions)
    index, distance = nearest(positions, k)
    np.testing.assert_array_equal(index, nearest_neighbors(distances, k))
    np.testing.assert_array_equal(distance, np.take_along_axis(distances, index, axis=-1))
    i, j = np.nonzero(np.triu(distances < radius))
    found = close_pairs(positions, radius)
    np.testing.assert_array_equal(np.stack(found[:2]), np.stack([i, j]))
