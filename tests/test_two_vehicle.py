"""Tests for the two-vehicle law (Sec. III of Hoffmann & Tomlin 2008; docs/paper-notes.md sections 1-4)."""

import numpy as np
import pytest
from matplotlib.path import Path

from shield.geometry import norm, point_segment_distance, rotate
from shield.margin import sampled_data_margin
from shield.testing import brute_force_in_avoid_set, brute_force_max_min_distance, min_distance_constant_acceleration
from shield.two_vehicle import (
    TwoVehicleRegions,
    _frame,
    _into_frame,
    _out_of_frame,
    alpha_for,
    avoid_set_polygon,
    boundary_point,
    closest_approach_angle,
    critical_angle,
    evasion_direction,
    in_avoid_set,
    optimal_closest_approach_angle,
    rotation_angle,
    to_rotated_frame,
    two_vehicle_law,
)

D_MIN, A_MAX, DT = 2.0, 1.7, 0.05


def random_states(rng, n, d, alpha, vmax=8.0):
    """Relative states concentrated around the avoid set, in random orientations."""
    speed = rng.uniform(0.0, vmax, n)
    y_top = d + speed**2 / (2 * alpha)
    rot = np.stack([rng.uniform(-1.3 * d, 1.3 * d, n), rng.uniform(-1.2 * d, 1.2 * y_top, n)], -1)
    phi = rng.uniform(-np.pi, np.pi, n)
    return rotate(rot, phi), rotate(np.stack([np.zeros(n), -speed], -1), phi)


# --- eq. (14): rotation sign -------------------------------------------------------------------

def test_rotation_sign_printed_vs_corrected():
    v = np.array([[1.0, 2.0], [-3.0, 0.5], [0.0, -4.0], [-2.0, -2.0]])
    speed = norm(v)
    printed = np.arctan2(v[:, 1], v[:, 0]) - np.pi / 2
    np.testing.assert_allclose(rotate(v, -printed), np.c_[np.zeros(4), speed], atol=1e-12)
    np.testing.assert_allclose(rotate(v, -rotation_angle(v)), np.c_[np.zeros(4), -speed], atol=1e-12)
    p = np.array([[0.3, -1.0], [2.0, 2.0], [5.0, 1.0], [-1.0, 0.0]])
    rot, s = to_rotated_frame(p, v)
    np.testing.assert_allclose(rot, rotate(p, -rotation_angle(v)), atol=1e-12)
    np.testing.assert_allclose(s, speed)
    assert rotation_angle(np.zeros(2)) == 0.0


def test_one_frame_into_and_back():
    # rotation_angle, to_rotated_frame and the evasion direction share one frame: R(-phi), R(+phi).
    rng = np.random.default_rng(7)
    v = np.concatenate([rng.normal(size=(50, 2)) * 3.0, [[0.0, 0.0], [1e-13, 0.0], [0.0, -2.0]]])
    p = rng.normal(size=v.shape) * 4.0
    c, s, speed = _frame(v)
    np.testing.assert_allclose(c * c + s * s, 1.0)
    np.testing.assert_allclose(_out_of_frame(_into_frame(p, c, s), c, s), p, atol=1e-12)
    moving = speed > 1e-12
    assert moving.sum() == 51  # not the zero and 1e-13 velocities: identity frame there
    np.testing.assert_allclose(_into_frame(v, c, s)[moving], np.c_[np.zeros(51), -speed[moving]], atol=1e-12)
    np.testing.assert_array_equal(_into_frame(p, c, s)[~moving], p[~moving])
    np.testing.assert_allclose(np.cos(rotation_angle(v)), c, atol=1e-15)
    np.testing.assert_allclose(np.sin(rotation_angle(v)), s, atol=1e-15)
    np.testing.assert_array_equal(to_rotated_frame(p, v)[0], _into_frame(p, c, s))
    assert np.all(np.abs(rotation_angle(v)) <= np.pi)


def test_printed_sign_disagrees_with_brute_force():
    # The printed sign maps rotated (x, y) to (-x, -y): the region test of -p.
    rng = np.random.default_rng(1)
    p, v = random_states(rng, 200, D_MIN, A_MAX)
    bf = brute_force_in_avoid_set(p, v, D_MIN, A_MAX, n_directions=180)
    assert np.mean(in_avoid_set(-p, v, D_MIN, A_MAX) != bf) > 0.05


# --- eqs. (15)-(17), hand-computed values ----------------------------------------------------

def test_critical_angle_and_boundary():
    assert critical_angle(6.0, 2.0, 1.7) == pytest.approx(np.arcsin(np.sqrt(2 * 2.0 * 1.7 / 36.0)))
    assert critical_angle(2.0, 2.0, 1.7) == pytest.approx(np.pi / 2)  # 2 d alpha = 6.8 > 4
    assert critical_angle(0.0, 2.0, 1.7) == pytest.approx(np.pi / 2)
    # theta0 = 0: (d, 0); theta_c: x = 0 (eq. 17 solves eq. 15 with x = 0).
    np.testing.assert_allclose(boundary_point(0.0, 6.0, 2.0, 1.7), [2.0, 0.0])
    assert boundary_point(critical_angle(6.0, 2.0, 1.7), 6.0, 2.0, 1.7)[0] == pytest.approx(0.0, abs=1e-12)
    # Slow head-on: top at the stopping distance d + v^2 / (2 alpha).
    np.testing.assert_allclose(boundary_point(np.pi / 2, 2.0, 2.0, 1.7), [0.0, 2.0 + 4.0 / 3.4], atol=1e-12)


def test_closest_approach_angle_inverts_eq16():
    theta = np.linspace(0.0, critical_angle(6.0, 2.0, 1.7), 7)
    y = boundary_point(theta, 6.0, 2.0, 1.7)[..., 1]
    np.testing.assert_allclose(closest_approach_angle(y, 6.0, 2.0, 1.7), theta, atol=1e-9)
    # Clipping outside [0, y_top].
    assert closest_approach_angle(-1.0, 6.0, 2.0, 1.7) == 0.0
    assert closest_approach_angle(1e3, 6.0, 2.0, 1.7) == pytest.approx(critical_angle(6.0, 2.0, 1.7))


@pytest.mark.parametrize("alpha", [1.7, 3.4])
def test_head_on_top_of_region(alpha):
    d, v_slow, v_fast = 2.0, 2.0, 6.0
    vel = np.array([0.0, -1.0])
    top = d + v_slow**2 / (2 * alpha)  # v^2 <= 2 d alpha: stopping distance
    assert in_avoid_set([0.0, top - 1e-6], v_slow * vel, d, alpha)
    assert not in_avoid_set([0.0, top + 1e-6], v_slow * vel, d, alpha)
    # v^2 > 2 d alpha: swerving beats braking, the top is v sqrt(2 d / alpha) < stopping distance.
    top = v_fast * np.sqrt(2 * d / alpha)
    assert top < d + v_fast**2 / (2 * alpha)
    assert in_avoid_set([0.0, top - 1e-6], v_fast * vel, d, alpha)
    assert not in_avoid_set([0.0, top + 1e-6], v_fast * vel, d, alpha)
    probe = np.array([[0.0, top - 1e-2], [0.0, top + 1e-2]])
    np.testing.assert_array_equal(brute_force_in_avoid_set(probe, v_fast * vel, d, alpha), [True, False])


# --- brute-force reference -------------------------------------------------------------------

def test_min_distance_constant_acceleration():
    # Straight line (a = 0) passing 1 m from the origin; parabola reaching rest at x = 1.
    assert min_distance_constant_acceleration([-5.0, 1.0], [1.0, 0.0], [0.0, 0.0]) == pytest.approx(1.0)
    assert min_distance_constant_acceleration([3.0, 0.0], [-2.0, 0.0], [1.0, 0.0]) == pytest.approx(1.0)
    assert min_distance_constant_acceleration([3.0, 0.0], [-2.0, 0.0], [1.0, 0.0], horizon=0.5) == pytest.approx(2.125)
    assert min_distance_constant_acceleration([3.0, 0.0], [2.0, 0.0], [1.0, 0.0]) == pytest.approx(3.0)
    rng = np.random.default_rng(2)
    p, v, a = rng.normal(size=(3, 200, 2)) * np.array([4.0, 2.0, 1.0])[:, None, None]
    t = np.linspace(0.0, 30.0, 10001)[:, None, None]
    sampled = norm(p + v * t + 0.5 * a * t * t).min(axis=0)
    exact = min_distance_constant_acceleration(p, v, a, horizon=30.0)
    assert np.all(exact <= sampled + 1e-12) and np.all(sampled - exact < 1e-3)


@pytest.mark.parametrize("d_min, alpha", [(2.0, 1.7), (2.0, 3.4), (1.0, 0.5), (3.0, 6.0)])
def test_agrees_with_brute_force(d_min, alpha):
    rng = np.random.default_rng(int(10 * d_min + alpha))
    p, v = random_states(rng, 330, d_min, alpha)
    max_min = brute_force_max_min_distance(p, v, alpha)
    far = np.abs(max_min - d_min) > 1e-3
    agree = np.mean(in_avoid_set(p, v, d_min, alpha)[far] == (max_min < d_min)[far])
    assert far.sum() >= 300
    assert 0.2 < np.mean(max_min < d_min) < 0.8  # both classes well represented
    assert agree >= 0.995, agree


def test_alpha_for():
    assert alpha_for(1.7, 1.0, "single") == 1.7
    assert alpha_for(1.7, 1.0, "cooperative") == pytest.approx(2.7)
    with pytest.raises(ValueError, match="bogus"):
        alpha_for(1.0, 1.0, "bogus")


# --- degenerate inputs, consistency ----------------------------------------------------------

DEGENERATE = np.array([
    [[0.0, 0.0], [0.0, 0.0]],    # coincident, at rest
    [[0.0, 0.0], [1.0, -2.0]],   # coincident, moving
    [[3.0, 0.0], [0.0, 0.0]],    # zero relative velocity
    [[0.0, 5.0], [0.0, -4.0]],   # exactly head-on
    [[1.0, 1.0], [1e-300, 0.0]],
    [[0.0, 2.0], [0.0, -6.0]],   # head-on, on the keepout circle
    [[1e-13, 0.0], [1.0, 0.0]],  # nearly coincident, moving apart
])


def test_no_nan_at_degenerate_inputs():
    p, v = DEGENERATE[:, 0], DEGENERATE[:, 1]
    for value in (rotation_angle(v), to_rotated_frame(p, v)[0], in_avoid_set(p, v, D_MIN, A_MAX),
                  closest_approach_angle(p[:, 1], norm(v), D_MIN, A_MAX),
                  min_distance_constant_acceleration(p, v, np.zeros(2)),
                  brute_force_max_min_distance(p, v, A_MAX, n_directions=36)):
        assert np.all(np.isfinite(value))
    u = evasion_direction(p, v, D_MIN, A_MAX)
    np.testing.assert_allclose(norm(u), 1.0)
    res = two_vehicle_law(np.stack([np.zeros_like(p), p], 1), np.stack([np.zeros_like(v), v], 1),
                          np.zeros((len(p), 2, 2)), d_min=D_MIN, a_max=A_MAX, dt=DT)
    assert np.all(np.isfinite(res.accelerations)) and res.active[0].all()
    np.testing.assert_array_equal(res.accelerations[0, 0], -res.accelerations[0, 1])  # p = v = 0 tie-break


def test_evasion_direction_antisymmetric():
    rng = np.random.default_rng(3)
    p, v = random_states(rng, 2000, D_MIN, A_MAX)
    p, v = np.concatenate([p, DEGENERATE[1:, 0]]), np.concatenate([v, DEGENERATE[1:, 1]])
    for alpha in (A_MAX, 2 * A_MAX):
        u_ij, u_ji = evasion_direction(p, v, D_MIN, alpha), evasion_direction(-p, -v, D_MIN, alpha)
        np.testing.assert_array_equal(u_ij, -u_ji)
        np.testing.assert_array_equal(in_avoid_set(p, v, D_MIN, alpha), in_avoid_set(-p, -v, D_MIN, alpha))


def test_evasion_direction_values():
    # Head-on along x, j at +x approaching, at the top of the region, slow enough that the top
    # is the stopping point: theta0 = pi/2, i brakes, i.e. accelerates along -x.
    u = evasion_direction([2.0 + 4.0 / 3.4, 0.0], [-2.0, 0.0], 2.0, 1.7)
    np.testing.assert_allclose(u, [-1.0, 0.0], atol=1e-6)
    # Moving apart: straight away from j.
    np.testing.assert_allclose(evasion_direction([0.0, 3.0], [0.0, 1.0], 2.0, 1.7), [0.0, -1.0])
    # Relative state following -alpha * u_i (= j's push) from a boundary point reaches d_min.
    theta = np.linspace(0.05, critical_angle(6.0, 2.0, 1.7) - 0.05, 5)
    for mirror in (1.0, -1.0):
        rot = boundary_point(theta, 6.0, 2.0, 1.7) * [mirror, 1.0]
        phi = 0.7
        p, v = rotate(rot, phi), rotate(np.array([0.0, -6.0]), phi) + np.zeros_like(rot)
        acc = -1.7 * evasion_direction(p, v, 2.0, 1.7)
        np.testing.assert_allclose(min_distance_constant_acceleration(p, v, acc), 2.0, atol=1e-6)


@pytest.mark.parametrize("d_min, alpha", [(2.0, 1.7), (2.0, 3.4), (1.0, 0.5)])
def test_optimal_direction_attains_brute_force_max_min(d_min, alpha):
    rng = np.random.default_rng(4)
    p, v = random_states(rng, 300, d_min, alpha)
    approaching = to_rotated_frame(p, v)[0][:, 1] > 0
    p, v = p[approaching], v[approaching]
    best = brute_force_max_min_distance(p, v, alpha)
    ours = min_distance_constant_acceleration(p, v, -alpha * evasion_direction(p, v, d_min, alpha))
    np.testing.assert_allclose(ours, best, atol=1e-9)
    # The paper's y-only angle is optimal on the boundary but not inside the set.
    paper = min_distance_constant_acceleration(
        p, v, -alpha * evasion_direction(p, v, d_min, alpha, paper_angle=True))
    assert np.max(best - paper) > 0.1


def test_optimal_angle_equals_paper_angle_on_boundary():
    for speed in (1.0, 2.6, 6.0):
        theta = np.linspace(0.0, critical_angle(speed, 2.0, 1.7), 9)[1:]
        rot = boundary_point(theta, speed, 2.0, 1.7)
        np.testing.assert_allclose(optimal_closest_approach_angle(rot, speed, 1.7), theta, atol=1e-7)
        np.testing.assert_allclose(closest_approach_angle(rot[:, 1], speed, 2.0, 1.7), theta, atol=1e-7)


def exact_max_min(p, v, alpha):
    """Exact max-min distance: the state-optimal direction attains it (test above)."""
    return min_distance_constant_acceleration(p, v, -alpha * evasion_direction(p, v, D_MIN, alpha))


@pytest.mark.parametrize("alpha", [A_MAX, 2 * A_MAX])
def test_optimal_evasion_never_loses_max_min(alpha):
    # Holding the optimal direction for a step keeps that trajectory available: max-min can't drop.
    rng = np.random.default_rng(5)
    p, v = random_states(rng, 400, D_MIN, alpha)
    acc = -alpha * evasion_direction(p, v, D_MIN, alpha)
    after = exact_max_min(p + v * DT + 0.5 * acc * DT**2, v + acc * DT, alpha)
    assert np.all(after >= exact_max_min(p, v, alpha) - 1e-9)


@pytest.mark.parametrize("alpha_mode", ["single", "cooperative"])
def test_margin_covers_one_nominal_step(alpha_mode):
    # The lemma the law's safety rests on (shield/margin.py): from just outside A(d_min + m),
    # one step of any relative acceleration |a| <= 2 a_max stays outside A(d_min).
    alpha = alpha_for(A_MAX, A_MAX, alpha_mode)
    ang = np.linspace(0.0, 2 * np.pi, 36, endpoint=False)
    acc = np.concatenate([2 * A_MAX * np.stack([np.cos(ang), np.sin(ang)], -1), np.zeros((1, 2))])
    worst = np.inf
    for speed in np.linspace(0.0, 12.0, 13):
        d_eff = D_MIN + sampled_data_margin(speed, 2 * A_MAX, alpha, DT)
        theta = np.linspace(0.0, critical_angle(speed, d_eff, alpha), 40)
        edge = boundary_point(theta, speed, d_eff, alpha) * (1 + 1e-9)
        edge = np.concatenate([edge, edge * [-1, 1], d_eff * np.stack([np.cos(-theta), np.sin(-theta)], -1)])
        vel = np.array([0.0, -speed]) + acc * DT
        worst = min(worst, exact_max_min(edge[:, None] + [0.0, -speed * DT] + 0.5 * acc * DT**2, vel, alpha).min())
    assert worst >= D_MIN - 1e-9  # tight (to ~1e-10) head-on from rest


# --- the law ---------------------------------------------------------------------------------

def test_two_vehicle_law_rejects_other_n():
    with pytest.raises(ValueError, match="exactly 2 vehicles.*many-vehicle"):
        two_vehicle_law(np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 2)), d_min=2.0, a_max=1.7, dt=0.05)
    with pytest.raises(ValueError, match="alpha_mode"):
        two_vehicle_law(np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2)), d_min=2.0, a_max=1.7, dt=0.05,
                        alpha_mode="x")


def test_two_vehicle_law_pass_through_and_override():
    p = np.array([[[0.0, 0.0], [50.0, 0.0]], [[0.0, 0.0], [4.0, 0.0]]])
    v = np.array([[[1.0, 0.0], [-1.0, 0.0]], [[3.0, 0.0], [-3.0, 0.0]]])
    nominal = np.array([[[5.0, 0.0], [0.0, 0.1]]] * 2)
    res = two_vehicle_law(p, v, nominal, d_min=2.0, a_max=np.array([1.7, 1.0]), dt=0.05)
    np.testing.assert_allclose(res.nominal[0], [[1.7, 0.0], [0.0, 0.1]])
    np.testing.assert_array_equal(res.active, [[False, False], [True, True]])
    np.testing.assert_array_equal(res.threats, [[0, 0], [1, 1]])
    np.testing.assert_allclose(res.accelerations[0], res.nominal[0])
    np.testing.assert_allclose(norm(res.accelerations[1]), [1.7, 1.0])


def simulate(p0, v0, goals, worst, alpha_mode, steps=600, paper_angle=False):
    """Exact zero-order-hold integration of the shielded loop over a batch of scenarios.

    ``worst`` (S,) bool: nominal is full a_max straight at the other vehicle; else a PD to
    ``goals``. Returns the (S,) minimum sampled and continuous-time separations.
    """
    p, v = p0.copy(), v0.copy()
    sampled, continuous = [], []
    for _ in range(steps):
        pd = (goals - p) - 1.8 * v if goals is not None else 0.0
        nominal = np.where(np.asarray(worst)[:, None, None], 10.0 * (p[:, ::-1] - p), pd)
        a = two_vehicle_law(p, v, nominal, d_min=D_MIN, a_max=A_MAX, dt=DT, alpha_mode=alpha_mode,
                            paper_angle=paper_angle).accelerations
        rp, rv, ra = p[:, 1] - p[:, 0], v[:, 1] - v[:, 0], a[:, 1] - a[:, 0]
        continuous.append(min_distance_constant_acceleration(rp, rv, ra, horizon=DT))
        p, v = p + v * DT + 0.5 * a * DT**2, v + a * DT
        sampled.append(norm(p[:, 1] - p[:, 0]))
    return np.min(sampled, axis=0), np.min(continuous, axis=0)


def test_closed_loop_regression_paper_angle():
    # Random-search find (cooperative, worst-case nominal): detected with max-min distance
    # 2.03 m > d_min, but the paper's y-only angle then lets it fall to 1.970 m.
    p0 = np.array([[[8.7, 0.4], [5.9, 4.8]]])
    v0 = np.array([[[-5.1, 2.8], [-5.5, 3.4]]])
    sampled, continuous = simulate(p0, v0, None, [True], "cooperative", steps=200)
    assert sampled.min() >= D_MIN and continuous.min() >= D_MIN
    _, continuous = simulate(p0, v0, None, [True], "cooperative", steps=200, paper_angle=True)
    assert continuous.min() < D_MIN


def crossing_scenarios():
    """Head-on and crossing at several angles, from rest and at 4 m/s, PD and worst nominal."""
    angles = np.deg2rad([180.0, 179.0, 150.0, 120.0, 90.0, 60.0, 30.0])
    u0 = np.tile([1.0, 0.0], (len(angles), 1))
    u = np.stack([u0, rotate(u0, angles)], 1)  # (7, 2, 2) directions of travel
    cases = [(speed, worst) for speed in (0.0, 4.0) for worst in (False, True)]
    p0 = np.concatenate([-20.0 * u for _ in cases])
    v0 = np.concatenate([speed * u for speed, _ in cases])
    worst = np.concatenate([np.full(len(angles), w) for _, w in cases])
    return p0, v0, -p0, worst


@pytest.mark.parametrize("alpha_mode", ["single", "cooperative"])
def test_closed_loop_keeps_separation(alpha_mode):
    p0, v0, goals, worst = crossing_scenarios()
    sampled, continuous = simulate(p0, v0, goals, worst, alpha_mode)
    assert np.all(sampled >= D_MIN), sampled
    assert np.all(continuous >= D_MIN), continuous


# --- the avoid-set polygon (drawing) -----------------------------------------------------------

@pytest.mark.parametrize("incoming", [(1.0, 0.0), (0.0, 1.0), (-0.6, 0.8)])
def test_avoid_set_polygon_head_on_tip_is_stopping_distance(incoming):
    d_min, alpha, speed = 2.0, 1.7, 2.0  # v^2 = 4 <= 2 d_min alpha = 6.8: braking regime
    incoming = np.array(incoming)
    center = np.array([3.0, -4.0])
    # j sits upstream along `incoming` and flies towards i: v_ij = -speed * incoming.
    polygon = avoid_set_polygon(center, -speed * incoming, d_min, alpha)
    reach = (polygon - center) @ incoming
    assert reach.max() == pytest.approx(d_min + speed**2 / (2 * alpha), rel=1e-9)
    assert reach.min() == pytest.approx(-d_min, rel=1e-9)  # only the keepout disk downstream
    side = (polygon - center) @ np.array([-incoming[1], incoming[0]])
    assert side.max() >= d_min - 1e-9 and side.max() == pytest.approx(-side.min())  # mirror-symmetric


def test_avoid_set_polygon_fast_tip_and_zero_speed():
    d_min, alpha, speed = 2.0, 1.7, 6.0  # swerving beats braking: tip at v sqrt(2 d / alpha)
    polygon = avoid_set_polygon([0.0, 0.0], [-speed, 0.0], d_min, alpha)
    assert polygon[:, 0].max() == pytest.approx(speed * np.sqrt(2 * d_min / alpha), rel=1e-9)
    circle = avoid_set_polygon([1.0, 1.0], [0.0, 0.0], d_min, alpha)
    np.testing.assert_allclose(np.linalg.norm(circle - 1.0, axis=-1), d_min, atol=1e-9)


def test_avoid_set_polygon_matches_avoid_set_test():
    rng = np.random.default_rng(0)
    for _ in range(20):
        velocity = rng.normal(size=2) * rng.uniform(0.2, 6.0)
        alpha = rng.uniform(0.5, 4.0)
        polygon = avoid_set_polygon([0.0, 0.0], velocity, 2.0, alpha, n=64)
        assert np.all(in_avoid_set(0.99 * polygon, velocity, 2.0, alpha))
        assert not np.any(in_avoid_set(1.01 * polygon, velocity, 2.0, alpha))


def test_avoid_set_polygon_counter_clockwise_and_rejects_bad_arguments():
    polygon = avoid_set_polygon([0.0, 0.0], [1.0, -3.0], 2.0, 1.7)
    x, y = polygon[:, 0], polygon[:, 1]
    assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0.0  # shoelace: CCW
    for bad in ({"d_min": 0.0}, {"alpha": -1.0}, {"alpha": np.inf}, {"n": 2}):
        kw = {"d_min": 2.0, "alpha": 1.7, "n": 32, **bad}
        with pytest.raises(ValueError):
            avoid_set_polygon([0.0, 0.0], [1.0, 0.0], **kw)


# --- the regions the law reports ---------------------------------------------------------------

def _inside_or_on(outline, point, tol):
    """``point`` inside the closed polygon ``outline``, or within ``tol`` of its boundary."""
    if Path(outline).contains_point(point):
        return True
    return point_segment_distance(point, outline, np.roll(outline, -1, axis=0)).min() <= tol


@pytest.mark.parametrize("alpha_mode", ["single", "cooperative"])
def test_law_regions_contain_the_neighbour(alpha_mode):
    rng = np.random.default_rng(11)
    p = rng.uniform(-5.0, 5.0, (6, 40, 2, 2))
    v = rng.uniform(-4.0, 4.0, (6, 40, 2, 2))
    a_max = rng.uniform(0.5, 3.0, (6, 40, 2))
    res = two_vehicle_law(p, v, np.zeros_like(p), d_min=D_MIN, a_max=a_max, dt=DT, alpha_mode=alpha_mode)
    regions = res.regions
    assert isinstance(regions, TwoVehicleRegions)
    active = res.active.reshape(-1, 2)
    assert 0 < active.sum() < active.size
    row, i = np.nonzero(active)
    np.testing.assert_array_equal(regions.copy, row)
    np.testing.assert_array_equal(regions.pairs, np.stack([i, 1 - i], -1))
    flat_p, flat_v, flat_a = p.reshape(-1, 2, 2), v.reshape(-1, 2, 2), a_max.reshape(-1, 2)
    speed = norm(flat_v[row, 1 - i] - flat_v[row, i])
    alpha = alpha_for(flat_a[row, i], flat_a[row, 1 - i], alpha_mode)
    np.testing.assert_array_equal(regions.alpha, alpha)
    np.testing.assert_allclose(regions.d_eff, D_MIN + sampled_data_margin(speed, flat_a[row].sum(-1), alpha, DT))
    checked = 0
    for copy in range(active.shape[0]):
        outlines, pairs = regions.select(copy, n=64)
        assert len(outlines) == len(pairs) == active[copy].sum()
        if not active[copy].any():
            assert pairs.shape == (0, 2)
            continue
        for outline, (a, b) in zip(outlines, pairs):
            assert outline.ndim == 2 and outline.shape[1] == 2
            assert _inside_or_on(outline, flat_p[copy, b], tol=1e-2), (copy, a, b)
            checked += 1
    assert checked == active.sum()


def test_law_regions_empty_when_nothing_active():
    p = np.array([[[0.0, 0.0], [50.0, 0.0]]] * 3)
    v = np.array([[[1.0, 0.0], [1.0, 0.0]]] * 3)
    res = two_vehicle_law(p, v, np.zeros_like(p), d_min=D_MIN, a_max=A_MAX, dt=DT)
    assert not res.active.any()
    assert res.regions.copy.shape == (0,) and res.regions.pairs.shape == (0, 2)
    outlines, pairs = res.regions.select(0)
    assert outlines == [] and pairs.shape == (0, 2)
    # Unbatched input is batch row 0.
    one = two_vehicle_law([[0.0, 0.0], [2.5, 0.0]], [[0.0, 0.0], [-2.0, 0.0]], np.zeros((2, 2)),
                          d_min=D_MIN, a_max=A_MAX, dt=DT)
    outlines, pairs = one.regions.select(0)
    np.testing.assert_array_equal(pairs, [[0, 1], [1, 0]])
    assert one.regions.select(1)[0] == []
