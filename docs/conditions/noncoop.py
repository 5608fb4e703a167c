"""Issue 11: non-cooperative vehicles. Vehicle quad_0 flies its nominal without a shield (EnvConfig.non_cooperative=1);
the others run the robust law (compensated where conditions are on). Case A: quad_0 a GoalSeeker (its nominal course),
case B: quad_0 a Pursuer (full acceleration at its nearest neighbour), the others GoalSeekers. Seeds 0-4, dt 0.05, 120 s.

Usage: python docs/conditions/noncoop.py [--out PATH] [--jobs J] (train.docs_scripts: one JSON line per cell, and
the rows with their provenance in --out)."""
import sys

from agents import GoalSeeker, Pursuer
from ca_env.comms import CONDITION_PRESETS
from train.docs_scripts import run_script
from train.grid import Cell, Grid, rollout_cell

CONDITIONS = {"perfect": {}, "starmac": CONDITION_PRESETS["starmac"]}
ROWS = [("crossing", 2), ("random", 8), ("antipodal", 8), ("antipodal", 32)]
# non_cooperative=None (the law's option): every neighbour treated as cooperative, the law these figures were
# measured with (Shield.for_config now passes the mask with exact states: docs/conditions/noncoop_rays.py).
CELLS = Grid.product(Cell(law="robust", seeds=tuple(range(5)), max_steps=2400, env={"non_cooperative": 1},
                          law_options={"non_cooperative": None}),
                     row=[{"scenario": scenario, "n_agents": n} for scenario, n in ROWS],
                     link=[{"link": name, "conditions": conditions} for name, conditions in CONDITIONS.items()],
                     quad_0=["goal", "pursuer"])


class Mixed:
    """GoalSeekers; with ``case == "pursuer"`` quad_0 a Pursuer."""

    def __init__(self, config, case):
        self.seeker, self.pursuer, self.case = GoalSeeker.for_config(config), Pursuer(), case

    def act_array(self, observations):
        actions = self.seeker.act_array(observations)
        if self.case == "pursuer":
            actions[:, 0] = self.pursuer.act_array(observations)[:, 0]
        return actions


def run_cell(cell: Cell) -> dict:
    """One row: ``cell``'s scenario, N, conditions and quad_0, over its seeds."""
    m = rollout_cell(cell, policy=Mixed(cell.config(), cell.tags["quad_0"])).metrics
    return dict(scenario=cell.scenario, n=cell.n_agents, conditions=cell.tags["link"], quad_0=cell.tags["quad_0"],
                violations=m["violations"], episodes_with_violation=m["episodes_with_violation"],
                min_separation=m["min_separation"], goals_reached=m["goals_reached"],
                intervention_rate=m["intervention_rate"], certified_start=m["certified_start"])


if __name__ == "__main__":
    sys.exit(run_script(__file__, run_cell, lambda args: CELLS, description=__doc__))
