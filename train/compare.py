"""``ca-compare``: what does the shield cost and buy a learned multi-agent policy?

Trains PPO policies with and without the shield over several seeds, evaluates every
condition on held-out starts, larger swarms and the paper's ring scenarios, and writes
a results folder. Reads top to bottom:

1. the conditions and evaluation sets (module constants), and the presets;
2. :func:`train_all` trains each distinct (training law, penalty) once per seed, reusing
   runs that already finished, so an interrupted comparison resumes where it stopped; a
   training is reused (or resumed) only when its ``config.json`` holds the same arguments
   (every :class:`train.train.TrainArgs` field but :data:`NOT_TRAINING_ARGS`): otherwise
   :func:`check_reuse` refuses before any work, and ``--force`` retrains;
3. :func:`evaluate_all` evaluates every (condition, seed) on every evaluation set (trainings and
   evaluations run in a local process pool, ``--jobs``, or with ``--ray ADDRESS`` as Ray tasks on a
   cluster, with the same outputs and the same reuse of finished work);
4. :func:`summarise` aggregates over seeds (mean and 95% confidence interval, Student t),
   and :func:`write_outputs` writes ``summary.json``, ``summary.md`` and the plots.

``summary.json`` schema::

    {
      "preset": str, "seeds": [int], "timesteps": int, "wall_time_s": float,
      "env_conditions": {field: value},  (the --env-conditions, {} without)
      "eval_sets": {name: {"description": str, "episodes": int, "max_steps": int}},
      "conditions": {
        name: {
          "train_law": str, "eval_law": str, "intervention_penalty": float,
          "training": {"agent_steps_per_s": STAT, "runs": [str]},
          "eval": {eval_set: {metric: STAT}}
        }
      }
    }
    STAT = {"mean": float | null, "ci95": float | null, "values": [float | null]}  (one value per seed)

Metrics are those of :func:`ca_env.episode.episode_metrics`: goals_reached, mean_time_to_goal (s),
mean_return, violations_per_1000_agent_steps, episodes_with_violation, min_separation (m),
intervention_rate, mean_correction (m/s^2), deadlocked.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ca_env.config import EnvConfig
from train import cli
from train.train import TRAIN_LAWS, TRAIN_SCENARIO_PARAMS, TrainArgs


@dataclass(frozen=True)
class Condition:
    """One arm of the comparison."""

    name: str
    train_law: str
    eval_law: str
    intervention_penalty: float = 0.0
    lagrangian: bool = False  # PPO-Lagrangian against --cost-limit (train/lagrangian.py)

    @property
    def training_key(self) -> str:
        """Folder name of the training this condition uses (shared by equal trainings)."""
        penalty = f"-penalty{self.intervention_penalty:g}" if self.intervention_penalty else ""
        return f"train-{self.train_law}{penalty}" + ("-lagrangian" if self.lagrangian else "")


#: Intervention penalty of the shield-aware condition, per m/s^2 of correction.
SHIELD_AWARE_PENALTY = 0.1
CONDITIONS = (
    Condition("unshielded", "none", "none"),
    Condition("shielded", "robust", "robust"),
    Condition("deploy-only", "none", "robust"),
    Condition("shield-aware", "robust", "robust", SHIELD_AWARE_PENALTY),
    Condition("paper-law", "many-vehicle", "many-vehicle"),
)
#: Further conditions, run when named in ``--conditions``: one per other law a training can
#: use (the peer filters ``cbf`` and ``orca``), trained and evaluated under that law.
EXTRA_CONDITIONS = (Condition("lagrangian", "none", "none", lagrangian=True),) + tuple(
    Condition(f"{law}-shielded", law, law) for law in TRAIN_LAWS if law not in {c.train_law for c in CONDITIONS})
#: Default limit of the lagrangian condition on the mean episode cost (steps below d_min per agent and episode).
COST_LIMIT = 1.0
ALL_CONDITIONS = {c.name: c for c in CONDITIONS + EXTRA_CONDITIONS}


@dataclass(frozen=True)
class EvalSet:
    """Starting conditions of one evaluation: scenario, N, params and episode length."""

    name: str
    scenario: str
    n_agents: int
    max_steps: int
    params: dict
    description: str
    episodes_scale: float = 1.0  # fraction of the preset's episode count (big swarms run fewer)

    def config(self, neighbors_observed: int, conditions: dict[str, Any] | None = None) -> EnvConfig:
        return EnvConfig(scenario=self.scenario, n_agents=self.n_agents, max_steps=self.max_steps,
                         neighbors_observed=neighbors_observed, scenario_params=self.params, **(conditions or {}))


EVAL_SETS = (
    EvalSet("antipodal-8", "antipodal", 8, 500, TRAIN_SCENARIO_PARAMS["antipodal"], "held-out starts of the training distribution"),
    EvalSet("random-8", "random", 8, 500, TRAIN_SCENARIO_PARAMS["random"], "held-out starts of the training distribution"),
    EvalSet("antipodal-32", "antipodal", 32, 1200, TRAIN_SCENARIO_PARAMS["antipodal"], "larger swarm than trained", 0.5),
    EvalSet("random-64", "random", 64, 1600, {}, "larger swarm than trained", 0.5),
    EvalSet("rings", "rings", 48, 1200, {}, "paper Fig. 8 (one goal for all)", 0.25),
    EvalSet("converging_ring", "converging_ring", 64, 1200, {}, "paper Fig. 10 (one goal for all)", 0.25),
)
METRICS = (
    "goals_reached", "mean_time_to_goal", "mean_return", "violations_per_1000_agent_steps",
    "episodes_with_violation", "min_separation", "intervention_rate", "mean_correction", "deadlocked",
)
#: Held-out evaluation seeds start here; training seeds are small integers.
EVAL_SEED_BASE = 10_000
#: The start on which every condition is drawn and plotted (antipodal N = 8).
SHOWCASE_SEED = 424_242

PRESETS = {
    "quick": {"seeds": [0], "timesteps": 80_000, "episodes": 2, "max_steps_scale": 0.4},
    "standard": {"seeds": [0, 1, 2], "timesteps": 1_000_000, "episodes": 8, "max_steps_scale": 1.0},
}


@dataclass
class CompareArgs:
    """Arguments of ``ca-compare``: each field is a flag (:mod:`train.cli`)."""

    out: str = cli.out_arg("results/compare", help="results folder")
    preset: str = cli.arg("quick", choices=sorted(PRESETS),
                          help="quick: a smoke run of a few minutes; standard: 3 seeds, long enough to compare")
    seed: int = cli.seed_arg(0, help="first training seed")
    seeds: int | None = cli.seeds_arg(None, help="override the preset's number of training seeds "
                                                 "(seed, seed + 1, ...)")
    timesteps: int | None = cli.arg(None, type=cli.positive_int, metavar="INT",
                                    help="override the preset's agent-steps per training")
    episodes: int | None = cli.arg(None, type=cli.positive_int, metavar="INT",
                                   help="override the preset's evaluation episodes per set")
    jobs: int = cli.jobs_arg(2, help="parallel processes")
    force: bool = cli.arg(False, help="retrain every condition, even where --out holds trainings (made with other "
                                      "arguments, or finished)")
    cost_limit: float = cli.arg(COST_LIMIT, type=cli.non_negative_float, metavar="C",
                                help="the lagrangian condition's limit on the mean episode cost (steps below d_min per "
                                     "agent and episode)")
    conditions: list[str] | None = cli.list_arg(None, item=str, what="condition names", choices=list(ALL_CONDITIONS),
                                                metavar="NAME", help="comma-separated conditions to run (default: "
                                                + ", ".join(c.name for c in CONDITIONS) + ")")
    env_conditions: str | None = cli.arg(None, metavar="PRESET|JSON",
                                         help="train and evaluate every condition under real-world conditions: a "
                                              "preset (starmac) or a JSON object of EnvConfig condition fields "
                                              "(ca_env.comms.CONDITION_PRESETS)")
    progress: bool = cli.progress_arg()
    ray: str | None = cli.arg(None, metavar="ADDRESS",
                              help="run every training and evaluation as a Ray task instead of the local process "
                                   "pool: ADDRESS of a running cluster (host:port, or 'auto' for the one started "
                                   "with `ray start`), or 'local' to start Ray on this machine; --out must then be "
                                   "on a filesystem every node sees. Needs the [ray] extra")

    def selected(self) -> tuple[Condition, ...]:
        """The conditions this run compares (``--conditions``, or the default five)."""
        return CONDITIONS if not self.conditions else tuple(ALL_CONDITIONS[name] for name in dict.fromkeys(self.conditions))

    def validate(self) -> None:
        """``ValueError`` naming the flag: a bad override, or an ``--out`` that cannot be a results folder."""
        for name in ("timesteps", "episodes", "seeds"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
                raise ValueError(f"argument {cli.field_flag(CompareArgs, name)}: must be an integer >= 1, got {value!r}")
        if self.preset not in PRESETS:
            raise ValueError(f"argument --preset: must be one of {sorted(PRESETS)}, got {self.preset!r}")
        self.env_fields()
        cli.check_output_dir(self.out, "--out")

    def env_fields(self) -> dict[str, Any]:
        """``--env-conditions`` as EnvConfig fields (``{}`` without; ``ValueError`` naming the flag)."""
        return cli.env_conditions(self.env_conditions, "--env-conditions")

    def settings(self) -> dict[str, Any]:
        """The preset with overrides applied."""
        settings = dict(PRESETS[self.preset])
        count = self.seeds if self.seeds is not None else len(settings["seeds"])
        settings["seeds"] = cli.seed_list(self.seed, count)
        if self.timesteps is not None:
            settings["timesteps"] = self.timesteps
        if self.episodes is not None:
            settings["episodes"] = self.episodes
        return settings


def build_parser() -> argparse.ArgumentParser:
    """The command line, generated from :class:`CompareArgs` by :mod:`train.cli`."""
    return cli.build_parser(CompareArgs, prog="ca-compare", description=__doc__.split("\n\n")[0])


def parse_args(argv: Sequence[str] | None = None) -> CompareArgs:
    """Parse the command line (bad values exit with code 2, naming the flag)."""
    return cli.parse_into(build_parser(), CompareArgs, argv)


# --- training -------------------------------------------------------------------------------------

def training_args(condition: Condition, seed: int, timesteps: int, out: Path, cost_limit: float = COST_LIMIT,
                  env_conditions: str | None = None) -> TrainArgs:
    return TrainArgs(
        run_dir=str(out / "runs" / f"{condition.training_key}-seed{seed}"), seed=seed, timesteps=timesteps,
        shield=condition.train_law, intervention_penalty=condition.intervention_penalty, progress=False, force=True,
        cost_limit=cost_limit if condition.lagrangian else None, env_conditions=env_conditions,
    )


#: TrainArgs fields that do not change what a training learns: a saved training is reused whatever they are.
NOT_TRAINING_ARGS = ("run_dir", "progress", "force", "resume", "checkpoint_every")


def _comparable(args: dict[str, Any]) -> dict[str, Any]:
    """TrainArgs as a dict of the fields that change the training, normalised as config.json stores them."""
    from train.train import _int_list

    out = {k: v for k, v in json.loads(json.dumps(args)).items() if k not in NOT_TRAINING_ARGS}
    if "n_agents" in out:
        try:
            out["n_agents"] = _int_list(out["n_agents"], "--n-agents", minimum=0)
        except (ValueError, TypeError):
            pass
    return out


def training_differences(args: TrainArgs) -> list[str] | None:
    """How the training saved in ``args.run_dir`` differs from ``args`` (``[]``: same configuration;
    ``None``: the folder holds no training). Each entry reads ``name saved -> wanted``."""
    from train.train import held_run_files

    run_dir = Path(args.run_dir)
    if not held_run_files(run_dir):
        return None
    try:
        saved = json.loads((run_dir / "config.json").read_text())["args"]
        if not isinstance(saved, dict):
            raise TypeError
    except (OSError, ValueError, KeyError, TypeError):
        return ["config.json missing or unreadable"]
    defaults = _comparable(asdict(TrainArgs()))
    saved = {**defaults, **_comparable(saved)}  # a field added since the run was made has its default
    wanted = _comparable(asdict(args))
    return [f"{key} {saved.get(key)!r} -> {wanted[key]!r}" for key in wanted if saved.get(key) != wanted[key]] + \
           [f"{key} {saved[key]!r} (unknown argument)" for key in saved if key not in wanted]


def check_reuse(args: CompareArgs, out: Path) -> None:
    """Before any work: every training already in ``out`` was made with the arguments this run would use.

    Raises:
        ValueError: naming ``--out``, the trainings and the differing arguments, and what to do.
    """
    if args.force:
        return
    problems = []
    for train_args in all_training_args(args, out):
        differences = training_differences(train_args)
        if differences:
            problems.append(f"{Path(train_args.run_dir).name} ({', '.join(differences)})")
    if problems:
        shown = "; ".join(problems[:3]) + (f"; and {len(problems) - 3} more" if len(problems) > 3 else "")
        raise ValueError(f"argument --out: {out} holds trainings made with other arguments, which would be reused as "
                         f"if they matched: {shown}. Use a new --out, or --force to retrain them")


def all_training_args(args: CompareArgs, out: Path) -> list[TrainArgs]:
    """The TrainArgs of every training of the comparison, in job order."""
    settings = args.settings()
    unique = {c.training_key: c for c in args.selected()}
    return [training_args(unique[key], seed, settings["timesteps"], out, args.cost_limit, args.env_conditions)
            for key in unique for seed in settings["seeds"]]


def _train_one(job: tuple[TrainArgs, bool]) -> dict[str, Any]:
    from train.train import train

    args, force = job if isinstance(job, tuple) else (job, False)
    done = Path(args.run_dir) / "model.zip"
    info = Path(args.run_dir) / "train_result.json"
    same = training_differences(args) == []
    if not force and same and done.is_file() and info.is_file():
        return json.loads(info.read_text())  # finished earlier with the same arguments: reuse
    if not force and same and (Path(args.run_dir) / "checkpoint.zip").is_file():
        args = replace(args, resume=args.run_dir, force=False)
    result = train(args)
    if not result["interrupted"]:
        cli.atomic_write_text(info, json.dumps(result))
    return result


def _run_parallel(function, jobs: list, workers: int, progress: bool, desc: str, ray_address: str | None = None) -> list:
    from tqdm.auto import tqdm

    results: list = [None] * len(jobs)
    bar = tqdm(total=len(jobs), desc=desc, disable=not progress)
    try:
        if ray_address is not None:
            results = _run_ray(function, jobs, ray_address, bar)
        elif workers == 1:
            for k, job in enumerate(jobs):
                results[k] = function(job)
                bar.update()
        else:
            with ProcessPoolExecutor(max_workers=workers, initializer=_worker_signals) as pool:
                futures = {pool.submit(function, job): k for k, job in enumerate(jobs)}
                from concurrent.futures import as_completed

                try:
                    for future in as_completed(futures):
                        results[futures[future]] = future.result()
                        bar.update()
                except KeyboardInterrupt:
                    for future in futures:
                        future.cancel()
                    _stop_workers(pool)
                    raise
    finally:
        bar.close()
    return results


def connect_ray(address: str):
    """``ray``, initialised: joined to the cluster at ``address`` (``auto``: the running one) or, for
    ``local``, a Ray instance started here; a session already initialised in this process is used as it is.

    Raises:
        ModuleNotFoundError: Ray is not installed (the message names the extra).
        ConnectionError: no cluster at ``address``.
    """
    from train.rllib import require_ray

    ray = require_ray()
    if not ray.is_initialized():
        if address == "local":
            ray.init(include_dashboard=False, log_to_driver=False, configure_logging=False)
        else:
            ray.init(address=address, log_to_driver=False, configure_logging=False)
    return ray


def _run_ray(function, jobs: list, address: str, bar) -> list:
    """``function(job)`` for every job as a Ray task (one CPU each), results in job order. An interrupt
    cancels the tasks (a training task saves its checkpoint, as it does on Ctrl-C) and is raised again."""
    ray = connect_ray(address)
    task = ray.remote(num_cpus=1, max_retries=0)(function)
    refs = [task.remote(job) for job in jobs]
    where = {ref: k for k, ref in enumerate(refs)}
    results: list = [None] * len(jobs)
    pending = list(refs)
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                results[where[ref]] = ray.get(ref)
                bar.update()
    except KeyboardInterrupt:
        for ref in pending:
            ray.cancel(ref)
        raise
    return results


def _worker_signals() -> None:
    """Workers leave Ctrl-C to the parent, which sends them SIGTERM (a training then saves its checkpoint,
    as :func:`train.train.train` handles both signals itself; anything else stops)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """After an interrupt: cancel the queued jobs and SIGTERM the workers until all have stopped (a
    worker saving a checkpoint ignores the signal until its save is done; a job already handed to a
    worker is stopped the same way, not run to the end)."""
    import os
    import signal

    for s in (signal.SIGINT, signal.SIGTERM):  # we are stopping already; the caller restores its handlers
        signal.signal(s, signal.SIG_IGN)
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    while True:
        alive = [process for process in processes if process.is_alive()]
        if not alive:
            return
        for process in alive:
            try:
                os.kill(process.pid, signal.SIGTERM)
            except OSError:
                pass
        time.sleep(0.5)


def train_all(args: CompareArgs, out: Path) -> dict[tuple[str, int], dict[str, Any]]:
    """Train each distinct (law, penalty) once per seed; returns ``{(training_key, seed): result}``."""
    check_reuse(args, out)
    settings = args.settings()
    unique = {c.training_key: c for c in args.selected()}
    jobs = [(key, seed) for key in unique for seed in settings["seeds"]]
    train_args = [(a, args.force) for a in all_training_args(args, out)]
    results = _run_parallel(_train_one, train_args, args.jobs, args.progress, "training", args.ray)
    for result in results:
        if result["interrupted"]:
            import signal

            raise cli.Interrupted(signal.Signals[result.get("signal") or "SIGINT"])
    return dict(zip(jobs, results))


# --- evaluation -----------------------------------------------------------------------------------

def _evaluate_one(job: tuple) -> dict[str, dict[str, Any]]:
    import torch

    from agents import SB3Policy
    from train.rollout import rollout

    torch.set_num_threads(1)
    model_path, eval_law, episodes, max_steps_scale, neighbors, conditions = job
    policy = SB3Policy(model_path)
    metrics = {}
    for k, eval_set in enumerate(EVAL_SETS):
        count = max(1, int(round(episodes * eval_set.episodes_scale)))
        config = eval_set.config(neighbors, conditions).replace(max_steps=max(50, int(eval_set.max_steps * max_steps_scale)))
        seeds = [EVAL_SEED_BASE + 100 * k + e for e in range(count)]
        metrics[eval_set.name] = rollout(config, policy, seeds, law=eval_law).metrics
    return metrics


def evaluate_all(args: CompareArgs, out: Path, trained: dict) -> dict[tuple[str, int], dict]:
    """Metrics of every (condition, seed) on every evaluation set."""
    settings = args.settings()
    jobs, keys = [], []
    for condition in args.selected():
        for seed in settings["seeds"]:
            run = Path(trained[(condition.training_key, seed)]["run_dir"])
            jobs.append((str(run / "model.zip"), condition.eval_law, settings["episodes"], settings["max_steps_scale"],
                         TrainArgs().neighbors_observed, args.env_fields()))
            keys.append((condition.name, seed))
    return dict(zip(keys, _run_parallel(_evaluate_one, jobs, args.jobs, args.progress, "evaluation", args.ray)))


# --- aggregation ----------------------------------------------------------------------------------

#: Two-sided 95 % Student t quantiles by degrees of freedom (to 30; beyond, the normal's 1.96, at most 4 % short).
T_95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262, 10: 2.228,
        11: 2.201, 12: 2.179, 13: 2.160, 14: 2.145, 15: 2.131, 16: 2.120, 17: 2.110, 18: 2.101, 19: 2.093,
        20: 2.086, 21: 2.080, 22: 2.074, 23: 2.069, 24: 2.064, 25: 2.060, 26: 2.056, 27: 2.052, 28: 2.048,
        29: 2.045, 30: 2.042}


def stat(values: Sequence[float | None]) -> dict[str, Any]:
    """Mean and 95% CI half-width (Student t over seeds) of the non-missing values."""
    present = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    if not present:
        return {"mean": None, "ci95": None, "values": list(values)}
    mean = float(np.mean(present))
    n = len(present)
    ci = float(T_95.get(n - 1, 1.96) * np.std(present, ddof=1) / math.sqrt(n)) if n > 1 else None
    return {"mean": mean, "ci95": ci, "values": [None if v is None else float(v) for v in values]}


def summarise(args: CompareArgs, trained: dict, evaluated: dict, wall_time: float) -> dict[str, Any]:
    settings = args.settings()
    seeds = settings["seeds"]
    summary = {
        "preset": args.preset, "seeds": seeds, "timesteps": settings["timesteps"], "wall_time_s": wall_time,
        "env_conditions": args.env_fields(),
        "eval_sets": {
            s.name: {"description": s.description, "episodes": max(1, int(round(settings["episodes"] * s.episodes_scale))),
                     "max_steps": max(50, int(s.max_steps * settings["max_steps_scale"]))}
            for s in EVAL_SETS
        },
        "conditions": {},
    }
    for c in args.selected():
        runs = [trained[(c.training_key, seed)] for seed in seeds]
        summary["conditions"][c.name] = {
            "train_law": c.train_law, "eval_law": c.eval_law, "intervention_penalty": c.intervention_penalty,
            "training": {"agent_steps_per_s": stat([r["agent_steps_per_s"] for r in runs]), "runs": [r["run_dir"] for r in runs]},
            "eval": {
                s.name: {m: stat([evaluated[(c.name, seed)][s.name][m] for seed in seeds]) for m in METRICS}
                for s in EVAL_SETS
            },
        }
    return summary


# --- outputs --------------------------------------------------------------------------------------

def _cell(entry: dict[str, Any], digits: int = 2) -> str:
    if entry["mean"] is None:
        return "n/a"
    text = f"{entry['mean']:.{digits}f}"
    return text + (f" ± {entry['ci95']:.{digits}f}" if entry["ci95"] is not None else "")


TABLE_METRICS = (
    ("goals_reached", "goals", 2), ("mean_time_to_goal", "time to goal (s)", 1), ("mean_return", "return", 1),
    ("violations_per_1000_agent_steps", "viol./1000", 2), ("episodes_with_violation", "ep. w/ viol.", 2),
    ("min_separation", "min sep. (m)", 2), ("intervention_rate", "interv. rate", 3), ("mean_correction", "corr. (m/s²)", 3),
)


def markdown(summary: dict[str, Any]) -> str:
    lines = [
        f"# Shield comparison ({summary['preset']} preset)", "",
        f"Seeds {summary['seeds']}, {summary['timesteps']:,} agent-steps of PPO per training, "
        f"wall time {summary['wall_time_s'] / 60:.1f} min. Cells: mean ± 95% CI over training seeds.", "",
        *([f"Trained and evaluated under the real-world conditions {summary['env_conditions']} (EnvConfig fields; "
           "each vehicle's shield sees only its received view).", ""] if summary.get("env_conditions") else []),
        "| condition | train law | eval law | penalty | training agent-steps/s |", "|---|---|---|---|---|",
    ]
    for name, c in summary["conditions"].items():
        lines.append(f"| {name} | {c['train_law']} | {c['eval_law']} | {c['intervention_penalty']:g} | "
                     f"{_cell(c['training']['agent_steps_per_s'], 0)} |")
    for set_name, info in summary["eval_sets"].items():
        lines += ["", f"## {set_name}: {info['description']} ({info['episodes']} episodes per seed, {info['max_steps']} steps)", "",
                  "| condition | " + " | ".join(label for _, label, _ in TABLE_METRICS) + " |",
                  "|---|" + "---|" * len(TABLE_METRICS)]
        for name, c in summary["conditions"].items():
            row = c["eval"][set_name]
            lines.append(f"| {name} | " + " | ".join(_cell(row[m], d) for m, _, d in TABLE_METRICS) + " |")
    return "\n".join(lines) + "\n"


def plot_bars(summary: dict[str, Any], out: Path) -> list[Path]:
    """One grouped bar chart per metric: evaluation sets on x, a bar per condition, 95% CIs."""
    from matplotlib.figure import Figure

    paths = []
    names = list(summary["conditions"])
    sets = list(summary["eval_sets"])
    width = 0.8 / len(names)
    for metric, label, _ in TABLE_METRICS:
        figure = Figure(figsize=(9, 3.6), dpi=100)
        axes = figure.subplots()
        for k, name in enumerate(names):
            entries = [summary["conditions"][name]["eval"][s][metric] for s in sets]
            means = [e["mean"] if e["mean"] is not None else np.nan for e in entries]
            errors = [e["ci95"] if e["ci95"] is not None else 0.0 for e in entries]
            axes.bar(np.arange(len(sets)) + (k - (len(names) - 1) / 2) * width, means, width, yerr=errors, capsize=2, label=name)
        axes.set_xticks(np.arange(len(sets)), sets, fontsize=8)
        axes.set_ylabel(label)
        axes.set_title(f"{label} by condition (mean ± 95% CI over seeds)", fontsize=10)
        axes.legend(fontsize=7, ncol=len(names))
        axes.grid(axis="y", alpha=0.3)
        figure.tight_layout()
        path = out / f"bar_{metric}.png"
        figure.savefig(path)
        paths.append(path)
    return paths


def plot_learning_curves(summary: dict[str, Any], out: Path) -> Path:
    """Return and violations per 1000 agent-steps against timesteps, per training."""
    import csv

    from matplotlib.figure import Figure

    figure = Figure(figsize=(10, 3.8), dpi=100)
    ax_return, ax_violations = figure.subplots(1, 2)
    seen = set()
    for name, condition in summary["conditions"].items():
        key = (condition["train_law"], condition["intervention_penalty"])
        if key in seen:
            continue  # deploy-only shares the unshielded training
        seen.add(key)
        label = name if name != "unshielded" else "unshielded / deploy-only"
        color = None
        for k, run in enumerate(condition["training"]["runs"]):
            path = Path(run) / "metrics.csv"
            if not path.is_file():
                continue
            with path.open() as handle:
                rows = [r for r in csv.DictReader(handle) if r["ep_return_mean"] not in ("", "nan")]
            if not rows:
                continue
            steps = [float(r["timesteps"]) for r in rows]
            (line,) = ax_return.plot(steps, [float(r["ep_return_mean"]) for r in rows], color=color, lw=1,
                                     label=label if k == 0 else None)
            color = line.get_color()
            ax_violations.plot(steps, [float(r["violations_per_1000_agent_steps"]) for r in rows], color=color, lw=1)
    if not ax_return.lines:
        for axes in (ax_return, ax_violations):
            axes.text(0.5, 0.5, "no training episode finished yet\n(budget shorter than one episode)", ha="center",
                      va="center", transform=axes.transAxes)
    ax_return.set(xlabel="timesteps (agent-steps)", ylabel="episode return (per agent)", title="learning curves: return")
    ax_violations.set(xlabel="timesteps (agent-steps)", ylabel="violations / 1000 agent-steps", title="training violations")
    for axes in (ax_return, ax_violations):
        axes.grid(alpha=0.3)
    if ax_return.lines:
        ax_return.legend(fontsize=7)
    figure.tight_layout()
    path = out / "learning_curves.png"
    figure.savefig(path)
    return path


def showcase(summary: dict[str, Any], out: Path, progress: bool) -> list[Path]:
    """Separation-against-time plot and GIF of each condition on one antipodal N = 8 start.

    Both are drawn from the one recorded, measured episode of each condition.
    """
    from agents import SB3Policy
    from ca_env.rendering import plot_separation, save_episode_gif
    from train.rollout import rollout

    eval_set = EVAL_SETS[0]
    config = eval_set.config(TrainArgs().neighbors_observed, summary.get("env_conditions"))
    paths = []
    for name, condition in summary["conditions"].items():
        model = Path(condition["training"]["runs"][0]) / "model.zip"
        result = rollout(config, SB3Policy(model), [SHOWCASE_SEED], law=condition["eval_law"], record=True)
        times, distances = result.record.pair_distances(0)
        path = out / f"separation_{name}.png"
        plot_separation(times, distances, config.d_min, path,
                        title=f"{name}: antipodal N=8, seed {SHOWCASE_SEED} (training seed {summary['seeds'][0]})")
        paths.append(path)
        gif = out / f"episode_{name}.gif"
        save_episode_gif(result.record, config, gif, max_frames=200, frame_every=3,
                         title=f"{name} ({condition['eval_law']})")
        paths.append(gif)
    return paths


def write_outputs(summary: dict[str, Any], out: Path, progress: bool = True, start: float | None = None) -> str:
    """Plots and GIFs first, then ``summary.json`` and ``summary.md`` with the total wall time."""
    plot_bars(summary, out)
    plot_learning_curves(summary, out)
    showcase(summary, out, progress)
    if start is not None:
        summary["wall_time_s"] = time.perf_counter() - start
    cli.atomic_write_text(out / "summary.json", json.dumps(summary, indent=2))
    table = markdown(summary)
    cli.atomic_write_text(out / "summary.md", table)
    return table


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``ca-compare``. Exit codes: 0 done, 2 bad arguments or an ``--out`` holding other
    trainings, 130 interrupted by SIGINT (Ctrl-C), 143 by SIGTERM; interrupted trainings keep a checkpoint."""
    parser = build_parser()
    args = cli.parse_into(parser, CompareArgs, argv)
    if args.ray is not None:  # Ray workers need not share this process's working directory
        args = replace(args, out=str(Path(args.out).resolve()))
    out = Path(args.out)
    try:
        check_reuse(args, out)
        if args.ray is not None:
            connect_ray(args.ray)
        out.mkdir(parents=True, exist_ok=True)
    except (ValueError, OSError, ImportError) as error:  # ConnectionError is an OSError
        parser.error(str(error))
    start = time.perf_counter()
    try:
        with cli.SignalGuard("ca-compare"):
            trained = train_all(args, out)
            evaluated = evaluate_all(args, out, trained)
    except KeyboardInterrupt as error:
        print(f"ca-compare: interrupted; finished trainings are kept under {out / 'runs'} and are reused "
              "when the same command runs again", file=sys.stderr)
        return cli.exit_code(cli.interrupt_signum(error))
    summary = summarise(args, trained, evaluated, time.perf_counter() - start)
    table = write_outputs(summary, out, args.progress, start)
    print(table)
    print(f"ca-compare: results in {out} ({summary['wall_time_s'] / 60:.1f} min)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
