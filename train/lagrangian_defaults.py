"""The Lagrangian arms' defaults, in one place: ``ca-train``'s flags (:class:`train.train.TrainArgs`),
``ca-compare``'s ``ppo-lagrangian`` and ``mappo-lagrangian`` arms (:mod:`train.compare`) and the library's
:class:`train.lagrangian.PIDLagrangian` and :class:`train.lagrangian.LagrangianPPO` all read these.

Chosen by the sweeps of docs/lagrangian.md: the limit on the mean episode cost ``J_c`` (steps below d_min per
agent and 500-step episode), the PID gains of the multiplier (Stooke, Achiam and Abbeel, ICML 2020) and the cap on
lambda and on the PID's integral (anti-windup). This module imports nothing, so that both :mod:`train.train`
(light) and :mod:`train.lagrangian` (SB3) can read it without an import circle.
"""

#: ``--cost-limit``: the limit on ``J_c``, steps below d_min per agent and episode.
COST_LIMIT = 5.0
#: ``--lagrange-lr``: the PID's integral gain ki, the multiplier's step (lambda per unit of ``J_c`` over the
#: limit, per rollout).
LAGRANGE_KI = 0.001
#: ``--lagrange-kp``: the PID's proportional gain.
LAGRANGE_KP = 0.01
#: ``--lagrange-kd``: the PID's derivative gain.
LAGRANGE_KD = 0.01
#: ``--lagrange-max``: the cap on lambda and on the PID's integral (anti-windup). At 1 the cost's standardised
#: advantage never weighs more than the reward's ((A_r - lambda A_c) / (1 + lambda): at most half each). Without a
#: cap (it was 100) a limit the training mix does not reach raised lambda without end and the policy traded goals
#: for cost (docs/lagrangian.md, "Why it fell after its peak").
LAGRANGE_MAX = 1.0
