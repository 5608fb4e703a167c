"""An SB3 actor-critic policy with a separate cost critic (PPO-Lagrangian, :mod:`train.lagrangian`).

The actor and the reward critic are SB3's :class:`~stable_baselines3.common.policies.ActorCriticPolicy`
unchanged; :class:`CostActorCriticPolicy` adds ``cost_net``, an MLP of its own (no layer shared with
the reward critic) from the observation features to ``V_c``, the expected discounted cost. It lives
in the policy module so that ``model.zip`` holds it and ``PPO.load`` (``ca-eval``,
:class:`agents.SB3Policy`) loads the model as any other; acting never uses it.

Imported only by name (``agents.cost_policy``) so that ``import agents`` does not import torch.
"""

from __future__ import annotations

import torch as th
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn


class CostActorCriticPolicy(ActorCriticPolicy):
    """:class:`ActorCriticPolicy` plus ``cost_net``, a cost critic with the reward critic's layer sizes.

    Its parameters are in the policy's optimizer; they receive a gradient only from the cost
    critic's loss (the PPO loss never reaches them, and a parameter without a gradient is left
    alone by Adam), so it trains as a critic of its own.
    """

    def _build(self, lr_schedule) -> None:
        # Before the parent's _build, which makes the optimizer over self.parameters().
        arch = self.net_arch
        sizes = list(arch.get("vf", [])) if isinstance(arch, dict) else list(arch or [])
        layers: list[nn.Module] = []
        width = self.features_dim
        for size in sizes:
            layers += [nn.Linear(width, size), self.activation_fn()]
            width = size
        layers.append(nn.Linear(width, 1))
        self.cost_net = nn.Sequential(*layers)
        super()._build(lr_schedule)

    def predict_costs(self, obs: th.Tensor) -> th.Tensor:
        """``V_c(obs)``: ``(B, D)`` observations -> ``(B,)`` expected discounted cost (steps below d_min)."""
        features = self.extract_features(obs)
        if isinstance(features, tuple):  # separate feature extractors: the critics' one
            features = features[1]
        return self.cost_net(features).flatten()

    def cost_parameters(self) -> list[nn.Parameter]:
        """The cost critic's parameters (for its gradient clipping)."""
        return list(self.cost_net.parameters())
