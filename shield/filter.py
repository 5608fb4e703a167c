"""Functional entry point: one call filters a batch of nominal accelerations."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ca_env.dynamics import project_to_disk
from shield.result import ShieldResult

LAWS = ("none", "two-vehicle", "many-vehicle", "robust")


def passthrough(positions, velocities, nominal_accelerations, *, d_min, a_max, dt) -> ShieldResult:
    """Law ``"none"``: the nominal accelerations, projected onto ``|a| <= a_max``."""
    nominal = project_to_disk(nominal_accelerations, a_max)
    shape = nominal.shape[:-1]
    return ShieldResult(nominal, np.zeros(shape, dtype=bool), np.zeros(shape, dtype=np.int64), nominal)


def _law(name: str):
    if name == "none":
        return passthrough
    if name == "two-vehicle":
        from shield.two_vehicle import two_vehicle_law

        return two_vehicle_law
    if name == "many-vehicle":
        from shield.many_vehicle import many_vehicle_law

        return many_vehicle_law
    if name == "robust":
        from shield.robust import robust_law

        return robust_law
    raise ValueError(f"unknown shield law {name!r}; choose one of {list(LAWS)}")


def filter_accelerations(
    positions: np.ndarray,
    velocities: np.ndarray,
    nominal_accelerations: np.ndarray,
    *,
    d_min: float,
    a_max: np.ndarray | float,
    dt: float,
    law: str = "robust",
    **options: Any,
) -> ShieldResult:
    """Replace nominal accelerations by collision-avoiding ones where a law requires it.

    Args:
        positions: ``(..., N, 2)`` m.
        velocities: ``(..., N, 2)`` m/s.
        nominal_accelerations: ``(..., N, 2)`` m/s^2 proposed by the policy.
        d_min: minimum separation, m.
        a_max: scalar or ``(..., N)`` acceleration bound, m/s^2.
        dt: control period, s.
        law: ``"none"``, ``"two-vehicle"`` (N = 2 only), ``"many-vehicle"`` or ``"robust"``.
        **options: passed to the law (e.g. ``alpha_mode`` or ``combination``).

    Returns:
        A :class:`ShieldResult`; its accelerations are finite and within ``a_max``.

    Raises:
        ValueError: unknown law or option, mismatched shapes, non-finite input.
    """
    implementation = _law(law)
    positions = np.asarray(positions, dtype=float)
    velocities = np.asarray(velocities, dtype=float)
    nominal_accelerations = np.asarray(nominal_accelerations, dtype=float)
    if positions.ndim < 2 or positions.shape[-1] != 2:
        raise ValueError(f"positions must have shape (..., N, 2), got {positions.shape}")
    for name, array in (("velocities", velocities), ("nominal_accelerations", nominal_accelerations)):
        if array.shape != positions.shape:
            raise ValueError(f"{name} has shape {array.shape}, expected {positions.shape} like positions")
    for name, array in (("positions", positions), ("velocities", velocities), ("nominal_accelerations", nominal_accelerations)):
        if not np.isfinite(array).all():
            raise ValueError(f"{name} contains NaN or inf")
    a_max = np.asarray(a_max, dtype=float)
    if a_max.shape != positions.shape[:-1]:
        a_max = np.broadcast_to(a_max, positions.shape[:-1])
    if not ((a_max > 0).all() and np.isfinite(a_max).all()):
        raise ValueError("a_max must be finite and > 0")
    if not (math.isfinite(d_min) and d_min > 0 and math.isfinite(dt) and dt > 0):
        raise ValueError(f"d_min and dt must be finite and > 0, got d_min={d_min}, dt={dt}")
    if law == "none" and options:
        raise ValueError(f"law 'none' takes no options, got {sorted(options)}")
    try:
        return implementation(positions, velocities, nominal_accelerations, d_min=d_min, a_max=a_max, dt=dt, **options)
    except TypeError as error:
        if "unexpected keyword" in str(error):
            raise ValueError(f"shield law {law!r}: {error}") from None
        raise
