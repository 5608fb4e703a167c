"""Issue 11: the robust law's non_cooperative option (docs/robust-law.md, "Non-cooperative vehicles").

The first k vehicles (EnvConfig.non_cooperative=k) fly their nominal unshielded; the others run the robust
law (GoalSeeker nominals), exact states. Case "coast": the non-cooperative vehicles fly a constant velocity
(zero nominal) from a start velocity drawn at random (speed 0.5-2 m/s, seeded per row) until the start meets
the invariant (shield.robust.certified_start with the mask; the claim's condition), or from rest ("rest");
case "pursuer": quad_0 is a Pursuer (full acceleration at its nearest neighbour; no guarantee), from rest.
Each case with the option on (Shield.for_config's default) and off (non_cooperative=None: every neighbour
treated as cooperative). Seeds 0-19, dt 0.05 s, 1200 steps (60 s).

Usage: python docs/conditions/noncoop_rays.py [--out PATH] [--jobs J] (train.docs_scripts: one JSON line per cell,
and the rows with their provenance in --out).
"""
import sys

import numpy as np

from agents import GoalSeeker, Pursuer
from ca_env.config import EnvConfig
from shield.testing import coasting_starts
from train.docs_scripts import run_script
from train.rollout import rollout


class Mixed:
    """GoalSeeker for the cooperative vehicles; the non-cooperative ones coast (zero input) or pursue."""

    def __init__(self, config, case):
        self.seeker, self.pursuer, self.case = GoalSeeker.for_config(config), Pursuer(), case
        self.free = config.non_cooperative_mask

    def act_array(self, observations):
        actions = self.seeker.act_array(observations)
        actions[..., self.free, :] = self.pursuer.act_array(observations)[..., self.free, :] if self.case == "pursuer" else 0.0
        return actions


ROWS = [("crossing", 2, 1), ("random", 8, 1), ("random", 8, 2), ("antipodal", 8, 1), ("antipodal", 8, 2),
        ("antipodal", 32, 1), ("antipodal", 32, 2)]
CELLS = [dict(scenario=scenario, n=n, non_cooperative=k, case=case, option=option, seeds=list(range(20)),
              max_steps=1200)
         for scenario, n, k in ROWS for case in ("coast", "rest", "pursuer") if not (case == "pursuer" and k > 1)
         for option in ("on", "off")]


def run_cell(cell: dict) -> dict:
    """One row: ``cell``'s scenario, N, k non-cooperative vehicles, case and option, over its seeds."""
    scenario, n, k, case, seeds = cell["scenario"], cell["n"], cell["non_cooperative"], cell["case"], cell["seeds"]
    config = EnvConfig(scenario=scenario, n_agents=n, dt=0.05, max_steps=cell["max_steps"], start_check="off",
                       non_cooperative=k)
    reset = coasting_starts(config, seeds, np.random.default_rng(n * 10 + k)) if case == "coast" else None
    r = rollout(config, Mixed(config, case), seeds, law="robust", reset_options=reset,
                shield_options={} if cell["option"] == "on" else {"non_cooperative": None})
    m = r.metrics
    return dict(scenario=scenario, n=n, non_cooperative=k, case=case, option=cell["option"],
                violations=m["violations"], episodes_with_violation=m["episodes_with_violation"],
                min_separation=m["min_separation"], goals_reached=m["goals_reached"],
                intervention_rate=m["intervention_rate"], certified_start=m["certified_start"])


if __name__ == "__main__":
    sys.exit(run_script(__file__, run_cell, lambda args: CELLS, description=__doc__))
