"""The Lagrangian arms' defaults, in one place: ``ca-train``'s flags (:class:`train.train.TrainArgs`),
``ca-compare``'s ``ppo-lagrangian`` and ``mappo-lagrangian`` arms (:mod:`train.compare`) and the library's
:class:`train.lagrangian.PIDLagrangian` and :class:`train.lagrangian.LagrangianPPO` all read these.

Chosen by the sweep of docs/lagrangian.md ("The cap sweep", 2026-12-24: limit 15, ki 0.001, cap 0.5, by the rule of
docs/lagrangian/cap_sweep_rule.md over all its cells; kp and kd unswept since the first sweep): the limit on the mean episode cost ``J_c`` (steps below d_min per
agent and 500-step episode), the PID gains of the multiplier (Stooke, Achiam and Abbeel, ICML 2020) and the cap on
lambda and on the PID's integral (anti-windup). This module imports nothing, so that both :mod:`train.train`
(light) and :mod:`train.lagrangian` (SB3) can read it without an import circle.
"""

#: ``--cost-limit``: the limit on ``J_c``, steps below d_min per agent and episode, below unshielded PPO's own
#: ``J_c`` in ca-compare's training mix (26 with lambda held at 0; it was 5).
COST_LIMIT = 15.0
#: ``--lagrange-lr``: the PID's integral gain ki, the multiplier's step (lambda per unit of ``J_c`` over the
#: limit, per rollout).
LAGRANGE_KI = 0.001
#: ``--lagrange-kp``: the PID's proportional gain.
LAGRANGE_KP = 0.01
#: ``--lagrange-kd``: the PID's derivative gain.
LAGRANGE_KD = 0.01
#: ``--lagrange-max``: the cap on lambda and on the PID's integral (anti-windup), so that the integral does not wind
#: up beyond it while the cost is over the limit. At 0.5 the cost's standardised advantage weighs at most a third of
#: the update ((A_r - lambda A_c) / (1 + lambda)); in the sweep lambda reached it and stayed there, and every
#: setting whose lambda passed 1 lost most of the goals (docs/lagrangian.md; the cap was 1 before the sweep, 100
#: before the cost critic's fix).
LAGRANGE_MAX = 0.5
