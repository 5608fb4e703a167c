"""PettingZoo wrapper that puts a shield law between the policy and the env."""

from __future__ import annotations

from typing import Any

from pettingzoo.utils import BaseParallelWrapper

from ca_env.episode import info_rows, reset_shield_columns

from shield.filter import Shield


class ShieldWrapper(BaseParallelWrapper):
    """Filter every agent's action through a shield law.

    The wrapper makes the shield the env's :attr:`ca_env.SwarmEnv.shield`, so the step goes
    through :class:`ca_env.episode.EpisodeRunner`, the driver that the SB3 adapter and the
    evaluation rollouts use too, so a wrapped env flies exactly the
    trajectory of the batched path for the same seed and law. Every agent's info holds,
    at reset and at every step, the flat shield fields (docs/infos.md,
    :data:`ca_env.episode.SHIELD_INFO_KEYS`): ``shield_active`` (bool), ``shield_proposed``
    and ``shield_applied`` (``(2,)`` accelerations, m/s^2), ``shield_correction``
    (``|applied - proposed|``, m/s^2) and ``shield_threats`` (int); at reset False, zeros
    and 0. They are numbers and fixed-shape arrays, so TorchRL's ``PettingZooWrapper``,
    RLlib's ``ParallelPettingZooEnv`` and PettingZoo's tests all take the wrapped env; the
    nested ``info["shield"]`` of earlier versions raises ``KeyError`` naming them
    (:func:`ca_env.episode.nested_shield_info` rebuilds it). The per-agent episode figures
    (``agent_active_steps``, ``agent_intervention_rate``, ``agent_mean_correction``) are in
    ``last_episode`` after the last step (:attr:`ca_env.SwarmEnv.last_episode`).
    ``reset`` checks the start against the law's certified start condition as
    ``EnvConfig.start_check`` says (:func:`ca_env.episode.check_starts`) and every info of
    the episode, reset included, holds it as ``certified_start`` (bool); for a law that
    states no condition the key is absent.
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
        env.shield = self.shield  # a component of the env: its episode driver filters every step with it
        self._certified: dict[str, bool] = {}

    def reset(self, seed: int | None = None, options: dict | None = None):
        observations, infos = self.env.reset(seed=seed, options=options)  # checks the start (EnvConfig.start_check)
        certified = self.env.certified_start
        self._certified = {} if certified is None else {"certified_start": certified}
        for info, shield_info in zip(infos.values(), info_rows(reset_shield_columns(len(infos), self.env.config.dim))):
            info.update(shield_info)
            info.update(self._certified)
        return observations, infos

    def step(self, actions: dict[str, Any]):
        result = self.env.step(actions)
        if self._certified:
            for info in result[4].values():
                info.update(self._certified)
        return result
