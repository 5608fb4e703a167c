"""PettingZoo wrapper that puts a shield law between the policy and the env."""

from __future__ import annotations

from typing import Any

from pettingzoo.utils import BaseParallelWrapper

from ca_env.episode import check_starts

from shield.filter import Shield


class ShieldWrapper(BaseParallelWrapper):
    """Filter every agent's action through a shield law.

    The step goes through :func:`ca_env.episode.shielded_step`, the path that the SB3
    adapter and the evaluation rollouts take too, so a wrapped env flies exactly the
    trajectory of the batched path for the same seed and law. Each step adds
    ``infos[agent]["shield"]`` with ``active`` (bool), ``proposed`` and ``applied``
    accelerations (m/s^2, ``(2,)``), ``correction`` (``|applied - proposed|``, m/s^2) and
    ``threats`` (int); on the last step of an episode it also holds ``episode``: the
    agent's ``active_steps``, ``steps``, ``intervention_rate`` and ``mean_correction``.
    ``reset`` checks the start against the law's certified start condition as
    ``EnvConfig.start_check`` says (:func:`ca_env.episode.check_starts`) and reports it in
    every agent's reset info as ``certified_start`` (None for laws that state none).
    Frames drawn by ``render()`` show the vehicles the shield overrode and the avoid
    regions the law tested (for ``robust``, the stopping corridors).

    Args:
        env: a :class:`ca_env.SwarmEnv` (wrap it directly; put other wrappers outside).
        law: a name from :data:`shield.LAWS`, or a user's law as ``"module:function"`` (:mod:`shield.registry`).
        compensate: when the env declares communication and sensing conditions
            (``EnvConfig.has_conditions``), each vehicle's shield sees only its received view
            (:meth:`ca_env.SwarmEnv.received_view`) and ``robust`` compensates for the age and
            error of each message (:func:`shield.robust.robust_view_law`); False turns the
            compensation off (for comparison).
        **options: passed to the law.

    Raises:
        ValueError: unknown law or option, or ``env`` is not a bare ``SwarmEnv``.
    """

    def __init__(self, env, law: str = "robust", compensate: bool = True, **options: Any):
        super().__init__(env)
        if env is not env.unwrapped or not hasattr(env, "physical_state"):
            raise ValueError("ShieldWrapper must wrap a ca_env SwarmEnv directly; put other wrappers outside it")
        self.law = law
        self.shield = Shield.for_config(law, env.config, compensate=compensate, **options)

    def reset(self, seed: int | None = None, options: dict | None = None):
        observations, infos = self.env.reset(seed=seed, options=options)
        certified = check_starts(self.env.core, self.shield)
        for info in infos.values():
            info["certified_start"] = None if certified is None else bool(certified[0])
        return observations, infos

    def step(self, actions: dict[str, Any]):
        return self.env.step(actions, shield=self.shield)
