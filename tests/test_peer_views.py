"""The peers ``orca`` and ``cbf`` on received views: their view laws (``LawSpec.view_law``) solve only each
receiver's own row, and give what the receiver's row of its view solved as a swarm of N gives, to the bit."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from ca_env.comms import CONDITION_PRESETS
from ca_env.config import EnvConfig
from ca_env.core import SwarmCore
from shield import Shield, filter_accelerations
from shield.registry import law_spec

HAVE_PYRVO = importlib.util.find_spec("pyrvo") is not None
ORCA = pytest.param("orca", marks=pytest.mark.skipif(not HAVE_PYRVO, reason="pyrvo (extra peers) missing"))


def _views(scenario: str, n: int, preset: str, steps: int, copies: int = 2, dim: int = 2):
    """A core after ``steps`` steps of goal seeking (unshielded, so that vehicles crowd) under the preset's link,
    with its received view ``(copies, N, N, D)`` and goal-seeking nominal accelerations ``(copies, N, D)``."""
    config = EnvConfig(scenario=scenario, n_agents=n, dim=dim, **CONDITION_PRESETS[preset])
    core = SwarmCore(config, copies)
    core.reset(seeds=list(range(copies)))
    for _ in range(steps):
        toward = core.goals - core.positions
        core.step(toward / np.maximum(np.linalg.norm(toward, axis=-1, keepdims=True), 1.0))
    toward = core.goals - core.positions
    nominal = core.a_max[..., None] * toward / np.maximum(np.linalg.norm(toward, axis=-1, keepdims=True), 1.0)
    return config, core, core.received_view(), nominal


def _swarm_rows(view, nominal, a_max, law, config, **options):
    """The reference: every receiver's view as a swarm of N (the path of a law without a view law), its own row
    kept; ``(accelerations, active, threats, counters)`` over ``(B, N)``."""
    b, n, d = nominal.shape
    rows = filter_accelerations(view.positions.reshape(b * n, n, d), view.velocities.reshape(b * n, n, d),
                                np.broadcast_to(nominal[:, None], (b, n, n, d)).reshape(b * n, n, d),
                                d_min=config.d_min, a_max=np.broadcast_to(a_max[:, None], (b, n, n)).reshape(b * n, n),
                                dt=config.dt, law=law, **options)
    own = np.arange(b * n) * n + np.tile(np.arange(n), b)
    pick = lambda x: np.asarray(x).reshape((b * n * n,) + np.shape(x)[2:])[own].reshape((b, n) + np.shape(x)[2:])  # noqa: E731
    return (pick(rows.accelerations), pick(rows.active), pick(rows.threats),
            {name: pick(values) for name, values in rows.counters.items()})


def _assert_same(result, reference):
    accelerations, active, threats, counters = reference
    np.testing.assert_array_equal(result.accelerations, accelerations)
    np.testing.assert_array_equal(result.active, active)
    np.testing.assert_array_equal(result.threats, threats)
    assert sorted(result.counters) == sorted(counters)
    for name in counters:
        np.testing.assert_array_equal(result.counters[name], counters[name])


@pytest.mark.parametrize("law", ["cbf", ORCA])
@pytest.mark.parametrize("preset", ["starmac", "crazyswarm"])
@pytest.mark.parametrize("scenario, n, steps", [("antipodal", 16, 80), ("random", 24, 80)])
def test_view_law_is_the_receivers_row_of_its_view_as_a_swarm(law, preset, scenario, n, steps):
    config, core, view, nominal = _views(scenario, n, preset, steps)
    assert view.ages.max() > 0.0 and np.all(np.asarray(view.position_noise) > 0.0)  # a real link: stale, noisy messages
    reference = _swarm_rows(view, nominal, core.a_max, law, config)
    shield = Shield.for_config(law, config)
    result = shield.filter_view(view, nominal, core.a_max)
    _assert_same(result, reference)
    assert reference[1].any()  # the law acts on some receivers: the rows compared are not the nominal alone
    np.testing.assert_allclose(np.linalg.norm(result.nominal, axis=-1), np.minimum(
        np.linalg.norm(nominal, axis=-1), core.a_max))


@pytest.mark.parametrize("options", [{"max_neighbors": 1}, {"max_neighbors": 3, "gamma": 5.0, "margin": 0.5},
                                     {"solver": "osqp"}])
def test_cbf_view_law_with_options(options):
    if options.get("solver") == "osqp" and importlib.util.find_spec("osqp") is None:
        pytest.skip("osqp (extra peers) missing")
    config, core, view, nominal = _views("antipodal", 12, "starmac", 80, copies=1)
    reference = _swarm_rows(view, nominal, core.a_max, "cbf", config, **options)
    _assert_same(Shield("cbf", config.d_min, config.dt, options).filter_view(view, nominal, core.a_max), reference)
    assert reference[1].any()


@pytest.mark.skipif(not HAVE_PYRVO, reason="pyrvo (extra peers) missing")
@pytest.mark.parametrize("options", [{"max_neighbors": 0}, {"max_neighbors": 2}, {"neighbor_dist": 4.0},
                                     {"time_horizon": 6.0, "margin": 0.3}])
def test_orca_view_law_with_options(options):
    config, core, view, nominal = _views("antipodal", 12, "crazyswarm", 80, copies=1)
    reference = _swarm_rows(view, nominal, core.a_max, "orca", config, **options)
    _assert_same(Shield("orca", config.d_min, config.dt, options).filter_view(view, nominal, core.a_max), reference)


def test_cbf_view_law_in_space_with_a_ground():
    config, core, view, nominal = _views("random", 12, "starmac", 80, copies=1, dim=3)
    for options in ({}, {"ground": -5.0}):
        reference = _swarm_rows(view, nominal, core.a_max, "cbf", config, **options)
        _assert_same(Shield("cbf", config.d_min, config.dt, options, dim=3).filter_view(view, nominal, core.a_max),
                     reference)
        assert reference[1].any()


@pytest.mark.parametrize("law", ["cbf", ORCA])
def test_view_laws_are_registered_and_compensate_nothing(law):
    from shield import cbf, orca

    spec = law_spec(law)
    assert spec.resolved("view_law") is {"cbf": cbf.cbf_view_law, "orca": orca.orca_view_law}[law]
    assert spec.view_compensates is False and spec.view_check is None
    # messages taken as exact current states: compensate, ages and the noise bounds change nothing
    config, core, view, nominal = _views("antipodal", 8, "starmac", 80, copies=1)
    plain = Shield(law, config.d_min, config.dt, compensate=False).filter_view(view, nominal, core.a_max)
    view_law = spec.resolved("view_law")
    other = view_law(view.positions, view.velocities, view.ages * 0.0 + 1.0, nominal, d_min=config.d_min,
                     a_max=core.a_max, dt=config.dt, position_noise=0.5, velocity_noise=0.5, compensate=True)
    assert plain.active.any()
    np.testing.assert_array_equal(plain.accelerations, other.accelerations)


def test_the_envelope_runs_the_peers_once_on_view():
    from train.envelope import compensates, settings

    assert compensates("robust") and compensates("bvc")
    assert not compensates("orca") and not compensates("cbf")
    assert settings(["robust", "cbf", "orca"]) == [("robust", True), ("robust", False), ("cbf", False),
                                                   ("orca", False)]


def test_view_compensates_must_be_a_bool():
    from shield.registry import LawSpec

    with pytest.raises(ValueError, match="view_compensates"):
        LawSpec("shield.cbf:cbf_law", view_law="shield.cbf:cbf_view_law", view_compensates="no")


def test_the_preset_pages_keep_their_notes_and_name_the_runs_folder(tmp_path):
    """docs/leaderboard_presets.py made again from the docs copies: the hand-written notes are kept where they
    were, and the run's folder is its command's --out, not the docs copy."""
    spec = importlib.util.spec_from_file_location("leaderboard_presets",
                                                  Path(__file__).resolve().parents[1] / "docs" / "leaderboard_presets.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    old = tmp_path / "old.md"
    old.write_text("# T\n\nStarted x.\n\n**Notes on these runs.** Kept.\n\ndt = 0.05 s, old.\n")
    page = "# T\n\nStarted y.\n\ndt = 0.05 s, new.\n"
    assert module.with_notes(page, old) == "# T\n\nStarted y.\n\n**Notes on these runs.** Kept.\n\ndt = 0.05 s, new.\n"
    assert module.with_notes(page, tmp_path / "missing.md") == page
    folder = tmp_path / "docs-copy"
    folder.mkdir()
    data = {"provenance": {"command": "ca-bench laws --rows a --out results/run-1"}}
    assert module.run_folder(folder, folder, data) == "results/run-1"
    assert module.run_folder(tmp_path / "results", folder, data) == str(tmp_path / "results")
    (folder / "f").write_text("x")
    assert module.same_file(folder / "f", folder / "f") and not module.same_file(folder / "f", tmp_path / "g")


def test_the_preset_pages_sum_every_cell_of_the_page():
    """The per-law summary over the whole page takes this run's cells and the other rows' finished cells, a later
    run's cell replacing an earlier one's."""
    spec = importlib.util.spec_from_file_location("leaderboard_presets",
                                                  Path(__file__).resolve().parents[1] / "docs" / "leaderboard_presets.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)

    def cell(law, row, violations, deadlocked):
        key = f"{law}|{row}|goal"
        plan = {"key": key, "law": law, "row": row, "nominal": "goal", "scenario": "antipodal", "status": "todo",
                "n_agents": 8, "max_steps": 10}
        result = {"status": "done", "violations": violations, "min_separation": 2.0, "goals_reached": 1.0,
                  "timely_goals": 1.0, "mean_correction": 0.5, "deadlocked": deadlocked}
        return plan, result

    def run(rows, cells):
        return {"meta": {"settings": {"laws": ["robust", "orca"], "rows": rows}},
                "plan": [p for p, _ in cells], "rows": {p["key"]: r for p, r in cells}}

    data = run(["a8"], [cell("robust", "a8", 0, 1), cell("orca", "a8", 0, 2)])
    first = run(["a8", "a32"], [cell("robust", "a32", 0, 5), cell("orca", "a32", 7, 9)])
    later = run(["a32"], [cell("orca", "a32", 3, 4)])
    unfinished = run(["a32"], [cell("orca", "a32", 0, 0)])
    unfinished["rows"] = {}  # stopped before it: the earlier result stands
    page = module.whole_page(data, [("one", first), ("two", later), ("three", unfinished)])
    assert sorted(c["key"] for c in page["plan"]) == ["orca|a32|goal", "orca|a8|goal", "robust|a32|goal",
                                                      "robust|a8|goal"]
    assert page["rows"]["orca|a32|goal"]["violations"] == 3  # the later run's cell
    text = "\n".join(module.page_totals(data, [("one", first), ("two", later)]))
    assert "| robust | 2 | 0 | 0 |" in text and "| orca | 2 | 3 | 1 |" in text
    assert "the 2 cells (row x nominal)" in text


def test_the_invasiveness_target_names_the_best_peer_with_zero_violations():
    """The target's lines: the least-correcting peer whatever its violations (orca, 3 violations), and beside it
    the least-correcting peer that kept 0 violations (bvc), with each of our laws against it."""
    spec = importlib.util.spec_from_file_location("leaderboard_presets",
                                                  Path(__file__).resolve().parents[1] / "docs" / "leaderboard_presets.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    laws = {"robust": (0, 0.8), "robust-separating": (0, 0.6), "orca": (3, 0.5), "bvc": (0, 0.7), "cbf": (9, 0.9)}
    plan, rows = [], {}
    for law, (violations, correction) in laws.items():
        key = f"{law}|random8|goal"
        plan.append({"key": key, "law": law, "row": "random8", "nominal": "goal", "scenario": "random",
                     "status": "todo"})
        rows[key] = {"status": "done", "violations": violations, "mean_correction": correction, "deadlocked": 1,
                     "goals_reached": 1.0, "timely_goals": 1.0}
    text = "\n".join(module.invasiveness({"meta": {"settings": {"laws": list(laws)}}, "plan": plan, "rows": rows}))
    assert "Best peer by mean correction: `orca` (0.500 m/s², 3 violations)" in text
    assert ("Best peer with 0 violations by mean correction: `bvc` (0.700 m/s²); against it, `robust` 0.800 "
            "(above); `robust-separating` 0.600 (at or below).") in text
    for law in ("robust", "bvc"):
        rows[f"{law}|random8|goal"]["violations"] = 1
    rows["robust-separating|random8|goal"]["violations"] = 1
    text = "\n".join(module.invasiveness({"meta": {"settings": {"laws": list(laws)}}, "plan": plan, "rows": rows}))
    assert "No peer kept 0 violations on these cells." in text


@pytest.mark.slow  # the swarm path is the slow one: about a minute on a shared machine
@pytest.mark.parametrize("law", ["cbf", ORCA])
def test_an_episode_on_received_views_is_the_swarm_paths(law):
    """A whole STARMAC-like episode of GoalSeekers on antipodal 8: the view law's trajectories and metrics are
    those of the same law run the old way, every receiver's view as a swarm (the law registered without its view
    law), so the leaderboard's figures on rows run before the view laws stay as they were."""
    from dataclasses import replace

    from agents import make_policy
    from shield.registry import register_law, unregister_law
    from train.rollout import rollout

    config = EnvConfig(scenario="antipodal", n_agents=8, max_steps=300, **CONDITION_PRESETS["starmac"])
    policy = make_policy("goal", config, seed=0)
    name = f"{law}-as-swarms"
    register_law(name, replace(law_spec(law), view_law=None, view_compensates=True))
    try:
        old = rollout(config, policy, [0, 1], law=name, record=True)
    finally:
        unregister_law(name)
    new = rollout(config, policy, [0, 1], law=law, record=True)
    assert old.metrics["intervention_rate"] > 0.0  # the law acted
    assert {k: v for k, v in new.metrics.items() if k != "law"} == {k: v for k, v in old.metrics.items() if k != "law"}
    for name in ("positions", "velocities", "active", "threats"):
        np.testing.assert_array_equal(getattr(new.record, name), getattr(old.record, name))
