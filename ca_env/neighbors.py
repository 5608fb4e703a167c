"""Neighbour search at swarm scale: each vehicle's nearest neighbours and the close pairs, in O(N log N).

:class:`ca_env.core.SwarmCore` keeps every pair's distance (:func:`ca_env.dynamics.pairwise_distances`,
``B N^2`` floats) up to :data:`DENSE_LIMIT` vehicles; above it (where the matrix costs more than
the tree, and would take 80 GB at N = 100,000) it asks these functions instead. They find the candidates with a k-d tree (``scipy.spatial.cKDTree``)
and then measure every distance they return with the dense path's own arithmetic (``x_j - x_i``,
``sqrt(dx^2 + dy^2)``), so each value is bit for bit the dense matrix's entry, and they break ties
as :func:`ca_env.dynamics.nearest_neighbors` does (by index): the two paths give the same
neighbours, distances, separations and violation counts (``tests/test_neighbors.py`` checks whole
episodes). The tree only proposes candidates; a row whose k-th distance the tree cannot separate
from the next candidate's (an exact tie, or one within rounding) is asked again with twice the
candidates until it can.
"""

from __future__ import annotations

import numpy as np

from ca_env.dynamics import pairwise_distances

#: Most vehicles for which :class:`ca_env.core.SwarmCore` keeps the ``(B, N, N)`` distance matrix.
#: Measured here (``SwarmCore.step``, observations included, one copy, 2-core machine): the dense
#: path took 0.19 / 0.39 / 1.7 / 58 ms at N = 64 / 96 / 200 / 1,024, the tree 0.26 / 0.28 / 0.46 / 1.8 ms.
DENSE_LIMIT = 64

# The tree measures distances in its own order of operations; a relative slack far above their
# rounding (1e-16) and far below any physical distance makes every query a superset.
_SLACK = 1e-9


def distances_between(positions: np.ndarray, rows: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """``|p_j - p_i|`` for ``i = rows``, ``j = columns`` (int arrays of matching shapes), as
    :func:`ca_env.dynamics.pairwise_distances` computes entry ``[i, j]``; ``positions`` ``(..., N, 2)``,
    the leading axes kept in front (``(..., N, 3)`` in space)."""
    dx = positions[..., columns, 0] - positions[..., rows, 0]
    dy = positions[..., columns, 1] - positions[..., rows, 1]
    squared = dx * dx + dy * dy
    for axis in range(2, positions.shape[-1]):  # the altitude in space, added in pairwise_distances' order
        dz = positions[..., columns, axis] - positions[..., rows, axis]
        squared = squared + dz * dz
    return np.sqrt(squared)


def tree_of(positions: np.ndarray):
    """A ``scipy.spatial.cKDTree`` of ``(N, 2)`` positions, to share between :func:`nearest` and :func:`close_pairs`."""
    from scipy.spatial import cKDTree

    return cKDTree(positions)


def nearest(positions: np.ndarray, k: int, tree=None) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` nearest other vehicles of each vehicle, nearest first, ties by index.

    Args:
        positions: ``(N, 2)`` m, finite.
        k: ``1 <= k <= N - 1``.
        tree: a ``cKDTree`` of ``positions`` already built, or None.

    Returns:
        ``(index, distance)``: ``(N, k)`` int64 and ``(N, k)`` m, equal to the first ``k``
        columns of the stable argsort of :func:`ca_env.dynamics.pairwise_distances` and
        their entries.
    """
    n = positions.shape[0]
    if not 1 <= k <= n - 1:
        raise ValueError(f"nearest needs 1 <= k <= N - 1, got k = {k} for N = {n}")
    tree = tree_of(positions) if tree is None else tree
    index = np.zeros((n, k), dtype=np.int64)
    distance = np.zeros((n, k))
    rows = np.arange(n)
    # Candidates per row: the vehicle itself (or one at its position), its k nearest others and one
    # more, whose distance tells whether a vehicle left out can tie with the k-th.
    width = min(k + 2, n)
    while rows.size:
        tree_distance, candidate = tree.query(positions[rows], k=width)
        candidate = candidate.astype(np.int64).reshape(rows.size, width)
        exact = distances_between(positions, rows[:, None], candidate)
        exact[candidate == rows[:, None]] = np.inf
        order = np.lexsort((candidate, exact), axis=-1)[:, :k]
        index[rows] = np.take_along_axis(candidate, order, axis=-1)
        distance[rows] = np.take_along_axis(exact, order, axis=-1)
        if width >= n:
            break
        # Every vehicle left out is at least as far, by the tree's measure, as the farthest
        # candidate; where that is not clearly beyond the k-th distance (a tie, or the farthest is
        # the k-th itself), one of them may tie with it and have a smaller index: those rows are
        # asked again with twice the candidates.
        doubtful = tree_distance.reshape(rows.size, width)[:, -1] <= distance[rows, -1] * (1.0 + _SLACK)
        rows, width = rows[doubtful], min(2 * width, n)
    return index, distance


def close_pairs(positions: np.ndarray, radius: float, tree=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every unordered pair of vehicles closer than ``radius``.

    Args:
        positions: ``(N, 2)`` m, finite.
        radius: m.
        tree: a ``cKDTree`` of ``positions`` already built, or None.

    Returns:
        ``(i, j, distance)``: ``(P,)`` int64 with ``i < j``, and ``(P,)`` m, each ``< radius``,
        sorted by ``(i, j)``.
    """
    tree = tree_of(positions) if tree is None else tree
    pairs = tree.query_pairs(radius * (1.0 + _SLACK), output_type="ndarray").astype(np.int64).reshape(-1, 2)
    pairs.sort(axis=-1)
    distance = distances_between(positions, pairs[:, 0], pairs[:, 1])
    keep = distance < radius
    pairs, distance = pairs[keep], distance[keep]
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    return pairs[order, 0], pairs[order, 1], distance[order]


def swarm_separation(positions: np.ndarray, k: int, d_min: float) -> dict[str, np.ndarray]:
    """What :class:`ca_env.core.SwarmCore` needs of the pair distances above :data:`DENSE_LIMIT`, for B copies.

    Args:
        positions: ``(B, N, 2)`` m, N >= 2.
        k: neighbours kept per vehicle, ``1 <= k <= N - 1``.
        d_min: m.

    Returns:
        ``neighbors`` ``(B, N, k)`` int64 and ``neighbor_distances`` ``(B, N, k)`` m (:func:`nearest`),
        ``min_separation`` ``(B, N)`` (the nearest one's distance) and ``violating_pairs`` ``(B,)``
        (pairs closer than ``d_min``), the values :func:`ca_env.dynamics.separation_summary` gives.
    """
    b, n, _ = positions.shape
    neighbors = np.zeros((b, n, k), dtype=np.int64)
    neighbor_distances = np.zeros((b, n, k))
    violating = np.zeros(b, dtype=np.intp)
    for c in range(b):  # one tree per copy: copies never interact
        tree = tree_of(positions[c])
        neighbors[c], neighbor_distances[c] = nearest(positions[c], k, tree)
        violating[c] = close_pairs(positions[c], d_min, tree)[0].size
    return {"neighbors": neighbors, "neighbor_distances": neighbor_distances,
            "min_separation": neighbor_distances[..., 0].copy(), "violating_pairs": violating}


def closest_pair(positions: np.ndarray) -> tuple[float, int, int]:
    """The closest pair of ``(N, 2)`` positions (N >= 2): ``(distance, i, j)``, the first in row-major
    order of the distance matrix among equal ones (``np.argmin`` of :func:`ca_env.dynamics.pairwise_distances`,
    which it computes up to :data:`DENSE_LIMIT` vehicles; above, :func:`nearest`)."""
    n = positions.shape[0]
    if n <= DENSE_LIMIT:
        distances = pairwise_distances(positions)
        flat = int(np.argmin(distances))
        return float(distances.flat[flat]), flat // n, flat % n
    index, distance = nearest(positions, 1)
    i = int(np.argmin(distance[:, 0]))
    return float(distance[i, 0]), i, int(index[i, 0])
