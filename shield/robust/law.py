"""The robust law's entry point on exact states, :func:`robust_law`, and the per-receiver form
:func:`run_law` that :func:`shield.robust.robust_view_law` calls: the options checked, the nominal input
projected and speed-limited, then one certificate (:data:`CERTIFICATE`) decides (docs/robust-law.md).
"""

from __future__ import annotations

import numpy as np

from ca_env.dynamics import project_to_disk, speed_limited
from shield.result import ShieldResult
from shield.robust import compiled
from shield.robust.options import (DEFAULT_CERTIFICATE, FAN, POSITION_RANGE, SLACK, Certificate, RobustOptions,
                                   check_positions, flat_limit, flat_mask, refusing_removed)
from shield.robust.primitives import as_complex
from shield.robust.regions import NO_REGIONS, CorridorRegions
from shield.robust.stopping import State, StoppingCertificate
from shield.robust.timed import MAX_BRAKING_STEPS, TimedCertificate

#: The certificates by name (:data:`shield.robust.options.CERTIFICATES`), each a
#: :class:`shield.robust.options.Certificate`.
CERTIFICATE: dict[str, Certificate] = {certificate.name: certificate
                                        for certificate in (StoppingCertificate(), TimedCertificate())}


@refusing_removed
def robust_law(
    positions,
    velocities,
    nominal_accelerations,
    *,
    d_min,
    a_max,
    dt,
    turn: float = np.pi / 2,
    keep_moving: bool = True,
    creep_speed: float = 0.3,
    recover_speed: float = 0.5,
    v_max: float | None = None,
    separate: bool = False,
    separate_moving: bool = False,
    non_cooperative=None,
    engine: str = "numpy",
    certificate: str = DEFAULT_CERTIFICATE,
    ground: float | None = None,
    v_max_z: float | None = None,
) -> ShieldResult:
    """The robust law (docs/robust-law.md) for any N and leading batch shape.

    Args:
        positions, velocities, nominal_accelerations: ``(..., N, D)`` m, m/s, m/s^2, D = 2 (the plane) or 3
            (space: docs/robust-law.md, "In D dimensions"; either certificate, ``separate`` and ``separate_moving`` under either, and non-cooperative vehicles under either); positions within
            :data:`shield.robust.options.POSITION_RANGE` of the origin (beyond it ``ValueError``: the slack no longer covers rounding).
        d_min: m.
        a_max: ``(..., N)`` m/s^2.
        dt: control period, s.
        turn: clockwise angle (rad) between the nominal direction and the input an
            overriding vehicle aims for; 0 aims at the nominal itself (to study deadlock).
        keep_moving: prefer any certified moving candidate to coasting or braking, so
            that a vehicle boxed in at rest backs out instead of waiting for ever.
        creep_speed: m/s; a threatened vehicle slower than this follows the right-of-way
            rule even when its nominal input is certified (0 disables).
        recover_speed: m/s (> 0), the away speed that a vehicle of a pair outside the
            invariant builds up to while it recovers (docs/robust-law.md, "Recovery").
        v_max: the env's speed limit, m/s, or None (docs/robust-law.md, "Speed limit"): a
            scalar, or one value per vehicle (last axis N, broadcasting to ``(..., N)``: a sequence of another
            length, one value for N > 1 included, is refused, not broadcast); the law certifies
            each vehicle's inputs as :func:`ca_env.dynamics.speed_limited` makes them under its
            own limit.
        separate: a vehicle at rest may also take an input that moves it straight away from
            everything a threat's stopping segment can be (docs/robust-law.md, "Separating from
            rest"); off by default (the law's outputs as before). Under either certificate (the timed one's
            argument: :mod:`shield.robust.timed`, "Separating from rest"), both engines, exact states and received
            views, in the plane and in space.
        separate_moving: any vehicle, moving or not, may also take an input whose whole motion over the step and
            new stopping segment point away from everything a threat's stopping segment can be
            (:mod:`shield.separation`, which gives the argument, in D dimensions too; issue 24); off by default. Both
            engines (bit-identical), in the plane and in space, under either certificate (the timed one also asks
            the vehicle ``d_min`` from the threat's whole stopping segment: :mod:`shield.robust.timed`, "Separating
            while moving"), not with non-cooperative vehicles.
        non_cooperative: None (default: every vehicle runs the law, outputs as before), or a bool
            mask of vehicles that do not, one bool per vehicle (last axis N, broadcasting to ``(..., N)``; one
            bool marks every vehicle, a sequence of another length is refused) (docs/robust-law.md,
            "Non-cooperative vehicles"): the others treat each of them through its future ray
            ``{p + v t, t >= 0}`` with no uncertainty, and their own output is their nominal.
            Exact states only (:func:`shield.robust.robust_view_law` refuses it); not with ``separate``.
        engine: ``"numpy"`` (default, the reference) or ``"compiled"``: the same law as one
            compiled loop (:mod:`shield.robust.compiled`), several times faster, for
            every option (``separate``, ``separate_moving`` and non-cooperative vehicles included), on exact states or received views
            (:func:`shield.robust.robust_view_law`), and under ``certificate="timed"`` (:mod:`shield.robust.timed`,
            "Engines"). The two give bit-identical outputs under either certificate (one set of scalar
            primitives, one tie-break: :mod:`shield.robust.compiled`, "One source"; :mod:`shield.robust.timed`,
            "One source").
        certificate: ``"timed"`` (default since 2026-12-24, commit 8aa497a; before, ``"stopping"``) or ``"stopping"``, the
            stopping corridors above (:mod:`shield.robust.stopping`; the law's regions, ``ShieldResult.regions``,
            are its corridors; under ``"timed"`` there are none). ``"timed"``: the weaker, time-aware invariant "if
            both brake from now on, they stay d_min apart" with its own certificate and safety argument
            (:mod:`shield.robust.timed`; less correction and fewer deadlocks on the leaderboard), for exact
            states and received views (:func:`shield.robust.robust_view_law`) with the options ``turn``, ``keep_moving``,
            ``creep_speed``, ``recover_speed``, ``v_max``, ``separate``, ``separate_moving``, ``v_max_z`` and ``engine``, in the
            plane and in space (:mod:`shield.robust.timed`, "In D dimensions", "The ground plane"), and
            ``non_cooperative`` on exact states (in the plane and in space), each such vehicle taken to keep its velocity
            (:mod:`shield.robust.timed`, "Non-cooperative vehicles"); it
            recovers as the stopping one does, at the same threshold (:mod:`shield.robust.timed`, "Recovery").
        ground: None (default: no ground), or the altitude of a ground plane, m (dim 3 only; the plane refuses it):
            every vehicle's centre stays at ``z >= ground`` (docs/robust-law.md, "In D dimensions", "The ground
            plane"). An input is certified only if the vehicle's step and its stopping segment after it stay at or
            above the plane (:func:`shield.robust.compiled.ground_clear_kernel`), threatened or not; else the vehicle
            takes a candidate that passes, or brakes. Safety, by induction as for pairs: if a vehicle's stopping
            segment is above the plane, a certified input keeps its step and its new segment above it, and braking
            keeps it on that segment, whose sub-segment is the new one. So braking is always a safe fallback. From a
            start where every stopping segment is at or above the plane (:func:`shield.robust.below_ground` finds
            none) no vehicle's centre goes below it at any time, and the pair claim holds as before
            (:func:`shield.robust.compensated_claim`, condition 9). A vehicle whose stopping segment dips below the
            plane recovers upward: while it falls, straight up at full authority. Both engines, exact states and
            received views (own state exact: no noise margin).
        v_max_z: None (default: the ball ``|v| <= v_max``), or the env's vertical speed limit, m/s (dim 3 only;
            either certificate, exact states and received views: :mod:`shield.robust.timed`, "A vertical speed
            limit"): the law certifies
            each input as :func:`ca_env.dynamics.speed_limited` flies it under the cylinder ``|v_xy| <= v_max``,
            ``|v_z| <= v_max_z`` (docs/robust-law.md, "A vertical speed limit").

    The options of :data:`shield.robust.options.REMOVED_OPTIONS` raise ``ValueError`` saying they were removed.

    Returns:
        :class:`ShieldResult` with ``accelerations`` ``(..., N, D)``, ``active``,
        ``engaged`` and ``threats`` ``(..., N)``, and the corridors as ``regions``.
    """
    return run_law(positions, velocities, nominal_accelerations, d_min=d_min, a_max=a_max, dt=dt, turn=turn,
                   keep_moving=keep_moving, creep_speed=creep_speed, recover_speed=recover_speed, v_max=v_max,
                   separate=separate, separate_moving=separate_moving, non_cooperative=non_cooperative, engine=engine,
                   certificate=certificate, ground=ground, v_max_z=v_max_z)



def run_law(positions, velocities, nominal_accelerations, *, d_min, a_max, dt, turn, keep_moving, creep_speed,
            recover_speed, v_max, separate=False, separate_moving=False, owners=None, blur=None, rho_speed=None, radii=None,
            non_cooperative=None, engine="numpy", certificate=DEFAULT_CERTIFICATE, ground=None, v_max_z=None) -> ShieldResult:
    """:func:`robust_law`, and its per-receiver form (:func:`shield.robust.robust_view_law`).

    Args:
        owners: ``(R,)`` flat indices, one per batch row: only that vehicle's output is
            wanted in its row (the row is its receiver's view), so only pairs with it are
            formed; None: every vehicle of every row.
        blur: ``(M,)`` flat, m: how far each vehicle's true corridor and stopping segment
            can lie from those drawn from its (believed) state (0 for exact states).
        rho_speed: ``(M,)`` flat, m/s: the largest speed each vehicle may have, for ``rho``.
        radii: ``(r_p, r_v)``, each ``(M,)`` flat (m, m/s): the sets of :func:`shield.robust.neighbour_sets` around
            each believed state, which ``certificate="timed"`` widens by itself (:mod:`shield.robust.timed`); None for exact states.
        non_cooperative: :func:`robust_law`'s option (exact states only: not with ``owners``).
        ground: :func:`robust_law`'s option; each receiver row's own vehicle keeps it (its own state is exact).
    """
    shape = positions.shape
    dim = shape[-1] if positions.ndim >= 2 else 0
    if dim not in (2, 3) or velocities.shape != shape or nominal_accelerations.shape != shape:
        raise ValueError(f"robust law: positions, velocities and nominal_accelerations must have one shape (..., N, D) "
                         f"with D = 2 or 3, got {shape}, {np.shape(velocities)}, {np.shape(nominal_accelerations)}")
    if (dim == 2 and engine == "compiled" and certificate == "timed" and ground is None and v_max_z is None
            and v_max is None and non_cooperative is None and owners is None and blur is None and rho_speed is None
            and radii is None and shape[-2] >= 2):
        # The default law's common case under the timed certificate (exact states, no speed limit, no
        # non-cooperative vehicles) as one compiled call: the same steps as below, bit for bit (RobustOptions and
        # the checks below cannot refuse these options; they are not built, which the call's time shows).
        return _planar_timed(positions, velocities, nominal_accelerations, a_max, turn, keep_moving, creep_speed,
                             recover_speed, separate, separate_moving, d_min, dt)
    options = RobustOptions(turn=turn, keep_moving=keep_moving, creep_speed=creep_speed, recover_speed=recover_speed,
                            separate=separate, separate_moving=separate_moving, engine=engine, certificate=certificate,
                            ground=ground, v_max_z=v_max_z)
    if (dim == 2 and options.engine == "compiled" and options.certificate == "stopping" and options.ground is None
            and options.v_max_z is None and v_max is None and non_cooperative is None and owners is None and blur is None and rho_speed is None
            and shape[-2] >= 2):
        # The default law's common case (exact states, no speed limit, no non-cooperative vehicles) as one compiled
        # call: the same steps as below, bit for bit (the checks below cannot refuse these options).
        return _planar_stopping(positions, velocities, nominal_accelerations, a_max, options, d_min, dt)
    check_positions(positions)
    v_max = flat_limit(v_max, shape[:-1])
    free = flat_mask(non_cooperative, shape[:-1])  # non-cooperative vehicles, or None
    options.check_dim(dim, free is not None)
    options.check_coverage(free is not None)
    n = shape[-2]
    a_max = np.asarray(a_max, dtype=float)
    a_max = (a_max if a_max.shape == shape[:-1] else np.broadcast_to(a_max, shape[:-1])).reshape(-1)
    # In the plane points are complex x + iy: one numpy call per vector operation. In space they are real (M, 3)
    # vectors (shield.robust.primitives.SPACE).
    if dim == 2:
        position = as_complex(positions.reshape(-1, 2))
        velocity = as_complex(velocities.reshape(-1, 2))
        proposed = as_complex(nominal_accelerations.reshape(-1, 2))
    else:
        position, velocity, proposed = (np.ascontiguousarray(values, dtype=float).reshape(-1, dim)
                                        for values in (positions, velocities, nominal_accelerations))
    proposed = speed_limited(velocity, project_to_disk(proposed, a_max), v_max, a_max, dt, options.v_max_z)
    steer = proposed  # the input the law certifies as the vehicle's own: its nominal, projected and limited
    if n < 2 and (options.ground is None or n == 0):  # no pairs and no ground: every input passes
        result, regions = steer.copy(), NO_REGIONS
        active, threats = np.zeros(position.shape[0], dtype=bool), np.zeros(position.shape[0], dtype=np.int64)
    else:
        result, active, threats, regions = CERTIFICATE[certificate].decide(
            position, velocity, steer, a_max, v_max, n, d_min=d_min, dt=dt, options=options, free=free,
            owners=owners, blur=blur, rho_speed=rho_speed, radii=radii)
    as_vectors = lambda values: values.view(float).reshape(shape)  # noqa: E731
    # `active` is exactly "applied differs from the nominal"; `engaged` is where the
    # switching rule chose the input (it may have chosen the nominal itself).
    overridden = ((result != proposed) if dim == 2 else (result != proposed).any(axis=-1)).reshape(shape[:-1])
    return ShieldResult(as_vectors(result), overridden, threats.reshape(shape[:-1]), as_vectors(proposed),
                        regions, engaged=active.reshape(shape[:-1]))


def _planar_stopping(positions, velocities, nominal_accelerations, a_max, options: RobustOptions, d_min, dt
                     ) -> ShieldResult:
    """:func:`run_law` for the stopping certificate on the compiled engine in the plane, on exact states without
    ``v_max`` and non-cooperative vehicles (``positions`` ``(..., N, 2)``, N >= 2):
    :func:`shield.robust.compiled.planar_law` does the positions' check, the projection, the loop and the comparison
    in one call; the result is what the general path gives, bit for bit."""
    shape = positions.shape
    vehicles = shape[:-1]
    a_max = np.asarray(a_max, dtype=float)
    a_max = (a_max if a_max.shape == vehicles else np.broadcast_to(a_max, vehicles)).reshape(-1)
    n = shape[-2]
    (worst, result, steer, overridden, active, threats, k, l, coast_end, corridor_end, rho, position,
     velocity) = compiled.planar_law(
        positions.reshape(-1, 2), velocities.reshape(-1, 2), nominal_accelerations.reshape(-1, 2), a_max, n,
        d_min=d_min, dt=dt, turn=options.turn, keep_moving=options.keep_moving, creep_speed=options.creep_speed,
        recover_speed=options.recover_speed, fan=FAN, slack=SLACK, separate=options.separate,
        separate_moving=options.separate_moving, position_range=POSITION_RANGE)
    if not worst <= POSITION_RANGE:
        check_positions(positions)  # raises, naming the positions (the loop computed nothing)
        raise AssertionError("check_positions accepted positions beyond POSITION_RANGE")  # pragma: no cover
    regions = NO_REGIONS
    if k.size:
        regions = CorridorRegions(State(position, velocity, coast_end, corridor_end, a_max, rho), k, l, threats, n, d_min)
    return ShieldResult(result.view(float).reshape(shape), overridden.reshape(vehicles), threats.reshape(vehicles),
                        steer.view(float).reshape(shape), regions, engaged=active.reshape(vehicles))


def _planar_timed(positions, velocities, nominal_accelerations, a_max, turn, keep_moving, creep_speed, recover_speed,
                  separate, separate_moving, d_min, dt) -> ShieldResult:
    """:func:`run_law` for the timed certificate on the compiled engine in the plane, on exact states without
    ``v_max`` and non-cooperative vehicles (``positions`` ``(..., N, 2)``, N >= 2), as :func:`_planar_stopping` is for
    the stopping one: :func:`shield.robust.compiled.planar_timed_law` does the positions' check, the projection, the
    rule and the comparison in one call; the result is what the general path gives, bit for bit."""
    shape = positions.shape
    vehicles = shape[:-1]
    a_max = np.asarray(a_max, dtype=float)
    a_max = (a_max if a_max.shape == vehicles else np.broadcast_to(a_max, vehicles)).reshape(-1)
    worst, result, steer, changed, threats = compiled.planar_timed_law(
        positions.reshape(-1, 2), velocities.reshape(-1, 2), nominal_accelerations.reshape(-1, 2), a_max, shape[-2],
        d_min=d_min, dt=dt, turn=turn, keep_moving=keep_moving, creep_speed=creep_speed, recover_speed=recover_speed,
        fan=FAN, slack=SLACK, separate=separate, separate_moving=separate_moving, max_steps=MAX_BRAKING_STEPS,
        position_range=POSITION_RANGE)
    if not worst <= POSITION_RANGE:
        check_positions(positions)  # raises, naming the positions (the rule computed nothing)
        raise AssertionError("check_positions accepted positions beyond POSITION_RANGE")  # pragma: no cover
    overridden = changed.reshape(vehicles)
    return ShieldResult(result.view(float).reshape(shape), overridden, threats.reshape(vehicles),
                        steer.view(float).reshape(shape), NO_REGIONS, engaged=overridden.copy())
