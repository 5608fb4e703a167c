"""Two-vehicle optimal collision avoidance (Hoffmann & Tomlin, CDC 2008, Sec. III).

Conventions: batch axes in front, planar vectors on the last axis (size 2). Relative
quantities are always ``x_j - x_i`` (``relative_position = p_j - p_i``,
``relative_velocity = v_j - v_i``), seen from vehicle ``i``. Units: m, m/s, m/s^2, rad.

Corrections and interpretations of the paper (see ``/work/shared/paper/NOTES.md``):

* Eq. (14) has the wrong sign: we use ``phi = atan2(vy, vx) + pi/2``, so that rotating the
  relative frame by ``-phi`` turns the relative velocity into ``(0, -v)``, the frame that
  eqs. (15)-(17) assume.
* Eqs. (15)-(17) are written with ``2 a_max`` in the text but are exact for a *relative*
  acceleration authority ``alpha`` (NOTES.md section 2). ``alpha`` is an explicit argument;
  :func:`alpha_for` picks ``a_i`` ("single": only vehicle ``i`` evades, the equations as
  printed with ``a_max``) or ``a_i + a_j`` ("cooperative", the paper's text).
* The ``d`` in eq. (16) is ``d_min``.
* The avoid set in the rotated frame is the keepout disk ``|p| < d_min`` plus, for ``y >= 0``,
  ``|x| < x_b(y)`` below ``y_top = y(theta_c)``. Note ``y_top`` equals the head-on stopping
  distance ``d_min + v^2 / (2 alpha)`` only when ``v^2 <= 2 d_min alpha``; faster, swerving
  beats braking and ``y_top = v sqrt(2 d_min / alpha)`` (smaller, by AM-GM).
* Evasion direction: the paper solves eq. (16) at the current ``y`` (exact only on the
  boundary). By default we use the angle that is optimal for the current state
  (:func:`optimal_closest_approach_angle`); the literal recipe is kept as ``paper_angle=True``.
"""

from __future__ import annotations

import numpy as np

from shield.geometry import EPS, norm, rotate, safe_normalize
from shield.margin import sampled_data_margin
from shield.result import ShieldResult

ALPHA_MODES = ("single", "cooperative")


def _f(x) -> np.ndarray:
    return np.asarray(x, dtype=float)


def _frame(relative_velocity: np.ndarray):
    """``(cos phi, sin phi, speed)`` of the corrected eq. (14), computed without trig.

    ``cos phi = -vy / v`` and ``sin phi = vx / v``; ``phi = 0`` for ``v < 1e-12``. Computing
    them algebraically makes the frame exactly antisymmetric under ``x_ij -> x_ji``.
    """
    v = _f(relative_velocity)
    speed = norm(v)
    moving = speed > EPS
    safe = np.where(moving, speed, 1.0)
    return np.where(moving, -v[..., 1] / safe, 1.0), np.where(moving, v[..., 0] / safe, 0.0), speed


def rotation_angle(relative_velocity: np.ndarray) -> np.ndarray:
    """Rotation angle of the avoid region, corrected eq. (14).

    The paper prints ``atan2(vy, vx) - pi/2``; rotating by minus that gives ``(0, +v)``. We use
    ``phi = atan2(vy, vx) + pi/2`` so that rotating by ``-phi`` gives ``(0, -v)``.

    Args:
        relative_velocity: ``(..., 2)`` ``v_j - v_i``, m/s.

    Returns:
        ``(...)`` phi, rad; 0 where the relative velocity is zero (|v| < 1e-12).
    """
    v = _f(relative_velocity)
    return np.where(norm(v) > EPS, np.arctan2(v[..., 1], v[..., 0]) + 0.5 * np.pi, 0.0)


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
    p = _f(relative_position)
    x = c * p[..., 0] + s * p[..., 1]
    y = -s * p[..., 0] + c * p[..., 1]
    return np.stack([x, y], axis=-1), speed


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
    x, y = rot[..., 0], rot[..., 1]
    d, a = _f(d_min), _f(alpha)
    k = speed**2 / (2.0 * a)
    y_top = _cubic(_sin_critical(speed, d, a), k, d)
    x_b = boundary_point(closest_approach_angle(y, speed, d, a), speed, d, a)[..., 0]
    region = (y >= 0.0) & (y <= y_top) & (np.abs(x) < x_b)
    return (norm(_f(relative_position)) < d) | region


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
    p = _f(relative_position)
    c, s, speed = _frame(relative_velocity)
    rot, _ = to_rotated_frame(p, relative_velocity)
    if paper_angle:
        theta0 = closest_approach_angle(rot[..., 1], speed, d_min, alpha)
    else:
        theta0 = optimal_closest_approach_angle(rot, speed, alpha)
    theta0 = np.where(rot[..., 0] < 0.0, np.pi - theta0, theta0)
    ux, uy = np.cos(theta0), np.sin(theta0)
    toward_cpa = np.stack([c * ux - s * uy, s * ux + c * uy], axis=-1)  # j's direction, rotated by +phi
    fallback = rotate(safe_normalize(_f(relative_velocity)), -0.5 * np.pi)
    away = safe_normalize(-p, fallback=np.broadcast_to(fallback, p.shape))
    use_cpa = (rot[..., 1] >= 0.0) & (speed > EPS)
    return np.where(use_cpa[..., None], -toward_cpa, away)


def alpha_for(a_i, a_j, mode: str) -> np.ndarray:
    """Relative acceleration authority alpha for eqs. (15)-(17) (NOTES.md section 2).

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


def min_distance_constant_acceleration(relative_position, relative_velocity, acceleration, horizon=None):
    """Exact ``min_{0 <= t <= horizon} |p + v t + a t^2 / 2|`` (horizon None: ``t >= 0``).

    Candidates: ``t = 0``, the horizon, the real parts of the roots of the cubic
    ``d/dt |r|^2 / 2 = |a|^2/2 t^3 + 3/2 (v.a) t^2 + (|v|^2 + p.a) t + p.v`` (companion-matrix
    eigenvalues, batched) and the zero-acceleration stationary time ``-p.v/|v|^2``, all
    clipped to ``[0, horizon]``. Every candidate is a feasible time, and the minimiser is one
    of them, so the min over candidates is exact.

    Args:
        relative_position, relative_velocity, acceleration: ``(..., 2)``, broadcastable (m, m/s,
            m/s^2). horizon: s, scalar or ``(...)``, or None.

    Returns:
        ``(...)`` minimum distance, m.
    """
    p, v, a = np.broadcast_arrays(_f(relative_position), _f(relative_velocity), _f(acceleration))
    dot = lambda u, w: np.sum(u * w, axis=-1)  # noqa: E731
    aa, va, vv, pa, pv = dot(a, a), dot(v, a), dot(v, v), dot(p, a), dot(p, v)
    has_a = aa > EPS**2
    lead = np.where(has_a, 0.5 * aa, 1.0)
    coef = np.stack([1.5 * va, vv + pa, pv], axis=-1) / lead[..., None]  # monic t^3 + c2 t^2 + c1 t + c0
    coef = np.where(has_a[..., None], coef, 0.0)
    companion = np.zeros(p.shape[:-1] + (3, 3))
    companion[..., 0, :] = -coef
    companion[..., 1, 0] = companion[..., 2, 1] = 1.0
    roots = np.linalg.eigvals(companion).real if companion.size else np.zeros(p.shape[:-1] + (3,))
    t_lin = -pv / np.where(vv > EPS**2, vv, 1.0)
    t_max = np.inf if horizon is None else np.broadcast_to(_f(horizon), aa.shape)[..., None]
    t_end = np.zeros_like(aa) if horizon is None else np.broadcast_to(_f(horizon), aa.shape)
    t = np.concatenate([roots, t_lin[..., None], t_end[..., None], np.zeros_like(aa)[..., None]], axis=-1)
    t = np.clip(np.nan_to_num(t, nan=0.0, posinf=0.0, neginf=0.0), 0.0, t_max)[..., None]
    r = p[..., None, :] + v[..., None, :] * t + 0.5 * a[..., None, :] * t * t
    return norm(r).min(axis=-1)


def brute_force_max_min_distance(relative_position, relative_velocity, alpha, n_directions: int = 720,
                                 refine_iterations: int = 40) -> np.ndarray:
    """``max_theta min_{t>=0} |p(t)|`` over constant relative accelerations ``alpha (cos, sin)``.

    Dense grid of ``n_directions`` angles, then golden-section refinement within one grid
    step of the best angle. Validation only. Shapes: ``(..., 2)`` inputs -> ``(...)`` m.
    """
    p, v = np.broadcast_arrays(_f(relative_position), _f(relative_velocity))
    alpha = np.broadcast_to(_f(alpha), p.shape[:-1])

    def value(theta):  # theta (..., m) -> (..., m)
        acc = alpha[..., None, None] * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
        return min_distance_constant_acceleration(p[..., None, :], v[..., None, :], acc)

    step = 2.0 * np.pi / n_directions
    grid = value(np.broadcast_to(np.arange(n_directions) * step, p.shape[:-1] + (n_directions,)))
    best = np.take_along_axis(grid, grid.argmax(axis=-1)[..., None], -1)[..., 0]
    centre = grid.argmax(axis=-1) * step
    g = (np.sqrt(5.0) - 1.0) / 2.0
    lo, hi = centre - step, centre + step
    c, d = hi - g * (hi - lo), lo + g * (hi - lo)
    fc, fd = value(c[..., None])[..., 0], value(d[..., None])[..., 0]
    for _ in range(refine_iterations):
        left = fc > fd  # maximum in [lo, d]
        hi, lo = np.where(left, d, hi), np.where(left, lo, c)
        new = np.where(left, hi - g * (hi - lo), lo + g * (hi - lo))
        f_new = value(new[..., None])[..., 0]
        c, d, fc, fd = (np.where(left, new, d), np.where(left, c, new),
                        np.where(left, f_new, fd), np.where(left, fc, f_new))
    return np.maximum(best, np.maximum(fc, fd))


def brute_force_in_avoid_set(relative_position, relative_velocity, d_min, alpha, n_directions: int = 720):
    """Reference avoid-set test: True iff no constant-direction relative acceleration of magnitude
    ``alpha`` keeps ``min_{t>=0} |p(t)| >= d_min`` (exact by eq. (13), NOTES.md section 2).

    Shapes: ``(..., 2)`` inputs, ``d_min``/``alpha`` broadcast -> ``(...)`` bool. Validation only.
    """
    return brute_force_max_min_distance(relative_position, relative_velocity, alpha, n_directions) < _f(d_min)


def _project(acc, a_max):
    """Project ``(..., 2)`` accelerations onto the disk ``|a| <= a_max`` (``(...)``)."""
    length = norm(acc)
    return acc * np.minimum(1.0, a_max / np.where(length > EPS, length, 1.0))[..., None]


def two_vehicle_law(positions, velocities, nominal_accelerations, *, d_min, a_max, dt,
                    alpha_mode: str = "single", margin: bool = True, paper_angle: bool = False) -> ShieldResult:
    """Optimal two-vehicle switching law of Sec. III, for exactly two vehicles.

    Each vehicle ``i`` tests the relative state ``x_j - x_i`` against the avoid set (with
    ``alpha = alpha_for(a_i, a_j, alpha_mode)`` and keepout grown to ``d_eff``) and, if inside,
    applies ``a_max_i * evasion_direction`` (eq. (13)); otherwise its nominal acceleration,
    projected onto ``|a| <= a_max_i``. ``d_eff = d_min + sampled_data_margin(v_ij, a_i + a_j,
    alpha, dt)`` with ``margin=True`` (our correction, NOTES.md section 4), else the paper's
    ``d_min + v_ij dt``. Both vehicles reach the same decision whenever alpha and d_eff agree
    (cooperative mode, or equal a_max), since the rotated relative state is exactly symmetric.

    Args:
        positions, velocities, nominal_accelerations: ``(..., 2, 2)`` (m, m/s, m/s^2).
        d_min: keepout radius, m. a_max: ``(..., 2)`` per-vehicle bounds or scalar, m/s^2.
        dt: control period, s. alpha_mode: "single" or "cooperative" (see :func:`alpha_for`).
        margin: use the sampled-data margin (True) or the paper's ``v_ij dt`` (False).
        paper_angle: evade along the paper's ``y``-only closest-approach angle instead of the
            state-optimal one (see :func:`evasion_direction`); for comparison only.

    Returns:
        ShieldResult with ``threats`` = 1 where active.

    Raises:
        ValueError: if the vehicle axis is not 2, or for an unknown ``alpha_mode``.
    """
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
    rel_p, rel_v = p[..., ::-1, :] - p, v[..., ::-1, :] - v
    speed = norm(rel_v)
    grow = sampled_data_margin(speed, a_max + a_other, alpha, dt) if margin else speed * dt
    d_eff = _f(d_min) + grow
    active = in_avoid_set(rel_p, rel_v, d_eff, alpha)
    direction = evasion_direction(rel_p, rel_v, d_eff, alpha, paper_angle=paper_angle)
    # p = v = 0 has no antisymmetric direction: let vehicle 1 mirror vehicle 0.
    degenerate = (norm(rel_p[..., 0, :]) < EPS) & (speed[..., 0] < EPS)
    direction[..., 1, :] = np.where(degenerate[..., None], -direction[..., 0, :], direction[..., 1, :])
    projected = _project(nominal, a_max)
    accelerations = np.where(active[..., None], a_max[..., None] * direction, projected)
    return ShieldResult(accelerations, active, active.astype(int), projected)
