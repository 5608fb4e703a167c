"""Discrete-time margin for the paper's avoid sets (Sec. III, last paragraphs; docs/paper-notes.md
section 4).

The paper grows ``d_min`` by ``v_ij * dt`` (Sec. III) to account for the boundary being
crossed by up to one step before it is detected. That is not enough in a sampled-data
loop: during the step in which the crossing happens, both vehicles still apply their
*nominal* accelerations, which can point straight at each other.

Derivation (our correction of the paper). Let the relative state at sample ``k`` lie
outside ``A(d_min + m)``, the avoid set for the grown keepout radius. During the step the
relative acceleration is anything with ``|a_rel| <= a_bar`` (``a_bar = a_i + a_j``). The
worst case is head-on, where the avoid set reaches at most ``y = d + v^2 / (2 alpha)``, the
stopping distance (exactly that while ``v^2 <= 2 d alpha``; lower beyond, where swerving
beats braking: docs/paper-notes.md section 3). After one step

* the distance has shrunk by at most ``v dt + a_bar dt^2 / 2``;
* the relative speed has grown to at most ``v + a_bar dt``, so the stopping distance has
  grown by at most ``((v + a_bar dt)^2 - v^2) / (2 alpha)``.

For the state at ``k + 1`` to lie outside ``A(d_min)`` (from where the evasion manoeuvre,
held constant over each step, still keeps ``|p(t)| >= d_min`` for all continuous ``t``),
it suffices that

    m = v dt + a_bar dt^2 / 2 + ((v + a_bar dt)^2 - v^2) / (2 alpha).

The first term is the paper's ``v_ij dt``; the rest is the one step of worst-case relative
acceleration that docs/paper-notes.md section 4 shows to be missing. The same bound also keeps the
continuous-time distance during the nominal step above ``d_min``, since the distance can
shrink by at most ``v dt + a_bar dt^2 / 2 <= m`` within it.
"""

from __future__ import annotations

import numpy as np


def sampled_data_margin(
    relative_speed: np.ndarray,
    relative_acceleration_bound: np.ndarray | float,
    alpha: np.ndarray | float,
    dt: float,
) -> np.ndarray:
    """Keepout growth ``m`` for a sampled loop with period ``dt`` (see the module docstring).

    Args:
        relative_speed: ``(...)`` current relative speed ``v_ij``, m/s.
        relative_acceleration_bound: ``a_bar``, the largest relative acceleration the nominal
            controllers can produce in one step (``a_i + a_j``), m/s^2.
        alpha: relative acceleration authority of the evasion manoeuvre, m/s^2 (> 0).
        dt: control period, s.

    Returns:
        ``(...)`` margin, m, to add to ``d_min``.
    """
    v = np.asarray(relative_speed, dtype=float)
    a_bar = np.asarray(relative_acceleration_bound, dtype=float)
    grown_speed = v + a_bar * dt
    return v * dt + 0.5 * a_bar * dt**2 + (grown_speed**2 - v**2) / (2.0 * np.asarray(alpha, dtype=float))
