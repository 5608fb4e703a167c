"""Reference implementations for tests and validation (not used by any shield law).

Like ``pettingzoo.test``, this module ships with the package so that tests, the validation
report (``train/validate.py``) and users can check the laws against an independent oracle:

* :func:`min_distance_constant_acceleration`: the exact closest approach of a relative
  trajectory under constant acceleration (closed form over the roots of a cubic);
* :func:`brute_force_max_min_distance`: the best closest approach over *all* constant-direction
  relative accelerations of magnitude ``alpha``, by a dense angular grid plus refinement;
* :func:`brute_force_in_avoid_set`: the two-vehicle avoid set by that brute force. By eq. (13)
  the optimal evasion has a constant direction, so this is exact up to the grid resolution
  (docs/paper-notes.md section 2);
* :func:`coasting_starts`: starts where the non-cooperative vehicles coast at random
  velocities and every pair meets the robust law's invariant (the scenes of its
  non-cooperative claim, for tests and docs/conditions/noncoop_rays.py);
* :func:`robust_on_both_engines`: the robust law under its numpy and compiled engines, which must
  agree bit for bit.

They are slow (hundreds of trajectories per state) and meant for a few thousand states.
Conventions as in :mod:`shield.two_vehicle`: batch axes in front, planar vectors on the last
axis, relative quantities ``x_j - x_i``; m, m/s, m/s^2, rad.
"""

from __future__ import annotations

import numpy as np

from shield.geometry import EPS, norm
from shield.robust import robust_law

__all__ = ["brute_force_in_avoid_set", "brute_force_max_min_distance", "coasting_starts",
           "min_distance_constant_acceleration", "robust_on_both_engines"]


def _f(x) -> np.ndarray:
    return np.asarray(x, dtype=float)


def min_distance_constant_acceleration(relative_position, relative_velocity, acceleration, horizon=None):
    """Exact ``min_{0 <= t <= horizon} |p + v t + a t^2 / 2|`` (horizon None: ``t >= 0``).

    Candidates: ``t = 0``, the horizon, the real parts of the roots of the cubic
    ``d/dt |r|^2 / 2 = |a|^2/2 t^3 + 3/2 (v.a) t^2 + (|v|^2 + p.a) t + p.v`` (companion-matrix
    eigenvalues, batched) and the zero-acceleration stationary time ``-p.v/|v|^2``, all
    clipped to ``[0, horizon]``. Every candidate is a feasible time, and the minimiser is one
    of them, so the min over candidates is exact.

    Args:
        relative_position, relative_velocity, acceleration: ``(..., 2)``, broadcastable (m, m/s,
            m/s^2). horizon: s, scalar or ``(...)``, or None.

    Returns:
        ``(...)`` minimum distance, m.
    """
    p, v, a = np.broadcast_arrays(_f(relative_position), _f(relative_velocity), _f(acceleration))
    dot = lambda u, w: np.sum(u * w, axis=-1)  # noqa: E731
    aa, va, vv, pa, pv = dot(a, a), dot(v, a), dot(v, v), dot(p, a), dot(p, v)
    has_a = aa > EPS**2
    lead = np.where(has_a, 0.5 * aa, 1.0)
    coef = np.stack([1.5 * va, vv + pa, pv], axis=-1) / lead[..., None]  # monic t^3 + c2 t^2 + c1 t + c0
    coef = np.where(has_a[..., None], coef, 0.0)
    companion = np.zeros(p.shape[:-1] + (3, 3))
    companion[..., 0, :] = -coef
    companion[..., 1, 0] = companion[..., 2, 1] = 1.0
    roots = np.linalg.eigvals(companion).real if companion.size else np.zeros(p.shape[:-1] + (3,))
    t_lin = -pv / np.where(vv > EPS**2, vv, 1.0)
    t_max = np.inf if horizon is None else np.broadcast_to(_f(horizon), aa.shape)[..., None]
    t_end = np.zeros_like(aa) if horizon is None else np.broadcast_to(_f(horizon), aa.shape)
    t = np.concatenate([roots, t_lin[..., None], t_end[..., None], np.zeros_like(aa)[..., None]], axis=-1)
    t = np.clip(np.nan_to_num(t, nan=0.0, posinf=0.0, neginf=0.0), 0.0, t_max)[..., None]
    r = p[..., None, :] + v[..., None, :] * t + 0.5 * a[..., None, :] * t * t
    return norm(r).min(axis=-1)


def brute_force_max_min_distance(relative_position, relative_velocity, alpha, n_directions: int = 720,
                                 refine_iterations: int = 40) -> np.ndarray:
    """``max_theta min_{t>=0} |p(t)|`` over constant relative accelerations ``alpha (cos, sin)``.

    Dense grid of ``n_directions`` angles, then golden-section refinement within one grid
    step of the best angle. Validation only. Shapes: ``(..., 2)`` inputs -> ``(...)`` m.
    """
    p, v = np.broadcast_arrays(_f(relative_position), _f(relative_velocity))
    alpha = np.broadcast_to(_f(alpha), p.shape[:-1])

    def value(theta):  # theta (..., m) -> (..., m)
        acc = alpha[..., None, None] * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
        return min_distance_constant_acceleration(p[..., None, :], v[..., None, :], acc)

    step = 2.0 * np.pi / n_directions
    grid = value(np.broadcast_to(np.arange(n_directions) * step, p.shape[:-1] + (n_directions,)))
    best = np.take_along_axis(grid, grid.argmax(axis=-1)[..., None], -1)[..., 0]
    centre = grid.argmax(axis=-1) * step
    g = (np.sqrt(5.0) - 1.0) / 2.0
    lo, hi = centre - step, centre + step
    c, d = hi - g * (hi - lo), lo + g * (hi - lo)
    fc, fd = value(c[..., None])[..., 0], value(d[..., None])[..., 0]
    for _ in range(refine_iterations):
        left = fc > fd  # maximum in [lo, d]
        hi, lo = np.where(left, d, hi), np.where(left, lo, c)
        new = np.where(left, hi - g * (hi - lo), lo + g * (hi - lo))
        f_new = value(new[..., None])[..., 0]
        c, d, fc, fd = (np.where(left, new, d), np.where(left, c, new),
                        np.where(left, f_new, fd), np.where(left, fc, f_new))
    return np.maximum(best, np.maximum(fc, fd))


def brute_force_in_avoid_set(relative_position, relative_velocity, d_min, alpha, n_directions: int = 720):
    """Reference avoid-set test: True iff no constant-direction relative acceleration of magnitude
    ``alpha`` keeps ``min_{t>=0} |p(t)| >= d_min`` (exact by eq. (13), docs/paper-notes.md section 2).

    Shapes: ``(..., 2)`` inputs, ``d_min``/``alpha`` broadcast -> ``(...)`` bool. Validation only.
    """
    return brute_force_max_min_distance(relative_position, relative_velocity, alpha, n_directions) < _f(d_min)


def coasting_starts(config, seeds, rng, moving: bool = True) -> dict:
    """Reset options for a batch: the scenario's positions, the non-cooperative vehicles coasting.

    Each non-cooperative vehicle (``config.non_cooperative_mask``) gets a random velocity
    (direction uniform, speed uniform on 0.5-2 m/s), redrawn until the start meets
    :func:`shield.robust.certified_start` with that mask; the others start at rest.

    Args:
        config: an ``EnvConfig`` with ``non_cooperative`` set.
        seeds: the reset seeds, one per batch row.
        rng: ``numpy.random.Generator`` for the velocities.
        moving: False leaves every vehicle at rest (static non-cooperative obstacles).

    Returns:
        ``{"positions": (B, N, D) m, "velocities": (B, N, D) m/s}`` (D the config's dim; in space the directions
        uniform on the sphere).

    Raises:
        ValueError: no certified start in 1000 draws for some seed.
    """
    from ca_env.core import SwarmCore
    from shield.robust import certified_start

    free = config.non_cooperative_mask
    core = SwarmCore(config, batch_size=len(seeds))
    core.reset(seeds=seeds)
    dim = core.positions.shape[-1]
    velocities = np.zeros((len(seeds), config.n_agents, dim))
    for b in range(len(seeds) if moving else 0):
        for _ in range(1000):
            if dim == 2:
                angle, speed = rng.uniform(0, 2 * np.pi, free.sum()), rng.uniform(0.5, 2.0, free.sum())
                direction = np.stack([np.cos(angle), np.sin(angle)], -1)
            else:  # uniform on the sphere
                direction = rng.normal(size=(free.sum(), dim))
                direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
                speed = rng.uniform(0.5, 2.0, free.sum())
            v = np.zeros((config.n_agents, dim))
            v[free] = direction * speed[:, None]
            if certified_start(core.positions[b], v, d_min=config.d_min, a_max=core.a_max[b], dt=config.dt,
                               non_cooperative=free).all():
                velocities[b] = v
                break
        else:
            raise ValueError(f"no certified coasting start found for seed {seeds[b]} in 1000 draws")
    return dict(positions=core.positions.copy(), velocities=velocities)


def robust_on_both_engines(positions, velocities, nominal, **options):
    """:func:`shield.robust.robust_law` under ``engine="numpy"`` and ``engine="compiled"``; the numpy result.

    Args:
        positions, velocities, nominal: ``(..., N, D)`` m, m/s, m/s^2.
        **options: the law's keywords (``d_min``, ``a_max``, ``dt`` and its options), the same for both engines.

    Raises:
        AssertionError: naming the first field (accelerations, nominal, active, engaged, threats) whose shape or
            bits differ between the engines.
    """
    results = [robust_law(np.asarray(positions, float), np.asarray(velocities, float), np.asarray(nominal, float),
                          engine=engine, **options) for engine in ("numpy", "compiled")]
    same_outputs(results[:1], results[1:], ("accelerations", "nominal", "active", "engaged", "threats"))
    return results[0]


def same_outputs(first, second, fields=("accelerations", "active", "engaged", "threats")) -> int:
    """Check two runs' shield results (sequences of :class:`shield.ShieldResult`, one per step) equal bit for bit in
    ``fields``; returns the engaged vehicle-steps of the first.

    Raises:
        AssertionError: naming the first step and field whose shape or bits differ, or the runs' lengths.
    """
    if len(first) != len(second):
        raise AssertionError(f"the runs differ in length ({len(first)} and {len(second)} steps)")
    engaged = 0
    for step, (one, two) in enumerate(zip(first, second)):
        for field in fields:
            a, b = getattr(one, field), getattr(two, field)
            if a.shape != b.shape or not np.array_equal(a, b):
                raise AssertionError(f"the engines differ in {field}" + (f" at step {step}" if len(first) > 1 else ""))
        engaged += int(one.engaged.sum())
    return engaged


def check_pair_recovery(distance, d_min: float, dt: float, within: float = 1.0) -> None:
    """A recovering pair's distance ``(T + 1,)`` m at each sample: it reaches ``d_min`` after at least one step and
    within ``within`` s, never gets closer until then, and keeps ``d_min`` afterwards.

    Raises:
        AssertionError: naming the property that fails.
    """
    recovered = int(np.argmax(distance >= d_min))
    if distance[recovered] < d_min or not 0 < recovered * dt <= within + 1e-9:
        raise AssertionError(f"the pair does not reach d_min within {within} s")
    if np.any(np.diff(distance[: recovered + 1]) < 0.0):
        raise AssertionError("the pair got closer while recovering")
    if distance[recovered:].min() < d_min:
        raise AssertionError("the pair went back inside d_min")


def check_cluster_recovery(distances, d_min: float) -> None:
    """A recovering cluster's pair distances ``(T + 1, P)`` m over time: at least 5 pairs start inside ``d_min``; none
    is inside at the end; once the last of them reaches ``d_min`` no pair is inside again, and pairs that started
    outside never go inside; and while a pair is inside it never gets closer (1e-12 m rounding).

    Raises:
        AssertionError: naming the property that fails.
    """
    inside = distances[0] < d_min
    if inside.sum() < 5:
        raise AssertionError(f"only {int(inside.sum())} pairs start inside d_min")
    if (distances[-1] < d_min).any():
        raise AssertionError(f"{int((distances[-1] < d_min).sum())} pairs end inside d_min")
    recovered = max(int(np.argmax(distances[:, k] >= d_min)) for k in np.flatnonzero(inside))
    if distances[recovered:].min() < d_min or (~inside).any() and distances[:, ~inside].min() < d_min:
        raise AssertionError("a pair went inside d_min after the cluster recovered, or from outside")
    for k in np.flatnonzero(inside):
        below = distances[: int(np.argmax(distances[:, k] >= d_min)) + 1, k]
        if np.any(np.diff(below) < -1e-12):
            raise AssertionError(f"pair {int(k)} got closer while inside d_min")


def check_cluster_pushed_to_centre(fly, start, steps: int, a_max: float, d_min: float) -> None:
    """A cluster at rest ``start`` ``(N, D)`` m, every vehicle pushed to the origin at ``a_max`` m/s^2 for ``steps``:
    ``fly(start, nominal, steps, engine)`` flies it on each engine and returns ``(distances (T + 1, N, N) m, applied
    inputs)``; both engines apply the same inputs, and the pair distances pass :func:`check_cluster_recovery`.

    Raises:
        AssertionError: naming the property that fails.
    """
    to_centre = lambda p: -a_max * p / np.maximum(np.linalg.norm(p, axis=-1, keepdims=True), 1e-9)  # noqa: E731
    runs = [fly(start, to_centre, steps, engine) for engine in ("numpy", "compiled")]
    np.testing.assert_array_equal(runs[1][1], runs[0][1])
    i, j = np.triu_indices(len(start), k=1)
    check_cluster_recovery(runs[0][0][:, i, j], d_min)
