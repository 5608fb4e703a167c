"""Issue 26: the robust law's 3-D options on the 3-D validation rows (docs/three-d.md, "Non-cooperative vehicles and a
vertical speed limit on the 3-D rows").

The rows of docs/three-d.md's table (antipodal 8, 32 and 128 on the sphere, random 200 in a box, the stacked rings 48),
one episode each (seed 0), 120 s (antipodal 128: 240 s), perfect information, robust on the compiled engine. Parts:

* ``vmax``: the env limits the speed to the cylinder |v_xy| <= v_max = 3 m/s, |v_z| <= v_max_z = 1.5 m/s (the rings,
  which start at 4 m/s: 4 and 2 m/s; the law certifies under it: Shield.for_config gives it v_max_z); GoalSeeker and
  Pursuer nominals.
* ``noncoop``: quad_0 is non-cooperative (EnvConfig.non_cooperative = 1) and the others run the law with GoalSeeker
  nominals, the law given the mask (Shield.for_config's default). Cases, as docs/conditions/noncoop_rays.py has them
  in the plane: "coast", quad_0 flies a constant velocity drawn on the sphere (speed 0.5-2 m/s, redrawn until the
  start meets shield.robust.certified_start with the mask: the claim's case); "rest", quad_0 stays at rest (a static
  obstacle; also the claim's case); in both the others start at rest at the scene's positions (the rings too, which
  otherwise start at 4 m/s); "pursuer", quad_0 is a Pursuer from the scene's start (no guarantee).

Counted from the actual positions at every sample (the env's metric): violations and the minimum separation; the
largest |v_z| and |v_xy| flown (part vmax), from the recorded velocities; the closest the non-cooperative vehicle came
to a cooperative one (part noncoop).

Usage: python docs/three-d/rows.py [--out PATH] [--jobs J] [--parts vmax,noncoop] [--dts 0.05,0.1]
(train.docs_scripts: one JSON line per cell, and the rows with their provenance in --out).
"""
import sys
from dataclasses import dataclass

import numpy as np

from agents import GoalSeeker, Pursuer
from shield.testing import coasting_starts
from train import cli
from train.docs_scripts import ScriptArgs, run_script
from train.grid import Cell, Grid, rollout_cell

ROWS = (("antipodal8", "antipodal", 8), ("antipodal32", "antipodal", 32), ("antipodal128", "antipodal", 128),
        ("random200", "random", 200), ("rings48", "rings", 48))
T_SIM = {"antipodal128": 240.0}  # s; the others 120 s, as the validation rows (train.validation_settings)
PARTS = ("vmax", "noncoop")
DTS = (0.05, 0.1)
#: m/s, v_max across, by row: GoalSeeker's cruise speed (3 m/s), and for the rings their start speed (4 m/s, which
#: the env refuses above v_max); v_max_z is half of it.
V_MAX = {"rings48": 4.0}
V_MAX_DEFAULT = 3.0
CASES = ("coast", "rest", "pursuer")


class Mixed:
    """GoalSeeker for the cooperative vehicles; the non-cooperative ones coast (zero input) or pursue."""

    def __init__(self, config, case):
        self.seeker, self.pursuer, self.case = GoalSeeker.for_config(config), Pursuer(config.dim), case
        self.free = config.non_cooperative_mask

    def act_array(self, observations):
        actions = self.seeker.act_array(observations)
        chase = self.pursuer.act_array(observations)[..., self.free, :] if self.case == "pursuer" else 0.0
        actions[..., self.free, :] = chase
        return actions


@dataclass
class RowsArgs(ScriptArgs):
    """The script's arguments: which parts and control periods to run (default: all)."""

    parts: list = cli.list_arg(list(PARTS), item=str, what="parts", choices=list(PARTS), metavar="PART",
                               help="the parts to run, comma-separated")
    dts: list = cli.list_arg(list(DTS), item=float, what="control periods", choices=list(DTS), metavar="DT",
                             help="the control periods to run, s, comma-separated")


def cells(args: RowsArgs) -> Grid:
    """The cells: part, then dt, then row, then the nominal (vmax) or the case (noncoop)."""
    out = []
    for part in args.parts:
        for dt in args.dts:
            for row, scenario, n in ROWS:
                base = Cell(law="robust", scenario=scenario, n_agents=n, dim=3, dt=dt, seeds=(0,),
                            max_steps=int(round(T_SIM.get(row, 120.0) / dt)), law_options={"engine": "compiled"})
                if part == "vmax":
                    v_max = V_MAX.get(row, V_MAX_DEFAULT)
                    out += [base.but(nominal=nominal, env={"v_max": v_max, "v_max_z": v_max / 2.0},
                                     tags={"part": part, "row": row, "case": nominal}) for nominal in ("goal", "pursuer")]
                else:
                    out += [base.but(env={"non_cooperative": 1}, tags={"part": part, "row": row, "case": case})
                            for case in CASES]
    return Grid(tuple(out))


def run_cell(cell: Cell) -> dict:
    """One row: ``cell``'s part, row, dt and nominal or case; counted from the actual positions."""
    part, case = cell.tags["part"], cell.tags["case"]
    config = cell.config()
    reset = policy = None
    if part == "noncoop":
        policy = Mixed(config, case)
        if case in ("coast", "rest"):  # the scene's positions, every vehicle at rest but a coasting quad_0
            reset = coasting_starts(config, list(cell.seeds), np.random.default_rng(cell.n_agents),
                                    moving=case == "coast")
    result = rollout_cell(cell, policy=policy, record=True, reset_options=reset)
    m, v = result.metrics, result.record.velocities
    row = dict(part=part, row=cell.tags["row"], dt=cell.dt, case=case, steps=cell.max_steps,
               violations=m["violations"], min_separation=m["min_separation"], goals_reached=m["goals_reached"],
               deadlocked=m["deadlocked"], intervention_rate=m["intervention_rate"],
               mean_correction=m["mean_correction"], certified_start=m["certified_start"])
    if part == "noncoop":  # how close the non-cooperative vehicle came to a cooperative one, m (no ellipsoid here)
        free, positions = config.non_cooperative_mask, result.record.positions
        gaps = np.linalg.norm(positions[..., free, None, :] - positions[..., None, ~free, :], axis=-1)
        row.update(closest_to_non_cooperative=float(gaps.min()))
    if part == "vmax":
        row.update(v_max=config.v_max, v_max_z=config.v_max_z, top_v_z=float(np.abs(v[..., 2]).max()),
                   top_v_xy=float(np.hypot(v[..., 0], v[..., 1]).max()), top_speed=float(np.linalg.norm(v, axis=-1).max()))
    return row


if __name__ == "__main__":
    sys.exit(run_script(__file__, run_cell, cells, description=__doc__, spec=RowsArgs))
