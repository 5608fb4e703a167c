"""Starting conditions from the paper's experiments, plus the standard antipodal stress case.

Each entry of :data:`SCENARIOS` is a :class:`Scenario`: calling it with ``(n_agents, rng,
d_min, **params)`` returns a :class:`ScenarioState` of ``(N, 2)`` arrays. Parameters are
passed through ``EnvConfig.scenario_params``; unknown names are rejected.

| name | N (default) | paper | what it is |
|---|---|---|---|
| ``crossing`` | 2 | Fig. 5 | two vehicles tracking straight paths that cross at ``angle_deg`` |
| ``random`` | 8 | Fig. 6, Table I | random starts and goals in a square whose side grows as sqrt(N) |
| ``antipodal`` | 8 | (standard) | vehicles at rest on a circle, each going to the opposite point |
| ``rings`` | 48 | Fig. 8 | 3 rings of 16 converging on the origin, outer rings faster |
| ``converging_ring`` | 64 | Fig. 10 | one ring converging on its centre |
| ``line`` | 6 | Sec. IV-B.4 | a string of vehicles following one another, closing up |

In ``rings`` and ``converging_ring`` every goal is the centre: the goals are neither
distinct nor all reachable, as in the paper, so "goals reached" is not a target there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np


@dataclass(frozen=True)
class ScenarioState:
    """Initial conditions: ``positions``, ``velocities`` and ``goals``, each ``(N, 2)`` (m, m/s, m)."""

    positions: np.ndarray
    velocities: np.ndarray
    goals: np.ndarray


@dataclass(frozen=True)
class Scenario:
    """A named builder of starting conditions.

    Attributes:
        name: registry key.
        build: ``build(n_agents, rng, d_min, **params) -> ScenarioState``.
        default_n_agents: N used when ``EnvConfig.n_agents`` is None.
        defaults: every accepted parameter with its default value.
        description: one line for tables and ``--help``.
        n_agents_rule: ``rule(n, params) -> error message or None``.
        distinct_goals: whether every vehicle has its own reachable goal.
    """

    name: str
    build: Callable[..., ScenarioState]
    default_n_agents: int
    defaults: Mapping[str, Any]
    description: str
    n_agents_rule: Callable[[int, Mapping[str, Any]], str | None] = lambda n, p: None
    distinct_goals: bool = True

    def check(self, n_agents: int, params: Mapping[str, Any]) -> None:
        """Raise ``ValueError`` for a bad ``n_agents`` or unknown parameter names."""
        unknown = set(params) - set(self.defaults)
        if unknown:
            raise ValueError(
                f"scenario_params: unknown parameter(s) {sorted(unknown)} for scenario {self.name!r}; "
                f"accepted: {sorted(self.defaults)}"
            )
        problem = self.n_agents_rule(n_agents, {**self.defaults, **params})
        if problem:
            raise ValueError(f"EnvConfig.n_agents: {problem} for scenario {self.name!r}")

    def __call__(self, n_agents: int, rng: np.random.Generator, d_min: float, **params: Any) -> ScenarioState:
        self.check(n_agents, params)
        merged = {**self.defaults, **params}
        state = self.build(n_agents, rng, d_min, **merged)
        return ScenarioState(*(np.asarray(a, dtype=float).reshape(n_agents, 2) for a in (state.positions, state.velocities, state.goals)))


def _unit(angles: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(angles), np.sin(angles)], axis=-1)


def _crossing(n, rng, d_min, angle_deg, speed_0, speed_1, offset, distance):
    """Vehicle 0 flies along +x through the origin; vehicle 1 along a line at ``angle_deg``
    to it, shifted sideways by ``offset``. Both reach the crossing point at the same time."""
    for name, value in (("speed_0", speed_0), ("speed_1", speed_1), ("distance", distance)):
        if not value > 0:
            raise ValueError(f"scenario_params.{name} must be > 0 for 'crossing', got {value}")
    heading = np.array([0.0, math.radians(angle_deg)])
    direction = _unit(heading)
    normal = np.stack([-direction[:, 1], direction[:, 0]], axis=-1)
    lead = np.array([distance, distance * speed_1 / speed_0])
    shift = np.array([0.0, offset])[:, None] * normal
    positions = shift - lead[:, None] * direction
    velocities = np.array([speed_0, speed_1])[:, None] * direction
    goals = shift + lead[:, None] * direction
    return ScenarioState(positions, velocities, goals)


def _sample_separated(rng, count, low, high, separation, what):
    """Dart throwing: ``count`` points in the square ``[low, high]^2``, pairwise >= separation."""
    points = np.empty((count, 2))
    placed = 0
    for _ in range(200 * count + 1000):
        if placed == count:
            return points
        candidate = rng.uniform(low, high, size=2)
        if placed == 0 or np.min(np.linalg.norm(points[:placed] - candidate, axis=1)) >= separation:
            points[placed] = candidate
            placed += 1
    raise ValueError(f"could not place {count} {what} {separation:.2f} m apart in the box; increase scenario_params.spacing")


def _random(n, rng, d_min, spacing, separation_factor, initial_speed):
    """Starts and goals uniform in a square of side ``spacing * sqrt(N)``, each set pairwise
    at least ``separation_factor * d_min`` apart; initial velocities of ``initial_speed`` in
    random directions."""
    if not separation_factor >= 1.0:
        raise ValueError(f"scenario_params.separation_factor must be >= 1, got {separation_factor}")
    half = 0.5 * spacing * math.sqrt(n)
    separation = separation_factor * d_min
    positions = _sample_separated(rng, n, -half, half, separation, "starts")
    goals = _sample_separated(rng, n, -half, half, separation, "goals")
    velocities = initial_speed * _unit(rng.uniform(0.0, 2.0 * math.pi, size=n))
    return ScenarioState(positions, velocities, goals)


def _ring_radius(n, d_min, spacing_factor):
    return max(10.0, n * spacing_factor * d_min / (2.0 * math.pi))


def _antipodal(n, rng, d_min, radius, spacing_factor, jitter, angle_offset):
    """N vehicles at rest on a circle, each going to the diametrically opposite point.
    ``radius=None`` makes the arc spacing ``spacing_factor * d_min`` (at least 10 m).
    ``angle_offset=None`` draws a random rotation; ``jitter`` (m) perturbs the starts."""
    radius = _ring_radius(n, d_min, spacing_factor) if radius is None else float(radius)
    offset = rng.uniform(0.0, 2.0 * math.pi) if angle_offset is None else float(angle_offset)
    angles = offset + 2.0 * math.pi * np.arange(n) / n
    positions = radius * _unit(angles)
    if jitter > 0:
        positions = positions + rng.uniform(-jitter, jitter, size=(n, 2))
    chord = 2.0 * radius * math.sin(math.pi / n) if n > 1 else math.inf
    if chord - 2.0 * math.sqrt(2.0) * jitter < d_min:
        raise ValueError(f"antipodal: radius {radius:.1f} m is too small for {n} vehicles {d_min} m apart")
    return ScenarioState(positions, np.zeros((n, 2)), -radius * _unit(angles))


def _rings(n, rng, d_min, rings, radius_inner, ring_gap, time_to_center):
    """``rings`` concentric rings of N/rings vehicles, staggered in angle, flying straight at
    the origin with speed ``radius / time_to_center`` (outer rings faster); every goal is
    the origin (Fig. 8)."""
    per_ring = n // rings
    ring = np.repeat(np.arange(rings), per_ring)
    slot = np.tile(np.arange(per_ring), rings)
    radii = radius_inner + ring_gap * ring
    angles = 2.0 * math.pi * (slot + ring / rings) / per_ring
    direction = _unit(angles)
    return ScenarioState(radii[:, None] * direction, -(radii / time_to_center)[:, None] * direction, np.zeros((n, 2)))


def _converging_ring(n, rng, d_min, radius, speed):
    """N vehicles on a circle flying straight at its centre at ``speed``; every goal is the
    centre (Fig. 10). ``radius=None`` spaces them 2 d_min apart along the arc (>= 10 m)."""
    radius = _ring_radius(n, d_min, 2.0) if radius is None else float(radius)
    direction = _unit(2.0 * math.pi * np.arange(n) / n)
    return ScenarioState(radius * direction, -speed * direction, np.zeros((n, 2)))


def _line(n, rng, d_min, spacing, lead_speed, speed_step, goal_distance):
    """A string along the x axis flying +x, each vehicle ``speed_step`` faster than the one
    ahead of it (closing speeds, Sec. IV-B.4). Goals are a string ``1.5 d_min`` apart
    ``goal_distance`` ahead, in the same order."""
    rank = np.arange(n)
    positions = np.stack([-spacing * rank, np.zeros(n)], axis=-1)
    velocities = np.stack([lead_speed + speed_step * rank, np.zeros(n)], axis=-1)
    goals = np.stack([goal_distance - 1.5 * d_min * rank, np.zeros(n)], axis=-1)
    return ScenarioState(positions, velocities, goals)


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            "crossing", _crossing, 2,
            dict(angle_deg=90.0, speed_0=3.0, speed_1=3.0, offset=0.0, distance=20.0),
            "two vehicles on crossing paths (Fig. 5)",
            lambda n, p: None if n == 2 else f"needs exactly 2 vehicles, got {n}",
        ),
        Scenario(
            "random", _random, 8, dict(spacing=11.5, separation_factor=1.5, initial_speed=0.0),
            "random starts and goals in a box of side spacing*sqrt(N) (Fig. 6, Table I)",
            lambda n, p: None if n >= 1 else "needs at least 1 vehicle",
        ),
        Scenario(
            "antipodal", _antipodal, 8, dict(radius=None, spacing_factor=3.0, jitter=0.0, angle_offset=0.0),
            "vehicles on a circle swap to the opposite point",
            lambda n, p: None if n >= 2 else f"needs at least 2 vehicles, got {n}",
        ),
        Scenario(
            "rings", _rings, 48, dict(rings=3, radius_inner=20.0, ring_gap=10.0, time_to_center=10.0),
            "3 rings of 16 converging on one point, outer rings faster (Fig. 8)",
            lambda n, p: None if n >= p["rings"] >= 1 and n % p["rings"] == 0 else f"needs a multiple of the ring count ({p['rings']}), got {n}",
            distinct_goals=False,
        ),
        Scenario(
            "converging_ring", _converging_ring, 64, dict(radius=None, speed=2.0),
            "a ring converging on its centre (Fig. 10)",
            lambda n, p: None if n >= 2 else f"needs at least 2 vehicles, got {n}",
            distinct_goals=False,
        ),
        Scenario(
            "line", _line, 6, dict(spacing=12.0, lead_speed=1.0, speed_step=0.5, goal_distance=60.0),
            "a string of vehicles following one another, closing up (Sec. IV-B.4)",
            lambda n, p: None if n >= 1 else "needs at least 1 vehicle",
        ),
    )
}
