"""Many-vehicle collision-avoidance law of Hoffmann & Tomlin (CDC 2008), Section IV.

Every function is vectorized numpy with batch axes in front: positions and velocities are
``(..., N, 2)``; pairwise quantities are ``(..., N, N)`` where ``[..., i, j]`` describes
neighbour ``j`` as seen by vehicle ``i`` and relative quantities are ``x_j - x_i``.

Avoid set (our interpretation of the missing Fig. 4, docs/paper-notes.md section 5). ``A_ij`` is the
*capsule* of relative positions within ``d`` of the segment from ``0`` to
``-L_ij * v_ij / |v_ij|``: a long region "oriented opposite the direction of relative
velocity", i.e. reaching upstream along the approach of ``j``. Its sides are the paper's
"straight-edge boundaries" (Sec. IV-B.1), its far cap the "curved boundary" (Sec. IV-B.2), and
``L_ij = 0`` leaves the keepout disk ``K``. ``d`` is ``d_min`` grown by a sampled-data margin.
"""

from __future__ import annotations

import numpy as np

from ca_env.config import Flag, check_pair_memory
from ca_env.dynamics import pairwise_displacements, project_to_disk
from shield.geometry import EPS, closest_point_on_segment, norm, safe_normalize
from shield.margin import sampled_data_margin
from shield.result import CapsuleRegions, ShieldResult

COMBINATIONS = ("paper", "centroid", "largest")


def _perp(vectors: np.ndarray) -> np.ndarray:
    """Rotate ``(..., 2)`` vectors by +90 degrees."""
    return np.stack([-vectors[..., 1], vectors[..., 0]], axis=-1)


def avoid_length(relative_velocity: np.ndarray, velocity_i: np.ndarray, a_max_i) -> np.ndarray:
    """Avoid-set length, eq. (20): ``L_ij = v_ij * max(v_i, v_ij) / a_max``.

    With per-vehicle authorities, vehicle ``i`` divides by its *own* ``a_max_i``: ``i`` can
    only count on its own acceleration authority to escape (the neighbour may not evade), so
    a less agile vehicle reacts earlier. ``A_ij`` and ``A_ji`` may therefore differ, in length
    as well as through ``v_i`` vs ``v_j`` -- as they already do in the paper.

    Args:
        relative_velocity: ``(..., 2)`` ``v_j - v_i``, m/s.
        velocity_i: ``(..., 2)`` velocity of vehicle ``i``, m/s (broadcastable).
        a_max_i: ``(...)`` or scalar, acceleration bound of vehicle ``i``, m/s^2 (> 0).

    Returns:
        ``(...)`` length ``L_ij``, m; zero when ``v_ij = 0``.
    """
    v_ij = norm(np.asarray(relative_velocity, dtype=float))
    v_i = norm(np.asarray(velocity_i, dtype=float))
    return v_ij * np.maximum(v_i, v_ij) / np.asarray(a_max_i, dtype=float)


def capsule_segment(relative_velocity: np.ndarray, length: np.ndarray):
    """Core segment of the capsule avoid set ``A_ij`` (Sec. IV-B, Fig. 4 as interpreted above).

    The segment runs from ``0`` to ``-L_ij * v_ij / |v_ij|``, i.e. opposite the relative
    velocity: the positions from which ``j`` is heading towards ``i``.

    Args:
        relative_velocity: ``(..., 2)`` ``v_j - v_i``, m/s.
        length: ``(...)`` ``L_ij``, m (from :func:`avoid_length`).

    Returns:
        ``(start, end)``, each ``(..., 2)``, m. Zero relative velocity gives a zero-length
        segment at the origin (``A_ij = K``).
    """
    relative_velocity = np.asarray(relative_velocity, dtype=float)
    direction = safe_normalize(relative_velocity, fallback=np.zeros(2))
    end = -np.asarray(length, dtype=float)[..., None] * direction
    return np.zeros_like(end), end


def penetration(relative_position: np.ndarray, start: np.ndarray, end: np.ndarray, radius,
                fallback: np.ndarray | None = None):
    """Signed depth of ``p`` in the capsule of ``radius`` around ``[start, end]``.

    Args:
        relative_position: ``(..., 2)`` ``p = x_j - x_i``, m.
        start, end: ``(..., 2)`` capsule segment, m (broadcastable).
        radius: ``(...)`` or scalar capsule radius ``d``, m.
        fallback: ``(..., 2)`` unit normal used when ``p`` lies exactly on a zero-length
            segment (default ``+x``). Must be deterministic; the law passes an antisymmetric
            choice so that coincident vehicles separate.

    Returns:
        ``(depth, normal, on_edge)``:
        ``depth`` ``(...)`` = ``radius - dist(p, segment)``, m, positive inside;
        ``normal`` ``(..., 2)`` outward unit normal at ``p`` (``p - closest``, normalised; for
        ``p`` exactly on the segment, the segment direction rotated by +90 degrees, or
        ``fallback`` for a zero-length segment); ``on_edge`` ``(...)`` bool, True when the
        closest point is strictly inside the segment (a straight edge, Sec. IV-B.1), False on
        a cap (Sec. IV-B.2).
    """
    p = np.asarray(relative_position, dtype=float)
    start = np.asarray(start, dtype=float)
    end = np.asarray(end, dtype=float)
    closest, s = closest_point_on_segment(p, start, end)
    offset = p - closest
    depth = np.asarray(radius, dtype=float) - norm(offset)
    if fallback is None:
        fallback = np.array([1.0, 0.0])
    along = end - start
    on_segment_normal = np.where(np.sum(along * along, axis=-1)[..., None] > EPS, _perp(safe_normalize(along)), fallback)
    normal = safe_normalize(offset, fallback=on_segment_normal)
    return depth, normal, (s > 0.0) & (s < 1.0)


#: Bytes per vehicle pair at the peak of a step of this law (it forms every pair, as the paper does):
#: the peak resident memory of ``ca-eval --scenario random --shield many-vehicle --seeds 1 --max-steps 10``
#: was 1.04 GB at N = 2,000 and 2.19 GB at 3,000, 231 bytes per added pair.
PAIR_BYTES = 230


def many_vehicle_law(positions, velocities, nominal_accelerations, *, d_min, a_max, dt,
                     combination="paper", margin=True) -> ShieldResult:
    """Decentralized many-vehicle shield, Sec. IV, eqs. (19)-(20).

    Vehicle ``i`` is *active* against every neighbour ``j != i`` whose relative position
    lies on or inside the capsule ``A_ij`` (depth >= 0). The capsule radius is
    ``d_eff = d_min + m`` with ``m = sampled_data_margin(v_ij, a_max_i + a_max_j, a_max_i, dt)``
    (our correction of Sec. III's discrete-time margin, shield/margin.py; ``a_bar`` is the
    largest relative acceleration two nominal controllers can produce; it was derived for the
    two-vehicle set and is reused unchanged, not re-derived for the capsule), or the paper's
    own ``m = v_ij * dt`` when ``margin=False``. Inactive vehicles apply the nominal projected onto
    ``|a| <= a_max_i``; active ones apply ``|a| = a_max_i`` in the direction given by
    ``combination``:

    * ``"centroid"``: eq. (19), away from the centroid of the active neighbours,
      ``-normalize(sum_j p_ij)`` (the paper's ``arctan(.) + pi`` read as ``atan2``).
    * ``"largest"``: Sec. IV-B.3, "the input corresponding to the boundary crossed by the
      largest distance": ``-normal`` of the deepest active neighbour, which pushes that
      neighbour's relative state straight back out of its set.
    * ``"paper"`` (default), our reading of Sec. IV as a whole: eq. (19) plus the IV-B.1 logic
      "accelerate directly away from the interior when an edge is crossed". If any active
      neighbour is on a straight edge, use ``-normal`` of the edge crossed by the largest
      distance (IV-B.3); otherwise the centroid rule.

    A zero centroid (symmetric neighbours) falls back to the deepest neighbour's ``-normal``;
    normals themselves never vanish (see :func:`penetration`; the pair fallback is
    ``sign(j - i) * x``, antisymmetric so coincident, co-moving vehicles separate).

    Args:
        positions, velocities, nominal_accelerations: ``(..., N, 2)``, m, m/s, m/s^2.
        d_min: minimum separation between vehicle centres, m.
        a_max: scalar or ``(..., N)`` acceleration bound per vehicle, m/s^2 (> 0).
        dt: control period, s.
        combination: ``"paper"``, ``"centroid"`` or ``"largest"``.
        margin: use the sampled-data margin (True) or the paper's ``v_ij * dt``.

    Returns:
        :class:`shield.result.ShieldResult` with ``accelerations`` ``(..., N, 2)``,
        ``active`` ``(..., N)``, ``threats`` ``(..., N)``, the projected ``nominal`` and
        ``regions``, a :class:`shield.result.CapsuleRegions` with the capsule of every
        active pair ``(i, j)`` around ``p_i``, radius ``d_min`` plus the margin (the sets the
        law tested; empty where nothing is active).
    """
    if not (isinstance(combination, str) and combination in COMBINATIONS):
        raise ValueError(f"unknown combination {combination!r}; valid: {', '.join(COMBINATIONS)}")
    Flag().check("many_vehicle_law: margin", margin)
    positions = np.asarray(positions, dtype=float)
    velocities = np.asarray(velocities, dtype=float)
    n = positions.shape[-2]
    swarms = int(np.prod(positions.shape[:-2], dtype=np.int64))
    check_pair_memory(swarms * n * n, PAIR_BYTES, "the many-vehicle law's N x N pair arrays for {swarms} swarm{plural} "
                      "of N = {n:,} vehicles", "use fewer vehicles, or the robust law (no N x N array)",
                      swarms=swarms, plural="" if swarms == 1 else "s", n=n)
    a_max = np.broadcast_to(np.asarray(a_max, dtype=float), positions.shape[:-1])
    if np.any(a_max <= 0.0):
        raise ValueError("a_max must be positive")
    a_i, a_j = a_max[..., :, None], a_max[..., None, :]

    p, v = pairwise_displacements(positions), pairwise_displacements(velocities)
    v_ij = norm(v)
    length = avoid_length(v, velocities[..., :, None, :], a_i)
    start, end = capsule_segment(v, length)
    grow = sampled_data_margin(v_ij, a_i + a_j, a_i, dt) if margin else v_ij * dt
    radius = d_min + grow
    index = np.arange(n)
    pair_fallback = np.where(index[None, :, None] >= index[:, None, None], [1.0, 0.0], [-1.0, 0.0])
    depth, normal, on_edge = penetration(p, start, end, radius, fallback=pair_fallback)

    pair_active = (depth >= 0.0) & ~np.eye(n, dtype=bool)
    threats = pair_active.sum(axis=-1)
    active = threats > 0

    def deepest_normal(mask):
        k = np.argmax(np.where(mask, depth, -np.inf), axis=-1)
        return np.take_along_axis(normal, k[..., None, None], axis=-2)[..., 0, :]

    away_deepest = -deepest_normal(pair_active)
    if combination == "largest":
        direction = away_deepest
    else:
        centroid = np.sum(np.where(pair_active[..., None], p, 0.0), axis=-2)
        direction = safe_normalize(-centroid, fallback=away_deepest)
        if combination == "paper":
            edge = pair_active & on_edge
            direction = np.where(edge.any(axis=-1)[..., None], -deepest_normal(edge), direction)

    nominal = project_to_disk(np.asarray(nominal_accelerations, dtype=float), a_max)
    accelerations = np.where(active[..., None], a_max[..., None] * direction, nominal)
    return ShieldResult(accelerations=accelerations, active=active, threats=threats, nominal=nominal,
                        regions=_tested_capsules(positions, pair_active, start, end, radius))


def _tested_capsules(positions, pair_active, start, end, radius) -> CapsuleRegions:
    """The capsules ``A_ij`` of the active pairs, in world coordinates around vehicle ``i``.

    Exactly the sets the law tested: segment ``p_i + [start_ij, end_ij]`` and radius
    ``d_min + grow_ij``. One ``np.nonzero`` on the ``(B, N, N)`` mask, then gathers.
    """
    n = positions.shape[-2]
    row, i, j = np.nonzero(pair_active.reshape(-1, n, n))
    centre = np.broadcast_to(positions, pair_active.shape[:-1] + (2,)).reshape(-1, n, 2)[row, i]
    flat = (row, i, j)
    return CapsuleRegions(
        copy=row, start=centre + np.broadcast_to(start, pair_active.shape + (2,)).reshape(-1, n, n, 2)[flat],
        end=centre + np.broadcast_to(end, pair_active.shape + (2,)).reshape(-1, n, n, 2)[flat],
        radius=np.broadcast_to(radius, pair_active.shape).reshape(-1, n, n)[flat],
        pair_copy=row, pairs=np.stack([i, j], axis=-1))
