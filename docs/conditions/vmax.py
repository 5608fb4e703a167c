"""Issue 11: v_max in the dynamics. robust law (compensated where conditions are on), GoalSeeker nominal,
v_max = 1.0 m/s, dt 0.05, 2400 steps, seeds 0-4 in one batch; max speed over every vehicle and step, violations."""
import json, sys
import numpy as np
from agents import make_policy
from ca_env.config import EnvConfig
from ca_env.core import SwarmCore
from ca_env.episode import check_starts, shielded_step
from shield import Shield

STARMAC = dict(broadcast_period=0.1, latency=0.05, packet_loss=0.1, position_noise=0.1, velocity_noise=0.1)
out = []
for scenario, n in [("crossing", 2), ("random", 8), ("antipodal", 8), ("antipodal", 32)]:
    for name, conditions in (("perfect", {}), ("starmac", STARMAC)):
        config = EnvConfig(scenario=scenario, n_agents=n, v_max=1.0, max_steps=2400, start_check="off", **conditions)
        core = SwarmCore(config, 5)
        core.reset(seeds=list(range(5)))
        shield = Shield.for_config("robust", config)
        certified = bool(check_starts(core, shield).all())
        policy = make_policy("goal", config, seed=0)
        obs = core.observe()
        top, violations, min_sep, alive = 0.0, 0, np.inf, np.ones(5, bool)
        for _ in range(config.max_steps):
            t = shielded_step(core, policy.act_array(obs), shield)
            obs = t.output.observations
            top = max(top, float(np.linalg.norm(core.velocities, axis=-1)[alive].max()))
            violations += int(t.output.violating_pairs[alive].sum())
            min_sep = min(min_sep, float(t.output.min_separation[alive].min()))
            alive &= ~(t.output.terminated | t.output.truncated)
            if not alive.any():
                break
        row = dict(scenario=scenario, n=n, conditions=name, v_max=1.0, max_speed=top, violations=violations,
                   min_separation=min_sep, goals=float(core.reached.mean()), certified_start=certified)
        out.append(row)
        print(json.dumps(row), flush=True)
json.dump(out, open(sys.argv[1], "w"), indent=1)
