"""Tests for the two-vehicle law (Sec. III of Hoffmann & Tomlin 2008; NOTES.md sections 1-4)."""

import numpy as np
import pytest

from shield.geometry import norm, rotate
from shield.two_vehicle import (
    alpha_for,
    boundary_point,
    brute_force_in_avoid_set,
    brute_force_max_min_distance,
    closest_approach_angle,
    critical_angle,
    evasion_direction,
    in_avoid_set,
    min_distance_constant_acceleration,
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


def test_printed_sign_disagrees_with_brute_force():
    # The printed sign maps rotated (x, y) to (-x, -y): the region test of -p.
    rng = np.random.default_rng(1)
    p, v = random_states(rng, 300, D_MIN, A_MAX)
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
    t = np.linspace(0.0, 30.0, 30001)[:, None, None]
    sampled = norm(p + v * t + 0.5 * a * t * t).min(axis=0)
    exact = min_distance_constant_acceleration(p, v, a, horizon=30.0)
    assert np.all(exact <= sampled + 1e-12) and np.all(sampled - exact < 1e-3)


@pytest.mark.parametrize("d_min, alpha", [(2.0, 1.7), (2.0, 3.4), (1.0, 0.5), (3.0, 6.0)])
def test_agrees_with_brute_force(d_min, alpha):
    rng = np.random.default_rng(int(10 * d_min + alpha))
    p, v = random_states(rng, 400, d_min, alpha)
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


def simulate(p0, v0, goals, nominal_kind, alpha_mode, a_max=A_MAX, steps=600, margin=True):
    """Exact zero-order-hold integration of the shielded loop; batch of scenarios."""
    p, v = p0.copy(), v0.copy()
    sampled, continuous = [], []
    for _ in range(steps):
        if nominal_kind == "worst":  # full a_max straight at the other vehicle
            nominal = 10.0 * (p[:, ::-1] - p)
        else:  # PD to the goal on the far side
            nominal = 1.0 * (goals - p) - 1.8 * v
        a = two_vehicle_law(p, v, nominal, d_min=D_MIN, a_max=a_max, dt=DT, alpha_mode=alpha_mode,
                            margin=margin).accelerations
        rp, rv, ra = p[:, 1] - p[:, 0], v[:, 1] - v[:, 0], a[:, 1] - a[:, 0]
        continuous.append(min_distance_constant_acceleration(rp, rv, ra, horizon=DT))
        p, v = p + v * DT + 0.5 * a * DT**2, v + a * DT
        sampled.append(norm(p[:, 1] - p[:, 0]))
    return np.min(sampled, axis=0), np.min(continuous, axis=0)


def crossing_scenarios(speed):
    angles = np.deg2rad([180.0, 179.0, 150.0, 120.0, 90.0, 60.0, 30.0])
    u0 = np.array([1.0, 0.0])
    u1 = rotate(np.tile(u0, (len(angles), 1)), angles)
    u = np.stack([np.tile(u0, (len(angles), 1)), u1], 1)  # (S, 2, 2) directions of travel
    return -20.0 * u, speed * u, 20.0 * u


@pytest.mark.parametrize("alpha_mode", ["single", "cooperative"])
@pytest.mark.parametrize("nominal_kind, speed", [("pd", 0.0), ("pd", 4.0), ("worst", 0.0), ("worst", 4.0)])
def test_closed_loop_keeps_separation(alpha_mode, nominal_kind, speed):
    p0, v0, goals = crossing_scenarios(speed)
    sampled, continuous = simulate(p0, v0, goals, nominal_kind, alpha_mode)
    assert np.all(sampled >= D_MIN), sampled
    assert np.all(continuous >= D_MIN), continuous
