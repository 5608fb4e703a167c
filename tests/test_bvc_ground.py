"""bvc keeps the ground plane (issue 26; shield/bvc.py, "The ground"; docs/three-d.md, "The ground plane").

The ground's face of the cell is kept by an invariant row (``shield.bvc.ground_limit``), not by the moving faces'
stopping constraint, which a fast fall outruns. Counted from the actual positions at every sample, on exact states
and on received views (the view law takes the ground too; a vehicle's own state is exact)."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from ca_env import EnvConfig, SwarmCore
from ca_env.dynamics import integrate
from shield import Shield
from shield.bvc import bvc_law, bvc_view_law, ground_limit
from shield.robust import stopping_length

D_MIN, A_MAX = 2.0, 1.7
DOWN = np.array([0.0, 0.0, -A_MAX])


def _diver():
    """docs/ground/ground.py's Diver (a Pursuer pushed down), the nominal that flies a swarm into the ground."""
    path = Path(__file__).resolve().parents[1] / "docs" / "ground" / "ground.py"
    spec = importlib.util.spec_from_file_location("ground_script", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.Diver(3)


def _sag(dt):
    return A_MAX * dt * dt / 8.0


# --- the row by hand ------------------------------------------------------------------------------


@pytest.mark.parametrize("dt", [0.01, 0.05, 0.1])
def test_the_ground_row_is_invariant_and_keeps_every_point_of_the_step(dt):
    # States on or inside the invariant set b >= L(c): full authority upwards meets the row, and every input that
    # meets it leaves the next state in the set, with no point of the step beyond the face.
    rng = np.random.default_rng(0)
    closing = rng.uniform(-6.0, 8.0, 20000)
    length = np.maximum(closing, 0.0) ** 2 / (2.0 * A_MAX) + _sag(dt)
    bounds = length + np.where(rng.random(20000) < 0.3, 0.0, rng.exponential(0.5, 20000))
    # L is at least the robust law's sampled stopping length.
    assert np.all(length >= stopping_length(np.maximum(closing, 0.0), A_MAX, dt) - 1e-12)
    limit = ground_limit(bounds, closing, A_MAX, dt)
    assert np.all(limit >= -A_MAX * (1.0 + 1e-9))
    s = np.minimum(limit, rng.uniform(-A_MAX, A_MAX, 20000))  # inputs along the face's normal that meet the row
    after_b = bounds - closing * dt - 0.5 * s * dt * dt
    after_c = closing + s * dt
    assert np.all(after_b >= np.maximum(after_c, 0.0) ** 2 / (2.0 * A_MAX) + _sag(dt) - 1e-9)
    turn = np.clip(closing / np.maximum(-s, 1e-300), 0.0, dt)  # where the face's distance is least within the step
    assert np.all(bounds - closing * turn - 0.5 * s * turn * turn >= -1e-9)
    # The row is tight: a little more towards the face leaves the set.
    over = limit + 1e-3
    worse_b = bounds - closing * dt - 0.5 * over * dt * dt
    assert np.all(worse_b < np.maximum(closing + over * dt, 0.0) ** 2 / (2.0 * A_MAX) + _sag(dt))


def test_the_ground_row_by_hand():
    dt = 0.05
    # At rest exactly at the set's edge b = a dt^2 / 8: only inputs away from the face (s <= 0) are allowed.
    assert ground_limit(np.array(_sag(dt)), np.array(0.0), A_MAX, dt) == pytest.approx(0.0, abs=1e-12)
    # On the edge while closing at 2 m/s: full authority away from the face, exactly.
    edge = 4.0 / (2.0 * A_MAX) + _sag(dt)
    assert ground_limit(np.array(edge), np.array(2.0), A_MAX, dt) == pytest.approx(-A_MAX, rel=1e-9)
    # Beyond the face, at rest: no input keeps it.
    assert ground_limit(np.array(-0.1), np.array(0.0), A_MAX, dt) < -A_MAX


# --- the minimal reproduction -----------------------------------------------------------------------


def _fall(law, dt, steps, height=20.0, sideways=2.0):
    """A lone vehicle ``height`` m up, moving sideways, whose nominal dives at full authority; the lowest centre at
    every sample and the summed counters."""
    p, v = np.array([[[0.0, 0.0, height]]]), np.array([[[sideways, 0.0, 0.0]]])
    lowest, counters = height, {}
    for _ in range(steps):
        result = law(p, v, DOWN[None, None], dt)
        for name, count in result.counters.items():
            counters[name] = counters.get(name, 0) + int(count.sum())
        p, v = integrate(p, v, result.accelerations, dt)
        lowest = min(lowest, float(p[..., 2].min()))
    return lowest, counters


def _exact(p, v, nominal, dt):
    return bvc_law(p, v, nominal, d_min=D_MIN, a_max=A_MAX, dt=dt, ground=0.0)


def _viewed(p, v, nominal, dt):
    return bvc_view_law(p[:, :, None], v[:, :, None], np.zeros((1, 1, 1)), nominal, d_min=D_MIN, a_max=A_MAX, dt=dt,
                        ground=0.0, position_noise=0.1)


@pytest.mark.parametrize("law", [_exact, _viewed], ids=["exact", "view"])
@pytest.mark.parametrize("dt, height", [(0.01, 20.0), (0.05, 20.0), (0.1, 10.0)])
def test_a_lone_sideways_diver_stays_above_the_ground(law, dt, height):
    # Before the fix: at dt 0.05 s the stopping constraint turned infeasible 9.9 m up at 5.75 m/s down, the vehicle
    # braked against its whole velocity (1.61 of 1.7 m/s^2 upwards) and went 0.41 m below the plane (0.52 m at
    # dt 0.01 s, 0.33 m at dt 0.1 s from 10 m), on exact states and on the view alike.
    lowest, counters = _fall(law, dt, int(12.0 / dt), height=height)
    assert lowest >= 0.01 and counters["bvc_ground"] > 0  # at or above ground + margin; the row acted
    # Without the ground the same dive goes through the plane.
    free = _fall(lambda p, v, n, step: bvc_law(p, v, n, d_min=D_MIN, a_max=A_MAX, dt=step), dt, int(8.0 / dt),
                 height=height)
    assert free[0] < -5.0 and "bvc_ground" not in free[1]


def test_a_vehicle_below_the_plane_climbs_at_full_authority():
    result = bvc_law(np.array([[0.0, 0.0, -0.5]]), np.array([[1.0, 0.0, -1.0]]), DOWN[None], d_min=D_MIN, a_max=A_MAX,
                     dt=0.05, ground=0.0)
    np.testing.assert_array_equal(result.accelerations, [[0.0, 0.0, A_MAX]])
    assert result.counters["bvc_ground"].tolist() == [1] and result.counters["bvc_outside"].tolist() == [1]


@pytest.mark.parametrize("ground", [np.nan, np.inf, "0", True, [0.0]])
def test_a_bad_ground_fails_closed(ground):
    with pytest.raises(ValueError, match="ground must be a finite altitude"):
        bvc_law(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), d_min=D_MIN, a_max=A_MAX, dt=0.05, ground=ground)
    with pytest.raises(ValueError, match="ground must be a finite altitude"):
        bvc_view_law(np.zeros((1, 1, 1, 3)), np.zeros((1, 1, 1, 3)), np.zeros((1, 1, 1)), np.zeros((1, 1, 3)),
                     d_min=D_MIN, a_max=A_MAX, dt=0.05, ground=ground)


def test_without_a_ground_there_is_no_ground_counter():
    result = bvc_law(np.zeros((2, 3)) + [[0, 0, 0], [5, 0, 0]], np.zeros((2, 3)), np.zeros((2, 3)), d_min=D_MIN,
                     a_max=A_MAX, dt=0.05)
    assert set(result.counters) == {"bvc_outside", "bvc_sidestep", "bvc_infeasible"}


# --- a swarm on the ground -----------------------------------------------------------------------------


def _swarm(config, seeds, steps, view):
    """bvc on the ground scene under the diver, on exact states or on received views; the vehicle-samples below
    z = 0 and the lowest centre, from the actual positions at every sample (the start included)."""
    core = SwarmCore(config)
    core.reset(seeds=list(seeds))
    shield = Shield.for_config("bvc", config)
    assert shield.options["ground"] == 0.0
    diver = _diver()
    below, lowest = int((core.positions[..., 2] < 0.0).sum()), float(core.positions[..., 2].min())
    for _ in range(steps):
        nominal = core.commanded_accelerations(diver.act_array(core.observe()))
        if view:
            result = shield.filter_view(core.received_view(), nominal, core.a_max)
        else:
            result = shield(core.positions, core.velocities, nominal, core.a_max)
        core.step(result.accelerations)
        below += int((core.positions[..., 2] < 0.0).sum())
        lowest = min(lowest, float(core.positions[..., 2].min()))
    return below, lowest


@pytest.mark.slow
@pytest.mark.parametrize("view", [False, True], ids=["exact", "view"])
def test_random_30_under_the_diver_keeps_the_ground(view):
    # Before the fix: vehicles went below the plane in both (they reached it falling, braking sideways too).
    fields = dict(position_noise=0.05, latency=0.05) if view else {}
    config = EnvConfig(scenario="random", n_agents=30, dt=0.05, dim=3, scenario_params={"ground": True},
                       max_steps=400, start_check="off", **fields)
    below, lowest = _swarm(config, range(4), 400, view)
    assert below == 0 and lowest >= 0.0
