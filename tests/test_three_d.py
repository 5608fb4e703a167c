"""Vehicles in three dimensions (issue 26): EnvConfig.dim, the generic core, the adapters, the 3-D scenes."""

import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import ca_env
from ca_env import SCENARIOS, EnvConfig, SwarmCore
from ca_env.comms import uniform_ball
from ca_env.dynamics import pairwise_distances, speed_limited
from ca_env.neighbors import closest_pair, distances_between, swarm_separation
from ca_env.observation import layout, observation_size

SMALL_N = {"crossing": 2, "random": 5, "antipodal": 6, "rings": 6, "converging_ring": 6, "line": 4}


def config3(**fields) -> EnvConfig:
    return EnvConfig(**{"scenario": "random", "n_agents": 5, "max_steps": 60, "dim": 3, **fields})


# --- EnvConfig -----------------------------------------------------------------------------------


def test_dim_defaults_to_the_plane_and_accepts_three():
    assert EnvConfig().dim == 2 and EnvConfig().v_max_z is None
    config = config3()
    assert config.dim == 3 and config.observation_size == observation_size(config.neighbors_observed, 0, 3)
    assert config.observation_size == 6 + 7 * config.neighbors_observed
    assert EnvConfig(**config.to_dict()) == config


@pytest.mark.parametrize("bad", [1, 4, 0, 2.0, True, "3", None])
def test_dim_refuses_anything_but_two_or_three(bad):
    with pytest.raises(ValueError, match="EnvConfig.dim"):
        EnvConfig(dim=bad)


def test_v_max_z_needs_space_and_a_positive_speed():
    with pytest.raises(ValueError, match="v_max_z.*dim = 3"):
        EnvConfig(v_max_z=1.0)
    for bad in (0.0, -1.0, float("nan"), "1", True):
        with pytest.raises(ValueError, match="v_max_z"):
            config3(v_max_z=bad)
    assert config3(v_max_z=2).v_max_z == 2.0


def test_search_task_is_planar():
    with pytest.raises(ValueError, match="task 'search' is planar"):
        config3(task="search")


def test_dim_flag_of_ca_eval():
    from train import evaluate

    assert evaluate.parse_args(["--dim", "3", "--shield", "none"]).config.dim == 3
    with pytest.raises(SystemExit) as exit_info:
        evaluate.parse_args(["--dim", "4"])
    assert exit_info.value.code == 2


# --- the physics in D dimensions -------------------------------------------------------------------


def test_distances_in_space_match_numpy():
    rng = np.random.default_rng(0)
    positions = rng.normal(size=(2, 7, 3)) * 10
    expected = np.linalg.norm(positions[:, None, :, :] - positions[:, :, None, :], axis=-1)
    got = pairwise_distances(positions)
    off = ~np.eye(7, dtype=bool)
    np.testing.assert_allclose(got[:, off], expected[:, off], rtol=1e-15)
    assert np.isinf(got[:, ~off]).all()
    rows, columns = np.array([0, 3]), np.array([5, 1])
    np.testing.assert_array_equal(distances_between(positions[0], rows, columns), got[0, rows, columns])
    gap, i, j = closest_pair(positions[0])
    assert gap == got[0].min() and got[0, i, j] == gap


def test_sparse_path_matches_dense_in_space():
    positions = np.random.default_rng(1).uniform(-20, 20, size=(1, 40, 3))
    table = swarm_separation(positions, 3, 2.0)
    dense = pairwise_distances(positions)
    np.testing.assert_array_equal(table["min_separation"], dense.min(axis=-1))
    np.testing.assert_array_equal(table["neighbors"][0], np.argsort(dense[0], axis=-1, kind="stable")[:, :3])


def test_acceleration_bound_is_the_ball():
    core = SwarmCore(config3(a_max=1.5))
    core.reset(seeds=[0])
    output = core.step(np.full((1, 5, 3), 10.0))
    np.testing.assert_allclose(np.linalg.norm(output.accelerations, axis=-1), 1.5)
    np.testing.assert_allclose(output.accelerations[..., 0], output.accelerations[..., 2])


def test_vertical_speed_limit_is_separate():
    velocities = np.zeros((1, 3))
    applied = np.array([[1.0, 0.0, 1.0]])
    for _ in range(40):
        applied_now = speed_limited(velocities, applied, 2.0, 1.5, 0.1, v_max_z=0.5)
        velocities = velocities + applied_now * 0.1
        assert abs(velocities[0, 2]) <= 0.5 * (1 + 1e-9) and np.linalg.norm(velocities[0, :2]) <= 2.0 * (1 + 1e-9)
        assert np.linalg.norm(applied_now) <= 1.5 * (1 + 1e-12)
    assert velocities[0, 2] == pytest.approx(0.5) and velocities[0, 0] == pytest.approx(2.0)
    # Within the set the input is returned as is; the limit is idempotent.
    once = speed_limited(velocities, applied, 2.0, 1.5, 0.1, v_max_z=0.5)
    np.testing.assert_array_equal(speed_limited(velocities, once, 2.0, 1.5, 0.1, v_max_z=0.5), once)
    inside = np.array([[0.1, 0.0, 0.0]])
    assert speed_limited(np.zeros((1, 3)), inside, 2.0, 1.5, 0.1, v_max_z=0.5) is inside


def test_start_above_the_vertical_limit_is_refused():
    core = SwarmCore(config3(v_max_z=0.5))
    with pytest.raises(ValueError, match="vertical speed.*v_max_z"):
        core.reset(seeds=[0], options={"velocities": np.tile([0.0, 0.0, 1.0], (5, 1))})


def test_link_errors_are_uniform_in_the_ball():
    rng = np.random.default_rng(3)
    points = uniform_ball(rng, 2.0, (20000,), 3)
    radii = np.linalg.norm(points, axis=-1)
    assert points.shape == (20000, 3) and radii.max() <= 2.0
    # Uniform in volume: P(r <= R/2) = 1/8; every octant equally likely.
    assert abs((radii <= 1.0).mean() - 0.125) < 0.01
    assert abs((points > 0).all(axis=-1).mean() - 0.125) < 0.01
    np.testing.assert_array_equal(uniform_ball(np.random.default_rng(4), 1.0, (5,), 2),
                                  ca_env.comms.uniform_disk(np.random.default_rng(4), 1.0, (5,)))


def test_observation_layout_in_space():
    core = SwarmCore(config3(neighbors_observed=2, position_scale=1.0, velocity_scale=1.0))
    positions = np.array([[0, 0, 0], [0, 0, 5], [10, 0, 0], [30, 0, 0], [60, 0, 0.0]])
    velocities = np.array([[0, 0, 1], [0, 0, -1], [0, 0, 0], [0, 0, 0], [0, 0, 0.0]])
    goals = positions + [0, 0, 20.0]
    core.reset(seeds=[0], options={"positions": positions, "velocities": velocities, "goals": goals})
    shape = layout(3)
    observation = core.observe()[0, 0]
    assert observation.shape == (6 + 7 * 2,)
    np.testing.assert_array_equal(observation[shape.goal_offset], [0, 0, 20])
    np.testing.assert_array_equal(observation[shape.own_velocity], [0, 0, 1])
    slot = observation[shape.own_size: shape.own_size + shape.slot_size]
    np.testing.assert_array_equal(slot[shape.slot_position], [0, 0, 5])
    np.testing.assert_array_equal(slot[shape.slot_velocity], [0, 0, -2])
    assert slot[shape.slot_mask] == 1.0


def test_reset_options_take_the_dimension():
    core = SwarmCore(config3())
    with pytest.raises(ValueError, match=r"expected a numeric array of shape \(5, 3\)|shape \(5, 2\), expected \(5, 3\)"):
        core.reset(options={"positions": np.zeros((5, 2))})


# --- the adapters ---------------------------------------------------------------------------------


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_parallel_api_in_space(scenario):
    env = ca_env.parallel_env(scenario=scenario, n_agents=SMALL_N[scenario], max_steps=60, dim=3)
    assert env.action_space("quad_0").shape == (3,)
    env.reset(seed=0)
    assert env.state().shape == (9 * SMALL_N[scenario],)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(env, num_cycles=80)


def test_parallel_api_in_space_under_link_conditions():
    env = ca_env.parallel_env(config3(position_noise=0.2, velocity_noise=0.1, latency=0.1, packet_loss=0.1,
                                      view_filter=True, message_intent=True, observe_received_view=True))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(env, num_cycles=40)


def test_full_episode_determinism_in_space():
    """Same seed, same seeded actions: identical observations, rewards and infos at every step, in 3-D."""
    from test_env import _assert_same

    config = config3(n_agents=6, max_steps=400, position_noise=0.1)
    env_a, env_b = ca_env.parallel_env(config), ca_env.parallel_env(config)
    for name, a, b in zip(("observations", "infos"), env_a.reset(seed=123), env_b.reset(seed=123)):
        _assert_same(a, b, f"reset {name}")
    rng_a, rng_b = np.random.default_rng(7), np.random.default_rng(7)
    for step in range(200):
        actions_a = {agent: rng_a.uniform(-1, 1, 3).astype(np.float32) for agent in env_a.agents}
        actions_b = {agent: rng_b.uniform(-1, 1, 3).astype(np.float32) for agent in env_b.agents}
        out_a, out_b = env_a.step(actions_a), env_b.step(actions_b)
        for name, a, b in zip(("observations", "rewards", "terminations", "truncations", "infos"), out_a, out_b):
            _assert_same(a, b, f"step {step} {name}")
    assert env_a.agents and np.ptp(env_a.core.positions[0, :, 2]) > 0


def test_action_of_the_plane_is_refused_in_space():
    env = ca_env.parallel_env(config3())
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"expected \(3,\)"):
        env.step({"quad_0": np.zeros(2)})


def test_sb3_vec_env_in_space():
    from ca_env.sb3 import SwarmVecEnv

    env = SwarmVecEnv(config3(), n_envs=2)
    observations = env.reset()
    assert observations.shape == (10, 6 + 7 * 4) and env.action_space.shape == (3,)
    env.step_async(np.zeros((10, 3)))
    observations, rewards, dones, infos = env.step_wait()
    assert observations.shape == (10, 34) and infos[0]["acceleration"].shape == (3,)
    with pytest.raises(ValueError, match=r"expected \(10, 3\)"):
        env.step_async(np.zeros((10, 2)))


def test_torchrl_check_env_specs_in_space():
    torchrl_env = pytest.importorskip("ca_env.torchrl")
    from torchrl.envs.utils import check_env_specs

    env = torchrl_env.SwarmTorchRLEnv(config3(n_agents=4, max_steps=6, dt=0.1), batch_size=[3])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # TorchRL's own deprecation notices
        check_env_specs(env, seed=0)
    assert env.full_action_spec["agents", "action"].shape == (3, 4, 3)
    assert env.observation_spec["state"].shape == (3, 9 * 4)
    assert env.observation_spec["agents", "info", "acceleration"].shape == (3, 4, 3)


def test_rllib_env_in_space():
    pytest.importorskip("ray")
    from train.rllib import make_env

    env = make_env({"configs": [config3()], "shield": "none", "shield_options": {}, "intervention_penalty": 0.0,
                    "seed": 0})
    observations, infos = env.reset(seed=0)
    assert observations["quad_0"].shape == (34,) and env.action_space.shape == (3,)
    observations, rewards, terminated, truncated, infos = env.step({a: np.ones(3) for a in env.agents})
    assert infos["quad_0"]["acceleration"].shape == (3,) and infos["quad_0"]["acceleration"][2] != 0


# --- the 3-D scenes ---------------------------------------------------------------------------------


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_every_scene_builds_in_space(scenario):
    n = SCENARIOS[scenario].default_n_agents
    state = SCENARIOS[scenario](n, np.random.default_rng(0), 2.0, dim=3)
    assert state.positions.shape == state.velocities.shape == state.goals.shape == (n, 3)
    assert closest_pair(state.positions)[0] >= 2.0


@pytest.mark.parametrize("n", [8, 32, 128])
def test_antipodal_on_a_sphere(n):
    state = SCENARIOS["antipodal"](n, np.random.default_rng(0), 2.0, dim=3)
    radii = np.linalg.norm(state.positions, axis=-1)
    np.testing.assert_allclose(radii, radii[0])
    np.testing.assert_allclose(state.goals, -state.positions)
    assert np.ptp(state.positions[:, 2]) > radii[0]  # spread over the sphere, not a circle
    assert closest_pair(state.positions)[0] >= 3.0 * 2.0 * 0.8  # near-uniform: close to the asked spacing


def test_random_in_a_box_with_a_ground_plane():
    state = SCENARIOS["random"](200, np.random.default_rng(0), 2.0, dim=3, ground=True)
    assert state.positions[:, 2].min() >= 0 and state.goals[:, 2].min() >= 0
    free = SCENARIOS["random"](200, np.random.default_rng(0), 2.0, dim=3)
    assert free.positions[:, 2].min() < 0
    flat = SCENARIOS["random"](50, np.random.default_rng(0), 2.0, dim=3, height=4.0)
    assert np.ptp(flat.positions[:, 2]) <= 4.0


def test_crossing_at_altitudes_meets_at_the_crossing():
    state = SCENARIOS["crossing"](2, np.random.default_rng(0), 2.0, dim=3, climb_deg=30.0, altitude=0.0)
    # Both at the crossing point at the same time: p + v t.
    t = 20.0 / 3.0
    np.testing.assert_allclose(state.positions + state.velocities * t, 0.0, atol=1e-12)
    assert state.velocities[1, 2] > 0 and state.velocities[0, 2] == 0


def test_rings_stacked_in_altitude():
    state = SCENARIOS["rings"](48, np.random.default_rng(0), 2.0, dim=3, layer_gap=8.0)
    assert sorted(set(np.round(state.positions[:, 2], 9))) == [-8.0, 0.0, 8.0]
    np.testing.assert_allclose(state.positions + state.velocities * 10.0, 0.0, atol=1e-12)


def test_three_d_parameters_are_refused_in_the_plane():
    with pytest.raises(ValueError, match="only with dim = 3"):
        EnvConfig(scenario="rings", scenario_params={"layer_gap": 5.0})
    assert config3(scenario="rings", n_agents=48, scenario_params={"layer_gap": 5.0}).dim == 3


def test_dim_two_scenes_are_unchanged():
    """The planar builders draw what they drew before dim existed (the golden digests check whole episodes)."""
    for name in SCENARIOS:
        n = SMALL_N[name]
        a = SCENARIOS[name](n, np.random.default_rng(5), 2.0)
        b = SCENARIOS[name](n, np.random.default_rng(5), 2.0, dim=2)
        np.testing.assert_array_equal(a.positions, b.positions)
        assert a.positions.shape == (n, 2)


# --- the laws in 3-D ---------------------------------------------------------------------------------


def _fly(law, config, steps, seed=0, **options):
    """Fly ``config`` under ``law`` with the goal seeker; ``(violations, min separation, goals reached)`` from the
    actual positions (the core's separation metric)."""
    from agents import GoalSeeker
    from shield.filter import Shield

    core = SwarmCore(config)
    core.reset(seeds=[seed])
    shield = Shield.for_config(law, config, **options)
    policy = GoalSeeker.for_config(config)
    violations, closest = 0, np.inf
    for _ in range(steps):
        nominal = core.commanded_accelerations(policy.act_array(core.observe()))
        result = shield(core.positions, core.velocities, nominal, core.a_max)
        assert np.all(np.linalg.norm(result.accelerations, axis=-1) <= core.a_max * (1 + 1e-9))
        output = core.step(result.accelerations)
        violations += int(output.violating_pairs.sum())
        closest = min(closest, float(output.min_separation.min()))
    return violations, closest, float(core.reached.mean())


@pytest.mark.parametrize("law", ["two-vehicle", "many-vehicle", "orca"])
def test_planar_laws_refuse_space_in_one_line(law):
    from shield.filter import Shield, filter_accelerations

    with pytest.raises(ValueError, match=rf"law '{law}' is planar \(dim 2\), got dim = 3"):
        Shield.for_config(law, config3(n_agents=2, scenario="crossing"))
    with pytest.raises(ValueError, match=rf"law '{law}' is planar \(dim 2\), got dim = 3"):
        filter_accelerations(np.array([[0.0, 0, 0], [50, 0, 0]]), np.zeros((2, 3)), np.zeros((2, 3)), d_min=2.0,
                             a_max=1.7, dt=0.05, law=law)


def test_ca_eval_refuses_a_planar_law_in_space_with_exit_2(capsys):
    from train import evaluate

    with pytest.raises(SystemExit) as exit_info:
        evaluate.parse_args(["--dim", "3", "--shield", "many-vehicle"])
    assert exit_info.value.code == 2
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert "law 'many-vehicle' is planar (dim 2)" in error and "Traceback" not in capsys.readouterr().err


def test_law_dims_are_declared():
    from shield.registry import LAW_DIMS, LawSpec

    assert LAW_DIMS["cbf"] == LAW_DIMS["bvc"] == LAW_DIMS["none"] == LAW_DIMS["robust"] == (2, 3)
    assert LAW_DIMS["orca"] == LAW_DIMS["two-vehicle"] == LAW_DIMS["many-vehicle"] == (2,)
    for bad in ((), (4,), [2, 3], (2.0,), "3"):
        with pytest.raises(ValueError, match="LawSpec.dims"):
            LawSpec("shield.filter:passthrough", dims=bad)


def test_user_law_is_planar_unless_it_says_so():
    from shield.filter import filter_accelerations
    from shield.registry import LawSpec, register_law, unregister_law

    register_law("test-3d-planar", LawSpec("shield.filter:passthrough"))
    register_law("test-3d-space", LawSpec("shield.filter:passthrough", dims=(2, 3)))
    try:
        state = (np.array([[0.0, 0, 0], [50, 0, 0]]), np.zeros((2, 3)), np.ones((2, 3)))
        with pytest.raises(ValueError, match="planar"):
            filter_accelerations(*state, d_min=2.0, a_max=1.7, dt=0.05, law="test-3d-planar")
        result = filter_accelerations(*state, d_min=2.0, a_max=1.7, dt=0.05, law="test-3d-space")
        np.testing.assert_allclose(np.linalg.norm(result.accelerations, axis=-1), 1.7)
    finally:
        unregister_law("test-3d-planar")
        unregister_law("test-3d-space")


def test_qp_3d_is_exact_against_sampling():
    from shield.cbf import solve_qp_3d

    rng = np.random.default_rng(0)
    samples = rng.normal(size=(100000, 3))
    samples *= (np.cbrt(rng.random(100000)) / np.linalg.norm(samples, axis=1))[:, None]
    for _ in range(60):
        m = int(rng.integers(1, 6))
        G, h, x0 = rng.normal(size=(1, m, 3)), rng.normal(size=(1, m)) + 0.3, rng.normal(size=(1, 3)) * 2
        for radius in (np.array([1.5]), None):
            x, found = solve_qp_3d(G, h, x0, radius)
            points = samples * 1.5 if radius is not None else samples * 6.0
            feasible = np.all(points @ G[0].T <= h[0], axis=1)
            if not found[0]:
                assert not feasible.any()
                continue
            assert np.all(G[0] @ x[0] <= h[0] + 1e-8)
            assert radius is None or np.linalg.norm(x[0]) <= 1.5 * (1 + 1e-8)
            best = np.sum((x[0] - x0[0]) ** 2)
            if feasible.any():
                assert best <= np.sum((points[feasible] - x0[0]) ** 2, axis=1).min() + 1e-9


def test_bvc_in_space_keeps_separation_on_the_sphere():
    violations, closest, reached = _fly("bvc", config3(scenario="antipodal", n_agents=8, dt=0.1), 300)
    assert violations == 0 and closest >= 2.0 and reached == 1.0


def test_cbf_in_space_runs_and_stays_within_the_ball():
    violations, closest, _ = _fly("cbf", config3(scenario="random", n_agents=6, dt=0.1), 100)
    assert np.isfinite(closest)
    with pytest.raises(ValueError, match="solver 'osqp' is planar"):
        from shield.filter import Shield

        Shield.for_config("cbf", config3(), solver="osqp")


def test_bvc_view_law_in_space_under_link_conditions():
    from shield.filter import Shield

    config = config3(n_agents=4, position_noise=0.1, latency=0.05)
    core = SwarmCore(config)
    core.reset(seeds=[0])
    shield = Shield.for_config("bvc", config)
    result = shield.filter_view(core.received_view(), np.ones((1, 4, 3)), core.a_max)
    assert result.accelerations.shape == (1, 4, 3)
    assert np.all(np.linalg.norm(result.accelerations, axis=-1) <= 1.7 * (1 + 1e-9))


# --- separation as an ellipsoid -----------------------------------------------------------------------


def test_ellipsoid_counts_violations_from_actual_positions():
    config = config3(n_agents=2, d_min_z=4.0, max_steps=5, terminate_on_all_goals=False)
    core = SwarmCore(config)
    # 3 m apart vertically: outside the ball of 2 m, inside the 4 m tall ellipsoid.
    with pytest.raises(ValueError, match="ellipsoid"):
        core.reset(options={"positions": np.array([[0.0, 0, 0], [0, 0, 3]])})
    core.reset(options={"positions": np.array([[0.0, 0, 0], [0, 0, 5]]), "velocities": np.array([[0, 0, 0], [0, 0, -1.0]]),
                        "goals": np.zeros((2, 3))})
    np.testing.assert_allclose(core.min_separation, 2.5)  # 5 m * d_min / d_min_z
    counts = [int(core.step(np.zeros((1, 2, 3))).violating_pairs[0]) for _ in range(45)]
    # Vertical gap 5 - 0.05 t m: inside the ellipsoid (< 4 m) from step 21 on, while the ball's 2 m is far off.
    assert counts[:20] == [0] * 20 and all(c == 1 for c in counts[21:]) and core.positions[0, 1, 2] > 2.5
    # Horizontal separation is the plain distance.
    core.reset(options={"positions": np.array([[0.0, 0, 0], [2.5, 0, 0]])})
    np.testing.assert_allclose(core.min_separation, 2.5)


def test_ellipsoid_needs_space():
    with pytest.raises(ValueError, match="d_min_z.*dim = 3"):
        EnvConfig(d_min_z=3.0)
    assert config3(d_min_z=3.0).separation_radius == 3.0 and config3(d_min_z=1.0).separation_radius == 2.0


def test_laws_honour_the_ellipsoid_through_its_ball():
    from shield.filter import Shield

    config = config3(scenario="antipodal", n_agents=8, dt=0.1, d_min_z=3.0)
    assert Shield.for_config("bvc", config).d_min == 3.0
    violations, closest, _ = _fly("bvc", config, 300)
    assert violations == 0 and closest >= 2.0


# --- pictures ------------------------------------------------------------------------------------------


def test_gif_in_space_has_top_and_side_views(tmp_path):
    from ca_env.episode import EpisodeRunner
    from ca_env.rendering import Renderer, save_episode_gif

    config = config3(n_agents=4, max_steps=10, d_min_z=3.0)
    core = SwarmCore(config)
    runner = EpisodeRunner(core, record=True)
    runner.reset(seeds=[0])
    for _ in range(10):
        runner.step(np.ones((1, 4, 3)))
    out = save_episode_gif(runner.record(), config, tmp_path / "space.gif", frame_every=3)
    assert out["frames"] >= 2 and (tmp_path / "space.gif").stat().st_size > 0
    renderer = Renderer(config, size_px=96)
    frame = renderer.draw(core.physical_state(0))
    assert frame.shape == (96, 192, 3)
    # The two halves differ: the top view shows y, the side view z.
    assert not np.array_equal(frame[:, :96], frame[:, 96:])
    with pytest.raises(ValueError, match=r"expected \(4, 3\)"):
        renderer.draw(SwarmCore(config3(n_agents=4, dim=2)).physical_state(0))
    renderer.close()
    with pytest.raises(ValueError, match="human"):
        config3(render_mode="human")


def test_swarm_still_in_space_has_top_and_side_views(tmp_path):
    from matplotlib.image import imread

    from ca_env.rendering import save_swarm_still

    state = SCENARIOS["random"](300, np.random.default_rng(0), 2.0, dim=3)
    active = np.zeros(300, dtype=bool)
    active[:5] = True
    path = save_swarm_still(state.positions, state.velocities + 0.5, active, 2.0, tmp_path / "still.png", title="x")
    planar = save_swarm_still(state.positions[:, :2], state.velocities[:, :2] + 0.5, active, 2.0,
                              tmp_path / "plane.png", title="x")
    space, plane = imread(path), imread(planar)
    # Two rows (density, inset) of two views against the planar still's one row.
    assert space.shape[0] > 1.8 * plane.shape[0]
    # The side view shows z: moving the vehicles in altitude only changes the picture (a top view would not).
    lifted = state.positions.copy()
    lifted[:, 2] = -lifted[:, 2]
    other = save_swarm_still(lifted, state.velocities + 0.5, active, 2.0, tmp_path / "lifted.png", title="x")
    assert imread(other).shape == space.shape and not np.array_equal(imread(other), space)
    tall = save_swarm_still(state.positions, state.velocities + 0.5, active, 2.0, tmp_path / "tall.png", title="x",
                            d_min_z=3.0)
    assert not np.array_equal(imread(tall), space)
    with pytest.raises(ValueError, match="d_min_z"):
        save_swarm_still(state.positions[:, :2], state.velocities[:, :2], active, 2.0, tmp_path / "b.png", d_min_z=3.0)
    with pytest.raises(ValueError, match="finite"):
        save_swarm_still(np.full((300, 3), np.nan), state.velocities, active, 2.0, tmp_path / "n.png")
    with pytest.raises(ValueError, match=r"\(N, 2\) or \(N, 3\)"):
        save_swarm_still(np.zeros((3, 4)), np.zeros((3, 4)), np.zeros(3, dtype=bool), 2.0, tmp_path / "bad.png")


def test_bvc_keeps_the_ground_plane():
    from shield.filter import Shield

    config = config3(scenario="random", n_agents=3, dt=0.05, scenario_params={"ground": True}, max_steps=400)
    shield = Shield.for_config("bvc", config)
    assert shield.options["ground"] == 0.0
    core = SwarmCore(config)
    core.reset(seeds=[0], options={"velocities": np.tile([0.0, 0.0, -2.0], (3, 1))})
    lowest = np.inf
    for _ in range(200):  # every vehicle dives at full authority
        result = shield(core.positions, core.velocities, np.tile([0.0, 0.0, -1.7], (1, 3, 1)), core.a_max)
        core.step(result.accelerations)
        lowest = min(lowest, float(core.positions[..., 2].min()))
    assert lowest >= 0.0 and np.abs(core.velocities[..., 2]).max() < 0.1
    unshielded = SwarmCore(config)
    unshielded.reset(seeds=[0], options={"velocities": np.tile([0.0, 0.0, -2.0], (3, 1))})
    unshielded.step(np.zeros((1, 3, 3)))
    for _ in range(40):
        unshielded.step(np.tile([0.0, 0.0, -1.7], (1, 3, 1)))
    assert unshielded.positions[..., 2].min() < 0.0  # the dive reaches the ground without the plane
    with pytest.raises(ValueError, match="ground.*dim = 3"):
        Shield("bvc", 2.0, 0.05, {"ground": 0.0})
