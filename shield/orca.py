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
RVO2 finds neighbours with its own kd-tree).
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
    # Smallest origin-centred disc holding the one-step reachable velocities; the relative
    # slack keeps float32 rounding of |v_pref| from touching it.
    max_speed = (np.linalg.norm(velocities, axis=-1) + a_max * dt) * (1.0 + 1e-5) + 1e-6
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
            velocity = simulator.get_agent_velocity(i)
            new_velocity[b, i] = velocity.x, velocity.y
            wx, wy = w[i]
            cuts = 0
            for k in range(simulator.get_agent_num_orca_lines(i)):
                (dx, dy), (px, py) = simulator.get_agent_orca_line(i, k)
                # RVO2's own test of a violated half-plane: det(direction, point - v) > 0.
                cuts += dx * (py - wy) - dy * (px - wx) > 0.0
            threats[b, i] = cuts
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
    vehicles = shape[:-1]
    counters = {"orca_projection_binds": binds.reshape(vehicles).astype(np.int64),
                "orca_fallbacks": (~finite).reshape(vehicles).astype(np.int64)}
    return ShieldResult(applied.reshape(shape), active.reshape(vehicles), threats.reshape(vehicles),
                        nominal.reshape(shape), _NO_REGIONS, counters=counters)
