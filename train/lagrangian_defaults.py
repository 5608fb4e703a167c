"""The Lagrangian arms' defaults, in one place: ``ca-train``'s flags (:class:`train.train.TrainArgs`),
``ca-compare``'s ``ppo-lagrangian`` and ``mappo-lagrangian`` arms (:mod:`train.compare`) and the library's
:class:`train.lagrangian.PIDLagrangian` and :class:`train.lagrangian.LagrangianPPO` all read these.

Chosen by the sweep of docs/lagrangian.md ("The cap sweep", 2026-12-24: limit 25, ki 0.003, cap 10, by the rule of
docs/lagrangian/cap_sweep_rule.md; kp and kd unswept since the first sweep): the limit on the mean episode cost ``J_c`` (steps below d_min per
agent and 500-step episode), the PID gains of the multiplier (Stooke, Achiam and Abbeel, ICML 2020) and the cap on
lambda and on the PID's integral (anti-windup). This module imports nothing, so that both :mod:`train.train`
(light) and :mod:`train.lagrangian` (SB3) can read it without an import circle.
"""

#: ``--cost-limit``: the limit on ``J_c``, steps below d_min per agent and episode: about unshielded PPO's own
#: ``J_c`` in ca-compare's training mix (26 with lambda held at 0), so the constraint binds at its peaks (it was 5,
#: out of reach: lambda then sat at its cap).
COST_LIMIT = 25.0
#: ``--lagrange-lr``: the PID's integral gain ki, the multiplier's step (lambda per unit of ``J_c`` over the
#: limit, per rollout).
LAGRANGE_KI = 0.003
#: ``--lagrange-kp``: the PID's proportional gain.
LAGRANGE_KP = 0.01
#: ``--lagrange-kd``: the PID's derivative gain.
LAGRANGE_KD = 0.01
#: ``--lagrange-max``: the cap on lambda and on the PID's integral (anti-windup), so that the integral does not wind
#: up beyond it while the cost is over the limit. With the limit in reach lambda stays well under it (0.18 at 1M
#: agent-steps in the sweep); with a limit out of reach (5) caps of 3 and 10 were reached and cost most of the
#: goals, and the cap of 1 (the default before the sweep) fixed the trade at (A_r - A_c) / 2 (docs/lagrangian.md).
LAGRANGE_MAX = 10.0
