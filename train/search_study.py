"""``ca-search``: the paper's Sec. V-C claim, measured on the search task.

The paper (Hoffmann & Tomlin, CDC 2008, Sec. V-C, Fig. 11; ``docs/paper-notes.md``) ran its
mutual-information search (ref. [4]) with the many-vehicle collision-avoidance law in the loop
and reports "no discernible change in performance, as measured by decrease in entropy". This
command runs :class:`agents.InfoSeeker` on the search task (:mod:`ca_env.search`) under each
``--shield`` law, one episode per seed, the same seeds for every law (so the comparison is
paired), through :func:`train.rollout.rollout`, and writes to ``--out``:

* ``entropy.png``: the team belief's entropy against time, mean and 95 % CI over seeds per law.
  After an episode ends (on localisation) its entropy is held at its last value: the search
  is over and the belief no longer changes.
* ``snapshots.png``: one episode (the first seed, the last ``--shield`` law) at three
  moments: the particles, the true target, each vehicle's last bearing ray and its path,
  the vehicles the shield overrode in that step ringed.
* ``episode.gif``: that episode as it was measured (the last law's rollout, first seed), drawn
  by :func:`ca_env.rendering.save_episode_gif` as ``ca-compare`` draws its episodes: the
  particles, the bearing rays, the target, and the shield's overrides and avoid regions.
* ``summary.md`` and ``summary.json``: per law, mean and 95 % CI (Student t over seeds,
  :func:`train.statistics.stat`) of time to localise, share localised, final entropy,
  localisation error, violations, minimum separation, intervention rate and mean correction;
  the paired per-seed differences against the first law; and the verdict under the rule
  stated in the summary.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ca_env.config import EnvConfig
from train import cli
from train.grid import Cell, Grid, rollout_cell, run_grid
from train.provenance import markdown_header, provenance as made_by
from train.rollout import held_entropy
from train.seeds import seeds_text
from train.statistics import ci95_half_width, stat

#: Per-episode figures summarised (keys of :func:`ca_env.episode.episode_metrics`).
METRICS = ("time_to_localise", "localised", "final_entropy", "entropy_decrease", "localisation_error", "violations",
           "min_separation", "intervention_rate", "mean_correction", "steps")


#: Episodes per law without ``--seeds``: seeds ``seed, seed + 1, ...``.
DEFAULT_EPISODES = 20


@dataclass
class SearchStudyArgs:
    """Arguments of ``ca-search``: each field is a flag (:mod:`train.cli`)."""

    shield: list[str] = cli.shield_arg(["none", "robust"], many=True,
                                       help="comma-separated shield laws; the first is the reference of the paired differences")
    seeds: list[int] | None = cli.seeds_arg(help="the episodes of every law, one per seed, the same for every law "
                                                 f"(default: {DEFAULT_EPISODES} from --seed: seed, seed + 1, ...)")
    seed: int = cli.seed_arg(0)
    n_agents: int = cli.n_agents_arg(4, many=False, help="vehicles N (the paper's Fig. 11 has 4)")
    scenario: str = cli.arg("random", metavar="NAME", help="starts of the vehicles (a name of ca_env.SCENARIOS)")
    max_steps: int = cli.arg(EnvConfig.max_steps, type=cli.positive_int, metavar="T",
                             help="EnvConfig.max_steps: episode length limit, steps")
    task_params: dict[str, Any] = cli.arg(factory=dict, type=cli.json_object, metavar="JSON",
                                          help="search parameters (ca_env.search.SEARCH_PARAMS) as a JSON object")
    conditions: str | None = cli.conditions_arg(help="the communication and sensing link of every episode")
    out: str = cli.out_arg("results/search", help="output folder (entropy.png, summary.md, summary.json)")
    jobs: int = cli.jobs_arg(1, help="worker processes over laws")
    progress: bool = cli.progress_arg(help="progress bars")

    def validate(self) -> None:
        cli.check_output_dir(self.out, "--out")
        cli.check_conditions(cli.env_conditions(self.conditions, "--conditions"), "--conditions")
        self.config()  # a bad --task-params, --scenario or --n-agents: ValueError naming the field

    def seed_list(self) -> list[int]:
        """``--seeds``, or :data:`DEFAULT_EPISODES` seeds from ``--seed``."""
        return list(self.seeds) if self.seeds is not None else cli.seed_list(self.seed, DEFAULT_EPISODES)

    def grid(self) -> Grid:
        """The study's cells (:mod:`train.grid`): one per law of ``--shield``, InfoSeeker on the search task, the
        same seeds for every law."""
        base = Cell(scenario=self.scenario, n_agents=self.n_agents, nominal="info", max_steps=self.max_steps,
                    seeds=tuple(self.seed_list()), start_check=None,
                    conditions=cli.env_conditions(self.conditions, "--conditions"),
                    env={"task": "search", "task_params": self.task_params})
        return Grid.product(base, law=self.shield)

    def config(self) -> EnvConfig:
        """The search task's configuration, the same for every law."""
        return self.grid()[0].config()


def run_law(job: tuple) -> tuple[Any, float]:
    """One law's rollout as a job of :func:`train.grid.run_grid`: ``(cell, progress, record)``
    -> ``(train.rollout.RolloutResult, wall time in s)``."""
    cell, progress, record = job
    started = time.time()
    result = rollout_cell(cell, progress=progress, record=record)
    return result, time.time() - started


def run_study(args: SearchStudyArgs) -> dict[str, Any]:
    """Every law's rollout; returns the JSON summary (module docstring) with the traces under ``_traces``."""
    grid = args.grid()
    config = grid[0].config()
    seeds = list(grid[0].seeds)
    laws, traces = {}, {}
    record = None
    # One job per law; the last law's rollout is recorded (the pictures). Bars per rollout only when serial.
    jobs = [(cell, args.progress and args.jobs == 1, cell.law == args.shield[-1]) for cell in grid]
    for law, (result, wall) in zip(args.shield, run_grid(jobs, run_law, args.jobs, args.progress and args.jobs > 1,
                                                          "ca-search")):
        last = law == args.shield[-1]
        if last:
            record = result.record
        episodes = result.episodes
        laws[law] = {
            "metrics": {key: stat([e[key] for e in episodes]) for key in METRICS},
            "violations_total": int(result.metrics["violations"]),
            "min_separation_overall": float(result.metrics["min_separation"]),
            "certified_start": result.metrics["certified_start"],
            "wall_time_s": wall,
        }
        traces[law] = held_entropy(result.entropy)
    reference = args.shield[0]
    for law in args.shield[1:]:
        paired = {}
        for key in ("time_to_localise", "final_entropy", "localisation_error", "steps"):
            a, b = laws[law]["metrics"][key]["values"], laws[reference]["metrics"][key]["values"]
            paired[key] = stat([None if x is None or y is None else x - y for x, y in zip(a, b)])
        laws[law]["paired_minus_" + reference] = paired
    summary = {
        "command": "ca-search " + " ".join(_argv(args)), "config": config.to_dict(), "seeds": seeds,
        "policy": "InfoSeeker (agents/search.py, defaults)", "laws": laws, "_traces": traces, "_record": record,
    }
    summary["verdict"] = verdict(summary, reference)
    return summary


def verdict(summary: dict[str, Any], reference: str) -> dict[str, str]:
    """The rule, per law against ``reference``: "no discernible change" holds when the 95 % CI of the
    paired difference in time to localise contains 0 and every episode localised under both laws."""
    out = {}
    base = summary["laws"][reference]["metrics"]
    for law, entry in summary["laws"].items():
        if law == reference:
            continue
        paired = entry["paired_minus_" + reference]["time_to_localise"]
        all_localised = entry["metrics"]["localised"]["mean"] == 1.0 and base["localised"]["mean"] == 1.0
        mean, ci = paired["mean"], paired["ci95"]
        contains_zero = mean is not None and ci is not None and abs(mean) <= ci
        holds = all_localised and contains_zero
        text = ("holds" if holds else "does not hold") + (
            f": paired difference in time to localise {mean:+.2f} s +- {ci:.2f} s (95 % CI)" if mean is not None and ci
            is not None else ": no paired times to compare")
        if not all_localised:
            text += "; not every episode localised under both laws"
        out[law] = text
    return out


def _argv(args: SearchStudyArgs) -> list[str]:
    words = [f"--shield {','.join(args.shield)}", f"--seeds {seeds_text(args.seed_list())}", f"--seed {args.seed}",
             f"--n-agents {args.n_agents}", f"--scenario {args.scenario}", f"--max-steps {args.max_steps}"]
    if args.task_params:
        words.append(f"--task-params '{json.dumps(args.task_params)}'")
    if args.conditions is not None:
        words.append(f"--conditions '{args.conditions}'")
    return words + [f"--out {args.out}"]


def plot_entropy(summary: dict[str, Any], path: Path) -> None:
    """Entropy against time, mean and 95 % CI band over seeds, one line per law."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dt = summary["config"]["dt"]
    figure, axes = plt.subplots(figsize=(7, 4.2))
    for law, trace in summary["_traces"].items():
        times = np.arange(trace.shape[0]) * dt
        mean = trace.mean(axis=1)
        half = ci95_half_width(trace, axis=1)
        half = np.zeros_like(mean) if half is None else half
        axes.plot(times, mean, label=f"InfoSeeker, shield {law}")
        axes.fill_between(times, mean - half, mean + half, alpha=0.25)
    threshold = summary["config"]["task_params"].get("entropy_threshold")
    if threshold is None:
        from ca_env.search import SearchParams

        threshold = SearchParams().entropy_threshold
    axes.axhline(threshold, color="grey", linestyle=":", label="localisation threshold")
    axes.set_xlabel("time (s)")
    axes.set_ylabel("team belief entropy (nats, Gaussian fit)")
    axes.set_title(f"Bearings-only search, N={summary['config']['n_agents']}, {len(summary['seeds'])} seeds (mean, 95% CI)")
    axes.legend()
    axes.grid(alpha=0.3)
    figure.tight_layout()
    with cli.atomic_path(path) as temporary:
        figure.savefig(temporary, format="png", dpi=120)
    plt.close(figure)


def _cell(entry: dict[str, Any], digits: int = 2) -> str:
    if entry["mean"] is None:
        return "-"
    ci = "" if entry["ci95"] is None else f" +- {entry['ci95']:.{digits}f}"
    return f"{entry['mean']:.{digits}f}{ci}"


def format_markdown(summary: dict[str, Any]) -> str:
    laws = summary["laws"]
    reference = next(iter(laws))
    lines = [
        "# Search task: InfoSeeker with and without the shield (paper Sec. V-C, Fig. 11)", "",
        markdown_header(summary.get("provenance"), command=summary["command"]), "",
        f"Seeds {summary['seeds'][0]}..{summary['seeds'][-1]} ({len(summary['seeds'])} episodes per law, the same seeds "
        f"for every law); scenario `{summary['config']['scenario']}`, N = {summary['config']['n_agents']}, "
        f"max_steps = {summary['config']['max_steps']}, dt = {summary['config']['dt']} s; search parameters "
        f"`{json.dumps(summary['config']['task_params'])}` over the defaults of `ca_env.search.SearchParams`. "
        "Figures: mean +- 95 % CI half-width (Student t over seeds).", "",
        "![entropy against time](entropy.png)", "", "![one episode](snapshots.png)", "",
        "The same episode as measured: [episode.gif](episode.gif).", "",
        "| metric | " + " | ".join(f"shield {law}" for law in laws) + " |",
        "|---|" + "---|" * len(laws),
    ]
    names = {"time_to_localise": "time to localise (s)", "localised": "share localised", "final_entropy": "final entropy (nats)",
             "entropy_decrease": "entropy decrease (nats)", "localisation_error": "final localisation error (m)",
             "violations": "violations (pair-steps < d_min) per episode", "min_separation": "min separation per episode (m)",
             "intervention_rate": "intervention rate", "mean_correction": "mean correction (m/s^2)",
             "steps": "episode length (steps)"}
    for key in METRICS:
        digits = 3 if key in ("intervention_rate", "mean_correction", "localisation_error") else 2
        lines.append(f"| {names[key]} | " + " | ".join(_cell(entry["metrics"][key], digits) for entry in laws.values()) + " |")
    lines.append("| violations, all episodes | " + " | ".join(str(e["violations_total"]) for e in laws.values()) + " |")
    lines.append("| min separation, all episodes (m) | " + " | ".join(f"{e['min_separation_overall']:.3f}" for e in laws.values()) + " |")
    lines.append("| certified starts | " + " | ".join(str(e["certified_start"]) for e in laws.values()) + " |")
    lines += ["", f"Paired differences (law minus `{reference}`, per seed):", ""]
    for law, entry in laws.items():
        if law == reference:
            continue
        paired = entry["paired_minus_" + reference]
        lines.append(f"- `{law}`: time to localise {_cell(paired['time_to_localise'])} s, final entropy "
                     f"{_cell(paired['final_entropy'])} nats, localisation error {_cell(paired['localisation_error'], 3)} m")
    lines += ["", "Verdict (rule: \"no discernible change\" holds when the 95 % CI of the paired difference in time to "
              "localise contains 0 and every episode localised under both laws):", ""]
    for law, text in summary["verdict"].items():
        lines.append(f"- `{law}` against `{reference}`: the claim **{text}**.")
    lines.append("")
    return "\n".join(lines)


def plot_snapshots(record, config: EnvConfig, law: str, seed: int, path: Path, fractions=(0.0, 0.3, 1.0)) -> None:
    """Particles, target, bearings and paths of one measured episode at the given fractions of its length.

    Drawn from the record that the rollout kept (:class:`ca_env.episode.EpisodeRecord`, copy 0, whose
    belief it recorded), so the picture is the episode that was measured, not a re-run.

    Args:
        record: the rollout's record (``rollout(..., record=True)``); copy 0 is drawn.
        config: the search task's configuration (its region bounds the axes).
        law, seed: the shield law and the seed of that episode, for the title.
        path: the PNG to write (atomically).
        fractions: moments to draw, as fractions of the episode's length.

    Raises:
        ValueError: the record holds no search belief of copy 0.
    """
    if not record.search or 0 not in record.search:
        raise ValueError("record: plot_snapshots needs a search-task record that kept copy 0's belief "
                         "(rollout(..., record=True, record_regions=True))")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    belief = record.search[0]
    length = int(record.steps[0]) if record.steps is not None else record.positions.shape[0] - 1
    paths = record.positions[: length + 1, 0]
    frames = [(k, paths[k], {"particles": belief["particles"][k], "entropy": belief["entropy"][k]},
               belief["bearings"][k], None if law == "none" or k == 0 else np.asarray(record.active[k - 1, 0], dtype=bool),
               belief["targets"][k]) for k in range(length + 1)]
    chosen = [frames[min(len(frames) - 1, int(round(f * (len(frames) - 1))))] for f in fractions]
    region = config.search.region
    figure, axes = plt.subplots(1, len(chosen), figsize=(4.2 * len(chosen), 4.4))
    for ax, (k, positions, belief, rays, active, target) in zip(np.atleast_1d(axes), chosen):
        particles = belief["particles"]  # an equally weighted sample of the belief (EpisodeRecorder)
        for t in range(particles.shape[0]):
            ax.scatter(particles[t, :, 0], particles[t, :, 1], s=2, alpha=0.3, color="tab:blue")
        ax.plot(paths[: k + 1, :, 0], paths[: k + 1, :, 1], color="grey", linewidth=0.8)
        ax.scatter(positions[:, 0], positions[:, 1], s=30, color="black", zorder=3)
        if active is not None and active.any():
            ax.scatter(positions[active, 0], positions[active, 1], s=160, facecolors="none", edgecolors="red", zorder=4)
        for i in range(positions.shape[0]):
            for t in range(rays.shape[1]):
                if np.isfinite(rays[i, t]):
                    end = positions[i] + 3 * region * np.array([np.cos(rays[i, t]), np.sin(rays[i, t])])
                    ax.plot([positions[i, 0], end[0]], [positions[i, 1], end[1]], color="tab:orange", linewidth=0.6)
        ax.scatter(target[:, 0], target[:, 1], marker="*", s=150, color="tab:red", zorder=5)
        ax.set_xlim(-region, region)
        ax.set_ylim(-region, region)
        ax.set_aspect("equal")
        ax.set_title(f"t = {k * config.dt:.1f} s, entropy {belief['entropy']:.2f} nats", fontsize=9)
    figure.suptitle(f"seed {seed}, shield {law}: particles (blue), target (star), last bearings (orange), "
                    "overridden vehicles (red rings)", fontsize=9)
    figure.tight_layout()
    with cli.atomic_path(path) as temporary:
        figure.savefig(temporary, format="png", dpi=110)
    plt.close(figure)


def write_outputs(summary: dict[str, Any], out: Path, config: EnvConfig | None = None, law: str | None = None) -> None:
    out.mkdir(parents=True, exist_ok=True)
    plot_entropy(summary, out / "entropy.png")
    if config is not None and law is not None and summary.get("_record") is not None:
        # The measured episode of the first seed (the last law's rollout), as ca-compare draws them.
        plot_snapshots(summary["_record"], config, law, summary["seeds"][0], out / "snapshots.png")
        from ca_env.rendering import save_episode_gif

        with cli.atomic_path(out / "episode.gif") as temporary:
            save_episode_gif(summary["_record"], config, temporary, max_frames=200, frame_every=3,
                             title=f"InfoSeeker, shield {law}, seed {summary['seeds'][0]}")
    public = {key: value for key, value in summary.items() if not key.startswith("_")}
    cli.atomic_write_text(out / "summary.json", json.dumps(public, indent=2))
    cli.atomic_write_text(out / "summary.md", format_markdown(summary))


def build_parser():
    return cli.build_parser(SearchStudyArgs, prog="ca-search", description=__doc__.split("\n\n")[0])


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``ca-search``. Exit codes: 0 done, 2 bad arguments, 130 interrupted (SIGINT), 143 SIGTERM."""
    args = cli.parse_into(build_parser(), SearchStudyArgs, argv)
    try:
        with cli.SignalGuard("ca-search"):
            summary = run_study(args)
            summary["provenance"] = made_by(argv, prog="ca-search")
            write_outputs(summary, Path(args.out), args.config(), args.shield[-1])
    except KeyboardInterrupt as error:
        print("ca-search: interrupted; nothing written", file=sys.stderr)
        return cli.exit_code(cli.interrupt_signum(error))
    print(format_markdown(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
