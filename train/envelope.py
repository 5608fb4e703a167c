"""``ca-envelope``: where the robust law's safety ends under communication and sensing conditions.

    ca-envelope --out docs/envelope                       # antipodal 8, GoalSeekers, 60 s, seed 0
    ca-envelope --scenario antipodal --n-agents 32 --shield robust,orca,cbf --out docs/envelope/antipodal32
    ca-envelope --preset quick --out /tmp/e               # tiny grid (tests)

Over a grid of latency x position error, and over packet loss, with the other conditions
at the STARMAC-like preset (:data:`train.validate.CONDITION_PRESETS`), the robust law runs
compensated and uncompensated on the same seeds (:func:`train.rollout.rollout`): violations
(pair-steps below d_min from the actual positions), minimum separation, goals reached, timely
goals (within twice the unshielded time, :mod:`ca_env.episode`) and intervention rate.
``--shield`` adds other laws of :data:`shield.filter.LAWS`: ``robust-separating`` and the peer
``bvc`` (both have a view law that compensates, and run compensated only), and the peer filters
``orca`` and ``cbf``, which like every law without a view law run on each vehicle's received view
(:meth:`shield.Shield.filter_view`: one swarm per receiver, its own row kept), taking the last
messages as exact current states; they appear once, as "on view". Writes ``envelope.json`` and heat maps
``latency_position.png`` and ``packet_loss.png`` (each file atomically).
"""

from __future__ import annotations

import argparse
import io
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from shield.filter import LAWS
from train import cli
from train.grid import Cell, Grid, rollout_cell, run_grid, steps_for
from train.provenance import provenance
from train.seeds import checked_seeds

METRICS = ("violations", "min_separation", "goals_reached", "timely_goals", "intervention_rate")
#: The law that runs both compensated and uncompensated (the comparison the envelope was made for); any other law with
#: a view law (``robust-separating``; ``bvc``, whose buffers then grow with each message's age) runs compensated only,
#: and every law without one once, on each view.
BOTH_WAYS = "robust"


#: The control period of every episode, s (EnvConfig's default).
DT = 0.05


def run_cell(cell: Cell) -> dict[str, Any]:
    """One grid point (a :class:`train.grid.Cell` of :func:`envelope_grid`): its law under its conditions, one
    episode per seed, its summary metrics."""
    m = rollout_cell(cell).metrics
    return {**{k: m.get(k) for k in METRICS}, "certified_start": m["certified_start"],
            "conditions": dict(cell.conditions), "compensate": cell.compensate, "law": cell.law}


def compensates(law: str) -> bool:
    """Whether ``law`` has a law on received views that compensates (``LawSpec.view_law`` and
    ``LawSpec.view_compensates``: robust, bvc; not orca and cbf, whose view laws take messages as exact)."""
    from shield.registry import law_spec

    try:
        spec = law_spec(law)
        return spec.view_law is not None and spec.view_compensates
    except ValueError:  # a user's law of an older file that no longer imports: drawn as it ran, once
        return False


def settings(laws: Sequence[str]) -> list[tuple[str, bool]]:
    """``(law, compensate)`` per row of the figures: the laws that compensate first, :data:`BOTH_WAYS` (robust)
    compensated and uncompensated, any other (robust-separating, bvc) compensated only; then every other law once
    (it never compensates)."""
    both = [law for law in laws if compensates(law)]
    return ([(law, c) for law in both for c in ((True, False) if law == BOTH_WAYS else (True,))]
            + [(law, False) for law in laws if law not in both])


def setting_label(law: str, compensate: bool) -> str:
    if compensates(law):
        return "compensated" if compensate else "uncompensated"
    return f"{law} on view"


def _cells(cells: list[dict[str, Any]], law: str, compensate: bool) -> list[dict[str, Any]]:
    # Files written before --laws have no "law" key: those are robust.
    return [c for c in cells if c.get("law", "robust") == law and c["compensate"] is compensate]


def envelope_grid(scenario: str, n_agents: int, t_sim: float, seeds: Sequence[int], latencies: Sequence[float],
                  position_noises: Sequence[float], packet_losses: Sequence[float],
                  laws: Sequence[str] = ("robust",)) -> Grid:
    """The envelope's cells (:mod:`train.grid`): latency x position error (tag ``part`` "grid"), then packet loss
    ("loss"), each point under every row of :func:`settings`, with the other conditions at the STARMAC-like preset;
    GoalSeekers, ``t_sim`` s at dt = 0.05 s, one episode per seed."""
    from train.validate import CONDITION_PRESETS

    base = dict(CONDITION_PRESETS["starmac"])
    cell = Cell(scenario=scenario, n_agents=n_agents, dt=DT, max_steps=max(1, steps_for(t_sim, DT)),
                seeds=tuple(checked_seeds(seeds)), nominal="goal")
    rows = [{"law": law, "compensate": c} for law, c in settings(laws)]
    grid = [{"conditions": {**base, "latency": float(l), "position_noise": float(e)}}
            for l in latencies for e in position_noises]
    loss = [{"conditions": {**base, "packet_loss": float(p)}} for p in packet_losses]
    return (Grid.product(cell, part=["grid"], point=grid, setting=rows)
            + Grid.product(cell, part=["loss"], point=loss, setting=rows))


def envelope(scenario: str, n_agents: int, t_sim: float, seeds: Sequence[int], latencies: Sequence[float],
             position_noises: Sequence[float], packet_losses: Sequence[float], progress: bool = False,
             laws: Sequence[str] = ("robust",), jobs: int = 1) -> dict[str, Any]:
    """Every cell of :func:`envelope_grid` (module docstring), in ``jobs`` worker processes
    (:func:`train.grid.run_grid`; the figures do not depend on it)."""
    from train.validate import CONDITION_PRESETS

    grid = envelope_grid(scenario, n_agents, t_sim, seeds, latencies, position_noises, packet_losses, laws)
    out = {"scenario": scenario, "n_agents": n_agents, "t_sim": t_sim, "seeds": list(grid[0].seeds),
           "base": dict(CONDITION_PRESETS["starmac"]), "latencies": list(latencies),
           "position_noises": list(position_noises), "packet_losses": list(packet_losses),
           "laws": list(laws), "grid": [], "loss": []}
    for cell, row in zip(grid, run_grid(grid, run_cell, jobs, progress, "ca-envelope")):
        out[cell.tags["part"]].append(row)
    return out


def _value(cell: dict[str, Any], metric: str) -> float:
    """A cell's metric as a float, NaN where the cell has none (recorded before the metric, or undefined)."""
    value = cell.get(metric)
    return np.nan if value is None else float(value)


def _figure_png(draw) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure = draw(plt)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    plt.close(figure)
    return buffer.getvalue()


def heat_maps(data: dict[str, Any]) -> bytes:
    """PNG: a row per law setting (:func:`settings`), columns the metrics, over latency x position error."""
    latencies, errors = data["latencies"], data["position_noises"]
    rows = settings(data.get("laws", ["robust"]))

    def draw(plt):
        figure, axes = plt.subplots(len(rows), len(METRICS), figsize=(4.6 * len(METRICS), 3.8 * len(rows)), squeeze=False,
                                    constrained_layout=True)
        for row, (law, compensate) in enumerate(rows):
            cells = _cells(data["grid"], law, compensate)
            for col, metric in enumerate(METRICS):
                # .get: a file recorded before a metric (timely_goals) draws it blank (NaN).
                values = np.array([_value(c, metric) for c in cells], dtype=float).reshape(len(latencies), len(errors))
                ax = axes[row, col]
                image = ax.imshow(values, origin="lower", aspect="auto", cmap="viridis")
                for (i, j), v in np.ndenumerate(values):
                    ax.text(j, i, "—" if not np.isfinite(v) else f"{v:.0f}" if metric == "violations" else f"{v:.2f}",
                            ha="center", va="center", color="w", fontsize=8)
                ax.set_xticks(range(len(errors)), [f"{e:g}" for e in errors])
                ax.set_yticks(range(len(latencies)), [f"{l:g}" for l in latencies])
                ax.set_xlabel("position error bound, m")
                ax.set_ylabel("latency, s")
                ax.set_title(f"{law}: {metric} ({setting_label(law, compensate)})", fontsize=9)
                figure.colorbar(image, ax=ax)
        figure.suptitle(f"{data['scenario']} N={data['n_agents']}, {data['t_sim']:g} s, seeds "
                        f"{data['seeds']}; other conditions {data['base']}", fontsize=9)
        return figure

    return _figure_png(draw)


def loss_plot(data: dict[str, Any]) -> bytes:
    """PNG: each metric against packet loss, compensated and uncompensated."""
    losses = data["packet_losses"]

    def draw(plt):
        figure, axes = plt.subplots(1, len(METRICS), figsize=(4.6 * len(METRICS), 3.6), squeeze=False,
                                    constrained_layout=True)
        for col, metric in enumerate(METRICS):
            ax = axes[0, col]
            for law, compensate in settings(data.get("laws", ["robust"])):
                values = [_value(c, metric) for c in _cells(data["loss"], law, compensate)]
                label = setting_label(law, compensate)
                ax.plot(losses, values, marker="o", label=f"{law} {label}" if compensates(law) else label)
            ax.set_xlabel("packet loss")
            ax.set_title(metric, fontsize=9)
            ax.legend(fontsize=8)
        figure.suptitle(f"{data['scenario']} N={data['n_agents']}, {data['t_sim']:g} s, seeds "
                        f"{data['seeds']}; other conditions {data['base']}", fontsize=9)
        return figure

    return _figure_png(draw)


#: ``--preset``: the grid of the flags, or a tiny one (tests).
PRESETS = ("standard", "quick")


@dataclass
class EnvelopeArgs:
    """Arguments of ``ca-envelope``: each field is a flag (:mod:`train.cli`)."""

    out: str = cli.out_arg("results/envelope", help="output folder for envelope.json and the PNG heat maps")
    preset: str = cli.preset_arg("standard", PRESETS, help="standard: the grid of the flags below; quick: a 2 x 2 "
                                                          "grid, two loss values, 5 s (for tests)")
    replot: bool = cli.arg(False, action="store_true", help="redraw the PNGs from --out's envelope.json, running nothing")
    scenario: str = cli.arg("antipodal", help="scenario name (ca_env.SCENARIOS)")
    n_agents: int = cli.n_agents_arg(8, many=False, help="swarm size N (one value)")
    seed: int = cli.seed_arg(0)
    seeds: list[int] | None = cli.seeds_arg(help="the episodes of every grid point, one per seed (default: --seed)")
    t_sim: float = cli.arg(60.0, type=cli.positive_float, metavar="S", help="simulated time per episode, s (dt 0.05)")
    latencies: list[float] = cli.list_arg([0.0, 0.05, 0.1, 0.2], item=float, minimum=0.0, metavar="S",
                                          help="comma-separated latencies of the grid, s")
    position_noises: list[float] = cli.list_arg([0.0, 0.05, 0.1, 0.2], item=float, minimum=0.0, metavar="M",
                                                help="comma-separated position error bounds of the grid, m")
    packet_losses: list[float] = cli.list_arg([0.0, 0.1, 0.3, 0.5, 0.9], item=float, minimum=0.0, metavar="P",
                                              help="comma-separated packet-loss probabilities")
    laws: list[str] = cli.shield_arg(["robust"], many=True, choices=tuple(LAWS),
                                     help="comma-separated laws: robust (compensated and not), robust-separating "
                                          "(compensated) and any other, e.g. the peers bvc, orca, cbf (on each "
                                          "vehicle's view)")
    jobs: int = cli.jobs_arg(2, help="worker processes over grid points")
    progress: bool = cli.progress_arg()

    def validate(self) -> None:
        """``ValueError`` naming the flag: a bad --out, scenario, N or condition value."""
        from ca_env.config import EnvConfig

        cli.check_output_dir(self.out, "--out")
        if self.preset not in PRESETS:
            raise ValueError(f"argument --preset: must be one of {list(PRESETS)}, got {self.preset!r}")
        try:
            EnvConfig(scenario=self.scenario, n_agents=self.n_agents)
        except ValueError as error:
            raise ValueError(f"argument --scenario/--n-agents: {error}") from None
        from shield.registry import law_spec

        for law in self.laws:
            try:
                requires = law_spec(law).requires
            except ValueError as error:
                raise ValueError(f"argument --shield: {error}") from None
            if requires is not None:
                module, extra = requires
                try:
                    __import__(module)
                except ImportError:
                    raise ValueError(f"argument --shield: law {law!r} needs {module}: "
                                     f'pip install "quadswarm-shield[{extra}]"') from None
        for flag, name, values in (("--latencies", "latency", self.latencies),
                                   ("--position-noises", "position_noise", self.position_noises),
                                   ("--packet-losses", "packet_loss", self.packet_losses)):
            for value in values:
                try:
                    EnvConfig(**{name: value})
                except ValueError as error:
                    raise ValueError(f"argument {flag}: {error}") from None


def build_parser() -> argparse.ArgumentParser:
    """The command line, generated from :class:`EnvelopeArgs` by :mod:`train.cli`."""
    return cli.build_parser(EnvelopeArgs, prog="ca-envelope", description=__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter)


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``ca-envelope``. Exit codes: 0 done, 2 bad arguments, 130 interrupted (SIGINT), 143 SIGTERM
    (one line on stderr; the files are written at the end, each atomically, so an interrupted run writes none)."""
    parser = build_parser()
    args = cli.parse_into(parser, EnvelopeArgs, argv)
    if args.preset == "quick":
        args.latencies, args.position_noises, args.packet_losses, args.t_sim = [0.0, 0.1], [0.0, 0.1], [0.0, 0.5], 5.0
    out = Path(args.out)
    if args.replot:
        try:
            data = json.loads((out / "envelope.json").read_text())
        except (OSError, ValueError) as error:
            print(f"ca-envelope: error: argument --replot: cannot read {out / 'envelope.json'}: {error}", file=sys.stderr)
            return 2
        cli.atomic_write_bytes(out / "latency_position.png", heat_maps(data))
        cli.atomic_write_bytes(out / "packet_loss.png", loss_plot(data))
        print(f"redrew {out / 'latency_position.png'} and {out / 'packet_loss.png'}")
        return 0
    out.mkdir(parents=True, exist_ok=True)
    try:
        with cli.SignalGuard("ca-envelope"):
            data = envelope(args.scenario, args.n_agents, args.t_sim, args.seeds or [args.seed],
                            args.latencies, args.position_noises, args.packet_losses, progress=args.progress,
                            laws=args.laws, jobs=args.jobs)
            data["command"] = "ca-envelope " + " ".join(sys.argv[1:] if argv is None else argv)
            data["provenance"] = provenance(argv, prog="ca-envelope")
            cli.atomic_write_text(out / "envelope.json", json.dumps(data, indent=1, default=float))
            cli.atomic_write_bytes(out / "latency_position.png", heat_maps(data))
            cli.atomic_write_bytes(out / "packet_loss.png", loss_plot(data))
    except KeyboardInterrupt as error:
        signum = cli.interrupt_signum(error)
        print(f"ca-envelope: interrupted by {cli.signal_name(signum)}; the files written so far are whole",
              file=sys.stderr, flush=True)
        return cli.exit_code(signum)
    print(f"wrote {out / 'envelope.json'}, {out / 'latency_position.png'} and {out / 'packet_loss.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
