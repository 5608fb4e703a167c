"""Golden digests: SHA-256 of whole recorded episodes, committed in ``tests/golden/episodes.json``.

The identity tests (``tests/test_step_identity.py``, ``tests/test_robust_scale.py``) recompute
every digest below and compare it with the committed one, on every run, so a change to any
float the stepping path returns (one bit of one position, reward or info value) fails them.
A change that is meant to alter trajectories regenerates the file with one command, from the
repository root:

    PYTHONPATH=. python -m tests.golden --update    # rewrite tests/golden/episodes.json
    PYTHONPATH=. python -m tests.golden             # compare only; exit 1 naming what differs

and says so in its commit. The sets:

* ``pettingzoo``, ``batched``: :func:`tests.test_step_identity.pettingzoo_digests` (the
  PettingZoo env bare and in :class:`shield.ShieldWrapper`, N = 2 / 8 / 32, goal and search
  tasks, auto-reset) and :func:`tests.test_step_identity.batched_digests`
  (:func:`train.rollout.rollout`, :class:`ca_env.sb3.SwarmVecEnv`);
* ``robust_scenes``, ``robust_episodes``: :func:`tests.test_robust_scale.digests` (the
  robust law's outputs on single scenes up to N = 3000, its options, the per-receiver form)
  and :func:`tests.test_robust_scale.episode_digests` (whole shielded episodes, N = 8 / 64 / 200);
* ``episodes``: :func:`episode_digests` here, one whole episode per case of :data:`EPISODES`:
  the other scenarios, every law that needs no optional package, both engines and both
  certificates of the robust law, and the communication conditions.

What is digested is what the code computes, never a wall-clock time or anything that
depends on the thread count; numpy and numba give the same bits for the same inputs on the
same build. A CPU with other vector instructions may round transcendental functions
differently in numpy: on x86-64 the digests are made and checked with numpy's vector code
capped at AVX2 (:mod:`tests.numerics`; the suite's conftest and this command set it), so an
AVX-512 machine gives the same digests. The file records where it was made
(:func:`environment`), and a mismatch names both (another architecture, ARM, differs).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from tests import numerics

PATH = Path(__file__).resolve().parent / "golden" / "episodes.json"
COMMAND = "PYTHONPATH=. python -m tests.golden --update"

#: (scenario, N, law, shield options, EnvConfig condition fields, task) of the ``episodes`` set.
EPISODES = [
    ("crossing", 2, "two-vehicle", {}, {}, "goal"),
    ("crossing", 2, "two-vehicle", {"alpha_mode": "cooperative"}, {}, "goal"),
    ("antipodal", 8, "none", {}, {}, "goal"),
    ("antipodal", 8, "robust", {}, {}, "goal"),
    ("antipodal", 8, "robust", {"engine": "compiled"}, {}, "goal"),
    ("antipodal", 8, "many-vehicle", {}, {}, "goal"),
    ("antipodal", 8, "cbf", {}, {}, "goal"),
    # The stopping certificate, an option since the timed one became the default (2026-12-24, commit 8aa497a; these two cases
    # named certificate="timed" before, when the other robust cases ran the stopping certificate).
    ("random", 8, "robust", {"certificate": "stopping"}, {}, "goal"),
    ("random", 8, "robust", {"certificate": "stopping", "engine": "compiled"}, {}, "goal"),
    ("line", 6, "robust", {}, {}, "goal"),
    ("rings", 48, "robust", {"engine": "compiled"}, {}, "goal"),
    ("converging_ring", 64, "many-vehicle", {}, {}, "goal"),
    ("antipodal", 8, "robust", {}, "starmac", "goal"),
    ("antipodal", 8, "robust", {"engine": "compiled"}, "starmac", "goal"),
    ("random", 8, "robust", {}, {"non_cooperative": 1}, "goal"),
    ("random", 8, "robust", {}, {"v_max": 2.0}, "goal"),
    ("random", 8, "robust", {}, {"latency": 0.1, "packet_loss": 0.3, "observe_received_view": True}, "goal"),
    ("random", 8, "robust", {}, {}, "search"),
]


def episode_digests(cases: Sequence[tuple] | None = None, steps: int = 200) -> list[dict[str, Any]]:
    """One row per case: the digest of a whole PettingZoo episode (GoalSeeker plus seeded noise, reset seed 0)
    through :class:`shield.ShieldWrapper`: every step's observations, rewards, terminations, truncations and infos,
    (each vehicle's proposed and applied acceleration among them) and the vehicles' positions and velocities."""
    from agents import GoalSeeker
    from ca_env import EnvConfig, SwarmEnv
    from ca_env.comms import checked_conditions
    from shield import ShieldWrapper
    from tests.test_step_identity import feed

    rows = []
    for scenario, n, law, options, conditions, task in EPISODES if cases is None else cases:
        config = EnvConfig(scenario=scenario, n_agents=n, max_steps=steps, task=task, **checked_conditions(conditions))
        env = ShieldWrapper(SwarmEnv(config), law, **options)
        core, seeker = env.unwrapped.core, GoalSeeker.for_config(config)
        rng = np.random.default_rng(n)
        digest = hashlib.sha256()
        observations, infos = env.reset(seed=0)
        feed(digest, [observations, infos])
        agents, active, length, done = list(env.possible_agents), 0, 0, False
        while not done:
            stacked = np.stack([observations[agent] for agent in agents])[None]
            proposal = seeker.act_array(stacked)[0] + rng.normal(0, 0.3, (n, 2))
            observations, rewards, terminations, truncations, infos = env.step(
                {agent: proposal[i] for i, agent in enumerate(agents)})
            feed(digest, [observations, rewards, terminations, truncations, infos])  # infos: proposed, applied
            feed(digest, [core.positions, core.velocities])
            active += sum(bool(info["shield_active"] if "shield_active" in info else info.get("shield", {}).get("active")) for info in infos.values())
            length += 1
            done = any(terminations.values()) or any(truncations.values())
        rows.append({"case": [scenario, n, law, options, conditions, task], "digest": digest.hexdigest(),
                     "steps": length, "active": active})
    return rows


def _sets() -> dict[str, Any]:
    """Name -> the function computing that set's rows."""
    from tests import test_robust_scale, test_step_identity

    return {"pettingzoo": test_step_identity.pettingzoo_digests, "batched": test_step_identity.batched_digests,
            "robust_scenes": test_robust_scale.digests, "robust_episodes": test_robust_scale.episode_digests,
            "episodes": episode_digests}


def environment() -> dict[str, str]:
    """Where digests are computed: the versions and the CPU features numpy dispatches on."""
    import numba
    import scipy

    try:
        from numpy._core._multiarray_umath import __cpu_features__ as features  # numpy >= 2
    except ImportError:  # pragma: no cover - numpy 1.x
        from numpy.core._multiarray_umath import __cpu_features__ as features
    return {"python": platform.python_version(), "numpy": np.__version__, "numba": numba.__version__,
            "scipy": scipy.__version__, "machine": platform.machine(),
            "cpu_features": ",".join(sorted(name for name, present in features.items() if present))}


def load() -> dict[str, Any]:
    """The committed golden file."""
    return json.loads(PATH.read_text())


def expected(name: str) -> list[dict[str, Any]]:
    """The committed rows of set ``name`` (JSON: tuples as lists)."""
    return load()["sets"][name]


def as_json(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """``rows`` as they read back from JSON (tuples become lists), so that they compare with :func:`expected`."""
    return json.loads(json.dumps(rows))


def mismatch(name: str, rows: list[dict[str, Any]]) -> str | None:
    """None if ``rows`` equal the committed set ``name``; else what differs, where the file was made, and the
    command that regenerates it."""
    golden, here = expected(name), as_json(rows)
    if golden == here:
        return None
    if len(golden) != len(here):
        what = f"{len(here)} rows, the golden file has {len(golden)}"
    else:
        differ = [row.get("case", row.get("n")) for row, old in zip(here, golden) if row != old]
        what = f"{len(differ)} of {len(here)} rows differ: {differ[:8]}"
    made = load().get("environment", {})
    now = environment()
    elsewhere = {key: (made.get(key), value) for key, value in now.items() if made.get(key) != value}
    return (f"golden set {name!r}: {what}. " + (f"The file was made elsewhere (made, here): {elsewhere}. "
                                               if elsewhere else "") +
            f"If the change is meant, regenerate with `{COMMAND}` and say so in the commit.")


def compute(names: Sequence[str] | None = None, progress: bool = False) -> dict[str, list[dict[str, Any]]]:
    """The rows of every set (or of ``names``)."""
    sets = _sets()
    out = {}
    for name in names or sets:
        start = time.perf_counter()
        out[name] = as_json(sets[name]())
        if progress:
            print(f"golden: {name}, {len(out[name])} digests, {time.perf_counter() - start:.0f} s", file=sys.stderr,
                  flush=True)
    return out


def write(sets: dict[str, list[dict[str, Any]]], path: Path = PATH) -> None:
    """Write the golden file atomically (a temporary file beside it, then renamed)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = ["{", f' "command": {json.dumps(COMMAND)},', f' "environment": {json.dumps(environment())},', ' "sets": {']
    for k, (name, rows) in enumerate(sets.items()):
        lines.append(f"  {json.dumps(name)}: [")
        lines += [f"   {json.dumps(row)}" + ("," if i < len(rows) - 1 else "") for i, row in enumerate(rows)]
        lines.append("  ]" + ("," if k < len(sets) - 1 else ""))
    text = "\n".join(lines + [" }", "}", ""])  # one digest a line, so that a diff names the cases that changed
    handle, name = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(handle, "w") as file:
            file.write(text)
        os.chmod(name, 0o644)
        os.replace(name, path)
    except BaseException:
        Path(name).unlink(missing_ok=True)
        raise


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m tests.golden [--update] [--set NAME ...]``: compare (exit 1 on a difference) or regenerate."""
    parser = argparse.ArgumentParser(prog="python -m tests.golden", description=__doc__.split("\n\n")[0])
    parser.add_argument("--update", action="store_true", help="rewrite tests/golden/episodes.json")
    parser.add_argument("--set", dest="names", action="append", choices=sorted(_sets()),
                        help="only this set (repeatable; with --update the others are kept)")
    args = parser.parse_args(argv)
    above = "" if numerics.VARIABLE in os.environ else numerics.targets_above_avx2()
    if above:  # numpy is imported already, above AVX2: again in a fresh interpreter with the cap (tests.numerics)
        env = {**os.environ, numerics.VARIABLE: above}
        return subprocess.run([sys.executable, "-m", "tests.golden", *(sys.argv[1:] if argv is None else argv)],
                              env=env).returncode
    sets = compute(args.names, progress=True)
    if args.update:
        merged = {**(load()["sets"] if args.names and PATH.is_file() else {}), **sets}
        write({name: merged[name] for name in _sets() if name in merged})
        print(f"wrote {PATH} ({sum(map(len, merged.values()))} digests)")
        return 0
    problems = [message for name, rows in sets.items() if (message := mismatch(name, rows))]
    for message in problems:
        print(message, file=sys.stderr)
    if not problems:
        print(f"{sum(map(len, sets.values()))} digests equal {PATH}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
