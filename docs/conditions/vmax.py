"""Issue 11: v_max in the dynamics. robust law (compensated where conditions are on), GoalSeeker nominal,
v_max = 1.0 m/s, dt 0.05, 2400 steps, seeds 0-4 in one batch; max speed over every vehicle and step, violations.

The crossing scenario starts its two vehicles at scenario_params speed_0 = speed_1 = v_max (its default, 3 m/s, is
above the limit, which reset refuses).

Usage: python docs/conditions/vmax.py [--scenarios NAME,...] [--out PATH] [--jobs J] (train.docs_scripts: one JSON
line per cell, and the rows with their provenance in --out)."""
import sys
from dataclasses import dataclass

import numpy as np

from agents import make_policy
from ca_env.comms import CONDITION_PRESETS
from ca_env.core import SwarmCore
from ca_env.episode import check_starts, shielded_step
from shield import Shield
from train import cli
from train.docs_scripts import ScriptArgs, run_script
from train.grid import Cell, Grid

#: The speed limit of every cell, m/s.
V_MAX = 1.0
#: The scenarios and N of the rows; crossing starts at the limit (its default start speed is 3 m/s).
ROWS = [{"scenario": "crossing", "n_agents": 2,
         "env": {"v_max": V_MAX, "scenario_params": {"speed_0": V_MAX, "speed_1": V_MAX}}},
        {"scenario": "random", "n_agents": 8}, {"scenario": "antipodal", "n_agents": 8},
        {"scenario": "antipodal", "n_agents": 32}]
CONDITIONS = {"perfect": {}, "starmac": CONDITION_PRESETS["starmac"]}
#: The link axis: each named set of conditions (its name the row's "conditions").
LINKS = [{"link": name, "conditions": conditions} for name, conditions in CONDITIONS.items()]
CELLS = Grid.product(Cell(law="robust", seeds=tuple(range(5)), max_steps=2400, env={"v_max": V_MAX}),
                     row=ROWS, link=LINKS)


@dataclass
class VmaxArgs(ScriptArgs):
    """The flags of this script beside ScriptArgs'."""

    scenarios: list[str] | None = cli.list_arg(None, item=str, what="scenarios",
                                               choices=list(dict.fromkeys(r["scenario"] for r in ROWS)),
                                               metavar="NAME,...", flag="--scenarios",
                                               help="run only the rows of these scenarios (default: every row)")


def cells(args: VmaxArgs) -> Grid:
    """:data:`CELLS`, or those of ``--scenarios``, in the same order."""
    if args.scenarios is None:
        return CELLS
    return Grid(tuple(c for c in CELLS if c.scenario in args.scenarios))


def run_cell(cell: Cell) -> dict:
    """One row: ``cell``'s scenario, N and conditions, its seeds in one batch, until every episode ended."""
    seeds = list(cell.seeds)
    config = cell.config()
    core = SwarmCore(config, len(seeds))
    core.reset(seeds=seeds)
    shield = Shield.for_config(cell.law, config, **cell.shield_options())
    certified = bool(check_starts(core, shield).all())
    policy = make_policy("goal", config, seed=0)
    obs = core.observe()
    top, violations, min_sep, alive = 0.0, 0, np.inf, np.ones(len(seeds), bool)
    for _ in range(config.max_steps):
        t = shielded_step(core, policy.act_array(obs), shield)
        obs = t.output.observations
        top = max(top, float(np.linalg.norm(core.velocities, axis=-1)[alive].max()))
        violations += int(t.output.violating_pairs[alive].sum())
        min_sep = min(min_sep, float(t.output.min_separation[alive].min()))
        alive &= ~(t.output.terminated | t.output.truncated)
        if not alive.any():
            break
    return dict(scenario=cell.scenario, n=cell.n_agents, conditions=cell.tags["link"], v_max=config.v_max, max_speed=top,
                violations=violations, min_separation=min_sep, goals=float(core.reached.mean()),
                certified_start=certified)


if __name__ == "__main__":
    sys.exit(run_script(__file__, run_cell, cells, description=__doc__, spec=VmaxArgs))
