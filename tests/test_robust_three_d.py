"""The robust law in space (issue 26, item 4; docs/robust-law.md, "In D dimensions"): hand values in 3-D, the two
engines bit for bit, zero violations counted from actual positions (the ellipsoid included), and bad 3-D input."""

import numpy as np
import pytest

from agents import GoalSeeker
from ca_env import EnvConfig, SwarmCore
from shield import Shield
from shield.robust import certified_start, robust_law, robust_view_law, stopping_gaps, stopping_length
from shield.robust.options import FAN_SPACE, SLACK
from shield.robust.primitives import SPACE
from shield.testing import robust_on_both_engines, same_outputs

D_MIN, A_MAX, DT = 2.0, 1.7, 0.05


def _both(positions, velocities, nominal, **options):
    """The law under both engines, which must agree bit for bit; the numpy engine's result."""
    return robust_on_both_engines(positions, velocities, nominal, d_min=D_MIN, a_max=A_MAX, dt=DT, **options)


# --- hand values ---------------------------------------------------------------------------------


def test_a_head_on_pair_on_the_z_axis():
    # Two vehicles 6 m apart on the z axis closing at 3 m/s each: their stopping segments (length l(3)) point at
    # each other, 6 - 2 l(3) apart; the pair is a threat and coasting fails, so both override.
    positions = [[0.0, 0.0, 3.0], [0.0, 0.0, -3.0]]
    velocities = [[0.0, 0.0, -3.0], [0.0, 0.0, 3.0]]
    length = 9.0 / (2 * A_MAX) + min(A_MAX * DT * DT / 8, 3.0 * DT / 2)
    assert float(stopping_length(3.0, A_MAX, DT)) == pytest.approx(length, rel=1e-15)
    gaps = stopping_gaps(positions, velocities, a_max=A_MAX, dt=DT)
    assert gaps[0, 1] == gaps[1, 0] == pytest.approx(6.0 - 2 * length, abs=1e-12)
    assert not certified_start(positions, velocities, d_min=D_MIN, a_max=A_MAX, dt=DT)[0, 1]
    result = _both(positions, velocities, np.zeros((2, 3)))
    assert result.threats.tolist() == [1, 1] and result.engaged.all()
    # Outside S and closing: the pair recovers; each vehicle pushes away along the axis at full authority.
    assert result.accelerations[0, 2] > 0.0 > result.accelerations[1, 2]
    np.testing.assert_allclose(np.linalg.norm(result.accelerations, axis=-1), A_MAX, rtol=1e-12)


def test_a_head_on_vertical_pair_inside_s_turns_apart_as_in_the_plane():
    # 7.85 m apart on the z axis, closing at 3 m/s each: the stopping segments are 7.85 - 2 l(3) = 2.55 m apart (S
    # holds) and the corridors 7.85 - 2 (0.15 + 9 / 3.4) = 2.26 m, below d_min + 2 rho = 2.31 m: a threat. Each
    # nominal accelerates at the other at full authority, which fails the certificate; the right-of-way aims of
    # the two headings (down and up) are -x and +x at full authority, which pass: the pair parts sideways, as a
    # planar head-on pair does.
    positions = [[0.0, 0.0, 3.925], [0.0, 0.0, -3.925]]
    velocities = [[0.0, 0.0, -3.0], [0.0, 0.0, 3.0]]
    nominal = [[0.0, 0.0, -A_MAX], [0.0, 0.0, A_MAX]]
    assert certified_start(positions, velocities, d_min=D_MIN, a_max=A_MAX, dt=DT)[0, 1]
    result = _both(positions, velocities, nominal)
    assert result.active.all() and result.threats.tolist() == [1, 1]
    np.testing.assert_allclose(result.accelerations, [[-A_MAX, 0.0, 0.0], [A_MAX, 0.0, 0.0]], atol=1e-12)


def test_a_pair_offset_vertically_flies_its_nominal():
    # Crossing paths 2.5 m apart in altitude (along x at z = 0, along y at z = 2.5), 3 m short of the crossing: the
    # corridors (0.15 + 9 / 3.4 = 2.80 m long) end 0.2 m short of it, so in the plane they are 0.28 m apart (a
    # threat), in space sqrt(0.2^2 + 0.2^2 + 2.5^2) = 2.52 m, above d_min + 2 rho = 2.31 m: no threat, and the
    # nominal passes. Skew segments crossing over each other are 2.5 m apart (an interior closest pair).
    positions = [[-3.0, 0.0, 0.0], [0.0, -3.0, 2.5]]
    velocities = [[3.0, 0.0, 0.0], [0.0, 3.0, 0.0]]
    nominal = [[0.5, 0.0, 0.0], [0.0, 0.5, 0.0]]
    far = np.array([[20.0, 0.0, 0.0], [0.0, 20.0, 2.5]])
    assert float(SPACE["segment_distance"](np.array(positions[0]), far[0], np.array(positions[1]), far[1])) == \
        pytest.approx(2.5, abs=1e-12)
    result = _both(positions, velocities, nominal)
    assert result.threats.tolist() == [0, 0] and not result.active.any()
    np.testing.assert_array_equal(result.accelerations, nominal)
    # The same pair in one plane is a threat.
    planar = _both(np.array(positions)[:, :2], np.array(velocities)[:, :2],
                   np.array(nominal)[:, :2])
    assert planar.threats.tolist() == [1, 1]


def test_the_segment_distance_in_space_against_brute_force():
    rng = np.random.default_rng(3)
    a, b, c, e = (rng.normal(0, 3, (400, 3)) for _ in range(4))
    b[:50] = a[:50]  # points
    e[50:100] = c[50:100] + 2.0 * (b[50:100] - a[50:100])  # parallel
    got = SPACE["segment_distance"](a, b, c, e)
    # Brute force: 401 points along the first segment, each one's exact distance to the second (its projection
    # clipped to the segment), the least of them.
    s = np.linspace(0.0, 1.0, 401)
    one = a[:, None, :] + s[None, :, None] * (b - a)[:, None, :]
    axis = (e - c)[:, None, :]
    length2 = np.maximum(np.sum(axis * axis, axis=-1, keepdims=True), 1e-300)
    t = np.clip(np.sum((one - c[:, None, :]) * axis, axis=-1, keepdims=True) / length2, 0.0, 1.0)
    brute = np.linalg.norm(one - (c[:, None, :] + t * axis), axis=-1).min(axis=1)
    assert np.all(got <= brute + 1e-12)  # a distance of two of the segments' points: never above the sampled one
    assert np.all(got >= brute - 0.05)  # and close to it (the grid's resolution)
    # Crossing in space: zero (rounding aside); the planar kernel's value where z = 0.
    assert float(SPACE["segment_distance"](np.array([-1.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0.0, -1, 0]),
                                           np.array([0.0, 1, 0]))) <= 1e-15


def test_the_fan_covers_the_sphere():
    directions = FAN_SPACE[np.isclose(np.linalg.norm(FAN_SPACE, axis=-1), 1.0)]
    assert FAN_SPACE.shape == (68, 3) and directions.shape == (34, 3)
    samples = np.random.default_rng(0).normal(size=(20000, 3))
    samples /= np.linalg.norm(samples, axis=-1, keepdims=True)
    worst = np.degrees(np.arccos(np.clip((samples @ directions.T).max(axis=1), -1, 1))).max()
    assert worst < 27.0
    # The planar fan is in it, lifted, in its order.
    from shield.robust.options import FAN
    np.testing.assert_array_equal(FAN_SPACE[:32, :2], np.stack([FAN.real, -FAN.imag], axis=-1))


# --- engines, episodes, safety ----------------------------------------------------------------------


def _fly(config, seed, engine, steps=None, check=None):
    """One GoalSeeker episode under the robust law; the smallest separation in the env's metric (the ellipsoid's
    with d_min_z) over the actual positions at every sample, and the violations counted from them."""
    core = SwarmCore(config)
    core.reset(seeds=[seed])
    shield = Shield.for_config("robust", config, engine=engine)
    policy = GoalSeeker.for_config(config)
    scale = np.array([1.0, 1.0, config.d_min / (config.d_min_z or config.d_min)])
    closest, violations, outputs = np.inf, 0, []
    for _ in range(config.max_steps if steps is None else steps):
        nominal = core.commanded_accelerations(policy.act_array(core.observe()))
        result = shield(core.positions, core.velocities, nominal, core.a_max)
        outputs.append(result)
        core.step(result.accelerations)
        p = core.positions[0] * scale
        distance = np.linalg.norm(p[:, None] - p[None], axis=-1)[np.triu_indices(config.n_agents, 1)]
        closest = min(closest, float(distance.min()))
        violations += int((distance < config.d_min - 1e-9).sum())
    return closest, violations, outputs, core


def test_the_engines_are_identical_over_a_3d_episode():
    config = EnvConfig(scenario="antipodal", n_agents=12, max_steps=120, dim=3)
    runs = [_fly(config, 0, engine) for engine in ("numpy", "compiled")]
    engaged = same_outputs(runs[0][2], runs[1][2])
    np.testing.assert_array_equal(runs[0][3].positions, runs[1][3].positions)
    assert engaged > 20


@pytest.mark.parametrize("scenario, n, d_min_z", [("antipodal", 8, None), ("random", 10, None), ("rings", 12, None),
                                                  ("antipodal", 8, 3.0), ("random", 10, 3.0)])
def test_zero_violations_over_seeds_in_space(scenario, n, d_min_z):
    config = EnvConfig(scenario=scenario, n_agents=n, max_steps=300, dim=3, d_min_z=d_min_z)
    for seed in range(4):
        closest, violations, _, core = _fly(config, seed, "compiled")
        assert violations == 0 and closest >= config.d_min - 1e-9, (seed, closest)
        assert core.positions.shape == (1, n, 3)


def test_received_views_in_space_are_identical_between_engines():
    rng = np.random.default_rng(1)
    b, n = 2, 6
    positions = rng.uniform(-6, 6, (b, n, 3))
    velocities = rng.normal(0, 1.5, (b, n, 3))
    views = np.broadcast_to(positions[:, None], (b, n, n, 3)).copy()
    view_velocities = np.broadcast_to(velocities[:, None], (b, n, n, 3)).copy()
    ages = np.full((b, n, n), 0.1)
    nominal = rng.normal(0, 1.0, (b, n, 3))
    results = [robust_view_law(views, view_velocities, ages, nominal, d_min=D_MIN, a_max=np.full((b, n), A_MAX),
                               dt=DT, position_noise=0.05, velocity_noise=0.05, engine=engine, certificate="stopping")
               for engine in ("numpy", "compiled")]  # the stopping certificate (the timed one: tests/test_timed_three_d.py)
    for field in ("accelerations", "active", "engaged", "threats"):
        assert np.array_equal(getattr(results[0], field), getattr(results[1], field)), field
    assert results[0].accelerations.shape == (b, n, 3) and results[0].threats.sum() > 0


# --- bad input -------------------------------------------------------------------------------------


def _state(n=3, d=3):
    rng = np.random.default_rng(0)
    return rng.uniform(-5, 5, (n, d)), np.zeros((n, d)), np.zeros((n, d))


@pytest.mark.parametrize("change, match", [
    (lambda p, v, a: (np.zeros((3, 4)), v, a), "shape"),
    (lambda p, v, a: (p, np.zeros((3, 2)), a), "shape"),
    (lambda p, v, a: (p, v, np.zeros((2, 3))), "shape"),
    (lambda p, v, a: (np.where(np.eye(3, dtype=bool), np.nan, p), v, a), "positions"),
    (lambda p, v, a: (p + 2e5, v, a), "positions"),
])
def test_bad_3d_arrays_are_refused_naming_the_argument(change, match):
    positions, velocities, nominal = change(*_state())
    with pytest.raises(ValueError, match=match):
        robust_law(positions, velocities, nominal, d_min=D_MIN, a_max=A_MAX, dt=DT)


@pytest.mark.parametrize("options, match", [
    ({"non_cooperative": (True, False)}, "non_cooperative"),
    ({"v_max": -1.0}, "v_max"),
    ({"v_max": [1.0, 2.0]}, "v_max"),
])
def test_planar_options_and_bad_options_are_refused_in_one_line(options, match):
    for engine in ("numpy", "compiled"):
        with pytest.raises(ValueError, match=match) as error:
            robust_law(*_state(), d_min=D_MIN, a_max=A_MAX, dt=DT, engine=engine, **options)
        assert "\n" not in str(error.value)


def test_bad_3d_starts_and_a_vertical_speed_limit_are_refused():
    positions, velocities, _ = _state()
    with pytest.raises(ValueError, match="velocities"):
        certified_start(positions, np.full((3, 3), np.inf), d_min=D_MIN, a_max=A_MAX, dt=DT)
    with pytest.raises(ValueError, match="positions"):
        certified_start(np.zeros((3, 5)), np.zeros((3, 5)), d_min=D_MIN, a_max=A_MAX, dt=DT)
    # A vertical speed limit is bound on exact states (tests/test_separation_three_d.py) and on received views
    # (tests/test_vertical_limit_views.py).
    from ca_env.comms import CONDITION_PRESETS
    for link in ({}, CONDITION_PRESETS["starmac"]):
        config = EnvConfig(n_agents=4, dim=3, v_max=3.0, v_max_z=1.0, **link)
        assert Shield.for_config("robust", config).options["v_max_z"] == 1.0


def test_random_bad_3d_values_never_pass_a_nominal_through():
    rng = np.random.default_rng(7)
    for _ in range(30):
        positions, velocities, nominal = _state(4)
        target = [positions, velocities, nominal][rng.integers(3)]
        target[rng.integers(4), rng.integers(3)] = rng.choice([np.nan, np.inf, -np.inf])
        with pytest.raises(ValueError):
            Shield("robust", D_MIN, DT, dim=3)(positions, velocities, nominal, np.full(4, A_MAX))


def test_the_claim_says_how_the_ellipsoid_is_honoured():
    from shield.robust import compensated_claim

    tall = EnvConfig(n_agents=4, dim=3, d_min_z=3.0)
    assert compensated_claim(tall) is None  # the law given the enclosing ball (Shield.for_config's d_min)
    assert Shield.for_config("robust", tall).d_min == 3.0 == tall.separation_radius
    reason = compensated_claim(tall, d_min=2.0)
    assert "ellipsoid" in reason and "3 m" in reason
    assert "v_max_z" in compensated_claim(EnvConfig(n_agents=4, dim=3, v_max=3.0, v_max_z=1.0), v_max_z=None)
    assert compensated_claim(EnvConfig(n_agents=4, dim=3, v_max=3.0, v_max_z=1.0)) is None  # the law given the env's
    assert compensated_claim(EnvConfig(n_agents=4, dim=3), separate_moving=True) is None  # shield.separation in D
    with pytest.raises(ValueError, match="compensated_claim: d_min"):
        compensated_claim(tall, d_min=-1.0)


def test_the_plain_python_reference_in_space_runs_the_same_source(engine_runs):
    # NUMBA_DISABLE_JIT=1: the D-dimensional kernels as plain Python (the generalized ufuncs through
    # numpy.vectorize, the loop _law_d as written). Both engines agree there, and with the compiled code, bit for bit.
    config = {"scenario": "antipodal", "n_agents": 8, "max_steps": 100, "dim": 3}
    runs = [engine_runs(config, disable) for disable in (True, False)]
    assert runs[0]["identical"] and runs[1]["identical"] and runs[0]["engaged"] > 0
    assert runs[0]["applied"] == runs[1]["applied"]


def test_at_dim_two_the_space_primitives_give_the_planar_bits():
    # The D-dimensional kernels run on 2-vectors perform the planar (complex) kernels' operations in their order:
    # the same bits, but for the heading frame's rotation (one formula in the frame, not a complex product).
    from shield.robust import compiled
    from shield.robust.options import FAN, aim_coefficients
    from shield.robust.primitives import PRIMITIVE, as_complex, segment_distance

    rng = np.random.default_rng(0)
    n = 2000
    p, v, a, b, e = (rng.normal(0, 4, (n, 2)) for _ in range(5))
    v[:100] = 0.0
    b[100:200] = p[100:200]
    length, a_max, dt = rng.uniform(0, 10, n), rng.uniform(0.5, 3, n), 0.05
    c = as_complex
    planar = lambda z: np.stack([z.real, z.imag], axis=-1)  # noqa: E731
    first = rng.random(n) < 0.5
    pairs = [
        (SPACE["modulus"](v), PRIMITIVE["modulus"](c(v))),
        (SPACE["along"](a, v), PRIMITIVE["along"](c(a), c(v))),
        (SPACE["cost"](a, v), PRIMITIVE["cost"](c(a), c(v))),
        (SPACE["segment_end"](p, v, length), planar(PRIMITIVE["segment_end"](c(p), c(v), length))),
        (SPACE["coast_end"](p, v, dt), planar(PRIMITIVE["coast_end"](c(p), c(v), dt))),
        (SPACE["step_end"](p, a, dt), planar(PRIMITIVE["step_end"](c(p), c(a), dt))),
        (SPACE["step_stop"](p, v, a, a_max, dt), planar(PRIMITIVE["step_stop"](c(p), c(v), c(a), a_max, dt))),
        (SPACE["brake"](v, a_max, dt), planar(PRIMITIVE["brake"](c(v), a_max, dt))),
        (SPACE["unit"](v, 1e-9), planar(PRIMITIVE["unit"](c(v), 1e-9))),
        (SPACE["push"](p), planar(PRIMITIVE["push"](c(p)))),
        (SPACE["limited"](v, a, 2.0, a_max, dt), planar(PRIMITIVE["limited"](c(v), c(a), 2.0, a_max, dt))),
        (SPACE["recovers"](p, v, a_max, a, first, dt, 0.5, SLACK),
         PRIMITIVE["recovers"](c(p), c(v), a_max, c(a), first, dt, 0.5, SLACK)),
        (SPACE["segment_distance"](p, b, e, a), segment_distance(c(p), c(b), c(e), c(a))),
    ]
    for index, (space, plane) in enumerate(pairs):
        assert space.shape == plane.shape and np.array_equal(space, plane), index
    heading = planar(PRIMITIVE["unit"](c(v[100:]), 0.0))
    rotation = compiled.right_of_way_turn(np.pi / 2)
    np.testing.assert_allclose(SPACE["turned"](a_max[100:], heading, aim_coefficients(rotation)),
                               planar(PRIMITIVE["scaled"](a_max[100:], c(heading), rotation)), rtol=0, atol=4e-15)
    np.testing.assert_allclose(SPACE["turned"](a_max[100:, None], heading[:, None], FAN_SPACE[:32]),
                               planar(PRIMITIVE["scaled"](a_max[100:, None], c(heading)[:, None], FAN)), rtol=0,
                               atol=4e-15)
