"""A vertical speed limit (``v_max_z``) with the robust law on received views in space (docs/robust-law.md, "A vertical
speed limit"; issue 26): both engines bit for bit on fuzzed views and over whole episodes on the STARMAC-like link,
the senders' top speed taken from the cylinder (``hypot(v_max, v_max_z)``, not ``v_max``), 0 violations counted from
the actual positions, the vertical limit kept, and what stays refused (the timed certificate, the plane, bad values)
in one line."""

from __future__ import annotations

import numpy as np
import pytest

from agents import make_policy
from ca_env import EnvConfig
from ca_env.comms import CONDITION_PRESETS
from ca_env.core import SwarmCore
from ca_env.dynamics import speed_limited
from shield import Shield
from shield.robust import compensated_claim, robust_view_law
from shield.testing import same_outputs
from tests.nominals import in_lockstep

D_MIN, A, DT = 2.0, 1.7, 0.05


def _views(rng, b, n, e_p, e_v, velocities):
    """Views ``(B, N, N, 3)`` of random positions in a box and the given true ``velocities`` ``(B, N, 3)``, each
    message within ``e_p``, ``e_v`` of the truth and up to 0.3 s old; own states exact."""
    positions = rng.uniform(0.0, rng.uniform(4.0, 10.0), size=(b, n, 3))
    view_p = positions[:, None] + rng.uniform(-e_p, e_p, (b, n, n, 3)) / 2.0
    view_v = velocities[:, None] + rng.uniform(-e_v, e_v, (b, n, n, 3)) / 2.0
    ages = rng.uniform(0.0, 0.3, (b, n, n))
    eye = np.arange(n)
    view_p[:, eye, eye], view_v[:, eye, eye], ages[:, eye, eye] = positions, velocities, 0.0
    return view_p, view_v, ages


def _in_cylinder(rng, shape, v_max, v_max_z):
    """Random velocities ``shape + (3,)`` inside the cylinder ``|v_xy| <= v_max``, ``|v_z| <= v_max_z``."""
    v = rng.normal(0.0, 1.5, shape + (3,))
    v[..., 2] = np.clip(v[..., 2], -v_max_z, v_max_z)
    v[..., :2] *= np.minimum(1.0, v_max / np.maximum(np.hypot(v[..., 0], v[..., 1]), 1e-9))[..., None]
    return v


@pytest.mark.parametrize("option", [{}, {"separate_moving": True}], ids=["robust", "separate_moving"])
def test_fuzzed_3d_views_with_a_vertical_limit_get_identical_outputs_and_fly_unchanged(option):
    rng = np.random.default_rng(11)
    changed = 0
    for trial in range(24):
        b, n = int(rng.integers(1, 3)), int(rng.integers(2, 9))
        v_max_z = float(rng.choice([0.3, 1.0]))
        v_max = [None, 2.5, rng.uniform(1.5, 3.0, (b, n))][trial % 3]
        velocities = _in_cylinder(rng, (b, n), 1e9 if v_max is None else v_max, v_max_z)
        e_p, e_v = float(rng.choice([0.02, 0.1])), float(rng.choice([0.05, 0.1]))
        view_p, view_v, ages = _views(rng, b, n, e_p, e_v, velocities)
        nominal = rng.normal(0.0, 2.0, size=(b, n, 3))
        kwargs = dict(d_min=D_MIN, a_max=np.full((b, n), A), dt=DT, position_noise=e_p, velocity_noise=e_v, v_max=v_max)
        results = [robust_view_law(view_p, view_v, ages, nominal, **kwargs, **option, v_max_z=v_max_z, engine=engine)
                   for engine in ("numpy", "compiled")]
        same_outputs(results[:1], results[1:], ("accelerations", "nominal", "active", "engaged", "threats"))
        # What the law applies is what the env flies under the cylinder: its limit leaves the inputs unchanged.
        applied = results[0].accelerations
        np.testing.assert_array_equal(speed_limited(velocities, applied, v_max, A, DT, v_max_z), applied)
        assert not (np.abs(velocities[..., 2] + applied[..., 2] * DT) > v_max_z * (1 + 1e-9)).any()
        plain = robust_view_law(view_p, view_v, ages, nominal, **kwargs, **option)
        changed += int(np.count_nonzero(np.any(applied != plain.accelerations, axis=-1)))
    assert changed > 5  # the limit changes outputs in these scenes


def test_the_senders_top_speed_under_a_vertical_limit_is_the_cylinders():
    # Slow receivers (no limit binds their own inputs) among fast senders climbing or sinking inside the tall cylinder
    # |v_xy| <= 1, |v_z| <= 3, faster than 1 m/s. The law with v_max 1 and v_max_z 3 must bound the senders' speed
    # by hypot(1, 3), the cylinder's: it decides as the law with the ball v_max = hypot(1, 3) does, and not as the
    # ball v_max = 1, which the senders' true speed exceeds (that cap would shrink their blur below the truth). The
    # stopping certificate's blur (the timed certificate's widening takes no top speed: shield/robust/timed.py).
    rng = np.random.default_rng(5)
    threats, differ = 0, 0
    for _ in range(40):
        b, n = 1, int(rng.integers(3, 8))
        fast = np.arange(n) % 2 == 1
        velocities = rng.normal(0.0, 0.1, (b, n, 3))
        heading = rng.normal(0.0, 1.0, (b, int(fast.sum()), 2))
        velocities[:, fast, :2] = rng.uniform(0.0, 1.0, (b, int(fast.sum()), 1)) * heading / np.linalg.norm(
            heading, axis=-1, keepdims=True)
        velocities[:, fast, 2] = rng.choice([-1.0, 1.0], (b, int(fast.sum()))) * rng.uniform(1.2, 2.5)
        view_p, view_v, ages = _views(rng, b, n, 0.1, 0.1, velocities)
        nominal = rng.normal(0.0, 0.3, size=(b, n, 3))
        run = lambda **limits: robust_view_law(  # noqa: E731
            view_p, view_v, ages, nominal, d_min=D_MIN, a_max=np.full((b, n), A), dt=DT, position_noise=0.1,
            velocity_noise=0.1, engine="compiled", certificate="stopping", **limits)
        with_limit = run(v_max=1.0, v_max_z=3.0)
        as_cylinder = run(v_max=float(np.hypot(1.0, 3.0)))
        as_ball = run(v_max=1.0)
        slow = ~fast
        for field in ("accelerations", "engaged", "threats"):
            np.testing.assert_array_equal(getattr(with_limit, field)[:, slow], getattr(as_cylinder, field)[:, slow])
        threats += int(with_limit.threats[:, slow].sum())
        differ += int(np.count_nonzero((with_limit.threats[:, slow] != as_ball.threats[:, slow])
                                       | np.any(with_limit.accelerations[:, slow] != as_ball.accelerations[:, slow],
                                                axis=-1)))
    assert threats > 10 and differ > 0  # threats were met, and the two caps differ on some of them


def _episode(config, law, steps, then):
    """One GoalSeeker episode on received views per engine under ``law``, their outputs and positions identical at
    every step, then ``then`` steps on the compiled engine alone. Returns ``(engaged vehicle-steps, smallest distance
    between the actual positions at the samples, largest |v_z|, largest |v_xy|, largest |v|)``."""
    cores, shields = [], []
    for engine in ("numpy", "compiled"):
        core = SwarmCore(config, batch_size=1)
        core.reset(seeds=[0])
        cores.append(core)
        shields.append(Shield.for_config(law, config, engine=engine))
        assert shields[-1].options["v_max_z"] == config.v_max_z
    policy = make_policy("goal", config, seed=0)
    engaged, closest, top = 0, np.inf, np.zeros(3)
    n = config.n_agents
    for result, core in in_lockstep(cores, shields, policy, steps, then, views=True):
        engaged += int(result.engaged.sum())
        p, v = core.positions[0], core.velocities[0]
        gaps = np.linalg.norm(p[:, None] - p[None], axis=-1)
        closest = min(closest, float(gaps[~np.eye(n, dtype=bool)].min()))
        top = np.maximum(top, [np.abs(v[:, 2]).max(), np.hypot(v[:, 0], v[:, 1]).max(), np.linalg.norm(v, axis=-1).max()])
    return engaged, closest, *top


@pytest.mark.parametrize("law, link", [("robust-separating", {}),
                                       ("robust", {"message_intent": True, "view_filter": True})],
                         ids=["separating-starmac", "robust-starmac-intent-filter"])
def test_episodes_on_received_views_with_a_vertical_limit_are_identical_and_safe(law, link):
    # Antipodal 8 on the sphere on the STARMAC-like link, v_max 1 m/s across and v_max_z 0.5 m/s: both engines for
    # 150 steps, then 250 on the compiled engine; 0 violations from the actual positions, the cylinder kept, and the
    # vehicles flew faster than v_max in 3-D (so the senders' cap hypot(v_max, v_max_z) was the one that held).
    config = EnvConfig(scenario="antipodal", n_agents=8, max_steps=1000, dim=3, v_max=1.0, v_max_z=0.5,
                       **CONDITION_PRESETS["starmac"], **link)
    assert compensated_claim(config, separate_moving=law == "robust-separating") is None
    engaged, closest, fastest_z, fastest_xy, fastest = _episode(config, law, 150, 250)
    assert engaged > 20
    assert closest >= config.d_min
    assert fastest_z <= 0.5 * (1 + 1e-9) and fastest_xy <= 1.0 * (1 + 1e-9)
    assert fastest > 1.0 + 1e-3


def test_what_a_vertical_limit_on_views_still_refuses_in_one_line():
    views = np.zeros((1, 2, 2, 3))
    views[:, :, 1, 0] = 5.0
    state = views, np.zeros((1, 2, 2, 3)), np.zeros((1, 2, 2)), np.zeros((1, 2, 3))
    for options, match in (({"v_max_z": -1.0}, "v_max_z"), ({"v_max_z": float("nan")}, "v_max_z"),
                           ({"v_max_z": "fast"}, "v_max_z"), ({"v_max_z": True}, "v_max_z")):
        with pytest.raises(ValueError, match=match) as error:
            robust_view_law(*state, d_min=D_MIN, a_max=A, dt=DT, **{"v_max_z": 0.5, **options})
        assert "\n" not in str(error.value)
    with pytest.raises(ValueError, match="v_max_z.*dim = 3") as error:
        robust_view_law(views[..., :2], np.zeros((1, 2, 2, 2)), np.zeros((1, 2, 2)), np.zeros((1, 2, 2)),
                        d_min=D_MIN, a_max=A, dt=DT, v_max_z=0.5)
    assert "\n" not in str(error.value)
    # Shield.for_config binds the env's limit on received views now; the claim holds when the law has it.
    config = EnvConfig(n_agents=4, dim=3, v_max=3.0, v_max_z=1.0, **CONDITION_PRESETS["starmac"])
    assert Shield.for_config("robust", config).options["v_max_z"] == 1.0
    assert compensated_claim(config) is None
    assert "v_max_z" in compensated_claim(config, v_max_z=None)
