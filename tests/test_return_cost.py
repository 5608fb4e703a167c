"""ca-compare's return-against-cost figure (issue 25): built from the structure :func:`train.compare.summarise`
produces, its points read back from the figure object."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from train import compare
from train.statistics import stat

ARMS = ("unshielded", "shielded", "ppo-lagrangian")


def _metrics(value: float) -> dict[str, float]:
    """One seed's rollout metrics on every goal evaluation set; return and cost differ by set and value."""
    return {s.name: {**{m: 0.5 for m in compare.METRICS}, "mean_return": 10.0 * value + k,
                     "violations_per_1000_agent_steps": value + 0.1 * k}
            for k, s in enumerate(compare.EVAL_SETS)}


def _summary(tmp_path, seeds: list[int]) -> dict:
    args = compare.parse_args(["--out", str(tmp_path / "c"), "--seeds", ",".join(map(str, seeds)),
                               "--arms", ",".join(ARMS)])
    trained = {(c.training_key, s): {"agent_steps_per_s": 100.0, "run_dir": f"r{s}"} for c in args.selected()
               for s in seeds}
    evaluated = {(name, s): _metrics(1.0 + a + 0.5 * s) for a, name in enumerate(ARMS) for s in seeds}
    return compare.summarise(args, trained, evaluated, 1.0)


def _points(figure) -> dict[str, dict[str, tuple]]:
    """``{panel title: {arm: (x, y, has x bar, has y bar)}}`` as drawn."""
    drawn = {}
    for axes in figure.axes:
        if not axes.get_visible() or not axes.get_title():
            continue
        panel = {}
        for container in axes.containers:
            (x, y), = container.lines[0].get_xydata()
            panel[container.get_label()] = (x, y, container.has_xerr, container.has_yerr)
        drawn[axes.get_title()] = panel
    return drawn


def _bar_span(figure, title: str, arm: str) -> list[tuple[float, float]]:
    """The (low, high) ends of an arm's error bars on one panel: x bar first, then y bar."""
    axes = next(a for a in figure.axes if a.get_title() == title)
    container = next(c for c in axes.containers if c.get_label() == arm)
    spans = []
    for collection, column in zip(container.lines[2], (0, 1)):
        (start, end), = collection.get_segments()
        spans.append((start[column], end[column]))
    return spans


def test_return_cost_plots_each_arm_at_its_means_with_seed_intervals(tmp_path):
    seeds = [0, 1, 2]
    summary = _summary(tmp_path, seeds)
    drawn = _points(compare.return_cost_figure(summary))
    assert set(drawn) == {s.name for s in compare.EVAL_SETS}  # a panel per evaluation condition
    for set_name, panel in drawn.items():
        assert list(panel) == list(ARMS)  # one marker per arm
        for arm, (x, y, has_x, has_y) in panel.items():
            row = summary["conditions"][arm]["eval"][set_name]
            assert x == pytest.approx(row["violations_per_1000_agent_steps"]["mean"])
            assert y == pytest.approx(row["mean_return"]["mean"])
            assert has_x and has_y
    # the values by hand: ppo-lagrangian (a = 2) on the first set (k = 0) over seeds 0, 1, 2
    costs = [3.0 + 0.5 * s for s in seeds]
    returns = [10.0 * c for c in costs]
    first = compare.EVAL_SETS[0].name
    x, y, _, _ = drawn[first]["ppo-lagrangian"]
    assert (x, y) == pytest.approx((np.mean(costs), np.mean(returns)))
    figure = compare.return_cost_figure(summary)
    (x_low, x_high), (y_low, y_high) = _bar_span(figure, first, "ppo-lagrangian")
    half_cost, half_return = stat(costs)["ci95"], stat(returns)["ci95"]
    assert half_cost > 0 and half_return == pytest.approx(10 * half_cost)
    assert (x_low, x_high) == pytest.approx((x - half_cost, x + half_cost))
    assert (y_low, y_high) == pytest.approx((y - half_return, y + half_return))

    out = tmp_path / "figures"
    path = compare.plot_return_cost(summary, out)
    assert path == out / "return_cost.png"
    with Image.open(path) as image:
        image.verify()
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary file left beside it
    assert "`return_cost.png`" in compare.markdown(summary)  # named in the summary page


def test_return_cost_with_one_seed_has_points_and_no_intervals(tmp_path):
    summary = _summary(tmp_path, [4])
    drawn = _points(compare.return_cost_figure(summary))
    for set_name, panel in drawn.items():
        assert list(panel) == list(ARMS)
        for arm, (x, y, has_x, has_y) in panel.items():
            row = summary["conditions"][arm]["eval"][set_name]
            assert row["mean_return"]["ci95"] is None
            assert (x, y) == pytest.approx((row["violations_per_1000_agent_steps"]["mean"], row["mean_return"]["mean"]))
            assert not has_x and not has_y


def test_return_cost_leaves_out_a_missing_mean_and_refuses_an_empty_summary(tmp_path):
    summary = _summary(tmp_path, [0, 1])
    first = compare.EVAL_SETS[0].name
    summary["conditions"]["shielded"]["eval"][first]["mean_return"] = stat([None, None])
    drawn = _points(compare.return_cost_figure(summary))
    assert list(drawn[first]) == ["unshielded", "ppo-lagrangian"]
    assert list(drawn[compare.EVAL_SETS[1].name]) == list(ARMS)
    with pytest.raises(ValueError, match="summary"):
        compare.return_cost_figure({"conditions": {}, "eval_sets": {}})
    del summary["conditions"]["unshielded"]["eval"][first]["mean_return"]
    with pytest.raises(ValueError, match="mean_return"):
        compare.return_cost_figure(summary)
