"""train.statistics: the one mean and 95 % interval of every results file, checked by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from train.statistics import T_95, ci95_half_width, stat, t_quantile_95, trace_stat


def test_stat_is_the_mean_and_student_t_half_width():
    entry = stat([1.0, 2.0, 3.0, None, float("nan")])
    assert entry["mean"] == pytest.approx(2.0)
    assert entry["ci95"] == pytest.approx(4.303 * 1.0 / math.sqrt(3))
    assert entry["values"][:3] == [1.0, 2.0, 3.0] and entry["values"][3] is None
    assert stat([None])["mean"] is None and stat([None])["ci95"] is None
    assert stat([7.0]) == {"mean": 7.0, "ci95": None, "values": [7.0]}


def test_the_quantile_past_the_table_is_the_normal_one_and_bad_dof_is_refused():
    assert t_quantile_95(30) == T_95[30] and t_quantile_95(31) == 1.96 and t_quantile_95(1) == 12.706
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="dof"):
            t_quantile_95(bad)


def test_trace_stat_and_half_width_agree_along_either_axis():
    traces = np.array([[3.0, 1.0], [5.0, 1.0], [4.0, 4.0]])  # 3 traces, 2 times
    entry = trace_stat(traces)
    assert entry["mean"] == [4.0, 2.0]
    assert entry["ci95"] == pytest.approx([4.303 / math.sqrt(3), 4.303], abs=1e-4)
    np.testing.assert_allclose(ci95_half_width(traces.T, axis=1), ci95_half_width(traces, axis=0))
    assert trace_stat(traces[:1])["ci95"] is None and ci95_half_width([2.0]) is None
    with pytest.raises(ValueError, match="traces"):
        trace_stat(np.zeros(3))
