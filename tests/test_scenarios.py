"""Scenario builders: sizes, separations, reproducibility and each scenario's own geometry."""

import math

import numpy as np
import pytest

import ca_env
from ca_env import SCENARIOS, EnvConfig
from ca_env.dynamics import pairwise_distances


def build(name, n=None, seed=0, d_min=2.0, **params):
    n = SCENARIOS[name].default_n_agents if n is None else n
    return SCENARIOS[name](n, np.random.default_rng(seed), d_min, **params)


SIZES = [
    ("crossing", 2), ("random", 1), ("random", 5), ("random", 30), ("antipodal", 2), ("antipodal", 5),
    ("antipodal", 24), ("rings", 3), ("rings", 9), ("rings", 48), ("converging_ring", 2), ("converging_ring", 64),
    ("line", 1), ("line", 7),
]


@pytest.mark.parametrize("name, n", SIZES)
def test_builder_honours_n_agents(name, n):
    state = build(name, n)
    for array in (state.positions, state.velocities, state.goals):
        assert array.shape == (n, 2) and array.dtype == float
        assert np.all(np.isfinite(array))
    env = ca_env.parallel_env(scenario=name, n_agents=n)
    observations, _ = env.reset(seed=0)
    assert len(observations) == n == len(env.agents)


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_default_sizes(name):
    assert EnvConfig(scenario=name).n_agents == SCENARIOS[name].default_n_agents
    assert build(name).positions.shape == (SCENARIOS[name].default_n_agents, 2)


@pytest.mark.parametrize("name", sorted(SCENARIOS))
@pytest.mark.parametrize("d_min", [1.0, 2.0, 3.0])
def test_initial_separation_at_least_d_min(name, d_min):
    n = {"crossing": 2}.get(name, SCENARIOS[name].default_n_agents)
    for seed in range(3):
        state = build(name, n, seed=seed, d_min=d_min)
        if n > 1:
            assert pairwise_distances(state.positions).min() >= d_min


def test_unknown_parameter_rejected_with_the_accepted_names():
    with pytest.raises(ValueError, match="radius"):
        build("random", 4, radius=3.0)
    with pytest.raises(ValueError, match="scenario_params"):
        EnvConfig(scenario="antipodal", scenario_params={"radios": 20})


def test_distinct_goals_flag():
    assert not SCENARIOS["rings"].distinct_goals and not SCENARIOS["converging_ring"].distinct_goals
    assert SCENARIOS["random"].distinct_goals and SCENARIOS["antipodal"].distinct_goals


# --- random -----------------------------------------------------------------------------------


def test_random_reproducible_from_seed():
    a, b, c = build("random", 10, seed=4), build("random", 10, seed=4), build("random", 10, seed=5)
    for key in ("positions", "velocities", "goals"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    assert not np.array_equal(a.positions, c.positions)
    assert not np.array_equal(a.goals, c.goals)


def test_random_box_scales_with_sqrt_n():
    spacing = 11.5
    extents = {}
    for n in (4, 16, 64):
        state = build("random", n, seed=1)
        half = 0.5 * spacing * math.sqrt(n)
        both = np.concatenate([state.positions, state.goals])
        assert np.all(np.abs(both) <= half)
        extents[n] = np.abs(both).max()
        assert extents[n] > 0.75 * half  # the box is filled, not just bounded
    assert extents[16] > 1.5 * extents[4] and extents[64] > 1.5 * extents[16]


def test_random_separations_and_speed():
    state = build("random", 20, seed=2, d_min=2.0, separation_factor=2.0, initial_speed=1.5)
    assert pairwise_distances(state.positions).min() >= 4.0
    assert pairwise_distances(state.goals).min() >= 4.0
    np.testing.assert_allclose(np.linalg.norm(state.velocities, axis=-1), 1.5)


def test_random_overcrowded_box_raises():
    with pytest.raises(ValueError, match="spacing"):
        build("random", 20, spacing=0.5)
    with pytest.raises(ValueError, match="separation_factor"):
        build("random", 4, separation_factor=0.5)


def test_env_reset_seeds_the_scenario():
    env = ca_env.parallel_env(scenario="random", n_agents=8)
    env.reset(seed=11)
    expected = build("random", 8, seed=11)
    np.testing.assert_array_equal(env.physical_state().positions, expected.positions)
    np.testing.assert_array_equal(env.physical_state().goals, expected.goals)


# --- antipodal --------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [2, 5, 8, 20])
def test_antipodal_goals_are_opposite_points(n):
    state = build("antipodal", n, angle_offset=0.3)
    np.testing.assert_allclose(state.goals, -state.positions, atol=1e-12)
    np.testing.assert_array_equal(state.velocities, 0.0)
    radius = max(10.0, n * 3.0 * 2.0 / (2 * math.pi))
    np.testing.assert_allclose(np.linalg.norm(state.positions, axis=-1), radius)
    np.testing.assert_allclose(math.atan2(state.positions[0, 1], state.positions[0, 0]), 0.3)


def test_antipodal_radius_parameter_and_too_small():
    state = build("antipodal", 8, radius=20)
    np.testing.assert_allclose(np.linalg.norm(state.positions, axis=-1), 20.0)
    with pytest.raises(ValueError, match="too small"):
        build("antipodal", 8, radius=2.0)


def test_antipodal_random_rotation_from_the_seed():
    a, b = build("antipodal", 6, seed=1, angle_offset=None), build("antipodal", 6, seed=2, angle_offset=None)
    assert not np.allclose(a.positions, b.positions)
    np.testing.assert_allclose(np.linalg.norm(a.positions, axis=-1), np.linalg.norm(b.positions, axis=-1))


# --- crossing ---------------------------------------------------------------------------------


@pytest.mark.parametrize("angle", [30.0, 90.0, 135.0])
@pytest.mark.parametrize("speeds", [(3.0, 3.0), (3.0, 2.0)])
def test_crossing_paths_cross_at_the_angle(angle, speeds):
    state = build("crossing", 2, angle_deg=angle, speed_0=speeds[0], speed_1=speeds[1], distance=20.0)
    v0, v1 = state.velocities
    cos = np.dot(v0, v1) / (np.linalg.norm(v0) * np.linalg.norm(v1))
    np.testing.assert_allclose(math.degrees(math.acos(cos)), angle, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(state.velocities, axis=-1), speeds)
    # both reach the origin at the same time, distance / speed_0, and the goal at twice that
    t = 20.0 / speeds[0]
    np.testing.assert_allclose(state.positions + state.velocities * t, 0.0, atol=1e-12)
    np.testing.assert_allclose(state.positions + state.velocities * 2 * t, state.goals, atol=1e-12)


def test_crossing_offset_shifts_the_second_path():
    state = build("crossing", 2, angle_deg=90.0, offset=1.5)
    p1, v1 = state.positions[1], state.velocities[1]
    # distance from the origin to vehicle 1's line
    distance = abs(p1[0] * v1[1] - p1[1] * v1[0]) / np.linalg.norm(v1)
    np.testing.assert_allclose(distance, 1.5)
    np.testing.assert_allclose(state.positions[0, 1], 0.0)  # vehicle 0 still on the x axis


# --- rings and converging ring ----------------------------------------------------------------


def test_rings_outer_rings_faster_and_aimed_at_the_centre():
    state = build("rings", 48)
    radii = np.linalg.norm(state.positions, axis=-1)
    speeds = np.linalg.norm(state.velocities, axis=-1)
    np.testing.assert_allclose(np.unique(np.round(radii, 9)), [20.0, 30.0, 40.0])
    for r in (20.0, 30.0, 40.0):
        ring = np.isclose(radii, r)
        assert ring.sum() == 16
        np.testing.assert_allclose(speeds[ring], r / 10.0)  # all reach the centre at t = 10 s
    assert speeds[np.isclose(radii, 40.0)].min() > speeds[np.isclose(radii, 30.0)].max() > speeds[np.isclose(radii, 20.0)].max()
    np.testing.assert_allclose(state.positions + 10.0 * state.velocities, 0.0, atol=1e-12)
    np.testing.assert_array_equal(state.goals, 0.0)


def test_converging_ring():
    state = build("converging_ring", 10, speed=1.5)
    radius = 10 * 2.0 * 2.0 / (2 * math.pi)
    np.testing.assert_allclose(np.linalg.norm(state.positions, axis=-1), max(10.0, radius))
    np.testing.assert_allclose(np.linalg.norm(state.velocities, axis=-1), 1.5)
    unit = state.positions / np.linalg.norm(state.positions, axis=-1, keepdims=True)
    np.testing.assert_allclose(state.velocities, -1.5 * unit, atol=1e-12)
    np.testing.assert_array_equal(state.goals, 0.0)


def test_line_closes_up_from_behind():
    state = build("line", 5, spacing=10.0, lead_speed=1.0, speed_step=0.5, goal_distance=60.0)
    np.testing.assert_array_equal(state.positions[:, 0], [0.0, -10.0, -20.0, -30.0, -40.0])
    np.testing.assert_array_equal(state.velocities[:, 0], [1.0, 1.5, 2.0, 2.5, 3.0])
    np.testing.assert_array_equal(state.velocities[:, 1], 0.0)
    np.testing.assert_allclose(state.goals[:, 0], [60.0, 57.0, 54.0, 51.0, 48.0])


# --- parameter validation: declared ranges at config time, every start at reset ---------------

BAD_VALUES = [math.nan, math.inf, -math.inf, 0, 0.0, -1, -1.0, -1e300, 1e300, 10**400, 1e-300, "3", None, True, False,
              [1.0], 1j, np.float64(math.nan)]


def test_every_parameter_declares_its_accepted_values():
    for scenario in SCENARIOS.values():
        assert set(scenario.params) == set(scenario.defaults)
        for name, value in scenario.defaults.items():
            assert scenario.params[name].accepts(value), (scenario.name, name)


@pytest.mark.parametrize("name, param", [(s.name, p) for s in SCENARIOS.values() for p in sorted(s.defaults)])
@pytest.mark.parametrize("d_min", [0.5, 2.0, 20.0])
def test_bad_parameter_values_give_a_clear_error_or_a_valid_start(name, param, d_min):
    """Every parameter over bad values: a ValueError naming it at config time, a ValueError
    at reset naming the problem, or a finite start with every pair at least d_min apart."""
    outcomes = []
    for value in BAD_VALUES:
        try:
            config = EnvConfig(scenario=name, d_min=d_min, scenario_params={param: value})
        except ValueError as error:
            message = str(error)
            named = f"scenario_params.{param}" in message and "must be" in message
            assert named or (param == "rings" and "EnvConfig.n_agents" in message), message
            outcomes.append("config")
            continue
        assert SCENARIOS[name].params[param].accepts(value)
        env = ca_env.parallel_env(config)
        try:
            env.reset(seed=0)
        except ValueError as error:
            message = str(error)
            assert message.startswith(f"scenario {name!r} (scenario_params {{{param!r}: "), message
            outcomes.append("reset")
            continue
        state = env.physical_state()
        for array in (state.positions, state.velocities, state.goals):
            assert np.all(np.isfinite(array))
        if config.n_agents > 1:
            assert pairwise_distances(state.positions).min() >= d_min
        outcomes.append("valid")
    # The non-numbers, bools and NaN never get past the config.
    for value, outcome in zip(BAD_VALUES, outcomes):
        if isinstance(value, (bool, str, list, complex)) or (isinstance(value, float) and math.isnan(value)):
            assert outcome == "config" or (value is None and SCENARIOS[name].params[param].none), (value, outcome)


@pytest.mark.parametrize(
    "name, params, message",
    [
        ("antipodal", dict(radius=math.nan), r"scenario_params.radius .*must be None .* or a number in \(0, 1e6\] m"),
        ("rings", dict(time_to_center=0.0), r"scenario_params.time_to_center .*\[0.001, 1e6\] s"),
        ("rings", dict(rings=True), "scenario_params.rings .*an integer >= 1"),
        ("rings", dict(rings=3.0), "scenario_params.rings .*an integer >= 1"),
        ("line", dict(spacing=math.inf), "scenario_params.spacing"),
        ("line", dict(spacing=0.0), "scenario_params.spacing"),
        ("converging_ring", dict(radius=0.0), "scenario_params.radius"),
        ("random", dict(spacing=math.inf), "scenario_params.spacing"),
        ("crossing", dict(speed_0="3"), "scenario_params.speed_0"),
        ("random", {1: 2.0, "x": 1.0}, "unknown parameter"),
    ],
)
def test_issue_examples_fail_at_config_time(name, params, message):
    with pytest.raises(ValueError, match=message):
        EnvConfig(scenario=name, scenario_params=params)


@pytest.mark.parametrize(
    "name, params, d_min, message",
    [
        ("crossing", dict(angle_deg=0.0), 2.0, "quad_0 and quad_1 start 0 m apart, closer than d_min = 2.0 m"),
        ("line", dict(spacing=1.0), 2.0, "quad_0 and quad_1 start 1 m apart"),
        ("converging_ring", dict(radius=1.0), 2.0, "start .* m apart, closer than d_min"),
        ("rings", dict(ring_gap=0.0, radius_inner=1.0), 2.0, "closer than d_min"),
        ("rings", dict(radius_inner=1e6, time_to_center=1e-3), 2.0, "start velocities of quad_0 is outside"),
        ("line", dict(spacing=1e6), 2.0, None),  # valid: 5e6 m long
    ],
)
def test_starts_are_checked_at_reset(name, params, d_min, message):
    config = EnvConfig(scenario=name, d_min=d_min, scenario_params=params)
    core = ca_env.SwarmCore(config)
    if message is None:
        core.reset(seeds=[0])
        return
    with pytest.raises(ValueError, match=message) as error:
        core.reset(seeds=[0])
    assert f"scenario {name!r}" in str(error.value) and "scenario_params" in str(error.value)


def test_reset_options_replace_a_bad_scenario_start():
    """Only what the scenario provides is checked: positions given as options replace it."""
    config = EnvConfig(scenario="line", n_agents=2, scenario_params=dict(spacing=1.0))
    core = ca_env.SwarmCore(config)
    core.reset(seeds=[0], options={"positions": [[0.0, 0.0], [-5.0, 0.0]]})
    np.testing.assert_array_equal(core.positions[0], [[0.0, 0.0], [-5.0, 0.0]])
    with pytest.raises(ValueError, match="quad_0 and quad_1 start 1 m apart"):
        core.reset(seeds=[0], options={"velocities": np.zeros((2, 2))})


def test_check_start_names_the_vehicle_and_the_problem():
    from ca_env.scenarios import check_start

    good = ca_env.ScenarioState(np.array([[0.0, 0.0], [3.0, 0.0]]), np.zeros((2, 2)), np.zeros((2, 2)))
    check_start(good, 2.0, source="test")
    with pytest.raises(ValueError, match=r"test: the start positions of quad_1 is not finite"):
        check_start(ca_env.ScenarioState(np.array([[0.0, 0.0], [np.nan, 0.0]]), np.zeros((2, 2)), np.zeros((2, 2))),
                    2.0, source="test")
    with pytest.raises(ValueError, match=r"the start goals of quad_0 is outside"):
        check_start(ca_env.ScenarioState(good.positions, np.zeros((2, 2)), np.array([[2e9, 0.0], [0.0, 0.0]])),
                    2.0, source="test")
    with pytest.raises(ValueError, match=r"quad_0 and quad_1 start 3 m apart, closer than d_min = 4.0 m"):
        check_start(good, 4.0, source="test")
    check_start(good, 4.0, source="test", parts=("velocities", "goals"))  # positions not checked


def test_dart_throwing_keeps_the_points_of_the_all_points_test():
    from ca_env.scenarios import _sample_separated

    def all_points(rng, count, low, high, separation):  # the test as stated: against every point placed so far
        points, placed = np.empty((count, 2)), 0
        for _ in range(200 * count + 1000):
            if placed == count:
                return points
            candidate = rng.uniform(low, high, size=2)
            if placed == 0 or np.min(np.linalg.norm(points[:placed] - candidate, axis=1)) >= separation:
                points[placed] = candidate
                placed += 1
        return None

    for seed in range(25):
        rng = np.random.default_rng(seed)
        count, separation, half = int(rng.integers(1, 80)), float(rng.uniform(0.5, 6)), float(rng.uniform(3, 40))
        expected = all_points(np.random.default_rng(seed), count, -half, half, separation)
        if expected is None:
            with pytest.raises(ValueError, match="could not place"):
                _sample_separated(np.random.default_rng(seed), count, -half, half, separation, "starts")
        else:
            np.testing.assert_array_equal(_sample_separated(np.random.default_rng(seed), count, -half, half, separation,
                                                            "starts"), expected)
