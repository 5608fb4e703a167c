"""PPO-Lagrangian: the standard constrained-RL baseline, as an SB3 callback.

The constrained problem ``max E[return]`` s.t. ``E[episode cost] <= limit`` is solved
through its Lagrangian ``max_pi min_{lambda >= 0} E[return] - lambda (E[episode cost] -
limit)``, as in OmniSafe's PPOLag and the Lagrangian MAPPO-L of Gu et al. 2021
("Multi-Agent Constrained Policy Optimisation"): the policy is trained by PPO on the
shaped reward ``r - lambda c`` (no separate cost value head: the cost enters the one
reward, so the value function learns ``V_r - lambda V_c`` for the current lambda), and
after every rollout lambda takes one step of projected dual ascent,

    lambda <- max(0, lambda + lr * (mean episode cost - limit)).

The cost ``c`` is the env's per-agent ``info["cost"]`` (1 in a step where the vehicle's
nearest neighbour is closer than d_min, :class:`ca_env.SwarmEnv`); an agent's *episode
cost* is its summed cost over the episode, and the mean is over the (agent) episodes that
ended in the rollout (lambda is left alone in a rollout where none ended). The reward
is shaped where SB3 stores it (the ``rewards`` array of ``collect_rollouts``, modified in
place before it goes into the rollout buffer); the returns that ``metrics.csv`` reports
stay the env's own. Lambda and the episode cost go to ``metrics.csv``
(``lagrange_lambda``, ``episode_cost``) and TensorBoard (``safety/lagrange_lambda``,
``safety/episode_cost``). A resumed run starts from the last lambda in ``metrics.csv``.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

#: metrics.csv columns added by a Lagrangian run.
COLUMNS = ("lagrange_lambda", "episode_cost")


def dual_ascent(multiplier: float, mean_cost: float, limit: float, lr: float) -> float:
    """One projected dual-ascent step: ``max(0, lambda + lr * (mean_cost - limit))``."""
    return max(0.0, multiplier + lr * (mean_cost - limit))


def last_multiplier(metrics_csv: Path) -> float:
    """The last ``lagrange_lambda`` logged in ``metrics_csv`` (0 when there is none)."""
    try:
        with Path(metrics_csv).open(newline="") as handle:
            values = [row.get("lagrange_lambda") for row in csv.DictReader(handle)]
    except OSError:
        return 0.0
    for value in reversed(values):
        try:
            number = float(value)
        except (TypeError, ValueError):
            continue
        if math.isfinite(number):
            return number
    return 0.0


def lagrangian_callback(cost_limit: float, lr: float, metrics_logger, initial: float = 0.0):
    """The SB3 callback of PPO-Lagrangian (module docstring).

    Args:
        cost_limit: the limit on the mean episode cost (steps below d_min per agent and episode).
        lr: the dual-ascent step size (lambda per unit of cost excess).
        metrics_logger: the run's :class:`train.train.MetricsLogger`; its ``extra`` row
            values receive lambda and the episode cost at every rollout end (put this
            callback before the logger's).
        initial: lambda at the start.
    """
    from stable_baselines3.common.callbacks import BaseCallback

    class Lagrangian(BaseCallback):
        def _on_training_start(self) -> None:
            self.multiplier = float(initial)
            self.episode_cost = np.zeros(self.training_env.num_envs)
            self.finished: list[float] = []
            metrics_logger.extra = {"lagrange_lambda": self.multiplier, "episode_cost": float("nan")}

        def _on_step(self) -> bool:
            infos = self.locals["infos"]
            cost = np.array([float(info.get("cost", 0.0)) for info in infos])
            rewards = self.locals["rewards"]
            rewards -= self.multiplier * cost  # in place: this array goes into the rollout buffer
            self.episode_cost += cost
            done = np.asarray(self.locals["dones"], dtype=bool)
            if done.any():
                self.finished.extend(self.episode_cost[done].tolist())
                self.episode_cost[done] = 0.0
            return True

        def _on_rollout_end(self) -> None:
            mean = float(np.mean(self.finished)) if self.finished else float("nan")
            if self.finished:
                self.multiplier = dual_ascent(self.multiplier, mean, cost_limit, lr)
            metrics_logger.extra = {"lagrange_lambda": self.multiplier, "episode_cost": mean}
            self.finished = []

    return Lagrangian()
