"""The table of docs/conditions.md, "The validation rows under the presets" (issue 24), from the ca-validate JSONs
beside this file: presets_perfect.json (the default law, perfect information), presets_starmac.json and
presets_crazyswarm.json (separate_moving, intent and the set filter on each preset; a run over part of the rows
as presets_NAME_PART.json). Prints markdown:

    python docs/conditions/presets.py

With ``--law robust-separating`` the same table for the named law on the bare presets (no intent, no set filter),
from separating_starmac*.json and separating_crazyswarm*.json, against the same perfect-information reference.
"""
import argparse
import glob
import json
import os

ROWS = ["crossing2", "random8", "antipodal8", "antipodal32", "antipodal64", "antipodal128", "random200", "rings48",
        "converging_ring64", "line6"]
NAMES = ("perfect", "starmac", "crazyswarm")


def load(name, prefix="presets"):
    """The rows of PREFIX_NAME.json and PREFIX_NAME_*.json (one run, or several over parts of the rows) merged, by
    ``row|dt|nominal`` (the law's name dropped), or {} where there are none."""
    here = os.path.dirname(os.path.abspath(__file__))
    rows = {}
    for path in sorted(glob.glob(os.path.join(here, f"{prefix}_{name}.json")) +
                       glob.glob(os.path.join(here, f"{prefix}_{name}_*.json"))):
        with open(path) as handle:
            rows.update({key.split("|", 1)[1]: row for key, row in json.load(handle)["table"]["rows"].items()
                         if row.get("status") == "done"})
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description="The table of docs/conditions.md, The validation rows under the presets.")
    parser.add_argument("--law", choices=("robust", "robust-separating"), default="robust",
                        help="robust: separate_moving with intent and the set filter (presets_*.json); "
                             "robust-separating: the named law on the bare presets (separating_*.json)")
    args = parser.parse_args(argv)
    prefix = "presets" if args.law == "robust" else "separating"
    data = {name: load(name, "presets" if name == "perfect" else prefix) for name in NAMES}
    print("| row | nominal | goals: perfect / starmac / crazyswarm | share of perfect goals (s / c) | violations (p / s / c) "
          "| min separation, m (p / s / c) | mean correction, m/s^2 (p / s / c) | deadlocked (p / s / c) |")
    print("|---|---|---|---|---|---|---|---|")
    totals = {name: [0, 0, 0.0] for name in NAMES}  # cells, violations, goals
    for row in ROWS:
        for nominal in ("goal", "pursuer"):
            key = f"{row}|0.05|{nominal}"
            cells = [data[name].get(key) for name in NAMES]
            done = [c is not None and c.get("status") == "done" for c in cells]
            show = lambda field, fmt: " / ".join(format(c[field], fmt) if ok else "-" for c, ok in zip(cells, done))  # noqa: E731
            share = []
            for c, ok in zip(cells[1:], done[1:]):
                if not (ok and done[0]):
                    share.append("-")
                elif cells[0]["goals_reached"] > 0:
                    share.append(f"{c['goals_reached'] / cells[0]['goals_reached']:.2f}")
                else:
                    share.append("(none)")
            for name, c, ok in zip(NAMES, cells, done):
                if ok:
                    totals[name][0] += 1
                    totals[name][1] += c["violations"]
            print(f"| {row} | {nominal} | {show('goals_reached', '.2f')} | {' / '.join(share)} | {show('violations', 'd')} "
                  f"| {show('min_separation', '.3f')} | {show('mean_correction', '.3f')} | {show('deadlocked', 'd')} |")
    print()
    for name in NAMES:
        print(f"- {name}: {totals[name][0]} cells done, {totals[name][1]} violations")


if __name__ == "__main__":
    main()
