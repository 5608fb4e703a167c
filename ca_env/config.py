"""Environment configuration: one frozen, validated dataclass, and the checks every boundary shares.

The model's magnitude bounds (:data:`POSITION_LIMIT`, :data:`VELOCITY_LIMIT`,
:data:`NOMINAL_LIMIT`, :data:`A_MAX_RANGE`, :data:`DT_RANGE`, :data:`D_MIN_RANGE`) are
checked where values enter: here, in reset options and scenario starts
(:mod:`ca_env.core`, :mod:`ca_env.scenarios`) and in :func:`shield.filter_accelerations`.
:class:`Range`, :class:`Flag` and :class:`OneOf` declare an accepted value once, so that
the check and its error message come from the same place.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Mapping, Sequence

import numpy as np

from ca_env.observation import observation_size
from ca_env.task import task_type_of

RENDER_MODES = (None, "rgb_array", "human")
START_CHECKS = ("error", "warn", "off")
TASKS = ("goal", "search")  #: the built-in EnvConfig.task values (issue 12); ca_env.task.TASK_TYPES holds every registered one
DIMS = (2, 3)  #: EnvConfig.dim values (issue 26): the plane, or space

# The magnitude bounds and the accepted-value classes live in ca_env.checks (re-exported here).
from ca_env.checks import (  # noqa: F401
    A_MAX_RANGE, D_MIN_RANGE, DT_RANGE, N_AGENTS_LIMIT, NEIGHBORS_LIMIT, NOMINAL_LIMIT, POSITION_LIMIT, VELOCITY_LIMIT,
    Flag, OneOf, Range, exact_key, format_number, is_integer, is_real,
)


@dataclass(frozen=True)
class PerVehicle:
    """Accepted values: ``None`` (when ``none`` is set), one value of ``item`` for the whole fleet, or a
    sequence of them, one per vehicle (the length is checked where the fleet's size is known)."""

    item: Range
    none: str | None = None

    def describe(self) -> str:
        text = f"{self.item.describe()}, or a sequence of such numbers (one per vehicle)"
        return f"None ({self.none}), {text}" if self.none is not None else text

    def accepts(self, value: Any) -> bool:
        if value is None:
            return self.none is not None
        if isinstance(value, np.ndarray) and value.ndim == 0:
            value = value[()]
        if self.item.accepts(value):
            return True
        if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, (Sequence, np.ndarray)):
            return False
        values = list(value)
        return len(values) > 0 and all(self.item.accepts(x) for x in values)

    def check(self, where: str, value: Any) -> Any:
        """``value`` as None, a float or a tuple of floats; ``ValueError`` naming ``where`` otherwise."""
        if not self.accepts(value):
            raise ValueError(f"{where} must be {self.describe()}, got {value!r}")
        if value is None:
            return None
        if isinstance(value, np.ndarray) and value.ndim == 0:
            value = value[()]
        if self.item.accepts(value):
            return self.item.check(where, value)
        return tuple(self.item.check(where, x) for x in value)


def real_array(where: str, value: Any) -> np.ndarray:
    """``value`` as a float array; ``ValueError`` naming ``where`` unless it holds real numbers.

    Accepted: anything ``numpy.asarray`` turns into an integer or floating-point array.
    Refused: bools (``True`` is not a coordinate), complex numbers (the imaginary part
    would be dropped), strings, objects, and ragged nestings.
    """
    try:
        array = np.asarray(value)
    except (TypeError, ValueError):
        raise ValueError(f"{where} must be a numeric array, got a ragged or non-numeric {type(value).__name__}") from None
    if array.dtype.kind not in "iuf":
        kind = {"b": "bool", "c": "complex"}.get(array.dtype.kind, str(array.dtype))
        raise ValueError(f"{where} must hold real numbers (int or float), got dtype {kind}")
    if array.dtype == np.float64:
        return array  # already what the conversion below returns (the same array)
    with np.errstate(over="ignore"):  # float128 beyond float64's range becomes inf: reported by within_bound
        return np.asarray(array, dtype=float)


@functools.lru_cache(maxsize=1)
def physical_memory() -> int | None:
    """This machine's physical memory, bytes, or None where the operating system does not say."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        return None


def check_pair_memory(pairs: int, bytes_per_pair: float, what: str, remedy: str, **fields: Any) -> None:
    """``ValueError`` before any allocation when tables over ``pairs`` vehicle pairs cannot fit in memory.

    Some parts keep or build a table over every pair of vehicles (``N x N`` per swarm): the
    communication conditions, the received views the robust law reads, the paper's
    many-vehicle law. Their memory grows as ``N^2``, and a swarm too large for it would be
    killed by the operating system partway through, with nothing said; this check refuses
    it first, comparing the estimate with the machine's physical memory (nothing is refused
    where that is unknown).

    Args:
        pairs: ordered vehicle pairs in the tables, over the whole batch (``B N^2``).
        bytes_per_pair: the peak memory a step takes per pair, as measured for that part.
        what: the tables, for the message: a ``str.format`` template of ``fields``, formatted only when the
            check fails (it runs at every step of some laws).
        remedy: what to do instead, for the message.
    """
    memory = physical_memory()
    need = float(pairs) * bytes_per_pair
    if memory is not None and need > memory:
        size = lambda count: f"{count / 2**30:,.1f} GiB" if count >= 2**30 else f"{count:,.0f} bytes"  # noqa: E731
        raise ValueError(f"{what.format(**fields)} would take about {size(need)} at the peak of a step ({pairs:,} vehicle pairs x "
                         f"{bytes_per_pair:g} bytes), more than this machine's {size(memory)} of memory; {remedy}")


def within_bound(where: str, array: np.ndarray, limit: float, unit: str = "") -> None:
    """``ValueError`` naming ``where`` unless every value of ``array`` is finite and ``|x| <= limit``."""
    # The largest magnitude (NaN if any is NaN, then the test is False; 0 for an empty array).
    if not np.maximum.reduce(np.abs(array), axis=None, initial=0.0) <= limit:
        if not np.isfinite(array).all():
            raise ValueError(f"{where} contains NaN or inf")
        unit = f" {unit}" if unit else ""
        worst = float(np.abs(array).max())
        raise ValueError(f"{where} has a coordinate of magnitude {format_number(worst)}{unit}, beyond the model's bound of "
                         f"{format_number(limit)}{unit} (ca_env.config explains the bounds)")


#: Reward weights: bounded so that a reward (weight times a distance or a count) stays finite.
_WEIGHT = Range(0.0, 1e6, low_open=False, high_open=False)
#: Every numeric field of :class:`EnvConfig` but ``a_max`` (a number or a sequence, each
#: value in :data:`A_MAX_RANGE`) and ``v_max`` (None, a number or a sequence, each value in
#: :data:`V_MAX`), with its accepted values.
FIELD_RANGES: dict[str, Range] = {
    "d_min": Range(D_MIN_RANGE[0], D_MIN_RANGE[1], low_open=True, high_open=False, unit="m"),
    "dt": Range(DT_RANGE[0], DT_RANGE[1], low_open=False, high_open=False, unit="s"),
    "max_steps": Range(1, math.inf, low_open=False, integer=True),
    "neighbors_observed": Range(0, NEIGHBORS_LIMIT, low_open=False, high_open=False, integer=True),
    "sensing_radius": Range(0.0, math.inf, low_open=True, high_open=False, none="no limit, stored as inf", unit="m"),
    "goal_tolerance": Range(0.0, POSITION_LIMIT, low_open=True, high_open=False, unit="m"),
    "position_scale": Range(0.0, math.inf, low_open=True, high_open=True, unit="m"),
    "velocity_scale": Range(0.0, math.inf, low_open=True, high_open=True, unit="m/s"),
    "reward_progress": _WEIGHT,
    "reward_goal": _WEIGHT,
    "penalty_separation": _WEIGHT,
    "penalty_effort": _WEIGHT,
    # Real-world conditions (ca_env.comms): all 0 by default, perfect information.
    "broadcast_period": Range(0.0, DT_RANGE[1], low_open=False, high_open=False, unit="s"),
    "latency": Range(0.0, DT_RANGE[1], low_open=False, high_open=False, unit="s"),
    "packet_loss": Range(0.0, 1.0, low_open=False, high_open=True),  # 1: no message would ever arrive
    "position_noise": Range(0.0, POSITION_LIMIT, low_open=False, high_open=False, unit="m"),
    "velocity_noise": Range(0.0, VELOCITY_LIMIT, low_open=False, high_open=False, unit="m/s"),
}
#: The fields of :data:`FIELD_RANGES` that describe communication and sensing (:mod:`ca_env.comms`).
CONDITION_FIELDS = ("broadcast_period", "latency", "packet_loss", "position_noise", "velocity_noise")
_A_MAX = Range(A_MAX_RANGE[0], A_MAX_RANGE[1], low_open=False, high_open=False, unit="m/s^2")
#: One vehicle's speed limit (``EnvConfig.v_max`` is None, one of these, or one per vehicle).
V_MAX = Range(0.0, math.inf, low_open=True, high_open=True, unit="m/s")
_FLAGS = ("terminate_on_collision", "terminate_on_all_goals", "observe_received_view", "view_filter", "message_intent")


def parse_non_cooperative(text: str) -> int | tuple[bool, ...]:
    """The command-line form of ``EnvConfig.non_cooperative``: ``"2"`` (a count) or ``"0,1,0"`` (a mask)."""
    parts = [part.strip() for part in str(text).replace(" ", ",").split(",") if part.strip()]
    try:
        if len(parts) == 1 and parts[0] not in ("true", "false"):
            return int(parts[0])
        return tuple({"1": True, "0": False, "true": True, "false": False}[part.lower()] for part in parts)
    except (KeyError, ValueError):
        raise ValueError(f"non_cooperative must be a count or a comma-separated mask of 0/1, got {text!r}") from None



@dataclass(frozen=True)
class EnvConfig:
    """Configuration of the quadrotor-swarm environment.

    Attributes:
        scenario: name of a builder in :data:`ca_env.SCENARIOS`.
        n_agents: number of vehicles N; ``None`` takes the scenario's default.
        d_min: minimum allowed centre-to-centre separation, m (paper eq. (1)).
        a_max: acceleration bound, m/s^2: a scalar, or one value per vehicle
            (heterogeneous fleet). Default 1.7, the paper's flight value.
        dt: control period, s.
        max_steps: episode length in steps; the episode is truncated after it.
        neighbors_observed: K, the number of nearest neighbours in each observation.
        sensing_radius: neighbours farther than this (m) are masked out of observations.
        v_max: optional speed limit, m/s (``None``: no limit, the paper's model): a scalar, or
            one value per vehicle (heterogeneous fleet), part of the dynamics
            (:func:`ca_env.dynamics.speed_limited`, each vehicle under its own limit); a start
            faster than its vehicle's limit is refused at reset.
        goal_tolerance: a vehicle has reached its goal once within this distance, m.
        position_scale: observations divide positions by this, m.
        velocity_scale: observations divide velocities by this, m/s.
        reward_progress: reward per metre of progress toward the goal.
        reward_goal: one-off reward when a vehicle first reaches its goal.
        penalty_separation: penalty per step in which the vehicle is closer than d_min
            to another (the Safety-Gymnasium ``cost``).
        penalty_effort: penalty per step times ``(|a| / a_max)^2``.
        terminate_on_collision: end the episode at the first separation violation.
        terminate_on_all_goals: end the episode once every vehicle has reached its goal.
        scenario_params: keyword parameters of the scenario builder.
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``.
        start_check: what a shielded run does when a start breaks the shield law's
            certified start condition: ``"error"`` (raise), ``"warn"`` or ``"off"``; with
            warn or off the run's outputs say the safety claim does not apply.
        task: ``"goal"`` (reach goals; the default and the behaviour before tasks existed)
            or ``"search"`` (bearings-only target search with a particle-filter belief,
            :mod:`ca_env.search`; observations gain a belief block, rewards are entropy
            decrease, episodes end on localisation), or any task registered with
            :func:`ca_env.task.register_task`; :attr:`task_type` is its class (:mod:`ca_env.task`).
        task_params: the task's parameters, validated like ``scenario_params`` by the task
            (:meth:`ca_env.task.Task.check_params`; the parameter object is kept as
            :attr:`task_parameters`): for ``"search"`` any of :data:`ca_env.search.SEARCH_PARAMS`
            (defaults in :class:`ca_env.search.SearchParams`, also :attr:`search`); must be empty
            for ``"goal"``.
        broadcast_period: each vehicle broadcasts its state every this many seconds, from
            a per-vehicle phase drawn at reset (0: at every step). :mod:`ca_env.comms`.
        latency: a message is delivered this long after it was sent, s.
        packet_loss: probability that one receiver misses one message (independent per
            message and receiver), in ``[0, 1)``: at 1 no message would ever arrive after the start.
        position_noise, velocity_noise: bounds on the error of a broadcast state, m and
            m/s; the error is drawn uniformly in the disk of that radius, once per message.
        non_cooperative: vehicles that fly their nominal input without any shield: a count
            k (the first k vehicles, quad_0 ... quad_{k-1}) or a mask of N bools.
        observe_received_view: observations list each vehicle's neighbours as it received
            them (the last message's position and velocity, not extrapolated; the age is not
            observed), so that a policy learns under the conditions its shield works under.
            False: exact states (the default; with no condition on the two are the same).
        view_filter: each receiver holds, for each sender, the smallest disks around the
            intersection of the sets its messages allow, propagated over time (ca_env.comms,
            "Set filter"), instead of the last message's set alone; off by default.
        message_intent: each message also carries the input its sender applies over the control
            period that starts at its stamp (ca_env.comms, "Intent"); off by default.
        dim: D, the dimension the vehicles fly in: 2 (the plane, the paper's model; the default) or
            3 (space, issue 26). Every per-vehicle vector is ``(..., N, D)``; the acceleration bound is
            the l2 ball in D dimensions; at 3 the last axis is the altitude z.
        v_max_z: optional separate bound on the vertical speed ``|v_z|``, m/s (``None``: none), for
            ``dim = 3`` only: the horizontal speed is then bounded by ``v_max`` and the vertical one by
            this (:func:`ca_env.dynamics.speed_limited`).
        d_min_z: optional vertical separation, m (``None``: the ball of radius ``d_min``), for ``dim = 3``
            only: the separation required is then the ellipsoid of horizontal radius ``d_min`` and vertical
            radius ``d_min_z`` (downwash: Crazyswarm's tall ellipsoid), and every separation the env
            measures (``min_separation``, ``cost``, violations, the neighbour ranking of observations and
            ``sensing_radius``) is in its metric ``sqrt(dx^2 + dy^2 + (dz d_min / d_min_z)^2)``
            (:func:`ca_env.dynamics.separation_coordinates`), a distance that is below ``d_min`` exactly
            inside the ellipsoid.

    Every field is checked at construction (``ValueError`` naming the field and the
    accepted values): numbers must be real numbers (not bools) in their range, the
    flags real bools, and ``d_min``, ``dt`` and ``a_max`` within the model's bounds
    (:data:`D_MIN_RANGE`, :data:`DT_RANGE`, :data:`A_MAX_RANGE`).
    """

    scenario: str = field(default="random", metadata={"help": "name of a builder in ca_env.SCENARIOS."})
    n_agents: int | None = field(default=None, metadata={"help": "number of vehicles N; None takes the scenario's default."})
    d_min: float = field(default=2.0, metadata={"help": "minimum allowed centre-to-centre separation, m (paper eq. (1))."})
    a_max: float | Sequence[float] = field(default=1.7, metadata={"help": "acceleration bound, m/s^2: a scalar, or one value per vehicle (heterogeneous fleet). Default 1.7, the paper's flight value."})
    dt: float = field(default=0.05, metadata={"help": "control period, s."})
    max_steps: int = field(default=800, metadata={"help": "episode length in steps; the episode is truncated after it."})
    neighbors_observed: int = field(default=4, metadata={"help": "K, the number of nearest neighbours in each observation."})
    sensing_radius: float = field(default=math.inf, metadata={"help": "neighbours farther than this (m) are masked out of observations."})
    v_max: float | Sequence[float] | None = field(default=None, metadata={"help": "optional speed limit, m/s: a scalar, or one value per vehicle (heterogeneous fleet); None: no limit, the paper's model."})
    goal_tolerance: float = field(default=0.5, metadata={"help": "a vehicle has reached its goal once within this distance, m."})
    position_scale: float = field(default=10.0, metadata={"help": "observations divide positions by this, m."})
    velocity_scale: float = field(default=3.0, metadata={"help": "observations divide velocities by this, m/s."})
    reward_progress: float = field(default=1.0, metadata={"help": "reward per metre of progress toward the goal."})
    reward_goal: float = field(default=10.0, metadata={"help": "one-off reward when a vehicle first reaches its goal."})
    penalty_separation: float = field(default=1.0, metadata={"help": "penalty per step in which the vehicle is closer than d_min to another (the Safety-Gymnasium cost)."})
    penalty_effort: float = field(default=0.005, metadata={"help": "penalty per step times (|a| / a_max)^2."})
    terminate_on_collision: bool = field(default=False, metadata={"help": "end the episode at the first separation violation."})
    terminate_on_all_goals: bool = field(default=True, metadata={"help": "end the episode once every vehicle has reached its goal."})
    scenario_params: Mapping[str, Any] = field(default_factory=dict, metadata={"help": "keyword parameters of the scenario builder."})
    render_mode: str | None = field(default=None, metadata={"help": 'None, "rgb_array" or "human".'})
    start_check: str = field(default="error", metadata={"help": "what a shielded run does when a start breaks the shield law's certified start condition: error (raise), warn, or off (nothing); with warn or off the run's outputs say the safety claim does not apply."})
    # --- task (issue 12): what the vehicles are for; "goal" is the behaviour before it.
    task: str = field(default="goal", metadata={"help": 'the task: "goal" (reach goals) or "search" (bearings-only target search, ca_env/search.py).'})
    task_params: Mapping[str, Any] = field(default_factory=dict, metadata={"help": "parameters of the task (search: ca_env.search.SEARCH_PARAMS); empty for goal."})
    # --- real-world conditions (issue 11; ca_env.comms): all off by default ---
    broadcast_period: float = field(default=0.0, metadata={"help": "state broadcast period, s, with a per-vehicle phase (0: every step)."})
    latency: float = field(default=0.0, metadata={"help": "delay between sending and delivering a message, s."})
    packet_loss: float = field(default=0.0, metadata={"help": "probability that one receiver misses one message, in [0, 1) (at 1 none would ever arrive)."})
    position_noise: float = field(default=0.0, metadata={"help": "bound on the position error of a broadcast state, m (uniform in the disk)."})
    velocity_noise: float = field(default=0.0, metadata={"help": "bound on the velocity error of a broadcast state, m/s (uniform in the disk)."})
    non_cooperative: int | tuple[bool, ...] = field(default=0, metadata={"help": "vehicles flying their nominal input without a shield: a count k (the first k) or a comma-separated mask of N 0/1 values.", "argparse": {"type": parse_non_cooperative, "metavar": "K|M1,M2,..."}})
    observe_received_view: bool = field(default=False, metadata={"help": "observations list the neighbours as each vehicle received them (ca_env.comms) instead of their exact states."})
    view_filter: bool = field(default=False, metadata={"help": "each receiver keeps, per sender, the intersection of the sets its messages allow, propagated over time (ca_env.comms, set filter), instead of the last message's set alone."})
    message_intent: bool = field(default=False, metadata={"help": "each message also carries the input its sender applies over the control period that starts at its stamp (ca_env.comms, intent); receivers take it instead of any input over that period."})
    # --- three dimensions (issue 26) ---
    dim: int = field(default=2, metadata={"help": "D, the dimension the vehicles fly in: 2 (the plane, the paper's model) or 3 (space; the last axis is the altitude z).", "argparse": {"type": int, "choices": DIMS, "metavar": "D"}})
    v_max_z: float | None = field(default=None, metadata={"help": "optional bound on the vertical speed |v_z|, m/s, for dim 3 only (v_max then bounds the horizontal speed); None: no separate vertical bound."})
    d_min_z: float | None = field(default=None, metadata={"help": "optional vertical separation, m, for dim 3 only: the separation is then the ellipsoid of horizontal radius d_min and vertical radius d_min_z, and every separation measured is in its metric sqrt(dx^2 + dy^2 + (dz d_min / d_min_z)^2); None: the ball of radius d_min."})

    def __post_init__(self) -> None:
        from ca_env.scenarios import SCENARIOS  # local: loaded when first needed

        if not isinstance(self.scenario, str) or self.scenario not in SCENARIOS:
            raise ValueError(f"EnvConfig.scenario: unknown scenario {self.scenario!r}; choose one of {sorted(SCENARIOS)}")
        scenario = SCENARIOS[self.scenario]
        if self.n_agents is None:
            object.__setattr__(self, "n_agents", scenario.default_n_agents)
        if not is_integer(self.n_agents) or not 1 <= self.n_agents <= N_AGENTS_LIMIT:
            raise ValueError(f"EnvConfig.n_agents must be an integer in [1, {N_AGENTS_LIMIT:_}], got {self.n_agents!r}")
        object.__setattr__(self, "n_agents", int(self.n_agents))
        if self.sensing_radius is None:
            object.__setattr__(self, "sensing_radius", math.inf)
        for name, accepted in FIELD_RANGES.items():
            object.__setattr__(self, name, accepted.check(f"EnvConfig.{name}", getattr(self, name)))
        for name in _FLAGS:
            object.__setattr__(self, name, Flag().check(f"EnvConfig.{name}", getattr(self, name)))
        self._check_dim()
        object.__setattr__(self, "a_max", self._checked_a_max())
        object.__setattr__(self, "v_max", self._checked_v_max())
        object.__setattr__(self, "non_cooperative", self._checked_non_cooperative())
        if not any(self.render_mode is mode or (isinstance(self.render_mode, str) and self.render_mode == mode)
                   for mode in RENDER_MODES):
            raise ValueError(f"EnvConfig.render_mode must be one of {RENDER_MODES}, got {self.render_mode!r}")
        OneOf(START_CHECKS).check("EnvConfig.start_check", self.start_check)
        if not isinstance(self.scenario_params, Mapping):
            raise ValueError(f"EnvConfig.scenario_params must be a dict, got {type(self.scenario_params).__name__}")
        object.__setattr__(self, "scenario_params", dict(self.scenario_params))
        scenario.check(self.n_agents, self.scenario_params, dim=self.dim)
        self._check_task()
        if self.dim != 2 and self.render_mode == "human":
            raise ValueError("EnvConfig.render_mode 'human' is planar (dim 2); with dim = 3 use 'rgb_array' (top and side "
                             "views side by side)")
        if self.dim != 2 and self.task != "goal":
            raise ValueError(f"EnvConfig.task {self.task!r} is planar (dim 2); with dim = {self.dim} only task 'goal' is "
                             "supported")

    def _check_dim(self) -> None:
        """Validate ``dim`` (2 or 3), ``v_max_z`` (None, or a speed in :data:`V_MAX` with ``dim = 3``) and ``d_min_z``
        (None, or a separation in ``d_min``'s range with ``dim = 3``)."""
        if not is_integer(self.dim) or int(self.dim) not in DIMS:
            raise ValueError(f"EnvConfig.dim must be 2 or 3 (the plane or space), got {self.dim!r}")
        object.__setattr__(self, "dim", int(self.dim))
        if self.v_max_z is not None:
            object.__setattr__(self, "v_max_z", V_MAX.check("EnvConfig.v_max_z", self.v_max_z))
            if self.dim != 3:
                raise ValueError(f"EnvConfig.v_max_z bounds the vertical speed and needs dim = 3, got dim = {self.dim}")
        if self.d_min_z is not None:
            object.__setattr__(self, "d_min_z", FIELD_RANGES["d_min"].check("EnvConfig.d_min_z", self.d_min_z))
            if self.dim != 3:
                raise ValueError(f"EnvConfig.d_min_z is a vertical separation and needs dim = 3, got dim = {self.dim}")

    def _check_task(self) -> None:
        """Validate ``task`` and ``task_params`` (by the task type, :meth:`ca_env.task.Task.check_params`);
        the parameter object is kept as :attr:`task_parameters`."""
        task_type = task_type_of(self.task)
        if not isinstance(self.task_params, Mapping):
            raise ValueError(f"EnvConfig.task_params must be a dict, got {type(self.task_params).__name__}")
        checked, parameters = task_type.check_params(dict(self.task_params))
        object.__setattr__(self, "task_params", dict(checked))
        object.__setattr__(self, "_task_parameters", parameters)

    @property
    def task_type(self) -> type:
        """The task's class (:data:`ca_env.task.TASK_TYPES`); each :class:`ca_env.SwarmCore` builds one instance."""
        return task_type_of(self.task)

    @property
    def task_parameters(self) -> Any:
        """The task's checked parameters (:meth:`ca_env.task.Task.check_params`): a
        :class:`ca_env.search.SearchParams` for task 'search', None for 'goal'."""
        return self._task_parameters

    @property
    def search(self):
        """The search task's :class:`ca_env.search.SearchParams` (defaults filled in), or None for another task."""
        from ca_env.search import SearchParams  # local: loaded when first needed

        return self._task_parameters if isinstance(self._task_parameters, SearchParams) else None

    def _checked_a_max(self) -> float | tuple[float, ...]:
        """``a_max`` as a float or a tuple of ``n_agents`` floats, each in :data:`A_MAX_RANGE`."""
        value = self.a_max
        if isinstance(value, np.ndarray) and value.ndim == 0:
            value = value[()]
        if is_real(value):
            return _A_MAX.check("EnvConfig.a_max", value)
        if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, (Sequence, np.ndarray)):
            raise ValueError(f"EnvConfig.a_max must be a number or a sequence of numbers, got {value!r}")
        values = list(value)
        if len(values) != self.n_agents:
            raise ValueError(f"EnvConfig.a_max has {len(values)} values but n_agents is {self.n_agents}")
        bad = [(i, a) for i, a in enumerate(values) if not _A_MAX.accepts(a)]
        if bad:
            i, a = bad[0]
            raise ValueError(f"EnvConfig.a_max values must each be {_A_MAX.describe()}, got {a!r} for quad_{i}")
        return tuple(float(a) for a in values)

    def _checked_v_max(self) -> float | tuple[float, ...] | None:
        """``v_max`` as None, a float, or a tuple of ``n_agents`` floats, each in :data:`V_MAX`."""
        value = PerVehicle(V_MAX, none="no speed limit").check("EnvConfig.v_max", self.v_max)
        if isinstance(value, tuple) and len(value) != self.n_agents:
            raise ValueError(f"EnvConfig.v_max has {len(value)} values but n_agents is {self.n_agents}")
        return value

    def _checked_non_cooperative(self) -> int | tuple[bool, ...]:
        """``non_cooperative`` as an int in ``[0, N]`` or a tuple of ``n_agents`` bools."""
        value = self.non_cooperative
        if is_integer(value):
            return Range(0, self.n_agents, low_open=False, high_open=False, integer=True).check(
                "EnvConfig.non_cooperative", value)
        if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, (Sequence, np.ndarray)):
            raise ValueError(f"EnvConfig.non_cooperative must be a count or a sequence of {self.n_agents} bools, "
                             f"got {value!r}")
        values = list(value)
        if len(values) != self.n_agents or not all(isinstance(x, (bool, np.bool_)) for x in values):
            raise ValueError(f"EnvConfig.non_cooperative must be a count or a sequence of {self.n_agents} bools "
                             f"(n_agents), got {value!r}")
        return tuple(bool(x) for x in values)

    @property
    def non_cooperative_mask(self) -> np.ndarray:
        """``(N,)`` bool: the vehicles that fly their nominal input without a shield."""
        if isinstance(self.non_cooperative, tuple):
            return np.array(self.non_cooperative, dtype=bool)
        return np.arange(self.n_agents) < self.non_cooperative

    @property
    def ground_plane(self) -> float | None:
        """The height of the ground plane, m, of a 3-D scene on the ground (``scenario_params`` ``ground=True``,
        :mod:`ca_env.scenarios`: the plane z = 0); None for every other scene."""
        return 0.0 if self.dim == 3 and self.scenario_params.get("ground") else None

    @property
    def has_conditions(self) -> bool:
        """Whether any communication or sensing condition is on (:mod:`ca_env.comms`); off: perfect information."""
        return any(getattr(self, name) > 0 for name in CONDITION_FIELDS)

    @property
    def a_max_array(self) -> np.ndarray:
        """``(N,)`` per-vehicle acceleration bound, m/s^2."""
        return np.broadcast_to(np.asarray(self.a_max, dtype=float), (self.n_agents,)).copy()

    @property
    def v_max_array(self) -> np.ndarray | None:
        """``(N,)`` per-vehicle speed limit, m/s, or None (no limit)."""
        if self.v_max is None:
            return None
        return np.broadcast_to(np.asarray(self.v_max, dtype=float), (self.n_agents,)).copy()

    @property
    def separation_radius(self) -> float:
        """The radius of the smallest ball that holds the separation set, m: ``max(d_min, d_min_z)`` (``d_min``
        without ``d_min_z``); a law that keeps this apart keeps the ellipsoid."""
        return self.d_min if self.d_min_z is None else max(self.d_min, self.d_min_z)

    @property
    def n_targets(self) -> int:
        """Targets in the observation: ``task_params.n_targets`` for task 'search', 0 for another task."""
        search = self.search
        return 0 if search is None else search.n_targets

    @property
    def observation_size(self) -> int:
        """Length of one agent's observation vector: ``4 + 5 K`` (``2 D + (2 D + 1) K`` in D dimensions,
        :mod:`ca_env.observation`) plus the task's entries (:meth:`ca_env.task.Task.observation_extra`; the search
        task's ``6 T``)."""
        return observation_size(self.neighbors_observed, 0, self.dim) + self.task_type.observation_extra(self)

    @property
    def agent_ids(self) -> list[str]:
        """``["quad_0", ..., "quad_{N-1}"]``."""
        return [f"quad_{i}" for i in range(self.n_agents)]

    def replace(self, **changes: Any) -> "EnvConfig":
        """A copy with ``changes`` applied (and validated)."""
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise ValueError(f"unknown EnvConfig field(s): {sorted(unknown)}")
        values = asdict(self)
        if "scenario" in changes and "n_agents" not in changes:
            values["n_agents"] = None
        values.update(changes)
        return EnvConfig(**values)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict of every field."""
        values = asdict(self)
        values["a_max"] = list(self.a_max) if isinstance(self.a_max, tuple) else self.a_max
        values["v_max"] = list(self.v_max) if isinstance(self.v_max, tuple) else self.v_max
        values["sensing_radius"] = None if math.isinf(self.sensing_radius) else self.sensing_radius
        if isinstance(self.non_cooperative, tuple):
            values["non_cooperative"] = list(self.non_cooperative)
        return values

