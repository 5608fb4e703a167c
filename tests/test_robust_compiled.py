"""The robust law's compiled engine (shield/robust/compiled.py) against its numpy form.

The two compute every formula with the same scalar primitives (shield/robust/compiled.py, "One source") and break
ties between equally good candidates by the same rule, so they must give bit-identical outputs: the same inputs,
threats, engaged and active vehicles, on fuzzed states and over whole episodes (each engine flying its own
trajectory), np.array_equal, not "to rounding". The safety tests of tests/test_robust.py (zero violations over many
seeds, recovery, the all-pairs statement of the certificate, symmetry properties) and the starmac safety test of
tests/test_conditions.py run under both engines.
"""

import json
import os
import subprocess
import sys

import numba
import numpy as np
import pytest

from agents import GoalSeeker, make_policy
from ca_env import EnvConfig
from ca_env.core import SwarmCore
from shield import Shield, filter_accelerations
from shield.robust import robust_law
from train.rollout import rollout
from train.validate import settings, table_plan


def _assert_identical(numpy_result, compiled_result):
    """Every output of the two engines bit for bit."""
    for field in ("accelerations", "nominal", "active", "engaged", "threats"):
        a, b = getattr(numpy_result, field), getattr(compiled_result, field)
        assert a.shape == b.shape and np.array_equal(a, b), (field, np.argwhere(a != b)[:5])


def _episode_outputs_identical(config, nominal="goal", seed=0, steps=None, batch=1, **options):
    """Step one episode per engine, each on its own trajectory, and require identical shield outputs at every step.
    Returns the number of vehicle-steps the rule engaged."""
    cores, shields, policies = [], [], []
    for engine in ("numpy", "compiled"):
        core = SwarmCore(config, batch_size=batch)
        core.reset(seeds=[seed + b for b in range(batch)])
        cores.append(core)
        shields.append(Shield.for_config("robust", config, engine=engine, **options))
        policies.append(make_policy(nominal, config, seed=seed))
    engaged = 0
    for _ in range(config.max_steps if steps is None else steps):
        results = []
        for core, shield, policy in zip(cores, shields, policies):
            commanded = core.commanded_accelerations(policy.act_array(core.observe()))
            results.append(shield(core.positions, core.velocities, commanded, core.a_max))
        _assert_identical(*results)
        engaged += int(results[0].engaged.sum())
        for core, result in zip(cores, results):
            core.step(result.accelerations)
        np.testing.assert_array_equal(cores[0].positions, cores[1].positions)
    return engaged


def test_fuzzed_states_get_identical_outputs():
    # Random states from sparse to packed inside d_min (so pairs outside the invariant
    # recover), at rest or moving, with and without nominal inputs, mixed a_max, speed limits,
    # batch rows, and every option the compiled engine covers.
    rng = np.random.default_rng(0)
    engaged = vehicles = 0
    for trial in range(600):
        n, rows = int(rng.integers(2, 40)), int(rng.integers(1, 4))
        box = rng.uniform(2.0, 30.0)
        positions = rng.uniform(0.0, box, size=(rows, n, 2))
        velocities = rng.normal(0.0, rng.uniform(0.0, 4.0), size=(rows, n, 2)) * (trial % 5 != 0)
        nominal = rng.normal(0.0, 2.0, size=(rows, n, 2))
        nominal[:, : n // 2] *= trial % 7 != 0
        a_max = rng.uniform(0.5, 3.0, size=(rows, n))
        options = dict(d_min=2.0, a_max=a_max, dt=float(rng.choice([0.02, 0.05, 0.1])), turn=float(rng.uniform(0, np.pi)),
                       keep_moving=bool(rng.integers(2)), creep_speed=float(rng.choice([0.0, 0.3])),
                       recover_speed=float(rng.uniform(0.1, 1.0)))
        if trial % 3 == 0:
            options["v_max"] = float(rng.uniform(1.0, 5.0)) if trial % 2 else rng.uniform(1.0, 5.0, size=(rows, n))
        reference = robust_law(positions, velocities, nominal, **options)
        _assert_identical(reference, robust_law(positions, velocities, nominal, **options, engine="compiled"))
        engaged += int(reference.engaged.sum())
        vehicles += reference.engaged.size
    assert engaged > 0.4 * vehicles  # the states keep the certificate busy


def _fuzzed_state(rng, trial):
    """A random planar state ``(positions, velocities, nominal, a_max)``: rows of 2 to 12 vehicles, some pairs inside
    d_min = 1 m (they recover), some at rest, some nominal inputs exactly 0 or -0 (signed zeros must survive)."""
    rows, n = int(rng.integers(1, 3)), int(rng.integers(2, 12))
    positions = rng.normal(0.0, 3.0, (rows, n, 2))
    if trial % 4 == 0:
        positions[:, 1] = positions[:, 0] + rng.normal(0.0, 0.5, (rows, 2))
    velocities = rng.normal(0.0, 2.0, (rows, n, 2)) * (rng.random((rows, n, 1)) > 0.3)
    nominal = rng.normal(0.0, 3.0, (rows, n, 2))
    nominal[rng.random((rows, n, 2)) < 0.2] = 0.0
    nominal[rng.random((rows, n, 2)) < 0.1] = -0.0
    return positions, velocities, nominal, (rng.uniform(0.5, 3.0, (rows, n)) if trial % 2 else 2.0)


@pytest.mark.parametrize("certificate", ["stopping", "timed"])
def test_the_one_call_planar_path_gives_the_general_paths_bits(certificate):
    # Either certificate on the compiled engine, planar exact states without v_max, runs as one compiled call
    # (shield.robust.compiled.planar_law, planar_timed_law); an all-False non_cooperative mask marks no vehicle (the
    # outputs are those without it) but sends the same call down the general path (checks, projection and loop in
    # numpy and Python). The two must agree byte for byte (signed zeros included: np.array_equal would not see them)
    # and draw the same regions.
    rng = np.random.default_rng(5)
    engaged = 0
    for trial in range(120):
        positions, velocities, nominal, a_max = _fuzzed_state(rng, trial)
        options = [{}, {"separate": True}, {"separate_moving": True}, {"keep_moving": False, "creep_speed": 0.0}][trial % 4]
        kw = dict(d_min=1.0, a_max=a_max, dt=0.1, engine="compiled", certificate=certificate, **options)
        one_call = robust_law(positions, velocities, nominal, **kw)
        general = robust_law(positions, velocities, nominal, non_cooperative=np.zeros(positions.shape[:-1], bool), **kw)
        for field in ("accelerations", "nominal", "active", "engaged", "threats"):
            a, b = getattr(one_call, field), getattr(general, field)
            assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), (trial, field)
        assert type(one_call.regions) is type(general.regions)
        if hasattr(general.regions, "capsules"):
            drawn, expected = one_call.regions.capsules(), general.regions.capsules()
            for field in ("copy", "start", "end", "radius", "pair_copy", "pairs"):
                assert np.array_equal(getattr(drawn, field), getattr(expected, field)), (trial, field)
        engaged += int(general.engaged.sum())
    assert engaged > 50  # the states keep the certificate busy


@pytest.mark.parametrize("certificate", ["stopping", "timed"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, 2e5])
def test_the_one_call_planar_path_refuses_bad_positions(bad, certificate):
    # Its positions' check is the general path's (shield.robust.options.check_positions): the same ValueError naming
    # the positions, and no output.
    positions = np.random.default_rng(0).normal(0.0, 4.0, (5, 2))
    positions[3, 1] = bad
    messages = []
    for extra in ({}, {"non_cooperative": np.zeros(5, bool)}):
        with pytest.raises(ValueError, match="positions") as error:
            robust_law(positions, np.zeros((5, 2)), np.zeros((5, 2)), d_min=1.0, a_max=1.0, dt=0.1, engine="compiled",
                       certificate=certificate, **extra)
        messages.append(str(error.value))
    assert messages[0] == messages[1]


@pytest.mark.parametrize("certificate", ["stopping", "timed"])
@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_a_vertical_speed_limit_is_refused_in_the_plane_by_every_path(engine, certificate):
    # v_max_z bounds a vertical speed (dim 3): the one-call planar paths take the general path's checks with it, so
    # that both engines and both certificates refuse it in the plane (until 2026-12-24 the stopping certificate's
    # one-call path accepted it silently).
    positions = np.array([[0.0, 0.0], [3.0, 0.0]])
    with pytest.raises(ValueError, match="v_max_z bounds the vertical speed and needs dim = 3, got dim = 2"):
        robust_law(positions, np.zeros((2, 2)), np.zeros((2, 2)), d_min=1.0, a_max=1.0, dt=0.1, engine=engine,
                   certificate=certificate, v_max_z=1.0)


def test_the_timed_certificates_compiled_rule_gives_the_numpy_bits():
    # certificate="timed" on the compiled engine runs its whole rule as one compiled pass
    # (shield.robust.compiled.timed_rule: timed_front, then the heading, the candidate table and the choice) on planar
    # exact states: byte for byte the numpy engine's outputs, with pairs that recover (the rescue column), the creep
    # rule on and off, keep_moving off, a speed limit (the candidates are flown under it), separate and separate_moving
    # (their tables) and a non-cooperative vehicle.
    rng = np.random.default_rng(6)
    engaged = 0
    for trial in range(140):
        positions, velocities, nominal, a_max = _fuzzed_state(rng, trial)
        free = np.zeros(positions.shape[:-1], bool)
        free[..., 0] = True
        options = [{}, {"keep_moving": False, "creep_speed": 0.0}, {"v_max": 3.0}, {"creep_speed": 2.0},
                   {"separate": True}, {"separate_moving": True, "turn": 0.0}, {"non_cooperative": free}][trial % 7]
        kw = dict(d_min=1.0, a_max=a_max, dt=0.1, certificate="timed", **options)
        compiled_result = robust_law(positions, velocities, nominal, engine="compiled", **kw)
        numpy_result = robust_law(positions, velocities, nominal, engine="numpy", **kw)
        for field in ("accelerations", "nominal", "active", "engaged", "threats"):
            a, b = getattr(compiled_result, field), getattr(numpy_result, field)
            assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), (trial, field)
        engaged += int(numpy_result.engaged.sum())
    assert engaged > 50  # the states keep the choice busy


@pytest.mark.parametrize("certificate", ["stopping", "timed"])
def test_mirrored_ties_are_broken_by_the_vehicles_parity(certificate):
    # A vehicle at 0.5 m/s straight at a vehicle at rest 2.1 m ahead, aiming at its own nominal (turn 0): the
    # certified candidates mirrored about its aim cost the same. As vehicle 0 (even) it takes the lower column (the
    # left one, +y), relabelled as vehicle 1 (odd) the higher (the right one), in both engines alike, under either
    # certificate (the timed one's since 2026-12-24: shield.robust.primitives.tie_break).
    positions = np.array([[0.0, 0.0], [2.1, 0.0]])
    velocities = np.array([[0.5, 0.0], [0.0, 0.0]])
    nominal = np.array([[1.7, 0.0], [0.0, 0.0]])
    chosen = []
    for order in ([0, 1], [1, 0]):
        results = [robust_law(positions[order], velocities[order], nominal[order], d_min=2.0, a_max=1.7, dt=0.05,
                              turn=0.0, engine=engine, certificate=certificate) for engine in ("numpy", "compiled")]
        _assert_identical(*results)
        chosen.append(results[0].accelerations[order.index(0)])
    left, right = chosen
    assert left[1] > 0.1 and left[0] < 0  # turned away and to the left
    np.testing.assert_allclose(right, left * [1.0, -1.0], atol=1e-12)  # its mirror image (to rounding), to the right


@pytest.mark.parametrize("scenario, n, steps", [("random", 200, 300), ("antipodal", 64, 300)])
def test_whole_episodes_are_identical(scenario, n, steps):
    # Random N = 200 and antipodal N = 64, GoalSeeker, 300 steps (15 s): where the engines parted by up to
    # 3.4 m/s^2 before they shared their primitives.
    config = EnvConfig(scenario=scenario, n_agents=n, max_steps=steps)
    assert _episode_outputs_identical(config) > 100


_VALIDATION_CELLS = [cell for cell in table_plan({**settings(False, 0, 1), "laws": ["robust"]}) if cell["status"] == "todo"]


@pytest.mark.parametrize("cell", _VALIDATION_CELLS, ids=[cell["key"] for cell in _VALIDATION_CELLS])
def test_every_validation_row_is_identical(cell):
    # Every row of the validation table (train/validate.py's plan: each row, dt and nominal), the first 60 steps
    # of its episode: its full 120-240 s would take the suite minutes per row (the full rows were compared once,
    # docs/robust-selection.md, 2026-12-23).
    config = EnvConfig(scenario=cell["scenario"], n_agents=cell["n_agents"], dt=cell["dt"], max_steps=cell["max_steps"],
                       start_check="off")
    _episode_outputs_identical(config, nominal=cell["nominal"], steps=60)


@pytest.mark.parametrize("scenario, n, steps", [("random", 200, 300), ("antipodal", 64, 300)])
def test_whole_episodes_are_identical_under_the_timed_certificate(scenario, n, steps):
    # The timed certificate's test of an input is one scalar primitive in both engines (shield/robust/timed.py,
    # "One source"): before, its numpy form was vectorized over the braking steps and agreed only to rounding.
    config = EnvConfig(scenario=scenario, n_agents=n, max_steps=steps)
    assert _episode_outputs_identical(config, certificate="timed") > 100


#: A few cells of the validation table under the timed certificate: rings, a small dt with pursuers, a converging
#: ring at the largest dt, dense random traffic with pursuers.
_TIMED_CELLS = [cell for cell in _VALIDATION_CELLS if (cell["scenario"], cell["n_agents"], cell["dt"], cell["nominal"]) in {
    ("rings", 48, 0.05, "goal"), ("antipodal", 32, 0.01, "pursuer"), ("converging_ring", 64, 0.1, "goal"),
    ("random", 200, 0.05, "pursuer")}]


@pytest.mark.parametrize("cell", _TIMED_CELLS, ids=[cell["key"] for cell in _TIMED_CELLS])
def test_validation_rows_are_identical_under_the_timed_certificate(cell):
    assert len(_TIMED_CELLS) == 4  # the plan still has these rows
    config = EnvConfig(scenario=cell["scenario"], n_agents=cell["n_agents"], dt=cell["dt"], max_steps=cell["max_steps"],
                       start_check="off")
    _episode_outputs_identical(config, nominal=cell["nominal"], steps=60, certificate="timed")


def test_episodes_of_two_rows_at_once_are_identical():
    # Batch rows (two seeds in one call), where the pairs of both rows come from one sweep.
    config = EnvConfig(scenario="rings", n_agents=48, max_steps=150)
    assert _episode_outputs_identical(config, batch=2) > 100


# The timed certificate's case is short (plain Python runs its kernels through numpy.vectorize, slowly): on random
# N = 16 its rule first engages at step 21, so 30 steps give it a few engaged steps.
@pytest.mark.parametrize(("certificate", "steps"), [("stopping", 60), ("timed", 30)], ids=["stopping", "timed"])
def test_the_plain_python_reference_runs_the_same_source(certificate, steps, engine_runs):
    # NUMBA_DISABLE_JIT=1 runs both engines as plain Python (the primitives through numpy.vectorize, the compiled
    # loop as written): a readable reference. The engines stay identical there, and identical to the compiled code.
    config = {"scenario": "random", "n_agents": 16, "max_steps": steps}
    reference = engine_runs(config, True, {"certificate": certificate}, timeout=900)
    assert reference["identical"] and reference["engaged"] > 0
    assert len(reference["applied"]) == steps
    assert reference["applied"] == engine_runs(config, False, {"certificate": certificate}, timeout=900)["applied"]


def test_batch_rows_are_independent():
    # One call over B rows decides each row as a call on that row alone would.
    rng = np.random.default_rng(1)
    positions, velocities = rng.uniform(0, 25, size=(4, 30, 2)), rng.normal(0, 2, size=(4, 30, 2))
    nominal = rng.normal(0, 2, size=(4, 30, 2))
    batch = robust_law(positions, velocities, nominal, d_min=2.0, a_max=1.7, dt=0.05, engine="compiled")
    for b in range(4):
        row = robust_law(positions[b], velocities[b], nominal[b], d_min=2.0, a_max=1.7, dt=0.05, engine="compiled")
        np.testing.assert_array_equal(batch.threats[b], row.threats)
        np.testing.assert_array_equal(batch.engaged[b], row.engaged)
        np.testing.assert_array_equal(batch.accelerations[b], row.accelerations)


def test_regions_are_the_threat_corridors():
    rng = np.random.default_rng(2)
    positions, velocities = rng.uniform(0, 20, size=(20, 2)), rng.normal(0, 2, size=(20, 2))
    options = dict(d_min=2.0, a_max=1.7, dt=0.05, certificate="stopping")  # its corridors (the timed one has none)
    reference = robust_law(positions, velocities, np.zeros((20, 2)), **options).regions.select(0)
    compiled = robust_law(positions, velocities, np.zeros((20, 2)), **options, engine="compiled").regions.select(0)
    assert len(reference[0]) == len(compiled[0]) > 0
    for outline_reference, outline_compiled in zip(reference[0], compiled[0]):
        np.testing.assert_array_equal(outline_compiled, outline_reference)
    assert sorted(map(tuple, compiled[1].tolist())) == sorted(map(tuple, reference[1].tolist()))


def test_compiled_episodes_are_deterministic_and_safe():
    config = EnvConfig(scenario="random", n_agents=64, max_steps=300)
    runs = [rollout(config, GoalSeeker.for_config(config), seeds=[0, 1, 2], law="robust",
                    shield_options={"engine": "compiled"}).metrics for _ in range(2)]
    assert runs[0] == runs[1]
    assert runs[0]["violations"] == 0 and runs[0]["min_separation"] >= 2.0
    assert runs[0]["intervention_rate"] > 0


@pytest.mark.parametrize("compensate", [True, False])
def test_received_views_get_identical_outputs(compensate):
    # Under the starmac conditions (10 Hz broadcasts, 50 ms latency, 10% loss, noise) each
    # vehicle decides on its received view, with its neighbours blurred by what the message
    # allows (compensate) or taken as exact: robust_view_law's receiver rows, both engines.
    from ca_env.comms import CONDITION_PRESETS
    from shield import Shield

    config = EnvConfig(scenario="random", n_agents=16, max_steps=150, **CONDITION_PRESETS["starmac"])
    core = SwarmCore(config, batch_size=2)
    core.reset(seeds=[3, 4])
    policy = GoalSeeker.for_config(config)
    shields = [Shield.for_config("robust", config, compensate=compensate, engine=engine) for engine in ("numpy", "compiled")]
    engaged = 0
    for _ in range(config.max_steps):
        nominal = core.commanded_accelerations(policy.act_array(core.observe()))
        view = core.received_view()
        reference, compiled = (shield.filter_view(view, nominal, core.a_max) for shield in shields)
        _assert_identical(reference, compiled)
        engaged += int(reference.engaged.sum())
        core.step(reference.accelerations)
    assert engaged > 50
    metrics = rollout(config, policy, seeds=[0, 1], law="robust", shield_options={"engine": "compiled"}).metrics
    assert metrics["violations"] == 0 and metrics["intervention_rate"] > 0


def test_an_unknown_engine_is_refused():
    state = (np.zeros((2, 2)) + [[0.0], [5.0]], np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="engine"):
        filter_accelerations(*state, d_min=2.0, a_max=1.7, dt=0.05, engine="fast")


def test_every_numba_kernel_of_the_shield_is_in_one_file():
    """numba's disk cache rebuilds a kernel only when its own source file changes (shield/robust/compiled.py's
    docstring): a compiled loop calling a kernel of another file would keep the old one after an edit."""
    import numba

    import importlib
    import pkgutil

    import shield.robust as robust
    import shield.robust.compiled as compiled

    modules = [robust] + [importlib.import_module(f"shield.robust.{info.name}") for info in pkgutil.iter_modules(robust.__path__)]
    assert len(modules) > 8
    kernels = {f"{module.__name__}.{name}": value.py_func.__code__.co_filename
               for module in modules for name, value in vars(module).items()
               if isinstance(value, numba.core.dispatcher.Dispatcher)}
    assert {"shield.robust.compiled._law", "shield.robust.compiled.scalar_segment_distance",
            "shield.robust.compiled.sweep_pairs_kernel"} <= set(kernels)
    assert set(kernels.values()) == {compiled.__file__}, kernels


#: A module of one cached kernel and one cached loop calling it, both built as the shield's kernels are
#: (shield.robust.compiled.cached_jit), in one file as the shield's are.
_CACHED_KERNELS = """
import importlib.util
import os

# The helper from shield/robust/compiled.py by its path: importing it through the package would load every
# primitive's ufunc first (seconds a run).
spec = importlib.util.spec_from_file_location("shield_kernels", os.environ["SHIELD_KERNELS"])
shield_kernels = importlib.util.module_from_spec(spec)
spec.loader.exec_module(shield_kernels)
cached_jit = shield_kernels.cached_jit


def offset_kernel(x):
    return x + 1.0


offset = cached_jit(offset_kernel)


def total_kernel(values):
    total = 0.0
    for value in values:
        total += offset(value)
    return total


total = cached_jit(total_kernel)
"""
_CACHE_PROBE = """
import json
import numpy as np
import kernels
value = kernels.total(np.arange(3.0))
stats = kernels.total.stats
print(json.dumps({"value": value, "hits": sum(stats.cache_hits.values()), "misses": sum(stats.cache_misses.values())}))
"""


def test_an_edited_kernel_is_recompiled_not_loaded_stale(tmp_path):
    """A module of cached kernels built with the shield's helper: its second run loads the loop from numba's disk
    cache, and after an edit of the kernel's source the loop is compiled again and runs the edit."""
    import shield.robust.compiled as compiled

    (tmp_path / "kernels.py").write_text(_CACHED_KERNELS)
    (tmp_path / "probe.py").write_text(_CACHE_PROBE)

    def run() -> dict:
        env = {**os.environ, "PYTHONPATH": str(tmp_path), "SHIELD_KERNELS": compiled.__file__, "NUMBA_DISABLE_JIT": "0"}
        done = subprocess.run([sys.executable, "probe.py"], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                              env=env)
        assert done.returncode == 0, done.stderr[-2000:]
        return json.loads(done.stdout.strip().splitlines()[-1])

    assert run() == {"value": 6.0, "hits": 0, "misses": 1}  # compiled, and cached
    assert run() == {"value": 6.0, "hits": 1, "misses": 0}  # loaded from the cache
    kernel = tmp_path / "kernels.py"
    kernel.write_text(kernel.read_text().replace("return x + 1.0", "return x + 100.0"))
    assert run() == {"value": 303.0, "hits": 0, "misses": 1}  # the edit, compiled again
    # The shield's own kernels have the same disk cache (where numba can write, as here): built with the helper.
    kernels = [value for value in vars(compiled).values() if isinstance(value, numba.core.dispatcher.Dispatcher)]
    assert len(kernels) > 10 and all(kernel.stats.cache_path is not None for kernel in kernels)
