"""Markdown tables of docs/conditions.md from the ca-validate JSONs beside this file (python docs/conditions/summarize.py).
The first line names the runs that made them (train.provenance.runs_header of their recorded provenance)."""
import json, os
from train.provenance import runs_header
ROWS = ["crossing2", "random8", "antipodal8", "antipodal32", "antipodal64", "antipodal128", "random200", "rings48",
        "converging_ring64", "line6"]
records = []
def load(name):
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), f"{name}.json")
    if not os.path.exists(path):
        return {}
    with open(path) as handle:
        data = json.load(handle)
    records.append(data.get("provenance"))
    return data["table"]["rows"]
runs = {"perfect": ["perfect_all", "perfect_s1", "perfect_s2"], "comp": ["comp_all", "comp_s1", "comp_s2"],
        "naive": ["naive_all", "naive_s1", "naive_s2"]}
data = {k: [load(n) for n in v] for k, v in runs.items()}
print(runs_header(records, "`ca-validate` runs (docs/conditions/*_all.json, *_s1.json, *_s2.json)") + "\n")
def cell(kind, row, nominal, seed_index):
    rows = data[kind][seed_index]
    key = f"robust|{row}|0.05|{nominal}"
    return rows.get(key)
print("### Seed 0, every validation row (dt 0.05 s, 120 s; antipodal128 240 s)\n")
print("| row | nominal | violations: perfect / compensated / uncompensated | min separation, m (p / c / u) | goals (p / c / u) | intervention rate (p / c / u) | mean correction, m/s^2 (p / c / u) | certified start |")
print("|---|---|---|---|---|---|---|---|")
for row in ROWS:
    for nominal in ("goal", "pursuer"):
        cs = [cell(k, row, nominal, 0) for k in ("perfect", "comp", "naive")]
        if any(c is None or c.get("status") != "done" for c in cs):
            print(f"| {row} | {nominal} | (not run) | | | | | |"); continue
        f = lambda key, fmt: " / ".join(format(c[key], fmt) for c in cs)
        print(f"| {row} | {nominal} | {f('violations','d')} | {f('min_separation','.3f')} | {f('goals_reached','.3f')} | "
              f"{f('intervention_rate','.3f')} | {f('mean_correction','.3f')} | {all(c['certified_start'] for c in cs)} |")
print("\n### Seeds 0, 1, 2 on the rows of at most 64 vehicles (sums / minima / means over the 3 seeds)\n")
print("| row | nominal | violations (p / c / u) | min separation (p / c / u) | goals (p / c / u) | intervention (p / c / u) |")
print("|---|---|---|---|---|---|")
for row in ROWS:
    if row in ("antipodal128", "random200"):
        continue
    for nominal in ("goal", "pursuer"):
        agg = []
        for k in ("perfect", "comp", "naive"):
            cs = [cell(k, row, nominal, s) for s in range(3)]
            if any(c is None or c.get("status") != "done" for c in cs):
                agg = None; break
            agg.append((sum(c["violations"] for c in cs), min(c["min_separation"] for c in cs),
                        sum(c["goals_reached"] for c in cs) / 3, sum(c["intervention_rate"] for c in cs) / 3))
        if agg is None:
            print(f"| {row} | {nominal} | (not run) | | | |"); continue
        print(f"| {row} | {nominal} | " + " | ".join(" / ".join(format(a[i], fmt) for a in agg)
              for i, fmt in ((0, "d"), (1, ".3f"), (2, ".3f"), (3, ".3f"))) + " |")
