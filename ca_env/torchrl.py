"""A natively batched TorchRL environment over :class:`ca_env.core.SwarmCore` (the VMAS pattern).

:class:`SwarmTorchRLEnv` is a ``torchrl.envs.EnvBase`` with ``batch_size=[B]``: ``B`` independent swarms of
``N`` vehicles, stepped as arrays in one core and driven by :class:`ca_env.episode.EpisodeRunner` (the one
episode path every adapter shares: the certified-start check, :func:`ca_env.episode.shielded_step`, the
intervention penalty and the episode tally). Nothing is looped per copy or per agent.

The tensordict layout (shapes with the batch ``B`` first; ``N`` vehicles, ``D`` observation entries):

* ``("agents", "observation")`` ``(B, N, D)`` float32 (layout: :mod:`ca_env.observation`).
* ``("agents", "action")`` ``(B, N, 2)`` float32 (``(B, N, 3)`` with ``EnvConfig.dim = 3``), normalised
  acceleration (``a_max * action``, projected onto the disk, or ball, ``|a| <= a_max``).
* ``("agents", "reward")`` ``(B, N, 1)`` float32: the core's reward minus the intervention penalty.
* ``("agents", "cost")`` ``(B, N, 1)`` float32: 1.0 where the vehicle is closer than ``d_min`` to another.
* ``("agents", "done" | "terminated" | "truncated")`` ``(B, N, 1)`` bool, and the same at the root
  ``(B, 1)``: an episode ends for every vehicle of a copy together.
* ``"state"`` ``(B, 6 N)`` float32 (``(B, 9 N)`` in 3-D): positions, velocities and goals of every vehicle, one
  row of six (nine) per vehicle (:meth:`ca_env.core.SwarmCore.global_state`, as ``SwarmEnv.state()``).
* ``("agents", "info", key)``: the per-agent infos of docs/infos.md as flat tensors, ``(B, N)`` for a scalar
  and ``(B, N, 2)`` (``(B, N, 3)`` in 3-D) for a vector: ``min_separation``, ``goal_distance``, ``reached`` and ``acceleration``
  (:data:`ca_env.episode.BASE_INFO_KEYS` less ``cost``, which is ``("agents", "cost")``), and with a shield
  :data:`ca_env.episode.SHIELD_INFO_KEYS` (``shield_active`` bool, ``shield_proposed`` and ``shield_applied``
  m/s^2, ``shield_correction`` m/s^2, ``shield_threats`` int64).

Resets follow TorchRL: ``env.reset()`` starts every copy; ``step_and_maybe_reset`` and ``rollout`` call
``_reset`` with a root ``"_reset"`` ``(B, 1)`` mask (or ``("agents", "_reset")`` ``(B, N, 1)``, equal within a
copy) and only those copies start a new episode. All randomness comes from the seeds: after
``env.set_seed(s)`` (or ``env.reset(seed=s)``) copy ``b`` is reset from seed ``s + b``, and later episodes of a
copy draw from its own generator, so copy 0 flies what ``ca_env.parallel_env(config)`` flies after
``reset(seed=s)`` and then ``reset()`` at each episode end.

The metrics of every finished episode (:func:`ca_env.episode.episode_metrics`) are appended to
:attr:`SwarmTorchRLEnv.episodes`.

TorchRL is imported with this module only (``pip install 'quadswarm-shield[torchrl]'``); ``import ca_env``
does not load it.
"""

from __future__ import annotations

import numbers
from collections import deque
from typing import Any, Callable, Sequence

import numpy as np

try:
    import torch
    from tensordict import TensorDict, TensorDictBase
    from torchrl.data import Bounded, Categorical, Composite, Unbounded
    from torchrl.envs import EnvBase
except ImportError as error:  # pragma: no cover - the torchrl extra is missing
    raise ImportError(
        "ca_env.torchrl needs TorchRL: pip install 'quadswarm-shield[torchrl]' (tested with torchrl 0.15)"
    ) from error

from ca_env.config import EnvConfig
from ca_env.core import SwarmCore
from ca_env.episode import EpisodeRunner, base_columns, checked_penalty, reset_shield_columns
from ca_env.parallel import ACTION_LIMIT

#: The group that holds every vehicle.
GROUP = "agents"
#: Finished episodes kept in :attr:`SwarmTorchRLEnv.episodes`.
EPISODES_KEPT = 1000
#: The per-agent info keys under ``("agents", "info")`` (cost is ``("agents", "cost")``), and their dtypes.
INFO_DTYPES = {"min_separation": torch.float32, "goal_distance": torch.float32, "reached": torch.bool,
               "acceleration": torch.float32}
SHIELD_INFO_DTYPES = {"shield_active": torch.bool, "shield_proposed": torch.float32,
                      "shield_applied": torch.float32, "shield_correction": torch.float32,
                      "shield_threats": torch.int64}
#: Info keys whose value is a ``(2,)`` vector per agent.
VECTOR_INFO_KEYS = frozenset({"acceleration", "shield_proposed", "shield_applied"})


def checked_batch_size(batch_size: Any) -> int:
    """``B`` from ``batch_size`` (an int or a one-element sequence / ``torch.Size``), or ``ValueError`` naming it."""
    value = batch_size
    if isinstance(value, (list, tuple, torch.Size)):
        if len(value) != 1:
            raise ValueError(f"batch_size must have exactly one dimension, [B] with B >= 1, got {list(value)!r}")
        value = value[0]
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"batch_size must be [B] with B an integer >= 1, got {batch_size!r}")
    return int(value)


def checked_seed(seed: Any, name: str = "seed") -> int | None:
    """``seed`` as an int (>= 0) or None, or ``ValueError`` naming ``name``."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ValueError(f"{name} must be an integer >= 0 or None, got {seed!r}")
    return int(seed)


class SwarmTorchRLEnv(EnvBase):
    """``B`` swarms of ``N`` vehicles as one batched TorchRL env with the agent group ``"agents"``.

    The layout of the tensordicts is in the module docstring.

    Args:
        config: the environment configuration, shared by every copy.
        batch_size: ``[B]``, the number of independent copies (an int ``B`` is taken too).
        shield: a shield callable (:mod:`ca_env.episode`), for example
            ``shield.Shield.for_config("robust", config)``, or None for none.
        intervention_penalty: reward penalty per m/s^2 of shield correction, finite >= 0.
        device: the device of the tensors (the simulation runs in numpy on the CPU).

    Attributes:
        config: the configuration.
        core: the :class:`ca_env.core.SwarmCore` of ``B`` copies.
        runner: the :class:`ca_env.episode.EpisodeRunner` that drives its episodes.
        episodes: ``deque`` of the metrics of the last :data:`EPISODES_KEPT` finished episodes
            (:func:`ca_env.episode.episode_metrics`, one dict per episode, in the order they ended).

    Raises:
        ValueError: ``config`` not an :class:`EnvConfig`, a bad ``batch_size``, a shield that is not callable,
            or a bad ``intervention_penalty``.
    """

    batch_locked = True

    def __init__(self, config: EnvConfig, batch_size: Sequence[int] | int = (1,), shield: Callable | None = None,
                 *, intervention_penalty: float = 0.0, device: Any = "cpu"):
        if not isinstance(config, EnvConfig):
            raise ValueError(f"config must be an EnvConfig, got {type(config).__name__}")
        b = checked_batch_size(batch_size)
        if shield is not None and not callable(shield):
            raise ValueError(f"shield must be a shield callable or None, got {shield!r}; "
                             "build one with shield.Shield.for_config(law, config)")
        penalty = checked_penalty(intervention_penalty)
        super().__init__(device=device, batch_size=torch.Size([b]))
        self.config = config
        self.n_agents = config.n_agents
        self.core = SwarmCore(config, batch_size=b)
        self.runner = EpisodeRunner(self.core, shield, penalty)
        self.episodes: deque[dict[str, Any]] = deque(maxlen=EPISODES_KEPT)
        self._pending_seeds: list[int | None] = [None] * b
        self._make_specs()

    # ------------------------------------------------------------------ specs

    @property
    def shield(self) -> Callable | None:
        """The shield callable that filters every step, or None (read-only: its info keys fix the specs)."""
        return self.runner.shield

    @property
    def info_keys(self) -> tuple[str, ...]:
        """The keys under ``("agents", "info")``: the base ones, then the shield's when a shield filters."""
        return tuple(INFO_DTYPES) + (tuple(SHIELD_INFO_DTYPES) if self.shield is not None else ())

    def _make_specs(self) -> None:
        b, n = self.batch_size[0], self.n_agents
        group = torch.Size([b, n])
        low, high = self.config.task_type.observation_bounds(self.config)
        d = len(low)
        dim = self.config.dim
        dtypes = {**INFO_DTYPES, **(SHIELD_INFO_DTYPES if self.shield is not None else {})}
        info = Composite(
            {key: Unbounded(shape=group + ((dim,) if key in VECTOR_INFO_KEYS else ()), dtype=dtype, device=self.device)
             for key, dtype in dtypes.items()},
            shape=group, device=self.device)
        self.full_observation_spec = Composite(
            {
                GROUP: Composite(
                    {
                        "observation": Bounded(
                            low=torch.as_tensor(low).expand(b, n, d), high=torch.as_tensor(high).expand(b, n, d),
                            shape=group + (d,), dtype=torch.float32, device=self.device),
                        "cost": Bounded(low=0.0, high=1.0, shape=group + (1,), dtype=torch.float32, device=self.device),
                        "info": info,
                    },
                    shape=group, device=self.device),
                "state": Unbounded(shape=(b, 3 * dim * n), dtype=torch.float32, device=self.device),
            },
            shape=(b,), device=self.device)
        self.full_action_spec = Composite(
            {GROUP: Composite({"action": Bounded(low=-1.0, high=1.0, shape=group + (dim,), dtype=torch.float32,
                                                 device=self.device)}, shape=group, device=self.device)},
            shape=(b,), device=self.device)
        self.full_reward_spec = Composite(
            {GROUP: Composite({"reward": Unbounded(shape=group + (1,), dtype=torch.float32, device=self.device)},
                              shape=group, device=self.device)},
            shape=(b,), device=self.device)
        flag = lambda shape: Categorical(n=2, shape=shape, dtype=torch.bool, device=self.device)  # noqa: E731
        self.full_done_spec = Composite(
            {
                "done": flag((b, 1)), "terminated": flag((b, 1)), "truncated": flag((b, 1)),
                GROUP: Composite({"done": flag(group + (1,)), "terminated": flag(group + (1,)),
                                  "truncated": flag(group + (1,))}, shape=group, device=self.device),
            },
            shape=(b,), device=self.device)

    # ------------------------------------------------------------------ TorchRL API

    def _set_seed(self, seed: int | None) -> None:
        """Seed the next reset of every copy: copy ``b`` from ``seed + b`` (None: keep each copy's generator)."""
        seed = checked_seed(seed)
        self._pending_seeds = [None if seed is None else seed + b for b in range(self.batch_size[0])]

    def _reset_mask(self, tensordict: TensorDictBase | None) -> np.ndarray | None:
        """``(B,)`` bool of the copies to reset from the ``"_reset"`` entries, or None for every copy."""
        if tensordict is None:
            return None
        b, n = self.batch_size[0], self.n_agents
        keys = tensordict.keys(True, True)
        if "_reset" in keys:
            mask = tensordict.get("_reset")
            if tuple(mask.shape) not in ((b, 1), (b,)):
                raise ValueError(f"_reset must have shape ({b}, 1), got {tuple(mask.shape)}")
            return mask.reshape(b).cpu().numpy().astype(bool)
        if (GROUP, "_reset") in keys:
            mask = tensordict.get((GROUP, "_reset"))
            if tuple(mask.shape) not in ((b, n, 1), (b, n)):
                raise ValueError(f"('agents', '_reset') must have shape ({b}, {n}, 1), got {tuple(mask.shape)}")
            mask = mask.reshape(b, n).cpu().numpy().astype(bool)
            if (mask.any(axis=1) != mask.all(axis=1)).any():
                copy = int(np.flatnonzero(mask.any(axis=1) != mask.all(axis=1))[0])
                raise ValueError(f"('agents', '_reset') resets some vehicles of copy {copy} but not all: an episode "
                                 "starts for every vehicle of a copy together")
            return mask.any(axis=1)
        return None

    def _reset(self, tensordict: TensorDictBase | None = None, seed: int | None = None, **kwargs) -> TensorDictBase:
        b = self.batch_size[0]
        if seed is not None:
            self._set_seed(seed)
        mask = self._reset_mask(tensordict)
        index = np.arange(b) if mask is None else np.flatnonzero(mask)
        if len(index):
            seeds = [self._pending_seeds[c] for c in index.tolist()]
            if mask is None:
                self.runner.reset(seeds=seeds)
            else:
                self.runner.reset(seeds=seeds, indices=index.tolist())
            for c in index.tolist():
                self._pending_seeds[c] = None
        core = self.core
        n = self.n_agents
        columns = base_columns(np.zeros((b, n)), core.min_separation, core.goal_distance, core.reached,
                               np.zeros((b, n, self.config.dim)))
        if self.shield is not None:
            columns.update({key: value.reshape(b, n, *value.shape[1:])
                            for key, value in reset_shield_columns(b * n, self.config.dim).items()})
        false = np.zeros(b, dtype=bool)
        return self._tensordict(core.observe(), None, columns, false, false)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        actions = self._checked_actions(tensordict.get((GROUP, "action")))
        step = self.runner.step(actions)
        if len(step.finished):
            episodes, _ = self.runner.finish(step.finished)
            self.episodes.extend(episodes)
        b, n = self.batch_size[0], self.n_agents
        columns = {key: value.reshape(b, n, *value.shape[1:]) for key, value in step.info_columns().items()}
        return self._tensordict(step.observations, step.rewards, columns, step.terminated, step.truncated)

    # ------------------------------------------------------------------ helpers

    def _checked_actions(self, action: Any) -> np.ndarray:
        """``(B, N, D)`` float64 actions from the ``("agents", "action")`` entry, or ``ValueError`` naming it."""
        b, n, dim = self.batch_size[0], self.n_agents, self.config.dim
        if action is None:
            raise ValueError("the tensordict has no ('agents', 'action') entry")
        if not isinstance(action, torch.Tensor) or not (action.is_floating_point() or action.dtype in
                                                         (torch.int32, torch.int64)):
            raise ValueError(f"('agents', 'action') must be a real tensor, got {getattr(action, 'dtype', type(action))}")
        if tuple(action.shape) != (b, n, dim):
            raise ValueError(f"('agents', 'action') has shape {tuple(action.shape)}, expected ({b}, {n}, {dim})")
        array = action.detach().cpu().numpy().astype(float)
        finite = np.isfinite(array).all(axis=-1)
        if not finite.all():
            c, i = (int(k[0]) for k in np.nonzero(~finite))
            raise ValueError(f"('agents', 'action') of copy {c}, agent quad_{i} contains NaN or inf: {array[c, i]}")
        if np.abs(array).max(initial=0.0) > ACTION_LIMIT:
            raise ValueError(f"('agents', 'action') beyond +-{ACTION_LIMIT:g} is refused (past 1 an action is "
                             "projected onto the unit disk anyway)")
        return array

    def _tensordict(self, observations: np.ndarray, rewards: np.ndarray | None, columns: dict[str, np.ndarray],
                    terminated: np.ndarray, truncated: np.ndarray) -> TensorDictBase:
        """The output tensordict of a reset (``rewards`` None) or a step, from numpy arrays."""
        b, n = self.batch_size[0], self.n_agents
        device = self.device
        tensor = lambda array, dtype: torch.as_tensor(np.asarray(array), device=device).to(dtype)  # noqa: E731
        terminated = tensor(terminated, torch.bool).reshape(b, 1)
        truncated = tensor(truncated, torch.bool).reshape(b, 1)
        done = terminated | truncated
        dtypes = {**INFO_DTYPES, **SHIELD_INFO_DTYPES}
        info = {key: tensor(columns[key], dtypes[key]) for key in self.info_keys}
        agents = {
            "observation": tensor(observations, torch.float32),
            "cost": tensor(columns["cost"], torch.float32).reshape(b, n, 1),
            "info": TensorDict(info, batch_size=(b, n), device=device),
            "done": done[:, None].expand(b, n, 1).clone(),
            "terminated": terminated[:, None].expand(b, n, 1).clone(),
            "truncated": truncated[:, None].expand(b, n, 1).clone(),
        }
        if rewards is not None:
            agents["reward"] = tensor(rewards, torch.float32).reshape(b, n, 1)
        return TensorDict(
            {GROUP: TensorDict(agents, batch_size=(b, n), device=device),
             "state": tensor(self.core.global_state(), torch.float32),
             "done": done, "terminated": terminated, "truncated": truncated},
            batch_size=(b,), device=device)

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(batch_size={list(self.batch_size)}, n_agents={self.n_agents}, "
                f"scenario={self.config.scenario!r}, shielded={self.shield is not None})")
