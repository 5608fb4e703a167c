"""The timed certificate against non-cooperative vehicles, beside the stopping certificate (docs/robust-law.md,
"Non-cooperative vehicles under the timed certificate").

The rows of docs/conditions/noncoop_rays.py with the law's non_cooperative option on (its cells, policies and
starts: the first k vehicles coast from a certified start, rest, or one pursues from rest; the others GoalSeekers,
exact states; seeds 0-19, dt 0.05 s, 1200 steps), each under certificate="stopping" and certificate="timed", on the
compiled engine (bit-identical to the numpy one).

Usage: python docs/conditions/noncoop_timed.py [--out PATH] [--jobs J] (train.docs_scripts: one JSON line per cell,
and the rows with their provenance in --out).
"""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from noncoop_rays import ROWS, Mixed  # noqa: E402  (the rows, policies and starts of that script)

from shield.testing import coasting_starts  # noqa: E402
from train.docs_scripts import run_script  # noqa: E402
from train.grid import Cell, Grid, rollout_cell  # noqa: E402

CERTIFICATES = [{"certificate": name, "law_options": {"certificate": name, "engine": "compiled"}}
                for name in ("stopping", "timed")]
CELLS = Grid(tuple(cell for cell in Grid.product(
    Cell(law="robust", seeds=tuple(range(20)), max_steps=1200),
    row=[{"scenario": scenario, "n_agents": n, "env": {"non_cooperative": k}} for scenario, n, k in ROWS],
    case=["coast", "rest", "pursuer"], certificate=CERTIFICATES)
    if not (cell.tags["case"] == "pursuer" and cell.env["non_cooperative"] > 1)))


def run_cell(cell: Cell) -> dict:
    """One row: ``cell``'s scenario, N, k non-cooperative vehicles, case and certificate, over its seeds (the starts
    of docs/conditions/noncoop_rays.py: the same generator seeds)."""
    scenario, n, k, case = cell.scenario, cell.n_agents, cell.env["non_cooperative"], cell.tags["case"]
    config = cell.config()
    reset = coasting_starts(config, list(cell.seeds), np.random.default_rng(n * 10 + k)) if case == "coast" else None
    m = rollout_cell(cell, policy=Mixed(config, case), reset_options=reset).metrics
    return dict(scenario=scenario, n=n, non_cooperative=k, case=case, certificate=cell.tags["certificate"],
                violations=m["violations"], episodes_with_violation=m["episodes_with_violation"],
                min_separation=m["min_separation"], goals_reached=m["goals_reached"],
                intervention_rate=m["intervention_rate"], mean_correction=m.get("mean_correction"),
                deadlocked=m.get("deadlocked"), certified_start=m["certified_start"])


if __name__ == "__main__":
    sys.exit(run_script(__file__, run_cell, lambda args: CELLS, description=__doc__))
