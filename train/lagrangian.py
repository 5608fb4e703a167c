"""PPO-Lagrangian with a PID multiplier and a separate cost critic (``ca-train --algo ppo-lagrangian``).

The constrained problem ``max E[return]`` s.t. ``J_c = E[episode cost] <= limit`` is solved through
its Lagrangian, in the form of OmniSafe's PPOLag / CPPOPID and SafePO's MAPPO-L:

* a **cost critic** ``V_c`` of its own (:class:`agents.cost_policy.CostActorCriticPolicy`) learns the
  discounted cost; the cost advantage ``A_c`` comes from GAE on it, as ``A_r`` on the reward critic
  (SB3's :meth:`RolloutBuffer.compute_returns_and_advantage`, run on a second buffer);
* the policy is trained by PPO's clipped loss on ``(A_r - lambda A_c) / (1 + lambda)``, with ``A_r`` and
  ``A_c`` standardised over the rollout (:func:`combine_advantages`), so the surrogate keeps its scale
  whatever lambda is (SB3's per-minibatch normalisation is off: it would undo the weighting);
* lambda follows the **PID Lagrangian** of Stooke, Achiam and Abbeel (ICML 2020; :class:`PIDLagrangian`),
  which with ``kp = kd = 0`` is plain projected dual ascent with step ``ki`` (:func:`dual_ascent`).

The cost ``c`` is the env's per-agent ``info["cost"]`` (1 in a step where the vehicle's nearest
neighbour is closer than d_min, :class:`ca_env.SwarmEnv`). The rewards that SB3 stores are the env's
own, not shaped. Lambda is updated after every rollout on ``J_c``'s estimate from that rollout: its
mean cost per agent-step times the episode length (``episode_steps``), the episode cost at the
rollout's cost rate. Every row contributes every step, so lambda moves at every rollout; the episodes
of one training copy all start and end together (fixed length), so most rollouts end none, and the
mean cost of the episodes that ended is only logged (``episode_cost``).

Logged per rollout to ``metrics.csv`` (:data:`COLUMNS`) and TensorBoard (``safety/...``): lambda, the
estimate, the episode cost of the episodes that ended, the cost critic's loss (of the update after
the previous rollout: the row is written before this rollout's update), the cost critic's estimate
against its targets, the raw advantages' scales and the actor's standard deviation and entropy (those
that collected the rollout). The PID state is
an attribute of the model, saved in ``model.zip`` / ``checkpoint.zip``, so a resumed run goes on
with it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.utils import obs_as_tensor
from torch.nn import functional

from train.lagrangian_defaults import COST_LIMIT, LAGRANGE_KD, LAGRANGE_KI, LAGRANGE_KP, LAGRANGE_MAX

#: metrics.csv columns added by a PPO-Lagrangian run: the multiplier and the cost (lambda, ``J_c``'s estimate, the
#: mean cost of the episodes that ended, the cost critic's loss), the cost critic's estimate against its targets
#: (:func:`critic_fit`), the two advantages' raw scales and correlation (:func:`advantage_scales`) and the actor's
#: spread (:func:`policy_spread`).
COLUMNS = ("lagrange_lambda", "cost_estimate", "episode_cost", "cost_value_loss",
           "cost_value_mean", "cost_return_mean", "cost_explained_variance",
           "reward_advantage_std", "cost_advantage_std", "advantage_correlation",
           "policy_std", "policy_entropy")


def episode_cost_estimate(cost_rate: float, episode_steps: int) -> float:
    """``J_c``'s estimate from a rollout: its mean cost per agent-step times the episode length, steps.

    Every row of the rollout counts every step, so the estimate exists in rollouts where no episode ended.
    """
    return float(cost_rate) * int(episode_steps)


def critic_fit(values: np.ndarray, returns: np.ndarray) -> dict[str, float]:
    """The cost critic against its targets over a rollout: ``cost_value_mean`` (mean ``V_c``), ``cost_return_mean``
    (mean GAE return, the discounted cost-to-go it regresses on, steps below d_min) and ``cost_explained_variance``
    (``1 - Var(returns - values) / Var(returns)``: 1 a perfect fit, 0 no better than the mean, NaN when the returns
    do not vary).

    Args:
        values, returns: same-shape arrays (any shape).
    """
    values, returns = np.asarray(values, dtype=float).ravel(), np.asarray(returns, dtype=float).ravel()
    spread = float(np.var(returns))
    explained = float("nan") if spread == 0.0 else 1.0 - float(np.var(returns - values)) / spread
    return {"cost_value_mean": float(values.mean()), "cost_return_mean": float(returns.mean()),
            "cost_explained_variance": explained}


def advantage_scales(reward_advantages: np.ndarray, cost_advantages: np.ndarray) -> dict[str, float]:
    """The raw advantages of a rollout before :func:`combine_advantages`: ``reward_advantage_std`` (reward units),
    ``cost_advantage_std`` (steps below d_min) and ``advantage_correlation`` (Pearson's, NaN when either is
    constant; positive: the actions that gain reward also gain cost).

    Args:
        reward_advantages, cost_advantages: same-shape arrays (any shape).
    """
    reward, cost = np.asarray(reward_advantages, dtype=float).ravel(), np.asarray(cost_advantages, dtype=float).ravel()
    reward_std, cost_std = float(reward.std()), float(cost.std())
    correlation = (float("nan") if reward_std == 0.0 or cost_std == 0.0 else
                   float(np.mean((reward - reward.mean()) * (cost - cost.mean())) / (reward_std * cost_std)))
    return {"reward_advantage_std": reward_std, "cost_advantage_std": cost_std, "advantage_correlation": correlation}


def policy_spread(policy) -> dict[str, float]:
    """The actor's exploration: ``policy_std`` (mean of the diagonal Gaussian's standard deviations, action units:
    m/s^2 before clipping) and ``policy_entropy`` (its differential entropy per agent-step, nats, summed over the
    action's components); NaN for a policy without SB3's state-independent ``log_std``."""
    log_std = getattr(policy, "log_std", None)
    if log_std is None:
        return {"policy_std": float("nan"), "policy_entropy": float("nan")}
    with th.no_grad():
        std = th.exp(log_std.detach().float())
        entropy = th.distributions.Normal(th.zeros_like(std), std).entropy().sum()
    return {"policy_std": float(std.mean()), "policy_entropy": float(entropy)}


def dual_ascent(multiplier: float, mean_cost: float, limit: float, lr: float) -> float:
    """One projected dual-ascent step: ``max(0, lambda + lr * (mean_cost - limit))``."""
    return max(0.0, multiplier + lr * (mean_cost - limit))


@dataclass
class PIDLagrangian:
    """The PID Lagrange multiplier of Stooke, Achiam and Abbeel (ICML 2020, Algorithm 2).

    With ``delta = J_c - limit`` at update ``k``::

        I      <- min(max_multiplier, max(0, I + ki * delta))   (dual ascent, :func:`dual_ascent`; anti-windup)
        P       = EMA_alpha_p(delta)
        D       = max(0, EMA_alpha_d(J_c) - EMA_alpha_d(J_c) d_delay updates ago)
        lambda  = clip(kp * P + I + kd * D, 0, max_multiplier)

    The integral term raises lambda for as long as the cost is over the limit; the proportional
    term answers at once and falls back when the cost does (no overshoot by accumulated integral);
    the derivative term resists a rising cost. The integral is held within ``[0, max_multiplier]``
    (anti-windup, as OmniSafe's CPPOPID clamps it under ``diff_norm``): while lambda sits at its cap the
    integral does not wind up beyond it, so lambda falls as soon as the cost comes under the limit.
    Units: lambda is the weight of the standardised cost advantage against the reward's
    (:func:`combine_advantages`); gains per unit of episode cost over the limit.

    Attributes:
        kp, ki, kd: the gains (>= 0, finite; defaults: :mod:`train.lagrangian_defaults`, ca-train's).
        d_delay: updates between the two smoothed costs of the derivative term (>= 1).
        alpha_p, alpha_d: EMA factors of the proportional error and of the cost, in [0, 1).
        max_multiplier: upper bound on lambda and on the integral (> 0; ``ca-train --lagrange-max``,
            default :data:`train.lagrangian_defaults.LAGRANGE_MAX`).
        initial: lambda (and the integral) at the start (>= 0).
    """

    kp: float = LAGRANGE_KP
    ki: float = LAGRANGE_KI
    kd: float = LAGRANGE_KD
    d_delay: int = 10
    alpha_p: float = 0.95
    alpha_d: float = 0.95
    max_multiplier: float = LAGRANGE_MAX
    initial: float = 0.0
    integral: float = field(default=0.0, init=False)
    smoothed_error: float = field(default=0.0, init=False)
    smoothed_cost: float = field(default=0.0, init=False)
    history: list[float] = field(default_factory=list, init=False)
    multiplier: float = field(default=0.0, init=False)

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd", "initial"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if isinstance(self.d_delay, bool) or not isinstance(self.d_delay, int) or self.d_delay < 1:
            raise ValueError(f"d_delay must be an integer >= 1, got {self.d_delay!r}")
        for name in ("alpha_p", "alpha_d"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0.0 <= value < 1.0):
                raise ValueError(f"{name} must be in [0, 1), got {value!r}")
        if not (isinstance(self.max_multiplier, (int, float)) and np.isfinite(self.max_multiplier)
                and self.max_multiplier > 0):
            raise ValueError(f"max_multiplier must be a finite number > 0, got {self.max_multiplier!r}")
        self.integral = min(float(self.initial), float(self.max_multiplier))
        self.multiplier = min(float(self.initial), float(self.max_multiplier))
        self.history = [0.0]

    def update(self, cost: float, limit: float) -> float:
        """One update on the measured ``cost`` (an estimate of ``J_c``) against ``limit``; returns lambda.

        Raises:
            ValueError: a cost or limit that is not finite (lambda would become NaN).
        """
        if not (np.isfinite(cost) and np.isfinite(limit)):
            raise ValueError(f"cost and limit must be finite, got cost={cost!r}, limit={limit!r}")
        delta = float(cost) - float(limit)
        self.integral = min(dual_ascent(self.integral, float(cost), float(limit), self.ki), self.max_multiplier)
        self.smoothed_error = self.alpha_p * self.smoothed_error + (1.0 - self.alpha_p) * delta
        self.smoothed_cost = self.alpha_d * self.smoothed_cost + (1.0 - self.alpha_d) * float(cost)
        derivative = max(0.0, self.smoothed_cost - self.history[0])
        output = self.kp * self.smoothed_error + self.integral + self.kd * derivative
        self.multiplier = float(min(max(0.0, output), self.max_multiplier))
        self.history = (self.history + [self.smoothed_cost])[-self.d_delay:]
        return self.multiplier


def combine_advantages(reward_advantages: np.ndarray, cost_advantages: np.ndarray, multiplier: float) -> np.ndarray:
    """``(A_r - lambda A_c) / (1 + lambda)`` with both advantages standardised over the rollout.

    OmniSafe only centres ``A_c``; standardising it too makes lambda unitless (lambda = 1 weighs the
    cost and the reward advantages alike, whatever the cost's scale), so the multiplier's step means
    the same at any cost rate. An all-equal advantage (no cost in the rollout) standardises to 0.

    Args:
        reward_advantages, cost_advantages: same-shape arrays (any shape), from the two critics' GAE.
        multiplier: lambda >= 0.
    """
    reward = (reward_advantages - reward_advantages.mean()) / (reward_advantages.std() + 1e-8)
    cost = (cost_advantages - cost_advantages.mean()) / (cost_advantages.std() + 1e-8)
    return (reward - multiplier * cost) / (1.0 + multiplier)


def cost_critic_data(rollout_buffer: RolloutBuffer, cost_buffer: RolloutBuffer) -> tuple[np.ndarray, np.ndarray]:
    """The cost critic's regression data: each observation of the rollout and its own cost return.

    ``cost_buffer`` keeps the rollout's ``(n_steps, n_envs)`` layout; PPO's update (SB3's
    :meth:`RolloutBuffer.get`) turns ``rollout_buffer``'s arrays into ``(n_envs * n_steps, ...)``, env-major
    (``swap_and_flatten``). The returns are laid out as the observations are, so that row ``i`` of both is one
    agent-step. (Before 2026-12-24 the step-major returns met env-major observations after the update: the critic
    regressed on another step's target and learned only the mean, docs/lagrangian.md.)

    Returns:
        observations ``(M, D)`` and cost returns ``(M,)``, ``M = n_steps * n_envs``, row for row.
    """
    observations = rollout_buffer.observations
    returns = cost_buffer.returns
    if rollout_buffer.generator_ready:  # flattened env-major by get()
        returns = RolloutBuffer.swap_and_flatten(returns)
    return observations.reshape(-1, observations.shape[-1]), np.asarray(returns).reshape(-1)


class _CostTap:
    """Stands between SB3's ``collect_rollouts`` and the run's callback: records each step's cost and the
    terminal observations of truncated episodes (for the cost critic's bootstrap), and runs the
    model's post-rollout step before the callback's ``on_rollout_end`` (which logs its results)."""

    def __init__(self, model, inner):
        self.model = model
        self.inner = inner
        self.locals: dict[str, Any] = {}

    def on_rollout_start(self) -> None:
        self.model.rollout_started()
        self.inner.on_rollout_start()

    def update_locals(self, locals_: dict[str, Any]) -> None:
        self.locals = locals_
        self.inner.update_locals(locals_)

    def on_step(self) -> bool:
        self.model.record_step(self.locals["infos"], self.locals["dones"])
        return self.inner.on_step()

    def on_rollout_end(self) -> None:
        self.model.rollout_finished()
        self.inner.on_rollout_end()


class LagrangianPPO(PPO):
    """SB3 PPO with a cost critic and a PID Lagrange multiplier (module docstring).

    Args:
        policy: :class:`agents.cost_policy.CostActorCriticPolicy` (a policy with ``predict_costs``).
        env: the training VecEnv; each row's ``info["cost"]`` is the cost.
        cost_limit: the limit on ``J_c``, steps below d_min per agent and episode (>= 0; default
            :data:`train.lagrangian_defaults.COST_LIMIT`, ca-train's).
        multiplier: the :class:`PIDLagrangian` (a new one with its defaults when None).
        episode_steps: the training episodes' length, steps (``J_c``'s estimate is the cost rate
            times this).
        **kwargs: PPO's; ``normalize_advantage`` is forced off (:func:`combine_advantages`).
    """

    def __init__(self, policy, env, cost_limit: float = COST_LIMIT, multiplier: PIDLagrangian | None = None,
                 episode_steps: int = 1, **kwargs):
        if not (np.isfinite(cost_limit) and cost_limit >= 0):
            raise ValueError(f"cost_limit must be a finite number >= 0, got {cost_limit!r}")
        if isinstance(episode_steps, bool) or not isinstance(episode_steps, int) or episode_steps < 1:
            raise ValueError(f"episode_steps must be an integer >= 1, got {episode_steps!r}")
        self.cost_limit = float(cost_limit)
        self.multiplier = multiplier if multiplier is not None else PIDLagrangian()
        self.episode_steps = episode_steps
        self.lagrangian_stats: dict[str, float] = {}
        kwargs["normalize_advantage"] = False
        super().__init__(policy, env, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        if not hasattr(self.policy, "predict_costs"):
            raise ValueError("LagrangianPPO needs a policy with a cost critic "
                             "(agents.cost_policy.CostActorCriticPolicy)")
        self.cost_buffer = RolloutBuffer(self.n_steps, self.observation_space, self.action_space,
                                         device=self.device, gamma=self.gamma, gae_lambda=self.gae_lambda,
                                         n_envs=self.n_envs)
        self.step_costs = np.zeros((self.n_steps, self.n_envs), dtype=np.float32)
        self.running_cost = np.zeros(self.n_envs)

    def _excluded_save_params(self) -> list[str]:
        return super()._excluded_save_params() + ["cost_buffer", "step_costs", "running_cost", "lagrangian_stats"]

    # --- the rollout ------------------------------------------------------------------------

    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps: int) -> bool:
        return super().collect_rollouts(env, _CostTap(self, callback), rollout_buffer, n_rollout_steps)

    def rollout_started(self) -> None:
        """Before a rollout's first step: clear the per-rollout records."""
        self.step_index = 0
        self.step_costs[:] = 0.0
        self.truncated: list[tuple[int, int, np.ndarray]] = []
        self.finished_costs: list[float] = []
        if not hasattr(self, "running_cost") or self.running_cost.shape != (self.n_envs,):
            self.running_cost = np.zeros(self.n_envs)

    def record_step(self, infos, dones) -> None:
        """After ``env.step``: the rows' costs, the episode costs that ended, the truncations."""
        cost = np.fromiter((float(info.get("cost", 0.0)) for info in infos), dtype=float, count=len(infos))
        if not np.all(np.isfinite(cost)):
            raise ValueError("info['cost'] must be finite")
        self.step_costs[self.step_index] = cost
        self.running_cost += cost
        done = np.asarray(dones, dtype=bool)
        for row in np.flatnonzero(done):
            self.finished_costs.append(float(self.running_cost[row]))
            info = infos[row]
            if info.get("terminal_observation") is not None and info.get("TimeLimit.truncated", False):
                self.truncated.append((self.step_index, int(row), info["terminal_observation"]))
        self.running_cost[done] = 0.0
        self.step_index += 1

    def cost_values(self, observations: np.ndarray) -> th.Tensor:
        """``V_c`` of ``(..., D)`` observations, flattened to ``(M,)``."""
        flat = observations.reshape(-1, observations.shape[-1])
        with th.no_grad():
            return self.policy.predict_costs(obs_as_tensor(flat, self.device))

    def rollout_finished(self) -> None:
        """After the last step: cost GAE, the multiplier's update, the combined advantages."""
        buffer, costs = self.rollout_buffer, self.step_costs.astype(np.float32).copy()
        if self.truncated:  # bootstrap a time-limit truncation with V_c, as SB3 does with V_r
            terminal = np.stack([obs for _, _, obs in self.truncated])
            values = self.cost_values(terminal).cpu().numpy()
            for (step, row, _), value in zip(self.truncated, values):
                costs[step, row] += self.gamma * value
        cost_buffer = self.cost_buffer
        cost_buffer.rewards[:] = costs
        cost_buffer.values[:] = self.cost_values(buffer.observations).cpu().numpy().reshape(costs.shape)
        cost_buffer.episode_starts[:] = buffer.episode_starts
        cost_buffer.compute_returns_and_advantage(last_values=self.cost_values(self._last_obs),
                                                  dones=np.asarray(self._last_episode_starts))
        estimate = episode_cost_estimate(float(self.step_costs.mean()), self.episode_steps)
        multiplier = self.multiplier.update(estimate, self.cost_limit)
        diagnostics = {**critic_fit(cost_buffer.values, cost_buffer.returns),
                       **advantage_scales(buffer.advantages, cost_buffer.advantages), **policy_spread(self.policy)}
        buffer.advantages[:] = combine_advantages(buffer.advantages, cost_buffer.advantages, multiplier)
        episode_cost = float(np.mean(self.finished_costs)) if self.finished_costs else float("nan")
        self.lagrangian_stats = {"lagrange_lambda": multiplier, "cost_estimate": estimate,
                                 "episode_cost": episode_cost,
                                 "cost_value_loss": self.lagrangian_stats.get("cost_value_loss", float("nan")),
                                 **diagnostics}
        for key, value in self.lagrangian_stats.items():
            self.logger.record(f"safety/{key}", value)

    # --- the update -------------------------------------------------------------------------

    def train(self) -> None:
        """PPO's update of the actor and reward critic, then the cost critic's regression on its returns."""
        super().train()
        self.train_cost_critic()

    def train_cost_critic(self) -> float:
        """``n_epochs`` passes of minibatch regression of ``V_c`` on the rollout's cost returns; returns the mean
        loss. Only the cost critic's parameters receive gradients, so only they move."""
        observations, targets = cost_critic_data(self.rollout_buffer, self.cost_buffer)
        size = len(targets)
        losses = []
        for _ in range(self.n_epochs):
            order = np.random.permutation(size)
            for start in range(0, size, self.batch_size):
                index = order[start:start + self.batch_size]
                prediction = self.policy.predict_costs(obs_as_tensor(observations[index], self.device))
                loss = functional.mse_loss(prediction, th.as_tensor(targets[index], device=self.device))
                self.policy.optimizer.zero_grad(set_to_none=True)  # None grads: Adam leaves the rest alone
                loss.backward()
                th.nn.utils.clip_grad_norm_(self.policy.cost_parameters(), self.max_grad_norm)
                self.policy.optimizer.step()
                losses.append(float(loss.item()))
        self.lagrangian_stats["cost_value_loss"] = float(np.mean(losses))
        self.logger.record("safety/cost_value_loss", self.lagrangian_stats["cost_value_loss"])
        return self.lagrangian_stats["cost_value_loss"]


def pid_from_args(args) -> PIDLagrangian:
    """The :class:`PIDLagrangian` of a :class:`train.train.TrainArgs` (its ``lagrange_*`` fields)."""
    return PIDLagrangian(kp=args.lagrange_kp, ki=args.lagrange_lr, kd=args.lagrange_kd,
                         max_multiplier=args.lagrange_max)


def stats_callback(metrics_logger):
    """SB3 callback: at each rollout end, hand the :class:`LagrangianPPO` model's ``lagrangian_stats``
    to the run's :class:`train.train.MetricsLogger` (put it before the logger's callback)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Stats(BaseCallback):
        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            metrics_logger.extra = dict(self.model.lagrangian_stats)

    return Stats()
