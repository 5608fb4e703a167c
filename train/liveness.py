"""Liveness on a real link (issue 24, item 1): shielded GoalSeeker with and without the link's set filter.

Runs the issue's table: GoalSeeker nominal under the compensated ``robust`` law on antipodal-8, antipodal-32,
random-8 (seeds 0, 1, 2) and random-64, with perfect information and under the ``starmac`` and ``crazyswarm``
presets (:data:`ca_env.comms.CONDITION_PRESETS`), each link with the last message's sets alone (the default), with
the set filter (``EnvConfig.view_filter``), with intent in the messages (``EnvConfig.message_intent``) and with
both (:mod:`ca_env.comms`). Violations are counted from the actual
positions (:func:`ca_env.episode.episode_metrics`). Writes ``results/liveness/liveness.json`` (with provenance);
``--page PATH`` also renders the markdown page there (docs/liveness.md is made so).

    python -m train.liveness --out results/liveness --page docs/liveness.md
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Sequence

from agents import make_policy
from ca_env.comms import CONDITION_PRESETS
from ca_env.config import EnvConfig
from train.cli import atomic_write_text
from train.provenance import markdown_header, provenance
from train.rollout import rollout

#: The issue's rows: (label, scenario, N, episode steps, seeds).
ROWS = (("antipodal-8", "antipodal", 8, 500, (0,)), ("antipodal-32", "antipodal", 32, 1000, (0,)),
        ("random-8", "random", 8, 500, (0, 1, 2)), ("random-64", "random", 64, 1600, (0,)))
#: The links: (label, condition fields).
LINKS = (("perfect information", {}),
         ("starmac", dict(CONDITION_PRESETS["starmac"])),
         ("starmac + set filter", {**CONDITION_PRESETS["starmac"], "view_filter": True}),
         ("starmac + intent", {**CONDITION_PRESETS["starmac"], "message_intent": True}),
         ("starmac + intent + set filter", {**CONDITION_PRESETS["starmac"], "message_intent": True, "view_filter": True}),
         ("crazyswarm", dict(CONDITION_PRESETS["crazyswarm"])),
         ("crazyswarm + set filter", {**CONDITION_PRESETS["crazyswarm"], "view_filter": True}),
         ("crazyswarm + intent", {**CONDITION_PRESETS["crazyswarm"], "message_intent": True}),
         ("crazyswarm + intent + set filter", {**CONDITION_PRESETS["crazyswarm"], "message_intent": True,
                                               "view_filter": True}))


def measure(rows=ROWS, links=LINKS, options: dict[str, Any] | None = None, log=print) -> list[dict[str, Any]]:
    """One record per (link, row, seed): goals reached, violations, minimum separation, steps.

    Args:
        rows, links: as :data:`ROWS`, :data:`LINKS`.
        options: the robust law's options (default none).
        log: called with one line per row measured.
    """
    records = []
    for link, fields in links:
        for label, scenario, n, steps, seeds in rows:
            config = EnvConfig(scenario=scenario, n_agents=n, max_steps=steps, **fields)
            start = time.perf_counter()
            result = rollout(config, make_policy("goal", config, seed=0), list(seeds), law="robust",
                             shield_options=dict(options or {}))
            for seed, episode in zip(seeds, result.episodes):
                records.append({"link": link, "row": label, "seed": seed, "goals_reached": episode["goals_reached"],
                                "violations": episode["violations"], "min_separation": episode["min_separation"],
                                "steps": episode["steps"]})
            log(f"{link:26s} {label:13s} goals {[r['goals_reached'] for r in records[-len(seeds):]]} "
                f"violations {sum(r['violations'] for r in records[-len(seeds):])} "
                f"({time.perf_counter() - start:.0f} s)")
    return records


def render(payload: dict[str, Any]) -> str:
    """The markdown table of ``payload`` (:func:`main`'s JSON): goals reached per link and row, the share of the
    perfect-information goals in brackets, violations and minimum separation below."""
    records = payload["records"]
    links = list(dict.fromkeys(r["link"] for r in records))
    rows = list(dict.fromkeys(r["row"] for r in records))
    perfect = {(r["row"], r["seed"]): r["goals_reached"] for r in records if r["link"] == "perfect information"}
    lines = ["| link | " + " | ".join(rows) + " | violations | min separation, m |",
             "|---|" + "---|" * (len(rows) + 2)]
    for link in links:
        mine = [r for r in records if r["link"] == link]
        cells = []
        for row in rows:
            entries = [r for r in mine if r["row"] == row]
            text = " / ".join(f"{r['goals_reached']:.2f}" for r in entries)
            share = [r["goals_reached"] / perfect[(row, r["seed"])] for r in entries
                     if perfect.get((row, r["seed"]))]
            if link != "perfect information" and share:
                text += f" ({min(share):.2f})"
            cells.append(text)
        violations = sum(r["violations"] for r in mine)
        separation = min(r["min_separation"] for r in mine)
        lines.append(f"| {link} | " + " | ".join(cells) + f" | {violations} | {separation:.3f} |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m train.liveness", description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/liveness", help="folder for liveness.json (default: results/liveness)")
    parser.add_argument("--page", default=None, help="also write the markdown table to this path (default: none)")
    parser.add_argument("--rows", default=None, help="comma-separated rows to run (default: all)")
    parser.add_argument("--links", default=None, help="comma-separated links to run, by label (default: all)")
    args = parser.parse_args(argv)
    rows, links = ROWS, LINKS
    if args.rows:
        wanted = args.rows.split(",")
        unknown = sorted(set(wanted) - {r[0] for r in ROWS})
        if unknown:
            print(f"python -m train.liveness: error: unknown rows {unknown}", file=sys.stderr)
            return 2
        rows = tuple(r for r in ROWS if r[0] in wanted)
    if args.links:
        wanted = args.links.split(",")
        unknown = sorted(set(wanted) - {l[0] for l in LINKS})
        if unknown:
            print(f"python -m train.liveness: error: unknown links {unknown}", file=sys.stderr)
            return 2
        links = tuple(l for l in LINKS if l[0] in wanted)
    prov = provenance(argv, prog="python -m train.liveness")
    payload = {"provenance": prov, "records": measure(rows, links)}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "liveness.json", json.dumps(payload, indent=1) + "\n")
    if args.page:
        atomic_write_text(args.page, f"# Liveness on a real link: the table\n\n{markdown_header(prov)}\n\n{render(payload)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
