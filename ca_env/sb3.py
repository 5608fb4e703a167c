"""Stable-Baselines3 adapter: ``B`` copies of the swarm as one ``VecEnv`` of ``B * N`` rows.

Parameter-shared training treats every (copy, agent) pair as one SB3 "environment":
row ``b * N + i`` is agent ``quad_i`` of copy ``b`` (copy-major). All copies live in one
:class:`ca_env.core.SwarmCore` and are stepped as arrays; the only per-row Python work
is building the ``infos`` list that SB3's API requires.

The contract is that of SB3's ``DummyVecEnv`` wrapped in a ``Monitor``:

* ``dones = terminated | truncated``; an episode ends for all ``N`` rows of a copy
  together, and the finished copies are reset in the same step. Their rows carry
  ``infos[r]["terminal_observation"]`` (the last observation of the episode) and the
  returned observation is the first of the next episode.
* ``infos[r]["TimeLimit.truncated"] = truncated and not terminated`` on every step.
* At episode end ``infos[r]["episode"] = {"r": return, "l": length, "t": elapsed}`` as
  SB3's ``Monitor`` writes it, so SB3 algorithms log ``ep_rew_mean``/``ep_len_mean``.
* Every row carries the per-agent infos of :class:`ca_env.SwarmEnv`, in the one flat
  schema (docs/infos.md, :func:`ca_env.episode.info_rows`): ``cost``, ``min_separation``,
  ``goal_distance``, ``reached`` and ``acceleration``, and when a shield is used the
  shield's fields ``shield_active`` (bool), ``shield_proposed`` and ``shield_applied``
  (``(2,)``, m/s^2), ``shield_correction`` (m/s^2) and ``shield_threats`` (int), as the
  PettingZoo wrapper's. The nested ``info["shield"]`` of earlier versions raises
  ``KeyError`` naming them (:class:`RowInfo`).
* At episode end the first row of the copy (``b * N``) carries ``episode_stats``:
  swarm-level metrics of that episode, from :func:`ca_env.episode.episode_metrics`, and
  ``certified_start`` (whether its start met the shield law's certified start condition,
  checked at every reset as ``EnvConfig.start_check`` says; None without one).

The shield is passed in (any shield callable, :mod:`ca_env.episode`; for example
``shield.Shield("robust", d_min=config.d_min, dt=config.dt)``), and every step goes
through :func:`ca_env.episode.shielded_step`, the path all callers share.
"""

from __future__ import annotations

import numbers
import time
import warnings
from collections import deque
from typing import Any, Callable

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from ca_env.config import EnvConfig, real_array
from ca_env.core import SwarmCore
from ca_env.parallel import ACTION_LIMIT, action_space_for, observation_space_for
from ca_env.episode import RETIRED_INFO_KEYS, AgentInfo, EpisodeRunner, EpisodeTally, checked_penalty, info_rows

#: Number of finished episodes kept in :attr:`SwarmVecEnv.episode_stats_buffer`.
STATS_WINDOW = 100

#: The swarm-level metrics in ``episode_stats`` (see :func:`ca_env.episode.episode_metrics`).
EPISODE_STATS_KEYS = (
    "steps",
    "violations",
    "violations_per_1000_agent_steps",
    "min_separation",
    "goals_reached",
    "mean_time_to_goal",
    "mean_return",
    "intervention_rate",
    "mean_correction",
    "deadlocked",
)


class RowInfo(AgentInfo):
    """One row's info: an :class:`ca_env.episode.AgentInfo` whose ``episode`` key is SB3's ``Monitor``
    record (so only ``info["shield"]`` is refused)."""

    retired = {key: message for key, message in RETIRED_INFO_KEYS.items() if key == "shield"}


def _mean_stats(episodes) -> dict[str, float]:
    """Mean of each :data:`EPISODE_STATS_KEYS` entry over ``episodes`` (missing values skipped)."""
    if not episodes:
        return {}
    means = {}
    for key in EPISODE_STATS_KEYS:
        values = [stats[key] for stats in episodes if stats[key] is not None]
        means[key] = float(np.mean(values)) if values else float("nan")
    return means


class SwarmVecEnv(VecEnv):
    """``n_envs`` copies of the swarm as an SB3 ``VecEnv`` with one row per (copy, agent).

    Args:
        config: the environment configuration (shared by every copy).
        n_envs: number of independent copies ``B``; ``num_envs = B * N``.
        shield: a shield callable (:mod:`ca_env.episode`), e.g. :class:`shield.Shield`;
            None applies the policy's commands.
        intervention_penalty: reward penalty per m/s^2 of shield correction, >= 0.
        seed: if given, the first :meth:`reset` seeds copy ``b`` with ``seed + b``
            (as :meth:`seed` does).

    Observation space: the per-agent ``Box`` of :class:`ca_env.SwarmEnv`; action space
    ``Box(-1, 1, (D,))`` (D = ``config.dim``). Observations and rewards are float32, dones bool.

    The metrics of the last :data:`STATS_WINDOW` episodes are kept in
    :attr:`episode_stats_buffer`; :meth:`mean_episode_stats` averages them for a logger.

    Raises:
        ValueError: invalid ``n_envs``, a shield that is not callable, or a negative /
            non-finite ``intervention_penalty``.
    """

    #: Attributes that :meth:`set_attr` refuses to change (they fix the batch layout).
    READ_ONLY_ATTRIBUTES = frozenset(
        {"config", "core", "n_envs", "n_agents", "num_envs", "observation_space", "action_space", "shield",
         "render_mode", "metadata", "episode_stats_buffer", "tally"}
    )

    def __init__(
        self,
        config: EnvConfig,
        n_envs: int = 1,
        *,
        shield: Callable | None = None,
        intervention_penalty: float = 0.0,
        seed: int | None = None,
    ):
        if not isinstance(config, EnvConfig):
            raise TypeError(f"config must be an EnvConfig, got {type(config).__name__}")
        if isinstance(n_envs, bool) or not isinstance(n_envs, numbers.Integral) or n_envs < 1:
            raise ValueError(f"n_envs must be an integer >= 1, got {n_envs!r}")
        if shield is not None and not callable(shield):
            raise ValueError(
                f"shield must be a shield callable or None, got {shield!r}; "
                "build one with shield.Shield(law, d_min=config.d_min, dt=config.dt)"
            )
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, numbers.Integral)):
            raise ValueError(f"seed must be an integer or None, got {seed!r}")

        self.config = config
        self.n_envs = int(n_envs)
        self.n_agents = config.n_agents
        self.render_mode = config.render_mode
        self.core = SwarmCore(config, batch_size=self.n_envs)
        # The one episode driver (ca_env.episode): start check, shield, penalty, tally, same-step auto-reset.
        self.runner = EpisodeRunner(self.core, shield, checked_penalty(intervention_penalty), auto_reset=True)
        self.episode_stats_buffer: deque[dict[str, float]] = deque(maxlen=STATS_WINDOW)

        super().__init__(self.n_envs * self.n_agents, observation_space_for(config), action_space_for(config))

        self._actions: np.ndarray | None = None
        self._started = False
        self._t_start = time.time()
        self._renderer = None
        self._trail: deque[np.ndarray] = deque(maxlen=40)
        self._last_transition = None
        if seed is not None:
            self.seed(int(seed))

    # ------------------------------------------------------------------ properties

    @property
    def intervention_penalty(self) -> float:
        """Reward penalty per m/s^2 of shield correction (settable; validated), applied by the runner."""
        return self.runner.intervention_penalty

    @intervention_penalty.setter
    def intervention_penalty(self, value: float) -> None:
        self.runner.intervention_penalty = value

    @property
    def shield(self) -> Callable | None:
        """The shield callable (read-only: build a new adapter for another)."""
        return self.runner.shield

    @property
    def tally(self) -> EpisodeTally:
        """The runner's :class:`ca_env.episode.EpisodeTally` of the running episodes."""
        return self.runner.tally

    @property
    def shielded(self) -> bool:
        """Whether a shield filters the policy's commands."""
        return self.shield is not None

    # ------------------------------------------------------------------ episode statistics

    def mean_episode_stats(self) -> dict[str, float]:
        """Mean of each ``episode_stats`` entry over the last :data:`STATS_WINDOW` episodes.

        Keys: :data:`EPISODE_STATS_KEYS`, as defined by :func:`ca_env.episode.episode_metrics`
        (``mean_time_to_goal`` over the episodes where some vehicle arrived). Empty before
        any episode ended.
        """
        return _mean_stats(self.episode_stats_buffer)

    # ------------------------------------------------------------------ VecEnv API

    def seed(self, seed: int | None = None) -> list[int | None]:
        """Seed the next :meth:`reset`: copy ``b`` gets ``seed + b`` (all rows of a copy share it).

        Returns the per-row seeds (``num_envs`` entries, ``seed + row // N``).
        """
        if seed is None:
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max, dtype=np.uint32))
        n = self.n_agents
        self._seeds = [int(seed) + row // n for row in range(self.num_envs)]
        return list(self._seeds)

    def reset(self) -> np.ndarray:
        """Start new episodes in every copy; returns ``(num_envs, D)`` float32 observations.

        Seeds set by :meth:`seed` (or the constructor) and options set by
        :meth:`set_options` are used once, then cleared. A copy's options are those of its
        first row (``b * N``): ``positions``, ``velocities``, ``goals`` as in
        :meth:`ca_env.SwarmEnv.reset`.
        """
        n = self.n_agents
        seeds = [self._seeds[b * n] for b in range(self.n_envs)]
        options = [self._options[b * n] for b in range(self.n_envs)]
        if any(options):
            for b in range(self.n_envs):
                self.core.reset(indices=[b], seeds=[seeds[b]], options=options[b] or None)
            observations = self.runner.begin()
        else:
            observations = self.runner.reset(seeds=seeds)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._actions = None
        self._started = True
        self._trail.clear()
        self._last_transition = None
        if self.render_mode is not None:
            self._trail.append(self.core.positions[0].copy())
        return observations.reshape(self.num_envs, -1)

    def step_async(self, actions: np.ndarray) -> None:
        """Validate and store ``(num_envs, D)`` normalised actions for :meth:`step_wait` (D = ``config.dim``).

        Raises:
            RuntimeError: :meth:`reset` was never called.
            ValueError: wrong shape or a NaN/inf entry (names the row, copy and agent).
        """
        if not self._started:
            raise RuntimeError("step() called before reset(); call reset() first")
        array = np.array(real_array("actions", actions))
        if np.isfinite(array).all() and array.size and np.abs(array).max() > ACTION_LIMIT:
            raise ValueError(f"actions beyond +-{ACTION_LIMIT:g} are refused (past 1 they are projected onto the unit disk)")
        dim = self.config.dim
        if array.shape != (self.num_envs, dim):
            raise ValueError(
                f"actions have shape {array.shape}, expected ({self.num_envs}, {dim}): "
                f"one row per (copy, agent), {self.n_envs} copies x {self.n_agents} agents"
            )
        finite = np.isfinite(array).all(axis=-1)
        if not finite.all():
            bad = np.flatnonzero(~finite)
            row = int(bad[0])
            raise ValueError(
                f"action row {row} (copy {row // self.n_agents}, agent quad_{row % self.n_agents}) contains NaN or inf: "
                f"{array[row]}" + (f" ({len(bad)} bad rows in all)" if len(bad) > 1 else "")
            )
        self._actions = array.reshape(self.n_envs, self.n_agents, dim)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without a pending step_async()")
        actions, self._actions = self._actions, None
        n = self.n_agents
        step = self.runner.step(actions)  # finished copies are reset within it
        done_copies = step.done
        time_limit = np.repeat(step.truncated & ~step.terminated, n)
        infos = info_rows(step.info_columns(extra={"TimeLimit.truncated": time_limit}), row_type=RowInfo)
        if len(step.finished):
            self._finish_episodes(step, infos)
            for b in step.finished.tolist():
                for row in range(b * n, (b + 1) * n):
                    self.reset_infos[row] = {}

        if self.render_mode is not None:
            self._last_transition = None if done_copies[0] else step.transition
            if done_copies[0]:
                self._trail.clear()
            self._trail.append(self.core.positions[0].copy())
        return (
            step.observations.reshape(self.num_envs, -1),
            step.rewards.astype(np.float32).reshape(-1),
            np.repeat(done_copies, n),
            infos,
        )

    def _finish_episodes(self, step, infos: list) -> None:
        """Write ``terminal_observation``, ``episode`` and ``episode_stats`` for the copies that finished in ``step``."""
        n = self.n_agents
        rounded_returns = np.round(step.returns, 6).tolist()
        elapsed = round(time.time() - self._t_start, 6)
        for k, b in enumerate(step.finished.tolist()):
            episode = step.episodes[k]
            length = episode["steps"]
            for i in range(n):
                info = infos[b * n + i]
                info["terminal_observation"] = step.terminal_observations[k, i]
                info["episode"] = {"r": rounded_returns[k][i], "l": length, "t": elapsed}
            stats = {key: episode[key] for key in EPISODE_STATS_KEYS}
            stats["certified_start"] = None if step.certified[k] is None else bool(step.certified[k])
            infos[b * n]["episode_stats"] = stats
            self.episode_stats_buffer.append(stats)

    def close(self) -> None:
        if self._renderer is not None:
            close = getattr(self._renderer, "close", None)
            if close is not None:
                close()
            self._renderer = None

    def _frame(self):
        if self.render_mode is None:
            return None
        try:
            from ca_env.rendering import Renderer, overlay_of
        except ImportError:
            warnings.warn("ca_env.rendering is not available; SwarmVecEnv.render() returns None", stacklevel=3)
            return None
        if self._renderer is None:
            self._renderer = Renderer(self.config, human=self.render_mode == "human")
        trail = np.asarray(self._trail) if self._trail else self.core.positions[:1].copy()
        overlay = None
        last = self._last_transition
        if last is not None and last.regions is not None:  # what the shield did in copy 0's last step
            overlay = overlay_of(last.active[0], last.regions.select(0))
        frame = self._renderer.draw(
            self.core.physical_state(0), trail, overlay=overlay, time=float(self.core.steps[0]) * self.config.dt,
            belief=self.core.task.frame(0),  # what the task draws (ca_env.task.Task.frame)
        )
        return frame if self.render_mode == "rgb_array" else None

    def get_images(self) -> list:
        """A one-element list: the frame of copy 0 (drawing every copy would be costly)."""
        return [self._frame()]

    def render(self, mode: str | None = None):
        """Draw copy 0: an RGB array when ``config.render_mode == "rgb_array"``, else None."""
        if mode is not None and mode != self.render_mode:
            warnings.warn(f"render mode is fixed by config.render_mode={self.render_mode!r}, got mode={mode!r}", stacklevel=2)
            return None
        return self._frame()

    # ------------------------------------------------------------------ attribute access

    def _rows(self, indices: VecEnvIndices) -> list[int]:
        rows = list(self._get_indices(indices))
        for row in rows:
            if isinstance(row, bool) or not isinstance(row, numbers.Integral) or not -self.num_envs <= row < self.num_envs:
                raise IndexError(f"env index {row!r} out of range for {self.num_envs} rows")
        return rows

    def _own_attribute(self, name: str, kind: str) -> Any:
        if not isinstance(name, str) or name.startswith("_") or not hasattr(self, name):
            raise AttributeError(
                f"SwarmVecEnv has no public {kind} {name!r}: all rows share one adapter over one SwarmCore, "
                f"so get_attr/set_attr/env_method reach only the adapter's own attributes (e.g. 'config', "
                f"'shield', 'intervention_penalty', 'core')"
            )
        return getattr(self, name)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The adapter's attribute ``attr_name``, once per requested row (the value is shared)."""
        rows = self._rows(indices)
        value = self._own_attribute(attr_name, "attribute")
        return [value for _ in rows]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set the adapter's attribute ``attr_name``; it is shared, so ``indices`` must cover every row.

        Raises:
            AttributeError: unknown or private attribute, or one of :data:`READ_ONLY_ATTRIBUTES`.
            ValueError: ``indices`` is a strict subset of the rows.
        """
        rows = self._rows(indices)
        self._own_attribute(attr_name, "attribute")
        if attr_name in self.READ_ONLY_ATTRIBUTES:
            raise AttributeError(f"SwarmVecEnv.{attr_name} is read-only; build a new SwarmVecEnv instead")
        if callable(getattr(self, attr_name)) and not callable(value):
            raise AttributeError(f"SwarmVecEnv.{attr_name} is a method; refusing to overwrite it")
        if sorted(row % self.num_envs for row in rows) != list(range(self.num_envs)):
            raise ValueError(
                f"SwarmVecEnv.{attr_name} is shared by all {self.num_envs} rows; set_attr needs indices=None (all rows)"
            )
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Call the adapter's method ``method_name`` once; its result is repeated per requested row."""
        rows = self._rows(indices)
        method = self._own_attribute(method_name, "method")
        if not callable(method):
            raise AttributeError(f"SwarmVecEnv.{method_name} is not a method")
        result = method(*method_args, **method_kwargs)
        return [result for _ in rows]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """No row is a wrapped gym env: ``[False] * len(indices)``."""
        return [False for _ in self._rows(indices)]


class MixedSwarmVecEnv(VecEnv):
    """Several :class:`SwarmVecEnv` (e.g. different scenarios and N) as one ``VecEnv``.

    Rows are the sub-environments' rows, concatenated in order. Every sub-environment
    must share the observation and action spaces (the same ``neighbors_observed``),
    which is what lets one shared policy train on a mix of swarm sizes.

    Args:
        envs: the sub-environments.
    """

    def __init__(self, envs: list[SwarmVecEnv]):
        if not envs:
            raise ValueError("MixedSwarmVecEnv needs at least one sub-environment")
        first = envs[0]
        for env in envs[1:]:
            if env.observation_space != first.observation_space:
                raise ValueError("all sub-environments must share one observation space (same neighbors_observed)")
        self.envs = list(envs)
        self._bounds = np.cumsum([0] + [env.num_envs for env in envs])
        super().__init__(int(self._bounds[-1]), first.observation_space, first.action_space)

    def _split(self, array: np.ndarray) -> list[np.ndarray]:
        return [array[self._bounds[k] : self._bounds[k + 1]] for k in range(len(self.envs))]

    def seed(self, seed: int | None = None) -> list[int | None]:
        """Sub-environment ``k`` is seeded with ``seed + 1000 * k`` (its copies then add their index)."""
        return [s for k, env in enumerate(self.envs) for s in env.seed(None if seed is None else seed + 1000 * k)]

    def reset(self) -> np.ndarray:
        observations = [env.reset() for env in self.envs]
        self.reset_infos = [info for env in self.envs for info in env.reset_infos]
        return np.concatenate(observations)

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions)
        if actions.shape[:1] != (self.num_envs,):
            raise ValueError(f"actions must have shape ({self.num_envs}, {self.action_space.shape[0]}), got {actions.shape}")
        for env, part in zip(self.envs, self._split(actions)):
            env.step_async(part)

    def step_wait(self) -> VecEnvStepReturn:
        results = [env.step_wait() for env in self.envs]
        observations, rewards, dones, infos = zip(*results)
        return np.concatenate(observations), np.concatenate(rewards), np.concatenate(dones), [i for part in infos for i in part]

    def mean_episode_stats(self) -> dict[str, float]:
        """Episode-weighted mean of the sub-environments' :meth:`SwarmVecEnv.mean_episode_stats`."""
        return _mean_stats([stats for env in self.envs for stats in env.episode_stats_buffer])

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def _locate(self, indices: VecEnvIndices) -> list[tuple[SwarmVecEnv, int]]:
        rows = range(self.num_envs) if indices is None else ([indices] if isinstance(indices, int) else list(indices))
        located = []
        for row in rows:
            k = int(np.searchsorted(self._bounds, row, side="right") - 1)
            located.append((self.envs[k], row - int(self._bounds[k])))
        return located

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [env.get_attr(attr_name, row)[0] for env, row in self._locate(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if indices is not None:
            raise ValueError("MixedSwarmVecEnv.set_attr sets a value on every sub-environment; pass indices=None")
        for env in self.envs:
            env.set_attr(attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        return [env.env_method(method_name, *method_args, indices=row, **method_kwargs)[0] for env, row in self._locate(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._locate(indices)]
