"""MAPPO on the native TorchRL env (:mod:`train.mappo`): the networks' structure, the command line, and learning."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")

from ca_env import EnvConfig  # noqa: E402
from train import mappo  # noqa: E402
from train.rollout import rollout  # noqa: E402
from train.train import LAGRANGE_MAX, TrainArgs, main, train  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning", "ignore::DeprecationWarning")

D = EnvConfig().observation_size


def test_the_critic_is_centralised_permutation_equivariant_and_takes_any_n():
    torch.manual_seed(0)
    critic = mappo.DeepSetsCritic(D, [32, 32])
    observations = torch.randn(3, 8, D)
    values = critic(observations)
    assert values.shape == (3, 8, 1)
    order = torch.randperm(8)
    torch.testing.assert_close(critic(observations[:, order]), values[:, order])
    # Centralised: vehicle 0's value changes when only another vehicle's observation changes.
    changed = observations.clone()
    changed[:, 5] += 1.0
    assert not torch.allclose(critic(changed)[:, 0], values[:, 0])
    assert critic(torch.randn(2, 64, D)).shape == (2, 64, 1)  # trained at N = 8, evaluated at N = 64


def test_the_actor_is_decentralised_and_shared():
    torch.manual_seed(0)
    actor = mappo.GaussianActor(D, [32], -0.5)
    observations = torch.randn(2, 6, D)
    loc, scale = actor(observations)
    assert loc.shape == scale.shape == (2, 6, 2)
    changed = observations.clone()
    changed[:, 5] += 1.0
    torch.testing.assert_close(actor(changed)[0][:, :5], loc[:, :5])  # the others' actions do not move
    torch.testing.assert_close(actor(observations[:, :1])[0], loc[:, :1])  # one network for every vehicle
    torch.testing.assert_close(scale, torch.full_like(scale, float(np.exp(-0.5))))


def test_the_networks_start_as_sb3s_policy():
    # SB3's orthogonal init: without it (PyTorch's default) MAPPO learned several times slower (docs/torchrl.md).
    from agents.mappo_policy import ACTOR_OUTPUT_GAIN, HIDDEN_GAIN

    torch.manual_seed(0)
    actor, critic = mappo.GaussianActor(D, [64, 64], -0.5), mappo.DeepSetsCritic(D, [64, 64])
    first, hidden, output = actor.net[0].weight, actor.net[2].weight, actor.net[-1].weight  # (64, D), (64, 64), (2, 64)
    torch.testing.assert_close(first.T @ first, HIDDEN_GAIN ** 2 * torch.eye(D), atol=1e-4, rtol=0)  # D < 64
    torch.testing.assert_close(hidden @ hidden.T, HIDDEN_GAIN ** 2 * torch.eye(64), atol=1e-4, rtol=0)
    torch.testing.assert_close(output @ output.T, ACTOR_OUTPUT_GAIN ** 2 * torch.eye(2), atol=1e-6, rtol=0)
    value = critic.rho[-1].weight  # (1, 64): gain 1
    assert float(value.norm()) == pytest.approx(1.0, abs=1e-5)
    assert all(float(layer.bias.abs().max()) == 0.0 for layer in [*actor.net, *critic.rho] if hasattr(layer, "bias"))
    loc, _ = actor(10.0 * torch.randn(256, 8, D))  # observations of metres and m/s: the mean actions stay near 0
    assert float(loc.abs().max()) < 0.1


def test_an_epoch_takes_every_sample_once_in_minibatches_of_one_entry_in_a_random_order():
    from tensordict import TensorDict

    batches = [TensorDict({"agents": TensorDict({"observation": torch.full((4, 8, n, 1), float(k))}, [4, 8, n]),
                           "sample": torch.arange(32).reshape(4, 8)}, batch_size=[4, 8])
               for k, n in enumerate((2, 4, 8))]  # three mix entries of N = 2, 4, 8: 32 samples each
    minibatches = mappo.epoch_minibatches(batches, 64, torch.Generator().manual_seed(0))
    entries = [int(flat[index][("agents", "observation")][0, 0, 0]) for flat, index in minibatches]
    assert sorted(entries) == [0] + [1] * 2 + [2] * 4  # about 64 agent-steps each: 32 * N / 64 minibatches
    assert entries != sorted(entries)  # the entries take turns, not one after another
    for k in range(3):
        taken = torch.cat([flat[index]["sample"] for (flat, index), e in zip(minibatches, entries) if e == k])
        assert sorted(taken.tolist()) == list(range(32))  # every sample of the entry once


def tiny_args(tmp_path, **fields) -> TrainArgs:
    base = dict(run_dir=str(tmp_path / "run"), backend="torchrl", algo="mappo", scenarios="random", n_agents=[4],
                max_steps=100, n_envs=32, n_steps=32, n_epochs=4, batch_size=1024, learning_rate=1e-3,
                penalty_separation=0.0, progress=False)
    return TrainArgs(**{**base, **fields})


def test_one_iteration_writes_the_run_folder(tmp_path):
    args = tiny_args(tmp_path, timesteps=1, n_envs=2, n_steps=8, max_steps=5, shield="robust", n_agents=[2, 3])
    result = train(args)
    assert result["timesteps"] == 8 * 2 * (2 + 3) and not result["interrupted"]
    run = tmp_path / "run"
    assert {"config.json", "metrics.csv", "model.pt"} <= {path.name for path in run.iterdir()}
    metadata = json.loads((run / "config.json").read_text())
    assert metadata["args"]["algo"] == "mappo" and "torchrl" in metadata["versions"]
    rows = list(csv.DictReader((run / "metrics.csv").open()))
    # Each copy's first episode is cut at a random length L in 1..5 (not logged; L = 5 is the full episode, logged);
    # its next, of 5 steps, ends within the 8 steps where L <= 3. The lengths come from the run's generator (seed + 0
    # agent-steps), entry by entry.
    generator = torch.Generator().manual_seed(args.seed)
    lengths = torch.cat([mappo.first_episode_lengths(2, 5, generator) for _ in range(2)])
    assert len(rows) == 1 and rows[0]["timesteps"] == "80"
    assert float(rows[0]["episodes"]) == int((lengths == 5).sum() + (lengths <= 3).sum())
    assert 0.0 <= float(rows[0]["step_intervention_rate"]) <= 1.0
    policy = mappo.load_policy(run / "model.pt")
    assert policy.act_array(np.zeros((1, 5, D), dtype=np.float32)).shape == (1, 5, 2)
    assert mappo.load_critic(run / "model.pt")(torch.zeros(1, 7, D)).shape == (1, 7, 1)


def test_first_episode_lengths_cover_the_episode():
    lengths = mappo.first_episode_lengths(4000, 50, torch.Generator().manual_seed(0))
    assert lengths.shape == (4000,) and lengths.dtype == torch.int64
    assert int(lengths.min()) == 1 and int(lengths.max()) == 50  # every length 1..50, about 80 times each
    assert torch.bincount(lengths, minlength=51)[1:].min() > 40


def test_a_cut_episode_is_truncated_bootstrapped_and_started_anew():
    from ca_env.torchrl import SwarmTorchRLEnv

    env = SwarmTorchRLEnv(EnvConfig(scenario="random", n_agents=3, max_steps=50), batch_size=[4])
    env.set_seed(0)
    state = env.reset()
    for _ in range(3):
        state.set(("agents", "action"), torch.full((4, 3, 2), 0.3))
        step, state = env.step_and_maybe_reset(state)
    final = step["next", "agents", "observation"].clone()
    cut = torch.tensor([False, True, False, False])
    mappo.cut_episodes(step, state, cut)
    state = env.maybe_reset(state)
    for key in ("truncated", "done"):
        assert step["next", key].reshape(-1).equal(cut) and step["next", "agents", key][..., 0].equal(cut[:, None]
                                                                                                   .expand(4, 3))
    assert step["next", "agents", "observation"].equal(final)  # GAE bootstraps from the final observation's value
    assert not bool(step["next", "agents", "terminated"].any())  # truncated, not terminated: the trace bootstraps
    assert env.core.steps.tolist() == [3, 0, 3, 3]  # copy 1 started anew, the others go on
    assert not bool(state["done"].any()) and not state["agents", "observation"][1].equal(final[1])


def test_the_copies_episodes_do_not_end_in_step(tmp_path):
    # 16 copies of 20-step episodes, 5-step rollouts: without the first episodes' cut every copy ended its episode in
    # iterations 4, 8 and 12 only (16 episodes each, none between).
    args = tiny_args(tmp_path, timesteps=16 * 2 * 5 * 12, n_envs=16, n_steps=5, max_steps=20, n_agents=[2],
                     batch_size=160, n_epochs=1)
    train(args)
    episodes = [int(float(row["episodes"])) for row in rows_of(tmp_path / "run")]
    assert len(episodes) == 12
    assert sum(count > 0 for count in episodes[4:]) >= 6 and max(episodes) < 16, episodes


def test_load_policy_refuses_what_is_not_a_model(tmp_path):
    bad = tmp_path / "model.pt"
    bad.write_text("not a model")
    with pytest.raises(ValueError, match="path"):
        mappo.load_policy(bad)


@pytest.mark.parametrize("flags, flag", [
    (["--algo", "mappo"], "--algo"),
    (["--backend", "torchrl"], "--algo"),
    (["--backend", "torchrl", "--algo", "mappo", "--cost-limit", "1"], "--cost-limit"),
    (["--backend", "torchrl", "--algo", "mappo", "--checkpoint-every", "100"], "--checkpoint-every"),
    (["--algo", "sac"], "--algo"),
])
def test_bad_flags_exit_2_naming_the_flag(tmp_path, capsys, flags, flag):
    with pytest.raises(SystemExit) as stop:
        main(["--out", str(tmp_path / "run"), *flags])
    assert stop.value.code == 2
    assert flag in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_mappo_learns_on_a_tiny_run(tmp_path, capsys):
    # About 40k agent-steps on random N = 4 (penalty_separation 0, so the return measures progress to the goals).
    args = tiny_args(tmp_path, timesteps=40_000)
    assert main(["--out", args.run_dir, "--backend", "torchrl", "--algo", "mappo", "--scenarios", "random",
                 "--n-agents", "4", "--max-steps", "100", "--n-envs", "32", "--n-steps", "32", "--n-epochs", "4",
                 "--batch-size", "1024", "--learning-rate", "1e-3", "--penalty-separation", "0", "--timesteps",
                 "40000", "--no-progress"]) == 0
    assert "model.pt" in capsys.readouterr().out
    config, seeds = args.env_configs()[0], list(range(10_000, 10_016))
    torch.manual_seed(args.seed)  # train_mappo seeds torch, then builds the actor first: its initial weights
    untrained = mappo.MappoPolicy(mappo.GaussianActor(config.observation_size, args.layers(), args.log_std_init))
    trained = mappo.load_policy(tmp_path / "run" / "model.pt")
    before = rollout(config, untrained, seeds).metrics["mean_return"]
    after = rollout(config, trained, seeds).metrics["mean_return"]
    assert after > before + 3.0, (before, after)  # measured: 0.04 before, 7.69 after (12591af)


def rows_of(run) -> list[dict]:
    return list(csv.DictReader((run / "metrics.csv").open()))


def test_mappo_lagrangian_writes_its_cost_critic_and_multiplier(tmp_path):
    args = tiny_args(tmp_path, algo="mappo-lagrangian", timesteps=1, n_envs=2, n_steps=8, max_steps=5,
                     n_agents=[3], cost_limit=0.0, lagrange_kp=0.0, lagrange_kd=0.0, lagrange_lr=0.5)
    result = train(args)
    assert result["timesteps"] == 8 * 2 * 3
    run = tmp_path / "run"
    saved = torch.load(run / "model.pt", weights_only=True)
    assert saved["algo"] == "mappo-lagrangian" and {"actor", "critic", "cost_critic", "optimizer"} <= set(saved)
    assert saved["multiplier"]["ki"] == 0.5
    (row,) = rows_of(run)
    assert {"lagrange_lambda", "cost_estimate", "cost_value_loss"} <= set(row)
    # The estimate is the rollout's cost rate times the episode length, and lambda one dual-ascent step on it.
    assert float(row["cost_estimate"]) == pytest.approx(float(row["cost_rate"]) * 5)
    # (held at ca-train's default cap, train.train.LAGRANGE_MAX)
    assert float(row["lagrange_lambda"]) == pytest.approx(min(0.5 * float(row["cost_estimate"]), LAGRANGE_MAX))
    assert np.isfinite(float(row["cost_value_loss"]))
    assert mappo.load_policy(run / "model.pt").act_array(np.zeros((1, 3, D), dtype=np.float32)).shape == (1, 3, 2)


def test_lagrangian_advantages_weigh_the_cost_by_lambda():
    from tensordict import TensorDict

    reward = torch.tensor([[1.0, 3.0]]).reshape(1, 2, 1, 1)
    cost = torch.tensor([[4.0, 2.0]]).reshape(1, 2, 1, 1)
    batch = TensorDict({"advantage": reward.clone(), ("agents", "cost_advantage"): cost}, batch_size=[1, 2])
    mappo.lagrangian_advantages([batch], 3.0)
    # standardised: reward [-1, 1], cost [1, -1]; (A_r - 3 A_c) / 4 = [-1, 1]
    torch.testing.assert_close(batch["advantage"].reshape(-1), torch.tensor([-1.0, 1.0]))
    batch = TensorDict({"advantage": reward.clone(), ("agents", "cost_advantage"): -cost}, batch_size=[1, 2])
    mappo.lagrangian_advantages([batch], 3.0)
    torch.testing.assert_close(batch["advantage"].reshape(-1), torch.tensor([0.5, -0.5]))


@pytest.mark.parametrize("algo", ["mappo", "mappo-lagrangian"])
def test_resume_extends_a_torchrl_run(tmp_path, algo):
    args = tiny_args(tmp_path, algo=algo, timesteps=1, n_envs=2, n_steps=8, max_steps=5, n_agents=[3])
    train(args)
    run = tmp_path / "run"
    before = torch.load(run / "model.pt", weights_only=True)
    assert main(["--resume", str(run), "--timesteps", "60", "--no-progress"]) == 0
    after = torch.load(run / "model.pt", weights_only=True)
    assert before["timesteps"] == 48 and after["timesteps"] == 96
    assert [row["timesteps"] for row in rows_of(run)] == ["48", "96"]
    assert json.loads((run / "config.json").read_text())["args"]["timesteps"] == 60
    assert not torch.equal(before["actor"]["net.0.weight"], after["actor"]["net.0.weight"])  # it trained on
    if algo == "mappo-lagrangian":
        assert len(after["multiplier"]["history"]) == 1 + 2  # its start and two updates: it went on from its state


def test_resume_of_a_finished_torchrl_run_needs_more_timesteps(tmp_path, capsys):
    train(tiny_args(tmp_path, timesteps=1, n_envs=2, n_steps=8, max_steps=5, n_agents=[3]))
    with pytest.raises(SystemExit) as stop:
        main(["--resume", str(tmp_path / "run"), "--no-progress"])
    assert stop.value.code == 2 and "--timesteps" in capsys.readouterr().err


@pytest.mark.slow
def test_mappo_lagrangian_learns_and_lambda_follows_the_cost(tmp_path):
    # The slow MAPPO test's run with MAPPO-L on top: plain dual ascent (kp = kd = 0) so that every row's lambda can
    # be checked against the cost estimate it was updated on.
    from train.lagrangian import dual_ascent

    args = tiny_args(tmp_path, algo="mappo-lagrangian", timesteps=40_000, cost_limit=0.5, lagrange_lr=0.05,
                     lagrange_kp=0.0, lagrange_kd=0.0)
    train(args)
    rows = rows_of(tmp_path / "run")
    multiplier = 0.0
    for row in rows:
        multiplier = min(dual_ascent(multiplier, float(row["cost_estimate"]), 0.5, 0.05), LAGRANGE_MAX)  # the cap
        assert float(row["lagrange_lambda"]) == pytest.approx(multiplier, abs=1e-9)
    lambdas = [float(row["lagrange_lambda"]) for row in rows]
    assert max(lambdas) > 0.0  # the cost went over the limit and lambda rose with it
    config, seeds = args.env_configs()[0], list(range(10_000, 10_016))
    torch.manual_seed(args.seed)
    untrained = mappo.MappoPolicy(mappo.GaussianActor(config.observation_size, args.layers(), args.log_std_init))
    before = rollout(config, untrained, seeds).metrics["mean_return"]
    after = rollout(config, mappo.load_policy(tmp_path / "run" / "model.pt"), seeds).metrics["mean_return"]
    assert after > before + 3.0, (before, after, lambdas[-1])


def test_compare_has_the_mappo_arms_on_the_torchrl_backend():
    from train import compare

    args = compare.parse_args(["--arms", "unshielded,mappo,mappo-shielded,mappo-lagrangian", "--cost-limit", "2.5",
                               "--preset", "standard"])
    trainings = compare.all_training_args(args, compare.Path("/tmp/x"))
    assert [(t.algo, t.backend, t.shield, t.cost_limit) for t in trainings[::3]] == [
        ("ppo", "sb3", "none", None), ("mappo", "torchrl", "none", None), ("mappo", "torchrl", "robust", None),
        ("mappo-lagrangian", "torchrl", "none", 2.5)]
    names = [compare.Path(t.run_dir).name for t in trainings[::3]]
    assert len(set(names)) == 4  # no arm shares another's training
    assert all(t.n_envs == compare.MAPPO_SHAPE["n_envs"] for t in trainings[3:])
    for t in trainings:
        t.validate()


def test_a_mappo_model_goes_through_compare_evaluation_and_ca_eval(tmp_path, capsys):
    from train import compare
    from train.evaluate import main as evaluate_main

    args = tiny_args(tmp_path, timesteps=1, n_envs=2, n_steps=8, max_steps=5, n_agents=[3], shield="robust")
    train(args)
    model = tmp_path / "run" / "model.pt"
    assert compare.model_path(tmp_path / "run") == model
    # compare's evaluation of a mappo-shielded arm whose training is this run (the tiny preset's episodes)
    compare_args = compare.parse_args(["--arms", "mappo-shielded", "--preset", "tiny", "--jobs", "1",
                                       "--out", str(tmp_path / "compare"), "--no-progress"])
    trained = {("train-robust-mappo", 0): {"run_dir": str(tmp_path / "run"), "agent_steps_per_s": 1.0}}
    evaluated = compare.evaluate_all(compare_args, tmp_path / "compare", trained)
    metrics = evaluated[("mappo-shielded", 0)]
    assert set(metrics) == {s.name for s in compare.EVAL_SETS}
    assert all(0.0 <= metrics[s]["goals_reached"] <= 1.0 for s in metrics)
    summary = compare.summarise(compare_args, trained, evaluated, 1.0)
    (tmp_path / "compare").mkdir()
    table = compare.write_outputs(summary, tmp_path / "compare", progress=False)  # plots, showcase, summary files
    assert "mappo-shielded" in table
    assert {"learning_curves.png", "episode_mappo-shielded.gif", "summary.json"} <= {
        path.name for path in (tmp_path / "compare").iterdir()}
    out = tmp_path / "eval.json"
    assert evaluate_main(["--policy", str(model), "--scenario", "random", "--n-agents", "4", "--episodes", "2",
                          "--max-steps", "20", "--json", str(out), "--no-progress"]) == 0
    assert "shield robust" in capsys.readouterr().out  # its training's shield, as for an SB3 model
    summary = json.loads(out.read_text())
    assert summary["shield"]["law"] == "robust" and summary["policy"] == str(model)
    with pytest.raises(SystemExit) as stop:  # an observation the model was not made for
        evaluate_main(["--policy", str(model), "--shield", "none", "--neighbors-observed", "2", "--episodes", "1",
                       "--no-progress"])
    assert stop.value.code == 2 and "argument --policy" in capsys.readouterr().err
