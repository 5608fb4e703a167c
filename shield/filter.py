"""Functional entry point: the law registry, one call that filters a batch, and the shield object."""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from ca_env.dynamics import project_to_disk
from shield.result import CapsuleRegions, ShieldResult


def passthrough(positions, velocities, nominal_accelerations, *, d_min, a_max, dt) -> ShieldResult:
    """Law ``"none"``: the nominal accelerations, projected onto ``|a| <= a_max``."""
    nominal = project_to_disk(nominal_accelerations, a_max)
    shape = nominal.shape[:-1]
    return ShieldResult(nominal, np.zeros(shape, dtype=bool), np.zeros(shape, dtype=np.int64), nominal,
                        CapsuleRegions.empty())


#: The one registry of shield laws: name -> ``"module:function"`` (imported on first use,
#: so that ``import shield`` loads no law it does not run).
LAWS: dict[str, str] = {
    "none": "shield.filter:passthrough",
    "two-vehicle": "shield.two_vehicle:two_vehicle_law",
    "many-vehicle": "shield.many_vehicle:many_vehicle_law",
    "robust": "shield.robust:robust_law",
}


def law_function(name: str) -> Callable[..., ShieldResult]:
    """The function of law ``name`` from :data:`LAWS`.

    Raises:
        ValueError: unknown law.
    """
    if not isinstance(name, str) or name not in LAWS:
        raise ValueError(f"unknown shield law {name!r}; choose one of {list(LAWS)}")
    module, function = LAWS[name].split(":")
    return getattr(importlib.import_module(module), function)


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
        law: a name of :data:`LAWS`: ``"none"``, ``"two-vehicle"`` (N = 2 only),
            ``"many-vehicle"`` or ``"robust"``.
        **options: passed to the law (e.g. ``alpha_mode`` or ``combination``).

    Returns:
        A :class:`ShieldResult`; its accelerations are finite and within ``a_max``.

    Raises:
        ValueError: unknown law or option, mismatched shapes, non-finite input.
    """
    implementation = law_function(law)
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


@dataclass(frozen=True)
class Shield:
    """A law with its parameters, as the callable that every stepping path takes.

    ``shield(positions, velocities, nominal, a_max)`` is :func:`filter_accelerations` with
    this law, ``d_min``, ``dt`` and options: the form :func:`ca_env.episode.shielded_step`,
    the SB3 adapter and the PettingZoo wrapper expect.

    Args:
        law: a name of :data:`LAWS`.
        d_min: minimum separation, m.
        dt: control period, s.
        options: keyword options of the law.

    Raises:
        ValueError: unknown law or option, or bad ``d_min``/``dt`` (checked at construction).
    """

    law: str
    d_min: float
    dt: float
    options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.options, Mapping):
            raise ValueError(f"shield options must be a dict, got {type(self.options).__name__}")
        object.__setattr__(self, "options", dict(self.options))
        # Fail now, not at the first step, for a bad law, option, d_min or dt: a dry run on
        # two vehicles at rest, far apart (every law accepts N = 2).
        rest = np.array([[0.0, 0.0], [1e3 * self.d_min if math.isfinite(self.d_min) else 0.0, 0.0]])
        self(rest, np.zeros((2, 2)), np.zeros((2, 2)), np.ones(2))

    @classmethod
    def for_config(cls, law: str, config, **options: Any) -> "Shield":
        """The shield for an :class:`ca_env.EnvConfig`'s ``d_min`` and ``dt``."""
        return cls(law, config.d_min, config.dt, options)

    def __call__(self, positions, velocities, nominal_accelerations, a_max) -> ShieldResult:
        return filter_accelerations(positions, velocities, nominal_accelerations, d_min=self.d_min, a_max=a_max,
                                    dt=self.dt, law=self.law, **self.options)
