"""Issue 11: non-cooperative vehicles. Vehicle quad_0 flies its nominal without a shield (EnvConfig.non_cooperative=1);
the others run the robust law (compensated where conditions are on). Case A: quad_0 a GoalSeeker (its nominal course),
case B: quad_0 a Pursuer (full acceleration at its nearest neighbour), the others GoalSeekers. Seeds 0-4, dt 0.05, 120 s.

Usage: python docs/conditions/noncoop.py [--out PATH] [--jobs J] (train.docs_scripts: one JSON line per cell, and
the rows with their provenance in --out)."""
import sys

from agents import GoalSeeker, Pursuer
from ca_env.comms import CONDITION_PRESETS
from ca_env.config import EnvConfig
from train.docs_scripts import run_script
from train.rollout import rollout

CONDITIONS = {"perfect": {}, "starmac": CONDITION_PRESETS["starmac"]}
ROWS = [("crossing", 2), ("random", 8), ("antipodal", 8), ("antipodal", 32)]
CELLS = [dict(scenario=scenario, n=n, conditions=name, quad_0=case, seeds=list(range(5)), max_steps=2400)
         for scenario, n in ROWS for name in CONDITIONS for case in ("goal", "pursuer")]


class Mixed:
    """GoalSeekers; with ``case == "pursuer"`` quad_0 a Pursuer."""

    def __init__(self, config, case):
        self.seeker, self.pursuer, self.case = GoalSeeker.for_config(config), Pursuer(), case

    def act_array(self, observations):
        actions = self.seeker.act_array(observations)
        if self.case == "pursuer":
            actions[:, 0] = self.pursuer.act_array(observations)[:, 0]
        return actions


def run_cell(cell: dict) -> dict:
    """One row: ``cell``'s scenario, N, conditions and quad_0, over its seeds."""
    config = EnvConfig(scenario=cell["scenario"], n_agents=cell["n"], dt=0.05, max_steps=cell["max_steps"],
                       start_check="off", non_cooperative=1, **CONDITIONS[cell["conditions"]])
    # non_cooperative=None: every neighbour treated as cooperative, the law these figures were measured
    # with (Shield.for_config now passes the mask with exact states: docs/conditions/noncoop_rays.py).
    m = rollout(config, Mixed(config, cell["quad_0"]), cell["seeds"], law="robust",
                shield_options={"non_cooperative": None}).metrics
    return dict(scenario=cell["scenario"], n=cell["n"], conditions=cell["conditions"], quad_0=cell["quad_0"],
                violations=m["violations"], episodes_with_violation=m["episodes_with_violation"],
                min_separation=m["min_separation"], goals_reached=m["goals_reached"],
                intervention_rate=m["intervention_rate"], certified_start=m["certified_start"])


if __name__ == "__main__":
    sys.exit(run_script(__file__, run_cell, lambda args: CELLS, description=__doc__))
