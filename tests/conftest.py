"""Suite-wide settings: numpy's vector code at the golden digests' level, reproducible fuzzing and a memory ceiling.

* numpy's dispatch is capped at AVX2 before anything imports numpy (:mod:`tests.numerics`): on a CPU with AVX-512
  numpy's transcendental functions round otherwise, and the golden digests are made at AVX2.
* Hypothesis runs **derandomized** by default (examples are a function of the test), so
  the suite CI runs is the suite that ran here. ``pytest --hypothesis-profile=fuzz``
  draws fresh random examples on every run, for a fuzzing campaign.
* The test process (and the CLI subprocesses it starts) may map at most
  ``QUADSWARM_TEST_MEMORY_GIB`` GiB (default 12; the whole suite peaks near 1.5 GiB): a
  test whose input makes an allocation run away fails with ``MemoryError`` under its own
  name instead of the kernel killing the whole run.
* The fixture ``engine_runs`` runs the robust law's two engines over one episode in a fresh interpreter, compiled or
  as plain Python (``NUMBA_DISABLE_JIT``), for the tests that hold the plain-Python reference to the compiled code.
"""

import json
import os
import resource
import subprocess
import sys

from tests.numerics import cap_numpy_dispatch

cap_numpy_dispatch()  # first: before hypothesis, pytest's plugins or a test imports numpy

import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

settings.register_profile("default", derandomize=True, database=None)
settings.register_profile("fuzz", derandomize=False, max_examples=1000)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

_GIB = 2**30


def _limit_address_space() -> None:
    wanted = int(float(os.environ.get("QUADSWARM_TEST_MEMORY_GIB", "12")) * _GIB)
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    ceiling = wanted if hard == resource.RLIM_INFINITY else min(wanted, hard)
    if soft == resource.RLIM_INFINITY or soft > ceiling:
        resource.setrlimit(resource.RLIMIT_AS, (ceiling, hard))


_limit_address_space()


# One episode of GoalSeeker under the robust shield, once per engine (numpy, then compiled), from seed 0.
# argv: the EnvConfig keywords and Shield.for_config's keywords, as JSON.
_ENGINE_RUNS = """
import json, sys
from agents import GoalSeeker
from ca_env import EnvConfig
from ca_env.core import SwarmCore
from shield import Shield
config = EnvConfig(**json.loads(sys.argv[1]))
trajectories = []
for engine in ("numpy", "compiled"):
    core = SwarmCore(config, batch_size=1)
    core.reset(seeds=[0])
    shield = Shield.for_config("robust", config, engine=engine, **json.loads(sys.argv[2]))
    policy = GoalSeeker.for_config(config)
    applied, engaged = [], 0
    for _ in range(config.max_steps):
        result = shield(core.positions, core.velocities, core.commanded_accelerations(policy.act_array(core.observe())),
                        core.a_max)
        applied.append(result.accelerations.tolist())
        engaged += int(result.engaged.sum())
        core.step(result.accelerations)
    trajectories.append(applied)
print(json.dumps({"identical": trajectories[0] == trajectories[1], "engaged": engaged, "applied": trajectories[1]}))
"""


def _engine_runs(config: dict, disable_jit: bool, shield: dict | None = None, timeout: float = 1200) -> dict:
    """Both engines of the robust law over one episode of GoalSeeker (seed 0), in a subprocess.

    Args:
        config: EnvConfig's keywords (JSON values); its ``max_steps`` is the episode's length.
        disable_jit: run under ``NUMBA_DISABLE_JIT=1`` (every kernel and loop as plain Python) or compiled.
        shield: further keywords of ``Shield.for_config("robust", ...)``, e.g. ``{"certificate": "timed"}``.
        timeout: s, for the subprocess.

    Returns:
        ``{"identical": the two engines' applied inputs equal at every step, "engaged": the compiled engine's
        engaged vehicle-steps, "applied": its applied inputs, steps x vehicles x dim (lists)}``.
    """
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1" if disable_jit else "0"}
    done = subprocess.run([sys.executable, "-c", _ENGINE_RUNS, json.dumps(config), json.dumps(shield or {})],
                          capture_output=True, text=True, timeout=timeout, env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture
def engine_runs():
    """The function that runs both engines of the robust law over one episode in a subprocess (``_engine_runs``)."""
    return _engine_runs
