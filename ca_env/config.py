"""Environment configuration: one frozen, validated dataclass."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Mapping, Sequence

import numpy as np

from ca_env.observation import observation_size

RENDER_MODES = (None, "rgb_array", "human")


def _positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0):
        raise ValueError(f"EnvConfig.{name} must be a finite number > 0, got {value!r}")


def _non_negative(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value >= 0):
        raise ValueError(f"EnvConfig.{name} must be a finite number >= 0, got {value!r}")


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
        v_max: optional speed limit, m/s (``None``: no limit, the paper's model).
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
    """

    scenario: str = field(default="random", metadata={"help": "name of a builder in ca_env.SCENARIOS."})
    n_agents: int | None = field(default=None, metadata={"help": "number of vehicles N; None takes the scenario's default."})
    d_min: float = field(default=2.0, metadata={"help": "minimum allowed centre-to-centre separation, m (paper eq. (1))."})
    a_max: float | Sequence[float] = field(default=1.7, metadata={"help": "acceleration bound, m/s^2: a scalar, or one value per vehicle (heterogeneous fleet). Default 1.7, the paper's flight value."})
    dt: float = field(default=0.05, metadata={"help": "control period, s."})
    max_steps: int = field(default=800, metadata={"help": "episode length in steps; the episode is truncated after it."})
    neighbors_observed: int = field(default=4, metadata={"help": "K, the number of nearest neighbours in each observation."})
    sensing_radius: float = field(default=math.inf, metadata={"help": "neighbours farther than this (m) are masked out of observations."})
    v_max: float | None = field(default=None, metadata={"help": "optional speed limit, m/s (None: no limit, the paper's model)."})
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

    def __post_init__(self) -> None:
        from ca_env.scenarios import SCENARIOS  # local: scenarios import this module

        if self.scenario not in SCENARIOS:
            raise ValueError(f"EnvConfig.scenario: unknown scenario {self.scenario!r}; choose one of {sorted(SCENARIOS)}")
        scenario = SCENARIOS[self.scenario]
        if self.n_agents is None:
            object.__setattr__(self, "n_agents", scenario.default_n_agents)
        if isinstance(self.n_agents, bool) or not isinstance(self.n_agents, (int, np.integer)) or self.n_agents < 1:
            raise ValueError(f"EnvConfig.n_agents must be an integer >= 1, got {self.n_agents!r}")
        object.__setattr__(self, "n_agents", int(self.n_agents))
        _positive("d_min", self.d_min)
        _positive("dt", self.dt)
        _positive("goal_tolerance", self.goal_tolerance)
        _positive("position_scale", self.position_scale)
        _positive("velocity_scale", self.velocity_scale)
        if self.sensing_radius is None:
            object.__setattr__(self, "sensing_radius", math.inf)
        if not (isinstance(self.sensing_radius, (int, float)) and self.sensing_radius > 0):
            raise ValueError(f"EnvConfig.sensing_radius must be > 0 (inf allowed), got {self.sensing_radius!r}")
        if self.v_max is not None:
            _positive("v_max", self.v_max)
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, (int, np.integer)) or self.max_steps < 1:
            raise ValueError(f"EnvConfig.max_steps must be an integer >= 1, got {self.max_steps!r}")
        if (
            isinstance(self.neighbors_observed, bool)
            or not isinstance(self.neighbors_observed, (int, np.integer))
            or self.neighbors_observed < 0
        ):
            raise ValueError(f"EnvConfig.neighbors_observed must be an integer >= 0, got {self.neighbors_observed!r}")
        for name in ("reward_progress", "reward_goal", "penalty_separation", "penalty_effort"):
            _non_negative(name, getattr(self, name))
        if isinstance(self.a_max, (int, float)) and not isinstance(self.a_max, bool):
            _positive("a_max", self.a_max)
            object.__setattr__(self, "a_max", float(self.a_max))
        else:
            try:
                values = tuple(float(a) for a in self.a_max)
            except (TypeError, ValueError):
                raise ValueError(f"EnvConfig.a_max must be a number or a sequence of numbers, got {self.a_max!r}") from None
            if len(values) != self.n_agents:
                raise ValueError(f"EnvConfig.a_max has {len(values)} values but n_agents is {self.n_agents}")
            if not all(math.isfinite(a) and a > 0 for a in values):
                raise ValueError(f"EnvConfig.a_max values must be finite and > 0, got {values}")
            object.__setattr__(self, "a_max", values)
        if self.render_mode not in RENDER_MODES:
            raise ValueError(f"EnvConfig.render_mode must be one of {RENDER_MODES}, got {self.render_mode!r}")
        if not isinstance(self.scenario_params, Mapping):
            raise ValueError(f"EnvConfig.scenario_params must be a dict, got {type(self.scenario_params).__name__}")
        object.__setattr__(self, "scenario_params", dict(self.scenario_params))
        scenario.check(self.n_agents, self.scenario_params)

    @property
    def a_max_array(self) -> np.ndarray:
        """``(N,)`` per-vehicle acceleration bound, m/s^2."""
        return np.broadcast_to(np.asarray(self.a_max, dtype=float), (self.n_agents,)).copy()

    @property
    def observation_size(self) -> int:
        """Length of one agent's observation vector: ``4 + 5 K`` (:mod:`ca_env.observation`)."""
        return observation_size(self.neighbors_observed)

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
        values["sensing_radius"] = None if math.isinf(self.sensing_radius) else self.sensing_radius
        return values
