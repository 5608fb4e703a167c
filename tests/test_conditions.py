"""Real-world conditions (issue 11): the broadcast link, the speed limit in the dynamics, received views,
the compensated robust law and non-cooperative vehicles."""

from pathlib import Path

import numpy as np
import pytest

import ca_env
from agents import make_policy
from ca_env.comms import perfect_view
from ca_env.config import EnvConfig
from ca_env.core import SwarmCore
from ca_env.dynamics import speed_limited
from ca_env.episode import shielded_step
from shield import Shield, ShieldWrapper, filter_accelerations
from shield.robust import compensated_claim, neighbour_sets, robust_law, robust_view_law
from train.rollout import rollout

STARMAC = dict(broadcast_period=0.1, latency=0.05, packet_loss=0.1, position_noise=0.1, velocity_noise=0.1)


# --- config ------------------------------------------------------------------------------------


def test_conditions_are_off_by_default_and_validated():
    config = EnvConfig()
    assert not config.has_conditions and not config.non_cooperative_mask.any()
    assert SwarmCore(config).comms is None
    assert EnvConfig(**STARMAC).has_conditions
    for bad, name in ((dict(packet_loss=1.5), "packet_loss"), (dict(latency=-0.1), "latency"),
                      (dict(position_noise=float("nan")), "position_noise"), (dict(non_cooperative=9), "non_cooperative"),
                      (dict(non_cooperative=[True] * 3), "non_cooperative"), (dict(broadcast_period=True), "broadcast_period")):
        with pytest.raises(ValueError, match=name):
            EnvConfig(**bad)
    mask = EnvConfig(n_agents=3, non_cooperative=(False, True, False)).non_cooperative_mask
    np.testing.assert_array_equal(mask, [False, True, False])
    np.testing.assert_array_equal(EnvConfig(n_agents=3, non_cooperative=2).non_cooperative_mask, [True, True, False])


def test_turning_conditions_on_does_not_change_the_starts():
    plain, noisy = SwarmCore(EnvConfig(n_agents=10), 3), SwarmCore(EnvConfig(n_agents=10, **STARMAC), 3)
    for core in (plain, noisy):
        core.reset(seeds=[0, 1, 2])
    for name in ("positions", "velocities", "goals"):
        np.testing.assert_array_equal(getattr(plain, name), getattr(noisy, name))


# --- the link ------------------------------------------------------------------------------------


def _run(config, steps, seed=0, copies=1):
    core = SwarmCore(config, copies)
    core.reset(seeds=[seed + k for k in range(copies)])
    rng = np.random.default_rng(5)
    history = [(core.positions.copy(), core.velocities.copy())]
    views = [core.received_view()]
    for _ in range(steps):
        core.step(rng.uniform(-2.0, 2.0, core.positions.shape))
        history.append((core.positions.copy(), core.velocities.copy()))
        views.append(core.received_view())
    return core, history, views


def test_ages_follow_the_period_and_latency():
    dt = 0.05
    config = EnvConfig(n_agents=6, dt=dt, broadcast_period=0.2, latency=0.1)
    _, _, views = _run(config, 40)
    ages = np.stack([v.ages for v in views[10:]])  # (T, 1, N, N)
    off = ~np.eye(6, dtype=bool)
    # Every message is 2 samples old on arrival (latency 0.1 s) and replaced every 4 samples (period 0.2 s).
    assert ages[..., off].min() == pytest.approx(0.1)
    assert ages[..., off].max() == pytest.approx(0.1 + 0.2 - dt)
    np.testing.assert_array_equal(ages[:, :, np.arange(6), np.arange(6)], 0.0)


def test_messages_carry_bounded_noise_of_the_stamped_state():
    config = EnvConfig(n_agents=5, position_noise=0.3, velocity_noise=0.2)
    _, history, views = _run(config, 20)
    errors_p, errors_v = [], []
    for (positions, velocities), view in zip(history, views):
        errors_p.append(np.linalg.norm(view.positions[0] - positions[0][None], axis=-1))
        errors_v.append(np.linalg.norm(view.velocities[0] - velocities[0][None], axis=-1))
    errors_p, errors_v = np.array(errors_p), np.array(errors_v)
    assert errors_p.max() <= 0.3 and errors_v.max() <= 0.2
    assert errors_p.max() > 0.2 and errors_v.max() > 0.1  # the errors are drawn, not zero
    np.testing.assert_array_equal(errors_p[:, np.arange(5), np.arange(5)], 0.0)  # own state exact


def test_lost_messages_leave_the_start_message_and_the_link_is_reproducible():
    config = EnvConfig(n_agents=4, packet_loss=0.999)
    core, history, views = _run(config, 12)
    off = ~np.eye(4, dtype=bool)
    held = off & np.isclose(views[-1].ages[0], 12 * config.dt)  # no message since the start exchange
    assert held.sum() >= 6
    np.testing.assert_array_equal(views[-1].positions[0][held], np.broadcast_to(history[0][0][0][None], (4, 4, 2))[held])
    config = EnvConfig(n_agents=4, **STARMAC)
    a, b = _run(config, 15, seed=3)[2], _run(config, 15, seed=3)[2]
    c = _run(config, 15, seed=4)[2]
    np.testing.assert_array_equal(a[-1].positions, b[-1].positions)
    assert not np.array_equal(a[-1].positions, c[-1].positions)


def test_the_neighbour_sets_contain_the_true_states():
    """The lemma the compensated law's claim rests on, on the simulated link."""
    config = EnvConfig(n_agents=6, **{**STARMAC, "packet_loss": 0.4})
    core, history, views = _run(config, 60)
    for (positions, velocities), view in zip(history, views):
        centres, _, r_p, r_v = neighbour_sets(view.positions, view.velocities, view.ages, position_noise=0.1,
                                              velocity_noise=0.1, a_max=core.a_max[:, None, :])
        assert np.all(np.linalg.norm(centres - positions[:, None], axis=-1) <= r_p + 1e-12)
        assert np.all(np.linalg.norm(view.velocities - velocities[:, None], axis=-1) <= r_v + 1e-12)


def test_env_received_view_accessor():
    env = ca_env.parallel_env(n_agents=4, **STARMAC)
    env.reset(seed=0)
    view = env.received_view("quad_1")
    state = env.physical_state()
    assert view.positions.shape == (4, 2) and view.ages.shape == (4,)
    np.testing.assert_array_equal(view.positions[1], state.positions[1])
    assert view.position_noise == 0.1 and env.received_view().positions.shape == (4, 4, 2)
    with pytest.raises(ValueError, match="unknown agent"):
        env.received_view("quad_9")


# --- the speed limit ----------------------------------------------------------------------------


def test_speed_limited_by_hand():
    a = speed_limited(np.array([1.0, 0.0]), np.array([1.7, 0.0]), 1.2, 1.7, 0.5)
    np.testing.assert_allclose(a, [0.4, 0.0])  # (1.2 - 1) / 0.5
    untouched = np.array([0.3, -0.2])
    assert speed_limited(np.array([0.0, 1.0]), untouched, 5.0, 1.7, 0.1) is untouched
    assert speed_limited(np.ones(2), untouched, None, 1.7, 0.1) is untouched
    # above the limit (a start): the speed does not grow
    v = np.array([3.0, 0.0])
    out = speed_limited(v, np.array([0.0, 1.7]), 1.0, 1.7, 0.1)
    assert np.linalg.norm(v + 0.1 * out) <= 3.0 and np.linalg.norm(out) <= 1.7 + 1e-12


def test_no_vehicle_exceeds_v_max_and_the_robust_shield_stays_safe():
    for scenario in ("antipodal", "random"):
        config = EnvConfig(scenario=scenario, n_agents=8, v_max=1.0, max_steps=500)
        core = SwarmCore(config, 2)
        core.reset(seeds=[0, 1])
        shield = Shield.for_config("robust", config)
        assert shield.options["v_max"] == 1.0
        policy = make_policy("goal", config, seed=0)
        observations, violations, top = core.observe(), 0, 0.0
        for _ in range(config.max_steps):
            transition = shielded_step(core, policy.act_array(observations), shield)
            observations = transition.output.observations
            violations += int(transition.output.violating_pairs.sum())
            top = max(top, float(np.linalg.norm(core.velocities, axis=-1).max()))
            # what the shield certified is what flew: the limit left it unchanged (up to the a_max
            # projection's rounding, which the core applied before this issue too)
            np.testing.assert_allclose(transition.output.accelerations, transition.applied, rtol=0, atol=1e-12)
        assert violations == 0 and top <= 1.0 + 1e-9 and top > 0.99


# --- received views and compensation ------------------------------------------------------------


def test_the_view_law_on_perfect_views_is_the_robust_law():
    rng = np.random.default_rng(0)
    for _ in range(5):
        positions = rng.uniform(-6.0, 6.0, (2, 7, 2))
        velocities = rng.uniform(-2.0, 2.0, (2, 7, 2))
        nominal = rng.uniform(-2.0, 2.0, (2, 7, 2))
        a_max = np.full((2, 7), 1.7)
        base = robust_law(positions, velocities, nominal, d_min=2.0, a_max=a_max, dt=0.05)
        view = perfect_view(positions, velocities)
        compiled = robust_law(positions, velocities, nominal, d_min=2.0, a_max=a_max, dt=0.05, engine="compiled")
        for compensate in (True, False):
            out = robust_view_law(view.positions, view.velocities, view.ages, nominal, d_min=2.0, a_max=a_max, dt=0.05,
                                  compensate=compensate)
            np.testing.assert_array_equal(out.accelerations, base.accelerations)
            np.testing.assert_array_equal(out.active, base.active)
            np.testing.assert_array_equal(out.threats, base.threats)
            # the compiled engine on the views, against itself on the exact states
            out = robust_view_law(view.positions, view.velocities, view.ages, nominal, d_min=2.0, a_max=a_max, dt=0.05,
                                  compensate=compensate, engine="compiled")
            np.testing.assert_allclose(out.accelerations, compiled.accelerations, atol=1e-12)
            np.testing.assert_array_equal(out.active, compiled.active)
            np.testing.assert_array_equal(out.threats, compiled.threats)


def test_other_laws_run_on_views_row_by_row():
    config = EnvConfig(n_agents=5, **STARMAC)
    core = SwarmCore(config, 2)
    core.reset(seeds=[0, 1])
    view = core.received_view()
    nominal = np.ones((2, 5, 2))
    out = Shield.for_config("many-vehicle", config).filter_view(view, nominal, core.a_max)
    for b in range(2):
        for i in range(5):
            row = filter_accelerations(view.positions[b, i], view.velocities[b, i], nominal[b], d_min=2.0,
                                       a_max=core.a_max[b], dt=config.dt, law="many-vehicle")
            np.testing.assert_array_equal(out.accelerations[b, i], row.accelerations[i])


def test_compensated_claim_names_what_breaks_it():
    assert compensated_claim(EnvConfig(**STARMAC)) is None
    assert compensated_claim(EnvConfig()) is None
    assert "compensate" in compensated_claim(EnvConfig(**STARMAC), compensate=False)
    assert "non-cooperative" in compensated_claim(EnvConfig(non_cooperative=1))
    assert "noise" in compensated_claim(EnvConfig(**STARMAC), position_noise=0.05)
    assert "v_max" in compensated_claim(EnvConfig(v_max=2.0), v_max=3.0)


@pytest.mark.parametrize("scenario", ["antipodal", "random"])
def test_compensated_robust_is_safe_under_starmac_conditions_and_uncompensated_is_not(scenario):
    config = EnvConfig(scenario=scenario, n_agents=8, max_steps=500, **STARMAC)
    assert compensated_claim(config) is None
    policy = make_policy("goal", config, seed=0)

    def run(seeds, engine, **options):
        return rollout(config, policy, seeds, law="robust", shield_options={"engine": engine, **options}).metrics

    # Three seeds on the compiled engine; on the first, the numpy engine gives the same metrics, compensated or not.
    safe = run([0, 1, 2], "compiled")
    assert safe["certified_start"] and safe["violations"] == 0
    assert safe["min_separation"] >= config.d_min
    assert run([0, 1, 2], "compiled", compensate=False)["violations"] > 0
    for options in ({}, {"compensate": False}):
        assert run([0], "numpy", **options) == run([0], "compiled", **options)


def test_wrapper_hands_views_and_compensates_by_default():
    env = ShieldWrapper(ca_env.parallel_env(scenario="antipodal", n_agents=6, max_steps=200, **STARMAC))
    assert env.shield.compensate
    assert not ShieldWrapper(ca_env.parallel_env(**STARMAC), compensate=False).shield.compensate
    env.reset(seed=0)
    for _ in range(200):
        _, _, _, _, infos = env.step({a: np.array([1.0, 0.0]) for a in env.agents})
        assert all(info["cost"] == 0.0 for info in infos.values())


# --- non-cooperative vehicles -------------------------------------------------------------------


def test_non_cooperative_vehicles_fly_their_nominal():
    config = EnvConfig(scenario="antipodal", n_agents=6, max_steps=300, non_cooperative=1, start_check="off")
    core = SwarmCore(config)
    core.reset(seeds=[0])
    shield = Shield.for_config("robust", config)
    policy = make_policy("goal", config, seed=0)
    observations, engaged_others = core.observe(), 0
    for _ in range(config.max_steps):
        transition = shielded_step(core, policy.act_array(observations), shield)
        observations = transition.output.observations
        np.testing.assert_array_equal(transition.applied[:, 0], transition.proposed[:, 0])
        assert not transition.active[:, 0].any()
        engaged_others += int(transition.active[:, 1:].sum())
    assert engaged_others > 0
    assert compensated_claim(config) is not None


# --- ca-validate --conditions ---------------------------------------------------------------------


def test_validate_takes_conditions_by_preset_or_json():
    from train.validate import ValidateArgs, checked_conditions, settings, table_plan

    assert checked_conditions("starmac") == STARMAC and checked_conditions(None) == {}
    for bad in ("nope", '{"latency": -1}', '{"dt": 0.1}'):
        with pytest.raises(ValueError, match="--conditions"):
            ValidateArgs(out="/tmp/quadswarm-test-validate", conditions=bad).validate()
    s = {**settings(True, 0, 1), "conditions": checked_conditions("starmac"), "compensate": False}
    cells = table_plan(s)
    assert cells and all(c["conditions"] == STARMAC and c["compensate"] is False for c in cells)


# --- ca-envelope -------------------------------------------------------------------------------------


def test_envelope_quick_writes_the_grid_and_refuses_bad_values(tmp_path, capsys):
    import json

    from train import envelope

    assert envelope.main(["--preset", "quick", "--no-progress", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "envelope.json").read_text())
    assert len(data["grid"]) == 2 * 2 * 2 and len(data["loss"]) == 2 * 2
    assert all(c["violations"] == 0 for c in data["grid"] + data["loss"] if c["compensate"])
    assert data["provenance"]["command"] == f"ca-envelope --preset quick --no-progress --out {tmp_path}"
    assert data["provenance"]["commit"] and data["command"].startswith("ca-envelope --preset quick")  # the old key kept
    for name in ("latency_position.png", "packet_loss.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    (tmp_path / "packet_loss.png").unlink()
    assert envelope.main(["--replot", "--out", str(tmp_path)]) == 0  # redrawn from envelope.json
    assert (tmp_path / "packet_loss.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert envelope.main(["--replot", "--out", str(tmp_path / "none")]) == 2
    with pytest.raises(SystemExit) as exit_info:
        envelope.main(["--packet-losses", "1.5", "--out", str(tmp_path)])
    assert exit_info.value.code == 2 and "packet_loss" in capsys.readouterr().err


def test_envelope_runs_other_laws_on_each_vehicles_view():
    from train import envelope

    assert envelope.settings(["robust", "cbf"]) == [("robust", True), ("robust", False), ("cbf", False)]
    data = envelope.envelope("antipodal", 8, 3.0, [0], [0.1], [0.0, 0.1], [0.5], laws=["robust", "cbf"])
    assert data["laws"] == ["robust", "cbf"] and len(data["grid"]) == 2 * 3 and len(data["loss"]) == 3
    cbf = [c for c in data["grid"] + data["loss"] if c["law"] == "cbf"]
    assert len(cbf) == 2 + 1 and not any(c["compensate"] for c in cbf)
    # the cbf cells are the rollout of the cbf law under the same conditions (views), not robust's
    cell = cbf[-1]
    grid = envelope.envelope_grid("antipodal", 8, 3.0, [0], [0.1], [0.0, 0.1], [0.5], laws=["robust", "cbf"])
    assert [(c.tags["part"], c.law, c.compensate) for c in grid][-3:] == \
        [("loss", "robust", True), ("loss", "robust", False), ("loss", "cbf", False)]
    again = envelope.run_cell(grid[-1])
    assert again == cell and grid[-1].max_steps == 60 and grid[-1].conditions == cell["conditions"]
    assert again != envelope.run_cell(grid[-1].but(law="robust"))
    assert envelope.heat_maps(data)[:8] == b"\x89PNG\r\n\x1a\n"


def test_envelope_runs_the_separating_law_compensated_beside_robust_and_replots_old_files(tmp_path):
    import json

    from train import envelope

    assert envelope.settings(["robust", "robust-separating", "bvc"]) == [
        ("robust", True), ("robust", False), ("robust-separating", True), ("bvc", True)]
    assert envelope.setting_label("robust-separating", True) == "compensated"
    data = envelope.envelope("antipodal", 4, 2.0, [0], [0.1], [0.1], [0.5], laws=["robust-separating"])
    cells = data["grid"] + data["loss"]
    assert len(cells) == 2 and all(c["law"] == "robust-separating" and c["compensate"] for c in cells)
    assert all(c["violations"] == 0 and 0.0 <= c["timely_goals"] <= c["goals_reached"] for c in cells)
    # A file recorded before timely_goals (docs/envelope/antipodal32/envelope.json) still redraws, that column blank.
    old = json.loads((Path(__file__).parents[1] / "docs" / "envelope" / "antipodal32" / "envelope.json").read_text())
    assert "timely_goals" not in old["grid"][0]
    out = tmp_path / "old"
    out.mkdir()
    (out / "envelope.json").write_text(json.dumps(old))
    assert envelope.main(["--replot", "--out", str(out)]) == 0
    assert (out / "latency_position.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --- training and comparison under the conditions ------------------------------------------------


def test_ca_train_env_conditions_reach_every_training_config_and_bad_ones_exit_2(capsys):
    from train.train import TrainArgs, parse_args

    args = parse_args(["--conditions", "starmac", "--out", "runs/never-made"])
    assert all(config.broadcast_period == 0.1 and config.packet_loss == 0.1 and config.position_noise == 0.1
               for config in args.env_configs())
    custom = parse_args(["--conditions", '{"latency": 0.1, "non_cooperative": 1}', "--out", "runs/never-made"])
    assert {(c.latency, c.non_cooperative) for c in custom.env_configs()} == {(0.1, 1)}
    assert TrainArgs().env_configs() == TrainArgs(env_conditions=None).env_configs()  # default: no conditions
    assert not any(config.has_conditions for config in TrainArgs().env_configs())
    for bad, why in (("mars", "unknown conditions preset"), ('{"latency": -1}', "latency"),
                     ('{"dt": 0.1}', "unknown field"), ("{not json", "JSON")):
        with pytest.raises(SystemExit) as exit_info:
            parse_args(["--conditions", bad, "--out", "runs/never-made"])
        assert exit_info.value.code == 2
        err = capsys.readouterr().err
        assert "--conditions" in err and why in err, err


def test_a_vec_env_of_a_conditioned_training_gives_the_shield_received_views():
    """The SB3 path under the conditions: compensated robust shield, safe on its rows."""
    from ca_env.sb3 import SwarmVecEnv
    from shield import Shield
    from train.train import TrainArgs

    config = TrainArgs(env_conditions="starmac", n_agents=[4]).env_configs()[1]  # antipodal, N = 4
    env = SwarmVecEnv(config, 2, shield=Shield.for_config("robust", config), seed=3)
    env.reset()
    rng = np.random.default_rng(0)
    for _ in range(120):
        _, _, _, infos = env.step(rng.uniform(-1, 1, (env.num_envs, 2)).astype(np.float32))
        assert all(info["min_separation"] >= config.d_min for info in infos)


def test_ca_compare_env_conditions_reach_trainings_and_evaluations(tmp_path):
    from train import compare as compare_module

    args = compare_module.parse_args(["--out", str(tmp_path / "c"), "--conditions", "starmac"])
    trainings = compare_module.all_training_args(args, tmp_path / "c")
    assert trainings and all(t.env_conditions == "starmac" for t in trainings)
    assert compare_module.EVAL_SETS[0].config(4, args.env_fields()).latency == 0.05
    plain = compare_module.parse_args(["--out", str(tmp_path / "c")])
    assert plain.env_fields() == {} and all(t.env_conditions is None for t in compare_module.all_training_args(plain, tmp_path / "c"))


def test_observations_can_list_the_neighbours_as_received():
    """observe_received_view: the neighbour slots hold receiver i's last messages, by hand; off or with
    perfect information they are the exact states."""
    from ca_env.observation import SLOT_MASK, SLOT_POSITION, SLOT_VELOCITY, neighbor_slots

    starmac = dict(broadcast_period=0.1, latency=0.05, packet_loss=0.1, position_noise=0.1, velocity_noise=0.1)
    config = EnvConfig(scenario="random", n_agents=6, neighbors_observed=3, **starmac, observe_received_view=True)
    core = SwarmCore(config, batch_size=2)
    core.reset(seeds=[4, 5])
    rng = np.random.default_rng(0)
    for _ in range(7):  # long enough for stale, noisy messages
        core.step(rng.uniform(-1.7, 1.7, (2, 6, 2)))
    view = core.received_view()
    observation = core.observe()
    slots = neighbor_slots(observation, 0)
    for b in range(2):
        for i in range(6):
            offsets = view.positions[b, i] - core.positions[b, i]
            distance = np.linalg.norm(offsets, axis=-1)
            distance[i] = np.inf
            nearest = np.argsort(distance, kind="stable")[:3]
            np.testing.assert_allclose(slots[b, i, :, SLOT_POSITION], offsets[nearest] / config.position_scale, rtol=1e-6)
            np.testing.assert_allclose(slots[b, i, :, SLOT_VELOCITY],
                                       (view.velocities[b, i, nearest] - core.velocities[b, i]) / config.velocity_scale,
                                       rtol=1e-6, atol=1e-7)
            assert (slots[b, i, :, SLOT_MASK] == 1).all()
    exact = SwarmCore(config.replace(observe_received_view=False), batch_size=2)
    exact.reset(seeds=[4, 5])
    for _ in range(7):
        exact.step(np.zeros((2, 6, 2)))
    assert not np.array_equal(neighbor_slots(exact.observe(), 0)[..., SLOT_POSITION], slots[..., SLOT_POSITION])
    perfect = EnvConfig(scenario="random", n_agents=6, neighbors_observed=3)
    a, c = SwarmCore(perfect, batch_size=2), SwarmCore(perfect.replace(observe_received_view=True), batch_size=2)
    a.reset(seeds=[4, 5])
    c.reset(seeds=[4, 5])
    np.testing.assert_array_equal(a.observe(), c.observe())
    np.testing.assert_array_equal(core.observe(np.array([1]))[0], observation[1])


def test_a_start_faster_than_v_max_is_refused_at_reset():
    config = EnvConfig(scenario="crossing", v_max=1.0)  # crossing starts both vehicles at 3 m/s
    with pytest.raises(ValueError, match=r"quad_0 starts at 3 m/s, above v_max = 1.0"):
        SwarmCore(config).reset(seeds=[0])
    core = SwarmCore(config.replace(scenario_params={"speed_0": 1.0, "speed_1": 0.5}))
    core.reset(seeds=[0])
    assert np.linalg.norm(core.velocities, axis=-1).max() <= 1.0
    with pytest.raises(ValueError, match="above v_max"):
        core.reset(seeds=[0], options={"velocities": [[2.0, 0.0], [0.0, 0.0]]})


# --- mixed per-vehicle v_max (heterogeneous fleets) ----------------------------------------------


def test_per_vehicle_v_max_is_validated_and_round_trips():
    config = EnvConfig(n_agents=3, v_max=[1.0, 2, 3.5])
    assert config.v_max == (1.0, 2.0, 3.5) and type(config.v_max[1]) is float
    np.testing.assert_array_equal(config.v_max_array, [1.0, 2.0, 3.5])
    assert EnvConfig(**config.to_dict()) == config and config.to_dict()["v_max"] == [1.0, 2.0, 3.5]
    np.testing.assert_array_equal(EnvConfig(n_agents=3, v_max=2.0).v_max_array, [2.0, 2.0, 2.0])
    assert EnvConfig(n_agents=3).v_max_array is None
    for bad, message in (([1.0, 2.0], "2 values but n_agents is 3"), ([1.0, 0.0, 1.0], "v_max"),
                         ([1.0, float("inf"), 1.0], "v_max"), ([1.0, True, 1.0], "v_max"), ("1,2,3", "v_max")):
        with pytest.raises(ValueError, match=message):
            EnvConfig(n_agents=3, v_max=bad)
    from train import evaluate as ev

    assert ev.parse_args(["--n-agents", "3", "--v-max", "1,2,3"]).config.v_max == (1.0, 2.0, 3.0)


def test_each_vehicle_flies_under_its_own_limit_by_hand():
    # Two vehicles far apart at 0.9 m/s along x, both pushing +x at 1.7 m/s^2 for dt = 0.05 s:
    # unlimited, the end speed would be 0.985. Vehicle 0 (v_max 0.95) is held to it, applying
    # (0.95 - 0.9) / 0.05 = 1.0 m/s^2; vehicle 1 (v_max 2.0) keeps its 1.7.
    config = EnvConfig(scenario="random", n_agents=2, v_max=(0.95, 2.0), dt=0.05)
    core = SwarmCore(config)
    core.reset(seeds=[0], options={"positions": [[0.0, 0.0], [0.0, 50.0]], "velocities": [[0.9, 0.0], [0.9, 0.0]]})
    core.step(np.array([[[1.7, 0.0], [1.7, 0.0]]]))
    np.testing.assert_allclose(core.velocities[0], [[0.95, 0.0], [0.985, 0.0]], rtol=0, atol=1e-12)
    np.testing.assert_allclose(core.positions[0, :, 0], [0.9 * 0.05 + 0.5 * 1.0 * 0.05**2, 0.9 * 0.05 + 0.5 * 1.7 * 0.05**2],
                               rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match=r"quad_1 starts at 2.5 m/s, above v_max = 2.0"):
        core.reset(seeds=[0], options={"velocities": [[0.5, 0.0], [2.5, 0.0]]})


def test_set_blur_takes_each_senders_own_limit_by_hand():
    from shield.robust import set_blur

    # believed speed 1.0, r_p 0.1 m, r_v 0.5 m/s, a 2 m/s^2, dt 0.1 s. Top speed
    # min(1.0 + 0.5, max(1.0, v_max)): 1.2 under v_max 1.2, 1.5 under 3.0 (and with no limit).
    speed, r_p, r_v, a = np.ones(2), np.full(2, 0.1), np.full(2, 0.5), np.full(2, 2.0)
    blur, top = set_blur(speed, r_p, r_v, a, 0.1, np.array([1.2, 3.0]))
    np.testing.assert_allclose(top, [1.2, 1.5])
    np.testing.assert_allclose(blur, [0.1 + 0.5 * (0.1 + 1.2 / 2.0), 0.1 + 0.5 * (0.1 + 1.5 / 2.0)])
    np.testing.assert_allclose(set_blur(speed, r_p, r_v, a, 0.1, None)[0], blur[1])


def test_per_vehicle_v_max_in_the_law():
    rng = np.random.default_rng(3)
    for _ in range(6):
        positions = rng.uniform(-5.0, 5.0, (2, 6, 2))
        velocities = rng.uniform(-1.5, 1.5, (2, 6, 2))
        nominal = rng.uniform(-3.0, 3.0, (2, 6, 2))
        a_max = rng.uniform(1.0, 2.5, (2, 6))
        kwargs = dict(d_min=2.0, a_max=a_max, dt=0.05)
        # Equal per-vehicle limits are the scalar limit, bit for bit, on both paths.
        scalar = robust_law(positions, velocities, nominal, v_max=1.2, **kwargs)
        np.testing.assert_array_equal(robust_law(positions, velocities, nominal, v_max=[1.2] * 6, **kwargs).accelerations,
                                      scalar.accelerations)
        view = perfect_view(positions, velocities)
        view_kwargs = dict(position_noise=0.1, velocity_noise=0.1, **kwargs)
        ages = np.full(view.ages.shape, 0.1)
        np.testing.assert_array_equal(
            robust_view_law(view.positions, view.velocities, ages, nominal, v_max=(1.2,) * 6, **view_kwargs).accelerations,
            robust_view_law(view.positions, view.velocities, ages, nominal, v_max=1.2, **view_kwargs).accelerations)
        # On exact states only a vehicle's own limit enters its decision (module docstring,
        # "What each vehicle must know"): the others' limits do not change vehicle 0's output.
        limits = np.concatenate([[0.8], rng.uniform(0.5, 3.0, 5)])
        lifted = np.concatenate([[0.8], np.full(5, 50.0)])
        first = robust_law(positions, velocities, nominal, v_max=limits, **kwargs).accelerations[:, 0]
        np.testing.assert_array_equal(first, robust_law(positions, velocities, nominal, v_max=lifted, **kwargs).accelerations[:, 0])
    with pytest.raises(ValueError, match="v_max"):
        robust_law(positions, velocities, nominal, v_max=[1.0, 2.0], **kwargs)
    shield = Shield.for_config("robust", EnvConfig(n_agents=3, v_max=(1.0, 2.0, 3.0)))
    assert shield.options["v_max"] == (1.0, 2.0, 3.0)
    with pytest.raises(ValueError, match="v_max"):
        Shield("robust", 2.0, 0.05, {"v_max": [1.0, -2.0]})


def test_compensated_claim_compares_per_vehicle_limits():
    config = EnvConfig(n_agents=3, v_max=(1.0, 2.0, 3.0), **STARMAC)
    assert compensated_claim(config) is None
    assert compensated_claim(config, v_max=(1.0, 2.0, 3.0)) is None
    assert "v_max" in compensated_claim(config, v_max=(1.0, 2.0, 2.5))
    assert "v_max" in compensated_claim(config, v_max=2.0)
    assert compensated_claim(EnvConfig(n_agents=3, v_max=2.0), v_max=(2.0, 2.0, 2.0)) is None


@pytest.mark.parametrize("conditions", [{}, STARMAC], ids=["perfect", "starmac"])
def test_mixed_fleets_keep_their_own_limits_and_stay_safe(conditions):
    limits = (0.5, 1.0, 1.5, 2.5, 0.8, 1.2, 3.0, 0.6)
    a_max = (1.0, 1.7, 2.5, 1.7, 1.2, 3.0, 1.7, 2.0)
    for scenario in ("antipodal", "random"):
        config = EnvConfig(scenario=scenario, n_agents=8, v_max=limits, a_max=a_max, max_steps=400, **conditions)
        assert compensated_claim(config) is None
        core = SwarmCore(config, 3)
        core.reset(seeds=[0, 1, 2])
        shield = Shield.for_config("robust", config)
        policy = make_policy("goal", config, seed=0)
        observations, violations, closest, overrides = core.observe(), 0, np.inf, 0
        top = np.zeros(8)
        for _ in range(config.max_steps):
            transition = shielded_step(core, policy.act_array(observations), shield)
            observations = transition.output.observations
            violations += int(transition.output.violating_pairs.sum())
            closest = min(closest, float(transition.output.min_separation.min()))
            overrides += int(transition.active.sum())
            top = np.maximum(top, np.linalg.norm(core.velocities, axis=-1).max(axis=0))
        assert violations == 0 and closest >= config.d_min and overrides > 0
        assert np.all(top <= np.array(limits) * (1 + 1e-9)), (scenario, top)
        if not conditions:  # with perfect information the fast vehicles do use their higher limits
            assert top.max() > 1.0


def test_the_view_law_returns_each_vehicles_regions_as_it_believes_them():
    rng = np.random.default_rng(1)
    positions = rng.uniform(-4.0, 4.0, (2, 6, 2))
    velocities = rng.uniform(-1.5, 1.5, (2, 6, 2))
    nominal = rng.uniform(-2.0, 2.0, (2, 6, 2))
    a_max = np.full((2, 6), 1.7)
    # The regions are the stopping certificate's corridors (the timed certificate, the default, draws none).
    base = robust_law(positions, velocities, nominal, d_min=2.0, a_max=a_max, dt=0.05,
                      certificate="stopping").regions.capsules()
    view = perfect_view(positions, velocities)
    out = robust_view_law(view.positions, view.velocities, view.ages, nominal, d_min=2.0, a_max=a_max, dt=0.05,
                          certificate="stopping")
    capsules = out.regions.capsules()
    assert base.pairs.size and capsules.pairs.size
    for b in range(2):
        # on exact views: the same capsules (each listed once per view that holds it) and the same pairs, both ways
        key = lambda c, mine: np.unique(np.round(np.column_stack([c.start[mine], c.end[mine], c.radius[mine]]), 12), axis=0)  # noqa: E731
        np.testing.assert_array_equal(key(capsules, capsules.copy == b), key(base, base.copy == b))
        pairs = {tuple(p) for p in capsules.pairs[capsules.pair_copy == b]}
        expected = {tuple(p) for p in base.pairs[base.pair_copy == b]}
        assert pairs == expected | {(j, i) for i, j in expected}
        outlines, _ = out.regions.select(b)
        assert len(outlines) == np.count_nonzero(capsules.copy == b)
    # compensated, aged messages: a neighbour's capsule grows by its blur, the receiver's own does not
    ages = np.where(np.eye(6, dtype=bool), 0.0, 0.3)[None].repeat(2, axis=0)
    aged = robust_view_law(view.positions, view.velocities, ages, nominal, d_min=2.0, a_max=a_max, dt=0.05,
                           position_noise=0.1, velocity_noise=0.1, certificate="stopping").regions
    own = aged.capsules().radius[np.flatnonzero(aged.rows.threats) % 6 == (np.flatnonzero(aged.rows.threats) // 6) % 6]
    others = aged.capsules().radius[np.flatnonzero(aged.rows.threats) % 6 != (np.flatnonzero(aged.rows.threats) // 6) % 6]
    assert own.size and others.size and others.min() > 1.0 + 0.1 and own.max() < others.max()


def test_separating_from_rest_by_hand_and_safe_over_seeds():
    # Two vehicles at rest 2.1 m apart in their views (message age 0.1 s, errors 0.1 m and
    # 0.1 m/s: blur 0.175 m), each wanting to fly away from the other along x. Without the
    # rule every input fails the certificate and both stay braked. With it the nominal's
    # right-of-way aim (+x turned 90 degrees clockwise: -y for vehicle 0) fails the
    # separating test (u . (p_0 - q) = 0 < 0.175), and the closest candidate that passes is the
    # fan direction 67.5 degrees clockwise of +x at full authority: u . (p_0 - q) = 2.1 cos 67.5 deg = 0.80.
    positions = np.array([[[0.0, 0.0], [-2.1, 0.0]]])
    view = perfect_view(positions, np.zeros((1, 2, 2)))
    ages = np.array([[[0.0, 0.1], [0.1, 0.0]]])
    # The stopping certificate's hand computation (certificate="stopping"; the seeds below run both certificates).
    kwargs = dict(d_min=2.0, a_max=np.full((1, 2), 1.7), dt=0.05, position_noise=0.1, velocity_noise=0.1,
                  certificate="stopping")
    nominal = np.array([[[1.7, 0.0], [-1.7, 0.0]]])
    stuck = robust_view_law(view.positions, view.velocities, ages, nominal, **kwargs)
    np.testing.assert_array_equal(stuck.accelerations, 0.0)
    moving = robust_view_law(view.positions, view.velocities, ages, nominal, separate=True, **kwargs)
    turn = np.array([np.cos(3 * np.pi / 8), -np.sin(3 * np.pi / 8)]) * 1.7
    np.testing.assert_allclose(moving.accelerations[0], [turn, -turn], rtol=0, atol=1e-12)
    # Safety over seeds under STARMAC-like conditions, from certified starts, with Pursuers too.
    for certificate in ("stopping", "timed"):
        for scenario, nominal_name in (("antipodal", "goal"), ("random", "goal"), ("random", "pursuer")):
            config = EnvConfig(scenario=scenario, n_agents=8, max_steps=400, **STARMAC)
            out = rollout(config, make_policy(nominal_name, config, seed=0), [0, 1, 2], law="robust",
                          shield_options={"separate": True, "certificate": certificate})
            assert out.metrics["certified_start"] and out.metrics["violations"] == 0, (scenario, nominal_name)
            assert out.metrics["min_separation"] >= config.d_min


# --- N x N tables that cannot fit in memory are refused before they are allocated ----------------

def test_check_pair_memory_compares_the_estimate_with_the_machine(monkeypatch):
    from ca_env import config as config_module

    monkeypatch.setattr(config_module, "physical_memory", lambda: 1000)
    config_module.check_pair_memory(10, 100.0, "ten pairs", "fine")  # exactly the memory: accepted
    with pytest.raises(ValueError, match=r"^eleven pairs would take about 1,100 bytes at the peak of a step \(11 vehicle "
                                         r"pairs x 100 bytes\), more than this machine's 1,000 bytes of memory; do less$"):
        config_module.check_pair_memory(11, 100.0, "{count} pairs", "do less", count="eleven")
    monkeypatch.setattr(config_module, "physical_memory", lambda: None)  # unknown: nothing refused
    config_module.check_pair_memory(10**12, 1e6, "many", "-")
    monkeypatch.undo()
    assert config_module.physical_memory() > 2**30  # this machine reports its memory


def test_swarms_whose_n_by_n_tables_cannot_fit_are_refused_before_allocating(monkeypatch, capsys):
    from ca_env import config as config_module
    from shield import Shield
    from shield.many_vehicle import PAIR_BYTES, many_vehicle_law
    from shield.robust import VIEW_BYTES_PER_PAIR, robust_view_law
    from ca_env.comms import LINK_BYTES_PER_PAIR
    from train import evaluate

    memory = 3 * 100 * 100 * LINK_BYTES_PER_PAIR  # three copies of 100 vehicles' link tables fit, four do not
    monkeypatch.setattr(config_module, "physical_memory", lambda: memory)
    starmac = EnvConfig(scenario="random", n_agents=100, broadcast_period=0.1, latency=0.05)
    SwarmCore(starmac, batch_size=3)
    with pytest.raises(ValueError, match=r"N x N tables of the communication and sensing conditions .* for 4 copies "
                                         r"of N = 100 vehicles would take about"):
        SwarmCore(starmac, batch_size=4)
    SwarmCore(starmac.replace(broadcast_period=0.0, latency=0.0), batch_size=4)  # no conditions: no N x N table
    # The robust law's received views and the many-vehicle law's pair arrays take more per pair.
    assert VIEW_BYTES_PER_PAIR > LINK_BYTES_PER_PAIR and PAIR_BYTES > LINK_BYTES_PER_PAIR
    core = SwarmCore(starmac, batch_size=1)
    core.reset(seeds=[0])
    view = core.received_view()
    shield = Shield.for_config("robust", starmac)
    monkeypatch.setattr(config_module, "physical_memory", lambda: 100 * 100 * VIEW_BYTES_PER_PAIR)
    shield.filter_view(view, np.zeros((1, 100, 2)), core.a_max)  # 100 x 100 x 390 bytes fit
    monkeypatch.setattr(config_module, "physical_memory", lambda: 100 * 100 * VIEW_BYTES_PER_PAIR - 1)
    for call in (lambda: shield.filter_view(view, np.zeros((1, 100, 2)), core.a_max),
                 lambda: robust_view_law(view.positions, view.velocities, view.ages, np.zeros((1, 100, 2)), d_min=2.0,
                                         a_max=core.a_max, dt=0.05)):
        with pytest.raises(ValueError, match=r"robust law's N x N received views .* for 1 copy of N = 100 vehicles"):
            call()
    positions = core.positions[0]
    monkeypatch.setattr(config_module, "physical_memory", lambda: 100 * 100 * PAIR_BYTES - 1)
    with pytest.raises(ValueError, match=r"many-vehicle law's N x N pair arrays for 1 swarm of N = 100 vehicles"):
        many_vehicle_law(positions, np.zeros_like(positions), np.zeros_like(positions), d_min=2.0, a_max=1.7, dt=0.05)
    # ca-eval: exit 2 and one line naming the flag, before any episode runs.
    monkeypatch.setattr(config_module, "physical_memory", lambda: memory)
    argv = ["--scenario", "random", "--n-agents", "100", "--broadcast-period", "0.1", "--max-steps", "5", "--no-progress"]
    with pytest.raises(SystemExit) as error:
        evaluate.main(argv + ["--episodes", "4", "--shield", "none"])
    assert error.value.code == 2
    message = capsys.readouterr().err.strip().splitlines()[-1]
    assert message.startswith("ca-eval: error: argument --n-agents: the N x N tables") and "4 episodes, --episodes" in message
    with pytest.raises(SystemExit) as error:
        evaluate.main(argv + ["--episodes", "1", "--shield", "robust"])
    assert error.value.code == 2 and "robust law's N x N received views" in capsys.readouterr().err


def test_ca_eval_reports_whether_the_claim_holds_under_the_link(capsys):
    # The "safety claim" line is shield.robust.compensated_claim under the link and the law's options, not only the
    # certified start: a link with latency, loss and noise holds it, as does a coasting
    # non-cooperative vehicle on exact states; a non-cooperative vehicle on received views, or one
    # that does not coast, does not.
    from train.evaluate import main

    def claim(*extra):
        assert main(["--scenario", "antipodal", "--n-agents", "4", "--max-steps", "5", "--shield", "robust",
                     "--no-progress", *extra]) == 0
        lines = [line for line in capsys.readouterr().out.splitlines() if "safety claim" in line]
        assert len(lines) == 1
        return lines[0]

    assert "holds" in claim("--latency", "0.05", "--packet-loss", "0.1", "--position-noise", "0.1")
    assert "holds" in claim("--non-cooperative", "1", "--policy", "zero")
    assert "constant velocity" in claim("--non-cooperative", "1", "--policy", "goal")
    assert "exact states" in claim("--non-cooperative", "1", "--policy", "zero", "--latency", "0.05")
    assert "constant velocity" in claim("--shield-option", "non_cooperative=[true, false, false, false]")