"""The robust law: hand-computed pieces, safety over many seeds, and symmetry properties."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from agents import GoalSeeker, Pursuer, RandomPolicy
from ca_env import EnvConfig
from shield import filter_accelerations
from shield.geometry import segment_segment_distance
from shield.robust import candidate_pairs, segment_distance, stopping_length, uncertainty_radius
from train.rollout import rollout

D_MIN, A_MAX, DT = 2.0, 1.7, 0.05


def test_stopping_length_bounds_sampled_braking():
    # Brake in the sampled loop from many speeds; the distance travelled never exceeds l(v).
    for speed in np.linspace(0.0, 6.0, 121):
        position, velocity = 0.0, speed
        while velocity > 0:
            a = -min(A_MAX, velocity / DT)
            position += velocity * DT + 0.5 * a * DT * DT
            velocity += a * DT
        assert position <= stopping_length(np.array(speed), A_MAX, DT) + 1e-12
    assert stopping_length(np.array(3.0), A_MAX, DT) == pytest.approx(9 / 3.4 + A_MAX * DT * DT / 8)
    assert uncertainty_radius(np.array(2.0), A_MAX, DT) == pytest.approx(2.0 * DT + 1.625 * A_MAX * DT * DT)


def test_segment_distance_matches_geometry_helper():
    rng = np.random.default_rng(0)
    a0, a1, b0, b1 = (rng.uniform(-3, 3, size=(500, 2)) for _ in range(4))
    ours = segment_distance(a0[:, 0], a0[:, 1], a1[:, 0], a1[:, 1], b0[:, 0], b0[:, 1], b1[:, 0], b1[:, 1])
    np.testing.assert_allclose(ours, segment_segment_distance(a0, a1, b0, b1), atol=1e-12)
    # Hand-computed: parallel unit segments 2 m apart, and a proper crossing.
    assert segment_distance(*np.array([0, 0, 1, 0, 0, 2, 1, 2.0])) == pytest.approx(2.0)
    assert segment_distance(*np.array([-1, 0, 1, 0, 0, -1, 0, 1.0])) == 0.0


def test_candidate_pairs_equal_brute_force():
    rng = np.random.default_rng(1)
    x, y = rng.uniform(-50, 50, size=(2, 300))
    reach = rng.uniform(0, 3, size=300)
    batch = np.repeat(np.arange(3), 100)
    k, l = candidate_pairs(x, y, reach, batch, D_MIN)
    found = {tuple(sorted(pair)) for pair in zip(k.tolist(), l.tolist())}
    expected = {
        (i, j)
        for i in range(300)
        for j in range(i + 1, 300)
        if batch[i] == batch[j] and np.hypot(x[i] - x[j], y[i] - y[j]) < D_MIN + reach[i] + reach[j]
    }
    assert found == expected and len(k) == len(found)


def test_head_on_pair_is_overridden_and_far_pair_is_not():
    # Head-on at 3 m/s each, cruising (zero nominal). Corridors are 2.8 m long and the
    # threat gap is d_min + 2 rho = 2.314 m, so the pair is a threat below 7.914 m apart.
    velocities = np.array([[3.0, 0.0], [-3.0, 0.0]])
    outside = filter_accelerations(np.array([[0.0, 0.0], [7.95, 0.0]]), velocities, np.zeros((2, 2)), d_min=D_MIN, a_max=A_MAX, dt=DT)
    assert (outside.threats == 0).all() and not outside.active.any()
    result = filter_accelerations(np.array([[0.0, 0.0], [7.7, 0.0]]), velocities, np.zeros((2, 2)), d_min=D_MIN, a_max=A_MAX, dt=DT)
    assert result.active.all() and (result.threats == 1).all()
    # Both slow down and turn to their own right: vehicle 0 (heading +x) to -y, vehicle 1 to +y,
    # point-symmetrically.
    assert result.accelerations[0, 0] < 0 and result.accelerations[0, 1] < 0
    np.testing.assert_allclose(result.accelerations[1], -result.accelerations[0], atol=1e-12)
    # Closer in, no turn is certified any more and both brake at full authority.
    late = filter_accelerations(np.array([[0.0, 0.0], [7.0, 0.0]]), velocities, np.zeros((2, 2)), d_min=D_MIN, a_max=A_MAX, dt=DT)
    np.testing.assert_allclose(late.accelerations, [[-A_MAX, 0.0], [A_MAX, 0.0]], atol=1e-12)
    positions = np.array([[0.0, 0.0], [7.7, 0.0]])
    far = filter_accelerations(positions * 10, velocities, np.ones((2, 2)), d_min=D_MIN, a_max=A_MAX, dt=DT)
    assert not far.active.any() and (far.threats == 0).all()
    np.testing.assert_allclose(far.accelerations, np.ones((2, 2)))


@pytest.mark.parametrize("dt", [0.01, 0.05, 0.1])
@pytest.mark.parametrize("nominal", ["goal", "pursuer", "random"])
def test_zero_violations_over_many_seeds(dt, nominal):
    config = EnvConfig(scenario="random", n_agents=12, dt=dt, max_steps=int(25 / dt), scenario_params={"spacing": 6.0})
    policy = {"goal": GoalSeeker.for_config(config), "pursuer": Pursuer(), "random": RandomPolicy(0)}[nominal]
    metrics = rollout(config, policy, seeds=range(16), law="robust").metrics
    assert metrics["violations"] == 0
    assert metrics["min_separation"] >= D_MIN
    assert metrics["intervention_rate"] > 0  # the scenes are dense enough to need the shield


def test_zero_violations_with_heterogeneous_fleet():
    a_max = (0.6, 1.7, 1.0, 2.5, 1.7, 0.8)
    config = EnvConfig(scenario="antipodal", n_agents=6, a_max=a_max, max_steps=1200, scenario_params={"jitter": 0.3, "angle_offset": None})
    for policy in (GoalSeeker.for_config(config), Pursuer()):
        metrics = rollout(config, policy, seeds=range(8), law="robust").metrics
        assert metrics["violations"] == 0 and metrics["min_separation"] >= D_MIN


def test_antipodal_goals_reached_with_shield():
    config = EnvConfig(scenario="antipodal", n_agents=8, max_steps=1600)
    metrics = rollout(config, GoalSeeker.for_config(config), seeds=[0], law="robust").metrics
    assert metrics["violations"] == 0
    assert metrics["goals_reached"] == 1.0


# --- properties -------------------------------------------------------------------------

grid = st.integers(-20, 20).map(lambda k: k * 0.5)
speed_grid = st.integers(-16, 16).map(lambda k: k * 0.25)


@st.composite
def scenes(draw, min_n=2, max_n=6):
    n = draw(st.integers(min_n, max_n))
    positions = np.array(draw(st.lists(st.tuples(grid, grid), min_size=n, max_size=n)), dtype=float)
    velocities = np.array(draw(st.lists(st.tuples(speed_grid, speed_grid), min_size=n, max_size=n)), dtype=float)
    nominal = np.array(draw(st.lists(st.tuples(speed_grid, speed_grid), min_size=n, max_size=n)), dtype=float)
    return positions, velocities, nominal


LAWS = ["robust", "many-vehicle"]


@pytest.mark.parametrize("law", LAWS)
@settings(max_examples=60, deadline=None)
@given(scene=scenes())
def test_output_is_finite_and_bounded(law, scene):
    positions, velocities, nominal = scene  # coincident positions and zero velocities included
    result = filter_accelerations(positions, velocities, nominal, d_min=D_MIN, a_max=A_MAX, dt=DT, law=law)
    assert np.all(np.isfinite(result.accelerations))
    assert np.all(np.linalg.norm(result.accelerations, axis=-1) <= A_MAX + 1e-12)
    assert result.active.shape == result.threats.shape == positions.shape[:1]


@pytest.mark.parametrize("law", LAWS)
def test_symmetric_head_on_and_coincident_give_no_nan(law):
    cases = [
        (np.array([[-3.0, 0], [3.0, 0]]), np.array([[2.0, 0], [-2.0, 0]])),  # exactly head-on
        (np.zeros((2, 2)), np.zeros((2, 2))),  # coincident at rest
        (np.zeros((3, 2)), np.array([[1.0, 0], [-1.0, 0], [0, 0]])),  # coincident, moving
    ]
    for positions, velocities in cases:
        result = filter_accelerations(positions, velocities, -velocities, d_min=D_MIN, a_max=A_MAX, dt=DT, law=law)
        assert np.all(np.isfinite(result.accelerations))


@pytest.mark.parametrize("law", LAWS)
@settings(max_examples=40, deadline=None)
@given(scene=scenes())
def test_far_apart_vehicles_are_untouched(law, scene):
    positions, velocities, nominal = scene
    spread = positions + 1000.0 * np.arange(len(positions))[:, None]
    result = filter_accelerations(spread, velocities, nominal, d_min=D_MIN, a_max=A_MAX, dt=DT, law=law)
    assert not result.active.any()
    np.testing.assert_array_equal(result.accelerations, result.nominal)


def _distinct(positions):
    return len({tuple(p) for p in positions.tolist()}) == len(positions)


@pytest.mark.parametrize("law", LAWS)
@settings(max_examples=60, deadline=None)
@given(scene=scenes(), data=st.data())
def test_relabelling_permutes_output(law, scene, data):
    positions, velocities, nominal = scene
    assume(_distinct(positions))  # coincident vehicles have no label-free tie-break
    perm = np.array(data.draw(st.permutations(range(len(positions)))))
    base = filter_accelerations(positions, velocities, nominal, d_min=D_MIN, a_max=A_MAX, dt=DT, law=law)
    permuted = filter_accelerations(positions[perm], velocities[perm], nominal[perm], d_min=D_MIN, a_max=A_MAX, dt=DT, law=law)
    np.testing.assert_allclose(permuted.accelerations, base.accelerations[perm], atol=1e-9)
    np.testing.assert_array_equal(permuted.active, base.active[perm])
    np.testing.assert_array_equal(permuted.threats, base.threats[perm])


@pytest.mark.parametrize("law", LAWS)
@settings(max_examples=60, deadline=None)
@given(scene=scenes(), quarter_turns=st.integers(0, 3), shift=st.tuples(st.integers(-50, 50), st.integers(-50, 50)))
def test_rotating_and_translating_the_scene_transforms_the_output(law, scene, quarter_turns, shift):
    positions, velocities, nominal = scene
    assume(_distinct(positions))
    rotation = np.linalg.matrix_power(np.array([[0.0, -1.0], [1.0, 0.0]]), quarter_turns)
    base = filter_accelerations(positions, velocities, nominal, d_min=D_MIN, a_max=A_MAX, dt=DT, law=law)
    moved = filter_accelerations(
        positions @ rotation.T + np.array(shift, dtype=float), velocities @ rotation.T, nominal @ rotation.T,
        d_min=D_MIN, a_max=A_MAX, dt=DT, law=law,
    )
    np.testing.assert_allclose(moved.accelerations, base.accelerations @ rotation.T, atol=1e-9)
    np.testing.assert_array_equal(moved.active, base.active)
