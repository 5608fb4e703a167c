"""Contract tests of the SB3 VecEnv adapter (ca_env/sb3.py).

``stable_baselines3.common.env_checker.check_env`` checks gym envs, not VecEnvs, so
these tests check SB3's documented VecEnv contract (base_vec_env.py, dummy_vec_env.py)
directly, and cross-check every row against the PettingZoo env for the same seeds.
"""

import math

import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import VecEnv

import ca_env
from ca_env import EnvConfig, SwarmCore
from ca_env.episode import SHIELD_INFO_KEYS
from ca_env.sb3 import EPISODE_STATS_KEYS, SwarmVecEnv
from shield import Shield
from shield.result import ShieldResult

ROW_KEYS = {"cost", "min_separation", "goal_distance", "reached", "acceleration", "TimeLimit.truncated"}


def small_config(**changes):
    values = dict(scenario="random", n_agents=3, max_steps=5, terminate_on_all_goals=False)
    values.update(changes)
    return EnvConfig(**values)


def random_actions(rng, env):
    return rng.uniform(-1.2, 1.2, size=(env.num_envs, 2)).astype(np.float32)


# --- spaces, shapes, dtypes --------------------------------------------------------------------


def test_spaces_match_the_pettingzoo_env():
    config = EnvConfig(scenario="random", n_agents=5, neighbors_observed=3)
    env = SwarmVecEnv(config, n_envs=4)
    assert isinstance(env, VecEnv)
    assert env.num_envs == 20
    pz = ca_env.parallel_env(config)
    assert env.observation_space == pz.observation_space("quad_0")
    assert env.observation_space.dtype == np.float32
    assert env.action_space == spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)


def test_reset_and_step_shapes_and_dtypes():
    config = small_config(n_agents=4)
    env = SwarmVecEnv(config, n_envs=3, seed=0)
    obs = env.reset()
    d = config.observation_size
    assert obs.shape == (12, d) and obs.dtype == np.float32
    assert all(env.observation_space.contains(o) for o in obs)
    obs, rewards, dones, infos = env.step(random_actions(np.random.default_rng(0), env))
    assert obs.shape == (12, d) and obs.dtype == np.float32
    assert rewards.shape == (12,) and rewards.dtype == np.float32
    assert dones.shape == (12,) and dones.dtype == np.bool_
    assert isinstance(infos, list) and len(infos) == 12
    for info in infos:
        assert set(info) == ROW_KEYS
        assert isinstance(info["cost"], float) and isinstance(info["reached"], bool)
        assert info["TimeLimit.truncated"] is False
    assert not dones.any()


def test_step_before_reset_raises():
    env = SwarmVecEnv(small_config(), n_envs=2)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((env.num_envs, 2), dtype=np.float32))


# --- dones, auto-reset, terminal observations -----------------------------------------------------


def test_truncation_auto_resets_with_terminal_observation():
    config = small_config(n_agents=3, max_steps=5)
    env = SwarmVecEnv(config, n_envs=2, seed=7)
    obs = env.reset()
    reference = SwarmCore(config, batch_size=2)
    reference.reset(seeds=[7, 8])
    np.testing.assert_array_equal(obs, reference.observe().reshape(6, -1))
    rng = np.random.default_rng(1)
    returns = np.zeros(6)
    for step in range(1, 6):
        actions = random_actions(rng, env)
        obs, rewards, dones, infos = env.step(actions)
        expected = reference.step(reference.commanded_accelerations(actions.astype(float).reshape(2, 3, 2)))
        returns += rewards
        if step < 5:
            assert not dones.any()
            np.testing.assert_array_equal(obs, expected.observations.reshape(6, -1))
            assert all("terminal_observation" not in info and "episode" not in info for info in infos)
    assert dones.all()
    terminal = np.stack([info["terminal_observation"] for info in infos])
    assert terminal.dtype == np.float32 and terminal.shape == obs.shape
    np.testing.assert_array_equal(terminal, expected.observations.reshape(6, -1))
    assert not np.array_equal(terminal, obs)
    # the returned observation starts the next episode, drawn from the same generators
    reference.reset(indices=[0, 1])
    np.testing.assert_array_equal(obs, reference.observe().reshape(6, -1))
    assert all(info["TimeLimit.truncated"] is True for info in infos)
    for row, info in enumerate(infos):
        episode = info["episode"]
        assert set(episode) == {"r", "l", "t"}
        assert episode["l"] == 5 and episode["t"] >= 0
        assert episode["r"] == pytest.approx(returns[row], abs=1e-4)
    assert set(infos[0]["episode_stats"]) == set(EPISODE_STATS_KEYS) | {"certified_start"}
    assert "episode_stats" in infos[3]
    assert all("episode_stats" not in infos[row] for row in (1, 2, 4, 5))
    # the next episode counts from zero again
    _, _, dones, _ = env.step(np.zeros((6, 2), dtype=np.float32))
    assert not dones.any()


def test_termination_is_not_a_time_limit():
    # every goal is within tolerance from the start: terminated after the first step
    config = small_config(goal_tolerance=1e6, terminate_on_all_goals=True, max_steps=5)
    env = SwarmVecEnv(config, n_envs=2, seed=0)
    env.reset()
    _, _, dones, infos = env.step(np.zeros((env.num_envs, 2), dtype=np.float32))
    assert dones.all()
    assert all(info["TimeLimit.truncated"] is False for info in infos)
    assert all("terminal_observation" in info for info in infos)
    assert infos[0]["episode_stats"]["goals_reached"] == 1.0


def test_terminated_and_truncated_together_is_not_a_time_limit():
    config = small_config(goal_tolerance=1e6, terminate_on_all_goals=True, max_steps=1)
    env = SwarmVecEnv(config, n_envs=1, seed=0)
    env.reset()
    _, _, dones, infos = env.step(np.zeros((env.num_envs, 2), dtype=np.float32))
    assert dones.all()
    assert all(info["TimeLimit.truncated"] is False for info in infos)


def test_copies_finish_independently():
    # copy 0's vehicles start on their goals (terminated at once), copy 1's do not
    config = small_config(n_agents=2, goal_tolerance=0.5, terminate_on_all_goals=True, max_steps=50)
    env = SwarmVecEnv(config, n_envs=2, seed=3)
    positions = [[0.0, 0.0], [5.0, 0.0]]
    env.set_options([{"positions": positions, "goals": positions}] * 2 + [{}] * 2)
    first = env.reset()
    obs, _, dones, infos = env.step(np.zeros((4, 2), dtype=np.float32))
    np.testing.assert_array_equal(dones, [True, True, False, False])
    assert "terminal_observation" in infos[0] and "terminal_observation" not in infos[2]
    assert "episode_stats" in infos[0] and "episode_stats" not in infos[2]
    assert infos[0]["episode"]["l"] == 1
    # options were used once: copy 0 restarts from the scenario, not from the options
    assert not np.array_equal(obs[:2], first[:2])


def test_episode_stats_count_violations():
    config = small_config(n_agents=2, max_steps=5, d_min=2.0)
    env = SwarmVecEnv(config, n_envs=1, seed=0)
    options = {"positions": [[0.0, 0.0], [2.1, 0.0]], "velocities": [[1.0, 0.0], [-1.0, 0.0]], "goals": [[9.0, 0.0], [-9.0, 0.0]]}
    env.set_options(options)
    env.reset()
    reference = SwarmCore(config, batch_size=1)
    reference.reset(options=options)
    pair_steps, separations = 0, []
    for _ in range(5):
        _, _, dones, infos = env.step(np.zeros((2, 2), dtype=np.float32))
        out = reference.step(np.zeros((1, 2, 2)))
        pair_steps += int(out.violating_pairs[0])
        separations.append(out.min_separation.min())
    assert dones.all() and pair_steps > 0
    stats = infos[0]["episode_stats"]
    assert stats["violations"] == pair_steps
    assert stats["violations_per_1000_agent_steps"] == pytest.approx(1000 * pair_steps / (5 * 2))
    assert stats["min_separation"] == pytest.approx(min([2.1] + separations))  # the start counts too
    assert stats["intervention_rate"] == 0.0 and stats["mean_correction"] == 0.0
    assert stats["steps"] == 5
    assert env.mean_episode_stats()["violations"] == pair_steps


# --- seeding --------------------------------------------------------------------------------------


def run(env, n_steps, seed=0):
    rng = np.random.default_rng(seed)
    trace = [env.reset()]
    for _ in range(n_steps):
        obs, rewards, dones, _ = env.step(random_actions(rng, env))
        trace += [obs, rewards, dones]
    return trace


def test_same_seed_same_trajectories():
    config = small_config(n_agents=4, max_steps=20)
    a = run(SwarmVecEnv(config, n_envs=3, seed=5), 50)
    b = run(SwarmVecEnv(config, n_envs=3, seed=5), 50)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    c = run(SwarmVecEnv(config, n_envs=3, seed=6), 50)
    assert not np.array_equal(a[0], c[0])


def test_seed_method_seeds_each_copy_and_is_used_once():
    config = small_config(n_agents=3)
    env = SwarmVecEnv(config, n_envs=2)
    seeds = env.seed(10)
    assert seeds == [10, 10, 10, 11, 11, 11]
    obs = env.reset()
    reference = SwarmCore(config, batch_size=2)
    reference.reset(seeds=[10, 11])
    np.testing.assert_array_equal(obs, reference.observe().reshape(6, -1))
    # copies get different seeds, hence different episodes
    assert not np.array_equal(obs[:3], obs[3:])
    # the seed was cleared: the next reset continues the generators
    reference.reset()
    np.testing.assert_array_equal(env.reset(), reference.observe().reshape(6, -1))
    assert env.seed() != env.seed()  # None draws a fresh base seed


# --- agreement with the PettingZoo env ------------------------------------------------------------


@pytest.mark.parametrize("task", ["goal", "search"])
def test_rows_equal_the_pettingzoo_env(task):
    config = EnvConfig(scenario="random", n_agents=4, max_steps=12, goal_tolerance=1.0, task=task,
                       task_params=dict(n_particles=200, sensing_period=2) if task == "search" else {})
    n_envs, seed, n = 3, 11, 4
    adapter = SwarmVecEnv(config, n_envs=n_envs, seed=seed)
    envs = [ca_env.parallel_env(config) for _ in range(n_envs)]
    agents = config.agent_ids
    obs = adapter.reset()
    for b, env in enumerate(envs):
        observations, _ = env.reset(seed=seed + b)
        np.testing.assert_array_equal(obs[b * n : (b + 1) * n], np.stack([observations[a] for a in agents]))
    rng = np.random.default_rng(2)
    episodes_ended = 0
    for _ in range(30):
        actions = random_actions(rng, adapter)
        obs, rewards, dones, infos = adapter.step(actions)
        for b, env in enumerate(envs):
            rows = slice(b * n, (b + 1) * n)
            o, r, term, trunc, info = env.step({a: actions[b * n + i] for i, a in enumerate(agents)})
            done = term[agents[0]] or trunc[agents[0]]
            assert all(dones[rows] == done)
            np.testing.assert_allclose(rewards[rows], [r[a] for a in agents], rtol=1e-6, atol=1e-6)
            for i, a in enumerate(agents):
                row = infos[b * n + i]
                for key in ("cost", "min_separation", "goal_distance", "reached"):
                    assert row[key] == info[a][key], key
                assert row["TimeLimit.truncated"] == (trunc[a] and not term[a])
            pz_obs = np.stack([o[a] for a in agents])
            if done:
                episodes_ended += 1
                np.testing.assert_array_equal(np.stack([infos[b * n + i]["terminal_observation"] for i in range(n)]), pz_obs)
                o, _ = env.reset()
                pz_obs = np.stack([o[a] for a in agents])
            np.testing.assert_array_equal(obs[rows], pz_obs)
    assert episodes_ended >= n_envs


# --- actions and validation -----------------------------------------------------------------------


def test_nan_action_raises_naming_the_row():
    env = SwarmVecEnv(small_config(n_agents=3), n_envs=2, seed=0)
    env.reset()
    actions = np.zeros((6, 2), dtype=np.float32)
    actions[4, 1] = np.nan
    with pytest.raises(ValueError, match=r"row 4 \(copy 1, agent quad_1\)"):
        env.step(actions)
    actions[4, 1] = np.inf
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step_async(actions)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((5, 2), dtype=np.float32))
    with pytest.raises(RuntimeError, match="step_async"):
        env.step_wait()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n_envs": 0}, "n_envs"),
        ({"n_envs": -2}, "n_envs"),
        ({"n_envs": 1.5}, "n_envs"),
        ({"n_envs": True}, "n_envs"),
        ({"shield": "robust"}, "shield callable"),
        ({"shield": 3}, "shield callable"),
        ({"intervention_penalty": -0.1}, "intervention_penalty"),
        ({"intervention_penalty": math.nan}, "intervention_penalty"),
        ({"intervention_penalty": math.inf}, "intervention_penalty"),
        ({"intervention_penalty": "1"}, "intervention_penalty"),
        ({"seed": 1.5}, "seed"),
    ],
)
def test_constructor_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SwarmVecEnv(small_config(), **kwargs)


def test_config_must_be_an_envconfig():
    with pytest.raises(TypeError, match="EnvConfig"):
        SwarmVecEnv({"scenario": "random"})


# --- attribute access -----------------------------------------------------------------------------


def test_get_set_attr_env_method_env_is_wrapped():
    config = small_config(n_agents=2)
    env = SwarmVecEnv(config, n_envs=3)
    assert env.get_attr("config") == [config] * 6
    assert env.get_attr("shield", indices=[0, 5]) == [None, None]
    assert env.get_attr("render_mode", indices=2) == [None]
    assert env.has_attr("config") and not env.has_attr("no_such_thing")
    with pytest.raises(AttributeError, match="no public attribute 'no_such_thing'"):
        env.get_attr("no_such_thing")
    with pytest.raises(AttributeError):
        env.get_attr("_actions")
    with pytest.raises(IndexError):
        env.get_attr("config", indices=[6])

    env.set_attr("intervention_penalty", 0.25)
    assert env.intervention_penalty == 0.25 and env.get_attr("intervention_penalty") == [0.25] * 6
    with pytest.raises(ValueError, match="intervention_penalty"):
        env.set_attr("intervention_penalty", -1.0)
    with pytest.raises(ValueError, match="shared by all"):
        env.set_attr("intervention_penalty", 0.5, indices=[0])
    with pytest.raises(AttributeError, match="read-only"):
        env.set_attr("config", small_config())
    with pytest.raises(AttributeError):
        env.set_attr("no_such_thing", 1)

    assert env.env_method("mean_episode_stats") == [{}] * 6
    assert env.env_method("seed", 4, indices=[1]) == [[4, 4, 5, 5, 6, 6]]
    with pytest.raises(AttributeError, match="no public method 'render_frame'"):
        env.env_method("render_frame")
    with pytest.raises(AttributeError, match="not a method"):
        env.env_method("config")

    assert env.env_is_wrapped(Monitor) == [False] * 6
    assert env.env_is_wrapped(Monitor, indices=3) == [False]


def test_render_without_render_mode_is_none():
    env = SwarmVecEnv(small_config(), n_envs=2, seed=0)
    env.reset()
    assert env.render() is None
    env.close()


def test_render_rgb_array_draws_copy_0():
    pytest.importorskip("ca_env.rendering")
    env = SwarmVecEnv(small_config(render_mode="rgb_array"), n_envs=2, seed=0)
    assert env.render_mode == "rgb_array"
    env.reset()
    env.step(np.zeros((env.num_envs, 2), dtype=np.float32))
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.ndim == 3 and frame.shape[-1] == 3 and frame.dtype == np.uint8
    assert len(env.get_images()) == 1
    env.close()


def test_render_shows_the_shield_of_copy_0():
    config = small_config(scenario="antipodal", n_agents=4, max_steps=400, render_mode="rgb_array",
                          scenario_params={"radius": 5.0})
    env = SwarmVecEnv(config, n_envs=1, seed=0, shield=Shield.for_config("robust", config))
    observations = env.reset()
    plain = env.render()
    toward_goal = observations[:, 0:2] / np.linalg.norm(observations[:, 0:2], axis=-1, keepdims=True)
    for _ in range(100):
        _, _, _, infos = env.step(toward_goal.astype(np.float32))
        if any(info["shield_active"] for info in infos):
            break
    assert any(info["shield_active"] for info in infos)
    frame = env.render()
    red = lambda f: np.count_nonzero((f[..., 0] > 180) & (f[..., 1] < 80) & (f[..., 2] < 80))  # noqa: E731
    assert red(frame) > red(plain)
    env.close()


# --- shield and intervention penalty --------------------------------------------------------------


def test_law_none_flies_like_no_shield():
    config = small_config(n_agents=4, max_steps=10)
    a = run(SwarmVecEnv(config, n_envs=2, seed=1), 25)
    passthrough = Shield.for_config("none", config)
    b = run(SwarmVecEnv(config, n_envs=2, seed=1, shield=passthrough, intervention_penalty=3.0), 25)
    for x, y in zip(a, b):  # law "none" projects once more: equal up to rounding
        np.testing.assert_allclose(x, y, rtol=1e-6, atol=1e-9)
    env = SwarmVecEnv(config, n_envs=2, seed=1)
    env.reset()
    _, _, _, infos = env.step(np.zeros((8, 2), dtype=np.float32))
    assert all(set(info) == ROW_KEYS for info in infos)
    env = SwarmVecEnv(config, n_envs=2, seed=1, shield=passthrough)
    env.reset()
    _, _, _, infos = env.step(np.zeros((8, 2), dtype=np.float32))
    assert all(set(info) == ROW_KEYS | set(SHIELD_INFO_KEYS) and not info["shield_active"] for info in infos)
    with pytest.raises(KeyError, match="shield_active"):  # the nested form of earlier versions is refused
        infos[0]["shield"]


def test_intervention_penalty_subtracts_correction():
    """A fake shield that sets agent 0's acceleration to zero: correction = |commanded|."""
    calls = []

    def fake_shield(positions, velocities, nominal, a_max):
        calls.append(dict(shape=nominal.shape, a_max=np.array(a_max)))
        active = np.zeros(nominal.shape[:-1], dtype=bool)
        active[..., 0] = True  # only agent 0 of each copy is overridden
        applied = nominal.copy()
        applied[..., 0, :] = 0.0
        return ShieldResult(applied, active, active.astype(np.int64), nominal)

    config = small_config(n_agents=3, max_steps=4, a_max=(1.0, 2.0, 3.0))
    penalty = 0.7
    env = SwarmVecEnv(config, n_envs=2, seed=4, shield=fake_shield, intervention_penalty=penalty)
    env.reset()
    reference = SwarmCore(config, batch_size=2)
    reference.reset(seeds=[4, 5])
    rng = np.random.default_rng(0)
    corrections = []
    for _ in range(4):
        actions = random_actions(rng, env)
        _, rewards, dones, infos = env.step(actions)
        commanded = reference.commanded_accelerations(actions.astype(float).reshape(2, 3, 2))
        correction = np.linalg.norm(commanded, axis=-1) * np.array([1.0, 0.0, 0.0])
        applied = commanded.copy()
        applied[:, 0] = 0.0
        expected = reference.step(applied)
        np.testing.assert_allclose(rewards, (expected.rewards - penalty * correction).ravel(), rtol=1e-5, atol=1e-6)
        assert [info["shield_active"] for info in infos] == [True, False, False] * 2
        np.testing.assert_allclose([info["shield_correction"] for info in infos], correction.ravel(), atol=1e-12)
        np.testing.assert_allclose(np.stack([info["shield_applied"] for info in infos]), applied.reshape(-1, 2))
        np.testing.assert_allclose(np.stack([info["acceleration"] for info in infos]), applied.reshape(-1, 2))
        corrections.append(correction)
    assert dones.all()
    call = calls[0]
    assert call["shape"] == (2, 3, 2)
    np.testing.assert_array_equal(call["a_max"], [[1.0, 2.0, 3.0]] * 2)
    stats = infos[3]["episode_stats"]
    assert stats["intervention_rate"] == pytest.approx(1 / 3)
    assert stats["mean_correction"] == pytest.approx(np.sum(np.array(corrections)[:, 1]) / (4 * 3))


def test_penalty_is_ignored_without_shield():
    config = small_config(n_agents=3)
    a = run(SwarmVecEnv(config, n_envs=2, seed=9), 8)
    b = run(SwarmVecEnv(config, n_envs=2, seed=9, intervention_penalty=10.0), 8)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


# --- training smoke run ---------------------------------------------------------------------------


@pytest.mark.slow
def test_ppo_learns_without_error():
    import torch
    from stable_baselines3 import PPO

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # a tiny MLP: extra threads only contend on a small machine
    try:
        env = SwarmVecEnv(EnvConfig(scenario="antipodal", n_agents=4, max_steps=50), n_envs=2, seed=0)
        model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, device="cpu", seed=0, verbose=0)
        model.learn(256)
    finally:
        torch.set_num_threads(threads)
    assert len(model.ep_info_buffer) > 0
    assert all(set(info) == {"r", "l", "t"} and info["l"] == 50 for info in model.ep_info_buffer)
    assert len(env.episode_stats_buffer) > 0
