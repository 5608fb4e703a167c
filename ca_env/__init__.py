"""Quadrotor-swarm environment: a PettingZoo parallel env over a batched physics core."""

from __future__ import annotations

from typing import Any

from pettingzoo.utils.conversions import parallel_to_aec

from ca_env.config import EnvConfig
from ca_env.core import PhysicalState, StepOutput, SwarmCore
from ca_env.env import SwarmEnv, make_config
from ca_env.scenarios import SCENARIOS, Scenario, ScenarioState


def parallel_env(config: EnvConfig | None = None, **overrides: Any) -> SwarmEnv:
    """The PettingZoo ``ParallelEnv``; ``overrides`` replace fields of ``config``."""
    return SwarmEnv(config, **overrides)


def env(config: EnvConfig | None = None, **overrides: Any):
    """The AEC form, through PettingZoo's ``parallel_to_aec`` conversion."""
    return parallel_to_aec(parallel_env(config, **overrides))


__all__ = [
    "EnvConfig", "PhysicalState", "SCENARIOS", "Scenario", "ScenarioState", "StepOutput",
    "SwarmCore", "SwarmEnv", "env", "make_config", "parallel_env",
]
