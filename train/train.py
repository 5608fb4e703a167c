"""``ca-train``: PPO with one policy shared by every vehicle, optionally shielded.

Reads top to bottom, like cleanrl: :class:`TrainArgs` is the command line; the script
builds a scenario mix through our SB3 adapter (the shield runs inside its batched path),
trains stable-baselines3 PPO, and writes a run folder:

* ``model.zip``: the final model (``ca-eval --policy RUN/model.zip`` evaluates it);
* ``config.json``: every argument, the environment configs, package versions, git commit;
* ``metrics.csv``: one row per PPO rollout (return, goals reached, violations per 1000
  agent-steps, shield intervention rate, throughput), also logged to ``tb/`` (TensorBoard);
* ``checkpoint.zip`` + ``checkpoint.json`` after Ctrl-C, which ``--resume RUN`` continues.

Timesteps are agent-steps: one row of the VecEnv is one (swarm copy, vehicle) pair.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import platform
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ca_env.config import EnvConfig
from ca_env.scenarios import SCENARIOS
from train import cli
from train.cli import arg

TRAIN_LAWS = ("none", "many-vehicle", "robust")
#: Randomised starts of the training distribution (and of its held-out evaluation).
TRAIN_SCENARIO_PARAMS = {
    "random": {},
    "antipodal": {"jitter": 0.5, "angle_offset": None},
}
METRIC_COLUMNS = (
    "timesteps", "wall_time_s", "agent_steps_per_s", "episodes", "ep_return_mean", "goals_reached",
    "violations_per_1000_agent_steps", "episodes_with_violation", "min_separation", "intervention_rate", "mean_correction",
)


@dataclass
class TrainArgs:
    """Arguments of ``ca-train``: each field is a flag (:mod:`train.cli`), its help text in the field's metadata."""

    run_dir: str = cli.out_arg("runs/ppo", help="run folder (created; an existing model there is not overwritten "
                                                "without --force)")
    seed: int = cli.seed_arg(0, help="seeds PPO, torch and every environment copy")
    timesteps: int = arg(300_000, help="agent-steps of training")
    shield: str = cli.shield_arg("none", choices=TRAIN_LAWS, help="shield law applied during training")
    intervention_penalty: float = arg(0.0, metavar="LAMBDA",
                                      help="LAMBDA: reward -= LAMBDA * |applied - proposed| (m/s^2)")
    scenarios: str = arg("random,antipodal", help="comma-separated training mix")
    n_agents: list[int] = cli.n_agents_arg([4, 6, 8], help="comma-separated swarm sizes of the mix")
    n_envs: int = arg(2, help="swarm copies per (scenario, N) entry of the mix")
    max_steps: int = arg(500, help="episode length, steps")
    neighbors_observed: int = arg(4, help="K of the observation")
    penalty_separation: float = arg(0.25, help="EnvConfig.penalty_separation used for training "
                                               "(reward per step below d_min)")
    learning_rate: float = arg(5e-4, help="PPO learning rate")
    n_steps: int = arg(128, help="PPO rollout length per row")
    batch_size: int = arg(1152, help="PPO minibatch size")
    n_epochs: int = arg(10, help="PPO epochs per rollout")
    gamma: float = arg(0.99, help="discount factor")
    gae_lambda: float = arg(0.95, help="GAE lambda")
    clip_range: float = arg(0.2, help="PPO clip range")
    ent_coef: float = arg(0.0, help="entropy coefficient")
    net_arch: str = arg("64,64", help="hidden layer sizes of the policy and value networks")
    log_std_init: float = arg(-0.5, help="initial log standard deviation of the Gaussian policy")
    torch_threads: int = arg(1, help="torch CPU threads (1 keeps runs reproducible and leaves a core to the env)")
    resume: str | None = arg(None, metavar="RUN", help="continue the interrupted run in this folder "
                                                       "(its own arguments are used)")
    force: bool = arg(False, help="overwrite an existing run folder")
    progress: bool = cli.progress_arg()

    def validate(self) -> None:
        """Raise ``ValueError`` naming the flag for a bad value."""
        positive = ("timesteps", "n_envs", "max_steps", "n_steps", "batch_size", "n_epochs", "torch_threads")
        for name in positive:
            if getattr(self, name) < 1:
                raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(self, name)}")
        if self.shield not in TRAIN_LAWS:
            raise ValueError(f"--shield must be one of {list(TRAIN_LAWS)}, got {self.shield!r}")
        if not (math.isfinite(self.intervention_penalty) and self.intervention_penalty >= 0):
            raise ValueError(f"--intervention-penalty must be a finite number >= 0, got {self.intervention_penalty}")
        if self.intervention_penalty > 0 and self.shield == "none":
            raise ValueError("--intervention-penalty needs a shield (--shield robust or many-vehicle)")
        for name in ("learning_rate", "clip_range"):
            if not getattr(self, name) > 0:
                raise ValueError(f"--{name.replace('_', '-')} must be > 0")
        if not (0 < self.gamma <= 1 and 0 < self.gae_lambda <= 1):
            raise ValueError("--gamma and --gae-lambda must lie in (0, 1]")
        self.mix()
        self.layers()

    def mix(self) -> list[tuple[str, int]]:
        """The ``(scenario, N)`` entries of the training mix."""
        names = [s.strip() for s in self.scenarios.split(",") if s.strip()]
        unknown = [s for s in names if s not in SCENARIOS]
        if not names or unknown:
            raise ValueError(f"--scenarios: unknown scenario(s) {unknown}; choose from {sorted(SCENARIOS)}")
        sizes = _int_list(self.n_agents, "--n-agents", minimum=2)
        return [(s, n) for s in names for n in sizes]

    def layers(self) -> list[int]:
        return _int_list(self.net_arch, "--net-arch", minimum=1)

    def env_configs(self) -> list[EnvConfig]:
        """One :class:`EnvConfig` per entry of the mix (raises ``ValueError`` naming the field)."""
        return [
            EnvConfig(
                scenario=s, n_agents=n, max_steps=self.max_steps, neighbors_observed=self.neighbors_observed,
                penalty_separation=self.penalty_separation, scenario_params=TRAIN_SCENARIO_PARAMS.get(s, {}),
            )
            for s, n in self.mix()
        ]


def _int_list(values: str | Sequence[int], flag: str, minimum: int) -> list[int]:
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
        SwarmVecEnv(config, args.n_envs, shield=None if args.shield == "none" else Shield.for_config(args.shield, config),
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
        },
        "git_commit": commit,
    }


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

    def start(self, model) -> None:
        new = not self.path.exists()
        self.file = self.path.open("a", newline="")
        self.writer = csv.DictWriter(self.file, fieldnames=METRIC_COLUMNS)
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


# --- training ------------------------------------------------------------------------------------

def load_checkpoint(run_dir: Path, env):
    """The PPO model of an interrupted run, with ``num_timesteps`` as saved."""
    from stable_baselines3 import PPO

    checkpoint = run_dir / "checkpoint.zip"
    if not checkpoint.is_file():
        raise FileNotFoundError(f"no checkpoint to resume in {run_dir} (expected {checkpoint})")
    try:
        return PPO.load(str(checkpoint), env=env, device="cpu")
    except Exception as error:  # a truncated or foreign zip raises many types
        raise ValueError(f"checkpoint {checkpoint} is corrupt or not a PPO model: {error}") from error


def train(args: TrainArgs) -> dict[str, Any]:
    """Train (or resume) a run; returns ``{"run_dir", "timesteps", "interrupted", "agent_steps_per_s"}``.

    Raises:
        FileExistsError: the run folder already holds a model and ``force`` is off.
        KeyboardInterrupt: never; an interrupt saves a checkpoint and returns ``interrupted=True``.
    """
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(args.torch_threads)
    run_dir = Path(args.run_dir)
    resuming = args.resume is not None
    if not resuming:
        if (run_dir / "model.zip").exists() or (run_dir / "checkpoint.zip").exists():
            if not args.force:
                raise FileExistsError(f"{run_dir} already holds a run; pass --force to overwrite or --resume {run_dir}")
            for name in ("model.zip", "checkpoint.zip", "checkpoint.json", "metrics.csv"):
                (run_dir / name).unlink(missing_ok=True)
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "config.json").write_text(json.dumps(run_metadata(args), indent=2))
    env = make_vec_env(args, seed_offset=0)
    if resuming:
        model = load_checkpoint(run_dir, env)
        env.seed(args.seed * 100_000 + 7)  # a resumed run starts fresh episodes
    else:
        model = PPO(
            "MlpPolicy", env, learning_rate=args.learning_rate, n_steps=args.n_steps, batch_size=args.batch_size,
            n_epochs=args.n_epochs, gamma=args.gamma, gae_lambda=args.gae_lambda, clip_range=args.clip_range,
            ent_coef=args.ent_coef, policy_kwargs={"net_arch": args.layers(), "log_std_init": args.log_std_init}, seed=args.seed, device="cpu",
            tensorboard_log=str(run_dir / "tb"), verbose=0,
        )
    logger = MetricsLogger(run_dir / "metrics.csv", args.timesteps, args.progress)
    remaining = args.timesteps - model.num_timesteps
    interrupted = False
    start = time.perf_counter()
    steps0 = model.num_timesteps
    try:
        if remaining > 0:
            model.learn(total_timesteps=remaining, callback=logger.callback, reset_num_timesteps=not resuming,
                        tb_log_name="ppo")
    except KeyboardInterrupt:
        interrupted = True
    finally:
        logger.close()
    rate = (model.num_timesteps - steps0) / max(time.perf_counter() - start, 1e-9)
    if interrupted:
        model.save(str(run_dir / "checkpoint.zip"))
        (run_dir / "checkpoint.json").write_text(json.dumps({"timesteps": model.num_timesteps, "target": args.timesteps}))
    else:
        model.save(str(run_dir / "model.zip"))
        for name in ("checkpoint.zip", "checkpoint.json"):
            (run_dir / name).unlink(missing_ok=True)
    env.close()
    return {"run_dir": str(run_dir), "timesteps": int(model.num_timesteps), "interrupted": interrupted, "agent_steps_per_s": rate}


def resume_args(run_dir: str, progress: bool = True) -> TrainArgs:
    """The arguments an interrupted run was started with, set to resume it."""
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"--resume: {run_dir} has no config.json; is it a ca-train run folder?")
    try:
        saved = json.loads(path.read_text())["args"]
    except (json.JSONDecodeError, KeyError, TypeError) as error:
        raise ValueError(f"--resume: {path} is not a valid ca-train config ({error})") from None
    saved.update(resume=run_dir, run_dir=run_dir, progress=progress)
    return TrainArgs(**saved)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        if args.resume is not None:
            args = resume_args(args.resume, args.progress)
        result = train(args)
    except (FileExistsError, FileNotFoundError, ValueError) as error:
        print(f"ca-train: error: {error}", file=sys.stderr)
        return 2
    if result["interrupted"]:
        print(f"ca-train: interrupted at {result['timesteps']} timesteps; checkpoint saved. "
              f"Continue with: ca-train --resume {result['run_dir']}", file=sys.stderr)
        return 130
    print(f"ca-train: {result['timesteps']} timesteps at {result['agent_steps_per_s']:,.0f} agent-steps/s; "
          f"model: {Path(result['run_dir']) / 'model.zip'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
