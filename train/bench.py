"""``ca-bench``: throughput of the batched core and compute time of the shield laws.

These are benchmarks that report figures, not tests: nothing here asserts on time.

    ca-bench core     # agent-steps/s of SwarmCore, N = 8, B = 1, 64, 1024, no shield
    ca-bench shield   # ms per step of a law for all N vehicles of the `random` scenario
                      # (replayed states, fastest of --repeats calls; and in the loop)
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Sequence

import numpy as np

from agents import GoalSeeker
from ca_env.config import EnvConfig
from ca_env.core import SwarmCore
from shield.filter import LAWS, filter_accelerations


def bench_core(n_agents: int = 8, batch_sizes: Sequence[int] = (1, 64, 1024), seconds: float = 2.0, seed: int = 0) -> list[dict]:
    """Agent-steps per second of :class:`SwarmCore` under random actions, with auto-reset.

    Each batch size runs for about ``seconds``; the figure is the median of 5 timed
    chunks, so a burst of load elsewhere on the machine does not dominate.
    """
    rows = []
    for batch in batch_sizes:
        config = EnvConfig(scenario="random", n_agents=n_agents, max_steps=400)
        core = SwarmCore(config, batch_size=batch)
        core.reset(seeds=[seed + b for b in range(batch)])
        rng = np.random.default_rng(seed)
        actions = rng.uniform(-1, 1, size=(batch, n_agents, 2))

        def run(steps: int) -> None:
            for _ in range(steps):
                output = core.step(core.commanded_accelerations(actions))
                done = np.flatnonzero(output.terminated | output.truncated)
                if done.size:
                    core.reset(indices=done)

        start = time.perf_counter()
        run(5)
        per_step = max((time.perf_counter() - start) / 5, 1e-6)
        chunk = max(1, int(seconds / 5 / per_step))
        rates = []
        for _ in range(5):
            start = time.perf_counter()
            run(chunk)
            rates.append(chunk * batch * n_agents / (time.perf_counter() - start))
        rows.append({"n_agents": n_agents, "batch": batch, "agent_steps_per_s": float(np.median(rates))})
    return rows


def bench_shield(
    law: str = "robust",
    sizes: Sequence[int] = (2, 8, 32, 64, 100, 200, 1000),
    steps: int = 200,
    seed: int = 0,
    repeats: int = 5,
    **options,
) -> list[dict]:
    """Milliseconds per step for one call of ``law`` on all N vehicles of ``random``.

    The states are those of a GoalSeeker episode under the same law, so the timing
    covers the conflicts the law really meets, not an idle scene. Each step is timed
    twice over:

    * ``in_loop_*``: the one call made while the episode runs, between environment steps;
    * ``median_ms`` / ``mean_ms``: the recorded states replayed afterwards in ``repeats``
      passes, each state's figure the fastest of its calls (one pass where calls take
      over 5 ms, since noise is then small beside them), so that the figure measures the
      law rather than whatever else the machine was doing. Calls are back to back, so
      caches are warmer than in the loop.

    Also reports the mean number of overriding vehicles.
    """
    rows = []
    for n in sizes:
        if law == "two-vehicle" and n != 2:
            continue
        config = EnvConfig(scenario="random", n_agents=n, max_steps=steps)
        core = SwarmCore(config, batch_size=1)
        core.reset(seeds=[seed])
        policy = GoalSeeker.for_config(config)

        def call(positions, velocities, nominal):
            return filter_accelerations(positions, velocities, nominal, d_min=config.d_min, a_max=core.a_max, dt=config.dt,
                                        law=law, **options)

        in_loop, active, states = [], [], []
        for _ in range(steps):
            nominal = core.commanded_accelerations(policy.act_array(core.observe()))
            states.append((core.positions.copy(), core.velocities.copy(), nominal))
            start = time.perf_counter()
            result = call(core.positions, core.velocities, nominal)
            in_loop.append(time.perf_counter() - start)
            active.append(int(result.active.sum()))
            core.step(result.accelerations)
        # Passes over all states rather than repeats of one state, so that a slow spell of
        # the machine costs one pass, not every repeat of the states it falls on.
        replay = np.full(len(states), np.inf)
        for _ in range(repeats):
            for i, state in enumerate(states):
                start = time.perf_counter()
                call(*state)
                replay[i] = min(replay[i], time.perf_counter() - start)
            if np.median(replay) > 5e-3:
                break
        replay_ms, in_loop_ms = 1e3 * np.asarray(replay), 1e3 * np.asarray(in_loop)
        rows.append({
            "law": law, "n_agents": n, "median_ms": float(np.median(replay_ms)), "mean_ms": float(replay_ms.mean()),
            "per_vehicle_ms": float(np.median(replay_ms) / n), "in_loop_median_ms": float(np.median(in_loop_ms)),
            "in_loop_mean_ms": float(in_loop_ms.mean()), "mean_active": float(np.mean(active)), "repeats": repeats,
        })
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ca-bench", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="what", required=True)
    core = sub.add_parser("core", help="agent-steps/s of the batched core")
    core.add_argument("--n-agents", type=int, default=8)
    core.add_argument("--batch", type=int, nargs="+", default=[1, 64, 1024])
    core.add_argument("--seconds", type=float, default=2.0)
    shield = sub.add_parser("shield", help="ms per step of a shield law on the random scenario")
    shield.add_argument("--law", choices=[law for law in LAWS if law != "none"], default="robust")
    shield.add_argument("--sizes", type=int, nargs="+", default=[2, 8, 32, 64, 100, 200, 1000])
    shield.add_argument("--steps", type=int, default=200)
    shield.add_argument("--repeats", type=int, default=5, help="replay each recorded state this many times, keep the fastest")
    for p in (core, shield):
        p.add_argument("--json", help="also write the rows to this JSON file")
    args = parser.parse_args(argv)
    if args.what == "core":
        if args.n_agents < 1 or any(b < 1 for b in args.batch) or args.seconds <= 0:
            parser.error("--n-agents and --batch must be >= 1 and --seconds > 0")
        rows = bench_core(args.n_agents, args.batch, args.seconds)
        print(f"{'N':>5} {'B':>6} {'agent-steps/s':>15}")
        for row in rows:
            print(f"{row['n_agents']:>5} {row['batch']:>6} {row['agent_steps_per_s']:>15,.0f}")
    else:
        if any(n < 1 for n in args.sizes) or args.steps < 1 or args.repeats < 1:
            parser.error("--sizes, --steps and --repeats must be >= 1")
        rows = bench_shield(args.law, args.sizes, args.steps, repeats=args.repeats)
        print("ms per step for all N vehicles; replay: fastest of --repeats passes over the recorded states, "
              "in loop: the call made during the episode")
        print(f"{'law':>12} {'N':>5} {'replay median':>14} {'replay mean':>12} {'in-loop median':>15} {'ms/vehicle':>11} "
              f"{'overriding':>10}")
        for row in rows:
            print(f"{row['law']:>12} {row['n_agents']:>5} {row['median_ms']:>14.3f} {row['mean_ms']:>12.3f} "
                  f"{row['in_loop_median_ms']:>15.3f} {row['per_vehicle_ms']:>11.4f} {row['mean_active']:>10.1f}")
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(rows, handle, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
