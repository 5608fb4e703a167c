"""ShieldWrapper: PettingZoo conformance, its infos, and the same trajectory as the batched path."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, state_test

import ca_env
from agents import GoalSeeker, Pursuer
from ca_env import EnvConfig
from ca_env.episode import SHIELD_INFO_KEYS, nested_shield_info
from ca_env.sb3 import SwarmVecEnv
from shield import Shield, ShieldWrapper
from train.rollout import rollout

SHIELD_KEYS = {"active", "proposed", "applied", "correction", "threats"}
LAW_SCENES = [("robust", "antipodal", 6), ("many-vehicle", "antipodal", 6), ("two-vehicle", "crossing", 2)]


@pytest.mark.parametrize("law, scenario, n", LAW_SCENES)
def test_parallel_api_on_the_wrapped_env(law, scenario, n):
    env = ShieldWrapper(ca_env.parallel_env(scenario=scenario, n_agents=n, max_steps=40), law)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(env, num_cycles=60)


def test_state_space_and_state_test():
    config = EnvConfig(scenario="antipodal", n_agents=4, max_steps=30)
    parallel = ca_env.parallel_env(config)
    assert parallel.state_space.shape == (24,)
    state_test(ca_env.env(config), ca_env.parallel_env(config), num_cycles=20)
    parallel.reset(seed=0)
    assert parallel.state_space.contains(parallel.state())


@pytest.mark.parametrize("law, scenario, n", LAW_SCENES)
def test_shield_infos(law, scenario, n):
    env = ShieldWrapper(ca_env.parallel_env(scenario=scenario, n_agents=n, max_steps=120), law)
    observations, _ = env.reset(seed=2)
    policy = Pursuer()  # aims every vehicle at its neighbour: the shield must act
    a_max = env.unwrapped.physical_state().a_max
    active_steps = np.zeros(n, dtype=int)
    steps = 0
    overridden = False
    while env.agents:
        observations, _, _, _, infos = env.step(policy.act(observations))
        steps += 1
        for agent, info in infos.items():
            i = env.unwrapped.possible_agents.index(agent)
            assert set(SHIELD_INFO_KEYS) <= set(info)
            assert isinstance(info["shield_active"], bool) and isinstance(info["shield_threats"], int)
            assert info["shield_proposed"].shape == info["shield_applied"].shape == (2,)
            assert np.linalg.norm(info["shield_applied"]) <= a_max[i] * (1 + 1e-9)
            assert info["shield_correction"] == pytest.approx(
                np.linalg.norm(info["shield_applied"] - info["shield_proposed"]))
            np.testing.assert_allclose(info["acceleration"], info["shield_applied"], atol=1e-12)
            if not info["shield_active"]:
                np.testing.assert_array_equal(info["shield_applied"], info["shield_proposed"])
            active_steps[i] += info["shield_active"]
            overridden |= info["shield_active"]
    assert overridden
    episode = env.unwrapped.last_episode  # the metrics left the infos (docs/infos.md)
    assert episode["steps"] == steps and episode["agent_active_steps"] == active_steps.tolist()
    np.testing.assert_allclose(episode["agent_intervention_rate"], active_steps / steps)
    assert episode["intervention_rate"] == pytest.approx(active_steps.sum() / (steps * n))
    for info in infos.values():  # the nested form is refused, naming the new keys
        with pytest.raises(KeyError, match="shield_active.*nested_shield_info"):
            info["shield"]
        with pytest.raises(KeyError, match="last_episode"):
            info["episode"]
        assert info.get("episode") is None  # libraries probe for an episode record: that must not fail


@pytest.mark.parametrize("law", ["robust", "many-vehicle"])
def test_wrapper_flies_exactly_the_batched_trajectory(law):
    config = EnvConfig(scenario="antipodal", n_agents=6, max_steps=200)
    policy = GoalSeeker.for_config(config)
    batched = rollout(config, policy, [7], law=law, record=True)
    env = ShieldWrapper(ca_env.parallel_env(config), law)
    observations, _ = env.reset(seed=7)
    agents = list(env.unwrapped.possible_agents)
    positions = [env.unwrapped.physical_state().positions]
    active = []
    while env.agents:
        # the same float64 actions the batched path computes from the same observations
        actions = policy.act_array(np.stack([observations[a] for a in agents]))
        observations, _, _, _, infos = env.step({a: actions[k] for k, a in enumerate(agents)})
        positions.append(env.unwrapped.physical_state().positions)
        active.append([infos[a]["shield_active"] for a in agents])
    steps = batched.episodes[0]["steps"]
    assert len(positions) == steps + 1
    np.testing.assert_array_equal(np.stack(positions), batched.record.positions[: steps + 1, 0])
    np.testing.assert_array_equal(np.array(active), batched.record.active[:steps, 0])
    assert batched.record.active[:steps, 0].any()


def test_vecenv_shield_info_has_the_wrapper_schema():
    config = EnvConfig(scenario="antipodal", n_agents=4, max_steps=50)
    vec = SwarmVecEnv(config, n_envs=2, seed=0, shield=Shield.for_config("robust", config))
    vec.reset()
    _, _, _, rows = vec.step(np.zeros((8, 2), dtype=np.float32))
    env = ShieldWrapper(ca_env.parallel_env(config), "robust")
    env.reset(seed=0)
    _, _, _, _, infos = env.step({a: np.zeros(2, dtype=np.float32) for a in env.agents})
    wrapper_info = infos["quad_0"]
    for row in rows:
        assert set(row) >= set(wrapper_info) - {"certified_start"}
        for key in wrapper_info.keys() - {"certified_start"}:
            assert type(row[key]) is type(wrapper_info[key])
            assert np.shape(row[key]) == np.shape(wrapper_info[key])
        assert nested_shield_info(row).keys() == nested_shield_info(wrapper_info).keys() == SHIELD_KEYS


def test_render_shows_the_robust_corridors():
    config = EnvConfig(scenario="antipodal", n_agents=4, max_steps=400, render_mode="rgb_array",
                       scenario_params={"radius": 6.0})
    env = ShieldWrapper(ca_env.parallel_env(config), "robust", certificate="stopping")  # the corridors are its regions
    observations, _ = env.reset(seed=0)
    policy = GoalSeeker.for_config(config)
    base = env.unwrapped
    for _ in range(400):
        env.step(policy.act(observations))
        transition = base.last_transition
        if transition.threats[0].any():
            break
    outlines, pairs = transition.regions.select(0)
    assert len(outlines) == int(np.count_nonzero(transition.threats[0])) and len(pairs) > 0
    assert isinstance(env.render(), np.ndarray)
    env.close()


def test_wrapper_errors():
    with pytest.raises(ValueError, match="unknown shield law"):
        ShieldWrapper(ca_env.parallel_env(scenario="antipodal", n_agents=4), "bogus")
    with pytest.raises(ValueError, match="combination"):
        ShieldWrapper(ca_env.parallel_env(scenario="antipodal", n_agents=4), "many-vehicle", combination="x")
    with pytest.raises(ValueError, match="unexpected keyword"):
        ShieldWrapper(ca_env.parallel_env(scenario="antipodal", n_agents=4), "robust", no_such_option=1)
    from pettingzoo.utils import BaseParallelWrapper

    with pytest.raises(ValueError, match="directly"):
        ShieldWrapper(BaseParallelWrapper(ca_env.parallel_env(scenario="antipodal", n_agents=4)), "robust")


# ---------------------------------------------------------------------------- the certified start

UNCERTIFIED = {"positions": [[0.0, 0.0], [9.34, 0.0]], "velocities": [[5.4, 0.0], [-5.4, 0.0]],
               "goals": [[9.34, 0.0], [0.0, 0.0]]}


def _pair_config(**changes):
    return EnvConfig(scenario="crossing", n_agents=2, a_max=4.0, dt=0.3, max_steps=40, **changes)


def test_reset_rejects_a_start_outside_the_certified_condition():
    env = ShieldWrapper(ca_env.parallel_env(_pair_config()), "robust")
    with pytest.raises(ValueError, match=r"quad_0 and quad_1 \(9.340 m apart.*stopping segments at least d_min"):
        env.reset(seed=0, options=UNCERTIFIED)
    _, infos = env.reset(seed=0)  # the crossing scenario's own start is certified
    assert all(info["certified_start"] is True for info in infos.values())


def test_start_check_warn_and_off_say_the_claim_does_not_apply():
    env = ShieldWrapper(ca_env.parallel_env(_pair_config(start_check="warn")), "robust")
    with pytest.warns(UserWarning, match="certified start"):
        _, infos = env.reset(seed=0, options=UNCERTIFIED)
    assert all(info["certified_start"] is False for info in infos.values())
    config = _pair_config(start_check="off")
    result = rollout(config, GoalSeeker.for_config(config), [0], law="robust", reset_options=UNCERTIFIED)
    assert result.metrics["certified_start"] is False and result.episodes[0]["certified_start"] is False
    with pytest.raises(ValueError, match="certified start"):
        rollout(_pair_config(), GoalSeeker.for_config(config), [0], law="robust", reset_options=UNCERTIFIED)
    # Laws that make no such claim check nothing.
    assert rollout(config, GoalSeeker.for_config(config), [0], law="many-vehicle",
                   reset_options=UNCERTIFIED).metrics["certified_start"] is None


def test_vecenv_checks_every_reset():
    config = EnvConfig(scenario="antipodal", n_agents=4, max_steps=5, start_check="off")
    vec = SwarmVecEnv(config, n_envs=2, seed=0, shield=Shield.for_config("robust", config))
    vec.reset()
    for _ in range(5):
        _, _, _, rows = vec.step(np.zeros((8, 2), dtype=np.float32))
    assert rows[0]["episode_stats"]["certified_start"] is True and rows[4]["episode_stats"]["certified_start"] is True
    strict = EnvConfig(scenario="crossing", n_agents=2, a_max=4.0, dt=0.3, max_steps=5)
    vec = SwarmVecEnv(strict, n_envs=1, seed=0, shield=Shield.for_config("robust", strict))
    vec.set_options(UNCERTIFIED)
    with pytest.raises(ValueError, match="certified start"):
        vec.reset()
