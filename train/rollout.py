"""Batched evaluation rollouts and the metrics every report uses.

Episodes for all seeds run side by side in one :class:`ca_env.SwarmCore` (one copy per
seed), with the policy and the shield applied to the whole batch at once. A copy that
finishes keeps stepping but is masked out of every metric.

Metric definitions (all counted from the vehicles' actual sampled positions):

* ``violations``: pair-steps with centre distance < ``d_min`` (unordered pairs).
* ``violations_per_1000_agent_steps``: ``1000 * violations / agent_steps``.
* ``episodes_with_violation``: share of episodes with at least one violation.
* ``min_separation``: smallest pair distance seen at any step (m), start included.
* ``goals_reached``: share of vehicles that came within ``goal_tolerance`` of their goal.
* ``mean_time_to_goal``: mean first-arrival time over the vehicles that arrived (s).
* ``mean_return``: per-agent episode return (shaped reward minus any intervention
  penalty), averaged over agents and episodes.
* ``intervention_rate``: share of agent-steps in which the shield overrode the policy.
* ``mean_correction``: mean ``|applied - proposed|`` over all agent-steps (m/s^2).
* ``deadlocked``: vehicles that did not reach their goal and whose position moved less
  than ``deadlock_distance`` over the last ``deadlock_window`` seconds of the episode
  (only counted in episodes at least that long): stuck, not merely slow.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from ca_env.config import EnvConfig
from ca_env.core import SwarmCore
from ca_env.dynamics import pairwise_distances
from shield.filter import filter_accelerations


@dataclass
class RolloutResult:
    """What :func:`rollout` measured.

    Attributes:
        metrics: the summary over all episodes (see the module docstring).
        episodes: one dict per seed with that episode's own figures.
        positions: ``(T + 1, B, N, 2)`` position history when ``record=True``, else None.
        active: ``(T, B, N)`` shield activity history when ``record=True``, else None.
    """

    metrics: dict[str, Any]
    episodes: list[dict[str, Any]] = field(default_factory=list)
    positions: np.ndarray | None = None
    active: np.ndarray | None = None


def rollout(
    config: EnvConfig,
    policy,
    seeds: Sequence[int],
    *,
    law: str = "none",
    shield_options: dict[str, Any] | None = None,
    intervention_penalty: float = 0.0,
    record: bool = False,
    progress: bool = False,
    deadlock_window: float = 10.0,
    deadlock_distance: float = 1.0,
    reset_options: dict[str, Any] | None = None,
) -> RolloutResult:
    """Run one episode per seed, in one batch, and measure it.

    Args:
        config: environment configuration.
        policy: an :class:`agents.ArrayPolicy` (``act_array`` on ``(B, N, D)``).
        seeds: one reset seed per episode.
        law: shield law name, ``"none"`` for no shield.
        shield_options: options of the law.
        intervention_penalty: subtracted from the reward per m/s^2 of correction.
        record: keep position and shield-activity histories.
        progress: show a progress bar over steps.
        deadlock_window, deadlock_distance: see the module docstring (s, m).
        reset_options: custom ``positions``/``velocities``/``goals`` for every copy.

    Returns:
        A :class:`RolloutResult`.
    """
    seeds = list(seeds)
    if not seeds:
        raise ValueError("rollout needs at least one seed")
    shield_options = dict(shield_options or {})
    core = SwarmCore(config, batch_size=len(seeds))
    core.reset(seeds=seeds, options=reset_options)
    b, n = len(seeds), config.n_agents
    observations = core.observe()
    alive = np.ones(b, dtype=bool)
    lengths = np.zeros(b, dtype=np.int64)
    returns = np.zeros((b, n))
    violations = np.zeros(b, dtype=np.int64)
    active_steps = np.zeros((b, n), dtype=np.int64)
    correction_sum = np.zeros((b, n))
    arrival_step = np.where(core.reached, 0, -1)
    min_separation = pairwise_distances(core.positions).min(axis=(-2, -1)) if n > 1 else np.full(b, np.inf)
    window = max(1, int(round(deadlock_window / config.dt)))
    history = [core.positions.copy()]
    active_history = []
    steps = range(config.max_steps)
    if progress:
        from tqdm.auto import tqdm

        steps = tqdm(steps, desc=f"{config.scenario} N={n} law={law}", unit="step", leave=False)
    for _ in steps:
        commanded = core.commanded_accelerations(policy.act_array(observations))
        result = filter_accelerations(
            core.positions, core.velocities, commanded,
            d_min=config.d_min, a_max=core.a_max, dt=config.dt, law=law, **shield_options,
        )
        output = core.step(result.accelerations)
        observations = output.observations
        live = alive[:, None]
        correction = result.correction
        lengths += alive
        returns += live * (output.rewards - intervention_penalty * correction)
        violations += alive * output.violating_pairs
        active_steps += live & result.active
        correction_sum += live * correction
        arrival_step = np.where((arrival_step < 0) & output.reached & live, lengths[:, None], arrival_step)
        min_separation = np.where(alive, np.minimum(min_separation, output.min_separation.min(axis=-1)), min_separation)
        history.append(core.positions.copy())
        if record:
            active_history.append(result.active.copy())
        alive &= ~(output.terminated | output.truncated)
        if not alive.any():
            break
    positions = np.stack(history)
    # Deadlock: displacement over the last `window` steps of each copy's own episode.
    end_index = lengths
    start_index = np.clip(end_index - window, 0, None)
    rows = np.arange(b)
    displacement = np.linalg.norm(positions[end_index, rows] - positions[start_index, rows], axis=-1)
    long_enough = (lengths >= window)[:, None]
    reached = arrival_step >= 0
    deadlocked = long_enough & ~reached & (displacement < deadlock_distance)
    agent_steps = lengths[:, None] * np.ones((1, n))
    times = arrival_step * config.dt
    episodes = [
        {
            "seed": seeds[k],
            "steps": int(lengths[k]),
            "violations": int(violations[k]),
            "min_separation": float(min_separation[k]),
            "goals_reached": float(reached[k].mean()),
            "mean_time_to_goal": float(times[k][reached[k]].mean()) if reached[k].any() else None,
            "mean_return": float(returns[k].mean()),
            "intervention_rate": float(active_steps[k].sum() / agent_steps[k].sum()),
            "mean_correction": float(correction_sum[k].sum() / agent_steps[k].sum()),
            "deadlocked": int(deadlocked[k].sum()),
        }
        for k in range(b)
    ]
    total_agent_steps = float(agent_steps.sum())
    metrics = {
        "episodes": b,
        "n_agents": n,
        "agent_steps": int(total_agent_steps),
        "violations": int(violations.sum()),
        "violations_per_1000_agent_steps": 1000.0 * float(violations.sum()) / total_agent_steps,
        "episodes_with_violation": float(np.mean(violations > 0)),
        "min_separation": float(min_separation.min()),
        "goals_reached": float(reached.mean()),
        "mean_time_to_goal": float(times[reached].mean()) if reached.any() else None,
        "mean_return": float(returns.mean()),
        "intervention_rate": float(active_steps.sum() / total_agent_steps),
        "mean_correction": float(correction_sum.sum() / total_agent_steps),
        "deadlocked": int(deadlocked.sum()),
    }
    return RolloutResult(
        metrics,
        episodes,
        positions if record else None,
        np.stack(active_history) if record and active_history else None,
    )
