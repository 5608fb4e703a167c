"""Tables of a parameter sweep of one law on the leaderboard's rows (docs/cbf-sweep.md).

Each variant is one ``ca-bench laws --shield LAW [--shield-option KEY=VALUE ...] --out DIR``
run (:mod:`train.leaderboard`); :func:`render_sweep` lays the runs' ``leaderboard.json``
side by side: the commands with their start times and durations, the totals per variant
(:func:`variant_totals`) and every cell. Nothing is re-measured here: every figure is the
leaderboard's own (:mod:`ca_env.episode` metrics, counted from the vehicles' actual
positions), plus the impulse (:func:`cell_impulse`).

    from train.sweep import load_variant, render_sweep
    print(render_sweep([load_variant("gamma = 0.1", "/tmp/cbf-gamma-0.1"),
                        load_variant("gamma = 1", "/tmp/cbf-gamma-1")]))
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from shield import LAWS
from train import validate
from train.leaderboard import DT, law_totals
from train.provenance import runs_header, short_commit
from train.seeds import recorded_seeds, seeds_text


@dataclass(frozen=True)
class Variant:
    """One column of a sweep: ``law``'s cells in one leaderboard run.

    Attributes:
        label: the column's name.
        data: the run's ``leaderboard.json`` contents.
        law: the law whose cells are shown (one of the run's laws).
        source: where the run was written (for the command line shown).
    """

    label: str
    data: dict[str, Any]
    law: str
    source: str = "DIR"

    def __post_init__(self) -> None:
        laws = self.data["meta"]["settings"]["laws"]
        if self.law not in laws:
            raise ValueError(f"variant {self.label!r}: law {self.law!r} is not in its run (laws {laws})")


def load_variant(label: str, path: str | Path, law: str | None = None) -> Variant:
    """A :class:`Variant` from a ``ca-bench laws`` output folder (or its ``leaderboard.json``).

    ``law`` may be left out when the run has exactly one law.

    Raises:
        ValueError: ``law`` left out of a run of several laws.
    """
    path = Path(path)
    json_path = path / "leaderboard.json" if path.is_dir() else path
    data = json.loads(json_path.read_text())
    laws = data["meta"]["settings"]["laws"]
    if law is None:
        if len(laws) != 1:
            raise ValueError(f"variant {label!r}: {json_path} has laws {laws}; name one")
        law = laws[0]
    return Variant(label, data, law, str(json_path.parent))


def cell_impulse(result: dict[str, Any], n_agents: int, dt: float = DT) -> float:
    """The correction summed over the episode, per vehicle (m/s): mean correction times duration.

    ``mean_correction`` (m/s^2) is averaged over ``agent_steps`` (:mod:`ca_env.episode`),
    so ``mean_correction * agent_steps / n_agents * dt``; with several episodes per cell,
    the mean over them. An episode ends when every vehicle has reached its goal, so a
    lower mean correction over a shorter episode can hide a larger total (docs/robust-selection.md).
    """
    episodes = len(result.get("seeds", [0]))
    return float(result["mean_correction"] * result["agent_steps"] / (n_agents * episodes) * dt)


def _cells(variant: Variant) -> dict[tuple[str, str], tuple[dict[str, Any], dict[str, Any]]]:
    """``(row, nominal) -> (plan cell, result)`` of the variant's finished cells."""
    rows = variant.data["rows"]
    return {(c["row"], c["nominal"]): (c, rows[c["key"]]) for c in variant.data["plan"]
            if c["law"] == variant.law and rows.get(c["key"], {}).get("status") == "done"}


def variant_totals(variant: Variant) -> dict[str, Any]:
    """The leaderboard's per-law totals (:func:`train.leaderboard.law_totals`) of the variant's law, plus
    ``mean_impulse`` (mean over the cells of :func:`cell_impulse`, m/s) and ``goalseeker_goals`` (mean
    fraction of goals reached over the GoalSeeker cells; ``None`` if there are none).

    Raises:
        ValueError: the variant has no finished cell.
    """
    totals = law_totals(variant.data).get(variant.law)
    if totals is None:
        raise ValueError(f"variant {variant.label!r}: no finished cell of {variant.law!r}")
    cells = _cells(variant).values()
    goals = [r["goals_reached"] for c, r in cells if c["nominal"] == "goal"]
    return {**totals, "mean_impulse": float(np.mean([cell_impulse(r, c["n_agents"]) for c, r in cells])),
            "goalseeker_goals": float(np.mean(goals)) if goals else None}


def command(variant: Variant) -> str:
    """The ``ca-bench laws`` command line that wrote the variant's run (from its recorded settings)."""
    s = variant.data["meta"]["settings"]
    parts = ["ca-bench laws"] + (["--preset quick"] if s.get("quick") else [])
    if list(s["laws"]) != list(LAWS):
        parts.append("--shield " + ",".join(s["laws"]))
    if s.get("seed", 0) != 0:
        parts.append(f"--seed {s['seed']}")
    seeds = recorded_seeds(s)
    if seeds != [s.get("seed", 0)]:
        parts.append(f"--seeds {seeds_text(seeds)}")
    parts.append(f"--jobs {s['jobs']}")
    if s.get("rows") and list(s["rows"]) != [r[0] for r in validate.ROWS]:
        parts.append("--rows " + ",".join(s["rows"]))
    for options in (s.get("shield_options") or {}).values():
        parts += [f"--shield-option {key}={json.dumps(value)}" for key, value in options.items()]
    parts.append(f"--out {variant.source}")
    return " ".join(parts)


def _fmt(value: float | None, digits: int) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


def _counters(counters: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in counters.items()) or "—"


def render_sweep(variants: Sequence[Variant], level: int = 2) -> str:
    """Markdown of a sweep: the runs' provenance, runs, totals per variant and every cell (tables only; the caller
    adds the prose). The first line names the commits, dates and machines recorded in the runs' JSONs.

    ``level``: the markdown depth of the sections' headings (2: ``##``), so that several sweeps fit in one page.

    Raises:
        ValueError: no variants, a variant without a finished cell, or two labels alike.
    """
    if not variants:
        raise ValueError("render_sweep: no variants")
    labels = [v.label for v in variants]
    if len(set(labels)) != len(labels):
        raise ValueError(f"render_sweep: labels repeat: {labels}")
    totals = [variant_totals(v) for v in variants]
    cells = [_cells(v) for v in variants]
    h2, h3 = "#" * level, "#" * (level + 1)
    lines = [runs_header([v.data.get("provenance") for v in variants], "`ca-bench laws` runs"), "", f"{h2} Runs", ""]
    for v in variants:
        meta = v.data["meta"]
        runtime = f", {meta['runtime_s'] / 60:.1f} min" if meta.get("runtime_s") else ", NOT FINISHED"
        made = v.data.get("provenance")
        at = f" at commit {short_commit(str(made.get('commit', 'unknown')))}" if made else ""
        lines.append(f"* {v.label}: `{command(v)}` (`{v.law}` cells{at}; started {meta['started']}{runtime})")
    n_cells = sorted({t["cells"] for t in totals})
    lines += ["", f"{h2} Totals over the {' / '.join(map(str, n_cells))} cells", "",
              "| variant | violations | cells with violations | worst min sep. (m) | mean of mean corr. (m/s²) "
              "| mean impulse (m/s) | deadlocked | GoalSeeker goals (mean) | counters |",
              "|---|---|---|---|---|---|---|---|---|"]
    for v, t in zip(variants, totals):
        lines.append(f"| {v.label} | {t['violations']} | {t['cells_with_violations']} | {t['worst_min_separation']:.3f} "
                     f"| {t['mean_correction']:.3f} | {t['mean_impulse']:.1f} | {t['deadlocked']} "
                     f"| {_fmt(t['goalseeker_goals'], 3)} | {_counters(t['counters'])} |")
    keys: list[tuple[str, str]] = []
    for c in cells:
        keys += [k for k in c if k not in keys]
    order = {r[0]: i for i, r in enumerate(validate.ROWS)}
    keys.sort(key=lambda k: (order.get(k[0], len(order)), k[1] != "goal", k[1]))
    head = "| row | nominal | " + " | ".join(labels) + " |"
    rule = "|---|---|" + "---|" * len(variants)

    def table(title: str, entry) -> list[str]:
        out = ["", f"{h3} {title}", "", head, rule]
        for row, nominal in keys:
            entries = [entry(*c[(row, nominal)]) if (row, nominal) in c else "not run" for c in cells]
            out.append(f"| {row} | {validate.NOMINAL_NAMES.get(nominal, nominal)} | " + " | ".join(entries) + " |")
        return out

    lines += ["", f"{h2} Every cell"]
    lines += table("Violations (violating pair-steps) / minimum separation (m)",
                   lambda c, r: f"{r['violations']} / {r['min_separation']:.3f}")
    lines += table("Mean correction (m/s²) / impulse (m/s) / deadlocked / goals reached",
                   lambda c, r: f"{r['mean_correction']:.3f} / {cell_impulse(r, c['n_agents']):.1f} / "
                                f"{r['deadlocked']} / {r['goals_reached']:.3f}")
    lines += table("The law's counters", lambda c, r: _counters(r.get("counters") or {}))
    return "\n".join(lines) + "\n"
