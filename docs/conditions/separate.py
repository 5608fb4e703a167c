"""Issue 11: the robust option separate against the default. STARMAC-like conditions, compensated, one batch of seeds.
Usage: python docs/conditions/separate.py SCENARIO:N:NOMINAL[,...] STEPS SEEDS   (prints one JSON line per run)
Rows of docs/conditions.md: antipodal:8:goal,random:8:goal,crossing:2:goal 1200 0,1,2 and
antipodal:32:goal,rings:48:goal,random:8:pursuer,antipodal:8:pursuer,converging_ring:64:goal 2400 0,1,2"""
import json, sys, time
from agents import make_policy
from ca_env.config import EnvConfig
from train.rollout import rollout
STARMAC = dict(broadcast_period=0.1, latency=0.05, packet_loss=0.1, position_noise=0.1, velocity_noise=0.1)
rows = [(s, int(n), nom) for s, n, nom in (r.split(":") for r in sys.argv[1].split(","))]
steps = int(sys.argv[2]); seeds = [int(x) for x in sys.argv[3].split(",")]
for scenario, n, nominal in rows:
    config = EnvConfig(scenario=scenario, n_agents=n, max_steps=steps, **STARMAC)
    for sep in (False, True):
        t = time.time()
        r = rollout(config, make_policy(nominal, config, seed=0), seeds, law="robust", shield_options={"separate": sep})
        m = r.metrics
        print(json.dumps(dict(scenario=scenario, n=n, nominal=nominal, separate=sep, seeds=seeds, steps=steps,
              violations=m["violations"], min_separation=round(m["min_separation"], 4), goals=m["goals_reached"],
              intervention=round(m["intervention_rate"], 3), certified=m["certified_start"], s=round(time.time()-t, 1))), flush=True)
