"""PPO-Lagrangian (train/lagrangian.py): the dual ascent, the shaped reward, the logs, the compare condition."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from train.lagrangian import dual_ascent, lagrangian_callback, last_multiplier


def test_dual_ascent_by_hand():
    assert dual_ascent(0.5, 3.0, 1.0, 0.1) == pytest.approx(0.7)
    assert dual_ascent(0.05, 0.0, 1.0, 0.1) == 0.0  # projected onto lambda >= 0
    assert dual_ascent(0.0, 1.0, 1.0, 0.1) == 0.0


def test_the_reward_is_shaped_in_place_and_episode_costs_are_summed():
    class Logger:
        extra: dict = {}

    logger = Logger()
    callback = lagrangian_callback(cost_limit=1.0, lr=0.5, metrics_logger=logger, initial=2.0)
    callback.multiplier, callback.episode_cost, callback.finished = 2.0, np.zeros(3), []
    rewards = np.array([1.0, 1.0, 1.0])
    infos = [{"cost": 1.0}, {"cost": 0.0}, {"cost": 1.0}]
    callback.locals = {"rewards": rewards, "infos": infos, "dones": np.array([False, False, True])}
    callback._on_step()
    np.testing.assert_array_equal(rewards, [-1.0, 1.0, -1.0])  # r - lambda c, in the array SB3 stores
    callback.locals = {"rewards": np.zeros(3), "infos": infos, "dones": np.array([True, True, False])}
    callback._on_step()
    assert sorted(callback.finished) == [0.0, 1.0, 2.0]  # episode costs of rows 2, then 0 and 1
    callback._on_rollout_end()
    assert callback.multiplier == pytest.approx(2.0 + 0.5 * (1.0 - 1.0))
    assert logger.extra == {"lagrange_lambda": pytest.approx(2.0), "episode_cost": pytest.approx(1.0)}


@pytest.mark.slow
def test_lagrangian_training_logs_lambda_and_episode_cost(tmp_path):
    from train.train import TrainArgs, train

    run = tmp_path / "run"
    args = TrainArgs(run_dir=str(run), seed=0, timesteps=3000, n_steps=32, batch_size=192, n_epochs=1, n_agents=[6],
                     n_envs=1, max_steps=30, progress=False, cost_limit=0.0, lagrange_lr=0.5,
                     scenarios="antipodal")
    train(args)
    with (run / "metrics.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    lambdas = [float(row["lagrange_lambda"]) for row in rows]
    costs = [float(row["episode_cost"]) for row in rows]
    assert all(value >= 0 for value in lambdas)
    assert lambdas == sorted(lambdas)  # with limit 0 the multiplier never falls
    finite = [c for c in costs if np.isfinite(c)]
    assert finite and (lambdas[-1] > 0) == (sum(finite) > 0)
    assert last_multiplier(run / "metrics.csv") == lambdas[-1]
    events = list((run / "tb").rglob("events.out.tfevents.*"))
    assert events and b"safety/lagrange_lambda" in events[0].read_bytes()


def test_compare_offers_the_lagrangian_condition():
    from train import compare

    args = compare.parse_args(["--arms", "unshielded,lagrangian", "--cost-limit", "2.5"])
    trainings = compare.all_training_args(args, compare.Path("/tmp/x"))
    assert [t.cost_limit for t in trainings] == [None, 2.5]
    assert compare.ALL_CONDITIONS["lagrangian"].training_key == "train-none-lagrangian"
    assert all(t.cost_limit is None for t in compare.all_training_args(compare.parse_args([]), compare.Path("/tmp/x")))
