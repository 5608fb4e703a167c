"""The ground count in the episode metrics (issue 26): vehicle-samples below the ground plane of a 3-D scene on
the ground, counted from the actual positions, and the lowest centre's height (ca_env.episode, "ground_violations")."""

from __future__ import annotations

import json

import numpy as np

from agents import GoalSeeker
from ca_env import EnvConfig
from train import evaluate
from train.rollout import rollout


class Down:
    """Full authority straight down (action units, ``(..., 3)``): flies a swarm into the ground."""

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        return np.broadcast_to([0.0, 0.0, -1.0], observations.shape[:-1] + (3,)).copy()


def _config(**kwargs) -> EnvConfig:
    return EnvConfig(scenario="random", n_agents=6, dim=3, max_steps=80, scenario_params={"ground": True}, **kwargs)


def test_the_ground_count_is_the_recorded_positions_below_the_plane():
    config = _config()
    assert config.ground_plane == 0.0 and EnvConfig(dim=3).ground_plane is None and EnvConfig().ground_plane is None
    result = rollout(config, Down(), seeds=[0, 1], law="none", record=True)
    metrics = result.metrics
    altitude = result.record.positions[..., 2]  # (T + 1, B, N): every sample, the start included
    assert metrics["ground_violations"] > 0  # unshielded, the swarm flies into the ground
    assert metrics["ground_violations"] == int((altitude < 0.0).sum())
    assert metrics["min_altitude"] == float(altitude.min()) < 0.0
    per_episode = [(episode["ground_violations"], episode["min_altitude"]) for episode in result.episodes]
    assert per_episode == [(int((altitude[:, k] < 0).sum()), float(altitude[:, k].min())) for k in range(2)]


def test_the_robust_shield_keeps_the_ground_and_a_scene_without_one_has_no_count():
    metrics = rollout(_config(), Down(), seeds=[0], law="robust", shield_options={"engine": "compiled"}).metrics
    assert metrics["ground_violations"] == 0 and metrics["min_altitude"] >= 0.0 and metrics["violations"] == 0
    in_space = rollout(EnvConfig(scenario="random", n_agents=6, dim=3, max_steps=20), Down(), seeds=[0]).metrics
    assert "ground_violations" not in in_space and "min_altitude" not in in_space  # no ground, no count
    planar = rollout(EnvConfig(scenario="random", n_agents=6, max_steps=20), GoalSeeker(), seeds=[0]).metrics
    assert "ground_violations" not in planar


def test_ca_eval_reports_the_ground_count(tmp_path, capsys):
    out = tmp_path / "e.json"
    assert evaluate.main(["--scenario", "random", "--n-agents", "6", "--dim", "3", "--scenario-params", '{"ground": true}',
                          "--max-steps", "60", "--episodes", "1", "--policy", "pursuer", "--shield", "robust",
                          "--json", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "below the ground (vehicle-samples)" in printed and "lowest centre above the ground" in printed
    metrics = json.loads(out.read_text())["metrics"]
    assert metrics["ground_violations"] == 0 and metrics["min_altitude"] >= 0.0
