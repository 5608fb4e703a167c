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
3. :func:`evaluate_all` evaluates every (condition, seed) on every evaluation set, one
   :class:`train.grid.Cell` each (:func:`evaluation_grid`) run by :func:`train.grid.run_grid` (trainings and
   evaluations run through :func:`train.executor.run_jobs`: a local process pool, ``--jobs``, or with
   ``--ray ADDRESS`` as Ray tasks on a cluster, with the same outputs and the same reuse of finished work);
4. :func:`summarise` aggregates over seeds (mean and 95% confidence interval, Student t:
   :mod:`train.statistics`),
   and :func:`write_outputs` writes ``summary.json``, ``summary.md`` and the plots (among them
   ``return_cost.png``, :func:`return_cost_figure`: each arm's mean return against its mean cost).

``summary.json`` schema::

    {
      "preset": str, "task": "goal" | "search", "seeds": [int], "timesteps": int, "wall_time_s": float,
      "env_conditions": {field: value},  (the --conditions link, {} without)
      "ppo_shape": "default" | "fast" | "tiny",  (the --ppo-shape, or the preset's)
      "shield_options": {name: value},  (the --shield-option options of the robust law, {} without)
      "dim": 2 | 3,  (the --dim: EnvConfig.dim of every training and evaluation; absent from older files: 2)
      "arms_left_out": {arm: str},  (the preset's arms --dim leaves out, each with why: {} at dim 2 or with --arms)
      "task_params": {name: value},  (search task only: the --task-params)
      "eval_sets": {name: {"description": str, "episodes": int, "max_steps": int, "dt": float (search only)}},
      "conditions": {
        name: {
          "train_law": str | null, "eval_law": str, "intervention_penalty": float,
          "algo": str, "backend": str,  (trained conditions: ca-train's --algo and --backend; absent from older files)
          "training": {"agent_steps_per_s": STAT, "runs": [str]} | null,  (null: scripted)
          "eval": {eval_set: {metric: STAT}},
          search task only:
          "scripted": str,  (scripted conditions only: the agents.make_policy name)
          "ci_over": "training seeds" | "episodes",
          "entropy": {eval_set: {"mean": [float], "ci95": [float] | null}}  (team entropy, nats, at t = k dt)
        }
      },
      "provenance": {"command": str, "commit": str, "date": str, "machine": {...}, "versions": {...}}
                    (train.provenance.provenance: what made the file; summary.md starts with it)
      "merged_runs": [{"provenance": {...}, "wall_time_s": float, "arms": [str],
                       "controls": {arm: {"cells": int, "differences": [str]}}, "learning_curves": str, ...}]
                    (only in a page of several runs: merge_summaries, python -m train.compare_merge)
    }
    STAT = {"mean": float | null, "ci95": float | null, "values": [float | null]}
           (one value per training seed; for a scripted condition, one per evaluation episode)

Metrics are those of :func:`ca_env.episode.episode_metrics`: goals_reached, mean_time_to_goal (s),
mean_return, violations_per_1000_agent_steps, episodes_with_violation, min_separation (m),
intervention_rate, mean_correction (m/s^2), deadlocked. With ``--dim 3`` every training and evaluation flies in
space (:data:`EVAL_SETS_3D`, the same names built in 3-D); an arm named in ``--arms`` whose law, task or backend is
planar exits 2 before any training, and the preset's own such arms are left out (``arms_left_out``). The search
task (``--task search``, issue 12)
has its own evaluation sets (:data:`SEARCH_EVAL_SETS`) and metrics (:data:`SEARCH_METRICS`: localised,
time_to_localise (s), localisation_error (m), final_entropy and entropy_decrease (nats), and the
safety ones; no goal metrics), adds the scripted baselines :data:`SEARCH_BASELINES` (``agents.InfoSeeker``
without and with the robust shield) and writes ``entropy.png``, the entropy against time per condition.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ca_env.config import DIMS, EnvConfig
from train import cli
from train.executor import connect_ray, run_jobs
from train.grid import Cell, Grid, rollout_cell, run_grid
from train.provenance import markdown_header, provenance as made_by, short_commit
from train.seeds import checked_seeds
from train.statistics import stat, trace_stat
from train.train import (BACKEND_ALGOS, COST_LIMIT as TRAIN_COST_LIMIT, FAST_SHAPE, LAGRANGIAN_ALGOS, TRAIN_LAWS,
                         TRAIN_SCENARIO_PARAMS, TrainArgs)


@dataclass(frozen=True)
class Condition:
    """One arm of the comparison."""

    name: str
    train_law: str
    eval_law: str
    intervention_penalty: float = 0.0
    lagrangian: bool = False  # PPO-Lagrangian against --cost-limit (train/lagrangian.py)
    scripted: str | None = None  # a scripted policy (agents.make_policy name) instead of a training
    task: str | None = None  # the only task the condition runs on (None: any)
    algo: str = "ppo"  # ca-train's --algo of its training (ppo-lagrangian where ``lagrangian``)

    @property
    def training_algo(self) -> str:
        """ca-train's ``--algo`` of the condition's training (:data:`train.train.ALGOS`)."""
        return "ppo-lagrangian" if self.lagrangian else self.algo

    @property
    def training_key(self) -> str | None:
        """Folder name of the training this condition uses (shared by equal trainings; None if scripted)."""
        if self.scripted is not None:
            return None
        penalty = f"-penalty{self.intervention_penalty:g}" if self.intervention_penalty else ""
        algo = "" if self.algo == "ppo" else f"-{self.algo}"
        return f"train-{self.train_law}{penalty}" + ("-lagrangian" if self.lagrangian else "") + algo


#: Intervention penalty of the shield-aware condition, per m/s^2 of correction.
SHIELD_AWARE_PENALTY = 0.1
CONDITIONS = (
    Condition("unshielded", "none", "none"),
    Condition("shielded", "robust", "robust"),
    Condition("deploy-only", "none", "robust"),
    Condition("shield-aware", "robust", "robust", SHIELD_AWARE_PENALTY),
    Condition("paper-law", "many-vehicle", "many-vehicle"),
)
#: Further arms, run when named in ``--arms``: one per other law a training can
#: use (the peer filters ``cbf`` and ``orca``), trained and evaluated under that law.
#: The MAPPO arms (ca-train --backend torchrl, train/mappo.py): MAPPO unshielded and under the robust shield, and
#: MAPPO-L (a centralised cost critic and ppo-lagrangian's PID multiplier, against --cost-limit).
MAPPO_CONDITIONS = (Condition("mappo", "none", "none", algo="mappo"),
                    Condition("mappo-shielded", "robust", "robust", algo="mappo"),
                    Condition("mappo-lagrangian", "none", "none", algo="mappo-lagrangian"))
EXTRA_CONDITIONS = (Condition("ppo-lagrangian", "none", "none", lagrangian=True),
                    Condition("lagrangian", "none", "none", lagrangian=True)) + MAPPO_CONDITIONS + tuple(
    # lagrangian: the former name of ppo-lagrangian
    Condition(f"{law}-shielded", law, law) for law in TRAIN_LAWS if law not in {c.train_law for c in CONDITIONS})
#: Scripted baselines of the search task (issue 12): the paper's information seeker without and with
#: the robust shield (``agents.InfoSeeker``); they need no training and run by default with ``--task search``.
SEARCH_BASELINES = (
    Condition("info-seeker", "none", "none", scripted="info", task="search"),
    Condition("info-seeker-shielded", "none", "robust", scripted="info", task="search"),
)
#: Default limit of the lagrangian condition on the mean episode cost (steps below d_min per agent and episode).
COST_LIMIT = TRAIN_COST_LIMIT  # ca-train's default (docs/lagrangian.md)
ALL_CONDITIONS = {c.name: c for c in CONDITIONS + EXTRA_CONDITIONS + SEARCH_BASELINES}
#: Tasks ``ca-compare`` runs (``EnvConfig.task``).
TASKS = ("goal", "search")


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
    task: str = "goal"  # EnvConfig.task

    def config(self, neighbors_observed: int, conditions: dict[str, Any] | None = None,
               task_params: dict[str, Any] | None = None, dim: int = 2) -> EnvConfig:
        """The set's :class:`EnvConfig`; ``task_params`` (search task only) are the comparison's ``--task-params``,
        ``dim`` its ``--dim`` (``EnvConfig.dim``; left out of the config at 2, as before the flag)."""
        task = {} if self.task == "goal" else {"task": self.task, "task_params": dict(task_params or {})}
        return EnvConfig(scenario=self.scenario, n_agents=self.n_agents, max_steps=self.max_steps,
                         neighbors_observed=neighbors_observed, scenario_params=self.params, **task,
                         **({"dim": dim} if dim != 2 else {}), **(conditions or {}))


EVAL_SETS = (
    EvalSet("antipodal-8", "antipodal", 8, 500, TRAIN_SCENARIO_PARAMS["antipodal"], "held-out starts of the training distribution"),
    EvalSet("random-8", "random", 8, 500, TRAIN_SCENARIO_PARAMS["random"], "held-out starts of the training distribution"),
    EvalSet("antipodal-32", "antipodal", 32, 1200, TRAIN_SCENARIO_PARAMS["antipodal"], "larger swarm than trained", 0.5),
    EvalSet("random-64", "random", 64, 1600, {}, "larger swarm than trained", 0.5),
    EvalSet("rings", "rings", 48, 1200, {}, "paper Fig. 8 (one goal for all)", 0.25),
    EvalSet("converging_ring", "converging_ring", 64, 1200, {}, "paper Fig. 10 (one goal for all)", 0.25),
)
#: The goal task's evaluation sets in space (``--dim 3``): the same names, sizes and lengths, each scene built in 3-D
#: by ``ca_env.scenarios``: antipodal on a sphere (every path through its centre), random in a box of side
#: ``spacing N^(1/3)``, the rings stacked in altitude, the converging ring in the plane z = 0 (the vertical is free).
EVAL_SETS_3D = (
    EvalSet("antipodal-8", "antipodal", 8, 500, TRAIN_SCENARIO_PARAMS["antipodal"],
            "held-out starts of the training distribution (on a sphere)"),
    EvalSet("random-8", "random", 8, 500, TRAIN_SCENARIO_PARAMS["random"],
            "held-out starts of the training distribution (in a box)"),
    EvalSet("antipodal-32", "antipodal", 32, 1200, TRAIN_SCENARIO_PARAMS["antipodal"],
            "larger swarm than trained (on a sphere)", 0.5),
    EvalSet("random-64", "random", 64, 1600, {}, "larger swarm than trained (in a box)", 0.5),
    EvalSet("rings", "rings", 48, 1200, {}, "paper Fig. 8's rings stacked 10 m apart in altitude (one goal for all)",
            0.25),
    EvalSet("converging_ring", "converging_ring", 64, 1200, {},
            "paper Fig. 10 in the plane z = 0 (one goal for all; the vertical is free)", 0.25),
)
METRICS = (
    "goals_reached", "mean_time_to_goal", "mean_return", "violations_per_1000_agent_steps",
    "episodes_with_violation", "min_separation", "intervention_rate", "mean_correction", "deadlocked",
    "timely_goals",
)
#: Evaluation sets of the search task (issue 12): the ``ca-search`` study's start (4 vehicles, random
#: starts, 800 steps) and a crowded one (8 vehicles on jittered antipodal starts, crossing the region's
#: centre, where the shield has more to do). The policies' observations fix the targets' number, so
#: every set has the comparison's ``--task-params``.
SEARCH_EVAL_SETS = (
    EvalSet("random-4", "random", 4, 800, TRAIN_SCENARIO_PARAMS["random"], "the ca-search study's start (paper Fig. 11: "
            "4 vehicles)", task="search"),
    EvalSet("antipodal-8", "antipodal", 8, 800, TRAIN_SCENARIO_PARAMS["antipodal"], "8 vehicles crossing the centre",
            task="search"),
)
#: Metrics of the search task: the goal-only ones (goals_reached, mean_time_to_goal, deadlocked, timely_goals) mean
#: nothing there and are left out; the search ones are :func:`ca_env.episode.episode_metrics`'s.
SEARCH_METRICS = (
    "localised", "time_to_localise", "localisation_error", "final_entropy", "entropy_decrease", "mean_return",
    "violations_per_1000_agent_steps", "episodes_with_violation", "min_separation", "intervention_rate",
    "mean_correction",
)
TASK_EVAL_SETS = {"goal": EVAL_SETS, "search": SEARCH_EVAL_SETS}


def eval_sets_for(task: str, dim: int = 2) -> tuple[EvalSet, ...]:
    """The evaluation sets of ``task`` with vehicles in ``dim`` dimensions (:data:`EVAL_SETS_3D` for the goal task
    in 3-D; the search task is planar)."""
    return EVAL_SETS_3D if dim == 3 and task == "goal" else TASK_EVAL_SETS[task]


TASK_METRICS = {"goal": METRICS, "search": SEARCH_METRICS}
#: Held-out evaluation seeds start here; training seeds are small integers.
EVAL_SEED_BASE = 10_000
#: The smallest PPO shape: one copy per (scenario, N) entry, 16-step rollouts (576 agent-steps on the default mix),
#: one epoch of one minibatch per update. It learns nothing; it writes every output of a run in seconds.
TINY_SHAPE = {"n_envs": 1, "n_steps": 16, "batch_size": 576, "n_epochs": 1}
#: ``--ppo-shape``: TrainArgs overrides of every SB3 training (default: ca-train's own defaults).
PPO_SHAPES = {"default": {}, "fast": FAST_SHAPE, "tiny": TINY_SHAPE}
#: The shape of every MAPPO arm's training, whatever ``--ppo-shape`` says: 8 copies x 64 steps per mix entry
#: (18,432 agent-steps per iteration), minibatches of about 1152 agent-steps, 10 epochs (8.7 gradient steps per
#: 1000 agent-steps, SB3's default shape's density), learning rate 5e-4. Chosen by the shape sweep of
#: docs/mappo (rule: docs/mappo/shape_sweep_rule.md; validation goals 0.980 against 0.920 for the shape before,
#: 16 x 32, 1024, 4 epochs, 1e-3, both after the first-episode fix of train.mappo; docs/training.md).
MAPPO_SHAPE = {"n_envs": 8, "n_steps": 64, "batch_size": 1152, "n_epochs": 10, "learning_rate": 5e-4}
#: The start on which every condition is drawn and plotted (antipodal N = 8; search task: random N = 4).
SHOWCASE_SEED = 424_242

#: The law whose options ``--shield-option`` sets: the project's shield, that of the shielded,
#: deploy-only and shield-aware conditions.
SHIELD_LAW = "robust"

def law_options(shield_options: dict[str, Any] | None, law: str | None) -> dict[str, Any]:
    """``--shield-option``'s options (of :data:`SHIELD_LAW`) for a run under ``law``: them, or {} for other laws."""
    return dict(shield_options or {}) if law == SHIELD_LAW else {}


#: Presets: training seeds, agent-steps per training, evaluation episodes per set and the evaluation episodes' length
#: (a fraction of each set's max_steps); optional keys: ``arms`` (the default arms when ``--arms`` is not given; all
#: five without), ``ppo_shape`` (the default ``--ppo-shape``; ``default`` without), ``showcase_scale`` (the showcase
#: episode's length, a fraction of antipodal-8's; 1 without) and ``showcase_frames`` (most frames of each GIF; 200
#: without).
PRESETS = {
    # The main job (issue 25): two arms that visibly learn in about three minutes on 2 cores. The fast PPO shape
    # trains 2.5x the agent-steps/s of the defaults, and 800k of them reached 0.89 of the goals shielded on held-out
    # random-8 starts; the evaluation episodes keep their full length (at 0.4 of it, 200 steps of 0.05 s, a policy
    # that needs 13 s to its goal reached 0.30 of them).
    "quick": {"seeds": [0], "timesteps": 800_000, "episodes": 2, "max_steps_scale": 1.0,
              "arms": ("unshielded", "shielded"), "ppo_shape": "fast"},
    "standard": {"seeds": [0, 1, 2], "timesteps": 1_000_000, "episodes": 8, "max_steps_scale": 1.0},
    # Every output written in well under a minute (the tests' run): the tiny PPO shape, evaluation and showcase
    # episodes of 50 steps (the shortest an episode is cut to; 64 on random-64) and GIFs of 6 frames.
    "tiny": {"seeds": [0], "timesteps": 1200, "episodes": 1, "max_steps_scale": 0.04, "showcase_scale": 0.04,
             "showcase_frames": 6, "ppo_shape": "tiny"},
}


@dataclass
class CompareArgs:
    """Arguments of ``ca-compare``: each field is a flag (:mod:`train.cli`)."""

    out: str = cli.out_arg("results/compare", help="results folder")
    preset: str = cli.preset_arg("quick", sorted(PRESETS),
                                 help="quick: the main job, unshielded and shielded arms that learn in about three "
                                      "minutes on 2 cores; standard: every arm, 3 seeds, long enough to compare; "
                                      "tiny: every output in well under a minute, the figures meaningless")
    seed: int = cli.seed_arg(0, help="first training seed")
    seeds: list[int] | None = cli.seeds_arg(help="the training seeds (default: as many as the preset has, from --seed: "
                                                 "seed, seed + 1, ...)")
    timesteps: int | None = cli.arg(None, type=cli.positive_int, metavar="INT",
                                    help="override the preset's agent-steps per training")
    episodes: int | None = cli.episodes_arg(None, help="override the preset's evaluation episodes per set")
    jobs: int = cli.jobs_arg(2, help="parallel processes")
    force: bool = cli.arg(False, help="retrain every condition, even where --out holds trainings (made with other "
                                      "arguments, or finished)")
    cost_limit: float = cli.arg(COST_LIMIT, type=cli.non_negative_float, metavar="C",
                                help="the lagrangian condition's limit on the mean episode cost (steps below d_min per "
                                     "agent and episode)")
    arms: list[str] | None = cli.list_arg(None, item=str, what="arm names", choices=list(ALL_CONDITIONS),
                                          metavar="ARM", flag="--arms",
                                          help="comma-separated experiment arms to run (default: "
                                          + ", ".join(c.name for c in CONDITIONS) + ")")
    env_conditions: str | None = cli.conditions_arg(help="the communication and sensing link of every training "
                                                         "and evaluation")
    progress: bool = cli.progress_arg()
    task: str = cli.arg("goal", choices=list(TASKS), help="EnvConfig.task: goal reaching, or bearings-only target "
                                                          "search (its own evaluation sets, metrics and the "
                                                          "InfoSeeker baselines)")
    task_params: dict[str, Any] = cli.arg(factory=dict, type=cli.json_object, metavar="JSON",
                                          help="--task search: EnvConfig.task_params (ca_env.search.SEARCH_PARAMS) as a "
                                               "JSON object, for every training and evaluation")
    ppo_shape: str | None = cli.arg(None, choices=list(PPO_SHAPES),
                                    help="PPO's rollout and update shape for every training: default (ca-train's "
                                         "defaults), fast (train.train.FAST_SHAPE: 8 copies, 64 steps, minibatch "
                                         "2304, 6 epochs; about 2.5x the agent-steps/s, docs/compare-fast) or tiny "
                                         "(1 copy, 16 steps, 1 epoch: every output in seconds, nothing learned); not "
                                         "given: the preset's (quick: fast; standard: default; tiny: tiny)")
    shield_options: dict[str, Any] = cli.arg(factory=dict, flag="--shield-option", action="append",
                                             type=cli.key_value, metavar="KEY=VALUE",
                                             help="option of the robust law (repeatable), for every training and "
                                                  "evaluation under it: the shielded, deploy-only and shield-aware "
                                                  "conditions (e.g. engine=compiled, or certificate=stopping to "
                                                  "compare policies under a variant of the shield); other laws keep their "
                                                  "defaults. VALUE is parsed as JSON when possible")
    dim: int = cli.dim_arg()  # EnvConfig.dim of every training and evaluation (issue 26)
    ray: str | None = cli.arg(None, metavar="ADDRESS",
                              help="run every training and evaluation as a Ray task instead of the local process "
                                   "pool: ADDRESS of a running cluster (host:port, or 'auto' for the one started "
                                   "with `ray start`), or 'local' to start Ray on this machine; --out must then be "
                                   "on a filesystem every node sees. Needs the [ray] extra")

    def selected(self) -> tuple[Condition, ...]:
        """The arms this run compares (``--arms``, or the preset's: the default five unless the preset names
        its own; with ``--task search`` also the InfoSeeker baselines; at ``--dim 3`` the preset's arms whose
        laws and training run in 3-D, :meth:`left_out`)."""
        if not self.arms:
            return tuple(c for c in self.preset_arms() if arm_dim_error(c, self.dim) is None)
        return tuple(ALL_CONDITIONS[name] for name in dict.fromkeys(self.arms))

    def preset_arms(self) -> tuple[Condition, ...]:
        """The preset's arms in every dimension (the default five unless it names its own, with ``--task search``
        also the InfoSeeker baselines)."""
        names = PRESETS.get(self.preset, {}).get("arms")
        arms = CONDITIONS if names is None else tuple(ALL_CONDITIONS[name] for name in names)
        return arms + (SEARCH_BASELINES if self.task == "search" else ())

    def left_out(self) -> dict[str, str]:
        """The preset's arms that ``--dim`` leaves out when ``--arms`` is not given: ``{arm: why}`` (``{}`` at 2)."""
        if self.arms:
            return {}
        return {c.name: error for c in self.preset_arms() if (error := arm_dim_error(c, self.dim)) is not None}

    def trained(self) -> tuple[Condition, ...]:
        """The selected conditions that need a training (the scripted baselines do not)."""
        return tuple(c for c in self.selected() if c.scripted is None)

    def eval_sets(self) -> tuple[EvalSet, ...]:
        """The evaluation sets of ``--task`` at ``--dim`` (:func:`eval_sets_for`)."""
        return eval_sets_for(self.task, self.dim)

    def metrics(self) -> tuple[str, ...]:
        return TASK_METRICS[self.task]

    def validate(self) -> None:
        """``ValueError`` naming the flag: a bad override, or an ``--out`` that cannot be a results folder."""
        if self.seeds is not None:
            checked_seeds(self.seeds, "argument --seeds")
        for name in ("timesteps", "episodes"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
                raise ValueError(f"argument {cli.field_flag(CompareArgs, name)}: must be an integer >= 1, got {value!r}")
        if self.preset not in PRESETS:
            raise ValueError(f"argument --preset: must be one of {sorted(PRESETS)}, got {self.preset!r}")
        cli.check_conditions(self.env_fields(), "--conditions")  # before --task-params is tried with them
        if self.task not in TASKS:
            raise ValueError(f"argument --task: must be one of {list(TASKS)}, got {self.task!r}")
        if self.ppo_shape is not None and self.ppo_shape not in PPO_SHAPES:
            raise ValueError(f"argument --ppo-shape: must be one of {list(PPO_SHAPES)}, got {self.ppo_shape!r}")
        if self.task_params and self.task == "goal":
            raise ValueError("argument --task-params: needs --task search (the goal task has no parameters)")
        if self.dim not in DIMS:
            raise ValueError(f"argument --dim: must be one of {list(DIMS)}, got {self.dim!r}")
        if self.dim != 2 and self.task != "goal":
            raise ValueError(f"argument --dim: the {self.task} task is planar (dim 2); with --dim {self.dim} only "
                             "--task goal")
        for condition in self.selected():  # a named arm that cannot run in --dim: before any training
            error = arm_dim_error(condition, self.dim)
            if error is not None:
                raise ValueError(f"argument --arms: arm {condition.name!r}: {error}")
        if not self.selected():
            raise ValueError(f"argument --dim: none of the {self.preset} preset's arms runs at --dim {self.dim} "
                             f"({'; '.join(f'{k}: {v}' for k, v in self.left_out().items())}); name arms with --arms")
        try:
            self.eval_sets()[0].config(TrainArgs().neighbors_observed, self.env_fields(), self.task_params, self.dim)
        except ValueError as error:
            raise ValueError(f"argument --task-params: {error}") from None
        wrong = [c.name for c in self.selected() if c.task not in (None, self.task)]
        if wrong:
            raise ValueError(f"argument --arms: {', '.join(wrong)} run only on --task "
                             f"{ALL_CONDITIONS[wrong[0]].task}, not {self.task}")
        self.shield_options = dict(self.shield_options or {})  # argparse's append gives (key, value) pairs
        if self.shield_options:
            if not any(SHIELD_LAW in (c.train_law, c.eval_law) for c in self.selected()):
                raise ValueError(f"argument --shield-option: none of the conditions {[c.name for c in self.selected()]} "
                                 f"runs the {SHIELD_LAW} law, whose options it sets")
            from shield import Shield

            for eval_set in self.eval_sets():  # every d_min, dt and condition the law will meet
                config = eval_set.config(TrainArgs().neighbors_observed, self.env_fields(), self.task_params, self.dim)
                try:
                    Shield.for_config(SHIELD_LAW, config, **self.shield_options)
                except (ValueError, TypeError) as error:
                    raise ValueError(f"argument --shield-option: {error}") from None
        cli.check_output_dir(self.out, "--out")

    def law_options(self, law: str | None) -> dict[str, Any]:
        """The ``--shield-option`` options for a training or evaluation under ``law`` (:func:`law_options`)."""
        return law_options(self.shield_options, law)

    def env_fields(self) -> dict[str, Any]:
        """``--conditions`` as EnvConfig fields (``{}`` without; ``ValueError`` naming the flag, and saying so where
        the value names experiment arms, ``--arms`` since the rename)."""
        try:
            return cli.env_conditions(self.env_conditions, "--conditions")
        except ValueError as error:
            names = [part.strip() for part in (self.env_conditions or "").split(",")]
            if names and all(name in ALL_CONDITIONS for name in names):
                raise ValueError(f"argument --conditions: {self.env_conditions!r} names experiment arms, which "
                                 "--arms takes; --conditions is the communication and sensing link") from None
            raise error

    def settings(self) -> dict[str, Any]:
        """The preset with overrides applied."""
        settings = dict(PRESETS[self.preset])
        settings["seeds"] = (list(self.seeds) if self.seeds is not None
                             else cli.seed_list(self.seed, len(settings["seeds"])))
        if self.timesteps is not None:
            settings["timesteps"] = self.timesteps
        if self.episodes is not None:
            settings["episodes"] = self.episodes
        settings["ppo_shape"] = self.shape()
        return settings

    def shape(self) -> str:
        """The PPO shape of every training: ``--ppo-shape``, or the preset's (:data:`PPO_SHAPES` key)."""
        if self.ppo_shape is not None:
            return self.ppo_shape
        return PRESETS.get(self.preset, {}).get("ppo_shape", "default")


def arm_dim_error(condition: Condition, dim: int) -> str | None:
    """Why ``condition`` cannot run with vehicles in ``dim`` dimensions (one line naming the planar law, task or
    backend), or None where it can."""
    from shield.registry import check_law_dim
    from train.train import DIM_BACKENDS

    if dim == 2:
        return None
    for law in dict.fromkeys((condition.train_law, condition.eval_law)):
        try:
            check_law_dim(law, dim)
        except ValueError as error:
            return str(error)
    if condition.task not in (None, "goal"):
        return f"the {condition.task} task is planar (dim 2)"
    backend = next((name for name, algos in BACKEND_ALGOS.items() if condition.training_algo in algos), None)
    if condition.scripted is None and backend not in DIM_BACKENDS:
        return f"it trains on --backend {backend} ({condition.training_algo}), which is planar (dim 2)"
    return None


def build_parser() -> argparse.ArgumentParser:
    """The command line, generated from :class:`CompareArgs` by :mod:`train.cli`."""
    return cli.build_parser(CompareArgs, prog="ca-compare", description=__doc__.split("\n\n")[0])


def parse_args(argv: Sequence[str] | None = None) -> CompareArgs:
    """Parse the command line (bad values exit with code 2, naming the flag)."""
    return cli.parse_into(build_parser(), CompareArgs, argv)


# --- training -------------------------------------------------------------------------------------

#: TrainArgs of every training of the comparison that differ from ca-train's defaults (the EnvConfig defaults,
#: 800 steps and a penalty of 1.0 per step below d_min): the values docs/compare's trainings were made with, so
#: that they reproduce and finished trainings are reused. 500 steps is also the length of the two training-like
#: evaluation sets (EVAL_SETS).
TRAINING_ENV = {"max_steps": 500, "penalty_separation": 0.25}


def training_args(condition: Condition, seed: int, timesteps: int, out: Path, cost_limit: float = COST_LIMIT,
                  env_conditions: str | None = None, task: str = "goal",
                  task_params: dict[str, Any] | None = None, ppo_shape: str = "default",
                  shield_options: dict[str, Any] | None = None, dim: int = 2) -> TrainArgs:
    """The :class:`train.train.TrainArgs` of one condition's training with one seed (a MAPPO arm: the torchrl
    backend and :data:`MAPPO_SHAPE`; the others: SB3 and ``ppo_shape``)."""
    algo = condition.training_algo
    backend = training_backend(algo)
    shape = MAPPO_SHAPE if backend == "torchrl" else PPO_SHAPES[ppo_shape]
    return TrainArgs(
        run_dir=str(out / "runs" / f"{condition.training_key}-seed{seed}"), seed=seed, timesteps=timesteps,
        shield=condition.train_law, shield_options=dict(shield_options or {}),
        intervention_penalty=condition.intervention_penalty, progress=False, force=True, algo=algo, backend=backend,
        cost_limit=cost_limit if algo in LAGRANGIAN_ALGOS else None, env_conditions=env_conditions, task=task,
        task_params=dict(task_params or {}), dim=dim, **TRAINING_ENV, **shape,
    )


def training_backend(algo: str) -> str:
    """The ``ca-train --backend`` that trains ``algo`` (:data:`train.train.BACKEND_ALGOS`; sb3 for PPO)."""
    return next(name for name, algos in BACKEND_ALGOS.items() if algo in algos)


def model_path(run_dir: str | Path) -> Path:
    """The trained model of a run folder: ``model.pt`` (torchrl backend) where it lies there, else ``model.zip``."""
    run = Path(run_dir)
    return run / "model.pt" if (run / "model.pt").is_file() else run / "model.zip"


#: TrainArgs fields that do not change what a training learns: a saved training is reused whatever they are.
NOT_TRAINING_ARGS = ("run_dir", "progress", "force", "resume", "checkpoint_every")


def _comparable(args: dict[str, Any]) -> dict[str, Any]:
    """TrainArgs as a dict of the fields that change the training, normalised as config.json stores them."""
    from train.train import int_list

    out = {k: v for k, v in json.loads(json.dumps(args)).items() if k not in NOT_TRAINING_ARGS}
    if out.get("algo", "ppo") not in LAGRANGIAN_ALGOS:  # the multiplier's gains change no training without it
        for key in ("lagrange_lr", "lagrange_kp", "lagrange_kd", "lagrange_max"):
            out.pop(key, None)
    if "n_agents" in out:
        try:
            out["n_agents"] = int_list(out["n_agents"], "--n-agents", minimum=0)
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
    unique = {c.training_key: c for c in args.trained()}
    return [training_args(unique[key], seed, settings["timesteps"], out, args.cost_limit, args.env_conditions,
                          args.task, args.task_params, args.shape(), args.law_options(unique[key].train_law),
                          args.dim)
            for key in unique for seed in settings["seeds"]]


def _train_one(job: tuple[TrainArgs, bool]) -> dict[str, Any]:
    args, force = job if isinstance(job, tuple) else (job, False)
    done = Path(args.run_dir) / ("model.pt" if args.backend == "torchrl" else "model.zip")
    info = Path(args.run_dir) / "train_result.json"
    same = training_differences(args) == []
    if not force and same and done.is_file() and info.is_file():
        # Finished earlier with the same arguments: reuse. The folder is where it lies now (a results folder moved or
        # copied elsewhere is reused from there), whatever run_dir the saved result names.
        return {**json.loads(info.read_text()), "run_dir": args.run_dir}
    if not force and same and (Path(args.run_dir) / "checkpoint.zip").is_file():
        args = replace(args, resume=args.run_dir, force=False)
    return train_and_record(args)


def train_and_record(args: TrainArgs) -> dict[str, Any]:
    """Run the training ``args`` and, unless it was interrupted, write its result to ``run_dir/train_result.json``
    (atomically): what the comparison reuses a finished training by, and the sweeps in docs/ train through."""
    from train.train import train

    result = train(args)
    if not result["interrupted"]:
        cli.atomic_write_text(Path(args.run_dir) / "train_result.json", json.dumps(result))
    return result


def training_interrupted(result: dict[str, Any]) -> int | None:
    """The signal number a training's result says it was stopped by (it saved a checkpoint), else None."""
    if not result.get("interrupted"):
        return None
    return int(signal.Signals[result.get("signal") or "SIGINT"])


def preload(args: CompareArgs) -> None:
    """Import here what every training, evaluation and figure imports: torch, Stable-Baselines3 and the laws of
    the selected arms (the robust law's compiled kernels with it). The pool's workers are forked from this
    process, so they start with these instead of importing them again in each phase (some 10 s a process on a
    busy 2-core machine, more than a tiny preset's whole training). torch keeps to one thread here, as in each
    evaluation: the policies' networks are small, and more threads only contend with the workers."""
    import stable_baselines3  # noqa: F401  (imports torch)
    import torch

    from shield.registry import law_function

    for law in dict.fromkeys(law for c in args.selected() for law in (c.train_law, c.eval_law)):
        try:
            law_function(law)
        except ImportError:  # a peer law's missing extra: the job that runs it says so, as without the preload
            pass
    torch.optim.Adam([torch.nn.Parameter(torch.zeros(1))])  # the first optimizer imports torch's compiler stack
    torch.set_num_threads(1)


def train_all(args: CompareArgs, out: Path) -> dict[tuple[str, int], dict[str, Any]]:
    """Train each distinct (law, penalty) once per seed; returns ``{(training_key, seed): result}``."""
    check_reuse(args, out)
    settings = args.settings()
    unique = {c.training_key: c for c in args.trained()}
    jobs = [(key, seed) for key in unique for seed in settings["seeds"]]
    train_args = [(a, args.force) for a in all_training_args(args, out)]
    results = run_jobs(_train_one, train_args, args.jobs, args.progress, "training", args.ray,
                       interrupted=training_interrupted)
    return dict(zip(jobs, results))


# --- evaluation -----------------------------------------------------------------------------------

def _episode_value(episode: dict[str, Any], metric: str) -> float | None:
    """One episode's figure of a summary metric (``episodes_with_violation``: 1 if it had a violation, else 0)."""
    if metric == "episodes_with_violation":
        return float(episode["violations"] > 0)
    value = episode[metric]
    return None if value is None else float(value)


def evaluation_cell(eval_set: EvalSet, index: int, policy: str, law: str, shield_options: dict[str, Any],
                    episodes: int, max_steps_scale: float, neighbors: int, conditions: dict[str, Any] | None = None,
                    task_params: dict[str, Any] | None = None, dim: int = 2, **tags: Any) -> Cell:
    """The :class:`train.grid.Cell` of one policy under one law on one evaluation set (the ``index``-th of its task).

    Args:
        eval_set: the set (its scenario, N, params and length).
        index: its place among its task's sets: its seeds are ``EVAL_SEED_BASE + 100 index + e``.
        policy: a trained model's path (``.zip``, ``.pt``) or a scripted policy's name (the cell's ``nominal``).
        law, shield_options: the evaluation's law and its options.
        episodes: the preset's episodes per set (scaled by the set's ``episodes_scale``, at least 1).
        max_steps_scale: the fraction of the set's length the episodes run (at least 50 steps).
        neighbors, conditions, task_params, dim: the sets' observation size, link, search parameters and D.
        **tags: labels of the cell (arm, training seed, set name).
    """
    count = max(1, int(round(episodes * eval_set.episodes_scale)))
    config = eval_set.config(neighbors, conditions, task_params, dim)
    task = {} if eval_set.task == "goal" else {"task": eval_set.task, "task_params": dict(task_params or {})}
    return Cell(law=law, scenario=eval_set.scenario, n_agents=eval_set.n_agents, nominal=policy, dt=config.dt,
                max_steps=max(50, int(eval_set.max_steps * max_steps_scale)),
                seeds=tuple(EVAL_SEED_BASE + 100 * index + e for e in range(count)), dim=dim,
                conditions=dict(conditions or {}), law_options=dict(shield_options), start_check=None,
                env={"neighbors_observed": neighbors, "scenario_params": dict(eval_set.params), **task},
                tags={"eval_set": eval_set.name, **tags})


def evaluate_cell(cell: Cell) -> dict[str, Any]:
    """One evaluation cell's rollout metrics (a worker's job of :func:`evaluate_all`); on the search task also
    ``per_episode`` (``{metric: [one value per episode]}``) and ``entropy_trace`` (``(T + 1, E)`` the team entropy
    after every step, held at its last value once an episode ended, nats)."""
    import torch

    from train.rollout import held_entropy

    torch.set_num_threads(1)
    result = rollout_cell(cell)
    metrics = result.metrics
    if result.entropy is not None:
        task = cell.config().task
        metrics["per_episode"] = {m: [_episode_value(e, m) for e in result.episodes] for m in TASK_METRICS[task]}
        metrics["entropy_trace"] = held_entropy(result.entropy, cell.max_steps + 1).tolist()
    return metrics


#: The validation starts of the sweeps that choose a default (docs/lagrangian/std_sweep.py, docs/mappo/shape_sweep.py):
#: the ``index``-th set's seeds are ``VALIDATION_SEED_BASE + 100 index + e``, apart from the held-out starts
#: (:data:`EVAL_SEED_BASE`) the pages report, so a choice made on them is not made on what is reported.
VALIDATION_SEED_BASE = 20_000
#: The sweeps' sets and metrics (:func:`split_metrics`).
SWEEP_SETS = ("antipodal-8", "random-8")
SWEEP_METRICS = ("goals_reached", "violations_per_1000_agent_steps", "mean_return", "episodes_with_violation")


def split_metrics(policy: str, arm: str, sets: Sequence[str] = SWEEP_SETS, metrics: Sequence[str] = SWEEP_METRICS,
                  episodes: tuple[int, int] | None = None) -> dict[str, dict[str, dict[str, Any]]]:
    """A policy's metrics on the held-out and the validation starts of ``sets``, unshielded, as the standard preset
    evaluates: ``{"heldout" | "validation": {set: {metric: value}}}``.

    Args:
        policy: a trained model's path or a scripted policy's name.
        arm: the cells' ``arm`` tag (a label).
        sets, metrics: names of :data:`EVAL_SETS` and of the rollout's metrics.
        episodes: episodes per set of the two splits (default: the standard preset's, and 16 for validation).
    """
    settings = PRESETS["standard"]
    counts = (settings["episodes"], 16) if episodes is None else episodes
    result: dict[str, dict[str, dict[str, Any]]] = {}
    for split, base, count in (("heldout", EVAL_SEED_BASE, counts[0]), ("validation", VALIDATION_SEED_BASE, counts[1])):
        result[split] = {}
        for k, eval_set in enumerate(EVAL_SETS):
            if eval_set.name not in sets:
                continue
            cell = evaluation_cell(eval_set, k, policy, "none", {}, count, settings["max_steps_scale"],
                                   TrainArgs().neighbors_observed, arm=arm)
            cell = replace(cell, seeds=tuple(base + 100 * k + e for e in range(len(cell.seeds))))
            row = evaluate_cell(cell)
            result[split][eval_set.name] = {m: row[m] for m in metrics}
    return result


def evaluation_grid(args: CompareArgs, trained: dict) -> Grid:
    """Every evaluation of the comparison as a grid: each (arm, training seed) x evaluation set, tagged ``arm``,
    ``seed`` (None for a scripted arm, which runs once) and ``eval_set``; the policy is the trained model's path
    or the scripted policy's name."""
    settings = args.settings()
    common = dict(episodes=settings["episodes"], max_steps_scale=settings["max_steps_scale"],
                  neighbors=TrainArgs().neighbors_observed, conditions=args.env_fields(),
                  task_params=dict(args.task_params), dim=args.dim)
    cells = []
    for condition in args.selected():
        policies = [(None, condition.scripted)] if condition.scripted is not None else [
            (seed, str(model_path(Path(trained[(condition.training_key, seed)]["run_dir"]))))
            for seed in settings["seeds"]]
        for seed, policy in policies:
            cells += [evaluation_cell(eval_set, k, policy, condition.eval_law, args.law_options(condition.eval_law),
                                      arm=condition.name, seed=seed, **common)
                      for k, eval_set in enumerate(args.eval_sets())]
    return Grid(tuple(cells))


def evaluate_all(args: CompareArgs, out: Path, trained: dict) -> dict[tuple[str, int | None], dict]:
    """Metrics of every (condition, seed) on every evaluation set, ``{(arm, seed): {set name: metrics}}``, run as
    :func:`evaluation_grid`'s cells by :func:`train.grid.run_grid` (the largest first); a scripted condition runs
    once, keyed ``(name, None)`` (it has no training seed)."""
    grid = evaluation_grid(args, trained)
    rows = run_grid(grid, evaluate_cell, args.jobs, args.progress, "evaluation",
                    labels=[f"{c.tags['arm']} {c.tags['eval_set']}" for c in grid],
                    cost=lambda c: c.n_agents ** 2 * c.max_steps * len(c.seeds), ray_address=args.ray)
    evaluated: dict[tuple[str, int | None], dict] = {}
    for cell, row in zip(grid, rows):
        evaluated.setdefault((cell.tags["arm"], cell.tags["seed"]), {})[cell.tags["eval_set"]] = row
    return evaluated


# --- aggregation ----------------------------------------------------------------------------------

def summarise(args: CompareArgs, trained: dict, evaluated: dict, wall_time: float) -> dict[str, Any]:
    """The ``summary.json`` object (module docstring). A trained condition's figures are over its training
    seeds (each seed's value is over that seed's evaluation episodes); a scripted one's, which has no
    training, are over the evaluation episodes (``"ci_over": "episodes"``)."""
    settings = args.settings()
    seeds = settings["seeds"]
    eval_sets, metrics = args.eval_sets(), args.metrics()
    summary = {
        "preset": args.preset, "task": args.task, "seeds": seeds, "timesteps": settings["timesteps"],
        "wall_time_s": wall_time, "env_conditions": args.env_fields(), "ppo_shape": args.shape(),
        "shield_options": dict(args.shield_options), "dim": args.dim, "arms_left_out": args.left_out(),
        "eval_sets": {
            s.name: {"description": s.description, "episodes": max(1, int(round(settings["episodes"] * s.episodes_scale))),
                     "max_steps": max(50, int(s.max_steps * settings["max_steps_scale"]))}
            for s in eval_sets
        },
        "conditions": {},
    }
    if args.task == "search":
        summary["task_params"] = dict(args.task_params)
        dt = eval_sets[0].config(TrainArgs().neighbors_observed, None, args.task_params).dt
        for entry in summary["eval_sets"].values():
            entry["dt"] = dt
    for c in args.selected():
        if c.scripted is not None:
            result = evaluated[(c.name, None)]
            entry = {
                "train_law": None, "eval_law": c.eval_law, "intervention_penalty": 0.0, "scripted": c.scripted,
                "ci_over": "episodes", "training": None,
                "eval": {s.name: {m: stat(result[s.name]["per_episode"][m]) for m in metrics} for s in eval_sets},
            }
            if args.task == "search":
                entry["entropy"] = {s.name: trace_stat(np.asarray(result[s.name]["entropy_trace"]).T) for s in eval_sets}
            summary["conditions"][c.name] = entry
            continue
        runs = [trained[(c.training_key, seed)] for seed in seeds]
        entry = {
            "train_law": c.train_law, "eval_law": c.eval_law, "intervention_penalty": c.intervention_penalty,
            "algo": c.training_algo, "backend": training_backend(c.training_algo),
            "training": {"agent_steps_per_s": stat([r["agent_steps_per_s"] for r in runs]), "runs": [r["run_dir"] for r in runs]},
            "eval": {
                s.name: {m: stat([evaluated[(c.name, seed)][s.name][m] for seed in seeds]) for m in metrics}
                for s in eval_sets
            },
        }
        if args.task == "search":
            entry["ci_over"] = "training seeds"
            entry["entropy"] = {s.name: trace_stat([np.mean(evaluated[(c.name, seed)][s.name]["entropy_trace"], axis=1)
                                                    for seed in seeds]) for s in eval_sets}
        summary["conditions"][c.name] = entry
    return summary


# --- outputs --------------------------------------------------------------------------------------

#: A metric a recorded summary lacks (one from before the metric): shown as n/a.
_MISSING = {"mean": None, "ci95": None}


def _cell(entry: dict[str, Any], digits: int = 2) -> str:
    if entry["mean"] is None:
        return "n/a"
    text = f"{entry['mean']:.{digits}f}"
    return text + (f" ± {entry['ci95']:.{digits}f}" if entry["ci95"] is not None else "")


TABLE_METRICS = (
    ("goals_reached", "goals", 2), ("timely_goals", "timely goals", 2), ("mean_time_to_goal", "time to goal (s)", 1),
    ("mean_return", "return", 1),
    ("violations_per_1000_agent_steps", "viol./1000", 2), ("episodes_with_violation", "ep. w/ viol.", 2),
    ("min_separation", "min sep. (m)", 2), ("intervention_rate", "interv. rate", 3), ("mean_correction", "corr. (m/s²)", 3),
)
#: The search task's table (no goal metrics: they mean nothing there).
SEARCH_TABLE_METRICS = (
    ("localised", "localised", 2), ("time_to_localise", "time to localise (s)", 1),
    ("localisation_error", "final error (m)", 2), ("final_entropy", "final entropy (nats)", 2),
    ("mean_return", "return", 1), ("violations_per_1000_agent_steps", "viol./1000", 2),
    ("episodes_with_violation", "ep. w/ viol.", 2), ("min_separation", "min sep. (m)", 2),
    ("intervention_rate", "interv. rate", 3), ("mean_correction", "corr. (m/s²)", 3),
)


def table_metrics(summary: dict[str, Any]) -> tuple[tuple[str, str, int], ...]:
    """``(metric, label, digits)`` of the tables and bar charts of the summary's task."""
    return SEARCH_TABLE_METRICS if summary.get("task", "goal") == "search" else TABLE_METRICS


#: Settings two ``summary.json`` objects must share for :func:`merge_summaries` to put their arms on one page
#: (with any of them different, the same arm need not give the same cells). A key absent from a file has the value
#: :func:`summarise` writes by default.
MERGE_KEYS = {"preset": None, "task": "goal", "seeds": None, "timesteps": None, "env_conditions": {},
              "ppo_shape": "default", "shield_options": {}, "dim": 2, "task_params": {}, "eval_sets": None}


def cell_differences(first: dict[str, Any], second: dict[str, Any], arm: str) -> list[str]:
    """Where two summaries' evaluation cells of ``arm`` differ: one ``"SET METRIC: a -> b"`` per cell whose
    per-seed values are not equal (exactly: equal seeds and code give equal floats), over the sets and metrics both
    hold; ``[]``: equal in every value."""
    one, two = first["conditions"][arm]["eval"], second["conditions"][arm]["eval"]
    out = []
    for set_name in one:
        for metric in one[set_name]:
            if set_name in two and metric in two[set_name]:
                a, b = one[set_name][metric].get("values"), two[set_name][metric].get("values")
                if a != b:
                    out.append(f"{set_name} {metric}: {a} -> {b}")
    return out


def count_cells(summary: dict[str, Any], arm: str) -> int:
    """How many (evaluation set, metric) cells the summary holds for ``arm``."""
    return sum(len(row) for row in summary["conditions"][arm]["eval"].values())


def merge_summaries(base: dict[str, Any], extra: dict[str, Any], replace: Sequence[str] = ()) -> dict[str, Any]:
    """``base`` with the arms of ``extra`` that it lacks added after its own, for one page of both runs.

    The arms both ran (the controls) keep ``base``'s rows, except those named in ``replace``: their rows are
    ``extra``'s, in ``base``'s place (a rerun of an arm whose code changed). ``merged_runs`` (appended to) records
    ``extra``'s provenance, wall time, the arms it added or replaced (``arms``; ``replaced``: those of ``replace``),
    and, per control, the cells where the two runs differ (:func:`cell_differences`), so the page says whether the
    runs agree; an earlier merged run whose arm is replaced gets it in its ``replaced_later``.

    Args:
        base, extra: :func:`summarise` objects (``summary.json``) of the same preset and settings.
        replace: arms both ran whose rows are to be ``extra``'s.

    Returns:
        A new summary object (the inputs are not changed).

    Raises:
        ValueError: the runs' settings differ (:data:`MERGE_KEYS`, naming the first), ``extra`` adds and replaces
            no arm, or an arm of ``replace`` is not in both runs.
    """
    for key, default in MERGE_KEYS.items():
        if base.get(key, default) != extra.get(key, default):
            raise ValueError(f"extra: its {key} {extra.get(key, default)!r} differs from the base run's "
                             f"{base.get(key, default)!r}; the runs' cells would not compare")
    replace = list(dict.fromkeys(replace))
    for name in replace:
        if name not in base["conditions"] or name not in extra["conditions"]:
            raise ValueError(f"replace: {name!r} is not an arm of both runs")
    added = [name for name in extra["conditions"] if name not in base["conditions"]]
    if not added and not replace:
        raise ValueError("extra: it has no arm the base run lacks")
    merged = json.loads(json.dumps(base))
    for name in replace + added:
        merged["conditions"][name] = json.loads(json.dumps(extra["conditions"][name]))
    for earlier in merged.get("merged_runs", ()):
        later = [name for name in earlier.get("arms", ()) if name in replace]
        if later:
            earlier["replaced_later"] = sorted(set(earlier.get("replaced_later", [])) | set(later))
    controls = [name for name in extra["conditions"] if name in base["conditions"] and name not in replace]
    merged.setdefault("merged_runs", []).append({
        "provenance": extra.get("provenance"), "wall_time_s": extra.get("wall_time_s"), "arms": replace + added,
        "replaced": replace,
        "controls": {name: {"cells": count_cells(base, name), "differences": cell_differences(base, extra, name)}
                     for name in controls}})
    return merged


def merged_lines(summary: dict[str, Any]) -> list[str]:
    """The page's paragraph on each run :func:`merge_summaries` added: its arms, what made it, and whether its
    controls equal the first run's cells (``[]`` for a page of one run)."""
    lines = []
    if summary.get("merged_runs") and summary.get("learning_curves"):
        lines += [f"The first run's learning curves: `{summary['learning_curves']}`.", ""]
    for run in summary.get("merged_runs", ()):
        made = run.get("provenance")
        wall = run.get("wall_time_s")
        arms = ", ".join(f"`{name}`" for name in run["arms"])
        replaced = ", ".join(f"`{name}`" for name in run.get("replaced", ()))
        text = (f"The rows of {arms} come from another run of the same preset, seeds and settings, "
                + (f"wall time {wall / 60:.1f} min, " if isinstance(wall, (int, float)) else "")
                + "merged into this page (train.compare.merge_summaries"
                + (f"; its rows of {replaced} replace those the page had" if replaced else "") + "): "
                + markdown_header(made).replace("\n", " "))
        checks = []
        for name, control in run.get("controls", {}).items():
            differing = len(control["differences"])
            checks.append(f"`{name}` equal to this page's in all {control['cells']} cells (every seed's value)"
                          if not differing else
                          f"`{name}` different in {differing} of its {control['cells']} cells (listed under "
                          "merged_runs in summary.json); its rows here are those the page had")
        if checks:
            text += " It also ran the controls, " + "; ".join(checks) + "."
        if run.get("learning_curves"):
            text += (" Its trainings' learning curves" + (" (the controls' included)" if checks else "")
                     + f": `{run['learning_curves']}`.")
        if run.get("note"):
            text += " " + run["note"]
        if run.get("replaced_later"):
            text += (" Its rows of " + ", ".join(f"`{name}`" for name in run["replaced_later"])
                     + " were replaced by a later run (below).")
        by = run.get("merged_by")
        if by:
            text += (f" Merged by `{by.get('command', 'an unrecorded command')}` at commit "
                     f"{short_commit(str(by.get('commit', 'unknown')))}.")
        lines += [text, ""]
    return lines


def condition_algo(name: str, condition: dict[str, Any]) -> str | None:
    """The ca-train ``--algo`` a summary's condition trained with: its ``algo``, or for a summary written before
    that was recorded, the arm's of :data:`ALL_CONDITIONS`; None for a scripted condition or an unknown arm."""
    if condition.get("scripted"):
        return None
    if condition.get("algo"):
        return condition["algo"]
    return ALL_CONDITIONS[name].training_algo if name in ALL_CONDITIONS else None


def markdown(summary: dict[str, Any]) -> str:
    search = summary.get("task", "goal") == "search"
    columns = table_metrics(summary)
    scripted = [name for name, c in summary["conditions"].items() if c.get("scripted")]
    mappo = [name for name, c in summary["conditions"].items()
             if training_backend(condition_algo(name, c) or "ppo") == "torchrl"]
    lines = [
        f"# Shield comparison ({summary['preset']} preset)" + (", search task" if search else "")
        + (f", in {summary['dim']}-D" if summary.get("dim", 2) != 2 else ""), "",
        markdown_header(summary.get("provenance")), "",
        f"Seeds {summary['seeds']}, {summary['timesteps']:,} agent-steps "
        + ("per training (SB3 PPO; TorchRL MAPPO for the MAPPO arms)" if mappo else "of PPO per training")
        + f", wall time {summary['wall_time_s'] / 60:.1f} min. Cells: mean ± 95% CI over training seeds"
        + (f" (for the scripted {', '.join(scripted)}: over the evaluation episodes, the same starts)" if scripted else "")
        + ".", "",
        *([f"The MAPPO arms ({', '.join(mappo)}) train with train.compare.MAPPO_SHAPE, {json.dumps(MAPPO_SHAPE)}, "
           "whatever the PPO shape.", ""] if mappo else []),
        *merged_lines(summary),
        "Return against cost per arm and evaluation set (mean episode return against violations per 1000 "
        "agent-steps, 95% CIs as in the tables): `return_cost.png`. Learning curves (each training's episode return "
        "and violations per 1000 agent-steps against its agent-steps, from its metrics.csv): `learning_curves.png`.",
        "",
        *([f"PPO shape `fast` for every training: {json.dumps(FAST_SHAPE)} (train.train.FAST_SHAPE).", ""]
          if summary.get("ppo_shape") == "fast" else []),
        *([f"PPO shape `tiny` for every training: {json.dumps(TINY_SHAPE)} (train.compare.TINY_SHAPE; it learns "
           "nothing).", ""] if summary.get("ppo_shape") == "tiny" else []),
        *([f"Bearings-only target search (EnvConfig(task=\"search\"), ca_env/search.py), task parameters "
           f"{json.dumps(summary.get('task_params', {}))} over the defaults. Goal metrics are not reported (they mean "
           "nothing here); `localised` is the share of episodes that localised every target, time to localise is over "
           "those that did, the final error is the belief mean's distance to the target. Entropy against time: "
           "`entropy.png`.", ""] if search else []),
        *([f"Trained and evaluated under the real-world conditions {summary['env_conditions']} (EnvConfig fields; "
           "each vehicle's shield sees only its received view).", ""] if summary.get("env_conditions") else []),
        *([f"Vehicles in {summary['dim']} dimensions (`--dim {summary['dim']}`, `EnvConfig(dim={summary['dim']})`, "
           "docs/three-d.md): antipodal starts on a sphere, random ones in a box, the rings stacked in altitude, the "
           "converging ring in the plane z = 0; accelerations in the l2 ball.", ""]
          if summary.get("dim", 2) != 2 else []),
        *([f"Arms of the preset left out at `--dim {summary.get('dim', 2)}`: "
           + "; ".join(f"{name} ({why})" for name, why in summary["arms_left_out"].items()) + ".", ""]
          if summary.get("arms_left_out") else []),
        *([f"The robust law with the options {json.dumps(summary['shield_options'])} (`--shield-option`) in every "
           "training and evaluation under it; the other laws at their defaults.", ""]
          if summary.get("shield_options") else []),
        "| condition | algorithm | train law | eval law | penalty | training agent-steps/s |",
        "|---|---|---|---|---|---|",
    ]
    for name, c in summary["conditions"].items():
        if c.get("scripted"):
            lines.append(f"| {name} | scripted ({c['scripted']}) | - | {c['eval_law']} | - | - |")
            continue
        algo = condition_algo(name, c)
        algorithm = f"{algo} ({training_backend(algo)})" if algo else "n/a"
        lines.append(f"| {name} | {algorithm} | {c['train_law']} | {c['eval_law']} | {c['intervention_penalty']:g} | "
                     f"{_cell(c['training']['agent_steps_per_s'], 0)} |")
    for set_name, info in summary["eval_sets"].items():
        lines += ["", f"## {set_name}: {info['description']} ({info['episodes']} episodes per seed, {info['max_steps']} steps)", "",
                  "| condition | " + " | ".join(label for _, label, _ in columns) + " |",
                  "|---|" + "---|" * len(columns)]
        for name, c in summary["conditions"].items():
            row = c["eval"][set_name]
            # .get: a summary recorded before a metric (timely_goals) shows n/a there.
            lines.append(f"| {name} | " + " | ".join(_cell(row.get(m, _MISSING), d) for m, _, d in columns) + " |")
    return "\n".join(lines) + "\n"


def plot_bars(summary: dict[str, Any], out: Path) -> list[Path]:
    """One grouped bar chart per metric: evaluation sets on x, a bar per condition, 95% CIs."""
    from matplotlib.figure import Figure

    paths = []
    names = list(summary["conditions"])
    sets = list(summary["eval_sets"])
    width = 0.8 / len(names)
    for metric, label, _ in table_metrics(summary):
        figure = Figure(figsize=(9, 3.6), dpi=100)
        axes = figure.subplots()
        for k, name in enumerate(names):
            entries = [summary["conditions"][name]["eval"][s].get(metric, _MISSING) for s in sets]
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
        with cli.atomic_path(path) as temporary:
            figure.savefig(temporary, format="png")
        paths.append(path)
    return paths


#: The learning curves' third panel: a metrics.csv column written every iteration whether episodes ended or not
#: (train.mappo.STEP_COLUMNS; SB3's metrics.csv has none). Before 9455b64 the copies started and ended their
#: episodes together, so one iteration's return per agent-step followed the phase of the episode and the episode
#: curves had a point per episode length only; since then each copy's first episode is cut at a random length
#: (train.mappo.first_episode_lengths). The panel draws the mean over the last ceil(max_steps / n_steps)
#: iterations, one episode length.
STEP_RETURN_COLUMN = "step_return_mean"


def episode_window(run_dir: Path) -> int:
    """Iterations per episode length of a run, ``ceil(max_steps / n_steps)`` from its ``config.json`` (1 where the
    file or a field is missing)."""
    try:
        args = json.loads((run_dir / "config.json").read_text())["args"]
        return max(1, -(-int(args["max_steps"]) // int(args["n_steps"])))
    except (OSError, ValueError, KeyError, TypeError):
        return 1


def trailing_mean(values: Sequence[float], window: int) -> list[float]:
    """The mean of each ``window`` consecutive values, ending at each value from the ``window``-th on."""
    data = np.asarray(values, dtype=float)
    if window < 1 or len(data) < window:
        return []
    sums = np.cumsum(np.concatenate([[0.0], data]))
    return list((sums[window:] - sums[:-window]) / window)


def learning_curve_rows(path: Path) -> list[dict[str, str]]:
    """The rows of a training's ``metrics.csv`` (``[]`` where the file is missing)."""
    import csv

    if not path.is_file():
        return []
    with path.open() as handle:
        return list(csv.DictReader(handle))


def _finite(value: str | None) -> bool:
    return value not in (None, "", "nan")


def learning_curves_figure(summary: dict[str, Any]):
    """The learning curves of a ``summary.json`` object's trainings, read from each run's ``metrics.csv``.

    Panels: the episode return per agent and the violations per 1000 agent-steps of the episodes that ended in
    each row, against the agent-steps trained (one line with markers per training, a colour per arm); where a
    run logs :data:`STEP_RETURN_COLUMN` (the MAPPO arms), a third panel with it, the return per agent-step of the
    rollouts, averaged over the last :func:`episode_window` iterations (one episode length), a point every iteration.

    Returns:
        A matplotlib ``Figure``; each line is labelled ``"ARM seed S"``.
    """
    from matplotlib.figure import Figure

    trainings = []  # (label, seed, rows)
    seen = set()
    for name, condition in summary["conditions"].items():
        if condition.get("scripted"):
            continue  # no training
        key = tuple(condition["training"]["runs"])
        if key in seen:
            continue  # deploy-only shares the unshielded training
        seen.add(key)
        shares = name == "unshielded" and "deploy-only" in summary["conditions"]  # the quick preset has no deploy-only
        label = "unshielded / deploy-only" if shares else name
        for seed, run in zip(summary["seeds"], condition["training"]["runs"]):
            trainings.append((label, seed, learning_curve_rows(Path(run) / "metrics.csv"), episode_window(Path(run))))
    step_panel = any(_finite(r.get(STEP_RETURN_COLUMN)) for _, _, rows, _ in trainings for r in rows)
    figure = Figure(figsize=(15 if step_panel else 10, 3.8), dpi=100)
    panels = figure.subplots(1, 3 if step_panel else 2)
    ax_return, ax_violations = panels[0], panels[1]
    colors: dict[str, str] = {}
    windows = set()
    for label, seed, rows, window in trainings:
        color = colors.setdefault(label, f"C{len(colors) % 10}")
        episodes = [r for r in rows if _finite(r.get("ep_return_mean"))]
        style = dict(color=color, lw=1, marker=".", markersize=4)
        if episodes:
            steps = [float(r["timesteps"]) for r in episodes]
            ax_return.plot(steps, [float(r["ep_return_mean"]) for r in episodes], label=f"{label} seed {seed}",
                           **style)
            ax_violations.plot(steps, [float(r["violations_per_1000_agent_steps"]) for r in episodes],
                               label=f"{label} seed {seed}", **style)
        if step_panel:
            per_step = [r for r in rows if _finite(r.get(STEP_RETURN_COLUMN))]
            means = trailing_mean([float(r[STEP_RETURN_COLUMN]) for r in per_step], window)
            if means:
                windows.add(window)
                panels[2].plot([float(r["timesteps"]) for r in per_step[window - 1:]], means,
                               label=f"{label} seed {seed}", **style)
    if not ax_return.lines:
        for axes in (ax_return, ax_violations):
            axes.text(0.5, 0.5, "no training episode finished yet\n(budget shorter than one episode)", ha="center",
                      va="center", transform=axes.transAxes)
    ax_return.set(xlabel="timesteps (agent-steps)", ylabel="episode return (per agent)", title="learning curves: return")
    ax_violations.set(xlabel="timesteps (agent-steps)", ylabel="violations / 1000 agent-steps", title="training violations")
    if step_panel:
        over = "/".join(str(w) for w in sorted(windows)) or "the"
        panels[2].set(xlabel="timesteps (agent-steps)", ylabel="return per agent-step (rollouts)",
                      title=f"MAPPO arms: return per agent-step, mean of {over} iterations")
    for axes in panels:
        axes.grid(alpha=0.3)
    handles, labels = [], []
    for axes in panels:  # one legend entry per arm, from whichever panel drew it first
        for handle, text in zip(*axes.get_legend_handles_labels()):
            arm = text.rsplit(" seed ", 1)[0]
            if arm not in labels:
                handles.append(handle)
                labels.append(arm)
    if handles:
        ax_return.legend(handles, labels, fontsize=7)
    figure.tight_layout()
    return figure


def plot_learning_curves(summary: dict[str, Any], out: Path) -> Path:
    """Write :func:`learning_curves_figure` to ``out / "learning_curves.png"`` (atomically) and return its path."""
    figure = learning_curves_figure(summary)
    path = out / "learning_curves.png"
    with cli.atomic_path(path) as temporary:
        figure.savefig(temporary, format="png")
    return path


#: The return-against-cost figure's axes: the metrics ca-compare already evaluated (cost: violations counted from
#: the actual positions, per 1000 agent-steps; return: mean episode return per agent).
RETURN_COST_METRICS = ("violations_per_1000_agent_steps", "mean_return")
#: One marker per arm, the same in every panel (cycled past twelve arms, the colour still differs).
RETURN_COST_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*", "h", "<", ">", "p")


def return_cost_figure(summary: dict[str, Any]):
    """The return-against-cost figure of a ``summary.json`` object: one panel per evaluation set, one marker
    per arm at (mean cost, mean return), with 95 % CI bars where the summary has them (over training seeds; for
    a scripted arm, hollow, over its evaluation episodes; none for a single seed).

    Args:
        summary: a :func:`summarise` object; every condition's ``eval`` holds :data:`RETURN_COST_METRICS`.

    Returns:
        A matplotlib ``Figure``; each panel's ``containers`` hold one errorbar container per arm plotted,
        labelled with the arm's name (an arm whose mean is missing on a set is left out of that panel).

    Raises:
        ValueError: the summary has no condition or no evaluation set, or lacks a metric.
    """
    from matplotlib.figure import Figure

    names, sets = list(summary.get("conditions", {})), list(summary.get("eval_sets", {}))
    if not names or not sets:
        raise ValueError("summary: the return-against-cost figure needs at least one condition and one evaluation set")
    cost_metric, return_metric = RETURN_COST_METRICS
    columns = min(3, len(sets))
    rows = -(-len(sets) // columns)
    figure = Figure(figsize=(4.2 * columns, 3.6 * rows + 0.8), dpi=100)
    panels = np.atleast_1d(figure.subplots(rows, columns, squeeze=False)).ravel()
    colors = [f"C{k % 10}" for k in range(len(names))]
    for axes, set_name in zip(panels, sets):
        for k, name in enumerate(names):
            condition = summary["conditions"][name]
            row = condition["eval"][set_name]
            missing = [m for m in RETURN_COST_METRICS if m not in row]
            if missing:
                raise ValueError(f"summary: condition {name!r} on {set_name!r} has no {missing[0]}")
            cost, value = row[cost_metric], row[return_metric]
            if cost["mean"] is None or value["mean"] is None:
                continue
            scripted = bool(condition.get("scripted"))
            axes.errorbar(cost["mean"], value["mean"], xerr=cost["ci95"], yerr=value["ci95"],
                          marker=RETURN_COST_MARKERS[k % len(RETURN_COST_MARKERS)], markersize=7, color=colors[k],
                          markerfacecolor="none" if scripted else colors[k], linestyle="none", capsize=3,
                          label=name)
        axes.set(xlabel="violations / 1000 agent-steps (cost)", ylabel="mean episode return (per agent)",
                 title=set_name)
        axes.grid(alpha=0.3)
    for axes in panels[len(sets):]:
        axes.set_visible(False)
    handles, labels = [], []
    for axes in panels[:len(sets)]:  # one legend entry per arm, from whichever panel plotted it
        for handle, label in zip(*axes.get_legend_handles_labels()):
            if label not in labels:
                handles.append(handle)
                labels.append(label)
    figure.legend(handles, labels, loc="lower center", ncol=min(len(labels), 6), fontsize=8, frameon=False)
    figure.suptitle("Return against cost per arm (mean ± 95% CI over training seeds; hollow, scripted: over episodes)",
                    fontsize=9)
    figure.tight_layout(rect=(0, 0.6 / (3.6 * rows + 0.8), 1, 0.96))  # room for the legend below, the title above
    return figure


def plot_return_cost(summary: dict[str, Any], out: Path) -> Path:
    """Write :func:`return_cost_figure` to ``out / "return_cost.png"`` (atomically) and return its path."""
    figure = return_cost_figure(summary)
    path = out / "return_cost.png"
    with cli.atomic_path(path) as temporary:
        figure.savefig(temporary, format="png")
    return path


def plot_entropy(summary: dict[str, Any], out: Path) -> Path:
    """Search task: the team belief's entropy against time, one panel per evaluation set, a line per
    condition (mean, with its 95 % CI band: over training seeds, or over episodes for a scripted one)."""
    from matplotlib.figure import Figure

    from ca_env.search import SearchParams

    sets = list(summary["eval_sets"])
    figure = Figure(figsize=(5.2 * len(sets), 4.0), dpi=100)
    panels = np.atleast_1d(figure.subplots(1, len(sets)))
    threshold = summary.get("task_params", {}).get("entropy_threshold", SearchParams().entropy_threshold)
    for axes, set_name in zip(panels, sets):
        info = summary["eval_sets"][set_name]
        for name, condition in summary["conditions"].items():
            trace = condition["entropy"][set_name]
            mean = np.asarray(trace["mean"])
            times = np.arange(len(mean)) * info["dt"]
            (line,) = axes.plot(times, mean, lw=1.2, label=name, linestyle="--" if condition.get("scripted") else "-")
            if trace["ci95"] is not None:
                half = np.asarray(trace["ci95"])
                axes.fill_between(times, mean - half, mean + half, color=line.get_color(), alpha=0.15, linewidth=0)
        axes.axhline(threshold, color="grey", linestyle=":", lw=1, label="localisation threshold")
        axes.set(xlabel="time (s)", ylabel="team belief entropy (nats, Gaussian fit)",
                 title=f"{set_name}: {info['episodes']} episodes per seed")
        axes.grid(alpha=0.3)
        axes.legend(fontsize=7)
    figure.suptitle("Entropy against time (mean, 95% CI band: over training seeds; dashed, scripted: over episodes)",
                    fontsize=9)
    figure.tight_layout()
    path = out / "entropy.png"
    with cli.atomic_path(path) as temporary:
        figure.savefig(temporary, format="png")
    return path


def _showcase_policy(condition: dict[str, Any], config: EnvConfig):
    from agents import make_policy

    if condition.get("scripted"):
        return make_policy(condition["scripted"], config)
    return make_policy(str(model_path(condition["training"]["runs"][0])), config)


def showcase(summary: dict[str, Any], out: Path, progress: bool) -> list[Path]:
    """Separation-against-time plot and GIF of each condition on one start: antipodal N = 8 (goal task),
    or the search task's first evaluation set (its GIF also draws the particles, the bearings and the target).

    Both are drawn from the one recorded, measured episode of each condition.
    """
    from ca_env.rendering import plot_separation, save_episode_gif
    from train.rollout import rollout

    search = summary.get("task", "goal") == "search"
    eval_set = SEARCH_EVAL_SETS[0] if search else eval_sets_for("goal", summary.get("dim", 2))[0]
    config = eval_set.config(TrainArgs().neighbors_observed, summary.get("env_conditions"), summary.get("task_params"),
                             summary.get("dim", 2))
    preset = PRESETS.get(summary.get("preset"), {})
    scale, frames = preset.get("showcase_scale", 1.0), preset.get("showcase_frames", 200)
    if scale != 1.0:
        config = config.replace(max_steps=max(50, int(config.max_steps * scale)))
    start = f"{eval_set.scenario} N={eval_set.n_agents}"
    paths = []
    for name, condition in summary["conditions"].items():
        result = rollout(config, _showcase_policy(condition, config), [SHOWCASE_SEED], law=condition["eval_law"],
                         shield_options=law_options(summary.get("shield_options"), condition["eval_law"]), record=True)
        times, distances = result.record.pair_distances(0)
        path = out / f"separation_{name}.png"
        trained = "scripted" if condition.get("scripted") else f"training seed {summary['seeds'][0]}"
        with cli.atomic_path(path) as temporary:  # an interrupt leaves the old file or none, never half of one
            plot_separation(times, distances, config.d_min, temporary,
                            title=f"{name}: {start}, seed {SHOWCASE_SEED} ({trained})")
        paths.append(path)
        gif = out / f"episode_{name}.gif"
        with cli.atomic_path(gif) as temporary:
            save_episode_gif(result.record, config, temporary, max_frames=frames, frame_every=3,
                             title=f"{name} ({condition['eval_law']})")
        paths.append(gif)
    return paths


def write_outputs(summary: dict[str, Any], out: Path, progress: bool = True, start: float | None = None) -> str:
    """Plots and GIFs first, then ``summary.json`` and ``summary.md`` with the total wall time."""
    plot_bars(summary, out)
    plot_learning_curves(summary, out)
    plot_return_cost(summary, out)
    if summary.get("task", "goal") == "search":
        plot_entropy(summary, out)
    showcase(summary, out, progress)
    if start is not None:
        summary["wall_time_s"] = time.perf_counter() - start
    cli.atomic_write_text(out / "summary.json", json.dumps(summary, indent=2))
    table = markdown(summary)
    cli.atomic_write_text(out / "summary.md", table)
    return table


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``ca-compare``. Exit codes: 0 done, 2 bad arguments or an ``--out`` holding other
    trainings, 130 interrupted by SIGINT (Ctrl-C), 143 by SIGTERM, in any phase (training, evaluation, figures):
    one line on stderr, no traceback; interrupted trainings keep a checkpoint, and every file written is whole
    (each is written to a temporary file and renamed)."""
    parser = build_parser()
    guard = cli.SignalGuard("ca-compare")
    phase, out = "setup", None
    with guard:
        try:
            args = cli.parse_into(parser, CompareArgs, argv)
            if args.ray is not None:  # Ray workers need not share this process's working directory
                args = replace(args, out=str(Path(args.out).resolve()))
            out = Path(args.out)
            try:
                check_reuse(args, out)
                if args.ray is not None:
                    connect_ray(args.ray, "ca-compare --ray")
                out.mkdir(parents=True, exist_ok=True)
            except (ValueError, OSError, ImportError) as error:  # ConnectionError is an OSError
                parser.error(str(error))
            start = time.perf_counter()
            preload(args)
            phase = "training"
            trained = train_all(args, out)
            phase = "evaluation"
            evaluated = evaluate_all(args, out, trained)
            phase = "figures"
            summary = summarise(args, trained, evaluated, time.perf_counter() - start)
            summary["provenance"] = made_by(argv, prog="ca-compare")
            table = write_outputs(summary, out, args.progress, start)
            guard.check()  # a signal whose exception Python dropped (SignalGuard.check) still ends the run
        except KeyboardInterrupt as error:
            guard.stop()  # a second signal while this line is written is ignored, not a traceback
            signum = cli.interrupt_signum(error)
            kept = (f"; finished trainings are kept under {out / 'runs'} and are reused when the same command runs "
                    "again" if out is not None and (out / "runs").is_dir() else "")
            print(f"ca-compare: interrupted by {signal.Signals(signum).name} during {phase}{kept}", file=sys.stderr,
                  flush=True)
            return cli.exit_code(signum)
    print(table)
    print(f"ca-compare: results in {out} ({summary['wall_time_s'] / 60:.1f} min)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
