"""docs/leaderboard-NAME.md from a ``ca-bench laws --conditions NAME`` run's leaderboard.json (issue 24):

    python docs/leaderboard_presets.py starmac results/leaderboard-starmac [EARLIER_RUN_FOLDER ...] [--rerun FOLDER ...]

copies the JSON and the plot to docs/leaderboard-starmac/ and writes the page; with earlier runs (each probed with
--cell-budget and stopped for time; a later one replaces an earlier one's cells on its rows), adds their cells of
the rows the run left out: results, or measured costs (their JSONs copied to docs/leaderboard-starmac/earlier-K/).
With ``--rerun`` runs (part of the laws run again, a law whose default changed, say; copied to
docs/leaderboard-starmac/rerun-K/), their finished cells replace the page's: on the run's own rows by
:func:`train.leaderboard.merge_reruns` (the page names each rerun), on the other rows as the last of the earlier runs.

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
from train.provenance import provenance
from train.leaderboard import law_totals, merge_reruns, plot, render_markdown

TRAFFIC = ("random", "antipodal")  # the traffic for the invasiveness target
OURS = ("robust", "robust-separating")


def invasiveness(data: dict, title: str = "## The invasiveness target (issue 24) against what was measured",
                 scope: str = "this run") -> list[str]:
    """Markdown lines: per law, over the random/antipodal cells every law finished, violations, mean correction,
    deadlocked, goals and timely goals, and whether our laws meet the target (``title``: the heading; ``scope``:
    whose cells, in the text)."""
    laws = data["meta"]["settings"]["laws"]
    plan = [c for c in data["plan"] if c["scenario"] in TRAFFIC and c["status"] == "todo"]
    done = lambda c: data["rows"].get(c["key"], {}).get("status") == "done"  # noqa: E731
    cells = sorted({(c["row"], c["nominal"]) for c in plan})
    common = [rc for rc in cells if all(done(c) for c in plan if (c["row"], c["nominal"]) == rc)]
    lines = [title, "",
             "The target: on `random` and `antipodal` traffic, the default law or the named law at or below the best "
             "peer's mean correction, with 0 violations and fewer deadlocked vehicles than any peer. Measured over "
             f"the {len(common)} cells (row x nominal) of those scenes that every law of {scope} finished"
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
        return lines + ["", f"No peer in {scope}: the target was not measured.", ""]
    best = min(peers, key=lambda law: totals[law]["correction"])
    fewest = min(totals[law]["deadlocked"] for law in peers)
    lines += ["", f"Best peer by mean correction: `{best}` ({totals[best]['correction']:.3f} m/s², "
              f"{totals[best]['violations']} violations); fewest deadlocked vehicles of any peer: {fewest}."]
    # The target compares with the least-correcting peer whatever its violations (the words); a peer that
    # buys its low correction with collisions is no bar to a safe law, so the best safe peer is named beside it.
    safe = [law for law in peers if totals[law]["violations"] == 0]
    if not safe:
        lines += ["", "No peer kept 0 violations on these cells.", ""]
    else:
        best_safe = min(safe, key=lambda law: totals[law]["correction"])
        lines += ["", f"Best peer with 0 violations by mean correction: `{best_safe}` "
                  f"({totals[best_safe]['correction']:.3f} m/s²); against it, "
                  + "; ".join(f"`{law}` {totals[law]['correction']:.3f} "
                              f"({'at or below' if totals[law]['correction'] <= totals[best_safe]['correction'] else 'above'})"
                              for law in OURS if law in totals) + ".", ""]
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


def _standing(run: dict, key: str) -> int:
    """What ``run`` has of cell ``key``: 2 its result, 1 its probe's cost, 0 nothing."""
    if run["rows"].get(key, {}).get("status") == "done":
        return 2
    return 1 if "s_per_step" in (run.get("probes") or {}).get(key, {}) else 0


def other_cells(data: dict, earlier: list[tuple[str, dict]]) -> tuple[dict, dict]:
    """The cells of ``earlier`` runs (``(label, data)``) on rows that ``data`` did not run, a later run's cell
    replacing an earlier one's unless the later run has less of it (no result where the earlier has one, no cost
    where the earlier has one): ``(cells, source)``, each by cell key (the plan entry; ``(label, run)``)."""
    ran = set(data["meta"]["settings"]["rows"])
    cells, source = {}, {}
    for label, run in earlier:
        for c in run["plan"]:
            key = c["key"]
            if c["row"] in run["meta"]["settings"]["rows"] and c["row"] not in ran and c["status"] == "todo" and (
                    key not in cells or _standing(run, key) >= _standing(source[key][1], key)):
                cells[key], source[key] = c, (label, run)
    return cells, source


def whole_page(data: dict, earlier: list[tuple[str, dict]]) -> dict:
    """``data`` with the other rows' cells of ``earlier`` (:func:`other_cells`) added to its plan and rows: the
    cells of the whole page, for its per-law summaries."""
    cells, source = other_cells(data, earlier)
    rows = dict(data["rows"])
    rows.update({key: source[key][1]["rows"][key] for key in cells if key in source[key][1]["rows"]})
    return {"meta": {"settings": {"laws": data["meta"]["settings"]["laws"]}},
            "plan": list(data["plan"]) + list(cells.values()), "rows": rows}


def page_totals(data: dict, earlier: list[tuple[str, dict]]) -> list[str]:
    """Markdown lines: the per-law summary and the invasiveness target over every finished cell of the page (this
    run's and the other rows'), the other rows' cells being from other runs on the same machine."""
    page = whole_page(data, earlier)
    lines = ["## Per law, over every cell of this page", "",
             "As \"Per law, over all cells\" above, over this run's cells and the other rows' finished cells "
             "(below; from the other runs listed there, on the same machine, at their commits). A law's cells "
             "differ from another's where a cell was not run for one of them: compare the cell counts.", "",
             "| law | cells | violations | cells with violations | worst min sep. (m) | mean of mean corr. (m/s²) "
             "| deadlocked | mean timely goals | counters |", "|---|---|---|---|---|---|---|---|---|"]
    for law, t in law_totals(page).items():
        counters = ", ".join(f"{k} {v}" for k, v in t["counters"].items()) or "—"
        timely = "—" if t["timely_goals"] is None else f"{t['timely_goals']:.3f}"
        lines.append(f"| {law} | {t['cells']} | {t['violations']} | {t['cells_with_violations']} | "
                     f"{t['worst_min_separation']:.3f} | {t['mean_correction']:.3f} | {t['deadlocked']} | {timely} | "
                     f"{counters} |")
    return lines + [""] + invasiveness(page, "## The invasiveness target over every cell of this page",
                                       "this page (this run and the other rows)")


def other_rows(data: dict, earlier: list[tuple[str, dict]]) -> list[str]:
    """Markdown lines: the cells of ``earlier`` runs (``(label, data)``, each probed with ``--cell-budget`` and
    stopped for time; a later one's cells replace an earlier one's on the rows it ran) on rows that ``data`` did
    not run: the result where a run finished the cell, else the cost its probe measured."""
    cells, source = other_cells(data, earlier)
    if not cells:
        return []
    lines = ["## The other rows, from other runs", "",
             "Other runs on the same machine (most with --cell-budget) ran the other rows, some for part of the laws "
             "(each run below, with how it ended: stopped for time, the largest cells first, or finished; a later "
             "run's cell replaces an earlier one's, unless the earlier run finished it and the later did not). Per cell of the other rows: the result where a run finished it, "
             "else the cost its probe measured over its first steps (the cost grows as the vehicles crowd, so for "
             "scenes that start apart it is a lower bound), and whether it was over that run's budget or stopped "
             "before it.", ""]
    for label, run in earlier:
        made = run["provenance"]
        commit = made["commit"][:7] + ("+dirty" if made["commit"].endswith("+dirty") else "")
        done = sum(r.get("status") == "done" for r in run["rows"].values())
        ending = (f"finished ({done} cells run)" if run["meta"].get("finished")
                  else f"stopped after {done} finished cells (the largest first)")
        budget = run["meta"]["settings"].get("cell_budget")
        budget = "no --cell-budget" if budget is None else f"--cell-budget {budget:g} s"
        lines.append(f"* {label}: `{made['command']}` at commit {commit} ({made['date'][:16]} UTC), "
                     f"{budget}, {ending}; JSON `{label}`.")
    lines += ["", "| row | nominal | law | run | result or cost |", "|---|---|---|---|---|"]
    order = data["meta"]["settings"]["laws"]
    rows_order = earlier[0][1]["meta"]["settings"]["rows"]
    for key in sorted(cells, key=lambda k: (rows_order.index(cells[k]["row"]), cells[k]["nominal"],
                                            order.index(cells[k]["law"]) if cells[k]["law"] in order else 99)):
        c, (label, run) = cells[key], source[key]
        result, probe = run["rows"].get(key), (run.get("probes") or {}).get(key, {})
        if result is not None and result.get("status") == "done":
            text = (f"{result['violations']} violations, min sep. {result['min_separation']:.3f} m, goals "
                    f"{result['goals_reached']:.3f}, timely {result['timely_goals']:.3f}, mean corr. "
                    f"{result['mean_correction']:.3f} m/s², {result['deadlocked']} deadlocked")
        elif "s_per_step" in probe:
            text = (f"not run (cost: measured {probe['s_per_step']:.3g} s per step over its first {probe['probe_steps']} "
                    f"steps, {minutes(probe['projected_s'])} projected for {c['max_steps']} steps"
                    + (", over the budget" if key in (run.get("not_run") or {}) else ", stopped before it") + ")")
        else:
            text = "not run"
        lines.append(f"| {c['row']} (N = {c['n_agents']}) | {c['nominal']} | {c['law']} | {label} | {text} |")
    return lines + [""]


NOTES = "**Notes on these runs.**"  # a paragraph written by hand, kept when the page is made again


def same_file(source: Path, target: Path) -> bool:
    """Whether ``target`` is ``source`` itself (the page made again from the docs copies: nothing to copy)."""
    return target.exists() and source.samefile(target)


def run_folder(run: Path, folder: Path, data: dict) -> str:
    """The folder the run wrote: ``run``, or where ``run`` is the docs copy itself (the page made again from the
    copied files), the ``--out`` of the run's command."""
    if run.resolve() != folder.resolve():
        return str(run)
    words = data["provenance"]["command"].split()
    return words[words.index("--out") + 1] if "--out" in words[:-1] else str(run)


def with_notes(page: str, old_page: Path) -> str:
    """``page`` with the hand-written notes paragraph of ``old_page`` (if it has one) before the page's settings
    line (``dt = ...``), where the page had it."""
    if not old_page.exists():
        return page
    notes = [p for p in old_page.read_text().split("\n\n") if p.startswith(NOTES)]
    if not notes or NOTES in page:
        return page
    head, marker, tail = page.partition("\n\ndt = ")
    return f"{head}\n\n{notes[0]}{marker}{tail}" if marker else page


def copied_run(source: Path, docs: Path, label: str) -> dict:
    """The leaderboard.json of the run folder ``source``, copied (atomically) to ``docs / label`` unless it is that
    copy itself."""
    (docs / label).parent.mkdir(exist_ok=True)
    if not same_file(source / "leaderboard.json", docs / label):
        with cli.atomic_path(docs / label) as tmp:
            shutil.copyfile(source / "leaderboard.json", tmp)
    return json.loads((source / "leaderboard.json").read_text())


def main(argv: list[str]) -> int:
    words = list(argv)
    reruns = [Path(argv[k + 1]) for k, word in enumerate(argv[:-1]) if word == "--rerun"]
    argv = [word for k, word in enumerate(argv) if word != "--rerun" and (k == 0 or argv[k - 1] != "--rerun")]
    if len(argv) < 2:
        print("usage: python docs/leaderboard_presets.py NAME RUN_FOLDER [EARLIER_RUN_FOLDER ...] [--rerun FOLDER ...]",
              file=sys.stderr)
        return 2
    name, run = argv[0], Path(argv[1])
    docs = Path(__file__).resolve().parent
    folder = docs / f"leaderboard-{name}"
    folder.mkdir(exist_ok=True)
    data = json.loads((run / "leaderboard.json").read_text())
    rerun_runs = []
    for k, rerun in enumerate(reruns):
        label = f"leaderboard-{name}/rerun-{k + 1}/leaderboard.json"
        rerun_runs.append((label, copied_run(rerun, docs, label)))
        ran = set(data["meta"]["settings"]["rows"]) & set(rerun_runs[-1][1]["meta"]["settings"]["rows"])
        if ran:  # its cells on the run's own rows; its other rows go with the earlier runs' below
            data = merge_reruns(data, rerun_runs[-1][1])
            data["reruns"][-1]["merged_by"] = provenance(words, prog="python docs/leaderboard_presets.py")
    for file in ("leaderboard.json", "leaderboard.png"):
        if (run / file).exists() and not same_file(run / file, folder / file):
            with cli.atomic_path(folder / file) as tmp:
                shutil.copyfile(run / file, tmp)
    plotted = f"plot: `leaderboard-{name}/leaderboard.png` (copied from the run's folder `{run_folder(run, folder, data)}`)"
    if data.get("reruns"):  # the plot of the run's rows with the reruns' cells in place
        plot(data, folder / "leaderboard.png")
        plotted = (f"plot of the run's rows with the reruns' cells: `leaderboard-{name}/leaderboard.png`; the run's folder: "
                   f"`{run_folder(run, folder, data)}`")
    page = render_markdown(data).replace(
        "Raw numbers: `leaderboard.json`; plot: `leaderboard.png`.",
        f"Raw numbers: `leaderboard-{name}/leaderboard.json` (the run's){' and the reruns below' if reruns else ''}; "
        f"{plotted}.")
    title, rest = page.split("\n", 1)
    page = (f"{title} (`--conditions {name}`)\n{rest.rstrip()}\n\n" + "\n".join(invasiveness(data)))
    page = with_notes(page, docs / f"leaderboard-{name}.md")
    earlier = [(label, copied_run(earlier_run, docs, label)) for label, earlier_run in (
        (f"leaderboard-{name}/earlier-{k + 1}/leaderboard.json", earlier_run)
        for k, earlier_run in enumerate(map(Path, argv[2:])))]
    earlier += rerun_runs
    if earlier and other_cells(data, earlier)[0]:
        page += "\n" + "\n".join(page_totals(data, earlier)) + "\n" + "\n".join(other_rows(data, earlier))
    cli.atomic_write_text(docs / f"leaderboard-{name}.md", page)
    print(f"wrote {docs / f'leaderboard-{name}.md'} and {folder}/")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
