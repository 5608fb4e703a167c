"""Issue 26: the robust law keeps the ground plane (docs/robust-law.md, "The ground plane"; docs/three-d.md).

The 3-D validation row random 200 on the ground (scenario_params ground=True: the box on the plane z = 0, its floor
d_min / 2 up), 120 s, seed 0, dt 0.01, 0.05 and 0.1 s, under robust (engine compiled) and bvc, both given the plane
z = 0 by Shield.for_config. Nominals: GoalSeeker, Pursuer, and a diver (a Pursuer pushed down: its nearest-neighbour
direction plus twice that downward, normalised), which flies the swarm into the ground. Counted from the actual
positions at every sample: pair violations (the env's metric), and ground violations, the vehicle-samples with a
centre below z = 0, with the lowest centre.

Usage: python docs/ground/ground.py [--out PATH] [--jobs J] [--laws robust,bvc] [--dts 0.05] (train.docs_scripts:
one JSON line per cell, and the rows with their provenance in --out).
"""
import sys
from dataclasses import dataclass

import numpy as np

from agents import Pursuer
from train import cli
from train.docs_scripts import ScriptArgs, run_script
from train.grid import Cell, Grid, rollout_cell

#: The nominals by tag: the cell's nominal spec (agents.make_policy), or None for the diver.
NOMINALS = {"goal": "goal", "pursuer": "pursuer", "diver": None}
LAWS = ("robust", "bvc")
DTS = (0.01, 0.05, 0.1)
T_SIM = 120.0  # s, the validation rows' episode length


class Diver:
    """A Pursuer pushed down: full authority toward the nearest observed neighbour plus twice that downward,
    normalised (action units, ``(..., 3)``); the nominal that would fly a swarm into the ground."""

    def __init__(self, dim: int = 3):
        self.pursuer = Pursuer(dim)

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        action = self.pursuer.act_array(observations) + np.array([0.0, 0.0, -2.0])
        return action / np.linalg.norm(action, axis=-1, keepdims=True)


@dataclass
class GroundArgs(ScriptArgs):
    """The script's arguments: which laws and control periods to run (default: all)."""

    laws: list = cli.list_arg(list(LAWS), item=str, what="laws", choices=list(LAWS), metavar="LAW",
                              help="the laws to run, comma-separated")
    dts: list = cli.list_arg(list(DTS), item=float, what="control periods", choices=list(DTS), metavar="DT",
                             help="the control periods to run, s, comma-separated")


def cells(args: GroundArgs) -> Grid:
    """The cells: law, then dt, then the nominal (tag ``case``: goal, pursuer or diver); robust on the compiled
    engine."""
    return Grid(tuple(cell.but(max_steps=int(round(T_SIM / cell.dt)), nominal=NOMINALS[cell.tags["case"]] or "pursuer",
                               law_options={"engine": "compiled"} if cell.law == "robust" else {})
                      for cell in Grid.product(Cell(scenario="random", n_agents=200, dim=3, seeds=(0,),
                                                    env={"scenario_params": {"ground": True}}),
                                               law=list(args.laws), dt=list(args.dts), case=list(NOMINALS))))


def run_cell(cell: Cell) -> dict:
    """One row: ``cell``'s law, dt and nominal; pair and ground violations counted from the actual positions."""
    policy = Diver(cell.dim) if NOMINALS[cell.tags["case"]] is None else None
    result = rollout_cell(cell, policy=policy, record=True)
    m, record = result.metrics, result.record
    altitude = record.positions[..., 2]  # (T + 1, B, N), every sample of the episode, the start included
    return dict(law=cell.law, dt=cell.dt, nominal=cell.tags["case"], steps=cell.max_steps,
                violations=m["violations"], min_separation=m["min_separation"],
                ground_violations=int((altitude < 0.0).sum()), lowest=float(altitude.min()),
                goals_reached=m["goals_reached"], deadlocked=m["deadlocked"],
                intervention_rate=m["intervention_rate"])


if __name__ == "__main__":
    sys.exit(run_script(__file__, run_cell, cells, description=__doc__, spec=GroundArgs))
