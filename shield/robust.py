"""The robust many-vehicle law: stopping-corridor separation (our own design).

The paper's many-vehicle rules (Sec. IV, eqs. (19)-(20)) do not keep separation in
dense symmetric scenes (NOTES.md section 6). This law keeps the paper's structure, a
decentralized switching law that leaves the nominal input alone until a vehicle is on
or inside an avoid set, but replaces the avoid set and the combination rule by ones
with an inductive safety argument for the sampled-data loop.

**Stopping corridor.** Braking at full authority from speed ``v`` (Sec. IV-B.4 uses the
same manoeuvre) moves a vehicle along a straight segment of length
``l(v) = v^2 / (2 a) + min(a dt^2 / 8, v dt / 2)``; the second term bounds how far the
sampled braking of :func:`ca_env.dynamics.braking_acceleration` overshoots the
continuous stopping point. Vehicle j, whose next input i does not know, may first apply
any ``|a_j| <= a_j,max`` for one step and then brake. Every point of that motion lies
within ``rho_j = v_j dt + (3/2 + 1/8) a_j dt^2`` of the *corridor*
``W_j = [p_j, p_j + v_j/|v_j| (v_j dt + v_j^2 / (2 a_j))]``:

* during the step, ``|p_j(t) - (p_j + v_j t)| <= a_j dt^2 / 2``;
* the braking start moves by at most ``a_j dt^2 / 2``; its end by at most
  ``a_j dt^2 / 2 + (v_j + a_j dt) dt + a_j dt^2 / 8``, since ``v -> v |v| / (2 a)`` is
  Lipschitz with constant ``|v| / a`` and ``|delta v| <= a_j dt``.

**Avoid set.** ``A_ij = {segment_distance(W_i, W_j) < d_min + rho_i + rho_j}``: both
vehicles' possible next-step-then-brake motions can come within ``d_min``. It is
symmetric (``A_ij = A_ji``) and, like eq. (20)'s region, grows with the speeds.
``threats`` counts the neighbours j with the state in ``A_ij``.

**Switching law.** Vehicle i keeps its nominal input unless, for some threat j, the
input fails the *certificate*: i's exact motion over the step (its chord, widened by the
parabola's ``a_i dt^2 / 8`` sag) stays ``d_min + a_j dt^2 / 2`` from ``W_j``, and its
stopping segment from the resulting state stays ``d_min + rho_j`` from ``W_j``. Outside every ``A_ij`` any input passes, so the
law overrides only on or inside an avoid-set boundary. When it overrides, the vehicle
aims for its nominal direction turned 90 degrees clockwise, at full authority, and takes
the certified candidate closest to that aim (the aim itself, full or half authority in 16
directions around the nominal, half the nominal, coasting, braking; standing still is
penalised so that a boxed-in vehicle backs out). Every vehicle turning the same way is a
consistent right-of-way that breaks exactly symmetric deadlocks: head-on pairs pass each
other and converging groups circulate like a roundabout. A threatened vehicle slower
than ``creep_speed`` follows this rule even when its nominal input would pass, so that a
jammed group keeps turning instead of being pulled back into the jam every other step.
With no certified candidate the vehicle brakes. The rule only chooses among certified
inputs, so it cannot affect safety; it commutes with rotations, translations and
relabelling of the vehicles (tested).

**Why it is safe.** Let ``S`` be "every pair's stopping segments are at least d_min
apart". Each step, every vehicle either applies an input certified against every
neighbour's worst case, or brakes. For a pair: if either vehicle is certified, the
certificate covers whatever the other does; if both brake, their new stopping segments
lie inside the old ones. So ``S`` holds at every sample and the separation holds in
continuous time during every step. The argument needs ``S`` at the start (e.g.
vehicles at rest at least ``d_min`` apart), uses only broadcast positions and
velocities plus the vehicle's own nominal input (no joint optimisation), and assumes
every vehicle runs the law. It says nothing about reaching goals: deadlock is
possible, and the right-of-way rule is a heuristic that resolves the symmetric cases.

With per-vehicle ``a_max`` each vehicle brakes with its own authority and bounds the
other's uncertainty with the other's authority; nothing is assumed equal.

The computation is O(N log N + P): candidate pairs come from a sweep over x-sorted
positions, not from an all-pairs matrix, and only the few pairs in conflict go through
the certificate.
"""

from __future__ import annotations

import numpy as np

from shield.result import ShieldResult

# Candidate fan around a vehicle's heading: 16 directions at full and at half authority.
_FAN_ANGLES = np.tile(np.arange(16) * np.pi / 8, 2)
FAN_COS, FAN_SIN = np.cos(_FAN_ANGLES), np.sin(_FAN_ANGLES)
FAN_SCALE = np.repeat([1.0, 0.5], 16)


def _unit_or(vectors: np.ndarray, threshold, fallback: np.ndarray) -> np.ndarray:
    """Unit vectors of ``(V, 2)`` ``vectors``, or ``fallback`` where ``|vectors| <= threshold``."""
    length = np.sqrt(np.sum(vectors * vectors, axis=-1))
    usable = length > np.maximum(threshold, 1e-300)
    return np.where(usable[:, None], vectors / np.where(usable, length, 1.0)[:, None], fallback)


def _turn(vectors: np.ndarray, angle: float) -> np.ndarray:
    """Rotate ``(V, 2)`` vectors counter-clockwise by ``angle`` rad."""
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * vectors[:, 0] - s * vectors[:, 1], s * vectors[:, 0] + c * vectors[:, 1]], axis=-1)
_SLACK = 1e-9  # floating-point slack on every certificate comparison, m


def stopping_length(speed: np.ndarray, a_max: np.ndarray, dt: float) -> np.ndarray:
    """Length of the sampled braking path from ``speed``, m (see the module docstring)."""
    return speed * speed / (2.0 * a_max) + np.minimum(a_max * dt * dt / 8.0, speed * dt / 2.0)


def uncertainty_radius(speed: np.ndarray, a_max: np.ndarray, dt: float) -> np.ndarray:
    """``rho``: how far one unknown step then braking can stray from the corridor, m."""
    return speed * dt + 1.625 * a_max * dt * dt


def _point_segment_sq(px, py, ax, ay, bx, by):
    """Squared distance from points to segments, on component arrays."""
    dx = bx - ax
    dy = by - ay
    length_sq = dx * dx + dy * dy
    t = ((px - ax) * dx + (py - ay) * dy) / np.maximum(length_sq, 1e-300)
    t = np.minimum(np.maximum(t, 0.0), 1.0)  # not np.clip: its wrapper costs more than the math here
    ex = ax + t * dx - px
    ey = ay + t * dy - py
    return ex * ex + ey * ey


def segment_distance(ax, ay, bx, by, cx, cy, ex, ey):
    """Distance between segments ``[a, b]`` and ``[c, e]`` given as component arrays.

    Zero when they properly cross, else the least endpoint-to-segment distance (exact in
    2-D). The same quantity as :func:`shield.geometry.segment_segment_distance`, written on
    x/y arrays because this is the law's inner loop.
    """
    ux, uy = bx - ax, by - ay
    wx, wy = ex - cx, ey - cy
    d1 = ux * (cy - ay) - uy * (cx - ax)
    d2 = ux * (ey - ay) - uy * (ex - ax)
    d3 = wx * (ay - cy) - wy * (ax - cx)
    d4 = wx * (by - cy) - wy * (bx - cx)
    crossing = (d1 * d2 < 0.0) & (d3 * d4 < 0.0)
    best = np.minimum(
        np.minimum(_point_segment_sq(ax, ay, cx, cy, ex, ey), _point_segment_sq(bx, by, cx, cy, ex, ey)),
        np.minimum(_point_segment_sq(cx, cy, ax, ay, bx, by), _point_segment_sq(ex, ey, ax, ay, bx, by)),
    )
    return np.where(crossing, 0.0, np.sqrt(best))


def candidate_pairs(x: np.ndarray, y: np.ndarray, reach: np.ndarray, batch: np.ndarray, d_min: float):
    """Pairs ``(k, l)``, ``k != l`` in the same batch row, with ``|p_k - p_l| < d_min + reach_k + reach_l``.

    A sweep over positions sorted by x (rows of the batch are shifted apart along x), so
    the cost grows with the number of nearby pairs, not with N^2.

    Args:
        x, y, reach: ``(M,)`` flat positions (m) and interaction reaches (m).
        batch: ``(M,)`` batch-row index of each vehicle.
        d_min: m.

    Returns:
        ``(k, l)`` index arrays, each unordered pair once.
    """
    window = d_min + 2.0 * float(reach.max())
    span = float(x.max() - x.min()) + window + 1.0
    shifted = x + batch * span
    order = np.argsort(shifted, kind="stable")
    sorted_x = shifted[order]
    upper = np.searchsorted(sorted_x, sorted_x + window, side="right")
    counts = upper - np.arange(1, len(order) + 1)
    total = int(counts.sum())
    if total == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty
    first = np.repeat(np.arange(len(order)), counts)
    offsets = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    k = order[first]
    l = order[first + 1 + offsets]
    gap = d_min + reach[k] + reach[l]
    close = (x[k] - x[l]) ** 2 + (y[k] - y[l]) ** 2 < gap * gap
    return k[close], l[close]


def _certified(src, dst, ax, ay, px, py, vx, vy, amax, corridor, rho, dt, d_min):
    """Certificate of inputs ``(ax, ay)`` of vehicles ``src`` against neighbours ``dst``.

    Arrays broadcast: ``src``/``dst`` index the flat vehicle arrays. True where the step
    chord clears ``W_dst`` by ``d_min + a_dst dt^2 / 2 + a_src dt^2 / 8`` (the other's
    in-step deviation plus the parabola's sag) and the stopping segment after the step
    clears it by ``d_min + rho_dst``.
    """
    x0, y0 = px[src], py[src]
    wx0, wy0, wx1, wy1 = corridor
    cx0, cy0, cx1, cy1 = wx0[dst], wy0[dst], wx1[dst], wy1[dst]
    a = amax[src]
    nvx = vx[src] + ax * dt
    nvy = vy[src] + ay * dt
    x1 = x0 + vx[src] * dt + 0.5 * dt * dt * ax
    y1 = y0 + vy[src] * dt + 0.5 * dt * dt * ay
    speed = np.sqrt(nvx * nvx + nvy * nvy)
    scale = stopping_length(speed, a, dt) / np.maximum(speed, 1e-300)
    x2 = x1 + nvx * scale
    y2 = y1 + nvy * scale
    # During the step j strays at most a_j dt^2 / 2 from its corridor and i at most its
    # parabola's sag from the chord; from the next sample on, j may stray by rho_j.
    during = d_min + 0.5 * amax[dst] * dt * dt + a * dt * dt / 8.0 + _SLACK
    after = d_min + rho[dst] + _SLACK
    return (segment_distance(x0, y0, x1, y1, cx0, cy0, cx1, cy1) >= during) & (
        segment_distance(x1, y1, x2, y2, cx0, cy0, cx1, cy1) >= after
    )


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
    yield_priority: bool = False,
    yield_turn: float = 0.0,
    creep_speed: float = 0.3,
) -> ShieldResult:
    """The robust law (module docstring) for any N and leading batch shape.

    Args:
        positions, velocities, nominal_accelerations: ``(..., N, 2)`` m, m/s, m/s^2.
        d_min: m.
        a_max: ``(..., N)`` m/s^2.
        dt: control period, s.
        turn: clockwise angle (rad) between the nominal direction and the input an
            overriding vehicle aims for; 0 aims at the nominal itself (to study deadlock).
        keep_moving: prefer any certified moving candidate to coasting or braking, so
            that a vehicle boxed in at rest backs out instead of waiting for ever.
        yield_priority: a vehicle whose threats include a lower-indexed vehicle gives
            way, aiming away from those vehicles (rotated clockwise by ``yield_turn``)
            instead of at its nominal direction. A fixed priority order dissolves more
            of the ring-shaped jams in which every vehicle blocks its neighbours, but
            makes the output depend on the labels, so it is off by default.
        yield_turn: clockwise rotation of the give-way direction, rad.
        creep_speed: m/s; a threatened vehicle slower than this is overridden even when its
            nominal input is certified (0 disables).

    Returns:
        :class:`ShieldResult` with ``accelerations`` ``(..., N, 2)``, ``active`` and
        ``threats`` ``(..., N)``.
    """
    shape = positions.shape
    n = shape[-2]
    a_max = np.broadcast_to(np.asarray(a_max, dtype=float), shape[:-1]).reshape(-1)
    p = positions.reshape(-1, 2)
    v = velocities.reshape(-1, 2)
    nominal_flat = nominal_accelerations.reshape(-1, 2)
    norm = np.sqrt(np.sum(nominal_flat * nominal_flat, axis=-1))
    nominal_flat = nominal_flat * np.minimum(1.0, a_max / np.maximum(norm, 1e-300))[:, None]
    nominal = nominal_flat.reshape(shape)
    m = p.shape[0]
    active = np.zeros(m, dtype=bool)
    threats = np.zeros(m, dtype=np.int64)
    result = nominal_flat.copy()

    def finish() -> ShieldResult:
        return ShieldResult(result.reshape(shape), active.reshape(shape[:-1]), threats.reshape(shape[:-1]), nominal)

    if n < 2:
        return finish()
    px, py = p[:, 0].copy(), p[:, 1].copy()
    vx, vy = v[:, 0].copy(), v[:, 1].copy()
    speed = np.sqrt(vx * vx + vy * vy)
    length = speed * dt + speed * speed / (2.0 * a_max)
    direction_scale = length / np.maximum(speed, 1e-300)
    corridor = (px, py, px + vx * direction_scale, py + vy * direction_scale)
    rho = uncertainty_radius(speed, a_max, dt)
    batch = np.repeat(np.arange(m // n), n)
    k, l = candidate_pairs(px, py, length + rho, batch, d_min)
    if k.size == 0:
        return finish()
    gap = segment_distance(*(c[k] for c in corridor), *(c[l] for c in corridor))
    threat = gap < d_min + rho[k] + rho[l]
    k, l = k[threat], l[threat]
    if k.size == 0:
        return finish()
    threats += np.bincount(k, minlength=m) + np.bincount(l, minlength=m)
    src = np.concatenate([k, l])
    dst = np.concatenate([l, k])
    ok = _certified(src, dst, nominal_flat[src, 0], nominal_flat[src, 1], px, py, vx, vy, a_max, corridor, rho, dt, d_min)
    active = np.bincount(src[~ok], minlength=m) > 0
    if creep_speed > 0:
        # Inside an avoid set and nearly at rest: follow the right-of-way rule even where the
        # nominal would pass, so that a jammed group keeps turning the same way instead of
        # being pulled back into the jam every other step.
        active |= (threats > 0) & (speed < creep_speed)
    if not active.any():
        return finish()

    vehicles = np.flatnonzero(active)
    slot = np.full(m, -1)
    slot[vehicles] = np.arange(vehicles.size)
    a = a_max[vehicles]
    base = nominal_flat[vehicles]
    velocity = v[vehicles]

    # Right-of-way: an overriding vehicle aims to the right of where it wants to go (its
    # nominal input, else its velocity, else away from its threats), by the angle `turn`,
    # at full authority. Every vehicle turning the same way makes symmetric encounters
    # circulate instead of stall, and the rule commutes with rotations and relabelling.
    mine = slot[src] >= 0
    away = p[src[mine]] - p[dst[mine]]
    away = away / np.maximum(np.sum(away * away, axis=-1), 1e-24)[:, None]
    push = np.zeros((vehicles.size, 2))
    np.add.at(push, slot[src[mine]], away)
    heading = _unit_or(base, 1e-6 * a, _unit_or(velocity, 1e-9, _unit_or(push, 1e-12, np.array([1.0, 0.0]))))
    desired = a[:, None] * _turn(heading, -turn)
    if yield_priority:
        # A vehicle with a threatening neighbour of lower index gives way, aiming away from
        # those neighbours. This breaks exact symmetries, but not relabelling invariance.
        higher = dst[mine] < src[mine]
        give_way = np.zeros((vehicles.size, 2))
        np.add.at(give_way, slot[src[mine][higher]], away[higher])
        yields = np.sum(give_way * give_way, axis=-1) > 0
        desired = np.where(yields[:, None], a[:, None] * _turn(_unit_or(give_way, 0.0, heading), -yield_turn), desired)

    # Candidates (V, C): the desired input; 16 directions around the heading at full and
    # half authority; half the nominal; coasting; braking.
    brake = -velocity / dt
    brake_norm = np.sqrt(np.sum(brake * brake, axis=-1))
    brake = brake * np.minimum(1.0, a / np.maximum(brake_norm, 1e-300))[:, None]
    hx, hy = heading[:, :1], heading[:, 1:]
    around_x = (FAN_COS * hx - FAN_SIN * hy) * FAN_SCALE * a[:, None]
    around_y = (FAN_SIN * hx + FAN_COS * hy) * FAN_SCALE * a[:, None]
    cand_x = np.concatenate([desired[:, :1], around_x, 0.5 * base[:, :1], np.zeros((vehicles.size, 1)), brake[:, :1]], axis=1)
    cand_y = np.concatenate([desired[:, 1:], around_y, 0.5 * base[:, 1:], np.zeros((vehicles.size, 1)), brake[:, 1:]], axis=1)
    n_candidates = cand_x.shape[1]

    src, dst = src[mine], dst[mine]
    owner = slot[src]
    ok = _certified(
        src[:, None], dst[:, None], cand_x[owner], cand_y[owner], px, py, vx, vy, a_max, corridor, rho, dt, d_min
    )
    failures = np.bincount((owner[:, None] * n_candidates + np.arange(n_candidates)).ravel(), weights=(~ok).ravel(),
                           minlength=vehicles.size * n_candidates)
    safe = failures.reshape(vehicles.size, n_candidates) == 0
    cost = (cand_x - desired[:, :1]) ** 2 + (cand_y - desired[:, 1:]) ** 2
    if keep_moving:
        cost[:, -2:] += 4.0 * (a * a)[:, None]
    cost = np.where(safe, cost, np.inf)
    choice = np.argmin(cost, axis=1)
    pick = np.arange(vehicles.size)
    chosen = np.stack([cand_x[pick, choice], cand_y[pick, choice]], axis=-1)
    result[vehicles] = np.where(safe.any(axis=1)[:, None], chosen, brake)
    return finish()
