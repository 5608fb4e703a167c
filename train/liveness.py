"""Liveness on a real link (issue 24, item 1): shielded GoalSeeker with and without the link's set filter.

Runs the issue's table: GoalSeeker nominal under the compensated ``robust`` law on antipodal-8, antipodal-32,
random-8 (seeds 0, 1, 2) and random-64, with perfect information and under the ``starmac`` and ``crazyswarm``
presets (:data:`ca_env.comms.CONDITION_PRESETS`), each link with the last message's sets alone (the default), with
the set filter (``EnvConfig.view_filter``), with intent in the messages (``EnvConfig.message_intent``) and with
both (:mod:`ca_env.comms`). Violations are counted from the actual
positions (:func:`ca_env.episode.episode_metrics`). Writes ``results/liveness/liveness.json`` (with provenance);
``--page PATH`` also renders the markdown page there (docs/liveness.md is made so).

    python -m train.liveness --out results/liveness --page docs/liveness.md
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

import ca_env.comms as comms
from agents import make_policy
from ca_env.comms import CONDITION_PRESETS
from ca_env.config import EnvConfig
from train.cli import atomic_write_text
from train.provenance import markdown_header, provenance
from train.rollout import rollout

#: The issue's rows: (label, scenario, N, episode steps, seeds): 50 s for 8 vehicles, 80 s for 32 and 64 (with
#: perfect information antipodal-32 needs more than 50 s: 0.88 of the goals at 1,000 steps, 1.00 at 1,600).
ROWS = (("antipodal-8", "antipodal", 8, 1000, (0,)), ("antipodal-32", "antipodal", 32, 1600, (0,)),
        ("random-8", "random", 8, 1000, (0, 1, 2)), ("random-64", "random", 64, 1600, (0,)))
#: The links: (label, condition fields[, the robust law's options]).
LINKS = (("perfect information", {}),
         ("starmac", dict(CONDITION_PRESETS["starmac"])),
         ("starmac + set filter", {**CONDITION_PRESETS["starmac"], "view_filter": True}),
         ("starmac + intent", {**CONDITION_PRESETS["starmac"], "message_intent": True}),
         ("starmac + intent + set filter", {**CONDITION_PRESETS["starmac"], "message_intent": True, "view_filter": True}),
         ("crazyswarm", dict(CONDITION_PRESETS["crazyswarm"])),
         ("crazyswarm + set filter", {**CONDITION_PRESETS["crazyswarm"], "view_filter": True}),
         ("crazyswarm + intent", {**CONDITION_PRESETS["crazyswarm"], "message_intent": True}),
         ("crazyswarm + intent + set filter", {**CONDITION_PRESETS["crazyswarm"], "message_intent": True,
                                               "view_filter": True}),
         # The robust law's option separate_moving (shield.separation) on the link with both options, and bare.
         ("starmac + separating", dict(CONDITION_PRESETS["starmac"]), {"separate_moving": True}),
         ("starmac + intent + set filter + separating",
          {**CONDITION_PRESETS["starmac"], "message_intent": True, "view_filter": True}, {"separate_moving": True}),
         ("crazyswarm + separating", dict(CONDITION_PRESETS["crazyswarm"]), {"separate_moving": True}),
         ("crazyswarm + intent + set filter + separating",
          {**CONDITION_PRESETS["crazyswarm"], "message_intent": True, "view_filter": True}, {"separate_moving": True}),
         ("perfect information + separating", {}, {"separate_moving": True}))


def measure(rows=ROWS, links=LINKS, options: dict[str, Any] | None = None, log=print) -> list[dict[str, Any]]:
    """One record per (link, row, seed): goals reached, violations, minimum separation, steps.

    Args:
        rows, links: as :data:`ROWS`, :data:`LINKS`.
        options: the robust law's options for every link (default none); a link's own options take precedence.
        log: called with one line per row measured.
    """
    records = []
    for link, fields, *law_options in links:
        for label, scenario, n, steps, seeds in rows:
            config = EnvConfig(scenario=scenario, n_agents=n, max_steps=steps, **fields)
            start = time.perf_counter()
            result = rollout(config, make_policy("goal", config, seed=0), list(seeds), law="robust",
                             shield_options={**dict(options or {}), **(law_options[0] if law_options else {})})
            for seed, episode in zip(seeds, result.episodes):
                records.append({"link": link, "row": label, "seed": seed, "goals_reached": episode["goals_reached"],
                                "violations": episode["violations"], "min_separation": episode["min_separation"],
                                "steps": episode["steps"]})
            log(f"{link:26s} {label:13s} goals {[r['goals_reached'] for r in records[-len(seeds):]]} "
                f"violations {sum(r['violations'] for r in records[-len(seeds):])} "
                f"({time.perf_counter() - start:.0f} s)")
    return records


#: The mechanism rows (antipodal-8, 500 steps, seed 0, 2 cm of position error alone): label -> (condition fields,
#: how the link draws the errors): "fresh" as the link does (a new draw per message), "zero" (no error, while
#: the law still assumes 2 cm), "fixed" (one draw per vehicle for the whole episode).
MECHANISM = (("errors drawn afresh per message (the link)", {"position_noise": 0.02}, "fresh"),
             ("no errors, the law assuming 2 cm", {"position_noise": 0.02}, "zero"),
             ("one fixed error per vehicle", {"position_noise": 0.02}, "fixed"),
             ("fresh errors, set filter", {"position_noise": 0.02, "view_filter": True}, "fresh"),
             ("latency 0.026 s alone", {"latency": 0.026}, "fresh"),
             ("2 cm and 0.026 s, set filter", {"position_noise": 0.02, "latency": 0.026, "view_filter": True}, "fresh"),
             ("2 cm and 0.026 s, intent and set filter",
              {"position_noise": 0.02, "latency": 0.026, "view_filter": True, "message_intent": True}, "fresh"))


@contextlib.contextmanager
def drawn_errors(how: str):
    """Within the block the link draws its message errors as ``how`` says (:data:`MECHANISM`); a diagnostic only:
    it replaces :func:`ca_env.comms.uniform_disk` and puts it back."""
    original = comms.uniform_disk
    if how == "zero":
        comms.uniform_disk = lambda rng, radius, shape: np.zeros(shape + (2,))
    elif how == "fixed":
        cache: dict = {}

        def fixed(rng, radius, shape):
            if (radius, shape) not in cache:
                cache[(radius, shape)] = original(np.random.default_rng(5), radius, shape)
            return cache[(radius, shape)]
        comms.uniform_disk = fixed
    try:
        yield
    finally:
        comms.uniform_disk = original


def mechanism(log=print) -> list[dict[str, Any]]:
    """The rows of :data:`MECHANISM`: goals reached, violations, minimum separation."""
    records = []
    for label, fields, how in MECHANISM:
        config = EnvConfig(scenario="antipodal", n_agents=8, max_steps=500, **fields)
        with drawn_errors(how):
            episode = rollout(config, make_policy("goal", config, seed=0), [0], law="robust").episodes[0]
        records.append({"case": label, "goals_reached": episode["goals_reached"], "violations": episode["violations"],
                        "min_separation": episode["min_separation"]})
        log(f"{label:45s} goals {episode['goals_reached']:.2f} violations {episode['violations']}")
    return records


def render_mechanism(records) -> str:
    """The markdown table of :func:`mechanism`'s records."""
    lines = ["| antipodal-8, one condition | goals | violations | min separation, m |", "|---|---|---|---|"]
    lines += [f"| {r['case']} | {r['goals_reached']:.2f} | {r['violations']} | {r['min_separation']:.3f} |"
              for r in records]
    return "\n".join(lines) + "\n"


#: The diagnosed episodes (``--diagnose``): antipodal-8, 1,000 steps, reset seed 0, the STARMAC-like link with intent
#: and the set filter: label -> the robust law's options.
DIAGNOSED = (("default law", {}), ("separate_moving", {"separate_moving": True}))


def diagnose(options: dict[str, Any], steps: int = 1000, tail: int = 200) -> dict[str, Any]:
    """What parks the swarm: one antipodal-8 episode on the STARMAC-like link with intent and the set filter,
    every step's views and outputs kept (issue 24, "find what parks the swarm").

    Args:
        options: the robust law's options.
        steps: episode steps; tail: the last steps over which the end state is measured.

    Returns:
        Goals, violations, minimum separation; the overriding vehicle-steps and those that braked; over the last
        ``tail`` steps: the shares of vehicle-steps at rest and creeping (below 0.05 m/s), the nearest
        neighbour's blur (median, largest), the true and believed nearest distances, and how often the believed
        one lies inside ``d_min + blur_j + a_max dt^2 / 2``, where no chord can start; the final pairs closer than
        2.3 m; the mean speed per 100 steps; stopping lengths at the velocity radius and at 1 m/s.
    """
    from ca_env.core import SwarmCore
    from ca_env.dynamics import braking_acceleration
    from ca_env.episode import EpisodeRunner
    from shield import Shield
    from shield.robust import set_blur, stopping_length

    config = EnvConfig(scenario="antipodal", n_agents=8, max_steps=steps, **CONDITION_PRESETS["starmac"],
                       message_intent=True, view_filter=True)
    kept = []

    class Recording(Shield):
        """The shield, keeping every view it was handed and its output."""

        def filter_view(self, view, nominal_accelerations, a_max):
            result = super().filter_view(view, nominal_accelerations, a_max)
            kept.append((view, result))
            return result

    shield = Recording.for_config("robust", config, **options)
    core = SwarmCore(config, batch_size=1)
    runner = EpisodeRunner(core, shield)
    observations = runner.reset(seeds=[0])
    policy = make_policy("goal", config, seed=0)
    states = []
    for _ in range(steps):
        states.append((core.positions[0].copy(), core.velocities[0].copy()))
        observations = runner.step(policy.act_array(observations)).observations
        if not runner.alive.any():
            break
    _, metrics = runner.finish()
    n, d_min, a, dt = config.n_agents, config.d_min, config.a_max, config.dt
    overriding = braked = 0
    blur_seen, true_gap, believed_gap, inside = [], [], [], 0
    speeds = []
    for t, ((p, v), (view, result)) in enumerate(zip(states, kept)):
        speed = np.linalg.norm(v, axis=1)
        speeds.append(speed)
        applied, active = result.accelerations[0], np.asarray(result.active[0], dtype=bool)
        brake = braking_acceleration(v, a, dt)
        braking = np.all(np.abs(applied - brake) <= 1e-12, axis=1)
        overriding += int(active.sum())
        braked += int((active & braking).sum())
        if t < len(kept) - tail:
            continue
        r_p, r_v = np.asarray(view.position_noise)[0], np.asarray(view.velocity_noise)[0]
        believed_p, believed_v = view.positions[0], view.velocities[0]
        blur, _ = set_blur(np.linalg.norm(believed_v, axis=-1), r_p, r_v, a, dt)
        for i in range(n):
            distance = np.linalg.norm(p - p[i], axis=1)
            distance[i] = np.inf
            j = int(np.argmin(distance))
            seen = float(np.linalg.norm(believed_p[i, j] - p[i]))
            blur_seen.append(float(blur[i, j]))
            true_gap.append(float(distance[j]))
            believed_gap.append(seen)
            inside += seen < d_min + blur[i, j] + 0.5 * a * dt * dt
    speeds = np.array(speeds)
    last = speeds[-tail:]
    end = states[-1][0]
    distances = np.linalg.norm(end[:, None] - end[None], axis=-1)
    return {"goals_reached": metrics["goals_reached"], "violations": metrics["violations"],
            "min_separation": metrics["min_separation"], "steps": len(kept), "overriding": overriding,
            "braked": braked, "at_rest": float((last < 1e-9).mean()),
            "creeping": float(((last >= 1e-9) & (last < 0.05)).mean()), "blur_median": float(np.median(blur_seen)),
            "blur_max": float(np.max(blur_seen)), "true_gap": [float(np.min(true_gap)), float(np.median(true_gap))],
            "believed_gap": [float(np.min(believed_gap)), float(np.median(believed_gap))],
            "inside": int(inside), "measured": len(true_gap),
            "close_pairs": [[i, j, float(distances[i, j])] for i in range(n) for j in range(i + 1, n)
                            if distances[i, j] < 2.3],
            "mean_speed": [float(speeds[k:k + 100].mean()) for k in range(0, len(speeds), 100)],
            "stopping_length": {"velocity_radius": float(stopping_length(np.array(0.185), np.array(a), dt)),
                                "one_m_s": float(stopping_length(np.array(1.0), np.array(a), dt))}}


def render_diagnosis(records) -> str:
    """The markdown table of :func:`diagnose`'s records (one column per law)."""
    labels = [r["law"] for r in records]
    rows = [("goals reached", lambda r: f"{r['goals_reached']:.2f}"),
            ("violations; min separation, m", lambda r: f"{r['violations']}; {r['min_separation']:.3f}"),
            ("steps run", lambda r: str(r["steps"])),
            ("overriding vehicle-steps; of them braking", lambda r: f"{r['overriding']}; {r['braked']}"),
            ("last 200 steps: vehicle-steps at rest; creeping (< 0.05 m/s)",
             lambda r: f"{r['at_rest']:.3f}; {r['creeping']:.3f}"),
            ("last 200 steps: nearest neighbour's blur, median; largest, m",
             lambda r: f"{r['blur_median']:.3f}; {r['blur_max']:.3f}"),
            ("last 200 steps: nearest distance true, min; median, m",
             lambda r: f"{r['true_gap'][0]:.3f}; {r['true_gap'][1]:.3f}"),
            ("last 200 steps: nearest distance believed, min; median, m",
             lambda r: f"{r['believed_gap'][0]:.3f}; {r['believed_gap'][1]:.3f}"),
            ("last 200 steps: believed nearest inside d_min + blur + a dt^2/2",
             lambda r: f"{r['inside']} of {r['measured']}"),
            ("pairs closer than 2.3 m at the end", lambda r: str(len(r["close_pairs"]))),
            ("mean speed per 100 steps, m/s", lambda r: " ".join(f"{x:.3f}" for x in r["mean_speed"]))]
    lines = ["| antipodal-8, starmac + intent + set filter | " + " | ".join(labels) + " |",
             "|---|" + "---|" * len(labels)]
    lines += [f"| {name} | " + " | ".join(cell(r) for r in records) + " |" for name, cell in rows]
    return "\n".join(lines) + "\n"


def render(payload: dict[str, Any]) -> str:
    """The markdown table of ``payload`` (:func:`main`'s JSON): goals reached per link and row, the share of the
    perfect-information goals in brackets, violations and minimum separation below."""
    records = payload["records"]
    links = list(dict.fromkeys(r["link"] for r in records))
    rows = list(dict.fromkeys(r["row"] for r in records))
    perfect = {(r["row"], r["seed"]): r["goals_reached"] for r in records if r["link"] == "perfect information"}
    lines = ["| link | " + " | ".join(rows) + " | violations | min separation, m |",
             "|---|" + "---|" * (len(rows) + 2)]
    for link in links:
        mine = [r for r in records if r["link"] == link]
        cells = []
        for row in rows:
            entries = [r for r in mine if r["row"] == row]
            text = " / ".join(f"{r['goals_reached']:.2f}" for r in entries)
            share = [r["goals_reached"] / perfect[(row, r["seed"])] for r in entries
                     if perfect.get((row, r["seed"]))]
            if link != "perfect information" and share:
                text += f" ({min(share):.2f})"
            cells.append(text)
        violations = sum(r["violations"] for r in mine)
        separation = min(r["min_separation"] for r in mine)
        lines.append(f"| {link} | " + " | ".join(cells) + f" | {violations} | {separation:.3f} |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m train.liveness", description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/liveness", help="folder for liveness.json (default: results/liveness)")
    parser.add_argument("--page", default=None, help="also write the markdown table to this path (default: none)")
    parser.add_argument("--rows", default=None, help="comma-separated rows to run (default: all)")
    parser.add_argument("--links", default=None, help="comma-separated links to run, by label (default: all)")
    parser.add_argument("--mechanism", action="store_true", help="run the mechanism rows (antipodal-8, 2 cm alone) "
                        "instead of the table")
    parser.add_argument("--diagnose", action="store_true", help="instrument antipodal-8 on the starmac link with intent "
                        "and the set filter, default law and separate_moving, instead of the table")
    args = parser.parse_args(argv)
    rows, links = ROWS, LINKS
    if args.rows:
        wanted = args.rows.split(",")
        unknown = sorted(set(wanted) - {r[0] for r in ROWS})
        if unknown:
            print(f"python -m train.liveness: error: unknown rows {unknown}", file=sys.stderr)
            return 2
        rows = tuple(r for r in ROWS if r[0] in wanted)
    if args.links:
        wanted = args.links.split(",")
        unknown = sorted(set(wanted) - {l[0] for l in LINKS})
        if unknown:
            print(f"python -m train.liveness: error: unknown links {unknown}", file=sys.stderr)
            return 2
        links = tuple(l for l in LINKS if l[0] in wanted)
    prov = provenance(argv, prog="python -m train.liveness")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.diagnose:
        payload = {"provenance": prov, "diagnosis": [{"law": label, **diagnose(options)} for label, options in DIAGNOSED]}
        atomic_write_text(out / "diagnosis.json", json.dumps(payload, indent=1) + "\n")
        text = render_diagnosis(payload["diagnosis"])
    elif args.mechanism:
        payload = {"provenance": prov, "mechanism": mechanism()}
        atomic_write_text(out / "mechanism.json", json.dumps(payload, indent=1) + "\n")
        text = render_mechanism(payload["mechanism"])
    else:
        payload = {"provenance": prov, "records": measure(rows, links)}
        atomic_write_text(out / "liveness.json", json.dumps(payload, indent=1) + "\n")
        text = render(payload)
    if args.page:
        atomic_write_text(args.page, f"{markdown_header(prov)}\n\n{text}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
