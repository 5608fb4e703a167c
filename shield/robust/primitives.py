"""The robust law's scalar primitives as numpy ufuncs, and the array helpers both certificates build from them.

Every formula of the law is one numba scalar function of :mod:`shield.robust.compiled` (its docstring, "One
source"), which the compiled loops call; :data:`PRIMITIVE` exposes the same functions to numpy as ufuncs, so the
numpy engine computes every formula with them and both engines round alike. The segment distance
(:func:`segment_distance`), the robust law's inner loop, is one of them. Its kernel lives with every other numba
kernel of the shield in :mod:`shield.robust.compiled`, because numba's disk cache notices only a change to a
kernel's own source file (that module's docstring). The ufuncs are compiled when this module is imported (their
machine code cached on disk where numba can write): only the robust law needs them, and importing the paper's
laws does not pay for it.

The sampled braking and the headings that both certificates share (:mod:`shield.robust.stopping`,
:mod:`shield.robust.timed`) are here too, so that neither certificate imports the other.

Points here are complex numbers ``x + iy``; :func:`as_complex` views ``(..., 2)`` arrays that
way without a copy.
"""

from __future__ import annotations

import numba
import numpy as np

from shield.robust import compiled


def as_complex(vectors: np.ndarray) -> np.ndarray:
    """View ``(..., 2)`` planar vectors as ``(...)`` complex numbers ``x + iy`` (no copy if contiguous)."""
    return np.ascontiguousarray(vectors, dtype=float).view(np.complex128)[..., 0]


def _compile_ufunc(kernel, signature="float64(complex128, complex128, complex128, complex128)"):
    """``kernel`` (a scalar function of :mod:`shield.robust.compiled`, or its compiled form) as a numpy ufunc of the
    numba ``signature``, its machine code cached on disk where numba can write. Under ``NUMBA_DISABLE_JIT=1`` it is
    ``numpy.vectorize`` of the plain Python function: the readable reference, the same source as the loops."""
    function = getattr(kernel, "py_func", kernel)
    if numba.config.DISABLE_JIT:
        # numpy.vectorize hands the function Python numbers; the loops, run as Python, index numpy scalars, whose
        # arithmetic rounds otherwise: so the arguments become numpy scalars of the signature's types here too.
        types = {"float64": np.float64, "complex128": np.complex128, "boolean": np.bool_, "int64": np.int64}
        result, arguments = signature.rstrip(")").split("(")
        casts = [types[name.strip()] for name in arguments.split(",")]
        return np.vectorize(lambda *values: function(*(cast(value) for cast, value in zip(casts, values))),
                            otypes=[types[result]])
    try:
        built = numba.vectorize([signature], cache=True)(function)
    except RuntimeError:  # no writable cache location (read-only install and home): compile each time
        built = numba.vectorize([signature])(function)
    # The numpy ufunc inside numba's DUFunc: the same compiled loop, called without the DUFunc's Python-level
    # __call__ (about 3 us a call, some fifteen calls a step under certificate="timed"). Its inputs are cast to the
    # signature's types as by any ufunc. The DUFunc is kept alive: it owns the loop's machine code.
    _BUILT.append(built)
    return built.ufunc


#: The DUFuncs whose ufuncs :func:`_compile_ufunc` hands out (they own the compiled loops).
_BUILT: list = []


#: The segment distance as a ufunc; its scalar kernel is :mod:`shield.robust.compiled`'s (module docstring).
_segment_distance_kernel = _compile_ufunc(compiled.segment_distance_kernel)

#: The robust law's scalar primitives (:data:`shield.robust.compiled.PRIMITIVES`) as ufuncs, by the kernel's name
#: less ``_kernel``: ``PRIMITIVE["stopping_length"](speed, a_max, dt)`` and so on. The numpy engine computes every
#: formula with them, so that it rounds exactly as the compiled loop does (:mod:`shield.robust.compiled`).
PRIMITIVE = {name[: -len("_kernel")]: _compile_ufunc(getattr(compiled, name), signature)
             for name, signature in compiled.PRIMITIVES.items()}


def _compile_gufunc(function_name: str, signature: str, layout: str):
    """The D-dimensional primitive :data:`shield.robust.compiled.PRIMITIVES_D` names as a numpy generalized ufunc of
    ``layout``, built from the function the compiled loop calls (compiled in each process, not cached on disk);
    ``numpy.vectorize`` of the plain Python function under ``NUMBA_DISABLE_JIT=1``."""
    kernel = getattr(compiled, function_name)
    function = getattr(kernel, "py_func", kernel)
    if numba.config.DISABLE_JIT:
        inputs, output = layout.split("->")
        if output == "()":  # a gu_ wrapper: call the kernel it wraps, which returns the value
            inner = getattr(compiled, function_name[len("gu_"):] + "_kernel")
            return np.vectorize(getattr(inner, "py_func", inner), signature=layout)

        def vector(*arguments):
            out = np.empty(arguments[0].shape[-1] if np.ndim(arguments[0]) else arguments[1].shape[-1])
            function(*arguments, out)
            return out
        return np.vectorize(vector, signature=layout)
    # Not cached on disk: two processes that built these from a cold cache at once (the test suite's two workers)
    # crashed (a segmentation fault in the first 3-D call, 2026-12-24); each process compiles them (about 20, small).
    return numba.guvectorize([signature], layout)(function)


class Points:
    """How the law stores points in ``dim`` dimensions, and its vector primitives there.

    In the plane (:data:`PLANE`) a point is a complex number ``x + iy`` and the primitives are the ufuncs of
    :data:`PRIMITIVE`, exactly as before dim 3 existed (the planar golden digests); in space (:data:`SPACE`) a point is
    a real ``(..., 3)`` vector and the primitives are generalized ufuncs of :data:`shield.robust.compiled.PRIMITIVES_D`,
    compiled on first use (the planar law never pays for them). ``points[name]`` is the primitive ``name``.

    Attributes:
        dim: 2 or 3; core: the trailing axes of one point (0 or 1).
    """

    def __init__(self, dim: int):
        self.dim = dim
        self.core = 0 if dim == 2 else 1
        self._built = {}

    def __getitem__(self, name: str):
        if self.dim == 2:
            return _segment_distance_kernel if name == "segment_distance" else PRIMITIVE[name]
        if name not in self._built:
            self._built[name] = _compile_gufunc(*compiled.PRIMITIVES_D[name])
        return self._built[name]

    def zeros(self, size: int) -> np.ndarray:
        """``size`` zero vectors."""
        return np.zeros(size, dtype=complex) if self.dim == 2 else np.zeros((size, self.dim))

    def where(self, mask, a, b):
        """``np.where`` over points: ``mask`` over the points' leading axes."""
        return np.where(mask, a, b) if self.dim == 2 else np.where(np.asarray(mask)[..., None], a, b)

    def unit_x(self):
        """The unit vector ``+x``."""
        return 1.0 if self.dim == 2 else np.eye(self.dim)[0]

    def leading(self, points) -> int:
        """The number of leading (non-point) axes of ``points``."""
        return np.ndim(points) - self.core


#: The plane's points (complex) and space's (real ``(..., 3)``).
PLANE, SPACE = Points(2), Points(3)


def points_of(position: np.ndarray) -> Points:
    """:data:`PLANE` for complex flat positions ``(M,)``, :data:`SPACE` for real ``(M, 3)``."""
    return PLANE if position.dtype.kind == "c" else SPACE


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


def stopping_length(speed: np.ndarray, a_max: np.ndarray, dt: float) -> np.ndarray:
    """Length of the sampled braking path from ``speed``, m (docs/robust-law.md, "Stopping corridor")."""
    return PRIMITIVE["stopping_length"](speed, a_max, dt)


def uncertainty_radius(speed: np.ndarray, a_max: np.ndarray, dt: float) -> np.ndarray:
    """``rho``: how far one unknown step then braking can stray from the corridor, m."""
    return PRIMITIVE["rho"](speed, a_max, dt)


def direction(vectors: np.ndarray, threshold, points: Points = PLANE):
    """Unit ``vectors`` (points of ``points``), and where ``|vectors| <= threshold`` (those are left unscaled)."""
    return points["unit"](vectors, threshold), points["modulus"](vectors) <= threshold


def repulsion(owner, src, dst, position, size: int, points: Points = PLANE) -> np.ndarray:
    """Per owner, the sum over its pairs of ``(p_src - p_dst) / |p_src - p_dst|^2``."""
    push = points.zeros(size)
    np.add.at(push, owner, points["push"](position[src] - position[dst]))  # in pair order, as the compiled loop
    return push


def right_of_way_heading(base, a, velocity, vehicles, owner, src, dst, position, points: Points = PLANE) -> np.ndarray:
    """``(V,)`` unit vectors (points of ``points``): where each overriding vehicle ``vehicles[v]`` wants to go, the
    heading its right-of-way aim turns from: its input ``base`` (m/s^2; counted as none below ``1e-6 a``), else its
    velocity (at rest below 1e-9 m/s), else away from its threats (the directed pairs ``src -> dst``, ``owner`` their
    row), else +x."""
    heading, missing = direction(base, 1e-6 * a, points)
    if np.count_nonzero(missing):
        along_velocity, still = direction(velocity[vehicles], 1e-9, points)
        away_from_threats, surrounded = direction(repulsion(owner, src, dst, position, vehicles.size, points), 1e-12,
                                                  points)
        where = points.where
        heading = where(missing, where(still, where(surrounded, points.unit_x(), away_from_threats), along_velocity),
                        heading)
    return heading


def recovery_accepts(away, velocity, a_max, inputs, first, dt: float, recover_speed: float, slack: float,
                     points: Points = PLANE) -> np.ndarray:
    """Whether ``inputs`` move a vehicle away from a neighbour fast enough: the recovery rule of both certificates
    (docs/robust-law.md, "Recovery"; :mod:`shield.robust.timed`, "Recovery").

    With ``u`` the unit vector from the neighbour to the vehicle and ``w = v . u`` its away speed, the away speed
    after the step must reach ``min(w + a dt / 2, recover_speed)``, or stay at least ``recover_speed`` once there; a
    vehicle still closing (``w < -slack``) must push away along ``u`` at full authority. Coincident vehicles
    (``|away| <= 1e-12`` m) take ``u = -1`` where ``first`` and ``+1`` otherwise, so the two of a pair part.

    Args:
        away: ``(P,)`` complex ``p_vehicle - p_neighbour``, m; velocity: ``(P,)`` complex, m/s; a_max: ``(P,)`` m/s^2.
        inputs: ``(P,)`` or ``(P, C)`` complex, m/s^2.
        first: ``(P,)`` bool, the vehicle's index below the neighbour's.
        dt: s; recover_speed: m/s; slack: m/s, the comparisons' floating-point slack.

    Returns:
        Bool of ``inputs``' shape.
    """
    # Separating (or at rest): build up to recover_speed, by at least half authority per
    # step. Closing: nothing short of full authority along u (already too close: every
    # bit of separation counts). The rule is compiled.recovers_kernel's, as a ufunc, so that
    # both engines round it alike.
    columns = (slice(None),) + (None,) * (points.leading(inputs) - 1)
    return points["recovers"](np.asarray(away)[columns], np.asarray(velocity)[columns], np.asarray(a_max)[columns],
                              inputs, np.asarray(first)[columns], dt, recover_speed, slack)


def keeps_ground(position, velocity, a_max, src, inputs, middle, end, dt: float, ground: float, grounding,
                 recover_speed: float, slack: float) -> np.ndarray:
    """Whether inputs keep vehicles ``src`` above the ground plane ``z = ground``, under both certificates
    (docs/robust-law.md, "The ground plane"): the ground certificate (:func:`shield.robust.compiled.ground_clear_kernel`:
    the step and the stopping segment after it at or above ``ground`` plus the slack), or, for the vehicles that
    recover from the ground (``grounding``), the recovery rule along ``+z`` (:func:`recovery_accepts`).

    Args:
        position, velocity, a_max: the flat state in space, ``(M, 3)`` m and m/s, ``(M,)`` m/s^2.
        src: indices into the flat arrays, broadcastable against ``inputs``' leading axes (``(M,)`` or ``(V, 1)``).
        inputs, middle, end: ``(..., 3)`` the inputs (m/s^2), their step ends and stopping segments' ends (m).
        dt: s; ground: m; grounding: bool, broadcastable like ``src``; recover_speed: m/s; slack: m.

    Returns:
        Bool of ``inputs``' leading shape.
    """
    clear = PRIMITIVE["ground_clear"](position[src, 2], velocity[src, 2], inputs[..., 2], middle[..., 2], end[..., 2],
                                      dt, ground + slack)
    rows = np.flatnonzero(np.reshape(grounding, -1))  # each row is one vehicle, all of it recovering or not
    if rows.size:
        own = np.reshape(src, -1)[rows]
        # The recovery rule of a pair (docs/robust-law.md, "Recovery") with the ground below: u = +z.
        up = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (rows.size, 3))
        clear = clear.copy()
        clear[rows] = recovery_accepts(up, velocity[own], a_max[own], inputs[rows], np.ones(rows.size, dtype=bool), dt,
                                       recover_speed, slack, SPACE)
    return clear


def rescue_column(recovering, owner, src, dst, position, size: int, points: Points = PLANE):
    """The rescue of :func:`candidate_table` for both certificates: a recovering vehicle aims at its own input (least
    change) and may also escape at full authority away from its recovering neighbours (eq. (13): away from the
    closest approach, here the current positions); for the others that last column repeats braking.

    Args:
        recovering: None, or ``(P,)`` bool over the directed pairs ``src -> dst`` (flat indices), which recover.
        owner: ``(P,)`` each pair's row among the ``size`` overriding vehicles; position: points of ``points``, m.

    Returns:
        None where no pair recovers, else ``(rescuing, escape, none)`` as :func:`candidate_table` takes it:
        ``(V,)`` bool, the recovering vehicles; ``(V,)`` unit directions away from their recovering neighbours;
        ``(V,)`` bool, where there is none.
    """
    if recovering is None or not recovering.any():
        return None
    rescuing = np.bincount(owner[recovering], minlength=size) > 0
    escape, none = direction(repulsion(owner[recovering], src[recovering], dst[recovering], position, size, points),
                             1e-300, points)
    return rescuing, escape, none


def candidate_table(base, heading, desired, brake, a, velocity, limit, dt: float, fan, keep_moving: bool,
                    rescue=None, points: Points = PLANE, climb: bool = False, least_change=None, limit_z=None):
    """The right-of-way rule's candidate inputs of overriding vehicles and their costs, one table for both
    certificates (docs/robust-law.md, "Switching law"; :mod:`shield.robust.timed`, "Rule").

    Columns: the ``desired`` input (the right-of-way aim); ``a`` times each factor of ``fan`` on ``heading``; half
    the vehicle's own input ``base``; coasting; braking (``brake``); with ``rescue``, one more: a full-authority
    escape for a recovering vehicle (braking again for the others); with ``climb`` (in space, with a ground plane), one
    more: straight up at full authority, ``a (0, 0, 1)``, which a vehicle falling toward the ground recovers with
    (docs/robust-law.md, "The ground plane"), and the vehicles of ``least_change`` (``(V,)`` bool: those that recover
    from the ground) aim at ``base``, as recovering ones do. Each input is taken as the speed limit lets
    the vehicle fly it, and costs ``|input - aim|``, the aim being ``desired``, or ``base`` for a recovering vehicle
    (least change); with ``keep_moving`` coasting and braking (and the repeated braking) cost ``2 a`` more, so any
    certified moving candidate beats them.

    Args:
        base, heading, desired, brake: ``(V,)`` complex: the own input (m/s^2), the unit heading, the aim and the
            braking input (m/s^2).
        a: ``(V,)`` m/s^2; velocity: ``(V,)`` complex, m/s; dt: s.
        limit: each vehicle's speed limit as ``limited_kernel`` takes it: -1.0 (none), a float, or ``(V, 1)`` m/s.
        fan: ``(F,)`` complex factors on the heading (``shield.robust.options.FAN``); in space ``(F, 3)`` coefficients
            on the heading's frame (``shield.robust.options.FAN_SPACE``).
        rescue: None, or ``(rescuing, escape, none)``: ``(V,)`` bool, the recovering vehicles; ``(V,)`` complex, the
            unit direction away from their recovering neighbours; ``(V,)`` bool, where there is none.
        limit_z: None, or the env's vertical speed limit, m/s (in space): the inputs are limited by the cylinder
            ``|v_xy| <= limit``, ``|v_z| <= limit_z`` (``shield.robust.compiled.limited_box_d_kernel``).

    Returns:
        ``(candidates, cost)``, each ``(V, C)``, ``C = F + 4`` (one more with ``rescue``, one more with ``climb``).
    """
    if points.dim == 2:
        columns = [desired[:, None], PRIMITIVE["scaled"](a[:, None], heading[:, None], fan),
                   PRIMITIVE["scaled"](0.5, base, 1.0 + 0j)[:, None], np.zeros((base.size, 1), dtype=complex),
                   brake[:, None]]
        scaled = lambda factor, vectors: PRIMITIVE["scaled"](factor, vectors, 1.0 + 0j)  # noqa: E731
    else:
        columns = [desired[:, None], points["turned"](a[:, None], heading[:, None], fan),
                   points["scaled"](0.5, base)[:, None], np.zeros((base.shape[0], 1, points.dim)), brake[:, None]]
        scaled = points["scaled"]
    aim = desired
    if rescue is not None:
        rescuing, escape, none = rescue
        columns[0] = points.where(rescuing if least_change is None else rescuing | least_change, base, desired)[:, None]
        columns.append(points.where(rescuing & ~none, scaled(a, escape), brake)[:, None])
        aim = columns[0][:, 0]
    elif least_change is not None:
        columns[0] = points.where(least_change, base, desired)[:, None]
        aim = columns[0][:, 0]
    if climb:
        up = np.broadcast_to(np.eye(points.dim)[points.dim - 1], (base.shape[0], points.dim))
        columns.append(points["scaled"](a, up)[:, None])
    # The inputs as the speed limit lets the vehicle fly them (braking is never changed).
    if limit_z is None:
        candidates = points["limited"](velocity[:, None], np.concatenate(columns, axis=1), limit, a[:, None], dt)
    else:
        candidates = points["limited_box"](velocity[:, None], np.concatenate(columns, axis=1), limit, limit_z,
                                           a[:, None], dt)
    cost = points["cost"](candidates, aim[:, None])  # at most 2 a
    if keep_moving:
        coast = 2 + fan.shape[0]  # the coasting column; braking follows it
        cost[:, coast:coast + 2] += 2.0 * a[:, None]
        if rescue is not None:
            cost[~rescuing, coast + 2] += 2.0 * a[~rescuing]  # the repeated braking column
    return candidates, cost


def tie_break(cost: np.ndarray, a: np.ndarray, index: np.ndarray):
    """The right-of-way rule's choice among certified candidates (docs/robust-law.md, "Ties"), as the compiled loops
    make it, under both certificates.

    Args:
        cost: ``(V, C)`` m/s^2, ``inf`` where a candidate is not certified.
        a: ``(V,)`` each vehicle's a_max, m/s^2.
        index: ``(V,)`` each vehicle's index in its row.

    Returns:
        ``(choice, found)``: ``(V,)`` int64 columns and ``(V,)`` bool, whether any candidate is certified. The
        certified candidates within ``TIE a`` of the cheapest (``shield.robust.compiled.tied_kernel``) are tied; of those
        an even vehicle takes the lowest column and an odd one the highest (``shield.robust.compiled.preferred_kernel``).
    """
    best = np.min(cost, axis=1)
    found = np.isfinite(best)
    tied = np.isfinite(cost) & PRIMITIVE["tied"](cost, best[:, None], a[:, None])
    lowest = np.argmax(tied, axis=1)
    highest = cost.shape[1] - 1 - np.argmax(tied[:, ::-1], axis=1)
    return np.where(index % 2 == 0, lowest, highest), found
