"""The tables of docs/benchmarks.md's "Time to solve" from the JSONs in docs/solve/:

    python docs/solve/table.py docs/solve/ppo-seed0.json [...]      # ca-bench train --to-solve --json files
    python docs/solve/table.py docs/solve/time_to_goal.json         # docs/solve/time_to_goal.py's rows

To-solve files: one row per arm and training seed: the agent-steps and training wall time to the first passing check
(or "not solved at BUDGET"), the best check's goals, violations over every check, and the run's command, commit and
date. A time-to-goal file: one row per evaluation set and policy, GoalSeeker first, each model paired with it on the
same starts (:func:`time_to_goal.paired`).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from time_to_goal import REFERENCE, paired, summary  # noqa: E402  (this folder's script, beside this one)


def rows(paths: list[Path]) -> list[str]:
    """Markdown lines of the to-solve table, the arms in the order of the files and of each file's arms."""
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


def time_to_goal_rows(data: dict) -> list[str]:
    """Markdown lines of the time-to-goal table: per set, GoalSeeker's row, then each model's, paired with it."""
    lines = ["| set | policy | goals | time to goal (s) | time to goal, a miss at the episode's end (s) | violations | "
             "deadlocked | episodes both reached every goal | model minus GoalSeeker (s) | model faster in |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    reference = {row["set"]: row["episodes"] for row in data["rows"] if row["policy"] == REFERENCE}
    models = list(dict.fromkeys(row["policy"] for row in data["rows"] if row["policy"] != REFERENCE))
    for row in data["rows"]:  # the models are numbered in the order of --models (the page says which is which)
        figures = summary(row["episodes"], row["horizon_s"])
        time = "-" if figures["mean_time_to_goal_s"] is None else f"{figures['mean_time_to_goal_s']:.1f}"
        name = "GoalSeeker" if row["policy"] == REFERENCE else f"model {models.index(row['policy'])}"
        cells = "| - | - | - |"
        if row["policy"] != REFERENCE:
            pair = paired(row["episodes"], reference[row["set"]])
            gap = "-" if pair["mean_difference_s"] is None else f"{pair['mean_difference_s']:+.2f}"
            cells = f"| {pair['both_reached_all']} | {gap} | {pair['model_faster']} |"
        lines.append(f"| {row['set']} | {name} | {figures['goals']:.3f} | {time} | "
                     f"{figures['censored_time_to_goal_s']:.1f} | {figures['violations']} | "
                     f"{figures['deadlocked']} {cells}")
    return lines


if __name__ == "__main__":
    if len(sys.argv) < 2:
        print("usage: python docs/solve/table.py FILE.json [FILE.json ...]", file=sys.stderr)
        sys.exit(2)
    try:
        files = [json.loads(Path(p).read_text()) for p in sys.argv[1:]]
    except (OSError, UnicodeDecodeError, ValueError) as error:
        print(f"table.py: error: argument FILE: {error}", file=sys.stderr)
        sys.exit(2)
    first = files[0]
    if isinstance(first, dict) and "rows" in first:
        print("\n".join(time_to_goal_rows(first)))
    else:
        print("\n".join(rows([Path(p) for p in sys.argv[1:]])))
