"""Peer law ``cbf``: decentralized safety barrier certificates for double integrators.

After L. Wang, A. D. Ames, M. Egerstedt, "Safety Barrier Certificates for Collisions-Free
Multirobot Systems", IEEE Transactions on Robotics 33(3), 2017. (The equation numbers of
that paper could not be checked here, so the formulas below are cited by their role and
derived in full instead.)

**Barrier.** For a pair ``(i, j)`` with ``dp = p_i - p_j``, ``dv = v_i - v_j`` and
``d = |dp|``, the pairwise safety barrier of double integrators with acceleration
authority ``alpha_i + alpha_j`` (the paper's pairwise barrier, Sec. III) is

    h_ij = sqrt(2 (alpha_i + alpha_j) (d - D_s)) + dp . dv / d,

which with ``alpha_i = alpha_j = a`` is ``sqrt(4 a (d - D_s)) + dp . dv / d``
(:func:`barrier`): ``h_ij >= 0`` says the pair can still stop its approach before it
comes within ``D_s`` by braking along ``dp`` at full authority.

**Certificate.** The paper's constraint ``dh/dt >= -gamma h^3`` (its class-K function is
``gamma h^3``) is linear in the accelerations, since ``dh/dt`` is affine in
``da = a_i - a_j``:

    -dp . da <= b_ij = gamma h^3 d + |dv|^2 - (dp . dv)^2 / d^2
                       + (alpha_i + alpha_j) (dp . dv) / sqrt(2 (alpha_i + alpha_j) (d - D_s))

(:func:`barrier_constraint`; differentiate ``h`` with ``d' = dp . dv / d``).

**Decentralized split.** As in the paper's decentralized certificates, each vehicle takes
half of the pair's budget: ``-dp . a_i <= b_ij / 2`` for ``i`` and ``dp . a_j <= b_ij / 2``
for ``j``; both met give the pair's constraint. Each vehicle then solves its own QP
``min |a_i - a_nom_i|^2`` under its barrier constraints and a ``sides``-gon inscribed in
its disk ``|a_i| <= a_max_i`` (the l2 bound made linear, an inner bound so that every
feasible point is within the real bound).

Adaptations to our model, each ours, not the paper's:

* **l2 acceleration bound.** The paper bounds accelerations per axis; our vehicles have
  ``|a| <= a_max`` in the l2 norm, so the braking authority along ``dp`` is ``a_max`` and
  the barrier uses ``alpha = a_max``; the QP's bound is the inscribed polygon.
* **Heterogeneous a_max.** Both vehicles of a pair use the pair's smaller ``a_max`` in
  the barrier (``alpha_i = alpha_j = min(a_i, a_j)``, so ``h = sqrt(4 min(a_i, a_j)
  (d - D_s)) + ...``), and the budget is split half to each: conservative for the more
  agile one.
* **D_s = d_min + margin**: the margin (default 0.1 m) absorbs the sampled-data loop; the
  certificate is a continuous-time condition that we enforce only at the samples, with
  the acceleration held for ``dt``.
* **Neighbours**: each vehicle takes the constraints of its ``max_neighbors`` nearest
  neighbours (ties by index), whatever their distance; a far pair's constraint is slack.
* **Nominal kept when certified.** A nominal acceleration (projected onto the disk) that
  meets all barrier constraints is applied as it is, even where it lies outside the
  inscribed polygon: the QP's optimum under the real disk bound is then the nominal itself.
* **Inside D_s** (``d <= D_s``) the square root is 0: a closing pair's constraint becomes
  unsatisfiable (the QP is infeasible), a separating pair's is dropped.
* **Infeasible QP.** We could not check what the paper does when a vehicle's QP is
  infeasible; the vehicle brakes at full authority
  (:func:`ca_env.dynamics.braking_acceleration`), counted as ``cbf_infeasible``.

``threats`` counts the vehicle's barrier constraints that its nominal acceleration
violates. ``active`` is exactly "the applied acceleration differs from the projected
nominal".

**Solver.** ``solver="exact"`` (default) solves every QP exactly, vectorized: the
minimiser of a distance over a polygon is the point itself, its projection onto one
constraint line, or a vertex of two, so the nearest feasible one of those candidates
is the optimum (:func:`solve_small_qp`; the tests check it against OSQP).
``solver="osqp"`` solves each vehicle's QP with OSQP (extra ``peers``).

**On received views** (:func:`cbf_view_law`) each vehicle forms only its own QP from its view,
instead of the QPs of all N vehicles of the view solved as a swarm: the same output, to the bit.

**In space** (``EnvConfig(dim=3)``, issue 26). The barrier and its certificate are
dimension-free (norms and dot products), so they are unchanged. The QP keeps the real ball
``|a_i| <= a_max_i`` instead of an inscribed polyhedron (``sides`` is then unused): its
minimiser is ``x0``, its projection onto one plane, one line (two planes) or a vertex (three),
or the nearest point of the ball on the sphere within one of those sets of at most two planes,
and :func:`solve_qp_3d` takes the nearest feasible candidate, exactly as in the plane.
``solver="osqp"`` is planar (OSQP has no ball constraint) and refuses dim 3.

**The ground** (option ``ground``, the altitude ``g`` of a plane ``z = g``, 3-D only; ours, not the paper's). The
plane is a static obstacle, and the pair barrier's form covers it through the vehicle's mirror image across the
plane: for ``dp = (0, 0, 2 (z - g))``, ``dv = (0, 0, 2 v_z)``, ``D_s = 2 margin`` and ``a_pair = a_max_i``,
:func:`barrier` is ``2 h_g`` with

    h_g = sqrt(2 a_max_i (z - g - margin)) + v_z,

the barrier of one vehicle braking its descent alone at full authority, and the mirror's "own half" of
:func:`barrier_constraint` is exactly the vehicle's whole constraint ``-a_z <= 4 gamma h_g^3 + a_max_i v_z /
sqrt(2 a_max_i (z - g - margin))``, i.e. ``dh_g/dt >= -4 gamma h_g^3`` (the image mirrors the vehicle's input,
so the split gives the vehicle the pair's whole budget). :func:`ground_rows` builds that row; the QP takes it
with the pair rows. Below ``g + margin`` a vehicle that descends has no feasible input; one that rises is free.
The plane is kept before the pairs: a vehicle whose QP is infeasible takes the input nearest its braking input
that meets its ground row, or climbs at full authority where none does (:func:`ground_fallback`).

What this guarantees, as for pairs: in continuous time, with exact states, ``|a| <= a_max_i`` available upward
and every QP feasible, ``h_g >= 0`` is forward invariant, so a vehicle that starts with ``h_g >= 0`` keeps
``z >= g + margin``. What it does not: the loop is sampled (the constraint holds at the samples, the input is
held for ``dt``; the margin absorbs that, without proof); a vehicle whose QP is infeasible keeps the plane's
row but not its pairs' (as without a ground, the pairs are then not kept); a vehicle that starts with ``h_g < 0``
(falling faster than it can stop) only climbs at full authority, and may cross the plane first; and received
views (:mod:`ca_env.comms`) are not covered.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np

from ca_env.dynamics import braking_acceleration, nearest_neighbors, pairwise_distances, project_to_disk
from shield.result import CapsuleRegions, ShieldResult

SOLVERS = ("exact", "osqp")
EXTRA = "peers"
_NO_REGIONS = CapsuleRegions.empty()
_TINY = 1e-12  # floor of distances and square roots, m (and m/s)


def barrier(dp: np.ndarray, dv: np.ndarray, a_pair, d_s: float) -> np.ndarray:
    """The pairwise safety barrier ``h = sqrt(4 a (d - D_s)) + dp . dv / d`` (module docstring).

    Args:
        dp, dv: ``(..., D)`` relative position ``p_i - p_j`` (m) and velocity (m/s).
        a_pair: ``(...)`` the pair's braking authority ``a`` (each vehicle's), m/s^2.
        d_s: safety distance ``D_s``, m.

    Returns:
        ``(...)`` h, m/s (the square root is 0 inside ``D_s``).
    """
    d = np.maximum(np.linalg.norm(dp, axis=-1), _TINY)
    return np.sqrt(4.0 * a_pair * np.maximum(d - d_s, 0.0)) + np.sum(dp * dv, axis=-1) / d


def barrier_constraint(dp: np.ndarray, dv: np.ndarray, a_pair, d_s: float, gamma: float):
    """The certificate ``dh/dt >= -gamma h^3`` as ``-dp . (a_i - a_j) <= b`` (module docstring).

    Args:
        dp, dv: ``(..., D)`` ``p_i - p_j``, ``v_i - v_j``.
        a_pair: ``(...)`` m/s^2; the barrier's ``alpha_i + alpha_j = 2 a_pair``.
        d_s: m.
        gamma: s/m^2 (h is in m/s and dh/dt in m/s^2).

    Returns:
        ``(b, h)``, each ``(...)``: ``b`` in m^2/s^2 (``-inf`` for a pair closing inside
        ``D_s``, ``+inf`` for one separating there).
    """
    d = np.maximum(np.linalg.norm(dp, axis=-1), _TINY)
    closing = np.sum(dp * dv, axis=-1)
    total = 2.0 * a_pair
    root = np.sqrt(2.0 * total * np.maximum(d - d_s, 0.0))
    h = root + closing / d
    inside = root <= _TINY
    with np.errstate(divide="ignore", invalid="ignore"):
        brake_term = np.where(inside, np.sign(closing) * np.inf, total * closing / np.where(inside, 1.0, root))
    b = gamma * h**3 * d + np.sum(dv * dv, axis=-1) - (closing / d) ** 2 + brake_term
    b = np.where(inside & (closing == 0.0), gamma * h**3 * d + np.sum(dv * dv, axis=-1), b)
    return b, h


def polygon(a_max: np.ndarray, sides: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``sides``-gon inscribed in ``|a| <= a_max`` as ``G a <= h``.

    Returns:
        ``((sides, 2) unit normals, (..., sides) bounds a_max cos(pi / sides))``.
    """
    angles = (2.0 * np.arange(sides) + 1.0) * np.pi / sides
    normals = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    return normals, np.asarray(a_max, dtype=float)[..., None] * np.cos(np.pi / sides) * np.ones(sides)


def solve_small_qp(G: np.ndarray, h: np.ndarray, x0: np.ndarray, tol: float = 1e-9):
    """Exactly solve ``min |x - x0|^2`` s.t. ``G x <= h`` in the plane, for a batch.

    The minimiser is ``x0`` (if feasible), its projection onto one constraint line, or the
    intersection of two: the feasible candidate nearest ``x0`` is the optimum.

    Args:
        G: ``(..., M, 2)`` constraint normals (any length; zero rows allowed).
        h: ``(..., M)`` bounds (``inf`` rows are inactive).
        x0: ``(..., 2)``.
        tol: feasibility slack, relative to ``1 + |h|``.

    Returns:
        ``(x (..., 2), feasible (...) bool)``; ``x`` is ``x0`` where infeasible.
    """
    m = G.shape[-2]
    finite_h = np.where(np.isfinite(h), h, 0.0)
    norm2 = np.sum(G * G, axis=-1)
    usable = (norm2 > 0.0) & np.isfinite(h)
    excess = np.sum(G * x0[..., None, :], axis=-1) - finite_h
    scale = np.where(usable, excess / np.where(usable, norm2, 1.0), 0.0)
    projections = x0[..., None, :] - scale[..., None] * G  # (..., M, 2)
    i, j = np.triu_indices(m, k=1)
    gi, gj = G[..., i, :], G[..., j, :]
    det = gi[..., 0] * gj[..., 1] - gi[..., 1] * gj[..., 0]
    hi, hj = finite_h[..., i], finite_h[..., j]
    ok_pair = usable[..., i] & usable[..., j] & (np.abs(det) > 1e-12 * np.sqrt(norm2[..., i] * norm2[..., j]))
    safe_det = np.where(ok_pair, det, 1.0)
    vertices = np.stack([(hi * gj[..., 1] - hj * gi[..., 1]) / safe_det,
                         (gi[..., 0] * hj - gj[..., 0] * hi) / safe_det], axis=-1)
    candidates = np.concatenate([x0[..., None, :], projections, vertices], axis=-2)  # (..., 1 + M + P, 2)
    valid = np.concatenate([np.ones(x0.shape[:-1] + (1,), dtype=bool), usable, ok_pair], axis=-1)
    slack = tol * (1.0 + np.abs(finite_h))
    values = np.einsum("...mk,...ck->...cm", G, candidates)
    feasible = valid & np.all(values <= (h + slack)[..., None, :], axis=-1)  # h = inf: always, -inf: never
    distance = np.where(feasible, np.sum((candidates - x0[..., None, :]) ** 2, axis=-1), np.inf)
    best = np.argmin(distance, axis=-1)
    x = np.take_along_axis(candidates, best[..., None, None], axis=-2)[..., 0, :]
    found = np.isfinite(np.take_along_axis(distance, best[..., None], axis=-1)[..., 0])
    return np.where(found[..., None], x, x0), found


def _on_sphere(centre: np.ndarray, point: np.ndarray, radius: np.ndarray, valid: np.ndarray):
    """The point of the sphere ``|x| = radius`` nearest ``point`` within an affine set whose point nearest the
    origin is ``centre`` (``point`` the projection of the target onto that set): ``centre + (point - centre)
    sqrt(radius^2 - |centre|^2) / |point - centre|``, and where that is defined."""
    offset = point - centre
    length = np.sqrt(np.sum(offset * offset, axis=-1))
    room = radius * radius - np.sum(centre * centre, axis=-1)
    ok = valid & (room >= 0.0) & (length > _TINY)
    scale = np.where(ok, np.sqrt(np.maximum(room, 0.0)) / np.where(ok, length, 1.0), 0.0)
    return centre + offset * scale[..., None], ok


def solve_qp_3d(G: np.ndarray, h: np.ndarray, x0: np.ndarray, radius: np.ndarray | None = None, tol: float = 1e-9):
    """Exactly solve ``min |x - x0|^2`` s.t. ``G x <= h`` (and ``|x| <= radius``) in space, for a batch.

    The minimiser of a convex QP is the projection of ``x0`` onto the set where its active constraints hold
    with equality: ``x0`` itself, its projection onto one plane, onto the line of two, the vertex of three,
    and with the ball the nearest point of the sphere within none, one or two planes (:func:`_on_sphere`).
    That point is feasible, so the feasible candidate nearest ``x0`` is the optimum (the 3-D form of
    :func:`solve_small_qp`).

    Args:
        G: ``(..., M, 3)`` constraint normals (any length; zero rows allowed).
        h: ``(..., M)`` bounds (``inf`` rows are inactive, ``-inf`` unsatisfiable).
        x0: ``(..., 3)``.
        radius: ``(...)`` the ball's radius, or None (no ball).
        tol: feasibility slack, relative to ``1 + |h|`` (and ``radius``).

    Returns:
        ``(x (..., 3), feasible (...) bool)``; ``x`` is ``x0`` where infeasible.
    """
    m = G.shape[-2]
    finite_h = np.where(np.isfinite(h), h, 0.0)
    norm2 = np.sum(G * G, axis=-1)
    usable = (norm2 > 0.0) & np.isfinite(h)
    safe2 = np.where(usable, norm2, 1.0)
    residual = np.sum(G * x0[..., None, :], axis=-1) - finite_h
    single = x0[..., None, :] - (np.where(usable, residual / safe2, 0.0))[..., None] * G  # (..., M, 3)
    foot = (np.where(usable, finite_h / safe2, 0.0))[..., None] * G  # the plane's point nearest the origin
    i, j = np.triu_indices(m, k=1)
    gi, gj = G[..., i, :], G[..., j, :]
    gii, gjj, gij = norm2[..., i], norm2[..., j], np.sum(gi * gj, axis=-1)
    det2 = gii * gjj - gij * gij
    ok2 = usable[..., i] & usable[..., j] & (det2 > 1e-12 * gii * gjj)
    safe_det2 = np.where(ok2, det2, 1.0)

    def on_line(ri, rj):  # x0 - G_S^T (G_S G_S^T)^-1 r for the residuals r of the pair
        li, lj = (gjj * ri - gij * rj) / safe_det2, (gii * rj - gij * ri) / safe_det2
        return -(li[..., None] * gi + lj[..., None] * gj)

    hi, hj = finite_h[..., i], finite_h[..., j]
    pair = x0[..., None, :] + on_line(residual[..., i], residual[..., j])
    pair_foot = on_line(-hi, -hj)
    a, b, c = np.array(list(combinations(range(m), 3)), dtype=np.intp).reshape(-1, 3).T  # every a < b < c
    ga, gb, gc = G[..., a, :], G[..., b, :], G[..., c, :]
    bc, ca, ab = np.cross(gb, gc), np.cross(gc, ga), np.cross(ga, gb)
    det3 = np.sum(ga * bc, axis=-1)
    ok3 = (usable[..., a] & usable[..., b] & usable[..., c]
           & (np.abs(det3) > 1e-12 * np.sqrt(norm2[..., a] * norm2[..., b] * norm2[..., c])))
    safe_det3 = np.where(ok3, det3, 1.0)
    vertex = (finite_h[..., a, None] * bc + finite_h[..., b, None] * ca + finite_h[..., c, None] * ab) / safe_det3[..., None]
    candidates = [x0[..., None, :], single, pair, vertex]
    valid = [np.ones(x0.shape[:-1] + (1,), dtype=bool), usable, ok2, ok3]
    if radius is not None:
        r = np.asarray(radius, dtype=float)
        origin = np.zeros_like(x0)[..., None, :]
        for centre, point, ok, rr in ((origin, x0[..., None, :], np.ones(x0.shape[:-1] + (1,), dtype=bool), r[..., None]),
                                      (foot, single, usable, r[..., None]), (pair_foot, pair, ok2, r[..., None])):
            on, fine = _on_sphere(centre, point, rr, ok)
            candidates.append(on)
            valid.append(fine)
    candidates = np.concatenate(candidates, axis=-2)
    valid = np.concatenate(valid, axis=-1)
    slack = tol * (1.0 + np.abs(finite_h))
    values = np.einsum("...mk,...ck->...cm", G, candidates)
    feasible = valid & np.all(values <= (h + slack)[..., None, :], axis=-1)
    if radius is not None:
        lengths = np.sqrt(np.sum(candidates * candidates, axis=-1))
        feasible &= lengths <= np.asarray(radius, dtype=float)[..., None] * (1.0 + tol) + tol
    distance = np.where(feasible, np.sum((candidates - x0[..., None, :]) ** 2, axis=-1), np.inf)
    best = np.argmin(distance, axis=-1)
    x = np.take_along_axis(candidates, best[..., None, None], axis=-2)[..., 0, :]
    found = np.isfinite(np.take_along_axis(distance, best[..., None], axis=-1)[..., 0])
    return np.where(found[..., None], x, x0), found


def ground_rows(positions: np.ndarray, velocities: np.ndarray, a_max: np.ndarray, ground: float, margin: float,
                gamma: float):
    """The ground barrier's row ``n . a_i <= bound`` for every vehicle (module docstring, "The ground"): the pair
    row of :func:`barrier_constraint` with the vehicle's mirror image across ``z = ground``.

    Args:
        positions, velocities: ``(..., 3)`` m, m/s; a_max: ``(...)`` m/s^2.
        ground: the plane's altitude, m; margin: m; gamma: s/m^2.

    Returns:
        ``(normals (..., 3), bounds (...))``: the normal is ``(0, 0, -1)``; the bound is in m/s^2 (``-inf`` for a
        vehicle descending within ``margin`` of the plane or below it, ``+inf`` for one rising there).
    """
    height = np.maximum(positions[..., 2] - ground, _TINY)  # below the plane: as at it (the image's side is kept)
    dp = np.zeros(positions.shape)
    dv = np.zeros(positions.shape)
    dp[..., 2] = 2.0 * height
    dv[..., 2] = 2.0 * velocities[..., 2]
    with np.errstate(over="ignore", invalid="ignore"):
        b, _ = barrier_constraint(dp, dv, a_max, 2.0 * margin, gamma)
    bounds = np.where(np.isnan(b), -np.inf, 0.5 * b / dp[..., 2])
    normals = np.zeros(positions.shape)
    normals[..., 2] = -1.0
    return normals, bounds


def ground_fallback(brake: np.ndarray, normals: np.ndarray, bounds: np.ndarray, a_max: np.ndarray) -> np.ndarray:
    """The input of a vehicle whose QP is infeasible, with a ground: the input nearest ``brake`` that meets its
    ground row within ``|a| <= a_max``, or a climb at full authority where no input meets it.

    Args:
        brake: ``(M, 3)`` the braking input, m/s^2; normals, bounds: ``(M, 3)``, ``(M,)`` the ground rows
            (:func:`ground_rows`); a_max: ``(M,)`` m/s^2.

    Returns:
        ``(M, 3)`` m/s^2.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        x, found = solve_qp_3d(normals[:, None, :], bounds[:, None], brake, a_max)
    climb = np.zeros_like(brake)
    climb[:, 2] = a_max
    return np.where(found[:, None], project_to_disk(x, a_max), climb)


def _check_ground(ground, dim: int) -> None:
    """``ValueError`` unless ``ground`` is None, or a finite altitude with ``dim = 3``."""
    if ground is None:
        return
    if isinstance(ground, bool) or not isinstance(ground, (int, float, np.floating, np.integer)) \
            or not np.isfinite(ground):
        raise ValueError(f"shield law 'cbf': ground must be a finite altitude, m (None: no ground), got {ground!r}")
    if dim != 3:
        raise ValueError(f"shield law 'cbf': ground is a plane z = ground and needs dim = 3, got dim = {dim}")


def _solve_osqp(G: np.ndarray, h: np.ndarray, x0: np.ndarray):
    """:func:`solve_small_qp` through OSQP, one problem per row of the batch (``(K, M, 2)`` etc.)."""
    try:
        import osqp
        import scipy.sparse as sparse
    except ImportError as error:
        raise ImportError(f"shield law 'cbf' with solver='osqp' needs OSQP: pip install \"quadswarm-shield[{EXTRA}]\" "
                          f"({error})") from error
    x = x0.copy()
    found = np.zeros(x0.shape[0], dtype=bool)
    P = sparse.csc_matrix(np.eye(2))
    for k in range(x0.shape[0]):
        keep = np.isfinite(h[k]) & (np.sum(G[k] ** 2, axis=-1) > 0)
        if np.any(~np.isfinite(h[k]) & (h[k] < 0)):
            continue  # an unsatisfiable row (-inf)
        if not keep.any():
            found[k] = True
            continue
        problem = osqp.OSQP()
        problem.setup(P, -x0[k], sparse.csc_matrix(G[k][keep]), np.full(int(keep.sum()), -np.inf), h[k][keep],
                      verbose=False, eps_abs=1e-10, eps_rel=1e-10, polishing=True, max_iter=20000)
        result = problem.solve(raise_error=False)
        if result.info.status == "solved":
            x[k], found[k] = result.x, True
    return x, found


def cbf_law(
    positions,
    velocities,
    nominal_accelerations,
    *,
    d_min,
    a_max,
    dt,
    gamma: float = 1.0,
    margin: float = 0.1,
    sides: int = 16,
    max_neighbors: int = 10,
    solver: str = "exact",
    ground: float | None = None,
) -> ShieldResult:
    """Decentralized safety barrier certificates (module docstring) for any N and batch shape.

    Args:
        positions, velocities, nominal_accelerations: ``(..., N, D)`` m, m/s, m/s^2 (D = 2, or 3 in space).
        d_min: minimum separation, m.
        a_max: ``(..., N)`` m/s^2.
        dt: control period, s (the law is continuous-time; only the braking fallback uses it).
        gamma: the class-K coefficient of ``dh/dt >= -gamma h^3``, s/m^2.
        margin: ``D_s = d_min + margin``, m.
        sides: sides of the polygon inscribed in the acceleration disk (the plane only).
        max_neighbors: constraints of this many nearest neighbours per vehicle.
        solver: ``"exact"`` or ``"osqp"``.
        ground: the altitude of a ground plane to stay above, m (3-D only; None: none; module docstring,
            "The ground").

    Returns:
        :class:`ShieldResult` with counter ``cbf_infeasible`` (``(..., N)`` int).

    Raises:
        ValueError: unknown solver; a ground that is not a finite number, or in the plane.
        ImportError: ``solver="osqp"`` without OSQP (the message names the extra).
    """
    shape = positions.shape
    dim = shape[-1]
    _check_solver(solver, dim)
    _check_ground(ground, dim)
    n = shape[-2]
    vehicles = shape[:-1]
    a_max = np.broadcast_to(np.asarray(a_max, dtype=float), vehicles)
    k = min(int(max_neighbors), n - 1)
    others = None
    if k > 0:
        neighbors = nearest_neighbors(pairwise_distances(positions), k)  # (..., N, k)
        take = lambda x: np.take_along_axis(x[..., None, :, :], neighbors[..., None], axis=-2)  # noqa: E731
        a_other = np.take_along_axis(np.broadcast_to(a_max[..., None, :], vehicles + (n,)), neighbors, axis=-1)
        others = take(positions), take(velocities), a_other
    return _certified(positions, velocities, nominal_accelerations, a_max, others, d_min=d_min, dt=dt, gamma=gamma,
                      margin=margin, sides=sides, solver=solver, ground=ground)


def _check_solver(solver: str, dim: int) -> None:
    """``ValueError`` for an unknown solver, or OSQP in space."""
    if solver not in SOLVERS:
        raise ValueError(f"shield law 'cbf': solver must be one of {SOLVERS}, got {solver!r}")
    if dim == 3 and solver == "osqp":
        raise ValueError("shield law 'cbf': solver 'osqp' is planar (dim 2; OSQP has no ball constraint), got dim = 3; "
                         "use solver 'exact'")


def _certified(positions, velocities, nominal_accelerations, a_max, others, *, d_min, dt, gamma, margin, sides,
               solver, ground) -> ShieldResult:
    """Each vehicle's QP (module docstring) from its own state and its chosen neighbours' states.

    Args:
        positions, velocities, nominal_accelerations: ``(..., D)`` the deciding vehicles' own states, m, m/s,
            and nominal inputs, m/s^2.
        a_max: ``(...)`` m/s^2.
        others: None (no neighbours), or ``(positions (..., k, D), velocities (..., k, D), a_max (..., k))`` of
            each vehicle's ``k`` nearest neighbours, nearest first.
        d_min, dt, gamma, margin, sides, solver, ground: as :func:`cbf_law`.

    Returns:
        :class:`ShieldResult` over ``(...)`` with counter ``cbf_infeasible``.
    """
    shape = positions.shape
    dim = shape[-1]
    vehicles = shape[:-1]
    nominal = project_to_disk(nominal_accelerations, a_max)
    applied = nominal.copy()
    infeasible = np.zeros(vehicles, dtype=bool)
    threats = np.zeros(vehicles, dtype=np.int64)
    normals = bounds = None
    if others is not None:
        other_p, other_v, a_other = others
        k = a_other.shape[-1]
        dp = positions[..., None, :] - other_p
        dv = velocities[..., None, :] - other_v
        with np.errstate(over="ignore", invalid="ignore"):
            b, _ = barrier_constraint(dp, dv, np.minimum(a_max[..., None], a_other), d_min + margin, gamma)
        d = np.linalg.norm(dp, axis=-1)
        apart = d > _TINY
        # Vehicle i's half: n . a_i <= b / (2 d), n = -dp / d the unit vector towards j.
        normals = np.where(apart[..., None], -dp / np.where(apart, d, 1.0)[..., None], 0.0)
        bounds = np.where(apart, 0.5 * b / np.where(apart, d, 1.0), -1.0)  # coincident: unsatisfiable
        bounds = np.where(np.isnan(bounds), -np.inf, bounds)
    if ground is not None:  # the plane's row after the pairs' (module docstring, "The ground")
        ground_normal, ground_bound = ground_rows(positions, velocities, a_max, float(ground), margin, gamma)
        normals = ground_normal[..., None, :] if normals is None else np.concatenate(
            [normals, ground_normal[..., None, :]], axis=-2)
        bounds = ground_bound[..., None] if bounds is None else np.concatenate([bounds, ground_bound[..., None]], axis=-1)
    if normals is not None:
        rows_per_vehicle = normals.shape[-2]
        violated = np.sum(normals * nominal[..., None, :], axis=-1) > bounds
        threats = violated.sum(axis=-1)
        rows = np.flatnonzero(violated.any(axis=-1).reshape(-1))
        if rows.size and dim == 3:  # the real ball, exactly (module docstring, "In space")
            x0 = nominal.reshape(-1, 3)[rows]
            a_rows = a_max.reshape(-1)[rows]
            with np.errstate(over="ignore", invalid="ignore"):
                x, found = solve_qp_3d(normals.reshape(-1, rows_per_vehicle, 3)[rows],
                                       bounds.reshape(-1, rows_per_vehicle)[rows], x0, a_rows)
            flat = applied.reshape(-1, 3)
            brake = braking_acceleration(velocities.reshape(-1, 3)[rows], a_rows, dt)
            if ground is not None:  # the fallback keeps the plane (module docstring, "The ground")
                brake = ground_fallback(brake, ground_normal.reshape(-1, 3)[rows], ground_bound.reshape(-1)[rows],
                                        a_rows)
            flat[rows] = np.where(found[:, None], project_to_disk(x, a_rows), brake)
            applied = flat.reshape(shape)
            infeasible.reshape(-1)[rows] = ~found
        elif rows.size:
            sides = int(sides)
            edge_normals, edge_bounds = polygon(a_max.reshape(-1)[rows], sides)
            G = np.concatenate([normals.reshape(-1, k, 2)[rows], np.broadcast_to(edge_normals, (rows.size, sides, 2))],
                               axis=-2)
            h = np.concatenate([bounds.reshape(-1, k)[rows], edge_bounds], axis=-1)
            x0 = nominal.reshape(-1, 2)[rows]
            if solver == "exact":
                with np.errstate(over="ignore", invalid="ignore"):
                    x, found = solve_small_qp(G, h, x0)
            else:
                x, found = _solve_osqp(G, h, x0)
            flat = applied.reshape(-1, 2)
            brake = braking_acceleration(velocities.reshape(-1, 2)[rows], a_max.reshape(-1)[rows], dt)
            flat[rows] = np.where(found[:, None], project_to_disk(x, a_max.reshape(-1)[rows]), brake)
            applied = flat.reshape(shape)
            infeasible.reshape(-1)[rows] = ~found
    active = np.any(applied != nominal, axis=-1)
    return ShieldResult(applied, active, threats, nominal, _NO_REGIONS,
                        counters={"cbf_infeasible": infeasible.astype(np.int64)})


def cbf_view_law(
    positions,
    velocities,
    ages,
    nominal_accelerations,
    *,
    d_min,
    a_max,
    dt,
    position_noise: float = 0.0,
    velocity_noise: float = 0.0,
    compensate: bool = True,
    gamma: float = 1.0,
    margin: float = 0.1,
    sides: int = 16,
    max_neighbors: int = 10,
    solver: str = "exact",
    ground: float | None = None,
) -> ShieldResult:
    """:func:`cbf_law` where each vehicle decides from its own received view (``LawSpec.view_law``).

    Row ``(b, i)`` is vehicle i's output of :func:`cbf_law` on the swarm of i's view (what i holds of the
    others, its own state exact), as :meth:`shield.Shield.filter_view` computes it for a law without a view
    law, but only vehicle i's QP is formed: its distances to the others of its view (the row i of
    :func:`ca_env.dynamics.pairwise_distances`, the same arithmetic), its ``max_neighbors`` nearest
    (ties by index) and its constraints, with the same arithmetic per vehicle, so the output is the same
    to the bit.

    Messages are taken as exact current states, as before: ``ages``, ``position_noise``,
    ``velocity_noise`` and ``compensate`` are accepted (the view law's signature) and unused.

    Args:
        positions, velocities: ``(B, N, N, D)`` m, m/s, ``[b, i, j]`` what i holds of j.
        ages: ``(B, N, N)`` s (unused).
        nominal_accelerations: ``(B, N, D)`` m/s^2.
        d_min, a_max ``(B, N)``, dt, and the options: as :func:`cbf_law`.

    Returns:
        :class:`ShieldResult` over ``(B, N)`` with counter ``cbf_infeasible``.

    Raises:
        ValueError, ImportError: as :func:`cbf_law`.
    """
    positions = np.asarray(positions, dtype=float)
    velocities = np.asarray(velocities, dtype=float)
    b, n, dim = positions.shape[0], positions.shape[1], positions.shape[-1]
    _check_solver(solver, dim)
    _check_ground(ground, dim)
    diagonal = np.arange(n)
    own_p = positions[:, diagonal, diagonal]  # (B, N, D)
    own_v = velocities[:, diagonal, diagonal]
    a = np.broadcast_to(np.asarray(a_max, dtype=float), (b, n))
    k = min(int(max_neighbors), n - 1)
    others = None
    if k > 0:
        offsets = positions - own_p[:, :, None, :]  # [b, i, j] = p_j - p_i, as pairwise_distances forms it
        squared = offsets[..., 0] * offsets[..., 0] + offsets[..., 1] * offsets[..., 1]
        for axis in range(2, dim):
            squared += offsets[..., axis] * offsets[..., axis]
        distances = np.sqrt(squared, order="C")
        distances[:, diagonal, diagonal] = np.inf
        neighbors = nearest_neighbors(distances, k)  # (B, N, k)
        take = lambda x: np.take_along_axis(x, neighbors[..., None], axis=-2)  # noqa: E731
        a_other = np.take_along_axis(np.broadcast_to(a[:, None, :], (b, n, n)), neighbors, axis=-1)
        others = take(positions), take(velocities), a_other
    return _certified(own_p, own_v, np.asarray(nominal_accelerations, dtype=float), a, others, d_min=d_min, dt=dt,
                      gamma=gamma, margin=margin, sides=sides, solver=solver, ground=ground)
