"""Tasks: what the vehicles are for, behind one interface (issue 23).

``EnvConfig.task`` names a task type of :data:`TASK_TYPES`; the core (:class:`ca_env.SwarmCore`)
builds one instance per batch, ``config.task_type(config, batch_size)``, and calls its hooks. The
core, the episode driver and tally (:mod:`ca_env.episode`), the PettingZoo env and the renderer
only call these hooks; none of them asks which task it is.

What a task adds, hook by hook (:class:`Task` documents each; every hook has a default):

* **parameters** (:meth:`Task.check_params`): ``EnvConfig.task_params`` validated when the
  config is built, kept as ``EnvConfig.task_parameters``;
* **reset** (:meth:`Task.reset`): its own state for a copy, from the reset's seed (a task that
  draws numbers keeps its own generator, so that the starts stay those of the goal task);
* **observation** (:meth:`Task.observe`, :meth:`Task.extra_bounds`): the first two entries (the
  goal offset by default) and any entries appended after the neighbour slots, with their bounds
  (the observation space);
* **reward** (:meth:`Task.reward`): the task's term; the core subtracts the separation and
  effort penalties, the same for every task;
* **termination** (:meth:`Task.terminated`);
* **infos** (:meth:`Task.infos`): per-agent info keys shared by every agent;
* **metrics** (:meth:`Task.tally`): a :class:`TaskTally` whose figures join the episode metrics;
* **recording** (:meth:`Task.recorder`, :meth:`Task.trace`): what an episode record keeps of the
  task, and a per-copy number traced over the episode;
* **picture** (:meth:`Task.painter`, :meth:`Task.frame`): a :class:`TaskPainter` that draws the
  task into every frame, from :meth:`Task.frame` live or a recorded sample.

Built in: :class:`GoalTask` (``"goal"``: reach goals) and :class:`SearchTask` (``"search"``:
bearings-only target search, :mod:`ca_env.search`). A user's own task subclasses :class:`Task`,
sets :attr:`Task.name` and is registered with :func:`register_task`; ``EnvConfig(task=name)`` then
selects it in every env, adapter and rollout (docs/environment.md, "Your own task"). Register it
in every process that builds such a config (a process pool's workers included).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar, Mapping, Sequence

import numpy as np

from ca_env.observation import (
    BELIEF_SLOT_SIZE, GOAL_OFFSET, OWN_POSITION, belief_slots, layout, observation_bounds, observation_size,
)

if TYPE_CHECKING:  # annotations only: ca_env.config and ca_env.core import this module
    from ca_env.config import EnvConfig
    from ca_env.core import SwarmCore


class TaskTally:
    """Per-copy accumulators of a task's episode metrics, for ``B`` copies (:class:`ca_env.episode.EpisodeTally`
    calls them beside its own)."""

    def start(self, index: np.ndarray) -> None:
        """Copies ``index`` (``(B',)`` int) begin an episode, from the core's reset state."""

    def add(self, steps: np.ndarray, alive: np.ndarray | bool) -> None:
        """Count one step: ``steps`` ``(B,)`` each copy's steps so far, ``alive`` ``(B,)`` bool (the copies
        still counted) or True (every copy)."""

    def finish(self, index: np.ndarray, dt: float) -> tuple[list[dict[str, Any]], dict[str, Any]]:
        """The metrics of copies ``index``: one dict per episode and one over all of them (``dt`` in s)."""
        return [{} for _ in range(len(index))], {}


class TaskRecorder:
    """What an episode record keeps of a task (:class:`ca_env.episode.EpisodeRecorder` calls it).

    Attributes:
        frames: ``{copy: {name: [value per sample]}}``, sample 0 the start: ``EpisodeRecord.task``.
    """

    frames: dict[int, dict[str, list]]

    def add(self) -> None:
        """Record the current sample (after a step); it must draw no random number."""


class TaskPainter:
    """Draws a task into the frames of :class:`ca_env.rendering.Renderer`; this default draws the goals only.

    Args:
        config: the episode's :class:`ca_env.EnvConfig`.
    """

    #: Whether the renderer draws the goals (crosses, and a line from each vehicle to its goal).
    shows_goals: bool = True

    def __init__(self, config: "EnvConfig"):
        self.config = config

    def view_points(self, positions: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """``(M, 2)`` points, m, that the axes of an episode must show (its first state drawn)."""
        return np.concatenate([positions, goals])

    def build(self, axes) -> list:
        """Add the task's matplotlib artists to ``axes``; returns them (each frame redraws them, first)."""
        return []

    def draw(self, positions: np.ndarray, frame: Mapping[str, Any] | None) -> None:
        """Update the artists for one frame: ``positions`` ``(N, 2)`` m, ``frame`` from :meth:`Task.frame`
        (live) or one sample of the record's frames (``{name: value}``), or None."""


class Task:
    """The task interface, with every hook's default (a task with no extras whose reward is 0).

    An instance belongs to one :class:`ca_env.SwarmCore` of ``B`` copies and holds the task's
    batched state; the class methods read the config alone (validation, observation space,
    picture). Hooks receive the core, whose public state (``positions``, ``velocities``,
    ``goals`` ``(B, N, 2)``, ``steps`` ``(B,)``, ``goal_distance``, ``reached`` ``(B, N)``,
    ``config``) they read; they never write it.

    Args:
        config: the :class:`ca_env.EnvConfig` (``config.task_parameters`` holds the checked parameters).
        batch_size: copies ``B``.
    """

    #: The name ``EnvConfig.task`` selects the task by (:func:`register_task`).
    name: ClassVar[str] = ""
    #: Steps between the task's costly updates (a timing chunk should hold whole periods).
    update_period: int = 1

    def __init__(self, config: "EnvConfig", batch_size: int):
        self.config = config
        self.batch_size = batch_size

    # -- from the config alone ------------------------------------------------------------

    @classmethod
    def check_params(cls, params: Mapping[str, Any]) -> tuple[dict[str, Any], Any]:
        """Validate ``EnvConfig.task_params``.

        Returns:
            ``(task_params, parameters)``: the checked dict the config keeps, and the parameter object
            kept as ``EnvConfig.task_parameters`` (None here).

        Raises:
            ValueError: a bad parameter, named (here: any parameter, this task takes none).
        """
        if params:
            raise ValueError(f"EnvConfig.task_params {sorted(params, key=repr)} given, but task {cls.name!r} has "
                             "no parameters")
        return {}, None

    @classmethod
    def extra_bounds(cls, config: "EnvConfig") -> tuple[np.ndarray, np.ndarray]:
        """``(low, high)`` float32 bounds of the entries the task appends to each observation, after the
        neighbour slots; none here."""
        return np.zeros(0, dtype=np.float32), np.zeros(0, dtype=np.float32)

    @classmethod
    def observation_extra(cls, config: "EnvConfig") -> int:
        """Entries the task appends to each observation (those of :meth:`extra_bounds`)."""
        return len(cls.extra_bounds(config)[0])

    @classmethod
    def observation_bounds(cls, config: "EnvConfig") -> tuple[np.ndarray, np.ndarray]:
        """``(low, high)`` float32 bounds of one agent's whole observation: the layout of
        :mod:`ca_env.observation`, then :meth:`extra_bounds`."""
        low, high = observation_bounds(config.neighbors_observed, 0, getattr(config, "dim", 2))
        extra_low, extra_high = cls.extra_bounds(config)
        return np.concatenate([low, extra_low]), np.concatenate([high, extra_high])

    @classmethod
    def painter(cls, config: "EnvConfig") -> TaskPainter:
        """The :class:`TaskPainter` that draws the task (here the goals)."""
        return TaskPainter(config)

    # -- the episode ----------------------------------------------------------------------

    def reset(self, core: "SwarmCore", b: int, seed: int | None) -> None:
        """Copy ``b`` starts an episode: its vehicles' starts are set (``core.positions[b]``); ``seed`` is
        the reset's seed (None: keep drawing from the current generator). Nothing here."""

    def observe(self, core: "SwarmCore", observation: np.ndarray, positions: np.ndarray, goals: np.ndarray,
                index: np.ndarray | None) -> None:
        """Write the task's entries into ``observation`` ``(B', N, D)`` float32 (zeros where not written):
        entries 0:2 (here the goal offset, ``(goal - position) / position_scale``) and the appended ones.

        Args:
            core: the simulation.
            observation: the observations being built, written in place.
            positions, goals: ``(B', N, 2)`` m, of the copies observed.
            index: the copies observed (``(B',)`` int), or None for every copy.
        """
        offset = GOAL_OFFSET if positions.shape[-1] == 2 else layout(positions.shape[-1]).goal_offset  # 0:D in space
        observation[..., offset] = (goals - positions) / core.config.position_scale

    def reward(self, core: "SwarmCore", previous_distance: np.ndarray, newly_reached: np.ndarray) -> np.ndarray:
        """``(B, N)`` the task's reward for the step just taken (the core subtracts the separation and effort
        penalties); ``previous_distance`` ``(B, N)`` m the goal distances before it, ``newly_reached``
        ``(B, N)`` bool. Zero here."""
        return np.zeros(core.goal_distance.shape)

    def terminated(self, core: "SwarmCore") -> np.ndarray | None:
        """``(B,)`` bool, copies whose task is done after the step, or None (never, as here)."""
        return None

    def infos(self, b: int) -> dict[str, Any] | None:
        """Per-agent info keys of copy ``b``, the same for every agent (numbers or fixed-shape arrays), or None."""
        return None

    def frame(self, b: int) -> Mapping[str, Any] | None:
        """What :meth:`painter` draws of copy ``b`` now, or None (nothing)."""
        return None

    def trace(self) -> np.ndarray | None:
        """``(B,)`` a number per copy that a rollout traces at the start and after every step, or None."""
        return None

    def tally(self, core: "SwarmCore") -> TaskTally | None:
        """A fresh :class:`TaskTally` of ``core``'s episodes, or None (no metrics of the task's own)."""
        return None

    def recorder(self, core: "SwarmCore", copies: Sequence[int], samples: int = 300) -> TaskRecorder | None:
        """A :class:`TaskRecorder` of ``core``'s copies ``copies`` (it records their start at once), or None
        (nothing to record); ``samples``: how many points a recorded sample of a distribution keeps."""
        return None


class GoalTask(Task):
    """Goal reaching (``EnvConfig(task="goal")``, the default): the reward of :class:`ca_env.SwarmEnv`'s
    docstring, ``reward_progress`` per metre of progress plus ``reward_goal`` once at the goal; the episode
    terminates once every vehicle has reached its goal (with ``terminate_on_all_goals``)."""

    name = "goal"

    @classmethod
    def check_params(cls, params: Mapping[str, Any]) -> tuple[dict[str, Any], Any]:
        if params:
            raise ValueError(f"EnvConfig.task_params {sorted(params, key=repr)} given, but task 'goal' has "
                             "no parameters (task='search' has: ca_env.search.SEARCH_PARAMS)")
        return {}, None

    def reward(self, core: "SwarmCore", previous_distance: np.ndarray, newly_reached: np.ndarray) -> np.ndarray:
        config = core.config
        return config.reward_progress * (previous_distance - core.goal_distance) + config.reward_goal * newly_reached

    def terminated(self, core: "SwarmCore") -> np.ndarray | None:
        return core.reached.all(axis=-1) if core.config.terminate_on_all_goals else None


class SearchTask(Task):
    """Bearings-only target search (``EnvConfig(task="search")``, the model in :mod:`ca_env.search`).

    The team's belief is :attr:`belief` (:class:`ca_env.search.SearchBelief`, its own generators,
    ``default_rng([seed, SEARCH_STREAM])``). Observations hold the own position in entries 0:2 and
    ``T`` belief slots after the neighbours (:mod:`ca_env.observation`); the reward is
    ``reward_entropy`` times the entropy decrease; the episode terminates once every target is
    localised; the infos are :data:`ca_env.search.SEARCH_INFO_KEYS`; the metrics are those of
    :class:`SearchTally`; frames draw the particles, the targets and the bearing rays.
    """

    name = "search"

    def __init__(self, config: "EnvConfig", batch_size: int):
        from ca_env.search import SearchBelief

        super().__init__(config, batch_size)
        self.params = config.task_parameters
        self.update_period = self.params.sensing_period  # the filter runs every sensing period
        #: The targets and the team's belief (:class:`ca_env.search.SearchBelief`).
        self.belief = SearchBelief(self.params, batch_size, config.n_agents, config.dt)

    @classmethod
    def check_params(cls, params: Mapping[str, Any]) -> tuple[dict[str, Any], Any]:
        from ca_env.search import SearchParams

        search = SearchParams.from_params(params)
        # Keep the values as checked (ints as int, floats as float).
        return {name: getattr(search, name) for name in params}, search

    @classmethod
    def extra_bounds(cls, config: "EnvConfig") -> tuple[np.ndarray, np.ndarray]:
        """The belief slots' bounds (:func:`ca_env.observation.observation_bounds`)."""
        low, high = observation_bounds(0, config.task_parameters.n_targets)
        return low[observation_size(0):], high[observation_size(0):]

    @classmethod
    def painter(cls, config: "EnvConfig") -> TaskPainter:
        return SearchPainter(config)

    def reset(self, core: "SwarmCore", b: int, seed: int | None) -> None:
        self.belief.reset(b, seed, core.positions[b])  # its own generator: the starts are the goal task's

    def observe(self, core: "SwarmCore", observation: np.ndarray, positions: np.ndarray, goals: np.ndarray,
                index: np.ndarray | None) -> None:
        scale = core.config.position_scale
        observation[..., OWN_POSITION] = positions / scale
        belief = belief_slots(observation, self.params.n_targets)
        belief[:] = self.belief.summary(positions, index)
        belief[..., 0:4] /= scale

    def reward(self, core: "SwarmCore", previous_distance: np.ndarray, newly_reached: np.ndarray) -> np.ndarray:
        return self.params.reward_entropy * self.belief.sense(core.positions, core.steps, core.velocities)

    def terminated(self, core: "SwarmCore") -> np.ndarray | None:
        return self.belief.localised

    def infos(self, b: int) -> dict[str, Any] | None:
        from ca_env.search import search_fields

        return search_fields(self.belief.info(b))

    def frame(self, b: int) -> Mapping[str, Any] | None:
        """Particles (an equally weighted sample of 300), targets and the bearings of this step (none between
        sensings)."""
        belief = self.belief
        return {"particles": belief.belief_sample(300, [b])[0], "targets": belief.targets[b],
                "bearings": belief.bearings[b]}

    def trace(self) -> np.ndarray | None:
        """The team belief's entropy, nats."""
        return self.belief.entropy

    def tally(self, core: "SwarmCore") -> TaskTally | None:
        return SearchTally(self.belief)

    def recorder(self, core: "SwarmCore", copies: Sequence[int], samples: int = 300) -> TaskRecorder | None:
        return SearchRecorder(self.belief, copies, samples)


class SearchTally(TaskTally):
    """The search task's episode metrics (:mod:`ca_env.episode`'s docstring): ``localised``,
    ``time_to_localise``, ``final_entropy``, ``entropy_decrease`` and ``localisation_error``.

    Args:
        belief: the batch's :class:`ca_env.search.SearchBelief`.
    """

    def __init__(self, belief):
        b = belief.batch_size
        self.belief = belief
        self.localised_step = np.full(b, -1, dtype=np.int64)
        self.initial_entropy = np.zeros(b)
        self.final_entropy = np.zeros(b)
        self.localisation_error = np.zeros(b)

    def start(self, index: np.ndarray) -> None:
        belief = self.belief
        self.localised_step[index] = np.where(belief.localised[index], 0, -1)
        self.initial_entropy[index] = belief.entropy[index]
        self.final_entropy[index] = belief.entropy[index]
        self.localisation_error[index] = belief.localisation_error()[index]

    def add(self, steps: np.ndarray, alive: np.ndarray | bool) -> None:
        belief = self.belief
        localised = (self.localised_step < 0) & belief.localised
        np.copyto(self.localised_step, steps, where=localised if alive is True else localised & alive)
        np.copyto(self.final_entropy, belief.entropy, where=alive)
        np.copyto(self.localisation_error, belief.localisation_error(), where=alive)

    def finish(self, index: np.ndarray, dt: float) -> tuple[list[dict[str, Any]], dict[str, Any]]:
        localised_step, final_entropy = self.localised_step[index], self.final_entropy[index]
        error = self.localisation_error[index]
        localised = localised_step >= 0
        time_to_localise = localised_step * dt
        decrease = self.initial_entropy[index] - final_entropy
        episodes = [{
            "localised": bool(localised[k]),
            "time_to_localise": float(time_to_localise[k]) if localised[k] else None,
            "final_entropy": float(final_entropy[k]), "entropy_decrease": float(decrease[k]),
            "localisation_error": float(error[k]),
        } for k in range(len(index))]
        summary = {
            "localised": float(localised.mean()),
            "time_to_localise": float(time_to_localise[localised].mean()) if localised.any() else None,
            "final_entropy": float(final_entropy.mean()), "entropy_decrease": float(decrease.mean()),
            "localisation_error": float(error.mean()),
        }
        return episodes, summary


class SearchRecorder(TaskRecorder):
    """The recorded belief of copies ``copies``: per sample the targets ``(T, 2)``, an equally weighted
    sample of ``samples`` particles per target ``(T, samples, 2)`` (``SearchBelief.belief_sample``), each
    vehicle's latest bearing ``(N, T)`` (rad, NaN before its first) and the team entropy (nats)."""

    def __init__(self, belief, copies: Sequence[int], samples: int = 300):
        self.belief = belief
        self.samples = int(samples)
        self.frames = {int(c): {"targets": [], "particles": [], "bearings": [], "entropy": []} for c in copies}
        self.add()

    def add(self) -> None:
        """The recorded copies' belief now (reads the belief only: no random draw, so recording changes nothing)."""
        belief = self.belief
        copies = list(self.frames)
        sample = belief.belief_sample(self.samples, copies)
        for k, c in enumerate(copies):
            entry = self.frames[c]
            last = entry["bearings"][-1] if entry["bearings"] else np.full(belief.bearings.shape[1:], np.nan)
            entry["targets"].append(belief.targets[c].copy())  # they move with target_motion
            entry["particles"].append(sample[k])
            entry["bearings"].append(np.where(np.isnan(belief.bearings[c]), last, belief.bearings[c]))
            entry["entropy"].append(float(belief.entropy[c]))


#: The targets' colour (the renderer's shield red).
TARGET_COLOR = (0.85, 0.05, 0.05)


class SearchPainter(TaskPainter):
    """The search task's picture: the belief's particles (small blue dots), the true targets (red stars) and
    each vehicle's latest bearing ray (orange), instead of the goals, which mean nothing there; the axes
    frame the search region."""

    shows_goals = False

    def view_points(self, positions: np.ndarray, goals: np.ndarray) -> np.ndarray:
        r = self.config.task_parameters.region
        return np.concatenate([positions, np.array([[-r, -r], [r, r]])])

    def build(self, axes) -> list:
        from matplotlib.collections import LineCollection

        self._particles = axes.scatter(np.zeros(0), np.zeros(0), s=1.5, color=(0.12, 0.47, 0.71), alpha=0.35,
                                       edgecolors="none", zorder=0.8)
        self._rays = LineCollection([], colors=(1.0, 0.5, 0.05, 0.55), linewidths=0.7, zorder=0.9)
        axes.add_collection(self._rays, autolim=False)
        self._targets = axes.scatter(np.zeros(0), np.zeros(0), s=90, marker="*", color=TARGET_COLOR,
                                     edgecolors="black", linewidths=0.4, zorder=3.5)
        return [self._particles, self._rays, self._targets]

    def draw(self, positions: np.ndarray, frame: Mapping[str, Any] | None) -> None:
        """Particles ``(T, M, 2)`` m, targets ``(T, 2)`` m and bearing rays (``bearings`` ``(N, T)`` rad, NaN:
        none yet; long enough to cross the region)."""
        if frame is None:
            self._particles.set_offsets(np.zeros((0, 2)))
            self._targets.set_offsets(np.zeros((0, 2)))
            self._rays.set_segments([])
            return
        self._particles.set_offsets(np.asarray(frame["particles"], dtype=float).reshape(-1, 2))
        self._targets.set_offsets(np.asarray(frame["targets"], dtype=float).reshape(-1, 2))
        bearings = np.asarray(frame["bearings"], dtype=float)  # (N, T)
        length = 3.0 * self.config.task_parameters.region
        ends = positions[:, None] + length * np.stack([np.cos(bearings), np.sin(bearings)], axis=-1)
        seen = np.isfinite(bearings)
        starts = np.broadcast_to(positions[:, None], ends.shape)
        self._rays.set_segments(np.stack([starts[seen], ends[seen]], axis=1))


#: Every registered task type by name (``EnvConfig.task``): the built-in ones and those of :func:`register_task`.
TASK_TYPES: dict[str, type] = {GoalTask.name: GoalTask, SearchTask.name: SearchTask}


def register_task(task_type: type) -> type:
    """Register a task type under its :attr:`Task.name`, so that ``EnvConfig(task=name)`` selects it.

    Usable as a class decorator; registering the same class again does nothing.

    Raises:
        ValueError: ``task_type`` is not a subclass of :class:`Task`, its name is not a non-empty string,
            or another task type holds the name already.
    """
    if not isinstance(task_type, type) or not issubclass(task_type, Task):
        raise ValueError(f"register_task needs a subclass of ca_env.task.Task, got {task_type!r}")
    name = task_type.name
    if not isinstance(name, str) or not name:
        raise ValueError(f"register_task: {task_type.__name__}.name must be a non-empty string, got {name!r}")
    held = TASK_TYPES.get(name)
    if held is not None and held is not task_type:
        raise ValueError(f"register_task: task {name!r} is already registered ({held.__module__}.{held.__qualname__})")
    TASK_TYPES[name] = task_type
    return task_type


def task_type_of(name: Any) -> type:
    """The registered task type called ``name``; ``ValueError`` naming ``EnvConfig.task`` otherwise."""
    if isinstance(name, str) and name in TASK_TYPES:
        return TASK_TYPES[name]
    raise ValueError(f"EnvConfig.task must be one of {', '.join(repr(n) for n in TASK_TYPES)} "
                     f"(ca_env.task.register_task adds one), got {name!r}")
