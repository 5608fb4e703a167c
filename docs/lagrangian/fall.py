"""Why PPO-Lagrangian fell after its peak (docs/lagrangian.md, "Why it fell after its peak").

``run`` trains the ``ppo-lagrangian`` arm exactly as ``ca-bench train --to-solve --arms ppo-lagrangian --full-curve``
does (``train.bench.bench_to_solve``: ca-compare's mix, the fast PPO shape, a check under the robust shield on the 16
held-out random-8 starts after every ``--eval-every`` chunk) and keeps the run folder (its ``metrics.csv``: lambda,
the cost, the cost critic's fit, the advantages' scales and the actor's std per rollout). Two flags put back, for
the diagnosis only, what the code did when the fall was seen (2026-12-24, commits 0453dbc / 28da39d):

* ``--old-seeding``: every chunk's ``--resume`` reseeds its envs with the run's seed (before f43eaa3), so every
  chunk starts on the same starts (``train.train.resume_seed`` replaced by its old ``seed * 100000 + 7``);
* ``--lagrange-max 100``: the cap on lambda before 00753cf (1 from then, 0.5 since the cap sweep, c55ead9:
  ``train.lagrangian_defaults.LAGRANGE_MAX``; the runs of the page were made at limit 5, ki 0.001, the defaults
  before 461b79d, which ``run`` takes from ca-compare's arm: rerun them at a commit before 461b79d);
* ``--old-pairing``: the cost critic regresses on step-major returns against the env-major observations PPO's
  update leaves in the rollout buffer (before the fix of ``train.lagrangian.cost_critic_data``), so row ``i``
  pairs one agent-step's observation with another's target.

(``ca-bench train --to-solve ... --folder F --json F/solve.json`` makes a folder ``plot`` and ``table`` read as well.)

``plot`` draws lambda, the cost estimate, the goals at the checks, the cost critic's explained variance,
the actor's std and the weight ``1 / (1 + lambda)`` of the reward advantage against agent-steps for one or more
runs; ``table`` prints, per check, the held-out goals and the means of the rollouts of the chunk before it.

Usage, from the repository root (``PYTHONPATH=$PWD``):

    python docs/lagrangian/fall.py run results/lagfall/old --old-seeding --old-pairing --lagrange-max 100 --budget 2000000
    python docs/lagrangian/fall.py plot LABEL=results/lagfall/old ... --out docs/lagrangian/fall.png
    python docs/lagrangian/fall.py table LABEL=results/lagfall/old ... --json docs/lagrangian/fall.json
    python docs/lagrangian/fall.py evaluate results/lagfall/old ...   # FOLDER/eval-noshield.json: no shield
"""
import argparse
import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

from train import bench, cli, lagrangian
from train import train as train_module
from train.provenance import provenance

#: metrics.csv columns averaged over each chunk by ``table``.
CHUNK_COLUMNS = ("lagrange_lambda", "cost_estimate", "episode_cost", "goals_reached", "ep_return_mean",
                 "violations_per_1000_agent_steps",
                 "cost_explained_variance", "cost_value_mean", "cost_return_mean", "reward_advantage_std",
                 "cost_advantage_std", "advantage_correlation", "policy_std", "policy_entropy")


def old_pairing(rollout_buffer, cost_buffer):
    """The cost critic's data as it was before the fix: returns step-major whatever the observations' layout."""
    observations = rollout_buffer.observations
    return observations.reshape(-1, observations.shape[-1]), np.asarray(cost_buffer.returns).reshape(-1)


def run(args) -> None:
    if args.old_seeding:
        train_module.resume_seed = lambda seed, trained: int(seed) * 100_000 + 7  # as before f43eaa3
    if args.old_pairing:
        lagrangian.cost_critic_data = old_pairing
    made_by = provenance(sys.argv[1:], prog="python docs/lagrangian/fall.py")
    overrides = {} if args.lagrange_max is None else {"lagrange_max": args.lagrange_max}
    rows = bench.bench_to_solve(["ppo-lagrangian"], args.budget, args.eval_every, args.seed, args.episodes,
                                folder=str(args.out), progress=True, full_curve=True, **overrides)
    out = {"old_seeding": args.old_seeding, "old_pairing": args.old_pairing, "lagrange_max": args.lagrange_max,
           "rows": rows, "provenance": made_by}
    cli.atomic_write_text(Path(args.out) / "solve.json", json.dumps(out, indent=2))


def load(spec: str) -> tuple[str, list[dict], list[dict]]:
    """``LABEL=FOLDER`` -> label, the run's metrics.csv rows (floats) and its bench row (``checks``,
    ``reference_goals``, ...)."""
    label, _, folder = spec.partition("=")  # (an unshielded PPO folder too: its Lagrangian columns are NaN)
    folder = Path(folder or label)
    runs = sorted((folder / "runs").iterdir())  # the one arm's run folder (bench_to_solve's runs/KEY-seedS)
    with (runs[0] / "metrics.csv").open() as handle:
        rows = [{k: float(v) if v not in ("", None) else math.nan for k, v in row.items()} for row in csv.DictReader(handle)]
    data = json.loads((folder / "solve.json").read_text())  # run's, or ca-bench's own JSON (a list of rows)
    return label, rows, (data["rows"] if isinstance(data, dict) else data)[0]


def series(rows: list[dict], column: str) -> tuple[np.ndarray, np.ndarray]:
    steps = np.array([r["timesteps"] for r in rows])
    return steps, np.array([r.get(column, math.nan) for r in rows])


def smooth(values: np.ndarray, width: int = 8) -> np.ndarray:
    """Trailing mean over ``width`` rollouts (NaNs skipped): the cost estimate swings with the episodes' phase."""
    out = np.full(len(values), math.nan)
    for i in range(len(values)):
        window = values[max(0, i - width + 1):i + 1]
        window = window[np.isfinite(window)]
        if len(window):
            out[i] = window.mean()
    return out


def plot(args) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [load(spec) for spec in args.runs]
    fig, axes = plt.subplots(3, 2, figsize=(12, 10), sharex=True)
    panels = [("lagrange_lambda", "lambda", False), ("cost_estimate", "J_c estimate (8-rollout mean), limit 5", True),
              (None, "goals at the checks (held-out random-8, robust shield); target 0.928", False),
              ("cost_explained_variance", "cost critic: explained variance (8-rollout mean)", True),
              ("policy_std", "actor std (m/s^2)", False), ("weight", "weight of A_r: 1 / (1 + lambda)", False)]
    for ax, (column, title, smoothed) in zip(axes.flat, panels):
        for k, (label, rows, row) in enumerate(runs):
            color, checks = f"C{k}", row["checks"]
            if column is None:
                ax.plot([c["agent_steps"] for c in checks], [c["goals"] for c in checks], "-o", color=color, ms=3)
                continue
            if column == "weight":
                steps, values = series(rows, "lagrange_lambda")
                values = 1.0 / (1.0 + values)
            else:
                steps, values = series(rows, column)
            ax.plot(steps, smooth(values) if smoothed else values, color=color, label=label)
        if column == "cost_estimate":
            ax.axhline(5.0, color="k", lw=0.8, ls="--")
        if column is None:
            ax.axhline(bench.SOLVE_FRACTION * runs[0][2]["reference_goals"], color="k", lw=0.8, ls="--")
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
    handles = [plt.Line2D([], [], color=f"C{k}", label=label) for k, (label, _, _) in enumerate(runs)]
    axes[0, 0].legend(handles=handles, fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("agent-steps")
    fig.suptitle("ppo-lagrangian (and unshielded PPO), ca-bench train --to-solve --full-curve; seed 0 unless labelled", fontsize=11)
    fig.tight_layout()
    with cli.atomic_path(args.out) as temporary:
        fig.savefig(temporary, dpi=90)
    plt.close(fig)


def table(args) -> None:
    out = {"runs": {}, "provenance": provenance(sys.argv[1:], prog="python docs/lagrangian/fall.py")}
    for spec in args.runs:
        label, rows, row = load(spec)
        checks = row["checks"]
        print(f"\n{label}\n| agent-steps | held-out goals | " + " | ".join(CHUNK_COLUMNS) + " |")
        print("|---" * (len(CHUNK_COLUMNS) + 2) + "|")
        lines, start = [], 0
        for check in checks:
            chunk = [r for r in rows if start < r["timesteps"] <= check["agent_steps"]]
            start = check["agent_steps"]
            means = {}
            for column in CHUNK_COLUMNS:
                values = np.array([r.get(column, math.nan) for r in chunk])
                values = values[np.isfinite(values)]
                means[column] = float(values.mean()) if len(values) else math.nan
            lines.append({"agent_steps": check["agent_steps"], "heldout_goals": check["goals"], **means})
            print(f"| {check['agent_steps']:,} | {check['goals']:.3f} | "
                  + " | ".join(f"{means[c]:.3g}" for c in CHUNK_COLUMNS) + " |")
        out["runs"][label] = lines
    if args.json:
        cli.atomic_write_text(args.json, json.dumps(out, indent=2))


def evaluate(args) -> None:
    """The to-solve check's config and starts (held-out random-8, seeds 10100..), the run's final model, no shield:
    goals and violations (pair-steps closer than d_min per 1000 agent-steps, from the actual positions)."""
    from agents import make_policy
    from ca_env import EnvConfig
    from train import compare
    from train.rollout import rollout

    eval_set = next(s for s in compare.EVAL_SETS if s.name == bench.SOLVE_SET)
    config = eval_set.config(EnvConfig.neighbors_observed)
    seeds = [compare.EVAL_SEED_BASE + 100 * compare.EVAL_SETS.index(eval_set) + e for e in range(args.episodes)]
    for folder in args.folders:
        run = sorted((Path(folder) / "runs").iterdir())[0]
        result = rollout(config, make_policy(str(compare.model_path(run)), config), seeds, law="none")
        metrics = {k: float(result.metrics[k]) for k in ("goals_reached", "violations_per_1000_agent_steps",
                                                         "min_separation", "mean_return")}
        record = {"run": str(run), "seeds": seeds, "law": "none", "metrics": metrics,
                  "provenance": provenance(sys.argv[1:], prog="python docs/lagrangian/fall.py")}
        cli.atomic_write_text(Path(folder) / "eval-noshield.json", json.dumps(record, indent=2))
        print(folder, json.dumps(metrics))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="fall.py", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run")
    r.add_argument("out", type=Path)
    r.add_argument("--old-seeding", action="store_true")
    r.add_argument("--old-pairing", action="store_true")
    r.add_argument("--budget", type=int, default=2_000_000)
    r.add_argument("--eval-every", type=int, default=200_000)
    r.add_argument("--episodes", type=int, default=16)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--lagrange-max", type=float, default=None,
                   help="the cap on lambda (default: ca-train's, 1; 100 was the cap before 00753cf)")
    p = sub.add_parser("plot")
    p.add_argument("runs", nargs="+")
    p.add_argument("--out", required=True)
    t = sub.add_parser("table")
    t.add_argument("runs", nargs="+")
    t.add_argument("--json")
    e = sub.add_parser("evaluate")
    e.add_argument("folders", nargs="+")
    e.add_argument("--episodes", type=int, default=16)
    args = parser.parse_args(argv)
    {"run": run, "plot": plot, "table": table, "evaluate": evaluate}[args.command](args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
