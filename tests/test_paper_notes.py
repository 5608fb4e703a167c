"""The figures docs/paper-notes.md reports as re-measured with this code (sections 1-5).

Each test recomputes one of them with the seeds given there; if one fails, the page is out
of date. Brute force: :mod:`shield.testing` (720 constant-direction relative accelerations plus
golden-section refinement); states within 1e-3 m of d_min are left out, as the grid decides them.
"""

import numpy as np
import pytest

from shield.geometry import norm, rotate
from shield.many_vehicle import avoid_length, capsule_segment, penetration
from shield.testing import brute_force_in_avoid_set, brute_force_max_min_distance, min_distance_constant_acceleration
from shield.two_vehicle import _in_avoid_set, in_avoid_set, two_vehicle_law

D_MIN, A_MAX, DT = 2.0, 1.7, 0.05


def states_near_the_set(seed, n, alpha, d=D_MIN, vmax=8.0):
    """Relative states around the avoid set (rotated-frame box), in random orientations."""
    rng = np.random.default_rng(seed)
    speed = rng.uniform(0.0, vmax, n)
    y_top = d + speed**2 / (2 * alpha)
    rot = np.stack([rng.uniform(-1.3 * d, 1.3 * d, n), rng.uniform(-1.2 * d, 1.2 * y_top, n)], -1)
    phi = rng.uniform(-np.pi, np.pi, n)
    return rotate(rot, phi), rotate(np.stack([np.zeros(n), -speed], -1), phi)


def brute_force(p, v, alpha):
    """``(trapped, decided)``: brute-force membership and the states far enough from the boundary."""
    max_min = brute_force_max_min_distance(p, v, alpha)
    return max_min < D_MIN, np.abs(max_min - D_MIN) > 1e-3


def test_section_1_printed_sign_of_eq_14():
    p, v = states_near_the_set(14, 400, A_MAX)
    trapped, decided = brute_force(p, v, A_MAX)
    phi_printed = np.arctan2(v[:, 1], v[:, 0]) - np.pi / 2
    np.testing.assert_allclose(rotate(v, -phi_printed), np.c_[np.zeros(400), norm(v)], atol=1e-12)  # (0, +v)
    printed = _in_avoid_set(p, rotate(p, -phi_printed), norm(v), D_MIN, A_MAX)
    corrected = in_avoid_set(p, v, D_MIN, A_MAX)
    assert decided.sum() == 399 and trapped[decided].sum() == 159
    assert (printed != trapped)[decided].sum() == 73
    assert (~printed & trapped)[decided].sum() == 54  # printed sign calls a trapped state safe
    assert (corrected != trapped)[decided].sum() == 0


def test_section_2_equations_are_exact_for_relative_authority_alpha():
    p, v = states_near_the_set(15, 400, 2 * A_MAX)
    disagreements = {}
    for true_alpha in (A_MAX, 2 * A_MAX):
        trapped, decided = brute_force(p, v, true_alpha)
        for eq_alpha in (A_MAX, 2 * A_MAX):
            disagreements[true_alpha, eq_alpha] = int((in_avoid_set(p, v, D_MIN, eq_alpha) != trapped)[decided].sum())
    assert disagreements == {(A_MAX, A_MAX): 0, (A_MAX, 2 * A_MAX): 43, (2 * A_MAX, A_MAX): 43, (2 * A_MAX, 2 * A_MAX): 0}


@pytest.mark.parametrize("alpha", [A_MAX, 2 * A_MAX])
@pytest.mark.parametrize("speed", [1.0, 2.0, 4.0, 6.0, 8.0])
def test_section_3_head_on_tip(alpha, speed):
    lo, hi = 0.0, 100.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if in_avoid_set([0.0, mid], [0.0, -speed], D_MIN, alpha) else (lo, mid)
    stopping = D_MIN + speed**2 / (2 * alpha)
    expected = stopping if speed**2 <= 2 * D_MIN * alpha else speed * np.sqrt(2 * D_MIN / alpha)
    assert lo == pytest.approx(expected, abs=1e-9) and expected <= stopping
    probe = np.array([[0.0, lo - 1e-2], [0.0, lo + 1e-2]])
    np.testing.assert_array_equal(brute_force_in_avoid_set(probe, [0.0, -speed], D_MIN, alpha), [True, False])


def test_section_4_paper_margin_fails_ours_holds():
    # Worst nominal (full a_max at each other), cooperative alpha: from this start (outside the
    # set), the paper's v_ij dt margin lets the pair reach 1.885 m; shield/margin.py's keeps d_min.
    p0 = np.array([[[0.0, 0.0], [3.6262568106515616, -5.403559576567699]]])
    v0 = np.array([[[0.33596541167114496, -0.5006289439563808], [-0.8940908821056671, 1.185130161063626]]])
    for margin, check in ((False, lambda d: d < 1.9), (True, lambda d: d >= D_MIN)):
        p, v, closest = p0.copy(), v0.copy(), np.inf
        for _ in range(200):
            a = two_vehicle_law(p, v, 10.0 * (p[:, ::-1] - p), d_min=D_MIN, a_max=A_MAX, dt=DT,
                                alpha_mode="cooperative", margin=margin).accelerations
            closest = min(closest, min_distance_constant_acceleration(
                p[:, 1] - p[:, 0], v[:, 1] - v[:, 0], a[:, 1] - a[:, 0], horizon=DT).min())
            p, v = p + v * DT + 0.5 * a * DT**2, v + a * DT
        assert check(closest), (margin, closest)


def test_section_5_capsule_contains_the_two_vehicle_set():
    rng = np.random.default_rng(5)
    n = 20000
    v_i, v_j = rng.uniform(-4, 4, (2, n, 2))
    v = v_j - v_i
    length = avoid_length(v, v_i, A_MAX)
    p = rng.uniform(-1, 1, (n, 2)) * (D_MIN + length + 1.0)[:, None]
    depth, _, _ = penetration(p, *capsule_segment(v, length), D_MIN)
    in_capsule = depth >= 0.0
    for alpha in (A_MAX, 2 * A_MAX):
        in_two = in_avoid_set(p, v, D_MIN, alpha)
        assert in_two.sum() > 500 and not np.any(in_two & ~in_capsule)
    assert np.sum(in_capsule & ~in_avoid_set(p, v, D_MIN, A_MAX)) > 0.3 * in_capsule.sum()  # and larger
