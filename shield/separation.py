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
"""

from __future__ import annotations

import numpy as np

from shield.robust.primitives import PRIMITIVE


def cone_separates(position, velocity, inputs, dt: float, near, far, blur, slack: float) -> np.ndarray:
    """Whether the motion cone of vehicles under ``inputs`` points away from a threat's stopping segment
    (module docstring, "The test"), complex points ``x + iy``: the law's primitive
    :func:`shield.robust.compiled.cone_separates_kernel` as a ufunc, which both engines call.

    Args:
        position, velocity: the vehicle's exact state, m, m/s, broadcastable against ``inputs``.
        inputs: its candidate inputs as it flies them (speed limit applied), m/s^2.
        dt: control period, s.
        near, far: the two ends of the threat's believed stopping segment, m.
        blur: how far the threat's true stopping segment can lie from the believed one, m (0: exact).
        slack: floating-point slack, m.

    Returns:
        Bool of the broadcast shape: every nonzero generator ``g`` of ``{v, v + a dt}`` has
        ``g . (p - q) >= |g| (blur + slack)`` for both ends ``q``, and one generator at least is nonzero.
    """
    return PRIMITIVE["cone_separates"](position, velocity, inputs, dt, near, far, blur, slack)
