"""The MAPPO shape sweep (docs/training.md, "MAPPO's shape"; rule: docs/mappo/shape_sweep_rule.md).

Trains the ``mappo`` arm exactly as ``ca-compare --preset standard`` does (``train.compare.training_args``: its env,
scene mix and seeds) with the MAPPO shape given here in place of ``train.compare.MAPPO_SHAPE``, and evaluates it as
ca-compare evaluates it (``train.compare.evaluation_cell``: antipodal-8 and random-8, no shield) on validation
starts (``VALIDATION_SEED_BASE + 100 k + e``, 16 episodes; the shape is chosen on these) and on the held-out starts
ca-compare reports (``EVAL_SEED_BASE + 100 k + e``, 8 episodes; reported, never used to choose).

Usage, from the repository root:

    python docs/mappo/shape_sweep.py grid OUT --cells A,B,C,D --seeds 0,1   # train + evaluate every cell x seed
    python docs/mappo/shape_sweep.py table RUN [RUN ...] --out docs/mappo/shape_sweep.json
    python docs/mappo/shape_sweep.py plot RUN [RUN ...] --out docs/mappo/curves.png  # training curves per run
"""
import argparse
import csv
import json
import math
import sys
from dataclasses import replace
from pathlib import Path

from train import cli, compare
from train.provenance import provenance


SETS, METRICS = compare.SWEEP_SETS, compare.SWEEP_METRICS
#: The cells: MAPPO shapes (TrainArgs overrides). A: train.compare.MAPPO_SHAPE before the sweep; B: the SB3 arms'
#: own shape in the standard preset (ca-train's defaults); C, D: SB3's update density (about 9 gradient steps per
#: 1000 agent-steps, against A's 3.9) with many copies per entry.
CELLS = {
    "A": {"n_envs": 16, "n_steps": 32, "batch_size": 1024, "n_epochs": 4, "learning_rate": 1e-3},
    "B": {"n_envs": 2, "n_steps": 128, "batch_size": 1152, "n_epochs": 10, "learning_rate": 5e-4},
    "C": {"n_envs": 16, "n_steps": 32, "batch_size": 1024, "n_epochs": 10, "learning_rate": 5e-4},
    "D": {"n_envs": 8, "n_steps": 64, "batch_size": 1152, "n_epochs": 10, "learning_rate": 5e-4},
}


def train_run(out: Path, seed: int, shape: dict, timesteps: int | None = None) -> None:
    """Train the mappo arm's training of ``seed`` at ``shape`` into ``out`` (the standard preset's agent-steps)."""
    condition = compare.ALL_CONDITIONS["mappo"]
    steps = compare.PRESETS["standard"]["timesteps"] if timesteps is None else timesteps
    args = replace(compare.training_args(condition, seed, steps, out.parent), run_dir=str(out), **shape)
    args.validate()
    compare.train_and_record(args)


def evaluate(run: Path) -> dict:
    """Held-out and validation metrics of ``run``'s model on :data:`SETS`, ``{split: {set: metrics}}``
    (:func:`train.compare.split_metrics`)."""
    return compare.split_metrics(str(compare.model_path(run)), "mappo", SETS, METRICS)


def curve(run: Path, parts: int = 10) -> list[dict]:
    """The training episodes' goals and return in ``parts`` equal slices of the iterations (metrics.csv; rows
    without a finished episode skipped): the learning curve in a few numbers, to see whether it flattens."""
    rows = list(csv.DictReader((run / "metrics.csv").open()))
    out = []
    for p in range(parts):
        chunk = rows[len(rows) * p // parts:len(rows) * (p + 1) // parts]
        goals = [float(r["goals_reached"]) for r in chunk if r["goals_reached"] not in ("", "nan")]
        goals = [g for g in goals if math.isfinite(g)]
        out.append({"timesteps": int(chunk[-1]["timesteps"]),
                    "goals": sum(goals) / len(goals) if goals else None})
    return out


def grid(root: Path, cells: list[str], seeds: list[int]) -> None:
    """Every cell x seed under ``root``, one at a time, each trained and evaluated unless done already."""
    for name in cells:
        for seed in seeds:
            out = root / f"{name}-seed{seed}"
            if not (out / "train_result.json").is_file():
                train_run(out, seed, CELLS[name])
            if not (out / "eval-std.json").is_file():
                cli.atomic_write_text(out / "eval-std.json", json.dumps(evaluate(out), indent=1))
            print("done", out, flush=True)


def table(runs: list[Path], out: Path | None) -> None:
    """Print one markdown row per run (and per cell: the means over its seeds) and write them with provenance."""
    rows = []
    for run in runs:
        config = json.loads((run / "config.json").read_text())["args"]
        result = json.loads((run / "train_result.json").read_text())
        rows.append({"run": run.name, "cell": run.name.split("-")[0], "seed": config["seed"],
                     "shape": {k: config[k] for k in CELLS["A"]}, "agent_steps_per_s": result["agent_steps_per_s"],
                     "eval": json.loads((run / "eval-std.json").read_text()), "curve": curve(run)})

    def f(x, d=3):
        return "-" if x is None else f"{x:.{d}f}"

    print("| run | val goals A8 | val goals R8 | val mean | held goals A8 | held goals R8 | held viol A8 | "
          "held viol R8 | train goals at 50/70/90/100 % | agent-steps/s |")
    print("|---" * 10 + "|")
    for r in rows:
        v, h, c = r["eval"]["validation"], r["eval"]["heldout"], r["curve"]
        cells = [r["run"], f(v["antipodal-8"]["goals_reached"]), f(v["random-8"]["goals_reached"]),
                 f((v["antipodal-8"]["goals_reached"] + v["random-8"]["goals_reached"]) / 2),
                 f(h["antipodal-8"]["goals_reached"]), f(h["random-8"]["goals_reached"]),
                 f(h["antipodal-8"]["violations_per_1000_agent_steps"], 1),
                 f(h["random-8"]["violations_per_1000_agent_steps"], 1),
                 "/".join(f(c[i]["goals"], 2) for i in (4, 6, 8, 9)), f(r["agent_steps_per_s"], 0)]
        print("| " + " | ".join(cells) + " |")
    means = {}
    for name in sorted({r["cell"] for r in rows}):
        mine = [r for r in rows if r["cell"] == name]
        means[name] = {split: {s: sum(r["eval"][split][s]["goals_reached"] for r in mine) / len(mine) for s in SETS}
                       for split in ("validation", "heldout")}
        means[name]["seeds"] = [r["seed"] for r in mine]
        v = means[name]["validation"]
        print(f"cell {name} (seeds {means[name]['seeds']}): validation goals A8 {v['antipodal-8']:.3f}, "
              f"R8 {v['random-8']:.3f}, mean {(v['antipodal-8'] + v['random-8']) / 2:.3f}")
    if out is not None:
        cli.atomic_write_text(out, json.dumps({"provenance": provenance(), "cells": CELLS, "rows": rows,
                                               "cell_means": means}, indent=1))


def plot(runs: list[Path], out: Path, window: int = 16) -> None:
    """Each run's training curve: the return per agent-step of its rollouts (``step_return_mean``, a running mean
    over ``window`` iterations, one 500-step episode of 32-step rollouts) and its iterations' finished episodes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(1, 3, figsize=(16, 4.2))
    colours = {}
    for run in runs:
        rows = list(csv.DictReader((run / "metrics.csv").open()))
        steps = np.array([float(r["timesteps"]) for r in rows])
        ret = np.array([float(r["step_return_mean"]) for r in rows])
        cell = run.name.split("-")[0]
        colour = colours.setdefault(cell, f"C{len(colours)}")
        label = cell if sum(1 for r in runs if r.name.split("-")[0] == cell and r < run) == 0 else None
        axes[0].plot(steps, ret, color=colour, lw=0.6, alpha=0.7, label=label)
        k = min(window, len(ret))
        smooth = np.convolve(ret, np.ones(k) / k, mode="valid")
        axes[1].plot(steps[k - 1:], smooth, color=colour, label=label)
        axes[2].plot(steps, [float(r["episodes"]) for r in rows], color=colour, lw=0.8, label=label)
    axes[0].set(title="return per agent-step of each rollout", xlabel="agent-steps", ylabel="mean reward per step")
    axes[1].set(title=f"the same, running mean of {window} iterations", xlabel="agent-steps")
    axes[2].set(title="training episodes finished per iteration", xlabel="agent-steps", ylabel="episodes")
    for axis in axes:
        axis.grid(alpha=0.3)
        axis.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    g = sub.add_parser("grid")
    g.add_argument("root", type=Path)
    g.add_argument("--cells", default="A,B,C,D")
    g.add_argument("--seeds", default="0,1")
    t = sub.add_parser("table")
    t.add_argument("runs", nargs="+", type=Path)
    t.add_argument("--out", type=Path)
    pl = sub.add_parser("plot")
    pl.add_argument("runs", nargs="+", type=Path)
    pl.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    if args.command == "plot":
        plot(args.runs, args.out)
        return 0
    if args.command == "grid":
        cells = [c for c in args.cells.split(",") if c]
        unknown = [c for c in cells if c not in CELLS]
        if unknown:
            print(f"shape_sweep: argument --cells: unknown {unknown}, choose from {sorted(CELLS)}", file=sys.stderr)
            return 2
        grid(args.root, cells, [int(s) for s in args.seeds.split(",")])
    else:
        table(args.runs, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
