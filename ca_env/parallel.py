"""The PettingZoo parallel environment: a thin dict <-> array layer over :class:`SwarmCore`."""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from ca_env.config import EnvConfig, real_array
from ca_env.core import PhysicalState, SwarmCore
from ca_env.episode import EpisodeRunner, EpisodeTally, Transition, info_rows


def make_config(config: EnvConfig | None = None, **overrides: Any) -> EnvConfig:
    """``config`` (default ``EnvConfig()``) with ``overrides`` applied and validated."""
    if config is not None and not isinstance(config, EnvConfig):
        raise TypeError(f"config must be an EnvConfig, got {type(config).__name__}")
    base = config or EnvConfig()
    return base.replace(**overrides) if overrides else base


def observation_space_for(config: EnvConfig) -> spaces.Box:
    """One agent's observation space (layout: :mod:`ca_env.observation`, then the task's entries:
    :meth:`ca_env.task.Task.observation_bounds`), shared by every adapter."""
    low, high = config.task_type.observation_bounds(config)
    return spaces.Box(low, high, dtype=np.float32)


def action_space_for(config: EnvConfig | None = None) -> spaces.Box:
    """One agent's action space: ``Box(-1, 1, (D,), float32)``, normalised acceleration (D = ``config.dim``, 2
    without a config)."""
    return spaces.Box(-1.0, 1.0, shape=(2 if config is None else config.dim,), dtype=np.float32)


#: Largest accepted |action| coordinate: past 1 an action is projected onto the unit disk, and
#: far past it its square would overflow.
ACTION_LIMIT = 1e6


class SwarmEnv(ParallelEnv):
    """N quadrotors (undamped double integrators, paper eq. (2)), planar or in space (``dim = 3``), going to goals.

    Agents are ``quad_0 ... quad_{N-1}``; the set is fixed for the episode. Separation
    violations are counted and penalised but never remove an agent. The episode ends
    for all agents together: terminated once every goal has been reached (or at the first
    violation if ``terminate_on_collision``), truncated after ``max_steps``.

    **Action** ``Box(-1, 1, (D,))`` (D = ``config.dim``, 2 or 3): the commanded acceleration is
    ``a_max_i * action``, projected onto the disk (ball) ``|a| <= a_max_i``. Actions inside the box but outside the
    unit disk, and actions outside the box, are projected radially (not clipped per
    axis). NaN/inf, a wrong shape or an unknown agent raise ``ValueError``. An agent
    missing from the action dict coasts (zero acceleration) for that step.

    **Observation** ``Box((4 + 5K,), float32)`` (``2 D + (2 D + 1) K`` in D dimensions), independent of N: own goal offset and
    velocity, then the K nearest neighbours' relative positions and velocities with a
    validity mask; the layout table is in :mod:`ca_env.observation`.

    **Reward** per agent and step: ``reward_progress * (decrease of goal distance, m)
    + reward_goal * [goal first reached] - penalty_separation * cost
    - penalty_effort * (|a| / a_max)^2``.

    **Infos** per agent, flat (docs/infos.md; every value a number or a fixed-shape array,
    the same keys at reset and at every step, so TorchRL's ``PettingZooWrapper`` carries
    them): ``cost`` (1.0 when closer than ``d_min`` to any other vehicle, the
    Safety-Gymnasium convention), ``min_separation`` (m), ``goal_distance`` (m), ``reached``
    (bool) and ``acceleration`` (``(2,)`` applied, m/s^2). When a shield filters the step
    (:attr:`shield` set, as :class:`shield.ShieldWrapper` does) also
    :data:`ca_env.episode.SHIELD_INFO_KEYS`: ``shield_active`` (bool), ``shield_proposed``
    and ``shield_applied`` (``(2,)`` m/s^2), ``shield_correction`` (m/s^2) and
    ``shield_threats`` (int). The episode's metrics (:func:`ca_env.episode.episode_metrics`,
    per-agent ``agent_*`` lists included) are :attr:`last_episode` after its last step. The
    nested ``info["shield"]``, ``info["episode"]`` and ``info["search"]`` of earlier
    versions raise ``KeyError`` naming their replacement (:class:`ca_env.episode.AgentInfo`).

    **Search task** (``config.task == "search"``, :mod:`ca_env.search`): the reward is the
    entropy decrease of the team's belief minus the same penalties, the episode terminates
    once every target is localised, the observation ends with belief slots, and every
    agent's info has :data:`ca_env.episode.SEARCH_INFO_KEYS` (``search_entropy``,
    ``search_target_entropy``, ``search_mean``, ``search_cov``, ``search_localised``,
    ``search_localisation_error``, ``search_bearings``); :meth:`belief` adds the particles.
    Every task, built in or a user's own (:mod:`ca_env.task`), comes in through the same hooks.

    **Shield**: :attr:`shield` (None by default; :class:`shield.ShieldWrapper` sets it) filters every
    step, so :meth:`step` keeps Gymnasium's signature; episodes are driven by
    :class:`ca_env.episode.EpisodeRunner`, as in every other adapter, which checks each start
    against the law's certified start condition (:attr:`certified_start`).

    **State** ``state()`` ``(6 N,)`` float32 (``3 D N`` in D dimensions): positions, velocities and goals of
    every vehicle, one row of ``3 D`` per vehicle; ``state_space`` bounds it.

    Args:
        config: an :class:`EnvConfig`; keyword ``overrides`` replace its fields.

    Attributes:
        last_episode: the metrics of the episode that ended at the last :meth:`step`
            (:func:`ca_env.episode.episode_metrics`, one episode's dict), None while one runs.
    """

    metadata = {"name": "quadswarm_v0", "render_modes": ["rgb_array", "human"], "is_parallelizable": True}

    def __init__(self, config: EnvConfig | None = None, **overrides: Any):
        self.config = make_config(config, **overrides)
        self.render_mode = self.config.render_mode
        self.possible_agents = self.config.agent_ids
        self.agents: list[str] = []
        self.core = SwarmCore(self.config, batch_size=1)
        self._runner = EpisodeRunner(self.core)  # the one episode driver (ca_env.episode)
        self._index = {agent: i for i, agent in enumerate(self.possible_agents)}
        self._trail: list[np.ndarray] = []
        self._renderer = None
        self._overlay = None
        self.last_transition: Transition | None = None
        self.last_episode: dict[str, Any] | None = None
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.config.dt))}
        limit = np.finfo(np.float32).max
        self.state_space = spaces.Box(-limit, limit, shape=(3 * self.config.dim * self.config.n_agents,), dtype=np.float32)

    @property
    def shield(self):
        """The shield callable that filters every step (:mod:`ca_env.episode`), or None (the default).
        :class:`shield.ShieldWrapper` sets it; settable between episodes."""
        return self._runner.shield

    @shield.setter
    def shield(self, value) -> None:
        self._runner.shield = value

    @property
    def certified_start(self) -> bool | None:
        """Whether the episode's start met the shield law's certified start condition
        (:func:`ca_env.episode.check_starts`, run at :meth:`reset` as ``EnvConfig.start_check`` says);
        None without a shield, for a law that states none, or before the first reset."""
        flag = self._runner.certified[0]
        return None if flag is None else bool(flag)

    @property
    def _tally(self) -> EpisodeTally:
        return self._runner.tally

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent: str) -> spaces.Box:
        return observation_space_for(self.config)

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent: str) -> spaces.Box:
        return action_space_for(self.config)

    def reset(self, seed: int | None = None, options: dict | None = None):
        observations = self._runner.reset(seeds=[seed], options=options)[0]
        self.agents = list(self.possible_agents)
        self._trail = [self.core.positions[0].copy()]
        self._overlay = None
        self.last_transition = None
        self.last_episode = None
        infos = self._infos(self._runner.reset_columns(0))
        return {agent: observations[i] for agent, i in self._index.items()}, infos

    def actions_to_array(self, actions: dict[str, Any]) -> np.ndarray:
        """Validate an action dict and stack it into ``(N, D)`` normalised actions.

        Raises:
            ValueError: unknown agent, wrong shape, or a non-finite value (names the agent).
        """
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict {{agent: action}}, got {type(actions).__name__}")
        dim = self.config.dim
        array = np.zeros((self.config.n_agents, dim))
        values = list(actions.values())
        index = self._index
        # The usual case, checked in one stacked numpy call instead of four per agent: known
        # agents, real-valued (D,) arrays, every |coordinate| within ACTION_LIMIT (False for
        # NaN and inf). Anything else goes through the agent-by-agent checks below, which
        # name the offending agent.
        if values and all(type(value) is np.ndarray and value.shape == (dim,) and value.dtype.kind in "iuf"
                          for value in values) and index.keys() >= actions.keys():
            stacked = np.array(values, dtype=float)
            if (np.abs(stacked) <= ACTION_LIMIT).all():
                if len(values) == len(index) and list(actions) == self.possible_agents:
                    return stacked  # every agent, in order: the stacked rows are the array
                array[[index[agent] for agent in actions]] = stacked
                return array
        for agent, action in actions.items():
            if agent not in self._index:
                raise ValueError(f"unknown agent {agent!r} in actions; agents are quad_0 ... quad_{self.config.n_agents - 1}")
            value = real_array(f"action for agent {agent!r}", action)
            if value.shape != (dim,):
                raise ValueError(f"action for agent {agent!r} has shape {value.shape}, expected ({dim},)")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"action for agent {agent!r} contains NaN or inf: {value}")
            if np.abs(value).max() > ACTION_LIMIT:
                raise ValueError(f"action for agent {agent!r} is {value}: normalised actions beyond +-{ACTION_LIMIT:g} "
                                 "are refused (anything past 1 is projected onto the unit disk anyway)")
            array[self._index[agent]] = value
        return array

    def step(self, actions: dict[str, Any], shield=None):
        """One step through :class:`ca_env.episode.EpisodeRunner`, the driver every caller shares,
        filtered by :attr:`shield` (set by :class:`shield.ShieldWrapper`).

        Args:
            actions: ``{agent: (D,) action}``.
            shield: the earlier form: a shield callable for this step only, instead of :attr:`shield`.
        """
        if not self.agents:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        array = self.actions_to_array(actions)[None]
        runner = self._runner
        if shield is None or shield is runner.shield:
            step = runner.step(array)
        else:
            kept, runner.shield = runner.shield, shield
            try:
                step = runner.step(array)
            finally:
                runner.shield = kept
        transition = step.transition
        output = transition.output
        self.last_transition = transition
        self._trail.append(self.core.positions[0].copy())
        terminated, truncated = bool(output.terminated[0]), bool(output.truncated[0])
        done = terminated or truncated
        agents, index = self.agents, self._index
        infos = self._infos(step.info_columns(0))
        if done:
            self.last_episode = runner.finish([0])[0][0]
        observations, rewards = list(output.observations[0]), step.rewards[0].tolist()  # rows; Python floats
        result = (
            {a: observations[index[a]] for a in agents},
            {a: rewards[index[a]] for a in agents},
            dict.fromkeys(agents, terminated),
            dict.fromkeys(agents, truncated),
            infos,
        )
        if done:
            self.agents = []
        return result

    def _infos(self, columns: dict[str, np.ndarray]) -> dict[str, dict[str, Any]]:
        # The one schema (ca_env.episode.info_rows): Python scalars and fresh (2,) rows, one dict per agent.
        shared = self.core.task.infos(0)  # the task's keys, the same for every agent (ca_env.task.Task.infos)
        return dict(zip(self._index, info_rows(columns, shared)))

    def belief(self, particles: bool = True) -> dict[str, Any] | None:
        """The search task's belief (:meth:`ca_env.search.SearchBelief.info`), with particles and
        weights by default; None for the goal task."""
        belief = getattr(self.core.task, "belief", None)  # a task that holds a belief (ca_env.task.SearchTask)
        return None if belief is None else belief.info(0, particles=particles)

    def physical_state(self) -> PhysicalState:
        """Current ``positions``, ``velocities``, ``goals`` ``(N, 2)`` and ``a_max`` ``(N,)``.

        This is the public accessor the shield reads; the arrays are copies.
        """
        return self.core.physical_state(0)

    def received_view(self, agent: str | None = None):
        """What each vehicle knows of the others (:class:`ca_env.comms.ReceivedView`).

        Args:
            agent: one agent's view (arrays ``(N, 2)``, ``(N,)``: the last message it received
                from each vehicle, its age, the noise bounds; its own state exact), or None for
                every agent's (``(N, N, ...)``, receiver x sender).
        """
        view = self.core.received_view()
        if agent is None:
            first = lambda bound: bound if np.ndim(bound) == 0 else bound[0]  # noqa: E731  (per-pair radii: ca_env.comms)
            return type(view)(view.positions[0], view.velocities[0], view.ages[0], first(view.position_noise),
                              first(view.velocity_noise))
        if agent not in self._index:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents[0]} ... {self.possible_agents[-1]}")
        return view.receiver(0, self._index[agent])

    def set_render_overlay(self, overlay: Any) -> None:
        """Extra drawing for the next frames (an :class:`ca_env.rendering.AvoidSetOverlay`).

        By default frames show what the shield did in the last step: the vehicles it
        overrode and the avoid regions it tested.
        """
        self._overlay = overlay

    def render(self):
        if self.render_mode is None:
            return None
        from ca_env.rendering import Renderer, overlay_of

        if self._renderer is None:
            self._renderer = Renderer(self.config, human=self.render_mode == "human")
        overlay = self._overlay
        if overlay is None and self.last_transition is not None and self.last_transition.regions is not None:
            transition = self.last_transition
            overlay = overlay_of(transition.active[0], transition.regions.select(0))
        belief = self.core.task.frame(0)  # what the task's painter draws (ca_env.task.Task.frame)
        frame = self._renderer.draw(
            self.physical_state(), np.asarray(self._trail[-40:]), overlay=overlay, time=float(self.core.steps[0]) * self.config.dt,
            belief=belief,
        )
        return frame if self.render_mode == "rgb_array" else None

    def state(self) -> np.ndarray:
        """Global state ``(N * 6,)``: positions, velocities and goals of every vehicle."""
        return self.core.global_state()[0]

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
