"""MAPPO and MAPPO-L on the native TorchRL env: ``ca-train --backend torchrl --algo {mappo, mappo-lagrangian}``.

Reads top to bottom, like cleanrl. The pieces:

* **Env**: one :class:`ca_env.torchrl.SwarmTorchRLEnv` of ``--n-envs`` copies per ``(scenario, N)`` entry of the
  training mix, shielded or not, the shield inside the env's one episode path. Each copy's first episode is cut
  (truncated, bootstrapped) at a random length (:func:`first_episode_lengths`), so that the copies' episodes do not
  run in step: without it every rollout held one phase of every episode and the data cycled over the episode.
* **Actor**, decentralised and shared: one MLP maps each vehicle's own observation ``(..., N, D)`` to the mean of
  a Gaussian over its normalised acceleration ``(..., N, dim)`` (``EnvConfig.dim``: 2, or 3 with ``--dim 3``), with
  a learned, state-independent log standard deviation (as SB3's ``MlpPolicy``). Every vehicle runs the same weights
  on its own observation. Both networks start as SB3's (orthogonal, :func:`agents.mappo_policy.mlp`'s
  ``output_gain``): with PyTorch's default init MAPPO learned several times slower than SB3 PPO (docs/torchrl.md).
* **Critic**, centralised and independent of N (:class:`DeepSetsCritic`): vehicle i's value reads its own
  observation and a permutation-invariant summary of every vehicle's observation (the mean over the swarm of an
  MLP embedding, DeepSets), so it sees the whole swarm (the others' goals and neighbours included) and a critic
  trained at N = 8 evaluates at N = 64.
* **Loss**: TorchRL's ``ClipPPOLoss`` with its GAE value estimator on the group's own reward and done keys;
  the project's own modules for the networks (TorchRL's ``MultiAgentMLP`` with ``centralised=True`` concatenates
  the agents, which fixes N).
* **MAPPO-L** (``--algo mappo-lagrangian``; Gu et al. 2021, SafePO's form): a centralised **cost critic** of the
  same DeepSets form learns the discounted cost (the env's per-vehicle ``("agents", "cost")``), TorchRL's GAE on
  it gives ``A_c``, and the actor's PPO loss uses ``(A_r - lambda A_c) / (1 + lambda)``
  (:func:`train.lagrangian.combine_advantages`, both standardised over the iteration's rollout; TorchRL's
  per-minibatch normalisation off). Lambda is :class:`train.lagrangian.PIDLagrangian`, updated once per
  iteration on :func:`train.lagrangian.episode_cost_estimate` of the rollout, exactly as ``ppo-lagrangian``.

A run folder holds ``model.pt`` (the networks' weights and shapes, the optimiser, the multiplier and the agent-steps
trained; :func:`load_policy` makes an :class:`agents.ArrayPolicy` of it for :func:`train.rollout.rollout` and
``ca-eval``), ``config.json`` and ``metrics.csv`` (one row per iteration, the columns of
:data:`train.metrics_csv.METRIC_COLUMNS` from the episodes that ended in it, plus ``step_return_mean``,
``cost_rate`` and ``step_intervention_rate`` per agent-step of the rollout, and for MAPPO-L
:data:`LAGRANGIAN_COLUMNS`). Ctrl-C or SIGTERM saves ``model.pt`` as it stands and returns ``interrupted=True``;
``ca-train --resume RUN`` goes on from it (fresh episodes, as an SB3 run resumes).
"""

from __future__ import annotations

import csv
import io
import math
import time
import warnings
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from torch import nn

from agents.mappo_policy import HIDDEN_GAIN, GaussianActor, MappoPolicy, load_policy, mlp, read_model
from train import cli
from train.metrics_csv import METRIC_COLUMNS

#: Extra columns of ``metrics.csv``: per agent-step of each iteration's rollout, whether episodes ended or not.
STEP_COLUMNS = ("step_return_mean", "cost_rate", "step_intervention_rate")
#: The episode metrics averaged into each row (the names of :func:`ca_env.episode.episode_metrics`).
EPISODE_COLUMNS = {"ep_return_mean": "mean_return", "goals_reached": "goals_reached",
                   "violations_per_1000_agent_steps": "violations_per_1000_agent_steps",
                   "min_separation": "min_separation", "intervention_rate": "intervention_rate",
                   "mean_correction": "mean_correction"}
#: Extra columns of a MAPPO-L run's ``metrics.csv``: lambda after the iteration's update, the estimate of the episode
#: cost it was updated on (steps below d_min per vehicle and episode), and the cost critic's mean loss.
LAGRANGIAN_COLUMNS = ("lagrange_lambda", "cost_estimate", "cost_value_loss")
GROUP = "agents"
__all__ = ["DeepSetsCritic", "GaussianActor", "MappoPolicy", "cut_episodes", "first_episode_lengths", "load_critic",
           "load_policy", "mlp", "read_model", "save_model", "train_mappo"]


# --- 1. the networks ---------------------------------------------------------------------------------------------

class DeepSetsCritic(nn.Module):
    """The centralised critic: ``(..., N, D)`` observations -> ``(..., N, 1)`` values, for any N.

    ``value_i = rho([o_i, mean_j phi(o_j)])``: vehicle i's own observation and the swarm's mean embedding, which
    does not depend on the order of the vehicles or their number.

    Initialised orthogonally as SB3's value network (:func:`agents.mappo_policy.mlp` with an output gain).

    Args:
        obs_dim: ``D``. layers: hidden sizes of ``rho``; ``phi`` embeds into ``layers[0]``.
    """

    def __init__(self, obs_dim: int, layers: Sequence[int]):
        super().__init__()
        width = layers[0]
        # SB3's orthogonal init (its value head's gain is 1); phi's output feeds a tanh, as a hidden layer does.
        self.phi = nn.Sequential(mlp(obs_dim, layers[:1], width, output_gain=HIDDEN_GAIN), nn.Tanh())
        self.rho = mlp(obs_dim + width, layers, 1, output_gain=1.0)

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


def make_cost_estimator(cost_net: DeepSetsCritic, gamma: float, lmbda: float):
    """MAPPO-L's cost critic (``ValueOperator`` writing ``("agents", "cost_value")``) and TorchRL's GAE on the cost,
    which writes ``("agents", "cost_advantage")`` and ``("agents", "cost_value_target")`` ``(B, T, N, 1)``."""
    from torchrl.modules import ValueOperator
    from torchrl.objectives.value import GAE

    cost_critic = ValueOperator(cost_net, in_keys=[(GROUP, "observation")], out_keys=[(GROUP, "cost_value")])
    estimator = GAE(gamma=gamma, lmbda=lmbda, value_network=cost_critic)
    estimator.set_keys(reward=(GROUP, "cost"), done=(GROUP, "done"), terminated=(GROUP, "terminated"),
                       value=(GROUP, "cost_value"), advantage=(GROUP, "cost_advantage"),
                       value_target=(GROUP, "cost_value_target"))
    return cost_critic, estimator


# --- 2. the envs of the training mix ------------------------------------------------------------------------------

def make_envs(args, seed_offset: int = 0) -> list:
    """One :class:`ca_env.torchrl.SwarmTorchRLEnv` of ``args.n_envs`` copies per mix entry, seeded per entry
    (``seed_offset``: a resumed run's fresh episodes)."""
    from ca_env.torchrl import SwarmTorchRLEnv
    from shield import Shield

    envs = []
    for k, config in enumerate(args.env_configs()):
        shield = None if args.shield == "none" else Shield.for_config(args.shield, config, **args.shield_options)
        env = SwarmTorchRLEnv(config, batch_size=[args.n_envs], shield=shield,
                              intervention_penalty=args.intervention_penalty)
        env.set_seed(args.seed * 100_000 + 1000 * k + seed_offset)
        envs.append(env)
    return envs


# --- 3. the policy for evaluation ---------------------------------------------------------------------------------

def save_model(path: Path, nets: dict[str, nn.Module], algo: str, obs_dim: int, layers: Sequence[int],
               timesteps: int, optimizer: torch.optim.Optimizer | None = None, multiplier=None) -> None:
    """``model.pt``: the networks' weights (``nets``: ``actor``, ``critic`` and for MAPPO-L ``cost_critic``), the
    shapes that rebuild them, the agent-steps trained, and what ``--resume`` needs (the optimiser's state, the PID
    multiplier's fields); written atomically."""
    state = {"algo": algo, "obs_dim": obs_dim, "layers": list(layers), "timesteps": int(timesteps),
             **{name: net.state_dict() for name, net in nets.items()}}
    if optimizer is not None:
        state["optimizer"] = optimizer.state_dict()
    if multiplier is not None:
        state["multiplier"] = {key: value for key, value in vars(multiplier).items()}
    with cli.atomic_open(path) as handle:
        torch.save(state, handle)


def saved_timesteps(path: str | Path) -> int:
    """The agent-steps a ``model.pt`` was trained for (``ValueError`` naming ``path`` for anything else)."""
    return int(read_model(path)["timesteps"])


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


def write_metrics(path: Path, rows: list[dict[str, Any]], extra: Sequence[str] = ()) -> None:
    """The whole ``metrics.csv``, rewritten atomically after each iteration (a few hundred rows at most);
    ``extra``: further columns (:data:`LAGRANGIAN_COLUMNS`)."""
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=METRIC_COLUMNS + STEP_COLUMNS + tuple(extra))
    writer.writeheader()
    writer.writerows(rows)
    cli.atomic_write_text(path, text.getvalue())


def read_metrics(path: Path, timesteps: int) -> list[dict[str, Any]]:
    """The rows of an earlier ``metrics.csv`` up to ``timesteps`` agent-steps (a resumed run appends to them)."""
    if not path.is_file():
        return []
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    return [row for row in rows if float(row.get("timesteps") or 0) <= timesteps]


def lagrangian_advantages(batches: list, multiplier: float) -> None:
    """Replace each batch's ``"advantage"`` by :func:`train.lagrangian.combine_advantages` of it and the cost
    advantage, both standardised over every batch of the iteration (the whole rollout, as ppo-lagrangian)."""
    from train.lagrangian import combine_advantages

    reward = [batch["advantage"] for batch in batches]
    cost = [batch[GROUP, "cost_advantage"] for batch in batches]
    combined = combine_advantages(torch.cat([a.reshape(-1) for a in reward]).numpy().astype(np.float64),
                                  torch.cat([a.reshape(-1) for a in cost]).numpy().astype(np.float64), multiplier)
    offset = 0
    for batch, advantage in zip(batches, reward):
        size = advantage.numel()
        batch["advantage"] = torch.as_tensor(combined[offset:offset + size], dtype=advantage.dtype).reshape(
            advantage.shape)
        offset += size


def epoch_minibatches(batches: list, batch_size: int, generator: torch.Generator) -> list:
    """One epoch's minibatches: ``(flat, index)`` pairs, ``flat`` one mix entry's ``(B * T)`` rollout and ``index``
    about ``batch_size / N`` of its samples, each sample once per epoch; the minibatches of every entry in one random
    order.

    Each minibatch stays within one entry (the critic pools over one swarm), but the entries take turns at random,
    as SB3's minibatches mix every row: run entry by entry, every epoch ended on the same entry's updates.
    """
    pairs = []
    for batch in batches:
        flat = batch.reshape(-1)
        n_agents = flat[GROUP].batch_size[-1]
        count = max(1, round(flat.numel() * n_agents / batch_size))
        pairs += [(flat, index) for index in torch.randperm(flat.numel(), generator=generator).chunk(count)]
    return [pairs[k] for k in torch.randperm(len(pairs), generator=generator).tolist()]


def first_episode_lengths(copies: int, max_steps: int, generator: torch.Generator) -> torch.Tensor:
    """``(copies,)`` int64 lengths of each copy's first episode, uniform in ``1 .. max_steps`` (steps).

    Every copy of a :class:`ca_env.torchrl.SwarmTorchRLEnv` starts at once and its episodes last ``max_steps``
    unless every goal is reached, so without a cut each rollout of ``n_steps`` would hold the same phase of every
    copy's episode (with 32-step rollouts of 500-step episodes, 16 iterations in a row each trained on one
    sixteenth of the episode: the training distribution cycled, docs/training.md). Cutting each copy's first
    episode at a random length spreads the copies over the episode for the rest of the run.
    """
    return torch.randint(1, int(max_steps) + 1, (int(copies),), generator=generator)


def cut_episodes(step, following, cut: torch.Tensor) -> None:
    """Mark copies ``cut`` ``(B,)`` bool truncated in a step's ``"next"`` entries and in ``following`` (its
    :meth:`step_and_maybe_reset` successor), root and group, so that GAE bootstraps them from their value and
    cuts the trace there and ``env.maybe_reset(following)`` starts them anew (:func:`first_episode_lengths`)."""
    for data in (step["next"], following):
        for key in ("truncated", "done"):
            data.set(key, data.get(key) | cut[:, None])
            data.set((GROUP, key), data.get((GROUP, key)) | cut[:, None, None])


def train_mappo(args) -> dict[str, Any]:
    """Train MAPPO or MAPPO-L as ``args`` (:class:`train.train.TrainArgs`) say; returns what
    :func:`train.train.train` returns.

    ``args.timesteps`` counts agent-steps; each iteration collects ``args.n_steps`` steps of every copy of every
    mix entry, then runs ``args.n_epochs`` epochs of minibatches of about ``args.batch_size`` agent-steps (each
    minibatch from one mix entry: the critic pools over one swarm; the entries in a random order,
    :func:`epoch_minibatches`). With ``args.resume`` the run goes on from its
    ``model.pt`` (weights, optimiser, multiplier, agent-steps) on fresh episodes.
    """
    from torchrl.objectives import ClipPPOLoss, ValueEstimators

    from train.lagrangian import episode_cost_estimate, pid_from_args

    lagrangian = args.algo == "mappo-lagrangian"
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.torch_threads)
    run_dir = Path(args.run_dir)
    saved = read_model(run_dir / "model.pt") if args.resume is not None else None
    if saved is not None and saved["algo"] != args.algo:
        raise ValueError(f"argument --resume: {run_dir / 'model.pt'} is a {saved['algo']} model, not {args.algo}")
    envs = make_envs(args, seed_offset=0 if saved is None else 7)
    obs_dim, layers = envs[0].config.observation_size, args.layers()
    actor_net = GaussianActor(obs_dim, layers, args.log_std_init, envs[0].config.dim)  # actions (..., N, dim)
    critic_net = DeepSetsCritic(obs_dim, layers)
    nets: dict[str, nn.Module] = {"actor": actor_net, "critic": critic_net}
    if lagrangian:
        nets["cost_critic"] = DeepSetsCritic(obs_dim, layers)
    actor, critic = make_modules(actor_net, critic_net)
    loss = ClipPPOLoss(actor_network=actor, critic_network=critic, clip_epsilon=args.clip_range,
                       entropy_coeff=args.ent_coef, critic_coeff=0.5, loss_critic_type="l2",
                       normalize_advantage=not lagrangian)  # MAPPO-L: combine_advantages standardises
    loss.set_keys(reward=(GROUP, "reward"), action=(GROUP, "action"), sample_log_prob=(GROUP, "action_log_prob"),
                  value=(GROUP, "state_value"), done=(GROUP, "done"), terminated=(GROUP, "terminated"))
    loss.make_value_estimator(ValueEstimators.GAE, gamma=args.gamma, lmbda=args.gae_lambda)
    parameters = list(loss.parameters())
    cost_parameters = list(nets["cost_critic"].parameters()) if lagrangian else []
    optimizer = torch.optim.Adam(parameters + cost_parameters, lr=args.learning_rate, eps=1e-5)
    if lagrangian:
        cost_critic, cost_estimator = make_cost_estimator(nets["cost_critic"], args.gamma, args.gae_lambda)
        multiplier = pid_from_args(args)
        limit = args.effective_cost_limit()
    else:
        multiplier = None
    timesteps = 0
    if saved is not None:
        try:
            for name, net in nets.items():
                net.load_state_dict(saved[name])
            if "optimizer" in saved:
                optimizer.load_state_dict(saved["optimizer"])
            if multiplier is not None and "multiplier" in saved:
                for key, value in saved["multiplier"].items():
                    setattr(multiplier, key, value)
        except (KeyError, RuntimeError, ValueError) as error:
            raise ValueError(f"argument --resume: {run_dir / 'model.pt'} does not match this run's arguments "
                             f"({error})") from None
        timesteps = int(saved["timesteps"])
    generator = torch.Generator().manual_seed(args.seed + timesteps)
    extra = LAGRANGIAN_COLUMNS if lagrangian else ()

    states = [env.reset() for env in envs]
    # Steps left in each copy's first episode (-1: past it): the copies' episodes start spread out.
    first_left = [first_episode_lengths(env.batch_size[0], args.max_steps, generator) for env in envs]
    rows: list[dict[str, Any]] = read_metrics(run_dir / "metrics.csv", timesteps) if saved is not None else []
    steps0, start, signum = timesteps, time.perf_counter(), None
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
                            if bool((first_left[k] >= 0).any()):
                                first_left[k] -= 1
                                ended = step["next", "done"].reshape(-1)
                                cut = (first_left[k] == 0) & ~ended
                                if bool(cut.any()):
                                    cut_episodes(step, states[k], cut)
                                    states[k] = env.maybe_reset(states[k])
                                first_left[k][ended | cut] = -1
                            steps.append(step)
                        batch = torch.stack(steps, dim=1)  # (B, T, N, ...)
                        loss.value_estimator(batch, params=loss.critic_network_params,
                                             target_params=loss.target_critic_network_params)
                        if lagrangian:
                            cost_estimator(batch)
                        batches.append(batch)
                        episodes += list(env.episodes)
                        timesteps += batch.numel() * env.n_agents
                stats: dict[str, float] = {}
                if lagrangian:
                    steps_seen = sum(batch["next", GROUP, "cost"].numel() for batch in batches)
                    cost_rate = sum(float(batch["next", GROUP, "cost"].sum()) for batch in batches) / steps_seen
                    estimate = episode_cost_estimate(cost_rate, args.max_steps)
                    stats = {"lagrange_lambda": multiplier.update(estimate, limit), "cost_estimate": estimate}
                    lagrangian_advantages(batches, stats["lagrange_lambda"])
                # Learn: n_epochs over minibatches of (copy, step) samples of one swarm each.
                cost_losses = []
                for _ in range(args.n_epochs):
                    for flat, index in epoch_minibatches(batches, args.batch_size, generator):
                        sample = flat[index]
                        with warnings.catch_warnings():
                            # Normalising over samples and agents together is meant (one shared actor, as SB3
                            # normalises over every row); TorchRL warns about it at every call.
                            warnings.filterwarnings("ignore", message="You requested advantage normalization")
                            terms = loss(sample)
                        total = terms["loss_objective"] + terms["loss_critic"] + terms.get(
                            "loss_entropy", torch.zeros(()))
                        if lagrangian:  # the cost critic's own regression, weighted as the reward critic's
                            predicted = cost_critic(sample.select((GROUP, "observation")).clone())
                            cost_loss = 0.5 * (predicted[GROUP, "cost_value"]
                                               - sample[GROUP, "cost_value_target"]).pow(2).mean()
                            total = total + cost_loss
                            cost_losses.append(float(cost_loss.detach()))
                        optimizer.zero_grad()
                        total.backward()
                        nn.utils.clip_grad_norm_(parameters, 0.5)
                        if cost_parameters:
                            nn.utils.clip_grad_norm_(cost_parameters, 0.5)
                        optimizer.step()
                if lagrangian:
                    stats["cost_value_loss"] = float(np.mean(cost_losses)) if cost_losses else math.nan
                elapsed = time.perf_counter() - start
                rows.append({**metric_row(batches, episodes, timesteps, elapsed,
                                          (timesteps - steps0) / max(elapsed, 1e-9)), **stats})
                write_metrics(run_dir / "metrics.csv", rows, extra)
                if args.progress:
                    row = rows[-1]
                    print(f"ca-train ({args.algo}): {timesteps} agent-steps, step return "
                          f"{row['step_return_mean']:.3f}, goals {row['goals_reached']:.2f} over {row['episodes']} "
                          "episodes" + (f", lambda {row['lagrange_lambda']:.3f}" if lagrangian else ""), flush=True)
        except KeyboardInterrupt as error:
            guard.stop()
            signum = cli.interrupt_signum(error)
        guard.stop()
        save_model(run_dir / "model.pt", nets, args.algo, obs_dim, layers, timesteps, optimizer, multiplier)
    for env in envs:
        env.close()
    elapsed = time.perf_counter() - start
    return {"run_dir": str(run_dir), "timesteps": int(timesteps), "interrupted": signum is not None,
            "signal": None if signum is None else cli.signal_name(signum),
            "agent_steps_per_s": (timesteps - steps0) / max(elapsed, 1e-9)}
