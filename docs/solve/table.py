"""The time-to-solve table of docs/benchmarks.md from ``ca-bench train --to-solve --json`` files:

    python docs/solve/table.py docs/solve/*.json

One row per arm and training seed: the agent-steps and training wall time to the first passing check (or "not
solved at BUDGET"), the best check's goals, violations over every check, and the run's command, commit and date.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path


def rows(paths: list[Path]) -> list[str]:
    """Markdown lines of the table, the arms in the order of the files and of each file's arms."""
    lines = ["| arm | training seed | solved at (agent-steps) | training wall time to it | best check (goals, at) | "
             "violations (all checks) | GoalSeeker's goals | run |", "|---|---|---|---|---|---|---|---|"]
    for path in paths:
        for arm in json.loads(path.read_text()):
            made = arm["provenance"]
            seed = made["command"].split("--seed ")[1].split()[0] if "--seed " in made["command"] else "0"
            best = max(arm["checks"], key=lambda c: (c["goals"], -c["agent_steps"]))
            solved = (f"{arm['agent_steps']:,}", f"{arm['wall_time_s']:.0f} s") if arm["solved"] else \
                (f"not solved at {arm['budget']:,}", "-")
            lines.append(f"| `{arm['arm']}` | {seed} | {solved[0]} | {solved[1]} | {best['goals']:.3f} "
                         f"({best['agent_steps']:,}) | {sum(c['violations'] for c in arm['checks'])} | "
                         f"{arm['reference_goals']:.3f} | `{path.name}`, {made['commit'][:7]}, "
                         f"{made['date'][:16].replace('T', ' ')} UTC |")
    return lines


if __name__ == "__main__":
    if len(sys.argv) < 2:
        print("usage: python docs/solve/table.py FILE.json [FILE.json ...]", file=sys.stderr)
        sys.exit(2)
    print("\n".join(rows([Path(p) for p in sys.argv[1:]])))
