"""Peer law ``orca``: Optimal Reciprocal Collision Avoidance through the RVO2 library.

ORCA (J. van den Berg, S. J. Guy, J. Snape, M. C. Lin, D. Manocha, "Reciprocal n-body
collision avoidance", ISRR 2011) plans *velocities* for single integrators: each vehicle
takes, for every neighbour within ``neighbor_dist``, the half-plane of velocities that
avoids collision within ``time_horizon`` seconds given that the neighbour takes half the
responsibility (the ORCA half-plane, Sec. 4 of the paper), and picks the velocity in the
intersection of these half-planes closest to its preferred velocity (the 2-D linear
program of Sec. 5.2; when the intersection is empty, the velocity that least violates
the most violated half-plane, Sec. 5.3). The half-planes and both linear programs are
computed by the RVO2 library's own C++ code through its Python binding ``pyrvo``
(PyPI, optional extra ``peers``); nothing of ORCA is re-implemented here.

Adaptations to our model (planar double integrators, ``|a| <= a_max`` in the l2 norm,
a sampled-data loop of period ``dt``), each one ours, not the paper's:

* **Preferred velocity** ``v_pref = v + a_nom dt``: the velocity the nominal acceleration
  would reach at the end of the step.
* **Radius** ``d_min / 2 + margin``: two ORCA discs touching are ``d_min + 2 margin``
  apart; the margin (default 0.1 m) absorbs the lag of the acceleration-limited vehicle
  behind the velocity ORCA plans.
* **Speed disc** ``max_speed = |v| + a_max dt`` per vehicle (RVO2 needs one; our vehicles
  have none): the smallest disc about the origin that holds every velocity reachable in
  one step, so the speed bound never binds beyond what the acceleration bound would.
* **Acceleration** ``a = (v_new - v) / dt``, projected onto ``|a| <= a_max``
  (:func:`ca_env.dynamics.project_to_disk`). Where that projection binds, the vehicle
  does not reach ORCA's velocity within the step and ORCA's collision-free guarantee
  (which is for velocity-controlled agents) no longer covers it: the counter
  ``orca_projection_binds`` counts those vehicle-steps.
* **Single precision.** RVO2 computes in ``float``; positions are taken relative to each
  swarm's mean position so that float32 keeps millimetres at our scales. A vehicle for
  which the library returns its preferred velocity unchanged (no half-plane cuts it) keeps
  its nominal acceleration bit for bit, so that ``active`` is not set by rounding.
* **Non-finite output** (RVO2 divides by the distance of coincident vehicles): the vehicle
  brakes (:func:`ca_env.dynamics.braking_acceleration`), counted as ``orca_fallbacks``.
* **Heterogeneous ``a_max``**: each vehicle's speed disc and projection use its own bound;
  ORCA's half-half split of responsibility is kept.

``threats`` is the number of the vehicle's ORCA half-planes that its preferred velocity
violates (the constraints that cut it), as returned by the library. ``active`` is exactly
"the applied acceleration differs from the projected nominal".

Every swarm of the batch gets its own RVO2 simulator (a loop over batch rows, not pairs;
RVO2 finds neighbours with its own kd-tree). On received views (:func:`orca_view_law`) each
receiver gets one holding itself and its candidate neighbours only, and RVO2 solves the
receiver alone: the same output as the receiver's row of its view solved as a swarm, at
the cost of one vehicle instead of N.
"""

from __future__ import annotations

import numpy as np

from ca_env.dynamics import braking_acceleration, project_to_disk
from shield.result import CapsuleRegions, ShieldResult

#: The extra that installs this law's library.
EXTRA = "peers"
_NO_REGIONS = CapsuleRegions.empty()


def import_pyrvo():
    """The ``pyrvo`` module, or an ``ImportError`` that names the extra to install."""
    try:
        import pyrvo
    except ImportError as error:
        raise ImportError(f"shield law 'orca' needs the RVO2 binding pyrvo: pip install \"quadswarm-shield[{EXTRA}]\" "
                          f"({error})") from error
    return pyrvo


def orca_law(
    positions,
    velocities,
    nominal_accelerations,
    *,
    d_min,
    a_max,
    dt,
    margin: float = 0.1,
    time_horizon: float = 3.0,
    neighbor_dist: float = 15.0,
    max_neighbors: int = 10,
) -> ShieldResult:
    """ORCA (module docstring) for any N and leading batch shape.

    Args:
        positions, velocities, nominal_accelerations: ``(..., N, 2)`` m, m/s, m/s^2.
        d_min: minimum separation, m.
        a_max: ``(..., N)`` acceleration bound, m/s^2.
        dt: control period, s (also RVO2's time step).
        margin: radius margin, m: ORCA radius ``d_min / 2 + margin``.
        time_horizon: ORCA's time horizon tau, s (paper Sec. 4).
        neighbor_dist: neighbours farther than this (centre to centre, m) are ignored.
        max_neighbors: at most this many nearest neighbours per vehicle.

    Returns:
        :class:`ShieldResult` with counters ``orca_projection_binds`` and
        ``orca_fallbacks`` (``(..., N)`` int, 1 where it happened this step).

    Raises:
        ImportError: ``pyrvo`` is missing (the message names the extra).
    """
    pyrvo = import_pyrvo()
    shape = positions.shape
    n = shape[-2]
    positions = positions.reshape(-1, n, 2)
    velocities = velocities.reshape(-1, n, 2)
    a_max = np.broadcast_to(np.asarray(a_max, dtype=float), shape[:-1]).reshape(-1, n)
    nominal = project_to_disk(nominal_accelerations.reshape(-1, n, 2), a_max)
    preferred = velocities + nominal * dt
    max_speed = _max_speed(velocities, a_max, dt)
    relative = positions - positions.mean(axis=-2, keepdims=True)
    radius = 0.5 * d_min + margin
    new_velocity = np.empty_like(velocities)
    threats = np.zeros(nominal.shape[:-1], dtype=np.int64)
    for b in range(positions.shape[0]):
        simulator = pyrvo.RVOSimulator()
        simulator.set_time_step(float(dt))
        p, v, w, s = relative[b].tolist(), velocities[b].tolist(), preferred[b].tolist(), max_speed[b].tolist()
        for i in range(n):
            simulator.add_agent(p[i], float(neighbor_dist), int(max_neighbors), float(time_horizon),
                                float(time_horizon), float(radius), s[i], v[i])
            simulator.set_agent_pref_velocity(i, w[i])
        simulator.do_step()
        for i in range(n):
            new_velocity[b, i], threats[b, i] = _agent_output(simulator, i, w[i])
    applied, active, binds, fallbacks = _accelerations(new_velocity, preferred, velocities, nominal, a_max, dt)
    vehicles = shape[:-1]
    counters = {"orca_projection_binds": binds.reshape(vehicles).astype(np.int64),
                "orca_fallbacks": fallbacks.reshape(vehicles).astype(np.int64)}
    return ShieldResult(applied.reshape(shape), active.reshape(vehicles), threats.reshape(vehicles),
                        nominal.reshape(shape), _NO_REGIONS, counters=counters)


def _max_speed(velocities: np.ndarray, a_max: np.ndarray, dt: float) -> np.ndarray:
    """``(..., N)`` m/s: the smallest origin-centred disc holding the one-step reachable velocities; the relative
    slack keeps float32 rounding of ``|v_pref|`` from touching it."""
    return (np.linalg.norm(velocities, axis=-1) + a_max * dt) * (1.0 + 1e-5) + 1e-6


def _agent_output(simulator, i: int, preferred: list) -> tuple[tuple[float, float], int]:
    """Agent ``i``'s new velocity after ``do_step`` and the number of its ORCA half-planes that its preferred
    velocity ``(wx, wy)`` violates."""
    velocity = simulator.get_agent_velocity(i)
    wx, wy = preferred
    cuts = 0
    for k in range(simulator.get_agent_num_orca_lines(i)):
        (dx, dy), (px, py) = simulator.get_agent_orca_line(i, k)
        # RVO2's own test of a violated half-plane: det(direction, point - v) > 0.
        cuts += dx * (py - wy) - dy * (px - wx) > 0.0
    return (velocity.x, velocity.y), cuts


def _accelerations(new_velocity, preferred, velocities, nominal, a_max, dt):
    """The applied accelerations from RVO2's velocities (module docstring), each array ``(..., 2)`` or ``(...)``.

    Returns:
        ``(applied (..., 2) m/s^2, active, binds, fallbacks)``, the last three ``(...)`` bool.
    """
    unchanged = np.all(new_velocity == preferred.astype(np.float32), axis=-1)
    finite = np.all(np.isfinite(new_velocity), axis=-1)
    with np.errstate(over="ignore", invalid="ignore"):
        wanted = (np.where(finite[..., None], new_velocity, velocities) - velocities) / dt
    wanted = np.where(np.isfinite(wanted), wanted, 0.0)
    applied = project_to_disk(wanted, a_max)
    binds = finite & ~unchanged & (np.linalg.norm(wanted, axis=-1) > a_max)
    applied = np.where(unchanged[..., None], nominal, applied)
    applied = np.where(finite[..., None], applied, braking_acceleration(velocities, a_max, dt))
    active = np.any(applied != nominal, axis=-1)
    return applied, active, binds, ~finite


#: Relative slack on the neighbour set a receiver hands RVO2 (:func:`orca_view_law`): float32 rounding of the
#: positions and of RVO2's squared distances is below 1e-6 of the scene's size, so a vehicle that RVO2 could rank
#: among the nearest within ``neighbor_dist`` is never left out; one more vehicle costs a little time, nothing else.
_NEIGHBOR_SLACK = 1e-5


def orca_view_law(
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
    margin: float = 0.1,
    time_horizon: float = 3.0,
    neighbor_dist: float = 15.0,
    max_neighbors: int = 10,
) -> ShieldResult:
    """:func:`orca_law` where each vehicle decides from its own received view (``LawSpec.view_law``).

    Row ``(b, i)`` is vehicle i's output of :func:`orca_law` on the swarm of i's view (what i holds of
    the others, its own state exact), as :meth:`shield.Shield.filter_view` computes it for a law without a
    view law, but RVO2 solves only vehicle i: its simulator holds vehicle i and the vehicles of the view
    that RVO2 can count among i's ``max_neighbors`` nearest within ``neighbor_dist`` (a superset by a
    relative slack of 1e-5), and those others search no neighbours of their own. Positions are taken
    relative to the mean of the whole view, as there, so RVO2's float32 inputs are the same and the
    output is the same to the bit, except where two of i's candidates tie in float32 at the edge of its
    neighbour set (RVO2 keeps the one its kd-tree meets first, and the trees differ).

    Messages are taken as exact current states, as before: ``ages``, ``position_noise``,
    ``velocity_noise`` and ``compensate`` are accepted (the view law's signature) and unused.

    Args:
        positions, velocities: ``(B, N, N, 2)`` m, m/s, ``[b, i, j]`` what i holds of j.
        ages: ``(B, N, N)`` s (unused).
        nominal_accelerations: ``(B, N, 2)`` m/s^2.
        d_min, a_max ``(B, N)``, dt, and the options: as :func:`orca_law`.

    Returns:
        :class:`ShieldResult` over ``(B, N)``, with :func:`orca_law`'s counters.

    Raises:
        ImportError: ``pyrvo`` is missing (the message names the extra).
    """
    pyrvo = import_pyrvo()
    positions = np.ascontiguousarray(positions, dtype=float)
    velocities = np.ascontiguousarray(velocities, dtype=float)
    b, n = positions.shape[:2]
    diagonal = np.arange(n)
    a = np.broadcast_to(np.asarray(a_max, dtype=float), (b, n))
    nominal = project_to_disk(np.asarray(nominal_accelerations, dtype=float), a)
    own_v = velocities[:, diagonal, diagonal]  # (B, N, 2)
    preferred = own_v + nominal * dt
    max_speed = _max_speed(velocities, a[:, None, :], dt)  # (B, N, N): each view's vehicles, as orca_law has them
    relative = positions - positions.reshape(b * n, n, 2).mean(axis=-2, keepdims=True).reshape(b, n, 1, 2)
    offsets = relative - relative[:, diagonal, diagonal][:, :, None, :]
    distances = np.sqrt(np.sum(offsets * offsets, axis=-1))  # (B, N, N), 0 on the diagonal
    distances[:, diagonal, diagonal] = np.inf
    scale = np.max(np.abs(relative), axis=(-2, -1))  # (B, N): the view's extent about its mean, m
    radius = 0.5 * d_min + margin
    new_velocity = np.empty((b, n, 2))
    threats = np.zeros((b, n), dtype=np.int64)
    k = int(max_neighbors)
    for c in range(b):
        for i in range(n):
            row = distances[c, i]
            slack = _NEIGHBOR_SLACK * (scale[c, i] + float(neighbor_dist))
            near = np.flatnonzero(row <= float(neighbor_dist) + slack) if k > 0 else np.zeros(0, dtype=np.intp)
            if near.size > k:
                edge = np.partition(row[near], k - 1)[k - 1]  # the k-th nearest candidate
                near = near[row[near] <= edge + slack]
            simulator = pyrvo.RVOSimulator()
            simulator.set_time_step(float(dt))
            p, v, s = relative[c, i], velocities[c, i], max_speed[c, i]
            simulator.add_agent(p[i].tolist(), float(neighbor_dist), k, float(time_horizon), float(time_horizon),
                                float(radius), float(s[i]), v[i].tolist())
            simulator.set_agent_pref_velocity(0, preferred[c, i].tolist())
            for j in near.tolist():  # the others only stand there: no neighbours, so RVO2 solves none of them
                simulator.add_agent(p[j].tolist(), 0.0, 0, float(time_horizon), float(time_horizon), float(radius),
                                    float(s[j]), v[j].tolist())
            simulator.do_step()
            new_velocity[c, i], threats[c, i] = _agent_output(simulator, 0, preferred[c, i].tolist())
    applied, active, binds, fallbacks = _accelerations(new_velocity, preferred, own_v, nominal, a, dt)
    counters = {"orca_projection_binds": binds.astype(np.int64), "orca_fallbacks": fallbacks.astype(np.int64)}
    return ShieldResult(applied, active, threats, nominal, _NO_REGIONS, counters=counters)
