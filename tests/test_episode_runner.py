"""ca_env.episode.EpisodeRunner, the one episode driver: the penalty applied once, the alive mask,
the same-step auto-reset, recording, and the env's shield as a component (SwarmEnv.shield)."""

from __future__ import annotations

import numpy as np
import pytest

from ca_env import EnvConfig, SwarmCore, SwarmEnv
from ca_env.episode import SHIELD_INFO_KEYS, EpisodeRunner, checked_penalty
from shield import Shield, ShieldWrapper
from shield.result import ShieldResult


def small_config(**changes):
    values = dict(scenario="random", n_agents=3, max_steps=5, terminate_on_all_goals=False)
    values.update(changes)
    return EnvConfig(**values)


def zero_agent_0(positions, velocities, nominal, a_max):
    """A fake shield that stops agent 0: its correction is |commanded|."""
    active = np.zeros(nominal.shape[:-1], dtype=bool)
    active[..., 0] = True
    applied = nominal.copy()
    applied[..., 0, :] = 0.0
    return ShieldResult(applied, active, active.astype(np.int64), nominal)


def test_the_penalty_is_applied_once_and_only_under_a_shield():
    config = small_config()
    actions = np.full((2, 3, 2), 0.5)
    plain = EpisodeRunner(SwarmCore(config, batch_size=2), None, 0.7)
    plain.reset(seeds=[1, 2])
    step = plain.step(actions)
    assert step.rewards is step.transition.output.rewards and not step.shielded  # no shield: no penalty
    shielded = EpisodeRunner(SwarmCore(config, batch_size=2), zero_agent_0, 0.7)
    shielded.reset(seeds=[1, 2])
    step = shielded.step(actions)
    correction = step.transition.correction
    assert correction[:, 0].min() > 0 and not correction[:, 1:].any()
    np.testing.assert_array_equal(step.rewards, step.transition.output.rewards - 0.7 * correction)
    np.testing.assert_array_equal(shielded.tally.returns, step.rewards)  # the tally counts the credited reward
    assert set(SHIELD_INFO_KEYS) <= set(step.info_columns(0)) and len(step.info_columns()["cost"]) == 6


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf"), True, "1"])
def test_a_bad_penalty_or_shield_is_refused_by_name(bad):
    with pytest.raises(ValueError, match="intervention_penalty"):
        checked_penalty(bad)
    with pytest.raises(ValueError, match="intervention_penalty"):
        EpisodeRunner(SwarmCore(small_config()), None, bad)
    with pytest.raises(ValueError, match="shield"):
        EpisodeRunner(SwarmCore(small_config()), shield="robust")
    with pytest.raises(ValueError, match="auto_reset"):
        EpisodeRunner(SwarmCore(small_config()), record=True, auto_reset=True)


def test_without_auto_reset_a_finished_copy_is_no_longer_counted():
    config = small_config(max_steps=3)
    runner = EpisodeRunner(SwarmCore(config, batch_size=2))
    runner.reset(seeds=[0, 1])
    for t in range(5):
        step = runner.step(np.zeros((2, 3, 2)))
        assert step.episodes is None
        assert list(step.finished) == ([0, 1] if t == 2 else [])
        assert step.counted.all() == (t <= 2)
    assert list(runner.tally.steps) == [3, 3] and not runner.alive.any()
    episodes, summary = runner.finish()
    assert [e["steps"] for e in episodes] == [3, 3] and summary["episodes"] == 2


def test_auto_reset_hands_back_the_finished_episode_and_starts_the_next():
    config = small_config(max_steps=2)
    runner = EpisodeRunner(SwarmCore(config, batch_size=2), auto_reset=True)
    runner.reset(seeds=[0, 1])
    runner.step(np.zeros((2, 3, 2)))
    step = runner.step(np.full((2, 3, 2), 0.3))
    assert list(step.finished) == [0, 1] and [e["steps"] for e in step.episodes] == [2, 2]
    assert step.terminal_observations.shape == (2, 3, runner.core.observe().shape[-1])
    assert not np.array_equal(step.terminal_observations, step.observations)  # the next episode's first
    np.testing.assert_array_equal(step.observations, runner.core.observe())
    assert list(runner.tally.steps) == [0, 0] and list(runner.core.steps) == [0, 0]
    assert step.returns.shape == (2, 3) and list(step.certified) == [None, None]  # no shield: no condition


def test_the_record_holds_each_copys_own_episode():
    config = small_config(max_steps=4)
    runner = EpisodeRunner(SwarmCore(config, batch_size=2), record=True)
    with pytest.raises(RuntimeError, match="record"):
        runner.record()
    runner.reset(seeds=[0, 1])
    for _ in range(4):
        runner.step(np.zeros((2, 3, 2)))
    record = runner.record()
    assert record.positions.shape == (5, 2, 3, 2) and list(record.steps) == [4, 4]


def test_the_shield_is_a_component_of_the_env():
    config = small_config(n_agents=4, max_steps=20, scenario="antipodal")
    wrapped = ShieldWrapper(SwarmEnv(config), "robust")
    assert wrapped.unwrapped.shield is wrapped.shield  # the wrapper sets it; step keeps Gymnasium's signature
    bare = SwarmEnv(config)
    bare.shield = Shield.for_config("robust", config)
    observations, infos = wrapped.reset(seed=3)
    bare.reset(seed=3)
    assert bare.certified_start is True and infos["quad_0"]["certified_start"] is True
    for _ in range(5):
        actions = {agent: np.array([0.4, -0.2]) for agent in bare.agents}
        a, b = wrapped.step(actions), bare.step(actions)
        for agent in bare.agents:
            assert set(SHIELD_INFO_KEYS) <= set(b[4][agent])
            np.testing.assert_array_equal(a[0][agent], b[0][agent])
            np.testing.assert_array_equal(a[4][agent]["shield_applied"], b[4][agent]["shield_applied"])
    with pytest.raises(ValueError, match="shield"):
        bare.shield = "robust"
    assert SwarmEnv(config).shield is None and SwarmEnv(config).certified_start is None


def test_search_snapshots_are_drawn_from_the_measured_record(tmp_path):
    from agents import GoalSeeker, InfoSeeker
    from train.rollout import rollout
    from train.search_study import plot_snapshots

    config = EnvConfig(scenario="random", n_agents=3, max_steps=12, task="search", task_params={"n_particles": 200})
    result = rollout(config, InfoSeeker(config), [0, 1], law="robust", record=True)
    plot_snapshots(result.record, config, "robust", 0, tmp_path / "snapshots.png")
    assert (tmp_path / "snapshots.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    goal = EnvConfig(scenario="random", n_agents=3, max_steps=5)
    record = rollout(goal, GoalSeeker.for_config(goal), [0], record=True).record
    with pytest.raises(ValueError, match="record"):
        plot_snapshots(record, goal, "none", 0, tmp_path / "goal.png")
