"""Quadrotor-swarm environment: a PettingZoo parallel env over a batched physics core.

The physics (:mod:`ca_env.dynamics`, :mod:`ca_env.core`, :mod:`ca_env.episode`) needs only
numpy; PettingZoo and Gymnasium are imported when the env itself is first used, so that
``import shield`` (which builds on the physics) does not load them.
"""

from __future__ import annotations

import importlib
from typing import Any

from ca_env.config import EnvConfig
from ca_env.core import PhysicalState, StepOutput, SwarmCore
from ca_env.scenarios import SCENARIOS, Scenario, ScenarioState
from ca_env.task import TASK_TYPES, GoalTask, SearchTask, Task, register_task

#: Names served lazily from the module that defines them (PettingZoo is imported there).
_LAZY = {"SwarmEnv": "ca_env.parallel", "make_config": "ca_env.parallel"}


def parallel_env(config: EnvConfig | None = None, **overrides: Any):
    """The PettingZoo ``ParallelEnv`` (:class:`ca_env.parallel.SwarmEnv`); ``overrides`` replace fields of ``config``."""
    from ca_env.parallel import SwarmEnv

    return SwarmEnv(config, **overrides)


def env(config: EnvConfig | None = None, **overrides: Any):
    """The AEC form, through PettingZoo's ``parallel_to_aec`` conversion."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(config, **overrides))


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'ca_env' has no attribute {name!r}")


__all__ = [
    "EnvConfig", "GoalTask", "PhysicalState", "SCENARIOS", "Scenario", "ScenarioState", "SearchTask", "StepOutput",
    "SwarmCore", "SwarmEnv", "TASK_TYPES", "Task", "env", "make_config", "parallel_env", "register_task",
]
