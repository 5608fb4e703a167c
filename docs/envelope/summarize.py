"""Print the envelope tables of docs/conditions.md from the envelope.json files under docs/envelope/.

Each table's heading is followed by the provenance its envelope.json recorded (train.provenance.markdown_header).

Usage: python docs/envelope/summarize.py [docs/envelope]"""
import json
import sys
from pathlib import Path

from train.provenance import markdown_header

root = Path(sys.argv[1] if len(sys.argv) > 1 else "docs/envelope")
for path in sorted(root.glob("**/envelope.json")):
    data = json.loads(path.read_text())
    print(f"\n### {data['scenario']} N={data['n_agents']}, {data['t_sim']:g} s, seeds {data['seeds']} ({path.parent})\n")
    print(markdown_header(data.get("provenance")) + "\n")
    timely = all(c.get("timely_goals") is not None for c in data["grid"] + data["loss"])  # recorded since issue 24
    print("| law | cells | cells with violations | violations (min-max) | min separation, m | goals (min-max) | "
          + ("timely goals (min-max) | " if timely else "") + "intervention (min-max) | certified starts |")
    print("|---|---|---|---|---|---|---|" + ("---|" if timely else "") + "---|")
    settings = sorted({(c.get("law", "robust"), c["compensate"]) for c in data["grid"] + data["loss"]},
                      key=lambda s: (s[0] != "robust", not s[1], s[0]))
    for law, compensate in settings:
        label = (f"robust {'compensated' if compensate else 'uncompensated'}" if law == "robust"
                 else f"{law} compensated" if compensate else f"{law} on view")
        for kind in ("grid", "loss"):
            cells = [c for c in data[kind] if c.get("law", "robust") == law and c["compensate"] is compensate]
            if not cells:
                continue
            v = [c["violations"] for c in cells]
            g = [c["goals_reached"] for c in cells]
            r = [c["intervention_rate"] for c in cells]
            print(f"| {label} ({'latency x error' if kind == 'grid' else 'loss'}) | {len(cells)} | "
                  f"{sum(x > 0 for x in v)} | {min(v)}-{max(v)} | {min(c['min_separation'] for c in cells):.3f} | "
                  f"{min(g):.3f}-{max(g):.3f} | "
                  + (f"{min(c['timely_goals'] for c in cells):.3f}-{max(c['timely_goals'] for c in cells):.3f} | "
                     if timely else "") + f"{min(r):.3f}-{max(r):.3f} | "
                  f"{all(c['certified_start'] for c in cells)} |")
