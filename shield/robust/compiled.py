"""The robust law's compiled engine, ``robust_law(..., engine="compiled")``, and every numba kernel of the shield.

It covers every option of the law, on exact states and on the receiver rows of
:func:`shield.robust.robust_view_law` (received views, with their blur), ``v_max``, ``separate``,
``separate_moving`` and non-cooperative vehicles included (the separating rules: :func:`separates_kernel`,
:func:`cone_separates_kernel`, in space :func:`separates_d_kernel`, :func:`cone_separates_d_kernel`; the rays of
non-cooperative vehicles: :func:`ray_end_kernel`, :func:`ray_length`, in space :func:`ray_end_d_kernel`,
:func:`ray_length_d`; since 2026-12-24). Its steps, their order and every comparison are those of
:class:`shield.robust.stopping.StoppingCertificate`, the numpy form (the default); ``tests/test_robust_compiled.py``
holds the two together. What changes is the cost: numpy spends about a hundred calls of a few
microseconds each on every law call, whatever N is, and at N = 200 those calls, not the
arithmetic, were most of the time (``ca-bench shield``).

**One source (2026-12-23).** The two engines give bit-identical outputs (``np.array_equal``: inputs, threats,
engaged and active vehicles), over whole episodes. Two things make them so:

* every formula of the stopping certificate is one scalar primitive below (``*_kernel``: the stopping and
  corridor lengths, rho, the in-step clearance, the segment ends, the step's end and stop, the disk projection,
  the speed limit, braking, the unit direction, the component along it, the repulsion, the candidates and
  their cost, the recovery rule, the separating rules, the rays of non-cooperative vehicles; the segment distance
  above). The loop calls them compiled, and
  :data:`shield.robust.primitives.PRIMITIVE` exposes them to numpy as ufuncs compiled from the same functions
  (:data:`PRIMITIVES`), so both engines perform the same floating-point operations in the same order. Before,
  numpy's vectorized loops (AVX-512 here) rounded complex products, moduli and quotients otherwise than
  numba's scalar code, and on random N = 200 (GoalSeeker, 300 steps) applied inputs parted by up to 3.4 m/s^2;
* a tie-break that rounding does not decide. The candidate fan is symmetric about the right-of-way aim, so two
  mirrored candidates cost the same up to rounding, and rounding used to pick one. Now the certified
  candidates whose cost lies within :data:`TIE` ``a_max`` (1e-9) of the cheapest are tied
  (:func:`tied_kernel`), and of those a vehicle of even index in its row takes the lowest column, one of odd
  index the highest (:func:`preferred_kernel`): mirrored candidates go opposite ways for neighbouring indices,
  which breaks symmetric jams as rounding did (docs/robust-selection.md, 2026-12-23: over 50 cells of the
  leaderboard and the validation rows 143 vehicles deadlocked against 170 before, 0 violations).

Real-valued sums and products round alike in numpy's vector loops and numba's scalar code (IEEE, no fused
multiply-add without fastmath), so the comparisons between primitives' results may stay numpy expressions.
Under ``NUMBA_DISABLE_JIT=1`` every kernel and the loop run as the plain Python written here, the ufuncs as
``numpy.vectorize`` of the same functions on numpy scalars: a readable reference that gives the compiled
code's bits (tested on a small scene). Complex division by a real is written part by part
(:func:`divided_kernel`) because numba's complex division rounds otherwise than numpy's.

Where the two still differ, in cost only: a vehicle's candidates are tried in the order of their cost (ties by
column) until the first certified one and those tied with it are known, not all of them; and a candidate's test
stops at its first failing pair. Under the timed certificate the compiled choice also skips the pairs that
:func:`timed_certain_kernel` shows every input to pass (a broad phase, its bound in its docstring), fails the
candidates whose rough check fails (:func:`rough_probe_row`, vector code) before any exact test, and the front
computes each vehicle's parts of the test once (:func:`timed_input_kernel`, :func:`timed_neighbour_kernel`).

The time-aware certificate (:mod:`shield.robust.timed`) has its own compiled form here too,
:func:`timed_front` (its steps up to the choice, planar exact states, non-cooperative vehicles included: a
neighbour without authority, ``a_j = 0``, coasts, :func:`timed_pass_kernel`), :func:`timed_certified` and
:func:`timed_choice` (that module's docstring, "Engines"). The stopping certificate's common planar case (exact
states, no ``v_max``, no non-cooperative vehicles) runs as one call, :func:`planar_law`, checks and projection
included (docs/robust-selection.md, 2026-12-24, "The compiled engine's Python layer cut").

Points are complex ``x + iy``, as in :mod:`shield.robust.stopping`; every array is flat ``(M,)`` over
``B`` batch rows of ``n`` vehicles (row ``i // n``).

Every numba kernel of the shield is in this one file, the segment distance of
:func:`shield.robust.primitives.segment_distance` and the candidate pairs' sweep among them: numba's
disk cache rebuilds a kernel when the kernel's own source file changes, not when a kernel it
calls changes in another file, so a cached loop here would otherwise go on running an edited
kernel's old code (``tests/test_robust_compiled.py`` checks numba's rebuild on a kernel of its own). That is why the
scalar primitives are defined here and only exposed to numpy by :mod:`shield.robust.primitives`.
"""

from __future__ import annotations

import inspect
import types

import numba
import numpy as np
from numba.extending import overload


def _jit(function):
    """``numba.njit`` with the machine code cached on disk where numba can write."""
    try:
        return numba.njit(cache=True)(function)
    except RuntimeError:  # no writable cache location: compile each time
        return numba.njit(function)


#: The helper every kernel here is built with, by a public name: tests/test_robust_compiled.py builds a kernel of
#: its own with it, edits that kernel's source and checks the disk cache rebuilds it.
cached_jit = _jit


def segment_distance_kernel(a, b, c, e):  # pragma: no cover - compiled
    # The distance between segments [a, b] and [c, e], complex scalars: shield.robust.primitives.segment_distance,
    # whose ufunc is this function compiled.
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


#: The segment distance of four complex scalars, compiled, for the loops below.
scalar_segment_distance = _jit(segment_distance_kernel)


def origin_segment_distance_kernel(c, e):  # pragma: no cover - compiled
    # scalar_segment_distance(0j, 0j, c, e), the distance from the origin to the segment [c, e], with its bits: its
    # point [a, b] = [0, 0] has u = 0, so the crossing test never fires, the projections of c and e onto it are c and
    # e themselves, and b's onto [c, e] repeats a's (b - c = -c exactly): the same operations that are left, in the
    # same order. Non-finite points take the general function.
    cx, cy, ex, ey = c.real, c.imag, e.real, e.imag
    if not np.isfinite(cx + cy + ex + ey):
        return scalar_segment_distance(0j, 0j, c, e)
    return finite_origin_segment_distance(cx, cy, ex, ey)


def finite_origin_segment_distance(cx, cy, ex, ey):  # pragma: no cover - compiled
    # origin_segment_distance_kernel for finite points, from their parts, without a branch (the timed probe runs it
    # as vector code over its steps)
    wx, wy = ex - cx, ey - cy
    w_sq = max(wx * wx + wy * wy, 1e-300)
    best = min(cx ** 2 + cy ** 2, ex ** 2 + ey ** 2)
    t = min(max(-(cx * wx + cy * wy) / w_sq, 0.0), 1.0)  # the origin onto [c, e]
    return np.sqrt(min(best, (cx + t * wx) ** 2 + (cy + t * wy) ** 2))


#: The distance from the origin to a segment, compiled, for the timed kernels' chords.
finite_origin_segment_distance = _jit(finite_origin_segment_distance)
origin_segment_distance = _jit(origin_segment_distance_kernel)


def sweep_pairs_kernel(key, order, position, reach, d_min, reach_x, span):  # pragma: no cover - compiled
    """The close pairs of a sweep over sorted keys (the loop of :func:`shield.robust.stopping.candidate_pairs`).

    Called by the compiled candidate search, :func:`_candidate_pairs`. Vehicle ``order[i]`` (``key`` sorted,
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
    # In sweep order, so that the loop reads memory in sequence, and one key more, inf, which ends every scan.
    ends = np.empty(size + 1)
    x = np.empty(size + 1)
    y = np.empty(size + 1)
    r = np.empty(size + 1)
    for i in range(size):
        ends[i], x[i], y[i], r[i] = key[i], position[order[i]].real, position[order[i]].imag, reach[order[i]]
    ends[size], x[size], y[size], r[size] = np.inf, 0.0, 0.0, 0.0
    k = np.empty(4 * size + 16, dtype=np.int64)
    l = np.empty(4 * size + 16, dtype=np.int64)
    count = _swept_pairs(key, ends, order, x, y, r, d_min, reach_x, span, k, l)
    if count > k.size - 1:  # more pairs than room (and a spare entry for the last write): again, with room for all
        k = np.empty(count + 1, dtype=np.int64)
        l = np.empty(count + 1, dtype=np.int64)
        count = _swept_pairs(key, ends, order, x, y, r, d_min, reach_x, span, k, l)
    return k[:count], l[:count]


def _swept_pairs(key, ends, order, x, y, r, d_min, reach_x, span, k, l):  # pragma: no cover - compiled
    # sweep_pairs_kernel's pairs, written into k and l while they fit; returns how many there are. Each vehicle's
    # partners are scanned until a key ends them (a sorted run: the first key past the bound ends it), the strip
    # above's from a pointer that only moves forward; every scanned pair is written and counted where it is kept,
    # without a branch on the outcome. Which of them are kept, and where a scan ends, follow no pattern a branch
    # predictor learns: on the bench's states (N = 200) this took about 2 us less than three forward pointers per
    # vehicle and a branch on each outcome, for the same pairs in the same order.
    size = key.size
    room = k.size
    count = 0
    for strip_above in range(2):  # all pairs within a strip first, then those with the strip above
        b = 0
        for i in range(size):
            if strip_above:
                low = key[i] + (span - reach_x)
                while ends[b] < low:
                    b += 1
                j, high = b, key[i] + (span + reach_x)
            else:
                j, high = i + 1, key[i] + reach_x
            xi, yi, base, vehicle = x[i], y[i], d_min + r[i], order[i]
            while ends[j] < high:
                dx, dy = xi - x[j], yi - y[j]
                limit = base + r[j]
                # The test is |p_k - p_l| < limit with |.| the hypotenuse numpy's abs takes
                # (np.hypot); the squared distance decides all but a band of relative width
                # 1e-12 around the limit (its rounding errors are below 1e-15), so hypot is
                # called only there and the outcome is the same.
                square, bound = dx * dx + dy * dy, limit * limit
                keep = square < bound * (1.0 - 1e-12)
                if not keep and square <= bound * (1.0 + 1e-12):
                    keep = np.hypot(dx, dy) < limit
                if count < room:
                    k[count] = vehicle
                    l[count] = order[j]
                count += keep
                j += 1
    return count


_swept_pairs = _jit(_swept_pairs)
sweep_pairs_kernel = _jit(sweep_pairs_kernel)


def bucketed_order_kernel(key, bucket, buckets):  # pragma: no cover - compiled
    """``np.argsort(key, kind="mergesort")`` (int64) for float keys that rise with their int ``bucket`` (every key of a
    bucket below every key of the next; ``0 <= bucket < buckets``): a counting sort by bucket, then an insertion sort
    by key within each (a bucket of the candidate search is a run of x in a strip, about one vehicle; at N = 200, with
    a strip a bucket, the search took about 2 us less than with numba's merge sort, of some 18 us, and the runs took
    about 2 us less again). The result is checked to rise, strictly from one bucket to
    the next, so that equal keys share a bucket and keep their index order: it is the stable order. Where the check
    fails, or a bucket holds too many keys for an insertion sort, the merge sort answers."""
    size = key.size
    order = np.empty(size, dtype=np.int64)
    if buckets > 4 * size + 16:
        return np.argsort(key, kind="mergesort")
    start = np.zeros(buckets + 1, dtype=np.int64)
    for i in range(size):
        start[bucket[i] + 1] += 1
    for b in range(buckets):
        if start[b + 1] > 64:
            return np.argsort(key, kind="mergesort")
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    for i in range(size):
        order[fill[bucket[i]]] = i
        fill[bucket[i]] += 1
    for b in range(buckets):
        for a in range(start[b] + 1, start[b + 1]):
            moving = order[a]
            value = key[moving]
            c = a
            while c > start[b] and key[order[c - 1]] > value:
                order[c] = order[c - 1]
                c -= 1
            order[c] = moving
    for r in range(1, size):
        low, high = order[r - 1], order[r]
        if not (key[low] < key[high] or (key[low] == key[high] and bucket[low] == bucket[high])):
            return np.argsort(key, kind="mergesort")
    return order


bucketed_order_kernel = _jit(bucketed_order_kernel)


def _candidate_pairs(position, reach, batch, d_min):  # pragma: no cover - compiled
    # shield.robust.stopping.candidate_pairs (its docstring): strips one window high, sorted by
    # (strip, x), then the sweep. `batch` is empty for a single row.
    size = position.size
    if size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    low_x, low_y, high = position[0].real, position[0].imag, reach[0]
    for i in range(1, size):
        low_x, low_y, high = min(low_x, position[i].real), min(low_y, position[i].imag), max(high, reach[i])
    window = (d_min + 2.0 * high) * (1.0 + 1e-9)
    x = np.empty(size)
    strip = np.empty(size)
    for i in range(size):
        x[i] = position[i].real - low_x
        strip[i] = np.floor((position[i].imag - low_y) * (1.0 / window))
    span = x.max() + 2.0 * window + 1.0
    key = strip * span + x
    # Each vehicle's bucket: its strip (and row), split into `bins` runs of x, about one vehicle to a bucket: the keys
    # rise with it, and the insertion sort within a bucket has next to nothing to do (on the bench's states, N = 200,
    # the sort took about 2 us less than with one bucket a strip, whose dozen keys each it orders by branches no
    # predictor foresees).
    bucket = np.empty(size, dtype=np.int64)
    strips = strip.max() + 2.0
    buckets = (batch.max() + 1.0) * strips if batch.size else strips
    if buckets <= 4.0 * size + 16.0:  # else bucketed_order_kernel takes the merge sort (the count is not needed)
        bins = max(1.0, min(64.0, np.floor(size / buckets)))
        per_x = bins / (x.max() + 1.0)
        for i in range(size):
            run = min(np.floor(x[i] * per_x), bins - 1.0)
            bucket[i] = int((strip[i] + (batch[i] * strips if batch.size else 0.0)) * bins + run)
        buckets *= bins
    if batch.size:
        row_span = (strip.max() + 2.0) * span  # an empty strip between rows
        for i in range(size):
            key[i] += batch[i] * row_span
    order = bucketed_order_kernel(key, bucket, int(buckets) if buckets <= 4.0 * size + 16.0 else 4 * size + 17)
    key = key[order]
    reach_x = window + 8.0 * np.finfo(np.float64).eps * key[-1]  # rounding in the keys cannot drop a pair
    return sweep_pairs_kernel(key, order, position, reach, d_min, reach_x, span)


_candidate_pairs = _jit(_candidate_pairs)


def candidate_pairs(position: np.ndarray, reach: np.ndarray, batch: np.ndarray | None, d_min: float):
    """:func:`shield.robust.stopping.candidate_pairs`, compiled (that function calls this)."""
    batch = np.zeros(0, dtype=np.int64) if batch is None else np.ascontiguousarray(batch, dtype=np.int64)
    return _candidate_pairs(np.ascontiguousarray(position, dtype=np.complex128),
                            np.ascontiguousarray(reach, dtype=float), batch, float(d_min))


# ---------------------------------------------------------------- the robust law's scalar primitives
#
# Every formula of the stopping certificate, once, as a scalar function of numbers. The compiled
# loop (_law) calls them compiled; shield.robust.primitives builds numpy ufuncs from the same functions, which
# the numpy form (shield.robust.stopping) calls: the two engines then perform the same floating-point
# operations in the same order, and round alike (the module docstring, "One source"). Points are
# complex x + iy. Under NUMBA_DISABLE_JIT=1 both engines run these as plain Python.


def divided_kernel(vector, divisor):  # pragma: no cover - compiled
    """``vector / divisor`` for a real ``divisor``, part by part (numba's complex division rounds otherwise than
    numpy's and Python's, and the plain-Python reference must round as the compiled code)."""
    return complex(vector.real / divisor, vector.imag / divisor)


def stopping_length_kernel(speed, a_max, dt):  # pragma: no cover - compiled
    """Length of the sampled braking path from ``speed`` (m/s), m: :func:`shield.robust.primitives.stopping_length`."""
    return speed * speed / (2.0 * a_max) + min(a_max * (dt * dt / 8.0), speed * (0.5 * dt))


def corridor_length_kernel(speed, a_max, dt):  # pragma: no cover - compiled
    """Length of the corridor ``W``, m: one step coasting, then the continuous stopping distance."""
    return speed * dt + speed * speed / (2.0 * a_max)


def rho_kernel(speed, a_max, dt):  # pragma: no cover - compiled
    """``rho``, m: how far one unknown step then braking strays from the corridor
    (:func:`shield.robust.primitives.uncertainty_radius`)."""
    return speed * dt + a_max * (1.625 * dt * dt)


def during_kernel(gap, a_dst, a_src, dt):  # pragma: no cover - compiled
    """The certificate's in-step clearance, m: ``gap`` (``d_min`` plus the slack) widened by the neighbour's
    ``a_dst dt^2 / 2`` and the parabola's sag ``a_src dt^2 / 8``."""
    return gap + a_dst * (0.5 * dt * dt) + a_src * (dt * dt / 8.0)


def modulus_kernel(vector):  # pragma: no cover - compiled
    """``|vector|`` of a complex number."""
    return abs(vector)


def segment_end_kernel(start, velocity, length):  # pragma: no cover - compiled
    """The point ``length`` (m) from ``start`` along ``velocity`` (``start`` itself at rest)."""
    return start + velocity * (length / max(abs(velocity), 1e-300))


def coast_end_kernel(position, velocity, dt):  # pragma: no cover - compiled
    """Where a step without input ends, m."""
    return position + velocity * dt


def step_end_kernel(coast_end, inputs, dt):  # pragma: no cover - compiled
    """Where input ``inputs`` (m/s^2) ends the step that coasting ends at ``coast_end``, m."""
    return coast_end + (0.5 * dt * dt) * inputs


def step_stop_kernel(middle, velocity, inputs, a_max, dt):  # pragma: no cover - compiled
    """The end of the stopping segment from the step end ``middle`` after input ``inputs``, m."""
    new_velocity = velocity + dt * inputs
    return segment_end_kernel(middle, new_velocity, stopping_length_kernel(abs(new_velocity), a_max, dt))


def braking_speed_kernel(speed, step, k):  # pragma: no cover - compiled
    """The speed after ``k`` steps of the sampled braking from ``speed``, m/s: ``max(speed - k step, 0)``, where
    ``step = a_max dt`` is the speed shed per step, m/s."""
    return max(speed - k * step, 0.0)


def braking_advance_kernel(speed, next_speed, dt):  # pragma: no cover - compiled
    """The distance one step of the sampled braking covers from ``speed`` to ``next_speed`` (m/s), m: the mean of
    its end speeds times ``dt`` (the deceleration is constant over the step)."""
    return (speed + next_speed) * (0.5 * dt)


def to_disk_kernel(vector, radius):  # pragma: no cover - compiled
    """:func:`ca_env.dynamics.project_to_disk` on one complex number."""
    length = abs(vector)
    # The divisor is bounded below (it is only used where length > radius >= 0): LLVM evaluates the division
    # ahead of the branch, and 0 / 0 would raise numpy's "invalid value" flag in the ufunc for nothing.
    return vector * (radius / max(length, 1e-300)) if length > radius else vector


def limited_kernel(velocity, acceleration, v_max, a_max, dt):  # pragma: no cover - compiled
    """:func:`ca_env.dynamics.speed_limited` on one vehicle (``v_max < 0``: no limit)."""
    if v_max < 0.0:
        return acceleration
    end = velocity + acceleration * dt
    if abs(end) > v_max * (1.0 + 1e-9):
        return to_disk_kernel(divided_kernel(to_disk_kernel(end, v_max) - velocity, dt), a_max)
    return acceleration


def brake_kernel(velocity, a_max, dt):  # pragma: no cover - compiled
    """:func:`ca_env.dynamics.braking_acceleration` on one vehicle, m/s^2."""
    return -to_disk_kernel(divided_kernel(velocity, dt), a_max)


def unit_kernel(vector, threshold):  # pragma: no cover - compiled
    """``vector / |vector|``, or ``vector`` itself where ``|vector| <= threshold`` (:func:`shield.robust.primitives.direction`)."""
    length = abs(vector)
    return vector if length <= threshold else divided_kernel(vector, max(length, 1e-300))  # as in to_disk_kernel


def along_kernel(vector, unit):  # pragma: no cover - compiled
    """The component of ``vector`` along ``unit`` (``Re(vector conj(unit))``)."""
    return (vector * unit.conjugate()).real


def push_kernel(away):  # pragma: no cover - compiled
    """One neighbour's term of the repulsion ``away / |away|^2`` (:func:`shield.robust.primitives.repulsion`)."""
    return divided_kernel(away, max((away * away.conjugate()).real, 1e-24))


def scaled_kernel(factor, heading, turn):  # pragma: no cover - compiled
    """``factor heading turn``: a candidate of authority ``factor`` (m/s^2) on the unit ``heading``, turned by the
    unit complex ``turn``."""
    return factor * heading * turn


def cost_kernel(candidate, desired):  # pragma: no cover - compiled
    """A candidate's cost, ``|candidate - desired|``, m/s^2."""
    return abs(candidate - desired)


def recovers_kernel(away_from, velocity, a_max, inputs, src_first, dt, recover_speed, slack):  # pragma: no cover
    """Whether ``inputs`` (m/s^2) recovers one directed pair (the recovery rule, :func:`shield.robust.primitives.recovery_accepts`);
    ``away_from = p_src - p_dst``, ``src_first``: ``src < dst`` (coincident vehicles part by index)."""
    length = abs(away_from)
    if length > 1e-12:
        u = divided_kernel(away_from, max(length, 1e-300))
    else:
        u = complex(-1.0 if src_first else 1.0, 0.0)  # coincident: opposite directions by index
    return recovery_kernel(along_kernel(velocity, u), along_kernel(inputs, u), a_max, dt, recover_speed, slack)


def recovery_kernel(w, pushed, a_max, dt, recover_speed, slack):  # pragma: no cover - compiled
    """The recovery rule given the away speed ``w = v . u`` (m/s) and the input's component ``pushed`` along ``u``
    (m/s^2), in any dimension: whether the away speed after the step reaches what the rule asks
    (:func:`shield.robust.primitives.recovery_accepts`)."""
    gain = a_max * dt
    if w < -slack:
        need = w + gain * (1.0 - 1e-9)
    elif w < recover_speed:
        need = min(w + 0.5 * gain, recover_speed)
    else:
        need = recover_speed
    return w + dt * pushed >= need - slack


def ground_clear_kernel(z, v_z, u_z, middle_z, end_z, dt, floor):  # pragma: no cover - compiled
    """Whether one step from altitude ``z`` (m) at vertical speed ``v_z`` (m/s) under the input's vertical part ``u_z``
    (m/s^2), and the stopping segment after it, stay at or above ``floor`` (m; the ground plus the slack): the ground
    certificate (docs/robust-law.md, "In D dimensions", "The ground plane").

    ``middle_z`` and ``end_z`` are the altitudes of the step's end and of its stopping segment's far end
    (:func:`step_end_d_kernel`, :func:`step_stop_d_kernel`): the stopping segment is straight, so its lowest point is
    one of those two ends. The step's parabola ``z + v_z t + u_z t^2 / 2`` is lowest at an end of the step, or, where
    it turns upward within the step (``u_z > 0``, ``0 < -v_z / u_z < dt``), at its vertex ``z - v_z^2 / (2 u_z)``."""
    low = min(z, min(middle_z, end_z))
    if u_z > 0.0 and v_z < 0.0 and -v_z < u_z * dt:
        low = min(low, z - v_z * v_z / (2.0 * u_z))
    return low >= floor


def ground_recovering_kernel(z, stop_z, v_z, ground, slack):  # pragma: no cover - compiled
    """Whether a vehicle at altitude ``z`` (m) whose stopping segment ends at altitude ``stop_z``, at vertical speed
    ``v_z`` (m/s), recovers from the ground plane at ``ground`` (m) instead of certifying: its stopping segment's
    lowest point ``min(z, stop_z)`` is below ``ground + slack`` (the certificate's threshold), unless it is still at or
    above the ground and closing on it (``v_z < -slack``), where braking keeps it above (docs/robust-law.md, "The
    ground plane"; the pair rule's exception, ``shield.robust.stopping.certified_gap``)."""
    low = min(z, stop_z)
    return low < ground + slack and not (low >= ground and v_z < -slack)


def tied_kernel(cost, best, a_max):  # pragma: no cover - compiled
    """Whether a certified candidate of cost ``cost`` ties with the cheapest certified one (``best``), m/s^2: within
    :data:`TIE` ``a_max`` of it (the law's tie-break, module docstring)."""
    return cost <= best + TIE * a_max


def preferred_kernel(column, other, vehicle):  # pragma: no cover - compiled
    """Whether, of two tied candidate columns, ``column`` is preferred to ``other`` by vehicle ``vehicle`` (its index
    in its row): even vehicles prefer the lower column, odd ones the higher (docs/robust-law.md, "Ties")."""
    return column < other if vehicle % 2 == 0 else column > other


#: Relative tolerance of the tie-break: certified candidates whose costs lie within ``TIE a_max`` of the cheapest
#: are tied (rounding in the cost is some 1e-16 a_max).
TIE = 1e-9

#: Margin of the timed certificate's early passes by whole braking segments, m (:func:`timed_pass_kernel`,
#: :func:`timed_certain_kernel`): far above the rounding of the positions and travels they bound (some 1e-10 m within
#: :data:`shield.robust.options.POSITION_RANGE`), far below any clearance.
CERTAIN_MARGIN = 1e-6

#: The primitives, by name, that shield.robust.primitives exposes as numpy ufuncs, with their numba signatures.
PRIMITIVES = {
    "divided_kernel": "complex128(complex128, float64)",
    "stopping_length_kernel": "float64(float64, float64, float64)",
    "corridor_length_kernel": "float64(float64, float64, float64)",
    "rho_kernel": "float64(float64, float64, float64)",
    "during_kernel": "float64(float64, float64, float64, float64)",
    "modulus_kernel": "float64(complex128)",
    "segment_end_kernel": "complex128(complex128, complex128, float64)",
    "coast_end_kernel": "complex128(complex128, complex128, float64)",
    "step_end_kernel": "complex128(complex128, complex128, float64)",
    "step_stop_kernel": "complex128(complex128, complex128, complex128, float64, float64)",
    "to_disk_kernel": "complex128(complex128, float64)",
    "limited_kernel": "complex128(complex128, complex128, float64, float64, float64)",
    "brake_kernel": "complex128(complex128, float64, float64)",
    "braking_speed_kernel": "float64(float64, float64, int64)",
    "braking_advance_kernel": "float64(float64, float64, float64)",
    "unit_kernel": "complex128(complex128, float64)",
    "along_kernel": "float64(complex128, complex128)",
    "push_kernel": "complex128(complex128)",
    "scaled_kernel": "complex128(float64, complex128, complex128)",
    "cost_kernel": "float64(complex128, complex128)",
    "recovers_kernel": "boolean(complex128, complex128, float64, complex128, boolean, float64, float64, float64)",
    "tied_kernel": "boolean(float64, float64, float64)",
    "ground_clear_kernel": "boolean(float64, float64, float64, float64, float64, float64, float64)",
    "ground_recovering_kernel": "boolean(float64, float64, float64, float64, float64)",
    # The timed certificate's (shield.robust.timed): its tube, its test of one input against one neighbour, and
    # the probe that tells from coasting alone where every input fails.
    "tube_kernel": "float64(float64, float64, float64, float64, float64, float64)",
    "timed_pass_kernel": "boolean(complex128, complex128, float64, complex128, complex128, float64, float64, float64, "
                         "complex128, float64, float64, float64, int64, int64)",
    "timed_probe_kernel": "int64(complex128, complex128, float64, complex128, complex128, float64, float64, float64, "
                          "float64, float64, float64, int64)",
    "timed_certain_kernel": "boolean(complex128, complex128, float64, complex128, complex128, float64, float64, "
                            "float64, float64, float64, float64)",
}


def _direction(vector, threshold):  # pragma: no cover - compiled
    # shield.robust.primitives.direction: the unit vector, and whether |vector| <= threshold (then unscaled)
    length = abs(vector)
    if length <= threshold:
        return vector, True
    return vector / length, False


def _unit_along(vector, length):  # pragma: no cover - compiled
    # _direction(vector, 0.0)[0] given length = abs(vector) (the same operations, without a second hypot: the timed
    # kernels already hold the speed)
    if length <= 0.0:
        return vector
    return vector / length


#: The relative width of the band in which a test on a modulus takes the modulus exactly: numba's complex ``abs``
#: (glibc's ``hypot``, about 20 ns here) against ``sqrt(x^2 + y^2)`` (about 3 ns, :func:`rough_modulus_kernel`). The two
#: differ by under 2 ulp of the modulus, and the few sums after it round within 1e-15 of their terms, so a test whose
#: rough value lies farther than ``BAND`` times the terms from its threshold orders as the exact one does. Those
#: tests give the same answers, and the exact modulus is taken only in the band, where the rough one cannot tell.
BAND = 1e-12
#: The band's floor, m: far above the error of ``sqrt(x^2 + y^2)`` where the squares underflow (under 1e-161 m), so
#: that a test on vectors that small takes the exact modulus.
BAND_FLOOR = 1e-150


def rough_modulus_kernel(vector):  # pragma: no cover - compiled
    # sqrt(x^2 + y^2): within 2 ulp of abs(vector) from 1e-154 to 1e154 (below, the squares underflow: BAND_FLOOR
    # covers that error; above, they overflow to inf, and the tests take the exact modulus), for tests that decide
    # outside the band only (exceeds_kernel); never a value that enters a sum
    return np.sqrt(vector.real * vector.real + vector.imag * vector.imag)


def exceeds_kernel(vector, less_a, less_b, bound):  # pragma: no cover - compiled
    """``abs(vector) - less_a - less_b >= bound``, answered as that expression answers it, with the exact modulus
    taken only where the rough one lies within :data:`BAND` of deciding (a NaN anywhere falls there, and answers as
    the exact expression does)."""
    return exceeds_from(rough_modulus_kernel(vector), vector, less_a, less_b, bound)


def exceeds_from(rough, vector, less_a, less_b, bound):  # pragma: no cover - compiled
    # exceeds_kernel given rough = rough_modulus_kernel(vector) (the timed test's loop holds it already)
    value = rough - less_a - less_b
    if not abs(value - bound) > BAND * (rough + abs(less_a) + abs(less_b) + abs(bound)) + BAND_FLOOR:
        value = abs(vector) - less_a - less_b
    return value >= bound


def segments_apart_kernel(start_a, line_a, length_a, start_b, line_b, length_b, bound):  # pragma: no cover
    """Whether the segments ``[start, start + line length]`` (``line`` a unit direction, ``length`` m) lie ``bound``
    (m) apart, told from their midpoints: every point of a segment lies within half its length of its midpoint, so
    ``|m_a - m_b| - (length_a + length_b) / 2 >= bound`` bounds the segment distance from below. False where unsure
    (it may be False where the segments are that far apart); its rounding, a few ulps of the points, lies far below
    :data:`CERTAIN_MARGIN`, which its callers add to ``bound``."""
    gap = (start_b + line_b * (0.5 * length_b)) - (start_a + line_a * (0.5 * length_a))
    return rough_modulus_kernel(gap) - 0.5 * (length_a + length_b) >= bound


# Compiled, for the loops below (the order matters: a kernel is compiled after those it calls).
for _name in ("divided_kernel", "stopping_length_kernel", "corridor_length_kernel", "rho_kernel", "during_kernel", "modulus_kernel",
              "segment_end_kernel", "coast_end_kernel", "step_end_kernel", "step_stop_kernel", "to_disk_kernel",
              "limited_kernel", "brake_kernel", "braking_speed_kernel", "braking_advance_kernel", "unit_kernel",
              "along_kernel", "push_kernel", "scaled_kernel", "cost_kernel", "recovery_kernel", "recovers_kernel",
              "ground_clear_kernel", "ground_recovering_kernel", "tied_kernel", "preferred_kernel", "_direction", "_unit_along",
              "rough_modulus_kernel", "exceeds_from", "exceeds_kernel", "segments_apart_kernel"):
    globals()[_name] = _jit(globals()[_name])
_stopping_length = stopping_length_kernel  # the timed kernels' name for it


# The robust law's separating rules (options ``separate`` and ``separate_moving``), planar (their D-dimensional twins
# are below, with the other D kernels), under either certificate: one scalar primitive each, which the planar loops
# (_law, _timed_front) call compiled and the numpy engines (shield.robust.stopping, shield.robust.timed) and
# shield.separation.cone_separates call as ufuncs (PRIMITIVES below).


def separates_kernel(position, inputs, near, far, blur, slack):  # pragma: no cover - compiled
    """Whether a vehicle at rest at ``position`` under ``inputs`` (m/s^2) moves straight away from everything a
    threat's stopping segment can be (option ``separate``; docs/robust-law.md, "Separating from rest"):
    ``u . (p - q) >= blur + slack`` for ``u = inputs / |inputs|`` and both ends ``q`` (``near``, ``far``, m) of the
    threat's believed stopping segment, which lies within ``blur`` (m; 0 for exact states) of its true one."""
    magnitude = abs(inputs)
    if not magnitude > 0.0:
        return False
    unit = divided_kernel(inputs, magnitude)
    return min(along_kernel(position - near, unit), along_kernel(position - far, unit)) >= blur + slack


def cone_separates_kernel(position, velocity, inputs, dt, near, far, blur, slack):  # pragma: no cover - compiled
    """The motion-cone test of one vehicle against one threat (option ``separate_moving``;
    :func:`shield.separation.cone_separates`, whose module docstring gives the argument): every nonzero generator
    ``g`` of ``{v, v + a dt}`` has ``g . (p - q) >= |g| (blur + slack)`` for both ends ``q`` (``near``, ``far``, m)
    of the threat's believed stopping segment, and one generator at least is nonzero. ``position`` (m),
    ``velocity`` (m/s): the vehicle's exact state; ``inputs``: its input as it flies it (speed limit applied),
    m/s^2."""
    margin = blur + slack
    size = abs(velocity)
    # `not >=`: a NaN fails the test (fail closed)
    if size > 0.0 and not min(along_kernel(position - near, velocity),
                              along_kernel(position - far, velocity)) >= size * margin:
        return False
    generator = velocity + inputs * dt
    after = abs(generator)
    if after > 0.0 and not min(along_kernel(position - near, generator),
                               along_kernel(position - far, generator)) >= after * margin:
        return False
    return size > 0.0 or after > 0.0


# Non-cooperative vehicles (option ``non_cooperative``; docs/robust-law.md, "Non-cooperative vehicles"), planar, under
# the stopping certificate: the corridor of a vehicle that does not run the law is its future ray, drawn as a segment
# of length ray_length(...) (ray_end_kernel), with rho = 0 and no a_j dt^2 / 2 in the in-step clearance
# (during_kernel with a_dst = 0).


def ray_end_kernel(position, velocity, length):  # pragma: no cover - compiled
    """The far end of a non-cooperative vehicle's drawn ray: ``length`` (m) from ``position`` along ``velocity``,
    ``position`` itself at rest (a static obstacle)."""
    speed = abs(velocity)
    if speed > 0.0:
        return position + divided_kernel(velocity, speed) * length
    return position


def ray_length(position, reach, d_min):  # pragma: no cover - compiled
    """The length, m, of the segment that stands for a non-cooperative vehicle's ray: the extent of the flat
    ``(M,)`` complex positions (x range plus y range) plus twice the largest ``reach`` (``(M,)`` corridor plus rho,
    m) plus ``d_min`` plus 1 m, so that its end lies farther from the vehicle than any point of any vehicle's step or
    stopping segment, and every distance to the segment is the distance to the ray."""
    low_x = high_x = position[0].real
    low_y = high_y = position[0].imag
    widest = reach[0]
    for i in range(1, position.size):
        low_x, high_x = min(low_x, position[i].real), max(high_x, position[i].real)
        low_y, high_y = min(low_y, position[i].imag), max(high_y, position[i].imag)
        widest = max(widest, reach[i])
    return (high_x - low_x) + (high_y - low_y) + 2.0 * widest + d_min + 1.0


for _name in ("separates_kernel", "cone_separates_kernel", "ray_end_kernel", "ray_length"):
    globals()[_name] = _jit(globals()[_name])
PRIMITIVES.update({
    "ray_end_kernel": "complex128(complex128, complex128, float64)",
    "separates_kernel": "boolean(complex128, complex128, complex128, complex128, float64, float64)",
    "cone_separates_kernel": "boolean(complex128, complex128, complex128, float64, complex128, complex128, float64, "
                             "float64)",
})


def ray_gap_kernel(a, b, start, velocity):  # pragma: no cover - compiled
    """The distance, m, from the segment ``[a, b]`` to the ray ``{start + velocity t, t >= 0}`` (the point ``start``
    at rest): the ray drawn by :func:`ray_end_kernel` as a segment of length ``max(|a - start|, |b - start|) + 1`` m,
    past the projection of every point of ``[a, b]`` on it, so that the nearest point of the whole ray lies on it
    (the timed certificate's rest of a non-cooperative vehicle's coasting, :mod:`shield.robust.timed`)."""
    length = max(abs(a - start), abs(b - start)) + 1.0
    return scalar_segment_distance(a, b, start, ray_end_kernel(start, velocity, length))


ray_gap_kernel = _jit(ray_gap_kernel)


def right_of_way_turn(turn: float) -> complex:
    """The unit complex factor that turns a heading clockwise by ``turn`` rad (both engines take it from here)."""
    return complex(np.exp(-1j * float(turn)))


def tube_horizon_kernel(speed, a_max, dt, r_v):  # pragma: no cover - compiled
    """When the timed certificate's tube stops growing, s (:func:`tube_kernel`): 1e300 for ``a_max = 0``."""
    # a_max = 0: no horizon (1e300 s stands for it; the division, not taken, would still run ahead of the branch in
    # the ufunc and raise numpy's floating-point flags: its divisor is kept above 0, a_max itself for any a_max > 0).
    return (speed + r_v + a_max * dt) / max(a_max, 1e-300) + dt if a_max > 0.0 else 1e300


def tube_at_kernel(t, horizon, a_max, dt, r_p, r_v):  # pragma: no cover - compiled
    """:func:`tube_kernel` at ``t`` (s) given its horizon (:func:`tube_horizon_kernel`), m: the loops over braking
    steps take the horizon, a division, once per pair."""
    reach_t = min(t, horizon)
    return a_max * (0.5 * dt * dt) + a_max * dt * reach_t + (r_p + r_v * dt + r_v * reach_t)


def tube_kernel(t, speed, a_max, dt, r_p, r_v):  # pragma: no cover - compiled
    """The timed certificate's tube radius ``r(t)``, m (:func:`shield.robust.timed.tube_radius`); 0 plus the believed
    state's radii for ``a_max = 0``, a vehicle no input moves (a non-cooperative one: its braking is its coasting)."""
    return tube_at_kernel(t, tube_horizon_kernel(speed, a_max, dt, r_v), a_max, dt, r_p, r_v)


tube_horizon_kernel = _jit(tube_horizon_kernel)
tube_at_kernel = _jit(tube_at_kernel)
tube_kernel = _jit(tube_kernel)


def timed_during_kernel(gap, a_j, sag, dt, rp_j, rv_j):  # pragma: no cover - compiled
    """The timed certificate's in-step clearance, m (:mod:`shield.robust.timed`, "Certificate"): ``gap`` (``d_min``
    plus the slack) widened by how far j's input moves it (``a_j dt^2 / 2``), the relative parabola's sag
    (``sag dt^2 / 8``, ``sag`` the input's magnitude, m/s^2) and a believed state's radii (``rp_j + rv_j dt``)."""
    return gap + a_j * (0.5 * dt * dt) + sag * (dt * dt / 8.0) + (rp_j + rv_j * dt)


def timed_braking_clearance_kernel(gap, a_i, a_j, dt, tube):  # pragma: no cover - compiled
    """The timed certificate's clearance of one braking step's chord, m: ``gap`` widened by the relative curve's
    sag ``(a_i + a_j) dt^2 / 8`` and j's tube at the step's end, ``tube`` (:func:`tube_kernel`)."""
    return gap + (a_i + a_j) * (dt * dt / 8.0) + tube


# Inlined into their callers at numba's IR (inline="always"): the planar kernels then compile to the code they had
# when these sums were written out in them.
timed_during_kernel = numba.njit(inline="always", cache=True)(timed_during_kernel)
timed_braking_clearance_kernel = numba.njit(inline="always", cache=True)(timed_braking_clearance_kernel)


def timed_input_kernel(p_i, v_i, a_i, u, dt):  # pragma: no cover - compiled
    """What :func:`timed_pass_kernel` takes of vehicle i under input ``u`` (m/s^2), which its neighbour does not change:
    ``(start_i, |u|, speed_i, line_i, stop_i)``, the step's end (m), the input's magnitude, the speed after the step
    (m/s), its unit direction and the stopping length from it (m)."""
    start_i = p_i + v_i * dt + u * (0.5 * dt * dt)
    w_i = v_i + u * dt
    speed_i = abs(w_i)
    return start_i, abs(u), speed_i, _unit_along(w_i, speed_i), _stopping_length(speed_i, a_i, dt)


def timed_neighbour_kernel(p_j, v_j, a_j, rp_j, rv_j, dt):  # pragma: no cover - compiled
    """What :func:`timed_pass_kernel` takes of the neighbour j, which i's input does not change: ``(start_j, speed_j,
    line_j, stop_j, tube_j)``, its coasting's end (m), its speed (m/s) and unit direction, its stopping length (m; its
    divisor kept above 0 for ``a_j = 0``, where it is unused) and its whole tube ``r(inf)`` (m)."""
    return timed_neighbour_from(p_j, v_j, abs(v_j), a_j, rp_j, rv_j, dt)


def timed_neighbour_from(p_j, v_j, speed_j, a_j, rp_j, rv_j, dt):  # pragma: no cover - compiled
    # timed_neighbour_kernel given j's speed abs(v_j) (the front holds it already)
    start_j = p_j + v_j * dt  # j coasting, the reference
    return (start_j, speed_j, _unit_along(v_j, speed_j), _stopping_length(speed_j, 1.0 if a_j == 0.0 else a_j, dt),
            tube_kernel(np.inf, speed_j, a_j, dt, rp_j, rv_j))


def braking_points_kernel(start, line, speed, step, probe, dt):  # pragma: no cover - compiled
    """One vehicle's points of the sampled braking before and after braking step ``probe`` (>= 1), m: ``start +
    line travel`` for its travel over ``probe - 1`` and ``probe`` steps, summed step by step as the timed test sums it
    (:func:`braking_speed_kernel`, :func:`braking_advance_kernel`; each vehicle's travel is a sum of its own
    terms). ``start``: the step's end, m; ``line``: the unit direction; ``speed``: m/s; ``step``: ``a dt``, m/s."""
    travel = 0.0
    sigma = speed
    before = start
    for k in range(1, probe + 1):
        following = braking_speed_kernel(speed, step, k)
        if k == probe:
            before = start + line * travel
        travel += braking_advance_kernel(sigma, following, dt)
        sigma = following
    return before, start + line * travel


braking_points_kernel = _jit(braking_points_kernel)


def timed_pass_kernel(p_i, v_i, a_i, p_j, v_j, a_j, rp_j, rv_j, u, dt, d_min, slack, steps, probe):  # pragma: no cover
    # shield.robust.timed.timed_certified for one directed pair and one input, stopping at its first failing check; with
    # probe > 0 the chord of braking step `probe` is checked first (where coasting came closest to failing): the
    # parts of i and of j (timed_input_kernel, timed_neighbour_kernel), then the test (timed_pass_from), which the
    # compiled loops call with those parts computed once per vehicle or input.
    start_i, size_u, speed_i, line_i, stop_i = timed_input_kernel(p_i, v_i, a_i, u, dt)
    start_j, speed_j, line_j, stop_j, tube_j = timed_neighbour_kernel(p_j, v_j, a_j, rp_j, rv_j, dt)
    return timed_pass_from(p_i, a_i, p_j, v_j, a_j, rp_j, rv_j, dt, d_min, slack, steps, probe, start_i, size_u, speed_i,
                           line_i, stop_i, start_j, speed_j, line_j, stop_j, tube_j)


def timed_pass_from(p_i, a_i, p_j, v_j, a_j, rp_j, rv_j, dt, d_min, slack, steps, probe, start_i, size_u, speed_i, line_i,
                    stop_i, start_j, speed_j, line_j, stop_j, tube_j):  # pragma: no cover - compiled
    # timed_pass_kernel's test given the parts of i (timed_input_kernel) and of j (timed_neighbour_kernel).
    # The sums and products are numpy's, in its order, so that only rounding can part the two. Its first checks
    # (timed_first_checks_kernel), in their order with the probe's chord between the disk and the midpoints' bound
    # (after the disk, before the bound: it fails more often than the bound passes), then timed_pass_tail.
    first = timed_first_checks_kernel(p_i, a_i, p_j, a_j, rp_j, rv_j, dt, d_min, slack, start_i, size_u, line_i, stop_i,
                                      start_j, line_j, stop_j, tube_j)
    if first == FIRST_FAILS:
        return False
    if first == FIRST_COASTS:
        # A j without authority (a_j = 0: a non-cooperative vehicle, shield.robust.timed) coasts for ever: its braking
        # has no end (no disk); every later relative position is a point of its ray less one of i's braking segment,
        # and so is every chord between two of them (that set is convex): once the ray keeps the largest of the later
        # clearances from i's braking segment, the rest passes.
        if ray_gap_kernel(start_i, start_i + line_i * stop_i, start_j, v_j) >= timed_braking_clearance_kernel(
                d_min + slack, a_i, a_j, dt, tube_j):
            return True
    elif first == FIRST_DISK:
        return True
    if 0 < probe <= steps:  # the same sums as the loop of timed_pass_tail, so the same chord
        before_i, after_i = braking_points_kernel(start_i, line_i, speed_i, a_i * dt, probe, dt)
        before_j, after_j = braking_points_kernel(start_j, line_j, speed_j, a_j * dt, probe, dt)
        if origin_segment_distance(before_j - before_i, after_j - after_i) < timed_braking_clearance_kernel(
                d_min + slack, a_i, a_j, dt, tube_kernel(probe * dt, speed_j, a_j, dt, rp_j, rv_j)):
            return False
    if first == FIRST_MIDPOINTS:
        return True
    return timed_pass_tail(p_i, a_i, p_j, v_j, a_j, rp_j, rv_j, dt, d_min, slack, steps, start_i, speed_i, line_i,
                           stop_i, start_j, speed_j, line_j, stop_j, tube_j)


def timed_pass_tail(p_i, a_i, p_j, v_j, a_j, rp_j, rv_j, dt, d_min, slack, steps, start_i, speed_i, line_i, stop_i,
                    start_j, speed_j, line_j, stop_j, tube_j):  # pragma: no cover - compiled
    # timed_pass_from after its step's chord, its disk (or ray), its probe's chord and its midpoints' bound have
    # neither failed nor passed: the braking segments' distance (the same early pass as the midpoints'), then the
    # loop over braking steps. The front calls it where timed_first_checks_kernel left a pair unsure.
    coasts = a_j == 0.0
    clear = timed_braking_clearance_kernel(d_min + slack, a_i, a_j, dt, tube_j)
    if not coasts and scalar_segment_distance(start_i, start_i + line_i * stop_i, start_j,
                                              start_j + line_j * stop_j) >= clear + CERTAIN_MARGIN:
        return True
    if not coasts and a_i > 0.0:  # the loop's answer from closed forms, where they are sure of it
        rough = rough_tail_kernel(a_i, a_j, rp_j, rv_j, dt, d_min, slack, steps, start_i, speed_i, line_i, stop_i,
                                  start_j, speed_j, line_j, stop_j, tube_j)
        if rough != TAIL_UNSURE:
            return rough == TAIL_PASSES
    step_i, step_j = a_i * dt, a_j * dt
    travel_i = travel_j = 0.0
    sigma_i, sigma_j = speed_i, speed_j
    previous = start_j - start_i
    skip = 0  # steps ahead whose chords are known to pass
    horizon_j = tube_horizon_kernel(speed_j, a_j, dt, rv_j)
    for k in range(1, steps + 1):
        next_i, next_j = braking_speed_kernel(speed_i, step_i, k), braking_speed_kernel(speed_j, step_j, k)
        travel_i += braking_advance_kernel(sigma_i, next_i, dt)
        travel_j += braking_advance_kernel(sigma_j, next_j, dt)
        sigma_i, sigma_j = next_i, next_j
        if skip > 1:  # neither this step's chord nor its end is needed
            skip -= 1
            continue
        relative = (start_j + line_j * travel_j) - (start_i + line_i * travel_i)
        if skip == 1:  # the last known step: its chord passes, its end starts the next chord
            skip = 0
        elif origin_segment_distance(previous, relative) < timed_braking_clearance_kernel(
                d_min + slack, a_i, a_j, dt, tube_at_kernel(k * dt, horizon_j, a_j, dt, rp_j, rv_j)):
            return False
        if coasts:
            if sigma_i == 0.0:  # i at rest from here on: what is left is j's ray against i's rest (below)
                break
        rough = rough_modulus_kernel(relative)
        if not coasts and exceeds_from(rough, relative, max(stop_i - travel_i, 0.0), max(stop_j - travel_j, 0.0),
                                       clear):
            return True
        # The ends of the next s steps lie within (sigma_i + sigma_j) s dt of this one (the speeds only fall), so
        # their chords keep `clear`, the largest clearance still to check, where that disk does: skip their tests.
        # The count from the rough modulus, or the exact one where an integer lies within BAND of it.
        reach = max((sigma_i + sigma_j) * dt, 1e-300)
        ahead = min((rough - clear) / reach, steps + 1.0)
        error = BAND * ((rough + abs(clear)) / reach + abs(ahead)) + BAND_FLOOR / reach
        if not (ahead + error < 2.0 or np.floor(ahead - error) == np.floor(ahead + error)):  # NaN: exact
            ahead = min((abs(relative) - clear) / reach, steps + 1.0)
        if ahead >= 2.0:
            skip = int(ahead)
        previous = relative
    if coasts:  # the rest of i's braking against the rest of j's ray
        return ray_gap_kernel(start_i + line_i * travel_i, start_i + line_i * stop_i, start_j + line_j * travel_j,
                              v_j) >= d_min + slack + tube_j
    return scalar_segment_distance(
        start_i + line_i * travel_i, start_i + line_i * stop_i,
        start_j + line_j * travel_j, start_j + line_j * stop_j) >= (
        d_min + slack + tube_j)


def closed_form_error_kernel(size, speed_i, speed_j, step_i, step_j, dt, steps):  # pragma: no cover - compiled
    """A bound, m, far above how far a chord's distance from the closed-form travels (:func:`braking_travel_kernel`)
    over ``steps`` braking steps lies from the one the timed test's sums give: 1e-9 of the magnitudes that enter,
    ``size`` (1 plus the step ends' coordinates' magnitudes, m) and the travels, against rounding of a few ulps
    (2.2e-16) of them a step. For :func:`rough_tail_kernel` and :func:`timed_probe_from` (and its twin in space)."""
    return 1e-9 * (steps + 1.0) * (size + (steps + 1.0) * (speed_i + speed_j + step_i + step_j) * dt)


def rest_steps_kernel(speed, step):  # pragma: no cover - compiled
    """The sampled braking's whole steps before rest from ``speed`` (m/s), shedding ``step = a dt`` (m/s) a step:
    ``floor(speed / step)`` (:func:`braking_travel_kernel`'s ``rest``); inf for ``step = 0`` (a vehicle without
    authority coasts for ever). The divisor is kept above 0, as :func:`tube_horizon_kernel`'s: a ufunc runs the
    division ahead of the select (numpy's floating-point flags)."""
    return np.floor(speed / max(step, 1e-300)) if step > 0.0 else np.inf


def planar_error_kernel(start_i, start_j, speed_i, speed_j, step_i, step_j, dt, steps):  # pragma: no cover
    # closed_form_error_kernel of two planar step ends (complex, m): the size from their coordinates' magnitudes in
    # the order the twin in space sums them
    return closed_form_error_kernel(1.0 + abs(start_i.real) + abs(start_i.imag) + abs(start_j.real)
                                    + abs(start_j.imag), speed_i, speed_j, step_i, step_j, dt, steps)


for _name in ("closed_form_error_kernel", "rest_steps_kernel", "planar_error_kernel"):
    globals()[_name] = _jit(globals()[_name])

#: The outcomes of rough_tail_kernel.
TAIL_FAILS, TAIL_PASSES, TAIL_UNSURE = 0, 1, -1
#: Steps of rough_tail_kernel's blocks (a vector of doubles on AVX-512).
TAIL_BLOCK = 8


def rough_tail_kernel(a_i, a_j, rp_j, rv_j, dt, d_min, slack, steps, start_i, speed_i, line_i, stop_i, start_j, speed_j,
                      line_j, stop_j, tube_j):  # pragma: no cover - compiled
    """:func:`timed_pass_tail`'s loop answered from closed forms, where they are sure of it: ``TAIL_FAILS``,
    ``TAIL_PASSES`` or ``TAIL_UNSURE`` (the loop answers). For ``a_i > 0`` and ``a_j > 0``; the arguments are the
    tail's.

    Each braking step's relative position comes from the travels in closed form (:func:`braking_travel_kernel`), not
    from the loop's sums, and each chord is tested without a division or a root: its squared distance from the origin
    is the smaller squared end where the origin's foot falls outside the chord, else ``cross^2 / |chord|^2``,
    compared as ``cross^2`` against ``clearance^2 |chord|^2``. A chord fails for sure where it misses its clearance
    less ``e``, and passes for sure where it keeps it plus ``e``; ``e`` (:func:`closed_form_error_kernel`, over the
    ``last`` steps) is far above the rounding that parts these numbers from the loop's. The loop's skips and early
    passes are bounds that hold exactly, so the loop fails wherever a chord fails for sure, and passes wherever every
    chord and the rests pass for sure. After both brakings have stopped (step ``last``) the relative position stays,
    and only the largest clearance still to check, at step ``steps``, is taken; then the rests, by the disk of the
    remaining lengths (the loop's last check, the segments' distance, is no smaller). Any NaN or infinity answers
    ``TAIL_UNSURE``.

    The steps go in blocks of :data:`TAIL_BLOCK` without a branch inside, so that they compile to vector code; the
    loop over a pair's steps is its cost, ~200 ns a pair against ~90 here on the bench's states."""
    step_i, step_j = a_i * dt, a_j * dt
    if not (step_i > 0.0 and step_j > 0.0):  # (a product of tiny factors may round to 0)
        return np.int64(TAIL_UNSURE)
    rest_i, rest_j = rest_steps_kernel(speed_i, step_i), rest_steps_kernel(speed_j, step_j)
    horizon_j = tube_horizon_kernel(speed_j, a_j, dt, rv_j)
    gap = d_min + slack
    ox, oy = start_j.real - start_i.real, start_j.imag - start_i.imag
    lix, liy, ljx, ljy = line_i.real, line_i.imag, line_j.real, line_j.imag
    top = max(rest_i, rest_j) + 2.0  # both at rest from this step on
    last = int(top) if top < steps else steps  # (NaN: steps)
    e = planar_error_kernel(start_i, start_j, speed_i, speed_j, step_i, step_j, dt, last)
    fails = unsure = 0
    for block in range((last + TAIL_BLOCK - 1) // TAIL_BLOCK):
        for u in range(TAIL_BLOCK):
            k = block * TAIL_BLOCK + u + 1.0
            travel_i = braking_travel_kernel(speed_i, step_i, k - 1.0, rest_i, dt)
            travel_j = braking_travel_kernel(speed_j, step_j, k - 1.0, rest_j, dt)
            bx, by = ox + ljx * travel_j - lix * travel_i, oy + ljy * travel_j - liy * travel_i
            travel_i = braking_travel_kernel(speed_i, step_i, k, rest_i, dt)
            travel_j = braking_travel_kernel(speed_j, step_j, k, rest_j, dt)
            rx, ry = ox + ljx * travel_j - lix * travel_i, oy + ljy * travel_j - liy * travel_i
            dx, dy = rx - bx, ry - by
            length = dx * dx + dy * dy
            foot = -(bx * dx + by * dy)
            cross = bx * dy - by * dx
            inside = (foot > 0.0) & (foot < length)
            ends = min(bx * bx + by * by, rx * rx + ry * ry)
            c = timed_braking_clearance_kernel(gap, a_i, a_j, dt, tube_at_kernel(k * dt, horizon_j, a_j, dt, rp_j, rv_j))
            lo, hi = c - e, c + e
            counted = k <= last
            fails += counted & (lo > 0.0) & ((ends < lo * lo) | (inside & (cross * cross < lo * lo * length)))
            unsure += counted & ~((ends > hi * hi) & (~inside | (cross * cross > hi * hi * length)))
        if fails > 0:
            return np.int64(TAIL_FAILS)
    if unsure > 0:
        return np.int64(TAIL_UNSURE)
    travel_i = braking_travel_kernel(speed_i, step_i, steps * 1.0, rest_i, dt)
    travel_j = braking_travel_kernel(speed_j, step_j, steps * 1.0, rest_j, dt)
    rx, ry = ox + ljx * travel_j - lix * travel_i, oy + ljy * travel_j - liy * travel_i
    r = np.sqrt(rx * rx + ry * ry)
    if last < steps:  # the steps at rest: their largest clearance
        c = timed_braking_clearance_kernel(gap, a_i, a_j, dt, tube_at_kernel(steps * dt, horizon_j, a_j, dt, rp_j,
                                                                             rv_j))
        if r < c - e:
            return np.int64(TAIL_FAILS)
        if not r > c + e:
            return np.int64(TAIL_UNSURE)
    if r - max(stop_i - travel_i, 0.0) - max(stop_j - travel_j, 0.0) > gap + tube_j + e:
        return np.int64(TAIL_PASSES)
    return np.int64(TAIL_UNSURE)


#: The outcomes of timed_first_checks_kernel.
FIRST_FAILS, FIRST_DISK, FIRST_MIDPOINTS, FIRST_UNSURE, FIRST_COASTS = 0, 1, 2, 3, 4


def timed_first_checks_kernel(p_i, a_i, p_j, a_j, rp_j, rv_j, dt, d_min, slack, start_i, size_u, line_i, stop_i,
                              start_j, line_j, stop_j, tube_j):  # pragma: no cover - compiled
    """:func:`timed_pass_from`'s first checks, all taken, without a branch between them:

    * ``FIRST_FAILS``: the step's chord misses its clearance (the test fails);
    * ``FIRST_COASTS``: it keeps it, and j has no authority (``a_j = 0``: its ray decides, in timed_pass_from);
    * ``FIRST_DISK``: it keeps it, and every later relative position (the braking steps' ends and the rests) lies
      within the two brakings' remaining lengths of the step's end, the stopping length bounding the sampled travel:
      that disk keeps the largest of the later clearances, so the rest passes;
    * ``FIRST_MIDPOINTS``: not the disk, but the braking segments lie ``clear`` apart (and :data:`CERTAIN_MARGIN`
      more for rounding), told from their midpoints (``segments_apart_kernel``: no division). Every later relative
      position is a point of j's braking segment less one of i's, and so is every chord between two of them (that
      set is convex), so every later check passes, unless a probe's chord fails first (``timed_pass_from``);
    * ``FIRST_UNSURE``: none of these (``timed_pass_tail`` answers).

    The front runs it over all its pairs (probe 0: the four outcomes are the test's answer, or the tail's), whose
    outcomes no branch predictor foresees; on the bench's states a pair's first checks cost about 20 ns more where
    each was a branch. stop_j: for ``a_j = 0`` finite (timed_neighbour_kernel's divisor is kept above 0) and unused."""
    fails = origin_segment_distance(p_j - p_i, start_j - start_i) < timed_during_kernel(
        d_min + slack, a_j, size_u, dt, rp_j, rv_j)
    clear = timed_braking_clearance_kernel(d_min + slack, a_i, a_j, dt, tube_j)
    disk = exceeds_kernel(start_j - start_i, stop_i, stop_j, clear)
    apart = segments_apart_kernel(start_i, line_i, stop_i, start_j, line_j, stop_j, clear + 2.0 * CERTAIN_MARGIN)
    return (np.int64(FIRST_FAILS) if fails else np.int64(FIRST_COASTS) if a_j == 0.0 else np.int64(FIRST_DISK)
            if disk else np.int64(FIRST_MIDPOINTS) if apart else np.int64(FIRST_UNSURE))


for _name in ("timed_input_kernel", "timed_neighbour_from", "timed_neighbour_kernel", "rough_tail_kernel",
              "timed_pass_tail", "timed_first_checks_kernel", "timed_pass_from"):
    globals()[_name] = _jit(globals()[_name])
timed_pass_kernel = _jit(timed_pass_kernel)


#: The length of a row of :func:`timed_neighbour_row` (the plane; in space the choice keeps none, ``_timed_choose_d``).
NEIGHBOUR_PARTS = 13


def timed_neighbour_row(p_j, v_j, a_j, rp_j, rv_j, a_i, dt, d_min, slack, steps, probe, row):  # pragma: no cover
    # What _timed_choose's tests of one pair share, written into row (NEIGHBOUR_PARTS floats): the parts of j
    # (timed_neighbour_kernel: start_j, speed_j, line_j, stop_j, tube_j); for the probe's step (1 <= probe <= steps),
    # j's braking points before and after it (braking_points_kernel) and the chord's clearance there; and the disk's
    # clearance (timed_pass_from's `clear`).
    start_j, speed_j, line_j, stop_j, tube_j = timed_neighbour_kernel(p_j, v_j, a_j, rp_j, rv_j, dt)
    row[0], row[1], row[2], row[3], row[4], row[5], row[6] = (start_j.real, start_j.imag, speed_j, line_j.real,
                                                              line_j.imag, stop_j, tube_j)
    if 0 < probe <= steps:
        before, after = braking_points_kernel(start_j, line_j, speed_j, a_j * dt, probe, dt)
        row[7], row[8], row[9], row[10] = before.real, before.imag, after.real, after.imag
        row[11] = timed_braking_clearance_kernel(d_min + slack, a_i, a_j, dt,
                                                 tube_kernel(probe * dt, speed_j, a_j, dt, rp_j, rv_j))
    row[12] = timed_braking_clearance_kernel(d_min + slack, a_i, a_j, dt, tube_j)  # the disk's


def braking_travel_kernel(speed, step, count, rest, dt):  # pragma: no cover - compiled
    """The sampled braking's travel over its first ``count`` steps (a float) from ``speed`` (m/s), m, in closed form
    (:func:`braking_travels_kernel`; ``rest = floor(speed / step)``, the steps before rest)."""
    m = min(count, rest)
    travel = m * speed * dt - step * dt * (m * m) * 0.5
    # the step that reaches rest, if it is among them (a select, not a branch: the rough rows are vectorized)
    return travel + ((speed - m * step) * (0.5 * dt) if count > m else 0.0)


def braking_travels_kernel(speed, step, k, dt):  # pragma: no cover - compiled
    """The sampled braking's travel over its first ``k - 1`` and ``k`` steps from ``speed`` (m/s), m, in closed form
    (``step = a dt > 0``, m/s shed per step): the sum of :func:`braking_advance_kernel`
    over the first ``n`` steps is ``m s dt - step dt m^2 / 2`` for the ``m = min(n, floor(s / step))`` steps before
    rest, plus ``(s - m step) dt / 2`` if the step that reaches rest is among them (:func:`braking_travel_kernel`).
    The same numbers as the sums up to rounding (the sum is continuous across ``floor``'s jumps), for tests that allow
    for it (:func:`rough_chord_error_kernel`), never for a value the law keeps."""
    rest = np.floor(speed / step)
    return (braking_travel_kernel(speed, step, k - 1.0, rest, dt), braking_travel_kernel(speed, step, k * 1.0, rest, dt))


def rough_chord_error_kernel(start_i, far_j, before, relative, speed_i, step_i, probe, dt):  # pragma: no cover
    # A bound, m, far above how far the probe chord's distance from braking_travels_kernel can lie from the one
    # timed_pass_from sums: both travels round within some probe ulps of the largest term they add (at most speed_i
    # (probe + 1) dt), every point and difference within a few ulps of the magnitudes that enter it, and the segment
    # distance within a few ulps of its points' (1e-9 against ulps of 2.2e-16 per unit of those magnitudes).
    scale = (1.0 + abs(start_i.real) + abs(start_i.imag) + abs(far_j.real) + abs(far_j.imag) + abs(before.real)
             + abs(before.imag) + abs(relative.real) + abs(relative.imag) + (probe + 1.0) * (speed_i + step_i) * dt)
    return 1e-9 * (probe + 1.0) * scale


def rough_probe_fails_kernel(p_i, v_i, a_i, u, dt, probe, start_j, stop_j, before_j, after_j, chord_clear,
                             clear):  # pragma: no cover - compiled
    """Whether :func:`timed_pass_row`'s rough stage shows that input ``u`` fails against the pair's neighbour j
    (never True where the test passes; False where unsure): the probe's chord (braking step ``probe >= 1``) misses
    ``chord_clear`` and the disk of the two stopping lengths misses ``clear``, each by more than the rounding that
    parts these rough parts from :func:`timed_pass_from`'s own sums (:func:`rough_chord_error_kernel`, 1e-9 of their
    terms). From i's state (``p_i``, ``v_i``, ``a_i > 0``), and j's parts of :func:`timed_neighbour_row`: its step end
    ``start_j``, stopping length ``stop_j`` (``a_j > 0``) and braking points ``before_j``, ``after_j`` around the
    probe's step. The rough parts: no hypot (:func:`rough_modulus_kernel`), i's travel in closed form
    (:func:`braking_travels_kernel`), a product for the unit direction. No branch (selects and ``&``), so that
    :func:`rough_probe_row` runs as vector code over a vehicle's candidates."""
    start_i = p_i + v_i * dt + u * (0.5 * dt * dt)  # timed_input_kernel's start_i
    w_i = v_i + u * dt
    speed = rough_modulus_kernel(w_i)
    per_speed = 1.0 / (speed if speed > 0.0 else 1.0)
    line = complex(w_i.real * per_speed, w_i.imag * per_speed)  # _unit_along, roughly (a product, not a quotient)
    early, late = braking_travels_kernel(speed, a_i * dt, probe, dt)
    before = before_j - (start_i + line * early)
    relative = after_j - (start_i + line * late)
    # the chord's squared distance from the origin (origin_segment_distance up to rounding, without its root)
    bx, by, dx, dy = before.real, before.imag, relative.real - before.real, relative.imag - before.imag
    length = dx * dx + dy * dy
    t = min(max(-(bx * dx + by * dy) / (length if length > 0.0 else 1.0), 0.0), 1.0) if length > 0.0 else 0.0
    qx, qy = bx + t * dx, by + t * dy
    limit = chord_clear - rough_chord_error_kernel(start_i, after_j, before, relative, speed, a_i * dt, probe, dt)
    gap = start_j - start_i
    stop = _stopping_length(speed, a_i, dt)
    return ((limit > 0.0) & (qx * qx + qy * qy < limit * limit)
            & (rough_modulus_kernel(gap) - stop - stop_j < clear - 1e-9 * (
                1.0 + abs(gap.real) + abs(gap.imag) + stop + stop_j + abs(clear))))


def rough_probe_row(p_i, v_i, a_i, candidates, dt, probe, row, fails):  # pragma: no cover - compiled
    # rough_probe_fails_kernel of each of vehicle i's candidates (C,) against one pair, from the pair's row
    # (timed_neighbour_row), into fails (C,) bool. The row's parts are read before the loop, so that the loop, with
    # the kernel inlined and no branch, compiles to vector code (four candidates at a time on AVX2).
    start_j, stop_j, clear = complex(row[0], row[1]), row[5], row[12]
    before_j, after_j, chord_clear = complex(row[7], row[8]), complex(row[9], row[10]), row[11]
    k = probe * 1.0
    for c in range(candidates.size):
        fails[c] = rough_probe_fails_kernel(p_i, v_i, a_i, candidates[c], dt, k, start_j, stop_j, before_j, after_j,
                                            chord_clear, clear)


def timed_pass_row(p_i, v_i, a_i, p_j, v_j, a_j, rp_j, rv_j, u, dt, d_min, slack, steps, probe, row):  # pragma: no cover
    # timed_pass_kernel(..., probe) given the pair's row (timed_neighbour_row), with the same answer. timed_pass_from
    # fails on the step's chord, passes by the disk (or the ray), then fails on the probe's chord; where the probe's
    # chord fails its answer is "the step's chord and the disk pass". So the probe's chord, where most candidates
    # fail, is checked first, and first from rough parts of i (rough_probe_fails_kernel), whose True is the answer
    # False; everywhere else the exact parts decide, as timed_pass_from would (timed_pass_row_exact). _timed_pick runs
    # the rough stage for all of a vehicle's candidates at once (rough_probe_row), then the exact one.
    if (0 < probe <= steps and a_j > 0.0 and a_i > 0.0
            and rough_probe_fails_kernel(p_i, v_i, a_i, u, dt, probe * 1.0, complex(row[0], row[1]), row[5],
                                         complex(row[7], row[8]), complex(row[9], row[10]), row[11], row[12])):
        return False  # the probe's chord and the disk fail, as they would from the exact parts
    return timed_pass_row_exact(p_i, v_i, a_i, p_j, v_j, a_j, rp_j, rv_j, u, dt, d_min, slack, steps, probe, row)


def timed_pass_row_exact(p_i, v_i, a_i, p_j, v_j, a_j, rp_j, rv_j, u, dt, d_min, slack, steps, probe,
                         row):  # pragma: no cover - compiled
    # timed_pass_row after its rough stage: the exact parts of i, the probe's chord from them, then timed_pass_from.
    start_j, speed_j, line_j = complex(row[0], row[1]), row[2], complex(row[3], row[4])
    stop_j, tube_j, clear = row[5], row[6], row[12]
    start_i, size_u, speed_i, line_i, stop_i = timed_input_kernel(p_i, v_i, a_i, u, dt)
    if 0 < probe <= steps:
        before_i, after_i = braking_points_kernel(start_i, line_i, speed_i, a_i * dt, probe, dt)
        if origin_segment_distance(complex(row[7], row[8]) - before_i, complex(row[9], row[10]) - after_i) < row[11]:
            # the probe's chord fails: only the step's chord and the disk (or the ray) before it can pass
            first = timed_first_checks_kernel(p_i, a_i, p_j, a_j, rp_j, rv_j, dt, d_min, slack, start_i, size_u, line_i,
                                              stop_i, start_j, line_j, stop_j, tube_j)
            if first == FIRST_COASTS:
                return ray_gap_kernel(start_i, start_i + line_i * stop_i, start_j, v_j) >= clear
            return first == FIRST_DISK
    # The probe's chord passes here (or there is none): timed_pass_from's own check of it, from the same sums, would
    # pass too, so it is left out (probe 0), and with it both brakings' sums up to the probe.
    return timed_pass_from(p_i, a_i, p_j, v_j, a_j, rp_j, rv_j, dt, d_min, slack, steps, 0, start_i, size_u, speed_i,
                           line_i, stop_i, start_j, speed_j, line_j, stop_j, tube_j)


def _vector_twin(function, **kernels):
    """``function`` (its code, one source) compiled for vector code, as a function of its own (name ``_vector``
    appended, so that its machine code is cached apart from the scalar kernel's), with the globals named in
    ``kernels`` replaced by their vector twins: inlined at numba's IR into its caller, and with numpy's division
    semantics (no zero-division check, whose branch would keep the loop scalar; every divisor here is kept above 0).
    Plain Python under ``NUMBA_DISABLE_JIT=1``."""
    function = getattr(function, "py_func", function)
    twin = types.FunctionType(function.__code__, {**function.__globals__, **kernels}, function.__name__ + "_vector",
                              function.__defaults__, function.__closure__)
    twin.__qualname__ = function.__qualname__ + "_vector"
    return numba.njit(inline="always", error_model="numpy", cache=True)(twin)


# The rough stage's kernels once as vector code, inlined into rough_probe_row (the same source: the same operations
# in the same order), and once as the other kernels are, for the scalar callers.
_rough = {name: _vector_twin(globals()[name]) for name in ("rough_modulus_kernel", "braking_travel_kernel",
                                                            "rough_chord_error_kernel")}
_rough["_stopping_length"] = _vector_twin(stopping_length_kernel)
_rough["braking_travels_kernel"] = _vector_twin(braking_travels_kernel, **_rough)
rough_probe_row = numba.njit(error_model="numpy", cache=True)(types.FunctionType(
    rough_probe_row.__code__, {**globals(), "rough_probe_fails_kernel": _vector_twin(rough_probe_fails_kernel, **_rough)},
    "rough_probe_row"))
for _name in ("braking_travel_kernel", "braking_travels_kernel", "rough_chord_error_kernel", "rough_probe_fails_kernel",
              "timed_neighbour_row", "timed_pass_row_exact", "timed_pass_row"):
    globals()[_name] = _jit(globals()[_name])


def timed_probe_kernel(p_i, v_i, a_i, p_j, v_j, a_j, rp_j, rv_j, dt, d_min, slack, steps):  # pragma: no cover
    # -1 where every input |u| <= a_i of vehicle i fails timed_pass_kernel against j, told from i's coasting alone: any
    # input's step ends within a_i dt^2 / 2 of coasting, and its braking after the step within i's own tube
    # r_i(t) (shield.robust.timed.tube_radius, whose bound holds for any vehicle) of the braking after coasting, so each
    # of its chords lies within those of coasting's (Hausdorff), and a coasting chord that misses its clearance by
    # more fails for every input. Otherwise the step whose chord comes closest to failing for coasting (0: none of
    # the steps measured), where a candidate most likely fails: the probe of timed_pass_kernel, whose answers do not
    # depend on it (it only orders the checks). With its own scratch (timed_probe_from; the compiled screen passes one
    # for all).
    return timed_probe_from(p_i, v_i, a_i, p_j, v_j, a_j, rp_j, rv_j, dt, d_min, slack, steps,
                            np.empty((PROBE_ROWS, steps + 1)))


#: The rows of timed_probe_from's scratch: each step's relative position (two rows) and the chord's margin.
PROBE_ROWS = 3


def timed_probe_from(p_i, v_i, a_i, p_j, v_j, a_j, rp_j, rv_j, dt, d_min, slack, steps, scratch):  # pragma: no cover
    # timed_probe_kernel given a scratch of at least (PROBE_ROWS, steps + 1) floats. Coasting's braking from closed
    # forms (braking_travel_kernel, as rough_tail_kernel takes it), each step's relative position, then each chord's
    # margin and what i's tube leaves of it, as vector code over all the steps (no step waits on another, and no
    # exit): -1 where one misses by more than closed_form_error_kernel's bound (far above how far these numbers lie
    # from the test's own sums), else the first step of the smallest margin. On the bench's states 230 against 350 ns
    # a probe (the summed travels, the margins, then the tests with the disk's exits, before).
    start_i = p_i + v_i * dt
    start_j = p_j + v_j * dt
    if origin_segment_distance(p_j - p_i, start_j - start_i) + a_i * (0.5 * dt * dt) < timed_during_kernel(
            d_min + slack, a_j, 0.0, dt, rp_j, rv_j):
        return -1
    speed_i, speed_j = abs(v_i), abs(v_j)
    line_i, line_j = _unit_along(v_i, speed_i), _unit_along(v_j, speed_j)
    horizon_i, horizon_j = tube_horizon_kernel(speed_i, a_i, dt, 0.0), tube_horizon_kernel(speed_j, a_j, dt, rv_j)
    step_i, step_j = a_i * dt, a_j * dt
    # the steps before rest; none for a_j = 0 (j coasts for ever: its travel is k speed_j dt)
    rest_i, rest_j = rest_steps_kernel(speed_i, step_i), rest_steps_kernel(speed_j, step_j)
    bound = planar_error_kernel(start_i, start_j, speed_i, speed_j, step_i, step_j, dt, steps)
    ox, oy = start_j.real - start_i.real, start_j.imag - start_i.imag
    lix, liy, ljx, ljy = line_i.real, line_i.imag, line_j.real, line_j.imag
    x, y, margin = scratch[0], scratch[1], scratch[2]
    for k in range(steps + 1):
        travel_i = braking_travel_kernel(speed_i, step_i, k * 1.0, rest_i, dt)
        travel_j = braking_travel_kernel(speed_j, step_j, k * 1.0, rest_j, dt)
        x[k], y[k] = ox + ljx * travel_j - lix * travel_i, oy + ljy * travel_j - liy * travel_i
    finite = True
    for k in range(1, steps + 1):
        finite &= np.isfinite(x[k - 1] + y[k - 1] + x[k] + y[k])  # origin_segment_distance's own test
    if finite:  # its branch-free form
        for k in range(1, steps + 1):
            margin[k] = finite_origin_segment_distance(x[k - 1], y[k - 1], x[k], y[k])
    else:
        for k in range(1, steps + 1):
            margin[k] = origin_segment_distance(complex(x[k - 1], y[k - 1]), complex(x[k], y[k]))
    fails = 0
    for k in range(1, steps + 1):
        margin[k] -= timed_braking_clearance_kernel(d_min + slack, a_i, a_j, dt,
                                                    tube_at_kernel(k * dt, horizon_j, a_j, dt, rp_j, rv_j))
        fails += margin[k] + tube_at_kernel(k * dt, horizon_i, a_i, dt, 0.0, 0.0) < -bound
    if fails > 0:
        return -1
    worst, worst_margin = 0, np.inf
    for k in range(1, steps + 1):
        if margin[k] < worst_margin:
            worst, worst_margin = k, margin[k]
    return worst


timed_probe_from = _jit(timed_probe_from)
timed_probe_kernel = _jit(timed_probe_kernel)


def certain_spread_kernel(speed_i, a_i, dt):  # pragma: no cover - compiled
    """``(coast, R - a_i dt^2 / 2)`` of :func:`timed_certain_kernel`'s bound, m: the stopping length from coasting's
    speed ``speed_i`` (m/s), and how far any input's braking points can lie from coasting's braking segment beyond
    the step's shift (its docstring), in the plane and in space alike."""
    coast = _stopping_length(speed_i, a_i, dt)
    longest = _stopping_length(speed_i + a_i * dt, a_i, dt)
    spread = longest
    if speed_i > 0.0:
        spread = min(longest, 2.0 * a_i * dt * longest / speed_i + (longest - coast))
    return coast, spread


certain_spread_kernel = _jit(certain_spread_kernel)


def timed_certain_kernel(p_i, v_i, a_i, p_j, v_j, a_j, rp_j, rv_j, dt, d_min, slack):  # pragma: no cover - compiled
    """Whether every input ``|u| <= a_i`` of vehicle i passes :func:`timed_pass_kernel` against j, told from i's
    coasting alone: the timed certificate's broad phase for a pair (False where unsure; never True where some input
    fails).

    The bound (planar; ``s`` m/s the speeds, ``stop`` :func:`stopping_length_kernel`, ``R`` below):

    * the step: an input's step chord (from ``p_j - p_i`` to ``start_j - start_i``) lies within ``a_i dt^2 / 2`` of
      coasting's (its second end moves by ``u dt^2 / 2``), so coasting's chord ``timed_during_kernel(gap, a_j, a_i)
      + a_i dt^2 / 2`` from the origin clears every input's in-step clearance (the sag term at ``|u| <= a_i``);
    * the braking: after input u, i brakes along ``w = v_i + u dt`` from ``start_i + u dt^2 / 2`` over at most
      ``stop(|w|) <= stop(s_i + a_i dt)`` (the sampled travel never exceeds the stopping length). Each of its points
      lies within ``R = a_i dt^2 / 2 + min(stop(s_i + a_i dt), 2 a_i dt stop(s_i + a_i dt) / s_i + stop(s_i + a_i dt)
      - stop(s_i))`` of coasting's braking segment (``|w/|w| - v/|v|| <= 2 |w - v| / |v|``; the disk around its start
      where ``s_i = 0``). Every relative position and chord the test checks is a point of j's braking segment less one
      of i's, so the two coasting segments ``clear + R`` apart (``clear`` :func:`timed_pass_kernel`'s largest braking
      clearance, which does not depend on the input) pass every check of every input.

    Both with :data:`CERTAIN_MARGIN` more for rounding. A j without authority (``a_j = 0``, coasting for ever) is never
    certain here. tests/test_timed_broad_phase.py checks the bound against :func:`timed_pass_kernel` on random pairs.
    """
    if a_j == 0.0:
        return False
    start_i = p_i + v_i * dt
    start_j = p_j + v_j * dt
    shift = a_i * (0.5 * dt * dt)
    if origin_segment_distance(p_j - p_i, start_j - start_i) < timed_during_kernel(
            d_min + slack, a_j, a_i, dt, rp_j, rv_j) + shift + CERTAIN_MARGIN:
        return False
    speed_i, speed_j = abs(v_i), abs(v_j)
    coast_i, spread = certain_spread_kernel(speed_i, a_i, dt)
    clear = timed_braking_clearance_kernel(d_min + slack, a_i, a_j, dt, tube_kernel(np.inf, speed_j, a_j, dt, rp_j, rv_j))
    line_i, line_j = _unit_along(v_i, speed_i), _unit_along(v_j, speed_j)
    stop_j = _stopping_length(speed_j, a_j, dt)
    bound = clear + shift + spread + CERTAIN_MARGIN
    # the midpoints' bound first (segments_apart_kernel, with CERTAIN_MARGIN more), then the segment distance
    return (segments_apart_kernel(start_i, line_i, coast_i, start_j, line_j, stop_j, bound + CERTAIN_MARGIN)
            or scalar_segment_distance(start_i, start_i + line_i * coast_i, start_j, start_j + line_j * stop_j) >= bound)


timed_certain_kernel = _jit(timed_certain_kernel)


def _timed_certified(src, dst, inputs, position, velocity, a_max, r_p, r_v, dt, d_min, slack, steps):  # pragma: no cover
    # In the plane (complex points); in space (rows of (M, D) arrays) the same source runs over the D twin of the test,
    # as _timed_certified_d (_over_kernels, below).
    ok = np.zeros((inputs.shape[0], inputs.shape[1]), dtype=np.bool_)
    for q in range(src.size):
        i, j = src[q], dst[q]
        for c in range(inputs.shape[1]):
            ok[q, c] = timed_pass_kernel(position[i], velocity[i], a_max[i], position[j], velocity[j], a_max[j], r_p[j],
                                   r_v[j], inputs[q, c], dt, d_min, slack, steps, 0)
    return ok


_timed_certified = _jit(_timed_certified)


def cheapest_kernel(values, taken):  # pragma: no cover - compiled
    """The index of the least entry below inf of ``values`` (float) not yet ``taken`` (bool, as many), ties by index,
    or -1 where none is left: taken one after another, these are the entries below inf of ``np.argsort(values,
    kind="mergesort")`` in its order (inf and NaN, which that order puts last, never come). The choice takes each
    vehicle's candidates in the order of their cost only up to the first that passes and those tied with it (and
    stops at the first that is not finite), most often one or two of a dozen or more: a pass over the costs for each,
    without a branch on them, took about 6 us less a step than sorting them all (a natural merge sort) on the bench's
    states (N = 200)."""
    best, lowest = -1, np.inf
    for x in range(values.size):
        better = values[x] < lowest and not taken[x]
        best = x if better else best
        lowest = values[x] if better else lowest
    return best


cheapest_kernel = _jit(cheapest_kernel)


def _timed_screen(vehicles, first, dst, rows, separating, position, velocity, a_max, r_p, r_v, dt, d_min, slack, steps,
                  certain, probes, parts, blocked):  # pragma: no cover - compiled
    # The choice's first stage, pair by pair (_timed_choose): certain[q] where timed_certain_kernel shows every input to
    # pass (the broad phase: neither the probe nor a test is needed), else the probe's step probes[q] and the row of
    # what the pair's tests share, parts[q] (timed_neighbour_row); blocked[v] where a pair that no input passes
    # (probes[q] < 0) leaves vehicle v no candidate: then none is tried, and its later pairs are not screened. A pair
    # with rows[q] >= 0 recovers (its answers are recovery's) and is not screened. separating as in _timed_choose:
    # (0, C) without the options, and then no candidate is needed here (_timed_rule screens before it draws them).
    parting = separating.shape[0] > 0
    scratch = np.empty((PROBE_ROWS, steps + 1))  # the probes' (timed_probe_from)
    for v in range(vehicles.size):
        i = vehicles[v]
        for q in range(first[v], first[v + 1]):
            j = dst[q]
            if rows[q] < 0:
                certain[q] = timed_certain_kernel(position[i], velocity[i], a_max[i], position[j], velocity[j],
                                                  a_max[j], r_p[j], r_v[j], dt, d_min, slack)
                if certain[q]:
                    continue
                probes[q] = timed_probe_from(position[i], velocity[i], a_max[i], position[j], velocity[j], a_max[j],
                                             r_p[j], r_v[j], dt, d_min, slack, steps, scratch)
                # blocked unless some candidate separates against it: those still pass there
                blocked[v] = probes[q] < 0 and not (parting and separating[q].any())
                if blocked[v]:
                    break
                timed_neighbour_row(position[j], velocity[j], a_max[j], r_p[j], r_v[j], a_max[i], dt, d_min, slack,
                                    steps, probes[q], parts[q])


_timed_screen = _jit(_timed_screen)


def _timed_doom(vehicles, candidates, first, dst, rows, separating, position, velocity, a_max, dt, steps, certain,
                probes, parts, blocked, doomed):  # pragma: no cover - compiled
    # The choice's rough stage (_timed_choose), on _timed_screen's answers: doomed[v, c] where timed_pass_row's rough
    # stage fails candidate c of vehicle vehicles[v] against some probed pair (rough_probe_row, vector code over the
    # vehicle's candidates); a candidate that separates from that pair's neighbour passes it all the same. A doomed
    # candidate fails its test; for the others the exact stage alone gives timed_pass_row's answer (_timed_pick).
    # Blocked vehicles are skipped (their candidates are not drawn).
    parting = separating.shape[0] > 0
    columns = doomed.shape[1]
    fails = np.zeros(columns, dtype=np.bool_)
    for v in range(vehicles.size):
        if blocked[v]:
            continue
        i = vehicles[v]
        for q in range(first[v], first[v + 1]):
            if rows[q] < 0 and not certain[q] and 0 < probes[q] <= steps and a_max[dst[q]] > 0.0 and a_max[i] > 0.0:
                rough_probe_row(position[i], velocity[i], a_max[i], candidates[v], dt, probes[q], parts[q], fails)
                for c in range(columns):
                    doomed[v, c] |= fails[c] and not (parting and separating[q, c])


_timed_doom = _jit(_timed_doom)


def _timed_pick(vehicles, candidates, cost, first, dst, rows, accepted, separating, position, velocity, a_max, r_p,
                r_v, dt, d_min, slack, steps, n, certain, probes, parts, blocked, doomed):  # pragma: no cover - compiled
    # The choice's last stage (_timed_choose), on the screen's and the rough stage's answers: for each vehicle that is
    # not blocked, its candidates in the order of their cost (ties by column), the first that passes against every
    # neighbour, then of those tied with it the one preferred_kernel prefers that passes too; -1 for the others. A
    # doomed candidate fails (_timed_doom), so its cost is not read (_timed_rule does not take it: inf); a blocked
    # vehicle's candidates are not read at all (_timed_rule does not draw them).
    choice = np.full(vehicles.size, -1, dtype=np.int64)
    parting = separating.shape[0] > 0
    taken = np.zeros(cost.shape[1], dtype=np.bool_)
    for v in range(vehicles.size):
        if blocked[v]:
            continue
        i = vehicles[v]
        failed = first[v]  # the neighbour that failed the last candidate is tried first (the answer is the same)
        chosen, best = -1, 0.0
        taken[:] = False
        while True:  # the columns by cost, ties by column, up to the first that is not finite (cheapest_kernel)
            c = cheapest_kernel(cost[v], taken)
            if c < 0 or not np.isfinite(cost[v, c]) or (chosen >= 0 and not tied_kernel(cost[v, c], best, a_max[i])):
                break
            taken[c] = True
            if chosen >= 0 and not preferred_kernel(c, chosen, i % n):
                continue
            if doomed[v, c]:  # it fails
                continue
            passed = True
            for rank in range(first[v], first[v + 1]):
                q = failed if rank == first[v] else (first[v] if rank == failed else rank)
                j = dst[q]
                if rows[q] >= 0:
                    ok = accepted[rows[q], c]
                elif (parting and separating[q, c]) or certain[q]:
                    ok = True
                elif probes[q] < 0:  # only a separating candidate passes this pair (_timed_screen)
                    ok = False
                else:
                    ok = timed_pass_row_exact(position[i], velocity[i], a_max[i], position[j], velocity[j], a_max[j],
                                              r_p[j], r_v[j], candidates[v, c], dt, d_min, slack, steps, probes[q],
                                              parts[q])
                if not ok:
                    passed, failed = False, q
                    break
            if passed:
                if chosen < 0:
                    best = cost[v, c]
                chosen = c
        choice[v] = chosen
    return choice


_timed_pick = _jit(_timed_pick)


def _timed_choose(vehicles, candidates, cost, first, dst, rows, accepted, separating, position, velocity, a_max, r_p,
                  r_v, dt, d_min, slack, steps, n):  # pragma: no cover - compiled
    # For each vehicle vehicles[v], its candidates in the order of their cost (ties by column), the first that passes
    # against every neighbour dst[first[v]:first[v + 1]], then of the candidates tied with it (tied_kernel) the one
    # preferred_kernel prefers that passes too: the tie-break of the stopping certificate's loop (docs/robust-law.md,
    # "Ties"); -1 where none passes. A pair with rows[q] >= 0 recovers: its answers are accepted[rows[q]]
    # (shield.robust.timed, "Recovery"). With the option separate (separate_moving), separating is (Q, C) bool: where
    # a candidate separates its vehicle (at rest) from the pair's neighbour it passes against it (shield.robust.timed,
    # "Separating from rest", "Separating while moving"); (0, C) without them. Points complex (the plane); in space the
    # same source runs over the D twins of the test and the probe, as _timed_choose_d (_over_kernels, below).
    # Three stages: _timed_screen (the broad phase, the probes, the blocked vehicles), _timed_doom (the rough stage of
    # every candidate's tests), then _timed_pick (the candidates' exact tests, in the order of their cost);
    # _timed_rule calls them apart, to draw no candidates for a blocked vehicle and to cost no doomed candidate.
    certain = np.zeros(dst.size, dtype=np.bool_)
    probes = np.zeros(dst.size, dtype=np.int64)
    parts = np.empty((dst.size, NEIGHBOUR_PARTS))  # what the tests of a pair share (timed_neighbour_row)
    blocked = np.zeros(vehicles.size, dtype=np.bool_)
    doomed = np.zeros((vehicles.size, cost.shape[1]), dtype=np.bool_)
    _timed_screen(vehicles, first, dst, rows, separating, position, velocity, a_max, r_p, r_v, dt, d_min, slack, steps,
                  certain, probes, parts, blocked)
    _timed_doom(vehicles, candidates, first, dst, rows, separating, position, velocity, a_max, dt, steps, certain,
                probes, parts, blocked, doomed)
    return _timed_pick(vehicles, candidates, cost, first, dst, rows, accepted, separating, position, velocity, a_max,
                       r_p, r_v, dt, d_min, slack, steps, n, certain, probes, parts, blocked, doomed)


_timed_choose = _jit(_timed_choose)


def _timed_front(position, velocity, steer, a_max, free, n, d_min, dt, slack, recover_speed, creep_speed,
                 max_steps, separate, separate_moving):  # pragma: no cover - compiled
    # shield.robust.timed.timed_law up to the choice, planar, exact states, no ground (timed_front's docstring): the
    # same primitives in the same order, so the same bits. free: (M,) bool, the non-cooperative vehicles, or (0,).
    # separate: the option (a vehicle exactly at rest also passes where separates_kernel says it separates);
    # separate_moving: any vehicle passes where cone_separates_kernel does from a position d_min plus the slack from the
    # neighbour's whole stopping segment (shield.robust.timed, "Separating while moving").
    m = position.size
    speed = np.empty(m)
    reaches = np.empty(m)
    for i in range(m):
        speed[i] = modulus_kernel(velocity[i])
        a = a_max[i]
        # shield.robust.timed.reach, sum for sum
        stopping = stopping_length_kernel(speed[i] + a * dt, a, dt)
        reaches[i] = (speed[i] * dt + a * (0.5 * dt * dt) + stopping + tube_kernel(np.inf, speed[i], a, dt, 0.0, 0.0)
                      + a * (dt * dt / 8.0) + 1e-6)
    if free.size:  # a non-cooperative vehicle's reach is its ray's (shield.robust.timed.timed_law)
        ray = ray_length(position, reaches, d_min)
        for i in range(m):
            if free[i]:
                reaches[i] = ray
    batch = np.arange(m) // n if m > n else np.zeros(0, dtype=np.int64)
    k, l = _candidate_pairs(position, reaches, batch, d_min)
    src = np.concatenate((k, l))
    dst = np.concatenate((l, k))
    authority = a_max
    if free.size:  # a non-cooperative vehicle decides nothing, and against it the others take a_j = 0 (it coasts)
        keep = np.zeros(src.size, dtype=np.bool_)
        for q in range(src.size):
            keep[q] = not free[src[q]]
        deciding = np.nonzero(keep)[0]
        src, dst = src[deciding], dst[deciding]
        authority = np.where(free, 0.0, a_max)
    pairs = src.size
    recovering = np.zeros(pairs, dtype=np.bool_)
    threats = np.zeros(m, dtype=np.int64)
    active = np.zeros(m, dtype=np.bool_)
    if pairs == 0:
        return src, dst, recovering, 1, threats, active
    # shield.robust.timed.recovering_pairs (exact states)
    threshold = d_min + slack
    for q in range(pairs):
        i, j = src[q], dst[q]
        away = position[i] - position[j]
        # The squared distance rules out all but a band of relative width 1e-12 around the threshold (its rounding is
        # below 1e-15, as in sweep_pairs_kernel), so the modulus (a hypot) is taken only there, with the same outcome.
        if away.real * away.real + away.imag * away.imag > threshold * threshold * (1.0 + 1e-12):
            continue
        gap = modulus_kernel(away)
        if gap < threshold:
            recovering[q] = True
            if gap >= d_min:  # may still hold T: a pair whose vehicles close on each other does not recover
                u = unit_kernel(away, 0.0)
                recovering[q] = not (along_kernel(velocity[i], u) < -slack or along_kernel(velocity[j], u) > slack)
    # shield.robust.timed.braking_steps
    most = -np.inf
    for q in range(pairs):
        i = src[q]
        most = max(most, np.ceil((speed[i] + a_max[i] * dt) / (a_max[i] * dt)))
    steps = int(min(most + 2, max_steps))
    separating = separate or separate_moving
    stop_end = np.empty(m if separating else 0, dtype=np.complex128)  # the far ends of the stopping segments
    if separating:
        for i in range(m):
            stop_end[i] = segment_end_kernel(position[i], velocity[i], stopping_length_kernel(speed[i], a_max[i], dt))
    # timed_pass_kernel's parts of each vehicle in a pair, once: under its own input (timed_input_kernel) and as a
    # neighbour (timed_neighbour_kernel). Then every pair's first checks (timed_first_checks_kernel), and the rest of
    # the test only where those do not tell. Without a branch in the first two loops: which vehicles are in pairs, and
    # how a pair's first checks end, follow no pattern (on the bench's states, N = 200, this took 4 to 6 us less than
    # drawing the parts lazily and taking the checks one by one in timed_pass_from).
    i_start, i_line, j_start, j_line = (np.empty(m, dtype=np.complex128), np.empty(m, dtype=np.complex128),
                                        np.empty(m, dtype=np.complex128), np.empty(m, dtype=np.complex128))
    i_size, i_speed, i_stop, j_speed, j_stop, j_tube = (np.empty(m), np.empty(m), np.empty(m), np.empty(m), np.empty(m),
                                                        np.empty(m))
    paired = np.zeros(m, dtype=np.bool_)  # src and dst hold the same vehicles but for non-cooperative ones (dst only)
    for q in range(pairs):
        paired[src[q]] = True
        paired[dst[q]] = True
    listed = np.empty(m, dtype=np.int64)
    count = 0
    for i in range(m):
        listed[count] = i
        count += paired[i]
    for c in range(count):
        i = listed[c]
        i_start[i], i_size[i], i_speed[i], i_line[i], i_stop[i] = timed_input_kernel(position[i], velocity[i], a_max[i],
                                                                                     steer[i], dt)
        j_start[i], j_speed[i], j_line[i], j_stop[i], j_tube[i] = timed_neighbour_from(
            position[i], velocity[i], speed[i], authority[i], 0.0, 0.0, dt)
    early = np.empty(pairs, dtype=np.int64)
    for q in range(pairs):
        i, j = src[q], dst[q]
        early[q] = timed_first_checks_kernel(position[i], a_max[i], position[j], authority[j], 0.0, 0.0, dt, d_min,
                                             slack, i_start[i], i_size[i], i_line[i], i_stop[i], j_start[j], j_line[j],
                                             j_stop[j], j_tube[j])
    for q in range(pairs):
        i, j = src[q], dst[q]
        if recovering[q]:
            ok = recovers_kernel(position[i] - position[j], velocity[i], a_max[i], steer[i], i < j, dt, recover_speed,
                                 slack)
        else:
            if early[q] < FIRST_UNSURE:
                ok = early[q] != FIRST_FAILS
            elif early[q] == FIRST_UNSURE:
                ok = timed_pass_tail(position[i], a_max[i], position[j], velocity[j], authority[j], 0.0, 0.0, dt, d_min,
                                     slack, steps, i_start[i], i_speed[i], i_line[i], i_stop[i], j_start[j],
                                     j_speed[j], j_line[j], j_stop[j], j_tube[j])
            else:
                ok = timed_pass_from(position[i], a_max[i], position[j], velocity[j], authority[j], 0.0, 0.0, dt,
                                     d_min, slack, steps, 0, i_start[i], i_size[i], i_speed[i], i_line[i], i_stop[i],
                                     j_start[j], j_speed[j], j_line[j], j_stop[j], j_tube[j])
            if separate_moving and not ok:
                ok = (scalar_segment_distance(position[i], position[i], position[j], stop_end[j]) >= d_min + 0.0 + slack
                      and cone_separates_kernel(position[i], velocity[i], steer[i], dt, position[j], stop_end[j], 0.0,
                                                slack))
            elif separate and not ok and velocity[i] == 0.0:
                ok = separates_kernel(position[i], steer[i], position[j], stop_end[j], 0.0, slack)
        if not ok:
            threats[i] += 1
    for i in range(m):
        active[i] = threats[i] > 0
    if creep_speed > 0:
        # The creep rule on the stopping certificate's avoid sets (shield.robust.timed.timed_law). It can only add a
        # vehicle slower than creep_speed that does not choose already, so only those vehicles' pairs are tested, and
        # each corridor is drawn the first time one of them needs it (the same sums: the same answers).
        rho = np.empty(m)
        end = np.empty(m, dtype=np.complex128)
        drawn = np.zeros(m, dtype=np.bool_)
        for q in range(pairs):
            i, j = src[q], dst[q]
            if active[i] or not speed[i] < creep_speed:
                continue
            for o in (i, j):
                if not drawn[o]:
                    drawn[o] = True
                    rho[o] = rho_kernel(speed[o], a_max[o], dt)
                    end[o] = segment_end_kernel(position[o], velocity[o], corridor_length_kernel(speed[o], a_max[o], dt))
            if scalar_segment_distance(position[i], end[i], position[j], end[j]) < d_min + rho[i] + rho[j]:
                active[i] = True
    return src, dst, recovering, steps, threats, active


_timed_front = _jit(_timed_front)


def timed_front(position, velocity, steer, a_max, n: int, *, d_min: float, dt: float, slack: float,
                recover_speed: float, creep_speed: float, max_steps: int, free=None, separate: bool = False,
                separate_moving: bool = False):
    """:func:`shield.robust.timed.timed_law` up to the choice, as one compiled call, for planar exact states without a
    ground (``engine="compiled"``): bit for bit what its numpy steps give there.

    Args:
        position, velocity, steer: ``(M,)`` complex, m, m/s, m/s^2; a_max: ``(M,)`` m/s^2; n: vehicles per row.
        d_min: m; dt: s; slack: m; recover_speed, creep_speed: m/s; max_steps: the most braking steps measured
            (:data:`shield.robust.timed.MAX_BRAKING_STEPS`).
        free: None, or the non-cooperative vehicles ``(M,)`` bool (:mod:`shield.robust.timed`, "Non-cooperative
            vehicles"): their reach is their ray's, they decide nothing, and the others certify against them with
            ``a_j = 0``.
        separate, separate_moving: the options of those names (:mod:`shield.robust.timed`, "Separating from rest",
            "Separating while moving").

    Returns:
        ``(src, dst, recovering, steps, threats, active)``: the directed pairs ``(Q,)`` int64 (those of deciding
        vehicles), which recover ``(Q,)``
        bool, the braking steps to measure, the neighbours against which each vehicle's ``steer`` fails ``(M,)``
        int64, and the vehicles that choose ``(M,)`` bool (before the creep rule's pairs, after its own).
    """
    return _timed_front(np.ascontiguousarray(position, dtype=np.complex128),
                        np.ascontiguousarray(velocity, dtype=np.complex128),
                        np.ascontiguousarray(steer, dtype=np.complex128), _flat(a_max, float),
                        _flat(free, np.bool_), int(n), float(d_min), float(dt), float(slack), float(recover_speed),
                        float(creep_speed), int(max_steps), bool(separate), bool(separate_moving))


def _timed_rule(position, velocity, steer, a_max, v_max, free, n, d_min, dt, slack, recover_speed, creep_speed,
                max_steps, separate, separate_moving, rotation, fan, keep_moving):  # pragma: no cover - compiled
    # shield.robust.timed.timed_law whole, planar, exact states, no ground (timed_rule's docstring): _timed_front, then
    # the choice's steps as timed_law takes them in numpy (right_of_way_heading, rescue_column, candidate_table, the
    # recovery and separation tables, timed_choice), vehicle by vehicle with the same scalar primitives in the same
    # order, then _timed_choose's two stages (without the separating options the screen first, so that a blocked
    # vehicle draws no candidates). v_max: (M,) m/s, -1 for none (limited_kernel).
    m = position.size
    result = steer.copy()
    src, dst, recovering, steps, threats, active = _timed_front(
        position, velocity, steer, a_max, free, n, d_min, dt, slack, recover_speed, creep_speed, max_steps, separate,
        separate_moving)
    vehicles = np.nonzero(active)[0]
    if src.size == 0 or vehicles.size == 0:
        return result, np.zeros(m, dtype=np.bool_), threats
    size = vehicles.size
    slot = np.full(m, -1, dtype=np.int64)
    for v in range(size):
        slot[vehicles[v]] = v
    # The choosing vehicles' pairs by vehicle, each vehicle's in pair order (timed_choice's stable sort by owner):
    # vehicle v's are mine[first[v]:first[v + 1]], indices into src.
    first = np.zeros(size + 1, dtype=np.int64)
    for q in range(src.size):
        if active[src[q]]:
            first[slot[src[q]] + 1] += 1
    for v in range(size):
        first[v + 1] += first[v]
    fill = first[:-1].copy()
    mine = np.empty(first[size], dtype=np.int64)
    rescue = False  # some pair of a choosing vehicle recovers: the table has the rescue column
    for q in range(src.size):
        if active[src[q]]:
            v = slot[src[q]]
            mine[fill[v]] = q
            fill[v] += 1
            rescue |= recovering[q]
    # The pairs as timed_choice hands them to _timed_choose: their neighbours and recovery's rows (the recovering
    # pairs' rows of `accepted`, -1 for the others).
    pairs = mine.size
    others = np.empty(pairs, dtype=np.int64)
    rows = np.full(pairs, -1, dtype=np.int64)
    recovered = 0
    for p in range(pairs):
        others[p] = dst[mine[p]]
        if recovering[mine[p]]:
            rows[p] = recovered
            recovered += 1
    authority = a_max.copy()  # a non-cooperative neighbour is certified against with no authority (it coasts)
    for i in range(free.size):
        if free[i]:
            authority[i] = 0.0
    exact = np.zeros(m)
    # _timed_choose in its two stages. Without separate and separate_moving the screen needs no candidate, so it runs
    # first, and a blocked vehicle (it brakes: a pair that no input passes) gets no candidate table; with them it
    # needs the separation table, drawn from the candidates, so it runs after the tables (every vehicle's).
    separating = separate or separate_moving
    certain = np.zeros(pairs, dtype=np.bool_)
    probes = np.zeros(pairs, dtype=np.int64)
    parts = np.empty((pairs, NEIGHBOUR_PARTS))
    blocked = np.zeros(size, dtype=np.bool_)
    parted = np.zeros((pairs if separating else 0, fan.size + 5 if rescue else fan.size + 4), dtype=np.bool_)
    if not separating:
        _timed_screen(vehicles, first, others, rows, parted, position, velocity, authority, exact, exact, dt, d_min,
                      slack, steps, certain, probes, parts, blocked)
    # shield.robust.primitives.candidate_table (with rescue_column's column where a pair recovers), each input as
    # limited_kernel lets the vehicle fly it; the heading of right_of_way_heading.
    fans = fan.size
    coast = 2 + fans  # the coasting column; braking follows it, then the rescue column
    columns = fans + 5 if rescue else fans + 4
    candidates = np.empty((size, columns), dtype=np.complex128)
    cost = np.empty((size, columns))
    brake = np.empty(size, dtype=np.complex128)
    aims = np.empty(size, dtype=np.complex128)
    rescuings = np.zeros(size, dtype=np.bool_)
    for v in range(size):
        i = vehicles[v]
        a = a_max[i]
        base = steer[i]
        brake[v] = brake_kernel(velocity[i], a, dt)
        if blocked[v]:  # it brakes: its candidates are never read (_timed_pick)
            continue
        heading = _aim_heading(i, base, a, velocity, position, dst, mine, first[v], first[v + 1])
        rescuing, push = _escape_push(i, position, dst, mine, recovering, first[v], first[v + 1])
        aims[v] = base if rescuing else scaled_kernel(a, heading, rotation)  # a recovering vehicle: least change
        rescuings[v] = rescuing
        _candidate_inputs(base, a, velocity[i], v_max[i], heading, aims[v], fan, brake[v], rescuing, push, columns, dt,
                          candidates[v])
    # Recovery's answers and, with separate or separate_moving, the separation table.
    accepted = np.empty((recovered, columns), dtype=np.bool_)
    stop_end = np.empty(m if separating else 0, dtype=np.complex128)
    if separating:
        for i in range(m):
            stop_end[i] = segment_end_kernel(position[i], velocity[i],
                                             stopping_length_kernel(modulus_kernel(velocity[i]), a_max[i], dt))
    for p in range(pairs):
        i, j = src[mine[p]], others[p]
        v = slot[i]
        if blocked[v]:
            continue
        if rows[p] >= 0:
            for c in range(columns):
                accepted[rows[p], c] = recovers_kernel(position[i] - position[j], velocity[i], a_max[i],
                                                       candidates[v, c], i < j, dt, recover_speed, slack)
        if separate_moving:
            clear = scalar_segment_distance(position[i], position[i], position[j], stop_end[j]) >= d_min + 0.0 + slack
            for c in range(columns):
                parted[p, c] = clear and cone_separates_kernel(position[i], velocity[i], candidates[v, c], dt,
                                                               position[j], stop_end[j], 0.0, slack)
        elif separate and velocity[i] == 0.0:
            for c in range(columns):
                parted[p, c] = separates_kernel(position[i], candidates[v, c], position[j], stop_end[j], 0.0, slack)
    if separating:
        _timed_screen(vehicles, first, others, rows, parted, position, velocity, authority, exact, exact, dt, d_min,
                      slack, steps, certain, probes, parts, blocked)
    doomed = np.zeros((size, columns), dtype=np.bool_)
    _timed_doom(vehicles, candidates, first, others, rows, parted, position, velocity, authority, dt, steps, certain,
                probes, parts, blocked, doomed)
    # The costs (candidate_table's, with keep_moving's surcharge), of the candidates that are not doomed only: a doomed
    # one fails, so where it stands in the order does not change the choice (inf: last, never taken; _timed_pick).
    for v in range(size):
        if blocked[v]:
            continue
        a = a_max[vehicles[v]]
        for c in range(columns):
            cost[v, c] = np.inf if doomed[v, c] else cost_kernel(candidates[v, c], aims[v])
        if keep_moving:
            cost[v, coast] += 2.0 * a
            cost[v, coast + 1] += 2.0 * a
            if rescue and not rescuings[v]:
                cost[v, coast + 2] += 2.0 * a  # the repeated braking column
    choice = _timed_pick(vehicles, candidates, cost, first, others, rows, accepted, parted, position, velocity,
                         authority, exact, exact, dt, d_min, slack, steps, n, certain, probes, parts, blocked, doomed)
    for v in range(size):
        result[vehicles[v]] = candidates[v, choice[v]] if choice[v] >= 0 else brake[v]
    changed = np.empty(m, dtype=np.bool_)
    for i in range(m):
        changed[i] = result[i] != steer[i]
    return result, changed, threats


_timed_rule = _jit(_timed_rule)


def timed_rule(position, velocity, steer, a_max, v_max, n: int, *, d_min: float, dt: float, slack: float,
               recover_speed: float, creep_speed: float, max_steps: int, turn: float, fan: np.ndarray,
               keep_moving: bool, free=None, separate: bool = False, separate_moving: bool = False):
    """:func:`shield.robust.timed.timed_law` whole, as one compiled call, for planar exact states without a ground
    (``engine="compiled"``): :func:`timed_front`, then the heading, the candidate table, the recovery and separation
    tables and the choice of :func:`timed_choice`, vehicle by vehicle with the same scalar primitives in the same
    order, so bit for bit what the numpy steps of ``timed_law`` give there.

    Args:
        position, velocity, steer: ``(M,)`` complex, m, m/s, m/s^2; a_max: ``(M,)`` m/s^2.
        v_max: None, a scalar or ``(M,)`` m/s: the speed limit the candidates are flown under.
        n, d_min, dt, slack, recover_speed, creep_speed, max_steps, free, separate, separate_moving: as in
            :func:`timed_front`.
        turn: rad, the right-of-way turn; fan: ``(F,)`` complex (:data:`shield.robust.options.FAN`); keep_moving: as
            in the robust law.

    Returns:
        ``(result, changed, threats)``: the applied inputs ``(M,)`` complex, where they differ from ``steer`` ``(M,)``
        bool, and the neighbours against which ``steer`` fails ``(M,)`` int64.
    """
    m = np.shape(position)[0]
    return _timed_rule(np.ascontiguousarray(position, dtype=np.complex128),
                       np.ascontiguousarray(velocity, dtype=np.complex128),
                       np.ascontiguousarray(steer, dtype=np.complex128), _flat(a_max, float), speed_limits(v_max, (m,)),
                       _flat(free, np.bool_), int(n), float(d_min), float(dt), float(slack), float(recover_speed),
                       float(creep_speed), int(max_steps), bool(separate), bool(separate_moving), turn_factor(turn),
                       np.ascontiguousarray(fan, dtype=np.complex128), bool(keep_moving))


def timed_certified(src, dst, inputs, position, velocity, a_max, dt: float, d_min: float, slack: float,
                    steps: int, r_p=None, r_v=None) -> np.ndarray:
    """:func:`shield.robust.timed.timed_certified`, compiled: the same ``(Q, C)`` result, bit for bit (one scalar
    primitive). Points complex ``(M,)`` (inputs ``(Q, C)``) or real ``(M, D)`` (inputs ``(Q, C, D)``)."""
    loop = _timed_certified if np.iscomplexobj(position) else _timed_certified_d
    return loop(np.ascontiguousarray(src, dtype=np.int64), np.ascontiguousarray(dst, dtype=np.int64),
                _as_points(inputs), _as_points(position), _as_points(velocity), _flat(a_max, float),
                *_radii(r_p, r_v, position.shape[0]), float(dt), float(d_min), float(slack), int(steps))


def _as_points(values: np.ndarray) -> np.ndarray:
    """Points as the timed loops take them: contiguous complex (the plane) or contiguous float (space)."""
    return np.ascontiguousarray(values, dtype=np.complex128 if np.iscomplexobj(values) else float)


def _radii(r_p, r_v, m: int) -> tuple[np.ndarray, np.ndarray]:
    """The believed states' radii ``(M,)`` (m, m/s) as the loops take them: zeros for exact states (None)."""
    if r_p is None:
        return np.zeros(m), np.zeros(m)
    return np.ascontiguousarray(r_p, dtype=float), np.ascontiguousarray(r_v, dtype=float)


def timed_choice(vehicles, candidates, cost, owner, dst, position, velocity, a_max, dt: float, d_min: float,
                 slack: float, steps: int, r_p=None, r_v=None, rows=None, accepted=None, *, n: int,
                 separating=None) -> np.ndarray:
    """``(V,)`` the column of each vehicle's candidate that passes :func:`shield.robust.timed.timed_certified` against
    all its neighbours and that the law's tie-break picks among the cheapest, -1 where none passes; what
    :func:`shield.robust.primitives.tie_break` over the certified candidates of ``cost`` gives, compiled, each
    candidate tried in the order of its cost and each test stopping at its first failure.

    Args:
        vehicles: ``(V,)`` flat indices; candidates, cost: ``(V, C)`` complex m/s^2 (in space ``(V, C, D)`` real) and
            float (inf: never taken).
        owner, dst: ``(Q,)`` each directed pair's row in ``vehicles`` and its neighbour's flat index.
        r_p, r_v: as in :func:`shield.robust.timed.timed_certified`.
        rows, accepted: the recovering pairs ``(R,)`` (indices into the ``Q`` pairs) and whether each of their
            owner's candidates passes recovery ``(R, C)`` bool (:func:`shield.robust.primitives.recovery_accepts`); those
            pairs take that answer instead of the certificate's. None: no pair recovers.
        n: vehicles per batch row (a vehicle's index in its row, ``vehicles % n``, breaks ties).
        separating: None, or with the option ``separate`` (``separate_moving``) ``(Q, C)`` bool: where the owner's
            candidate separates it (at rest) from the pair's neighbour; there it passes against that neighbour
            (:mod:`shield.robust.timed`, "Separating from rest", "Separating while moving"); recovery's answers take
            precedence.
    """
    order = np.argsort(owner, kind="stable")
    first = np.searchsorted(owner[order], np.arange(vehicles.size + 1))
    row_of = np.full(owner.size, -1, dtype=np.int64)
    if rows is not None:
        row_of[rows] = np.arange(rows.size)
        accepted = np.ascontiguousarray(accepted, dtype=np.bool_)
    else:
        accepted = np.zeros((0, candidates.shape[1]), dtype=np.bool_)
    parted = (np.zeros((0, candidates.shape[1]), dtype=np.bool_) if separating is None
              else np.ascontiguousarray(separating[order], dtype=np.bool_))
    loop = _timed_choose if np.iscomplexobj(position) else _timed_choose_d
    return loop(np.ascontiguousarray(vehicles, dtype=np.int64), _as_points(candidates),
                np.ascontiguousarray(cost, dtype=float), first.astype(np.int64),
                np.ascontiguousarray(dst[order], dtype=np.int64), row_of[order], accepted, parted, _as_points(position),
                _as_points(velocity), _flat(a_max, float), *_radii(r_p, r_v, position.shape[0]),
                float(dt), float(d_min), float(slack), int(steps), int(n))


# ---------------------------------------------------------------- the loops' dimension-free steps
#
# _law (the plane: complex scalars) and _law_d (D dimensions: rows of real (M, D) arrays) take the same steps in the
# same order. Each step that does not depend on how a point is stored is written once here and called by both loops,
# calling the loop's own small functions through dispatchers that pick the plane's or space's by the points' type
# (_by_points; numba picks at compile time, plain Python under NUMBA_DISABLE_JIT=1 at each call): the planar loop
# performs the operations it did before, in their order, so its bits (the dim-2 golden digests) are unchanged. What
# stays separate, and why, is listed in _law_d ("Kept separate"): the vector arithmetic (one small function per loop
# below, and each loop's candidate table) and the loops' innermost code (the test of one input, the choice).


def _motion(position, velocity, a_max, rho_speed, dt, corridor_end, coast_end):  # pragma: no cover - compiled
    # Each vehicle's speed, corridor length and rho, and (into corridor_end, coast_end) its corridor's and coasting's ends.
    m = velocity.shape[0]
    speed = np.empty(m)
    length = np.empty(m)
    rho = np.empty(m)
    for i in range(m):
        speed[i] = _modulus(velocity[i])
        length[i] = corridor_length_kernel(speed[i], a_max[i], dt)
        rho[i] = rho_kernel(speed[i] if rho_speed.size == 0 else rho_speed[i], a_max[i], dt)
        _ends(i, position, velocity, length[i], dt, corridor_end, coast_end)
    return speed, length, rho


def _reach_pairs(position, reach, blur, owners, n, d_min, work):  # pragma: no cover - compiled
    # The candidate pairs (k, l) within reach (`reach` = length + rho): over all rows by the sweep; with receiver
    # rows, each row's own vehicle with every other of its row.
    m = reach.size
    if owners.size == 0:
        batch = np.arange(m) // n if m > n else np.zeros(0, dtype=np.int64)
        return _search(position, reach, batch, d_min)
    pair_reach = reach + blur if blur.size > 0 else reach
    k_all = np.empty(owners.size * (n - 1), dtype=np.int64)
    l_all = np.empty(owners.size * (n - 1), dtype=np.int64)
    found = 0
    for r in range(owners.size):
        o = owners[r]
        for j in range(o - o % n, o - o % n + n):
            if j != o and _apart(position, j, o, work) < d_min + pair_reach[j] + pair_reach[o]:
                k_all[found], l_all[found] = o, j
                found += 1
    return k_all[:found], l_all[:found]


def _threat_pairs(k_all, l_all, position, corridor_end, rho, blur, d_min):  # pragma: no cover - compiled
    # Threat pairs: corridors closer than d_min + rho_k + rho_l (+ blur_k + blur_l).
    blurred = blur.size > 0
    tk = np.empty(k_all.size, dtype=np.int64)
    tl = np.empty(k_all.size, dtype=np.int64)
    gap = np.empty(k_all.size)
    count = 0
    for p in range(k_all.size):
        i, j = k_all[p], l_all[p]
        g = _distance(position[i], corridor_end[i], position[j], corridor_end[j])
        if g < d_min + rho[i] + rho[j] + (blur[i] + blur[j] if blurred else 0.0):
            tk[count], tl[count], gap[count] = i, j, g
            count += 1
    return tk[:count], tl[:count], gap[:count]


def _directed_pairs(tk, tl, position, coast_end, corridor_end, a_max, rho, blur, d_min, slack, dt):  # pragma: no cover
    # Directed pairs (both ways round): src[p] acts, dst[p] is its threat; the coasting chord's gap and its end's to
    # the threat's corridor, and the clearances the certificate asks of them.
    pairs = 2 * tk.size
    src = np.concatenate((tk, tl))
    dst = np.concatenate((tl, tk))
    coast_gap = np.empty(pairs)
    coast_end_gap = np.empty(pairs)
    during = np.empty(pairs)
    after = np.empty(pairs)
    reach = np.empty(pairs)
    threshold = d_min + slack  # shield.robust.stopping.certified_gap
    for p in range(pairs):
        i, j = src[p], dst[p]
        coast_gap[p] = _distance(position[i], coast_end[i], position[j], corridor_end[j])
        coast_end_gap[p] = _distance(coast_end[i], coast_end[i], position[j], corridor_end[j])
        during[p] = during_kernel(threshold, a_max[j], a_max[i], dt)
        after[p] = threshold + rho[j]
        if blur.size > 0:  # how far j's true corridor can lie from the believed one
            during[p] += blur[j]
            after[p] += blur[j]
        reach[p] = a_max[i] * (0.5 * dt * dt)
    return src, dst, coast_gap, coast_end_gap, during, after, reach


def _recovering(tk, tl, gap, position, velocity, speed, a_max, blur, d_min, slack, dt, work):  # pragma: no cover
    # Pairs below the certificate's threshold recover (docs/robust-law.md, "Recovery"; shield.robust.stopping's
    # certified_gap).
    count = tk.size
    recovering = np.zeros(2 * count, dtype=np.bool_)
    threshold = d_min + slack
    for p in range(count):
        if gap[p] < threshold:
            i, j = tk[p], tl[p]
            # With uncertain states only a pair below the threshold for every state its sets allow recovers.
            spread = blur[i] + blur[j] if blur.size > 0 else 0.0
            gap_stop = _stop_gap(i, j, position, velocity, speed, a_max, dt, work) + spread
            if gap_stop >= threshold:
                continue
            if gap_stop >= d_min:  # may still be in S: recover only if exact and neither vehicle closes
                if spread > 0.0:
                    continue
                if _closing(i, j, position, velocity, slack, work):
                    continue
            recovering[p] = recovering[p + count] = True
    return recovering


def _by_vehicle(src, m):  # pragma: no cover - compiled
    # Each vehicle's directed pairs, in pair order (a stable counting sort by src): vehicle i's are
    # mine[first[i]:first[i + 1]], and their number is its threats.
    first = np.zeros(m + 1, dtype=np.int64)
    for p in range(src.size):
        first[src[p] + 1] += 1
    threats = first[1:].copy()
    for i in range(m):
        first[i + 1] += first[i]
    fill = first[:-1].copy()
    mine = np.empty(src.size, dtype=np.int64)
    for p in range(src.size):
        mine[fill[src[p]]] = p
        fill[src[p]] += 1
    return first, mine, threats


def _blocked(i, first, mine, recovering, coast_gap, coast_end_gap, reach, during, after):  # pragma: no cover
    # (blocked, rescuing) for vehicle i: a pair whose coasting chord, or that chord's end, fails by more than any
    # input can move it rules out every input (brake without trying candidates); a recovering pair rescues.
    blocked = False
    rescuing = False
    for q in range(first[i], first[i + 1]):
        p = mine[q]
        if recovering[p]:
            rescuing = True
        elif coast_gap[p] + reach[p] < during[p] or coast_end_gap[p] + reach[p] < after[p]:
            blocked = True
    return blocked, rescuing


def _ranked(cost, columns, skip, coast, keep_moving, a, order):  # pragma: no cover - compiled
    # order[:used]: the candidates of columns 0 .. columns - 1 but `skip` (-1: none; an escape column not filled) by
    # cost, ties by column (a stable insertion sort), after keep_moving's surcharge on coasting and braking (columns
    # coast, coast + 1: any certified moving candidate beats them). Returns used.
    if keep_moving:
        cost[coast] += 2.0 * a
        cost[coast + 1] += 2.0 * a
    used = 0
    for column in range(columns):
        if column == skip:
            continue
        c = used
        while c > 0 and cost[order[c - 1]] > cost[column]:
            order[c] = order[c - 1]
            c -= 1
        order[c] = column
        used += 1
    return used


for _name in ("_motion", "_reach_pairs", "_threat_pairs", "_directed_pairs", "_recovering", "_by_vehicle", "_blocked",
              "_ranked"):
    globals()[_name] = _jit(globals()[_name])


# The plane's own steps: complex scalars, the planar kernels above (compiled where _by_points calls them, inlined).


def _ends_plane(i, position, velocity, length, dt, corridor_end, coast_end):  # pragma: no cover - compiled
    corridor_end[i] = segment_end_kernel(position[i], velocity[i], length)
    coast_end[i] = coast_end_kernel(position[i], velocity[i], dt)


def _apart_plane(position, j, o, work):  # pragma: no cover - compiled
    return modulus_kernel(position[j] - position[o])


def _stop_gap_plane(i, j, position, velocity, speed, a_max, dt, work):  # pragma: no cover - compiled
    stop_i = segment_end_kernel(position[i], velocity[i], stopping_length_kernel(speed[i], a_max[i], dt))
    stop_j = segment_end_kernel(position[j], velocity[j], stopping_length_kernel(speed[j], a_max[j], dt))
    return scalar_segment_distance(position[i], stop_i, position[j], stop_j)


def _closing_plane(i, j, position, velocity, slack, work):  # pragma: no cover - compiled
    u = unit_kernel(position[i] - position[j], 0.0)
    return along_kernel(velocity[i], u) < -slack or along_kernel(velocity[j], u) > slack


def _aim_heading(i, base, a, velocity, position, dst, mine, lo, hi):  # pragma: no cover - compiled
    # Vehicle i's right-of-way heading (shield.robust.primitives.right_of_way_heading), planar: its input `base`
    # (none below 1e-6 a), else its velocity (at rest below 1e-9 m/s), else away from its neighbours
    # dst[mine[lo:hi]] (in pair order), else +x. Both certificates' planar loops (_law, _timed_rule).
    heading = unit_kernel(base, 1e-6 * a)
    if modulus_kernel(base) <= 1e-6 * a:
        if modulus_kernel(velocity[i]) <= 1e-9:
            push = 0j
            for q in range(lo, hi):
                push += push_kernel(position[i] - position[dst[mine[q]]])
            heading = complex(1.0, 0.0) if modulus_kernel(push) <= 1e-12 else unit_kernel(push, 1e-12)
        else:
            heading = unit_kernel(velocity[i], 1e-9)
    return heading


def _escape_push(i, position, dst, mine, recovering, lo, hi):  # pragma: no cover - compiled
    # (rescuing, push): whether some pair mine[lo:hi] of vehicle i recovers, and the sum of push_kernel away from those
    # neighbours, in pair order (shield.robust.primitives.rescue_column, planar).
    rescuing = False
    push = 0j
    for q in range(lo, hi):
        if recovering[mine[q]]:
            rescuing = True
            push += push_kernel(position[i] - position[dst[mine[q]]])
    return rescuing, push


def _candidate_row(base, a, velocity, v_max, heading, aim, fan, brake, rescuing, push, width, dt, candidates,
                   cost):  # pragma: no cover - compiled
    # shield.robust.primitives.candidate_table for one vehicle, planar, into candidates[:width] and cost[:width]:
    # the aim, the fan on the heading, half the input, coasting, braking and, where width is fan.size + 5, the rescue
    # column (the full-authority escape along `push` where the vehicle is `rescuing` and push is not 0, else
    # braking); each input as limited_kernel lets the vehicle fly it (v_max < 0: no limit), each cost |input - aim|
    # (keep_moving's surcharge is the caller's). Both certificates' planar loops (_law, _timed_rule).
    _candidate_inputs(base, a, velocity, v_max, heading, aim, fan, brake, rescuing, push, width, dt, candidates)
    for c in range(width):
        cost[c] = cost_kernel(candidates[c], aim)


def _candidate_inputs(base, a, velocity, v_max, heading, aim, fan, brake, rescuing, push, width, dt,
                      candidates):  # pragma: no cover - compiled
    # _candidate_row's inputs without their costs (the timed rule costs only the candidates its rough stage leaves).
    fans = fan.size
    candidates[0] = aim
    for c in range(fans):
        candidates[1 + c] = scaled_kernel(a, heading, fan[c])
    candidates[1 + fans] = scaled_kernel(0.5, base, 1.0 + 0j)
    candidates[2 + fans] = 0j
    candidates[3 + fans] = brake
    if width > fans + 4:
        escapes = rescuing and not modulus_kernel(push) <= 1e-300
        candidates[4 + fans] = scaled_kernel(a, unit_kernel(push, 1e-300), 1.0 + 0j) if escapes else brake
    for c in range(width):
        candidates[c] = limited_kernel(velocity, candidates[c], v_max, a, dt)


for _name in ("_aim_heading", "_escape_push", "_candidate_inputs", "_candidate_row"):
    globals()[_name] = _jit(globals()[_name])


def _law(position, velocity, steer, a_max, v_max, n, d_min, dt, rotation, keep_moving, creep_speed,
         recover_speed, fan, slack, owners, blur, rho_speed, separate, separate_moving, free):  # pragma: no cover
    # owners, blur, rho_speed: empty arrays for exact states; else shield.robust.law.run_law's
    # receiver rows (only each row's own vehicle decides, against its believed neighbours).
    # separate, separate_moving: the options (separates_kernel at rest, cone_separates_kernel for every vehicle).
    # free: the non-cooperative mask (empty: none): their corridors are their rays (ray_end_kernel), rho 0, their
    # in-step clearance without a_j dt^2 / 2, and their output is their nominal.
    # Every number below comes from the primitives above, as in shield.robust.stopping; the steps are the
    # dimension-free ones above with the plane's kernels.
    m = position.size
    result = steer.copy()
    active = np.zeros(m, dtype=np.bool_)
    threats = np.zeros(m, dtype=np.int64)
    corridor_end = np.empty(m, dtype=np.complex128)
    coast_end = np.empty(m, dtype=np.complex128)
    speed, length, rho = _motion(position, velocity, a_max, rho_speed, dt, corridor_end, coast_end)
    if n < 2:
        empty = np.zeros(0, dtype=np.int64)
        return result, active, threats, empty, empty, coast_end, corridor_end, rho
    no_scratch = np.zeros(0, dtype=np.complex128)  # the plane needs no scratch vectors
    pair_reach = length + rho
    if free.size:
        ray = ray_length(position, pair_reach, d_min)
        for i in range(m):
            if free[i]:
                rho[i] = 0.0
                pair_reach[i] = ray
                corridor_end[i] = ray_end_kernel(position[i], velocity[i], ray)
    k_all, l_all = _reach_pairs(position, pair_reach, blur, owners, n, d_min, no_scratch)
    tk, tl, gap = _threat_pairs(k_all, l_all, position, corridor_end, rho, blur, d_min)
    if tk.size == 0:
        return result, active, threats, tk, tl, coast_end, corridor_end, rho
    src, dst, coast_gap, coast_end_gap, during, after, reach = _directed_pairs(
        tk, tl, position, coast_end, corridor_end, a_max, rho, blur, d_min, slack, dt)
    if free.size:
        for p in range(src.size):
            if free[dst[p]]:  # a non-cooperative j stays on its ray: no a_j dt^2 / 2 during the step
                during[p] = during_kernel(d_min + slack, 0.0, a_max[src[p]], dt)
    recovering = _recovering(tk, tl, gap, position, velocity, speed, a_max, blur, d_min, slack, dt, no_scratch)
    first, mine, threats = _by_vehicle(src, m)
    # With separate (at rest: velocity exactly 0) or separate_moving (every vehicle), a vehicle may also take an
    # input that separates it from a threat's believed stopping segment [p_j, stop_end_j] (shield.separation).
    separating = separate or separate_moving
    at_rest = np.zeros(m, dtype=np.bool_)
    stop_end = np.empty(m if separating else 0, dtype=np.complex128)
    if separating:
        for i in range(m):
            at_rest[i] = separate_moving or velocity[i] == 0.0
            stop_end[i] = segment_end_kernel(position[i], velocity[i], stopping_length_kernel(speed[i], a_max[i], dt))
    blurred = blur.size > 0

    def separates(i, j, inputs):
        """Whether vehicle i (at rest, or any with separate_moving) separates from threat j under `inputs`."""
        margin = blur[j] if blurred else 0.0
        if separate_moving:
            return cone_separates_kernel(position[i], velocity[i], inputs, dt, position[j], stop_end[j], margin, slack)
        return separates_kernel(position[i], inputs, position[j], stop_end[j], margin, slack)

    def certified(p, middle, end, inputs):
        """Whether input `inputs` of vehicle src[p] (step end `middle`, stop `end`) passes pair p."""
        i, j = src[p], dst[p]
        if recovering[p]:
            return recovers_kernel(position[i] - position[j], velocity[i], a_max[i], inputs, i < j, dt, recover_speed,
                                   slack)
        if at_rest[i] and separates(i, j, inputs):
            return True
        if scalar_segment_distance(middle, end, position[j], corridor_end[j]) < after[p]:
            return False
        if coast_gap[p] - reach[p] >= during[p]:
            return True  # every input's chord clears (shield.robust.stopping._chords_clear)
        if coast_gap[p] + reach[p] < during[p]:
            return False
        return scalar_segment_distance(position[i], middle, position[j], corridor_end[j]) >= during[p]

    def passes(i, inputs):
        """Whether vehicle i's input `inputs` passes against every threat (shield.robust.stopping._step_and_stop, then each pair)."""
        middle = step_end_kernel(coast_end[i], inputs, dt)
        end = step_stop_kernel(middle, velocity[i], inputs, a_max[i], dt)
        for q in range(first[i], first[i + 1]):
            if not certified(mine[q], middle, end, inputs):
                return False
        return True

    # Vehicle i overrides where its own input fails the certificate against any threat. In
    # receiver rows only the row's own vehicle decides: the others are beliefs.
    deciding = np.ones(m, dtype=np.bool_)
    if owners.size:
        deciding[:] = False
        deciding[owners] = True
    if free.size:
        deciding &= ~free  # a non-cooperative vehicle flies its nominal
    any_active = False
    for i in range(m):
        if first[i] == first[i + 1] or not deciding[i]:
            continue
        active[i] = not passes(i, steer[i])
        if creep_speed > 0.0 and speed[i] < creep_speed:
            active[i] = True  # inside an avoid set and nearly at rest: keep turning
        any_active |= active[i]
    if not any_active:
        return result, active, threats, tk, tl, coast_end, corridor_end, rho

    columns = fan.size + 5  # desired, fan, half the input, coasting, braking, escape
    candidates = np.empty(columns, dtype=np.complex128)
    cost = np.empty(columns)
    order = np.empty(columns, dtype=np.int64)
    for i in range(m):
        if not active[i]:
            continue
        a = a_max[i]
        brake = brake_kernel(velocity[i], a, dt)
        blocked, rescuing = _blocked(i, first, mine, recovering, coast_gap, coast_end_gap, reach, during, after)
        if blocked and not at_rest[i]:  # a vehicle that may separate may still do so
            result[i] = brake
            continue
        base = steer[i]
        # No input: along the velocity, else away from the threats, else +x.
        heading = _aim_heading(i, base, a, velocity, position, dst, mine, first[i], first[i + 1])
        desired = scaled_kernel(a, heading, rotation)
        push = 0j
        if rescuing:
            # Aim at the nominal input; also escape at full authority from the recovering neighbours.
            desired = base
            rescuing, push = _escape_push(i, position, dst, mine, recovering, first[i], first[i + 1])
        used = columns if rescuing else columns - 1
        _candidate_row(base, a, velocity[i], v_max[i], heading, desired, fan, brake, rescuing, push, used, dt,
                       candidates, cost)
        # Candidates by cost, ties by column. The cheapest certified one is found first; the certified
        # ones tied with it (tied_kernel) then compete by preferred_kernel.
        _ranked(cost, used, -1, 2 + fan.size, keep_moving, a, order)
        chosen = -1
        best = 0.0
        for rank in range(used):
            c = order[rank]
            if chosen >= 0 and not tied_kernel(cost[c], best, a):
                break
            if (chosen < 0 or preferred_kernel(c, chosen, i % n)) and passes(i, candidates[c]):
                if chosen < 0:
                    best = cost[c]
                chosen = c
        result[i] = brake if chosen < 0 else candidates[chosen]
    return result, active, threats, tk, tl, coast_end, corridor_end, rho


_law = _jit(_law)


def compiled_law(position, velocity, steer, a_max, v_max, n: int, *, d_min: float, dt: float, turn: float,
                 keep_moving: bool, creep_speed: float, recover_speed: float, fan: np.ndarray, slack: float,
                 owners=None, blur=None, rho_speed=None, separate: bool = False, separate_moving: bool = False,
                 free=None):
    """The robust law's certificate and right-of-way choice for flat complex arrays, compiled.

    Args:
        position, velocity: ``(M,)`` complex, m and m/s, ``M = B n``.
        steer: ``(M,)`` complex, the inputs the law certifies as each vehicle's own (the
            nominal, projected and speed-limited, plus any early corrections), m/s^2.
        a_max: ``(M,)`` m/s^2.
        v_max: None, a scalar or ``(M,)`` m/s.
        n: vehicles per batch row.
        d_min: m; dt: s; turn: rad; keep_moving, creep_speed (m/s), recover_speed (m/s): as in
            :func:`shield.robust.robust_law`.
        fan: ``(F,)`` complex, the candidate directions on the unit heading (``shield.robust.options.FAN``).
        slack: m, the certificate's floating-point slack (``shield.robust.options.SLACK``).
        owners, blur, rho_speed: :func:`shield.robust.law.run_law`'s receiver rows (``(R,)`` flat
            indices, one per row: only that vehicle decides), how far each vehicle's true
            corridor can lie from the believed one (``(M,)`` m) and the speed bounding its
            rho (``(M,)`` m/s); None for exact states.
        separate, separate_moving: the law's options of those names (:func:`separates_kernel`,
            :func:`cone_separates_kernel`; :mod:`shield.separation`).
        free: the non-cooperative mask ``(M,)`` bool, or None (docs/robust-law.md, "Non-cooperative vehicles";
            exact states only: not with ``owners``).

    Returns:
        ``(result, active, threats, k, l, coast_end, corridor_end, rho)``: the applied inputs
        ``(M,)`` complex; where the rule chose the input ``(M,)`` bool; threats per vehicle
        ``(M,)`` int64; the threat pairs ``(T,)``; and the law's per-vehicle arrays for its regions.
    """
    return _law(position, velocity, np.ascontiguousarray(steer), _flat(a_max, float),
                speed_limits(v_max, position.shape), int(n), float(d_min), float(dt), turn_factor(turn),
                bool(keep_moving), float(creep_speed), float(recover_speed),
                np.ascontiguousarray(fan, dtype=np.complex128), float(slack), _flat(owners, np.int64),
                _flat(blur, float), _flat(rho_speed, float), bool(separate), bool(separate_moving),
                _flat(free, np.bool_))


#: The empty arrays the loops read as "not given" (:func:`_flat` of None), one per dtype: the loops only read them,
#: so one of each serves every call (a law call at N = 200 made four of them for nothing).
_NOT_GIVEN = {np.dtype(dtype): np.zeros(0, dtype=dtype) for dtype in (np.int64, float, np.bool_)}


def _flat(values, dtype) -> np.ndarray:
    """``values`` as a contiguous, writable 1-D array of ``dtype``; empty for None (what the loop reads as "not
    given"). Writable: numba compiles a loop once more for a read-only array (``np.broadcast_to`` of one vehicle's
    ``a_max`` is contiguous and read-only), some 50 s for ``_law_d`` on a cold cache; a copy keeps one type."""
    if values is None:
        return _NOT_GIVEN[np.dtype(dtype)]
    if type(values) is np.ndarray and values.dtype == dtype:
        flags = values.flags  # once: each access builds a flags object
        if flags.c_contiguous and flags.writeable:
            return values.reshape(-1)  # what np.require returns for it (the array itself), without its dozen checks
    return np.require(values, dtype, ("C", "W")).reshape(-1)


def speed_limits(v_max, shape) -> np.ndarray:
    """The loops' per-vehicle speed limits, ``shape`` (``(M,)``) m/s, from the law's ``v_max`` (None, a scalar or
    ``(M,)``): ``-1`` for no limit (:func:`limited_kernel`). A fresh array each call (its caller may keep it)."""
    if v_max is None:
        return np.full(shape, -1.0)
    return np.broadcast_to(np.asarray(v_max, dtype=float), shape).astype(float)


#: The right-of-way factors of the turns seen so far, by the turn's exact bits (:func:`float.hex`: ``-0.0`` is not
#: ``0.0``), so that a law call does not evaluate a complex exponential each step.
_TURN_FACTORS: dict[str, complex] = {}


def turn_factor(turn) -> complex:
    """:func:`right_of_way_turn` of ``turn``, kept by its bits (the same value, computed once per turn)."""
    key = float(turn).hex()
    factor = _TURN_FACTORS.get(key)
    if factor is None:
        if len(_TURN_FACTORS) > 64:  # a caller sweeping turns: do not grow without bound
            _TURN_FACTORS.clear()
        factor = _TURN_FACTORS[key] = right_of_way_turn(turn)
    return factor


def _planar_points(positions, velocities, nominal, length, a_max, position_range):  # pragma: no cover - compiled
    # The planar law calls' common start on exact states without a speed limit (planar_law, planar_timed_law): the
    # positions' check, the complex points and the nominal's projection onto the disk. Returns (worst, position,
    # velocity, steer); beyond position_range (or NaN) the points are empty and nothing else was computed.
    m = positions.shape[0]
    worst = 0.0  # the largest coordinate magnitude; NaN as soon as one is NaN (shield.robust.options.check_positions)
    for i in range(m):
        for c in range(2):
            x = abs(positions[i, c])
            if x != x:
                worst = x
                break
            worst = max(worst, x)
        if worst != worst:
            break
    if not worst <= position_range:  # the caller refuses it: nothing is computed on such positions
        empty = np.zeros(0, dtype=np.complex128)
        return worst, empty, empty, empty
    position = np.empty(m, dtype=np.complex128)
    velocity = np.empty(m, dtype=np.complex128)
    steer = np.empty(m, dtype=np.complex128)
    for i in range(m):
        position[i] = complex(positions[i, 0], positions[i, 1])
        velocity[i] = complex(velocities[i, 0], velocities[i, 1])
        # ca_env.dynamics.project_to_disk on complex points, operation for operation: its scale is a_max / |a| outside
        # the disk, else 1 (|a| is numpy's, `length`), and numpy multiplies the point by it as by the complex number
        # scale + 0i: (x s - y 0) + (x 0 + y s) i (so the signs of zero parts come out as there).
        scale = a_max[i] / length[i] if length[i] > a_max[i] else 1.0
        x, y = nominal[i, 0], nominal[i, 1]
        steer[i] = complex(x * scale - y * 0.0, x * 0.0 + y * scale)
    return worst, position, velocity, steer


_planar_points = _jit(_planar_points)


def _planar_call(positions, velocities, nominal, length, a_max, n, d_min, dt, rotation, keep_moving, creep_speed,
                 recover_speed, fan, slack, separate, separate_moving, position_range):  # pragma: no cover - compiled
    # The whole planar law call on exact states without a speed limit (planar_law): the positions' check, the complex
    # points, the nominal's projection onto the disk (_planar_points), the loop (_law) and where the applied input
    # differs from it.
    # Returns (worst, points, flags, threats, pairs, rho): points (6, M) complex, the rows result, steer, position,
    # velocity, coast_end, corridor_end; flags (2, M) bool, overridden and active; pairs (2, P) int64, k and l. Six
    # values, not thirteen: each array numba returns to Python costs about half a microsecond to box.
    m = positions.shape[0]
    worst, position, velocity, steer = _planar_points(positions, velocities, nominal, length, a_max, position_range)
    empty_int = np.zeros(0, dtype=np.int64)
    if not worst <= position_range:  # the caller refuses it: nothing is computed on such positions
        return (worst, np.zeros((6, 0), dtype=np.complex128), np.zeros((2, 0), dtype=np.bool_), empty_int,
                np.zeros((2, 0), dtype=np.int64), np.zeros(0))
    no_limit = np.full(m, -1.0)
    result, active, threats, k, l, coast_end, corridor_end, rho = _law(
        position, velocity, steer, a_max, no_limit, n, d_min, dt, rotation, keep_moving, creep_speed, recover_speed,
        fan, slack, empty_int, np.zeros(0), np.zeros(0), separate, separate_moving, np.zeros(0, dtype=np.bool_))
    points = np.empty((6, m), dtype=np.complex128)
    flags = np.empty((2, m), dtype=np.bool_)
    for i in range(m):
        points[0, i] = result[i]
        points[1, i] = steer[i]
        points[2, i] = position[i]
        points[3, i] = velocity[i]
        points[4, i] = coast_end[i]
        points[5, i] = corridor_end[i]
        flags[0, i] = result[i] != steer[i]
        flags[1, i] = active[i]
    pairs = np.empty((2, k.size), dtype=np.int64)
    for p in range(k.size):
        pairs[0, p] = k[p]
        pairs[1, p] = l[p]
    return worst, points, flags, threats, pairs, rho


_planar_call = _jit(_planar_call)


def planar_law(positions, velocities, nominal, a_max, n: int, *, d_min: float, dt: float, turn: float,
               keep_moving: bool, creep_speed: float, recover_speed: float, fan: np.ndarray, slack: float,
               separate: bool, separate_moving: bool, position_range: float):
    """The stopping certificate's whole planar law call on exact states without a speed limit, as one compiled call:
    what :func:`shield.robust.law.run_law` does around :func:`compiled_law` (the positions' range check, the complex
    points, the nominal's projection onto the disk of :func:`ca_env.dynamics.project_to_disk`, where the applied
    input differs from it), bit for bit, without its dozen numpy calls.

    Args:
        positions, velocities, nominal: ``(M, 2)`` float, m, m/s, m/s^2 (``M = B n``).
        a_max: ``(M,)`` m/s^2.
        n, d_min, dt, turn, keep_moving, creep_speed, recover_speed, fan, slack, separate, separate_moving: as in
            :func:`compiled_law`.
        position_range: m, the largest coordinate magnitude accepted (:data:`shield.robust.options.POSITION_RANGE`).

    Returns:
        ``(worst, result, steer, overridden, active, threats, k, l, coast_end, corridor_end, rho, position,
        velocity)``: the positions' largest coordinate magnitude (NaN if one is NaN; beyond ``position_range`` the
        other entries are empty and nothing was computed); the applied and the projected inputs ``(M,)`` complex;
        where they differ and where the rule chose the input ``(M,)`` bool; then as :func:`compiled_law`, and the
        complex points. The arrays are rows of three the compiled call returns (complex, bool and the pairs').
    """
    nominal = np.ascontiguousarray(nominal, dtype=float)
    length = np.abs(nominal.view(np.complex128)[:, 0])  # numpy's modulus, as project_to_disk takes it
    worst, points, flags, threats, pairs, rho = _planar_call(
        np.ascontiguousarray(positions, dtype=float), np.ascontiguousarray(velocities, dtype=float), nominal, length,
        _flat(a_max, float), int(n), float(d_min), float(dt), turn_factor(turn), bool(keep_moving), float(creep_speed),
        float(recover_speed), np.ascontiguousarray(fan, dtype=np.complex128), float(slack), bool(separate),
        bool(separate_moving), float(position_range))
    result, steer, position, velocity, coast_end, corridor_end = points
    return (worst, result, steer, flags[0], flags[1], threats, pairs[0], pairs[1], coast_end, corridor_end, rho,
            position, velocity)


def _planar_timed_call(positions, velocities, nominal, length, a_max, n, d_min, dt, slack, recover_speed,
                       creep_speed, max_steps, separate, separate_moving, rotation, fan, keep_moving,
                       position_range):  # pragma: no cover - compiled
    # The timed certificate's whole planar law call on exact states without a speed limit (planar_timed_law):
    # _planar_points, then the rule (_timed_rule).
    worst, position, velocity, steer = _planar_points(positions, velocities, nominal, length, a_max, position_range)
    if not worst <= position_range:  # the caller refuses it: nothing is computed on such positions
        return worst, position, position, np.zeros(0, dtype=np.bool_), np.zeros(0, dtype=np.int64)
    m = position.size
    no_limit = np.full(m, -1.0)
    result, changed, threats = _timed_rule(position, velocity, steer, a_max, no_limit, np.zeros(0, dtype=np.bool_), n,
                                           d_min, dt, slack, recover_speed, creep_speed, max_steps, separate,
                                           separate_moving, rotation, fan, keep_moving)
    return worst, result, steer, changed, threats


_planar_timed_call = _jit(_planar_timed_call)


def planar_timed_law(positions, velocities, nominal, a_max, n: int, *, d_min: float, dt: float, turn: float,
                     keep_moving: bool, creep_speed: float, recover_speed: float, fan: np.ndarray, slack: float,
                     separate: bool, separate_moving: bool, max_steps: int, position_range: float):
    """The timed certificate's whole planar law call on exact states without a speed limit, as one compiled call
    (:func:`planar_law`'s twin): the positions' range check, the complex points, the nominal's projection onto the
    disk of :func:`ca_env.dynamics.project_to_disk`, then :func:`timed_rule`, bit for bit what
    :func:`shield.robust.law.run_law` gives there through :func:`shield.robust.timed.timed_law`.

    Args:
        positions, velocities, nominal: ``(M, 2)`` float, m, m/s, m/s^2 (``M = B n``); a_max: ``(M,)`` m/s^2.
        n: vehicles per swarm; the other keywords as in :func:`timed_rule`.
        position_range: m, the largest coordinate magnitude accepted (:data:`shield.robust.options.POSITION_RANGE`).

    Returns:
        ``(worst, result, steer, changed, threats)``: the positions' largest coordinate magnitude (NaN if one is NaN;
        beyond ``position_range`` the other entries are empty and nothing was computed); the applied and the
        projected inputs ``(M,)`` complex; where they differ ``(M,)`` bool; the neighbours against which ``steer``
        fails ``(M,)`` int64.
    """
    nominal = np.ascontiguousarray(nominal, dtype=float)
    length = np.abs(nominal.view(np.complex128)[:, 0])  # numpy's modulus, as project_to_disk takes it
    return _planar_timed_call(np.ascontiguousarray(positions, dtype=float),
                              np.ascontiguousarray(velocities, dtype=float), nominal, length, _flat(a_max, float),
                              int(n), float(d_min), float(dt), float(slack), float(recover_speed), float(creep_speed),
                              int(max_steps), bool(separate), bool(separate_moving), turn_factor(turn),
                              np.ascontiguousarray(fan, dtype=np.complex128), bool(keep_moving), float(position_range))


# ---------------------------------------------------------------- the primitives in D dimensions
#
# The robust law in D = 2 or 3 dimensions on real ``(M, D)`` arrays (docs/robust-law.md, "In D dimensions"). Each
# vector formula of the planar primitives above once more, over a float64 vector of length D (a loop over the last
# axis), for the compiled loop _law_d and, through numpy generalized ufuncs built from the same functions
# (shield.robust.primitives.SPACE), for the numpy engine: the two engines round alike in space as in the plane.
# Vector-valued kernels write into their last argument (``out``, length D; it may be one of the inputs), so that
# the generalized ufunc is the kernel itself and the loop allocates nothing. The speed-only formulas
# (stopping_length_kernel, rho_kernel, recovery_kernel, ...) are dimension-free and shared, as are the loops' steps
# ("the loops' dimension-free steps" above). The planar, complex kernels are kept as they are, bit for bit (the dim-2
# golden digests); these kernels serve dim 3 (at D = 2 they give the planar bits but for the heading frame's rotation,
# tests/test_robust_three_d.py).


def norm_d_kernel(vector):  # pragma: no cover - compiled
    """``|vector|`` of a real vector: hypot over the components in order (at D = 2, numba's ``abs`` of a complex)."""
    length = np.hypot(vector[0], vector[1])
    for k in range(2, vector.size):
        length = np.hypot(length, vector[k])
    return length


def dot_d_kernel(a, b):  # pragma: no cover - compiled
    """``a . b``, the sum in component order: the component of ``a`` along a unit ``b``."""
    total = a[0] * b[0]
    for k in range(1, a.size):
        total += a[k] * b[k]
    return total


def point_segment_square_d_kernel(p, a, b):  # pragma: no cover - compiled
    """The squared distance from point ``p`` to segment ``[a, b]`` (a point where ``a = b``), m^2."""
    along = 0.0
    square = 0.0
    for k in range(p.size):
        along += (p[k] - a[k]) * (b[k] - a[k])
        square += (b[k] - a[k]) * (b[k] - a[k])
    t = min(max(along / max(square, 1e-300), 0.0), 1.0)
    best = 0.0
    for k in range(p.size):
        best += (p[k] - a[k] - t * (b[k] - a[k])) ** 2
    return best


def segment_distance_d_kernel(a, b, c, e):  # pragma: no cover - compiled
    """The distance between segments ``[a, b]`` and ``[c, e]`` in D dimensions, m.

    The squared distance between ``a + s (b - a)`` and ``c + t (e - c)`` is a convex quadratic on the square
    ``[0, 1]^2``: its minimum lies on the square's boundary (an endpoint's distance to the other segment: four of
    them) or at its stationary point inside the square (segments skew in space, or crossing). The result is the
    smallest of those five; every one is the distance of a pair of points of the two segments, so rounding aside
    it is exact and never above the true distance's candidates (parallel segments, where the stationary point is
    not unique, take their minimum on the boundary). At D = 2 an interior minimum is a proper crossing, and the
    planar kernel's crossing test replaces the stationary point: the same operations as
    :func:`segment_distance_kernel`, so the same bits."""
    best = min(min(point_segment_square_d_kernel(c, a, b), point_segment_square_d_kernel(e, a, b)),
               min(point_segment_square_d_kernel(a, c, e), point_segment_square_d_kernel(b, c, e)))
    if a.size == 2:
        ux, uy, wx, wy = b[0] - a[0], b[1] - a[1], e[0] - c[0], e[1] - c[1]
        cx, cy, ex, ey, bx, by = c[0] - a[0], c[1] - a[1], e[0] - a[0], e[1] - a[1], b[0] - c[0], b[1] - c[1]
        if (ux * cy - uy * cx) * (ux * ey - uy * ex) < 0.0 and (wx * cy - wy * cx) * (wx * by - wy * bx) > 0.0:
            return 0.0
        return np.sqrt(best)
    uu = uw = ww = ur = wr = 0.0
    for k in range(a.size):
        u, w, r = b[k] - a[k], e[k] - c[k], a[k] - c[k]
        uu += u * u
        uw += u * w
        ww += w * w
        ur += u * r
        wr += w * r
    denominator = uu * ww - uw * uw
    if denominator > 0.0:
        s = (uw * wr - ww * ur) / denominator
        t = (uu * wr - uw * ur) / denominator
        if 0.0 < s < 1.0 and 0.0 < t < 1.0:
            square = 0.0
            for k in range(a.size):
                square += ((a[k] + s * (b[k] - a[k])) - (c[k] + t * (e[k] - c[k]))) ** 2
            best = min(best, square)
    return np.sqrt(best)


def segment_end_d_kernel(start, velocity, length, out):  # pragma: no cover - compiled
    """:func:`segment_end_kernel` in D dimensions, into ``out``."""
    scale = length / max(norm_d_kernel(velocity), 1e-300)
    for k in range(start.size):
        out[k] = start[k] + velocity[k] * scale


def coast_end_d_kernel(position, velocity, dt, out):  # pragma: no cover - compiled
    """:func:`coast_end_kernel` in D dimensions, into ``out``."""
    for k in range(position.size):
        out[k] = position[k] + velocity[k] * dt


def step_end_d_kernel(coast_end, inputs, dt, out):  # pragma: no cover - compiled
    """:func:`step_end_kernel` in D dimensions, into ``out``."""
    for k in range(coast_end.size):
        out[k] = coast_end[k] + (0.5 * dt * dt) * inputs[k]


def step_stop_d_kernel(middle, velocity, inputs, a_max, dt, out):  # pragma: no cover - compiled
    """:func:`step_stop_kernel` in D dimensions, into ``out``."""
    new_velocity = np.empty(middle.size)
    for k in range(middle.size):
        new_velocity[k] = velocity[k] + dt * inputs[k]
    segment_end_d_kernel(middle, new_velocity, stopping_length_kernel(norm_d_kernel(new_velocity), a_max, dt), out)


def to_disk_d_kernel(vector, radius, out):  # pragma: no cover - compiled
    """:func:`to_disk_kernel` (the projection onto the ball ``|x| <= radius``) in D dimensions, into ``out``."""
    length = norm_d_kernel(vector)
    scale = radius / max(length, 1e-300)
    for k in range(vector.size):
        out[k] = vector[k] * scale if length > radius else vector[k]


def limited_d_kernel(velocity, acceleration, v_max, a_max, dt, out):  # pragma: no cover - compiled
    """:func:`limited_kernel` (:func:`ca_env.dynamics.speed_limited` under the ball ``|v| <= v_max``; ``v_max < 0``:
    no limit) in D dimensions, into ``out``."""
    size = velocity.size
    end = np.empty(size)
    for k in range(size):
        end[k] = velocity[k] + acceleration[k] * dt
    if v_max < 0.0 or not norm_d_kernel(end) > v_max * (1.0 + 1e-9):
        for k in range(size):
            out[k] = acceleration[k]
        return
    to_disk_d_kernel(end, v_max, end)
    for k in range(size):
        end[k] = (end[k] - velocity[k]) / dt
    to_disk_d_kernel(end, a_max, out)


def limited_box_d_kernel(velocity, acceleration, v_max, v_max_z, a_max, dt, out):  # pragma: no cover - compiled
    """:func:`ca_env.dynamics.speed_limited` under the cylinder ``|v_xy| <= v_max`` (``v_max < 0``: no horizontal
    limit), ``|v_z| <= v_max_z`` (the env's ``v_max_z``; docs/robust-law.md, "A vertical speed limit") on one vehicle in
    space, into ``out``: the input itself where ``v + a dt`` stays in the cylinder within a relative 1e-9, else
    ``(P(v + a dt) - v) / dt`` projected onto ``|a| <= a_max``, ``P`` the projection onto the cylinder (the disk's
    and the interval's apart)."""
    size = velocity.size
    end = np.empty(size)
    for k in range(size):
        end[k] = velocity[k] + acceleration[k] * dt
    across = np.hypot(end[0], end[1])
    over_across = v_max >= 0.0 and across > v_max * (1.0 + 1e-9)
    if not over_across and not abs(end[size - 1]) > v_max_z * (1.0 + 1e-9):
        for k in range(size):
            out[k] = acceleration[k]
        return
    if over_across:
        scale = v_max / max(across, 1e-300)
        end[0], end[1] = end[0] * scale, end[1] * scale
    end[size - 1] = min(max(end[size - 1], -v_max_z), v_max_z)
    for k in range(size):
        end[k] = (end[k] - velocity[k]) / dt
    to_disk_d_kernel(end, a_max, out)


def brake_d_kernel(velocity, a_max, dt, out):  # pragma: no cover - compiled
    """:func:`brake_kernel` in D dimensions, into ``out``."""
    rate = np.empty(velocity.size)
    for k in range(velocity.size):
        rate[k] = velocity[k] / dt
    to_disk_d_kernel(rate, a_max, rate)
    for k in range(velocity.size):
        out[k] = -rate[k]


def unit_d_kernel(vector, threshold, out):  # pragma: no cover - compiled
    """:func:`unit_kernel` in D dimensions, into ``out``."""
    length = norm_d_kernel(vector)
    divisor = max(length, 1e-300)
    for k in range(vector.size):
        out[k] = vector[k] if length <= threshold else vector[k] / divisor


def push_d_kernel(away, out):  # pragma: no cover - compiled
    """:func:`push_kernel` in D dimensions, into ``out``."""
    square = max(dot_d_kernel(away, away), 1e-24)
    for k in range(away.size):
        out[k] = away[k] / square


def scaled_d_kernel(factor, vector, out):  # pragma: no cover - compiled
    """``factor vector`` (a candidate of authority ``factor`` on a unit direction, or half an input), into ``out``."""
    for k in range(vector.size):
        out[k] = factor * vector[k]


def turned_d_kernel(factor, heading, coefficients, out):  # pragma: no cover - compiled
    """``factor (c_1 h + c_2 r + c_3 q)`` for the unit ``heading`` h and ``coefficients`` c: a direction given in
    the heading's frame (docs/robust-law.md, "In D dimensions"), into ``out``.

    The frame is ``h``; ``r``, the heading turned right about the vertical (``h x z`` normalised, the planar
    rule's clockwise perpendicular; where ``h`` is vertical within ``1e-9``, ``+x`` for ``h`` up and ``-x`` for ``h``
    down, so that ``r`` stays odd in ``h`` and a head-on vertical pair turns apart as a planar one does); and
    ``q = r x h``, up from the heading. At D = 2 only ``c_1, c_2`` are read and ``r = (h_y, -h_x)``."""
    r0, r1 = heading[1], -heading[0]
    across = np.hypot(r0, r1)
    if across > 1e-9:
        r0, r1 = r0 / across, r1 / across
    else:
        r0, r1 = (1.0 if heading[heading.size - 1] >= 0.0 else -1.0), 0.0
    out[0] = factor * (coefficients[0] * heading[0] + coefficients[1] * r0)
    out[1] = factor * (coefficients[0] * heading[1] + coefficients[1] * r1)
    if heading.size > 2:
        # q = r x h with r = (r0, r1, 0)
        q0, q1, q2 = r1 * heading[2], -r0 * heading[2], r0 * heading[1] - r1 * heading[0]
        out[0] += factor * (coefficients[2] * q0)
        out[1] += factor * (coefficients[2] * q1)
        out[2] = factor * (coefficients[0] * heading[2] + coefficients[2] * q2)


def cost_d_kernel(candidate, desired):  # pragma: no cover - compiled
    """:func:`cost_kernel` in D dimensions, m/s^2."""
    difference = np.empty(candidate.size)
    for k in range(candidate.size):
        difference[k] = candidate[k] - desired[k]
    return norm_d_kernel(difference)


def recovers_d_kernel(away_from, velocity, a_max, inputs, src_first, dt, recover_speed, slack):  # pragma: no cover
    """:func:`recovers_kernel` in D dimensions (coincident vehicles part along ``-+x`` by index)."""
    length = norm_d_kernel(away_from)
    u = np.zeros(away_from.size)
    if length > 1e-12:
        for k in range(away_from.size):
            u[k] = away_from[k] / max(length, 1e-300)
    else:
        u[0] = -1.0 if src_first else 1.0
    return recovery_kernel(dot_d_kernel(velocity, u), dot_d_kernel(inputs, u), a_max, dt, recover_speed, slack)


for _name in ("norm_d_kernel", "dot_d_kernel", "point_segment_square_d_kernel", "segment_distance_d_kernel",
              "segment_end_d_kernel", "coast_end_d_kernel", "step_end_d_kernel", "step_stop_d_kernel",
              "to_disk_d_kernel", "limited_d_kernel", "limited_box_d_kernel", "brake_d_kernel", "unit_d_kernel",
              "push_d_kernel",
              "scaled_d_kernel", "turned_d_kernel", "cost_d_kernel", "recovers_d_kernel"):
    globals()[_name] = _jit(globals()[_name])


# The separating rules in D dimensions (options ``separate`` and ``separate_moving`` in space; shield.separation, "In D
# dimensions"): the planar rules' tests with the dot product in place of along_kernel. Run on 2-vectors they perform
# separates_kernel's and cone_separates_kernel's operations in their order (tests/test_robust_three_d.py).


def _toward_d(position, point, direction):  # pragma: no cover - compiled
    """``(position - point) . direction``, the sum in component order (``along_kernel(position - point, direction)``
    at D = 2)."""
    total = (position[0] - point[0]) * direction[0]
    for k in range(1, position.size):
        total += (position[k] - point[k]) * direction[k]
    return total


def separates_d_kernel(position, inputs, near, far, blur, slack):  # pragma: no cover - compiled
    """:func:`separates_kernel` in D dimensions: ``u . (p - q) >= blur + slack`` for ``u = inputs / |inputs|`` and
    both ends ``q`` (``near``, ``far``) of the threat's believed stopping segment; False for no input."""
    magnitude = norm_d_kernel(inputs)
    if not magnitude > 0.0:
        return False
    low_near = (position[0] - near[0]) * (inputs[0] / magnitude)
    low_far = (position[0] - far[0]) * (inputs[0] / magnitude)
    for k in range(1, position.size):
        low_near += (position[k] - near[k]) * (inputs[k] / magnitude)
        low_far += (position[k] - far[k]) * (inputs[k] / magnitude)
    return min(low_near, low_far) >= blur + slack


def cone_separates_d_kernel(position, velocity, inputs, dt, near, far, blur, slack):  # pragma: no cover - compiled
    """:func:`cone_separates_kernel` in D dimensions: every nonzero generator ``g`` of ``{v, v + a dt}`` has
    ``g . (p - q) >= |g| (blur + slack)`` for both ends ``q`` of the threat's believed stopping segment, and one
    generator at least is nonzero (the generator ``v + a dt`` summed component by component, no scratch vector)."""
    margin = blur + slack
    size = norm_d_kernel(velocity)
    # `not >=`: a NaN fails the test (fail closed)
    if size > 0.0 and not min(_toward_d(position, near, velocity), _toward_d(position, far, velocity)) >= size * margin:
        return False
    after = np.hypot(velocity[0] + inputs[0] * dt, velocity[1] + inputs[1] * dt)
    to_near = (position[0] - near[0]) * (velocity[0] + inputs[0] * dt)
    to_far = (position[0] - far[0]) * (velocity[0] + inputs[0] * dt)
    for k in range(1, position.size):
        generator = velocity[k] + inputs[k] * dt
        if k > 1:
            after = np.hypot(after, generator)
        to_near += (position[k] - near[k]) * generator
        to_far += (position[k] - far[k]) * generator
    if after > 0.0 and not min(to_near, to_far) >= after * margin:
        return False
    return size > 0.0 or after > 0.0


# Non-cooperative vehicles in D dimensions (docs/robust-law.md, "Non-cooperative vehicles", "In D dimensions"): the
# planar ray's end and length with every coordinate in place of x and y.


def ray_end_d_kernel(position, velocity, length, out):  # pragma: no cover - compiled
    """:func:`ray_end_kernel` in D dimensions, into ``out``: ``length`` (m) from ``position`` along ``velocity``,
    ``position`` itself at rest."""
    speed = norm_d_kernel(velocity)
    for k in range(position.size):
        out[k] = position[k] + velocity[k] / speed * length if speed > 0.0 else position[k]


def ray_length_d(position, reach, d_min):  # pragma: no cover - compiled
    """:func:`ray_length` for ``(M, D)`` real positions: the sum of the coordinates' ranges (at least the positions'
    diameter) plus twice the largest ``reach`` plus ``d_min`` plus 1 m."""
    total = 0.0
    for k in range(position.shape[1]):
        low = high = position[0, k]
        for i in range(1, position.shape[0]):
            low, high = min(low, position[i, k]), max(high, position[i, k])
        total += high - low
    widest = reach[0]
    for i in range(1, reach.size):
        widest = max(widest, reach[i])
    return total + 2.0 * widest + d_min + 1.0


for _name in ("_toward_d", "separates_d_kernel", "cone_separates_d_kernel", "ray_end_d_kernel", "ray_length_d"):
    globals()[_name] = _jit(globals()[_name])


def _origin_gap_d(origin, a, b):  # pragma: no cover - compiled
    # The distance from the origin (a zero vector) to the relative chord [a, b], m: the timed kernels' chord test, the
    # planar kernels' segment distance from [0, 0] (a point, so no skew case: the point-to-segment distance).
    return np.sqrt(point_segment_square_d_kernel(origin, a, b))


_origin_gap_d = _jit(_origin_gap_d)


def ray_gap_d_kernel(a, b, start, velocity, end):  # pragma: no cover - compiled
    """:func:`ray_gap_kernel` in D dimensions: the distance, m, from the segment ``[a, b]`` to the ray
    ``{start + velocity t, t >= 0}`` (the point ``start`` at rest), the ray drawn by :func:`ray_end_d_kernel` as a
    segment of length ``max(|a - start|, |b - start|) + 1`` m, past the projection of every point of ``[a, b]`` on it.
    ``end``: a scratch vector of the same size (it holds the drawn ray's end on return)."""
    for k in range(a.size):
        end[k] = a[k] - start[k]
    to_a = norm_d_kernel(end)
    for k in range(a.size):
        end[k] = b[k] - start[k]
    length = max(to_a, norm_d_kernel(end)) + 1.0
    ray_end_d_kernel(start, velocity, length, end)
    return segment_distance_d_kernel(a, b, start, end)


ray_gap_d_kernel = _jit(ray_gap_d_kernel)


def braked_d_kernel(start_i, line_i, travel_i, start_j, line_j, travel_j, out):  # pragma: no cover - compiled
    """The relative position ``(start_j + line_j travel_j) - (start_i + line_i travel_i)`` of two vehicles braking
    along their lines (unit ``line``, ``travel`` m along it), into ``out``: the timed kernels' braking step, the
    complex expression of :func:`timed_pass_kernel` in D dimensions."""
    for k in range(start_i.size):
        out[k] = (start_j[k] + line_j[k] * travel_j) - (start_i[k] + line_i[k] * travel_i)


def timed_pass_d_kernel(p_i, v_i, a_i, p_j, v_j, a_j, rp_j, rv_j, u, dt, d_min, slack, steps, probe):  # pragma: no cover
    """:func:`timed_pass_kernel` in D dimensions (docs/robust-law.md, "In D dimensions"; :mod:`shield.robust.timed`):
    the same checks in the same order on real vectors, every bound from the same scalar kernels (the tube, the
    clearances, the braking's speeds and advances, the stopping length), every vector formula a D-dimensional
    primitive (the step's end, the segment distance, the norm, the unit direction, the ray's gap). A j without
    authority (``a_j = 0``, a non-cooperative vehicle) coasts for ever, as in the plane: the early pass against its ray
    (:func:`ray_gap_d_kernel`), no early pass by the disk in the loop, and the rest of i's braking against the rest of
    its ray."""
    d = p_i.size
    work = np.zeros((10, d))  # scratch vectors (row 6, the origin, stays 0 until the last check; rows 8, 9: the ray's)
    start_i, start_j, line_i, line_j = work[0], work[1], work[2], work[3]
    previous, relative, origin, before = work[4], work[5], work[6], work[7]
    coast_end_d_kernel(p_i, v_i, dt, start_i)
    step_end_d_kernel(start_i, u, dt, start_i)
    coast_end_d_kernel(p_j, v_j, dt, start_j)  # j coasting, the reference
    for c in range(d):
        previous[c] = p_j[c] - p_i[c]
        relative[c] = start_j[c] - start_i[c]
    gap = d_min + slack
    if _origin_gap_d(origin, previous, relative) < timed_during_kernel(
            gap, a_j, norm_d_kernel(u), dt, rp_j, rv_j):
        return False
    for c in range(d):
        previous[c] = v_i[c] + u[c] * dt  # i's velocity after the step (line_i is its unit vector)
    speed_i, speed_j = norm_d_kernel(previous), norm_d_kernel(v_j)
    unit_d_kernel(previous, 0.0, line_i)
    unit_d_kernel(v_j, 0.0, line_j)
    step_i, step_j = a_i * dt, a_j * dt
    travel_i = travel_j = 0.0
    sigma_i, sigma_j = speed_i, speed_j
    for c in range(d):
        previous[c] = relative[c]
    # The early pass and the skipped chords of timed_pass_kernel: balls around the current relative position; for a j
    # that coasts (a_j = 0) its ray against i's braking segment (stop_j unused, its divisor kept above 0 as in the plane).
    coasts = a_j == 0.0
    stop_i, stop_j = stopping_length_kernel(speed_i, a_i, dt), stopping_length_kernel(speed_j, 1.0 if coasts else a_j, dt)
    clear = timed_braking_clearance_kernel(gap, a_i, a_j, dt, tube_kernel(np.inf, speed_j, a_j, dt, rp_j, rv_j))
    if coasts:
        for c in range(d):
            work[8, c] = start_i[c] + line_i[c] * stop_i
        if ray_gap_d_kernel(start_i, work[8], start_j, v_j, work[9]) >= clear:
            return True
    elif norm_d_kernel(previous) - stop_i - stop_j >= clear:
        return True
    if 0 < probe <= steps:  # the chord of braking step `probe` first (the same sums as the loop below)
        for k in range(1, probe + 1):
            next_i, next_j = braking_speed_kernel(speed_i, step_i, k), braking_speed_kernel(speed_j, step_j, k)
            if k == probe:
                braked_d_kernel(start_i, line_i, travel_i, start_j, line_j, travel_j, before)
            travel_i += braking_advance_kernel(sigma_i, next_i, dt)
            travel_j += braking_advance_kernel(sigma_j, next_j, dt)
            sigma_i, sigma_j = next_i, next_j
        braked_d_kernel(start_i, line_i, travel_i, start_j, line_j, travel_j, relative)
        if _origin_gap_d(origin, before, relative) < timed_braking_clearance_kernel(
                gap, a_i, a_j, dt, tube_kernel(probe * dt, speed_j, a_j, dt, rp_j, rv_j)):
            return False
        travel_i = travel_j = 0.0
        sigma_i, sigma_j = speed_i, speed_j
    if not coasts:  # the two braking segments far enough apart (timed_pass_kernel's early pass; rows 8, 9 their ends)
        for c in range(d):
            work[8, c] = start_i[c] + line_i[c] * stop_i
            work[9, c] = start_j[c] + line_j[c] * stop_j
        if segment_distance_d_kernel(start_i, work[8], start_j, work[9]) >= clear + CERTAIN_MARGIN:
            return True
    skip = 0  # steps ahead whose chords are known to pass
    for k in range(1, steps + 1):
        next_i, next_j = braking_speed_kernel(speed_i, step_i, k), braking_speed_kernel(speed_j, step_j, k)
        travel_i += braking_advance_kernel(sigma_i, next_i, dt)
        travel_j += braking_advance_kernel(sigma_j, next_j, dt)
        sigma_i, sigma_j = next_i, next_j
        if skip > 1:  # neither this step's chord nor its end is needed
            skip -= 1
            continue
        braked_d_kernel(start_i, line_i, travel_i, start_j, line_j, travel_j, relative)
        if skip == 1:  # the last known step: its chord passes, its end starts the next chord
            skip = 0
        elif _origin_gap_d(origin, previous, relative) < timed_braking_clearance_kernel(
                gap, a_i, a_j, dt, tube_kernel(k * dt, speed_j, a_j, dt, rp_j, rv_j)):
            return False
        distance = norm_d_kernel(relative)
        if coasts:
            if sigma_i == 0.0:  # i at rest from here on: what is left is j's ray against i's rest (below)
                break
        elif distance - max(stop_i - travel_i, 0.0) - max(stop_j - travel_j, 0.0) >= clear:
            return True
        # Bounded below by 0 as well: int() of a huge negative ratio (both at rest, inside the clearance), which LLVM
        # converts ahead of the test below, raised numpy's "invalid value" flag in the generalized ufunc.
        ahead = min(max((distance - clear) / max((sigma_i + sigma_j) * dt, 1e-300), 0.0), steps + 1.0)
        if ahead >= 2.0:
            skip = int(ahead)
        for c in range(d):
            previous[c] = relative[c]
    # What is left of both brakings, each on the rest of its line (rows 4 to 7 are free now).
    rest_i, end_i, rest_j, end_j = work[4], work[5], work[6], work[7]
    for c in range(d):
        rest_i[c] = start_i[c] + line_i[c] * travel_i
        end_i[c] = start_i[c] + line_i[c] * stop_i
        rest_j[c] = start_j[c] + line_j[c] * travel_j
        end_j[c] = start_j[c] + line_j[c] * stop_j
    if coasts:  # the rest of i's braking against the rest of j's ray (end_j: the ray's scratch)
        return ray_gap_d_kernel(rest_i, end_i, rest_j, v_j, end_j) >= gap + tube_kernel(np.inf, speed_j, a_j, dt, rp_j,
                                                                                         rv_j)
    return segment_distance_d_kernel(rest_i, end_i, rest_j, end_j) >= gap + tube_kernel(np.inf, speed_j, a_j, dt, rp_j,
                                                                                         rv_j)


def timed_probe_d_kernel(p_i, v_i, a_i, p_j, v_j, a_j, rp_j, rv_j, dt, d_min, slack, steps):  # pragma: no cover
    """:func:`timed_probe_kernel` in D dimensions, as :func:`timed_pass_d_kernel` is :func:`timed_pass_kernel`: the
    Hausdorff bounds it rests on (any input's step end within ``a_i dt^2 / 2`` of coasting's, its braking within
    i's own tube) are of the Euclidean norm, in any D."""
    d = p_i.size
    work = np.zeros((7, d))  # scratch vectors (row 6 stays 0, the origin)
    start_i, start_j, line_i, line_j = work[0], work[1], work[2], work[3]
    previous, relative, origin = work[4], work[5], work[6]
    coast_end_d_kernel(p_i, v_i, dt, start_i)
    coast_end_d_kernel(p_j, v_j, dt, start_j)
    for c in range(d):
        previous[c] = p_j[c] - p_i[c]
        relative[c] = start_j[c] - start_i[c]
    gap = d_min + slack
    if _origin_gap_d(origin, previous, relative) + a_i * (0.5 * dt * dt) < timed_during_kernel(
            gap, a_j, 0.0, dt, rp_j, rv_j):
        return -1
    for c in range(d):
        previous[c] = relative[c]
    speed_i, speed_j = norm_d_kernel(v_i), norm_d_kernel(v_j)
    unit_d_kernel(v_i, 0.0, line_i)
    unit_d_kernel(v_j, 0.0, line_j)
    step_i, step_j = a_i * dt, a_j * dt
    # timed_probe_from's closed forms, margins and answer, one step after the other (the same numbers)
    rest_i, rest_j = rest_steps_kernel(speed_i, step_i), rest_steps_kernel(speed_j, step_j)
    size = 1.0
    for c in range(d):
        size += abs(start_i[c])
    for c in range(d):
        size += abs(start_j[c])
    bound = closed_form_error_kernel(size, speed_i, speed_j, step_i, step_j, dt, steps)
    fails = False
    worst, worst_margin = 0, np.inf
    for k in range(1, steps + 1):
        travel_i = braking_travel_kernel(speed_i, step_i, k * 1.0, rest_i, dt)
        travel_j = braking_travel_kernel(speed_j, step_j, k * 1.0, rest_j, dt)
        for c in range(d):
            relative[c] = (start_j[c] - start_i[c]) + line_j[c] * travel_j - line_i[c] * travel_i
        margin = _origin_gap_d(origin, previous, relative) - timed_braking_clearance_kernel(
            gap, a_i, a_j, dt, tube_kernel(k * dt, speed_j, a_j, dt, rp_j, rv_j))
        fails |= margin + tube_kernel(k * dt, speed_i, a_i, dt, 0.0, 0.0) < -bound
        if margin < worst_margin:
            worst, worst_margin = k, margin
        for c in range(d):
            previous[c] = relative[c]
    return -1 if fails else worst


for _name in ("braked_d_kernel", "timed_pass_d_kernel", "timed_probe_d_kernel"):
    globals()[_name] = _jit(globals()[_name])


def timed_certain_d_kernel(p_i, v_i, a_i, p_j, v_j, a_j, rp_j, rv_j, dt, d_min, slack):  # pragma: no cover - compiled
    """:func:`timed_certain_kernel` in D dimensions: the same bound (dimension-free) on real vectors."""
    if a_j == 0.0:
        return False
    d = p_i.size
    work = np.zeros((7, d))
    start_i, start_j, end_i, end_j, line_i, line_j, origin = work[0], work[1], work[2], work[3], work[4], work[5], work[6]
    coast_end_d_kernel(p_i, v_i, dt, start_i)
    coast_end_d_kernel(p_j, v_j, dt, start_j)
    for c in range(d):
        end_i[c] = p_j[c] - p_i[c]
        end_j[c] = start_j[c] - start_i[c]
    shift = a_i * (0.5 * dt * dt)
    if _origin_gap_d(origin, end_i, end_j) < timed_during_kernel(d_min + slack, a_j, a_i, dt, rp_j, rv_j) + shift + (
            CERTAIN_MARGIN):
        return False
    speed_i, speed_j = norm_d_kernel(v_i), norm_d_kernel(v_j)
    coast_i, spread = certain_spread_kernel(speed_i, a_i, dt)
    clear = timed_braking_clearance_kernel(d_min + slack, a_i, a_j, dt, tube_kernel(np.inf, speed_j, a_j, dt, rp_j, rv_j))
    unit_d_kernel(v_i, 0.0, line_i)
    unit_d_kernel(v_j, 0.0, line_j)
    stop_j = stopping_length_kernel(speed_j, a_j, dt)
    for c in range(d):
        end_i[c] = start_i[c] + line_i[c] * coast_i
        end_j[c] = start_j[c] + line_j[c] * stop_j
    return segment_distance_d_kernel(start_i, end_i, start_j, end_j) >= clear + shift + spread + CERTAIN_MARGIN


timed_certain_d_kernel = _jit(timed_certain_d_kernel)


def gu_norm_d(vector, out):  # pragma: no cover - compiled
    out[0] = norm_d_kernel(vector)


def gu_dot_d(a, b, out):  # pragma: no cover - compiled
    out[0] = dot_d_kernel(a, b)


def gu_segment_distance_d(a, b, c, e, out):  # pragma: no cover - compiled
    out[0] = segment_distance_d_kernel(a, b, c, e)


def gu_cost_d(candidate, desired, out):  # pragma: no cover - compiled
    out[0] = cost_d_kernel(candidate, desired)


def gu_recovers_d(away_from, velocity, a_max, inputs, src_first, dt, recover_speed, slack, out):  # pragma: no cover
    out[0] = recovers_d_kernel(away_from, velocity, a_max, inputs, src_first, dt, recover_speed, slack)


def gu_separates_d(position, inputs, near, far, blur, slack, out):  # pragma: no cover - compiled
    out[0] = separates_d_kernel(position, inputs, near, far, blur, slack)


def gu_cone_separates_d(position, velocity, inputs, dt, near, far, blur, slack, out):  # pragma: no cover - compiled
    out[0] = cone_separates_d_kernel(position, velocity, inputs, dt, near, far, blur, slack)


def gu_timed_pass_d(p_i, v_i, a_i, p_j, v_j, a_j, rp_j, rv_j, u, dt, d_min, slack, steps, probe, out):  # pragma: no cover
    out[0] = timed_pass_d_kernel(p_i, v_i, a_i, p_j, v_j, a_j, rp_j, rv_j, u, dt, d_min, slack, steps, probe)


def gu_timed_probe_d(p_i, v_i, a_i, p_j, v_j, a_j, rp_j, rv_j, dt, d_min, slack, steps, out):  # pragma: no cover
    out[0] = timed_probe_d_kernel(p_i, v_i, a_i, p_j, v_j, a_j, rp_j, rv_j, dt, d_min, slack, steps)


#: The D-dimensional primitives that shield.robust.primitives.SPACE exposes to numpy as generalized ufuncs: name ->
#: (the function: a vector kernel itself, or its gu_ wrapper for a scalar result; the numba signature; the layout).
_V = "float64[:]"
PRIMITIVES_D = {
    "modulus": ("gu_norm_d", f"void({_V}, {_V})", "(d)->()"),
    "along": ("gu_dot_d", f"void({_V}, {_V}, {_V})", "(d),(d)->()"),
    "segment_distance": ("gu_segment_distance_d", f"void({_V}, {_V}, {_V}, {_V}, {_V})", "(d),(d),(d),(d)->()"),
    "cost": ("gu_cost_d", f"void({_V}, {_V}, {_V})", "(d),(d)->()"),
    "recovers": ("gu_recovers_d", f"void({_V}, {_V}, float64, {_V}, boolean, float64, float64, float64, boolean[:])",
                 "(d),(d),(),(d),(),(),(),()->()"),
    "segment_end": ("segment_end_d_kernel", f"void({_V}, {_V}, float64, {_V})", "(d),(d),()->(d)"),
    "coast_end": ("coast_end_d_kernel", f"void({_V}, {_V}, float64, {_V})", "(d),(d),()->(d)"),
    "step_end": ("step_end_d_kernel", f"void({_V}, {_V}, float64, {_V})", "(d),(d),()->(d)"),
    "step_stop": ("step_stop_d_kernel", f"void({_V}, {_V}, {_V}, float64, float64, {_V})", "(d),(d),(d),(),()->(d)"),
    "limited": ("limited_d_kernel", f"void({_V}, {_V}, float64, float64, float64, {_V})", "(d),(d),(),(),()->(d)"),
    "brake": ("brake_d_kernel", f"void({_V}, float64, float64, {_V})", "(d),(),()->(d)"),
    "limited_box": ("limited_box_d_kernel", f"void({_V}, {_V}, float64, float64, float64, float64, {_V})",
                    "(d),(d),(),(),(),()->(d)"),
    "unit": ("unit_d_kernel", f"void({_V}, float64, {_V})", "(d),()->(d)"),
    "push": ("push_d_kernel", f"void({_V}, {_V})", "(d)->(d)"),
    "scaled": ("scaled_d_kernel", f"void(float64, {_V}, {_V})", "(),(d)->(d)"),
    "turned": ("turned_d_kernel", f"void(float64, {_V}, {_V}, {_V})", "(),(d),(c)->(d)"),
    # The separating rules (options separate and separate_moving), and the end of a non-cooperative vehicle's ray.
    "ray_end": ("ray_end_d_kernel", f"void({_V}, {_V}, float64, {_V})", "(d),(d),()->(d)"),
    "separates": ("gu_separates_d", f"void({_V}, {_V}, {_V}, {_V}, float64, float64, boolean[:])",
                  "(d),(d),(d),(d),(),()->()"),
    "cone_separates": ("gu_cone_separates_d", f"void({_V}, {_V}, {_V}, float64, {_V}, {_V}, float64, float64, "
                       "boolean[:])", "(d),(d),(d),(),(d),(d),(),()->()"),
    # The timed certificate's test of one input against one neighbour, and its probe (shield.robust.timed).
    "timed_pass": ("gu_timed_pass_d", f"void({_V}, {_V}, float64, {_V}, {_V}, float64, float64, float64, {_V}, "
                   "float64, float64, float64, int64, int64, boolean[:])",
                   "(d),(d),(),(d),(d),(),(),(),(d),(),(),(),(),()->()"),
    "timed_probe": ("gu_timed_probe_d", f"void({_V}, {_V}, float64, {_V}, {_V}, float64, float64, float64, float64, "
                    "float64, float64, int64, int64[:])", "(d),(d),(),(d),(d),(),(),(),(),(),(),()->()"),
}


def _candidate_pairs_d(position, reach, batch, d_min):  # pragma: no cover - compiled
    # shield.robust.stopping.candidate_pairs in D dimensions: the planar sweep on the horizontal projection (a pair
    # within reach in space is within reach in the plane: hypot over x, y is at most hypot over x, y, z), then the
    # test in space.
    flat = np.empty(position.shape[0], dtype=np.complex128)
    for i in range(position.shape[0]):
        flat[i] = complex(position[i, 0], position[i, 1])
    k, l = _candidate_pairs(flat, reach, batch, d_min)
    keep = np.empty(k.size, dtype=np.bool_)
    difference = np.empty(position.shape[1])
    for p in range(k.size):
        for c in range(position.shape[1]):
            difference[c] = position[k[p], c] - position[l[p], c]
        keep[p] = norm_d_kernel(difference) < d_min + reach[k[p]] + reach[l[p]]
    return k[keep], l[keep]


_candidate_pairs_d = _jit(_candidate_pairs_d)


def candidate_pairs_d(position: np.ndarray, reach: np.ndarray, batch: np.ndarray | None, d_min: float):
    """:func:`shield.robust.stopping.candidate_pairs` for ``(M, D)`` real positions, compiled."""
    batch = np.zeros(0, dtype=np.int64) if batch is None else np.ascontiguousarray(batch, dtype=np.int64)
    return _candidate_pairs_d(np.ascontiguousarray(position, dtype=float), np.ascontiguousarray(reach, dtype=float),
                              batch, float(d_min))


# Space's own steps: rows of (M, D) real arrays, the D-dimensional kernels above (writing into scratch vectors;
# compiled where _by_points calls them, inlined).


def _ends_d(i, position, velocity, length, dt, corridor_end, coast_end):  # pragma: no cover - compiled
    segment_end_d_kernel(position[i], velocity[i], length, corridor_end[i])
    coast_end_d_kernel(position[i], velocity[i], dt, coast_end[i])


def _apart_d(position, j, o, work):  # pragma: no cover - compiled
    for c in range(position.shape[1]):
        work[0, c] = position[j, c] - position[o, c]
    return norm_d_kernel(work[0])


def _stop_gap_d(i, j, position, velocity, speed, a_max, dt, work):  # pragma: no cover - compiled
    segment_end_d_kernel(position[i], velocity[i], stopping_length_kernel(speed[i], a_max[i], dt), work[0])
    segment_end_d_kernel(position[j], velocity[j], stopping_length_kernel(speed[j], a_max[j], dt), work[1])
    return segment_distance_d_kernel(position[i], work[0], position[j], work[1])


def _closing_d(i, j, position, velocity, slack, work):  # pragma: no cover - compiled
    for c in range(position.shape[1]):
        work[0, c] = position[i, c] - position[j, c]
    unit_d_kernel(work[0], 0.0, work[1])
    return dot_d_kernel(velocity[i], work[1]) < -slack or dot_d_kernel(velocity[j], work[1]) > slack


def _by_points(plane, space, where: int, inline: bool = False):
    """One name for a step's planar function ``plane`` and its D-dimensional twin ``space`` (compiled, with the same
    parameters): the returned function calls ``plane`` where its argument number ``where`` holds complex points (a
    complex scalar or array) and ``space`` otherwise. Compiled loops pick one at compile time
    (numba's ``overload``, nothing left at run time; ``inline``: the function's body is inlined into the caller);
    plain Python (NUMBA_DISABLE_JIT=1) picks at each call."""
    plane_py, space_py = getattr(plane, "py_func", plane), getattr(space, "py_func", space)

    def by_points(*args):
        return (plane if np.iscomplexobj(args[where]) else space)(*args)

    def typed(*args):
        kind = args[where]
        return plane_py if isinstance(getattr(kind, "dtype", kind), numba.types.Complex) else space_py

    typed.__signature__ = inspect.signature(plane_py)  # numba checks the implementations' parameters against it
    # Not cached on their own (the loops that call them are, with them inside): an overload's compiled form has no
    # Python entry point, and cached under the name of a kernel's dispatcher (whose function it compiles again) it
    # would replace that dispatcher's cached form, which Python then calls (a segmentation fault).
    overload(by_points, inline="always" if inline else "never")(typed)
    return by_points


# The steps' small functions by one name each (_by_points), for the dimension-free steps above.
_modulus = _by_points(modulus_kernel, norm_d_kernel, 0)
_distance = _by_points(scalar_segment_distance, segment_distance_d_kernel, 0)
_search = _by_points(_candidate_pairs, _candidate_pairs_d, 0)
_ends = _by_points(_ends_plane, _ends_d, 1, inline=True)
_apart = _by_points(_apart_plane, _apart_d, 0, inline=True)
_stop_gap = _by_points(_stop_gap_plane, _stop_gap_d, 2, inline=True)
_closing = _by_points(_closing_plane, _closing_d, 2, inline=True)


def _over_kernels(loop, **kernels):
    """The compiled ``loop`` of this module run over other kernels: its code (one source) with the globals named in
    ``kernels`` replaced, as a function of its own (name ``_d`` appended), its machine code cached on disk as every
    kernel here (the replacements are this module's own functions, so an edit of any of them changes this file and
    invalidates the cache, as for the others). The timed certificate's loops in space: the planar loops over the D
    twins of the test and the probe, so that the planar loops' machine code stays what it was (not a dispatcher
    picking the kernels by the points' type inside them)."""
    function = getattr(loop, "py_func", loop)
    twin = types.FunctionType(function.__code__, {**function.__globals__, **kernels}, function.__name__ + "_d",
                              function.__defaults__, function.__closure__)
    twin.__qualname__ = function.__qualname__ + "_d"
    return twin if numba.config.DISABLE_JIT else _jit(twin)


_timed_certified_d = _over_kernels(_timed_certified, timed_pass_kernel=timed_pass_d_kernel)
def timed_neighbour_row_d(p_j, v_j, a_j, rp_j, rv_j, a_i, dt, d_min, slack, steps, probe, row):  # pragma: no cover
    # In space the choice keeps nothing of a pair (its rows have no entries): each test is timed_pass_d_kernel whole.
    return


def timed_pass_row_d(p_i, v_i, a_i, p_j, v_j, a_j, rp_j, rv_j, u, dt, d_min, slack, steps, probe, row):  # pragma: no cover
    # timed_pass_row in space: timed_pass_d_kernel itself (the row is empty, timed_neighbour_row_d)
    return timed_pass_d_kernel(p_i, v_i, a_i, p_j, v_j, a_j, rp_j, rv_j, u, dt, d_min, slack, steps, probe)


def timed_probe_from_d(p_i, v_i, a_i, p_j, v_j, a_j, rp_j, rv_j, dt, d_min, slack, steps, scratch):  # pragma: no cover
    # the screen's probe in space: timed_probe_d_kernel itself (no scratch)
    return timed_probe_d_kernel(p_i, v_i, a_i, p_j, v_j, a_j, rp_j, rv_j, dt, d_min, slack, steps)


def rough_probe_row_d(p_i, v_i, a_i, candidates, dt, probe, row, fails):  # pragma: no cover - compiled
    # In space the choice has no rough stage (the rows are empty): no candidate is failed here.
    fails[:] = False


timed_neighbour_row_d = _jit(timed_neighbour_row_d)
timed_pass_row_d = _jit(timed_pass_row_d)
timed_probe_from_d = _jit(timed_probe_from_d)
rough_probe_row_d = _jit(rough_probe_row_d)
_timed_screen_d = _over_kernels(_timed_screen, timed_neighbour_row=timed_neighbour_row_d,
                                timed_probe_from=timed_probe_from_d, timed_certain_kernel=timed_certain_d_kernel)
_timed_doom_d = _over_kernels(_timed_doom, rough_probe_row=rough_probe_row_d)
_timed_pick_d = _over_kernels(_timed_pick, timed_pass_row_exact=timed_pass_row_d)
_timed_choose_d = _over_kernels(_timed_choose, _timed_screen=_timed_screen_d, _timed_doom=_timed_doom_d,
                                _timed_pick=_timed_pick_d, NEIGHBOUR_PARTS=0)


def _law_d(position, velocity, steer, a_max, v_max, n, d_min, dt, aim, keep_moving, creep_speed,
           recover_speed, fan, slack, owners, blur, rho_speed, grounded, ground, separate,
           separate_moving, free, v_max_z):  # pragma: no cover - compiled
    # _law in D dimensions: the same steps, comparisons and order on (M, D) real arrays, every number from the
    # D-dimensional primitives above (as shield.robust.stopping computes it with their generalized ufuncs). `aim` is
    # the right-of-way aim's coefficients in the heading's frame (turned_d_kernel), `fan` the (F, 3) candidates'.
    # With `grounded`, every vehicle also keeps the ground plane z >= `ground` (ground_clear_kernel; recovery:
    # ground_recovering_kernel), and the candidates end with the climb a (0, 0, 1).
    # separate, separate_moving: the options, as in _law (separates_d_kernel at rest, cone_separates_d_kernel for every
    # vehicle; shield.separation, "In D dimensions"). free: the non-cooperative mask (empty: none), as in _law
    # (ray_end_d_kernel, ray_length_d). v_max_z: the env's vertical speed limit (< 0: none): the candidates are limited
    # by the cylinder (limited_box_d_kernel) instead of the ball.
    #
    # Kept separate from _law (what is not one source with it, and why):
    # * the vector arithmetic: the small per-loop functions (_ends_*, _apart_*, _stop_gap_*, _closing_*) and the
    #   candidate table below (heading, aim, fan, escape, speed limit, cost). The planar loop computes them with the
    #   complex kernels, which return their results; this one with the D-dimensional kernels, which write into
    #   scratch vectors. Run at D = 2 those give the planar bits but for the rotation: the planar aim and fan are
    #   complex products (scaled_kernel: factor heading turn), the D-dimensional ones a formula in the heading's
    #   frame (turned_d_kernel), which rounds otherwise (tests/test_robust_three_d.py,
    #   test_at_dim_two_the_space_primitives_give_the_planar_bits). Running the planar loop through this one would
    #   change the dim-2 bits, so the two tables stay two.
    # * the certificate's test of one input (`passes` below, `certified` and `passes` in _law), the override loop and
    #   the choice among the ranked candidates: the loops' innermost code. Written once as compiled functions shared
    #   by both loops (numba's inline="always", the kernels picked by _by_points) they gave the same bits, but the
    #   planar loop took 1.6 to 2 times as long on a random N = 200 scene (minimum of 30 calls, 1.8 ms against 0.9 ms,
    #   2026-12-24, on a shared 2-core machine); as closures in each loop they cost what they did.
    # * the ground plane (h-ground): space's alone, so in this loop only, where and as _law_d had it before the steps
    #   were shared: the vehicles that recover from the ground (after the pairs' recovery), their test in `passes`,
    #   the override loop's condition, and the climb column after the escape. The shared ranking (_ranked) skips the
    #   escape column where it is not filled (the planar loop's is its last, skipped as before).
    m, d = position.shape
    result = steer.copy()
    active = np.zeros(m, dtype=np.bool_)
    threats = np.zeros(m, dtype=np.int64)
    corridor_end = np.empty((m, d))
    coast_end = np.empty((m, d))
    speed, length, rho = _motion(position, velocity, a_max, rho_speed, dt, corridor_end, coast_end)
    if n < 2 and not grounded:
        empty = np.zeros(0, dtype=np.int64)
        return result, active, threats, empty, empty
    work = np.empty((2, d))  # scratch vectors of the steps above
    pair_reach = length + rho
    if free.size:
        ray = ray_length_d(position, pair_reach, d_min)
        for i in range(m):
            if free[i]:
                rho[i] = 0.0
                pair_reach[i] = ray
                ray_end_d_kernel(position[i], velocity[i], ray, corridor_end[i])
    k_all, l_all = _reach_pairs(position, pair_reach, blur, owners, n, d_min, work)
    tk, tl, gap = _threat_pairs(k_all, l_all, position, corridor_end, rho, blur, d_min)
    if tk.size == 0 and not grounded:
        return result, active, threats, tk, tl
    src, dst, coast_gap, coast_end_gap, during, after, reach = _directed_pairs(
        tk, tl, position, coast_end, corridor_end, a_max, rho, blur, d_min, slack, dt)
    if free.size:
        for p in range(src.size):
            if free[dst[p]]:  # a non-cooperative j stays on its ray: no a_j dt^2 / 2 during the step
                during[p] = during_kernel(d_min + slack, 0.0, a_max[src[p]], dt)
    recovering = _recovering(tk, tl, gap, position, velocity, speed, a_max, blur, d_min, slack, dt, work)
    # The ground (docs/robust-law.md, "The ground plane"): the vehicles whose stopping segment dips below it recover.
    up = np.zeros(d)
    up[d - 1] = 1.0
    grounding = np.zeros(m, dtype=np.bool_)
    if grounded:
        for i in range(m):
            segment_end_d_kernel(position[i], velocity[i], stopping_length_kernel(speed[i], a_max[i], dt), work[0])
            grounding[i] = ground_recovering_kernel(position[i, d - 1], work[0, d - 1], velocity[i, d - 1], ground,
                                                    slack)
    first, mine, threats = _by_vehicle(src, m)
    # With separate (at rest: every component of the velocity exactly 0) or separate_moving (every vehicle), a vehicle
    # may also take an input that separates it from a threat's believed stopping segment [p_j, stop_end_j], as in _law.
    separating = separate or separate_moving
    at_rest = np.zeros(m, dtype=np.bool_)
    stop_end = np.empty((m if separating else 0, d))
    if separating:
        for i in range(m):
            still = True
            for c in range(d):
                still = still and velocity[i, c] == 0.0
            at_rest[i] = separate_moving or still
            segment_end_d_kernel(position[i], velocity[i], stopping_length_kernel(speed[i], a_max[i], dt), stop_end[i])
    blurred = blur.size > 0
    middle = np.empty(d)
    end = np.empty(d)
    away = np.empty(d)

    def passes(i, inputs):
        """Whether vehicle i's input `inputs` passes against every threat (_law's `passes` and `certified`)."""
        step_end_d_kernel(coast_end[i], inputs, dt, middle)
        step_stop_d_kernel(middle, velocity[i], inputs, a_max[i], dt, end)
        if grounded:
            if grounding[i]:
                if not recovers_d_kernel(up, velocity[i], a_max[i], inputs, True, dt, recover_speed, slack):
                    return False
            elif not ground_clear_kernel(position[i, d - 1], velocity[i, d - 1], inputs[d - 1], middle[d - 1],
                                         end[d - 1], dt, ground + slack):
                return False
        for q in range(first[i], first[i + 1]):
            p = mine[q]
            j = dst[p]
            if recovering[p]:
                for c in range(d):
                    away[c] = position[i, c] - position[j, c]
                if not recovers_d_kernel(away, velocity[i], a_max[i], inputs, i < j, dt, recover_speed, slack):
                    return False
                continue
            if at_rest[i]:  # _law's `separates`
                margin = blur[j] if blurred else 0.0
                if separate_moving:
                    if cone_separates_d_kernel(position[i], velocity[i], inputs, dt, position[j], stop_end[j], margin,
                                               slack):
                        continue
                elif separates_d_kernel(position[i], inputs, position[j], stop_end[j], margin, slack):
                    continue
            if segment_distance_d_kernel(middle, end, position[j], corridor_end[j]) < after[p]:
                return False
            if coast_gap[p] - reach[p] >= during[p]:
                continue
            if coast_gap[p] + reach[p] < during[p]:
                return False
            if segment_distance_d_kernel(position[i], middle, position[j], corridor_end[j]) < during[p]:
                return False
        return True

    deciding = np.ones(m, dtype=np.bool_)
    if owners.size:
        deciding[:] = False
        deciding[owners] = True
    if free.size:
        deciding &= ~free  # a non-cooperative vehicle flies its nominal
    any_active = False
    for i in range(m):
        if not deciding[i] or (first[i] == first[i + 1] and not grounded):
            continue
        active[i] = not passes(i, steer[i])
        if creep_speed > 0.0 and speed[i] < creep_speed and first[i] < first[i + 1]:
            active[i] = True
        any_active |= active[i]
    if not any_active:
        return result, active, threats, tk, tl

    escape = fan.shape[0] + 4  # desired, fan, half the input, coasting, braking, escape, (with the ground) climb
    columns = escape + 2 if grounded else escape + 1
    candidates = np.empty((columns, d))
    cost = np.empty(columns)
    order = np.empty(columns, dtype=np.int64)
    brake = np.empty(d)
    heading = np.empty(d)
    desired = np.empty(d)
    push = np.empty(d)
    term = np.empty(d)
    for i in range(m):
        if not active[i]:
            continue
        a = a_max[i]
        brake_d_kernel(velocity[i], a, dt, brake)
        blocked, rescuing = _blocked(i, first, mine, recovering, coast_gap, coast_end_gap, reach, during, after)
        if blocked and not at_rest[i]:  # a vehicle that may separate may still do so
            result[i] = brake
            continue
        base = steer[i]
        unit_d_kernel(base, 1e-6 * a, heading)
        if norm_d_kernel(base) <= 1e-6 * a:  # no input: along the velocity, else away from the threats, else +x
            if norm_d_kernel(velocity[i]) <= 1e-9:
                push[:] = 0.0
                for q in range(first[i], first[i + 1]):
                    for c in range(d):
                        away[c] = position[i, c] - position[dst[mine[q]], c]
                    push_d_kernel(away, term)
                    for c in range(d):
                        push[c] += term[c]
                if norm_d_kernel(push) <= 1e-12:
                    heading[:] = 0.0
                    heading[0] = 1.0
                else:
                    unit_d_kernel(push, 1e-12, heading)
            else:
                unit_d_kernel(velocity[i], 1e-9, heading)
        turned_d_kernel(a, heading, aim, desired)
        if rescuing:
            desired[:] = base
            push[:] = 0.0
            for q in range(first[i], first[i + 1]):
                if recovering[mine[q]]:
                    for c in range(d):
                        away[c] = position[i, c] - position[dst[mine[q]], c]
                    push_d_kernel(away, term)
                    for c in range(d):
                        push[c] += term[c]
            if norm_d_kernel(push) <= 1e-300:
                candidates[escape] = brake
            else:
                unit_d_kernel(push, 1e-300, term)
                scaled_d_kernel(a, term, candidates[escape])
        if grounded:
            scaled_d_kernel(a, up, candidates[escape + 1])
            if grounding[i]:  # recovering from the ground: least change, as a recovering pair
                desired[:] = base
        candidates[0] = desired
        for c in range(fan.shape[0]):
            turned_d_kernel(a, heading, fan[c], candidates[1 + c])
        scaled_d_kernel(0.5, base, candidates[1 + fan.shape[0]])
        candidates[2 + fan.shape[0]] = 0.0
        candidates[3 + fan.shape[0]] = brake
        for c in range(columns):
            if c == escape and not rescuing:
                continue
            if v_max_z >= 0.0:
                limited_box_d_kernel(velocity[i], candidates[c], v_max[i], v_max_z, a, dt, term)
            else:
                limited_d_kernel(velocity[i], candidates[c], v_max[i], a, dt, term)
            candidates[c] = term
            cost[c] = cost_d_kernel(candidates[c], desired)
        used = _ranked(cost, columns, -1 if rescuing else escape, 2 + fan.shape[0], keep_moving, a, order)
        chosen = -1
        best = 0.0
        for rank in range(used):
            c = order[rank]
            if chosen >= 0 and not tied_kernel(cost[c], best, a):
                break
            if (chosen < 0 or preferred_kernel(c, chosen, i % n)) and passes(i, candidates[c]):
                if chosen < 0:
                    best = cost[c]
                chosen = c
        result[i] = brake if chosen < 0 else candidates[chosen]
    return result, active, threats, tk, tl


_law_d = _jit(_law_d)


def compiled_law_d(position, velocity, steer, a_max, v_max, n: int, *, d_min: float, dt: float, aim: np.ndarray,
                   keep_moving: bool, creep_speed: float, recover_speed: float, fan: np.ndarray, slack: float,
                   owners=None, blur=None, rho_speed=None, ground=None, separate: bool = False,
                   separate_moving: bool = False, free=None, v_max_z=None):
    """:func:`compiled_law` for ``(M, D)`` real arrays (docs/robust-law.md, "In D dimensions").

    Args:
        position, velocity, steer: ``(M, D)`` m, m/s, m/s^2.
        aim: ``(3,)`` the right-of-way aim's coefficients in the heading's frame
            (:func:`shield.robust.options.aim_coefficients`); fan: ``(F, 3)`` the candidates'
            (``shield.robust.options.FAN_SPACE``).
        ground: the altitude of the ground plane every vehicle keeps, m, or None (docs/robust-law.md, "The ground
            plane").
        separate, separate_moving: the law's options (:func:`separates_d_kernel`, :func:`cone_separates_d_kernel`;
            :mod:`shield.separation`, "In D dimensions").
        free: the non-cooperative mask ``(M,)`` or None (:func:`ray_end_d_kernel`, :func:`ray_length_d`).
        v_max_z: the env's vertical speed limit, m/s, or None (:func:`limited_box_d_kernel`).
        The others as :func:`compiled_law`.

    Returns:
        ``(result (M, D), active, threats, k, l)``.
    """
    limit = np.full(position.shape[0], -1.0) if v_max is None else np.broadcast_to(
        np.asarray(v_max, dtype=float), position.shape[:1]).astype(float)
    return _law_d(np.ascontiguousarray(position, dtype=float), np.ascontiguousarray(velocity, dtype=float),
                  np.ascontiguousarray(steer, dtype=float), _flat(a_max, float), limit, int(n),
                  float(d_min), float(dt), np.ascontiguousarray(aim, dtype=float), bool(keep_moving),
                  float(creep_speed), float(recover_speed), np.ascontiguousarray(fan, dtype=float), float(slack),
                  _flat(owners, np.int64), _flat(blur, float), _flat(rho_speed, float), ground is not None,
                  0.0 if ground is None else float(ground), bool(separate), bool(separate_moving),
                  _flat(free, np.bool_), -1.0 if v_max_z is None else float(v_max_z))
