"""The search task (ca_env/search.py): formulas, the particle filter against Bayes' rule on a grid,
configuration, observations, rewards, termination and PettingZoo conformance."""

import math
import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import ca_env
from ca_env import EnvConfig, SwarmCore
from ca_env.observation import belief_slots, observation_bounds
from ca_env.search import (
    SearchParams, bearing_log_likelihood, effective_sample_size, gaussian_entropy, regularisation_factor,
    systematic_resample, weighted_moments, wrap_angle,
)

REGION = 25.0


def search_config(env=None, **params):
    return EnvConfig(scenario="random", n_agents=3, max_steps=400, task="search", task_params=params, **(env or {}))


# --- formulas, by hand ---------------------------------------------------------------------------


def test_systematic_resample_by_hand():
    weights = np.array([[0.5, 0.25, 0.25], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.1, 0.6, 0.3]])
    # points (0.5 + k) / 3 = 1/6, 1/2, 5/6 against cumulative sums [.5 .75 1], [1 1 1], [0 0 1], [.1 .7 1]
    index = systematic_resample(weights, np.full(4, 0.5))
    np.testing.assert_array_equal(index, [[0, 1, 2], [0, 0, 0], [2, 2, 2], [1, 1, 2]])
    # batch axes in front are kept
    assert systematic_resample(np.full((2, 3, 5), 0.2), np.zeros((2, 3))).shape == (2, 3, 5)


def test_gaussian_entropy_and_moments_by_hand():
    assert gaussian_entropy(np.eye(2)) == pytest.approx(math.log(2 * math.pi * math.e))
    cov = np.array([[4.0, 1.0], [1.0, 1.0]])  # det 3
    assert gaussian_entropy(cov) == pytest.approx(math.log(2 * math.pi * math.e) + 0.5 * math.log(3.0))
    particles = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 4.0]])
    mean, cov = weighted_moments(particles, np.array([0.5, 0.25, 0.25]))
    np.testing.assert_allclose(mean, [0.5, 1.0])
    # E[x^2] - m^2 = 1 - 0.25; E[y^2] - m^2 = 4 - 1; E[xy] - mx my = 0 - 0.5
    np.testing.assert_allclose(cov, [[0.75, -0.5], [-0.5, 3.0]])
    assert effective_sample_size(np.array([0.5, 0.25, 0.25])) == pytest.approx(1 / 0.375)


def test_bearing_likelihood_wraps_at_pi():
    sensor = np.zeros(2)
    just_below = np.array([-1.0, -0.01])  # bearing just above -pi
    measured = math.pi - 0.01  # just below +pi: 0.02 rad from the true bearing across the cut
    error = wrap_angle(measured - math.atan2(-0.01, -1.0))
    assert abs(error) < 0.03
    assert bearing_log_likelihood(measured, sensor, just_below, 0.1) == pytest.approx(-0.5 * (error / 0.1) ** 2)


def test_regularisation_kernel_has_the_bandwidth_times_the_covariance():
    cov = np.array([[2.0, 0.3], [0.3, 0.5]])
    factor = regularisation_factor(cov, 64, 1.0)
    h = 64 ** (-1 / 6)  # (4 / (P (d + 2)))^(1 / (d + 4)) with d = 2
    np.testing.assert_allclose(factor @ factor.T, h * h * (cov + 1e-9 * np.eye(2)), rtol=1e-12)


# --- the filter against Bayes' rule --------------------------------------------------------------


SENSORS = np.array([[-12.0, -10.0], [10.0, -12.0], [0.0, 14.0]])


def _measure(config, seed, rounds):
    """Vehicles at rest at SENSORS; ``rounds`` sensing steps; returns the core and every bearing."""
    core = SwarmCore(config)
    core.reset(seeds=[seed], options={"positions": SENSORS, "velocities": np.zeros((3, 2))})
    bearings = []
    for _ in range(rounds):
        core.step(np.zeros((1, 3, 2)))
        bearings.append(core.search.bearings[0, :, 0].copy())
    return core, np.array(bearings)


def _grid_posterior(bearings, noise, cells=801):
    """Mean and covariance of the exact posterior on a grid: uniform prior on the region times the
    product of the bearing likelihoods (the same wrapped-Gaussian formula)."""
    axis = np.linspace(-REGION, REGION, cells)
    grid = np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1).reshape(-1, 2)
    log_posterior = np.zeros(len(grid))
    for row in bearings:
        for sensor, z in zip(SENSORS, row):
            log_posterior += bearing_log_likelihood(z, sensor, grid, noise)
    w = np.exp(log_posterior - log_posterior.max())
    return weighted_moments(grid, w / w.sum())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_filter_without_resampling_matches_the_grid_posterior(seed):
    """Importance sampling from the uniform prior (no resampling) is Bayes' rule by Monte Carlo: its
    mean must be within 5 Monte Carlo standard errors (sqrt(var / ESS) per axis) of the grid's, and
    its variances within 5 standard errors (var sqrt(2 / ESS)). The grid's cell (6 cm) adds under
    1e-3 m^2 to a variance (cell^2 / 12), far inside that."""
    noise = 0.2
    config = search_config(n_particles=60_000, sensing_period=1, resample_threshold=0.0, bearing_noise=noise,
                           entropy_threshold=-10.0)
    core, bearings = _measure(config, seed, rounds=2)
    mean, cov = _grid_posterior(bearings, noise)
    belief = core.search
    ess = effective_sample_size(belief.weights[0, 0])
    assert ess > 500, "too few effective particles for the test's tolerance to mean anything"
    variance = np.diag(cov)
    np.testing.assert_array_less(np.abs(belief.mean[0, 0] - mean), 5 * np.sqrt(variance / ess))
    np.testing.assert_array_less(np.abs(np.diag(belief.cov[0, 0]) - variance), 5 * variance * np.sqrt(2 / ess))
    error = belief.targets[0, 0] - mean  # and the truth lies within the posterior's reach
    assert error @ np.linalg.solve(cov, error) < 25.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_filter_with_resampling_matches_the_grid_posterior(seed):
    """With resampling and roughening (the defaults), 4 rounds of 3 bearings, P = 60 000.

    Tolerances, in units of the grid posterior's standard deviation sigma per axis: each of the
    at most 4 resamplings happens at an ESS of some 800 or more (the ESS the test above sees after
    2 rounds), a standard error of about 0.035 sigma per stage, 0.07 sigma over 4 stages in
    quadrature; the mean must be within 0.15 sigma (about twice that). Each resampling's
    roughening widens the covariance by (1 + h^2), h = P^(-1/6), compounded over 4 stages (+10.6 %);
    the variances must be within -15 % and +15 % plus that. (Seen over seeds 0-5 when the test was
    written: means within 0.056 sigma, variances within -1 % .. +7 %.)"""
    noise, p, rounds = 0.2, 60_000, 4
    config = search_config(n_particles=p, sensing_period=1, bearing_noise=noise, entropy_threshold=-10.0)
    core, bearings = _measure(config, seed, rounds=rounds)
    mean, cov = _grid_posterior(bearings, noise)
    belief = core.search
    sigma = np.sqrt(np.diag(cov))
    np.testing.assert_array_less(np.abs(belief.mean[0, 0] - mean) / sigma, 0.15)
    inflation = (1 + p ** (-1 / 3)) ** rounds - 1
    ratio = np.diag(belief.cov[0, 0]) / sigma**2 - 1
    assert np.all((ratio > -0.15) & (ratio < 0.15 + inflation)), ratio


def test_entropy_falls_as_bearings_accumulate():
    config = search_config(sensing_period=1, entropy_threshold=-10.0, bearing_noise=0.1)
    for seed in range(5):
        core = SwarmCore(config)
        core.reset(seeds=[seed], options={"positions": SENSORS, "velocities": np.zeros((3, 2))})
        entropies = [core.search.entropy[0]]
        assert entropies[0] == pytest.approx(math.log(2 * math.pi * math.e) + math.log((2 * REGION) ** 2 / 12), abs=0.1)
        for _ in range(30):
            core.step(np.zeros((1, 3, 2)))
            entropies.append(core.search.entropy[0])
        entropies = np.array(entropies)
        # every 10 rounds of bearings leave the belief narrower than before
        assert entropies[0] > entropies[1] > entropies[10] > entropies[20] > entropies[30], entropies[[0, 1, 10, 20, 30]]
        assert core.search.localisation_error()[0] < 2.0


# --- configuration -------------------------------------------------------------------------------


def test_goal_task_takes_no_parameters_and_is_the_default():
    assert EnvConfig().task == "goal" and EnvConfig().search is None
    with pytest.raises(ValueError, match="task 'goal' has no parameters"):
        EnvConfig(task_params={"n_targets": 2})


@pytest.mark.parametrize("params, match", [
    ({"n_targets": 0}, "n_targets"), ({"bearing_noise": 0.9}, "bearing_noise"), ({"n_particles": 2.5}, "n_particles"),
    ({"credit": "mine"}, "credit"), ({"particles": 10}, "unknown parameter"), ({"detection_range": -1.0}, "detection_range"),
])
def test_bad_search_parameters_raise_naming_them(params, match):
    with pytest.raises(ValueError, match=match):
        search_config(**params)


def test_bad_task_raises():
    with pytest.raises(ValueError, match="EnvConfig.task"):
        EnvConfig(task="hunt")
    with pytest.raises(ValueError, match="task_params must be a dict"):
        EnvConfig(task="search", task_params=[1])


def test_search_parameters_round_trip_and_defaults():
    config = search_config(n_targets=2, n_particles=np.int64(300))
    assert config.search == SearchParams(n_targets=2, n_particles=300)
    assert type(config.task_params["n_particles"]) is int
    assert EnvConfig(**config.to_dict()) == config


def test_search_starts_are_the_goal_tasks_starts():
    goal, search = SwarmCore(EnvConfig(scenario="random", n_agents=5), 2), SwarmCore(search_config().replace(n_agents=5), 2)
    goal.reset(seeds=[3, 4])
    search.reset(seeds=[3, 4])
    np.testing.assert_array_equal(goal.positions, search.positions)
    np.testing.assert_array_equal(goal.velocities, search.velocities)
    assert not np.array_equal(search.search.targets[0], search.search.targets[1])
    again = SwarmCore(search_config().replace(n_agents=5), 2)
    again.reset(seeds=[3, 4])
    np.testing.assert_array_equal(again.search.targets, search.search.targets)
    assert np.all(np.abs(search.search.targets) <= REGION)


# --- observations, rewards, episodes -------------------------------------------------------------


def test_observation_has_the_documented_belief_slots():
    config = search_config(n_targets=2)
    core = SwarmCore(config)
    core.reset(seeds=[0], options={"positions": SENSORS, "velocities": np.zeros((3, 2))})
    observation = core.observe()[0]
    assert observation.shape == (3, 4 + 5 * 4 + 6 * 2) == (3, config.observation_size)
    scale = config.position_scale
    np.testing.assert_allclose(observation[:, 0:2], SENSORS / scale, rtol=1e-6)
    slots = belief_slots(observation, 2)
    belief = core.search
    np.testing.assert_allclose(slots[1, 1, 0:2], (belief.mean[0, 1] - SENSORS[1]) / scale, rtol=1e-5)
    np.testing.assert_allclose(slots[0, 0, 2:4], np.sqrt(np.diag(belief.cov[0, 0])) / scale, rtol=1e-5)
    cov = belief.cov[0, 0]
    assert slots[2, 0, 4] == pytest.approx(cov[0, 1] / math.sqrt(cov[0, 0] * cov[1, 1]), abs=1e-6)
    np.testing.assert_array_equal(slots[..., 5], 0.0)  # nothing localised at the start
    low, high = observation_bounds(config.neighbors_observed, 2)
    assert np.all((observation >= low) & (observation <= high))


def test_team_reward_is_the_entropy_decrease_minus_penalties():
    config = search_config(dict(penalty_effort=0.0), sensing_period=2, reward_entropy=2.0)
    core = SwarmCore(config)
    core.reset(seeds=[1], options={"positions": SENSORS, "velocities": np.zeros((3, 2))})
    before = core.search.entropy[0]
    output = core.step(np.zeros((1, 3, 2)))
    np.testing.assert_array_equal(output.rewards, 0.0)  # step 1: no measurement
    output = core.step(np.zeros((1, 3, 2)))
    np.testing.assert_allclose(output.rewards[0], 2.0 * (before - core.search.entropy[0]))
    assert before - core.search.entropy[0] > 0


def test_agent_credit_is_each_vehicles_own_bearing_decrease():
    config = search_config(dict(penalty_effort=0.0), sensing_period=1, credit="agent")
    core = SwarmCore(config)
    core.reset(seeds=[2], options={"positions": SENSORS, "velocities": np.zeros((3, 2))})
    prior = (core.search.particles[0, 0].copy(), core.search.weights[0, 0].copy(), core.search.entropy[0])
    output = core.step(np.zeros((1, 3, 2)))
    z = core.search.bearings[0, :, 0]
    for i in range(3):
        log_w = np.log(prior[1]) + bearing_log_likelihood(z[i], SENSORS[i], prior[0], config.search.bearing_noise)
        w = np.exp(log_w - log_w.max())
        own = gaussian_entropy(weighted_moments(prior[0], w / w.sum())[1])
        assert output.rewards[0, i] == pytest.approx(prior[2] - own, rel=1e-9)


def test_episode_terminates_on_localisation():
    config = search_config(sensing_period=1, bearing_noise=0.1, entropy_threshold=1.5)
    core = SwarmCore(config)
    core.reset(seeds=[0], options={"positions": SENSORS, "velocities": np.zeros((3, 2))})
    for step in range(1, 400):
        output = core.step(np.zeros((1, 3, 2)))
        assert output.terminated[0] == bool(core.search.target_entropy[0, 0] <= config.search.entropy_threshold)
        if output.terminated[0]:
            break
    assert output.terminated[0], "three sensors at rest should localise the target within 400 rounds"


def test_detection_range_leaves_far_targets_unmeasured():
    config = search_config(sensing_period=1, detection_range=1.0)
    core = SwarmCore(config)
    core.reset(seeds=[0], options={"positions": SENSORS, "velocities": np.zeros((3, 2))})
    before = core.search.entropy.copy()
    output = core.step(np.zeros((1, 3, 2)))
    distances = np.linalg.norm(core.search.targets[0, 0] - SENSORS, axis=-1)
    assert np.all(distances > 1.0)
    assert np.isnan(core.search.bearings).all()
    np.testing.assert_array_equal(core.search.entropy, before)
    np.testing.assert_array_equal(output.rewards, 0.0)


def test_footprint_and_missed_detection_likelihood_by_hand():
    from ca_env.search import in_footprint, missed_detection_log_likelihood

    points = np.array([[1.0, 0.9], [1.0, 1.1], [2.0, 0.0], [-1.0, 0.0]])  # 42.0, 47.7, 0 and 180 deg, 1.35 .. 2 m
    sensor, heading = np.zeros(2), 0.0
    np.testing.assert_array_equal(in_footprint(sensor, heading, points, None, math.pi / 2), [True, False, True, False])
    np.testing.assert_array_equal(in_footprint(sensor, heading, points, 1.5, None), [True, True, False, True])
    np.testing.assert_array_equal(in_footprint(sensor, heading, points, 1.5, math.pi / 2), [True, False, False, False])
    # heading pi: the view wraps across the cut at +-pi
    np.testing.assert_array_equal(in_footprint(sensor, math.pi, points, None, math.pi / 2), [False, False, False, True])
    assert in_footprint(sensor, heading, points, None, None).all()
    np.testing.assert_allclose(missed_detection_log_likelihood(np.array([True, False]), 0.8), [math.log(0.2), 0.0])
    assert missed_detection_log_likelihood(np.array([True]), 1.0)[0] == pytest.approx(math.log(1e-300))


def _one_sensor(params, target, position=(0.0, 0.0), velocity=(0.0, 0.0)):
    config = EnvConfig(scenario="random", n_agents=2, max_steps=50, task="search",
                       task_params={"sensing_period": 1, **params})
    core = SwarmCore(config)
    # vehicle 1 far away in a corner, its footprint kept off the target by the options the tests use
    core.reset(seeds=[0], options={"positions": np.array([position, (-24.0, -24.0)]),
                                   "velocities": np.array([velocity, (0.0, 0.0)])})
    core.search.targets[0, 0] = target
    return core


def test_negative_information_downweights_the_footprint_by_hand():
    """A target 10 m away, range 5 m, p_d = 0.5: not seen; particles within 5 m of either sensor get weight
    (1 - 0.5) relative to the rest (no resampling: the footprints hold few particles)."""
    params = {"detection_range": 5.0, "detection_probability": 0.5, "negative_information": True}
    core = _one_sensor(params, (10.0, 0.0))
    particles = core.search.particles[0, 0].copy()
    core.step(np.zeros((1, 2, 2)))
    assert np.isnan(core.search.bearings).all()
    sensors = np.array([[0.0, 0.0], [-24.0, -24.0]])
    inside = (np.linalg.norm(particles[:, None] - sensors, axis=-1) <= 5.0).sum(axis=-1)  # footprints holding it
    expected = 0.5 ** inside
    np.testing.assert_allclose(core.search.weights[0, 0], expected / expected.sum(), rtol=1e-12)
    ignored = _one_sensor({**params, "negative_information": False}, (10.0, 0.0))
    before = ignored.search.weights.copy()
    ignored.step(np.zeros((1, 2, 2)))
    np.testing.assert_array_equal(ignored.search.weights, before)  # a miss ignored: no information


def test_field_of_view_follows_the_velocity_and_is_kept_at_rest():
    params = {"field_of_view": math.pi / 2}
    ahead = _one_sensor(params, (10.0, 0.0), velocity=(1.0, 0.0))  # heading +x
    ahead.step(np.zeros((1, 2, 2)))
    assert np.isfinite(ahead.search.bearings[0, 0, 0])
    behind = _one_sensor(params, (-10.0, 0.5), velocity=(1.0, 0.0))
    behind.step(np.zeros((1, 2, 2)))
    assert np.isnan(behind.search.bearings[0, 0, 0])
    # at rest from the start: the heading points at the region's centre, from (5, 5) towards -135 deg
    rest = _one_sensor(params, (0.0, 0.0), position=(5.0, 5.0))
    assert rest.search.headings[0, 0] == pytest.approx(math.atan2(-5.0, -5.0))
    rest.step(np.zeros((1, 2, 2)))
    assert np.isfinite(rest.search.bearings[0, 0, 0])
    # it turns to +y when moving so, and keeps that heading once stopped below HEADING_SPEED
    turned = _one_sensor(params, (0.0, 10.0), velocity=(0.0, 1.0))
    turned.step(np.zeros((1, 2, 2)))
    turned.velocities[0, 0] = 0.0  # stopped
    turned.step(np.zeros((1, 2, 2)))
    assert turned.search.headings[0, 0] == pytest.approx(math.pi / 2)


def test_detection_probability_draws_last_and_misses_about_its_share():
    sure = _one_sensor({}, (3.0, 4.0))
    maybe = _one_sensor({"detection_probability": 0.5}, (3.0, 4.0))
    sure.step(np.zeros((1, 2, 2)))
    maybe.step(np.zeros((1, 2, 2)))
    seen = np.isfinite(maybe.search.bearings)
    np.testing.assert_array_equal(maybe.search.bearings[seen], sure.search.bearings[seen])  # the same noise draws
    config = EnvConfig(scenario="random", n_agents=4, max_steps=400, task="search",
                       task_params={"sensing_period": 1, "detection_probability": 0.3, "n_particles": 64})
    core = SwarmCore(config)
    core.reset(seeds=[2])
    count = 0
    for _ in range(100):
        core.step(np.zeros((1, 4, 2)))
        count += int(np.isfinite(core.search.bearings).sum())
    # 400 chances at 0.3: 120 expected, standard deviation 9.2; 5 of them either side
    assert abs(count - 120) < 46


def test_moving_targets_walk_and_the_filter_predicts_with_the_same_walk():
    """target_motion q: targets step by q sqrt(dt) N(0, I); before each update the particles by
    q sqrt(period dt) N(0, I). Nothing is measured here (range 1 mm), so the weights stay uniform and
    the increments are the walk alone; their variance against q^2 t within 5 standard errors (sqrt(2/n))."""
    q, period = 2.0, 5
    config = EnvConfig(scenario="random", n_agents=2, max_steps=100, task="search", task_params={
        "target_motion": q, "sensing_period": period, "detection_range": 1e-3, "n_targets": 16, "n_particles": 5000})
    core = SwarmCore(config)
    core.reset(seeds=[1])
    targets, particles = [core.search.targets[0].copy()], core.search.particles[0].copy()
    for step in range(1, 51):
        core.step(np.zeros((1, 2, 2)))
        targets.append(core.search.targets[0].copy())
        if step == period - 1:
            np.testing.assert_array_equal(core.search.particles[0], particles)  # no update before the period
            before = core.search.particles[0].copy()
        if step == period:
            increments = core.search.particles[0] - before
    np.testing.assert_array_equal(core.search.weights, 1.0 / 5000)
    moves = np.diff(np.array(targets), axis=0)  # (50, 16, 2)
    free = np.abs(np.array(targets)[1:]) < config.search.region  # not clipped at the edge
    samples = moves[free] / (q * math.sqrt(config.dt))
    assert abs(samples.var() - 1.0) < 5 * math.sqrt(2 / samples.size) and abs(samples.mean()) < 5 / math.sqrt(samples.size)
    inner = np.abs(before + increments) < config.search.region
    walk = increments[inner] / (q * math.sqrt(period * config.dt))
    assert abs(walk.var() - 1.0) < 5 * math.sqrt(2 / walk.size)
    still = SwarmCore(config.replace(task_params={"sensing_period": period}))
    still.reset(seeds=[1])
    start = still.search.targets.copy()
    for _ in range(10):
        still.step(np.zeros((1, 2, 2)))
    np.testing.assert_array_equal(still.search.targets, start)  # stationary by default


# --- PettingZoo --------------------------------------------------------------------------------


@pytest.mark.parametrize("scenario, n", [("random", 4), ("antipodal", 6)])
def test_parallel_api_on_the_search_task(scenario, n):
    env = ca_env.parallel_env(scenario=scenario, n_agents=n, max_steps=80, task="search",
                              task_params=dict(n_particles=300, n_targets=2))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(env, num_cycles=100)


def test_infos_expose_the_belief_and_the_accessor_the_particles():
    env = ca_env.parallel_env(scenario="random", n_agents=4, task="search", task_params=dict(n_particles=300))
    _, infos = env.reset(seed=0)
    info = infos["quad_0"]
    assert {key for key in info if key.startswith("search_")} == {
        "search_entropy", "search_target_entropy", "search_mean", "search_cov", "search_localised",
        "search_localisation_error", "search_bearings"}
    assert info["search_mean"].shape == (1, 2) and info["search_cov"].shape == (1, 2, 2)
    assert info["search_bearings"].shape == (4, 1) and isinstance(info["search_localised"], bool)
    with pytest.raises(KeyError, match="search_entropy"):  # the nested form of earlier versions is refused
        info["search"]
    belief = env.belief()
    assert belief["particles"].shape == (1, 300, 2) and belief["weights"].sum() == pytest.approx(1.0)
    assert ca_env.parallel_env(scenario="random", n_agents=4).belief() is None


# --- InfoSeeker ----------------------------------------------------------------------------------


def test_info_seeker_needs_a_search_config_and_a_belief():
    from agents import InfoSeeker

    with pytest.raises(ValueError, match="search-task config"):
        InfoSeeker(EnvConfig())
    config = search_config()
    core = SwarmCore(config)
    core.reset(seeds=[0])
    with pytest.raises(RuntimeError, match="bind"):
        InfoSeeker(config).act_array(core.observe())
    with pytest.raises(ValueError, match="search task"):
        InfoSeeker(config).bind(SwarmCore(EnvConfig(scenario="random", n_agents=3)))


def _line_belief(core):
    """Copy 0's belief: every particle on the x axis between 5 and 15 m, equally weighted."""
    p = core.search.particles.shape[-2]
    core.search.particles[0, 0] = np.stack([np.linspace(5.0, 15.0, p), np.zeros(p)], axis=-1)
    core.search.weights[0, 0] = 1.0 / p


def test_info_seeker_moves_across_the_line_of_a_line_shaped_belief():
    """Seen from the origin, a belief along the x axis gives the same bearing for every particle:
    hovering or moving along the axis learns nothing, moving across it spreads the bearings."""
    from agents import InfoSeeker

    config = EnvConfig(scenario="random", n_agents=1, task="search", task_params=dict(n_particles=400, bearing_noise=0.1))
    core = SwarmCore(config)
    core.reset(seeds=[0], options={"positions": np.zeros((1, 2)), "velocities": np.zeros((1, 2))})
    _line_belief(core)
    seeker = InfoSeeker(config, samples=64).bind(core)
    value = seeker.information(core.observe())[0, 0]  # hover, then headings 0, 45, ..., 315 deg
    np.testing.assert_allclose(value[[0, 1, 5]], 0.0, atol=1e-12)  # hover, along +x, along -x
    assert value[3] > 0.05 and value[3] == pytest.approx(value[7])  # +y and -y mirror each other
    assert np.argmax(value) in (2, 8)  # 45 deg, -45 deg: across the line and toward it
    action = seeker.act_array(core.observe())[0, 0]
    np.testing.assert_allclose(np.abs(action), [math.sqrt(0.5)] * 2, rtol=1e-9)  # saturated toward the set-point


def test_pairwise_term_discounts_a_neighbours_redundant_measurement():
    """Vehicle 1 hovers at (0, 2) above a belief on the x axis; vehicle 0 hovers at the origin, where
    it learns nothing. Vehicle 1's plans are not discounted (its neighbour's measurement carries no
    information); vehicle 0's informative plans are, partly: two noisy bearings from nearby points
    are redundant but not identical."""
    from agents import InfoSeeker

    config = EnvConfig(scenario="random", n_agents=2, task="search", task_params=dict(n_particles=400, bearing_noise=0.1))
    core = SwarmCore(config)
    core.reset(seeds=[0], options={"positions": np.array([[0.0, 0.0], [0.0, 2.0]]), "velocities": np.zeros((2, 2))})
    _line_belief(core)
    alone = InfoSeeker(config, pairwise=False).bind(core).information(core.observe())[0]
    shared = InfoSeeker(config, pairwise=True).bind(core).information(core.observe())[0]
    np.testing.assert_allclose(shared[1], alone[1], atol=1e-12)
    discount = alone[0] - shared[0]
    np.testing.assert_allclose(discount[[0, 1, 5]], 0.0, atol=1e-12)
    assert np.all(discount[[2, 3, 7, 8]] > 0) and np.all(discount[[2, 3, 7, 8]] < alone[0, [2, 3, 7, 8]])


def test_info_seeker_localises_where_sensors_at_rest_do_not():
    from agents import InfoSeeker, ZeroPolicy
    from train.rollout import rollout

    config = EnvConfig(scenario="random", n_agents=4, task="search", max_steps=300, task_params=dict(n_particles=500))
    seeds = [0, 1, 2]
    seeking = rollout(config, InfoSeeker(config, samples=32), seeds)
    resting = rollout(config, ZeroPolicy(), seeds)
    assert all(e["steps"] < 300 for e in seeking.episodes), [e["steps"] for e in seeking.episodes]
    assert all(e["steps"] == 300 for e in resting.episodes)


# --- metrics and the study command ---------------------------------------------------------------


def test_rollout_reports_the_search_metrics_and_the_entropy_trace():
    from agents import InfoSeeker
    from train.rollout import rollout

    config = EnvConfig(scenario="random", n_agents=3, task="search", max_steps=200,
                       task_params=dict(n_particles=300, bearing_noise=0.1, entropy_threshold=1.0))
    result = rollout(config, InfoSeeker(config, samples=24), [0, 1, 2])
    trace = result.entropy
    assert trace.shape[1] == 3
    for k, episode in enumerate(result.episodes):
        steps = episode["steps"]
        assert not np.isnan(trace[: steps + 1, k]).any() and np.isnan(trace[steps + 1:, k]).all()
        assert episode["final_entropy"] == trace[steps, k]
        assert episode["entropy_decrease"] == pytest.approx(trace[0, k] - trace[steps, k])
        if episode["localised"]:  # the episode ends on localisation, at its last step
            assert episode["time_to_localise"] == pytest.approx(steps * config.dt)
            assert trace[steps, k] <= 1.0 < trace[steps - 1, k]
        else:
            assert episode["time_to_localise"] is None and steps == 200
    localised = [e["localised"] for e in result.episodes]
    assert result.metrics["localised"] == pytest.approx(np.mean(localised))


def test_search_study_writes_its_outputs(tmp_path):
    from train.search_study import main

    out = tmp_path / "study"
    code = main(["--seeds", "0-1", "--max-steps", "40", "--n-agents", "3", "--no-progress", "--out", str(out),
                 "--task-params", '{"n_particles": 200, "bearing_noise": 0.1, "entropy_threshold": 1.0}'])
    assert code == 0
    assert {p.name for p in out.iterdir()} == {"entropy.png", "snapshots.png", "episode.gif", "summary.md", "summary.json"}
    import json

    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["laws"]) == {"none", "robust"}
    assert summary["laws"]["robust"]["violations_total"] == 0
    assert "robust" in summary["verdict"]
    # what made it: in the JSON (the old "command" key kept) and in the page's first lines, once
    made = summary["provenance"]
    assert made["command"].startswith("ca-search --seeds 0-1 --max-steps 40") and made["commit"]
    assert summary["command"].startswith("ca-search --shield none,robust --seeds 0,1 --seed 0")
    assert summary["seeds"] == [0, 1]
    page = (out / "summary.md").read_text().splitlines()
    assert any(f"`{made['command']}` at commit {made['commit'][:7]}" in line for line in page[:8]), page[:8]
    assert not any(line.startswith("Command:") for line in page)


def test_search_study_refuses_bad_parameters(capsys):
    from train.search_study import main

    with pytest.raises(SystemExit) as exit_info:
        main(["--task-params", '{"n_targets": 0}', "--seeds", "0"])
    assert exit_info.value.code == 2
    assert "n_targets" in capsys.readouterr().err


def test_train_takes_the_task(tmp_path, capsys):
    from train.train import parse_args

    args = parse_args(["--task", "search", "--task-params", '{"n_particles": 300}', "--out", str(tmp_path / "run")])
    assert all(config.task == "search" and config.search.n_particles == 300 for config in args.env_configs())
    with pytest.raises(SystemExit) as exit_info:
        parse_args(["--task", "search", "--task-params", '{"credit": "me"}', "--out", str(tmp_path / "run")])
    assert exit_info.value.code == 2 and "credit" in capsys.readouterr().err


def test_bench_core_times_the_search_task():
    from train.bench import bench_core

    rows = bench_core(n_agents=3, batch_sizes=[2], seconds=0.05, task="search")
    assert rows[0]["task"] == "search" and rows[0]["agent_steps_per_s"] > 0


def test_info_seeker_drives_the_pettingzoo_env():
    from agents import InfoSeeker

    env = ca_env.parallel_env(scenario="random", n_agents=3, task="search", task_params=dict(n_particles=200))
    seeker = InfoSeeker(env.config, samples=16).bind(env)
    observations, _ = env.reset(seed=1)
    for _ in range(5):
        actions = seeker.act(observations)
        assert set(actions) == set(env.agents)
        assert all(env.action_space(a).contains(action) for a, action in actions.items())
        observations, *_ = env.step(actions)
