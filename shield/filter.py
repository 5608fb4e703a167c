"""Functional entry point: the law registry, one call that filters a batch, and the shield object."""

from __future__ import annotations

import functools
import importlib
import inspect
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from ca_env.config import (
    A_MAX_RANGE, D_MIN_RANGE, DT_RANGE, NOMINAL_LIMIT, POSITION_LIMIT, VELOCITY_LIMIT, V_MAX, Flag, OneOf, PerVehicle,
    Range, real_array, within_bound,
)
from ca_env.dynamics import project_to_disk
from shield.geometry import pair_mask
from shield.result import CapsuleRegions, ShieldResult


_NO_REGIONS = CapsuleRegions.empty()


def passthrough(positions, velocities, nominal_accelerations, *, d_min, a_max, dt) -> ShieldResult:
    """Law ``"none"``: the nominal accelerations, projected onto ``|a| <= a_max``."""
    nominal = project_to_disk(nominal_accelerations, a_max)
    shape = nominal.shape[:-1]
    return ShieldResult(nominal, np.zeros(shape, dtype=bool), np.zeros(shape, dtype=np.int64), nominal, _NO_REGIONS)


#: The one registry of shield laws: name -> ``"module:function"`` (imported on first use,
#: so that ``import shield`` loads no law it does not run).
LAWS: dict[str, str] = {
    "none": "shield.filter:passthrough",
    "two-vehicle": "shield.two_vehicle:two_vehicle_law",
    "many-vehicle": "shield.many_vehicle:many_vehicle_law",
    "robust": "shield.robust:robust_law",
    "cbf": "shield.cbf:cbf_law",
    "orca": "shield.orca:orca_law",
}

#: Laws defined for one swarm size only: name -> N (the others take any N >= 1).
LAW_N_AGENTS: dict[str, int] = {"two-vehicle": 2}

#: Published methods of others, implemented as laws to compare ours against (the leaderboard,
#: docs/leaderboard.md); the validation suite runs the project's own laws unless asked.
PEER_LAWS: tuple[str, ...] = ("cbf", "orca")

#: Laws that need an optional library: name -> (module, extra). The law imports it when it
#: runs and names the extra in its ``ImportError`` (``pip install "quadswarm-shield[peers]"``).
LAW_REQUIRES: dict[str, tuple[str, str]] = {"orca": ("pyrvo", "peers")}

#: Laws whose safety claim holds from a certified start: name -> ``"module:function"`` of
#: the pairs outside the condition, ``f(positions, velocities, *, d_min, a_max, dt) -> (copy, i, j)``
#: int arrays, ``i < j``, sorted (``copy`` indexes the flattened batch axes).
CERTIFIED_STARTS: dict[str, str] = {
    "robust": "shield.robust:uncertified_pairs",
}


_FINITE = Range()
#: Every law's options with their accepted values (:class:`ca_env.config.Range`, ``Flag``,
#: ``OneOf``), checked by :func:`filter_accelerations` before the law runs. Declared here,
#: not in the law modules, so that ``import shield`` imports no law; tests check that the
#: names match each law's keyword parameters and the choices its module's constants.
LAW_OPTIONS: dict[str, dict[str, Any]] = {
    "none": {},
    "two-vehicle": {
        "alpha_mode": OneOf(("single", "cooperative")),  # shield.two_vehicle.ALPHA_MODES
        "margin": Flag(),
        "paper_angle": Flag(),
    },
    "many-vehicle": {
        "combination": OneOf(("paper", "centroid", "largest")),  # shield.many_vehicle.COMBINATIONS
        "margin": Flag(),
    },
    "robust": {
        "turn": _FINITE,
        "keep_moving": Flag(),
        "creep_speed": Range(0.0, math.inf, low_open=False, high_open=True, unit="m/s"),
        "recover_speed": Range(0.0, math.inf, low_open=True, high_open=True, unit="m/s"),
        "v_max": PerVehicle(V_MAX, none="no speed limit"),  # one value, or one per vehicle
        "separate": Flag(),
        "non_cooperative": PerVehicle(Flag(), none="every vehicle runs the law"),  # one bool, or one per vehicle
        "engine": OneOf(("numpy", "compiled")),  # shield.robust.ENGINES
        "certificate": OneOf(("stopping", "timed")),  # shield.robust.CERTIFICATES
    },
    "cbf": {
        "gamma": Range(0.0, 1e6, low_open=True, high_open=False, unit="s/m^2"),
        "margin": Range(0.0, 1e6, low_open=False, high_open=False, unit="m"),
        "sides": Range(3, 1024, low_open=False, high_open=False, integer=True),
        "max_neighbors": Range(1, 1000, low_open=False, high_open=False, integer=True),
        "solver": OneOf(("exact", "osqp")),  # shield.cbf.SOLVERS
    },
    "orca": {
        "margin": Range(0.0, 1e6, low_open=False, high_open=False, unit="m"),
        "time_horizon": Range(0.0, 1e4, low_open=True, high_open=False, unit="s"),
        "neighbor_dist": Range(0.0, 1e9, low_open=False, high_open=False, unit="m"),
        "max_neighbors": Range(0, 1000, low_open=False, high_open=False, integer=True),
    },
}
_D_MIN = Range(D_MIN_RANGE[0], D_MIN_RANGE[1], low_open=True, high_open=False, unit="m")
_DT = Range(DT_RANGE[0], DT_RANGE[1], low_open=False, high_open=False, unit="s")
_A_MAX = Range(A_MAX_RANGE[0], A_MAX_RANGE[1], low_open=False, high_open=False, unit="m/s^2")
_ARRAY_INPUTS = (("positions", POSITION_LIMIT, "m"), ("velocities", VELOCITY_LIMIT, "m/s"),
                 ("nominal_accelerations", NOMINAL_LIMIT, "m/s^2"))
_STATE_ARGUMENTS = ("positions", "velocities", "nominal_accelerations", "d_min", "a_max", "dt")


def law_function(name: str) -> Callable[..., ShieldResult]:
    """The function of law ``name`` from :data:`LAWS`.

    Raises:
        ValueError: unknown law.
    """
    if not isinstance(name, str) or name not in LAWS:
        raise ValueError(f"unknown shield law {name!r}; choose one of {list(LAWS)}")
    module, function = LAWS[name].split(":")
    return getattr(importlib.import_module(module), function)


@functools.lru_cache(maxsize=None)
def _keyword_options(name: str) -> frozenset[str]:
    """The option names law ``name``'s function takes (its parameters beyond the state)."""
    parameters = inspect.signature(law_function(name)).parameters
    return frozenset(p for p in parameters if p not in _STATE_ARGUMENTS)


def _check_options(law: str, options: Mapping[str, Any]) -> None:
    """``ValueError`` naming the law and option for an unknown option or a bad value.

    Options declared in :data:`LAW_OPTIONS` are checked against their spec; an option the
    law's function takes but the table does not declare yet passes unchecked (a test keeps
    the two in step).
    """
    spec = LAW_OPTIONS.get(law, {})
    accepted = sorted(set(spec) | _keyword_options(law))
    unknown = sorted((name for name in options if name not in accepted), key=repr)
    if unknown:
        removed = getattr(law_function(law), "removed_options", {})  # options a law has dropped, by name
        for name in unknown:
            if name in removed:
                raise ValueError(f"shield law {law!r}: option {name} was removed ({removed[name]})")
        if not accepted:
            raise ValueError(f"law {law!r} takes no options, got {unknown}")
        raise ValueError(f"shield law {law!r}: unexpected keyword option(s) {unknown}; accepted: {', '.join(accepted)}")
    for name, value in options.items():
        if name in spec:
            spec[name].check(f"shield law {law!r}: option {name}", value)


def _checked_arrays(positions, velocities, nominal_accelerations, a_max):
    """The array inputs of :func:`filter_accelerations` as float arrays, or ``ValueError`` naming the input."""
    arrays = [real_array(name, value) for (name, _, _), value in zip(_ARRAY_INPUTS, (positions, velocities, nominal_accelerations))]
    positions = arrays[0]
    if positions.ndim < 2 or positions.shape[-1] != 2:
        raise ValueError(f"positions must have shape (..., N, 2), got {positions.shape}")
    if positions.size == 0:
        raise ValueError(f"positions has shape {positions.shape}: need at least one vehicle in at least one copy "
                         f"(N >= 1, every batch axis >= 1)")
    for (name, _, _), array in zip(_ARRAY_INPUTS[1:], arrays[1:]):
        if array.shape != positions.shape:
            raise ValueError(f"{name} has shape {array.shape}, expected {positions.shape} like positions")
    for (name, limit, unit), array in zip(_ARRAY_INPUTS, arrays):
        within_bound(name, array, limit, unit)
    a_max = real_array("a_max", a_max)
    vehicles = positions.shape[:-1]
    if a_max.shape != vehicles:
        try:
            a_max = np.broadcast_to(a_max, vehicles)
        except ValueError:
            raise ValueError(f"a_max has shape {a_max.shape}, expected a scalar or shape {vehicles} (one value per "
                             f"vehicle, or any shape broadcasting to it), for positions of shape {positions.shape}") from None
    # The extremes decide (NaN makes both tests False); the offending value is looked up only on failure.
    if not (A_MAX_RANGE[0] <= np.minimum.reduce(a_max, axis=None) and np.maximum.reduce(a_max, axis=None) <= A_MAX_RANGE[1]):
        inside = (a_max >= A_MAX_RANGE[0]) & (a_max <= A_MAX_RANGE[1])  # False for NaN
        raise ValueError(f"a_max must be finite, each {_A_MAX.describe()}, got {float(a_max[~inside].flat[0])!r}")
    return (*arrays, a_max)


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
            ``"many-vehicle"``, ``"robust"``, or the peer filters ``"cbf"`` (safety barrier
            certificates, :mod:`shield.cbf`) and ``"orca"`` (RVO2, :mod:`shield.orca`,
            extra ``peers``).
        **options: passed to the law (e.g. ``alpha_mode`` or ``combination``); the accepted
            ones and their values are :data:`LAW_OPTIONS`.

    Every input is checked here, once, before the law runs. The arrays must hold real
    numbers (ints or floats; bools and complex numbers are refused), have the shapes above
    with ``N >= 1``, and stay within the model's magnitude bounds
    (:mod:`ca_env.config`): each coordinate ``|p| <= 1e9`` m, ``|v| <= 1e6`` m/s,
    ``|nominal| <= 1e9`` m/s^2, and ``1e-6 <= a_max <= 1e6`` m/s^2, ``1e-6 <= dt <= 1e3`` s,
    ``0 < d_min <= 1e6`` m (real numbers, not bools). Every law's arithmetic is a low-degree
    polynomial or ratio of these (``v^2 / a``, ``a dt^2``, ``v / dt``, ``|p| / window``), so
    within the bounds nothing comes near float overflow; beyond them a law could overflow
    (``|v| ~ 1e154`` squares to inf) and return NaN or fail deep inside numpy.

    Returns:
        A :class:`ShieldResult`; its accelerations are finite and within ``a_max``.

    Raises:
        ValueError: unknown law or option, a bad option value (naming the law and option),
            non-numeric, bool or complex arrays, mismatched shapes, N = 0, a non-finite or
            out-of-bounds value, or a bad ``d_min``/``dt``.
    """
    implementation = _checked_law(law, d_min, dt, options)
    return _filter(implementation, law, positions, velocities, nominal_accelerations, a_max, d_min, dt, options)


def _checked_law(law: str, d_min, dt, options: Mapping[str, Any]) -> Callable[..., ShieldResult]:
    """The law's function, once its options, ``d_min`` and ``dt`` are checked (``ValueError`` otherwise)."""
    implementation = law_function(law)
    if law == "none" and options:
        raise ValueError(f"law 'none' takes no options, got {sorted(options)}")
    _check_options(law, options)
    _D_MIN.check("d_min", d_min)
    _DT.check("dt", dt)
    return implementation


def _filter(implementation, law, positions, velocities, nominal_accelerations, a_max, d_min, dt, options) -> ShieldResult:
    """Check the arrays, then run the (already checked) law."""
    positions, velocities, nominal_accelerations, a_max = _checked_arrays(positions, velocities, nominal_accelerations, a_max)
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
    the SB3 adapter and the PettingZoo wrapper expect. The law, its options, ``d_min`` and
    ``dt`` are checked once, here; each call checks only the arrays.

    With communication and sensing conditions on (``EnvConfig.has_conditions``),
    :func:`ca_env.episode.shielded_step` calls :meth:`filter_view` instead: each vehicle's
    law sees only its received view (:class:`ca_env.comms.ReceivedView`).

    Args:
        law: a name of :data:`LAWS`.
        d_min: minimum separation, m.
        dt: control period, s.
        options: keyword options of the law.
        compensate: in :meth:`filter_view`, whether the ``robust`` law treats each
            neighbour through the set its message allows (:func:`shield.robust.robust_view_law`);
            False takes messages as exact current states (for comparison). Other laws never
            compensate.

    Raises:
        ValueError: unknown law or option, or bad ``d_min``/``dt`` (checked at construction).
    """

    law: str
    d_min: float
    dt: float
    options: Mapping[str, Any] = field(default_factory=dict)
    compensate: bool = True

    def __post_init__(self) -> None:
        Flag().check("Shield.compensate", self.compensate)
        if not isinstance(self.options, Mapping):
            raise ValueError(f"shield options must be a dict, got {type(self.options).__name__}")
        object.__setattr__(self, "options", dict(self.options))
        object.__setattr__(self, "_implementation", _checked_law(self.law, self.d_min, self.dt, self.options))
        # Fail now, not at the first step, for a bad law, option, d_min or dt: a dry run on
        # vehicles at rest, far apart: two (every law accepts N = 2), or as many as a
        # per-vehicle option (a sequence, e.g. robust's v_max) lists.
        n = max([len(value) for value in self.options.values() if isinstance(value, (tuple, list))] + [2])
        spacing = min(1e3 * self.d_min, POSITION_LIMIT / (n - 1)) if math.isfinite(self.d_min) else 0.0
        rest = np.stack([spacing * np.arange(n), np.zeros(n)], axis=-1)
        self(rest, np.zeros((n, 2)), np.zeros((n, 2)), np.ones(n))

    @classmethod
    def for_config(cls, law: str, config, compensate: bool = True, **options: Any) -> "Shield":
        """The shield for an :class:`ca_env.EnvConfig`'s ``d_min`` and ``dt``; the ``robust`` law also
        gets the env's ``v_max`` (unless ``options`` name one), so that it certifies what the vehicles fly,
        and, with exact states (no communication and sensing conditions), the env's non-cooperative
        mask as its ``non_cooperative`` option (:mod:`shield.robust`, "Non-cooperative vehicles")."""
        if law == "robust" and config.v_max is not None:
            options = {"v_max": config.v_max, **options}
        if law == "robust" and not config.has_conditions and config.non_cooperative_mask.any():
            options = {"non_cooperative": tuple(bool(x) for x in config.non_cooperative_mask), **options}
        return cls(law, config.d_min, config.dt, options, compensate)

    def filter_view(self, view, nominal_accelerations, a_max) -> ShieldResult:
        """Filter a batch where each vehicle knows only its received view.

        Args:
            view: a :class:`ca_env.comms.ReceivedView` over ``(B, N, N)`` receivers x senders.
            nominal_accelerations: ``(B, N, 2)`` m/s^2.
            a_max: ``(B, N)`` m/s^2 (every vehicle knows every bound).

        Returns:
            A :class:`ShieldResult` over ``(B, N)``: vehicle i's output is the law's output for
            vehicle i on i's view. ``robust`` forms only each receiver's own pairs
            (:func:`shield.robust.robust_view_law`); the other laws run on the views as a
            batch of ``B N`` swarms and keep each receiver's own row.
        """
        positions = real_array("view positions", view.positions)
        velocities = real_array("view velocities", view.velocities)
        nominal = real_array("nominal_accelerations", nominal_accelerations)
        b, n = nominal.shape[:2]
        if positions.shape != (b, n, n, 2) or velocities.shape != positions.shape:
            raise ValueError(f"view positions/velocities have shapes {positions.shape}/{velocities.shape}, expected "
                             f"{(b, n, n, 2)} for nominal accelerations of shape {nominal.shape}")
        if self.law == "robust":
            from shield.robust import check_view_memory, robust_view_law

            check_view_memory(b, n)  # before the checks below copy the views
            _checked_arrays(positions.reshape(b * n, n, 2), velocities.reshape(b * n, n, 2),
                            np.broadcast_to(nominal[:, None], (b, n, n, 2)).reshape(b * n, n, 2),
                            np.broadcast_to(np.asarray(a_max, dtype=float)[:, None], (b, n, n)).reshape(b * n, n))
            return robust_view_law(positions, velocities, view.ages, nominal, d_min=self.d_min, a_max=a_max,
                                   dt=self.dt, position_noise=view.position_noise,
                                   velocity_noise=view.velocity_noise, compensate=self.compensate, **self.options)
        a = np.broadcast_to(np.asarray(a_max, dtype=float), (b, n))
        rows = self(positions.reshape(b * n, n, 2), velocities.reshape(b * n, n, 2),
                    np.broadcast_to(nominal[:, None], (b, n, n, 2)).reshape(b * n, n, 2),
                    np.broadcast_to(a[:, None], (b, n, n)).reshape(b * n, n))
        owners = np.arange(b * n) * n + np.tile(np.arange(n), b)
        pick = lambda values: np.asarray(values).reshape((b * n * n,) + np.shape(values)[2:])[owners].reshape(  # noqa: E731
            (b, n) + np.shape(values)[2:])
        engaged = None if rows.engaged is None else pick(rows.engaged)
        counters = None if rows.counters is None else {name: pick(values) for name, values in rows.counters.items()}
        return ShieldResult(pick(rows.accelerations), pick(rows.active), pick(rows.threats), pick(rows.nominal),
                            _NO_REGIONS, engaged=engaged, counters=counters)

    def __call__(self, positions, velocities, nominal_accelerations, a_max) -> ShieldResult:
        return _filter(self._implementation, self.law, positions, velocities, nominal_accelerations, a_max, self.d_min,
                       self.dt, self.options)

    def uncertified_pairs(self, positions, velocities, a_max) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The pairs outside the law's certified start condition (:data:`CERTIFIED_STARTS`), as
        ``(copy, i, j)`` int arrays (``i < j``, sorted; ``copy`` indexes the flattened batch axes of
        ``positions`` ``(..., N, 2)``), or None for a law that states none. :func:`ca_env.episode.check_starts`
        enforces it; it needs no ``N x N`` array for ``robust`` (swarm scale)."""
        if self.law not in CERTIFIED_STARTS:
            return None
        module, function = CERTIFIED_STARTS[self.law].split(":")
        condition = getattr(importlib.import_module(module), function)
        # robust's non_cooperative option changes its start condition (the invariant against rays).
        extra = {} if self.options.get("non_cooperative") is None else {"non_cooperative": self.options["non_cooperative"]}
        return condition(positions, velocities, d_min=self.d_min, a_max=a_max, dt=self.dt, **extra)

    def certified_start(self, positions, velocities, a_max) -> np.ndarray | None:
        """``(..., N, N)`` bool: the law's certified start condition per pair (:meth:`uncertified_pairs`
        as a matrix), or None for a law that states none."""
        pairs = self.uncertified_pairs(positions, velocities, a_max)
        if pairs is None:
            return None
        positions = np.asarray(positions)
        return pair_mask(positions.shape[:-2], positions.shape[-2], pairs)
