"""The options ``separate`` and ``separate_moving`` under the timed certificate (shield/robust/timed.py, "Separating
from rest", "Separating while moving").

The arguments are checked against simulation at their edge (a vehicle just beyond d_min of a neighbour's stopping
segment), then the law on both engines: the stopped pairs that the timed certificate alone leaves at rest, recovery
with the option, and seeded scenes whose violations are counted from the vehicles' positions.
"""

import numpy as np
import pytest

from agents import GoalSeeker
from ca_env import EnvConfig
from ca_env.comms import CONDITION_PRESETS
from ca_env.core import SwarmCore
from ca_env.dynamics import braking_acceleration, integrate, pairwise_distances
from shield import Shield, filter_accelerations
from shield.robust import SLACK
from shield.robust.options import UNCOVERED
from shield.robust.primitives import PRIMITIVE, segment_distance, stopping_length
from shield.testing import check_cluster_pushed_to_centre, check_pair_recovery, same_outputs

D_MIN, A, DT = 2.0, 1.7, 0.05
TIMED = dict(d_min=D_MIN, a_max=A, dt=DT, certificate="timed", separate=True)


def _path(position, velocity, first, steps, dt, substeps):
    """Positions ``(steps * substeps + 1, ...)`` of vehicles that apply ``first`` (complex m/s^2, or None: brake)
    over the first step and brake (ca_env.dynamics.braking_acceleration) over the others; ``substeps`` points in
    each step."""
    out = [position]
    for k in range(steps):
        a = braking_acceleration(velocity, A, dt) if first is None or k > 0 else first
        for s in range(1, substeps + 1):
            tau = s * dt / substeps
            out.append(position + velocity * tau + a * (0.5 * tau * tau))
        position, velocity = position + velocity * dt + a * (0.5 * dt * dt), velocity + a * dt
    return np.array(out)


def _separates(position, inputs, near, far):
    """The law's test (shield.robust.compiled.separates_kernel as its ufunc), exact states."""
    return PRIMITIVE["separates"](position, inputs, near, far, 0.0, SLACK)


def _stop_end(position, velocity, dt):
    """The far end of the stopping segments of vehicles at ``position`` with ``velocity`` (complex), m."""
    return PRIMITIVE["segment_end"](position, velocity, stopping_length(np.abs(velocity), np.full(np.shape(velocity), A),
                                                                        dt))


def _edge_states(rng, count, gap_low, gap_high, dt):
    """``count`` neighbours j (complex position, velocity) whose stopping segment passes ``gap_low`` to ``gap_high``
    m beyond d_min from a vehicle at rest at the origin (T holds for the pair, at its edge)."""
    v_j = rng.uniform(0.0, 4.0, count) * np.exp(1j * rng.uniform(0, 2 * np.pi, count))
    v_j[rng.uniform(size=count) < 0.2] = 0.0  # some at rest
    length = stopping_length(np.abs(v_j), np.full(count, A), dt)
    # the point of j's segment nearest to the origin, at D_MIN + gap from it, at a fraction of the segment
    along = rng.uniform(0.0, 1.0, count) * length
    heading = np.where(v_j != 0, v_j / np.where(v_j != 0, np.abs(v_j), 1.0), 1.0)
    side = heading * 1j * rng.choice([-1.0, 1.0], count)
    nearest = (D_MIN + rng.uniform(gap_low, gap_high, count)) * side
    p_j = nearest - heading * along
    return p_j, v_j


@pytest.mark.parametrize("dt", [0.05, 0.1])
def test_an_input_that_separates_from_rest_keeps_d_min_while_the_neighbour_brakes(dt):
    """Case 2 of the argument, simulated: vehicle i at rest just beyond d_min (1e-6 to 3e-3 m) of the neighbour's
    stopping segment takes an input of its fan; the neighbour brakes. Every input the test passes keeps d_min over
    the step and the joint braking after it (T at the next sample); among the inputs it refuses, some come within
    d_min, so the test is what keeps it there."""
    rng = np.random.default_rng(4)
    count = 400
    p_j, v_j = _edge_states(rng, count, 1e-6, 3e-3, dt)
    fan = A * np.concatenate([np.exp(1j * np.arange(32) * np.pi / 16), 0.5 * np.exp(1j * np.arange(16) * np.pi / 8)])
    inputs = fan[None, :] * np.exp(1j * rng.uniform(0, 2 * np.pi, (count, 1)))
    passed = _separates(0j, inputs, p_j[:, None], _stop_end(p_j, v_j, dt)[:, None])
    steps = int(np.ceil((np.abs(v_j).max() + A * dt) / (A * dt))) + 3
    path_i = _path(np.zeros(inputs.shape, complex), np.zeros(inputs.shape, complex), inputs, steps, dt, 8)
    path_j = _path(p_j[:, None], v_j[:, None] + 0j, None, steps, dt, 8)
    closest = np.abs(path_i - path_j).min(axis=0)  # (count, C)
    assert passed.sum() > 1000 and (~passed).sum() > 1000
    assert closest[passed].min() >= D_MIN
    assert closest[~passed].min() < D_MIN


def _cone_passes(p_i, v_i, inputs, p_j, end_j, dt):
    """The law's test of ``separate_moving`` under the timed certificate on exact states: i at least d_min plus the
    slack from j's whole stopping segment, and its motion cone pointing away from it (the primitives)."""
    clear = segment_distance(p_i, p_i, p_j, end_j) >= D_MIN + SLACK
    return clear & PRIMITIVE["cone_separates"](p_i, v_i, inputs, dt, p_j, end_j, 0.0, SLACK)


def _away_from(point, rng, count, spread):
    """Unit complex directions within ``spread`` rad of the direction from ``point`` (complex) to the origin."""
    return -point / np.abs(point) * np.exp(1j * rng.uniform(-spread, spread, count))


@pytest.mark.parametrize("dt", [0.05, 0.1])
def test_a_moving_input_whose_cone_separates_keeps_d_min_while_the_neighbour_brakes(dt):
    """``separate_moving``, case 2 simulated: i moving (up to 3 m/s, mostly away from j's stopping segment) from 1e-6
    to 3e-3 m beyond d_min of it, with an input of its fan; j brakes. Every input the test passes keeps d_min over the
    step and the joint braking after it; among those it refuses some come within d_min."""
    rng = np.random.default_rng(9)
    count = 400
    p_j, v_j = _edge_states(rng, count, 1e-6, 3e-3, dt)
    end_j = _stop_end(p_j, v_j, dt)
    nearest = segment_distance(0j, 0j, p_j, end_j)
    assert nearest.min() > D_MIN
    v_i = rng.uniform(0.0, 3.0, count) * _away_from(0.5 * (p_j + end_j), rng, count, 2.0)  # mostly away from j's
    fan = A * np.concatenate([np.exp(1j * np.arange(32) * np.pi / 16), 0.5 * np.exp(1j * np.arange(16) * np.pi / 8)])
    inputs = fan[None, :] * np.exp(1j * rng.uniform(0, 2 * np.pi, (count, 1)))
    passed = _cone_passes(0j, v_i[:, None], inputs, p_j[:, None], end_j[:, None], dt)
    steps = int(np.ceil((max(np.abs(v_j).max(), np.abs(v_i).max()) + A * dt) / (A * dt))) + 3
    path_i = _path(np.zeros(inputs.shape, complex), v_i[:, None] + 0 * inputs, inputs, steps, dt, 8)
    path_j = _path(p_j[:, None], v_j[:, None] + 0j, None, steps, dt, 8)
    closest = np.abs(path_i - path_j).min(axis=0)
    assert passed.sum() > 1000 and (~passed).sum() > 1000
    assert closest[passed].min() >= D_MIN
    assert closest[~passed].min() < D_MIN


def test_two_moving_vehicles_whose_cones_both_separate_keep_d_min():
    """``separate_moving``, case 3 simulated: both moving apart-ish, 1e-6 to 3e-3 m beyond d_min of each other's
    stopping segment, each with an input that its test passes against the other: the step and the joint braking
    after it keep d_min."""
    rng = np.random.default_rng(10)
    count = 3000
    p_j = (D_MIN + rng.uniform(1e-6, 3e-3, count)) * np.exp(1j * rng.uniform(0, 2 * np.pi, count))
    v_i = rng.uniform(0.0, 2.0, count) * _away_from(p_j, rng, count, 1.2)
    v_j = rng.uniform(0.0, 2.0, count) * -_away_from(p_j, rng, count, 1.2)
    u_i, u_j = (A * rng.uniform(0.2, 1.0, count) * np.exp(1j * rng.uniform(0, 2 * np.pi, count)) for _ in range(2))
    end_i, end_j = _stop_end(0j * p_j, v_i, DT), _stop_end(p_j, v_j, DT)
    ok = _cone_passes(0j, v_i, u_i, p_j, end_j, DT) & _cone_passes(p_j, v_j, u_j, 0j * p_j, end_i, DT)
    steps = int(np.ceil((2.0 + A * DT) / (A * DT))) + 3
    closest = np.abs(_path(0j * p_j, v_i, u_i, steps, DT, 8) - _path(p_j, v_j, u_j, steps, DT, 8)).min(axis=0)
    assert ok.sum() > 200
    assert closest[ok].min() >= D_MIN


def test_two_vehicles_at_rest_that_both_separate_keep_d_min():
    """Case 3, simulated: both at rest 1e-6 to 3e-3 m beyond d_min, each with an input that separates it from the
    other (the other's stopping segment is its position): the step and the joint braking after it keep d_min."""
    rng = np.random.default_rng(6)
    count = 2000
    p_j = (D_MIN + rng.uniform(1e-6, 3e-3, count)) * np.exp(1j * rng.uniform(0, 2 * np.pi, count))
    u_i, u_j = (A * rng.uniform(0.2, 1.0, count) * np.exp(1j * rng.uniform(0, 2 * np.pi, count)) for _ in range(2))
    ok = _separates(0j, u_i, p_j, p_j) & _separates(p_j, u_j, 0j, 0j)
    steps = int(np.ceil(A * DT / (A * DT))) + 3
    zero = np.zeros(count, complex)
    closest = np.abs(_path(zero, zero, u_i, steps, DT, 8) - _path(p_j, zero, u_j, steps, DT, 8)).min(axis=0)
    assert ok.sum() > 200
    assert closest[ok].min() >= D_MIN


def test_the_separating_options_are_no_longer_refused_under_the_timed_certificate():
    assert UNCOVERED[("certificate", "timed")] == ()
    state = np.array([[0.0, 0.0], [5.0, 0.0]]), np.zeros((2, 2)), np.zeros((2, 2))
    moving = dict(TIMED, separate=False, separate_moving=True)
    for options in (TIMED, moving):
        assert not filter_accelerations(*state, **options).active.any()
        with pytest.raises(ValueError, match="separate"):  # still not with non-cooperative vehicles
            filter_accelerations(*state, non_cooperative=np.array([True, False]), **options)


def _fly(positions, nominal, steps, engine, separate=True, dt=DT):
    """Pair distances ``(T + 1, N, N)`` and applied inputs ``(T, N, D)`` of vehicles started at rest."""
    p = np.array(positions, dtype=float)
    v = np.zeros_like(p)
    history, applied = [pairwise_distances(p)], []
    for _ in range(steps):
        result = filter_accelerations(p, v, nominal(p), d_min=D_MIN, a_max=A, dt=dt, certificate="timed",
                                      engine=engine, separate=separate)
        applied.append(result.accelerations)
        p, v = integrate(p, v, result.accelerations, dt)
        history.append(pairwise_distances(p))
    return np.stack(history), np.stack(applied)


def _toward(goal):
    return lambda p: np.clip(1.5 * (goal - p), -A, A)  # noqa: E731


@pytest.mark.parametrize("dim", [2, 3])
def test_a_pair_at_rest_just_beyond_d_min_that_wants_to_swap_moves_apart_only_with_separate(dim):
    """At rest 2.001 m apart, each wanting the other's side: the timed certificate certifies no input there (the
    in-step clearance asks d_min + a dt^2 / 2 from the current position), so the pair stays at rest for 20 s. With
    ``separate`` it backs apart, never coming within d_min, and gets past; both engines fly the same inputs."""
    start = np.zeros((2, dim))
    start[1, 0] = D_MIN + 1e-3
    goal = np.zeros((2, dim))
    goal[:, 0] = (12.0, -10.0)
    nominal = _toward(goal)
    stuck = _fly(start, nominal, 400, "compiled", separate=False)[0][:, 0, 1]
    assert np.all(stuck == stuck[0])
    runs = [_fly(start, nominal, 400, engine) for engine in ("numpy", "compiled")]
    np.testing.assert_array_equal(runs[1][1], runs[0][1])
    distance = runs[0][0][:, 0, 1]
    assert distance.min() >= D_MIN and distance.max() > 10.0
    assert distance[-1] > D_MIN + 1.0  # past each other, not back in the jam


@pytest.mark.parametrize("nominal", ["zero", "toward"])
def test_a_pair_at_rest_inside_d_min_recovers_and_holds_with_separate(nominal):
    """1.5 m apart at rest, with the option: recovery moves it apart without it getting closer, to d_min within 1 s,
    and it keeps d_min for 10 s; the two engines fly the same inputs."""
    push = {"zero": lambda p: np.zeros_like(p), "toward": lambda p: np.array([[A, 0.0], [-A, 0.0]])}[nominal]
    runs = [_fly([[0.0, 0.0], [1.5, 0.0]], push, 200, engine) for engine in ("numpy", "compiled")]
    np.testing.assert_array_equal(runs[1][1], runs[0][1])
    check_pair_recovery(runs[0][0][:, 0, 1], D_MIN, DT)


def test_a_cluster_of_ten_inside_d_min_recovers_with_separate():
    """Ten vehicles at rest, pairs inside d_min, pushed to the centre: no recovering pair gets closer, every pair
    reaches d_min and then keeps it; both engines fly the same inputs."""
    rng = np.random.default_rng(0)
    check_cluster_pushed_to_centre(_fly, rng.uniform(-3.0, 3.0, size=(10, 2)), 300, A, D_MIN)


def _episodes(config, seeds, steps, option="separate", views=False):
    """GoalSeeker episodes (one batch row per seed) under the timed certificate with ``option`` on both engines,
    checked identical at every step (shield.testing.same_outputs, and the positions), on exact states or (``views``)
    received views. Returns (engaged vehicle-steps, violating pair-samples counted from the positions, the closest
    distance, the vehicles that moved at all)."""
    cores, shields = [], []
    for engine in ("numpy", "compiled"):
        core = SwarmCore(config, batch_size=len(seeds))
        core.reset(seeds=seeds)
        cores.append(core)
        shields.append(Shield.for_config("robust", config, engine=engine, certificate="timed", **{option: True}))
    policy = GoalSeeker.for_config(config)
    start = cores[0].positions.copy()
    i, j = np.triu_indices(config.n_agents, k=1)
    engaged = violations = 0
    closest = np.inf
    for _ in range(steps):
        results = []
        for core, shield in zip(cores, shields):
            nominal = core.commanded_accelerations(policy.act_array(core.observe()))
            results.append([shield.filter_view(core.received_view(), nominal, core.a_max) if views
                            else shield(core.positions, core.velocities, nominal, core.a_max)])
        engaged += same_outputs(*results)
        for core, result in zip(cores, results):
            core.step(result[0].accelerations)
        np.testing.assert_array_equal(cores[0].positions, cores[1].positions)
        p = cores[0].positions
        gaps = np.linalg.norm(p[:, i] - p[:, j], axis=-1)
        violations += int((gaps < config.d_min).sum())
        closest = min(closest, float(gaps.min()))
    moved = int((np.linalg.norm(cores[0].positions - start, axis=-1) > 0.5).sum())
    return engaged, violations, closest, moved


@pytest.mark.parametrize("option", ["separate", "separate_moving"])
@pytest.mark.parametrize("scenario, n, dim, steps, params", [
    ("antipodal", 8, 2, 400, {"jitter": 0.3, "angle_offset": None}),
    ("random", 12, 2, 300, {"spacing": 4.0}),
    ("antipodal", 8, 3, 300, {"jitter": 0.3, "angle_offset": None}),
])
def test_zero_violations_on_seeded_scenes_on_both_engines(scenario, n, dim, steps, params, option):
    config = EnvConfig(scenario=scenario, n_agents=n, dim=dim, max_steps=steps, scenario_params=params)
    engaged, violations, closest, moved = _episodes(config, [0, 1, 2], steps, option)
    assert engaged > 0 and moved > 0
    assert violations == 0 and closest >= D_MIN


@pytest.mark.parametrize("option", ["separate", "separate_moving"])
def test_zero_violations_on_the_starmac_link_on_both_engines(option):
    """Received views (the STARMAC-like link: 10 Hz, 50 ms, 10 % loss, 0.1 m and 0.1 m/s errors), where position
    error parks vehicles within d_min plus the blur: both engines identical, 0 violations from the positions."""
    config = EnvConfig(scenario="antipodal", n_agents=8, max_steps=300, **CONDITION_PRESETS["starmac"],
                       scenario_params={"jitter": 0.3, "angle_offset": None})
    engaged, violations, closest, moved = _episodes(config, [0, 1], 250, option, views=True)
    assert engaged > 0 and moved > 0
    assert violations == 0 and closest >= D_MIN
