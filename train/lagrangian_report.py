"""Figures and tables of PPO-Lagrangian runs (docs/lagrangian.md): ``python -m train.lagrangian_report``.

Reads ca-train run folders (``metrics.csv``, ``config.json``) and the ``ca-eval --json`` files beside
them, and writes into ``--out``:

* ``lambda.png``: lambda against agent-steps, one line per run;
* ``episode_cost.png``: the mean cost of the training episodes that ended (steps below d_min per agent
  and episode), with each run's limit dashed;
* ``reward_scale.png``: the mean episode return against ``lambda x episode cost``, the size of the
  cost term in the shaped reward of the older, reward-shaping Lagrangian (runs without ``algo``
  ppo-lagrangian; a plain PPO run shows its return only);
* ``report.json`` (provenance, per run: its arguments, its last lambda and the evaluations) and
  ``report.md`` (the table).

Usage::

    python -m train.lagrangian_report --run "today=results/lagr/diag-today" --run "ppo=results/lagr/ppo-1M" \
        --eval eval-heldout.json --out results/lagrangian
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path
from typing import Any, Sequence

from train import cli
from train.provenance import markdown_header, provenance

#: Evaluation metrics of the table (``ca-eval --json``'s ``metrics``).
TABLE_METRICS = ("goals_reached", "violations_per_1000_agent_steps", "episodes_with_violation", "mean_return",
                 "min_separation")


def read_metrics(run_dir: Path) -> list[dict[str, float]]:
    """``metrics.csv`` of a run as floats (an empty or missing cell as NaN).

    Raises:
        ValueError: no readable ``metrics.csv`` in ``run_dir``.
    """
    path = Path(run_dir) / "metrics.csv"
    try:
        with path.open(newline="") as handle:
            rows = list(csv.DictReader(handle))
    except OSError as error:
        raise ValueError(f"argument --run: no metrics.csv in {run_dir} ({error})") from None

    def number(text: str | None) -> float:
        try:
            return float(text)
        except (TypeError, ValueError):
            return math.nan

    return [{key: number(value) for key, value in row.items()} for row in rows]


def run_args(run_dir: Path) -> dict[str, Any]:
    """The ``args`` of a run's ``config.json`` (``{}`` when unreadable)."""
    try:
        return json.loads((Path(run_dir) / "config.json").read_text())["args"]
    except (OSError, ValueError, KeyError, TypeError):
        return {}


def cost_limit(args: dict[str, Any]) -> float | None:
    """The limit a run trained against: ``cost_limit``, or ca-train's default for ``--algo ppo-lagrangian``;
    None for a run without a Lagrangian."""
    from train.train import COST_LIMIT

    if args.get("cost_limit") is not None:  # older runs (reward-shaping Lagrangian) have no "algo"
        return float(args["cost_limit"])
    return COST_LIMIT if args.get("algo") == "ppo-lagrangian" else None


def parse_runs(specs: Sequence[str]) -> list[tuple[str, Path]]:
    """``LABEL=DIR`` pairs (``ValueError`` naming ``--run`` otherwise)."""
    runs = []
    for spec in specs:
        label, sep, folder = spec.partition("=")
        if not sep or not label or not folder:
            raise ValueError(f"argument --run: expected LABEL=DIR, got {spec!r}")
        if not Path(folder).is_dir():
            raise ValueError(f"argument --run: {folder} is not a folder")
        runs.append((label, Path(folder)))
    if not runs:
        raise ValueError("argument --run: give at least one LABEL=DIR")
    return runs


def _series(rows: list[dict[str, float]], key: str) -> tuple[list[float], list[float]]:
    points = [(row["timesteps"], row.get(key, math.nan)) for row in rows]
    points = [(x, y) for x, y in points if math.isfinite(y)]
    return [x for x, _ in points], [y for _, y in points]


def figures(runs: list[tuple[str, Path]], out: Path) -> list[Path]:
    """The three figures of the module docstring, for ``runs``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = [(label, read_metrics(folder), cost_limit(run_args(folder))) for label, folder in runs]
    paths = []
    for name, key, ylabel in (("lambda.png", "lagrange_lambda", "lambda"),
                              ("episode_cost.png", "episode_cost", "episode cost (steps below d_min per agent)")):
        figure, axes = plt.subplots(figsize=(7, 4))
        for index, (label, rows, limit) in enumerate(data):
            xs, ys = _series(rows, key)
            if not xs:  # a run without a Lagrangian has neither column
                continue
            line, = axes.plot(xs, ys, marker="." if key == "episode_cost" else None, label=label)
            if key == "episode_cost" and limit is not None:
                axes.axhline(limit, color=line.get_color(), linestyle="--", linewidth=0.8)
        axes.set_xlabel("agent-steps")
        axes.set_ylabel(ylabel)
        if axes.get_legend_handles_labels()[0]:
            axes.legend(fontsize=8)
        axes.grid(alpha=0.3)
        if key == "episode_cost":
            axes.set_title("dashed: each run's cost limit", fontsize=9)
        figure.tight_layout()
        path = out / name
        with cli.atomic_path(path) as temporary:
            figure.savefig(temporary, format="png")
        plt.close(figure)
        paths.append(path)
    figure, axes = plt.subplots(figsize=(7, 4))
    for (label, rows, _), (_, folder) in zip(data, runs):
        if run_args(folder).get("algo") == "ppo-lagrangian":
            continue  # its lambda weighs standardised advantages, not a reward term
        ended = [row for row in rows if math.isfinite(row.get("ep_return_mean", math.nan))]
        if not ended:
            continue
        xs = [row["timesteps"] for row in ended]
        line, = axes.plot(xs, [row["ep_return_mean"] for row in ended], label=f"{label}: episode return")
        shaped = [row for row in ended if math.isfinite(row.get("episode_cost", math.nan))]
        if shaped:
            axes.plot([row["timesteps"] for row in shaped],
                      [row["lagrange_lambda"] * row["episode_cost"] for row in shaped], linestyle="--",
                      color=line.get_color(), label=f"{label}: lambda x episode cost (its reward's cost term)")
    axes.set_xlabel("agent-steps")
    axes.set_ylabel("per agent and episode")
    if axes.get_legend_handles_labels()[0]:
        axes.legend(fontsize=8)
    axes.grid(alpha=0.3)
    figure.tight_layout()
    path = out / "reward_scale.png"
    with cli.atomic_path(path) as temporary:
        figure.savefig(temporary, format="png")
    plt.close(figure)
    paths.append(path)
    return paths


def summarise(runs: list[tuple[str, Path]], evals: Sequence[str]) -> list[dict[str, Any]]:
    """Per run: label, folder, the arguments that matter, the last lambda and each evaluation's metrics."""
    keys = ("algo", "cost_limit", "lagrange_lr", "lagrange_kp", "lagrange_kd", "lagrange_max", "timesteps", "seed")
    records = []
    for label, folder in runs:
        rows = read_metrics(folder)
        args = run_args(folder)
        record: dict[str, Any] = {"label": label, "run_dir": str(folder), "args": {k: args.get(k) for k in keys},
                                  "cost_limit": cost_limit(args),
                                  "trained": int(rows[-1]["timesteps"]) if rows else 0,
                                  "last_lambda": rows[-1].get("lagrange_lambda") if rows else None,
                                  "evaluations": {}}
        for name in evals:
            try:
                data = json.loads((folder / name).read_text())
            except (OSError, ValueError):
                continue
            record["evaluations"][name] = {"seeds": data.get("seeds"),
                                           **{k: data["metrics"].get(k) for k in TABLE_METRICS}}
        records.append(record)
    return records


def render(records: list[dict[str, Any]], prov: dict[str, Any]) -> str:
    """``report.md``: one row per (run, evaluation)."""
    lines = ["# PPO-Lagrangian runs", "", markdown_header(prov), "",
             "| run | limit | ki | kp | kd | trained | last lambda | evaluation (seeds) | "
             + " | ".join(TABLE_METRICS) + " |",
             "|---" * (8 + len(TABLE_METRICS)) + "|"]
    for record in records:
        args = record["args"]
        lagrangian = args.get("algo") == "ppo-lagrangian" or args.get("cost_limit") is not None
        gains = [f"{args.get(k):g}" if lagrangian and args.get(k) is not None else "-"
                 for k in ("lagrange_lr", "lagrange_kp", "lagrange_kd")]
        limit = "-" if record["cost_limit"] is None else f"{record['cost_limit']:g}"
        last = record["last_lambda"]
        last_text = "-" if last is None or not math.isfinite(last) else f"{last:.2f}"
        for name, metrics in record["evaluations"].items():
            seeds = metrics.get("seeds") or []
            where = f"{name} ({seeds[0]}..{seeds[-1]})" if seeds else name
            values = []
            for key in TABLE_METRICS:
                value = metrics.get(key)
                values.append("-" if value is None else f"{value:.3f}" if key != "violations_per_1000_agent_steps"
                              else f"{value:.2f}")
            lines.append(f"| {record['label']} | {limit} | " + " | ".join(gains)
                         + f" | {record['trained']:,} | {last_text} | {where} | " + " | ".join(values) + " |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """Write the figures, ``report.json`` and ``report.md``; exit 2 with one line on a bad argument."""
    parser = argparse.ArgumentParser(prog="python -m train.lagrangian_report", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run", action="append", default=[], metavar="LABEL=DIR",
                        help="a ca-train run folder and its label (repeatable)")
    parser.add_argument("--eval", action="append", default=[], metavar="NAME",
                        help="a ca-eval --json file name inside each run folder (repeatable)")
    parser.add_argument("--out", default="results/lagrangian", metavar="PATH", help="output folder")
    options = parser.parse_args(argv)
    try:
        runs = parse_runs(options.run)
        out = Path(options.out)
        out.mkdir(parents=True, exist_ok=True)
        prov = provenance(sys.argv[1:] if argv is None else argv, prog="python -m train.lagrangian_report")
        records = summarise(runs, options.eval)
        figures(runs, out)
    except ValueError as error:
        parser.error(str(error))
    cli.atomic_write_text(out / "report.json", json.dumps({"provenance": prov, "runs": records}, indent=2))
    cli.atomic_write_text(out / "report.md", render(records, prov))
    print(f"wrote {out / 'report.md'} and figures")
    return 0


if __name__ == "__main__":
    sys.exit(main())
