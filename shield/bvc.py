"""Peer law ``bvc``: buffered Voronoi cells, as the Crazyflie firmware flies them.

After D. Zhou, Z. Wang, S. Bandyopadhyay, M. Schwager, "Fast, on-line collision avoidance for
dynamic vehicles using buffered Voronoi cells", IEEE Robotics and Automation Letters 2(2),
2017 (the method), and its on-board implementation in the Crazyflie firmware
(``bitcraze/crazyflie-firmware``, ``src/modules/src/collision_avoidance.c``, J. A. Preiss,
2020: the behaviour followed where the two differ). The firmware and the paper are read, not
copied; the formulas below are restated for our planar model.

**The cell** (paper Sec. III, firmware "Part 1"). Vehicle i's Voronoi cell is cut by the
bisector of each neighbour pair; the *buffered* cell pulls each face towards i by a buffer
``r``. In i's frame (``x`` relative to ``p_i``), for neighbour j at distance ``d`` along the unit
vector ``u``, the face is the half-plane

    u . x <= d / 2 - r,        r = d_min / 2 + margin + e_ij

(:func:`buffered_cells`): the vehicle's radius ``d_min / 2`` (the firmware's ellipsoid radius,
here a disc, since two vehicles are ``d_min`` apart when their discs touch), a margin, and the
bound ``e_ij`` on the error of i's knowledge of j's position (0 on exact states; on received
views the link's ``position_noise``, plus, when compensating, how far j can have moved since
its message: see :func:`bvc_view_law`). Two vehicles each inside its own buffered cell are at
least ``2 r >= d_min`` apart. Like the firmware, each vehicle builds its cell from the
neighbours' positions only; we keep its ``max_neighbors`` nearest (the firmware keeps every
peer it hears; a far one's face never binds).

**The projection** (firmware, velocity mode; the paper's single-integrator law moves towards
the point of the cell nearest the goal). The vehicle's desired velocity is the one its nominal
acceleration reaches within the step, ``v_pref = v + a_nom dt``; its *pseudo-goal* is
``g = horizon v_pref`` (where it would be after ``horizon`` seconds, firmware ``horizonSecs``,
default 1 s). ``g`` is moved to the nearest point of the cell (an exact small QP,
:func:`shield.cbf.solve_small_qp`), and the commanded velocity is ``g / horizon``: flying it for
the horizon keeps the vehicle in its cell. If the vehicle is already outside its cell (someone
left theirs), the firmware forgets the goal and heads for the nearest point of the cell: the
commanded velocity is that point over the horizon (the firmware takes it as a velocity, with its
1 s horizon the same number), clamped to ``max_speed``. If the projection fails the vehicle
is commanded to stay still (firmware).

**The sidestep** (the firmware's rule against deadlock, the paper's right-hand rule, Sec. IV-C).
Let ``w`` be the distance from the vehicle to the cell's boundary along the ray towards ``g``
(the firmware's ``rayScale |g|``, computed whether or not ``g`` is inside, as the firmware's
velocity mode does). If ``w <= sidestep r0`` (``r0 = d_min / 2``, firmware
``sidestepThreshold``: 0.25 m at a 0.3 m radius, so the default ``sidestep = 0.25 / 0.3``),
``g`` is first moved to its right by ``(1 - w / (sidestep r0))^2 * (g_y, -g_x)`` (the firmware's
``goal x z``, as long as ``g``), then projected: two vehicles head-on both step to their right
instead of stopping.

Adaptations to our model (acceleration-controlled planar double integrators, ``|a| <= a_max``
in the l2 norm, a sampled loop of period ``dt``), each ours, not the firmware's:

* **Velocity tracking.** The firmware hands its velocity setpoint to the flight controller;
  ours are acceleration-controlled, so the setpoint is tracked in one step,
  ``a = (v_cmd - v) / dt`` projected onto ``|a| <= a_max``
  (:func:`ca_env.dynamics.project_to_disk`). Where the pseudo-goal was neither moved nor
  sidestepped, the nominal acceleration is kept bit for bit (so ``active`` is not set by
  rounding).
* **One-step cell constraint.** A vehicle inside its cell must also end the step inside it:
  ``u . (v dt + a dt^2 / 2) <= b`` (``b = d / 2 - r``) for every face, linear in ``a``.
* **Stopping constraint.** The firmware's vehicles are slow (``maxSpeed`` 0.5 m/s over a 1 s
  horizon) and velocity-controlled; ours may arrive at several m/s with a bounded deceleration.
  So the closing speed on each face after the step must still let the vehicle stop before it:
  ``u . (v + a dt) <= sqrt(2 a_max b')``, with ``b' = b - u . v dt - a_max dt^2 - max(u . v, 0) dt / 2``
  (the face's distance after the step, less the extra distance of braking in a sampled loop),
  linear in ``a``. (The paper's double-integrator version keeps a predicted trajectory inside
  the cell; this is that with a braking tail.) Where the tracking acceleration breaks either
  constraint, the acceleration is the nearest one that meets both within the 16-gon inscribed
  in the acceleration disk (:func:`shield.cbf.polygon`, the same exact QP). So on exact states,
  at every sample, each vehicle is inside the cell built at the sample before, and every pair
  stays ``>= d_min + 2 margin`` apart, as long as that QP is feasible. Where it is not (a vehicle
  too fast for its face, or one whose face came at it faster than it could brake), the vehicle
  brakes (:func:`ca_env.dynamics.braking_acceleration`), counted as ``bvc_infeasible``, and the
  claim does not hold; the law states no certified start, and the tests measure it.
* **Margin** (default 0.01 m): absorbs the QP's feasibility tolerance and rounding, so that a
  pair at the edge of both cells is not counted closer than ``d_min``.
* **Speed box.** The firmware bounds the cell by ``horizon maxSpeed`` per axis (its speed limit
  and flight area); ``max_speed`` (default ``inf``: none; our vehicles' speed limit is the env's
  ``v_max``) adds those four faces. There is no flight-area box.

Counters: ``bvc_outside`` (the vehicle began the step outside its cell), ``bvc_sidestep`` (the
sidestep moved its pseudo-goal), ``bvc_infeasible`` (it braked) and, with ``ground`` only, ``bvc_ground``
(the ground's row overrode the input: "The ground" below). ``threats`` is the number of
faces its pseudo-goal ``horizon v_pref`` lies beyond; ``active`` is exactly "the applied
acceleration differs from the projected nominal".

**In space** (``EnvConfig(dim=3)``, issue 26) the cell is the same, cut by planes; the speed box has
six faces; the sidestep moves ``g`` by the firmware's own 3-D direction ``g x z = (g_y, -g_x, 0)``
(to its right in plan view, as long as ``g``'s horizontal part); the cell projection is the exact
3-D QP and the one-step QP keeps the real ball ``|a| <= a_max`` (:func:`shield.cbf.solve_qp_3d`)
instead of the 16-gon. The firmware's cell is an ellipsoid's (its vehicle radius is larger
vertically); here it is a ball of radius ``d_min / 2``.

**The ground** (``ground``, the altitude of a ground plane, m; ours, not the firmware's). Every cell
also has the face ``z >= ground + margin`` (:func:`ground_faces`), so the pseudo-goal stays above it.
A static face cannot be kept by the moving faces' constraints above: a vehicle falling fast meets
the stopping constraint of one step and finds that of the next asking for more than ``a_max`` (it is
not invariant), its QP is infeasible, and braking (against the whole velocity, so with less than
``a_max`` upwards when it also moves sideways) takes it through the plane. (A lone vehicle 20 m up,
moving sideways at 2 m/s and diving at full authority, dt = 0.05 s: infeasible from 9.9 m up, falling
at 5.75 m/s, and 0.04 m below the plane 2.9 s later; random 200 under the Pursuer and the diver
crossed it in the same way, docs/three-d.md, "The ground plane".) So the ground's face is kept by a
constraint that is invariant instead (:func:`ground_limit`): with ``b`` the height above
``ground + margin``, ``c = -v_z`` the closing speed and ``L(c) = max(c, 0)^2 / (2 a_max) + a_max dt^2 / 8``
(at least the robust law's sampled stopping length, :func:`shield.robust.stopping_length`), the input
must leave ``b' >= L(c')`` after the step. This is one linear row ``-a_z <= s*`` (``b'`` falls and
``L(c')`` grows with ``-a_z``). If ``b >= L(c)`` then full authority upwards meets it
(``L(c - a_max dt) = L(c) - c dt + a_max dt^2 / 2`` for ``c >= a_max dt``; below that ``L(c) >= c dt / 2``
covers the step), and no point of the step is below the plane. The row holds for every vehicle:
inside its cell in the QP with the other faces; outside it (where the firmware drops the other
constraints), and where the QP with the other faces is infeasible, the input is the one nearest the
firmware's (tracking, braking) that meets the row, or a climb at full authority where none does
(:func:`shield.cbf.ground_fallback`); counted as ``bvc_ground``. So on exact states a vehicle that
starts with ``b >= L(c)`` (at rest above ``ground + margin + a_max dt^2 / 8``) never goes below the
plane, whatever its neighbours do; the pairs may then come closer than ``d_min`` (the plane comes
first). On received views the same holds: a vehicle's own state is exact.
"""

from __future__ import annotations

import numpy as np

from ca_env.dynamics import braking_acceleration, nearest_neighbors, pairwise_distances, project_to_disk
from shield.cbf import ground_fallback, polygon, solve_qp_3d, solve_small_qp
from shield.geometry import norm, safe_normalize
from shield.result import CapsuleRegions, ShieldResult

#: The firmware's sidestep threshold over its vehicle radius (0.25 m at 0.3 m).
FIRMWARE_SIDESTEP = 0.25 / 0.3
_SIDES = 16  # sides of the polygon inscribed in the acceleration disk (the one-step QP)
_NO_REGIONS = CapsuleRegions.empty()
_TOL = 1e-9


def buffered_cells(own_positions, other_positions, buffer):
    """The faces ``u . x <= b`` of each vehicle's buffered Voronoi cell, ``x`` relative to the vehicle (m).

    Args:
        own_positions: ``(M, 2)`` m, each vehicle's position.
        other_positions: ``(M, K, 2)`` m, its neighbours' positions (as it knows them).
        buffer: ``(M, K)`` or scalar, the buffer ``r`` of each face, m.

    Returns:
        ``(normals (M, K, 2), bounds (M, K))``: unit vectors towards the neighbours and
        ``d / 2 - r``. A neighbour at the vehicle's own position gets the normal +x.
    """
    offset = other_positions - own_positions[:, None, :]
    return safe_normalize(offset), 0.5 * norm(offset) - buffer


def _ray_distance(normals, bounds, direction):
    """Distance from the vehicle (``x = 0``, inside the cell) to the boundary along ``direction`` ``(M, 2)``
    (``inf`` where the ray never leaves), m: the firmware's ``rayScale |g|``."""
    along = np.einsum("mkc,mc->mk", normals, direction)
    # A subnormal direction's projection overflows the quotient to inf: that face is then never reached
    # along it, which is what inf stands for here.
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        scale = np.where(along > 0.0, np.maximum(bounds, 0.0) / np.where(along > 0.0, along, 1.0), np.inf)
    length = norm(direction)
    nearest = scale.min(axis=-1, initial=np.inf)
    return np.where(length > 0.0, np.where(np.isfinite(nearest), nearest, 1.0) * length, 0.0) + np.where(
        np.isfinite(nearest) | (length == 0.0), 0.0, np.inf)


def cell_velocities(normals, bounds, preferred, *, horizon: float, sidestep_distance: float, max_speed: float):
    """The firmware's velocity command from the cell (module docstring: the projection and the sidestep).

    Args:
        normals, bounds: ``(M, K, 2)``, ``(M, K)`` the cell (:func:`buffered_cells`).
        preferred: ``(M, 2)`` the desired velocities, m/s.
        horizon: s. sidestep_distance: the sidestep threshold, m (0: never). max_speed: m/s (``inf``: none).

    Returns:
        ``(velocity (M, 2), moved (M,), inside (M,), sidestepped (M,))``: the commanded velocity
        (m/s), whether the pseudo-goal was changed (moved or sidestepped, or the vehicle was
        outside), whether the vehicle was in its cell, whether the sidestep acted.
    """
    m, dim = preferred.shape
    G, h = normals, bounds
    if np.isfinite(max_speed):
        box = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]) if dim == 2 else np.concatenate(
            [np.eye(3), -np.eye(3)])
        G = np.concatenate([G, np.broadcast_to(box, (m, 2 * dim, dim))], axis=1)
        h = np.concatenate([h, np.full((m, 2 * dim), horizon * max_speed)], axis=1)
    inside = np.all(h >= -_TOL, axis=-1)
    goal = horizon * preferred
    wall = _ray_distance(normals, bounds, goal)
    sidestepped = inside & (wall <= sidestep_distance) & (norm(goal) > 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        amount = np.where(sidestepped, (1.0 - wall / np.where(sidestepped, sidestep_distance, 1.0)) ** 2, 0.0)
    right = [goal[:, 1], -goal[:, 0]] + ([np.zeros(m)] if dim == 3 else [])  # g x z in space
    goal = goal + amount[:, None] * np.stack(right, axis=-1)
    start = np.where(inside[:, None], goal, 0.0)  # outside: the point of the cell nearest the vehicle
    with np.errstate(over="ignore", invalid="ignore"):
        target, found = solve_small_qp(G, h, start) if dim == 2 else solve_qp_3d(G, h, start)
    velocity = np.where(found[:, None], target, 0.0) / horizon
    velocity = np.where(inside[:, None], velocity, project_to_disk(velocity, max_speed))
    moved = ~inside | sidestepped | ~found | np.any(target != start, axis=-1)
    return velocity, moved, inside, sidestepped


def ground_faces(own_positions, ground: float, margin: float):
    """The face ``z >= ground + margin`` of each vehicle's cell in its frame: normal ``(0, 0, -1)``, bound
    ``z - ground - margin`` (negative below it: the vehicle is then outside its cell).

    Args:
        own_positions: ``(M, 3)`` m; ground, margin: m.

    Returns:
        ``(normals (M, 1, 3), bounds (M, 1))``.
    """
    m = own_positions.shape[0]
    normals = np.broadcast_to(np.array([0.0, 0.0, -1.0]), (m, 1, 3))
    return normals, (own_positions[:, 2] - ground - margin)[:, None]


def ground_limit(bounds, closing, a_max, dt: float):
    """The largest ``s = u . a`` on a static face that leaves ``b' >= L(c')`` after the step (module docstring,
    "The ground"), with ``b' = b - c dt - s dt^2 / 2``, ``c' = c + s dt`` and
    ``L(c) = max(c, 0)^2 / (2 a_max) + a_max dt^2 / 8``.

    Args:
        bounds: ``(...)`` the face's distance ``b``, m (negative beyond it).
        closing: ``(...)`` the closing speed ``c = u . v``, m/s.
        a_max: ``(...)`` m/s^2. dt: s.

    Returns:
        ``(...)`` m/s^2: the row ``u . a <= s*`` (below ``-a_max`` where no input keeps the face).
    """
    sag = a_max * (dt * dt / 8.0)
    rest = bounds - 0.5 * closing * dt - sag  # the room left if the step ends at rest (c' = 0)
    with np.errstate(invalid="ignore"):
        # c' >= 0: c'^2 / (2 a_max) + c' dt / 2 <= rest, the positive root; c' < 0: b' >= a_max dt^2 / 8.
        after = -0.5 * a_max * dt + np.sqrt(np.maximum(0.25 * (a_max * dt) ** 2 + 2.0 * a_max * rest, 0.0))
    return np.where(rest >= 0.0, (after - closing) / dt, 2.0 * (bounds - closing * dt - sag) / (dt * dt))


def _bvc_rows(own_p, own_v, nominal, a_max, others, buffer, *, dt, horizon, sidestep_distance, max_speed,
              ground=None):
    """The law on ``M`` vehicles, each with its own ``K`` neighbours ``(M, K, D)`` and buffers ``(M, K)``, and
    the optional ground face ``(normals (M, 1, 3), bounds (M, 1))`` (:func:`ground_faces`), kept last."""
    normals, bounds = buffered_cells(own_p, others, buffer)
    if ground is not None:
        normals, bounds = np.concatenate([normals, ground[0]], axis=1), np.concatenate([bounds, ground[1]], axis=1)
    preferred = own_v + nominal * dt
    threats = np.sum(np.einsum("mkc,mc->mk", normals, horizon * preferred) > bounds, axis=-1)
    velocity, moved, inside, sidestepped = cell_velocities(normals, bounds, preferred, horizon=horizon,
                                                           sidestep_distance=sidestep_distance, max_speed=max_speed)
    with np.errstate(over="ignore", invalid="ignore"):
        track = project_to_disk((velocity - own_v) / dt, a_max)
    track = np.where(moved[:, None], track, nominal)
    # One-step constraint u . (v dt + a dt^2 / 2) <= b as u . a <= 2 (b - u . v dt) / dt^2.
    closing = np.einsum("mkc,mc->mk", normals, own_v)
    limit = 2.0 * (bounds - closing * dt) / (dt * dt)
    # Stopping constraint (module docstring): the closing speed after the step, u . (v + a dt), at most
    # sqrt(2 a_max b'), b' the face's distance after the step less the sampled braking's extra distance.
    room = bounds - closing * dt - a_max[:, None] * dt * dt - 0.5 * np.maximum(closing, 0.0) * dt
    limit = np.minimum(limit, (np.sqrt(2.0 * a_max[:, None] * np.maximum(room, 0.0)) - closing) / dt)
    if ground is not None:  # the static face's invariant row instead (module docstring, "The ground")
        limit[:, -1] = ground_limit(bounds[:, -1], closing[:, -1], a_max, dt)
    breaks = inside & np.any(np.einsum("mkc,mc->mk", normals, track) > limit + _TOL * (1.0 + np.abs(limit)), axis=-1)
    applied = track.copy()
    infeasible = np.zeros(own_p.shape[0], dtype=bool)
    rows = np.flatnonzero(breaks)
    if rows.size and own_p.shape[-1] == 3:  # the real ball (module docstring, "In space")
        with np.errstate(over="ignore", invalid="ignore"):
            x, found = solve_qp_3d(normals[rows], limit[rows], track[rows], a_max[rows])
    elif rows.size:
        edge_normals, edge_bounds = polygon(a_max[rows], _SIDES)
        G = np.concatenate([normals[rows], np.broadcast_to(edge_normals, (rows.size, _SIDES, 2))], axis=1)
        h = np.concatenate([limit[rows], edge_bounds], axis=1)
        with np.errstate(over="ignore", invalid="ignore"):
            x, found = solve_small_qp(G, h, track[rows])
    if rows.size:
        brake = braking_acceleration(own_v[rows], a_max[rows], dt)
        applied[rows] = np.where(found[:, None], project_to_disk(x, a_max[rows]), brake)
        infeasible[rows] = ~found
    applied = np.where(np.isfinite(applied).all(axis=-1)[:, None], applied, braking_acceleration(own_v, a_max, dt))
    counters = {"bvc_outside": ~inside, "bvc_sidestep": sidestepped, "bvc_infeasible": infeasible}
    if ground is not None:
        # The ground's row for every vehicle, outside its cell and braking included: the nearest input that meets
        # it, or a climb at full authority.
        row_normals, row_bounds = normals[:, -1], limit[:, -1]
        falls = np.einsum("mc,mc->m", row_normals, applied) > row_bounds + _TOL * (1.0 + np.abs(row_bounds))
        rows = np.flatnonzero(falls)
        if rows.size:
            applied[rows] = ground_fallback(applied[rows], row_normals[rows], row_bounds[rows], a_max[rows])
        counters["bvc_ground"] = falls
    return applied, threats, counters


def _check_ground(ground, dim):
    """``ValueError`` unless ``ground`` is None, or a finite altitude with ``dim = 3``."""
    if ground is None:
        return
    if isinstance(ground, bool) or not isinstance(ground, (int, float, np.floating, np.integer)) \
            or not np.isfinite(ground):
        raise ValueError(f"shield law 'bvc': ground must be a finite altitude, m (None: no ground), got {ground!r}")
    if dim != 3:
        raise ValueError(f"shield law 'bvc': ground is a plane z = ground and needs dim = 3, got dim = {dim}")


def _check(d_min, dt, horizon, margin, sidestep, max_speed, position_error, max_neighbors):
    for name, value, low in (("d_min", d_min, 0.0), ("dt", dt, 0.0), ("horizon", horizon, 0.0)):
        if not (np.isfinite(value) and value > low):
            raise ValueError(f"shield law 'bvc': {name} must be a finite number > 0, got {value!r}")
    for name, value in (("margin", margin), ("sidestep", sidestep), ("position_error", position_error)):
        if not (np.isfinite(value) and value >= 0.0):
            raise ValueError(f"shield law 'bvc': {name} must be a finite number >= 0, got {value!r}")
    if not (max_speed > 0.0):
        raise ValueError(f"shield law 'bvc': max_speed must be > 0 (inf: none), got {max_speed!r}")
    if int(max_neighbors) != max_neighbors or max_neighbors < 1:
        raise ValueError(f"shield law 'bvc': max_neighbors must be an integer >= 1, got {max_neighbors!r}")


def _result(applied, threats, counters, nominal, shape):
    vehicles = shape[:-1]
    applied = applied.reshape(shape)
    nominal = nominal.reshape(shape)
    active = np.any(applied != nominal, axis=-1)
    return ShieldResult(applied, active, threats.reshape(vehicles), nominal, _NO_REGIONS,
                        counters={name: c.reshape(vehicles).astype(np.int64) for name, c in counters.items()})


def bvc_law(
    positions,
    velocities,
    nominal_accelerations,
    *,
    d_min,
    a_max,
    dt,
    horizon: float = 1.0,
    margin: float = 0.01,
    sidestep: float = FIRMWARE_SIDESTEP,
    max_speed: float = np.inf,
    position_error: float = 0.0,
    max_neighbors: int = 10,
    ground: float | None = None,
) -> ShieldResult:
    """Buffered Voronoi cells (module docstring) on exact states, for any N and leading batch shape.

    Args:
        positions, velocities, nominal_accelerations: ``(..., N, D)`` m, m/s, m/s^2 (D = 2, or 3 in space).
        d_min: minimum separation, m (the vehicle radius is ``d_min / 2``).
        a_max: ``(..., N)`` or scalar acceleration bound, m/s^2.
        dt: control period, s.
        horizon: the firmware's planning horizon, s.
        margin: added to every buffer, m.
        sidestep: the sidestep threshold in vehicle radii (0: no sidestep).
        max_speed: the firmware's speed box, m/s (``inf``: none).
        position_error: a bound on the error of the neighbours' positions, added to every buffer, m.
        max_neighbors: faces of this many nearest neighbours per vehicle.
        ground: the altitude of a ground plane to stay above, m (3-D only; None: none).

    Returns:
        :class:`ShieldResult` with counters ``bvc_outside``, ``bvc_sidestep``, ``bvc_infeasible`` and, with
        ``ground``, ``bvc_ground`` (``(..., N)`` int, 1 where it happened this step).

    Raises:
        ValueError: an option out of range (naming it).
    """
    _check(d_min, dt, horizon, margin, sidestep, max_speed, position_error, max_neighbors)
    positions = np.asarray(positions, dtype=float)
    _check_ground(ground, positions.shape[-1])
    shape = positions.shape
    n, dim = shape[-2], shape[-1]
    p = positions.reshape(-1, n, dim)
    v = np.asarray(velocities, dtype=float).reshape(-1, n, dim)
    a = np.broadcast_to(np.asarray(a_max, dtype=float), shape[:-1]).reshape(-1, n)
    nominal = project_to_disk(np.asarray(nominal_accelerations, dtype=float).reshape(-1, n, dim), a)
    k = min(int(max_neighbors), n - 1)
    if k == 0:  # alone: no cell faces, nothing to avoid
        p_others = np.zeros(p.shape[:2] + (0, dim))
    else:
        neighbors = nearest_neighbors(pairwise_distances(p), k)  # (B, N, k)
        p_others = np.take_along_axis(p[:, None, :, :], neighbors[..., None], axis=-2)
    buffer = 0.5 * d_min + margin + position_error
    applied, threats, counters = _bvc_rows(
        p.reshape(-1, dim), v.reshape(-1, dim), nominal.reshape(-1, dim), a.reshape(-1),
        p_others.reshape(p.shape[0] * n, k, dim),
        buffer, dt=dt, horizon=horizon, sidestep_distance=sidestep * 0.5 * d_min, max_speed=max_speed,
        ground=None if ground is None else ground_faces(p.reshape(-1, dim), ground, margin))
    return _result(applied, threats, counters, nominal, shape)


def bvc_view_law(
    positions,
    velocities,
    ages,
    nominal_accelerations,
    *,
    d_min,
    a_max,
    dt,
    position_noise: float = 0.0,
    velocity_noise: float = 0.0,
    compensate: bool = True,
    horizon: float = 1.0,
    margin: float = 0.01,
    sidestep: float = FIRMWARE_SIDESTEP,
    max_speed: float = np.inf,
    position_error: float = 0.0,
    max_neighbors: int = 10,
    ground: float | None = None,
) -> ShieldResult:
    """The law where each vehicle decides from its own received view (``LawSpec.view_law``).

    Row ``(b, i)`` builds vehicle i's cell from what it holds of the others, its own state exact.
    Each face's buffer covers the error of that neighbour's position: the link's bound
    ``position_noise`` always (the firmware's cell is built from the positions it hears, so the
    error is part of the buffer) and, when ``compensate``, the distance the neighbour can have
    moved since its message was sampled, ``(|v_j| + velocity_noise) age + a_max_j age^2 / 2``
    (``v_j`` as received). With ``compensate=False`` only ``position_noise`` is added (for
    comparison; the messages are taken as current).

    Args:
        positions, velocities: ``(B, N, N, D)`` m, m/s, ``[b, i, j]`` what i holds of j.
        ages: ``(B, N, N)`` s.
        nominal_accelerations: ``(B, N, 2)`` m/s^2.
        d_min, a_max ``(B, N)``, dt, and the options: as :func:`bvc_law`.
        position_noise, velocity_noise: the link's error bounds, m and m/s.
        compensate: add the neighbours' possible motion since their messages to the buffers.

    Returns:
        :class:`ShieldResult` over ``(B, N)``.
    """
    _check(d_min, dt, horizon, margin, sidestep, max_speed, position_error, max_neighbors)
    positions = np.asarray(positions, dtype=float)
    _check_ground(ground, positions.shape[-1])
    b, n, dim = positions.shape[0], positions.shape[1], positions.shape[-1]
    diagonal = np.arange(n)
    own_p = positions[:, diagonal, diagonal]  # (B, N, D)
    own_v = np.asarray(velocities, dtype=float)[:, diagonal, diagonal]
    a = np.broadcast_to(np.asarray(a_max, dtype=float), (b, n))
    nominal = project_to_disk(np.asarray(nominal_accelerations, dtype=float), a)
    error = np.full((b, n, n), 0.5 * d_min + margin + position_error + position_noise)
    if compensate:
        age = np.asarray(ages, dtype=float)
        speed = norm(np.asarray(velocities, dtype=float)) + velocity_noise
        error = error + speed * age + 0.5 * a[:, None, :] * age * age
    k = min(int(max_neighbors), n - 1)
    if k == 0:
        p_others = np.zeros((b, n, 0, dim))
        buffer = np.zeros((b, n, 0))
    else:
        distances = norm(positions - own_p[:, :, None, :])
        distances[:, diagonal, diagonal] = np.inf
        neighbors = nearest_neighbors(distances, k)  # (B, N, k), from each receiver's own view
        p_others = np.take_along_axis(positions, neighbors[..., None], axis=-2)
        buffer = np.take_along_axis(error, neighbors, axis=-1)
    applied, threats, counters = _bvc_rows(
        own_p.reshape(-1, dim), own_v.reshape(-1, dim), nominal.reshape(-1, dim), a.reshape(-1),
        p_others.reshape(b * n, k, dim), buffer.reshape(b * n, k), dt=dt, horizon=horizon,
        sidestep_distance=sidestep * 0.5 * d_min, max_speed=max_speed,
        ground=None if ground is None else ground_faces(own_p.reshape(-1, dim), ground, margin))
    return _result(applied, threats, counters, nominal, (b, n, dim))
