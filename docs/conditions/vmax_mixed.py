"""Issue 11: mixed per-vehicle v_max (heterogeneous fleets). robust law (compensated where conditions are on),
GoalSeeker nominal, v_max_i = (0.5, 1.0, 1.5, 2.5)[i % 4] m/s and a_max_i = (1.0, 1.7, 2.5)[i % 3] m/s^2,
dt 0.05, 2400 steps, seeds 0-9 in one batch; each vehicle's largest speed over its own limit, violations.

Usage: python docs/conditions/vmax_mixed.py [--out PATH] [--jobs J] (train.docs_scripts: one JSON line per cell,
and the rows with their provenance in --out)."""
import sys

import numpy as np

from agents import make_policy
from ca_env.comms import CONDITION_PRESETS
from ca_env.core import SwarmCore
from ca_env.episode import check_starts, shielded_step
from shield import Shield
from shield.robust import compensated_claim
from train.docs_scripts import run_script
from train.grid import Cell, Grid

CONDITIONS = {"perfect": {}, "starmac": CONDITION_PRESETS["starmac"]}
#: The link axis: each named set of conditions (its name the row's "conditions").
LINKS = [{"link": name, "conditions": conditions} for name, conditions in CONDITIONS.items()]


def fleet(scenario: str, n: int) -> dict:
    """A row of N vehicles with the per-vehicle limits v_max_i and a_max_i of the module docstring."""
    return {"scenario": scenario, "n_agents": n, "env": {"v_max": tuple((0.5, 1.0, 1.5, 2.5)[i % 4] for i in range(n)),
                                                         "a_max": tuple((1.0, 1.7, 2.5)[i % 3] for i in range(n))}}


CELLS = Grid.product(Cell(law="robust", seeds=tuple(range(10)), max_steps=2400),
                     row=[fleet(scenario, n) for scenario, n in [("random", 8), ("antipodal", 8), ("antipodal", 32)]],
                     link=LINKS)


def run_cell(cell: Cell) -> dict:
    """One row: ``cell``'s scenario, N and conditions, its seeds in one batch, until every episode ended."""
    n, seeds = cell.n_agents, list(cell.seeds)
    limits = cell.env["v_max"]
    config = cell.config()
    core = SwarmCore(config, len(seeds))
    core.reset(seeds=seeds)
    shield = Shield.for_config(cell.law, config, **cell.shield_options())
    certified = bool(check_starts(core, shield).all())
    policy = make_policy("goal", config, seed=0)
    obs = core.observe()
    violations, min_sep, alive = 0, np.inf, np.ones(len(seeds), bool)
    top = np.zeros(n)
    for _ in range(config.max_steps):
        t = shielded_step(core, policy.act_array(obs), shield)
        obs = t.output.observations
        speeds = np.linalg.norm(core.velocities, axis=-1)[alive]
        top = np.maximum(top, speeds.max(axis=0))
        violations += int(t.output.violating_pairs[alive].sum())
        min_sep = min(min_sep, float(t.output.min_separation[alive].min()))
        alive &= ~(t.output.terminated | t.output.truncated)
        if not alive.any():
            break
    ratio = float((top / np.array(limits)).max())
    fastest = {str(v): float(top[np.array(limits) == v].max()) for v in sorted(set(limits))}
    return dict(scenario=cell.scenario, n=n, conditions=cell.tags["link"], seeds=seeds,
                max_speed_over_own_limit=ratio, max_speed_by_limit=fastest, violations=violations,
                min_separation=min_sep, goals=float(core.reached.mean()), certified_start=certified,
                claim=compensated_claim(config))


if __name__ == "__main__":
    sys.exit(run_script(__file__, run_cell, lambda args: CELLS, description=__doc__))
