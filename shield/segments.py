"""Segment-to-segment distance, the robust law's inner loop, as a compiled numpy ufunc.

Kept apart from :mod:`shield.geometry` because the ufunc is compiled with numba when this
module is imported (its machine code cached on disk where numba can write): only the robust
law (:mod:`shield.robust`) needs it, and importing the paper's laws should not pay for it. Its
scalar kernel lives in :mod:`shield.robust_compiled` with every other numba kernel of the
shield, because numba's disk cache notices only a change to a kernel's own source file
(that module's docstring).

The robust law's other scalar primitives (:data:`shield.robust_compiled.PRIMITIVES`) are ufuncs here too,
:data:`PRIMITIVE`, compiled from the same functions as the compiled loop calls: the numpy form computes every
formula with them, so both engines round alike (:mod:`shield.robust_compiled`, "One source").

Points here are complex numbers ``x + iy``; :func:`as_complex` views ``(..., 2)`` arrays that
way without a copy.
"""

from __future__ import annotations

import numba
import numpy as np

from shield import robust_compiled


def as_complex(vectors: np.ndarray) -> np.ndarray:
    """View ``(..., 2)`` planar vectors as ``(...)`` complex numbers ``x + iy`` (no copy if contiguous)."""
    return np.ascontiguousarray(vectors, dtype=float).view(np.complex128)[..., 0]


def _compile_ufunc(kernel, signature="float64(complex128, complex128, complex128, complex128)"):
    """``kernel`` (a scalar function of :mod:`shield.robust_compiled`, or its compiled form) as a numpy ufunc of the
    numba ``signature``, its machine code cached on disk where numba can write. Under ``NUMBA_DISABLE_JIT=1`` it is
    ``numpy.vectorize`` of the plain Python function: the readable reference, the same source as the loops."""
    function = getattr(kernel, "py_func", kernel)
    if numba.config.DISABLE_JIT:
        # numpy.vectorize hands the function Python numbers; the loops, run as Python, index numpy scalars, whose
        # arithmetic rounds otherwise: so the arguments become numpy scalars of the signature's types here too.
        types = {"float64": np.float64, "complex128": np.complex128, "boolean": np.bool_}
        result, arguments = signature.rstrip(")").split("(")
        casts = [types[name.strip()] for name in arguments.split(",")]
        return np.vectorize(lambda *values: function(*(cast(value) for cast, value in zip(casts, values))),
                            otypes=[types[result]])
    try:
        return numba.vectorize([signature], cache=True)(function)
    except RuntimeError:  # no writable cache location (read-only install and home): compile each time
        return numba.vectorize([signature])(function)


#: The segment distance as a ufunc; its scalar kernel is :mod:`shield.robust_compiled`'s (module docstring).
_segment_distance_kernel = _compile_ufunc(robust_compiled.segment_distance_kernel)

#: The robust law's scalar primitives (:data:`shield.robust_compiled.PRIMITIVES`) as ufuncs, by the kernel's name
#: less ``_kernel``: ``PRIMITIVE["stopping_length"](speed, a_max, dt)`` and so on. The numpy engine computes every
#: formula with them, so that it rounds exactly as the compiled loop does (:mod:`shield.robust_compiled`).
PRIMITIVE = {name[: -len("_kernel")]: _compile_ufunc(getattr(robust_compiled, name), signature)
             for name, signature in robust_compiled.PRIMITIVES.items()}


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
