"""PPO-Lagrangian (train/lagrangian.py): the PID multiplier, the combined advantages, the cost critic,
the logs, ca-train's --algo and the compare arm."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from train.lagrangian import PIDLagrangian, advantage_scales, combine_advantages, critic_fit, dual_ascent, policy_spread


def test_dual_ascent_by_hand():
    assert dual_ascent(0.5, 3.0, 1.0, 0.1) == pytest.approx(0.7)
    assert dual_ascent(0.05, 0.0, 1.0, 0.1) == 0.0  # projected onto lambda >= 0
    assert dual_ascent(0.0, 1.0, 1.0, 0.1) == 0.0


def test_pid_without_p_and_d_is_dual_ascent():
    pid = PIDLagrangian(kp=0.0, ki=0.1, kd=0.0, max_multiplier=100.0)  # a cap out of the way (the default is 0.5)
    expected = 0.0
    for cost in (3.0, 5.0, 0.0, 0.0, 0.0, 2.0):
        expected = dual_ascent(expected, cost, 1.0, 0.1)
        assert pid.update(cost, 1.0) == pytest.approx(expected)


def test_pid_proportional_term_answers_at_once_and_falls_back():
    pid = PIDLagrangian(kp=1.0, ki=0.0, kd=0.0, alpha_p=0.0, max_multiplier=100.0)
    assert pid.update(11.0, 1.0) == pytest.approx(10.0)  # kp * (cost - limit), no smoothing
    assert pid.update(1.0, 1.0) == 0.0  # back to 0 as soon as the cost meets the limit (no integral)
    smoothed = PIDLagrangian(kp=1.0, ki=0.0, kd=0.0, alpha_p=0.5, max_multiplier=100.0)
    assert smoothed.update(11.0, 1.0) == pytest.approx(5.0)  # EMA: 0.5 * 0 + 0.5 * 10


def test_pid_derivative_term_resists_a_rising_cost_and_lambda_is_bounded():
    pid = PIDLagrangian(kp=0.0, ki=0.0, kd=1.0, alpha_d=0.0, d_delay=1, max_multiplier=100.0)
    assert pid.update(2.0, 5.0) == pytest.approx(2.0)  # cost rose from 0 to 2 (below the limit: only D acts)
    assert pid.update(2.0, 5.0) == 0.0  # flat cost: no derivative
    assert pid.update(1.0, 5.0) == 0.0  # a falling cost does not lower lambda below 0
    capped = PIDLagrangian(kp=0.0, ki=10.0, kd=0.0, max_multiplier=3.0)
    assert capped.update(100.0, 0.0) == 3.0


def test_pid_integral_does_not_wind_up_beyond_the_cap():
    pid = PIDLagrangian(kp=0.0, ki=1.0, kd=0.0, max_multiplier=3.0)
    assert pid.update(100.0, 0.0) == 3.0 and pid.integral == 3.0  # not 100: held at the cap (anti-windup)
    assert pid.update(0.0, 1.0) == pytest.approx(2.0)  # below the limit: falls at once, 3 - 1 (unclamped: 99 -> 3)
    assert pid.update(0.0, 1.0) == pytest.approx(1.0)
    held = PIDLagrangian(kp=0.0, ki=0.0, kd=0.0, initial=5.0, max_multiplier=1.0)
    assert held.multiplier == 1.0 and held.integral == 1.0


def test_ca_train_ca_compare_and_the_library_read_one_set_of_defaults(tmp_path):
    import inspect

    from train import compare, lagrangian_defaults as defaults
    from train.lagrangian import LagrangianPPO, PIDLagrangian, pid_from_args

    def gains(pid):
        return pid.kp, pid.ki, pid.kd, pid.max_multiplier

    wanted = (defaults.LAGRANGE_KP, defaults.LAGRANGE_KI, defaults.LAGRANGE_KD, defaults.LAGRANGE_MAX)
    assert gains(PIDLagrangian()) == wanted  # the library class
    assert gains(pid_from_args(_small_args(tmp_path))) == wanted  # ca-train's flags
    arm = compare.training_args(compare.ALL_CONDITIONS["ppo-lagrangian"], 0, 1024, tmp_path)
    assert gains(pid_from_args(arm)) == wanted and arm.cost_limit == defaults.COST_LIMIT  # ca-compare's arm
    assert _small_args(tmp_path).effective_cost_limit() == defaults.COST_LIMIT
    assert inspect.signature(LagrangianPPO).parameters["cost_limit"].default == defaults.COST_LIMIT


def test_ca_train_caps_lambda_by_default(tmp_path):
    from train.lagrangian import pid_from_args
    from train.train import LAGRANGE_MAX

    assert LAGRANGE_MAX == 0.5  # docs/lagrangian.md, "The cap sweep"
    assert pid_from_args(_small_args(tmp_path)).max_multiplier == 0.5
    assert pid_from_args(_small_args(tmp_path, lagrange_max=4.0)).max_multiplier == 4.0
    with pytest.raises(ValueError, match="--lagrange-max"):
        _small_args(tmp_path, lagrange_max=0.0).validate()


@pytest.mark.parametrize("kwargs", [{"kp": -1.0}, {"ki": float("nan")}, {"kd": float("inf")}, {"d_delay": 0},
                                    {"alpha_p": 1.0}, {"max_multiplier": 0.0}, {"initial": -0.1}])
def test_pid_refuses_bad_settings(kwargs):
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        PIDLagrangian(**kwargs)


def test_pid_refuses_a_non_finite_cost():
    with pytest.raises(ValueError, match="finite"):
        PIDLagrangian().update(float("nan"), 1.0)


def test_combined_advantages_by_hand():
    reward = np.array([1.0, 3.0])  # standardised: [-1, 1]
    cost = np.array([4.0, 2.0])  # standardised: [1, -1]
    np.testing.assert_allclose(combine_advantages(reward, cost, 0.0), [-1.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(combine_advantages(reward, cost, 1.0), [-1.0, 1.0], atol=1e-6)  # (-1-1)/2, (1+1)/2
    np.testing.assert_allclose(combine_advantages(reward, -cost, 3.0), [0.5, -0.5], atol=1e-6)  # (-1+3)/4
    np.testing.assert_allclose(combine_advantages(reward, 10 * cost, 3.0), [-1.0, 1.0], atol=1e-6)  # scale-free
    np.testing.assert_allclose(combine_advantages(reward, cost, 1e6), [-1.0, 1.0], atol=1e-5)  # -> minus A_c
    np.testing.assert_allclose(combine_advantages(reward, np.zeros(2), 5.0), [-1 / 6, 1 / 6], atol=1e-6)  # no cost


def test_critic_fit_by_hand():
    fit = critic_fit(np.array([[1.0, 1.0], [3.0, 3.0]]), np.array([[0.0, 2.0], [2.0, 4.0]]))
    assert fit["cost_value_mean"] == pytest.approx(2.0) and fit["cost_return_mean"] == pytest.approx(2.0)
    # returns - values = [-1, 1, -1, 1]: variance 1; returns' variance 2
    assert fit["cost_explained_variance"] == pytest.approx(0.5)
    assert critic_fit(np.array([1.0, 2.0]), np.array([1.0, 2.0]))["cost_explained_variance"] == pytest.approx(1.0)
    assert np.isnan(critic_fit(np.array([1.0, 2.0]), np.array([0.0, 0.0]))["cost_explained_variance"])


def test_advantage_scales_by_hand():
    scales = advantage_scales(np.array([1.0, 3.0, 5.0, 7.0]), np.array([0.0, 0.0, 0.0, 4.0]))
    assert scales["reward_advantage_std"] == pytest.approx(np.sqrt(5.0))
    assert scales["cost_advantage_std"] == pytest.approx(np.sqrt(3.0))
    # covariance: mean((r - 4)(c - 1)) = (3 + 1 - 1 + 9) / 4 = 3
    assert scales["advantage_correlation"] == pytest.approx(3.0 / (np.sqrt(5.0) * np.sqrt(3.0)))
    assert advantage_scales(np.array([1.0, 2.0]), -np.array([1.0, 2.0]))["advantage_correlation"] == pytest.approx(-1.0)
    assert np.isnan(advantage_scales(np.array([1.0, 2.0]), np.zeros(2))["advantage_correlation"])


def test_policy_spread_by_hand():
    import torch

    class Gaussian:
        log_std = torch.log(torch.tensor([1.0, 2.0]))

    spread = policy_spread(Gaussian())
    assert spread["policy_std"] == pytest.approx(1.5)
    # a normal's entropy: 0.5 log(2 pi e sigma^2), summed over the two components
    assert spread["policy_entropy"] == pytest.approx(np.log(2 * np.pi * np.e) + np.log(2.0), rel=1e-6)
    assert np.isnan(policy_spread(object())["policy_std"])


def test_cost_critic_data_pairs_each_observation_with_its_own_return():
    from gymnasium import spaces
    from stable_baselines3.common.buffers import RolloutBuffer

    from train.lagrangian import cost_critic_data

    n_steps, n_envs = 3, 2
    box = spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float32)
    rollout, costs = (RolloutBuffer(n_steps, box, box, device="cpu", n_envs=n_envs) for _ in range(2))
    tag = (10.0 * np.arange(n_steps)[:, None] + np.arange(n_envs)[None, :]).astype(np.float32)  # 10 t + e
    rollout.observations[:] = tag[..., None]
    costs.returns[:] = tag
    rollout.full = True
    observations, targets = cost_critic_data(rollout, costs)
    np.testing.assert_array_equal(observations[:, 0], targets)  # before PPO's update: (n_steps, n_envs)
    next(rollout.get(batch_size=2))  # PPO's update: the rollout buffer is now env-major, (n_envs * n_steps, 1)
    observations, targets = cost_critic_data(rollout, costs)
    np.testing.assert_array_equal(observations[:, 0], [0, 10, 20, 1, 11, 21])
    np.testing.assert_array_equal(observations[:, 0], targets)


def _small_args(tmp_path, **overrides):
    from train.train import TrainArgs

    fields = dict(run_dir=str(tmp_path / "run"), seed=0, timesteps=1024, n_steps=32, batch_size=128, n_epochs=2,
                  n_agents=[4], n_envs=2, max_steps=40, progress=False, scenarios="antipodal", algo="ppo-lagrangian")
    fields.update(overrides)
    return TrainArgs(**fields)


def test_cost_critic_is_separate_and_its_update_moves_only_it(tmp_path):
    import torch

    from train.train import make_vec_env, new_model

    args = _small_args(tmp_path, timesteps=256)
    model = new_model(args, make_vec_env(args), tmp_path)
    policy = model.policy
    cost_ids = {id(p) for p in policy.cost_net.parameters()}
    value_ids = {id(p) for p in list(policy.value_net.parameters()) + list(policy.mlp_extractor.value_net.parameters())}
    assert cost_ids and not cost_ids & value_ids
    model.learn(total_timesteps=256)
    others = {name: p.detach().clone() for name, p in policy.named_parameters() if not name.startswith("cost_net")}
    costs = {name: p.detach().clone() for name, p in policy.named_parameters() if name.startswith("cost_net")}
    loss = model.train_cost_critic()
    assert np.isfinite(loss)
    for name, p in policy.named_parameters():
        if name.startswith("cost_net"):
            continue
        assert torch.equal(p, others[name]), name
    assert any(not torch.equal(p, costs[name]) for name, p in policy.named_parameters() if name.startswith("cost_net"))


def test_ppo_lagrangian_run_logs_and_saves_its_multiplier(tmp_path):
    from stable_baselines3 import PPO

    from agents import SB3Policy
    from train.lagrangian import COLUMNS, LagrangianPPO
    from train.train import train

    # limit 0 and only the integral gain, no cap in reach: lambda never falls, and rises once a cost is seen
    args = _small_args(tmp_path, cost_limit=0.0, lagrange_lr=0.5, lagrange_kp=0.0, lagrange_kd=0.0, max_steps=30,
                       n_agents=[6], lagrange_max=1e6)
    train(args)
    with (tmp_path / "run" / "metrics.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert set(COLUMNS) <= set(rows[0])
    lambdas = [float(row["lagrange_lambda"]) for row in rows]
    estimates = [float(row["cost_estimate"]) for row in rows]
    assert lambdas == sorted(lambdas) and min(lambdas) >= 0
    assert (lambdas[-1] > 0) == (sum(estimates) > 0)
    assert lambdas[-1] == pytest.approx(0.5 * sum(estimates))  # dual ascent with step 0.5 against limit 0
    for column in ("cost_value_mean", "cost_return_mean", "reward_advantage_std", "cost_advantage_std",
                   "policy_std", "policy_entropy"):
        assert all(np.isfinite(float(row[column])) for row in rows), column
    assert float(rows[0]["policy_std"]) == pytest.approx(np.exp(-0.5))  # ca-train's --log-std-init -0.5 (first rollout)
    assert all(float(row["reward_advantage_std"]) > 0 for row in rows)
    model_path = tmp_path / "run" / "model.zip"
    loaded = LagrangianPPO.load(str(model_path), device="cpu")
    assert loaded.multiplier.multiplier == pytest.approx(lambdas[-1])  # a resumed run goes on from it
    assert hasattr(PPO.load(str(model_path), device="cpu").policy, "cost_net")  # ca-eval loads it as PPO
    actions = SB3Policy(model_path).act_array(np.zeros((3, loaded.observation_space.shape[0]), dtype=np.float32))
    assert actions.shape == (3, 2) and np.all(np.isfinite(actions))


def test_algo_flag_checks(tmp_path):
    from train.train import parse_args

    assert parse_args(["--out", str(tmp_path / "a")]).algo == "ppo"
    with pytest.raises(SystemExit) as error:
        parse_args(["--out", str(tmp_path / "b"), "--cost-limit", "2"])  # a limit without the Lagrangian
    assert error.value.code == 2
    with pytest.raises(SystemExit):
        parse_args(["--out", str(tmp_path / "c"), "--algo", "mappo"])
    with pytest.raises(ValueError, match="--lagrange-kp"):
        _small_args(tmp_path, lagrange_kp=-1.0).validate()
    with pytest.raises(ValueError, match="--algo"):
        _small_args(tmp_path, backend="rllib").validate()


def test_compare_offers_the_lagrangian_arm():
    from train import compare
    from train.train import COST_LIMIT

    args = compare.parse_args(["--arms", "unshielded,ppo-lagrangian", "--cost-limit", "2.5"])
    trainings = compare.all_training_args(args, compare.Path("/tmp/x"))
    assert [(t.algo, t.cost_limit) for t in trainings] == [("ppo", None), ("ppo-lagrangian", 2.5)]
    assert compare.ALL_CONDITIONS["ppo-lagrangian"].training_key == "train-none-lagrangian"
    assert compare.ALL_CONDITIONS["lagrangian"].training_key == "train-none-lagrangian"  # the former name
    assert compare.COST_LIMIT == COST_LIMIT
    assert all(t.cost_limit is None and t.algo == "ppo"
               for t in compare.all_training_args(compare.parse_args([]), compare.Path("/tmp/x")))



def test_lagrangian_report_writes_figures_and_table(tmp_path):
    import json

    from train import lagrangian_report

    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"args": {"algo": "ppo-lagrangian", "cost_limit": 2.0,
                                                          "lagrange_lr": 0.001, "lagrange_kp": 0.01,
                                                          "lagrange_kd": 0.0}}))
    (run / "metrics.csv").write_text("timesteps,ep_return_mean,lagrange_lambda,episode_cost\n"
                                     "100,1.0,0.5,3.0\n200,,0.75,\n")
    (run / "eval.json").write_text(json.dumps({"seeds": [7, 8], "metrics": {"goals_reached": 0.25,
                                                                            "violations_per_1000_agent_steps": 4.0}}))
    out = tmp_path / "out"
    assert lagrangian_report.main(["--run", f"a={run}", "--eval", "eval.json", "--out", str(out)]) == 0
    for name in ("lambda.png", "episode_cost.png", "reward_scale.png", "report.json", "report.md"):
        assert (out / name).stat().st_size > 0, name
    record = json.loads((out / "report.json").read_text())["runs"][0]
    assert record["last_lambda"] == 0.75 and record["cost_limit"] == 2.0 and record["trained"] == 200
    assert "| a | 2 | 0.001 | 0.01 | 0 | 200 | 0.75 | eval.json (7..8) | 0.250 | 4.00 |" in (out / "report.md").read_text()
    with pytest.raises(SystemExit) as error:
        lagrangian_report.main(["--run", "no-equals-sign", "--out", str(out)])
    assert error.value.code == 2



def test_compare_reuses_a_ppo_training_saved_before_the_lagrangian_gains(tmp_path):
    import json
    from dataclasses import asdict

    from train import compare

    args = compare.training_args(compare.ALL_CONDITIONS["unshielded"], 0, 1000, tmp_path)
    run = compare.Path(args.run_dir)
    run.mkdir(parents=True)
    saved = {k: v for k, v in asdict(args).items() if k not in ("algo", "lagrange_kp", "lagrange_kd")}
    saved["lagrange_lr"] = 0.05  # the old default, recorded by every earlier training
    (run / "config.json").write_text(json.dumps({"args": saved}))
    (run / "model.zip").write_bytes(b"")
    assert compare.training_differences(args) == []
    lagrangian = compare.training_args(compare.ALL_CONDITIONS["ppo-lagrangian"], 0, 1000, tmp_path)
    lagrangian_run = compare.Path(lagrangian.run_dir)
    lagrangian_run.mkdir(parents=True)
    old = {**{k: v for k, v in asdict(lagrangian).items() if k not in ("algo", "lagrange_kp", "lagrange_kd")},
           "lagrange_lr": 0.05}  # the reward-shaping Lagrangian: not reused
    (lagrangian_run / "config.json").write_text(json.dumps({"args": old}))
    (lagrangian_run / "model.zip").write_bytes(b"")
    assert any(entry.startswith("algo") for entry in compare.training_differences(lagrangian))


#: Agent-steps of the slow learning test, and its margin on the goals of 4 held-out random-8 starts over the untrained
#: policy. Measured (seed 0, 2026-12-23, 1:46 min on the loaded 2-core machine): 0.31 of the goals against 0.00, return
#: 9.2 against -1.9 under the training's reward; violations 21.0 against 1.6 per 1000 agent-steps (the untrained
#: policy barely moves, so a cost below its cost is not asked: docs/lagrangian.md compares the cost with PPO's).
LEARN_TIMESTEPS = 300_000
LEARN_MARGIN = 0.1


@pytest.mark.slow
def test_ppo_lagrangian_learns_goals_and_return_on_held_out_starts(tmp_path):
    from agents import SB3Policy
    from ca_env.config import EnvConfig
    from train.rollout import rollout
    from train.train import make_vec_env, new_model, train

    args = _small_args(tmp_path, timesteps=LEARN_TIMESTEPS, scenarios="random", n_agents=[8], max_steps=500,
                       penalty_separation=0.25, n_envs=16, n_steps=64, batch_size=2048, n_epochs=6)
    untrained = new_model(args, make_vec_env(args), tmp_path)  # the same seed's network, never updated
    untrained.save(tmp_path / "untrained.zip")
    # The training's reward (penalty 0.25 per step below d_min): the return the policy was trained for.
    config = EnvConfig(scenario="random", n_agents=8, max_steps=500, penalty_separation=0.25)
    seeds = [1000 + e for e in range(4)]
    before = rollout(config, SB3Policy(tmp_path / "untrained.zip"), seeds, law="none").metrics
    result = train(args)
    assert not result["interrupted"]
    after = rollout(config, SB3Policy(tmp_path / "run" / "model.zip"), seeds, law="none").metrics
    assert after["goals_reached"] >= before["goals_reached"] + LEARN_MARGIN, (before, after)
    assert after["mean_return"] > before["mean_return"], (before, after)
    with (tmp_path / "run" / "metrics.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert float(rows[-1]["lagrange_lambda"]) > 0  # the training cost was over the limit: the multiplier acted
