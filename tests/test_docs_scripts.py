"""The experiment scripts under docs/ (train/docs_scripts.py): cells on the executor, rows with provenance."""

import importlib.util
import json
from pathlib import Path

import pytest

from train.docs_scripts import read_rows, run_script

ROOT = Path(__file__).resolve().parents[1]


def _square(cell: dict) -> dict:
    return {"k": cell["k"], "square": cell["k"] ** 2}


def _script(relative: str):
    spec = importlib.util.spec_from_file_location(Path(relative).stem, ROOT / relative)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # the scripts run only under __main__
    return module


def test_a_script_writes_its_rows_in_cell_order_with_provenance(tmp_path, capsys):
    out = tmp_path / "r.json"
    cells = [{"k": k} for k in range(5)]
    assert run_script(str(ROOT / "docs" / "demo.py"), _square, lambda args: cells,
                      ["--out", str(out), "--jobs", "2", "--no-progress"]) == 0
    data = json.loads(out.read_text())
    assert data["rows"] == [{"k": k, "square": k * k} for k in range(5)] == read_rows(out)
    assert data["provenance"]["command"] == f"python docs/demo.py --out {out} --jobs 2 --no-progress"
    assert data["provenance"]["commit"] and data["settings"] == {}
    printed = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert sorted(printed, key=lambda row: row["k"]) == data["rows"]  # one line per cell, as each finished
    assert read_rows(_write(tmp_path / "old.json", [{"a": 1}])) == [{"a": 1}]  # a file written before: a bare list


def _write(path: Path, value) -> Path:
    path.write_text(json.dumps(value))
    return path


@pytest.mark.parametrize("argv, flag", [(["--jobs", "0"], "--jobs"), (["--out", "{tmp}"], "--out"),
                                        (["--rows", "rings:x:goal"], "--rows"), (["--seeds", "a"], "--seeds")])
def test_bad_arguments_exit_2_naming_the_flag(argv, flag, tmp_path, capsys):
    separate = _script("docs/conditions/separate.py")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    with pytest.raises(SystemExit) as error:
        run_script(separate.__file__, separate.run_cell, separate.cells, argv, spec=separate.SeparateArgs)
    err = capsys.readouterr().err
    assert error.value.code == 2 and flag in err.splitlines()[-1] and "Traceback" not in err


def test_a_signal_ends_a_script_in_one_line_writing_nothing(tmp_path, capsys):
    def interrupted(cell):
        raise KeyboardInterrupt

    out = tmp_path / "r.json"
    assert run_script("docs/demo.py", interrupted, lambda args: [{"k": 0}], ["--out", str(out), "--no-progress"]) == 130
    assert not out.exists() and capsys.readouterr().err.strip() == "demo: interrupted by SIGINT; nothing written"


def test_the_docs_scripts_keep_their_cells_and_rows():
    # The cells (train.grid.Cell) in the order of the committed rows (made by the scripts' loops before), and a
    # script's row on a short cell. Row fields -> the cell's field or tag.
    names = {"n": "n_agents", "conditions": "link", "non_cooperative": None}
    keys = {"vmax": ("scenario", "n", "conditions"), "vmax_mixed": ("scenario", "n", "conditions"),
            "noncoop": ("scenario", "n", "conditions", "quad_0"),
            "noncoop_rays": ("scenario", "n", "non_cooperative", "case", "option")}

    def value(cell, field):
        return cell.env[field] if names.get(field, field) is None else cell.value(names.get(field, field))

    for name, fields in keys.items():
        module = _script(f"docs/conditions/{name}.py")
        committed = read_rows(ROOT / "docs" / "conditions" / f"{name}.json")
        assert [tuple(value(c, f) for f in fields) for c in module.CELLS] == \
            [tuple(r[f] for f in fields) for r in committed]
    vmax = _script("docs/conditions/vmax.py")
    assert [(c.scenario, c.n_agents, c.tags["link"], c.conditions) for c in vmax.CELLS[:3]] == \
        [("crossing", 2, "perfect", {}), ("crossing", 2, "starmac", vmax.CONDITIONS["starmac"]),
         ("random", 8, "perfect", {})]
    row = vmax.run_cell(vmax.CELLS[3].but(seeds=(0,), max_steps=5))
    assert (row["scenario"], row["conditions"], row["violations"]) == ("random", "starmac", 0) and row["max_speed"] > 0
    rays = _script("docs/conditions/noncoop_rays.py")
    assert [(c.tags["case"], c.tags["option"], c.law_options) for c in rays.CELLS[:6]] == \
        [("coast", "on", {}), ("coast", "off", {"non_cooperative": None}), ("rest", "on", {}),
         ("rest", "off", {"non_cooperative": None}), ("pursuer", "on", {}), ("pursuer", "off", {"non_cooperative": None})]
    separate = _script("docs/conditions/separate.py")
    assert [c.law_options["separate"] for c in separate.cells(separate.SeparateArgs())] == [False, True] * 3


def test_the_vmax_scripts_cells_all_start_within_their_limit():
    # Each cell's configuration builds and its starts pass reset's checks (no start above v_max): built and reset,
    # not run. Crossing starts at the limit (its default 3 m/s is refused).
    from ca_env.core import SwarmCore

    vmax = _script("docs/conditions/vmax.py")
    for cell in vmax.CELLS:
        config = cell.config()
        assert config.v_max == vmax.V_MAX
        core = SwarmCore(config, len(cell.seeds))
        core.reset(seeds=list(cell.seeds))
        assert (abs(core.velocities).max() > 0) == (cell.scenario == "crossing")
    crossing = vmax.CELLS.where(scenario="crossing")
    assert len(crossing) == 2 and all(c.env["scenario_params"] == {"speed_0": 1.0, "speed_1": 1.0} for c in crossing)
    with pytest.raises(ValueError, match="above v_max"):
        SwarmCore(crossing[0].but(env={"v_max": 1.0}).config(), 1).reset(seeds=[0])
    assert list(vmax.cells(vmax.VmaxArgs(scenarios=["crossing"]))) == list(crossing)
    assert vmax.cells(vmax.VmaxArgs()) is vmax.CELLS
