"""ca-compare's page with the MAPPO arms (issue 25): the algorithm of each arm, the learning curves of a MAPPO
training (whose 32-step iterations end an episode in few of them) and one page of two runs whose controls are
checked cell by cell (train.compare.merge_summaries, python -m train.compare_merge)."""

from __future__ import annotations

import csv
import json

import pytest

from train import compare, compare_merge


def _metrics(value: float) -> dict[str, dict[str, float]]:
    """One seed's rollout metrics on every goal evaluation set."""
    return {s.name: {**{m: 0.5 for m in compare.METRICS}, "mean_return": 10.0 * value + k,
                     "violations_per_1000_agent_steps": value + 0.1 * k}
            for k, s in enumerate(compare.EVAL_SETS)}


def _summary(tmp_path, arms, seeds=(0, 1, 2), runs=None, shift=0.0) -> dict:
    """A summarise() object of ``arms``; ``runs``: {training_key: folder} of each arm's run folders' parent."""
    args = compare.parse_args(["--out", str(tmp_path / "c"), "--seeds", ",".join(map(str, seeds)),
                               "--arms", ",".join(arms), "--preset", "standard"])
    trained = {(c.training_key, s): {"agent_steps_per_s": 100.0,
                                     "run_dir": str((runs or {}).get(c.training_key, tmp_path) / f"seed{s}")}
               for c in args.selected() for s in seeds}
    evaluated = {(name, s): _metrics(1.0 + a + 0.5 * s + (shift if name == arms[0] else 0.0))
                 for a, name in enumerate(arms) for s in seeds}
    return compare.summarise(args, trained, evaluated, 60.0)


def test_the_page_names_each_arms_algorithm_and_the_mappo_shape(tmp_path):
    summary = _summary(tmp_path, ["unshielded", "mappo-shielded", "mappo-lagrangian"])
    assert summary["conditions"]["mappo-shielded"]["algo"] == "mappo"
    assert summary["conditions"]["mappo-shielded"]["backend"] == "torchrl"
    page = compare.markdown(summary)
    assert "| unshielded | ppo (sb3) | none | none |" in page
    assert "| mappo-shielded | mappo (torchrl) | robust | robust |" in page
    assert "| mappo-lagrangian | mappo-lagrangian (torchrl) | none | none |" in page
    assert json.dumps(compare.MAPPO_SHAPE) in page
    assert "`learning_curves.png`" in page
    for condition in summary["conditions"].values():  # a summary.json written before the algorithm was recorded
        del condition["algo"], condition["backend"]
    assert "| mappo-shielded | mappo (torchrl) | robust | robust |" in compare.markdown(summary)
    sb3_only = _summary(tmp_path, ["unshielded", "shielded"])
    assert "MAPPO_SHAPE" not in compare.markdown(sb3_only)
    assert "agent-steps of PPO per training" in compare.markdown(sb3_only)


def _write_metrics(path, rows) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    columns = sorted({key for row in rows for key in row})
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)


def _lines(axes) -> dict[str, list[tuple[float, float]]]:
    return {line.get_label(): [tuple(p) for p in line.get_xydata()] for line in axes.lines}


def test_learning_curves_draw_every_mappo_iteration_in_a_third_panel(tmp_path):
    sb3, mappo = tmp_path / "sb3", tmp_path / "mappo"
    for s in (0, 1, 2):
        _write_metrics(sb3 / f"seed{s}" / "metrics.csv",
                       [{"timesteps": 1000 * k, "ep_return_mean": k + s, "violations_per_1000_agent_steps": 5 - k}
                        for k in range(1, 5)])
        # an episode ends in every fourth iteration only; the per-step return is written in each
        _write_metrics(mappo / f"seed{s}" / "metrics.csv",
                       [{"timesteps": 500 * k, "ep_return_mean": (k + s) if k % 4 == 0 else "nan",
                         "violations_per_1000_agent_steps": 1.0 if k % 4 == 0 else "nan",
                         "step_return_mean": 0.01 * k} for k in range(1, 9)])
    summary = _summary(tmp_path, ["unshielded", "mappo"], runs={"train-none": sb3, "train-none-mappo": mappo})
    figure = compare.learning_curves_figure(summary)
    ret, violations, per_step = figure.axes[:3]
    assert len(figure.axes) == 3
    assert _lines(ret)["unshielded seed 1"] == [(1000.0 * k, k + 1.0) for k in range(1, 5)]
    assert _lines(ret)["mappo seed 2"] == [(2000.0, 6.0), (4000.0, 10.0)]  # only the rows where episodes ended
    assert _lines(violations)["mappo seed 0"] == [(2000.0, 1.0), (4000.0, 1.0)]
    assert set(_lines(per_step)) == {"mappo seed 0", "mappo seed 1", "mappo seed 2"}  # SB3 logs no per-step return
    # without a config.json the window is one iteration: every iteration's value
    assert _lines(per_step)["mappo seed 0"] == [(500.0 * k, pytest.approx(0.01 * k)) for k in range(1, 9)]
    for s in (0, 1, 2):  # 500-step episodes of 128-step rollouts: the mean of the last 4 iterations
        (mappo / f"seed{s}" / "config.json").write_text(json.dumps({"args": {"max_steps": 500, "n_steps": 128}}))
    assert compare.episode_window(mappo / "seed0") == 4
    per_step = compare.learning_curves_figure(summary).axes[2]
    assert _lines(per_step)["mappo seed 1"] == [(500.0 * k, pytest.approx(0.01 * (k - 1.5))) for k in range(4, 9)]
    assert "mean of 4 iterations" in per_step.get_title()
    assert [t.get_text() for t in ret.get_legend().get_texts()] == ["unshielded", "mappo"]  # one entry per arm
    colors = {label: line.get_color() for label, line in zip(_lines(ret), ret.lines)}
    assert colors["mappo seed 0"] == colors["mappo seed 2"] != colors["unshielded seed 0"]
    assert len(compare.learning_curves_figure(_summary(tmp_path, ["unshielded"], runs={"train-none": sb3})).axes) == 2
    path = compare.plot_learning_curves(summary, tmp_path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_merge_adds_the_new_arms_and_checks_each_control_cell_by_cell(tmp_path):
    base = _summary(tmp_path, ["unshielded", "shielded", "ppo-lagrangian"])
    base["provenance"] = {"command": "ca-compare base", "commit": "a" * 40, "date": "2026-12-24T04:00:00+00:00"}
    extra = _summary(tmp_path, ["unshielded", "shielded", "mappo", "mappo-shielded"])
    extra["provenance"] = {"command": "ca-compare extra", "commit": "b" * 40, "date": "2026-12-24T09:00:00+00:00"}
    merged = compare.merge_summaries(base, extra)
    assert list(merged["conditions"]) == ["unshielded", "shielded", "ppo-lagrangian", "mappo", "mappo-shielded"]
    assert merged["conditions"]["mappo"] == extra["conditions"]["mappo"]
    assert merged["conditions"]["unshielded"] == base["conditions"]["unshielded"]
    run, = merged["merged_runs"]
    cells = compare.count_cells(base, "unshielded")
    assert cells == len(compare.EVAL_SETS) * len(compare.METRICS)
    assert run["arms"] == ["mappo", "mappo-shielded"]
    assert run["controls"] == {"unshielded": {"cells": cells, "differences": []},
                               "shielded": {"cells": cells, "differences": []}}
    page = compare.markdown(merged)
    assert "`mappo`, `mappo-shielded` come from another run" in page
    assert "`ca-compare extra` at commit bbbbbbb" in page and "`ca-compare base` at commit aaaaaaa" in page
    assert f"`unshielded` equal to this page's in all {cells} cells" in page
    assert "| mappo-shielded | mappo (torchrl) |" in page and "| ppo-lagrangian | ppo-lagrangian (sb3) |" in page
    assert "merged_runs" not in base and "wall_time_s" in run  # the inputs are left as they were

    shifted = _summary(tmp_path, ["unshielded", "mappo"], shift=0.25)  # the control's return and cost moved
    run = compare.merge_summaries(base, shifted)["merged_runs"][0]
    differences = run["controls"]["unshielded"]["differences"]
    assert len(differences) == 2 * len(compare.EVAL_SETS)
    assert differences[0].startswith("antipodal-8 mean_return: [10.0, 15.0, 20.0] -> [12.5, 17.5, 22.5]")
    assert (f"`unshielded` different in {len(differences)} of its {cells} cells"
            in compare.markdown(compare.merge_summaries(base, shifted)))

    with pytest.raises(ValueError, match="seeds"):
        compare.merge_summaries(base, _summary(tmp_path, ["mappo"], seeds=(0, 1)))
    with pytest.raises(ValueError, match="no arm the base run lacks"):
        compare.merge_summaries(base, _summary(tmp_path, ["shielded"]))


def test_merge_replaces_the_named_arms_rows_in_place(tmp_path):
    base = _summary(tmp_path, ["unshielded", "ppo-lagrangian", "shielded"])
    first = _summary(tmp_path, ["mappo-lagrangian"])
    first["provenance"] = {"command": "ca-compare first", "commit": "e" * 40}
    base = compare.merge_summaries(base, first)
    rerun = _summary(tmp_path, ["ppo-lagrangian", "unshielded", "mappo-lagrangian"], shift=0.5)  # shifted: the first
    rerun["provenance"] = {"command": "ca-compare rerun", "commit": "f" * 40}
    merged = compare.merge_summaries(base, rerun, replace=["ppo-lagrangian", "mappo-lagrangian"])
    assert list(merged["conditions"]) == ["unshielded", "ppo-lagrangian", "shielded", "mappo-lagrangian"]
    assert merged["conditions"]["ppo-lagrangian"] == rerun["conditions"]["ppo-lagrangian"] != \
        base["conditions"]["ppo-lagrangian"]
    assert merged["conditions"]["mappo-lagrangian"] == rerun["conditions"]["mappo-lagrangian"]
    assert merged["conditions"]["unshielded"] == base["conditions"]["unshielded"]  # a control keeps base's rows
    earlier, run = merged["merged_runs"]
    assert run["arms"] == run["replaced"] == ["ppo-lagrangian", "mappo-lagrangian"]
    assert list(run["controls"]) == ["unshielded"] and earlier["replaced_later"] == ["mappo-lagrangian"]
    page = compare.markdown(merged)
    assert "its rows of `ppo-lagrangian`, `mappo-lagrangian` replace those the page had" in page
    assert "Its rows of `mappo-lagrangian` were replaced by a later run (below)." in page
    with pytest.raises(ValueError, match="'paper-law' is not an arm of both runs"):
        compare.merge_summaries(base, rerun, replace=["paper-law"])
    with pytest.raises(ValueError, match="no arm the base run lacks"):  # nothing added, nothing replaced
        compare.merge_summaries(base, _summary(tmp_path, ["unshielded"]))


def test_compare_merge_writes_one_page_and_refuses_bad_folders(tmp_path, capsys):
    base_dir, extra_dir, out = tmp_path / "base", tmp_path / "extra", tmp_path / "out"
    base = _summary(tmp_path, ["unshielded", "paper-law"])
    base["provenance"] = {"command": "ca-compare base", "commit": "c" * 40}
    extra = _summary(tmp_path, ["unshielded", "mappo"])
    extra["provenance"] = {"command": "ca-compare extra", "commit": "d" * 40}
    for folder, summary in ((base_dir, base), (extra_dir, extra)):
        folder.mkdir()
        (folder / "summary.json").write_text(json.dumps(summary))
        for name in summary["conditions"]:
            (folder / f"episode_{name}.gif").write_text(f"{folder.name} {name}")
    (base_dir / "learning_curves.png").write_text("base curves")
    assert compare_merge.main([str(base_dir), str(extra_dir), "--out", str(out), "--note", "Checked apart."]) == 0
    merged = json.loads((out / "summary.json").read_text())
    assert list(merged["conditions"]) == ["unshielded", "paper-law", "mappo"]
    assert (out / "episode_mappo.gif").read_text() == "extra mappo"
    assert (out / "episode_unshielded.gif").read_text() == "base unshielded"  # the control's rows are base's
    assert (out / "learning_curves-ccccccc.png").read_text() == "base curves"
    assert (out / "return_cost.png").is_file() and (out / "bar_goals_reached.png").is_file()
    assert (out / "learning_curves.png").read_bytes()[:4] == b"\x89PNG"
    page = (out / "summary.md").read_text()
    assert "The first run's learning curves: `learning_curves-ccccccc.png`." in page
    assert "Merged by `python -m train.compare_merge" in page
    assert "(the controls' included): `learning_curves.png`. Checked apart. Merged by" in page
    assert "--note TEXT` at commit" in page  # the note is on the page once, not again in the command

    # a third run merged into that page: the second run's curves move to a file named by its commit
    third_dir, out3 = tmp_path / "third", tmp_path / "out3"
    third_dir.mkdir()
    third = _summary(tmp_path, ["mappo-lagrangian"])
    (third_dir / "summary.json").write_text(json.dumps(third))
    (out / "learning_curves.png").write_text("second curves")
    assert compare_merge.main([str(out), str(third_dir), "--out", str(out3)]) == 0
    merged = json.loads((out3 / "summary.json").read_text())
    assert list(merged["conditions"]) == ["unshielded", "paper-law", "mappo", "mappo-lagrangian"]
    assert (out3 / "learning_curves-ccccccc.png").read_text() == "base curves"
    assert merged["merged_runs"][0]["learning_curves"] == "learning_curves-ddddddd.png"
    assert (out3 / "learning_curves-ddddddd.png").read_text() == "second curves"
    assert merged["merged_runs"][1]["learning_curves"] == "learning_curves.png"
    page = (out3 / "summary.md").read_text()
    assert "(the controls' included): `learning_curves-ddddddd.png`." in page
    assert "`mappo-lagrangian` come from another run" in page and "learning curves: `learning_curves.png`." in page

    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        compare_merge.main([str(tmp_path / "missing"), str(extra_dir), "--out", str(out)])
    assert exit_info.value.code == 2
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert "argument BASE: cannot read" in error and "Traceback" not in error
    with pytest.raises(SystemExit) as exit_info:  # the same arms only: nothing to add
        compare_merge.main([str(base_dir), str(base_dir), "--out", str(out)])
    assert exit_info.value.code == 2
    assert "argument EXTRA: extra: it has no arm the base run lacks" in capsys.readouterr().err


def test_split_metrics_evaluates_the_held_out_and_the_validation_starts_apart():
    """train.compare.split_metrics (the sweeps' evaluation): the held-out split is evaluate_cell on ca-compare's own
    cell, the validation split the same cell on the seeds VALIDATION_SEED_BASE + 100 index + e."""
    from dataclasses import replace

    from train import compare
    from train.train import TrainArgs

    got = compare.split_metrics("goal", "probe", sets=("random-8",), metrics=("goals_reached", "mean_return"),
                                episodes=(2, 3))
    index = [s.name for s in compare.EVAL_SETS].index("random-8")
    cell = compare.evaluation_cell(compare.EVAL_SETS[index], index, "goal", "none", {}, 2, 1.0,
                                   TrainArgs().neighbors_observed)
    held = compare.evaluate_cell(cell)
    valid = compare.evaluate_cell(replace(cell, seeds=tuple(compare.VALIDATION_SEED_BASE + 100 * index + e
                                                            for e in range(3))))
    assert got == {"heldout": {"random-8": {"goals_reached": held["goals_reached"], "mean_return": held["mean_return"]}},
                   "validation": {"random-8": {"goals_reached": valid["goals_reached"],
                                               "mean_return": valid["mean_return"]}}}
    assert held["mean_return"] != valid["mean_return"]  # other starts
