"""The stepping path, bit for bit against committed golden digests (issue 13, the PettingZoo step).

Whole episodes are digested (SHA-256) and compared with ``tests/golden/episodes.json``
(:mod:`tests.golden`; ``PYTHONPATH=. python -m tests.golden --update`` regenerates it after a
change meant to alter trajectories). The digests cover everything the path returns: the
PettingZoo env's observations, rewards, terminations, truncations and infos (every key, value
and type, the episode metrics
of the last step included), the core's state and the episode tally after every step; and the
same for the batched callers of the path (:func:`train.rollout.rollout` with its alive mask,
:class:`ca_env.sb3.SwarmVecEnv` with its auto-reset). The cases cover N = 2 / 8 / 32, bare and
inside :class:`shield.ShieldWrapper` with ``robust`` and ``many-vehicle``, the goal task and the
search task, numpy-array and list actions and agents missing from the action dict; and
:data:`tests.golden.EPISODES`: the other scenarios, laws, engines, certificates and conditions.
"""

from __future__ import annotations

import hashlib

import numpy as np

#: (task, N, law, seed) of the PettingZoo episodes.
CASES = [
    (task, n, law, seed)
    for task in ("goal", "search")
    for n in (2, 8, 32)
    for law in (None, "robust", "many-vehicle")
    for seed in (0, 1)
]


def feed(digest, value) -> None:
    """Hash ``value`` with its type: dicts in key order, sequences, arrays with dtype and shape, scalars by repr."""
    kind = type(value).__name__
    digest.update(kind.encode())
    if isinstance(value, dict):
        digest.update(str(len(value)).encode())
        for key, item in value.items():
            feed(digest, key)
            feed(digest, item)
    elif isinstance(value, (list, tuple)):
        digest.update(str(len(value)).encode())
        for item in value:
            feed(digest, item)
    elif isinstance(value, np.ndarray):
        digest.update(f"{value.dtype.str}{value.shape}".encode())
        digest.update(np.ascontiguousarray(value).tobytes())
    elif isinstance(value, np.generic):
        digest.update(value.dtype.str.encode() + value.tobytes())
    elif isinstance(value, float):
        digest.update(value.hex().encode())
    else:
        digest.update(repr(value).encode())


def _config(task: str, n: int, max_steps: int, dense: bool = False):
    """The ``random`` scenario; ``dense``: in a smaller box (closer goals, more overrides), else the default."""
    from ca_env import EnvConfig

    return EnvConfig(scenario="random", n_agents=n, max_steps=max_steps, task=task,
                     scenario_params={"spacing": 4.5} if dense else {})


def _core_state(core) -> list:
    return [core.positions, core.velocities, core.goals, core.a_max, core.steps, core.reached, core.goal_distance,
            core.distances]


def _tally_state(tally) -> list:
    return [tally.steps, tally.returns, tally.violations, tally.min_separation, tally.arrival_step, tally.active_steps,
            tally.correction_sum, tally.trail, dict(sorted(tally.counters.items()))]


def pettingzoo_digests(cases=None, steps: int | None = None) -> list[dict]:
    """One row per case: the digest of every return value, state and tally of ``steps`` steps (auto-reset);
    seed 1 flies the dense start."""
    from agents import GoalSeeker
    from ca_env import SwarmEnv
    from shield import ShieldWrapper

    rows = []
    for task, n, law, seed in CASES if cases is None else cases:
        config = _config(task, n, max_steps=120 if n < 32 else 60, dense=seed == 1)
        env = SwarmEnv(config)
        if law is not None:
            env = ShieldWrapper(env, law)
        core = env.unwrapped.core
        seeker = GoalSeeker.for_config(config)
        rng = np.random.default_rng(seed)
        digest = hashlib.sha256()
        observations, infos = env.reset(seed=seed)
        feed(digest, [observations, infos])
        agents = list(env.possible_agents)
        counts = {"episodes": 0, "active": 0, "terminated": 0}
        for t in range((260 if n < 32 else 130) if steps is None else steps):
            stacked = np.stack([observations[agent] for agent in agents])[None]
            proposal = seeker.act_array(stacked)[0] + rng.normal(0, 0.4, (n, 2))
            if t % 7 == 3:  # lists, one agent missing (it coasts), one far outside the box (projected)
                actions = {agent: proposal[i].tolist() for i, agent in enumerate(agents) if i != t % n}
                actions[agents[0]] = [3.0, -40.0]
            else:
                actions = {agent: proposal[i].astype(np.float32 if t % 2 else np.float64) for i, agent in enumerate(agents)}
            observations, rewards, terminations, truncations, infos = env.step(actions)
            feed(digest, [observations, rewards, terminations, truncations, infos])
            feed(digest, _core_state(core) + _tally_state(env.unwrapped._tally) + [env.unwrapped.state()])
            counts["active"] += sum(bool(info["shield_active"]) for info in infos.values() if "shield_active" in info)
            if any(terminations.values()) or any(truncations.values()):
                counts["episodes"] += 1
                counts["terminated"] += any(terminations.values())
                observations, infos = env.reset()
                feed(digest, [observations, infos])
        rows.append({"case": [task, n, law, seed], "digest": digest.hexdigest(), **counts})
    return rows


def batched_digests() -> list[dict]:
    """The batched callers: :func:`train.rollout.rollout` (alive mask) and :class:`ca_env.sb3.SwarmVecEnv` (auto-reset)."""
    from agents import GoalSeeker
    from ca_env.sb3 import SwarmVecEnv
    from shield import Shield
    from train.rollout import rollout

    rows = []
    for task in ("goal", "search"):
        for n, law in ((8, "robust"), (8, "none"), (32, "many-vehicle")):
            config = _config(task, n, max_steps=300, dense=True)  # copies end at different steps
            result = rollout(config, GoalSeeker.for_config(config), seeds=[0, 1, 2], law=law, record=True)
            digest = hashlib.sha256()
            feed(digest, [result.metrics, result.episodes, result.record.positions, result.record.velocities,
                           result.record.active, result.record.threats, result.record.steps])
            venv = SwarmVecEnv(config, n_envs=3, shield=None if law == "none" else Shield.for_config(law, config), seed=4)
            feed(digest, venv.reset())
            rng = np.random.default_rng(n)
            for _ in range(90):
                observations, rewards, dones, infos = venv.step(rng.uniform(-1.2, 1.2, (venv.num_envs, 2)))
                for info in infos:  # SB3's episode record holds the wall-clock time since the start
                    if "episode" in info:
                        info["episode"] = {key: value for key, value in info["episode"].items() if key != "t"}
                feed(digest, [observations, rewards, dones, infos])
                feed(digest, _core_state(venv.core) + _tally_state(venv.tally))
            rows.append({"case": [task, n, law], "digest": digest.hexdigest(),
                         "episodes": len(result.episodes), "goals": result.metrics.get("goals_reached")})
    return rows


def test_digests_are_deterministic_and_see_the_outputs():
    """The digests repeat for the same run and change when any output changes (so the comparison can fail)."""
    case = [("goal", 8, "robust", 1)]
    first, again = pettingzoo_digests(case, steps=40), pettingzoo_digests(case, steps=40)
    assert first == again and first[0]["active"] > 0
    assert pettingzoo_digests(case, steps=39) != first
    digest, other = hashlib.sha256(), hashlib.sha256()
    feed(digest, {"cost": 0.0, "x": np.zeros(2)})
    feed(other, {"cost": -0.0, "x": np.zeros(2)})  # one sign bit
    assert digest.hexdigest() != other.hexdigest()
    digest, other = hashlib.sha256(), hashlib.sha256()
    feed(digest, {"reached": True})
    feed(other, {"reached": np.True_})  # same value, another type
    assert digest.hexdigest() != other.hexdigest()


def test_numpy_runs_at_the_golden_digests_level():
    """The suite's numpy has no vector target above AVX2 on (tests.numerics): the golden digests are made there,
    and an AVX-512 machine rounds some transcendental functions otherwise. (On an AVX2 machine there is none to
    turn off; the cap is then empty.)"""
    import os
    import platform

    from tests import numerics

    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__ as dispatch, __cpu_features__ as features
    except ImportError:  # numpy 1.x
        from numpy.core._multiarray_umath import __cpu_dispatch__ as dispatch, __cpu_features__ as features
    above = [name for name in dispatch if name == "X86_V4" or name.startswith("AVX512")]
    if platform.machine().lower() in ("x86_64", "amd64"):
        assert [name for name in above if features.get(name)] == [], os.environ.get(numerics.VARIABLE)
        assert numerics.targets_above_avx2() == os.environ.get(numerics.VARIABLE, "")  # what a fresh one would turn off


def test_the_golden_command_compares_under_the_cap_from_a_bare_environment():
    """``python -m tests.golden`` run without the cap (as a developer runs it, not under pytest) caps numpy itself:
    the ``episodes`` set, whose search, cbf and two-vehicle rows differ on an AVX-512 machine without it, compares
    equal and exits 0."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    from tests import numerics

    root = Path(__file__).resolve().parents[1]
    env = {key: value for key, value in os.environ.items() if key != numerics.VARIABLE}
    done = subprocess.run([sys.executable, "-m", "tests.golden", "--set", "episodes"], cwd=root, capture_output=True,
                          text=True, timeout=600, env={**env, "PYTHONPATH": str(root)})
    assert done.returncode == 0, done.stderr[-2000:]
    assert "18 digests equal" in done.stdout, done.stdout[-2000:]


def test_stepping_path_equals_the_golden_digests():
    """Every PettingZoo and batched case, bit for bit as committed in tests/golden/episodes.json."""
    from tests import golden

    here = pettingzoo_digests()
    assert len(here) == len(CASES)
    # The cases exercise what they are meant to: overrides, episode ends, terminations (goals reached or localised).
    assert sum(row["active"] for row in here) > 100 and all(row["episodes"] >= 1 for row in here)
    assert sum(row["terminated"] for row in here) > 0
    assert golden.mismatch("pettingzoo", here) is None, golden.mismatch("pettingzoo", here)
    here = batched_digests()
    assert golden.mismatch("batched", here) is None, golden.mismatch("batched", here)


def test_whole_episodes_equal_the_golden_digests():
    """One episode per scenario, law, engine, certificate and condition of tests/golden.py's EPISODES."""
    from tests import golden

    here = golden.episode_digests()
    assert len(here) == len(golden.EPISODES) and all(row["steps"] > 100 for row in here)
    assert sum(row["active"] > 0 for row in here) >= len(here) - 3  # the shields act (not under "none", "line")
    assert golden.mismatch("episodes", here) is None, golden.mismatch("episodes", here)


def test_a_changed_digest_is_reported_with_the_command_that_regenerates_it():
    from tests import golden

    rows = golden.expected("episodes")
    assert golden.mismatch("episodes", rows) is None
    changed = [dict(rows[0], digest="0" * 64)] + rows[1:]
    message = golden.mismatch("episodes", changed)
    assert message is not None and "1 of" in message and golden.COMMAND in message
    assert "rows, the golden file has" in golden.mismatch("episodes", rows[1:])
