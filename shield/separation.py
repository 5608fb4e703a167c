"""Separating while moving: the robust law's option ``separate_moving`` (issue 24; off by default).

The robust law's ``separate`` option lets a vehicle *at rest* take an input that moves it straight away from
everything a threat's stopping segment can be (:mod:`shield.robust`, "Separating from rest"). This module
widens that rule to a moving vehicle, so that a vehicle may keep moving where its in-step clearance (measured
from its current position, grown by the neighbour's blur on a received view) certifies no input.

**The motion cone.** Over one step vehicle i, at ``p`` with velocity ``v``, applies a constant input ``a``
(the speed limit of :func:`ca_env.dynamics.speed_limited` keeps the applied input constant over the step):
``x(t) - p = t (v + a t / 2)``, ``t in [0, dt]``, a positive multiple of a convex combination of ``v`` and
``v' = v + a dt``. Its new stopping segment runs from ``x(dt)`` along ``v'``. So every point ``x`` of its motion
over the step and of its new stopping segment has ``x - p`` in the convex cone spanned by the two
*generators* ``v`` and ``v'`` (those that are not zero).

**The test** (:func:`cone_separates`). Against a threat j whose believed stopping segment has the ends ``q1``,
``q2`` and lies within ``blur_j`` (Hausdorff, :func:`shield.robust.set_blur`; 0 for exact states) of j's true
one ``Sigma_j``: each nonzero generator ``g`` must have ``g . (p - q) >= |g| (blur_j + slack)`` for both ends
``q``. Each end of ``Sigma_j`` lies within ``blur_j`` of the believed end, and the condition is linear in ``q``,
so then ``g . (p - q) >= 0`` for every ``q`` of ``Sigma_j``; it is linear in ``g`` as well, so it holds for every
``x - p`` of the cone: ``(x - p) . (p - q) >= 0``. At rest (``v = 0``) the one generator is ``a dt``: the
``separate`` rule itself.

**Why it is safe.** Let ``S`` hold at the sample (every pair's stopping segments at least ``d_min`` apart,
:mod:`shield.robust`, "Why it is safe"). Pair by pair, whatever j does in the same step:

1. j applies an input certified against i (or i is no threat to j): j's certificate covers any one step of i
   with ``|a| <= a_max`` followed by braking, which i's motion is;
2. j brakes: j moves along ``Sigma_j`` and its new stopping segment lies inside ``Sigma_j``. The distance to
   ``Sigma_j`` is convex, with the subgradient ``(p - pi) / |p - pi|`` at ``p`` (``pi`` the nearest point of
   ``Sigma_j``), whose dot product with every ``x - p`` of the cone is ``>= 0``; so
   ``dist(x, Sigma_j) >= dist(p, Sigma_j) >= d_min`` for every point of i's motion and new stopping segment;
3. j separates from i by this rule too: ``p_j`` lies in ``Sigma_j`` and ``p_i`` in ``Sigma_i``, so
   ``(x_i - p_i) . (p_i - p_j) >= 0`` and ``(x_j - p_j) . (p_j - p_i) >= 0`` for all points of both motions and
   both new stopping segments, and ``|x_i - x_j| >= (x_i - x_j) . u >= |p_i - p_j| >= d_min`` with
   ``u = (p_i - p_j) / |p_i - p_j|``;
4. j recovers from i: never, since a pair recovers only when it is outside ``S`` for every state its sets
   allow, and the pair is in ``S``.

In every case the separation holds during the step and ``S`` holds at the next sample, so the law's argument
carries over (condition 7 of :func:`shield.robust.compensated_claim` names the option). The rule only adds
inputs to those a vehicle may take; which one it takes is the law's choice, unchanged.

**In D dimensions** (dim 3, issue 26; both engines, the stopping certificate). The argument above uses only dot
products, the triangle and Cauchy-Schwarz inequalities and the convexity of the Euclidean distance to a segment,
so it holds word for word in any D:

* *what stays dimension-free*: the motion over the step ``t (v + a t / 2)`` is a positive multiple of a convex
  combination of ``v`` and ``v' = v + a dt`` in any D (the input is constant over the step), so the motion cone is
  still the cone of the two generators, a planar wedge (or a ray) inside space; the test is linear in ``q`` and in
  ``g``, and ``Sigma_j`` within ``blur_j`` (Hausdorff) of the believed segment is a statement about balls; the
  subgradient of the distance to a convex set is ``(p - pi) / |p - pi|``; case 3 projects on the line through
  ``p_i`` and ``p_j``. Nothing in cases 1 to 4 names a coordinate. The rule at rest (``separate``) is the cone of
  the one generator ``a dt``: the half-space through ``p_i`` normal to ``u`` in place of the half-plane;
* *what changes*: only which input a vehicle takes, never whether an input is allowed. In the plane a vehicle's
  candidates are its heading turned by the fan's angles, so "sideways" is one of two perpendiculars, picked by
  the clockwise right-of-way rule. On the sphere the perpendiculars to a heading form a circle, and the law picks
  from a fixed set: the candidates of ``shield.robust.options.FAN_SPACE`` on the heading's frame
  (``shield.robust.compiled.turned_d_kernel``): the heading ``h``, its right ``r = h x z`` normalised (the planar
  rule's clockwise perpendicular for a level heading) and ``q = r x h`` (up from it). Where ``h`` is vertical
  within 1e-9 (``r`` undefined), ``r`` is ``+x`` for ``h`` up and ``-x`` for ``h`` down: a threshold on the
  heading, which the vehicle's own inputs set, and a sign, not a rounding error. A vehicle at rest with no nominal
  heads away from its threats (the sum of ``(p_i - p_j) / |p_i - p_j|^2``), else ``+x``. Ties between equally good
  candidates go by column and the vehicle's index (``shield.robust.compiled.preferred_kernel``) in both dimensions.
  So the choice is deterministic, and it is the same on both engines, bit for bit.

The D-dimensional test is :func:`shield.robust.compiled.cone_separates_d_kernel` (at rest
:func:`shield.robust.compiled.separates_d_kernel`): the planar kernels' operations with the dot product summed in
component order, so on 2-vectors they give the planar kernels' bits (tests/test_separation_three_d.py). The 3-D
loop (``shield.robust.compiled._law_d``) calls them compiled and the numpy engine through their generalized ufuncs
(:data:`shield.robust.primitives.SPACE`). Not covered in space as in the plane: non-cooperative vehicles. Under the
timed certificate (since 2026-12-24) the test also needs the vehicle at least ``d_min`` from the threat's whole
stopping segment, because that certificate's invariant does not give it (:mod:`shield.robust.timed`, "Separating
while moving").
"""

from __future__ import annotations

import numpy as np

from shield.robust.primitives import PRIMITIVE, SPACE


def cone_separates(position, velocity, inputs, dt: float, near, far, blur, slack: float) -> np.ndarray:
    """Whether the motion cone of vehicles under ``inputs`` points away from a threat's stopping segment
    (module docstring, "The test"): for complex points ``x + iy`` the law's primitive
    :func:`shield.robust.compiled.cone_separates_kernel` as a ufunc, for real ``(..., D)`` points
    :func:`shield.robust.compiled.cone_separates_d_kernel` as a generalized ufunc (module docstring, "In D
    dimensions"); both engines call the same functions.

    Args:
        position, velocity: the vehicle's exact state, m, m/s, broadcastable against ``inputs``: all complex, or
            all real with the points on the last axis.
        inputs: its candidate inputs as it flies them (speed limit applied), m/s^2.
        dt: control period, s.
        near, far: the two ends of the threat's believed stopping segment, m.
        blur: how far the threat's true stopping segment can lie from the believed one, m (0: exact).
        slack: floating-point slack, m.

    Returns:
        Bool of the broadcast shape (less the points' axis): every nonzero generator ``g`` of ``{v, v + a dt}`` has
        ``g . (p - q) >= |g| (blur + slack)`` for both ends ``q``, and one generator at least is nonzero.
    """
    if np.iscomplexobj(position):
        return PRIMITIVE["cone_separates"](position, velocity, inputs, dt, near, far, blur, slack)
    return SPACE["cone_separates"](*(np.asarray(points, dtype=float) for points in (position, velocity, inputs)), dt,
                                   np.asarray(near, dtype=float), np.asarray(far, dtype=float), blur, slack)
