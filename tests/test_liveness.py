"""The liveness metric ``timely_goals`` (ca_env/episode.py): reach the goal within twice the unshielded time."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents import make_policy
from ca_env import EnvConfig
from ca_env.episode import TIMELY_FACTOR, episode_metrics, reference_time_to_goal
from train.rollout import rollout


def test_reference_time_by_hand():
    # 8 m at 2 m/s^2 from rest: 2 sqrt(8 / 2) = 4 s.
    assert reference_time_to_goal(8.0, 2.0) == pytest.approx(4.0)
    # With v_max = 1 m/s: 8 / 1 + 1 / 2 = 8.5 s (accelerate 0.25 m, cruise, decelerate 0.25 m).
    assert reference_time_to_goal(8.0, 2.0, 1.0) == pytest.approx(8.5)
    # The two branches meet at d = v_max^2 / a_max (0.5 m): 2 sqrt(0.25) = 0.5 / 1 + 1 / 2 = 1 s.
    assert reference_time_to_goal(0.5, 2.0, 1.0) == pytest.approx(1.0)
    assert reference_time_to_goal(0.3, 2.0, 1.0) == pytest.approx(2.0 * math.sqrt(0.15))
    np.testing.assert_allclose(reference_time_to_goal(np.array([-1.0, 0.0, 2.0]), np.array([1.0, 1.0, 0.5])),
                               [0.0, 0.0, 4.0])


def _metrics(arrival_step, reference_time, dt=0.1):
    arrival_step = np.asarray(arrival_step)
    e, n = arrival_step.shape
    zeros = np.zeros((e, n))
    return episode_metrics(steps=np.full(e, 200), returns=zeros, violations=np.zeros(e, dtype=int),
                           min_separation=np.full(e, 3.0), arrival_step=arrival_step, active_steps=zeros,
                           correction_sum=zeros, deadlocked=np.zeros((e, n), dtype=bool), dt=dt,
                           reference_time=None if reference_time is None else np.asarray(reference_time))


def test_timely_goals_hand_case():
    # Arrivals at 4 s, 10 s and never; references 2.5 s, 4 s, 1 s: timely (4 <= 5), late (10 > 8), missed.
    episodes, summary = _metrics([[40, 100, -1]], [[2.5, 4.0, 1.0]])
    assert TIMELY_FACTOR == 2.0
    assert summary["timely_goals"] == pytest.approx(1 / 3) and episodes[0]["timely_goals"] == pytest.approx(1 / 3)
    assert summary["goals_reached"] == pytest.approx(2 / 3)
    # Exactly twice the reference counts as timely; a vehicle at its goal at the start (step 0) too.
    episodes, summary = _metrics([[50, 0], [51, 0]], [[2.5, 0.0], [2.5, 0.0]])
    assert [e["timely_goals"] for e in episodes] == [1.0, 0.5] and summary["timely_goals"] == 0.75
    _, summary = _metrics([[40]], None)
    assert summary["timely_goals"] is None


def test_tally_reference_is_the_start_distance():
    """The reference a rollout uses is the bang-bang time over the start's straight line to within the
    goal tolerance, with the vehicle's own a_max and v_max; GoalSeeker unshielded, alone, arrives in time."""
    from ca_env.core import SwarmCore
    from ca_env.episode import EpisodeTally

    config = EnvConfig(scenario="crossing", n_agents=2, dt=0.05, max_steps=800, start_check="off",
                       a_max=(1.0, 2.0), v_max=(3.0, 1.5))
    tol = config.goal_tolerance
    start = {"positions": np.array([[[0.0, 0.0], [0.0, 200.0]]]), "velocities": np.zeros((1, 2, 2)),
             "goals": np.array([[[30.0 + tol, 0.0], [0.0, 200.0 + tol + 0.5]]])}
    core = SwarmCore(config, batch_size=1)
    core.reset(seeds=[0], options=start)
    tally = EpisodeTally(core)
    # Vehicle 0: 30 m > 3^2 / 1, so 30 / 3 + 3 / 1 = 13 s; vehicle 1: 0.5 m < 1.5^2 / 2, so 2 sqrt(0.5 / 2) = 1 s.
    np.testing.assert_allclose(tally.reference_time, [[13.0, 1.0]])
    result = rollout(config, make_policy("goal", config, seed=0), [0], reset_options=start)
    assert result.episodes[0]["goals_reached"] == 1.0 and result.episodes[0]["timely_goals"] == 1.0


def test_unshielded_is_timely_and_shielded_at_most_its_goals():
    config = EnvConfig(scenario="random", n_agents=8, dt=0.05, max_steps=1200, start_check="off")
    policy = make_policy("goal", config, seed=0)
    bare = rollout(config, policy, [0, 1, 2]).metrics
    assert bare["timely_goals"] == 1.0  # measured: the GoalSeeker nominal arrives within twice the bound
    shielded = rollout(config, policy, [0, 1, 2], law="bvc").metrics
    assert shielded["timely_goals"] <= shielded["goals_reached"]
    assert shielded["timely_goals"] < 1.0  # measured 0.79: the cells slow some vehicles past twice the bound


def test_compare_tables_show_timely_goals_and_na_for_older_summaries():
    import copy
    import json
    from pathlib import Path

    from train import compare

    recorded = json.loads((Path(__file__).parents[1] / "docs" / "compare-2026-12-16" / "summary.json").read_text())
    old = compare.markdown(recorded)  # recorded before the metric: its column says n/a, the page still renders
    header = next(line for line in old.splitlines() if line.startswith("| condition | goals |"))
    assert header.split(" | ")[2] == "timely goals"
    first_arm = next(iter(recorded["conditions"]))

    def table_row(page: str) -> str:  # the first arm's row of the first evaluation set's table
        lines = page.splitlines()
        start = next(k for k, line in enumerate(lines) if line.startswith("| condition | goals |"))
        return next(line for line in lines[start:] if line.startswith(f"| {first_arm} | "))

    assert table_row(old).split(" | ")[2] == "n/a"
    new = copy.deepcopy(recorded)
    for condition in new["conditions"].values():
        for entry in condition["eval"].values():
            entry["timely_goals"] = {"mean": 0.625, "ci95": 0.05}
    assert table_row(compare.markdown(new)).split(" | ")[2] == "0.62 ± 0.05"
