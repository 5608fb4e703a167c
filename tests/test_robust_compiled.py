"""The robust law's compiled engine (shield/robust_compiled.py) against its numpy form.

The two must decide alike: the same threats, the same vehicles engaged, and the same input,
except where two candidates cost the same up to rounding (the law's candidate fan is
symmetric about its aim, and rounding picks one of a mirrored pair: the module docstrings).
Such a difference is accepted only when the two inputs are equally far from the vehicle's
aim, so any other difference in what is certified or chosen fails. The safety tests of
tests/test_robust.py (zero violations over many seeds, recovery, the all-pairs statement of
the certificate, symmetry properties) and the starmac safety test of tests/test_conditions.py
run under both engines.
"""

import numpy as np
import pytest

from agents import GoalSeeker
from ca_env import EnvConfig
from ca_env.core import SwarmCore
from shield import filter_accelerations
from shield.robust import robust_law
from train.rollout import rollout


def _aims(own, a_max, turn):
    """``(V, 2, 2)``: the two inputs a vehicle may aim at, the right-of-way aim and its own input (when recovering)."""
    length = np.linalg.norm(own, axis=-1, keepdims=True)
    heading = own / np.where(length > 0, length, 1.0)
    c, s = np.cos(-turn), np.sin(-turn)
    aim = a_max[:, None] * np.stack([heading[:, 0] * c - heading[:, 1] * s, heading[:, 0] * s + heading[:, 1] * c], -1)
    return np.stack([aim, own], axis=1)


def _assert_same_decisions(numpy_result, compiled_result, a_max, turn, own=None):
    """Equal threats and engaged vehicles; equal inputs except equal-cost ties (costs from each vehicle's aim, or from
    its ``own`` input ``(..., N, 2)`` when it recovers; default: the nominal). Returns the number of ties."""
    np.testing.assert_array_equal(compiled_result.threats, numpy_result.threats)
    np.testing.assert_array_equal(compiled_result.engaged, numpy_result.engaged)
    np.testing.assert_array_equal(compiled_result.active, np.any(compiled_result.accelerations != compiled_result.nominal, -1))
    np.testing.assert_array_equal(compiled_result.nominal, numpy_result.nominal)
    differ = np.any(np.abs(compiled_result.accelerations - numpy_result.accelerations) > 1e-9, axis=-1)
    if differ.any():
        own = numpy_result.nominal if own is None else own
        aims = _aims(own[differ], np.broadcast_to(a_max, differ.shape)[differ], turn)
        cost = lambda result: np.linalg.norm(result.accelerations[differ][:, None] - aims, axis=-1)  # noqa: E731
        tie = np.any(np.abs(cost(numpy_result) - cost(compiled_result)) <= 1e-9, axis=1)
        assert tie.all(), (numpy_result.accelerations[differ][~tie], compiled_result.accelerations[differ][~tie])
    return int(differ.sum())


def test_fuzzed_states_get_the_same_decisions():
    # Random states from sparse to packed inside d_min (so pairs outside the invariant
    # recover), at rest or moving, with and without nominal inputs, mixed a_max, speed limits,
    # batch rows, and every option the compiled engine covers.
    rng = np.random.default_rng(0)
    engaged = vehicles = ties = 0
    for trial in range(1000):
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
        compiled = robust_law(positions, velocities, nominal, **options, engine="compiled")
        ties += _assert_same_decisions(reference, compiled, a_max, options["turn"])
        engaged += int(reference.engaged.sum())
        vehicles += reference.engaged.size
    assert engaged > 0.4 * vehicles  # the states keep the certificate busy
    assert ties < 0.01 * engaged


def test_episodes_get_the_same_decisions_step_by_step():
    # Along episodes of the validation scenes (the reference's own trajectory), every step.
    for scenario, n in (("random", 100), ("antipodal", 32), ("rings", 48)):
        config = EnvConfig(scenario=scenario, n_agents=n, max_steps=200)
        core = SwarmCore(config, batch_size=2)
        core.reset(seeds=[0, 1])
        policy = GoalSeeker.for_config(config)
        engaged = 0
        for _ in range(config.max_steps):
            nominal = core.commanded_accelerations(policy.act_array(core.observe()))
            options = dict(d_min=config.d_min, a_max=core.a_max, dt=config.dt)
            reference = filter_accelerations(core.positions, core.velocities, nominal, **options)
            compiled = filter_accelerations(core.positions, core.velocities, nominal, **options, engine="compiled")
            _assert_same_decisions(reference, compiled, core.a_max, np.pi / 2)
            engaged += int(reference.engaged.sum())
            core.step(reference.accelerations)
        assert engaged > 100, scenario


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
        np.testing.assert_allclose(batch.accelerations[b], row.accelerations, atol=1e-9)


def test_regions_are_the_threat_corridors():
    rng = np.random.default_rng(2)
    positions, velocities = rng.uniform(0, 20, size=(20, 2)), rng.normal(0, 2, size=(20, 2))
    options = dict(d_min=2.0, a_max=1.7, dt=0.05)
    reference = robust_law(positions, velocities, np.zeros((20, 2)), **options).regions.select(0)
    compiled = robust_law(positions, velocities, np.zeros((20, 2)), **options, engine="compiled").regions.select(0)
    assert len(reference[0]) == len(compiled[0]) > 0
    for outline_reference, outline_compiled in zip(reference[0], compiled[0]):
        np.testing.assert_allclose(outline_compiled, outline_reference, atol=1e-12)
    assert sorted(map(tuple, compiled[1].tolist())) == sorted(map(tuple, reference[1].tolist()))


def test_compiled_episodes_are_deterministic_and_safe():
    config = EnvConfig(scenario="random", n_agents=64, max_steps=300)
    runs = [rollout(config, GoalSeeker.for_config(config), seeds=[0, 1, 2], law="robust",
                    shield_options={"engine": "compiled"}).metrics for _ in range(2)]
    assert runs[0] == runs[1]
    assert runs[0]["violations"] == 0 and runs[0]["min_separation"] >= 2.0
    assert runs[0]["intervention_rate"] > 0


@pytest.mark.parametrize("option, value", [("separate", True), ("non_cooperative", np.array([True, False, False]))])
def test_options_the_compiled_engine_does_not_cover_are_refused(option, value):
    state = (np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]]), np.zeros((3, 2)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match=f"engine='compiled' does not cover {option}"):
        filter_accelerations(*state, d_min=2.0, a_max=1.7, dt=0.05, engine="compiled", **{option: value})
    filter_accelerations(*state, d_min=2.0, a_max=1.7, dt=0.05, **{option: value})  # the numpy engine covers it


@pytest.mark.parametrize("compensate", [True, False])
def test_received_views_get_the_same_decisions(compensate):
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
        _assert_same_decisions(reference, compiled, core.a_max, np.pi / 2)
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
    """numba's disk cache rebuilds a kernel only when its own source file changes (shield/robust_compiled.py's
    docstring): a compiled loop calling a kernel of another file would keep the old one after an edit."""
    import numba

    import shield.robust as robust
    import shield.robust_compiled as compiled
    import shield.segments as segments

    kernels = {f"{module.__name__}.{name}": value.py_func.__code__.co_filename
               for module in (compiled, segments, robust) for name, value in vars(module).items()
               if isinstance(value, numba.core.dispatcher.Dispatcher)}
    assert {"shield.robust_compiled._law", "shield.robust_compiled.scalar_segment_distance",
            "shield.robust_compiled.sweep_pairs_kernel"} <= set(kernels)
    assert set(kernels.values()) == {compiled.__file__}, kernels


_CACHE_PROBE = """
import json
import numpy as np
from shield.robust import robust_law
rng = np.random.default_rng(0)
p, v, a = rng.uniform(0, 20, (30, 2)), rng.uniform(-2, 2, (30, 2)), rng.uniform(-1, 1, (30, 2))
print(json.dumps([int(robust_law(p, v, a, d_min=2.0, a_max=np.full(30, 1.7), dt=0.05, engine=engine).threats.sum())
       for engine in ("numpy", "compiled")]))
"""


@pytest.mark.slow
def test_an_edited_kernel_is_recompiled_not_loaded_stale(tmp_path):
    """Edit the segment distance in a copy of the package after its kernels were cached: both engines run the edit."""
    import json
    import pathlib
    import shutil
    import subprocess
    import sys

    root = pathlib.Path(__file__).resolve().parents[1]
    for package in ("ca_env", "shield"):
        shutil.copytree(root / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__"))
    (tmp_path / "probe.py").write_text(_CACHE_PROBE)

    def threats():
        done = subprocess.run([sys.executable, "probe.py"], cwd=tmp_path, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
        return json.loads(done.stdout.strip().splitlines()[-1])

    before = threats()  # compiles and caches every kernel in the copy's __pycache__
    assert before[0] == before[1] > 0
    assert threats() == before  # loaded from the cache
    kernel = tmp_path / "shield" / "robust_compiled.py"
    source = kernel.read_text()
    last = "    return np.sqrt(min(best, (bx - t * wx) ** 2 + (by - t * wy) ** 2))\n"
    assert source.count(last) == 1
    kernel.write_text(source.replace(last, last.rstrip("\n") + " + 100.0\n"))  # every segment 100 m farther
    after = threats()
    assert after[0] == after[1] < before[0]
