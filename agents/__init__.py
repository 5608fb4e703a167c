"""Scripted policies with one protocol: ``act(observations) -> actions``.

Every policy maps a dict ``{agent: observation}`` to a dict ``{agent: action}`` of
actions in the env's action space ``Box(-1, 1, (2,))`` (normalised accelerations;
``(3,)`` in space, ``EnvConfig(dim=3)``: the scripted policies take ``dim``, and
:func:`make_policy` passes the config's). The work is done by ``act_array`` on stacked
``(..., D)`` observations, so the same policy drives the PettingZoo env and the batched core.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np

from ca_env.config import EnvConfig
from ca_env.dynamics import project_to_disk
from ca_env.observation import layout
from agents.base import ArrayPolicy
from agents.search import InfoSeeker


class Policy(Protocol):
    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]: ...


class ZeroPolicy(ArrayPolicy):
    """Zero acceleration: every vehicle coasts (``dim``: D, the vehicles' dimension)."""

    def __init__(self, dim: int = 2):
        self.dim = layout(dim).dim

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        return np.zeros(observations.shape[:-1] + (self.dim,))


class RandomPolicy(ArrayPolicy):
    """Uniform random actions in the unit disk (ball, ``dim = 3``), from its own seeded generator."""

    def __init__(self, seed: int | None = None, dim: int = 2):
        self.rng = np.random.default_rng(seed)
        self.dim = layout(dim).dim

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        shape = observations.shape[:-1]
        if self.dim == 3:
            from ca_env.comms import uniform_ball

            return uniform_ball(self.rng, 1.0, shape, 3)
        radius = np.sqrt(self.rng.uniform(size=shape))
        angle = self.rng.uniform(0.0, 2.0 * np.pi, size=shape)
        return np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=-1)


class GoalSeeker(ArrayPolicy):
    """Saturated PD controller to the goal, from the observation alone.

    ``a = damping * (sat(gain * e, cruise_speed) - v)`` with ``e`` the goal offset,
    i.e. a PD law ``kp e - kd v`` with ``kd = damping`` and ``kp = gain * damping``,
    whose velocity set-point saturates at ``cruise_speed`` and whose output saturates
    at ``a_max``. It plays the role of the paper's trajectory tracker.

    Args:
        position_scale, velocity_scale: the env's observation scales (m, m/s).
        a_max: acceleration bound used to normalise the action, m/s^2.
        gain: 1/s, set-point speed per metre of goal offset.
        damping: 1/s, velocity-error gain.
        cruise_speed: m/s.
        dim: D, the vehicles' dimension (the observation layout, :func:`ca_env.observation.layout`).
    """

    def __init__(self, position_scale=10.0, velocity_scale=3.0, a_max=1.7, gain=0.5, damping=1.2, cruise_speed=3.0,
                 dim=2):
        self.layout = layout(dim)
        self.position_scale = position_scale
        self.velocity_scale = velocity_scale
        self.a_max = np.asarray(a_max, dtype=float)
        self.gain = gain
        self.damping = damping
        self.cruise_speed = cruise_speed

    @classmethod
    def for_config(cls, config: EnvConfig, **kwargs) -> "GoalSeeker":
        a_max = config.a_max if isinstance(config.a_max, float) else np.asarray(config.a_max)[:, None]
        return cls(config.position_scale, config.velocity_scale, a_max, **{"dim": config.dim, **kwargs})

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        offset = observations[..., self.layout.goal_offset] * self.position_scale
        velocity = observations[..., self.layout.own_velocity] * self.velocity_scale
        set_point = project_to_disk(self.gain * offset, self.cruise_speed)
        acceleration = self.damping * (set_point - velocity)
        return project_to_disk(acceleration / self.a_max, 1.0)


class Pursuer(ArrayPolicy):
    """Full acceleration at the nearest observed neighbour: the paper's malicious pilots (``dim``: D)."""

    def __init__(self, dim: int = 2):
        self.layout = layout(dim)

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        shape = self.layout
        if observations.shape[-1] < shape.own_size + shape.slot_size:
            return np.zeros(observations.shape[:-1] + (shape.dim,))
        nearest = observations[..., shape.own_size: shape.own_size + shape.slot_size]  # slot 0, whatever follows
        toward = nearest[..., shape.slot_position] * nearest[..., shape.slot_mask, None]
        length = np.linalg.norm(toward, axis=-1, keepdims=True)
        return np.where(length > 1e-12, toward / np.maximum(length, 1e-12), 0.0)


class SB3Policy(ArrayPolicy):
    """A saved stable-baselines3 model, acting deterministically.

    Args:
        path: a ``.zip`` written by ``model.save`` (e.g. by ``ca-train``).
    """

    def __init__(self, path: str | Path):
        from stable_baselines3 import PPO

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"no model file at {path}")
        try:
            self.model = PPO.load(str(path), device="cpu")
        except Exception as error:  # SB3 raises many types for a corrupt zip
            raise ValueError(f"could not load an SB3 PPO model from {path}: {error}") from error

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        flat = observations.reshape(-1, observations.shape[-1]).astype(np.float32)
        actions, _ = self.model.predict(flat, deterministic=True)
        return project_to_disk(np.asarray(actions, dtype=float), 1.0).reshape(observations.shape[:-1] + (-1,))


SCRIPTED = ("goal", "random", "zero", "pursuer", "info")


def make_policy(spec: str, config: EnvConfig, seed: int | None = None) -> ArrayPolicy:
    """A policy by name (``goal``, ``random``, ``zero``, ``pursuer``, ``info``), a path to an SB3 model (``.zip``)
    or to a MAPPO model (``.pt``, :mod:`agents.mappo_policy`).

    ``info`` is :class:`InfoSeeker` (search task only); it reads the belief of the simulation it is
    bound to (:meth:`InfoSeeker.bind`; :func:`train.rollout.rollout` binds it).
    """
    if spec == "info":
        return InfoSeeker(config)
    if spec == "goal":
        return GoalSeeker.for_config(config)
    if spec == "random":
        return RandomPolicy(seed, config.dim)
    if spec == "zero":
        return ZeroPolicy(config.dim)
    if spec == "pursuer":
        return Pursuer(config.dim)
    if spec.endswith(".pt"):  # a MAPPO run's model.pt (ca-train --backend torchrl)
        from agents.mappo_policy import load_policy

        policy = load_policy(spec)
        if policy.obs_dim != config.observation_size:
            raise ValueError(f"model {spec} expects observations of size {policy.obs_dim}, but this config gives "
                             f"{config.observation_size} (neighbors_observed={config.neighbors_observed})")
        return policy
    if spec.endswith(".zip") or Path(spec).exists():
        policy = SB3Policy(spec)
        expected = (config.observation_size,)
        if policy.model.observation_space.shape != expected:
            raise ValueError(
                f"model {spec} expects observations of shape {policy.model.observation_space.shape}, "
                f"but this config gives {expected} (neighbors_observed={config.neighbors_observed})"
            )
        return policy
    raise ValueError(f"unknown policy {spec!r}: use one of {list(SCRIPTED)} or a path to a saved model (SB3 .zip, "
                     "MAPPO .pt)")


__all__ = ["ArrayPolicy", "GoalSeeker", "InfoSeeker", "Policy", "Pursuer", "RandomPolicy", "SB3Policy", "ZeroPolicy",
           "make_policy"]
