"""The main job learns (issue 25): the quick preset's shielded arm, cut down, beats the untrained policy."""

from __future__ import annotations

from dataclasses import replace

import pytest

from train import compare

#: Agent-steps of the cut-down training: half the quick preset's (under a minute on 2 cores). Measured (seed 0,
#: 2026-12-23): 0.50 of the goals on these 4 held-out random-8 starts shielded (0.36 on 8), against the untrained
#: policy's 0.00 (on 4 and 8); the full preset (800k) reached 0.81 in ca-compare's evaluation.
TIMESTEPS = 400_000
#: What the test asks of the cut-down training: half the measured share, and that much over the untrained policy.
MARGIN = 0.25
#: Held-out episodes of random-8 per policy (8 vehicles each), the starts ca-compare evaluates first.
EPISODES = 4


def _random8_metrics(model_path, law: str) -> dict:
    """Metrics of a saved model on the first ``EPISODES`` held-out random-8 starts of ca-compare, under ``law``."""
    from agents import SB3Policy
    from train.rollout import rollout
    from train.train import TrainArgs

    index = [s.name for s in compare.EVAL_SETS].index("random-8")
    eval_set = compare.EVAL_SETS[index]
    config = eval_set.config(TrainArgs().neighbors_observed)
    seeds = [compare.EVAL_SEED_BASE + 100 * index + e for e in range(EPISODES)]
    return rollout(config, SB3Policy(model_path), seeds, law=law).metrics


@pytest.mark.slow
def test_quick_preset_shielded_arm_learns_goals_on_held_out_starts(tmp_path):
    import torch
    from stable_baselines3 import PPO

    from train.train import make_vec_env, policy_kwargs, train

    args = compare.parse_args(["--out", str(tmp_path / "compare")])  # the quick preset, as the main job runs it
    shielded = compare.ALL_CONDITIONS["shielded"]
    assert shielded in args.selected() and args.shape() == "fast"
    train_args = compare.training_args(shielded, 0, TIMESTEPS, tmp_path / "compare", ppo_shape=args.shape())
    # The untrained policy: the same network, initialised with the same seed, never updated.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        env = make_vec_env(train_args, seed_offset=0)
        untrained = PPO("MlpPolicy", env, policy_kwargs=policy_kwargs(train_args), seed=0, device="cpu", verbose=0)
        untrained.save(tmp_path / "untrained.zip")
        env.close()
    finally:
        torch.set_num_threads(threads)
    before = _random8_metrics(tmp_path / "untrained.zip", shielded.eval_law)
    result = train(replace(train_args, progress=False))
    assert not result["interrupted"]
    after = _random8_metrics(f"{result['run_dir']}/model.zip", shielded.eval_law)
    assert after["violations_per_1000_agent_steps"] == 0.0 and before["violations_per_1000_agent_steps"] == 0.0
    assert after["goals_reached"] >= before["goals_reached"] + MARGIN, (before["goals_reached"], after["goals_reached"])
