"""The cbf law keeps a ground plane in space (issue 26; shield/cbf.py, "The ground"): the barrier's row by hand,
a vehicle diving at full authority stops above the plane, random 30 on the ground under a diving nominal never
goes below it (counted from the actual positions), the registry binds the scene's plane, bad input fails closed."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from ca_env import EnvConfig
from ca_env.dynamics import integrate
from shield import Shield
from shield.cbf import cbf_law, ground_rows
from train.rollout import rollout

A_MAX = 1.7


def _diver():
    """docs/ground/ground.py's Diver: a Pursuer pushed down (the nominal of tests/test_robust_ground.py)."""
    path = Path(__file__).resolve().parents[1] / "docs" / "ground" / "ground.py"
    spec = importlib.util.spec_from_file_location("ground_script", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.Diver()


def test_the_ground_row_is_the_barrier_of_one_vehicle_braking_alone():
    positions = np.array([[0.0, 0.0, 3.0], [1.0, 2.0, 0.05], [0.0, 0.0, -1.0], [0.0, 0.0, 0.05]])
    velocities = np.array([[0.5, 0.0, -1.0], [0.0, 0.0, -0.5], [0.0, 0.0, -0.2], [0.0, 0.0, 0.3]])
    normals, bounds = ground_rows(positions, velocities, np.full(4, A_MAX), 0.0, 0.1, 1.0)
    assert np.array_equal(normals, np.tile([0.0, 0.0, -1.0], (4, 1)))
    root = np.sqrt(2 * A_MAX * 2.9)
    h = root - 1.0  # sqrt(2 a (z - g - margin)) + v_z
    assert bounds[0] == pytest.approx(4 * h**3 + A_MAX * -1.0 / root, rel=1e-12)
    assert bounds[1] == bounds[2] == -np.inf  # descending within the margin, or below the plane: no input
    assert bounds[3] == np.inf  # rising there: free


@pytest.mark.parametrize("dt", [0.01, 0.05, 0.1])
def test_a_vehicle_diving_at_full_authority_stops_above_the_plane(dt):
    positions, velocities = np.array([[[0.0, 0.0, 5.0]]]), np.array([[[0.0, 0.0, -2.0]]])
    lowest, applied = 5.0, []
    for _ in range(int(round(12 / dt))):
        result = cbf_law(positions, velocities, np.array([[[0.3, 0.0, -A_MAX]]]), d_min=2.0, a_max=np.array([[A_MAX]]),
                         dt=dt, ground=0.0)
        applied.append(result.accelerations)
        positions, velocities = integrate(positions, velocities, result.accelerations, dt)
        lowest = min(lowest, float(positions[..., 2].min()))
    assert 0.0 < lowest < 0.2  # it came down to the margin (0.1 m), and not below the plane
    assert np.all(np.linalg.norm(np.concatenate(applied), axis=-1) <= A_MAX * (1 + 1e-9))
    free = cbf_law(np.array([[[0.0, 0.0, 5.0]]]), np.array([[[0.0, 0.0, -2.0]]]), np.array([[[0.3, 0.0, -A_MAX]]]),
                   d_min=2.0, a_max=np.array([[A_MAX]]), dt=dt)
    assert not free.active.any()  # without the option the plane is not seen


def test_random_30_on_the_ground_under_a_diver_stays_above_the_plane():
    config = EnvConfig(scenario="random", n_agents=30, dt=0.05, dim=3, scenario_params={"ground": True}, max_steps=300,
                       start_check="off")
    assert Shield.for_config("cbf", config).options["ground"] == 0.0  # the scene's plane, bound as for bvc
    kept = rollout(config, _diver(), seeds=[0, 1], law="cbf", record=True)
    altitude = kept.record.positions[..., 2]  # every sample, the start included
    assert kept.metrics["ground_violations"] == int((altitude < 0.0).sum()) == 0
    assert kept.metrics["min_altitude"] == float(altitude.min()) > 0.0
    # The caller's option wins: without the plane the same diver flies the swarm into it.
    blind = rollout(config, _diver(), seeds=[0, 1], law="cbf", shield_options={"ground": None}).metrics
    assert blind["ground_violations"] > 1000 and blind["min_altitude"] < -10.0


def test_bad_ground_fails_closed():
    p, v, a = np.zeros((1, 2, 3)), np.zeros((1, 2, 3)), np.zeros((1, 2, 3))
    p[0, 1, 0] = 5.0
    for bad in (np.nan, np.inf, "0", True):
        with pytest.raises(ValueError, match="ground"):
            cbf_law(p, v, a, d_min=2.0, a_max=np.full((1, 2), A_MAX), dt=0.05, ground=bad)
    with pytest.raises(ValueError, match="ground.*dim = 3"):
        cbf_law(p[..., :2], v[..., :2], a[..., :2], d_min=2.0, a_max=np.full((1, 2), A_MAX), dt=0.05, ground=0.0)
    with pytest.raises(ValueError, match="ground"):
        Shield.for_config("cbf", EnvConfig(scenario="random", n_agents=4, dim=3), ground=2e9)
    assert "ground" not in Shield.for_config("cbf", EnvConfig(scenario="random", n_agents=4, dim=3)).options
