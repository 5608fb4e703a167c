"""docs/leaderboard-NAME.md from a ``ca-bench laws --conditions NAME`` run's leaderboard.json (issue 24):

    python docs/leaderboard_presets.py starmac results/leaderboard-starmac [results/leaderboard-starmac-full]

copies the JSON and the plot to docs/leaderboard-starmac/ and writes the page; with a third folder (an earlier run
of every row, stopped for time), adds its cells of the rows the run left out: results, or measured costs.

The page is :func:`train.leaderboard.render_markdown` of the run (its provenance, every cell, cells left out by
``--cell-budget`` with their measured cost), its raw-numbers line pointing at the copied files, followed by the
issue's invasiveness target against what was measured: on the ``random`` and ``antipodal`` rows, over the cells
that every law of the run finished, a law meets it with 0 violations, a mean correction at or below the best
peer's and fewer deadlocked vehicles than any peer. Every file is written atomically.
"""
from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

from shield.registry import PEER_LAWS
from train import cli
from train.leaderboard import render_markdown

TRAFFIC = ("random", "antipodal")  # the traffic for the invasiveness target
OURS = ("robust", "robust-separating")


def invasiveness(data: dict) -> list[str]:
    """Markdown lines: per law, over the random/antipodal cells every law finished, violations, mean correction,
    deadlocked, goals and timely goals, and whether our laws meet the target."""
    laws = data["meta"]["settings"]["laws"]
    plan = [c for c in data["plan"] if c["scenario"] in TRAFFIC and c["status"] == "todo"]
    done = lambda c: data["rows"].get(c["key"], {}).get("status") == "done"  # noqa: E731
    cells = sorted({(c["row"], c["nominal"]) for c in plan})
    common = [rc for rc in cells if all(done(c) for c in plan if (c["row"], c["nominal"]) == rc)]
    lines = ["## The invasiveness target (issue 24) against what was measured", "",
             "The target: on `random` and `antipodal` traffic, the default law or the named law at or below the best "
             "peer's mean correction, with 0 violations and fewer deadlocked vehicles than any peer. Measured over "
             f"the {len(common)} cells (row x nominal) of those scenes that every law of this run finished"
             + (f" ({', '.join(f'{r} {n}' for r, n in common)})" if common else "") + "; cells left out or "
             "unfinished for any law are left out for all, so the laws are compared on the same episodes.", ""]
    if not common:
        return lines + ["No such cell finished for every law: the target was not measured.", ""]
    totals = {}
    for law in laws:
        rows = [data["rows"][c["key"]] for c in plan if c["law"] == law and (c["row"], c["nominal"]) in common]
        timely = [r["timely_goals"] for r in rows if r.get("timely_goals") is not None]
        totals[law] = {"violations": sum(r["violations"] for r in rows),
                       "correction": sum(r["mean_correction"] for r in rows) / len(rows),
                       "deadlocked": sum(r["deadlocked"] for r in rows),
                       "goals": sum(r["goals_reached"] for r in rows) / len(rows),
                       "timely": sum(timely) / len(timely) if timely else None}
    lines += ["| law | violations | mean of mean corr. (m/s²) | deadlocked | mean goals | mean timely goals |",
              "|---|---|---|---|---|---|"]
    for law, t in totals.items():
        timely = "—" if t["timely"] is None else f"{t['timely']:.3f}"
        lines.append(f"| {law} | {t['violations']} | {t['correction']:.3f} | {t['deadlocked']} | {t['goals']:.3f} | "
                     f"{timely} |")
    peers = [law for law in laws if law in PEER_LAWS]
    if not peers:
        return lines + ["", "No peer in this run: the target was not measured.", ""]
    best = min(peers, key=lambda law: totals[law]["correction"])
    fewest = min(totals[law]["deadlocked"] for law in peers)
    lines += ["", f"Best peer by mean correction: `{best}` ({totals[best]['correction']:.3f} m/s², "
              f"{totals[best]['violations']} violations); fewest deadlocked vehicles of any peer: {fewest}.", ""]
    for law in OURS:
        if law not in totals:
            continue
        t = totals[law]
        checks = [("0 violations", t["violations"] == 0, f"{t['violations']}"),
                  (f"mean correction <= {totals[best]['correction']:.3f}", t["correction"] <= totals[best]["correction"],
                   f"{t['correction']:.3f}"),
                  (f"deadlocked < {fewest}", t["deadlocked"] < fewest, f"{t['deadlocked']}")]
        met = all(ok for _, ok, _ in checks)
        lines.append(f"* `{law}`: **{'meets' if met else 'does not meet'} the target**: "
                     + "; ".join(f"{name}: {'yes' if ok else 'no'} ({value})" for name, ok, value in checks) + ".")
    return lines + [""]


def minutes(seconds: float) -> str:
    """``42 s`` or ``12 min``."""
    return f"{seconds:.0f} s" if seconds < 600 else f"{seconds / 60:.0f} min"


def other_rows(data: dict, full: dict, full_folder: Path) -> list[str]:
    """Markdown lines: the cells of ``full`` (an earlier run of every row, probed with ``--cell-budget`` and stopped
    for time) on rows that ``data`` did not run: its result where it finished, else its measured cost."""
    ran = set(data["meta"]["settings"]["rows"])
    cells = [c for c in full["plan"] if c["row"] not in ran and c["status"] == "todo"]
    if not cells:
        return []
    budget = full["meta"]["settings"].get("cell_budget")
    made = full["provenance"]
    lines = ["## The other rows: not run for time", "",
             f"An earlier run of every row (`{made['command']}` at commit {made['commit'][:7]}, {made['date'][:16]} "
             "UTC, on the same machine) probed every cell "
             f"(`--cell-budget {budget:g}`) and was stopped for time after "
             f"{sum(r.get('status') == 'done' for r in full['rows'].values())} cells, the largest first; this run "
             "then ran the rows above. Its JSON: "
             f"`{full_folder.name}/leaderboard.json`. Per cell of the other rows: the result where it finished, else "
             "the cost its probe measured over its first steps (the cost grows as the vehicles crowd, so for "
             "scenes that start apart it is a lower bound).", "",
             "| row | nominal | law | result or cost |", "|---|---|---|---|"]
    for c in sorted(cells, key=lambda c: (full["meta"]["settings"]["rows"].index(c["row"]), c["nominal"])):
        result, probe = full["rows"].get(c["key"]), (full.get("probes") or {}).get(c["key"], {})
        if result is not None and result.get("status") == "done":
            text = (f"{result['violations']} violations, min sep. {result['min_separation']:.3f} m, goals "
                    f"{result['goals_reached']:.3f}, timely {result['timely_goals']:.3f}, mean corr. "
                    f"{result['mean_correction']:.3f} m/s², {result['deadlocked']} deadlocked")
        elif "s_per_step" in probe:
            text = (f"not run (cost: measured {probe['s_per_step']:.3g} s per step over its first {probe['probe_steps']} "
                    f"steps, {minutes(probe['projected_s'])} projected for {c['max_steps']} steps"
                    + (", over the budget" if c["key"] in (full.get("not_run") or {}) else ", stopped before it")
                    + ")")
        else:
            text = "not run"
        lines.append(f"| {c['row']} (N = {c['n_agents']}) | {c['nominal']} | {c['law']} | {text} |")
    return lines + [""]


def main(argv: list[str]) -> int:
    if len(argv) not in (2, 3):
        print("usage: python docs/leaderboard_presets.py NAME RUN_FOLDER [FULL_RUN_FOLDER]", file=sys.stderr)
        return 2
    name, run = argv[0], Path(argv[1])
    docs = Path(__file__).resolve().parent
    folder = docs / f"leaderboard-{name}"
    folder.mkdir(exist_ok=True)
    data = json.loads((run / "leaderboard.json").read_text())
    for file in ("leaderboard.json", "leaderboard.png"):
        if (run / file).exists():
            with cli.atomic_path(folder / file) as tmp:
                shutil.copyfile(run / file, tmp)
    page = render_markdown(data).replace(
        "Raw numbers: `leaderboard.json`; plot: `leaderboard.png`.",
        f"Raw numbers: `leaderboard-{name}/leaderboard.json`; plot: `leaderboard-{name}/leaderboard.png` (copied from "
        f"the run's folder `{run}`).")
    title, rest = page.split("\n", 1)
    page = (f"{title} (`--conditions {name}`)\n{rest.rstrip()}\n\n" + "\n".join(invasiveness(data)))
    if len(argv) == 3:
        full_run = Path(argv[2])
        full_folder = docs / f"leaderboard-{name}" / "all-rows"
        full_folder.mkdir(exist_ok=True)
        with cli.atomic_path(full_folder / "leaderboard.json") as tmp:
            shutil.copyfile(full_run / "leaderboard.json", tmp)
        full = json.loads((full_run / "leaderboard.json").read_text())
        page += "\n" + "\n".join(other_rows(data, full, Path(f"leaderboard-{name}/all-rows")))
    cli.atomic_write_text(docs / f"leaderboard-{name}.md", page)
    print(f"wrote {docs / f'leaderboard-{name}.md'} and {folder}/")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
