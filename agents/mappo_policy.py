"""The actor of a MAPPO run (``ca-train --backend torchrl``) as an :class:`agents.ArrayPolicy`.

:func:`load_policy` reads a run's ``model.pt`` (written by :func:`train.mappo.save_model`) and gives the
trained actor's mean action, so that ``ca-eval --policy RUN/model.pt``, ``ca-compare`` and
:func:`train.rollout.rollout` evaluate a MAPPO model as they evaluate an SB3 ``model.zip``
(:func:`agents.make_policy` takes either). The actor's network lives here, not in :mod:`train.mappo`,
because ``agents`` may not import ``train``.

Imported only by name (``agents.mappo_policy``) so that ``import agents`` does not import torch.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from torch import nn

from agents.base import ArrayPolicy

#: The ``algo`` entries a ``model.pt`` may hold (ca-train's ``--algo`` of the torchrl backend).
MODEL_ALGOS = ("mappo", "mappo-lagrangian")


#: The orthogonal gain of every hidden layer (SB3's ``ActorCriticPolicy`` init, ``ortho_init=True``).
HIDDEN_GAIN = 2 ** 0.5
#: The orthogonal gain of the actor's output layer (SB3's ``action_net``): initial mean actions near 0.
ACTOR_OUTPUT_GAIN = 0.01


def mlp(inputs: int, layers: Sequence[int], outputs: int, output_gain: float | None = None) -> nn.Sequential:
    """A tanh MLP ``inputs -> layers... -> outputs`` on the last dimension (SB3's default activation).

    With ``output_gain`` the weights are initialised as SB3 initialises its policies: orthogonal, gain
    :data:`HIDDEN_GAIN` on the hidden layers and ``output_gain`` on the last, biases 0. Without it, PyTorch's
    default init; with that init the MAPPO actor's initial mean actions are a random function of the
    observation and it learned several times slower than SB3 PPO at equal agent-steps (docs/torchrl.md).
    """
    modules, width = [], inputs
    for size in layers:
        modules += [nn.Linear(width, size), nn.Tanh()]
        width = size
    modules.append(nn.Linear(width, outputs))
    if output_gain is not None:
        for module in modules:
            if isinstance(module, nn.Linear):
                nn.init.orthogonal_(module.weight, gain=output_gain if module is modules[-1] else HIDDEN_GAIN)
                nn.init.zeros_(module.bias)
    return nn.Sequential(*modules)


class GaussianActor(nn.Module):
    """The shared, decentralised actor: ``(..., N, D)`` observations -> ``loc``, ``scale`` ``(..., N, A)``.

    Initialised as SB3's policy (:func:`mlp` with :data:`ACTOR_OUTPUT_GAIN`): every initial mean action is near 0.

    Args:
        obs_dim: ``D``. layers: hidden sizes. log_std_init: initial log standard deviation.
        action_dim: ``A``, the vehicles' dimension (``EnvConfig.dim``: 2, or 3 in space).
    """

    def __init__(self, obs_dim: int, layers: Sequence[int], log_std_init: float, action_dim: int = 2):
        super().__init__()
        self.net = mlp(obs_dim, layers, action_dim, output_gain=ACTOR_OUTPUT_GAIN)
        self.log_std = nn.Parameter(torch.full((action_dim,), float(log_std_init)))

    def forward(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc = self.net(observation)
        return loc, self.log_std.exp().expand_as(loc)


class MappoPolicy(ArrayPolicy):
    """The trained actor's mean action (``act_array`` on ``(..., D)`` observations -> ``(..., A)``, A its
    ``action_dim``)."""

    def __init__(self, actor: GaussianActor, obs_dim: int | None = None):
        self.actor = actor
        self.obs_dim = obs_dim

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            loc, _ = self.actor(torch.as_tensor(np.asarray(observations, dtype=np.float32)))
        return loc.numpy().astype(float)


def read_model(path: str | Path) -> dict[str, Any]:
    """The contents of a run's ``model.pt``, or ``ValueError`` naming ``path`` (``FileNotFoundError`` if absent)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no model file at {path}")
    try:
        saved = torch.load(path, map_location="cpu", weights_only=True)
        if not isinstance(saved, dict) or saved.get("algo") not in MODEL_ALGOS:
            raise TypeError(f"no 'algo' entry among {list(MODEL_ALGOS)}")
        return saved
    except (OSError, EOFError, KeyError, TypeError, RuntimeError, ValueError, pickle.UnpicklingError) as error:
        raise ValueError(f"path: {path} is not a MAPPO model.pt ({error})") from None


def load_policy(path: str | Path) -> MappoPolicy:
    """The :class:`MappoPolicy` of a run's ``model.pt`` (``ValueError`` naming ``path`` for anything else)."""
    saved = read_model(path)
    try:  # the action dimension is the length of the saved log_std (2 in the plane, 3 in space)
        actor = GaussianActor(saved["obs_dim"], saved["layers"], 0.0, int(saved["actor"]["log_std"].shape[0]))
        actor.load_state_dict(saved["actor"])
    except (KeyError, RuntimeError) as error:
        raise ValueError(f"path: {path} holds no actor of its recorded shape ({error})") from None
    return MappoPolicy(actor.eval(), int(saved["obs_dim"]))
