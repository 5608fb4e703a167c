"""Tests for the many-vehicle law (shield/many_vehicle.py, paper Sec. IV)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ca_env.dynamics import pairwise_displacements
from shield.geometry import point_segment_distance
from shield.many_vehicle import (
    avoid_length,
    capsule_segment,
    many_vehicle_law,
    penetration,
)
from shield.result import CapsuleRegions

D_MIN, A_MAX, DT = 2.0, 1.7, 0.05
COMBOS = ["paper", "centroid", "largest"]


def law(p, v, a_nom=None, **kw):
    p, v = np.asarray(p, float), np.asarray(v, float)
    a_nom = np.zeros_like(p) if a_nom is None else a_nom
    kw = {"d_min": D_MIN, "a_max": A_MAX, "dt": DT, **kw}
    return many_vehicle_law(p, v, a_nom, **kw)


def unit(x):
    x = np.asarray(x, float)
    return x / np.linalg.norm(x)


# --- geometry -------------------------------------------------------------------------------


def test_pairwise_displacements_is_j_minus_i():
    p = np.array([[0.0, 0.0], [1.0, 2.0], [-3.0, 1.0]])
    v = np.array([[1.0, 0.0], [0.0, 1.0], [2.0, 2.0]])
    rp, rv = pairwise_displacements(p), pairwise_displacements(v)
    assert rp.shape == rv.shape == (3, 3, 2)
    np.testing.assert_array_equal(rp[0, 1], [1.0, 2.0])
    np.testing.assert_array_equal(rp[1, 2], [-4.0, -1.0])
    np.testing.assert_array_equal(rv[2, 0], [-1.0, -2.0])
    np.testing.assert_array_equal(rp, -np.swapaxes(rp, 0, 1))


def test_avoid_length_hand_values():
    # Head-on at 3 m/s each: v_ij = 6, max(v_i, v_ij) = 6 -> L = 36 / a_max.
    assert avoid_length([-6.0, 0.0], [3.0, 0.0], A_MAX) == pytest.approx(36.0 / A_MAX)
    # Overtaking: v_i = 3, v_j = 1 -> v_ij = 2, max = 3 -> L = 6 / a_max.
    assert avoid_length([-2.0, 0.0], [3.0, 0.0], A_MAX) == pytest.approx(6.0 / A_MAX)
    # Stationary i, j at 3 m/s: L = 9 / a_max; crossing at right angles: v_ij = 3 sqrt(2).
    assert avoid_length([0.0, -3.0], [0.0, 0.0], A_MAX) == pytest.approx(9.0 / A_MAX)
    assert avoid_length([-3.0, 3.0], [3.0, 0.0], 2.0) == pytest.approx(18.0 / 2.0)
    assert avoid_length([0.0, 0.0], [5.0, 0.0], A_MAX) == 0.0


def test_avoid_length_uses_own_a_max():
    v = np.array([[3.0, 0.0], [-3.0, 0.0]])
    rv = pairwise_displacements(v)
    a = np.array([1.0, 2.0])
    length = avoid_length(rv, v[:, None, :], a[:, None])
    assert length[0, 1] == pytest.approx(36.0) and length[1, 0] == pytest.approx(18.0)


def test_capsule_segment_points_against_relative_velocity():
    start, end = capsule_segment(np.array([[-6.0, 0.0], [0.0, 2.0], [0.0, 0.0]]),
                                 np.array([10.0, 3.0, 5.0]))
    np.testing.assert_array_equal(start, 0.0)
    np.testing.assert_allclose(end, [[10.0, 0.0], [0.0, -3.0], [0.0, 0.0]])


SEG = (np.zeros(2), np.array([10.0, 0.0]))


@pytest.mark.parametrize("point, depth, normal, edge", [
    ([5.0, 1.5], 0.5, [0.0, 1.0], True),                   # inside, side edge
    ([4.0, -1.0], 1.0, [0.0, -1.0], True),                 # inside, other side edge
    ([11.0, 1.0], 2.0 - np.sqrt(2.0), unit([1, 1]), False),  # inside far cap
    ([-1.5, 0.0], 0.5, [-1.0, 0.0], False),                # inside near cap (keepout disk)
    ([5.0, 2.01], -0.01, [0.0, 1.0], True),                # just outside the side
    ([12.01, 0.0], -0.01, [1.0, 0.0], False),              # just outside the far cap
    ([5.0, 0.0], 2.0, [0.0, 1.0], True),                   # on the segment: +90 deg fallback
])
def test_penetration_hand_points(point, depth, normal, edge):
    d, n, e = penetration(np.array(point), *SEG, 2.0)
    assert d == pytest.approx(depth)
    np.testing.assert_allclose(n, normal, atol=1e-12)
    assert bool(e) == edge


def test_penetration_zero_length_segment_is_keepout_disk():
    z = np.zeros(2)
    d, n, e = penetration(np.array([0.0, 1.0]), z, z, 2.0)
    assert d == pytest.approx(1.0) and not e
    np.testing.assert_allclose(n, [0.0, 1.0])
    d, n, _ = penetration(z, z, z, 2.0)
    assert d == 2.0 and np.array_equal(n, [1.0, 0.0])
    _, n, _ = penetration(z, z, z, 2.0, fallback=np.array([0.0, -1.0]))
    assert np.array_equal(n, [0.0, -1.0])


# --- the law on hand-built configurations ---------------------------------------------------


def test_margin_switch():
    # j at rest 2.1 m abeam of i moving at 1 m/s: keepout-disk part of the capsule.
    # Paper margin: d = 2 + 0.05 = 2.05 (inactive); sampled-data margin: d = 2.163 (active).
    p, v = [[0.0, 0.0], [0.0, 2.1]], [[1.0, 0.0], [0.0, 0.0]]
    assert not law(p, v, margin=False).active[0]
    assert law(p, v).active[0]


def test_capsule_membership_in_law():
    # j approaches i (at rest) at 3 m/s along -x: L = 9/1.7 = 5.29 m, d_eff = 2.463 m.
    v = [[0.0, 0.0], [-3.0, 0.0]]
    assert law([[0.0, 0.0], [5.0, 2.4]], v).threats[0] == 1      # inside side edge
    assert law([[0.0, 0.0], [7.5, 0.5]], v).threats[0] == 1      # inside far cap
    assert law([[0.0, 0.0], [5.0, 2.5]], v).threats[0] == 0      # just outside side
    assert law([[0.0, 0.0], [7.8, 0.0]], v).threats[0] == 0      # just outside tip
    assert law([[0.0, 0.0], [-2.5, 0.0]], v).threats[0] == 0     # behind i, outside disk


# Vehicle 0 at rest at the origin. Neighbour 1 at (5, 1.5) moving at (-3, 0): on the +y side
# edge of A_01 (L = 5.29, d_eff = 2.463, depth 0.963). Neighbour 2 at rest at (-0.6, -0.6):
# in the keepout-disk cap of A_02 (d_eff = 2.013, depth 1.164, the deepest).
P3 = [[0.0, 0.0], [5.0, 1.5], [-0.6, -0.6]]
V3 = [[0.0, 0.0], [-3.0, 0.0], [0.0, 0.0]]


@pytest.mark.parametrize("combination, direction", [
    ("centroid", -unit([4.4, 0.9])),       # eq. (19): away from (5, 1.5) + (-0.6, -0.6)
    ("largest", unit([1.0, 1.0])),         # IV-B.3: away from the deepest (neighbour 2)
    ("paper", [0.0, -1.0]),                # IV-B.1: an edge is crossed -> away from that edge
])
def test_combination_rules_three_vehicles(combination, direction):
    r = law(P3, V3, combination=combination)
    assert r.threats[0] == 2 and r.active[0]
    np.testing.assert_allclose(r.accelerations[0], A_MAX * np.asarray(direction), atol=1e-12)


def test_paper_rule_without_edges_is_centroid():
    p = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.5]]           # all at rest: only keepout disks
    v = np.zeros((3, 2))
    for combination in ("paper", "centroid"):
        np.testing.assert_allclose(law(p, v, combination=combination).accelerations[0],
                                   -A_MAX * unit([1.0, 1.5]))
    np.testing.assert_allclose(law(p, v, combination="largest").accelerations[0], [-A_MAX, 0.0])


@pytest.mark.parametrize("combination", COMBOS)
def test_zero_centroid_falls_back_to_deepest(combination):
    p = [[0.0, 0.0], [1.5, 0.0], [-1.5, 0.0]]          # symmetric: centroid of 1, 2 is zero
    r = law(p, np.zeros((3, 2)), combination=combination)
    assert r.threats[0] == 2
    np.testing.assert_allclose(r.accelerations[0], [-A_MAX, 0.0])  # ties: first neighbour


def test_far_apart_untouched_and_nominal_projected():
    p = np.array([[0.0, 0.0], [100.0, 0.0], [0.0, 100.0]])
    v = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 0.0]])
    a_nom = np.array([[0.3, -0.4], [5.0, 0.0], [0.0, 0.0]])
    r = law(p, v, a_nom)
    assert not r.active.any() and (r.threats == 0).all()
    np.testing.assert_allclose(r.accelerations, [[0.3, -0.4], [A_MAX, 0.0], [0.0, 0.0]])
    np.testing.assert_array_equal(r.nominal, r.accelerations)


def test_single_vehicle():
    r = law([[1.0, 2.0]], [[3.0, 0.0]], np.array([[0.1, 0.2]]))
    assert not r.active[0] and np.array_equal(r.accelerations, [[0.1, 0.2]])


def test_unknown_combination_raises():
    with pytest.raises(ValueError, match="'bogus'.*paper.*centroid.*largest"):
        law([[0.0, 0.0]], [[0.0, 0.0]], combination="bogus")


# --- shapes, degenerate inputs, invariants --------------------------------------------------


@pytest.mark.parametrize("combination", COMBOS)
def test_batch_equals_loop(combination):
    rng = np.random.default_rng(0)
    b, n = 6, 7
    p = rng.uniform(-6, 6, (b, n, 2))
    v = rng.uniform(-3, 3, (b, n, 2))
    a_nom = rng.uniform(-3, 3, (b, n, 2))
    a_max = rng.uniform(0.5, 2.5, (b, n))
    kw = dict(d_min=D_MIN, dt=DT, combination=combination)
    batch = many_vehicle_law(p, v, a_nom, a_max=a_max, **kw)
    assert batch.accelerations.shape == (b, n, 2) and batch.threats.shape == (b, n)
    assert batch.active.any() and not batch.active.all()
    for k in range(b):
        one = many_vehicle_law(p[k], v[k], a_nom[k], a_max=a_max[k], **kw)
        for field in ("accelerations", "active", "threats", "nominal"):
            np.testing.assert_array_equal(getattr(batch, field)[k], getattr(one, field))


@pytest.mark.parametrize("combination", COMBOS)
@pytest.mark.parametrize("p, v", [
    (np.zeros((3, 2)), np.zeros((3, 2))),                                  # all coincident
    (np.zeros((2, 2)), np.zeros((2, 2))),                                  # coincident, at rest
    (np.zeros((2, 2)), np.array([[1.0, 0.0], [-1.0, 0.0]])),               # coincident, moving
    (np.array([[-5.0, 0.0], [5.0, 0.0]]), np.array([[3.0, 0.0], [-3.0, 0.0]])),  # head-on
    (np.array([[0.0, 0.0], [2.0, 0.0], [-2.0, 0.0], [0.0, 2.0], [0.0, -2.0]]), np.zeros((5, 2))),
])
def test_degenerate_inputs_no_nan(combination, p, v):
    r = law(p, v, combination=combination)
    assert np.isfinite(r.accelerations).all()
    assert r.active.all()
    np.testing.assert_allclose(np.linalg.norm(r.accelerations, axis=-1), A_MAX)
    if len(p) == 2:  # symmetric pair: opposite accelerations, so they separate / sidestep
        np.testing.assert_allclose(r.accelerations[0], -r.accelerations[1])


coord = st.integers(-3, 3).map(float)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(coord, coord, coord, coord, coord, coord), min_size=1, max_size=6),
       st.sampled_from(COMBOS), st.booleans())
def test_invariants(rows, combination, margin):
    x = np.array(rows)
    p, v, a_nom = x[:, :2], x[:, 2:4] / 2.0, x[:, 4:]
    r = law(p, v, a_nom, combination=combination, margin=margin)
    speed = np.linalg.norm(r.accelerations, axis=-1)
    assert np.isfinite(r.accelerations).all()
    assert (speed <= A_MAX * (1 + 1e-12)).all()
    np.testing.assert_allclose(speed[r.active], A_MAX)
    np.testing.assert_array_equal(r.accelerations[~r.active], r.nominal[~r.active])
    assert np.array_equal(r.active, r.threats > 0)


# --- closed loop ----------------------------------------------------------------------------


def clip_norm(a, limit):
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    return a * np.minimum(1.0, limit / np.maximum(n, 1e-12))


def pd_nominal(p, v, goal, v_cap=3.0):
    """``0.5 (goal - p) - 1.2 v`` with the commanded speed capped at 3 m/s, saturated at a_max."""
    return clip_norm(1.2 * (clip_norm(0.5 / 1.2 * (goal - p), v_cap) - v), A_MAX)


def closed_loop_min_separation(p, goal, steps, substeps=10, **kw):
    """Exact ZOH integration; min pair distance, sampled ``substeps`` times within each step."""
    v = np.zeros_like(p)
    iu = np.triu_indices(len(p), 1)
    tau = np.linspace(0.0, DT, substeps + 1)[1:, None, None]
    d_seen = np.inf
    for _ in range(steps):
        a = law(p, v, pd_nominal(p, v, goal), **kw).accelerations
        q = p + v * tau + 0.5 * a * tau**2                      # (substeps, N, 2)
        d_seen = min(d_seen, np.linalg.norm(q[:, :, None] - q[:, None], axis=-1)[:, iu[0], iu[1]].min())
        p, v = p + v * DT + 0.5 * a * DT**2, v + a * DT
    return d_seen


@pytest.mark.parametrize("combination", COMBOS)
@pytest.mark.parametrize("offset", [0.0, 0.3])
def test_two_vehicles_head_on_keep_d_min(combination, offset):
    p = np.array([[-10.0, 0.0], [10.0, offset]])
    assert closed_loop_min_separation(p, -p, steps=500, combination=combination) >= D_MIN


def test_less_agile_vehicle_reacts_earlier():
    # Head-on at 2 m/s each, 12 m apart. Vehicle 0 (a_max 0.5): L = 16/0.5 = 32 m -> active.
    # Vehicle 1 (a_max 2): L = 16/2 = 8 m, d_eff = 2.45 m, tip at 10.45 m < 12 m -> inactive.
    # Exactly on the axis, "paper" sees a straight edge and sidesteps; "centroid" brakes.
    p, v, a_max = [[0.0, 0.0], [12.0, 0.0]], [[2.0, 0.0], [-2.0, 0.0]], np.array([0.5, 2.0])
    for combination, a0 in (("centroid", [-0.5, 0.0]), ("paper", [0.0, -0.5])):
        r = law(p, v, a_max=a_max, combination=combination)
        np.testing.assert_array_equal(r.active, [True, False])
        np.testing.assert_allclose(r.accelerations[0], a0, atol=1e-15)


# --- the regions the law reports ------------------------------------------------------------


@pytest.mark.parametrize("margin", [True, False])
def test_law_regions_are_the_tested_capsules(margin):
    rng = np.random.default_rng(21)
    b, n = (4, 5), 6
    p = rng.uniform(-6.0, 6.0, b + (n, 2))
    v = rng.uniform(-3.0, 3.0, b + (n, 2))
    a_max = rng.uniform(0.5, 2.5, b + (n,))
    res = many_vehicle_law(p, v, np.zeros_like(p), d_min=D_MIN, a_max=a_max, dt=DT, margin=margin)
    regions = res.regions
    assert isinstance(regions, CapsuleRegions)
    threats = res.threats.reshape(-1, n)
    assert 0 < len(regions.copy) == threats.sum() and (threats == 0).any()
    np.testing.assert_array_equal(regions.copy, regions.pair_copy)
    flat_p, flat_v = p.reshape(-1, n, 2), v.reshape(-1, n, 2)
    row, (i, j) = regions.copy, regions.pairs.T
    assert np.all(i != j)
    np.testing.assert_array_equal(np.bincount(row * n + i, minlength=threats.size), threats.reshape(-1))
    # Exactly the law's capsule: around p_i, against v_ij, radius d_min plus the margin; j is in it.
    np.testing.assert_array_equal(regions.start, flat_p[row, i])
    v_ij = flat_v[row, j] - flat_v[row, i]
    length = avoid_length(v_ij, flat_v[row, i], a_max.reshape(-1, n)[row, i])
    np.testing.assert_allclose(regions.end - regions.start, capsule_segment(v_ij, length)[1], atol=1e-12)
    assert np.all(regions.radius > D_MIN)
    assert np.all(point_segment_distance(flat_p[row, j], regions.start, regions.end) <= regions.radius)
    # select(): one outline per pair, j inside it (the polygon's chords cut at most r (1 - cos(pi/48))).
    rendering = pytest.importorskip("ca_env.rendering")
    if not hasattr(rendering, "capsule_polygons"):
        pytest.skip("ca_env.rendering.capsule_polygons not there yet")
    from matplotlib.path import Path

    for copy in range(threats.shape[0]):
        outlines, pairs = regions.select(copy)
        assert len(outlines) == len(pairs) == threats[copy].sum()
        for outline, (a, k), radius in zip(outlines, pairs, regions.radius[regions.copy == copy]):
            point = flat_p[copy, k]
            gap = point_segment_distance(point, outline, np.roll(outline, -1, axis=0)).min()
            assert Path(outline).contains_point(point) or gap <= (1.0 - np.cos(np.pi / 48)) * radius, (copy, a, k)


def test_law_regions_empty_when_nothing_active():
    p = np.array([[[0.0, 0.0], [100.0, 0.0], [0.0, 100.0]]] * 2)
    res = law(p, np.zeros_like(p))
    assert not res.active.any()
    assert res.regions.copy.shape == (0,) and res.regions.pairs.shape == (0, 2)
    assert res.regions.start.shape == res.regions.end.shape == (0, 2)
    if hasattr(pytest.importorskip("ca_env.rendering"), "capsule_polygons"):
        outlines, pairs = res.regions.select(1)
        assert outlines == [] and pairs.shape == (0, 2)
    one = law([[0.0, 0.0], [1.0, 0.0]], np.zeros((2, 2)))  # unbatched: row 0
    np.testing.assert_array_equal(one.regions.copy, [0, 0])
    np.testing.assert_array_equal(one.regions.pairs, [[0, 1], [1, 0]])
