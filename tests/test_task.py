"""Tasks behind one interface (ca_env.task, issue 23): the built-in ones and a user's own, defined here,
outside the package, plugged in through the same hooks and run through SwarmEnv."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest

from ca_env import EnvConfig, SwarmCore, SwarmEnv
from ca_env.observation import OBSERVATION_LIMIT, observation_size
from ca_env.task import TASK_TYPES, GoalTask, SearchTask, Task, TaskTally, register_task


class BeaconTally(TaskTally):
    """The distance of the swarm's centre to the beacon at the episode's last step."""

    def __init__(self, task, core):
        self.task, self.core = task, core
        self.distance = np.zeros(core.batch_size)

    def start(self, index):
        self.distance[index] = self.task.centre_distance(self.core)[index]

    def add(self, steps, alive):
        np.copyto(self.distance, self.task.centre_distance(self.core), where=alive)

    def finish(self, index, dt):
        distance = self.distance[index]
        return [{"beacon_distance": float(d)} for d in distance], {"beacon_distance": float(distance.mean())}


class BeaconTask(Task):
    """Gather at a beacon drawn at reset from the task's own generator: the reward is minus each vehicle's
    distance to it, the observation gains the beacon's offset, the episode ends once every vehicle is within
    ``radius``."""

    name = "test-beacon"

    def __init__(self, config, batch_size):
        super().__init__(config, batch_size)
        self.radius = config.task_parameters["radius"]
        self.rngs = [np.random.default_rng() for _ in range(batch_size)]
        self.beacon = np.zeros((batch_size, 2))

    @classmethod
    def check_params(cls, params):
        unknown = set(params) - {"radius"}
        if unknown:
            raise ValueError(f"EnvConfig.task_params: unknown parameter(s) {sorted(unknown)} for task {cls.name!r}")
        radius = params.get("radius", 1.0)
        if isinstance(radius, bool) or not isinstance(radius, (int, float)) or not radius > 0:
            raise ValueError(f"EnvConfig.task_params.radius must be a number > 0, got {radius!r}")
        return dict(params), {"radius": float(radius)}

    @classmethod
    def extra_bounds(cls, config):
        high = np.full(2, OBSERVATION_LIMIT, dtype=np.float32)
        return -high, high

    def reset(self, core, b, seed):
        if seed is not None:
            self.rngs[b] = np.random.default_rng([seed, 17])
        self.beacon[b] = self.rngs[b].uniform(-5.0, 5.0, size=2)

    def observe(self, core, observation, positions, goals, index):
        super().observe(core, observation, positions, goals, index)  # the goal offset in 0:2
        beacon = self.beacon if index is None else self.beacon[index]
        observation[..., -2:] = (beacon[:, None] - positions) / core.config.position_scale

    def distances(self, core):
        return np.linalg.norm(core.positions - self.beacon[:, None], axis=-1)

    def centre_distance(self, core):
        return np.linalg.norm(core.positions.mean(axis=1) - self.beacon, axis=-1)

    def reward(self, core, previous_distance, newly_reached):
        return -self.distances(core)

    def terminated(self, core):
        return (self.distances(core) <= self.radius).all(axis=-1)

    def infos(self, b):
        return {"beacon": self.beacon[b].copy()}

    def tally(self, core):
        return BeaconTally(self, core)


@pytest.fixture
def beacon():
    register_task(BeaconTask)
    yield BeaconTask
    TASK_TYPES.pop(BeaconTask.name, None)


def test_the_built_in_tasks_are_registered_and_built_by_the_core():
    assert EnvConfig().task_type is GoalTask and EnvConfig(task="search").task_type is SearchTask
    core = SwarmCore(EnvConfig(task="search", task_params={"n_particles": 100}), batch_size=2)
    assert isinstance(core.task, SearchTask) and core.search is core.task.belief
    assert isinstance(SwarmCore(EnvConfig()).task, GoalTask) and SwarmCore(EnvConfig()).search is None
    low, high = SearchTask.observation_bounds(EnvConfig(task="search", task_params={"n_targets": 3}))
    assert low.shape == high.shape == (4 + 5 * 4 + 6 * 3,)


def test_an_unregistered_task_is_refused_naming_the_field():
    with pytest.raises(ValueError, match="EnvConfig.task must be one of 'goal', 'search'"):
        EnvConfig(task="test-beacon")


def test_register_task_refuses_what_is_not_a_task_and_a_taken_name(beacon):
    assert register_task(BeaconTask) is BeaconTask  # the same class again: nothing happens
    with pytest.raises(ValueError, match="subclass of ca_env.task.Task"):
        register_task(object)

    class Nameless(Task):
        pass

    with pytest.raises(ValueError, match="non-empty string"):
        register_task(Nameless)

    class Impostor(Task):
        name = "goal"

    with pytest.raises(ValueError, match="already registered"):
        register_task(Impostor)
    assert TASK_TYPES["goal"] is GoalTask


def test_a_users_task_checks_its_parameters(beacon):
    assert EnvConfig(task="test-beacon").task_parameters == {"radius": 1.0}
    with pytest.raises(ValueError, match="radius"):
        EnvConfig(task="test-beacon", task_params={"radius": -1.0})
    with pytest.raises(ValueError, match="unknown parameter"):
        EnvConfig(task="test-beacon", task_params={"beacons": 3})


def test_a_users_task_runs_an_episode_through_swarm_env(beacon):
    config = EnvConfig(scenario="random", n_agents=3, max_steps=400, task="test-beacon", task_params={"radius": 1.5})
    env = SwarmEnv(config)
    size = observation_size(config.neighbors_observed) + 2
    space = env.observation_space("quad_0")
    assert space.shape == (size,) == (config.observation_size,)
    observations, infos = env.reset(seed=3)
    task = env.unwrapped.core.task
    assert isinstance(task, BeaconTask)
    beacon_at = task.beacon[0].copy()
    assert all(np.array_equal(info["beacon"], beacon_at) for info in infos.values())
    # The task draws from its own generator: the starts are the goal task's for the same seed.
    goal = SwarmEnv(config.replace(task="goal", task_params={}))
    goal.reset(seed=3)
    np.testing.assert_array_equal(goal.core.positions, env.core.positions)
    steps, ended = 0, False
    while not ended:
        positions = env.core.positions[0].copy()
        for i, agent in enumerate(env.agents):
            expected = ((beacon_at - positions[i]) / config.position_scale).astype(np.float32)
            np.testing.assert_array_equal(observations[agent][-2:], expected)
            assert space.contains(observations[agent])
        # Head for the beacon, braking near it: the policy sees only the task's entries.
        actions = {}
        for agent in env.agents:
            offset = observations[agent][-2:].astype(float) * config.position_scale
            velocity = observations[agent][2:4].astype(float) * config.velocity_scale
            actions[agent] = np.clip(0.5 * offset - 1.5 * velocity, -1.0, 1.0)
        observations, rewards, terminations, truncations, infos = env.step(actions)
        steps += 1
        distances = np.linalg.norm(env.core.positions[0] - beacon_at, axis=-1)
        effort = np.array([np.sum(info["acceleration"] ** 2) for info in infos.values()]) / config.a_max ** 2
        costs = np.array([info["cost"] for info in infos.values()])
        expected = -distances - config.penalty_separation * costs - config.penalty_effort * effort
        np.testing.assert_allclose(list(rewards.values()), expected, rtol=1e-12, atol=1e-12)
        assert all(np.array_equal(info["beacon"], beacon_at) for info in infos.values())
        ended = any(terminations.values()) or any(truncations.values())
    assert all(terminations.values()) and not any(truncations.values()) and steps < config.max_steps
    assert (distances <= 1.5).all()
    episode = env.unwrapped.last_episode
    centre = np.linalg.norm(env.core.positions[0].mean(axis=0) - beacon_at)
    assert episode["beacon_distance"] == pytest.approx(centre) and episode["steps"] == steps
    again = SwarmEnv(config)
    again.reset(seed=3)
    np.testing.assert_array_equal(again.core.task.beacon, task.beacon[:1])  # seeded: the same beacon


def test_a_users_task_draws_with_the_default_painter_and_runs_batched(beacon):
    from agents import ZeroPolicy
    from train.rollout import rollout

    config = EnvConfig(scenario="random", n_agents=3, max_steps=20, task="test-beacon", render_mode="rgb_array")
    env = SwarmEnv(config)
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[-1] == 3
    env.close()
    result = rollout(config, ZeroPolicy(), seeds=[0, 1], record=True)
    assert result.entropy is None and result.record.task is None
    assert len(result.episodes) == 2 and all(math.isfinite(e["beacon_distance"]) for e in result.episodes)
    assert result.metrics["beacon_distance"] == pytest.approx(np.mean([e["beacon_distance"] for e in result.episodes]))


#: The modules that drive episodes: they call the task's hooks and never ask which task it is.
DRIVERS = ("ca_env/core.py", "ca_env/episode.py", "ca_env/parallel.py", "ca_env/rendering.py", "ca_env/sb3.py",
           "ca_env/torchrl.py", "train/rollout.py", "train/bench.py")


def _mode_checks(path: Path) -> list[str]:
    """Comparisons with a task's name, and ``x.search is (not) None`` tests, in ``path``'s code."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if not isinstance(node, ast.Compare):
            continue
        operands = [node.left, *node.comparators]
        named = any(isinstance(o, ast.Constant) and o.value in TASK_TYPES for o in operands)
        flag = any(isinstance(o, ast.Attribute) and o.attr == "search" for o in operands) and any(
            isinstance(o, ast.Constant) and o.value is None for o in operands)
        if named or flag:
            found.append(f"{path.name}:{node.lineno}: {ast.unparse(node)}")
    return found


def test_the_episode_drivers_hold_no_task_mode_flag(tmp_path):
    flagged = tmp_path / "flagged.py"
    flagged.write_text("if core.search is None:\n    pass\nsearch = config.task == 'search'\nok = task.name == x\n")
    assert len(_mode_checks(flagged)) == 2  # the check sees both kinds of flag, and not a comparison of names
    root = Path(__file__).resolve().parents[1]
    found = [line for name in DRIVERS for line in _mode_checks(root / name)]
    assert found == [], found
