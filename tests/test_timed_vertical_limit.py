"""The option ``v_max_z`` under the timed certificate (shield/robust/timed.py, "A vertical speed limit"): the law
certifies what the env flies under the cylinder, on both engines, on exact states and received views."""

import numpy as np
import pytest

from agents import GoalSeeker
from ca_env import EnvConfig
from ca_env.comms import CONDITION_PRESETS
from ca_env.core import SwarmCore
from ca_env.dynamics import braking_acceleration, speed_limited
from shield import Shield
from shield.robust import compensated_claim
from shield.robust.options import UNCOVERED
from shield.testing import robust_on_both_engines
from tests.nominals import in_lockstep

D_MIN, A, DT = 2.0, 1.7, 0.05
V_MAX, V_MAX_Z = 1.0, 0.5


def test_v_max_z_is_no_longer_refused_under_the_timed_certificate():
    assert "v_max_z" not in UNCOVERED[("certificate", "timed")]
    assert UNCOVERED[("certificate", "timed")] == ()


def test_the_inputs_it_certifies_are_the_ones_the_env_flies():
    """Crowded states inside the cylinder: both engines give the same bits; every applied input is in the ball
    ``|a| <= a_max``, ``speed_limited`` under the cylinder leaves it as it is (what was certified flies), braking is
    never changed by the cylinder, and the option changes the law's choice (it is not ignored)."""
    rng = np.random.default_rng(3)
    changed = overridden = 0
    for _ in range(6):
        b, n = 4, 10
        positions = rng.uniform(0.0, 9.0, (b, n, 3))
        horizontal = rng.uniform(0, V_MAX, (b, n)) * np.exp(1j * rng.uniform(0, 2 * np.pi, (b, n)))
        velocities = np.stack([horizontal.real, horizontal.imag, rng.uniform(-V_MAX_Z, V_MAX_Z, (b, n))], -1)
        nominal = rng.uniform(-2.0, 2.0, (b, n, 3))
        options = dict(d_min=D_MIN, a_max=A, dt=DT, certificate="timed", v_max=V_MAX)
        result = robust_on_both_engines(positions, velocities, nominal, v_max_z=V_MAX_Z, **options)
        ball = robust_on_both_engines(positions, velocities, nominal, **options)
        applied = result.accelerations
        assert np.linalg.norm(applied, axis=-1).max() <= A * (1 + 1e-12)
        np.testing.assert_array_equal(speed_limited(velocities, applied, V_MAX, A, DT, V_MAX_Z), applied)
        brake = braking_acceleration(velocities, A, DT)
        np.testing.assert_array_equal(speed_limited(velocities, brake, V_MAX, A, DT, V_MAX_Z), brake)
        changed += int((applied != ball.accelerations).any(axis=-1).sum())
        overridden += int(result.active.sum())
    assert overridden > 20 and changed >= 10


def _episodes(config, steps, then, views: bool):
    """GoalSeeker episodes (two seeds) under the timed certificate with the env's limit (Shield.for_config binds it),
    both engines for ``steps`` steps, checked identical (outputs and positions), then ``then`` on the compiled one
    alone. Returns (engaged vehicle-steps, violating pair-samples and the closest distance, both from the actual
    positions, the largest |v_z|, |v_xy| and |v|)."""
    cores, shields = [], []
    for engine in ("numpy", "compiled"):
        core = SwarmCore(config, batch_size=2)
        core.reset(seeds=[0, 1])
        cores.append(core)
        shields.append(Shield.for_config("robust", config, engine=engine, certificate="timed"))
        assert shields[-1].options["v_max_z"] == config.v_max_z
    policy = GoalSeeker.for_config(config)
    i, j = np.triu_indices(config.n_agents, k=1)
    engaged = violations = 0
    closest, top = np.inf, np.zeros(3)
    for result, core in in_lockstep(cores, shields, policy, steps, then, views):
        engaged += int(result.engaged.sum())
        p, v = core.positions, core.velocities
        gaps = np.linalg.norm(p[:, i] - p[:, j], axis=-1)
        violations += int((gaps < config.d_min).sum())
        closest = min(closest, float(gaps.min()))
        top = np.maximum(top, [np.abs(v[..., 2]).max(), np.hypot(v[..., 0], v[..., 1]).max(),
                               np.linalg.norm(v, axis=-1).max()])
    return engaged, violations, closest, top


@pytest.mark.parametrize("views", [False, True], ids=["exact", "starmac"])
def test_episodes_with_a_vertical_limit_are_identical_and_safe(views):
    """Antipodal 8 on the sphere, v_max 1 m/s across and v_max_z 0.5 m/s, on exact states and on the STARMAC-like
    link: 0 violations from the actual positions, the cylinder kept, and vehicles faster than v_max in 3-D."""
    link = CONDITION_PRESETS["starmac"] if views else {}
    config = EnvConfig(scenario="antipodal", n_agents=8, max_steps=1000, dim=3, v_max=V_MAX, v_max_z=V_MAX_Z, **link)
    assert compensated_claim(config) is None
    engaged, violations, closest, (fastest_z, fastest_xy, fastest) = _episodes(config, 120, 200, views)
    assert engaged > 20
    assert violations == 0 and closest >= config.d_min
    assert fastest_z <= V_MAX_Z * (1 + 1e-9) and fastest_xy <= V_MAX * (1 + 1e-9)
    assert fastest > V_MAX + 1e-3
