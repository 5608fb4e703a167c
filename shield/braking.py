"""The sampled braking and the headings both certificates of the robust law share
(:mod:`shield.robust`, stopping; :mod:`shield.timed`, timed).

Kept apart from :mod:`shield.robust` so that :mod:`shield.timed`, which that law calls for
``certificate="timed"``, uses them without importing it back. Each formula is one of the robust law's scalar
primitives (:mod:`shield.robust_compiled`), called through its ufunc (:data:`shield.segments.PRIMITIVE`), so that
the numpy and the compiled engines round alike.
"""

from __future__ import annotations

import numpy as np

from shield.segments import PRIMITIVE


def stopping_length(speed: np.ndarray, a_max: np.ndarray, dt: float) -> np.ndarray:
    """Length of the sampled braking path from ``speed``, m (see :mod:`shield.robust`'s docstring)."""
    return PRIMITIVE["stopping_length"](speed, a_max, dt)


def uncertainty_radius(speed: np.ndarray, a_max: np.ndarray, dt: float) -> np.ndarray:
    """``rho``: how far one unknown step then braking can stray from the corridor, m."""
    return PRIMITIVE["rho"](speed, a_max, dt)


def direction(vectors: np.ndarray, threshold):
    """Unit complex ``vectors``, and where ``|vectors| <= threshold`` (those are left unscaled)."""
    return PRIMITIVE["unit"](vectors, threshold), PRIMITIVE["modulus"](vectors) <= threshold


def repulsion(owner, src, dst, position, size: int) -> np.ndarray:
    """Per owner, the sum over its pairs of ``(p_src - p_dst) / |p_src - p_dst|^2``."""
    push = np.zeros(size, dtype=complex)
    np.add.at(push, owner, PRIMITIVE["push"](position[src] - position[dst]))  # in pair order, as the compiled loop
    return push


def right_of_way_heading(base, a, velocity, vehicles, owner, src, dst, position) -> np.ndarray:
    """``(V,)`` unit complex: where each overriding vehicle ``vehicles[v]`` wants to go, the heading its right-of-way
    aim turns from: its input ``base`` (m/s^2; counted as none below ``1e-6 a``), else its velocity (at rest below
    1e-9 m/s), else away from its threats (the directed pairs ``src -> dst``, ``owner`` their row), else +x."""
    heading, missing = direction(base, 1e-6 * a)
    if np.count_nonzero(missing):
        along_velocity, still = direction(velocity[vehicles], 1e-9)
        away_from_threats, surrounded = direction(repulsion(owner, src, dst, position, vehicles.size), 1e-12)
        heading = np.where(missing, np.where(still, np.where(surrounded, 1.0, away_from_threats), along_velocity), heading)
    return heading


def recovery_accepts(away, velocity, a_max, inputs, first, dt: float, recover_speed: float, slack: float) -> np.ndarray:
    """Whether ``inputs`` move a vehicle away from a neighbour fast enough: the recovery rule of both certificates
    (:mod:`shield.robust`, "Recovery"; :mod:`shield.timed`, "Recovery").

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
    # bit of separation counts). The rule is robust_compiled.recovers_kernel's, as a ufunc, so that
    # both engines round it alike.
    columns = (slice(None),) + (None,) * (np.ndim(inputs) - 1)
    return PRIMITIVE["recovers"](np.asarray(away)[columns], np.asarray(velocity)[columns], np.asarray(a_max)[columns],
                                 inputs, np.asarray(first)[columns], dt, recover_speed, slack)
