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
from shield.testing import coasting_starts
from train.docs_scripts import run_script
from train.grid import Cell, Grid, rollout_cell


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
#: option "on": the law's default (the mask passed); "off": every neighbour treated as cooperative.
OPTIONS = [{"option": "on"}, {"option": "off", "law_options": {"non_cooperative": None}}]
CELLS = Grid(tuple(cell for cell in Grid.product(
    Cell(law="robust", seeds=tuple(range(20)), max_steps=1200),
    row=[{"scenario": scenario, "n_agents": n, "env": {"non_cooperative": k}} for scenario, n, k in ROWS],
    case=["coast", "rest", "pursuer"], option=OPTIONS)
    if not (cell.tags["case"] == "pursuer" and cell.env["non_cooperative"] > 1)))


def run_cell(cell: Cell) -> dict:
    """One row: ``cell``'s scenario, N, k non-cooperative vehicles, case and option, over its seeds."""
    scenario, n, k, case = cell.scenario, cell.n_agents, cell.env["non_cooperative"], cell.tags["case"]
    config = cell.config()
    reset = coasting_starts(config, list(cell.seeds), np.random.default_rng(n * 10 + k)) if case == "coast" else None
    m = rollout_cell(cell, policy=Mixed(config, case), reset_options=reset).metrics
    return dict(scenario=scenario, n=n, non_cooperative=k, case=case, option=cell.tags["option"],
                violations=m["violations"], episodes_with_violation=m["episodes_with_violation"],
                min_separation=m["min_separation"], goals_reached=m["goals_reached"],
                intervention_rate=m["intervention_rate"], certified_start=m["certified_start"])


if __name__ == "__main__":
    sys.exit(run_script(__file__, run_cell, lambda args: CELLS, description=__doc__))
