"""The robust law's selection options (shield/robust.py, "Selection"): hand-computed cases and safety."""

import numpy as np
import pytest

from agents import GoalSeeker, Pursuer, RandomPolicy
from ca_env import EnvConfig
from shield import filter_accelerations
from shield.robust import anticipation_nudges
from shield.segments import as_complex
from train.rollout import rollout

D_MIN, A_MAX, DT = 2.0, 1.7, 0.05
VARIANTS = {
    "least-change": {"selection": "least-change"},
    "horizon": {"horizon": 5.0, "horizon_margin": 1.0},
    "both": {"horizon": 5.0, "horizon_margin": 2.0, "selection": "least-change"},
}


def _nudges(positions, velocities, margin=0.5, horizon=5.0):
    positions, velocities = as_complex(np.asarray(positions, float)), as_complex(np.asarray(velocities, float))
    return anticipation_nudges(positions, velocities, np.full(positions.size, A_MAX), None, d_min=D_MIN,
                               horizon=horizon, margin=margin)


def test_nudges_by_hand():
    # k at the origin at 2 m/s along +x, l 10 m ahead and 1 m up at 2 m/s along -x: closest
    # approach after t* = 10 / 4 = 2.5 s with miss vector (0, 1); the missing offset to
    # d_min + 0.5 = 2.5 m is 1.5 m, so each takes 1.5 / 2.5^2 = 0.24 m/s^2 away from the other.
    nudge = _nudges([[0.0, 0.0], [10.0, 1.0]], [[2.0, 0.0], [-2.0, 0.0]])
    np.testing.assert_allclose(nudge, [-0.24j, 0.24j], atol=1e-12)
    # Exactly head-on: no miss direction; each passes on its own right (k heading +x to -y,
    # l heading -x to +y) with 2.5 / 2.5^2 = 0.4 m/s^2.
    nudge = _nudges([[0.0, 0.0], [10.0, 0.0]], [[2.0, 0.0], [-2.0, 0.0]])
    np.testing.assert_allclose(nudge, [-0.4j, 0.4j], atol=1e-12)
    # The same pair with a miss already beyond d_min + margin, moving apart, or meeting
    # only after the horizon: no nudge.
    np.testing.assert_array_equal(_nudges([[0.0, 0.0], [10.0, 3.0]], [[2.0, 0.0], [-2.0, 0.0]]), 0)
    np.testing.assert_array_equal(_nudges([[0.0, 0.0], [10.0, 0.0]], [[-2.0, 0.0], [2.0, 0.0]]), 0)
    np.testing.assert_array_equal(_nudges([[0.0, 0.0], [10.0, 0.0]], [[2.0, 0.0], [-2.0, 0.0]], horizon=2.0), 0)


def test_nudges_sum_over_pairs():
    # l and m mirror each other about k's path: their nudges on k cancel, and l and m,
    # flying in parallel, are on no collision course with each other.
    positions = [[0.0, 0.0], [10.0, 1.0], [10.0, -1.0]]
    velocities = [[2.0, 0.0], [-2.0, 0.0], [-2.0, 0.0]]
    nudge = _nudges(positions, velocities, margin=0.5)
    np.testing.assert_allclose(nudge, [0.0, 0.24j, -0.24j], atol=1e-12)


def _head_on(distance, **options):
    return filter_accelerations(np.array([[0.0, 0.0], [distance, 0.0]]), np.array([[3.0, 0.0], [-3.0, 0.0]]),
                                np.zeros((2, 2)), d_min=D_MIN, a_max=A_MAX, dt=DT, **options)


def test_least_change_takes_a_certified_input_closer_to_the_nominal():
    # Head-on at 3 m/s each, 7.7 m apart, cruising (zero nominal): the default law turns
    # to the right at nearly full authority; least change overrides too, by less.
    default = _head_on(7.7)
    least = _head_on(7.7, selection="least-change")
    coarse = _head_on(7.7, selection="least-change", refine=0)
    assert default.active.all() and least.active.all()
    assert np.all(np.linalg.norm(least.accelerations, axis=-1) < np.linalg.norm(default.accelerations, axis=-1))
    # Bisection never moves the choice away from the nominal.
    assert np.all(np.linalg.norm(least.accelerations, axis=-1) <= np.linalg.norm(coarse.accelerations, axis=-1) + 1e-12)
    # The two vehicles still choose point-symmetrically.
    np.testing.assert_allclose(least.accelerations[1], -least.accelerations[0], atol=1e-9)
    # 7.0 m apart no input is certified: both brake at full authority, as in the default law.
    for law in (_head_on(7.0), _head_on(7.0, selection="least-change")):
        np.testing.assert_allclose(law.accelerations, [[-A_MAX, 0.0], [A_MAX, 0.0]], atol=1e-12)


def test_aim_weight_pulls_the_choice_towards_the_right_turn():
    pure = _head_on(7.7, selection="least-change")
    biased = _head_on(7.7, selection="least-change", aim_weight=1.0)
    aim = np.array([0.0, -A_MAX])  # vehicle 0's right-of-way aim (its heading +x turned right)
    assert np.linalg.norm(biased.accelerations[0] - aim) <= np.linalg.norm(pure.accelerations[0] - aim) + 1e-12


def test_horizon_corrects_early_and_reports_against_the_nominal():
    # 30 m apart head-on at 3 m/s: no avoid set yet (no threat), but a collision course.
    result = _head_on(30.0, horizon=6.0)
    assert (result.threats == 0).all()
    assert result.active.all() and result.engaged.all()
    np.testing.assert_array_equal(result.nominal, 0.0)  # the nominal is reported as given
    assert result.accelerations[0, 1] < 0 < result.accelerations[1, 1]  # each to its own right
    # The default law leaves the pair alone there.
    assert not _head_on(30.0).active.any()


def test_unknown_selection_is_refused():
    with pytest.raises(ValueError, match="selection"):
        _head_on(7.7, selection="closest")


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("nominal", ["goal", "pursuer", "random"])
def test_zero_violations_over_many_seeds(variant, nominal):
    config = EnvConfig(scenario="random", n_agents=12, dt=DT, max_steps=int(25 / DT), scenario_params={"spacing": 6.0})
    policy = {"goal": GoalSeeker.for_config(config), "pursuer": Pursuer(), "random": RandomPolicy(0)}[nominal]
    metrics = rollout(config, policy, seeds=range(16), law="robust", shield_options=VARIANTS[variant]).metrics
    assert metrics["violations"] == 0
    assert metrics["min_separation"] >= D_MIN
    assert metrics["intervention_rate"] > 0


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_zero_violations_in_symmetric_and_mixed_fleets(variant):
    config = EnvConfig(scenario="antipodal", n_agents=16, dt=0.1, max_steps=600)
    metrics = rollout(config, GoalSeeker.for_config(config), seeds=[0], law="robust",
                      shield_options=VARIANTS[variant]).metrics
    assert metrics["violations"] == 0 and metrics["min_separation"] >= D_MIN
    a_max = (0.6, 1.7, 1.0, 2.5, 1.7, 0.8)
    config = EnvConfig(scenario="antipodal", n_agents=6, a_max=a_max, max_steps=1200,
                       scenario_params={"jitter": 0.3, "angle_offset": None})
    for policy in (GoalSeeker.for_config(config), Pursuer()):
        metrics = rollout(config, policy, seeds=range(4), law="robust", shield_options=VARIANTS[variant]).metrics
        assert metrics["violations"] == 0 and metrics["min_separation"] >= D_MIN


@pytest.mark.parametrize("variant", ["least-change", "horizon"])
def test_zero_violations_from_received_views(variant):
    # Each vehicle decides from its own received view (robust_view_law) under the StarMAC
    # conditions, with the option on: the compensated claim still holds.
    from ca_env.comms import CONDITION_PRESETS

    config = EnvConfig(scenario="random", n_agents=8, dt=DT, max_steps=int(20 / DT), scenario_params={"spacing": 6.0},
                       **CONDITION_PRESETS["starmac"])
    metrics = rollout(config, GoalSeeker.for_config(config), seeds=range(4), law="robust",
                      shield_options=VARIANTS[variant]).metrics
    assert metrics["violations"] == 0 and metrics["min_separation"] >= D_MIN
    assert metrics["intervention_rate"] > 0


def test_every_option_together_on_a_mixed_speed_fleet_from_received_views():
    # The selection options (this file), `separate` (tests/test_conditions.py) and per-vehicle
    # v_max, all at once, each vehicle deciding from its own received view: still 0 violations.
    from ca_env.comms import CONDITION_PRESETS

    options = {"horizon": 5.0, "horizon_margin": 1.0, "selection": "least-change", "separate": True}
    v_max = (0.8, 2.5, 1.2, 2.0, 0.5, 1.5, 2.5, 1.0)
    config = EnvConfig(scenario="random", n_agents=8, dt=DT, max_steps=int(20 / DT), scenario_params={"spacing": 6.0},
                       v_max=v_max, **CONDITION_PRESETS["starmac"])
    for policy in (GoalSeeker.for_config(config), Pursuer()):
        metrics = rollout(config, policy, seeds=range(3), law="robust", shield_options=options).metrics
        assert metrics["violations"] == 0 and metrics["min_separation"] >= D_MIN
        assert metrics["intervention_rate"] > 0
