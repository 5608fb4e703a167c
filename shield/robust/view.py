"""The robust law on received views (docs/robust-law.md, "Received views"): each receiver decides from its own
view of the others (:func:`robust_view_law`), through the set each neighbour's state can be in
(:func:`neighbour_sets`) and how far that moves its corridor (:func:`set_blur`); the conditions under which the
safety claim holds (:func:`compensated_claim`) and the views' memory check (:func:`check_view_memory`).
"""

from __future__ import annotations

import inspect
import math

import numpy as np

from ca_env.comms import message_sets
from ca_env.config import (A_MAX_RANGE, NOMINAL_LIMIT, POSITION_LIMIT, VELOCITY_LIMIT, EnvConfig, Flag, Range,
                           check_pair_memory, real_array, within_bound)
from shield.result import ShieldResult
from shield.robust.law import robust_law, run_law
from shield.robust.options import check_positions, checked_ground, check_removed_options, flat_limit, per_vehicle
from shield.robust.regions import NO_REGIONS, CorridorRegions, ViewRegions


def neighbour_sets(positions, velocities, ages, *, position_noise, velocity_noise, a_max, v_max=None):
    """The set each vehicle's state can be in now, from a message of age ``tau`` (docs/robust-law.md, "Received views").

    A message states ``(p, v)`` within ``e_p``, ``e_v`` of the true state at its stamp;
    since then the vehicle has applied some ``|a| <= a_max``, so now its position lies within
    ``r_p = e_p + e_v tau + a_max tau^2 / 2`` of ``p + v tau`` and its velocity within
    ``r_v = e_v + a_max tau`` of ``v`` (and its speed is at most ``v_max``).

    Args:
        positions, velocities: ``(..., N, 2)`` the messages, m, m/s.
        ages: ``(..., N)`` s, the messages' ages ``tau`` (0 for an exact state).
        position_noise, velocity_noise: ``e_p`` m, ``e_v`` m/s: scalars, or arrays broadcasting to ``ages`` (per
            pair: the set filter's radii, or intent's errors, :mod:`ca_env.comms`).
        a_max: ``(..., N)`` or scalar, the senders' bounds, m/s^2.
        v_max: m/s or None (scalar or the senders' ``(..., N)``; not used in the radii).

    Returns:
        ``(centres (..., N, 2), velocities (..., N, 2), r_p (..., N), r_v (..., N))``, m and m/s;
        exact states (age 0 with no noise) get radii 0.
    """
    # The formula lives with the link's model (ca_env.comms), which the set filter uses too.
    return message_sets(positions, velocities, ages, position_noise=position_noise, velocity_noise=velocity_noise,
                        a_max=a_max)


def set_blur(speed, r_p, r_v, a_max, dt, v_max=None):
    """``(blur, top speed)``: how far the true corridor and stopping segment can lie from the believed ones, m.

    The corridor's far end is ``p + f(v)`` with ``f(v) = v dt + v |v| / (2 a)``, whose
    Jacobian has norm at most ``dt + |v| / a``; over the velocity disk of radius ``r_v``
    about ``v`` that is at most ``dt + s / a`` with ``s = min(|v| + r_v, v_max)`` the top
    speed. Both ends move by at most ``r_p + r_v (dt + s / a)``, and the Hausdorff distance
    between two segments is at most the larger end displacement. The stopping segment's end
    ``v / |v| l(|v|)`` has the smaller Lipschitz constant ``s / a + dt / 2``.

    Args:
        speed: ``(...)`` believed speed, m/s; r_p, r_v: ``(...)`` the set's radii, m, m/s.
        a_max: ``(...)`` m/s^2; dt: s; v_max: m/s or None, scalar or ``(...)``: a bound on each vehicle's speed
            ``|v|`` (its own limit; under a vertical limit the cylinder's ``hypot(v_max, v_max_z)``,
            :func:`robust_view_law`).
    """
    top = speed + r_v
    if v_max is not None:
        top = np.minimum(top, np.maximum(speed, v_max))
    return r_p + r_v * (dt + top / a_max), top


def compensated_claim(config, *, compensate: bool = True, position_noise: float | None = None,
                      velocity_noise: float | None = None, v_max: float | None = None,
                      non_cooperative=None, treats_non_cooperative: bool = True,
                      coasting: bool = False, intent_kept: bool = True, separate_moving: bool = False,
                      d_min: float | None = None, ground: float | str | None = "scene",
                      v_max_z: float | str | None = "env") -> str | None:
    """Whether the robust law's safety claim holds under ``config``'s conditions: None if it does, else why not.

    The claim (docs/robust-law.md, "Received views"): from a start where every pair is
    certified (:func:`shield.robust.certified_start`, on the true states), no pair comes closer than
    ``d_min`` at any time, provided

    1. every vehicle runs the law (no ``non_cooperative`` vehicle), or (docs/robust-law.md,
       "Non-cooperative vehicles") the env has no communication and sensing conditions, the law
       is given the non-cooperative mask (its ``non_cooperative`` option, which
       :meth:`shield.Shield.for_config` sets; ``treats_non_cooperative``), and the caller
       declares that every non-cooperative vehicle flies a constant velocity (zero nominal
       acceleration; ``coasting``). Then the claim covers every pair with a cooperative
       vehicle, and pairs of two non-cooperative ones are certified only if they never come
       within ``d_min`` (:func:`shield.robust.course_gaps`, which the start must meet instead of
       :func:`shield.robust.certified_start`'s default);
    2. the law compensates (``compensate``) with noise bounds at least the env's
       (``position_noise >= config.position_noise``, ``velocity_noise >= config.velocity_noise``);
    3. the law certifies inputs under the env's speed limits (``v_max`` equal to
       ``config.v_max``, vehicle by vehicle), or the env has none (docs/robust-law.md, "What each
       vehicle must know": each vehicle's own limit and every vehicle's ``a_max`` exactly; of
       the neighbours' limits an upper bound would do, but the law takes one array for both);
    4. every vehicle holds a message from every other (always: the start exchange of
       :mod:`ca_env.comms`), of any finite age. There is no maximum age: loss and latency
       make ``tau`` grow, the sets grow with it, and a vehicle with stale data sees a
       larger threat, certifies less and brakes more (safety is kept, progress is not);
    5. every position stays within :data:`shield.robust.POSITION_RANGE` (1e5 m) of the origin, where the law's 1e-9 m slack
       covers floating-point rounding. The config does not bound the positions, so this is not checked here: the
       law and :func:`shield.robust.certified_start` refuse positions beyond it (``ValueError``), so an episode that leaves the
       range stops with that error instead of flying on uncertified;
    6. every set the law is handed holds the sender's true state (docs/robust-law.md, "Received views"). The
       bare messages' sets do under 2. to 4. The link's options keep it so, on two conditions:
       with ``EnvConfig.message_intent`` every sender applies, over the control period from a message's stamp,
       the input that message announces (``intent_kept``: the simulated link attaches the input the core applied,
       so it holds there; on hardware the sender must fly what it broadcast); with ``EnvConfig.view_filter`` the
       link's filter propagates with every sender's true ``a_max`` and the env's noise bounds (it takes them from
       the config, so it holds there), each disk it keeps is then a smallest disk around an intersection of
       sets that each hold the true state (:func:`ca_env.comms.intersect_disks`), and the law takes the view's
       per-pair radii as its noise bounds (:func:`robust_view_law`, :meth:`shield.Shield.filter_view`);
    7. with the law's option ``separate_moving`` (``separate_moving``; :mod:`shield.separation`), every vehicle
       flies a constant input over each step (the env's zero-order hold; the speed limit as in 3.), so that its
       motion and new stopping segment lie in the cone of ``v`` and ``v + a dt`` that the rule tests, and every
       vehicle runs the law (the option is refused with non-cooperative vehicles). Its argument needs nothing
       of the link beyond 6.: the same sets, the same ``blur``;
    8. in space (``config.dim = 3``; docs/robust-law.md, "In D dimensions") the law keeps at least the ball that
       holds the env's separation set apart (``d_min >= config.separation_radius``: with ``d_min_z`` the ellipsoid
       is honoured through its enclosing ball of radius ``max(d_min, d_min_z)``, which
       :meth:`shield.Shield.for_config` gives the law; not through the ellipsoid itself), and where the env has a
       vertical speed limit (``v_max_z``) the law certifies under the same cylinder (its option ``v_max_z``, which
       :meth:`shield.Shield.for_config` gives it; on exact states and on received views, under either
       certificate, where the senders' top speed is the cylinder's, :func:`robust_view_law`). The claim then covers the
       ellipsoid: no pair
       comes inside it. The option ``separate_moving`` holds in space as in the plane (condition 7;
       :mod:`shield.separation`, "In D dimensions").
    9. on a scene on the ground (``config.dim = 3`` with ``scenario_params`` ``ground=True``, the plane z = 0;
       docs/robust-law.md, "The ground plane") the law keeps a ground plane at or above z = 0 (``ground >= 0``: the
       law's option ``ground``, which :meth:`shield.Shield.for_config` sets to 0), and no vehicle starts below it
       (:func:`shield.robust.below_ground`, on the true states: its stopping segment at or above the plane; vehicles at
       rest on or above it meet it). The claim then covers the ground too: no vehicle's centre goes below z = 0 at
       any time. The vehicle's own state is exact on received views (:mod:`ca_env.comms`), so no noise bound widens
       it. Off the ground the option adds a constraint and takes none away: the pair claim holds with it.

    Args:
        config: an :class:`ca_env.EnvConfig`.
        compensate: whether the law compensates.
        position_noise, velocity_noise: the bounds the law assumes (default: the env's).
        v_max: the speed limit the law assumes, scalar or per vehicle (default: the env's).
        non_cooperative: the ``(N,)`` mask of vehicles without the law (default: the env's).
        treats_non_cooperative: whether the law is given that mask (its ``non_cooperative`` option).
        coasting: the caller declares that every non-cooperative vehicle's nominal input is zero
            (it flies a constant velocity; at rest it is a static obstacle).
        intent_kept: the caller declares that, with ``EnvConfig.message_intent``, every sender applies the input
            its message announces over the control period from its stamp (condition 6; the simulation does).
        separate_moving: whether the law runs with its ``separate_moving`` option (condition 7).
        d_min: the separation the law keeps, m (default: ``config.separation_radius``, what
            :meth:`shield.Shield.for_config` gives it; condition 8).
        ground: the altitude of the ground plane the law keeps, m, or None (none); ``"scene"`` (default): what
            :meth:`shield.Shield.for_config` gives it, 0 on a scene on the ground and none otherwise (condition 9).
        v_max_z: the vertical speed limit the law certifies under, m/s, or None (the ball); ``"env"`` (default): the
            env's, what :meth:`shield.Shield.for_config` gives it (condition 8).

    Raises:
        ValueError: naming the argument: ``config`` not an :class:`ca_env.EnvConfig`, a noise bound that is not a
            finite number >= 0, a ``v_max`` that is not None, a speed > 0 or one per vehicle, a ``non_cooperative``
            mask that is not one bool per vehicle, a flag that is not a bool, or a ``ground`` that is not
            ``"scene"``, None or a finite altitude within :data:`shield.robust.POSITION_RANGE` of 0.
    """
    if not isinstance(config, EnvConfig):
        raise ValueError(f"compensated_claim: config must be an ca_env.EnvConfig, got {type(config).__name__}")
    for name, value in (("compensate", compensate), ("treats_non_cooperative", treats_non_cooperative),
                        ("coasting", coasting), ("intent_kept", intent_kept), ("separate_moving", separate_moving)):
        Flag().check(f"compensated_claim: {name}", value)
    Range(0.0, POSITION_LIMIT, low_open=False, high_open=False, none="the env's", unit="m").check(
        "compensated_claim: position_noise", position_noise)
    Range(0.0, VELOCITY_LIMIT, low_open=False, high_open=False, none="the env's", unit="m/s").check(
        "compensated_claim: velocity_noise", velocity_noise)
    try:
        law_limit = flat_limit(v_max, (config.n_agents,))
    except ValueError as error:
        raise ValueError(f"compensated_claim: {error}") from None
    if non_cooperative is not None:
        values = np.asarray(non_cooperative)
        if values.dtype != bool or values.shape != (config.n_agents,):
            raise ValueError(f"compensated_claim: non_cooperative must be one bool per vehicle, shape "
                             f"({config.n_agents},), got {non_cooperative!r}")
    Range(0.0, math.inf, low_open=True, high_open=True, none="the config's separation radius", unit="m").check(
        "compensated_claim: d_min", d_min)
    on_ground = config.dim == 3 and bool(config.scenario_params.get("ground"))
    if isinstance(ground, str):
        if ground != "scene":
            raise ValueError(f"compensated_claim: ground must be 'scene', None or an altitude, m, got {ground!r}")
        ground = 0.0 if on_ground else None
    elif ground is not None:
        ground = checked_ground(ground, "compensated_claim")
    kept = config.separation_radius if d_min is None else float(d_min)
    if kept < config.separation_radius:
        shape = (f"the ball of radius {config.separation_radius:g} m that holds the env's separation ellipsoid "
                 f"(d_min {config.d_min:g} m, d_min_z {config.d_min_z:g} m)" if config.d_min_z is not None
                 else f"the env's d_min {config.d_min:g} m")
        return f"the law keeps d_min = {kept:g} m apart, less than {shape}"
    law_v_max_z = config.v_max_z if isinstance(v_max_z, str) and v_max_z == "env" else v_max_z
    if isinstance(law_v_max_z, str) or not (law_v_max_z is None or 0.0 < float(law_v_max_z) < math.inf):
        raise ValueError(f"compensated_claim: v_max_z must be 'env', None or a speed > 0 m/s, got {v_max_z!r}")
    if config.dim == 3 and config.v_max_z is not None:
        if law_v_max_z != config.v_max_z:
            return (f"the env limits the vertical speed (v_max_z = {config.v_max_z:g} m/s) but the law certifies its "
                    + ("inputs under the ball |v| <= v_max only" if law_v_max_z is None
                       else f"inputs under v_max_z = {law_v_max_z:g} m/s"))
    elif law_v_max_z is not None:
        return f"the law certifies under a vertical speed limit v_max_z = {law_v_max_z:g} m/s that the env does not have"
    if on_ground and (ground is None or ground < 0.0):
        kept_plane = "keeps no ground plane" if ground is None else f"keeps the plane z = {ground:g} m, below it"
        return f"the scene is on the ground plane z = 0 (scenario_params ground=True) but the law {kept_plane}"
    if ground is not None and config.dim != 3:
        return f"the law's ground plane z = {ground:g} m needs dim 3; the law refuses it in the plane"
    mask = config.non_cooperative_mask if non_cooperative is None else np.asarray(non_cooperative, dtype=bool)
    conditions = config.has_conditions
    if mask.any():
        count = int(mask.sum())
        if separate_moving:
            return (f"{count} non-cooperative vehicle(s): the separate_moving option's argument (shield.separation) "
                    "needs every vehicle to run the law")
        if conditions:
            return (f"{count} non-cooperative vehicle(s): the guarantee against them needs exact states "
                    "(no communication and sensing conditions)")
        if not treats_non_cooperative:
            return f"{count} non-cooperative vehicle(s) do not run the law, and the law treats them as cooperative"
        if not coasting:
            return (f"{count} non-cooperative vehicle(s) are not declared to fly a constant velocity "
                    "(coasting=True): against another course nothing is guaranteed")
    if conditions and not compensate:
        return "the law does not compensate for the communication and sensing conditions"
    e_p = config.position_noise if position_noise is None else position_noise
    e_v = config.velocity_noise if velocity_noise is None else velocity_noise
    if conditions and (e_p < config.position_noise or e_v < config.velocity_noise):
        return (f"the law assumes noise bounds {e_p:g} m, {e_v:g} m/s below the env's "
                f"{config.position_noise:g} m, {config.velocity_noise:g} m/s")
    if conditions and config.message_intent and not intent_kept:
        return ("the messages announce their senders' inputs (EnvConfig.message_intent) but the senders are not "
                "declared to apply them (intent_kept=False): the sets built on the announced inputs need not hold "
                "the true states")
    limit = config.v_max if v_max is None else v_max
    if config.v_max is not None and not np.array_equal(
            config.v_max_array if law_limit is None else np.broadcast_to(law_limit, (config.n_agents,)), config.v_max_array):
        return f"the law certifies under v_max = {limit} but the env limits the speed to {config.v_max}"
    return None


#: Bytes per receiver-sender pair at the peak of a shielded step on received views (the link's tables
#: included): the peak resident memory of ``ca-eval --scenario random --shield robust --seeds 1
#: --max-steps 20`` with the starmac conditions was 1.93 GB at N = 2,000 and 3.87 GB at 3,000, 386 bytes
#: per added pair (against 103 without the shield: ca_env.comms.LINK_BYTES_PER_PAIR).
VIEW_BYTES_PER_PAIR = 390


def check_view_memory(copies: int, n: int) -> None:
    """``ValueError`` before the work when the law's ``(B, N, N)`` received views of ``copies`` swarms of ``n``
    vehicles cannot fit in this machine's memory (:func:`ca_env.config.check_pair_memory`)."""
    check_pair_memory(copies * n * n, VIEW_BYTES_PER_PAIR,
                      "the robust law's N x N received views (communication and sensing conditions) for {copies} "
                      "cop{plural} of N = {n:,} vehicles", "use fewer vehicles or copies, or no communication conditions",
                      copies=copies, plural="y" if copies == 1 else "ies", n=n)


def robust_view_law(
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
    v_max: float | None = None,
    **options,
) -> ShieldResult:
    """The robust law where each vehicle decides from its own received view (docs/robust-law.md, "Received views").

    Receivers are a batch axis: row ``(b, i)`` is vehicle i's view of copy b (its own state
    exact, the others' from their last messages), and only vehicle i's pairs are formed in
    it, so the cost is that of the pairs involving each receiver (``O(B N^2)`` array work
    for the views themselves, no loop over vehicles or pairs).

    Args:
        positions, velocities: ``(B, N, N, D)`` m, m/s, ``[b, i, j]`` what i holds of j; D = 2 or 3 (in space the
            sets are balls and their blur is the same: docs/robust-law.md, "In D dimensions").
        ages: ``(B, N, N)`` s.
        nominal_accelerations: ``(B, N, D)`` m/s^2.
        d_min: m; a_max: ``(B, N)`` m/s^2 (each vehicle knows the others' bounds); dt: s.
        position_noise, velocity_noise: the bounds the law assumes, m and m/s: scalars, or ``(B, N, N)`` one per
            receiver and sender (the set filter's radii, :mod:`ca_env.comms`, with the views' ages 0).
        compensate: treat each neighbour through its set (:func:`neighbour_sets`); False takes
            the messages as exact, current states (for comparison; no claim).
        v_max: the env's speed limit, m/s, or None: a scalar, or one value per vehicle
            (broadcasting to ``(B, N)``); each view takes each sender's own limit.
        **options: the other options of :func:`shield.robust.robust_law`. With ``v_max_z`` (the env's vertical
            speed limit, m/s; dim 3, either certificate; docs/robust-law.md, "A vertical speed limit") each
            receiver certifies its own input under the env's cylinder ``|v_xy| <= v_max``, ``|v_z| <= v_max_z``
            (its own state is exact, so this is the exact-state rule), and for the senders the law assumes the
            worse: their sets stay the balls of :func:`neighbour_sets` (the cylinder does not shrink them; a
            ball cut by a cylinder is no ball, and the blur and ``rho`` need only a bound on the speed), and
            their top speed in :func:`set_blur` is capped by the cylinder's largest speed
            ``hypot(v_max_j, v_max_z)``, not by ``v_max_j`` (which bounds only the horizontal speed there), and
            not at all without ``v_max``. Every velocity of the cylinder is within that cap, so every set still
            holds the true state and the blur bounds hold as before.

    Returns:
        :class:`ShieldResult` over ``(B, N)`` vehicles, with each vehicle's tested regions
        as it believes them (:class:`ViewRegions`).

    Raises:
        ValueError: naming the argument, for views, ages, nominal accelerations, ``a_max`` or ``v_max`` of the
            wrong shape (one value per vehicle, not one broadcast to all), NaN or infinite values, negative ages
            or noise bounds, per-pair noise bounds not of shape ``(B, N, N)``, positions beyond :data:`shield.robust.POSITION_RANGE`, a
            ``v_max_z`` that is not None or a finite speed > 0, or a removed option; no nominal input is
            passed through on such input.
    """
    check_removed_options(options)
    options = {**_VIEW_DEFAULTS, **options}
    if options["non_cooperative"] is not None and np.any(options["non_cooperative"]):
        raise ValueError("robust law: the non_cooperative option needs exact states; it is not available on "
                         "received views (communication and sensing conditions)")
    positions, velocities, ages, nominal_accelerations, a_max, v_max = _checked_views(
        positions, velocities, ages, nominal_accelerations, a_max, v_max, position_noise, velocity_noise, compensate)
    vertical = Range(0.0, math.inf, low_open=True, high_open=True, none="no vertical speed limit", unit="m/s").check(
        "robust_view_law: v_max_z", options["v_max_z"])
    b, n = positions.shape[:2]
    check_view_memory(b, n)
    senders = np.broadcast_to(a_max[:, None, :], (b, n, n))
    rows = b * n
    diagonal = np.arange(n)
    dim = positions.shape[-1]
    nominal = np.zeros((b, n, n, dim))
    nominal[:, diagonal, diagonal] = nominal_accelerations
    owners = np.arange(rows) * n + np.tile(diagonal, b)
    if v_max is not None and np.ndim(v_max) > 0:  # per vehicle: in every view, each sender's own limit
        v_max = np.broadcast_to(v_max.reshape(b, n)[:, None, :], (b, n, n))
    # The senders' top speed (set_blur): under the cylinder (v_max_z) v_max bounds only the horizontal speed, so a
    # sender's speed is bounded by the cylinder's farthest point, hypot(v_max, v_max_z), and without v_max not at all.
    top_speed = v_max if vertical is None else None if v_max is None else np.hypot(v_max, vertical)
    blur = rho_speed = radii = None
    if compensate:
        positions, velocities, r_p, r_v = neighbour_sets(positions, velocities, ages, position_noise=position_noise,
                                                         velocity_noise=velocity_noise, a_max=senders, v_max=v_max)
        r_p = r_p.copy()
        r_v = r_v.copy()
        r_p[:, diagonal, diagonal] = 0.0  # own state: exact
        r_v[:, diagonal, diagonal] = 0.0
        blur, rho_speed = set_blur(np.linalg.norm(velocities, axis=-1), r_p, r_v, senders, dt, top_speed)
        blur, rho_speed = blur.reshape(-1), rho_speed.reshape(-1)
        radii = r_p.reshape(-1), r_v.reshape(-1)  # the timed certificate's own widening (shield.robust.timed)
    result = run_law(positions.reshape(rows, n, dim), velocities.reshape(rows, n, dim), nominal.reshape(rows, n, dim),
                     d_min=d_min, a_max=senders.reshape(rows, n), dt=dt,
                     v_max=v_max if np.ndim(v_max) == 0 else v_max.reshape(rows, n), owners=owners, blur=blur,
                     rho_speed=rho_speed, radii=radii, **options)
    pick = lambda values: values.reshape((rows * n,) + values.shape[2:])[owners].reshape((b, n) + values.shape[2:])  # noqa: E731
    regions = ViewRegions(result.regions, blur) if isinstance(result.regions, CorridorRegions) else NO_REGIONS
    return ShieldResult(pick(result.accelerations), pick(result.active), pick(result.threats), pick(result.nominal),
                        regions, engaged=pick(result.engaged))


def _checked_views(positions, velocities, ages, nominal_accelerations, a_max, v_max, position_noise, velocity_noise,
                   compensate):
    """:func:`robust_view_law`'s arguments as float arrays (``a_max`` ``(B, N)``; ``v_max`` None, a float or flat
    ``(B N,)``), or ``ValueError`` naming the argument (that function's "Raises")."""
    arrays = {}
    for name, value in (("positions", positions), ("velocities", velocities), ("ages", ages),
                        ("nominal_accelerations", nominal_accelerations), ("a_max", a_max)):
        arrays[name] = real_array(f"robust_view_law: {name}", value)
    positions = arrays["positions"]
    if positions.ndim != 4 or positions.shape[1] != positions.shape[2] or positions.shape[3] not in (2, 3):
        raise ValueError(f"robust_view_law: positions must have shape (B, N, N, D) with D = 2 or 3, got {positions.shape}")
    b, n, _, dim = positions.shape
    for name, shape in (("velocities", (b, n, n, dim)), ("ages", (b, n, n)), ("nominal_accelerations", (b, n, dim))):
        if arrays[name].shape != shape:
            raise ValueError(f"robust_view_law: {name} has shape {arrays[name].shape}, expected {shape} for positions "
                             f"of shape {positions.shape}")
    check_positions(positions)
    within_bound("robust_view_law: velocities", arrays["velocities"], VELOCITY_LIMIT, "m/s")
    within_bound("robust_view_law: nominal_accelerations", arrays["nominal_accelerations"], NOMINAL_LIMIT, "m/s^2")
    ages = arrays["ages"]
    if not (np.isfinite(ages).all() and (ages >= 0.0).all()):
        raise ValueError("robust_view_law: ages must be finite and >= 0 s (a message's age), got "
                         f"{float(ages[~(np.isfinite(ages) & (ages >= 0.0))].flat[0])!r}")
    a_max = arrays["a_max"]
    a_max = a_max if a_max.ndim == 0 else per_vehicle("a_max", a_max, (b, n)).reshape(b, n)
    if not (A_MAX_RANGE[0] <= np.min(a_max) and np.max(a_max) <= A_MAX_RANGE[1]):
        raise ValueError(f"robust_view_law: a_max must be finite, each in [{A_MAX_RANGE[0]:g}, {A_MAX_RANGE[1]:g}] m/s^2")
    for name, value, limit, unit in (("position_noise", position_noise, POSITION_LIMIT, "m"),
                                     ("velocity_noise", velocity_noise, VELOCITY_LIMIT, "m/s")):
        if np.ndim(value) == 0:
            Range(0.0, limit, low_open=False, high_open=False, unit=unit).check(f"robust_view_law: {name}", value)
            continue
        # Per pair: the set filter's radii (ca_env.comms, "Set filter"), one per receiver and sender.
        bounds = real_array(f"robust_view_law: {name}", value)
        if bounds.shape != (b, n, n):
            raise ValueError(f"robust_view_law: {name} has shape {bounds.shape}, expected a scalar or {(b, n, n)} "
                             "(one radius per receiver and sender)")
        if not (np.isfinite(bounds).all() and (bounds >= 0.0).all() and (bounds <= limit).all()):
            raise ValueError(f"robust_view_law: {name} must be finite, each in [0, {limit:g}] {unit}")
    Flag().check("robust_view_law: compensate", compensate)
    return (positions, arrays["velocities"], ages, arrays["nominal_accelerations"],
            np.broadcast_to(a_max, (b, n)), flat_limit(v_max, (b, n)))


#: The defaults of robust_law's options (taken from its signature, so they are declared once).
_VIEW_DEFAULTS = {name: parameter.default for name, parameter in inspect.signature(robust_law).parameters.items()
                  if parameter.kind is inspect.Parameter.KEYWORD_ONLY and parameter.default is not inspect.Parameter.empty
                  and name != "v_max"}
