"""The robust law's stopping-corridor certificate, ``certificate="stopping"`` (the default until 2026-12-24, commit 8aa497a;
docs/robust-law.md): its invariant ``S`` and start condition (:func:`certified_start`), the certificate's clearances, and the switching rule on top of it
(:class:`StoppingCertificate`), in numpy; ``engine="compiled"`` runs the same steps as one loop
(:func:`shield.robust.compiled.compiled_law`).

Every formula is one of the law's scalar primitives, called through its ufunc
(:data:`shield.robust.primitives.PRIMITIVE`), so the two engines round alike and give bit-identical outputs.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ca_env.config import A_MAX_RANGE, D_MIN_RANGE, DT_RANGE, VELOCITY_LIMIT, Range, real_array, within_bound
from shield.geometry import pair_mask
from shield.robust import compiled
from shield.robust.options import (FAN, FAN_SPACE, SLACK, Decision, RobustOptions, aim_coefficients, check_positions,
                                   checked_ground, flat_mask, per_vehicle)
from shield.robust.primitives import (PLANE, PRIMITIVE, SPACE, Points, as_complex, candidate_table, direction,
                                      keeps_ground, points_of, recovery_accepts, rescue_column, right_of_way_heading,
                                      segment_distance, stopping_length, tie_break, uncertainty_radius)
from shield.robust.regions import NO_REGIONS, CorridorRegions


def _stopping_segments(positions, velocities, a_max, dt):
    """``(start, end)``: the ends of every vehicle's stopping segment, complex ``(..., N)`` in the plane, real
    ``(..., N, 3)`` in space."""
    positions = np.asarray(positions, dtype=float)
    a_max = np.broadcast_to(np.asarray(a_max, dtype=float), positions.shape[:-1])
    if positions.shape[-1] == 3:
        velocity = np.asarray(velocities, dtype=float)
        length = stopping_length(SPACE["modulus"](velocity), a_max, dt)
        return positions, SPACE["segment_end"](positions, velocity, length)
    start = as_complex(positions)
    velocity = as_complex(np.asarray(velocities, dtype=float))
    speed = np.abs(velocity)
    return start, start + velocity * (stopping_length(speed, a_max, dt) / np.maximum(speed, 1e-300))


def stopping_gaps(positions, velocities, *, a_max, dt) -> np.ndarray:
    """``(..., N, N)`` distances between the vehicles' stopping segments, m (``inf`` on the diagonal).

    The stopping segment of vehicle i is ``[p_i, p_i + v_i/|v_i| l(v_i)]`` with
    :func:`stopping_length`: where sampled braking at full authority can take it.

    Args:
        positions, velocities: ``(..., N, D)`` m, m/s, D = 2 or 3.
        a_max: scalar or ``(..., N)`` m/s^2.
        dt: control period, s.
    """
    start, end = _stopping_segments(positions, velocities, a_max, dt)
    points = points_of(start)
    core = (slice(None),) * points.core
    rows, columns = (Ellipsis, slice(None), None) + core, (Ellipsis, None, slice(None)) + core
    gaps = points["segment_distance"](start[rows], end[rows], start[columns], end[columns])
    n = gaps.shape[-1]
    gaps[..., np.arange(n), np.arange(n)] = np.inf
    return gaps


def uncertified_pairs(positions, velocities, *, d_min, a_max, dt, non_cooperative=None):
    """The pairs outside the start condition of :func:`certified_start`, found without an ``N x N`` array.

    The pairs whose stopping segments can be closer than ``d_min`` are among those with
    ``|p_k - p_l| < d_min + l_k + l_l`` (``l`` the segments' lengths), which the law's own sweep
    finds (:func:`candidate_pairs`); their segment distance is then tested both ways round, as
    :func:`stopping_gaps` computes entries ``[k, l]`` and ``[l, k]``. With ``non_cooperative``
    (rays, which have no length bound) the gaps come from :func:`course_gaps`.

    Args:
        positions, velocities: ``(..., N, D)`` m, m/s, D = 2 or 3.
        d_min: m.
        a_max: scalar or ``(..., N)`` m/s^2.
        dt: control period, s.
        non_cooperative: as in :func:`certified_start`.

    Returns:
        ``(copy, i, j)`` int64 arrays sorted by ``(copy, i, j)``, ``i < j``: ``copy`` indexes the
        flattened batch axes (``0`` without them).

    Raises:
        ValueError: naming the argument, for arrays of the wrong shape (``a_max`` and ``non_cooperative``: a scalar
            or one value per vehicle), NaN or infinite values, positions beyond :data:`POSITION_RANGE` (where the
            claim does not hold), or ``d_min``, ``a_max``, ``dt`` outside the model's ranges.
    """
    positions, velocities, a_max = _checked_states("uncertified_pairs", positions, velocities, d_min, a_max, dt,
                                                   non_cooperative)
    n = positions.shape[-2]
    if non_cooperative is not None and np.any(non_cooperative):
        failing = course_gaps(positions, velocities, non_cooperative, a_max=a_max, dt=dt).reshape(-1, n, n) < d_min
        copy, i, j = np.nonzero(np.triu(failing | failing.transpose(0, 2, 1), 1))
        return copy.astype(np.int64), i.astype(np.int64), j.astype(np.int64)
    dim = positions.shape[-1]
    start, end = (part.reshape((-1,) if dim == 2 else (-1, dim))
                  for part in _stopping_segments(positions, velocities, a_max, dt))
    points = points_of(start)
    segment_distance = points["segment_distance"]
    length = np.abs(end - start) if dim == 2 else points["modulus"](end - start)
    copies = start.shape[0] // n if n else 0
    # The reach grows by a relative 1e-9 so that rounding in the sweep's test cannot drop a pair.
    reach = length * (1.0 + 1e-9) + 1e-9
    k, l = candidate_pairs(start, reach, np.repeat(np.arange(copies), n) if copies > 1 else None, d_min)
    k, l = np.minimum(k, l), np.maximum(k, l)
    failing = (segment_distance(start[k], end[k], start[l], end[l]) < d_min) | (
        segment_distance(start[l], end[l], start[k], end[k]) < d_min)
    k, l = k[failing], l[failing]
    order = np.lexsort((l, k))
    k, l = k[order], l[order]
    return k // n, k % n, l % n


def certified_start(positions, velocities, *, d_min, a_max, dt, non_cooperative=None) -> np.ndarray:
    """The start condition the robust law's safety claim needs, pair by pair.

    True where the two vehicles' stopping segments (:func:`stopping_gaps`) are at least
    ``d_min`` apart: the invariant ``S`` of docs/robust-law.md. From a state where every
    pair is certified, every vehicle running this law, no pair comes closer than ``d_min``
    at any time. Vehicles at rest are certified exactly when they are ``d_min`` apart.
    The pairs that fail come from :func:`uncertified_pairs` (which at swarm scale is what
    :func:`ca_env.episode.check_starts` calls, through :meth:`shield.Shield.uncertified_pairs`).

    Args:
        positions, velocities: ``(..., N, D)`` m, m/s, D = 2 or 3.
        d_min: m.
        a_max: scalar or ``(..., N)`` m/s^2.
        dt: control period, s.
        non_cooperative: the law's option of that name (docs/robust-law.md, "Non-cooperative vehicles"):
            with it, :func:`course_gaps` replaces :func:`stopping_gaps`.

    Returns:
        ``(..., N, N)`` bool, symmetric, True on the diagonal.

    Raises:
        ValueError: as :func:`uncertified_pairs`.
    """
    positions = _checked_states("certified_start", positions, velocities, d_min, a_max, dt, non_cooperative)[0]
    return pair_mask(positions.shape[:-2], positions.shape[-2], uncertified_pairs(
        positions, velocities, d_min=d_min, a_max=a_max, dt=dt, non_cooperative=non_cooperative))


def below_ground(positions, velocities, *, ground, a_max, dt) -> np.ndarray:
    """The vehicles outside the ground's start condition: those whose stopping segment dips below the plane
    ``z = ground`` (its lowest point, an end, below ``ground``; docs/robust-law.md, "The ground plane").

    From a start where no vehicle is below ground (and every pair is certified, :func:`certified_start`), every
    vehicle running the law with the option ``ground``, no vehicle's centre goes below the plane at any time.
    Vehicles at rest meet it exactly when they are at or above the plane.

    Args:
        positions, velocities: ``(..., N, 3)`` m, m/s.
        ground: the plane's altitude, m (finite, within :data:`shield.robust.POSITION_RANGE` of 0).
        a_max: scalar or ``(..., N)`` m/s^2.
        dt: control period, s.

    Returns:
        ``(..., N)`` bool, True where the vehicle is outside the condition.

    Raises:
        ValueError: naming the argument, as :func:`uncertified_pairs`, for positions that are not 3-D, or for a
            ``ground`` that is not a finite altitude within the range.
    """
    positions, velocities, a_max = _checked_states("below_ground", positions, velocities, 1.0, a_max, dt, None)
    if positions.shape[-1] != 3:
        raise ValueError(f"below_ground: positions must have shape (..., N, 3) (the plane z = ground is in space), "
                         f"got {positions.shape}")
    if ground is None:
        raise ValueError("below_ground: ground must be an altitude, m, got None")
    ground = checked_ground(ground, "below_ground")
    start, end = _stopping_segments(positions, velocities, a_max, dt)
    return np.minimum(start[..., 2], end[..., 2]) < ground


def _checked_states(where: str, positions, velocities, d_min, a_max, dt, non_cooperative):
    """``(positions, velocities, a_max)`` as float arrays (``a_max`` a scalar or ``(..., N)``) for the start
    condition's functions, or ``ValueError`` naming the argument (:func:`uncertified_pairs`, "Raises")."""
    positions = real_array(f"{where}: positions", positions)
    velocities = real_array(f"{where}: velocities", velocities)
    if positions.ndim < 2 or positions.shape[-1] not in (2, 3):
        raise ValueError(f"{where}: positions must have shape (..., N, D) with D = 2 or 3, got {positions.shape}")
    if velocities.shape != positions.shape:
        raise ValueError(f"{where}: velocities has shape {velocities.shape}, expected {positions.shape} like positions")
    check_positions(positions)
    within_bound(f"{where}: velocities", velocities, VELOCITY_LIMIT, "m/s")
    Range(D_MIN_RANGE[0], D_MIN_RANGE[1], low_open=True, high_open=False, unit="m").check(f"{where}: d_min", d_min)
    Range(DT_RANGE[0], DT_RANGE[1], low_open=False, high_open=False, unit="s").check(f"{where}: dt", dt)
    vehicles = positions.shape[:-1]
    a_max = real_array(f"{where}: a_max", a_max)
    if a_max.ndim and vehicles[-1]:
        a_max = per_vehicle("a_max", a_max, vehicles).reshape(vehicles)
    if a_max.size and not (A_MAX_RANGE[0] <= np.min(a_max) and np.max(a_max) <= A_MAX_RANGE[1]):
        raise ValueError(f"{where}: a_max must be finite, each in [{A_MAX_RANGE[0]:g}, {A_MAX_RANGE[1]:g}] m/s^2")
    if vehicles[-1]:
        flat_mask(non_cooperative, vehicles)
    return positions, velocities, a_max


def course_gaps(positions, velocities, non_cooperative, *, a_max, dt) -> np.ndarray:
    """``(..., N, N)`` gaps, m, of the invariant against non-cooperative vehicles on known courses (``inf`` on the diagonal).

    docs/robust-law.md, "Non-cooperative vehicles": a cooperative vehicle is its stopping segment
    (:func:`stopping_gaps`), a non-cooperative one its future ray ``{p + v t, t >= 0}``. A pair of
    cooperative vehicles gets the distance between their stopping segments, a cooperative and a
    non-cooperative one the distance from the stopping segment to the ray, and two
    non-cooperative ones their closest approach at constant velocities, ``min_{t >= 0} |dp + dv t|``.

    Args:
        positions, velocities: ``(..., N, D)`` m, m/s, D = 2 or 3 (in space the same gaps with the D-dimensional
            segment distance: docs/robust-law.md, "In D dimensions").
        non_cooperative: bool mask broadcasting to ``(..., N)``.
        a_max: scalar or ``(..., N)`` m/s^2.
        dt: control period, s.
    """
    positions = np.asarray(positions, dtype=float)
    a_max = np.broadcast_to(np.asarray(a_max, dtype=float), positions.shape[:-1])
    free = np.broadcast_to(np.asarray(non_cooperative, dtype=bool), positions.shape[:-1])
    if positions.shape[-1] != 2:
        return _course_gaps_d(positions, np.asarray(velocities, dtype=float), free, a_max, dt)
    start = as_complex(positions)
    velocity = as_complex(np.asarray(velocities, dtype=float))
    speed = np.abs(velocity)
    unit = velocity / np.where(speed > 0.0, speed, 1.0)
    stop = stopping_length(speed, a_max, dt)
    # A ray's far end beyond every point of every stopping segment (and of every relative
    # start), so that distances to the drawn segment are distances to the ray.
    extent = float(np.ptp(start.real)) + float(np.ptp(start.imag)) if start.size else 0.0
    ray = extent + float(np.max(stop, initial=0.0)) + 1.0
    end = start + unit * np.where(free, ray, stop)
    gaps = segment_distance(start[..., :, None], end[..., :, None], start[..., None, :], end[..., None, :])
    relative = start[..., None, :] - start[..., :, None]
    closing = velocity[..., None, :] - velocity[..., :, None]
    rate = np.abs(closing)
    origin = np.zeros_like(relative)
    # Closest approach of two coasting vehicles: the origin's distance to the relative ray
    # (its nearest point lies within |dp| of dp, hence within the drawn length `ray`).
    approach = segment_distance(origin, origin, relative, relative + (closing / np.where(rate > 0.0, rate, 1.0)) * ray)
    both = free[..., :, None] & free[..., None, :]
    gaps = np.where(both, approach, gaps)
    n = positions.shape[-2]
    gaps[..., np.arange(n), np.arange(n)] = np.inf
    return gaps


def _course_gaps_d(positions, velocities, free, a_max, dt):
    """:func:`course_gaps` for ``(..., N, D)`` real arrays: the same segments and rays, the ray drawn past the sum of
    the coordinates' ranges (at least the positions' diameter), with the D-dimensional primitives."""
    speed = SPACE["modulus"](velocities)
    unit = velocities / np.where(speed > 0.0, speed, 1.0)[..., None]
    stop = stopping_length(speed, a_max, dt)
    extent = float(np.ptp(positions.reshape(-1, positions.shape[-1]), axis=0).sum()) if positions.size else 0.0
    ray = extent + float(np.max(stop, initial=0.0)) + 1.0
    end = positions + unit * np.where(free, ray, stop)[..., None]
    rows, columns = (Ellipsis, slice(None), None, slice(None)), (Ellipsis, None, slice(None), slice(None))
    gaps = SPACE["segment_distance"](positions[rows], end[rows], positions[columns], end[columns])
    relative = positions[columns] - positions[rows]
    closing = velocities[columns] - velocities[rows]
    rate = SPACE["modulus"](closing)
    origin = np.zeros_like(relative)
    approach = SPACE["segment_distance"](origin, origin, relative,
                                         relative + closing / np.where(rate > 0.0, rate, 1.0)[..., None] * ray)
    gaps = np.where(free[..., :, None] & free[..., None, :], approach, gaps)
    n = positions.shape[-2]
    gaps[..., np.arange(n), np.arange(n)] = np.inf
    return gaps


def candidate_pairs(position: np.ndarray, reach: np.ndarray, batch: np.ndarray | None, d_min: float):
    """Pairs ``(k, l)``, ``k != l`` in the same batch row, with ``|p_k - p_l| < d_min + reach_k + reach_l``.

    Vehicles are binned into horizontal strips one window high, each batch row in its own
    run of strips, and sorted by (strip, x): a pair closer than the window lies in one
    strip or in two adjacent ones, and within a window in x. The cost grows with the
    number of nearby pairs, not with N^2.

    Args:
        position: ``(M,)`` complex flat positions ``x + iy``, or ``(M, D)`` real ones, m.
        reach: ``(M,)`` interaction reaches, m.
        batch: ``(M,)`` batch-row index of each vehicle, or None for a single row.
        d_min: m.

    Returns:
        ``(k, l)`` index arrays, each unordered pair once.
    """
    # The sort keys and the sweep are one compiled loop (shield.robust.compiled): in numpy
    # the sweep's index arrays and gathers over every candidate cost more than the sort.
    if position.dtype.kind != "c":  # (M, D) real positions in space: the sweep on the plane, then the test in space
        return compiled.candidate_pairs_d(position, reach, batch, d_min)
    return compiled.candidate_pairs(position, reach, batch, d_min)


class State(NamedTuple):
    """The law's flat per-vehicle arrays, ``(M,)``; points are complex ``x + iy``."""

    position: np.ndarray  # m
    velocity: np.ndarray  # m/s
    coast_end: np.ndarray  # position after a step without input, m
    corridor_end: np.ndarray  # far end of the corridor W, m
    a_max: np.ndarray  # m/s^2
    rho: np.ndarray  # m


def _step_and_stop(src, inputs: np.ndarray, state: State, dt: float, points: Points = PLANE):
    """Where inputs take vehicles ``src`` over one step, and where braking then stops them.

    Args:
        src: indices into the flat arrays, broadcastable against ``inputs``.
        inputs: complex accelerations, m/s^2.

    Returns:
        ``(middle, end)``: the position after the step and the end of its stopping segment, m.
    """
    middle = points["step_end"](state.coast_end[src], inputs, dt)
    return middle, points["step_stop"](middle, state.velocity[src], inputs, state.a_max[src], dt)


def _clearances(src, dst, state: State, dt: float, d_min: float):
    """The certificate's two clearances from ``W_dst``, m: ``(during, after)`` the step.

    During the step j strays at most ``a_j dt^2 / 2`` from its corridor and i at most its
    parabola's sag ``a_i dt^2 / 8`` from the chord; from the next sample on, j may stray
    by ``rho_j``. Both carry the floating-point slack.
    """
    during = PRIMITIVE["during"](certified_gap(d_min), state.a_max[dst], state.a_max[src], dt)
    return during, certified_gap(d_min) + state.rho[dst]


def certified_gap(d_min):
    """``d_min`` plus the floating-point slack (``1e-9`` m): the distance every certificate comparison needs, and the
    one threshold of recovery: a pair whose stopping segments are closer than this recovers (docs/robust-law.md,
    "Recovery"), unless it may still be in ``S`` while closing, where braking keeps ``S``."""
    return d_min + SLACK


def _chords_clear(src, dst, middle, coast_gap, reach, during, state: State, points: Points = PLANE) -> np.ndarray:
    """Whether step chords ``[p_src, middle]`` clear ``W_dst`` by ``during``.

    Every input's step ends within ``reach = a dt^2 / 2`` of the coasting end, so its
    chord lies within that (Hausdorff) distance of the coasting chord, whose distance
    ``coast_gap`` to ``W_dst`` is known: that decides nearly every pair at once, and only
    the pairs too close to call are measured input by input.

    Args:
        src, dst, coast_gap, reach, during: ``(P,)`` per directed pair.
        middle: ``(P,)`` or ``(P, C)`` complex step ends, m.

    Returns:
        Bool broadcastable to ``middle``'s shape.
    """
    clear = coast_gap - reach >= during
    unsure = np.flatnonzero(~clear & (coast_gap + reach >= during))
    leading = points.leading(middle)
    if leading == 2:
        clear = clear[:, None]
    if unsure.size:
        clear = np.broadcast_to(clear, middle.shape[:leading]).copy()
        index = (unsure,) + (None,) * (leading - 1)
        clear[unsure] = points["segment_distance"](state.position[src[index]], middle[unsure], state.position[dst[index]],
                                                   state.corridor_end[dst[index]]) >= during[index]
    return clear


def _stop_far_end(dst, state: "State", dt: float, points: Points = PLANE):
    """The far end of vehicles ``dst``'s (believed) stopping segments, m (the primitives the compiled loop calls)."""
    velocity = state.velocity[dst]
    return points["segment_end"](state.position[dst], velocity,
                                 stopping_length(points["modulus"](velocity), state.a_max[dst], dt))


def _cone_separates(src, dst, inputs, state: "State", dt: float, blur, points: Points = PLANE) -> np.ndarray:
    """Whether vehicle ``src``'s motion cone under ``inputs`` points away from everything ``dst``'s stopping segment
    can be (option ``separate_moving``, :func:`shield.separation.cone_separates`; the primitive
    :func:`shield.robust.compiled.cone_separates_kernel`, in space ``cone_separates_d_kernel``); shapes as
    :func:`_separates`."""
    wide = points.leading(inputs) > np.ndim(src)
    lift = (lambda values: values[:, None]) if wide else (lambda values: values)  # noqa: E731
    margin = 0.0 if blur is None else lift(blur[dst])
    return points["cone_separates"](lift(state.position[src]), lift(state.velocity[src]), inputs, dt,
                                    lift(state.position[dst]), lift(_stop_far_end(dst, state, dt, points)), margin,
                                    SLACK)


def _separates(src, dst, inputs, state: "State", dt: float, blur, points: Points = PLANE) -> np.ndarray:
    """Whether vehicle ``src``, at rest, moves straight away from everything ``dst``'s stopping segment can be
    (docs/robust-law.md, "Separating from rest"; the primitive :func:`shield.robust.compiled.separates_kernel`, in
    space ``separates_d_kernel``): ``u . (p_src - q) >= blur_dst`` plus the slack for ``u = a / |a|`` and both ends
    ``q`` of ``dst``'s (believed) stopping segment. ``inputs``: points of ``points``, broadcastable against ``src``."""
    wide = points.leading(inputs) > np.ndim(src)
    lift = (lambda values: values[:, None]) if wide else (lambda values: values)  # noqa: E731
    margin = 0.0 if blur is None else lift(blur[dst])
    return points["separates"](lift(state.position[src]), inputs, lift(state.position[dst]),
                               lift(_stop_far_end(dst, state, dt, points)), margin, SLACK)


def _recovers(src, dst, inputs, state: "State", dt: float, recover_speed: float, points: Points = PLANE) -> np.ndarray:
    """Whether inputs move vehicles ``src`` away from ``dst`` fast enough (the recovery rule).

    The away speed ``w = v . u`` (``u``: unit vector from ``dst`` to ``src``) must reach
    ``min(w + a dt / 2, recover_speed)`` by the end of the step, or stay at least
    ``recover_speed`` once there; a vehicle still closing (``w < 0``) must push away at full
    authority along ``u``. Coincident vehicles take ``u = -+1`` by index order, so
    the two of a pair choose opposite directions.

    Args:
        src, dst: ``(P,)`` directed recovering pairs.
        inputs: ``(P,)`` or ``(P, C)`` complex accelerations, m/s^2.

    Returns:
        Bool of ``inputs``' shape.
    """
    return recovery_accepts(state.position[src] - state.position[dst], state.velocity[src], state.a_max[src], inputs,
                            src < dst, dt, recover_speed, SLACK, points)


def _keeps_ground(src, inputs, middle, end, state: State, dt: float, ground: float, grounding, recover_speed: float):
    """Whether inputs keep vehicles ``src`` above the ground plane ``z = ground``: the state's
    :func:`shield.robust.primitives.keeps_ground` (shared with the timed certificate)."""
    return keeps_ground(state.position, state.velocity, state.a_max, src, inputs, middle, end, dt, ground, grounding,
                        recover_speed, SLACK)


class StoppingCertificate:
    """The stopping-corridor certificate (docs/robust-law.md), ``certificate="stopping"``:
    :class:`shield.robust.options.Certificate` with the numpy engine below and the compiled loop (:func:`shield.robust.compiled.compiled_law`)."""

    name = "stopping"

    def decide(self, position, velocity, steer, a_max, v_max, n: int, *, d_min: float, dt: float,
               options: RobustOptions, free=None, owners=None, blur=None, rho_speed=None, radii=None) -> Decision:
        """The switching rule of docs/robust-law.md on the flat state (:class:`shield.robust.options.Certificate`);
        ``radii`` is not used (the corridors' ``blur`` and ``rho_speed`` carry the sets)."""
        turn, keep_moving, creep_speed = options.turn, options.keep_moving, options.creep_speed
        recover_speed, separate, separate_moving = options.recover_speed, options.separate, options.separate_moving
        ground = options.ground  # None, or the plane z = ground every vehicle keeps (dim 3; docs/robust-law.md)
        regions = NO_REGIONS
        points = points_of(position)  # complex in the plane, real (M, 3) in space
        if options.engine == "compiled" and points.dim == 3:
            # The same steps as below in space, as one compiled loop (shield.robust.compiled._law_d); the corridors
            # are not drawn in space (docs/three-d.md).
            result, active, threats, _, _ = compiled.compiled_law_d(
                position, velocity, steer, a_max, v_max, n, d_min=d_min, dt=dt,
                aim=aim_coefficients(compiled.right_of_way_turn(turn)), keep_moving=keep_moving,
                creep_speed=creep_speed, recover_speed=recover_speed, fan=FAN_SPACE, slack=SLACK, owners=owners,
                blur=blur, rho_speed=rho_speed, ground=ground, separate=separate, separate_moving=separate_moving,
                free=free, v_max_z=options.v_max_z)
            return Decision(result, active, threats, regions)
        if options.engine == "compiled":
            # The same steps as below, as one compiled loop (shield.robust.compiled).
            result, active, threats, k, l, coast_end, corridor_end, rho = compiled.compiled_law(
                position, velocity, steer, a_max, v_max, n, d_min=d_min, dt=dt, turn=turn, keep_moving=keep_moving,
                creep_speed=creep_speed, recover_speed=recover_speed, fan=FAN, slack=SLACK, owners=owners, blur=blur,
                rho_speed=rho_speed, separate=separate, separate_moving=separate_moving, free=free)
            if k.size:
                regions = CorridorRegions(State(position, velocity, coast_end, corridor_end, a_max, rho), k, l, threats,
                                          n, d_min)
            return Decision(result, active, threats, regions)
        m = position.shape[0]
        active = np.zeros(m, dtype=bool)
        threats = np.zeros(m, dtype=np.int64)
        result = steer.copy()
        # Every number from here on comes from the law's primitives (PRIMITIVE), as in the compiled loop.
        speed = points["modulus"](velocity)
        length = PRIMITIVE["corridor_length"](speed, a_max, dt)
        rho = uncertainty_radius(speed if rho_speed is None else rho_speed, a_max, dt)
        pair_reach = length + rho
        if free is not None:
            # Non-cooperative vehicles (docs/robust-law.md): the corridor is the future ray, drawn as
            # a segment of length `ray`, rho = 0. The ray's end lies farther from p_j than any point
            # of any vehicle's step or stopping segment (the positions' extent plus the largest
            # corridor and rho), so every distance to the segment equals the distance to the ray.
            ray = (compiled.ray_length if points.dim == 2 else compiled.ray_length_d)(position, pair_reach, float(d_min))
            rho = np.where(free, 0.0, rho)
            pair_reach = np.where(free, ray, pair_reach)
        if owners is None:
            k, l = candidate_pairs(position, pair_reach, np.arange(m) // n if m > n else None, d_min)
        else:
            # Receiver rows: only the pairs of each row's own vehicle, with every other of its row.
            reach = length + rho + (0.0 if blur is None else blur)
            others = (owners - owners % n)[:, None] + np.arange(n)[None, :]
            k = np.broadcast_to(owners[:, None], others.shape)
            keep = (others != k) & (points["modulus"](position[others] - position[k]) < d_min + reach[others] + reach[k])
            k, l = k[keep], others[keep]
        if k.size == 0 and ground is None:
            return Decision(result, active, threats, regions)
        corridor_end = points["segment_end"](position, velocity, length)
        if free is not None:
            corridor_end = points.where(free, points["ray_end"](position, velocity, ray), corridor_end)
        state = State(position, velocity, points["coast_end"](position, velocity, dt), corridor_end, a_max, rho)
        # Each pair's corridor gap; then, for the threat pairs only and both ways round, one
        # call measures the distances from W_j to vehicle i's coasting chord [p_i, p_i + v_i dt],
        # to that chord's end, and to the nominal input's stopping segment.
        segment_distance = points["segment_distance"]
        corridor_gap = segment_distance(position[k], state.corridor_end[k], position[l], state.corridor_end[l])
        threat = corridor_gap < d_min + rho[k] + rho[l] + (0.0 if blur is None else blur[k] + blur[l])
        if not np.count_nonzero(threat) and ground is None:
            return Decision(result, active, threats, regions)
        k, l, corridor_gap = k[threat], l[threat], corridor_gap[threat]
        src = np.concatenate([k, l])
        dst = np.concatenate([l, k])
        threats = np.bincount(src, minlength=m)
        if points.dim == 2:  # the corridors are not drawn in space (docs/three-d.md)
            regions = CorridorRegions(state, k, l, threats, n, d_min)
        middle, end = _step_and_stop(src, steer[src], state, dt, points)
        start, coast_end = position[src], state.coast_end[src]
        target, target_end = position[dst], state.corridor_end[dst]
        coast_gap, coast_end_gap, nominal_stop = segment_distance(
            np.concatenate([start, coast_end, middle]), np.concatenate([coast_end, coast_end, end]),
            np.concatenate([target, target, target]), np.concatenate([target_end, target_end, target_end]),
        ).reshape(3, -1)
        during, after = _clearances(src, dst, state, dt, d_min)
        if blur is not None:
            during, after = during + blur[dst], after + blur[dst]
        if free is not None:  # a non-cooperative j stays on its ray: no a_j dt^2 / 2 during the step (rho_j = 0 after)
            during = np.where(free[dst], PRIMITIVE["during"](certified_gap(d_min), 0.0, state.a_max[src], dt), during)
        reach = state.a_max[src] * (0.5 * dt * dt)
        # Pairs outside the invariant S recover instead of certifying (docs/robust-law.md). The
        # corridor W contains the stopping segment, so only pairs whose corridors are closer
        # than d_min can be outside S: those alone are measured.
        recovering = None  # (P,) bool over the directed threat pairs, where any pair recovers
        threshold = certified_gap(d_min)  # the certificate's, so that no pair is left between the two
        if corridor_gap.size and np.minimum.reduce(corridor_gap) < threshold:
            close = np.flatnonzero(corridor_gap < threshold)
            tk, tl = k[close], l[close]
            stop_end = points["segment_end"](position, velocity, stopping_length(speed, a_max, dt))
            broken = np.zeros(corridor_gap.size, dtype=bool)
            # With uncertain states only a pair below the threshold for every state its sets allow (the
            # true one among them) recovers.
            spread = 0.0 if blur is None else blur[tk] + blur[tl]
            gap = segment_distance(position[tk], stop_end[tk], position[tl], stop_end[tl]) + spread
            # A pair that may still be in S (gap >= d_min) keeps certifying, or braking, which keeps S, unless it is
            # exactly known (no blur) and neither vehicle closes on the other: then recovery cannot bring it closer.
            kept = gap >= d_min
            if kept.any():
                u, _ = direction(position[tk] - position[tl], 0.0, points)
                closing = (points["along"](velocity[tk], u) < -SLACK) | (points["along"](velocity[tl], u) > SLACK)
                kept &= closing | (spread > 0.0)
            broken[close] = (gap < threshold) & ~kept
            if broken.any():
                recovering = np.concatenate([broken, broken])
        # Vehicle i overrides where its nominal input fails the certificate against any threat.
        fails = (nominal_stop < after) | ~_chords_clear(src, dst, middle, coast_gap, reach, during, state, points)
        at_rest = None
        separates = _cone_separates if separate_moving else _separates
        if separate or separate_moving:
            # Exactly at rest (braking brings a vehicle exactly to rest); with separate_moving every vehicle may
            # separate (shield.separation).
            at_rest = np.ones(m, dtype=bool) if separate_moving else (
                velocity == 0.0 if points.dim == 2 else (velocity == 0.0).all(axis=-1))
            fails &= ~(at_rest[src] & separates(src, dst, steer[src], state, dt, blur, points))
        if recovering is not None:
            fails = np.where(recovering, ~_recovers(src, dst, steer[src], state, dt, recover_speed, points), fails)
        active = np.bincount(src[fails], minlength=m) > 0
        grounding = None  # (M,) bool, the vehicles that recover from the ground, with a ground
        if ground is not None:
            # Every vehicle keeps the ground, threatened or not (docs/robust-law.md, "The ground plane").
            stop_end = points["segment_end"](position, velocity, stopping_length(speed, a_max, dt))
            grounding = PRIMITIVE["ground_recovering"](position[:, 2], stop_end[:, 2], velocity[:, 2], ground, SLACK)
            everyone = np.arange(m)
            middle, end = _step_and_stop(everyone, steer, state, dt, points)
            active |= ~_keeps_ground(everyone, steer, middle, end, state, dt, ground, grounding, recover_speed)
        if creep_speed > 0:
            # Inside an avoid set and nearly at rest: follow the right-of-way rule even where the
            # nominal would pass, so that a jammed group keeps turning the same way instead of
            # being pulled back into the jam every other step.
            active |= (threats > 0) & (speed < creep_speed)
        if free is not None:
            active &= ~free  # a non-cooperative vehicle flies its nominal
        if owners is not None:
            mine = np.zeros(m, dtype=bool)
            mine[owners] = True
            active &= mine  # the other vehicles of a receiver row are beliefs, not decisions
        if not np.count_nonzero(active):
            return Decision(result, active, threats, regions)

        # Every input's step ends within `reach` of the coasting end (see _chords_clear). A
        # pair whose coasting chord, or that chord's end, is closer than this to failing rules
        # out every input: such a vehicle brakes without trying candidates.
        blocked = (coast_gap + reach < during) | (coast_end_gap + reach < after)
        if recovering is not None:
            blocked &= ~recovering
        if at_rest is not None:
            blocked &= ~at_rest[src]  # a vehicle at rest may still separate
        acting = np.flatnonzero(active)  # braking is needed only there
        brake = points.zeros(m)
        brake[acting] = points["brake"](velocity[acting], a_max[acting], dt)
        braking = active & (np.bincount(src[blocked], minlength=m) > 0)
        result[braking] = brake[braking]
        free = active & ~braking
        if not np.count_nonzero(free):
            return Decision(result, active, threats, regions)

        vehicles = np.flatnonzero(free)
        slot = np.full(m, -1)
        slot[vehicles] = np.arange(vehicles.size)
        mine = free[src]
        src, dst = src[mine], dst[mine]
        if recovering is not None:
            recovering = recovering[mine]
        coast_gap, during, after, reach = np.stack([coast_gap, during, after, reach])[:, mine]
        owner = slot[src]
        a = a_max[vehicles]
        base = steer[vehicles]
        brake = brake[vehicles]

        # Right-of-way: an overriding vehicle aims to the right of where it wants to go (its
        # nominal input, else its velocity, else away from its threats), by the angle `turn`,
        # at full authority. Every vehicle turning the same way makes symmetric encounters
        # circulate instead of stall, and the rule commutes with rotations and relabelling
        # (up to ties between equally good candidates: see docs/robust-law.md, "Ties").
        heading = right_of_way_heading(base, a, velocity, vehicles, owner, src, dst, position, points)
        if points.dim == 2:
            desired = PRIMITIVE["scaled"](a, heading, compiled.right_of_way_turn(turn))
        else:  # the aim in the heading's frame (docs/robust-law.md, "In D dimensions")
            desired = points["turned"](a, heading, aim_coefficients(compiled.right_of_way_turn(turn)))

        # Candidates (V, C): the desired input; 16 directions around the heading at full and
        # half authority; half the nominal; coasting; braking (candidate_table). The vehicle takes the
        # certified candidate closest to the desired input, else brakes.
        # A recovering vehicle may also escape (rescue_column); for the others that last column repeats braking,
        # which the choice below never prefers to the real one.
        rescue = rescue_column(recovering, owner, src, dst, position, vehicles.size, points)
        rescuing = None if rescue is None else rescue[0]
        # Each vehicle's own speed limit (-1: none, as the compiled loop takes it).
        own_limit = -1.0 if v_max is None else (v_max if np.ndim(v_max) == 0 else v_max[vehicles][:, None])
        candidates, cost = candidate_table(base, heading, desired, brake, a, velocity[vehicles], own_limit, dt,
                                           FAN if points.dim == 2 else FAN_SPACE, keep_moving, rescue, points,
                                           climb=ground is not None,
                                           least_change=None if grounding is None else grounding[vehicles],
                                           limit_z=options.v_max_z)

        def certified(inputs: np.ndarray) -> np.ndarray:
            """``(V, C)`` whether each vehicle's inputs ``(V, C)`` pass the certificate against all its threats."""
            count = inputs.shape[1]
            middle, end = _step_and_stop(vehicles[:, None], inputs, state, dt, points)
            grounded = None if ground is None else _keeps_ground(vehicles[:, None], inputs, middle, end, state, dt,
                                                                 ground, grounding[vehicles][:, None], recover_speed)
            middle, end = middle[owner], end[owner]
            ok = segment_distance(middle, end, position[dst, None], state.corridor_end[dst, None]) >= after[:, None]
            ok &= _chords_clear(src, dst, middle, coast_gap, reach, during, state, points)
            if at_rest is not None:
                ok |= at_rest[src][:, None] & separates(src, dst, inputs[owner], state, dt, blur, points)
            if rescuing is not None:
                ok[recovering] = _recovers(src[recovering], dst[recovering], inputs[owner[recovering]], state, dt,
                                           recover_speed, points)
            failures = np.bincount((owner[:, None] * count + np.arange(count)).ravel(), weights=(~ok).ravel(),
                                   minlength=vehicles.size * count)
            passed = failures.reshape(vehicles.size, count) == 0
            return passed if grounded is None else passed & grounded

        safe = certified(candidates)
        choice, found = tie_break(np.where(safe, cost, np.inf), a, vehicles % n)
        chosen = candidates[np.arange(vehicles.size), choice]
        result[vehicles] = points.where(found, chosen, brake)
        return Decision(result, active, threats, regions)

