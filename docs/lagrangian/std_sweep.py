"""The standard preset's Lagrangian sweep (docs/lagrangian.md, "The standard preset's Lagrangian").

Trains the ``ppo-lagrangian`` arm exactly as ``ca-compare --preset standard`` does (``train.compare.training_args``:
its env, scene mix and PPO shape), with the cost limit and PID gains given here, and evaluates a trained model as
ca-compare evaluates it (``train.compare.evaluation_cell``: antipodal-8 and random-8, no shield), on the held-out
starts ca-compare reports (seeds ``EVAL_SEED_BASE + 100 k + e``, 8 episodes) and on validation starts
(``VALIDATION_SEED_BASE + 100 k + e``, 16 episodes), which the default is chosen on.

Usage, from the repository root:

    python docs/lagrangian/std_sweep.py train OUT --seed 0 --cost-limit 2.5 --ki 0.001 --kp 0.01 --kd 0.01
    python docs/lagrangian/std_sweep.py eval RUN [RUN ...]      # writes RUN/eval-std.json
    python docs/lagrangian/std_sweep.py mix RUN [RUN ...]       # writes RUN/eval-mix.json (each training entry)
    python docs/lagrangian/std_sweep.py table RUN [RUN ...] --out results/lagr-std/sweep.json

``table`` prints one markdown row per run (limit, gains, lambda at the end, the training episode cost of the last
30 % of the rollouts, goals and violations on both sets' validation and held-out starts) and writes them with
provenance.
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
from train.train import TrainArgs

#: Validation starts: far from the held-out ones (10_000 + 100 k + e) and from every training seed.
VALIDATION_SEED_BASE = compare.VALIDATION_SEED_BASE
SETS, METRICS = compare.SWEEP_SETS, compare.SWEEP_METRICS


def train_run(out: Path, seed: int, limit: float, ki: float, kp: float, kd: float, cap: float | None = None,
              timesteps: int | None = None) -> None:
    """Train the ppo-lagrangian arm's training of ``seed`` with the given limit, gains and cap on lambda (``cap``;
    None: ca-train's default) into ``out``, for ``timesteps`` agent-steps (None: the standard preset's)."""
    condition = compare.ALL_CONDITIONS["ppo-lagrangian"]
    settings = compare.PRESETS["standard"]
    steps = settings["timesteps"] if timesteps is None else timesteps
    args = compare.training_args(condition, seed, steps, out.parent, cost_limit=limit)
    args = replace(args, run_dir=str(out), lagrange_lr=ki, lagrange_kp=kp, lagrange_kd=kd)
    if cap is not None:
        args = replace(args, lagrange_max=cap)
    compare.train_and_record(args)


def evaluate(run: Path) -> dict:
    """Held-out and validation metrics of ``run``'s model on :data:`SETS`, ``{split: {set: metrics}}``
    (:func:`train.compare.split_metrics`)."""
    return compare.split_metrics(str(compare.model_path(run)), "ppo-lagrangian", SETS, METRICS)


def evaluate_mix(run: Path, episodes: int = 8) -> dict:
    """``run``'s model, no shield, on each entry of the standard preset's training mix (random and antipodal,
    N = 4, 6, 8, 500 steps) from starts apart from the validation and held-out ones: ``{"scenario-N": metrics}``."""
    from train.train import TRAIN_SCENARIO_PARAMS

    settings = compare.PRESETS["standard"]
    policy = str(compare.model_path(run))
    result = {}
    for scenario in ("random", "antipodal"):
        for k, n in enumerate((4, 6, 8)):
            eval_set = compare.EvalSet(f"{scenario}-{n}", scenario, n, 500, TRAIN_SCENARIO_PARAMS[scenario], "mix")
            cell = compare.evaluation_cell(eval_set, k, policy, "none", {}, episodes, settings["max_steps_scale"],
                                           TrainArgs().neighbors_observed, {}, {}, 2, arm="ppo-lagrangian")
            cell = replace(cell, seeds=tuple(VALIDATION_SEED_BASE + 5000 + 100 * k + e for e in range(episodes)))
            row = compare.evaluate_cell(cell)
            result[eval_set.name] = {m: row[m] for m in METRICS}
    return result


def training_tail(run: Path, fraction: float = 0.3) -> dict:
    """Lambda at the end, and the means over the last ``fraction`` of the rollouts of the training episode cost,
    goals and violations per 1000 agent-steps (metrics.csv; NaN rows, those without a finished episode, skipped)."""
    rows = list(csv.DictReader((run / "metrics.csv").open()))
    tail = rows[int(len(rows) * (1 - fraction)):]

    def mean(key: str) -> float | None:
        values = [float(r[key]) for r in tail if r.get(key) not in (None, "", "nan")]
        values = [v for v in values if math.isfinite(v)]
        return sum(values) / len(values) if values else None

    last = rows[-1]
    return {"timesteps": int(last["timesteps"]), "lambda_end": float(last.get("lagrange_lambda") or "nan"),
            "lambda_max": max(float(r.get("lagrange_lambda") or "nan") for r in rows),
            "episode_cost": mean("episode_cost"), "cost_estimate": mean("cost_estimate"),
            "goals": mean("goals_reached"),
            "violations": mean("violations_per_1000_agent_steps"), "wall_time_s": float(last["wall_time_s"])}


def cell_name(limit: float, ki: float, cap: float, seed: int) -> str:
    """The run folder's name of one grid cell, e.g. ``limit5-ki0.001-cap1-seed0``."""
    return f"limit{limit:g}-ki{ki:g}-cap{cap:g}-seed{seed}"


def parse_cell(text: str) -> tuple[float, float, float]:
    """``LIMIT:KI:CAP`` as three floats (the limit and ki >= 0, the cap > 0).

    Raises:
        ValueError: naming ``--cell``, for anything else.
    """
    parts = text.split(":")
    try:
        limit, ki, cap = (float(p) for p in parts)
    except ValueError:
        raise ValueError(f"argument --cell: LIMIT:KI:CAP, three numbers, got {text!r}") from None
    if not all(math.isfinite(v) for v in (limit, ki, cap)) or limit < 0 or ki < 0 or cap <= 0:
        raise ValueError(f"argument --cell: a limit and ki >= 0 and a cap > 0, got {text!r}")
    return limit, ki, cap


def grid_job(job: tuple) -> str:
    """Train (unless ``train_result.json`` is there) and evaluate (unless ``eval-std.json`` is) one grid cell;
    ``job`` is ``(out, seed, limit, ki, kp, kd, cap)``; returns the run folder."""
    out, seed, limit, ki, kp, kd, cap = job
    if not (out / "train_result.json").is_file():
        train_run(out, seed, limit, ki, kp, kd, cap)
    if not (out / "eval-std.json").is_file():
        cli.atomic_write_text(out / "eval-std.json", json.dumps(evaluate(out), indent=1))
    return str(out)


def grid(root: Path, cells: list[tuple[float, float, float]], seeds: list[int], kp: float, kd: float,
         jobs: int) -> None:
    """Every cell (limit, ki, cap) x seed under ``root``, ``jobs`` processes at a time (train.executor), in the
    order given (the seeds of a cell together)."""
    from train.executor import iter_jobs

    todo = [(root / cell_name(limit, ki, cap, seed), seed, limit, ki, kp, kd, cap)
            for limit, ki, cap in cells for seed in seeds]
    for _, run in iter_jobs(grid_job, todo, workers=jobs, labels=[j[0].name for j in todo]):
        print("done", run, flush=True)


def table(runs: list[Path], out: Path | None) -> None:
    """Print one markdown row per run and write them, with provenance, to ``out``."""
    rows = []
    for run in runs:
        config = json.loads((run / "config.json").read_text())["args"]
        ev = json.loads((run / "eval-std.json").read_text())
        rows.append({"run": str(run), "algo": config["algo"], "seed": config["seed"],
                     "cost_limit": config.get("cost_limit"), "ki": config.get("lagrange_lr"),
                     "cap": config.get("lagrange_max"),
                     "kp": config.get("lagrange_kp"), "kd": config.get("lagrange_kd"),
                     "training": training_tail(run), "eval": ev})

    def f(x, d=2):
        return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{d}f}"

    print("| run | limit | ki | kp | lambda end | train ep. cost | val goals A8 | val viol A8 | val goals R8 | "
          "val viol R8 | held goals A8 | held viol A8 | held goals R8 | held viol R8 |")
    print("|---" * 14 + "|")
    for r in rows:
        lagr = r["algo"] == "ppo-lagrangian"
        t, v, h = r["training"], r["eval"]["validation"], r["eval"]["heldout"]
        cells = [Path(r["run"]).name, f(r["cost_limit"], 2) if lagr else "-", f(r["ki"], 4) if lagr else "-",
                 f(r["kp"], 3) if lagr else "-", f(t["lambda_end"]) if lagr else "-",
                 f(t["episode_cost"], 1) if lagr else "-"]
        for split in (v, h):
            for s in SETS:
                cells += [f(split[s]["goals_reached"], 3), f(split[s]["violations_per_1000_agent_steps"], 1)]
        print("| " + " | ".join(cells) + " |")
    if out is not None:
        cli.atomic_write_text(out, json.dumps({"provenance": provenance(), "rows": rows}, indent=1))


def _mean(values: list) -> float:
    return sum(values) / len(values)


def reference(path: Path) -> dict:
    """Unshielded PPO's figures, means over the ``algo == "ppo"`` rows of an earlier ``table`` JSON (the
    trainings of docs/compare, ``std_sweep.json``): ``{"seeds": [...], split: {set: {goals, violations}}}``."""
    rows = [r for r in json.loads(path.read_text())["rows"] if r["algo"] == "ppo"]
    if not rows:
        raise ValueError(f"argument --reference: no unshielded PPO row in {path}")
    out = {"seeds": [r["seed"] for r in rows]}
    for split in ("validation", "heldout"):
        out[split] = {s: {"goals": _mean([r["eval"][split][s]["goals_reached"] for r in rows]),
                          "violations": _mean([r["eval"][split][s]["violations_per_1000_agent_steps"]
                                               for r in rows])} for s in SETS}
    return out


def settings(runs: list[Path]) -> list[dict]:
    """The runs grouped by setting (limit, ki, kp, kd, cap), with the means over each setting's seeds of the
    validation and held-out goals and violations, lambda at the end and the training tail (:func:`training_tail`).
    """
    groups: dict[tuple, list] = {}
    for run in runs:
        config = json.loads((run / "config.json").read_text())["args"]
        key = (config["cost_limit"], config["lagrange_lr"], config["lagrange_kp"], config["lagrange_kd"],
               config["lagrange_max"])
        groups.setdefault(key, []).append((config["seed"], training_tail(run),
                                           json.loads((run / "eval-std.json").read_text()), str(run)))
    out = []
    for (limit, ki, kp, kd, cap), members in groups.items():
        row = {"limit": limit, "ki": ki, "kp": kp, "kd": kd, "cap": cap, "seeds": [m[0] for m in members],
               "runs": [m[3] for m in members]}
        for key in ("lambda_end", "lambda_max", "cost_estimate", "episode_cost", "goals", "violations"):
            row["train_" + key] = _mean([m[1][key] for m in members])
        for split in ("validation", "heldout"):
            row[split] = {}
            for s in SETS:
                goals = [m[2][split][s]["goals_reached"] for m in members]
                viol = [m[2][split][s]["violations_per_1000_agent_steps"] for m in members]
                row[split][s] = {"goals": _mean(goals), "violations": _mean(viol), "goals_per_seed": goals,
                                 "violations_per_seed": viol}
        out.append(row)
    return out


def choose(rows: list[dict], ref: dict) -> tuple[dict | None, int]:
    """The rule of docs/lagrangian/cap_sweep_rule.md on the validation means: ``(chosen row, step)``, the step
    (1 or 2) that chose it; ``(None, 0)`` when neither step leaves a row. The control (ki = kp = kd = 0: lambda
    stays 0) is never chosen."""
    rows = [r for r in rows if (r["ki"], r["kp"], r["kd"]) != (0, 0, 0)]

    def goals(r):
        return _mean([r["validation"][s]["goals"] for s in SETS])

    for step, bars in ((1, SETS), (2, ("antipodal-8",))):
        eligible = [r for r in rows
                    if all(r["validation"][s]["goals"] >= 0.8 for s in SETS)
                    and all(r["validation"][s]["violations"] < ref["validation"][s]["violations"] for s in bars)]
        if eligible:
            best = max(goals(r) for r in eligible)
            tied = [r for r in eligible if goals(r) >= best - 0.01]
            return min(tied, key=lambda r: r["validation"]["random-8"]["violations"]), step
    return None, 0


def label(row: dict) -> str:
    """A setting's short name, e.g. ``limit 5, ki 0.001, cap 1`` (kp and kd when they are not 0.01)."""
    if (row["ki"], row["kp"], row["kd"]) == (0, 0, 0):
        return "lambda 0 (control: ki = kp = kd = 0)"
    text = f"limit {row['limit']:g}, ki {row['ki']:g}, cap {row['cap']:g}"
    if (row["kp"], row["kd"]) != (0.01, 0.01):
        text += f", kp {row['kp']:g}, kd {row['kd']:g}"
    return text


def summary(runs: list[Path], ref_path: Path, out: Path | None, plot: Path | None) -> None:
    """Print the per-setting table (means over seeds) with unshielded PPO's row and the rule's choice; write
    them with provenance to ``out`` and the goals-against-violations figure to ``plot``."""
    ref = reference(ref_path)
    rows = settings(runs)
    chosen, step = choose(rows, ref)

    def f(x, d=2):
        return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{d}f}"

    print("| setting | seeds | lambda end | J_c est. | train ep. cost | val A8 goals / viol. | val R8 goals / viol. | "
          "held-out A8 goals / viol. | held-out R8 goals / viol. |")
    print("|---" * 9 + "|")
    cells = [f"unshielded PPO (docs/compare's trainings)", ",".join(map(str, ref["seeds"])), "-", "-", "-"]
    for split in ("validation", "heldout"):
        cells += [f"{f(ref[split][s]['goals'], 3)} / {f(ref[split][s]['violations'], 1)}" for s in SETS]
    print("| " + " | ".join(cells) + " |")
    for r in rows:
        name = label(r) + (" **(chosen)**" if r is chosen else "")
        cells = [name, ",".join(map(str, r["seeds"])), f(r["train_lambda_end"]), f(r["train_cost_estimate"], 1),
                 f(r["train_episode_cost"], 1)]
        for split in ("validation", "heldout"):
            cells += [f"{f(r[split][s]['goals'], 3)} / {f(r[split][s]['violations'], 1)}" for s in SETS]
        print("| " + " | ".join(cells) + " |")
    print(f"chosen (step {step}):", label(chosen) if chosen else None)
    if out is not None:
        cli.atomic_write_text(out, json.dumps({"provenance": provenance(), "reference": ref, "settings": rows,
                                               "chosen": None if chosen is None else label(chosen),
                                               "rule_step": step}, indent=1))
    if plot is not None:
        plot_settings(rows, ref, chosen, plot)


def plot_settings(rows: list[dict], ref: dict, chosen: dict | None, path: Path) -> None:
    """Goals against violations per 1000 agent-steps, one panel per split and set: each setting's mean (a
    marker, labelled) and its seeds (small dots), unshielded PPO's mean (a black star)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 9))
    colors = plt.get_cmap("tab20")(range(len(rows)))
    for i, split in enumerate(("validation", "heldout")):
        for j, s in enumerate(SETS):
            ax = axes[i][j]
            for r, c in zip(rows, colors):
                cell = r[split][s]
                ax.scatter(cell["violations_per_seed"], cell["goals_per_seed"], s=12, color=c, alpha=0.5)
                ax.scatter([cell["violations"]], [cell["goals"]], s=90 if r is chosen else 50, color=c,
                           edgecolor="black" if r is chosen else "none", label=label(r) if (i, j) == (0, 0) else None)
            ax.scatter([ref[split][s]["violations"]], [ref[split][s]["goals"]], marker="*", s=160, color="black",
                       label="unshielded PPO" if (i, j) == (0, 0) else None)
            ax.axhline(0.8, color="grey", lw=0.8, ls="--")
            ax.axvline(ref[split][s]["violations"], color="grey", lw=0.8, ls=":")
            ax.set_title(f"{s}, {'validation (chooses)' if split == 'validation' else 'held-out (docs/compare)'}")
            ax.set_xlabel("violations per 1000 agent-steps (no shield)")
            ax.set_ylabel("goals reached")
    fig.legend(loc="lower center", ncol=3, fontsize=8)
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    fig.savefig(path, dpi=90)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="The standard preset's Lagrangian sweep.")
    sub = parser.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train")
    t.add_argument("out", type=Path)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--cost-limit", type=float, required=True)
    t.add_argument("--ki", type=float, required=True)
    t.add_argument("--kp", type=float, required=True)
    t.add_argument("--kd", type=float, required=True)
    t.add_argument("--lagrange-max", type=float, default=None, help="lambda's cap (default: ca-train's)")
    t.add_argument("--timesteps", type=int, default=None, help="agent-steps (default: the standard preset's)")
    mx = sub.add_parser("mix")
    mx.add_argument("runs", type=Path, nargs="+")
    e = sub.add_parser("eval")
    e.add_argument("runs", type=Path, nargs="+")
    g = sub.add_parser("grid")
    g.add_argument("root", type=Path)
    g.add_argument("--cell", action="append", required=True, metavar="LIMIT:KI:CAP")
    g.add_argument("--seeds", default="0,1")
    g.add_argument("--kp", type=float, default=0.01)
    g.add_argument("--kd", type=float, default=0.01)
    g.add_argument("--jobs", type=int, default=1)
    tb = sub.add_parser("table")
    tb.add_argument("runs", type=Path, nargs="+")
    tb.add_argument("--out", type=Path)
    sm = sub.add_parser("summary")
    sm.add_argument("runs", type=Path, nargs="+")
    sm.add_argument("--reference", type=Path, default=Path(__file__).with_name("std_sweep.json"),
                    help="a table JSON with unshielded PPO's rows (default: std_sweep.json)")
    sm.add_argument("--out", type=Path)
    sm.add_argument("--plot", type=Path)
    a = parser.parse_args(argv)
    # SIGINT and SIGTERM end any subcommand in one line, the grid's workers stopped (train.executor), what was
    # done kept (each cell's files are written atomically; a rerun skips them).
    guard = cli.SignalGuard("std_sweep.py")
    with guard:
        try:
            return run(a)
        except KeyboardInterrupt as error:
            guard.stop()
            signum = cli.interrupt_signum(error)
            print(f"std_sweep.py {a.cmd}: interrupted by {cli.signal_name(signum)}; finished cells kept",
                  file=sys.stderr, flush=True)
            return cli.exit_code(signum)


def run(a: argparse.Namespace) -> int:
    """One subcommand of the parsed arguments ``a``; its exit code."""
    if a.cmd == "train":
        train_run(a.out, a.seed, a.cost_limit, a.ki, a.kp, a.kd, a.lagrange_max, a.timesteps)
    elif a.cmd == "grid":
        try:
            cells = [parse_cell(c) for c in a.cell]
            seeds = [int(x) for x in a.seeds.split(",")]
        except ValueError as error:
            print(f"std_sweep.py grid: {error}", file=sys.stderr)
            return 2
        grid(a.root, cells, seeds, a.kp, a.kd, a.jobs)
    elif a.cmd == "eval":
        for run in a.runs:
            cli.atomic_write_text(run / "eval-std.json", json.dumps(evaluate(run), indent=1))
            print("evaluated", run, flush=True)
    elif a.cmd == "mix":
        for run in a.runs:
            cli.atomic_write_text(run / "eval-mix.json", json.dumps(evaluate_mix(run), indent=1))
            print("evaluated", run, flush=True)
    elif a.cmd == "summary":
        try:
            summary(a.runs, a.reference, a.out, a.plot)
        except ValueError as error:
            print(f"std_sweep.py summary: {error}", file=sys.stderr)
            return 2
    else:
        table(a.runs, a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
