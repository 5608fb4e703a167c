"""The physics: every equation of the vehicle model lives here, once.

Vehicles are undamped double integrators (paper eq. (2)), planar by default and in space with
``EnvConfig(dim=3)``: the state of vehicle i is position ``p_i`` and velocity ``v_i``; the
control is an acceleration with ``|a_i| <= a_max_i`` (an l2 bound, the disk in the plane and
the ball in space, not a per-axis box). All functions are pure and vectorized with batch axes
in front: ``(..., N, D)`` per-vehicle vectors (D = 2 or 3, the last axis the altitude z at 3),
``(..., N)`` per-vehicle scalars and ``(..., N, N)`` pairwise quantities, where entry
``[..., i, j]`` describes vehicle j as seen from vehicle i (relative quantities are ``x_j - x_i``).
"""

from __future__ import annotations

import numpy as np


def vector_length(vectors: np.ndarray) -> np.ndarray:
    """Euclidean length over the last axis, ``(..., 2) -> (...)``: ``sqrt(x^2 + y^2)``, as ``numpy.linalg.norm``
    computes it (the same float operations), without its per-call overhead."""
    return np.sqrt(np.add.reduce(vectors * vectors, axis=-1))


def project_to_disk(vectors: np.ndarray, radius: np.ndarray | float) -> np.ndarray:
    """Project ``vectors`` onto the disk ``|x| <= radius`` (radial scaling).

    Args:
        vectors: ``(..., 2)`` real vectors, or ``(...)`` complex numbers ``x + iy`` (the
            form the robust shield computes in).
        radius: ``(...)`` or scalar, >= 0.

    Returns:
        The same shape: unchanged where ``|x| <= radius``, else ``x * radius / |x|``.
    """
    complex_form = vectors.dtype.kind == "c" if isinstance(vectors, np.ndarray) else np.iscomplexobj(vectors)
    length = np.abs(vectors) if complex_form else vector_length(vectors)
    radius = np.asarray(radius, dtype=float)
    outside = length > radius
    if not complex_form and outside.shape == length.shape and not outside.any():
        # Every vector inside (the usual case): the scale would be exactly 1, and x * 1.0 is x, so
        # the result is a float64 (or wider) copy. Complex inputs still take the product below:
        # (x + iy) * (1 + 0i) can flip the sign of a zero part, and that is their result.
        return vectors.astype(np.result_type(vectors.dtype, np.float64))
    scale = np.ones(outside.shape, dtype=np.result_type(radius, length))
    np.divide(radius, length, out=scale, where=outside)  # radius / |x| outside, 1 inside
    return vectors * scale if complex_form else vectors * scale[..., None]


def integrate(positions: np.ndarray, velocities: np.ndarray, accelerations: np.ndarray, dt: float):
    """Exact zero-order-hold step of eq. (2) over ``dt`` seconds.

    ``p' = p + v dt + a dt^2 / 2`` and ``v' = v + a dt``, exact for an acceleration held
    constant over the step (there is no drag).

    Args:
        positions, velocities, accelerations: ``(..., N, 2)`` in m, m/s, m/s^2.
        dt: step, s.

    Returns:
        ``(positions', velocities')``, each ``(..., N, 2)``.
    """
    return positions + velocities * dt + 0.5 * dt * dt * accelerations, velocities + accelerations * dt


def pairwise_displacements(vectors: np.ndarray) -> np.ndarray:
    """``(..., N, 2) -> (..., N, N, 2)`` with entry ``[..., i, j] = x_j - x_i``."""
    return vectors[..., None, :, :] - vectors[..., :, None, :]


def pairwise_distances(positions: np.ndarray) -> np.ndarray:
    """``(..., N, D) -> (..., N, N)`` centre distances, m, with ``inf`` on the diagonal.

    ``sqrt(dx^2 + dy^2 (+ dz^2))``, summed in that order (the planar values are those of the 2-D model).
    """
    x = positions[..., 0]
    y = positions[..., 1]
    dx = x[..., None, :] - x[..., :, None]
    dy = y[..., None, :] - y[..., :, None]
    squared = dx * dx + dy * dy
    for axis in range(2, positions.shape[-1]):  # the altitude in space (EnvConfig.dim = 3)
        z = positions[..., axis]
        dz = z[..., None, :] - z[..., :, None]
        squared += dz * dz
    distances = np.sqrt(squared, order="C")
    n = positions.shape[-2]
    # The diagonal, as a strided view of the C-ordered result: every (n + 1)-th entry of each (N, N) block.
    distances.reshape(distances.shape[:-2] + (n * n,))[..., :: n + 1] = np.inf
    return distances


def separation_coordinates(positions: np.ndarray, d_min: float, d_min_z: float | None = None) -> np.ndarray:
    """Positions in the coordinates where the separation set is the ball of radius ``d_min``.

    With a vertical separation ``d_min_z`` (``EnvConfig.d_min_z``, D = 3) the separation set is the
    ellipsoid ``(dx^2 + dy^2) / d_min^2 + dz^2 / d_min_z^2 < 1``; scaling z by ``d_min / d_min_z`` maps it
    onto that ball, so distances between the returned positions (:func:`pairwise_distances`) are the
    ellipsoid's metric, below ``d_min`` exactly inside it.

    Args:
        positions: ``(..., N, D)`` m.
        d_min, d_min_z: m (``d_min_z`` None: ``positions`` itself is returned, the ball's metric).

    Returns:
        ``(..., N, D)`` m.
    """
    if d_min_z is None:
        return positions
    scaled = np.array(positions, dtype=float)
    scaled[..., 2] *= d_min / d_min_z
    return scaled


def separation_summary(distances: np.ndarray, d_min: float):
    """Safety signals from pairwise distances (paper eq. (1)).

    Args:
        distances: ``(..., N, N)`` from :func:`pairwise_distances`.
        d_min: minimum allowed separation, m.

    Returns:
        ``(min_separation, cost, violating_pairs)``: ``(..., N)`` distance to the nearest
        neighbour (``inf`` when N = 1), ``(..., N)`` 1.0 where that is below ``d_min``
        else 0.0, and ``(...)`` the number of unordered pairs closer than ``d_min``.
    """
    min_separation = np.minimum.reduce(distances, axis=-1) if distances.shape[-1] > 0 else np.zeros(distances.shape[:-1])
    cost = (min_separation < d_min).astype(float)
    # np.count_nonzero(..., axis) is this sum, in intp; called directly for its lower overhead on small swarms.
    violating_pairs = np.add.reduce(distances < d_min, axis=(-2, -1), dtype=np.intp) // 2
    return min_separation, cost, violating_pairs


def nearest_neighbors(distances: np.ndarray, k: int) -> np.ndarray:
    """Indices of the ``k`` nearest neighbours of each vehicle, nearest first.

    Args:
        distances: ``(..., N, N)`` with ``inf`` on the diagonal.
        k: number of neighbours; must be ``<= N - 1`` (callers pad the rest).

    Returns:
        ``(..., N, k)`` int indices. Ties are broken by index (stable sort).
    """
    return np.asarray(distances).argsort(axis=-1, kind="stable")[..., :k]


def braking_acceleration(velocities: np.ndarray, a_max: np.ndarray | float, dt: float) -> np.ndarray:
    """Maximum braking that stops exactly, without reversing, in a sampled loop.

    ``a = -v / |v| * min(a_max, |v| / dt)``: full deceleration while ``|v| >= a_max dt``,
    then the acceleration that brings the vehicle to rest at the end of the step.

    Args:
        velocities: ``(..., N, 2)``, m/s (or ``(..., N)`` complex, see :func:`project_to_disk`).
        a_max: ``(..., N)`` or scalar, m/s^2.
        dt: step, s.

    Returns:
        ``(..., N, 2)`` accelerations, m/s^2 (complex in, complex out).
    """
    return -project_to_disk(velocities / dt, a_max)


def project_to_speed_set(velocities: np.ndarray, v_max: np.ndarray | float | None,
                         v_max_z: np.ndarray | float | None) -> np.ndarray:
    """Project ``(..., D)`` velocities onto the speed set: the ball ``|v| <= v_max`` without ``v_max_z``;
    with it (D = 3), the cylinder ``|v_xy| <= v_max`` (no bound where ``v_max`` is None) and ``|v_z| <= v_max_z``,
    a product of convex sets, so the projection is the two projections apart."""
    if v_max_z is None:
        return project_to_disk(velocities, v_max)
    out = np.array(velocities, dtype=float)
    if v_max is not None:
        out[..., :2] = project_to_disk(out[..., :2], v_max)
    out[..., 2] = np.clip(out[..., 2], -np.asarray(v_max_z, dtype=float), np.asarray(v_max_z, dtype=float))
    return out


def over_speed(velocities: np.ndarray, v_max: np.ndarray | float | None, v_max_z: np.ndarray | float | None = None,
               tolerance: float = 1e-9) -> np.ndarray:
    """``(...)`` bool: where ``(..., D)`` velocities leave the speed set of :func:`project_to_speed_set` by more
    than a relative ``tolerance``."""
    complex_form = velocities.dtype.kind == "c"
    over = np.zeros(velocities.shape if complex_form else velocities.shape[:-1], dtype=bool)
    if v_max is not None:
        horizontal = velocities if complex_form or v_max_z is None else velocities[..., :2]
        speed = np.abs(horizontal) if complex_form else vector_length(horizontal)
        over = over | (speed > np.asarray(v_max, dtype=float) * (1.0 + tolerance))
    if v_max_z is not None:
        over = over | (np.abs(velocities[..., 2]) > np.asarray(v_max_z, dtype=float) * (1.0 + tolerance))
    return over


def speed_limited(velocities: np.ndarray, accelerations: np.ndarray, v_max: np.ndarray | float | None,
                  a_max: np.ndarray | float, dt: float, v_max_z: np.ndarray | float | None = None) -> np.ndarray:
    """The acceleration actually applied under the speed limit ``v_max``: part of eq. (2)'s dynamics.

    For an acceleration ``a`` held over the step the speed along it is ``|v + a t|``, a
    convex function of ``t``, so it stays within ``v_max`` for the whole step exactly when
    it does at both ends. The applied acceleration is ``(P(v + a dt) - v) / dt``, with ``P``
    the projection onto the disk ``|w| <= v_max``, then projected onto ``|a| <= a_max``:

    * from ``|v| <= v_max``, ``P`` is non-expansive and ``P(v) = v``, so
      ``|(P(v + a dt) - v) / dt| <= |a|``: the limit never asks for more than ``a_max``, the
      end speed is ``<= v_max``, and inputs that keep within it (braking among them: it only
      reduces the speed) are unchanged;
    * from ``|v| > v_max`` (a start above the limit) the end velocity is a convex
      combination of ``v`` and ``P(v + a dt)``, so the speed does not grow.

    Applying this twice gives the same result (it is idempotent: an end speed within a
    relative ``1e-9`` of ``v_max``, what the projection's rounding leaves, counts as within
    it), so a shield that certifies ``speed_limited`` inputs certifies what the vehicle flies.

    In space (D = 3) with a vertical bound ``v_max_z`` the disk becomes the cylinder of
    :func:`project_to_speed_set` (``|v_xy| <= v_max``, ``|v_z| <= v_max_z``): convex, so the
    argument above holds word for word.

    Args:
        velocities: ``(..., N, D)`` m/s (or ``(..., N)`` complex, planar).
        accelerations: same shape, m/s^2, already within ``a_max``.
        v_max: scalar or ``(..., N)`` m/s, or None (no limit: ``accelerations`` unchanged without ``v_max_z``).
        a_max: scalar or ``(..., N)`` m/s^2.
        dt: step, s.
        v_max_z: scalar or ``(..., N)`` m/s, the vertical bound (D = 3 only), or None.

    Returns:
        The applied accelerations, same shape.
    """
    if v_max_z is not None:
        end = velocities + accelerations * dt
        over = over_speed(end, v_max, v_max_z)
        if not np.any(over):
            return accelerations
        changed = project_to_disk((project_to_speed_set(end, v_max, v_max_z) - velocities) / dt, a_max)
        return np.where(over[..., None], changed, accelerations)
    if v_max is None:
        return accelerations
    end = velocities + accelerations * dt
    limited = project_to_disk(end, v_max)
    # Only where the end speed exceeds the limit: elsewhere the input is returned bit for bit.
    complex_form = end.dtype.kind == "c"
    over = over_speed(end, v_max)
    if not np.any(over):
        return accelerations
    changed = project_to_disk((limited - velocities) / dt, a_max)
    return np.where(over if complex_form else over[..., None], changed, accelerations)
