"""train/grid.py: one cell definition, grids as products of axes, run_grid; the commands' old JSON still renders."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import pytest

from train.grid import Cell, Grid, run_grid, steps_for

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("changes, field", [
    ({"n_agents": 0}, "Cell.n_agents"), ({"n_agents": True}, "Cell.n_agents"), ({"dt": -0.05}, "Cell.dt"),
    ({"dt": math.nan}, "Cell.dt"), ({"max_steps": 0}, "Cell.max_steps"), ({"max_steps": 2.5}, "Cell.max_steps"),
    ({"seeds": ()}, "Cell.seeds"), ({"seeds": (1, 1)}, "Cell.seeds"), ({"seeds": (-1,)}, "Cell.seeds"),
    ({"dim": 4}, "Cell.dim"), ({"law": "nope"}, "Cell.law"), ({"compensate": 1}, "Cell.compensate"),
    ({"conditions": [("latency", 0.1)]}, "Cell.conditions"), ({"scenario": ""}, "Cell.scenario"),
    ({"nominal": "no-such-policy"}, "Cell.nominal"), ({"nominal": "runs/model.pkl"}, "Cell.nominal"),
])
def test_a_bad_cell_is_refused_naming_its_field(changes, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        Cell(**changes)


def test_a_cell_checks_its_episode_configuration_once():
    with pytest.raises(ValueError, match="scenario"):
        Cell(scenario="no-such-scenario")
    with pytest.raises(ValueError, match="latency"):
        Cell(conditions={"latency": -1.0})
    cell = Cell(law="robust", scenario="crossing", n_agents=2, dt=0.1, max_steps=30, seeds=[3, 4],
                conditions={"latency": 0.1}, env={"v_max": 2.0}, tags={"row": "crossing2"})
    config = cell.config()
    assert (config.scenario, config.n_agents, config.dt, config.max_steps, config.latency, config.start_check) == \
        ("crossing", 2, 0.1, 30, 0.1, "off")
    assert cell.seeds == (3, 4) and cell.value("row") == "crossing2" and cell.value("dt") == 0.1
    with pytest.raises(KeyError):
        cell.value("nothing")


def test_a_cells_policy_is_a_scripted_name_or_a_model_path():
    assert [Cell(nominal=p).nominal for p in ("goal", "info", "runs/a/model.zip", "runs/b/model.pt")] == \
        ["goal", "info", "runs/a/model.zip", "runs/b/model.pt"]
    assert Cell(nominal="goal").but(nominal="runs/a/model.zip").nominal == "runs/a/model.zip"
    with pytest.raises(ValueError, match=r"Cell\.nominal: one of .*'pursuer'.* or a model's path"):
        Cell().but(nominal="model")


def test_shield_options_and_where_a_law_does_not_apply():
    assert Cell(law="none", compensate=True, law_options={"x": 1}).shield_options() == {}
    assert Cell(law="robust").shield_options() == {}  # compensate None: the law's default, not passed
    assert Cell(law="robust", compensate=False, law_options={"engine": "compiled"}).shield_options() == \
        {"compensate": False, "engine": "compiled"}
    assert Cell(law="two-vehicle", n_agents=8).not_applicable() == "n_agents"
    assert Cell(law="two-vehicle", scenario="crossing", n_agents=2).not_applicable() is None
    assert Cell(law="many-vehicle", dim=3).not_applicable() == "dim"  # a planar law
    assert Cell(law="orca", dim=3).not_applicable() == "dim"
    assert Cell(law="robust", dim=3).not_applicable() is None  # the 3-D stopping certificate (issue 26)
    assert Cell(law="cbf", dim=3).not_applicable() is None


def test_a_product_runs_its_first_axis_outermost_with_fields_and_tags():
    rows = [{"row": "crossing2", "scenario": "crossing", "n_agents": 2}, {"row": "random8", "scenario": "random",
                                                                         "n_agents": 8}]
    grid = Grid.product(Cell(max_steps=10), law=["none", "robust"], row=rows, nominal=["goal", "pursuer"])
    assert len(grid) == 8
    assert [(c.law, c.tags["row"], c.n_agents, c.nominal) for c in grid][:3] == \
        [("none", "crossing2", 2, "goal"), ("none", "crossing2", 2, "pursuer"), ("none", "random8", 8, "goal")]
    keys = grid.keys(("law", "row", "dt", "nominal"))
    assert keys[0] == "none|crossing2|0.05|goal" and len(set(keys)) == 8
    with pytest.raises(ValueError, match="share the key"):
        grid.keys(("law", "nominal"))
    assert [c.law for c in grid.where(row="random8", nominal="goal")] == ["none", "robust"]
    union = grid + Grid.product(Cell(max_steps=10), law=["cbf"])
    assert len(union) == 9 and union[8].law == "cbf" and union[8].tags == {}
    with pytest.raises(ValueError, match="axis 'law' has no values"):
        Grid.product(law=[])


def test_finish_derives_a_field_and_split_seeds_gives_a_row_per_seed():
    def finish(c):
        t_sim = 1.0 if c["dt"] < 0.05 else 2.0
        return {**c, "t_sim": t_sim, "max_steps": steps_for(t_sim, c["dt"])}

    grid = Grid.product(Cell(seeds=(0, 1)), finish, dt=[0.01, 0.1])
    assert [(c.dt, c.max_steps, c.tags["t_sim"]) for c in grid] == [(0.01, 100, 1.0), (0.1, 20, 2.0)]
    assert [(c.dt, c.seeds) for c in grid.split_seeds()] == [(0.01, (0,)), (0.01, (1,)), (0.1, (0,)), (0.1, (1,))]
    with pytest.raises(ValueError, match=r"Cell\.max_steps"):
        Grid.product(Cell(), lambda c: {**c, "max_steps": steps_for(0.01, c["dt"])}, dt=[0.05])


def _size(cell: Cell) -> dict:
    return {"n": cell.n_agents, "law": cell.law}


def test_run_grid_keeps_the_grid_order_serial_and_in_a_pool():
    grid = Grid.product(Cell(max_steps=5), n_agents=[2, 8, 4], law=["none", "robust"])
    seen = []
    serial = run_grid(grid, _size, cost=lambda c: c.n_agents, on_result=lambda k, row: seen.append((k, row)))
    assert serial == [{"n": c.n_agents, "law": c.law} for c in grid]
    assert [row["n"] for _, row in seen] == [8, 8, 4, 4, 2, 2]  # the longest first
    assert all(serial[k] == row for k, row in seen)  # on_result gets the index in the grid
    assert run_grid(grid, _size, workers=2, cost=lambda c: c.n_agents) == serial


def test_a_table_cell_rolls_out_as_the_validation_row():
    from train import validate

    s = {**validate.settings(True, 0, 1, t_sim=1.0), "rows": ["crossing2"], "laws": ["none", "robust"],
         "nominals": ["goal"]}
    grid = validate.table_grid(s)
    plan = validate.table_plan(s)
    assert [p["key"] for p in plan] == ["none|crossing2|0.05|goal", "robust|crossing2|0.05|goal"]
    assert plan[1]["max_steps"] == 20 and plan[1]["compensate"] is True and plan[1]["t_sim"] == 1.0
    tasks = validate.cell_tasks(grid, per_seed=False)
    rows = run_grid(tasks, validate.run_task)
    assert {key for _, key, _ in rows} == {p["key"] for p in plan}
    assert all(r["status"] == "done" and r["steps"] <= 20 for _, _, r in rows)


def test_the_committed_validation_json_renders_its_page(tmp_path):
    from train import validate

    shutil.copy(ROOT / "docs" / "validation.json", tmp_path / "validation.json")
    assert validate.main(["--report-only", "--out", str(tmp_path)]) in (0, 1)
    assert (tmp_path / "validation.md").read_text() == (ROOT / "docs" / "validation.md").read_text()


def test_the_committed_leaderboard_and_envelope_json_render(tmp_path):
    from train import envelope, leaderboard

    data = json.loads((ROOT / "docs" / "leaderboard.json").read_text())
    page = leaderboard.render_markdown(data)
    assert page.startswith("# Leaderboard") and "| robust |" in page
    for k, sub in enumerate(("envelope", "envelope/antipodal32-peers")):
        (tmp_path / str(k)).mkdir()
        shutil.copy(ROOT / "docs" / sub / "envelope.json", tmp_path / str(k) / "envelope.json")
        assert envelope.main(["--replot", "--out", str(tmp_path / str(k))]) == 0
        assert (tmp_path / str(k) / "latency_position.png").stat().st_size > 1000
