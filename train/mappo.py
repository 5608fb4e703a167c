"""MAPPO on the native TorchRL env: ``ca-train --backend torchrl --algo mappo``.

Reads top to bottom, like cleanrl. The pieces:

* **Env**: one :class:`ca_env.torchrl.SwarmTorchRLEnv` of ``--n-envs`` copies per ``(scenario, N)`` entry of the
  training mix, shielded or not, the shield inside the env's one episode path.
* **Actor**, decentralised and shared: one MLP maps each vehicle's own observation ``(..., N, D)`` to the mean of
  a Gaussian over its normalised acceleration ``(..., N, 2)``, with a learned, state-independent log standard
  deviation (as SB3's ``MlpPolicy``). Every vehicle runs the same weights on its own observation.
* **Critic**, centralised and independent of N (:class:`DeepSetsCritic`): vehicle i's value reads its own
  observation and a permutation-invariant summary of every vehicle's observation (the mean over the swarm of an
  MLP embedding, DeepSets), so it sees the whole swarm (the others' goals and neighbours included) and a critic
  trained at N = 8 evaluates at N = 64.
* **Loss**: TorchRL's ``ClipPPOLoss`` with its GAE value estimator on the group's own reward and done keys;
  the project's own modules for the networks (TorchRL's ``MultiAgentMLP`` with ``centralised=True`` concatenates
  the agents, which fixes N).

A run folder holds ``model.pt`` (actor and critic weights and their shapes; :func:`load_policy` makes an
:class:`agents.ArrayPolicy` of it for :func:`train.rollout.rollout`), ``config.json`` and ``metrics.csv`` (one row
per iteration, the columns of :data:`train.metrics_csv.METRIC_COLUMNS` from the episodes that ended in it, plus
``step_return_mean``, ``cost_rate`` and ``step_intervention_rate`` per agent-step of the rollout). Ctrl-C or
SIGTERM saves ``model.pt`` as it stands and returns ``interrupted=True``; there is no resume yet.
"""

from __future__ import annotations

import csv
import io
import math
import pickle
import time
import warnings
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from torch import nn

from agents.base import ArrayPolicy
from train import cli
from train.metrics_csv import METRIC_COLUMNS

#: Extra columns of ``metrics.csv``: per agent-step of each iteration's rollout, whether episodes ended or not.
STEP_COLUMNS = ("step_return_mean", "cost_rate", "step_intervention_rate")
#: The episode metrics averaged into each row (the names of :func:`ca_env.episode.episode_metrics`).
EPISODE_COLUMNS = {"ep_return_mean": "mean_return", "goals_reached": "goals_reached",
                   "violations_per_1000_agent_steps": "violations_per_1000_agent_steps",
                   "min_separation": "min_separation", "intervention_rate": "intervention_rate",
                   "mean_correction": "mean_correction"}
GROUP = "agents"


# --- 1. the networks ---------------------------------------------------------------------------------------------

def mlp(inputs: int, layers: Sequence[int], outputs: int) -> nn.Sequential:
    """A tanh MLP ``inputs -> layers... -> outputs`` on the last dimension (SB3's default activation)."""
    modules, width = [], inputs
    for size in layers:
        modules += [nn.Linear(width, size), nn.Tanh()]
        width = size
    modules.append(nn.Linear(width, outputs))
    return nn.Sequential(*modules)


class GaussianActor(nn.Module):
    """The shared, decentralised actor: ``(..., N, D)`` observations -> ``loc``, ``scale`` ``(..., N, 2)``.

    Args:
        obs_dim: ``D``. layers: hidden sizes. log_std_init: initial log standard deviation.
    """

    def __init__(self, obs_dim: int, layers: Sequence[int], log_std_init: float):
        super().__init__()
        self.net = mlp(obs_dim, layers, 2)
        self.log_std = nn.Parameter(torch.full((2,), float(log_std_init)))

    def forward(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc = self.net(observation)
        return loc, self.log_std.exp().expand_as(loc)


class DeepSetsCritic(nn.Module):
    """The centralised critic: ``(..., N, D)`` observations -> ``(..., N, 1)`` values, for any N.

    ``value_i = rho([o_i, mean_j phi(o_j)])``: vehicle i's own observation and the swarm's mean embedding, which
    does not depend on the order of the vehicles or their number.

    Args:
        obs_dim: ``D``. layers: hidden sizes of ``rho``; ``phi`` embeds into ``layers[0]``.
    """

    def __init__(self, obs_dim: int, layers: Sequence[int]):
        super().__init__()
        width = layers[0]
        self.phi = nn.Sequential(mlp(obs_dim, layers[:1], width), nn.Tanh())
        self.rho = mlp(obs_dim + width, layers, 1)

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        pooled = self.phi(observation).mean(dim=-2, keepdim=True).expand(*observation.shape[:-1], -1)
        return self.rho(torch.cat([observation, pooled], dim=-1))


def make_modules(actor_net: GaussianActor, critic_net: DeepSetsCritic):
    """The TorchRL actor (``ProbabilisticActor``, an independent Gaussian per vehicle) and critic (``ValueOperator``)
    around the two networks, reading and writing the ``"agents"`` group."""
    from tensordict.nn import InteractionType, TensorDictModule
    from torchrl.modules import IndependentNormal, ProbabilisticActor, ValueOperator

    actor = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=[(GROUP, "observation")], out_keys=[(GROUP, "loc"), (GROUP, "scale")]),
        in_keys=[(GROUP, "loc"), (GROUP, "scale")], out_keys=[(GROUP, "action")],
        distribution_class=IndependentNormal, return_log_prob=True, log_prob_key=(GROUP, "action_log_prob"),
        default_interaction_type=InteractionType.RANDOM)  # it samples (tensordict's default would be the mean)
    critic = ValueOperator(critic_net, in_keys=[(GROUP, "observation")],
                           out_keys=[(GROUP, "state_value")])
    return actor, critic


# --- 2. the envs of the training mix ------------------------------------------------------------------------------

def make_envs(args) -> list:
    """One :class:`ca_env.torchrl.SwarmTorchRLEnv` of ``args.n_envs`` copies per mix entry, seeded per entry."""
    from ca_env.torchrl import SwarmTorchRLEnv
    from shield import Shield

    envs = []
    for k, config in enumerate(args.env_configs()):
        shield = None if args.shield == "none" else Shield.for_config(args.shield, config, **args.shield_options)
        env = SwarmTorchRLEnv(config, batch_size=[args.n_envs], shield=shield,
                              intervention_penalty=args.intervention_penalty)
        env.set_seed(args.seed * 100_000 + 1000 * k)
        envs.append(env)
    return envs


# --- 3. the policy for evaluation ---------------------------------------------------------------------------------

class MappoPolicy(ArrayPolicy):
    """The trained actor's mean action, for :func:`train.rollout.rollout` (``act_array`` on ``(B, N, D)``)."""

    def __init__(self, actor: GaussianActor):
        self.actor = actor

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            loc, _ = self.actor(torch.as_tensor(np.asarray(observations, dtype=np.float32)))
        return loc.numpy().astype(float)


def save_model(path: Path, actor: GaussianActor, critic: DeepSetsCritic, obs_dim: int, layers: Sequence[int],
               timesteps: int) -> None:
    """``model.pt``: both networks' weights and the shapes that rebuild them (written atomically)."""
    with cli.atomic_open(path) as handle:
        torch.save({"algo": "mappo", "obs_dim": obs_dim, "layers": list(layers), "timesteps": int(timesteps),
                    "actor": actor.state_dict(), "critic": critic.state_dict()}, handle)


def read_model(path: str | Path) -> dict[str, Any]:
    """The contents of a run's ``model.pt`` (:func:`save_model`), or ``ValueError`` naming ``path``."""
    try:
        saved = torch.load(Path(path), map_location="cpu", weights_only=True)
        if not isinstance(saved, dict) or saved.get("algo") != "mappo":
            raise TypeError("no 'algo': 'mappo' entry")
        return saved
    except (OSError, EOFError, KeyError, TypeError, RuntimeError, ValueError, pickle.UnpicklingError) as error:
        raise ValueError(f"path: {path} is not a MAPPO model.pt ({error})") from None


def load_policy(path: str | Path) -> MappoPolicy:
    """The :class:`MappoPolicy` of a run's ``model.pt`` (``ValueError`` naming ``path`` for anything else)."""
    saved = read_model(path)
    actor = GaussianActor(saved["obs_dim"], saved["layers"], 0.0)
    actor.load_state_dict(saved["actor"])
    return MappoPolicy(actor.eval())


def load_critic(path: str | Path) -> DeepSetsCritic:
    """The :class:`DeepSetsCritic` of a run's ``model.pt`` (``ValueError`` as :func:`load_policy`)."""
    saved = read_model(path)
    critic = DeepSetsCritic(saved["obs_dim"], saved["layers"])
    critic.load_state_dict(saved["critic"])
    return critic.eval()


# --- 4. the training loop -----------------------------------------------------------------------------------------

def metric_row(batches: list, episodes: list[dict[str, Any]], timesteps: int, elapsed: float, rate: float) -> dict:
    """One ``metrics.csv`` row: the episodes that ended in this iteration, and the rollout's per-step signals."""
    row: dict[str, Any] = {"timesteps": timesteps, "wall_time_s": round(elapsed, 3), "agent_steps_per_s": round(rate, 1),
                           "episodes": len(episodes)}
    for column, key in EPISODE_COLUMNS.items():
        values = [episode[key] for episode in episodes if episode.get(key) is not None]
        row[column] = float(np.mean(values)) if values else math.nan
    row["episodes_with_violation"] = (float(np.mean([episode["violations"] > 0 for episode in episodes]))
                                      if episodes else math.nan)
    steps = sum(batch["next", GROUP, "reward"].numel() for batch in batches)
    row["step_return_mean"] = sum(float(batch["next", GROUP, "reward"].sum()) for batch in batches) / steps
    row["cost_rate"] = sum(float(batch["next", GROUP, "cost"].sum()) for batch in batches) / steps
    active = [batch["next", GROUP, "info", "shield_active"] for batch in batches
              if ("next", GROUP, "info", "shield_active") in batch.keys(True)]
    row["step_intervention_rate"] = sum(float(a.float().sum()) for a in active) / steps if active else 0.0
    return row


def write_metrics(path: Path, rows: list[dict[str, Any]]) -> None:
    """The whole ``metrics.csv``, rewritten atomically after each iteration (a few hundred rows at most)."""
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=METRIC_COLUMNS + STEP_COLUMNS)
    writer.writeheader()
    writer.writerows(rows)
    cli.atomic_write_text(path, text.getvalue())


def train_mappo(args) -> dict[str, Any]:
    """Train MAPPO as ``args`` (:class:`train.train.TrainArgs`) say; returns what :func:`train.train.train` returns.

    ``args.timesteps`` counts agent-steps; each iteration collects ``args.n_steps`` steps of every copy of every
    mix entry, then runs ``args.n_epochs`` epochs of minibatches of about ``args.batch_size`` agent-steps (each
    minibatch from one mix entry: the critic pools over one swarm).
    """
    from torchrl.objectives import ClipPPOLoss, ValueEstimators

    torch.manual_seed(args.seed)
    torch.set_num_threads(args.torch_threads)
    run_dir = Path(args.run_dir)
    envs = make_envs(args)
    obs_dim, layers = envs[0].config.observation_size, args.layers()
    actor_net, critic_net = GaussianActor(obs_dim, layers, args.log_std_init), DeepSetsCritic(obs_dim, layers)
    actor, critic = make_modules(actor_net, critic_net)
    loss = ClipPPOLoss(actor_network=actor, critic_network=critic, clip_epsilon=args.clip_range,
                       entropy_coeff=args.ent_coef, critic_coeff=0.5, loss_critic_type="l2",
                       normalize_advantage=True)
    loss.set_keys(reward=(GROUP, "reward"), action=(GROUP, "action"), sample_log_prob=(GROUP, "action_log_prob"),
                  value=(GROUP, "state_value"), done=(GROUP, "done"), terminated=(GROUP, "terminated"))
    loss.make_value_estimator(ValueEstimators.GAE, gamma=args.gamma, lmbda=args.gae_lambda)
    optimizer = torch.optim.Adam(loss.parameters(), lr=args.learning_rate, eps=1e-5)
    generator = torch.Generator().manual_seed(args.seed)

    states = [env.reset() for env in envs]
    rows: list[dict[str, Any]] = []
    timesteps, start, signum = 0, time.perf_counter(), None
    guard = cli.SignalGuard("ca-train")
    with guard:
        try:
            while timesteps < args.timesteps:
                # Collect: n_steps of every copy of every mix entry, the actor sampling.
                batches, episodes = [], []
                with torch.no_grad():
                    for k, env in enumerate(envs):
                        env.episodes.clear()  # this iteration's episodes only
                        steps = []
                        for _ in range(args.n_steps):
                            states[k] = actor(states[k])
                            step, states[k] = env.step_and_maybe_reset(states[k])
                            steps.append(step)
                        batch = torch.stack(steps, dim=1)  # (B, T, N, ...)
                        loss.value_estimator(batch, params=loss.critic_network_params,
                                             target_params=loss.target_critic_network_params)
                        batches.append(batch)
                        episodes += list(env.episodes)
                        timesteps += batch.numel() * env.n_agents
                # Learn: n_epochs over minibatches of (copy, step) samples of one swarm each.
                for _ in range(args.n_epochs):
                    for batch in batches:
                        flat = batch.reshape(-1)
                        n_agents = flat[GROUP].batch_size[-1]
                        count = max(1, round(flat.numel() * n_agents / args.batch_size))
                        for index in torch.randperm(flat.numel(), generator=generator).chunk(count):
                            with warnings.catch_warnings():
                                # Normalising over samples and agents together is meant (one shared actor, as SB3
                                # normalises over every row); TorchRL warns about it at every call.
                                warnings.filterwarnings("ignore", message="You requested advantage normalization")
                                terms = loss(flat[index])
                            total = terms["loss_objective"] + terms["loss_critic"] + terms.get(
                                "loss_entropy", torch.zeros(()))
                            optimizer.zero_grad()
                            total.backward()
                            nn.utils.clip_grad_norm_(loss.parameters(), 0.5)
                            optimizer.step()
                elapsed = time.perf_counter() - start
                rows.append(metric_row(batches, episodes, timesteps, elapsed, timesteps / max(elapsed, 1e-9)))
                write_metrics(run_dir / "metrics.csv", rows)
                if args.progress:
                    row = rows[-1]
                    print(f"ca-train (mappo): {timesteps} agent-steps, step return {row['step_return_mean']:.3f}, "
                          f"goals {row['goals_reached']:.2f} over {row['episodes']} episodes", flush=True)
        except KeyboardInterrupt as error:
            guard.stop()
            signum = cli.interrupt_signum(error)
        guard.stop()
        save_model(run_dir / "model.pt", actor_net, critic_net, obs_dim, layers, timesteps)
    for env in envs:
        env.close()
    elapsed = time.perf_counter() - start
    return {"run_dir": str(run_dir), "timesteps": int(timesteps), "interrupted": signum is not None,
            "signal": None if signum is None else cli.signal_name(signum),
            "agent_steps_per_s": timesteps / max(elapsed, 1e-9)}

