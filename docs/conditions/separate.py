"""Issue 11: the robust option separate against the default. STARMAC-like conditions, compensated, one batch of seeds.

Usage: python docs/conditions/separate.py [--rows SCENARIO:N:NOMINAL,...] [--steps STEPS] [--seeds LIST] [--out PATH]
[--jobs J] (train.docs_scripts: one JSON line per cell, and the rows with their provenance in --out). Rows of
docs/conditions.md: --rows antipodal:8:goal,random:8:goal,crossing:2:goal --steps 1200 --seeds 0,1,2 and
--rows antipodal:32:goal,rings:48:goal,random:8:pursuer,antipodal:8:pursuer,converging_ring:64:goal --steps 2400
--seeds 0,1,2"""
import sys
import time
from dataclasses import dataclass

from agents import make_policy
from ca_env.comms import CONDITION_PRESETS
from train import cli
from train.docs_scripts import ScriptArgs, run_script
from train.grid import Cell, Grid, rollout_cell


@dataclass
class SeparateArgs(ScriptArgs):
    """The flags of this script beside ScriptArgs'."""

    rows: list[str] = cli.list_arg(["antipodal:8:goal", "random:8:goal", "crossing:2:goal"], item=str,
                                   what="SCENARIO:N:NOMINAL rows", metavar="ROWS", flag="--rows",
                                   help="comma-separated rows, each SCENARIO:N:NOMINAL")
    steps: int = cli.arg(1200, type=cli.positive_int, metavar="STEPS", help="EnvConfig.max_steps of every episode")
    seeds: list[int] = cli.arg(factory=lambda: [0, 1, 2], type=cli.seed_list_type, metavar="LIST",
                               help="the seeds, one batch per row")


def cells(args: SeparateArgs) -> Grid:
    """Each row of ``--rows`` with separate off, then on; ``ValueError`` naming ``--rows`` for a malformed row."""
    rows = []
    for row in args.rows:
        parts = row.split(":")
        if len(parts) != 3 or not parts[1].isdigit() or int(parts[1]) < 2:
            raise ValueError(f"argument --rows: expected SCENARIO:N:NOMINAL with N >= 2, got {row!r}")
        rows.append({"scenario": parts[0], "n_agents": int(parts[1]), "nominal": parts[2]})
    # start_check None: EnvConfig's default, as these rows were measured.
    base = Cell(law="robust", max_steps=args.steps, seeds=tuple(args.seeds), start_check=None,
                conditions=CONDITION_PRESETS["starmac"])
    return Grid.product(base, row=rows, separate=[{"separate": s, "law_options": {"separate": s}} for s in (False, True)])


def run_cell(cell: Cell) -> dict:
    """One row: ``cell``'s scenario, N and nominal under the STARMAC conditions, separate as the cell says."""
    start = time.time()
    m = rollout_cell(cell, policy=make_policy(cell.nominal, cell.config(), seed=0)).metrics
    return dict(scenario=cell.scenario, n=cell.n_agents, nominal=cell.nominal, separate=cell.tags["separate"],
                seeds=list(cell.seeds), steps=cell.max_steps, violations=m["violations"],
                min_separation=round(m["min_separation"], 4), goals=m["goals_reached"],
                intervention=round(m["intervention_rate"], 3), certified=m["certified_start"],
                s=round(time.time() - start, 1))


if __name__ == "__main__":
    sys.exit(run_script(__file__, run_cell, cells, description=__doc__, spec=SeparateArgs))
