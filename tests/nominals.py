"""Nominal policies and the two-engine episode loops shared by the tests (not a test module)."""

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


def in_lockstep(cores, shields, policy, steps: int, then: int = 0, views: bool = False):
    """Fly each core under its shield with ``policy``'s nominal, the shields' outputs (shield.testing.same_outputs)
    and the cores' positions checked identical at every step; after ``steps`` steps only the last core and shield go
    on, for ``then`` more. ``views``: the shields decide on each core's received views, else on exact states.

    Yields:
        After each step, the first shield's result and the first core (the last one for the ``then`` steps).
    """
    for step in range(steps + then):
        if step == steps:
            cores, shields = cores[-1:], shields[-1:]
        results = []
        for core, shield in zip(cores, shields):
            nominal = core.commanded_accelerations(policy.act_array(core.observe()))
            results.append(shield.filter_view(core.received_view(), nominal, core.a_max) if views
                           else shield(core.positions, core.velocities, nominal, core.a_max))
        if len(results) > 1:
            same_outputs(results[:1], results[1:])
        for core, result in zip(cores, results):
            core.step(result.accelerations)
        for core in cores[1:]:
            np.testing.assert_array_equal(cores[0].positions, core.positions)
        yield results[0], cores[0]
