"""Issue 11: non-cooperative vehicles. Vehicle quad_0 flies its nominal without a shield (EnvConfig.non_cooperative=1);
the others run the robust law (compensated where conditions are on). Case A: quad_0 a GoalSeeker (its nominal course),
case B: quad_0 a Pursuer (full acceleration at its nearest neighbour), the others GoalSeekers. Seeds 0-4, dt 0.05, 120 s."""
import json, sys
from agents import GoalSeeker, Pursuer
from ca_env.config import EnvConfig
from train.rollout import rollout

STARMAC = dict(broadcast_period=0.1, latency=0.05, packet_loss=0.1, position_noise=0.1, velocity_noise=0.1)
ROWS = [("crossing", 2), ("random", 8), ("antipodal", 8), ("antipodal", 32)]
out = []
for scenario, n in ROWS:
    for conditions_name, conditions in (("perfect", {}), ("starmac", STARMAC)):
        for case in ("goal", "pursuer"):
            config = EnvConfig(scenario=scenario, n_agents=n, dt=0.05, max_steps=2400, start_check="off",
                               non_cooperative=1, **conditions)
            seeker, pursuer = GoalSeeker.for_config(config), Pursuer()

            class Mixed:
                def act_array(self, observations):
                    actions = seeker.act_array(observations)
                    if case == "pursuer":
                        actions[:, 0] = pursuer.act_array(observations)[:, 0]
                    return actions

            # non_cooperative=None: every neighbour treated as cooperative, the law these figures were measured
            # with (Shield.for_config now passes the mask with exact states: docs/conditions/noncoop_rays.py).
            m = rollout(config, Mixed(), range(5), law="robust", shield_options={"non_cooperative": None}).metrics
            row = dict(scenario=scenario, n=n, conditions=conditions_name, quad_0=case, violations=m["violations"],
                       episodes_with_violation=m["episodes_with_violation"], min_separation=m["min_separation"],
                       goals_reached=m["goals_reached"], intervention_rate=m["intervention_rate"],
                       certified_start=m["certified_start"])
            out.append(row)
            print(json.dumps(row), flush=True)
json.dump(out, open(sys.argv[1], "w"), indent=1)
