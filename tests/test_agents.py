"""Scripted policies: the goal seeker, the pursuer, random and zero, and make_policy."""

import math

import numpy as np
import pytest

import ca_env
from agents import GoalSeeker, Pursuer, RandomPolicy, ZeroPolicy, make_policy
from ca_env import EnvConfig


def run_to_end(env, policy, seed=0, options=None):
    observations, _ = env.reset(seed=seed, options=options)
    infos, steps = {}, 0
    while env.agents:
        observations, _, _, _, infos = env.step(policy.act(observations))
        steps += 1
    return infos, steps


@pytest.mark.parametrize("a_max", [1.7, 0.6])
def test_goal_seeker_brings_a_single_vehicle_to_its_goal(a_max):
    config = EnvConfig(scenario="random", n_agents=1, a_max=a_max, max_steps=2000)
    env = ca_env.parallel_env(config)
    options = {"positions": [[0.0, 0.0]], "velocities": [[1.0, 2.0]], "goals": [[15.0, -8.0]]}
    infos, steps = run_to_end(env, GoalSeeker.for_config(config), options=options)
    assert infos["quad_0"]["reached"] is True
    assert infos["quad_0"]["goal_distance"] <= config.goal_tolerance
    assert steps < config.max_steps  # terminated on arrival, not truncated


def test_goal_seeker_reaches_every_goal_of_a_sparse_random_swarm():
    config = EnvConfig(scenario="random", n_agents=4, a_max=(1.0, 1.7, 2.5, 0.8), max_steps=2000,
                       scenario_params={"spacing": 40.0})
    env = ca_env.parallel_env(config)
    infos, steps = run_to_end(env, GoalSeeker.for_config(config), seed=3)
    assert all(info["reached"] for info in infos.values())
    assert steps < config.max_steps


def test_goal_seeker_settles_at_the_goal():
    """It stops there (PD with damping), rather than flying through."""
    config = EnvConfig(scenario="random", n_agents=1, max_steps=1200, terminate_on_all_goals=False)
    env = ca_env.parallel_env(config)
    policy = GoalSeeker.for_config(config)
    observations, _ = env.reset(options={"positions": [[0.0, 0.0]], "goals": [[-20.0, 5.0]]})
    while env.agents:
        observations, *_ = env.step(policy.act(observations))
    state = env.physical_state()
    assert np.linalg.norm(state.positions[0] - state.goals[0]) < 0.05
    assert np.linalg.norm(state.velocities[0]) < 0.05


def test_goal_seeker_cruise_speed_and_direction():
    policy = GoalSeeker(position_scale=10.0, velocity_scale=3.0, a_max=1.7)
    observation = np.zeros(4)
    observation[0:2] = [3.0, 4.0]  # goal 50 m away along (0.6, 0.8), at rest
    action = policy.act_array(observation)
    # set-point saturates at 3 m/s; a = 1.2 * 3 = 3.6 > a_max: full acceleration toward the goal
    np.testing.assert_allclose(action, [0.6, 0.8], rtol=1e-12)
    observation[0:2] = [0.0, 0.1]  # 1 m away, at rest: a = 1.2 * 0.5 * 1 = 0.6 m/s^2
    np.testing.assert_allclose(policy.act_array(observation), [0.0, 0.6 / 1.7], rtol=1e-12)


@pytest.mark.parametrize("policy", [GoalSeeker(), Pursuer(), RandomPolicy(0), ZeroPolicy()], ids=lambda p: type(p).__name__)
def test_action_norms_at_most_one(policy):
    rng = np.random.default_rng(0)
    observations = rng.normal(scale=30.0, size=(50, 7, 24))
    observations[..., 8::5] = rng.integers(0, 2, size=observations[..., 8::5].shape)
    actions = policy.act_array(observations)
    assert actions.shape == (50, 7, 2)
    assert np.all(np.isfinite(actions))
    assert np.all(np.linalg.norm(actions, axis=-1) <= 1.0 + 1e-12)


def test_act_returns_float32_actions_in_the_space():
    env = ca_env.parallel_env(scenario="random", n_agents=5)
    observations, _ = env.reset(seed=0)
    for policy in (GoalSeeker(), Pursuer(), RandomPolicy(0), ZeroPolicy()):
        actions = policy.act(observations)
        assert set(actions) == set(observations)
        for agent, action in actions.items():
            assert action.dtype == np.float32 and env.action_space(agent).contains(action)
        assert policy.act({}) == {}


def test_pursuer_points_at_the_nearest_neighbour():
    env = ca_env.parallel_env(scenario="random", n_agents=3)
    positions = np.array([[0.0, 0.0], [3.0, 4.0], [10.0, 0.0]])
    observations, _ = env.reset(options={"positions": positions})
    actions = Pursuer().act(observations)
    np.testing.assert_allclose(actions["quad_0"], [0.6, 0.8], rtol=1e-6)  # quad_1, 5 m away
    np.testing.assert_allclose(actions["quad_1"], [-0.6, -0.8], rtol=1e-6)  # quad_0, 5 m (quad_2: 8.06 m)
    np.testing.assert_allclose(actions["quad_2"], np.array([-7.0, 4.0]) / math.hypot(7.0, 4.0), rtol=1e-6)
    _, _, _, _, infos = env.step(actions)
    np.testing.assert_allclose(np.linalg.norm(infos["quad_0"]["acceleration"]), 1.7, rtol=1e-6)


def test_pursuer_without_a_visible_neighbour_does_nothing():
    env = ca_env.parallel_env(scenario="random", n_agents=2, sensing_radius=3.0)
    observations, _ = env.reset(options={"positions": [[0.0, 0.0], [10.0, 0.0]]})
    assert all(np.array_equal(a, [0.0, 0.0]) for a in Pursuer().act(observations).values())
    blind = ca_env.parallel_env(scenario="random", n_agents=2, neighbors_observed=0)
    observations, _ = blind.reset(seed=0)
    assert all(np.array_equal(a, [0.0, 0.0]) for a in Pursuer().act(observations).values())


def test_random_policy_reproducible_from_its_seed():
    observations = np.zeros((4, 3, 24))
    a, b, c = RandomPolicy(9), RandomPolicy(9), RandomPolicy(10)
    first_a, first_b = a.act_array(observations), b.act_array(observations)
    np.testing.assert_array_equal(first_a, first_b)
    np.testing.assert_array_equal(a.act_array(observations), b.act_array(observations))
    assert not np.array_equal(first_a, c.act_array(observations))
    assert not np.array_equal(first_a, a.act_array(observations))  # a stream, not a constant


def test_random_policy_uniform_in_the_disk():
    actions = RandomPolicy(0).act_array(np.zeros((20000, 4)))
    r2 = np.sum(actions**2, axis=-1)
    assert r2.max() <= 1.0
    assert abs(r2.mean() - 0.5) < 0.01  # E|a|^2 = 1/2 for the uniform disk
    np.testing.assert_allclose(actions.mean(axis=0), 0.0, atol=0.02)


def test_zero_policy():
    np.testing.assert_array_equal(ZeroPolicy().act_array(np.ones((3, 2, 9))), np.zeros((3, 2, 2)))


def test_make_policy_by_name():
    config = EnvConfig(scenario="random", n_agents=3, a_max=(1.0, 2.0, 3.0))
    assert isinstance(make_policy("goal", config), GoalSeeker)
    assert isinstance(make_policy("pursuer", config), Pursuer)
    assert isinstance(make_policy("zero", config), ZeroPolicy)
    observations = np.zeros((3, config.observation_size))
    np.testing.assert_array_equal(make_policy("random", config, seed=4).act_array(observations),
                                  RandomPolicy(4).act_array(observations))
    # the heterogeneous bound normalises each vehicle's action by its own a_max
    observations[:, 1] = 0.1  # 1 m away along +y, at rest: 0.6 m/s^2 wanted
    np.testing.assert_allclose(make_policy("goal", config).act_array(observations)[:, 1], [0.6, 0.3, 0.2])


def test_make_policy_unknown_name_raises():
    with pytest.raises(ValueError, match="unknown policy 'greedy'"):
        make_policy("greedy", EnvConfig())


def test_make_policy_missing_model_raises(tmp_path):
    with pytest.raises(FileNotFoundError, match="no model file"):
        make_policy(str(tmp_path / "model.zip"), EnvConfig())
