"""The statistics of every results file of ``train/``: a mean and its 95 % confidence interval.

One formula, used by ``ca-compare`` (over training seeds, or over episodes for a scripted arm), ``ca-search``
(over seeds, and the paired differences between laws) and their plots:

    stat([1.0, 2.0, 3.0])      # {"mean": 2.0, "ci95": 2.484..., "values": [1.0, 2.0, 3.0]}
    trace_stat(traces)         # per time of (n, T) traces: {"mean": [...], "ci95": [...]}

The interval is Student's t on the sample standard deviation (``ddof=1``): ``t_{0.975, n-1} s / sqrt(n)``, its
half-width given as ``ci95``. With one value there is no interval (``None``).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

#: Two-sided 95 % Student t quantiles by degrees of freedom (to 30; beyond, the normal's 1.96, at most 4 % short).
T_95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262, 10: 2.228,
        11: 2.201, 12: 2.179, 13: 2.160, 14: 2.145, 15: 2.131, 16: 2.120, 17: 2.110, 18: 2.101, 19: 2.093,
        20: 2.086, 21: 2.080, 22: 2.074, 23: 2.069, 24: 2.064, 25: 2.060, 26: 2.056, 27: 2.052, 28: 2.048,
        29: 2.045, 30: 2.042}
#: The quantile past the table: the normal's.
NORMAL_95 = 1.96


def t_quantile_95(dof: int) -> float:
    """The two-sided 95 % Student t quantile for ``dof`` >= 1 degrees of freedom (:data:`T_95`, then 1.96)."""
    if isinstance(dof, bool) or not isinstance(dof, (int, np.integer)) or dof < 1:
        raise ValueError(f"dof: must be an integer >= 1, got {dof!r}")
    return T_95.get(int(dof), NORMAL_95)


def ci95_half_width(samples: Any, axis: int = 0) -> np.ndarray | float | None:
    """Half-width of the 95 % Student t interval of the mean of ``samples`` along ``axis``.

    Args:
        samples: an array of n samples along ``axis`` (finite values, no missing ones).
        axis: the samples' axis.

    Returns:
        ``t_{0.975, n-1} * std(ddof=1) / sqrt(n)``, shaped as ``samples`` without ``axis`` (a float for 1-D
        input); None for n < 2 (no interval).
    """
    samples = np.asarray(samples, dtype=float)
    n = samples.shape[axis]
    if n < 2:
        return None
    return t_quantile_95(n - 1) * samples.std(axis=axis, ddof=1) / math.sqrt(n)


def stat(values: Sequence[float | None]) -> dict[str, Any]:
    """Mean and 95 % CI half-width (Student t) of the present values of ``values``.

    Args:
        values: one figure per seed or episode; None or a non-finite value counts as missing.

    Returns:
        ``{"mean", "ci95", "values"}``: ``mean`` None when no value is present, ``ci95`` None with fewer than
        two; ``values`` as given (floats, None kept).
    """
    present = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    if not present:
        return {"mean": None, "ci95": None, "values": list(values)}
    half = ci95_half_width(present)
    return {"mean": float(np.mean(present)), "ci95": None if half is None else float(half),
            "values": [None if v is None else float(v) for v in values]}


def trace_stat(traces: Any, digits: int = 4) -> dict[str, Any]:
    """Mean and 95 % CI half-width (Student t) at every time of ``traces``.

    Args:
        traces: ``(n, T)``, n traces of T times each.
        digits: decimals the lists are rounded to (the JSON's size).

    Returns:
        ``{"mean": [T floats], "ci95": [T floats] or None}`` (None for one trace).
    """
    traces = np.asarray(traces, dtype=float)
    if traces.ndim != 2 or traces.shape[0] < 1:
        raise ValueError(f"traces: must be (n, T) with n >= 1, got shape {traces.shape}")
    half = ci95_half_width(traces, axis=0)
    return {"mean": np.round(traces.mean(axis=0), digits).tolist(),
            "ci95": None if half is None else np.round(half, digits).tolist()}
