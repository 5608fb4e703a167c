"""``ca-bench laws``: every shield law on the validation scenarios, one leaderboard.

    ca-bench laws --out docs                   # docs/leaderboard.md, leaderboard.json, leaderboard.png
    ca-bench laws --preset quick --out /tmp/l  # tiny sizes (tests)
    ca-bench laws --dim 3 --out /tmp/l3        # in 3-D: a planar law's cells are "n/a: planar law"

Runs every law of :data:`shield.LAWS` (``none``, ``two-vehicle`` where N = 2,
``many-vehicle``, ``robust`` and the peer filters ``cbf`` and ``orca``) on the rows of the
validation suite (:data:`train.validate.ROWS`: the paper's scenarios, antipodal
8/32/64/128, random 200) at dt = 0.05 s under the GoalSeeker and all-Pursuer nominals,
through the validation suite's own cells (:func:`train.validate.table_grid`, a
:class:`train.grid.Grid`, run by :func:`train.validate.run_cell`, hence
:func:`train.rollout.rollout`), and times every law at N = 8, 32 and 200 in the same run
(:func:`train.bench.bench_shield`). Metrics are those of :mod:`ca_env.episode`;
each law's own failure counters (ORCA projections that bind, infeasible barrier QPs)
come from :attr:`shield.ShieldResult.counters`.

``leaderboard.json`` is rewritten as every cell finishes (an interrupted run keeps what
it did); at the end it gets ``totals`` (:func:`law_totals`), and ``leaderboard.md`` and the
plot are written. All three are written atomically.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from shield import LAWS
from shield.registry import check_law_dim, law_n_agents
from train import cli
from train import validate
from train.grid import Cell, law_takes_dim, run_grid
from train.provenance import markdown_header, provenance as made_by, short_commit
from train.seeds import checked_seeds, recorded_seeds, seeds_text

#: Swarm sizes of the compute-time columns.
BENCH_SIZES = (8, 32, 200)
DT = 0.05
COLUMNS = (
    ("violations", "violations", 0), ("min_separation", "min sep. (m)", 3), ("goals_reached", "goals", 3),
    ("mean_time_to_goal", "time to goal (s)", 1), ("intervention_rate", "intervention", 3),
    ("mean_correction", "mean corr. (m/s²)", 3), ("deadlocked", "deadlocked", 0),
    ("timely_goals", "timely goals", 3),
)


def leaderboard_settings(quick: bool, seed: int, seeds: Sequence[int] | None, jobs: int,
                         rows: Sequence[str] | None = None,
                         laws: Sequence[str] | None = None,
                         shield_options: dict[str, dict[str, Any]] | None = None,
                         conditions: dict[str, Any] | None = None, dim: int = 2) -> dict[str, Any]:
    """The validation suite's settings, narrowed to dt = 0.05 s and every law; ``dim``: the vehicles' dimension D
    (``EnvConfig.dim``; at 3 a planar law's cells are n/a and it is not timed).

    ``seeds``: the episodes of every cell, one per seed (None: ``[seed]``); ``shield_options``: per law, options
    other than its defaults (``--shield-option``); ``conditions``: the link of every cell (``--conditions``,
    EnvConfig fields; none: the ideal link).
    """
    s = validate.settings(quick, seed, jobs, dim=dim)
    s.update(dts=[DT], laws=list(laws or LAWS), seeds=[seed] if seeds is None else checked_seeds(seeds),
             shield_options=dict(shield_options or {}),
             conditions=dict(conditions or {}),
             bench_sizes=[8] if quick else list(BENCH_SIZES), bench_steps=10 if quick else 100,
             bench_repeats=1 if quick else 3)
    if rows:
        s["rows"] = list(rows)
    return s


def benchmark(laws: Sequence[str], sizes: Sequence[int], steps: int, seed: int, repeats: int,
              shield_options: dict[str, dict[str, Any]] | None = None, dim: int = 2) -> dict[str, Any]:
    """ms per step (all vehicles) of every law (with its ``shield_options``) at each size, side by side in this run,
    with vehicles in ``dim`` dimensions (a law not defined for ``dim`` is left out)."""
    from train.shield_timing import bench_shield

    out: dict[str, Any] = {"sizes": list(sizes), "steps": steps, "repeats": repeats,
                           "load_before": list(os.getloadavg()), "laws": {}}
    if dim != 2:
        out["dim"] = dim
    for law in laws:
        sizes_here = [n for n in sizes if (law_n_agents(law) or n) == n]
        if sizes_here and law_takes_dim(law, dim):
            out["laws"][law] = bench_shield(law, sizes=sizes_here, steps=steps, seed=seed, repeats=repeats,
                                            **({"dim": dim} if dim != 2 else {}),
                                            **(shield_options or {}).get(law, {}))
    out["load_after"] = list(os.getloadavg())
    return out


#: Steps of a cell's cost probe (``--cell-budget``), after one warm-up step.
PROBE_STEPS = 5


def probe_cell(cell: Cell, steps: int = PROBE_STEPS) -> dict[str, Any]:
    """The cell's cost: its episodes run for one step (warm-up: imports, compilation) and then for ``1 + steps``
    steps (:func:`train.validate.run_cell`); seconds per step of the difference, and the projected run time of
    the whole cell (``max_steps`` steps). The first steps are measured: the cost grows as vehicles crowd, so the
    projection is a lower bound for scenes that start apart (antipodal)."""
    short = validate.run_cell(cell.but(max_steps=1))
    longer = validate.run_cell(cell.but(max_steps=1 + steps))
    measured = max(longer["steps"] - short["steps"], 1)
    per_step = max(longer["wall_s"] - short["wall_s"], 0.0) / measured
    return {"s_per_step": per_step, "probe_steps": measured, "projected_s": per_step * cell.max_steps}


def _probe_task(task: tuple) -> tuple:
    """One probe as a job of :func:`train.grid.run_grid`: ``(key, cell)`` -> ``(key, probe)``."""
    key, cell = task
    try:
        return key, probe_cell(cell)
    except Exception as error:  # the cell itself will report it when run
        return key, {"status": "error", "error": f"{type(error).__name__}: {error}"}


def run_leaderboard(out: Path, quick: bool = False, seed: int = 0, seeds: Sequence[int] | None = None, jobs: int = 2,
                    rows: Sequence[str] | None = None, laws: Sequence[str] | None = None,
                    progress: bool = True, shield_options: dict[str, dict[str, Any]] | None = None,
                    conditions: dict[str, Any] | None = None,
                    provenance: dict[str, Any] | None = None, dim: int = 2,
                    cell_budget: float | None = None) -> dict[str, Any]:
    """Run the leaderboard and write ``leaderboard.json``, ``leaderboard.md`` and ``leaderboard.png`` in ``out``.

    ``shield_options``: per law, options other than its defaults; ``conditions``: the link of every cell;
    ``dim``: the vehicles' dimension D (2 or 3; at 3 a planar law's cells are "n/a: planar law");
    ``provenance``: the record of the command (:func:`train.provenance.provenance`; default: this process's);
    ``cell_budget``: s; every cell is first probed (:func:`probe_cell`) and one whose projected run time exceeds
    it is not run: the JSON's ``not_run`` and the page say so with the measured cost (None: run every cell).
    """
    out.mkdir(parents=True, exist_ok=True)
    json_path = out / "leaderboard.json"
    s = leaderboard_settings(quick, seed, seeds, jobs, rows, laws, shield_options, conditions, dim)
    started = time.time()
    data: dict[str, Any] = {
        "meta": {"settings": s, "started": time.strftime("%Y-%m-%d %H:%M:%S %Z", time.localtime(started)),
                 "python": platform.python_version(), "numpy": np.__version__, "cpu_count": os.cpu_count(),
                 "load_at_start": list(os.getloadavg()), "finished": None},
        "plan": [], "rows": {}, "bench": None, "provenance": provenance or made_by(),
    }
    write = lambda: cli.atomic_write_text(json_path, json.dumps(data, indent=1, default=float))  # noqa: E731
    write()
    # Timing first, alone, so that the worker pool does not load the machine during it.
    data["bench"] = benchmark(s["laws"], s["bench_sizes"], s["bench_steps"], seed, s["bench_repeats"],
                              s["shield_options"], dim)
    write()
    grid = validate.table_grid(s)
    data["plan"] = [validate.plan_entry(cell) for cell in grid]
    tasks = validate.cell_tasks(grid, per_seed=False)  # every seed of a cell in its one batch, the longest first
    if cell_budget is not None:
        s["cell_budget"] = cell_budget
        data["not_run"] = {}
        probes = run_grid([(key, cell) for _, key, cell in tasks], _probe_task, jobs, progress,
                          "ca-bench laws: probing", labels=[key for _, key, _ in tasks])
        data["probes"] = dict(probes)  # every cell's measured cost (a run stopped early cites them)
        for key, probe in probes:
            if probe.get("projected_s", 0.0) > cell_budget:
                data["not_run"][key] = probe
        tasks = [task for task in tasks if task[1] not in data["not_run"]]
        write()

    def save(_index: int, done: tuple) -> None:
        _, key, result = done
        data["rows"][key] = result
        write()

    run_grid(tasks, validate.run_task, jobs, progress, "ca-bench laws", labels=[task[1] for task in tasks],
             on_result=save)
    data["meta"]["finished"] = time.strftime("%Y-%m-%d %H:%M:%S %Z")
    data["meta"]["runtime_s"] = time.time() - started
    data["meta"]["load_at_end"] = list(os.getloadavg())
    data["totals"] = law_totals(data)  # the page's per-law table, in the JSON too
    write()
    cli.atomic_write_text(out / "leaderboard.md", render_markdown(data))
    plot(data, out / "leaderboard.png")
    return data


# ---------------------------------------------------------------- report


def _fmt(value: Any, digits: int) -> str:
    if value is None:
        return "—"
    if isinstance(value, float) and not np.isfinite(value):
        return str(value)
    return f"{value:.{digits}f}" if digits else f"{int(value)}"


def _duration(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 600 else f"{seconds / 60:.0f} min"


def _counters(result: dict[str, Any]) -> str:
    counters = result.get("counters")
    if not counters:
        return "—"
    return ", ".join(f"{name} {count}" for name, count in counters.items())


def law_totals(data: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Per law, over its finished cells: cells, violations, cells with violations, worst separation,
    mean of the cells' mean corrections, deadlocked vehicles, mean of the cells' timely goals (None where no cell
    recorded it: results from before the metric), summed counters."""
    totals = {}
    for law in data["meta"]["settings"]["laws"]:
        done = [data["rows"][c["key"]] for c in data["plan"]
                if c["law"] == law and data["rows"].get(c["key"], {}).get("status") == "done"]
        if not done:
            continue
        counters: dict[str, int] = {}
        for r in done:
            for name, count in (r.get("counters") or {}).items():
                counters[name] = counters.get(name, 0) + count
        timely = [r["timely_goals"] for r in done if r.get("timely_goals") is not None]
        totals[law] = {
            "cells": len(done), "violations": sum(r["violations"] for r in done),
            "cells_with_violations": sum(r["violations"] > 0 for r in done),
            "worst_min_separation": min(r["min_separation"] for r in done),
            "mean_correction": float(np.mean([r["mean_correction"] for r in done])),
            "deadlocked": sum(r["deadlocked"] for r in done),
            "timely_goals": float(np.mean(timely)) if timely else None, "counters": counters,
        }
    return totals


def _seeds_span(seeds: Sequence[int]) -> str:
    """``0..4`` for consecutive seeds (as the pages have always said), else their ``--seeds`` text."""
    if list(seeds) == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"{seeds[0]}..{seeds[-1]}"
    return seeds_text(seeds)


#: Settings two leaderboard runs must share for one's cells to replace the other's (with their defaults).
MERGE_SETTINGS = {"d_min": None, "a_max": None, "t_sim": None, "quick": False, "conditions": {}, "compensate": True,
                  "dim": 2}


def merge_reruns(base: dict[str, Any], rerun: dict[str, Any]) -> dict[str, Any]:
    """``base`` with the finished cells of ``rerun`` in place of its own: a law's row rerun (after a change of its
    default, say) on a page of many laws, without running the others again.

    Args:
        base, rerun: ``leaderboard.json`` objects of the same settings (:data:`MERGE_SETTINGS`, and the same
            episode seeds); ``rerun`` may have run part of the laws and rows.

    Returns:
        A new object (the inputs are not changed): ``rows`` with the rerun's finished cells of ``base``'s plan, and
        ``reruns`` (appended to) recording the rerun's provenance, timing, compute-time table and the cells it
        replaced (``keys``), which :func:`render_markdown` names.

    Raises:
        ValueError: the settings differ (naming the first), the rerun was merged already, or it finished no cell
            of ``base``'s plan.
    """
    settings, other = base["meta"]["settings"], rerun["meta"]["settings"]
    for key, default in MERGE_SETTINGS.items():
        if settings.get(key, default) != other.get(key, default):
            raise ValueError(f"rerun: its {key} {other.get(key, default)!r} differs from the base run's "
                             f"{settings.get(key, default)!r}; the cells would not compare")
    if recorded_seeds(settings) != recorded_seeds(other):
        raise ValueError(f"rerun: its seeds {recorded_seeds(other)} differ from the base run's "
                         f"{recorded_seeds(settings)}")
    made = rerun.get("provenance")
    if made and any(entry.get("provenance") == made for entry in base.get("reruns", [])):
        raise ValueError("rerun: it is merged into the base run already")
    planned = {c["key"] for c in base["plan"] if c["status"] == "todo"}
    keys = [key for key, row in rerun["rows"].items() if key in planned and row.get("status") == "done"]
    if not keys:
        raise ValueError("rerun: it finished no cell of the base run's plan")
    merged = json.loads(json.dumps(base))
    merged["rows"].update({key: json.loads(json.dumps(rerun["rows"][key])) for key in keys})
    meta = rerun["meta"]
    merged.setdefault("reruns", []).append({
        "provenance": made, "keys": keys, "laws": sorted({key.split("|")[0] for key in keys}),
        "shield_options": other.get("shield_options") or {}, "bench": rerun.get("bench"),
        **{name: meta.get(name) for name in ("started", "finished", "runtime_s", "load_at_start", "load_at_end")}})
    if "totals" in merged:
        merged["totals"] = law_totals(merged)
    return merged


def _rerun_lines(data: dict[str, Any]) -> list[str]:
    """Markdown paragraphs: each rerun merged into the page (:func:`merge_reruns`) and the hand-written notes."""
    lines = [line for note in data.get("notes", []) for line in (note, "")]
    for k, entry in enumerate(data.get("reruns", []), 1):
        made = entry.get("provenance") or {}
        by_law = Counter(key.split("|")[0] for key in entry["keys"])
        cells = ", ".join(f"`{law}` ({count})" for law, count in by_law.items())
        options = "; ".join(f"`{law}` with " + ", ".join(f"{key} = {value}" for key, value in o.items())
                            for law, o in entry.get("shield_options", {}).items() if o)
        load = entry.get("load_at_start")
        text = (f"**Rerun {k}.** The cells of {cells} on this page, and their lines in the summaries, come from "
                f"`{made.get('command', 'a run without provenance')}` at commit "
                f"{short_commit(str(made.get('commit', '?')))} ({str(made.get('date', '?'))[:16].replace('T', ' ')} UTC)"
                + (f", {entry['runtime_s'] / 60:.1f} min" if entry.get("runtime_s") else "")
                + (f", load average at start {load[0]:.2f}" if load else "")
                + (f", {options}" if options else "") + ", merged into the run above by "
                f"`{(entry.get('merged_by') or {}).get('command', 'python -m train.leaderboard_merge')}`"
                + (f" at commit {short_commit(str(entry['merged_by']['commit']))}"
                   if (entry.get("merged_by") or {}).get("commit") else "")
                + ". Every other cell is the run above's.")
        bench = entry.get("bench") or {}
        if bench.get("laws"):
            text += (" Its own compute time per step (ms for all N vehicles, measured as the table below, in its run; "
                     "the table below is the first run's): " + "; ".join(
                         f"`{law}` " + ", ".join(f"N = {r['n_agents']} {r['median_ms']:.3f}" for r in rows)
                         for law, rows in bench["laws"].items()) + ".")
        lines += [text, ""]
    return lines


def render_markdown(data: dict[str, Any]) -> str:
    """``leaderboard.md`` from ``leaderboard.json``'s contents."""
    s, meta = data["meta"]["settings"], data["meta"]
    seeds = recorded_seeds(s)
    flags = ((" --preset quick" if s["quick"] else "") + f" --seed {s['seed']}"
             + (f" --seeds {seeds_text(seeds)}" if seeds != [s["seed"]] else "") + f" --jobs {s['jobs']}")
    if s.get("conditions"):
        flags += f" --conditions '{json.dumps(s['conditions'])}'"
    if s.get("cell_budget") is not None:
        flags += f" --cell-budget {s['cell_budget']:g}"
    dim = s.get("dim", 2)
    if dim != 2:
        flags += f" --dim {dim}"
    changed = {law: options for law, options in (s.get("shield_options") or {}).items() if options}
    if changed:
        flags += " --shield " + ",".join(s["laws"]) + "".join(
            f" --shield-option {key}={json.dumps(value)}"
            for options in changed.values() for key, value in options.items())
    defaults = "Every law runs with its defaults" + ("" if not changed else " except " + "; ".join(
        f"`{law}` with " + ", ".join(f"{key} = {value}" for key, value in options.items())
        for law, options in changed.items()))
    lines = [
        "# Leaderboard: every shield law on the validation scenarios", "",
        markdown_header(data.get("provenance"), command=f"ca-bench laws{flags}"), "",
        f"Started {meta['started']}, finished "
        f"{meta.get('finished') or 'NOT FINISHED (partial results)'}"
        + (f", runtime {meta['runtime_s'] / 60:.1f} min" if meta.get("runtime_s") else "") + ". "
        f"Raw numbers: `leaderboard.json`; plot: `leaderboard.png`. Python {meta['python']}, numpy {meta['numpy']}, "
        f"{meta['cpu_count']} CPU cores, load average at start {meta['load_at_start'][0]:.2f}"
        + (f", at end {meta['load_at_end'][0]:.2f}" if meta.get("load_at_end") else "")
        + " (the machine was shared with other work: compare times only within this run).", "",
        *_rerun_lines(data),
        f"dt = {DT:g} s, d_min = {s['d_min']:g} m, a_max = {s['a_max']:g} m/s², {len(seeds)} episode(s) per cell "
        f"(seeds {_seeds_span(seeds)}), episodes of {s['t_sim']:g} s "
        + ("" if s["quick"] else f"({', '.join(f'{r} {t:g} s' for r, t in validate.ROW_T_SIM.items())}) ")
        + f"with `start_check=\"off\"`. {defaults}: `cbf` gamma = 1, D_s = d_min + 0.1 m, "
        "16-gon, 10 nearest neighbours (shield/cbf.py); `orca` radius d_min/2 + 0.1 m, 3 s horizon, "
        "15 m neighbour distance, 10 neighbours (shield/orca.py). Metrics as defined in ca_env/episode.py, "
        "counted from the vehicles' actual positions. Counters: `orca_projection_binds` = vehicle-steps where "
        "ORCA's velocity change needed more than a_max (its guarantee ends there); `orca_fallbacks` = non-finite "
        "ORCA output (braked); `cbf_infeasible` = vehicle-steps whose barrier QP was infeasible (braked). Timely goals: "
        "the share of vehicles that reach their goal within twice their unshielded time (ca_env/episode.py; — in "
        "results recorded before the metric).", "",
        *([f"**dim = {dim}**: the vehicles fly in {dim} dimensions (`EnvConfig(dim={dim})`, docs/three-d.md); "
           "a planar law's cells are n/a and it is not timed.", ""] if dim != 2 else []),
        "## Per law, over all cells", "",
        "| law | cells | violations | cells with violations | worst min sep. (m) | mean of mean corr. (m/s²) "
        "| deadlocked | mean timely goals | counters |", "|---|---|---|---|---|---|---|---|---|",
    ]
    for law, t in law_totals(data).items():
        counters = ", ".join(f"{k} {v}" for k, v in t["counters"].items()) or "—"
        lines.append(f"| {law} | {t['cells']} | {t['violations']} | {t['cells_with_violations']} | "
                     f"{t['worst_min_separation']:.3f} | {t['mean_correction']:.3f} | {t['deadlocked']} | "
                     f"{_fmt(t['timely_goals'], 3)} | {counters} |")
    bench = data.get("bench") or {}
    if bench.get("laws"):
        sizes = bench["sizes"]
        lines += ["", "## Compute time per step (all vehicles)", "",
                  f"ms per call for all N vehicles of a `random` GoalSeeker episode of {bench['steps']} steps under the "
                  f"law (train/bench.py `bench_shield`): median over the recorded states of the fastest of "
                  f"{bench['repeats']} replays; in brackets the median of the call made in the loop. One process, "
                  "measured one law after the other in this run.", "",
                  "| law | " + " | ".join(f"N = {n}" for n in sizes) + " |", "|---|" + "---|" * len(sizes)]
        for law, rows in bench["laws"].items():
            by_n = {r["n_agents"]: r for r in rows}
            cells = [f"{by_n[n]['median_ms']:.3f} ({by_n[n]['in_loop_median_ms']:.3f})" if n in by_n else "n/a"
                     for n in sizes]
            lines.append(f"| {law} | " + " | ".join(cells) + " |")
    not_run = data.get("not_run") or {}
    if not_run:
        lines += ["", f"**{len(not_run)} cell(s) not run**: `--cell-budget {s.get('cell_budget'):g}` s. Each cell was "
                  f"first probed ({PROBE_STEPS} steps after one warm-up step, train/leaderboard.py `probe_cell`), and a "
                  "cell whose projected run time exceeded the budget was left out; its row below gives the measured "
                  "cost. The first steps are measured, so for scenes that start apart the projection is a lower "
                  "bound. Per law: " + ", ".join(f"{law} {count}" for law, count in Counter(
                      c["law"] for c in data["plan"] if c["key"] in not_run).items()) + "."]
    lines += ["", "## Every cell", ""]
    header = "| law | " + " | ".join(label for _, label, _ in COLUMNS) + " | counters | certified start |"
    for row in s["rows"]:
        for nominal in s["nominals"]:
            cells = [c for c in data["plan"] if c["row"] == row and c["nominal"] == nominal]
            if not cells:
                continue
            first = cells[0]
            lines += [f"### {row} ({first['scenario']}, N = {first['n_agents']}), "
                      f"{validate.NOMINAL_NAMES[nominal]}, {first['t_sim']:g} s", "",
                      header, "|---" * (len(COLUMNS) + 3) + "|"]
            for cell in cells:
                result = data["rows"].get(cell["key"])
                lead = f"| {cell['law']} |"
                if cell["status"] == "n/a" and cell.get("na") == "dim":
                    lines.append(f"{lead} n/a: planar law |" + " |" * (len(COLUMNS) + 1))
                elif cell["status"] == "n/a":
                    lines.append(f"{lead} n/a (N = {law_n_agents(cell['law'])} only) |" + " |" * (len(COLUMNS) + 1))
                elif result is None and "s_per_step" in (data.get("probes") or {}).get(cell["key"], {}):
                    probe = data["probes"][cell["key"]]
                    why = "" if cell["key"] in (data.get("not_run") or {}) else "the run stopped before it; "
                    lines.append(f"{lead} not run ({why}cost: measured {probe['s_per_step']:.3g} s per step over its "
                                 f"first {probe['probe_steps']} steps, {_duration(probe['projected_s'])} projected for "
                                 f"{cell['max_steps']} steps) |" + " |" * (len(COLUMNS) + 1))
                elif result is None:
                    lines.append(f"{lead} not run |" + " |" * (len(COLUMNS) + 1))
                elif result.get("status") == "error":
                    lines.append(f"{lead} error: {result['error']} |" + " |" * (len(COLUMNS) + 1))
                else:
                    values = " | ".join(_fmt(result.get(key), digits) for key, _, digits in COLUMNS)
                    certified = result.get("certified_start")
                    lines.append(f"{lead} {values} | {_counters(result)} | "
                                 f"{'—' if certified is None else 'yes' if certified else 'no'} |")
            lines.append("")
    return "\n".join(lines) + "\n"


def plot(data: dict[str, Any], path: Path) -> None:
    """Mean correction against violations, one point per cell and law (the invasiveness-safety trade-off)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(7.0, 4.5))
    markers = "os^Dvp*hX"
    for k, law in enumerate(data["meta"]["settings"]["laws"]):
        done = [data["rows"][c["key"]] for c in data["plan"]
                if c["law"] == law and data["rows"].get(c["key"], {}).get("status") == "done"]
        if not done:
            continue
        x = [r["mean_correction"] for r in done]
        y = [r["violations"] for r in done]
        axes.scatter(x, y, marker=markers[k % len(markers)], alpha=0.6, label=law)
    axes.set_yscale("symlog", linthresh=1.0)
    axes.set_xlabel("mean correction |applied - proposed| per agent-step (m/s²)")
    axes.set_ylabel("violating pair-steps (symlog)")
    axes.set_title(f"Invasiveness against safety, one point per cell (dt = {DT:g} s)", fontsize=10)
    axes.grid(alpha=0.3)
    axes.legend(fontsize=8)
    figure.tight_layout()
    with cli.atomic_path(path) as tmp:
        figure.savefig(tmp, dpi=120)
    plt.close(figure)


# ---------------------------------------------------------------- command line


@dataclass
class LawsArgs:
    """Arguments of ``ca-bench laws``: each field is a flag (:mod:`train.cli`)."""

    out: str = cli.out_arg("results/leaderboard", help="output folder for leaderboard.md, leaderboard.json and "
                                                       "leaderboard.png")
    preset: str = cli.preset_arg("standard", validate.PRESETS, help="standard: the sizes of docs/leaderboard.md; "
                                                                    "quick: tiny sizes (for tests)")
    seed: int = cli.seed_arg(0, help="first seed of every cell")
    seeds: list[int] | None = cli.seeds_arg(help="the episodes of every cell, one per seed (default: --seed)")
    jobs: int = cli.jobs_arg(2, help="worker processes over cells")
    rows: list[str] | None = cli.list_arg(None, item=str, what="row ids", choices=[r[0] for r in validate.ROWS],
                                          metavar="ROW", help="comma-separated rows to run (default: all)")
    shield: list[str] | None = cli.shield_arg(None, many=True, help="comma-separated laws (default: all)")
    shield_options: dict[str, Any] = cli.arg(factory=dict, flag="--shield-option", action="append",
                                             type=cli.key_value, metavar="KEY=VALUE",
                                             help="option of the one law given with --shield (repeatable); VALUE "
                                                  "is parsed as JSON when possible")
    conditions: str | None = cli.conditions_arg(help="the communication and sensing link of every cell (the "
                                                     "compute times are measured without it)")
    dim: int = cli.dim_arg(help="D, the dimension the vehicles fly in (EnvConfig.dim): 2 (the plane) or 3 (space; a "
                                "planar law's cells are n/a and it is not timed)")
    cell_budget: float | None = cli.arg(None, type=cli.positive_float, metavar="S",
                                        help="seconds: probe every cell for a few steps first and leave out each cell "
                                             "whose projected run time exceeds S; the page lists it as not run, with "
                                             "its measured cost per step (default: run every cell)")
    progress: bool = cli.progress_arg()

    @property
    def quick(self) -> bool:
        """``--preset quick``: tiny sizes."""
        return self.preset == "quick"

    def validate(self) -> None:
        cli.check_output_dir(self.out, "--out")
        if self.preset not in validate.PRESETS:
            raise ValueError(f"argument --preset: must be one of {list(validate.PRESETS)}, got {self.preset!r}")
        self.shield_options = cli.one_law_options(self.shield, self.shield_options, [DT])
        cli.check_conditions(cli.env_conditions(self.conditions, "--conditions"), "--conditions")
        for law in self.shield or ():  # a planar law named at dim 3: exit 2 (unnamed, its cells are n/a)
            try:
                check_law_dim(law, self.dim)
            except ValueError as error:
                raise ValueError(f"argument --shield: {error}") from None


def main(args: LawsArgs, provenance: dict[str, Any] | None = None) -> int:
    """Run ``ca-bench laws`` (called by :func:`train.bench.main`, which gives the command's ``provenance``);
    exit code 0, 1 when a cell failed."""
    out = Path(args.out)
    options = {args.shield[0]: args.shield_options} if args.shield_options else None
    data = run_leaderboard(out, args.quick, args.seed, args.seeds, args.jobs, args.rows, args.shield, args.progress,
                           options, cli.env_conditions(args.conditions, "--conditions"), provenance, args.dim,
                           args.cell_budget)
    for law, t in law_totals(data).items():
        print(f"{law}: {t['violations']} violations in {t['cells_with_violations']} of {t['cells']} cells, mean "
              f"correction {t['mean_correction']:.3f} m/s^2, {t['deadlocked']} deadlocked", file=sys.stdout)
    print(f"wrote {out / 'leaderboard.md'}, {out / 'leaderboard.json'} and {out / 'leaderboard.png'} in "
          f"{data['meta']['runtime_s']:.0f} s")
    errors = [key for key, r in data["rows"].items() if r.get("status") == "error"]
    if errors:
        print(f"ca-bench laws: {len(errors)} cell(s) failed, e.g. {errors[0]}: {data['rows'][errors[0]]['error']}",
              file=sys.stderr)
        return 1
    return 0
