"""``ca-bench``: throughput of the batched core and compute time of the shield laws.

These are benchmarks that report figures, not tests: nothing here asserts on time.

    ca-bench core     # agent-steps/s of SwarmCore, N = 8, B = 1, 64, 1024, no shield
    ca-bench core --task goal,search   # the search task's belief update beside the goal task
    ca-bench shield   # ms per step of a law for all N vehicles of the `random` scenario
                      # (replayed states, fastest of --repeats calls; and in the loop)
    ca-bench shield --shield robust,many-vehicle --n-agents 8,32
    ca-bench shield --n-agents 8,32,200 --shield-option 'engine=["numpy", "compiled"]' \
        --shield-option 'certificate=["stopping", "timed"]'   # both certificates, both engines, one run
    ca-bench laws     # the leaderboard: every law on the validation scenarios, and its
                      # compute time at N = 8, 32, 200 (docs/leaderboard.md; train/leaderboard.py)
    ca-bench pettingzoo  # us per PettingZoo step, N = 8, bare and in ShieldWrapper (robust)
    ca-bench train       # agent-steps/s of ca-train (default arguments), unshielded and robust
    ca-bench train --set n_envs=2 --set n_steps=128 --set batch_size=1152 --set n_epochs=10   # other settings
    ca-bench train --against ../old-tree --rounds 3   # this code's defaults against an older tree's
    ca-bench train --to-solve --budget 1000000   # time to solve random-8, shielded, per algorithm, side by side
    ca-bench scale       # ms per call of the robust law at fixed density, N = 1,000 ... 100,000
    ca-bench scale --shield-option 'engine=["numpy", "compiled"]'   # both engines of the robust law
    ca-bench swarm --image swarm.png   # the robust law in the loop for 100,000 vehicles of `random`
    ca-bench core --shield none,robust     # the batched core stepped through shielded_step

Side by side with another version of the code: ``--against TREE`` (core, shield,
pettingzoo, scale) runs the same benchmark in subprocesses, alternately with this tree's
code and with the code of the source tree ``TREE`` (e.g. a ``git worktree`` of an older
commit), ``--rounds`` times each, and prints both with their ratio. On a shared machine
only such ratios mean much.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from agents import GoalSeeker
from ca_env.config import EnvConfig
from ca_env.core import SwarmCore
from shield import LAWS
from shield.filter import LAW_OPTIONS
from shield.registry import check_law_dim
from train import cli
from train.leaderboard import LawsArgs
from train.shield_timing import bench_shield, law_spec_fields
from train.provenance import provenance


def bench_core(n_agents: int = 8, batch_sizes: Sequence[int] = (1, 64, 1024), seconds: float = 2.0, seed: int = 0,
               task: str = "goal", law: str = "none") -> list[dict]:
    """Agent-steps per second of :class:`SwarmCore` under random actions, with auto-reset.

    Each step goes through :func:`ca_env.episode.shielded_step` with ``law`` (``"none"``:
    no shield), as every stepping path does.

    Each batch size runs for about ``seconds``; the figure is the median of 5 timed
    chunks, so a burst of load elsewhere on the machine does not dominate. ``task="search"``
    times the search task with its default parameters (:mod:`ca_env.search`: the particle
    filter's update every ``sensing_period`` steps, observations with the belief slots).
    """
    from ca_env.episode import shielded_step
    from shield import Shield

    rows = []
    for batch in batch_sizes:
        config = EnvConfig(scenario="random", n_agents=n_agents, max_steps=400, task=task)
        core = SwarmCore(config, batch_size=batch)
        core.reset(seeds=[seed + b for b in range(batch)])
        rng = np.random.default_rng(seed)
        actions = rng.uniform(-1, 1, size=(batch, n_agents, 2))
        shield = None if law == "none" else Shield.for_config(law, config)

        def run(steps: int) -> None:
            for _ in range(steps):
                output = shielded_step(core, actions, shield).output
                done = np.flatnonzero(output.terminated | output.truncated)
                if done.size:
                    core.reset(indices=done)

        # Chunks are whole update periods of the task (the search task's filter runs every sensing
        # period), and a chunk that skipped the update would time the cheap steps only.
        period = core.task.update_period
        warmup = period * max(1, -(-5 // period))
        start = time.perf_counter()
        run(warmup)
        per_step = max((time.perf_counter() - start) / warmup, 1e-6)
        chunk = period * max(1, int(seconds / 5 / per_step / period))
        rates = []
        for _ in range(5):
            start = time.perf_counter()
            run(chunk)
            rates.append(chunk * batch * n_agents / (time.perf_counter() - start))
        rows.append({"task": task, "law": law, "n_agents": n_agents, "batch": batch,
                     "agent_steps_per_s": float(np.median(rates))})
    return rows


def bench_pettingzoo(n_agents: int = 8, law: str | None = None, steps: int = 2000, seed: int = 0,
                     engine: str | None = None) -> dict:
    """Microseconds per ``step`` of the PettingZoo env (``law`` given: inside :class:`shield.ShieldWrapper`;
    ``engine``: the robust law's, None for its default).

    Random actions, auto-reset; the figure is the median of 5 timed chunks of ``steps / 5``
    steps (reset calls excluded from the timing), in wall-clock time (``us_per_step``) and
    in CPU time (``cpu_us_per_step``, which a shared machine inflates less).
    """
    from ca_env import SwarmEnv
    from shield import ShieldWrapper

    config = EnvConfig(scenario="random", n_agents=n_agents, max_steps=400)
    env = SwarmEnv(config)
    if law is not None:
        env = ShieldWrapper(env, law, **_engine_option(engine))
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    agents = list(env.possible_agents)
    chunk = max(1, steps // 5)
    timings, cpu_timings = [], []
    for _ in range(5):
        actions = [dict(zip(agents, rng.uniform(-1, 1, size=(len(agents), 2)))) for _ in range(chunk)]
        elapsed = cpu = 0.0
        for action in actions:
            start, start_cpu = time.perf_counter(), time.process_time()
            _, _, terminated, truncated, _ = env.step(action)
            cpu += time.process_time() - start_cpu
            elapsed += time.perf_counter() - start
            if any(terminated.values()) or any(truncated.values()):
                env.reset()
        timings.append(elapsed / chunk)
        cpu_timings.append(cpu / chunk)
    return {"n_agents": n_agents, "law": law or "none", "engine": engine or "numpy",
            "us_per_step": 1e6 * float(np.median(timings)), "cpu_us_per_step": 1e6 * float(np.median(cpu_timings))}


def bench_train(laws: Sequence[str] = ("none", "robust"), timesteps: int = 46_080, seed: int = 0, **overrides) -> list[dict]:
    """Agent-steps/s of ``ca-train`` (SB3 backend, default arguments and ``overrides``) for each law.

    Two figures per law: ``learn``, the rate :func:`train.train.train` reports (PPO's
    ``learn``, rollouts and updates), and ``process``, agent-steps over the whole call
    (building the envs and PPO, and saving the model, included; imports excluded, as
    they are paid once per process). The run folders go to a temporary directory.
    """
    import tempfile

    from train.train import TrainArgs, train

    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for law in laws:
            args = TrainArgs(run_dir=f"{folder}/{law}", seed=seed, timesteps=timesteps, shield=law, progress=False,
                             force=True, **overrides)
            start = time.perf_counter()
            result = train(args)
            elapsed = time.perf_counter() - start
            rows.append({"law": law, "timesteps": result["timesteps"], "learn_agent_steps_per_s": result["agent_steps_per_s"],
                         "process_agent_steps_per_s": result["timesteps"] / elapsed})
    return rows


#: ``ca-bench train --to-solve``: the arms timed by default (``ca-compare``'s names: PPO, PPO-Lagrangian, MAPPO and
#: MAPPO-L, unshielded and under the robust shield), the held-out set, and the criterion: the policy under the robust
#: shield reaches :data:`SOLVE_FRACTION` of the goals GoalSeeker reaches under it, with no violation.
SOLVE_ARMS = ("unshielded", "shielded", "ppo-lagrangian", "mappo", "mappo-shielded", "mappo-lagrangian")
SOLVE_SET = "random-8"
SOLVE_LAW = "robust"
SOLVE_FRACTION = 0.95


def solve_check(policy, config: EnvConfig, seeds: Sequence[int], reference_goals: float) -> dict[str, Any]:
    """One check of the criterion: ``policy`` under the robust shield on ``seeds`` against GoalSeeker's goals.

    Returns ``{"goals", "violations", "solved"}``: the fraction of vehicles that reached their goal, the violating
    pair-steps (closer than d_min) over every episode, and whether goals >= SOLVE_FRACTION * reference_goals with no
    violation.
    """
    from train.rollout import rollout

    result = rollout(config, policy, seeds, law=SOLVE_LAW)
    goals = float(result.metrics["goals_reached"])
    violations = int(sum(episode["violations"] for episode in result.episodes))
    return {"goals": goals, "violations": violations,
            "solved": bool(goals >= SOLVE_FRACTION * reference_goals and violations == 0)}


#: :func:`flattens_at`: goal fractions this close count as level (16 random-8 starts are 128 vehicles: one goal
#: fraction's standard error is up to about 0.044).
FLAT_TOLERANCE = 0.05


def flattens_at(checks: Sequence[dict[str, Any]], tolerance: float = FLAT_TOLERANCE) -> int | None:
    """Agent-steps of the first check from which an arm's learning curve is level: no later check has more than
    ``tolerance`` more goals than it (``goals``: fractions). None with fewer than three checks, or when the curve
    is still rising at its last two checks (its last is more than ``tolerance`` above the one before)."""
    if not (isinstance(tolerance, (int, float)) and np.isfinite(tolerance) and tolerance >= 0):
        raise ValueError(f"tolerance must be a finite number >= 0, got {tolerance!r}")
    goals = [float(check["goals"]) for check in checks]
    if len(goals) < 3 or goals[-1] > goals[-2] + tolerance:
        return None
    for k, value in enumerate(goals[:-1]):
        if max(goals[k + 1:]) <= value + tolerance:
            return int(checks[k]["agent_steps"])
    return None


def bench_to_solve(arms: Sequence[str] = SOLVE_ARMS, budget: int = 1_000_000, eval_every: int = 100_000,
                   seed: int = 0, episodes: int = 16, eval_max_steps: int | None = None, ppo_shape: str = "fast",
                   folder: str | None = None, progress: bool = False, full_curve: bool = False,
                   **overrides) -> list[dict[str, Any]]:
    """Time to solve: wall time and agent-steps of training until each arm's policy is solved (:func:`solve_check`).

    Each arm trains as ``ca-compare`` trains it (:func:`train.compare.training_args`: its algorithm, law, mix and
    shape; SB3 arms with ``ppo_shape``, MAPPO arms with :data:`train.compare.MAPPO_SHAPE`; ``overrides``: further
    TrainArgs fields for every arm) in chunks of ``eval_every`` agent-steps, each chunk a ``--resume`` of the run
    to the next multiple (a training stops at the end of the rollout that reaches it). After each chunk its model is
    checked on ``episodes`` held-out starts of ``ca-compare``'s random-8 set. The arms run one after another. An
    arm stops at its first solved check, or with ``full_curve`` goes on to ``budget`` (its checks: its learning curve).

    Returns one row per arm: ``arm``, ``algo``, ``train_law``, ``solved``, ``agent_steps`` and ``wall_time_s`` (the
    training's, at the first solved check; None if never), ``budget``, ``trained`` (agent-steps at the end),
    ``train_wall_time_s`` (every train() call: building the envs and saving the model included; the checks not),
    ``reference_goals`` (GoalSeeker's, shielded, on the same starts), ``checks`` (each: agent-steps, training wall
    time, goals, violations, solved), ``flattens_at`` (:func:`flattens_at` of the checks) and ``report``
    ("solved at ..." or "not solved at B").
    """
    import dataclasses as dc
    import tempfile

    from agents import make_policy
    from train import compare
    from train.train import train

    eval_set = next(s for s in compare.EVAL_SETS if s.name == SOLVE_SET)
    index = compare.EVAL_SETS.index(eval_set)
    config = eval_set.config(EnvConfig.neighbors_observed)
    if eval_max_steps is not None:
        config = config.replace(max_steps=eval_max_steps)
    seeds = [compare.EVAL_SEED_BASE + 100 * index + e for e in range(episodes)]  # ca-compare's held-out starts
    reference = solve_check(GoalSeeker.for_config(config), config, seeds, 0.0)["goals"]
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        where = Path(folder) if folder is not None else Path(scratch)
        for name in arms:
            condition = compare.ALL_CONDITIONS[name]
            args = dc.replace(compare.training_args(condition, seed, min(eval_every, budget), where,
                                                    ppo_shape=ppo_shape), **overrides)
            checks, wall, solved_at = [], 0.0, None
            while True:
                start = time.perf_counter()
                result = train(args)
                wall += time.perf_counter() - start
                if result["interrupted"]:
                    raise KeyboardInterrupt(result["signal"])
                trained = int(result["timesteps"])
                check = solve_check(make_policy(str(compare.model_path(args.run_dir)), config), config, seeds,
                                    reference)
                checks.append({"agent_steps": trained, "train_wall_time_s": round(wall, 2), **check})
                if progress:
                    print(f"ca-bench train --to-solve: {name} at {trained} agent-steps ({wall:.0f} s): goals "
                          f"{check['goals']:.3f} of GoalSeeker's {reference:.3f}, {check['violations']} violations",
                          flush=True)
                if check["solved"] and solved_at is None:
                    solved_at = checks[-1]
                if (solved_at is not None and not full_curve) or trained >= budget:
                    break
                args = dc.replace(args, resume=args.run_dir, force=False,
                                  timesteps=min(budget, (trained // eval_every + 1) * eval_every))
            rows.append({
                "arm": name, "algo": args.algo, "train_law": args.shield, "solved": solved_at is not None,
                "agent_steps": None if solved_at is None else solved_at["agent_steps"],
                "wall_time_s": None if solved_at is None else solved_at["train_wall_time_s"], "budget": budget,
                "trained": trained, "train_wall_time_s": round(wall, 2), "reference_goals": reference,
                "eval_set": SOLVE_SET, "eval_law": SOLVE_LAW, "episodes": episodes, "eval_max_steps": config.max_steps,
                "full_curve": full_curve, "checks": checks, "flattens_at": flattens_at(checks),
                "report": (f"solved at {solved_at['agent_steps']} agent-steps, {solved_at['train_wall_time_s']:.0f} s"
                           if solved_at is not None else f"not solved at {budget}"),
            })
    return rows


def fixed_density_scene(n_agents: int, seed: int = 0, *, batch: int | None = None, spacing: float = 6.0,
                        jitter: float = 1.5, speed: float = 3.0, a_max: float = 1.7):
    """A swarm at fixed density: ``(positions, velocities, nominal)``, ``(..., N, 2)`` m, m/s, m/s^2.

    Vehicle i sits on a square grid of ``spacing`` (row-major, ``ceil(sqrt(N))`` per row),
    jittered uniformly by up to ``jitter`` m in each coordinate; velocities are uniform on
    the disk of radius ``speed`` and nominal accelerations uniform on the disk of radius
    ``a_max``. The density, and so the work per vehicle, does not change with N. ``batch``
    adds a leading axis of independent scenes.
    """
    rng = np.random.default_rng(seed)
    shape = (n_agents,) if batch is None else (batch, n_agents)
    side = int(np.ceil(np.sqrt(n_agents)))
    grid = spacing * np.stack(np.divmod(np.arange(n_agents), side), axis=-1)[:, ::-1].astype(float)
    positions = grid + rng.uniform(-jitter, jitter, size=shape + (2,))

    def disk(radius: float) -> np.ndarray:
        angle = rng.uniform(0.0, 2.0 * np.pi, size=shape)
        length = radius * np.sqrt(rng.uniform(0.0, 1.0, size=shape))
        return np.stack([length * np.cos(angle), length * np.sin(angle)], axis=-1)

    return positions, disk(speed), disk(a_max)


def bench_scale(sizes: Sequence[int] = (200, 1000, 5000, 10000, 100000), law: str = "robust", seed: int = 0,
                repeats: int = 5, batch: int | None = None, dt: float = 0.05, d_min: float = 2.0,
                a_max: float = 1.7, engine: str | None = None, **scene) -> list[dict]:
    """Milliseconds per call of ``law`` (``engine``: the robust law's, None for its default) for all N
    vehicles of a :func:`fixed_density_scene`.

    Figures per N, each the fastest of ``repeats`` calls after one warm-up call:
    ``law_ms``, the law's function itself, and ``shield_ms``, through :class:`shield.Shield`
    (the array checks every stepping path pays), in wall-clock time; and ``law_cpu_ms``,
    the law's CPU time (``time.process_time``), which a machine shared with other jobs
    inflates much less than the wall clock (the law runs on one thread). Also reports how
    many vehicles are threatened and overriding, so that runs of different code can be
    checked to face the same conflicts.
    """
    from shield import Shield
    from shield.filter import law_function

    function = law_function(law)
    options = _engine_option(engine)
    shield = Shield(law, d_min, dt, options)
    rows = []
    for n in sizes:
        positions, velocities, nominal = fixed_density_scene(n, seed, batch=batch, a_max=a_max, **scene)
        bounds = np.full(positions.shape[:-1], a_max)
        figures = {}
        for name, call in (("law", lambda: function(positions, velocities, nominal, d_min=d_min, a_max=bounds, dt=dt,
                                                    **options)),
                           ("shield", lambda: shield(positions, velocities, nominal, bounds))):
            result = call()
            best = best_cpu = np.inf
            for _ in range(repeats):
                start, start_cpu = time.perf_counter(), time.process_time()
                call()
                best_cpu = min(best_cpu, time.process_time() - start_cpu)
                best = min(best, time.perf_counter() - start)
            figures[name], figures[name + "_cpu"] = 1e3 * best, 1e3 * best_cpu
        vehicles = n * (batch or 1)
        rows.append({"law": law, "engine": engine or "numpy", "n_agents": n, "batch": batch or 1, "law_ms": figures["law"],
                     "law_cpu_ms": figures["law_cpu"], "shield_ms": figures["shield"],
                     "us_per_vehicle": 1e3 * figures["law_cpu"] / vehicles,
                     "threatened": int(np.count_nonzero(result.threats)), "overriding": int(np.count_nonzero(result.active)),
                     "repeats": repeats})
    return rows


def bench_swarm(n_agents: int = 100_000, steps: int = 40, seed: int = 0, image: str | None = None,
                engine: str | None = None) -> dict:
    """The robust law (``engine``: its engine, None for the default) in the loop for a swarm of ``n_agents``
    vehicles of the ``random`` scenario.

    The env's own path at swarm scale: :class:`ca_env.core.SwarmCore` (above
    :data:`ca_env.neighbors.DENSE_LIMIT` vehicles its neighbours and violating pairs come from a
    k-d tree, with no ``N x N`` array), the scenario's start drawn from ``seed`` and checked, the
    law's certified start condition (:func:`ca_env.episode.check_starts`), :class:`agents.GoalSeeker`
    on the observations and :func:`ca_env.episode.shielded_step` with the robust
    :class:`shield.Shield`. Separation is counted by the core from the actual positions after
    every step (``StepOutput.min_separation`` and ``violating_pairs``).

    Returns:
        ``n_agents``, ``steps``, ``law_ms`` (median per step; ``law_cpu_ms`` in CPU time, and
        ``law_cpu_ms_last`` that of the last step) and ``step_ms`` (median of the whole step:
        policy, law and core), ``reset_s`` (drawing and checking the start), ``min_separation``
        (m, over every pair and step, the start included), ``violating_pair_steps``,
        ``overriding`` (mean per step), ``certified_start`` and ``image`` (the path written, or None).
    """
    from ca_env.episode import check_starts, shielded_step
    from shield import Shield

    config = EnvConfig(scenario="random", n_agents=n_agents, max_steps=max(steps, 1))
    core = SwarmCore(config)
    begin = time.perf_counter()
    core.reset(seeds=[seed])
    reset_s = time.perf_counter() - begin
    law = Shield.for_config("robust", config, **_engine_option(engine))
    certified = check_starts(core, law)
    law_times, law_cpu_times = [], []

    def timed_law(*arrays):
        start_law, start_cpu = time.perf_counter(), time.process_time()
        result = law(*arrays)
        law_cpu_times.append(time.process_time() - start_cpu)
        law_times.append(time.perf_counter() - start_law)
        return result

    policy = GoalSeeker.for_config(config)
    observations = core.observe()
    min_separation, violations = float(core.min_separation.min()), 0
    step_times, overriding = [], []
    transition = None
    for _ in range(steps):
        begin = time.perf_counter()
        transition = shielded_step(core, policy.act_array(observations), timed_law)
        step_times.append(time.perf_counter() - begin)
        output = transition.output
        observations = output.observations
        min_separation = min(min_separation, float(output.min_separation.min()))
        violations += int(output.violating_pairs.sum())
        overriding.append(int(np.count_nonzero(transition.active)))
        if output.terminated[0] or output.truncated[0]:
            break
    done = len(step_times)
    if image is not None:
        from ca_env.rendering import save_swarm_still

        active = np.zeros(n_agents, dtype=bool) if transition is None else transition.active[0]
        with cli.atomic_path(image) as temporary:
            save_swarm_still(core.positions[0], core.velocities[0], active, config.d_min, temporary,
                             title=f"robust law, {n_agents:,} vehicles of 'random' (seed {seed}) after {done} steps "
                                   f"of {config.dt:g} s; min separation {min_separation:.2f} m")
    return {"n_agents": n_agents, "engine": engine or "numpy", "steps": done,
            "law_ms": 1e3 * float(np.median(law_times)) if done else 0.0,
            "law_cpu_ms": 1e3 * float(np.median(law_cpu_times)) if done else 0.0,
            "law_cpu_ms_last": 1e3 * law_cpu_times[-1] if done else 0.0,
            "step_ms": 1e3 * float(np.median(step_times)) if done else 0.0, "reset_s": reset_s,
            "min_separation": min_separation, "violating_pair_steps": violations,
            "overriding": float(np.mean(overriding)) if done else 0.0,
            "certified_start": None if certified is None else bool(certified[0]), "image": image}


def _engine_option(engine: str | None) -> dict[str, str]:
    """The robust law's ``engine`` option, or none (its default, and what older trees understand)."""
    return {} if engine is None else {"engine": engine}


#: The benchmark functions that ``--against`` can run in another source tree, by subcommand.
SIDE_BY_SIDE = {"core": "bench_core", "shield": "bench_shield", "pettingzoo": "bench_pettingzoo", "scale": "bench_scale",
                "train": "bench_train"}

_WORKER = """
import importlib.util, json, sys
tree, bench_file, name, calls = sys.argv[1], sys.argv[2], sys.argv[3], json.loads(sys.argv[4])
sys.path.insert(0, tree)
spec = importlib.util.spec_from_file_location("_ca_bench_side_by_side", bench_file)
module = importlib.util.module_from_spec(spec)
sys.modules[spec.name] = module  # dataclasses look their module up there
spec.loader.exec_module(module)
import shield
if not shield.__file__.startswith(tree):
    raise SystemExit(f"shield imported from {shield.__file__}, not from {tree}")
rows = []
for kwargs in calls:
    result = getattr(module, name)(**kwargs)
    rows.extend(result if isinstance(result, list) else [result])
print(json.dumps(rows))
"""


def run_in_tree(tree: str | os.PathLike, name: str, calls: Sequence[dict], module: str | os.PathLike | None = None
                ) -> list[dict]:
    """Rows of ``<module>.<name>(**kwargs)`` for each of ``calls``, run in a subprocess on the code of source tree ``tree``.

    The functions are those of the file ``module`` (default: this one), so both versions
    are timed (or checked) by the same code; ``ca_env``, ``shield``, ``agents`` and ``train``
    are imported from ``tree``.
    """
    tree = str(Path(tree).resolve())
    module = str(Path(__file__ if module is None else module).resolve())
    environment = {**os.environ, "PYTHONPATH": tree}
    done = subprocess.run([sys.executable, "-c", _WORKER, tree, module, name, json.dumps(calls)],
                          capture_output=True, text=True, env=environment, cwd=tree)
    if done.returncode != 0:
        raise RuntimeError(f"benchmark in {tree} failed:\n{done.stderr.strip()}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def side_by_side(name: str, calls: Sequence[dict], against: str | os.PathLike, rounds: int = 3,
                 figure: str = "law_ms", lower_is_better: bool = True) -> list[dict]:
    """This tree's code against ``against``'s, alternately in ``rounds`` rounds of subprocesses (:func:`run_in_tree`).

    The order within a round alternates (this, base; base, this; ...), so that a slow
    spell of the shared machine falls on both. The base runs each call with its ``engine`` (the robust law's) where
    the base tree has that engine (:func:`engine_choices`, asked of it), else without it (its default: an older tree
    has no engine option; the row's ``base_engine`` says which ran). Each row keeps the best ``figure`` over the
    rounds for each version, as ``<figure>`` (this code) and ``base_<figure>``, and their
    ratio ``base / this`` (> 1: this code is faster) for times, ``this / base`` for rates.
    """
    here = Path(__file__).resolve().parents[1]
    # The base tree runs the engines it has; an older tree has no `engine` option (the robust law's) and runs its
    # default instead.
    base_engines = set(run_in_tree(against, "engine_choices", [{}])[0]["engines"]) if any(
        "engine" in kwargs for kwargs in calls) else set()
    base_calls = [{key: value for key, value in kwargs.items() if key != "engine" or value in base_engines}
                  for kwargs in calls]
    best: dict[str, list[dict]] = {}
    for round_ in range(rounds):
        for version, tree in ((("this", here), ("base", against)) if round_ % 2 == 0 else
                              (("base", against), ("this", here))):
            rows = run_in_tree(tree, name, calls if version == "this" else base_calls)
            if version not in best:
                best[version] = rows
                continue
            for kept, row in zip(best[version], rows):
                better = row[figure] < kept[figure] if lower_is_better else row[figure] > kept[figure]
                if better:
                    kept.update(row)
    rows = []
    for this, base in zip(best["this"], best["base"]):
        ratio = base[figure] / this[figure] if lower_is_better else this[figure] / base[figure]
        rows.append({**this, **{f"base_{key}": value for key, value in base.items()}, "ratio": ratio,
                     "rounds": rounds, "against": str(against)})
    return rows


def _against_arg():
    return cli.arg(None, metavar="TREE", help="also run the benchmark on the code of this source tree (e.g. a git "
                   "worktree of an older commit), alternately with this tree's, and print the ratio")


def _rounds_arg():
    return cli.arg(3, type=cli.positive_int, metavar="R", help="with --against: rounds of alternated subprocesses "
                   "per version (the best of them is kept)")


def _engine_choices() -> tuple[str, ...]:
    # shield.robust.ENGINES, without importing the law; ("numpy",) where an older tree (--against's
    # worker runs this file on it) has no engine option.
    spec = LAW_OPTIONS["robust"].get("engine")
    return ("numpy",) if spec is None else tuple(spec.choices)


def engine_choices() -> dict[str, list[str]]:
    """``{"engines": [...]}``: the robust law's engines in the tree this file runs on (:func:`side_by_side` asks the
    base tree through :func:`run_in_tree`)."""
    return {"engines": list(_engine_choices())}


def _shield_option_arg(what: str):
    return cli.arg(factory=dict, flag="--shield-option", action="append", type=cli.key_value, metavar="KEY=VALUE",
                   help=f"{what} (repeatable); engine=ENGINE, or a JSON list such as engine='[\"numpy\", \"compiled\"]' "
                        f"to time several side by side, is the robust law's engine (engines: "
                        f"{', '.join(_engine_choices())}); VALUE is parsed as JSON when possible")


def take_engines(options: Any, *, many: bool = True) -> tuple[list[str], dict[str, Any]]:
    """The robust law's engines out of ``--shield-option`` (``engine=E`` or a JSON list of engines; numpy without),
    and the other options. ``ValueError`` naming ``--shield-option`` for an unknown engine, or a list where one
    engine is timed."""
    options = dict(options or [])
    engines = options.pop("engine", "numpy")
    engines = engines if isinstance(engines, list) else [engines]
    choices = _engine_choices()
    if not engines or any(engine not in choices for engine in engines):
        raise ValueError(f"argument --shield-option: engine must be one of {', '.join(choices)}"
                         f"{' or a JSON list of them' if many else ''}, got {engines!r}")
    if not many and len(engines) != 1:
        raise ValueError(f"argument --shield-option: this benchmark times one engine, got {engines!r}")
    return list(dict.fromkeys(engines)), options


def _engine_only(options: dict[str, Any]) -> None:
    if options:
        raise ValueError(f"argument --shield-option: only engine= is an option here, got {', '.join(options)}")


def _check_against(args) -> None:
    # The robust law is one module, robust.py, in the shield/ of older trees, the package shield/robust/ since issue 22.
    if args.against is not None and not any((Path(args.against) / "shield" / law).is_file()
                                            for law in ("robust.py", "robust/__init__.py")):
        raise ValueError(f"argument --against: {args.against} is not a source tree of this project (no robust law in "
                         "its shield/)")


@dataclass
class CoreArgs:
    """Arguments of ``ca-bench core``: each field is a flag (:mod:`train.cli`)."""

    n_agents: int = cli.n_agents_arg(8, many=False, help="swarm size N (one value)")
    batch: list[int] = cli.list_arg([1, 64, 1024], item=int, what="integers", minimum=1, metavar="B",
                                    help="comma-separated batch sizes B")
    seconds: float = cli.arg(2.0, type=cli.positive_float, metavar="S", help="time per batch size, s")
    seed: int = cli.seed_arg(0, help="first reset seed")
    task: list[str] = cli.list_arg(["goal"], item=str, what="tasks", choices=["goal", "search"], metavar="TASK",
                                   help="comma-separated tasks (EnvConfig.task) to time, side by side")
    shield: list[str] = cli.shield_arg(["none"], many=True, choices=[law for law in LAWS if law != "two-vehicle"],
                                       help="comma-separated laws to step through (none: no shield)")
    json: str | None = cli.arg(None, metavar="PATH", help="also write the rows to this JSON file")
    against: str | None = _against_arg()
    rounds: int = _rounds_arg()

    def validate(self) -> None:
        cli.check_finite(self.seconds, "--seconds", minimum=0.0, min_open=True)
        cli.check_output_file(self.json, "--json")
        _check_against(self)


@dataclass
class ShieldArgs:
    """Arguments of ``ca-bench shield``: each field is a flag (:mod:`train.cli`)."""

    shield: list[str] = cli.shield_arg(["robust"], many=True, choices=list(LAWS),
                                       help="comma-separated shield laws to time (none: the pass-through, the "
                                            "floor of a call)")
    n_agents: list[int] = cli.n_agents_arg([2, 8, 32, 64, 100, 200, 1000], help="comma-separated swarm sizes N")
    dim: list[int] = cli.dim_arg(many=True, help="comma-separated dimensions D the vehicles fly in (EnvConfig.dim: "
                                                 "2, the plane, 3, space), each timed in the same run; every law of "
                                                 "--shield must be defined for each")
    steps: int = cli.arg(200, type=cli.positive_int, metavar="T", help="steps of the recorded episode")
    repeats: int = cli.arg(5, type=cli.positive_int, metavar="R",
                           help="replay each recorded state this many times, keep the fastest")
    seed: int = cli.seed_arg(0, help="reset seed of the episode")
    shield_options: dict[str, Any] = _shield_option_arg("option of the one law given with --shield (e.g. "
                                                        "certificate=stopping, the robust law's certificate before the "
                                                        "timed one became its default; "
                                                        "certificate='[\"timed\", \"stopping\"]' "
                                                        "times both certificates side by side)")
    json: str | None = cli.arg(None, metavar="PATH", help="also write the rows to this JSON file")
    against: str | None = _against_arg()
    rounds: int = _rounds_arg()
    engine: list[str] = dataclasses.field(default_factory=lambda: ["numpy"])  # from --shield-option engine=
    #: from --shield-option certificate='["stopping", "timed"]' (a JSON list: each timed in the same run); [{}]: one
    certificate: list[dict[str, str]] = dataclasses.field(default_factory=lambda: [{}])

    def validate(self) -> None:
        cli.check_output_file(self.json, "--json")
        for dim in self.dim:
            for law in self.shield:
                try:
                    check_law_dim(law, dim)
                except ValueError as error:
                    raise ValueError(f"argument --dim: {error}") from None
        self.engine, options = take_engines(self.shield_options)
        certificates = options.pop("certificate") if isinstance(options.get("certificate"), list) else None
        self.shield_options = cli.one_law_options(self.shield, options, [0.05])
        if certificates is not None:
            if not certificates:
                raise ValueError("argument --shield-option: certificate must be a certificate or a non-empty JSON "
                                 "list of them")
            self.certificate = [cli.one_law_options(self.shield, [("certificate", c)], [0.05])
                                for c in dict.fromkeys(certificates)]
        _check_against(self)


@dataclass
class PettingZooArgs:
    """Arguments of ``ca-bench pettingzoo``: each field is a flag (:mod:`train.cli`)."""

    n_agents: list[int] = cli.n_agents_arg([8], help="comma-separated swarm sizes N")
    shield: list[str] = cli.shield_arg(["none", "robust"], many=True, choices=list(LAWS),
                                       help="comma-separated laws (none: the bare env; others: in ShieldWrapper)")
    steps: int = cli.arg(2000, type=cli.positive_int, metavar="T", help="timed steps per (N, law)")
    shield_options: dict[str, Any] = _shield_option_arg("the robust law's option")
    seed: int = cli.seed_arg(0, help="reset seed")
    json: str | None = cli.arg(None, metavar="PATH", help="also write the rows to this JSON file")
    against: str | None = _against_arg()
    rounds: int = _rounds_arg()
    engine: list[str] = dataclasses.field(default_factory=lambda: ["numpy"])  # from --shield-option engine=

    def validate(self) -> None:
        cli.check_output_file(self.json, "--json")
        self.engine, options = take_engines(self.shield_options)
        _engine_only(options)
        _check_against(self)


@dataclass
class ScaleArgs:
    """Arguments of ``ca-bench scale``: each field is a flag (:mod:`train.cli`)."""

    n_agents: list[int] = cli.n_agents_arg([200, 1000, 5000, 10000, 100000], help="comma-separated swarm sizes N")
    batch: int | None = cli.arg(None, type=cli.optional(cli.positive_int), metavar="B",
                                help="independent scenes per call (a leading batch axis); none: one scene")
    spacing: float = cli.arg(6.0, type=cli.positive_float, metavar="M", help="grid spacing, m (fixes the density)")
    speed: float = cli.arg(3.0, type=cli.positive_float, metavar="V", help="largest random speed, m/s")
    repeats: int = cli.arg(5, type=cli.positive_int, metavar="R", help="timed calls per N, the fastest kept")
    shield_options: dict[str, Any] = _shield_option_arg("the robust law's option")
    seed: int = cli.seed_arg(0, help="scene seed")
    json: str | None = cli.arg(None, metavar="PATH", help="also write the rows to this JSON file")
    against: str | None = _against_arg()
    rounds: int = _rounds_arg()
    engine: list[str] = dataclasses.field(default_factory=lambda: ["numpy"])  # from --shield-option engine=

    def validate(self) -> None:
        cli.check_finite(self.spacing, "--spacing", minimum=0.0, min_open=True)
        cli.check_finite(self.speed, "--speed", minimum=0.0, min_open=True)
        cli.check_output_file(self.json, "--json")
        self.engine, options = take_engines(self.shield_options)
        _engine_only(options)
        _check_against(self)


@dataclass
class TrainBenchArgs:
    """Arguments of ``ca-bench train``: each field is a flag (:mod:`train.cli`)."""

    shield: list[str] = cli.shield_arg(["none", "robust"], many=True, choices=["none", "many-vehicle", "robust"],
                                       help="comma-separated training laws")
    timesteps: int = cli.arg(46_080, type=cli.positive_int, metavar="INT", help="agent-steps per training")
    seed: int = cli.seed_arg(0, help="training seed")
    settings: dict[str, Any] = cli.arg(factory=dict, flag="--set", action="append", type=cli.key_value,
                                       metavar="KEY=VALUE", help="a ca-train argument other than its default, as a "
                                       "TrainArgs field (repeatable; e.g. --set n_epochs=10); VALUE is parsed as JSON "
                                       "when possible")
    json: str | None = cli.arg(None, metavar="PATH", help="also write the rows to this JSON file")
    against: str | None = _against_arg()
    rounds: int = _rounds_arg()
    to_solve: bool = cli.arg(False, help="time to solve instead of throughput: train each --arms arm in chunks of "
                                         "--eval-every agent-steps until its policy, under the robust shield, reaches "
                                         f"{SOLVE_FRACTION:g} of GoalSeeker's goals on held-out {SOLVE_SET} starts "
                                         "with 0 violations, or --budget runs out; --shield and --timesteps do not "
                                         "apply")
    arms: list[str] = cli.list_arg(SOLVE_ARMS, item=str, what="arm names", metavar="ARM", flag="--arms",
                                   help="--to-solve: comma-separated ca-compare arms, each trained as ca-compare "
                                        "trains it")
    budget: int = cli.arg(1_000_000, type=cli.positive_int, metavar="AGENT_STEPS",
                          help="--to-solve: agent-steps after which an arm is reported not solved")
    eval_every: int = cli.arg(100_000, type=cli.positive_int, metavar="AGENT_STEPS",
                              help="--to-solve: agent-steps of training between two checks")
    episodes: int = cli.episodes_arg(16, help="--to-solve: held-out starts of each check")
    eval_max_steps: int | None = cli.arg(None, type=cli.positive_int, metavar="STEPS",
                                         help=f"--to-solve: length of the check's episodes (default: the {SOLVE_SET} "
                                              "set's, 500)")
    ppo_shape: str = cli.arg("fast", choices=["default", "fast"],
                             help="--to-solve: the SB3 arms' PPO shape (as ca-compare --ppo-shape; the MAPPO arms "
                                  "train with train.compare.MAPPO_SHAPE)")
    progress: bool = cli.progress_arg(False, help="--to-solve: one line per check")
    full_curve: bool = cli.arg(False, help="--to-solve: train every arm to --budget even once it is solved, so that "
                                           "its checks are its whole learning curve (the time to solve is still its "
                                           "first solved check's)")
    folder: str | None = cli.arg(None, metavar="DIR", help="--to-solve: keep the arms' run folders (metrics.csv, "
                                                           "model.zip, config.json) under DIR/runs/ (an arm's earlier "
                                                           "run there is overwritten); default: a temporary folder")

    def validate(self) -> None:
        cli.check_output_file(self.json, "--json")
        self.settings = dict(self.settings or [])
        if self.to_solve:
            from train import compare

            unknown = [arm for arm in self.arms if arm not in compare.ALL_CONDITIONS
                       or compare.ALL_CONDITIONS[arm].scripted is not None]
            if unknown or not self.arms:
                raise ValueError(f"argument --arms: unknown or untrained arm(s) {unknown}; choose from "
                                 f"{[n for n, c in compare.ALL_CONDITIONS.items() if c.scripted is None]}")
            if self.against is not None:
                raise ValueError("argument --against: not with --to-solve (it times one tree)")
            if self.eval_every > self.budget:
                raise ValueError(f"argument --eval-every: {self.eval_every} is more than --budget {self.budget}")
        if self.folder is not None:
            if not self.to_solve:
                raise ValueError("argument --folder: only with --to-solve")
            if Path(self.folder).exists() and not Path(self.folder).is_dir():
                raise ValueError(f"argument --folder: {self.folder} is not a folder")
        from train.train import TrainArgs

        known = {f.name for f in dataclasses.fields(TrainArgs)} - {"run_dir", "seed", "timesteps", "shield", "progress",
                                                                   "force", "resume", "backend"}
        for key in self.settings:
            if key not in known:
                raise ValueError(f"argument --set: {key!r} is not a ca-train argument this benchmark can set; one of "
                                 f"{', '.join(sorted(known))}")
        try:
            if self.to_solve:  # every arm's training as it will run
                from train import compare

                for arm in self.arms:
                    dataclasses.replace(compare.training_args(compare.ALL_CONDITIONS[arm], self.seed, self.eval_every,
                                                              Path("unused"), ppo_shape=self.ppo_shape),
                                        **self.settings).validate()
            else:
                for law in self.shield:  # with each law timed (shield_options needs one)
                    TrainArgs(run_dir="unused", shield=law, **self.settings).validate()
        except (TypeError, ValueError) as error:
            raise ValueError(f"argument --set: {error}") from None
        _check_against(self)


@dataclass
class SwarmArgs:
    """Arguments of ``ca-bench swarm``: each field is a flag (:mod:`train.cli`)."""

    n_agents: int = cli.n_agents_arg(100_000, many=False, help="swarm size N (one value)")
    steps: int = cli.arg(40, type=cli.positive_int, metavar="T", help="steps flown")
    seed: int = cli.seed_arg(0, help="scenario seed")
    image: str | None = cli.arg(None, metavar="PNG", help="write a still of the last step here")
    shield_options: dict[str, Any] = _shield_option_arg("the robust law's option")
    json: str | None = cli.arg(None, metavar="PATH", help="also write the row to this JSON file")
    engine: str = "numpy"  # from --shield-option engine=

    def validate(self) -> None:
        cli.check_output_file(self.image, "--image")
        cli.check_output_file(self.json, "--json")
        engines, options = take_engines(self.shield_options, many=False)
        _engine_only(options)
        self.engine = engines[0]


SUBCOMMANDS = {
    "core": (CoreArgs, "agent-steps/s of the batched core"),
    "shield": (ShieldArgs, "ms per step of a shield law on the random scenario"),
    "laws": (LawsArgs, "the leaderboard: every shield law on the validation scenarios (docs/leaderboard.md)"),
    "pettingzoo": (PettingZooArgs, "us per step of the PettingZoo env, bare and in ShieldWrapper"),
    "train": (TrainBenchArgs, "agent-steps/s of ca-train (SB3 backend, default arguments or --set ones), or with "
                              "--to-solve the time to solve random-8 per algorithm"),
    "scale": (ScaleArgs, "ms per call of the robust law at fixed density, N up to 100,000"),
    "swarm": (SwarmArgs, "the robust law in the loop for 100,000 vehicles of the random scenario, with a still"),
}


def build_parser() -> argparse.ArgumentParser:
    """The command line, generated from :data:`SUBCOMMANDS` by :mod:`train.cli`."""
    return cli.build_parser(SUBCOMMANDS, prog="ca-bench", description=__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter)


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``ca-bench``. Exit codes: 0 done, 2 bad arguments, 130 interrupted (SIGINT), 143 SIGTERM."""
    args = cli.parse_into(build_parser(), SUBCOMMANDS, argv)
    try:
        with cli.SignalGuard("ca-bench"):
            return _run(args, provenance(argv, prog="ca-bench"))
    except KeyboardInterrupt as error:
        kept = f"; the results so far are in {Path(args.out) / 'leaderboard.json'}" if isinstance(args, LawsArgs) else \
            "; nothing written"
        print(f"ca-bench: interrupted{kept}", file=sys.stderr)
        return cli.exit_code(cli.interrupt_signum(error))


def _calls(args) -> list[dict]:
    """The keyword arguments of the benchmark function's calls for ``args`` (JSON-able, for :func:`run_in_tree`)."""
    if isinstance(args, CoreArgs):
        return [dict(n_agents=args.n_agents, batch_sizes=args.batch, seconds=args.seconds, seed=args.seed, task=task,
                     law=law) for task in args.task for law in args.shield]
    if isinstance(args, PettingZooArgs):
        return [dict(n_agents=n, law=None if law == "none" else law, steps=args.steps, seed=args.seed, **engine)
                for n in args.n_agents for law in args.shield for engine in _engines(args, law)]
    if isinstance(args, TrainBenchArgs):
        return [dict(laws=[law], timesteps=args.timesteps, seed=args.seed, **args.settings) for law in args.shield]
    if isinstance(args, ScaleArgs):
        return [dict(sizes=args.n_agents, seed=args.seed, repeats=args.repeats, batch=args.batch, spacing=args.spacing,
                     speed=args.speed, **engine) for engine in _engines(args, "robust")]
    # dim only where it is not 2, so that an older tree (--against) runs the same planar calls
    return [dict(law=law, sizes=args.n_agents, steps=args.steps, seed=args.seed, repeats=args.repeats,
                 **({"dim": dim} if dim != 2 else {}), **args.shield_options, **certificate, **engine)
            for dim in args.dim for law in args.shield for engine in _engines(args, law)
            for certificate in args.certificate]


def _engines(args, law: str) -> list[dict[str, str]]:
    """The ``engine`` keyword of each call for ``law``: one per engine of ``--shield-option engine=`` for the robust
    law (none for numpy, its default, so that older trees run the same calls), a single call without it for every
    other law."""
    if "engine" not in law_spec_fields(law)[1]:  # the robust law's option
        return [{}]
    return [{} if engine == "numpy" else {"engine": engine} for engine in args.engine]


#: Per subcommand: the row's identifying columns, its figure, and whether lower is better.
_FIGURES = {CoreArgs: (("task", "law", "n_agents", "batch"), "agent_steps_per_s", False),
            PettingZooArgs: (("n_agents", "law", "engine"), "cpu_us_per_step", True),
            ScaleArgs: (("engine", "n_agents", "batch"), "law_cpu_ms", True),
            ShieldArgs: (("law", "engine", "certificate", "n_agents"), "median_ms", True),
            TrainBenchArgs: (("law", "timesteps"), "learn_agent_steps_per_s", False)}


def cli_name(args) -> str:
    """The subcommand whose arguments ``args`` are."""
    return next(name for name, (cls, _) in SUBCOMMANDS.items() if isinstance(args, cls))


def _print_side_by_side(args, rows: list[dict]) -> None:
    keys, figure, lower = _FIGURES[type(args)]
    print(f"{figure}: this tree against {args.against}, best of {args.rounds} alternated rounds of subprocesses; "
          f"ratio {'base / this' if lower else 'this / base'} (> 1: this code is faster)")
    print(" ".join(f"{key:>10}" for key in keys) + f" {'this':>12} {'base':>12} {'ratio':>7}")
    for row in rows:
        print(" ".join(f"{str(row[key]):>10}" for key in keys) + f" {row[figure]:>12.4g} {row['base_' + figure]:>12.4g} "
              f"{row['ratio']:>7.2f}")


def _run(args, made_by: dict[str, Any]) -> int:
    """Run the subcommand of ``args``; ``made_by``: the command's :func:`train.provenance.provenance`, stored in
    every JSON written (the swarm row's key ``provenance``; in each row of a list of rows, which stays a list)."""
    if isinstance(args, LawsArgs):
        from train.leaderboard import main as leaderboard

        return leaderboard(args, made_by)
    if getattr(args, "against", None) is not None:
        keys, figure, lower = _FIGURES[type(args)]
        rows = side_by_side(SIDE_BY_SIDE[cli_name(args)], _calls(args), args.against, args.rounds, figure, lower)
        _print_side_by_side(args, rows)
    elif isinstance(args, CoreArgs):
        rows = [row for kwargs in _calls(args) for row in bench_core(**kwargs)]
        print(f"{'task':>7} {'law':>12} {'N':>5} {'B':>6} {'agent-steps/s':>15}")
        for row in rows:
            print(f"{row['task']:>7} {row['law']:>12} {row['n_agents']:>5} {row['batch']:>6} "
                  f"{row['agent_steps_per_s']:>15,.0f}")
    elif isinstance(args, SwarmArgs):
        rows = bench_swarm(args.n_agents, args.steps, args.seed, args.image, **_engine_option(
            None if args.engine == "numpy" else args.engine))
        print(f"{rows['n_agents']:,} vehicles of 'random', {rows['steps']} steps, {rows['engine']} engine: "
              f"law {rows['law_ms']:.1f} ms/step "
              f"({rows['law_cpu_ms']:.1f} ms CPU; last step {rows['law_cpu_ms_last']:.1f}), "
              f"whole step {rows['step_ms']:.1f} ms, start {rows['reset_s']:.1f} s, {rows['overriding']:.1f} "
              f"overriding per step, certified start {rows['certified_start']}, min separation "
              f"{rows['min_separation']:.3f} m, {rows['violating_pair_steps']} violating pair-steps"
              + (f"; still: {rows['image']}" if rows["image"] else ""))
    elif isinstance(args, ScaleArgs):
        rows = [row for kwargs in _calls(args) for row in bench_scale(**kwargs)]
        print(f"robust law at fixed density ({args.spacing:g} m grid, speeds up to {args.speed:g} m/s); "
              f"fastest of {args.repeats} calls")
        print(f"{'engine':>9} {'N':>7} {'B':>4} {'law ms':>9} {'law CPU ms':>11} {'Shield ms':>10} {'CPU us/vehicle':>15} "
              f"{'threatened':>11} {'overriding':>11}")
        for row in rows:
            print(f"{row['engine']:>9} {row['n_agents']:>7} {row['batch']:>4} {row['law_ms']:>9.3f} {row['law_cpu_ms']:>11.3f} "
                  f"{row['shield_ms']:>10.3f} {row['us_per_vehicle']:>15.3f} {row['threatened']:>11} "
                  f"{row['overriding']:>11}")
    elif isinstance(args, PettingZooArgs):
        rows = [bench_pettingzoo(**kwargs) for kwargs in _calls(args)]
        print(f"{'N':>5} {'law':>12} {'engine':>9} {'us/step':>10} {'CPU us/step':>12}")
        for row in rows:
            engine = row["engine"] if "engine" in law_spec_fields(row["law"])[1] else "-"
            print(f"{row['n_agents']:>5} {row['law']:>12} {engine:>9} {row['us_per_step']:>10.1f} "
                  f"{row['cpu_us_per_step']:>12.1f}")
    elif isinstance(args, TrainBenchArgs) and args.to_solve:
        rows = bench_to_solve(args.arms, args.budget, args.eval_every, args.seed, args.episodes, args.eval_max_steps,
                              args.ppo_shape, folder=args.folder, progress=args.progress, full_curve=args.full_curve,
                              **args.settings)
        first = rows[0]
        print(f"time to solve: under the {SOLVE_LAW} shield, {SOLVE_FRACTION:g} of GoalSeeker's goals "
              f"({first['reference_goals']:.3f}) on {first['episodes']} held-out {SOLVE_SET} starts "
              f"({first['eval_max_steps']} steps) with 0 violations; wall time: training only, checks left out")
        print(f"{'arm':>18} {'algo':>17} {'law':>7} {'agent-steps':>12} {'wall s':>8} {'goals':>6} {'viol.':>6} "
              f"{'flat from':>10}  report")
        for row in rows:
            last = row["checks"][-1]
            steps = "-" if row["agent_steps"] is None else f"{row['agent_steps']:,}"
            wall = "-" if row["wall_time_s"] is None else f"{row['wall_time_s']:.0f}"
            flat = "-" if row["flattens_at"] is None else f"{row['flattens_at']:,}"
            print(f"{row['arm']:>18} {row['algo']:>17} {row['train_law']:>7} {steps:>12} {wall:>8} "
                  f"{last['goals']:>6.3f} {last['violations']:>6} {flat:>10}  {row['report']}")
    elif isinstance(args, TrainBenchArgs):
        rows = [row for kwargs in _calls(args) for row in bench_train(**kwargs)]
        print("agent-steps/s of ca-train; learn: PPO's rollouts and updates; process: the whole train() call")
        print(f"{'law':>12} {'timesteps':>10} {'learn':>10} {'process':>10}")
        for row in rows:
            print(f"{row['law']:>12} {row['timesteps']:>10} {row['learn_agent_steps_per_s']:>10,.0f} "
                  f"{row['process_agent_steps_per_s']:>10,.0f}")
    else:
        rows = [row for kwargs in _calls(args) for row in bench_shield(**kwargs)]
        print("ms per step for all N vehicles; replay: fastest of --repeats passes over the recorded states, "
              "in loop: the call made during the episode"
              + "".join(f"; {key}={value!r}" for key, value in args.shield_options.items()))
        print(f"{'law':>12} {'engine':>9} {'certificate':>11} {'D':>2} {'N':>5} {'replay median':>14} {'replay mean':>12} "
              f"{'CPU median':>11} {'CPU mean':>9} {'in-loop median':>15} {'ms/vehicle':>11} {'overriding':>10}")
        for row in rows:
            print(f"{row['law']:>12} {row['engine']:>9} {row.get('certificate', '-'):>11} {row.get('dim', 2):>2} "
                  f"{row['n_agents']:>5} "
                  f"{row['median_ms']:>14.3f} {row['mean_ms']:>12.3f} {row['cpu_median_ms']:>11.3f} "
                  f"{row['cpu_mean_ms']:>9.3f} {row['in_loop_median_ms']:>15.3f} {row['per_vehicle_ms']:>11.4f} "
                  f"{row['mean_active']:>10.1f}")
    if args.json:
        rows = {**rows, "provenance": made_by} if isinstance(rows, dict) else [{**row, "provenance": made_by}
                                                                                for row in rows]
        cli.atomic_write_text(args.json, json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
