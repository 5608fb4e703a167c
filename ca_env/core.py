"""Batched swarm simulation: B independent copies of N vehicles, stepped as arrays.

This is the only place where the environment advances physics. The PettingZoo env
(B = 1) and the SB3 adapter (B copies) are thin translation layers over it; the
equations themselves live in :mod:`ca_env.dynamics`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from ca_env.comms import LINK_BYTES_PER_PAIR, Comms, ReceivedView, perfect_view
from ca_env.config import POSITION_LIMIT, VELOCITY_LIMIT, EnvConfig, check_pair_memory, real_array, within_bound
from ca_env.dynamics import (
    integrate, nearest_neighbors, over_speed, pairwise_distances, project_to_disk, separation_coordinates,
    separation_summary, speed_limited, vector_length,
)
from ca_env.neighbors import DENSE_LIMIT, closest_pair, swarm_separation
from ca_env.observation import (
    OBSERVATION_LIMIT, SLOT_POSITION,
    SLOT_VELOCITY, layout, neighbor_slots, observation_size,
)
from ca_env.scenarios import SCENARIOS, check_start

RESET_OPTION_KEYS = ("positions", "velocities", "goals")
_SINGULAR = {"positions": "position", "velocities": "velocity", "goals": "goal"}
_OPTION_LIMITS = {"positions": (POSITION_LIMIT, "m"), "velocities": (VELOCITY_LIMIT, "m/s"), "goals": (POSITION_LIMIT, "m")}


@dataclass(frozen=True)
class PhysicalState:
    """Physical state of one swarm, as the shield reads it.

    Attributes:
        positions: ``(N, D)`` m (D = ``EnvConfig.dim``, 2 or 3).
        velocities: ``(N, D)`` m/s.
        goals: ``(N, D)`` m.
        a_max: ``(N,)`` m/s^2.
    """

    positions: np.ndarray
    velocities: np.ndarray
    goals: np.ndarray
    a_max: np.ndarray


@dataclass(frozen=True)
class StepOutput:
    """Arrays produced by one batched step; ``B`` copies of ``N`` vehicles.

    Attributes:
        observations: ``(B, N, D)`` float32, the layout of :mod:`ca_env.observation`.
        rewards: ``(B, N)``.
        terminated: ``(B,)`` bool: every goal reached, or a collision when configured.
        truncated: ``(B,)`` bool: ``max_steps`` reached.
        cost: ``(B, N)`` 1.0 where the vehicle is closer than ``d_min`` to another.
        min_separation: ``(B, N)`` distance to the nearest neighbour, m.
        goal_distance: ``(B, N)`` m.
        reached: ``(B, N)`` bool, goal reached at some step of this episode.
        violating_pairs: ``(B,)`` int, unordered pairs closer than ``d_min``.
        accelerations: ``(B, N, D)`` accelerations actually applied, m/s^2.
    """

    observations: np.ndarray
    rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    cost: np.ndarray
    min_separation: np.ndarray
    goal_distance: np.ndarray
    reached: np.ndarray
    violating_pairs: np.ndarray
    accelerations: np.ndarray


def _checked_array(name: str, value: Any, n_agents: int, copies: int, dim: int = 2) -> np.ndarray:
    """A reset option as ``(copies, N, D)``: one ``(N, D)`` start for every copy, or one per copy.

    Real numbers only (not bools or complex), finite and within the model's bounds
    (:data:`ca_env.config.POSITION_LIMIT` for positions and goals, ``VELOCITY_LIMIT`` for
    velocities).
    """
    expected = f"({n_agents}, {dim})" + (f" or ({copies}, {n_agents}, {dim})" if copies > 1 else "")
    where = f"reset options[{name!r}]"
    try:
        array = real_array(where, value)
    except ValueError as error:
        raise ValueError(f"{error}; expected a numeric array of shape {expected}") from None
    if array.shape == (n_agents, dim):
        array = np.broadcast_to(array, (copies, n_agents, dim))
    elif array.shape != (copies, n_agents, dim):
        raise ValueError(f"{where} has shape {array.shape}, expected {expected}")
    within_bound(where, array, *_OPTION_LIMITS[name])
    return array


def check_link_memory(config: EnvConfig, batch_size: int) -> None:
    """``ValueError`` when the ``N x N`` tables that communication and sensing conditions keep
    (:mod:`ca_env.comms`) for ``batch_size`` copies cannot fit in this machine's memory
    (:func:`ca_env.config.check_pair_memory`); nothing to check without conditions."""
    if config.has_conditions:
        n = config.n_agents
        check_pair_memory(batch_size * n * n, LINK_BYTES_PER_PAIR,
                          "the N x N tables of the communication and sensing conditions (ca_env.comms) for {copies} "
                          "of N = {n:,} vehicles", "use fewer vehicles or copies, or no communication conditions",
                          copies=f"{batch_size} cop{'y' if batch_size == 1 else 'ies'}", n=n)


class SwarmCore:
    """``B`` copies of the swarm, stepped together.

    Every copy owns a ``np.random.Generator``; all randomness (scenario sampling) flows
    from the seeds given to :meth:`reset`, so a copy's episodes are reproducible.

    The state is public and read-only for callers (write it through :meth:`reset`):
    ``positions``, ``velocities``, ``goals`` ``(B, N, D)`` (D = ``config.dim``); ``a_max`` ``(B, N)``; ``steps``
    ``(B,)``; ``reached`` and ``goal_distance`` ``(B, N)``; ``min_separation`` ``(B, N)`` each
    vehicle's distance to its nearest neighbour (``inf`` for N = 1); ``distances`` ``(B, N, N)`` the
    current pair distances (``inf`` on the diagonal), kept up to ``dense_limit`` vehicles and None
    above; ``task`` the task's instance (:mod:`ca_env.task`, ``config.task_type(config, B)``), whose
    hooks add its state, observation entries, reward and termination; ``search``, for
    ``task="search"``, the targets and the team's belief (``task.belief``,
    :class:`ca_env.search.SearchBelief`, its own generators), else None.

    Above ``dense_limit`` vehicles the core keeps no ``N x N`` array: it finds each vehicle's
    observed neighbours and the violating pairs with :func:`ca_env.neighbors.swarm_separation`
    (a k-d tree, O(N log N)), which gives the same values bit for bit; ``neighbors`` and
    ``neighbor_distances`` ``(B, N, max(K, 1))`` then hold its table (None otherwise). With a
    communication condition on (``EnvConfig.has_conditions``) the core stays dense at any N:
    :mod:`ca_env.comms` keeps every receiver's view of every sender, an ``N x N`` table itself.

    Args:
        config: the environment configuration.
        batch_size: number of independent copies ``B``.
        dense_limit: most vehicles for the dense distance matrix (default
            :data:`ca_env.neighbors.DENSE_LIMIT`; the tests move it to compare the two paths).

    Raises:
        ValueError: ``batch_size < 1``, or communication conditions whose ``N x N`` tables cannot fit
            in memory (:func:`check_link_memory`).
    """

    def __init__(self, config: EnvConfig, batch_size: int = 1, dense_limit: int = DENSE_LIMIT):
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        self.config = config
        self.batch_size = batch_size
        n = config.n_agents
        # The communication conditions keep every receiver's view of every sender (ca_env.comms), an
        # N x N table already, and their observations rank the neighbours as received: dense.
        self.dense = n <= dense_limit or config.has_conditions
        check_link_memory(config, batch_size)  # before any N x N array is allocated
        self.scenario = SCENARIOS[config.scenario]
        self.rngs = [np.random.default_rng() for _ in range(batch_size)]
        self.dim = dim = config.dim
        self.positions = np.zeros((batch_size, n, dim))
        self.velocities = np.zeros((batch_size, n, dim))
        self.goals = np.zeros((batch_size, n, dim))
        self.a_max = np.broadcast_to(config.a_max_array, (batch_size, n)).copy()
        self.v_max = config.v_max_array  # (N,) m/s per vehicle, or None (no limit)
        self.v_max_z = config.v_max_z  # m/s, the vertical bound in space, or None
        self.steps = np.zeros(batch_size, dtype=np.int64)
        self.reached = np.zeros((batch_size, n), dtype=bool)
        self.goal_distance = np.zeros((batch_size, n))
        self.distances = np.full((batch_size, n, n), np.inf) if self.dense else None
        self.min_separation = np.full((batch_size, n), np.inf)
        k_table = max(min(config.neighbors_observed, n - 1), 1)
        self.neighbors = None if self.dense else np.zeros((batch_size, n, k_table), dtype=np.int64)
        self.neighbor_distances = None if self.dense else np.full((batch_size, n, k_table), np.inf)
        self._violating_pairs = np.zeros(batch_size, dtype=np.intp)  # the sparse table's count, for step()
        #: The task (ca_env.task): its state, observation entries, reward and termination, through its hooks.
        self.task = config.task_type(config, batch_size)
        # The broadcast link (ca_env.comms), only when a condition is on: off, every vehicle
        # knows every exact state and nothing below draws a number or costs a step.
        self.comms = Comms(config, batch_size) if config.has_conditions else None
        self.non_cooperative = config.non_cooperative_mask
        # Derived from the (frozen) config once, not at every step: the observation's length, the
        # neighbour slots' scales (float32, as the in-place division of the float32 slots rounds them;
        # the slot layout puts relative position then relative velocity first), the sensing test.
        self._observation_size = config.observation_size
        self._base_size = observation_size(config.neighbors_observed, 0, dim)  # entries before the task's own
        self._layout = layout(dim)
        assert (SLOT_POSITION.start, SLOT_POSITION.stop, SLOT_VELOCITY.start, SLOT_VELOCITY.stop) == (0, 2, 2, 4)
        assert (self._layout.slot_position.start, self._layout.slot_velocity.stop) == (0, 2 * dim)
        self._slot_scale = np.array([config.position_scale] * dim + [config.velocity_scale] * dim, dtype=np.float32)
        self._sensing = math.isfinite(config.sensing_radius)

    def reset(
        self,
        indices: Sequence[int] | None = None,
        seeds: Sequence[int | None] | None = None,
        options: Mapping[str, Any] | None = None,
    ) -> None:
        """Start new episodes in the copies ``indices`` (default: all).

        Args:
            indices: copies to reset.
            seeds: one seed per index; a seed re-creates that copy's generator, ``None``
                keeps drawing from the current one.
            options: optional ``positions``, ``velocities`` and ``goals`` that replace the
                scenario's: ``(N, D)`` for every reset copy, or ``(len(indices), N, D)``
                with one start per copy. Validated for shape, finiteness and separation.
                Other keys are ignored, except near-misses of these names, which raise.
                The scenario's start is checked too (:func:`ca_env.scenarios.check_start`) for
                what the options do not replace.

        Raises:
            ValueError: ``options`` not a mapping, a bad option array, or a start that is not
                finite, beyond the model's bounds, or with vehicles closer than ``d_min``.
        """
        indices = list(range(self.batch_size) if indices is None else indices)
        if options is not None and not isinstance(options, Mapping):
            raise ValueError(f"reset options must be a dict (or None), got {type(options).__name__}")
        options = dict(options or {})
        for key in set(options) - set(RESET_OPTION_KEYS):
            # Other keys are left to wrappers (PettingZoo's API test passes one), but a
            # singular or differently-cased form of ours is a typo that would be ignored.
            stem = str(key).lower().rstrip("s")
            for valid in RESET_OPTION_KEYS:
                if stem in (valid.rstrip("s"), _SINGULAR[valid]):
                    raise ValueError(f"unknown reset option {key!r}; did you mean {valid!r}?")
        config = self.config
        n = config.n_agents
        custom = {key: _checked_array(key, options[key], n, len(indices), self.dim)
                  for key in RESET_OPTION_KEYS if key in options}
        if "positions" in custom and n > 1:
            pairs = [closest_pair(self._separated(positions)) for positions in custom["positions"]]
            closest = np.array([gap for gap, _, _ in pairs])
            if closest.min() < config.d_min:
                c = int(np.argmin(closest))
                gap, i, j = pairs[c]
                where = f" (copy {indices[c]})" if len(indices) > 1 else ""
                raise ValueError(
                    f"reset options['positions']{where}: quad_{i} and quad_{j} are {gap:.3f} m apart, "
                    f"closer than d_min = {config.d_min} m"
                    + ("" if config.d_min_z is None else f" in the separation ellipsoid's metric (d_min_z = {config.d_min_z} m)")
                )
        for position, b in enumerate(indices):
            if seeds is not None and seeds[position] is not None:
                self.rngs[b] = np.random.default_rng(seeds[position])
            state = self.scenario.sample(n, self.rngs[b], config.d_min, dim=self.dim, **config.scenario_params)
            built = [key for key in RESET_OPTION_KEYS if key not in custom]
            if built:
                check_start(state, config.d_min, source=self.scenario.describe_call(config.scenario_params, config.d_min),
                            parts=built)
                if config.d_min_z is not None and "positions" in built and n > 1:  # the ellipsoid too
                    gap, i, j = closest_pair(self._separated(state.positions))
                    if gap < config.d_min:
                        raise ValueError(f"{self.scenario.describe_call(config.scenario_params, config.d_min)}: quad_{min(i, j)} "
                                         f"and quad_{max(i, j)} start within the separation ellipsoid (d_min = {config.d_min} m, "
                                         f"d_min_z = {config.d_min_z} m)")
            velocities = custom["velocities"][position] if "velocities" in custom else state.velocities
            if self.v_max_z is not None and over_speed(velocities, None, self.v_max_z).any():
                i = int(np.argmax(np.abs(velocities[:, 2])))
                where = f" of copy {b}" if self.batch_size > 1 else ""
                raise ValueError(f"start{where}: quad_{i} starts at a vertical speed of {abs(velocities[i, 2]):.4g} m/s, "
                                 f"above v_max_z = {self.v_max_z} m/s; lower the start speeds or raise v_max_z")
            if self.v_max is not None:
                # The dynamics never raise a speed above v_max but cannot lower a start's.
                speeds = np.linalg.norm(velocities if self.v_max_z is None else velocities[:, :2], axis=-1)
                if (speeds > self.v_max * (1.0 + 1e-9)).any():
                    i = int(np.argmax(speeds / self.v_max))
                    where = f" of copy {b}" if self.batch_size > 1 else ""
                    raise ValueError(f"start{where}: quad_{i} starts at {speeds[i]:.4g} m/s, above v_max = {self.v_max[i]} "
                                     "m/s; lower the start speeds (scenario_params or reset options) or raise v_max")
            self.positions[b] = custom["positions"][position] if "positions" in custom else state.positions
            self.velocities[b] = velocities
            self.goals[b] = custom["goals"][position] if "goals" in custom else state.goals
            self.task.reset(self, b, None if seeds is None else seeds[position])
        index = np.asarray(indices, dtype=np.int64)
        self.steps[index] = 0
        self._measure_pairs(index)
        self.goal_distance[index] = vector_length(self.goals[index] - self.positions[index])
        self.reached[index] = self.goal_distance[index] <= config.goal_tolerance
        if self.comms is not None:
            self.comms.reset(indices, seeds, self.positions, self.velocities)

    @property
    def search(self):
        """The search task's belief (:attr:`ca_env.task.SearchTask.belief`), or None on another task."""
        return getattr(self.task, "belief", None)

    def _separated(self, positions: np.ndarray) -> np.ndarray:
        """``positions`` in the separation metric's coordinates (:func:`ca_env.dynamics.separation_coordinates`:
        themselves without ``EnvConfig.d_min_z``)."""
        return separation_coordinates(positions, self.config.d_min, self.config.d_min_z)

    def _measure_pairs(self, index: np.ndarray | None = None) -> None:
        """Update the pair measurements of copies ``index`` (default all) from their positions:
        ``distances`` (dense) or the neighbour table (sparse), and ``min_separation``."""
        positions = self._separated(self.positions if index is None else self.positions[index])
        where = slice(None) if index is None else index
        if self.dense:
            distances = pairwise_distances(positions)
            if index is None:
                self.distances = distances
            else:
                self.distances[index] = distances
            self.min_separation[where] = np.minimum.reduce(distances, axis=-1)
            return
        table = swarm_separation(positions, self.neighbors.shape[-1], self.config.d_min)
        self.neighbors[where] = table["neighbors"]
        self.neighbor_distances[where] = table["neighbor_distances"]
        self.min_separation[where] = table["min_separation"]
        self._violating_pairs[where] = table["violating_pairs"]

    def received_view(self) -> ReceivedView:
        """What each vehicle knows of the others now (:class:`ca_env.comms.ReceivedView`, ``(B, N, N, ...)``).

        With no condition on (``EnvConfig.has_conditions`` False) every receiver holds every
        exact state at age 0.
        """
        if self.comms is None:
            return perfect_view(self.positions, self.velocities)
        return self.comms.view(self.positions, self.velocities, self.steps)

    def physical_state(self, b: int = 0) -> PhysicalState:
        """Copies of copy ``b``'s positions, velocities, goals ``(N, D)`` and ``a_max`` ``(N,)``."""
        return PhysicalState(self.positions[b].copy(), self.velocities[b].copy(), self.goals[b].copy(), self.a_max[b].copy())

    def global_state(self) -> np.ndarray:
        """``(B, 3 D N)`` float32 global state: positions, velocities and goals of every vehicle, ``3 D`` per vehicle
        (six in the plane)."""
        return np.concatenate([self.positions, self.velocities, self.goals], axis=-1).reshape(
            self.batch_size, -1).astype(np.float32)

    def commanded_accelerations(self, actions: np.ndarray) -> np.ndarray:
        """Map normalised actions ``(B, N, D)`` to accelerations ``a_max * action`` on the disk (ball), m/s^2."""
        return project_to_disk(actions * self.a_max[..., None], self.a_max)

    def observe(self, index: np.ndarray | None = None) -> np.ndarray:
        """``(B, N, 4 + 5 K (+ the task's entries, 6 T on the search task))`` float32 observations of the current
        state (``2 D + (2 D + 1) K`` before the task's entries in D dimensions; layout: :mod:`ca_env.observation`;
        the task writes entries 0:2 (0:D) and its own, :mod:`ca_env.task`).

        Args:
            index: optional copies to observe (``(B',)`` ints); default all.
        """
        config = self.config
        positions, velocities, goals = (
            (self.positions, self.velocities, self.goals) if index is None
            else (self.positions[index], self.velocities[index], self.goals[index])
        )
        b, n, _ = positions.shape
        k = config.neighbors_observed
        observation = np.zeros((b, n, self._observation_size), dtype=np.float32)
        shape = self._layout
        self.task.observe(self, observation, positions, goals, index)  # entries 0:D and the task's own
        observation[..., shape.own_velocity] = velocities / config.velocity_scale
        k_seen = min(k, n - 1)
        if k_seen > 0:
            rows = np.arange(b)[:, None, None]
            own = np.concatenate([positions, velocities], axis=-1)  # (B, N, 2 D): position, velocity
            if config.observe_received_view and self.comms is not None:
                # Neighbours as each receiver last heard them: [b, i, j] is i's message from j.
                view = self.received_view()
                seen_p, seen_v = (view.positions, view.velocities) if index is None else (
                    view.positions[index], view.velocities[index])
                offsets = self._separated(seen_p - positions[:, :, None, :])  # in the separation metric
                distances = np.sqrt(np.sum(offsets * offsets, axis=-1))
                distances[:, np.arange(n), np.arange(n)] = np.inf
                neighbors = nearest_neighbors(distances, k_seen)
                receivers = np.arange(n)[None, :, None]
                neighbor = np.concatenate([seen_p, seen_v], axis=-1)[rows, receivers, neighbors]
            elif self.dense:
                distances = self.distances if index is None else self.distances[index]
                neighbors = nearest_neighbors(distances, k_seen)
                neighbor = own[rows, neighbors]
            else:  # the table of swarm_separation: the same neighbours, nearest first
                neighbors = (self.neighbors if index is None else self.neighbors[index])[..., :k_seen]
                distances = (self.neighbor_distances if index is None else self.neighbor_distances[index])[..., :k_seen]
                neighbor = own[rows, neighbors]
            # Relative position and velocity in one go: the differences in float64, stored as float32,
            # then divided by the scales in float32 (each entry the same operations as one at a time).
            slots = neighbor_slots(observation[..., :self._base_size], 0, shape.dim)[..., :k_seen, :]
            relative = slots[..., shape.slot_position.start:shape.slot_velocity.stop]
            relative[...] = neighbor - own[:, :, None, :]
            relative /= self._slot_scale
            slots[..., shape.slot_mask] = 1.0
            if self._sensing:
                seen = np.take_along_axis(distances, neighbors, axis=-1) if self.dense else distances
                hidden = seen > config.sensing_radius
                slots[hidden] = 0.0
        # np.clip's value, through the two ufuncs it amounts to (np.clip's wrapper costs more than both here).
        np.maximum(observation, -OBSERVATION_LIMIT, out=observation)
        return np.minimum(observation, OBSERVATION_LIMIT, out=observation)

    def step(self, accelerations: np.ndarray) -> StepOutput:
        """Advance every copy by ``dt`` under ``accelerations`` ``(B, N, D)`` m/s^2.

        Accelerations are projected onto ``|a| <= a_max`` first, then limited by ``v_max`` (and ``v_max_z``)
        (:func:`ca_env.dynamics.speed_limited`: the speed stays within it during the whole
        step, and the step is integrated exactly). Copies are not reset here; callers reset
        finished copies with :meth:`reset`.
        """
        config = self.config
        applied = project_to_disk(np.asarray(accelerations, dtype=float), self.a_max)
        applied = speed_limited(self.velocities, applied, self.v_max, self.a_max, config.dt, self.v_max_z)
        self.positions, self.velocities = integrate(self.positions, self.velocities, applied, config.dt)
        self.steps += 1
        if self.comms is not None:
            self.comms.after_step(self.positions, self.velocities, self.steps, applied)
        if self.dense:
            self.distances = pairwise_distances(self._separated(self.positions))
            min_separation, cost, violating_pairs = separation_summary(self.distances, config.d_min)
            self.min_separation = min_separation.copy()
        else:
            self._measure_pairs()
            min_separation, violating_pairs = self.min_separation.copy(), self._violating_pairs.copy()
            cost = (min_separation < config.d_min).astype(float)  # separation_summary's cost, from the table
        previous_distance = self.goal_distance
        self.goal_distance = vector_length(self.goals - self.positions)
        newly_reached = (self.goal_distance <= config.goal_tolerance) & ~self.reached
        self.reached = self.reached | newly_reached
        effort = np.add.reduce(applied * applied, axis=-1) / self.a_max**2
        terminated = np.zeros(self.batch_size, dtype=bool)
        # The task's term (ca_env.task), then the penalties every task shares.
        rewards = (
            self.task.reward(self, previous_distance, newly_reached)
            - config.penalty_separation * cost
            - config.penalty_effort * effort
        )
        done = self.task.terminated(self)
        if done is not None:
            terminated |= done
        if config.terminate_on_collision:
            terminated |= violating_pairs > 0
        truncated = self.steps >= config.max_steps
        return StepOutput(
            observations=self.observe(),
            rewards=rewards,
            terminated=terminated,
            truncated=truncated,
            cost=cost,
            min_separation=min_separation,
            goal_distance=self.goal_distance.copy(),
            reached=self.reached.copy(),
            violating_pairs=violating_pairs,
            accelerations=applied,
        )
