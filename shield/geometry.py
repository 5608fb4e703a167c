"""Small vectorized planar geometry helpers shared by the shield laws (plain numpy).

All functions broadcast over leading axes. Vectors live on the last axis (size 2). The
compiled segment-to-segment distance of the robust law lives in :mod:`shield.robust.primitives`,
so that importing the paper's laws does not load numba.
"""

from __future__ import annotations

import numpy as np

from ca_env.dynamics import vector_length

EPS = 1e-12

#: Euclidean norm over the last axis, ``(..., 2) -> (...)``: the env's one definition
#: (:func:`ca_env.dynamics.vector_length`), so the shield and the physics measure alike.
norm = vector_length


def safe_normalize(vectors: np.ndarray, fallback: np.ndarray | None = None) -> np.ndarray:
    """Unit vectors along ``vectors``; where the norm is ~0, ``fallback`` (default +x).

    Args:
        vectors: ``(..., D)`` (D = 2, or 3 in space).
        fallback: ``(..., D)`` unit vectors broadcastable to ``vectors``, used where
            ``|vectors| < 1e-12``. Never produces NaN.
    """
    length = norm(vectors)[..., None]
    if fallback is None:
        fallback = np.eye(vectors.shape[-1])[0]
    small = length < EPS
    return np.where(small, fallback, vectors / np.where(small, 1.0, length))


def rotate(vectors: np.ndarray, angle: np.ndarray | float) -> np.ndarray:
    """Rotate ``(..., 2)`` vectors counter-clockwise by ``angle`` (rad, broadcast over ``...``)."""
    c = np.cos(angle)
    s = np.sin(angle)
    x = vectors[..., 0]
    y = vectors[..., 1]
    return np.stack([c * x - s * y, s * x + c * y], axis=-1)


def closest_point_on_segment(points: np.ndarray, start: np.ndarray, end: np.ndarray):
    """Closest point of segment ``[start, end]`` to ``points``.

    Args:
        points, start, end: ``(..., 2)``, broadcastable.

    Returns:
        ``(closest, s)``: the closest points ``(..., 2)`` and the segment parameter
        ``s`` in ``[0, 1]`` ``(...)``. A zero-length segment returns ``start`` and ``s = 0``.
    """
    direction = end - start
    length_sq = np.sum(direction * direction, axis=-1)
    s = np.sum((points - start) * direction, axis=-1) / np.where(length_sq > EPS, length_sq, 1.0)
    s = np.where(length_sq > EPS, np.clip(s, 0.0, 1.0), 0.0)
    return start + s[..., None] * direction, s


def point_segment_distance(points: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Distance from ``points`` to segment ``[start, end]``. ``(..., 2) -> (...)``."""
    closest, _ = closest_point_on_segment(points, start, end)
    return norm(points - closest)


def pair_mask(batch_shape: tuple[int, ...], n: int, pairs) -> np.ndarray:
    """``batch_shape + (N, N)`` bool, True except at the unordered ``pairs`` ``(copy, i, j)`` (both
    ``[i, j]`` and ``[j, i]``; ``copy`` indexes the flattened batch axes): a pair list as a matrix."""
    mask = np.ones(tuple(batch_shape) + (n, n), dtype=bool)
    copy, i, j = pairs
    flat = mask.reshape(-1, n, n)
    flat[copy, i, j] = False
    flat[copy, j, i] = False
    return mask
