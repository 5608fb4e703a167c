"""Segment-to-segment distance, the robust law's inner loop, as a compiled numpy ufunc; and
the sweep that lists the law's candidate pairs (:data:`sweep_pairs_kernel`).

Kept apart from :mod:`shield.geometry` because the kernels are compiled with numba when this
module is imported (its machine code cached on disk where numba can write): only the robust
law (:mod:`shield.robust`) needs it, and importing the paper's laws should not pay for it.

Points here are complex numbers ``x + iy``; :func:`as_complex` views ``(..., 2)`` arrays that
way without a copy.
"""

from __future__ import annotations

import numba
import numpy as np


def as_complex(vectors: np.ndarray) -> np.ndarray:
    """View ``(..., 2)`` planar vectors as ``(...)`` complex numbers ``x + iy`` (no copy if contiguous)."""
    return np.ascontiguousarray(vectors, dtype=float).view(np.complex128)[..., 0]


def _segment_distance(a, b, c, e):  # pragma: no cover - compiled; exercised through segment_distance
    ux, uy = b.real - a.real, b.imag - a.imag
    wx, wy = e.real - c.real, e.imag - c.imag
    cx, cy = c.real - a.real, c.imag - a.imag  # c - a
    ex, ey = e.real - a.real, e.imag - a.imag  # e - a
    bx, by = b.real - c.real, b.imag - c.imag  # b - c
    # Proper crossing: c and e strictly on opposite sides of [a, b], and a and b of [c, e].
    if (ux * cy - uy * cx) * (ux * ey - uy * ex) < 0.0 and (wx * cy - wy * cx) * (wx * by - wy * bx) > 0.0:
        return 0.0
    u_sq = max(ux * ux + uy * uy, 1e-300)
    w_sq = max(wx * wx + wy * wy, 1e-300)
    t = min(max((cx * ux + cy * uy) / u_sq, 0.0), 1.0)  # c onto [a, b]
    best = (cx - t * ux) ** 2 + (cy - t * uy) ** 2
    t = min(max((ex * ux + ey * uy) / u_sq, 0.0), 1.0)  # e onto [a, b]
    best = min(best, (ex - t * ux) ** 2 + (ey - t * uy) ** 2)
    t = min(max(-(cx * wx + cy * wy) / w_sq, 0.0), 1.0)  # a onto [c, e]
    best = min(best, (cx + t * wx) ** 2 + (cy + t * wy) ** 2)
    t = min(max((bx * wx + by * wy) / w_sq, 0.0), 1.0)  # b onto [c, e]
    return np.sqrt(min(best, (bx - t * wx) ** 2 + (by - t * wy) ** 2))


def _compile(compiler, kernel):
    """``compiler(kernel)`` (a numba decorator), its machine code cached on disk where numba can write."""
    try:
        return compiler(cache=True)(kernel)
    except RuntimeError:  # no writable cache location (read-only install and home): compile each time
        return compiler()(kernel)


#: The segment distance of four complex scalars, compiled, for other compiled loops
#: (:mod:`shield.robust_compiled`); :func:`segment_distance` is the same kernel as a ufunc.
scalar_segment_distance = _compile(numba.njit, _segment_distance)
_segment_distance_kernel = _compile(
    lambda **kw: numba.vectorize(["float64(complex128, complex128, complex128, complex128)"], **kw), _segment_distance)


def segment_distance(a, b, c, e):
    """Minimum distance between segments ``[a, b]`` and ``[c, e]`` in the plane.

    Zero when they properly cross, otherwise the smallest of the four endpoint-to-segment
    distances (exact in 2-D). Degenerate (zero-length) segments are points. Points are
    complex numbers ``x + iy``, and the arguments broadcast like a numpy ufunc's: this is
    a compiled ufunc (numba), because it is the robust law's inner loop and numpy would
    spend some fifty calls, and as many temporaries, on each evaluation.

    Args:
        a, b, c, e: complex arrays or scalars, broadcastable.

    Returns:
        Real distances, m, of the broadcast shape.
    """
    return _segment_distance_kernel(a, b, c, e)


def segment_segment_distance(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """Minimum distance between segments ``[a0, a1]`` and ``[b0, b1]`` in the plane.

    :func:`segment_distance` on ``(..., 2)`` vectors.

    Args:
        a0, a1, b0, b1: ``(..., 2)``, broadcastable.

    Returns:
        ``(...)`` distances, m.
    """
    return segment_distance(as_complex(a0), as_complex(a1), as_complex(b0), as_complex(b1))


def _sweep_pairs_kernel(key, order, position, reach, d_min, reach_x, span):  # pragma: no cover - compiled
    """The close pairs of a sweep over sorted keys (the loop of :func:`shield.robust.candidate_pairs`).

    Compiled as :data:`sweep_pairs_kernel`, which the compiled candidate search of
    :mod:`shield.robust_compiled` calls. Vehicle ``order[i]`` (``key`` sorted,
    ``key = strip * span + x``) is paired with the vehicles after it whose key is less than
    ``key[i] + reach_x`` (its own strip), and with those whose key lies in
    ``[key[i] + span - reach_x, key[i] + span + reach_x)`` (the strip above); a pair is kept
    where ``|p_k - p_l| < d_min + reach_k + reach_l``. Pairs come out in the order of that
    description: every vehicle's own-strip pairs by rank, then every vehicle's strip-above pairs.

    Args:
        key: ``(M,)`` sorted sweep keys; order: ``(M,)`` int64, the vehicle of each key.
        position: ``(M,)`` complex positions, m; reach: ``(M,)`` m.
        d_min, reach_x, span: m (floats).

    Returns:
        ``(k, l)`` int64 index arrays.
    """
    size = key.size
    # Where each vehicle's partners end (within reach_x after it, in its strip) and where
    # they begin and end in the strip above (key + span -+ reach_x). Each query grows with
    # the rank, so one forward pointer per bound finds what key.searchsorted would.
    own_end = np.empty(size, dtype=np.int64)
    above_start = np.empty(size, dtype=np.int64)
    above_end = np.empty(size, dtype=np.int64)
    a = b = c = 0
    for i in range(size):
        while a < size and key[a] < key[i] + reach_x:
            a += 1
        while b < size and key[b] < key[i] + (span - reach_x):
            b += 1
        while c < size and key[c] < key[i] + (span + reach_x):
            c += 1
        own_end[i], above_start[i], above_end[i] = a, b, c
    total = 0
    for i in range(size):
        total += own_end[i] - (i + 1) + above_end[i] - above_start[i]
    # In sweep order, so that the loop below reads memory in sequence.
    x = np.empty(size)
    y = np.empty(size)
    r = np.empty(size)
    for i in range(size):
        x[i], y[i], r[i] = position[order[i]].real, position[order[i]].imag, reach[order[i]]
    k = np.empty(total, dtype=np.int64)
    l = np.empty(total, dtype=np.int64)
    count = 0
    for strip_above in range(2):  # all pairs within a strip first, then those with the strip above
        for i in range(size):
            first, last = (above_start[i], above_end[i]) if strip_above else (i + 1, own_end[i])
            for j in range(first, last):
                dx, dy = x[i] - x[j], y[i] - y[j]
                limit = d_min + r[i] + r[j]
                # The test is |p_k - p_l| < limit with |.| the hypotenuse numpy's abs takes
                # (np.hypot); the squared distance decides all but a band of relative width
                # 1e-12 around the limit (its rounding errors are below 1e-15), so hypot is
                # called only there and the outcome is the same.
                square, bound = dx * dx + dy * dy, limit * limit
                if square < bound * (1.0 - 1e-12) or (square <= bound * (1.0 + 1e-12) and np.hypot(dx, dy) < limit):
                    k[count] = order[i]
                    l[count] = order[j]
                    count += 1
    return k[:count], l[:count]


sweep_pairs_kernel = _compile(numba.njit, _sweep_pairs_kernel)
