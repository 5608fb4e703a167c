"""``ca-train``: PPO with one policy shared by every vehicle, optionally shielded.

Reads top to bottom, like cleanrl: :class:`TrainArgs` is the command line; the script
builds a scenario mix through our SB3 adapter (the shield runs inside its batched path),
trains stable-baselines3 PPO, and writes a run folder:

* ``model.zip``: the final model (``ca-eval --policy RUN/model.zip`` evaluates it);
* ``config.json``: every argument, the environment configs, package versions, git commit;
* ``metrics.csv``: one row per PPO rollout (return, goals reached, violations per 1000
  agent-steps, shield intervention rate, throughput), also logged to ``tb/`` (TensorBoard);
* ``checkpoint.zip`` + ``checkpoint.json`` after Ctrl-C or SIGTERM (and every
  ``--checkpoint-every`` agent-steps), which ``--resume RUN`` continues.

Every file is written to a temporary file in the run folder and renamed, so an
interrupted write leaves the previous version whole; a signal that arrives while a
checkpoint or the model is being saved is held back until the save is done (a second
Ctrl-C does not cut it short). Exit codes: 0 done, 2 bad arguments or run folder, 130
interrupted by SIGINT (Ctrl-C), 143 by SIGTERM, both with a checkpoint saved.

A run folder holds one run: training into a folder that holds one (``model.zip``,
``checkpoint.zip`` or ``metrics.csv``) needs ``--force`` (start over) or ``--resume``.
``--resume RUN`` continues with the run's own arguments (``config.json``) up to their
``--timesteps``; ``--resume RUN --timesteps N`` extends the run, interrupted or finished,
to N agent-steps, and is refused when RUN already trained N or more.

Timesteps are agent-steps: one row of the VecEnv is one (swarm copy, vehicle) pair.
"""

from __future__ import annotations

import argparse
import csv
import importlib.metadata
import dataclasses
import json
import platform
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ca_env.config import EnvConfig
from ca_env.scenarios import SCENARIOS
from shield.filter import LAW_N_AGENTS, LAWS
from train import cli
from train.cli import arg, signal_name
# PPO-Lagrangian's and MAPPO-L's defaults (--cost-limit, --lagrange-lr, --lagrange-kp, --lagrange-kd,
# --lagrange-max), defined once in train.lagrangian_defaults (PIDLagrangian reads them too); re-exported here.
from train.lagrangian_defaults import COST_LIMIT, LAGRANGE_KD, LAGRANGE_KI, LAGRANGE_KP, LAGRANGE_MAX  # noqa: F401
from train.metrics_csv import METRIC_COLUMNS, truncate_metrics  # METRIC_COLUMNS also re-exported

#: A PPO shape with about 2.5x the agent-steps/s of the defaults on 2 cores (issue 13): 8 copies x 6 mix entries =
#: 288 rows per step, 64 steps per rollout (18,432 agent-steps), 8 minibatches x 6 epochs. At 1 M agent-steps it
#: reached more goals on the random sets and fewer on antipodal N = 8 than the defaults (docs/compare-fast).
FAST_SHAPE = {"n_envs": 8, "n_steps": 64, "batch_size": 2304, "n_epochs": 6}

#: Laws a training mix of several N can use: every registered law that takes any N.
TRAIN_LAWS = tuple(law for law in LAWS if law not in LAW_N_AGENTS)
def _user_law_for_any_n(law: str) -> bool:
    """Whether ``law`` is a user's law (registered, or ``module:function``) defined for any N."""
    from shield.registry import is_builtin, law_spec

    try:
        return not is_builtin(law) and law_spec(law).n_agents is None
    except ValueError:
        return False


#: Training backends: stable-baselines3 in this process, Ray RLlib (:mod:`train.rllib`), or TorchRL (:mod:`train.mappo`).
BACKENDS = ("sb3", "rllib", "torchrl")
#: The backends that train in 3-D (``--dim 3``; the MAPPO actor emits dim-dimensional actions, RLlib's shared module
#: reads its action space from the env, tests/test_rllib.py::test_shielded_rllib_training_in_space).
DIM_BACKENDS = ("sb3", "torchrl", "rllib")
#: Algorithms (``--algo``), named as ca-compare's arms: PPO with one shared policy (sb3, rllib), PPO-Lagrangian
#: with a cost critic (sb3, :mod:`train.lagrangian`), MAPPO with a centralised critic, or MAPPO-L with a centralised
#: cost critic and the same PID multiplier (torchrl, :mod:`train.mappo`).
ALGOS = ("ppo", "ppo-lagrangian", "mappo", "mappo-lagrangian")
#: The algorithms of each backend, and those with a cost limit and a Lagrange multiplier.
BACKEND_ALGOS = {"sb3": ("ppo", "ppo-lagrangian"), "rllib": ("ppo",), "torchrl": ("mappo", "mappo-lagrangian")}
LAGRANGIAN_ALGOS = ("ppo-lagrangian", "mappo-lagrangian")
#: Randomised starts of the training distribution (and of its held-out evaluation).
TRAIN_SCENARIO_PARAMS = {
    "random": {},
    "antipodal": {"jitter": 0.5, "angle_offset": None},
}
#: Files of a run folder; any of the first three means the folder already holds a run.
RUN_FILES = ("model.zip", "checkpoint.zip", "metrics.csv", "checkpoint.json", "config.json", "train_result.json",
             "model.pt")
RUN_MARKERS = RUN_FILES[:3] + ("rllib_checkpoint",)
#: Flags that may go with ``--resume`` (the others come from the run's config.json).
RESUME_FLAGS = ("resume", "run_dir", "timesteps", "checkpoint_every", "torch_threads", "progress")


@dataclass
class TrainArgs:
    """Arguments of ``ca-train``: each field is a flag (:mod:`train.cli`), its help text in the field's metadata."""

    run_dir: str = cli.out_arg("runs/ppo", help="run folder (created; a folder that already holds a run needs "
                                                "--force or --resume)")
    seed: int = cli.seed_arg(0, help="seeds PPO, torch and every environment copy")
    timesteps: int = arg(300_000, type=cli.positive_int, metavar="INT",
                         help="agent-steps of training (with --resume: extend the run to this many)")
    shield: str = cli.shield_arg("none", choices=TRAIN_LAWS, help="shield law applied during training")
    shield_options: dict[str, Any] = arg(factory=dict, flag="--shield-option", action="append", type=cli.key_value,
                                         metavar="KEY=VALUE", help="option of the shield law (repeatable; e.g. "
                                         "engine=compiled, the robust law's compiled engine); VALUE is parsed as JSON "
                                         "when possible")
    intervention_penalty: float = arg(0.0, type=cli.non_negative_float, metavar="LAMBDA",
                                      help="LAMBDA: reward -= LAMBDA * |applied - proposed| (m/s^2)")
    algo: str = arg("ppo", choices=ALGOS, help="ppo: PPO on the env's reward, one policy shared by every vehicle; "
                                               "ppo-lagrangian: PPO-Lagrangian (train/lagrangian.py: a cost critic, a "
                                               "PID Lagrange multiplier, advantages (A_r - lambda A_c) / (1 + lambda); "
                                               "--backend sb3), the ca-compare arm of the same name; mappo: the same "
                                               "shared actor with a centralised critic over the whole swarm (needs "
                                               "--backend torchrl); mappo-lagrangian: MAPPO-L, mappo with a "
                                               "centralised cost critic and ppo-lagrangian's PID multiplier (needs "
                                               "--backend torchrl)")
    cost_limit: float | None = arg(None, type=cli.optional(cli.non_negative_float), metavar="C",
                                   help="--algo ppo-lagrangian or mappo-lagrangian: the limit on the mean episode cost (steps below d_min "
                                        f"per agent and episode); none: {COST_LIMIT:g}")
    lagrange_lr: float = arg(LAGRANGE_KI, type=cli.non_negative_float, metavar="KI",
                             help="--algo *-lagrangian: the multiplier's step, the PID's integral gain (lambda per "
                                  "unit of episode cost over the limit, per rollout)")
    lagrange_kp: float = arg(LAGRANGE_KP, type=cli.non_negative_float, metavar="KP",
                             help="--algo *-lagrangian: the PID's proportional gain (0 with --lagrange-kd 0: plain "
                                  "dual ascent)")
    lagrange_kd: float = arg(LAGRANGE_KD, type=cli.non_negative_float, metavar="KD",
                             help="--algo *-lagrangian: the PID's derivative gain")
    lagrange_max: float = arg(LAGRANGE_MAX, type=cli.positive_float, metavar="LAMBDA_MAX",
                              help="--algo *-lagrangian: the cap on lambda and on the PID's integral (anti-windup); "
                                   "1: the cost's advantage never weighs more than the reward's")
    scenarios: str = arg("random,antipodal", help="comma-separated training mix")
    n_agents: list[int] = cli.n_agents_arg([4, 6, 8], help="comma-separated swarm sizes of the mix")
    # The PPO shape: these defaults learned more goals on antipodal N = 8 than the faster FAST_SHAPE (above).
    n_envs: int = arg(2, type=cli.positive_int, metavar="INT", help="swarm copies per (scenario, N) entry of the mix")
    max_steps: int = arg(EnvConfig.max_steps, type=cli.positive_int, metavar="INT",
                         help="EnvConfig.max_steps of the training episodes, steps")
    neighbors_observed: int = arg(EnvConfig.neighbors_observed, type=cli.non_negative_int, metavar="INT",
                                  help="EnvConfig.neighbors_observed: K of the observation")
    penalty_separation: float = arg(EnvConfig.penalty_separation, type=cli.non_negative_float, metavar="FLOAT",
                                    help="EnvConfig.penalty_separation used for training (reward per step below d_min)")
    learning_rate: float = arg(5e-4, type=cli.positive_float, metavar="FLOAT", help="PPO learning rate")
    n_steps: int = arg(128, type=cli.positive_int, metavar="INT", help="PPO rollout length per row")
    batch_size: int = arg(1152, type=cli.positive_int, metavar="INT", help="PPO minibatch size")
    n_epochs: int = arg(10, type=cli.positive_int, metavar="INT", help="PPO epochs per rollout")
    gamma: float = arg(0.99, type=cli.unit_interval, metavar="FLOAT", help="discount factor, in (0, 1]")
    gae_lambda: float = arg(0.95, type=cli.unit_interval, metavar="FLOAT", help="GAE lambda, in (0, 1]")
    clip_range: float = arg(0.2, type=cli.positive_float, metavar="FLOAT", help="PPO clip range")
    ent_coef: float = arg(0.0, type=cli.non_negative_float, metavar="FLOAT", help="entropy coefficient")
    net_arch: str = arg("64,64", help="hidden layer sizes of the policy and value networks")
    log_std_init: float = arg(-0.5, type=cli.finite_float, metavar="FLOAT",
                              help="initial log standard deviation of the Gaussian policy")
    torch_threads: int = arg(1, type=cli.positive_int, metavar="INT",
                             help="torch CPU threads (1 keeps runs reproducible and leaves a core to the env)")
    checkpoint_every: int = arg(0, type=cli.non_negative_int, metavar="N",
                                help="also save a checkpoint every N agent-steps (0: only on Ctrl-C or SIGTERM)")
    resume: str | None = arg(None, metavar="RUN", help="continue the run in this folder with its own arguments "
                                                       "(add --timesteps N to extend it to N agent-steps)")
    force: bool = arg(False, help="start over in a run folder that already holds a run (its files are deleted)")
    progress: bool = cli.progress_arg()
    # --- task: the search task trains on the same mix of starts
    task: str = arg("goal", choices=["goal", "search"], help="EnvConfig.task: goal reaching, or bearings-only target search")
    task_params: dict[str, Any] = arg(factory=dict, type=cli.json_object, metavar="JSON",
                                      help="EnvConfig.task_params (search: ca_env.search.SEARCH_PARAMS) as a JSON object")
    dim: int = cli.dim_arg()  # EnvConfig.dim of every training config (issue 26)
    backend: str = arg("sb3", choices=BACKENDS, help="sb3: stable-baselines3 PPO in this process; rllib: Ray RLlib "
                                                    "multi-agent PPO (train.rllib; needs the [ray] extra); torchrl: "
                                                    "MAPPO on the native TorchRL env (train.mappo; the [torchrl] extra)")
    num_env_runners: int = arg(0, type=cli.non_negative_int, metavar="INT",
                               help="--backend rllib: Ray env-runner processes that sample (0: the driver samples)")
    # --- the link: what each vehicle's shield receives of the others (the field keeps its name: config.json)
    env_conditions: str | None = cli.conditions_arg(help="the communication and sensing link of training")

    def validate(self) -> None:
        """Raise ``ValueError`` naming the flag for a bad value (the command line and the Python API)."""
        for name in ("timesteps", "n_envs", "max_steps", "n_steps", "batch_size", "n_epochs", "torch_threads"):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
                raise ValueError(f"argument {cli.field_flag(TrainArgs, name)}: must be an integer >= 1, got {value!r}")
        if self.backend not in BACKENDS:
            raise ValueError(f"argument --backend: must be one of {list(BACKENDS)}, got {self.backend!r}")
        if self.num_env_runners and self.backend != "rllib":
            raise ValueError("argument --num-env-runners: needs --backend rllib")
        if self.algo not in ALGOS:
            raise ValueError(f"argument --algo: must be one of {list(ALGOS)}, got {self.algo!r}")
        if self.algo not in BACKEND_ALGOS[self.backend]:
            raise ValueError(f"argument --algo: mappo and mappo-lagrangian run on --backend torchrl, ppo-lagrangian on "
                             f"sb3 and ppo on sb3 or rllib; got --algo {self.algo!r} with --backend {self.backend!r}")
        if self.backend == "torchrl" and self.checkpoint_every != 0:
            raise ValueError("argument --checkpoint-every: not with --backend torchrl yet (Ctrl-C or SIGTERM saves "
                             "model.pt, which --resume continues)")
        for name in ("neighbors_observed", "checkpoint_every", "seed", "num_env_runners"):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 0):
                raise ValueError(f"argument {cli.field_flag(TrainArgs, name)}: must be an integer >= 0, got {value!r}")
        if self.shield not in TRAIN_LAWS and not _user_law_for_any_n(self.shield):
            raise ValueError(f"argument --shield: must be one of {list(TRAIN_LAWS)} or a user's law for any N "
                             f"(module:function, or registered with shield.register_law), got {self.shield!r}")
        check_dim(self.dim, self.shield, self.task, self.backend)
        for name, minimum, min_open, maximum in (
            ("intervention_penalty", 0.0, False, None), ("penalty_separation", 0.0, False, None),
            ("learning_rate", 0.0, True, None), ("clip_range", 0.0, True, None), ("ent_coef", 0.0, False, None),
            ("gamma", 0.0, True, 1.0), ("gae_lambda", 0.0, True, 1.0), ("log_std_init", None, False, None),
            ("lagrange_lr", 0.0, False, None), ("lagrange_kp", 0.0, False, None), ("lagrange_kd", 0.0, False, None),
            ("lagrange_max", 0.0, True, None),
        ):
            cli.check_finite(getattr(self, name), cli.field_flag(TrainArgs, name), minimum=minimum, min_open=min_open,
                             maximum=maximum)
        if self.cost_limit is not None:
            cli.check_finite(self.cost_limit, "--cost-limit", minimum=0.0)
            if self.algo not in LAGRANGIAN_ALGOS:
                raise ValueError("argument --cost-limit: needs --algo ppo-lagrangian or mappo-lagrangian (the "
                                 "Lagrangian's limit)")
        if self.intervention_penalty > 0 and self.shield == "none":
            raise ValueError("argument --intervention-penalty: needs a shield (--shield robust or many-vehicle)")
        if self.resume is None:
            cli.check_output_dir(self.run_dir, "--out")
        self.mix()
        self.layers()
        self.env_fields()
        self.shield_options = dict(self.shield_options or {})  # argparse's append gives (key, value) pairs
        if self.shield_options:
            if self.shield == "none":
                raise ValueError("argument --shield-option: needs a shield (--shield robust or many-vehicle)")
            from shield import Shield

            for config in self.env_configs():
                try:
                    Shield.for_config(self.shield, config, **self.shield_options)
                except (ValueError, TypeError) as error:
                    raise ValueError(f"argument --shield-option: {error}") from None

    def mix(self) -> list[tuple[str, int]]:
        """The ``(scenario, N)`` entries of the training mix."""
        names = [s.strip() for s in self.scenarios.split(",") if s.strip()]
        unknown = [s for s in names if s not in SCENARIOS]
        if not names or unknown:
            raise ValueError(f"--scenarios: unknown scenario(s) {unknown}; choose from {sorted(SCENARIOS)}")
        sizes = int_list(self.n_agents, "--n-agents", minimum=2)
        return [(s, n) for s in names for n in sizes]

    def env_fields(self) -> dict[str, Any]:
        """``--conditions`` as EnvConfig fields (``{}`` without; ``ValueError`` naming the flag, its values checked
        against EnvConfig's ranges)."""
        fields = cli.env_conditions(self.env_conditions, "--conditions")
        cli.check_conditions(fields, "--conditions")
        return fields

    def effective_cost_limit(self) -> float:
        """``--cost-limit``, or :data:`COST_LIMIT` when it is not given."""
        return COST_LIMIT if self.cost_limit is None else float(self.cost_limit)

    def layers(self) -> list[int]:
        return int_list(self.net_arch, "--net-arch", minimum=1)

    def env_configs(self) -> list[EnvConfig]:
        """One :class:`EnvConfig` per entry of the mix (raises ``ValueError`` naming the field)."""
        return [
            EnvConfig(
                scenario=s, n_agents=n, max_steps=self.max_steps, neighbors_observed=self.neighbors_observed,
                penalty_separation=self.penalty_separation, scenario_params=TRAIN_SCENARIO_PARAMS.get(s, {}),
                task=self.task, task_params=self.task_params, dim=self.dim, **self.env_fields(),
            )
            for s, n in self.mix()
        ]


def check_dim(dim: int, law: str, task: str = "goal", backend: str = "sb3") -> None:
    """``ValueError`` naming the flag unless a training of ``law`` on ``task`` and ``backend`` runs in ``dim``
    dimensions (2 or 3, ``EnvConfig.dim``): before any environment is built, one line naming the law or what else
    is planar."""
    from ca_env.config import DIMS
    from shield.registry import check_law_dim

    if not (isinstance(dim, int) and not isinstance(dim, bool) and dim in DIMS):
        raise ValueError(f"argument --dim: must be one of {list(DIMS)}, got {dim!r}")
    try:
        check_law_dim(law, dim)
    except ValueError as error:
        raise ValueError(f"argument --shield: {error}") from None
    if dim != 2 and task != "goal":
        raise ValueError(f"argument --dim: the {task} task is planar (dim 2); with --dim {dim} only --task goal")
    if dim != 2 and backend not in DIM_BACKENDS:
        raise ValueError(f"argument --dim: --backend {backend} is planar (dim 2); with --dim {dim}: "
                         f"{', '.join(DIM_BACKENDS)}")


def int_list(values: str | Sequence[int], flag: str, minimum: int) -> list[int]:
    """Integers, each ``>= minimum``: a list, or comma-separated text (as in older run folders'
    ``config.json``); ``ValueError`` naming ``flag`` otherwise."""
    text = values if isinstance(values, str) else ",".join(str(v) for v in values)
    try:
        ints = [int(part) for part in text.split(",")]
    except ValueError:
        raise ValueError(f"{flag} must be comma-separated integers, got {text!r}") from None
    if not ints or min(ints) < minimum:
        raise ValueError(f"{flag}: values must be >= {minimum}, got {text!r}")
    return ints


def build_parser() -> argparse.ArgumentParser:
    """The command line, generated from :class:`TrainArgs` by :mod:`train.cli`."""
    return cli.build_parser(TrainArgs, prog="ca-train", description=__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter)


def _check(args: TrainArgs) -> None:
    args.validate()
    args.env_configs()


def parse_args(argv: Sequence[str] | None = None) -> TrainArgs:
    """Parse and check the command line (argparse exits with code 2 on errors, naming the flag)."""
    return cli.parse_into(build_parser(), TrainArgs, argv, check=_check)


# --- the environment and the run folder ----------------------------------------------------------

def make_vec_env(args: TrainArgs, seed_offset: int = 0):
    """The training VecEnv: one :class:`SwarmVecEnv` per mix entry, concatenated."""
    from ca_env.sb3 import MixedSwarmVecEnv, SwarmVecEnv
    from shield import Shield

    envs = [
        SwarmVecEnv(config, args.n_envs,
                    shield=None if args.shield == "none" else Shield.for_config(args.shield, config, **args.shield_options),
                    intervention_penalty=args.intervention_penalty, seed=args.seed * 100_000 + 1000 * k + seed_offset)
        for k, config in enumerate(args.env_configs())
    ]
    return MixedSwarmVecEnv(envs)


def run_metadata(args: TrainArgs) -> dict[str, Any]:
    """Everything needed to reproduce the run: arguments, env configs, versions, git commit."""
    import gymnasium
    import pettingzoo
    import stable_baselines3
    import torch

    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=Path(__file__).parent,
                                timeout=10).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        commit = None
    return {
        "args": dataclasses.asdict(args),
        "env_configs": [config.to_dict() for config in args.env_configs()],
        "versions": {
            "python": platform.python_version(), "numpy": np.__version__, "torch": torch.__version__,
            "stable_baselines3": stable_baselines3.__version__, "gymnasium": gymnasium.__version__,
            "pettingzoo": pettingzoo.__version__,
            **({"ray": _ray_version()} if args.backend == "rllib" else {}),
            **({"torchrl": importlib.metadata.version("torchrl")} if args.backend == "torchrl" else {}),
        },
        "git_commit": commit,
    }


def _ray_version() -> str | None:
    try:
        import ray
    except ImportError:
        return None
    return ray.__version__


class MetricsLogger:
    """SB3 callback: per-rollout safety metrics to ``metrics.csv`` and TensorBoard, plus a progress bar."""

    def __init__(self, path: Path, total: int, progress: bool, start_timesteps: int = 0):
        from stable_baselines3.common.callbacks import BaseCallback

        logger = self

        class Callback(BaseCallback):
            def _on_training_start(self) -> None:
                logger.start(self.model)

            def _on_step(self) -> bool:
                logger.collect(self.locals["infos"], self.model)
                return True

            def _on_rollout_end(self) -> None:
                logger.write(self.model, self.logger)

            def _on_training_end(self) -> None:
                logger.close()

        self.callback = Callback()
        self.path = path
        self.total = total
        self.progress = progress
        self.bar = None
        self.episodes: list[dict[str, float]] = []
        self.returns: list[float] = []
        self.start_timesteps = start_timesteps
        self.t0 = time.perf_counter()
        self.extra_columns: tuple[str, ...] = ()  # columns beyond METRIC_COLUMNS (a Lagrangian run's)
        self.extra: dict[str, float] = {}  # their values, set by another callback before each write

    def start(self, model) -> None:
        new = not self.path.exists() or self.path.stat().st_size == 0
        self.file = self.path.open("a", newline="")
        self.writer = csv.DictWriter(self.file, fieldnames=METRIC_COLUMNS + self.extra_columns)
        if new:
            self.writer.writeheader()
        self.t0 = time.perf_counter()
        self.steps0 = model.num_timesteps
        if self.progress:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=self.total, initial=model.num_timesteps, unit="step", unit_scale=True, desc="ca-train")

    def collect(self, infos, model) -> None:
        for info in infos:
            stats = info.get("episode_stats")
            if stats is not None:
                self.episodes.append(stats)
            episode = info.get("episode")
            if episode is not None:
                self.returns.append(float(episode["r"]))

    def write(self, model, sb3_logger) -> None:
        elapsed = time.perf_counter() - self.t0
        row = {"timesteps": model.num_timesteps, "wall_time_s": round(elapsed, 3),
               "agent_steps_per_s": (model.num_timesteps - self.steps0) / max(elapsed, 1e-9), "episodes": len(self.episodes)}
        row["ep_return_mean"] = float(np.mean(self.returns)) if self.returns else float("nan")
        for key in ("goals_reached", "violations_per_1000_agent_steps", "min_separation", "intervention_rate", "mean_correction"):
            row[key] = float(np.mean([e[key] for e in self.episodes])) if self.episodes else float("nan")
        row["episodes_with_violation"] = float(np.mean([e["violations"] > 0 for e in self.episodes])) if self.episodes else float("nan")
        row.update({key: self.extra.get(key, float("nan")) for key in self.extra_columns})
        self.writer.writerow(row)
        self.file.flush()
        for key, value in row.items():
            if key != "timesteps":
                sb3_logger.record(f"safety/{key}" if key not in ("wall_time_s", "agent_steps_per_s") else f"time/{key}", value)
        self.episodes.clear()
        self.returns.clear()
        if self.bar is not None:
            self.bar.n = min(model.num_timesteps, self.total)
            self.bar.set_postfix(goals=f"{row['goals_reached']:.2f}", viol=f"{row['violations_per_1000_agent_steps']:.1f}")
            self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
        if getattr(self, "file", None) is not None and not self.file.closed:
            self.file.close()


# --- checkpoints and the run folder --------------------------------------------------------------

def save_model(model, path: Path) -> None:
    """``model.save`` to a temporary file beside ``path``, then renamed onto it (the old file stays whole
    until the new one is complete)."""
    with cli.atomic_open(path) as handle:
        model.save(handle)


def saved_timesteps(path: Path) -> int:
    """The ``num_timesteps`` stored in a model zip saved by SB3 (read without loading the networks).

    Raises:
        ValueError: not a readable SB3 model zip (or MAPPO ``model.pt``).
    """
    if Path(path).suffix == ".pt":
        from train.mappo import saved_timesteps as mappo_timesteps

        return mappo_timesteps(path)
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
        return int(data["num_timesteps"])
    except (OSError, zipfile.BadZipFile, KeyError, ValueError, TypeError) as error:
        raise ValueError(f"{path} is corrupt or not a PPO model ({type(error).__name__}: {error})") from None


def held_run_files(run_dir: Path) -> list[str]:
    """The files of :data:`RUN_MARKERS` that ``run_dir`` holds (any of them: the folder holds a run)."""
    return [name for name in RUN_MARKERS if (run_dir / name).exists()]


def check_run_folder(args: TrainArgs) -> None:
    """A new run (not ``--resume``) may start in ``args.run_dir``: it holds no run, or ``--force`` is on.

    Raises:
        FileExistsError: naming ``--out``, the files found and what to do.
    """
    run_dir = Path(args.run_dir)
    held = held_run_files(run_dir)
    if held and not args.force:
        raise FileExistsError(f"argument --out: {run_dir} already holds a run ({', '.join(held)}); pass --force to "
                              f"start over there, --resume {run_dir} to continue it, or choose another --out")


def clear_run_folder(run_dir: Path) -> None:
    """Delete the files of an earlier run (``--force``): :data:`RUN_FILES` and the TensorBoard logs."""
    for name in RUN_FILES:
        (run_dir / name).unlink(missing_ok=True)
    for name in ("tb", "rllib_checkpoint"):
        if (run_dir / name).is_dir():
            shutil.rmtree(run_dir / name)


def start_run_folder(args: TrainArgs, run_dir: Path) -> None:
    """A new run: check the folder (:func:`check_run_folder`), clear it with ``--force``, write ``config.json``."""
    check_run_folder(args)
    run_dir.mkdir(parents=True, exist_ok=True)
    if args.force:
        clear_run_folder(run_dir)
    cli.atomic_write_text(run_dir / "config.json", json.dumps(run_metadata(args), indent=2))


def resume_seed(seed: int, trained: int) -> int:
    """The envs' reset seed when a run of ``seed`` resumes after ``trained`` agent-steps: fresh episodes, other than
    the run's first ones and other than those of a resume at another point (a training in chunks, as ``ca-bench train
    --to-solve`` runs it, would otherwise start every chunk on the same starts), and the same for the same resume."""
    return int(np.random.SeedSequence([int(seed), 7, int(trained)]).generate_state(1)[0])


def resume_source(run_dir: Path) -> Path:
    """The model a resumed run starts from: its checkpoint, else its finished model (to extend it; a torchrl run's
    ``model.pt`` is both)."""
    for name in ("checkpoint.zip", "model.zip", "model.pt"):
        if (run_dir / name).is_file():
            return run_dir / name
    raise FileNotFoundError(f"no checkpoint to resume in {run_dir} (expected {run_dir / 'checkpoint.zip'})")


def algorithm_class(algo: str):
    """The SB3 algorithm class of ``--algo``: PPO, or :class:`train.lagrangian.LagrangianPPO`."""
    if algo == "ppo-lagrangian":
        from train.lagrangian import LagrangianPPO

        return LagrangianPPO
    from stable_baselines3 import PPO

    return PPO


def new_model(args: TrainArgs, env, run_dir: Path):
    """A new SB3 model of ``args.algo`` on ``env``, logging TensorBoard under ``run_dir / "tb"``."""
    common = dict(learning_rate=args.learning_rate, n_steps=args.n_steps, batch_size=args.batch_size,
                  n_epochs=args.n_epochs, gamma=args.gamma, gae_lambda=args.gae_lambda, clip_range=args.clip_range,
                  ent_coef=args.ent_coef, policy_kwargs=policy_kwargs(args), seed=args.seed, device="cpu",
                  tensorboard_log=str(run_dir / "tb"), verbose=0)
    if args.algo == "ppo-lagrangian":
        from agents.cost_policy import CostActorCriticPolicy
        from train.lagrangian import LagrangianPPO, pid_from_args

        return LagrangianPPO(CostActorCriticPolicy, env, cost_limit=args.effective_cost_limit(),
                             multiplier=pid_from_args(args), episode_steps=args.max_steps, **common)
    from stable_baselines3 import PPO

    return PPO("MlpPolicy", env, **common)


def load_checkpoint(run_dir: Path, env, path: Path | None = None, algo: str = "ppo"):
    """The model (of ``algo``) of an interrupted run (or ``path``), with ``num_timesteps`` as saved."""
    checkpoint = path if path is not None else run_dir / "checkpoint.zip"
    if not checkpoint.is_file():
        raise FileNotFoundError(f"no checkpoint to resume in {run_dir} (expected {checkpoint})")
    try:
        return algorithm_class(algo).load(str(checkpoint), env=env, device="cpu")
    except Exception as error:  # a truncated or foreign zip raises many types
        raise ValueError(f"checkpoint {checkpoint} is corrupt or not a PPO model: {error}") from error


def save_checkpoint(model, run_dir: Path, target: int) -> None:
    """``checkpoint.zip`` then ``checkpoint.json``, each written atomically."""
    save_model(model, run_dir / "checkpoint.zip")
    cli.atomic_write_text(run_dir / "checkpoint.json", json.dumps({"timesteps": int(model.num_timesteps), "target": target}))


def _periodic_checkpoint(every: int, save):
    """SB3 callback: ``save(model)`` at the start of a rollout once ``every`` agent-steps have passed since the
    last save (every rollout before it has then been trained on)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class PeriodicCheckpoint(BaseCallback):
        def _on_training_start(self) -> None:
            self.last = self.model.num_timesteps

        def _on_rollout_start(self) -> None:
            if self.model.num_timesteps - self.last >= every:
                save(self.model)
                self.last = self.model.num_timesteps

        def _on_step(self) -> bool:
            return True

    return PeriodicCheckpoint()


# --- training ------------------------------------------------------------------------------------

def train(args: TrainArgs) -> dict[str, Any]:
    """Train (or resume) a run; returns ``{"run_dir", "timesteps", "interrupted", "signal", "agent_steps_per_s"}``.

    ``signal`` is ``"SIGINT"`` or ``"SIGTERM"`` when interrupted (else None). SIGTERM is handled like
    Ctrl-C; a signal during a save is held back until the save is done.

    Raises:
        ValueError: a bad argument (naming its flag) or a corrupt checkpoint.
        FileExistsError: the run folder already holds a run and neither ``force`` nor ``resume`` is on.
        FileNotFoundError: ``resume`` names a folder without a checkpoint or model.
        KeyboardInterrupt: only when interrupted before training started (nothing to save yet);
            an interrupt during training saves a checkpoint and returns ``interrupted=True``.
    """
    _check(args)
    if args.backend == "rllib":
        return _train_rllib(args)
    if args.backend == "torchrl":
        from train.mappo import train_mappo

        run_dir = Path(args.run_dir)
        if args.resume is None:
            start_run_folder(args, run_dir)
        else:
            trained = saved_timesteps(resume_source(run_dir))
            if args.timesteps <= trained:
                raise ValueError(f"argument --timesteps: {run_dir} already trained {trained} agent-steps; pass "
                                 f"--timesteps N with N > {trained} to extend it")
            _record_target(run_dir, args)
        return train_mappo(args)
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList

    torch.set_num_threads(args.torch_threads)
    run_dir = Path(args.run_dir)
    resuming = args.resume is not None
    source = None
    if resuming:
        source = resume_source(run_dir)
        trained = saved_timesteps(source)
        if source.name == "model.zip" and args.timesteps <= trained:
            raise ValueError(f"argument --timesteps: {run_dir} already finished {trained} agent-steps; pass "
                             f"--timesteps N with N > {trained} to extend it")
        truncate_metrics(run_dir / "metrics.csv", trained)
        _record_target(run_dir, args)
    else:
        start_run_folder(args, run_dir)
    guard = cli.SignalGuard("ca-train")
    with guard:
        env = make_vec_env(args, seed_offset=0)
        if resuming:
            model = load_checkpoint(run_dir, env, source, args.algo)
            env.seed(resume_seed(args.seed, model.num_timesteps))
        else:
            model = new_model(args, env, run_dir)
        logger = MetricsLogger(run_dir / "metrics.csv", args.timesteps, args.progress)
        callbacks = [logger.callback]
        if args.algo == "ppo-lagrangian":  # before the logger, which logs its lambda
            from train import lagrangian

            logger.extra_columns = lagrangian.COLUMNS
            callbacks.insert(0, lagrangian.stats_callback(logger))
        if args.checkpoint_every:
            def periodic(model_):
                with guard.deferring():
                    save_checkpoint(model_, run_dir, args.timesteps)
            callbacks.append(_periodic_checkpoint(args.checkpoint_every, periodic))
        remaining = args.timesteps - model.num_timesteps
        signum = None
        start = time.perf_counter()
        steps0 = model.num_timesteps
        try:
            if remaining > 0:
                model.learn(total_timesteps=remaining, callback=CallbackList(callbacks), reset_num_timesteps=not resuming,
                            tb_log_name="ppo")
        except KeyboardInterrupt as error:
            guard.stop()  # from here on we save what was done; further signals are ignored
            signum = cli.interrupt_signum(error)
        guard.stop()
        logger.close()
        rate = (model.num_timesteps - steps0) / max(time.perf_counter() - start, 1e-9)
        if signum is not None:
            save_checkpoint(model, run_dir, args.timesteps)
        else:
            save_model(model, run_dir / "model.zip")
            for name in ("checkpoint.zip", "checkpoint.json"):
                (run_dir / name).unlink(missing_ok=True)
        env.close()
    return {"run_dir": str(run_dir), "timesteps": int(model.num_timesteps), "interrupted": signum is not None,
            "signal": None if signum is None else signal_name(signum), "agent_steps_per_s": rate}


def _train_rllib(args: TrainArgs) -> dict[str, Any]:
    """:func:`train` on the RLlib backend: the same run-folder checks, then :func:`train.rllib.train_rllib`."""
    from train import rllib

    rllib.require_ray()  # before touching the run folder
    torch_threads(args)
    run_dir = Path(args.run_dir)
    if args.resume is not None:
        trained = rllib.saved_timesteps(run_dir)
        if args.timesteps <= trained:
            raise ValueError(f"argument --timesteps: {run_dir} already finished {trained} agent-steps; pass "
                             f"--timesteps N with N > {trained} to extend it")
        _record_target(run_dir, args)
    else:
        start_run_folder(args, run_dir)
    return rllib.train_rllib(args)


def policy_kwargs(args: TrainArgs) -> dict[str, Any]:
    """SB3 ``policy_kwargs`` of a new PPO model.

    Adam keeps SB3's ``eps=1e-5`` for PPO and runs its multi-tensor (``foreach``) kernels:
    the same update in fewer, larger calls (about 10% off each gradient step of the default
    network; ``metrics.csv`` of a default run is bit-identical to the single-tensor loop's).
    """
    return {"net_arch": args.layers(), "log_std_init": args.log_std_init,
            "optimizer_kwargs": {"eps": 1e-5, "foreach": True}}


def torch_threads(args: TrainArgs) -> None:
    import torch

    torch.set_num_threads(args.torch_threads)


def _record_target(run_dir: Path, args: TrainArgs) -> None:
    """A resumed run with a new ``--timesteps`` target: ``config.json`` records it (and the earlier ones)."""
    path = run_dir / "config.json"
    try:
        metadata = json.loads(path.read_text())
    except (OSError, ValueError):
        return
    saved = metadata.get("args", {}).get("timesteps")
    if saved == args.timesteps:
        return
    metadata.setdefault("timesteps_history", []).append(saved)
    metadata["args"]["timesteps"] = args.timesteps
    cli.atomic_write_text(path, json.dumps(metadata, indent=2))


def resume_args(run_dir: str, progress: bool = True, timesteps: int | None = None,
                checkpoint_every: int | None = None, torch_threads: int | None = None) -> TrainArgs:
    """The arguments a run was started with, set to resume it (``timesteps``: a new target, to extend it).

    Raises:
        FileNotFoundError: no ``config.json``, or nothing to resume (no checkpoint, and no model when
            ``timesteps`` is not given).
        ValueError: a ``config.json`` that is not ca-train's (unknown or bad arguments), a corrupt
            checkpoint, or a ``timesteps`` that is not more than the run already trained.
    """
    run = Path(run_dir)
    path = run / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"argument --resume: {run_dir} has no config.json; is it a ca-train run folder?")
    try:
        saved = json.loads(path.read_text())["args"]
        if not isinstance(saved, dict):
            raise TypeError(f"'args' is a {type(saved).__name__}, not an object")
    except (json.JSONDecodeError, KeyError, TypeError, UnicodeDecodeError) as error:
        raise ValueError(f"argument --resume: {path} is not a valid ca-train config ({error})") from None
    known = {f.name for f in dataclasses.fields(TrainArgs)}
    unknown = sorted(set(saved) - known)
    if unknown:
        raise ValueError(f"argument --resume: {path} has unknown argument(s) {unknown}; it was written by another "
                         "version of ca-train (remove them, or start a new run)")
    saved.update(resume=run_dir, run_dir=run_dir, progress=progress, force=False)
    if checkpoint_every is not None:
        saved["checkpoint_every"] = checkpoint_every
    if torch_threads is not None:
        saved["torch_threads"] = torch_threads
    args = TrainArgs(**saved)
    try:
        _check(args)
    except (ValueError, TypeError) as error:
        raise ValueError(f"argument --resume: {path} holds bad arguments: {error}") from None
    if args.backend == "rllib":
        from train.rllib import saved_timesteps as rllib_timesteps

        trained = rllib_timesteps(run)
        if timesteps is None and trained >= args.timesteps:
            raise FileNotFoundError(f"argument --resume: {run_dir} finished at {trained} agent-steps; add "
                                    f"--timesteps N with N > {trained} to extend it")
    else:
        source = resume_source(run)
        trained = saved_timesteps(source)
    if timesteps is None:
        if args.backend == "rllib":
            return args
        if source.name == "model.zip" or (source.name == "model.pt" and trained >= args.timesteps):
            raise FileNotFoundError(f"argument --resume: {run_dir} has no checkpoint: the run finished at {trained} "
                                    f"agent-steps; add --timesteps N with N > {trained} to extend it")
        return args
    if timesteps <= trained:
        raise ValueError(f"argument --timesteps: {run_dir} already trained {trained} agent-steps, so --timesteps "
                         f"{timesteps} would not extend it; pass a larger N, or leave --timesteps out to finish the "
                         f"run at its own target ({args.timesteps})")
    return dataclasses.replace(args, timesteps=timesteps)


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``ca-train``. Exit codes: 0 done, 2 bad arguments, 130 SIGINT, 143 SIGTERM."""
    parser = build_parser()
    args = cli.parse_into(parser, TrainArgs, argv, check=_check)
    given = cli.given_dests(parser, argv)
    try:
        if args.resume is not None:
            if args.force:
                parser.error("argument --force: --resume continues a run; --force would start it over (pass one)")
            if "run_dir" in given and Path(args.run_dir) != Path(args.resume):
                parser.error(f"argument --out: --resume {args.resume} trains in its own folder, not {args.run_dir}")
            fixed = sorted(given - set(RESUME_FLAGS))
            if fixed:
                flags = ", ".join(cli.field_flag(TrainArgs, name) for name in fixed)
                parser.error(f"argument {cli.field_flag(TrainArgs, fixed[0])}: --resume continues {args.resume} with "
                             f"the arguments in its config.json; {flags} cannot be changed (start a new run with "
                             "another --out instead)")
            args = resume_args(args.resume, args.progress,
                               timesteps=args.timesteps if "timesteps" in given else None,
                               checkpoint_every=args.checkpoint_every if "checkpoint_every" in given else None,
                               torch_threads=args.torch_threads if "torch_threads" in given else None)
        else:
            check_run_folder(args)
    except (FileExistsError, FileNotFoundError, ValueError) as error:
        parser.error(str(error))
    try:
        result = train(args)
    except (FileExistsError, FileNotFoundError, ValueError, ImportError) as error:
        print(f"ca-train: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as error:
        print("ca-train: interrupted before training started; nothing to keep", file=sys.stderr)
        return cli.exit_code(cli.interrupt_signum(error))
    if result["interrupted"]:
        print(f"ca-train: {result['signal']} at {result['timesteps']} timesteps; checkpoint saved. "
              f"Continue with: ca-train --resume {result['run_dir']}", file=sys.stderr)
        return cli.exit_code(signal.Signals[result["signal"]])
    print(f"ca-train: {result['timesteps']} timesteps at {result['agent_steps_per_s']:,.0f} agent-steps/s; "
          f"model: {Path(result['run_dir']) / ('model.pt' if args.backend == 'torchrl' else 'model.zip')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
