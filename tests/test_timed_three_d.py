"""The timed certificate in space (``certificate="timed"`` at dim 3; shield/robust/timed.py, "In D dimensions"):
the tube and the certificate against simulation in 3-D, the D-dimensional kernels against the planar ones, the two
engines bit for bit, zero violations counted from actual positions, recovery, and the refusals."""

import numpy as np
import pytest

from agents import GoalSeeker, Pursuer
from ca_env import EnvConfig, SwarmCore
from ca_env.dynamics import braking_acceleration, integrate, pairwise_distances
from shield import Shield, filter_accelerations
from shield.robust import SLACK, robust_view_law
from shield.robust import compiled as robust_compiled
from shield.robust.options import FAN_SPACE
from shield.robust.primitives import as_complex
from shield.robust.timed import braking_steps, timed_certified, timed_probes, tube_radius
from shield.testing import check_cluster_pushed_to_centre, check_cluster_recovery, check_pair_recovery, robust_on_both_engines, same_outputs

D_MIN, A, DT = 2.0, 1.7, 0.05


def _both(positions, velocities, nominal, dt=DT, **options):
    """The timed law under both engines, which must agree bit for bit; the numpy engine's result."""
    return robust_on_both_engines(positions, velocities, nominal, d_min=D_MIN, a_max=A, dt=dt, certificate="timed",
                                  **options)


def _sphere(rng, size):
    """``size`` random unit vectors in space."""
    vectors = rng.normal(size=(size, 3))
    return vectors / np.linalg.norm(vectors, axis=-1, keepdims=True)


def _rotation(rng):
    """A random rotation of space (QR of a Gaussian matrix, determinant +1)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _brake(position, velocity, a_max, dt, steps, substeps=1):
    """Positions ``(steps * substeps + 1, ..., 3)`` of the sampled braking, simulated (substeps inside each step)."""
    out = [position]
    for _ in range(steps):
        a = braking_acceleration(velocity, a_max, dt)
        for s in range(1, substeps + 1):
            tau = s * dt / substeps
            out.append(position + velocity * tau + a * (0.5 * tau * tau))
        position, velocity = position + velocity * dt + a * (0.5 * dt * dt), velocity + a * dt
    return np.array(out)


# --- the bounds of the argument, in space -------------------------------------------------------------


@pytest.mark.parametrize("dt", [0.1, DT])
def test_a_neighbours_braking_after_any_step_stays_in_its_tube_in_space(dt):
    """The tube's bound (the braking path is min(t, T)-Lipschitz in the velocity: its Jacobian's eigenvalues are
    s / sigma across the line, D - 1 of them, and ds/dsigma along it) holds in 3-D: j's braking after any input of the
    ball lies within tube_radius of its braking after coasting, at every sampled time."""
    rng = np.random.default_rng(1)
    for _ in range(150):
        speed = rng.choice([0.0, 0.02, rng.uniform(0, 0.2), rng.uniform(0, 6)])
        v = speed * _sphere(rng, 1)[0]
        a_max = rng.uniform(0.5, 3.0)
        inputs = a_max * rng.uniform(0.0, 1.0, (24, 1)) ** 0.1 * _sphere(rng, 24)
        steps = braking_steps(np.array([speed + a_max * dt]), np.array([a_max]), dt) + 1
        reference = _brake(v * dt, v, a_max, dt, steps, substeps=4)  # (T, 3)
        after = _brake(v * dt + inputs * (0.5 * dt * dt), v + inputs * dt, a_max, dt, steps, substeps=4)  # (T, 24, 3)
        tube = tube_radius(np.arange(reference.shape[0]) * (dt / 4), speed, a_max, dt)
        assert np.all(np.linalg.norm(after - reference[:, None], axis=-1) <= tube[:, None] + 1e-12)


@pytest.mark.parametrize("dt", [0.1, DT])
def test_a_certified_input_keeps_d_min_against_every_input_of_the_neighbour_in_space(dt):
    """The certificate's claim pair by pair in 3-D: an input it passes keeps d_min over the step (sampled inside it)
    and the joint braking after it (sampled too), whatever the neighbour applies: the 34 directions of the sphere's
    fan at full and half authority, and none. The compiled form only: the numpy one calls the same kernel, and the
    engines' whole outputs are compared bit for bit below."""
    certified = robust_compiled.timed_certified
    rng = np.random.default_rng(2)
    grid = np.concatenate([A * FAN_SPACE, np.zeros((1, 3))])  # (69, 3)
    tau = np.linspace(0.0, dt, 9)[:, None, None]
    checked, closest = 0, np.inf
    for _ in range(250):
        p_j = rng.uniform(2.2, 8.0) * _sphere(rng, 1)[0]
        v_i, v_j = (rng.uniform(0, 4) * _sphere(rng, 1)[0] for _ in range(2))
        c = rng.uniform(0, 1) * A * _sphere(rng, 1)[0]
        position, velocity = np.array([np.zeros(3), p_j]), np.array([v_i, v_j])
        steps = braking_steps(np.linalg.norm(velocity, axis=-1) + A * dt, np.full(2, A), dt)
        if not certified(np.array([0]), np.array([1]), c[None, None], position, velocity, np.full(2, A), dt, D_MIN,
                         SLACK, steps)[0, 0]:
            continue
        checked += 1
        during = (p_j + v_j * tau + grid * tau ** 2 / 2) - (v_i * tau + c * tau ** 2 / 2)  # (9, 69, 3)
        full = int(np.ceil(np.linalg.norm(velocity, axis=-1).max() / (A * dt))) + 3
        b_i = _brake(v_i * dt + c * dt * dt / 2, v_i + c * dt, A, dt, full, 4)  # (T, 3)
        b_j = _brake(p_j + v_j * dt + grid * dt * dt / 2, v_j + grid * dt, A, dt, full, 4)  # (T, 69, 3)
        closest = min(closest, float(np.linalg.norm(during, axis=-1).min()),
                      float(np.linalg.norm(b_j - b_i[:, None], axis=-1).min()))
    assert checked > 40
    assert closest >= D_MIN


def test_at_dim_two_the_space_kernels_decide_as_the_planar_ones():
    """The D-dimensional test and probe (timed_pass_d_kernel, timed_probe_d_kernel) on 2-vectors answer as the planar,
    complex kernels do, on random pairs and inputs (the two are twins: the same checks in the same order)."""
    rng = np.random.default_rng(4)
    m, q, c = 40, 200, 6
    position = rng.uniform(-4, 4, (m, 2))
    velocity = rng.uniform(0, 4, (m, 1)) * _sphere(rng, m)[:, :2] * (rng.uniform(size=(m, 1)) > 0.15)
    a_max = rng.choice([0.6, 1.7, 2.5], m)
    src = rng.integers(0, m, q)
    dst = (src + rng.integers(1, m, q)) % m
    inputs = a_max[src][:, None, None] * rng.uniform(0, 1, (q, c, 1)) * np.stack(
        [np.cos(angle := rng.uniform(0, 2 * np.pi, (q, c))), np.sin(angle)], axis=-1)
    r_p, r_v = rng.uniform(0, 0.2, m), rng.uniform(0, 0.3, m)
    for dt in (0.1, 0.005):
        steps = braking_steps(np.linalg.norm(velocity[src], axis=-1) + a_max[src] * dt, a_max[src], dt)
        for radii in ((None, None), (r_p, r_v)):
            probe = timed_probes(src, dst, position, velocity, a_max, dt, D_MIN, SLACK, steps, *radii)
            planar_probe = timed_probes(src, dst, as_complex(position), as_complex(velocity), a_max, dt, D_MIN, SLACK,
                                        steps, *radii)
            np.testing.assert_array_equal(probe, planar_probe)
            for start in (0, np.maximum(probe, 0)[:, None]):
                space = timed_certified(src, dst, inputs, position, velocity, a_max, dt, D_MIN, SLACK, steps, *radii,
                                        start)
                plane = timed_certified(src, dst, as_complex(inputs), as_complex(position), as_complex(velocity), a_max,
                                        dt, D_MIN, SLACK, steps, *radii, start)
                np.testing.assert_array_equal(space, plane)
                assert 0.05 < space.mean() < 0.95  # both answers occur often
    assert (probe < 0).any() and (probe > 0).any()


def test_a_planar_scene_turned_into_space_keeps_its_decisions():
    """The certificate measures only distances, so a planar scene turned by any rotation of space keeps its verdicts:
    the same vehicles' own inputs fail, against the same number of neighbours."""
    rng = np.random.default_rng(5)
    failing = 0
    for _ in range(8):
        n = 10
        positions = rng.uniform(0, 12, (n, 2))
        velocities = rng.uniform(-3, 3, (n, 2))
        nominal = rng.uniform(-1.2, 1.2, (n, 2))
        plane = filter_accelerations(positions, velocities, nominal, d_min=D_MIN, a_max=A, dt=DT, certificate="timed")
        turn = _rotation(rng)
        lift = lambda x: np.concatenate([x, np.zeros((n, 1))], axis=-1) @ turn.T  # noqa: E731
        space = _both(lift(positions), lift(velocities), lift(nominal))
        np.testing.assert_array_equal(space.threats, plane.threats)
        failing += int((plane.threats > 0).sum())
    assert failing > 10


def test_a_head_on_vertical_pair_brakes_as_in_the_plane():
    # 7 m apart on the z axis closing at 3 m/s each (the planar head-on case of tests/test_timed.py, stood upright):
    # braking together after a step of coasting leaves about 1.4 m, so no input passes and both brake along their
    # lines, as the planar pair does.
    positions = np.array([[0.0, 0.0, 3.5], [0.0, 0.0, -3.5]])
    velocities = np.array([[0.0, 0.0, -3.0], [0.0, 0.0, 3.0]])
    result = _both(positions, velocities, np.zeros((2, 3)))
    assert result.active.all() and result.threats.tolist() == [1, 1]
    np.testing.assert_array_equal(result.accelerations, [[0.0, 0.0, A], [0.0, 0.0, -A]])
    plane = filter_accelerations(positions[:, 1:], velocities[:, 1:], np.zeros((2, 2)), d_min=D_MIN, a_max=A, dt=DT,
                                 certificate="timed")
    np.testing.assert_array_equal(plane.accelerations, result.accelerations[:, 1:])


def test_a_pair_crossing_apart_in_altitude_flies_its_nominal():
    # Paths crossing 2.5 m apart in altitude, both 3 m short of the crossing at 3 m/s: in the plane the timed
    # certificate overrides both (braking together leaves them 0.28 m apart); in space the relative motion stays
    # 2.5 m away, and both fly their nominal.
    positions = np.array([[-3.0, 0.0, 0.0], [0.0, -3.0, 2.5]])
    velocities = np.array([[3.0, 0.0, 0.0], [0.0, 3.0, 0.0]])
    nominal = np.array([[0.5, 0.0, 0.0], [0.0, 0.5, 0.0]])
    result = _both(positions, velocities, nominal)
    assert not result.active.any() and result.threats.tolist() == [0, 0]
    np.testing.assert_array_equal(result.accelerations, nominal)
    assert _both(positions[:, :2], velocities[:, :2], nominal[:, :2]).active.all()


# --- the engines, bit for bit ------------------------------------------------------------------------


def test_the_engines_are_identical_on_random_3d_scenes():
    rng = np.random.default_rng(8)
    overridden = 0
    for n, dt, b in ((6, DT, 3), (40, DT, 2), (40, 0.1, 2), (120, DT, 1)):
        side = 3.0 * n ** (1 / 3)
        result = _both(rng.uniform(0, side, (b, n, 3)), rng.uniform(-3, 3, (b, n, 3)), rng.uniform(-2, 2, (b, n, 3)),
                       dt=dt, v_max=4.0)
        overridden += int(result.active.sum())
    assert overridden > 40


def test_received_views_in_space_are_identical_between_engines():
    rng = np.random.default_rng(1)
    b, n = 2, 8
    positions = rng.uniform(-4, 4, (b, n, 3))
    velocities = rng.normal(0, 2.0, (b, n, 3))
    views = np.broadcast_to(positions[:, None], (b, n, n, 3)).copy()
    view_velocities = np.broadcast_to(velocities[:, None], (b, n, n, 3)).copy()
    nominal = rng.normal(0, 1.0, (b, n, 3))
    results = [robust_view_law(views, view_velocities, np.full((b, n, n), 0.1), nominal, d_min=D_MIN,
                               a_max=np.full((b, n), A), dt=DT, position_noise=0.05, velocity_noise=0.05,
                               certificate="timed", engine=engine) for engine in ("numpy", "compiled")]
    for field in ("accelerations", "active", "engaged", "threats"):
        assert np.array_equal(getattr(results[0], field), getattr(results[1], field)), field
    assert results[0].accelerations.shape == (b, n, 3) and results[0].threats.sum() > 0


#: Scene parameters: random traffic in a box dense enough that the law engages.
_DENSE = {"antipodal": {}, "random": {"spacing": 4.0}}


def _fly(config, seed, engine, policy=None, steps=None):
    """One episode under the timed law: the smallest centre distance over the actual positions at every sample, the
    violations counted from them, the law's outputs and the core."""
    core = SwarmCore(config)
    core.reset(seeds=[seed])
    shield = Shield.for_config("robust", config, engine=engine, certificate="timed")
    policy = GoalSeeker.for_config(config) if policy is None else policy
    closest, violations, outputs = np.inf, 0, []
    for _ in range(config.max_steps if steps is None else steps):
        nominal = core.commanded_accelerations(policy.act_array(core.observe()))
        result = shield(core.positions, core.velocities, nominal, core.a_max)
        outputs.append(result)
        core.step(result.accelerations)
        distance = pairwise_distances(core.positions[0])[np.triu_indices(config.n_agents, 1)]
        closest = min(closest, float(distance.min()))
        violations += int((distance < config.d_min).sum())
    return closest, violations, outputs, core


@pytest.mark.parametrize("scenario, n, dt, steps", [("antipodal", 12, DT, 120), ("random", 16, 0.1, 100)])
def test_the_engines_are_identical_over_3d_episodes(scenario, n, dt, steps):
    config = EnvConfig(scenario=scenario, n_agents=n, dt=dt, max_steps=steps, dim=3, scenario_params=_DENSE[scenario])
    runs = [_fly(config, 0, engine) for engine in ("numpy", "compiled")]
    engaged = same_outputs(runs[0][2], runs[1][2])
    np.testing.assert_array_equal(runs[0][3].positions, runs[1][3].positions)
    assert engaged > 10


# --- safety over episodes -----------------------------------------------------------------------------


@pytest.mark.parametrize("dt", [DT, 0.1])
@pytest.mark.parametrize("nominal", ["goal", "pursuer"])
@pytest.mark.parametrize("scenario, n", [("antipodal", 8), ("random", 10)])
def test_zero_violations_over_seeds_in_space(scenario, n, nominal, dt):
    """Antipodal on the sphere and random in a box, GoalSeeker and Pursuer nominals: 0 violations counted from the
    actual positions at every sample, over 3 seeds of 15 s."""
    config = EnvConfig(scenario=scenario, n_agents=n, dt=dt, max_steps=int(round(15 / dt)), dim=3,
                       scenario_params=_DENSE[scenario])
    policy = GoalSeeker.for_config(config) if nominal == "goal" else Pursuer(dim=3)
    engaged = 0
    for seed in range(3):
        closest, violations, outputs, core = _fly(config, seed, "compiled", policy)
        assert violations == 0 and closest >= config.d_min, (seed, closest)
        assert core.positions.shape == (1, n, 3)
        engaged += sum(int(result.engaged.sum()) for result in outputs)
    assert engaged > 0


# --- recovery inside d_min ----------------------------------------------------------------------------


def _fly_from_rest(positions, nominal, steps, engine, dt=DT):
    """Pair distances ``(T + 1, N, N)`` and the applied inputs ``(T, N, 3)`` of vehicles started at rest."""
    p, v = np.array(positions, dtype=float), np.zeros((len(positions), 3))
    history, applied = [pairwise_distances(p)], []
    for _ in range(steps):
        result = filter_accelerations(p, v, nominal(p), d_min=D_MIN, a_max=A, dt=dt, certificate="timed",
                                      engine=engine)
        applied.append(result.accelerations)
        p, v = integrate(p, v, result.accelerations, dt)
        history.append(pairwise_distances(p))
    return np.stack(history), np.stack(applied)


@pytest.mark.parametrize("dt", [DT, 0.1])
@pytest.mark.parametrize("nominal", ["zero", "toward"])
def test_a_pair_at_rest_inside_d_min_in_space_separates_and_holds(nominal, dt):
    """1.5 m apart at rest along a diagonal of space: both engines move the pair apart without it ever getting closer,
    to d_min within 1 s, and it stays there (6 s); the two engines fly the same inputs."""
    axis = np.array([1.0, -2.0, 2.0]) / 3.0
    start = [np.zeros(3), 1.5 * axis]
    push = {"zero": lambda p: np.zeros_like(p), "toward": lambda p: np.array([A * axis, -A * axis])}[nominal]
    runs = [_fly_from_rest(start, push, int(round(6.0 / dt)), engine, dt) for engine in ("numpy", "compiled")]
    np.testing.assert_array_equal(runs[1][1], runs[0][1])
    check_pair_recovery(runs[0][0][:, 0, 1], D_MIN, dt)


def test_a_cluster_of_ten_inside_d_min_in_space_ends_with_no_pair_inside():
    """Ten vehicles at rest in a small cube, pairs inside d_min, pushed to the centre: no recovering pair gets closer,
    every pair reaches d_min and then keeps it, and both engines fly the same inputs."""
    rng = np.random.default_rng(0)
    check_cluster_pushed_to_centre(_fly_from_rest, rng.uniform(-2.2, 2.2, size=(10, 3)), 200, A, D_MIN)


# --- options and refusals -----------------------------------------------------------------------------


def test_what_the_timed_certificate_does_not_cover_in_space_is_refused_in_one_line():
    # Since 2026-12-24 it covers non-cooperative vehicles in space too (tests/test_timed_noncoop_three_d.py); what stays
    # refused with them is what the stopping certificate refuses, separate and separate_moving.
    state = np.array([[0.0, 0.0, 1.0], [5.0, 0.0, 1.0], [0.0, 5.0, 1.0]]), np.zeros((3, 3)), np.zeros((3, 3))
    for engine in ("numpy", "compiled"):
        with pytest.raises(ValueError, match="separate option does not cover non-cooperative") as error:
            filter_accelerations(*state, d_min=D_MIN, a_max=A, dt=DT, certificate="timed", engine=engine,
                                 non_cooperative=(True, False, False), separate=True)
        assert "\n" not in str(error.value)
    # The timed certificate itself runs in space, with the ground too (tests/test_robust_ground.py) and with a
    # non-cooperative vehicle, and a far scene passes every nominal through.
    for ground in (None, 0.0):
        for mask in (None, (True, False, False)):
            result = _both(*state, ground=ground, non_cooperative=mask)
            assert result.accelerations.shape == (3, 3) and not result.active.any()


def test_the_plain_python_reference_in_space_runs_the_same_source(engine_runs):
    # NUMBA_DISABLE_JIT=1 (in a subprocess): the timed kernels in space as plain Python (their generalized ufuncs
    # through numpy.vectorize, the loops as written). Both engines agree there, and with the compiled code of this
    # process, bit for bit. random 6 in a small box: the rule first engages at step 18, so 26 steps give it a few
    # engaged steps.
    config = {"scenario": "random", "n_agents": 6, "max_steps": 26, "dim": 3, "scenario_params": {"spacing": 3.0}}
    reference = engine_runs(config, True, {"certificate": "timed"}, timeout=900)
    assert reference["identical"] and reference["engaged"] > 0
    compiled = _fly(EnvConfig(**config), 0, "compiled")[2]
    assert reference["applied"] == [result.accelerations.tolist() for result in compiled]


def test_the_shared_checks_fail_on_a_difference():
    """shield.testing's run comparison and cluster check (used above and in tests/test_timed.py) can fail."""
    from types import SimpleNamespace

    one = SimpleNamespace(accelerations=np.zeros((1, 2, 3)), active=np.zeros((1, 2), bool),
                          engaged=np.ones((1, 2), bool), threats=np.zeros((1, 2), np.int64))
    other = SimpleNamespace(**{**vars(one), "accelerations": np.full((1, 2, 3), 1e-300)})
    assert same_outputs([one, one], [one, one]) == 4
    with pytest.raises(AssertionError, match="accelerations at step 1"):
        same_outputs([one, one], [one, other])
    with pytest.raises(AssertionError, match="length"):
        same_outputs([one], [one, one])
    moving_in = np.array([[1.0] * 5 + [3.0], [1.5] * 5 + [3.0], [2.5] * 5 + [1.9]])  # a pair from outside goes in
    with pytest.raises(AssertionError, match="end inside"):
        check_cluster_recovery(moving_in, 2.0)
    closer = np.array([[1.0] * 6, [0.9] * 6, [2.5] * 6])
    with pytest.raises(AssertionError, match="got closer"):
        check_cluster_recovery(closer, 2.0)
    check_cluster_recovery(np.array([[1.0] * 6, [1.5] * 6, [2.5] * 6]), 2.0)
    check_pair_recovery(np.array([1.5, 1.8, 2.1, 2.3]), 2.0, 0.5)
    for series, message in (([1.5, 1.4, 2.1, 2.3], "closer"), ([1.5, 1.8, 2.1, 1.9], "back inside"),
                            ([1.5, 1.6, 1.7, 2.1], "within")):
        with pytest.raises(AssertionError, match=message):
            check_pair_recovery(np.array(series), 2.0, 0.5)
