"""The robust law's removed selection options (shield/robust/options.py, REMOVED_OPTIONS; their figures are in
docs/robust-selection.md): each is refused by name at every entry point, and the options that remain work
together from received views."""

import numpy as np
import pytest

from agents import GoalSeeker, Pursuer
from ca_env import EnvConfig
from shield import Shield, filter_accelerations
from shield.filter import LAW_OPTIONS
from shield.robust import REMOVED_OPTIONS, robust_law, robust_view_law
from train.rollout import rollout

D_MIN, A_MAX, DT = 2.0, 1.7, 0.05
REMOVED = {"selection": "least-change", "aim_weight": 1.0, "refine": 4, "yield_priority": True, "yield_turn": 0.5,
           "horizon": 5.0, "horizon_margin": 1.0}


def _state(n=2):
    return np.stack([5.0 * np.arange(n), np.zeros(n)], axis=-1), np.zeros((n, 2)), np.zeros((n, 2))


def test_the_removed_options_are_the_issue_s():
    assert set(REMOVED_OPTIONS) == set(REMOVED)
    assert not set(REMOVED) & set(LAW_OPTIONS["robust"])


@pytest.mark.parametrize("name", sorted(REMOVED))
def test_a_removed_option_is_refused_by_name_everywhere(name):
    option = {name: REMOVED[name]}
    message = f"option {name} was removed .*docs/robust-selection.md"
    with pytest.raises(ValueError, match=message):
        filter_accelerations(*_state(), d_min=D_MIN, a_max=A_MAX, dt=DT, **option)
    with pytest.raises(ValueError, match=message):
        robust_law(*_state(), d_min=D_MIN, a_max=A_MAX, dt=DT, **option)
    with pytest.raises(ValueError, match=message):
        Shield("robust", D_MIN, DT, option)
    positions, velocities, nominal = _state()
    views = lambda values: np.broadcast_to(values[None, None], (1, 2, 2, 2))  # noqa: E731
    with pytest.raises(ValueError, match=message):
        robust_view_law(views(positions), views(velocities), np.zeros((1, 2, 2)), nominal[None], d_min=D_MIN,
                        a_max=A_MAX, dt=DT, **option)


def test_the_cli_refuses_a_removed_option_with_exit_2(capsys):
    from train.evaluate import main

    with pytest.raises(SystemExit) as exit_info:
        main(["--scenario", "antipodal", "--n-agents", "4", "--max-steps", "5", "--shield", "robust",
              "--shield-option", "selection=least-change"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "selection was removed" in err and "Traceback" not in err


def test_every_option_together_on_a_mixed_speed_fleet_from_received_views():
    # `separate` (tests/test_conditions.py), creep_speed, turn and per-vehicle v_max, all at once, each vehicle
    # deciding from its own received view: still 0 violations.
    from ca_env.comms import CONDITION_PRESETS

    options = {"separate": True, "creep_speed": 0.2, "turn": 1.9635}
    v_max = (0.8, 2.5, 1.2, 2.0, 0.5, 1.5, 2.5, 1.0)
    config = EnvConfig(scenario="random", n_agents=8, dt=DT, max_steps=int(20 / DT), scenario_params={"spacing": 6.0},
                       v_max=v_max, **CONDITION_PRESETS["starmac"])
    for policy in (GoalSeeker.for_config(config), Pursuer()):
        metrics = rollout(config, policy, seeds=range(3), law="robust", shield_options=options).metrics
        assert metrics["violations"] == 0 and metrics["min_separation"] >= D_MIN
        assert metrics["intervention_rate"] > 0
