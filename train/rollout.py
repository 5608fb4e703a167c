"""Batched evaluation rollouts: one episode per seed, side by side, measured and optionally recorded.

Episodes for all seeds run in one :class:`ca_env.SwarmCore` (one copy per seed) through
:class:`ca_env.episode.EpisodeRunner` (the one episode driver), with the policy and the shield applied to the whole
batch at once. A copy that finishes keeps stepping but is masked out of every metric.
The metrics are those of :func:`ca_env.episode.episode_metrics` (definitions in
:mod:`ca_env.episode`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from ca_env.config import EnvConfig
from ca_env.core import SwarmCore
from ca_env.episode import DEADLOCK_DISTANCE, DEADLOCK_WINDOW, EpisodeRecord, EpisodeRunner
from shield import Shield


@dataclass
class RolloutResult:
    """What :func:`rollout` measured.

    Attributes:
        metrics: the summary over all episodes (see :mod:`ca_env.episode`), and
            ``certified_start``: whether every start met the law's certified start
            condition (:func:`ca_env.episode.check_starts`; None for laws that state none).
        episodes: one dict per seed with that episode's own figures, its ``seed`` and its
            ``certified_start``.
        record: the recorded episodes when ``record=True`` (GIFs and plots are drawn from
            it), else None.
        entropy: the task's trace (:meth:`ca_env.task.Task.trace`; the search task's team belief
            entropy, nats), ``(T + 1, B)``, at the start and after every step, NaN once a copy's
            episode has ended; None for a task that traces nothing (the goal task).
        final_state: the first episode (copy 0) as it ended: ``positions``, ``velocities``
            ``(N, 2)``, ``active`` ``(N,)`` (the shield's overrides at its last step) and ``steps``;
            kept at any N, without ``record`` (``ca-eval --image`` draws it).
    """

    metrics: dict[str, Any]
    episodes: list[dict[str, Any]] = field(default_factory=list)
    record: EpisodeRecord | None = None
    entropy: np.ndarray | None = None
    final_state: dict[str, Any] | None = None


def rollout(
    config: EnvConfig,
    policy,
    seeds: Sequence[int],
    *,
    law: str = "none",
    shield_options: dict[str, Any] | None = None,
    intervention_penalty: float = 0.0,
    record: bool = False,
    record_regions: bool = True,
    progress: bool = False,
    deadlock_window: float = DEADLOCK_WINDOW,
    deadlock_distance: float = DEADLOCK_DISTANCE,
    reset_options: dict[str, Any] | None = None,
) -> RolloutResult:
    """Run one episode per seed, in one batch, and measure it.

    Args:
        config: environment configuration.
        policy: an :class:`agents.ArrayPolicy` (``act_array`` on ``(B, N, D)``).
        seeds: one reset seed per episode.
        law: shield law name (:data:`shield.LAWS`); ``"none"`` projects the policy's
            commands and applies them.
        shield_options: options of the law.
        intervention_penalty: subtracted from the reward per m/s^2 of correction.
        record: keep the episodes (states, shield activity, and copy 0's avoid regions).
        record_regions: with ``record``, keep copy 0's avoid regions too (a GIF draws them; a
            separation plot does not, and at swarm scale they are thousands of outlines per step).
        progress: show a progress bar over steps.
        deadlock_window, deadlock_distance: the deadlock test (s, m).
        reset_options: custom ``positions``/``velocities``/``goals``, ``(N, 2)`` for every
            copy or ``(B, N, 2)`` one per copy.

    Returns:
        A :class:`RolloutResult`.
    """
    seeds = list(seeds)
    if not seeds:
        raise ValueError("rollout needs at least one seed")
    shield = Shield.for_config(law, config, **dict(shield_options or {}))
    core = SwarmCore(config, batch_size=len(seeds))
    runner = EpisodeRunner(core, shield, intervention_penalty, record=record,
                           record_regions=(0,) if record_regions else (), law=law,
                           deadlock_window=deadlock_window, deadlock_distance=deadlock_distance)
    observations = runner.reset(seeds=seeds, options=reset_options)  # the certified-start check included
    certified = runner.certified.copy()
    bind = getattr(policy, "bind", None)
    if callable(bind):  # a policy that plans on the simulation's public state (agents.InfoSeeker's belief)
        bind(core)
    trace = core.task.trace()  # the task's per-copy number (the search task's entropy), or None
    entropy = None if trace is None else [trace.copy()]
    steps = range(config.max_steps)
    if progress:
        from tqdm.auto import tqdm

        steps = tqdm(steps, desc=f"{config.scenario} N={config.n_agents} law={law}", unit="step", leave=False)
    final_state = None
    for step in steps:
        # A copy that finished keeps stepping but is no longer counted (runner.alive).
        result = runner.step(policy.act_array(observations))
        observations = result.observations
        if entropy is not None:
            entropy.append(np.where(result.counted, core.task.trace(), np.nan))
        # Copy 0's episode ends here (at the latest at max_steps >= 1, truncated): keep its state.
        if len(result.finished) and result.finished[0] == 0:
            final_state = {"positions": core.positions[0].copy(), "velocities": core.velocities[0].copy(),
                           "active": np.array(result.transition.active[0], dtype=bool), "steps": step + 1}
        if not runner.alive.any():
            break
    episodes, metrics = runner.finish()
    for k, (seed, episode) in enumerate(zip(seeds, episodes)):
        episode["seed"] = seed
        episode["certified_start"] = None if certified[k] is None else bool(certified[k])
    metrics["certified_start"] = None if certified[0] is None else bool(all(certified))
    return RolloutResult(metrics, episodes, runner.record() if record else None,
                         None if entropy is None else np.stack(entropy), final_state)


def held_entropy(entropy: np.ndarray, length: int | None = None) -> np.ndarray:
    """``(T + 1, B)`` entropy traces (:attr:`RolloutResult.entropy`) with each copy's NaNs, after its episode
    ended, set to its last value (the search is over, the belief no longer changes); with ``length``, rows
    are added, holding the last one, up to ``length`` (a batch that ended early has a shorter trace)."""
    held = np.array(entropy, dtype=float)
    for t in range(1, held.shape[0]):
        held[t] = np.where(np.isnan(held[t]), held[t - 1], held[t])
    if length is not None and held.shape[0] < length:
        held = np.concatenate([held, np.repeat(held[-1:], length - held.shape[0], axis=0)])
    return held
