"""The native TorchRL env (:mod:`ca_env.torchrl`): specs, resets, seeds, and the PettingZoo env's trajectories."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")

import ca_env  # noqa: E402
from ca_env import EnvConfig  # noqa: E402
from ca_env.episode import SHIELD_INFO_KEYS  # noqa: E402
from ca_env.torchrl import SwarmTorchRLEnv  # noqa: E402
from shield import Shield, ShieldWrapper  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore:Creating .*WeightUpdater:DeprecationWarning")  # TorchRL's own

MAX_STEPS = 6  # every rollout below crosses episode ends
N = 4


def config(**fields) -> EnvConfig:
    # Vehicles converging on the centre: the shields act within the first steps.
    base = {"scenario": "converging_ring", "n_agents": N, "scenario_params": {"radius": 5.0, "speed": 3.0},
            "max_steps": MAX_STEPS, "dt": 0.1}
    return EnvConfig(**{**base, **fields})


def random_config(**fields) -> EnvConfig:
    # Random starts: each seed gives another start, so determinism and seeding can be told apart.
    return EnvConfig(**{"scenario": "random", "n_agents": N, "max_steps": MAX_STEPS, "dt": 0.1, **fields})


def make(law: str | None, batch: int, cfg: EnvConfig | None = None) -> SwarmTorchRLEnv:
    cfg = cfg or config()
    return SwarmTorchRLEnv(cfg, batch_size=[batch], shield=None if law is None else Shield.for_config(law, cfg))


@pytest.mark.parametrize("batch", [1, 4])
@pytest.mark.parametrize("law", [None, "robust", "cbf"], ids=["bare", "robust", "cbf-peer"])
def test_check_env_specs(law, batch):
    env = make(law, batch)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # TorchRL's own deprecation notices
        check_env_specs(env, seed=0)
    keys = set(env.observation_spec["agents", "info"].keys())
    assert (set(SHIELD_INFO_KEYS) <= keys) == (law is not None)
    assert env.observation_spec["state"].shape == (batch, 6 * N)
    assert env.full_action_spec["agents", "action"].shape == (batch, N, 2)


def test_check_env_specs_under_the_starmac_link():
    from ca_env.comms import CONDITION_PRESETS

    env = make("robust", 2, config(**CONDITION_PRESETS["starmac"]))
    assert env.core.comms is not None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env_specs(env, seed=0)
        rollout = env.rollout(2 * MAX_STEPS, break_when_any_done=False)
    assert rollout["next", "agents", "info", "shield_active"].any()


def test_check_env_specs_with_orca():
    pytest.importorskip("pyrvo")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env_specs(make("orca", 2), seed=0)


def test_import_ca_env_does_not_load_torchrl():
    code = "import sys, ca_env, ca_env.episode; print('torchrl' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


@pytest.mark.parametrize("law", [None, "robust"], ids=["bare", "robust"])
def test_rollout_across_episode_ends(law):
    batch, steps = 3, 3 * MAX_STEPS + 2
    env = make(law, batch)
    env.set_seed(0)
    rollout = env.rollout(steps, break_when_any_done=False)
    assert rollout.batch_size == (batch, steps)
    done = rollout["next", "done"].squeeze(-1)
    ends = np.arange(MAX_STEPS - 1, steps, MAX_STEPS)
    assert done.any(0).nonzero().flatten().tolist() == ends.tolist()  # truncation every MAX_STEPS steps
    assert rollout["next", "truncated"].squeeze(-1).equal(done)
    assert rollout["next", "agents", "done"].squeeze(-1).equal(done[..., None].expand(batch, steps, N))
    # After each end the next step starts from the scenario's start again (converging_ring: the same start).
    first = rollout["agents", "observation"][:, 0]
    for t in ends[:-1] + 1:
        assert torch.equal(rollout["agents", "observation"][:, t], first)
        assert not torch.equal(rollout["next", "agents", "observation"][:, t - 1], first)
    assert len(env.episodes) == batch * len(ends)
    assert all(episode["steps"] == MAX_STEPS for episode in env.episodes)
    info = rollout["next", "agents", "info"]
    cost = rollout["next", "agents", "cost"].squeeze(-1)
    assert torch.equal(cost, (info["min_separation"] < env.config.d_min).float())
    state = rollout["next", "state"].reshape(batch, steps, N, 6)
    goal_distance = torch.linalg.norm(state[..., 4:6] - state[..., 0:2], dim=-1)
    torch.testing.assert_close(goal_distance, info["goal_distance"], atol=1e-5, rtol=0)
    if law is None:
        assert "shield_active" not in info.keys()
        return
    active = info["shield_active"]
    assert active.any(), "the converging vehicles must make the shield act"
    proposed, applied = info["shield_proposed"], info["shield_applied"]
    torch.testing.assert_close(info["shield_correction"], torch.linalg.norm(applied - proposed, dim=-1), atol=1e-5,
                               rtol=0)
    torch.testing.assert_close(info["acceleration"], applied)
    assert torch.equal(applied[~active], proposed[~active])
    assert ((info["shield_threats"] > 0) | ~active).all()


def test_partial_reset_resets_only_the_masked_copies():
    env = make(None, 3, random_config())
    env.set_seed(5)
    td = env.reset()
    td["agents", "action"] = torch.full((3, N, 2), 0.5)
    env.step(td)
    before = env.core.positions.copy()
    reset = env.reset(env.full_done_spec.zero().update({"_reset": torch.tensor([[False], [True], [False]])}))
    assert env.core.steps.tolist() == [1, 0, 1]
    np.testing.assert_array_equal(env.core.positions[[0, 2]], before[[0, 2]])
    assert not np.array_equal(env.core.positions[1], before[1])
    np.testing.assert_array_equal(reset["agents", "observation"][1].numpy(), env.core.observe()[1])


def rollout_of(env: SwarmTorchRLEnv, seed: int, steps: int) -> dict:
    env.set_seed(seed)
    generator = torch.Generator().manual_seed(123)
    policy = lambda td: td.set(("agents", "action"), torch.rand((*env.batch_size, N, 2), generator=generator) * 2 - 1)  # noqa: E731
    return env.rollout(steps, policy, break_when_any_done=False)


def test_determinism_from_a_seed():
    steps = 2 * MAX_STEPS + 1
    one, two = (rollout_of(make("robust", 2, random_config()), 11, steps) for _ in range(2))
    assert (one == two).all()
    other = rollout_of(make("robust", 2, random_config()), 12, steps)
    assert not torch.equal(one["agents", "observation"], other["agents", "observation"])
    # Copies draw from seed + b: copy 1 of seed 11 starts where copy 0 of seed 12 does.
    assert torch.equal(one["agents", "observation"][1, 0], other["agents", "observation"][0, 0])


def test_reset_seed_keyword_seeds_like_set_seed():
    env = make(None, 2, random_config())
    env.set_seed(3)
    by_set_seed = env.reset()["agents", "observation"]
    assert torch.equal(env.reset(seed=3)["agents", "observation"], by_set_seed)
    assert not torch.equal(env.reset()["agents", "observation"], by_set_seed)  # the generators go on


@pytest.mark.parametrize("law", [None, "robust", "cbf"], ids=["bare", "robust", "cbf-peer"])
def test_same_trajectories_as_the_pettingzoo_env(law):
    batch, steps, seed = 3, 2 * MAX_STEPS + 3, 21
    cfg = random_config()
    env = make(law, batch, cfg)
    env.set_seed(seed)
    actions = np.random.default_rng(0).uniform(-1.2, 1.2, size=(steps, batch, N, 2)).astype(np.float32)
    td = env.reset()
    rows = []
    for t in range(steps):
        td["agents", "action"] = torch.as_tensor(actions[t])
        out, td = env.step_and_maybe_reset(td)
        rows.append(out["next"].clone())
    for b in range(batch):
        pz = ca_env.parallel_env(cfg)
        pz = pz if law is None else ShieldWrapper(pz, law)
        observations, infos = pz.reset(seed=seed + b)
        for t in range(steps):
            agents = pz.possible_agents
            observations, rewards, terminated, truncated, infos = pz.step(
                {a: actions[t, b, i] for i, a in enumerate(agents)})
            nxt = rows[t][b]
            np.testing.assert_array_equal(nxt["agents", "observation"].numpy(), np.stack([observations[a] for a in agents]))
            np.testing.assert_array_equal(nxt["agents", "reward"].squeeze(-1).numpy(),
                                          np.array([rewards[a] for a in agents], dtype=np.float32))
            np.testing.assert_array_equal(nxt["agents", "cost"].squeeze(-1).numpy(),
                                          np.array([infos[a]["cost"] for a in agents], dtype=np.float32))
            np.testing.assert_array_equal(nxt["state"].numpy(), pz.unwrapped.state())
            assert bool(nxt["truncated"]) == truncated[agents[0]] and bool(nxt["terminated"]) == terminated[agents[0]]
            if law is not None:
                np.testing.assert_array_equal(nxt["agents", "info", "shield_applied"].numpy(),
                                              np.stack([infos[a]["shield_applied"] for a in agents]).astype(np.float32))
            if truncated[agents[0]] or terminated[agents[0]]:
                observations, infos = pz.reset()


def test_bad_input_is_refused_naming_the_argument():
    cfg = config()
    with pytest.raises(ValueError, match="config"):
        SwarmTorchRLEnv({"n_agents": 4}, batch_size=[1])
    for bad in (0, [0], [2, 2], [], True, [1.5], "4"):
        with pytest.raises(ValueError, match="batch_size"):
            SwarmTorchRLEnv(cfg, batch_size=bad)
    with pytest.raises(ValueError, match="shield"):
        SwarmTorchRLEnv(cfg, batch_size=[1], shield="robust")
    with pytest.raises(ValueError, match="intervention_penalty"):
        SwarmTorchRLEnv(cfg, batch_size=[1], intervention_penalty=-1.0)
    env = SwarmTorchRLEnv(cfg, batch_size=[2])
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="seed"):
            env.set_seed(bad)
    td = env.reset()
    for action, match in ((torch.full((2, N, 2), float("nan")), "NaN"), (torch.zeros(2, N, 3), "shape"),
                          (torch.full((2, N, 2), 1e9), "beyond")):
        td["agents", "action"] = action
        with pytest.raises(ValueError, match=r"\('agents', 'action'\)"):
            env.step(td)
    mixed = torch.zeros(2, N, 1, dtype=torch.bool)
    mixed[0, 0] = True
    with pytest.raises(ValueError, match="_reset"):
        env.reset(env.full_done_spec.zero().update({("agents", "_reset"): mixed}))


def test_an_intervention_penalty_lowers_the_reward_by_the_correction():
    cfg = config()
    plain, penalised = (SwarmTorchRLEnv(cfg, batch_size=[2], shield=Shield.for_config("robust", cfg),
                                        intervention_penalty=p) for p in (0.0, 0.5))
    a, b = (rollout_of(env, 0, MAX_STEPS) for env in (plain, penalised))
    correction = a["next", "agents", "info", "shield_correction"]
    assert correction.max() > 0
    torch.testing.assert_close(a["next", "agents", "reward"].squeeze(-1) - b["next", "agents", "reward"].squeeze(-1),
                               0.5 * correction, atol=1e-5, rtol=0)


def test_torchrl_collector_and_transforms_take_the_env():
    from torchrl.collectors import Collector
    from torchrl.envs import RewardSum, TransformedEnv

    env = TransformedEnv(make(None, 3, random_config()),
                         RewardSum(in_keys=[("agents", "reward")], out_keys=[("agents", "episode_reward")]))
    collector = Collector(env, None, frames_per_batch=3 * (MAX_STEPS + 2), total_frames=6 * (MAX_STEPS + 2))
    try:
        batches = list(collector)
    finally:
        collector.shutdown()
    assert [tuple(batch.shape) for batch in batches] == [(3, MAX_STEPS + 2)] * 2
    batch = batches[0]
    reward = batch["next", "agents", "reward"]
    total = batch["next", "agents", "episode_reward"]
    # The running sum restarts after the episode end at step MAX_STEPS - 1.
    torch.testing.assert_close(total[:, MAX_STEPS - 1], reward[:, :MAX_STEPS].sum(1), atol=1e-5, rtol=0)
    torch.testing.assert_close(total[:, MAX_STEPS], reward[:, MAX_STEPS], atol=1e-6, rtol=0)
