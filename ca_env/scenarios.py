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

**In space** (``EnvConfig(dim=3)``, issue 26) the same names build 3-D starts, ``(N, 3)``
arrays with z the altitude (``Scenario.build_3d``), and accept a few more parameters
(``Scenario.params_3d``, refused in the plane):

| name | what it is in 3-D |
|---|---|
| ``antipodal`` | vehicles at rest on a sphere (a Fibonacci lattice, near-uniform), each going to the opposite point |
| ``random`` | starts and goals in a box of side ``spacing * N^(1/3)`` (``height`` m tall if given); ``ground=True`` puts the box on the ground plane z = 0 (floor at ``d_min / 2``), which ``bvc`` and ``robust`` keep |
| ``crossing`` | vehicle 1 crosses vehicle 0's level path climbing at ``climb_deg``, ``altitude`` m above it at the crossing |
| ``rings`` | the rings stacked ``layer_gap`` m apart in altitude, each converging on the origin |
| ``converging_ring``, ``line`` | the planar scene in the plane z = 0 |

Every parameter has a declared type and range (``Scenario.params``, a
:class:`ca_env.config.Range` each), checked by :meth:`Scenario.check` when the
:class:`ca_env.EnvConfig` is built. What depends on ``d_min``, N or the seed is checked on
each built start (:func:`check_start`, at reset): every value finite and within the
model's bounds, and no two vehicles closer than ``d_min``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Collection, Mapping

import numpy as np

from ca_env.checks import POSITION_LIMIT, VELOCITY_LIMIT, Flag, Range
from ca_env.neighbors import closest_pair


@dataclass(frozen=True)
class ScenarioState:
    """Initial conditions: ``positions``, ``velocities`` and ``goals``, each ``(N, D)`` (m, m/s, m)."""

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
        params: every parameter's accepted values, a :class:`ca_env.config.Range` each
            (the same names as ``defaults``).
        build_3d: ``build_3d(n_agents, rng, d_min, **params) -> ScenarioState`` of ``(N, 3)`` arrays, the
            scene in space (``EnvConfig.dim = 3``), or None: the scene is planar and refuses dim 3.
        defaults_3d, params_3d: the parameters only the 3-D builder takes, with defaults and accepted values.
    """

    name: str
    build: Callable[..., ScenarioState]
    default_n_agents: int
    defaults: Mapping[str, Any]
    description: str
    n_agents_rule: Callable[[int, Mapping[str, Any]], str | None] = lambda n, p: None
    distinct_goals: bool = True
    params: Mapping[str, Range] = field(default_factory=dict)
    build_3d: Callable[..., ScenarioState] | None = None
    defaults_3d: Mapping[str, Any] = field(default_factory=dict)
    params_3d: Mapping[str, Range] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for params, defaults in ((self.params, self.defaults), (self.params_3d, self.defaults_3d)):
            if set(params) != set(defaults):
                raise ValueError(f"scenario {self.name!r}: params declares {sorted(params)}, defaults {sorted(defaults)}")
            for name, value in defaults.items():
                params[name].check(f"scenario {self.name!r}: default of {name}", value)

    @property
    def dims(self) -> tuple[int, ...]:
        """The dimensions the scene is built in: ``(2,)``, or ``(2, 3)`` with a 3-D builder."""
        return (2,) if self.build_3d is None else (2, 3)

    def check(self, n_agents: int, params: Mapping[str, Any], dim: int = 2) -> None:
        """Raise ``ValueError`` for a bad ``n_agents``, an unknown parameter name, or a
        parameter value outside its declared range (the message names
        ``scenario_params.<name>`` and the accepted values), or a ``dim`` the scene is not built in."""
        if dim not in self.dims:
            spatial = sorted(name for name, scenario in SCENARIOS.items() if dim in scenario.dims)
            raise ValueError(f"scenario {self.name!r} is planar (dim 2), got dim = {dim}; scenes in 3-D: {spatial}")
        defaults = self.defaults if dim == 2 else {**self.defaults, **self.defaults_3d}
        unknown = set(params) - set(defaults)
        if unknown:
            only_3d = sorted(set(unknown) & set(self.defaults_3d), key=repr)
            note = f" ({only_3d} only with dim = 3)" if only_3d else ""
            raise ValueError(
                f"scenario_params: unknown parameter(s) {sorted(unknown, key=repr)} for scenario {self.name!r}{note}; "
                f"accepted: {sorted(defaults)}"
            )
        accepted = {**self.params, **self.params_3d}
        for name, value in params.items():
            accepted[name].check(f"scenario_params.{name} (scenario {self.name!r})", value)
        problem = self.n_agents_rule(n_agents, {**defaults, **params})
        if problem:
            raise ValueError(f"EnvConfig.n_agents: {problem} for scenario {self.name!r}")

    def sample(self, n_agents: int, rng: np.random.Generator, d_min: float, dim: int = 2,
               **params: Any) -> ScenarioState:
        """The start the builder draws in ``dim`` dimensions, parameters checked, before :func:`check_start`
        (for callers that replace part of it and check the rest themselves)."""
        self.check(n_agents, params, dim)
        merged = {**self.defaults, **params} if dim == 2 else {**self.defaults, **self.defaults_3d, **params}
        build = self.build if dim == 2 else self.build_3d
        with np.errstate(all="ignore"):  # an overflow is reported by check_start, by name
            try:
                state = build(n_agents, rng, d_min, **merged)
            except ValueError as error:
                raise ValueError(f"{self.describe_call(params, d_min)}: {error}") from None
            arrays = (np.asarray(a, dtype=float).reshape(n_agents, dim) for a in (state.positions, state.velocities, state.goals))
            return ScenarioState(*arrays)

    def __call__(self, n_agents: int, rng: np.random.Generator, d_min: float, dim: int = 2,
                 **params: Any) -> ScenarioState:
        """Build a start in ``dim`` dimensions and check it (:func:`check_start`); ``ValueError`` if it is not valid."""
        state = self.sample(n_agents, rng, d_min, dim, **params)
        check_start(state, d_min, source=self.describe_call(params, d_min))
        return state

    def describe_call(self, params: Mapping[str, Any], d_min: float) -> str:
        """``scenario 'line' (scenario_params {...}, d_min = 2.0 m)``, for error messages."""
        return f"scenario {self.name!r} (scenario_params {dict(params)}, d_min = {d_min} m)"


_LIMITS = {"positions": POSITION_LIMIT, "velocities": VELOCITY_LIMIT, "goals": POSITION_LIMIT}


def check_start(state: ScenarioState, d_min: float, *, source: str,
                parts: Collection[str] = ("positions", "velocities", "goals")) -> None:
    """Raise ``ValueError`` unless the start ``state`` is valid.

    Valid: every value of ``parts`` finite and within the model's bounds (each
    coordinate at most :data:`ca_env.config.POSITION_LIMIT` for positions and goals,
    :data:`ca_env.config.VELOCITY_LIMIT` for velocities), and, when ``positions`` is one
    of ``parts``, every pair of vehicles at least ``d_min`` apart.

    Args:
        state: the start, ``(N, D)`` arrays.
        d_min: m.
        source: what built it, for the message (e.g. :meth:`Scenario.describe_call`).
        parts: the arrays to check.
    """
    for name in ("positions", "velocities", "goals"):
        if name not in parts:
            continue
        array = getattr(state, name)
        limit = _LIMITS[name]
        bad = ~(np.abs(array) <= limit)  # NaN compares False
        if bad.any():
            i = int(np.flatnonzero(bad.any(axis=-1))[0])
            problem = "is not finite" if not np.isfinite(array[i]).all() else f"is outside +-{limit:g} per coordinate"
            raise ValueError(f"{source}: the start {name} of quad_{i} {problem}: {array[i].tolist()}")
    positions = state.positions
    n = positions.shape[0]
    if "positions" in parts and n > 1:
        gap, i, j = closest_pair(positions)
        if gap < d_min:
            i, j = sorted((i, j))
            raise ValueError(f"{source}: quad_{i} and quad_{j} start {gap:.6g} m apart, closer than d_min = {d_min} m")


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
    """Dart throwing: ``count`` points in the square ``[low, high]^2``, pairwise >= separation.

    A candidate is kept when every point placed so far is at least ``separation`` from it.
    Placed points are binned in square cells a little wider than ``separation`` (and than
    1e-8 of the box, so that rounding in ``x / size`` cannot move a point by a whole cell),
    so only the 3 x 3 cells around a candidate can hold a point closer than that: each test
    costs O(1), not O(placed), and 100,000 vehicles take seconds. The distances are the
    ones ``np.linalg.norm`` takes, ``sqrt(dx^2 + dy^2)``, so the points are those of an
    all-points test.
    """
    points = np.empty((count, 2))
    placed = 0
    cells: dict[tuple[int, int], list[int]] = {}
    size = max(separation, (high - low) * 1e-8) * (1.0 + 1e-6)
    for _ in range(200 * count + 1000):
        if placed == count:
            return points
        x, y = rng.uniform(low, high, size=2)
        cx, cy = math.floor(x / size), math.floor(y / size)
        near = (points[j] for dx in (-1, 0, 1) for dy in (-1, 0, 1) for j in cells.get((cx + dx, cy + dy), ()))
        if all(math.sqrt((px - x) * (px - x) + (py - y) * (py - y)) >= separation for px, py in near):
            points[placed] = x, y
            cells.setdefault((cx, cy), []).append(placed)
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
        raise ValueError(f"radius {radius:.4g} m is too small for {n} vehicles {d_min} m apart")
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


# --- the scenes in space (EnvConfig.dim = 3, issue 26) -------------------------------------------------


def _unit_sphere(rng: np.random.Generator, count: int) -> np.ndarray:
    """``(count, 3)`` directions uniform on the unit sphere (``z = 1 - 2u``, azimuth ``2 pi u'``)."""
    u = rng.random((count, 2))
    z = 1.0 - 2.0 * u[:, 0]
    rho = np.sqrt(np.maximum(1.0 - z * z, 0.0))
    azimuth = 2.0 * math.pi * u[:, 1]
    return np.stack([rho * np.cos(azimuth), rho * np.sin(azimuth), z], axis=-1)


def fibonacci_sphere(count: int) -> np.ndarray:
    """``(count, 3)`` near-uniform points on the unit sphere: the Fibonacci (golden-angle) lattice,
    ``z_i = 1 - (2 i + 1) / count`` and azimuth ``i`` golden angles."""
    i = np.arange(count)
    z = 1.0 - (2.0 * i + 1.0) / count
    rho = np.sqrt(np.maximum(1.0 - z * z, 0.0))
    azimuth = i * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([rho * np.cos(azimuth), rho * np.sin(azimuth), z], axis=-1)


def _sample_separated_box(rng, count, low, high, separation, what):
    """Dart throwing in the box ``[low, high]`` (``(3,)`` corners): ``count`` points pairwise >= separation,
    binned in cubic cells a little wider than ``separation`` (the 3-D form of :func:`_sample_separated`)."""
    low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    points = np.empty((count, 3))
    placed = 0
    cells: dict[tuple[int, int, int], list[int]] = {}
    size = max(separation, float(np.max(high - low)) * 1e-8) * (1.0 + 1e-6)
    steps = (-1, 0, 1)
    for _ in range(200 * count + 1000):
        if placed == count:
            return points
        point = rng.uniform(low, high)
        cell = tuple(math.floor(c / size) for c in point)
        near = [j for dx in steps for dy in steps for dz in steps
                for j in cells.get((cell[0] + dx, cell[1] + dy, cell[2] + dz), ())]
        if not near or float(np.min(np.sqrt(np.sum((points[near] - point) ** 2, axis=-1)))) >= separation:
            points[placed] = point
            cells.setdefault(cell, []).append(placed)
            placed += 1
    raise ValueError(f"could not place {count} {what} {separation:.2f} m apart in the box; increase scenario_params.spacing")


def _random_3d(n, rng, d_min, spacing, separation_factor, initial_speed, height, ground):
    """Starts and goals uniform in a box of side ``spacing * N^(1/3)`` (``height`` m tall if given), each set
    pairwise at least ``separation_factor * d_min`` apart; ``ground`` puts the box on the ground plane z = 0, its
    floor a vehicle radius ``d_min / 2`` above it (every start and goal at z >= d_min / 2; ``bvc`` and ``robust``
    then keep the plane, their ``ground`` option). Initial velocities of ``initial_speed`` in uniformly random directions."""
    if not separation_factor >= 1.0:
        raise ValueError(f"scenario_params.separation_factor must be >= 1, got {separation_factor}")
    half = 0.5 * spacing * n ** (1.0 / 3.0)
    tall = 2.0 * half if height is None else float(height)
    floor = 0.5 * d_min if ground else -0.5 * tall
    low, high = (-half, -half, floor), (half, half, floor + tall)
    separation = separation_factor * d_min
    positions = _sample_separated_box(rng, n, low, high, separation, "starts")
    goals = _sample_separated_box(rng, n, low, high, separation, "goals")
    return ScenarioState(positions, initial_speed * _unit_sphere(rng, n), goals)


def _sphere_radius(n, d_min, spacing_factor):
    """A sphere on which a Fibonacci lattice of ``n`` points has an area of ``(spacing_factor d_min)^2`` per point
    (at least 10 m)."""
    return max(10.0, spacing_factor * d_min * math.sqrt(n / (4.0 * math.pi)))


def _antipodal_3d(n, rng, d_min, radius, spacing_factor, jitter, angle_offset):
    """N vehicles at rest on a sphere (a Fibonacci lattice, rotated by ``angle_offset`` about z, a random rotation
    for None), each going to the diametrically opposite point: every path passes through the centre.
    ``radius=None`` gives each vehicle ``(spacing_factor d_min)^2`` of the sphere (at least 10 m); ``jitter`` (m)
    perturbs the starts."""
    radius = _sphere_radius(n, d_min, spacing_factor) if radius is None else float(radius)
    offset = rng.uniform(0.0, 2.0 * math.pi) if angle_offset is None else float(angle_offset)
    c, s = math.cos(offset), math.sin(offset)
    points = fibonacci_sphere(n) @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    positions = radius * points
    if jitter > 0:
        positions = positions + rng.uniform(-jitter, jitter, size=(n, 3))
    if n > 1:
        gap = closest_pair(radius * points)[0]
        if gap - 2.0 * math.sqrt(3.0) * jitter < d_min:
            raise ValueError(f"radius {radius:.4g} m is too small for {n} vehicles {d_min} m apart")
    return ScenarioState(positions, np.zeros((n, 3)), -radius * points)


def _crossing_3d(n, rng, d_min, angle_deg, speed_0, speed_1, offset, distance, climb_deg, altitude):
    """The planar crossing in space: vehicle 0 flies level along +x through the origin; vehicle 1 along a line at
    ``angle_deg`` to it in plan view, climbing at ``climb_deg``, shifted sideways by ``offset`` and up by
    ``altitude`` at the crossing. Both reach the crossing point at the same time."""
    plane = _crossing(n, rng, d_min, angle_deg, speed_0, speed_1, offset, distance)
    climb = math.tan(math.radians(climb_deg))
    # Vehicle 1 covers its lead (distance * speed_1 / speed_0) horizontally, rising climb * that.
    lead_1 = distance * speed_1 / speed_0
    z_start = np.array([0.0, altitude - climb * lead_1])
    z_goal = np.array([0.0, altitude + climb * lead_1])
    z_speed = np.array([0.0, climb * speed_1])
    return ScenarioState(np.column_stack([plane.positions, z_start]), np.column_stack([plane.velocities, z_speed]),
                         np.column_stack([plane.goals, z_goal]))


def _rings_3d(n, rng, d_min, rings, radius_inner, ring_gap, time_to_center, layer_gap):
    """The rings of :func:`_rings` stacked in altitude ``layer_gap`` m apart (centred on z = 0), each vehicle
    flying straight at the origin in ``time_to_center`` s; every goal is the origin."""
    plane = _rings(n, rng, d_min, rings, radius_inner, ring_gap, time_to_center)
    ring = np.repeat(np.arange(rings), n // rings)
    z = layer_gap * (ring - 0.5 * (rings - 1))
    positions = np.column_stack([plane.positions, z])
    return ScenarioState(positions, -positions / time_to_center, np.zeros((n, 3)))


def _in_plane(build):
    """The planar scene ``build`` as a 3-D one in the plane z = 0."""
    def lifted(n, rng, d_min, **params):
        state = build(n, rng, d_min, **params)
        return ScenarioState(*(np.column_stack([np.asarray(a, dtype=float).reshape(n, 2), np.zeros(n)])
                               for a in (state.positions, state.velocities, state.goals)))
    lifted.__doc__ = f"{build.__name__} in the plane z = 0."
    return lifted


_LENGTH = 1e6  # m: the largest length parameter (starts must also stay within POSITION_LIMIT)
_SPEED = 1e3  # m/s: the largest speed parameter
_FLAG = Flag()  # a bool parameter


def _length(low: float = 0.0, *, low_open: bool = True, none: str | None = None) -> Range:
    return Range(low, _LENGTH, low_open=low_open, high_open=False, none=none, unit="m")


def _speed(low: float = 0.0, *, low_open: bool = False) -> Range:
    return Range(low, _SPEED, low_open=low_open, high_open=False, unit="m/s")


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            "crossing", _crossing, 2,
            dict(angle_deg=90.0, speed_0=3.0, speed_1=3.0, offset=0.0, distance=20.0),
            "two vehicles on crossing paths (Fig. 5)",
            lambda n, p: None if n == 2 else f"needs exactly 2 vehicles, got {n}",
            params=dict(
                angle_deg=Range(-360.0, 360.0, low_open=False, high_open=False, unit="deg"),
                speed_0=_speed(low_open=True), speed_1=_speed(low_open=True),
                offset=_length(-_LENGTH, low_open=False), distance=_length(),
            ),
            build_3d=_crossing_3d, defaults_3d=dict(climb_deg=20.0, altitude=0.0),
            params_3d=dict(climb_deg=Range(-80.0, 80.0, low_open=False, high_open=False, unit="deg"),
                           altitude=_length(-_LENGTH, low_open=False)),
        ),
        Scenario(
            "random", _random, 8, dict(spacing=11.5, separation_factor=1.5, initial_speed=0.0),
            "random starts and goals in a box of side spacing*sqrt(N) (Fig. 6, Table I)",
            lambda n, p: None if n >= 1 else "needs at least 1 vehicle",
            params=dict(
                spacing=_length(), separation_factor=Range(1.0, 1e3, low_open=False, high_open=False),
                initial_speed=_speed(),
            ),
            build_3d=_random_3d, defaults_3d=dict(height=None, ground=False),
            params_3d=dict(height=_length(none="a cube"), ground=_FLAG),
        ),
        Scenario(
            "antipodal", _antipodal, 8, dict(radius=None, spacing_factor=3.0, jitter=0.0, angle_offset=0.0),
            "vehicles on a circle swap to the opposite point",
            lambda n, p: None if n >= 2 else f"needs at least 2 vehicles, got {n}",
            params=dict(
                radius=_length(none="arc spacing spacing_factor * d_min, at least 10 m"),
                spacing_factor=Range(0.0, 1e3, low_open=True, high_open=False),
                jitter=_length(low_open=False),
                angle_offset=Range(-1e6, 1e6, low_open=False, high_open=False, none="a random rotation", unit="rad"),
            ),
            build_3d=_antipodal_3d,
        ),
        Scenario(
            "rings", _rings, 48, dict(rings=3, radius_inner=20.0, ring_gap=10.0, time_to_center=10.0),
            "3 rings of 16 converging on one point, outer rings faster (Fig. 8)",
            lambda n, p: None if n >= p["rings"] >= 1 and n % p["rings"] == 0 else f"needs a multiple of the ring count ({p['rings']}), got {n}",
            distinct_goals=False,
            params=dict(
                rings=Range(1, math.inf, low_open=False, integer=True),
                radius_inner=_length(), ring_gap=_length(low_open=False),
                time_to_center=Range(1e-3, 1e6, low_open=False, high_open=False, unit="s"),
            ),
            build_3d=_rings_3d, defaults_3d=dict(layer_gap=10.0), params_3d=dict(layer_gap=_length(low_open=False)),
        ),
        Scenario(
            "converging_ring", _converging_ring, 64, dict(radius=None, speed=2.0),
            "a ring converging on its centre (Fig. 10)",
            lambda n, p: None if n >= 2 else f"needs at least 2 vehicles, got {n}",
            distinct_goals=False,
            params=dict(radius=_length(none="arc spacing 2 d_min, at least 10 m"), speed=_speed()),
            build_3d=_in_plane(_converging_ring),
        ),
        Scenario(
            "line", _line, 6, dict(spacing=12.0, lead_speed=1.0, speed_step=0.5, goal_distance=60.0),
            "a string of vehicles following one another, closing up (Sec. IV-B.4)",
            lambda n, p: None if n >= 1 else "needs at least 1 vehicle",
            params=dict(
                spacing=_length(), lead_speed=_speed(-_SPEED), speed_step=_speed(-_SPEED),
                goal_distance=_length(-_LENGTH, low_open=False),
            ),
            build_3d=_in_plane(_line),
        ),
    )
}
