"""ca-bench's printing benchmarks run and report their figures (nothing here asserts on time)."""

from __future__ import annotations

import math

from train import bench


def test_pettingzoo_bench_reports_the_bare_and_the_wrapped_step(capsys):
    assert bench.main(["pettingzoo", "--n-agents", "3", "--shield", "none,robust", "--steps", "10"]) == 0
    out = capsys.readouterr().out
    assert "us/step" in out and "robust" in out
    row = bench.bench_pettingzoo(3, "robust", steps=10)
    assert row["law"] == "robust" and math.isfinite(row["us_per_step"]) and row["us_per_step"] > 0


def test_train_bench_reports_both_rates_per_law():
    rows = bench.bench_train(("none", "robust"), timesteps=64, scenarios="crossing", n_agents=[2], n_envs=1, n_steps=32,
                             batch_size=64, n_epochs=1, max_steps=40)
    assert [row["law"] for row in rows] == ["none", "robust"]
    for row in rows:
        assert row["timesteps"] >= 64
        assert row["learn_agent_steps_per_s"] > 0 and row["process_agent_steps_per_s"] > 0
