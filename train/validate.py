"""``ca-validate``: regenerate the shield validation suite with one command.

    ca-validate --out docs            # full suite -> docs/validation.md + docs/validation.json
    ca-validate --quick --out /tmp/v  # tiny sizes (tests)
    ca-validate --report-only         # rebuild validation.md from validation.json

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
import math
import multiprocessing
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

LAWS = ("none", "two-vehicle", "many-vehicle", "robust")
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
PAPER_TABLE_I = {  # ms per vehicle, Matlab, one core of a 2.16 GHz Core Duo (NOTES.md section 7)
    "two-vehicle": {2: 0.23},
    "many-vehicle": {2: 0.16, 8: 0.41, 32: 1.6, 64: 3.6, 100: 4.6, 200: 9.2},
}
BENCH_SIZES = (2, 8, 32, 64, 100, 200, 1000)


def settings(quick: bool, seed: int, jobs: int, t_sim: float | None = None, t_sim_fine: float | None = None) -> dict[str, Any]:
    """Every size the suite uses, for ``quick`` or full mode."""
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
    s.update(quick=quick, seed=seed, jobs=jobs, laws=list(LAWS), nominals=list(NOMINALS), mc_dt=0.05, d_min=2.0, a_max=1.7)
    return s


# ---------------------------------------------------------------- section 1: avoid set


def avoid_set_case(d_min: float, alpha: float, count: int, seed: int, box: str = "wide") -> dict[str, Any]:
    """Compare ``in_avoid_set`` with the brute force on ``count`` random relative states.

    ``box="wide"``: positions uniform in a square of side ``4 (d_min + v^2 / alpha)``;
    ``"tight"``: side ``2 (d_min + v^2 / (2 alpha))``, the set's own extent, so that a large
    share of the states lies in or near the avoid set.
    """
    from shield.two_vehicle import brute_force_max_min_distance, in_avoid_set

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
    from ca_env.core import SwarmCore
    from ca_env.dynamics import pairwise_distances
    from shield.filter import filter_accelerations
    from shield.margin import sampled_data_margin
    from shield.two_vehicle import alpha_for, in_avoid_set

    rng = np.random.default_rng([seed, 2, 0 if alpha_mode == "single" else 1])
    b = encounters
    steps = int(round(sim_time / dt))
    config = EnvConfig(scenario="crossing", n_agents=2, dt=dt, d_min=d_min, a_max=a_max, max_steps=steps + 1,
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
    core = SwarmCore(config, batch_size=b)
    core.reset()
    core.positions[:], core.velocities[:], core.goals[:] = positions, velocities, goals
    # refresh the caches reset() computed from the scenario's own state
    core._distances = pairwise_distances(core.positions)
    core.goal_distance = np.linalg.norm(core.goals - core.positions, axis=-1)
    core.reached = core.goal_distance <= config.goal_tolerance
    start_separation = np.linalg.norm(positions[:, 1] - positions[:, 0], axis=-1)
    seeker, pursuer = GoalSeeker.for_config(config), Pursuer()
    violations = np.zeros(b, dtype=np.int64)
    min_sep = start_separation.copy()
    active_any = np.zeros(b, dtype=bool)
    active_steps = 0
    observations = core.observe()
    for _ in range(steps):
        action = np.where(pursuing[..., None], pursuer.act_array(observations), seeker.act_array(observations))
        nominal = core.commanded_accelerations(action)
        result = filter_accelerations(core.positions, core.velocities, nominal, d_min=d_min, a_max=core.a_max, dt=dt,
                                      law="two-vehicle", alpha_mode=alpha_mode)
        output = core.step(result.accelerations)
        observations = output.observations
        distance = np.linalg.norm(core.positions[:, 1] - core.positions[:, 0], axis=-1)
        violations += distance < d_min
        min_sep = np.minimum(min_sep, distance)
        active_any |= result.active.any(axis=-1)
        active_steps += int(result.active.sum())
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
        "intervention_rate": active_steps / float(2 * b * steps), "redraws": int(redraws),
        "start_separation_min": float(start_separation.min()), "start_separation_max": float(start_separation.max()),
        "by_controller": per_kind, "pass": bool(violations.sum() == 0),
    }


# ---------------------------------------------------------------- section 3: scenario table


def row_key(law: str, row: str, dt: float, nominal: str) -> str:
    return f"{law}|{row}|{dt:g}|{nominal}"


def table_plan(s: dict[str, Any]) -> list[dict[str, Any]]:
    """Every (law, row, dt, nominal) cell, with ``status`` "n/a" where the law does not apply."""
    plan = []
    rows = {r[0]: r for r in ROWS}
    for law in s["laws"]:
        for row in s["rows"]:
            _, scenario, n = rows[row]
            for dt in s["dts"]:
                t_sim = s["t_sim_fine"] if dt < 0.05 - 1e-12 else s["t_sim"]
                if not s.get("quick"):
                    t_sim = max(t_sim, ROW_T_SIM.get(row, 0.0))
                for nominal in s["nominals"]:
                    plan.append({
                        "key": row_key(law, row, dt, nominal), "law": law, "row": row, "scenario": scenario, "n_agents": n,
                        "dt": dt, "nominal": nominal, "t_sim": t_sim, "max_steps": int(round(t_sim / dt)),
                        "status": "n/a" if law == "two-vehicle" and n != 2 else "todo",
                    })
    return plan


def _cost(cell: dict[str, Any]) -> float:
    n = cell["n_agents"]
    per_step = {"none": 0.3 + 0.012 * n, "two-vehicle": 1.0, "robust": 0.5 + 0.02 * n}.get(cell["law"], 0.3 + 5e-4 * n * n)
    return cell["max_steps"] * per_step


def run_cell(cell: dict[str, Any], seed: int) -> dict[str, Any]:
    from agents import make_policy
    from ca_env.config import EnvConfig
    from train.rollout import rollout

    config = EnvConfig(scenario=cell["scenario"], n_agents=cell["n_agents"], dt=cell["dt"], max_steps=cell["max_steps"])
    start = time.perf_counter()
    result = rollout(config, make_policy(cell["nominal"], config, seed=seed), [seed], law=cell["law"])
    m = result.metrics
    keys = ("violations", "min_separation", "intervention_rate", "mean_correction", "goals_reached", "deadlocked",
            "mean_time_to_goal", "agent_steps")
    out = {k: m[k] for k in keys}
    out.update(steps=result.episodes[0]["steps"], wall_s=time.perf_counter() - start, seed=seed, status="done")
    return out


# ---------------------------------------------------------------- section 4: benchmark


def benchmark(sizes: Sequence[int], steps: int, seed: int) -> dict[str, Any]:
    from train.bench import bench_shield

    load_before = os.getloadavg()
    out = {"sizes": list(sizes), "steps": steps, "repeats": 5, "load_before": list(load_before)}
    for law in ("robust", "many-vehicle", "two-vehicle"):
        out[law] = bench_shield(law, sizes=sizes if law != "two-vehicle" else (2,), steps=steps, seed=seed, repeats=out["repeats"])
    out["load_after"] = list(os.getloadavg())
    return out


# ---------------------------------------------------------------- driver


def _task(task: tuple) -> tuple:
    kind, key, payload = task
    try:
        if kind == "avoid":
            return kind, key, avoid_set_case(*payload)
        if kind == "mc":
            return kind, key, monte_carlo(*payload)
        cell, seed = payload
        return kind, key, run_cell(cell, seed)
    except Exception as error:  # keep the suite going; the report shows the failure
        return kind, key, {"status": "error", "error": f"{type(error).__name__}: {error}"}


def _write_json(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=1, default=float))
    os.replace(tmp, path)


def run_suite(out: Path, quick: bool, jobs: int, seed: int, sections: Sequence[int] = (1, 2, 3, 4),
              rows: Sequence[str] | None = None, laws: Sequence[str] | None = None, dts: Sequence[float] | None = None,
              t_sim: float | None = None, t_sim_fine: float | None = None, progress: bool = True) -> dict[str, Any]:
    from tqdm.auto import tqdm

    out.mkdir(parents=True, exist_ok=True)
    json_path = out / "validation.json"
    s = settings(quick, seed, jobs, t_sim, t_sim_fine)
    if rows:
        s["rows"] = list(rows)
    if laws:
        s["laws"] = list(laws)
    if dts:
        s["dts"] = [float(d) for d in dts]
    s["sections"] = list(sections)
    started = time.time()
    data: dict[str, Any] = {
        "meta": {"settings": s, "started": time.strftime("%Y-%m-%d %H:%M:%S %Z", time.localtime(started)),
                 "python": platform.python_version(), "numpy": np.__version__, "machine": platform.machine(),
                 "cpu_count": os.cpu_count(), "load_at_start": list(os.getloadavg()), "finished": None},
        "avoid_set": {}, "monte_carlo": {}, "table": {"plan": [], "rows": {}}, "bench": None,
    }
    _write_json(json_path, data)
    if 4 in sections:  # first, alone, so the pool does not load the machine during timing
        t0 = time.time()
        data["bench"] = benchmark(s["bench_sizes"], s["bench_steps"], seed)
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
        plan = table_plan(s)
        data["table"]["plan"] = plan
        cells = sorted((c for c in plan if c["status"] == "todo"), key=_cost, reverse=True)
        tasks += [("cell", c["key"], (c, seed)) for c in cells]
    # MC and avoid-set tasks go first: their cost is in between the largest and smallest cells
    bar = tqdm(total=len(tasks), desc="ca-validate", unit="row", disable=not progress, file=sys.stderr)
    target = {"avoid": data["avoid_set"], "mc": data["monte_carlo"], "cell": data["table"]["rows"]}
    if jobs > 1 and len(tasks) > 1:
        with multiprocessing.get_context("fork").Pool(jobs) as pool:
            for kind, key, result in pool.imap_unordered(_task, tasks):
                target[kind][key] = result
                _write_json(json_path, data)
                bar.set_postfix_str(key, refresh=False)
                bar.update()
    else:
        for task in tasks:
            kind, key, result = _task(task)
            target[kind][key] = result
            _write_json(json_path, data)
            bar.update()
    bar.close()
    data["meta"]["finished"] = time.strftime("%Y-%m-%d %H:%M:%S %Z")
    data["meta"]["runtime_s"] = time.time() - started
    data["meta"]["load_at_end"] = list(os.getloadavg())
    _write_json(json_path, data)
    (out / "validation.md").write_text(render_markdown(data))
    return data


# ---------------------------------------------------------------- markdown


def _incomplete_row(lead: str, result: dict | None, blanks: int, not_run: str = "not run") -> str | None:
    """The table row for a result that is missing or failed (``lead`` holds its first cells), else None."""
    if result is None:
        return f"{lead} {not_run} |" + " |" * blanks
    if result.get("status") == "error":
        return f"{lead} error: {result['error']} |" + " |" * blanks
    return None


def _fmt(value, digits=3):
    if value is None:
        return "—"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf"
        return f"{value:.{digits}f}"
    return str(value)


def law_summaries(data: dict[str, Any]) -> dict[str, dict[str, Any]]:
    rows = data["table"]["rows"]
    out = {}
    for law in data["meta"]["settings"]["laws"]:
        done = [(c, rows[c["key"]]) for c in data["table"]["plan"] if c["law"] == law and rows.get(c["key"], {}).get("status") == "done"]
        if not done:
            out[law] = {"rows": 0}
            continue
        out[law] = {
            "rows": len(done),
            "violations": sum(r["violations"] for _, r in done),
            "rows_with_violations": sum(r["violations"] > 0 for _, r in done),
            "worst_min_separation": min(r["min_separation"] for _, r in done),
            "planned": sum(c["law"] == law and c["status"] == "todo" for c in data["table"]["plan"]),
        }
    return out


def render_markdown(data: dict[str, Any]) -> str:
    s = data["meta"]["settings"]
    meta = data["meta"]
    lines = ["# Shield validation", ""]
    lines += [
        "Generated by `ca-validate" + (" --quick" if s["quick"] else "") + f" --seed {s['seed']} --jobs {s['jobs']}` "
        f"(started {meta['started']}, finished {meta.get('finished') or 'NOT FINISHED (partial results)'}"
        + (f", runtime {meta['runtime_s'] / 60:.1f} min" if meta.get("runtime_s") else "") + ").",
        f"Raw numbers: `validation.json`. Python {meta['python']}, numpy {meta['numpy']}, {meta['cpu_count']} CPU cores; "
        f"load average at start {meta['load_at_start'][0]:.2f}" + (f", at end {meta['load_at_end'][0]:.2f}" if meta.get("load_at_end") else "") + ".",
        "Rebuild this file from the JSON with `ca-validate --report-only --out <dir>`.",
        "",
    ]
    if s["quick"]:
        lines += ["**Quick mode**: tiny sizes for tests; these numbers are not the validation results.", ""]

    # 1
    lines += ["## 1. Two-vehicle avoid set against brute force", ""]
    if data["avoid_set"]:
        lines += [
            f"{s['avoid_states']} random relative states per case and box: relative speed uniform in 0..8 m/s with a uniform "
            "heading, relative position uniform in a square centred on vehicle i, of side 4 (d_min + v^2 / alpha) (box "
            "*wide*, as specified; most of its states are far outside the set) or of side 2 (d_min + v^2 / (2 alpha)) "
            "(box *tight*: the set's own extent, so many states are inside or near it). "
            "`shield.two_vehicle.in_avoid_set` is compared with the brute force "
            "(`brute_force_max_min_distance` < d_min: 720 constant-direction relative accelerations of magnitude alpha "
            "plus golden-section refinement, exact min over t >= 0 for each). States whose brute-force max-min distance is "
            "within 1e-3 m of d_min are excluded (boundary: the grid resolution decides them). PASS if agreement >= 99.5 %.",
            "",
            "| box | d_min (m) | alpha (m/s^2) | states | excluded | evaluated | in set (brute force) | agree | agreement | false safe | false unsafe | result |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for box in ("wide", "tight"):
          for d, a in AVOID_CASES:
            r = data["avoid_set"].get(f"{d:g}|{a:g}|{box}")
            incomplete = _incomplete_row(f"| {box} | {d:g} | {a:g} |", r, 8)
            if incomplete:
                lines.append(incomplete)
            else:
                lines.append(f"| {box} | {d:g} | {a:g} | {r['states']} | {r['excluded']} | {r['evaluated']} | {r['in_set_brute_force']} | "
                             f"{r['agree']} | {100 * r['agreement']:.2f} % | {r['false_safe']} | {r['false_unsafe']} | "
                             f"{'PASS' if r['pass'] else '**FAIL**'} |")
        lines += ["", "False safe: the formula says outside but no evasion keeps d_min. False unsafe: the reverse (conservative).", ""]
    else:
        lines += ["Not run.", ""]

    # 2
    lines += ["## 2. Monte Carlo, two vehicles", ""]
    if data["monte_carlo"]:
        lines += [
            f"{s['mc_encounters']} random encounters per alpha mode, run as one batch of `SwarmCore` (scenario `crossing`, "
            f"N = 2, batch size = encounters) with per-encounter initial states written after `reset()`. dt = {s['mc_dt']} s, "
            f"d_min = {s['d_min']} m, a_max = {s['a_max']} m/s^2, {s['mc_time']:g} s simulated per encounter (no early "
            "termination). Vehicle 0 heads for a crossing point 12.5-20 m ahead; vehicle 1 crosses its path at a uniform "
            "angle in [0, 180] deg (either side) with a lateral offset of up to 6 m, also 12.5-20 m from the crossing point; "
            "speeds uniform in 0.5-4 m/s. Starts closer than d_min + 3 m or inside the avoid set grown by the sampled-data "
            "margin + 0.5 m are re-drawn. Nominal controllers per encounter, uniformly: both GoalSeeker (goals mirrored on "
            "the far side of the crossing), both Pursuer, or GoalSeeker + Pursuer. Violations are pair-steps with the "
            "sampled distance < d_min; law `two-vehicle` with the sampled-data margin.",
            "",
            "| alpha mode | encounters | steps each | start separation (m) | violations | encounters with violation | min separation (m) | encounters with shield active | intervention rate | result |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for mode in ("single", "cooperative"):
            r = data["monte_carlo"].get(mode)
            incomplete = _incomplete_row(f"| {mode} |", r, 8)
            if incomplete:
                lines.append(incomplete)
            else:
                lines.append(f"| {mode} | {r['encounters']} | {r['steps']} | {r['start_separation_min']:.1f}-{r['start_separation_max']:.1f} | "
                             f"{r['violations']} | {r['encounters_with_violation']} | {r['min_separation']:.4f} | {r['active_encounters']} | "
                             f"{100 * r['intervention_rate']:.2f} % | {'PASS' if r['pass'] else '**FAIL**'} |")
        lines += ["", "By nominal controller:", "", "| alpha mode | controllers | encounters | violations | min separation (m) | shield active |", "|---|---|---|---|---|---|"]
        for mode in ("single", "cooperative"):
            r = data["monte_carlo"].get(mode)
            if r and r.get("status") != "error":
                for name, k in r["by_controller"].items():
                    lines.append(f"| {mode} | {name} | {k['encounters']} | {k['violations']} | {_fmt(k['min_separation'], 4)} | {k['active']} |")
        lines.append("")
    else:
        lines += ["Not run.", ""]

    # 3
    lines += ["## 3. Scenario table", ""]
    plan = data["table"]["plan"]
    rows = data["table"]["rows"]
    if plan:
        fine = s["t_sim_fine"] != s["t_sim"] and any(d < 0.05 for d in s["dts"])
        lines += [
            f"One episode per row, reset seed {s['seed']}. Fixed simulated time T_sim = {s['t_sim']:g} s per row"
            + (f", **except dt = 0.01 rows, cut to T_sim = {s['t_sim_fine']:g} s** to fit the compute budget "
               "(from timings of the first rollouts, the full 120 s table was estimated at ~26 min with 2 jobs on this loaded "
               "2-core machine, beyond the session's time limit; the suite as run took the runtime above). The shorter episode "
               "also lowers those rows' goal shares and changes their deadlock counts, so compare dt = 0.01 goal figures "
               "with care" if fine else "")
            + "; an episode ends earlier only when every vehicle has reached its goal (`terminate_on_all_goals`). "
            f"dt in {{{', '.join(f'{d:g}' for d in s['dts'])}}} s; d_min = 2 m, a_max = 1.7 m/s^2 (scenario defaults). "
            "Nominal: GoalSeeker (saturated PD to the goal) or Pursuer (every vehicle running Pursuer: full acceleration at "
            "its nearest neighbour). Shield options are the laws' defaults (two-vehicle: alpha_mode single, sampled-data "
            "margin; many-vehicle: combination \"paper\").",
            "",
            "**Definitions.**",
            "",
            "- *violations*: pair-steps (unordered pairs) with sampled centre distance < d_min, over the whole episode.",
            "- *min separation*: smallest pair distance at any sample, start included (m).",
            "- *intervention rate*: share of agent-steps in which the shield overrode the nominal input.",
            "- *mean correction*: mean |applied - proposed| over all agent-steps (m/s^2).",
            "- *goals reached*: share of vehicles that came within 0.5 m of their goal at some sample.",
            "- *deadlocked vehicles* (train/rollout.py): vehicles that did not reach their goal and moved less than 1 m over "
            "the last 10 s of the episode (only counted in episodes at least 10 s long): stuck, not merely slow.",
            f"- *goal target* {100 * GOAL_TARGET:.0f} %: meaningful only for scenarios with distinct goals (crossing, random, "
            "antipodal, line); rings and converging_ring send every vehicle to the same point. Robust GoalSeeker rows below "
            "it on crossing/random/antipodal are marked \"below target\"; line rows are shown but not marked. Pursuer rows "
            "do not seek goals, so their goal share is not a target.",
            "- A robust row with violations > 0 is marked **FAIL**.",
            "",
        ]
        summaries = law_summaries(data)
        lines += ["**Summary per law** (over all rows the law was run on):", "",
                  "| law | rows run / planned | total violations | rows with violations | worst min separation (m) |", "|---|---|---|---|---|"]
        for law in s["laws"]:
            sm = summaries[law]
            planned = sum(c["law"] == law and c["status"] == "todo" for c in plan)
            if sm["rows"]:
                lines.append(f"| {law} | {sm['rows']} / {planned} | {sm['violations']} | {sm['rows_with_violations']} | {sm['worst_min_separation']:.3f} |")
            else:
                lines.append(f"| {law} | 0 / {planned} | — | — | — |")
        lines.append("")
        header = ("| law | scenario | N | dt (s) | nominal | violations | min separation (m) | intervention rate | "
                  "mean correction (m/s^2) | goals reached | deadlocked vehicles | steps | note |")
        for law in s["laws"]:
            cells = [c for c in plan if c["law"] == law]
            lines += [f"### law `{law}`", "", header, "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
            shown_na = set()
            for c in cells:
                base = f"| {law} | {c['scenario']} | {c['n_agents']} |"
                if c["status"] == "n/a":
                    if c["row"] not in shown_na:
                        shown_na.add(c["row"])
                        lines.append(base + " all | both | n/a — law defined for N=2 only | | | | | | | |")
                    continue
                r = rows.get(c["key"])
                lead = base + f" {c['dt']:g} | {NOMINAL_NAMES[c['nominal']]} |"
                incomplete = _incomplete_row(lead, r, 7, not_run="not run (interrupted)")
                if incomplete:
                    lines.append(incomplete)
                    continue
                notes = []
                if c["t_sim"] != s["t_sim"]:
                    notes.append(f"T_sim {c['t_sim']:g} s")
                viol = str(r["violations"])
                if law == "robust" and r["violations"] > 0:
                    viol = f"**FAIL {r['violations']}**"
                    notes.append("**FAIL**")
                if (law == "robust" and c["nominal"] == "goal" and c["scenario"] in GOAL_TARGET_SCENARIOS
                        and r["goals_reached"] < GOAL_TARGET):
                    notes.append("below target")
                lines.append(lead + f" {viol} | {r['min_separation']:.3f} | {100 * r['intervention_rate']:.2f} % | "
                             f"{r['mean_correction']:.4f} | {100 * r['goals_reached']:.1f} % | {r['deadlocked']} | {r['steps']} | "
                             f"{'; '.join(notes)} |")
            lines.append("")
    else:
        lines += ["Not run.", ""]

    # 4
    lines += ["## 4. Compute speed", ""]
    bench = data.get("bench")
    if bench:
        load = bench["load_before"][0]
        cores = meta["cpu_count"] or 1
        loaded = load > 0.5
        lines += [
            f"`train.bench.bench_shield(law, sizes={tuple(bench['sizes'])}, steps={bench['steps']})`: wall time of one "
            "`filter_accelerations` call for ALL N vehicles of the `random` scenario, states from a GoalSeeker episode under "
            "the same law (one process). *Replay*: the recorded states timed again afterwards in "
            f"{bench.get('repeats', 1)} passes (one where calls take over 5 ms), each state's fastest call, then the median "
            "or mean over states. *In loop*: the one call made during the episode, between environment steps, with colder caches; "
            "on this shared machine it is the noisier figure. Per-vehicle = replay median / N. The paper's Table I is per "
            "vehicle, Matlab on one core of a 2.16 GHz Core Duo (NOTES.md section 7); the paper's decentralized law runs on "
            "each vehicle, ours computes all vehicles in one vectorised call, so per-vehicle figures are not like for like.",
            "",
            f"Machine load: load average {load:.2f} before and {bench['load_after'][0]:.2f} after the benchmark on {cores} cores"
            + (" — above 0.5, so the machine was busy in the minute before (the 1-minute load average also counts "
               "processes that had just finished); the times may be pessimistic." if loaded else "."),
            "",
            "| law | N | replay: ms per step (median) | replay: mean | in loop: median | ms per vehicle | overriding vehicles (mean) | paper Table I: ms per vehicle |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for law in ("two-vehicle", "many-vehicle", "robust"):
            for r in bench.get(law, []):
                paper = PAPER_TABLE_I.get(law, {}).get(r["n_agents"])
                lines.append(f"| {law} | {r['n_agents']} | {r['median_ms']:.3f} | {r['mean_ms']:.3f} | "
                             f"{_fmt(r.get('in_loop_median_ms'))} | {r['per_vehicle_ms']:.4f} | "
                             f"{r['mean_active']:.1f} | {_fmt(paper, 2) if paper is not None else '—'} |")
        lines.append("")
    else:
        lines += ["Not run.", ""]
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ca-validate", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="docs", help="output folder for validation.md and validation.json")
    parser.add_argument("--quick", action="store_true", help="tiny sizes (for tests)")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes over rows")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--report-only", action="store_true", help="rebuild validation.md from validation.json")
    parser.add_argument("--sections", type=int, nargs="+", default=[1, 2, 3, 4], choices=[1, 2, 3, 4])
    parser.add_argument("--rows", nargs="+", choices=[r[0] for r in ROWS], help="table rows to run (default: all)")
    parser.add_argument("--laws", nargs="+", choices=list(LAWS), help="laws of the table (default: all)")
    parser.add_argument("--dts", type=float, nargs="+", help="control periods of the table")
    parser.add_argument("--t-sim", type=float, help="simulated time per table row, s")
    parser.add_argument("--t-sim-fine", type=float, help="simulated time of dt < 0.05 rows, s")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    out = Path(args.out)
    if args.report_only:
        path = out / "validation.json"
        if not path.is_file():
            parser.error(f"no {path} to rebuild the report from")
        (out / "validation.md").write_text(render_markdown(json.loads(path.read_text())))
        print(f"wrote {out / 'validation.md'}")
        return 0
    if args.jobs < 1:
        parser.error("--jobs must be >= 1")
    data = run_suite(out, args.quick, args.jobs, args.seed, args.sections, args.rows, args.laws, args.dts,
                     args.t_sim, args.t_sim_fine, progress=not args.no_progress)
    for law, sm in law_summaries(data).items():
        if sm["rows"]:
            print(f"{law}: {sm['violations']} violations over {sm['rows']} rows, {sm['rows_with_violations']} rows with "
                  f"violations, worst min separation {sm['worst_min_separation']:.3f} m")
    print(f"wrote {out / 'validation.md'} and {out / 'validation.json'} in {data['meta']['runtime_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
