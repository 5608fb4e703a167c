"""Where learned shielded policies beat GoalSeeker on time to goal, and where they do not (issue 25, item 6).

Usage, from the repository root, after ``ca-bench train --to-solve`` has saved shielded trainings (docs/benchmarks.md,
"Time to solve"):

    python docs/solve/time_to_goal.py --models MODEL.zip,MODEL.zip [--sets NAME,...] [--episodes E]
        [--conditions PRESET] [--out PATH]
    python docs/solve/table.py results/docs/time_to_goal.json

Each policy (GoalSeeker, the scripted ``goal``, then every MODEL) flies ca-compare's evaluation sets
(:data:`train.compare.EVAL_SETS`, the same held-out reset seeds, :func:`train.compare.evaluation_cell`) under the
``robust`` law at its default options, under the ideal link or ``--conditions``'s, E episodes per set scaled as
ca-compare scales them. A row is one (set, policy) cell with every episode's figures; ``docs/solve/table.py`` turns the rows into the page's table
(:func:`paired`: a figure a policy cannot win by reaching fewer goals).
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from train import cli, compare
from train.docs_scripts import ScriptArgs, run_script
from train.grid import Cell, rollout_cell
from train.train import TrainArgs

LAW = "robust"
REFERENCE = "goal"
SET_NAMES = [s.name for s in compare.EVAL_SETS]
KEPT = ("seed", "goals_reached", "mean_time_to_goal", "violations", "min_separation", "deadlocked")


@dataclass
class TimeToGoalArgs(ScriptArgs):
    """The script's flags besides ``--out``, ``--jobs`` and ``--progress``."""

    models: list[str] = cli.list_arg(None, help="comma-separated trained models (model.zip or model.pt)",
                                     what="models")
    sets: list[str] = cli.list_arg(SET_NAMES, help="comma-separated evaluation sets of train.compare.EVAL_SETS",
                                   what="sets", choices=SET_NAMES)
    episodes: int = cli.arg(16, type=cli.positive_int, help="episodes per set before ca-compare's scaling of the "
                            "large sets")
    conditions: str | None = cli.conditions_arg(help="the link every episode flies under")

    def validate(self) -> None:
        """``ValueError`` naming the flag: a link out of EnvConfig's ranges, no model, or a model that is not a file."""
        super().validate()
        cli.check_conditions(cli.env_conditions(self.conditions, "--conditions"), "--conditions")
        if not self.models:
            raise ValueError("argument --models: give at least one trained model")
        for model in self.models:
            if not Path(model).is_file():
                raise ValueError(f"argument --models: {model!r} is not a file")


def cells(args: TimeToGoalArgs) -> list[Cell]:
    """GoalSeeker's cell, then each model's, per set: set-major, so a set's rows lie together."""
    neighbors = TrainArgs().neighbors_observed
    link = cli.env_conditions(args.conditions, "--conditions")
    return [compare.evaluation_cell(compare.EVAL_SETS[SET_NAMES.index(name)], SET_NAMES.index(name), policy, LAW, {},
                                    args.episodes, 1.0, neighbors, link)
            for name in args.sets for policy in [REFERENCE, *args.models]]


def run_cell(cell: Cell) -> dict[str, Any]:
    """One (set, policy) cell: its tags and every episode's :data:`KEPT` figures."""
    import torch

    torch.set_num_threads(1)
    result = rollout_cell(cell)
    return {"set": cell.tags["eval_set"], "policy": cell.nominal, "horizon_s": cell.max_steps * cell.dt,
            "episodes": [{key: episode[key] for key in KEPT} for episode in result.episodes]}


def summary(episodes: list[dict], horizon: float) -> dict[str, Any]:
    """Goals; mean time to goal over the episodes that reached a goal (s); the mean over vehicles of the time to
    goal with a vehicle that never reached its goal counted at the episode's end, ``horizon`` s (``censored``: a
    policy cannot lower it by reaching fewer goals); violations; deadlocked vehicles."""
    times = [e["mean_time_to_goal"] for e in episodes if e["mean_time_to_goal"] is not None]
    censored = [e["goals_reached"] * (e["mean_time_to_goal"] or 0.0) + (1.0 - e["goals_reached"]) * horizon
                for e in episodes]
    return {"goals": float(np.mean([e["goals_reached"] for e in episodes])),
            "mean_time_to_goal_s": float(np.mean(times)) if times else None,
            "censored_time_to_goal_s": float(np.mean(censored)),
            "violations": int(sum(e["violations"] for e in episodes)),
            "deadlocked": int(sum(e["deadlocked"] for e in episodes))}


def paired(model: list[dict], reference: list[dict]) -> dict[str, Any]:
    """``model`` against ``reference`` on the same seeds, over the episodes where both reached every goal: their
    count, the mean of the model's mean time to goal minus the reference's (s; negative: the model is faster;
    None without such an episode) and the episodes where the model was faster.

    Raises:
        ValueError: episodes of different seeds.
    """
    if [e["seed"] for e in model] != [e["seed"] for e in reference]:
        raise ValueError("paired episodes must have the same seeds")
    gaps = np.array([m["mean_time_to_goal"] - r["mean_time_to_goal"] for m, r in zip(model, reference)
                     if m["goals_reached"] == 1.0 and r["goals_reached"] == 1.0])
    return {"both_reached_all": int(gaps.size), "mean_difference_s": float(gaps.mean()) if gaps.size else None,
            "model_faster": int((gaps < 0).sum())}


if __name__ == "__main__":
    sys.exit(run_script(__file__, run_cell, cells, description=__doc__, spec=TimeToGoalArgs))
