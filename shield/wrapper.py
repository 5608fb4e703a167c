"""PettingZoo wrapper that puts a shield law between the policy and the env."""

from __future__ import annotations

from typing import Any

import numpy as np
from pettingzoo.utils import BaseParallelWrapper

from ca_env.dynamics import project_to_disk
from shield.filter import filter_accelerations


class ShieldWrapper(BaseParallelWrapper):
    """Replace each agent's action by the shielded one.

    State is read only through ``env.unwrapped.physical_state()``. Each step adds
    ``infos[agent]["shield"]`` with ``active`` (bool), ``proposed`` and ``applied``
    accelerations (m/s^2, ``(2,)``), ``correction`` (``|applied - proposed|``, m/s^2) and
    ``threats`` (int). On the last step of an episode it also holds ``episode``: the
    agent's ``active_steps``, ``steps``, ``intervention_rate`` and ``mean_correction``.

    Args:
        env: a :class:`ca_env.SwarmEnv`, possibly wrapped.
        law: a name from :data:`shield.LAWS`.
        **options: passed to the law.
    """

    def __init__(self, env, law: str = "robust", **options: Any):
        super().__init__(env)
        self.law = law
        self.options = options
        state = env.unwrapped.physical_state()
        # Fail at construction, not at the first step, for a bad law, option or N.
        filter_accelerations(
            state.positions, state.velocities, np.zeros_like(state.positions),
            d_min=env.unwrapped.config.d_min, a_max=state.a_max, dt=env.unwrapped.config.dt, law=law, **options,
        )
        self.active_steps = np.zeros(len(env.possible_agents), dtype=np.int64)
        self.correction_sum = np.zeros(len(env.possible_agents))
        self.steps = 0
        self.last_result = None
        self.index = {agent: i for i, agent in enumerate(env.possible_agents)}

    def reset(self, seed: int | None = None, options: dict | None = None):
        self.active_steps[:] = 0
        self.correction_sum[:] = 0.0
        self.steps = 0
        self.last_result = None
        return self.env.reset(seed=seed, options=options)

    def step(self, actions: dict[str, Any]):
        base = self.env.unwrapped
        config = base.config
        state = base.physical_state()
        proposed = project_to_disk(base.actions_to_array(actions) * state.a_max[:, None], state.a_max)
        result = filter_accelerations(
            state.positions, state.velocities, proposed,
            d_min=config.d_min, a_max=state.a_max, dt=config.dt, law=self.law, **self.options,
        )
        self.last_result = result
        shielded = result.accelerations / state.a_max[:, None]
        index = self.index
        live = list(self.env.agents)
        observations, rewards, terminated, truncated, infos = self.env.step({a: shielded[index[a]] for a in live})
        if base.render_mode is not None:
            from ca_env.rendering import avoid_set_overlay

            # Frames show the avoid sets of the vehicles this step overrode (paper Fig. 6).
            base.set_render_overlay(avoid_set_overlay(base.physical_state(), config, self.law, result.active))
        correction = result.correction
        self.steps += 1
        self.active_steps += result.active
        self.correction_sum += correction
        done = not self.env.agents
        for agent in infos:
            i = index[agent]
            report = {
                "active": bool(result.active[i]),
                "proposed": proposed[i].copy(),
                "applied": result.accelerations[i].copy(),
                "correction": float(correction[i]),
                "threats": int(result.threats[i]),
            }
            if done:
                report["episode"] = {
                    "active_steps": int(self.active_steps[i]),
                    "steps": self.steps,
                    "intervention_rate": float(self.active_steps[i] / self.steps),
                    "mean_correction": float(self.correction_sum[i] / self.steps),
                }
            infos[agent]["shield"] = report
        return observations, rewards, terminated, truncated, infos
