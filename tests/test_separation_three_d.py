"""The robust law's separating options in space (shield/separation.py, "In D dimensions"; issue 26): the D-dimensional
rules against the planar ones and their own safety argument at the edge of the blur, both engines bit for bit on
fuzzed scenes (exact and received) and over whole episodes, and 0 violations from the actual positions on 3-D scenes
(antipodal on the sphere, random in a box, random on the ground), exact and on the STARMAC-like link with intent and
the set filter."""

from __future__ import annotations

import numpy as np
import pytest

from agents import make_policy
from ca_env import EnvConfig
from ca_env.comms import CONDITION_PRESETS
from ca_env.core import SwarmCore
from shield import Shield
from shield.robust import robust_law, robust_view_law, stopping_length
from shield.robust.compiled import cone_separates_d_kernel, separates_d_kernel
from shield.robust.primitives import PRIMITIVE, SPACE
from shield.separation import cone_separates
from shield.testing import robust_on_both_engines, same_outputs
from tests.nominals import in_lockstep

D_MIN, A, DT = 2.0, 1.7, 0.05
OPTIONS = [{"separate": True}, {"separate_moving": True}]
IDS = ["separate", "separate_moving"]


def _complex(points):
    return points[..., 0] + 1j * points[..., 1]


def _rules_inputs(rng, n, d):
    p, v, a = rng.normal(0, 5, (n, d)), rng.normal(0, 2, (n, d)) * (rng.random((n, 1)) < 0.7), rng.normal(0, 1.5, (n, d))
    return p, v, a, p + rng.normal(0, 2, (n, d)), p + rng.normal(0, 3, (n, d)), rng.uniform(0.0, 0.2, n)


def test_on_two_vectors_the_space_rules_give_the_planar_bits():
    # separates_d_kernel and cone_separates_d_kernel perform the planar kernels' operations in their order.
    p, v, a, near, far, blur = _rules_inputs(np.random.default_rng(0), 2000, 2)
    cone = SPACE["cone_separates"](p, v, a, DT, near, far, blur, 1e-9)
    assert np.array_equal(cone, PRIMITIVE["cone_separates"](*map(_complex, (p, v, a)), DT, _complex(near),
                                                            _complex(far), blur, 1e-9))
    rest = SPACE["separates"](p, a, near, far, blur, 1e-9)
    assert np.array_equal(rest, PRIMITIVE["separates"](_complex(p), _complex(a), _complex(near), _complex(far), blur,
                                                       1e-9))
    assert 300 < np.count_nonzero(cone) < 1700 and 300 < np.count_nonzero(rest) < 1700  # both answers occur


def test_in_space_the_ufuncs_are_the_kernels():
    p, v, a, near, far, blur = _rules_inputs(np.random.default_rng(1), 400, 3)
    cone = SPACE["cone_separates"](p, v, a, DT, near, far, blur, 1e-9)
    assert np.array_equal(cone, cone_separates(p, v, a, DT, near, far, blur, 1e-9))
    assert np.array_equal(cone, [cone_separates_d_kernel(*args) for args in zip(p, v, a, [DT] * 400, near, far, blur,
                                                                                 [1e-9] * 400)])
    rest = SPACE["separates"](p, a, near, far, blur, 1e-9)
    assert np.array_equal(rest, [separates_d_kernel(*args) for args in zip(p, a, near, far, blur, [1e-9] * 400)])
    assert 50 < np.count_nonzero(cone) < 350 and 50 < np.count_nonzero(rest) < 350
    # At rest the cone of the one generator a dt is the half-space rule (up to rounding); no input separates nothing.
    at_rest = SPACE["cone_separates"](p, np.zeros(3), a, DT, near, far, blur, 1e-9)
    assert np.count_nonzero(at_rest != rest) <= 2
    zero, ahead = np.zeros(3), np.full(3, 3.0)
    assert not separates_d_kernel(zero, zero, ahead, ahead, 0.0, 1e-9)
    assert not cone_separates_d_kernel(zero, zero, zero, DT, ahead, ahead, 0.0, 1e-9)
    # NaN fails closed.
    assert not cone_separates_d_kernel(zero, np.array([np.nan, 0.0, 0.0]), zero, DT, ahead, ahead, 0.0, 1e-9)


def _segment_distance(points, a, b):
    """Distances ``(..., K)`` from points ``(..., K, 3)`` to segments ``[a, b]`` ``(..., 3)``."""
    axis = (b - a)[..., None, :]
    t = np.clip(np.sum((points - a[..., None, :]) * axis, -1) / np.maximum(np.sum(axis * axis, -1), 1e-300), 0, 1)
    return np.linalg.norm(points - (a[..., None, :] + t[..., None] * axis), axis=-1)


def test_the_cone_rule_in_space_at_the_edge_of_its_blur():
    # Module docstring, "Why it is safe", case 2 in space: where i's input passes the cone test against j's believed
    # stopping segment, whose ends lie exactly `blur` from the true ones (on the sphere of radius blur, the edge of
    # the Hausdorff bound), every sampled point of i's motion over the step and of its new stopping segment is at
    # least as far from j's true segment as p_i is. Case 3: two vehicles that pass against each other's segments
    # (exact) stay at least |p_i - p_j| apart over the step and their new segments.
    rng = np.random.default_rng(4)
    n = 4000
    p, v, a = rng.normal(0, 4, (n, 3)), rng.normal(0, 2, (n, 3)), rng.normal(0, 1.2, (n, 3))
    v[:500] = 0.0
    true_near, true_far = rng.normal(0, 4, (n, 3)), rng.normal(0, 4, (n, 3))
    blur = rng.uniform(0.0, 0.3, n)
    sphere = lambda: (lambda x: x / np.linalg.norm(x, axis=-1, keepdims=True))(rng.normal(size=(n, 3)))  # noqa: E731
    near, far = true_near + blur[:, None] * sphere(), true_far + blur[:, None] * sphere()
    passed = SPACE["cone_separates"](p, v, a, DT, near, far, blur, 1e-9)
    assert passed.sum() > 200
    t = np.linspace(0.0, DT, 21)[None, :, None]
    motion = p[:, None] + v[:, None] * t + 0.5 * a[:, None] * t * t
    after = v + a * DT
    speed = np.linalg.norm(after, axis=-1)
    stop = motion[:, -1] + after / np.maximum(speed, 1e-300)[:, None] * stopping_length(speed, A, DT)[:, None]
    s = np.linspace(0.0, 1.0, 21)[None, :, None]
    segment = motion[:, -1:] + s * (stop - motion[:, -1])[:, None]
    points = np.concatenate([motion, segment], axis=1)
    start = _segment_distance(p[:, None], true_near, true_far)[:, 0]
    worst = (_segment_distance(points, true_near, true_far).min(axis=1) - start)[passed]
    assert worst.min() >= -1e-9
    # Case 3: j's segment starts at p_j (exact); both pass against each other.
    j = rng.permutation(n)
    stop_of = lambda q, w: q + w / np.maximum(np.linalg.norm(w, axis=-1), 1e-300)[:, None] * stopping_length(  # noqa
        np.linalg.norm(w, axis=-1), A, DT)[:, None]
    both = (SPACE["cone_separates"](p, v, a, DT, p[j], stop_of(p[j], v[j]), 0.0, 1e-9)
            & SPACE["cone_separates"](p[j], v[j], a[j], DT, p, stop_of(p, v), 0.0, 1e-9))
    assert both.sum() > 20
    gap = np.linalg.norm(points[both] - points[j][both], axis=-1).min(axis=1)
    assert np.all(gap >= np.linalg.norm(p[both] - p[j][both], axis=-1) - 1e-9)


@pytest.mark.parametrize("option", OPTIONS, ids=IDS)
def test_fuzzed_3d_states_get_identical_outputs(option):
    # Random scenes in space from sparse to packed inside d_min, at rest (where separate acts) or moving, mixed a_max,
    # speed limits, a ground plane, batch rows and the law's other options.
    rng = np.random.default_rng(5)
    changed = 0
    for trial in range(40):
        n, rows = int(rng.integers(2, 20)), int(rng.integers(1, 3))
        positions = rng.uniform(0.0, rng.uniform(2.0, 8.0), size=(rows, n, 3))
        velocities = rng.normal(0.0, rng.uniform(0.0, 3.0), size=(rows, n, 3)) * (trial % 2 != 0)
        if trial % 2 == 0:  # at rest, scaled so that the closest pair is just outside d_min: where the rules act
            gaps = np.linalg.norm(positions[:, :, None] - positions[:, None], axis=-1) + np.eye(n) * 1e9
            closest = gaps.min(axis=(1, 2))[:, None, None]
            positions = positions * (D_MIN + rng.uniform(0.0, 0.02, (rows, 1, 1))) / closest
        nominal = rng.normal(0.0, 2.0, size=(rows, n, 3))
        options = dict(option, d_min=D_MIN, a_max=rng.uniform(0.5, 3.0, size=(rows, n)),
                       dt=float(rng.choice([0.02, 0.05, 0.1])), turn=float(rng.uniform(0, np.pi)),
                       keep_moving=bool(rng.integers(2)), creep_speed=float(rng.choice([0.0, 0.3])))
        if trial % 4 == 0:
            options["v_max"] = float(rng.uniform(1.0, 5.0))
        if trial % 3 == 0:
            options["ground"] = -1.0
        reference = robust_on_both_engines(positions, velocities, nominal, **options)
        plain = robust_law(positions, velocities, nominal, **{k: v for k, v in options.items() if k not in option})
        changed += int(np.count_nonzero(np.any(reference.accelerations != plain.accelerations, axis=-1)))
    assert changed >= 10  # the option changes outputs in these scenes


@pytest.mark.parametrize("option", OPTIONS, ids=IDS)
def test_fuzzed_3d_received_views_get_identical_outputs(option):
    rng = np.random.default_rng(6)
    changed = 0
    for trial in range(25):
        b, n = int(rng.integers(1, 3)), int(rng.integers(2, 10))
        positions = rng.uniform(0.0, rng.uniform(3.0, 10.0), size=(b, n, 3))
        velocities = rng.normal(0.0, 1.0, size=(b, n, 3)) * (trial % 3 != 0)
        e_p, e_v = float(rng.choice([0.0, 0.02, 0.1])), float(rng.choice([0.0, 0.05, 0.1]))
        view_p = positions[:, None] + rng.uniform(-e_p, e_p, (b, n, n, 3)) / 2.0
        view_v = velocities[:, None] + rng.uniform(-e_v, e_v, (b, n, n, 3)) / 2.0
        ages = rng.uniform(0.0, 0.3, (b, n, n))
        eye = np.arange(n)
        view_p[:, eye, eye], view_v[:, eye, eye], ages[:, eye, eye] = positions, velocities, 0.0
        nominal = rng.normal(0.0, 2.0, size=(b, n, 3))
        # The stopping certificate's rules (shield.separation); under the timed one separate_moving also asks the
        # vehicle d_min plus the blur from the whole segment, and changes fewer of these outputs.
        kwargs = dict(d_min=D_MIN, a_max=np.full((b, n), A), dt=DT, position_noise=e_p, velocity_noise=e_v,
                      certificate="stopping")
        results = [robust_view_law(view_p, view_v, ages, nominal, **kwargs, **option, engine=engine)
                   for engine in ("numpy", "compiled")]
        same_outputs(results[:1], results[1:], ("accelerations", "nominal", "active", "engaged", "threats"))
        plain = robust_view_law(view_p, view_v, ages, nominal, **kwargs)
        changed += int(np.count_nonzero(np.any(results[0].accelerations != plain.accelerations, axis=-1)))
    assert changed > 5


def _episode(config, steps, engines=("numpy", "compiled"), then=0, law="robust-separating", **options):
    """One GoalSeeker episode per engine under ``law`` (exact states, or the config's link on received views), the
    engines' outputs and positions identical at every step; then ``then`` steps with the last engine alone. Returns
    ``(engaged vehicle-steps, smallest distance between actual positions at the samples, lowest altitude, goals
    reached)``."""
    cores, shields = [], []
    for engine in engines:
        core = SwarmCore(config, batch_size=1)
        core.reset(seeds=[0])
        cores.append(core)
        shields.append(Shield.for_config(law, config, engine=engine, **options))
    policy = make_policy("goal", config, seed=0)
    engaged, closest, lowest = 0, np.inf, np.inf
    n = config.n_agents
    for result, core in in_lockstep(cores, shields, policy, steps, then, views=config.has_conditions):
        engaged += int(result.engaged.sum())
        p = core.positions[0]
        gaps = np.linalg.norm(p[:, None] - p[None], axis=-1)
        closest = min(closest, float(gaps[~np.eye(n, dtype=bool)].min()))
        lowest = min(lowest, float(p[:, 2].min()))
    return engaged, closest, lowest, float(core.reached[0].mean())


@pytest.mark.parametrize("scenario, n, params", [("antipodal", 8, None), ("random", 12, None),
                                                 ("random", 12, {"ground": True})])
def test_exact_3d_episodes_are_identical_and_safe(scenario, n, params):
    config = EnvConfig(scenario=scenario, n_agents=n, max_steps=1000, dim=3, scenario_params=params or {})
    engaged, closest, lowest, _ = _episode(config, 250)
    assert engaged > 20
    assert closest >= config.d_min
    if params:
        assert lowest >= 0.0  # the ground plane z = 0, kept from the actual positions


def test_starmac_link_with_intent_and_the_set_filter_in_space_is_identical_and_safe():
    # On received views: the STARMAC-like link with intent in the message and the set filter (docs/conditions.md),
    # as in the plane, antipodal 8 on the sphere; both engines for 200 steps, then 300 on the compiled engine.
    config = EnvConfig(scenario="antipodal", n_agents=8, max_steps=1000, dim=3, **CONDITION_PRESETS["starmac"],
                       message_intent=True, view_filter=True)
    engaged, closest, _, _ = _episode(config, 200, then=300)
    assert engaged > 20
    assert closest >= config.d_min


def test_robust_separating_runs_in_space_and_its_claim_holds():
    from shield.separating import separating_claim

    config = EnvConfig(n_agents=4, dim=3, **CONDITION_PRESETS["starmac"], message_intent=True, view_filter=True)
    assert separating_claim(config, intent_kept=True) is None
    # What the option's argument does not reach is refused in space as in the plane, in one line: non-cooperative
    # vehicles (the timed certificate covers it since 2026-12-24: tests/test_timed_separate.py).
    state = np.array([[0.0, 0.0, 1.0], [5.0, 0.0, 1.0], [0.0, 5.0, 1.0]]), np.zeros((3, 3)), np.zeros((3, 3))
    for options, match in (({"non_cooperative": (True, False, False)}, "does not cover non-cooperative"),):
        with pytest.raises(ValueError, match=match) as error:
            robust_law(*state, d_min=D_MIN, a_max=A, dt=DT, separate_moving=True, **options)
        assert "\n" not in str(error.value)


# --- a vertical speed limit (v_max_z; docs/robust-law.md, "A vertical speed limit") ------------------------------


def test_the_cylinder_kernel_is_the_envs_speed_limit_and_what_the_law_applies_flies_unchanged():
    from ca_env.dynamics import over_speed, speed_limited

    rng = np.random.default_rng(8)
    n = 3000
    v = rng.normal(0, 1.0, (n, 3))
    v[:, 2] = np.clip(v[:, 2], -0.5, 0.5)
    v[:, :2] *= np.minimum(1.0, 2.9 / np.maximum(np.hypot(v[:, 0], v[:, 1]), 1e-9))[:, None]  # inside the cylinder
    a = rng.normal(0, 2.0, (n, 3))
    a *= np.minimum(1.0, A / np.linalg.norm(a, axis=-1))[:, None]
    for v_max in (3.0, -1.0):
        limited = SPACE["limited_box"](v, a, v_max, 0.5, A, DT)
        env = speed_limited(v, a, None if v_max < 0 else v_max, A, DT, 0.5)
        np.testing.assert_allclose(limited, env, rtol=0, atol=1e-12)
        assert np.count_nonzero(np.any(limited != a, axis=-1)) > 100  # the limit acts
        # Idempotent under the env's limit: what the law certifies is what flies.
        np.testing.assert_array_equal(speed_limited(v, limited, None if v_max < 0 else v_max, A, DT, 0.5), limited)
        assert not over_speed(v + limited * DT, None if v_max < 0 else v_max, 0.5).any()


@pytest.mark.parametrize("law", ["robust", "robust-separating"])
def test_a_vertical_speed_limit_in_space_is_identical_between_engines_and_kept(law):
    config = EnvConfig(scenario="antipodal", n_agents=8, max_steps=1000, dim=3, v_max=3.0, v_max_z=0.5)
    cores, runs = [], []
    for engine in ("numpy", "compiled"):
        core = SwarmCore(config)
        core.reset(seeds=[0])
        shield = Shield.for_config(law, config, engine=engine)
        assert shield.options["v_max_z"] == 0.5
        policy = make_policy("goal", config, seed=0)
        outputs, closest, fastest = [], np.inf, 0.0
        for _ in range(250):
            result = shield(core.positions, core.velocities,
                            core.commanded_accelerations(policy.act_array(core.observe())), core.a_max)
            # The law's input flies unchanged: the env's limit leaves it alone.
            from ca_env.dynamics import speed_limited
            np.testing.assert_array_equal(speed_limited(core.velocities, result.accelerations, 3.0, core.a_max, config.dt,
                                                        0.5), result.accelerations)
            outputs.append(result)
            core.step(result.accelerations)
            p = core.positions[0]
            closest = min(closest, float(np.linalg.norm(p[:, None] - p[None], axis=-1)[np.triu_indices(8, 1)].min()))
            fastest = max(fastest, float(np.abs(core.velocities[..., 2]).max()))
        cores.append(core)
        runs.append((outputs, closest, fastest))
    assert same_outputs(runs[0][0], runs[1][0]) > 20
    np.testing.assert_array_equal(cores[0].positions, cores[1].positions)
    assert runs[0][1] >= config.d_min and runs[0][2] <= 0.5 * (1 + 1e-9)


def test_a_vertical_speed_limit_is_refused_where_it_is_not_covered():
    state = np.array([[0.0, 0.0, 1.0], [5.0, 0.0, 1.0], [0.0, 5.0, 1.0]]), np.zeros((3, 3)), np.zeros((3, 3))
    for options, match in (({"v_max_z": -1.0}, "v_max_z"), ({"v_max_z": float("nan")}, "v_max_z")):
        with pytest.raises(ValueError, match=match) as error:
            robust_law(*state, d_min=D_MIN, a_max=A, dt=DT, **{"v_max_z": 0.5, **options})
        assert "\n" not in str(error.value)
    with pytest.raises(ValueError, match="v_max_z.*dim = 3"):
        robust_law(np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2)), d_min=D_MIN, a_max=A, dt=DT, v_max_z=0.5)
    # On received views it runs under both certificates (tests/test_vertical_limit_views.py,
    # tests/test_timed_vertical_limit.py).
    views = np.zeros((1, 2, 2, 3))
    views[:, :, 1, 0] = 5.0
    result = robust_view_law(views, np.zeros((1, 2, 2, 3)), np.zeros((1, 2, 2)), np.zeros((1, 2, 3)), d_min=D_MIN,
                             a_max=A, dt=DT, v_max_z=0.5, certificate="timed")
    assert result.accelerations.shape == (1, 2, 3) and not result.active.any()
