"""The timed certificate against non-cooperative vehicles (shield/robust/timed.py, "Non-cooperative vehicles").

A non-cooperative vehicle keeps its velocity; the others certify against it with no authority (``a_j = 0``: its
braking is its coasting, its tube 0) and keep their braking clear of it in time. Checked here: the certificate's
passes against a fine simulation of i's braking and j's coasting, the hand-computed cases of the stopping
certificate's tests, both engines bit for bit, and 0 violations from certified starts on the stopping certificate's
noncoop scenes.
"""

import numpy as np
import pytest

from ca_env import EnvConfig
from ca_env.dynamics import braking_acceleration
from shield import filter_accelerations
from shield.robust import SLACK, robust_law, stopping_length
from shield.robust.options import UNCOVERED
from shield.robust.timed import braking_steps, timed_certified
from shield.testing import coasting_starts, robust_on_both_engines
from train.rollout import rollout
from tests.nominals import Coasting, coasting_on_both_engines

LAW = dict(d_min=2.0, a_max=1.0, dt=0.1)
TIMED = dict(certificate="timed", **LAW)


def _pair(x, intruder):
    """The stopping certificate's scene (tests/test_robust_noncoop.py): vehicle 0 at (x, 0) flying +x at 2 m/s
    (nominal: coast); vehicle 1 crossing its path upwards at 2 m/s from (10, -4.2), or at rest on it at (10, 0)."""
    other = ([10.0, -4.2], [0.0, 2.0]) if intruder == "crossing" else ([10.0, 0.0], [0.0, 0.0])
    return np.array([[x, 0.0], other[0]]), np.array([[2.0, 0.0], other[1]]), np.zeros((2, 2))


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_a_static_obstacle_hand_computed(engine):
    # The obstacle at rest at (10, 0) never moves: T against it is "i's braking stops d_min from it". The stopping
    # length from 2 m/s is 2.00125 m, so coasting from x ends i's braking at x + 0.2 + 2.00125: x = 5.6 rests
    # 2.19875 m from the obstacle (passes), x = 5.8 1.99875 m (fails), as under the stopping certificate.
    mask = (False, True)
    assert stopping_length(np.float64(2.0), 1.0, 0.1) == pytest.approx(2.00125)
    assert not robust_law(*_pair(5.6, "static"), non_cooperative=mask, engine=engine, **TIMED).active[0]
    result = robust_law(*_pair(5.8, "static"), non_cooperative=mask, engine=engine, **TIMED)
    assert result.active[0] and not result.active[1]
    np.testing.assert_array_equal(result.accelerations[1], [0.0, 0.0])  # the obstacle's output: its nominal


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_crossing_ahead_of_a_coasting_vehicle_passes_where_the_stopping_certificate_overrides(engine):
    # Vehicle 1 climbs the line x = 10 at 1 m/s from y = -20; vehicle 0 flies +x at 4 m/s on y = 0 from x = 5
    # (stopping length 8 m). Its stopping segment [5.4, 13.4] crosses the ray, so the stopping certificate
    # overrides; braking from the step's end, vehicle 0 crosses x = 10 before t = 1.5 s (vehicle 1 then below
    # y = -18) and rests at x = 13.4, 3.4 m from the line: the timed certificate lets it fly on.
    positions, velocities = np.array([[5.0, 0.0], [10.0, -20.0]]), np.array([[4.0, 0.0], [0.0, 1.0]])
    mask = (False, True)
    stopping = robust_law(positions, velocities, np.zeros((2, 2)), non_cooperative=mask, engine=engine,
                          certificate="stopping", **LAW)
    timed = robust_law(positions, velocities, np.zeros((2, 2)), non_cooperative=mask, engine=engine, **TIMED)
    assert stopping.active[0] and not timed.active[0]
    # Treated as cooperative, vehicle 1 could brake: the pair passes the timed certificate too.
    assert not robust_law(positions, velocities, np.zeros((2, 2)), engine=engine, **TIMED).active[0]
    # From x = 2 vehicle 0 would rest at x = 10.4, 0.4 m from the line vehicle 1 will climb: the timed certificate
    # overrides.
    late = robust_law(positions - [[3.0, 0.0], [0.0, 0.0]], velocities, np.zeros((2, 2)), non_cooperative=mask,
                      engine=engine, **TIMED)
    assert late.active[0]


def _brake_and_coast(p_i, v_i, a_i, p_j, v_j, dt, steps, substeps=8):
    """The least distance ``(Q,)`` m between each i braking (sampled, simulated) and its j coasting, over ``steps``
    steps at ``substeps`` points a step. Arrays ``(Q, 2)``: m and m/s; a_i: m/s^2."""
    closest = np.linalg.norm(p_j - p_i, axis=-1)
    for _ in range(steps):
        a = braking_acceleration(v_i, a_i, dt)
        for s in range(1, substeps + 1):
            t = s * dt / substeps
            closest = np.minimum(closest, np.linalg.norm(p_j + v_j * t - (p_i + v_i * t + a * (0.5 * t * t)), axis=-1))
        p_i, v_i, p_j = p_i + v_i * dt + a * (0.5 * dt * dt), v_i + a * dt, p_j + v_j * dt
    return closest


def test_a_certified_input_keeps_d_min_from_a_coasting_vehicle_in_simulation():
    # Random pairs near each other; vehicle i's random inputs against a coasting j (a_j = 0). Every input the
    # certificate passes, flown for one step and then braked, keeps d_min from j's coasting at 8 points a step (the
    # step itself, then the braking until i rests and j has flown 40 s more), and enough of them fail.
    rng = np.random.default_rng(3)
    d_min, dt, a_i = 2.0, 0.1, 1.0
    count = 400
    position = rng.uniform(-6, 6, (count, 2))
    velocity = rng.normal(0, 1.5, (count, 2))
    v_j = rng.normal(0, 1.5, (count, 2))
    drawn = rng.normal(0, 1.0, (count, 2))
    norm = np.linalg.norm(drawn, axis=-1, keepdims=True)
    u = np.where(norm > a_i, drawn / norm * a_i, drawn)  # on the disk |u| <= a_i
    as_points = lambda values: values @ np.array([1.0, 1j])  # noqa: E731
    flat_p = np.concatenate([as_points(position), np.zeros(count, complex)])  # the i, then each one's j at the origin
    flat_v = np.concatenate([as_points(velocity), as_points(v_j)])
    authority = np.concatenate([np.full(count, a_i), np.zeros(count)])
    src, dst = np.arange(count), np.arange(count) + count
    steps = braking_steps(np.linalg.norm(velocity, axis=-1) + a_i * dt, np.full(count, a_i), dt)
    ok = timed_certified(src, dst, as_points(u)[:, None], flat_p, flat_v, authority, dt, d_min, SLACK, steps)[:, 0]
    assert 50 < ok.sum() < count - 50
    closest = np.full(count, np.inf)
    for t in np.linspace(0.0, dt, 9):  # the step itself
        closest = np.minimum(closest, np.linalg.norm(v_j * t - (position + velocity * t + u * (0.5 * t * t)), axis=-1))
    closest = np.minimum(closest, _brake_and_coast(
        position + velocity * dt + u * (0.5 * dt * dt), velocity + u * dt, a_i, v_j * dt, v_j, dt,
        int(np.ceil(np.linalg.norm(velocity + u * dt, axis=-1).max() / (a_i * dt))) + 400))
    assert closest[ok].min() >= d_min
    assert (closest[~ok] < d_min).sum() > 50  # the simulation sees what the certificate refuses


def test_fuzzed_states_get_identical_outputs_on_both_engines():
    # Random masks per row or one mask for every row, at rest (static obstacles) or moving, with the law's options.
    rng = np.random.default_rng(7)
    engaged = 0
    for trial in range(150):
        n, rows = int(rng.integers(2, 20)), int(rng.integers(1, 3))
        positions = rng.uniform(0.0, rng.uniform(2.0, 20.0), size=(rows, n, 2))
        velocities = rng.normal(0.0, rng.uniform(0.0, 3.0), size=(rows, n, 2)) * (trial % 3 != 0)
        nominal = rng.normal(0.0, 2.0, size=(rows, n, 2))
        mask = rng.random((rows, n)) < rng.uniform(0.05, 0.5)
        options = dict(d_min=2.0, a_max=rng.uniform(0.5, 3.0, size=(rows, n)), dt=float(rng.choice([0.05, 0.1])),
                       turn=float(rng.uniform(0, np.pi)), keep_moving=bool(rng.integers(2)), certificate="timed",
                       creep_speed=float(rng.choice([0.0, 0.3])), non_cooperative=mask[0] if trial % 4 == 0 else mask)
        if trial % 3 == 0:
            options["v_max"] = float(rng.uniform(1.0, 5.0))
        reference = robust_on_both_engines(positions, velocities, nominal, **options)
        free = np.broadcast_to(options["non_cooperative"], reference.engaged.shape)
        assert not reference.engaged[free].any()  # a non-cooperative vehicle flies its nominal
        engaged += int(reference.engaged.sum())
    assert engaged > 100


@pytest.mark.parametrize("scenario, n, k, steps", [("random", 8, 2, 300), ("antipodal", 8, 1, 300)])
def test_whole_episodes_are_identical_on_both_engines_and_safe(scenario, n, k, steps):
    config = EnvConfig(scenario=scenario, n_agents=n, max_steps=1000, start_check="off", non_cooperative=k)
    seeds = [0, 1, 2, 3]
    reset = coasting_starts(config, seeds, np.random.default_rng(k))
    engaged, closest, _ = coasting_on_both_engines(config, seeds, reset, steps, certificate="timed")
    assert engaged > 20
    assert closest >= config.d_min


@pytest.mark.parametrize("scenario, k, moving", [("random", 1, True), ("random", 2, True), ("antipodal", 1, True),
                                                 ("antipodal", 2, True), ("random", 2, False)])
def test_safe_against_coasting_vehicles_from_certified_starts(scenario, k, moving):
    # The stopping certificate's scenes (tests/test_robust_noncoop.py), under the timed certificate.
    config = EnvConfig(scenario=scenario, n_agents=8, max_steps=600, start_check="off", non_cooperative=k)
    seeds = list(range(20))
    reset = coasting_starts(config, seeds, np.random.default_rng(k), moving)
    safe = rollout(config, Coasting(config), seeds, law="robust", reset_options=reset,
                   shield_options={"certificate": "timed", "engine": "compiled"})
    assert safe.metrics["certified_start"]
    assert safe.metrics["violations"] == 0 and safe.metrics["min_separation"] >= config.d_min


def test_the_option_is_covered_in_the_plane_and_in_space():
    # In space since 2026-12-24 (the D twins' a_j = 0 case: tests/test_timed_noncoop_three_d.py).
    assert "non_cooperative" not in UNCOVERED[("certificate", "timed")]
    state = np.array([[0.0, 0.0], [5.0, 0.0]])
    result = filter_accelerations(state, np.zeros((2, 2)), np.zeros((2, 2)), non_cooperative=np.array([True, False]),
                                  **TIMED)
    assert not result.active.any()
    result = filter_accelerations(np.zeros((2, 3)) + [[0, 0, 0], [5, 0, 0]], np.zeros((2, 3)), np.zeros((2, 3)),
                                  non_cooperative=np.array([True, False]), **TIMED)
    assert result.accelerations.shape == (2, 3) and not result.active.any()
    with pytest.raises(ValueError, match="separate"):  # what stays refused with non-cooperative vehicles
        filter_accelerations(state, np.zeros((2, 2)), np.zeros((2, 2)), non_cooperative=np.array([True, False]),
                             separate=True, d_min=2.0, a_max=1.0, dt=0.1)
    with pytest.raises(ValueError, match="non_cooperative"):  # a mask of the wrong length, as before
        filter_accelerations(state, np.zeros((2, 2)), np.zeros((2, 2)), non_cooperative=[True], **TIMED)


def test_ca_eval_runs_the_timed_certificate_with_a_mask(capsys):
    from train.evaluate import main

    assert main(["--scenario", "antipodal", "--n-agents", "4", "--max-steps", "20", "--shield", "robust",
                 "--no-progress", "--policy", "zero", "--shield-option", "certificate=timed",
                 "--shield-option", "non_cooperative=[true, false, false, false]"]) == 0
    out = capsys.readouterr().out
    assert "violations" in out


def test_the_docs_script_runs_the_option_on_rows_under_both_certificates():
    # docs/conditions/noncoop_timed.py: the cells of noncoop_rays.py with the option on, once per certificate, in the
    # order of its committed rows (docs/conditions/noncoop_timed.json).
    import importlib.util
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]

    def script(name):
        spec = importlib.util.spec_from_file_location(name, root / "docs" / "conditions" / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module

    timed, rays = script("noncoop_timed"), script("noncoop_rays")
    on = [(c.scenario, c.n_agents, c.env["non_cooperative"], c.tags["case"]) for c in rays.CELLS
          if c.tags["option"] == "on"]
    cells = [(c.scenario, c.n_agents, c.env["non_cooperative"], c.tags["case"]) for c in timed.CELLS]
    assert cells[::2] == cells[1::2] == on
    assert [c.law_options["certificate"] for c in timed.CELLS] == ["stopping", "timed"] * len(on)
    rows = json.loads((root / "docs" / "conditions" / "noncoop_timed.json").read_text())["rows"]
    assert [(r["scenario"], r["n"], r["non_cooperative"], r["case"], r["certificate"]) for r in rows] == \
        [key + (c.law_options["certificate"],) for key, c in zip(cells, timed.CELLS)]
