"""Compile the robust law's compiled engine ahead of its first call: ``python -m shield.robust.precompile``.

The compiled engine (:mod:`shield.robust.compiled`) is numba code cached on disk beside its source. A fresh
install compiles it at the first call of each certificate and dimension, which takes tens of seconds per case
(a vehicle in space, the timed certificate and the received views each add machine code). This command makes
those first calls in a tiny episode per case, through the same episode path as every user of the law
(:class:`ca_env.episode.EpisodeRunner`, :meth:`shield.Shield.for_config`), so that later processes, for example
the test suite's workers or a pool of evaluation jobs, load the machine code instead of each compiling it.

The cases: the plane and space, the stopping and timed certificates, exact states and the ``starmac`` link
(received views), and in space the ground plane. It prints one line per case with its wall time.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass

import numpy as np

from ca_env.comms import checked_conditions
from ca_env.config import EnvConfig
from ca_env.core import SwarmCore
from ca_env.episode import EpisodeRunner
from shield.filter import Shield

#: Steps of each case's episode.
STEPS = 10


def head_on_pairs(dim: int) -> dict[str, np.ndarray]:
    """Reset options ``(6, dim)``: three pairs 9 m apart closing at 6 m/s (a certified start), 10 m from each other, 3 m above the
    ground plane in space; each vehicle's goal is behind the other one. The shield overrides them from the first
    step, so that every loop of the law runs, not only its threat test."""
    positions = np.zeros((6, dim))
    positions[:, 0] = np.tile([-4.5, 4.5], 3)
    positions[:, 1] = np.repeat([0.0, 10.0, 20.0], 2)
    if dim == 3:
        positions[:, 2] = 3.0
    velocities = np.zeros((6, dim))
    velocities[:, 0] = -positions[:, 0] / 1.5
    goals = positions.copy()
    goals[:, 0] *= -3.0
    return {"positions": positions, "velocities": velocities, "goals": goals}


@dataclass(frozen=True)
class Case:
    """One precompiled case: a dimension, a certificate, a link, the ground plane and the engine (the numpy
    engine calls the compiled scalar kernels from Python, which compiles them for its own argument types)."""

    dim: int
    certificate: str
    link: str | None = None
    ground: bool = False
    engine: str = "compiled"

    def label(self) -> str:
        return (f"dim {self.dim}, {self.engine} engine, {self.certificate} certificate, "
                f"{'exact states' if self.link is None else self.link + ' link'}{', ground plane' if self.ground else ''}")


#: What the package's own commands and tests run most: both certificates, in the plane and in space, on exact
#: states and on received views; the ground plane in space.
CASES = tuple(Case(dim, certificate, link, engine=engine) for engine in ("compiled", "numpy") for dim in (2, 3)
              for certificate in ("stopping", "timed") for link in (None, "starmac")) + (
    Case(3, "stopping", ground=True), Case(3, "stopping", ground=True, engine="numpy"))


def run_case(case: Case, steps: int = STEPS) -> tuple[float, int]:
    """Fly one tiny shielded episode of ``case``: three head-on pairs (:func:`head_on_pairs`), goal-seeking nominal.

    Returns:
        Its wall time in s, and the vehicle-steps the shield overrode (more than 0: the law's loops ran, not only
        its threat test).
    """
    start = time.perf_counter()
    params = {"ground": True} if case.ground else {}
    link = {} if case.link is None else checked_conditions(case.link)
    config = EnvConfig(scenario="random", n_agents=6, dim=case.dim, max_steps=steps + 1, scenario_params=params,
                       **link)
    shield = Shield.for_config("robust", config, engine=case.engine, certificate=case.certificate)
    runner = EpisodeRunner(SwarmCore(config, batch_size=1), shield)
    runner.reset(seeds=[0], options=head_on_pairs(case.dim))
    core = runner.core
    overridden = 0
    for _ in range(steps):
        toward = core.goals - core.positions  # a goal-seeking nominal at full authority
        length = np.maximum(np.linalg.norm(toward, axis=-1, keepdims=True), 1e-9)
        overridden += int(runner.step(toward / length).transition.active.sum())
    return time.perf_counter() - start, overridden


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m shield.robust.precompile", description=(
        "Compile the robust law's compiled engine (numba, cached on disk beside the package) for the common cases, "
        "so that later processes load it instead of compiling it."))
    parser.add_argument("--dims", default="2,3", help="comma-separated dimensions to compile for (default: 2,3)")
    args = parser.parse_args(argv)
    try:
        dims = {int(d) for d in args.dims.split(",")}
    except ValueError:
        parser.error(f"--dims: expected comma-separated integers, got {args.dims!r}")
    if not dims <= {2, 3}:
        parser.error(f"--dims: each dimension must be 2 or 3, got {args.dims!r}")
    total = 0.0
    for case in CASES:
        if case.dim in dims:
            seconds, overridden = run_case(case)
            total += seconds
            print(f"{case.label()}: {seconds:.1f} s ({overridden} vehicle-steps overridden)", flush=True)
    print(f"compiled in {total:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
