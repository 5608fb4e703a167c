"""The robust law's separating options, ``separate`` and ``separate_moving`` (shield/separation.py), on the compiled
engine: the two engines give bit-identical outputs (each rule is one scalar primitive of shield/robust/compiled.py,
``separates_kernel`` and ``cone_separates_kernel``, which the compiled loop calls and the numpy engine calls as a
ufunc), on fuzzed scenes, exact and received, and over whole episodes on the STARMAC-like link with intent and the
set filter, with 0 violations from the actual positions."""

from __future__ import annotations

import numpy as np
import pytest

from agents import make_policy
from ca_env import EnvConfig
from ca_env.comms import CONDITION_PRESETS
from ca_env.core import SwarmCore
from shield import Shield, filter_accelerations
from shield.robust import robust_law, robust_view_law
from shield.robust.compiled import cone_separates_kernel, separates_kernel
from shield.robust.primitives import PRIMITIVE
from shield.separation import cone_separates
from tests.nominals import coasting_on_both_engines

D_MIN, A, DT = 2.0, 1.7, 0.05
OPTIONS = [{"separate": True}, {"separate_moving": True}]
IDS = ["separate", "separate_moving"]


def _assert_identical(numpy_result, compiled_result):
    """Every output of the two engines bit for bit."""
    for field in ("accelerations", "nominal", "active", "engaged", "threats"):
        a, b = getattr(numpy_result, field), getattr(compiled_result, field)
        assert a.shape == b.shape and np.array_equal(a, b), (field, np.argwhere(a != b)[:5])


def test_the_ufuncs_are_the_kernels():
    """The numpy engine's rule (the ufunc) and the compiled loop's (the kernel) answer alike, and
    shield.separation.cone_separates is the ufunc; the cone rule at rest is the separate rule up to rounding."""
    rng = np.random.default_rng(0)
    z = lambda scale, size: rng.normal(0, scale, size) + 1j * rng.normal(0, scale, size)  # noqa: E731
    p, v, a = z(5.0, 400), z(2.0, 400) * (rng.random(400) < 0.7), z(1.5, 400)
    near, far = p + z(2.0, 400), p + z(3.0, 400)
    blur = rng.uniform(0.0, 0.2, 400)
    cone = PRIMITIVE["cone_separates"](p, v, a, DT, near, far, blur, 1e-9)
    assert np.array_equal(cone, cone_separates(p, v, a, DT, near, far, blur, 1e-9))
    assert 50 < np.count_nonzero(cone) < 350  # both answers occur
    scalar = [cone_separates_kernel(*args) for args in zip(p, v, a, [DT] * 400, near, far, blur, [1e-9] * 400)]
    assert np.array_equal(cone, scalar)
    rest = PRIMITIVE["separates"](p, a, near, far, blur, 1e-9)
    assert np.array_equal(rest, [separates_kernel(*args) for args in zip(p, a, near, far, blur, [1e-9] * 400)])
    at_rest = PRIMITIVE["cone_separates"](p, 0j, a, DT, near, far, blur, 1e-9)
    assert np.count_nonzero(at_rest != rest) <= 2 and 50 < np.count_nonzero(rest) < 350
    assert not separates_kernel(0j, 0j, 3 + 0j, 3 + 0j, 0.0, 1e-9)  # no input, no direction: no separation
    assert not cone_separates_kernel(0j, 0j, 0j, DT, 3 + 0j, 3 + 0j, 0.0, 1e-9)


@pytest.mark.parametrize("option", OPTIONS, ids=IDS)
def test_fuzzed_states_get_identical_outputs(option):
    # Random scenes from sparse to packed inside d_min (recovering pairs), at rest (where separate acts) or
    # moving, mixed a_max, speed limits, batch rows and the law's other options.
    rng = np.random.default_rng(1)
    separated = vehicles = 0
    for trial in range(200):
        n, rows = int(rng.integers(2, 30)), int(rng.integers(1, 3))
        positions = rng.uniform(0.0, rng.uniform(2.0, 20.0), size=(rows, n, 2))
        velocities = rng.normal(0.0, rng.uniform(0.0, 3.0), size=(rows, n, 2)) * (trial % 2 != 0)
        nominal = rng.normal(0.0, 2.0, size=(rows, n, 2))
        options = dict(option, d_min=D_MIN, a_max=rng.uniform(0.5, 3.0, size=(rows, n)),
                       dt=float(rng.choice([0.02, 0.05, 0.1])), turn=float(rng.uniform(0, np.pi)),
                       keep_moving=bool(rng.integers(2)), creep_speed=float(rng.choice([0.0, 0.3])))
        if trial % 4 == 0:
            options["v_max"] = float(rng.uniform(1.0, 5.0))
        reference = robust_law(positions, velocities, nominal, **options)
        _assert_identical(reference, robust_law(positions, velocities, nominal, **options, engine="compiled"))
        plain = robust_law(positions, velocities, nominal, **{k: v for k, v in options.items() if k not in option})
        separated += int(np.count_nonzero(np.any(reference.accelerations != plain.accelerations, axis=-1)))
        vehicles += n * rows
    assert separated >= 10  # the option changes outputs in these scenes


@pytest.mark.parametrize("option", OPTIONS, ids=IDS)
def test_fuzzed_received_views_get_identical_outputs(option):
    # Each receiver's view: its neighbours displaced within the noise bounds, message ages up to 0.3 s.
    rng = np.random.default_rng(2)
    changed = 0
    for trial in range(40):
        b, n = int(rng.integers(1, 3)), int(rng.integers(2, 12))
        positions = rng.uniform(0.0, rng.uniform(3.0, 12.0), size=(b, n, 2))
        velocities = rng.normal(0.0, 1.0, size=(b, n, 2)) * (trial % 3 != 0)
        e_p, e_v = float(rng.choice([0.0, 0.02, 0.1])), float(rng.choice([0.0, 0.05, 0.1]))
        view_p = positions[:, None] + rng.uniform(-e_p, e_p, (b, n, n, 2)) / 1.5
        view_v = velocities[:, None] + rng.uniform(-e_v, e_v, (b, n, n, 2)) / 1.5
        ages = rng.uniform(0.0, 0.3, (b, n, n))
        eye = np.arange(n)
        view_p[:, eye, eye], view_v[:, eye, eye], ages[:, eye, eye] = positions, velocities, 0.0
        nominal = rng.normal(0.0, 2.0, size=(b, n, 2))
        # The stopping certificate's rules (shield.separation; under the timed one they change fewer outputs here).
        kwargs = dict(option, d_min=D_MIN, a_max=np.full((b, n), A), dt=DT, position_noise=e_p, velocity_noise=e_v,
                      certificate="stopping")
        reference = robust_view_law(view_p, view_v, ages, nominal, **kwargs)
        _assert_identical(reference, robust_view_law(view_p, view_v, ages, nominal, **kwargs, engine="compiled"))
        plain = robust_view_law(view_p, view_v, ages, nominal, d_min=D_MIN, a_max=np.full((b, n), A), dt=DT,
                                position_noise=e_p, velocity_noise=e_v, certificate="stopping")
        changed += int(np.count_nonzero(np.any(reference.accelerations != plain.accelerations, axis=-1)))
    assert changed > 5


def _link_episode(config, steps, then=0, **options):
    """Step one episode per engine on the config's link (each its own trajectory, the compensated law on received
    views), requiring identical shield outputs and positions at every step, then ``then`` steps more with the
    compiled engine alone; returns ``(engaged vehicle-steps, smallest distance between actual positions at the
    samples, goals reached)``."""
    cores, shields = [], []
    for engine in ("numpy", "compiled"):
        core = SwarmCore(config, batch_size=1)
        core.reset(seeds=[0])
        cores.append(core)
        shields.append(Shield.for_config("robust", config, engine=engine, **options))
    policy = make_policy("goal", config, seed=0)
    engaged, closest = 0, np.inf
    n = config.n_agents
    for step in range(steps + then):
        if step == steps:
            cores, shields = cores[1:], shields[1:]
        results = []
        for core, shield in zip(cores, shields):
            nominal = core.commanded_accelerations(policy.act_array(core.observe()))
            results.append(shield.filter_view(core.received_view(), nominal, core.a_max))
        if len(results) == 2:
            _assert_identical(*results)
        engaged += int(results[0].engaged.sum())
        for core, result in zip(cores, results):
            core.step(result.accelerations)
        if len(cores) == 2:
            np.testing.assert_array_equal(cores[0].positions, cores[1].positions)
        gaps = np.linalg.norm(cores[0].positions[0, :, None] - cores[0].positions[0, None], axis=-1)
        closest = min(closest, float(gaps[~np.eye(n, dtype=bool)].min()))
    return engaged, closest, float(cores[0].reached[0].mean())


@pytest.mark.parametrize("scenario, n, steps, then", [("antipodal", 8, 300, 260), ("antipodal", 32, 200, 0),
                                                     ("random", 64, 150, 0)])
def test_whole_episodes_on_the_starmac_link_are_identical_and_safe(scenario, n, steps, then):
    # The STARMAC-like link with intent in the message and the set filter (docs/liveness.md), separate_moving on:
    # where the option keeps the swarm moving. Antipodal 8 reaches every goal within 560 steps (28 s; the last at
    # step 521), the last 260 on the compiled engine alone (the test's time). The stopping certificate (the law
    # robust-separating's default; under the timed one antipodal 8 reached no goal in these 560 steps).
    config = EnvConfig(scenario=scenario, n_agents=n, max_steps=1000, **CONDITION_PRESETS["starmac"],
                       message_intent=True, view_filter=True)
    engaged, closest, goals = _link_episode(config, steps, then, separate_moving=True, certificate="stopping")
    assert engaged > 20
    assert closest >= config.d_min
    if n == 8:
        assert goals == 1.0


def test_exact_state_episode_with_separate_is_identical():
    config = EnvConfig(scenario="antipodal", n_agents=32, max_steps=200)
    cores, shields = [], []
    for engine in ("numpy", "compiled"):
        core = SwarmCore(config, batch_size=1)
        core.reset(seeds=[0])
        cores.append(core)
        shields.append(Shield.for_config("robust", config, engine=engine, separate=True))
    policy = make_policy("goal", config, seed=0)
    for _ in range(200):
        results = [shield(core.positions, core.velocities,
                          core.commanded_accelerations(policy.act_array(core.observe())), core.a_max)
                   for core, shield in zip(cores, shields)]
        _assert_identical(*results)
        for core, result in zip(cores, results):
            core.step(result.accelerations)
    np.testing.assert_array_equal(cores[0].positions, cores[1].positions)


def test_fuzzed_states_with_non_cooperative_vehicles_get_identical_outputs():
    # Non-cooperative vehicles (their corridors the rays of ray_end_kernel, rho 0): random masks per row or one
    # mask for every row, at rest (static obstacles) or moving, with the law's other options.
    rng = np.random.default_rng(5)
    engaged = 0
    for trial in range(150):
        n, rows = int(rng.integers(2, 30)), int(rng.integers(1, 3))
        positions = rng.uniform(0.0, rng.uniform(2.0, 20.0), size=(rows, n, 2))
        velocities = rng.normal(0.0, rng.uniform(0.0, 3.0), size=(rows, n, 2)) * (trial % 3 != 0)
        nominal = rng.normal(0.0, 2.0, size=(rows, n, 2))
        mask = rng.random((rows, n)) < rng.uniform(0.05, 0.5)
        options = dict(d_min=D_MIN, a_max=rng.uniform(0.5, 3.0, size=(rows, n)), dt=float(rng.choice([0.02, 0.05, 0.1])),
                       turn=float(rng.uniform(0, np.pi)), keep_moving=bool(rng.integers(2)),
                       creep_speed=float(rng.choice([0.0, 0.3])), non_cooperative=mask[0] if trial % 4 == 0 else mask)
        if trial % 3 == 0:
            options["v_max"] = float(rng.uniform(1.0, 5.0))
        reference = robust_law(positions, velocities, nominal, **options)
        _assert_identical(reference, robust_law(positions, velocities, nominal, **options, engine="compiled"))
        assert not reference.engaged[np.broadcast_to(options["non_cooperative"], reference.engaged.shape)].any()
        engaged += int(reference.engaged.sum())
    assert engaged > 500


@pytest.mark.parametrize("scenario, n, k, steps", [("random", 8, 2, 400), ("antipodal", 8, 1, 400),
                                                   ("random", 32, 2, 300)])
def test_episodes_with_coasting_vehicles_are_identical_and_safe(scenario, n, k, steps):
    # Exact states, k non-cooperative vehicles coasting from certified starts (shield.testing.coasting_starts, the
    # case the claim covers), 4 seeds as batch rows: identical outputs and trajectories, 0 violations at the samples.
    from shield.testing import coasting_starts

    config = EnvConfig(scenario=scenario, n_agents=n, max_steps=1000, start_check="off", non_cooperative=k)
    seeds = [0, 1, 2, 3]
    reset = coasting_starts(config, seeds, np.random.default_rng(k))
    engaged, closest, _ = coasting_on_both_engines(
        config, seeds, reset, steps, fields=("accelerations", "nominal", "active", "engaged", "threats"))
    assert engaged > 20
    assert closest >= config.d_min


def test_the_compiled_engine_covers_every_option():
    state = (np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]]), np.zeros((3, 2)), np.zeros((3, 2)))
    for option in OPTIONS + [{"non_cooperative": np.array([True, False, False])}]:
        results = [filter_accelerations(*state, d_min=D_MIN, a_max=A, dt=DT, engine=engine, **option)
                   for engine in ("numpy", "compiled")]
        _assert_identical(*results)
    # What stays refused is refused on both engines alike: separating with non-cooperative vehicles.
    for engine in ("numpy", "compiled"):
        with pytest.raises(ValueError, match="does not cover non-cooperative"):
            filter_accelerations(*state, d_min=D_MIN, a_max=A, dt=DT, engine=engine, separate_moving=True,
                                 non_cooperative=np.array([True, False, False]))


def test_a_shield_for_a_large_swarm_with_non_cooperative_vehicles_builds():
    # Shield's dry run at construction spaced one vehicle per mask entry 1e3 d_min apart: at N = 64 that was
    # 126 km, beyond the robust law's position range, and the shield was refused (both engines).
    config = EnvConfig(scenario="random", n_agents=64, non_cooperative=2)
    for engine in ("numpy", "compiled"):
        shield = Shield.for_config("robust", config, engine=engine)
        assert sum(shield.options["non_cooperative"]) == 2
