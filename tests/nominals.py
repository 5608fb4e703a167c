"""Nominal policies and the episode loop shared by the tests of non-cooperative vehicles (not a test module)."""

from __future__ import annotations

import numpy as np

from agents import GoalSeeker
from ca_env.core import SwarmCore
from shield import Shield
from shield.testing import same_outputs


class Coasting:
    """GoalSeeker for the cooperative vehicles; the non-cooperative ones fly a constant velocity (zero input)."""

    def __init__(self, config):
        self.seeker, self.free = GoalSeeker.for_config(config), config.non_cooperative_mask

    def act_array(self, observations):
        actions = self.seeker.act_array(observations)
        actions[..., self.free, :] = 0.0
        return actions


def coasting_on_both_engines(config, seeds, reset, steps: int, fields=("accelerations", "active", "engaged",
                                                                       "threats"), **options):
    """Run ``robust`` (``options``) on both engines over the same batched episodes (one row per seed, started from
    ``reset``), the non-cooperative vehicles coasting (:class:`Coasting`), and check that the engines' outputs
    (``fields``, :func:`shield.testing.same_outputs`) and the trajectories are identical at every step.

    Returns:
        (engaged vehicle-steps, the closest any pair came at the samples in m, the lowest altitude of a
        cooperative vehicle in m, or None in the plane).
    """
    cores, shields = [], []
    for engine in ("numpy", "compiled"):
        core = SwarmCore(config, batch_size=len(seeds))
        core.reset(seeds=seeds, options=reset)
        cores.append(core)
        shields.append(Shield.for_config("robust", config, engine=engine, **options))
    assert shields[1].options["non_cooperative"] is not None
    policy = Coasting(config)
    cooperative = ~config.non_cooperative_mask
    engaged, closest, lowest = 0, np.inf, np.inf
    off_diagonal = ~np.eye(config.n_agents, dtype=bool)
    for _ in range(steps):
        results = [[shield(core.positions, core.velocities,
                           core.commanded_accelerations(policy.act_array(core.observe())), core.a_max)]
                   for core, shield in zip(cores, shields)]
        engaged += same_outputs(*results, fields=fields)
        for core, result in zip(cores, results):
            core.step(result[0].accelerations)
        np.testing.assert_array_equal(cores[0].positions, cores[1].positions)
        gaps = np.linalg.norm(cores[0].positions[:, :, None] - cores[0].positions[:, None], axis=-1)
        closest = min(closest, float(gaps[:, off_diagonal].min()))
        if config.dim == 3:
            lowest = min(lowest, float(cores[0].positions[:, cooperative, 2].min()))
    return engaged, closest, (lowest if config.dim == 3 else None)
