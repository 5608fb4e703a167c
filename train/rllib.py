"""``ca-train --backend rllib``: multi-agent PPO on Ray RLlib, one policy shared by every vehicle.

For users who outgrow one machine: RLlib's env runners (``--num-env-runners``) sample in
Ray worker processes, on this machine or on a cluster (``ray start --head`` on one node,
``ray start --address HEAD:6379`` on the others; ``RAY_ADDRESS=auto ca-train --backend
rllib ...`` on the head then uses it). The algorithm is RLlib's PPO on its current API
stack (RLModule, Learner, EnvRunner), every agent mapped to the module ``shared``.

The environment is :class:`SwarmMultiAgentEnv` (built by :func:`make_env`), an RLlib
``MultiAgentEnv`` over our :class:`ca_env.core.SwarmCore` with one swarm per env (RLlib
vectorises envs itself, ``num_envs_per_env_runner``). Every episode is driven by
:class:`ca_env.episode.EpisodeRunner`, as in :class:`ca_env.sb3.SwarmVecEnv`: the start check,
the shield, the intervention penalty (``reward -= LAMBDA * |applied - proposed|``) and the
episode metrics of :class:`ca_env.episode.EpisodeTally`. Each env cycles through the
``(scenario, N)`` entries of the training mix, one entry per episode. We use our own
``MultiAgentEnv`` rather than RLlib's ``ParallelPettingZooEnv`` over
:class:`shield.ShieldWrapper` because the wrapper has no intervention penalty and one env
config, not the mix; the per-agent infos are the same flat schema (docs/infos.md).

The run folder holds what an SB3 run's does, where RLlib has it: ``config.json`` (with
``"backend": "rllib"``), ``metrics.csv`` (the same columns, one row per RLlib training
iteration), ``tb/`` (TensorBoard), and instead of ``model.zip`` / ``checkpoint.zip`` the
RLlib checkpoint folder ``rllib_checkpoint/`` with ``checkpoint.json``, which
``--resume RUN`` continues. ``ca-eval --policy RUN`` evaluates the run's policy
(:class:`RLlibPolicy`: the shared RLModule loaded from the checkpoint, acting
deterministically, through the same rollouts as an SB3 model).

Differences from the SB3 path, which is the reference: RLlib's PPO is configured like SB3's
(no KL penalty, gradient norm clipped at 0.5, the same networks with tanh), but the initial
log standard deviation of its Gaussian (0) is not ``--log-std-init``, RLlib clips the value
loss (``vf_clip_param=10``) and its minibatches are drawn differently, so the two backends
do not learn identically.

Ray is an optional dependency (``pip install "quadswarm-shield[ray]"``), imported inside
the functions that need it.
"""

from __future__ import annotations

import csv
import itertools
import json
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.base import ArrayPolicy
from ca_env.episode import EpisodeRunner, info_rows, reset_shield_columns
from train import cli
from train.metrics_csv import METRIC_COLUMNS, truncate_metrics

#: The name under which :func:`make_env` is registered with Ray's env registry.
ENV_NAME = "quadswarm-shield"
#: The one RLModule every agent maps to.
POLICY = "shared"
#: Folder of the RLlib checkpoint in a run folder.
CHECKPOINT_DIR = "rllib_checkpoint"
RAY_EXTRA = 'pip install "quadswarm-shield[ray]"'

_ENV_CLASS = None
_INSTANCES = itertools.count()


def require_ray(purpose: str = "ca-train --backend rllib"):
    """Import and return ``ray`` (with RLlib), or raise ``ModuleNotFoundError`` naming the extra.

    Args:
        purpose: what needs Ray, for the message (e.g. ``"ca-eval of an RLlib run"``).
    """
    try:
        import ray
        import ray.rllib  # noqa: F401
    except ImportError as error:
        raise ModuleNotFoundError(
            f"{purpose} needs Ray RLlib, which is not installed ({error}); install the extra: "
            f"{RAY_EXTRA}"
        ) from None
    return ray


def env_class():
    """The :class:`SwarmMultiAgentEnv` class (built on first use, since it subclasses RLlib's ``MultiAgentEnv``)."""
    global _ENV_CLASS
    if _ENV_CLASS is not None:
        return _ENV_CLASS
    require_ray()
    from ray.rllib.env.multi_agent_env import MultiAgentEnv

    from ca_env.core import SwarmCore
    from ca_env.parallel import action_space_for, observation_space_for
    from shield import Shield

    class SwarmMultiAgentEnv(MultiAgentEnv):
        """One swarm as an RLlib ``MultiAgentEnv``; agents ``quad_0 ... quad_{N-1}`` of the episode's mix entry.

        Args:
            env_config: :func:`env_settings` of the run, with ``"offset": int`` (an ``EnvContext``
                adds ``worker_index``).
            instance: the env's number among those made in this process (:func:`make_env`).
                The env's first episode uses mix entry ``(offset + 7 * worker_index +
                instance) % len(mix)``, then it moves to the next entry at every reset.

        Observations are the per-agent float32 vectors of :class:`ca_env.SwarmEnv`; actions
        ``Box(-1, 1, (D,))`` (D = ``EnvConfig.dim``), clipped to that box (RLlib's Gaussian samples are not). Each
        agent's info, at reset and at every step, is that of :class:`ca_env.SwarmEnv` in the one
        flat schema (docs/infos.md, :func:`ca_env.episode.info_rows`): ``cost``,
        ``min_separation``, ``goal_distance``, ``reached``, ``acceleration`` and, with a
        shield, ``shield_active``, ``shield_proposed``, ``shield_applied``,
        ``shield_correction``, ``shield_threats``; on the last step ``quad_0``'s info also
        holds ``episode_stats`` (:data:`ca_env.sb3.EPISODE_STATS_KEYS`, for :func:`log_episode`).
        """

        def __init__(self, env_config: dict | None = None, instance: int = 0):
            super().__init__()
            worker = int(getattr(env_config, "worker_index", 0))
            env_config = dict(env_config or {})
            self.configs = list(env_config["configs"])
            law = env_config["shield"]
            self.shields = [None if law == "none" else Shield.for_config(law, config, **env_config["shield_options"])
                            for config in self.configs]
            self.penalty = float(env_config["intervention_penalty"])
            self.cores = [SwarmCore(config, batch_size=1) for config in self.configs]
            # One episode driver per mix entry (ca_env.episode): start check, shield, penalty, tally.
            self.runners = [EpisodeRunner(core, shield, self.penalty) for core, shield in zip(self.cores, self.shields)]
            self._entry = (int(env_config.get("offset", 0)) + 7 * worker + instance - 1) % len(self.configs)
            self._rng = np.random.default_rng([int(env_config["seed"]), worker, instance])
            n_max = max(config.n_agents for config in self.configs)
            self.possible_agents = [f"quad_{i}" for i in range(n_max)]
            self.agents = []
            self.observation_spaces = {a: observation_space_for(self.configs[0]) for a in self.possible_agents}
            self.action_spaces = {a: action_space_for(self.configs[0]) for a in self.possible_agents}
            self.observation_space = self.observation_spaces["quad_0"]
            self.action_space = self.action_spaces["quad_0"]

        def reset(self, *, seed: int | None = None, options: dict | None = None):
            if seed is not None:
                self._rng = np.random.default_rng(seed)
            self._entry = (self._entry + 1) % len(self.configs)
            self.core, self.shield = self.cores[self._entry], self.shields[self._entry]
            self.runner = self.runners[self._entry]
            observations = self.runner.reset(seeds=[int(self._rng.integers(2**31))])[0]
            certified = self.runner.certified[0]
            self.certified = None if certified is None else bool(certified)
            self.tally = self.runner.tally
            n = self.core.config.n_agents
            self.agents = self.possible_agents[:n]
            columns = self.runner.reset_columns(0)
            if self.shield is not None:
                columns.update(reset_shield_columns(n, self.core.config.dim))
            return ({a: observations[i] for i, a in enumerate(self.agents)},
                    dict(zip(self.agents, info_rows(columns))))

        def step(self, action_dict: dict):
            n = len(self.agents)
            actions = np.zeros((1, n, self.core.config.dim))
            for i, agent in enumerate(self.agents):
                actions[0, i] = action_dict[agent]
            np.clip(actions, -1.0, 1.0, out=actions)
            step = self.runner.step(actions)  # the penalty is applied there, once
            output = step.transition.output
            terminated, truncated = bool(output.terminated[0]), bool(output.truncated[0])
            observations = output.observations[0]
            infos = dict(zip(self.agents, info_rows(step.info_columns(0))))
            if terminated or truncated:
                from ca_env.sb3 import EPISODE_STATS_KEYS

                episode = self.runner.finish([0])[0][0]
                stats = {key: episode[key] for key in EPISODE_STATS_KEYS}
                stats["certified_start"] = self.certified
                infos["quad_0"]["episode_stats"] = stats
            reward_list = step.rewards[0].tolist()
            return (
                {a: observations[i] for i, a in enumerate(self.agents)},
                {a: reward_list[i] for i, a in enumerate(self.agents)},
                {**{a: terminated for a in self.agents}, "__all__": terminated},
                {**{a: truncated for a in self.agents}, "__all__": truncated},
                infos,
            )

    _ENV_CLASS = SwarmMultiAgentEnv
    return _ENV_CLASS


def env_settings(args) -> dict[str, Any]:
    """What each :class:`SwarmMultiAgentEnv` needs of a :class:`train.train.TrainArgs`, as its ``env_config``:
    the mix's :class:`ca_env.EnvConfig` list, the shield law and its options, the intervention penalty and the
    seed (computed here, in the driver, so that the env runners need not rebuild the arguments)."""
    return {"configs": args.env_configs(), "shield": args.shield, "shield_options": dict(args.shield_options),
            "intervention_penalty": float(args.intervention_penalty), "seed": int(args.seed)}


def make_env(env_config: dict | None = None):
    """Env creator registered with Ray (a module-level function, so that workers import it by name).

    RLlib hands every env of an env runner the same ``EnvContext`` (``vector_index`` 0), so
    each env made in a process is numbered here, in creation order, to spread the envs over
    the mix.
    """
    env = env_class()(env_config, instance=next(_INSTANCES))
    return env


def module_path(path: str | Path) -> Path | None:
    """The shared RLModule's folder in an RLlib run folder (or in its ``rllib_checkpoint/``), or None if there is none."""
    path = Path(path)
    for checkpoint in (path / CHECKPOINT_DIR, path):
        module = checkpoint / "learner_group" / "learner" / "rl_module" / POLICY
        if (module / "module_state.pkl").is_file():
            return module
    return None


class RLlibPolicy(ArrayPolicy):
    """The shared policy of an RLlib run (``ca-train --backend rllib``), acting deterministically.

    The RLModule is loaded from the run's checkpoint (no Ray cluster needed); an action is
    the mean of its Gaussian, clipped to the action box as :class:`SwarmMultiAgentEnv`
    clips what it samples.

    Args:
        path: the run folder, or its ``rllib_checkpoint/``.
        observation_size: the env's observation length, checked against the module's.

    Raises:
        FileNotFoundError: no RLlib checkpoint at ``path``.
        ValueError: the module was trained on observations of another length.
        ModuleNotFoundError: Ray is not installed (naming the extra).
    """

    def __init__(self, path: str | Path, observation_size: int | None = None):
        module = module_path(path)
        if module is None:
            raise FileNotFoundError(f"no RLlib checkpoint in {path} (expected {CHECKPOINT_DIR}/ of a ca-train "
                                    f"--backend rllib run)")
        require_ray()
        import torch
        from ray.rllib.core.columns import Columns
        from ray.rllib.core.rl_module.rl_module import RLModule

        self.torch, self.columns = torch, Columns
        self.module = RLModule.from_checkpoint(str(module.resolve()))
        self.distribution = self.module.get_inference_action_dist_cls()
        size = self.module.observation_space.shape[0]
        if observation_size is not None and size != observation_size:
            raise ValueError(f"the RLlib policy in {path} takes observations of length {size}, the env gives "
                             f"{observation_size} (set --neighbors-observed as in its training)")

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        flat = np.ascontiguousarray(observations.reshape(-1, observations.shape[-1]), dtype=np.float32)
        with self.torch.no_grad():
            out = self.module.forward_inference({self.columns.OBS: self.torch.from_numpy(flat)})
            actions = self.distribution.from_logits(out[self.columns.ACTION_DIST_INPUTS]).to_deterministic().sample()
        return np.clip(actions.numpy().astype(float), -1.0, 1.0).reshape(observations.shape[:-1] + (-1,))


def shared_policy(agent_id, episode=None, **kwargs) -> str:
    """RLlib's ``policy_mapping_fn``: every vehicle uses the one module :data:`POLICY`."""
    return POLICY


#: Episode statistics logged per training iteration (means over the episodes that ended in it).
_LOGGED = ("goals_reached", "violations_per_1000_agent_steps", "min_separation", "intervention_rate",
           "mean_correction", "mean_return", "violated")


def on_episode_end(*, episode, metrics_logger=None, **kwargs) -> None:
    """RLlib callback: the ended episode's :class:`EpisodeTally` metrics (from ``quad_0``'s last info) to the logger."""
    if metrics_logger is None:
        return
    infos = episode.get_infos(-1)
    stats = (infos.get("quad_0") or {}).get("episode_stats") if isinstance(infos, dict) else None
    if stats is None:
        return
    values = {**{key: stats[key] for key in _LOGGED if key in stats}, "violated": float(stats["violations"] > 0)}
    for key, value in values.items():
        metrics_logger.log_value(("quadswarm", key), float(value), reduce="mean", clear_on_reduce=True)


def algorithm_config(args) -> Any:
    """The RLlib ``PPOConfig`` of a :class:`train.train.TrainArgs` (``args.backend == "rllib"``)."""
    require_ray()
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.tune.registry import register_env

    register_env(ENV_NAME, make_env)
    copies = len(args.mix()) * args.n_envs  # swarm copies, as on the SB3 path
    envs_per_runner = max(1, copies // max(1, args.num_env_runners))
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config={**env_settings(args), "offset": 0}, disable_env_checking=True)
        .multi_agent(policies={POLICY}, policy_mapping_fn=shared_policy)
        .env_runners(num_env_runners=args.num_env_runners, num_envs_per_env_runner=envs_per_runner,
                     rollout_fragment_length="auto")
        .training(
            lr=args.learning_rate, gamma=args.gamma, lambda_=args.gae_lambda, clip_param=args.clip_range,
            entropy_coeff=args.ent_coef, num_epochs=args.n_epochs, minibatch_size=args.batch_size,
            # RLlib counts the train batch in env steps: n_steps per copy, as the SB3 path has n_steps per row.
            train_batch_size_per_learner=args.n_steps * copies, use_kl_loss=False, grad_clip=0.5,
            grad_clip_by="global_norm",
        )
        .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=args.layers(), fcnet_activation="tanh",
                                                   vf_share_layers=False))
        .callbacks(on_episode_end=on_episode_end)
        .debugging(seed=args.seed, log_level="ERROR")
    )


def _agent_steps(result: dict) -> int:
    """Agent-steps sampled in the iteration of an ``algo.train()`` result (summed over agents)."""
    value = result.get("env_runners", {}).get("num_agent_steps_sampled", 0)
    return int(sum(value.values())) if isinstance(value, dict) else int(value)


def _metric_row(result: dict, timesteps: int, elapsed: float, steps0: int) -> dict[str, Any]:
    logged = result.get("env_runners", {}).get("quadswarm", {})
    row: dict[str, Any] = {key: float("nan") for key in METRIC_COLUMNS}
    row.update(timesteps=timesteps, wall_time_s=round(elapsed, 3),
               agent_steps_per_s=(timesteps - steps0) / max(elapsed, 1e-9),
               episodes=int(result.get("env_runners", {}).get("num_episodes", 0)))
    get = lambda key: float(logged[key]) if key in logged else float("nan")  # noqa: E731
    row["ep_return_mean"] = get("mean_return")
    row["episodes_with_violation"] = get("violated")
    for key in ("goals_reached", "violations_per_1000_agent_steps", "min_separation", "intervention_rate",
                "mean_correction"):
        row[key] = get(key)
    return row


def save_checkpoint(algo, run_dir: Path, timesteps: int, target: int) -> None:
    """``rllib_checkpoint/`` (written beside it, then swapped in) and ``checkpoint.json``."""
    final = run_dir / CHECKPOINT_DIR
    partial = run_dir / (CHECKPOINT_DIR + ".partial")
    old = run_dir / (CHECKPOINT_DIR + ".old")
    for path in (partial, old):
        if path.exists():
            shutil.rmtree(path)
    algo.save_to_path(str(partial.resolve()))
    if final.exists():
        final.rename(old)
    partial.rename(final)
    if old.exists():
        shutil.rmtree(old)
    cli.atomic_write_text(run_dir / "checkpoint.json", json.dumps({"timesteps": int(timesteps), "target": target,
                                                                   "backend": "rllib"}))


def saved_timesteps(run_dir: Path) -> int:
    """Agent-steps trained by the RLlib checkpoint in ``run_dir`` (``checkpoint.json``)."""
    try:
        return int(json.loads((run_dir / "checkpoint.json").read_text())["timesteps"])
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise FileNotFoundError(f"no RLlib checkpoint to resume in {run_dir} ({error})") from None


def train_rllib(args) -> dict[str, Any]:
    """Train (or resume) an RLlib run; returns what :func:`train.train.train` returns.

    Starts a local Ray instance unless one is running (``RAY_ADDRESS`` picks a cluster).

    Raises:
        ModuleNotFoundError: Ray RLlib is not installed (the message names the extra).
        FileNotFoundError: ``--resume`` names a folder without an RLlib checkpoint.
    """
    ray = require_ray()
    from ray.rllib.algorithms.algorithm import Algorithm
    from torch.utils.tensorboard import SummaryWriter

    run_dir = Path(args.run_dir)
    started_ray = False
    if not ray.is_initialized():
        ray.init(include_dashboard=False, log_to_driver=False, configure_logging=False)
        started_ray = True
    guard = cli.SignalGuard("ca-train")
    algo = None
    try:
        with guard:
            if args.resume is not None:
                trained = saved_timesteps(run_dir)
                truncate_metrics(run_dir / "metrics.csv", trained)
                algorithm_config(args)  # registers the env in this process
                algo = Algorithm.from_checkpoint(str((run_dir / CHECKPOINT_DIR).resolve()))
            else:
                trained = 0
                algo = algorithm_config(args).build_algo()
            path = run_dir / "metrics.csv"
            new = not path.exists() or path.stat().st_size == 0
            writer = SummaryWriter(str(run_dir / "tb" / "rllib"))
            signum = None
            timesteps, steps0, start = trained, trained, time.perf_counter()
            with path.open("a", newline="") as handle:
                table = csv.DictWriter(handle, fieldnames=METRIC_COLUMNS)
                if new:
                    table.writeheader()
                try:
                    while timesteps < args.timesteps:
                        result = algo.train()
                        previous, timesteps = timesteps, timesteps + _agent_steps(result)
                        row = _metric_row(result, timesteps, time.perf_counter() - start, steps0)
                        table.writerow(row)
                        handle.flush()
                        for key, value in row.items():
                            if key != "timesteps":
                                writer.add_scalar(f"safety/{key}" if key not in ("wall_time_s", "agent_steps_per_s")
                                                  else f"time/{key}", value, timesteps)
                        if args.progress:
                            print(f"ca-train (rllib): {timesteps} agent-steps, goals {row['goals_reached']:.2f}, "
                                  f"return {row['ep_return_mean']:.2f}", flush=True)
                        if args.checkpoint_every and timesteps // args.checkpoint_every > previous // args.checkpoint_every:
                            with guard.deferring():
                                save_checkpoint(algo, run_dir, timesteps, args.timesteps)
                except KeyboardInterrupt as error:
                    guard.stop()
                    signum = cli.interrupt_signum(error)
            guard.stop()
            writer.close()
            rate = (timesteps - steps0) / max(time.perf_counter() - start, 1e-9)
            save_checkpoint(algo, run_dir, timesteps, args.timesteps)
    finally:
        if algo is not None:
            algo.stop()
        if started_ray:
            ray.shutdown()
    return {"run_dir": str(run_dir), "timesteps": int(timesteps), "interrupted": signum is not None,
            "signal": None if signum is None else cli.signal_name(signum), "agent_steps_per_s": rate}

