"""The robust law at scale: its pair finding against brute force, and its outputs bit for bit
against committed golden digests.

The scenes below and whole shielded episodes are digested (SHA-256 of every output array) and
compared with ``tests/golden/episodes.json`` (:mod:`tests.golden`; ``PYTHONPATH=. python -m
tests.golden --update`` regenerates it after a change meant to alter the law's outputs).
"""

from __future__ import annotations

import hashlib

import numpy as np

from shield.robust import candidate_pairs, robust_law, robust_view_law


def _scene(n, seed, *, spacing, speed, batch=None, jitter=None, mixed=False, rest=False):
    """A jittered grid (see train.bench.fixed_density_scene), here with test-only variations."""
    rng = np.random.default_rng(seed)
    shape = (n,) if batch is None else (batch, n)
    side = int(np.ceil(np.sqrt(n)))
    grid = spacing * np.stack(np.divmod(np.arange(n), side), axis=-1)[:, ::-1].astype(float)
    positions = grid + rng.uniform(-1, 1, size=shape + (2,)) * (0.25 * spacing if jitter is None else jitter)
    velocities = rng.uniform(-1, 1, size=shape + (2,)) * (0.0 if rest else speed / np.sqrt(2))
    a_max = rng.uniform(0.5, 4.0, size=shape) if mixed else np.full(shape, 1.7)
    nominal = rng.uniform(-1, 1, size=shape + (2,)) * 1.2 * a_max[..., None]
    return positions, velocities, nominal, a_max


#: (n, spacing m, speed m/s, batch, mixed a_max, at rest, dt s, options): dense and sparse,
#: batched, heterogeneous, starts inside d_min (recovery), the law's options.
CASES = [
    (n, spacing, speed, batch, mixed, rest, dt, options)
    for n, spacing, speed, batch in [(2, 3.0, 3.0, None), (2, 1.5, 0.0, 5), (8, 4.0, 2.0, None), (8, 2.5, 3.0, 16),
                                     (50, 6.0, 3.0, None), (50, 3.0, 1.0, 4), (200, 6.0, 3.0, None), (200, 20.0, 6.0, 2),
                                     (1000, 6.0, 3.0, None), (1000, 2.2, 2.0, None), (3000, 6.0, 4.0, 2)]
    for mixed in (False, True)
    for rest in ((False, True) if spacing < 2.5 else (False,))
    for dt in (0.01, 0.05, 0.1)
    for options in ({}, {"v_max": 2.5}, {"turn": 0.0, "creep_speed": 0.0}, {"separate": True},
                    {"keep_moving": False})
]


def _digest(result, regions: bool = True) -> str:
    digest = hashlib.sha256()
    for values in (result.accelerations, result.active, result.threats, result.nominal, result.engaged):
        digest.update(np.ascontiguousarray(values).tobytes())
    if regions and hasattr(result.regions, "capsules"):  # the corridors, as the renderer draws them
        capsules = result.regions.capsules()
        for values in (capsules.copy, capsules.start, capsules.end, capsules.radius, capsules.pair_copy, capsules.pairs):
            digest.update(np.ascontiguousarray(values).tobytes())
    return digest.hexdigest()


def digests(cases=None, seeds=(0, 1)) -> list[dict]:
    """One row per scene and seed: the digest of the robust law's outputs under the stopping certificate, its corridors
    included (and of the view law's, on small scenes). Pinned to ``certificate="stopping"`` since the default became
    the timed one (2026-12-24, commit 8aa497a), so that these 780 digests keep guarding that certificate bit for bit; the default
    law's whole episodes are :func:`episode_digests` and tests/golden.py's ``episodes``."""
    rows = []
    for index, (n, spacing, speed, batch, mixed, rest, dt, options) in enumerate(CASES if cases is None else cases):
        for seed in seeds:
            positions, velocities, nominal, a_max = _scene(n, 1000 * index + seed, spacing=spacing, speed=speed,
                                                           batch=batch, mixed=mixed, rest=rest)
            result = robust_law(positions, velocities, nominal, d_min=2.0, a_max=a_max, dt=dt, certificate="stopping",
                                **options)
            row = {"case": index, "seed": seed, "law": _digest(result), "active": int(np.count_nonzero(result.active))}
            if n <= 50 and batch is not None:
                # The per-receiver form: every vehicle's view of the others, aged and noisy.
                rng = np.random.default_rng(seed)
                views = lambda values: np.broadcast_to(values[:, None], (batch, n, n, 2)) + rng.normal(  # noqa: E731
                    0, 0.05, (batch, n, n, 2))
                ages = rng.uniform(0, 0.2, (batch, n, n))
                view = robust_view_law(views(positions), views(velocities), ages, nominal, d_min=2.0, a_max=a_max,
                                       dt=dt, position_noise=0.2, velocity_noise=0.2, certificate="stopping",
                                       **options)
                row["view"] = _digest(view, regions=False)
            rows.append(row)
    return rows


def episode_digests(sizes=(8, 64, 200), steps=150) -> list[dict]:
    """Digests of whole shielded episodes of `random` (GoalSeeker, 3 copies): the states the law really meets,
    each step depending on every earlier output."""
    from agents import GoalSeeker
    from ca_env import EnvConfig
    from ca_env.core import SwarmCore
    from ca_env.episode import shielded_step
    from shield import Shield

    rows = []
    for n in sizes:
        config = EnvConfig(scenario="random", n_agents=n, max_steps=steps)
        core = SwarmCore(config, batch_size=3)
        core.reset(seeds=[0, 1, 2])
        policy, shield = GoalSeeker.for_config(config), Shield.for_config("robust", config)
        digest, active = hashlib.sha256(), 0
        for _ in range(steps):
            transition = shielded_step(core, policy.act_array(core.observe()), shield)
            active += int(transition.active.sum())
            for values in (core.positions, core.velocities, transition.applied, transition.threats):
                digest.update(np.ascontiguousarray(values).tobytes())
        rows.append({"n": n, "digest": digest.hexdigest(), "active": active})
    return rows


def test_robust_law_outputs_equal_the_golden_digests():
    """Every scene of CASES and the whole shielded episodes, bit for bit as committed in tests/golden/episodes.json."""
    from tests import golden

    here = digests()
    assert len(here) == 2 * len(CASES)
    assert sum(row["active"] for row in here) > 1000  # the scenes make the law override
    assert golden.mismatch("robust_scenes", here) is None, golden.mismatch("robust_scenes", here)
    episodes = episode_digests()
    assert all(row["active"] > 0 for row in episodes)
    assert golden.mismatch("robust_episodes", episodes) is None, golden.mismatch("robust_episodes", episodes)


def test_candidate_pairs_equal_brute_force_across_rows_ties_and_duplicates():
    rng = np.random.default_rng(5)
    for trial in range(60):
        n, rows = int(rng.integers(2, 120)), int(rng.integers(1, 4))
        side = rng.uniform(2, 60)
        position = rng.uniform(-side, side, n * rows) + 1j * rng.uniform(-side, side, n * rows)
        if trial % 3 == 0:
            position = np.round(position)  # integer lattice: many pairs exactly at the limit below
        if trial % 4 == 0:
            position[: n // 3] = position[0]  # coincident vehicles
        reach = np.full(n * rows, 0.5) if trial % 3 == 0 else rng.uniform(0, 5, n * rows)
        batch = np.arange(n * rows) // n if rows > 1 else None
        k, l = candidate_pairs(position, reach, batch, 2.0)
        found = {tuple(sorted(pair)) for pair in zip(k.tolist(), l.tolist())}
        row = np.arange(n * rows) // n
        close = (np.abs(position[:, None] - position[None]) < 2.0 + reach[:, None] + reach[None]) & (
            row[:, None] == row[None])
        expected = {(i, j) for i, j in zip(*np.nonzero(np.triu(close, 1)))}
        assert found == expected and len(k) == len(found)
