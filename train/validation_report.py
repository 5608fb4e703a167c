"""The report of ``ca-validate``: ``validation.md`` rendered from ``validation.json``.

Kept apart from :mod:`train.validate`, which runs the suite: this module only turns its
raw numbers into prose and tables, so the report can be rebuilt from the JSON alone
(``ca-validate --report-only``).
"""

from __future__ import annotations

import json
import math
from typing import Any

from shield.registry import claims_safety
from train.provenance import markdown_header
from train.seeds import recorded_seeds, seeds_text
from train.validation_settings import AVOID_CASES, GOAL_TARGET, GOAL_TARGET_SCENARIOS, NOMINAL_NAMES, PAPER_TABLE_I, settings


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


#: Settings that must agree between a validation.json and a rerun merged into it (the rows would not compare).
MERGE_KEYS = ("rows", "dts", "t_sim", "t_sim_fine", "nominals", "d_min", "a_max", "conditions", "compensate",
              "quick", "seed", "dim")


def merge_rerun(base: dict[str, Any], rerun: dict[str, Any]) -> dict[str, Any]:
    """``base`` with its scenario-table rows replaced by those of ``rerun`` (a ca-validate run of part of the table).

    The rerun's provenance is kept under ``base["reruns"]`` with the laws it covers, so the report names both
    runs. Raises ``ValueError`` when the two runs' settings differ (``MERGE_KEYS``), when the rerun has no table
    rows, or when it has a row the base table does not plan.
    """
    settings_rerun = rerun["meta"]["settings"]
    # a base written before a setting was recorded ran at that setting's default
    settings_base = {**settings(base["meta"]["settings"]["quick"], 0, 1), **base["meta"]["settings"]}
    differ = [key for key in MERGE_KEYS if key in settings_rerun and settings_rerun[key] != settings_base.get(key)
              and not (key == "rows" and set(settings_rerun[key]) <= set(settings_base.get(key, ())))]
    if differ:
        raise ValueError(f"the rerun's settings differ from the base run's in {differ}")
    rows = {key: row for key, row in rerun.get("table", {}).get("rows", {}).items() if row.get("status") == "done"}
    if not rows:
        raise ValueError("the rerun has no finished table rows")
    planned = {cell["key"] for cell in base["table"]["plan"]}
    unknown = sorted(set(rows) - planned)
    if unknown:
        raise ValueError(f"the rerun has rows the base table does not plan: {unknown[:3]}")
    merged = json.loads(json.dumps(base))
    merged["table"]["rows"].update(rows)
    laws = sorted({key.split("|")[0] for key in rows})
    merged.setdefault("reruns", []).append({"provenance": rerun.get("provenance"), "laws": laws, "rows": len(rows)})
    return merged


def rerun_lines(data: dict[str, Any]) -> list[str]:
    """The report's sentences naming each rerun merged into the table (``merge_rerun``), each with its ``note``
    where the merged JSON gives one (a sentence written into ``validation.json``'s ``reruns`` entry)."""
    lines = []
    for rerun in data.get("reruns", ()):
        made = rerun.get("provenance") or {}
        lines += [f"Section 3's {rerun['rows']} rows of {', '.join(f'`{law}`' for law in rerun['laws'])} were rerun "
                  f"by `{made.get('command', 'an unrecorded command')}` at commit {str(made.get('commit'))[:7]} "
                  f"({str(made.get('date', ''))[:10]}) on {made.get('machine', {}).get('cores', '?')} CPU cores and "
                  "replace the rows of the run above (`ca-validate --report-only --merge`); every other figure is "
                  "the run above's." + (f" {rerun['note']}" if rerun.get("note") else ""), ""]
    return lines


def command_line(s: dict[str, Any]) -> str:
    """The ``ca-validate`` command that ran with settings ``s``: the flags that differ from their defaults."""
    default = settings(s["quick"], s["seed"], s["jobs"])
    flags = ["ca-validate"] + (["--preset quick"] if s["quick"] else []) + [f"--seed {s['seed']}", f"--jobs {s['jobs']}"]
    if s.get("sections", [1, 2, 3, 4]) != [1, 2, 3, 4]:
        flags.append("--sections " + ",".join(str(k) for k in s["sections"]))
    for key, flag in (("rows", "--rows"), ("laws", "--shield"), ("dts", "--dts")):
        if s.get(key, default[key]) != default[key]:
            flags.append(f"{flag} " + ",".join(f"{v:g}" if isinstance(v, float) else str(v) for v in s[key]))
    for options in (s.get("shield_options") or {}).values():
        flags += [f"--shield-option {key}={json.dumps(value)}" for key, value in options.items()]
    for key, flag in (("t_sim", "--t-sim"), ("t_sim_fine", "--t-sim-fine")):
        if s.get(key, default[key]) != default[key]:
            flags.append(f"{flag} {s[key]:g}")
    if s.get("conditions"):
        flags.append(f"--conditions '{json.dumps(s['conditions'])}'")
    if s.get("dim", 2) != 2:
        flags.append(f"--dim {s['dim']}")
    if not s.get("compensate", True):
        flags.append("--no-compensate")
    seeds = recorded_seeds(s)
    if seeds != [s["seed"]]:
        flags.append(f"--seeds {seeds_text(seeds)}")
    return " ".join(flags)


def render_markdown(data: dict[str, Any]) -> str:
    s = data["meta"]["settings"]
    meta = data["meta"]
    lines = ["# Shield validation", ""]
    lines += [  # the command recorded when the suite ran; before provenance was recorded, the settings as flags
        markdown_header(data.get("provenance"), command=command_line(s)),
        f"Started {meta['started']}, finished {meta.get('finished') or 'NOT FINISHED (partial results)'}"
        + (f", runtime {meta['runtime_s'] / 60:.1f} min" if meta.get("runtime_s") else "") + ".",
        f"Raw numbers: `validation.json`. Python {meta['python']}, numpy {meta['numpy']}, {meta['cpu_count']} CPU cores; "
        f"load average at start {meta['load_at_start'][0]:.2f}" + (f", at end {meta['load_at_end'][0]:.2f}" if meta.get("load_at_end") else "") + ".",
        "Rebuild this file from the JSON with `ca-validate --report-only --out <dir>`.",
        "",
    ] + rerun_lines(data)
    if s["quick"]:
        lines += ["**Quick mode**: tiny sizes for tests; these numbers are not the validation results.", ""]
    if s.get("dim", 2) != 2:
        lines += [f"**dim = {s['dim']}**: the table's vehicles fly in {s['dim']} dimensions (`EnvConfig(dim="
                  f"{s['dim']})`, docs/three-d.md); a planar law's rows are n/a.", ""]
    for law, options in (s.get("shield_options") or {}).items():
        lines += [f"The `{law}` law ran with the options {json.dumps(options)} (`--shield-option`) in its table rows "
                  "and its compute time; every other law at its defaults.", ""]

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
            f"N = 2, batch size = encounters) with per-encounter initial states given to `reset` as per-copy options, through `train.rollout.rollout`. dt = {s['mc_dt']} s, "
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
            (f"One episode per row, reset seed {s['seed']}." if recorded_seeds(s) == [s["seed"]] else
             f"One episode per row, one row per reset seed of {seeds_text(recorded_seeds(s))}.")
            + f" Fixed simulated time T_sim = {s['t_sim']:g} s per row"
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
            "- *deadlocked vehicles* (ca_env/episode.py): vehicles that did not reach their goal and moved less than 1 m over "
            "the last 10 s of the episode (only counted in episodes at least 10 s long): stuck, not merely slow.",
            f"- *goal target* {100 * GOAL_TARGET:.0f} %: meaningful only for scenarios with distinct goals (crossing, random, "
            "antipodal, line); rings and converging_ring send every vehicle to the same point. Robust GoalSeeker rows below "
            "it on crossing/random/antipodal are marked \"below target\"; line rows are shown but not marked. Pursuer rows "
            "do not seek goals, so their goal share is not a target.",
            "- *certified start*: whether the start meets the robust law's certified start condition "
            "(`shield.robust.certified_start`: every pair's stopping segments at least d_min apart), the condition its "
            "safety claim needs; rows run with `start_check=\"off\"` so that every start is reported (— for laws that "
            "state no such condition).",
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
        header = ("| law | scenario | N | dt (s) | nominal | certified start | violations | min separation (m) | "
                  "intervention rate | mean correction (m/s^2) | goals reached | deadlocked vehicles | steps | note |")
        for law in s["laws"]:
            cells = [c for c in plan if c["law"] == law]
            lines += [f"### law `{law}`", "", header, "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
            shown_na = set()
            for c in cells:
                base = f"| {law} | {c['scenario']} | {c['n_agents']} |"
                if c["status"] == "n/a":
                    if c["row"] not in shown_na:
                        shown_na.add(c["row"])
                        why = ("n/a: planar law" if c.get("na") == "dim"
                               else "n/a — law defined for N=2 only")
                        lines.append(base + f" all | both | {why} | | | | | | | | |")
                    continue
                r = rows.get(c["key"])
                lead = base + f" {c['dt']:g} | {NOMINAL_NAMES[c['nominal']]} |"
                incomplete = _incomplete_row(lead, r, 8, not_run="not run (interrupted)")
                if incomplete:
                    lines.append(incomplete)
                    continue
                notes = []
                if c["t_sim"] != s["t_sim"]:
                    notes.append(f"T_sim {c['t_sim']:g} s")
                viol = str(r["violations"])
                if claims_safety(law) and r["violations"] > 0:
                    viol = f"**FAIL {r['violations']}**"
                    notes.append("**FAIL**")
                if (law == "robust" and c["nominal"] == "goal" and c["scenario"] in GOAL_TARGET_SCENARIOS
                        and r["goals_reached"] < GOAL_TARGET):
                    notes.append("below target")
                certified = {True: "yes", False: "**no**", None: "—"}[r.get("certified_start")]
                lines.append(lead + f" {certified} | {viol} | {r['min_separation']:.3f} | {100 * r['intervention_rate']:.2f} % | "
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
            "vehicle, Matlab on one core of a 2.16 GHz Core Duo (docs/paper-notes.md section 7); the paper's decentralized law runs on "
            "each vehicle, ours computes all vehicles in one vectorised call, so per-vehicle figures are not like for like.",
            "",
            *([f"This section was run again on its own after the suite: {meta['bench_rerun']}.", ""]
              if meta.get("bench_rerun") else []),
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
