"""Speed of the robust law with separate_moving, numpy against compiled engine, side by side in one process:
random 200, GoalSeeker, seed 0, the STARMAC preset with intent and the set filter, compensated, on received views.
Each step both engines decide (each on its own copy of the episode, identical trajectories checked), timed per call (wall and
process CPU). Usage: python docs/conditions/separating_speed.py STEPS OUT.json (the figures of docs/conditions.md, "The validation
rows under the presets": 600 steps)."""
import json
import sys
import time

import numpy as np

from agents import make_policy
from ca_env import EnvConfig
from ca_env.comms import CONDITION_PRESETS
from ca_env.core import SwarmCore
from shield import Shield

steps, out = int(sys.argv[1]), sys.argv[2]
config = EnvConfig(scenario="random", n_agents=200, max_steps=2400, **CONDITION_PRESETS["starmac"],
                   message_intent=True, view_filter=True)
engines = ("numpy", "compiled")
cores, shields = {}, {}
for engine in engines:
    cores[engine] = SwarmCore(config, batch_size=1)
    cores[engine].reset(seeds=[0])
    shields[engine] = Shield.for_config("robust", config, engine=engine, separate_moving=True)
policy = make_policy("goal", config, seed=0)
wall = {e: [] for e in engines}
cpu = {e: [] for e in engines}
identical = True
for step in range(steps + 1):
    results = {}
    for engine in engines:
        core = cores[engine]
        nominal = core.commanded_accelerations(policy.act_array(core.observe()))
        view = core.received_view()
        w, c = time.perf_counter(), time.process_time()
        results[engine] = shields[engine].filter_view(view, nominal, core.a_max)
        if step:  # step 0 compiles
            wall[engine].append(time.perf_counter() - w)
            cpu[engine].append(time.process_time() - c)
    identical &= bool(np.array_equal(results["numpy"].accelerations, results["compiled"].accelerations))
    for engine in engines:
        cores[engine].step(results[engine].accelerations)
summary = {"steps": steps, "identical": identical, "n_agents": 200,
           **{f"{e}_{kind}_ms_per_step": 1e3 * float(np.mean(values[e])) for e in engines
              for kind, values in (("wall", wall), ("cpu", cpu))}}
summary["ratio_wall"] = summary["numpy_wall_ms_per_step"] / summary["compiled_wall_ms_per_step"]
summary["ratio_cpu"] = summary["numpy_cpu_ms_per_step"] / summary["compiled_cpu_ms_per_step"]
blocks = {}
for start in range(0, steps, 100):
    blocks[f"{start + 1}-{min(start + 100, steps)}"] = {
        f"{e}_cpu_ms": 1e3 * float(np.mean(cpu[e][start:start + 100])) for e in engines}
    blocks[f"{start + 1}-{min(start + 100, steps)}"]["ratio_cpu"] = (
        blocks[f"{start + 1}-{min(start + 100, steps)}"]["numpy_cpu_ms"]
        / blocks[f"{start + 1}-{min(start + 100, steps)}"]["compiled_cpu_ms"])
summary["blocks"] = blocks
summary["load_at_end"] = list(__import__("os").getloadavg())
with open(out + ".tmp", "w") as handle:
    json.dump(summary, handle, indent=1)
__import__("os").replace(out + ".tmp", out)
print(json.dumps(summary, indent=1))
