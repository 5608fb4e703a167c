"""The robust law: hand-computed pieces, safety over many seeds, and symmetry properties."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from agents import GoalSeeker, Pursuer, RandomPolicy
from ca_env import EnvConfig
from shield import filter_accelerations
from shield.robust.primitives import segment_distance, segment_segment_distance
from ca_env.dynamics import integrate, pairwise_distances
from shield.robust import candidate_pairs, certified_start, stopping_gaps, stopping_length, uncertainty_radius
from train.rollout import rollout

D_MIN, A_MAX, DT = 2.0, 1.7, 0.05
#: The robust law's two implementations (shield.robust.ENGINES): each safety test runs both.
ENGINES = ["numpy", "compiled"]
#: The robust law's two certificates (shield.robust.CERTIFICATES): the recovery tests run both.
CERTIFICATES = ["stopping", "timed"]


def test_stopping_length_bounds_sampled_braking():
    # Brake in the sampled loop from many speeds; the distance travelled never exceeds l(v).
    for speed in np.linspace(0.0, 6.0, 121):
        position, velocity = 0.0, speed
        while velocity > 0:
            a = -min(A_MAX, velocity / DT)
            position += velocity * DT + 0.5 * a * DT * DT
            velocity += a * DT
        assert position <= stopping_length(np.array(speed), A_MAX, DT) + 1e-12
    assert stopping_length(np.array(3.0), A_MAX, DT) == pytest.approx(9 / 3.4 + A_MAX * DT * DT / 8)
    assert uncertainty_radius(np.array(2.0), A_MAX, DT) == pytest.approx(2.0 * DT + 1.625 * A_MAX * DT * DT)


def test_segment_distance_by_hand_and_against_a_dense_sampling():
    # Hand-computed: parallel unit segments 2 m apart, a proper crossing, a T, and points.
    assert segment_distance(0j, 1 + 0j, 2j, 1 + 2j) == pytest.approx(2.0)
    assert segment_distance(-1 + 0j, 1 + 0j, -1j, 1j) == 0.0
    assert segment_distance(0j, 2 + 0j, 1 + 1j, 1 + 3j) == pytest.approx(1.0)
    assert segment_distance(3 + 4j, 3 + 4j, 0j, 0j) == pytest.approx(5.0)
    # Random segments: the closed form equals the least distance between densely sampled points
    # to within the sampling step, and never exceeds it.
    rng = np.random.default_rng(0)
    a0, a1, b0, b1 = (rng.uniform(-3, 3, size=(300, 2)) for _ in range(4))
    closed = segment_segment_distance(a0, a1, b0, b1)
    s = np.linspace(0.0, 1.0, 101)
    points_a = a0[:, None] + s[None, :, None] * (a1 - a0)[:, None]
    points_b = b0[:, None] + s[None, :, None] * (b1 - b0)[:, None]
    sampled = np.linalg.norm(points_a[:, :, None] - points_b[:, None, :], axis=-1).min(axis=(1, 2))
    step = np.maximum(np.linalg.norm(a1 - a0, axis=-1), np.linalg.norm(b1 - b0, axis=-1)) / 100
    assert np.all(closed <= sampled + 1e-12)
    assert np.all(sampled - closed <= step)


def test_head_on_pair_is_overridden_and_far_pair_is_not():
    # Head-on at 3 m/s each, cruising (zero nominal). Corridors are 2.8 m long and the
    # threat gap is d_min + 2 rho = 2.314 m, so the pair is a threat below 7.914 m apart.
    velocities = np.array([[3.0, 0.0], [-3.0, 0.0]])
    outside = filter_accelerations(np.array([[0.0, 0.0], [7.95, 0.0]]), velocities, np.zeros((2, 2)), d_min=D_MIN, a_max=A_MAX, dt=DT)
    assert (outside.threats == 0).all() and not outside.active.any()
    result = filter_accelerations(np.array([[0.0, 0.0], [7.7, 0.0]]), velocities, np.zeros((2, 2)), d_min=D_MIN, a_max=A_MAX, dt=DT)
    assert result.active.all() and (result.threats == 1).all()
    # Both slow down and turn to their own right: vehicle 0 (heading +x) to -y, vehicle 1 to +y,
    # point-symmetrically.
    assert result.accelerations[0, 0] < 0 and result.accelerations[0, 1] < 0
    np.testing.assert_allclose(result.accelerations[1], -result.accelerations[0], atol=1e-12)
    # Closer in, no turn is certified any more and both brake at full authority.
    late = filter_accelerations(np.array([[0.0, 0.0], [7.0, 0.0]]), velocities, np.zeros((2, 2)), d_min=D_MIN, a_max=A_MAX, dt=DT)
    np.testing.assert_allclose(late.accelerations, [[-A_MAX, 0.0], [A_MAX, 0.0]], atol=1e-12)
    positions = np.array([[0.0, 0.0], [7.7, 0.0]])
    far = filter_accelerations(positions * 10, velocities, np.ones((2, 2)), d_min=D_MIN, a_max=A_MAX, dt=DT)
    assert not far.active.any() and (far.threats == 0).all()
    np.testing.assert_allclose(far.accelerations, np.ones((2, 2)))


# Every period and nominal on the compiled engine; the numpy engine, which flies the same inputs bit for bit
# (tests/test_robust_compiled.py, tests/test_step_identity.py), at the coarse period only, as in tests/test_timed.py
# (the numpy engine's runs at 0.01 s and 0.05 s repeated the compiled engine's episodes at about twice the cost).
@pytest.mark.parametrize("nominal, dt, engine", [(nominal, dt, "compiled") for nominal in ("goal", "pursuer", "random")
                                                 for dt in (0.01, 0.05, 0.1)]
                         + [(nominal, 0.1, "numpy") for nominal in ("goal", "pursuer", "random")])
def test_zero_violations_over_many_seeds(dt, nominal, engine):
    config = EnvConfig(scenario="random", n_agents=12, dt=dt, max_steps=int(25 / dt), scenario_params={"spacing": 6.0})
    policy = {"goal": GoalSeeker.for_config(config), "pursuer": Pursuer(), "random": RandomPolicy(0)}[nominal]
    metrics = rollout(config, policy, seeds=range(16), law="robust", shield_options={"engine": engine}).metrics
    assert metrics["violations"] == 0
    assert metrics["min_separation"] >= D_MIN
    assert metrics["intervention_rate"] > 0  # the scenes are dense enough to need the shield


@pytest.mark.parametrize("engine", ENGINES)
def test_zero_violations_with_heterogeneous_fleet(engine):
    a_max = (0.6, 1.7, 1.0, 2.5, 1.7, 0.8)
    config = EnvConfig(scenario="antipodal", n_agents=6, a_max=a_max, max_steps=1200, scenario_params={"jitter": 0.3, "angle_offset": None})
    for policy in (GoalSeeker.for_config(config), Pursuer()):
        metrics = rollout(config, policy, seeds=range(8), law="robust", shield_options={"engine": engine}).metrics
        assert metrics["violations"] == 0 and metrics["min_separation"] >= D_MIN


def test_antipodal_goals_reached_with_shield():
    config = EnvConfig(scenario="antipodal", n_agents=8, max_steps=1600)
    metrics = rollout(config, GoalSeeker.for_config(config), seeds=[0], law="robust").metrics
    assert metrics["violations"] == 0
    assert metrics["goals_reached"] == 1.0


# --- the fast path against a plain all-pairs statement of the law ------------------------


def _all_pairs_certificate(positions, velocities, inputs, a_max, dt):
    """The module docstring's avoid set and certificate, all pairs at once, no shortcuts.

    Args: ``(N, 2)`` arrays, ``inputs`` ``(N, C, 2)``, ``a_max`` ``(N,)``.
    Returns: ``threat`` ``(N, N)`` and ``certified`` ``(N, C)`` (against every threat).
    """
    n = len(positions)
    speed = np.linalg.norm(velocities, axis=-1)
    length = speed * dt + speed**2 / (2 * a_max)
    unit = velocities / np.maximum(speed, 1e-300)[:, None]
    corridor_end = positions + unit * length[:, None]
    rho = uncertainty_radius(speed, a_max, dt)
    gap = segment_segment_distance(positions[:, None], corridor_end[:, None], positions[None], corridor_end[None])
    threat = (gap < D_MIN + rho[:, None] + rho[None]) & ~np.eye(n, dtype=bool)
    middle = positions[:, None] + velocities[:, None] * dt + 0.5 * dt * dt * inputs  # (N, C, 2)
    new_velocity = velocities[:, None] + dt * inputs
    new_speed = np.linalg.norm(new_velocity, axis=-1)
    end = middle + new_velocity * (stopping_length(new_speed, a_max[:, None], dt) / np.maximum(new_speed, 1e-300))[..., None]
    # (N, C, N): vehicle i's input c against vehicle j's corridor
    chord = segment_segment_distance(positions[:, None, None], middle[:, :, None], positions[None, None], corridor_end[None, None])
    stop = segment_segment_distance(middle[:, :, None], end[:, :, None], positions[None, None], corridor_end[None, None])
    during = D_MIN + 1e-9 + 0.5 * a_max[None, None] * dt * dt + a_max[:, None, None] * dt * dt / 8
    after = D_MIN + 1e-9 + rho[None, None]
    passes = (chord >= during) & (stop >= after)
    return threat, np.all(passes | ~threat[:, None, :], axis=-1)


def _candidates(nominal, velocity, a):
    """The module docstring's candidate set for vehicles with a nominal direction; ``(N, 36, 2)``."""
    heading = nominal / np.linalg.norm(nominal, axis=-1, keepdims=True)
    right = np.stack([heading[:, 1], -heading[:, 0]], axis=-1)
    angles = np.arange(16) * np.pi / 8
    fan = [scale * a[:, None] * (np.cos(t) * heading + np.sin(t) * np.stack([-heading[:, 1], heading[:, 0]], -1))
           for scale in (1.0, 0.5) for t in angles]
    brake = -velocity / DT
    brake *= np.minimum(1, a / np.maximum(np.linalg.norm(brake, axis=-1), 1e-300))[:, None]
    return np.stack([a[:, None] * right, *fan, 0.5 * nominal, np.zeros_like(nominal), brake], axis=1), brake


def _dense_states(policy_name, n=30, steps=120, seed=0):
    from ca_env.core import SwarmCore

    config = EnvConfig(scenario="random", n_agents=n, max_steps=steps, scenario_params={"spacing": 4.0})
    core = SwarmCore(config, batch_size=1)
    core.reset(seeds=[seed])
    policy = GoalSeeker.for_config(config) if policy_name == "goal" else Pursuer()
    for _ in range(steps):
        nominal = core.commanded_accelerations(policy.act_array(core.observe()))
        yield core.positions[0].copy(), core.velocities[0].copy(), nominal[0].copy(), core.a_max[0].copy()
        core.step(filter_accelerations(core.positions, core.velocities, nominal, d_min=D_MIN, a_max=core.a_max, dt=DT,
                                       certificate="stopping").accelerations)


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("policy_name", ["goal", "pursuer"])
def test_fast_path_equals_the_all_pairs_statement(policy_name, engine):
    # The law's shortcuts (strip sweep, chord bounds, braking when a pair rules out every
    # input; the compiled engine's cost-ordered search) must not change its decisions:
    # threats, who overrides, and the input chosen.
    checked = overriding = braking = 0
    for positions, velocities, nominal, a_max in _dense_states(policy_name):
        result = filter_accelerations(positions, velocities, nominal, d_min=D_MIN, a_max=a_max, dt=DT, engine=engine,
                                      certificate="stopping")  # the stopping certificate's all-pairs statement
        threat, nominal_ok = _all_pairs_certificate(positions, velocities, result.nominal[:, None], a_max, DT)
        np.testing.assert_array_equal(result.threats, threat.sum(axis=1))
        speed = np.linalg.norm(velocities, axis=-1)
        expected_active = ~nominal_ok[:, 0] | ((result.threats > 0) & (speed < 0.3))
        np.testing.assert_array_equal(result.engaged, expected_active)
        np.testing.assert_array_equal(result.active, np.any(result.accelerations != result.nominal, axis=-1))
        assert not (result.active & ~result.engaged).any()
        directed = np.linalg.norm(result.nominal, axis=-1) > 1e-6 * a_max  # the candidate set has its simple form
        rows = np.flatnonzero(result.engaged & directed)
        if rows.size == 0:
            continue
        candidates, brake = _candidates(result.nominal[rows], velocities[rows], a_max[rows])
        inputs = np.zeros((len(positions),) + candidates.shape[1:])
        inputs[rows] = candidates
        certified = _all_pairs_certificate(positions, velocities, inputs, a_max, DT)[1][rows]
        applied = result.accelerations[rows]
        cost = np.linalg.norm(candidates - candidates[:, :1], axis=-1)
        cost[:, -2:] += 2 * a_max[rows, None]
        # The applied input is a certified candidate of least cost (symmetric candidates tie),
        # or braking when none is certified.
        match = np.linalg.norm(candidates - applied[:, None], axis=-1) < 1e-9
        least = np.where(certified, cost, np.inf).min(axis=1)
        chosen_ok = np.any(match & certified & (cost <= least[:, None] + 1e-9), axis=1)
        none = ~certified.any(axis=1)
        np.testing.assert_allclose(applied[none], brake[none], atol=1e-9)
        assert np.all(chosen_ok | none)
        checked += 1
        overriding += rows.size
        braking += int((~certified.any(axis=1)).sum())
    assert checked > 20 and overriding > 100 and braking > 10  # the scenes exercise every branch


def test_chord_bound_decides_like_the_exact_distance():
    # _chords_clear decides most pairs from the coasting chord; it must agree with the exact
    # distance for every input, including pairs right at the threshold.
    from shield.robust.stopping import State as _State, _chords_clear

    rng = np.random.default_rng(3)
    m, c = 400, 8
    position = rng.uniform(-5, 5, m) + 1j * rng.uniform(-5, 5, m)
    velocity = rng.uniform(-3, 3, m) + 1j * rng.uniform(-3, 3, m)
    a_max = rng.uniform(0.5, 2.5, m)
    state = _State(position, velocity, position + velocity * DT, position + velocity * 0.8, a_max, np.zeros(m))
    src = rng.integers(0, m, 300)
    dst = (src + 1 + rng.integers(0, m - 1, 300)) % m
    reach = a_max[src] * 0.5 * DT * DT
    coast_gap = segment_distance(position[src], state.coast_end[src], position[dst], state.corridor_end[dst])
    # thresholds spread around the coasting gap, many within `reach` of it
    during = coast_gap + rng.uniform(-2, 2, 300) * reach
    angle = rng.uniform(0, 2 * np.pi, (300, c))
    inputs = a_max[src, None] * rng.uniform(0, 1, (300, c)) * np.exp(1j * angle)
    middle = state.coast_end[src, None] + 0.5 * DT * DT * inputs
    clear = np.broadcast_to(_chords_clear(src, dst, middle, coast_gap, reach, during, state), middle.shape)
    exact = segment_distance(position[src, None], middle, position[dst, None], state.corridor_end[dst, None]) >= during[:, None]
    np.testing.assert_array_equal(clear, exact)
    assert 0 < exact.mean() < 1


def test_candidate_pairs_single_row_equals_brute_force():
    rng = np.random.default_rng(2)
    position = rng.uniform(-30, 30, 200) + 1j * rng.uniform(-30, 30, 200)
    reach = rng.uniform(0, 4, 200)
    k, l = candidate_pairs(position, reach, None, D_MIN)
    found = {tuple(sorted(pair)) for pair in zip(k.tolist(), l.tolist())}
    close = np.abs(position[:, None] - position[None]) < D_MIN + reach[:, None] + reach[None]
    expected = {(i, j) for i, j in zip(*np.nonzero(np.triu(close, 1)))}
    assert found == expected and len(k) == len(found) and len(found) > 50


# --- properties -------------------------------------------------------------------------

grid = st.integers(-20, 20).map(lambda k: k * 0.5)
speed_grid = st.integers(-16, 16).map(lambda k: k * 0.25)


@st.composite
def scenes(draw, min_n=2, max_n=6):
    n = draw(st.integers(min_n, max_n))
    positions = np.array(draw(st.lists(st.tuples(grid, grid), min_size=n, max_size=n)), dtype=float)
    velocities = np.array(draw(st.lists(st.tuples(speed_grid, speed_grid), min_size=n, max_size=n)), dtype=float)
    nominal = np.array(draw(st.lists(st.tuples(speed_grid, speed_grid), min_size=n, max_size=n)), dtype=float)
    return positions, velocities, nominal


#: Law cases of the property tests: a law and its options.
LAW_CASES = {"robust": ("robust", {}), "robust-compiled": ("robust", {"engine": "compiled"}),
             "many-vehicle": ("many-vehicle", {})}
LAWS = list(LAW_CASES)


def _filter(case, positions, velocities, nominal, **kwargs):
    law, options = LAW_CASES[case]
    return filter_accelerations(positions, velocities, nominal, d_min=D_MIN, a_max=A_MAX, dt=DT, law=law, **options, **kwargs)


@pytest.mark.parametrize("law", LAWS)
@settings(max_examples=60, deadline=None)
@given(scene=scenes())
def test_output_is_finite_and_bounded(law, scene):
    positions, velocities, nominal = scene  # coincident positions and zero velocities included
    result = _filter(law, positions, velocities, nominal)
    assert np.all(np.isfinite(result.accelerations))
    assert np.all(np.linalg.norm(result.accelerations, axis=-1) <= A_MAX + 1e-12)
    assert result.active.shape == result.threats.shape == positions.shape[:1]


@pytest.mark.parametrize("law", LAWS)
def test_symmetric_head_on_and_coincident_give_no_nan(law):
    cases = [
        (np.array([[-3.0, 0], [3.0, 0]]), np.array([[2.0, 0], [-2.0, 0]])),  # exactly head-on
        (np.zeros((2, 2)), np.zeros((2, 2))),  # coincident at rest
        (np.zeros((3, 2)), np.array([[1.0, 0], [-1.0, 0], [0, 0]])),  # coincident, moving
    ]
    for positions, velocities in cases:
        result = _filter(law, positions, velocities, -velocities)
        assert np.all(np.isfinite(result.accelerations))


@pytest.mark.parametrize("law", LAWS)
@settings(max_examples=40, deadline=None)
@given(scene=scenes())
def test_far_apart_vehicles_are_untouched(law, scene):
    positions, velocities, nominal = scene
    spread = positions + 1000.0 * np.arange(len(positions))[:, None]
    result = _filter(law, spread, velocities, nominal)
    assert not result.active.any()
    np.testing.assert_array_equal(result.accelerations, result.nominal)


def _distinct(positions):
    return len({tuple(p) for p in positions.tolist()}) == len(positions)


@pytest.mark.parametrize("law", LAWS)
@settings(max_examples=60, deadline=None)
@given(scene=scenes(), data=st.data())
def test_relabelling_permutes_output(law, scene, data):
    positions, velocities, nominal = scene
    assume(_distinct(positions))  # coincident vehicles have no label-free tie-break
    perm = np.array(data.draw(st.permutations(range(len(positions)))))
    base = _filter(law, positions, velocities, nominal)
    permuted = _filter(law, positions[perm], velocities[perm], nominal[perm])
    np.testing.assert_allclose(permuted.accelerations, base.accelerations[perm], atol=1e-9)
    np.testing.assert_array_equal(permuted.active, base.active[perm])
    np.testing.assert_array_equal(permuted.threats, base.threats[perm])


@pytest.mark.parametrize("law", LAWS)
@settings(max_examples=60, deadline=None)
@given(scene=scenes(), quarter_turns=st.integers(0, 3), shift=st.tuples(st.integers(-50, 50), st.integers(-50, 50)),
       jitter_seed=st.integers(0, 2**16))
def test_rotating_and_translating_the_scene_transforms_the_output(law, scene, quarter_turns, shift, jitter_seed):
    positions, velocities, nominal = scene
    assume(_distinct(positions))
    if law.startswith("robust"):
        # The robust law breaks ties between equally good candidates by the vehicles' index parity
        # (docs/robust-law.md, "Ties"), and grid scenes at rest meet its certificates with
        # equality: test it on generic scenes, every state and nominal moved off the grid.
        rng = np.random.default_rng(jitter_seed)
        positions, velocities, nominal = (x + rng.uniform(-1e-3, 1e-3, x.shape) for x in (positions, velocities, nominal))
    rotation = np.linalg.matrix_power(np.array([[0.0, -1.0], [1.0, 0.0]]), quarter_turns)
    base = _filter(law, positions, velocities, nominal)
    moved = _filter(law, positions @ rotation.T + np.array(shift, dtype=float), velocities @ rotation.T,
                    nominal @ rotation.T)
    np.testing.assert_allclose(moved.accelerations, base.accelerations @ rotation.T, atol=1e-9)
    np.testing.assert_array_equal(moved.active, base.active)


# ---------------------------------------------------------------------------- the certified start


def test_certified_start_is_the_laws_stopping_segment_condition():
    # At rest: certified exactly when d_min apart.
    rest = np.zeros((2, 2))
    assert certified_start(np.array([[0.0, 0.0], [2.0, 0.0]]), rest, d_min=2.0, a_max=1.7, dt=0.05)[0, 1]
    assert not certified_start(np.array([[0.0, 0.0], [1.99, 0.0]]), rest, d_min=2.0, a_max=1.7, dt=0.05)[0, 1]
    # Head-on at 5.4 m/s, a_max = 4, dt = 0.3 (issue 9): each stopping length is
    # 5.4^2 / 8 + min(4 * 0.09 / 8, 5.4 * 0.15) = 3.69 m, so 9.34 m apart leaves 1.96 m:
    # not certified, although the braking distances v^2 / (2 a) alone leave 2.05 m.
    positions, velocities = np.array([[0.0, 0.0], [9.34, 0.0]]), np.array([[5.4, 0.0], [-5.4, 0.0]])
    gaps = stopping_gaps(positions, velocities, a_max=4.0, dt=0.3)
    assert gaps[0, 1] == pytest.approx(9.34 - 2 * 3.69)
    assert np.isinf(gaps[0, 0])
    certified = certified_start(positions, velocities, d_min=2.0, a_max=4.0, dt=0.3)
    np.testing.assert_array_equal(certified, [[True, False], [False, True]])
    # ... and the condition is needed: 9 m apart (gap 1.62 m), pushing apart at full
    # authority from the first step, the pair still comes within d_min.
    tighter = np.array([[0.0, 0.0], [9.0, 0.0]])
    assert not certified_start(tighter, velocities, d_min=2.0, a_max=4.0, dt=0.3)[0, 1]
    closest = _fly(tighter, velocities, lambda p, v: np.zeros_like(p), steps=40, dt=0.3, a_max=4.0).min()
    assert closest < 2.0
    # Batched and per-vehicle a_max broadcast like the law's inputs.
    batch = certified_start(np.stack([positions, positions + 5.0]), np.stack([velocities, 0 * velocities]), d_min=2.0,
                            a_max=np.array([[4.0, 4.0], [1.0, 2.0]]), dt=0.3)
    assert batch.shape == (2, 2, 2) and not batch[0, 0, 1] and batch[1, 0, 1]


def _fly(positions, velocities, nominal, steps, dt=DT, a_max=A_MAX, law="robust", **options):
    """Pair distances (T + 1, N, N) of an episode under ``law`` (and its ``options``) with nominal(p, v) -> accelerations."""
    p, v = np.array(positions, dtype=float), np.array(velocities, dtype=float)
    history = [pairwise_distances(p)]
    for _ in range(steps):
        result = filter_accelerations(p, v, nominal(p, v), d_min=D_MIN, a_max=a_max, dt=dt, law=law, **options)
        p, v = integrate(p, v, result.accelerations, dt)
        history.append(pairwise_distances(p))
    return np.stack(history)


# ---------------------------------------------------------------------------- recovery inside d_min


@pytest.mark.parametrize("certificate", CERTIFICATES)
@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("nominal", ["away", "zero", "toward"])
def test_a_pair_at_rest_inside_d_min_separates(nominal, engine, certificate):
    push = {"away": [[-A_MAX, 0.0], [A_MAX, 0.0]], "zero": [[0.0, 0.0], [0.0, 0.0]], "toward": [[A_MAX, 0.0], [-A_MAX, 0.0]]}
    history = _fly([[0.0, 0.0], [1.5, 0.0]], np.zeros((2, 2)), lambda p, v: np.array(push[nominal]), steps=200,
                   engine=engine, certificate=certificate)
    distance = history[:, 0, 1]
    assert np.all(np.diff(distance[: np.argmax(distance >= D_MIN) + 1]) >= -1e-12)  # never closer while recovering
    recovered = int(np.argmax(distance >= D_MIN))
    assert distance[recovered] >= D_MIN and recovered <= 20  # within 1 s at dt = 0.05 s
    assert distance[recovered:].min() >= D_MIN


@pytest.mark.parametrize("certificate", CERTIFICATES)
@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("nominal", ["zero", "to the centre"])
def test_a_cluster_started_inside_d_min_recovers_and_then_keeps_d_min(nominal, engine, certificate):
    rng = np.random.default_rng(0)
    start = rng.uniform(-3.0, 3.0, size=(10, 2))
    push = {"zero": lambda p, v: np.zeros_like(p),
            "to the centre": lambda p, v: -A_MAX * p / np.maximum(np.linalg.norm(p, axis=-1, keepdims=True), 1e-9)}
    history = _fly(start, np.zeros((10, 2)), push[nominal], steps=400, engine=engine, certificate=certificate)
    i, j = np.triu_indices(10, k=1)
    series = history[:, i, j]
    inside = series[0] < D_MIN
    assert inside.sum() >= 5  # several pairs start inside d_min
    # Every pair that starts at >= d_min stays there.
    assert series[:, ~inside].min() >= D_MIN
    # Every pair that starts inside reaches d_min within a bounded time (here 10 s) ...
    assert np.all((series[:, inside] >= D_MIN).any(axis=0))
    recovered = max(int(np.argmax(series[:, k] >= D_MIN)) for k in np.flatnonzero(inside))
    assert recovered * DT <= 10.0
    # ... and after that no pair is below d_min.
    assert series[recovered:].min() >= D_MIN


def test_recovery_leaves_certified_episodes_untouched():
    # From certified starts no pair ever leaves the invariant, so recovery never runs and the
    # decisions are those of the certificate alone: the engaged vehicles are never recovering. The stopping
    # certificate's invariant S (certified_start); the timed one keeps the weaker T, which S implies.
    config = EnvConfig(scenario="random", n_agents=16, scenario_params={"spacing": 5.0}, max_steps=300)
    result = rollout(config, GoalSeeker.for_config(config), [0, 1, 2], law="robust", record=True,
                     shield_options={"certificate": "stopping"})
    assert result.metrics["violations"] == 0
    record = result.record
    for t in range(0, record.positions.shape[0], 10):
        certified = certified_start(record.positions[t], record.velocities[t], d_min=D_MIN, a_max=A_MAX, dt=DT)
        assert certified.all()



# ---------------------------------------------------------------------------- fail closed (issue 22's red team)
# Where the claim's condition seemed to hold and safety did not: each case is refused (ValueError naming the
# argument, never a nominal passed through) or safe.


def _views(positions, velocities):
    """``(1, N, N, 2)`` exact received views of one copy: every vehicle holds every state."""
    positions, velocities = np.asarray(positions, float), np.asarray(velocities, float)
    n = len(positions)
    return (np.broadcast_to(positions[None, None], (1, n, n, 2)).copy(),
            np.broadcast_to(velocities[None, None], (1, n, n, 2)).copy())


PUSHING = ([[0.0, 0.0], [3.0, 0.0]], [[1.0, 0.0], [-1.0, 0.0]], [[[A_MAX, 0.0], [-A_MAX, 0.0]]])


@pytest.mark.parametrize("change, name", [
    ({"position_noise": float("nan")}, "position_noise"), ({"velocity_noise": float("nan")}, "velocity_noise"),
    ({"position_noise": -0.1}, "position_noise"), ({"velocity_noise": -0.1}, "velocity_noise"),
    ({"ages": np.full((1, 2, 2), np.nan)}, "ages"), ({"ages": np.full((1, 2, 2), -0.1)}, "ages"),
    ({"ages": np.zeros((1, 2))}, "ages"), ({"ages": np.zeros((1, 2, 3))}, "ages"),
    ({"v_max": [2.0]}, "v_max"), ({"v_max": [2.0, 2.0, 2.0]}, "v_max"), ({"v_max": float("nan")}, "v_max"),
    ({"v_max": -1.0}, "v_max"), ({"a_max": [A_MAX]}, "a_max"), ({"a_max": [A_MAX] * 3}, "a_max"),
    ({"nominal_accelerations": np.zeros((1, 3, 2))}, "nominal_accelerations"),
    ({"velocities": np.full((1, 2, 2, 2), np.inf)}, "velocities"), ({"positions": np.full((1, 2, 2, 2), np.nan)}, "positions"),
])
def test_the_view_law_refuses_bad_input_by_name(change, name):
    positions, velocities = _views(*PUSHING[:2])
    arguments = dict(positions=positions, velocities=velocities, ages=np.zeros((1, 2, 2)),
                     nominal_accelerations=np.array(PUSHING[2]), d_min=D_MIN, a_max=A_MAX, dt=DT,
                     position_noise=0.1, velocity_noise=0.1)
    from shield.robust import robust_view_law

    robust_view_law(**arguments)  # the good input runs
    arguments.update(change)
    with pytest.raises(ValueError, match=name):
        robust_view_law(**arguments)


def test_the_claim_checks_its_own_inputs():
    from shield.robust import compensated_claim

    config = EnvConfig(n_agents=8, position_noise=0.1)
    assert compensated_claim(config) is None
    for arguments, name in (({"position_noise": float("nan")}, "position_noise"), ({"position_noise": -1.0}, "position_noise"),
                            ({"velocity_noise": float("nan")}, "velocity_noise"), ({"v_max": [2.0]}, "v_max"),
                            ({"v_max": float("nan")}, "v_max"), ({"non_cooperative": [True]}, "non_cooperative"),
                            ({"coasting": "yes"}, "coasting")):
        with pytest.raises(ValueError, match=name):
            compensated_claim(config, **arguments)
    with pytest.raises(ValueError, match="config"):
        compensated_claim("x")


@pytest.mark.parametrize("option, value", [("non_cooperative", [True]), ("non_cooperative", [True, False]),
                                           ("v_max", [2.0]), ("v_max", [2.0] * 9)])
def test_a_per_vehicle_option_of_the_wrong_length_is_refused_not_broadcast(option, value):
    from shield import Shield

    positions = np.stack([5.0 * np.arange(8), np.zeros(8)], axis=-1)
    with pytest.raises(ValueError, match=option):
        filter_accelerations(positions, np.zeros((8, 2)), np.zeros((8, 2)), d_min=D_MIN, a_max=A_MAX, dt=DT,
                             **{option: value})
    if len(value) == 1:
        with pytest.raises(ValueError, match=option):  # refused when the shield is built, not at its first step
            Shield("robust", D_MIN, DT, {option: value})


def test_the_documented_one_bool_mask_still_marks_every_vehicle():
    positions = np.stack([2.5 * np.arange(4), np.zeros(4)], axis=-1)
    nominal = np.tile([[A_MAX, 0.0]], (4, 1))
    result = filter_accelerations(positions, np.zeros((4, 2)), nominal, d_min=D_MIN, a_max=A_MAX, dt=DT,
                                  non_cooperative=True)
    np.testing.assert_array_equal(result.accelerations, nominal)  # nobody runs the law: what was asked


def test_ca_eval_refuses_a_one_element_mask_for_eight_vehicles(capsys):
    from train.evaluate import main

    with pytest.raises(SystemExit) as exit_info:
        main(["--scenario", "antipodal", "--n-agents", "8", "--max-steps", "5", "--shield", "robust",
              "--shield-option", "non_cooperative=[true]"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "non_cooperative" in err and "Traceback" not in err


@pytest.mark.parametrize("offset", [1e6, 9.99e8])
def test_positions_beyond_the_range_the_slack_covers_are_refused(offset):
    from shield.robust import POSITION_RANGE, robust_view_law, uncertified_pairs

    assert offset > POSITION_RANGE
    positions, velocities, nominal = (np.array(x, float) for x in PUSHING)
    far = positions + offset
    state = dict(d_min=D_MIN, a_max=A_MAX, dt=DT)
    for options in ({}, {"engine": "compiled"}, {"certificate": "timed"}):
        with pytest.raises(ValueError, match="positions .*beyond"):
            filter_accelerations(far, velocities, nominal[0], **state, **options)
    with pytest.raises(ValueError, match="positions .*beyond"):
        certified_start(far, velocities, **state)
    with pytest.raises(ValueError, match="positions .*beyond"):
        uncertified_pairs(far, velocities, **state)
    with pytest.raises(ValueError, match="positions .*beyond"):
        robust_view_law(*_views(far, velocities), np.zeros((1, 2, 2)), nominal, **state)
    # An env start out there: refused where the start is checked, before any step.
    config = EnvConfig(scenario="antipodal", n_agents=2, max_steps=5)
    with pytest.raises(ValueError, match="positions .*beyond"):
        rollout(config, GoalSeeker.for_config(config), [0], law="robust",
                reset_options={"positions": far, "velocities": velocities, "goals": far[::-1]})


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("certificate", ["stopping", "timed"])
def test_a_pursuit_scene_at_the_edge_of_the_range_is_as_safe_as_at_the_origin(engine, certificate):
    # Eight vehicles each pushing at full authority towards its nearest neighbour, from a certified grid, with the
    # scene translated to the edge of shield.robust.POSITION_RANGE: no pair ever closer than d_min.
    from shield.robust import POSITION_RANGE

    offset = POSITION_RANGE - 20.0
    p = 4.0 * np.stack([np.arange(8) % 4, np.arange(8) // 4], axis=-1).astype(float) + offset
    v = np.zeros_like(p)
    assert certified_start(p, v, d_min=D_MIN, a_max=A_MAX, dt=DT).all()
    closest, overrides = np.inf, 0
    for _ in range(300):
        distances = pairwise_distances(p)
        np.fill_diagonal(distances, np.inf)
        toward = p[np.argmin(distances, axis=1)] - p
        nominal = A_MAX * toward / np.linalg.norm(toward, axis=-1, keepdims=True)
        result = filter_accelerations(p, v, nominal, d_min=D_MIN, a_max=A_MAX, dt=DT, engine=engine,
                                      certificate=certificate)
        overrides += int(result.active.sum())
        p, v = integrate(p, v, result.accelerations, DT)
        distances = pairwise_distances(p)
        np.fill_diagonal(distances, np.inf)
        closest = min(closest, distances.min())
    assert overrides > 100 and D_MIN <= closest < 2.1  # the pursuit pressed the pairs to the boundary, no further


@pytest.mark.parametrize("certificate", CERTIFICATES)
@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("gap", [2.0 - 1e-12, 2.0 - 1e-9, 2.0, 2.0 + 0.5e-9])
def test_a_pair_at_rest_between_the_recovery_and_certificate_thresholds_moves_apart(gap, engine, certificate):
    # Recovery and the certificate meet at one threshold (shield.robust.certified_gap): a pair at rest closer than
    # d_min + 1e-9 certifies no input, so it recovers instead of braking for ever, and never gets closer.
    from shield.robust import certified_gap

    assert certified_gap(D_MIN) == D_MIN + 1e-9
    history = _fly([[0.0, 0.0], [gap, 0.0]], np.zeros((2, 2)), lambda p, v: np.zeros_like(p), steps=40, engine=engine,
                   certificate=certificate)
    distance = history[:, 0, 1]
    assert np.all(np.diff(distance) >= 0.0)
    assert distance[-1] > certified_gap(D_MIN) + 1e-3  # it moved apart (then held, certified), it did not stay


def test_start_condition_functions_refuse_bad_input_by_name():
    from shield.robust import uncertified_pairs

    positions, velocities = np.array([[0.0, 0.0], [5.0, 0.0]]), np.zeros((2, 2))
    state = dict(d_min=D_MIN, a_max=A_MAX, dt=DT)
    for function in (uncertified_pairs, certified_start):
        for arguments, name in (((np.array([[np.nan, 0.0], [5.0, 0.0]]), velocities), "positions"),
                                ((positions, np.array([[np.inf, 0.0], [0.0, 0.0]])), "velocities"),
                                ((np.zeros(3), np.zeros(3)), "positions"), ((positions, np.zeros((3, 2))), "velocities")):
            with pytest.raises(ValueError, match=name):
                function(*arguments, **state)
        for change, name in (({"a_max": 0.0}, "a_max"), ({"d_min": -1.0}, "d_min"), ({"a_max": [A_MAX] * 3}, "a_max"),
                             ({"a_max": [A_MAX]}, "a_max"), ({"dt": float("nan")}, "dt"),
                             ({"non_cooperative": [True]}, "non_cooperative")):
            with pytest.raises(ValueError, match=name):
                function(positions, velocities, **{**state, **change})
        assert function(positions, velocities, **state) is not None


def test_total_packet_loss_is_refused_in_the_link_config(capsys):
    from train.evaluate import main

    with pytest.raises(ValueError, match="packet_loss"):
        EnvConfig(packet_loss=1.0)
    assert EnvConfig(packet_loss=0.999).packet_loss == 0.999
    with pytest.raises(SystemExit) as exit_info:
        main(["--scenario", "antipodal", "--n-agents", "4", "--max-steps", "5", "--packet-loss", "1"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "packet" in err and "Traceback" not in err
