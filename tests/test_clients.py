"""Client compatibility: the env as TorchRL, RLlib, PettingZoo's own tests and SB3 take it.

For the bare env, ``ShieldWrapper`` with every law, and the STARMAC-like link
(:data:`ca_env.comms.CONDITION_PRESETS`), each client is driven across an episode end
(``max_steps`` small), and the per-agent infos (docs/infos.md) are checked where the
client carries them. Optional clients are skipped where they are not installed.
"""

from __future__ import annotations

import copy
import pickle
import warnings

import numpy as np
import pytest

import ca_env
from ca_env import EnvConfig
from ca_env.comms import CONDITION_PRESETS
from ca_env.episode import BASE_INFO_KEYS, SEARCH_INFO_KEYS, SHIELD_INFO_KEYS, AgentInfo, nested_shield_info
from shield import LAWS, Shield, ShieldWrapper

pytestmark = pytest.mark.filterwarnings("ignore:PettingZoo in TorchRL is tested:UserWarning")

MAX_STEPS = 6  # every rollout below crosses at least one episode end
STARMAC = CONDITION_PRESETS["starmac"]

#: (law or None for the bare env, EnvConfig fields): every law, the bare env, and the link.
CASES = [
    (None, {}),
    *[(law, {}) for law in LAWS if law != "two-vehicle"],
    ("two-vehicle", {"scenario": "crossing", "n_agents": 2}),
    (None, STARMAC),
    ("robust", STARMAC),
    ("many-vehicle", STARMAC),
]
IDS = [f"{law or 'bare'}{'-starmac' if fields.get('latency') else ''}" for law, fields in CASES]


def config_of(fields: dict) -> EnvConfig:
    # Vehicles converging on the centre: the shields act within the first steps, every start the same.
    base = {"scenario": "converging_ring", "n_agents": 4, "scenario_params": {"radius": 5.0, "speed": 3.0},
            "max_steps": MAX_STEPS, "dt": 0.1}
    if fields.get("scenario") == "crossing":
        base["scenario_params"] = {"distance": 5.0}
    return EnvConfig(**{**base, **fields})


def make_env(law: str | None, fields: dict):
    env = ca_env.parallel_env(config_of(fields))
    return env if law is None else ShieldWrapper(env, law)


def test_cases_cover_every_law():
    assert {law for law, _ in CASES} == set(LAWS) | {None}


@pytest.mark.parametrize("law, fields", CASES, ids=IDS)
def test_torchrl_pettingzoo_wrapper(law, fields):
    torchrl_envs = pytest.importorskip("torchrl.envs")
    from torchrl.envs.utils import check_env_specs

    config = config_of(fields)
    env = torchrl_envs.PettingZooWrapper(env=make_env(law, fields), return_state=True, use_mask=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # TorchRL's own deprecation notices
        check_env_specs(env, seed=0)
        rollout = env.rollout(3 * MAX_STEPS, break_when_any_done=False)
    step = rollout["next"]
    group = next(iter(env.group_map))
    info = step[group, "info"]
    keys = set(BASE_INFO_KEYS) | (set() if law is None else set(SHIELD_INFO_KEYS))
    assert keys <= set(info.keys())
    assert rollout["state"].shape == (3 * MAX_STEPS, 6 * config.n_agents)
    assert step[group, "done"].sum() >= 2 * config.n_agents  # at least two episode ends, every agent
    cost, separation = info["cost"].numpy(), info["min_separation"].numpy()
    np.testing.assert_array_equal(cost, (separation < np.float32(config.d_min)).astype(np.float32))
    if law is None:
        return
    proposed, applied = info["shield_proposed"].numpy(), info["shield_applied"].numpy()
    correction, active = info["shield_correction"].numpy(), info["shield_active"].numpy().astype(bool)
    assert proposed.shape == applied.shape == (3 * MAX_STEPS, config.n_agents, 2)
    np.testing.assert_allclose(correction, np.linalg.norm(applied - proposed, axis=-1), atol=1e-5)
    np.testing.assert_allclose(info["acceleration"].numpy(), applied, atol=1e-6)
    np.testing.assert_array_equal(applied[~active], proposed[~active])
    assert ((info["shield_threats"].numpy() > 0) | ~active).all()  # an override has a threat behind it
    if law != "none":
        assert active.any(), "the converging vehicles must make the shield act"
    else:
        assert not active.any() and not correction.any()


def test_torchrl_pettingzoo_wrapper_on_the_search_task():
    torchrl_envs = pytest.importorskip("torchrl.envs")
    from torchrl.envs.utils import check_env_specs

    fields = {"task": "search", "task_params": {"n_particles": 200, "n_targets": 2}}
    env = torchrl_envs.PettingZooWrapper(env=make_env("many-vehicle", fields), return_state=True, use_mask=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env_specs(env, seed=0)
        rollout = env.rollout(2 * MAX_STEPS, break_when_any_done=False)
    info = rollout["next", next(iter(env.group_map)), "info"]
    assert set(SEARCH_INFO_KEYS) | set(SHIELD_INFO_KEYS) <= set(info.keys())
    assert info["search_bearings"].shape == (2 * MAX_STEPS, 4, 4, 2)  # (T, agent, N, targets)
    assert info["search_mean"].shape == (2 * MAX_STEPS, 4, 2, 2)
    entropy = info["search_entropy"].numpy()
    assert np.isfinite(entropy).all() and (entropy == entropy[:, :1]).all()  # the team's belief, one per agent


@pytest.mark.parametrize("law, fields", CASES, ids=IDS)
def test_rllib_parallel_pettingzoo_env(law, fields):
    pytest.importorskip("ray.rllib")
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    env = ParallelPettingZooEnv(make_env(law, fields))
    observations, infos = env.reset(seed=0)
    ends = 0
    rng = np.random.default_rng(0)
    for _ in range(2 * MAX_STEPS):
        actions = {agent: rng.uniform(-1, 1, 2).astype(np.float32) for agent in observations}
        observations, rewards, terminateds, truncateds, infos = env.step(actions)
        assert set(rewards) == set(observations) == set(infos)
        for info in infos.values():
            assert all(np.isscalar(value) or isinstance(value, np.ndarray) for value in info.values())
            assert set(BASE_INFO_KEYS) | (set() if law is None else set(SHIELD_INFO_KEYS)) <= set(info)
        if terminateds["__all__"] or truncateds["__all__"]:
            ends += 1
            observations, infos = env.reset()
    assert ends == 2


@pytest.mark.parametrize("law, fields", CASES, ids=IDS)
def test_pettingzoo_api_and_seed_tests(law, fields):
    from pettingzoo.test import parallel_api_test, parallel_seed_test

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(make_env(law, fields), num_cycles=3 * MAX_STEPS)
    parallel_seed_test(lambda: make_env(law, fields), num_cycles=3 * MAX_STEPS)


@pytest.mark.parametrize("law, fields", CASES, ids=IDS)
def test_sb3_vec_check_nan(law, fields):
    from stable_baselines3.common.vec_env import VecCheckNan

    from ca_env.sb3 import SwarmVecEnv

    config = config_of(fields)
    shield = None if law is None else Shield.for_config(law, config)
    venv = VecCheckNan(SwarmVecEnv(config, n_envs=2, shield=shield, seed=0), raise_exception=True)
    venv.reset()
    rng = np.random.default_rng(1)
    dones = 0
    for _ in range(2 * MAX_STEPS):
        _, rewards, done, infos = venv.step(rng.uniform(-1, 1, (venv.num_envs, 2)).astype(np.float32))
        assert np.isfinite(rewards).all()
        dones += int(done.sum())
        for info in infos:
            assert set(BASE_INFO_KEYS) | (set() if law is None else set(SHIELD_INFO_KEYS)) <= set(info)
    assert dones == 2 * venv.num_envs
    with pytest.raises(ValueError, match="found nan in actions"):  # the check is live: VecCheckNan's own message
        venv.step(np.full((venv.num_envs, 2), np.nan, dtype=np.float32))


def test_the_nested_form_is_refused_through_copies_and_pickles():
    env = make_env("robust", {})
    env.reset(seed=0)
    _, _, _, _, infos = env.step({agent: np.full(2, 0.5, dtype=np.float32) for agent in env.agents})
    info = infos["quad_0"]
    for same in (info, info.copy(), copy.deepcopy(info), pickle.loads(pickle.dumps(info))):
        assert type(same) is AgentInfo and same.keys() == info.keys()
        with pytest.raises(KeyError, match=", ".join(SHIELD_INFO_KEYS)):
            same["shield"]
        with pytest.raises(KeyError, match="nested_shield_info"):
            same.get("shield")
        with pytest.raises(KeyError, match="search_bearings"):
            same["search"]
        with pytest.raises(KeyError, match="last_episode"):
            same["episode"]
        assert same.get("episode") is None and same.get("nothing", 3) == 3
    nested = nested_shield_info(info)
    assert set(nested) == {"active", "proposed", "applied", "correction", "threats"}
    assert nested["correction"] == info["shield_correction"] and nested["applied"] is info["shield_applied"]
    with pytest.raises(KeyError, match="no shield filtered"):
        nested_shield_info(make_env(None, {}).reset(seed=0)[1]["quad_0"])


def test_sb3_rows_keep_the_monitor_record_and_refuse_the_nested_shield():
    from stable_baselines3.common.vec_env import VecMonitor

    from ca_env.sb3 import SwarmVecEnv

    config = config_of({})
    venv = VecMonitor(SwarmVecEnv(config, n_envs=1, shield=Shield.for_config("robust", config), seed=0))
    venv.reset()
    for _ in range(MAX_STEPS):
        _, _, dones, infos = venv.step(np.zeros((venv.num_envs, 2), dtype=np.float32))
    assert dones.all()
    for info in infos:  # VecMonitor copies each row's info and writes its own episode record
        assert set(info["episode"]) >= {"r", "l", "t"} and info["episode"]["l"] == MAX_STEPS
        with pytest.raises(KeyError, match="shield_active"):
            info["shield"]
