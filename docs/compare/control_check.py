"""The control of the MAPPO rows' run (docs/compare/summary.md): trained SB3 arms of the current code evaluated as
ca-compare evaluates them, against the per-seed values of docs/compare/summary.json (945fd42).

Usage, from the repository root, after ``ca-compare --preset standard --arms unshielded,... --out results/compare-std``
has finished the ``unshielded`` trainings of seeds 0 and 1 (``results/compare-std/runs/train-none-seed{0,1}``):

    python docs/compare/control_check.py antipodal-8,random-8 unshielded none
    python docs/compare/control_check.py antipodal-8,random-8 deploy-only robust

(SETS ARM LAW: ``deploy-only`` is the ``unshielded`` training under the ``robust`` law). Prints one entry per
(seed, set, metric) with the new value, 945fd42's and whether they are equal (exactly), then ``all equal: ...``.
"""
import json
import sys
from pathlib import Path

from train import compare
from train.train import TrainArgs

base = json.loads(Path("docs/compare/summary.json").read_text())
settings = compare.PRESETS["standard"]
sets = sys.argv[1].split(",")
arm, law = sys.argv[2], sys.argv[3]  # unshielded none, or deploy-only robust
out = {}
for seed in (0, 1):
    policy = str(compare.model_path(Path(f"results/compare-std/runs/train-none-seed{seed}")))
    for k, s in enumerate(compare.EVAL_SETS):
        if s.name not in sets:
            continue
        cell = compare.evaluation_cell(s, k, policy, law, {}, settings["episodes"], settings["max_steps_scale"],
                                       TrainArgs().neighbors_observed, {}, {}, 2, arm=arm, seed=seed)
        row = compare.evaluate_cell(cell)
        for m in compare.METRICS:
            if m in base["conditions"][arm]["eval"][s.name]:
                old = base["conditions"][arm]["eval"][s.name][m]["values"][seed]
                out[f"seed{seed} {s.name} {m}"] = {"new": row[m], "945fd42": old, "equal": row[m] == old}
print(json.dumps(out, indent=1))
print("all equal:", all(v["equal"] for v in out.values()), len(out), "cells")
