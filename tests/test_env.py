"""The PettingZoo environment: API conformance, determinism, spaces, errors, infos and rewards."""

import dataclasses
import math
import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test

import ca_env
from agents import GoalSeeker, RandomPolicy
from ca_env import SCENARIOS, EnvConfig, SwarmCore, SwarmEnv

#: Small but valid vehicle counts, so that the large default scenarios stay fast.
SMALL_N = {"crossing": 2, "random": 5, "antipodal": 6, "rings": 6, "converging_ring": 6, "line": 4}


def far_apart(n, spacing=50.0):
    return np.stack([spacing * np.arange(n), np.zeros(n)], axis=-1)


# --- PettingZoo API ---------------------------------------------------------------------------


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_parallel_api(scenario):
    env = ca_env.parallel_env(scenario=scenario, n_agents=SMALL_N[scenario], max_steps=80)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(env, num_cycles=100)


@pytest.mark.parametrize("scenario", ["crossing", "random", "rings"])
def test_aec_api(scenario):
    env = ca_env.env(scenario=scenario, n_agents=SMALL_N[scenario], max_steps=40)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        api_test(env, num_cycles=60)


def test_parallel_api_with_default_sizes():
    env = ca_env.parallel_env(scenario="random", max_steps=30)
    assert len(env.possible_agents) == SCENARIOS["random"].default_n_agents
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(env, num_cycles=40)


# --- determinism ------------------------------------------------------------------------------


def _assert_same(a, b, where):
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for key in a:
            _assert_same(a[key], b[key], f"{where}[{key!r}]")
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=where)
        assert a.dtype == b.dtype, where
    else:
        assert type(a) is type(b) and a == b, f"{where}: {a!r} != {b!r}"


@pytest.mark.parametrize("task", ["goal", "search"])
def test_full_episode_determinism(task):
    """Same seed, same seeded actions: identical everything at every one of 300 steps."""
    # The search task's localisation threshold is out of reach, so that it runs all 300 steps too.
    search = dict(n_particles=300, sensing_period=2, entropy_threshold=-10.0)
    config = EnvConfig(scenario="random", n_agents=6, max_steps=500, task=task,
                       task_params=search if task == "search" else {})
    env_a, env_b = ca_env.parallel_env(config), ca_env.parallel_env(config)
    obs_a, info_a = env_a.reset(seed=123)
    obs_b, info_b = env_b.reset(seed=123)
    _assert_same(obs_a, obs_b, "reset observations")
    _assert_same(info_a, info_b, "reset infos")
    rng_a, rng_b = np.random.default_rng(7), np.random.default_rng(7)
    for step in range(300):
        actions_a = {agent: rng_a.uniform(-1, 1, 2).astype(np.float32) for agent in env_a.agents}
        actions_b = {agent: rng_b.uniform(-1, 1, 2).astype(np.float32) for agent in env_b.agents}
        out_a, out_b = env_a.step(actions_a), env_b.step(actions_b)
        for name, a, b in zip(("observations", "rewards", "terminations", "truncations", "infos"), out_a, out_b):
            _assert_same(a, b, f"step {step} {name}")
    assert env_a.agents, "the episode should still be running after 300 steps"


def test_reset_with_the_same_seed_repeats_the_episode_start():
    env = ca_env.parallel_env(scenario="random", n_agents=6)
    first, _ = env.reset(seed=5)
    env.step({a: np.ones(2) for a in env.agents})
    again, _ = env.reset(seed=5)
    _assert_same(first, again, "observations")


def test_different_seeds_give_different_starts():
    env = ca_env.parallel_env(scenario="random", n_agents=6)
    obs_1, _ = env.reset(seed=1)
    obs_2, _ = env.reset(seed=2)
    assert not np.array_equal(np.stack(list(obs_1.values())), np.stack(list(obs_2.values())))


# --- spaces -----------------------------------------------------------------------------------


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
@pytest.mark.parametrize("driver", ["random", "goal"])
def test_observations_stay_in_the_space(scenario, driver):
    config = EnvConfig(scenario=scenario, max_steps=150)  # default N
    env = ca_env.parallel_env(config)
    policy = RandomPolicy(seed=0) if driver == "random" else GoalSeeker.for_config(config)
    observations, _ = env.reset(seed=3)
    steps = 0
    while True:
        for agent, observation in observations.items():
            assert observation.dtype == np.float32
            assert env.observation_space(agent).contains(observation), (agent, steps, observation)
        if not env.agents:
            break
        actions = policy.act(observations)
        for agent, action in actions.items():
            assert env.action_space(agent).contains(action)
        observations, *_ = env.step(actions)
        steps += 1
    assert steps >= 1


def test_observation_layout_and_sensing_mask():
    env = ca_env.parallel_env(scenario="random", n_agents=3, neighbors_observed=3, sensing_radius=5.0,
                              position_scale=10.0, velocity_scale=2.0)
    positions = np.array([[0.0, 0.0], [3.0, 0.0], [20.0, 0.0]])
    velocities = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    goals = np.array([[0.0, 10.0], [3.0, -5.0], [20.0, 4.0]])
    observations, _ = env.reset(seed=0, options={"positions": positions, "velocities": velocities, "goals": goals})
    o = observations["quad_0"]
    assert o.shape == (4 + 5 * 3,)
    np.testing.assert_allclose(o[0:4], [0.0, 1.0, 0.5, 0.0])
    np.testing.assert_allclose(o[4:9], [0.3, 0.0, -0.5, 0.5, 1.0])  # quad_1: seen
    np.testing.assert_array_equal(o[9:14], 0.0)  # quad_2: 20 m away, beyond sensing radius
    np.testing.assert_array_equal(o[14:19], 0.0)  # N - 1 = 2 neighbours only: padding
    np.testing.assert_array_equal(observations["quad_2"][4:], 0.0)  # nobody within 5 m


# --- bad actions ------------------------------------------------------------------------------


@pytest.fixture
def env2():
    env = ca_env.parallel_env(scenario="crossing")
    env.reset(seed=0)
    return env


@pytest.mark.parametrize(
    "action, message",
    [
        ([np.nan, 0.0], "NaN or inf"),
        ([0.0, np.inf], "NaN or inf"),
        ([0.0, -np.inf], "NaN or inf"),
        ([1.0, 0.0, 0.0], "shape"),
        ([[1.0, 0.0]], "shape"),
        (0.5, "shape"),
        ("up", "real numbers"),
    ],
)
def test_bad_actions_raise_naming_the_agent(env2, action, message):
    with pytest.raises(ValueError, match=message) as error:
        env2.step({"quad_0": np.array([0.0, 0.0]), "quad_1": action})
    assert "quad_1" in str(error.value)


@pytest.mark.parametrize("action, message", [
    (np.array([np.nan, 0.0]), "NaN or inf"), (np.array([0.0, np.inf], dtype=np.float32), "NaN or inf"),
    (np.array([True, False]), "real numbers"), (np.array([1.0 + 1j, 0.0]), "real numbers"),
    (np.array([2e6, 0.0]), "refused"), (np.array([1.0, 0.0, 0.0]), "shape"),
])
def test_bad_array_actions_raise_naming_the_agent(env2, action, message):
    # numpy arrays take the stacked fast path of actions_to_array; its refusals still name the agent
    with pytest.raises(ValueError, match=message) as error:
        env2.step({"quad_0": np.array([0.0, 0.0]), "quad_1": action})
    assert "quad_1" in str(error.value)


def test_array_and_list_actions_give_the_same_array(env2):
    rng = np.random.default_rng(0)
    for _ in range(20):
        values = rng.uniform(-3, 3, (2, 2)).astype(rng.choice([np.float32, np.float64]))
        order = ["quad_1", "quad_0"] if rng.uniform() < 0.5 else ["quad_0", "quad_1"]
        fast = env2.actions_to_array({agent: values[int(agent[-1])] for agent in order})
        slow = env2.actions_to_array({agent: values[int(agent[-1])].tolist() for agent in order})
        np.testing.assert_array_equal(fast, slow)
        np.testing.assert_array_equal(fast, values.astype(float))
    partial = env2.actions_to_array({"quad_1": np.array([0.5, -0.5], dtype=np.float32)})
    np.testing.assert_array_equal(partial, [[0.0, 0.0], [0.5, -0.5]])


def test_unknown_agent_raises(env2):
    with pytest.raises(ValueError, match="quad_7"):
        env2.step({"quad_0": [0.0, 0.0], "quad_1": [0.0, 0.0], "quad_7": [0.0, 0.0]})


def test_actions_must_be_a_dict(env2):
    with pytest.raises(ValueError, match="dict"):
        env2.step([[0.0, 0.0], [0.0, 0.0]])


def test_missing_agent_coasts():
    assert "missing from the action dict coasts" in " ".join(SwarmEnv.__doc__.split())
    env = ca_env.parallel_env(scenario="random", n_agents=2, dt=0.1)
    p = np.array([[0.0, 0.0], [10.0, 0.0]])
    v = np.array([[0.0, 0.0], [1.0, -2.0]])
    env.reset(seed=0, options={"positions": p, "velocities": v, "goals": p + 50.0})
    _, _, _, _, infos = env.step({"quad_0": [1.0, 0.0]})
    state = env.physical_state()
    np.testing.assert_array_equal(infos["quad_1"]["acceleration"], [0.0, 0.0])
    np.testing.assert_allclose(state.positions[1], [10.1, -0.2], rtol=1e-15)
    np.testing.assert_array_equal(state.velocities[1], [1.0, -2.0])
    np.testing.assert_allclose(state.velocities[0], [0.17, 0.0], rtol=1e-14)  # quad_0 did accelerate


def test_step_after_the_end_raises():
    env = ca_env.parallel_env(scenario="random", n_agents=2, max_steps=3)
    env.reset(seed=0)
    for _ in range(3):
        _, _, terminations, truncations, _ = env.step({a: [0.0, 0.0] for a in env.agents})
    assert all(truncations.values()) and not any(terminations.values())
    assert env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({"quad_0": [0.0, 0.0], "quad_1": [0.0, 0.0]})
    env.reset(seed=0)  # a reset makes it usable again
    env.step({a: [0.0, 0.0] for a in env.agents})


def test_step_before_reset_raises():
    with pytest.raises(RuntimeError):
        ca_env.parallel_env(scenario="crossing").step({"quad_0": [0, 0], "quad_1": [0, 0]})


# --- bad configurations -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "overrides, field",
    [
        (dict(d_min=0.0), "d_min"),
        (dict(d_min=-1.0), "d_min"),
        (dict(d_min=math.inf), "d_min"),
        (dict(dt=math.nan), "dt"),
        (dict(dt=0), "dt"),
        (dict(n_agents=3, a_max=(1.0, 2.0)), "a_max"),
        (dict(n_agents=2, a_max=(1.0, -2.0)), "a_max"),
        (dict(a_max=0.0), "a_max"),
        (dict(a_max="fast"), "a_max"),
        (dict(n_agents=0), "n_agents"),
        (dict(n_agents=2.5), "n_agents"),
        (dict(n_agents=True), "n_agents"),
        (dict(scenario="nope"), "scenario"),
        (dict(scenario_params={"no_such_param": 1}), "scenario_params"),
        (dict(scenario_params=[("spacing", 3)]), "scenario_params"),
        (dict(scenario="crossing", n_agents=3), "n_agents"),
        (dict(scenario="rings", n_agents=10), "n_agents"),
        (dict(scenario="antipodal", n_agents=1), "n_agents"),
        (dict(max_steps=0), "max_steps"),
        (dict(neighbors_observed=-1), "neighbors_observed"),
        (dict(sensing_radius=0.0), "sensing_radius"),
        (dict(v_max=0.0), "v_max"),
        (dict(goal_tolerance=-0.1), "goal_tolerance"),
        (dict(position_scale=0.0), "position_scale"),
        (dict(velocity_scale=math.nan), "velocity_scale"),
        (dict(reward_goal=-1.0), "reward_goal"),
        (dict(penalty_separation=math.nan), "penalty_separation"),
        (dict(render_mode="ascii"), "render_mode"),
        (dict(render_mode=["rgb_array"]), "render_mode"),
        # every bool field a real bool, every number a real number (not a bool), in range
        (dict(terminate_on_collision="yes"), "terminate_on_collision"),
        (dict(terminate_on_collision=1), "terminate_on_collision"),
        (dict(terminate_on_all_goals=None), "terminate_on_all_goals"),
        (dict(d_min=True), "d_min"),
        (dict(d_min="2"), "d_min"),
        (dict(d_min=2e6), "d_min"),
        (dict(dt=1e4), "dt"),
        (dict(dt=1e-9), "dt"),
        (dict(sensing_radius=True), "sensing_radius"),
        (dict(sensing_radius=math.nan), "sensing_radius"),
        (dict(v_max=math.inf), "v_max"),
        (dict(v_max=True), "v_max"),
        (dict(goal_tolerance=math.inf), "goal_tolerance"),
        (dict(position_scale=math.inf), "position_scale"),
        (dict(max_steps=True), "max_steps"),
        (dict(max_steps=10.0), "max_steps"),
        (dict(neighbors_observed=2.0), "neighbors_observed"),
        (dict(reward_progress=1e300), "reward_progress"),
        (dict(penalty_effort=math.inf), "penalty_effort"),
        (dict(reward_goal=10**400), "reward_goal"),
        (dict(a_max=True), "a_max"),
        (dict(a_max=1e7), "a_max"),
        (dict(a_max=1e-9), "a_max"),
        (dict(n_agents=1, a_max="1"), "a_max"),
        (dict(n_agents=2, a_max=(True, 1.0)), "a_max"),
        (dict(n_agents=2, a_max=(1.0, "2")), "a_max"),
        (dict(n_agents=2, a_max={1.0: 1, 2.0: 2}), "a_max"),
        (dict(scenario=["random"]), "scenario"),
        (dict(start_check="maybe"), "start_check"),
        (dict(start_check=None), "start_check"),
        (dict(scenario_params={1: 2, "x": 3}), "scenario_params"),
    ],
)
def test_invalid_config_names_the_field(overrides, field):
    with pytest.raises(ValueError, match=field):
        EnvConfig(**overrides)
    with pytest.raises(ValueError, match=field):
        ca_env.parallel_env(**overrides)


def test_config_normalises_numbers_and_flags():
    config = EnvConfig(scenario="random", n_agents=np.int64(2), d_min=np.float32(2.5), dt=1, max_steps=np.int32(5),
                       a_max=np.array([1.0, 2.0]), terminate_on_collision=np.bool_(True), sensing_radius=None)
    assert type(config.n_agents) is int and type(config.max_steps) is int
    assert type(config.d_min) is float and config.d_min == 2.5 and type(config.dt) is float
    assert config.a_max == (1.0, 2.0) and config.terminate_on_collision is True
    assert config.sensing_radius == math.inf
    assert EnvConfig(a_max=np.float32(1.5)).a_max == 1.5 and EnvConfig(a_max=np.array(2.0)).a_max == 2.0


def test_start_check_field():
    assert EnvConfig().start_check == "error"
    for value in ("error", "warn", "off"):
        assert EnvConfig(start_check=value).start_check == value
    field = {f.name: f for f in dataclasses.fields(EnvConfig)}["start_check"]
    assert "safety claim does not apply" in field.metadata["help"]
    assert EnvConfig(start_check="off").to_dict()["start_check"] == "off"


def test_every_field_has_help():
    for f in dataclasses.fields(EnvConfig):
        assert f.metadata.get("help"), f.name


def test_replace_rejects_unknown_fields():
    with pytest.raises(ValueError, match="d_mn"):
        EnvConfig().replace(d_mn=3.0)


def test_replace_scenario_takes_its_default_size():
    assert EnvConfig(scenario="crossing").replace(scenario="rings").n_agents == SCENARIOS["rings"].default_n_agents
    assert EnvConfig(scenario="random", n_agents=3).replace(d_min=1.0).n_agents == 3


def test_config_to_dict_is_complete_and_round_trips():
    config = EnvConfig(scenario="random", n_agents=3, a_max=(1.0, 1.5, 2.0), scenario_params={"spacing": 20.0})
    values = config.to_dict()
    assert values["a_max"] == [1.0, 1.5, 2.0] and values["sensing_radius"] is None
    assert EnvConfig(**values) == config


# --- reset options ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "options, message",
    [
        ({"positions": np.zeros((3, 2))}, "shape"),
        ({"positions": far_apart(2)[:, :1]}, "shape"),
        ({"goals": [[0.0, np.nan], [1.0, 1.0]]}, "NaN"),
        ({"velocities": [[0.0, np.inf], [1.0, 1.0]]}, "NaN"),
        ({"positions": [[0.0, 0.0], [1.5, 0.0]]}, "d_min"),
        ({"positions": [["a", "b"], [1.0, 1.0]]}, "numeric"),
        ({"position": far_apart(2)}, "did you mean 'positions'"),
        ({"Goals": far_apart(2)}, "did you mean 'goals'"),
        ({"velocity": far_apart(2)}, "did you mean 'velocities'"),
        ({"positions": far_apart(2) > 10}, "must hold real numbers.*bool"),
        ({"positions": far_apart(2) + 1j}, "must hold real numbers.*complex"),
        ({"positions": [[0.0, 0.0], [1.0]]}, "numeric array"),
        ({"positions": far_apart(2) + 2e9}, r"reset options\['positions'\] has a coordinate of magnitude"),
        ({"velocities": np.full((2, 2), 1e7)}, r"reset options\['velocities'\] has a coordinate of magnitude"),
        ({"goals": np.full((2, 2), 1e300)}, r"reset options\['goals'\]"),
        ({"goals": np.full((2, 2), 10**400)}, r"reset options\['goals'\] must hold real numbers"),
    ],
)
def test_bad_reset_options_raise(options, message):
    env = ca_env.parallel_env(scenario="random", n_agents=2)
    with pytest.raises(ValueError, match=message):
        env.reset(seed=0, options=options)


@pytest.mark.parametrize("options", [[1, 2], "positions", 3, ("positions", np.zeros((2, 2))), np.zeros((2, 2))])
def test_reset_options_must_be_a_mapping(options):
    env = ca_env.parallel_env(scenario="random", n_agents=2)
    with pytest.raises(ValueError, match=f"reset options must be a dict \\(or None\\), got {type(options).__name__}"):
        env.reset(seed=0, options=options)
    with pytest.raises(ValueError, match="reset options must be a dict"):
        SwarmCore(env.config).reset(options=options)


def test_reset_options_replace_the_scenario_and_others_are_ignored():
    env = ca_env.parallel_env(scenario="random", n_agents=2)
    p, g = far_apart(2), far_apart(2) + [0.0, 7.0]
    env.reset(seed=0, options={"positions": p, "goals": g, "unrelated": 1})
    state = env.physical_state()
    np.testing.assert_array_equal(state.positions, p)
    np.testing.assert_array_equal(state.goals, g)


# --- infos and rewards by hand ----------------------------------------------------------------


def test_reset_rejects_vehicles_closer_than_d_min():
    env = ca_env.parallel_env(scenario="random", n_agents=2, d_min=2.0)
    with pytest.raises(ValueError, match="quad_0 and quad_1 are 1.500 m apart"):
        env.reset(options={"positions": [[0.0, 0.0], [1.5, 0.0]]})


def test_infos_by_hand_two_vehicles_closing():
    """2.5 m apart at rest, full acceleration toward each other: d_k = 2.5 - a_max (k dt)^2."""
    a_max, dt, d_min = 1.7, 0.05, 2.0
    env = ca_env.parallel_env(scenario="random", n_agents=2, a_max=a_max, dt=dt, d_min=d_min,
                              penalty_separation=3.0, penalty_effort=0.0, reward_progress=0.0)
    p = np.array([[0.0, 0.0], [2.5, 0.0]])
    goals = np.array([[0.0, 10.0], [2.5, -10.0]])
    _, infos = env.reset(seed=0, options={"positions": p, "velocities": np.zeros((2, 2)), "goals": goals})
    assert infos["quad_0"]["cost"] == 0.0
    assert infos["quad_0"]["min_separation"] == 2.5
    assert infos["quad_1"]["goal_distance"] == 10.0
    first_violation = None
    for k in range(1, 16):
        _, rewards, _, _, infos = env.step({"quad_0": [1.0, 0.0], "quad_1": [-1.0, 0.0]})
        t = k * dt
        shift = 0.5 * a_max * t * t
        distance = 2.5 - 2 * shift
        for agent in ("quad_0", "quad_1"):
            info = infos[agent]
            np.testing.assert_allclose(info["min_separation"], distance, rtol=0, atol=1e-12)
            np.testing.assert_allclose(info["goal_distance"], math.hypot(shift, 10.0), rtol=0, atol=1e-12)
            assert info["cost"] == (1.0 if distance < d_min else 0.0)
            assert rewards[agent] == pytest.approx(-3.0 * info["cost"], abs=1e-12)
            assert info["reached"] is False
        np.testing.assert_allclose(infos["quad_0"]["acceleration"], [a_max, 0.0])
        if first_violation is None and infos["quad_0"]["cost"] == 1.0:
            first_violation = k
    # (k dt)^2 > 0.5 / 1.7 first at k = 11 (0.55 s); at k = 10 the distance is 2.075 m
    assert first_violation == 11


def test_terminate_on_collision():
    env = ca_env.parallel_env(scenario="random", n_agents=2, terminate_on_collision=True)
    env.reset(seed=0, options={"positions": [[0.0, 0.0], [2.5, 0.0]], "velocities": [[2.0, 0.0], [-2.0, 0.0]]})
    for expected in (2.3, 2.1):  # closing at 4 m/s: 0.2 m per step
        _, _, terminations, _, infos = env.step({"quad_0": [0.0, 0.0], "quad_1": [0.0, 0.0]})
        assert infos["quad_0"]["min_separation"] == pytest.approx(expected) and not any(terminations.values())
    _, _, terminations, _, infos = env.step({"quad_0": [0.0, 0.0], "quad_1": [0.0, 0.0]})
    assert infos["quad_0"]["min_separation"] == pytest.approx(1.9)
    assert infos["quad_0"]["cost"] == 1.0 and all(terminations.values())
    assert env.agents == []


def test_reward_by_hand_progress_and_effort():
    env = ca_env.parallel_env(scenario="random", n_agents=1, dt=0.05, a_max=1.7,
                              reward_progress=2.0, reward_goal=10.0, penalty_separation=1.0, penalty_effort=0.1)
    env.reset(options={"positions": [[0.0, 0.0]], "velocities": [[1.0, 0.0]], "goals": [[10.0, 0.0]]})
    _, rewards, terminations, _, infos = env.step({"quad_0": [0.5, 0.0]})
    # a = 0.85 m/s^2: x = 0.05 + 0.85 * 0.05^2 / 2 = 0.0510625 m of progress; effort (0.85/1.7)^2 = 0.25
    assert rewards["quad_0"] == pytest.approx(2.0 * 0.0510625 - 0.1 * 0.25, abs=1e-12)
    assert infos["quad_0"]["goal_distance"] == pytest.approx(10.0 - 0.0510625, abs=1e-12)
    assert infos["quad_0"]["cost"] == 0.0 and math.isinf(infos["quad_0"]["min_separation"])
    assert not terminations["quad_0"]


def test_reward_by_hand_arrival_bonus_once():
    env = ca_env.parallel_env(scenario="random", n_agents=1, dt=0.1, goal_tolerance=0.5, reward_progress=1.0,
                              reward_goal=10.0, penalty_effort=0.0, terminate_on_all_goals=False)
    env.reset(options={"positions": [[0.0, 0.0]], "velocities": [[2.0, 0.0]], "goals": [[0.7, 0.0]]})
    _, rewards, _, _, infos = env.step({"quad_0": [0.0, 0.0]})  # x = 0.2: 0.5 m to go, reached
    assert infos["quad_0"]["reached"] is True
    assert rewards["quad_0"] == pytest.approx(0.2 + 10.0, abs=1e-12)
    _, rewards, _, _, infos = env.step({"quad_0": [0.0, 0.0]})  # x = 0.4: no second bonus
    assert infos["quad_0"]["reached"] is True
    assert rewards["quad_0"] == pytest.approx(0.2, abs=1e-12)


def test_all_goals_reached_terminates():
    env = ca_env.parallel_env(scenario="random", n_agents=1, dt=0.1, goal_tolerance=0.5)
    env.reset(options={"positions": [[0.0, 0.0]], "velocities": [[2.0, 0.0]], "goals": [[0.7, 0.0]]})
    _, _, terminations, truncations, _ = env.step({"quad_0": [0.0, 0.0]})
    assert terminations == {"quad_0": True} and truncations == {"quad_0": False}
    assert env.agents == []


def test_global_state_and_render_modes():
    env = ca_env.parallel_env(scenario="random", n_agents=3)
    env.reset(seed=0)
    state = env.state()
    s = env.physical_state()
    assert state.shape == (18,) and state.dtype == np.float32
    np.testing.assert_allclose(state.reshape(3, 6), np.concatenate([s.positions, s.velocities, s.goals], axis=-1), rtol=1e-6)
    assert env.render() is None  # render_mode None
    assert env.metadata["render_fps"] == 20
    # physical_state returns copies: mutating them does not move the vehicles
    s.positions[:] = 0.0
    assert not np.array_equal(env.physical_state().positions, s.positions)
