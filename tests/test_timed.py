"""The robust law's time-aware certificate (shield/robust/timed.py, ``certificate="timed"``).

Each bound of its safety argument is checked against simulation: the braking travel, the tube
around a neighbour's braking after an unknown step, and the certificate itself against
neighbours that take the worst inputs of a fine grid; then whole episodes over many seeds.
"""

import numpy as np
import pytest

from agents import GoalSeeker, Pursuer, RandomPolicy
from ca_env import EnvConfig
from ca_env.dynamics import braking_acceleration, integrate, pairwise_distances
from shield import filter_accelerations
from shield.testing import check_cluster_pushed_to_centre, check_pair_recovery
from shield.robust import compiled as robust_compiled
from shield.robust import SLACK as _SLACK
from shield.robust.timed import (MAX_BRAKING_STEPS, braking_steps, braking_travel, reach, recovering_pairs, timed_certified,
                          tube_radius)
from train.rollout import rollout

D_MIN, A, DT = 2.0, 1.7, 0.05


def _brake(position, velocity, a_max, dt, steps, substeps=1):
    """Positions ``(steps * substeps + 1, ...)`` of the sampled braking, simulated (substeps: points inside each step)."""
    out = [position]
    for _ in range(steps):
        a = braking_acceleration(velocity, a_max, dt)
        for s in range(1, substeps + 1):
            out.append(position + velocity * (s * dt / substeps) + a * (0.5 * (s * dt / substeps) ** 2))
        position, velocity = position + velocity * dt + a * (0.5 * dt * dt), velocity + a * dt
    return np.array(out)


def test_braking_travel_is_the_simulated_braking():
    rng = np.random.default_rng(0)
    speeds = np.concatenate([[0.0, A * DT, 0.5 * A * DT, 3.0], rng.uniform(0, 6, 40)])
    steps = int(np.ceil(speeds.max() / (A * DT))) + 2
    travel = braking_travel(speeds, np.full(speeds.size, A), DT, steps)
    for speed, row in zip(speeds, travel):
        simulated = _brake(np.zeros(1, dtype=complex), np.array([speed + 0j]), A, DT, steps)[:, 0].real
        np.testing.assert_allclose(row, simulated, atol=1e-12)
        assert row[-1] == pytest.approx(row[-2], abs=1e-15)  # stopped within the steps counted


def test_braking_travel_is_the_compiled_kernels_sums():
    # One formula: braking_travel adds the braking primitives in the order of timed_pass_kernel's loop, bit for bit.
    rng = np.random.default_rng(3)
    speeds, a_max = np.concatenate([[0.0, 3.0], rng.uniform(0, 6, 20)]), rng.uniform(0.5, 3.0, 22)
    steps = 60
    travel = braking_travel(speeds, a_max, DT, steps)
    for speed, a, row in zip(speeds, a_max, travel):
        total, sigma = 0.0, float(speed)
        for k in range(1, steps + 1):
            after = robust_compiled.braking_speed_kernel(float(speed), float(a) * DT, k)
            total += robust_compiled.braking_advance_kernel(sigma, after, DT)
            sigma = after
            assert row[k] == total, (speed, a, k)
        assert row[0] == 0.0 and row[-1] > 0.0 or speed == 0.0


@pytest.mark.parametrize("dt", [0.1, DT])
def test_a_neighbours_braking_after_any_step_stays_in_its_tube(dt):
    """shield.robust.timed.tube_radius bounds how far j's braking after any one input lies from its braking after coasting,
    at every time (sampled inside the steps too), here on 400 random states x 24 inputs. The bound is tight: the
    largest growth seen beyond the start's shift reaches 0.9 of its growing part (the 3 a dt min(t, T) of the bound
    before 2026-12-24 was three times that)."""
    rng = np.random.default_rng(1)
    growth_seen = 0.0
    for _ in range(400):
        speed = rng.choice([0.0, 0.02, rng.uniform(0, 0.2), rng.uniform(0, 6)])
        v = speed * np.exp(1j * rng.uniform(0, 2 * np.pi))
        a_max = rng.uniform(0.5, 3.0)
        angles = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        inputs = a_max * rng.uniform(0.0, 1.0, 24) ** 0.1 * np.exp(1j * angles)
        steps = braking_steps(np.array([speed + a_max * dt]), np.array([a_max]), dt) + 1
        reference = _brake(np.array([v * dt]), np.array([v]), a_max, dt, steps, substeps=5)[:, 0]
        after = _brake(v * dt + inputs * (0.5 * dt * dt), v + inputs * dt, a_max, dt, steps, substeps=5)
        t = np.arange(reference.size) * (dt / 5)
        tube = tube_radius(t, speed, a_max, dt)
        gap = np.abs(after - reference[:, None])
        assert np.all(gap <= tube[:, None] + 1e-12)
        start = a_max * 0.5 * dt * dt  # the tube at t = 0: the start's shift
        late = t >= 2 * dt
        if late.any():
            growth_seen = max(growth_seen, float(np.max((gap[late] - start) / (tube[late, None] - start))))
    assert 0.9 < growth_seen <= 1.0


def _closest_over_inputs(pairs, inputs, dt, substeps, chunk=16):
    """Closest distance of each pair over the step (i applies its c, j each of ``inputs``) and the joint braking
    after it, simulated to that pair's own end; ``chunk`` pairs per array operation.

    Args:
        pairs: ``(v_i, p_j, v_j, c, steps)`` per pair, i starting at the origin: complex scalars (m, m/s, m/s^2),
            except that ``p_j`` and ``v_j`` may be complex arrays of one shape (true states of j, each simulated
            alone), and ``steps``, the braking steps to simulate (int).
        inputs: ``(K,)`` complex, j's inputs over the step, m/s^2.
        dt: step, s.
        substeps: points sampled inside each step.

    Returns:
        ``(len(pairs),)``: each pair's closest distance over its states, inputs and time, m. Each point is the one
        the pair simulated alone reaches (the same operations, elementwise); points past its ``steps`` are left out.
    """
    closest = []
    for first in range(0, len(pairs), chunk):
        v_i, p_j, v_j, c, steps = zip(*pairs[first:first + chunk])
        v_i, c = (np.array(x)[:, None, None] for x in (v_i, c))  # (M, 1, 1)
        shape = np.broadcast_shapes(*(np.shape(x) for x in p_j + v_j))
        p_j, v_j = (np.array([np.broadcast_to(y, shape).ravel() for y in x])[..., None] for x in (p_j, v_j))  # (M, S, 1)
        steps = np.array(steps)
        tau = np.linspace(0, dt, substeps + 1)[:, None, None, None]
        during = np.abs((p_j + v_j * tau + inputs * tau ** 2 / 2) - (0j + v_i * tau + c * tau ** 2 / 2)).min(axis=(0, 2, 3))
        b_i = _brake(0j + v_i * dt + c * dt * dt / 2, v_i + c * dt, A, dt, steps.max(), substeps)  # (T, M, 1, 1)
        b_j = _brake(p_j + v_j * dt + inputs * dt * dt / 2, v_j + inputs * dt, A, dt, steps.max(), substeps)  # (T, M, S, K)
        gap = np.abs(b_j - b_i).min(axis=(2, 3))  # (T, M)
        gap[np.arange(gap.shape[0])[:, None] > steps * substeps] = np.inf
        closest.append(np.minimum(during, gap.min(axis=0)))
    return np.concatenate(closest)


@pytest.mark.parametrize("certified", [timed_certified, robust_compiled.timed_certified], ids=["numpy", "compiled"])
@pytest.mark.parametrize("dt", [0.1, 0.05, 0.005])  # at 0.005 braking takes more than MAX_BRAKING_STEPS: the rest is checked whole
def test_a_certified_input_keeps_d_min_against_every_input_of_the_neighbour(dt, certified):
    """The claim of the certificate, pair by pair: an input it passes keeps d_min over the step and the joint
    braking after it, whatever the neighbour applies (32 directions at full authority, half, and none). The
    compiled form is checked on its own too: it also passes a pair early, once the brakings' remaining lengths
    cannot bring it within the clearances still to check."""
    rng = np.random.default_rng(2)
    checked = 0
    grid = np.concatenate([A * np.exp(1j * np.linspace(0, 2 * np.pi, 32, endpoint=False)),
                           0.5 * A * np.exp(1j * np.linspace(0, 2 * np.pi, 8, endpoint=False)), [0j]])
    capped, pairs = False, []
    for _ in range(150 if dt < 0.05 else 600):
        p_j = rng.uniform(2.2, 9.0) * np.exp(1j * rng.uniform(0, 2 * np.pi))
        v_i, v_j = (rng.uniform(0, 4) * np.exp(1j * rng.uniform(0, 2 * np.pi)) for _ in range(2))
        c = rng.uniform(0, 1) * A * np.exp(1j * rng.uniform(0, 2 * np.pi))
        position, velocity = np.array([0j, p_j]), np.array([v_i, v_j])
        steps = braking_steps(np.abs(velocity) + A * dt, np.full(2, A), dt)
        capped |= steps == MAX_BRAKING_STEPS
        ok = certified(np.array([0]), np.array([1]), np.array([[c]]), position, velocity, np.full(2, A), dt,
                       D_MIN, _SLACK, steps)[0, 0]
        if not ok:
            continue
        checked += 1
        full = int(np.ceil(np.abs(velocity).max() / (A * dt))) + 3  # simulated to the end of both brakings
        pairs.append((v_i, p_j, v_j, c, full))
    assert checked > 50
    closest = _closest_over_inputs(pairs, grid, dt, 4 if dt < 0.05 else 8).min()
    assert closest >= D_MIN
    assert capped == (dt == 0.005)


@pytest.mark.parametrize("certified", [timed_certified, robust_compiled.timed_certified], ids=["numpy", "compiled"])
def test_a_certified_input_keeps_d_min_against_every_state_and_input_of_an_uncertain_neighbour(certified):
    """Received views: j is known only within r_p of a believed position and r_v of a believed velocity. An input
    certified against that belief keeps d_min over the step and the joint braking after it for true states of j on
    the edge of its set (8 position and 8 velocity errors, each at full radius) and the inputs of the grid."""
    rng = np.random.default_rng(5)
    grid = np.concatenate([A * np.exp(1j * np.linspace(0, 2 * np.pi, 16, endpoint=False)), [0j]])
    errors = np.exp(1j * np.linspace(0, 2 * np.pi, 8, endpoint=False))
    checked, pairs = 0, []
    for _ in range(400):
        p_j = rng.uniform(2.2, 9.0) * np.exp(1j * rng.uniform(0, 2 * np.pi))
        v_i, v_j = (rng.uniform(0, 4) * np.exp(1j * rng.uniform(0, 2 * np.pi)) for _ in range(2))
        c = rng.uniform(0, 1) * A * np.exp(1j * rng.uniform(0, 2 * np.pi))
        r_p, r_v = rng.uniform(0, 0.3), rng.uniform(0, 0.5)
        position, velocity = np.array([0j, p_j]), np.array([v_i, v_j])
        steps = braking_steps(np.abs(velocity) + A * DT, np.full(2, A), DT)
        ok = certified(np.array([0]), np.array([1]), np.array([[c]]), position, velocity, np.full(2, A), DT, D_MIN,
                       _SLACK, steps, np.array([0.0, r_p]), np.array([0.0, r_v]))[0, 0]
        if not ok:
            continue
        checked += 1
        full = int(np.ceil((np.abs(velocity).max() + r_v) / (A * DT))) + 3
        e_p, e_v = np.meshgrid(r_p * errors[rng.permutation(8)[:3]], r_v * errors, indexing="ij")  # (3, 8) true states
        pairs.append((v_i, p_j + e_p, v_j + e_v, c, full))
    assert checked > 50
    closest = _closest_over_inputs(pairs, grid, DT, 4).min()
    assert closest >= D_MIN


@pytest.mark.parametrize("certified", [timed_certified, robust_compiled.timed_certified], ids=["numpy", "compiled"])
def test_at_dt_0_1_pairs_at_low_speed_just_beyond_d_min_move_and_keep_it(certified):
    """The band where the validation rows jammed at dt = 0.1 (docs/robust-selection.md, "The timed certificate at
    dt 0.1"): vehicles at most 0.3 m/s, 2.0 to 2.2 m apart. Every input certified there keeps d_min over the step
    and the joint braking after it against every input of the neighbour (simulated), and inputs are certified
    down to within 3 cm of d_min (2.014 m here; under the tube of before, 3 a dt min(t, T), none below 2.078 m)."""
    dt = 0.1
    rng = np.random.default_rng(11)
    grid = np.concatenate([A * np.exp(1j * np.linspace(0, 2 * np.pi, 32, endpoint=False)),
                           0.5 * A * np.exp(1j * np.linspace(0, 2 * np.pi, 8, endpoint=False)), [0j]])
    pairs, nearest = [], np.inf
    for _ in range(1500):
        gap = rng.uniform(2.0, 2.2)
        p_j = gap * np.exp(1j * rng.uniform(0, 2 * np.pi))
        v_i, v_j = (rng.choice([0.0, rng.uniform(0, 0.3)]) * np.exp(1j * rng.uniform(0, 2 * np.pi)) for _ in range(2))
        c = A * rng.uniform(0.5, 1.0) ** 0.2 * np.exp(1j * rng.uniform(0, 2 * np.pi))
        position, velocity = np.array([0j, p_j]), np.array([v_i, v_j])
        steps = braking_steps(np.abs(velocity) + A * dt, np.full(2, A), dt)
        if certified(np.array([0]), np.array([1]), np.array([[c]]), position, velocity, np.full(2, A), dt, D_MIN,
                     _SLACK, steps)[0, 0]:
            nearest = min(nearest, gap)
            pairs.append((v_i, p_j, v_j, c, int(np.ceil(np.abs(velocity).max() / (A * dt))) + 3))
    assert len(pairs) > 100 and nearest < D_MIN + 0.03
    assert _closest_over_inputs(pairs, grid, dt, 8).min() >= D_MIN


@pytest.mark.parametrize("dt", [0.1, 0.05, 0.005])
def test_the_compiled_certificate_decides_as_the_numpy_one(dt):
    """``engine="compiled"``'s form of the certificate gives numpy's answer on every pair and input: close pairs,
    vehicles at rest, a fleet of different bounds, capped brakings at dt = 0.005."""
    rng = np.random.default_rng(7)
    checked = passed = 0
    for _ in range(60):
        m = 12
        position = rng.uniform(-5, 5, m) + 1j * rng.uniform(-5, 5, m)
        velocity = rng.uniform(0, 4, m) * np.exp(1j * rng.uniform(0, 2 * np.pi, m)) * (rng.uniform(size=m) > 0.15)
        a_max = rng.choice([0.6, 1.7, 2.5], m)
        src = rng.integers(0, m, 40)
        dst = (src + rng.integers(1, m, 40)) % m
        inputs = a_max[src][:, None] * rng.uniform(0, 1, (40, 9)) * np.exp(1j * rng.uniform(0, 2 * np.pi, (40, 9)))
        steps = braking_steps(np.abs(velocity[src]) + a_max[src] * dt, a_max[src], dt)
        expected = timed_certified(src, dst, inputs, position, velocity, a_max, dt, D_MIN, _SLACK, steps)
        np.testing.assert_array_equal(
            robust_compiled.timed_certified(src, dst, inputs, position, velocity, a_max, dt, D_MIN, _SLACK, steps),
            expected)
        checked, passed = checked + expected.size, passed + expected.sum()
    assert 0.2 < passed / checked < 0.9  # both answers occur often


def test_the_compiled_engine_takes_the_numpy_engines_inputs():
    """The whole law under both engines: the same applied inputs, overrides and threats on crowded states (the
    compiled one tries each vehicle's candidates in the order of their cost until the first certified one and those
    tied with it are known, which gives what numpy's tie_break over all of them picks)."""
    rng = np.random.default_rng(8)
    overridden = 0
    for n, dt in ((6, 0.05), (40, 0.05), (40, 0.1), (200, 0.05)):
        for _ in range(4):
            side = 3.0 * np.sqrt(n)
            positions = rng.uniform(0, side, (3, n, 2))
            velocities = rng.uniform(-3, 3, (3, n, 2))
            nominal = rng.uniform(-2, 2, (3, n, 2))
            results = [filter_accelerations(positions, velocities, nominal, d_min=D_MIN, a_max=A, dt=dt,
                                            certificate="timed", engine=engine) for engine in ("numpy", "compiled")]
            np.testing.assert_array_equal(results[1].accelerations, results[0].accelerations)
            np.testing.assert_array_equal(results[1].active, results[0].active)
            np.testing.assert_array_equal(results[1].threats, results[0].threats)
            overridden += results[0].active.sum()
    assert overridden > 100


def test_far_pairs_pass_with_any_inputs():
    """Pairs farther apart than d_min plus both reaches are never listed: they pass whatever the inputs."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        speeds = rng.uniform(0, 6, 2)
        velocity = speeds * np.exp(1j * rng.uniform(0, 2 * np.pi, 2))
        gap = D_MIN + reach(speeds, np.full(2, A), DT).sum() + 1e-9
        position = np.array([0j, gap * np.exp(1j * rng.uniform(0, 2 * np.pi))])
        inputs = A * np.exp(1j * np.linspace(0, 2 * np.pi, 16, endpoint=False))[None]
        steps = braking_steps(speeds + A * DT, np.full(2, A), DT)
        assert timed_certified(np.array([0, 1]), np.array([1, 0]), np.repeat(inputs, 2, 0), position, velocity,
                               np.full(2, A), DT, D_MIN, _SLACK, steps).all()


def test_a_pair_crossing_apart_in_time_is_left_alone_where_the_stopping_certificate_overrides():
    """Two vehicles crossing each other's path about 1.5 s apart: their stopping segments cross (the stopping
    certificate overrides both), but braking now would keep them apart, and T lets both fly their nominal."""
    positions = np.array([[-0.7, 0.0], [0.0, -5.8]])  # i crosses x = 0 in 0.2 s, j would reach y = 0 in 1.5 s
    velocities = np.array([[3.8, 0.0], [0.0, 3.9]])
    nominal = np.zeros((2, 2))
    stopping = filter_accelerations(positions, velocities, nominal, d_min=D_MIN, a_max=A, dt=DT, certificate="stopping")
    timed = filter_accelerations(positions, velocities, nominal, d_min=D_MIN, a_max=A, dt=DT, certificate="timed")
    assert stopping.active.all()
    assert not timed.active.any() and (timed.threats == 0).all()
    # Head-on, 7 m apart closing at 6 m/s: braking together after a step of coasting leaves about 1.4 m, so both
    # override (8 m apart it leaves 2.4 m, and since the tube's bound of 2026-12-24 both coast on).
    head_on = filter_accelerations(np.array([[-3.5, 0.0], [3.5, 0.0]]), np.array([[3.0, 0.0], [-3.0, 0.0]]), nominal,
                                   d_min=D_MIN, a_max=A, dt=DT, certificate="timed")
    assert head_on.active.all()


# Every period and nominal on the compiled engine; the numpy engine, which flies the same inputs (the identity tests
# below and tests/test_robust_compiled.py), at the coarse period only.
@pytest.mark.parametrize("nominal, dt, engine", [(nominal, dt, "compiled") for nominal in ("goal", "pursuer", "random")
                                                 for dt in (0.02, 0.05, 0.1)]
                         + [(nominal, 0.1, "numpy") for nominal in ("goal", "pursuer", "random")])
def test_zero_violations_over_many_seeds(dt, nominal, engine):
    config = EnvConfig(scenario="random", n_agents=12, dt=dt, max_steps=int(25 / dt), scenario_params={"spacing": 6.0})
    policy = {"goal": GoalSeeker.for_config(config), "pursuer": Pursuer(), "random": RandomPolicy(0)}[nominal]
    seeds = range(8 if dt < 0.05 else 16)  # the fine period's episodes are 2.5 times as long
    metrics = rollout(config, policy, seeds=seeds, law="robust",
                      shield_options={"certificate": "timed", "engine": engine}).metrics
    assert metrics["violations"] == 0 and metrics["min_separation"] >= D_MIN
    assert metrics["intervention_rate"] > 0


@pytest.mark.parametrize("scenario, n, options", [
    ("antipodal", 16, {}), ("rings", None, {}), ("converging_ring", 24, {}), ("antipodal", 8, {"keep_moving": False}),
    # the larger scenes on the compiled engine, which flies the numpy engine's inputs
    ("antipodal", 32, {"engine": "compiled"}), ("random", 64, {"v_max": 2.0, "engine": "compiled"}),
])
def test_zero_violations_on_the_symmetric_scenes(scenario, n, options):
    config = EnvConfig(scenario=scenario, max_steps=600, **({} if n is None else {"n_agents": n}),
                       **({"v_max": options["v_max"]} if "v_max" in options else {}))
    for policy in (GoalSeeker.for_config(config), Pursuer()):
        metrics = rollout(config, policy, seeds=range(1 if scenario == "rings" else 2), law="robust",
                          shield_options={"certificate": "timed", **options}).metrics
        assert metrics["violations"] == 0 and metrics["min_separation"] >= D_MIN


def test_an_unknown_certificate_is_refused():
    # separate and separate_moving run under this certificate since 2026-12-24: tests/test_timed_separate.py
    state = np.array([[0.0, 0.0], [5.0, 0.0]])
    with pytest.raises(ValueError, match="certificate"):
        filter_accelerations(state, np.zeros((2, 2)), np.zeros((2, 2)), d_min=D_MIN, a_max=A, dt=DT, certificate="time")


@pytest.mark.parametrize("conditions", [
    {"broadcast_period": 0.1}, {"latency": 0.1, "packet_loss": 0.2}, {"position_noise": 0.1, "velocity_noise": 0.1},
    {"broadcast_period": 0.2, "latency": 0.05, "packet_loss": 0.1, "position_noise": 0.05, "velocity_noise": 0.05},
], ids=["broadcast", "latency-loss", "noise", "all"])
def test_zero_violations_on_received_views(conditions):
    """Each vehicle decides from its own received view (ca_env.comms), the law compensating for the conditions'
    bounds: six seeds on the compiled engine; on the first two, the numpy engine gives the same metrics."""
    config = EnvConfig(scenario="random", n_agents=12, max_steps=500, scenario_params={"spacing": 6.0}, **conditions)
    for policy in (GoalSeeker.for_config(config), Pursuer()):
        def run(engine, seeds):
            return rollout(config, policy, seeds=seeds, law="robust",
                           shield_options={"certificate": "timed", "engine": engine}).metrics

        metrics = run("compiled", range(6))
        assert metrics["violations"] == 0 and metrics["min_separation"] >= D_MIN
        assert metrics["intervention_rate"] > 0
        assert run("numpy", range(2)) == run("compiled", range(2))


def test_zero_violations_with_a_heterogeneous_fleet():
    """Each pair's tube and sag take each vehicle's own bound."""
    a_max = (0.6, 1.7, 1.0, 2.5, 1.7, 0.8)
    config = EnvConfig(scenario="antipodal", n_agents=6, a_max=a_max, max_steps=1200,
                       scenario_params={"jitter": 0.3, "angle_offset": None})
    for policy in (GoalSeeker.for_config(config), Pursuer()):
        metrics = rollout(config, policy, seeds=range(8), law="robust", shield_options={"certificate": "timed"}).metrics
        assert metrics["violations"] == 0 and metrics["min_separation"] >= D_MIN
        assert metrics["intervention_rate"] > 0


# ---------------------------------------------------------------------------- recovery inside d_min
# (tests/test_robust.py runs the recovery tests of the stopping certificate under both certificates too)


def _fly_timed(positions, nominal, steps, engine, dt=DT):
    """Pair distances ``(T + 1, N, N)`` and the applied inputs ``(T, N, 2)`` of vehicles started at rest."""
    p, v = np.array(positions, dtype=float), np.zeros((len(positions), 2))
    history, applied = [pairwise_distances(p)], []
    for _ in range(steps):
        result = filter_accelerations(p, v, nominal(p), d_min=D_MIN, a_max=A, dt=dt, certificate="timed", engine=engine)
        applied.append(result.accelerations)
        p, v = integrate(p, v, result.accelerations, dt)
        history.append(pairwise_distances(p))
    return np.stack(history), np.stack(applied)


def test_which_pairs_recover():
    """Below d_min + slack (the certificate's threshold) a pair recovers, except one at least d_min apart whose
    vehicles close, or whose states are uncertain; both directions of a pair agree."""
    src, dst = np.array([0, 1]), np.array([1, 0])

    def recovers(gap, v0=0.0, v1=0.0, r_p=None):
        position, velocity = np.array([0j, gap + 0j]), np.array([v0 + 0j, v1 + 0j])
        out = recovering_pairs(src, dst, position, velocity, D_MIN, _SLACK, r_p)
        assert out[0] == out[1]
        return bool(out[0])

    assert recovers(1.5) and recovers(1.5, v0=1.0) and recovers(1.5, v0=-1.0)  # inside d_min: at rest, closing, apart
    assert recovers(D_MIN - 1e-12) and recovers(D_MIN) and recovers(D_MIN + 0.5e-9)
    assert not recovers(D_MIN + 2e-9) and not recovers(3.0)
    assert not recovers(D_MIN + 0.5e-9, v0=0.1) and not recovers(D_MIN + 0.5e-9, v1=-0.1)  # closing, may hold T
    assert recovers(D_MIN + 0.5e-9, v0=-0.1, v1=0.1)  # separating
    assert not recovers(1.9, r_p=np.array([0.0, 0.2]))  # some state of the set is d_min apart
    assert recovers(1.7, r_p=np.array([0.0, 0.2])) and not recovers(D_MIN - 0.5e-9, r_p=np.array([0.0, 1e-9]))


@pytest.mark.parametrize("dt", [DT, 0.1])
@pytest.mark.parametrize("nominal", ["zero", "toward"])
def test_a_pair_at_rest_inside_d_min_separates_and_holds(nominal, dt):
    """1.5 m apart at rest (it stayed there for 40 s before recovery): both engines move it apart without it ever
    getting closer, to d_min within 1 s, and it stays there (10 s); the two engines fly the same inputs. At dt = 0.1
    too, where the tube is widest."""
    push = {"zero": lambda p: np.zeros_like(p), "toward": lambda p: np.array([[A, 0.0], [-A, 0.0]])}[nominal]
    runs = [_fly_timed([[0.0, 0.0], [1.5, 0.0]], push, int(round(10.0 / dt)), engine, dt)
            for engine in ("numpy", "compiled")]
    np.testing.assert_array_equal(runs[1][1], runs[0][1])
    check_pair_recovery(runs[0][0][:, 0, 1], D_MIN, dt)


def test_a_cluster_of_ten_inside_d_min_ends_with_no_pair_inside():
    """Ten vehicles at rest, pairs inside d_min (29 of them stayed there before recovery), pushed to the centre: no
    recovering pair gets closer, every pair reaches d_min and then keeps it, and both engines fly the same inputs."""
    rng = np.random.default_rng(0)
    check_cluster_pushed_to_centre(_fly_timed, rng.uniform(-3.0, 3.0, size=(10, 2)), 300, A, D_MIN)
