"""Segment-to-segment distance, the robust law's inner loop, as a compiled numpy ufunc.

Kept apart from :mod:`shield.geometry` because the kernel is compiled with numba when this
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


def _segment_distance_kernel(a, b, c, e):  # pragma: no cover - compiled; exercised through segment_distance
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


def _compile(kernel):
    """The kernel as a numpy ufunc, its machine code cached on disk where numba can write."""
    signature = ["float64(complex128, complex128, complex128, complex128)"]
    try:
        return numba.vectorize(signature, cache=True)(kernel)
    except RuntimeError:  # no writable cache location (read-only install and home): compile each time
        return numba.vectorize(signature)(kernel)


_segment_distance_kernel = _compile(_segment_distance_kernel)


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
