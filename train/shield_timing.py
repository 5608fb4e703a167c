"""Compute time of a shield law in the loop of an episode: :func:`bench_shield`.

``ca-bench shield`` reports it (:mod:`train.bench`, which re-exports it); the validation
suite's section 4 (:mod:`train.validate`) and the leaderboard (:mod:`train.leaderboard`)
time the laws with it. Kept apart from :mod:`train.bench`, whose ``laws`` subcommand runs
the leaderboard, so that those modules use it without importing the command back.
"""

from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np

from agents import GoalSeeker
from ca_env.config import EnvConfig
from ca_env.core import SwarmCore
from shield.filter import filter_accelerations


def law_spec_fields(law: str | None) -> tuple[int | None, Any]:
    """``(n_agents, options)`` of ``law``'s spec (None: no law): from ``shield.registry``, or from the tables of
    an older tree (``--against`` runs this file on it), which had no registry."""
    if law is None:
        return None, {}
    try:
        from shield.registry import law_spec
    except ImportError:  # an older tree
        from shield.filter import LAW_N_AGENTS, LAW_OPTIONS

        return LAW_N_AGENTS.get(law), LAW_OPTIONS.get(law, {})
    spec = law_spec(law)
    return spec.n_agents, spec.options


def default_certificate(law: str) -> str:
    """The certificate ``law`` runs without a ``certificate`` option (the robust law's is ``"timed"`` since
    2026-12-24, commit 8aa497a, ``robust-separating``'s ``"stopping"``): its function's default, or ``"stopping"`` in an older
    tree (``--against``), whose laws had no other default."""
    import inspect

    try:
        from shield.registry import law_spec
    except ImportError:  # an older tree
        return "stopping"
    parameter = inspect.signature(law_spec(law).law_function).parameters.get("certificate")
    return "stopping" if parameter is None or parameter.default is inspect.Parameter.empty else parameter.default


def bench_shield(
    law: str = "robust",
    sizes: Sequence[int] = (2, 8, 32, 64, 100, 200, 1000),
    steps: int = 200,
    seed: int = 0,
    repeats: int = 5,
    dim: int = 2,
    **options,
) -> list[dict]:
    """Milliseconds per step for one call of ``law`` on all N vehicles of ``random``, in ``dim`` dimensions
    (``EnvConfig.dim``: 2, the plane, or 3, space; the rows of a 3-D run say ``"dim": 3``).

    The states are those of a GoalSeeker episode under the same law, so the timing
    covers the conflicts the law really meets, not an idle scene. Each step is timed
    twice over:

    * ``in_loop_*``: the one call made while the episode runs, between environment steps;
    * ``median_ms`` / ``mean_ms``: the recorded states replayed afterwards in ``repeats``
      passes, each state's figure the fastest of its calls (one pass where calls take
      over 5 ms, since noise is then small beside them), so that the figure measures the
      law rather than whatever else the machine was doing. Calls are back to back, so
      caches are warmer than in the loop.

    ``cpu_median_ms`` / ``cpu_mean_ms``: the same replay in this thread's CPU time (:func:`time.thread_time`),
    the fastest of the passes per state, which time spent waiting for a core on a loaded machine does not count.
    Also reports the mean number of overriding vehicles.
    """
    rows = []
    for n in sizes:
        if (law_spec_fields(law)[0] or n) != n:  # a law for one N only (two-vehicle)
            continue
        config = EnvConfig(scenario="random", n_agents=n, max_steps=steps, dim=dim)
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
        cpu = np.full(len(states), np.inf)
        for _ in range(repeats):
            for i, state in enumerate(states):
                start, start_cpu = time.perf_counter(), time.thread_time()
                call(*state)
                replay[i] = min(replay[i], time.perf_counter() - start)
                cpu[i] = min(cpu[i], time.thread_time() - start_cpu)
            if np.median(replay) > 5e-3:
                break
        replay_ms, in_loop_ms = 1e3 * np.asarray(replay), 1e3 * np.asarray(in_loop)
        rows.append({
            "law": law, "engine": options.get("engine", "numpy") if "engine" in law_spec_fields(law)[1] else "-",
            "certificate": options.get("certificate", default_certificate(law))
            if "certificate" in law_spec_fields(law)[1] else "-",
            "n_agents": n, **({"dim": dim} if dim != 2 else {}),
            "median_ms": float(np.median(replay_ms)), "mean_ms": float(replay_ms.mean()),
            "cpu_median_ms": float(1e3 * np.median(cpu)), "cpu_mean_ms": float(1e3 * cpu.mean()),
            "per_vehicle_ms": float(np.median(replay_ms) / n), "in_loop_median_ms": float(np.median(in_loop_ms)),
            "in_loop_mean_ms": float(in_loop_ms.mean()), "mean_active": float(np.mean(active)), "repeats": repeats,
            "options": {key: value for key, value in options.items() if key != "engine"},
        })
    return rows
