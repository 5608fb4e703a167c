"""Two-vehicle optimal collision avoidance (Hoffmann & Tomlin, CDC 2008, Sec. III).

Conventions: batch axes in front, planar vectors on the last axis (size 2). Relative
quantities are always ``x_j - x_i`` (``relative_position = p_j - p_i``,
``relative_velocity = v_j - v_i``), seen from vehicle ``i``. Units: m, m/s, m/s^2, rad.

Corrections and interpretations of the paper (see ``docs/paper-notes.md``):

* Eq. (14) has the wrong sign: we use ``phi = atan2(vy, vx) + pi/2``, so that rotating the
  relative frame by ``-phi`` turns the relative velocity into ``(0, -v)``, the frame that
  eqs. (15)-(17) assume (section 1). The frame is computed once, by ``_frame``, and every
  rotation into it and back goes through ``_into_frame`` / ``_out_of_frame``.
* Eqs. (15)-(17) are written with ``2 a_max`` in the text but are exact for a *relative*
  acceleration authority ``alpha`` (docs/paper-notes.md section 2). ``alpha`` is an explicit
  argument; :func:`alpha_for` picks ``a_i`` ("single": only vehicle ``i`` evades, the equations as
  printed with ``a_max``) or ``a_i + a_j`` ("cooperative", the paper's text).
* The ``d`` in eq. (16) is ``d_min`` (section 2).
* The avoid set in the rotated frame is the keepout disk ``|p| < d_min`` plus, for ``y >= 0``,
  ``|x| < x_b(y)`` below ``y_top = y(theta_c)``. Note ``y_top`` equals the head-on stopping
  distance ``d_min + v^2 / (2 alpha)`` only when ``v^2 <= 2 d_min alpha``; faster, swerving
  beats braking and ``y_top = v sqrt(2 d_min / alpha)`` (smaller, by AM-GM; section 3).
  :func:`avoid_set_polygon` draws this region.
* Evasion direction: the paper solves eq. (16) at the current ``y`` (exact only on the
  boundary). By default we use the angle that is optimal for the current state
  (:func:`optimal_closest_approach_angle`); the literal recipe is kept as ``paper_angle=True``.
* The discrete-time margin is ours, :mod:`shield.margin` (section 4).

The brute-force references these functions are tested against live in :mod:`shield.testing`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ca_env.config import Flag
from ca_env.dynamics import pairwise_displacements, project_to_disk
from shield.geometry import EPS, norm, rotate, safe_normalize
from shield.margin import sampled_data_margin
from shield.result import ShieldResult

ALPHA_MODES = ("single", "cooperative")


def _f(x) -> np.ndarray:
    return np.asarray(x, dtype=float)


def _frame(relative_velocity: np.ndarray):
    """``(cos phi, sin phi, speed)`` of the corrected eq. (14), computed without trig.

    ``cos phi = -vy / v`` and ``sin phi = vx / v``; ``phi = 0`` for ``v < 1e-12``. Computing
    them algebraically makes the frame exactly antisymmetric under ``x_ij -> x_ji``. Every
    rotation in this module goes through this and the pair :func:`_into_frame` /
    :func:`_out_of_frame`.
    """
    v = _f(relative_velocity)
    speed = norm(v)
    moving = speed > EPS
    safe = np.where(moving, speed, 1.0)
    return np.where(moving, -v[..., 1] / safe, 1.0), np.where(moving, v[..., 0] / safe, 0.0), speed


def _into_frame(vectors: np.ndarray, cos_phi, sin_phi) -> np.ndarray:
    """Rotate ``(..., 2)`` world-frame vectors by ``-phi`` into the frame of eqs. (15)-(17)."""
    x, y = vectors[..., 0], vectors[..., 1]
    return np.stack([cos_phi * x + sin_phi * y, -sin_phi * x + cos_phi * y], axis=-1)


def _out_of_frame(vectors: np.ndarray, cos_phi, sin_phi) -> np.ndarray:
    """Rotate ``(..., 2)`` rotated-frame vectors by ``+phi`` back to the world frame."""
    x, y = vectors[..., 0], vectors[..., 1]
    return np.stack([cos_phi * x - sin_phi * y, sin_phi * x + cos_phi * y], axis=-1)


def rotation_angle(relative_velocity: np.ndarray) -> np.ndarray:
    """Rotation angle of the avoid region, corrected eq. (14).

    The paper prints ``atan2(vy, vx) - pi/2``; rotating by minus that gives ``(0, +v)``. We use
    ``phi = atan2(vy, vx) + pi/2`` so that rotating by ``-phi`` gives ``(0, -v)``
    (docs/paper-notes.md section 1). Returned as ``atan2(sin phi, cos phi)`` of the frame the
    law uses, i.e. wrapped to ``(-pi, pi]``.

    Args:
        relative_velocity: ``(..., 2)`` ``v_j - v_i``, m/s.

    Returns:
        ``(...)`` phi, rad, in ``(-pi, pi]``; 0 where the relative velocity is zero (|v| < 1e-12).
    """
    c, s, _ = _frame(relative_velocity)
    return np.arctan2(s, c)


def to_rotated_frame(relative_position: np.ndarray, relative_velocity: np.ndarray):
    """Rotate the relative position by ``-phi`` (corrected eq. (14)).

    In this frame the relative velocity is ``(0, -speed)``, so ``y > 0`` means approaching.

    Args:
        relative_position: ``(..., 2)`` ``p_j - p_i``, m.
        relative_velocity: ``(..., 2)`` ``v_j - v_i``, m/s.

    Returns:
        ``(position_rot (..., 2) m, speed (...) m/s)``. Zero velocity: identity rotation.
    """
    c, s, speed = _frame(relative_velocity)
    return _into_frame(_f(relative_position), c, s), speed


def _sin_critical(speed, d_min, alpha) -> np.ndarray:
    """``sin theta_c`` of eq. (17) (alpha instead of a_max, d = d_min)."""
    v2 = _f(speed) ** 2
    lim = 2.0 * _f(d_min) * _f(alpha)
    return np.where(v2 > lim, np.sqrt(lim / np.where(v2 > lim, v2, 1.0)), 1.0)


def critical_angle(speed, d_min, alpha) -> np.ndarray:
    """Critical angle theta_c, eq. (17), with relative authority ``alpha`` for ``a_max``.

    ``theta_c = arcsin(sqrt(2 d_min alpha / v^2))`` if ``2 d_min alpha < v^2`` else ``pi/2``.

    Args:
        speed: ``(...)`` relative speed, m/s. d_min: m. alpha: m/s^2 (> 0). Broadcast.

    Returns:
        ``(...)`` theta_c, rad, in ``(0, pi/2]``.
    """
    return np.arcsin(_sin_critical(speed, d_min, alpha))


def boundary_point(theta0, speed, d_min, alpha) -> np.ndarray:
    """Avoid-set boundary point for closest-approach angle ``theta0``, eqs. (15)-(16).

    Rotated frame; ``alpha`` replaces ``a_max`` and ``d`` in eq. (16) is ``d_min``:
    ``x = d cos th - v^2/(2 alpha) sin^2 th cos th``,
    ``y = (d + v^2/alpha) sin th - v^2/(2 alpha) sin^3 th``.

    Args:
        theta0: ``(...)`` rad. speed: m/s. d_min: m. alpha: m/s^2 (> 0). Broadcast.

    Returns:
        ``(..., 2)`` boundary point, m.
    """
    k = _f(speed) ** 2 / (2.0 * _f(alpha))
    d = _f(d_min)
    c, s = np.cos(theta0), np.sin(theta0)
    return np.stack(np.broadcast_arrays(c * (d - k * s * s), s * (d + 2.0 * k - k * s * s)), axis=-1)


def _cubic(z, k, d):
    """Right side of eq. (16) in ``z = sin theta0``: ``-k z^3 + (d + 2k) z``, ``k = v^2/(2 alpha)``."""
    return z * (d + 2.0 * k - k * z * z)


def closest_approach_angle(y, speed, d_min, alpha, iterations: int = 60) -> np.ndarray:
    """Closest-approach angle theta0 for rotated-frame height ``y``, by inverting eq. (16).

    Solves ``-(v^2/(2 alpha)) z^3 + (d_min + v^2/alpha) z - y = 0`` for ``z = sin theta0`` in
    ``[0, sin theta_c]`` (eq. (17)), where the cubic is increasing, by vectorized bisection.
    ``y`` is clipped to ``[0, y_top]``. ``alpha`` replaces ``a_max``; ``d = d_min``.

    Args:
        y: ``(...)`` rotated-frame y, m. speed: m/s. d_min: m. alpha: m/s^2 (> 0). Broadcast.

    Returns:
        ``(...)`` theta0 in ``[0, theta_c]``, rad.
    """
    y, v, d, a = np.broadcast_arrays(_f(y), _f(speed), _f(d_min), _f(alpha))
    k = v * v / (2.0 * a)
    z_c = _sin_critical(v, d, a)
    y_top = _cubic(z_c, k, d)
    lo, hi = np.zeros_like(z_c), z_c
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        below = _cubic(mid, k, d) < y
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    z = np.where(y <= 0.0, 0.0, np.where(y >= y_top, z_c, 0.5 * (lo + hi)))
    return np.arcsin(np.clip(z, 0.0, 1.0))


def in_avoid_set(relative_position, relative_velocity, d_min, alpha) -> np.ndarray:
    """Whether the relative state lies in the two-vehicle avoid set A_ij (Sec. III-B).

    True iff ``|p| < d_min`` (keepout), or in the rotated frame (corrected eq. (14))
    ``y >= 0``, ``y <= y_top = y(theta_c)`` and ``|x| < x_b(y)``, with ``x_b`` eq. (15) at the
    closest-approach angle solving eq. (16), and theta_c eq. (17); ``alpha`` replaces
    ``a_max`` and ``d = d_min``. This is the exact region bounded by the polygon the paper
    describes (theta0 in ``[0, theta_c]`` mirrored about the y axis).

    Args:
        relative_position: ``(..., 2)`` ``p_j - p_i``, m.
        relative_velocity: ``(..., 2)`` ``v_j - v_i``, m/s.
        d_min: keepout radius, m; alpha: relative acceleration authority, m/s^2 (> 0);
            scalars or arrays broadcasting over ``...``.

    Returns:
        ``(...)`` bool.
    """
    rot, speed = to_rotated_frame(relative_position, relative_velocity)
    return _in_avoid_set(_f(relative_position), rot, speed, d_min, alpha)


def _in_avoid_set(p, rot, speed, d_min, alpha) -> np.ndarray:
    """:func:`in_avoid_set` given the world-frame ``p``, its rotated ``rot`` and the speed."""
    x, y = rot[..., 0], rot[..., 1]
    d, a = _f(d_min), _f(alpha)
    k = speed**2 / (2.0 * a)
    y_top = _cubic(_sin_critical(speed, d, a), k, d)
    x_b = boundary_point(closest_approach_angle(y, speed, d, a), speed, d, a)[..., 0]
    region = (y >= 0.0) & (y <= y_top) & (np.abs(x) < x_b)
    return (norm(p) < d) | region


def optimal_closest_approach_angle(position_rot, speed, alpha, iterations: int = 60) -> np.ndarray:
    """Closest-approach angle of the best constant-direction evasion from the *current* state.

    Eliminating ``d`` from eqs. (15)-(16) (alpha for a_max) gives the condition for the state
    to lie on the boundary of ``A(d')`` for some ``d'``: ``cos th (y / sin th - v^2/alpha) = |x|``.
    On ``s = sin th`` in ``[0, min(1, y alpha / v^2)]`` (where ``d' >= 0`` and ``th <= theta_c(d')``)
    ``sqrt(1 - s^2) (y - s v^2/alpha) - |x| s`` decreases from ``y`` to ``<= 0``, so the root is
    unique; we bisect. Accelerating along it (eq. (13)) attains ``max_theta min_t |p(t)| = d'``.
    On the boundary of ``A(d)`` it equals :func:`closest_approach_angle` of ``y`` (the paper's
    recipe, Sec. III-B end); inside the set the paper's ``y``-only angle is suboptimal.

    Args:
        position_rot: ``(..., 2)`` rotated-frame position (use for ``y >= 0``), m.
        speed: ``(...)`` m/s. alpha: m/s^2 (> 0).

    Returns:
        ``(...)`` theta0 in ``[0, pi/2]`` for ``|x|`` (mirror for ``x < 0``), rad.
    """
    x, y, k2, _ = np.broadcast_arrays(np.abs(position_rot[..., 0]), np.maximum(position_rot[..., 1], 0.0),
                                      _f(speed) ** 2 / _f(alpha), 0.0)
    lo, hi = np.zeros_like(y), np.where(y < k2, y / np.where(y < k2, k2, 1.0), 1.0)
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        ahead = np.sqrt(1.0 - mid * mid) * (y - k2 * mid) - x * mid > 0.0
        lo, hi = np.where(ahead, mid, lo), np.where(ahead, hi, mid)
    return np.arcsin(np.clip(0.5 * (lo + hi), 0.0, 1.0))


def evasion_direction(relative_position, relative_velocity, d_min, alpha, *, paper_angle: bool = False):
    """Unit acceleration direction for vehicle ``i`` to evade ``j``, eq. (13) (Sec. III-B end).

    Vehicle ``j`` accelerates along theta0 in the rotated frame (away from the closest-approach
    point on the keepout circle, eq. (13)); vehicle ``i`` accelerates opposite to it, rotated
    back by phi (corrected eq. (14)); for rotated ``x < 0`` theta0 is mirrored,
    ``theta0 -> pi - theta0``. By default theta0 is the optimum for the current state
    (:func:`optimal_closest_approach_angle`, exact max-min); ``paper_angle=True`` takes the
    paper's literal recipe, eq. (16) solved at the current ``y`` with ``d = d_min`` and alpha
    for a_max (:func:`closest_approach_angle`). Both agree on the avoid-set boundary; inside
    it the literal one loses separation (a sampled loop reached 1.97 m < d_min = 2 m).
    If the vehicles move apart (``y < 0``) or the relative velocity is zero, ``i`` accelerates
    straight away from ``j``, ``-p/|p|``; with coincident positions too, along the relative
    velocity rotated by -90 deg (``(0, -1)`` if it is zero as well).

    The result is exactly antisymmetric, ``evasion_direction(x_ij) == -evasion_direction(x_ji)``,
    so both vehicles push the relative state the same way -- except at ``p = v = 0``, where
    no antisymmetric choice exists (:func:`two_vehicle_law` breaks that tie by index).

    Args:
        relative_position: ``(..., 2)`` ``p_j - p_i``, m.
        relative_velocity: ``(..., 2)`` ``v_j - v_i``, m/s.
        d_min: m (used only with ``paper_angle``); alpha: m/s^2 (> 0); broadcast over ``...``.

    Returns:
        ``(..., 2)`` unit vectors.
    """
    p, v = _f(relative_position), _f(relative_velocity)
    c, s, speed = _frame(v)
    return _evasion_direction(p, v, _into_frame(p, c, s), c, s, speed, d_min, alpha, paper_angle)


def _evasion_direction(p, v, rot, c, s, speed, d_min, alpha, paper_angle: bool) -> np.ndarray:
    """:func:`evasion_direction` given ``p``, ``v``, the rotated ``rot`` and the frame ``(c, s, speed)``."""
    if paper_angle:
        theta0 = closest_approach_angle(rot[..., 1], speed, d_min, alpha)
    else:
        theta0 = optimal_closest_approach_angle(rot, speed, alpha)
    theta0 = np.where(rot[..., 0] < 0.0, np.pi - theta0, theta0)
    toward_cpa = _out_of_frame(np.stack([np.cos(theta0), np.sin(theta0)], axis=-1), c, s)  # j's direction
    fallback = rotate(safe_normalize(v), -0.5 * np.pi)
    away = safe_normalize(-p, fallback=np.broadcast_to(fallback, p.shape))
    use_cpa = (rot[..., 1] >= 0.0) & (speed > EPS)
    return np.where(use_cpa[..., None], -toward_cpa, away)


def alpha_for(a_i, a_j, mode: str) -> np.ndarray:
    """Relative acceleration authority alpha for eqs. (15)-(17) (docs/paper-notes.md section 2).

    Args:
        a_i, a_j: acceleration bounds of vehicles i and j, m/s^2.
        mode: "single" -> ``a_i`` (the paper's equations with a_max; safe even if j does not
            evade) or "cooperative" -> ``a_i + a_j`` (the paper's text: both evade).

    Raises:
        ValueError: for any other mode.
    """
    if mode == "single":
        return _f(a_i)
    if mode == "cooperative":
        return _f(a_i) + _f(a_j)
    raise ValueError(f"unknown alpha_mode {mode!r}; expected one of {ALPHA_MODES}")


def avoid_set_polygon(center, relative_velocity, d_min: float, alpha: float, n: int = 32) -> np.ndarray:
    """Polygon of the two-vehicle avoid set (Sec. III-B), centred on vehicle ``i``, for drawing.

    In the rotated frame of the corrected eq. (14) (relative velocity ``(0, -v)``, so
    ``y > 0`` is upstream, where ``j`` comes from) the boundary is eqs. (15)-(16),
    :func:`boundary_point`, for ``theta0`` in ``[0, theta_c]`` (eq. (17),
    :func:`critical_angle`), mirrored about the y axis and closed by the keepout arc
    ``|p| = d_min`` for ``y < 0``: the region :func:`in_avoid_set` tests. It is rotated back
    by ``+phi`` (the same frame as the law) and translated to ``center``.

    Head-on with ``v^2 <= 2 d_min alpha`` the tip is at the stopping distance
    ``d_min + v^2 / (2 alpha)`` upstream; faster it is ``v sqrt(2 d_min / alpha)``
    (docs/paper-notes.md section 3).

    Args:
        center: ``(2,)`` position of vehicle ``i``, m.
        relative_velocity: ``(2,)`` ``v_j - v_i``, m/s.
        d_min: keepout radius, m (> 0); the law passes its grown ``d_eff``.
        alpha: relative acceleration authority, m/s^2 (> 0); ``a_max_i`` for the paper's
            equations as printed (only ``i`` evades), ``a_i + a_j`` for the cooperative set.
        n: points per side of the boundary (>= 3).

    Returns:
        ``(M, 2)`` vertices in world coordinates, counter-clockwise: the positions of ``j``
        for which ``i`` must evade.

    Raises:
        ValueError: for a non-positive or non-finite ``d_min`` or ``alpha``, or ``n < 3``.
    """
    if not (np.isfinite(d_min) and d_min > 0):
        raise ValueError(f"d_min must be finite and > 0, got {d_min!r}")
    if not (np.isfinite(alpha) and alpha > 0):
        raise ValueError(f"alpha must be finite and > 0, got {alpha!r}")
    n = int(n)
    if n < 3:
        raise ValueError(f"n must be >= 3, got {n!r}")
    center = _f(center).reshape(2)
    c, s, speed = _frame(_f(relative_velocity).reshape(2))
    theta = np.linspace(0.0, float(critical_angle(speed, d_min, alpha)), n)
    right = boundary_point(theta, speed, d_min, alpha)
    # The two sides meet on the axis at theta_c (x(theta_c) = 0 in both regimes of eq. (17)),
    # so the mirrored side starts one point lower.
    left = right[-2::-1] * np.array([-1.0, 1.0])
    arc = np.linspace(np.pi, 2.0 * np.pi, 2 * (n // 2) + 1)[1:-1]  # odd count: includes the far point
    bottom = float(d_min) * np.stack([np.cos(arc), np.sin(arc)], axis=-1)
    return center + _out_of_frame(np.concatenate([right, left, bottom]), c, s)


@dataclass(frozen=True)
class TwoVehicleRegions:
    """The avoid sets :func:`two_vehicle_law` found a vehicle in, for a whole batch.

    One entry per active vehicle ``i`` (its pair is ``(i, 1 - i)``). Leading batch axes are
    flattened: ``copy`` is the batch row. Only arrays are stored; :meth:`select` makes the
    polygons (:func:`avoid_set_polygon`) of one row when asked, for drawing.

    Attributes:
        copy: ``(C,)`` int, batch row of each region.
        pairs: ``(C, 2)`` int ``(i, j)``, vehicle indices within the row.
        center: ``(C, 2)`` position of vehicle ``i``, m.
        relative_velocity: ``(C, 2)`` ``v_j - v_i``, m/s.
        d_eff: ``(C,)`` keepout radius the law tested, ``d_min`` plus its margin, m.
        alpha: ``(C,)`` relative acceleration authority the law tested, m/s^2.
    """

    copy: np.ndarray
    pairs: np.ndarray
    center: np.ndarray
    relative_velocity: np.ndarray
    d_eff: np.ndarray
    alpha: np.ndarray

    def select(self, copy: int, n: int = 32) -> tuple[list[np.ndarray], np.ndarray]:
        """``(outlines, pairs)`` of batch row ``copy``: ``(M, 2)`` polygons (m) and ``(P, 2)`` pairs."""
        mine = np.flatnonzero(self.copy == copy)
        outlines = [avoid_set_polygon(self.center[k], self.relative_velocity[k], float(self.d_eff[k]),
                                      float(self.alpha[k]), n) for k in mine]
        return outlines, self.pairs[mine]


def two_vehicle_law(positions, velocities, nominal_accelerations, *, d_min, a_max, dt,
                    alpha_mode: str = "single", margin: bool = True, paper_angle: bool = False) -> ShieldResult:
    """Optimal two-vehicle switching law of Sec. III, for exactly two vehicles.

    Each vehicle ``i`` tests the relative state ``x_j - x_i`` against the avoid set (with
    ``alpha = alpha_for(a_i, a_j, alpha_mode)`` and keepout grown to ``d_eff``) and, if inside,
    applies ``a_max_i * evasion_direction`` (eq. (13)); otherwise its nominal acceleration,
    projected onto ``|a| <= a_max_i``. ``d_eff = d_min + sampled_data_margin(v_ij, a_i + a_j,
    alpha, dt)`` with ``margin=True`` (our correction, docs/paper-notes.md section 4), else the
    paper's ``d_min + v_ij dt``. Both vehicles reach the same decision whenever alpha and d_eff agree
    (cooperative mode, or equal a_max), since the rotated relative state is exactly symmetric.

    Args:
        positions, velocities, nominal_accelerations: ``(..., 2, 2)`` (m, m/s, m/s^2).
        d_min: keepout radius, m. a_max: ``(..., 2)`` per-vehicle bounds or scalar, m/s^2.
        dt: control period, s. alpha_mode: "single" or "cooperative" (see :func:`alpha_for`).
        margin: use the sampled-data margin (True) or the paper's ``v_ij dt`` (False).
        paper_angle: evade along the paper's ``y``-only closest-approach angle instead of the
            state-optimal one (see :func:`evasion_direction`); for comparison only.

    Returns:
        ShieldResult with ``threats`` = 1 where active and ``regions`` a
        :class:`TwoVehicleRegions` holding, for every active vehicle, the avoid set it tested
        (``d_eff`` and ``alpha`` included; empty where nothing is active).

    Raises:
        ValueError: if the vehicle axis is not 2, for an unknown ``alpha_mode``, or a
            ``margin``/``paper_angle`` that is not a bool.
    """
    for name, value in (("margin", margin), ("paper_angle", paper_angle)):
        Flag().check(f"two_vehicle_law: {name}", value)
    if not (isinstance(alpha_mode, str) and alpha_mode in ALPHA_MODES):
        raise ValueError(f"unknown alpha_mode {alpha_mode!r}; expected one of {ALPHA_MODES}")
    p, v, nominal = (_f(x) for x in (positions, velocities, nominal_accelerations))
    for name, arr in (("positions", p), ("velocities", v), ("nominal_accelerations", nominal)):
        if arr.ndim < 2 or arr.shape[-2:] != (2, 2):
            n = arr.shape[-2] if arr.ndim >= 2 else None
            raise ValueError(f"the two-vehicle law needs exactly 2 vehicles, got {name} with shape "
                             f"{arr.shape} (N={n}); use law='robust' or 'many-vehicle' for N != 2")
    shape = np.broadcast_shapes(p.shape, v.shape, nominal.shape)
    p, v, nominal = (np.broadcast_to(x, shape) for x in (p, v, nominal))
    a_max = np.broadcast_to(_f(a_max), shape[:-1])
    a_other = a_max[..., ::-1]
    alpha = alpha_for(a_max, a_other, alpha_mode)
    # x_j - x_i for j = 1 - i: entries [..., 0, 1] and [..., 1, 0], i.e. 1 and 2 of the flat 2 x 2 table.
    rel_p, rel_v = (pairwise_displacements(x).reshape(shape[:-2] + (4, 2))[..., 1:3, :] for x in (p, v))
    c, s, speed = _frame(rel_v)
    rot = _into_frame(rel_p, c, s)
    grow = sampled_data_margin(speed, a_max + a_other, alpha, dt) if margin else speed * dt
    d_eff = _f(d_min) + grow
    active = _in_avoid_set(rel_p, rot, speed, d_eff, alpha)
    direction = _evasion_direction(rel_p, rel_v, rot, c, s, speed, d_eff, alpha, paper_angle)
    # p = v = 0 has no antisymmetric direction: let vehicle 1 mirror vehicle 0.
    degenerate = (norm(rel_p[..., 0, :]) < EPS) & (speed[..., 0] < EPS)
    direction[..., 1, :] = np.where(degenerate[..., None], -direction[..., 0, :], direction[..., 1, :])
    projected = project_to_disk(nominal, a_max)
    accelerations = np.where(active[..., None], a_max[..., None] * direction, projected)
    row, i = np.nonzero(active.reshape(-1, 2))
    regions = TwoVehicleRegions(
        copy=row, pairs=np.stack([i, 1 - i], axis=-1), center=p.reshape(-1, 2, 2)[row, i],
        relative_velocity=rel_v.reshape(-1, 2, 2)[row, i],
        d_eff=np.broadcast_to(d_eff, active.shape).reshape(-1, 2)[row, i],
        alpha=np.broadcast_to(alpha, active.shape).reshape(-1, 2)[row, i])
    return ShieldResult(accelerations, active, active.astype(int), projected, regions=regions)
