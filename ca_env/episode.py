"""The one stepping path: a batch of swarms through a shield, episode metrics, and recording.

Every caller that moves vehicles goes through :func:`shielded_step`: the PettingZoo env
(with or without :class:`shield.ShieldWrapper`), the SB3 adapter, evaluation rollouts,
the validation Monte Carlo and the recorded episodes that GIFs and plots are drawn from.
:class:`EpisodeRunner` is the one episode driver around it (reset with the certified-start
check, the step, the intervention penalty, the tally, auto-reset and recording): the
PettingZoo env, the SB3 ``VecEnv``, the RLlib env and :func:`train.rollout.rollout` use it.
:class:`EpisodeTally` accumulates every episode metric for all of them, and
:func:`episode_metrics` is the one place where those metrics are defined. The per-agent
infos every client gets (the PettingZoo env, the SB3 and RLlib adapters) are defined here
too, once: flat keys whose values are numbers or fixed-shape arrays (:data:`BASE_INFO_KEYS`,
:data:`SHIELD_INFO_KEYS`, :data:`SEARCH_INFO_KEYS`, built by :func:`info_rows`;
docs/infos.md).

A *shield* is any callable ``shield(positions, velocities, nominal, a_max) -> result``
on ``(B, N, 2)`` arrays (``a_max`` ``(B, N)``) whose result has ``accelerations``,
``active``, ``threats``, ``nominal`` and ``correction`` (and optionally ``regions``), as
:class:`shield.Shield` does. A shield whose law makes a safety claim from a certified start
also has ``certified_start(positions, velocities, a_max) -> (B, N, N) bool`` (or None),
which :func:`check_starts` enforces as ``EnvConfig.start_check`` says. This module imports nothing from the shield package: the
shield is passed in.

Metric definitions (all counted from the vehicles' actual sampled positions):

* ``violations``: pair-steps with centre distance < ``d_min`` (unordered pairs); with a
  separation ellipsoid (``EnvConfig.d_min_z``, 3-D), pair-steps with one vehicle inside the
  other's ellipsoid of radii ``d_min`` (horizontal) and ``d_min_z`` (vertical).
* ``violations_per_1000_agent_steps``: ``1000 * violations / agent_steps``.
* ``ground_violations`` and ``min_altitude`` (only in a 3-D scene on the ground,
  :attr:`ca_env.config.EnvConfig.ground_plane`): vehicle-samples with a centre below the
  plane, start included, and the lowest centre's height above it (m).
* ``episodes_with_violation``: share of episodes with at least one violation.
* ``min_separation``: smallest pair distance seen at any step (m), start included (with
  ``d_min_z``: in the ellipsoid's metric ``sqrt(dx^2 + dy^2 + (dz d_min / d_min_z)^2)``,
  :func:`ca_env.dynamics.separation_coordinates`).
* ``goals_reached``: share of vehicles that came within ``goal_tolerance`` of their goal.
* ``mean_time_to_goal``: mean first-arrival time over the vehicles that arrived (s).
* ``mean_return``: per-agent episode return (shaped reward minus any intervention
  penalty), averaged over agents and episodes.
* ``intervention_rate``: share of agent-steps in which the shield overrode the policy.
* ``mean_correction``: mean ``|applied - proposed|`` over all agent-steps (m/s^2).
* ``counters`` (only for a shield law that keeps failure counters, such as ``orca`` or
  ``cbf``): ``{name: count}``, the law's per-vehicle-step counters summed over the
  episode (``shield.ShieldResult.counters``).
* ``deadlocked``: vehicles that did not reach their goal and whose position moved less
  than ``deadlock_distance`` over the last ``deadlock_window`` seconds of the episode
  (only counted in episodes at least that long): stuck, not merely slow.
* ``timely_goals``: share of vehicles that reached their goal within twice their unshielded
  time (:data:`TIMELY_FACTOR`), a liveness measure beside ``deadlocked`` (issue 24): slow,
  not only stuck. The unshielded time of a vehicle is its reference time to goal
  (:func:`reference_time_to_goal`): the least time in which it could cover the straight line
  from its start to within ``goal_tolerance`` of its goal, from rest, with ``|a| <= a_max`` and
  its speed limit ``v_max`` (the bang-bang profile), so no second, unshielded episode is needed.
  It is a lower bound on any controller's time from rest, so the measure is strict: a vehicle
  that starts at its goal counts as timely; one whose unshielded nominal is itself slower than
  twice the bound counts as late shielded or not (compare with the unshielded row).

A task adds its own metrics through its tally (:meth:`ca_env.task.Task.tally`). The search task's
(``EnvConfig(task="search")``, :class:`ca_env.task.SearchTally`; goals and deadlocks mean nothing
there):

* ``localised``: share of episodes in which every target was localised (entropy at or below
  the threshold) at some step.
* ``time_to_localise``: first step of localisation times ``dt`` (s), over the episodes that
  localised (None if none did).
* ``final_entropy``: the team belief's entropy at the episode's last step (nats), and
  ``entropy_decrease``: its start's minus that.
* ``localisation_error``: distance from the belief mean to the target at the last step (m),
  mean over targets.
"""

from __future__ import annotations

import math
import numbers
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from ca_env.core import StepOutput, SwarmCore
from ca_env.dynamics import pairwise_distances
from ca_env.search import SEARCH_INFO_KEYS, search_fields  # noqa: F401  (re-exported: the info schema's keys)

#: Default deadlock test (see the module docstring): window, s, and distance, m.
DEADLOCK_WINDOW = 10.0
DEADLOCK_DISTANCE = 1.0
#: ``timely_goals`` (module docstring): a vehicle is timely if it arrives within this many times its reference time.
TIMELY_FACTOR = 2.0


def reference_time_to_goal(distance, a_max, v_max=None) -> np.ndarray:
    """The least time to cover ``distance`` from rest and stop-free (bang-bang: full acceleration, then
    cruise at ``v_max``), the unshielded reference of ``timely_goals`` (module docstring).

    ``2 sqrt(d / a_max)`` when the vehicle never reaches ``v_max`` within the distance's first half
    (``d <= v_max^2 / a_max``), else ``d / v_max + v_max / a_max``: accelerate to ``v_max`` over
    ``v_max^2 / (2 a_max)``, cruise, and decelerate over the same (the nominal need not stop at the
    goal, but the profile is symmetric so that the time is that of a rest-to-rest move along the line).

    Args:
        distance: ``(...)`` m, >= 0.
        a_max: ``(...)`` m/s^2, > 0.
        v_max: ``(...)`` m/s, > 0, or None (no speed limit).

    Returns:
        ``(...)`` s.
    """
    distance = np.maximum(np.asarray(distance, dtype=float), 0.0)
    a_max = np.asarray(a_max, dtype=float)
    unlimited = 2.0 * np.sqrt(distance / a_max)
    if v_max is None:
        return unlimited
    v_max = np.asarray(v_max, dtype=float)
    return np.where(distance <= v_max * v_max / a_max, unlimited, distance / v_max + v_max / a_max)


@dataclass(frozen=True)
class Transition:
    """One step of ``B`` swarms of ``N`` vehicles through :func:`shielded_step`.

    Attributes:
        output: what the core returned (observations, rewards, safety signals).
        proposed: ``(B, N, 2)`` the policy's accelerations on the ``a_max`` disk, m/s^2.
        applied: ``(B, N, 2)`` the accelerations the vehicles flew, m/s^2.
        active: ``(B, N)`` bool, where the shield overrode the proposal.
        threats: ``(B, N)`` int, neighbours whose avoid set the vehicle is in.
        correction: ``(B, N)`` ``|applied - proposed|``, m/s^2.
        regions: the avoid regions the shield tested (``select(copy) -> (outlines, pairs)``),
            or None.
        counters: the shield law's failure counters of this step, ``{name: (B, N) int}``, or None.
    """

    output: StepOutput
    proposed: np.ndarray
    applied: np.ndarray
    active: np.ndarray
    threats: np.ndarray
    correction: np.ndarray
    regions: Any = None
    counters: Any = None

    def shield_columns(self, b: int | None = None) -> dict[str, np.ndarray]:
        """The shield's per-agent info fields (:data:`SHIELD_INFO_KEYS`) of copy ``b`` as columns, ``(N, ...)``
        each, or of every copy, rows copy-major (``(B * N, ...)``), when ``b`` is None."""
        pick = (lambda a: np.asarray(a).reshape(-1, *np.shape(a)[2:])) if b is None else (lambda a: np.asarray(a)[b])
        return {"shield_active": pick(self.active).astype(bool, copy=False), "shield_proposed": pick(self.proposed),
                "shield_applied": pick(self.applied), "shield_correction": pick(self.correction).astype(float, copy=False),
                "shield_threats": pick(self.threats).astype(np.int64, copy=False)}


# ---------------------------------------------------------------------------- per-agent infos
# The one schema of per-agent infos (docs/infos.md), used by the PettingZoo env and
# shield.ShieldWrapper, the SB3 adapter (ca_env.sb3) and the RLlib adapter (train.rllib).
# Every value is a Python number or a fixed-shape numpy array, present at every step and at
# reset, so that clients which turn infos into tensors (TorchRL's PettingZooWrapper,
# BenchMARL) can carry them.

#: Per-agent keys at every step and at reset: ``cost`` (float, 1.0 closer than ``d_min`` to another
#: vehicle), ``min_separation`` (float, m), ``goal_distance`` (float, m), ``reached`` (bool) and
#: ``acceleration`` (``(2,)`` float, applied, m/s^2; zeros at reset).
BASE_INFO_KEYS = ("cost", "min_separation", "goal_distance", "reached", "acceleration")

#: Per-agent keys at every step and at reset whenever a shield filters the env: ``shield_active``
#: (bool, the shield overrode the proposal), ``shield_proposed`` and ``shield_applied`` (``(2,)``
#: float, m/s^2), ``shield_correction`` (float, ``|applied - proposed|``, m/s^2) and
#: ``shield_threats`` (int, neighbours whose avoid set the vehicle is in). At reset: False, zeros, 0.
SHIELD_INFO_KEYS = ("shield_active", "shield_proposed", "shield_applied", "shield_correction", "shield_threats")

# SEARCH_INFO_KEYS: the search task's per-agent keys (ca_env.search, imported above), which every agent
# of a search-task env has (ca_env.task.SearchTask.infos).

#: The nested per-agent keys of earlier versions, each refused (``KeyError``) with where its content went.
RETIRED_INFO_KEYS = {
    "shield": "info['shield'] (a nested dict) was replaced by flat keys: " + ", ".join(SHIELD_INFO_KEYS)
              + "; ca_env.episode.nested_shield_info(info) rebuilds the old dict (docs/infos.md)",
    "search": "info['search'] (a nested dict) was replaced by flat keys: " + ", ".join(SEARCH_INFO_KEYS)
              + " (docs/infos.md)",
    "episode": "info['episode'] (the episode's metrics, a nested dict on the last step) moved to the env: "
               "env.unwrapped.last_episode after the episode's last step (docs/infos.md)",
}


#: Retired keys that ``get`` still answers with its default: RL libraries probe every info for an
#: ``episode`` record (SB3's ``info.get("episode")``, through SuperSuit's vector envs for one), and
#: that probe must not fail. ``info["episode"]`` is refused all the same.
PROBED_INFO_KEYS = frozenset({"episode"})


class AgentInfo(dict):
    """One agent's info: a plain ``dict``, except that a key of :attr:`retired` (the nested form of
    earlier versions) raises ``KeyError`` naming its replacement, through ``[]`` and ``get`` alike
    (``get`` of :data:`PROBED_INFO_KEYS` excepted), instead of reading as missing."""

    #: ``{key: message}``: the retired keys (default :data:`RETIRED_INFO_KEYS`).
    retired: dict[str, str] = RETIRED_INFO_KEYS

    def __missing__(self, key):
        raise KeyError(self.retired.get(key, key)) if isinstance(key, str) else KeyError(key)

    def get(self, key, default=None):
        if isinstance(key, str) and key in self.retired and key not in PROBED_INFO_KEYS and \
                not dict.__contains__(self, key):
            raise KeyError(self.retired[key])
        return dict.get(self, key, default)

    def copy(self) -> "AgentInfo":
        return type(self)(self)


def base_columns(cost: np.ndarray, min_separation: np.ndarray, goal_distance: np.ndarray, reached: np.ndarray,
                 acceleration: np.ndarray) -> dict[str, np.ndarray]:
    """The :data:`BASE_INFO_KEYS` columns: ``(R,)`` each and ``acceleration`` ``(R, D)`` m/s^2, one row per agent."""
    return {"cost": np.asarray(cost, dtype=float), "min_separation": np.asarray(min_separation, dtype=float),
            "goal_distance": np.asarray(goal_distance, dtype=float), "reached": np.asarray(reached, dtype=bool),
            "acceleration": np.asarray(acceleration, dtype=float)}


def reset_shield_columns(rows: int, dim: int = 2) -> dict[str, np.ndarray]:
    """The :data:`SHIELD_INFO_KEYS` columns at reset, for ``rows`` agents in ``dim`` dimensions: no override, zero
    accelerations."""
    return {"shield_active": np.zeros(rows, dtype=bool), "shield_proposed": np.zeros((rows, dim)),
            "shield_applied": np.zeros((rows, dim)), "shield_correction": np.zeros(rows),
            "shield_threats": np.zeros(rows, dtype=np.int64)}


def info_rows(columns: dict[str, np.ndarray], shared: dict[str, Any] | None = None,
              row_type: type = AgentInfo) -> list[dict[str, Any]]:
    """Per-agent info dicts from columns: one ``row_type`` per row, in the schema (module comment above).

    Args:
        columns: ``{key: (R, ...) array}``. A ``(R,)`` column gives each row a Python scalar
            (``bool``, ``int`` or ``float`` by its dtype); a wider one gives each row its own
            ``(...)`` array (rows of one fresh copy, never a view of the caller's arrays).
        shared: ``{key: value}`` given to every row (arrays copied per row).
        row_type: the dict type of each row (:class:`AgentInfo` or a subclass).

    Returns:
        ``R`` dicts with the keys of ``columns`` then ``shared``.
    """
    keys, values = list(columns), []
    for column in columns.values():
        column = np.asarray(column)
        values.append(column.tolist() if column.ndim == 1 else list(column.copy()))
    rows = [row_type(zip(keys, row)) for row in zip(*values)]
    if shared:
        for row in rows:
            row.update({key: np.array(value) if isinstance(value, np.ndarray) else value for key, value in shared.items()})
    return rows


def nested_shield_info(info: dict[str, Any]) -> dict[str, Any]:
    """The nested ``info["shield"]`` of earlier versions (``active``, ``proposed``, ``applied``,
    ``correction``, ``threats``) from one agent's flat info (:data:`SHIELD_INFO_KEYS`).

    Raises:
        KeyError: ``info`` has no shield fields (no shield filtered the step).
    """
    missing = [key for key in SHIELD_INFO_KEYS if key not in info]
    if missing:
        raise KeyError(f"info has no shield fields ({', '.join(missing)} missing): no shield filtered this step")
    return {key.removeprefix("shield_"): info[key] for key in SHIELD_INFO_KEYS}


def shielded_step(core: SwarmCore, actions: np.ndarray, shield: Callable | None = None) -> Transition:
    """Advance every copy of ``core`` by one step, the policy's actions filtered by ``shield``.

    With communication and sensing conditions on (``core.comms``), a shield that has
    ``filter_view`` (:class:`shield.Shield`) gets each vehicle's received view
    (:meth:`ca_env.core.SwarmCore.received_view`) instead of the exact states. Vehicles of
    ``EnvConfig.non_cooperative`` fly their nominal input whatever the shield says.

    Args:
        core: the batched simulation; it is stepped in place.
        actions: ``(B, N, 2)`` normalised actions (``a_max * action``, projected onto the disk).
        shield: a shield callable (module docstring) or None for none.

    Returns:
        The :class:`Transition`.
    """
    proposed = core.commanded_accelerations(actions)
    if shield is None:
        shape = proposed.shape[:-1]
        output = core.step(proposed)
        return Transition(output, proposed, proposed, np.zeros(shape, dtype=bool), np.zeros(shape, dtype=np.int64),
                          np.zeros(shape))
    if core.comms is not None and hasattr(shield, "filter_view"):
        # Each vehicle's shield sees only what it received (ca_env.comms); its own state is exact.
        result = shield.filter_view(core.received_view(), proposed, core.a_max)
    else:
        result = shield(core.positions, core.velocities, proposed, core.a_max)
    applied, active = result.accelerations, np.asarray(result.active, dtype=bool)
    threats, correction = np.asarray(result.threats), np.asarray(result.correction, dtype=float)
    free = core.non_cooperative
    nominal = result.nominal
    if free.any():
        # Non-cooperative vehicles fly their nominal input, unshielded.
        applied = np.where(free[:, None], proposed, applied)
        active, threats, correction = active & ~free, np.where(free, 0, threats), np.where(free, 0.0, correction)
        nominal = np.where(free[:, None], proposed, nominal)
    output = core.step(applied)
    return Transition(output, nominal, applied, active, threats, correction, getattr(result, "regions", None),
                      getattr(result, "counters", None))


def check_starts(core: SwarmCore, shield: Callable | None, index: Sequence[int] | None = None) -> np.ndarray | None:
    """Whether the starts of copies ``index`` meet the shield law's certified start condition.

    The condition is the law's own (for ``robust``, :func:`shield.robust.certified_start`:
    every pair's stopping segments at least ``d_min`` apart); its safety claim holds only
    from such a start. ``core.config.start_check`` says what happens otherwise: ``"error"``
    raises, ``"warn"`` warns, ``"off"`` says nothing; the returned flags go into the
    run's outputs either way, so that they say when the claim does not apply.

    Args:
        core: the simulation, just reset.
        shield: the shield callable, or None.
        index: the copies that were reset (default all).

    Returns:
        ``(len(index),)`` bool, or None when there is no shield or its law states no
        certified condition.

    Raises:
        ValueError: a start outside the condition with ``start_check="error"``; the message
            names the copy, the pair, their distance and what the condition needs.
    """
    uncertified = getattr(shield, "uncertified_pairs", None)
    index = np.arange(core.batch_size) if index is None else np.asarray(index, dtype=np.int64)
    pairs = None if uncertified is None else uncertified(core.positions[index], core.velocities[index], core.a_max[index])
    if pairs is None:
        return None
    copy, first, second = (np.asarray(part, dtype=np.int64) for part in pairs)
    ok = np.ones(len(index), dtype=bool)
    ok[copy] = False
    mode = getattr(core.config, "start_check", "error")
    if mode != "off" and not ok.all():
        # The first pair of the first copy outside the condition (the pairs come sorted).
        c, i, j = int(copy[0]), int(first[0]), int(second[0])
        b = int(index[c])
        distance = float(np.linalg.norm(core.positions[b, j] - core.positions[b, i]))
        speeds = np.linalg.norm(core.velocities[b, [i, j]], axis=-1)
        message = (
            f"start{f' of copy {b}' if core.batch_size > 1 else ''}: quad_{i} and quad_{j} ({distance:.3f} m apart, at "
            f"{speeds[0]:.3g} and {speeds[1]:.3g} m/s) break the {getattr(shield, 'law', 'shield')} law's certified "
            f"start condition, which needs their stopping segments at least d_min = {core.config.d_min} m apart "
            f"(shield.robust.certified_start); {int((~ok).sum())} of {len(ok)} starts are outside it. Set "
            "EnvConfig.start_check='warn' or 'off' to start outside it on purpose (the safety claim then does not apply)"
        )
        if mode == "error":
            raise ValueError(message)
        warnings.warn(message, stacklevel=2)
    return ok


def episode_metrics(
    *, steps: np.ndarray, returns: np.ndarray, violations: np.ndarray, min_separation: np.ndarray,
    arrival_step: np.ndarray, active_steps: np.ndarray, correction_sum: np.ndarray, deadlocked: np.ndarray,
    dt: float, task: tuple[list[dict[str, Any]], dict[str, Any]] | None = None,
    counters: dict[str, np.ndarray] | None = None, reference_time: np.ndarray | None = None,
    ground: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Every episode metric (module docstring), per episode and over all of them.

    Args:
        steps: ``(E,)`` episode lengths.
        returns: ``(E, N)`` per-agent returns.
        violations: ``(E,)`` violating pair-steps.
        min_separation: ``(E,)`` m.
        arrival_step: ``(E, N)`` first step at the goal, ``-1`` if never.
        active_steps: ``(E, N)`` steps the shield overrode each agent.
        correction_sum: ``(E, N)`` summed correction, m/s^2.
        deadlocked: ``(E, N)`` bool.
        dt: control period, s.
        task: the task's own metrics (:meth:`ca_env.task.TaskTally.finish`): one dict per
            episode, added to that episode's, and one added to the summary; or None.
        counters: ``{name: (E,) int}`` the shield law's failure counters summed per episode,
            or None (then no ``counters`` key is written).
        reference_time: ``(E, N)`` each vehicle's unshielded reference time to goal, s
            (:func:`reference_time_to_goal`), or None (then ``timely_goals`` is None).
        ground: ``((E,) int, (E,) m)`` the vehicle-samples below the ground plane and the lowest centre's
            height above it, or None (no ground: no ``ground_violations`` or ``min_altitude`` key).

    Returns:
        ``(episodes, summary)``: one dict per episode (``steps``, ``violations``,
        ``violations_per_1000_agent_steps``, ``min_separation``, ``goals_reached``,
        ``mean_time_to_goal``, ``mean_return``, ``intervention_rate``, ``mean_correction``,
        ``deadlocked``, ``timely_goals``, and per agent ``agent_active_steps``, ``agent_intervention_rate``,
        ``agent_mean_correction``), and the summary over all episodes (the same figures,
        plus ``episodes``, ``n_agents``, ``agent_steps`` and ``episodes_with_violation``).
    """
    e, n = returns.shape
    reached = arrival_step >= 0
    agent_steps = steps[:, None] * np.ones((1, n))
    episode_agent_steps = np.maximum(agent_steps.sum(axis=-1), 1.0)
    times = arrival_step * dt
    per_agent_steps = np.maximum(steps, 1)[:, None]
    # Timely: arrived, and within TIMELY_FACTOR times the reference (module docstring, timely_goals).
    timely = None if reference_time is None else reached & (times <= TIMELY_FACTOR * np.asarray(reference_time) + 1e-9)
    episodes = [
        {
            "steps": int(steps[k]),
            "violations": int(violations[k]),
            "violations_per_1000_agent_steps": 1000.0 * float(violations[k]) / float(episode_agent_steps[k]),
            "min_separation": float(min_separation[k]),
            "goals_reached": float(reached[k].mean()),
            "mean_time_to_goal": float(times[k][reached[k]].mean()) if reached[k].any() else None,
            "mean_return": float(returns[k].mean()),
            "intervention_rate": float(active_steps[k].sum() / episode_agent_steps[k]),
            "mean_correction": float(correction_sum[k].sum() / episode_agent_steps[k]),
            "deadlocked": int(deadlocked[k].sum()),
            "timely_goals": None if timely is None else float(timely[k].mean()),
            "agent_active_steps": active_steps[k].astype(int).tolist(),
            "agent_intervention_rate": (active_steps[k] / per_agent_steps[k]).tolist(),
            "agent_mean_correction": (correction_sum[k] / per_agent_steps[k]).tolist(),
        }
        for k in range(e)
    ]
    if counters:
        for k, episode in enumerate(episodes):
            episode["counters"] = {name: int(values[k]) for name, values in counters.items()}
    total_agent_steps = max(float(agent_steps.sum()), 1.0)
    summary = {
        "episodes": e,
        "n_agents": n,
        "agent_steps": int(agent_steps.sum()),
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
        "timely_goals": None if timely is None else float(timely.mean()),
    }
    if ground is not None:
        below, lowest = ground
        for k, episode in enumerate(episodes):
            episode.update(ground_violations=int(below[k]), min_altitude=float(lowest[k]))
        summary.update(ground_violations=int(np.sum(below)), min_altitude=float(np.min(lowest)))
    if task is not None:
        task_episodes, task_summary = task
        for episode, extra in zip(episodes, task_episodes):
            episode.update(extra)
        summary.update(task_summary)
    if counters:
        summary["counters"] = {name: int(np.sum(values)) for name, values in counters.items()}
    return episodes, summary


class EpisodeTally:
    """Running per-copy accumulators of the episode metrics for ``B`` swarms.

    Call :meth:`start` when copies begin an episode, :meth:`add` after every step, and
    :meth:`finish` when copies end one; :meth:`finish` returns what
    :func:`episode_metrics` computes.

    Args:
        core: the batched simulation whose episodes are measured.
        deadlock_window, deadlock_distance: the deadlock test (module docstring), s and m.
    """

    def __init__(self, core: SwarmCore, deadlock_window: float = DEADLOCK_WINDOW,
                 deadlock_distance: float = DEADLOCK_DISTANCE):
        b, n = core.batch_size, core.config.n_agents
        self.core = core
        self.dt = core.config.dt
        self.window = max(1, int(round(deadlock_window / self.dt)))
        self.deadlock_distance = deadlock_distance
        self.steps = np.zeros(b, dtype=np.int64)
        self.returns = np.zeros((b, n))
        self.violations = np.zeros(b, dtype=np.int64)
        self.min_separation = np.full(b, np.inf)
        self.arrival_step = np.full((b, n), -1, dtype=np.int64)
        self.active_steps = np.zeros((b, n), dtype=np.int64)
        self.correction_sum = np.zeros((b, n))
        # Positions of the last `window` + 1 samples of each copy, for the deadlock test.
        self.trail = np.zeros((self.window + 1, b, n, core.config.dim))
        self.reference_time = np.zeros((b, n))  # s, each vehicle's unshielded reference time (timely_goals)
        self.counters: dict[str, np.ndarray] = {}  # name -> (B,) per-copy sums, made at a law's first count
        self._rows = np.arange(b)  # every copy: the rows add() writes without a mask
        self.task = core.task.tally(core)  # the task's own metrics (ca_env.task.TaskTally), or None
        # A scene on the ground: vehicle-samples below the plane and the lowest centre (EnvConfig.ground_plane).
        self.ground = core.config.ground_plane
        self.below_ground = np.zeros(b, dtype=np.int64)
        self.min_altitude = np.full(b, np.inf)
        self.start(np.arange(b))

    def start(self, index: np.ndarray) -> None:
        """Begin episodes in the copies ``index``, from the core's current (reset) state."""
        index = np.asarray(index, dtype=np.int64)
        core = self.core
        self.steps[index] = 0
        self.returns[index] = 0.0
        self.violations[index] = 0
        self.min_separation[index] = np.minimum.reduce(core.min_separation[index], axis=-1)
        self.arrival_step[index] = np.where(core.reached[index], 0, -1)
        self.active_steps[index] = 0
        self.correction_sum[index] = 0.0
        for values in self.counters.values():
            values[index] = 0
        self.trail[0, index] = core.positions[index]
        if self.ground is not None:
            altitude = core.positions[index, :, 2] - self.ground  # (len(index), N), m
            self.below_ground[index] = (altitude < 0.0).sum(axis=-1)
            self.min_altitude[index] = altitude.min(axis=-1)
        config = core.config
        self.reference_time[index] = reference_time_to_goal(
            np.linalg.norm(core.goals[index] - core.positions[index], axis=-1) - config.goal_tolerance,
            core.a_max[index], core.v_max)
        if self.task is not None:
            self.task.start(index)

    def add(self, transition: Transition, rewards: np.ndarray, alive: np.ndarray | None = None) -> None:
        """Count one step; ``rewards`` ``(B, N)`` as credited (penalties included), ``alive`` ``(B,)``
        masks copies whose episode already ended (they are not counted)."""
        output = transition.output
        # Each accumulator is updated in place where the copy is alive (the ufuncs' where=); with no
        # mask every copy counts (where=True, numpy's default: no masking).
        alive = True if alive is None else np.asarray(alive, dtype=bool)
        live = alive if alive is True else alive[:, None]
        np.add(self.steps, 1, out=self.steps, where=alive)
        np.add(self.returns, rewards, out=self.returns, where=live)
        np.add(self.violations, output.violating_pairs, out=self.violations, where=alive)
        np.add(self.active_steps, transition.active, out=self.active_steps, where=live)
        np.add(self.correction_sum, transition.correction, out=self.correction_sum, where=live)
        for name, values in (transition.counters or {}).items():
            if name not in self.counters:
                self.counters[name] = np.zeros(len(self.steps), dtype=np.int64)
            np.add(self.counters[name], np.asarray(values).reshape(len(self.steps), -1).sum(axis=-1),
                   out=self.counters[name], where=alive)
        arrived = (self.arrival_step < 0) & output.reached
        np.copyto(self.arrival_step, self.steps[:, None], where=arrived if alive is True else arrived & live)
        np.minimum(self.min_separation, np.minimum.reduce(output.min_separation, axis=-1), out=self.min_separation,
                   where=alive)
        if alive is True:
            self.trail[self.steps % (self.window + 1), self._rows] = self.core.positions
        else:
            rows = np.flatnonzero(alive)
            self.trail[self.steps[rows] % (self.window + 1), rows] = self.core.positions[rows]
        if self.ground is not None:
            altitude = self.core.positions[..., 2] - self.ground  # (B, N), m
            np.add(self.below_ground, (altitude < 0.0).sum(axis=-1), out=self.below_ground, where=alive)
            np.minimum(self.min_altitude, altitude.min(axis=-1), out=self.min_altitude, where=alive)
        if self.task is not None:
            self.task.add(self.steps, alive)

    def finish(self, index: np.ndarray) -> tuple[list[dict[str, Any]], dict[str, Any]]:
        """:func:`episode_metrics` of the copies ``index`` (their episodes end now)."""
        index = np.asarray(index, dtype=np.int64)
        steps = self.steps[index]
        # Deadlock: displacement over the last `window` steps of each copy's own episode.
        start = np.clip(steps - self.window, 0, None) % (self.window + 1)
        end = steps % (self.window + 1)
        displacement = np.linalg.norm(self.trail[end, index] - self.trail[start, index], axis=-1)
        reached = self.arrival_step[index] >= 0
        deadlocked = (steps >= self.window)[:, None] & ~reached & (displacement < self.deadlock_distance)
        return episode_metrics(
            steps=steps, returns=self.returns[index], violations=self.violations[index],
            min_separation=self.min_separation[index], arrival_step=self.arrival_step[index],
            active_steps=self.active_steps[index], correction_sum=self.correction_sum[index], deadlocked=deadlocked,
            dt=self.dt, task=None if self.task is None else self.task.finish(index, self.dt),
            counters={name: values[index] for name, values in self.counters.items()} or None,
            reference_time=self.reference_time[index],
            ground=None if self.ground is None else (self.below_ground[index], self.min_altitude[index]),
        )


@dataclass
class EpisodeRecord:
    """A recorded batch of episodes, the source of every GIF and separation plot.

    Attributes:
        dt: control period, s.
        d_min: minimum separation, m.
        positions: ``(T + 1, B, N, 2)`` m, sample 0 the start.
        velocities: ``(T + 1, B, N, 2)`` m/s.
        goals: ``(B, N, 2)`` m.
        active: ``(T, B, N)`` bool, the shield's overrides in the step from sample t to t + 1.
        threats: ``(T, B, N)`` int.
        regions: ``{copy: [(outlines, pairs) per step]}`` for the copies asked for, the
            regions the shield tested in each step (empty lists without a shield).
        steps: ``(B,)`` each copy's own episode length (samples beyond it are not part of it).
        law: the shield's name, or None.
        task: what the task's recorder kept (:meth:`ca_env.task.Task.recorder`), ``{copy: {name:
            [value per sample]}}`` for the copies whose regions are kept, or None (a task that records
            nothing). The search task's (:class:`ca_env.task.SearchRecorder`): ``{copy: {"targets":
            [(T, 2) per sample], "particles": [(T, M, 2) per sample], "bearings": [(N, T) per sample],
            "entropy": [float per sample]}}``, an equally weighted sample of the belief
            (``SearchBelief.belief_sample``) and each vehicle's latest bearing (rad, NaN before its first).
    """

    dt: float
    d_min: float
    positions: np.ndarray
    velocities: np.ndarray
    goals: np.ndarray
    active: np.ndarray
    threats: np.ndarray
    regions: dict[int, list] = field(default_factory=dict)
    steps: np.ndarray | None = None
    law: str | None = None
    task: dict[int, dict[str, Any]] | None = None

    @property
    def search(self) -> dict[int, dict[str, Any]] | None:
        """The task's recorded frames (:attr:`task`), by the name of the search task's belief record."""
        return self.task

    def pair_distances(self, copy: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """``(times (T+1,), distances (T+1, P))`` of copy ``copy``'s own episode, pairs ``i < j`` row-major."""
        history = self._history(copy)
        i, j = np.triu_indices(history.shape[1], k=1)
        return np.arange(history.shape[0]) * self.dt, pairwise_distances(history)[:, i, j]

    def close_pair_distances(self, copy: int = 0, within: float | None = None) -> dict[str, Any]:
        """The separations a plot needs, without an ``N x N`` array per sample (any N >= 2).

        Args:
            copy: the copy whose own episode is measured.
            within: m (default ``3 d_min``): the pairs kept are those closer than this at some sample.

        Returns:
            ``times`` ``(T+1,)`` s; ``pairs`` ``(P, 2)`` ``(i, j)``, ``i < j``, row-major; ``distances``
            ``(T+1, P)`` m, theirs at every sample; ``minimum`` ``(T+1,)`` m, the closest pair of all at
            every sample; ``total`` the number of pairs, ``N (N - 1) / 2``.
        """
        from ca_env.neighbors import close_pairs, distances_between, nearest, tree_of

        history = self._history(copy)
        n = history.shape[1]
        within = 3.0 * self.d_min if within is None else float(within)
        found, minimum = [], np.zeros(history.shape[0])
        for t, sample in enumerate(history):  # one tree per sample, for both searches
            tree = tree_of(sample)
            found.append(np.stack(close_pairs(sample, within, tree)[:2], axis=-1))
            minimum[t] = nearest(sample, 1, tree)[1].min()
        pairs = np.unique(np.concatenate(found), axis=0)
        distances = distances_between(history, pairs[:, 0], pairs[:, 1])
        return {"times": np.arange(history.shape[0]) * self.dt, "pairs": pairs.reshape(-1, 2), "distances": distances,
                "minimum": minimum, "total": n * (n - 1) // 2}

    def _history(self, copy: int) -> np.ndarray:
        """``(T+1, N, 2)`` positions of copy ``copy``'s own episode."""
        length = int(self.steps[copy]) if self.steps is not None else self.positions.shape[0] - 1
        return self.positions[: length + 1, copy]


class EpisodeRecorder:
    """Collects an :class:`EpisodeRecord` from the transitions of one batch of episodes.

    Args:
        core: the batched simulation, already reset.
        region_copies: copies whose avoid regions (and the task's frames, :meth:`ca_env.task.Task.recorder`)
            are kept (drawing them costs memory).
        law: the shield's name, for titles.
        belief_particles: points kept of each recorded sample of a distribution (the search task's
            particles per target).
    """

    def __init__(self, core: SwarmCore, region_copies: Sequence[int] = (0,), law: str | None = None,
                 belief_particles: int = 300):
        self.core = core
        self.law = law
        self.positions = [core.positions.copy()]
        self.velocities = [core.velocities.copy()]
        self.goals = core.goals.copy()
        self.active: list[np.ndarray] = []
        self.threats: list[np.ndarray] = []
        self.regions: dict[int, list] = {int(c): [] for c in region_copies}
        self.belief_particles = int(belief_particles)
        self.task = core.task.recorder(core, list(self.regions), self.belief_particles)  # ca_env.task.TaskRecorder or None

    def add(self, transition: Transition) -> None:
        self.positions.append(self.core.positions.copy())
        self.velocities.append(self.core.velocities.copy())
        self.active.append(transition.active.copy())
        self.threats.append(np.asarray(transition.threats).copy())
        for copy, steps in self.regions.items():
            empty = ([], np.zeros((0, 2), dtype=np.int64))
            steps.append(empty if transition.regions is None else transition.regions.select(copy))
        if self.task is not None:
            self.task.add()

    def record(self, steps: np.ndarray | None = None) -> EpisodeRecord:
        config = self.core.config
        n, b = config.n_agents, self.core.batch_size
        stack = lambda items, shape: np.stack(items) if items else np.zeros((0,) + shape)  # noqa: E731
        return EpisodeRecord(
            dt=config.dt, d_min=config.d_min, positions=np.stack(self.positions), velocities=np.stack(self.velocities),
            goals=self.goals, active=stack(self.active, (b, n)).astype(bool), threats=stack(self.threats, (b, n)),
            regions=self.regions, steps=None if steps is None else np.asarray(steps).copy(), law=self.law,
            task=None if self.task is None else self.task.frames,
        )


# ---------------------------------------------------------------------------- the episode driver


def checked_penalty(value: Any, name: str = "intervention_penalty") -> float:
    """``value`` as a float, or ``ValueError`` naming ``name`` unless it is a finite real number >= 0."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) or value < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class EpisodeStep:
    """What one :meth:`EpisodeRunner.step` did to ``B`` swarms of ``N`` vehicles.

    Attributes:
        transition: the :class:`Transition` of :func:`shielded_step`.
        observations: ``(B, N, D)`` float32, the next observations; with auto-reset, a finished
            copy's rows are the first observations of its next episode.
        rewards: ``(B, N)`` the rewards as credited: the core's minus the intervention penalty
            (``penalty * |applied - proposed|``, only when a shield filtered the step).
        terminated, truncated: ``(B,)`` bool, as the core returned them.
        counted: ``(B,)`` bool, the copies whose episode this step was part of (all of them with
            auto-reset; without it, those that had not ended before this step).
        finished: ``(F,)`` int, the counted copies whose episode ended at this step.
        shielded: whether a shield filtered the step.
        episodes: auto-reset only: the ``F`` finished episodes' metrics (:func:`episode_metrics`),
            else None (:meth:`EpisodeRunner.finish` gives them, at any later time).
        returns: auto-reset only: ``(F, N)`` the finished episodes' per-agent returns.
        terminal_observations: auto-reset only: ``(F, N, D)`` their last observations.
        certified: auto-reset only: ``(F,)`` object, whether their starts were certified
            (:func:`check_starts`; None for a law that states no condition).
    """

    transition: Transition
    observations: np.ndarray
    rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    counted: np.ndarray
    finished: np.ndarray
    shielded: bool
    episodes: list[dict[str, Any]] | None = None
    returns: np.ndarray | None = None
    terminal_observations: np.ndarray | None = None
    certified: np.ndarray | None = None

    @property
    def done(self) -> np.ndarray:
        """``(B,)`` bool, ``terminated | truncated``."""
        return self.terminated | self.truncated

    def info_columns(self, b: int | None = None, extra: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        """The per-agent info columns of this step (:data:`BASE_INFO_KEYS`, then ``extra``, then
        :data:`SHIELD_INFO_KEYS` when shielded) of copy ``b`` (``(N, ...)`` each) or of every copy,
        rows copy-major (``(B * N, ...)``), when ``b`` is None; :func:`info_rows` makes the dicts."""
        output = self.transition.output
        pick = (lambda a: np.asarray(a).reshape(-1, *np.shape(a)[2:])) if b is None else (lambda a: np.asarray(a)[b])
        columns = base_columns(pick(output.cost), pick(output.min_separation), pick(output.goal_distance),
                               pick(output.reached), pick(output.accelerations))
        if extra:
            columns.update(extra)
        if self.shielded:
            columns.update(self.transition.shield_columns(b))
        return columns


class EpisodeRunner:
    """The one episode driver: reset with the certified-start check, :func:`shielded_step`, the
    intervention penalty, the :class:`EpisodeTally`, auto-reset and recording, for ``B`` swarms.

    The PettingZoo env (:class:`ca_env.SwarmEnv`, bare or in :class:`shield.ShieldWrapper`), the
    SB3 adapter (:class:`ca_env.sb3.SwarmVecEnv`), the RLlib env (:mod:`train.rllib`) and the
    evaluation rollouts (:func:`train.rollout.rollout`) all drive their episodes through it; each
    adds only its own API's layout (dicts, rows, infos).

    Without ``auto_reset`` a copy whose episode ended keeps stepping (its vehicles fly on) but is
    counted no more; :meth:`finish` gives the metrics. With ``auto_reset`` finished copies are
    reset within the step (SB3's contract) and their metrics come with the step.

    Args:
        core: the batched simulation (stepped and reset in place).
        shield: a shield callable (module docstring) or None; settable between steps.
        intervention_penalty: reward penalty per m/s^2 of shield correction, finite >= 0.
        auto_reset: reset finished copies within :meth:`step`.
        record: keep an :class:`EpisodeRecorder` of the episodes begun by each :meth:`reset` of
            every copy (not with ``auto_reset``); :meth:`record` returns it.
        record_regions: with ``record``, the copies whose avoid regions (and task frames) are kept.
        law: the shield's name, for the record's titles.
        deadlock_window, deadlock_distance: the deadlock test (s, m).

    Raises:
        ValueError: a bad ``intervention_penalty``, a shield that is not callable, or ``record``
            with ``auto_reset``.
    """

    def __init__(self, core: SwarmCore, shield: Callable | None = None, intervention_penalty: float = 0.0, *,
                 auto_reset: bool = False, record: bool = False, record_regions: Sequence[int] = (0,),
                 law: str | None = None, deadlock_window: float = DEADLOCK_WINDOW,
                 deadlock_distance: float = DEADLOCK_DISTANCE):
        if record and auto_reset:
            raise ValueError("record=True needs auto_reset=False: a record holds one batch of episodes")
        self.core = core
        self.shield = shield
        self.intervention_penalty = intervention_penalty
        self.auto_reset = bool(auto_reset)
        self.recording = bool(record)
        self.record_regions = tuple(int(c) for c in record_regions)
        self.law = law
        self.deadlock_window, self.deadlock_distance = deadlock_window, deadlock_distance
        self.tally = EpisodeTally(core, deadlock_window, deadlock_distance)
        self.recorder: EpisodeRecorder | None = None
        #: ``(B,)`` object: per copy, whether its episode's start met the law's certified start condition
        #: (:func:`check_starts`), None for a law that states none (or before the first reset).
        self.certified = np.full(core.batch_size, None, dtype=object)
        #: ``(B,)`` bool: the copies whose episode is still running (without auto-reset).
        self.alive = np.ones(core.batch_size, dtype=bool)
        self._everyone = np.ones(core.batch_size, dtype=bool)  # EpisodeStep.counted when every copy counts
        self._everyone.flags.writeable = False
        self._nobody = np.zeros(0, dtype=np.int64)  # EpisodeStep.finished when no copy finished
        self._nobody.flags.writeable = False

    @property
    def shield(self) -> Callable | None:
        """The shield callable that filters every step, or None."""
        return self._shield

    @shield.setter
    def shield(self, value: Callable | None) -> None:
        if value is not None and not callable(value):
            raise ValueError(f"shield must be a shield callable or None, got {value!r}; "
                             "build one with shield.Shield.for_config(law, config)")
        self._shield = value

    @property
    def intervention_penalty(self) -> float:
        """Reward penalty per m/s^2 of shield correction (settable; validated)."""
        return self._penalty

    @intervention_penalty.setter
    def intervention_penalty(self, value: float) -> None:
        self._penalty = checked_penalty(value)

    def reset(self, seeds: Sequence[int | None] | None = None, options: dict[str, Any] | None = None,
              indices: Sequence[int] | None = None) -> np.ndarray:
        """Reset copies ``indices`` (default all) of the core and :meth:`begin` their episodes.

        Args:
            seeds, options: as :meth:`ca_env.core.SwarmCore.reset` takes them.
            indices: the copies to reset, or None for every copy.

        Returns:
            ``(B, N, D)`` observations of every copy (``indices`` None), else ``(len(indices), N, D)``.

        Raises:
            ValueError: a start outside the law's certified condition with ``start_check="error"``.
        """
        if indices is None:
            self.core.reset(seeds=seeds, options=options)
        else:
            self.core.reset(indices=list(indices), seeds=seeds, options=options)
        return self.begin(indices)

    def begin(self, indices: Sequence[int] | None = None) -> np.ndarray:
        """Begin episodes in copies ``indices`` (default all) from the core's current (just reset)
        state: the certified-start check, the tally (a fresh one for every copy), the recorder.

        Returns:
            The observations of those copies, as :meth:`reset`.
        """
        core = self.core
        if indices is None:
            self.certified[:] = check_starts(core, self.shield)
            self.tally = EpisodeTally(core, self.deadlock_window, self.deadlock_distance)
            self.alive[:] = True
            if self.recording:
                self.recorder = EpisodeRecorder(core, region_copies=self.record_regions, law=self.law)
            return core.observe()
        index = np.asarray(indices, dtype=np.int64)
        self.certified[index] = check_starts(core, self.shield, index)
        self.tally.start(index)
        self.alive[index] = True
        return core.observe(index)

    def step(self, actions: np.ndarray) -> EpisodeStep:
        """Advance every copy by one step of ``(B, N, 2)`` normalised ``actions`` through the shield.

        Returns:
            The :class:`EpisodeStep`.
        """
        shield = self.shield
        transition = shielded_step(self.core, actions, shield)
        output = transition.output
        rewards = output.rewards
        if shield is not None and self._penalty:  # the intervention penalty, applied here only
            rewards = rewards - self._penalty * transition.correction
        done = output.terminated | output.truncated
        if self.auto_reset or self.alive.all():  # every copy counts (no mask: the tally's fast path)
            counted = self._everyone
            self.tally.add(transition, rewards)
            finished = np.flatnonzero(done) if done.any() else self._nobody
        else:
            counted = self.alive.copy()
            self.tally.add(transition, rewards, counted)
            finished = np.flatnonzero(counted & done)
        if not self.auto_reset and len(finished):
            self.alive[finished] = False
        if self.recorder is not None:
            self.recorder.add(transition)
        observations = output.observations
        if not self.auto_reset or not len(finished):
            return EpisodeStep(transition, observations, rewards, output.terminated, output.truncated, counted,
                               finished, shield is not None)
        returns = self.tally.returns[finished].copy()
        episodes, _ = self.tally.finish(finished)
        terminal = observations[finished].copy()
        certified = self.certified[finished].copy()
        self.core.reset(indices=finished.tolist())
        observations[finished] = self.begin(finished)
        return EpisodeStep(transition, observations, rewards, output.terminated, output.truncated, counted, finished,
                           shield is not None, episodes, returns, terminal, certified)

    def finish(self, indices: Sequence[int] | None = None) -> tuple[list[dict[str, Any]], dict[str, Any]]:
        """:func:`episode_metrics` of the episodes of copies ``indices`` (default all) so far."""
        index = np.arange(self.core.batch_size) if indices is None else np.asarray(indices, dtype=np.int64)
        return self.tally.finish(index)

    def record(self) -> EpisodeRecord:
        """The :class:`EpisodeRecord` of the episodes since the last :meth:`reset` of every copy.

        Raises:
            RuntimeError: the runner does not record, or no reset of every copy happened yet.
        """
        if self.recorder is None:
            raise RuntimeError("this EpisodeRunner keeps no record (record=False) or was never reset")
        return self.recorder.record(self.tally.steps)

    def reset_columns(self, b: int) -> dict[str, np.ndarray]:
        """The :data:`BASE_INFO_KEYS` columns of copy ``b`` at reset: no cost, zero accelerations."""
        core, n = self.core, self.core.config.n_agents
        return base_columns(np.zeros(n), core.min_separation[b], core.goal_distance[b], core.reached[b],
                            np.zeros((n, core.config.dim)))
