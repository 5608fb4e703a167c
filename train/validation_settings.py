"""The validation suite's rows, targets and sizes: :func:`settings` and the tables it draws on.

:mod:`train.validate` runs the suite with them and re-exports every name here;
:mod:`train.validation_report` renders its report against them. Kept apart from
:mod:`train.validate` so that the report does not import the module that calls it.
"""

from __future__ import annotations

from typing import Any

from shield import LAWS
from shield.filter import PEER_LAWS

NOMINALS = ("goal", "pursuer")
NOMINAL_NAMES = {"goal": "GoalSeeker", "pursuer": "Pursuer"}
#: (row id, scenario, N); ROW_T_SIM gives rows that need a longer episode than T_sim.
ROWS = (
    ("crossing2", "crossing", 2),
    ("random8", "random", 8),
    ("antipodal8", "antipodal", 8),
    ("antipodal32", "antipodal", 32),
    ("antipodal64", "antipodal", 64),
    ("antipodal128", "antipodal", 128),
    ("random200", "random", 200),
    ("rings48", "rings", 48),
    ("converging_ring64", "converging_ring", 64),
    ("line6", "line", 6),
)
QUICK_ROWS = ("crossing2", "random8", "antipodal8", "line6")
#: 128 vehicles on a 61 m circle need about 45 s unobstructed and far longer through the
#: crowd in the middle, so that row gets twice the common episode length.
ROW_T_SIM = {"antipodal128": 240.0}
DTS = (0.01, 0.05, 0.1)
GOAL_TARGET = 0.95
GOAL_TARGET_SCENARIOS = ("crossing", "random", "antipodal")
AVOID_CASES = ((2.0, 1.7), (2.0, 3.4), (1.0, 1.7), (3.0, 0.8))
PAPER_TABLE_I = {  # ms per vehicle, Matlab, one core of a 2.16 GHz Core Duo (docs/paper-notes.md section 7)
    "two-vehicle": {2: 0.23},
    "many-vehicle": {2: 0.16, 8: 0.41, 32: 1.6, 64: 3.6, 100: 4.6, 200: 9.2},
}
BENCH_SIZES = (2, 8, 32, 64, 100, 200, 1000)


def settings(quick: bool, seed: int, jobs: int, t_sim: float | None = None, t_sim_fine: float | None = None,
             dim: int = 2) -> dict[str, Any]:
    """Every size the suite uses, for ``quick`` or full mode; ``dim``: the vehicles' dimension D of the table's
    rows (``EnvConfig.dim``, 2 or 3)."""
    if quick:
        s = dict(avoid_states=100, mc_encounters=200, mc_time=20.0, rows=list(QUICK_ROWS), dts=[0.05],
                 t_sim=10.0, t_sim_fine=10.0, bench_sizes=[2, 8, 32], bench_steps=20)
    else:
        s = dict(avoid_states=2000, mc_encounters=10000, mc_time=40.0, rows=[r[0] for r in ROWS], dts=list(DTS),
                 t_sim=120.0, t_sim_fine=120.0, bench_sizes=list(BENCH_SIZES), bench_steps=100)
    if t_sim is not None:
        s["t_sim"] = float(t_sim)
    if t_sim_fine is not None:
        s["t_sim_fine"] = float(t_sim_fine)
    s.update(quick=quick, seed=seed, jobs=jobs, laws=[law for law in LAWS if law not in PEER_LAWS], nominals=list(NOMINALS),
             mc_dt=0.05, d_min=2.0, a_max=1.7, conditions={}, compensate=True, dim=int(dim))
    return s
