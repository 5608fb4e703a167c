"""``ca-validate``: regenerate the shield validation suite with one command.

    ca-validate --out docs                   # the standard suite -> docs/validation.md + docs/validation.json
    ca-validate --preset quick --out /tmp/v  # tiny sizes (tests)
    ca-validate --report-only                # rebuild results/validation/validation.md from its validation.json
    ca-validate --dim 3 --sections 3 --shield none,cbf,bvc   # the table in 3-D (a planar law's rows: n/a)

Sections:

1. the two-vehicle avoid set (``shield.two_vehicle.in_avoid_set``) against the brute-force
   reference on random relative states;
2. Monte Carlo of batched two-vehicle encounters under law ``"two-vehicle"``;
3. the scenario table: every law x scenario x dt x nominal controller, one episode each;
4. compute time of the shield laws beside the paper's Table I.

``validation.json`` is rewritten as every task finishes, so an interrupted run keeps what it
did; the markdown is written at the end (or with ``--report-only`` from the JSON).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from shield.registry import check_law_dim, claims_safety
from train import cli
from train.grid import Cell, Grid, rollout_cell, run_grid, steps_for
from train.seeds import checked_seeds
from train.provenance import provenance as made_by

# The suite's rows, targets and settings live in train.validation_settings (re-exported here).
from train.validation_settings import (  # noqa: F401
    AVOID_CASES, BENCH_SIZES, DTS, GOAL_TARGET, GOAL_TARGET_SCENARIOS, NOMINAL_NAMES, NOMINALS, PAPER_TABLE_I,
    QUICK_ROWS, ROW_T_SIM, ROWS, settings,
)

from ca_env.comms import CONDITION_PRESETS, checked_conditions  # noqa: E402,F401  (re-exported)


#: ``--preset``: the standard sizes (docs/validation.md) or tiny ones (tests).
PRESETS = ("standard", "quick")



# ---------------------------------------------------------------- section 1: avoid set


def avoid_set_case(d_min: float, alpha: float, count: int, seed: int, box: str = "wide") -> dict[str, Any]:
    """Compare ``in_avoid_set`` with the brute force on ``count`` random relative states.

    ``box="wide"``: positions uniform in a square of side ``4 (d_min + v^2 / alpha)``;
    ``"tight"``: side ``2 (d_min + v^2 / (2 alpha))``, the set's own extent, so that a large
    share of the states lies in or near the avoid set.
    """
    from shield.testing import brute_force_max_min_distance
    from shield.two_vehicle import in_avoid_set

    rng = np.random.default_rng([seed, int(100 * d_min), int(100 * alpha), 0 if box == "wide" else 1])
    speed = rng.uniform(0.0, 8.0, count)
    heading = rng.uniform(0.0, 2.0 * np.pi, count)
    velocity = speed[:, None] * np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    if box == "wide":
        half = 2.0 * (d_min + speed**2 / alpha)  # box of side 4 (d_min + v^2 / alpha), centred on i
    else:
        half = d_min + speed**2 / (2.0 * alpha)
    position = rng.uniform(-1.0, 1.0, (count, 2)) * half[:, None]
    fast = np.asarray(in_avoid_set(position, velocity, d_min, alpha))
    brute = np.concatenate([
        brute_force_max_min_distance(position[k:k + 250], velocity[k:k + 250], alpha) for k in range(0, count, 250)
    ])
    brute_in = brute < d_min
    keep = np.abs(brute - d_min) > 1e-3
    agree = int(np.sum(fast[keep] == brute_in[keep]))
    evaluated = int(keep.sum())
    agreement = agree / evaluated if evaluated else float("nan")
    return {
        "d_min": d_min, "alpha": alpha, "box": box, "states": count, "evaluated": evaluated, "excluded": int(count - evaluated),
        "agree": agree, "agreement": agreement, "in_set_brute_force": int(brute_in[keep].sum()),
        "false_safe": int(np.sum(~fast[keep] & brute_in[keep])), "false_unsafe": int(np.sum(fast[keep] & ~brute_in[keep])),
        "pass": bool(agreement >= 0.995),
    }


# ---------------------------------------------------------------- section 2: Monte Carlo


def monte_carlo(alpha_mode: str, encounters: int, sim_time: float, dt: float, d_min: float, a_max: float, seed: int) -> dict[str, Any]:
    """Batched random two-vehicle encounters under law ``"two-vehicle"``.

    Vehicle 0 flies along a random heading towards a crossing point 12.5-20 m ahead; vehicle
    1 crosses it at a random angle in [0, 180] deg with a lateral offset of up to 6 m, also
    12.5-20 m from the crossing point. Speeds 0.5-4 m/s. Starts closer than d_min + 3 m or
    inside the grown avoid set (d_min + sampled-data margin + 0.5 m, alpha = a_max) are
    re-drawn. Controllers per encounter: both GoalSeeker (goals mirrored on the far side),
    both Pursuer, or one of each.
    """
    from agents import GoalSeeker, Pursuer
    from ca_env.config import EnvConfig
    from shield.margin import sampled_data_margin
    from shield.two_vehicle import alpha_for, in_avoid_set
    from train.rollout import rollout

    rng = np.random.default_rng([seed, 2, 0 if alpha_mode == "single" else 1])
    b = encounters
    steps = int(round(sim_time / dt))
    config = EnvConfig(scenario="crossing", n_agents=2, dt=dt, d_min=d_min, a_max=a_max, max_steps=steps,
                       terminate_on_all_goals=False)
    positions = np.zeros((b, 2, 2))
    velocities = np.zeros((b, 2, 2))
    goals = np.zeros((b, 2, 2))
    todo = np.ones(b, dtype=bool)
    alpha = float(alpha_for(a_max, a_max, alpha_mode))
    redraws = -b
    while todo.any():
        k = int(todo.sum())
        redraws += k
        heading0 = rng.uniform(0.0, 2.0 * np.pi, k)
        angle = rng.uniform(0.0, np.pi, k) * rng.choice([-1.0, 1.0], k)
        heading = np.stack([heading0, heading0 + angle], axis=-1)
        u = np.stack([np.cos(heading), np.sin(heading)], axis=-1)  # (k, 2, 2)
        normal = np.stack([-u[..., 1], u[..., 0]], axis=-1)
        offset = np.stack([np.zeros(k), rng.uniform(-6.0, 6.0, k)], axis=-1)
        lead = rng.uniform(12.5, 20.0, (k, 2))
        speed = rng.uniform(0.5, 4.0, (k, 2))
        shift = offset[..., None] * normal
        p = shift - lead[..., None] * u
        v = speed[..., None] * u
        g = shift + lead[..., None] * u
        rel_p, rel_v = p[:, 1] - p[:, 0], v[:, 1] - v[:, 0]
        grow = sampled_data_margin(np.linalg.norm(rel_v, axis=-1), 2 * a_max, alpha, dt)
        bad = (np.linalg.norm(rel_p, axis=-1) < d_min + 3.0) | np.asarray(in_avoid_set(rel_p, rel_v, d_min + grow + 0.5, alpha))
        index = np.flatnonzero(todo)
        ok = index[~bad]
        positions[ok], velocities[ok], goals[ok] = p[~bad], v[~bad], g[~bad]
        todo[ok] = False
    kind = rng.integers(0, 3, b)  # 0: both GoalSeeker, 1: both Pursuer, 2: one of each
    pursuing = np.stack([kind == 1, kind >= 1], axis=-1)  # (b, 2)
    start_separation = np.linalg.norm(positions[:, 1] - positions[:, 0], axis=-1)
    seeker, pursuer = GoalSeeker.for_config(config), Pursuer(config.dim)

    class Controllers:  # each encounter's own pair of nominal controllers
        def act_array(self, observations):
            return np.where(pursuing[..., None], pursuer.act_array(observations), seeker.act_array(observations))

    result = rollout(config, Controllers(), range(b), law="two-vehicle", shield_options={"alpha_mode": alpha_mode},
                     reset_options={"positions": positions, "velocities": velocities, "goals": goals})
    episodes = result.episodes
    violations = np.array([e["violations"] for e in episodes])
    min_sep = np.array([e["min_separation"] for e in episodes])
    active_any = np.array([e["intervention_rate"] > 0 for e in episodes])
    names = ("GoalSeeker x2", "Pursuer x2", "GoalSeeker + Pursuer")
    per_kind = {
        names[c]: {"encounters": int(np.sum(kind == c)), "violations": int(violations[kind == c].sum()),
                   "min_separation": float(min_sep[kind == c].min()) if np.any(kind == c) else None,
                   "active": int(active_any[kind == c].sum())}
        for c in range(3)
    }
    return {
        "alpha_mode": alpha_mode, "encounters": b, "steps": steps, "dt": dt, "sim_time": sim_time, "d_min": d_min, "a_max": a_max,
        "violations": int(violations.sum()), "encounters_with_violation": int(np.sum(violations > 0)),
        "min_separation": float(min_sep.min()), "active_encounters": int(active_any.sum()),
        "intervention_rate": result.metrics["intervention_rate"], "redraws": int(redraws),
        "start_separation_min": float(start_separation.min()), "start_separation_max": float(start_separation.max()),
        "by_controller": per_kind, "pass": bool(violations.sum() == 0),
    }


# ---------------------------------------------------------------- section 3: scenario table


#: The fields and tags of a table cell's key in validation.json: ``law|row|dt|nominal``.
TABLE_KEY = ("law", "row", "dt", "nominal")


def cell_t_sim(s: dict[str, Any], row: str, dt: float) -> float:
    """The simulated time of table row ``row`` at control period ``dt`` under settings ``s``, s: ``t_sim_fine``
    below dt = 0.05 s, else ``t_sim``; in full mode at least the row's :data:`ROW_T_SIM`."""
    t_sim = s["t_sim_fine"] if dt < 0.05 - 1e-12 else s["t_sim"]
    if not s.get("quick"):
        t_sim = max(t_sim, ROW_T_SIM.get(row, 0.0))
    return t_sim


def table_grid(s: dict[str, Any]) -> Grid:
    """Every (law, row, dt, nominal) cell of the table (:class:`train.grid.Grid`), tagged with its ``row`` id and
    ``t_sim`` (s), its seeds ``s["seeds"]`` (default ``[s["seed"]]``) in one batch."""
    rows = {r[0]: r for r in ROWS}

    def finish(c: dict[str, Any]) -> dict[str, Any]:
        t_sim = cell_t_sim(s, c["row"], c["dt"])
        return {**c, "t_sim": t_sim, "max_steps": steps_for(t_sim, c["dt"]),
                "law_options": dict((s.get("shield_options") or {}).get(c["law"]) or {})}

    base = Cell(dim=int(s.get("dim", 2)), conditions=dict(s.get("conditions") or {}),
                compensate=bool(s.get("compensate", True)), seeds=tuple(s.get("seeds") or [s["seed"]]))
    return Grid.product(base, finish, law=s["laws"],
                        row=[{"row": r, "scenario": rows[r][1], "n_agents": rows[r][2]} for r in s["rows"]],
                        dt=s["dts"], nominal=s["nominals"])


def plan_entry(cell: Cell) -> dict[str, Any]:
    """A table cell as validation.json's plan records it, with ``status`` "n/a" where the law does not apply:
    ``na`` says why, "n_agents" (a law for one N) or "dim" (a planar law in a ``dim = 3`` table)."""
    na = cell.not_applicable()
    return {
        "key": cell.key(TABLE_KEY), "law": cell.law, "row": cell.tags["row"], "scenario": cell.scenario,
        "n_agents": cell.n_agents, "dt": cell.dt, "nominal": cell.nominal, "t_sim": cell.tags["t_sim"],
        "max_steps": cell.max_steps, "status": "n/a" if na else "todo", **({"na": na} if na else {}),
        **({"dim": cell.dim} if cell.dim != 2 else {}),
        "conditions": dict(cell.conditions), "compensate": cell.compensate,
        **({"shield_options": dict(cell.law_options)} if cell.law_options else {}),
    }


def table_plan(s: dict[str, Any]) -> list[dict[str, Any]]:
    """Every (law, row, dt, nominal) cell of :func:`table_grid` as validation.json's plan records it
    (:func:`plan_entry`)."""
    return [plan_entry(cell) for cell in table_grid(s)]


def cell_cost(cell: Cell) -> float:
    """A cell's expected run time, in arbitrary units: the pool starts the longest cells first."""
    n = cell.n_agents
    per_step = {"none": 0.3 + 0.012 * n, "two-vehicle": 1.0, "robust": 0.5 + 0.02 * n}.get(cell.law, 0.3 + 5e-4 * n * n)
    return cell.max_steps * per_step


def run_cell(cell: Cell) -> dict[str, Any]:
    """One table cell: one episode per seed of ``cell.seeds``, side by side, of its law, row, dt and nominal (the
    nominal controllers seeded with the first); its row of validation.json (and of the leaderboard)."""
    # start_check "off" (the cell's): every start is run and its certified flag reported in the row.
    start = time.perf_counter()
    result = rollout_cell(cell)
    m = result.metrics
    keys = ("violations", "min_separation", "intervention_rate", "mean_correction", "goals_reached", "deadlocked",
            "mean_time_to_goal", "agent_steps", "certified_start", "timely_goals")
    out = {k: m[k] for k in keys}
    if "counters" in m:  # the law's own failure counters (peer laws)
        out["counters"] = m["counters"]
    if "ground_violations" in m:  # a scene on the ground (EnvConfig.ground_plane)
        out.update(ground_violations=m["ground_violations"], min_altitude=m["min_altitude"])
    if len(cell.seeds) > 1:
        out["seeds"] = list(cell.seeds)
    out.update(steps=result.episodes[0]["steps"], wall_s=time.perf_counter() - start, seed=cell.seeds[0],
               status="done")
    return out


def cell_tasks(grid: Grid, per_seed: bool) -> list[tuple]:
    """The jobs of :func:`run_task` for the cells of ``grid`` that apply, the longest first (:func:`cell_cost`):
    ``("cell", key, cell)``; ``per_seed``: each seed its own row, the first keyed as the cell, the others
    ``"<key>|s<seed>"``."""
    tasks = []
    for cell in sorted((c for c in grid if c.not_applicable() is None), key=cell_cost, reverse=True):
        key = cell.key(TABLE_KEY)
        if not per_seed:
            tasks.append(("cell", key, cell))
            continue
        for k, one in enumerate(Grid((cell,)).split_seeds()):
            tasks.append(("cell", key if k == 0 else f"{key}|s{one.seeds[0]}", one))
    return tasks


# ---------------------------------------------------------------- section 4: benchmark


def benchmark(sizes: Sequence[int], steps: int, seed: int,
              shield_options: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    """ms per step of the robust, many-vehicle and two-vehicle laws (``train.bench.bench_shield``), each with its
    ``shield_options`` (per law; the defaults without)."""
    from train.shield_timing import bench_shield

    load_before = os.getloadavg()
    out = {"sizes": list(sizes), "steps": steps, "repeats": 5, "load_before": list(load_before)}
    for law in ("robust", "many-vehicle", "two-vehicle"):
        out[law] = bench_shield(law, sizes=sizes if law != "two-vehicle" else (2,), steps=steps, seed=seed,
                                repeats=out["repeats"], **(shield_options or {}).get(law, {}))
    out["load_after"] = list(os.getloadavg())
    return out


# ---------------------------------------------------------------- driver


def run_task(task: tuple) -> tuple:
    """One job of the suite (:func:`train.executor.run_jobs`): ``("avoid" | "mc" | "cell", key, payload)`` ->
    ``(kind, key, result)``; a task that raised gives a result with ``status`` "error" (the suite goes on)."""
    kind, key, payload = task
    try:
        if kind == "avoid":
            return kind, key, avoid_set_case(*payload)
        if kind == "mc":
            return kind, key, monte_carlo(*payload)
        return kind, key, run_cell(payload)
    except Exception as error:  # keep the suite going; the report shows the failure
        return kind, key, {"status": "error", "error": f"{type(error).__name__}: {error}"}


def _write_json(path: Path, data: dict[str, Any]) -> None:
    cli.atomic_write_text(path, json.dumps(data, indent=1, default=float))


def run_suite(out: Path, quick: bool, jobs: int, seed: int, sections: Sequence[int] = (1, 2, 3, 4),
              rows: Sequence[str] | None = None, laws: Sequence[str] | None = None, dts: Sequence[float] | None = None,
              t_sim: float | None = None, t_sim_fine: float | None = None, progress: bool = True,
              conditions: Any = None, compensate: bool = True, seeds: Sequence[int] | None = None,
              shield_options: dict[str, dict[str, Any]] | None = None,
              provenance: dict[str, Any] | None = None, dim: int = 2) -> dict[str, Any]:
    """Run the sections and write ``validation.json`` (after every task) and ``validation.md``.

    ``dim``: the vehicles' dimension D of the table (section 3; ``EnvConfig.dim``); at 3 a planar law's cells are
    n/a, and sections 1, 2 and 4 (planar laws by construction) are refused.

    ``seeds``: the seeds of every table row, each its own row (default: ``[seed]``; ``seed`` seeds the other
    sections).

    ``shield_options``: per law, options other than its defaults (``--shield-option``), for its table
    rows (section 3) and its compute time (section 4). ``provenance``: the record of the command that runs
    the suite (:func:`train.provenance.provenance`; default: this process's command line).
    """

    if dim != 2 and set(sections) - {3}:
        raise ValueError(f"dim = {dim} applies to section 3 only; sections 1, 2 and 4 check planar laws")
    out.mkdir(parents=True, exist_ok=True)
    json_path = out / "validation.json"
    s = settings(quick, seed, jobs, t_sim, t_sim_fine, dim)
    if rows:
        s["rows"] = list(rows)
    if laws:
        s["laws"] = list(laws)
    if dts:
        s["dts"] = [float(d) for d in dts]
    s["sections"] = list(sections)
    s["conditions"] = checked_conditions(conditions)
    s["compensate"] = bool(compensate)
    s["seeds"] = [seed] if seeds is None else checked_seeds(seeds)
    s["shield_options"] = {law: dict(options) for law, options in (shield_options or {}).items() if options}
    started = time.time()
    data: dict[str, Any] = {
        "meta": {"settings": s, "started": time.strftime("%Y-%m-%d %H:%M:%S %Z", time.localtime(started)),
                 "python": platform.python_version(), "numpy": np.__version__, "machine": platform.machine(),
                 "cpu_count": os.cpu_count(), "load_at_start": list(os.getloadavg()), "finished": None},
        "avoid_set": {}, "monte_carlo": {}, "table": {"plan": [], "rows": {}}, "bench": None,
        "provenance": provenance or made_by(),
    }
    _write_json(json_path, data)
    if 4 in sections:  # first, alone, so the pool does not load the machine during timing
        t0 = time.time()
        data["bench"] = benchmark(s["bench_sizes"], s["bench_steps"], seed, s["shield_options"])
        data["bench"]["wall_s"] = time.time() - t0
        _write_json(json_path, data)
    tasks = []
    if 1 in sections:
        tasks += [("avoid", f"{d:g}|{a:g}|{box}", (d, a, s["avoid_states"], seed, box)) for box in ("wide", "tight")
                  for d, a in AVOID_CASES]
    if 2 in sections:
        tasks += [("mc", mode, (mode, s["mc_encounters"], s["mc_time"], s["mc_dt"], s["d_min"], s["a_max"], seed))
                  for mode in ("single", "cooperative")]
    if 3 in sections:
        grid = table_grid(s)
        data["table"]["plan"] = [plan_entry(cell) for cell in grid]
        # Each seed of --seeds is its own row: the first keyed as the cell, the others "<key>|s<seed>".
        tasks += cell_tasks(grid, per_seed=True)
    # MC and avoid-set tasks go first: their cost is in between the largest and smallest cells
    target = {"avoid": data["avoid_set"], "mc": data["monte_carlo"], "cell": data["table"]["rows"]}

    def save(_index: int, done: tuple) -> None:
        kind, key, result = done
        target[kind][key] = result
        _write_json(json_path, data)

    run_grid(tasks, run_task, jobs, progress, "ca-validate", labels=[task[1] for task in tasks], on_result=save)
    data["meta"]["finished"] = time.strftime("%Y-%m-%d %H:%M:%S %Z")
    data["meta"]["runtime_s"] = time.time() - started
    data["meta"]["load_at_end"] = list(os.getloadavg())
    _write_json(json_path, data)
    from train.validation_report import render_markdown

    cli.atomic_write_text(out / "validation.md", render_markdown(data))
    return data


def _merged(data: dict[str, Any], path: Path, parser) -> dict[str, Any]:
    """``data`` with the table rows of the validation.json at ``path`` merged in; bad input exits 2 naming --merge."""
    from train.validation_report import merge_rerun

    try:
        return merge_rerun(data, json.loads(path.read_text(encoding="utf-8")))
    except (ValueError, UnicodeDecodeError) as error:  # JSONDecodeError is a ValueError
        parser.error(f"argument --merge: {path}: {error}")
    except (KeyError, TypeError, AttributeError) as error:
        parser.error(f"argument --merge: {path} is not a validation.json of ca-validate ({type(error).__name__}: {error})")


@dataclass
class ValidateArgs:
    """Arguments of ``ca-validate``: each field is a flag (:mod:`train.cli`)."""

    out: str = cli.out_arg("results/validation", help="output folder for validation.md and validation.json")
    preset: str = cli.preset_arg("standard", PRESETS, help="standard: the sizes of docs/validation.md; quick: tiny "
                                                          "sizes (for tests)")
    jobs: int = cli.jobs_arg(2, help="worker processes over rows")
    seed: int = cli.seed_arg(0, help="seed of every section")
    report_only: bool = cli.arg(False, action="store_true", help="rebuild validation.md from validation.json")
    merge: str | None = cli.arg(None, metavar="PATH",
                                help="with --report-only: first replace the table rows of OUT/validation.json by "
                                     "those of PATH, the validation.json of a run of part of the table with the "
                                     "same settings (the report names both runs)")
    sections: list[int] = cli.list_arg([1, 2, 3, 4], item=int, what="section numbers", choices=(1, 2, 3, 4),
                                       metavar="K", help="comma-separated sections to run")
    rows: list[str] | None = cli.list_arg(None, item=str, what="row ids", choices=[r[0] for r in ROWS], metavar="ROW",
                                          help="comma-separated table rows to run (default: all)")
    shield: list[str] | None = cli.shield_arg(None, many=True, help="comma-separated laws of the table (default: all)")
    shield_options: dict[str, Any] = cli.arg(factory=dict, flag="--shield-option", action="append",
                                             type=cli.key_value, metavar="KEY=VALUE",
                                             help="option of the one law given with --shield (repeatable), for its "
                                                  "table rows and compute time (e.g. engine=compiled); VALUE is "
                                                  "parsed as JSON when possible")
    dts: list[float] | None = cli.list_arg(None, item=cli.positive_float, what="positive numbers", metavar="DT",
                                           help="comma-separated control periods of the table, s")
    t_sim: float | None = cli.arg(None, type=cli.positive_float, metavar="S", help="simulated time per table row, s")
    t_sim_fine: float | None = cli.arg(None, type=cli.positive_float, metavar="S",
                                       help="simulated time of dt < 0.05 rows, s")
    conditions: str | None = cli.conditions_arg(help="the communication and sensing link of every table row")
    compensate: bool = cli.arg(True, action=argparse.BooleanOptionalAction,
                               help="the robust law compensates for the conditions (--no-compensate: for comparison)")
    seeds: list[int] | None = cli.seeds_arg(help="seeds of the table, one row per seed (default: --seed)")
    dim: int = cli.dim_arg(help="D, the dimension the table's vehicles fly in (EnvConfig.dim): 2 (the plane) or 3 "
                                "(space; section 3 only, so give --sections 3; a planar law's rows are n/a)")
    progress: bool = cli.progress_arg()

    @property
    def quick(self) -> bool:
        """``--preset quick``: tiny sizes."""
        return self.preset == "quick"

    def validate(self) -> None:
        """``ValueError`` naming the flag: a bad time or period, a table row shorter than one step, a bad --out,
        ``--dim 3`` with a section other than 3 or with a planar law named in ``--shield``."""
        for name in ("t_sim", "t_sim_fine"):
            if getattr(self, name) is not None:
                cli.check_finite(getattr(self, name), cli.field_flag(ValidateArgs, name), minimum=0.0, min_open=True)
        for dt in self.dts or ():
            cli.check_finite(dt, "--dts", minimum=0.0, min_open=True)
        cli.check_output_dir(self.out, "--out")
        if self.preset not in PRESETS:
            raise ValueError(f"argument --preset: must be one of {list(PRESETS)}, got {self.preset!r}")
        if self.seeds is not None and not self.seeds:
            raise ValueError("argument --seeds: at least one seed")
        self.shield_options = cli.one_law_options(self.shield, self.shield_options,
                                                  self.dts or settings(self.quick, self.seed, self.jobs)["dts"])
        if self.conditions is not None:
            from ca_env.config import EnvConfig

            fields = cli.env_conditions(self.conditions, "--conditions")
            try:
                EnvConfig(**fields)
            except (ValueError, TypeError) as error:
                raise ValueError(f"argument --conditions: {error}") from None
        if self.merge is not None:
            if not self.report_only:
                raise ValueError("argument --merge: only with --report-only")
            if not Path(self.merge).is_file():
                raise ValueError(f"argument --merge: no file {self.merge}")
        if self.dim != 2 and not self.report_only:
            if set(self.sections) - {3}:
                raise ValueError(f"argument --dim: dim {self.dim} applies to section 3 (the table) only; sections 1, "
                                 "2 and 4 check planar laws: give --sections 3")
            for law in self.shield or ():
                try:
                    check_law_dim(law, self.dim)
                except ValueError as error:
                    raise ValueError(f"argument --shield: {error}") from None
        if self.report_only or 3 not in self.sections:
            return
        s = settings(self.quick, self.seed, self.jobs, self.t_sim, self.t_sim_fine, self.dim)
        if self.dts:
            s["dts"] = list(self.dts)
        row = s["rows"][0]
        for dt in s["dts"]:
            flag = "--t-sim-fine" if dt < 0.05 - 1e-12 else "--t-sim"
            if self.dts and getattr(self, flag[2:].replace("-", "_")) is None:
                flag = "--dts"
            t_sim = cell_t_sim(s, row, dt)
            if steps_for(t_sim, dt) < 1:
                raise ValueError(f"argument {flag}: {t_sim:g} s is shorter than one step of dt = {dt:g} s")
            try:
                table_grid({**s, "rows": [row], "laws": ["none"], "nominals": s["nominals"][:1], "dts": [dt]})
            except ValueError as error:
                raise ValueError(f"argument --dts: dt = {dt:g} s: {error}") from None


def build_parser() -> argparse.ArgumentParser:
    """The command line, generated from :class:`ValidateArgs` by :mod:`train.cli`."""
    return cli.build_parser(ValidateArgs, prog="ca-validate", description=__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter)


def failures(data: dict[str, Any]) -> list[str]:
    """What failed in a validation run: a robust table row with violations (the safety claim), an avoid-set
    case or Monte Carlo mode marked FAIL, and every task that raised (status "error")."""
    out = []
    for key, r in data.get("avoid_set", {}).items():
        if r.get("status") == "error":
            out.append(f"avoid set {key}: error: {r['error']}")
        elif not r.get("pass", True):
            out.append(f"avoid set {key}: FAIL (agreement {100 * r['agreement']:.2f} %)")
    for key, r in data.get("monte_carlo", {}).items():
        if r.get("status") == "error":
            out.append(f"Monte Carlo {key}: error: {r['error']}")
        elif not r.get("pass", True):
            out.append(f"Monte Carlo {key}: FAIL ({r['violations']} violations)")
    rows = data.get("table", {}).get("rows", {})
    for key, r in rows.items():  # every seed's row (keys "law|row|dt|nominal" and, past the first seed, "|s<seed>")
        if r.get("status") == "error":
            out.append(f"table {key}: error: {r['error']}")
        elif claims_safety(key.split("|")[0]) and r.get("violations", 0) > 0:
            out.append(f"table {key}: FAIL ({r['violations']} violations)")
    return out


def _report_failures(data: dict[str, Any]) -> int:
    """Print the failures to stderr; the exit code: 1 if any, else 0."""
    found = failures(data)
    if found:
        print(f"ca-validate: FAIL: {len(found)} failed check(s); exit code 1", file=sys.stderr)
        for line in found[:20]:
            print(f"  {line}", file=sys.stderr)
        if len(found) > 20:
            print(f"  ... {len(found) - 20} more in validation.md", file=sys.stderr)
    return 1 if found else 0


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``ca-validate``. Exit codes: 0 every check passed, 1 a check failed (a robust row with
    violations, an avoid-set case or Monte Carlo mode marked FAIL, a task that raised), 2 bad arguments,
    130 interrupted (SIGINT), 143 SIGTERM; an interrupted run keeps validation.json."""
    from train.validation_report import render_markdown

    parser = build_parser()
    args = cli.parse_into(parser, ValidateArgs, argv)
    out = Path(args.out)
    if args.report_only:
        path = out / "validation.json"
        if not path.is_file():
            parser.error(f"argument --report-only: no {path} to rebuild the report from")
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            if args.merge is not None:
                data = _merged(data, Path(args.merge), parser)
            report = render_markdown(data)
        except (ValueError, UnicodeDecodeError) as error:  # JSONDecodeError is a ValueError
            parser.error(f"argument --report-only: {path} is not valid JSON ({error})")
        except (KeyError, TypeError, AttributeError, IndexError) as error:
            parser.error(f"argument --report-only: {path} is not a validation.json of ca-validate "
                         f"({type(error).__name__}: {error})")
        if args.merge is not None:
            cli.atomic_write_text(out / "validation.json", json.dumps(data, indent=1, default=float))
        cli.atomic_write_text(out / "validation.md", report)
        print(f"wrote {out / 'validation.md'}")
        return _report_failures(data)
    try:
        with cli.SignalGuard("ca-validate"):
            conditions = cli.env_conditions(args.conditions, "--conditions")
            data = run_suite(out, args.quick, args.jobs, args.seed, args.sections, args.rows, args.shield, args.dts,
                             args.t_sim, args.t_sim_fine, progress=args.progress, conditions=conditions,
                             compensate=args.compensate, seeds=args.seeds,
                             shield_options={args.shield[0]: args.shield_options} if args.shield_options else None,
                             provenance=made_by(argv, prog="ca-validate"), dim=args.dim)
    except KeyboardInterrupt as error:
        print(f"ca-validate: interrupted; the results so far are in {out / 'validation.json'} "
              f"(rebuild the report with --report-only --out {out})", file=sys.stderr)
        return cli.exit_code(cli.interrupt_signum(error))
    from train.validation_report import law_summaries

    for law, sm in law_summaries(data).items():
        if sm["rows"]:
            print(f"{law}: {sm['violations']} violations over {sm['rows']} rows, {sm['rows_with_violations']} rows with "
                  f"violations, worst min separation {sm['worst_min_separation']:.3f} m")
    print(f"wrote {out / 'validation.md'} and {out / 'validation.json'} in {data['meta']['runtime_s']:.0f} s")
    return _report_failures(data)


if __name__ == "__main__":
    sys.exit(main())
